# Bad input: exit 2, one clear line on stderr naming where, nothing written to the cache.
source "$(dirname "$0")/lib.sh" "$@"
mkdir -p pipelines
check() {  # check EXPECTED_FRAGMENT MPDEM_ARGS...
  local want=$1; shift
  expect_exit 2 "$MPDEM" "$@"
  [ "$(wc -l < "$WORK/err")" = 1 ] || { cat "$WORK/err"; fail "expected one line on stderr for: $*"; }
  contains "$WORK/err" "$want"
  expect_absent "$MPDEM_CACHE" "cache written for a rejected input: $*"
  return 0
}
printf '{\n  "stages": {\n    "a": {"kind": "util.sleep",}\n  }\n}\n' > pipelines/bad.json
check "pipelines/bad.json:3:" run pipelines/bad.json
check "invalid JSON" run pipelines/bad.json
echo '{"stages": {"fit": {"kind": "util.slep"}}}' > pipelines/x.json
check "pipelines/x.json: stages.fit.kind: unknown stage kind 'util.slep' (did you mean 'util.sleep'?)" run pipelines/x.json
echo '{"stages": {"fit": {"kind": "util.sleep", "params": {"milisecond": 3}}}}' > pipelines/x.json
check "stages.fit.params.milisecond: unknown parameter 'milisecond' of util.sleep (did you mean 'milliseconds'?)" run pipelines/x.json
echo '{"stages": {"fit": {"kind": "util.sleep", "params": {"milliseconds": "3"}}}}' > pipelines/x.json
check "stages.fit.params.milliseconds: expected an integer, got a string" run pipelines/x.json
echo '{"stages": {"fit": {"kind": "util.sleep", "params": {"milliseconds": -3}}}}' > pipelines/x.json
check "stages.fit.params.milliseconds: value -3 is out of bounds: must be >= 0" run pipelines/x.json
echo '{"stages": {"fit": {"kind": "util.crash", "params": {"mode": "segfalt"}}}}' > pipelines/x.json
check "'segfalt' is not one of: abort, segfault (did you mean 'segfault'?)" run pipelines/x.json
echo '{"stages": {"pd": {"kind": "util.sleep"}, "fit": {"kind": "util.sleep", "inputs": {"curves": "pdd"}}}}' > pipelines/x.json
check "stages.fit.inputs.curves: unknown input stage 'pdd' (did you mean 'pd'?)" run pipelines/x.json
echo '{"stages": {"a": {"kind": "util.sleep", "inputs": {"x": "b"}}, "b": {"kind": "util.sleep", "inputs": {"x": "a"}}}}' > pipelines/x.json
check "stages: cycle: a -> b -> a" run pipelines/x.json
echo '{"stages": {"a": {"kind": "util.sleep", "sweep": {"value": []}}}}' > pipelines/x.json
check "stages.a.sweep.value: empty sweep" run pipelines/x.json
echo '{"stages": {"a": {"kind": "util.sleep", "params": {"file": "missing.csv"}}}}' > pipelines/x.json
check "stages.a.params.file: file not found: $WORK/pipelines/missing.csv" run pipelines/x.json
echo '{"stages": {"a": {"kind": "util.sleep"}}}' > pipelines/ok.json
check "--stage 'b': unknown stage" run pipelines/ok.json --stage b
check "--set 'a.milliseconds': expected STAGE.PARAM=VALUE" run pipelines/ok.json --set a.milliseconds
check "(from --set a.milliseconds): value -1 is out of bounds" run pipelines/ok.json --set a.milliseconds=-1
check "cannot read the manifest" run pipelines/none.json
check "unknown benchmark 'nope'" bench nope
check "-j 0: must be >= 1" run pipelines/ok.json -j 0
# Plan reports the same errors and never creates a cache either.
echo '{"stages": {"a": {"kind": "util.sleep", "inputs": {"x": "b"}}, "b": {"kind": "util.sleep", "inputs": {"x": "a"}}}}' > pipelines/x.json
check "stages: cycle: a -> b -> a" plan pipelines/x.json
# An unwritable cache directory (a path under a regular file): exit 2, nothing written.
touch afile
expect_exit 2 "$MPDEM" run pipelines/ok.json --cache afile/cache
contains "$WORK/err" "cache directory"
expect_absent pipelines/ok.lock.json "lock written although the cache was unusable"
# A valid manifest still runs after all that.
expect_exit 0 "$MPDEM" run pipelines/ok.json -q
pass "user errors"
