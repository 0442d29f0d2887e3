# Sub-pipeline evaluations that fail (docs/design.md §7.8): a crash, a --task-timeout and a
# task error each fail their evaluation, which the calling task sees as a failed point while
# it and the run complete; a parent killed midway resumes from the children it had; a
# malformed fragment is a user error naming the JSON path and the task, exit 2, nothing written.
source "$(dirname "$0")/lib.sh" "$@"
M="$MPDEM"
# Evaluation k runs a, then a task of kind ${k}, then b; the kinds crash, fail, or sleep past
# the timeout.
cat > fail.json <<'JSON'
{"pipeline": "scan-failures",
 "stages": {
   "scan": {"kind": "util.scan",
            "params": {"pipeline": {"stages": {
                          "a": {"kind": "util.sleep", "params": {"value": "${x}", "milliseconds": "${ms}"}},
                          "c": {"kind": "${k}", "inputs": {"in": "a"}},
                          "b": {"kind": "util.sleep", "inputs": {"in": "c"}, "params": {"value": "${x}"}}}},
                       "points": [{"x": 3, "ms": 0, "k": "util.sleep"}, {"x": 1, "ms": 0, "k": "util.crash"},
                                  {"x": 2, "ms": 20000, "k": "util.sleep"}, {"x": 0, "ms": 0, "k": "util.fail"}],
                       "objective": "b.value"}},
   "after": {"kind": "util.sleep", "inputs": {"scan": "scan"}}}}
JSON
expect_exit 0 "$M" run fail.json -j 2 --task-timeout 2 --json
cp out run.json
expect_eq ok "$(jq -r .status run.json)" "run status"
expect_eq '["computed","computed"]' "$(jq -c '[.tasks[].status]' run.json)" "parent and its dependent"
child() { jq -r ".children[] | select(.label == \"$1\") | .$2" run.json; }
child scan/e1/c error | grep -q "crashed: signal 6" || fail "crash: $(child scan/e1/c error)"
child scan/e2/a error | grep -q "timed out after 2 s" || fail "timeout: $(child scan/e2/a error)"
expect_eq "util.fail: failing on purpose" "$(child scan/e3/c error)" "task error"
expect_eq skipped "$(child scan/e1/b status)" "dependent of the crash"
expect_exit 0 "$M" show scan --json
expect_eq '["ok","failed","failed","failed"]' "$(jq -c '[.summary.points[].status]' out)" "points as the scan saw them"
jq -r '.summary.points[1].error' out | grep -q "scan/e1/c failed: crashed: signal 6" || fail "failed point's error"
expect_eq 3 "$(jq .summary.best.objective out)" "best of the points that did not fail"
expect_eq 3 "$(jq .summary.failed out)" "failed points"

# Values decided while the task runs that the fragment does not plan with (a refinement below
# a parameter's bound) are an invalid point, not an error of the run.
cat > invalid.json <<'JSON'
{"stages": {
   "scan": {"kind": "util.scan",
            "params": {"pipeline": {"stages": {"a": {"kind": "util.sleep",
                                                     "params": {"value": "${x}", "milliseconds": "${x}", "summary": {"case": "bounds"}}}}},
                       "points": [{"x": 0}], "objective": "a.value",
                       "refine": {"variable": "x", "step": 1, "rounds": 1}}}}}
JSON
expect_exit 0 "$M" run invalid.json --json
expect_eq '["computed","computed"]' "$(jq -c '[.children[].status]' out)" "children of the valid points"
expect_exit 0 "$M" show scan --json
expect_eq '["ok","invalid","ok"]' "$(jq -c '[.summary.points[].status]' out)" "x = -1 is invalid"
jq -r '.summary.points[1].error' out | grep -q "stages.a.params.milliseconds: value -1 is out of bounds: must be >= 0 (sub-pipeline of task scan, evaluation 1)" \
  || fail "invalid point's error: $(jq -r '.summary.points[1].error' out)"

# A parent killed midway (in a cache of its own): the children it had are kept and reused by
# the rerun.
export MPDEM_CACHE="$WORK/cache-resume"
cat > slow.json <<'JSON'
{"stages": {
   "scan": {"kind": "util.scan",
            "params": {"pipeline": {"stages": {"a": {"kind": "util.sleep", "params": {"value": "${x}", "milliseconds": 400}}}},
                       "points": [{"x": 4}, {"x": 5}],
                       "objective": "a.value",
                       "refine": {"variable": "x", "step": 1, "rounds": 4}}}}}
JSON
"$M" run slow.json -j 2 -q > /dev/null 2>&1 &
pid=$!
wait_for_results 2 || fail "the first two evaluations were not published"
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
expect_exit 0 "$M" plan slow.json --explain
matches out "recorded by an earlier run of this task .*: [0-9]+ evaluations, [0-9]+ tasks: [0-9]+ cached"
expect_exit 0 "$M" run slow.json -j 2 --json
expect_eq computed "$(jq -r '.tasks[0].status' out)" "the parent ran again"
expect_eq 10 "$(jq '.children | length' out)" "children of the resumed parent"
cached=$(jq '[.children[] | select(.status == "cached")] | length' out)
[ "$cached" -ge 2 ] || fail "the rerun recomputed children of the killed run (cached: $cached)"
[ "$cached" -lt 10 ] || fail "the killed run cannot have evaluated every point"
expect_exit 0 "$M" show scan --json
# 4, then 4 - 1, - 0.5, - 0.25, - 0.125: where an uninterrupted search ends.
expect_eq '{"objective":2.125,"values":{"x":2.125}}' "$(jq -c .summary.best out)" "best point after the resume"
expect_exit 0 "$M" verify
export MPDEM_CACHE="$WORK/cache"

# Malformed fragments: exit 2, the message names the JSON path and the task, nothing written.
before=$("$M" status --json | jq -c '[.tasks_ok, .tasks_failed, .runs_total]')
bad() {  # bad JQ_EDIT EXPECTED_MESSAGE
  jq "$1" fail.json > bad.json
  expect_exit 2 "$M" run bad.json
  contains err "$2"
  contains err "(sub-pipeline of task scan, evaluation "
}
bad '.stages.scan.params.pipeline.stages.a.kind = "util.slep"' \
    "bad.json: stages.scan.params.pipeline.stages.a.kind: unknown stage kind 'util.slep' (did you mean 'util.sleep'?)"
bad '.stages.scan.params.pipeline.stages.a.params.valu = 1' \
    "bad.json: stages.scan.params.pipeline.stages.a.params.valu: unknown parameter 'valu' of util.sleep"
bad '.stages.scan.params.pipeline.stages.b.params.value = "${y}"' \
    "bad.json: stages.scan.params.pipeline.stages.b.params.value: placeholder \${y} has no value"
bad '.stages.scan.params.points[1].extra = 1' \
    "bad.json: stages.scan.params.pipeline: value extra given, but the fragment has no placeholder \${extra}"
bad '.stages.scan.params.pipeline.stages.a.params.value = "x=${x}"' \
    "a placeholder stands for a whole value, written \"\${VAR}\""
bad '.stages.scan.params.points[2].ms = -5' \
    "bad.json: stages.scan.params.pipeline.stages.a.params.milliseconds: value -5 is out of bounds: must be >= 0"
contains err "evaluation 2)"
bad '.stages.scan.params.pipeline.stages.b.inputs.in = "nope"' \
    "bad.json: stages.scan.params.pipeline.stages.b.inputs.in: unknown input stage 'nope'"
expect_eq "$before" "$("$M" status --json | jq -c '[.tasks_ok, .tasks_failed, .runs_total]')" "nothing recorded by bad runs"
# The scan's own parameters are checked too.
jq '.stages.scan.params.objective = "zz.value"' fail.json > bad.json
expect_exit 2 "$M" run bad.json
contains err "bad.json: stages.scan.params.objective: no stage 'zz' in the pipeline"
pass "sub-pipelines: failed points, resume, malformed fragments"
