#!/usr/bin/env bash
# The import -> fit chain through the real CLI: a sweep of import.plate_curves over the four
# cases of data/examples/plate_curves_example.csv fanned into calibrate.multipoint_fit.
# Usage: cli_import_fit.sh MPDEM_EXE SOURCE_DIR
set -euo pipefail
mpdem="$1"
source_dir="$2"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
cat > fit.json <<JSON
{
  "pipeline": "fit_example",
  "stages": {
    "curves": {
      "kind": "import.plate_curves",
      "params": {"file": "${source_dir}/data/examples/plate_curves_example.csv",
                 "radius_m": 5e-4, "youngs_modulus_Pa": 5e9, "poisson_ratio": 0.4},
      "sweep": {"case": ["uniaxial", "triaxial", "ratio:0", "ratio:0.5"]}
    },
    "fit": {"kind": "calibrate.multipoint_fit", "inputs": {"curves": "curves"},
            "params": {"free": ["A", "p", "m", "beta"]}}
  }
}
JSON
source "$source_dir/tests/lib/checks.sh"

"$mpdem" run fit.json --cache cache -q || fail "run exited $?"
summary="$("$mpdem" show fit --json --cache cache)"
grep -q '"identifiable": true' <<<"$summary" || fail "fit not identifiable: $summary"
grep -q '"termination": "CONVERGENCE"' <<<"$summary" || fail "fit did not converge"

# A second run reuses every task.
out="$("$mpdem" run fit.json --cache cache 2>&1)"
grep -q "5 cached" <<<"$out" || fail "rerun recomputed: $out"

# Bad parameters are user errors naming the JSON path (exit 2, nothing computed).
set +e
err="$("$mpdem" run fit.json --cache cache --set 'fit.free=["A","q"]' 2>&1)"; rc=$?
set -e
[ "$rc" -eq 2 ] || fail "bad free parameter: exit $rc, expected 2"
grep -q "stages.fit.params" <<<"$err" && grep -q "unknown parameter 'q'" <<<"$err" || fail "message: $err"

# A case that is not in the file is bad input, found when the manifest is read (exit 2, nothing
# computed): the message names the JSON path, the file and its case list.
expect_exit 2 "$mpdem" run fit.json --cache cache --set 'curves.case=nonsense' --json
contains err "stages.curves.params.case (from --set curves.case): 'nonsense' is not in"
contains err "plate_curves_example.csv (cases: uniaxial, triaxial, ratio:0, ratio:0.5)"
echo "ok"
