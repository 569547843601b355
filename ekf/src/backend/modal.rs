//! The modal back end: a block-diagonal base plus a low-rank correction.
//!
//! In modal coordinates the rotor's transition matrix is block diagonal
//! (`Λ = T⁻¹ Φ T`: 2 × 2 blocks for complex pairs, 1 × 1 for real roots,
//! a few larger blocks for clusters of close roots), and the contact
//! couples the modes only through a low-rank term. A Jacobian
//! [`Jacobian::BlockLowRank`] is
//!
//! ```text
//! F = Λ + L Rᵀ              Λ block diagonal (BlockDiagonalMatrix), L, R dense n × r
//! ```
//!
//! and the predict expands exactly, with `P` symmetric:
//!
//! ```text
//! Y  = P R                           n × r,  n² r
//! Z  = Λ Y + L (Rᵀ Y) / 2            n × r,  O(n (b + r))
//! F P Fᵀ = Λ P Λᵀ + L Zᵀ + Z Lᵀ      lower half of a rank-2r update: n² r
//! Λ P Λᵀ = Λ (P Λᵀ)                  one sweep per side: 2 × 2 blocks touch
//!                                    two columns (rows), big blocks are one
//!                                    faer product each
//! ```
//!
//! so no `n × n` matrix is multiplied by another: `O(n² (r + b̄))` with `b̄`
//! the mean block size seen by a row, instead of the `3 n³` of a dense
//! predict. The blocks of size ≤ 2 together are a tridiagonal matrix, so
//! both sweeps are three vectorised column operations (`pulp`, AVX2 or
//! AVX-512 picked at run time); blocks larger than 2 go to faer.
//!
//! The update is the structured back end's rank-`2m` Joseph form (see
//! `structured.rs`); in modal coordinates `H` is dense (`m` rows of `T`), so
//! `U = P Hᵀ` is one `n × n` by `n × m` product.
//!
//! Other Jacobians (dense, base plus columns, sparse implicit) are handed to
//! the structured faer back end.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::{DMatrix, DVector};

use super::{Backend, Jacobian, Observation, mirror_lower};
use crate::EkfError;
use crate::StructuredFaer;

/// Blocks up to this size are swept by the tridiagonal kernel.
const SMALL: usize = 2;

/// A square block-diagonal matrix with contiguous blocks: the base `Λ` of
/// [`Jacobian::BlockLowRank`].
#[derive(Debug, Clone, PartialEq)]
pub struct BlockDiagonalMatrix {
    n: usize,
    /// `(start, block)` in order; the blocks tile `0..n`.
    blocks: Vec<(usize, DMatrix<f64>)>,
    /// The blocks of size ≤ 2 as a tridiagonal matrix (zero on the rows of
    /// larger blocks): `diag[i] = Λ[i, i]`, `sub[i] = Λ[i, i-1]`,
    /// `sup[i] = Λ[i, i+1]`.
    diag: Vec<f64>,
    sub: Vec<f64>,
    sup: Vec<f64>,
}

impl BlockDiagonalMatrix {
    /// The block-diagonal matrix with the given square blocks, in order.
    ///
    /// # Errors
    /// [`EkfError::ZeroDimension`] without blocks or with an empty block,
    /// [`EkfError::DimensionMismatch`] for a block that is not square,
    /// [`EkfError::NonFinite`] for a non-finite entry.
    pub fn new(blocks: Vec<DMatrix<f64>>) -> Result<Self, EkfError> {
        if blocks.is_empty() || blocks.iter().any(|b| b.nrows() == 0) {
            return Err(EkfError::ZeroDimension {
                what: "block of a block-diagonal matrix",
            });
        }
        let mut placed = Vec::with_capacity(blocks.len());
        let mut start = 0;
        for b in blocks {
            if !b.is_square() {
                return Err(EkfError::DimensionMismatch {
                    what: "block of a block-diagonal matrix",
                    expected: (b.nrows(), b.nrows()),
                    got: b.shape(),
                });
            }
            if let Some(idx) = b.iter().position(|v| !v.is_finite()) {
                return Err(EkfError::NonFinite {
                    name: "block of a block-diagonal matrix",
                    row: start + idx % b.nrows(),
                    col: start + idx / b.nrows(),
                    value: b.as_slice()[idx],
                });
            }
            let size = b.nrows();
            placed.push((start, b));
            start += size;
        }
        let n = start;
        let (mut diag, mut sub, mut sup) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for (s, b) in &placed {
            if b.nrows() <= SMALL {
                for i in 0..b.nrows() {
                    diag[s + i] = b[(i, i)];
                }
                if b.nrows() == 2 {
                    sub[s + 1] = b[(1, 0)];
                    sup[*s] = b[(0, 1)];
                }
            }
        }
        Ok(Self {
            n,
            blocks: placed,
            diag,
            sub,
            sup,
        })
    }

    /// The diagonal blocks of `a` with the given sizes (entries outside
    /// the blocks are dropped).
    ///
    /// # Errors
    /// As [`BlockDiagonalMatrix::new`], and [`EkfError::DimensionMismatch`] if
    /// `a` is not square or the sizes do not add up to its dimension.
    pub fn from_dense(a: &DMatrix<f64>, sizes: &[usize]) -> Result<Self, EkfError> {
        let total: usize = sizes.iter().sum();
        if !a.is_square() || total != a.nrows() {
            return Err(EkfError::DimensionMismatch {
                what: "block sizes of a block-diagonal matrix",
                expected: (total, total),
                got: a.shape(),
            });
        }
        let mut start = 0;
        let mut blocks = Vec::with_capacity(sizes.len());
        for &b in sizes {
            blocks.push(a.view((start, start), (b, b)).into_owned());
            start += b;
        }
        Self::new(blocks)
    }

    /// Dimension `n`.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The blocks with their first index.
    pub fn blocks(&self) -> impl Iterator<Item = (usize, &DMatrix<f64>)> {
        self.blocks.iter().map(|(s, b)| (*s, b))
    }

    /// The dense `n × n` matrix.
    pub fn to_dense(&self) -> DMatrix<f64> {
        let mut a = DMatrix::zeros(self.n, self.n);
        for (s, b) in &self.blocks {
            a.view_mut((*s, *s), b.shape()).copy_from(b);
        }
        a
    }

    /// `out ← Λ x` (`O(n b̄)`): the tridiagonal part in one pass, the
    /// blocks larger than 2 by `gemv`.
    pub fn mul_vec(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        let n = self.n;
        let (xs, o) = (x.as_slice(), out.as_mut_slice());
        if n == 1 {
            o[0] = self.diag[0] * xs[0];
        } else {
            o[0] = self.diag[0] * xs[0] + self.sup[0] * xs[1];
            o[n - 1] = self.diag[n - 1] * xs[n - 1] + self.sub[n - 1] * xs[n - 2];
            let it = o[1..n - 1]
                .iter_mut()
                .zip(&self.diag[1..n - 1])
                .zip(&self.sub[1..n - 1])
                .zip(&self.sup[1..n - 1])
                .zip(&xs[0..n - 2])
                .zip(&xs[1..n - 1])
                .zip(&xs[2..n]);
            for ((((((y, d), lo), up), xm), x0), xp) in it {
                *y = d * x0 + lo * xm + up * xp;
            }
        }
        for (s, b) in self.blocks.iter().filter(|(_, b)| b.nrows() > SMALL) {
            let l = b.nrows();
            let mut dst = out.rows_mut(*s, l);
            dst.gemv(1.0, b, &x.rows(*s, l), 0.0);
        }
    }

    /// `out ← Λᵀ x` (`O(n b̄)`).
    pub fn mul_transpose_vec(&self, x: &[f64], out: &mut [f64]) {
        for (s, b) in &self.blocks {
            let l = b.nrows();
            for c in 0..l {
                out[s + c] = b.column(c).iter().zip(&x[*s..s + l]).map(|(a, v)| a * v).sum();
            }
        }
    }

    /// `blockdiag(Λ, I_k)`: `k` more 1 × 1 identity blocks (the augmented
    /// parameters).
    pub fn with_identity(&self, k: usize) -> BlockDiagonalMatrix {
        let mut blocks: Vec<DMatrix<f64>> = self.blocks.iter().map(|(_, b)| b.clone()).collect();
        blocks.extend((0..k).map(|_| DMatrix::identity(1, 1)));
        Self::new(blocks).expect("finite blocks")
    }

    /// `Λ · Λ'` of two block-diagonal matrices with the same blocks.
    ///
    /// # Panics
    /// If the block sizes differ.
    pub fn mul(&self, other: &BlockDiagonalMatrix) -> BlockDiagonalMatrix {
        assert_eq!(self.blocks.len(), other.blocks.len(), "same block structure");
        let blocks = self
            .blocks
            .iter()
            .zip(&other.blocks)
            .map(|((s, a), (t, b))| {
                assert_eq!((s, a.shape()), (t, b.shape()), "same block structure");
                a * b
            })
            .collect();
        Self::new(blocks).expect("products of finite blocks")
    }

    /// The identity with this block structure.
    pub fn identity_like(&self) -> BlockDiagonalMatrix {
        let blocks = self
            .blocks
            .iter()
            .map(|(_, b)| DMatrix::identity(b.nrows(), b.nrows()))
            .collect();
        Self::new(blocks).expect("identity blocks")
    }

    /// `dst ← Λ src` on `k` columns (each of length `n`): `O(n b̄ k)`.
    fn apply_left(&self, src: &[f64], dst: &mut [f64], k: usize) {
        let n = self.n;
        pulp::Arch::new().dispatch(TriLeft {
            diag: &self.diag,
            sub: &self.sub,
            sup: &self.sup,
            src,
            dst,
            n,
            k,
        });
        for (s, b) in self.blocks.iter().filter(|(_, b)| b.nrows() > SMALL) {
            let l = b.nrows();
            let bv = MatRef::from_column_major_slice(b.as_slice(), l, l);
            let sv = MatRef::from_column_major_slice(src, n, k).submatrix(*s, 0, l, k);
            let dv = MatMut::from_column_major_slice_mut(dst, n, k).submatrix_mut(*s, 0, l, k);
            matmul(dv, Accum::Replace, bv, sv, 1.0, Par::Seq);
        }
    }

    /// `dst ← src Λᵀ` for an `n × n` `src`: `O(n² b̄)`.
    fn apply_right_transpose(&self, src: &[f64], dst: &mut [f64]) {
        let n = self.n;
        pulp::Arch::new().dispatch(TriRightT {
            diag: &self.diag,
            sub: &self.sub,
            sup: &self.sup,
            blocks: &self.blocks,
            src,
            dst,
            n,
        });
        for (s, b) in self.blocks.iter().filter(|(_, b)| b.nrows() > SMALL) {
            let l = b.nrows();
            let bv = MatRef::from_column_major_slice(b.as_slice(), l, l);
            let sv = MatRef::from_column_major_slice(src, n, n).submatrix(0, *s, n, l);
            let dv = MatMut::from_column_major_slice_mut(dst, n, n).submatrix_mut(0, *s, n, l);
            matmul(dv, Accum::Replace, sv, bv.transpose(), 1.0, Par::Seq);
        }
    }
}

/// `dst[:, c] ← T src[:, c]` with `T` the tridiagonal part, for `k`
/// columns; rows of big blocks get 0 (overwritten by the caller).
struct TriLeft<'a> {
    diag: &'a [f64],
    sub: &'a [f64],
    sup: &'a [f64],
    src: &'a [f64],
    dst: &'a mut [f64],
    n: usize,
    k: usize,
}

impl pulp::WithSimd for TriLeft<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            diag,
            sub,
            sup,
            src,
            dst,
            n,
            k,
        } = self;
        for c in 0..k {
            let h = &src[c * n..(c + 1) * n];
            let o = &mut dst[c * n..(c + 1) * n];
            if n == 1 {
                o[0] = diag[0] * h[0];
                continue;
            }
            o[0] = diag[0] * h[0] + sup[0] * h[1];
            o[n - 1] = diag[n - 1] * h[n - 1] + sub[n - 1] * h[n - 2];
            let it = o[1..n - 1]
                .iter_mut()
                .zip(&diag[1..n - 1])
                .zip(&sub[1..n - 1])
                .zip(&sup[1..n - 1])
                .zip(&h[0..n - 2])
                .zip(&h[1..n - 1])
                .zip(&h[2..n]);
            for ((((((out, d), lo), up), hm), h0), hp) in it {
                *out = d * h0 + lo * hm + up * hp;
            }
        }
    }
}

/// `dst[:, c] ← Σ_k Λ[c, k] src[:, k]` over the small blocks (columns of
/// big blocks are left for the caller).
struct TriRightT<'a> {
    diag: &'a [f64],
    sub: &'a [f64],
    sup: &'a [f64],
    blocks: &'a [(usize, DMatrix<f64>)],
    src: &'a [f64],
    dst: &'a mut [f64],
    n: usize,
}

impl pulp::WithSimd for TriRightT<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            diag,
            sub,
            sup,
            blocks,
            src,
            dst,
            n,
        } = self;
        for (s, b) in blocks {
            let s = *s;
            match b.nrows() {
                1 => {
                    let a = diag[s];
                    let x = &src[s * n..(s + 1) * n];
                    for (o, &v) in dst[s * n..(s + 1) * n].iter_mut().zip(x) {
                        *o = a * v;
                    }
                }
                2 => {
                    // dst[:, s] = Λ00 P[:, s] + Λ01 P[:, s+1]; dst[:, s+1] = Λ10 P[:, s] + Λ11 P[:, s+1]
                    let (a00, a01, a10, a11) = (diag[s], sup[s], sub[s + 1], diag[s + 1]);
                    let x0 = &src[s * n..(s + 1) * n];
                    let x1 = &src[(s + 1) * n..(s + 2) * n];
                    let (o0, o1) = dst[s * n..(s + 2) * n].split_at_mut(n);
                    for (((y0, y1), &u), &v) in o0.iter_mut().zip(o1.iter_mut()).zip(x0).zip(x1) {
                        *y0 = a00 * u + a01 * v;
                        *y1 = a10 * u + a11 * v;
                    }
                }
                _ => {}
            }
        }
    }
}

/// The modal back end; see the module docs. Falls back to the structured
/// faer back end for Jacobians that are not [`Jacobian::BlockLowRank`].
#[derive(Debug, Clone, Default)]
pub struct ModalBackend {
    fallback: StructuredFaer,
    /// `P Λᵀ`, `n × n`.
    h: DMatrix<f64>,
    /// Compacted non-zero pairs of the low-rank factor: `[L | Z]` and
    /// `[Z | L]`, `n × 2r`.
    left: DMatrix<f64>,
    right: DMatrix<f64>,
    /// `R` compacted, `Y = P R`, `Λ Y`, `Rᵀ Y`.
    rr: DMatrix<f64>,
    y: DMatrix<f64>,
    ly: DMatrix<f64>,
    small: DMatrix<f64>,
}

impl ModalBackend {
    /// `out ← lower(Λ P Λᵀ + L Zᵀ + Z Lᵀ + Q)`, mirrored.
    fn predict_block_low_rank(
        &mut self,
        p: &DMatrix<f64>,
        base: &BlockDiagonalMatrix,
        values: &DMatrix<f64>,
        q: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let n = p.nrows();
        assert_eq!(base.dim(), n, "base dimension");
        let r_all = values.ncols() / 2;
        // Non-zero pairs only (a model declares its largest rank and fills
        // zeros for the terms that are absent in a step).
        let active: Vec<usize> = (0..r_all)
            .filter(|&c| {
                values.column(c).iter().any(|v| *v != 0.0) && values.column(r_all + c).iter().any(|v| *v != 0.0)
            })
            .collect();
        let r = active.len();
        // H = P Λᵀ, out = Λ H (both full; Λ H is symmetric up to rounding and
        // only its lower half is kept).
        base.apply_right_transpose(p.as_slice(), self.h.as_mut_slice());
        base.apply_left(self.h.as_slice(), out.as_mut_slice(), n);
        if r > 0 {
            if self.rr.shape() != (n, r) {
                self.rr = DMatrix::zeros(n, r);
                self.y = DMatrix::zeros(n, r);
                self.ly = DMatrix::zeros(n, r);
                self.small = DMatrix::zeros(r, r);
                self.left = DMatrix::zeros(n, 2 * r);
                self.right = DMatrix::zeros(n, 2 * r);
            }
            for (a, &c) in active.iter().enumerate() {
                self.rr.column_mut(a).copy_from(&values.column(r_all + c));
                self.left.column_mut(a).copy_from(&values.column(c));
            }
            // Y = P R, Λ Y, Rᵀ Y
            let pv = MatRef::from_column_major_slice(p.as_slice(), n, n);
            let rv = MatRef::from_column_major_slice(self.rr.as_slice(), n, r);
            matmul(
                MatMut::from_column_major_slice_mut(self.y.as_mut_slice(), n, r),
                Accum::Replace,
                pv,
                rv,
                1.0,
                Par::Seq,
            );
            base.apply_left(self.y.as_slice(), self.ly.as_mut_slice(), r);
            self.small.gemm(1.0, &self.rr.transpose(), &self.y, 0.0);
            // Z = Λ Y + L (Rᵀ Y) / 2 into left[:, r..] and right[:, ..r]
            {
                let (l, mut z) = self.left.columns_range_pair_mut(0..r, r..2 * r);
                z.copy_from(&self.ly);
                z.gemm(0.5, &l, &self.small, 1.0);
            }
            self.right.columns_mut(0, r).copy_from(&self.left.columns(r, r));
            self.right.columns_mut(r, r).copy_from(&self.left.columns(0, r));
            use faer::linalg::matmul::triangular::{BlockStructure, matmul as tri};
            tri(
                MatMut::from_column_major_slice_mut(out.as_mut_slice(), n, n),
                BlockStructure::TriangularLower,
                Accum::Add,
                MatRef::from_column_major_slice(self.left.as_slice(), n, 2 * r),
                BlockStructure::Rectangular,
                MatRef::from_column_major_slice(self.right.as_slice(), n, 2 * r).transpose(),
                BlockStructure::Rectangular,
                1.0,
                Par::Seq,
            );
        }
        for j in 0..n {
            let (o, qc) = (
                &mut out.as_mut_slice()[j * n..(j + 1) * n],
                &q.as_slice()[j * n..(j + 1) * n],
            );
            for i in j..n {
                o[i] += qc[i];
            }
        }
        mirror_lower(out);
    }
}

impl Backend for ModalBackend {
    fn name(&self) -> String {
        "modal".into()
    }

    fn prepare(&mut self, n: usize, m: usize) {
        self.fallback.prepare(n, m);
        self.h = DMatrix::zeros(n, n);
    }

    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        match f {
            Jacobian::BlockLowRank { base, values } => self.predict_block_low_rank(p, base, values, q, out),
            other => self.fallback.predict_covariance(p, other, q, out),
        }
    }

    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>) {
        match h {
            Observation::Selection(_) => self.fallback.cross_covariance(p, h, u),
            Observation::Dense(h) => {
                let (n, m) = (p.nrows(), h.nrows());
                matmul(
                    MatMut::from_column_major_slice_mut(u.as_mut_slice(), n, m),
                    Accum::Replace,
                    MatRef::from_column_major_slice(p.as_slice(), n, n),
                    MatRef::from_column_major_slice(h.as_slice(), m, n).transpose(),
                    1.0,
                    Par::Seq,
                );
            }
        }
    }

    fn joseph_update(
        &mut self,
        p: &DMatrix<f64>,
        h: Observation<'_>,
        k: &DMatrix<f64>,
        r: &DMatrix<f64>,
        u: &DMatrix<f64>,
        s: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        // The structured rank-2m form, which does not use H.
        self.fallback.joseph_update(p, h, k, r, u, s, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DenseNalgebra;

    fn v(i: usize, j: usize, s: f64) -> f64 {
        ((i * 7 + j * 13) as f64 * 0.37 + s).sin()
    }

    /// Blocks of sizes 1, 2 and 5 in a mixed order.
    fn sample_base() -> BlockDiagonalMatrix {
        let sizes = [2usize, 1, 2, 5, 2, 1, 1, 2, 6, 2];
        let blocks = sizes
            .iter()
            .enumerate()
            .map(|(b, &l)| DMatrix::from_fn(l, l, |i, j| v(i + b, j, 0.3) * 0.9))
            .collect();
        BlockDiagonalMatrix::new(blocks).unwrap()
    }

    #[test]
    fn block_diagonal_products_equal_dense_ones() {
        let base = sample_base();
        let n = base.dim();
        let dense = base.to_dense();
        let x = DMatrix::from_fn(n, n, |i, j| v(i, j, 0.7));
        let mut got = DMatrix::zeros(n, n);
        base.apply_left(x.as_slice(), got.as_mut_slice(), n);
        assert!((&got - &dense * &x).amax() <= 1e-15 * x.amax());
        base.apply_right_transpose(x.as_slice(), got.as_mut_slice());
        assert!((&got - &x * dense.transpose()).amax() <= 1e-15 * x.amax());
        let xv = DVector::from_fn(n, |i, _| v(i, 1, 0.2));
        let mut yv = DVector::zeros(n);
        base.mul_vec(&xv, &mut yv);
        assert!((&yv - &dense * &xv).amax() <= 1e-15);
        assert_eq!(base.mul(&base).to_dense(), {
            let mut want = DMatrix::zeros(n, n);
            for (s, b) in base.blocks() {
                want.view_mut((s, s), b.shape()).copy_from(&(b * b));
            }
            want
        });
    }

    /// The modal predict against the dense one on the same `F = Λ + L Rᵀ`,
    /// with one of three rank-one pairs zero (skipped): 1e-14 of the
    /// largest entry (the same sums in another order).
    #[test]
    fn block_low_rank_predict_equals_the_dense_predict() {
        let base = sample_base();
        let n = base.dim();
        let a = DMatrix::from_fn(n, n, |i, j| v(i, j, 0.5));
        let p = &a * a.transpose() + DMatrix::identity(n, n);
        let b = DMatrix::from_fn(n, n, |i, j| v(i, j, 1.5));
        let q = &b * b.transpose() * 0.01;
        let mut values = DMatrix::from_fn(n, 6, |i, j| v(i, j, 0.9));
        values.column_mut(1).fill(0.0);
        let f = Jacobian::BlockLowRank {
            base: &base,
            values: &values,
        };
        let mut dense = DenseNalgebra::default();
        dense.prepare(n, 2);
        let mut want = DMatrix::zeros(n, n);
        dense.predict_covariance(&p, f, &q, &mut want);
        let mut f_dense = base.to_dense();
        f_dense.gemm(1.0, &values.columns(0, 3), &values.columns(3, 3).transpose(), 1.0);
        let direct = &f_dense * &p * f_dense.transpose() + &q;
        assert!(
            (&want - &direct).amax() <= 1e-13 * direct.amax(),
            "dense fallback assembles F"
        );
        let mut modal = ModalBackend::default();
        modal.prepare(n, 2);
        let mut got = DMatrix::zeros(n, n);
        modal.predict_covariance(&p, f, &q, &mut got);
        let err = (&got - &want).amax() / want.amax();
        assert!(err <= 1e-14, "relative difference {err:e}");
        assert_eq!(got, got.transpose(), "exactly symmetric");
    }

    #[test]
    fn bad_blocks_are_typed_errors() {
        assert!(matches!(
            BlockDiagonalMatrix::new(vec![]),
            Err(EkfError::ZeroDimension { .. })
        ));
        assert!(matches!(
            BlockDiagonalMatrix::new(vec![DMatrix::zeros(2, 3)]),
            Err(EkfError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            BlockDiagonalMatrix::new(vec![DMatrix::from_element(1, 1, f64::NAN)]),
            Err(EkfError::NonFinite { .. })
        ));
        assert!(matches!(
            BlockDiagonalMatrix::from_dense(&DMatrix::zeros(4, 4), &[2, 1]),
            Err(EkfError::DimensionMismatch { .. })
        ));
    }
}
