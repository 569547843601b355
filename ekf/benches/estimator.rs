//! The contact-force estimator on the paper's rotor (74 states): the first
//! second of the forward-whirl run-up (1000 samples at 1 ms, 340 ms of
//! them rubbing), per configuration. Divide by 1000 for the cost of a
//! sample; the real-time budget is 1 ms. The truth run is made once,
//! outside the measurement.
//!
//! The group `estimator_step` times single steps in contact (from sample
//! 700 on), per configuration and back end: the figure compared with
//! filterpy in `docs/performance.md`. `modal/<configuration>` is the same
//! filter with `coordinates = "modal"` on `ModalBackend`.
//!
//! `cargo bench -p ekf --bench estimator`

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ekf::scenario::TruthRun;
use ekf::scenario::{run_estimator, truth_run};
use ekf::{
    Backend, ContactForceEstimator, Coordinates, DenseFaer, DenseNalgebra, EstimatorSettings, ModalBackend,
    StructuredFaer,
};
use rotor_model::{Rotor, TruthSettings, presets};

fn bench_estimator(c: &mut Criterion) {
    let rotor = Rotor::new(presets::paper()).expect("paper rotor");
    let run = truth_run(&rotor, TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 1.0, 1).expect("truth");
    let mut group = c.benchmark_group("estimator_first_second");
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2))
        .sample_size(10);
    for (name, settings) in [
        ("paper", EstimatorSettings::paper()),
        ("stabilised", EstimatorSettings::stabilised()),
    ] {
        group.bench_function(BenchmarkId::new("structured-faer", name), |b| {
            b.iter(|| {
                let mut est = ContactForceEstimator::new(&rotor, settings.clone(), StructuredFaer::default()).unwrap();
                black_box(run_estimator(&mut est, &run).unwrap().len())
            })
        });
        group.bench_function(BenchmarkId::new("dense-nalgebra", name), |b| {
            b.iter(|| {
                let mut est = ContactForceEstimator::new(&rotor, settings.clone(), DenseNalgebra::default()).unwrap();
                black_box(run_estimator(&mut est, &run).unwrap().len())
            })
        });
    }
    group.finish();
}

/// First sample of the timed steps: t = 0.700 s, in contact since 0.663 s.
const FIRST: usize = 700;

/// Median cost of one estimator step (predict + update) in contact: the
/// estimator is run untimed to sample 700, then steps 700.. are timed one
/// after the other (restarting untimed when the 1 s record ends). This is
/// the step of `python/baselines/filterpy_step.py`.
fn time_steps<B: Backend + Default>(
    rotor: &Rotor,
    settings: &EstimatorSettings,
    run: &TruthRun,
    iters: u64,
) -> Duration {
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let mut est = ContactForceEstimator::new(rotor, settings.clone(), B::default()).unwrap();
        for z in &run.measurements[..FIRST] {
            est.step(z).unwrap();
        }
        let batch = left.min((run.measurements.len() - FIRST) as u64);
        let start = std::time::Instant::now();
        for z in &run.measurements[FIRST..FIRST + batch as usize] {
            black_box(est.step(black_box(z)).unwrap());
        }
        total += start.elapsed();
        left -= batch;
    }
    total
}

fn bench_step(c: &mut Criterion) {
    let rotor = Rotor::new(presets::paper()).expect("paper rotor");
    let run = truth_run(&rotor, TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 1.0, 1).expect("truth");
    let mut group = c.benchmark_group("estimator_step");
    group
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(20);
    for (name, settings) in [
        ("paper", EstimatorSettings::paper()),
        ("stabilised", EstimatorSettings::stabilised()),
    ] {
        group.bench_function(BenchmarkId::new("structured-faer", name), |b| {
            b.iter_custom(|iters| time_steps::<StructuredFaer>(&rotor, &settings, &run, iters))
        });
        group.bench_function(BenchmarkId::new("dense-faer", name), |b| {
            b.iter_custom(|iters| time_steps::<DenseFaer>(&rotor, &settings, &run, iters))
        });
        group.bench_function(BenchmarkId::new("dense-nalgebra", name), |b| {
            b.iter_custom(|iters| time_steps::<DenseNalgebra>(&rotor, &settings, &run, iters))
        });
        // The same filter in modal coordinates on the modal back end.
        let modal = EstimatorSettings {
            coordinates: Coordinates::Modal,
            ..settings.clone()
        };
        group.bench_function(BenchmarkId::new("modal", name), |b| {
            b.iter_custom(|iters| time_steps::<ModalBackend>(&rotor, &modal, &run, iters))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step, bench_estimator);
criterion_main!(benches);
