//! The sparse back end: the FE system `E η̇ = Ã η + B u` discretised by the
//! trapezoidal rule (Crank–Nicolson; for a linear system the same map as
//! the implicit midpoint rule),
//!
//! ```text
//! E   = blockdiag(I, M),        Ã = [[0, I], [-K, -D]]        (eq. 13 before M⁻¹)
//! L η⁺ = R η + h B ū,           L = E - h/2 Ã,   R = E + h/2 Ã,   ū = (u_k + u_k+1)/2
//! Φ   = L⁻¹ R                   (never formed by this back end)
//! ```
//!
//! Why the trapezoidal rule: it is A-stable (the Cayley map
//! `λ ↦ (1 + hλ/2)/(1 - hλ/2)` sends the closed left half plane into the unit
//! disc), so the stiff rotational modes of a fine mesh (eigenvalues far
//! beyond `1/h`) cannot grow, and it is second order. It is not L-stable:
//! those stiff modes are mapped near `-1` (they alternate in sign and decay
//! only by their damping) instead of being damped out. For an estimator that
//! sees them only through P this is harmless; a truth integrator would want
//! an L-stable scheme.
//!
//! `L` and `R` share one sparsity pattern (the union of those of `E` and
//! `Ã`), so the symbolic LU of `L` (column ordering, elimination tree,
//! simplicial or supernodal structure) is computed once, in
//! [`ImplicitStep::new`], and a new step size or new values only redo the
//! numeric factorisation ([`ImplicitStep::set_step`]). `L` is not symmetric,
//! hence LU and not Cholesky.
//!
//! Predict with `F = blockdiag(Φ, I) + D E_Jᵀ` (a few correction columns
//! `J`, as in eq. 20; the augmented parameters are identity rows and
//! columns of `L` and `R`):
//!
//! ```text
//! G = F P = L⁻¹ (R P) + D P[:, J]ᵀ                   sparse product, LU solve with n right-hand sides
//! F P Fᵀ = F Gᵀ = L⁻¹ (R Gᵀ) + D G[:, J]ᵀ            the same once more, on Gᵀ
//! ```
//!
//! `4 nnz(R) n` flops for the products and `4 nnz(LU) n` for the solves,
//! against `4 n³` for a dense predict. The update is the structured one
//! (rank `2m`, `O(n² m)`; see `structured.rs`).

use std::sync::OnceLock;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{LuRef, LuSymbolicParams, NumericLu, SymbolicLu, factorize_symbolic_lu};
use faer::sparse::linalg::matmul::sparse_dense_matmul;
use faer::sparse::linalg::{LuError, SupernodalThreshold};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Accum, Conj, MatMut, MatRef, Par};
use nalgebra::DMatrix;

use super::{Backend, Jacobian, Observation, StructuredBackend, gather_columns};
use crate::EkfError;
use crate::linalg::Faer;
use crate::validate::symmetrise_in_place;

/// Which numeric LU faer uses for `L` (see issue 8's question on sparse
/// triangular solves with many right-hand sides).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LuKind {
    /// faer's own choice from the flop / non-zero ratio (default).
    #[default]
    Auto,
    /// Column-by-column (simplicial) factors.
    Simplicial,
    /// Supernodal factors (dense blocks, solved with dense kernels).
    Supernodal,
}

impl LuKind {
    fn threshold(self) -> SupernodalThreshold {
        match self {
            LuKind::Auto => SupernodalThreshold::AUTO,
            LuKind::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
            LuKind::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
        }
    }
}

/// One implicit (trapezoidal) step of `E η̇ = Ã η`, extended by `extra`
/// identity states (the augmented parameters `k_s, μ`): the sparse `L`, `R`
/// on one pattern, the symbolic LU of `L` (computed once) and its numeric
/// LU.
///
/// `E` and `Ã` are kept as given (`n × n` column-compressed triplets over
/// the shared pattern) so that [`ImplicitStep::set_step`] can rebuild `L`,
/// `R` for another step size on the same symbolic factorisation.
#[derive(Debug, Clone)]
pub struct ImplicitStep {
    n: usize,
    h: f64,
    lu_kind: LuKind,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    e_val: Vec<f64>,
    a_val: Vec<f64>,
    row_scale: Vec<f64>,
    lhs: SparseColMat<usize, f64>,
    rhs: SparseColMat<usize, f64>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    dense: OnceLock<DMatrix<f64>>,
}

impl PartialEq for ImplicitStep {
    /// Equal if the same `E`, `Ã`, `h` and extension (the factors follow
    /// from them).
    fn eq(&self, other: &Self) -> bool {
        self.n == other.n
            && self.h == other.h
            && self.col_ptr == other.col_ptr
            && self.row_idx == other.row_idx
            && self.e_val == other.e_val
            && self.a_val == other.a_val
    }
}

fn lu_error(e: LuError) -> EkfError {
    EkfError::BadSetting {
        name: "implicit step matrix E - h/2 Ã".into(),
        value: format!("{e:?}"),
        reason: "the sparse LU must succeed (E - h/2 Ã non-singular)",
    }
}

fn bad_step(h: f64) -> EkfError {
    EkfError::BadSetting {
        name: "implicit step h".into(),
        value: h.to_string(),
        reason: "must be finite and > 0",
    }
}

impl ImplicitStep {
    /// The step of `M d̈ + D ḋ + K d = f` (`M`, `D`, `K` of size `n_dof`,
    /// read for their non-zeros: the rotor's are banded) with step `h`,
    /// extended by `extra` identity states. State order `[d; ḋ; extra]`.
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`] for differently sized matrices,
    /// [`EkfError::BadSetting`] for `h <= 0` or a singular `E - h/2 Ã`.
    pub fn from_second_order(
        m: &DMatrix<f64>,
        k: &DMatrix<f64>,
        d: &DMatrix<f64>,
        h: f64,
        extra: usize,
        lu_kind: LuKind,
    ) -> Result<Self, EkfError> {
        let nd = m.nrows();
        for (what, a) in [("M", m), ("K", k), ("D", d)] {
            if a.shape() != (nd, nd) {
                return Err(EkfError::DimensionMismatch {
                    what: if what == "M" {
                        "mass matrix"
                    } else {
                        "stiffness or damping matrix"
                    },
                    expected: (nd, nd),
                    got: a.shape(),
                });
            }
        }
        let n = 2 * nd + extra;
        // (row, col, e, ã) over the union pattern, column by column.
        let mut cols: Vec<Vec<(usize, f64, f64)>> = vec![Vec::new(); n];
        for j in 0..nd {
            // column j (displacement): E = I on top; Ã = -K below.
            cols[j].push((j, 1.0, 0.0));
            for i in 0..nd {
                if k[(i, j)] != 0.0 {
                    cols[j].push((nd + i, 0.0, -k[(i, j)]));
                }
            }
            // column nd + j (velocity): Ã = I on top; E = M, Ã = -D below.
            let c = &mut cols[nd + j];
            c.push((j, 0.0, 1.0));
            for i in 0..nd {
                if m[(i, j)] != 0.0 || d[(i, j)] != 0.0 || i == j {
                    c.push((nd + i, m[(i, j)], -d[(i, j)]));
                }
            }
        }
        for (j, c) in cols.iter_mut().enumerate().skip(2 * nd) {
            c.push((j, 1.0, 0.0));
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let (mut row_idx, mut e_val, mut a_val) = (Vec::new(), Vec::new(), Vec::new());
        col_ptr.push(0);
        for c in &cols {
            for &(i, e, a) in c {
                row_idx.push(i);
                e_val.push(e);
                a_val.push(a);
            }
            col_ptr.push(row_idx.len());
        }
        Self::from_pattern(n, col_ptr, row_idx, e_val, a_val, h, lu_kind)
    }

    /// `E` and `Ã` given on one column-compressed pattern (`col_ptr`,
    /// sorted `row_idx` within each column), step `h`.
    ///
    /// # Errors
    /// As [`ImplicitStep::from_second_order`].
    ///
    /// # Panics
    /// If the pattern is not a valid compressed-column pattern.
    pub fn from_pattern(
        n: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        e_val: Vec<f64>,
        a_val: Vec<f64>,
        h: f64,
        lu_kind: LuKind,
    ) -> Result<Self, EkfError> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(bad_step(h));
        }
        let symbolic_mat = SymbolicSparseColMat::new_checked(n, n, col_ptr.clone(), None, row_idx.clone());
        let lhs = SparseColMat::new(symbolic_mat.clone(), vec![0.0; row_idx.len()]);
        let rhs = SparseColMat::new(symbolic_mat, vec![0.0; row_idx.len()]);
        // The symbolic factorisation, once: depends on the pattern only.
        let symbolic = factorize_symbolic_lu(
            lhs.symbolic(),
            LuSymbolicParams {
                supernodal_flop_ratio_threshold: lu_kind.threshold(),
                ..Default::default()
            },
        )
        .map_err(|e| EkfError::BadSetting {
            name: "implicit step matrix E - h/2 Ã".into(),
            value: format!("{e:?}"),
            reason: "the symbolic sparse LU must succeed",
        })?;
        let mut step = Self {
            n,
            h,
            lu_kind,
            col_ptr,
            row_idx,
            e_val,
            a_val,
            row_scale: vec![1.0; n],
            lhs,
            rhs,
            symbolic,
            numeric: NumericLu::new(),
            dense: OnceLock::new(),
        };
        step.set_step(h)?;
        Ok(step)
    }

    /// Rebuilds `L = E - h/2 Ã`, `R = E + h/2 Ã` for step `h` and redoes the
    /// numeric LU on the symbolic factorisation made at construction.
    ///
    /// # Errors
    /// [`EkfError::BadSetting`] for `h <= 0` or a singular `L`.
    pub fn set_step(&mut self, h: f64) -> Result<(), EkfError> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(bad_step(h));
        }
        self.h = h;
        for ((l, r), (&e, &a)) in self
            .lhs
            .val_mut()
            .iter_mut()
            .zip(self.rhs.val_mut().iter_mut())
            .zip(self.e_val.iter().zip(&self.a_val))
        {
            *l = e - 0.5 * h * a;
            *r = e + 0.5 * h * a;
        }
        // Row equilibration by powers of two (exact, so `Φ = L⁻¹ R` is
        // unchanged): the velocity rows hold `h/2 K` (about 1e7 for the
        // rotor) against the unit rows of the displacements; equal row norms
        // make the LU's pivoting and backward error independent of units.
        let mut row_max = vec![0.0f64; self.n];
        for (&i, &l) in self.row_idx.iter().zip(self.lhs.val()) {
            row_max[i] = row_max[i].max(l.abs());
        }
        self.row_scale = row_max
            .iter()
            .map(|&m| {
                if m > 0.0 {
                    (2.0f64).powi(-(m.log2().round() as i32))
                } else {
                    1.0
                }
            })
            .collect();
        for ((l, r), &i) in self
            .lhs
            .val_mut()
            .iter_mut()
            .zip(self.rhs.val_mut().iter_mut())
            .zip(&self.row_idx)
        {
            *l *= self.row_scale[i];
            *r *= self.row_scale[i];
        }
        let par = Par::Seq;
        let mut buf = MemBuffer::new(
            self.symbolic
                .factorize_numeric_lu_scratch::<f64>(par, Default::default()),
        );
        self.symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                self.lhs.as_ref(),
                par,
                MemStack::new(&mut buf),
                Default::default(),
            )
            .map_err(lu_error)?;
        self.dense = OnceLock::new();
        Ok(())
    }

    /// State dimension `n` (including the identity extension).
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Step size `h`.
    pub fn step_size(&self) -> f64 {
        self.h
    }

    /// Which LU was requested.
    pub fn lu_kind(&self) -> LuKind {
        self.lu_kind
    }

    /// Non-zeros of `L` (= of `R`).
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// `L = S (E - h/2 Ã)` as a dense matrix, with `S` the diagonal
    /// power-of-two row equilibration (for tests and reports).
    pub fn lhs_dense(&self) -> DMatrix<f64> {
        self.to_dense(self.lhs.val())
    }

    /// `R = S (E + h/2 Ã)` as a dense matrix, same `S` (for tests and
    /// reports).
    pub fn rhs_dense(&self) -> DMatrix<f64> {
        self.to_dense(self.rhs.val())
    }

    fn to_dense(&self, val: &[f64]) -> DMatrix<f64> {
        let mut a = DMatrix::zeros(self.n, self.n);
        for j in 0..self.n {
            for p in self.col_ptr[j]..self.col_ptr[j + 1] {
                a[(self.row_idx[p], j)] += val[p];
            }
        }
        a
    }

    /// Scratch size for [`ImplicitStep::solve_in_place`] with `ncols`
    /// right-hand sides.
    pub fn solve_scratch(&self, ncols: usize) -> MemBuffer {
        MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(ncols, Par::Seq))
    }

    /// `b ← (E - h/2 Ã)⁻¹ b` (`b` is `n × c`, column-major), with scratch
    /// from [`ImplicitStep::solve_scratch`] (`c` columns or more).
    pub fn solve_in_place(&self, b: MatMut<'_, f64>, scratch: &mut MemBuffer) {
        let mut b = b;
        for j in 0..b.ncols() {
            for (i, &s) in self.row_scale.iter().enumerate() {
                b[(i, j)] *= s;
            }
        }
        self.solve_scaled_in_place(b, scratch);
    }

    /// `b ← L⁻¹ b` with the equilibrated `L = S (E - h/2 Ã)`.
    fn solve_scaled_in_place(&self, b: MatMut<'_, f64>, scratch: &mut MemBuffer) {
        LuRef::new_unchecked(&self.symbolic, &self.numeric).solve_in_place_with_conj(
            Conj::No,
            b,
            Par::Seq,
            MemStack::new(scratch),
        );
    }

    /// `out ← S (E + h/2 Ã) b` (sparse product; `S` the row equilibration,
    /// so that `Φ b = L⁻¹ (R b)` with the equilibrated `L`).
    pub fn rhs_mul(&self, out: MatMut<'_, f64>, b: MatRef<'_, f64>) {
        sparse_dense_matmul(out, Accum::Replace, self.rhs.as_ref(), b, 1.0, Par::Seq);
    }

    /// `out ← Φ b = L⁻¹ R b`.
    pub fn apply(&self, out: MatMut<'_, f64>, b: MatRef<'_, f64>, scratch: &mut MemBuffer) {
        let mut out = out;
        self.rhs_mul(out.as_mut(), b);
        self.solve_scaled_in_place(out, scratch);
    }

    /// The dense `Φ = L⁻¹ R` of the same scheme, computed once (dense LU)
    /// and cached: what the dense and structured back ends use for this
    /// Jacobian, and what the tests compare against. The sparse back end
    /// never calls it.
    pub fn dense_transition(&self) -> &DMatrix<f64> {
        self.dense.get_or_init(|| {
            let lu = self.lhs_dense().lu();
            lu.solve(&self.rhs_dense())
                .expect("L was factorised without error, so it is not singular")
        })
    }
}

/// Sparse faer back end ([`crate::SparseFaer`]).
///
/// - Predict with [`Jacobian::SparseImplicit`]: the sparse products and LU
///   solves of the module docs; no `n × n` matrix is formed from `Φ`, `L` or
///   `R` (`P` and `F P` are dense `n × n`).
/// - Predict with a dense or base-plus-columns Jacobian: there is no sparse
///   structure to use, so it is [`StructuredBackend`]'s.
/// - Update: [`StructuredBackend`]'s rank-`2m` update.
/// - Symmetrises with `(P + Pᵀ) / 2`.
#[derive(Default)]
pub struct SparseBackend {
    structured: StructuredBackend<Faer>,
    g: DMatrix<f64>,
    w: DMatrix<f64>,
    gathered: DMatrix<f64>,
    scratch: Option<MemBuffer>,
}

impl std::fmt::Debug for SparseBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseBackend")
            .field("n", &self.g.nrows())
            .field("scratch", &self.scratch.as_ref().map(|_| "allocated"))
            .finish_non_exhaustive()
    }
}

fn view(a: &DMatrix<f64>) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(a.as_slice(), a.nrows(), a.ncols())
}

fn view_mut(a: &mut DMatrix<f64>) -> MatMut<'_, f64> {
    let (r, c) = a.shape();
    MatMut::from_column_major_slice_mut(a.as_mut_slice(), r, c)
}

impl SparseBackend {
    fn predict_implicit(
        &mut self,
        p: &DMatrix<f64>,
        step: &ImplicitStep,
        columns: &[usize],
        values: &DMatrix<f64>,
        q: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let n = p.nrows();
        if self.scratch.is_none() {
            self.scratch = Some(step.solve_scratch(n));
        }
        let scratch = self.scratch.as_mut().expect("allocated above");
        if self.gathered.shape() != (n, columns.len()) {
            self.gathered = DMatrix::zeros(n, columns.len());
        }
        // G = L⁻¹ (R P) + D P[:, J]ᵀ
        step.apply(view_mut(&mut self.g), view(p), scratch);
        if !columns.is_empty() {
            gather_columns(p, columns, &mut self.gathered);
            self.g.gemm(1.0, values, &self.gathered.transpose(), 1.0);
        }
        // F P Fᵀ = L⁻¹ (R Gᵀ) + D G[:, J]ᵀ
        self.w.tr_copy_from(&self.g);
        step.apply(view_mut(out), view(&self.w), scratch);
        if !columns.is_empty() {
            gather_columns(&self.g, columns, &mut self.gathered);
            out.gemm(1.0, values, &self.gathered.transpose(), 1.0);
        }
        *out += q;
        symmetrise_in_place(out);
    }
}

impl Backend for SparseBackend {
    fn name(&self) -> String {
        "sparse-faer".into()
    }

    fn prepare(&mut self, n: usize, m: usize) {
        self.structured.prepare(n, m);
        self.g = DMatrix::zeros(n, n);
        self.w = DMatrix::zeros(n, n);
        self.scratch = None;
    }

    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        match f {
            Jacobian::SparseImplicit { step, columns, values } => {
                self.predict_implicit(p, step, columns, values, q, out)
            }
            other => self.structured.predict_covariance(p, other, q, out),
        }
    }

    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>) {
        self.structured.cross_covariance(p, h, u);
    }

    fn joseph_update(
        &mut self,
        p: &DMatrix<f64>,
        h: Observation<'_>,
        k: &DMatrix<f64>,
        r: &DMatrix<f64>,
        u: &DMatrix<f64>,
        s: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        self.structured.joseph_update(p, h, k, r, u, s, out);
    }
}
