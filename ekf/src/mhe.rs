//! The window QP of a moving-horizon estimator for a linear(ised)
//! Gauss–Markov model, solved by clarabel (issue 7, first part only: the
//! rotor MHE with contact-force inputs and its constraints is not built on
//! it yet; see the crate docs, "Not done yet").
//!
//! Over a window of `N` samples, with prior `x̄₀` and arrival covariance
//! `P₀`, dynamics `x_{k+1} = A_k x_k + b_k + w_k` and measurements
//! `z_k = H x_k + v_k` (`k = 1 … N`):
//!
//! ```text
//! min  ½ (x₀ − x̄₀)ᵀ P₀⁻¹ (x₀ − x̄₀) + ½ Σ_k w_kᵀ Q⁻¹ w_k + ½ Σ_k (z_k − H x_k)ᵀ R⁻¹ (z_k − H x_k)
//! s.t. x_{k+1} − A_k x_k − w_k = b_k                       (zero cone)
//! ```
//!
//! Decision variables `[x₀ … x_N; w₀ … w_{N−1}]`. For `N = 1` the
//! minimiser's `x₁` is the Kalman update of the prediction `A₀ x̄₀ + b₀`
//! with covariance `A₀ P₀ A₀ᵀ + Q` (the MAP estimate of a linear-Gaussian
//! model), which the tests check.
//!
//! The weights `P₀⁻¹`, `Q⁻¹`, `R⁻¹` are formed from Cholesky factors (they
//! must be positive definite); `P₀` is an `n × n` block, which is what the
//! arrival cost needs.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT, ZeroConeT};
use nalgebra::{DMatrix, DVector};

use crate::EkfError;

/// One window of [`solve_window`]: the data of the QP in the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearWindow {
    /// Prior of the window's first state `x̄₀` (length `n`).
    pub prior: DVector<f64>,
    /// Arrival covariance `P₀` (`n × n`, positive definite).
    pub arrival: DMatrix<f64>,
    /// Transition matrices `A_0 … A_{N−1}` (`n × n` each).
    pub transitions: Vec<DMatrix<f64>>,
    /// Known offsets `b_0 … b_{N−1}` (length `n` each).
    pub offsets: Vec<DVector<f64>>,
    /// Process-noise covariance `Q` (`n × n`, positive definite).
    pub q: DMatrix<f64>,
    /// Measurement matrix `H` (`m × n`).
    pub h: DMatrix<f64>,
    /// Measurement-noise covariance `R` (`m × m`, positive definite).
    pub r: DMatrix<f64>,
    /// Measurements `z_1 … z_N` (length `m` each).
    pub measurements: Vec<DVector<f64>>,
}

/// The solution of one window.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSolution {
    /// `x₀ … x_N`.
    pub states: Vec<DVector<f64>>,
    /// `w₀ … w_{N−1}`.
    pub noise: Vec<DVector<f64>>,
    /// Interior-point iterations.
    pub iterations: u32,
}

fn spd_inverse(name: &'static str, a: &DMatrix<f64>) -> Result<DMatrix<f64>, EkfError> {
    let n = a.nrows();
    a.clone()
        .cholesky()
        .map(|c| c.solve(&DMatrix::identity(n, n)))
        .ok_or(EkfError::NotPositiveDefinite {
            name,
            pivot: 0,
            value: f64::NAN,
        })
}

/// Solves one window with clarabel. `Ok(None)` if clarabel ends with a
/// status other than `Solved` (the caller falls back to its filter).
///
/// # Errors
/// [`EkfError::DimensionMismatch`] for inconsistent sizes or an empty
/// window; [`EkfError::NotPositiveDefinite`] for `P₀`, `Q` or `R`.
pub fn solve_window(w: &LinearWindow) -> Result<Option<WindowSolution>, EkfError> {
    let n = w.prior.len();
    let m = w.h.nrows();
    let big_n = w.measurements.len();
    let mismatch = |what: &'static str, expected: (usize, usize), got: (usize, usize)| EkfError::DimensionMismatch {
        what,
        expected,
        got,
    };
    if big_n == 0 || w.transitions.len() != big_n || w.offsets.len() != big_n {
        return Err(mismatch(
            "window lengths (measurements, transitions, offsets)",
            (big_n.max(1), big_n.max(1)),
            (w.transitions.len(), w.offsets.len()),
        ));
    }
    if w.arrival.shape() != (n, n) || w.q.shape() != (n, n) {
        return Err(mismatch("arrival or process covariance", (n, n), w.arrival.shape()));
    }
    if w.h.ncols() != n || w.r.shape() != (m, m) {
        return Err(mismatch("measurement matrix or covariance", (m, n), w.h.shape()));
    }
    if w.transitions.iter().any(|a| a.shape() != (n, n))
        || w.offsets.iter().any(|b| b.len() != n)
        || w.measurements.iter().any(|z| z.len() != m)
    {
        return Err(mismatch("window entry", (n, n), (0, 0)));
    }
    let p0_inv = spd_inverse("arrival covariance P0", &w.arrival)?;
    let q_inv = spd_inverse("process covariance Q", &w.q)?;
    let r_inv = spd_inverse("measurement covariance R", &w.r)?;
    let hrh = w.h.transpose() * &r_inv * &w.h;

    // Variables: x_k at k n, w_k at (N + 1) n + k n. The Hessian is block
    // diagonal and `A` block bidiagonal: both are assembled as CSC directly,
    // never as dense `nv × nv` matrices.
    let nx = (big_n + 1) * n;
    let nv = nx + big_n * n;
    let mut lin = DVector::zeros(nv);
    lin.rows_mut(0, n).copy_from(&(-&p0_inv * &w.prior));
    for k in 1..=big_n {
        let g = -(w.h.transpose() * &r_inv * &w.measurements[k - 1]);
        lin.rows_mut(k * n, n).copy_from(&g);
    }
    let mut hess = CscBuilder::default();
    for k in 0..=big_n {
        let block = if k == 0 { &p0_inv } else { &hrh };
        for j in 0..n {
            for i in 0..=j {
                hess.push(k * n + i, 0.5 * (block[(i, j)] + block[(j, i)]));
            }
            hess.end_column();
        }
    }
    for k in 0..big_n {
        for j in 0..n {
            for i in 0..=j {
                hess.push(nx + k * n + i, 0.5 * (q_inv[(i, j)] + q_inv[(j, i)]));
            }
            hess.end_column();
        }
    }
    let mut a = CscBuilder::default();
    for k in 0..=big_n {
        for j in 0..n {
            if k >= 1 {
                a.push((k - 1) * n + j, 1.0);
            }
            if k < big_n {
                for i in 0..n {
                    a.push(k * n + i, -w.transitions[k][(i, j)]);
                }
            }
            a.end_column();
        }
    }
    for k in 0..big_n {
        for j in 0..n {
            a.push(k * n + j, -1.0);
            a.end_column();
        }
    }
    let mut b = DVector::zeros(big_n * n);
    for k in 0..big_n {
        b.rows_mut(k * n, n).copy_from(&w.offsets[k]);
    }
    let p_csc = hess.finish(nv, nv);
    let a_csc = a.finish(big_n * n, nv);
    let cones: [SupportedConeT<f64>; 1] = [ZeroConeT(big_n * n)];
    let settings = DefaultSettings::<f64> {
        verbose: false,
        ..DefaultSettings::default()
    };
    let q_vec: Vec<f64> = lin.iter().copied().collect();
    let b_vec: Vec<f64> = b.iter().copied().collect();
    let Ok(mut solver) = DefaultSolver::new(&p_csc, &q_vec, &a_csc, &b_vec, &cones, settings) else {
        return Ok(None);
    };
    solver.solve();
    if solver.solution.status != SolverStatus::Solved {
        return Ok(None);
    }
    let x = &solver.solution.x;
    let states = (0..=big_n)
        .map(|k| DVector::from_column_slice(&x[k * n..(k + 1) * n]))
        .collect();
    let noise = (0..big_n)
        .map(|k| DVector::from_column_slice(&x[nx + k * n..nx + (k + 1) * n]))
        .collect();
    Ok(Some(WindowSolution {
        states,
        noise,
        iterations: solver.solution.iterations,
    }))
}

/// Column-by-column CSC assembly (structural zeros dropped).
#[derive(Debug, Default)]
struct CscBuilder {
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    nzval: Vec<f64>,
}

impl CscBuilder {
    fn push(&mut self, row: usize, value: f64) {
        if value != 0.0 {
            self.rowval.push(row);
            self.nzval.push(value);
        }
    }

    fn end_column(&mut self) {
        if self.colptr.is_empty() {
            self.colptr.push(0);
        }
        self.colptr.push(self.rowval.len());
    }

    fn finish(mut self, rows: usize, cols: usize) -> CscMatrix<f64> {
        if self.colptr.is_empty() {
            self.colptr.push(0);
        }
        CscMatrix::new(rows, cols, self.colptr, self.rowval, self.nzval)
    }
}
