#!/usr/bin/env bash
# Runs every command the README shows (MFEM's "sample runs" idea): each line of each ```sh
# block of README.md, in order, in a scratch copy of pipelines/ and data/, so that the README
# cannot drift from what the program does. Two substitutions keep the suite CI-sized, and are
# the only ones:
#   - `make test` is not run from inside the test suite (it IS the suite; .ci/run runs it);
#   - `make run` runs the same Makefile target with PIPELINE=pipelines/smoke.json (the default
#     pipeline takes ~6 minutes cold; the smoke pipeline is the same chain at tiny sizes).
#   Other make targets (`make bench`) run as they are, from the source tree, on the build under test.
# `build/bin/mpdem` is the executable under test. A command that should fail is written
# `! command` in the README (bash negation), so its failure is checked too.
set -euo pipefail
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

n=0
while IFS= read -r line; do
  case "$line" in ""|"#"*) continue ;; esac
  cmd=${line%%#*}   # drop trailing comments
  cmd=$(echo "$cmd" | sed -e 's/[[:space:]]*$//')
  [ -n "$cmd" ] || continue
  case "$cmd" in
    "make test"*) echo "readme: skip (this suite): $cmd"; continue ;;
    "make run"*) cmd="make -C $src run BUILD=$build PIPELINE=$work/pipelines/smoke.json REPORT_DIR=$work/out/smoke" ;;
    "make "*) cmd="make -C $src ${cmd#make } BUILD=$build" ;;  # other targets as they are, on the build under test
  esac
  n=$((n + 1))
  echo "readme[$n]: $cmd"
  if ! bash -c "$cmd" > "$work/cmd_$n.log" 2>&1; then
    echo "readme: command failed: $cmd" >&2
    tail -n 40 "$work/cmd_$n.log" >&2
    exit 1
  fi
done < <(awk '/^```sh[[:space:]]*$/{inblock=1; next} /^```/{inblock=0} inblock' "$src/README.md")
if [ "$n" -lt 5 ]; then
  echo "readme: only $n commands found in README.md sh blocks" >&2
  exit 1
fi
echo "readme: $n commands ran"
