//! One MHE window QP (`ekf::solve_window`, clarabel) at the rotor's size
//! (n = 74 augmented states, m = 4 sensors) for N = 10, 20, 50, on a
//! synthetic stable window (dense transitions near the identity). This
//! times the solver on the window QP only: the rotor MHE with contact-force
//! inputs is not built yet (see the crate docs).
//!
//! `cargo bench -p ekf --bench mhe`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ekf::{LinearWindow, solve_window};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

fn bench(c: &mut Criterion) {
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

criterion_group!(benches, bench);
criterion_main!(benches);
