//! The projection inside the contact-force estimator on the paper's
//! forward-whirl scenario (Section 4, eqs. 44–45), against the clamp at
//! equal settings. Work counters are asserted exactly: with the tuned
//! `stabilised` noise the bounds are active at one update only (the first
//! μ̂ update goes negative), so the projection must solve exactly one QP and
//! agree with the clamp's accuracy to 0.01 percentage points (observed:
//! equal to three printed digits).

use ekf::scenario::{evaluate, run_estimator, truth_run};
use ekf::{BoundEnforcement, ContactForceEstimator, EstimatorSettings, ProjectionStats, StructuredFaer};
use rotor_model::{Rotor, TruthSettings, presets};

#[test]
fn projection_matches_the_clamp_on_the_forward_whirl() {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let base = EstimatorSettings::stabilised();
    let run = truth_run(
        &rotor,
        TruthSettings::default(),
        &base.sensor_nodes,
        base.sigma_r,
        base.sample_time,
        5.0,
        20210503,
    )
    .unwrap();
    let mut clamp = ContactForceEstimator::new(&rotor, base.clone(), StructuredFaer::default()).unwrap();
    let clamp_est = run_estimator(&mut clamp, &run).unwrap();
    let settings = EstimatorSettings {
        bound_enforcement: BoundEnforcement::Project,
        ..base.clone()
    };
    let mut proj = ContactForceEstimator::new(&rotor, settings, StructuredFaer::default()).unwrap();
    let proj_est = run_estimator(&mut proj, &run).unwrap();

    assert_eq!(clamp.filter().stats().clamped_entries, 1);
    assert_eq!(proj.filter().stats().clamped_entries, 0);
    // One call at construction, one per update.
    assert_eq!(
        proj.projection_stats(),
        Some(ProjectionStats {
            calls: 5001,
            feasible: 5000,
            solved: 1,
            fallbacks: 0
        })
    );
    for e in &proj_est {
        assert!((0.0..=base.ks_max).contains(&e.contact.k_s), "k_s = {}", e.contact.k_s);
        assert!((0.0..=base.mu_max).contains(&e.contact.mu), "mu = {}", e.contact.mu);
    }
    let (mc, mp) = (evaluate(&run, &clamp_est), evaluate(&run, &proj_est));
    assert_eq!(mp.diverged_at, None);
    assert!(
        (mc.px.median - mp.px.median).abs() < 0.01,
        "{} vs {}",
        mc.px.median,
        mp.px.median
    );
    assert!(
        (mc.py.median - mp.py.median).abs() < 0.01,
        "{} vs {}",
        mc.py.median,
        mp.py.median
    );
    // The accuracy of the `stabilised` EKF (README: 0.90 %).
    assert!(
        mp.px.median < 1.0 && mp.py.median < 1.0,
        "{} {}",
        mp.px.median,
        mp.py.median
    );
}
