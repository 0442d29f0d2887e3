# A flipped byte in an artifact is caught by verify and recomputed after --repair.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {"s": {"kind": "util.sleep", "params": {"points": 50}, "sweep": {"value": [1, 2, 3]}}}}
JSON
expect_exit 0 "$MPDEM" run m.json --json
key=$(jq -r '.tasks[1].key' out)
expect_exit 0 "$MPDEM" verify
file="cache/artifacts/${key:0:2}/${key}.h5"
[ -f "$file" ] || fail "artifact $file missing"
size=$(stat -c %s "$file")
off=$(( size / 2 ))
b=$(od -An -tu1 -j "$off" -N1 "$file" | tr -d ' ')
printf "\\$(printf %03o $(( 255 - b )))" | dd of="$file" bs=1 seek="$off" conv=notrunc status=none
expect_exit 1 "$MPDEM" verify
contains out "BAD ${key:0:12}"
contains out "file_sha256 mismatch"
expect_exit 0 "$MPDEM" verify --repair
contains out "removed ${key:0:12}"
expect_absent "$file" "bad artifact not removed"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 1 "$(count computed out)" "recomputed after repair"
expect_eq "$key" "$(jq -r '.tasks[] | select(.status == "computed") | .key' out)" "the repaired task"
expect_exit 0 "$MPDEM" verify
contains out "3 artifacts checked, 0 bad"
pass "verify and repair"
