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
//! A modal (eigenvector) form would make the step O(n), but for the paper's
//! rotor the real eigenvector basis of A has a condition number of about
//! 2.6e7 (4.4e6 after balancing), so it reproduces Φ only to 6e-9; it is not
//! used for the truth. The cause is the stiffness-proportional damping
//! α = 0.002 s: every bending mode above 1/α = 500 rad/s is overdamped, and
//! the slow root of each, −ω²α/2 + √((ω²α/2)² − ω²) → −1/α, so a dozen real
//! eigenvalues per plane cluster at −500 1/s with nearly parallel
//! eigenvectors. A block-diagonal (Schur plus Sylvester) form that keeps
//! that cluster as one small dense block would avoid it.

use nalgebra::{DMatrix, DVector};

use crate::ModelError;

/// How the integrator stores the linear part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearMethod {
    /// Plane by plane: one product per decoupled block of A (default).
    #[default]
    Blocked,
    /// One full n×n product per step (the naive baseline).
    Full,
}

/// Exact linear stepper on internal coordinates ordered block by block.
#[derive(Debug, Clone)]
pub(crate) struct Linear {
    blocks: Vec<Block>,
    /// Internal position → physical index.
    perm: Vec<usize>,
    /// Physical index → internal position.
    pos: Vec<usize>,
}

#[derive(Debug, Clone)]
struct Block {
    start: usize,
    phi: DMatrix<f64>,
    /// Γ₀ rows of the block, all inputs.
    gamma0: DMatrix<f64>,
    /// [Γ₁ Γ₂ Γ₃] rows of the block, unbalance columns only.
    gamma_hi: DMatrix<f64>,
}

impl Linear {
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
            LinearMethod::Blocked => coupled_blocks(a),
            LinearMethod::Full => vec![(0..n).collect()],
        };
        let mut perm = Vec::with_capacity(n);
        let mut blocks = Vec::new();
        for idx in groups {
            let rows = |g: &DMatrix<f64>| DMatrix::from_fn(idx.len(), g.ncols(), |i, j| g[(idx[i], j)]);
            blocks.push(Block {
                start: perm.len(),
                phi: DMatrix::from_fn(idx.len(), idx.len(), |i, j| phi[(idx[i], idx[j])]),
                gamma0: rows(&gammas[0]),
                gamma_hi: rows(&gamma_hi),
            });
            perm.extend(idx);
        }
        let mut pos = vec![0; n];
        for (p, &i) in perm.iter().enumerate() {
            pos[i] = p;
        }
        Ok(Self { blocks, perm, pos })
    }

    /// Number of decoupled blocks.
    pub(crate) fn n_blocks(&self) -> usize {
        self.blocks.len()
    }

    /// Internal coordinates from a physical state.
    pub(crate) fn to_internal(&self, eta: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(eta.len(), |p, _| eta[self.perm[p]])
    }

    /// Physical state from internal coordinates.
    pub(crate) fn to_physical(&self, q: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(q.len(), |i, _| q[self.pos[i]])
    }

    /// Internal position of a physical coordinate.
    pub(crate) fn position(&self, i: usize) -> usize {
        self.pos[i]
    }

    /// q ← Φ q + Γ₀ u0 + Γ_hi c_hi, using `scratch` (same length as q).
    pub(crate) fn step(&self, q: &mut DVector<f64>, scratch: &mut DVector<f64>, u0: &[f64], c_hi: &[f64]) {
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
fn coupled_blocks(a: &DMatrix<f64>) -> Vec<Vec<usize>> {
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
