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
//! F P Fᵀ = Λ P Λᵀ + L Zᵀ + Z Lᵀ      a rank-2r update: n² r for the lower half
//! Λ P Λᵀ = Λ W,  W = P Λᵀ            W: 2 × 2 blocks combine two columns of P,
//!                                    big blocks a register-tile product each
//!                                    (faer's above 32 × 32; Λ_I W[I, :] in
//!                                    place up to 16 × 16)
//! ```
//!
//! so no `n × n` matrix is multiplied by another: `O(n² (r + b̄))` with `b̄`
//! the mean block size seen by a row, instead of the `3 n³` of a dense
//! predict. The rows of `W` of the blocks larger than 2 are replaced by
//! `Λ_I W[I, :]` ([`big_columns`], [`big_rows`]); then `Λ W` is
//! tridiagonal-times-`W` on every row (on a run of rows without
//! neighbours, the diagonal term only), and one
//! sweep over the lower half adds `Q` and the rank terms and writes both
//! halves: in tiles of 4 columns with the mirror transposed in registers
//! where AVX2 and FMA are available ([`TileSweep`]), otherwise column by
//! column ([`LowerSweep`], `pulp`), the same values bit for bit.
//!
//! The update is `U = P⁻ Hᵀ` (a panel product) and `P⁺ = P⁻ + K Vᵀ + V Kᵀ`
//! (`V = K S / 2 - U`, the structured back end's rank-`2m` Joseph form) by
//! the same tiled sweep in its plain mode, where each entry's chain starts
//! from `P⁻` ([`joseph_sweep`]). `Ekf::step` runs predict and update in one
//! call ([`Backend::prior_cross_covariance`], [`Backend::fused_covariance`]).
//!
//! Where every block of `Λ` is 1 × 1 or 2 × 2 and no 2 × 2 block is far
//! from normal ([`departure_2x2`], at most [`ONE_SWEEP_DEPARTURE`]; the
//! estimator's basis of the paper rotor), the fused step does not form
//! `P⁻` (session 17):
//!
//! ```text
//! U  = Λ (P (Λᵀ Hᵀ)) + A (Bᵀ Hᵀ) + Q Hᵀ    = P⁻ Hᵀ,  A = [L | Z], B = [Z | L]
//! N  = G S G - 2 G,  G = S⁻¹               m × m
//! P⁺ = Λ W + Q + [L | Z | U] [Z | L | U N]ᵀ   one sweep, rank 2r + m
//! ```
//!
//! (`Q Hᵀ` kept between steps), one sweep instead of two. `P⁻ + U N Uᵀ` is
//! the Joseph form `P⁻ - K Uᵀ - U Kᵀ + K S Kᵀ` of the gain `K = U G`
//! exactly, with `m` rank terms instead of the `2m` of `[K | V] [V | K]ᵀ`
//! (which holds for any `K`); `U G` is the filter's gain to rounding, and
//! the Joseph form is stationary in the gain there. This `U` is not the
//! product with the `P⁻` that the two-sweep path forms, only equal to it to
//! rounding of the reordered sums: measured against the separate predict
//! and update along the paper's run into contact, 5.6e-18 of a state's
//! standard deviation and 2.0e-14 of `√(P_ii P_jj)` (paper), 6.9e-14 and
//! 2.4e-14 (stabilised; `tests/modal_fused_step.rs`). On every other
//! base, and with [`ModalBackend::two_sweeps`] on every base, the fused
//! step runs the same kernels on the same operands as the separate
//! predict and update, so the two paths agree bit for bit. (Until session
//! 11 the fused step took `U` from the old `P` on every base; with the
//! 301-state blocks of the 128-element mesh that `U` differed from the
//! product with the sweep's `P⁻` by 1e-9, and the filter lost positive
//! definiteness: `docs/performance.md`.)
//!
//! Other Jacobians (dense, base plus columns, sparse implicit) are handed to
//! the structured faer back end.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::{DMatrix, DVector};

use super::{Backend, Jacobian, Observation, UpdateTerms};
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
    /// The same for `Λᵀ`: `sub_t[i] = Λ[i-1, i]`, `sup_t[i] = Λ[i+1, i]`.
    sub_t: Vec<f64>,
    sup_t: Vec<f64>,
    /// The largest departure from normality ([`departure_2x2`]) of the
    /// 2 × 2 blocks (1 without any).
    small_departure: f64,
    /// `diag` with 1 on the rows of blocks larger than 2: the modal
    /// sweep's diagonal, whose `W` holds `Λ W` on those rows.
    diag_sweep: Vec<f64>,
    /// The blocks larger than 2 in the layouts of the sweep's products.
    big: Vec<BigBlock>,
    /// `coupled[i]`: the number of rows before `i` with `sub` or `sup`
    /// non-zero (length `n + 1`), so that the sweep tells a run of rows
    /// without neighbours in `O(1)`.
    coupled: Vec<u32>,
}

/// `c[i]` = the number of rows `r < i` with `sub[r] ≠ 0` or `sup[r] ≠ 0`.
fn coupled_prefix(sub: &[f64], sup: &[f64]) -> Vec<u32> {
    let mut c = Vec::with_capacity(sub.len() + 1);
    c.push(0u32);
    for (l, u) in sub.iter().zip(sup) {
        let last = *c.last().expect("not empty");
        c.push(last + u32::from(*l != 0.0 || *u != 0.0));
    }
    c
}

/// Henrici's departure from normality of a 2 × 2 matrix `b` after the
/// diagonal similarity that balances its off-diagonal entries (to
/// `±√|b₀₁ b₁₀|`), as the ratio `‖b‖_F² / (|λ₁|² + |λ₂|²)`: 1 for a
/// scaled rotation or a triangular matrix, larger the more the entries'
/// products cancel; `∞` for a nilpotent one. The balancing matters
/// because the modal basis scales each block's two coordinates freely (a
/// complex pair of the paper rotor is `[[0.962, 68.6], [-0.00035, 0.962]]`,
/// a rotation in coordinates of very different sizes), and rounding
/// errors, relative to each operation, do not see such a scaling.
fn departure_2x2(b: &DMatrix<f64>) -> f64 {
    let (a, d) = (b[(0, 0)], b[(1, 1)]);
    let bc = b[(0, 1)] * b[(1, 0)];
    let f = a * a + d * d + 2.0 * bc.abs();
    let (tr, det) = (a + d, a * d - bc);
    // |λ₁|² + |λ₂|²: 2 |det| for a complex pair, tr² - 2 det for real roots
    let eig = if tr * tr < 4.0 * det {
        2.0 * det.abs()
    } else {
        tr * tr - 2.0 * det
    };
    if eig == 0.0 { f64::INFINITY } else { f / eig }
}

/// A block `Λ_J` larger than 2 of a [`BlockDiagonalMatrix`], laid out for
/// [`big_columns`] and [`big_rows`].
#[derive(Debug, Clone, PartialEq)]
struct BigBlock {
    /// First index `s` and size `l`.
    start: usize,
    len: usize,
    /// `Λ_Jᵀ`, column major (`l × l`: column `c` is row `c` of the block).
    transposed: Vec<f64>,
    /// The block's columns, each padded with zeros to `rows` entries
    /// (`l` rounded up to a multiple of 8, whole AVX-512 registers).
    padded: Vec<f64>,
    rows: usize,
}

impl BigBlock {
    fn new(start: usize, b: &DMatrix<f64>) -> Self {
        let len = b.nrows();
        let rows = len.div_ceil(8) * 8;
        let mut padded = vec![0.0; rows * len];
        for (k, col) in b.column_iter().enumerate() {
            padded[k * rows..k * rows + len].copy_from_slice(col.as_slice());
        }
        Self {
            start,
            len,
            transposed: b.transpose().as_slice().to_vec(),
            padded,
            rows,
        }
    }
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
        let mut diag_sweep = diag.clone();
        for (s, b) in placed.iter().filter(|(_, b)| b.nrows() > SMALL) {
            diag_sweep[*s..s + b.nrows()].fill(1.0);
        }
        let big = placed
            .iter()
            .filter(|(_, b)| b.nrows() > SMALL)
            .map(|(s, b)| BigBlock::new(*s, b))
            .collect();
        let coupled = coupled_prefix(&sub, &sup);
        let (mut sub_t, mut sup_t) = (vec![0.0; n], vec![0.0; n]);
        // Λᵀ[i, i-1] = Λ[i-1, i], Λᵀ[i, i+1] = Λ[i+1, i]
        sub_t[1..].copy_from_slice(&sup[..n - 1]);
        sup_t[..n - 1].copy_from_slice(&sub[1..]);
        let small_departure = placed
            .iter()
            .filter(|(_, b)| b.nrows() == 2)
            .map(|(_, b)| departure_2x2(b))
            .fold(1.0, f64::max);
        Ok(Self {
            n,
            blocks: placed,
            diag,
            sub,
            sup,
            sub_t,
            sup_t,
            small_departure,
            diag_sweep,
            big,
            coupled,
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
    /// blocks larger than 2 as nalgebra's `gemv` sums them; compiled for
    /// the best instruction set `pulp` finds (plain multiplies and adds,
    /// lane by lane: the same bits on every one).
    pub fn mul_vec(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        pulp::Arch::new().dispatch(MulVec {
            base: self,
            x: x.as_slice(),
            out: out.as_mut_slice(),
        });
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

    /// Whether the default [`ModalBackend`]'s fused step takes `U` from the
    /// old `P` and `P⁺` in one sweep on this base: every block 1 × 1 or
    /// 2 × 2, and no 2 × 2 block far from normal (Henrici's departure
    /// `‖b‖_F² / (|λ₁|² + |λ₂|²)` after balancing its off-diagonal entries
    /// at most 10). Otherwise it takes two sweeps, bit for bit the separate
    /// predict and update. The estimator's basis of a rotor depends on the
    /// SIMD path faer takes, so the answer can differ between CPUs.
    pub fn allows_one_sweep(&self) -> bool {
        self.big.is_empty() && self.small_departure <= ONE_SWEEP_DEPARTURE
    }

    /// `dst ← Λ src` on `k` columns (each of length `n`): `O(n b̄ k)`.
    fn apply_left(&self, src: &[f64], dst: &mut [f64], k: usize) {
        self.apply(false, src, dst, k);
    }

    /// `dst ← Λᵀ src` on `k` columns, as [`BlockDiagonalMatrix::apply_left`].
    fn apply_left_transposed(&self, src: &[f64], dst: &mut [f64], k: usize) {
        self.apply(true, src, dst, k);
    }

    fn apply(&self, transposed: bool, src: &[f64], dst: &mut [f64], k: usize) {
        let n = self.n;
        let (sub, sup) = if transposed {
            (&self.sub_t, &self.sup_t)
        } else {
            (&self.sub, &self.sup)
        };
        pulp::Arch::new().dispatch(TriLeft {
            diag: &self.diag,
            sub,
            sup,
            src,
            dst,
            n,
            k,
        });
        if self.big.is_empty() {
            return;
        }
        for (s, b) in self.blocks.iter().filter(|(_, b)| b.nrows() > SMALL) {
            let l = b.nrows();
            let bv = MatRef::from_column_major_slice(b.as_slice(), l, l);
            let bv = if transposed { bv.transpose() } else { bv };
            let sv = MatRef::from_column_major_slice(src, n, k).submatrix(*s, 0, l, k);
            let dv = MatMut::from_column_major_slice_mut(dst, n, k).submatrix_mut(*s, 0, l, k);
            matmul(dv, Accum::Replace, bv, sv, 1.0, Par::Seq);
        }
    }
}

/// The body of [`BlockDiagonalMatrix::mul_vec`].
struct MulVec<'a> {
    base: &'a BlockDiagonalMatrix,
    x: &'a [f64],
    out: &'a mut [f64],
}

impl pulp::WithSimd for MulVec<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let Self { base, x, out } = self;
        let n = base.n;
        TriLeft {
            diag: &base.diag,
            sub: &base.sub,
            sup: &base.sup,
            src: x,
            dst: &mut *out,
            n,
            k: 1,
        }
        .with_simd(simd);
        // the big blocks as nalgebra's `gemv` sums them (`y = b₀ x₀`, then
        // `y += b_j x_j` column by column, plain multiplies and adds), on
        // the padded columns without its per-column views; blocks of up to
        // 16 states with `y` in registers
        for blk in &base.big {
            let (s, l, rows) = (blk.start, blk.len, blk.rows);
            let (y, xb) = (&mut out[s..s + l], &x[s..s + l]);
            match rows {
                8 => block_times::<8>(&blk.padded, xb, y),
                16 => block_times::<16>(&blk.padded, xb, y),
                _ => block_times_long(&blk.padded, rows, xb, y),
            }
        }
    }
}

/// `y ← B x` for a big block `B` of `l = y.len() ≤ R` states with its
/// columns padded to `R` rows (`padded`): `acc = b₀ x₀`, then
/// `acc += b_j x_j`, on whole padded columns (the pad rows are
/// discarded), so each entry sees the operations of nalgebra's `gemv`.
#[inline(always)]
fn block_times<const R: usize>(padded: &[f64], xb: &[f64], y: &mut [f64]) {
    let l = y.len();
    let mut cols = padded.chunks_exact(R);
    let first: &[f64; R] = cols.next().expect("a block of at least 3").try_into().expect("R rows");
    let mut acc = [0.0; R];
    for (a, b) in acc.iter_mut().zip(first) {
        *a = b * xb[0];
    }
    for (bj, xj) in cols.zip(&xb[1..l]) {
        let bj: &[f64; R] = bj.try_into().expect("R rows");
        for (a, b) in acc.iter_mut().zip(bj) {
            *a += b * xj;
        }
    }
    let (whole, rest) = y.split_at_mut(l / 8 * 8);
    for (chunk, a) in whole.chunks_exact_mut(8).zip(acc.chunks_exact(8)) {
        chunk.copy_from_slice(a);
    }
    let tail: &[f64; 8] = acc[l / 8 * 8..].first_chunk().unwrap_or(&[0.0; 8]);
    store_head(rest, tail);
}

/// As [`block_times`] for blocks of more than 16 states.
#[inline(always)]
fn block_times_long(padded: &[f64], rows: usize, xb: &[f64], y: &mut [f64]) {
    let mut cols = padded.chunks_exact(rows);
    let first = cols.next().expect("a block of at least 3");
    for (yi, b) in y.iter_mut().zip(first) {
        *yi = b * xb[0];
    }
    for (bj, xj) in cols.zip(&xb[1..]) {
        for (yi, b) in y.iter_mut().zip(bj) {
            *yi += b * xj;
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

/// `out[i, j] = out[j, i] ← Σ_k T[i, k] W[k, j] + Q[i, j] + Σ_c A[i, c] B[j, c]`
/// for `i ≥ j`, one column `j` at a time, with `T` tridiagonal (`diag`,
/// `sub`, `sup`). `A`, `B` are `n × k`; `W` is stored with a zero row above
/// and below each column (leading dimension `n + 2`), so every row reads its
/// neighbours without a special case. The modal back end passes `W = P Λᵀ`
/// with the rows of the blocks larger than 2 replaced by `Λ W` and `T = 1`
/// there, so `T W` is `Λ P Λᵀ` on every row.
///
/// Each entry is one chain of fused multiply–adds,
/// `fma(u, W[i+1], fma(l, W[i-1], fma(d, W[i], Q)))` (only
/// `fma(d, W[i], Q)` on a row with `l = u = 0`, which differs from the
/// full chain only in the sign of a zero) then `fma(A[i, c], B[j, c], ·)`
/// for `c = 0, 1, …`, accumulated in registers for up to 32 rows and stored
/// once into the lower half and once, transposed, into the upper half (so
/// the result is exactly symmetric without a mirror pass). A column's rows
/// go in chunks of 32, 16, 8 and 4; the last 1–3 rows are a chunk of 4
/// ending at row `n - 1` that overlaps the previous one (recomputing the
/// same values in the same order); only columns with fewer than 4 rows in
/// the lower half go entry by entry.
struct LowerSweep<'a> {
    inputs: SweepInputs<'a>,
    out: &'a mut [f64],
}

/// The read-only operands of [`LowerSweep`]. With `plain`, the chain of
/// an entry starts from `w[j n + i]` (`w` an unpadded `n × n` matrix, the
/// update's `P⁻`) instead of `d W[i] + l W[i-1] + u W[i+1] + Q`, and
/// `diag`, `sub`, `sup`, `coupled` and `q` are not read. `coupled` is the
/// prefix count of [`coupled_prefix`] (length `n + 1`).
struct SweepInputs<'a> {
    plain: bool,
    diag: &'a [f64],
    sub: &'a [f64],
    sup: &'a [f64],
    coupled: &'a [u32],
    w: &'a [f64],
    q: &'a [f64],
    a: &'a [f64],
    b: &'a [f64],
    n: usize,
}

impl pulp::WithSimd for LowerSweep<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self { inputs, out } = self;
        let n = inputs.n;
        for j in 0..n {
            let mut i = j;
            while n - i >= 16 {
                _ = sweep_rows::<16>(&inputs, j, i, out);
                i += 16;
            }
            if n - i >= 8 {
                _ = sweep_rows::<8>(&inputs, j, i, out);
                i += 8;
            }
            if n - i >= 4 {
                _ = sweep_rows::<4>(&inputs, j, i, out);
                i += 4;
            }
            if i < n {
                if n - j >= 4 {
                    // the last rows as a chunk of 4 ending at n - 1
                    _ = sweep_rows::<4>(&inputs, j, n - 4, out);
                } else {
                    for i in i..n {
                        _ = sweep_rows::<1>(&inputs, j, i, out);
                    }
                }
            }
        }
    }
}

/// `out ←` the sweep of [`LowerSweep`]: by [`TileSweep`] where AVX2 and
/// FMA are available, otherwise column by column (the same values).
/// Returns whether every entry of `out` is finite: [`TileSweep`] checks
/// the values it stores as it stores them (`Σ (x - x)` in registers, one
/// test at the end); the column sweep is followed by a pass over `out`.
fn lower_sweep(inputs: SweepInputs<'_>, out: &mut [f64]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if let Some(wide) = pulp::x86::V4::try_new() {
        let simd = *wide;
        return wide.vectorize(
            #[inline(always)]
            || TileSweep { simd, inputs, out }.run_wide(wide),
        );
    }
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        return simd.vectorize(
            #[inline(always)]
            || TileSweep { simd, inputs, out }.run(),
        );
    }
    pulp::Arch::new().dispatch(LowerSweep { inputs, out: &mut *out });
    crate::linalg::simd::all_finite(out)
}

/// `out ← P G` for the `n × c` panels `G` (`P⁻ Hᵀ` and `P R`): by [`tile::panel_product`] where AVX2 and FMA are available and
/// `c` is a multiple of 4 (each entry one chain of FMAs over `k = 0 … n-1`
/// from 0, as faer's kernel sums at these sizes: the same bits, checked by
/// the unit test `panel_product_equals_faer`), otherwise by faer.
fn panel_product(p: &[f64], g: &[f64], out: &mut [f64], n: usize, c: usize) {
    #[cfg(target_arch = "x86_64")]
    if c.is_multiple_of(4)
        && n >= 8
        && let Some(simd) = pulp::x86::V4::try_new()
    {
        simd.vectorize(
            #[inline(always)]
            || wide::panel_product(simd, p, &g[..n * c], &mut out[..n * c], n),
        );
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if c.is_multiple_of(4)
        && n >= 4
        && let Some(simd) = pulp::x86::V3::try_new()
    {
        simd.vectorize(
            #[inline(always)]
            || tile::panel_product(simd, p, &g[..n * c], &mut out[..n * c], n),
        );
        return;
    }
    matmul(
        MatMut::from_column_major_slice_mut(&mut out[..n * c], n, c),
        Accum::Replace,
        MatRef::from_column_major_slice(&p[..n * n], n, n),
        MatRef::from_column_major_slice(&g[..n * c], n, c),
        1.0,
        Par::Seq,
    );
}

/// Rows `i0 .. i0 + R` of column `j` of [`LowerSweep`], and their mirror
/// in row `j`; returns `Σ (x - x)` over the values stored (0 if all are
/// finite, NaN otherwise).
#[inline(always)]
#[allow(clippy::eq_op)]
fn sweep_rows<const R: usize>(sw: &SweepInputs<'_>, j: usize, i0: usize, out: &mut [f64]) -> f64 {
    #[inline(always)]
    fn arr<const R: usize>(v: &[f64], at: usize) -> &[f64; R] {
        v[at..at + R].try_into().expect("R rows")
    }
    let n = sw.n;
    let mut acc = [0.0f64; R];
    if sw.plain {
        acc = *arr::<R>(sw.w, j * n + i0);
    } else {
        let ld = n + 2;
        let (d, l, u) = (arr::<R>(sw.diag, i0), arr::<R>(sw.sub, i0), arr::<R>(sw.sup, i0));
        let q = arr::<R>(sw.q, j * n + i0);
        // padded column: W[i, j] at j * ld + 1 + i
        let (wm, w0, wp) = (
            arr::<R>(sw.w, j * ld + i0),
            arr::<R>(sw.w, j * ld + i0 + 1),
            arr::<R>(sw.w, j * ld + i0 + 2),
        );
        for t in 0..R {
            let y = d[t].mul_add(w0[t], q[t]);
            // a row without neighbours skips their two (zero) terms
            acc[t] = if l[t] == 0.0 && u[t] == 0.0 {
                y
            } else {
                u[t].mul_add(wp[t], l[t].mul_add(wm[t], y))
            };
        }
    }
    for (ac, bc) in sw.a.chunks_exact(n).zip(sw.b.chunks_exact(n)) {
        let bc = bc[j];
        let ac = arr::<R>(ac, i0);
        for t in 0..R {
            acc[t] = ac[t].mul_add(bc, acc[t]);
        }
    }
    out[j * n + i0..j * n + i0 + R].copy_from_slice(&acc);
    let mut poison = 0.0;
    for (t, v) in acc.iter().enumerate() {
        out[(i0 + t) * n + j] = *v;
        poison += v - v;
    }
    poison
}

/// The sweep of [`LowerSweep`] in tiles of 4 columns (AVX2 and FMA, the
/// `x86-64-v3` level, on every x86-64 CPU that has them): the same chain of
/// fused multiply–adds for every entry, in the same order, so the result is
/// bit for bit that of [`LowerSweep`] (unit test
/// `tile_sweep_equals_the_column_sweep`).
///
/// Columns `j0 .. j0 + 4` (`j0` a multiple of 4) go in tiles of 4 columns
/// by 8 or 4 rows held in registers: each rank term costs one broadcast of
/// `B[j, c]` per column and one FMA per 4 entries, and the tile is stored
/// once as 4 columns into the lower half and once, transposed in registers
/// (`unpacklo/hi`, `permute2f128`), as rows into the upper half, instead of
/// one scalar store per entry. The diagonal tile (rows `j0 .. j0 + 4`) is
/// blended with its transpose so that its upper entries are the mirrors of
/// its lower ones. The last 1–3 rows of a column group are a 4-row tile
/// ending at row `n - 1` (recomputing the same values) where that stays
/// below the diagonal tile; what is left (the last `n mod 4` columns, and
/// the rows below the last group's diagonal tile) goes entry by entry.
#[cfg(target_arch = "x86_64")]
struct TileSweep<'a> {
    simd: pulp::x86::V3,
    inputs: SweepInputs<'a>,
    out: &'a mut [f64],
}

#[cfg(target_arch = "x86_64")]
mod tile {
    use core::arch::x86_64::{__m256d, _CMP_NEQ_OQ};
    use pulp::bytemuck::cast;
    use pulp::x86::V3;

    /// The operands of one column group `j0 .. j0 + 4`, sliced once per
    /// group so that the bounds checks of a tile are the same for its four
    /// columns (and merged by the compiler): `diag`, `sub`, `sup` and the
    /// columns of `Q` have length `n`, those of the padded `W` `n + 2`.
    pub(super) struct Group<'a> {
        pub(super) plain: bool,
        pub(super) j0: usize,
        pub(super) diag: &'a [f64],
        pub(super) sub: &'a [f64],
        pub(super) sup: &'a [f64],
        pub(super) coupled: &'a [u32],
        pub(super) w: [&'a [f64]; 4],
        pub(super) q: [&'a [f64]; 4],
        pub(super) a: &'a [f64],
        pub(super) b: &'a [f64],
        pub(super) n: usize,
    }

    /// Four consecutive slices of length `len` from `start`.
    #[inline(always)]
    pub(super) fn four(v: &[f64], start: usize, len: usize) -> [&[f64]; 4] {
        four_ld(v, start, len, len)
    }

    /// Four slices of length `len ≤ ld`, at `start + t ld` (`t < 4`).
    #[inline(always)]
    pub(super) fn four_ld(v: &[f64], start: usize, ld: usize, len: usize) -> [&[f64]; 4] {
        let v = &v[start..start + 3 * ld + len];
        let (c0, v) = v.split_at(ld);
        let (c1, v) = v.split_at(ld);
        let (c2, v) = v.split_at(ld);
        [&c0[..len], &c1[..len], &c2[..len], &v[..len]]
    }

    /// As [`four`], mutable.
    #[inline(always)]
    pub(super) fn four_mut(v: &mut [f64], start: usize, len: usize) -> [&mut [f64]; 4] {
        four_mut_ld(v, start, len, len)
    }

    /// `C` slices of length `len ≤ ld`, at `start + t ld` (`t < C`), mutable.
    #[inline(always)]
    pub(super) fn columns_mut<const C: usize>(v: &mut [f64], start: usize, ld: usize, len: usize) -> [&mut [f64]; C] {
        let mut cols = v[start..start + (C - 1) * ld + len].chunks_mut(ld);
        core::array::from_fn(|_| &mut cols.next().expect("C columns")[..len])
    }

    /// As [`four_ld`], mutable.
    #[inline(always)]
    pub(super) fn four_mut_ld(v: &mut [f64], start: usize, ld: usize, len: usize) -> [&mut [f64]; 4] {
        let v = &mut v[start..start + 3 * ld + len];
        let (c0, v) = v.split_at_mut(ld);
        let (c1, v) = v.split_at_mut(ld);
        let (c2, v) = v.split_at_mut(ld);
        [&mut c0[..len], &mut c1[..len], &mut c2[..len], &mut v[..len]]
    }

    #[inline(always)]
    fn load(v: &[f64], at: usize) -> __m256d {
        let a: [f64; 4] = v[at..at + 4].try_into().expect("4 entries");
        cast(a)
    }

    #[inline(always)]
    pub(super) fn store(v: &mut [f64], at: usize, x: __m256d) {
        let a: [f64; 4] = cast(x);
        v[at..at + 4].copy_from_slice(&a);
    }

    /// Whether every lane of `poison` (a sum of `x - x`) is 0, i.e. every
    /// value added to it was finite.
    #[inline(always)]
    pub(super) fn all_zero(poison: __m256d) -> bool {
        let lanes: [f64; 4] = cast(poison);
        lanes.iter().all(|&x| x == 0.0)
    }

    /// `[x0 x1 x2 x3]ᵀ`: lane `t` of result `r` is lane `r` of `x_t`.
    #[inline(always)]
    pub(super) fn transpose(simd: V3, x: [__m256d; 4]) -> [__m256d; 4] {
        let avx = simd.avx;
        let t0 = avx._mm256_unpacklo_pd(x[0], x[1]);
        let t1 = avx._mm256_unpackhi_pd(x[0], x[1]);
        let t2 = avx._mm256_unpacklo_pd(x[2], x[3]);
        let t3 = avx._mm256_unpackhi_pd(x[2], x[3]);
        [
            avx._mm256_permute2f128_pd::<0x20>(t0, t2),
            avx._mm256_permute2f128_pd::<0x20>(t1, t3),
            avx._mm256_permute2f128_pd::<0x31>(t0, t2),
            avx._mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    }

    /// A register of [`Reg::LANES`] rows of `f64` and the instruction set
    /// that holds it: `V3` (AVX2, 4 lanes) and `V4` (AVX-512, 8 lanes), so
    /// that the tile kernels are written once for both widths.
    pub(super) trait Reg: Copy {
        const LANES: usize;
        /// The number of vector registers (16 ymm, 32 zmm).
        const REGISTERS: usize;
        type V: Copy;
        fn zero(self) -> Self::V;
        fn splat(self, x: f64) -> Self::V;
        fn load(self, v: &[f64], at: usize) -> Self::V;
        fn store(self, v: &mut [f64], at: usize, x: Self::V);
        /// The first `v.len() < LANES` lanes of `x` into `v` ([`super::store_head`]).
        fn store_partial(self, v: &mut [f64], x: Self::V);
        /// `a b + c`, rounded once.
        fn fmadd(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
        /// Lane by lane, `full` where `l ≠ 0` or `u ≠ 0`, otherwise `plain`.
        fn select_coupled(self, l: Self::V, u: Self::V, full: Self::V, plain: Self::V) -> Self::V;
    }

    impl Reg for V3 {
        const LANES: usize = 4;
        const REGISTERS: usize = 16;
        type V = __m256d;
        #[inline(always)]
        fn zero(self) -> __m256d {
            self.avx._mm256_setzero_pd()
        }
        #[inline(always)]
        fn splat(self, x: f64) -> __m256d {
            self.avx._mm256_set1_pd(x)
        }
        #[inline(always)]
        fn load(self, v: &[f64], at: usize) -> __m256d {
            load(v, at)
        }
        #[inline(always)]
        fn store(self, v: &mut [f64], at: usize, x: __m256d) {
            store(v, at, x)
        }
        #[inline(always)]
        fn store_partial(self, v: &mut [f64], x: __m256d) {
            let a: [f64; 4] = cast(x);
            super::store_head(v, &a);
        }
        #[inline(always)]
        fn fmadd(self, a: __m256d, b: __m256d, c: __m256d) -> __m256d {
            self.fma._mm256_fmadd_pd(a, b, c)
        }
        #[inline(always)]
        fn select_coupled(self, l: __m256d, u: __m256d, full: __m256d, plain: __m256d) -> __m256d {
            let (avx, zero) = (self.avx, self.avx._mm256_setzero_pd());
            let m = avx._mm256_or_pd(
                avx._mm256_cmp_pd::<_CMP_NEQ_OQ>(l, zero),
                avx._mm256_cmp_pd::<_CMP_NEQ_OQ>(u, zero),
            );
            avx._mm256_blendv_pd(plain, full, m)
        }
    }

    /// Entries `(i0 + L v + t, j0 + c)`, `v < V`, `t < L = R::LANES`,
    /// `c < 4`, as `acc[c][v]`, each by the chain of [`super::sweep_rows`].
    #[inline(always)]
    pub(super) fn compute<R: Reg, const V: usize>(r: R, g: &Group<'_>, i0: usize) -> [[R::V; V]; 4] {
        let (n, j0, lanes) = (g.n, g.j0, R::LANES);
        let zero = r.zero();
        let mut acc = [[zero; V]; 4];
        if g.plain {
            for (c, accc) in acc.iter_mut().enumerate() {
                let wc = &g.w[c][i0..i0 + lanes * V];
                for (v, x) in accc.iter_mut().enumerate() {
                    *x = r.load(wc, lanes * v);
                }
            }
        } else {
            let rows = i0..i0 + lanes * V;
            let alone = g.coupled[i0 + lanes * V] == g.coupled[i0];
            let (dg, lo, up) = (&g.diag[rows.clone()], &g.sub[rows.clone()], &g.sup[rows]);
            let mut d = [zero; V];
            for (v, x) in d.iter_mut().enumerate() {
                *x = r.load(dg, lanes * v);
            }
            if alone {
                // no row has a neighbour: `fma(d, W[i], Q)` only
                for (c, accc) in acc.iter_mut().enumerate() {
                    let wc = &g.w[c][i0 + 1..i0 + 1 + lanes * V];
                    let qc = &g.q[c][i0..i0 + lanes * V];
                    for (v, x) in accc.iter_mut().enumerate() {
                        let at = lanes * v;
                        *x = r.fmadd(d[v], r.load(wc, at), r.load(qc, at));
                    }
                }
            } else {
                let (mut l, mut u) = ([zero; V], [zero; V]);
                for v in 0..V {
                    l[v] = r.load(lo, lanes * v);
                    u[v] = r.load(up, lanes * v);
                }
                for (c, accc) in acc.iter_mut().enumerate() {
                    // padded column: W[i, j] at 1 + i, so wc[t] = W[i0 - 1 + t, j]
                    let wc = &g.w[c][i0..i0 + lanes * V + 2];
                    let qc = &g.q[c][i0..i0 + lanes * V];
                    for (v, x) in accc.iter_mut().enumerate() {
                        let at = lanes * v;
                        let (wm, w0, wp) = (r.load(wc, at), r.load(wc, at + 1), r.load(wc, at + 2));
                        let y = r.fmadd(d[v], w0, r.load(qc, at));
                        let full = r.fmadd(u[v], wp, r.fmadd(l[v], wm, y));
                        *x = r.select_coupled(l[v], u[v], full, y);
                    }
                }
            }
        }
        for (ac, bc) in g.a.chunks_exact(n).zip(g.b.chunks_exact(n)) {
            let mut a = [zero; V];
            let ac = &ac[i0..i0 + lanes * V];
            for (v, x) in a.iter_mut().enumerate() {
                *x = r.load(ac, lanes * v);
            }
            let b: &[f64; 4] = bc[j0..j0 + 4].try_into().expect("4 columns");
            for (accc, &bj) in acc.iter_mut().zip(b) {
                let bj = r.splat(bj);
                for (x, av) in accc.iter_mut().zip(&a) {
                    *x = r.fmadd(*av, bj, *x);
                }
            }
        }
        acc
    }

    /// A tile strictly below the diagonal: `4 V` rows of the 4 lower
    /// columns `cols`, and the mirror rows in `right` (the columns from
    /// `j0 + 4` on: row `i`'s upper entries at `(i - j0 - 4) n + j0`).
    #[inline(always)]
    pub(super) fn below<const V: usize>(
        simd: V3,
        g: &Group<'_>,
        i0: usize,
        cols: &mut [&mut [f64]; 4],
        right: &mut [f64],
        poison: &mut __m256d,
    ) {
        let (n, j0, avx) = (g.n, g.j0, simd.avx);
        let acc = compute::<V3, V>(simd, g, i0);
        for (col, x) in cols.iter_mut().zip(&acc) {
            let oc = &mut col[i0..i0 + 4 * V];
            for (v, x) in x.iter().enumerate() {
                store(oc, 4 * v, *x);
                *poison = avx._mm256_add_pd(*poison, avx._mm256_sub_pd(*x, *x));
            }
        }
        let mut rest = &mut right[(i0 - j0 - 4) * n..];
        let [a0, a1, a2, a3] = &acc;
        for (((x0, x1), x2), x3) in a0.iter().zip(a1).zip(a2).zip(a3) {
            let rows = transpose(simd, [*x0, *x1, *x2, *x3]);
            for r in rows {
                let (row, tail) = rest.split_at_mut(n);
                store(&mut row[j0..j0 + 4], 0, r);
                rest = tail;
            }
        }
    }

    /// The diagonal tile `j0 .. j0 + 4`: lane `t < c` of column `c` is
    /// the mirror (lane `t` of the transpose's row `c`). The values stored
    /// are added to `poison` as `x - x`.
    #[inline(always)]
    pub(super) fn diagonal(simd: V3, g: &Group<'_>, cols: &mut [&mut [f64]; 4], poison: &mut __m256d) {
        let (j0, avx) = (g.j0, simd.avx);
        let acc = compute::<V3, 1>(simd, g, j0);
        let x = [acc[0][0], acc[1][0], acc[2][0], acc[3][0]];
        let t = transpose(simd, x);
        let blended = [
            x[0],
            avx._mm256_blend_pd::<0b0001>(x[1], t[1]),
            avx._mm256_blend_pd::<0b0011>(x[2], t[2]),
            avx._mm256_blend_pd::<0b0111>(x[3], t[3]),
        ];
        for (col, x) in cols.iter_mut().zip(blended) {
            store(&mut col[j0..j0 + 4], 0, x);
            *poison = avx._mm256_add_pd(*poison, avx._mm256_sub_pd(x, x));
        }
    }

    /// Rows `i0 .. i0 + L V` (`L = R::LANES`) of `P G` for the 4 columns
    /// `g` (each of length `n`): `acc = 0`, then one FMA per
    /// `k = 0, 1, …, n - 1`.
    #[inline(always)]
    pub(super) fn panel_rows<R: Reg, const V: usize>(
        r: R,
        cols: core::slice::ChunksExact<'_, f64>,
        g: &[&[f64]; 4],
        i0: usize,
        out: &mut [&mut [f64]; 4],
    ) {
        let lanes = R::LANES;
        let zero = r.zero();
        let mut acc = [[zero; V]; 4];
        let gk = g[0].iter().zip(g[1]).zip(g[2].iter().zip(g[3]));
        for (pk, ((g0, g1), (g2, g3))) in cols.zip(gk) {
            let pk = &pk[i0..i0 + lanes * V];
            let mut a = [zero; V];
            for (v, x) in a.iter_mut().enumerate() {
                *x = r.load(pk, lanes * v);
            }
            for (accc, &gj) in acc.iter_mut().zip(&[*g0, *g1, *g2, *g3]) {
                let gj = r.splat(gj);
                for (x, av) in accc.iter_mut().zip(&a) {
                    *x = r.fmadd(*av, gj, *x);
                }
            }
        }
        for (col, x) in out.iter_mut().zip(&acc) {
            let oc = &mut col[i0..i0 + lanes * V];
            for (v, x) in x.iter().enumerate() {
                r.store(oc, lanes * v, *x);
            }
        }
    }

    /// `x ← Λ_I x` in place for each of the `C` columns `x` of `cols`
    /// (each of length `l`, the rows `I` of a column of `W`), with `Λ_I`
    /// the `l × l` block held as `lam`'s columns, each zero-padded to
    /// `rows ≥ L V` entries (`L = R::LANES`, `l ≤ L V ≤ 16`): each entry
    /// one chain of FMAs over `k = 0 … l - 1` from 0, the block's column
    /// `k` in `V` registers shared by the `C` columns and `x[k]` broadcast;
    /// the last register of a column by [`super::store_head`].
    #[inline(always)]
    pub(super) fn block_rows<R: Reg, const V: usize, const C: usize>(
        r: R,
        lam: &[f64],
        rows: usize,
        cols: &mut [&mut [f64]; C],
    ) {
        let (lanes, zero) = (R::LANES, r.zero());
        let l = cols[0].len();
        let mut acc = [[zero; V]; C];
        for (k, lk) in lam.chunks_exact(rows).take(l).enumerate() {
            let lk = &lk[..lanes * V];
            let mut a = [zero; V];
            for (v, x) in a.iter_mut().enumerate() {
                *x = r.load(lk, lanes * v);
            }
            for (accc, col) in acc.iter_mut().zip(cols.iter()) {
                let b = r.splat(col[k]);
                for (x, av) in accc.iter_mut().zip(&a) {
                    *x = r.fmadd(*av, b, *x);
                }
            }
        }
        for (accc, col) in acc.iter().zip(cols.iter_mut()) {
            for (v, x) in accc.iter().enumerate() {
                let (lo, hi) = (lanes * v, l.min(lanes * (v + 1)));
                if hi - lo == lanes {
                    r.store(col, lo, *x);
                } else if hi > lo {
                    r.store_partial(&mut col[lo..hi], *x);
                }
            }
        }
    }

    /// Rows `r0 .. r1` (`r1 - r0 ≥ 4`) of `out ← A g` for 4 columns `g`
    /// of coefficients of the columns `cols` of `A` (each indexed by row,
    /// one per entry of a `g` column): tiles of 8 or 4 rows, the last 1–3
    /// rows as a 4-row tile ending at row `r1 - 1` (recomputing the same
    /// values).
    #[inline(always)]
    pub(super) fn rows_product(
        simd: V3,
        cols: core::slice::ChunksExact<'_, f64>,
        g: &[&[f64]; 4],
        r0: usize,
        r1: usize,
        out: &mut [&mut [f64]; 4],
    ) {
        assert!(r1 >= r0 + 4, "at least 4 rows");
        let mut i = r0;
        while i + 8 <= r1 {
            panel_rows::<V3, 2>(simd, cols.clone(), g, i, out);
            i += 8;
        }
        if i + 4 <= r1 {
            panel_rows::<V3, 1>(simd, cols.clone(), g, i, out);
            i += 4;
        }
        if i < r1 {
            panel_rows::<V3, 1>(simd, cols, g, r1 - 4, out);
        }
    }

    /// `out ← P G` (`P` `n × n`, `G` and `out` `n × c`, column major, `c` a
    /// multiple of 4, `n ≥ 4`) by [`rows_product`].
    #[inline(always)]
    pub(super) fn panel_product(simd: V3, p: &[f64], g: &[f64], out: &mut [f64], n: usize) {
        let cols = p[..n * n].chunks_exact(n);
        for (gc, oc) in g.chunks_exact(4 * n).zip(out.chunks_exact_mut(4 * n)) {
            rows_product(simd, cols.clone(), &four(gc, 0, n), 0, n, &mut four_mut(oc, 0, n));
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl TileSweep<'_> {
    /// Runs the sweep in AVX2 tiles; call inside `simd.vectorize` (the
    /// target features). Returns whether every value stored (every entry
    /// of `out`) is finite.
    #[inline(always)]
    fn run(self) -> bool {
        let simd = self.simd;
        self.run_with(
            #[inline(always)]
            |g, cols, right, poison| {
                let mut i = g.j0 + 4;
                while i + 8 <= g.n {
                    tile::below::<2>(simd, g, i, cols, right, poison);
                    i += 8;
                }
                i
            },
        )
    }

    /// As [`TileSweep::run`], the tiles below the diagonal in AVX-512
    /// registers of 8 rows ([`wide`]): 16 or 8 rows by 4 columns, the
    /// last 5–7 rows as an 8-row tile ending at row `n - 1`; the rest as
    /// in [`TileSweep::run`]. Call inside `wide.vectorize`.
    #[inline(always)]
    fn run_wide(self, wide: pulp::x86::V4) -> bool {
        self.run_with(
            #[inline(always)]
            |g, cols, right, poison| {
                let (n, j0) = (g.n, g.j0);
                let mut i = j0 + 4;
                while i + 16 <= n {
                    wide::below::<2>(wide, g, i, cols, right, poison);
                    i += 16;
                }
                if i + 8 <= n {
                    wide::below::<1>(wide, g, i, cols, right, poison);
                    i += 8;
                }
                if n - i > 4 && n - 8 >= j0 + 4 {
                    wide::below::<1>(wide, g, n - 8, cols, right, poison);
                    i = n;
                }
                i
            },
        )
    }

    /// The sweep with `full_tiles(group, cols, right, poison)` doing the
    /// tiles below each group's diagonal tile from row `j0 + 4` on and
    /// returning the first row it left; here: a 4-row tile, then the last
    /// 1–3 rows as a 4-row tile ending at `n - 1` or entry by entry.
    #[inline(always)]
    fn run_with(
        self,
        mut full_tiles: impl FnMut(
            &tile::Group<'_>,
            &mut [&mut [f64]; 4],
            &mut [f64],
            &mut core::arch::x86_64::__m256d,
        ) -> usize,
    ) -> bool {
        let Self { simd, inputs, out } = self;
        let n = inputs.n;
        let mut poison = simd.avx._mm256_setzero_pd();
        let mut scalar_poison = 0.0;
        let ld = if inputs.plain { n } else { n + 2 };
        let grouped = n / 4 * 4;
        for j0 in (0..grouped).step_by(4) {
            let g = tile::Group {
                plain: inputs.plain,
                j0,
                diag: &inputs.diag[..n],
                coupled: inputs.coupled,
                sub: &inputs.sub[..n],
                sup: &inputs.sup[..n],
                w: tile::four(inputs.w, j0 * ld, ld),
                q: tile::four(inputs.q, j0 * n, n),
                a: inputs.a,
                b: inputs.b,
                n,
            };
            let (left, right) = out.split_at_mut((j0 + 4) * n);
            let mut cols = tile::four_mut(left, j0 * n, n);
            tile::diagonal(simd, &g, &mut cols, &mut poison);
            let mut i = full_tiles(&g, &mut cols, right, &mut poison);
            if i + 4 <= n {
                tile::below::<1>(simd, &g, i, &mut cols, right, &mut poison);
                i += 4;
            }
            if i < n {
                if n - 4 >= j0 + 4 {
                    tile::below::<1>(simd, &g, n - 4, &mut cols, right, &mut poison);
                } else {
                    for j in j0..j0 + 4 {
                        for i in i..n {
                            scalar_poison += sweep_rows::<1>(&inputs, j, i, out);
                        }
                    }
                }
            }
        }
        for j in grouped..n {
            for i in j..n {
                scalar_poison += sweep_rows::<1>(&inputs, j, i, out);
            }
        }
        scalar_poison == 0.0 && tile::all_zero(poison)
    }
}

/// The AVX-512 tiles of [`TileSweep::run_wide`] and of the panel product
/// (the `x86-64-v4` level): the same chain of fused multiply–adds per
/// entry as [`tile`], in registers of 8 rows instead of 4, so the values
/// are bit for bit those of [`tile`] and of [`LowerSweep`] (unit tests
/// `tile_sweep_equals_the_column_sweep`, `panel_product_equals_faer`).
/// Each rank term costs one load of `A` per 8 rows and one FMA per 8
/// entries with `B[j, c]` broadcast from memory; the mirror rows are the
/// two 4-lane halves of each register, transposed by [`tile::transpose`].
#[cfg(target_arch = "x86_64")]
mod wide {
    use core::arch::x86_64::{__m256d, __m512d, _CMP_NEQ_OQ};
    use pulp::bytemuck::cast;
    use pulp::x86::V4;

    use super::tile::{self, Group, Reg, compute, panel_rows};

    /// Lanes 0–3 and 4–7 of `x`.
    #[inline(always)]
    fn halves(simd: V4, x: __m512d) -> [__m256d; 2] {
        let f = simd.avx512f;
        [f._mm512_castpd512_pd256(x), f._mm512_extractf64x4_pd::<1>(x)]
    }

    impl Reg for V4 {
        const LANES: usize = 8;
        const REGISTERS: usize = 32;
        type V = __m512d;
        #[inline(always)]
        fn zero(self) -> __m512d {
            self.avx512f._mm512_setzero_pd()
        }
        #[inline(always)]
        fn splat(self, x: f64) -> __m512d {
            self.avx512f._mm512_set1_pd(x)
        }
        #[inline(always)]
        fn load(self, v: &[f64], at: usize) -> __m512d {
            let a: [f64; 8] = v[at..at + 8].try_into().expect("8 entries");
            cast(a)
        }
        #[inline(always)]
        fn store(self, v: &mut [f64], at: usize, x: __m512d) {
            let a: [f64; 8] = cast(x);
            v[at..at + 8].copy_from_slice(&a);
        }
        #[inline(always)]
        fn store_partial(self, v: &mut [f64], x: __m512d) {
            let a: [f64; 8] = cast(x);
            super::store_head(v, &a);
        }
        #[inline(always)]
        fn fmadd(self, a: __m512d, b: __m512d, c: __m512d) -> __m512d {
            self.avx512f._mm512_fmadd_pd(a, b, c)
        }
        #[inline(always)]
        fn select_coupled(self, l: __m512d, u: __m512d, full: __m512d, plain: __m512d) -> __m512d {
            let (f, zero) = (self.avx512f, self.avx512f._mm512_setzero_pd());
            let m = f._mm512_cmp_pd_mask::<_CMP_NEQ_OQ>(l, zero) | f._mm512_cmp_pd_mask::<_CMP_NEQ_OQ>(u, zero);
            f._mm512_mask_blend_pd(m, plain, full)
        }
    }

    /// As [`tile::below`], `8 V` rows: a tile strictly below the diagonal
    /// and its mirror rows in `right`.
    #[inline(always)]
    pub(super) fn below<const V: usize>(
        simd: V4,
        g: &Group<'_>,
        i0: usize,
        cols: &mut [&mut [f64]; 4],
        right: &mut [f64],
        poison: &mut __m256d,
    ) {
        let (n, j0, f, avx) = (g.n, g.j0, simd.avx512f, simd.avx);
        let acc = compute::<V4, V>(simd, g, i0);
        let mut p = f._mm512_setzero_pd();
        for (col, x) in cols.iter_mut().zip(&acc) {
            let oc = &mut col[i0..i0 + 8 * V];
            for (v, x) in x.iter().enumerate() {
                simd.store(oc, 8 * v, *x);
                p = f._mm512_add_pd(p, f._mm512_sub_pd(*x, *x));
            }
        }
        let [p0, p1] = halves(simd, p);
        *poison = avx._mm256_add_pd(*poison, avx._mm256_add_pd(p0, p1));
        let mut rest = &mut right[(i0 - j0 - 4) * n..];
        let [a0, a1, a2, a3] = &acc;
        for (((x0, x1), x2), x3) in a0.iter().zip(a1).zip(a2).zip(a3) {
            // (no closure here: a closure does not inherit the target features)
            let (h0, h1, h2, h3) = (
                halves(simd, *x0),
                halves(simd, *x1),
                halves(simd, *x2),
                halves(simd, *x3),
            );
            for (((y0, y1), y2), y3) in h0.into_iter().zip(h1).zip(h2).zip(h3) {
                let rows = tile::transpose(*simd, [y0, y1, y2, y3]);
                for r in rows {
                    let (row, tail) = rest.split_at_mut(n);
                    tile::store(&mut row[j0..j0 + 4], 0, r);
                    rest = tail;
                }
            }
        }
    }

    /// As [`tile::rows_product`], in tiles of 32 and 16 rows (16 and 8
    /// chains of FMAs in flight: `P⁻ Hᵀ`, 74 × 74 by 4, took 6 % less time
    /// in tiles of 32 than of 16, timed interleaved in one process), the
    /// last 1–15 rows as a 16-row tile ending at row `r1 - 1`; below 16
    /// rows in all, in tiles of 8, the last 5–7 rows as an 8-row tile
    /// ending at row `r1 - 1` (if there are 8 rows), 1–4 rows (or 4–7
    /// rows in all) by [`tile::rows_product`].
    #[inline(always)]
    pub(super) fn rows_product(
        simd: V4,
        cols: core::slice::ChunksExact<'_, f64>,
        g: &[&[f64]; 4],
        r0: usize,
        r1: usize,
        out: &mut [&mut [f64]; 4],
    ) {
        assert!(r1 >= r0 + 4, "at least 4 rows");
        let mut i = r0;
        while i + 32 <= r1 {
            panel_rows::<V4, 4>(simd, cols.clone(), g, i, out);
            i += 32;
        }
        while i + 16 <= r1 {
            panel_rows::<V4, 2>(simd, cols.clone(), g, i, out);
            i += 16;
        }
        if i < r1 && i >= r0 + 16 {
            // the last 1–15 rows as a 16-row tile ending at row `r1 - 1`
            // (the rows it repeats get the same values again): 8 chains of
            // FMAs in flight where an 8-row and a 4-row tile had 4 each
            panel_rows::<V4, 2>(simd, cols, g, r1 - 16, out);
            return;
        }
        if i + 8 <= r1 {
            panel_rows::<V4, 1>(simd, cols.clone(), g, i, out);
            i += 8;
        }
        let rest = r1 - i;
        if rest > 4 && r1 - r0 >= 8 {
            panel_rows::<V4, 1>(simd, cols, g, r1 - 8, out);
        } else if rest > 0 {
            let from = if rest >= 4 { i } else { r1 - 4 };
            tile::rows_product(*simd, cols, g, from, r1, out);
        }
    }

    /// As [`tile::panel_product`], by [`rows_product`].
    #[inline(always)]
    pub(super) fn panel_product(simd: V4, p: &[f64], g: &[f64], out: &mut [f64], n: usize) {
        let cols = p[..n * n].chunks_exact(n);
        for (gc, oc) in g.chunks_exact(4 * n).zip(out.chunks_exact_mut(4 * n)) {
            let g4 = tile::four(gc, 0, n);
            rows_product(simd, cols.clone(), &g4, 0, n, &mut tile::four_mut(oc, 0, n));
        }
    }
}

/// `W ← P Λᵀ` into the padded layout of [`LowerSweep`] (leading dimension
/// `n + 2`, pad rows untouched): the columns of blocks of size ≤ 2 here
/// (one or two columns of `P` each), those of larger blocks by the caller.
///
/// Only the rows the sweeps read are written: column `j` from row
/// `4 ⌊s / 4⌋ - 1` on (`s` the first column of its block), since the
/// sweep of column `j` reads rows `j - 1 …` and [`TileSweep`]'s diagonal
/// tile of the group `j0 = 4 ⌊j / 4⌋ …` reads rows `j0 - 1 …` (its lanes
/// above the diagonal are discarded). The rows above are left as they are:
/// they are never read into a stored value.
struct RightTranspose<'a> {
    diag: &'a [f64],
    sub: &'a [f64],
    sup: &'a [f64],
    blocks: &'a [(usize, DMatrix<f64>)],
    p: &'a [f64],
    w: &'a mut [f64],
    n: usize,
}

impl pulp::WithSimd for RightTranspose<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            diag,
            sub,
            sup,
            blocks,
            p,
            w,
            n,
        } = self;
        let ld = n + 2;
        for (s, b) in blocks {
            let s = *s;
            // the first row read (see the type's docs)
            let r0 = (s / 4 * 4).saturating_sub(1);
            match b.nrows() {
                1 => {
                    let a = diag[s];
                    let x = &p[s * n + r0..(s + 1) * n];
                    for (o, &v) in w[s * ld + 1 + r0..s * ld + 1 + n].iter_mut().zip(x) {
                        *o = a * v;
                    }
                }
                2 => {
                    // W[:, s] = Λ00 P[:, s] + Λ01 P[:, s+1]; W[:, s+1] = Λ10 P[:, s] + Λ11 P[:, s+1]
                    let (a00, a01, a10, a11) = (diag[s], sup[s], sub[s + 1], diag[s + 1]);
                    let x0 = &p[s * n + r0..(s + 1) * n];
                    let x1 = &p[(s + 1) * n + r0..(s + 2) * n];
                    let (o0, o1) = w[s * ld..(s + 2) * ld].split_at_mut(ld);
                    let it = o0[1 + r0..=n].iter_mut().zip(o1[1 + r0..=n].iter_mut()).zip(x0).zip(x1);
                    for (((y0, y1), &u), &v) in it {
                        *y0 = a00 * u + a01 * v;
                        *y1 = a10 * u + a11 * v;
                    }
                }
                _ => {}
            }
        }
    }
}

/// The first columns of the 4-column groups that cover `0 .. c` (`c ≥ 4`):
/// `0, 4, 8, …`, the last one `c - 4` (overlapping the one before it).
fn group_starts(c: usize) -> impl Iterator<Item = usize> {
    (0..c).step_by(4).map(move |j| j.min(c - 4))
}

/// The largest block whose products [`big_columns`] and [`big_rows`] take
/// in register tiles; larger ones go to faer, whose kernel is faster there
/// (the 301-state blocks of the 128-element mesh: 6.8 ms a step against
/// 10.0 ms in register tiles, `ekf_step/modal/128`), and sums
/// the same chain (unit test `big_block_products_equal_faer`). The default
/// basis of the paper rotor has blocks of 9 and 10 (the estimator's modal
/// coordinates take one without, `rotor_process::modal_basis`), the finer
/// meshes' up to 22 below 128 elements.
const TILED_BLOCK: usize = 32;

/// The instruction sets of the register-tile kernels of the big blocks,
/// best first (the unit tests run each one this CPU has).
#[derive(Clone, Copy)]
enum Isa {
    #[cfg(target_arch = "x86_64")]
    Avx512(pulp::x86::V4),
    #[cfg(target_arch = "x86_64")]
    Avx2(pulp::x86::V3),
    /// faer's `matmul`.
    Faer,
}

impl std::fmt::Debug for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512(_) => "avx512",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2(_) => "avx2",
            Isa::Faer => "faer",
        })
    }
}

impl Isa {
    fn best() -> Self {
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V4::try_new() {
            return Isa::Avx512(simd);
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            return Isa::Avx2(simd);
        }
        Isa::Faer
    }
}

/// An instruction set with the register-tile [`tile::rows_product`]:
/// AVX2 ([`tile`]) or AVX-512 ([`wide`]).
#[cfg(target_arch = "x86_64")]
trait Tiles: Copy {
    /// `op()` with this instruction set's target features (`op` must be
    /// `#[inline(always)]`).
    fn run(self, op: impl FnOnce());
    /// [`tile::rows_product`] in this instruction set's registers.
    fn rows_product(
        self,
        cols: core::slice::ChunksExact<'_, f64>,
        g: &[&[f64]; 4],
        r0: usize,
        r1: usize,
        out: &mut [&mut [f64]; 4],
    );
}

#[cfg(target_arch = "x86_64")]
impl Tiles for pulp::x86::V3 {
    #[inline(always)]
    fn run(self, op: impl FnOnce()) {
        self.vectorize(op);
    }
    #[inline(always)]
    fn rows_product(
        self,
        cols: core::slice::ChunksExact<'_, f64>,
        g: &[&[f64]; 4],
        r0: usize,
        r1: usize,
        out: &mut [&mut [f64]; 4],
    ) {
        tile::rows_product(self, cols, g, r0, r1, out);
    }
}

#[cfg(target_arch = "x86_64")]
impl Tiles for pulp::x86::V4 {
    #[inline(always)]
    fn run(self, op: impl FnOnce()) {
        self.vectorize(op);
    }
    #[inline(always)]
    fn rows_product(
        self,
        cols: core::slice::ChunksExact<'_, f64>,
        g: &[&[f64]; 4],
        r0: usize,
        r1: usize,
        out: &mut [&mut [f64]; 4],
    ) {
        wide::rows_product(self, cols, g, r0, r1, out);
    }
}

/// [`big_columns`] in register tiles (`l ≥ 4`): 4-column groups of
/// `Λ_Jᵀ`, the last one overlapping the one before.
#[cfg(target_arch = "x86_64")]
fn columns_in_tiles(simd: impl Tiles, p: &[f64], blk: &BigBlock, w: &mut [f64], n: usize) {
    let (s, l, ld) = (blk.start, blk.len, n + 2);
    let r0 = s.saturating_sub(1);
    let cols = p[s * n..(s + l) * n].chunks_exact(n);
    simd.run(
        #[inline(always)]
        || {
            for c0 in group_starts(l) {
                let g4 = tile::four(&blk.transposed, c0 * l, l);
                let mut o4 = tile::four_mut_ld(&mut w[s * ld + 1..], c0 * ld, ld, n);
                simd.rows_product(cols.clone(), &g4, r0, n, &mut o4);
            }
        },
    );
}

/// [`big_rows`] in register tiles (`s + l ≥ 4`), into `panel` (at least
/// `rows × (s + l)`): 4-column groups of `W[I, ..]`, the last one
/// overlapping the one before.
#[cfg(target_arch = "x86_64")]
fn rows_in_tiles(simd: impl Tiles, blk: &BigBlock, w: &[f64], panel: &mut [f64], n: usize) {
    let (s, l, ld, rows) = (blk.start, blk.len, n + 2, blk.rows);
    let cols = blk.padded.chunks_exact(rows);
    let wr = &w[1 + s..];
    simd.run(
        #[inline(always)]
        || {
            for j0 in group_starts(s + l) {
                let g4 = tile::four_ld(wr, j0 * ld, ld, l);
                let mut o4 = tile::four_mut(panel, j0 * rows, rows);
                simd.rows_product(cols.clone(), &g4, 0, rows, &mut o4);
            }
        },
    );
}

/// The largest block whose rows [`big_rows`] updates in place by
/// [`tile::block_rows`] (the block's columns in at most 16 rows of
/// registers); larger ones go through a panel.
const REGISTER_BLOCK: usize = 16;

/// [`big_rows`] for a block of at most [`REGISTER_BLOCK`] states, in place
/// by [`tile::block_rows`] with `V` registers of `R::LANES` rows per
/// column: 8 columns of `W` at a time where the registers hold them
/// (`8 V` chains of FMAs in flight; the blocks of 10 and 9 of the paper
/// rotor's default basis took 9 % less time than by 4 columns, timed
/// interleaved in one process), then 4, the last `c mod 4` one by one.
#[cfg(target_arch = "x86_64")]
fn rows_in_registers<R: tile::Reg + Tiles, const V: usize>(simd: R, blk: &BigBlock, w: &mut [f64], n: usize) {
    let (s, l, ld) = (blk.start, blk.len, n + 2);
    assert!(
        l <= R::LANES * V && R::LANES * V <= blk.rows.min(16),
        "block of {l} in {V} registers"
    );
    let (c, lam, rows) = (s + l, blk.padded.as_slice(), blk.rows);
    let wr = &mut w[1 + s..];
    simd.run(
        #[inline(always)]
        || {
            // 8 columns only where their `8 V` accumulators, the block's
            // column and the broadcast fit in the registers (AVX2: V = 1)
            let by_eight = if 9 * V < R::REGISTERS { c / 8 * 8 } else { 0 };
            for j0 in (0..by_eight).step_by(8) {
                let mut eight = tile::columns_mut::<8>(wr, j0 * ld, ld, l);
                tile::block_rows::<R, V, 8>(simd, lam, rows, &mut eight);
            }
            let grouped = by_eight + (c - by_eight) / 4 * 4;
            for j0 in (by_eight..grouped).step_by(4) {
                let mut four = tile::four_mut_ld(wr, j0 * ld, ld, l);
                tile::block_rows::<R, V, 4>(simd, lam, rows, &mut four);
            }
            for j in grouped..c {
                let mut one = [&mut wr[j * ld..j * ld + l]];
                tile::block_rows::<R, V, 1>(simd, lam, rows, &mut one);
            }
        },
    );
}

/// `W[r0 .. n, J] ← P[r0 .. n, J] Λ_Jᵀ` for a big block `J = s .. s + l`
/// (`W` padded as in [`LowerSweep`], `r0 = s - 1`: the lower half reads
/// no row above the block's first minus one). Each entry is one chain of
/// FMAs over `k = 0 … l - 1` from 0: by [`tile::rows_product`] in
/// register tiles where `isa` has them and `l ≥ 4`, otherwise by faer,
/// whose kernel sums the same chain at these sizes (unit test
/// `big_block_products_equal_faer`).
fn big_columns(isa: Isa, p: &[f64], blk: &BigBlock, w: &mut [f64], n: usize) {
    let (s, l, ld) = (blk.start, blk.len, n + 2);
    let r0 = s.saturating_sub(1);
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512(simd) if l >= 4 => columns_in_tiles(simd, p, blk, w, n),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2(simd) if l >= 4 => columns_in_tiles(simd, p, blk, w, n),
        _ => {
            let pv = MatRef::from_column_major_slice(p, n, n);
            let bv = MatRef::from_column_major_slice(&blk.transposed, l, l);
            let wv = MatMut::from_column_major_slice_with_stride_mut(&mut w[1..], n, n, ld);
            matmul(
                wv.submatrix_mut(r0, s, n - r0, l),
                Accum::Replace,
                pv.submatrix(r0, s, n - r0, l),
                bv,
                1.0,
                Par::Seq,
            );
        }
    }
}

/// The rows of a big block `I = s .. s + l`: `W[I, 0 .. s + l] ←
/// Λ_I W[I, 0 .. s + l]` (the columns the lower half reads). Each entry is
/// one chain of FMAs over `k` from 0, the same values on every path (unit
/// test `big_block_products_equal_faer`):
/// - up to [`REGISTER_BLOCK`] states, where `isa` has register tiles: in
///   place, column by column, with the block's columns in registers
///   ([`rows_in_registers`]);
/// - otherwise through `panel`: by [`tile::rows_product`] on the block's
///   zero-padded columns where `isa` has register tiles and `s + l ≥ 4`,
///   else by faer, then copied back.
///
/// (The paper's blocks of 10 and 9, timed interleaved in one process:
/// 1,310 ns a step through the panel against 860 ns in place; in place
/// with the last entries of a column stored by [`store_head`] instead of a
/// call of `memcpy`, 415 ns against the panel's 746 ns in a later run.)
fn big_rows(isa: Isa, blk: &BigBlock, w: &mut [f64], panel: &mut Vec<f64>, n: usize) {
    let (s, l, ld, rows) = (blk.start, blk.len, n + 2, blk.rows);
    let c = s + l;
    #[cfg(target_arch = "x86_64")]
    if l <= REGISTER_BLOCK {
        match isa {
            Isa::Avx512(simd) if l <= 8 => return rows_in_registers::<_, 1>(simd, blk, w, n),
            Isa::Avx512(simd) => return rows_in_registers::<_, 2>(simd, blk, w, n),
            Isa::Avx2(simd) if l <= 4 => return rows_in_registers::<_, 1>(simd, blk, w, n),
            Isa::Avx2(simd) if l <= 8 => return rows_in_registers::<_, 2>(simd, blk, w, n),
            Isa::Avx2(simd) if l <= 12 => return rows_in_registers::<_, 3>(simd, blk, w, n),
            Isa::Avx2(simd) => return rows_in_registers::<_, 4>(simd, blk, w, n),
            Isa::Faer => {}
        }
    }
    if panel.len() < rows * c {
        panel.resize(rows * c, 0.0);
    }
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512(simd) if c >= 4 => rows_in_tiles(simd, blk, w, panel, n),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2(simd) if c >= 4 => rows_in_tiles(simd, blk, w, panel, n),
        _ => {
            let bv = MatRef::from_column_major_slice(&blk.padded, rows, l).subrows(0, l);
            let wv = MatRef::from_column_major_slice_with_stride(&w[1..], n, n, ld);
            matmul(
                MatMut::from_column_major_slice_with_stride_mut(&mut panel[..rows * c], l, c, rows),
                Accum::Replace,
                bv,
                wv.submatrix(s, 0, l, c),
                1.0,
                Par::Seq,
            );
        }
    }
    for (j, src) in panel[..rows * c].chunks_exact(rows).enumerate() {
        copy_short(&mut w[j * ld + 1 + s..j * ld + 1 + s + l], src);
    }
}

/// `dst ← src[..dst.len()]` for short slices, in pieces of 8 and the
/// rest by [`store_head`] (a call of `memcpy` per short column costs more
/// than the copy); `src` holds at least `dst.len()` rounded up to a
/// multiple of 8 entries.
#[inline(always)]
fn copy_short(dst: &mut [f64], src: &[f64]) {
    let mut d = dst.chunks_exact_mut(8);
    for (d, s) in d.by_ref().zip(src.chunks_exact(8)) {
        let x: [f64; 8] = s.try_into().expect("8 entries");
        d.copy_from_slice(&x);
    }
    let done = dst.len() / 8 * 8;
    if done < dst.len() {
        let last: &[f64; 8] = src[done..done + 8].try_into().expect("8 entries");
        store_head(&mut dst[done..], last);
    }
}

/// `v ← a[..v.len()]` for `v.len() < N ≤ 8`, by a copy of constant
/// length in each case (a copy of variable length compiles to a call
/// of `memcpy`, which costs more than these few entries).
#[inline(always)]
fn store_head<const N: usize>(v: &mut [f64], a: &[f64; N]) {
    match v.len() {
        0 => {}
        1 => v.copy_from_slice(&a[..1]),
        2 => v.copy_from_slice(&a[..2]),
        3 => v.copy_from_slice(&a[..3]),
        4 => v.copy_from_slice(&a[..4]),
        5 => v.copy_from_slice(&a[..5]),
        6 => v.copy_from_slice(&a[..6]),
        7 => v.copy_from_slice(&a[..7]),
        len => unreachable!("{len} entries of a register of {N}"),
    }
}

/// `y ← y + α x`. (Plain multiply and add: outside a `pulp` dispatch the
/// baseline target has no FMA, and `mul_add` would be a library call.)
#[inline(always)]
fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (o, v) in y.iter_mut().zip(x) {
        *o += alpha * v;
    }
}

/// `v ← K S / 2 - U` column by column, `v[:, b] = -U[:, b] + Σ_a (S[a, b] / 2) K[:, a]`
/// as plain multiplies and adds in that order (no FMA, so the values are
/// those of the scalar loop on every CPU), vectorised by `pulp`, 4 terms
/// per pass over a column.
struct JosephTerms<'a> {
    v: &'a mut [f64],
    k: &'a [f64],
    u: &'a [f64],
    s: &'a DMatrix<f64>,
    n: usize,
}

impl pulp::WithSimd for JosephTerms<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self { v, k, u, s, n } = self;
        let m = s.ncols();
        let ks = |a: usize| &k[a * n..(a + 1) * n];
        for (b, (vb, ub)) in v.chunks_exact_mut(n).zip(u.chunks_exact(n)).enumerate().take(m) {
            let c = |a: usize| 0.5 * s[(a, b)];
            // the first 4 terms in the pass that negates U, then 4 at a time
            // (one pass over v[:, b] per 4 terms instead of per term)
            let mut a = 0;
            if m >= 4 {
                let (k0, k1, k2, k3) = (ks(0), ks(1), ks(2), ks(3));
                let (c0, c1, c2, c3) = (c(0), c(1), c(2), c(3));
                let it = vb.iter_mut().zip(ub).zip(k0).zip(k1).zip(k2).zip(k3);
                for (((((o, x), y0), y1), y2), y3) in it {
                    *o = -x + c0 * y0 + c1 * y1 + c2 * y2 + c3 * y3;
                }
                a = 4;
            } else {
                for (o, x) in vb.iter_mut().zip(ub) {
                    *o = -x;
                }
            }
            while a + 4 <= m {
                let (k0, k1, k2, k3) = (ks(a), ks(a + 1), ks(a + 2), ks(a + 3));
                let (c0, c1, c2, c3) = (c(a), c(a + 1), c(a + 2), c(a + 3));
                let it = vb.iter_mut().zip(k0).zip(k1).zip(k2).zip(k3);
                for ((((o, y0), y1), y2), y3) in it {
                    *o = *o + c0 * y0 + c1 * y1 + c2 * y2 + c3 * y3;
                }
                a += 4;
            }
            for a in a..m {
                axpy(vb, c(a), ks(a));
            }
        }
    }
}

/// `out[c]` ← whether both columns `c` and `r + c` of the `n`-row
/// column-major `values` (`2r` columns), for the first `out.len() ≤ r`
/// pairs, have an entry `≠ 0` (±0 count as
/// zero, NaN as non-zero, as `v != 0.0`); column `r + c` is read only if
/// column `c` is not zero. A column's test is the OR of its entries' bits
/// without the sign bit, in lanes of 8, without an early exit.
struct ActivePairs<'a> {
    values: &'a [f64],
    n: usize,
    /// `r`: `R`'s columns start at column `r` of `values`.
    rank: usize,
    out: &'a mut [bool],
}

impl pulp::WithSimd for ActivePairs<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        #[inline(always)]
        fn nonzero(col: &[f64]) -> bool {
            let mut acc = [0u64; 8];
            let mut chunks = col.chunks_exact(8);
            for c in &mut chunks {
                for (a, x) in acc.iter_mut().zip(c) {
                    *a |= x.to_bits() << 1;
                }
            }
            for (a, x) in acc.iter_mut().zip(chunks.remainder()) {
                *a |= x.to_bits() << 1;
            }
            acc.iter().any(|a| *a != 0)
        }
        let Self {
            values,
            n,
            rank: r,
            out,
        } = self;
        let col = |c: usize| &values[c * n..(c + 1) * n];
        for (c, o) in out.iter_mut().enumerate() {
            *o = nonzero(col(c)) && nonzero(col(r + c));
        }
    }
}

/// The modal back end; see the module docs. Falls back to the structured
/// faer back end for Jacobians that are not [`Jacobian::BlockLowRank`].
#[derive(Debug, Clone, Default)]
pub struct ModalBackend {
    fallback: StructuredFaer,
    /// `W = P Λᵀ`, `n × n` with a zero row above and below each column
    /// (see [`LowerSweep`]), and the panel of a big block's rows `Λ_I W[I, :]`.
    h: Vec<f64>,
    panel: Vec<f64>,
    /// The predict's rank terms of the sweep: `A = [L | Z]`, `B = [Z | L]`
    /// (`n × 2r`).
    left: DMatrix<f64>,
    right: DMatrix<f64>,
    /// Number of active pairs `r` of the last low-rank set-up.
    rank: usize,
    /// `R` compacted, `Y = P R`, `Λ Y`, `Rᵀ Y`.
    rr: DMatrix<f64>,
    y: DMatrix<f64>,
    ly: DMatrix<f64>,
    small: DMatrix<f64>,
    /// `Hᵀ`, kept with the `H` it was made for.
    ht: Option<Transposed>,
    /// Per pair of the low-rank values: whether both its columns have a
    /// non-zero entry.
    active: Vec<bool>,
    /// The fused step's `P⁻` (formed by the first sweep).
    prior: DMatrix<f64>,
    /// The update's rank terms `[K | V | K]` (`n × 3m`; `A = [K | V]`,
    /// `B = [V | K]`).
    update_terms: DMatrix<f64>,
    /// Take the fused step with two sweeps (`P⁻`, then `P⁺` from it) even
    /// where one would do ([`ModalBackend::two_sweeps`]).
    two_sweeps: bool,
    /// Whether the last [`Backend::prior_cross_covariance`] took `U` from
    /// the old `P` (one sweep to `P⁺`) rather than from a formed `P⁻`.
    one_sweep: bool,
    /// `Q Hᵀ` for the `H` of `ht`.
    noise: Option<NoiseProduct>,
    /// `Λᵀ Hᵀ` (`g`), `X = P Λᵀ Hᵀ` (`n × m`) and `Bᵀ Hᵀ` (`2r × m`) of
    /// the one-sweep `U`.
    g: DMatrix<f64>,
    x: DMatrix<f64>,
    bh: DMatrix<f64>,
    /// The one sweep's `N = G S G - 2 G`, the Cholesky factor of `S` and
    /// `G = S⁻¹` (`m × m`).
    core: DMatrix<f64>,
    chol: DMatrix<f64>,
    inverse: DMatrix<f64>,
}

/// `Q Hᵀ` (`n × m`) of the one-sweep `U`, for the `H` of the `Hᵀ` kept
/// (dropped when that is made again) and, in debug builds, with the `Q`
/// (which the filter holds fixed: [`Backend`]'s contract).
#[derive(Debug, Clone)]
struct NoiseProduct {
    #[cfg(debug_assertions)]
    q: DMatrix<f64>,
    qh: DMatrix<f64>,
}

/// The one-sweep fused step is taken only where every block of `Λ` is
/// 1 × 1 or 2 × 2 and no 2 × 2 block departs from normality
/// ([`departure_2x2`]) by more than this: each entry of `Λ P Λᵀ` is then a
/// sum of at most four products without much cancellation from `Λ`, so
/// `U` from the old `P` stays within a few roundings of the product with
/// the `P⁻` the sweep forms (measured on the paper rotor, whose largest
/// departure is 2.8: the module docs). The bound is a judgement, not a
/// proof: it keeps out what failed before (blocks of hundreds of states)
/// and strongly non-normal pairs.
const ONE_SWEEP_DEPARTURE: f64 = 10.0;

/// `Hᵀ` (`n × m`, column major) for the panel product `U = P⁻ Hᵀ`, with
/// the `H` it was made for (compared bitwise: one memcmp, stricter than
/// `==` only for ±0 and NaN, which at worst transposes again).
#[derive(Debug, Clone)]
struct Transposed {
    h: DMatrix<f64>,
    ht: DMatrix<f64>,
}

impl Transposed {
    fn fits(&self, h: &DMatrix<f64>) -> bool {
        self.h.shape() == h.shape()
            && pulp::bytemuck::cast_slice::<f64, u64>(self.h.as_slice())
                == pulp::bytemuck::cast_slice::<f64, u64>(h.as_slice())
    }
}

/// `out ← P⁻ + lower(A Bᵀ)` mirrored, `A = [K | V]`, `B = [V | K]` (both
/// read from one buffer `terms = [K | V | K]`),
/// `V = K S / 2 - U`: the rank-`2m` Joseph form `(I - K H) P⁻ (I - K H)ᵀ
/// + K R Kᵀ` expanded with `U = P⁻ Hᵀ` and `S = H U + R` (it does not use
/// `H` itself), by the sweep of [`LowerSweep`] in its `plain` mode (the
/// chain of each entry starts from `P⁻`). Returns whether every entry of
/// `out` is finite.
fn joseph_sweep(
    prior: &DMatrix<f64>,
    gain: &DMatrix<f64>,
    u: &DMatrix<f64>,
    s: &DMatrix<f64>,
    terms: &mut DMatrix<f64>,
    out: &mut DMatrix<f64>,
) -> bool {
    let (n, m) = gain.shape();
    if terms.shape() != (n, 3 * m) {
        *terms = DMatrix::zeros(n, 3 * m);
    }
    let ts = terms.as_mut_slice();
    ts[..m * n].copy_from_slice(gain.as_slice());
    pulp::Arch::new().dispatch(JosephTerms {
        v: &mut ts[m * n..2 * m * n],
        k: gain.as_slice(),
        u: u.as_slice(),
        s,
        n,
    });
    ts[2 * m * n..].copy_from_slice(gain.as_slice());
    let (ts, pm) = (terms.as_slice(), prior.as_slice());
    // `diag`, `sub`, `sup` and `q` are not read in the plain mode
    let inputs = SweepInputs {
        plain: true,
        diag: &pm[..n],
        sub: &pm[..n],
        sup: &pm[..n],
        coupled: &[],
        w: pm,
        q: pm,
        a: &ts[..2 * m * n],
        b: &ts[m * n..],
        n,
    };
    lower_sweep(inputs, out.as_mut_slice())
}

impl ModalBackend {
    /// A modal back end whose fused step always forms `P⁻` by a sweep and
    /// takes `U = P⁻ Hᵀ` from it, then `P⁺` by a second sweep: the
    /// separate predict and update bit for bit, on every base. The default
    /// back end does so only where `Λ` has blocks larger than 2 × 2 or
    /// 2 × 2 blocks far from normal, and elsewhere takes `U` from the old
    /// `P` and `P⁺` in one sweep ([`BlockDiagonalMatrix::allows_one_sweep`],
    /// the module docs).
    pub fn two_sweeps() -> Self {
        Self {
            two_sweeps: true,
            ..Self::default()
        }
    }

    /// The predict's low-rank set-up: the active pairs among the first
    /// `pairs` of `values` into
    /// `left[:, ..r] = L`, `rr = R`, then `Y = P R` and
    /// `Z = Λ Y + L (Rᵀ Y) / 2` into `left[:, r..2r]`, and
    /// `right[:, ..2r] = [Z | L]`; `r` is kept in `self.rank`.
    fn low_rank_terms(&mut self, p: &DMatrix<f64>, base: &BlockDiagonalMatrix, values: &DMatrix<f64>, pairs: usize) {
        let n = p.nrows();
        let r_all = values.ncols() / 2;
        assert!(pairs <= r_all, "pairs in use: at most the rank");
        // Non-zero pairs only, among the first `pairs` (a model declares its
        // largest rank, and either reports the pairs it wrote in a step,
        // `ProcessModel::jacobian_pairs`, or fills zeros for the absent
        // ones), tested in one vectorised pass, and the columns copied as
        // slices: nalgebra's element iterators took 2 % of the paper step
        // and 17 % of the stabilised one.
        assert_eq!(values.nrows(), n, "low-rank values: one row per state");
        let col = |c: usize| &values.as_slice()[c * n..(c + 1) * n];
        self.active.resize(pairs, false);
        pulp::Arch::new().dispatch(ActivePairs {
            values: values.as_slice(),
            n,
            rank: r_all,
            out: &mut self.active,
        });
        let flags = &self.active;
        let active = |c: usize| flags[c];
        let r = (0..pairs).filter(|&c| active(c)).count();
        self.rank = r;
        // room for every pair of `values`, so that a rank that changes from
        // step to step (contact on and off) does not reallocate
        if self.left.nrows() != n || self.left.ncols() < 2 * r {
            self.left = DMatrix::zeros(n, 2 * r_all);
            self.right = DMatrix::zeros(n, 2 * r_all);
        }
        if r == 0 {
            return;
        }
        if self.rr.shape() != (n, r) {
            self.rr = DMatrix::zeros(n, r);
            self.y = DMatrix::zeros(n, r);
            self.ly = DMatrix::zeros(n, r);
            self.small = DMatrix::zeros(r, r);
        }
        let (rr, left) = (self.rr.as_mut_slice(), self.left.as_mut_slice());
        for (a, c) in (0..pairs).filter(|&c| active(c)).enumerate() {
            rr[a * n..(a + 1) * n].copy_from_slice(col(r_all + c));
            left[a * n..(a + 1) * n].copy_from_slice(col(c));
        }
        // Y = P R, Λ Y, Rᵀ Y
        let rv = MatRef::from_column_major_slice(self.rr.as_slice(), n, r);
        panel_product(p.as_slice(), self.rr.as_slice(), self.y.as_mut_slice(), n, r);
        base.apply_left(self.y.as_slice(), self.ly.as_mut_slice(), r);
        // Rᵀ Y (r × r)
        matmul(
            MatMut::from_column_major_slice_mut(self.small.as_mut_slice(), r, r),
            Accum::Replace,
            rv.transpose(),
            MatRef::from_column_major_slice(self.y.as_slice(), n, r),
            1.0,
            Par::Seq,
        );
        // Z = Λ Y + L (Rᵀ Y) / 2 into left[:, r..2r]
        {
            let (l, z) = self.left.as_mut_slice()[..2 * r * n].split_at_mut(r * n);
            z.copy_from_slice(self.ly.as_slice());
            matmul(
                MatMut::from_column_major_slice_mut(z, n, r),
                Accum::Add,
                MatRef::from_column_major_slice(l, n, r),
                MatRef::from_column_major_slice(self.small.as_slice(), r, r),
                0.5,
                Par::Seq,
            );
        }
        let (left, right) = (self.left.as_slice(), self.right.as_mut_slice());
        right[..r * n].copy_from_slice(&left[r * n..2 * r * n]);
        right[r * n..2 * r * n].copy_from_slice(&left[..r * n]);
    }

    /// `out ← Λ P Λᵀ + Q + left[:, ..k] right[:, ..k]ᵀ`, exactly
    /// symmetric: `W = P Λᵀ` (vectorised column operations for the blocks
    /// of size ≤ 2, [`big_columns`] for each larger block), the rows of the
    /// larger blocks replaced by `Λ_I W[I, :]` ([`big_rows`]), then
    /// one sweep over the lower half that writes both halves
    /// ([`LowerSweep`]). Returns whether every entry of `out` is finite.
    fn sweep(
        &mut self,
        p: &DMatrix<f64>,
        base: &BlockDiagonalMatrix,
        q: &DMatrix<f64>,
        k: usize,
        out: &mut DMatrix<f64>,
    ) -> bool {
        let n = p.nrows();
        assert_eq!(base.dim(), n, "base dimension");
        let ld = n + 2;
        if self.h.len() != ld * n {
            // pad rows are zero and stay zero
            self.h = vec![0.0; ld * n];
        }
        pulp::Arch::new().dispatch(RightTranspose {
            diag: &base.diag,
            sub: &base.sub,
            sup: &base.sup,
            blocks: &base.blocks,
            p: p.as_slice(),
            w: &mut self.h,
            n,
        });
        let best = Isa::best();
        let isa = |blk: &BigBlock| if blk.len <= TILED_BLOCK { best } else { Isa::Faer };
        for blk in &base.big {
            big_columns(isa(blk), p.as_slice(), blk, &mut self.h, n);
        }
        for blk in &base.big {
            big_rows(isa(blk), blk, &mut self.h, &mut self.panel, n);
        }
        let inputs = SweepInputs {
            plain: false,
            diag: &base.diag_sweep,
            sub: &base.sub,
            sup: &base.sup,
            coupled: &base.coupled,
            w: &self.h,
            q: q.as_slice(),
            a: &self.left.as_slice()[..n * k],
            b: &self.right.as_slice()[..n * k],
            n,
        };
        lower_sweep(inputs, out.as_mut_slice())
    }

    /// `U = P⁻ Hᵀ` without forming `P⁻ = Λ P Λᵀ + A Bᵀ + Q`
    /// (`A = [L | Z]`, `B = [Z | L]` of [`ModalBackend::low_rank_terms`],
    /// already set up): `U = Λ (P (Λᵀ Hᵀ)) + A (Bᵀ Hᵀ) + Q Hᵀ`, one panel
    /// product `n × n` by `n × m` and `O(n m (b̄ + r))` more; `Q Hᵀ` is
    /// kept between steps.
    fn cross_covariance_from_old(
        &mut self,
        p: &DMatrix<f64>,
        base: &BlockDiagonalMatrix,
        q: &DMatrix<f64>,
        h: &DMatrix<f64>,
        u: &mut DMatrix<f64>,
    ) {
        let (m, n) = h.shape();
        let k = 2 * self.rank;
        let (ht, made) = transposed(&mut self.ht, h);
        if made {
            // made for the `H` of the `Hᵀ` kept
            self.noise = None;
        }
        #[cfg(debug_assertions)]
        if let Some(c) = &self.noise {
            debug_assert!(c.q == *q, "the filter's Q changed between steps");
        }
        if self.noise.is_none() {
            let mut qh = DMatrix::zeros(n, m);
            panel_product(q.as_slice(), ht.as_slice(), qh.as_mut_slice(), n, m);
            self.noise = Some(NoiseProduct {
                #[cfg(debug_assertions)]
                q: q.clone(),
                qh,
            });
        }
        if self.g.shape() != (n, m) {
            self.g = DMatrix::zeros(n, m);
            self.x = DMatrix::zeros(n, m);
        }
        base.apply_left_transposed(ht.as_slice(), self.g.as_mut_slice(), m);
        panel_product(p.as_slice(), self.g.as_slice(), self.x.as_mut_slice(), n, m);
        base.apply_left(self.x.as_slice(), u.as_mut_slice(), m);
        *u += &self.noise.as_ref().expect("set above").qh;
        if k > 0 {
            if self.bh.shape() != (k, m) {
                self.bh = DMatrix::zeros(k, m);
            }
            let a = MatRef::from_column_major_slice(&self.left.as_slice()[..n * k], n, k);
            let b = MatRef::from_column_major_slice(&self.right.as_slice()[..n * k], n, k);
            matmul(
                MatMut::from_column_major_slice_mut(self.bh.as_mut_slice(), k, m),
                Accum::Replace,
                b.transpose(),
                MatRef::from_column_major_slice(ht.as_slice(), n, m),
                1.0,
                Par::Seq,
            );
            matmul(
                MatMut::from_column_major_slice_mut(u.as_mut_slice(), n, m),
                Accum::Add,
                a,
                MatRef::from_column_major_slice(self.bh.as_slice(), k, m),
                1.0,
                Par::Seq,
            );
        }
    }

    /// The one sweep's rank terms after the predict's, in place:
    /// `left[:, ..k] = [L | Z | U]`, `right[:, ..k] = [Z | L | U N]` with
    /// `N = G S G - 2 G`, `G = S⁻¹` (by the Cholesky factor of `S`): the
    /// Joseph form `P⁻ - K Uᵀ - U Kᵀ + K S Kᵀ` of the gain `K = U G`,
    /// `P⁻ + U N Uᵀ`, rank `m` instead of `2m`. Returns `k = 2r + m`, or
    /// `None` if `S` is not positive definite.
    ///
    /// `U G` is the filter's gain `U S⁻¹` to rounding of the solve, and the
    /// Joseph form is stationary in the gain at `U S⁻¹` (its change is
    /// `(K' - K) S (K' - K)ᵀ`), so `P⁺` is that of the filter's gain to
    /// second order in that rounding.
    fn one_sweep_terms(&mut self, u: &DMatrix<f64>, s: &DMatrix<f64>) -> Option<usize> {
        let (n, m) = u.shape();
        let r2 = 2 * self.rank;
        let k = r2 + m;
        if self.left.ncols() < k {
            // once: room for the update's terms after every pair's
            let cols = self.left.ncols().max(r2) + m;
            self.left.resize_horizontally_mut(cols, 0.0);
            self.right.resize_horizontally_mut(cols, 0.0);
        }
        if self.core.shape() != (m, m) {
            self.core = DMatrix::zeros(m, m);
            self.chol = DMatrix::zeros(m, m);
            self.inverse = DMatrix::zeros(m, m);
        }
        crate::validate::cholesky(s, &mut self.chol).ok()?;
        let g = &mut self.inverse;
        g.fill_with_identity();
        for c in 0..m {
            crate::validate::cholesky_solve_in_place(&self.chol, &mut g.as_mut_slice()[c * m..(c + 1) * m]);
        }
        // N = G S G - 2 G, exactly symmetric (G S into the factor's room)
        self.chol.gemm(1.0, g, s, 0.0);
        self.core.gemm(1.0, &self.chol, g, 0.0);
        for c in 0..m {
            for a in c..m {
                let v = 0.5 * (self.core[(a, c)] + self.core[(c, a)]) - (g[(a, c)] + g[(c, a)]);
                self.core[(a, c)] = v;
                self.core[(c, a)] = v;
            }
        }
        let (a, b) = (self.left.as_mut_slice(), self.right.as_mut_slice());
        a[r2 * n..k * n].copy_from_slice(u.as_slice());
        matmul(
            MatMut::from_column_major_slice_mut(&mut b[r2 * n..k * n], n, m),
            Accum::Replace,
            MatRef::from_column_major_slice(u.as_slice(), n, m),
            MatRef::from_column_major_slice(self.core.as_slice(), m, m),
            1.0,
            Par::Seq,
        );
        Some(k)
    }

    /// `out ← Λ P Λᵀ + L Zᵀ + Z Lᵀ + Q`.
    fn predict_block_low_rank(
        &mut self,
        p: &DMatrix<f64>,
        base: &BlockDiagonalMatrix,
        values: &DMatrix<f64>,
        pairs: usize,
        q: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        self.low_rank_terms(p, base, values, pairs);
        let k = 2 * self.rank;
        // the filter checks P⁻ itself on this path (`Ekf::finish_predict`)
        let _finite = self.sweep(p, base, q, k, out);
    }
}

impl Backend for ModalBackend {
    fn name(&self) -> String {
        "modal".into()
    }

    fn prepare(&mut self, n: usize, m: usize) {
        self.fallback.prepare(n, m);
        self.h = vec![0.0; (n + 2) * n];
        self.prior = DMatrix::zeros(n, n);
        self.update_terms = DMatrix::zeros(n, 3 * m);
        self.noise = None;
    }

    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        match f {
            Jacobian::BlockLowRank { base, values, pairs } => {
                self.predict_block_low_rank(p, base, values, pairs, q, out)
            }
            other => self.fallback.predict_covariance(p, other, q, out),
        }
    }

    /// `U = P Hᵀ`: for a dense `H` the panel product of the fused step
    /// (so that the separate and the fused step agree bit for bit).
    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>) {
        match h {
            Observation::Selection(_) => self.fallback.cross_covariance(p, h, u),
            Observation::Dense(h) => times_transpose(&mut self.ht, p, h, u),
        }
    }

    /// The rank-`2m` Joseph form of the fused step (`joseph_sweep`: the
    /// module docs).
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
        // the filter checks `out` itself on this path (`Ekf::update`)
        let _finite = joseph_sweep(p, k, u, s, &mut self.update_terms, out);
    }

    /// For [`Jacobian::BlockLowRank`] and a dense `H`: where the base allows
    /// the one-sweep step (the module docs), `U` from the old `P`
    /// (`cross_covariance_from_old`) and nothing else;
    /// otherwise `P⁻` by the predict's sweep, kept for
    /// [`Backend::fused_covariance`], then `U = P⁻ Hᵀ` by the panel
    /// product. That `U` is that of the `P⁻` the update starts from; the
    /// one from the old `P` differs from it by the rounding of `Λ P Λᵀ`,
    /// which the Joseph form does not forgive where it is large: with the
    /// 301-state blocks of the 128-element mesh, 1e-9 of `U`
    /// (`docs/performance.md`), and the filter lost positive definiteness
    /// in 5 steps. On the two-sweep path, returns `false` (the filter then
    /// takes the separate path, which reports it) if `P⁻` is not finite;
    /// the one-sweep path leaves that to [`Backend::fused_covariance`]'s
    /// test of `P⁺`, which a non-finite `P⁻` makes non-finite too.
    fn prior_cross_covariance(
        &mut self,
        p: &DMatrix<f64>,
        f: Jacobian<'_>,
        q: &DMatrix<f64>,
        h: Observation<'_>,
        u: &mut DMatrix<f64>,
    ) -> bool {
        self.one_sweep = false;
        let (Jacobian::BlockLowRank { base, values, pairs }, Observation::Dense(hm)) = (f, h) else {
            return false;
        };
        let n = p.nrows();
        self.low_rank_terms(p, base, values, pairs);
        self.one_sweep = !self.two_sweeps && base.allows_one_sweep();
        if self.one_sweep {
            self.cross_covariance_from_old(p, base, q, hm, u);
            return true;
        }
        let mut prior = std::mem::take(&mut self.prior);
        if prior.shape() != (n, n) {
            prior = DMatrix::zeros(n, n);
        }
        let finite = self.sweep(p, base, q, 2 * self.rank, &mut prior);
        self.prior = prior;
        if !finite {
            return false;
        }
        times_transpose(&mut self.ht, &self.prior, hm, u);
        true
    }

    /// `P⁺` from the `P⁻` of [`Backend::prior_cross_covariance`] by the
    /// Joseph form's sweep (the module docs), or `P⁻` itself if the
    /// measurement was gated (`update` `None`): the separate predict and
    /// update, bit for bit. On the one-sweep path, `P⁺` by the predict's
    /// sweep with the update's terms appended, or `P⁻` by the predict's
    /// sweep if gated (the separate predict's bits).
    fn fused_covariance(
        &mut self,
        p: &DMatrix<f64>,
        f: Jacobian<'_>,
        q: &DMatrix<f64>,
        _h: Observation<'_>,
        update: Option<UpdateTerms<'_>>,
        out: &mut DMatrix<f64>,
    ) -> bool {
        if self.one_sweep {
            let Jacobian::BlockLowRank { base, .. } = f else {
                unreachable!("the one-sweep step is taken only for a block-low-rank Jacobian");
            };
            let k = match update {
                None => 2 * self.rank,
                Some(UpdateTerms { u, s, .. }) => match self.one_sweep_terms(u, s) {
                    Some(k) => k,
                    // the filter factored S; here it is not positive definite
                    None => return false,
                },
            };
            return self.sweep(p, base, q, k, out);
        }
        match update {
            None => {
                // checked finite by the sweep that formed it
                std::mem::swap(out, &mut self.prior);
                true
            }
            Some(UpdateTerms { gain, u, s, .. }) => joseph_sweep(&self.prior, gain, u, s, &mut self.update_terms, out),
        }
    }
}

/// `u ← p Hᵀ` by [`panel_product`], with `Hᵀ` kept in `cache` between calls.
fn times_transpose(cache: &mut Option<Transposed>, p: &DMatrix<f64>, h: &DMatrix<f64>, u: &mut DMatrix<f64>) {
    let (m, n) = h.shape();
    let (ht, _) = transposed(cache, h);
    panel_product(p.as_slice(), ht.as_slice(), u.as_mut_slice(), n, m);
}

/// `Hᵀ` from `cache`, made again (and `true` returned with it) if the
/// cache holds another `H`.
fn transposed<'c>(cache: &'c mut Option<Transposed>, h: &DMatrix<f64>) -> (&'c DMatrix<f64>, bool) {
    let made = !cache.as_ref().is_some_and(|c| c.fits(h));
    if made {
        *cache = Some(Transposed {
            h: h.clone(),
            ht: h.transpose(),
        });
    }
    (&cache.as_ref().expect("set above").ht, made)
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
        let xv = DVector::from_fn(n, |i, _| v(i, 1, 0.2));
        let mut yv = DVector::zeros(n);
        base.mul_vec(&xv, &mut yv);
        assert!((&yv - &dense * &xv).amax() <= 1e-15);
        // the big blocks sum as nalgebra's `gemv`, bit for bit: those of the
        // sample, and blocks of every register layout (8 and 16 padded
        // rows, whole and partial last registers, and over 16 states)
        let layouts = [1usize, 3, 8, 2, 9, 16, 1, 17, 23, 2]
            .iter()
            .enumerate()
            .map(|(b, &l)| DMatrix::from_fn(l, l, |i, j| v(i + b, j + 1, 0.3)))
            .collect();
        let layouts = BlockDiagonalMatrix::new(layouts).unwrap();
        for base in [&base, &layouts] {
            let n = base.dim();
            let xv = DVector::from_fn(n, |i, _| v(i, 1, 0.2));
            let mut yv = DVector::from_element(n, f64::NAN);
            base.mul_vec(&xv, &mut yv);
            for (s, b) in base.blocks().filter(|(_, b)| b.nrows() > SMALL) {
                let mut want = DVector::zeros(b.nrows());
                want.gemv(1.0, b, &xv.rows(s, b.nrows()), 0.0);
                for (i, w) in want.iter().enumerate() {
                    assert_eq!(yv[s + i].to_bits(), w.to_bits(), "block at {s}, row {i}");
                }
            }
            assert!((&yv - base.to_dense() * &xv).amax() <= 1e-15 * xv.amax() * n as f64);
        }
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
            pairs: 3,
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
        // W is written only on the rows the sweeps read: with NaN in every
        // other entry of its buffer (the pad rows stay 0) the result is the
        // same, bit for bit
        let ld = n + 2;
        modal.h = (0..ld * n)
            .map(|x| if x % ld == 0 || x % ld == ld - 1 { 0.0 } else { f64::NAN })
            .collect();
        let mut poisoned = DMatrix::zeros(n, n);
        modal.predict_covariance(&p, f, &q, &mut poisoned);
        for (x, (a, b)) in poisoned.iter().zip(got.iter()).enumerate() {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "entry ({}, {}) with unread rows of W = NaN",
                x % n,
                x / n
            );
        }
    }

    #[test]
    fn departure_from_normality_of_2x2_blocks() {
        let m = |a: f64, b: f64, c: f64, d: f64| DMatrix::from_row_slice(2, 2, &[a, b, c, d]);
        let close = |x: f64, want: f64| (x - want).abs() <= 1e-12 * want;
        // a scaled rotation, the same in coordinates of very different
        // sizes (a complex pair of the paper rotor), a diagonal and a
        // triangular matrix: normal once balanced
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        assert!(close(departure_2x2(&m(0.9 * c, 0.9 * s, -0.9 * s, 0.9 * c)), 1.0));
        assert!(close(departure_2x2(&m(0.962, 68.6, -0.00035, 0.962)), 1.0));
        assert!(close(departure_2x2(&m(0.5, 0.0, 0.0, -0.2)), 1.0));
        assert!(close(departure_2x2(&m(0.5, 3.0, 0.0, 0.4)), 1.0));
        // a complex pair with unequal diagonal: |λ|² = det = 0.05 + 1 = 1.05,
        // ‖b‖_F² balanced = 1 + 0.0025 + 2 = 3.0025
        assert!(close(departure_2x2(&m(1.0, 1.0, -1.0, 0.05)), 3.0025 / 2.1));
        // strongly non-normal: kept from the one-sweep step
        // (eigenvalues ±0.1 i: |λ|² = 0.01 + 0.01, ‖b‖_F² = 4.02)
        assert!(close(departure_2x2(&m(1.0, 1.01, -1.0, -1.0)), 4.02 / 0.02));
        assert!(departure_2x2(&m(1.0, 1.01, -1.0, -1.0)) > ONE_SWEEP_DEPARTURE);
        assert_eq!(departure_2x2(&m(0.0, 1.0, 0.0, 0.0)), f64::INFINITY);
    }

    /// A base with blocks of at most 2 × 2 (those of [`sample_base`]
    /// without its 5 × 5 and 6 × 6 blocks).
    fn small_base() -> BlockDiagonalMatrix {
        let blocks = sample_base()
            .blocks()
            .filter(|(_, b)| b.nrows() <= SMALL)
            .map(|(_, b)| b.clone())
            .collect();
        BlockDiagonalMatrix::new(blocks).unwrap()
    }

    #[test]
    fn transposed_block_products_equal_dense_ones() {
        for base in [sample_base(), small_base()] {
            let n = base.dim();
            let x = DMatrix::from_fn(n, 3, |i, j| v(i, j, 0.7));
            let mut got = DMatrix::zeros(n, 3);
            base.apply_left_transposed(x.as_slice(), got.as_mut_slice(), 3);
            let want = base.to_dense().transpose() * &x;
            assert!((&got - &want).amax() <= 1e-15 * x.amax() * 4.0);
        }
    }

    /// The fused step's `U` and `P⁺`: on a base with a block larger than
    /// 2 × 2 the default back end takes the two sweeps, bit for bit those
    /// of [`ModalBackend::two_sweeps`]; on a base of small blocks it takes
    /// `U` from the old `P` and `P⁺` in one sweep, within rounding of the
    /// dense `P⁻ Hᵀ` and Joseph form (`U`, `P⁻`: 2e-14 of the largest
    /// entry, sums of at most `n` products in another order; `P⁺`: 5e-14 of
    /// the largest entry of `P⁻`).
    #[test]
    fn one_sweep_step_where_the_blocks_allow_it() {
        for (base, one) in [(sample_base(), false), (small_base(), true)] {
            let n = base.dim();
            let m = 2;
            let a = DMatrix::from_fn(n, n, |i, j| v(i, j, 0.5));
            let p = &a * a.transpose() + DMatrix::identity(n, n);
            let b = DMatrix::from_fn(n, n, |i, j| v(i, j, 1.5));
            let q = &b * b.transpose() * 0.01;
            let values = DMatrix::from_fn(n, 4, |i, j| v(i, j, 0.9));
            let f = Jacobian::BlockLowRank {
                base: &base,
                values: &values,
                pairs: 2,
            };
            let hm = DMatrix::from_fn(m, n, |i, j| v(i, j, 2.5));
            let h = Observation::Dense(&hm);
            let r = DMatrix::identity(m, m) * 0.1;
            let mut dense_f = base.to_dense();
            dense_f.gemm(1.0, &values.columns(0, 2), &values.columns(2, 2).transpose(), 1.0);
            let prior = &dense_f * &p * dense_f.transpose() + &q;
            let want_u = &prior * hm.transpose();
            let s = &hm * &want_u + &r;
            let gain = &want_u * s.clone().try_inverse().unwrap();
            let ikh = DMatrix::identity(n, n) - &gain * &hm;
            let want_p = &ikh * &prior * ikh.transpose() + &gain * &r * gain.transpose();
            let mut results = Vec::new();
            for mut backend in [ModalBackend::default(), ModalBackend::two_sweeps()] {
                backend.prepare(n, m);
                let mut u = DMatrix::zeros(n, m);
                assert!(backend.prior_cross_covariance(&p, f, &q, h, &mut u));
                assert_eq!(backend.one_sweep, one && !backend.two_sweeps);
                let err = (&u - &want_u).amax() / want_u.amax();
                assert!(err <= 2e-14, "U: relative difference {err:e}");
                let terms = UpdateTerms {
                    gain: &gain,
                    r: &r,
                    u: &u,
                    s: &s,
                };
                let mut out = DMatrix::zeros(n, n);
                assert!(backend.fused_covariance(&p, f, &q, h, Some(terms), &mut out));
                // relative to P⁻, the size of the terms the Joseph form sums
                // (here P⁺ is 28 times smaller, and the reference's own
                // product form, with an explicit S⁻¹, rounds differently):
                // measured 1.4e-14 with the 5 × 5 and 6 × 6 blocks, 2.9e-15
                // without
                let err = (&out - &want_p).amax() / prior.amax();
                assert!(err <= 5e-14, "P⁺: difference {err:e} of the largest entry of P⁻");
                assert_eq!(out, out.transpose(), "exactly symmetric");
                // gated: P⁻
                let mut gated = DMatrix::zeros(n, n);
                assert!(backend.prior_cross_covariance(&p, f, &q, h, &mut u));
                assert!(backend.fused_covariance(&p, f, &q, h, None, &mut gated));
                let err = (&gated - &prior).amax() / prior.amax();
                assert!(err <= 2e-14, "P⁻: relative difference {err:e}");
                results.push((u, out, gated));
            }
            let same =
                |x: &DMatrix<f64>, y: &DMatrix<f64>| x.iter().zip(y.iter()).all(|(a, b)| a.to_bits() == b.to_bits());
            let ((u0, p0, g0), (u1, p1, g1)) = (&results[0], &results[1]);
            assert_eq!(same(u0, u1), !one, "U of the two paths the same bits: {}", !one);
            assert_eq!(same(p0, p1), !one, "P⁺ of the two paths the same bits: {}", !one);
            assert!(same(g0, g1), "the gated P⁻ is the predict's sweep on both paths");
        }
    }

    /// The one-sweep `U` keeps `Q Hᵀ` for the `H` it was made for, until
    /// `prepare` (a new filter, whose `Q` may differ) or another `H`.
    #[test]
    fn one_sweep_noise_product_follows_h_and_prepare() {
        let base = small_base();
        let n = base.dim();
        let a = DMatrix::from_fn(n, n, |i, j| v(i, j, 0.5));
        let p = &a * a.transpose() + DMatrix::identity(n, n);
        let values = DMatrix::from_fn(n, 4, |i, j| v(i, j, 0.9));
        let f = Jacobian::BlockLowRank {
            base: &base,
            values: &values,
            pairs: 2,
        };
        let mut dense_f = base.to_dense();
        dense_f.gemm(1.0, &values.columns(0, 2), &values.columns(2, 2).transpose(), 1.0);
        let fpf = &dense_f * &p * dense_f.transpose();
        let mut backend = ModalBackend::default();
        let mut u = DMatrix::zeros(n, 2);
        for (q_seed, h_seed, prepare) in [(1.5, 2.5, true), (1.5, 3.5, false), (0.2, 3.5, true)] {
            let b = DMatrix::from_fn(n, n, |i, j| v(i, j, q_seed));
            let q = &b * b.transpose() * 0.01;
            let hm = DMatrix::from_fn(2, n, |i, j| v(i, j, h_seed));
            if prepare {
                backend.prepare(n, 2);
            }
            assert!(backend.prior_cross_covariance(&p, f, &q, Observation::Dense(&hm), &mut u));
            assert!(backend.one_sweep);
            let want = (&fpf + &q) * hm.transpose();
            let err = (&u - &want).amax() / want.amax();
            assert!(err <= 2e-14, "Q {q_seed}, H {h_seed}: relative difference {err:e}");
        }
    }

    /// The tiled sweeps this CPU can run, by name: AVX2 ([`TileSweep::run`])
    /// and AVX-512 ([`TileSweep::run_wide`]). Empty without AVX2/FMA.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::type_complexity)]
    fn tiled_sweeps() -> Vec<(&'static str, Box<dyn Fn(SweepInputs<'_>, &mut [f64]) -> bool>)> {
        let mut out: Vec<(&'static str, Box<dyn Fn(SweepInputs<'_>, &mut [f64]) -> bool>)> = Vec::new();
        if let Some(simd) = pulp::x86::V3::try_new() {
            out.push((
                "avx2",
                Box::new(move |inputs, out| simd.vectorize(|| TileSweep { simd, inputs, out }.run())),
            ));
        }
        if let Some(wide) = pulp::x86::V4::try_new() {
            out.push((
                "avx512",
                Box::new(move |inputs, out| {
                    wide.vectorize(|| {
                        TileSweep {
                            simd: *wide,
                            inputs,
                            out,
                        }
                        .run_wide(wide)
                    })
                }),
            ));
        } else {
            eprintln!("no AVX-512: the wide tiles are not tested here");
        }
        out
    }

    /// The tiled sweep (AVX2 and FMA) against the column sweep, for every
    /// remainder `n mod 4`, the sizes where the last group has fewer than 4
    /// rows below its diagonal tile, and 0, 3 and 16 rank terms, in both
    /// modes: equal bit for bit (the same chain of fused multiply–adds per
    /// entry), and every entry of both halves written. The tridiagonal has
    /// neighbours on two rows in three, or only on rows 5, 6 and `n - 2`
    /// (so that tiles of rows without neighbours, which skip their terms,
    /// meet tiles with some); `Λ` has zeros on its diagonal and `Q` exact
    /// zeros of both signs, so that some chains are `-0`, whose sign a
    /// term `fma(0, W, -0)` would change. In the plain mode
    /// the column sweep against the chain written out,
    /// `fma(A[i, k-1], B[j, k-1], … fma(A[i, 0], B[j, 0], P⁻[i, j]))`, on
    /// both halves.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn tile_sweep_equals_the_column_sweep() {
        let sweeps = tiled_sweeps();
        if sweeps.is_empty() {
            eprintln!("no AVX2/FMA: the tiled sweep is not used here");
            return;
        }
        for (n, plain) in (1usize..=17)
            .chain([20, 21, 24, 27, 28, 31, 74])
            .flat_map(|n| [(n, false), (n, true)])
        {
            for (k, sparse) in [0usize, 3, 16].into_iter().flat_map(|k| [(k, false), (k, true)]) {
                let has = |i: usize, r: usize| {
                    if sparse {
                        [5, 6, n.saturating_sub(2)].contains(&i)
                    } else {
                        i % 3 == r
                    }
                };
                // zero on some rows, so that `fma(d, W, Q)` is ±0 where `Q` is
                let diag: Vec<f64> = (0..n).map(|i| if i % 5 == 2 { 0.0 } else { v(i, 0, 0.1) }).collect();
                let sub: Vec<f64> = (0..n).map(|i| if has(i, 1) { v(i, 1, 0.2) } else { 0.0 }).collect();
                let sup: Vec<f64> = (0..n).map(|i| if has(i, 0) { v(i, 2, 0.3) } else { 0.0 }).collect();
                let coupled = coupled_prefix(&sub, &sup);
                let ld = if plain { n } else { n + 2 };
                let w: Vec<f64> = (0..ld * n)
                    .map(|x| {
                        let (j, i) = (x / ld, x % ld);
                        if !plain && (i == 0 || i == ld - 1) {
                            0.0
                        } else {
                            v(i, j, 0.4)
                        }
                    })
                    .collect();
                let q: Vec<f64> = (0..n * n)
                    .map(|x| match x % 7 {
                        0 => -0.0,
                        1 => 0.0,
                        _ => v(x % n, x / n, 0.5),
                    })
                    .collect();
                let a: Vec<f64> = (0..n * k).map(|x| v(x % n, x / n, 0.6)).collect();
                let b: Vec<f64> = (0..n * k).map(|x| v(x % n, x / n, 0.7)).collect();
                let inputs = || SweepInputs {
                    plain,
                    diag: &diag,
                    sub: &sub,
                    sup: &sup,
                    coupled: &coupled,
                    w: &w,
                    q: &q,
                    a: &a,
                    b: &b,
                    n,
                };
                let mut want = vec![f64::NAN; n * n];
                pulp::Arch::new().dispatch(LowerSweep {
                    inputs: inputs(),
                    out: &mut want,
                });
                assert!(
                    want.iter().all(|x| x.is_finite()),
                    "n {n}, k {k}: column sweep wrote every entry"
                );
                if plain {
                    for (x, wx) in want.iter().enumerate() {
                        let (i, j) = (x % n, x / n);
                        let (lo, hi) = (i.max(j), i.min(j));
                        let chain = (0..k).fold(w[hi * n + lo], |acc, c| a[c * n + lo].mul_add(b[c * n + hi], acc));
                        assert_eq!(wx.to_bits(), chain.to_bits(), "plain, n {n}, k {k}, entry ({i}, {j})");
                    }
                }
                for (name, sweep) in &sweeps {
                    let mut got = vec![f64::NAN; n * n];
                    assert!(sweep(inputs(), &mut got), "{name}, n {n}, k {k}: reported finite");
                    for (x, (g, w)) in got.iter().zip(&want).enumerate() {
                        let (i, j) = (x % n, x / n);
                        assert_eq!(
                            g.to_bits(),
                            w.to_bits(),
                            "{name}, plain {plain}, sparse {sparse}, n {n}, k {k}, entry ({i}, {j})"
                        );
                    }
                }
            }
        }
    }

    /// The finiteness the tiled sweep reports (from the values it stores)
    /// against a pass over its output, with one NaN or infinity placed in
    /// `W`, `Q`, `A` or `B` at every position in turn (some reach the
    /// stored lower half, some only unread entries: both answers must
    /// agree either way), for every remainder `n mod 4`.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn tile_sweep_reports_finiteness_exactly() {
        let sweeps = tiled_sweeps();
        if sweeps.is_empty() {
            eprintln!("no AVX2/FMA: the tiled sweep is not used here");
            return;
        }
        let (mut non_finite, mut finite) = (0usize, 0usize);
        // 1-9: every remainder mod 4 in AVX2 tiles; 13, 19, 22: AVX-512 tiles
        // of 8 and 16 rows and the 8-row tile ending at n - 1
        for (n, plain) in [1usize, 3, 5, 6, 7, 9, 13, 19, 22]
            .into_iter()
            .flat_map(|n| [(n, false), (n, true)])
        {
            let k = 2;
            let ld = if plain { n } else { n + 2 };
            let diag: Vec<f64> = (0..n).map(|i| v(i, 0, 0.1)).collect();
            let sub: Vec<f64> = (0..n).map(|i| if i % 3 == 1 { v(i, 1, 0.2) } else { 0.0 }).collect();
            let sup: Vec<f64> = (0..n).map(|i| if i % 3 == 0 { v(i, 2, 0.3) } else { 0.0 }).collect();
            let coupled = coupled_prefix(&sub, &sup);
            let w0: Vec<f64> = (0..ld * n)
                .map(|x| {
                    let (j, i) = (x / ld, x % ld);
                    if !plain && (i == 0 || i == ld - 1) {
                        0.0
                    } else {
                        v(i, j, 0.4)
                    }
                })
                .collect();
            let q0: Vec<f64> = (0..n * n).map(|x| v(x % n, x / n, 0.5)).collect();
            let a0: Vec<f64> = (0..n * k).map(|x| v(x % n, x / n, 0.6)).collect();
            let b0: Vec<f64> = (0..n * k).map(|x| v(x % n, x / n, 0.7)).collect();
            for (which, len) in [(0usize, ld * n), (1, n * n), (2, n * k), (3, n * k)] {
                for at in 0..len {
                    let bad = if at % 2 == 0 { f64::NAN } else { f64::INFINITY };
                    let (mut w, mut q, mut a, mut b) = (w0.clone(), q0.clone(), a0.clone(), b0.clone());
                    match which {
                        0 if !plain && (at % ld == 0 || at % ld == ld - 1) => continue, // pad rows stay 0
                        0 => w[at] = bad,
                        1 if plain => continue, // Q is not read
                        1 => q[at] = bad,
                        2 => a[at] = bad,
                        _ => b[at] = bad,
                    }
                    let inputs = || SweepInputs {
                        plain,
                        diag: &diag,
                        sub: &sub,
                        sup: &sup,
                        coupled: &coupled,
                        w: &w,
                        q: &q,
                        a: &a,
                        b: &b,
                        n,
                    };
                    for (name, sweep) in &sweeps {
                        let mut out = vec![0.0; n * n];
                        let reported = sweep(inputs(), &mut out);
                        let scanned = out.iter().all(|x| x.is_finite());
                        assert_eq!(
                            reported, scanned,
                            "{name}, plain {plain}, n {n}, operand {which}, entry {at}"
                        );
                        if scanned {
                            finite += 1;
                        } else {
                            non_finite += 1;
                        }
                    }
                }
            }
        }
        assert!(
            non_finite > 100 && finite > 10,
            "both cases exercised: {non_finite}, {finite}"
        );
    }

    /// The active pairs of the low-rank values as `v != 0.0` decides them
    /// entry by entry: ±0 are zero, NaN and subnormals are not, on columns
    /// of every remainder of 8.
    #[test]
    fn active_pairs_follow_not_equal_to_zero() {
        let specials = [0.0, -0.0, f64::NAN, 5e-324, -1.0, f64::INFINITY];
        for n in [1usize, 7, 8, 9, 17, 74] {
            // pair c: specials[c / 6] in its L column, specials[c % 6] in its R column
            let r = 36;
            let mut values = DMatrix::<f64>::zeros(n, 2 * r);
            for c in 0..r {
                values[(c % n, c)] = specials[c / 6];
                values[(n - 1, r + c)] = specials[c % 6];
            }
            let mut out = vec![false; r];
            pulp::Arch::new().dispatch(ActivePairs {
                values: values.as_slice(),
                n,
                rank: r,
                out: &mut out,
            });
            for (c, got) in out.iter().enumerate() {
                let nonzero = |k: usize| values.column(k).iter().any(|v| *v != 0.0);
                assert_eq!(*got, nonzero(c) && nonzero(r + c), "n {n}, pair {c}");
            }
            assert!(out.iter().any(|a| *a) && out.iter().any(|a| !*a), "both kinds, n {n}");
        }
    }

    /// The big blocks' products in register tiles against faer's `matmul`,
    /// bit for bit: `W[s-1.., J] = P[s-1.., J] Λ_Jᵀ` ([`big_columns`]) and
    /// `W[I, ..s+l] ← Λ_I W[I, ..s+l]` ([`big_rows`]), for blocks of 3 (faer
    /// on every path), 4, 5, 9 and 10 (the paper's) at the start, in the
    /// middle and at the end, 8, 12, 13, 15, 16 (in place in registers) and
    /// 17 (through the panel), 33, 40 and 301 (the 128-element mesh's
    /// largest), on every instruction set this CPU has.
    #[test]
    fn big_block_products_equal_faer() {
        let mut isas = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(simd) = pulp::x86::V4::try_new() {
                isas.push(Isa::Avx512(simd));
            }
            if let Some(simd) = pulp::x86::V3::try_new() {
                isas.push(Isa::Avx2(simd));
            }
        }
        if isas.is_empty() {
            eprintln!("no AVX2/FMA: only faer runs the big blocks here");
            return;
        }
        for sizes in [
            vec![10usize, 1, 2, 9, 1],
            vec![1, 2, 1, 4, 1, 1, 5, 2, 3],
            vec![2, 1, 1, 1, 1, 2, 1, 1, 1, 1, 1, 1, 10, 1, 1, 9],
            vec![4],
            vec![1, 40, 2, 1, 33],
            vec![1, 301, 2, 1, 5],
            vec![3, 8, 1, 12, 2, 13, 1, 16, 15, 1, 17],
        ] {
            let blocks = sizes
                .iter()
                .enumerate()
                .map(|(b, &l)| DMatrix::from_fn(l, l, |i, j| v(i + b, j, 0.3)))
                .collect();
            let base = BlockDiagonalMatrix::new(blocks).unwrap();
            let n = base.dim();
            let ld = n + 2;
            let a = DMatrix::from_fn(n, n, |i, j| v(i, j, 0.5));
            let p = &a * a.transpose();
            let w0: Vec<f64> = (0..ld * n).map(|x| v(x % ld, x / ld, 0.9)).collect();
            for blk in &base.big {
                let (mut want_c, mut want_r) = (w0.clone(), w0.clone());
                let mut panel = Vec::new();
                big_columns(Isa::Faer, p.as_slice(), blk, &mut want_c, n);
                big_rows(Isa::Faer, blk, &mut want_r, &mut panel, n);
                for &isa in &isas {
                    let (mut got_c, mut got_r) = (w0.clone(), w0.clone());
                    big_columns(isa, p.as_slice(), blk, &mut got_c, n);
                    big_rows(isa, blk, &mut got_r, &mut panel, n);
                    for (what, got, want) in [("columns", &got_c, &want_c), ("rows", &got_r, &want_r)] {
                        for (x, (g, w)) in got.iter().zip(want).enumerate() {
                            assert_eq!(
                                g.to_bits(),
                                w.to_bits(),
                                "{isa:?} {what}, sizes {sizes:?}, block at {} of {}: W[{}, {}]",
                                blk.start,
                                blk.len,
                                x % ld,
                                x / ld
                            );
                        }
                    }
                    assert_ne!(got_c, w0, "columns written");
                    assert_ne!(got_r, w0, "rows written");
                }
            }
        }
    }

    /// The panel product `P G` against faer's `matmul`, bit for bit, for
    /// the sizes of the paper (74 × 4 and × 8), a remainder of every kind
    /// and the smallest `n`.
    #[test]
    fn panel_product_equals_faer() {
        for n in [4usize, 5, 6, 7, 8, 9, 12, 13, 15, 16, 20, 24, 29, 74] {
            for c in [4usize, 8] {
                let p: Vec<f64> = (0..n * n).map(|x| v(x % n, x / n, 0.2)).collect();
                let g: Vec<f64> = (0..n * c).map(|x| v(x % n, x / n, 0.8)).collect();
                let mut want = vec![f64::NAN; n * c];
                matmul(
                    MatMut::from_column_major_slice_mut(&mut want, n, c),
                    Accum::Replace,
                    MatRef::from_column_major_slice(&p, n, n),
                    MatRef::from_column_major_slice(&g, n, c),
                    1.0,
                    Par::Seq,
                );
                let mut paths: Vec<(&str, Vec<f64>)> = Vec::new();
                let mut got = vec![f64::NAN; n * c];
                panel_product(&p, &g, &mut got, n, c);
                paths.push(("dispatched", got));
                #[cfg(target_arch = "x86_64")]
                if let Some(simd) = pulp::x86::V3::try_new() {
                    let mut got = vec![f64::NAN; n * c];
                    simd.vectorize(|| tile::panel_product(simd, &p, &g, &mut got, n));
                    paths.push(("avx2", got));
                }
                #[cfg(target_arch = "x86_64")]
                if let Some(simd) = pulp::x86::V4::try_new()
                    && n >= 8
                {
                    let mut got = vec![f64::NAN; n * c];
                    simd.vectorize(|| wide::panel_product(simd, &p, &g, &mut got, n));
                    paths.push(("avx512", got));
                }
                for (name, got) in &paths {
                    for (x, (a, b)) in got.iter().zip(&want).enumerate() {
                        let (i, j) = (x % n, x / n);
                        assert_eq!(a.to_bits(), b.to_bits(), "{name}, n {n}, c {c}, entry ({i}, {j})");
                    }
                }
            }
        }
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
