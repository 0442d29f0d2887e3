# gc and run exclude each other: gc while a run is in progress changes nothing (exit 2, says
# why); the run's results all survive; gc works once the run has finished.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {"s": {"kind": "util.sleep", "params": {"milliseconds": 200}, "sweep": {"value": [1, 2, 3, 4, 5, 6, 7, 8]}}}}
JSON
"$MPDEM" run m.json -j 2 -q --json > run.json 2> run.err &
pid=$!
wait_for_results 1 600 0.05 || fail "the run recorded nothing"
tries=0
while kill -0 "$pid" 2>/dev/null; do
  set +e
  "$MPDEM" gc > gc.out 2> gc.err
  rc=$?
  set -e
  case "$rc" in
    2) contains gc.err "is in use by a run in progress"
       [ -s gc.out ] && fail "gc refused but printed removals: $(cat gc.out)"
       tries=$((tries + 1)) ;;
    0) ;;  # the run released the cache (it has recorded everything) before gc started
    *) fail "gc exited $rc: $(cat gc.err)" ;;
  esac
  sleep 0.1
done
wait "$pid" || fail "the run failed: $(cat run.err)"
[ "$tries" -ge 1 ] || fail "gc never ran while the run was in progress"
expect_eq 8 "$(count computed run.json)" "computed by the run"
expect_exit 0 "$MPDEM" verify
contains out "8 artifacts checked, 0 bad"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 8 "$(count cached out)" "every result kept"
expect_exit 0 "$MPDEM" gc
contains out "gc: removed 0 files"
pass "gc during a run"
