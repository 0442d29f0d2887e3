# Checks shared by the bash tests. Source it, then use only these for assertions: each one
# fails the test loudly (message on stderr, exit 1) whether or not `set -e` is in force, so no
# check depends on bash's `set -e` rules (which ignore a failing command under `!`, in an `if`
# or `while` condition, and in every part of an && / || list but the last).
#
# expect_exit writes the command's stdout and stderr to $CHECK_OUT and $CHECK_ERR (default: out
# and err in the current directory, as the callers' scripts expect).

fail() { echo "FAIL: $*" >&2; exit 1; }
pass() { echo "ok: $*"; }

# expect_exit CODE COMMAND...: runs the command, fails unless it exits with exactly CODE.
expect_exit() {
  local want=$1 got=0
  shift
  "$@" >"${CHECK_OUT:-out}" 2>"${CHECK_ERR:-err}" || got=$?
  if [ "$got" != "$want" ]; then
    echo "--- stdout"; cat "${CHECK_OUT:-out}"; echo "--- stderr"; cat "${CHECK_ERR:-err}"
    fail "expected exit $want, got $got: $*"
  fi
}

# expect_eq WANT GOT WHAT
expect_eq() { [ "$1" = "$2" ] || fail "$3: expected '$1', got '$2'"; }

# contains FILE TEXT: FILE holds the fixed string TEXT.
contains() {
  grep -qF -- "$2" "$1" || { echo "--- $1:"; cat "$1"; fail "'$2' not found in $1"; }
}
# lacks FILE TEXT: FILE does not hold the fixed string TEXT.
lacks() {
  if grep -qF -- "$2" "$1"; then echo "--- $1:"; cat "$1"; fail "'$2' found in $1"; fi
}
# matches FILE REGEX / lacks_match FILE REGEX: a line of FILE matches the extended regex (or none).
matches() {
  grep -Eq -- "$2" "$1" || { echo "--- $1:"; cat "$1"; fail "no line of $1 matches /$2/"; }
}
lacks_match() {
  if grep -Eq -- "$2" "$1"; then echo "--- $1:"; cat "$1"; fail "a line of $1 matches /$2/"; fi
}

# expect_file PATH / expect_nonempty PATH / expect_absent PATH [WHY]
expect_file() { [ -f "$1" ] || fail "${2:-file missing}: $1"; }
expect_nonempty() { [ -s "$1" ] || fail "${2:-missing or empty}: $1"; }
expect_absent() { if [ -e "$1" ]; then fail "${2:-should not exist}: $1"; fi; }

# require_tool NAME PACKAGE: a tool the test needs (installed by cmake/install-deps.sh); its
# absence fails the test instead of silently skipping what it checks.
require_tool() {
  command -v "$1" >/dev/null || fail "$1 not found (Debian package $2; make deps installs it)"
}
