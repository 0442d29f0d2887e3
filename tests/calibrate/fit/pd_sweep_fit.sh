#!/usr/bin/env bash
# The law fits a sweep of elastic PD grains at reduced resolution with R2 > 0.98 on every
# fitted case and predicts the two held-out cases (ratio:0.25 and an irregular rate vector)
# with R2 >= 0.95 (docs/validation.md). Runs pipelines/elastic_fit.json through the real CLI
# at nodes_across 8 (16 steps to strain 0.2, the CI-sized form; the committed manifest uses
# 10) and checks every case's R2, that the four free parameters are identified with none at a
# bound, and the prediction stage's split into fitted and held-out cases.
# Usage: pd_sweep_fit.sh MPDEM_EXE SOURCE_DIR
set -euo pipefail
mpdem="$1"
source_dir="$2"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
"$mpdem" run "$source_dir/pipelines/elastic_fit.json" --stage predict --cache "$work/cache" \
  --lock "$work/elastic_fit.lock.json" --set pd.nodes_across=8 --set pd.steps=16 \
  -j 2 --threads-per-task 1 -q || fail "run exited $?"
summary="$("$mpdem" show fit --json --cache "$work/cache" | jq .summary)"
echo "$summary" | jq -c '{r2, cases: (.cases | map_values(.r2)), parameters: (.parameters | map_values(.value))}'
[ "$(echo "$summary" | jq '.identifiable')" = true ] || fail "fit not identifiable"
[ "$(echo "$summary" | jq '[.cases[] | select(.weight > 0)] | length')" = 4 ] || fail "expected 4 fitted cases"
low="$(echo "$summary" | jq -r '[.cases | to_entries[] | select(.value.weight > 0 and .value.r2 <= 0.98) | "\(.key) R2 \(.value.r2)"] | join(", ")')"
[ -z "$low" ] || fail "fitted cases with R2 <= 0.98: $low"
bound="$(echo "$summary" | jq -r '[.parameters | to_entries[] | select(.value.free and .value.at_bound) | .key] | join(", ")')"
[ -z "$bound" ] || fail "free parameters at a bound: $bound"
prediction="$("$mpdem" show predict --json --cache "$work/cache" | jq .summary)"
echo "$prediction" | jq -c '{held_out, cases: (.cases | map_values({r2, held_out}))}'
[ "$(echo "$prediction" | jq -c '.held_out')" = '["ratio:0.25","[1,0.8,0.6,0.4,0.2,0,1,0.8,0.6,0.4,0.2,0]"]' ] ||
  fail "held-out cases: $(echo "$prediction" | jq -c '.held_out')"
[ "$(echo "$prediction" | jq '.cases | length')" = 6 ] || fail "expected 6 predicted cases"
poor="$(echo "$prediction" | jq -r '[.cases | to_entries[] | select(.value.held_out and .value.r2 < 0.95) | "\(.key) R2 \(.value.r2)"] | join(", ")')"
[ -z "$poor" ] || fail "held-out cases predicted with R2 < 0.95: $poor"
# The prediction of a fitted case is the fit's own model curve.
same="$(jq -n --argjson f "$summary" --argjson p "$prediction" '($f.cases.uniaxial.r2 - $p.cases.uniaxial.r2) | fabs < 1e-12')"
[ "$same" = true ] || fail "prediction of the fitted uniaxial case differs from the fit's"
echo "ok: elastic PD sweep (n = 8) fits four cases with R2 > 0.98 and predicts the two held out with R2 >= 0.95"
