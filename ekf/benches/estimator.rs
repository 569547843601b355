//! The contact-force estimator on the paper's rotor (74 states): the first
//! second of the forward-whirl run-up (1000 samples at 1 ms, 340 ms of
//! them rubbing), per configuration. Divide by 1000 for the cost of a
//! sample; the real-time budget is 1 ms. The truth run is made once,
//! outside the measurement.
//!
//! `cargo bench -p ekf --bench estimator`

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ekf::scenario::{run_estimator, truth_run};
use ekf::{ContactForceEstimator, DenseNalgebra, EstimatorSettings, StructuredFaer};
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

criterion_group!(benches, bench_estimator);
criterion_main!(benches);
