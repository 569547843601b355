//! The extended Kalman filter, written once against [`crate::Backend`].

use nalgebra::{DMatrix, DVector};

use crate::EkfError;
use crate::backend::{Backend, Jacobian, Observation, UpdateTerms};
use crate::model::{JacobianStructure, MeasurementModel, MeasurementStructure, ProcessModel};
use crate::validate::{
    Definiteness, check_covariance, check_finite_matrix, check_shape, check_vector, cholesky, cholesky_solve_in_place,
    symmetrise_in_place, symmetrised,
};

/// Initial estimate and noise covariances of a filter, checked by
/// [`Ekf::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct FilterSetup {
    /// Initial estimate `x̂₀` (length `n`; the paper: `ζ̂₀ = 0`).
    pub x0: DVector<f64>,
    /// Initial error covariance `P₀` (`n × n`, symmetric positive
    /// semidefinite; the paper: `10⁻⁴ I₇₄`).
    pub p0: DMatrix<f64>,
    /// Process-noise covariance `Q` (`n × n`, symmetric positive
    /// semidefinite; eq. 19).
    pub q: DMatrix<f64>,
    /// Measurement-noise covariance `R` (`m × m`, symmetric positive
    /// definite; eq. 33).
    pub r: DMatrix<f64>,
}

/// Which half of a step found the problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// [`Ekf::predict`].
    Predict,
    /// [`Ekf::update`].
    Update,
}

/// Why a filter diverged. The filter keeps the last finite `x̂` and `P`
/// (those from before the failing step) and reports this outcome for every
/// later call.
#[derive(Debug, Clone, PartialEq)]
pub enum Divergence {
    /// The new state estimate has a NaN or infinite entry.
    NonFiniteState {
        /// Step index `k` of the estimate that failed.
        step: u64,
        /// Where.
        stage: Stage,
        /// First non-finite entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The new error covariance has a NaN or infinite entry.
    NonFiniteCovariance {
        /// Step index `k` of the estimate that failed.
        step: u64,
        /// Where.
        stage: Stage,
        /// Row of the first non-finite entry.
        row: usize,
        /// Column of the first non-finite entry.
        col: usize,
        /// Its value.
        value: f64,
    },
    /// The innovation covariance `S = H P Hᵀ + R` failed its Cholesky
    /// factorisation (not positive definite, or not finite).
    InnovationCovarianceNotPositiveDefinite {
        /// Step index `k` of the update.
        step: u64,
        /// Failing pivot.
        pivot: usize,
        /// Pivot value before the square root.
        value: f64,
    },
}

/// Outcome of [`Ekf::predict`], [`Ekf::update`] or [`Ekf::step`].
#[derive(Debug, Clone, PartialEq)]
pub enum StepStatus {
    /// A prediction was made (returned by [`Ekf::predict`]).
    Predicted,
    /// A measurement update was made; `nis = νᵀ S⁻¹ ν`.
    Updated {
        /// Normalised innovation squared of this update.
        nis: f64,
    },
    /// The outlier gate ([`Ekf::set_nis_gate`]) rejected the measurement:
    /// its NIS exceeded the threshold, the update was not made and the
    /// prediction is the estimate.
    Gated {
        /// Normalised innovation squared of the rejected measurement.
        nis: f64,
    },
    /// The measurement had a non-finite entry: the update was skipped and the
    /// prediction is the estimate.
    MeasurementSkipped {
        /// First non-finite entry of the measurement.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The filter has diverged (now or earlier).
    Diverged(Divergence),
}

/// Work counters, asserted exactly by the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// Completed predictions.
    pub predictions: u64,
    /// Completed measurement updates.
    pub updates: u64,
    /// Measurements skipped because they were not finite.
    pub skipped_measurements: u64,
    /// State entries moved onto a bound by [`Ekf::set_bounds`]'s clamp.
    pub clamped_entries: u64,
}

/// An open outlier gate closes again after this many updates in a row with
/// a NIS under its threshold ([`Ekf::set_nis_gate`]): a filter that is
/// re-acquiring after a dropout alternates between small and large NIS for
/// a while, and a gate closed at the first small one locks it out again
/// (measured on the paper scenario, `ekf/tests/robustness_estimator.rs`;
/// 10 and 30 gave the same recovery).
pub(crate) const GATE_REARM: u64 = 10;

/// Bounds `lower <= x[index] <= upper` on one state entry, enforced by
/// clamping after each update (see [`Ekf::set_bounds`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBound {
    /// State index.
    pub index: usize,
    /// Lower bound (may be `-inf`).
    pub lower: f64,
    /// Upper bound (may be `+inf`).
    pub upper: f64,
}

impl StateBound {
    /// Checks the bound against a state of dimension `n`:
    /// [`EkfError::IndexOutOfRange`] for an index `>= n`,
    /// [`EkfError::BadSetting`] for a NaN bound or `lower > upper`.
    pub(crate) fn check(&self, n: usize) -> Result<(), EkfError> {
        if self.index >= n {
            return Err(EkfError::IndexOutOfRange {
                what: "bounded state",
                index: self.index,
                dim: n,
            });
        }
        if self.lower.is_nan() || self.upper.is_nan() || self.lower > self.upper {
            return Err(EkfError::BadSetting {
                name: format!("bounds of state {}", self.index),
                value: format!("[{}, {}]", self.lower, self.upper),
                reason: "lower <= upper, neither NaN",
            });
        }
        Ok(())
    }
}

/// Extended Kalman filter with the Joseph-form update (eqs. 36–41), over a
/// process model `P`, a measurement model `M` and a covariance back end `B`.
#[derive(Debug)]
pub struct Ekf<P, M, B> {
    process: P,
    measurement: M,
    backend: B,
    jacobian_structure: JacobianStructure,
    measurement_structure: MeasurementStructure,
    /// `H` is constant ([`MeasurementModel::jacobian_is_constant`]): a dense
    /// one is filled once, in [`Ekf::new`].
    h_constant: bool,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    x: DVector<f64>,
    p: DMatrix<f64>,
    step: u64,
    stats: Stats,
    diverged: Option<Divergence>,
    bounds: Vec<StateBound>,
    /// NIS above which a measurement is rejected ([`Ekf::set_nis_gate`]).
    nis_gate: Option<f64>,
    /// After this many measurements in a row not used (gated or not
    /// finite), the gate lets the next one through.
    gate_max_run: u64,
    /// Measurements not used since the last completed update.
    rejected_run: u64,
    /// The gate is open (lets everything through) from the moment it let
    /// a measurement over the threshold through until a NIS is back under it.
    gate_open: bool,
    /// Updates in a row with a NIS under the threshold.
    consistent_run: u64,
    /// Measurements rejected by the gate (kept out of [`Stats`], whose
    /// literal the tests compare).
    gated: u64,
    /// Updates made because the gate had rejected `gate_max_run` in a row.
    gate_reopened: u64,
    // Per-step results.
    innovation: DVector<f64>,
    s: DMatrix<f64>,
    gain: DMatrix<f64>,
    nis: Option<f64>,
    // Workspaces.
    x_next: DVector<f64>,
    /// `x̂⁺` of a fused step (`x_next` holds `x̂⁻` until it is committed).
    x_post: DVector<f64>,
    p_next: DMatrix<f64>,
    jac_values: DMatrix<f64>,
    /// The pairs of a low-rank `jac_values` in use this step
    /// ([`ProcessModel::jacobian_pairs`]).
    jac_pairs: usize,
    h_values: DMatrix<f64>,
    z_pred: DVector<f64>,
    u: DMatrix<f64>,
    chol: DMatrix<f64>,
    solve_buf: Vec<f64>,
}

fn first_non_finite_vec(v: &DVector<f64>) -> Option<(usize, f64)> {
    if crate::linalg::simd::all_finite(v.as_slice()) {
        return None;
    }
    v.iter().enumerate().find(|(_, x)| !x.is_finite()).map(|(i, &x)| (i, x))
}

/// `K ← U L⁻ᵀ L⁻¹` for `S = L Lᵀ`: row `i` of `K` is
/// `cholesky_solve_in_place(L, U[i, :])`, with the same operations in the
/// same order, computed one column of `K` at a time over all rows.
///
/// For the paper's `m = 4` all four columns of a block of rows are done in
/// registers in one pass ([`crate::linalg::simd::gain_rows`], the same
/// operations on every entry).
fn gain_from_cholesky(u: &DMatrix<f64>, l: &DMatrix<f64>, k: &mut DMatrix<f64>) {
    use crate::linalg::simd::{div, gain_rows, sub_scaled};
    let (n, m) = u.shape();
    if m == 4 {
        let l4: [[f64; 4]; 4] = std::array::from_fn(|c| std::array::from_fn(|j| l[(c, j)]));
        gain_rows(u.as_slice(), &l4, k.as_mut_slice());
        return;
    }
    k.copy_from(u);
    let ks = k.as_mut_slice();
    // forward: y_c = (u_c - Σ_{j<c} L[c, j] y_j) / L[c, c]
    for c in 0..m {
        let (done, rest) = ks.split_at_mut(c * n);
        let col = &mut rest[..n];
        for j in 0..c {
            sub_scaled(col, l[(c, j)], &done[j * n..(j + 1) * n]);
        }
        div(col, l[(c, c)]);
    }
    // backward: x_c = (y_c - Σ_{j>c} L[j, c] x_j) / L[c, c]
    for c in (0..m).rev() {
        let (head, done) = ks.split_at_mut((c + 1) * n);
        let col = &mut head[c * n..];
        for j in c + 1..m {
            sub_scaled(col, l[(j, c)], &done[(j - c - 1) * n..(j - c) * n]);
        }
        div(col, l[(c, c)]);
    }
}

fn first_non_finite_mat(a: &DMatrix<f64>) -> Option<(usize, usize, f64)> {
    if crate::linalg::simd::all_finite(a.as_slice()) {
        return None;
    }
    let n = a.nrows();
    a.as_slice()
        .iter()
        .position(|x| !x.is_finite())
        .map(|idx| (idx % n, idx / n, a.as_slice()[idx]))
}

impl<P: ProcessModel, M: MeasurementModel, B: Backend> Ekf<P, M, B> {
    /// Builds a filter after checking every input.
    ///
    /// # Errors
    /// - [`EkfError::ZeroDimension`] if `n` or `m` is 0;
    /// - [`EkfError::DimensionMismatch`] for any wrongly sized model or setup
    ///   entry;
    /// - [`EkfError::IndexOutOfRange`] for a selected state or Jacobian column
    ///   outside the state;
    /// - [`EkfError::NonFinite`] for non-finite `x0`, `P0`, `Q`, `R` or `F₀`;
    /// - [`EkfError::NotSymmetric`], [`EkfError::NotPositiveSemidefinite`]
    ///   (`P0`, `Q`) and [`EkfError::NotPositiveDefinite`] (`R`).
    pub fn new(process: P, measurement: M, setup: FilterSetup, mut backend: B) -> Result<Self, EkfError> {
        let n = process.state_dim();
        let m = measurement.measurement_dim();
        if n == 0 {
            return Err(EkfError::ZeroDimension {
                what: "state dimension",
            });
        }
        if m == 0 {
            return Err(EkfError::ZeroDimension {
                what: "measurement dimension",
            });
        }
        if measurement.state_dim() != n {
            return Err(EkfError::DimensionMismatch {
                what: "measurement model state dimension",
                expected: (n, 1),
                got: (measurement.state_dim(), 1),
            });
        }
        let jacobian_structure = process.jacobian_structure();
        let jac_shape = match &jacobian_structure {
            JacobianStructure::Dense => (n, n),
            JacobianStructure::BasePlusColumns { base, columns } => {
                check_shape("Jacobian base F0", base, n, n)?;
                check_finite_matrix("Jacobian base F0", base)?;
                if let Some(&index) = columns.iter().find(|&&c| c >= n) {
                    return Err(EkfError::IndexOutOfRange {
                        what: "Jacobian correction column",
                        index,
                        dim: n,
                    });
                }
                (n, columns.len())
            }
            JacobianStructure::SparseImplicit { step, columns } => {
                if step.dim() != n {
                    return Err(EkfError::DimensionMismatch {
                        what: "implicit step dimension",
                        expected: (n, n),
                        got: (step.dim(), step.dim()),
                    });
                }
                if let Some(&index) = columns.iter().find(|&&c| c >= n) {
                    return Err(EkfError::IndexOutOfRange {
                        what: "Jacobian correction column",
                        index,
                        dim: n,
                    });
                }
                (n, columns.len())
            }
            JacobianStructure::BlockLowRank { base, rank } => {
                if base.dim() != n {
                    return Err(EkfError::DimensionMismatch {
                        what: "block-diagonal Jacobian base",
                        expected: (n, n),
                        got: (base.dim(), base.dim()),
                    });
                }
                (n, 2 * rank)
            }
        };
        let measurement_structure = measurement.structure();
        if let MeasurementStructure::Selection(indices) = &measurement_structure {
            if indices.len() != m {
                return Err(EkfError::DimensionMismatch {
                    what: "selection indices",
                    expected: (m, 1),
                    got: (indices.len(), 1),
                });
            }
            if let Some(&index) = indices.iter().find(|&&i| i >= n) {
                return Err(EkfError::IndexOutOfRange {
                    what: "measured state",
                    index,
                    dim: n,
                });
            }
        }
        check_vector("x0", &setup.x0, n)?;
        check_covariance("P0", &setup.p0, n, Definiteness::Semi)?;
        check_covariance("Q", &setup.q, n, Definiteness::Semi)?;
        check_covariance("R", &setup.r, m, Definiteness::Definite)?;

        let h_constant = measurement.jacobian_is_constant();
        let mut h_values = DMatrix::zeros(m, n);
        if h_constant && measurement_structure == MeasurementStructure::Dense {
            measurement.jacobian(&setup.x0, &mut h_values);
            if h_values.shape() != (m, n) {
                return Err(EkfError::DimensionMismatch {
                    what: "measurement model Jacobian",
                    expected: (m, n),
                    got: h_values.shape(),
                });
            }
        }

        backend.prepare(n, m);
        Ok(Self {
            process,
            measurement,
            backend,
            jacobian_structure,
            measurement_structure,
            h_constant,
            q: symmetrised(&setup.q),
            r: symmetrised(&setup.r),
            x: setup.x0,
            p: symmetrised(&setup.p0),
            step: 0,
            stats: Stats::default(),
            diverged: None,
            bounds: Vec::new(),
            nis_gate: None,
            gate_max_run: u64::MAX,
            rejected_run: 0,
            gate_open: false,
            consistent_run: 0,
            gated: 0,
            gate_reopened: 0,
            innovation: DVector::zeros(m),
            s: DMatrix::zeros(m, m),
            gain: DMatrix::zeros(n, m),
            nis: None,
            x_next: DVector::zeros(n),
            x_post: DVector::zeros(n),
            p_next: DMatrix::zeros(n, n),
            jac_values: DMatrix::zeros(jac_shape.0, jac_shape.1),
            jac_pairs: jac_shape.1 / 2,
            h_values,
            z_pred: DVector::zeros(m),
            u: DMatrix::zeros(n, m),
            chol: DMatrix::zeros(m, m),
            solve_buf: vec![0.0; m],
        })
    }

    fn diverge(&mut self, d: Divergence) -> StepStatus {
        self.diverged = Some(d.clone());
        StepStatus::Diverged(d)
    }

    /// Prediction (eqs. 36–38): `x̂ ← f_k(x̂)`, `P ← F_k P F_kᵀ + Q`, with
    /// `F_k` the Jacobian at the old `x̂`. Advances the step index.
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`] if the process model resized its
    /// output buffers.
    pub fn predict(&mut self) -> Result<StepStatus, EkfError> {
        if let Some(d) = &self.diverged {
            return Ok(StepStatus::Diverged(d.clone()));
        }
        self.nis = None;
        if let Some(status) = self.linearise()? {
            return Ok(status);
        }
        Ok(self.finish_predict())
    }

    /// First half of [`Ekf::predict`]: `x_next ← f_k(x̂)` and the
    /// Jacobian's values at `x̂`; `Some` if the filter diverged here.
    fn linearise(&mut self) -> Result<Option<StepStatus>, EkfError> {
        let n = self.x.len();
        self.process.propagate(self.step, &self.x, &mut self.x_next);
        check_vector_len("process model output x_next", &self.x_next, n)?;
        if !self.process.jacobian_writes_all() {
            self.jac_values.as_mut_slice().fill(0.0);
        }
        let jac_shape = self.jac_values.shape();
        self.process.jacobian(self.step, &self.x, &mut self.jac_values);
        if self.jac_values.shape() != jac_shape {
            return Err(EkfError::DimensionMismatch {
                what: "process model Jacobian values",
                expected: jac_shape,
                got: self.jac_values.shape(),
            });
        }
        if let JacobianStructure::BlockLowRank { rank, .. } = self.jacobian_structure {
            let used = self.process.jacobian_pairs().unwrap_or(rank);
            if used > rank {
                return Err(EkfError::TooManyPairs { used, rank });
            }
            self.jac_pairs = used;
        }
        if let Some((index, value)) = first_non_finite_vec(&self.x_next) {
            let step = self.step;
            return Ok(Some(self.diverge(Divergence::NonFiniteState {
                step,
                stage: Stage::Predict,
                index,
                value,
            })));
        }
        Ok(None)
    }

    /// Second half of [`Ekf::predict`], after [`Ekf::linearise`]:
    /// `P ← F P Fᵀ + Q`, then the prediction is the estimate.
    fn finish_predict(&mut self) -> StepStatus {
        let f = jacobian_of(&self.jacobian_structure, &self.jac_values, self.jac_pairs);
        self.backend.predict_covariance(&self.p, f, &self.q, &mut self.p_next);
        if let Some((row, col, value)) = first_non_finite_mat(&self.p_next) {
            let step = self.step;
            return self.diverge(Divergence::NonFiniteCovariance {
                step,
                stage: Stage::Predict,
                row,
                col,
                value,
            });
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        std::mem::swap(&mut self.p, &mut self.p_next);
        self.step += 1;
        self.stats.predictions += 1;
        StepStatus::Predicted
    }

    /// The predict and update of [`Ekf::step`] as one covariance pass, for
    /// back ends with [`Backend::prior_cross_covariance`]: after
    /// [`Ekf::linearise`], `U = P⁻ Hᵀ` from
    /// [`Backend::prior_cross_covariance`], then `S`, the NIS and the gate,
    /// then `P⁺` (or `P⁻` if gated) in one [`Backend::fused_covariance`],
    /// with one finiteness check.
    ///
    /// Returns `None`, with the filter as after [`Ekf::linearise`] (`x̂`,
    /// `P`, the counters and the gate untouched), whenever the result could
    /// differ from [`Ekf::finish_predict`] followed by [`Ekf::update`]
    /// other than by rounding: a non-finite measurement, a model that
    /// resized its outputs, `S` not positive definite, a non-finite NIS,
    /// `x̂⁺` or `P`, or a back end without a fused path. The caller then
    /// takes that separate path, which reports these cases as it always has.
    fn fused_step(&mut self, z: &[f64]) -> Option<StepStatus> {
        let (n, m) = (self.x.len(), self.innovation.len());
        if z.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // x_next is x̂⁻
        self.measurement.predict(&self.x_next, &mut self.z_pred);
        if self.z_pred.len() != m {
            return None;
        }
        let h = match &self.measurement_structure {
            MeasurementStructure::Selection(indices) => Observation::Selection(indices),
            MeasurementStructure::Dense => {
                refresh_jacobian(&self.measurement, self.h_constant, &self.x_next, &mut self.h_values);
                if self.h_values.shape() != (m, n) {
                    return None;
                }
                Observation::Dense(&self.h_values)
            }
        };
        let f = jacobian_of(&self.jacobian_structure, &self.jac_values, self.jac_pairs);
        if !self.backend.prior_cross_covariance(&self.p, f, &self.q, h, &mut self.u) {
            return None;
        }
        for (i, zi) in z.iter().enumerate() {
            self.innovation[i] = zi - self.z_pred[i];
        }
        innovation_covariance(h, &self.u, &self.r, &mut self.s);
        if cholesky(&self.s, &mut self.chol).is_err() {
            return None;
        }
        let nis = self.nis_of_innovation();
        if !nis.is_finite() {
            return None;
        }
        let saved = self.gate_state();
        let accepted = self.gate(nis);
        let h = observation_of(&self.measurement_structure, &self.h_values);
        let f = jacobian_of(&self.jacobian_structure, &self.jac_values, self.jac_pairs);
        let Some(reopened) = accepted else {
            // gated: the prediction is the estimate
            if !self
                .backend
                .fused_covariance(&self.p, f, &self.q, h, None, &mut self.p_next)
            {
                self.restore_gate_state(saved);
                return None;
            }
            std::mem::swap(&mut self.x, &mut self.x_next);
            std::mem::swap(&mut self.p, &mut self.p_next);
            self.step += 1;
            self.stats.predictions += 1;
            return Some(StepStatus::Gated { nis });
        };
        gain_from_cholesky(&self.u, &self.chol, &mut self.gain);
        self.x_post.copy_from(&self.x_next);
        self.x_post.gemv(1.0, &self.gain, &self.innovation, 1.0);
        if first_non_finite_vec(&self.x_post).is_some() {
            self.restore_gate_state(saved);
            return None;
        }
        let terms = UpdateTerms {
            gain: &self.gain,
            r: &self.r,
            u: &self.u,
            s: &self.s,
        };
        if !self
            .backend
            .fused_covariance(&self.p, f, &self.q, h, Some(terms), &mut self.p_next)
        {
            self.restore_gate_state(saved);
            return None;
        }
        std::mem::swap(&mut self.x, &mut self.x_post);
        std::mem::swap(&mut self.p, &mut self.p_next);
        self.step += 1;
        self.stats.predictions += 1;
        Some(self.finish_update(nis, reopened))
    }

    /// `νᵀ S⁻¹ ν` with the Cholesky factor of `S` in `chol`.
    fn nis_of_innovation(&mut self) -> f64 {
        self.solve_buf.copy_from_slice(self.innovation.as_slice());
        cholesky_solve_in_place(&self.chol, &mut self.solve_buf);
        self.innovation.iter().zip(&self.solve_buf).map(|(a, b)| a * b).sum()
    }

    /// The outlier gate's decision for `nis` (see [`Ekf::set_nis_gate`]):
    /// `None` if the measurement is rejected (counted), otherwise whether
    /// the gate opened for it.
    fn gate(&mut self, nis: f64) -> Option<bool> {
        // `!(nis <= g)` also rejects a NIS that overflowed to inf.
        let mut reopened = false;
        if let Some(g) = self.nis_gate {
            if !self.gate_open && self.rejected_run >= self.gate_max_run {
                self.gate_open = true;
                self.consistent_run = 0;
                reopened = true;
            }
            if nis <= g {
                self.consistent_run += 1;
                if self.gate_open && self.consistent_run >= GATE_REARM {
                    self.gate_open = false;
                }
            } else {
                self.consistent_run = 0;
                if !self.gate_open {
                    self.gated += 1;
                    self.rejected_run += 1;
                    return None;
                }
            }
        }
        Some(reopened)
    }

    fn gate_state(&self) -> (u64, bool, u64, u64) {
        (self.rejected_run, self.gate_open, self.consistent_run, self.gated)
    }

    fn restore_gate_state(&mut self, (rejected_run, gate_open, consistent_run, gated): (u64, bool, u64, u64)) {
        self.rejected_run = rejected_run;
        self.gate_open = gate_open;
        self.consistent_run = consistent_run;
        self.gated = gated;
    }

    /// The end of a completed update (the new `x̂`, `P` are in place):
    /// bounds, counters.
    fn finish_update(&mut self, nis: f64, reopened: bool) -> StepStatus {
        for b in &self.bounds {
            let v = self.x[b.index];
            let c = v.clamp(b.lower, b.upper);
            if c != v {
                self.x[b.index] = c;
                self.stats.clamped_entries += 1;
            }
        }
        self.stats.updates += 1;
        self.rejected_run = 0;
        self.gate_reopened += u64::from(reopened);
        self.nis = Some(nis);
        StepStatus::Updated { nis }
    }

    /// Measurement update (eqs. 39–41, Joseph form) with measurement `z`
    /// (length `m`). A non-finite entry in `z` skips the update; with an
    /// outlier gate set ([`Ekf::set_nis_gate`]), a measurement whose NIS
    /// exceeds it is rejected ([`StepStatus::Gated`]): `x̂` and `P` stay
    /// those of the prediction.
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`] if `z` does not have length `m`, or if
    /// the measurement model resized its output buffers.
    pub fn update(&mut self, z: &[f64]) -> Result<StepStatus, EkfError> {
        if let Some(d) = &self.diverged {
            return Ok(StepStatus::Diverged(d.clone()));
        }
        let n = self.x.len();
        let m = self.innovation.len();
        self.nis = None;
        if z.len() != m {
            return Err(EkfError::DimensionMismatch {
                what: "measurement z",
                expected: (m, 1),
                got: (z.len(), 1),
            });
        }
        if let Some((index, &value)) = z.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            self.stats.skipped_measurements += 1;
            self.rejected_run += 1;
            return Ok(StepStatus::MeasurementSkipped { index, value });
        }
        self.measurement.predict(&self.x, &mut self.z_pred);
        check_vector_len("measurement model output z_pred", &self.z_pred, m)?;
        let h = match &self.measurement_structure {
            MeasurementStructure::Selection(indices) => Observation::Selection(indices),
            MeasurementStructure::Dense => {
                refresh_jacobian(&self.measurement, self.h_constant, &self.x, &mut self.h_values);
                if self.h_values.shape() != (m, n) {
                    return Err(EkfError::DimensionMismatch {
                        what: "measurement model Jacobian",
                        expected: (m, n),
                        got: self.h_values.shape(),
                    });
                }
                Observation::Dense(&self.h_values)
            }
        };
        for (i, zi) in z.iter().enumerate() {
            self.innovation[i] = zi - self.z_pred[i];
        }
        // U = P Hᵀ, S = H U + R (eq. 40's bracket).
        self.backend.cross_covariance(&self.p, h, &mut self.u);
        innovation_covariance(h, &self.u, &self.r, &mut self.s);
        if let Err((pivot, value)) = cholesky(&self.s, &mut self.chol) {
            let step = self.step;
            return Ok(self.diverge(Divergence::InnovationCovarianceNotPositiveDefinite { step, pivot, value }));
        }
        // NIS = νᵀ S⁻¹ ν, then the gate.
        let nis = self.nis_of_innovation();
        let Some(reopened) = self.gate(nis) else {
            return Ok(StepStatus::Gated { nis });
        };
        let h = observation_of(&self.measurement_structure, &self.h_values);
        // K = U S⁻¹ (eq. 40): for each row, forward then backward
        // substitution with the Cholesky factor L (S = L Lᵀ), the same
        // operations in the same order as `cholesky_solve_in_place` on that
        // row, but run over all n rows at once, column by column (vectorised).
        gain_from_cholesky(&self.u, &self.chol, &mut self.gain);
        // x̂ ← x̂ + K ν (eq. 39).
        self.x_next.copy_from(&self.x);
        self.x_next.gemv(1.0, &self.gain, &self.innovation, 1.0);
        if let Some((index, value)) = first_non_finite_vec(&self.x_next) {
            let step = self.step;
            return Ok(self.diverge(Divergence::NonFiniteState {
                step,
                stage: Stage::Update,
                index,
                value,
            }));
        }
        self.backend
            .joseph_update(&self.p, h, &self.gain, &self.r, &self.u, &self.s, &mut self.p_next);
        if let Some((row, col, value)) = first_non_finite_mat(&self.p_next) {
            let step = self.step;
            return Ok(self.diverge(Divergence::NonFiniteCovariance {
                step,
                stage: Stage::Update,
                row,
                col,
                value,
            }));
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        std::mem::swap(&mut self.p, &mut self.p_next);
        Ok(self.finish_update(nis, reopened))
    }

    /// Bounds on state entries, enforced after every completed update by
    /// clamping the estimate (P is left unchanged). This is the simple
    /// projection the issue allows until a proper constrained update exists;
    /// it keeps, for example, `k_s >= 0` and `0 <= μ <= μ_max`. Replaces
    /// earlier bounds and clamps the current estimate at once.
    ///
    /// # Errors
    /// [`EkfError::IndexOutOfRange`] for an index outside the state;
    /// [`EkfError::BadSetting`] for a NaN bound or `lower > upper`.
    pub fn set_bounds(&mut self, bounds: Vec<StateBound>) -> Result<(), EkfError> {
        let n = self.x.len();
        for b in &bounds {
            b.check(n)?;
        }
        for b in &bounds {
            self.x[b.index] = self.x[b.index].clamp(b.lower, b.upper);
        }
        self.bounds = bounds;
        Ok(())
    }

    /// The outlier gate: a measurement whose normalised innovation squared
    /// `νᵀ S⁻¹ ν` exceeds `threshold` is not used (the update returns
    /// [`StepStatus::Gated`] and is counted by [`Ekf::gated_updates`]).
    /// For a consistent filter the NIS is χ²(m)-distributed, so the
    /// threshold is a χ²(m) quantile (see
    /// [`crate::EstimatorSettings::nis_gate_probability`]). `None` (the
    /// default of a new filter) turns the gate off.
    ///
    /// Once `max_run` measurements in a row have not been used (gated, or
    /// skipped as not finite), the gate opens: every measurement is used,
    /// as by a filter without gate, until 10 updates in a row
    /// have had a NIS under the threshold ([`Ekf::gate_reopened`] counts
    /// the openings). So a filter whose prediction drifted during a
    /// dropout, or after a real change of the system, cannot lock itself
    /// out.
    ///
    /// # Errors
    /// [`EkfError::BadSetting`] for a threshold that is not a finite
    /// number > 0.
    pub fn set_nis_gate(&mut self, threshold: Option<f64>, max_run: u64) -> Result<(), EkfError> {
        if let Some(g) = threshold
            && !(g.is_finite() && g > 0.0)
        {
            return Err(EkfError::BadSetting {
                name: "NIS gate".into(),
                value: g.to_string(),
                reason: "a finite number > 0",
            });
        }
        self.nis_gate = threshold;
        self.gate_max_run = max_run;
        self.gate_open = false;
        Ok(())
    }

    /// The outlier gate's threshold, if set.
    pub fn nis_gate(&self) -> Option<f64> {
        self.nis_gate
    }

    /// Measurements rejected by the outlier gate so far.
    pub fn gated_updates(&self) -> u64 {
        self.gated
    }

    /// How often the gate opened because `max_run` measurements in a row
    /// had not been used ([`Ekf::set_nis_gate`]).
    pub fn gate_reopened(&self) -> u64 {
        self.gate_reopened
    }

    /// Replaces the estimate `x̂` and, if given, the covariance `P` (for a
    /// correction applied outside the filter, e.g. the projection of
    /// [`crate::ParameterProjection`]). The step index and counters are kept.
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`] for a wrongly sized `x` or `p`;
    /// [`EkfError::NonFinite`] for a non-finite entry.
    pub fn set_estimate(&mut self, x: &DVector<f64>, p: Option<&DMatrix<f64>>) -> Result<(), EkfError> {
        let n = self.x.len();
        check_vector("corrected estimate x", x, n)?;
        if let Some(p) = p {
            check_shape("corrected covariance P", p, n, n)?;
            check_finite_matrix("corrected covariance P", p)?;
            self.p.copy_from(p);
        }
        self.x.copy_from(x);
        Ok(())
    }

    /// The bounds set by [`Ekf::set_bounds`].
    pub fn bounds(&self) -> &[StateBound] {
        &self.bounds
    }

    /// One filter step: [`Ekf::predict`], then [`Ekf::update`] with `z`.
    /// A back end with a fused path ([`Backend::prior_cross_covariance`])
    /// runs both in one call: the same result as the separate calls, bit
    /// for bit or to rounding as that back end documents
    /// ([`crate::ModalBackend`]).
    ///
    /// # Errors
    /// As [`Ekf::predict`] and [`Ekf::update`]; a wrongly sized `z` is
    /// rejected before the prediction, leaving the filter unchanged.
    pub fn step(&mut self, z: &[f64]) -> Result<StepStatus, EkfError> {
        // Reject a wrongly sized measurement before predicting, so that
        // misuse leaves the filter unchanged.
        let m = self.innovation.len();
        if z.len() != m {
            return Err(EkfError::DimensionMismatch {
                what: "measurement z",
                expected: (m, 1),
                got: (z.len(), 1),
            });
        }
        if let Some(d) = &self.diverged {
            return Ok(StepStatus::Diverged(d.clone()));
        }
        self.nis = None;
        if let Some(status) = self.linearise()? {
            return Ok(status);
        }
        if let Some(status) = self.fused_step(z) {
            return Ok(status);
        }
        match self.finish_predict() {
            StepStatus::Predicted => self.update(z),
            other => Ok(other),
        }
    }

    /// Current estimate `x̂`.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// Current error covariance `P` (exactly symmetric).
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Step index `k` of the current estimate (number of predictions made).
    pub fn step_index(&self) -> u64 {
        self.step
    }

    /// Innovation `ν = z - h(x̂⁻)` of the last update, if the last call was a
    /// completed update.
    pub fn innovation(&self) -> Option<&DVector<f64>> {
        self.nis.map(|_| &self.innovation)
    }

    /// Innovation covariance `S = H P⁻ Hᵀ + R` of the last completed update.
    pub fn innovation_covariance(&self) -> Option<&DMatrix<f64>> {
        self.nis.map(|_| &self.s)
    }

    /// Gain `K` (eq. 40) of the last completed update.
    pub fn gain(&self) -> Option<&DMatrix<f64>> {
        self.nis.map(|_| &self.gain)
    }

    /// Normalised innovation squared `νᵀ S⁻¹ ν` of the last completed
    /// update. For a consistent filter its mean is `m`.
    pub fn nis(&self) -> Option<f64> {
        self.nis
    }

    /// The divergence, if the filter has diverged.
    pub fn divergence(&self) -> Option<&Divergence> {
        self.diverged.as_ref()
    }

    /// Work counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// Name of the back end.
    pub fn backend_name(&self) -> String {
        self.backend.name()
    }

    /// The process model.
    pub fn process(&self) -> &P {
        &self.process
    }

    /// The process model, to change known inputs between steps.
    pub fn process_mut(&mut self) -> &mut P {
        &mut self.process
    }

    /// The measurement model.
    pub fn measurement(&self) -> &M {
        &self.measurement
    }
}

/// `h ← H` at `x` for a dense measurement Jacobian (zeroed first), unless
/// it is `constant` (filled once by [`Ekf::new`]).
fn refresh_jacobian<M: MeasurementModel>(measurement: &M, constant: bool, x: &DVector<f64>, h: &mut DMatrix<f64>) {
    if !constant {
        h.as_mut_slice().fill(0.0);
        measurement.jacobian(x, h);
    }
}

/// The measurement Jacobian as the back end sees it (`h_values` filled for
/// a dense one).
fn observation_of<'a>(structure: &'a MeasurementStructure, h_values: &'a DMatrix<f64>) -> Observation<'a> {
    match structure {
        MeasurementStructure::Selection(indices) => Observation::Selection(indices),
        MeasurementStructure::Dense => Observation::Dense(h_values),
    }
}

/// The Jacobian of this step as the back end sees it (`pairs`: the pairs
/// of a low-rank one in use).
fn jacobian_of<'a>(structure: &'a JacobianStructure, values: &'a DMatrix<f64>, pairs: usize) -> Jacobian<'a> {
    match structure {
        JacobianStructure::Dense => Jacobian::Dense(values),
        JacobianStructure::BasePlusColumns { base, columns } => Jacobian::BasePlusColumns { base, columns, values },
        JacobianStructure::SparseImplicit { step, columns } => Jacobian::SparseImplicit { step, columns, values },
        JacobianStructure::BlockLowRank { base, .. } => Jacobian::BlockLowRank { base, values, pairs },
    }
}

/// `s ← H U + R` (eq. 40's bracket), exactly symmetric.
fn innovation_covariance(h: Observation<'_>, u: &DMatrix<f64>, r: &DMatrix<f64>, s: &mut DMatrix<f64>) {
    let m = r.nrows();
    match h {
        Observation::Selection(indices) => {
            for (a, &ia) in indices.iter().enumerate() {
                for b in 0..m {
                    s[(a, b)] = u[(ia, b)] + r[(a, b)];
                }
            }
        }
        Observation::Dense(hm) => {
            // s[:, b] = r[:, b] + Σ_i H[:, i] U[i, b], over the columns of H
            // (m entries each: no n × m product set-up for m = 4)
            s.copy_from(r);
            let (hs, us) = (hm.as_slice(), u.as_slice());
            let n = hm.ncols();
            if m == 4 {
                // the sensor pairs of the paper (m = 4): the four columns
                // of S side by side (one register each), one pass over H
                // and U; each entry summed from 0 in ascending i, then
                // added to R
                let acc = crate::linalg::simd::four_by_four(hs, us);
                for (sb, a) in s.as_mut_slice().chunks_exact_mut(4).zip(acc) {
                    for (o, a) in sb.iter_mut().zip(a) {
                        *o += a;
                    }
                }
                symmetrise_in_place(s);
                return;
            }
            for b in 0..m {
                let sb = &mut s.as_mut_slice()[b * m..(b + 1) * m];
                let ub = &us[b * n..(b + 1) * n];
                for (hi, &u) in hs.chunks_exact(m).zip(ub) {
                    for (o, h) in sb.iter_mut().zip(hi) {
                        *o += h * u;
                    }
                }
            }
        }
    }
    symmetrise_in_place(s);
}

fn check_vector_len(what: &'static str, v: &DVector<f64>, n: usize) -> Result<(), EkfError> {
    if v.len() != n {
        return Err(EkfError::DimensionMismatch {
            what,
            expected: (n, 1),
            got: (v.len(), 1),
        });
    }
    Ok(())
}
