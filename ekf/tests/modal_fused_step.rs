//! The fused step of `ModalBackend` (`Backend::prior_cross_covariance` +
//! `Backend::fused_covariance`: `P⁻` and `U = P⁻ Hᵀ`, the gate decided
//! first, then the Joseph update, in one call of the filter) against the
//! same filter taking the separate path (`predict_covariance`, then
//! `cross_covariance` and `joseph_update`, on the same back end), along the
//! paper's forward-whirl run into contact, with outliers (gated) and
//! non-finite samples (skipped, the fallback path) injected. Run with
//! `--release`.
//!
//! The two paths run the same kernels on the same operands: the fused
//! step forms `P⁻` by the predict's sweep, takes `U = P⁻ Hᵀ` by the same
//! panel product as `cross_covariance`, and `P⁺` by the same Joseph sweep
//! as `joseph_update`. Asserted: state, covariance and NIS equal bit for
//! bit at every step, every step's outcome, the work counters and the gate
//! counters identical. (Until session 11 the fused `U` came from the old
//! `P`, algebraically equal; the paths then differed by up to 2e-11 here,
//! and at 128 elements the difference made the fused filter diverge:
//! `modal_fine_mesh.rs`.)

use ekf::{ContactForceEstimator, Coordinates, EstimatorSettings, ModalBackend, StepStatus};
mod common;
use common::{Unfused, bits, paper_rotor as rotor, paper_truth_to_0_8s as truth};

/// Samples compared: to 0.8 s, 137 ms into the rub.
const END: usize = 800;

fn nis(s: &StepStatus) -> Option<f64> {
    match s {
        StepStatus::Updated { nis } | StepStatus::Gated { nis } => Some(*nis),
        _ => None,
    }
}

/// The measurement of sample `k`: 100 σ on the first channel at every
/// 97th sample from 650 on (an outlier the gate rejects), NaN on the second
/// channel at every 89th (skipped).
fn sample(k: usize, sigma: f64) -> Vec<f64> {
    let mut z = truth().measurements[k].clone();
    if k >= 650 && k.is_multiple_of(97) {
        z[0] += 100.0 * sigma;
    }
    if k.is_multiple_of(89) {
        z[1] = f64::NAN;
    }
    z
}

/// Runs both filters over the record, checking at every step that the
/// outcome, the state, the covariance and the NIS are the same bits;
/// returns the number of gated and skipped samples.
fn compare(settings: EstimatorSettings) -> (u64, u64) {
    let settings = EstimatorSettings {
        coordinates: Coordinates::Modal,
        ..settings
    };
    let sigma = settings.sigma_r;
    let mut fused = ContactForceEstimator::new(rotor(), settings.clone(), ModalBackend::default()).unwrap();
    let mut plain = ContactForceEstimator::new(rotor(), settings, Unfused::default()).unwrap();
    for k in 0..END {
        let z = sample(k, sigma);
        let (sf, sp) = (fused.step(&z).unwrap(), plain.step(&z).unwrap());
        assert_eq!(
            std::mem::discriminant(&sf),
            std::mem::discriminant(&sp),
            "step {k}: {sf:?} vs {sp:?}"
        );
        assert_eq!(nis(&sf).map(f64::to_bits), nis(&sp).map(f64::to_bits), "step {k}: NIS");
        assert_eq!(
            bits(fused.state().iter()),
            bits(plain.state().iter()),
            "step {k}: state"
        );
        let (pf, pp) = (fused.filter().covariance(), plain.filter().covariance());
        assert_eq!(bits(pf.iter()), bits(pp.iter()), "step {k}: covariance");
        assert_eq!(pf, &pf.transpose(), "step {k}: fused P exactly symmetric");
    }
    assert_eq!(fused.filter().stats(), plain.filter().stats());
    assert_eq!(fused.filter().gated_updates(), plain.filter().gated_updates());
    assert_eq!(fused.filter().gate_reopened(), plain.filter().gate_reopened());
    (
        fused.filter().gated_updates(),
        fused.filter().stats().skipped_measurements,
    )
}

#[test]
fn paper_fused_step_equals_the_separate_steps() {
    let (gated, skipped) = compare(EstimatorSettings::paper());
    println!("paper: gated {gated}, skipped {skipped}");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
}

#[test]
fn stabilised_fused_step_equals_the_separate_steps() {
    let (gated, skipped) = compare(EstimatorSettings::stabilised());
    println!("stabilised: gated {gated}, skipped {skipped}");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
    assert!(gated >= 1, "the outliers are gated");
}
