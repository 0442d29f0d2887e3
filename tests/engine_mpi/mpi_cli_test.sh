#!/usr/bin/env bash
# `mpirun -np 3 mpdem run MANIFEST --executor mpi` through the real executable: same keys and
# data_sha256 (from the lock files) as `mpdem run` with the local executor. Env: MPIEXEC, MPDEM.
set -euo pipefail
work=$(mktemp -d /tmp/mpdem-mpi-cli-XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work"
mpirun_args=(--oversubscribe -np 3)
if [ "$(id -u)" -eq 0 ]; then mpirun_args=(--allow-run-as-root "${mpirun_args[@]}"); fi
cat >m.json <<'J'
{"pipeline": "mpi-cli", "stages": {
  "a": {"kind": "util.sleep", "params": {"milliseconds": 50}, "sweep": {"value": [1, 2, 3, 4]}},
  "b": {"kind": "util.sleep", "inputs": {"all": ["a"]}}}}
J
"$MPDEM" run m.json --cache local --lock local.lock.json --json >local.json
"$MPIEXEC" "${mpirun_args[@]}" "$MPDEM" run m.json --cache mpi --lock mpi.lock.json --executor mpi \
  --threads-per-task 1 --json >mpi.json
python3 - <<'PY'
import json
for f in ("local.json", "mpi.json"):
    r = json.load(open(f))
    assert r["status"] == "ok" and all(t["status"] == "computed" for t in r["tasks"]), (f, r)
a = {t["label"]: t for t in json.load(open("local.lock.json"))["tasks"]}
b = {t["label"]: t for t in json.load(open("mpi.lock.json"))["tasks"]}
assert a.keys() == b.keys()
for l in a:
    assert a[l]["key"] == b[l]["key"] and a[l]["data_sha256"] == b[l]["data_sha256"], l
print("mpdem run --executor mpi: identical to local,", len(a), "tasks")
PY
# Sub-pipeline evaluations on the MPI workers (docs/design.md §7.8): same keys and data as
# local, and with two workers two evaluations compute at once while their parent waits on a
# worker (the waiting worker takes an evaluation).
cat >s.json <<'J'
{"pipeline": "mpi-scan", "stages": {
  "scan": {"kind": "util.scan",
           "params": {"pipeline": {"stages": {"a": {"kind": "util.sleep", "params": {"value": "${x}", "milliseconds": 300}}}},
                      "points": [{"x": 2}, {"x": 1}, {"x": 3}, {"x": 4}], "objective": "a.value",
                      "refine": {"variable": "x", "step": 0.5, "rounds": 1}}}}}
J
"$MPDEM" run s.json --cache local --lock s-local.lock.json -q
"$MPIEXEC" "${mpirun_args[@]}" "$MPDEM" run s.json --cache mpi --lock s-mpi.lock.json --executor mpi \
  --threads-per-task 1 --json >s-mpi.json
intervals=$(for k in $(jq -r '.children[].key' s-mpi.json); do
  "$MPDEM" show "$k" --cache mpi --json | jq -c '[.provenance.start_unix_s, .provenance.end_unix_s]'
done | jq -s -c .)
python3 - "$intervals" <<'PY'
import json, sys
run = json.load(open("s-mpi.json"))
assert run["status"] == "ok" and len(run["children"]) == 6, run
a = json.load(open("s-local.lock.json"))
b = json.load(open("s-mpi.lock.json"))
rows = lambda lock: [(t["label"], t["key"], t["data_sha256"]) for t in lock["tasks"] + lock["children"]]
assert rows(a) == rows(b), (rows(a), rows(b))
iv = json.loads(sys.argv[1])
events = sorted([(e, -1) for s, e in iv] + [(s, 1) for s, e in iv])
most = cur = 0
for _, d in events:
    cur += d
    most = max(most, cur)
assert most == 2, ("evaluations computing at once on 2 workers", most)
print("sub-pipelines on MPI workers: identical to local,", len(b["children"]), "children, 2 at once")
PY
