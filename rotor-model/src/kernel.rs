//! The truth sub-step's matrix–vector product, vectorised.
//!
//! ```text
//! y = M w,   M = [Φ_b | Γ₀,b (non-zero columns) | Γ_hi,b (non-zero columns)],   w = [q_b; u₀; c_hi]
//! y_i = (((m_i0 w_0) + m_i1 w_1) + m_i2 w_2) + …      (left to right, one rounding per product and per sum)
//! ```
//!
//! The sum runs over the columns in the same order, with the same separate
//! multiply and add (no fused multiply–add: Rust does not contract), as the
//! chain of nalgebra `gemv` calls it replaces (Φ, then Γ₀, then Γ_hi, one
//! column after the other), so the result is the same bit for bit. The
//! only difference: columns of Γ that are exactly zero on the block are
//! skipped, which adds ±0 and cannot change a sum except turn a partial sum
//! of −0 into +0 (`linear.rs`'s test checks the identity over a run into
//! contact).
//!
//! Speed comes from the layout and the instruction set, not from doing
//! less: M is column-major with its rows padded to a multiple of 8, a group
//! of up to 48 rows is accumulated in registers across all columns (so y
//! is written once), and the loop is compiled for AVX2 / AVX-512 and picked
//! at run time by `pulp` (safe dispatch; the crate forbids `unsafe`).

/// Rows per register chunk (one AVX-512 register, two AVX2 registers).
const LANES: usize = 8;
/// Chunks accumulated together: 6 × 8 rows = 48 accumulators, within the
/// 16 (AVX2) or 32 (AVX-512) vector registers.
const MAX_GROUP: usize = 6;

/// A column-major matrix with rows padded to a multiple of [`LANES`].
#[derive(Debug, Clone)]
pub(crate) struct PaddedMatrix {
    rows: usize,
    ld: usize,
    cols: usize,
    data: Vec<f64>,
}

impl PaddedMatrix {
    /// From column vectors of length `rows` each.
    pub(crate) fn from_columns(rows: usize, columns: &[Vec<f64>]) -> Self {
        let ld = rows.div_ceil(LANES) * LANES;
        let mut data = vec![0.0; ld * columns.len()];
        for (j, c) in columns.iter().enumerate() {
            assert_eq!(c.len(), rows, "column length");
            data[j * ld..j * ld + rows].copy_from_slice(c);
        }
        Self {
            rows,
            ld,
            cols: columns.len(),
            data,
        }
    }

    /// Number of columns.
    pub(crate) fn cols(&self) -> usize {
        self.cols
    }

    /// `y[..rows] ← M w` (see the module docs). `y` must hold `ld` values
    /// (the padding rows get zeros): every chunk of 8 rows is stored whole,
    /// the layout the plane-blocked step uses.
    pub(crate) fn mul_vec(&self, arch: pulp::Arch, w: &[f64], y: &mut [f64]) {
        assert_eq!(w.len(), self.cols, "w length");
        assert!(y.len() >= self.ld, "y length");
        if self.cols == 0 {
            y[..self.rows].fill(0.0);
            return;
        }
        arch.dispatch(MulVecPadded { m: self, w, y });
    }
}

/// The product as a `pulp` operation: `with_simd` is monomorphised for each
/// instruction set and inlined into a function compiled for it, so the
/// plain loops below are vectorised with AVX2 or AVX-512. (A closure is not
/// enough: its body stays a separate function compiled for the baseline.)
struct MulVecPadded<'a> {
    m: &'a PaddedMatrix,
    w: &'a [f64],
    y: &'a mut [f64],
}

impl pulp::WithSimd for MulVecPadded<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self { m, w, y } = self;
        let chunks = m.ld / LANES;
        let mut c0 = 0;
        while c0 < chunks {
            let g = (chunks - c0).min(MAX_GROUP);
            match g {
                1 => group_padded::<1>(m, c0, w, y),
                2 => group_padded::<2>(m, c0, w, y),
                3 => group_padded::<3>(m, c0, w, y),
                4 => group_padded::<4>(m, c0, w, y),
                5 => group_padded::<5>(m, c0, w, y),
                _ => group_padded::<MAX_GROUP>(m, c0, w, y),
            }
            c0 += g;
        }
    }
}

/// Rows `8 c0 .. 8 (c0 + G)` of `M w`, accumulated in registers, stored
/// whole (padding rows included).
#[inline(always)]
fn group_padded<const G: usize>(m: &PaddedMatrix, c0: usize, w: &[f64], y: &mut [f64]) {
    let r0 = c0 * LANES;
    let span = G * LANES;
    let mut acc = [[0.0f64; LANES]; G];
    let first = &m.data[r0..r0 + span];
    let w0 = w[0];
    for (c, a) in acc.iter_mut().enumerate() {
        for (k, v) in a.iter_mut().enumerate() {
            *v = first[c * LANES + k] * w0;
        }
    }
    for (j, &wj) in w.iter().enumerate().skip(1) {
        let col = &m.data[j * m.ld + r0..j * m.ld + r0 + span];
        for (c, a) in acc.iter_mut().enumerate() {
            for (k, v) in a.iter_mut().enumerate() {
                *v += col[c * LANES + k] * wj;
            }
        }
    }
    for (c, a) in acc.iter().enumerate() {
        y[r0 + c * LANES..r0 + (c + 1) * LANES].copy_from_slice(a);
    }
}

/// `Σ a_i b_i` in a fixed order, vectorised: lane k of 8 accumulators sums
/// the entries i ≡ k (mod 8) of the first 8⌊len/8⌋ left to right, each
/// product added with one fused multiply–add (`f64::mul_add`: one rounding,
/// the `vfmadd` instruction on AVX2 and AVX-512, a correctly rounded
/// software fma on a machine without one, so the same bits everywhere);
/// the lanes are added as a fixed tree ((s0+s4)+(s2+s6))+((s1+s5)+(s3+s7)),
/// then the tail left to right (separate multiply and add). The order
/// depends only on the length, never on the instruction set. (The modal
/// step's probes; [`PaddedMatrix::mul_vec`] keeps the separate multiply and
/// add, see the module docs.)
pub(crate) fn dot(arch: pulp::Arch, a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "dot lengths");
    arch.dispatch(Dot { a, b })
}

struct Dot<'a> {
    a: &'a [f64],
    b: &'a [f64],
}

impl pulp::WithSimd for Dot<'_> {
    type Output = f64;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> f64 {
        let Self { a, b } = self;
        dot_inline(a, b)
    }
}

/// The body of [`dot`] for callers inside a `pulp` dispatch: lengths of
/// 8 to 64 (whole chunks) with the chunk count a compile-time constant
/// (unrolled: the modal step's probes are rows of 48), any other length
/// with run-time loops; the same operations in the same order.
#[inline(always)]
pub(crate) fn dot_inline(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "dot lengths");
    match a.len() {
        8 => dot_chunks::<1>(a, b),
        16 => dot_chunks::<2>(a, b),
        24 => dot_chunks::<3>(a, b),
        32 => dot_chunks::<4>(a, b),
        40 => dot_chunks::<5>(a, b),
        48 => dot_chunks::<6>(a, b),
        56 => dot_chunks::<7>(a, b),
        64 => dot_chunks::<8>(a, b),
        _ => dot_any(a, b),
    }
}

/// [`dot_inline`] for a length of 8 C.
#[inline(always)]
fn dot_chunks<const C: usize>(a: &[f64], b: &[f64]) -> f64 {
    let a: &[[f64; LANES]; C] = a.as_chunks::<LANES>().0.try_into().expect("C chunks");
    let b: &[[f64; LANES]; C] = b.as_chunks::<LANES>().0.try_into().expect("C chunks");
    let mut acc = [0.0f64; LANES];
    for (x, y) in a.iter().zip(b) {
        for k in 0..LANES {
            acc[k] = x[k].mul_add(y[k], acc[k]);
        }
    }
    // as in `dot_any`: without the `black_box` the 8 lanes became four
    // 2-lane registers (twice the loads and multiply–adds; the same bits)
    let acc = std::hint::black_box(acc);
    let h = [acc[0] + acc[4], acc[1] + acc[5], acc[2] + acc[6], acc[3] + acc[7]];
    let q = [h[0] + h[2], h[1] + h[3]];
    q[0] + q[1]
}

/// [`dot_inline`] for any length.
#[inline(always)]
fn dot_any(a: &[f64], b: &[f64]) -> f64 {
    {
        let full = a.len() / LANES * LANES;
        let mut acc = [0.0f64; LANES];
        // fixed-size chunks, so that the 8 lanes are one register (a
        // `chunks_exact` zip was compiled to four 2-lane registers)
        let (ca, cb) = (a[..full].as_chunks::<LANES>().0, b[..full].as_chunks::<LANES>().0);
        for (x, y) in ca.iter().zip(cb) {
            for k in 0..LANES {
                acc[k] = x[k].mul_add(y[k], acc[k]);
            }
        }
        // ((s0+s4)+(s2+s6))+((s1+s5)+(s3+s7)) as halvings of the register.
        // `black_box` keeps the vectoriser from planning the loop around this
        // tree (it then split the 8 lanes into four 2-lane registers, perf
        // annotate); it costs one store and reload of the 8 sums
        let acc = std::hint::black_box(acc);
        let h = [acc[0] + acc[4], acc[1] + acc[5], acc[2] + acc[6], acc[3] + acc[7]];
        let q = [h[0] + h[2], h[1] + h[3]];
        let mut s = q[0] + q[1];
        for (x, y) in a[full..].iter().zip(&b[full..]) {
            s += x * y;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorised dot product sums in the documented order.
    #[test]
    fn dot_in_the_documented_order() {
        for len in [0usize, 1, 8, 16, 24, 31, 32, 33, 40, 48, 56, 64, 72, 100] {
            let a: Vec<f64> = (0..len).map(|i| (i as f64 * 0.37).sin() * 1e3).collect();
            let b: Vec<f64> = (0..len).map(|i| (i as f64 * 1.91).cos()).collect();
            let full = len / 8 * 8;
            let mut acc = [0.0f64; 8];
            for i in 0..full {
                acc[i % 8] = a[i].mul_add(b[i], acc[i % 8]);
            }
            let mut want = ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]));
            for i in full..len {
                want += a[i] * b[i];
            }
            assert_eq!(dot(pulp::Arch::new(), &a, &b).to_bits(), want.to_bits(), "len {len}");
        }
    }

    /// Bit-for-bit equal to the left-to-right sum, for every group size.
    #[test]
    fn equals_left_to_right_sum_bit_for_bit() {
        for rows in [1usize, 7, 8, 9, 36, 47, 48, 49, 100] {
            let cols: Vec<Vec<f64>> = (0..13)
                .map(|j| {
                    (0..rows)
                        .map(|i| ((i * 31 + j * 17) as f64 * 0.713).sin() * 1e3)
                        .collect()
                })
                .collect();
            let w: Vec<f64> = (0..13).map(|j| (j as f64 * 1.37).cos() * 1e-2).collect();
            let m = PaddedMatrix::from_columns(rows, &cols);
            let mut y = vec![f64::NAN; m.ld];
            m.mul_vec(pulp::Arch::new(), &w, &mut y);
            for i in 0..rows {
                let mut s = cols[0][i] * w[0];
                for j in 1..13 {
                    s += cols[j][i] * w[j];
                }
                assert_eq!(y[i].to_bits(), s.to_bits(), "rows {rows}, row {i}");
            }
        }
    }
}
