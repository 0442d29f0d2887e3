# Sourced by the side-by-side scripts (tests/bench/side_by_side.sh, tests/validate/lammps/
# run_bench.sh): how a kernel and its LAMMPS peer are put on the same cores. On a shared VM the
# cores deliver different throughput at times (engine/src/core_probe.cpp), so a one-thread run
# and the peer's one-rank run go on the same CPU, and two threads are bound one per core as
# `mpirun -np 2` binds its two ranks.
command -v taskset > /dev/null || { echo "$(basename "$0"): 'taskset' is missing: apt-get install util-linux" >&2; exit 2; }
mpirun_root=(mpirun --allow-run-as-root --oversubscribe)

# on_cores THREADS CPU COMMAND...: COMMAND with THREADS OpenMP threads' placement (1: on CPU).
on_cores() {
  local threads=$1 cpu=$2; shift 2
  if [ "$threads" = 1 ]; then taskset -c "$cpu" "$@"
  else OMP_PLACES=cores OMP_PROC_BIND=spread "$@"; fi
}

# mpirun_on_cores RANKS CPU COMMAND...: COMMAND under mpirun, one rank on CPU (mpirun and the
# rank inherit the affinity), more ranks bound by mpirun (one per core).
mpirun_on_cores() {
  local ranks=$1 cpu=$2; shift 2
  if [ "$ranks" = 1 ]; then taskset -c "$cpu" "${mpirun_root[@]}" --bind-to none -np 1 "$@"
  else "${mpirun_root[@]}" -np "$ranks" "$@"; fi
}
