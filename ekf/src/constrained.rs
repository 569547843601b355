//! Constrained EKF by estimate projection: after an update, the estimate
//! `x̂` (covariance `P`) is replaced by the P-metric projection onto box
//! bounds on a few state entries (k_s and μ of each contact plane),
//!
//! ```text
//! z* = argmin (z − x̂)ᵀ P⁻¹ (z − x̂)   s.t.  l_i <= z_i <= u_i,  i ∈ C.
//! ```
//!
//! # Reduction to the constrained coordinates
//! Split the state into the bounded entries `C` (here 2 per plane) and the
//! rest `R`. For a fixed `z_C` the minimising `z_R` is the conditional mean
//! (the P-weighted regression)
//!
//! ```text
//! z_R = x̂_R + P_RC P_CC⁻¹ (z_C − x̂_C),
//! ```
//!
//! and the cost left over is the Schur-complement identity
//! `min_{z_R} (z − x̂)ᵀ P⁻¹ (z − x̂) = (z_C − x̂_C)ᵀ P_CC⁻¹ (z_C − x̂_C)`
//! (the marginal of a Gaussian). So only a `|C| × |C|` QP is solved, and
//! neither `P⁻¹` nor `P_CC⁻¹` is formed: with `P_CC = L Lᵀ` (Cholesky) and
//! `z_C = x̂_C + L w`, the QP is
//!
//! ```text
//! min ½ wᵀ w   s.t.   L w <= u − x̂_C,   −L w <= x̂_C − l   (finite bounds only),
//! ```
//!
//! solved by clarabel. Then `v = P_CC⁻¹ (z_C − x̂_C)` by two triangular
//! solves with `L`, and `z = x̂ + P_{:,C} v` (which reproduces `z_C` in the
//! `C` rows). An estimate that already satisfies the bounds is its own
//! projection and is returned bit-for-bit, without calling the solver.
//!
//! # Covariance
//! [`CovarianceCorrection::None`] leaves `P` as the update left it (the
//! variant of the existing clamp). [`CovarianceCorrection::ActiveSet`]
//! conditions `P` on the active bounds as equalities (Simon & Chia's
//! projection of the Gaussian onto `z_A = b_A`):
//! `P⁺ = P − P_{:,A} P_AA⁻¹ P_{A,:}`, symmetrised.
//!
//! # Failures
//! A `P_CC` that is not positive definite, or a clarabel status other than
//! `Solved`, falls back to clamping for that step and is counted in
//! [`ProjectionStats::fallbacks`]; it is never an error.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::{EkfError, StateBound};

/// How the covariance is treated after a projection that moved the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CovarianceCorrection {
    /// `P` unchanged.
    None,
    /// `P` conditioned on the active bounds: `P − P_{:,A} P_AA⁻¹ P_{A,:}`.
    ActiveSet,
}

/// What one call of [`ParameterProjection::project`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProjectionOutcome {
    /// The estimate satisfied every bound and is unchanged.
    Feasible,
    /// The QP was solved; `active` bounds hold with equality.
    Projected {
        /// Number of active bounds at the projection.
        active: usize,
    },
    /// `P_CC` was not positive definite or clarabel did not report
    /// `Solved`: the estimate was clamped instead.
    ClampFallback,
}

/// Counters of a [`ParameterProjection`], asserted exactly by the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ProjectionStats {
    /// Calls of [`ParameterProjection::project`].
    pub calls: u64,
    /// Calls that found the estimate feasible.
    pub feasible: u64,
    /// Calls that solved the QP.
    pub solved: u64,
    /// Calls that fell back to clamping.
    pub fallbacks: u64,
}

/// The P-metric projection onto box bounds on a few state entries (see the
/// module docs for the algebra).
#[derive(Debug, Clone)]
pub struct ParameterProjection {
    bounds: Vec<StateBound>,
    correction: CovarianceCorrection,
    stats: ProjectionStats,
}

/// Relative distance (in standard deviations `sqrt(P_ii)`) below which an
/// interior-point solution is snapped onto its bound and the bound counted
/// as active.
const ACTIVE_TOL_SIGMA: f64 = 1e-6;

impl ParameterProjection {
    /// A projection onto `bounds` for a state of dimension `n`.
    ///
    /// # Errors
    /// [`EkfError::IndexOutOfRange`] for an index `>= n`;
    /// [`EkfError::BadSetting`] for a NaN bound, `lower > upper` or an index
    /// bounded twice.
    pub fn new(n: usize, bounds: Vec<StateBound>, correction: CovarianceCorrection) -> Result<Self, EkfError> {
        for (k, b) in bounds.iter().enumerate() {
            b.check(n)?;
            if bounds[..k].iter().any(|o| o.index == b.index) {
                return Err(EkfError::BadSetting {
                    name: format!("bounds of state {}", b.index),
                    value: format!("[{}, {}]", b.lower, b.upper),
                    reason: "each state bounded at most once",
                });
            }
        }
        Ok(Self {
            bounds,
            correction,
            stats: ProjectionStats::default(),
        })
    }

    /// The bounds.
    pub fn bounds(&self) -> &[StateBound] {
        &self.bounds
    }

    /// The covariance variant.
    pub fn correction(&self) -> CovarianceCorrection {
        self.correction
    }

    /// Counters.
    pub fn stats(&self) -> ProjectionStats {
        self.stats
    }

    /// Projects `x` (covariance `p`) in place. `p` changes only with
    /// [`CovarianceCorrection::ActiveSet`] and a projection that moved `x`.
    ///
    /// # Panics
    /// If `x` or `p` do not have the dimension given to
    /// [`ParameterProjection::new`] (at least the bounded indices).
    pub fn project(&mut self, x: &mut DVector<f64>, p: &mut DMatrix<f64>) -> ProjectionOutcome {
        self.stats.calls += 1;
        if self.bounds.iter().all(|b| (b.lower..=b.upper).contains(&x[b.index])) {
            self.stats.feasible += 1;
            return ProjectionOutcome::Feasible;
        }
        match self.solve(x, p) {
            Some(active) => {
                self.stats.solved += 1;
                ProjectionOutcome::Projected { active }
            }
            None => {
                for b in &self.bounds {
                    x[b.index] = x[b.index].clamp(b.lower, b.upper);
                }
                self.stats.fallbacks += 1;
                ProjectionOutcome::ClampFallback
            }
        }
    }

    /// The reduced QP and the regression; `None` leaves `x`, `p` untouched.
    fn solve(&self, x: &mut DVector<f64>, p: &mut DMatrix<f64>) -> Option<usize> {
        let c = self.bounds.len();
        let idx: Vec<usize> = self.bounds.iter().map(|b| b.index).collect();
        let p_cc = DMatrix::from_fn(c, c, |i, j| p[(idx[i], idx[j])]);
        let chol = p_cc.clone().cholesky()?;
        let l = chol.l();
        let x_c = DVector::from_fn(c, |i, _| x[idx[i]]);
        let w = solve_box_qp(&l, &x_c, &self.bounds)?;
        // z_C, snapped onto bounds within ACTIVE_TOL_SIGMA standard deviations.
        let mut z_c = &x_c + &l * &w;
        let mut active = Vec::new();
        for (i, b) in self.bounds.iter().enumerate() {
            let tol = ACTIVE_TOL_SIGMA * p_cc[(i, i)].sqrt();
            if z_c[i] <= b.lower + tol {
                z_c[i] = b.lower;
                active.push(i);
            } else if z_c[i] >= b.upper - tol {
                z_c[i] = b.upper;
                active.push(i);
            }
        }
        // v = P_CC⁻¹ (z_C − x̂_C) by the Cholesky factor; z = x̂ + P_{:,C} v.
        let v = chol.solve(&(&z_c - &x_c));
        let n = x.len();
        let mut z = x.clone();
        for (k, &j) in idx.iter().enumerate() {
            for r in 0..n {
                z[r] += p[(r, j)] * v[k];
            }
        }
        // Exact in the C rows up to rounding: write the snapped values.
        for (k, &j) in idx.iter().enumerate() {
            z[j] = z_c[k];
        }
        if z.iter().any(|v| !v.is_finite()) {
            return None;
        }
        if self.correction == CovarianceCorrection::ActiveSet && !active.is_empty() {
            let a: Vec<usize> = active.iter().map(|&i| idx[i]).collect();
            let p_aa = DMatrix::from_fn(a.len(), a.len(), |i, j| p[(a[i], a[j])]);
            let p_na = DMatrix::from_fn(n, a.len(), |r, j| p[(r, a[j])]);
            let chol_a = p_aa.cholesky()?;
            let g = chol_a.solve(&p_na.transpose()); // P_AA⁻¹ P_{A,:}
            let mut p_new = &*p - &p_na * g;
            let t = p_new.transpose();
            p_new = (p_new + t) * 0.5;
            if p_new.iter().any(|v| !v.is_finite()) {
                return None;
            }
            *p = p_new;
        }
        *x = z;
        Some(active.len())
    }
}

/// `min ½ wᵀw s.t. l <= x_c + L w <= u` (finite bounds only) with clarabel;
/// `None` unless the status is `Solved`.
fn solve_box_qp(l: &DMatrix<f64>, x_c: &DVector<f64>, bounds: &[StateBound]) -> Option<DVector<f64>> {
    let c = bounds.len();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs = Vec::new();
    for (i, b) in bounds.iter().enumerate() {
        if b.upper.is_finite() {
            rows.push((0..c).map(|j| l[(i, j)]).collect());
            rhs.push(b.upper - x_c[i]);
        }
        if b.lower.is_finite() {
            rows.push((0..c).map(|j| -l[(i, j)]).collect());
            rhs.push(x_c[i] - b.lower);
        }
    }
    let m = rows.len();
    let a = dense_to_csc(m, c, |i, j| rows[i][j]);
    let p = CscMatrix::identity(c);
    let q = vec![0.0; c];
    let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(m)];
    let settings = DefaultSettings::<f64> {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &rhs, &cones, settings).ok()?;
    solver.solve();
    if solver.solution.status != SolverStatus::Solved {
        return None;
    }
    Some(DVector::from_vec(solver.solution.x.clone()))
}

/// A dense `rows × cols` matrix as CSC (structural zeros dropped).
pub(crate) fn dense_to_csc(rows: usize, cols: usize, f: impl Fn(usize, usize) -> f64) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..cols {
        for i in 0..rows {
            let v = f(i, j);
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bound(index: usize, lower: f64, upper: f64) -> StateBound {
        StateBound { index, lower, upper }
    }

    #[test]
    fn reduced_qp_of_a_feasible_point_is_zero() {
        // The solver itself (not the feasibility shortcut) returns w = 0.
        let l = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.5, 1.0]);
        let x_c = DVector::from_vec(vec![0.5, 0.5]);
        let w = solve_box_qp(&l, &x_c, &[bound(0, 0.0, 1.0), bound(1, 0.0, 1.0)]).unwrap();
        assert!(w.norm() < 1e-8, "{w}");
    }

    #[test]
    fn one_sided_bound_is_the_conditional_mean() {
        // P = [[4, 2], [2, 3]], x̂ = (0, 0), only z0 >= 1: z0 = 1 and
        // z1 = x̂1 + P10/P00 (1 − x̂0) = 0.5; the covariance conditioned on
        // z0 = 1 is [[0, 0], [0, 3 − 4/4]] = [[0, 0], [0, 2]].
        let mut proj =
            ParameterProjection::new(2, vec![bound(0, 1.0, f64::INFINITY)], CovarianceCorrection::ActiveSet).unwrap();
        let mut x = DVector::from_vec(vec![0.0, 0.0]);
        let mut p = DMatrix::from_row_slice(2, 2, &[4.0, 2.0, 2.0, 3.0]);
        assert_eq!(proj.project(&mut x, &mut p), ProjectionOutcome::Projected { active: 1 });
        assert_eq!(x[0], 1.0);
        assert!((x[1] - 0.5).abs() < 1e-12, "{}", x[1]);
        let expect = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 2.0]);
        assert!((&p - &expect).abs().max() < 1e-12, "{p}");
    }
}
