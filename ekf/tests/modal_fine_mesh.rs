//! The modal back end on the finest mesh of the `ekf_step` bench: the paper
//! rotor refined to 128 elements (`n = 1,034`), in the coordinates of
//! `rotor_model::block_diagonalize` (two blocks of 301 states, cond(T) about
//! 630), `R = 1e-12 m²` (`ekf::samples::ModalRotorProblem`). Run with
//! `--release`.
//!
//! Until session 11 the fused step took `U = P⁻ Hᵀ` from the old `P`
//! (`Λ (P Λᵀ Hᵀ) + …`), algebraically equal to the product with the `P⁻`
//! its sweep formed, but on the rows of the 301-state blocks different
//! from it by about 1e-9 of `U` (the cancellation in those blocks of `Λ`);
//! the Joseph form does not forgive a `U` that is not that of its `P⁻`,
//! and on the AVX-512 machine of session 10 the filter lost positive
//! definiteness at step 5 (`S` not positive definite, pivot 3). Asserted:
//! `STEPS` steps all updated, and the fused step the same bits as the
//! separate predict and update at every step.

use ekf::samples::{ImplicitForm, ModalRotorProblem, implicit_rotor_problem, simulate_implicit};
use ekf::{Ekf, LuKind, ModalBackend, StepStatus};
mod common;
use common::{Unfused, bits};

const STEPS: usize = 60;

#[test]
fn modal_filter_at_128_elements_stays_positive_definite() {
    let problem = implicit_rotor_problem(16, ImplicitForm::Sparse, LuKind::Auto, 1).unwrap();
    let (_, zs) = simulate_implicit(&problem, 64, 2);
    let (process, measurement, setup) = ModalRotorProblem::new(&problem, 16, &Default::default()).unwrap();
    let mut fused = Ekf::new(
        process.clone(),
        measurement.clone(),
        setup.clone(),
        ModalBackend::default(),
    )
    .unwrap();
    let mut separate = Ekf::new(process, measurement, setup, Unfused::default()).unwrap();
    for k in 0..STEPS {
        let z = &zs[k % zs.len()];
        let (a, b) = (fused.step(z).unwrap(), separate.step(z).unwrap());
        assert!(matches!(a, StepStatus::Updated { .. }), "fused, step {}: {a:?}", k + 1);
        assert!(
            matches!(b, StepStatus::Updated { .. }),
            "separate, step {}: {b:?}",
            k + 1
        );
        assert_eq!(
            bits(fused.covariance()),
            bits(separate.covariance()),
            "step {}: P",
            k + 1
        );
        assert_eq!(bits(fused.state()), bits(separate.state()), "step {}: state", k + 1);
    }
    assert_eq!(fused.stats(), separate.stats());
}
