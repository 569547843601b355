//! The structure-exploiting back end.
//!
//! Update. With `U = P Hᵀ`, `S = H U + R` and `P` symmetric, `H P = Uᵀ`, so
//! for any gain `K` the Joseph form (eq. 41) expands exactly to
//!
//! ```text
//! (I - K H) P (I - K H)ᵀ + K R Kᵀ = P - K Uᵀ - U Kᵀ + K (H P Hᵀ + R) Kᵀ
//!                                 = P + K Vᵀ + V Kᵀ,   V = K S / 2 - U,
//! ```
//!
//! a symmetric rank-`2m` update: `2 n² m` flops for the lower half, with no
//! `n × n` product and no `K H`. For a selection `H`, `U` is a gather of
//! `m` columns of `P`.
//!
//! Predict. With `F = F₀ + D E_Jᵀ` (the `r` columns `J` of the correction
//! stored in `D`, `n × r`):
//!
//! ```text
//! G = F P = F₀ P + D P[J, :]             (P[J, :] = P[:, J]ᵀ by symmetry)
//! F P Fᵀ = G F₀ᵀ + G[:, J] Dᵀ
//! ```
//!
//! so `F` is never formed, and only the lower half of `G Fᵀ` is computed.
//! The `F₀ P` product stays a full `n³` product for a dense `F₀`; a modal or
//! block-diagonal `F₀` would remove it (not implemented yet).

use std::marker::PhantomData;

use nalgebra::DMatrix;

use super::{Backend, Jacobian, Observation, gather_columns, mirror_lower};
use crate::linalg::{DenseKernels, Op};

/// Structure-exploiting back end on kernels `K` (use [`crate::Faer`] for the
/// half-work lower-triangular products). Symmetrises by mirroring the
/// computed lower triangle.
#[derive(Debug, Clone)]
pub struct StructuredBackend<K: DenseKernels> {
    g: DMatrix<f64>,
    gathered: DMatrix<f64>,
    left: DMatrix<f64>,
    right: DMatrix<f64>,
    _kernels: PhantomData<K>,
}

impl<K: DenseKernels> Default for StructuredBackend<K> {
    fn default() -> Self {
        Self {
            g: DMatrix::zeros(0, 0),
            gathered: DMatrix::zeros(0, 0),
            left: DMatrix::zeros(0, 0),
            right: DMatrix::zeros(0, 0),
            _kernels: PhantomData,
        }
    }
}

impl<K: DenseKernels> Backend for StructuredBackend<K> {
    fn name(&self) -> String {
        format!("structured-{}", K::NAME)
    }

    fn prepare(&mut self, n: usize, m: usize) {
        self.g = DMatrix::zeros(n, n);
        self.left = DMatrix::zeros(n, 2 * m);
        self.right = DMatrix::zeros(n, 2 * m);
    }

    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        match f.densified() {
            Jacobian::SparseImplicit { .. } => unreachable!("densified above"),
            Jacobian::Dense(f) => {
                K::gemm(&mut self.g, false, 1.0, f, Op::N, p, Op::N);
                out.copy_from(q);
                K::gemm_lower(out, true, 1.0, &self.g, Op::N, f, Op::T);
            }
            Jacobian::BasePlusColumns { base, columns, values } => {
                let n = p.nrows();
                K::gemm(&mut self.g, false, 1.0, base, Op::N, p, Op::N);
                out.copy_from(q);
                if columns.is_empty() {
                    K::gemm_lower(out, true, 1.0, &self.g, Op::N, base, Op::T);
                } else {
                    if self.gathered.shape() != (n, columns.len()) {
                        self.gathered = DMatrix::zeros(n, columns.len());
                    }
                    // G = F₀ P + D P[:, J]ᵀ
                    gather_columns(p, columns, &mut self.gathered);
                    K::gemm(&mut self.g, true, 1.0, values, Op::N, &self.gathered, Op::T);
                    // lower(G F₀ᵀ + G[:, J] Dᵀ)
                    K::gemm_lower(out, true, 1.0, &self.g, Op::N, base, Op::T);
                    gather_columns(&self.g, columns, &mut self.gathered);
                    K::gemm_lower(out, true, 1.0, &self.gathered, Op::N, values, Op::T);
                }
            }
        }
        mirror_lower(out);
    }

    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>) {
        match h {
            Observation::Selection(indices) => gather_columns(p, indices, u),
            Observation::Dense(h) => K::gemm(u, false, 1.0, p, Op::N, h, Op::T),
        }
    }

    fn joseph_update(
        &mut self,
        p: &DMatrix<f64>,
        _h: Observation<'_>,
        k: &DMatrix<f64>,
        _r: &DMatrix<f64>,
        u: &DMatrix<f64>,
        s: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let m = k.ncols();
        // right = [V | K], left = [K | V], V = K S / 2 - U   (O(n m²))
        let mut v = self.right.columns_mut(0, m);
        v.copy_from(u);
        v.gemm(0.5, k, s, -1.0);
        self.right.columns_mut(m, m).copy_from(k);
        self.left.columns_mut(0, m).copy_from(k);
        self.left.columns_mut(m, m).copy_from(&self.right.columns(0, m));
        out.copy_from(p);
        K::gemm_lower(out, true, 1.0, &self.left, Op::N, &self.right, Op::T);
        mirror_lower(out);
    }
}
