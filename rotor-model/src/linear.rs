//! The linear part of one truth sub-step, exact over the step:
//!
//! ```text
//! η_{k+1} = Φ η_k + Γ₀ u₀ + Γ₁ c₁ + Γ₂ c₂ + Γ₃ c₃
//! ```
//!
//! u₀ is every input at the start of the step (contact force and external
//! force held, gravity constant), and c₁..c₃ are the higher Taylor
//! coefficients of the cubic Hermite interpolant of the unbalance force over
//! the step (see [`crate::discretize_polynomial`]).
//!
//! Without gyroscopic coupling the y–θx and x–θy planes do not couple in A,
//! so Φ is block-diagonal after a permutation: [`LinearMethod::Blocked`]
//! stores the state plane by plane and does two half-size products per step,
//! half the work of the full product ([`LinearMethod::Full`], the naive
//! baseline). Both are exact; they differ only by rounding.
//!
//! The blocked stepper fuses each block's [Φ_b | Γ₀,b | Γ_hi,b] into one
//! padded column-major matrix and runs one vectorised product per block
//! (`kernel.rs`), bit for bit the same sums as the chain of nalgebra `gemv`
//! calls it replaced (kept for [`LinearMethod::Full`] and as the test's
//! reference).
//!
//! [`LinearMethod::Modal`] (`modal_step.rs`) steps the
//! block-diagonal coordinates z of [`crate::block_diagonalize`], η = T z. A
//! plain eigenvector basis would be ill-conditioned here: with the
//! stiffness-proportional damping α = 0.002 s every bending mode above
//! 1/α = 500 rad/s is overdamped, and the slow roots
//! −ω²α/2 + √((ω²α/2)² − ω²) → −1/α crowd together with nearly parallel
//! eigenvectors. The block form keeps those in one dense block (14×14 per
//! plane for the paper rotor) with an orthonormal basis of their invariant
//! subspace, cond(T) = 61, and agrees with Blocked to 1e-10 over the run-up
//! (`tests/linear_methods.rs`).

use nalgebra::{DMatrix, DVector};

use crate::ModelError;
use crate::kernel::PaddedMatrix;
use crate::modal_step::{ModalLinear, ModalScratch};

/// How the integrator stores the linear part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearMethod {
    /// Plane by plane: one product per decoupled block of A.
    Blocked,
    /// One full n×n product per step (the naive baseline).
    Full,
    /// Plane by plane as [`LinearMethod::Blocked`], with the products as a
    /// chain of nalgebra `gemv` calls (the implementation before the fused
    /// kernel; the same numbers bit for bit, kept as the reference of the
    /// tests and the before/after of `docs/performance.md`).
    BlockedGemv,
    /// Block-diagonal (modal) coordinates η = T z from
    /// [`crate::block_diagonalize`]: one small product per block of Λ, the
    /// 1×1 and 2×2 blocks by one three-diagonal kernel, the probed
    /// coordinates as dot products with rows of T (`modal_step.rs`). Equal
    /// to [`LinearMethod::Blocked`] up to rounding amplified by cond(T)
    /// (default).
    #[default]
    Modal,
}

/// The linear stepper of the truth integrator: the permuted physical state
/// (Blocked, BlockedGemv, Full) or modal coordinates (Modal).
#[derive(Debug, Clone)]
pub(crate) enum Linear {
    Permuted(Permuted),
    Modal(Box<ModalLinear>),
}

/// Work space of [`Linear::step`].
#[derive(Debug, Clone)]
pub(crate) enum LinearScratch {
    Permuted(PermutedScratch),
    Modal(ModalScratch),
}

impl Linear {
    /// Discretises η̇ = A η + B u at step `h` (cubic input on
    /// `unbalance_cols`; `contact_cols` are the contact-force inputs) in the
    /// representation of `method`.
    pub(crate) fn new(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        h: f64,
        unbalance_cols: &[usize],
        contact_cols: &[usize],
        method: LinearMethod,
    ) -> Result<Self, ModelError> {
        if method == LinearMethod::Modal {
            return Ok(Self::Modal(Box::new(ModalLinear::new(
                a,
                b,
                h,
                unbalance_cols,
                contact_cols,
            )?)));
        }
        let (phi, gammas) = crate::discretize::discretize_polynomial(a, b, h, 3)?;
        Ok(Self::Permuted(Permuted::new(a, &phi, &gammas, unbalance_cols, method)?))
    }

    /// A work space for [`Linear::step`].
    pub(crate) fn scratch(&self) -> LinearScratch {
        match self {
            Self::Permuted(p) => LinearScratch::Permuted(p.scratch()),
            Self::Modal(m) => LinearScratch::Modal(m.scratch()),
        }
    }

    /// Number of decoupled blocks.
    pub(crate) fn n_blocks(&self) -> usize {
        match self {
            Self::Permuted(p) => p.n_blocks(),
            Self::Modal(m) => m.n_blocks(),
        }
    }

    /// Size of the largest block.
    pub(crate) fn max_block(&self) -> usize {
        match self {
            Self::Permuted(p) => p.blocks.iter().map(|b| b.phi.nrows()).max().unwrap_or(0),
            Self::Modal(m) => m.max_block(),
        }
    }

    /// Condition number of the basis (1 for a permutation).
    pub(crate) fn condition(&self) -> f64 {
        match self {
            Self::Permuted(_) => 1.0,
            Self::Modal(m) => m.condition(),
        }
    }

    /// Internal coordinates from a physical state.
    pub(crate) fn to_internal(&self, eta: &DVector<f64>) -> DVector<f64> {
        match self {
            Self::Permuted(p) => p.to_internal(eta),
            Self::Modal(m) => m.to_internal(eta),
        }
    }

    /// Length of the internal vector (n, or the padded length for Modal).
    pub(crate) fn n_internal(&self) -> usize {
        match self {
            Self::Permuted(p) => p.perm.len(),
            Self::Modal(m) => m.n_internal(),
        }
    }

    /// The n internal coordinates of a snapshot (Modal: without its padding).
    pub(crate) fn pack(&self, q: &DVector<f64>) -> Vec<f64> {
        match self {
            Self::Permuted(_) => q.as_slice().to_vec(),
            Self::Modal(m) => m.pack(q),
        }
    }

    /// The internal vector from the n coordinates of a snapshot.
    pub(crate) fn unpack(&self, coords: &[f64], q: &mut DVector<f64>) {
        match self {
            Self::Permuted(_) => q.copy_from_slice(coords),
            Self::Modal(m) => m.unpack(coords, q),
        }
    }

    /// Physical state from internal coordinates, into `out`.
    pub(crate) fn to_physical_into(&self, q: &DVector<f64>, out: &mut DVector<f64>) {
        match self {
            Self::Permuted(p) => {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = q[p.pos[i]];
                }
            }
            Self::Modal(m) => m.to_physical_into(q, out),
        }
    }

    /// Physical coordinate i of the state with internal coordinates q.
    #[inline]
    pub(crate) fn coordinate(&self, i: usize, q: &DVector<f64>) -> f64 {
        match self {
            Self::Permuted(p) => q[p.pos[i]],
            Self::Modal(m) => m.coordinate(i, q),
        }
    }

    /// One sub-step of the internal coordinates, then the physical
    /// coordinates `probe_coords` of the new state into `probe_vals`.
    /// `inputs` = [u₀; c_hi]: the `n_u0` inputs of the input matrix, then
    /// the Hermite coefficients.
    #[inline]
    pub(crate) fn step(
        &self,
        q: &mut DVector<f64>,
        scratch: &mut LinearScratch,
        inputs: &[f64],
        n_u0: usize,
        probe_coords: &[usize],
        probe_vals: &mut [f64],
    ) {
        match (self, scratch) {
            (Self::Permuted(p), LinearScratch::Permuted(s)) => {
                let (u0, c_hi) = inputs.split_at(n_u0);
                p.step(q, s, u0, c_hi);
                for (v, &i) in probe_vals.iter_mut().zip(probe_coords) {
                    *v = q[p.pos[i]];
                }
            }
            (Self::Modal(m), LinearScratch::Modal(s)) => m.step(q, s, inputs, probe_coords, probe_vals),
            _ => unreachable!("scratch of another linear method"),
        }
    }

    /// The modal stepper, if this is the Modal method.
    pub(crate) fn modal(&self) -> Option<&ModalLinear> {
        match self {
            Self::Modal(m) => Some(m),
            Self::Permuted(_) => None,
        }
    }
}

/// Exact linear stepper on internal coordinates ordered block by block.
#[derive(Debug, Clone)]
pub(crate) struct Permuted {
    blocks: Vec<Block>,
    /// Internal position → physical index.
    perm: Vec<usize>,
    /// Physical index → internal position.
    pos: Vec<usize>,
    /// Instruction set of the fused products, detected once.
    arch: pulp::Arch,
    /// Use the fused products (blocked) or the `gemv` chain (full, and the
    /// tests' reference).
    fused: bool,
}

/// Work space of [`Permuted::step`].
#[derive(Debug, Clone)]
pub(crate) struct PermutedScratch {
    next: DVector<f64>,
    w: Vec<f64>,
    y: Vec<f64>,
}

#[derive(Debug, Clone)]
struct Block {
    start: usize,
    phi: DMatrix<f64>,
    /// Γ₀ rows of the block, all inputs.
    gamma0: DMatrix<f64>,
    /// [Γ₁ Γ₂ Γ₃] rows of the block, unbalance columns only.
    gamma_hi: DMatrix<f64>,
    /// [Φ_b | Γ₀,b[:, u0_cols] | Γ_hi,b[:, hi_cols]], padded.
    fused: PaddedMatrix,
    /// Columns of Γ₀ that are not zero on the block, in order.
    u0_cols: Vec<usize>,
    /// Columns of Γ_hi that are not zero on the block, in order.
    hi_cols: Vec<usize>,
}

impl Permuted {
    /// Builds the stepper from Φ and the Γ_j. `unbalance_cols` are the input
    /// columns that get the cubic terms.
    pub(crate) fn new(
        a: &DMatrix<f64>,
        phi: &DMatrix<f64>,
        gammas: &[DMatrix<f64>],
        unbalance_cols: &[usize],
        method: LinearMethod,
    ) -> Result<Self, ModelError> {
        let n = phi.nrows();
        if gammas.len() != 4 {
            return Err(ModelError::Dimension {
                what: "Γ_j of the cubic input",
                expected: 4,
                got: gammas.len(),
            });
        }
        let m_u = unbalance_cols.len();
        let mut gamma_hi = DMatrix::zeros(n, 3 * m_u);
        for (j, g) in gammas[1..].iter().enumerate() {
            for (k, &c) in unbalance_cols.iter().enumerate() {
                gamma_hi.set_column(j * m_u + k, &g.column(c));
            }
        }
        let groups = match method {
            LinearMethod::Blocked | LinearMethod::BlockedGemv => coupled_blocks(a),
            LinearMethod::Full | LinearMethod::Modal => vec![(0..n).collect()],
        };
        let mut perm = Vec::with_capacity(n);
        let mut blocks = Vec::new();
        for idx in groups {
            let rows = |g: &DMatrix<f64>| DMatrix::from_fn(idx.len(), g.ncols(), |i, j| g[(idx[i], j)]);
            let phi_b = DMatrix::from_fn(idx.len(), idx.len(), |i, j| phi[(idx[i], idx[j])]);
            let gamma0 = rows(&gammas[0]);
            let gamma_hi = rows(&gamma_hi);
            let nonzero = |g: &DMatrix<f64>| -> Vec<usize> {
                (0..g.ncols())
                    .filter(|&j| g.column(j).iter().any(|v| *v != 0.0))
                    .collect()
            };
            let (u0_cols, hi_cols) = (nonzero(&gamma0), nonzero(&gamma_hi));
            let mut columns: Vec<Vec<f64>> = phi_b.column_iter().map(|c| c.iter().copied().collect()).collect();
            columns.extend(u0_cols.iter().map(|&j| gamma0.column(j).iter().copied().collect()));
            columns.extend(hi_cols.iter().map(|&j| gamma_hi.column(j).iter().copied().collect()));
            blocks.push(Block {
                start: perm.len(),
                fused: PaddedMatrix::from_columns(idx.len(), &columns),
                phi: phi_b,
                gamma0,
                gamma_hi,
                u0_cols,
                hi_cols,
            });
            perm.extend(idx);
        }
        let mut pos = vec![0; n];
        for (p, &i) in perm.iter().enumerate() {
            pos[i] = p;
        }
        Ok(Self {
            blocks,
            perm,
            pos,
            arch: pulp::Arch::new(),
            fused: method == LinearMethod::Blocked,
        })
    }

    /// A work space for [`Permuted::step`].
    pub(crate) fn scratch(&self) -> PermutedScratch {
        let n = self.perm.len();
        let w = self.blocks.iter().map(|b| b.fused.cols()).max().unwrap_or(0);
        let y = self
            .blocks
            .iter()
            .map(|b| b.phi.nrows().div_ceil(8) * 8)
            .max()
            .unwrap_or(0);
        PermutedScratch {
            next: DVector::zeros(n),
            w: vec![0.0; w],
            y: vec![0.0; y],
        }
    }

    /// Number of decoupled blocks.
    pub(crate) fn n_blocks(&self) -> usize {
        self.blocks.len()
    }

    /// Internal coordinates from a physical state.
    pub(crate) fn to_internal(&self, eta: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(eta.len(), |p, _| eta[self.perm[p]])
    }

    /// q ← Φ q + Γ₀ u0 + Γ_hi c_hi.
    pub(crate) fn step(&self, q: &mut DVector<f64>, scratch: &mut PermutedScratch, u0: &[f64], c_hi: &[f64]) {
        if !self.fused {
            return self.step_gemv(q, &mut scratch.next, u0, c_hi);
        }
        for b in &self.blocks {
            let len = b.phi.nrows();
            let r = b.start..b.start + len;
            let w = &mut scratch.w[..b.fused.cols()];
            w[..len].copy_from_slice(&q.as_slice()[r.clone()]);
            for (slot, &j) in w[len..].iter_mut().zip(&b.u0_cols) {
                *slot = u0[j];
            }
            let off = len + b.u0_cols.len();
            for (slot, &j) in w[off..].iter_mut().zip(&b.hi_cols) {
                *slot = c_hi[j];
            }
            b.fused.mul_vec(self.arch, w, &mut scratch.y);
            scratch.next.as_mut_slice()[r].copy_from_slice(&scratch.y[..len]);
        }
        std::mem::swap(q, &mut scratch.next);
    }

    /// The same step as a chain of nalgebra `gemv` calls.
    fn step_gemv(&self, q: &mut DVector<f64>, scratch: &mut DVector<f64>, u0: &[f64], c_hi: &[f64]) {
        let u0 = nalgebra::DVectorView::from_slice(u0, u0.len());
        let c_hi = nalgebra::DVectorView::from_slice(c_hi, c_hi.len());
        for b in &self.blocks {
            let len = b.phi.nrows();
            let mut out = scratch.rows_mut(b.start, len);
            out.gemv(1.0, &b.phi, &q.rows(b.start, len), 0.0);
            out.gemv(1.0, &b.gamma0, &u0, 1.0);
            if !c_hi.is_empty() {
                out.gemv(1.0, &b.gamma_hi, &c_hi, 1.0);
            }
        }
        std::mem::swap(q, scratch);
    }
}

/// Index sets of the diagonal blocks of A that do not couple to each other
/// (connected components of the pattern of A + Aᵀ), in increasing order.
pub(crate) fn coupled_blocks(a: &DMatrix<f64>) -> Vec<Vec<usize>> {
    let n = a.nrows();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..n {
        for j in 0..n {
            if a[(i, j)] != 0.0 {
                let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                if ri != rj {
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
    }
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    let mut block_of_root = vec![usize::MAX; n];
    for i in 0..n {
        let r = root(&mut parent, i);
        if block_of_root[r] == usize::MAX {
            block_of_root[r] = blocks.len();
            blocks.push(Vec::new());
        }
        blocks[block_of_root[r]].push(i);
    }
    blocks
}

#[cfg(test)]
mod tests {
    use crate::{LinearMethod, Rotor, TruthIntegrator, TruthSettings, presets};

    /// The fused, vectorised products give the same trajectory as the chain
    /// of nalgebra `gemv` calls, bit for bit, through the first contact and
    /// 0.1 s of rub (0.77 s of the paper run-up, 77,000 sub-steps).
    #[test]
    fn fused_products_equal_the_gemv_chain_bit_for_bit() {
        let rotor = Rotor::new(presets::paper()).unwrap();
        let blocked = TruthSettings {
            linear: LinearMethod::Blocked,
            ..Default::default()
        };
        let mut fused = TruthIntegrator::new(&rotor, blocked).unwrap();
        let settings = TruthSettings {
            linear: LinearMethod::BlockedGemv,
            ..Default::default()
        };
        let mut reference = TruthIntegrator::new(&rotor, settings).unwrap();
        for k in 1..=77 {
            let t = k as f64 * 0.01;
            fused.advance_to(t);
            reference.advance_to(t);
            let (a, b) = (fused.snapshot(), reference.snapshot());
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.coords), bits(&b.coords), "t = {t}");
            assert_eq!(a.whirl.to_bits(), b.whirl.to_bits());
        }
        assert!(fused.contact_steps()[0] > 1_000, "{:?}", fused.contact_steps());
        assert_eq!(fused.contact_steps(), reference.contact_steps());
    }
}
