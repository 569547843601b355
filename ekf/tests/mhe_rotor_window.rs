//! The rotor MHE (`ekf::MovingHorizonEstimator`, issue 7) on truth runs of
//! the paper's rotor (Section 4).
//!
//! - Out of contact the window problem is linear and Gaussian, and its
//!   minimiser at the newest sample is the Kalman filter's estimate from
//!   the window's arrival (the EKF's estimate and covariance N samples
//!   back): with one force segment per sample (S = 1, so the window's
//!   process noise is the EKF's Q per sample), N = 1 and N = 10 equal the
//!   arrival EKF to a stated tolerance.
//! - On noise-free measurements the force error is the discretisation
//!   error of the force grid: it falls as the grid is refined (S = 1 → 4).
//! - A solver that cannot finish (iteration limit 1) falls back to the
//!   EKF's estimate, counted, without aborting.
//! - Settings: typed errors naming the field, TOML defaults and unknown keys.

use std::sync::OnceLock;

use ekf::scenario::{TruthRun, truth_run};
use ekf::{EkfError, EstimatorSettings, MheSettings, MovingHorizonEstimator};
use rotor_model::{Rotor, TruthSettings, presets};

fn rotor() -> Rotor {
    Rotor::new(presets::paper()).unwrap()
}

/// 0.3 s of the run-up, before the first contact (about 0.7 s), σ_r = 1 µm.
fn free_run() -> &'static TruthRun {
    static RUN: OnceLock<TruthRun> = OnceLock::new();
    RUN.get_or_init(|| {
        let s = EstimatorSettings::stabilised();
        truth_run(&rotor(), TruthSettings::default(), &s.sensor_nodes, 1e-6, 1e-3, 0.3, 7).unwrap()
    })
}

/// Relative difference of the window's state from the arrival EKF's, worst
/// over the run.
fn worst_difference_from_ekf(window: usize) -> f64 {
    let rotor = rotor();
    let mhe = MheSettings {
        window,
        force_substeps: 1,
        sigma_displacement: EstimatorSettings::stabilised().sigma_displacement,
        sigma_velocity: EstimatorSettings::stabilised().sigma_velocity,
        ..MheSettings::default()
    };
    let mut est = MovingHorizonEstimator::new(&rotor, EstimatorSettings::stabilised(), mhe).unwrap();
    let n = rotor.n_states();
    let mut worst = 0.0f64;
    for z in &free_run().measurements {
        est.step(z).unwrap();
        let eta = est.window_state().expect("a window estimate");
        let ekf = est.ekf().filter().state().rows(0, n).into_owned();
        worst = worst.max((eta - &ekf).norm() / ekf.norm());
    }
    let stats = est.stats();
    assert_eq!(stats.windows, 300);
    assert_eq!(stats.solved, 300);
    assert_eq!(stats.fallbacks, 0);
    assert_eq!(stats.contact_free, 300, "no force is free before the first contact");
    assert_eq!(stats.qp_solves, 0);
    worst
}

/// The tolerance: the EKF's transition is a product of 20 sub-step
/// exponentials, the window's one exponential over 1 ms, and the arrival
/// covariance spans 1e-14 … 1e-5; the filter with R = 1e-12 amplifies
/// rounding of that size (crate docs, "Accuracy"). Observed: 4.7e-10
/// (N = 1) and 1.2e-9 (N = 10).
#[test]
fn one_sample_window_out_of_contact_equals_the_ekf_update() {
    let worst = worst_difference_from_ekf(1);
    println!("N = 1: worst relative difference {worst:e}");
    assert!(worst <= 1e-8, "{worst:e}");
}

#[test]
fn ten_sample_window_out_of_contact_equals_the_kalman_filter() {
    let worst = worst_difference_from_ekf(10);
    println!("N = 10: worst relative difference {worst:e}");
    assert!(worst <= 1e-8, "{worst:e}");
}

/// 1.1 s with noise-free sensors (σ = 1e-15 m in the data; the estimators
/// still weight with σ_r = 1 µm): median of eq. (44)–(45) over the samples
/// with |F| > 5000 N, and the number of estimates with a negative normal
/// force.
fn noise_free_errors(force_substeps: usize) -> (f64, usize, u64) {
    static RUN: OnceLock<TruthRun> = OnceLock::new();
    let rotor = rotor();
    let run = RUN.get_or_init(|| {
        let s = EstimatorSettings::stabilised();
        truth_run(&rotor, TruthSettings::default(), &s.sensor_nodes, 1e-15, 1e-3, 1.1, 1).unwrap()
    });
    let mhe = MheSettings {
        force_substeps,
        ..MheSettings::default()
    };
    let mut est = MovingHorizonEstimator::new(&rotor, EstimatorSettings::stabilised(), mhe).unwrap();
    let mut errors = Vec::new();
    let mut negative = 0;
    for (z, t) in run.measurements.iter().zip(&run.truth) {
        est.step(z).unwrap();
        let c = est.contact_estimates()[0];
        let eta = est.window_state().expect("window estimate");
        let (y, x) = (eta[16], eta[17]);
        if -(c.fy * y + c.fx * x) < 0.0 {
            negative += 1;
        }
        for (e, f) in [(c.fy, t.fy), (c.fx, t.fx)] {
            if f.abs() > 5000.0 {
                errors.push((e - f).abs() / f.abs() * 100.0);
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    assert!(errors.len() > 200, "{} samples above 5000 N", errors.len());
    (errors[errors.len() / 2], negative, est.stats().fallbacks)
}

/// The contact mode of k̄ = 10⁹ N/m (about 700 Hz) is above the Nyquist
/// frequency of 1 ms, so one linear force segment per sample misrepresents
/// the force. On noise-free data the error is that discretisation error:
/// it falls as the force grid is refined (observed: S = 1: 4.14 %, S = 4:
/// 0.55 %, S = 8: 0.37 %; from 4 to 8 less than the h² of the linear hold,
/// so another error, not separated here, starts to show), and no estimate
/// has a negative normal force.
#[test]
fn noise_free_force_error_falls_with_the_force_grid() {
    let (coarse, neg_coarse, fb_coarse) = noise_free_errors(1);
    let (fine, neg_fine, fb_fine) = noise_free_errors(4);
    let (finer, neg_finer, fb_finer) = noise_free_errors(8);
    println!("noise-free median |F| > 5000 N: S = 1: {coarse:.3} %, S = 4: {fine:.3} %, S = 8: {finer:.3} %");
    assert_eq!((neg_coarse, neg_fine, neg_finer), (0, 0, 0));
    assert_eq!((fb_coarse, fb_fine, fb_finer), (0, 0, 0));
    assert!(fine < 0.25 * coarse, "S = 4: {fine} %, S = 1: {coarse} %");
    assert!(finer < fine, "S = 8: {finer} %, S = 4: {fine} %");
    assert!(finer < 0.5, "S = 8: {finer} %");
}

/// clarabel stopped after one iteration never reports `Solved`: every
/// window with a free force falls back to the EKF's estimate, exactly, and
/// the run goes on.
#[test]
fn solver_failures_fall_back_to_the_ekf_and_are_counted() {
    let rotor = rotor();
    let s = EstimatorSettings::stabilised();
    let run = truth_run(&rotor, TruthSettings::default(), &s.sensor_nodes, 1e-6, 1e-3, 0.8, 3).unwrap();
    let mhe = MheSettings {
        max_solver_iterations: 1,
        ..MheSettings::default()
    };
    let mut est = MovingHorizonEstimator::new(&rotor, s, mhe).unwrap();
    for z in &run.measurements {
        est.step(z).unwrap();
        if !est.window_estimate() {
            assert_eq!(est.contact_estimates(), est.ekf().contact_estimates());
        }
    }
    let st = est.stats();
    assert_eq!(st.windows, 800);
    assert!(st.qp_solves > 0, "the run reaches the contact");
    assert_eq!(st.fallbacks, st.qp_solves, "{st:?}");
    assert_eq!(st.solved + st.fallbacks, st.windows);
    assert_eq!(st.solved, st.contact_free);
    assert_eq!(st.rebuilds + st.data_updates, st.qp_solves);
}

#[test]
fn settings_are_validated_and_read_from_toml() {
    assert_eq!(MheSettings::default().validate(), Ok(()));
    let cases: [(&str, MheSettings); 5] = [
        (
            "mhe.window",
            MheSettings {
                window: 0,
                ..MheSettings::default()
            },
        ),
        (
            "mhe.force_substeps",
            MheSettings {
                force_substeps: 21,
                ..MheSettings::default()
            },
        ),
        (
            "mhe.sigma_law",
            MheSettings {
                sigma_law: -1.0,
                ..MheSettings::default()
            },
        ),
        (
            "mhe.contact_margin",
            MheSettings {
                contact_margin: f64::NAN,
                ..MheSettings::default()
            },
        ),
        (
            "mhe.sigma_velocity",
            MheSettings {
                sigma_velocity: 0.0,
                ..MheSettings::default()
            },
        ),
    ];
    for (field, s) in cases {
        match s.validate() {
            Err(EkfError::BadSetting { name, .. }) => assert_eq!(name, field),
            other => panic!("{field}: {other:?}"),
        }
        assert!(matches!(
            MovingHorizonEstimator::new(&rotor(), EstimatorSettings::stabilised(), s),
            Err(EkfError::BadSetting { .. })
        ));
    }
    let s = MheSettings::from_toml_str("window = 20\nsigma_law = inf\n").unwrap();
    assert_eq!(s.window, 20);
    assert!(s.sigma_law.is_infinite());
    assert_eq!(s.force_substeps, MheSettings::default().force_substeps);
    assert!(matches!(
        MheSettings::from_toml_str("windw = 20\n"),
        Err(EkfError::Toml(_))
    ));
    let d = MheSettings::default();
    assert_eq!(MheSettings::from_toml_str(&d.to_toml_string()), Ok(d));
}

/// The window is written on the physical state: modal filter coordinates
/// are refused with an error naming the field, not run with a wrong state.
#[test]
fn modal_coordinates_are_refused() {
    let settings = EstimatorSettings {
        coordinates: ekf::Coordinates::Modal,
        ..EstimatorSettings::stabilised()
    };
    match MovingHorizonEstimator::new(&rotor(), settings, MheSettings::default()) {
        Err(EkfError::BadSetting { name, value, .. }) => {
            assert_eq!(name, "coordinates");
            assert_eq!(value, "modal");
        }
        other => panic!("expected a BadSetting for coordinates, got {:?}", other.map(|_| ())),
    }
}
