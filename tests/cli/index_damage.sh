# verify checks the index itself: SQLite's integrity check, artifact files without a record,
# non-regular files; --repair rebuilds a damaged index from its readable records and sets
# stray files aside; the next run recomputes what was lost and verify passes.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {"s": {"kind": "util.sleep", "params": {"points": 20}, "sweep": {"value": [1, 2, 3, 4, 5, 6, 7, 8]}}}}
JSON
expect_exit 0 "$MPDEM" run m.json -q
expect_exit 0 "$MPDEM" verify
contains out "8 artifacts checked, 0 bad"

# 4 KiB of random bytes at offset 8192 of the index.
sqlite3 cache/index.sqlite "PRAGMA wal_checkpoint(TRUNCATE)" > /dev/null
[ "$(stat -c %s cache/index.sqlite)" -gt 12288 ] || fail "index too small for the test: $(stat -c %s cache/index.sqlite)"
head -c 4096 /dev/urandom | dd of=cache/index.sqlite bs=1 seek=8192 conv=notrunc status=none
expect_exit 1 "$MPDEM" verify
contains out "index.sqlite"
expect_exit 0 "$MPDEM" verify --repair
contains out "index rebuilt from"
ls cache/quarantine/index-*.sqlite > /dev/null || fail "the damaged index was not kept aside"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 8 "$(( $(count computed out) + $(count cached out) ))" "run after the rebuild"
expect_exit 0 "$MPDEM" verify
contains out "8 artifacts checked, 0 bad"

# An index truncated to 0 bytes: every artifact on disk is without a record.
rm -f cache/index.sqlite-wal cache/index.sqlite-shm
: > cache/index.sqlite
expect_exit 1 "$MPDEM" verify
contains out "8 bad"
contains out "not a recorded result"
expect_exit 0 "$MPDEM" verify --repair
expect_exit 0 "$MPDEM" verify
contains out "0 artifacts checked, 0 bad"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 8 "$(count computed out)" "recomputed after the index was lost"
cp out run.json
expect_exit 0 "$MPDEM" verify
contains out "8 artifacts checked, 0 bad"

# An artifact that is a symbolic link to /dev/zero: reported, never read (no hang).
key=$(jq -r '.tasks[0].key' run.json)
f="cache/artifacts/${key:0:2}/$key.h5"
rm "$f"; ln -s /dev/zero "$f"
expect_exit 1 timeout 20 "$MPDEM" verify
contains out "a symbolic link"
# A FIFO among the artifacts: reported as not a regular file, never opened.
mkfifo "cache/artifacts/${key:0:2}/stray.h5"
expect_exit 1 timeout 20 "$MPDEM" verify
contains out "not a regular file"
expect_exit 0 timeout 20 "$MPDEM" verify --repair
[ -e /dev/zero ] && [ -c /dev/zero ] || fail "/dev/zero was touched"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 1 "$(count computed out)" "the linked artifact recomputed"
expect_exit 0 "$MPDEM" verify
contains out "8 artifacts checked, 0 bad"
pass "index damage"
