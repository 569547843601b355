//! `ProcessModel::jacobian_pairs`: a low-rank Jacobian whose model says it
//! wrote only its first `k` pairs. A wrapper declares 3 more pairs than the
//! modal sample model (`ekf::samples::ModalRotorProblem`) and fills them
//! with NaN: every back end must give the wrapped model's filter bit for
//! bit (the NaN pairs are never read), and a model that claims more pairs
//! than it declared gets a typed error.

use ekf::samples::{ImplicitForm, ModalRotorProblem, implicit_rotor_problem, simulate_implicit};
use ekf::{
    Backend, DenseNalgebra, Ekf, EkfError, JacobianStructure, LuKind, ModalBackend, ProcessModel, StepStatus,
    StructuredFaer,
};
use nalgebra::{DMatrix, DVector};
mod common;
use common::bits;

/// Pairs the wrapper declares beyond the inner model's.
const EXTRA: usize = 3;

#[derive(Clone)]
struct Padded {
    inner: ModalRotorProblem,
    /// What `jacobian_pairs` reports: `None` for the inner model's pairs.
    claim: Option<usize>,
    buf: DMatrix<f64>,
}

impl Padded {
    fn inner_rank(&self) -> usize {
        match self.inner.jacobian_structure() {
            JacobianStructure::BlockLowRank { rank, .. } => rank,
            other => panic!("the modal sample is block low-rank, not {other:?}"),
        }
    }
}

impl ProcessModel for Padded {
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    fn jacobian_structure(&self) -> JacobianStructure {
        match self.inner.jacobian_structure() {
            JacobianStructure::BlockLowRank { base, rank } => JacobianStructure::BlockLowRank {
                base,
                rank: rank + EXTRA,
            },
            other => other,
        }
    }

    fn propagate(&mut self, step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        self.inner.propagate(step, x, x_next);
    }

    /// The inner `[L | R]` at columns `0 .. r` and `r + EXTRA ..`, NaN in
    /// the pairs after them.
    fn jacobian(&mut self, step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        let (n, r) = (x.len(), self.inner_rank());
        self.buf.resize_mut(n, 2 * r, 0.0);
        self.buf.fill(0.0);
        self.inner.jacobian(step, x, &mut self.buf);
        values.fill(f64::NAN);
        let wide = r + EXTRA;
        values.columns_mut(0, r).copy_from(&self.buf.columns(0, r));
        values.columns_mut(wide, r).copy_from(&self.buf.columns(r, r));
    }

    fn jacobian_writes_all(&self) -> bool {
        true
    }

    fn jacobian_pairs(&self) -> Option<usize> {
        Some(self.claim.unwrap_or_else(|| self.inner_rank()))
    }
}

fn same_filter<B: Backend + Default>() {
    let problem = implicit_rotor_problem(1, ImplicitForm::Sparse, LuKind::Auto, 1).unwrap();
    let (_, zs) = simulate_implicit(&problem, 30, 2);
    let (process, measurement, setup) = ModalRotorProblem::new(&problem, 1, &Default::default()).unwrap();
    let padded = Padded {
        inner: process.clone(),
        claim: None,
        buf: DMatrix::zeros(0, 0),
    };
    let mut plain = Ekf::new(process, measurement.clone(), setup.clone(), B::default()).unwrap();
    let mut wide = Ekf::new(padded, measurement, setup, B::default()).unwrap();
    for (k, z) in zs.iter().enumerate() {
        let (a, b) = (plain.step(z).unwrap(), wide.step(z).unwrap());
        assert!(matches!(a, StepStatus::Updated { .. }), "step {k}: {a:?}");
        assert_eq!(a, b, "step {k}: status");
        assert_eq!(bits(plain.covariance()), bits(wide.covariance()), "step {k}: P");
        assert_eq!(bits(plain.state()), bits(wide.state()), "step {k}: state");
    }
}

#[test]
fn pairs_after_the_used_ones_are_not_read_modal() {
    same_filter::<ModalBackend>();
}

#[test]
fn pairs_after_the_used_ones_are_not_read_dense() {
    same_filter::<DenseNalgebra>();
}

#[test]
fn pairs_after_the_used_ones_are_not_read_structured() {
    same_filter::<StructuredFaer>();
}

#[test]
fn more_pairs_than_declared_is_a_typed_error() {
    let problem = implicit_rotor_problem(1, ImplicitForm::Sparse, LuKind::Auto, 1).unwrap();
    let (_, zs) = simulate_implicit(&problem, 2, 2);
    let (process, measurement, setup) = ModalRotorProblem::new(&problem, 1, &Default::default()).unwrap();
    let mut padded = Padded {
        inner: process,
        claim: None,
        buf: DMatrix::zeros(0, 0),
    };
    let rank = padded.inner_rank() + EXTRA;
    padded.claim = Some(rank + 1);
    let mut filter = Ekf::new(padded, measurement, setup, ModalBackend::default()).unwrap();
    match filter.step(&zs[0]) {
        Err(EkfError::TooManyPairs { used, rank: declared }) => {
            assert_eq!((used, declared), (rank + 1, rank));
        }
        other => panic!("expected TooManyPairs, got {other:?}"),
    }
    let message = EkfError::TooManyPairs { used: 9, rank: 8 }.to_string();
    assert!(
        message.contains('9') && message.contains("declared rank 8"),
        "{message}"
    );
}
