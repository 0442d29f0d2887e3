#!/usr/bin/env bash
# `mpirun -np 3 mpdem bench engine --executor mpi --json` on a tiny sweep: prints one JSON
# object whose figures are consistent (no timing thresholds: performance is measured, not
# asserted). Env: MPIEXEC, MPDEM.
set -euo pipefail
mpirun_args=(--oversubscribe -np 3)
if [ "$(id -u)" -eq 0 ]; then mpirun_args=(--allow-run-as-root "${mpirun_args[@]}"); fi
out=$(mktemp /tmp/mpdem-mpi-bench-XXXXXX)
trap 'rm -f "$out"' EXIT
"$MPIEXEC" "${mpirun_args[@]}" "$MPDEM" bench engine --executor mpi --tasks 6 --cpu-tasks 2 \
  --cpu-seconds 0.02 --json >"$out"
python3 - "$out" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
assert r["ranks"] == 3 and r["workers"] == 2 and r["sleep_tasks"] == 6 and r["cpu_tasks"] == 2, r
for k in ("mpi_cold_run_seconds", "local_cold_run_seconds", "cpu_run_1_worker_seconds",
          "cpu_run_2_workers_seconds", "cpu_task_seconds_mean_1_worker",
          "cpu_task_seconds_mean_2_workers", "speedup_1_to_2_workers"):
    assert r[k] > 0, (k, r[k])
# Each CPU-bound task runs inside the run, so a run lasts at least as long as its share of tasks.
assert r["cpu_run_1_worker_seconds"] >= 2 * r["cpu_task_seconds_mean_1_worker"] * 0.999, r
assert r["cpu_spin_iterations"] > 0, r
print("bench engine --executor mpi:", json.dumps(r))
PY
