#!/usr/bin/env bash
# reproduce / drift / report through the real CLI. Usage: cli_tests.sh CASE; env MPDEM.
# Each case works in a fresh temporary directory.
set -euo pipefail
case_name=$1
src=$(cd "$(dirname "$0")/../.." && pwd)
work=$(mktemp -d /tmp/mpdem-reproduce-test-XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work"
export MPDEM_CACHE="$work/cache"
source "$src/tests/lib/checks.sh"
export CHECK_OUT=out.txt CHECK_ERR=err.txt

sleep_manifest() {
  cat >m.json <<'J'
{"pipeline": "reproduce-smoke", "stages": {
  "a": {"kind": "util.sleep", "params": {"milliseconds": 10}, "sweep": {"value": [1, 2, 3]}},
  "b": {"kind": "util.sleep", "inputs": {"all": ["a"]}, "params": {"value": {"x": 0.5}}}}}
J
  expect_exit 0 "$MPDEM" run m.json
  expect_file m.lock.json
}

# The import example restricted to the fit (and, with "report", the report too).
fit_manifest() {
  sed "s#\"../data/examples/plate_curves_example.csv\"#\"$src/data/examples/plate_curves_example.csv\"#" \
    "$src/pipelines/import_example.json" >fit.json
  contains fit.json "$src/data/examples"
  if [ "${1:-}" = report ]; then
    expect_exit 0 "$MPDEM" run fit.json
  else
    expect_exit 0 "$MPDEM" run fit.json --stage fit
  fi
}

case "$case_name" in
reproduce_identical)
  sleep_manifest
  expect_exit 0 "$MPDEM" reproduce m.lock.json --json
  python3 - <<'PY'
import json
r = json.load(open("out.txt"))
assert r["status"] == "reproduced" and r["bitwise"], r
assert len(r["tasks"]) == 4 and all(t["status"] == "identical" for t in r["tasks"]), r["tasks"]
assert all(t["key"] == t["lock_key"] and t["data_sha256"] == t["lock_data_sha256"] for t in r["tasks"])
PY
  # --cache keeps the fresh cache; a non-empty one is refused.
  expect_exit 0 "$MPDEM" reproduce m.lock.json --cache fresh
  expect_file fresh/index.sqlite
  expect_exit 2 "$MPDEM" reproduce m.lock.json --cache fresh
  contains err.txt "not empty"
  # More threads than cores: reproduced all the same, with run's oversubscription warning.
  cores=$(nproc)
  expect_exit 0 "$MPDEM" reproduce m.lock.json -j 2 --threads-per-task "$cores"
  contains err.txt "mpdem: warning: -j 2 x --threads-per-task $cores = $((2 * cores)) threads on $cores cores"
  ;;
reproduce_tampered)
  sleep_manifest
  # A result that is not what the lock recorded: data_sha256 of one task.
  python3 - <<'PY'
import json
lock = json.load(open("m.lock.json"))
lock["tasks"][1]["data_sha256"] = "0" * 64
json.dump(lock, open("digest.lock.json", "w"), indent=1)
lock["tasks"][1]["summary"]["value"] = 99
json.dump(lock, open("data.lock.json", "w"), indent=1)
lock = json.load(open("m.lock.json"))
lock["tasks"][0]["params"]["milliseconds"] = 11   # the key no longer matches
json.dump(lock, open("key.lock.json", "w"), indent=1)
PY
  # Only the digest differs, the summary agrees: not bitwise, but equivalent (exit 0, said).
  expect_exit 0 "$MPDEM" reproduce digest.lock.json
  contains out.txt "reproduced within tolerance"
  matches out.txt "a\[value=2\].*equivalent"
  # Digest and summary differ: exit 1, with the field named.
  expect_exit 1 "$MPDEM" reproduce data.lock.json
  matches out.txt "a\[value=2\].*differs"
  contains out.txt "data_sha256 differs"
  contains out.txt "summary.value: lock 99, now 2"
  expect_exit 1 "$MPDEM" reproduce key.lock.json --json
  python3 - <<'PY'
import json
r = {t["label"]: t for t in json.load(open("out.txt"))["tasks"]}
assert r["a[value=1]"]["status"] == "differs", r["a[value=1]"]
assert any("key differs" in d for d in r["a[value=1]"]["details"]), r["a[value=1]"]
assert r["b"]["status"] == "differs"          # its input key changed with it
assert r["a[value=3]"]["status"] == "identical"
PY
  # Not a lock: exit 2 with the file named.
  echo '{"tasks": []}' >bad.lock.json
  expect_exit 2 "$MPDEM" reproduce bad.lock.json
  contains err.txt "bad.lock.json: lock_version"
  ;;
drift_own_and_perturbed)
  fit_manifest
  expect_exit 0 "$MPDEM" drift --write-baseline base.json fit.lock.json
  python3 -c "import json; b=json.load(open('base.json')); assert set(b['parameters'])>={'A','p','m','beta'}, b; assert b['tolerance']=={'sigma':3,'relative':0.02}, b; assert b['source']['lock']=='fit.lock.json', b['source']"
  expect_exit 0 "$MPDEM" drift --baseline base.json fit.lock.json
  contains out.txt "ok"
  # The manifest form runs (all cached) and compares the same fit.
  expect_exit 0 "$MPDEM" drift --baseline base.json fit.json --json
  python3 -c "import json; r=json.load(open('out.txt')); assert r['status']=='ok' and len(r['parameters'])>=4, r"
  # Perturb one parameter beyond both bounds (10 SE and 10 %): drift, exit 1, with a table.
  python3 - <<'PY'
import json
b = json.load(open("base.json"))
a = b["parameters"]["A"]
a["value"] += max(10 * (a["se"] or 0), 0.1 * abs(a["value"]))
json.dump(b, open("perturbed.json", "w"))
PY
  expect_exit 1 "$MPDEM" drift --baseline perturbed.json fit.lock.json
  contains out.txt "delta/SE"
  matches out.txt "^ +A .*drift$"
  lacks_match out.txt "^ +p .*drift$"
  expect_exit 1 "$MPDEM" drift --baseline perturbed.json fit.lock.json --json
  python3 -c "import json; r={p['parameter']:p for p in json.load(open('out.txt'))['parameters']}; assert r['A']['status']=='drift' and r['p']['status']=='ok', r; assert abs(r['A']['delta_over_se'])>=9.9 or r['A']['baseline_se'] in (None,0), r['A']"
  # A baseline parameter the run does not report is drift too.
  python3 -c "import json; b=json.load(open('base.json')); b['parameters']['gamma']={'value':1,'se':0.1}; json.dump(b,open('extra.json','w'))"
  expect_exit 1 "$MPDEM" drift --baseline extra.json fit.lock.json
  matches out.txt "gamma .*missing"
  ;;
drift_bad_input)
  fit_manifest
  echo '{"parameters": {"A": {"value": "big", "se": 1}}, "tolerance": {"sigma": 3}}' >b1.json
  expect_exit 2 "$MPDEM" drift --baseline b1.json fit.lock.json
  contains err.txt "b1.json: parameters.A.value: expected a number"
  echo '{"parameters": {"A": {"value": 1, "se": 1}}, "tolerance": {"sigmas": 3}}' >b2.json
  expect_exit 2 "$MPDEM" drift --baseline b2.json fit.lock.json
  contains err.txt "tolerance.sigmas: unknown key"
  printf '{"parameters": {\n  "A": {"value": 1,, "se": 1}}}\n' >b3.json
  expect_exit 2 "$MPDEM" drift --baseline b3.json fit.lock.json
  contains err.txt "b3.json:2:"
  expect_exit 2 "$MPDEM" drift --baseline missing.json fit.lock.json
  contains err.txt "missing.json: cannot read the baseline"
  expect_exit 2 "$MPDEM" drift fit.lock.json
  contains err.txt "drift: give --baseline FILE or --write-baseline FILE"
  # --write-baseline from a lock without fitted parameters.
  sleep_manifest
  expect_exit 2 "$MPDEM" drift --write-baseline nob.json m.lock.json
  contains err.txt "no task summary holds fitted"
  ;;
report_files)
  fit_manifest report
  expect_exit 0 "$MPDEM" report fit.lock.json -o from_lock
  expect_exit 0 "$MPDEM" report fit.json -o from_manifest
  for d in from_lock from_manifest; do
    expect_nonempty $d/index.html
    expect_nonempty $d/summary.md
    n=$(ls $d/*.png | wc -l)
    [ "$n" -ge 2 ] || { ls -la $d; fail "only $n PNG files in $d"; }
    for f in $d/*.png; do
      expect_eq 89504e470d0a1a0a "$(head -c 8 "$f" | od -An -tx1 | tr -d ' \n')" "PNG signature of $f"
    done
    for f in $d/*.svg; do contains "$f" "<svg"; done
  done
  diff -r from_lock from_manifest
  # A lock whose artifacts are not in the given cache: exit 1, named.
  mkdir empty_cache
  expect_exit 2 "$MPDEM" report fit.lock.json -o x --cache empty_cache
  contains err.txt "no index.sqlite"
  # A manifest without a report stage.
  sleep_manifest
  expect_exit 2 "$MPDEM" report m.json -o y
  contains err.txt "no task of kind \`report\`"
  ;;
*)
  fail "unknown case $case_name"
  ;;
esac
pass "$case_name"
