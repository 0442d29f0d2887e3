# Shared helpers for the CLI integration tests. Source it first in every script:
#   source "$(dirname "$0")/lib.sh" "$@"
# It sets MPDEM (the executable, $1), makes a fresh work directory (cwd, removed at exit)
# with its own cache (MPDEM_CACHE), and provides the checks of tests/lib/checks.sh (expect_exit
# keeps stdout and stderr in $WORK/out and $WORK/err).
set -euo pipefail
source "$(cd "$(dirname "${BASH_SOURCE[0]}")/../lib" && pwd)/checks.sh"
MPDEM="$(realpath "$1")"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/mpdem-cli-XXXXXX")"
trap 'rm -rf "$WORK"' EXIT
cd "$WORK"
export MPDEM_CACHE="$WORK/cache"

export CHECK_OUT="$WORK/out" CHECK_ERR="$WORK/err"

# count STATUS JSONFILE: how many tasks of a `run --json` output have that status.
count() { jq "[.tasks[] | select(.status == \"$1\")] | length" "$2"; }

# wait_for_results N [TRIES] [SECONDS]: polls the cache until it records at least N results
# (polling, so that a loaded machine only makes a test slower, never wrong); returns 1 when
# TRIES polls (default 300, every 0.1 s) did not see them.
wait_for_results() {
  local want=$1 tries=${2:-300} pause=${3:-0.1} n=0
  for _ in $(seq "$tries"); do
    n=$("$MPDEM" status --json 2>/dev/null | jq -r '.tasks_ok // 0' 2>/dev/null || echo 0)
    [ "${n:-0}" -ge "$want" ] && return 0
    sleep "$pause"
  done
  return 1
}
