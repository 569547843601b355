//! The paper's augmented process model (eqs. 17–30) on a `rotor-model`
//! rotor, with optional sub-steps.
//!
//! ```text
//! ζ = [η; k_s,1; μ_1; …; k_s,p; μ_p]                     (18), one pair per plane
//! sub-step j of h = t_s / N, t_j = k t_s + j h:
//!   F_c  = Θ F_c(y, x, ẏ, ẋ, Ω(t_j); k_s, μ)            (7), Θ and Γ from the current estimate (34)–(35)
//!   η   ← Φ_h η + Γ_h u(t_j) + Γ_h,c F_c                   (17) with N d ϱ = Γ_c F_c
//!   F_j  = ∂(sub-step)/∂ζ = blockdiag(Φ_h, I) + D_j E_Jᵀ   (20)–(22), Θ, Γ frozen
//!          D_j[:, (y, x, k_s, μ)] = [Γ_h,c ∂F_c/∂(y, x, k_s, μ); 0]   (23)–(30)
//! Λ_k = F_{N-1} ⋯ F_1 F_0                                  product of the sub-step Jacobians
//! ```
//!
//! With `N = 1` this is the paper's eq. (17)–(20) exactly, and the Jacobian
//! is declared as [`JacobianStructure::BasePlusColumns`] (base
//! `blockdiag(A_d, I)`, correction in the 4 columns of each plane). With
//! `N > 1` the product is dense ([`JacobianStructure::Dense`]). Runs of
//! sub-steps without contact are applied as one precomputed power of
//! `Φ_h`, so a sample without contact costs no matrix product. In contact
//! the product is formed in low-rank form, never as `N` dense products:
//!
//! ```text
//! Λ_{j+1} = Φ Λ_j + D_j R_j,   R_j = Λ_j[J, :]   (r = 4 rows per plane)
//! ⇒ Λ_N  = Φ^N + Σ_{j in contact} (Φ^{N-1-j} D_j) R_j
//!    R_j  = Φ^j[J, :] + Σ_{i < j in contact} (Φ^{j-1-i}[J, :] D_i) R_i
//! ```
//!
//! with the powers `Φ^l = blockdiag(Φ_h^l, I)` precomputed: `O(c n² r)` for
//! `c` contact sub-steps instead of `O(c n³)`, so a stabilised step costs a
//! small multiple of the paper's whatever `N` is. The chain of `N` dense
//! products is kept as the tests' reference.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};
use rotor_model::contact::{NodeMotion, contact_force, contact_jacobian};
use rotor_model::fe::{dof_x, dof_y};
use rotor_model::{ContactPlane, Rotor, SpeedProfile, discretize_polynomial};

#[cfg(test)]
use crate::linalg::{DenseKernels, Faer, Op};
use crate::settings::{Coordinates, EstimatorSettings, InputHold};
use crate::{BlockDiagonalMatrix, EkfError, JacobianStructure, ProcessModel};

/// The augmented rotor process model; see the module docs. Built by
/// [`crate::ContactForceEstimator::new`], or directly.
#[derive(Debug, Clone)]
pub struct RotorProcess {
    rotor: Rotor,
    planes: Vec<ContactPlane>,
    speed: SpeedProfile,
    n_dof: usize,
    n_eta: usize,
    n: usize,
    sample_time: f64,
    substeps: usize,
    h: f64,
    hold: InputHold,
    phi: DMatrix<f64>,
    gamma0: DMatrix<f64>,
    /// The input terms of a sub-step as one matrix, see [`input_matrix`].
    gin: DMatrix<f64>,
    gin_cols: Vec<usize>,
    vin: Vec<f64>,
    unbalance_cols: Vec<usize>,
    gravity_col: Option<usize>,
    contact_cols: Vec<usize>,
    jac_columns: Vec<usize>,
    /// `blockdiag(Φ_h^l, I)` for l = 0 ..= N (`N > 1` only).
    powers: Vec<DMatrix<f64>>,
    base: DMatrix<f64>,
    /// `Φ^l[J, :]ᵀ` (n × r) for l = 0 ..= N (`N > 1` only): the rows of
    /// the powers that the low-rank product reads, as contiguous columns.
    pow_rows: Vec<DMatrix<f64>>,
    /// The columns of `u` that the process sets (gravity, unbalance,
    /// contact forces), ascending; the others (an external force) stay
    /// zero. `tail_cols` = 1 .. n_eta.
    input_cols: Vec<usize>,
    tail_cols: Vec<usize>,
    // Cache of the last propagate (step and state), for `jacobian`.
    cache_step: Option<u64>,
    cache_x: DVector<f64>,
    contact_at: Vec<bool>,
    /// `∂(F_y, F_x)/∂(y, x, k_s, μ)` per (sub-step, plane), and whether
    /// the plane is in contact there; the node motion of each plane.
    jf: Vec<[[f64; 4]; 2]>,
    touching: Vec<bool>,
    motions: Vec<NodeMotion>,
    d_pool: Vec<DMatrix<f64>>,
    // Scratch.
    u0: DVector<f64>,
    c_hi: Vec<DVector<f64>>,
    eta: DVector<f64>,
    eta_next: DVector<f64>,
    // Work space of the chain product, the tests' reference only.
    #[cfg_attr(not(test), allow(dead_code))]
    m: DMatrix<f64>,
    #[cfg_attr(not(test), allow(dead_code))]
    tmp: DMatrix<f64>,
    #[cfg_attr(not(test), allow(dead_code))]
    rows: DMatrix<f64>,
    /// Low-rank form of Λ (`N > 1`): the stacked rows `R_j = Λ_j[J, :]` of
    /// the contact sub-steps, the stacked `Φ^{N-1-j} D_j`, the `r × r`
    /// products `Φ^{j-1-i}[J, :] D_i` of one sub-step (`[i][column][row]`),
    /// the contact sub-steps.
    lr_rows: DMatrix<f64>,
    lr_w: DMatrix<f64>,
    lr_small: Vec<f64>,
    contact_list: Vec<usize>,
    /// The pairs of `[L | R]` the last modal Jacobian wrote
    /// ([`ProcessModel::jacobian_pairs`]).
    used_pairs: usize,
    contact_substeps: u64,
    /// The modal form (`coordinates = "modal"`), see [`ModalForm`].
    modal: Option<Box<ModalForm>>,
}

/// The process in modal coordinates `ζ_m = [z; k_s; μ; …]`, `η = T z`,
/// `S = blockdiag(T, I)`:
///
/// ```text
/// z ← Φ_m z + Γ_m u          Φ_m = blockdiag(e^(Λ_b h)), Γ_m = T⁻¹ Γ per block (exact ZOH / Hermite of each block)
/// F_j = Φ_aug + U V_jᵀ        U = S⁻¹ Γ_c (n × 2 per plane, constant), V_jᵀ = ∂F_c/∂(y, x, k_s, μ) · S[J, :]
/// Λ_N = Φ^N + Σ_j (Φ^{N-1-j} U) ρ_j,   ρ_j = V_jᵀ Λ_j = V_jᵀ Φ^j + Σ_{i<j} (V_jᵀ Φ^{j-1-i} U) ρ_i
/// ```
///
/// The products `W_l = Φ^l U` are constant (precomputed), so the
/// Jacobian is declared [`JacobianStructure::BlockLowRank`] with base
/// `Φ^N` and rank `2 p N` (p planes), filled with the contact sub-steps
/// only.
#[derive(Debug, Clone)]
struct ModalForm {
    t: DMatrix<f64>,
    t_inv: DMatrix<f64>,
    condition: f64,
    block_sizes: Vec<usize>,
    /// `Φ_m` of one sub-step, mechanical states only.
    phi: BlockDiagonalMatrix,
    /// The input terms of a sub-step, see [`input_matrix`].
    gin: DMatrix<f64>,
    /// Rows `y, x, ẏ, ẋ` of `T` at each plane's node (`4 p × n_eta`: the
    /// four entries of a plane for one mode contiguous).
    motion: DMatrix<f64>,
    base: Arc<BlockDiagonalMatrix>,
    /// `W_l = blockdiag(Φ_m^l, I) U`, l = 0 .. N (n × 2p).
    w: Vec<DMatrix<f64>>,
    /// `C W_l` (4p × 2p), with `C = S[J, :]` the rows of `y, x, k_s, μ`
    /// of each plane, and the mechanical part of the `y, x` rows of
    /// `C Φ^l` as columns (`n_eta × 2p`; the `k_s, μ` rows of `C Φ^l` are
    /// unit rows): the constant parts of `V_jᵀ W_l` and `V_jᵀ Φ^j`
    /// (`V_jᵀ = J_j C`, `J_j` the contact derivatives).
    cw: Vec<DMatrix<f64>>,
    cpow_t: Vec<DMatrix<f64>>,
    /// `[W_0 … W_{N-1}] = Q [B_0 … B_{N-1}]` to rounding: `Q` (n × k)
    /// orthonormal, `B_l` (k × 2p); `k` = the singular values above
    /// `COMPRESS_RTOL` of the largest.
    q_basis: DMatrix<f64>,
    b_coef: Vec<DMatrix<f64>>,
    /// `ρ_j` of the contact sub-steps, as columns (2pN of them) of
    /// `rho_ld` rows: `n` rounded up to whole [`RHO_CHUNK`]s, the padding
    /// rows zero.
    rho: Vec<f64>,
    rho_ld: usize,
    /// Work space of the Jacobian: the `2p × 2p` coefficients
    /// `J_j C W_{j-1-i}` of one contact sub-step, `[i][column][row]`.
    coef: Vec<f64>,
    /// The stacked `B_{N-1-j}ᵀ` of the contact sub-steps (2pN × k).
    bstack: DMatrix<f64>,
}

/// Singular values of `[W_0 … W_{N-1}]` below this fraction of the
/// largest are dropped. For the paper rotor at N = 20 the spectrum falls
/// from 1 to 3.4e-14 at the 20th value and then to 1e-17 (rounding): the
/// contact force reaches a 20-dimensional subspace of the modes within a
/// sample, so the compressed factor is exact to rounding and has rank 20
/// instead of 40.
const COMPRESS_RTOL: f64 = 1e-15;

/// Rows per chunk of the modal pair terms (held in registers while the
/// earlier `ρ_i` are added).
const RHO_CHUNK: usize = 8;

/// `y ← y + Σ_c a[:, c] x[c]` over the columns `cols` of `a` (`a.nrows()
/// = y.len()`), in their order with one rounding per term: the sums of
/// nalgebra's `gemv(1.0, a, x, 1.0)` term by term, so the same to the bit
/// when the columns left out have `x[c] = 0`. Eight or four columns per
/// pass over `y`.
fn add_columns(y: &mut [f64], a: &DMatrix<f64>, cols: &[usize], x: &[f64]) {
    pulp::Arch::new().dispatch(Columns {
        y,
        a,
        x,
        cols,
        first: false,
    });
}

/// `y ← a[:, ..x.len()] x` (`tail` = 1 .. x.len()), column by column as
/// nalgebra's `gemv(1.0, a, x, 0.0)` sums, the same to the bit.
fn mul_columns(y: &mut [f64], a: &DMatrix<f64>, x: &[f64], tail: &[usize]) {
    debug_assert_eq!(tail.len() + 1, x.len());
    pulp::Arch::new().dispatch(Columns {
        y,
        a,
        x,
        cols: tail,
        first: true,
    });
}

/// [`add_columns`] (and with `first`, `y ← a[:, 0] x[0]` before it) under
/// the machine's widest SIMD (`pulp`): plain loops that the compiler
/// vectorises with the dispatched target features. Each entry of `y` is
/// still a sequence of separate multiplies and adds in column order (no
/// fused multiply-add is formed), so the result is the same on every
/// instruction set.
struct Columns<'a> {
    y: &'a mut [f64],
    a: &'a DMatrix<f64>,
    x: &'a [f64],
    cols: &'a [usize],
    first: bool,
}

impl pulp::WithSimd for Columns<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self { y, a, x, cols, first } = self;
        if first {
            let n = y.len();
            for (o, v) in y.iter_mut().zip(&a.as_slice()[..n]) {
                *o = v * x[0];
            }
        }
        add_columns_impl(y, a, cols, x);
    }
}

#[inline(always)]
fn add_columns_impl(y: &mut [f64], a: &DMatrix<f64>, cols: &[usize], x: &[f64]) {
    let n = y.len();
    debug_assert_eq!(a.nrows(), n);
    let col = |c: usize| &a.as_slice()[c * n..(c + 1) * n];
    let mut eights = cols.chunks_exact(8);
    for g in &mut eights {
        let x: [f64; 8] = std::array::from_fn(|k| x[g[k]]);
        let c: [&[f64]; 8] = std::array::from_fn(|k| col(g[k]));
        for i in 0..n {
            let mut v = y[i];
            for k in 0..8 {
                v += c[k][i] * x[k];
            }
            y[i] = v;
        }
    }
    let mut groups = eights.remainder().chunks_exact(4);
    for g in &mut groups {
        let (x0, x1, x2, x3) = (x[g[0]], x[g[1]], x[g[2]], x[g[3]]);
        let it = y.iter_mut().zip(col(g[0])).zip(col(g[1])).zip(col(g[2])).zip(col(g[3]));
        for ((((o, a0), a1), a2), a3) in it {
            let mut v = *o;
            v += a0 * x0;
            v += a1 * x1;
            v += a2 * x2;
            v += a3 * x3;
            *o = v;
        }
    }
    for &c in groups.remainder() {
        let xc = x[c];
        for (o, v) in y.iter_mut().zip(col(c)) {
            *o += v * xc;
        }
    }
}

/// The pair terms of the physical low-rank product for one plane (`r = 4`
/// rows of `R_a` per column): the four rows side by side, one SIMD lane
/// each, every lane summing its terms in the order of `(b, t)`.
struct RowUpdate<'a> {
    rows: &'a mut [f64],
    small: &'a [f64],
    n: usize,
    ld: usize,
    a: usize,
}

impl pulp::WithSimd for RowUpdate<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self { rows, small, n, ld, a } = self;
        for col in 0..n {
            let (done, rest) = rows[col * ld..col * ld + (a + 1) * 4].split_at_mut(a * 4);
            let mut acc = [rest[0], rest[1], rest[2], rest[3]];
            for (cf, &v) in small.chunks_exact(4).zip(done.iter()) {
                for (o, c) in acc.iter_mut().zip(cf) {
                    *o += c * v;
                }
            }
            rest[..4].copy_from_slice(&acc);
        }
    }
}

/// The four dot products of [`ModalForm::node_motion`].
struct NodeDots<'a> {
    motion: &'a [f64],
    stride: usize,
    offset: usize,
    z: &'a [f64],
}

impl pulp::WithSimd for NodeDots<'_> {
    type Output = [f64; 4];

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> [f64; 4] {
        let Self {
            motion,
            stride,
            offset,
            z,
        } = self;
        let mut acc = [-0.0f64; 4];
        for (col, &zi) in motion.chunks_exact(stride).zip(z) {
            let t = &col[offset..offset + 4];
            for (a, tk) in acc.iter_mut().zip(t) {
                *a += tk * zi;
            }
        }
        acc
    }
}

/// `rest[:, k0 + kk] += Σ_bt coef[bt w2 + k0 + kk] done[:, bt]` for
/// `kk < W` (columns of `ld` rows, `ld` a multiple of [`RHO_CHUNK`]), the
/// terms added in the order of `bt`: chunk by chunk of rows, the `W`
/// destination chunks held in registers while the sources stream past
/// (under `pulp` as [`Columns`], the same to the bit on every instruction set).
fn accumulate_pairs<const W: usize>(done: &[f64], rest: &mut [f64], coef: &[f64], w2: usize, k0: usize) {
    pulp::Arch::new().dispatch(Pairs::<W> {
        done,
        rest,
        coef,
        w2,
        k0,
    });
}

struct Pairs<'a, const W: usize> {
    done: &'a [f64],
    rest: &'a mut [f64],
    coef: &'a [f64],
    w2: usize,
    k0: usize,
}

impl<const W: usize> pulp::WithSimd for Pairs<'_, W> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            done,
            rest,
            coef,
            w2,
            k0,
        } = self;
        accumulate_pairs_impl::<W>(done, rest, coef, w2, k0);
    }
}

#[inline(always)]
fn accumulate_pairs_impl<const W: usize>(done: &[f64], rest: &mut [f64], coef: &[f64], w2: usize, k0: usize) {
    let ld = rest.len() / W;
    for s in 0..ld / RHO_CHUNK {
        let rows = s * RHO_CHUNK..(s + 1) * RHO_CHUNK;
        let mut acc = [[0.0; RHO_CHUNK]; W];
        for (kk, a) in acc.iter_mut().enumerate() {
            a.copy_from_slice(&rest[kk * ld..(kk + 1) * ld][rows.clone()]);
        }
        for (bt, src) in done.chunks_exact(ld).enumerate() {
            let src = &src[rows.clone()];
            let cf = &coef[bt * w2 + k0..bt * w2 + k0 + W];
            for (a, &f) in acc.iter_mut().zip(cf) {
                for (o, v) in a.iter_mut().zip(src) {
                    *o += f * v;
                }
            }
        }
        for (kk, a) in acc.iter().enumerate() {
            rest[kk * ld..(kk + 1) * ld][rows.clone()].copy_from_slice(a);
        }
    }
}

/// The projector-norm bound ([`rotor_model::BlockDiagSettings::max_condition`])
/// [`modal_basis`] also tries, beside rotor-model's default of 3.
const LOOSE_MODAL_CONDITION: f64 = 10.0;

/// How much larger than the default basis's cond(T) [`modal_basis`] lets
/// the looser basis's be.
const MODAL_CONDITION_GROWTH: f64 = 2.0;

/// The largest dense block of the default basis for which [`modal_basis`]
/// tries the looser bound.
const LOOSE_MODAL_BLOCK: usize = 32;

/// The modal coordinates' basis: `rotor_model::block_diagonalize` (largest
/// projector norm of a 1 × 1 or 2 × 2 block 3), or, where that leaves dense
/// blocks (larger than 2 × 2, none above [`LOOSE_MODAL_BLOCK`] states), the
/// decomposition with the looser bound [`LOOSE_MODAL_CONDITION`] if its
/// dense blocks cost less (`Σ b²`: the filter's work on a dense block is
/// `O(b² n)`, on a 2 × 2 block `O(n)`) and its cond(T) is at most
/// [`MODAL_CONDITION_GROWTH`] times the default's.
///
/// On the paper rotor the default keeps a block of 10 and one of 9 states
/// (the modes near critical damping, cond(T) 137); with the bound 10 every
/// block is 1 × 1 or 2 × 2 (52 and 10) at cond(T) 226, and the paper step
/// takes 8 % less time (the two blocks' products were 12 % of it), with the
/// same agreement with the physical filter (`tests/modal_equivalence.rs`,
/// worst state 9.9e-8 against 1.0e-7). The bound 10 is not the default of
/// the decomposition because it is worse on finer meshes
/// (`examples/block_diagonal.rs` in rotor-model, `BD_KAPPA=10`): at 16
/// elements one block of 10 instead of two of 12, but cond(T) 1.4e3 instead
/// of 172 (rejected here by the growth bound); at 64 elements a block of
/// 150 where the default's largest is 22 (rejected by the cost); at 128
/// elements the same two blocks of 301 after 18.6 s instead of 5.5 s (not
/// tried: blocks above [`LOOSE_MODAL_BLOCK`]). At 32 elements it is taken:
/// blocks of 3, 10 and 12 instead of two of 16, cond(T) 1.3e3 against 748.
/// The groupings follow the rounding of faer's eigenvectors, which depends
/// on the SIMD instructions faer finds at run time (numbers of the Zen 5
/// machine with AVX-512 of session 16).
fn modal_basis(a: &DMatrix<f64>) -> Result<rotor_model::BlockDiagonal, rotor_model::ModelError> {
    let default = rotor_model::block_diagonalize(a)?;
    let largest = default.block_sizes().into_iter().max().unwrap_or(0);
    if largest <= 2 || largest > LOOSE_MODAL_BLOCK {
        return Ok(default);
    }
    let loose = rotor_model::BlockDiagSettings {
        max_condition: LOOSE_MODAL_CONDITION,
        ..Default::default()
    };
    let chosen = match rotor_model::block_diagonalize_with(a, &loose) {
        Ok(bd)
            if dense_cost(&bd) < dense_cost(&default) && bd.condition <= MODAL_CONDITION_GROWTH * default.condition =>
        {
            bd
        }
        _ => default,
    };
    Ok(chosen)
}

/// `Σ b²` over the blocks of `bd` larger than 2 × 2 ([`modal_basis`]).
fn dense_cost(bd: &rotor_model::BlockDiagonal) -> usize {
    bd.block_sizes().iter().filter(|&&b| b > 2).map(|b| b * b).sum()
}

/// `bd` with its blocks reordered: those larger than 1 × 1 first, each
/// group in its order (an exact permutation of the basis `T`'s columns).
///
/// The modal back end's sweep takes a run of rows without neighbours
/// (1 × 1 blocks) with one product per entry and the rows of a 2 × 2
/// block with three, in runs of 8 or 16 rows: with the coupled rows first
/// they fall in the short rows of the lower half. On the paper rotor (10
/// blocks of 2 × 2 spread over the 74 states) the step took 4–5 % less time
/// with them first, timed interleaved in one process (session 16).
fn coupled_first(bd: rotor_model::BlockDiagonal) -> rotor_model::BlockDiagonal {
    let mut order: Vec<usize> = (0..bd.blocks.len()).collect();
    order.sort_by_key(|&b| bd.blocks[b].len() == 1);
    let perm: Vec<usize> = order.iter().flat_map(|&b| bd.blocks[b].clone()).collect();
    let n = perm.len();
    let mut blocks = Vec::with_capacity(order.len());
    let mut start = 0;
    for &b in &order {
        let len = bd.blocks[b].len();
        blocks.push(start..start + len);
        start += len;
    }
    rotor_model::BlockDiagonal {
        t: DMatrix::from_fn(n, n, |i, j| bd.t[(i, perm[j])]),
        t_inv: DMatrix::from_fn(n, n, |i, j| bd.t_inv[(perm[i], j)]),
        lambda: DMatrix::from_fn(n, n, |i, j| bd.lambda[(perm[i], perm[j])]),
        eigenvalues: order.iter().map(|&b| bd.eigenvalues[b].clone()).collect(),
        blocks,
        ..bd
    }
}

/// The input terms of a sub-step, `Γ u + Σ_d Γ_d c_d` (eq. 17; the `Γ_d`,
/// restricted to the unbalance columns, for the cubic Hermite input only),
/// as one matrix `[Γ[:, cols] Γ_1 Γ_2 Γ_3 0…]` padded with zero columns
/// to a multiple of 4, for one pass of [`add_columns`]: the same terms in
/// the same order as the separate products (a zero term changes no sum).
fn input_matrix(gamma0: &DMatrix<f64>, gamma_hi: &[DMatrix<f64>], cols: &[usize]) -> DMatrix<f64> {
    let (n0, m_u) = (cols.len(), gamma_hi.first().map_or(0, |g| g.ncols()));
    let k = n0 + gamma_hi.len() * m_u;
    DMatrix::from_fn(gamma0.nrows(), k.div_ceil(4) * 4, |i, c| {
        if c < n0 {
            gamma0[(i, cols[c])]
        } else if c < k {
            gamma_hi[(c - n0) / m_u][(i, (c - n0) % m_u)]
        } else {
            0.0
        }
    })
}

impl ModalForm {
    // The rotor, the sampling and the three column sets of the input
    // matrix, all set up by `RotorProcess::new`.
    #[allow(clippy::too_many_arguments)]
    fn new(
        rotor: &Rotor,
        planes: &[ContactPlane],
        h: f64,
        degree: usize,
        substeps: usize,
        unbalance_cols: &[usize],
        contact_cols: &[usize],
        input_cols: &[usize],
    ) -> Result<Self, EkfError> {
        let bd = modal_basis(rotor.state_matrix())
            .map(coupled_first)
            .map_err(|e| EkfError::BadSetting {
                name: "coordinates".into(),
                value: format!("modal ({e})"),
                reason: "a state matrix that block-diagonalises (rotor_model::block_diagonalize)",
            })?;
        let n_eta = rotor.n_states();
        let p = planes.len();
        let n = n_eta + 2 * p;
        let b_m = &bd.t_inv * rotor.input_matrix();
        let n_in = b_m.ncols();
        let mut blocks = Vec::with_capacity(bd.blocks.len());
        let mut gamma0 = DMatrix::zeros(n_eta, n_in);
        let mut gamma_full: Vec<DMatrix<f64>> = (0..degree).map(|_| DMatrix::zeros(n_eta, n_in)).collect();
        for r in &bd.blocks {
            let a_b = bd.lambda.view((r.start, r.start), (r.len(), r.len())).into_owned();
            let b_b = b_m.rows(r.start, r.len()).into_owned();
            let (phi_b, g_b) = discretize_polynomial(&a_b, &b_b, h, degree)?;
            gamma0.rows_mut(r.start, r.len()).copy_from(&g_b[0]);
            for (d, g) in g_b[1..].iter().enumerate() {
                gamma_full[d].rows_mut(r.start, r.len()).copy_from(g);
            }
            blocks.push(phi_b);
        }
        let phi = BlockDiagonalMatrix::new(blocks)?;
        let gamma_hi: Vec<DMatrix<f64>> = gamma_full
            .iter()
            .map(|g| DMatrix::from_fn(n_eta, unbalance_cols.len(), |i, c| g[(i, unbalance_cols[c])]))
            .collect();
        let n_dof = rotor.n_dof();
        let mut motion = DMatrix::zeros(4 * p, n_eta);
        for (q, plane) in planes.iter().enumerate() {
            for (k, row) in [
                dof_y(plane.node),
                dof_x(plane.node),
                n_dof + dof_y(plane.node),
                n_dof + dof_x(plane.node),
            ]
            .into_iter()
            .enumerate()
            {
                motion.row_mut(4 * q + k).copy_from(&bd.t.row(row));
            }
        }
        let mut powers = vec![phi.identity_like().with_identity(2 * p)];
        let step = phi.with_identity(2 * p);
        for l in 0..substeps {
            let next = powers[l].mul(&step);
            powers.push(next);
        }
        let base = Arc::new(powers[substeps].clone());
        let mut u = DMatrix::zeros(n, 2 * p);
        for (q, &cc) in contact_cols.iter().enumerate() {
            for k in 0..2 {
                u.view_mut((0, 2 * q + k), (n_eta, 1)).copy_from(&gamma0.column(cc + k));
            }
        }
        let mut w = vec![u];
        for l in 1..substeps {
            let mut next = DMatrix::zeros(n, 2 * p);
            for c in 0..2 * p {
                let col = w[l - 1].column(c).into_owned();
                let mut out = DVector::zeros(n);
                step.mul_vec(&col, &mut out);
                next.column_mut(c).copy_from(&out);
            }
            w.push(next);
        }
        // C = S[J, :] per plane: rows y, x of T, unit rows k_s, μ.
        let mut c = DMatrix::zeros(4 * p, n);
        for q in 0..p {
            for k in 0..2 {
                c.view_mut((4 * q + k, 0), (1, n_eta)).copy_from(&motion.row(4 * q + k));
            }
            c[(4 * q + 2, n_eta + 2 * q)] = 1.0;
            c[(4 * q + 3, n_eta + 2 * q + 1)] = 1.0;
        }
        let cw: Vec<DMatrix<f64>> = w.iter().map(|wl| &c * wl).collect();
        let cpow_t: Vec<DMatrix<f64>> = powers
            .iter()
            .map(|pl| {
                let cp = &c * pl.to_dense();
                DMatrix::from_fn(n_eta, 2 * p, |i, k| cp[(4 * (k / 2) + k % 2, i)])
            })
            .collect();
        let rho_ld = n.div_ceil(RHO_CHUNK) * RHO_CHUNK;
        // Compression of [W_0 … W_{N-1}] (N > 1 only).
        let (q_basis, b_coef) = if substeps > 1 {
            let mut all = DMatrix::zeros(n, 2 * p * substeps);
            for (l, wl) in w.iter().enumerate() {
                all.columns_mut(2 * p * l, 2 * p).copy_from(wl);
            }
            let svd = all.svd(true, true);
            let (u_mat, v_t) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
            let top = svd.singular_values.max();
            let k = svd.singular_values.iter().filter(|&&v| v > COMPRESS_RTOL * top).count();
            let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
            order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
            let q_basis = DMatrix::from_fn(n, k, |i, j| u_mat[(i, order[j])]);
            let b_all = DMatrix::from_fn(k, 2 * p * substeps, |i, j| {
                svd.singular_values[order[i]] * v_t[(order[i], j)]
            });
            let b_coef = (0..substeps)
                .map(|l| b_all.columns(2 * p * l, 2 * p).into_owned())
                .collect();
            (q_basis, b_coef)
        } else {
            (DMatrix::zeros(n, 0), Vec::new())
        };
        Ok(Self {
            cw,
            cpow_t,
            bstack: DMatrix::zeros(2 * p * substeps, q_basis.ncols()),
            q_basis,
            b_coef,
            rho: vec![0.0; rho_ld * 2 * p * substeps],
            rho_ld,
            coef: vec![0.0; 4 * p * p * substeps],
            motion,
            block_sizes: bd.block_sizes(),
            t: bd.t,
            t_inv: bd.t_inv,
            condition: bd.condition,
            phi,
            gin: input_matrix(&gamma0, &gamma_hi, input_cols),
            base,
            w,
        })
    }

    /// Motion of plane `p`'s node for the modal state `z`: rows of `T`
    /// times `z`, the four dot products side by side (one SIMD lane each,
    /// under `pulp`). Each is summed in index order from -0.0, as
    /// `Iterator::sum` does, so the motion is the same to the bit as four
    /// separate sums.
    fn node_motion(&self, p: usize, z: &[f64]) -> NodeMotion {
        let [y, x, vy, vx] = pulp::Arch::new().dispatch(NodeDots {
            motion: self.motion.as_slice(),
            stride: self.motion.nrows(),
            offset: 4 * p,
            z,
        });
        NodeMotion { y, x, vy, vx }
    }
}

impl RotorProcess {
    /// The process model of `rotor` with the sampling, sub-steps and input
    /// treatment of `settings`.
    ///
    /// # Errors
    /// [`EkfError::BadSetting`] for invalid settings or a rotor without
    /// contact planes; [`EkfError::Model`] if the discretisation fails.
    pub fn new(rotor: &Rotor, settings: &EstimatorSettings) -> Result<Self, EkfError> {
        settings.validate(rotor.n_nodes())?;
        let cfg = rotor.config();
        if cfg.contacts.is_empty() {
            return Err(EkfError::BadSetting {
                name: "rotor.contacts".into(),
                value: "[]".into(),
                reason: "at least one contact plane to estimate",
            });
        }
        let planes = cfg.contacts.clone();
        let n_dof = rotor.n_dof();
        let n_eta = rotor.n_states();
        let n = n_eta + 2 * planes.len();
        let substeps = settings.substeps;
        let h = settings.sample_time / substeps as f64;
        let layout = rotor.input_layout();
        let unbalance_cols: Vec<usize> = layout.unbalance.iter().flat_map(|r| r.clone()).collect();
        let degree = match settings.input_hold {
            InputHold::Zoh => 0,
            InputHold::CubicHermite => 3,
        };
        let (phi, gammas) = discretize_polynomial(rotor.state_matrix(), rotor.input_matrix(), h, degree)?;
        let gamma0 = gammas[0].clone();
        let gamma_hi: Vec<DMatrix<f64>> = gammas[1..]
            .iter()
            .map(|g| DMatrix::from_fn(n_eta, unbalance_cols.len(), |i, c| g[(i, unbalance_cols[c])]))
            .collect();
        let jac_columns: Vec<usize> = planes
            .iter()
            .enumerate()
            .flat_map(|(p, c)| [dof_y(c.node), dof_x(c.node), n_eta + 2 * p, n_eta + 2 * p + 1])
            .collect();
        let augment = |a: &DMatrix<f64>| {
            let mut big = DMatrix::identity(n, n);
            big.view_mut((0, 0), (n_eta, n_eta)).copy_from(a);
            big
        };
        let mut powers = Vec::new();
        let base = if substeps == 1 {
            augment(&phi)
        } else {
            let mut p = DMatrix::identity(n_eta, n_eta);
            powers.push(augment(&p));
            for _ in 0..substeps {
                p = &phi * &p;
                powers.push(augment(&p));
            }
            powers[substeps].clone()
        };
        let r = jac_columns.len();
        let pow_rows = powers
            .iter()
            .map(|pl| DMatrix::from_fn(n, r, |i, row| pl[(jac_columns[row], i)]))
            .collect();
        let contact_cols: Vec<usize> = layout.contacts.iter().map(|c| c.start).collect();
        let mut input_cols: Vec<usize> = unbalance_cols
            .iter()
            .copied()
            .chain(layout.gravity)
            .chain(contact_cols.iter().flat_map(|&c| [c, c + 1]))
            .collect();
        input_cols.sort_unstable();
        let n_planes = planes.len();
        let gin = input_matrix(&gamma0, &gamma_hi, &input_cols);
        let modal = match settings.coordinates {
            Coordinates::Physical => None,
            Coordinates::Modal => Some(Box::new(ModalForm::new(
                rotor,
                &planes,
                h,
                degree,
                substeps,
                &unbalance_cols,
                &contact_cols,
                &input_cols,
            )?)),
        };
        Ok(Self {
            rotor: rotor.clone(),
            speed: cfg.speed.clone(),
            n_dof,
            n_eta,
            n,
            sample_time: settings.sample_time,
            substeps,
            h,
            hold: settings.input_hold,
            u0: DVector::zeros(layout.n_inputs),
            c_hi: (0..3).map(|_| DVector::zeros(unbalance_cols.len())).collect(),
            gravity_col: layout.gravity,
            contact_cols,
            unbalance_cols,
            phi,
            gin_cols: (0..gin.ncols()).collect(),
            vin: vec![0.0; gin.ncols()],
            gin,
            gamma0,
            jac_columns,
            powers,
            base,
            pow_rows,
            input_cols,
            tail_cols: (1..n_eta).collect(),
            cache_step: None,
            cache_x: DVector::zeros(n),
            contact_at: vec![false; substeps],
            jf: vec![[[0.0; 4]; 2]; substeps * n_planes],
            touching: vec![false; substeps * n_planes],
            motions: vec![NodeMotion::default(); n_planes],
            d_pool: (0..substeps).map(|_| DMatrix::zeros(n, r)).collect(),
            eta: DVector::zeros(n_eta),
            eta_next: DVector::zeros(n_eta),
            m: DMatrix::zeros(n, n),
            tmp: DMatrix::zeros(n, n),
            rows: DMatrix::zeros(r, n),
            lr_rows: DMatrix::zeros(r * substeps, n),
            lr_w: DMatrix::zeros(n, r * substeps),
            lr_small: vec![0.0; substeps * r * r],
            contact_list: Vec::with_capacity(substeps),
            used_pairs: 0,
            planes,
            contact_substeps: 0,
            modal,
        })
    }

    /// Number of mechanical states `2 n_dof`; the parameters follow.
    pub fn n_mechanical(&self) -> usize {
        self.n_eta
    }

    /// State index of plane `p`'s `k_s` (μ is the next one).
    pub fn parameter_index(&self, plane: usize) -> usize {
        self.n_eta + 2 * plane
    }

    /// The contact planes.
    pub fn planes(&self) -> &[ContactPlane] {
        &self.planes
    }

    /// Sampling time `t_s`.
    pub fn sample_time(&self) -> f64 {
        self.sample_time
    }

    /// Time of step `k`: `k t_s`.
    pub fn time(&self, step: u64) -> f64 {
        step as f64 * self.sample_time
    }

    /// Shaft speed Ω at time `t` (the known input of eq. 43).
    pub fn omega(&self, t: f64) -> f64 {
        self.speed.omega(t)
    }

    /// Sub-steps in contact so far (summed over planes and calls of
    /// `propagate`).
    pub fn contact_substeps(&self) -> u64 {
        self.contact_substeps
    }

    /// The coordinates of the state.
    pub fn coordinates(&self) -> Coordinates {
        if self.modal.is_some() {
            Coordinates::Modal
        } else {
            Coordinates::Physical
        }
    }

    /// The modal basis `(T, T⁻¹)` (`η = T z`), for modal coordinates.
    pub fn modal_basis(&self) -> Option<(&DMatrix<f64>, &DMatrix<f64>)> {
        self.modal.as_ref().map(|m| (&m.t, &m.t_inv))
    }

    /// Condition number of the modal basis (`rotor_model::BlockDiagonal::condition`)
    /// and its block sizes, for modal coordinates.
    pub fn modal_blocks(&self) -> Option<(f64, &[usize])> {
        self.modal.as_ref().map(|m| (m.condition, m.block_sizes.as_slice()))
    }

    /// `S x` (`S = blockdiag(T, I)`): a state in the process's coordinates
    /// as a physical one (a copy for physical coordinates). `O(n²)`.
    pub fn state_to_physical(&self, x: &DVector<f64>) -> DVector<f64> {
        self.transform(x, true)
    }

    /// `S⁻¹ x`: a physical state in the process's coordinates.
    pub fn state_from_physical(&self, x: &DVector<f64>) -> DVector<f64> {
        self.transform(x, false)
    }

    fn transform(&self, x: &DVector<f64>, to_physical: bool) -> DVector<f64> {
        let mut out = x.clone();
        if let Some(m) = &self.modal {
            let t = if to_physical { &m.t } else { &m.t_inv };
            out.rows_mut(0, self.n_eta).gemv(1.0, t, &x.rows(0, self.n_eta), 0.0);
        }
        out
    }

    /// `S P Sᵀ` (`to_physical`) or `S⁻¹ P S⁻ᵀ`: a covariance between the
    /// coordinates, exactly symmetric. `O(n³)`.
    pub fn covariance_transform(&self, p: &DMatrix<f64>, to_physical: bool) -> DMatrix<f64> {
        let Some(m) = &self.modal else {
            return p.clone();
        };
        let n = self.n;
        let mut s = DMatrix::identity(n, n);
        s.view_mut((0, 0), (self.n_eta, self.n_eta))
            .copy_from(if to_physical { &m.t } else { &m.t_inv });
        let out = &s * p * s.transpose();
        (&out + out.transpose()) * 0.5
    }

    /// The measurement matrix of the sensor `indices` (physical state
    /// indices) in the process's coordinates: `m` rows of `S`.
    pub fn sensor_matrix(&self, indices: &[usize]) -> DMatrix<f64> {
        let mut h = DMatrix::zeros(indices.len(), self.n);
        for (r, &i) in indices.iter().enumerate() {
            match &self.modal {
                Some(m) if i < self.n_eta => h.view_mut((r, 0), (1, self.n_eta)).copy_from(&m.t.row(i)),
                _ => h[(r, i)] = 1.0,
            }
        }
        h
    }

    /// Motion of a 1-based node in the augmented state `x` (in the
    /// process's coordinates: for modal ones, rows of `T` times `z`).
    pub fn node_motion(&self, x: &DVector<f64>, node: usize) -> NodeMotion {
        if let Some(m) = &self.modal {
            let z = x.rows(0, self.n_eta);
            let row = |i: usize| m.t.row(i).iter().zip(z.iter()).map(|(a, b)| a * b).sum::<f64>();
            let n = self.n_dof;
            return NodeMotion {
                y: row(dof_y(node)),
                x: row(dof_x(node)),
                vy: row(n + dof_y(node)),
                vx: row(n + dof_x(node)),
            };
        }
        let n = self.n_dof;
        NodeMotion {
            y: x[dof_y(node)],
            x: x[dof_x(node)],
            vy: x[n + dof_y(node)],
            vx: x[n + dof_x(node)],
        }
    }

    /// Motion of contact plane `plane`'s node in the augmented state `x`:
    /// [`Self::node_motion`] of that node, the same to the bit (each row of
    /// `T` times `z` summed in index order from -0.0), with the plane's four
    /// rows of `T` read contiguously for modal coordinates.
    ///
    /// # Panics
    /// If `plane` is not below the number of contact planes.
    pub fn plane_motion(&self, x: &DVector<f64>, plane: usize) -> NodeMotion {
        match &self.modal {
            Some(m) => m.node_motion(plane, &x.as_slice()[..self.n_eta]),
            None => self.node_motion(x, self.planes[plane].node),
        }
    }

    /// Unbalance Taylor coefficients over `[t, t + h]`: `u0` gets the value
    /// at `t`, `c_hi` the coefficients of `s, s²/2, s³/6` of the cubic
    /// Hermite interpolant (zero for ZOH).
    ///
    /// `w0` is Ω(t). With ZOH only the value is needed: it is
    /// [`Rotor::unbalance_force`] at (Ω(t), φ(t)), the same operations as
    /// the value of [`Rotor::unbalance_hermite`], without the end point.
    fn set_unbalance(&mut self, t: f64, w0: f64) {
        let h = self.h;
        let cfg = self.rotor.config();
        if self.hold == InputHold::Zoh {
            let ph0 = self.speed.phi(t);
            for i in 0..cfg.unbalance.len() {
                let f = self.rotor.unbalance_force(i, w0, ph0);
                for (comp, v) in f.into_iter().enumerate() {
                    self.u0[self.unbalance_cols[2 * i + comp]] = v;
                }
            }
            return;
        }
        let (dw0, ph0) = (self.speed.omega_dot(t), self.speed.phi(t));
        let (w1, dw1, ph1) = (
            self.speed.omega(t + h),
            self.speed.omega_dot(t + h),
            self.speed.phi(t + h),
        );
        let m_u = self.unbalance_cols.len();
        for i in 0..cfg.unbalance.len() {
            let hu = self.rotor.unbalance_hermite(i, [w0, dw0, ph0], [w1, dw1, ph1], h);
            for comp in 0..2 {
                let col = 2 * i + comp;
                self.u0[self.unbalance_cols[col]] = hu.value[comp];
                if self.hold == InputHold::CubicHermite {
                    for (j, c) in hu.taylor.iter().enumerate() {
                        self.c_hi[j][col] = c[comp];
                    }
                }
            }
        }
        debug_assert!(m_u == 2 * cfg.unbalance.len());
    }

    /// The sub-steps of one sample (see the module docs), in the
    /// process's coordinates: physical `η ← Φ_h η + Γ_h u`, or modal
    /// `z ← Φ_m z + Γ_m u` with the node motion from rows of `T`. The
    /// inputs and the contact law are shared ([`Self::contact_inputs`]);
    /// the contact derivatives of each (sub-step, plane) are kept for the
    /// Jacobian, and the physical `D_j` filled from them.
    fn run(&mut self, step: u64, x: &DVector<f64>) {
        let n_eta = self.n_eta;
        let np = self.planes.len();
        let t0 = self.time(step);
        let modal = self.modal.take();
        self.eta.copy_from(&x.rows(0, n_eta));
        self.u0.fill(0.0);
        if let Some(g) = self.gravity_col {
            self.u0[g] = 1.0;
        }
        for j in 0..self.substeps {
            let t = t0 + j as f64 * self.h;
            let omega = self.speed.omega(t);
            self.set_unbalance(t, omega);
            for p in 0..np {
                self.motions[p] = match &modal {
                    Some(m) => m.node_motion(p, self.eta.as_slice()),
                    None => {
                        let (node, nd) = (self.planes[p].node, self.n_dof);
                        NodeMotion {
                            y: self.eta[dof_y(node)],
                            x: self.eta[dof_x(node)],
                            vy: self.eta[nd + dof_y(node)],
                            vx: self.eta[nd + dof_x(node)],
                        }
                    }
                };
            }
            self.contact_inputs(j, omega, x);
            match &modal {
                Some(m) => m.phi.mul_vec(&self.eta, &mut self.eta_next),
                None => {
                    if self.contact_at[j] {
                        self.fill_d(j);
                    }
                    let (eta, next) = (self.eta.as_slice(), self.eta_next.as_mut_slice());
                    mul_columns(next, &self.phi, eta, &self.tail_cols);
                }
            }
            // + Γ u (+ Σ_d Γ_d c_d), one pass: [u(cols); c_1; c_2; c_3; 0…]
            let n0 = self.input_cols.len();
            for (v, &c) in self.vin.iter_mut().zip(&self.input_cols) {
                *v = self.u0[c];
            }
            let (m_u, n_hi) = match self.hold {
                InputHold::CubicHermite => (self.unbalance_cols.len(), self.c_hi.len()),
                InputHold::Zoh => (0, 0),
            };
            for (d, c) in self.c_hi.iter().enumerate().take(n_hi) {
                self.vin[n0 + d * m_u..n0 + (d + 1) * m_u].copy_from_slice(c.as_slice());
            }
            let gin = modal.as_ref().map_or(&self.gin, |m| &m.gin);
            add_columns(self.eta_next.as_mut_slice(), gin, &self.gin_cols, &self.vin);
            std::mem::swap(&mut self.eta, &mut self.eta_next);
        }
        self.modal = modal;
        self.cache_step = Some(step);
        self.cache_x.copy_from(x);
    }

    /// The contact law at each plane for sub-step `j` (the node motions in
    /// `motions`): the contact forces into `u`, and in contact the
    /// derivatives `∂(F_y, F_x)/∂(y, x, k_s, μ)` into `jf`.
    fn contact_inputs(&mut self, j: usize, omega: f64, x: &DVector<f64>) {
        let (n_eta, np) = (self.n_eta, self.planes.len());
        self.contact_at[j] = false;
        for p in 0..np {
            let plane = &self.planes[p];
            let motion = self.motions[p];
            let (ks, mu) = (x[n_eta + 2 * p], x[n_eta + 2 * p + 1]);
            let f = contact_force(plane, motion, omega, ks, mu);
            let cc = self.contact_cols[p];
            self.u0[cc] = f.fy;
            self.u0[cc + 1] = f.fx;
            self.touching[j * np + p] = f.in_contact;
            if f.in_contact {
                self.contact_at[j] = true;
                self.contact_substeps += 1;
                self.jf[j * np + p] = contact_jacobian(plane.clearance, motion.y, motion.x, ks, mu, f.gamma, true);
            }
        }
    }

    /// `D_j[:, 4p..4p+4] = Γ_h,c ∂F_c/∂(y, x, k_s, μ)` of the planes in
    /// contact at sub-step `j`, zero for the others (the parameter rows
    /// stay zero).
    fn fill_d(&mut self, j: usize) {
        let (n_eta, np) = (self.n_eta, self.planes.len());
        let n = self.n;
        let d = self.d_pool[j].as_mut_slice();
        for p in 0..np {
            let cc = self.contact_cols[p];
            let g_y = &self.gamma0.as_slice()[cc * n_eta..(cc + 1) * n_eta];
            let g_x = &self.gamma0.as_slice()[(cc + 1) * n_eta..(cc + 2) * n_eta];
            let jf = self.jf[j * np + p];
            for c in 0..4 {
                let col = &mut d[(4 * p + c) * n..(4 * p + c) * n + n_eta];
                if self.touching[j * np + p] {
                    for ((o, a), b) in col.iter_mut().zip(g_y).zip(g_x) {
                        *o = a * jf[0][c] + b * jf[1][c];
                    }
                } else {
                    col.fill(0.0);
                }
            }
        }
    }

    /// `values ← [L | R]` of `Λ_N = Φ^N + L Rᵀ` in modal coordinates (see
    /// [`ModalForm`]): term `a` (the `a`-th contact sub-step `j`) has
    /// `L = W_{N-1-j}` and `R = ρ_jᵀ`; unused terms stay zero. With more
    /// contact terms than the rank `k` of `[W_0 … W_{N-1}]`, the compressed
    /// form `L = Q`, `R = Σ_j ρ_jᵀ B_{N-1-j}ᵀ` (rank `k`) is used instead.
    ///
    /// `ρ_j = J_j (C Φ^j) + Σ_{i<j} (J_j (C W_{j-1-i})) ρ_i`: `J_j` is
    /// `2 × 4` per plane, so the first term is two columns of `C Φ^j` per
    /// row (the `k_s, μ` rows of `C Φ^j` are unit rows), the coefficients
    /// `J_j (C W_l)` are `2p × 2p` products of constants, and the pair
    /// terms are accumulated in chunks of [`RHO_CHUNK`] rows held in
    /// registers, `b` and then the columns of `ρ_i` in order. The sums are
    /// those of the general products (`J_j` padded with the zeros of the
    /// other planes) term by term, so the result is the same to the bit.
    fn modal_jacobian(&mut self, values: &mut DMatrix<f64>) {
        let mut m = self.modal.take().expect("modal form");
        let n_sub = self.substeps;
        let np = self.planes.len();
        let w2 = 2 * np;
        let rank = w2 * n_sub;
        let (n, n_eta, ld) = (self.n, self.n_eta, m.rho_ld);
        self.contact_list.clear();
        self.contact_list.extend((0..n_sub).filter(|&j| self.contact_at[j]));
        let c = self.contact_list.len();
        for a in 0..c {
            let j = self.contact_list[a];
            // ρ_a = J_j (C Φ^j), columns a w2 .. (a + 1) w2
            let cp = m.cpow_t[j].as_slice();
            for q in 0..np {
                let touching = self.touching[j * np + q];
                for (r, f) in self.jf[j * np + q].iter().enumerate() {
                    let col = &mut m.rho[(a * w2 + 2 * q + r) * ld..(a * w2 + 2 * q + r + 1) * ld];
                    col.fill(0.0);
                    if touching {
                        let (cy, cx) = (&cp[2 * q * n_eta..], &cp[(2 * q + 1) * n_eta..]);
                        for ((o, y), x) in col[..n_eta].iter_mut().zip(cy).zip(cx) {
                            *o = f[0] * y + f[1] * x;
                        }
                        col[n_eta + 2 * q] = f[2];
                        col[n_eta + 2 * q + 1] = f[3];
                    }
                }
            }
            if a == 0 {
                continue;
            }
            // coef_b = J_j (C W_{j-1-i_b}) (w2 × w2), stored as [b][t][row]
            for b in 0..a {
                let cw = &m.cw[j - 1 - self.contact_list[b]];
                for t in 0..w2 {
                    for q in 0..np {
                        for r in 0..2 {
                            let f = &self.jf[j * np + q][r];
                            let v = if self.touching[j * np + q] {
                                f[0] * cw[(4 * q, t)]
                                    + f[1] * cw[(4 * q + 1, t)]
                                    + f[2] * cw[(4 * q + 2, t)]
                                    + f[3] * cw[(4 * q + 3, t)]
                            } else {
                                0.0
                            };
                            m.coef[(b * w2 + t) * w2 + 2 * q + r] = v;
                        }
                    }
                }
            }
            // ρ_a += Σ_b ρ_b coef_bᵀ, chunk by chunk of rows (one plane:
            // both columns of ρ_a in one pass)
            let (done, rest) = m.rho.split_at_mut(a * w2 * ld);
            let coef = &m.coef[..a * w2 * w2];
            if w2 == 2 {
                accumulate_pairs::<2>(done, &mut rest[..2 * ld], coef, w2, 0);
            } else {
                for k in 0..w2 {
                    accumulate_pairs::<1>(done, &mut rest[k * ld..(k + 1) * ld], coef, w2, k);
                }
            }
        }
        let k = m.q_basis.ncols();
        // only the pairs in use are written (`jacobian_pairs`), the others
        // are not read
        if n_sub > 1 && c * w2 > k {
            let vs = values.as_mut_slice();
            vs[..n * k].copy_from_slice(m.q_basis.as_slice());
            vs[rank * n..(rank + k) * n].fill(0.0);
            self.used_pairs = k;
            // R = Σ_a ρ_a B_{N-1-j_a}ᵀ as one product [ρ_0 … ρ_{c-1}] [B…ᵀ; …]
            for a in 0..c {
                let b = &m.b_coef[n_sub - 1 - self.contact_list[a]];
                for t in 0..w2 {
                    for col in 0..k {
                        m.bstack[(a * w2 + t, col)] = b[(col, t)];
                    }
                }
            }
            faer::linalg::matmul::matmul(
                faer::MatMut::from_column_major_slice_mut(&mut values.as_mut_slice()[rank * n..(rank + k) * n], n, k),
                faer::Accum::Add,
                faer::MatRef::from_column_major_slice_with_stride(&m.rho[..c * w2 * ld], n, c * w2, ld),
                faer::MatRef::from_column_major_slice_with_stride(m.bstack.as_slice(), c * w2, k, rank),
                1.0,
                faer::Par::Seq,
            );
        } else {
            self.used_pairs = c * w2;
            for a in 0..c {
                let j = self.contact_list[a];
                values.as_mut_slice()[a * w2 * n..(a + 1) * w2 * n].copy_from_slice(m.w[n_sub - 1 - j].as_slice());
                for t in 0..w2 {
                    let src = &m.rho[(a * w2 + t) * ld..(a * w2 + t) * ld + n];
                    values.column_mut(rank + a * w2 + t).copy_from_slice(src);
                }
            }
        }
        self.modal = Some(m);
    }

    /// `m ← blockdiag(Φ_h^l, I) m`, or `m ← powers[l]` if `m` is still the
    /// identity.
    #[cfg(test)]
    fn apply_power(&mut self, l: usize, started: &mut bool) {
        if l == 0 {
            return;
        }
        if *started {
            Faer::gemm(&mut self.tmp, false, 1.0, &self.powers[l], Op::N, &self.m, Op::N);
            std::mem::swap(&mut self.m, &mut self.tmp);
        } else {
            self.m.copy_from(&self.powers[l]);
            *started = true;
        }
    }

    /// `values ← Λ_N` in the low-rank form of the module docs. The terms
    /// `(Φ^{N-1-j} D_j) R_j` are stacked, `W = [W_1 … W_c]` (`n × c r`) and
    /// `R = [R_1; …; R_c]` (`c r × n`), and added as one product `W R`.
    ///
    /// The small products are plain loops over contiguous columns that sum
    /// in the order of nalgebra's `dot` and `gemv` (the previous kernels),
    /// term by term, so the Jacobian is the same to the bit: `Φ^l[J, :]` is
    /// read from its precomputed transpose, and the zero parameter rows of
    /// `D_j` are skipped (a zero term changes no sum).
    fn low_rank_product(&mut self, values: &mut DMatrix<f64>) {
        let n_sub = self.substeps;
        self.contact_list.clear();
        self.contact_list.extend((0..n_sub).filter(|&j| self.contact_at[j]));
        values.copy_from(&self.powers[n_sub]);
        let (n, n_eta) = (self.n, self.n_eta);
        let r = self.jac_columns.len();
        let c = self.contact_list.len();
        let ld = self.lr_rows.nrows();
        for a in 0..c {
            let j = self.contact_list[a];
            // R_j = Φ^j[J, :] + Σ_{i < j} (Φ^{j-1-i}[J, :] D_i) R_i
            let rows = self.lr_rows.as_mut_slice();
            for (row, src) in self.pow_rows[j].as_slice().chunks_exact(n).enumerate() {
                for (col, v) in src.iter().enumerate() {
                    rows[col * ld + a * r + row] = *v;
                }
            }
            // small_b = Φ^{j-1-i}[J, :] D_i (r × r), as [b][row][k]
            for b in 0..a {
                let i = self.contact_list[b];
                let (pr, d) = (self.pow_rows[j - 1 - i].as_slice(), self.d_pool[i].as_slice());
                for row in 0..r {
                    let p_row = &pr[row * n..row * n + n_eta];
                    for k in 0..r {
                        let mut acc = 0.0;
                        for (x, y) in p_row.iter().zip(&d[k * n..k * n + n_eta]) {
                            acc += x * y;
                        }
                        self.lr_small[(b * r + k) * r + row] = acc;
                    }
                }
            }
            // R_j[:, col] += Σ_{b, t} small_b[:, t] R_b[t, col], in the order
            // of b and then t (nalgebra's gemm of before, term by term)
            let small = &self.lr_small[..a * r * r];
            if r == 4 {
                pulp::Arch::new().dispatch(RowUpdate { rows, small, n, ld, a });
            } else {
                for col in 0..n {
                    let (done, rest) = rows[col * ld..col * ld + (a + 1) * r].split_at_mut(a * r);
                    for (row, dst) in rest.iter_mut().enumerate() {
                        let mut acc = *dst;
                        for (bt, v) in done.iter().enumerate() {
                            acc += small[bt * r + row] * v;
                        }
                        *dst = acc;
                    }
                }
            }
            // W_j = Φ^{N-1-j} D_j (n × r)
            let w = &mut self.lr_w.as_mut_slice()[a * r * n..(a + 1) * r * n];
            let d = self.d_pool[j].as_slice();
            for k in 0..r {
                let dk = &d[k * n..k * n + n_eta];
                mul_columns(
                    &mut w[k * n..(k + 1) * n],
                    &self.powers[n_sub - 1 - j],
                    dk,
                    &self.tail_cols,
                );
            }
        }
        if c == 0 {
            return;
        }
        let dst = faer::MatMut::from_column_major_slice_mut(values.as_mut_slice(), n, n);
        let w = faer::MatRef::from_column_major_slice(&self.lr_w.as_slice()[..n * c * r], n, c * r);
        let rows = faer::MatRef::from_column_major_slice_with_stride(self.lr_rows.as_slice(), c * r, n, ld);
        faer::linalg::matmul::matmul(dst, faer::Accum::Add, w, rows, 1.0, faer::Par::Seq);
    }

    /// `values ← Λ_N` as the chain of dense products
    /// `(Φ + D_j E_Jᵀ) ⋯` (the reference of the tests).
    #[cfg(test)]
    fn chain_product(&mut self, values: &mut DMatrix<f64>) {
        let mut started = false;
        let mut pending = 0;
        for j in 0..self.substeps {
            if !self.contact_at[j] {
                pending += 1;
                continue;
            }
            self.apply_power(pending, &mut started);
            pending = 0;
            // m ← (Φ_aug + D_j E_Jᵀ) m = Φ_aug m + D_j m[J, :]
            if started {
                for (r, &col) in self.jac_columns.iter().enumerate() {
                    self.rows.row_mut(r).copy_from(&self.m.row(col));
                }
                Faer::gemm(&mut self.tmp, false, 1.0, &self.powers[1], Op::N, &self.m, Op::N);
            } else {
                self.rows.fill(0.0);
                for (r, &col) in self.jac_columns.iter().enumerate() {
                    self.rows[(r, col)] = 1.0;
                }
                self.tmp.copy_from(&self.powers[1]);
                started = true;
            }
            Faer::gemm(&mut self.tmp, true, 1.0, &self.d_pool[j], Op::N, &self.rows, Op::N);
            std::mem::swap(&mut self.m, &mut self.tmp);
        }
        self.apply_power(pending, &mut started);
        if started {
            values.copy_from(&self.m);
        } else {
            values.copy_from(&self.base);
        }
    }
}

impl ProcessModel for RotorProcess {
    fn state_dim(&self) -> usize {
        self.n
    }

    fn jacobian_structure(&self) -> JacobianStructure {
        if let Some(m) = &self.modal {
            return JacobianStructure::BlockLowRank {
                base: Arc::clone(&m.base),
                rank: 2 * self.planes.len() * self.substeps,
            };
        }
        if self.substeps == 1 {
            JacobianStructure::BasePlusColumns {
                base: self.base.clone(),
                columns: self.jac_columns.clone(),
            }
        } else {
            JacobianStructure::Dense
        }
    }

    fn propagate(&mut self, step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        self.run(step, x);
        x_next.rows_mut(0, self.n_eta).copy_from(&self.eta);
        let n_eta = self.n_eta;
        x_next
            .rows_mut(n_eta, self.n - n_eta)
            .copy_from(&x.rows(n_eta, self.n - n_eta));
    }

    fn jacobian(&mut self, step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        // the cache holds `run` of the same step and the same bits of `x`
        // (OR of the XORs of the bits: one vectorised pass, no early exit)
        let same_bits = x.len() == self.cache_x.len()
            && x.as_slice()
                .iter()
                .zip(self.cache_x.as_slice())
                .fold(0u64, |acc, (a, b)| acc | (a.to_bits() ^ b.to_bits()))
                == 0;
        let cached = self.cache_step == Some(step) && same_bits;
        if !cached {
            let saved = self.contact_substeps;
            self.run(step, x);
            self.contact_substeps = saved;
        }
        if self.modal.is_some() {
            self.modal_jacobian(values);
            return;
        }
        if self.substeps == 1 {
            if self.contact_at[0] {
                values.copy_from(&self.d_pool[0]);
            } else {
                values.fill(0.0);
            }
            return;
        }
        self.low_rank_product(values);
    }

    /// Every path above writes all of `values` (the physical single step
    /// copies `D_0` or zeroes, the low-rank product starts from `Φ^N`),
    /// except that the modal one leaves the pairs after
    /// [`ProcessModel::jacobian_pairs`] as they were.
    fn jacobian_writes_all(&self) -> bool {
        true
    }

    /// The modal form's pairs in use: `k` (the compressed factor's width)
    /// when more sub-steps are in contact than it needs, otherwise 2 per
    /// plane and sub-step in contact; `None` in physical coordinates.
    fn jacobian_pairs(&self) -> Option<usize> {
        self.modal.as_ref().map(|_| self.used_pairs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotor_model::{TruthIntegrator, TruthSettings, presets};

    fn paper_rotor() -> Rotor {
        Rotor::new(presets::paper()).unwrap()
    }

    /// The reordered basis is a basis of the same block form: `Λ` zero off
    /// the new blocks, `T⁻¹ T = I` and `T Λ T⁻¹ = A` as closely as before,
    /// the same block sizes with every block larger than 1 × 1 first.
    #[test]
    fn coupled_first_keeps_the_decomposition() {
        let a = paper_rotor().state_matrix().clone();
        let bd = modal_basis(&a).unwrap();
        let p = coupled_first(bd.clone());
        let sizes = p.block_sizes();
        let singles = sizes.iter().position(|&b| b == 1).unwrap();
        assert!(sizes[singles..].iter().all(|&b| b == 1), "{sizes:?}");
        let (mut s0, mut s1) = (bd.block_sizes(), sizes.clone());
        s0.sort_unstable();
        s1.sort_unstable();
        assert_eq!(s0, s1);
        let n = a.nrows();
        let block = |i: usize| p.blocks.iter().position(|r| r.contains(&i)).unwrap();
        for i in 0..n {
            for j in 0..n {
                if block(i) != block(j) {
                    assert_eq!(p.lambda[(i, j)], 0.0, "({i}, {j})");
                }
            }
        }
        let eye = DMatrix::<f64>::identity(n, n);
        let (e0, e1) = ((&bd.t_inv * &bd.t - &eye).amax(), (&p.t_inv * &p.t - &eye).amax());
        assert!(e1 <= 2.0 * e0 + 1e-15, "T⁻¹ T - I: {e1:.2e} against {e0:.2e}");
        let back = |d: &rotor_model::BlockDiagonal| (&d.t * &d.lambda * &d.t_inv - &a).amax() / a.amax();
        let (r0, r1) = (back(&bd), back(&p));
        assert!(r1 <= 2.0 * r0 + 1e-15, "T Λ T⁻¹ - A: {r1:.2e} against {r0:.2e}");
    }

    /// `modal_basis` takes the looser bound on the paper rotor (fewer dense
    /// states, cond(T) within the growth bound; on the Zen 5 machine of
    /// session 16 no block larger than 2 × 2 at all) and keeps the default
    /// at 16 elements, where the looser basis's cond(T) is 1.4e3 against
    /// 172 (the docs of `modal_basis`). The groupings follow the rounding
    /// of faer's eigenvectors, which depends on the SIMD path faer takes.
    #[test]
    fn modal_basis_takes_the_looser_bound_where_it_pays() {
        let a = paper_rotor().state_matrix().clone();
        let (default, chosen) = (rotor_model::block_diagonalize(&a).unwrap(), modal_basis(&a).unwrap());
        assert!(dense_cost(&default) > 0, "default {:?}", default.block_sizes());
        assert!(
            dense_cost(&chosen) < dense_cost(&default),
            "chosen {:?}",
            chosen.block_sizes()
        );
        assert!(chosen.condition > default.condition, "the looser basis was taken");
        assert!(chosen.condition <= MODAL_CONDITION_GROWTH * default.condition);
        let a = Rotor::new(presets::paper_refined(2)).unwrap().state_matrix().clone();
        assert_eq!(a.nrows(), 136, "16 elements");
        let (default, chosen) = (rotor_model::block_diagonalize(&a).unwrap(), modal_basis(&a).unwrap());
        assert!(dense_cost(&default) > 0, "default {:?}", default.block_sizes());
        assert_eq!(chosen.block_sizes(), default.block_sizes());
        assert_eq!(chosen.condition.to_bits(), default.condition.to_bits());
    }

    fn settings(substeps: usize, hold: InputHold) -> EstimatorSettings {
        EstimatorSettings {
            substeps,
            input_hold: hold,
            ..EstimatorSettings::stabilised()
        }
    }

    /// A truth state in firm contact (penetration > 50 µm), with the true
    /// k_s = 1, μ = 0.2 appended, and its sample index.
    fn contact_state(rotor: &Rotor) -> (u64, DVector<f64>) {
        let mut sim = TruthIntegrator::new(rotor, TruthSettings::default()).unwrap();
        let plane = &rotor.config().contacts[0];
        for k in 660..800u64 {
            sim.advance_to(k as f64 * 1e-3);
            let m = sim.node_motion(plane.node);
            if m.y.hypot(m.x) > plane.clearance + 50e-6 {
                let eta = sim.state();
                let mut x = DVector::zeros(eta.len() + 2);
                x.rows_mut(0, eta.len()).copy_from(&eta);
                x[eta.len()] = 1.0;
                x[eta.len() + 1] = 0.2;
                return (k, x);
            }
        }
        panic!("no firm contact in the run-up");
    }

    /// Eq. (17) written out with the rotor's own ZOH model and input vector.
    #[test]
    fn one_step_is_paper_eq_17() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        let mut process = RotorProcess::new(&rotor, &settings(1, InputHold::Zoh)).unwrap();
        let mut next = DVector::zeros(x.len());
        process.propagate(k, &x, &mut next);
        let n_eta = rotor.n_states();
        let eta = x.rows(0, n_eta).into_owned();
        let t = k as f64 * 1e-3;
        let speed = &rotor.config().speed;
        let (omega, phi) = (speed.omega(t), speed.phi(t));
        let plane = &rotor.config().contacts[0];
        let f = contact_force(plane, rotor.node_motion(&eta, plane.node), omega, 1.0, 0.2);
        assert!(f.in_contact);
        let u = rotor.input_vector(omega, phi, [0.0, 0.0], &[[f.fy, f.fx]]);
        let d = rotor.discretize(1e-3).unwrap();
        let want = &d.phi * &eta + &d.gamma * u;
        let got = next.rows(0, n_eta).into_owned();
        assert!(
            (&got - &want).norm() <= 1e-12 * want.norm(),
            "{:e}",
            (&got - &want).norm() / want.norm()
        );
        assert_eq!((next[n_eta], next[n_eta + 1]), (1.0, 0.2));
    }

    fn assembled_jacobian(process: &mut RotorProcess, k: u64, x: &DVector<f64>) -> DMatrix<f64> {
        let n = x.len();
        match process.jacobian_structure() {
            JacobianStructure::Dense => {
                let mut j = DMatrix::zeros(n, n);
                process.jacobian(k, x, &mut j);
                j
            }
            JacobianStructure::BasePlusColumns { base, columns } => {
                let mut d = DMatrix::zeros(n, columns.len());
                process.jacobian(k, x, &mut d);
                let mut j = base.clone();
                for (c, &col) in columns.iter().enumerate() {
                    let mut dst = j.column_mut(col);
                    dst += d.column(c);
                }
                j
            }
            JacobianStructure::BlockLowRank { base, rank } => {
                // NaN where the model does not write: the pairs it reports
                // in use must be written whole, the others are not read
                let mut v = DMatrix::from_element(n, 2 * rank, f64::NAN);
                process.jacobian(k, x, &mut v);
                let pairs = process.jacobian_pairs().unwrap_or(rank);
                let mut j = DMatrix::zeros(n, n);
                crate::backend::assemble_block_low_rank(&base, &v, pairs, &mut j);
                j
            }
            JacobianStructure::SparseImplicit { .. } => unreachable!("RotorProcess declares no sparse step"),
        }
    }

    /// Worst relative column error of the analytic Jacobian against central
    /// differences of the whole sample map, asserting that the contact
    /// pattern does not change under the perturbations.
    fn fd_check(process: &mut RotorProcess, k: u64, x: &DVector<f64>) -> f64 {
        let n = x.len();
        let n_dof = process.n_mechanical() / 2;
        let mut next = DVector::zeros(n);
        let before = process.contact_substeps();
        process.propagate(k, x, &mut next);
        let contacts = process.contact_substeps() - before;
        assert!(contacts > 0);
        let jac = assembled_jacobian(process, k, x);
        let mut worst = 0.0f64;
        for col in 0..n {
            // Steps of 1e-10 m (rad) for displacements, and 1e-5 m/s
            // (rad/s) for rates: the map is linear in the rates except
            // through the later displacements, and the columns of the
            // rotation rates are small (|col| ~ 1e-2), so smaller steps
            // only add rounding noise (observed 2e-6 at 1e-7 m/s).
            let scale = if col < n_dof { 1e-3 } else { 1e2 };
            let delta = 1e-7 * scale;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[col] += delta;
            xm[col] -= delta;
            let (mut fp, mut fm) = (DVector::zeros(n), DVector::zeros(n));
            let c0 = process.contact_substeps();
            process.propagate(k, &xp, &mut fp);
            process.propagate(k, &xm, &mut fm);
            assert_eq!(process.contact_substeps() - c0, 2 * contacts, "contact pattern changed");
            let fd = (fp - fm) / (2.0 * delta);
            let an = jac.column(col);
            worst = worst.max((&fd - an).norm() / an.norm().max(1e-300));
        }
        worst
    }

    /// Central differences of the whole sample map (with the contact
    /// pattern unchanged by the perturbations) against the analytic
    /// Jacobian: the paper's single step, and the product of 20 sub-steps.
    #[test]
    fn jacobian_matches_finite_differences() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        for substeps in [1, 20] {
            let mut process = RotorProcess::new(&rotor, &settings(substeps, InputHold::CubicHermite)).unwrap();
            let worst = fd_check(&mut process, k, &x);
            println!("substeps {substeps}: worst relative column error {worst:e}");
            assert!(worst <= 1e-6, "substeps {substeps}: worst column error {worst:e}");
        }
    }

    /// The low-rank Λ of 20 sub-steps equals the chain of 20 dense
    /// products to rounding (1e-12 of the largest entry: both sum the same
    /// terms, in a different order).
    #[test]
    fn low_rank_product_equals_the_chain_of_products() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        let mut process = RotorProcess::new(&rotor, &settings(20, InputHold::CubicHermite)).unwrap();
        let n = x.len();
        let mut next = DVector::zeros(n);
        process.propagate(k, &x, &mut next);
        let in_contact = process.contact_at.iter().filter(|c| **c).count();
        assert!(in_contact >= 10, "{in_contact} contact sub-steps");
        let (mut fast, mut chain) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
        process.jacobian(k, &x, &mut fast);
        process.chain_product(&mut chain);
        let err = (&fast - &chain).amax() / chain.amax();
        assert!(err <= 1e-12, "relative difference {err:e}");
        assert!(
            (&fast - &process.base).amax() > 1e-3 * chain.amax(),
            "the contact terms matter"
        );
    }

    /// Two contact planes (here both at node 5, so their Jacobian columns
    /// for y5, x5 coincide and add): state 76, one (k_s, μ) pair per plane.
    #[test]
    fn two_planes_have_two_parameter_pairs_and_a_correct_jacobian() {
        let mut cfg = presets::paper();
        let mut second = cfg.contacts[0].clone();
        second.clearance = 1.6e-3;
        cfg.contacts.push(second);
        let rotor = Rotor::new(cfg).unwrap();
        let (k, x74) = contact_state(&paper_rotor());
        let mut x = DVector::zeros(76);
        x.rows_mut(0, 74).copy_from(&x74);
        x[74] = 0.5;
        x[75] = 0.1;
        // d5 = |(y5, x5)| exceeds both clearances.
        assert!(x[16].hypot(x[17]) > 1.6e-3 + 1e-6);
        for substeps in [1, 20] {
            let mut process = RotorProcess::new(&rotor, &settings(substeps, InputHold::CubicHermite)).unwrap();
            assert_eq!(process.state_dim(), 76);
            assert_eq!((process.parameter_index(0), process.parameter_index(1)), (72, 74));
            if let JacobianStructure::BasePlusColumns { columns, .. } = process.jacobian_structure() {
                assert_eq!(columns, vec![16, 17, 72, 73, 16, 17, 74, 75]);
            }
            let worst = fd_check(&mut process, k, &x);
            assert!(worst <= 1e-6, "substeps {substeps}: worst column error {worst:e}");
        }
    }

    /// Modal coordinates: one sample from `S⁻¹ ζ` equals `S⁻¹` of the
    /// physical sample, and the modal Jacobian equals `S⁻¹ F S` of the
    /// physical one (itself checked against finite differences above), for
    /// the paper's single step and for 20 sub-steps in contact.
    ///
    /// Tolerances: the modal `Φ_m` is the exponential of each block of `Λ`,
    /// the physical `Φ` that of the balanced `A`; for this stiff `A` the two
    /// exponentials differ by 4.4e-12 of the largest entry at 1 ms (5.4e-12
    /// at 50 µs), asserted 1e-11 (the round trip `S S⁻¹` alone is
    /// 1e-13, `cond(T) ε` with cond(T) ≈ 60). In contact the force
    /// (k_s times the rotor's stiffness, applied for the whole step)
    /// amplifies that difference in the state: measured 1.2e-10 of the
    /// largest mechanical entry at 1 ms, asserted 1e-9; the Jacobians
    /// differ by 4.4e-12, asserted 1e-11.
    #[test]
    fn modal_sample_and_jacobian_equal_the_physical_ones() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        for (substeps, hold) in [(1, InputHold::Zoh), (20, InputHold::CubicHermite)] {
            let phys_settings = settings(substeps, hold);
            let modal_settings = EstimatorSettings {
                coordinates: Coordinates::Modal,
                ..phys_settings.clone()
            };
            let mut phys = RotorProcess::new(&rotor, &phys_settings).unwrap();
            let mut modal = RotorProcess::new(&rotor, &modal_settings).unwrap();
            let phi_back = {
                let m = modal.modal.as_ref().unwrap();
                &m.t * m.phi.to_dense() * &m.t_inv
            };
            let err_phi = (&phi_back - &phys.phi).amax() / phys.phi.amax();
            let (cond, sizes) = modal.modal_blocks().map(|(c, s)| (c, s.to_vec())).unwrap();
            let rank_w = modal.modal.as_ref().unwrap().q_basis.ncols();
            if substeps > 1 {
                // the compressed factor is taken (2 terms per contact sub-step > rank_w)
                assert!(rank_w < 2 * substeps, "rank {rank_w}");
            }
            assert_eq!(sizes.iter().sum::<usize>(), 72);
            let n = x.len();
            let xm = modal.state_from_physical(&x);
            let back = modal.state_to_physical(&xm);
            let err_rt = (&back - &x).amax() / x.amax();
            println!("round trip {err_rt:.2e}");
            assert!(err_rt <= 1e-12, "S S⁻¹ = I: {err_rt:e}");
            let (mut next_p, mut next_m) = (DVector::zeros(n), DVector::zeros(n));
            let c0 = (phys.contact_substeps(), modal.contact_substeps());
            phys.propagate(k, &x, &mut next_p);
            modal.propagate(k, &xm, &mut next_m);
            assert_eq!(
                phys.contact_substeps() - c0.0,
                modal.contact_substeps() - c0.1,
                "same contact pattern"
            );
            let err_x = (modal.state_to_physical(&next_m) - &next_p).amax() / next_p.rows(0, 72).amax();
            let jp = assembled_jacobian(&mut phys, k, &x);
            let jm = assembled_jacobian(&mut modal, k, &xm);
            let mut s = DMatrix::identity(n, n);
            let mut s_inv = DMatrix::identity(n, n);
            let (t, t_inv) = modal.modal_basis().map(|(a, b)| (a.clone(), b.clone())).unwrap();
            s.view_mut((0, 0), (72, 72)).copy_from(&t);
            s_inv.view_mut((0, 0), (72, 72)).copy_from(&t_inv);
            // Compare in physical coordinates: S Jm S⁻¹ against Jp.
            let jm_phys = &s * &jm * &s_inv;
            let err_j = (&jm_phys - &jp).amax() / jp.amax();
            let contact = modal.contact_at.iter().filter(|c| **c).count();
            println!(
                "substeps {substeps}: cond(T) {cond:.1}, blocks {sizes:?}, rank of W {rank_w}, contact sub-steps {contact}: Φ {err_phi:.2e}, state {err_x:.2e}, Jacobian {err_j:.2e}"
            );
            if substeps > 1 {
                assert!(2 * contact > rank_w, "compressed form used");
            }
            assert!(err_phi <= 1e-11, "substeps {substeps}: Φ {err_phi:e}");
            assert!(err_x <= 1e-9, "substeps {substeps}: state {err_x:e}");
            assert!(err_j <= 1e-11, "substeps {substeps}: Jacobian {err_j:e}");
            assert!((&jp - DMatrix::identity(n, n)).amax() > 0.0);
        }
    }

    /// Without contact the product of the sub-step Jacobians is A_d.
    #[test]
    fn plane_motion_is_node_motion_to_the_bit() {
        let rotor = paper_rotor();
        let (_, x) = contact_state(&rotor);
        for coordinates in [Coordinates::Physical, Coordinates::Modal] {
            let s = EstimatorSettings {
                coordinates,
                ..settings(1, InputHold::Zoh)
            };
            let process = RotorProcess::new(&rotor, &s).unwrap();
            let x = process.state_from_physical(&x);
            let node = process.planes()[0].node;
            let (a, b) = (process.plane_motion(&x, 0), process.node_motion(&x, node));
            let bits = |m: NodeMotion| [m.y, m.x, m.vy, m.vx].map(f64::to_bits);
            assert_eq!(bits(a), bits(b), "{coordinates:?}");
            // the contact state: the node is beyond the clearance
            assert!(a.y.hypot(a.x) > process.planes()[0].clearance, "{coordinates:?}");
        }
    }

    #[test]
    fn jacobian_without_contact_is_a_d() {
        let rotor = paper_rotor();
        let mut process = RotorProcess::new(&rotor, &settings(20, InputHold::CubicHermite)).unwrap();
        let n = process.state_dim();
        let x = DVector::zeros(n);
        let mut next = DVector::zeros(n);
        process.propagate(3, &x, &mut next);
        let mut j = DMatrix::zeros(n, n);
        process.jacobian(3, &x, &mut j);
        let a_d = rotor.discretize(1e-3).unwrap().phi;
        let n_eta = rotor.n_states();
        let mut want = DMatrix::identity(n, n);
        want.view_mut((0, 0), (n_eta, n_eta)).copy_from(&a_d);
        let err = (&j - &want).norm() / want.norm();
        assert!(err <= 1e-10, "{err:e}");
    }

    /// Before the first contact, 20 Hermite sub-steps per 1 ms follow the
    /// truth integrator (10 µs) to the interpolation error of 50 µs steps;
    /// held (ZOH) sub-steps are much worse.
    #[test]
    fn substeps_before_contact_follow_the_truth_integrator() {
        let rotor = paper_rotor();
        let mut sim = TruthIntegrator::new(&rotor, TruthSettings::default()).unwrap();
        sim.advance_to(0.3);
        let truth = sim.state();
        let n_dof = rotor.n_dof();
        let mut errors = Vec::new();
        for hold in [InputHold::CubicHermite, InputHold::Zoh] {
            let mut process = RotorProcess::new(&rotor, &settings(20, hold)).unwrap();
            let n = process.state_dim();
            let mut x = DVector::zeros(n);
            let mut next = DVector::zeros(n);
            for k in 0..300 {
                process.propagate(k, &x, &mut next);
                std::mem::swap(&mut x, &mut next);
            }
            let d = x.rows(0, n_dof) - truth.rows(0, n_dof);
            errors.push(d.amax() / truth.rows(0, n_dof).amax());
        }
        println!(
            "relative error at 0.3 s: Hermite {:.2e}, ZOH {:.2e}",
            errors[0], errors[1]
        );
        assert!(errors[0] <= 1e-9, "Hermite sub-steps: {:e}", errors[0]);
        assert!(
            errors[1] >= 100.0 * errors[0],
            "ZOH {:e} vs Hermite {:e}",
            errors[1],
            errors[0]
        );
    }

    /// The reason for the sub-steps: in contact, the paper's single 1 ms
    /// step with the held contact force has a Jacobian with spectral radius
    /// above 1 (the model is unstable, READING.md), while the product of 20
    /// sub-steps of 50 µs is below 1.
    #[test]
    fn single_step_is_unstable_in_contact_substeps_are_not() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        let n_eta = rotor.n_states();
        let mut radius = Vec::new();
        for substeps in [1, 20] {
            let mut process = RotorProcess::new(&rotor, &settings(substeps, InputHold::Zoh)).unwrap();
            let n = process.state_dim();
            let mut next = DVector::zeros(n);
            process.propagate(k, &x, &mut next);
            let j = assembled_jacobian(&mut process, k, &x);
            // The mechanical block (the parameters have eigenvalue 1).
            let block = j.view((0, 0), (n_eta, n_eta)).into_owned();
            let r = block.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
            radius.push(r);
        }
        println!(
            "spectral radius in contact: 1 step {:.4}, 20 sub-steps {:.4}",
            radius[0], radius[1]
        );
        assert!(radius[0] > 1.0, "single step: spectral radius {}", radius[0]);
        assert!(radius[1] < 1.0, "20 sub-steps: spectral radius {}", radius[1]);
    }
}
