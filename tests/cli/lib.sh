# Shared helpers for the CLI integration tests. Source it first in every script:
#   source "$(dirname "$0")/lib.sh" "$@"
# It sets MPDEM (the executable, $1), makes a fresh work directory (cwd, removed at exit)
# with its own cache (MPDEM_CACHE), and provides the checks below.
set -euo pipefail
MPDEM="$(realpath "$1")"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/mpdem-cli-XXXXXX")"
trap 'rm -rf "$WORK"' EXIT
cd "$WORK"
export MPDEM_CACHE="$WORK/cache"

fail() { echo "FAIL: $*" >&2; exit 1; }
pass() { echo "ok: $*"; }

# expect_exit CODE COMMAND...: runs the command, fails the test unless it exits with CODE.
# Its stdout and stderr are kept in $WORK/out and $WORK/err.
expect_exit() {
  local want=$1; shift
  set +e
  "$@" >"$WORK/out" 2>"$WORK/err"
  local got=$?
  set -e
  if [ "$got" != "$want" ]; then
    echo "--- stdout"; cat "$WORK/out"; echo "--- stderr"; cat "$WORK/err"
    fail "expected exit $want, got $got: $*"
  fi
}

# count STATUS JSONFILE: how many tasks of a `run --json` output have that status.
count() { jq "[.tasks[] | select(.status == \"$1\")] | length" "$2"; }

# expect_eq WANT GOT WHAT
expect_eq() { [ "$1" = "$2" ] || fail "$3: expected '$1', got '$2'"; }

# contains FILE TEXT
contains() { grep -qF -- "$2" "$1" || { echo "--- $1:"; cat "$1"; fail "'$2' not found in $1"; }; }
