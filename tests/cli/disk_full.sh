# A full disk: the task says "no space left on device" naming the file, the run is recorded
# as failed, its claims are released, --json still prints the summary; with room again the
# rerun completes and verify passes. Needs a small tmpfs (root); skipped otherwise.
source "$(dirname "$0")/lib.sh" "$@"
mkdir small
if ! mount -t tmpfs -o size=1m tmpfs small 2>/dev/null; then
  echo "skip: cannot mount a tmpfs here (not root?)"
  exit 0
fi
trap 'umount "$WORK/small" 2>/dev/null; rm -rf "$WORK"' EXIT
export MPDEM_CACHE="$WORK/small/cache"
cat > m.json <<'JSON'
{"stages": {"s": {"kind": "util.sleep", "params": {"points": 10000}, "sweep": {"value": [1, 2, 3, 4, 5, 6]}}}}
JSON
expect_exit 1 "$MPDEM" run m.json --json
jq -e . out > /dev/null || fail "no JSON summary on a full disk: $(cat out)"
expect_eq failed "$(jq -r .status out)" "run status"
contains err "no space left on device"
contains err "$WORK/small/cache"
expect_exit 0 "$MPDEM" status --json
expect_eq 0 "$(jq '[.claims[] | select(.stale == false)] | length' out)" "live claims after the run"
expect_eq failed "$(jq -r '.recent_runs[-1].status' out)" "recorded run status"
# Nothing half-written is recorded: verify passes on what was kept.
expect_exit 0 "$MPDEM" verify
# Room again: the rerun completes.
umount small
mount -t tmpfs -o size=64m tmpfs small
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 6 "$(count computed out)" "rerun with room"
expect_exit 0 "$MPDEM" verify
contains out "6 artifacts checked, 0 bad"

# The index cannot grow: a full disk at the index commit (artifacts fit, the index does not).
rm -rf small/cache
expect_exit 0 "$MPDEM" run m.json --set s.points=10 -q
head -c $(( $(df --output=avail -B1 small | tail -1) - 120000 )) /dev/zero > small/filler 2>/dev/null || true
cat > big.json <<'JSON'
{"stages": {"t": {"kind": "util.sleep", "params": {"summary": {"pad": "PAD"}}, "sweep": {"value": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]}}}}
JSON
sed -i "s/PAD/$(head -c 3000 /dev/zero | tr '\0' x)/" big.json
set +e
"$MPDEM" run big.json --json > out 2> err
rc=$?
set -e
[ "$rc" = 1 ] || fail "expected exit 1 on a full disk, got $rc: $(cat err)"
jq -e . out > /dev/null || fail "no JSON summary when the index is full: $(cat out)"
contains err "no space left on device"
expect_exit 0 "$MPDEM" status --json
expect_eq 0 "$(jq '[.claims[] | select(.stale == false)] | length' out)" "live claims after a full index"
# No orphan artifact: every file under artifacts/ is recorded.
expect_exit 0 "$MPDEM" verify
rm -f small/filler
expect_exit 0 "$MPDEM" verify --repair
expect_exit 0 "$MPDEM" run big.json --json
expect_exit 0 "$MPDEM" verify
pass "disk full"
