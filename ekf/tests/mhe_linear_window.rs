//! The MHE window QP of `ekf::solve_window` (issue 7): with N = 1 it is the
//! Kalman update of the prediction, and for N = 6 it is the batch
//! least-squares (MAP) solution of the normal equations. Tolerance 1e-6
//! relative: clarabel's default stopping tolerances are 1e-8 and the
//! weights span about four decades here.

use ekf::{LinearWindow, solve_window};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
}

fn spd(n: usize, scale: f64, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    let a = random(n, n, rng);
    (&a * a.transpose() + DMatrix::identity(n, n)) * scale
}

fn window(n: usize, m: usize, len: usize, rng: &mut ChaCha8Rng) -> LinearWindow {
    LinearWindow {
        prior: DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0)),
        arrival: spd(n, 0.5, rng),
        transitions: (0..len)
            .map(|_| DMatrix::identity(n, n) + random(n, n, rng) * 0.2)
            .collect(),
        offsets: (0..len)
            .map(|_| DVector::from_fn(n, |_, _| rng.random_range(-0.1..0.1)))
            .collect(),
        q: spd(n, 0.01, rng),
        h: random(m, n, rng),
        r: spd(m, 0.05, rng),
        measurements: (0..len)
            .map(|_| DVector::from_fn(m, |_, _| rng.random_range(-1.0..1.0)))
            .collect(),
    }
}

fn rel(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).abs().max() / b.abs().max().max(1.0)
}

#[test]
fn one_sample_window_is_the_kalman_update() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..5 {
        let w = window(5, 2, 1, &mut rng);
        let sol = solve_window(&w).unwrap().expect("solved");
        // Kalman: predict, then Joseph-free update (the mean is the same).
        let a = &w.transitions[0];
        let x_pred = a * &w.prior + &w.offsets[0];
        let p_pred = a * &w.arrival * a.transpose() + &w.q;
        let s = &w.h * &p_pred * w.h.transpose() + &w.r;
        let k = &p_pred * w.h.transpose() * s.try_inverse().unwrap();
        let x_upd = &x_pred + &k * (&w.measurements[0] - &w.h * &x_pred);
        let err = rel(&sol.states[1], &x_upd);
        assert!(err < 1e-6, "MHE N = 1 vs Kalman update: {err:e}");
        // The noise is the gap of the dynamics.
        let gap = &sol.states[1] - a * &sol.states[0] - &w.offsets[0];
        assert!(rel(&sol.noise[0], &gap) < 1e-6);
    }
}

#[test]
fn window_is_the_batch_least_squares_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (n, m, len) = (4, 2, 6);
    let w = window(n, m, len, &mut rng);
    let sol = solve_window(&w).unwrap().expect("solved");
    // Eliminate w_k = x_{k+1} − A_k x_k − b_k: a least-squares problem in
    // X = [x_0 … x_N] with whitened rows, solved by the normal equations.
    let nx = (len + 1) * n;
    let chol_inv = |c: &DMatrix<f64>| c.clone().cholesky().unwrap().l().try_inverse().unwrap();
    let (lp, lq, lr) = (chol_inv(&w.arrival), chol_inv(&w.q), chol_inv(&w.r));
    let rows = n + len * n + len * m;
    let mut j = DMatrix::zeros(rows, nx);
    let mut y = DVector::zeros(rows);
    j.view_mut((0, 0), (n, n)).copy_from(&lp);
    y.rows_mut(0, n).copy_from(&(&lp * &w.prior));
    for k in 0..len {
        let r0 = n + k * n;
        j.view_mut((r0, (k + 1) * n), (n, n)).copy_from(&lq);
        j.view_mut((r0, k * n), (n, n)).copy_from(&(-(&lq * &w.transitions[k])));
        y.rows_mut(r0, n).copy_from(&(&lq * &w.offsets[k]));
        let r1 = n + len * n + k * m;
        j.view_mut((r1, (k + 1) * n), (m, n)).copy_from(&(&lr * &w.h));
        y.rows_mut(r1, m).copy_from(&(&lr * &w.measurements[k]));
    }
    let x = (j.transpose() * &j).cholesky().unwrap().solve(&(j.transpose() * &y));
    for k in 0..=len {
        let err = rel(&sol.states[k], &x.rows(k * n, n).into_owned());
        assert!(err < 1e-6, "x_{k}: {err:e}");
    }
}

#[test]
fn inconsistent_windows_are_rejected() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut w = window(3, 1, 2, &mut rng);
    w.offsets.pop();
    assert!(solve_window(&w).is_err());
    let mut w = window(3, 1, 2, &mut rng);
    w.q = -DMatrix::identity(3, 3);
    assert!(solve_window(&w).is_err());
}
