#!/usr/bin/env bash
# Side-by-side benchmark: mpdem's DEM kernel vs LAMMPS gran/hertz/history on the same packing.
# Usage: tests/validate/lammps/run_bench.sh MPDEM_EXE GRAINS STEPS
# Prints one JSON line per run: mpdem at 1 and 2 threads, LAMMPS at 1 and 2 MPI ranks.
set -euo pipefail
exe=${1:?mpdem executable}; grains=${2:-10000}; steps=${3:-200}
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
for t in 1 2; do
  "$exe" bench dem --grains "$grains" --steps "$steps" --threads "$t" --json \
    --write-lammps "$work/bench.data" | tee "$work/mpdem_$t.json"
done
rdie=$(python3 -c "import json;print(json.load(open('$work/mpdem_1.json'))['die_radius_m'])")
ztop=$(python3 -c "import json;print(json.load(open('$work/mpdem_1.json'))['ram_z_m'])")
for np in 1 2; do
  (cd "$work" && mpirun --allow-run-as-root --oversubscribe -np "$np" lmp -in "$here/in.bench_hertz" \
     -var data bench.data -var rdie "$rdie" -var ztop "$ztop" -var steps "$steps" -log "lmp_$np.log" \
     -screen none)
  python3 - "$work/lmp_$np.log" "$grains" "$steps" "$np" <<'PY'
import json, re, sys
log, n, s, np_ = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
text = open(log).read()
loop = float(re.findall(r"Loop time of ([0-9.eE+-]+)", text)[-1])
mem = re.findall(r"Per MPI rank memory allocation \(min/avg/max\) = [0-9.]+ \| [0-9.]+ \| ([0-9.]+) Mbytes", text)
print(json.dumps({"peer": "lammps gran/hertz/history", "ranks": np_, "grains": n, "steps": s,
                  "ns_per_particle_step": loop * 1e9 / (n * s),
                  "max_rank_memory_MB": float(mem[-1]) if mem else None}))
PY
done
