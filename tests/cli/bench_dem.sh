# `mpdem bench dem` reports the issue's figures and where the time goes (a smoke test of the
# JSON, not a timed assertion): the per-pass split adds up to at most the total.
source "$(dirname "$0")/lib.sh" "$@"
expect_exit 0 "$MPDEM" bench dem --grains 2000 --steps 20 --threads 2 --json
for f in grains contacts ns_per_particle_step peak_rss_bytes array_bytes_per_grain; do
  jq -e ".$f > 0" out > /dev/null || fail "bench dem: $f"
done
expect_eq 2000 "$(jq .grains out)" "grains"
jq -e '.coordination >= 6' out > /dev/null || fail "bench dem: the packing is not dense"
jq -e '.listed_pairs >= .contacts' out > /dev/null || fail "bench dem: fewer listed pairs than contacts"
for p in neighbours strains law pairs grains; do
  jq -e ".ns_per_particle_step_by_pass.$p >= 0" out > /dev/null || fail "bench dem: pass $p"
done
jq -e '([.ns_per_particle_step_by_pass[]] | add) <= .ns_per_particle_step * 1.0001' out \
  > /dev/null || fail "bench dem: the passes take longer than the whole step"
jq -e '.ns_per_particle_step_by_pass.law > 0 and .ns_per_particle_step_by_pass.pairs > 0' out \
  > /dev/null || fail "bench dem: law and pair passes timed"
# The core probe: the CPUs the bench may run on, the one it ended on, what that core delivered
# (the side-by-side script pins mpdem and LAMMPS to the same CPU and reports it).
jq -e '.core.scalar_add_ns > 0 and .core.cpu >= 0 and (.core.allowed_cpus | length) > 0' out \
  > /dev/null || fail "bench dem: core probe"
# Every figure names where it comes from: the kind of CPU (as /proc/cpuinfo gives it) and the
# kernel's SIMD variant in use, which MPDEM_SIMD lowers.
expect_eq "$(grep -m1 '^cpu family' /proc/cpuinfo | sed 's/.*: //')" "$(jq .core.cpu_kind.family out)" "core.cpu_kind.family"
expect_eq "$(grep -m1 '^model name' /proc/cpuinfo | sed 's/.*: //')" "$(jq -r .core.cpu_kind.model_name out)" "core.cpu_kind.model_name"
jq -e '(.cpu_kind | test("family [0-9]+ model [0-9]+")) and (.simd_variant | IN("avx512", "avx2", "scalar"))' out \
  > /dev/null || fail "bench dem: cpu_kind and simd_variant"
if grep -qw avx2 /proc/cpuinfo; then
  expect_exit 0 env MPDEM_SIMD=avx2 "$MPDEM" bench dem --grains 500 --steps 2 --json
  expect_eq '"avx2"' "$(jq .simd_variant out)" "simd_variant with MPDEM_SIMD=avx2"
fi
expect_exit 0 env MPDEM_SIMD=baseline "$MPDEM" bench dem --grains 500 --steps 2 --json
expect_eq '"scalar"' "$(jq .simd_variant out)" "simd_variant with MPDEM_SIMD=baseline"
expect_exit 0 "$MPDEM" bench pd --json
jq -e '(.cpu_kind | test("family [0-9]+ model [0-9]+")) and (.simd_variant | length > 0)' out \
  > /dev/null || fail "bench pd: cpu_kind and simd_variant"
# The heap in transparent huge pages (engine UseHugePageHeap) unless MPDEM_HUGE_PAGES=0.
jq -e '.huge_page_heap | type == "boolean"' out > /dev/null || fail "bench dem: huge_page_heap"
expect_exit 0 env MPDEM_HUGE_PAGES=0 "$MPDEM" bench dem --grains 500 --steps 2 --json
expect_eq false "$(jq .huge_page_heap out)" "huge_page_heap with MPDEM_HUGE_PAGES=0"
expect_exit 2 "$MPDEM" bench dem --grains 0
expect_exit 0 taskset -c 0 "$MPDEM" bench dem --grains 500 --steps 2 --json
expect_eq '"0"' "$(jq .core.allowed_cpus out)" "core.allowed_cpus when pinned to CPU 0"
expect_eq 0 "$(jq .core.cpu out)" "core.cpu when pinned to CPU 0"
run_bench="$(dirname "$0")/../validate/lammps/run_bench.sh"
expect_exit 2 bash "$run_bench" "$MPDEM" 500 2 first
contains "$WORK/err" "CPU must be a CPU number, got 'first'"
# The side-by-side script's round count (make bench BENCH_ARGS="--rounds N") is checked first.
side_by_side="$(dirname "$0")/../bench/side_by_side.sh"
for bad in 0 -1 two; do
  expect_exit 2 bash "$side_by_side" "$MPDEM" --rounds "$bad"
  contains "$WORK/err" "--rounds needs a positive integer, got '$bad'"
done
# The side-by-side comparison runs mpdem's one-thread run and LAMMPS's one-rank run on the same
# CPU, round r on CPU (r - 1) mod nproc, and reports the ratio per CPU. LAMMPS and mpirun are
# dependencies (cmake/install-deps.sh): without them the comparison is not checked, so fail.
require_tool lmp lammps
require_tool mpirun openmpi-bin
expect_exit 0 bash "$side_by_side" "$MPDEM" --quick --rounds 2 --json "$WORK/raw.jsonl"
cp "$WORK/out" "$WORK/table"
contains "$WORK/table" "DEM, one thread and one rank on the same CPU, by CPU: CPU 0: 1 round(s)"
last_cpu=$(( $(nproc) > 1 ? 1 : 0 ))
for round in 1 2; do
  cpu=$(( (round - 1) % $(nproc) ))
  expect_eq "\"$cpu\"" "$(jq -s "map(select(.kernel == \"dem\" and .round == $round and .threads == 1))[0].core.allowed_cpus" "$WORK/raw.jsonl")" \
    "round $round: the one-thread mpdem run pinned to CPU $cpu"
  expect_eq "\"$cpu\"" "$(jq -s "map(select(.kernel == \"dem\" and .round == $round and .ranks == 1))[0].cpus" "$WORK/raw.jsonl")" \
    "round $round: the one-rank LAMMPS run on CPU $cpu"
done
contains "$WORK/table" "CPU $last_cpu: 1 round(s)"
# On a CPU whose default DEM variant is AVX-512 each round also measures the AVX2 variant at one
# and two threads beside the same LAMMPS runs, and the table reports it.
default_variant=$(jq -rs 'map(select(.kernel == "dem" and .threads == 1))[0].simd_variant' "$WORK/raw.jsonl")
avx2_runs=$(jq -s 'map(select(.kernel == "dem" and .simd_variant == "avx2")) | length' "$WORK/raw.jsonl")
if [ "$default_variant" = avx512 ]; then
  expect_eq 4 "$avx2_runs" "AVX2 runs in 2 rounds at 1 and 2 threads"
  contains "$WORK/table" "| DEM (SIMD variant avx2), 2000 grains"
else
  expect_eq 0 "$avx2_runs" "no extra AVX2 runs when the default variant is $default_variant"
fi
pass "bench dem"
