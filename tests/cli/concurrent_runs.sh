# Two concurrent runs of the same manifest compute each task exactly once and both succeed.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {
   "s":   {"kind": "util.sleep", "params": {"milliseconds": 250}, "sweep": {"value": [1, 2, 3, 4, 5, 6]}},
   "all": {"kind": "util.sleep", "params": {"milliseconds": 100}, "inputs": {"in": ["s"]}}}}
JSON
"$MPDEM" run m.json -j 2 --json --lock one.lock.json > one.json 2> one.err &
p1=$!
"$MPDEM" run m.json -j 2 --json --lock two.lock.json > two.json 2> two.err &
p2=$!
s1=0; s2=0
wait "$p1" || s1=$?
wait "$p2" || s2=$?
if [ "$s1" != 0 ] || [ "$s2" != 0 ]; then echo "--- first run"; cat one.err; echo "--- second run"; cat two.err; fi
expect_eq 0 "$s1" "first run exit"
expect_eq 0 "$s2" "second run exit"
computed=$(( $(count computed one.json) + $(count computed two.json) ))
expect_eq 7 "$computed" "tasks computed over both runs"
expect_eq 7 "$(( $(count computed one.json) + $(count cached one.json) ))" "first run complete"
expect_eq 7 "$(( $(count computed two.json) + $(count cached two.json) ))" "second run complete"
expect_eq "$(jq -c '[.tasks[].key]' one.json)" "$(jq -c '[.tasks[].key]' two.json)" "same keys"
expect_exit 0 "$MPDEM" verify
# Runs that open a new cache at the same moment all set it up (SQLite answers some of those
# races with "database is locked" at once; the cache retries them): 6 at once, 15 times.
cat > quick.json <<'JSON'
{"stages": {"s": {"kind": "util.sleep", "params": {"milliseconds": 1}}}}
JSON
for round in $(seq 15); do
  export MPDEM_CACHE="$WORK/fresh$round"
  pids=()
  for k in 1 2 3 4 5 6; do
    "$MPDEM" run quick.json --lock "q$k.lock.json" > "q$k.out" 2> "q$k.err" &
    pids+=($!)
  done
  for k in 0 1 2 3 4 5; do
    wait "${pids[$k]}" || { cat "q$((k + 1)).err"; fail "round $round: run $((k + 1)) on a fresh cache failed"; }
  done
done
pass "concurrent runs"
