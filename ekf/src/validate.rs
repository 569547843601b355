//! Input checks run by [`crate::Ekf::new`], and helpers that build
//! covariances from standard deviations.

use nalgebra::{DMatrix, DVector};

use crate::EkfError;

/// Relative tolerance of the symmetry check: `|a_ij - a_ji| <= 1e-10 *
/// max |a|`. Loose enough for covariances a user computed as `A P Aᵀ`
/// (rounding leaves them asymmetric at about `n ε`), tight enough to catch a
/// transposed or mistyped entry. The filter symmetrises what it accepts.
pub const SYMMETRY_RTOL: f64 = 1e-10;

/// Factor of the semidefiniteness tolerance: an eigenvalue counts as
/// non-negative if `λ >= -PSD_FACTOR * n * ε * max |λ|`, the size of the
/// rounding error of a symmetric eigensolver (chosen here).
pub const PSD_FACTOR: f64 = 16.0;

/// What a covariance must satisfy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Definiteness {
    /// Positive semidefinite (P0, Q).
    Semi,
    /// Positive definite (R).
    Definite,
}

pub(crate) fn check_vector(name: &'static str, v: &DVector<f64>, len: usize) -> Result<(), EkfError> {
    if v.len() != len {
        return Err(EkfError::DimensionMismatch {
            what: name,
            expected: (len, 1),
            got: (v.len(), 1),
        });
    }
    if let Some((row, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(EkfError::NonFinite {
            name,
            row,
            col: 0,
            value,
        });
    }
    Ok(())
}

pub(crate) fn check_shape(name: &'static str, a: &DMatrix<f64>, rows: usize, cols: usize) -> Result<(), EkfError> {
    if a.shape() != (rows, cols) {
        return Err(EkfError::DimensionMismatch {
            what: name,
            expected: (rows, cols),
            got: a.shape(),
        });
    }
    Ok(())
}

pub(crate) fn check_finite_matrix(name: &'static str, a: &DMatrix<f64>) -> Result<(), EkfError> {
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let value = a[(i, j)];
            if !value.is_finite() {
                return Err(EkfError::NonFinite {
                    name,
                    row: i,
                    col: j,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Checks that `a` is an `n × n` finite, symmetric and positive
/// (semi)definite matrix.
pub(crate) fn check_covariance(
    name: &'static str,
    a: &DMatrix<f64>,
    n: usize,
    kind: Definiteness,
) -> Result<(), EkfError> {
    check_shape(name, a, n, n)?;
    check_finite_matrix(name, a)?;
    let scale = a.amax();
    let tolerance = SYMMETRY_RTOL * scale;
    let mut worst = (0usize, 0usize, 0.0f64);
    for j in 0..n {
        for i in (j + 1)..n {
            let d = (a[(i, j)] - a[(j, i)]).abs();
            if d > worst.2 {
                worst = (i, j, d);
            }
        }
    }
    if worst.2 > tolerance {
        return Err(EkfError::NotSymmetric {
            name,
            row: worst.0,
            col: worst.1,
            asymmetry: worst.2,
            tolerance,
        });
    }
    let sym = symmetrised(a);
    match kind {
        Definiteness::Definite => {
            let mut l = DMatrix::zeros(n, n);
            cholesky(&sym, &mut l).map_err(|(pivot, value)| EkfError::NotPositiveDefinite { name, pivot, value })
        }
        Definiteness::Semi => {
            let is_diagonal = (0..n).all(|j| (0..n).all(|i| i == j || sym[(i, j)] == 0.0));
            let (min_eigenvalue, tolerance) = if is_diagonal {
                (sym.diagonal().min(), 0.0)
            } else {
                let eig = nalgebra::SymmetricEigen::new(sym);
                let max_abs = eig.eigenvalues.amax();
                (eig.eigenvalues.min(), PSD_FACTOR * n as f64 * f64::EPSILON * max_abs)
            };
            if min_eigenvalue < -tolerance {
                Err(EkfError::NotPositiveSemidefinite {
                    name,
                    min_eigenvalue,
                    tolerance,
                })
            } else {
                Ok(())
            }
        }
    }
}

/// `(A + Aᵀ) / 2`.
pub(crate) fn symmetrised(a: &DMatrix<f64>) -> DMatrix<f64> {
    let mut s = a.clone();
    symmetrise_in_place(&mut s);
    s
}

/// `A ← (A + Aᵀ) / 2`, exactly symmetric afterwards.
pub(crate) fn symmetrise_in_place(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    debug_assert_eq!(n, a.ncols());
    for j in 0..n {
        for i in (j + 1)..n {
            let avg = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = avg;
            a[(j, i)] = avg;
        }
    }
}

/// Lower Cholesky factor `L` (`A = L Lᵀ`) of a small symmetric matrix, written
/// into `l`. Reads the lower triangle of `a`. Fails with `(pivot, value)` at
/// the first pivot that is not a finite positive number. Used for `R` and the
/// `m × m` innovation covariance `S`; `O(m³)`.
pub(crate) fn cholesky(a: &DMatrix<f64>, l: &mut DMatrix<f64>) -> Result<(), (usize, f64)> {
    let n = a.nrows();
    l.fill(0.0);
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err((j, d));
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in (j + 1)..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    Ok(())
}

/// Solves `L Lᵀ y = b` in place (`b ← y`) with the factor from [`cholesky`].
pub(crate) fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}

/// Diagonal covariance `diag(σ₀², σ₁², …)` from standard deviations.
///
/// # Errors
/// [`EkfError::NonPositiveSigma`] if a σ is `<= 0` or not finite (σ > 0 is
/// required by eqs. (19) and (33)).
pub fn diagonal_covariance(name: &'static str, sigmas: &[f64]) -> Result<DMatrix<f64>, EkfError> {
    if let Some((index, &value)) = sigmas.iter().enumerate().find(|(_, s)| !(s.is_finite() && **s > 0.0)) {
        return Err(EkfError::NonPositiveSigma { name, index, value });
    }
    Ok(DMatrix::from_diagonal(&DVector::from_iterator(
        sigmas.len(),
        sigmas.iter().map(|s| s * s),
    )))
}

/// Isotropic covariance `σ² I` of size `dim`, e.g. `R = σ_r² I₄` (eq. 33).
///
/// # Errors
/// [`EkfError::NonPositiveSigma`] if σ is `<= 0` or not finite.
pub fn isotropic_covariance(name: &'static str, sigma: f64, dim: usize) -> Result<DMatrix<f64>, EkfError> {
    diagonal_covariance(name, &vec![sigma; dim])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_reproduces_matrix() {
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0]);
        let mut l = DMatrix::zeros(3, 3);
        cholesky(&a, &mut l).unwrap();
        let back = &l * l.transpose();
        assert!((back - &a).amax() <= 4.0 * f64::EPSILON * a.amax());
        let mut b = [1.0, -2.0, 0.5];
        cholesky_solve_in_place(&l, &mut b);
        let r = &a * DVector::from_column_slice(&b) - DVector::from_column_slice(&[1.0, -2.0, 0.5]);
        assert!(r.amax() <= 8.0 * f64::EPSILON * 5.0);
    }

    #[test]
    fn cholesky_reports_failing_pivot() {
        // Singular: second pivot is exactly 0.
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let mut l = DMatrix::zeros(2, 2);
        assert_eq!(cholesky(&a, &mut l), Err((1, 0.0)));
        let nan = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
        let mut l1 = DMatrix::zeros(1, 1);
        assert!(matches!(cholesky(&nan, &mut l1), Err((0, v)) if v.is_nan()));
    }

    #[test]
    fn covariance_checks_name_the_problem() {
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.4, 1.0]);
        assert!(matches!(
            check_covariance("Q", &asym, 2, Definiteness::Semi),
            Err(EkfError::NotSymmetric {
                name: "Q",
                row: 1,
                col: 0,
                ..
            })
        ));
        // Eigenvalues 3 and -1.
        let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        match check_covariance("P0", &indefinite, 2, Definiteness::Semi) {
            Err(EkfError::NotPositiveSemidefinite {
                name, min_eigenvalue, ..
            }) => {
                assert_eq!(name, "P0");
                assert!((min_eigenvalue + 1.0).abs() < 1e-14);
            }
            other => panic!("unexpected {other:?}"),
        }
        // PSD but singular: fine for Q, not for R.
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert_eq!(check_covariance("Q", &singular, 2, Definiteness::Semi), Ok(()));
        assert!(matches!(
            check_covariance("R", &singular, 2, Definiteness::Definite),
            Err(EkfError::NotPositiveDefinite {
                name: "R",
                pivot: 1,
                ..
            })
        ));
        let diag_neg = DMatrix::from_diagonal(&DVector::from_column_slice(&[1.0, -1e-30]));
        assert!(matches!(
            check_covariance("Q", &diag_neg, 2, Definiteness::Semi),
            Err(EkfError::NotPositiveSemidefinite { .. })
        ));
        let mut inf = DMatrix::identity(2, 2);
        inf[(1, 1)] = f64::INFINITY;
        assert!(matches!(
            check_covariance("P0", &inf, 2, Definiteness::Semi),
            Err(EkfError::NonFinite {
                name: "P0",
                row: 1,
                col: 1,
                ..
            })
        ));
        assert!(matches!(
            check_covariance("P0", &inf, 3, Definiteness::Semi),
            Err(EkfError::DimensionMismatch {
                what: "P0",
                expected: (3, 3),
                got: (2, 2)
            })
        ));
    }

    #[test]
    fn sigma_helpers_reject_non_positive() {
        assert_eq!(
            diagonal_covariance("sigma_eta", &[1.0, 0.0]),
            Err(EkfError::NonPositiveSigma {
                name: "sigma_eta",
                index: 1,
                value: 0.0
            })
        );
        assert!(matches!(
            isotropic_covariance("sigma_r", -1e-6, 4),
            Err(EkfError::NonPositiveSigma { index: 0, .. })
        ));
        assert!(isotropic_covariance("sigma_r", f64::NAN, 4).is_err());
        let r = isotropic_covariance("sigma_r", 1e-6, 4).unwrap();
        assert_eq!(r, DMatrix::identity(4, 4) * (1e-6 * 1e-6));
    }
}
