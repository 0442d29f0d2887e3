# Crash and timeout isolation: a task that aborts, segfaults, fails or exceeds
# --task-timeout fails alone; its dependents are skipped; independent tasks complete; exit 1;
# nothing of a failed task is visible as an artifact.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {
   "ok1":       {"kind": "util.sleep", "params": {"value": 1}},
   "abort":     {"kind": "util.crash"},
   "segv":      {"kind": "util.crash", "params": {"mode": "segfault"}},
   "slow":      {"kind": "util.sleep", "params": {"milliseconds": 20000}},
   "fail":      {"kind": "util.fail", "params": {"message": "boom: the solver diverged"}},
   "after_abort": {"kind": "util.sleep", "inputs": {"in": "abort"}},
   "after_slow":  {"kind": "util.sleep", "inputs": {"in": ["slow", "ok1"]}},
   "after_after": {"kind": "util.sleep", "inputs": {"in": "after_abort"}},
   "ok2":       {"kind": "util.sleep", "params": {"value": 2}, "inputs": {"in": "ok1"}}}}
JSON
expect_exit 1 "$MPDEM" run m.json -j 2 --task-timeout 1.5 --json
jq . out > /dev/null || fail "stdout is not one JSON object"
cp out run.json
st() { jq -r ".tasks[] | select(.stage == \"$1\") | .$2" run.json; }
expect_eq failed "$(jq -r .status out)" "run status"
for s in ok1 ok2; do expect_eq computed "$(st $s status)" "$s"; done
for s in abort segv slow fail; do expect_eq failed "$(st $s status)" "$s"; done
for s in after_abort after_slow after_after; do expect_eq skipped "$(st $s status)" "$s"; done
st abort error | grep -q "signal 6" || fail "abort error: $(st abort error)"
st segv error | grep -q "signal 11" || fail "segv error: $(st segv error)"
st slow error | grep -q "timed out after 1.5 s" || fail "timeout error: $(st slow error)"
expect_eq "boom: the solver diverged" "$(st fail error)" "fail message"
st after_abort error | grep -q "input abort failed" || fail "skip reason: $(st after_abort error)"
# No artifact of a failed task exists, not even a temporary.
for s in abort segv slow fail; do
  key=$(st $s key)
  [ -z "$(find cache/artifacts -name "${key}*")" ] || fail "artifact left for $s"
  expect_exit 0 "$MPDEM" show "${key:0:16}" --json
  expect_eq failed "$(jq -r .status out)" "recorded status of $s"
done
expect_exit 0 "$MPDEM" verify
# Failed tasks are never reused: the rerun tries them again (and they fail again).
expect_exit 1 "$MPDEM" run m.json -j 2 --task-timeout 0.5 --json
cp out run.json
expect_eq failed "$(st abort status)" "abort rerun"
expect_eq cached "$(st ok1 status)" "ok1 rerun"
pass "crash and timeout isolation"
