# The bad-input corpus: every input here must be refused with exit status 2 and one line on
# stderr naming where (file, JSON path or CSV line) and why, quoting at most ~80 characters of
# input, escaped; the cache of an earlier run must be left exactly as it was (every file's
# bytes). Cases are the committed files under manifests/ and csv/ (fuzzer findings are added
# there) and the generated ones below (too big or too special to commit).
#   bash tests/bad_input/run.sh build/bin/mpdem
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/../cli/lib.sh" "$@"

# A cache with results in it, and its fingerprint.
echo '{"stages": {"s": {"kind": "util.sleep", "sweep": {"value": [1, 2]}}}}' > good.json
expect_exit 0 "$MPDEM" run good.json -q
fingerprint() { (cd "$MPDEM_CACHE" && find . -type f -print0 | sort -z | xargs -0 sha256sum); }
fingerprint > cache.before

cases=0
# refuse FRAGMENT ARGS...: exit 2, one line on stderr containing FRAGMENT, at most 400 bytes,
# no raw control characters, the cache unchanged.
refuse() {
  local want=$1; shift
  cases=$((cases + 1))
  expect_exit 2 timeout 60 "$MPDEM" "$@"
  [ "$(wc -l < "$WORK/err")" = 1 ] || { head -c 2000 "$WORK/err"; fail "expected one line on stderr for: ${*:0:200}"; }
  [ -z "$want" ] || contains "$WORK/err" "$want"
  [ "$(wc -c < "$WORK/err")" -le 400 ] || fail "message longer than 400 bytes for: $*: $(head -c 300 "$WORK/err")"
  LC_ALL=C grep -q '[[:cntrl:]]' <(tr -d '\n' < "$WORK/err") && fail "raw control characters on stderr for: $*"
  fingerprint > cache.after
  cmp -s cache.before cache.after || fail "the cache changed for: $*"
  return 0
}

# ---- committed manifests: each names its expected message in "description" (DESCRIPTION_EXPECT: ...)
for m in "$HERE"/manifests/*.json; do
  want=$(grep -o 'EXPECT: [^"]*' "$m" | head -1 | sed 's/^EXPECT: //' || true)
  cp "$m" case.json
  refuse "$want" run case.json
done

# ---- committed CSVs, imported by a manifest beside them: EXPECT in their first comment line
for c in "$HERE"/csv/*.csv; do
  want=$(head -1 "$c" | sed -n 's/^# EXPECT: //p' || true)
  cp "$c" case.csv
  printf '{"stages": {"c": {"kind": "import.plate_curves", "params": {"file": "case.csv", "radius_m": 5e-4, "youngs_modulus_Pa": 5e9, "poisson_ratio": 0.4}}}}\n' > csv.json
  refuse "$want" run csv.json
done

# ---- generated: nesting, sizes, special files, options
deep() {  # deep N OPEN: N nested openers
  head -c "$1" /dev/zero | tr '\0' "$2"
}
{ printf '{"stages": {"a": {"kind": "util.sleep", "params": {"value": '; deep 50000 '['; } > nest.json
refuse "nested deeper than 64 levels" run nest.json
deep 100000 '{' | sed 's/{/{"a":/g' > nest2.json
refuse "nested deeper than 64 levels" run nest2.json
refuse "nested deeper than 64 levels" run good.json --set "s.value=$(deep 5000 '[')"
echo '{"stages": {"a": {"kind": "util.sleep", "params": {"value": 1e999}}}}' > big.json
refuse "stages.a.params.value: number out of range" run big.json
refuse "number out of range" run good.json --set s.value=1e999
refuse "number out of range" plan good.json --set "s.value=1$(head -c 100000 /dev/zero | tr '\0' 0)"
printf '{"stages": {"a": {"kind": "util.sleep", "params": {"milliseconds": 1%0400d}}}}\n' 0 > long.json
refuse "stages.a.params.milliseconds" run long.json
# 2000 x 2000 sweep: refused at once with the limit.
{ printf '{"stages": {"a": {"kind": "util.sleep", "sweep": {"value": ['; seq -s, 2000; printf '], "milliseconds": ['; seq -s, 2000; printf ']}}}}\n'; } > sweep.json
refuse "a plan may hold at most 100000 tasks" run sweep.json
# File parameters that are not regular files.
mkdir adir; mkfifo afifo
echo '{"stages": {"a": {"kind": "util.sleep", "params": {"file": "adir"}}}}' > f1.json
refuse "is a directory, not a regular file" run f1.json
echo '{"stages": {"a": {"kind": "util.sleep", "params": {"file": "/dev/zero"}}}}' > f2.json
refuse "is a device, not a regular file" run f2.json
echo '{"stages": {"a": {"kind": "util.sleep", "params": {"file": "afifo"}}}}' > f3.json
refuse "is a FIFO, not a regular file" run f3.json
# A file that is not a CSV: its content is not echoed.
printf 'root:x:0:0:secret-first-line:/root:/bin/bash\nsecond\n' > notcsv.txt
printf '{"stages": {"c": {"kind": "import.plate_curves", "params": {"file": "notcsv.txt", "radius_m": 5e-4, "youngs_modulus_Pa": 5e9, "poisson_ratio": 0.4}}}}\n' > passwd.json
refuse "notcsv.txt:1: expected the header" run passwd.json
grep -q "secret-first-line" err && fail "a file's content was echoed"
# A 10 MB field: one short line.
{ echo "case,step,plate,distance_m,force_N"; printf 'a,0,0,0.0005,'; head -c 10000000 /dev/zero | tr '\0' 7; echo; } > huge.csv
printf '{"stages": {"c": {"kind": "import.plate_curves", "params": {"file": "huge.csv", "radius_m": 5e-4, "youngs_modulus_Pa": 5e9, "poisson_ratio": 0.4}}}}\n' > huge.json
refuse "huge.csv:2: force_N" run huge.json
# A case name that is not UTF-8.
{ echo "case,step,plate,distance_m,force_N"; printf 'ab\xff\xfecd,0,0,0.0005,0\n'; } > utf.csv
printf '{"stages": {"c": {"kind": "import.plate_curves", "params": {"file": "utf.csv", "radius_m": 5e-4, "youngs_modulus_Pa": 5e9, "poisson_ratio": 0.4}}}}\n' > utf.json
refuse "utf.csv:2: case:" run utf.json
# A stage name with a NUL, and one with an escape sequence: refused, echoed escaped.
printf '{"stages": {"a\\u0000b": {"kind": "util.sleep"}}}\n' > nul.json
refuse 'stages.a\x00b: stage names may not' run nul.json
printf '{"stages": {"a\\u001b[31mred": {"kind": "util.sleep"}}}\n' > esc.json
refuse 'stages.a\x1b[31mred' run esc.json
# Names 100 kB long (kind, parameter, duplicate key, top-level key, choice): messages stay short.
K=$(head -c 100000 /dev/zero | tr '\0' k)
printf '{"stages": {"a": {"kind": "%s"}}}' "$K" > k1.json
refuse "stages.a.kind: unknown stage kind 'kkkk" run k1.json
printf '{"stages": {"a": {"kind": "util.sleep", "params": {"%s": 1}}}}' "$K" > k2.json
refuse "unknown parameter 'kkkk" run k2.json
printf '{"stages": {"a": {"kind": "util.sleep", "params": {"%s": 1, "%s": 2}}}}' "$K" "$K" > k3.json
refuse "duplicate key" run k3.json
printf '{"%s": 1, "stages": {}}' "$K" > k4.json
refuse "unknown key" run k4.json
printf '{"stages": {"a": {"kind": "util.crash", "params": {"mode": "%s"}}}}' "$K" > k5.json
refuse "is not one of: abort, segfault" run k5.json
printf '{"stages": {"a": {"kind": "util.sleep", "inputs": {"x": "%s"}}}}' "$K" > k6.json
refuse "unknown input stage 'kkkk" run k6.json
# Stage parameters given on the command line against a committed pipeline.
refuse "stages.predict.params.strain_window (from --set predict.strain_window): need min < max" \
  run "$HERE/../../pipelines/elastic_fit.json" --set 'predict.strain_window=[0.3,0.1]'
refuse "stages.fit.params.starts" run "$HERE/../../pipelines/elastic_fit.json" --set fit.starts=0
# Options.
for t in inf 1e300 nan -1; do refuse "--task-timeout" run good.json --task-timeout "$t"; done
refuse "--cache: an empty path is not a cache directory" run good.json --cache ''
refuse "an empty path is not a cache directory" verify --cache ''

echo "refused with exit 2, one line, cache unchanged: $cases cases"
pass "bad-input corpus"
