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
//!
//! Block-diagonal `F₀`. When the pattern of `F₀` splits into independent
//! blocks after a permutation (the rotor without gyroscopic terms: the two
//! bending planes, plus the identity of the parameters), the predict runs
//! on the permuted `P`: `G = F₀ P` is one `b × b` by `b × n` product per
//! block and `G F₀ᵀ` one `n × b` by `b × b` product per block, `2 n Σ b²`
//! flops instead of `3 n³` (half for two equal planes). The partition is
//! found once per base (union–find on its non-zero pattern, O(n²)) and
//! cached; the base of a `BasePlusColumns` Jacobian is constant by contract.
//! In modal (block-diagonal) coordinates the predict needs no `n × n`
//! product at all: that is [`super::ModalBackend`] on a
//! [`Jacobian::BlockLowRank`].

use std::marker::PhantomData;

use nalgebra::DMatrix;

use super::{Backend, Jacobian, Observation, assemble_block_low_rank, gather_columns, mirror_lower};
use crate::linalg::{DenseKernels, Op};

/// Structure-exploiting back end on kernels `K` (use [`crate::Faer`] for the
/// half-work lower-triangular products). Symmetrises by mirroring the
/// computed lower triangle.
#[derive(Debug, Clone)]
pub struct StructuredBackend<K: DenseKernels> {
    g: DMatrix<f64>,
    /// The assembled `F` of a [`Jacobian::BlockLowRank`] (the modal back
    /// end's Jacobian, taken here as dense).
    f: DMatrix<f64>,
    gathered: DMatrix<f64>,
    left: DMatrix<f64>,
    right: DMatrix<f64>,
    plan: Option<BlockPlan>,
    _kernels: PhantomData<K>,
}

/// The block partition of a base `F₀` (see the module docs) and the
/// permuted work space.
#[derive(Debug, Clone)]
struct BlockPlan {
    /// Identity of the base it was made for: address, size and diagonal.
    key: (usize, usize),
    diagonal: Vec<f64>,
    /// Permuted position → index, and index → permuted position.
    perm: Vec<usize>,
    pos: Vec<usize>,
    /// (start, length) of each block in the permuted order, and its dense
    /// block of `F₀`.
    blocks: Vec<(usize, usize, DMatrix<f64>)>,
    pp: DMatrix<f64>,
    gp: DMatrix<f64>,
    outp: DMatrix<f64>,
    dp: DMatrix<f64>,
}

impl BlockPlan {
    /// `None` if `base` does not split into at least two blocks.
    fn new(base: &DMatrix<f64>) -> Option<Self> {
        let n = base.nrows();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for j in 0..n {
            for i in 0..n {
                if base[(i, j)] != 0.0 {
                    let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                    if ri != rj {
                        parent[ri.max(rj)] = ri.min(rj);
                    }
                }
            }
        }
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let mut group_of = vec![usize::MAX; n];
        for i in 0..n {
            let r = root(&mut parent, i);
            if group_of[r] == usize::MAX {
                group_of[r] = groups.len();
                groups.push(Vec::new());
            }
            groups[group_of[r]].push(i);
        }
        if groups.len() < 2 {
            return None;
        }
        let mut perm = Vec::with_capacity(n);
        let mut blocks = Vec::new();
        for g in groups {
            let b = DMatrix::from_fn(g.len(), g.len(), |i, j| base[(g[i], g[j])]);
            blocks.push((perm.len(), g.len(), b));
            perm.extend(g);
        }
        let mut pos = vec![0; n];
        for (p, &i) in perm.iter().enumerate() {
            pos[i] = p;
        }
        Some(Self {
            key: (base.as_ptr() as usize, n),
            diagonal: base.diagonal().iter().copied().collect(),
            perm,
            pos,
            blocks,
            pp: DMatrix::zeros(n, n),
            gp: DMatrix::zeros(n, n),
            outp: DMatrix::zeros(n, n),
            dp: DMatrix::zeros(0, 0),
        })
    }

    fn fits(&self, base: &DMatrix<f64>) -> bool {
        self.key == (base.as_ptr() as usize, base.nrows()) && base.diagonal().iter().eq(self.diagonal.iter())
    }

    /// `out ← lower(F P Fᵀ + Q)` with `F = F₀ + D E_Jᵀ`, on the permuted
    /// blocks; `gathered` is `n × r` work space.
    fn predict(
        &mut self,
        p: &DMatrix<f64>,
        columns: &[usize],
        values: &DMatrix<f64>,
        q: &DMatrix<f64>,
        gathered: &mut DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        use faer::linalg::matmul::matmul;
        use faer::{Accum, MatMut, MatRef, Par};
        let n = p.nrows();
        let r = columns.len();
        let perm = &self.perm;
        for j in 0..n {
            for i in 0..n {
                self.pp[(i, j)] = p[(perm[i], perm[j])];
                self.outp[(i, j)] = q[(perm[i], perm[j])];
            }
        }
        let pp = MatRef::from_column_major_slice(self.pp.as_slice(), n, n);
        // G = F₀ P, block rows
        {
            let mut gp = MatMut::from_column_major_slice_mut(self.gp.as_mut_slice(), n, n);
            for (s, l, b) in &self.blocks {
                let bv = MatRef::from_column_major_slice(b.as_slice(), *l, *l);
                matmul(
                    gp.as_mut().submatrix_mut(*s, 0, *l, n),
                    Accum::Replace,
                    bv,
                    pp.submatrix(*s, 0, *l, n),
                    1.0,
                    Par::Seq,
                );
            }
        }
        if r > 0 {
            // G += D P[:, J]ᵀ (permuted rows of D, permuted columns J)
            if self.dp.shape() != (n, r) {
                self.dp = DMatrix::zeros(n, r);
            }
            for c in 0..r {
                for i in 0..n {
                    self.dp[(i, c)] = values[(perm[i], c)];
                    gathered[(i, c)] = self.pp[(i, self.pos[columns[c]])];
                }
            }
            let gp = MatMut::from_column_major_slice_mut(self.gp.as_mut_slice(), n, n);
            let dp = MatRef::from_column_major_slice(self.dp.as_slice(), n, r);
            let ga = MatRef::from_column_major_slice(gathered.as_slice(), n, r);
            matmul(gp, Accum::Add, dp, ga.transpose(), 1.0, Par::Seq);
        }
        // out = Q + G F₀ᵀ (block columns) + G[:, J] Dᵀ
        {
            let gp = MatRef::from_column_major_slice(self.gp.as_slice(), n, n);
            let mut outp = MatMut::from_column_major_slice_mut(self.outp.as_mut_slice(), n, n);
            for (s, l, b) in &self.blocks {
                let bv = MatRef::from_column_major_slice(b.as_slice(), *l, *l);
                matmul(
                    outp.as_mut().submatrix_mut(0, *s, n, *l),
                    Accum::Add,
                    gp.submatrix(0, *s, n, *l),
                    bv.transpose(),
                    1.0,
                    Par::Seq,
                );
            }
        }
        if r > 0 {
            for c in 0..r {
                for i in 0..n {
                    gathered[(i, c)] = self.gp[(i, self.pos[columns[c]])];
                }
            }
            let outp = MatMut::from_column_major_slice_mut(self.outp.as_mut_slice(), n, n);
            let dp = MatRef::from_column_major_slice(self.dp.as_slice(), n, r);
            let ga = MatRef::from_column_major_slice(gathered.as_slice(), n, r);
            matmul(outp, Accum::Add, ga, dp.transpose(), 1.0, Par::Seq);
        }
        // back to the original order (lower half; the caller mirrors it)
        let pos = &self.pos;
        for j in 0..n {
            for i in j..n {
                out[(i, j)] = self.outp[(pos[i], pos[j])];
            }
        }
    }
}

impl<K: DenseKernels> Default for StructuredBackend<K> {
    fn default() -> Self {
        Self {
            g: DMatrix::zeros(0, 0),
            f: DMatrix::zeros(0, 0),
            gathered: DMatrix::zeros(0, 0),
            left: DMatrix::zeros(0, 0),
            right: DMatrix::zeros(0, 0),
            plan: None,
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
            Jacobian::BlockLowRank { base, values, pairs } => {
                let n = p.nrows();
                if self.f.shape() != (n, n) {
                    self.f = DMatrix::zeros(n, n);
                }
                assemble_block_low_rank(base, values, pairs, &mut self.f);
                K::gemm(&mut self.g, false, 1.0, &self.f, Op::N, p, Op::N);
                out.copy_from(q);
                K::gemm_lower(out, true, 1.0, &self.g, Op::N, &self.f, Op::T);
            }
            Jacobian::Dense(f) => {
                K::gemm(&mut self.g, false, 1.0, f, Op::N, p, Op::N);
                out.copy_from(q);
                K::gemm_lower(out, true, 1.0, &self.g, Op::N, f, Op::T);
            }
            Jacobian::BasePlusColumns { base, columns, values } => {
                let n = p.nrows();
                if !self.plan.as_ref().is_some_and(|plan| plan.fits(base)) {
                    self.plan = BlockPlan::new(base);
                }
                if let Some(plan) = self.plan.as_mut() {
                    if self.gathered.shape() != (n, columns.len()) {
                        self.gathered = DMatrix::zeros(n, columns.len());
                    }
                    plan.predict(p, columns, values, q, &mut self.gathered, out);
                    mirror_lower(out);
                    return;
                }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DenseNalgebra, Faer};

    /// A base whose pattern splits into three interleaved blocks (indices
    /// 0, 3, 6, 9 / 1, 4, 7 / 2, 5, 8), a correction in three columns, and
    /// a symmetric positive definite P: the block path equals the dense
    /// product to 1e-14 of the largest entry, and is the one taken.
    #[test]
    fn block_diagonal_base_equals_the_dense_predict() {
        let n = 10;
        let v = |i: usize, j: usize, s: f64| ((i * 7 + j * 13) as f64 * 0.37 + s).sin();
        let base = DMatrix::from_fn(n, n, |i, j| if i % 3 == j % 3 { v(i, j, 0.1) } else { 0.0 });
        let a = DMatrix::from_fn(n, n, |i, j| v(i, j, 0.5));
        let p = &a * a.transpose() + DMatrix::identity(n, n);
        let q = DMatrix::from_fn(n, n, |i, j| if i == j { 0.1 + i as f64 * 0.01 } else { 0.0 });
        let columns = [4usize, 0, 8];
        let values = DMatrix::from_fn(n, 3, |i, j| v(i, j, 0.9));
        let f = Jacobian::BasePlusColumns {
            base: &base,
            columns: &columns,
            values: &values,
        };
        let mut dense = DenseNalgebra::default();
        dense.prepare(n, 2);
        let mut want = DMatrix::zeros(n, n);
        dense.predict_covariance(&p, f, &q, &mut want);
        let mut structured = StructuredBackend::<Faer>::default();
        structured.prepare(n, 2);
        let mut got = DMatrix::zeros(n, n);
        structured.predict_covariance(&p, f, &q, &mut got);
        assert_eq!(structured.plan.as_ref().map(|p| p.blocks.len()), Some(3));
        let err = (&got - &want).amax() / want.amax();
        assert!(err <= 1e-14, "relative difference {err:e}");
        assert_eq!(got, got.transpose(), "exactly symmetric");
    }
}
