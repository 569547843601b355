//! The fused step of `ModalBackend` (`Backend::prior_cross_covariance` +
//! `Backend::fused_covariance`: `U = P⁻ Hᵀ` from the old `P`, the gate
//! decided first, then predict and Joseph update in one sweep) against the
//! same filter taking the separate path (`predict_covariance`, then
//! `cross_covariance` and `joseph_update`, on the same back end), along the
//! paper's forward-whirl run into contact, with outliers (gated) and
//! non-finite samples (skipped, the fallback path) injected. Run with
//! `--release`.
//!
//! Tolerance, and its reason: both paths compute the same quantities by
//! algebraically equal expressions (`P⁻ Hᵀ = Λ (P Λᵀ Hᵀ) + L (H Z)ᵀ +
//! Z (H L)ᵀ + Q Hᵀ` instead of the product with the formed `P⁻`; `P⁻` plus
//! the rank-`2m` terms summed in one pass instead of rounded to `P⁻`
//! first), so per step they differ by rounding only (about 1e-16 of the
//! largest entry). Along the run in contact the filter amplifies such
//! differences as it amplifies those of the modal basis
//! (`modal_equivalence.rs`: R = 1e-12 against a state of 1e-4, a single 1
//! ms step unstable in contact), most in the first samples, where the
//! first updates shrink `P0 = 1e-4 I` onto the measured directions. Asserted: the physical state relative to
//! its largest mechanical entry (k_s, μ relative to themselves), the
//! covariance relative to its largest entry and the NIS relative, within
//! `TOL`; every step's outcome, the work counters and the gate counters
//! identical.

use ekf::{
    Backend, ContactForceEstimator, Coordinates, EstimatorSettings, Jacobian, ModalBackend, Observation, StepStatus,
};
use nalgebra::DMatrix;
mod common;
use common::{paper_rotor as rotor, paper_truth_to_0_8s as truth};

/// Samples compared: to 0.8 s, 137 ms into the rub.
const END: usize = 800;
/// Asserted bound of the differences (measured at commit e388c01, the same
/// bits before and after its tiled sweep and panel product: `paper` state
/// 2.2e-11, P 2.9e-12, NIS 3.7e-11; `stabilised` 3.2e-11, 8.9e-11, 7.6e-11; up to
/// 1.2e-10, 1.6e-10, 7.3e-10 with the other summation orders tried during
/// development; reached in the first 100 samples, while P0 = 1e-4 I
/// collapses onto the measured directions).
const TOL: f64 = 1e-9;

/// `ModalBackend` without its fused path (the trait's default
/// `prior_cross_covariance` returns `false`).
#[derive(Debug, Default)]
struct Unfused(ModalBackend);

impl Backend for Unfused {
    fn name(&self) -> String {
        "modal-unfused".into()
    }
    fn prepare(&mut self, n: usize, m: usize) {
        self.0.prepare(n, m)
    }
    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        self.0.predict_covariance(p, f, q, out)
    }
    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>) {
        self.0.cross_covariance(p, h, u)
    }
    fn joseph_update(
        &mut self,
        p: &DMatrix<f64>,
        h: Observation<'_>,
        k: &DMatrix<f64>,
        r: &DMatrix<f64>,
        u: &DMatrix<f64>,
        s: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        self.0.joseph_update(p, h, k, r, u, s, out)
    }
}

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

/// Worst differences (state, covariance, NIS) and the number of gated and
/// skipped samples, after checking that every outcome is the same.
fn compare(settings: EstimatorSettings) -> (f64, f64, f64, u64, u64) {
    let settings = EstimatorSettings {
        coordinates: Coordinates::Modal,
        ..settings
    };
    let sigma = settings.sigma_r;
    let mut fused = ContactForceEstimator::new(rotor(), settings.clone(), ModalBackend::default()).unwrap();
    let mut plain = ContactForceEstimator::new(rotor(), settings, Unfused::default()).unwrap();
    let (mut worst_x, mut worst_p, mut worst_nis) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..END {
        let z = sample(k, sigma);
        let (sf, sp) = (fused.step(&z).unwrap(), plain.step(&z).unwrap());
        assert_eq!(
            std::mem::discriminant(&sf),
            std::mem::discriminant(&sp),
            "step {k}: {sf:?} vs {sp:?}"
        );
        let (xf, xp) = (fused.state(), plain.state());
        let scale = xp.rows(0, 72).amax().max(1e-300);
        let ex = (&xf - &xp).rows(0, 72).amax() / scale;
        let ep =
            ((xf[72] - xp[72]).abs() / xp[72].abs().max(1e-3)).max((xf[73] - xp[73]).abs() / xp[73].abs().max(1e-3));
        worst_x = worst_x.max(ex).max(ep);
        let (pf, pp) = (fused.filter().covariance(), plain.filter().covariance());
        assert_eq!(pf, &pf.transpose(), "step {k}: fused P exactly symmetric");
        worst_p = worst_p.max((pf - pp).amax() / pp.amax());
        if let (Some(a), Some(b)) = (nis(&sf), nis(&sp)) {
            worst_nis = worst_nis.max((a - b).abs() / a.abs().max(1e-300));
        }
        if k % 100 == 99 {
            println!("step {k}: state {worst_x:.2e}, P {worst_p:.2e}, NIS {worst_nis:.2e}");
        }
    }
    assert_eq!(fused.filter().stats(), plain.filter().stats());
    assert_eq!(fused.filter().gated_updates(), plain.filter().gated_updates());
    assert_eq!(fused.filter().gate_reopened(), plain.filter().gate_reopened());
    (
        worst_x,
        worst_p,
        worst_nis,
        fused.filter().gated_updates(),
        fused.filter().stats().skipped_measurements,
    )
}

#[test]
fn paper_fused_step_equals_the_separate_steps() {
    let (x, p, nis, gated, skipped) = compare(EstimatorSettings::paper());
    println!("paper: worst state {x:.2e}, P {p:.2e}, NIS {nis:.2e}; gated {gated}, skipped {skipped}");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
    assert!(x <= TOL && p <= TOL && nis <= TOL, "state {x:e}, P {p:e}, NIS {nis:e}");
}

#[test]
fn stabilised_fused_step_equals_the_separate_steps() {
    let (x, p, nis, gated, skipped) = compare(EstimatorSettings::stabilised());
    println!("stabilised: worst state {x:.2e}, P {p:.2e}, NIS {nis:.2e}; gated {gated}, skipped {skipped}");
    assert_eq!(skipped, 9, "NaN samples 0, 89, …, 712");
    assert!(gated >= 1, "the outliers are gated");
    assert!(x <= TOL && p <= TOL && nis <= TOL, "state {x:e}, P {p:e}, NIS {nis:e}");
}
