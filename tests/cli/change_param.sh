# Changing one parameter recomputes only that task and its dependents.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {
   "a":     {"kind": "util.sleep", "sweep": {"value": [1, 2]}},
   "b":     {"kind": "util.sleep", "inputs": {"in": "a"}},
   "c":     {"kind": "util.sleep", "inputs": {"in": ["a"]}},
   "d":     {"kind": "util.sleep", "params": {"value": "independent"}},
   "e":     {"kind": "util.sleep", "inputs": {"in": "d"}}}}
JSON
expect_exit 0 "$MPDEM" run m.json --json -j 2
expect_eq 7 "$(count computed out)" "first run"
# plan --explain names the resolved field that differs.
expect_exit 0 "$MPDEM" plan m.json --set d.milliseconds=1 --explain
contains out "params.milliseconds: 0 -> 1"
contains out "2 to compute"
expect_exit 0 "$MPDEM" run m.json --set d.milliseconds=1 --json
expect_eq 2 "$(count computed out)" "computed after changing d"
expect_eq '["d","e"]' "$(jq -c '[.tasks[] | select(.status == "computed") | .stage] | sort' out)" "recomputed stages"
# A label names the record of the most recent run that used it, even when that run reused an
# older record (d's original parameters are cached from the first run).
expect_exit 0 "$MPDEM" run m.json --json
key_d=$(jq -r '.tasks[] | select(.label == "d") | .key' out)
expect_exit 0 "$MPDEM" show d --json
expect_eq "$key_d" "$(jq -r .key out)" "show d after rerunning the original parameters"
# Changing a swept upstream recomputes it and everything downstream of it, nothing else.
sed -i 's/"value": \[1, 2\]/"value": [1, 3]/' m.json
expect_exit 0 "$MPDEM" run m.json --json
expect_eq '["a","b","c"]' "$(jq -c '[.tasks[] | select(.status == "computed") | .stage] | sort' out)" "recomputed after sweep change"
expect_eq 4 "$(count cached out)" "cached after sweep change"
# Number spelling, key order and whitespace do not change keys.
cat > m2.json <<'JSON'
{"stages": {"e": {"inputs": {"in": "d"}, "kind": "util.sleep"},
            "d": {"params": {"value": "independent", "milliseconds": 0.0e0}, "kind": "util.sleep"}}}
JSON
expect_exit 0 "$MPDEM" run m2.json --json
expect_eq 2 "$(count cached out)" "respelled manifest is cached"
pass "change param"
