//! Estimator blocks: a contact-force estimator fed by FMU outputs with
//! seeded Gaussian measurement noise.
//!
//! The master talks to estimators through the small [`Estimator`] trait, so
//! that a new estimator (a later `ekf` configuration, a moving-horizon
//! estimator) plugs in by implementing two methods. [`EkfEstimator`] wraps
//! `ekf::ContactForceEstimator` in its `paper`, `stabilised` and
//! `constrained` configurations and `ekf::MovingHorizonEstimator` (`mhe`).
//!
//! Back end: `ekf::StructuredFaer` in physical coordinates (the default),
//! `ekf::ModalBackend` when the settings say `coordinates = "modal"` (the
//! block-diagonal transition is only exploited by the modal back end; any
//! other back end would take it as a dense Jacobian). The back end's name
//! is [`EkfEstimator::backend_name`], reported as `backend` in
//! `summary.json`.
//!
//! Timing: the estimator's sample k is the communication point t_k = k·h.
//! After the FMUs have stepped to t_{k+1}, the block reads its measured
//! outputs, adds noise and calls [`Estimator::step`], which predicts from
//! t_k to t_{k+1} and updates with the measurement (the paper's filter
//! loop, Section 3).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::HarnessError;
use crate::scenario::EstimatorKind;

/// The estimate at the contact plane after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Estimated contact force on the rotor, y component (eq. 42), N.
    pub fc_y: f64,
    /// Estimated contact force on the rotor, x component (eq. 42), N.
    pub fc_x: f64,
    /// Estimated radial displacement d̂5 (eq. 34), m.
    pub d5: f64,
    /// Θ̂ (eq. 35).
    pub contact: bool,
    /// Estimated stiffness factor k̂_s.
    pub k_s: f64,
    /// Estimated friction coefficient μ̂.
    pub mu: f64,
}

impl Estimate {
    /// The CSV column suffixes, in the order of [`Estimate::values`].
    pub const COLUMNS: [&'static str; 6] = ["Fc_y", "Fc_x", "d5", "contact", "k_s", "mu"];

    /// The values in the order of [`Estimate::COLUMNS`].
    pub fn values(&self) -> [f64; 6] {
        [
            self.fc_y,
            self.fc_x,
            self.d5,
            f64::from(u8::from(self.contact)),
            self.k_s,
            self.mu,
        ]
    }
}

/// How a step went.
#[derive(Debug, Clone, PartialEq)]
pub enum StepOutcome {
    /// Predicted and updated.
    Updated,
    /// The measurement was not finite: predicted only.
    Skipped,
    /// The outlier gate rejected the measurement (NIS above its threshold,
    /// `ekf::EstimatorSettings::nis_gate_probability`): predicted only.
    Gated,
    /// The estimator has diverged (now or earlier); the reason.
    Diverged(String),
}

/// What the master needs from an estimator.
pub trait Estimator {
    /// The linear-algebra back end it runs on, for the summary (e.g.
    /// `"structured-faer"`, `"modal"`; default `"unspecified"`).
    fn backend_name(&self) -> String {
        "unspecified".into()
    }
    /// Processes the measurement `z` taken at the communication point `t`.
    fn step(&mut self, t: f64, z: &[f64]) -> Result<StepOutcome, HarnessError>;
    /// The current estimate.
    fn estimate(&self) -> Estimate;
    /// Steps whose optimiser failed and whose estimate is the fallback
    /// filter's (`mhe`: clarabel status other than solved); `None` for an
    /// estimator without an optimiser.
    fn solver_fallbacks(&self) -> Option<u64> {
        None
    }
}

/// `ekf::ContactForceEstimator` (structured faer back end in physical
/// coordinates, modal back end in modal ones) or
/// `ekf::MovingHorizonEstimator` as an [`Estimator`].
pub struct EkfEstimator {
    inner: Inner,
}

enum Inner {
    Ekf(Box<ekf::ContactForceEstimator>),
    Modal(Box<ekf::ContactForceEstimator<ekf::ModalBackend>>),
    Mhe(Box<ekf::MovingHorizonEstimator>),
}

impl EkfEstimator {
    /// The `kind`'s settings with `overrides` (fields of
    /// `ekf::EstimatorSettings`) on top, `sigma_r` = `noise_std` unless
    /// overridden, and `sample_time` = `step`.
    pub fn settings(
        kind: EstimatorKind,
        overrides: &toml::Table,
        noise_std: f64,
        step: f64,
        field: &str,
    ) -> Result<ekf::EstimatorSettings, HarnessError> {
        let base = match kind {
            EstimatorKind::Paper => ekf::EstimatorSettings::paper(),
            EstimatorKind::Stabilised | EstimatorKind::Mhe => ekf::EstimatorSettings::stabilised(),
            EstimatorKind::Constrained => ekf::EstimatorSettings {
                bound_enforcement: ekf::BoundEnforcement::Project,
                ..ekf::EstimatorSettings::stabilised()
            },
        };
        let mut table: toml::Table = toml::from_str(&base.to_toml_string()).expect("settings round-trip");
        if noise_std > 0.0 {
            table.insert("sigma_r".into(), toml::Value::Float(noise_std));
        }
        for (k, v) in overrides {
            if k == "mhe" {
                if kind == EstimatorKind::Mhe {
                    continue;
                }
                return Err(HarnessError::setting(
                    format!("{field}.settings.mhe"),
                    v.to_string(),
                    format!("only with kind = \"mhe\" (this block has kind = \"{}\")", kind.as_str()),
                ));
            }
            if !table.contains_key(k) {
                let known: Vec<&str> = table.keys().map(String::as_str).collect();
                return Err(HarnessError::setting(
                    format!("{field}.settings.{k}"),
                    v.to_string(),
                    format!("a field of ekf::EstimatorSettings: {}", known.join(", ")),
                ));
            }
            table.insert(k.clone(), v.clone());
        }
        table.insert("sample_time".into(), toml::Value::Float(step));
        let mut s: ekf::EstimatorSettings =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| HarnessError::Estimator {
                    name: field.to_owned(),
                    reason: format!("settings: {}", e.to_string().trim()),
                })?;
        s.sample_time = step;
        Ok(s)
    }

    /// The window settings of kind `mhe`: the table `overrides.mhe`
    /// (fields of `ekf::MheSettings`, missing ones from its defaults),
    /// validated; `None` for the other kinds.
    pub fn mhe_settings(
        kind: EstimatorKind,
        overrides: &toml::Table,
        field: &str,
    ) -> Result<Option<ekf::MheSettings>, HarnessError> {
        if kind != EstimatorKind::Mhe {
            return Ok(None);
        }
        let mut table: toml::Table =
            toml::from_str(&ekf::MheSettings::default().to_toml_string()).expect("settings round-trip");
        match overrides.get("mhe") {
            None => {}
            Some(toml::Value::Table(t)) => {
                for (k, v) in t {
                    if !table.contains_key(k) {
                        let known: Vec<&str> = table.keys().map(String::as_str).collect();
                        return Err(HarnessError::setting(
                            format!("{field}.settings.mhe.{k}"),
                            v.to_string(),
                            format!("a field of ekf::MheSettings: {}", known.join(", ")),
                        ));
                    }
                    table.insert(k.clone(), v.clone());
                }
            }
            Some(v) => {
                return Err(HarnessError::setting(
                    format!("{field}.settings.mhe"),
                    v.to_string(),
                    "a table of ekf::MheSettings fields, e.g. { window = 10 }",
                ));
            }
        }
        let s: ekf::MheSettings =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| HarnessError::Estimator {
                    name: field.to_owned(),
                    reason: format!("settings.mhe: {}", e.to_string().trim()),
                })?;
        s.validate().map_err(|e| match e {
            ekf::EkfError::BadSetting { name, value, reason } => {
                HarnessError::setting(format!("{field}.settings.{name}"), value, reason)
            }
            other => HarnessError::from(other),
        })?;
        Ok(Some(s))
    }

    /// Builds the estimator on `rotor` (its own k_s, μ are not used).
    pub fn new(rotor: &rotor_model::Rotor, settings: ekf::EstimatorSettings) -> Result<Self, HarnessError> {
        Self::with_mhe(rotor, settings, None)
    }

    /// Builds the estimator on `rotor`: the moving-horizon estimator with
    /// `settings` as its arrival EKF if `mhe` is given, else the EKF.
    pub fn with_mhe(
        rotor: &rotor_model::Rotor,
        settings: ekf::EstimatorSettings,
        mhe: Option<ekf::MheSettings>,
    ) -> Result<Self, HarnessError> {
        let inner = match (mhe, settings.coordinates) {
            (None, ekf::Coordinates::Physical) => Inner::Ekf(Box::new(ekf::ContactForceEstimator::new(
                rotor,
                settings,
                ekf::StructuredFaer::default(),
            )?)),
            (None, ekf::Coordinates::Modal) => Inner::Modal(Box::new(ekf::ContactForceEstimator::new(
                rotor,
                settings,
                ekf::ModalBackend::default(),
            )?)),
            // The moving-horizon estimator refuses modal coordinates itself,
            // with an error naming the field.
            (Some(m), _) => Inner::Mhe(Box::new(ekf::MovingHorizonEstimator::new(rotor, settings, m)?)),
        };
        Ok(Self { inner })
    }

    /// The measurement channels the estimator expects, e.g. `y2, x2, y8, x8`.
    pub fn channels(&self) -> &[String] {
        match &self.inner {
            Inner::Ekf(e) => e.channels(),
            Inner::Modal(e) => e.channels(),
            Inner::Mhe(e) => e.channels(),
        }
    }

    /// The moving-horizon estimator's counters (kind `mhe` only).
    pub fn mhe_stats(&self) -> Option<ekf::MheStats> {
        match &self.inner {
            Inner::Ekf(_) | Inner::Modal(_) => None,
            Inner::Mhe(e) => Some(e.stats()),
        }
    }
}

fn outcome(status: ekf::StepStatus) -> StepOutcome {
    match status {
        ekf::StepStatus::Updated { .. } | ekf::StepStatus::Predicted => StepOutcome::Updated,
        ekf::StepStatus::MeasurementSkipped { .. } => StepOutcome::Skipped,
        ekf::StepStatus::Gated { .. } => StepOutcome::Gated,
        ekf::StepStatus::Diverged(d) => StepOutcome::Diverged(format!("{d:?}")),
    }
}

impl Estimator for EkfEstimator {
    fn backend_name(&self) -> String {
        match &self.inner {
            Inner::Ekf(e) => e.filter().backend_name(),
            Inner::Modal(e) => e.filter().backend_name(),
            Inner::Mhe(e) => format!("mhe (clarabel) on {}", e.ekf().filter().backend_name()),
        }
    }

    fn step(&mut self, _t: f64, z: &[f64]) -> Result<StepOutcome, HarnessError> {
        let status = match &mut self.inner {
            Inner::Ekf(e) => e.step(z)?,
            Inner::Modal(e) => e.step(z)?,
            Inner::Mhe(e) => e.step(z)?,
        };
        Ok(outcome(status))
    }

    fn solver_fallbacks(&self) -> Option<u64> {
        self.mhe_stats().map(|s| s.fallbacks)
    }

    fn estimate(&self) -> Estimate {
        let c = match &self.inner {
            Inner::Ekf(e) => e.contact_estimate(0),
            Inner::Modal(e) => e.contact_estimate(0),
            Inner::Mhe(e) => e.contact_estimates()[0],
        };
        Estimate {
            fc_y: c.fy,
            fc_x: c.fx,
            d5: c.radial,
            contact: c.in_contact,
            k_s: c.k_s,
            mu: c.mu,
        }
    }
}

/// Seeded Gaussian measurement noise: one ChaCha8 stream per block, one
/// draw per channel per sample, in channel order.
#[derive(Debug, Clone)]
pub struct Noise {
    rng: ChaCha8Rng,
    normal: Option<Normal<f64>>,
}

impl Noise {
    /// Noise of standard deviation `std` (0: none) from `seed`.
    pub fn new(std: f64, seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            normal: (std > 0.0).then(|| Normal::new(0.0, std).expect("validated σ")),
        }
    }

    /// Adds noise to every entry of `z`.
    pub fn apply(&mut self, z: &mut [f64]) {
        if let Some(n) = &self.normal {
            for v in z {
                *v += n.sample(&mut self.rng);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_deterministic_and_has_the_right_spread() {
        let mut a = Noise::new(1e-6, 7);
        let mut b = Noise::new(1e-6, 7);
        let mut c = Noise::new(1e-6, 8);
        let (mut za, mut zb, mut zc) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        a.apply(&mut za);
        b.apply(&mut zb);
        c.apply(&mut zc);
        assert_eq!(za, zb, "same seed, same noise, bit for bit");
        assert_ne!(za, zc);
        let mut n = Noise::new(2.0, 1);
        let m = 200_000;
        let mut z = vec![0.0; m];
        n.apply(&mut z);
        let mean = z.iter().sum::<f64>() / m as f64;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (m - 1) as f64;
        // Standard errors: 2/√m = 0.0045 for the mean, ≈ 0.0032 relative for σ.
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var.sqrt() / 2.0 - 1.0).abs() < 0.015, "σ {}", var.sqrt());
        let mut none = Noise::new(0.0, 1);
        let mut z = [1.5; 3];
        none.apply(&mut z);
        assert_eq!(z, [1.5; 3]);
    }

    #[test]
    fn settings_merge_kind_overrides_noise_and_step() {
        let mut o = toml::Table::new();
        o.insert("substeps".into(), toml::Value::Integer(4));
        let s = EkfEstimator::settings(EstimatorKind::Stabilised, &o, 2e-6, 5e-4, "estimator[0]").unwrap();
        assert_eq!(s.substeps, 4);
        assert_eq!(s.sigma_r, 2e-6);
        assert_eq!(s.sample_time, 5e-4);
        let p = EkfEstimator::settings(EstimatorKind::Paper, &toml::Table::new(), 1e-6, 1e-3, "e").unwrap();
        assert_eq!(p, ekf::EstimatorSettings::paper());
        o.insert("substepz".into(), toml::Value::Integer(4));
        let e = EkfEstimator::settings(EstimatorKind::Paper, &o, 1e-6, 1e-3, "estimator[0]").unwrap_err();
        assert!(e.to_string().contains("`estimator[0].settings.substepz` = 4"), "{e}");
    }

    #[test]
    fn constrained_and_mhe_kinds_build_their_settings() {
        let none = toml::Table::new();
        let c = EkfEstimator::settings(EstimatorKind::Constrained, &none, 1e-6, 1e-3, "e").unwrap();
        assert_eq!(
            c,
            ekf::EstimatorSettings {
                bound_enforcement: ekf::BoundEnforcement::Project,
                ..ekf::EstimatorSettings::stabilised()
            }
        );
        assert_eq!(
            EkfEstimator::mhe_settings(EstimatorKind::Constrained, &none, "e").unwrap(),
            None
        );
        let o: toml::Table = toml::from_str("substeps = 10\nmhe = { window = 20, sigma_law = 50.0 }\n").unwrap();
        let s = EkfEstimator::settings(EstimatorKind::Mhe, &o, 1e-6, 1e-3, "e").unwrap();
        assert_eq!(s.substeps, 10);
        let m = EkfEstimator::mhe_settings(EstimatorKind::Mhe, &o, "e")
            .unwrap()
            .unwrap();
        assert_eq!(
            m,
            ekf::MheSettings {
                window: 20,
                sigma_law: 50.0,
                ..ekf::MheSettings::default()
            }
        );
        let bad = |text: &str, kind: EstimatorKind| {
            let o: toml::Table = toml::from_str(text).unwrap();
            EkfEstimator::settings(kind, &o, 1e-6, 1e-3, "estimator[2]")
                .and_then(|_| EkfEstimator::mhe_settings(kind, &o, "estimator[2]"))
                .unwrap_err()
                .to_string()
        };
        let e = bad("mhe = { windw = 20 }\n", EstimatorKind::Mhe);
        assert!(
            e.contains("`estimator[2].settings.mhe.windw` = 20") && e.contains("window"),
            "{e}"
        );
        let e = bad("mhe = { window = 0 }\n", EstimatorKind::Mhe);
        assert!(
            e.contains("`estimator[2].settings.mhe.window` = 0") && e.contains("1 ..= 200"),
            "{e}"
        );
        let e = bad("mhe = 3\n", EstimatorKind::Mhe);
        assert!(e.contains("`estimator[2].settings.mhe` = 3"), "{e}");
        let e = bad("mhe = { window = 5 }\n", EstimatorKind::Stabilised);
        assert!(e.contains("only with kind = \"mhe\""), "{e}");
    }
}
