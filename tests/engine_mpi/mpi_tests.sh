#!/usr/bin/env bash
# MPI executor tests (docs/design.md §7.5).
# Usage: mpi_tests.sh CASE; env MPIEXEC, DRIVER (mpi_run_driver).
# Each case works in a fresh temporary directory and compares JSON run reports with python3.
set -euo pipefail
case_name=$1
source "$(cd "$(dirname "$0")/../lib" && pwd)/checks.sh"
work=$(mktemp -d /tmp/mpdem-mpi-test-XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work"
mpirun_args=(--oversubscribe -np 3)
if [ "$(id -u)" -eq 0 ]; then mpirun_args=(--allow-run-as-root "${mpirun_args[@]}"); fi

# Without --enable-recovery mpirun returns rank 0's exit status (with it, Open MPI 4.1 always
# returns 0, so the killed-worker case reads the status from the JSON report).
run_mpi() {  # run_mpi MANIFEST CACHE OUT [extra driver args]; prints the exit status
  local m=$1 c=$2 out=$3
  shift 3
  local rc=0
  "$MPIEXEC" "${mpirun_args[@]}" "$DRIVER" "$m" --cache "$c" --executor mpi "$@" \
    >"$out" 2>"$out.err" || rc=$?
  echo "$rc"
}
run_local() {
  local m=$1 c=$2 out=$3
  shift 3
  local rc=0
  "$DRIVER" "$m" --cache "$c" -j 2 "$@" >"$out" 2>"$out.err" || rc=$?
  echo "$rc"
}
# Same labels, keys, statuses and data_sha256 in two run reports.
same_results() {
  python3 - "$1" "$2" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
ta = {t["label"]: t for t in a["tasks"]}
tb = {t["label"]: t for t in b["tasks"]}
assert ta.keys() == tb.keys(), (sorted(ta), sorted(tb))
for label in ta:
    for f in ("key", "status", "data_sha256"):
        assert ta[label][f] == tb[label][f], (label, f, ta[label][f], tb[label][f])
    assert ta[label]["status"] == "computed", (label, ta[label]["status"])
# Computed on worker ranks, not by the scheduling rank.
pids = {t["host_pid"] for t in b["tasks"]}
assert b["scheduler_pid"] not in pids
print("identical:", len(ta), "tasks")
PY
}

# busy_rank MPIRUN_PID RANK: the pid of rank RANK's process (under its status wrapper) once it
# has forked its first task's process; empty if that does not happen within 60 s.
busy_rank() {
  local pid=$1 want=$2 victim="" w rank
  for _ in $(seq 1 600); do
    for w in $(pgrep -P "$pid"); do
      if tr '\0' '\n' <"/proc/$w/environ" 2>/dev/null | grep -qx "OMPI_COMM_WORLD_RANK=$want"; then
        rank=$(pgrep -P "$w" || true)
        if [ -n "$rank" ] && pgrep -P "$rank" >/dev/null; then victim=$rank; fi
      fi
    done
    [ -z "$victim" ] || break
    sleep 0.1
  done
  echo "$victim"
}

# wait_for FILE SECONDS: until FILE exists and is not empty.
wait_for() {
  for _ in $(seq 1 $(( $2 * 10 ))); do
    if [ -s "$1" ]; then return 0; fi
    sleep 0.1
  done
  return 1
}

# A wrapper for each rank that records its exit status in rankN.status (mpirun with
# --enable-recovery returns 0 whatever the ranks return).
rank_status=(bash -c 'rc=0; "$@" || rc=$?; echo "$rc" >"rank$OMPI_COMM_WORLD_RANK.status"; exit "$rc"' rank-status)

case "$case_name" in
same_as_local_sleep)
  cat >m.json <<'J'
{"pipeline": "mpi-sleep", "stages": {
  "a": {"kind": "util.sleep", "params": {"milliseconds": 100}, "sweep": {"value": [1, 2, 3, 4, 5, 6]}},
  "b": {"kind": "util.sleep", "params": {"milliseconds": 50}, "inputs": {"up": "a"}},
  "c": {"kind": "util.sleep", "inputs": {"all": ["b"]}, "params": {"value": "fan-in"}}}}
J
  [ "$(run_local m.json local local.json)" = 0 ] || { cat local.json.err; exit 1; }
  rc=$(run_mpi m.json mpi mpi.json)
  [ "$rc" = 0 ] || { echo "mpi run exit $rc"; cat mpi.json.err; exit 1; }
  same_results local.json mpi.json
  # A rerun on MPI computes nothing.
  [ "$(run_mpi m.json mpi mpi2.json)" = 0 ]
  python3 -c "import json;t=json.load(open('mpi2.json'))['tasks'];assert all(x['status']=='cached' for x in t),t"
  ;;
same_as_local_pd)
  cat >m.json <<'J'
{"pipeline": "mpi-pd", "stages": {
  "pd": {"kind": "pd.plate_confinement",
         "params": {"nodes_across": 4, "steps": 2, "max_strain": 0.02, "yield_stress_Pa": 0},
         "sweep": {"case": ["uniaxial", "triaxial", "ratio:0.5"]}}}}
J
  [ "$(run_local m.json local local.json --threads-per-task 1)" = 0 ] || { cat local.json.err; exit 1; }
  rc=$(run_mpi m.json mpi mpi.json --threads-per-task 2)
  [ "$rc" = 0 ] || { echo "mpi run exit $rc"; cat mpi.json.err; exit 1; }
  same_results local.json mpi.json
  ;;
crash_fails_alone)
  cat >m.json <<'J'
{"pipeline": "mpi-crash", "stages": {
  "ok": {"kind": "util.sleep", "params": {"milliseconds": 100}, "sweep": {"value": [1, 2, 3, 4]}},
  "boom": {"kind": "util.crash", "params": {"mode": "segfault"}},
  "after": {"kind": "util.sleep", "inputs": {"x": "boom"}}}}
J
  rc=$(run_mpi m.json mpi mpi.json)
  [ "$rc" = 1 ] || { echo "expected exit 1, got $rc"; cat mpi.json.err; exit 1; }
  python3 - <<'PY'
import json
t = {x["label"]: x for x in json.load(open("mpi.json"))["tasks"]}
assert t["boom"]["status"] == "failed" and "signal 11" in t["boom"]["error"], t["boom"]
assert t["after"]["status"] == "skipped", t["after"]
for k in ("ok[value=1]", "ok[value=2]", "ok[value=3]", "ok[value=4]"):
    assert t[k]["status"] == "computed", t[k]
print("crash failed alone:", t["boom"]["error"])
PY
  ;;
killed_worker_then_rerun)
  cat >m.json <<'J'
{"pipeline": "mpi-kill", "stages": {
  "s": {"kind": "util.sleep", "params": {"milliseconds": 1500}, "sweep": {"value": [1, 2, 3, 4, 5, 6]}}}}
J
  "$MPIEXEC" "${mpirun_args[@]}" --enable-recovery "${rank_status[@]}" \
    "$DRIVER" m.json --cache mpi --executor mpi --mpi-worker-timeout 3 >run1.json 2>run1.err &
  mpirun_pid=$!
  # Kill worker rank 1 (the rank process under its wrapper, not its task's child) while it
  # computes its first task: once it has forked that task's process. (Killed earlier, inside
  # MPI_Init, it would leave the other ranks waiting there: the start_timeout case.)
  victim=$(busy_rank "$mpirun_pid" 1)
  [ -n "$victim" ] || { echo "worker rank 1 never started a task within 60 s"; cat run1.err; kill "$mpirun_pid"; exit 1; }
  kill -9 "$victim"
  wait "$mpirun_pid" || true
  python3 -c "import json,sys; s=json.load(open('run1.json'))['status']; sys.exit(s!='failed')" ||
    { echo "expected status failed after losing a worker"; cat run1.json run1.err; exit 1; }
  # Rank 0 exits non-zero and the surviving worker normally; stderr names the lost task.
  [ "$(cat rank0.status)" = 1 ] && [ "$(cat rank2.status)" = 0 ] ||
    { echo "exit statuses: rank 0 $(cat rank0.status), rank 2 $(cat rank2.status)"; cat run1.err; exit 1; }
  python3 - <<'PY'
import json
failed = [x["label"] for x in json.load(open("run1.json"))["tasks"] if x["status"] == "failed"]
err = open("run1.err").read().splitlines()
assert len(failed) == 1 and any(failed[0] in l and "rank 1 lost" in l for l in err), (failed, err)
PY
  rc2=$(run_mpi m.json mpi run2.json)
  [ "$rc2" = 0 ] || { echo "rerun exit $rc2"; cat run2.json.err; exit 1; }
  python3 - <<'PY'
import json
r1 = {x["label"]: x for x in json.load(open("run1.json"))["tasks"]}
r2 = {x["label"]: x for x in json.load(open("run2.json"))["tasks"]}
failed = [l for l, x in r1.items() if x["status"] == "failed"]
assert len(failed) == 1 and "lost" in r1[failed[0]]["error"], r1
computed_twice = [l for l in r1 if r1[l]["status"] == "computed" and r2[l]["status"] == "computed"]
assert not computed_twice, computed_twice
for l in r1:
    want = "computed" if r1[l]["status"] != "computed" else "cached"
    assert r2[l]["status"] == want, (l, r1[l]["status"], r2[l]["status"])
print("lost:", failed[0], "->", r1[failed[0]]["error"], "; rerun computed only it")
PY
  ;;
start_timeout)
  # Rank 1 ends before MPI_Init (as a rank killed during start-up): under --enable-recovery
  # the other ranks would wait in MPI_Init forever. With --mpi-start-timeout 3 each gives up
  # with a message naming the call and its rank. (The outer timeout only turns a hang into a
  # failure of this test.)
  cat >m.json <<'J'
{"pipeline": "mpi-start", "stages": {"s": {"kind": "util.sleep", "params": {"milliseconds": 10}}}}
J
  rc=0
  timeout 120 "$MPIEXEC" "${mpirun_args[@]}" --enable-recovery \
    bash -c 'if [ "$OMPI_COMM_WORLD_RANK" = 1 ]; then exit 3; fi
             rc=0; "$@" || rc=$?; echo "$rc" >"rank$OMPI_COMM_WORLD_RANK.status"; exit "$rc"' \
    rank-status "$DRIVER" m.json --cache mpi --executor mpi --mpi-start-timeout 3 \
    >run.json 2>run.err || rc=$?
  [ "$rc" != 124 ] || { echo "the ranks hung in MPI_Init (killed after 120 s)"; cat run.err; exit 1; }
  for r in 0 2; do
    [ "$(cat "rank$r.status" 2>/dev/null)" = 1 ] ||
      { echo "rank $r: exit status '$(cat "rank$r.status" 2>/dev/null)', expected 1"; cat run.err; exit 1; }
    grep -q "mpdem: MPI rank $r: MPI_Init (the MPI runtime's start-up) did not return within 3 s: " run.err ||
      { echo "rank $r: no start-up timeout message"; cat run.err; exit 1; }
  done
  # Nothing was run, so nothing was written into the cache.
  [ ! -e mpi/index.sqlite ] || { echo "the cache was written"; exit 1; }
  grep "did not return" run.err
  ;;
one_rank)
  # `mpirun -np 1`: no worker rank, a user error (exit 2) that says how to start the run.
  cat >m.json <<'J'
{"pipeline": "mpi-one", "stages": {"s": {"kind": "util.sleep", "params": {"milliseconds": 10}}}}
J
  one=(--oversubscribe -np 1)
  if [ "$(id -u)" -eq 0 ]; then one=(--allow-run-as-root "${one[@]}"); fi
  expect_exit 2 "$MPIEXEC" "${one[@]}" "$MPDEM" run m.json --cache mpi --executor mpi
  contains err "--executor mpi: no worker ranks; start the run with \`mpirun -np N mpdem run ...\` and N >= 2"
  ;;
all_workers_lost)
  # The only worker (-np 2) dies while it computes: its task fails as lost, every task after
  # it fails at once ("no MPI worker left"), the run ends (status failed, rank 0 exit 1)
  # instead of waiting for a worker, and a rerun computes them all.
  cat >m.json <<'J'
{"pipeline": "mpi-lost", "stages": {
  "s": {"kind": "util.sleep", "params": {"milliseconds": 1500}, "sweep": {"value": [1, 2, 3, 4]}}}}
J
  two=(--oversubscribe -np 2)
  if [ "$(id -u)" -eq 0 ]; then two=(--allow-run-as-root "${two[@]}"); fi
  "$MPIEXEC" "${two[@]}" --enable-recovery "${rank_status[@]}" \
    "$DRIVER" m.json --cache mpi --executor mpi --mpi-worker-timeout 3 >run1.json 2>run1.err &
  mpirun_pid=$!
  victim=$(busy_rank "$mpirun_pid" 1)
  [ -n "$victim" ] || { kill "$mpirun_pid"; cat run1.err; fail "worker rank 1 never started a task within 60 s"; }
  kill -9 "$victim"
  wait "$mpirun_pid" || true
  expect_eq 1 "$(cat rank0.status)" "rank 0 exit status"
  python3 - <<'PY'
import json
r = json.load(open("run1.json"))
assert r["status"] == "failed", r["status"]
t = r["tasks"]
lost = [x for x in t if "rank 1 lost" in x["error"]]
rest = [x for x in t if x not in lost]
assert len(lost) == 1 and lost[0]["status"] == "failed", t
assert len(rest) == 3, t
for x in rest:
    assert x["status"] == "failed", x
    assert x["error"] == "no MPI worker left (all 1 were lost during the run); rerun to compute this task", x
print("lost:", lost[0]["label"], "; then", len(rest), "tasks failed at once")
PY
  [ "$(run_mpi m.json mpi run2.json)" = 0 ] || { cat run2.json.err; fail "rerun failed"; }
  python3 -c "import json; t=json.load(open('run2.json'))['tasks']; assert all(x['status']=='computed' for x in t), t"
  ;;
long_task)
  # Tasks that run longer than --mpi-worker-timeout (a long PD case; a task waiting for its
  # sub-pipeline evaluations): a busy worker sends heartbeats and rank 0 pings only idle ones,
  # so a worker that finishes one must take the next, not count rank 0 as lost.
  cat >m.json <<'J'
{"pipeline": "mpi-long", "stages": {
  "s": {"kind": "util.sleep", "params": {"milliseconds": 3000}, "sweep": {"value": [1, 2, 3, 4]}}}}
J
  rc=$(run_mpi m.json mpi mpi.json --mpi-worker-timeout 2)
  [ "$rc" = 0 ] || { echo "mpi run exit $rc"; cat mpi.json.err; exit 1; }
  python3 - <<'PY'
import json
r = json.load(open("mpi.json"))
assert r["status"] == "ok" and [t["status"] for t in r["tasks"]] == ["computed"] * 4, r
print("tasks longer than the worker timeout: all computed")
PY
  ;;
hung_worker)
  # Worker rank 1 stops (SIGSTOP) while it computes: alive, but silent. After
  # --mpi-worker-timeout its task fails as lost and rank 2 computes the rest; rank 0 ends the
  # run and a rerun computes only the lost task. The stopped process is then killed so that
  # mpirun returns (resumed, it would end by itself once its result cannot reach rank 0: the
  # 60 s deadline of a worker's send).
  cat >m.json <<'J'
{"pipeline": "mpi-hung", "stages": {
  "s": {"kind": "util.sleep", "params": {"milliseconds": 1500}, "sweep": {"value": [1, 2, 3, 4]}}}}
J
  "$MPIEXEC" "${mpirun_args[@]}" --enable-recovery "${rank_status[@]}" \
    "$DRIVER" m.json --cache mpi --executor mpi --mpi-worker-timeout 3 >run1.json 2>run1.err &
  mpirun_pid=$!
  victim=$(busy_rank "$mpirun_pid" 1)
  [ -n "$victim" ] || { kill "$mpirun_pid"; cat run1.err; fail "worker rank 1 never started a task within 60 s"; }
  kill -STOP "$victim"
  wait_for rank0.status 120 || { kill -9 "$victim"; kill "$mpirun_pid"; cat run1.err; fail "rank 0 did not end the run"; }
  expect_eq 1 "$(cat rank0.status)" "rank 0 exit status"
  wait_for run1.json 10 || fail "no run report"
  python3 - <<'PY'
import json, time
for _ in range(100):
    try:
        r = json.load(open("run1.json"))
        break
    except ValueError:
        time.sleep(0.1)
t = r["tasks"]
lost = [x for x in t if x["status"] == "failed"]
assert r["status"] == "failed" and len(lost) == 1, t
assert lost[0]["error"] == "MPI worker rank 1 lost (no heartbeat for 3 s); rerun to compute this task", lost[0]
assert all(x["status"] == "computed" for x in t if x is not lost[0]), t
print("hung worker:", lost[0]["label"], "->", lost[0]["error"])
PY
  contains run1.err "rank 1 lost (no heartbeat for 3 s)"
  kill -9 "$victim"
  wait "$mpirun_pid" || true
  [ "$(run_mpi m.json mpi run2.json)" = 0 ] || { cat run2.json.err; fail "rerun failed"; }
  python3 - <<'PY'
import json
r1 = {x["label"]: x["status"] for x in json.load(open("run1.json"))["tasks"]}
r2 = {x["label"]: x["status"] for x in json.load(open("run2.json"))["tasks"]}
assert all(r2[l] == ("cached" if r1[l] == "computed" else "computed") for l in r1), (r1, r2)
PY
  expect_exit 0 "$MPDEM" verify --cache mpi
  ;;
task_timeout)
  # --task-timeout under MPI, through the real executable: the worker stops the slow task,
  # which fails with the timeout named; its dependent is skipped, the others are computed,
  # and the worker goes on computing (exit 1: a task failed).
  cat >m.json <<'J'
{"pipeline": "mpi-timeout", "stages": {
  "ok": {"kind": "util.sleep", "params": {"milliseconds": 50}, "sweep": {"value": [1, 2, 3]}},
  "slow": {"kind": "util.sleep", "params": {"milliseconds": 60000}},
  "after": {"kind": "util.sleep", "inputs": {"in": "slow"}},
  "later": {"kind": "util.sleep", "params": {"milliseconds": 50}, "inputs": {"in": ["ok"]}}}}
J
  expect_exit 1 "$MPIEXEC" "${mpirun_args[@]}" "$MPDEM" run m.json --cache mpi --executor mpi \
    --task-timeout 1.5 --threads-per-task 1 --json
  python3 - <<'PY'
import json
r = json.load(open("out"))
t = {x["label"]: x for x in r["tasks"]}
assert r["status"] == "failed", r["status"]
assert t["slow"]["status"] == "failed" and "timed out after 1.5 s" in t["slow"]["error"], t["slow"]
assert t["after"]["status"] == "skipped", t["after"]
for l in ("ok[value=1]", "ok[value=2]", "ok[value=3]", "later"):
    assert t[l]["status"] == "computed", t[l]
print("timed out under MPI:", t["slow"]["error"])
PY
  key=$(python3 -c "import json; print([x['key'] for x in json.load(open('out'))['tasks'] if x['label'] == 'slow'][0])")
  [ -z "$(find mpi/artifacts -name "${key}*")" ] || fail "artifact left for the timed-out task"
  ;;
different_versions)
  # Workers whose stage kind has another version than rank 0's (or lacks it): the job fails
  # that task with the reason, the other tasks are computed.
  cat >m.json <<'J'
{"pipeline": "mpi-versions", "stages": {
  "v": {"kind": "driver.versioned"},
  "s": {"kind": "util.sleep", "params": {"milliseconds": 10}}}}
J
  mpirun_args+=(-x DRIVER_WORKER_STAGE_VERSION)
  for version in 2 0; do
    export DRIVER_WORKER_STAGE_VERSION=$version
    rc=$(run_mpi m.json "mpi$version" "v$version.json")
    [ "$rc" = 1 ] || { cat "v$version.json.err"; fail "worker version $version: exit $rc, expected 1"; }
    python3 - "v$version.json" "$version" <<'PY'
import json, sys
t = {x["label"]: x for x in json.load(open(sys.argv[1]))["tasks"]}
want = ("MPI worker: stage kind 'driver.versioned' has version 2 here but 1 on rank 0 (ranks run different builds?)"
        if sys.argv[2] == "2" else
        "MPI worker: stage kind 'driver.versioned' is not registered in this executable (ranks run different builds?)")
assert t["v"]["status"] == "failed" and t["v"]["error"] == want, t["v"]
assert t["s"]["status"] == "computed", t["s"]
print("worker version", sys.argv[2], "->", t["v"]["error"])
PY
  done
  ;;
*)
  fail "unknown case $case_name"
  ;;
esac
