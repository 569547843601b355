#!/usr/bin/env bash
# The project's test command (README): installs what a fresh machine lacks,
# then runs every test of the workspace in release mode (the physics tests
# run hundreds of thousands of sub-steps; the Python cross-checks use the
# pinned venv that setup.sh creates).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
# `cargo test` links the rlib only; the FMU tests pack the cdylib
# (target/release/libfmu_export.so), so build every artefact first.
cargo build --workspace --release --locked
cargo test --workspace --release --locked --no-fail-fast "$@"
