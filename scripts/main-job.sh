#!/usr/bin/env bash
# The project's main job (README): the paper's Section 4 scenarios with the
# built-in defaults — the rotor FMU (truth, 10 µs internal step) run by the
# harness with the `paper` and `stabilised` estimators, forward (μ = 0.2)
# and backward (μ = 0.5) whirl. Each writes results.csv, summary.json and
# PNG plots under OUT (default: out/). Installs what a fresh machine lacks
# first.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
out="${1:-out}"
# rotorsim packs the FMU from the libfmu_export.so built beside it
cargo build --release --locked -p fmu-export -p cosim-harness
for scenario in paper-forward paper-backward; do
  target/release/rotorsim run "$scenario" --out "$out/$scenario"
done
echo "main job: results in $out/"
