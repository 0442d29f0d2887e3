# `mpdem bench engine` runs and reports its figures (a smoke test, not a timed assertion).
source "$(dirname "$0")/lib.sh" "$@"
expect_exit 0 "$MPDEM" bench engine --tasks 20 --plan-tasks 200 --json
for f in planning_seconds cold_run_seconds cached_rerun_seconds per_task_overhead_seconds; do
  jq -e ".$f > 0" out > /dev/null || fail "bench engine: $f"
done
expect_eq 20 "$(jq .cold_run_computed out)" "cold run computed every task"
expect_exit 2 "$MPDEM" bench
expect_exit 2 "$MPDEM" bench engine --tasks 0
# Every registered bench answers --help with its usage (exit 0) and a bad argument with what
# is wrong and the usage (exit 2).
names=$("$MPDEM" bench --help | sed -n 's/^benchmarks: //p' | tr -d ',')
[ -n "$names" ] || fail "bench --help lists no benchmarks"
for b in $names; do
  expect_exit 0 "$MPDEM" bench "$b" --help
  contains out "Usage: mpdem bench $b"
  expect_exit 2 "$MPDEM" bench "$b" --no-such-option
  contains err "--no-such-option"
  contains err "Usage: mpdem bench $b"
done
pass "bench engine"
