//! The contact-force estimator on the paper's rotor: its structure (state
//! size, sensor indices, Jacobian declaration), bad input and non-finite
//! measurements.

use ekf::{
    ContactForceEstimator, DenseNalgebra, EkfError, EstimatorSettings, JacobianStructure, ProcessModel, Stats,
    StepStatus, StructuredFaer,
};
use rotor_model::{Rotor, presets};

fn rotor() -> Rotor {
    Rotor::new(presets::paper()).unwrap()
}

#[test]
fn paper_configuration_has_the_papers_structure() {
    let est = ContactForceEstimator::new(&rotor(), EstimatorSettings::paper(), StructuredFaer::default()).unwrap();
    let f = est.filter();
    // ζ ∈ R⁷⁴ (eq. 18); C selects y2, x2, y8, x8 (eq. 32, zero-based 4, 5, 28, 29).
    assert_eq!(f.state().len(), 74);
    assert_eq!(f.measurement().indices(), &[4, 5, 28, 29]);
    assert_eq!(est.channels(), &["y2", "x2", "y8", "x8"]);
    // Eq. (20): blockdiag(A_d, I₂) plus a correction in the columns of
    // y5, x5, k_s, μ (one-based 17, 18, 73, 74).
    match f.process().jacobian_structure() {
        JacobianStructure::BasePlusColumns { base, columns } => {
            assert_eq!(columns, vec![16, 17, 72, 73]);
            let a_d = rotor().discretize(1e-3).unwrap().phi;
            let err = (base.view((0, 0), (72, 72)) - &a_d).amax();
            assert!(err <= 1e-12 * a_d.amax());
            assert_eq!(base[(72, 72)], 1.0);
            assert_eq!(base[(73, 73)], 1.0);
        }
        other => panic!("{other:?}"),
    }
    // ζ̂₀ = 0, P0 = 1e-4 I, Q = diag(σ_η², σ_ks² = 1e4, σ_μ² = 1e4).
    assert!(f.state().iter().all(|&v| v == 0.0));
    assert_eq!(f.covariance(), &(nalgebra::DMatrix::identity(74, 74) * 1e-4));
    assert_eq!(f.bounds(), &[]);
}

#[test]
fn stabilised_configuration_declares_a_dense_jacobian_and_bounds() {
    let est = ContactForceEstimator::new(&rotor(), EstimatorSettings::stabilised(), StructuredFaer::default()).unwrap();
    assert_eq!(est.filter().process().jacobian_structure(), JacobianStructure::Dense);
    let b = est.filter().bounds();
    assert_eq!(b.len(), 2);
    assert_eq!((b[0].index, b[0].lower, b[0].upper), (72, 0.0, 100.0));
    assert_eq!((b[1].index, b[1].lower, b[1].upper), (73, 0.0, 2.0));
}

#[test]
fn bad_settings_are_typed_errors() {
    let r = rotor();
    let mut s = EstimatorSettings::stabilised();
    s.sensor_nodes = vec![2, 12];
    assert_eq!(
        ContactForceEstimator::new(&r, s, DenseNalgebra::default()).map(|_| ()),
        Err(EkfError::BadSetting {
            name: "sensor_nodes[1]".into(),
            value: "12".into(),
            reason: "an existing node of the rotor (1-based)"
        })
    );
    let mut s = EstimatorSettings::paper();
    s.sigma_ks = -100.0;
    assert_eq!(
        ContactForceEstimator::new(&r, s, DenseNalgebra::default()).map(|_| ()),
        Err(EkfError::NonPositiveSigma {
            name: "sigma_ks",
            index: 0,
            value: -100.0
        })
    );
    let mut s = EstimatorSettings::paper();
    s.sample_time = 0.0;
    assert!(matches!(
        ContactForceEstimator::new(&r, s, DenseNalgebra::default()),
        Err(EkfError::BadSetting { name, .. }) if name == "sample_time"
    ));
    let mut cfg = presets::paper();
    cfg.contacts.clear();
    let no_contact = Rotor::new(cfg).unwrap();
    assert!(matches!(
        ContactForceEstimator::new(&no_contact, EstimatorSettings::paper(), DenseNalgebra::default()),
        Err(EkfError::BadSetting { name, .. }) if name == "rotor.contacts"
    ));
}

#[test]
fn wrong_and_non_finite_measurements() {
    let mut est =
        ContactForceEstimator::new(&rotor(), EstimatorSettings::stabilised(), StructuredFaer::default()).unwrap();
    assert!(matches!(est.step(&[0.0; 4]).unwrap(), StepStatus::Updated { .. }));
    assert_eq!(
        est.step(&[0.0; 3]),
        Err(EkfError::DimensionMismatch {
            what: "measurement z",
            expected: (4, 1),
            got: (3, 1)
        })
    );
    assert_eq!(
        est.step(&[0.0, f64::INFINITY, 0.0, 0.0]).unwrap(),
        StepStatus::MeasurementSkipped {
            index: 1,
            value: f64::INFINITY
        }
    );
    assert!(matches!(est.step(&[0.0; 4]).unwrap(), StepStatus::Updated { .. }));
    // The wrongly sized call changed nothing.
    assert_eq!(
        est.filter().stats(),
        Stats {
            predictions: 3,
            updates: 2,
            skipped_measurements: 1,
            clamped_entries: 0
        }
    );
    assert!((est.time() - 3e-3).abs() < 1e-15);
}
