//! Exact discretisation of η̇ = A η + B u through the block-matrix
//! exponential, so that A is never inverted (eqs. 15–16, `docs/reading.md`).
//!
//! ```text
//! expm([[A, B], [0, 0]] h) = [[Φ, Γ], [0, I]]
//! Φ = e^(A h),  Γ = ∫₀ʰ e^(A s) ds B   (= A⁻¹(Φ − I)B when A is invertible)
//! ```
//!
//! For inputs that are polynomials over the step, u(s) = Σ_j c_j s^j / j!,
//! the chain [[A, B, 0, …], [0, 0, I, …], …, [0, …, 0]] gives
//! Γ_j = ∫₀ʰ e^(A(h−s)) B s^j/j! ds in its first block row, and
//! η(h) = Φ η(0) + Σ_j Γ_j c_j exactly.

use nalgebra::DMatrix;

use crate::{ModelError, Rotor};

/// A zero-order-hold discretisation: η_{k+1} = Φ η_k + Γ u_k.
#[derive(Debug, Clone)]
pub struct Discrete {
    /// Sampling time in s.
    pub step: f64,
    /// Φ = A_d = e^(A h).
    pub phi: DMatrix<f64>,
    /// Γ = B_d (all inputs, in the order of [`crate::InputLayout`]).
    pub gamma: DMatrix<f64>,
}

/// Φ and Γ_0..Γ_degree for inputs that are polynomials of the given degree
/// over the step (see the module docs).
pub fn discretize_polynomial(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    h: f64,
    degree: usize,
) -> Result<(DMatrix<f64>, Vec<DMatrix<f64>>), ModelError> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(ModelError::Dimension {
            what: "state matrix A (columns)",
            expected: n,
            got: a.ncols(),
        });
    }
    if b.nrows() != n {
        return Err(ModelError::Dimension {
            what: "input matrix B (rows)",
            expected: n,
            got: b.nrows(),
        });
    }
    if !(h.is_finite() && h > 0.0) {
        return Err(ModelError::bad("step", h, "a finite number > 0"));
    }
    let m = b.ncols();
    let size = n + (degree + 1) * m;
    // In normalised time τ = s/h the chain has unit entries and block j is
    // Γ_j / h^j. B is scaled by σ so that its block is as large as A h: the
    // exponential's rounding is relative to the whole matrix, and the top
    // row is linear in B.
    let (a_norm, b_norm) = (a.abs().column_sum().max(), b.abs().column_sum().max());
    let sigma = if b_norm > 0.0 && a_norm > 0.0 {
        a_norm / b_norm
    } else {
        1.0
    };
    let mut big = DMatrix::zeros(size, size);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    big.view_mut((0, n), (n, m)).copy_from(&(b * (h * sigma)));
    for j in 0..degree {
        let r = n + j * m;
        for i in 0..m {
            big[(r + i, r + m + i)] = 1.0;
        }
    }
    // Balancing D⁻¹ X D (powers of two, exact) lowers the norm of this badly
    // scaled matrix (displacements, velocities and rotations in one state),
    // and with it the exponential's rounding: e^X = D e^(D⁻¹XD) D⁻¹.
    let d = balance(&mut big);
    let mut e = big.exp();
    for i in 0..size {
        for j in 0..size {
            e[(i, j)] *= d[i] / d[j];
        }
    }
    if e.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::Numerical(format!(
            "matrix exponential of the {size}×{size} block matrix is not finite (step {h} s)"
        )));
    }
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gammas = (0..=degree)
        .map(|j| e.view((0, n + j * m), (n, m)).into_owned() * (h.powi(j as i32) / sigma))
        .collect();
    Ok((phi, gammas))
}

/// Diagonal balancing in the manner of LAPACK's gebal (scaling only): scales
/// row i by 1/d_i and column i by d_i, powers of two, until the off-diagonal
/// row and column norms are within a factor of two. Returns d.
pub(crate) fn balance(x: &mut DMatrix<f64>) -> Vec<f64> {
    let n = x.nrows();
    let mut d = vec![1.0; n];
    for _sweep in 0..100 {
        let mut done = true;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += x[(j, i)].abs();
                    r += x[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let s = c + r;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / 2.0 {
                f *= 2.0;
                cc *= 2.0;
                rr /= 2.0;
            }
            while cc > rr * 2.0 {
                f /= 2.0;
                cc /= 2.0;
                rr *= 2.0;
            }
            if cc + rr < 0.95 * s {
                done = false;
                d[i] *= f;
                for j in 0..n {
                    x[(j, i)] *= f;
                    x[(i, j)] /= f;
                }
            }
        }
        if done {
            break;
        }
    }
    d
}

impl Rotor {
    /// Exact ZOH discretisation at sampling time `h` (eqs. 15–16): A_d, and
    /// B_d for every input (the contact columns are the paper's N_d M⁻¹N̄).
    pub fn discretize(&self, h: f64) -> Result<Discrete, ModelError> {
        let (phi, mut g) = discretize_polynomial(self.state_matrix(), self.input_matrix(), h, 0)?;
        Ok(Discrete {
            step: h,
            phi,
            gamma: g.remove(0),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scalar check: ẋ = a x + u with u(s) = c0 + c1 s + c2 s²/2 + c3 s³/6.
    #[test]
    fn polynomial_hold_is_exact_for_a_scalar_system() {
        let (a, h) = (-3.0f64, 0.2f64);
        let am = DMatrix::from_element(1, 1, a);
        let bm = DMatrix::from_element(1, 1, 1.0);
        let (phi, g) = discretize_polynomial(&am, &bm, h, 3).unwrap();
        assert!((phi[(0, 0)] - (a * h).exp()).abs() < 1e-15);
        // closed forms of ∫₀ʰ e^{a(h−s)} s^j/j! ds
        let e = (a * h).exp();
        let g0 = (e - 1.0) / a;
        let g1 = (e - 1.0 - a * h) / (a * a);
        let g2 = (e - 1.0 - a * h - (a * h).powi(2) / 2.0) / a.powi(3);
        let g3 = (e - 1.0 - a * h - (a * h).powi(2) / 2.0 - (a * h).powi(3) / 6.0) / a.powi(4);
        for (j, want) in [g0, g1, g2, g3].into_iter().enumerate() {
            assert!(
                (g[j][(0, 0)] - want).abs() <= 1e-13 * want.abs(),
                "Γ_{j}: {} vs {want}",
                g[j][(0, 0)]
            );
        }
    }

    /// Γ equals A⁻¹(Φ − I)B of eq. (15) on the paper rotor, where A is
    /// invertible.
    #[test]
    fn zoh_equals_paper_eq_15_when_a_is_invertible() {
        let rotor = Rotor::new(crate::presets::paper()).unwrap();
        let d = rotor.discretize(1e-3).unwrap();
        let a = rotor.state_matrix();
        let n = a.nrows();
        let rhs = (&d.phi - DMatrix::<f64>::identity(n, n)) * rotor.input_matrix();
        let lu = a.clone().lu();
        let want = lu.solve(&rhs).unwrap();
        let err = (&d.gamma - &want).norm() / want.norm();
        assert!(err < 1e-9, "relative difference {err}");
    }

    /// A free–free shaft has a singular A; the block exponential still gives
    /// Γ, and for the rigid-body translation Γ = h²/2 · M⁻¹-load.
    #[test]
    fn zoh_works_for_singular_a() {
        let rotor = Rotor::new(crate::presets::uniform_beam(4, 1.0, 0.02)).unwrap();
        let d = rotor.discretize(1e-3).unwrap();
        assert!(d.phi.iter().all(|v| v.is_finite()));
        // Φ of a rigid translation: y moves as y0 + v0 h
        let n = rotor.n_dof();
        let mut eta = nalgebra::DVector::zeros(2 * n);
        for node in 1..=rotor.n_nodes() {
            eta[n + crate::fe::dof_y(node)] = 1.0; // uniform velocity 1 m/s
        }
        let next = &d.phi * &eta;
        for node in 1..=rotor.n_nodes() {
            assert!((next[crate::fe::dof_y(node)] - 1e-3).abs() < 1e-12);
            assert!((next[n + crate::fe::dof_y(node)] - 1.0).abs() < 1e-9);
        }
    }
}
