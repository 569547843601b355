//! The linear part of one truth sub-step, exact over the step:
//!
//! ```text
//! η_{k+1} = Φ η_k + Γ₀ u₀ + Γ₁ c₁ + Γ₂ c₂ + Γ₃ c₃
//! ```
//!
//! u₀ is every input at the start of the step (contact force and external
//! force held, gravity constant), and c₁..c₃ are the higher Taylor
//! coefficients of the cubic Hermite interpolant of the unbalance force over
//! the step (see [`crate::discretize::discretize_polynomial`]).
//!
//! Two exact representations:
//! - **Dense**: η in physical coordinates, one n×n product per step (the
//!   naive baseline).
//! - **Modal**: q = W η with W = U⁻¹ and U the real eigenvector basis of A
//!   (one column per real eigenvalue, [Re v, Im v] per complex pair). Then Φ
//!   is block-diagonal (1×1 and 2×2 rotation-decay blocks), the propagation
//!   costs O(n), and only the rows of U needed for the contact are
//!   evaluated each step. This is accepted only if U Λ_d W reproduces the
//!   dense Φ to [`MODAL_TOLERANCE`].

use nalgebra::{DMatrix, DVector};

use crate::ModelError;

/// Largest accepted relative difference ‖U Λ_d W − Φ‖_F / ‖Φ‖_F for the
/// modal representation.
pub const MODAL_TOLERANCE: f64 = 1e-10;

/// How the integrator represents the linear part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearMethod {
    /// Modal if it passes the accuracy check, dense otherwise (default).
    #[default]
    Auto,
    /// Always dense.
    Dense,
    /// Modal; an error if the check fails.
    Modal,
}

/// Exact linear stepper in one of the two representations.
#[derive(Debug, Clone)]
pub(crate) enum Linear {
    Dense(DenseStep),
    Modal(ModalStep),
}

#[derive(Debug, Clone)]
pub(crate) struct DenseStep {
    pub phi: DMatrix<f64>,
    /// Γ₀ (n × m) for all inputs.
    pub gamma0: DMatrix<f64>,
    /// [Γ₁ Γ₂ Γ₃] restricted to the unbalance columns (n × 3 m_u).
    pub gamma_hi: DMatrix<f64>,
}

#[derive(Debug, Clone)]
pub(crate) struct ModalStep {
    /// Diagonal of Λ_d.
    pub diag: Vec<f64>,
    /// Coupling to the partner coordinate (0 for real modes).
    pub off: Vec<f64>,
    /// Partner index (itself for real modes).
    pub partner: Vec<usize>,
    /// U (n × n), real modal basis: η = U q.
    pub u: DMatrix<f64>,
    /// W = U⁻¹.
    pub w: DMatrix<f64>,
    /// W Γ₀, stored row-major: gain0[i * m + c].
    pub gain0: Vec<f64>,
    /// W [Γ₁ Γ₂ Γ₃] on the unbalance columns, row-major.
    pub gain_hi: Vec<f64>,
    pub m: usize,
    pub m_hi: usize,
    /// Relative reconstruction error of Φ.
    pub error: f64,
}

impl Linear {
    /// Builds the stepper from Φ and the Γ_j. `unbalance_cols` are the input
    /// columns that get the cubic terms.
    pub(crate) fn new(
        a: &DMatrix<f64>,
        phi: DMatrix<f64>,
        gammas: &[DMatrix<f64>],
        unbalance_cols: &[usize],
        h: f64,
        method: LinearMethod,
    ) -> Result<Self, ModelError> {
        let n = phi.nrows();
        let m_u = unbalance_cols.len();
        let mut gamma_hi = DMatrix::zeros(n, 3 * m_u);
        for j in 1..=3 {
            for (k, &c) in unbalance_cols.iter().enumerate() {
                gamma_hi.set_column((j - 1) * m_u + k, &gammas[j].column(c));
            }
        }
        let dense = DenseStep {
            phi,
            gamma0: gammas[0].clone(),
            gamma_hi,
        };
        match method {
            LinearMethod::Dense => Ok(Self::Dense(dense)),
            LinearMethod::Modal => ModalStep::new(a, &dense, h).map(Self::Modal),
            LinearMethod::Auto => Ok(match ModalStep::new(a, &dense, h) {
                Ok(m) => Self::Modal(m),
                Err(_) => Self::Dense(dense),
            }),
        }
    }

    pub(crate) fn is_modal(&self) -> bool {
        matches!(self, Self::Modal(_))
    }

    /// Internal coordinates from a physical state.
    pub(crate) fn to_internal(&self, eta: &DVector<f64>) -> DVector<f64> {
        match self {
            Self::Dense(_) => eta.clone(),
            Self::Modal(m) => &m.w * eta,
        }
    }

    /// Physical state from internal coordinates.
    pub(crate) fn to_physical(&self, q: &DVector<f64>) -> DVector<f64> {
        match self {
            Self::Dense(_) => q.clone(),
            Self::Modal(m) => &m.u * q,
        }
    }

    /// One physical coordinate from internal coordinates.
    pub(crate) fn coordinate(&self, q: &DVector<f64>, i: usize) -> f64 {
        match self {
            Self::Dense(_) => q[i],
            Self::Modal(m) => m.u.row(i).transpose().dot(q),
        }
    }

    /// q ← Φ q + Γ₀ u0 + Γ_hi c_hi, using `scratch` (same length as q).
    pub(crate) fn step(&self, q: &mut DVector<f64>, scratch: &mut DVector<f64>, u0: &[f64], c_hi: &[f64]) {
        match self {
            Self::Dense(d) => {
                scratch.gemv(1.0, &d.phi, q, 0.0);
                for (c, &v) in u0.iter().enumerate() {
                    if v != 0.0 {
                        scratch.axpy(v, &d.gamma0.column(c), 1.0);
                    }
                }
                for (c, &v) in c_hi.iter().enumerate() {
                    if v != 0.0 {
                        scratch.axpy(v, &d.gamma_hi.column(c), 1.0);
                    }
                }
                std::mem::swap(q, scratch);
            }
            Self::Modal(m) => {
                let qs = q.as_slice();
                let out = scratch.as_mut_slice();
                for i in 0..qs.len() {
                    let mut v = m.diag[i] * qs[i] + m.off[i] * qs[m.partner[i]];
                    let g0 = &m.gain0[i * m.m..(i + 1) * m.m];
                    for (g, u) in g0.iter().zip(u0) {
                        v += g * u;
                    }
                    let gh = &m.gain_hi[i * m.m_hi..(i + 1) * m.m_hi];
                    for (g, c) in gh.iter().zip(c_hi) {
                        v += g * c;
                    }
                    out[i] = v;
                }
                std::mem::swap(q, scratch);
            }
        }
    }
}

impl ModalStep {
    fn new(a: &DMatrix<f64>, dense: &DenseStep, h: f64) -> Result<Self, ModelError> {
        let n = a.nrows();
        let mut u = DMatrix::zeros(n, n);
        let mut diag = vec![0.0; n];
        let mut off = vec![0.0; n];
        let mut partner: Vec<usize> = (0..n).collect();
        // Decoupled blocks of A (the y and x planes without gyroscopic
        // coupling) are decomposed separately: together their eigenvalues
        // are double, and a joint decomposition picks an ill-conditioned
        // basis of each double eigenspace.
        let mut col0 = 0;
        for idx in coupled_blocks(a) {
            let m = idx.len();
            let fa = faer::Mat::<f64>::from_fn(m, m, |i, j| a[(idx[i], idx[j])]);
            let evd = fa
                .eigen()
                .map_err(|e| ModelError::Numerical(format!("eigendecomposition of A failed: {e:?}")))?;
            let s = evd.S();
            let uc = evd.U();
            let mut j = 0;
            while j < m {
                let lam = s[j];
                let c = col0 + j;
                if lam.im == 0.0 {
                    for i in 0..m {
                        u[(idx[i], c)] = uc[(i, j)].re;
                    }
                    diag[c] = (lam.re * h).exp();
                    j += 1;
                } else {
                    if j + 1 >= m || s[j + 1].re != lam.re || s[j + 1].im != -lam.im {
                        return Err(ModelError::Numerical("eigenvalues are not in conjugate pairs".into()));
                    }
                    for i in 0..m {
                        u[(idx[i], c)] = uc[(i, j)].re;
                        u[(idx[i], c + 1)] = uc[(i, j)].im;
                    }
                    // A [vr vi] = [vr vi] [[a, b], [−b, a]], λ = a + ib
                    let e = (lam.re * h).exp();
                    let (sn, cs) = (lam.im * h).sin_cos();
                    diag[c] = e * cs;
                    diag[c + 1] = e * cs;
                    off[c] = e * sn;
                    off[c + 1] = -e * sn;
                    partner[c] = c + 1;
                    partner[c + 1] = c;
                    j += 2;
                }
            }
            col0 += m;
        }
        let w = u
            .clone()
            .lu()
            .try_inverse()
            .ok_or_else(|| ModelError::Numerical("modal basis is singular".into()))?;
        // check: U Λ_d W against the dense Φ
        let mut lam_w = DMatrix::zeros(n, n);
        for i in 0..n {
            for c in 0..n {
                lam_w[(i, c)] = diag[i] * w[(i, c)] + off[i] * w[(partner[i], c)];
            }
        }
        let recon = &u * lam_w;
        let error = (&recon - &dense.phi).norm() / dense.phi.norm();
        if !(error <= MODAL_TOLERANCE) {
            return Err(ModelError::Numerical(format!(
                "modal form reproduces Φ only to {error:.2e} (tolerance {MODAL_TOLERANCE:.0e})"
            )));
        }
        let g0 = &w * &dense.gamma0;
        let gh = &w * &dense.gamma_hi;
        let row_major = |g: &DMatrix<f64>| -> Vec<f64> {
            let mut v = Vec::with_capacity(g.len());
            for i in 0..g.nrows() {
                v.extend(g.row(i).iter());
            }
            v
        };
        Ok(Self {
            diag,
            off,
            partner,
            gain0: row_major(&g0),
            gain_hi: row_major(&gh),
            m: g0.ncols(),
            m_hi: gh.ncols(),
            u,
            w,
            error,
        })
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

