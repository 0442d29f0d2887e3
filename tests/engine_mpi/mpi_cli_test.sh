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
