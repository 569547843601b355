//! Block diagonalisation of a real square matrix by a real, well-conditioned
//! similarity:
//!
//! ```text
//! A = T Λ T⁻¹,   Λ = blockdiag(Λ₁, …, Λ_p)    (exact zeros off the blocks)
//! e^(A h) = T blockdiag(e^(Λ₁h), …, e^(Λ_p h)) T⁻¹
//! ```
//!
//! Each block is a 1×1 (real eigenvalue), a 2×2 (complex pair a ± ib, basis
//! Re v, Im v) or a larger block that holds eigenvalues whose own
//! eigenvector basis would be ill-conditioned. For the rotor with
//! stiffness-proportional damping (α = 0.002 s), every bending mode above
//! 1/α = 500 rad/s is overdamped and its slow root −ω²α/2 + √((ω²α/2)² − ω²)
//! tends to −1/α: per plane a dozen (8 elements) to 250 (128 elements)
//! real eigenvalues within 1 of −500, down to 1e-8 apart. Their exact
//! eigenvectors are well-conditioned (the cluster block, decomposed alone,
//! has an eigenvector matrix of condition 1.000), but an eigensolver at the
//! scale of the whole A (max |entry| 5e8 at 128 elements, balanced) resolves
//! them only to ε‖A‖/gap, and its left and right vectors of the cluster come
//! out mixed differently, so their projectors look ill-conditioned. One level
//! keeps the cluster, with the nearly defective pairs of the modes near
//! critical damping, as one dense block (14 states per plane on the paper
//! rotor, 301 at 128 elements); the refinement (step 5) decomposes that
//! block again at its own scale, where the gaps are resolved
//! (`docs/blockdiag.md` has the numbers).
//!
//! Steps:
//!
//! 1. Split A into the diagonal blocks that do not couple (connected
//!    components of the pattern of A + Aᵀ: the two bending planes of a rotor
//!    without gyroscopic terms). Each is treated alone; T is block diagonal
//!    over them up to the permutation.
//! 2. Balance the component, Ab = D⁻¹ A D (exact powers of two, as LAPACK's
//!    gebal), and compute the real Schur-based eigenvectors of Ab, right and
//!    left (faer `evd_real`, LAPACK's packed real form).
//! 3. A unit is a real eigenvalue or a complex pair. Its spectral projector
//!    P = R (Lᵀ R)⁻¹ Lᵀ (R, L orthonormal bases of the right and left
//!    eigenvectors) has norm κ = ‖(Lᵀ R)⁻¹‖₂, the eigenvalue condition
//!    number. Units with κ > `max_condition` form one group; while the
//!    group's own projector norm exceeds the bound, the unit nearest to the
//!    group (eigenvalue distance) joins it. The group's right basis is an
//!    orthonormal basis of the orthogonal complement of the other units' left
//!    eigenvectors (its invariant subspace, accurate because those units are
//!    well-conditioned), its left basis likewise from the right eigenvectors.
//! 4. T (balanced) = [R of each unit | R of the group], T⁻¹ by LU,
//!    Λ = T⁻¹ Ab T; the off-block part of Λ is measured and set to zero.
//!    An off-block entry couples two blocks (and they are merged) if it is
//!    above `max_coupling` relative to the larger scale of the two blocks
//!    and above its own error bound: the rounding of T⁻¹ Ab T
//!    (γ_n |T⁻¹||Ab||T|, γ_n = 2nε) plus, from step 5, the error inherited
//!    from the level above.
//! 5. Refinement (`levels` > 0): every block larger than 2×2 is decomposed
//!    again by steps 2–5, Λ_b = W_b Λ_b' W_b⁻¹, on its own balanced Λ_b.
//!    T' = T blockdiag(W_b), Λ' = T'⁻¹ Ab T' is recomputed from Ab. The
//!    Λ_b that W_b diagonalises differs from the exact T⁻¹ Ab T block by
//!    the error bound E of its level, so couplings up to |W⁻¹| E |W| in Λ'
//!    were not resolved by that level either; they form the inherited bound.
//!    A step is taken for a block only if cond₁(W_b) ≤ `max_condition_level`,
//!    and the refinement is kept if it splits a block and cond(T') stays
//!    within `max_condition_t`.
//!
//! [`BlockDiagonal::residual`] and [`BlockDiagonal::condition`] report how
//! good the result is, and the function returns an error when the condition
//! exceeds its bound in [`BlockDiagSettings`].

use std::ops::Range;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
use nalgebra::{Complex, DMatrix};

use crate::ModelError;
use crate::discretize::balance;

/// Bounds of [`block_diagonalize_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockDiagSettings {
    /// Largest spectral-projector norm (eigenvalue condition number) of a
    /// 1×1 or 2×2 block; units above it join the dense group, which grows
    /// until its own projector norm is below it. > 1 (default: 3, chosen
    /// here: on the paper rotor, one level (`levels` = 0), 3 gives
    /// cond(T) = 61 and the cluster at −1/α as one 14×14 block per plane;
    /// 10 and 100 give cond(T) = 115 and 183 and the same accuracy within a
    /// factor of 3, `examples/block_diagonal.rs`).
    pub max_condition: f64,
    /// Largest accepted 1-norm condition number of the balanced T, > 1
    /// (default: 1e6).
    pub max_condition_t: f64,
    /// Blocks coupled in the computed T⁻¹AT by an entry larger than this,
    /// relative to the larger scale (max |entry|) of the two blocks, are
    /// merged into one block, so that the dropped off-block part is below it.
    /// Greater than 0 (default: 1e-12, chosen here: dropping a coupling ε between blocks
    /// changes e^(Λh) by at most about ε h, that is 1e-12 · |λ| h).
    pub max_coupling: f64,
    /// Refinement levels below the first decomposition: each block larger
    /// than 2×2 is block-diagonalised again at its own scale, recursively
    /// (see the module docs, step 5). 0 gives the single-level
    /// decomposition of earlier versions. At most 16 (default: 6, chosen
    /// here: the refined paper meshes use at most 3, `docs/blockdiag.md`).
    pub levels: usize,
    /// Largest 1-norm condition number of the basis W_b of one refinement
    /// step (Λ_b = W_b Λ_b' W_b⁻¹, balancing included); a step above it is
    /// not taken and the block stays as it is. > 1 (default: 1e3, chosen
    /// here: at 128 elements the first step splits only 77 of 301 states off
    /// the cluster block at cond(W_b) = 1.2e4, cond(T) 630 → 7.5e4, and the
    /// modal EKF's innovation covariance loses positive definiteness at step
    /// 3; every step on 8 … 64 elements has cond(W_b) ≤ 632,
    /// `docs/blockdiag.md`).
    pub max_condition_level: f64,
}

impl Default for BlockDiagSettings {
    fn default() -> Self {
        Self {
            max_condition: 3.0,
            max_condition_t: 1e6,
            max_coupling: 1e-12,
            levels: 6,
            max_condition_level: 1e3,
        }
    }
}

impl BlockDiagSettings {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.max_condition.is_finite() && self.max_condition > 1.0) {
            return Err(ModelError::bad(
                "max_condition",
                self.max_condition,
                "a finite number > 1",
            ));
        }
        if !(self.max_condition_t.is_finite() && self.max_condition_t > 1.0) {
            return Err(ModelError::bad(
                "max_condition_t",
                self.max_condition_t,
                "a finite number > 1",
            ));
        }
        if !(self.max_coupling.is_finite() && self.max_coupling > 0.0) {
            return Err(ModelError::bad(
                "max_coupling",
                self.max_coupling,
                "a finite number > 0",
            ));
        }
        if !(self.max_condition_level.is_finite() && self.max_condition_level > 1.0) {
            return Err(ModelError::bad(
                "max_condition_level",
                self.max_condition_level,
                "a finite number > 1",
            ));
        }
        if self.levels > 16 {
            return Err(ModelError::bad("levels", self.levels, "an integer in 0..=16"));
        }
        Ok(())
    }
}

/// A = T Λ T⁻¹ with Λ block diagonal (see the module docs).
#[derive(Debug, Clone)]
pub struct BlockDiagonal {
    /// The basis: physical = T z (n×n).
    pub t: DMatrix<f64>,
    /// T⁻¹ (n×n).
    pub t_inv: DMatrix<f64>,
    /// Λ = T⁻¹ A T with exact zeros off the blocks (n×n).
    pub lambda: DMatrix<f64>,
    /// The diagonal blocks of Λ, contiguous, in order, covering 0..n.
    pub blocks: Vec<Range<usize>>,
    /// Eigenvalues of each block (as computed by the eigensolver, for
    /// information).
    pub eigenvalues: Vec<Vec<Complex<f64>>>,
    /// 1-norm condition number ‖T_b‖₁‖T_b⁻¹‖₁ of the balanced basis
    /// T_b = D⁻¹ T (largest over the decoupled components). The physical T
    /// also carries the exact power-of-two scaling D, which costs no
    /// rounding.
    pub condition: f64,
    /// Largest dropped off-block entry of the computed T⁻¹ A T, relative to
    /// the larger scale (max |entry|) of the two blocks it couples: at most
    /// [`BlockDiagSettings::max_coupling`], or larger where the entry is below
    /// its error bound (module docs, step 4; paper rotor 1.4e-12, 128
    /// elements 3.6e-12, against 5e-16 relative to max |Λ|).
    pub residual: f64,
    /// max|off-block part of T⁻¹ A T| / max|T⁻¹ A T|: the dropped part
    /// relative to the whole spectrum.
    pub residual_global: f64,
}

impl BlockDiagonal {
    /// Sizes of the blocks.
    pub fn block_sizes(&self) -> Vec<usize> {
        self.blocks.iter().map(|b| b.len()).collect()
    }

    /// Size of the largest block.
    pub fn max_block(&self) -> usize {
        self.blocks.iter().map(|b| b.len()).max().unwrap_or(0)
    }
}

/// [`block_diagonalize_with`] with the default bounds.
pub fn block_diagonalize(a: &DMatrix<f64>) -> Result<BlockDiagonal, ModelError> {
    block_diagonalize_with(a, &BlockDiagSettings::default())
}

/// Block diagonalisation of a real square matrix (see the module docs).
///
/// # Errors
/// A non-square or non-finite A, an eigensolver failure, or a result whose
/// basis condition exceeds the bound of `settings`.
pub fn block_diagonalize_with(a: &DMatrix<f64>, settings: &BlockDiagSettings) -> Result<BlockDiagonal, ModelError> {
    settings.validate()?;
    let n = a.nrows();
    if a.ncols() != n {
        return Err(ModelError::Dimension {
            what: "matrix to block-diagonalise (columns)",
            expected: n,
            got: a.ncols(),
        });
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::Numerical(
            "matrix to block-diagonalise is not finite".into(),
        ));
    }
    let mut t = DMatrix::zeros(n, n);
    let mut t_inv = DMatrix::zeros(n, n);
    let mut lambda = DMatrix::zeros(n, n);
    let mut blocks = Vec::new();
    let mut eigenvalues = Vec::new();
    let (mut condition, mut residual, mut off_max, mut lam_max) = (1.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut col = 0;
    for idx in crate::linear::coupled_blocks(a) {
        let nc = idx.len();
        let ac = DMatrix::from_fn(nc, nc, |i, j| a[(idx[i], idx[j])]);
        let part = component(&ac, settings, 0)?;
        condition = condition.max(part.condition);
        residual = residual.max(part.residual);
        for i in 0..nc {
            for j in 0..nc {
                let v = part.lambda_full[(i, j)].abs();
                lam_max = lam_max.max(v);
                if part.block_of[i] != part.block_of[j] {
                    off_max = off_max.max(v);
                }
            }
        }
        for (r, ev) in part.blocks.iter().zip(part.eigenvalues) {
            blocks.push(r.start + col..r.end + col);
            eigenvalues.push(ev);
        }
        for i in 0..nc {
            for j in 0..nc {
                // physical = D T_b z, z = T_b⁻¹ D⁻¹ physical
                t[(idx[i], col + j)] = part.d[i] * part.t[(i, j)];
                t_inv[(col + i, idx[j])] = part.t_inv[(i, j)] / part.d[j];
                if part.block_of[i] == part.block_of[j] {
                    lambda[(col + i, col + j)] = part.lambda_full[(i, j)];
                }
            }
        }
        col += nc;
    }
    let residual_global = if lam_max > 0.0 { off_max / lam_max } else { 0.0 };
    if condition.is_nan() || condition > settings.max_condition_t {
        return Err(ModelError::Numerical(format!(
            "block diagonalisation: condition number of T {condition:.3e} exceeds {:.3e}",
            settings.max_condition_t
        )));
    }
    Ok(BlockDiagonal {
        t,
        t_inv,
        lambda,
        blocks,
        eigenvalues,
        condition,
        residual,
        residual_global,
    })
}

/// One decoupled component, in balanced coordinates.
struct Component {
    d: Vec<f64>,
    t: DMatrix<f64>,
    t_inv: DMatrix<f64>,
    /// T⁻¹ Ab T before the off-block part is dropped.
    lambda_full: DMatrix<f64>,
    blocks: Vec<Range<usize>>,
    block_of: Vec<usize>,
    eigenvalues: Vec<Vec<Complex<f64>>>,
    condition: f64,
    residual: f64,
    /// Entrywise bound of the error of `lambda_full`: the rounding of
    /// T⁻¹ Ab T and what T inherits from the levels above. Off-block entries
    /// below it are not resolved couplings and are dropped.
    floor: DMatrix<f64>,
}

/// A real eigenvalue (columns `start..start+1`) or a complex pair
/// (`start..start+2`) of the packed eigenvector matrices.
#[derive(Debug, Clone)]
struct Unit {
    cols: Range<usize>,
    lambda: Complex<f64>,
}

fn component(ac: &DMatrix<f64>, settings: &BlockDiagSettings, depth: usize) -> Result<Component, ModelError> {
    let n = ac.nrows();
    let mut ab = ac.clone();
    let d = balance(&mut ab);
    let (s_re, s_im, ul, ur) = real_evd(&ab)?;
    let mut units = Vec::new();
    let mut j = 0;
    while j < n {
        if s_im[j] == 0.0 || j + 1 == n {
            units.push(Unit {
                cols: j..j + 1,
                lambda: Complex::new(s_re[j], 0.0),
            });
            j += 1;
        } else {
            units.push(Unit {
                cols: j..j + 2,
                lambda: Complex::new(s_re[j], s_im[j].abs()),
            });
            j += 2;
        }
    }
    let cols_of = |m: &DMatrix<f64>, u: &Unit| m.columns(u.cols.start, u.cols.len()).into_owned();
    // a pair whose Re v and Im v are nearly parallel (a nearly defective
    // pair) has no well-conditioned real 2×2 block: its κ is the larger of
    // the projector norm and the inverse column condition of [Re v, Im v]
    let kappa: Vec<f64> = units
        .iter()
        .map(|u| {
            let (r, l) = (cols_of(&ur, u), cols_of(&ul, u));
            projector_norm(&orthonormal(&r), &orthonormal(&l))
                .max(column_condition(&r))
                .max(column_condition(&l))
        })
        .collect();
    let mut in_group: Vec<bool> = kappa
        .iter()
        .map(|&k| k.is_nan() || k > settings.max_condition)
        .collect();
    // grow the group until its own projector is well-conditioned
    let mut group_basis = None;
    if in_group.iter().any(|&g| g) {
        loop {
            let (r, l) = group_bases(&ur, &ul, &units, &in_group)?;
            let k = projector_norm(&r, &l);
            if k <= settings.max_condition {
                group_basis = Some(r);
                break;
            }
            // the unit nearest to the group joins it
            let next = (0..units.len()).filter(|&i| !in_group[i]).min_by(|&i, &j| {
                let dist = |u: usize| {
                    (0..units.len())
                        .filter(|&g| in_group[g])
                        .map(|g| (units[g].lambda - units[u].lambda).norm())
                        .fold(f64::INFINITY, f64::min)
                };
                dist(i).total_cmp(&dist(j))
            });
            match next {
                Some(i) => in_group[i] = true,
                None => {
                    // everything is one block: the identity basis
                    group_basis = Some(DMatrix::identity(n, n));
                    break;
                }
            }
        }
    }
    let mut t = DMatrix::zeros(n, n);
    let mut blocks = Vec::new();
    let mut eigenvalues = Vec::new();
    let mut c = 0;
    let ev_of = |u: &Unit| -> Vec<Complex<f64>> {
        if u.cols.len() == 1 {
            vec![u.lambda]
        } else {
            vec![u.lambda, u.lambda.conj()]
        }
    };
    for (u, &g) in units.iter().zip(&in_group) {
        if g {
            continue;
        }
        let r = orthonormal(&cols_of(&ur, u));
        t.columns_mut(c, r.ncols()).copy_from(&r);
        blocks.push(c..c + r.ncols());
        eigenvalues.push(ev_of(u));
        c += r.ncols();
    }
    if let Some(r) = group_basis {
        t.columns_mut(c, r.ncols()).copy_from(&r);
        blocks.push(c..c + r.ncols());
        eigenvalues.push(
            units
                .iter()
                .zip(&in_group)
                .filter(|(_, g)| **g)
                .flat_map(|(u, _)| ev_of(u))
                .collect(),
        );
        c += r.ncols();
    }
    if c != n {
        return Err(ModelError::Numerical(format!(
            "block diagonalisation: basis has {c} columns for a {n}×{n} component"
        )));
    }
    let part = finish(d, t, &ab, &blocks, &eigenvalues, None, settings)?;
    if depth >= settings.levels {
        return Ok(part);
    }
    refine(part, &ab, settings, depth)
}

/// T⁻¹ by LU, Λ = T⁻¹ Ab T, the blocks that Λ still couples merged, and
/// T, T⁻¹, Λ reordered so that each merged group is contiguous. `inherited`
/// bounds the error that T carries from the level above (see [`refine`]).
fn finish(
    d: Vec<f64>,
    t: DMatrix<f64>,
    ab: &DMatrix<f64>,
    blocks: &[Range<usize>],
    eigenvalues: &[Vec<Complex<f64>>],
    inherited: Option<DMatrix<f64>>,
    settings: &BlockDiagSettings,
) -> Result<Component, ModelError> {
    let n = t.nrows();
    let t_inv = t
        .clone()
        .lu()
        .try_inverse()
        .ok_or_else(|| ModelError::Numerical("block diagonalisation: singular basis T".into()))?;
    let lambda_full = &t_inv * ab * &t;
    let condition = norm1(&t) * norm1(&t_inv);
    // the rounding bound of each computed entry of T⁻¹ Ab T: |fl(XY) − XY|
    // ≤ γ_n |X||Y| for each of the two products, γ_n = nε/(1 − nε) (Higham,
    // Accuracy and Stability, Lemma 3.5); an entry below it is not a
    // coupling the products can resolve
    // (with `levels` = 0 no floor: the single-level rule of earlier versions)
    let gamma = 2.0 * n as f64 * f64::EPSILON / (1.0 - n as f64 * f64::EPSILON);
    let mut floor = if settings.levels == 0 {
        DMatrix::zeros(n, n)
    } else {
        (t_inv.abs() * ab.abs() * t.abs()) * gamma
    };
    if let Some(e) = inherited {
        floor += e;
    }
    // merge the blocks that the computed T⁻¹AT still couples
    let (merged, residual) = merge_coupled(&lambda_full, &floor, blocks, settings.max_coupling);
    // (plain loops: a nested `flat_map` over `Range`s compiles, in release, to
    // a branch on the unused half of an `Option<Range>` that valgrind reports
    // as a conditional jump on uninitialised stack memory — c_host_valgrind)
    let mut order: Vec<usize> = Vec::with_capacity(n);
    for g in &merged {
        for &b in g {
            order.extend(blocks[b].clone());
        }
    }
    let t = DMatrix::from_fn(n, n, |i, j| t[(i, order[j])]);
    let t_inv = DMatrix::from_fn(n, n, |i, j| t_inv[(order[i], j)]);
    let lambda_full = DMatrix::from_fn(n, n, |i, j| lambda_full[(order[i], order[j])]);
    let floor = DMatrix::from_fn(n, n, |i, j| floor[(order[i], order[j])]);
    let mut new_blocks = Vec::new();
    let mut new_eigenvalues = Vec::new();
    let mut block_of = vec![0; n];
    let mut c = 0;
    for g in &merged {
        let len: usize = g.iter().map(|&b| blocks[b].len()).sum();
        block_of[c..c + len].fill(new_blocks.len());
        new_blocks.push(c..c + len);
        new_eigenvalues.push(g.iter().flat_map(|&b| eigenvalues[b].iter().copied()).collect());
        c += len;
    }
    Ok(Component {
        d,
        t,
        t_inv,
        lambda_full,
        blocks: new_blocks,
        block_of,
        eigenvalues: new_eigenvalues,
        condition,
        residual,
        floor,
    })
}

/// 1-norm of a matrix.
fn norm1(m: &DMatrix<f64>) -> f64 {
    m.abs().row_sum().max()
}

/// The next level: every block of `part` larger than 2×2 is decomposed
/// again, on its own Λ_b (balanced and at its own scale, where the gaps of a
/// cluster relative to ‖Λ_b‖ are far larger than relative to ‖Ab‖, so that
/// the eigensolver resolves eigenvectors it could not resolve in Ab), with
/// the same bounds and recursively. With Λ_b = W_b Λ_b' W_b⁻¹ the basis is
/// T' = T blockdiag(W_b); Λ' = T'⁻¹ Ab T' is recomputed from Ab (not
/// composed), and blocks it still couples above `max_coupling` are merged
/// back. The refinement is kept only if it splits a block and cond₁(T')
/// stays within `max_condition_t`; otherwise `part` is returned unchanged.
fn refine(
    part: Component,
    ab: &DMatrix<f64>,
    settings: &BlockDiagSettings,
    depth: usize,
) -> Result<Component, ModelError> {
    let n = part.t.nrows();
    let mut w = DMatrix::<f64>::zeros(n, n);
    let mut w_inv = DMatrix::<f64>::zeros(n, n);
    let mut own = DMatrix::<f64>::zeros(n, n);
    let mut blocks = Vec::new();
    let mut eigenvalues = Vec::new();
    let mut split = false;
    for (r, ev) in part.blocks.iter().zip(&part.eigenvalues) {
        let nb = r.len();
        let sub = if nb > 2 {
            let lb = part.lambda_full.view((r.start, r.start), (nb, nb)).into_owned();
            // a block the eigensolver or the bounds refuse stays as it is
            component(&lb, settings, depth + 1).ok().filter(|c| {
                let wb = DMatrix::from_fn(nb, nb, |i, j| c.d[i] * c.t[(i, j)]);
                let wb_inv = DMatrix::from_fn(nb, nb, |i, j| c.t_inv[(i, j)] / c.d[j]);
                c.blocks.len() > 1 && norm1(&wb) * norm1(&wb_inv) <= settings.max_condition_level
            })
        } else {
            None
        };
        match sub {
            Some(c) => {
                split = true;
                // Λ_b = D_c T_c Λ_c T_c⁻¹ D_c⁻¹
                let wb = DMatrix::from_fn(nb, nb, |i, j| c.d[i] * c.t[(i, j)]);
                let wb_inv = DMatrix::from_fn(nb, nb, |i, j| c.t_inv[(i, j)] / c.d[j]);
                w.view_mut((r.start, r.start), (nb, nb)).copy_from(&wb);
                w_inv.view_mut((r.start, r.start), (nb, nb)).copy_from(&wb_inv);
                own.view_mut((r.start, r.start), (nb, nb)).copy_from(&c.floor);
                for (cb, cev) in c.blocks.iter().zip(c.eigenvalues) {
                    blocks.push(cb.start + r.start..cb.end + r.start);
                    eigenvalues.push(cev);
                }
            }
            None => {
                w.view_mut((r.start, r.start), (nb, nb)).fill_with_identity();
                w_inv.view_mut((r.start, r.start), (nb, nb)).fill_with_identity();
                blocks.push(r.clone());
                eigenvalues.push(ev.clone());
            }
        }
    }
    if !split {
        return Ok(part);
    }
    // W was computed from the Λ of this level, which differs from the exact
    // T⁻¹ Ab T by up to `part.floor`: in the new basis that error is bounded
    // by |W⁻¹| floor |W|, plus the error of W as a diagonaliser of Λ_b (the
    // sub-level's own floor). Entries of T'⁻¹ Ab T' below it are couplings
    // that this level's Λ could not resolve either, and are dropped.
    let inherited = w_inv.abs() * &part.floor * w.abs() + own;
    let t = &part.t * w;
    let refined = finish(part.d.clone(), t, ab, &blocks, &eigenvalues, Some(inherited), settings)?;
    let accepted = refined.blocks.len() > part.blocks.len() && refined.condition <= settings.max_condition_t;
    Ok(if accepted { refined } else { part })
}

/// Groups of blocks (connected by off-block entries above `tol` relative to
/// the larger scale of the two blocks and above their rounding bound
/// `floor`), each group in increasing order and
/// the groups ordered by their first block; and the largest relative
/// off-block entry left between groups.
fn merge_coupled(
    lam: &DMatrix<f64>,
    floor: &DMatrix<f64>,
    blocks: &[Range<usize>],
    tol: f64,
) -> (Vec<Vec<usize>>, f64) {
    let n = lam.nrows();
    let mut block_of = vec![0; n];
    for (b, r) in blocks.iter().enumerate() {
        for i in r.clone() {
            block_of[i] = b;
        }
    }
    let scale: Vec<f64> = blocks
        .iter()
        .map(|r| {
            let mut m = 0.0f64;
            for i in r.clone() {
                for j in r.clone() {
                    m = m.max(lam[(i, j)].abs());
                }
            }
            m
        })
        .collect();
    let mut parent: Vec<usize> = (0..blocks.len()).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let rel = |i: usize, j: usize| {
        let s = scale[block_of[i]].max(scale[block_of[j]]);
        if s > 0.0 {
            lam[(i, j)].abs() / s
        } else {
            lam[(i, j)].abs()
        }
    };
    for i in 0..n {
        for j in 0..n {
            if block_of[i] != block_of[j] && rel(i, j) > tol && lam[(i, j)].abs() > floor[(i, j)] {
                let (ri, rj) = (root(&mut parent, block_of[i]), root(&mut parent, block_of[j]));
                if ri != rj {
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut group_of_root = vec![usize::MAX; blocks.len()];
    for b in 0..blocks.len() {
        let r = root(&mut parent, b);
        if group_of_root[r] == usize::MAX {
            group_of_root[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[group_of_root[r]].push(b);
    }
    let mut group_of_block = vec![0; blocks.len()];
    for (g, members) in groups.iter().enumerate() {
        for &b in members {
            group_of_block[b] = g;
        }
    }
    let mut left = 0.0f64;
    for i in 0..n {
        for j in 0..n {
            if group_of_block[block_of[i]] != group_of_block[block_of[j]] {
                left = left.max(rel(i, j));
            }
        }
    }
    (groups, left)
}

/// Eigenvalues (re, im) and the packed real left and right eigenvectors.
/// (Re λ, Im λ, left, right) of [`real_evd`].
type RealEvd = (Vec<f64>, Vec<f64>, DMatrix<f64>, DMatrix<f64>);

fn real_evd(ab: &DMatrix<f64>) -> Result<RealEvd, ModelError> {
    let n = ab.nrows();
    let fa = faer::Mat::<f64>::from_fn(n, n, |i, j| ab[(i, j)]);
    let mut s_re = faer::diag::Diag::<f64>::zeros(n);
    let mut s_im = faer::diag::Diag::<f64>::zeros(n);
    let mut ul = faer::Mat::<f64>::zeros(n, n);
    let mut ur = faer::Mat::<f64>::zeros(n, n);
    let par = faer::Par::Seq;
    let mut mem = MemBuffer::new(evd::evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        ComputeEigenvectors::Yes,
        par,
        Default::default(),
    ));
    evd::evd_real(
        fa.as_ref(),
        s_re.as_mut(),
        s_im.as_mut(),
        Some(ul.as_mut()),
        Some(ur.as_mut()),
        par,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .map_err(|e| ModelError::Numerical(format!("eigendecomposition: {e:?}")))?;
    let re = (0..n).map(|i| s_re[i]).collect();
    let im = (0..n).map(|i| s_im[i]).collect();
    let to_na = |m: &faer::Mat<f64>| DMatrix::from_fn(n, n, |i, j| m[(i, j)]);
    Ok((re, im, to_na(&ul), to_na(&ur)))
}

/// An orthonormal basis of the columns (thin QR; the columns are assumed
/// independent).
fn orthonormal(x: &DMatrix<f64>) -> DMatrix<f64> {
    x.clone().qr().q()
}

/// σ_max/σ_min of the columns, each scaled to unit length (1 for a single
/// column).
fn column_condition(x: &DMatrix<f64>) -> f64 {
    if x.ncols() < 2 {
        return 1.0;
    }
    let x = DMatrix::from_columns(&x.column_iter().map(|c| c / c.norm()).collect::<Vec<_>>());
    let s = x.singular_values();
    let (lo, hi) = (s.min(), s.max());
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// ‖R (Lᵀ R)⁻¹ Lᵀ‖₂ = ‖(Lᵀ R)⁻¹‖₂ = 1/σ_min(Lᵀ R) for orthonormal R, L.
fn projector_norm(r: &DMatrix<f64>, l: &DMatrix<f64>) -> f64 {
    let m = l.transpose() * r;
    let s = m.singular_values();
    let smin = s.iter().copied().fold(f64::INFINITY, f64::min);
    if smin > 0.0 { 1.0 / smin } else { f64::INFINITY }
}

/// Right and left orthonormal bases of the group's invariant subspaces: the
/// orthogonal complements of the other units' left (for the right basis)
/// and right (for the left basis) eigenvectors.
fn group_bases(
    ur: &DMatrix<f64>,
    ul: &DMatrix<f64>,
    units: &[Unit],
    in_group: &[bool],
) -> Result<(DMatrix<f64>, DMatrix<f64>), ModelError> {
    let n = ur.nrows();
    let others: Vec<usize> = units
        .iter()
        .zip(in_group)
        .filter(|(_, g)| !**g)
        .flat_map(|(u, _)| u.cols.clone())
        .collect();
    let b = n - others.len();
    let complement = |m: &DMatrix<f64>| -> DMatrix<f64> {
        if others.is_empty() {
            return DMatrix::identity(n, n);
        }
        let x = DMatrix::from_fn(n, others.len(), |i, j| m[(i, others[j])]);
        // normalise the columns (units of very different length)
        let x = DMatrix::from_columns(&x.column_iter().map(|c| c / c.norm()).collect::<Vec<_>>());
        // U spans the range of x; the eigenvectors of U Uᵀ with the b
        // smallest eigenvalues (0 in exact arithmetic) span its complement
        let u = x.svd(true, false).u.expect("requested U");
        let eig = (&u * u.transpose()).symmetric_eigen();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
        DMatrix::from_columns(
            &order[..b]
                .iter()
                .map(|&i| eig.eigenvectors.column(i))
                .collect::<Vec<_>>(),
        )
    };
    let r = complement(ul);
    let l = complement(ur);
    if r.ncols() != b || l.ncols() != b {
        return Err(ModelError::Numerical(format!(
            "block diagonalisation: group basis of {} columns, expected {b}",
            r.ncols()
        )));
    }
    Ok((r, l))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Rotor, discretize_polynomial, presets};

    /// max |x − y| over the entries.
    fn max_diff(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
        (x - y).abs().max()
    }

    /// Checks a decomposition of A against A and against e^(A h) from the
    /// block-matrix exponential, in the block coordinates z (where every
    /// quantity is O(1) per unit of |λ|; physical entries mix m, rad, m/s).
    fn check(a: &DMatrix<f64>, bd: &BlockDiagonal, h: f64, tol_lambda: f64, tol_phi: f64) {
        let n = a.nrows();
        // the blocks are contiguous and cover 0..n
        let mut next = 0;
        for r in &bd.blocks {
            assert_eq!(r.start, next);
            next = r.end;
        }
        assert_eq!(next, n);
        // exact zeros off the blocks
        let mut block_of = vec![0; n];
        for (b, r) in bd.blocks.iter().enumerate() {
            for i in r.clone() {
                block_of[i] = b;
            }
        }
        for i in 0..n {
            for j in 0..n {
                if block_of[i] != block_of[j] {
                    assert_eq!(bd.lambda[(i, j)], 0.0, "({i}, {j})");
                }
            }
        }
        let eye = DMatrix::<f64>::identity(n, n);
        let inv_err = max_diff(&(&bd.t_inv * &bd.t), &eye);
        assert!(inv_err < 1e-12, "T⁻¹ T − I: {inv_err:e}");
        let lam = &bd.t_inv * a * &bd.t;
        let lam_err = max_diff(&lam, &bd.lambda) / bd.lambda.abs().max();
        assert!(lam_err < tol_lambda, "T⁻¹ A T − Λ: {lam_err:e}");
        let mut e = DMatrix::zeros(n, n);
        for r in &bd.blocks {
            let lb = bd.lambda.view((r.start, r.start), (r.len(), r.len())) * h;
            e.view_mut((r.start, r.start), (r.len(), r.len())).copy_from(&lb.exp());
        }
        let (phi, _) = discretize_polynomial(a, &DMatrix::zeros(n, 0), h, 0).unwrap();
        let phi_err = max_diff(&(&bd.t_inv * &phi * &bd.t), &e);
        assert!(phi_err < tol_phi, "T⁻¹ Φ T − blockdiag(e^(Λ_b h)): {phi_err:e}");
    }

    /// The paper rotor's 72×72 A, one level (`levels` = 0, the
    /// decomposition of earlier versions): two planes, one 14×14 block per
    /// plane that holds the ill-conditioned part of the spectrum, among it
    /// the slow overdamped roots near −1/α = −500 1/s, cond(T) about 61.
    /// Measured: T⁻¹AT − Λ 6e-16 of max|Λ|, Φ 4e-14 (asserted with margin).
    #[test]
    fn paper_rotor_one_level() {
        let rotor = Rotor::new(presets::paper()).unwrap();
        let a = rotor.state_matrix();
        let settings = BlockDiagSettings {
            levels: 0,
            ..Default::default()
        };
        let bd = block_diagonalize_with(a, &settings).unwrap();
        check(a, &bd, 1e-5, 1e-14, 1e-12);
        assert!(bd.condition < 200.0, "cond(T) {}", bd.condition);
        assert!(bd.residual <= 1e-12);
        let mut sizes = bd.block_sizes();
        sizes.sort_unstable();
        assert_eq!(sizes.iter().sum::<usize>(), 72);
        assert_eq!(sizes.last(), Some(&14), "{sizes:?}");
        // the dense blocks hold the slow roots near −1/α
        let big: Vec<_> = bd.eigenvalues.iter().filter(|e| e.len() == 14).collect();
        assert_eq!(big.len(), 2);
        for ev in big {
            assert!(slow_roots(ev, -528.0) >= 4, "{ev:?}");
        }
    }

    /// Real eigenvalues in (lo, −500): slow overdamped roots.
    fn slow_roots(ev: &[Complex<f64>], lo: f64) -> usize {
        ev.iter().filter(|l| l.im == 0.0 && l.re > lo && l.re < -500.0).count()
    }

    /// The paper rotor with the refinement (default): the 14×14 block of
    /// each plane splits; its slow roots nearest −1/α leave the large blocks,
    /// and what stays dense is the nearly defective part (real parts −3.0e4 …
    /// −514, pairs up to 3.8e3 i). How far that part splits depends on the
    /// rounding of the eigenvectors, which faer computes with the SIMD
    /// instructions it finds at run time: measured 9 + 10 states, cond(T) 137,
    /// on an Intel Xeon with AVX-512, and 3 + 5 + 10 states, cond(T) 223, on
    /// an AMD EPYC with AVX2 (residual 1.4e-12 resp. 7.0e-12, above
    /// `max_coupling` only where the entry is below its error bound). So the
    /// test asserts what both share and what the modal step and the EKF rely
    /// on — at most 10 states per block, at most 19 states in dense blocks
    /// (2 × 14 before the refinement), cond(T) < 300, no crowded root in a
    /// block of more than 3 — not the exact partition.
    #[test]
    fn paper_rotor() {
        let rotor = Rotor::new(presets::paper()).unwrap();
        let a = rotor.state_matrix();
        let bd = block_diagonalize(a).unwrap();
        check(a, &bd, 1e-5, 1e-14, 1e-12);
        assert!(bd.condition < 300.0, "cond(T) {}", bd.condition);
        assert!(bd.residual_global <= 1e-15, "{}", bd.residual_global);
        let mut sizes = bd.block_sizes();
        sizes.sort_unstable();
        assert_eq!(sizes.iter().sum::<usize>(), 72);
        assert!(sizes.last().is_some_and(|&b| b <= 10), "{sizes:?}");
        let dense: usize = sizes.iter().filter(|&&b| b > 2).sum();
        assert!(dense <= 19, "{dense} states in blocks larger than 2: {sizes:?}");
        // the refinement did split both 14-state groups of the one-level decomposition
        assert!(sizes.iter().filter(|&&b| b > 2).count() >= 2, "{sizes:?}");
        // the roots closest to −1/α (the crowded ones) no longer sit in the
        // large dense blocks: all 1×1 on the AVX-512 machine, all but three
        // (−500.34, −500.13, −500.11, one 3×3 block) on the AVX2 machine; the
        // slow roots of the two lowest overdamped modes (−527, −514) stay in
        // the dense blocks with the nearly defective pairs
        for ev in bd.eigenvalues.iter().filter(|e| e.len() > 3) {
            assert_eq!(slow_roots(ev, -510.0), 0, "{ev:?}");
        }
        let ones = bd.eigenvalues.iter().filter(|e| e.len() == 1);
        assert!(ones.map(|e| slow_roots(e, -510.0)).sum::<usize>() >= 8);
    }

    /// A refined mesh, 16 elements (136 states). Measured: 1.2e-15 and
    /// 9.7e-13.
    #[test]
    fn refined_mesh() {
        let rotor = Rotor::new(presets::paper_refined(2)).unwrap();
        let a = rotor.state_matrix();
        let bd = block_diagonalize(a).unwrap();
        check(a, &bd, 1e-5, 1e-14, 1e-11);
        assert!(bd.condition < 1e3, "cond(T) {}", bd.condition);
        assert!(bd.max_block() < 40, "{:?}", bd.block_sizes());
    }

    /// A matrix with a defective eigenvalue (a 3×3 Jordan block), a complex
    /// pair and a real eigenvalue, in a non-orthogonal basis: the Jordan
    /// block stays one 3×3 block, the pair a 2×2 block.
    #[test]
    fn defective_eigenvalue_stays_one_block() {
        let mut j = DMatrix::<f64>::zeros(6, 6);
        j[(0, 0)] = -1.0;
        j[(1, 1)] = -1.0;
        j[(2, 2)] = -1.0;
        j[(0, 1)] = 1.0;
        j[(1, 2)] = 1.0;
        j[(3, 3)] = -2.0;
        j[(4, 4)] = -2.0;
        j[(3, 4)] = 3.0;
        j[(4, 3)] = -3.0;
        j[(5, 5)] = -5.0;
        let s = DMatrix::from_fn(6, 6, |r, c| {
            if r == c {
                2.0
            } else {
                ((r * 7 + c * 3) as f64).sin() * 0.5
            }
        });
        let a = &s * &j * s.clone().try_inverse().unwrap();
        let bd = block_diagonalize(&a).unwrap();
        let mut sizes = bd.block_sizes();
        sizes.sort_unstable();
        assert_eq!(sizes, vec![1, 2, 3]);
        check(&a, &bd, 0.1, 1e-12, 1e-12);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(
            block_diagonalize(&DMatrix::zeros(3, 2)),
            Err(ModelError::Dimension { .. })
        ));
        let mut a = DMatrix::<f64>::identity(2, 2);
        a[(0, 1)] = f64::NAN;
        assert!(matches!(block_diagonalize(&a), Err(ModelError::Numerical(_))));
        let bad = BlockDiagSettings {
            max_condition: 0.5,
            ..Default::default()
        };
        assert!(matches!(
            block_diagonalize_with(&DMatrix::identity(2, 2), &bad),
            Err(ModelError::BadParameter { field, .. }) if field == "max_condition"
        ));
    }
}
