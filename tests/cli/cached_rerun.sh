# A second run of the same manifest computes nothing.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"pipeline": "cached",
 "stages": {
   "pd":   {"kind": "util.sleep", "sweep": {"value": ["uniaxial", "triaxial", "ratio:0"]}},
   "each": {"kind": "util.sleep", "inputs": {"curve": "pd"}},
   "fit":  {"kind": "util.sleep", "inputs": {"curves": ["pd"]}, "params": {"value": 1}}}}
JSON
expect_exit 0 "$MPDEM" run m.json -j 2 --json
cp out first.json
expect_eq 7 "$(count computed first.json)" "first run computed"
expect_eq ok "$(jq -r .status first.json)" "first run status"
jq -e '.tasks[] | select(.stage == "each") | .key' first.json >/dev/null
[ -f m.lock.json ] || fail "no lock file"
expect_exit 0 "$MPDEM" run m.json -j 2 --json
expect_eq 7 "$(count cached out)" "second run cached"
expect_eq 0 "$(count computed out)" "second run computed"
# Same keys both times, and the labels carry the sweep coordinates.
expect_eq "$(jq -c '[.tasks[].key]' first.json)" "$(jq -c '[.tasks[].key]' out)" "keys"
jq -e '.tasks[] | select(.label == "each[value=ratio:0]")' out >/dev/null || fail "label each[value=ratio:0]"
expect_exit 0 "$MPDEM" plan m.json
contains out "7 tasks, 7 cached, 0 to compute"
# More threads than cores: a warning (OpenMP threads spin at barriers), and the run goes on.
cores=$(nproc)
expect_exit 0 "$MPDEM" run m.json -j 2 --threads-per-task "$cores" --json
contains err "mpdem: warning: -j 2 x --threads-per-task $cores = $((2 * cores)) threads on $cores cores"
expect_eq 7 "$(count cached out)" "oversubscribed rerun cached"
pass "cached rerun"
