# Sub-pipeline evaluations (docs/design.md §7.8) through util.scan: children are planned with
# the same keys as top-level tasks (a child equal to a top-level task is taken from the
# cache), run within -j and in parallel, are recorded under their parent (show, plan
# --explain, lock), a rerun computes none of them, the parent's result does not depend on -j,
# reproduce checks them, and failed children are failed points, not a failed run.
source "$(dirname "$0")/lib.sh" "$@"
M="$MPDEM"
# A scan of x over three points, then two refinement rounds (x -/+ 0.5, then -/+ 0.25 around
# the best): seven evaluations of two tasks each; the objective is b's value, x itself.
cat > scan.json <<'JSON'
{"pipeline": "scan",
 "stages": {
   "one":  {"kind": "util.sleep", "params": {"value": 1, "milliseconds": 300}},
   "scan": {"kind": "util.scan",
            "params": {"pipeline": {"stages": {
                          "a": {"kind": "util.sleep", "params": {"value": "${x}", "milliseconds": 300}},
                          "b": {"kind": "util.sleep", "inputs": {"in": "a"}, "params": {"value": "${x}"}}}},
                       "points": [{"x": 3}, {"x": 1}, {"x": 2}],
                       "objective": "b.value",
                       "refine": {"variable": "x", "step": 0.5, "rounds": 2}}},
   "after": {"kind": "util.sleep", "inputs": {"scan": "scan"}}}}
JSON
# plan --explain before anything ran: the evaluations known before the run, all to compute.
expect_exit 0 "$M" plan scan.json --explain
contains out "sub-pipeline evaluations known before the run (parameter pipeline): 3, their tasks 0 cached, 6 to compute"
contains out "e1 {\"x\":1}: compute scan/e1/a"
# The top-level task `one` is the same task as evaluation 1's `a` (same kind and params).
expect_exit 0 "$M" run scan.json --stage one --json
one_key=$(jq -r '.tasks[0].key' out)
expect_exit 0 "$M" plan scan.json --explain --json
expect_eq "$one_key" "$(jq -r '.tasks[] | select(.stage == "scan") | .children.known[1].tasks[0].key' out)" "child key = top-level key"
expect_eq true "$(jq -r '.tasks[] | select(.stage == "scan") | .children.known[1].tasks[0].cached' out)" "known child cached"

expect_exit 0 "$M" run scan.json -j 2 --json
cp out run1.json
expect_eq ok "$(jq -r .status run1.json)" "run status"
expect_eq 14 "$(jq '.children | length' run1.json)" "children of seven evaluations"
expect_eq 1 "$(jq '[.children[] | select(.status == "cached")] | length' run1.json)" "children cached"
expect_eq 13 "$(jq '[.children[] | select(.status == "computed")] | length' run1.json)" "children computed"
expect_eq "$one_key" "$(jq -r '.children[] | select(.label == "scan/e1/a") | .key' run1.json)" "the cached child is the top-level task"
expect_eq '[0,1,2,3,4,5,6]' "$(jq -c '[.children[].evaluation] | unique' run1.json)" "evaluation numbers"
contains err "sub-pipelines: 14 tasks (1 cached, 13 computed)"
# The refinement found x = 0.25 (1 - 0.5 - 0.25), from evaluations 0.5 and 0.25 decided while it ran.
expect_exit 0 "$M" show scan --json
cp out show1.json
expect_eq '{"objective":0.25,"values":{"x":0.25}}' "$(jq -c .summary.best show1.json)" "best point"
expect_eq 7 "$(jq .summary.evaluations show1.json)" "evaluations"
expect_eq 14 "$(jq '.children | length' show1.json)" "show --json children"
expect_eq '{"x":0.25}' "$(jq -c '[.children[] | select(.evaluation == 5)][0].values' show1.json)" "values of evaluation 5"
# Parallel within -j 2, never more than 2 computing at once: the children's intervals (their
# provenance) overlap pairwise somewhere, and no three overlap.
intervals() {
  for k in $(jq -r '.children[] | select(.status == "computed") | .key' "$1"); do
    "$M" show "$k" --json | jq -c '[.provenance.start_unix_s, .provenance.end_unix_s]'
  done | jq -s -c .
}
intervals run1.json > iv1.json
python3 - iv1.json 2 <<'PY' || fail "children did not run in parallel within -j 2"
import json, sys
iv, j = json.load(open(sys.argv[1])), int(sys.argv[2])
events = sorted([(s, 1) for s, e in iv] + [(e, -1) for s, e in iv])
most = cur = 0
for _, d in events:
    cur += d
    most = max(most, cur)
assert most == j, (most, j)
PY
expect_exit 0 "$M" show scan
contains out "children     14 tasks of sub-pipeline evaluations:"
contains out "evaluation 6 {\"x\":0.75}"
expect_exit 0 "$M" show scan/e3/b
contains out "evaluated by scan "
contains out ", evaluation 3"

# A rerun costs nothing: the scan is cached, its children are listed from the index, none ran.
start_before=$("$M" show scan/e4/a --json | jq .provenance.start_unix_s)
expect_exit 0 "$M" run scan.json -j 2 --json
expect_eq 3 "$(count cached out)" "top-level tasks cached"
expect_eq 14 "$(jq '[.children[] | select(.status == "cached")] | length' out)" "children cached on rerun"
expect_eq "$start_before" "$("$M" show scan/e4/a --json | jq .provenance.start_unix_s)" "child not recomputed"
expect_exit 0 "$M" plan scan.json --explain
contains out "recorded by an earlier run of this task (evaluations decided while it ran included): 7 evaluations, 14 tasks: 14 cached, 0 failed, 0 missing"

# The lock records every child under its parent; -j 1 in another cache gives the same bits.
lock=scan.lock.json
scan_key=$(jq -r '.tasks[] | select(.stage == "scan") | .key' $lock)
expect_eq 14 "$(jq '.children | length' $lock)" "lock children"
expect_eq "[\"$scan_key\"]" "$(jq -c '[.children[].parent] | unique' $lock)" "lock parent key"
k=$(jq -r '.children[] | select(.label == "scan/e6/b") | .key' $lock)
expect_exit 0 "$M" show "$k" --json
expect_eq "$(jq -r .data_sha256 out)" "$(jq -r '.children[] | select(.label == "scan/e6/b") | .data_sha256' $lock)" "child data_sha256"
MPDEM_CACHE="$WORK/cache-j1" expect_exit 0 "$M" run scan.json -j 1 --lock j1.lock.json --json
expect_eq 0 "$(jq '[.children[] | select(.status != "computed")] | length' out)" "all computed in a fresh cache"
expect_eq "$(jq -c '[.tasks[], .children[] | [.label, .key, .data_sha256]]' $lock)" \
          "$(jq -c '[.tasks[], .children[] | [.label, .key, .data_sha256]]' j1.lock.json)" "-j 1 and -j 2: same keys and bits"
# Under -j 1 no two tasks computed at once (a parent waiting for its evaluations lends its slot).
MPDEM_CACHE="$WORK/cache-j1" intervals out > iv2.json
python3 - iv2.json 1 <<'PY' || fail "more than one task computed at once under -j 1"
import json, sys
iv, j = json.load(open(sys.argv[1])), int(sys.argv[2])
events = sorted([(e, -1) for s, e in iv] + [(s, 1) for s, e in iv])
most = cur = 0
for _, d in events:
    cur += d
    most = max(most, cur)
assert most == j, (most, j)
PY

# reproduce recomputes the children and compares them; a drifted child is named.
expect_exit 0 "$M" reproduce $lock
contains out "reproduced (3 tasks, 14 sub-pipeline tasks"
jq '(.children[] | select(.label == "scan/e2/b")) |= (.summary.value = 7 | .data_sha256 = "0000")' $lock > drift.lock.json
expect_exit 1 "$M" reproduce drift.lock.json
contains out "scan/e2/b"
contains out "summary.value: lock 7, now 2"
expect_exit 1 "$M" reproduce drift.lock.json --json
expect_eq '["scan/e2/b"]' "$(jq -c '[.children[] | select(.status == "differs") | .label]' out)" "only the drifted child differs"

# gc keeps the children of a kept run's tasks.
expect_exit 0 "$M" gc
expect_exit 0 "$M" show scan/e6/b --json
expect_eq true "$(jq .files.exists out)" "child kept by gc"
pass "sub-pipelines: cache, parallelism, provenance, lock, reproduce"
