//! The truth sub-step in block-diagonal (modal) coordinates,
//! [`crate::LinearMethod::Modal`]:
//!
//! ```text
//! η = T z,   T⁻¹ A T = Λ = blockdiag(Λ_b)          (crate::block_diagonalize)
//! z_b,k+1 = Φ_b z_b,k + Γ₀,b u₀ + Γ₁,b c₁ + Γ₂,b c₂ + Γ₃,b c₃
//! [Φ_b, Γ_j,b] = discretize_polynomial(Λ_b, (T⁻¹B)_b, h, 3)   (exact ZOH + cubic Hermite, per block)
//! probes (physical coordinates the caller asks for) = rows of T · z     (O(n), not T z)
//! ```
//!
//! Layout. Per decoupled component (bending plane) the 1×1 and 2×2 blocks
//! come first, then the dense blocks. Internally every segment (the small
//! blocks of a component, each dense block) starts on its own multiple of 8
//! slots and is padded with zeros to a multiple of 8, with 8 guard zeros
//! before the first and after the last segment, so that every product of
//! the step runs over whole 8-row chunks (no scalar tails, every store a
//! whole chunk). Snapshots hold the n coordinates without the padding
//! ([`ModalLinear::pack`], [`ModalLinear::unpack`]).
//!
//! The rows of a segment are cut into groups of up to `MAX_GROUP` (6) chunks
//! of 8 rows; each group stores its columns contiguously (one
//! `[[f64; 8]; G]` per column).
//!
//! The step, per 8-row chunk, accumulated in registers and stored once
//! (one `pulp` dispatch for the whole sub-step, or for a whole run of
//! sub-steps through [`ModalLinear::step_dispatched`]; `kernel.rs` style: plain
//! loops, the same order of operations on every instruction set). Every
//! term after the first is one fused multiply–add, fma(a, b, acc) = a b +
//! acc rounded once (`f64::mul_add`):
//!
//! ```text
//! small blocks: y_i = fma(g_i1, w_1, fma(g_i0, w_0, fma(u_i, z_(i+1), fma(l_i, z_(i−1), d_i z_i)))) …
//! dense block:  y_i = fma(g_i0, w_0, fma(φ_i,b−1, z_b−1, … fma(φ_i1, z_1, φ_i0 z_0))) …
//! ```
//!
//! Why fused, and why the same bits on every machine: AVX2 (x86-64-v3) and
//! AVX-512 both have the FMA instructions, and `pulp` dispatches to one of
//! them; `mul_add` is a correctly rounded fma by definition, so a machine
//! without FMA (pre-2013 x86, where `pulp` runs the scalar path) computes
//! the same bits through the software fma, only slower. A multiply–add is
//! one instruction instead of two. Against the separate multiply and add of
//! the kernel before (each term rounded twice) the trajectory differs at
//! rounding level; the measured difference is in `rotor-model/README.md`
//! and `tests/linear_methods.rs` (Modal against Blocked, whose kernel keeps
//! the separate multiply and add).
//!
//! The kernels are compiled with their column counts as constants (the
//! number of inputs NI ≤ 8 per component, once per sub-step; the Tri groups
//! of 1..6 chunks; dense blocks of up to 16 coordinates): the column loops
//! are unrolled, without loop counters or bounds checks per column. Any
//! other shape runs the same operations in the same order through `group`,
//! with run-time counts (`run_time_and_fixed_kernels_agree_bit_for_bit`).
//!
//! w are the component's inputs whose columns are not zero on it: u₀
//! (gravity, unbalance, external force), the Hermite coefficients c_hi,
//! then the contact forces last. While every contact force of the component
//! is exactly zero (out of contact, most of a run) the contact columns are
//! left out: their terms are ±0, which cannot change a sum other than the
//! sign of an exact zero, and the choice depends only on the state, so a
//! run is still reproducible bit for bit.
//!
//! The work per sub-step is Σ b² + n m instead of the Blocked method's
//! Σ (n/2)² + n m. The result differs from the Blocked method by rounding
//! only, amplified by cond(T) (`tests/linear_methods.rs`).

use std::ops::Range;

use nalgebra::{DMatrix, DVector};

use crate::ModelError;
use crate::discretize::discretize_polynomial;
use crate::kernel::{dot, dot_inline};

/// Rows per chunk (one AVX-512 register, two AVX2 registers).
const LANES: usize = 8;
/// Chunks accumulated together (48 accumulators).
const MAX_GROUP: usize = 6;

fn pad(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// Modal stepper. See the module docs for the layout of the internal
/// (padded) coordinates.
#[derive(Debug, Clone)]
pub(crate) struct ModalLinear {
    /// Number of states n.
    n: usize,
    /// Length of the padded internal vector.
    n_pad: usize,
    /// For each of the n packed coordinates, its slot in the padded vector.
    slots: Vec<usize>,
    /// t_inv rows in packed order: z = T⁻¹ η.
    t_inv: DMatrix<f64>,
    comps: Vec<Comp>,
    /// For each physical coordinate: the padded slot range of its component
    /// and the row of T over it (zeros at the padding; the other entries of
    /// the row are exact zeros).
    rows: Vec<(Range<usize>, Vec<f64>)>,
    n_blocks: usize,
    max_block: usize,
    condition: f64,
    arch: pulp::Arch,
}

#[derive(Debug, Clone)]
struct Comp {
    /// The component's rows, group by group (the small blocks first, then
    /// each dense block).
    groups: Vec<Group>,
    /// Columns of u₀ (not contact) and of c_hi that are not zero on the
    /// component, then its contact columns of u₀.
    u0_cols: Vec<usize>,
    hi_cols: Vec<usize>,
    contact_cols: Vec<usize>,
    /// The same columns as indices into the step's `inputs` = [u₀; c_hi]
    /// (u0_cols, then n_u0 + hi_cols, then contact_cols).
    gather: Vec<usize>,
}

impl Comp {
    fn n_in(&self) -> usize {
        self.u0_cols.len() + self.hi_cols.len() + self.contact_cols.len()
    }
}

/// Up to [`MAX_GROUP`] chunks of 8 rows of one segment, accumulated in
/// registers together, with their columns stored contiguously: column j
/// is `data[j G .. (j + 1) G]`, G = `chunks` (so the step reads every
/// column as one `[[f64; 8]; G]`, without index arithmetic or bounds
/// checks per column).
#[derive(Debug, Clone)]
struct Group {
    /// Number of chunks G (1..=MAX_GROUP).
    chunks: usize,
    /// First padded slot of the rows.
    slot: usize,
    kind: Kind,
    /// The fixed-size kernel of this shape ([`kernel_of`]), chosen once at
    /// the set-up (one jump per group in the step); 0 for the run-time
    /// kernel [`group`].
    kernel: u8,
    /// Tri: the diagonal, sub- and super-diagonal, then the component's
    /// input columns; Dense: the columns of Φ_b, then the input columns.
    data: Vec<Chunk>,
}

/// Eight rows of one column of a group, on a 64-byte boundary: one
/// AVX-512 load (two AVX2 loads) that never straddles two cache lines.
/// With a plain `Vec<[f64; 8]>` (16-byte aligned) where the columns fell
/// was the allocator's choice, different from one build of the integrator
/// to the next. The same arithmetic in the same order, so the same bits
/// (the digest of `truth_profile modal 5.0` stays fa3f51d862de384e).
/// Measured (session 18; processes of each build alternated, 8 runs of
/// the 5 s run-up each): 10 processes each, median 58.0 → 54.8 ms,
/// fastest 51.7 → 48.9 ms; again with this code's loops, 6 each, median
/// 54.0 → 53.0 ms, fastest 51.1 → 47.7 ms. The machine's own swings
/// (51–74 ms within one process, same alignment) are larger than the gain.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Chunk([f64; LANES]);

#[derive(Debug, Clone, Copy)]
enum Kind {
    /// Rows of the 1×1 and 2×2 blocks: y_i = (d_i z_i + l_i z_(i−1)) + u_i z_(i+1) + …
    Tri,
    /// Rows of the dense block on the padded slots `z_start .. z_start + z_len`.
    Dense { z_start: usize, z_len: usize },
}

/// The groups of a segment of `rows` padded rows starting at `slot`, from
/// its columns (each `rows` long).
fn groups_of(slot: usize, rows: usize, kind: Kind, cols: &[&[f64]]) -> Vec<Group> {
    let chunks = rows / LANES;
    let mut out = Vec::new();
    let mut c0 = 0;
    while c0 < chunks {
        let g = (chunks - c0).min(MAX_GROUP);
        let mut data = Vec::with_capacity(g * cols.len());
        for col in cols {
            for ci in c0..c0 + g {
                let mut chunk = [0.0; LANES];
                chunk.copy_from_slice(&col[ci * LANES..(ci + 1) * LANES]);
                data.push(Chunk(chunk));
            }
        }
        out.push(Group {
            chunks: g,
            slot: slot + c0 * LANES,
            kind,
            kernel: kernel_of(g, kind),
            data,
        });
        c0 += g;
    }
    out
}

/// The code of the fixed-size kernel for a group of `chunks` chunks:
/// Tri groups of 1..=6 chunks are 1..=6; dense blocks of b ≤ 8 coordinates
/// (one chunk) are 6 + b; of 9 ≤ b ≤ 16 (two chunks), 14 + (b − 8); any
/// other shape 0 (the run-time kernel). `comp_fixed` decodes it.
fn kernel_of(chunks: usize, kind: Kind) -> u8 {
    let code = match kind {
        Kind::Tri if (1..=MAX_GROUP).contains(&chunks) => chunks,
        Kind::Dense { z_len, .. } if chunks == 1 && (1..=8).contains(&z_len) => 6 + z_len,
        Kind::Dense { z_len, .. } if chunks == 2 && (9..=16).contains(&z_len) => 6 + z_len,
        _ => 0,
    };
    u8::try_from(code).expect("kernel codes fit in u8")
}

/// A dense block during the set-up.
struct Dense {
    /// First padded slot, number of coordinates, padded length.
    start: usize,
    len: usize,
    ld: usize,
    /// [Φ_b | input columns], column-major, `ld` rows (zero padding).
    m: Vec<f64>,
}

/// (Φ_b, Γ₀,b, Γ_hi,b) of one block.
type BlockParts = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// Work space of [`ModalLinear::step`].
#[derive(Debug, Clone)]
pub(crate) struct ModalScratch {
    next: DVector<f64>,
    w_in: Vec<f64>,
}

impl ModalLinear {
    /// Block-diagonalises `a` and discretises each block at step `h` with
    /// the cubic input on `unbalance_cols`. `contact_cols` are the input
    /// columns of the contact forces (left out of a component's step while
    /// they are all zero).
    pub(crate) fn new(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        h: f64,
        unbalance_cols: &[usize],
        contact_cols: &[usize],
    ) -> Result<Self, ModelError> {
        let n = a.nrows();
        let bd = crate::block_diagonalize(a)?;
        let sizes: Vec<usize> = crate::linear::coupled_blocks(a).iter().map(|c| c.len()).collect();
        // blocks of each component; small ones first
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
            if mine.iter().map(|r| r.len()).sum::<usize>() != size || mine.iter().any(|r| r.start < start) {
                return Err(ModelError::Numerical(
                    "modal step: blocks do not match the decoupled components".into(),
                ));
            }
            mine.sort_by_key(|r| (r.len() > 2, r.start));
            comp_blocks.push(mine);
            start = end;
        }
        // packed order (block_diagonalize's coordinates, reordered) and padded slots
        let mut order = Vec::with_capacity(n);
        let mut slots = Vec::with_capacity(n);
        let mut next_slot = LANES;
        let mut layout = Vec::new(); // per component: (slot range, small (packed range, slot), dense [(packed range, slot)])
        for blocks in &comp_blocks {
            let comp_start = next_slot;
            let small: usize = blocks.iter().filter(|r| r.len() <= 2).map(|r| r.len()).sum();
            let small_slot = next_slot;
            let packed_small = order.len()..order.len() + small;
            for r in blocks.iter().filter(|r| r.len() <= 2) {
                for i in r.clone() {
                    slots.push(next_slot);
                    order.push(i);
                    next_slot += 1;
                }
            }
            next_slot = small_slot + pad(small);
            let mut dense = Vec::new();
            for r in blocks.iter().filter(|r| r.len() > 2) {
                let slot = next_slot;
                let packed = order.len()..order.len() + r.len();
                for (k, i) in r.clone().enumerate() {
                    slots.push(slot + k);
                    order.push(i);
                }
                next_slot = slot + pad(r.len());
                dense.push((packed, slot));
            }
            layout.push((comp_start..next_slot, (packed_small, small_slot), dense));
        }
        let n_pad = next_slot + LANES;
        let t = DMatrix::from_fn(n, n, |i, j| bd.t[(i, order[j])]);
        let t_inv = DMatrix::from_fn(n, n, |i, j| bd.t_inv[(order[i], j)]);
        let lambda = DMatrix::from_fn(n, n, |i, j| bd.lambda[(order[i], order[j])]);
        let tb = &t_inv * b;
        let m_u = unbalance_cols.len();
        // Φ_b, Γ₀,b, Γ_hi,b of the block on packed rows r
        let discretise = |r: Range<usize>| -> Result<BlockParts, ModelError> {
            let lb = lambda.view((r.start, r.start), (r.len(), r.len())).into_owned();
            let bb = tb.rows(r.start, r.len()).into_owned();
            let (phi, gammas) = discretize_polynomial(&lb, &bb, h, 3)?;
            let mut hi = DMatrix::zeros(r.len(), 3 * m_u);
            for (j, g) in gammas[1..].iter().enumerate() {
                for (k, &c) in unbalance_cols.iter().enumerate() {
                    hi.set_column(j * m_u + k, &g.column(c));
                }
            }
            Ok((phi, gammas[0].clone(), hi))
        };
        let mut comps = Vec::new();
        let mut comp_slots = Vec::new();
        let mut n_blocks = 0;
        for ((slot_range, (packed_small, small_slot), dense_layout), blocks) in layout.iter().zip(&comp_blocks) {
            // small blocks, in packed order: each its own discretisation
            let mut small_parts = Vec::new();
            let mut off = packed_small.start;
            for r in blocks.iter().filter(|r| r.len() <= 2) {
                small_parts.push((off - packed_small.start, discretise(off..off + r.len())?));
                off += r.len();
            }
            let dense_parts = dense_layout
                .iter()
                .map(|(packed, _)| discretise(packed.clone()))
                .collect::<Result<Vec<_>, _>>()?;
            n_blocks += small_parts.len() + dense_parts.len();
            let all = || small_parts.iter().map(|(_, p)| p).chain(dense_parts.iter());
            let nonzero = |pick: &dyn Fn(&BlockParts) -> &DMatrix<f64>, j: usize| {
                all().any(|p| pick(p).column(j).iter().any(|v| *v != 0.0))
            };
            let u0_nonzero: Vec<usize> = (0..b.ncols()).filter(|&j| nonzero(&|p| &p.1, j)).collect();
            let u0_cols: Vec<usize> = u0_nonzero
                .iter()
                .copied()
                .filter(|j| !contact_cols.contains(j))
                .collect();
            let comp_contact: Vec<usize> = u0_nonzero
                .iter()
                .copied()
                .filter(|j| contact_cols.contains(j))
                .collect();
            let hi_cols: Vec<usize> = (0..3 * m_u).filter(|&j| nonzero(&|p| &p.2, j)).collect();
            // the input columns of a block, in the step's order
            let inputs = |g0: &DMatrix<f64>, hi: &DMatrix<f64>| -> Vec<Vec<f64>> {
                let col = |g: &DMatrix<f64>, j: usize| g.column(j).iter().copied().collect::<Vec<f64>>();
                u0_cols
                    .iter()
                    .map(|&j| col(g0, j))
                    .chain(hi_cols.iter().map(|&j| col(hi, j)))
                    .chain(comp_contact.iter().map(|&j| col(g0, j)))
                    .collect()
            };
            let n_in = u0_cols.len() + hi_cols.len() + comp_contact.len();
            let small_len = pad(packed_small.len());
            let (mut d, mut l, mut u) = (vec![0.0; small_len], vec![0.0; small_len], vec![0.0; small_len]);
            let mut g_small = vec![0.0; small_len * n_in];
            for (off, (phi, g0, hi)) in &small_parts {
                let cols = inputs(g0, hi);
                for i in 0..phi.nrows() {
                    d[off + i] = phi[(i, i)];
                    for (j, c) in cols.iter().enumerate() {
                        g_small[j * small_len + off + i] = c[i];
                    }
                }
                if phi.nrows() == 2 {
                    u[*off] = phi[(0, 1)];
                    l[off + 1] = phi[(1, 0)];
                }
            }
            let dense = dense_layout
                .iter()
                .zip(&dense_parts)
                .map(|((packed, slot), (phi, g0, hi))| {
                    let (len, ld) = (packed.len(), pad(packed.len()));
                    let cols: Vec<Vec<f64>> = phi
                        .column_iter()
                        .map(|c| c.iter().copied().collect())
                        .chain(inputs(g0, hi))
                        .collect();
                    let mut m = vec![0.0; ld * cols.len()];
                    for (j, c) in cols.iter().enumerate() {
                        m[j * ld..j * ld + len].copy_from_slice(c);
                    }
                    Dense {
                        start: *slot,
                        len,
                        ld,
                        m,
                    }
                })
                .collect();
            let dense: Vec<Dense> = dense;
            let mut groups = Vec::new();
            if small_len > 0 {
                let mut cols: Vec<&[f64]> = vec![&d, &l, &u];
                cols.extend(g_small.chunks_exact(small_len));
                groups.extend(groups_of(*small_slot, small_len, Kind::Tri, &cols));
            }
            for b in &dense {
                let kind = Kind::Dense {
                    z_start: b.start,
                    z_len: b.len,
                };
                let cols: Vec<&[f64]> = b.m.chunks_exact(b.ld).collect();
                groups.extend(groups_of(b.start, b.ld, kind, &cols));
            }
            let gather = u0_cols
                .iter()
                .copied()
                .chain(hi_cols.iter().map(|&j| b.ncols() + j))
                .chain(comp_contact.iter().copied())
                .collect();
            comps.push(Comp {
                groups,
                gather,
                u0_cols,
                hi_cols,
                contact_cols: comp_contact,
            });
            // packed coordinates of this component
            let packed_end = dense_layout.last().map_or(packed_small.end, |(p, _)| p.end);
            comp_slots.push((slot_range.clone(), packed_small.start..packed_end));
        }
        let rows = (0..n)
            .map(|i| {
                let own = comp_slots
                    .iter()
                    .find(|(_, packed)| (0..n).all(|j| packed.contains(&j) || t[(i, j)] == 0.0));
                let (range, packed) = match own {
                    Some((s, p)) => (s.clone(), p.clone()),
                    None => (LANES..n_pad - LANES, 0..n),
                };
                let mut row = vec![0.0; range.len()];
                for j in packed {
                    row[slots[j] - range.start] = t[(i, j)];
                }
                (range, row)
            })
            .collect();
        Ok(Self {
            n,
            n_pad,
            slots,
            t_inv,
            comps,
            rows,
            n_blocks,
            max_block: bd.max_block(),
            condition: bd.condition,
            arch: pulp::Arch::new(),
        })
    }

    /// Length of the internal (padded) vector.
    pub(crate) fn n_internal(&self) -> usize {
        self.n_pad
    }

    pub(crate) fn scratch(&self) -> ModalScratch {
        let n_in = self.comps.iter().map(Comp::n_in).max().unwrap_or(0);
        ModalScratch {
            next: DVector::zeros(self.n_pad),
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

    /// The padded internal vector of z = T⁻¹ η.
    pub(crate) fn to_internal(&self, eta: &DVector<f64>) -> DVector<f64> {
        let z = &self.t_inv * eta;
        let mut q = DVector::zeros(self.n_pad);
        self.unpack(z.as_slice(), &mut q);
        q
    }

    /// The n coordinates z of the padded vector q (for snapshots).
    pub(crate) fn pack(&self, q: &DVector<f64>) -> Vec<f64> {
        self.slots.iter().map(|&s| q[s]).collect()
    }

    /// The padded vector of n coordinates z (padding and guards zero).
    pub(crate) fn unpack(&self, z: &[f64], q: &mut DVector<f64>) {
        assert_eq!(z.len(), self.n, "modal coordinates");
        assert_eq!(q.len(), self.n_pad, "padded vector");
        q.fill(0.0);
        for (&s, &v) in self.slots.iter().zip(z) {
            q[s] = v;
        }
    }

    /// η = T z into `out` (no allocation), component by component.
    pub(crate) fn to_physical_into(&self, q: &DVector<f64>, out: &mut DVector<f64>) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.coordinate(i, q);
        }
    }

    /// Physical coordinate i of T z (one dot product over its component,
    /// the same function and order as the probes of [`ModalLinear::step`]).
    pub(crate) fn coordinate(&self, i: usize, q: &DVector<f64>) -> f64 {
        let (r, row) = &self.rows[i];
        dot(self.arch, row, &q.as_slice()[r.clone()])
    }

    /// z ← Φ z + Γ₀ u0 + Γ_hi c_hi, block by block, then the physical
    /// coordinates `probe_coords` of the new state into `probe_vals`; one
    /// `pulp` dispatch for the whole sub-step. `inputs` = [u₀; c_hi] (the
    /// columns of the input matrix, then the Hermite coefficients).
    pub(crate) fn step(
        &self,
        q: &mut DVector<f64>,
        s: &mut ModalScratch,
        inputs: &[f64],
        probe_coords: &[usize],
        probe_vals: &mut [f64],
    ) {
        self.arch.dispatch(StepOp {
            me: self,
            q,
            s,
            inputs,
            probe_coords,
            probe_vals,
        });
    }

    /// [`ModalLinear::step`] for a caller that already runs inside a `pulp`
    /// dispatch of [`ModalLinear::arch`] (the truth integrator's run of
    /// sub-steps: one dispatch per run instead of one per sub-step). The
    /// same operations; inlined into the caller's instruction set.
    #[inline(always)]
    pub(crate) fn step_dispatched(
        &self,
        q: &mut DVector<f64>,
        s: &mut ModalScratch,
        inputs: &[f64],
        probe_coords: &[usize],
        probe_vals: &mut [f64],
    ) {
        StepOp {
            me: self,
            q,
            s,
            inputs,
            probe_coords,
            probe_vals,
        }
        .body();
    }

    /// The instruction set the step dispatches to (detected once).
    pub(crate) fn arch(&self) -> pulp::Arch {
        self.arch
    }
}

#[cfg(test)]
impl ModalLinear {
    /// [`ModalLinear::step`] without probes, every group through the
    /// run-time kernel `group` (the reference of the fixed-size kernels).
    fn step_generic(&self, q: &mut DVector<f64>, s: &mut ModalScratch, inputs: &[f64]) {
        struct GenericOp<'a> {
            me: &'a ModalLinear,
            z: &'a [f64],
            next: &'a mut [f64],
            w_in: &'a mut [f64],
            inputs: &'a [f64],
        }
        impl pulp::WithSimd for GenericOp<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _simd: S) {
                for c in &self.me.comps {
                    let n1 = c.u0_cols.len() + c.hi_cols.len();
                    let touching = c.gather[n1..].iter().any(|&j| self.inputs[j] != 0.0);
                    let n_w = if touching { c.n_in() } else { n1 };
                    for (slot, &j) in self.w_in.iter_mut().zip(&c.gather[..n_w]) {
                        *slot = self.inputs[j];
                    }
                    for g in &c.groups {
                        generic_group(g, self.z, &self.w_in[..n_w], self.next);
                    }
                }
            }
        }
        let ModalScratch { next, w_in } = s;
        self.arch.dispatch(GenericOp {
            me: self,
            z: q.as_slice(),
            next: next.as_mut_slice(),
            w_in,
            inputs,
        });
        std::mem::swap(q, next);
    }
}

/// One sub-step as one `pulp` operation.
struct StepOp<'a> {
    me: &'a ModalLinear,
    q: &'a mut DVector<f64>,
    s: &'a mut ModalScratch,
    inputs: &'a [f64],
    probe_coords: &'a [usize],
    probe_vals: &'a mut [f64],
}

impl pulp::WithSimd for StepOp<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.body()
    }
}

impl StepOp<'_> {
    /// The sub-step: plain loops that the caller's instruction set
    /// compiles (inside `with_simd`, or inside the truth integrator's
    /// dispatched run). The new state goes to the scratch's `next`, which
    /// is then swapped with `q`.
    #[inline(always)]
    fn body(self) {
        let Self {
            me,
            q,
            s: ModalScratch { next: next_v, w_in },
            inputs,
            probe_coords,
            probe_vals,
        } = self;
        let (z, next) = (q.as_slice(), next_v.as_mut_slice());
        for c in &me.comps {
            let n1 = c.u0_cols.len() + c.hi_cols.len();
            // while the contact forces are zero their columns add ±0: left out
            let touching = c.gather[n1..].iter().any(|&j| inputs[j] != 0.0);
            let n_w = if touching { c.n_in() } else { n1 };
            macro_rules! by_inputs {
                ($($ni:literal)*) => {
                    match n_w {
                        $($ni => comp_fixed::<$ni>(c, z, inputs, next),)*
                        _ => {
                            for (slot, &j) in w_in.iter_mut().zip(&c.gather[..n_w]) {
                                *slot = inputs[j];
                            }
                            for g in &c.groups {
                                generic_group(g, z, &w_in[..n_w], next);
                            }
                        }
                    }
                };
            }
            by_inputs!(0 1 2 3 4 5 6 7 8);
        }
        for (v, &i) in probe_vals.iter_mut().zip(probe_coords) {
            let (r, row) = &me.rows[i];
            *v = dot_inline(row, &next[r.clone()]);
        }
        std::mem::swap(q, next_v);
    }
}

/// The groups of a component with NI input values known at compile time
/// (gathered once into registers): kernels whose column counts are
/// compile-time constants (the loops unrolled, no loop counters or bounds
/// checks per column) for Tri groups and dense blocks of up to 16
/// coordinates; [`group`] (the same operations in the same order, with
/// run-time column counts) for any other shape.
#[inline(always)]
fn comp_fixed<const NI: usize>(c: &Comp, z: &[f64], inputs: &[f64], next: &mut [f64]) {
    let gather: &[usize; NI] = c.gather[..NI].try_into().expect("NI inputs");
    let w: [f64; NI] = std::array::from_fn(|k| inputs[gather[k]]);
    for g in &c.groups {
        // one jump per group: the shape was resolved by `kernel_of`
        macro_rules! dense {
            ($g:literal, $b:literal) => {
                dense_fixed::<$g, $b, NI>(g, z, next, &w)
            };
        }
        match g.kernel {
            1 => tri_fixed::<1, NI>(g, z, next, &w),
            2 => tri_fixed::<2, NI>(g, z, next, &w),
            3 => tri_fixed::<3, NI>(g, z, next, &w),
            4 => tri_fixed::<4, NI>(g, z, next, &w),
            5 => tri_fixed::<5, NI>(g, z, next, &w),
            6 => tri_fixed::<6, NI>(g, z, next, &w),
            7 => dense!(1, 1),
            8 => dense!(1, 2),
            9 => dense!(1, 3),
            10 => dense!(1, 4),
            11 => dense!(1, 5),
            12 => dense!(1, 6),
            13 => dense!(1, 7),
            14 => dense!(1, 8),
            15 => dense!(2, 9),
            16 => dense!(2, 10),
            17 => dense!(2, 11),
            18 => dense!(2, 12),
            19 => dense!(2, 13),
            20 => dense!(2, 14),
            21 => dense!(2, 15),
            22 => dense!(2, 16),
            _ => generic_group(g, z, &w, next),
        }
    }
}

/// [`group`] with the run-time number of chunks G.
#[inline(always)]
fn generic_group(g: &Group, z: &[f64], w: &[f64], next: &mut [f64]) {
    match g.chunks {
        1 => group::<1>(g, z, w, next),
        2 => group::<2>(g, z, w, next),
        3 => group::<3>(g, z, w, next),
        4 => group::<4>(g, z, w, next),
        5 => group::<5>(g, z, w, next),
        _ => group::<MAX_GROUP>(g, z, w, next),
    }
}

/// [`group`] for a Tri group of G chunks and NI input columns known at
/// compile time.
#[inline(always)]
fn tri_fixed<const G: usize, const NI: usize>(g: &Group, z: &[f64], next: &mut [f64], w: &[f64; NI]) {
    let span = G * LANES;
    let s = g.slot;
    let cols = g.data.as_chunks::<G>().0;
    let (diag, rest) = cols.split_first_chunk::<3>().expect("three diagonals");
    let inputs: &[[Chunk; G]; NI] = rest[..NI].try_into().expect("NI input columns");
    // one bounds check for the three shifted views (the guard zeros make
    // s − 1 and s + span + 1 valid)
    let win = &z[s - 1..s + span + 1];
    let zm = chunks::<G>(&win[..span]);
    let zc = chunks::<G>(&win[1..span + 1]);
    let zp = chunks::<G>(&win[2..]);
    let mut acc = [[0.0f64; LANES]; G];
    for ((a, d), z) in acc.iter_mut().zip(&diag[0]).zip(zc) {
        for k in 0..LANES {
            a[k] = d.0[k] * z[k];
        }
    }
    multiply_add(&mut acc, &diag[1], zm);
    multiply_add(&mut acc, &diag[2], zp);
    for j in 0..NI {
        accumulate(&mut acc, &inputs[j], w[j]);
    }
    store(&acc, &mut next[s..s + span]);
}

/// [`group`] for a dense block of B coordinates (G chunks) and NI input
/// columns known at compile time; `z` is the whole padded state.
#[inline(always)]
fn dense_fixed<const G: usize, const B: usize, const NI: usize>(g: &Group, z: &[f64], next: &mut [f64], w: &[f64; NI]) {
    let span = G * LANES;
    let s = g.slot;
    let Kind::Dense { z_start, .. } = g.kind else {
        unreachable!("dense kernel code on a Tri group")
    };
    let zb: &[f64; B] = z[z_start..z_start + B].try_into().expect("B coordinates");
    let cols = g.data.as_chunks::<G>().0;
    let (phi, rest) = cols.split_first_chunk::<B>().expect("B columns of phi");
    let inputs: &[[Chunk; G]; NI] = rest[..NI].try_into().expect("NI input columns");
    let mut acc = [[0.0f64; LANES]; G];
    for (a, c) in acc.iter_mut().zip(&phi[0]) {
        for (a, &c) in a.iter_mut().zip(&c.0) {
            *a = c * zb[0];
        }
    }
    for j in 1..B {
        accumulate(&mut acc, &phi[j], zb[j]);
    }
    for j in 0..NI {
        accumulate(&mut acc, &inputs[j], w[j]);
    }
    store(&acc, &mut next[s..s + span]);
}

/// The G chunks of `acc` into `y` (8 G values).
#[inline(always)]
fn store<const G: usize>(acc: &[[f64; LANES]; G], y: &mut [f64]) {
    let y: &mut [[f64; LANES]; G] = y.as_chunks_mut::<LANES>().0.try_into().expect("G chunks");
    *y = *acc;
}

/// The rows of one group: three diagonals (Tri) or Φ_b z_b column by
/// column (Dense), then the input columns, in registers; stored whole.
/// The order of the operations is the one of the module docs:
/// ((d z + l z₋) + u z₊) + g₀ w₀ + … and ((φ₀ z₀ + φ₁ z₁) + …) + g₀ w₀ + ….
#[inline(always)]
fn group<const G: usize>(g: &Group, z: &[f64], w: &[f64], next: &mut [f64]) {
    let span = G * LANES;
    let s = g.slot;
    let cols = g.data.as_chunks::<G>().0;
    let mut acc = [[0.0f64; LANES]; G];
    let inputs = match g.kind {
        Kind::Tri => {
            let zc = chunks::<G>(&z[s..s + span]);
            let zm = chunks::<G>(&z[s - 1..s - 1 + span]);
            let zp = chunks::<G>(&z[s + 1..s + 1 + span]);
            // d z, then + l z₋, then + u z₊: three passes, each one
            // vectorised operation per chunk (the three products in one
            // expression were compiled to scalar code)
            for ((a, d), z) in acc.iter_mut().zip(&cols[0]).zip(zc) {
                for k in 0..LANES {
                    a[k] = d.0[k] * z[k];
                }
            }
            multiply_add(&mut acc, &cols[1], zm);
            multiply_add(&mut acc, &cols[2], zp);
            &cols[3..]
        }
        Kind::Dense { z_start, z_len } => {
            let zb = &z[z_start..z_start + z_len];
            let (phi, inputs) = cols.split_at(z_len);
            for (a, c) in acc.iter_mut().zip(&phi[0]) {
                for (a, &c) in a.iter_mut().zip(&c.0) {
                    *a = c * zb[0];
                }
            }
            for (col, &zj) in phi[1..].iter().zip(&zb[1..]) {
                accumulate(&mut acc, col, zj);
            }
            inputs
        }
    };
    for (col, &wj) in inputs.iter().zip(w) {
        accumulate(&mut acc, col, wj);
    }
    for (y, a) in next[s..s + span].as_chunks_mut::<LANES>().0.iter_mut().zip(&acc) {
        *y = *a;
    }
}

/// `x` (8 G values) as G chunks.
#[inline(always)]
fn chunks<const G: usize>(x: &[f64]) -> &[[f64; LANES]; G] {
    x.as_chunks::<LANES>().0.try_into().expect("G chunks")
}

#[inline(always)]
fn accumulate<const G: usize>(acc: &mut [[f64; LANES]; G], col: &[Chunk; G], wj: f64) {
    for (a, c) in acc.iter_mut().zip(col) {
        for (a, &c) in a.iter_mut().zip(&c.0) {
            *a = c.mul_add(wj, *a);
        }
    }
}

/// acc += x ∘ z, element by element.
#[inline(always)]
fn multiply_add<const G: usize>(acc: &mut [[f64; LANES]; G], x: &[Chunk; G], z: &[[f64; LANES]; G]) {
    for ((a, x), z) in acc.iter_mut().zip(x).zip(z) {
        for k in 0..LANES {
            a[k] = x.0[k].mul_add(z[k], a[k]);
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, DVector};

    use super::ModalLinear;

    /// One padded, vectorised step against the same step done with whole
    /// matrices: Φ_Λ, Γ_j,Λ = blockdiag(discretize_polynomial(Λ_b, (T⁻¹B)_b))
    /// in `block_diagonalize`'s order, z⁺ = Φ_Λ z + Γ₀,Λ u₀ + Σ Γ_j,Λ c_j,
    /// compared as T z⁺: out of contact
    /// (the contact columns left out) and in contact, every probe against
    /// `coordinate`, and pack/unpack. They differ by the order of the sums
    /// and the rounding of T z only (measured 4.3e-16 of the largest
    /// coordinate with the fused multiply–adds, 1.0e-14 before; asserted
    /// 1e-13); a wrong slot, column or diagonal gives
    /// O(1) errors.
    #[test]
    fn padded_step_equals_the_whole_matrix_step() {
        let rotor = crate::Rotor::new(crate::presets::paper()).unwrap();
        let layout = rotor.input_layout();
        let unb: Vec<usize> = layout.unbalance.iter().flat_map(|r| r.clone()).collect();
        let con: Vec<usize> = layout.contacts.iter().flat_map(|r| r.clone()).collect();
        let (a, b, h) = (rotor.state_matrix(), rotor.input_matrix(), 1e-5);
        let m = ModalLinear::new(a, b, h, &unb, &con).unwrap();
        let n = a.nrows();
        let bd = crate::block_diagonalize(a).unwrap();
        // per block, as the stepper (a whole-matrix exponential of Λ_bd differs
        // by 5e-13: its scaling follows the largest block)
        let tb = &bd.t_inv * b;
        let mut phi = DMatrix::zeros(n, n);
        let mut gammas = vec![DMatrix::zeros(n, b.ncols()); 4];
        for r in &bd.blocks {
            let lb = bd.lambda.view((r.start, r.start), (r.len(), r.len())).into_owned();
            let (p, g) = crate::discretize_polynomial(&lb, &tb.rows(r.start, r.len()).into_owned(), h, 3).unwrap();
            phi.view_mut((r.start, r.start), (r.len(), r.len())).copy_from(&p);
            for (all, gj) in gammas.iter_mut().zip(&g) {
                all.rows_mut(r.start, r.len()).copy_from(gj);
            }
        }
        // a state of the run-up (realistic scales of displacements and velocities)
        let mut run = crate::TruthIntegrator::new(&rotor, Default::default()).unwrap();
        run.advance_to(0.2);
        let eta = run.state();
        let mut z = &bd.t_inv * &eta;
        let mut q = m.to_internal(&eta);
        let packed = m.pack(&q);
        let mut q2 = DVector::zeros(m.n_internal());
        m.unpack(&packed, &mut q2);
        assert_eq!(q, q2);
        let probes: Vec<usize> = (0..n).collect();
        let mut vals = vec![0.0; n];
        let mut s = m.scratch();
        let mut got = DVector::zeros(n);
        for contact in [[0.0, 0.0], [1.5e3, -2.5e2]] {
            let mut u0 = vec![0.0; b.ncols()];
            u0[layout.unbalance[0].start] = 3.0;
            u0[layout.unbalance[0].start + 1] = -1.0;
            u0[layout.gravity.unwrap()] = 1.0;
            u0[con[0]] = contact[0];
            u0[con[1]] = contact[1];
            let c_hi: Vec<f64> = (0..3 * unb.len()).map(|j| (j as f64 + 1.0) * 1e5).collect();
            let mut next = &phi * &z + &gammas[0] * DVector::from_column_slice(&u0);
            for (j, g) in gammas[1..].iter().enumerate() {
                for (k, &c) in unb.iter().enumerate() {
                    next += g.column(c) * c_hi[j * unb.len() + k];
                }
            }
            z = next;
            let want = &bd.t * &z;
            let inputs: Vec<f64> = u0.iter().chain(&c_hi).copied().collect();
            m.step(&mut q, &mut s, &inputs, &probes, &mut vals);
            m.to_physical_into(&q, &mut got);
            let err = (&got - &want).amax() / want.amax();
            println!("contact {contact:?}: {err:.2e}");
            assert!(err <= 1e-13, "contact {contact:?}: {err:.2e}");
            // the probes of the step are `coordinate` bit for bit
            for (i, v) in vals.iter().enumerate() {
                assert_eq!(v.to_bits(), got[i].to_bits(), "probe {i}");
            }
        }
    }

    /// The fixed-size kernels (the paper layout: Tri groups of 4 chunks,
    /// dense blocks of 3, 5 and 10, 4 to 6 inputs) against the run-time
    /// kernel `group`, bit for bit, over 2,000 sub-steps of a run-up state
    /// with the contact columns left out and taken in (a wrong column, slot
    /// or order of the sums changes the bits).
    #[test]
    fn run_time_and_fixed_kernels_agree_bit_for_bit() {
        let rotor = crate::Rotor::new(crate::presets::paper()).unwrap();
        let layout = rotor.input_layout();
        let unb: Vec<usize> = layout.unbalance.iter().flat_map(|r| r.clone()).collect();
        let con: Vec<usize> = layout.contacts.iter().flat_map(|r| r.clone()).collect();
        let (a, b) = (rotor.state_matrix(), rotor.input_matrix());
        let m = ModalLinear::new(a, b, 1e-5, &unb, &con).unwrap();
        let mut run = crate::TruthIntegrator::new(&rotor, Default::default()).unwrap();
        run.advance_to(0.2);
        let mut q = m.to_internal(&run.state());
        let mut q_ref = q.clone();
        let (mut s, mut s_ref) = (m.scratch(), m.scratch());
        let n_in = b.ncols() + 3 * unb.len();
        let mut vals = [0.0; 2];
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let mut inputs: Vec<f64> = (0..n_in).map(|j| ((j as f64 + 1.0) * 0.7 + t).sin() * 1e2).collect();
            inputs[layout.gravity.unwrap()] = 1.0;
            if k % 3 != 0 {
                inputs[con[0]] = 0.0;
                inputs[con[1]] = 0.0;
            }
            m.step(&mut q, &mut s, &inputs, &[0, 1], &mut vals);
            m.step_generic(&mut q_ref, &mut s_ref, &inputs);
            let bits = |v: &DVector<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&q), bits(&q_ref), "sub-step {k}");
        }
        assert!(q.amax() > 0.0);
    }
}
