#!/usr/bin/env bash
# Rewrites the README's stage reference from `mpdem stages --markdown`.
set -euo pipefail
exe=${1:-build/bin/mpdem}
readme=$(dirname "$0")/../../README.md
generated=$(mktemp)
"$exe" stages --markdown > "$generated"
awk -v gen="$generated" '
  /<!-- stages:begin -->/ {print; while ((getline line < gen) > 0) print line; skip=1; next}
  /<!-- stages:end -->/ {skip=0}
  !skip' "$readme" > "$readme.tmp"
mv "$readme.tmp" "$readme"
rm -f "$generated"
