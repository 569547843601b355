//! The generic test suite: every test runs on every back end (dense
//! nalgebra, dense faer, structured faer, structured nalgebra).

mod common;

use common::{FORMS, MEAS, MeasKind, Textbook, build, rel_mat, rel_vec};
use ekf::samples::{BilinearProcess, JacobianForm, mesh_sized_problem, random_problem, simulate};
use ekf::{
    Backend, DenseFaer, DenseNalgebra, Divergence, Ekf, EkfError, FilterSetup, JacobianStructure, LinearMeasurement,
    ProcessModel, SelectionMeasurement, SparseFaer, Stage, Stats, StepStatus, StructuredFaer, StructuredNalgebra,
    isotropic_covariance,
};
use nalgebra::{DMatrix, DVector};

/// Agreement with the independent textbook EKF, after every predict and
/// every update, on the 74-state mesh-shaped problem, for both Jacobian and
/// both measurement declarations.
fn matches_textbook<B: Backend + Default>() {
    let problem = mesh_sized_problem(8, JacobianForm::Dense, 11);
    let (_, zs) = simulate(&problem, 40, 12);
    for form in FORMS {
        for kind in MEAS {
            let mut filter = build::<B>(&problem, form, kind);
            let mut reference = Textbook::new(&problem);
            for (k, z) in zs.iter().enumerate() {
                assert_eq!(filter.predict().unwrap(), StepStatus::Predicted);
                reference.predict();
                let ex = rel_vec(filter.state(), &reference.x);
                let ep = rel_mat(filter.covariance(), &reference.p);
                assert!(
                    ex <= 1e-12 && ep <= 1e-12,
                    "step {k} predict {form:?} {kind:?}: {ex:e} {ep:e}"
                );
                let StepStatus::Updated { nis } = filter.update(z).unwrap() else {
                    panic!("update failed");
                };
                let nis_ref = reference.update(z);
                let ex = rel_vec(filter.state(), &reference.x);
                let ep = rel_mat(filter.covariance(), &reference.p);
                assert!(
                    ex <= 1e-12 && ep <= 1e-12,
                    "step {k} update {form:?} {kind:?}: {ex:e} {ep:e}"
                );
                assert!((nis - nis_ref).abs() <= 1e-12 * nis_ref, "nis {nis} vs {nis_ref}");
            }
            assert_eq!(
                filter.stats(),
                Stats {
                    predictions: 40,
                    updates: 40,
                    skipped_measurements: 0,
                    clamped_entries: 0
                }
            );
            assert_eq!(filter.step_index(), 40);
        }
    }
}

/// Scalar random walk `x_{k+1} = x_k + w`, `z = x + v`: the prior variance
/// converges to the positive root of `P² - q P - q r = 0`, the posterior to
/// `P r / (P + r)`, and with a constant measurement `c` the estimate to `c`.
fn scalar_random_walk_reaches_riccati_fixed_point<B: Backend + Default>() {
    let (q, r, c) = (0.3, 2.0, 1.75);
    let process = BilinearProcess::new(DMatrix::identity(1, 1), vec![], JacobianForm::Dense);
    let setup = FilterSetup {
        x0: DVector::from_element(1, -4.0),
        p0: DMatrix::from_element(1, 1, 10.0),
        q: DMatrix::from_element(1, 1, q),
        r: DMatrix::from_element(1, 1, r),
    };
    let mut filter = Ekf::new(process, SelectionMeasurement::new(1, vec![0]), setup, B::default()).unwrap();
    for _ in 0..299 {
        filter.step(&[c]).unwrap();
    }
    filter.predict().unwrap();
    let prior = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
    let got = filter.covariance()[(0, 0)];
    assert!((got - prior).abs() <= 1e-12 * prior, "prior {got} vs {prior}");
    filter.update(&[c]).unwrap();
    let post = prior * r / (prior + r);
    let got = filter.covariance()[(0, 0)];
    assert!((got - post).abs() <= 1e-12 * post, "posterior {got} vs {post}");
    let gain = filter.gain().unwrap()[(0, 0)];
    assert!((gain - prior / (prior + r)).abs() <= 1e-12);
    assert!((filter.state()[0] - c).abs() <= 1e-12 * c);
}

/// "Symmetrise P after each step": exactly, bit for bit.
fn covariance_exactly_symmetric<B: Backend + Default>() {
    let problem = mesh_sized_problem(8, JacobianForm::Dense, 21);
    let (_, zs) = simulate(&problem, 10, 22);
    for form in FORMS {
        for kind in MEAS {
            let mut filter = build::<B>(&problem, form, kind);
            for z in &zs {
                filter.predict().unwrap();
                assert_eq!(filter.covariance(), &filter.covariance().transpose());
                filter.update(z).unwrap();
                assert_eq!(filter.covariance(), &filter.covariance().transpose());
            }
        }
    }
}

fn non_finite_measurement_skips_update<B: Backend + Default>() {
    let problem = mesh_sized_problem(8, JacobianForm::Dense, 31);
    let (_, zs) = simulate(&problem, 5, 32);
    let mut filter = build::<B>(&problem, JacobianForm::BasePlusColumns, MeasKind::Selection);
    for z in &zs[..3] {
        assert!(matches!(filter.step(z).unwrap(), StepStatus::Updated { .. }));
    }
    filter.predict().unwrap();
    let (x, p) = (filter.state().clone(), filter.covariance().clone());
    let mut bad = zs[3].clone();
    bad[2] = f64::NAN;
    let status = filter.update(&bad).unwrap();
    assert!(matches!(status, StepStatus::MeasurementSkipped { index: 2, value } if value.is_nan()));
    assert_eq!(filter.state(), &x);
    assert_eq!(filter.covariance(), &p);
    assert_eq!(filter.innovation(), None);
    assert_eq!(filter.nis(), None);
    assert_eq!(filter.divergence(), None);
    let mut inf = zs[4].clone();
    inf[0] = f64::NEG_INFINITY;
    assert_eq!(
        filter.step(&inf).unwrap(),
        StepStatus::MeasurementSkipped {
            index: 0,
            value: f64::NEG_INFINITY
        }
    );
    assert!(matches!(filter.step(&zs[4]).unwrap(), StepStatus::Updated { .. }));
    assert_eq!(
        filter.stats(),
        Stats {
            predictions: 6,
            updates: 4,
            skipped_measurements: 2,
            clamped_entries: 0
        }
    );
}

/// Wraps a process model and makes `x_next[index]` NaN at one step.
struct NanAt {
    inner: BilinearProcess,
    step: u64,
    index: usize,
}

impl ProcessModel for NanAt {
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    fn jacobian_structure(&self) -> JacobianStructure {
        self.inner.jacobian_structure()
    }
    fn propagate(&mut self, step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        self.inner.propagate(step, x, x_next);
        if step == self.step {
            x_next[self.index] = f64::NAN;
        }
    }
    fn jacobian(&mut self, step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        self.inner.jacobian(step, x, values);
    }
}

fn non_finite_state_is_divergence<B: Backend + Default>() {
    let problem = mesh_sized_problem(8, JacobianForm::BasePlusColumns, 41);
    let (_, zs) = simulate(&problem, 6, 42);
    let process = NanAt {
        inner: problem.process.clone(),
        step: 3,
        index: 5,
    };
    let mut filter = Ekf::new(
        process,
        SelectionMeasurement::new(74, problem.measured.clone()),
        problem.setup.clone(),
        B::default(),
    )
    .unwrap();
    for z in &zs[..3] {
        assert!(matches!(filter.step(z).unwrap(), StepStatus::Updated { .. }));
    }
    let (x, p) = (filter.state().clone(), filter.covariance().clone());
    let status = filter.step(&zs[3]).unwrap();
    let expected = Divergence::NonFiniteState {
        step: 3,
        stage: Stage::Predict,
        index: 5,
        value: f64::NAN,
    };
    match &status {
        StepStatus::Diverged(Divergence::NonFiniteState {
            step: 3,
            stage: Stage::Predict,
            index: 5,
            value,
        }) => {
            assert!(value.is_nan());
        }
        other => panic!("expected {expected:?}, got {other:?}"),
    }
    // The last finite estimate is kept; later calls report the same outcome.
    assert_eq!(filter.state(), &x);
    assert_eq!(filter.covariance(), &p);
    assert_eq!(filter.step_index(), 3);
    for _ in 0..2 {
        assert!(matches!(
            filter.step(&zs[4]).unwrap(),
            StepStatus::Diverged(Divergence::NonFiniteState { step: 3, .. })
        ));
        assert!(matches!(filter.update(&zs[4]).unwrap(), StepStatus::Diverged(_)));
    }
    assert!(filter.divergence().is_some());
    assert_eq!(
        filter.stats(),
        Stats {
            predictions: 3,
            updates: 3,
            skipped_measurements: 0,
            clamped_entries: 0
        }
    );
}

fn overflowing_covariance_is_divergence<B: Backend + Default>() {
    let process = BilinearProcess::new(DMatrix::from_element(1, 1, 1e200), vec![], JacobianForm::Dense);
    let setup = FilterSetup {
        x0: DVector::zeros(1),
        p0: DMatrix::identity(1, 1),
        q: DMatrix::zeros(1, 1),
        r: DMatrix::identity(1, 1),
    };
    let mut filter = Ekf::new(process, SelectionMeasurement::new(1, vec![0]), setup, B::default()).unwrap();
    assert_eq!(
        filter.step(&[0.0]).unwrap(),
        StepStatus::Diverged(Divergence::NonFiniteCovariance {
            step: 0,
            stage: Stage::Predict,
            row: 0,
            col: 0,
            value: f64::INFINITY
        })
    );
    assert_eq!(filter.covariance(), &DMatrix::identity(1, 1));
    assert_eq!(filter.stats(), Stats::default());
}

/// `P₀` indefinite by one rounding unit (accepted: within the PSD
/// tolerance), measured along its null direction: `S = H P Hᵀ + R < 0`.
fn indefinite_innovation_covariance_is_divergence<B: Backend + Default>() {
    let delta = f64::EPSILON * 4.0; // 2^-50, so 1 + δ is exact
    let p0 = DMatrix::from_row_slice(2, 2, &[1.0, 1.0 + delta, 1.0 + delta, 1.0]);
    let r = 1e-16;
    let setup = FilterSetup {
        x0: DVector::zeros(2),
        p0: p0.clone(),
        q: DMatrix::zeros(2, 2),
        r: DMatrix::from_element(1, 1, r),
    };
    let process = BilinearProcess::new(DMatrix::identity(2, 2), vec![], JacobianForm::Dense);
    let h = LinearMeasurement::new(DMatrix::from_row_slice(1, 2, &[1.0, -1.0]));
    let mut filter = Ekf::new(process, h, setup, B::default()).unwrap();
    let status = filter.step(&[0.0]).unwrap();
    let want = -2.0 * delta + r;
    match status {
        StepStatus::Diverged(Divergence::InnovationCovarianceNotPositiveDefinite {
            step: 1,
            pivot: 0,
            value,
        }) => {
            assert!(value < 0.0);
            assert!((value - want).abs() <= 1e-31, "{value:e} vs {want:e}");
        }
        other => panic!("unexpected {other:?}"),
    }
    assert_eq!(filter.covariance(), &p0);
    assert_eq!(
        filter.stats(),
        Stats {
            predictions: 1,
            updates: 0,
            skipped_measurements: 0,
            clamped_entries: 0
        }
    );
}

/// On a correctly specified linear-Gaussian problem the NIS is χ²(m): its
/// mean over N steps is m within 4 standard deviations `√(2m/N)` (seeded,
/// so deterministic). Each NIS also equals `νᵀ S⁻¹ ν` from the reported
/// innovation and S.
fn nis_is_chi_square<B: Backend + Default>() {
    let measured = vec![0, 3, 7, 12];
    let m = measured.len() as f64;
    let problem = random_problem(20, measured, &[], 0.0, JacobianForm::Dense, 51);
    let steps = 4000;
    let (_, zs) = simulate(&problem, steps, 52);
    let mut filter = build::<B>(&problem, JacobianForm::Dense, MeasKind::Selection);
    let mut sum = 0.0;
    for z in &zs {
        let StepStatus::Updated { nis } = filter.step(z).unwrap() else {
            panic!()
        };
        let nu = filter.innovation().unwrap();
        let s_inv = filter.innovation_covariance().unwrap().clone().try_inverse().unwrap();
        let direct = (nu.transpose() * s_inv * nu)[(0, 0)];
        assert!((nis - direct).abs() <= 1e-12 * direct.max(1e-3));
        assert_eq!(filter.nis(), Some(nis));
        sum += nis;
    }
    let mean = sum / steps as f64;
    let band = 4.0 * (2.0 * m / steps as f64).sqrt();
    assert!((mean - m).abs() <= band, "mean NIS {mean} not within {m} ± {band}");
}

fn bad_input_is_rejected<B: Backend + Default>() {
    let problem = mesh_sized_problem(8, JacobianForm::BasePlusColumns, 61);
    let n = 74;
    let sel = || SelectionMeasurement::new(n, problem.measured.clone());
    let try_setup = |setup: FilterSetup| Ekf::new(problem.process.clone(), sel(), setup, B::default()).map(|_| ());
    let good = problem.setup.clone();

    let mut s = good.clone();
    s.x0 = DVector::zeros(73);
    assert_eq!(
        try_setup(s),
        Err(EkfError::DimensionMismatch {
            what: "x0",
            expected: (74, 1),
            got: (73, 1)
        })
    );
    let mut s = good.clone();
    s.x0[9] = f64::NAN;
    assert!(matches!(
        try_setup(s),
        Err(EkfError::NonFinite {
            name: "x0",
            row: 9,
            col: 0,
            ..
        })
    ));
    let mut s = good.clone();
    s.p0 = DMatrix::identity(74, 73);
    assert!(matches!(
        try_setup(s),
        Err(EkfError::DimensionMismatch { what: "P0", .. })
    ));
    let mut s = good.clone();
    s.q[(3, 10)] += 1e-3;
    assert!(matches!(
        try_setup(s),
        Err(EkfError::NotSymmetric {
            name: "Q",
            row: 10,
            col: 3,
            ..
        })
    ));
    let mut s = good.clone();
    s.q[(7, 7)] = -1.0;
    assert!(matches!(
        try_setup(s),
        Err(EkfError::NotPositiveSemidefinite { name: "Q", .. })
    ));
    let mut s = good.clone();
    s.p0 = -DMatrix::identity(74, 74);
    assert!(matches!(
        try_setup(s),
        Err(EkfError::NotPositiveSemidefinite { name: "P0", .. })
    ));
    let mut s = good.clone();
    s.r = DMatrix::from_element(4, 4, 1.0); // rank one
    assert!(matches!(
        try_setup(s),
        Err(EkfError::NotPositiveDefinite {
            name: "R",
            pivot: 1,
            ..
        })
    ));
    let mut s = good.clone();
    s.r = DMatrix::identity(3, 3);
    assert!(matches!(
        try_setup(s),
        Err(EkfError::DimensionMismatch {
            what: "R",
            expected: (4, 4),
            ..
        })
    ));
    assert_eq!(
        isotropic_covariance("sigma_r", 0.0, 4),
        Err(EkfError::NonPositiveSigma {
            name: "sigma_r",
            index: 0,
            value: 0.0
        })
    );

    // Structure errors.
    let out_of_range = SelectionMeasurement::new(n, vec![4, 5, 28, 74]);
    assert_eq!(
        Ekf::new(problem.process.clone(), out_of_range, good.clone(), B::default()).map(|_| ()),
        Err(EkfError::IndexOutOfRange {
            what: "measured state",
            index: 74,
            dim: 74
        })
    );
    let wrong_n = SelectionMeasurement::new(70, problem.measured.clone());
    assert!(matches!(
        Ekf::new(problem.process.clone(), wrong_n, good.clone(), B::default()).map(|_| ()),
        Err(EkfError::DimensionMismatch {
            what: "measurement model state dimension",
            ..
        })
    ));
    let mut bad_coupling = problem.process.couplings().to_vec();
    bad_coupling[0].j = 80;
    let bad_process = BilinearProcess::new(
        problem.process.base().clone(),
        bad_coupling,
        JacobianForm::BasePlusColumns,
    );
    assert_eq!(
        Ekf::new(bad_process, sel(), good.clone(), B::default()).map(|_| ()),
        Err(EkfError::IndexOutOfRange {
            what: "Jacobian correction column",
            index: 80,
            dim: 74
        })
    );
    let mut nan_base = problem.process.base().clone();
    nan_base[(1, 2)] = f64::INFINITY;
    let nan_process = BilinearProcess::new(nan_base, vec![], JacobianForm::BasePlusColumns);
    assert!(matches!(
        Ekf::new(nan_process, sel(), good.clone(), B::default()).map(|_| ()),
        Err(EkfError::NonFinite {
            name: "Jacobian base F0",
            row: 1,
            col: 2,
            ..
        })
    ));
    let empty = BilinearProcess::new(DMatrix::zeros(0, 0), vec![], JacobianForm::Dense);
    assert_eq!(
        Ekf::new(empty, SelectionMeasurement::new(0, vec![]), good.clone(), B::default()).map(|_| ()),
        Err(EkfError::ZeroDimension {
            what: "state dimension"
        })
    );

    // A wrongly sized measurement at run time is an error, not a panic.
    let mut filter = Ekf::new(problem.process.clone(), sel(), good, B::default()).unwrap();
    filter.predict().unwrap();
    assert_eq!(
        filter.update(&[0.0; 3]),
        Err(EkfError::DimensionMismatch {
            what: "measurement z",
            expected: (4, 1),
            got: (3, 1)
        })
    );
    // step() rejects it before predicting: nothing changes.
    let x = filter.state().clone();
    assert!(matches!(
        filter.step(&[0.0; 5]),
        Err(EkfError::DimensionMismatch {
            what: "measurement z",
            got: (5, 1),
            ..
        })
    ));
    assert_eq!(filter.state(), &x);
    assert_eq!(filter.step_index(), 1);
    assert_eq!(
        filter.stats(),
        Stats {
            predictions: 1,
            updates: 0,
            skipped_measurements: 0,
            clamped_entries: 0
        }
    );
}

macro_rules! suite {
    ($module:ident, $backend:ty) => {
        mod $module {
            use super::*;
            type B = $backend;
            #[test]
            fn matches_textbook_ekf_on_mesh_problem() {
                matches_textbook::<B>();
            }
            #[test]
            fn scalar_random_walk_reaches_riccati_fixed_point() {
                super::scalar_random_walk_reaches_riccati_fixed_point::<B>();
            }
            #[test]
            fn covariance_exactly_symmetric_after_every_step() {
                covariance_exactly_symmetric::<B>();
            }
            #[test]
            fn non_finite_measurement_skips_update() {
                super::non_finite_measurement_skips_update::<B>();
            }
            #[test]
            fn non_finite_state_is_divergence_not_panic() {
                non_finite_state_is_divergence::<B>();
            }
            #[test]
            fn overflowing_covariance_is_divergence_not_panic() {
                overflowing_covariance_is_divergence::<B>();
            }
            #[test]
            fn indefinite_innovation_covariance_is_divergence_not_panic() {
                indefinite_innovation_covariance_is_divergence::<B>();
            }
            #[test]
            fn nis_is_chi_square_on_consistent_problem() {
                nis_is_chi_square::<B>();
            }
            #[test]
            fn bad_input_is_rejected_with_typed_errors() {
                bad_input_is_rejected::<B>();
            }
        }
    };
}

suite!(dense_nalgebra, DenseNalgebra);
suite!(dense_faer, DenseFaer);
suite!(structured_faer, StructuredFaer);
suite!(structured_nalgebra, StructuredNalgebra);
// On these dense-Jacobian problems the sparse back end runs its structured
// fallback; its own path is tested in `sparse_implicit.rs`.
suite!(sparse_faer, SparseFaer);
