//! The truth sub-step in block-diagonal (modal) coordinates,
//! [`crate::LinearMethod::Modal`]:
//!
//! ```text
//! η = T z,   T⁻¹ A T = Λ = blockdiag(Λ_b)          (crate::block_diagonalize)
//! z_b,k+1 = Φ_b z_b,k + Γ₀,b u₀ + Γ₁,b c₁ + Γ₂,b c₂ + Γ₃,b c₃
//! [Φ_b, Γ_j,b] = discretize_polynomial(Λ_b, (T⁻¹B)_b, h, 3)   (exact ZOH + cubic Hermite, per block)
//! probes (contact node y, x, ẏ, ẋ; monitor y, x) = rows of T · z     (O(n), not T z)
//! ```
//!
//! Per decoupled component (bending plane) the 1×1 and 2×2 blocks come
//! first and are stepped by one "diagonal-ish" kernel (three diagonals plus
//! the input columns), then each dense block by one fused padded product
//! [Φ_b | Γ_b] (`kernel.rs`). The work per sub-step is Σ b² + n m instead of
//! the Blocked method's Σ (n/2)² + n m. The result differs from the Blocked
//! method by rounding only, amplified by cond(T) (`tests/linear_methods.rs`).

use std::ops::Range;

use nalgebra::{DMatrix, DVector};

use crate::ModelError;
use crate::discretize::discretize_polynomial;
use crate::kernel::{PaddedMatrix, dot, mul_vec2_inline, tri_add_inline};

/// Modal stepper. Internal coordinates z: component by component, in each
/// the small (1×1, 2×2) blocks first, then the dense blocks.
#[derive(Debug, Clone)]
pub(crate) struct ModalLinear {
    /// physical = T z.
    t: DMatrix<f64>,
    t_inv: DMatrix<f64>,
    comps: Vec<Comp>,
    /// For each physical coordinate: its component's z range and the row of
    /// T over it (the other entries of the row are exact zeros).
    rows: Vec<(Range<usize>, Vec<f64>)>,
    n_blocks: usize,
    max_block: usize,
    condition: f64,
    arch: pulp::Arch,
}

#[derive(Debug, Clone)]
struct Comp {
    range: Range<usize>,
    /// Number of leading coordinates in 1×1 and 2×2 blocks.
    small: usize,
    /// Diagonal, sub- and super-diagonal of the small blocks' Φ.
    d: Vec<f64>,
    l: Vec<f64>,
    u: Vec<f64>,
    /// [Γ₀ | Γ_hi] rows of the small blocks, the component's input columns.
    g_small: PaddedMatrix,
    dense: Vec<Dense>,
    /// Columns of u₀ and of c_hi that are not zero on the component.
    u0_cols: Vec<usize>,
    hi_cols: Vec<usize>,
}

/// (rows, Φ_b, Γ₀,b, Γ_hi,b) of one block.
type BlockParts = (Range<usize>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

#[derive(Debug, Clone)]
struct Dense {
    start: usize,
    len: usize,
    /// [Φ_b | Γ₀,b | Γ_hi,b] over the component's input columns, padded.
    fused: PaddedMatrix,
}

/// Work space of [`ModalLinear::step`].
#[derive(Debug, Clone)]
pub(crate) struct ModalScratch {
    next: DVector<f64>,
    w_in: Vec<f64>,
}

impl ModalLinear {
    /// Block-diagonalises `a` and discretises each block at step `h` with
    /// the cubic input on `unbalance_cols`.
    pub(crate) fn new(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        h: f64,
        unbalance_cols: &[usize],
    ) -> Result<Self, ModelError> {
        let n = a.nrows();
        let bd = crate::block_diagonalize(a)?;
        let sizes: Vec<usize> = crate::linear::coupled_blocks(a).iter().map(|c| c.len()).collect();
        // blocks of each component; small ones first
        let mut order = Vec::with_capacity(n);
        let mut comp_blocks: Vec<Vec<Range<usize>>> = Vec::new();
        let mut start = 0;
        let mut bi = 0;
        for &size in &sizes {
            let end = start + size;
            let mut mine = Vec::new();
            while bi < bd.blocks.len() && bd.blocks[bi].end <= end {
                mine.push(bd.blocks[bi].clone());
                bi += 1;
            }
            if mine.iter().map(|r| r.len()).sum::<usize>() != size {
                return Err(ModelError::Numerical(
                    "modal step: blocks do not match the decoupled components".into(),
                ));
            }
            mine.sort_by_key(|r| (r.len() > 2, r.start));
            comp_blocks.push(mine);
            start = end;
        }
        let mut new_ranges: Vec<Vec<Range<usize>>> = Vec::new();
        for blocks in &comp_blocks {
            let mut rs = Vec::new();
            for r in blocks {
                rs.push(order.len()..order.len() + r.len());
                order.extend(r.clone());
            }
            new_ranges.push(rs);
        }
        let t = DMatrix::from_fn(n, n, |i, j| bd.t[(i, order[j])]);
        let t_inv = DMatrix::from_fn(n, n, |i, j| bd.t_inv[(order[i], j)]);
        let lambda = DMatrix::from_fn(n, n, |i, j| bd.lambda[(order[i], order[j])]);
        let tb = &t_inv * b;
        let m_u = unbalance_cols.len();
        let mut comps = Vec::new();
        let mut cstart = 0;
        for (ci, ranges) in new_ranges.iter().enumerate() {
            let range = cstart..cstart + sizes[ci];
            cstart = range.end;
            // per block: Φ_b, [Γ₀,b | Γ_hi,b] (all input columns)
            let mut parts = Vec::new();
            for r in ranges {
                let lb = lambda.view((r.start, r.start), (r.len(), r.len())).into_owned();
                let bb = tb.rows(r.start, r.len()).into_owned();
                let (phi, gammas) = discretize_polynomial(&lb, &bb, h, 3)?;
                let mut hi = DMatrix::zeros(r.len(), 3 * m_u);
                for (j, g) in gammas[1..].iter().enumerate() {
                    for (k, &c) in unbalance_cols.iter().enumerate() {
                        hi.set_column(j * m_u + k, &g.column(c));
                    }
                }
                parts.push((r.clone(), phi, gammas[0].clone(), hi));
            }
            let nonzero = |pick: &dyn Fn(&BlockParts) -> &DMatrix<f64>| {
                let cols = pick(&parts[0]).ncols();
                (0..cols)
                    .filter(|&j| parts.iter().any(|p| pick(p).column(j).iter().any(|v| *v != 0.0)))
                    .collect::<Vec<usize>>()
            };
            let u0_cols = nonzero(&|p| &p.2);
            let hi_cols = nonzero(&|p| &p.3);
            let input_columns = |g0: &DMatrix<f64>, hi: &DMatrix<f64>| -> Vec<Vec<f64>> {
                let mut cols: Vec<Vec<f64>> = u0_cols
                    .iter()
                    .map(|&j| g0.column(j).iter().copied().collect())
                    .collect();
                cols.extend(
                    hi_cols
                        .iter()
                        .map(|&j| hi.column(j).iter().copied().collect::<Vec<f64>>()),
                );
                cols
            };
            let small: usize = ranges.iter().filter(|r| r.len() <= 2).map(|r| r.len()).sum();
            let (mut d, mut l, mut u) = (vec![0.0; small], vec![0.0; small], vec![0.0; small]);
            let n_in = u0_cols.len() + hi_cols.len();
            let mut g_cols = vec![vec![0.0; small]; n_in];
            let mut dense = Vec::new();
            for (r, phi, g0, hi) in &parts {
                let off = r.start - range.start;
                let cols = input_columns(g0, hi);
                if r.len() <= 2 {
                    for i in 0..r.len() {
                        d[off + i] = phi[(i, i)];
                        for (gc, c) in g_cols.iter_mut().zip(&cols) {
                            gc[off + i] = c[i];
                        }
                    }
                    if r.len() == 2 {
                        u[off] = phi[(0, 1)];
                        l[off + 1] = phi[(1, 0)];
                    }
                } else {
                    let mut all: Vec<Vec<f64>> = phi.column_iter().map(|c| c.iter().copied().collect()).collect();
                    all.extend(cols);
                    dense.push(Dense {
                        start: r.start,
                        len: r.len(),
                        fused: PaddedMatrix::from_columns(r.len(), &all),
                    });
                }
            }
            comps.push(Comp {
                range,
                small,
                d,
                l,
                u,
                g_small: PaddedMatrix::from_columns(small, &g_cols),
                dense,
                u0_cols,
                hi_cols,
            });
        }
        let rows = (0..n)
            .map(|i| {
                let c = comps
                    .iter()
                    .find(|c| (0..n).all(|j| c.range.contains(&j) || t[(i, j)] == 0.0))
                    .map(|c| c.range.clone())
                    .unwrap_or(0..n);
                let v = c.clone().map(|j| t[(i, j)]).collect();
                (c, v)
            })
            .collect();
        Ok(Self {
            t,
            t_inv,
            comps,
            rows,
            n_blocks: bd.blocks.len(),
            max_block: bd.max_block(),
            condition: bd.condition,
            arch: pulp::Arch::new(),
        })
    }

    pub(crate) fn scratch(&self) -> ModalScratch {
        let n = self.t.nrows();
        let n_in = self
            .comps
            .iter()
            .map(|c| c.u0_cols.len() + c.hi_cols.len())
            .max()
            .unwrap_or(0);
        ModalScratch {
            next: DVector::zeros(n),
            w_in: vec![0.0; n_in],
        }
    }

    pub(crate) fn n_blocks(&self) -> usize {
        self.n_blocks
    }

    pub(crate) fn max_block(&self) -> usize {
        self.max_block
    }

    pub(crate) fn condition(&self) -> f64 {
        self.condition
    }

    /// z = T⁻¹ η.
    pub(crate) fn to_internal(&self, eta: &DVector<f64>) -> DVector<f64> {
        &self.t_inv * eta
    }

    /// η = T z into `out` (no allocation), component by component.
    pub(crate) fn to_physical_into(&self, z: &DVector<f64>, out: &mut DVector<f64>) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.coordinate(i, z);
        }
    }

    /// Physical coordinate i of T z (one dot product over its component).
    pub(crate) fn coordinate(&self, i: usize, z: &DVector<f64>) -> f64 {
        let (r, row) = &self.rows[i];
        dot(self.arch, row, &z.as_slice()[r.clone()])
    }

    /// z ← Φ z + Γ₀ u0 + Γ_hi c_hi, block by block, then the physical
    /// coordinates `probe_coords` of the new state into `probe_vals`; one
    /// `pulp` dispatch for the whole sub-step.
    pub(crate) fn step(
        &self,
        q: &mut DVector<f64>,
        s: &mut ModalScratch,
        u0: &[f64],
        c_hi: &[f64],
        probe_coords: &[usize],
        probe_vals: &mut [f64],
    ) {
        let ModalScratch { next, w_in } = s;
        self.arch.dispatch(StepOp {
            me: self,
            z: q.as_slice(),
            next: next.as_mut_slice(),
            w_in,
            u0,
            c_hi,
        });
        std::mem::swap(q, next);
        for (v, &i) in probe_vals.iter_mut().zip(probe_coords) {
            *v = self.coordinate(i, q);
        }
    }
}

/// The block products of one sub-step as one `pulp` operation.
struct StepOp<'a> {
    me: &'a ModalLinear,
    z: &'a [f64],
    next: &'a mut [f64],
    w_in: &'a mut [f64],
    u0: &'a [f64],
    c_hi: &'a [f64],
}

impl pulp::WithSimd for StepOp<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            me,
            z,
            next,
            w_in,
            u0,
            c_hi,
        } = self;
        for c in &me.comps {
            let n_in = c.u0_cols.len() + c.hi_cols.len();
            for (slot, &j) in w_in.iter_mut().zip(&c.u0_cols) {
                *slot = u0[j];
            }
            for (slot, &j) in w_in[c.u0_cols.len()..].iter_mut().zip(&c.hi_cols) {
                *slot = c_hi[j];
            }
            let w_in = &w_in[..n_in];
            if c.small > 0 {
                let r = c.range.start..c.range.start + c.small;
                let y = &mut next[r.clone()];
                if n_in > 0 {
                    mul_vec2_inline(&c.g_small, w_in, &[], y);
                } else {
                    y.fill(0.0);
                }
                tri_add_inline(&c.d, &c.l, &c.u, &z[r], y);
            }
            for b in &c.dense {
                let r = b.start..b.start + b.len;
                mul_vec2_inline(&b.fused, &z[r.clone()], w_in, &mut next[r]);
            }
        }
    }
}
