//! The paper's evaluation (Section 4): a truth run of the fine-step
//! integrator, seeded sensor noise, a run of the estimator, and the
//! performance measures of eqs. (44)–(45). Used by the tests, the
//! `paper_scenario` example and the validation crate.
//!
//! ```text
//! p_x,k = |F̂_cx,k − F_cx,k| / |F_cx,k| · 100 %   for all k with F_cx,k ≠ 0   (44)
//! p_y,k = |F̂_cy,k − F_cy,k| / |F_cy,k| · 100 %   for all k with F_cy,k ≠ 0   (45)
//! ```
//!
//! and again over the samples with `|F| > 5000 N` (Table 2, starred rows).
//! "Truth" is the fine-step [`TruthIntegrator`], never the estimator's own
//! process model, so the comparison is not an inverse crime.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rotor_model::fe::{dof_x, dof_y};
use rotor_model::{Rotor, TruthIntegrator, TruthSettings};

use crate::{Backend, ContactEstimate, ContactForceEstimator, EkfError, StepStatus};

/// The truth at one sample, at the first contact plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Time `t_k` in s.
    pub time: f64,
    /// Radial displacement d in m.
    pub radial: f64,
    /// Contact force, y component, N.
    pub fy: f64,
    /// Contact force, x component, N.
    pub fx: f64,
}

/// A truth run sampled at `t_k = k t_s`, `k = 1 ..= steps`, with noisy
/// measurements.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRun {
    /// Sampling time in s.
    pub sample_time: f64,
    /// Measurements `(y, x)` of each sensor node, with noise.
    pub measurements: Vec<Vec<f64>>,
    /// The truth at each sample (first contact plane).
    pub truth: Vec<TruthSample>,
    /// First contact time of the truth, if any.
    pub first_contact: Option<f64>,
    /// `(k_s, μ)` of the truth's first plane.
    pub parameters: [f64; 2],
}

/// Runs the truth integrator on `rotor` for `duration` s and samples the
/// sensors every `sample_time` with Gaussian noise `σ_r` (ChaCha8, `seed`).
///
/// # Errors
/// [`EkfError::Model`] if the truth integrator rejects its settings;
/// [`EkfError::BadSetting`] for a rotor without contact plane, a
/// non-positive sample time or duration, or a sensor node that does not
/// exist; [`EkfError::NonPositiveSigma`] for `σ_r <= 0`.
pub fn truth_run(
    rotor: &Rotor,
    truth: TruthSettings,
    sensor_nodes: &[usize],
    sigma_r: f64,
    sample_time: f64,
    duration: f64,
    seed: u64,
) -> Result<TruthRun, EkfError> {
    let plane = rotor.config().contacts.first().ok_or(EkfError::BadSetting {
        name: "rotor.contacts".into(),
        value: "[]".into(),
        reason: "at least one contact plane",
    })?;
    for (name, v) in [("sample_time", sample_time), ("duration", duration)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(EkfError::BadSetting {
                name: name.into(),
                value: v.to_string(),
                reason: "a finite number > 0",
            });
        }
    }
    if !(sigma_r.is_finite() && sigma_r > 0.0) {
        return Err(EkfError::NonPositiveSigma {
            name: "sigma_r",
            index: 0,
            value: sigma_r,
        });
    }
    if let Some((i, &node)) = sensor_nodes
        .iter()
        .enumerate()
        .find(|(_, n)| **n == 0 || **n > rotor.n_nodes())
    {
        return Err(EkfError::BadSetting {
            name: format!("sensor_nodes[{i}]"),
            value: node.to_string(),
            reason: "an existing node of the rotor (1-based)",
        });
    }
    let parameters = [plane.stiffness_factor, plane.friction];
    let steps = (duration / sample_time).round() as usize;
    let mut sim = TruthIntegrator::new(rotor, truth)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut measurements = Vec::with_capacity(steps);
    let mut samples = Vec::with_capacity(steps);
    for k in 1..=steps {
        let time = k as f64 * sample_time;
        sim.advance_to(time);
        let eta = sim.state();
        measurements.push(
            sensor_nodes
                .iter()
                .flat_map(|&n| [eta[dof_y(n)], eta[dof_x(n)]])
                .map(|v| v + sigma_r * rng.sample::<f64, _>(StandardNormal))
                .collect(),
        );
        let f = sim.contact_forces()[0];
        samples.push(TruthSample {
            time,
            radial: f.radial,
            fy: f.fy,
            fx: f.fx,
        });
    }
    Ok(TruthRun {
        sample_time,
        measurements,
        truth: samples,
        first_contact: sim.first_contact_time(),
        parameters,
    })
}

/// The estimator's output at one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateSample {
    /// Outcome of the step.
    pub status: StepStatus,
    /// Estimate at the first contact plane (after the step).
    pub contact: ContactEstimate,
}

/// Runs `estimator` over the measurements of `run`, one step per sample.
///
/// # Errors
/// [`EkfError::DimensionMismatch`] if the sensors of `run` and the
/// estimator differ.
pub fn run_estimator<B: Backend>(
    estimator: &mut ContactForceEstimator<B>,
    run: &TruthRun,
) -> Result<Vec<EstimateSample>, EkfError> {
    run.measurements
        .iter()
        .map(|z| {
            let status = estimator.step(z)?;
            Ok(EstimateSample {
                status,
                contact: estimator.contact_estimate(0),
            })
        })
        .collect()
}

/// Mean and median of one set of relative errors (percent).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Number of samples.
    pub count: usize,
    /// Mean in percent.
    pub mean: f64,
    /// Median in percent (upper median for an even count).
    pub median: f64,
}

impl ErrorStats {
    fn of(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        let count = v.len();
        let mean = v.iter().sum::<f64>() / count as f64;
        let median = if count == 0 { f64::NAN } else { v[count / 2] };
        Self { count, mean, median }
    }
}

/// The evaluation of one estimator run against its truth.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioMetrics {
    /// Time of the first divergence, if the filter diverged.
    pub diverged_at: Option<f64>,
    /// Largest `|d̂ − d| / d` over the samples from the first contact on.
    pub radial_max_rel: f64,
    /// Median of the same.
    pub radial_median_rel: f64,
    /// `k̂_s` at the last sample.
    pub final_ks: f64,
    /// `μ̂` at the last sample.
    pub final_mu: f64,
    /// Eq. (44) over `F_cx ≠ 0`.
    pub px: ErrorStats,
    /// Eq. (45) over `F_cy ≠ 0`.
    pub py: ErrorStats,
    /// Eq. (44) over `|F_cx| > 5000 N`.
    pub px_large: ErrorStats,
    /// Eq. (45) over `|F_cy| > 5000 N`.
    pub py_large: ErrorStats,
}

impl ScenarioMetrics {
    /// Relative error of the final `k̂_s` against the truth's `k_s`.
    pub fn ks_rel_error(&self, run: &TruthRun) -> f64 {
        (self.final_ks - run.parameters[0]).abs() / run.parameters[0]
    }

    /// Relative error of the final `μ̂` against the truth's `μ`.
    pub fn mu_rel_error(&self, run: &TruthRun) -> f64 {
        (self.final_mu - run.parameters[1]).abs() / run.parameters[1]
    }
}

/// Eqs. (44)–(45) and the tracking measures of `estimates` against `run`.
///
/// # Panics
/// If `estimates` and `run` have different lengths.
pub fn evaluate(run: &TruthRun, estimates: &[EstimateSample]) -> ScenarioMetrics {
    assert_eq!(run.truth.len(), estimates.len(), "one estimate per sample");
    let diverged_at = run
        .truth
        .iter()
        .zip(estimates)
        .find(|(_, e)| matches!(e.status, StepStatus::Diverged(_)))
        .map(|(t, _)| t.time);
    let first = run.first_contact.unwrap_or(f64::INFINITY);
    let mut radial = Vec::new();
    let (mut px, mut py, mut pxl, mut pyl) = (vec![], vec![], vec![], vec![]);
    for (t, e) in run.truth.iter().zip(estimates) {
        let c = &e.contact;
        if t.time >= first {
            radial.push((c.radial - t.radial).abs() / t.radial);
        }
        if t.fx != 0.0 {
            let p = (c.fx - t.fx).abs() / t.fx.abs() * 100.0;
            px.push(p);
            if t.fx.abs() > 5000.0 {
                pxl.push(p);
            }
        }
        if t.fy != 0.0 {
            let p = (c.fy - t.fy).abs() / t.fy.abs() * 100.0;
            py.push(p);
            if t.fy.abs() > 5000.0 {
                pyl.push(p);
            }
        }
    }
    let radial_stats = ErrorStats::of(radial.clone());
    let last = estimates.last().map(|e| e.contact);
    ScenarioMetrics {
        diverged_at,
        radial_max_rel: radial.iter().cloned().fold(0.0, f64::max),
        radial_median_rel: radial_stats.median,
        final_ks: last.map_or(f64::NAN, |c| c.k_s),
        final_mu: last.map_or(f64::NAN, |c| c.mu),
        px: ErrorStats::of(px),
        py: ErrorStats::of(py),
        px_large: ErrorStats::of(pxl),
        py_large: ErrorStats::of(pyl),
    }
}
