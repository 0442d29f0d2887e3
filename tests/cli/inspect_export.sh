# show, export (csv, json, xdmf), stages, plan --json/--dot, status, gc.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {
   "pts": {"kind": "util.sleep", "params": {"points": 5, "value": 3.5}},
   "sum": {"kind": "util.sleep", "inputs": {"in": "pts"}}}}
JSON
expect_exit 0 "$MPDEM" plan m.json --dot
contains out "digraph mpdem"
contains out '[label="in"]'
expect_exit 0 "$MPDEM" plan m.json --json
expect_eq false "$(jq '.tasks[0].cached' out)" "plan before run"
expect_exit 0 "$MPDEM" run m.json --json
key=$(jq -r '.tasks[] | select(.stage == "pts") | .key' out)
expect_exit 0 "$MPDEM" show "${key:0:10}" --json
for f in key stage kind version params inputs summary files provenance file_sha256 data_sha256; do
  jq -e "has(\"$f\")" out > /dev/null || fail "show --json lacks $f"
done
expect_eq 3.5 "$(jq -r .summary.value out)" "summary"
expect_eq 64 "$(jq -r '.data_sha256 | length' out)" "data_sha256"
[ -n "$(jq -r .provenance.code_version out)" ] || fail "provenance code_version"
[ -n "$(jq -r .provenance.host out)" ] || fail "provenance host"
jq -e '.provenance.wall_seconds >= 0 and .provenance.cpu_seconds >= 0 and .provenance.threads >= 1' out > /dev/null || fail "provenance times"
expect_exit 0 "$MPDEM" show pts
contains out "$key"
expect_exit 2 "$MPDEM" show ffffffffffff
contains err "no recorded task matches"
# export json / csv
expect_exit 0 "$MPDEM" export "$key" --format json -o a.json
expect_eq '[5,3]' "$(jq -c '.datasets["points/position_m"].dims' a.json)" "json dims"
expect_exit 0 "$MPDEM" export "$key" --format csv --dataset points/position_m -o p.csv
expect_eq "position_m_0,position_m_1,position_m_2" "$(head -1 p.csv)" "csv header"
expect_eq 6 "$(wc -l < p.csv)" "csv rows"
expect_exit 0 "$MPDEM" export "$key" --format csv
contains out "dataset,row,column,value"
contains out "points/index,4,0,4"
# export xdmf: an .xmf beside a copy of the HDF5 file, one Grid per point set.
mkdir -p view
expect_exit 0 "$MPDEM" export "$key" --format xdmf -o view/pts.xmf
[ -f view/pts.h5 ] || fail "no HDF5 beside the xmf"
contains view/pts.xmf 'TopologyType="Polyvertex" NumberOfElements="5"'
contains view/pts.xmf 'pts.h5:/points/position_m'
contains view/pts.xmf 'AttributeType="Vector"'
contains view/pts.xmf 'Name="index" AttributeType="Scalar"'
# The copy is a valid HDF5 file that HDF5's own tools read.
require_tool h5ls hdf5-tools
h5ls -r view/pts.h5 > h5ls.txt || fail "h5ls cannot read view/pts.h5"
contains h5ls.txt "/points/position_m"
sum_key=$(jq -r '.tasks[] | select(.stage == "sum") | .key' "$WORK/m.lock.json")
expect_exit 2 "$MPDEM" export "$sum_key" --format xdmf -o view/none.xmf
contains err "declares no point sets"
# stages
expect_exit 0 "$MPDEM" stages --json
jq -e '."util.sleep".params | map(.name) | index("milliseconds")' out > /dev/null || fail "stages --json"
expect_exit 0 "$MPDEM" stages --markdown
contains out '### `util.sleep` (version 1)'
contains out '| `milliseconds` | integer | `0` | ms | >= 0'
expect_exit 0 "$MPDEM" stages
contains out "util.crash (v1)"
# status and gc
expect_exit 0 "$MPDEM" status --json
expect_eq 2 "$(jq .tasks_ok out)" "status"
touch "cache/artifacts/${key:0:2}/${key}.h5.999999.tmp"
expect_exit 0 "$MPDEM" gc --dry-run
contains out "would remove"
[ -f "cache/artifacts/${key:0:2}/${key}.h5.999999.tmp" ] || fail "dry run removed a file"
expect_exit 0 "$MPDEM" gc
contains out "unfinished temporary"
expect_absent "cache/artifacts/${key:0:2}/${key}.h5.999999.tmp" "gc left the temporary"
expect_exit 0 "$MPDEM" verify
pass "inspect and export"
