//! The filter in modal coordinates (`coordinates = "modal"`, back end
//! `ModalBackend`) against the physical filter (`StructuredFaer`) along the
//! paper's forward-whirl run into contact, for both configurations: the
//! physical estimate after every sample, the NIS and every step's outcome
//! (updated or gated). Run with `--release`.
//!
//! Tolerance, and its reason: the two filters are the same algorithm on
//! two discretisations of the same model. The modal transition is the
//! exponential of each block of `Λ = T⁻¹ A T`, the physical one that of the
//! balanced `A`; for this stiff `A` they differ by 4.4e-12 of the largest
//! entry (`rotor_process` unit test), and the basis adds `cond(T) ε`
//! (cond(T) ≈ 60). In contact the paper's single 1 ms step is unstable
//! (spectral radius 1.13 per sample, crate docs), so the difference grows
//! along the run; the filter's measurement update pulls it back each
//! sample, but the filter amplifies model differences (R = σ_r² = 1e-12
//! against a state of 1e-4 m: the gain is large), so 4e-12 in `Φ` becomes
//! about 1e-8 in the estimate. Asserted: the state relative to its largest
//! mechanical entry (k_s, μ relative to themselves), and the NIS relative,
//! within `TOL` over the run to `END`; every step's outcome (updated,
//! gated), the estimated contact decision and the work counters identical.

use ekf::{ContactForceEstimator, Coordinates, EstimatorSettings, ModalBackend, StepStatus, StructuredFaer};
mod common;
use common::{paper_rotor as rotor, paper_truth_to_0_8s as truth};

/// Samples compared: to 0.8 s, 137 ms into the rub.
const END: usize = 800;
/// Asserted bound of both differences (measured: state 9.2e-8 `paper`,
/// 1.5e-8 `stabilised`; NIS 5.6e-9, 1.1e-8 with the separate modal predict
/// and update; with the fused step, `ekf/tests/modal_fused_step.rs`:
/// 1.1e-7, 9.5e-9; NIS 8.3e-9, 3.8e-8 at commit e388c01, the same bits
/// before and after its tiled sweep and panel product).
const TOL: f64 = 1e-6;

fn nis(s: &StepStatus) -> Option<f64> {
    match s {
        StepStatus::Updated { nis } | StepStatus::Gated { nis } => Some(*nis),
        _ => None,
    }
}

/// Worst differences (state, NIS) along the run, after checking that every
/// outcome is the same kind.
fn compare(settings: EstimatorSettings) -> (f64, f64) {
    let mut phys = ContactForceEstimator::new(rotor(), settings.clone(), StructuredFaer::default()).unwrap();
    let modal_settings = EstimatorSettings {
        coordinates: Coordinates::Modal,
        ..settings
    };
    let mut modal = ContactForceEstimator::new(rotor(), modal_settings, ModalBackend::default()).unwrap();
    assert_eq!(modal.filter().process().coordinates(), Coordinates::Modal);
    let (mut worst_x, mut worst_nis) = (0.0f64, 0.0f64);
    let mut contact_steps = 0;
    for (k, z) in truth().measurements[..END].iter().enumerate() {
        let (sp, sm) = (phys.step(z).unwrap(), modal.step(z).unwrap());
        assert_eq!(
            std::mem::discriminant(&sp),
            std::mem::discriminant(&sm),
            "step {k}: {sp:?} vs {sm:?}"
        );
        let (xp, xm) = (phys.state(), modal.state());
        let scale = xp.rows(0, 72).amax().max(1e-300);
        let ex = (&xm - &xp).rows(0, 72).amax() / scale;
        let ep =
            ((xm[72] - xp[72]).abs() / xp[72].abs().max(1e-3)).max((xm[73] - xp[73]).abs() / xp[73].abs().max(1e-3));
        worst_x = worst_x.max(ex).max(ep);
        if let (Some(a), Some(b)) = (nis(&sp), nis(&sm)) {
            worst_nis = worst_nis.max((a - b).abs() / a.abs().max(1e-300));
        }
        let (cp, cm) = (phys.contact_estimates()[0], modal.contact_estimates()[0]);
        assert_eq!(cp.in_contact, cm.in_contact, "step {k}: contact decision");
        contact_steps += usize::from(cp.in_contact);
        if k % 50 == 49 {
            println!("step {k}: state {worst_x:.2e}, NIS {worst_nis:.2e}");
        }
    }
    assert!(contact_steps >= 20, "{contact_steps} samples estimated in contact");
    assert_eq!(phys.filter().stats(), modal.filter().stats());
    (worst_x, worst_nis)
}

#[test]
fn paper_configuration_agrees_with_the_physical_filter() {
    let (x, nis) = compare(EstimatorSettings::paper());
    println!("paper: worst state {x:.2e}, NIS {nis:.2e}");
    assert!(x <= TOL && nis <= TOL, "state {x:e}, NIS {nis:e}");
}

#[test]
fn stabilised_configuration_agrees_with_the_physical_filter() {
    let (x, nis) = compare(EstimatorSettings::stabilised());
    println!("stabilised: worst state {x:.2e}, NIS {nis:.2e}");
    assert!(x <= TOL && nis <= TOL, "state {x:e}, NIS {nis:e}");
}
