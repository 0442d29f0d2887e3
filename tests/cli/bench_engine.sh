# `mpdem bench engine` runs and reports its figures (a smoke test, not a timed assertion).
source "$(dirname "$0")/lib.sh" "$@"
expect_exit 0 "$MPDEM" bench engine --tasks 20 --plan-tasks 200 --json
for f in planning_seconds cold_run_seconds cached_rerun_seconds per_task_overhead_seconds; do
  jq -e ".$f > 0" out > /dev/null || fail "bench engine: $f"
done
expect_eq 20 "$(jq .cold_run_computed out)" "cold run computed every task"
expect_exit 2 "$MPDEM" bench
expect_exit 2 "$MPDEM" bench engine --tasks 0
pass "bench engine"
