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


