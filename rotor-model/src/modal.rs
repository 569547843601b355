//! Modal analysis: undamped natural frequencies (K φ = ω² M φ) and the
//! damped eigenvalues of A.

use nalgebra::{Complex, DMatrix};

use crate::{ModelError, Rotor};

/// Undamped natural frequencies ω (rad/s), ascending, of the generalised
/// symmetric eigenproblem K φ = ω² M φ. M must be positive definite; K may
/// be singular (free–free), giving ω = 0 modes (negative rounding is
/// clipped to 0).
pub fn natural_frequencies(m: &DMatrix<f64>, k: &DMatrix<f64>) -> Result<Vec<f64>, ModelError> {
    let chol = m
        .clone()
        .cholesky()
        .ok_or(ModelError::NotPositiveDefinite { what: "mass matrix M" })?;
    let l = chol.l();
    // C = L⁻¹ K L⁻ᵀ
    let linv_k = l
        .solve_lower_triangular(k)
        .ok_or_else(|| ModelError::Numerical("singular Cholesky factor".into()))?;
    let c = l
        .solve_lower_triangular(&linv_k.transpose())
        .ok_or_else(|| ModelError::Numerical("singular Cholesky factor".into()))?;
    let c = (&c + c.transpose()) * 0.5;
    let mut w2: Vec<f64> = c.symmetric_eigenvalues().iter().copied().collect();
    w2.sort_by(f64::total_cmp);
    Ok(w2.into_iter().map(|v| v.max(0.0).sqrt()).collect())
}

/// Natural frequencies with the listed coordinates held at zero (exact
/// constraints, for example pinned ends: the y and x of the end nodes).
pub fn natural_frequencies_constrained(
    m: &DMatrix<f64>,
    k: &DMatrix<f64>,
    fixed: &[usize],
) -> Result<Vec<f64>, ModelError> {
    let keep: Vec<usize> = (0..m.nrows()).filter(|i| !fixed.contains(i)).collect();
    let sub = |a: &DMatrix<f64>| DMatrix::from_fn(keep.len(), keep.len(), |i, j| a[(keep[i], keep[j])]);
    natural_frequencies(&sub(m), &sub(k))
}

/// Eigenvalues λ of A (1/s), sorted by |Im λ| then Re λ: the damped modes
/// come in pairs a ± i b, with damped frequency b and decay −a. A is
/// balanced first (an exact similarity by powers of two), as LAPACK's
/// geev does, which matters for this badly scaled state.
pub fn damped_eigenvalues(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, ModelError> {
    let n = a.nrows();
    let mut balanced = a.clone();
    crate::discretize::balance(&mut balanced);
    let fa = faer::Mat::<f64>::from_fn(n, n, |i, j| balanced[(i, j)]);
    let ev = fa
        .eigenvalues()
        .map_err(|e| ModelError::Numerical(format!("eigenvalues of A: {e:?}")))?;
    let mut v: Vec<Complex<f64>> = ev.into_iter().map(|c| Complex::new(c.re, c.im)).collect();
    v.sort_by(|x, y| x.im.abs().total_cmp(&y.im.abs()).then(x.re.total_cmp(&y.re)));
    Ok(v)
}

impl Rotor {
    /// Undamped natural frequencies (rad/s) of the supported rotor, K and M
    /// of eq. (A11).
    pub fn natural_frequencies(&self) -> Result<Vec<f64>, ModelError> {
        natural_frequencies(self.mass(), self.stiffness())
    }

    /// Damped eigenvalues of A (eq. 13).
    pub fn damped_eigenvalues(&self) -> Result<Vec<Complex<f64>>, ModelError> {
        damped_eigenvalues(self.state_matrix())
    }
}
