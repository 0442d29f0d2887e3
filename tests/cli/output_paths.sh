# The tool writes only regular files of its own: a lock path that is the manifest, a device,
# a directory, a symbolic link or in an unwritable directory is refused with exit 2 before any
# task runs, and nothing is written over.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {"s": {"kind": "util.sleep", "sweep": {"value": [1, 2]}}}}
JSON
sha_manifest=$(sha256sum m.json)
refused() {  # refused FRAGMENT ARGS...: exit 2, one line, nothing computed, no cache
  local want=$1; shift
  expect_exit 2 "$MPDEM" run m.json "$@"
  [ "$(wc -l < err)" = 1 ] || { cat err; fail "expected one line on stderr for: $*"; }
  contains err "$want"
  [ -e "$MPDEM_CACHE" ] && fail "the cache was written although the lock path is refused: $*"
  return 0
}
refused "is the manifest" --lock m.json
refused "is the manifest" --lock ./m.json
expect_eq "$sha_manifest" "$(sha256sum m.json)" "manifest untouched"
ln -s m.json link.json
refused "is a symbolic link" --lock link.json
[ -L link.json ] || fail "the symbolic link was replaced"
ln -s "$WORK/nowhere" dangling.json
refused "is a symbolic link" --lock dangling.json
[ -e nowhere ] && fail "a file was created through a dangling link"
mkdir adir
refused "is a directory" --lock adir
mkfifo fifo
refused "is a FIFO" --lock fifo
refused "does not exist" --lock missing/dir/x.lock.json
if [ "$(id -u)" = 0 ]; then
  # A device of our own (the system's /dev/null is never put at risk): refused, untouched.
  mknod nulldev c 1 3
  refused "is a device" --lock nulldev
  [ -c nulldev ] || fail "the device was replaced"
fi
# An unwritable directory for the default lock (beside the manifest): refused up front. Root
# writes anywhere on a writable file system, so a read-only mount stands in for it there.
mkdir ro
cp m.json ro/m.json
if [ "$(id -u)" = 0 ]; then
  mount --bind ro ro && mount -o remount,ro,bind ro || { umount ro 2>/dev/null; echo "skip: no read-only bind mount"; }
  trap 'umount "$WORK/ro" 2>/dev/null; rm -rf "$WORK"' EXIT
else
  chmod 555 ro
fi
if ! touch ro/probe 2>/dev/null; then
  expect_exit 2 "$MPDEM" run ro/m.json
  contains err "is not writable"
  [ -e "$MPDEM_CACHE" ] && fail "tasks ran although the lock cannot be written"
else
  rm -f ro/probe
fi
# A regular lock file is replaced (atomically), and a stale temporary name never matters.
echo '{}' > ok.lock.json
expect_exit 0 "$MPDEM" run m.json --lock ok.lock.json
expect_eq 2 "$(jq '.tasks | length' ok.lock.json)" "lock written"
expect_eq "" "$(ls ok.lock.json.* 2>/dev/null)" "no temporary left beside the lock"
pass "output paths"
