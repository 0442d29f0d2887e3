#!/usr/bin/env bash
# Builds the libFuzzer harnesses with clang (ASan + UBSan) in build-fuzz/ and runs each for
# SECONDS (default 60), seeded with the bad-input corpus, the shipped manifests and CSVs.
# A finding (crash, sanitizer report, a rejection that is not a one-line UserError) fails
# with the reproducer left in build-fuzz/findings/; add it to tests/bad_input/ once fixed.
#   bash tests/fuzz/run.sh [SECONDS]        (CI: 60; by hand: 600 or more)
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-60}
# clang and its runtime libraries (libFuzzer, sanitizers) from Debian, when missing.
need=()
for p in clang libclang-rt-dev; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || need+=("$p")
done
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi
build=build-fuzz
cmake -S tests/fuzz -B "$build" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo > "$build.configure.log" 2>&1 || { cat "$build.configure.log"; exit 1; }
cmake --build "$build" -j "$(nproc)"
mkdir -p "$build/findings"
run() {  # run NAME SEEDS...: fuzz for $seconds with a fresh corpus seeded from SEEDS
  local name=$1; shift
  local corpus="$build/corpus_$name"
  mkdir -p "$corpus"
  for s in "$@"; do cp "$s" "$corpus/" 2>/dev/null || true; done
  echo "fuzz: $name for $seconds s"
  set +e
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "$build/$name" -max_total_time="$seconds" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="$build/findings/$name-" -print_final_stats=1 "$corpus" 2>&1 | tail -25
  local rc=${PIPESTATUS[0]}
  set -e
  [ "$rc" = 0 ] || { echo "fuzz: $name found a problem (exit $rc): $(ls "$build/findings")"; exit 1; }
}
run fuzz_manifest tests/bad_input/manifests/*.json pipelines/*.json
run fuzz_csv tests/bad_input/csv/*.csv data/examples/*.csv
echo "fuzz: nothing found in $seconds s per harness"
