# SIGKILL at random moments of a small multi-task run (20 times): each rerun finishes with
# results equal to a clean run's (data_sha256 of every task) and verify passes.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {
   "s":   {"kind": "util.sleep", "params": {"milliseconds": 40, "points": 300}, "sweep": {"value": [1, 2, 3, 4, 5, 6]}},
   "t":   {"kind": "util.sleep", "params": {"milliseconds": 20}, "inputs": {"in": "s"}},
   "all": {"kind": "util.sleep", "inputs": {"in": ["t"]}}}}
JSON
digests() {  # digests JSONFILE CACHE: "key data_sha256" of each task of a run, sorted
  jq -r '.tasks[].key' "$1" | sort > "$1.keys"
  sqlite3 "$2/index.sqlite" "SELECT key || ' ' || data_sha256 FROM tasks WHERE status = 'ok' ORDER BY key" |
    join - "$1.keys"
}
MPDEM_CACHE="$WORK/clean" "$MPDEM" run m.json -j 2 --json --lock clean.lock.json > clean.json 2> /dev/null
digests clean.json "$WORK/clean" > clean.digests
[ "$(wc -l < clean.digests)" = 13 ] || fail "clean run: $(cat clean.digests)"
RANDOM=20220  # reproducible kill times
killed_mid=0
for i in $(seq 20); do
  cache="$WORK/c$i"
  # A random point: once a random number of results is recorded (0-12 of 13), then a random
  # 0-49 ms more (polling, so that a slow machine only makes the test slower).
  target=$(( RANDOM % 13 )); extra=$(( RANDOM % 50 ))
  MPDEM_CACHE="$cache" "$MPDEM" run m.json -j 2 -q --lock "k$i.lock.json" > /dev/null 2>&1 &
  pid=$!
  while kill -0 "$pid" 2>/dev/null; do
    n=$(sqlite3 "$cache/index.sqlite" "SELECT count(*) FROM tasks WHERE status = 'ok'" 2>/dev/null || echo 0)
    [ "${n:-0}" -ge "$target" ] && break
    sleep 0.01
  done
  sleep "$(printf '0.%03d' "$extra")"
  if kill -9 "$pid" 2>/dev/null; then killed_mid=$((killed_mid + 1)); fi
  wait "$pid" 2>/dev/null || true
  MPDEM_CACHE="$cache" expect_exit 0 "$MPDEM" run m.json -j 2 --json --lock "k$i.lock.json"
  cp out "rerun$i.json"
  digests "rerun$i.json" "$cache" > "k$i.digests"
  cmp -s clean.digests "k$i.digests" || { diff clean.digests "k$i.digests"; fail "kill $i (after $target results + $extra ms): results differ from a clean run"; }
  MPDEM_CACHE="$cache" expect_exit 0 "$MPDEM" verify
  contains out "13 artifacts checked, 0 bad"
done
[ "$killed_mid" -ge 1 ] || fail "no kill hit a running run"
echo "kills that hit a running run: $killed_mid of 20"
pass "random SIGKILLs"
