#!/bin/bash
# Example Slurm batch script: run an mpdem pipeline on several nodes with the MPI executor.
#   sbatch pipelines/slurm/mpdem_mpi.sbatch [MANIFEST]
# Rank 0 plans, schedules and alone writes the cache index; every other rank is a worker
# that computes one task at a time (in a forked child) with THREADS OpenMP threads.
# Adjust the resources below: ranks x threads per node must not exceed the cores of a node,
# and one rank in the whole job (rank 0) only schedules.
#SBATCH --job-name=mpdem
#SBATCH --nodes=4
#SBATCH --ntasks-per-node=8          # MPI ranks per node
#SBATCH --cpus-per-task=4            # cores per rank = --threads-per-task below
#SBATCH --time=04:00:00
#SBATCH --output=mpdem-%j.out
set -euo pipefail

MANIFEST=${1:-pipelines/mcc.json}
THREADS=${SLURM_CPUS_PER_TASK:-1}
MPDEM=${MPDEM:-$PWD/build/bin/mpdem}

# The cache must be on a filesystem every node sees at the same path (artifacts are written
# by the workers, read by their downstream tasks on other nodes, and recorded by rank 0).
export MPDEM_CACHE=${MPDEM_CACHE:-$PWD/.mpdem}
mkdir -p "$MPDEM_CACHE"

# One thread budget for OpenMP inside each task; keep MPI's own binding from pinning a
# rank (and the task it forks) to a single core.
export OMP_NUM_THREADS=$THREADS
export OMP_PROC_BIND=false

# --enable-recovery: a rank that dies (node failure, OOM kill) does not abort the job; its
# task is recorded as failed after --mpi-worker-timeout seconds and the run goes on; at the
# end the surviving ranks leave without MPI_Finalize (it would wait for the lost rank).
# Open MPI 4.1 then returns 0 from mpirun whatever the ranks returned (rank 0 exits 1), so
# the script reads the run's status from --json. Without it, a lost rank aborts the job; rank 0 stops cleanly and a rerun
# resumes from what was published.
mpirun --enable-recovery --bind-to none \
  "$MPDEM" run "$MANIFEST" --executor mpi --threads-per-task "$THREADS" \
  --mpi-worker-timeout 120 --json > "mpdem-run-$SLURM_JOB_ID.json"

status=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['status'])" "mpdem-run-$SLURM_JOB_ID.json")
echo "mpdem run: $status (lock beside $MANIFEST, report: mpdem report ${MANIFEST%.json}.lock.json -o report/)"
[ "$status" = ok ]
