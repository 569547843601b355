#!/usr/bin/env bash
# Issue 8: runs the performance benches and the Python baselines on this
# machine, in one go, and writes docs/performance.md (tables of ours against
# each baseline, medians and ratios from this run) and
# docs/ekf_step_vs_mesh.png. Takes about 22 minutes on the quiet 2-core box from
# a cold build, about 8 with the build warm.
#
#   scripts/performance.sh            # everything
#   ONLY_TAIL=1 scripts/performance.sh   # keep the benches, redo the rest
#
# Every number in docs/performance.md comes from the files this script
# writes under out/performance/ and target/criterion/.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
OUT=out/performance
mkdir -p "$OUT"
PY=${PYTHON:-.venv/bin/python}
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
log() { echo "== $(date -u +%H:%M:%S) $*"; }
[ -n "${ONLY_TAIL:-}" ] || : > "$OUT/commands.txt"
cut -d' ' -f1-3 /proc/loadavg > "$OUT/load_start.txt"
run() { echo "$*" >> "$OUT/commands.txt"; "$@"; }

if [ -z "${ONLY_TAIL:-}" ]; then
log "build"
run cargo build --release -p rotor-model --example export_truth_model --example truth_profile
run cargo build --release -p ekf --example export_paper_step --example modal_step_profile
run cargo build --release -p cosim-harness --bin rotorsim

log "export the model matrices for the baselines"
run target/release/examples/export_truth_model "$OUT/truth_model.json"
run target/release/examples/export_paper_step "$OUT/paper_step.json"

log "baselines (Python, single-threaded BLAS)"
rm -f "$OUT/numpy_truth_2.json" "$OUT/filterpy_step_2.json"
run "$PY" python/baselines/numpy_truth.py "$OUT/truth_model.json" --repeat 3 --json "$OUT/numpy_truth.json"
run "$PY" python/baselines/filterpy_step.py "$OUT/paper_step.json" --repeat 3000 --json "$OUT/filterpy_step.json"

log "criterion benches"
# Only this run's numbers: the report lists every bench id it finds in these groups.
for g in truth_paper_5s_10us truth_runups_2_threads estimator_step ekf_step lu_solve_n_rhs fmi_overhead \
    fmu_paper_5s scenario_paper_forward_5s fmu_load; do
  rm -rf "target/criterion/$g"
done
run cargo bench -p rotor-model --bench truth -- 'truth_paper_5s_10us|truth_runups_2_threads' 2>&1 | tee "$OUT/bench_truth.txt" | grep -E '^[a-z].*time:|time:' || true
run cargo bench -p ekf --bench estimator -- estimator_step 2>&1 | tee "$OUT/bench_estimator.txt" | grep -E 'time:' || true
rm -f "$OUT/ekf_step_notes.txt"
EKF_STEP_NOTES="$ROOT/$OUT/ekf_step_notes.txt" EKF_STEP_PNG="$ROOT/docs/ekf_step_vs_mesh.png" run cargo bench -p ekf --bench step 2>&1 | tee "$OUT/bench_step.txt" | grep -E 'time:|wrote|not timed' || true
run cargo bench -p fmu-export --bench fmi_overhead 2>&1 | tee "$OUT/bench_fmi.txt" | grep -E 'time:' || true
run cargo bench -p cosim-harness --bench scenario 2>&1 | tee "$OUT/bench_scenario.txt" | grep -E 'time:' || true

log "baselines again, after the benches (the report takes the faster median of the two)"
run "$PY" python/baselines/numpy_truth.py "$OUT/truth_model.json" --repeat 3 --json "$OUT/numpy_truth_2.json"
run "$PY" python/baselines/filterpy_step.py "$OUT/paper_step.json" --repeat 3000 --json "$OUT/filterpy_step_2.json"

fi  # ONLY_TAIL: rerun only the scenario timing, the profile and the report

log "the paper scenario through the FMU with both estimators (rotorsim)"
rm -f "$OUT"/rotorsim_wall_*.txt
for i in 1 2 3; do
  if /usr/bin/time -f "%e" -o "$OUT/rotorsim_time.txt" target/release/rotorsim run --quiet --no-plots \
      --out "$OUT/rotorsim" paper-forward > "$OUT/rotorsim_$i.log" 2>&1; then
    tail -n 1 "$OUT/rotorsim_time.txt" > "$OUT/rotorsim_wall_$i.txt"
  else
    echo "rotorsim failed (see $OUT/rotorsim_$i.log)"
  fi
done
echo "target/release/rotorsim run --quiet --no-plots --out $OUT/rotorsim paper-forward (3 times, /usr/bin/time)" >> "$OUT/commands.txt"

log "profile pass (callgrind): truth sub-steps before and after the fused kernel"
if command -v valgrind > /dev/null; then
  for m in blocked-gemv blocked full modal; do
    run valgrind --tool=callgrind --callgrind-out-file="$OUT/callgrind.truth.$m" \
      target/release/examples/truth_profile "$m" 0.8 > "$OUT/callgrind.$m.log" 2>&1
    callgrind_annotate "$OUT/callgrind.truth.$m" > "$OUT/callgrind.$m.annotate.txt" 2> /dev/null || true
    head -n 40 "$OUT/callgrind.$m.annotate.txt" > "$OUT/callgrind.$m.top.txt"
  done
  # per sub-step: the difference of a 0.4 s and the 0.8 s run (40,000 sub-steps, set-up cancels)
  for m in blocked modal; do
    run valgrind --tool=callgrind --callgrind-out-file="$OUT/callgrind.truth.$m.0.4" \
      target/release/examples/truth_profile "$m" 0.4 > "$OUT/callgrind.$m.0.4.log" 2>&1
  done
  # EKF: the 300 steps in contact from t = 0.700 s, collected inside `contact_steps` only
  for cfg in paper stabilised; do
    run valgrind --tool=callgrind --callgrind-out-file="$OUT/callgrind.ekf.$cfg" --toggle-collect='*contact_steps*' \
      target/release/examples/modal_step_profile "$cfg" modal 1 > "$OUT/callgrind.ekf.$cfg.log" 2>&1
  done
fi

log "machine"
{
  echo "date: $(date -u '+%Y-%m-%d %H:%M UTC')"
  echo "cpu: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc --all) cores, $(grep -q avx512f /proc/cpuinfo && echo 'AVX-512' || echo 'AVX2, no AVX-512')"
  echo "rustc: $(rustc --version)"
  echo "commit: $(git rev-parse --short HEAD)"
  echo "python: $($PY --version 2>&1)"
  echo "load average at the start: $(cat "$OUT/load_start.txt"), at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
} > "$OUT/machine.txt"

log "write docs/performance.md"
run "$PY" python/baselines/performance_report.py --out "$OUT" --criterion target/criterion --doc docs/performance.md
log "done"
