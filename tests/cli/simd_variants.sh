# The DEM kernel gives the same data in every SIMD variant (MPDEM_SIMD lowers the level: baseline
# x86-64, AVX2, AVX-512), so a CI machine without AVX-512 computes what this one does; a level the
# CPU lacks, or another word, is refused with exit 2. A variant this CPU cannot run is not
# compared: the test then says which and ends with status 77, which CTest reports as skipped,
# so that a run on such a CPU shows as incomplete.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"pipeline": "simd",
 "stages": {
   "packing": {"kind": "validate.packing", "params": {"grains": 150, "aspect_ratio": 0.8, "fill_fraction": 0.45}},
   "dem": {"kind": "validate.die_compaction", "inputs": {"packing": "packing"},
           "params": {"max_axial_stress_Pa": 20e6, "output_every": 50, "snapshots": 2,
                      "ram_speed_m_per_s": 1.0, "inertial_number_target": 5e-3}}}}
JSON
levels=(baseline) missing=()
if grep -qw avx2 /proc/cpuinfo; then levels+=(avx2); else missing+=(avx2); fi
if grep -qw avx512f /proc/cpuinfo; then levels+=(avx512); else missing+=(avx512); fi
for level in "${levels[@]}"; do
  MPDEM_SIMD=$level expect_exit 0 "$MPDEM" run m.json -j 1 --threads-per-task 1 --cache "cache-$level" --lock "$level.lock.json" -q
  jq -r '.tasks[] | select(.label == "dem") | .data_sha256' "$level.lock.json" > "$level.sha"
  [ -s "$level.sha" ] || fail "no data_sha256 for dem in $level.lock.json"
  expect_eq "$(cat baseline.sha)" "$(cat "$level.sha")" "data_sha256 with MPDEM_SIMD=$level"
done
MPDEM_SIMD=sse9 expect_exit 2 "$MPDEM" run m.json --cache cache-bad -q
contains err "MPDEM_SIMD=sse9: expected baseline, avx2 or avx512"
if ! grep -qw avx512f /proc/cpuinfo; then
  MPDEM_SIMD=avx512 expect_exit 2 "$MPDEM" run m.json --cache cache-bad -q
  contains err "MPDEM_SIMD=avx512: this CPU runs at most"
fi
pass "same data_sha256 with MPDEM_SIMD=${levels[*]}"
if [ "${#missing[@]}" -gt 0 ]; then
  echo "SKIPPED: MPDEM_SIMD=${missing[*]} not compared: this CPU does not run the variant(s)"
  exit 77
fi
