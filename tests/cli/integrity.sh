# An artifact is used only while it is the recorded file: a flipped byte, a truncation, two
# artifacts swapped, a symbolic link in place of an artifact, a change that keeps the file's
# identity: each is found, set aside under quarantine/ and recomputed; results equal a clean
# run's and verify passes afterwards.
source "$(dirname "$0")/lib.sh" "$@"
cat > m.json <<'JSON'
{"stages": {
   "s":   {"kind": "util.sleep", "params": {"points": 200}, "sweep": {"value": [1, 2, 3]}},
   "all": {"kind": "util.sleep", "inputs": {"in": ["s"]}, "params": {"value": "fan-in"}}}}
JSON
expect_exit 0 "$MPDEM" run m.json --json
jq -r '.tasks[].key' out > keys
mapfile -t key < keys
art() { echo "cache/artifacts/${1:0:2}/$1.h5"; }
digests() { "$MPDEM" show "$1" --json | jq -r '.data_sha256'; }
for k in "${key[@]}"; do digests "$k"; done > clean_digests
flip() {  # flip FILE OFFSET: inverts one byte in place
  local b
  b=$(od -An -tu1 -j "$2" -N1 "$1" | tr -d ' ')
  printf "\\$(printf %03o $(( 255 - b )))" | dd of="$1" bs=1 seek="$2" conv=notrunc status=none
}
# The identity the index records (inode:mtime_ns:ctime_ns), to forge a record that matches a
# changed file.
identity() { echo "$(stat -c %i "$1"):$(stat -c %.9Y "$1" | tr -d .):$(stat -c %.9Z "$1" | tr -d .)"; }
rerun_expect() {  # rerun_expect N_COMPUTED WHAT: rerun, N tasks computed, same results, verify ok
  expect_exit 0 "$MPDEM" run m.json --json
  expect_eq "$1" "$(count computed out)" "$2: tasks recomputed"
  for k in "${key[@]}"; do digests "$k"; done > now_digests
  cmp -s clean_digests now_digests || fail "$2: results differ from the clean run"
  expect_exit 0 "$MPDEM" verify
  contains out "4 artifacts checked, 0 bad"
}

# A flipped byte in the middle of an artifact.
f=$(art "${key[1]}")
flip "$f" $(( $(stat -c %s "$f") / 2 ))
expect_exit 0 "$MPDEM" run m.json --json
contains err "is not the recorded file"
contains err "set aside as"
expect_eq 1 "$(count computed out)" "flipped byte: recomputed"
ls cache/quarantine/"${key[1]}".*.h5 > /dev/null || fail "flipped artifact not set aside"
rerun_expect 0 "after the flip"

# A truncated artifact.
f=$(art "${key[0]}")
truncate -s $(( $(stat -c %s "$f") - 100 )) "$f"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 1 "$(count computed out)" "truncated: recomputed"
rerun_expect 0 "after the truncation"

# Two artifacts swapped.
a=$(art "${key[0]}"); b=$(art "${key[2]}")
mv "$a" swap.tmp; mv "$b" "$a"; mv swap.tmp "$b"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 2 "$(count computed out)" "swapped: both recomputed"
rerun_expect 0 "after the swap"

# A byte flipped with the modification time put back (touch -r): the change time still moves.
f=$(art "${key[2]}")
cp -p "$f" ref.h5
flip "$f" $(( $(stat -c %s "$f") / 3 ))
touch -r ref.h5 "$f"
expect_exit 0 "$MPDEM" run m.json --json
expect_eq 1 "$(count computed out)" "flip with mtime restored: recomputed"
rerun_expect 0 "after the mtime-restoring flip"

# A symbolic link in place of an artifact (to a copy of itself: still refused).
f=$(art "${key[1]}")
cp "$f" elsewhere.h5; rm "$f"; ln -s "$WORK/elsewhere.h5" "$f"
expect_exit 0 "$MPDEM" run m.json --json
contains err "a symbolic link"
expect_eq 1 "$(count computed out)" "symlinked artifact: recomputed"
[ -L "$f" ] && fail "the symbolic link is still the artifact"
[ -f elsewhere.h5 ] || fail "the link's target was touched"
rerun_expect 0 "after the symlink"

# A changed input whose index record was made to match its new identity (what a cheap check
# cannot see): the task that reads it checks its digest, the input is recomputed first.
f=$(art "${key[0]}")
flip "$f" $(( $(stat -c %s "$f") / 2 ))
ident=$(identity "$f")
sqlite3 cache/index.sqlite "UPDATE tasks SET file_identity = '$ident' WHERE key = '${key[0]}'"
sqlite3 cache/index.sqlite "DELETE FROM tasks WHERE key = '${key[3]}'"  # the fan-in must compute
rm -f "$(art "${key[3]}")"
expect_exit 0 "$MPDEM" run m.json --json
contains err "changed after it was recorded"
expect_eq 2 "$(count computed out)" "bad input: it and its reader computed"
rerun_expect 0 "after the bad input"
# Provenance: the data digest of each input as it was consumed.
"$MPDEM" show "${key[3]}" --json > show.json
expect_eq "$(sed -n 1p clean_digests)" "$(jq -r --arg k "${key[0]}" '.provenance.input_data_sha256[$k]' show.json)" "consumed digest"

# Export checks the digest: a changed artifact with a matching identity is refused, set aside.
f=$(art "${key[2]}")
flip "$f" $(( $(stat -c %s "$f") / 2 ))
ident=$(identity "$f")
sqlite3 cache/index.sqlite "UPDATE tasks SET file_identity = '$ident' WHERE key = '${key[2]}'"
expect_exit 1 "$MPDEM" export "${key[2]}" --format json -o exported.json
contains err "is not the recorded file"
[ -e exported.json ] && fail "a changed artifact was exported"
rerun_expect 1 "after the refused export"

# verify finds a task whose consumed input digest is not its input's record; --repair removes it.
sqlite3 cache/index.sqlite "UPDATE tasks SET provenance = json_set(provenance, '\$.input_data_sha256.${key[1]}', 'ffff') WHERE key = '${key[3]}'"
expect_exit 1 "$MPDEM" verify
contains out "computed from input"
expect_exit 0 "$MPDEM" verify --repair
contains out "removed ${key[3]:0:12}"
rerun_expect 1 "after repairing a consumer"
# A consumer recorded before input digests were (no input_data_sha256) whose input is found
# bad: it may have been computed from the bad data, so verify lists it and --repair removes
# it with its input.
sqlite3 cache/index.sqlite "UPDATE tasks SET provenance = json_remove(provenance, '\$.input_data_sha256') WHERE key = '${key[3]}'"
f=$(art "${key[1]}")
flip "$f" $(( $(stat -c %s "$f") / 2 ))
expect_exit 1 "$MPDEM" verify
contains out "BAD ${key[1]:0:12}"
contains out "BAD ${key[3]:0:12}"
contains out "its provenance does not say what it consumed"
expect_exit 0 "$MPDEM" verify --repair
rerun_expect 2 "after repairing a consumer without input digests"
pass "artifact integrity"
