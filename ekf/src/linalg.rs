//! The small dense linear-algebra interface the back ends are written
//! against (in the spirit of diffsol's `Matrix` trait and russell's
//! `russell_lab`): matrix products with optional transposes, on column-major
//! storage. All matrices are stored as `nalgebra::DMatrix<f64>`, the one
//! container type of the crate; a kernel set decides which library computes
//! the products. faer works on zero-copy views of the same storage.
//!
//! Both kernel sets run single-threaded (`Par::Seq` for faer, nalgebra's
//! `matrixmultiply` path), so timings compare algorithms, not thread pools,
//! and results are deterministic.

use std::fmt::Debug;

use nalgebra::DMatrix;

/// Whether an operand of [`DenseKernels::gemm`] is used as is or transposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `A`.
    N,
    /// `Aᵀ`.
    T,
}

/// Dense matrix products: the only operations whose cost grows like `n³`.
pub trait DenseKernels: Debug + Default + Clone {
    /// Short name used in reports and bench ids.
    const NAME: &'static str;

    /// `C ← α op(A) op(B)`, or `C ← C + α op(A) op(B)` if `accumulate`.
    ///
    /// # Panics
    /// If the shapes do not match (an internal error: the filter checks all
    /// user-supplied shapes before any product runs).
    fn gemm(c: &mut DMatrix<f64>, accumulate: bool, alpha: f64, a: &DMatrix<f64>, op_a: Op, b: &DMatrix<f64>, op_b: Op);

    /// As [`DenseKernels::gemm`] for a square `C` of which only the lower
    /// triangle (with the diagonal) is needed: the strict upper triangle is
    /// left unspecified. Kernels that can, compute only the lower half
    /// (about half the work of a full product).
    fn gemm_lower(
        c: &mut DMatrix<f64>,
        accumulate: bool,
        alpha: f64,
        a: &DMatrix<f64>,
        op_a: Op,
        b: &DMatrix<f64>,
        op_b: Op,
    ) {
        Self::gemm(c, accumulate, alpha, a, op_a, b, op_b);
    }
}

/// nalgebra's `gemm` (which hands large products to `matrixmultiply`).
/// [`DenseKernels::gemm_lower`] computes the full product.
#[derive(Debug, Default, Clone, Copy)]
pub struct Nalgebra;

/// faer's `matmul`, sequential; [`DenseKernels::gemm_lower`] uses faer's
/// triangular `matmul` and computes only the lower half.
#[derive(Debug, Default, Clone, Copy)]
pub struct Faer;

impl DenseKernels for Nalgebra {
    const NAME: &'static str = "nalgebra";

    fn gemm(
        c: &mut DMatrix<f64>,
        accumulate: bool,
        alpha: f64,
        a: &DMatrix<f64>,
        op_a: Op,
        b: &DMatrix<f64>,
        op_b: Op,
    ) {
        // A transposed operand is copied (O(size), against the product's
        // O(n³)) rather than passed as a row-strided view: nalgebra 0.34's
        // small-matrix fallback of `gemm` (any dimension <= 5, e.g. the
        // `n × m` products with m = 4) indexes out of bounds on views whose
        // row stride is not 1 (caught by the debug UB checks).
        let at;
        let a = match op_a {
            Op::N => a,
            Op::T => {
                at = a.transpose();
                &at
            }
        };
        let bt;
        let b = match op_b {
            Op::N => b,
            Op::T => {
                bt = b.transpose();
                &bt
            }
        };
        let beta = if accumulate { 1.0 } else { 0.0 };
        c.gemm(alpha, a, b, beta);
    }
}

fn faer_view(a: &DMatrix<f64>, op: Op) -> faer::MatRef<'_, f64> {
    let v = faer::MatRef::from_column_major_slice(a.as_slice(), a.nrows(), a.ncols());
    match op {
        Op::N => v,
        Op::T => v.transpose(),
    }
}

fn faer_accum(accumulate: bool) -> faer::Accum {
    if accumulate {
        faer::Accum::Add
    } else {
        faer::Accum::Replace
    }
}

impl DenseKernels for Faer {
    const NAME: &'static str = "faer";

    fn gemm(
        c: &mut DMatrix<f64>,
        accumulate: bool,
        alpha: f64,
        a: &DMatrix<f64>,
        op_a: Op,
        b: &DMatrix<f64>,
        op_b: Op,
    ) {
        let (r, k) = c.shape();
        let dst = faer::MatMut::from_column_major_slice_mut(c.as_mut_slice(), r, k);
        faer::linalg::matmul::matmul(
            dst,
            faer_accum(accumulate),
            faer_view(a, op_a),
            faer_view(b, op_b),
            alpha,
            faer::Par::Seq,
        );
    }

    fn gemm_lower(
        c: &mut DMatrix<f64>,
        accumulate: bool,
        alpha: f64,
        a: &DMatrix<f64>,
        op_a: Op,
        b: &DMatrix<f64>,
        op_b: Op,
    ) {
        use faer::linalg::matmul::triangular::{BlockStructure, matmul};
        let (r, k) = c.shape();
        let dst = faer::MatMut::from_column_major_slice_mut(c.as_mut_slice(), r, k);
        matmul(
            dst,
            BlockStructure::TriangularLower,
            faer_accum(accumulate),
            faer_view(a, op_a),
            BlockStructure::Rectangular,
            faer_view(b, op_b),
            BlockStructure::Rectangular,
            alpha,
            faer::Par::Seq,
        );
    }
}

/// Small vector kernels of the filter's `O(n²)` and `O(n m)` passes,
/// compiled for AVX2 / AVX-512 and picked at run time by `pulp` (safe
/// dispatch: the body is inlined into a function with the target features;
/// a closure alone would stay baseline SSE2). Results are the same as the
/// plain loops they replace, operation for operation.
pub(crate) mod simd {
    /// Whether every entry is finite: `x - x` is 0 for a finite `x` and
    /// NaN for an infinity or a NaN, and a NaN stays in a sum.
    pub(crate) fn all_finite(v: &[f64]) -> bool {
        pulp::Arch::new().dispatch(AllFinite(v))
    }

    struct AllFinite<'a>(&'a [f64]);

    /// `x - x`: 0 for finite `x`, NaN otherwise (the point of the
    /// expression, which clippy's `eq_op` takes for a typo).
    #[inline(always)]
    #[allow(clippy::eq_op)]
    fn zero_if_finite(x: f64) -> f64 {
        x - x
    }

    impl pulp::WithSimd for AllFinite<'_> {
        type Output = bool;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> bool {
            let mut acc = [0.0f64; 16];
            let mut chunks = self.0.chunks_exact(16);
            for c in &mut chunks {
                let c: &[f64; 16] = c.try_into().expect("chunk of 16");
                for k in 0..16 {
                    acc[k] += zero_if_finite(c[k]);
                }
            }
            for (a, x) in acc.iter_mut().zip(chunks.remainder()) {
                *a += zero_if_finite(*x);
            }
            acc.iter().all(|a| *a == 0.0)
        }
    }

    /// `y[i] -= a * x[i]` for all `i`.
    pub(crate) fn sub_scaled(y: &mut [f64], a: f64, x: &[f64]) {
        pulp::Arch::new().dispatch(SubScaled { y, a, x })
    }

    struct SubScaled<'a> {
        y: &'a mut [f64],
        a: f64,
        x: &'a [f64],
    }

    impl pulp::WithSimd for SubScaled<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let a = self.a;
            for (y, x) in self.y.iter_mut().zip(self.x) {
                *y -= a * x;
            }
        }
    }

    /// `y[i] /= d` for all `i`.
    pub(crate) fn div(y: &mut [f64], d: f64) {
        pulp::Arch::new().dispatch(Div { y, d })
    }

    struct Div<'a> {
        y: &'a mut [f64],
        d: f64,
    }

    impl pulp::WithSimd for Div<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let d = self.d;
            for y in self.y.iter_mut() {
                *y /= d;
            }
        }
    }

    /// `acc[b][t] = Σ_i h[t, i] u[i, b]` for a column-major `4 × n` `h` and
    /// `n × 4` `u`: the four columns side by side (one register each), one
    /// pass over both, each entry summed from 0 in ascending `i`.
    pub(crate) fn four_by_four(h: &[f64], u: &[f64]) -> [[f64; 4]; 4] {
        pulp::Arch::new().dispatch(FourByFour { h, u })
    }

    struct FourByFour<'a> {
        h: &'a [f64],
        u: &'a [f64],
    }

    impl pulp::WithSimd for FourByFour<'_> {
        type Output = [[f64; 4]; 4];
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> [[f64; 4]; 4] {
            let Self { h, u } = self;
            let n = h.len() / 4;
            let (u0, rest) = u.split_at(n);
            let (u1, rest) = rest.split_at(n);
            let (u2, u3) = rest.split_at(n);
            let mut acc = [[0.0f64; 4]; 4];
            for ((((hi, &a0), &a1), &a2), &a3) in h.as_chunks::<4>().0.iter().zip(u0).zip(u1).zip(u2).zip(u3) {
                for t in 0..4 {
                    acc[0][t] += hi[t] * a0;
                    acc[1][t] += hi[t] * a1;
                    acc[2][t] += hi[t] * a2;
                    acc[3][t] += hi[t] * a3;
                }
            }
            acc
        }
    }

    /// `h x` for a column-major `4 × n` `h` (`n >= 1`), summed as nalgebra's
    /// `gemv(1, h, x, 0)`: `h[:, 0] x₀`, then `+ h[:, j] x_j` in column
    /// order; the four rows side by side (one register).
    pub(crate) fn four_rows_times(h: &[f64], x: &[f64]) -> [f64; 4] {
        pulp::Arch::new().dispatch(FourRowsTimes { h, x })
    }

    struct FourRowsTimes<'a> {
        h: &'a [f64],
        x: &'a [f64],
    }

    impl pulp::WithSimd for FourRowsTimes<'_> {
        type Output = [f64; 4];
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> [f64; 4] {
            let Self { h, x } = self;
            let cols = h.as_chunks::<4>().0;
            let mut acc: [f64; 4] = std::array::from_fn(|t| cols[0][t] * x[0]);
            for (col, &xj) in cols[1..].iter().zip(&x[1..]) {
                for t in 0..4 {
                    acc[t] += col[t] * xj;
                }
            }
            acc
        }
    }

    /// `K ← U L⁻ᵀ L⁻¹` for the `M × M` Cholesky factor `l` (`l[c][j] =
    /// L[c, j]`, lower) and `u`, `k` column-major `n × M`: row `i` of `K` is
    /// row `i` of `U` through the forward substitution
    /// `y_c = (u_c - Σ_{j<c} L[c, j] y_j) / L[c, c]` and then the backward one
    /// `x_c = (y_c - Σ_{j>c} L[j, c] x_j) / L[c, c]`, each sum subtracted
    /// term by term in ascending `j` (the operations of
    /// `validate::cholesky_solve_in_place` on that row). The rows are
    /// independent, so they are done [`GAIN_ROWS`] at a time with all `M`
    /// columns in registers: one pass over `U` and `K` instead of one per
    /// term, with the same operations on every entry (the same to the bit
    /// as column by column).
    pub(crate) fn gain_rows<const M: usize>(u: &[f64], l: &[[f64; M]; M], k: &mut [f64]) {
        pulp::Arch::new().dispatch(GainRows { u, l, k })
    }

    /// Rows of [`gain_rows`] per block.
    const GAIN_ROWS: usize = 8;

    struct GainRows<'a, const M: usize> {
        u: &'a [f64],
        l: &'a [[f64; M]; M],
        k: &'a mut [f64],
    }

    impl<const M: usize> pulp::WithSimd for GainRows<'_, M> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let Self { u, l, k } = self;
            let n = u.len() / M;
            debug_assert_eq!(k.len(), n * M);
            let mut i0 = 0;
            while i0 + GAIN_ROWS <= n {
                gain_block::<M, GAIN_ROWS>(u, l, k, n, i0);
                i0 += GAIN_ROWS;
            }
            while i0 < n {
                gain_block::<M, 1>(u, l, k, n, i0);
                i0 += 1;
            }
        }
    }

    /// Rows `i0 .. i0 + R` of [`gain_rows`].
    #[inline(always)]
    fn gain_block<const M: usize, const R: usize>(u: &[f64], l: &[[f64; M]; M], k: &mut [f64], n: usize, i0: usize) {
        let mut v = [[0.0f64; R]; M];
        for (c, vc) in v.iter_mut().enumerate() {
            vc.copy_from_slice(&u[c * n + i0..c * n + i0 + R]);
        }
        for c in 0..M {
            for j in 0..c {
                let (a, vj) = (l[c][j], v[j]);
                for (y, x) in v[c].iter_mut().zip(vj) {
                    *y -= a * x;
                }
            }
            let d = l[c][c];
            for y in v[c].iter_mut() {
                *y /= d;
            }
        }
        for c in (0..M).rev() {
            for j in c + 1..M {
                let (a, vj) = (l[j][c], v[j]);
                for (y, x) in v[c].iter_mut().zip(vj) {
                    *y -= a * x;
                }
            }
            let d = l[c][c];
            for y in v[c].iter_mut() {
                *y /= d;
            }
        }
        for (c, vc) in v.iter().enumerate() {
            k[c * n + i0..c * n + i0 + R].copy_from_slice(vc);
        }
    }

    /// Copies the strict lower triangle of the column-major `n × n` `a` onto
    /// its upper triangle (a transpose, no arithmetic), in 8 × 8 tiles read
    /// and written along columns through a local buffer.
    pub(crate) fn mirror_lower(a: &mut [f64], n: usize) {
        const B: usize = 8;
        assert_eq!(a.len(), n * n, "square matrix");
        let mut buf = [[0.0f64; B]; B];
        for jb in (0..n).step_by(B) {
            let jw = B.min(n - jb);
            // diagonal tile: element by element
            for j in jb..jb + jw {
                for i in j + 1..jb + jw {
                    a[i * n + j] = a[j * n + i];
                }
            }
            for ib in (jb + B..n).step_by(B) {
                let iw = B.min(n - ib);
                if iw == B && jw == B {
                    // full tile, fixed sizes (unrolled, no bounds checks)
                    for (c, row) in buf.iter_mut().enumerate() {
                        let at = (jb + c) * n + ib;
                        let col: &[f64; B] = a[at..at + B].try_into().expect("tile column");
                        *row = *col;
                    }
                    for r in 0..B {
                        let at = (ib + r) * n + jb;
                        let dst: &mut [f64; B] = (&mut a[at..at + B]).try_into().expect("tile row");
                        for (d, row) in dst.iter_mut().zip(&buf) {
                            *d = row[r];
                        }
                    }
                    continue;
                }
                // lower tile rows ib.., columns jb..: buf[c][r] = a[ib + r, jb + c]
                for (c, row) in buf.iter_mut().enumerate().take(jw) {
                    let col = &a[(jb + c) * n + ib..(jb + c) * n + ib + iw];
                    row[..iw].copy_from_slice(col);
                }
                // upper tile rows jb.., columns ib..: a[jb + c, ib + r] = buf[c][r]
                for r in 0..iw {
                    let dst = &mut a[(ib + r) * n + jb..(ib + r) * n + jb + jw];
                    for (c, d) in dst.iter_mut().enumerate() {
                        *d = buf[c][r];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(r: usize, c: usize, seed: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |i, j| ((i * 7 + j * 3) as f64 * 0.37 + seed).sin())
    }

    fn reference(a: &DMatrix<f64>, op_a: Op, b: &DMatrix<f64>, op_b: Op) -> DMatrix<f64> {
        let a = if op_a == Op::T { a.transpose() } else { a.clone() };
        let b = if op_b == Op::T { b.transpose() } else { b.clone() };
        // Naive triple loop, independent of both libraries' kernels.
        DMatrix::from_fn(a.nrows(), b.ncols(), |i, j| {
            (0..a.ncols()).map(|k| a[(i, k)] * b[(k, j)]).sum()
        })
    }

    fn check<K: DenseKernels>() {
        // Sizes on both sides of nalgebra's small-matrix threshold.
        for &(m, k, n) in &[(3, 2, 4), (9, 7, 11), (40, 33, 4)] {
            for op_a in [Op::N, Op::T] {
                for op_b in [Op::N, Op::T] {
                    let a = match op_a {
                        Op::N => sample(m, k, 0.1),
                        Op::T => sample(k, m, 0.1),
                    };
                    let b = match op_b {
                        Op::N => sample(k, n, 0.7),
                        Op::T => sample(n, k, 0.7),
                    };
                    let want = reference(&a, op_a, &b, op_b) * 1.5;
                    let mut c = DMatrix::from_element(m, n, f64::NAN);
                    K::gemm(&mut c, false, 1.5, &a, op_a, &b, op_b);
                    let tol = 1e-14 * want.amax() * k as f64;
                    assert!((&c - &want).amax() <= tol, "{} {op_a:?}{op_b:?}", K::NAME);
                    let mut acc = DMatrix::from_element(m, n, 2.0);
                    K::gemm(&mut acc, true, 1.5, &a, op_a, &b, op_b);
                    let want_acc = want.add_scalar(2.0);
                    assert!((&acc - &want_acc).amax() <= tol + 4.0 * f64::EPSILON);
                }
            }
        }
        // Lower-triangular product: only the lower half is promised.
        let a = sample(12, 5, 0.3);
        let b = sample(12, 5, 0.9);
        let want = reference(&a, Op::N, &b, Op::T);
        let mut c = DMatrix::zeros(12, 12);
        K::gemm_lower(&mut c, false, 1.0, &a, Op::N, &b, Op::T);
        for j in 0..12 {
            for i in j..12 {
                assert!((c[(i, j)] - want[(i, j)]).abs() <= 1e-14 * 5.0);
            }
        }
    }

    #[test]
    fn mirror_lower_is_the_transpose_of_the_lower_triangle() {
        for n in [1usize, 7, 8, 9, 17, 74] {
            let a = sample(n, n, 0.3);
            let mut m = a.clone();
            super::simd::mirror_lower(m.as_mut_slice(), n);
            for j in 0..n {
                for i in 0..n {
                    assert_eq!(
                        m[(i, j)],
                        if i >= j { a[(i, j)] } else { a[(j, i)] },
                        "n {n} ({i}, {j})"
                    );
                }
            }
        }
    }

    #[test]
    fn gain_rows_are_the_row_by_row_cholesky_solves_to_the_bit() {
        // S = A Aᵀ + I (4 × 4, positive definite), U with n rows on both
        // sides of the 8-row blocks
        let a = sample(4, 4, 0.7);
        let s = &a * a.transpose() + DMatrix::identity(4, 4);
        let mut l = DMatrix::zeros(4, 4);
        crate::validate::cholesky(&s, &mut l).expect("positive definite");
        let l4: [[f64; 4]; 4] = std::array::from_fn(|c| std::array::from_fn(|j| l[(c, j)]));
        for n in [1usize, 7, 8, 9, 17, 74] {
            let u = sample(n, 4, 0.2) * 1e3;
            let mut k = DMatrix::from_element(n, 4, f64::NAN);
            super::simd::gain_rows(u.as_slice(), &l4, k.as_mut_slice());
            for i in 0..n {
                let mut row: Vec<f64> = u.row(i).iter().copied().collect();
                crate::validate::cholesky_solve_in_place(&l, &mut row);
                for (c, want) in row.iter().enumerate() {
                    assert_eq!(k[(i, c)].to_bits(), want.to_bits(), "n {n} ({i}, {c})");
                }
            }
        }
    }

    #[test]
    fn nalgebra_kernels_match_naive_products() {
        check::<Nalgebra>();
    }

    #[test]
    fn faer_kernels_match_naive_products() {
        check::<Faer>();
    }
}
