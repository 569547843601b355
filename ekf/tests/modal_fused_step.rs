//! The fused step of `ModalBackend` (`Backend::prior_cross_covariance` +
//! `Backend::fused_covariance`: `U`, the gate decided first, then the
//! Joseph update, in one call of the filter) against the same filter taking
//! the separate path (`predict_covariance`, then `cross_covariance` and
//! `joseph_update`, on the same back end), along the paper's forward-whirl
//! run into contact, with outliers (gated) and non-finite samples (skipped,
//! the fallback path) injected. Run with `--release`.
//!
//! `ModalBackend::two_sweeps()` runs the same kernels on the same operands
//! as the separate path: it forms `P⁻` by the predict's sweep, takes
//! `U = P⁻ Hᵀ` by the same panel product as `cross_covariance`, and `P⁺`
//! by the same Joseph sweep as `joseph_update`. Asserted: state,
//! covariance and NIS equal bit for bit at every step, every step's
//! outcome, the work counters and the gate counters identical.
//!
//! The default `ModalBackend` takes, on this rotor (its estimator basis has
//! only 1 × 1 and 2 × 2 blocks), `U` from the old `P` and `P⁺` in one sweep
//! without forming `P⁻`, with the Joseph form of the gain `U S⁻¹` in `m`
//! rank terms (session 17). Asserted: the same outcomes and counters, and
//! at every step every state within 1e-12 of its standard deviation and
//! every covariance entry within 1e-12 of `√(P_ii P_jj)` of the separate
//! path's (measured: 5.6e-18 and 2.0e-14 for `paper`, 6.9e-14 and 2.4e-14
//! for `stabilised`; rounding of the same sums in another order; printed),
//! and that the two paths do differ in their bits (the one-sweep path is
//! taken; where this CPU's basis has blocks larger than 2 × 2, as under
//! valgrind's AVX2, that they do not). (Until session 11 the fused `U`
//! came from the old `P` on every base; on the 128-element mesh, with
//! blocks of 301 states, the difference made the fused filter diverge:
//! `modal_fine_mesh.rs`.)

use ekf::{
    ContactForceEstimator, Coordinates, EstimatorSettings, JacobianStructure, ModalBackend, ProcessModel, StepStatus,
};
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

/// How the fused filter's result is compared with the separate path's.
#[derive(Clone, Copy, PartialEq)]
enum Agreement {
    /// `ModalBackend::two_sweeps()`: the same bits.
    Bits,
    /// The default `ModalBackend` (one sweep): within 1e-12, scaled.
    Rounding,
}

/// Runs both filters over the record, checking at every step that the
/// outcome is the same and that the state, the covariance and the NIS
/// agree as `agreement` asks; returns the number of gated and skipped
/// samples and the number of steps whose covariance differs in its bits.
fn compare(settings: EstimatorSettings, agreement: Agreement) -> (u64, u64, usize) {
    let settings = EstimatorSettings {
        coordinates: Coordinates::Modal,
        ..settings
    };
    let sigma = settings.sigma_r;
    let backend = match agreement {
        Agreement::Bits => ModalBackend::two_sweeps(),
        Agreement::Rounding => ModalBackend::default(),
    };
    let mut fused = ContactForceEstimator::new(rotor(), settings.clone(), backend).unwrap();
    let mut plain = ContactForceEstimator::new(rotor(), settings, Unfused::default()).unwrap();
    let mut differ = 0;
    let (mut worst_x, mut worst_p) = (0.0f64, 0.0f64);
    for k in 0..END {
        let z = sample(k, sigma);
        let (sf, sp) = (fused.step(&z).unwrap(), plain.step(&z).unwrap());
        assert_eq!(
            std::mem::discriminant(&sf),
            std::mem::discriminant(&sp),
            "step {k}: {sf:?} vs {sp:?}"
        );
        let (pf, pp) = (fused.filter().covariance(), plain.filter().covariance());
        assert_eq!(pf, &pf.transpose(), "step {k}: fused P exactly symmetric");
        differ += usize::from(bits(pf.iter()) != bits(pp.iter()));
        if agreement == Agreement::Bits {
            assert_eq!(nis(&sf).map(f64::to_bits), nis(&sp).map(f64::to_bits), "step {k}: NIS");
            assert_eq!(
                bits(fused.state().iter()),
                bits(plain.state().iter()),
                "step {k}: state"
            );
            assert_eq!(bits(pf.iter()), bits(pp.iter()), "step {k}: covariance");
            continue;
        }
        if let (Some(a), Some(b)) = (nis(&sf), nis(&sp)) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "step {k}: NIS {a} vs {b}");
        }
        for (i, (a, b)) in fused.state().iter().zip(plain.state().iter()).enumerate() {
            let sd = pp[(i, i)].sqrt();
            worst_x = worst_x.max((a - b).abs() / sd);
            assert!((a - b).abs() <= 1e-12 * sd, "step {k}: state {i}: {a} vs {b} (σ {sd})");
        }
        for j in 0..pp.ncols() {
            for i in j..pp.nrows() {
                let scale = (pp[(i, i)] * pp[(j, j)]).sqrt();
                let d = (pf[(i, j)] - pp[(i, j)]).abs();
                worst_p = worst_p.max(d / scale);
                assert!(
                    d <= 1e-12 * scale,
                    "step {k}: P[{i}, {j}] differs by {d:e}, scale {scale:e}"
                );
            }
        }
    }
    if agreement == Agreement::Rounding {
        println!("worst: state {worst_x:.2e} of its σ, P {worst_p:.2e} of √(P_ii P_jj)");
    }
    assert_eq!(fused.filter().stats(), plain.filter().stats());
    assert_eq!(fused.filter().gated_updates(), plain.filter().gated_updates());
    assert_eq!(fused.filter().gate_reopened(), plain.filter().gate_reopened());
    let one_sweep = match fused.filter().process().jacobian_structure() {
        JacobianStructure::BlockLowRank { base, .. } => base.allows_one_sweep(),
        _ => false,
    };
    if agreement == Agreement::Rounding && !one_sweep {
        // this CPU's basis has larger blocks: the default takes two sweeps
        println!("the basis does not allow one sweep here (blocks larger than 2 x 2)");
        assert_eq!(differ, 0, "two sweeps: the separate path's bits");
    }
    (
        fused.filter().gated_updates(),
        fused.filter().stats().skipped_measurements,
        if one_sweep { differ } else { END },
    )
}

#[test]
fn paper_fused_step_equals_the_separate_steps() {
    let (gated, skipped, _) = compare(EstimatorSettings::paper(), Agreement::Bits);
    println!("paper: gated {gated}, skipped {skipped}");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
}

#[test]
fn stabilised_fused_step_equals_the_separate_steps() {
    let (gated, skipped, _) = compare(EstimatorSettings::stabilised(), Agreement::Bits);
    println!("stabilised: gated {gated}, skipped {skipped}");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
    assert!(gated >= 1, "the outliers are gated");
}

#[test]
fn paper_one_sweep_step_agrees_with_the_separate_steps() {
    let (gated, skipped, differ) = compare(EstimatorSettings::paper(), Agreement::Rounding);
    println!("paper, one sweep: gated {gated}, skipped {skipped}, {differ} steps differ in their bits");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
    assert!(differ >= END / 2, "the one-sweep path is taken: {differ} steps differ");
}

#[test]
fn stabilised_one_sweep_step_agrees_with_the_separate_steps() {
    let (gated, skipped, differ) = compare(EstimatorSettings::stabilised(), Agreement::Rounding);
    println!("stabilised, one sweep: gated {gated}, skipped {skipped}, {differ} steps differ in their bits");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
    assert!(gated >= 1, "the outliers are gated");
    assert!(differ >= END / 2, "the one-sweep path is taken: {differ} steps differ");
}
