#!/usr/bin/env bash
# The project's main job (README): the paper's Section 4 scenario with the
# built-in defaults. Installs what a fresh machine lacks first.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
out="${1:-out}"
mkdir -p "$out"
cargo run --release --locked -p rotor-model --example paper_run -- 0.2 1 | tee "$out/paper-forward.txt"
cargo run --release --locked -p rotor-model --example paper_run -- 0.5 1 | tee "$out/paper-backward.txt"
echo "main job: results in $out/"
