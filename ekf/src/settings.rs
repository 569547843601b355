//! Settings of the contact-force estimator and its two named
//! configurations, `paper` and `stabilised` (see the crate docs for the
//! reasoning behind every value).

use serde::{Deserialize, Serialize};

use crate::EkfError;

/// How the known input (the unbalance force, eq. 3) is treated over a
/// sub-step of the process model. Gravity is constant, so exact either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputHold {
    /// `u_k` held over the (sub-)step: eq. (17) literally.
    Zoh,
    /// The unbalance force replaced by its cubic Hermite interpolant over
    /// the sub-step (exact values and rates at both ends), integrated exactly
    /// through the block exponential. The known input then costs no model
    /// error; it is the treatment of the truth integrator too (the input is
    /// known, so this is not an inverse crime).
    CubicHermite,
}

/// The coordinates the filter runs in ([`EstimatorSettings::coordinates`]).
/// Both give the same estimate up to rounding (`ekf/tests/modal_equivalence.rs`);
/// the outputs ([`crate::ContactForceEstimator::state`], the contact
/// estimates) are physical either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Coordinates {
    /// `ζ = [η; k_s; μ]`: the paper's state (eq. 18).
    Physical,
    /// `ζ_m = [z; k_s; μ]` with `η = T z` and `T` the real block
    /// diagonalisation of `A` (`rotor_model::block_diagonalize`, or with a
    /// looser bound on its blocks' projector norms where that leaves fewer
    /// dense blocks at a cond(T) at most twice as large: on the paper
    /// rotor only 1 × 1 and 2 × 2 blocks, cond(T) 226 against 137): the
    /// transition is block diagonal and the contact a rank-2 correction per
    /// plane, so the predict needs no `n × n` product
    /// ([`crate::ModalBackend`]). `H` becomes `m` dense rows of `T`.
    Modal,
}

/// How [`EstimatorSettings::clamp_parameters`]'s bounds on k_s and μ are
/// enforced after each update (see `constrained.rs` for the algebra).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundEnforcement {
    /// Each entry clamped to its interval; `P` unchanged.
    Clamp,
    /// P-metric projection `min (z − x̂)ᵀ P⁻¹ (z − x̂)` (clarabel, reduced to
    /// the bounded entries); `P` unchanged.
    Project,
    /// The projection, and `P` conditioned on the active bounds.
    ProjectCovariance,
}

/// Settings of [`crate::ContactForceEstimator`]. `Default` is
/// [`EstimatorSettings::stabilised`]; [`EstimatorSettings::paper`] is the
/// configuration of the paper's Section 4.
///
/// Units: σ's of the process noise are per sample (the noise `q_k` of
/// eq. 18 is added once per `sample_time`). The first `n_dof` mechanical
/// states are displacements (m) and rotations (rad), the next `n_dof` their
/// rates (m/s, rad/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSettings {
    /// Sampling time `t_s` in s, > 0 (Section 4: 1 ms) (default: 1e-3).
    pub sample_time: f64,
    /// Sub-steps of the process model per sample, 1 ..= 10000 (paper: 1,
    /// eq. 17) (default: 20, i.e. 50 µs; chosen here, see the crate docs).
    pub substeps: usize,
    /// Treatment of the unbalance input (paper: ZOH) (default: cubic
    /// Hermite).
    pub input_hold: InputHold,
    /// Measured nodes, 1-based; each gives its y and x displacement
    /// (Section 3, eq. 32: nodes 2 and 8) (default: [2, 8]).
    pub sensor_nodes: Vec<usize>,
    /// Measurement noise σ_r in m, > 0 (eq. 33; Section 4: 1e-3 mm)
    /// (default: 1e-6).
    pub sigma_r: f64,
    /// Process noise σ of the displacement and rotation states, > 0
    /// (m or rad per sample) (the paper's σ_η, not given; see the crate docs)
    /// (default: 1e-6).
    pub sigma_displacement: f64,
    /// Process noise σ of the velocity states, > 0 (m/s or rad/s per sample)
    /// (the paper's σ_η, not given; see the crate docs) (default: 3e-3).
    pub sigma_velocity: f64,
    /// Process noise σ_ks of each plane's stiffness factor k_s, > 0, per
    /// sample (Section 4: 100) (default: 1e-3).
    pub sigma_ks: f64,
    /// Process noise σ_μ of each plane's friction coefficient μ, > 0, per
    /// sample (Section 4: 100) (default: 1e-3).
    pub sigma_mu: f64,
    /// Initial variance of the displacement and rotation states, >= 0
    /// (Section 4: P0 = 1e-4 I) (default: 1e-8).
    pub p0_displacement: f64,
    /// Initial variance of the velocity states, >= 0 (Section 4: 1e-4)
    /// (default: 1e-6).
    pub p0_velocity: f64,
    /// Initial variance of each k_s, >= 0 (Section 4: 1e-4) (default: 1).
    pub p0_ks: f64,
    /// Initial variance of each μ, >= 0 (Section 4: 1e-4) (default: 0.25).
    pub p0_mu: f64,
    /// Initial estimate of each k_s, finite (Section 4: ζ̂₀ = 0)
    /// (default: 0).
    pub initial_ks: f64,
    /// Initial estimate of each μ, finite (Section 4: ζ̂₀ = 0) (default: 0).
    pub initial_mu: f64,
    /// Clamp each estimate to `0 <= k_s <= ks_max` and `0 <= μ <= mu_max`
    /// after every update (not in the paper) (default: true).
    pub clamp_parameters: bool,
    /// Upper bound of k_s when clamping, > 0 (chosen here) (default: 100).
    pub ks_max: f64,
    /// Upper bound of μ when clamping, > 0 (chosen here) (default: 2).
    pub mu_max: f64,
    /// How the bounds are enforced when `clamp_parameters` is set (chosen
    /// here, issue 7) (default: clamp).
    pub bound_enforcement: BoundEnforcement,
    /// False-alarm probability per sample of the NIS outlier gate, in
    /// `[0, 0.5)`; 0 turns the gate off (not in the paper; chosen here,
    /// issue 9) (default: 1e-6).
    ///
    /// A measurement whose normalised innovation squared `νᵀ S⁻¹ ν`
    /// exceeds the χ²(m) quantile at `1 − p` ([`Self::nis_gate_threshold`];
    /// m = 2 × the sensor nodes) is not used: the update is skipped, the
    /// prediction stands and the step reports [`crate::StepStatus::Gated`].
    /// For a consistent filter the NIS is χ²(m), so a clean record has one
    /// false alarm in 1/p samples; p = 1e-6 with m = 4 gives 33.4 (one
    /// false alarm in about 17 minutes at 1 kHz). Measured on the paper's
    /// forward-whirl scenario (`ekf/tests/robustness_nis_survey.rs`): the
    /// `stabilised` NIS has mean 1.46 and maximum 8.5 over 5 s, contact
    /// onset included, so a legitimate onset is not gated; a 100 σ outlier
    /// on one channel has NIS ≈ 10⁴. The `paper` configuration's S is
    /// dominated by `H P Hᵀ` (NIS about 1e-6), so its gate never fires.
    pub nis_gate_probability: f64,
    /// After this many measurements in a row not used (rejected by the
    /// gate or not finite), the gate opens and lets every measurement
    /// through until the NIS is consistent again (`ekf::Ekf::set_nis_gate`),
    /// >= 1 (chosen here, issue 9) (default: 50, i.e. 50 ms at 1 ms).
    ///
    /// Measured on the paper's forward whirl
    /// (`ekf/tests/robustness_estimator.rs`): a gate that never opens
    /// locks the filter out after a 100 ms dropout (the prediction drifts
    /// during the gap, every later measurement looks like an outlier;
    /// radial error 89 % 300 ms later); with 20, a sensor stuck for 200 ms
    /// opens the gate and the filter follows the stuck value (radial
    /// error 93 %), with 50 it stays closed (5.6 %). A burst of outliers
    /// longer than this is let in.
    pub nis_gate_max_run: u64,
    /// The coordinates of the filter state: `"physical"` (the paper's
    /// `[η; k_s; μ]`) or `"modal"` (`η = T z`, block-diagonal transition,
    /// for [`crate::ModalBackend`]; issue 8) (default: physical).
    pub coordinates: Coordinates,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self::stabilised()
    }
}

impl EstimatorSettings {
    /// Section 4 of the paper: one exact ZOH step per `t_s` = 1 ms (eq. 17),
    /// σ_ks = σ_μ = 100, P0 = 1e-4 I, ζ̂₀ = 0, no bounds. σ_η, which the
    /// paper does not give, is `PAPER_SIGMA_ETA` for every mechanical state
    /// (see the crate docs for how it was chosen).
    pub fn paper() -> Self {
        Self {
            sample_time: 1e-3,
            substeps: 1,
            input_hold: InputHold::Zoh,
            sensor_nodes: vec![2, 8],
            sigma_r: 1e-6,
            sigma_displacement: PAPER_SIGMA_ETA,
            sigma_velocity: PAPER_SIGMA_ETA,
            sigma_ks: 100.0,
            sigma_mu: 100.0,
            p0_displacement: 1e-4,
            p0_velocity: 1e-4,
            p0_ks: 1e-4,
            p0_mu: 1e-4,
            initial_ks: 0.0,
            initial_mu: 0.0,
            clamp_parameters: false,
            ks_max: 100.0,
            mu_max: 2.0,
            bound_enforcement: BoundEnforcement::Clamp,
            nis_gate_probability: DEFAULT_NIS_GATE_PROBABILITY,
            nis_gate_max_run: DEFAULT_NIS_GATE_MAX_RUN,
            coordinates: Coordinates::Physical,
        }
    }

    /// The project's estimator: 20 sub-steps of 50 µs per sample with the
    /// Jacobian as the product of the sub-step Jacobians, the exact
    /// (Hermite) unbalance input, process noise split into displacement and
    /// velocity parts, small parameter noise and clamped parameters. See the
    /// crate docs for the tuning.
    pub fn stabilised() -> Self {
        Self {
            sample_time: 1e-3,
            substeps: 20,
            input_hold: InputHold::CubicHermite,
            sensor_nodes: vec![2, 8],
            sigma_r: 1e-6,
            sigma_displacement: 1e-6,
            sigma_velocity: 3e-3,
            sigma_ks: 1e-3,
            sigma_mu: 1e-3,
            p0_displacement: 1e-8,
            p0_velocity: 1e-6,
            p0_ks: 1.0,
            p0_mu: 0.25,
            initial_ks: 0.0,
            initial_mu: 0.0,
            clamp_parameters: true,
            ks_max: 100.0,
            mu_max: 2.0,
            bound_enforcement: BoundEnforcement::Clamp,
            nis_gate_probability: DEFAULT_NIS_GATE_PROBABILITY,
            nis_gate_max_run: DEFAULT_NIS_GATE_MAX_RUN,
            coordinates: Coordinates::Physical,
        }
    }

    /// The NIS threshold of the outlier gate: the χ²(m) quantile at
    /// `1 − nis_gate_probability` with `m = 2 × sensor_nodes.len()`, or
    /// `None` if the probability is 0 (gate off). Exact for the even m of
    /// the sensor pairs: the χ²(m) survival function is then
    /// `e^(−x/2) Σ_{k<m/2} (x/2)^k / k!`, inverted by bisection to 1e-12
    /// relative.
    pub fn nis_gate_threshold(&self) -> Option<f64> {
        let p = self.nis_gate_probability;
        (p > 0.0).then(|| chi2_quantile_even(2 * self.sensor_nodes.len(), p))
    }

    /// Reads settings from TOML; missing keys take the values of
    /// [`EstimatorSettings::stabilised`], unknown keys are an error.
    ///
    /// # Errors
    /// [`EkfError::Toml`] for a malformed file; the values are checked by
    /// [`EstimatorSettings::validate`] when an estimator is built.
    pub fn from_toml_str(text: &str) -> Result<Self, EkfError> {
        toml::from_str(text).map_err(|e| EkfError::Toml(e.to_string()))
    }

    /// The settings as TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("settings serialise")
    }

    /// Checks every value; `n_nodes` is the rotor's node count (for the
    /// sensor nodes).
    ///
    /// # Errors
    /// [`EkfError::BadSetting`] naming the field and value, or
    /// [`EkfError::NonPositiveSigma`] for a σ <= 0.
    pub fn validate(&self, n_nodes: usize) -> Result<(), EkfError> {
        let bad = |name: &str, value: String, reason: &'static str| EkfError::BadSetting {
            name: name.to_string(),
            value,
            reason,
        };
        if !(self.sample_time.is_finite() && self.sample_time > 0.0) {
            return Err(bad("sample_time", self.sample_time.to_string(), "a finite number > 0"));
        }
        if !(1..=10_000).contains(&self.substeps) {
            return Err(bad("substeps", self.substeps.to_string(), "an integer in 1 ..= 10000"));
        }
        if self.sensor_nodes.is_empty() {
            return Err(bad("sensor_nodes", "[]".into(), "at least one node"));
        }
        for (i, &node) in self.sensor_nodes.iter().enumerate() {
            if node == 0 || node > n_nodes {
                return Err(EkfError::BadSetting {
                    name: format!("sensor_nodes[{i}]"),
                    value: node.to_string(),
                    reason: "an existing node of the rotor (1-based)",
                });
            }
        }
        for (name, sigma) in [
            ("sigma_r", self.sigma_r),
            ("sigma_displacement", self.sigma_displacement),
            ("sigma_velocity", self.sigma_velocity),
            ("sigma_ks", self.sigma_ks),
            ("sigma_mu", self.sigma_mu),
        ] {
            if !(sigma.is_finite() && sigma > 0.0) {
                return Err(EkfError::NonPositiveSigma {
                    name,
                    index: 0,
                    value: sigma,
                });
            }
        }
        for (name, v) in [
            ("p0_displacement", self.p0_displacement),
            ("p0_velocity", self.p0_velocity),
            ("p0_ks", self.p0_ks),
            ("p0_mu", self.p0_mu),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, v.to_string(), "a finite variance >= 0"));
            }
        }
        for (name, v) in [("initial_ks", self.initial_ks), ("initial_mu", self.initial_mu)] {
            if !v.is_finite() {
                return Err(bad(name, v.to_string(), "a finite number"));
            }
        }
        for (name, v) in [("ks_max", self.ks_max), ("mu_max", self.mu_max)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, v.to_string(), "a finite number > 0"));
            }
        }
        let p = self.nis_gate_probability;
        if !(0.0..0.5).contains(&p) {
            return Err(bad(
                "nis_gate_probability",
                p.to_string(),
                "a probability in [0, 0.5) (0: gate off)",
            ));
        }
        if self.nis_gate_max_run == 0 {
            return Err(bad("nis_gate_max_run", "0".into(), "an integer >= 1"));
        }
        Ok(())
    }
}

/// Default of [`EstimatorSettings::nis_gate_max_run`].
pub(crate) const DEFAULT_NIS_GATE_MAX_RUN: u64 = 50;

/// Default false-alarm probability of the NIS gate (see
/// [`EstimatorSettings::nis_gate_probability`]).
pub(crate) const DEFAULT_NIS_GATE_PROBABILITY: f64 = 1e-6;

/// `x` with `P(χ²(m) > x) = p`, for even `m >= 2` and `0 < p < 0.5`.
fn chi2_quantile_even(m: usize, p: f64) -> f64 {
    debug_assert!(m >= 2 && m.is_multiple_of(2));
    let survival = |x: f64| {
        let y = x / 2.0;
        let (mut term, mut sum) = (1.0, 1.0);
        for k in 1..m / 2 {
            term *= y / k as f64;
            sum += term;
        }
        (-y).exp() * sum
    };
    // The survival function falls from 1 at 0; bracket, then bisect.
    let (mut lo, mut hi) = (0.0, m as f64);
    while survival(hi) > p {
        lo = hi;
        hi *= 2.0;
    }
    while hi - lo > 1e-12 * hi {
        let mid = 0.5 * (lo + hi);
        if survival(mid) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The paper's σ_η as chosen here for [`EstimatorSettings::paper`]: the
/// paper gives no value (see the crate docs for the sweep behind it).
pub const PAPER_SIGMA_ETA: f64 = 0.1;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_configurations_validate() {
        assert_eq!(EstimatorSettings::paper().validate(9), Ok(()));
        assert_eq!(EstimatorSettings::stabilised().validate(9), Ok(()));
        assert_eq!(EstimatorSettings::default(), EstimatorSettings::stabilised());
    }

    #[test]
    fn bad_values_name_the_field() {
        let mut s = EstimatorSettings::paper();
        s.sensor_nodes = vec![2, 10];
        assert_eq!(
            s.validate(9),
            Err(EkfError::BadSetting {
                name: "sensor_nodes[1]".into(),
                value: "10".into(),
                reason: "an existing node of the rotor (1-based)"
            })
        );
        let mut s = EstimatorSettings::paper();
        s.sigma_r = 0.0;
        assert_eq!(
            s.validate(9),
            Err(EkfError::NonPositiveSigma {
                name: "sigma_r",
                index: 0,
                value: 0.0
            })
        );
        let mut s = EstimatorSettings::stabilised();
        s.substeps = 0;
        assert!(matches!(s.validate(9), Err(EkfError::BadSetting { name, .. }) if name == "substeps"));
        let mut s = EstimatorSettings::stabilised();
        s.p0_mu = -1.0;
        assert!(matches!(s.validate(9), Err(EkfError::BadSetting { name, .. }) if name == "p0_mu"));
    }

    #[test]
    fn gate_threshold_is_the_chi_square_quantile() {
        let mut s = EstimatorSettings::stabilised();
        // χ²(4) at 1 − 1e-6: e^(−y)(1 + y) = 1e-6 with y = x/2.
        let g = s.nis_gate_threshold().unwrap();
        let y = g / 2.0;
        assert!(((-y).exp() * (1.0 + y) - 1e-6).abs() <= 1e-15, "{g}");
        assert!((g - 33.3768).abs() < 1e-3, "{g}");
        // χ²(2) at 1 − p is −2 ln p exactly.
        s.sensor_nodes = vec![5];
        s.nis_gate_probability = 0.01;
        assert!((s.nis_gate_threshold().unwrap() + 2.0 * 0.01f64.ln()).abs() <= 1e-10);
        // Tabulated χ²(6) at 0.999: 22.458.
        s.sensor_nodes = vec![2, 5, 8];
        s.nis_gate_probability = 1e-3;
        assert!((s.nis_gate_threshold().unwrap() - 22.458).abs() < 1e-3);
        s.nis_gate_probability = 0.0;
        assert_eq!(s.nis_gate_threshold(), None);
        s.nis_gate_probability = 0.5;
        assert!(matches!(s.validate(9), Err(EkfError::BadSetting { name, .. }) if name == "nis_gate_probability"));
        s.nis_gate_probability = f64::NAN;
        assert!(s.validate(9).is_err());
    }

    #[test]
    fn toml_fills_defaults_and_rejects_unknown_keys() {
        let s = EstimatorSettings::from_toml_str("substeps = 10\nsensor_nodes = [3, 7]\n").unwrap();
        assert_eq!(s.substeps, 10);
        assert_eq!(s.sensor_nodes, vec![3, 7]);
        assert_eq!(s.sigma_r, EstimatorSettings::stabilised().sigma_r);
        assert!(matches!(
            EstimatorSettings::from_toml_str("sigma_rr = 1e-6\n"),
            Err(EkfError::Toml(_))
        ));
        let paper = EstimatorSettings::paper();
        assert_eq!(EstimatorSettings::from_toml_str(&paper.to_toml_string()), Ok(paper));
        let modal = EstimatorSettings::from_toml_str("coordinates = \"modal\"\n").unwrap();
        assert_eq!(modal.coordinates, Coordinates::Modal);
        match EstimatorSettings::from_toml_str("coordinates = \"eigen\"\n") {
            Err(EkfError::Toml(msg)) => assert!(msg.contains("coordinates") && msg.contains("modal"), "{msg}"),
            other => panic!("{other:?}"),
        }
    }
}
