//! The paper's forward-whirl scenario (Section 4): truth from the fine-step
//! integrator (10 µs, μ = 0.2, k_s = 1), sensors at nodes 2 and 8 with seeded
//! noise σ_r = 1e-6 m at 1 ms, 5 s run-up. Heavy: run with `--release`.
//!
//! Acceptance (issue 4), for the `stabilised` configuration:
//! d5 within 2 % from the first contact on; k_s and μ within 10 % at the
//! end; medians of eqs. (44)–(45) well below the paper's 21 % (asserted:
//! below 5 %). The `paper` configuration is pinned to its documented
//! behaviour.

use std::sync::OnceLock;

use ekf::scenario::{ScenarioMetrics, TruthRun, evaluate, run_estimator, truth_run};
use ekf::{
    Backend, ContactForceEstimator, DenseFaer, DenseNalgebra, Divergence, EstimatorSettings, StepStatus, StructuredFaer,
};
use rotor_model::{Rotor, TruthSettings, presets};

const SEED: u64 = 20210503;

fn rotor() -> &'static Rotor {
    static R: OnceLock<Rotor> = OnceLock::new();
    R.get_or_init(|| Rotor::new(presets::paper()).unwrap())
}

fn truth() -> &'static TruthRun {
    static T: OnceLock<TruthRun> = OnceLock::new();
    T.get_or_init(|| truth_run(rotor(), TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 5.0, SEED).unwrap())
}

fn run<B: Backend + Default>(settings: EstimatorSettings) -> (ScenarioMetrics, Vec<ekf::scenario::EstimateSample>) {
    let mut est = ContactForceEstimator::new(rotor(), settings, B::default()).unwrap();
    let estimates = run_estimator(&mut est, truth()).unwrap();
    (evaluate(truth(), &estimates), estimates)
}

#[test]
fn truth_is_the_forward_whirl_of_the_papers_reading() {
    let t = truth();
    assert_eq!(t.first_contact, Some(0.66325));
    let contact = t.truth.iter().filter(|s| s.fy != 0.0 || s.fx != 0.0).count();
    assert_eq!(contact, 1643);
    assert_eq!(t.parameters, [1.0, 0.2]);
}

#[test]
fn stabilised_meets_the_acceptance_criteria() {
    let (m, _) = run::<StructuredFaer>(EstimatorSettings::stabilised());
    let t = truth();
    println!("{m:#?}");
    assert_eq!(m.diverged_at, None);
    assert!(m.radial_max_rel <= 0.02, "d5 error {:.3} %", m.radial_max_rel * 100.0);
    assert!(m.ks_rel_error(t) <= 0.10, "k_s = {}", m.final_ks);
    assert!(m.mu_rel_error(t) <= 0.10, "mu = {}", m.final_mu);
    assert!(
        m.px.median <= 5.0 && m.py.median <= 5.0,
        "medians {} {}",
        m.px.median,
        m.py.median
    );
    assert_eq!((m.px.count, m.py.count), (1643, 1643));
}

#[test]
fn paper_configuration_behaves_as_documented() {
    // With the chosen σ_η it does not diverge, but its force estimate is
    // poor (README: median 34 %).
    let (m, _) = run::<StructuredFaer>(EstimatorSettings::paper());
    println!("{m:#?}");
    assert_eq!(m.diverged_at, None);
    assert!(
        (25.0..=45.0).contains(&m.px.median) && (25.0..=45.0).contains(&m.py.median),
        "medians {} {}",
        m.px.median,
        m.py.median
    );
    // With a small σ_η it trusts its unstable 1 ms contact step and
    // diverges shortly after the first contact: P spans more than 1/ε and
    // S loses definiteness.
    let small = EstimatorSettings {
        sigma_displacement: 1e-4,
        sigma_velocity: 1e-4,
        ..EstimatorSettings::paper()
    };
    let (m, estimates) = run::<StructuredFaer>(small);
    let first = truth().first_contact.unwrap();
    let at = m.diverged_at.expect("diverges");
    assert!(at > first && at < first + 0.2, "diverged at {at}");
    assert!(estimates.iter().any(|e| matches!(
        e.status,
        StepStatus::Diverged(Divergence::InnovationCovarianceNotPositiveDefinite { .. })
    )));
}

/// The estimator gives the same answers on every back end, through the
/// first contact (1 s: 340 ms of rubbing), to 1e-12 relative in the state
/// after every sample (observed: at most 6e-14).
#[test]
fn estimator_backends_agree() {
    let short = TruthRun {
        measurements: truth().measurements[..1000].to_vec(),
        truth: truth().truth[..1000].to_vec(),
        ..truth().clone()
    };
    for settings in [EstimatorSettings::paper(), EstimatorSettings::stabilised()] {
        let states = |est: &mut dyn FnMut(&[f64]) -> nalgebra::DVector<f64>| {
            short.measurements.iter().map(|z| est(z)).collect::<Vec<_>>()
        };
        let mut a = ContactForceEstimator::new(rotor(), settings.clone(), DenseNalgebra::default()).unwrap();
        let mut b = ContactForceEstimator::new(rotor(), settings.clone(), DenseFaer::default()).unwrap();
        let mut c = ContactForceEstimator::new(rotor(), settings.clone(), StructuredFaer::default()).unwrap();
        let sa = states(&mut |z| {
            a.step(z).unwrap();
            a.filter().state().clone()
        });
        let sb = states(&mut |z| {
            b.step(z).unwrap();
            b.filter().state().clone()
        });
        let sc = states(&mut |z| {
            c.step(z).unwrap();
            c.filter().state().clone()
        });
        let worst = |s: &[nalgebra::DVector<f64>]| {
            s.iter()
                .zip(&sa)
                .map(|(x, r)| (x - r).norm() / r.norm().max(1e-300))
                .fold(0.0, f64::max)
        };
        let (wb, wc) = (worst(&sb), worst(&sc));
        println!(
            "substeps {}: dense-faer {wb:.1e}, structured-faer {wc:.1e}",
            settings.substeps
        );
        assert!(wb <= 1e-12 && wc <= 1e-12, "{wb:e} {wc:e}");
    }
}
