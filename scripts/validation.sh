#!/usr/bin/env bash
# Regenerates the validation against Spiller & Söffker 2021, Section 4
# (issue 6) into one folder: REPORT.md, figures/*.png, tables/*.csv,
# runs/ (the harness's FMU runs) and report.json. Then copies REPORT.md,
# report.json, figures/ and tables/ to docs/validation/ (not for --quick).
#
#   scripts/validation.sh                 # full: 10 seeds, 12 × 12 map, 32 readings (~5–10 min on 2 cores)
#   scripts/validation.sh --quick         # the reduced version of CI, into out/validation-quick
#   VALIDATION_OUT=DIR scripts/validation.sh [validation report options]
#
# Options after the script name go to `validation report` (see
# `target/release/validation report --help`: --seeds, --robustness-seeds,
# --estimators, --map, --no-progress).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
quick=0
for a in "$@"; do
    [ "$a" = "--quick" ] && quick=1
done
if [ "$quick" = 1 ]; then
    out="${VALIDATION_OUT:-out/validation-quick}"
else
    out="${VALIDATION_OUT:-out/validation}"
fi
# fmu-export's cdylib (libfmu_export.so) is the rotor FMU the harness packs.
cargo build --release --locked -p fmu-export -p validation
start=$(date +%s)
./target/release/validation report --out "$out" "$@"
end=$(date +%s)
echo "validation: regenerated $out in $((end - start)) s"
if [ "$quick" = 0 ]; then
    rm -rf docs/validation/figures docs/validation/tables
    mkdir -p docs/validation
    cp -r "$out/REPORT.md" "$out/report.json" "$out/figures" "$out/tables" docs/validation/
    echo "validation: copied REPORT.md, report.json, figures/ and tables/ to docs/validation/"
fi
