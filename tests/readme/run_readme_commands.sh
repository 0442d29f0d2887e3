#!/usr/bin/env bash
# Runs every command the documentation shows (MFEM's "sample runs" idea): each line of each
# ```sh block of README.md, then of docs/*.md (in name order), in a scratch copy of pipelines/
# and data/, so that the documentation cannot drift from what the program does. The commands
# share one working directory and one cache, as a user's shell would after `make run`.
# These substitutions keep the suite CI-sized, and are the only ones:
#   - `make test` is not run from inside the test suite (it IS the suite; .ci/run runs it);
#   - `make fresh-check` is not run (it builds a Debian root as root for ~20 minutes; .ci/run
#     runs it after the suite);
#   - `make run` runs the same Makefile target with PIPELINE=pipelines/smoke.json (the default
#     pipeline takes minutes cold; the smoke pipeline is the same chain at tiny sizes).
#   Other make targets (`make bench`) run as they are, from the source tree, on the build under test.
# `build/bin/mpdem` is the executable under test. A command that should fail is written
# `! command` in the documentation (bash negation); when its comment names the status ("exit
# status 2") exactly that status is required. What a comment or the text promises about a
# command's result is checked too (check_claim below), not only that it succeeds.
# Usage: run_readme_commands.sh SOURCE_DIR MPDEM_EXE
set -euo pipefail
source "$(cd "$(dirname "$0")/../lib" && pwd)/checks.sh"
src=$1      # source tree
exe=$2      # path of the mpdem executable under test
build=$(dirname "$(dirname "$exe")")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp -r "$src/pipelines" "$src/data" "$work/"
mkdir -p "$work/build/bin"
ln -s "$exe" "$work/build/bin/mpdem"
export MPDEM_CACHE="$work/.mpdem"
cd "$work"

docs=("$src/README.md")
for f in "$src"/docs/*.md; do [ -e "$f" ] && docs+=("$f"); done

# check_claim COMMAND STDOUT STDERR: what the documentation says about COMMAND's result.
check_claim() {
  case "$1" in
    *"mpdem run pipelines/smoke.json --json")  # "second run: every task cached"
      python3 - "$2" <<'PY' || fail "the second run of the smoke pipeline recomputed tasks"
import json, sys
tasks = json.load(open(sys.argv[1]))["tasks"]
assert tasks and all(t["status"] == "cached" for t in tasks), [(t["label"], t["status"]) for t in tasks]
PY
      ;;
    *"mpdem plan pipelines/smoke.json")  # tasks, keys, cached or not
      contains "$2" "cached" ;;
    *"mpdem show fit")  # the fitted parameters
      contains "$2" "parameters" ;;
    *"mpdem report pipelines/smoke.json -o out/smoke")
      expect_nonempty out/smoke/index.html
      expect_nonempty out/smoke/summary.md ;;
    *"mpdem reproduce pipelines/smoke.lock.json"*)
      contains "$2" "reproduced" ;;
    *"mpdem drift --baseline data/baselines/smoke.json pipelines/smoke.lock.json")
      contains "$2" "against data/baselines/smoke.json: ok"
      lacks_match "$2" " drift$" ;;
    *"mpdem show scan")  # "its 14 children, by evaluation"
      contains "$2" "children     14 tasks of sub-pipeline evaluations:"
      contains "$2" "evaluation 6 " ;;
    *"mpdem plan pipelines/scan_example.json --explain")  # "the 3 evaluations known before a run, and the 7 recorded"
      contains "$2" "sub-pipeline evaluations known before the run (parameter pipeline): 3,"
      contains "$2" ": 7 evaluations, 14 tasks: 14 cached" ;;
    *"mpdem reproduce pipelines/scan_example.lock.json")  # "recomputes the children too"
      contains "$2" "reproduced (1 tasks, 14 sub-pipeline tasks" ;;
    *"mpdem verify")
      contains "$2" ", 0 bad" ;;
  esac
}

n=0
for doc in "${docs[@]}"; do
  name=${doc#"$src"/}
  while IFS= read -r line; do
    case "$line" in ""|"#"*) continue ;; esac
    cmd=${line%%#*}   # drop trailing comments
    cmd=$(echo "$cmd" | sed -e 's/[[:space:]]*$//')
    [ -n "$cmd" ] || continue
    case "$cmd" in
      "make test"*) echo "readme: skip $name: $cmd (this suite)"; continue ;;
      "make fresh-check"*) echo "readme: skip $name: $cmd (CI runs it after the suite; as root, ~20 min)"; continue ;;
      "make run"*) cmd="make -C $src run BUILD=$build PIPELINE=$work/pipelines/smoke.json REPORT_DIR=$work/out/smoke" ;;
      "make "*) cmd="make -C $src ${cmd#make } BUILD=$build" ;;  # other targets as they are, on the build under test
    esac
    n=$((n + 1))
    echo "readme[$n] $name: $cmd"
    start=$SECONDS
    # A documented failure with its status named: that status exactly.
    want=0
    if [[ "$cmd" == "! "* && "$line" =~ \#.*exit\ status\ ([0-9]+) ]]; then
      want=${BASH_REMATCH[1]}
      cmd=${cmd#"! "}
    fi
    # stdin from /dev/null: a command that reads stdin (mpirun does) must not eat the lines
    # of the block that follow it.
    rc=0
    bash -c "$cmd" < /dev/null > "$work/cmd_$n.out" 2> "$work/cmd_$n.err" || rc=$?
    if [ "$rc" != "$want" ]; then
      echo "readme: command exited $rc, expected $want ($name): $cmd" >&2
      tail -n 40 "$work/cmd_$n.out" "$work/cmd_$n.err" >&2
      exit 1
    fi
    check_claim "$cmd" "$work/cmd_$n.out" "$work/cmd_$n.err"
    echo "readme[$n] ok in $((SECONDS - start)) s"
  done < <(awk '/^```sh[[:space:]]*$/{inblock=1; next} /^```/{inblock=0} inblock' "$doc")
done
if [ "$n" -lt 5 ]; then
  echo "readme: only $n commands found in the sh blocks of README.md and docs/*.md" >&2
  exit 1
fi
echo "readme: $n commands ran"
