//! Issue 7, cost: one step of the rotor's moving-horizon estimator
//! (`ekf::MovingHorizonEstimator`: arrival EKF step + window QP) at
//! N = 10, 20, 50 (S = 4 force segments per sample), against one step of
//! the `stabilised` EKF, in the same run. Both step through the same
//! measurements of the forward-whirl truth run (Section 4), from t = 1.0 s
//! on, where the rotor rubs; the estimators are brought there untimed.
//!
//! Second group: the linear window QP `ekf::solve_window` (dense
//! 74-state window, no condensing) at the rotor's size, for comparison.
//!
//! `cargo bench -p ekf --bench mhe -- rotor_step` (the rotor groups only)

use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ekf::scenario::{TruthRun, truth_run};
use ekf::{
    ContactForceEstimator, EstimatorSettings, LinearWindow, MheSettings, MovingHorizonEstimator, StructuredFaer,
    solve_window,
};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rotor_model::{Rotor, TruthSettings, presets};

/// First timed sample (1.0 s: in the rub).
const START: usize = 1000;

trait Stepper {
    fn step(&mut self, z: &[f64]);
}

impl Stepper for ContactForceEstimator {
    fn step(&mut self, z: &[f64]) {
        ContactForceEstimator::step(self, z).unwrap();
    }
}

impl Stepper for MovingHorizonEstimator {
    fn step(&mut self, z: &[f64]) {
        MovingHorizonEstimator::step(self, z).unwrap();
    }
}

/// Times `iters` consecutive steps of a persistent estimator (built and
/// brought to sample START untimed on first use, rebuilt when the run's
/// samples are used up), so that each timed step is a real step in the rub.
fn time_steps<E: Stepper>(
    run: &TruthRun,
    iters: u64,
    state: &mut Option<(E, usize)>,
    build: &dyn Fn() -> E,
) -> Duration {
    let mut total = Duration::ZERO;
    let mut left = iters as usize;
    while left > 0 {
        if state.as_ref().is_none_or(|(_, k)| *k >= run.measurements.len()) {
            let mut est = build();
            for z in &run.measurements[..START] {
                est.step(z);
            }
            *state = Some((est, START));
        }
        let (est, k) = state.as_mut().expect("built");
        let n = left.min(run.measurements.len() - *k);
        let t = Instant::now();
        for z in &run.measurements[*k..*k + n] {
            est.step(z);
        }
        total += t.elapsed();
        *k += n;
        left -= n;
    }
    total
}

fn rotor_step(c: &mut Criterion) {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let s = EstimatorSettings::stabilised();
    let run = truth_run(
        &rotor,
        TruthSettings::default(),
        &s.sensor_nodes,
        s.sigma_r,
        1e-3,
        5.0,
        1,
    )
    .unwrap();
    let mut group = c.benchmark_group("rotor_step");
    group.sample_size(20);
    group.bench_function("ekf_stabilised", |b| {
        let mut state = None;
        b.iter_custom(|iters| {
            time_steps(&run, iters, &mut state, &|| {
                ContactForceEstimator::new(&rotor, s.clone(), StructuredFaer::default()).unwrap()
            })
        })
    });
    for window in [10, 20, 50] {
        let mhe = MheSettings {
            window,
            ..MheSettings::default()
        };
        group.bench_with_input(BenchmarkId::new("mhe", window), &mhe, |b, mhe| {
            let mut state = None;
            b.iter_custom(|iters| {
                time_steps(&run, iters, &mut state, &|| {
                    MovingHorizonEstimator::new(&rotor, s.clone(), mhe.clone()).unwrap()
                })
            })
        });
    }
    group.finish();
}

fn window(n: usize, m: usize, len: usize, seed: u64) -> LinearWindow {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut random = |r: usize, c: usize, s: f64| DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s));
    let a = random(n, n, 1.0);
    let arrival = &a * a.transpose() * (1.0 / n as f64) + DMatrix::identity(n, n);
    let transitions = (0..len)
        .map(|_| DMatrix::identity(n, n) + random(n, n, 0.2 / n as f64))
        .collect();
    let h = random(m, n, 1.0);
    let measurements = (0..len)
        .map(|_| DVector::from_column_slice(random(m, 1, 1.0).as_slice()))
        .collect();
    LinearWindow {
        prior: DVector::zeros(n),
        arrival,
        transitions,
        offsets: vec![DVector::zeros(n); len],
        q: DMatrix::identity(n, n) * 1e-2,
        h,
        r: DMatrix::identity(m, m) * 1e-2,
        measurements,
    }
}

fn window_qp(c: &mut Criterion) {
    let mut group = c.benchmark_group("mhe_window_qp_n74_m4");
    group.sample_size(10);
    for len in [10, 20, 50] {
        let w = window(74, 4, len, 7);
        assert!(solve_window(&w).unwrap().is_some(), "window N = {len} solves");
        group.bench_with_input(BenchmarkId::from_parameter(len), &w, |b, w| {
            b.iter(|| solve_window(w).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, rotor_step, window_qp);
criterion_main!(benches);
