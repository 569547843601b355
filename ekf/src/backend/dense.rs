//! The reference back end: eqs. (37) and (41) evaluated literally with dense
//! matrices, as a textbook (and filterpy) does.

use std::marker::PhantomData;

use nalgebra::DMatrix;

use super::{Backend, Jacobian, Observation, assemble_block_low_rank};
use crate::linalg::{DenseKernels, Op};
use crate::validate::symmetrise_in_place;

/// Dense back end on kernels `K` ([`crate::Nalgebra`] or [`crate::Faer`]).
///
/// - Predict: assembles `F` (for a base-plus-columns Jacobian: `F₀` plus the
///   columns), then `F P Fᵀ + Q` with two full products.
/// - Update: forms `A = I - K H` (`H` dense, a selection is expanded), then
///   `A P Aᵀ + (K R) Kᵀ` with two full products.
/// - Symmetrises with `(P + Pᵀ) / 2`.
///
/// About `4 n³` flops per predict and per update.
#[derive(Debug, Clone)]
pub struct DenseBackend<K: DenseKernels> {
    f: DMatrix<f64>,
    tmp: DMatrix<f64>,
    a: DMatrix<f64>,
    h: DMatrix<f64>,
    kr: DMatrix<f64>,
    _kernels: PhantomData<K>,
}

impl<K: DenseKernels> Default for DenseBackend<K> {
    fn default() -> Self {
        Self {
            f: DMatrix::zeros(0, 0),
            tmp: DMatrix::zeros(0, 0),
            a: DMatrix::zeros(0, 0),
            h: DMatrix::zeros(0, 0),
            kr: DMatrix::zeros(0, 0),
            _kernels: PhantomData,
        }
    }
}

impl<K: DenseKernels> DenseBackend<K> {
    /// Writes the dense `H` of `h` into the workspace, or borrows it.
    fn dense_h<'a>(hbuf: &'a mut DMatrix<f64>, h: Observation<'a>) -> &'a DMatrix<f64> {
        match h {
            Observation::Dense(h) => h,
            Observation::Selection(indices) => {
                hbuf.fill(0.0);
                for (row, &i) in indices.iter().enumerate() {
                    hbuf[(row, i)] = 1.0;
                }
                hbuf
            }
        }
    }
}

impl<K: DenseKernels> Backend for DenseBackend<K> {
    fn name(&self) -> String {
        format!("dense-{}", K::NAME)
    }

    fn prepare(&mut self, n: usize, m: usize) {
        self.f = DMatrix::zeros(n, n);
        self.tmp = DMatrix::zeros(n, n);
        self.a = DMatrix::zeros(n, n);
        self.h = DMatrix::zeros(m, n);
        self.kr = DMatrix::zeros(n, m);
    }

    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        let f: &DMatrix<f64> = match f.densified() {
            Jacobian::Dense(f) => f,
            Jacobian::BasePlusColumns { base, columns, values } => {
                self.f.copy_from(base);
                for (c, &col) in columns.iter().enumerate() {
                    let mut dst = self.f.column_mut(col);
                    dst += values.column(c);
                }
                &self.f
            }
            Jacobian::BlockLowRank { base, values, pairs } => {
                assemble_block_low_rank(base, values, pairs, &mut self.f);
                &self.f
            }
            Jacobian::SparseImplicit { .. } => unreachable!("densified above"),
        };
        K::gemm(&mut self.tmp, false, 1.0, f, Op::N, p, Op::N);
        out.copy_from(q);
        K::gemm(out, true, 1.0, &self.tmp, Op::N, f, Op::T);
        symmetrise_in_place(out);
    }

    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>) {
        let h = Self::dense_h(&mut self.h, h);
        K::gemm(u, false, 1.0, p, Op::N, h, Op::T);
    }

    fn joseph_update(
        &mut self,
        p: &DMatrix<f64>,
        h: Observation<'_>,
        k: &DMatrix<f64>,
        r: &DMatrix<f64>,
        _u: &DMatrix<f64>,
        _s: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let h = Self::dense_h(&mut self.h, h);
        self.a.fill_with_identity();
        K::gemm(&mut self.a, true, -1.0, k, Op::N, h, Op::N);
        K::gemm(&mut self.tmp, false, 1.0, &self.a, Op::N, p, Op::N);
        K::gemm(out, false, 1.0, &self.tmp, Op::N, &self.a, Op::T);
        K::gemm(&mut self.kr, false, 1.0, k, Op::N, r, Op::N);
        K::gemm(out, true, 1.0, &self.kr, Op::N, k, Op::T);
        symmetrise_in_place(out);
    }
}
