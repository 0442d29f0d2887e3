#!/usr/bin/env bash
# Side-by-side benchmark: mpdem's DEM kernel vs LAMMPS gran/hertz/history on the same packing.
# Usage: tests/validate/lammps/run_bench.sh MPDEM_EXE GRAINS STEPS [CPU]
# Prints one JSON line per run: mpdem at 1 and 2 threads, LAMMPS at 1 and 2 MPI ranks; on a CPU
# whose default variant is AVX-512, also mpdem's AVX2 variant (MPDEM_SIMD=avx2) at 1 and 2 threads,
# in the same round beside the same LAMMPS runs.
#
# Both codes run on the same cores (tests/bench/pinning.sh): the one-thread run and the one-rank
# run on CPU (default 0, the core `mpirun -np 1` binds its rank to), the two-thread run with its
# OpenMP threads bound one per core as mpirun binds its two ranks. An unpinned run would compare
# whichever core the scheduler chose against the peer's core 0.
set -euo pipefail
exe=${1:?mpdem executable}; grains=${2:-10000}; steps=${3:-200}; cpu=${4:-0}
case "$cpu" in ''|*[!0-9]*) echo "run_bench.sh: CPU must be a CPU number, got '$cpu'" >&2; exit 2 ;; esac
here=$(cd "$(dirname "$0")" && pwd)
source "$here/../../bench/pinning.sh"  # on_cores, mpirun_on_cores
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
on_cores 1 "$cpu" "$exe" bench dem --grains "$grains" --steps "$steps" --threads 1 --json \
  --write-lammps "$work/bench.data" | tee "$work/mpdem_1.json"
on_cores 2 "$cpu" "$exe" bench dem --grains "$grains" --steps "$steps" --threads 2 --json
variant=$(python3 -c "import json;print(json.load(open('$work/mpdem_1.json'))['simd_variant'])")
if [ "$variant" = avx512 ]; then
  for t in 1 2; do
    on_cores "$t" "$cpu" env MPDEM_SIMD=avx2 "$exe" bench dem --grains "$grains" --steps "$steps" --threads "$t" --json
  done
fi
rdie=$(python3 -c "import json;print(json.load(open('$work/mpdem_1.json'))['die_radius_m'])")
ztop=$(python3 -c "import json;print(json.load(open('$work/mpdem_1.json'))['ram_z_m'])")
for np in 1 2; do
  (cd "$work" && mpirun_on_cores "$np" "$cpu" lmp -in "$here/in.bench_hertz" \
     -var data bench.data -var rdie "$rdie" -var ztop "$ztop" -var steps "$steps" -log "lmp_$np.log" \
     -screen none)
  python3 - "$work/lmp_$np.log" "$grains" "$steps" "$np" "$([ "$np" = 1 ] && echo "$cpu" || echo 0-1)" <<'PY'
import json, re, sys
log, n, s, np_, cpus = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
text = open(log).read()
loop = float(re.findall(r"Loop time of ([0-9.eE+-]+)", text)[-1])
mem = re.findall(r"Per MPI rank memory allocation \(min/avg/max\) = [0-9.]+ \| [0-9.]+ \| ([0-9.]+) Mbytes", text)
print(json.dumps({"peer": "lammps gran/hertz/history", "ranks": np_, "grains": n, "steps": s,
                  "ns_per_particle_step": loop * 1e9 / (n * s), "cpus": cpus,
                  "max_rank_memory_MB": float(mem[-1]) if mem else None}))
PY
done
