//! The rotor's moving-horizon estimator (issue 7): contact forces as
//! decision variables of a window QP solved by clarabel, with the
//! `stabilised` EKF as arrival-cost filter and fallback.
//!
//! # The window problem
//! At sample `k` the window holds the samples `s_0 = k − N … s_N = k`
//! (shorter at the start of a run). The mechanical state `η` (no `k_s`, μ)
//! follows the rotor's exact linear model, with the contact force
//! `f = (F_cy, F_cx)` of each plane as an input that is piecewise linear on
//! a grid of `S` segments per sample (`j = a S + s`, `h = t_s / S`; below,
//! the index `a` runs over this grid and the measurements sit at
//! `j = a S`):
//!
//! ```text
//! η_{a+1} = A η_a + b_a + G_a f_a + G_b f_{a+1} + w_a        A = e^{A_c h}, exact for a linear force (eqs. 15–16)
//! G_a = Γ_0 − Γ_1 / h,  G_b = Γ_1 / h                       (rotor_model::discretize_polynomial, degree 1)
//! b_a  = known inputs (unbalance, gravity) over the segment, from RotorProcess with k_s = 0
//! f_a  = F_N,a d_a,   d_a = (−y − Γ μ̂ x, −x + Γ μ̂ y) / d     (eq. 7 with Θ = 1, direction frozen)
//! z_a  = C η_a + v_a                                          (eq. 31)
//! ```
//!
//! Decision variables: the window's initial deviation `δη_0 ~ N(0, P_0)`
//! (`P_0` the EKF's covariance at `s_0`, mechanical block: the arrival
//! cost), the process noise `w_a ~ N(0, Q)` (the EKF's `Q` of `η`, all 72
//! components) and one normal force `F_N,a` per plane and sample. Cost:
//!
//! ```text
//! ½ δη_0ᵀ P_0⁻¹ δη_0 + ½ Σ w_aᵀ Q⁻¹ w_a + ½ Σ |z_a − C η_a|² / σ_r²
//!   + ½ Σ (F_N,a − k̂_s k̄ (n̄_aᵀ p_a − r0))² / σ_law²       contact-law residual (optional, σ_law = ∞ drops it)
//! s.t.  F_N,a ≥ 0                 where the linearisation has d̄_a ≥ r0 − margin
//!       F_N,a = 0                 where d̄_a < r0 − margin (out of contact by the margin)
//! ```
//!
//! with `p_a` the plane node's `(y, x)`, `n̄_a = p̄_a / |p̄_a|` and
//! `k̄ = 10⁹ N/m`; `k̂_s`, `μ̂` are the EKF's current estimates. The
//! contact-law residual is a pseudo-measurement: without it the force of
//! the newest sample is only seen through `G_b` (about a micrometre of
//! sensor displacement per kilonewton), with it the force is tied to the
//! estimated penetration as in eq. (7).
//!
//! **Friction** is the frozen-slip-direction equality `F_t = Γ μ̂ F_N`
//! (Γ = sgn(v) from the linearisation trajectory), folded into the direction
//! `d_a`: the problem stays a QP with one force variable per plane and
//! sample. The second-order-cone variant `|F_t| ≤ μ F_N` is not built.
//!
//! # Condensing: the QP clarabel sees
//! `δη_0` and `w` are unconstrained, so they are eliminated exactly: every
//! residual row `i` is `y_i = c_iᵀ o_{a_i} (+ F_N,a_i for a law row)` of the
//! outputs `o_a = Ξ η_a`, `Ξ = [C; P_c]` (sensors and contact nodes), and
//! for fixed forces the rows are Gaussian with covariance
//!
//! ```text
//! Σ = Ψ_0 P_0 Ψ_0ᵀ + Σ_w + diag(σ_r², σ_law²)      Ψ_0 rows: c_iᵀ Ξ A^{a_i}
//! Cov_w(o_a, o_b) = Ξ A^{a−b} Π_b Ξᵀ  (a ≥ b),     Π_0 = 0,  Π_{b+1} = A Π_b Aᵀ + Q
//! ```
//!
//! (`Ξ A^i Π_b Ξᵀ` precomputed once: the model is time invariant). With
//! `Σ = L Lᵀ`, the forces solve the dense QP `min ½ Fᵀ Ψ̃ᵀ Ψ̃ F − ỹᵀ Ψ̃ F,
//! F ≥ 0`, `Ψ̃ = L⁻¹ Ψ_f`, `ỹ = L⁻¹ (y − ȳ)`: one variable per free force
//! (at most `(N S + 1) p`), instead of `74 (N S + 1)` states. This is the exact minimiser of the full
//! problem above (generalised least squares); `δη_0` and `w` follow by back
//! substitution, `α = Σ⁻¹ (ỹ-residual)` and
//!
//! ```text
//! η̂_N = η̄_N(F) + A^N P_0 Σ_b Ξ_bᵀ β_b + Σ_b A^{N−b} Π_b Ξᵀ β_b,    β_b = Σ_{rows i at b} c_i α_i.
//! ```
//!
//! Cost per window: `O(M n²)` for the arrival block (`M ≈ m N + p N S`
//! rows), `O(M³)` for the Cholesky of `Σ`, and a clarabel solve with up to
//! `(N S + 1) p` variables and a dense `P` (which clarabel's sparse LDL
//! handles poorly beyond a hundred variables: see the crate docs, Cost).
//!
//! # Warm start and clarabel data updates
//! The linearisation trajectory (contact set, directions `n̄`, `d`) of the
//! samples that the previous window also held is that window's posterior
//! (shifted by one sample, real-time-iteration style); the newest sample
//! uses the EKF's estimate. `iterations > 1` relinearises about the current
//! window's own posterior. clarabel 0.11 has no primal–dual warm start;
//! what is reused is the solver: while the number of free forces is
//! unchanged the QP has the same pattern (dense upper triangle of `P`,
//! `A = −I`), so only `P` and `q` are overwritten with
//! `DefaultSolver::update_P` / `update_q` (presolve off, structural zeros
//! kept); a new solver is built only when that number changes
//! ([`MheStats::rebuilds`]).
//!
//! # Failures
//! A clarabel status other than `Solved` (or a `Σ` that fails its
//! Cholesky factorisation) makes the step fall back to the EKF's estimate;
//! it is counted in [`MheStats::fallbacks`] and never aborts the run.

use std::collections::VecDeque;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use rotor_model::contact::{STIFFNESS_SCALE, contact_force};
use rotor_model::fe::{dof_x, dof_y};
use rotor_model::{ContactPlane, Rotor, discretize_polynomial};
use serde::{Deserialize, Serialize};

use crate::estimator::ContactEstimate;
use crate::settings::EstimatorSettings;
use crate::{ContactForceEstimator, EkfError, ProcessModel, RotorProcess, StepStatus, StructuredFaer};

/// Settings of the [`MovingHorizonEstimator`] (the arrival-cost EKF has its
/// own [`EstimatorSettings`]). TOML: missing keys take the defaults,
/// unknown keys are an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MheSettings {
    /// Window length N in samples, 1 ..= 200 (default: 10, chosen here from
    /// the bench and the accuracy runs, see the crate docs).
    pub window: usize,
    /// Force grid: `S` first-order-hold force segments per sample (the
    /// contact mode of k̄ = 10⁹ N/m is near 700 Hz, above the 500 Hz
    /// Nyquist frequency of t_s = 1 ms, so one segment per sample cannot
    /// follow it), 1 ..= 20 (default: 4, chosen here, see the crate docs).
    pub force_substeps: usize,
    /// Linearisations per window (real-time iteration: 1 relinearises only
    /// the new sample), 1 ..= 10 (default: 1).
    pub iterations: usize,
    /// Take the previous window's posterior as the linearisation of the
    /// samples it held (default: true).
    pub warm_start: bool,
    /// A force is free (`F_N ≥ 0`) where the linearised radial displacement
    /// is at least `r0 − contact_margin`, and zero elsewhere; m, finite,
    /// ≥ 0 (default: 2e-5 = 20 µm, twice the penetration at 20 kN, chosen
    /// here).
    pub contact_margin: f64,
    /// σ of the contact-law pseudo-measurement, N, > 0; `inf` drops it
    /// (pure unknown-input estimation) (default: 100 N, chosen here: 0.1 µm
    /// of penetration at k̄ = 10⁹ N/m).
    pub sigma_law: f64,
    /// σ of the window's process noise on each displacement state per
    /// sample, m, > 0 (default: 1e-6, the `stabilised` EKF's).
    pub sigma_displacement: f64,
    /// σ of the window's process noise on each velocity state per sample,
    /// m/s, > 0 (default: 1e-3, a third of the `stabilised` EKF's: the
    /// window carries the contact force explicitly; chosen here from a
    /// sweep, see the crate docs).
    pub sigma_velocity: f64,
    /// clarabel's iteration limit per window, 1 ..= 1000 (default: 50).
    pub max_solver_iterations: u32,
}

impl Default for MheSettings {
    fn default() -> Self {
        let s = EstimatorSettings::stabilised();
        Self {
            window: 10,
            force_substeps: 4,
            iterations: 1,
            warm_start: true,
            contact_margin: 2e-5,
            sigma_law: 100.0,
            sigma_displacement: s.sigma_displacement,
            sigma_velocity: 1e-3,
            max_solver_iterations: 50,
        }
    }
}

impl MheSettings {
    /// Reads settings from TOML; missing keys take the defaults, unknown
    /// keys are an error.
    ///
    /// # Errors
    /// [`EkfError::Toml`] for a malformed file or an unknown key.
    pub fn from_toml_str(text: &str) -> Result<Self, EkfError> {
        toml::from_str(text).map_err(|e| EkfError::Toml(e.to_string()))
    }

    /// The settings as TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("settings serialise")
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`EkfError::BadSetting`] naming the field (`mhe.<field>`), the value
    /// and the allowed range.
    pub fn validate(&self) -> Result<(), EkfError> {
        let bad = |name: &str, value: String, reason: &'static str| EkfError::BadSetting {
            name: format!("mhe.{name}"),
            value,
            reason,
        };
        if !(1..=200).contains(&self.window) {
            return Err(bad("window", self.window.to_string(), "an integer in 1 ..= 200"));
        }
        if !(1..=20).contains(&self.force_substeps) {
            return Err(bad(
                "force_substeps",
                self.force_substeps.to_string(),
                "an integer in 1 ..= 20",
            ));
        }
        if !(1..=10).contains(&self.iterations) {
            return Err(bad("iterations", self.iterations.to_string(), "an integer in 1 ..= 10"));
        }
        if !(self.contact_margin.is_finite() && self.contact_margin >= 0.0) {
            return Err(bad(
                "contact_margin",
                self.contact_margin.to_string(),
                "a finite length >= 0 (m)",
            ));
        }
        if self.sigma_law.is_nan() || self.sigma_law <= 0.0 {
            return Err(bad(
                "sigma_law",
                self.sigma_law.to_string(),
                "a force > 0 (N), or inf to drop the contact-law residual",
            ));
        }
        for (name, v) in [
            ("sigma_displacement", self.sigma_displacement),
            ("sigma_velocity", self.sigma_velocity),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, v.to_string(), "a finite number > 0"));
            }
        }
        if !(1..=1000).contains(&self.max_solver_iterations) {
            return Err(bad(
                "max_solver_iterations",
                self.max_solver_iterations.to_string(),
                "an integer in 1 ..= 1000",
            ));
        }
        Ok(())
    }
}

/// Work counters of a [`MovingHorizonEstimator`], asserted exactly by the
/// tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MheStats {
    /// Windows solved or attempted (one per sample with a measurement).
    pub windows: u64,
    /// Windows whose result is the estimate.
    pub solved: u64,
    /// Windows that fell back to the EKF's estimate (clarabel status other
    /// than `Solved`, or `Σ` not positive definite).
    pub fallbacks: u64,
    /// clarabel solves (windows × iterations with at least one free force).
    pub qp_solves: u64,
    /// clarabel solvers built (the number of free forces changed).
    pub rebuilds: u64,
    /// clarabel solves on a kept solver after `update_P` / `update_q`.
    pub data_updates: u64,
    /// Interior-point iterations over all solves.
    pub solver_iterations: u64,
    /// Windows without any free force (no QP).
    pub contact_free: u64,
}

/// One sample of the window.
#[derive(Debug, Clone)]
struct Sample {
    /// EKF estimate at this sample (augmented state).
    x_ekf: DVector<f64>,
    /// Mechanical block of the EKF covariance.
    p_eta: DMatrix<f64>,
    /// Measurement at this sample (`None` before the first or when skipped).
    z: Option<Vec<f64>>,
    /// Known-input responses over the `S` sub-samples of the sample that
    /// starts here (set when the next sample arrives).
    b: Vec<DVector<f64>>,
    /// Posterior positions `(y, x)` of each plane at the sub-samples of
    /// this sample, from the last window that held it (the warm start).
    warm: Option<Vec<Vec<[f64; 2]>>>,
}

/// The window on the force grid, `j = a S + s`.
#[derive(Debug, Clone)]
struct Grid {
    /// Known-input response over each sub-sample (`J` of them).
    b: Vec<DVector<f64>>,
    /// Measurements at the sample points (`J + 1` entries).
    z: Vec<Option<Vec<f64>>>,
    /// First linearisation: contact-node positions per point and plane.
    pos: Vec<Vec<[f64; 2]>>,
    /// Contact-node velocities (EKF, interpolated), for the slip sign.
    vel: Vec<Vec<[f64; 2]>>,
}

/// The linearisation of one plane at one sample.
#[derive(Debug, Clone, Copy)]
struct Lin {
    free: bool,
    in_contact: bool,
    /// n̄ = p̄ / |p̄|.
    normal: [f64; 2],
    /// Force per unit normal force, (y, x).
    dir: [f64; 2],
}

/// What a window gave.
#[derive(Debug, Clone)]
struct WindowResult {
    eta: DVector<f64>,
    /// Normal force of each plane at the newest sample.
    normal: Vec<f64>,
    /// Direction of each plane's force at the newest sample.
    dir: Vec<[f64; 2]>,
    /// Posterior positions (y, x) per sample and plane.
    positions: Vec<Vec<[f64; 2]>>,
}

/// The moving-horizon contact-force estimator; see the module docs.
/// Same outward interface as [`ContactForceEstimator`]: `step(z)`,
/// `predict()`, `time()`, `channels()`, `contact_estimates()`.
pub struct MovingHorizonEstimator {
    ekf: ContactForceEstimator<StructuredFaer>,
    process: RotorProcess,
    settings: MheSettings,
    planes: Vec<ContactPlane>,
    n: usize,
    m: usize,
    /// Rows of Ξ: sensor indices, then (y, x) of each plane's node.
    xi_rows: Vec<usize>,
    a: DMatrix<f64>,
    ga: DMatrix<f64>,
    gb: DMatrix<f64>,
    /// Ξ A^i, i = 0 ..= N.
    xi_pow: Vec<DMatrix<f64>>,
    /// Ξ A^i G_a, Ξ A^i G_b.
    xga: Vec<DMatrix<f64>>,
    xgb: Vec<DMatrix<f64>>,
    /// Π_b, b = 0 ..= N.
    pi: Vec<DMatrix<f64>>,
    /// W[i][b] = Ξ A^i Π_b Ξᵀ.
    w: Vec<Vec<DMatrix<f64>>>,
    sigma_r2: f64,
    history: VecDeque<Sample>,
    solver: Option<(usize, DefaultSolver<f64>)>,
    result: Option<WindowResult>,
    stats: MheStats,
    zero_aug: DVector<f64>,
}

impl std::fmt::Debug for MovingHorizonEstimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MovingHorizonEstimator")
            .field("settings", &self.settings)
            .field("planes", &self.planes)
            .field("window_samples", &self.history.len())
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// Force unit of the QP variables (N): keeps clarabel's data near 1.
const FORCE_SCALE: f64 = 1e3;

impl MovingHorizonEstimator {
    /// Builds the estimator for `rotor` with the arrival-cost EKF's
    /// `settings` and the window's `mhe` settings.
    ///
    /// # Errors
    /// As [`ContactForceEstimator::new`]; [`EkfError::BadSetting`] for
    /// invalid `mhe` settings.
    pub fn new(rotor: &Rotor, settings: EstimatorSettings, mhe: MheSettings) -> Result<Self, EkfError> {
        mhe.validate()?;
        if settings.coordinates != crate::Coordinates::Physical {
            // The window reads the arrival EKF's state and covariance as the
            // physical ζ = [η; k_s; μ].
            return Err(EkfError::BadSetting {
                name: "coordinates".into(),
                value: format!("{:?}", settings.coordinates).to_lowercase(),
                reason: "\"physical\" for the moving-horizon estimator (its window is written on the physical state)",
            });
        }
        let ekf = ContactForceEstimator::new(rotor, settings.clone(), StructuredFaer::default())?;
        let s_sub = mhe.force_substeps;
        // Known inputs on the force grid: the EKF's process model with
        // sample time t_s / S (its own sub-steps divided accordingly).
        let sub_settings = EstimatorSettings {
            sample_time: settings.sample_time / s_sub as f64,
            substeps: (settings.substeps / s_sub).max(1),
            ..settings.clone()
        };
        let process = RotorProcess::new(rotor, &sub_settings)?;
        let planes = process.planes().to_vec();
        let n = process.n_mechanical();
        let n_dof = n / 2;
        let mut xi_rows: Vec<usize> = Vec::new();
        for &node in &settings.sensor_nodes {
            xi_rows.extend([dof_y(node), dof_x(node)]);
        }
        let m = xi_rows.len();
        for plane in &planes {
            xi_rows.extend([dof_y(plane.node), dof_x(plane.node)]);
        }
        let r_o = xi_rows.len();
        let ts = sub_settings.sample_time;
        let (a, gammas) = discretize_polynomial(rotor.state_matrix(), rotor.input_matrix(), ts, 1)?;
        let layout = rotor.input_layout();
        let p = planes.len();
        let mut ga = DMatrix::zeros(n, 2 * p);
        let mut gb = DMatrix::zeros(n, 2 * p);
        for (q, cols) in layout.contacts.iter().enumerate() {
            for c in 0..2 {
                let col = cols.start + c;
                for i in 0..n {
                    ga[(i, 2 * q + c)] = gammas[0][(i, col)] - gammas[1][(i, col)] / ts;
                    gb[(i, 2 * q + c)] = gammas[1][(i, col)] / ts;
                }
            }
        }
        let big_n = mhe.window * s_sub;
        let xi0 = DMatrix::from_fn(r_o, n, |r, c| if xi_rows[r] == c { 1.0 } else { 0.0 });
        let mut xi_pow = vec![xi0.clone()];
        for i in 1..=big_n {
            let next = &xi_pow[i - 1] * &a;
            xi_pow.push(next);
        }
        let xga: Vec<DMatrix<f64>> = xi_pow.iter().map(|x| x * &ga).collect();
        let xgb: Vec<DMatrix<f64>> = xi_pow.iter().map(|x| x * &gb).collect();
        let mut qd = DVector::zeros(n);
        for i in 0..n_dof {
            // Per sub-sample: S of them add up to the per-sample variance.
            qd[i] = mhe.sigma_displacement.powi(2) / s_sub as f64;
            qd[n_dof + i] = mhe.sigma_velocity.powi(2) / s_sub as f64;
        }
        let q = DMatrix::from_diagonal(&qd);
        let mut pi = vec![DMatrix::zeros(n, n)];
        for b in 1..=big_n {
            let mut next = &a * &pi[b - 1] * a.transpose() + &q;
            let t = next.transpose();
            next = (next + t) * 0.5;
            pi.push(next);
        }
        let w = (0..=big_n)
            .map(|i| {
                (0..=big_n)
                    .map(|b| {
                        // Ξ A^i Π_b Ξᵀ: Π_b Ξᵀ selects columns of Π_b.
                        let pxt = DMatrix::from_fn(n, r_o, |r, c| pi[b][(r, xi_rows[c])]);
                        &xi_pow[i] * pxt
                    })
                    .collect()
            })
            .collect();
        let n_aug = ekf.filter().state().len();
        Ok(Self {
            sigma_r2: settings.sigma_r.powi(2),
            history: VecDeque::new(),
            ekf,
            process,
            settings: mhe,
            planes,
            n,
            m,
            xi_rows,
            a,
            ga,
            gb,
            xi_pow,
            xga,
            xgb,
            pi,
            w,
            solver: None,
            result: None,
            stats: MheStats::default(),
            zero_aug: DVector::zeros(n_aug),
        })
    }

    /// The window settings.
    pub fn mhe_settings(&self) -> &MheSettings {
        &self.settings
    }

    /// The arrival-cost EKF's settings.
    pub fn settings(&self) -> &EstimatorSettings {
        self.ekf.settings()
    }

    /// Counters.
    pub fn stats(&self) -> MheStats {
        self.stats
    }

    /// The arrival-cost EKF (its estimate is the fallback).
    pub fn ekf(&self) -> &ContactForceEstimator<StructuredFaer> {
        &self.ekf
    }

    /// Names of the measurement channels, e.g. `["y2", "x2", "y8", "x8"]`.
    pub fn channels(&self) -> &[String] {
        self.ekf.channels()
    }

    /// Time of the current estimate, `k t_s`.
    pub fn time(&self) -> f64 {
        self.ekf.time()
    }

    /// Known-input responses over the `S` sub-samples of the sample
    /// starting at the EKF's current step: the process model (on the
    /// sub-sample grid) from `η = 0` with `k_s = 0`, so without contact
    /// force.
    fn known_input(&mut self) -> Vec<DVector<f64>> {
        let s_sub = self.settings.force_substeps as u64;
        let step = self.ekf.filter().step_index();
        let mut next = DVector::zeros(self.zero_aug.len());
        (0..s_sub)
            .map(|s| {
                self.process.propagate(step * s_sub + s, &self.zero_aug, &mut next);
                next.rows(0, self.n).into_owned()
            })
            .collect()
    }

    fn push_sample(&mut self, z: Option<Vec<f64>>) {
        let x = self.ekf.filter().state().clone();
        let p_eta = self
            .ekf
            .filter()
            .covariance()
            .view((0, 0), (self.n, self.n))
            .into_owned();
        self.history.push_back(Sample {
            x_ekf: x,
            p_eta,
            z,
            b: Vec::new(),
            warm: None,
        });
        while self.history.len() > self.settings.window + 1 {
            self.history.pop_front();
        }
    }

    /// One sample: the EKF steps (predict + update with `z`), then the
    /// window ending at the new sample is solved. A failed window falls
    /// back to the EKF's estimate (counted); the status is the EKF's.
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`] if `z` has the wrong length.
    pub fn step(&mut self, z: &[f64]) -> Result<StepStatus, EkfError> {
        if self.history.is_empty() {
            self.push_sample(None);
        }
        let b = self.known_input();
        let status = self.ekf.step(z)?;
        if let Some(last) = self.history.back_mut() {
            last.b = b;
        }
        match &status {
            StepStatus::Updated { .. } => {
                self.push_sample(Some(z.to_vec()));
                self.stats.windows += 1;
                match self.solve() {
                    Some(r) => {
                        self.stats.solved += 1;
                        self.result = Some(r);
                    }
                    None => {
                        self.stats.fallbacks += 1;
                        self.result = None;
                    }
                }
            }
            StepStatus::Diverged(_) => {
                self.history.clear();
                self.result = None;
            }
            // No measurement went in (skipped, rejected by an outlier gate,
            // or a prediction): no window, the estimate is the EKF's.
            _ => {
                self.push_sample(None);
                self.result = None;
            }
        }
        Ok(status)
    }

    /// Prediction only (a missing sample): the EKF predicts; the estimate
    /// is the EKF's until the next window.
    ///
    /// # Errors
    /// As [`ContactForceEstimator::predict`].
    pub fn predict(&mut self) -> Result<StepStatus, EkfError> {
        if self.history.is_empty() {
            self.push_sample(None);
        }
        let b = self.known_input();
        let status = self.ekf.predict()?;
        if let Some(last) = self.history.back_mut() {
            last.b = b;
        }
        self.push_sample(None);
        self.result = None;
        Ok(status)
    }

    /// Whether the current estimate is the window's (`false`: the EKF's,
    /// after a fallback, a skipped measurement or before the first window).
    pub fn window_estimate(&self) -> bool {
        self.result.is_some()
    }

    /// The window's posterior of the mechanical state at the newest sample,
    /// if the current estimate is the window's.
    pub fn window_state(&self) -> Option<&DVector<f64>> {
        self.result.as_ref().map(|r| &r.eta)
    }

    /// Estimates at every contact plane: the newest sample's force
    /// variables and posterior displacement, with the EKF's `k̂_s`, `μ̂`; the
    /// EKF's own estimates after a fallback.
    pub fn contact_estimates(&self) -> Vec<ContactEstimate> {
        let mut est = self.ekf.contact_estimates();
        if let Some(r) = &self.result {
            for (q, e) in est.iter_mut().enumerate() {
                let node = self.planes[q].node;
                let (y, x) = (r.eta[dof_y(node)], r.eta[dof_x(node)]);
                e.radial = y.hypot(x);
                e.in_contact = r.normal[q] > 0.0;
                e.fy = r.normal[q] * r.dir[q][0];
                e.fx = r.normal[q] * r.dir[q][1];
            }
        }
        est
    }

    /// The window on the force grid (`S` sub-samples per sample, `j = a S +
    /// s`): known inputs, measurements and the first linearisation (the warm
    /// start where the previous window held the point, else the EKF's
    /// estimates, linearly interpolated between samples).
    fn flatten(&self) -> Grid {
        let s_sub = self.settings.force_substeps;
        let nw = self.history.len() - 1;
        let n_dof = self.n / 2;
        let mut b = Vec::with_capacity(nw * s_sub);
        let mut z = vec![None; nw * s_sub + 1];
        let mut pos = Vec::with_capacity(nw * s_sub + 1);
        let mut vel = Vec::with_capacity(nw * s_sub + 1);
        let node_pv = |x: &DVector<f64>, node: usize| {
            (
                [x[dof_y(node)], x[dof_x(node)]],
                [x[n_dof + dof_y(node)], x[n_dof + dof_x(node)]],
            )
        };
        for (a, smp) in self.history.iter().enumerate() {
            if a >= 1 {
                z[a * s_sub].clone_from(&smp.z);
            }
            let subs = if a < nw { s_sub } else { 1 };
            for s in 0..subs {
                if a < nw {
                    b.push(smp.b[s].clone());
                }
                let w = s as f64 / s_sub as f64;
                let mut pj = Vec::with_capacity(self.planes.len());
                let mut vj = Vec::with_capacity(self.planes.len());
                for (q, plane) in self.planes.iter().enumerate() {
                    let (p0, v0) = node_pv(&smp.x_ekf, plane.node);
                    let (p1, v1) = if a < nw {
                        node_pv(&self.history[a + 1].x_ekf, plane.node)
                    } else {
                        (p0, v0)
                    };
                    let ekf_p = [p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1])];
                    let warm = match (&smp.warm, self.settings.warm_start) {
                        (Some(wv), true) => wv.get(s).map(|v| v[q]),
                        _ => None,
                    };
                    pj.push(warm.unwrap_or(ekf_p));
                    vj.push([v0[0] + w * (v1[0] - v0[0]), v0[1] + w * (v1[1] - v0[1])]);
                }
                pos.push(pj);
                vel.push(vj);
            }
        }
        Grid { b, z, pos, vel }
    }

    /// Linearisation of every grid point and plane at positions `pos`.
    fn linearise(&self, grid: &Grid, pos: &[Vec<[f64; 2]>]) -> Vec<Vec<Lin>> {
        let newest = self.history.back().expect("a window has samples");
        let s_sub = self.settings.force_substeps;
        let k0 = self.ekf.filter().step_index() as usize + 1 - self.history.len();
        let h = self.process.sample_time();
        pos.iter()
            .enumerate()
            .map(|(j, pj)| {
                let omega = self.process.omega((k0 * s_sub + j) as f64 * h);
                self.planes
                    .iter()
                    .enumerate()
                    .map(|(q, plane)| {
                        let p = pj[q];
                        let v = grid.vel[j][q];
                        let motion = rotor_model::contact::NodeMotion {
                            y: p[0],
                            x: p[1],
                            vy: v[0],
                            vx: v[1],
                        };
                        let mu = newest.x_ekf[self.n + 2 * q + 1].max(0.0);
                        let g = contact_force(plane, motion, omega, 1.0, mu).gamma;
                        let d = p[0].hypot(p[1]);
                        let normal = if d > 0.0 { [p[0] / d, p[1] / d] } else { [1.0, 0.0] };
                        Lin {
                            free: d > 0.0 && d >= plane.clearance - self.settings.contact_margin,
                            in_contact: d >= plane.clearance,
                            normal,
                            dir: [-normal[0] - g * mu * normal[1], -normal[1] + g * mu * normal[0]],
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// Solves the window (with `iterations` linearisations); `None` on a
    /// solver failure.
    fn solve(&mut self) -> Option<WindowResult> {
        let grid = self.flatten();
        let mut pos = grid.pos.clone();
        let mut result = None;
        for _ in 0..self.settings.iterations {
            let lin = self.linearise(&grid, &pos);
            let r = self.solve_linearised(&grid, &lin)?;
            pos.clone_from(&r.positions);
            result = Some(r);
        }
        let result = result?;
        // Warm start of the next window: the posterior on the force grid.
        let s_sub = self.settings.force_substeps;
        for (a, smp) in self.history.iter_mut().enumerate() {
            let from = a * s_sub;
            let to = (from + s_sub).min(result.positions.len());
            smp.warm = Some(result.positions[from..to].to_vec());
        }
        Some(result)
    }

    fn solve_linearised(&mut self, grid: &Grid, lin: &[Vec<Lin>]) -> Option<WindowResult> {
        let n = self.n;
        let r_o = self.xi_rows.len();
        let p = self.planes.len();
        let nj = grid.pos.len() - 1;
        let newest_x = self.history.back().expect("samples").x_ekf.clone();
        let first_x = self.history.front().expect("samples").x_ekf.rows(0, n).into_owned();
        let p0 = self.history.front().expect("samples").p_eta.clone();

        // Free forces: (grid point, plane).
        let free: Vec<(usize, usize)> = (0..=nj)
            .flat_map(|j| (0..p).filter(move |&q| lin[j][q].free).map(move |q| (j, q)))
            .collect();
        let nf = free.len();

        // Residual rows: grid point, output coefficients (≤ 2 entries of
        // o_j), force variable with coefficient 1 (law rows), target,
        // variance.
        struct Row {
            j: usize,
            coef: [(usize, f64); 2],
            force: Option<usize>,
            target: f64,
            var: f64,
        }
        let mut rows: Vec<Row> = Vec::new();
        for (j, zj) in grid.z.iter().enumerate() {
            if let Some(z) = zj {
                for (c, &zc) in z.iter().enumerate() {
                    rows.push(Row {
                        j,
                        coef: [(c, 1.0), (c, 0.0)],
                        force: None,
                        target: zc,
                        var: self.sigma_r2,
                    });
                }
            }
        }
        if self.settings.sigma_law.is_finite() {
            let var = self.settings.sigma_law.powi(2);
            for (f, &(j, q)) in free.iter().enumerate() {
                let l = &lin[j][q];
                let kbar = newest_x[n + 2 * q].max(0.0) * STIFFNESS_SCALE;
                let (ry, rx) = (self.m + 2 * q, self.m + 2 * q + 1);
                // In contact: F_N − k̄ n̄ᵀ p = −k̄ r0; else F_N = 0.
                let (cy, cx, target) = if l.in_contact {
                    (
                        -kbar * l.normal[0],
                        -kbar * l.normal[1],
                        -kbar * self.planes[q].clearance,
                    )
                } else {
                    (0.0, 0.0, 0.0)
                };
                rows.push(Row {
                    j,
                    coef: [(ry, cy), (rx, cx)],
                    force: Some(f),
                    target,
                    var,
                });
            }
        }
        let mrows = rows.len();
        if mrows == 0 {
            return None;
        }

        // Nominal trajectory (no force, no noise) on the grid.
        let mut eta_bar = Vec::with_capacity(nj + 1);
        eta_bar.push(first_x);
        for j in 0..nj {
            let next = &self.a * &eta_bar[j] + &grid.b[j];
            eta_bar.push(next);
        }
        let xi_rows = self.xi_rows.clone();
        let out = |v: &DVector<f64>, r: usize| v[xi_rows[r]];

        // Ψ0 (M × n), residuals, Ψ_f (M × nf).
        let mut psi0 = DMatrix::zeros(mrows, n);
        let mut resid = DVector::zeros(mrows);
        let mut psi_f = DMatrix::zeros(mrows, nf);
        for (i, row) in rows.iter().enumerate() {
            let mut ybar = 0.0;
            for &(r, c) in &row.coef {
                if c != 0.0 {
                    ybar += c * out(&eta_bar[row.j], r);
                    let src = &self.xi_pow[row.j];
                    for col in 0..n {
                        psi0[(i, col)] += c * src[(r, col)];
                    }
                }
            }
            resid[i] = row.target - ybar;
            for (f, &(s, q)) in free.iter().enumerate() {
                let d = lin[s][q].dir;
                let mut v = 0.0;
                for &(r, c) in &row.coef {
                    if c == 0.0 {
                        continue;
                    }
                    if s < row.j {
                        let g = &self.xga[row.j - 1 - s];
                        v += c * (g[(r, 2 * q)] * d[0] + g[(r, 2 * q + 1)] * d[1]);
                    }
                    if s >= 1 && s <= row.j {
                        let g = &self.xgb[row.j - s];
                        v += c * (g[(r, 2 * q)] * d[0] + g[(r, 2 * q + 1)] * d[1]);
                    }
                }
                if row.force == Some(f) {
                    v += 1.0;
                }
                psi_f[(i, f)] = v;
            }
        }

        // Σ = Ψ0 P0 Ψ0ᵀ + Σ_w + diag(var).
        let psi0_p0 = &psi0 * &p0;
        let mut sigma = &psi0_p0 * psi0.transpose();
        for i in 0..mrows {
            for k in 0..=i {
                let (ri, rk) = (&rows[i], &rows[k]);
                let (hi, lo) = if ri.j >= rk.j { (ri, rk) } else { (rk, ri) };
                let blk = &self.w[hi.j - lo.j][lo.j];
                let mut v = 0.0;
                for &(r1, c1) in &hi.coef {
                    for &(r2, c2) in &lo.coef {
                        if c1 != 0.0 && c2 != 0.0 {
                            v += c1 * c2 * blk[(r1, r2)];
                        }
                    }
                }
                sigma[(i, k)] += v;
                if i != k {
                    sigma[(k, i)] += v;
                }
            }
            sigma[(i, i)] += rows[i].var;
        }
        let sigma = (&sigma + sigma.transpose()) * 0.5;
        let chol = sigma.cholesky()?;
        let l = chol.l();

        // Whitened data; the force QP.
        let mut y_t = resid.clone();
        l.solve_lower_triangular_mut(&mut y_t);
        let mut psi_t = psi_f.clone();
        l.solve_lower_triangular_mut(&mut psi_t);
        let forces = if nf > 0 {
            let h = psi_t.transpose() * &psi_t * (FORCE_SCALE * FORCE_SCALE);
            let g = -(psi_t.transpose() * &y_t) * FORCE_SCALE;
            let phi = self.solve_qp(&h, &g)?;
            // Interior-point solutions sit up to the tolerance below 0.
            DVector::from_iterator(nf, phi.iter().map(|v| (v * FORCE_SCALE).max(0.0)))
        } else {
            self.stats.contact_free += 1;
            DVector::zeros(0)
        };

        // α = Σ⁻¹ (resid − Ψ_f F); β_j per grid point (r_o).
        let e = if nf > 0 {
            &resid - &psi_f * &forces
        } else {
            resid.clone()
        };
        let alpha = chol.solve(&e);
        let mut beta = vec![DVector::<f64>::zeros(r_o); nj + 1];
        for (i, row) in rows.iter().enumerate() {
            for &(r, c) in &row.coef {
                beta[row.j][r] += c * alpha[i];
            }
        }
        // Forces on the grid (2p each).
        let mut fvec = vec![DVector::<f64>::zeros(2 * p); nj + 1];
        for (f, &(j, q)) in free.iter().enumerate() {
            fvec[j][2 * q] += forces[f] * lin[j][q].dir[0];
            fvec[j][2 * q + 1] += forces[f] * lin[j][q].dir[1];
        }
        // η with the forces and without the corrections, at every point.
        let mut eta_f = Vec::with_capacity(nj + 1);
        eta_f.push(eta_bar[0].clone());
        for j in 0..nj {
            let mut next = &self.a * &eta_f[j] + &grid.b[j];
            next.gemv(1.0, &self.ga, &fvec[j], 1.0);
            next.gemv(1.0, &self.gb, &fvec[j + 1], 1.0);
            eta_f.push(next);
        }
        // Arrival correction P0 v, v = Σ_j (Ξ A^j)ᵀ β_j.
        let mut v = DVector::zeros(n);
        for (j, beta_j) in beta.iter().enumerate() {
            v.gemv_tr(1.0, &self.xi_pow[j], beta_j, 1.0);
        }
        let p0v = &p0 * &v;
        // Noise correction at the newest point: Σ_j A^{J−j} Π_j Ξᵀ β_j (Horner).
        let mut acc = DVector::zeros(n);
        let mut xt_beta = DVector::zeros(n);
        for (j, beta_j) in beta.iter().enumerate() {
            xt_beta.fill(0.0);
            for (r, &idx) in self.xi_rows.iter().enumerate() {
                xt_beta[idx] += beta_j[r];
            }
            let mut next = &self.a * &acc;
            next.gemv(1.0, &self.pi[j], &xt_beta, 1.0);
            acc = next;
        }
        let mut arr = p0v.clone();
        for _ in 0..nj {
            arr = &self.a * &arr;
        }
        let eta = &eta_f[nj] + arr + acc;

        // Posterior contact-node positions at every grid point (the warm
        // start and the next linearisation).
        let mut positions = Vec::with_capacity(nj + 1);
        for (j, eta_fj) in eta_f.iter().enumerate() {
            let arr_j = &self.xi_pow[j] * &p0v;
            let mut o = DVector::from_fn(r_o, |r, _| out(eta_fj, r) + arr_j[r]);
            for (b, beta_b) in beta.iter().enumerate() {
                if j >= b {
                    o.gemv(1.0, &self.w[j - b][b], beta_b, 1.0);
                } else {
                    o.gemv_tr(1.0, &self.w[b - j][j], beta_b, 1.0);
                }
            }
            positions.push(
                (0..p)
                    .map(|q| [o[self.m + 2 * q], o[self.m + 2 * q + 1]])
                    .collect::<Vec<_>>(),
            );
        }
        let mut normal = vec![0.0; p];
        for (f, &(j, q)) in free.iter().enumerate() {
            if j == nj {
                normal[q] = forces[f];
            }
        }
        let dir = (0..p).map(|q| lin[nj][q].dir).collect();
        if eta.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(WindowResult {
            eta,
            normal,
            dir,
            positions,
        })
    }

    /// `min ½ φᵀ H φ + gᵀ φ  s.t. φ ≥ 0` with clarabel, reusing the solver
    /// while the size is unchanged; `None` unless `Solved`.
    fn solve_qp(&mut self, h: &DMatrix<f64>, g: &DVector<f64>) -> Option<Vec<f64>> {
        let nf = g.len();
        self.stats.qp_solves += 1;
        // Dense upper triangle, column by column, zeros kept.
        let mut values = Vec::with_capacity(nf * (nf + 1) / 2);
        for j in 0..nf {
            for i in 0..=j {
                values.push(0.5 * (h[(i, j)] + h[(j, i)]));
            }
        }
        let q: Vec<f64> = g.iter().copied().collect();
        let reuse = matches!(&self.solver, Some((size, _)) if *size == nf);
        if reuse {
            let (_, solver) = self.solver.as_mut().expect("checked");
            if solver.update_P(&values).is_err() || solver.update_q(&q).is_err() {
                self.solver = None;
            } else {
                self.stats.data_updates += 1;
            }
        }
        if self.solver.is_none() || !reuse {
            let mut colptr = vec![0];
            let mut rowval = Vec::with_capacity(values.len());
            for j in 0..nf {
                rowval.extend(0..=j);
                colptr.push(rowval.len());
            }
            let p_csc = CscMatrix::new(nf, nf, colptr, rowval, values);
            let a_csc = CscMatrix::new(nf, nf, (0..=nf).collect(), (0..nf).collect(), vec![-1.0; nf]);
            let b = vec![0.0; nf];
            let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(nf)];
            let settings = DefaultSettings::<f64> {
                verbose: false,
                presolve_enable: false,
                input_sparse_dropzeros: false,
                max_iter: self.settings.max_solver_iterations,
                ..DefaultSettings::default()
            };
            let solver = DefaultSolver::new(&p_csc, &q, &a_csc, &b, &cones, settings).ok()?;
            self.stats.rebuilds += 1;
            self.solver = Some((nf, solver));
        }
        let (_, solver) = self.solver.as_mut().expect("built");
        solver.solve();
        self.stats.solver_iterations += u64::from(solver.solution.iterations);
        if solver.solution.status != SolverStatus::Solved {
            return None;
        }
        Some(solver.solution.x.clone())
    }
}
