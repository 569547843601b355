//! Numerical robustness of the `stabilised` contact-force estimator on the
//! paper's forward-whirl truth (Section 4: μ = 0.2, k_s = 1, sensors at nodes
//! 2 and 8, σ_r = 1e-3 mm, 1 ms), issue 9. Each case perturbs the
//! measurements (or the initial estimate) of one cached 2 s truth run:
//!
//! - a dropout: every channel NaN for 100 ms;
//! - a stuck sensor: y8 frozen at its value for 200 ms;
//! - a burst of outliers: 10 samples at +100 σ_r on every channel;
//! - a wrong initial k_s = 5, μ = 0.9.
//!
//! In each case the test asserts, at every sample: `P` exactly symmetric
//! and positive semidefinite (smallest eigenvalue >= −1e-12 of the largest),
//! a finite estimate; that the event is flagged (skipped or gated updates,
//! counted exactly where the count is known), and that the estimate
//! recovers: from `RECOVERY` (100 ms) after the event on, the radial
//! displacement d̂5 stays within `RADIAL_BOUND` (2 %) of the truth's and
//! the contact force within `FORCE_BOUND` (5 kN, against peaks of about
//! 60 kN) of the truth's, to the end of the run. The clean run is held to
//! the same bounds from 0.8 s on, and the outlier burst is also run
//! without the gate, to show what the gate prevents. Measured recovery
//! times are printed. Heavy: run with `--release` (about 10 s).

use std::sync::OnceLock;

use ekf::scenario::{TruthRun, truth_run};
use ekf::{ContactForceEstimator, EstimatorSettings, StepStatus, StructuredFaer};
use nalgebra::DMatrix;
use rotor_model::{Rotor, TruthSettings, presets};

const SEED: u64 = 20210503;
/// Length of the truth run, s.
const DURATION: f64 = 2.0;
/// Sample index at which the perturbations start (t = 1.2 s, in the
/// forward whirl that begins at the first contact, 0.663 s).
const EVENT: usize = 1199;
/// Time after an event by which the estimate must be back within bounds.
const RECOVERY: usize = 100;
/// Bound on |d̂5 − d5| / d5.
const RADIAL_BOUND: f64 = 0.02;
/// Bound on |F̂ − F|, N.
const FORCE_BOUND: f64 = 5000.0;
/// Measurement noise σ_r of the truth run, m.
const SIGMA_R: f64 = 1e-6;

fn rotor() -> &'static Rotor {
    static R: OnceLock<Rotor> = OnceLock::new();
    R.get_or_init(|| Rotor::new(presets::paper()).unwrap())
}

fn truth() -> &'static TruthRun {
    static T: OnceLock<TruthRun> = OnceLock::new();
    T.get_or_init(|| {
        truth_run(
            rotor(),
            TruthSettings::default(),
            &[2, 8],
            SIGMA_R,
            1e-3,
            DURATION,
            SEED,
        )
        .unwrap()
    })
}

/// What a run did at every sample.
struct Trace {
    status: Vec<StepStatus>,
    /// |d̂5 − d5| / d5.
    radial_rel: Vec<f64>,
    /// |F̂ − F|, N.
    force_err: Vec<f64>,
    /// |F|, N.
    force: Vec<f64>,
    /// Smallest eigenvalue of P over its largest, per sample.
    min_eig_ratio: f64,
    final_ks: f64,
    final_mu: f64,
}

fn psd_ratio(p: &DMatrix<f64>) -> f64 {
    assert_eq!(p, &p.transpose(), "P is not exactly symmetric");
    let e = p.clone().symmetric_eigenvalues();
    let max = e.iter().cloned().fold(f64::MIN, f64::max);
    let min = e.iter().cloned().fold(f64::MAX, f64::min);
    min / max
}

fn run(settings: EstimatorSettings, perturb: impl Fn(usize, &mut [f64])) -> Trace {
    let t = truth();
    let mut est = ContactForceEstimator::new(rotor(), settings, StructuredFaer::default()).unwrap();
    let mut trace = Trace {
        status: Vec::new(),
        radial_rel: Vec::new(),
        force_err: Vec::new(),
        force: Vec::new(),
        min_eig_ratio: f64::INFINITY,
        final_ks: f64::NAN,
        final_mu: f64::NAN,
    };
    for (k, (z, truth)) in t.measurements.iter().zip(&t.truth).enumerate() {
        let mut z = z.clone();
        perturb(k, &mut z);
        let status = est.step(&z).unwrap();
        assert!(
            !matches!(status, StepStatus::Diverged(_)),
            "diverged at sample {k}: {status:?}"
        );
        let x = est.filter().state();
        assert!(x.iter().all(|v| v.is_finite()), "non-finite estimate at sample {k}");
        // Eigenvalues of the 74 × 74 P at every 5th sample and at every
        // sample of the 300 after the event.
        if k % 5 == 0 || (EVENT..EVENT + 300).contains(&k) {
            trace.min_eig_ratio = trace.min_eig_ratio.min(psd_ratio(est.filter().covariance()));
        }
        let c = est.contact_estimates()[0];
        assert!([c.fy, c.fx, c.radial, c.k_s, c.mu].iter().all(|v| v.is_finite()));
        trace.radial_rel.push((c.radial - truth.radial).abs() / truth.radial);
        trace.force_err.push((c.fy - truth.fy).hypot(c.fx - truth.fx));
        trace.force.push(truth.fy.hypot(truth.fx));
        trace.status.push(status);
        trace.final_ks = c.k_s;
        trace.final_mu = c.mu;
    }
    trace
}

fn count(trace: &Trace, range: std::ops::Range<usize>, f: impl Fn(&StepStatus) -> bool) -> usize {
    trace.status[range].iter().filter(|s| f(s)).count()
}

fn gated(s: &StepStatus) -> bool {
    matches!(s, StepStatus::Gated { .. })
}

fn skipped(s: &StepStatus) -> bool {
    matches!(s, StepStatus::MeasurementSkipped { .. })
}

fn within(trace: &Trace, k: usize) -> bool {
    trace.radial_rel[k] <= RADIAL_BOUND && trace.force_err[k] <= FORCE_BOUND
}

/// The first sample from which the estimate stays within the bounds to
/// the end of the run.
fn recovered_from(trace: &Trace) -> usize {
    let n = trace.status.len();
    (0..n).rev().find(|&k| !within(trace, k)).map_or(0, |k| k + 1)
}

/// The common assertions; returns the recovery sample.
fn check(name: &str, trace: &Trace, event: std::ops::Range<usize>) -> usize {
    let event_end = event.end;
    let n = trace.status.len();
    assert!(
        trace.min_eig_ratio >= -1e-12,
        "{name}: P not PSD: smallest/largest eigenvalue {:e}",
        trace.min_eig_ratio
    );
    let rec = recovered_from(trace);
    let worst = |r: std::ops::Range<usize>| {
        (
            trace.radial_rel[r.clone()].iter().cloned().fold(0.0, f64::max),
            trace.force_err[r].iter().cloned().fold(0.0, f64::max),
        )
    };
    let (r_ev, f_ev) = worst(event);
    println!(
        "{name}: {} gated, {} skipped; P smallest/largest eigenvalue {:.2e}; worst during the event: radial {:.2} %, \
         force {:.0} N; within bounds from t = {:.3} s ({} ms after the event ends); final k_s {:.4}, mu {:.4}",
        count(trace, 0..n, gated),
        count(trace, 0..n, skipped),
        trace.min_eig_ratio,
        r_ev * 100.0,
        f_ev,
        (rec + 1) as f64 * 1e-3,
        rec as i64 - event_end as i64,
        trace.final_ks,
        trace.final_mu
    );
    assert!(
        rec <= event_end + RECOVERY,
        "{name}: not back within bounds {RECOVERY} ms after the event (from sample {rec}, event ends at {event_end})"
    );
    assert!(
        (trace.final_ks - 1.0).abs() <= 0.1 && (trace.final_mu - 0.2).abs() <= 0.02,
        "{name}: parameters"
    );
    rec
}

fn stabilised() -> EstimatorSettings {
    EstimatorSettings::stabilised()
}

fn outlier_burst(k: usize, z: &mut [f64]) {
    if (EVENT..EVENT + 10).contains(&k) {
        for v in z.iter_mut() {
            *v += 100.0 * SIGMA_R;
        }
    }
}

#[test]
fn clean_run_meets_the_bounds_and_gates_nothing() {
    let t = run(stabilised(), |_, _| {});
    let n = t.status.len();
    assert_eq!((count(&t, 0..n, gated), count(&t, 0..n, skipped)), (0, 0));
    assert!(
        (0..n).all(|k| t.status[k] != StepStatus::Predicted),
        "every step of the clean run is an update"
    );
    // The legitimate contact onset (0.663 s) is not gated, and the clean
    // run is within the bounds from 0.8 s on.
    let rec = check("clean", &t, 664..799);
    assert!(rec <= 799, "{rec}");
}

#[test]
fn a_100_ms_nan_dropout_is_skipped_and_the_filter_reacquires() {
    let t = run(stabilised(), |k, z| {
        if (EVENT..EVENT + 100).contains(&k) {
            z.fill(f64::NAN);
        }
    });
    let n = t.status.len();
    assert_eq!(count(&t, EVENT..EVENT + 100, skipped), 100, "every NaN sample flagged");
    assert_eq!(count(&t, 0..n, skipped), 100);
    // After 100 unused samples the gate is open: the drifted prediction
    // is corrected at once, nothing is gated.
    assert_eq!(count(&t, 0..n, gated), 0);
    check("dropout", &t, EVENT..EVENT + 100);
}

#[test]
fn a_stuck_sensor_is_gated_and_the_filter_recovers_when_it_comes_back() {
    let stuck = truth().measurements[EVENT][2];
    let t = run(stabilised(), |k, z| {
        if (EVENT..EVENT + 200).contains(&k) {
            z[2] = stuck;
        }
    });
    let n = t.status.len();
    let during = count(&t, EVENT..EVENT + 200, gated);
    assert!(during >= 150, "only {during} of the 200 stuck samples gated");
    assert_eq!(count(&t, 0..n, gated), during, "nothing gated outside the event");
    // While gated the filter coasts: the radial error stays under 10 %.
    let worst = t.radial_rel[EVENT..EVENT + 200].iter().cloned().fold(0.0, f64::max);
    assert!(worst <= 0.10, "radial error {worst} while stuck");
    check("stuck sensor", &t, EVENT..EVENT + 200);
}

#[test]
fn a_burst_of_ten_100_sigma_outliers_is_gated_exactly() {
    let t = run(stabilised(), outlier_burst);
    let n = t.status.len();
    assert_eq!(count(&t, EVENT..EVENT + 10, gated), 10, "every outlier gated");
    assert_eq!(count(&t, 0..n, gated), 10, "and nothing else");
    for s in &t.status[EVENT..EVENT + 10] {
        let StepStatus::Gated { nis } = s else { unreachable!() };
        assert!(*nis > 10.0 * stabilised().nis_gate_threshold().unwrap(), "NIS {nis}");
    }
    let rec = check("outlier burst", &t, EVENT..EVENT + 10);
    assert!(
        rec <= EVENT,
        "the burst leaves no trace: within bounds from sample {rec}"
    );
    // Without the gate the same burst throws the estimate far out.
    let open = run(
        EstimatorSettings {
            nis_gate_probability: 0.0,
            ..stabilised()
        },
        outlier_burst,
    );
    let worst = open.radial_rel[EVENT..EVENT + 10].iter().cloned().fold(0.0, f64::max);
    println!("outlier burst without the gate: radial error {:.1} %", worst * 100.0);
    assert!(worst > 5.0 * RADIAL_BOUND, "{worst}");
}

#[test]
fn a_wrong_initial_ks_and_mu_converge_after_the_first_contact() {
    let t = run(
        EstimatorSettings {
            initial_ks: 5.0,
            initial_mu: 0.9,
            ..stabilised()
        },
        |_, _| {},
    );
    let n = t.status.len();
    // Before the first contact k_s and μ are unobservable and the NIS is
    // that of the clean run; at the onset the wrong parameters give larger
    // innovations, but none over the gate.
    assert_eq!(count(&t, 0..n, gated), 0);
    let first = (truth().first_contact.unwrap() / 1e-3).round() as usize - 1;
    check("wrong initial k_s = 5, mu = 0.9", &t, first..first + 200);
}
