# kill -9 of a run midway; the rerun completes and verify passes.
source "$(dirname "$0")/lib.sh" "$@"
cat > k9.json <<'JSON'
{"stages": {
   "s":   {"kind": "util.sleep", "params": {"milliseconds": 300}, "sweep": {"value": [1, 2, 3, 4, 5, 6, 7, 8]}},
   "all": {"kind": "util.sleep", "inputs": {"in": ["s"]}}}}
JSON
"$MPDEM" run k9.json -j 2 -q > /dev/null 2>&1 &
pid=$!
# Kill it once at least one result is published.
wait_for_results 1 || true
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
sleep 0.3
# The workers died with the scheduler (PR_SET_PDEATHSIG): nothing computes any more.
if pgrep -f "$MPDEM run k9.json" >/dev/null; then fail "workers survived the kill"; fi
# Nothing half-written is recorded: verify passes on what was published.
expect_exit 0 "$MPDEM" verify
expect_exit 0 "$MPDEM" run k9.json -j 2 --json
expect_eq 9 "$(( $(count computed out) + $(count cached out) ))" "rerun completes"
[ "$(count cached out)" -ge 1 ] || fail "nothing was kept from the killed run"
[ "$(count computed out)" -ge 1 ] || fail "the killed run cannot have finished everything"
expect_exit 0 "$MPDEM" verify
contains out "9 artifacts checked, 0 bad"
# The stale claims of the killed run were taken over; gc clears what is left.
expect_exit 0 "$MPDEM" gc
expect_exit 0 "$MPDEM" status --json
expect_eq 0 "$(jq '.claims | length' out)" "claims after gc"
pass "kill -9 and resume"
