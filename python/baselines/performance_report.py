"""Writes docs/performance.md from one run of scripts/performance.sh.

Reads the baselines' JSON (out/performance/), criterion's estimates
(target/criterion/<group>/<id>/new/estimates.json, median point estimates)
and the callgrind totals; every ratio is between numbers of the same run.
Standard library only.
"""

import argparse
import json
import re
import statistics
from pathlib import Path


def median_s(crit, group, *ident):
    p = Path(crit, group, *ident, "new", "estimates.json")
    if not p.exists():
        return None
    return json.loads(p.read_text())["median"]["point_estimate"] * 1e-9


def ids(crit, group, *prefix):
    """Bench ids present under target/criterion/<group>/<prefix…> (this run's: the script
    removes the groups it reruns first)."""
    d = Path(crit, group, *prefix)
    if not d.is_dir():
        return []
    return sorted(x.name for x in d.iterdir() if x.is_dir() and x.name != "report")


def fmt(t):
    if t is None:
        return "–"
    if t >= 1.0:
        return f"{t:.2f} s"
    if t >= 1e-3:
        return f"{t * 1e3:.1f} ms"
    return f"{t * 1e6:.1f} µs"


def ratio(a, b):
    if a is None or b is None or b == 0:
        return "–"
    return f"{a / b:.1f}×"


def callgrind_total(path):
    if not path.exists():
        return None
    m = re.search(r"([\d,]+) \(100\.0%\)\s+PROGRAM TOTALS", path.read_text())
    return int(m.group(1).replace(",", "")) if m else None


def callgrind_summary(path):
    """Instructions of a callgrind out file (its `summary:` line), or None."""
    if not path.exists():
        return None
    m = re.search(r"^summary: (\d+)", path.read_text(), re.M)
    return int(m.group(1)) if m else None


def callgrind_top(path, k=6):
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        m = re.match(r"\s*([\d,]+) \(\s*([\d.]+)%\)\s+(.*)", line)
        if m and "PROGRAM TOTALS" not in line:
            name = m.group(3)
            name = re.sub(r"\[.*\]$", "", name).strip()
            name = name.split("/")[-1]
            rows.append((m.group(2), name[:110]))
    return rows[:k]


GOALS = []
STABILISED_HOW = """How. Physical coordinates (`structured-faer`, `dense-*`): the sub-step Jacobians
F_j = Φ + D_j E_Jᵀ differ from Φ in 4 columns, so their product is formed in low-rank
form, Λ = Φ^N + Σ_j (Φ^{N−1−j} D_j) R_j with R_j the 4 rows J of the partial product,
from precomputed powers of Φ (`ekf/src/rotor_process.rs`, test
`low_rank_product_equals_the_chain_of_products`, 1e-12); the dense F P Fᵀ of the product
remains. Modal coordinates (`modal`: `coordinates = "modal"` on `ekf::ModalBackend`):
Φ_h and its powers are block diagonal and the contact correction of sub-step j is
W_{N−1−j} Γ_c J_j with W_l = Φ^l Γ_c precomputed, so Λ_N = Φ^N + L Rᵀ; the 40 columns
[W_0 … W_19] have numerical rank 20 (singular values fall to 3.4e-14 of the largest at
the 20th, then 1e-17; only those below 1e-15 are dropped), so the correction has rank ≤ 20
whatever the number of contact sub-steps, and the predict is the block sweeps of the
paper step plus O(n² r) terms."""
TRUTH_DEFAULT = "Modal"
# Instructions per step at the start of sessions 5 (commit 0a8a922) and 6 (commit df21037),
# measured on the AMD EPYC (AVX2) machine with the commands of scripts/performance.sh (rerun
# them at those commits to check).
BEFORE = [
    ("session 5 start", "0a8a922", {"truth sub-step, `modal`": 3352, "EKF `paper` step, modal": 177700,
                                   "EKF `stabilised` step, modal": 767300}),
    ("session 6 start", "df21037", {"truth sub-step, `modal`": 2447, "truth sub-step, `blocked`": 4590,
                                   "EKF `paper` step, modal": 135596, "EKF `stabilised` step, modal": 528360}),
]
SWEEP_NOTES = """`modal` is `ekf::ModalBackend` on the `rotor_model::block_diagonalize` coordinates of
the same trapezoidal step; `sparse-banded` is the sparse back end on the band LU of
`docs/sparse-study.md`. Since session 4 `block_diagonalize` refines every block larger
than 2 × 2 at its own scale (`BlockDiagSettings::levels`, `docs/blockdiag.md`): the slow
roots of the overdamped modes crowd near −1/α = −500 1/s, and their individual eigenvectors
are inaccurate at the scale of the whole matrix although most of the cluster is well
conditioned at its own. The largest dense block per bending plane is now 10, 12, 16, 22
states at 8, 16, 32, 64 elements (14, 26, 75, 150 before), cond(T) 137 / 172 / 748 / 7.0e3
on session 4's Intel AVX-512 machine and 223 / 215 / 746 / 8.7e3 on session 5's AMD EPYC
(AVX2; `cargo run --release -p rotor-model --example block_diagonal`): the grouping
follows the rounding of faer's eigenvectors, which depends on the SIMD path it takes.
At 128 elements no refinement step stays within cond ≤ 1e3 (the first one would take
cond(T) from 630 to 7.5e4, and the filter with R = 1e-12 then diverged, with the fused step
of session 4), so its 301-state
block stays and the modal predict there is O(n b²) with b ≈ 300, not O(n²)."""
WHAT_IS_LEFT = """Every goal marked NOT met in the table at the top, with where its time goes
(instruction counts from the callgrind table above, AVX2 code paths):

- EKF `paper` step (fastest: `modal`). Sessions 4 and 5 took it from 296k to about 136k
  instructions, session 6 to 117k (bit for bit; see the profile notes). Sessions 4–5: the
  fused predict + update (one sweep), then in session 5 the sweep in 4-column register
  tiles (74k → 36k, bit for bit the column sweep), `P·G` and `P·R` by a register-tile panel
  product (bit for bit faer's at these sizes) and the cheaper process model (15k → 9k).
  What is left per step (AVX2 path): the sweep ≈ 36k (its rank loop ≈ 12k), `W = PΛᵀ` ≈ 8k
  (about half since session 10), the larger-block faer products ≈ 7–10k, `P·G` ≈ 14k, `S`
  ≈ 3.5k. Session 10 ran on a Zen 5 EPYC with AVX-512, where the baselines are about twice
  as fast as on sessions 5–9's AVX2 EPYC (filterpy 92–95 µs against 164–174 µs): the
  sweep's tiles and the panel products now use 8-row AVX-512 registers there, bit for
  bit, and the step went from 6.39 µs (session 9's code on this machine) to about 6.0–6.3
  µs, 15× filterpy; the 20× goal needs about 4.6 µs here. Session 11 gave some of it
  back for correctness: the update's second sweep (see the profile notes) costs 115.6k →
  123.3k instructions (+6.7 %) and 1–5 % of the time. Session 12 took about 4–6 % off
  (interleaved runs; the big blocks' products in register tiles, the neighbour-free rows
  of the predict's sweep: profile notes). Its three runs of this script within 25
  minutes gave 5.4 µs against filterpy's 91.0 µs (16.8×), 6.1 µs against 88.3 µs (14.4×)
  and 6.1 µs against 95.4 µs (15.7×, the committed run) for the same code of the paper
  step: the machine's speed for our step varies more than filterpy's, and the 20× goal
  needs 4.4–4.8 µs. Session 13 took about 7 % more off the paper step (the big blocks'
  rows `Λ_I W[I, :]` in place with the block in registers, and no `memcpy` call for a
  column's last entries) and about 11 % off the stabilised one (its low-rank set-up on
  slices instead of nalgebra's element iterators), bit for bit: profile notes. Its three
  runs of this script, one per change, on a machine slower than session 12's (filterpy
  104–113 µs against 88–95): 6.6 µs against 104.3 µs (15.9×), 6.8 against 112.7 µs
  (16.7×) and 6.7 against 108.5 µs (16.2×, the committed run, at the last change).
  Session 14 left the paper step almost as it was (−1.4 % of its instructions; the 8-column and
  32-row tiles it tried were no faster: profile notes); its run of this script, at its
  last change: 6.6 µs against 113.0 µs (17.2×; filterpy's first round, under load, took
  198.4 µs). Session 15 did not change the EKF (the same 111.9k instructions, the same
  digests); its run gave 8.3 µs against 116.3 µs (14.1×), and five runs of
  `modal_step_profile paper modal 200` after it 7.1–8.7 µs, against 6.1–7.3 µs for the same
  code in session 14: our step's speed follows the machine's phase. Session 16 changed
  the estimator's modal basis (no dense block left on the paper rotor, its 2 × 2 blocks
  first; the modal filter's bits change, its agreement with the physical one does not:
  profile notes) and took 7.8 % off the paper step's instructions (111.9k → 103.2k) and
  3.2 % off the stabilised one's (375.9k → 363.7k); interleaved whole-process runs
  against session 15's build gave 0.876× (median 6.52 → 5.71 µs, fastest 4.85 µs, in a
  fast phase of the machine) and 0.91× (9.77 → 8.91 µs, in a slow one). Its first run of
  this script, in a slow phase (numpy's two rounds 5.63 and 3.04 s, the truth 36.0× numpy
  with no truth code changed), gave 9.2 µs against filterpy's 107.7 µs (11.7×); the run
  committed here is the second, decided on before it ran: 8.5 µs against 125.3 µs
  (14.7×). Where the time went before session 16's basis (perf samples of
  `modal_step_profile paper modal 400`, charged to the back end's parts on their
  stacks): the two sweeps 43 %, `U = P⁻ Hᵀ` 9 %, `W = P Λᵀ` of the small blocks 9 %, the
  big blocks' `Λ_I W[I, :]` 7 % and `P[:, J] Λ_Jᵀ` 5 %, the low-rank set-up 3 %, the
  process model, the gain, the Cholesky factor and the rest of the filter about 24 %;
  after it: the sweeps 54 %, `W = P Λᵀ` 12 %, `U` 10 %, the low-rank set-up 5 %, the rest
  about 19 %. Session 17 took the update's sweep out where the estimator's basis allows it
  (every block 1 × 1 or 2 × 2, the 2 × 2 blocks nearly normal: the paper rotor's since
  session 16): `U` from the old P and P⁺ in one sweep, the Joseph form of the gain `U S⁻¹`
  in m = 4 rank terms (profile notes); in-process A/B runs 0.919–0.941× against the two
  sweeps, whole-process runs against session 16's build median 8.46 → 7.95 µs, fastest
  5.93 → 5.49 µs. Its run of this script (the committed one, decided on before it ran):
  6.8 µs against filterpy's 108.1 µs (16.0×; filterpy's first round took 154.8 µs). Where
  the time goes now (perf samples): the sweep 36 %, `U`'s panel product `P (Λᵀ Hᵀ)` 11 %,
  `W = P Λᵀ` 11 %, the rest of `U` 7 %, the update's terms (`S⁻¹`, `U N`) 6 %, the
  low-rank set-up 3 %, the process model, `S`, the gain and the rest of the filter about
  26 %. Sessions 18 and 19 did not change the EKF code. Session 19's run of this script
  (the committed one) gave 5.7 µs against filterpy's 123.5 µs (21.8×; filterpy's second
  round took 197.1 µs): the same code as session 17's 16.0×, so the 20× goal is met in
  this run by the machine's phase as much as by the code, and the ≤ 5 µs aim is still
  not. Session 19 tried and dropped writing `W = P Λᵀ` inside the sweep, each column
  group's blocks just before its tiles, so that `W` is read back from L1 (profile notes):
  no gain. Callgrind does not see the one sweep: under valgrind faer runs its AVX2 code,
  whose basis of the paper rotor keeps blocks of 3, 3 and 4 states, and there the default
  takes the two sweeps (103.4k instructions, 103.2k in session 16). The FMA floor of the covariance kernels (`ekf/examples/fma_rate.rs`: 0.19–0.22
  ns per 8-lane FMA with 8 or more chains in flight) is about 2 µs: the sweeps' lower
  halves about 2,900 entries each with 5 (predict) and 8 (update) FMAs, `U` and `Y = P R`
  74 × 74 by 4 and by 2; the ≤ 5 µs aim leaves the process model, the gain and the
  sweeps' loads, stores and mirror about 3 µs. In session 12, where the
  time went (rdtsc around the back end's parts, TSC cycles at 2.6 GHz per step in
  contact): the update's sweep ≈ 3,200–3,700, the predict's sweep ≈ 2,700–3,000, the big
  blocks' products ≈ 2,400, `W = P Λᵀ` of the small blocks ≈ 950, `U = P⁻ Hᵀ` ≈ 1,300
  (about the FMA rate of the machine), the low-rank set-up ≈ 1,200 (`Y = P R` 440 of
  it), the rest of the step ≈ 2,000. The sweeps are bound by their per-entry overhead
  (loads, stores, the mirror's transposes and stores, bounds checks), not by their FMAs
  and not by memory: an isolated timing of the update's sweep gave 0.35 ns per lower
  entry with its 8 rank terms and 0.21 ns with none, at every n from 40 (in L1) to 100.
  What would remove a whole sweep (the update's terms appended to the next step's
  predict, P⁺ kept as P⁻ plus a rank-2m term) leaves P⁺ unformed after a step, which
  `Ekf::covariance` returns and the P-metric projection reads every step; session 14
  measured it at about 0.5 µs net (the update's sweep 1.7 µs in the step, 8 more terms in
  the predict's sweep 1.0 µs: profile notes), not done. Session 17 removed a sweep the
  other way, within the step (P⁻ unformed, P⁺ formed), on bases without larger blocks.
  There are no hardware counters
  in this VM and valgrind runs only the AVX2 code, so the rate is an estimate: session 9's
  code (its own kernels AVX2 only) did its 117k instructions in 6.39 µs, about 18 per ns.
  Tried and dropped in session 10: plain loops instead of the four tiny
  faer products of the rank terms (`Rᵀ Y`, `Z`, `H [L | Z]`, `U +=`): four extra faer
  calls cost about 0.1 µs each back to back, but replacing them gained nothing measurable
  (1 %, within the noise) and would have changed the bits; and `Y = P R` (2 columns, a
  faer call) as the register-tile panel product on R padded to 4 zero columns, which is
  bit for bit but was slower (interleaved runs: 7.05–7.61 against 6.94–7.22 µs). The
  modal filter is opt-in
  (`coordinates = "modal"`), not the default: it agrees with the physical filter to 9.9e-8
  relative in the state along the paper run into contact (test
  `ekf/tests/modal_equivalence.rs`, asserted 1e-6), not to 1e-12, because the per-block
  exponentials differ from the physical one at 1e-12 and the filter (R = 1e-12 m²)
  amplifies that, and the MHE refuses modal coordinates.
- EKF `stabilised` / `paper` (`modal`) stays within 4× because the stabilised step got
  cheaper with the paper step: 767k → 506k instructions (process model 399k → 194k in
  session 5, the rest in session 6, bit for bit), 443.5k in session 13 and 375.9k in
  session 14 (the model's unused pairs neither written nor read, `Λ x` of the sub-steps
  vectorised: profile notes), 3.36× the paper step's 111.9k; 363.7k and 3.53× the paper
  step's 103.2k since session 16's basis (AVX2 counts: session 17's one sweep is not on
  that path); 3.59× in session 17's run (24.2 µs). In time it was 3.3–4.6× in
  session 13's three runs of this script: its bench and the paper one run minutes apart,
  and the machine's speed changes in between. Its largest items now are the two sweeps
  (40 predict terms, then 8 update terms), the back end's low-rank set-up `Y = P R`,
  `Rᵀ Y`, `Z` (fixed by the rank-20 compressed factor) and the 20 sub-steps' propagation
  (the contact law, the unbalance's `sin_cos`, the speed profile's `exp`).
- Truth ≥ 50× numpy: met in session 15's run, 63.0× (ours 56.7 ms, numpy's better round
  3.58 s), after NOT met in session 14's, 48.8× (64.5 ms against 3.15 s), and 67.7× in
  session 13's (57.4 ms against 3.89 s), sessions 13 and 14 with the same truth code: the
  two numbers move with the machine's phases, in opposite directions in session 14's run
  (the FMI overhead moved with them, 0.51 → 0.89 → 0.56 µs, with no FMU code changed).
  Session 15 took 5.6 % off the sub-step's instructions, bit for bit (profile notes);
  the margin is still the machine's phase more than the code's. Session 16 did not change
  the truth code; its two runs of this script gave 36.0× (84.3 ms against 3.04 s, NOT met)
  and 67.2× (78.6 ms against 5.29 s, met; the committed run). Session 17 did not change it
  either; its run gave 35.3× (85.2 ms against 3.00 s, NOT met; numpy's first round took
  4.56 s). Session 18 put the modal step's column chunks on 64-byte boundaries, bit for
  bit (profile notes). Session 19's run (the committed one) gave 49.4× (76.4 ms against
  3.78 s; NOT met, by 1 %), while the same loop with its set-up, benched just before,
  took 58.3 ms (64.8×): the integration bench's ten samples split into 48.0–50.5 ms (3)
  and 63.9–77.3 ms (7), a change of the machine's phase within a minute.
- Truth ≥ 50× numpy and ≥ 20 run-ups/s: both met on session 10's Zen 5 machine (AVX-512,
  where the Modal kernels' 8-row chunks fill one register; run-ups 36–40 per second, the
  truth 53–56× numpy), and on sessions 8–9's AVX2 EPYC 50× was met by 6.6 % and 20
  run-ups/s was not (17.0). Modal (the default) takes 1,215 instructions per
  sub-step since session 15 (1,287–1,292 in sessions 9–14, 1,502 in session 8, 2,447 at
  the start of session 6, 3,352 at the start of session 5; out of contact the linear step with its probes ≈ 800, the rest
  ≈ 460: Hermite coefficients ≈ 50, the unbalance loop and formula ≈ 120, the contact loop
  ≈ 40, carry checks ≈ 55, in session 9's count; session 15 inlined the unbalance formula,
  its table sin/cos, `speeds` and the run-up grid: −72 in all). Session 8's quiet run (1,502 instructions): the loop 99.6 ms,
  48.7× numpy's 4.85 s, and 16.3 run-ups/s, each run-up with its own set-up. Session 9's
  first two runs were under heavy, varying load (numpy's own loop 5.06–7.20 s; Blocked,
  whose code did not change, 202–312 ms; 45.4× and 69.0×) and were discarded; its third
  run is the one above (numpy's first round 4.81 s, as quiet as session 8's). Interleaved
  runs of the session 8 and session 9 builds (`python/baselines/ab_truth.py`, whole
  processes, 25 each) gave 12–13 % less wall time, min and median. The run-ups scale
  worse than the single run: four on two threads take 1.24× the ideal (one set-up and two
  loops per thread, 10 + 2 × 90 ms), against 1.12× in session 8 (two run-ups with their
  set-ups per thread) — as if the two vCPUs shared one core's vector units, which a run
  that is faster on one thread leaves less room to share; not identified without
  hardware counters. Left: the external-force columns when the FMU input is 0 (the FMU's rotor
  only: the paper preset of these benches has no external force), merging the small
  dense blocks of a plane into one chunk, the 2 × 2 rows' diagonals only on the chunks
  that hold them (about 16).
- The paper scenario through the FMU (`fmu_paper_ekf_modal`) is met since session 6
  pipelined the FMUs onto the second core (session 8: 31–35× real time pipelined,
  21.5–23× serial; session 5: 19.9× serial). Callgrind of one serial iteration
  (2.66e9 instructions in session 5): the FMU's `fmi2DoStep` 1.69e9, the modal EKF 0.67e9,
  `contact_estimates` 0.05e9 (four strided rows of T per step), `Plan::new` 0.09e9, FMU
  instantiation 0.09e9 (each instance repeats the modal set-up), CSV 0.04e9 (0.10e9 before
  the zmij writer), the rest of the harness loop 0.02e9: the harness's own share is under
  3 %, so what is left is the truth and the EKF above.
- `rotorsim run paper-forward` runs both estimators of the scenario (`paper` and
  `stabilised`) in physical coordinates; `paper-backward` is the cheaper run (14.3e9
  against 24.8e9 instructions: forward rubs until the end, and the stabilised filter's
  contact Jacobian dominates). Wall times several times the CPU time seen earlier were
  machine load. The built-in scenarios stay in physical coordinates: modal ones would be
  several times faster but move the results by about 1e-8 relative.
- Mesh sweep at 128 elements, modal: on session 10's AVX-512 machine the fused modal
  filter diverged at step 5 (S not positive definite, pivot 3, −1.98e-11); found and fixed
  in session 11. The fused step took `U = P⁻ Hᵀ` from the old P (`Λ (P Λᵀ Hᵀ) + …`), which
  is algebraically but not numerically the product with the P⁻ its sweep rounds, and the
  Joseph form `P⁻ − K Uᵀ − U Kᵀ + K S Kᵀ` forgives errors in K but not in U: an error E
  enters P⁺ as `−K Eᵀ − E Kᵀ`, indefinite. Measured with a temporary print: on the rows of
  the two 301-state blocks E was 1e-9 of U (they cancel heavily), on the other rows 1e-12;
  session 10 had compared only `H U` with `H P⁻ Hᵀ` (1.4e-18) and ruled U out too early.
  Now the fused step forms P⁻ (the predict's sweep), takes U from it by the panel product,
  and runs the update as a second pass of the same tiled sweep (each entry's chain starts
  from P⁻): the same kernels as the separate predict and update, bit for bit
  (`ekf/tests/modal_fused_step.rs` asserts the bits; `ekf/tests/modal_fine_mesh.rs` runs
  60 steps at 128 elements; both fail on the old code). The cost is about 5 % of the
  paper step. P in modal coordinates at 128 elements has a largest eigenvalue of about 1.7e7
  and a smallest computed one of −8e-3 after 100 steps, −5e-4 after 600 (nalgebra's
  symmetric eigensolver, a temporary example; 5e-10 and 3e-11 of the largest), so the
  filter there works at the edge of double precision; a square-root form would remove
  that, not attempted.
- Mesh sweep: the 301-state block at 128 elements (above). A basis built from M, K, D
  (undamped modes, each mode's slow and fast root kept together as one 2 × 2 block) would
  see the structure `block_diagonalize(A)` cannot; not tried.
- Sparse solves: the band LU wins through its layout, not through fewer flops
  (`docs/sparse-study.md`); a band Cholesky of the Schur complement is not done.
- The machine is shared: read the ratios of one run, not the absolute times. The block
  grouping of `block_diagonalize` depends on the rounding of faer's eigenvectors, which
  depends on the SIMD instructions faer finds at run time (paper rotor: blocks 9 + 10,
  cond(T) 137, on an Intel Xeon with AVX-512 and on session 10's Zen 5 EPYC with AVX-512;
  3 + 5 + 10, cond(T) 223, on sessions 5–9's AMD EPYC with AVX2), so instruction counts and
  times are comparable only on one kind of CPU."""
PROFILE_NOTES = """Session 19 (same Zen 5 machine), EKF paper step, modal back end. Tried and
dropped, no code kept: `W = P Λᵀ` written by the sweep itself where `Λ` has no block larger
than 2 × 2, each 4-column group's blocks just before its tiles read them, so that `W` comes
back from L1 instead of L2 (P, W, Q and P⁺ take about 45 KB each, L1 is 48 KB). Bit for
bit (a unit test compared it with the sweep on the whole `W`). perf samples of
`modal_step_profile paper modal 100` (shares of the whole process, its set-up included):
the merged sweep 19.3 % against 13.4 % + 5.7 % for the sweep and `W` apart; interleaved
whole processes (`paper modal 200`, 8 each): median 6.95 against 6.30 µs, spreads 5.9–8.3
and 5.7–8.6 µs. So the re-read of `W` was not what
bounds the sweep. On the way: the first version passed a closure to `V4::vectorize`, and
with the fill's loops inlined LLVM left the closure's `call_once` shim (which has no
`#[inline(always)]`) out of line, outside the target features, so every intrinsic became
a call and the step took 85 µs; a type implementing `pulp::NullaryFnOnce` with an
`#[inline(always)]` `call` fixed that. The kernels that stay (`lower_sweep`, the panel
products) were checked in a profile of the committed build: no intrinsic appears there as
a function of its own.

Session 18 (same machine), truth, modal step. Changed: each group's columns are stored
in `#[repr(C, align(64))]` chunks of 8 rows instead of `[f64; 8]` (16-byte aligned, so
where a chunk sat on a cache line was the allocator's choice), so that one AVX-512 load
is one cache line. The same operations in the same order: `truth_profile modal 5.0`
digest fa3f51d862de384e before and after. Interleaved whole processes (a temporary
harness: one integrator cloned 8 times per process, each advanced 5 s): 10 processes per
build, median 58.0 → 54.8 ms, fastest 51.7 → 48.9 ms; 6 per build after clippy's loop
rewrites, median 54.0 → 53.0 ms, fastest 51.1 → 47.7 ms. That is 2–6 %, less than the
machine's own swings (51–74 ms within one process). Measured and not adopted: the
estimator's looser basis (max_condition 10: 62 blocks, none above 2 × 2, cond(T) 226
against 137) for the truth, 0.938× and 0.955× of the time, which changes every truth bit
and digest.

Session 17 (same Zen 5 machine), EKF paper step, modal back end. Changed:
where the estimator's basis has only 1 × 1 and 2 × 2 blocks and every 2 × 2 block is nearly
normal (`BlockDiagonalMatrix::allows_one_sweep`: Henrici's departure `‖b‖_F² / (|λ₁|² +
|λ₂|²)` after balancing the off-diagonal entries at most 10; the paper rotor's largest is
2.8), the fused step takes `U = Λ (P (Λᵀ Hᵀ)) + A (Bᵀ Hᵀ) + Q Hᵀ` from the old P (`A = [L |
Z]`, `B = [Z | L]`; Q Hᵀ kept between steps: the `Backend` contract now says Q is fixed
between `prepare` calls) and P⁺ in one sweep with the predict's rank terms and
`U N Uᵀ`, `N = G S G − 2 G`, `G = S⁻¹`: the Joseph form of the gain `U G`, m = 4 rank terms
instead of the 2m of `[K | V] [V | K]ᵀ`, and stationary in the gain, so the filter's gain
`U S⁻¹` differs from `U G` only to second order in P⁺. This is session 10's one-sweep step
again (dropped in session 11 for the 128-element mesh, whose 301-state blocks made the old
P's `U` differ from the sweep's by 1e-9), now only where an entry of `Λ P Λᵀ` is a sum of
at most four products; elsewhere, and with `ModalBackend::two_sweeps()`, the fused step
takes the two sweeps, bit for bit the separate path. Measured with a temporary in-process
A/B harness (two estimators on the same record stepped alternately in batches of 10):
the paper step 0.919–0.941× of `two_sweeps()` (three runs; medians 5.73 → 5.39 µs in a
fast phase, 8.77 → 8.26 µs in a slow one), of which the m update terms 0.934–0.939×
against the same one sweep with 2m; stabilised 0.989–0.993×. Against the separate path
(`ekf/tests/modal_fused_step.rs`, asserted 1e-12, the worst printed): states 5.6e-18 of
their σ and P 2.0e-14 of `√(P_ii P_jj)` (paper), 6.9e-14 and 2.4e-14 (stabilised);
`ekf/tests/modal_equivalence.rs` unchanged (9.92e-8, 1.48e-8); `process_digest` modal paper x
868473f275f40f60 P ececb2d17c593165, stabilised x c35495a2ebcaae03 P c7f989f967fcfaf9,
physical unchanged. Whole-process runs, interleaved (`modal_step_profile paper modal 60`,
20 each, session 16's build against this one): median 8.46 → 7.95 µs, fastest 5.93 →
5.49 µs. Callgrind does not see it (valgrind's AVX2 basis keeps blocks of 3, 3 and 4
states: the two sweeps, 103.4k instructions). Tried and dropped: `S⁻¹` as `L⁻ᵀ L⁻¹` with
one division per column instead of four triangular solves: within the noise (perf
shares of the update's terms and the solves 7.1 + 3.7 + 2.1 → 9.3 + 1.0 + 1.5 %), not kept.

Session 16 (same Zen 5 machine), EKF paper step, modal back end. Measured with a
temporary in-process A/B harness (not committed): two estimators on the same record in
one process, stepped alternately in batches of 10 steps, each batch timed, 1,200 batches
a run, the ratio of the two variants' medians (two copies of the same build: 0.992–0.998).
Per part, by temporary `Instant` timers around the back end's parts, of a 7.0 µs step:
the update's sweep 1.66 µs, the predict's 1.47, `U = P⁻ Hᵀ` 0.67, `W = P Λᵀ` of the small
blocks 0.55, the big blocks' rows `Λ_I W[I, :]` 0.50 and columns `P[:, J] Λ_Jᵀ` 0.36, the
low-rank set-up 0.21. `ekf/examples/fma_rate.rs` puts one AVX-512 FMA at 1.2–1.3 ns of
latency and 0.19–0.22 ns of throughput with 8–12 chains in flight (the same per
instruction as AVX2, so twice the lanes; three runs in the session): `U`, 74 × 74 by 4,
is 2,738 such FMAs, 0.52–0.60 µs, so it ran near that floor. Changed: (1) the estimator's modal basis (`modal_basis` in
`ekf/src/rotor_process.rs`): where `block_diagonalize` leaves dense blocks of at most 32
states, the decomposition with the looser bound 10 on the projector norm of a 1 × 1 or
2 × 2 block is taken if its dense blocks cost less (`Σ b²`) at a cond(T) at most twice
as large. On the paper rotor: no dense block left (52 of 1 × 1, 10 of 2 × 2), cond(T) 226
against 137; the step 0.920× (the big blocks' 0.86 µs gone; `W = P Λᵀ` and the predict's
sweep each about 0.15 µs dearer for the rows of the 2 × 2 blocks). (2) Those blocks first
in the basis (an exact permutation of T), so that the sweep's rows with neighbours fall in
the short rows of the lower half: 0.953–0.964×. (3) Bit for bit: `U` in 32-row tiles,
the last rows as one 16-row tile (`U` 0.94×), and the big blocks' rows 8 columns at a time
(0.91× of that part; the paper rotor has no big blocks any more, the finer meshes'
`ModalRotorProblem` keeps them). (1) and (2) change the modal filter's bits, not its
accuracy: `ekf/tests/modal_equivalence.rs` worst state 9.9e-8 against 1.0e-7 (paper) and
1.48e-8 (stabilised, as before); `process_digest` modal paper x b563705c6475a1c4 P
6533e3ff70ccfa4b, stabilised x 2fbc3e2ccbcc2b1c P abec5f0aa7f2a45d, physical unchanged.
Whole process runs, interleaved (`modal_step_profile paper modal 60`, 20 each, session
15's build against this one): median 6.52 → 5.71 µs (0.876×), fastest 5.77 → 4.85 µs.
Tried and dropped: the mirror's 8 × 4 transpose in 512-bit registers (4 unpacks and 4
two-source permutes instead of 4 extracts and two 4 × 4 transposes): 1.035×, slower; the
small blocks' `W = P Λᵀ` in explicit 8-row pieces instead of the compiler's loops: 1.04×
before (2), 1.12× after, slower; the finiteness test as `fma(x, 0, p)` instead of
`p + (x − x)`: 0.99×, within the noise, not kept.

Session 15 (same Zen 5 machine), truth sub-step, bit for bit (the state digest of
`truth_profile modal 5.0` stays fa3f51d862de384e; the EKF's digests are still session 11's).
A perf profile of the 5 s run-up (`perf record -e cpu-clock -F 20000` of `truth_profile
modal 5.0`) put `Rotor::unbalance_force_and_rate_with` at 10.2 % and
`TruthIntegrator::speeds` at 2.3 % of the samples, as functions of their own: they are
called from the dispatched run of sub-steps but were not inlined into it, so they ran as
baseline x86-64 code, a call each. They, the table `sin_cos` and the run-up grid's `at` and
`combine` are now `#[inline(always)]`: the same operations (Rust does not contract a
multiply and add), so the same bits. Callgrind (AVX2 code): `TruthIntegrator::run` of
`truth_profile modal 0.8`, inclusive, 101.70M → 95.93M instructions (1,271 → 1,199 per
sub-step), and this table's (0.8 s − 0.4 s) / 40,000 count 1,287 → 1,215. Tried and
dropped: each group's rows summed in two accumulators (the Φ z terms, then the inputs,
added at the end) to shorten the chain from one state to the next: no measurable
difference (task-clock of 8 runs each, two rounds: 96.6 and 95.5 ms against 90.8 and
96.7 ms for the build before), so the sub-step is not bound by that chain; it would also
have moved the bits.

Session 14 (same Zen 5 machine), bit for bit (the digests of
`ekf/examples/process_digest` are still session 11's). The stabilised step, by a sampling
profile of `modal_step_profile stabilised modal 40` (samples charged to the innermost ekf
frame): the two sweeps 19 %, `Λ x` of the 20 sub-steps (`BlockDiagonalMatrix::mul_vec`)
10 %, the panel products (`Y = P R`, `U = P⁻ Hᵀ`) 8 %, the test for active pairs 5 %.
Two causes: `mul_vec` was not inside a `pulp` dispatch, so it ran as x86-64 baseline (SSE2)
code, its big blocks' columns with scalar remainders; and the model wrote zeros into the
unused pairs of its 40 pairs of `[L | R]` (about 35 KB a step), which the back end then
scanned. Changed: (1) `ProcessModel::jacobian_pairs`, the number of leading pairs a model
wrote in this step. The back ends read only those (`Jacobian::BlockLowRank { pairs }`), the
model writes only those, and a count above the declared rank is `EkfError::TooManyPairs`.
`RotorProcess`'s modal form reports its k. Test `ekf/tests/jacobian_pairs.rs`: a wrapper
that declares 3 more pairs and fills them with NaN gives the same filter, bit for bit, on
the modal, dense and structured back ends; it fails when the filter ignores the count.
(2) `mul_vec` inside a `pulp` dispatch, its big blocks (up to 16 states) with `y` in
registers on whole padded columns: the same multiply and add per entry as nalgebra's
`gemv`. Test `block_diagonal_products_equal_dense_ones`, blocks of 3 to 23, bit for bit;
it fails with an FMA in place of the multiply and add. Callgrind (AVX2 code, instructions
per step): stabilised 443.5k → 435.6k (`mul_vec` in `pulp`) → 390.2k (the pairs) → 375.9k
(`y` in registers), paper 113.5k → 112.6k → 111.9k. Interleaved runs of `modal_step_profile
stabilised modal 40` after (1), 5 each: 19.5–20.6 µs against 20.8–23.7 µs for session
13's build (and one run at 26.1 µs under load). Tried and dropped for the paper step: the
sweeps' tiles below the diagonal 8 columns wide, mirrored by an 8 × 8 AVX-512 transpose
(fewer shuffles and loads of `A` per entry), slower: 6.5–7.8 against 6.1–7.3 µs (16-row
tiles 6.9–9.2 against 6.4–7.3), because the compiler keeps the pointers and bounds of 8
columns of `W`, `Q` and `P` on the stack (99 stack accesses in the tile loop); tiles of 32
rows (16 FMA chains in flight instead of 8), no difference (medians 0.999 and 1.023 of the
current build's in two sets of 16 interleaved runs). Measured for the design that would
remove the update's sweep (the update's 2m terms carried into the next predict as
`(ΛK)(ΛV)ᵀ + (ΛV)(ΛK)ᵀ`, P⁺ never formed), with temporary builds: one more update sweep in
the step costs about 1.7 µs (7.97–8.48 against 6.34–7.31 µs), 8 more rank terms (zeros) in
the predict's sweep about 1.0 µs (7.91–8.83 against 6.82–7.36 µs, with a copy of the
terms). The net gain would be about 0.5 µs, and P⁺ would have to be formed on demand for
`Ekf::covariance` and the P-metric projection; not done.

Session 13 (same Zen 5 machine), EKF paper step, modal back end, bit for bit (the
digests of `ekf/examples/process_digest` are still session 11's). A sampling profile
(`perf record -e cpu-clock --call-graph dwarf` of `modal_step_profile paper modal 400`,
each sample charged to the back end's part on its stack) put `Λ_I W[I, :]` of the two
big blocks at 13.9 % of the step, against 4.1 % for `P[:, J] Λ_Jᵀ`, which has 0.6 times
its FMAs. Two causes: its panel is only 12 rows tall (per 4 columns an 8-row and a
4-row tile, each FMA with its own broadcast), and the copy back of each column's last
1–7 entries compiled to a call of `memcpy` (session 12's `copy_short` copied in pieces
of 8 but left the remainder to a loop, which the compiler turned into that call).
Changed: (1) the block's columns held in registers (up to 16 rows: 2 AVX-512 or 4 AVX2
registers per column) and the rows of `W` updated in place, 4 columns at a time
(`tile::block_rows`, blocks up to 16 states; the 17–32 and larger ones as before), the
last entries of a column stored by a copy of constant length (`store_head`, also in
`copy_short` now). Timed alone, the two blocks interleaved in one process (a temporary
test, not committed): 1,310 ns a step through the panel against 860 ns in place, and
415 against 746 ns once `store_head` replaced the `memcpy` call. In the step: 13.9 % →
7.2 % of the samples; interleaved runs of `modal_step_profile paper modal 200`, 5 each:
6.33–6.44 against 6.66–7.05 µs, about 7 %. (2) The stabilised step spent about 17 % of
its samples in the low-rank set-up, most of it in the test for active pairs
(`values.column(c).iter().any(..)`, entry by entry through nalgebra's iterator, twice per
pair, on a model that leaves most of its 40 pairs of columns zero) and nalgebra's column
copies: now one vectorised pass over the pairs (`ActivePairs`, column `r + c` read only
if column `c` is non-zero) and slice copies; the Joseph terms `V = K S / 2 − U` 4 terms
per pass over a column instead of one; the big blocks' `Λ x` of the process model
summed as nalgebra's `gemv` sums it, on the padded columns (checked bit for bit against
`gemv`). Callgrind (AVX2 code, instructions per step) over the session: paper 124.2k →
116.8k after (1) → 113.5k, stabilised 504.9k → 497.9k → 443.5k; interleaved runs of
`modal_step_profile stabilised modal 40`, 5 each, after the slices: 21.9–23.1 against
24.6–26.5 µs for session 12's build. Tried and dropped:
the panel product's last 1–15 rows as one overlapping 16-row tile, to keep 8 chains in
flight instead of 4 (no change in the step); `W = P Λᵀ` of the 1 × 1 and 2 × 2 blocks
in explicit registers with an overlapping last register instead of the compiler's loops
(no change).

Session 12 (same Zen 5 machine), EKF paper step, modal back end, bit for bit (the
digests of `ekf/examples/process_digest` are session 11's). Measured first with a
temporary rdtsc instrumentation of the back end (not committed; per step in contact, TSC
cycles at 2.6 GHz, builds run alternately): the two big blocks' products (9 and 10
states; `P[:, J] Λ_Jᵀ` and `Λ_I W[I, :]`, four faer calls) took 2,790–2,970, more than
`U = P⁻ Hᵀ`. Changed: (1) those products in register tiles, the panel product's kernel
generalised to a row range (`Λ_I W[I, :]` on the block's columns padded to a multiple of
4 rows): 2,390–2,630. faer's kernel sums the same chain at these sizes (unit test
`big_block_products_equal_faer`, blocks of 3 to 301). Blocks above 32 stay with faer: at
128 elements the tiles took 10.0 ms a step against faer's 6.8 ms (`ekf_step/modal/128`),
and the first run of this script in session 12, before that threshold, had the 128-element
goal NOT met (9.7×). (2) The predict's sweep skips the two zero neighbour terms on a run
of rows without neighbours (68 of the 74 rows here): 3,180–3,480 → 2,720–3,010. A row
with `l = u = 0` gets `fma(d, W, Q)` on every path (a tile with such rows among others
blends per lane), so the tiles and the column sweep agree bit for bit, signed zeros
included (`tile_sweep_equals_the_column_sweep` now also has rows without neighbours,
zeros on Λ's diagonal and signed zeros in Q; it fails without the blend). (3) The big
blocks' rows copied back in pieces of 8 instead of a `memcpy` call per 10-entry column:
−100. In all, interleaved runs of `modal_step_profile paper modal 30` against session
11's build: 5.48–5.96 against 5.83–6.16 µs, later on a slower machine 6.44–6.68 against
6.78–6.94 µs (3–4 runs each), about 4–6 %. Callgrind (AVX2 code): 124.2k instructions
against 123.3k. Tried and dropped: the mirror of an 8 × 4 tile by `unpack` and
`permutex2var`, two rows per register (5–10 % slower in the step); the update's sweep in
place on P⁻ (as written it is wrong: the overlapping last tile of a column recomputes rows
it already updated; the in-place timing, in isolation, was within 7 % of the other);
the mirror rows sliced once per tile instead of `split_at_mut` per row (−7 % with no rank
terms, +5 % with them); the finiteness sum as `fma(x, 0, p)` instead of `p + (x − x)` (no
change).

Session 11 (same Zen 5 machine): the modal back end's fused step now forms P⁻ with the
predict's sweep, takes U = P⁻ Hᵀ from it by the panel product and runs the Joseph update
as a second pass of the same tiled sweep, whose chain per entry starts from P⁻ (the
"plain" mode). Before, U came from the old P and the update's 2m terms were appended to
the predict's sweep, one sweep fewer; that U was not the product with the P⁻ the sweep
rounds, and at 128 elements the filter diverged ("What is left"). Now the fused and the
separate path run the same kernels on the same operands, bit for bit
(`ekf/tests/modal_fused_step.rs`, `ekf/tests/modal_fine_mesh.rs`). Cost on the paper step:
123.3k against 115.6k instructions (callgrind, +6.7 %); in time 1–5 % (interleaved runs
of `modal_step_profile paper modal 30` against session 10's build: 7.32–7.49 µs against
6.81–7.26 µs, 5 each, on a loaded machine; later, on a slower but quiet one, medians 8.75
against 8.65 µs, 6 each). At 128 elements the separate path
also got cheaper (it used the structured back end's update and a faer product for U):
about 8 ms a step instead of 11–15 ms in a temporary example.

Session 10 ran on an AMD EPYC of family 26 (Zen 5) with AVX-512; sessions 5–9 had an
AVX2 EPYC. Valgrind reports no AVX-512, so the callgrind counts here are of the AVX2 code
and unchanged; the times are this machine's. EKF, modal back end, bit for bit
(`ekf/examples/process_digest` prints the digests of session 9's code in all four
configurations): the sweep's tiles below each diagonal tile (16 or 8 rows by 4 columns,
the last 5–7 rows as an 8-row tile ending at row n − 1, the mirror rows transposed from
the two 4-lane halves of each register) and the panel products `P G`, `P R` in AVX-512
registers where the CPU has them (the same FMA chain per entry; the unit tests run every
tiled path the CPU has); `W = P Λᵀ` written only on the rows the sweeps read (unit test
with NaN in the rest of its buffer); the cached `Λᵀ Hᵀ` checked against H by one memcmp.
The step went from 6.39 µs to about 6.0 µs (criterion, same machine, different runs;
interleaved runs of the profile example gave 6.25–6.37 against 6.38–7.04 µs). The
`ekf_step` bench now runs the modal filter 600 steps untimed before timing it and reports
a divergence instead of aborting the group (see "What is left").

Session 9 (truth, Modal, bit for bit: the digest of `truth_profile modal 5.0` stays
6831f200c278f227): out of contact 1,464 → 1,260 instructions per sub-step ((0.5 s run −
0.3 s run) / 20,000), 1,502 → 1,292 by the table's (0.8 s − 0.4 s) / 40,000. The probes'
fixed-length dot product had been compiled to 2-lane registers (the `black_box` that the
run-time `dot_any` already had keeps it in 4-lane ones: −37); each group's kernel is
resolved once at the set-up into a code, one jump per group in the step, and the Tri
kernel reads z through one bounds-checked window instead of three (−64);
`advance_to`/`advance_steps` run all their sub-steps inside one `pulp` dispatch with the
linear step inlined, instead of one dispatch per sub-step whose arguments were written
to the stack and read back (−104). The regime map sets the integrator up once for all
its cells (μ and k_s enter only the contact force; `validation/tests/regime_shared.rs`
checks each cell against a rotor built from scratch, bit for bit), and so does the
`4_runups` bench.

Session 6's profile pass (callgrind, AVX2 code paths; the state digests say which
changes keep the results bit for bit):

- Truth, Modal: fused multiply–adds (`f64::mul_add`: vfmadd on AVX2/AVX-512, a correctly
  rounded software fma elsewhere, so every machine gives the same bits) and kernels with
  their column counts fixed at compile time (inputs per plane gathered once, diagonal
  groups of 1–6 chunks, dense blocks up to 16, probes of 8–64; a run-time fallback
  checked bit for bit): 2,447 → 1,929 instructions per sub-step on its own. The run-up's
  Ω, Ω̇, φ on the grid from one expm1 and one exp per 256 sub-steps, the unbalance's
  sin/cos from a 256-entry table with short polynomials, the whirl angle as atan2 + 2π
  × a turn count kept from the sign of y (atan2 only when the angle is read), less
  per-step bookkeeping: 2,447 → 1,990 on its own. Together 1,502. Both change the
  trajectory at rounding level (against the step before: 1.8e-15 of the largest
  displacement at 0.8 s, 7.1e-13 at 5 s for the FMA; inputs Ω 2.6e-16 relative, φ ≤
  1.03 ε (|φ| + Ω_f τ), sin/cos 1.1e-16 of libm); Modal vs Blocked stays within the
  asserted 1e-9 and the 5 s rub statistics are the same to the printed digits. Timed
  under load in session 6, the linear step alone went only from 123 to about 114 ns for
  1,432 → 903 instructions; in session 8's runs the whole 5 s run-up took 105–110 ms
  against session 5's 147.0 ms on the same kind of CPU (−27 % for −39 % instructions).
- EKF (bit for bit): the fused sweep checks P⁺ for NaN/inf on the values it stores
  (`Backend::fused_covariance` reports it; the separate pass over P⁺, 4.7k, is gone);
  a constant measurement Jacobian is filled once and a process Jacobian that writes
  every entry is not zeroed first (≈ 6.4k); the gain in one register pass; S, the
  4-row predict and the Jacobian cache compare in single passes.
  `paper` 135.6k → 117.0k instructions per contact step, `stabilised` 528.4k → 505.6k.
  `ContactForceEstimator::contact_estimate(plane)` reads one plane from contiguous rows
  of T (9,972 → 754 instructions per read; the harness reads it every step).
  Replacing faer's products on the 3/5/10-state cluster blocks by a hand-written
  register kernel was tried and was slower (44.7M against 40.7M instructions per 300
  steps), so they stay in faer.
- Harness: with estimator blocks the FMUs step on a second thread in 16-step chunks
  ahead of the estimators and the recording (`rotorsim run --serial` for one thread;
  `results.csv` byte-identical, tested). The work is the same; the critical path of
  the paper scenario falls from 2.15e9 to 1.38e9 instructions (per-thread callgrind),
  so the wall time falls only when the second core is free. Bench ids
  `fmu_paper_ekf_modal` (pipelined) and `fmu_paper_ekf_modal_serial`.

Session 5's profile pass (every change bit for bit the same results, checked by state
digests: `truth_profile` prints one of the end state, `ekf/examples/process_digest` one of
x̂ and P after 1,000 samples in four configurations):

- Truth, Modal: each group of 8-row chunks stores its columns contiguously
  (`[[f64; 8]; G]` per column, no per-column index arithmetic or bounds checks); the small
  blocks' three diagonals as three vectorised passes (written as one expression they had
  compiled to scalar code, 440 instructions per sub-step); the inputs one slice gathered by
  one index list per plane; the contact node's velocities computed only when the contact
  law runs (the node not clearly inside the clearance), so the step probes 2 coordinates,
  not 4. 3,352 → 2,447 instructions per sub-step, the linear step with its probes
  2,416 → 1,498. Tried and slower: the probes inside the groups (2,678).
- EKF, modal back end: the covariance sweep in tiles of 4 columns by 8 or 4 rows held in
  AVX2 registers, each tile stored once into the lower half and once, transposed in
  registers, into the upper half (the scalar mirror stores cost ≈ 18k per step), the same
  FMA chain per entry as the column sweep (unit test `tile_sweep_equals_the_column_sweep`,
  bit for bit; the column sweep remains for CPUs without AVX2/FMA); `P·G` and `P·R` by a
  4-column register-tile product (bit for bit faer's `matmul` at n = 4..74, test
  `panel_product_equals_faer`); `V = K S/2 − U` vectorised; no reallocation when contacts
  switch. `paper` 177.7k → 142.1k instructions on its own.
- EKF process model (`ekf/src/rotor_process.rs`): one sub-step loop for physical and
  modal coordinates (the duplicated loops merged), the input terms Γu + Σ Γ_d c_d as one
  padded matrix in one pass, the small products of the low-rank Jacobian as plain loops
  dispatched through `pulp` without FMA that add in the order of the nalgebra kernels they
  replace, no per-step allocation. Stabilised modal 767k → 562k on its own (process model
  399k → 194k), paper modal process model 15k → 9k, stabilised structured-faer 3.47M → 1.59M.
- Harness: CSV floats by zmij's shortest digits in the layout of `{:?}` (ties and layout
  differences handed to `{:?}` itself; byte-identical `results.csv`, checked on 2 million
  bit patterns): 890 → 369 instructions per value. The pack cache keys the library by a
  stamp of its metadata instead of hashing the 25 MB file on every `rotorsim` start.
- Session 4 (kept): the fused modal predict + update (one sweep from the old P, the gate
  first, a fallback to the separate path whenever the results could differ other than by
  rounding; `ekf/tests/modal_fused_step.rs`, asserted 1e-9), the padded modal truth step
  and the contact-law shortcut inside the clearance, the FMU pack/unpack caches (loading
  the rotor FMU ≈ 80 ms → 4 ms).
- Session 3 (kept): the FMI value-reference table, no allocation per get/set, the memchr
  scan for `Py_Initialize`, the column-wise gain, the band solve's contiguous panels."""


def fastest_round(out, stem):
    """The baseline's JSON with the smaller median of `<stem>.json` and
    `<stem>_2.json` (the run after the benches, if there is one), and the
    medians of both as text."""
    runs = [json.loads(f.read_text()) for f in (out / f"{stem}.json", out / f"{stem}_2.json") if f.exists()]
    best = min(runs, key=lambda r: r["median_s"])
    return best, " / ".join(fmt(r["median_s"]) for r in runs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/performance")
    ap.add_argument("--criterion", default="target/criterion")
    ap.add_argument("--doc", default="docs/performance.md")
    a = ap.parse_args()
    out, crit = Path(a.out), a.criterion
    numpy, numpy_rounds = fastest_round(out, "numpy_truth")
    fpy, fpy_rounds = fastest_round(out, "filterpy_step")
    machine = (out / "machine.txt").read_text().strip()
    commands = (out / "commands.txt").read_text().strip()
    L = []
    w = L.append
    w("# Performance (issue 8)")
    w("")
    w("Generated by `scripts/performance.sh` (do not edit by hand): every figure below is a")
    w("median from one run of that script on this machine, and every ratio is between two")
    w("numbers of the same run. Criterion medians come from")
    w("`target/criterion/<group>/<id>/new/estimates.json`; the Python baselines time")
    w("themselves (`time.perf_counter`, median) with OpenBLAS pinned to one thread.")
    w("The machine is shared (other jobs were running), so read the ratios rather than")
    w("the absolute times. Each Python baseline runs twice, before and after the criterion")
    w("benches, and the faster of its two medians is the one used (the baseline at its best:")
    w(f"filterpy {fpy_rounds}, numpy {numpy_rounds}).")
    w("")
    w("```text")
    w(machine)
    w("```")
    w("")
    goals_at = len(L)

    # --- EKF step
    w("## EKF step, paper rotor (74 states, 4 measurements), in contact")
    w("")
    w("One predict + update at t = 0.700 s of the forward-whirl run (in contact since")
    w("0.663 s). filterpy: `python/baselines/filterpy_step.py`, its `ExtendedKalmanFilter`")
    w("(documented API, Joseph update) on the same x̂, P, F, f(x̂), Q, R, H, z exported by")
    w("`cargo run --release -p ekf --example export_paper_step`; its result agrees with ours")
    w(f"to {fpy['x_rel_diff']:.1e} (x̂) and {fpy['P_rel_diff']:.1e} (P), relative to the largest")
    w("entry. Ours: `ekf/benches/estimator.rs`, group `estimator_step` (steps 700.. in a row).")
    w("The naive dense path is `dense-nalgebra` (forms F and I − KH, four full n³ products).")
    w("")
    t_f = fpy["median_s"]
    backends = ids(crit, "estimator_step")
    w("| configuration | back end | median | vs filterpy | vs naive dense |")
    w("|---|---|---:|---:|---:|")
    w(f"| paper | filterpy 2.0.0 (numpy {fpy['numpy_version']}) | {fmt(t_f)} | 1.0× | |")
    steps = {}
    for cfg in ("paper", "stabilised"):
        naive = median_s(crit, "estimator_step", "dense-nalgebra", cfg)
        for be in backends:
            t = median_s(crit, "estimator_step", be, cfg)
            steps[(cfg, be)] = t
            w(f"| {cfg} | {be} | {fmt(t)} | {ratio(t_f, t)} | {ratio(naive, t)} |")
    w("")
    paper = {be: t for (cfg, be), t in steps.items() if cfg == "paper" and t}
    best = min(paper, key=paper.get) if paper else None
    naive = steps.get(("paper", "dense-nalgebra"))
    if best:
        tb = paper[best]
        GOALS.append(("EKF paper step ≥ 20× filterpy", f"{best}: {t_f / tb:.1f}×", t_f / tb >= 20))
        GOALS.append(("EKF paper step ≥ 5× naive dense", f"{best}: {naive / tb:.1f}×" if naive else "–",
                      bool(naive and naive / tb >= 5)))
        GOALS.append(("EKF paper step ≤ 5 µs (aim)", f"{best}: {fmt(tb)}", tb <= 5e-6))
    w("Stabilised (20 sub-steps of 50 µs, cubic Hermite input) against paper (one 1 ms step):")
    w("")
    w("| back end | paper | stabilised | stabilised / paper | goal ≤ 4× |")
    w("|---|---:|---:|---:|---|")
    for be in backends:
        p_, s_ = steps.get(("paper", be)), steps.get(("stabilised", be))
        r = s_ / p_ if p_ and s_ else None
        w(f"| {be} | {fmt(p_)} | {fmt(s_)} | {r:.2f}× | {'met' if r <= 4 else 'NOT met'} |" if r else f"| {be} | {fmt(p_)} | {fmt(s_)} | – | |")
        if be == best and r:
            GOALS.append(("EKF stabilised ≤ 4× paper (fastest paper back end)", f"{be}: {r:.2f}×", r <= 4))
    w("")
    w(STABILISED_HOW)
    w("")

    # --- Truth
    w("## Truth: 5 s run-up at 10 µs (500,000 sub-steps, 72 states)")
    w("")
    w("numpy/scipy: `python/baselines/numpy_truth.py` on A, B exported by")
    w("`cargo run --release -p rotor-model --example export_truth_model`, scipy `expm` of the")
    w("chained block matrix (the same exact ZOH with cubic Hermite unbalance), a Python loop")
    w("with the contact force each sub-step and `Φ @ q + Γ₀ @ u + Γ_hi @ c`. Ours:")
    w("`rotor-model/benches/truth.rs`.")
    w("")
    t_np = numpy["median_s"]
    labels = {
        "Full": "full 72×72 `gemv` per sub-step (naive dense)",
        "BlockedGemv": "two 36×36 planes, nalgebra `gemv` chain",
        "Blocked": "two 36×36 planes, fused vectorised product",
        "Modal": "block-diagonal (modal) form, fused vectorised blocks",
        "Modal_integration": "the same, integration only (set-up untimed, as numpy's)",
    }
    methods = [m for m in ("Full", "BlockedGemv", "Blocked", "Modal") if m in ids(crit, "truth_paper_5s_10us")]
    methods += [m for m in ids(crit, "truth_paper_5s_10us") if m not in methods]
    full = median_s(crit, "truth_paper_5s_10us", "Full")
    w("| implementation | median | vs numpy | vs naive dense (full) |")
    w("|---|---:|---:|---:|")
    w(f"| numpy {numpy['numpy_version']} / scipy {numpy['scipy_version']} loop (its expm set-up untimed) | {fmt(t_np)} | 1.0× | |")
    truth = {}
    for m in methods:
        t = median_s(crit, "truth_paper_5s_10us", m)
        truth[m] = t
        tag = " (default)" if m == TRUTH_DEFAULT else ""
        w(f"| ours, {labels.get(m, m)}{tag} | {fmt(t)} | {ratio(t_np, t)} | {ratio(full, t)} |")
    w("")
    w("Every row but `Modal_integration` times `TruthIntegrator::new` (the exact")
    w("discretisation and, for Modal, the block diagonalisation) with the run; the numpy")
    w("script starts its timer after its expm, so the goal compares its loop with")
    w("`Modal_integration`, the default method's run with its set-up outside the timing.")
    w("")
    loop_t, setup_t = truth.get("Modal_integration"), truth.get("Modal")
    goal = "truth 5 s at 10 µs ≥ 50× numpy (integration against numpy's loop)"
    if loop_t:
        with_setup = f", with its set-up {t_np / setup_t:.1f}×" if setup_t else ""
        GOALS.append((goal, f"Modal_integration: {t_np / loop_t:.1f}×{with_setup}", t_np / loop_t >= 50))
    else:
        GOALS.append((goal, "`Modal_integration` not measured", False))
    ours, theirs = numpy["ours"], numpy["numpy"]
    w("Agreement of the numpy run with ours: the state at 0.5 s (before the first contact)")
    w(f"differs by {numpy['eta_0_5_rel_diff']:.1e} relative to its largest entry — the two")
    w("exponentials (scipy's Padé against ours on the balanced matrix) differ at that level;")
    w("in contact the rub amplifies such differences, so the statistics of the last second are")
    w("compared, as in `docs/truth-step.md`:")
    w("")
    w("| quantity | ours | numpy |")
    w("|---|---:|---:|")
    w(f"| first contact (s) | {ours['first_contact']:.5f} | {theirs['first_contact']:.5f} |")
    w(f"| whirl rate 4–5 s (rad/s) | {ours['whirl_rate_4_5']:.4f} | {theirs['whirl_rate_4_5']:.4f} |")
    w(f"| contact fraction 4–5 s | {ours['contact_fraction_4_5']:.5f} | {theirs['contact_fraction_4_5']:.5f} |")
    w(f"| mean \\|F_c\\| 4–5 s (N) | {ours['mean_force_4_5']:.1f} | {theirs['mean_force_4_5']:.1f} |")
    w("")
    w("The fused kernel (`rotor-model/src/kernel.rs`) gives the same trajectory as the `gemv`")
    w("chain bit for bit (test `fused_products_equal_the_gemv_chain_bit_for_bit`, 77,000")
    w("sub-steps into contact). Modal is the default linear method since session 4: it agrees")
    w("with Blocked to 2.9e-11 / 4.2e-11 / 9.2e-11 of the largest displacement at 0.1 / 0.5 /")
    w("0.67 s (test `rotor-model/tests/linear_methods.rs`, asserted 1e-9: cond(T) times the")
    w("rounding of the exponentials; measured on session 4's Intel AVX-512 machine, where")
    w("cond(T) = 137; Blocked itself drifts 1.9e-11 from the static sag in 0.1 s) and gives")
    w("the same 5 s rub statistics to about 1e-10.")
    w("")
    w("### Regime map throughput")
    w("")
    w("`truth_runups_2_threads/4_runups`: four 5 s run-ups (μ = 0.1, 0.2, 0.3, 0.5), two per")
    w("thread on the two cores, with the default linear method (Modal) — the work of four")
    w("`validation::run_regime_map` cells. Like the map (since session 9) the four share one")
    w("set-up, timed once per iteration: μ and k_s enter only the contact force, so each cell")
    w("runs a copy of one integrator with its own (k_s, μ), bit for bit the run of a rotor")
    w("built with them (`validation/tests/regime_shared.rs`). Session 8's bench set up each")
    w("run-up on its own (about 10 ms of its 110 ms).")
    w("")
    w("| bench id | median (4 run-ups) | run-ups per second |")
    w("|---|---:|---:|")
    rates = {}
    for rid in ids(crit, "truth_runups_2_threads"):
        t = median_s(crit, "truth_runups_2_threads", rid)
        if t:
            rates[rid] = 4 / t
            w(f"| {rid} | {fmt(t)} | {4 / t:.1f} |")
    rate = rates.get("4_runups")
    GOALS.append((
        "regime map ≥ 20 run-ups/s on 2 threads",
        f"4_runups: {rate:.1f}/s" if rate else "not measured",
        bool(rate and rate >= 20),
    ))
    w("")

    # --- FMU
    w("## FMU")
    w("")
    fmu10 = median_s(crit, "fmi_overhead", "fmu_10us")
    dir10 = median_s(crit, "fmi_overhead", "direct_10us")
    fmu5 = median_s(crit, "fmu_paper_5s", "fmu_1ms")
    walls = []
    for i in (1, 2, 3):
        p = out / f"rotorsim_wall_{i}.txt"
        if p.exists():
            try:
                walls.append(float(p.read_text().split()[-1]))
            except ValueError:
                pass
    w("`fmu-export/benches/fmi_overhead.rs` calls the FMU's C API in-process, as a master")
    w("calls the packed library: 100 communication steps of 10 µs (one sub-step each), each")
    w("with `fmi2GetReal` of every real output, against the same sub-steps on")
    w("`TruthIntegrator` with the outputs read directly.")
    w("")
    w("| figure | median | derived | goal |")
    w("|---|---:|---:|---|")
    dirall = median_s(crit, "fmi_overhead", "direct_all_outputs_10us")
    if fmu10 and dir10:
        ov = (fmu10 - dir10) / 100
        w(f"| 100 × (fmi2DoStep 10 µs + fmi2GetReal) | {fmt(fmu10)} | | |")
        w(f"| 100 × (advance_to + read the node outputs), direct | {fmt(dir10)} | | |")
        w(f"| FMI overhead per communication step (against `direct_10us`) | | {ov * 1e6:.2f} µs | < 1 µs: {'met' if ov < 1e-6 else 'NOT met'} |")
        if dirall:
            ova = (fmu10 - dirall) / 100
            w(f"| 100 × (advance_to + every output the FMU computes), direct | {fmt(dirall)} | | |")
            w(f"| FMI layer alone per communication step (against `direct_all_outputs_10us`) | | {ova * 1e6:.2f} µs | < 1 µs: {'met' if ova < 1e-6 else 'NOT met'} |")
        GOALS.append(("FMI overhead < 1 µs per communication step", f"{ov * 1e6:.2f} µs", ov < 1e-6))
    if fmu5:
        w(f"| FMU alone, paper 5 s at 1 ms with outputs | {fmt(fmu5)} | {5 / fmu5:.1f}× real time | |")
    for lid, what in (("unpack", "inflated into a fresh folder (`Fmu::load`)"), ("cached", "from the checked cache (`Fmu::load_cached`)")):
        t = median_s(crit, "fmu_load", lid)
        if t:
            w(f"| loading the rotor FMU, {what} (`fmu_load/{lid}`) | {fmt(t)} | | |")
    paper_ekf = {}
    for sid in ids(crit, "scenario_paper_forward_5s"):
        t = median_s(crit, "scenario_paper_forward_5s", sid)
        if t:
            w(f"| scenario 5 s in-process (`scenario_paper_forward_5s/{sid}`) | {fmt(t)} | {5 / t:.1f}× real time | |")
            if sid.startswith("fmu_paper_ekf"):
                paper_ekf[sid] = t
    if paper_ekf:
        # The goal names the paper EKF, not its coordinates: the fastest of the
        # physical (`fmu_paper_ekf`) and modal (`fmu_paper_ekf_modal`) runs counts, named.
        # Pipelined runs (the default since session 6) use the second core: the serial
        # figure is named beside it.
        sid, t = min(paper_ekf.items(), key=lambda kv: kv[1])
        serial = {k: v for k, v in paper_ekf.items() if k.endswith("_serial")}
        extra = ""
        if serial and not sid.endswith("_serial"):
            ssid, st = min(serial.items(), key=lambda kv: kv[1])
            extra = f" on 2 threads ({ssid}: {5 / st:.1f}× on one)"
        GOALS.append(("paper scenario through the FMU + the paper EKF ≥ 20× real time", f"{sid}: {5 / t:.1f}×{extra}", 5 / t >= 20))
    ests = []
    log1 = out / "rotorsim_1.log"
    if log1.exists():
        ests = re.findall(r"^\s*estimator (\S+) \(", log1.read_text(), re.M)
    if walls:
        m = statistics.median(walls)
        w(f"| estimators in that scenario: {', '.join(ests) or '?'} | | | |")
        w(f"| `rotorsim run paper-forward` (FMU + its estimators, wall, median of {len(walls)}) | {m:.2f} s | {5 / m:.1f}× real time | ≥ 20×: {'met' if 5 / m >= 20 else 'NOT met'} |")
    w("")

    # --- Mesh sweep
    w("## EKF step against mesh size, every back end")
    w("")
    w("`ekf/benches/step.rs` (group `ekf_step`): the paper rotor refined to 8–128 elements,")
    w("trapezoidal 1 ms step, 4 sensors, a rank-2 contact correction in 4 columns.")
    w("")
    w("![EKF step time against elements](ekf_step_vs_mesh.png)")
    w("")
    order = ["dense-nalgebra", "dense-faer", "structured-faer", "sparse-faer"]
    found = ids(crit, "ekf_step")
    bes = [x for x in order if x in found] + [x for x in found if x not in order]
    w("| elements | n | " + " | ".join(bes) + " | " + " | ".join(f"dense-faer / {b}" for b in bes if b != "dense-faer") + " |")
    w("|---:|---:|" + "---:|" * (2 * len(bes) - 1))
    sizes = (8, 16, 32, 64, 128)
    table = {b: [median_s(crit, "ekf_step", b, str(e)) for e in sizes] for b in bes}
    # filters that diverged before their bench (ekf/benches/step.rs, EKF_STEP_NOTES):
    # "<id> <elements> diverged at step <k>: <status>"
    diverged = {}
    notes_file = out / "ekf_step_notes.txt"
    if notes_file.exists():
        for line in notes_file.read_text().splitlines():
            parts = line.split(" ", 2)
            if len(parts) == 3 and parts[1].isdigit():
                diverged[(parts[0], int(parts[1]))] = parts[2]
                if parts[0] not in bes:
                    bes.append(parts[0])
                    table[parts[0]] = [median_s(crit, "ekf_step", parts[0], str(e)) for e in sizes]

    def cell(b, k):
        t = table[b][k]
        return "diverged" if t is None and (b, sizes[k]) in diverged else fmt(t)

    for k, e in enumerate(sizes):
        df = table.get("dense-faer", [None] * 5)[k]
        w(f"| {e} | {8 * (e + 1) + 2} | " + " | ".join(cell(b, k) for b in bes) + " | "
          + " | ".join(ratio(df, table[b][k]) for b in bes if b != "dense-faer") + " |")
    w("")
    for (b, e), what in sorted(diverged.items()):
        w(f"Not timed: `{b}` at {e} elements {what} of the untimed run before its bench "
          "(the filter lost positive definiteness; see \"What is left\" at the end).")
        w("")
    cross = []
    for i, a_ in enumerate(bes):
        for b_ in bes[i + 1:]:
            for k in range(len(sizes) - 1):
                p0, p1 = table[a_][k], table[a_][k + 1]
                q0, q1 = table[b_][k], table[b_][k + 1]
                if None in (p0, p1, q0, q1):
                    continue
                if (p0 - q0) * (p1 - q1) < 0:
                    faster = a_ if p1 < q1 else b_
                    cross.append(f"{a_} and {b_} cross between {sizes[k]} and {sizes[k + 1]} elements ({faster} faster above)")
    w("Crossings in this run: " + ("; ".join(cross) if cross else "none") + ".")
    w("")
    df = table.get("dense-faer")
    structured = [b for b in bes if b in ("structured-faer", "modal")]
    if df and structured:
        for k, e, need in ((4, 128, 10), (0, 8, 3)):
            cand = [(df[k] / table[b][k], b) for b in structured if table[b][k] and df[k]]
            if cand:
                r, b = max(cand)
                lost = "".join(f" ({d} diverged)" for d in structured if (d, e) in diverged)
                GOALS.append((f"structured/modal back end ≥ {need}× dense faer at {e} elements", f"{b}: {r:.1f}×{lost}", r >= need))
    for sp in (b for b in bes if b.startswith("sparse")):
        if df and table[sp][4] and df[4]:
            r = df[4] / table[sp][4]
            GOALS.append((f"{sp} faster than dense faer at 128 elements", f"{r:.1f}×", r > 1))
    w(SWEEP_NOTES)
    w("")
    w("Sparse triangular solves with a dense n × n right-hand side (`lu_solve_n_rhs`, n = 1,034):")
    w("")
    w("| solver | median | vs dense LU |")
    w("|---|---:|---:|")
    dlu = median_s(crit, "lu_solve_n_rhs", "dense-lu", "128")
    for k in ids(crit, "lu_solve_n_rhs"):
        t = median_s(crit, "lu_solve_n_rhs", k, "128")
        w(f"| {k} | {fmt(t)} | {ratio(dlu, t)} |")
    w("")

    # --- Profile
    w("## Profile pass (callgrind)")
    w("")
    w("`valgrind --tool=callgrind target/release/examples/truth_profile <method> 0.8` (80,000")
    w("sub-steps of the paper run-up, 3,000 of them in contact; valgrind reports no AVX-512,")
    w("so the fused kernel runs its AVX2 version here). Instructions executed, set-up included")
    w("(for Modal the block diagonalisation, so the last column divides by 80,000 with the")
    w("set-up in it; the set-up-free count per sub-step, from the difference of a 0.4 s and")
    w("the 0.8 s run, is the table after this one):")
    w("")
    w("| linear step | instructions | per sub-step | before / this |")
    w("|---|---:|---:|---:|")
    before = callgrind_total(out / "callgrind.blocked-gemv.top.txt")
    cg_labels = (
        ("full", "full 72×72 gemv (naive)"),
        ("blocked-gemv", "two planes, gemv chain (the reference)"),
        ("blocked", "two planes, fused kernel (default until session 4)"),
        ("modal", "block-diagonal modal form (default)"),
    )
    for m, label in cg_labels:
        tot = callgrind_total(out / f"callgrind.{m}.top.txt")
        if tot:
            w(f"| {label} | {tot:,} | {tot / 80000:,.0f} | {before / tot:.2f}× |" if before else f"| {label} | {tot:,} | {tot / 80000:,.0f} | |")
    w("")
    per_step = []
    for m in ("blocked", "modal"):
        t8 = callgrind_summary(out / f"callgrind.truth.{m}")
        t4 = callgrind_summary(out / f"callgrind.truth.{m}.0.4")
        if t8 and t4:
            per_step.append((f"truth sub-step, `{m}`", (t8 - t4) / 40000, "(0.8 s run − 0.4 s run) / 40,000"))
    for cfg in ("paper", "stabilised"):
        t = callgrind_summary(out / f"callgrind.ekf.{cfg}")
        if t:
            per_step.append((f"EKF `{cfg}` step, modal", t / 300, "300 steps in contact from 0.700 s"))
    if per_step:
        starts = ", ".join(f"{label} (commit {commit})" for label, commit, _ in BEFORE)
        w("Instructions per step in this run (callgrind, deterministic), against the same count at")
        w(f"the {starts}, measured with the same commands on the same kind of CPU:")
        w("")
        w("| what | per step, this run | how | " + " | ".join(f"{label} | ratio" for label, _, _ in BEFORE) + " |")
        w("|---|---:|---|" + "---:|---:|" * len(BEFORE))
        for what, v, how in per_step:
            cells = []
            for _, _, counts in BEFORE:
                b = counts.get(what)
                cells.append(f"{b:,} | {b / v:.2f}×" if b else " | ")
            w(f"| {what} | {v:,.0f} | {how} | " + " | ".join(cells) + " |")
        w("")
    for m in ("blocked", "modal"):
        top = callgrind_top(out / f"callgrind.{m}.top.txt")
        if not top:
            continue
        w(f"Top functions, `{m}`:")
        w("")
        w("| share | function |")
        w("|---:|---|")
        for share, name in top:
            w(f"| {share} % | `{name}` |")
        w("")
    w("Found and fixed: (1) the products ran on nalgebra's scalar `gemv`, compiled for the")
    w("x86-64 baseline (SSE2) — now one fused product per plane over [Φ | Γ₀ | Γ_hi] with")
    w("the rows padded to 8 and 48 accumulators in registers, compiled for AVX2/AVX-512 and")
    w("chosen at run time by `pulp` (safe code); (2) a closure passed to `pulp` stayed a")
    w("separate baseline function (seen in the profile as `FnOnce::call_once` with SSE2 code);")
    w("the kernel is now a `WithSimd` type whose body is inlined into the AVX function. What")
    w("is left after the kernel: `exp`/`expm1` of the speed profile, `sin_cos` of the")
    w("unbalance, `atan2` of the whirl angle, each once or twice per sub-step.")
    w("")
    w(PROFILE_NOTES)
    w("")
    w("## What is left")
    w("")
    w(WHAT_IS_LEFT)
    w("")
    w("## Commands of this run")
    w("")
    w("```text")
    w(commands)
    w("```")
    w("")
    summary = ["## Goals of issue 8 in this run", "", "| goal | measured | |", "|---|---:|---|"]
    summary += [f"| {g} | {v} | {'met' if ok else '**NOT met**'} |" for g, v, ok in GOALS]
    summary += [""]
    L[goals_at:goals_at] = summary
    Path(a.doc).write_text("\n".join(L) + "\n")
    print(f"wrote {a.doc}")


if __name__ == "__main__":
    main()
