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
    /// Not faer's: a band LU of `L` after a reverse Cuthill–McKee
    /// permutation (bandwidth 7 for the rotor), partial pivoting within the
    /// band, solved on right-hand sides stored by rows (see
    /// `docs/sparse-study.md`).
    Banded,
}

impl LuKind {
    fn threshold(self) -> SupernodalThreshold {
        match self {
            LuKind::Auto => SupernodalThreshold::AUTO,
            LuKind::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
            LuKind::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
            // The faer symbolic LU is still made (it is cheap) but not used.
            LuKind::Banded => SupernodalThreshold::AUTO,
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
    banded: Option<Banded>,
    dense: OnceLock<DMatrix<f64>>,
}

/// The [`LuKind::Banded`] factors of `L` and what the predict needs with
/// them.
#[derive(Debug, Clone)]
struct Banded {
    /// Threshold partial pivoting (general patterns) or none (second-order
    /// systems in their node order, see `from_second_order`).
    pivoting: bool,
    /// Position → original index (`Π`).
    order: Vec<usize>,
    /// Original index → position.
    pos: Vec<usize>,
    /// Bandwidths `(kl, ku)` of `Π L Πᵀ`.
    widths: (usize, usize),
    /// Connected components of the pattern.
    components: usize,
    lu: band::BandLu,
    /// `Π R` by rows: row `p` is row `order[p]` of `R` (original columns).
    r_ptr: Vec<usize>,
    r_col: Vec<usize>,
    r_val: Vec<f64>,
}

/// The structure of a [`LuKind::Banded`] factorisation (for tests and
/// reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandInfo {
    /// Lower bandwidth of the permuted `L` (and of its `L` factor).
    pub lower: usize,
    /// Upper bandwidth of the permuted `L`.
    pub upper: usize,
    /// Upper bandwidth of the computed `U` (`upper` without row exchanges,
    /// up to `lower + upper` with them).
    pub upper_u: usize,
    /// Whether the factorisation pivots (threshold partial pivoting) or
    /// not (second-order systems, see `from_second_order`).
    pub pivoting: bool,
    /// Whether partial pivoting exchanged rows.
    pub row_exchanges: bool,
    /// Growth factor `max |u_ij| / max |l_ij|` of the equilibrated `L`.
    pub growth: f64,
    /// Largest multiplier `max |l_ij|` of the `L` factor.
    pub max_multiplier: f64,
    /// Connected components of the pattern of `L + Lᵀ` (for the rotor: two
    /// bending planes and the two augmented parameters).
    pub components: usize,
    /// Flops of one solve per right-hand side, as the band kernel runs them.
    pub solve_flops_per_rhs: usize,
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
        // The band order of a second-order system: each connected part of
        // the pattern (for the rotor: the two bending planes, the
        // parameters) by itself, node by node, each DOF's displacement
        // before its velocity ([y, ẏ, θx, θ̇x] per node): bandwidth 7 below
        // and 6 above for 4 DOFs per node coupled to the neighbouring nodes.
        //
        // No pivoting, and why that is safe: in this order the displacement
        // row of DOF i holds only `1` (diagonal) and `-h/2` (its velocity),
        // and no earlier step touches it, so its pivot is 1; eliminating it
        // adds `h²/4 K[:, i]` to the velocity column i, which is eliminated
        // next. So the velocity pivots are exactly those of the LU of the
        // Schur complement `S = M + h/2 D + h²/4 K`, symmetric positive
        // definite (M > 0, D, K ≥ 0 symmetric: no gyroscopic terms), and
        // Gaussian elimination without pivoting on an SPD matrix is
        // backward stable (Higham, Accuracy and Stability of Numerical
        // Algorithms, ch. 10, through its equivalence with Cholesky). The power-of-two row equilibration multiplies the
        // factors exactly (it scales rows of L̂ and Û by powers of two), so
        // it changes nothing. What stays large are some multipliers (20 for
        // the paper rotor: the equilibrated rows of y and θ differ in scale
        // by about `l²`), not the growth of U (0.98). Partial pivoting would
        // exchange rows for those multipliers and widen U from 6 to 10.
        // Checked: `BandInfo::growth` and the tests against faer's partially
        // pivoted LU.
        let order = (lu_kind == LuKind::Banded).then(|| {
            let part = band::components(n, &col_ptr, &row_idx);
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by_key(|&s| {
                let (dof, kind) = if s < 2 * nd { (s % nd, s / nd) } else { (s, 0) };
                (part[s], dof, kind)
            });
            order
        });
        Self::from_pattern_ordered(n, col_ptr, row_idx, e_val, a_val, h, lu_kind, order.map(|o| (o, false)))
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
        Self::from_pattern_ordered(n, col_ptr, row_idx, e_val, a_val, h, lu_kind, None)
    }

    /// As [`ImplicitStep::from_pattern`], with the band order given
    /// (position → index) and whether to pivot, for [`LuKind::Banded`];
    /// `None`: reverse Cuthill–McKee and threshold partial pivoting.
    #[allow(clippy::too_many_arguments)]
    fn from_pattern_ordered(
        n: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        e_val: Vec<f64>,
        a_val: Vec<f64>,
        h: f64,
        lu_kind: LuKind,
        order: Option<(Vec<usize>, bool)>,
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
        let banded = (lu_kind == LuKind::Banded).then(|| {
            let (rcm, components) = band::rcm_order(n, &col_ptr, &row_idx);
            let (order, pivoting) = order.unwrap_or((rcm, true));
            let mut pos = vec![0; n];
            for (p, &i) in order.iter().enumerate() {
                pos[i] = p;
            }
            let widths = band::bandwidths(&col_ptr, &row_idx, &pos);
            (order, pos, widths, components, pivoting)
        });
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
            banded: None,
            dense: OnceLock::new(),
        };
        if let Some((order, pos, widths, components, pivoting)) = banded {
            step.banded = Some(Banded {
                pivoting,
                order,
                pos,
                widths,
                components,
                lu: band::BandLu::default(),
                r_ptr: Vec::new(),
                r_col: Vec::new(),
                r_val: Vec::new(),
            });
        }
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
        self.dense = OnceLock::new();
        if let Some(b) = self.banded.as_mut() {
            b.lu = band::BandLu::factor(
                &self.col_ptr,
                &self.row_idx,
                self.lhs.val(),
                &b.pos,
                b.widths,
                b.pivoting,
            )?;
            // Π R by rows, for the predict's products on row-stored blocks.
            let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); self.n];
            for j in 0..self.n {
                for p in self.col_ptr[j]..self.col_ptr[j + 1] {
                    let v = self.rhs.val()[p];
                    if v != 0.0 {
                        rows[b.pos[self.row_idx[p]]].push((j, v));
                    }
                }
            }
            b.r_ptr.clear();
            b.r_col.clear();
            b.r_val.clear();
            b.r_ptr.push(0);
            for r in rows {
                for (j, v) in r {
                    b.r_col.push(j);
                    b.r_val.push(v);
                }
                b.r_ptr.push(b.r_col.len());
            }
            return Ok(());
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

    /// `L = S (E - h/2 Ã)` as faer's sparse matrix (same pattern as given,
    /// `S` the row equilibration): for studies of other factorisations.
    pub fn lhs_sparse(&self) -> faer::sparse::SparseColMatRef<'_, usize, f64> {
        self.lhs.as_ref()
    }

    /// The structure of the band factorisation, for [`LuKind::Banded`].
    pub fn band_info(&self) -> Option<BandInfo> {
        self.banded.as_ref().map(|b| BandInfo {
            lower: b.widths.0,
            upper: b.widths.1,
            upper_u: b.lu.ku,
            pivoting: b.pivoting,
            row_exchanges: b.lu.swapped(),
            growth: b.lu.growth,
            max_multiplier: b.lu.max_multiplier,
            components: b.components,
            solve_flops_per_rhs: b.lu.solve_flops_per_rhs(),
        })
    }

    /// The band order (position → original index), for [`LuKind::Banded`].
    pub fn band_order(&self) -> Option<&[usize]> {
        self.banded.as_ref().map(|b| b.order.as_slice())
    }

    /// `b ← (E - h/2 Ã)⁻¹ b` on `ncols` right-hand sides stored by rows
    /// (`b[i ncols + j]` = row `i`, right-hand side `j`), original state
    /// order. With [`LuKind::Banded`] this is the band kernel's own layout
    /// (plus the permutation `Π`); the faer kinds copy to column-major and
    /// back.
    ///
    /// # Panics
    /// If `b.len() != n ncols`.
    pub fn solve_rows_in_place(&self, b: &mut [f64], ncols: usize) {
        let n = self.n;
        assert_eq!(b.len(), n * ncols, "n rows of ncols values");
        if let Some(band) = &self.banded {
            // Π and S are applied inside the sweeps (the forward sweep reads
            // row `order[p]` scaled, the back sweep writes it): no extra pass.
            band.lu.solve_rows_with(b, ncols, Some((&band.order, &self.row_scale)));
        } else {
            let mut t = faer::Mat::<f64>::from_fn(n, ncols, |i, j| b[i * ncols + j]);
            let mut scratch = self.solve_scratch(ncols);
            self.solve_in_place(t.as_mut(), &mut scratch);
            for i in 0..n {
                for j in 0..ncols {
                    b[i * ncols + j] = t[(i, j)];
                }
            }
        }
    }

    /// The band kernel alone: `b ← (Π L Πᵀ)⁻¹ b` with the equilibrated
    /// `L`, `b` already in band order and scaled (`n` rows of `ncols`
    /// values); what [`ImplicitStep::solve_rows_in_place`] runs between its
    /// permutations, and what the predict runs (for the study's kernel
    /// timing, `lu_solve_n_rhs/banded-kernel`).
    ///
    /// # Panics
    /// If the kind is not [`LuKind::Banded`] or `b.len() != n ncols`.
    pub fn solve_band_rows_in_place(&self, b: &mut [f64], ncols: usize) {
        self.banded.as_ref().expect("LuKind::Banded").lu.solve_rows(b, ncols);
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
        if let Some(band) = &self.banded {
            // Columns to rows, the band solve (permutation inside; b is
            // already scaled), and back.
            let mut b = b;
            let (n, c) = (self.n, b.ncols());
            let mut t = vec![0.0; n * c];
            for (i, r) in t.chunks_exact_mut(c).enumerate() {
                for (j, v) in r.iter_mut().enumerate() {
                    *v = b[(i, j)];
                }
            }
            let ones = vec![1.0; n];
            band.lu.solve_rows_with(&mut t, c, Some((&band.order, &ones)));
            for (i, r) in t.chunks_exact(c).enumerate() {
                for (j, &v) in r.iter().enumerate() {
                    b[(i, j)] = v;
                }
            }
            return;
        }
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
    /// Panels of the banded predict's second half.
    panels: Vec<f64>,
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
    /// The predict of [`SparseBackend::predict_implicit`] on the band
    /// factors, every `n × n` block stored so that the band solve runs on
    /// contiguous rows (`P` is symmetric, so its columns are its rows):
    ///
    /// ```text
    /// Y₁ = Π R P                 (rows of R times rows of P)
    /// Y₁ ← (Π L Πᵀ)⁻¹ Y₁ = Π Φ P  (band solve on rows)
    /// G  = Φ P + D P[:, J]ᵀ      (Y₁ transposed into columns, un-permuted)
    /// Y₂ = Π R Gᵀ                (rows of R times columns of G)
    /// Y₂ ← Π Φ Gᵀ                (band solve on rows)
    /// out = (Φ Gᵀ)ᵀ + G[:, J] Dᵀ = G Fᵀ = F P Fᵀ   (rows of Y₂ copied un-permuted)
    /// ```
    ///
    /// The second half runs chunk by chunk of 32 columns of the result
    /// (`band::second_half`): the chunk's 32 rows of `G` transposed into a
    /// panel, `Π R Gᵀ` on the panel, the band sweeps on it and the rank-r
    /// term added on the way out, all in L2; no `n × n` transpose or second
    /// `n × n` intermediate.
    #[allow(clippy::too_many_arguments)]
    fn predict_banded(
        &mut self,
        p: &DMatrix<f64>,
        band: &Banded,
        columns: &[usize],
        values: &DMatrix<f64>,
        q: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let n = p.nrows();
        let y = self.g.as_mut_slice();
        band::csr_times_rows(&band.r_ptr, &band.r_col, &band.r_val, p.as_slice(), y, n);
        band.lu.solve_rows(y, n);
        // G = Φ P + D P[:, J]ᵀ (P symmetric: F P = Φ P + D P[J, :]), rows in
        // band order: row p of y is row order[p] of G.
        let ps = p.as_slice();
        for (pp, &i) in band.order.iter().enumerate() {
            let row = &mut y[pp * n..(pp + 1) * n];
            for (c, &jc) in columns.iter().enumerate() {
                let d = values[(i, c)];
                if d != 0.0 {
                    for (x, &v) in row.iter_mut().zip(&ps[jc * n..(jc + 1) * n]) {
                        *x += d * v;
                    }
                }
            }
        }
        band::second_half(
            band::SecondHalf {
                lu: &band.lu,
                order: &band.order,
                pos: &band.pos,
                r_ptr: &band.r_ptr,
                r_col: &band.r_col,
                r_val: &band.r_val,
                g: y,
                columns,
                values: values.as_slice(),
                out: out.as_mut_slice(),
            },
            &mut self.panels,
        );
        add_and_symmetrise_tiled(out, q);
    }

    fn predict_implicit(
        &mut self,
        p: &DMatrix<f64>,
        step: &ImplicitStep,
        columns: &[usize],
        values: &DMatrix<f64>,
        q: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        if let Some(band) = &step.banded {
            return self.predict_banded(p, band, columns, values, q, out);
        }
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

/// `out ← ((out + q) + (out + q)ᵀ) / 2`, the same sums as `*out += q`
/// followed by `symmetrise_in_place`, in 32 × 32 tiles (the untiled pair
/// loop reads one of the two triangles with stride `n`, a cache miss per
/// entry at `n = 1,034`).
fn add_and_symmetrise_tiled(out: &mut DMatrix<f64>, q: &DMatrix<f64>) {
    const T: usize = 32;
    let n = out.nrows();
    let (o, q) = (out.as_mut_slice(), q.as_slice());
    for j0 in (0..n).step_by(T) {
        for i0 in (j0..n).step_by(T) {
            for j in j0..(j0 + T).min(n) {
                for i in i0.max(j)..(i0 + T).min(n) {
                    let (lo, up) = (j * n + i, i * n + j);
                    if lo == up {
                        o[lo] += q[lo];
                    } else {
                        let avg = 0.5 * ((o[lo] + q[lo]) + (o[up] + q[up]));
                        o[lo] = avg;
                        o[up] = avg;
                    }
                }
            }
        }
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

/// Band LU of the implicit step's `L` ([`LuKind::Banded`]).
///
/// ```text
/// Π L Πᵀ = P₁ L₁ P₂ L₂ … U          (partial pivoting within the band, LAPACK gbtrf's scheme)
/// ```
///
/// `Π` is a symmetric, bandwidth-reducing permutation (reverse Cuthill–McKee
/// on each connected component of the pattern of `L + Lᵀ`, see
/// [`band_order`]). For the rotor it splits the state into its
/// independent parts (the two bending planes and the two parameters) and
/// numbers each plane node by node, `[y, θx, ẏ, θ̇x]` (or the other plane's
/// four), so that `L` has lower and upper bandwidth 7.
///
/// Pivoting: rows are exchanged when a sub-diagonal entry in the band is
/// larger than the diagonal one. After the power-of-two row equilibration
/// this does not happen for the rotor (the pivots are the displacement rows'
/// 1 and the Schur complement `M + h/2 D + h²/4 K` of the velocity rows,
/// symmetric positive definite), so `U` keeps the upper bandwidth 7; the
/// factorisation measures the bandwidth of the `U` it produced and the solve
/// runs over that, so a matrix that needs exchanges still gets a correct
/// (wider) solve.
///
/// The solve works on right-hand sides stored by rows (row `i` of all `c`
/// right-hand sides contiguous), in chunks of columns that stay in L2, with
/// the inner loops across the right-hand sides (vectorised, AVX2 / AVX-512
/// picked at run time by `pulp`).
mod band {
    use crate::EkfError;

    /// Right-hand-side columns per chunk of the solve: 32 doubles per row
    /// (4 AVX-512 or 8 AVX2 registers of accumulators); a chunk of the
    /// 1,034-state rotor is 265 kB, so forward and back sweeps stay in L2.
    const CHUNK: usize = 32;
    /// Narrower chunk for the tail of the columns.
    const TAIL: usize = 8;
    /// Threshold of the partial pivoting: the diagonal entry is kept as
    /// pivot if it is at least this fraction of the largest entry below it
    /// in its column (UMFPACK's default pivot tolerance; the growth per
    /// step is bounded by `1 + 1 / 0.1`). With the rotor's order no
    /// exchange happens (test `band_structure_of_the_rotor`).
    const PIVOT_THRESHOLD: f64 = 0.1;

    /// Lower and upper bandwidth of the pattern under `pos` (original index
    /// → position).
    pub(super) fn bandwidths(col_ptr: &[usize], row_idx: &[usize], pos: &[usize]) -> (usize, usize) {
        let (mut kl, mut ku) = (0, 0);
        for j in 0..col_ptr.len() - 1 {
            for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
                let (pi, pj) = (pos[i], pos[j]);
                if pi > pj {
                    kl = kl.max(pi - pj);
                } else {
                    ku = ku.max(pj - pi);
                }
            }
        }
        (kl, ku)
    }

    /// Connected component of each index in the symmetrised pattern,
    /// numbered in the order of their smallest index.
    pub(super) fn components(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> Vec<usize> {
        // union–find over the non-zeros
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut v: usize) -> usize {
            while parent[v] != v {
                parent[v] = parent[parent[v]];
                v = parent[v];
            }
            v
        }
        for j in 0..n {
            for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        let mut label = vec![usize::MAX; n];
        let mut next = 0;
        (0..n)
            .map(|v| {
                let r = root(&mut parent, v);
                if label[r] == usize::MAX {
                    label[r] = next;
                    next += 1;
                }
                label[r]
            })
            .collect()
    }

    /// Reverse Cuthill–McKee order of the symmetrised pattern, component by
    /// component (each from a pseudo-peripheral start node, George–Liu).
    /// Returns `order` (position → original index) and the number of
    /// connected components.
    pub(super) fn rcm_order(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> (Vec<usize>, usize) {
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
        for j in 0..n {
            for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
                if i != j {
                    adj[i].push(j);
                    adj[j].push(i);
                }
            }
        }
        for a in &mut adj {
            a.sort_unstable();
            a.dedup();
        }
        let bfs_levels = |start: usize, mask: &[bool]| -> Vec<Vec<usize>> {
            let mut seen = vec![false; n];
            seen[start] = true;
            let mut levels = vec![vec![start]];
            loop {
                let mut next = Vec::new();
                for &v in levels.last().expect("one level at least") {
                    for &w in &adj[v] {
                        if !seen[w] && !mask[w] {
                            seen[w] = true;
                            next.push(w);
                        }
                    }
                }
                if next.is_empty() {
                    return levels;
                }
                levels.push(next);
            }
        };
        let mut placed = vec![false; n];
        let mut order = Vec::with_capacity(n);
        let mut components = 0;
        while let Some(seed) = (0..n).filter(|&v| !placed[v]).min_by_key(|&v| adj[v].len()) {
            components += 1;
            // Pseudo-peripheral node: walk to a minimum-degree node of the
            // last BFS level while the eccentricity grows.
            let mut start = seed;
            let mut levels = bfs_levels(start, &placed);
            loop {
                let far = *levels
                    .last()
                    .expect("one level at least")
                    .iter()
                    .min_by_key(|&&v| adj[v].len())
                    .expect("non-empty level");
                let l2 = bfs_levels(far, &placed);
                if l2.len() > levels.len() {
                    start = far;
                    levels = l2;
                } else {
                    break;
                }
            }
            // Cuthill–McKee: breadth first, neighbours by increasing degree.
            let first = order.len();
            placed[start] = true;
            order.push(start);
            let mut head = first;
            while head < order.len() {
                let v = order[head];
                head += 1;
                let mut nb: Vec<usize> = adj[v].iter().copied().filter(|&w| !placed[w]).collect();
                nb.sort_by_key(|&w| (adj[w].len(), w));
                for w in nb {
                    placed[w] = true;
                    order.push(w);
                }
            }
            order[first..].reverse();
        }
        (order, components)
    }

    /// The factors of `Π L Πᵀ` (see the parent docs).
    #[derive(Debug, Clone, PartialEq, Default)]
    pub(super) struct BandLu {
        pub(super) n: usize,
        /// Lower bandwidth of `Π L Πᵀ` (multipliers per column).
        pub(super) kl: usize,
        /// Upper bandwidth of the computed `U`.
        pub(super) ku: usize,
        /// `max |u_ij| / max |a_ij|`.
        pub(super) growth: f64,
        /// `max |l_ij|`.
        pub(super) max_multiplier: f64,
        /// `piv[j]`: the row exchanged with row `j` at step `j`.
        piv: Vec<usize>,
        /// Whether any exchange happened (then the forward sweep follows
        /// the steps; otherwise it runs row by row, the same sums).
        swapped: bool,
        /// Multipliers: column form `lcol[j kl + t]` = `l(j + 1 + t, j)`.
        lcol: Vec<f64>,
        /// Row form (no exchanges): `lrow[i kl + t]` = `l(i, i - kl + t)`.
        lrow: Vec<f64>,
        /// `U` by rows, strictly upper part: `u[i ku + t - 1]` = `u(i, i + t)`.
        u: Vec<f64>,
        /// `1 / u(i, i)`.
        inv_diag: Vec<f64>,
    }

    impl BandLu {
        /// Factorises `Π A Πᵀ` for `A` given column-compressed, `pos` the
        /// position of each original index, `(kl, ku)` the bandwidths of
        /// the permuted pattern.
        pub(super) fn factor(
            col_ptr: &[usize],
            row_idx: &[usize],
            val: &[f64],
            pos: &[usize],
            (kl, ku): (usize, usize),
            pivoting: bool,
        ) -> Result<Self, EkfError> {
            let n = col_ptr.len() - 1;
            let w = 2 * kl + ku + 1;
            // Row-major band: a(i, j) at i w + (j + kl - i), j - i in [-kl, kl + ku].
            let at = |i: usize, j: usize| i * w + j + kl - i;
            let mut a = vec![0.0; n * w];
            for j in 0..n {
                for p in col_ptr[j]..col_ptr[j + 1] {
                    a[at(pos[row_idx[p]], pos[j])] += val[p];
                }
            }
            let mut piv = vec![0; n];
            let mut lcol = vec![0.0; n * kl];
            for j in 0..n {
                let last = (j + kl).min(n - 1);
                let right = (j + kl + ku).min(n - 1);
                // Threshold partial pivoting: keep the diagonal unless it is
                // below PIVOT_THRESHOLD times the largest candidate.
                let mut p = j;
                for i in j + 1..=last {
                    if a[at(i, j)].abs() > a[at(p, j)].abs() {
                        p = i;
                    }
                }
                if !pivoting || a[at(j, j)].abs() >= PIVOT_THRESHOLD * a[at(p, j)].abs() {
                    p = j;
                }
                let d = a[at(p, j)];
                if d == 0.0 || !d.is_finite() {
                    return Err(EkfError::BadSetting {
                        name: "implicit step matrix E - h/2 Ã".into(),
                        value: format!("zero or non-finite pivot {d} in column {j} of the band LU"),
                        reason: "the band LU must succeed (E - h/2 Ã non-singular)",
                    });
                }
                piv[j] = p;
                if p != j {
                    for k in j..=right {
                        a.swap(at(j, k), at(p, k));
                    }
                }
                for i in j + 1..=last {
                    let l = a[at(i, j)] / d;
                    a[at(i, j)] = 0.0;
                    lcol[j * kl + (i - j - 1)] = l;
                    if l != 0.0 {
                        for k in j + 1..=right {
                            a[at(i, k)] -= l * a[at(j, k)];
                        }
                    }
                }
            }
            let swapped = piv.iter().enumerate().any(|(j, &p)| p != j);
            // Bandwidth of the U produced (kl + ku at most).
            let mut ku_u = 0;
            for i in 0..n {
                for t in 1..=(kl + ku).min(n - 1 - i) {
                    if a[at(i, i + t)] != 0.0 {
                        ku_u = ku_u.max(t);
                    }
                }
            }
            let a_max = val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let u_max = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let l_max = lcol.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let mut u = vec![0.0; n * ku_u];
            let mut inv_diag = vec![0.0; n];
            for i in 0..n {
                inv_diag[i] = 1.0 / a[at(i, i)];
                for t in 1..=ku_u.min(n - 1 - i) {
                    u[i * ku_u + t - 1] = a[at(i, i + t)];
                }
            }
            let mut lrow = vec![0.0; n * kl];
            if !swapped {
                for j in 0..n {
                    for t in 0..kl.min(n - 1 - j) {
                        let i = j + 1 + t;
                        lrow[i * kl + (j + kl - i)] = lcol[j * kl + t];
                    }
                }
            }
            Ok(Self {
                n,
                kl,
                ku: ku_u,
                growth: u_max / a_max,
                max_multiplier: l_max,
                piv,
                swapped,
                lcol,
                lrow,
                u,
                inv_diag,
            })
        }

        /// Whether partial pivoting exchanged rows.
        pub(super) fn swapped(&self) -> bool {
            self.swapped
        }

        /// Flops of one solve per right-hand side, as the kernel runs them:
        /// a multiply and a subtraction per stored multiplier and per
        /// stored entry of `U` (zeros inside the band included), one
        /// multiplication per row.
        pub(super) fn solve_flops_per_rhs(&self) -> usize {
            let n = self.n;
            let lower: usize = (0..n).map(|i| i.min(self.kl)).sum();
            let upper: usize = (0..n).map(|i| (n - 1 - i).min(self.ku)).sum();
            2 * (lower + upper) + n
        }

        /// `b ← (Π L Πᵀ)⁻¹ b`, `b` holding `n` rows of `ncols` values each
        /// (row `i` at `b[i ncols..(i + 1) ncols]`).
        pub(super) fn solve_rows(&self, b: &mut [f64], ncols: usize) {
            self.solve_rows_with(b, ncols, None);
        }

        /// As [`BandLu::solve_rows`] with `b` in the original order and
        /// scaling: `b ← Πᵀ (Π L Πᵀ)⁻¹ Π S b` for `perm = (order, S)`
        /// (position `p` reads row `order[p]` times `S[order[p]]`).
        pub(super) fn solve_rows_with(&self, b: &mut [f64], ncols: usize, perm: Option<(&[usize], &[f64])>) {
            assert_eq!(b.len(), self.n * ncols, "right-hand sides: n rows of ncols");
            pulp::Arch::new().dispatch(Solve {
                lu: self,
                b,
                ncols,
                perm,
            });
        }
    }

    struct Solve<'a> {
        lu: &'a BandLu,
        b: &'a mut [f64],
        ncols: usize,
        perm: Option<(&'a [usize], &'a [f64])>,
    }

    impl pulp::WithSimd for Solve<'_> {
        type Output = ();

        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let Self { lu, b, ncols, perm } = self;
            // Each chunk of columns is swept in a contiguous panel (n rows
            // of W): the sweeps then run on consecutive addresses in L2
            // instead of one 4 kB page per row. The forward sweep reads the
            // chunk from `b` and writes the panel, the back sweep writes
            // both, so the panel costs no extra pass.
            let mut panel = vec![0.0; lu.n * CHUNK.min(ncols)];
            let mut c0 = 0;
            while c0 < ncols {
                if c0 + CHUNK <= ncols {
                    sweep::<CHUNK>(lu, b, ncols, c0, &mut panel, perm);
                    c0 += CHUNK;
                } else if c0 + TAIL <= ncols {
                    sweep::<TAIL>(lu, b, ncols, c0, &mut panel, perm);
                    c0 += TAIL;
                } else {
                    sweep::<1>(lu, b, ncols, c0, &mut panel, perm);
                    c0 += 1;
                }
            }
        }
    }

    /// `W` values of `b` from `start`, times `scale` if given. A function,
    /// not a closure, so that it is inlined into the vectorised sweep (the
    /// closure was not, and ran on SSE registers: `perf annotate`).
    #[inline(always)]
    fn load_row<const W: usize>(b: &[f64], start: usize, scale: Option<f64>) -> [f64; W] {
        let mut v: [f64; W] = b[start..start + W].try_into().expect("W values");
        if let Some(s) = scale {
            for x in &mut v {
                *x *= s;
            }
        }
        v
    }

    /// Forward and back substitution on columns `c0 .. c0 + W` of `b`
    /// (`n` rows of `ncols`), through `panel` (`n W` values or more); with
    /// `perm = (order, scale)` position `p` is row `order[p]` of `b`,
    /// scaled by `scale[order[p]]` on the way in.
    #[inline(always)]
    fn sweep<const W: usize>(
        lu: &BandLu,
        b: &mut [f64],
        ncols: usize,
        c0: usize,
        panel: &mut [f64],
        perm: Option<(&[usize], &[f64])>,
    ) {
        let (n, kl, ku) = (lu.n, lu.kl, lu.ku);
        let src = |i: usize| perm.map_or(i, |(o, _)| o[i]) * ncols + c0;
        let load = |b: &[f64], i: usize| load_row::<W>(b, src(i), perm.map(|(o, s)| s[o[i]]));
        let at = |i: usize| i * W;
        if lu.swapped {
            // Column form, exchanges interleaved (LAPACK gbtrs).
            for i in 0..n {
                let d = at(i);
                panel[d..d + W].copy_from_slice(&load(b, i));
            }
            for j in 0..n {
                let p = lu.piv[j];
                if p != j {
                    for l in 0..W {
                        panel.swap(at(j) + l, at(p) + l);
                    }
                }
                let xj: [f64; W] = panel[at(j)..at(j) + W].try_into().expect("W values");
                for t in 0..kl.min(n - 1 - j) {
                    let m = lu.lcol[j * kl + t];
                    let bi = &mut panel[at(j + 1 + t)..at(j + 1 + t) + W];
                    for l in 0..W {
                        bi[l] -= m * xj[l];
                    }
                }
            }
        } else {
            // Row form: the same subtractions in the same order, each row
            // accumulated in registers and written once.
            for i in 0..n {
                let mut acc = load(b, i);
                let t0 = kl - i.min(kl);
                for t in t0..kl {
                    let m = lu.lrow[i * kl + t];
                    let k = i + t - kl;
                    let bk = &panel[at(k)..at(k) + W];
                    for l in 0..W {
                        acc[l] -= m * bk[l];
                    }
                }
                panel[at(i)..at(i) + W].copy_from_slice(&acc);
            }
        }
        for i in (0..n).rev() {
            let mut acc: [f64; W] = panel[at(i)..at(i) + W].try_into().expect("W values");
            for t in 1..=ku.min(n - 1 - i) {
                let m = lu.u[i * ku + t - 1];
                let bk = &panel[at(i + t)..at(i + t) + W];
                for l in 0..W {
                    acc[l] -= m * bk[l];
                }
            }
            let d = lu.inv_diag[i];
            for v in &mut acc {
                *v *= d;
            }
            panel[at(i)..at(i) + W].copy_from_slice(&acc);
            b[src(i)..src(i) + W].copy_from_slice(&acc);
        }
    }

    /// The banded predict's second half (see `predict_banded`).
    pub(super) struct SecondHalf<'a> {
        pub(super) lu: &'a BandLu,
        pub(super) order: &'a [usize],
        pub(super) pos: &'a [usize],
        pub(super) r_ptr: &'a [usize],
        pub(super) r_col: &'a [usize],
        pub(super) r_val: &'a [f64],
        /// `G` by rows in band order (row `p` is row `order[p]` of `G`).
        pub(super) g: &'a [f64],
        pub(super) columns: &'a [usize],
        /// `D`, `n × r` column-major.
        pub(super) values: &'a [f64],
        /// `F P Fᵀ` before symmetrisation (`n × n`).
        pub(super) out: &'a mut [f64],
    }

    /// `out ← G Fᵀ` chunk by chunk: for columns `j0 .. j0 + W` of
    /// `Φ Gᵀ`, `T = G[j0.., :]ᵀ` (a panel), `Y = Π R T`, `Y ← (Π L Πᵀ)⁻¹ Y`,
    /// and `out[i, j0 + l] = Y[pos(i), l] + Σ_c D[i, c] G[j0 + l, J_c]`, with
    /// `out` read as row-major: its column-major reading is
    /// `(Φ Gᵀ + D G[:, J]ᵀ)ᵀ = G Fᵀ`.
    pub(super) fn second_half(args: SecondHalf<'_>, panels: &mut Vec<f64>) {
        let n = args.lu.n;
        panels.resize(3 * n * CHUNK + CHUNK * args.columns.len(), 0.0);
        pulp::Arch::new().dispatch(SecondHalfOp { args, panels });
    }

    struct SecondHalfOp<'a, 'b> {
        args: SecondHalf<'a>,
        panels: &'b mut [f64],
    }

    impl pulp::WithSimd for SecondHalfOp<'_, '_> {
        type Output = ();

        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let Self { mut args, panels } = self;
            let n = args.lu.n;
            let mut j0 = 0;
            while j0 < n {
                if j0 + CHUNK <= n {
                    half_chunk::<CHUNK>(&mut args, panels, j0);
                    j0 += CHUNK;
                } else if j0 + TAIL <= n {
                    half_chunk::<TAIL>(&mut args, panels, j0);
                    j0 += TAIL;
                } else {
                    half_chunk::<1>(&mut args, panels, j0);
                    j0 += 1;
                }
            }
        }
    }

    #[inline(always)]
    fn half_chunk<const W: usize>(a: &mut SecondHalf<'_>, panels: &mut [f64], j0: usize) {
        let n = a.lu.n;
        let r = a.columns.len();
        let (t, rest) = panels.split_at_mut(n * CHUNK);
        let (y, rest) = rest.split_at_mut(n * CHUNK);
        let (scratch, gj) = rest.split_at_mut(n * CHUNK);
        let (t, y) = (&mut t[..n * W], &mut y[..n * W]);
        // T[k][l] = G[j0 + l, k]
        for l in 0..W {
            let src = &a.g[a.pos[j0 + l] * n..a.pos[j0 + l] * n + n];
            for (k, &v) in src.iter().enumerate() {
                t[k * W + l] = v;
            }
        }
        // Y[p] = Σ_q R[order[p], col_q] T[col_q]  (the sums of csr_times_rows)
        for (p, yp) in y.chunks_exact_mut(W).enumerate() {
            let mut acc = [0.0f64; W];
            for q in a.r_ptr[p]..a.r_ptr[p + 1] {
                let v = a.r_val[q];
                let tk = &t[a.r_col[q] * W..a.r_col[q] * W + W];
                for l in 0..W {
                    acc[l] += v * tk[l];
                }
            }
            yp.copy_from_slice(&acc);
        }
        sweep::<W>(a.lu, y, W, 0, scratch, None);
        // G[j0 + l, J_c]
        for l in 0..W {
            for (c, &jc) in a.columns.iter().enumerate() {
                gj[l * r + c] = a.g[a.pos[j0 + l] * n + jc];
            }
        }
        for (p, yp) in y.chunks_exact(W).enumerate() {
            let i = a.order[p];
            let dst = &mut a.out[i * n + j0..i * n + j0 + W];
            for l in 0..W {
                let mut v = yp[l];
                for c in 0..r {
                    v += a.values[c * n + i] * gj[l * r + c];
                }
                dst[l] = v;
            }
        }
    }

    /// `out` row `p` ← `Σ_q vals[q] src[cols[q]]` over row `p` of a
    /// compressed-row matrix (`rows[p]..rows[p + 1]`), each `src` row
    /// `ncols` contiguous values: a sparse matrix times a dense one stored
    /// by rows, vectorised across the columns.
    pub(super) fn csr_times_rows(
        row_ptr: &[usize],
        cols: &[usize],
        vals: &[f64],
        src: &[f64],
        out: &mut [f64],
        ncols: usize,
    ) {
        pulp::Arch::new().dispatch(CsrRows {
            row_ptr,
            cols,
            vals,
            src,
            out,
            ncols,
        });
    }

    struct CsrRows<'a> {
        row_ptr: &'a [usize],
        cols: &'a [usize],
        vals: &'a [f64],
        src: &'a [f64],
        out: &'a mut [f64],
        ncols: usize,
    }

    impl pulp::WithSimd for CsrRows<'_> {
        type Output = ();

        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let Self {
                row_ptr,
                cols,
                vals,
                src,
                out,
                ncols,
            } = self;
            for (p, o) in out.chunks_exact_mut(ncols).enumerate() {
                o.fill(0.0);
                for q in row_ptr[p]..row_ptr[p + 1] {
                    let (v, s) = (vals[q], &src[cols[q] * ncols..(cols[q] + 1) * ncols]);
                    for (x, &y) in o.iter_mut().zip(s) {
                        *x += v * y;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A general pattern through [`ImplicitStep::from_pattern`] (reverse
    /// Cuthill–McKee, threshold partial pivoting): a scrambled banded
    /// matrix with small diagonal entries, so that rows must be exchanged.
    /// The band solve equals a dense LU solve of the same `L` to 1e-13
    /// relative (κ(L) is about 1e2 here), for 1, 8, 33 and 40
    /// right-hand sides (every chunk width of the kernel).
    #[test]
    fn pivoted_band_lu_on_a_scrambled_pattern() {
        let n = 60;
        // a band of half-width 3 in the order i, scrambled by σ(i) = 17 i mod 60
        let sigma = |i: usize| (17 * i) % n;
        let mut cols: Vec<Vec<(usize, f64, f64)>> = vec![Vec::new(); n];
        for i in 0..n {
            for j in i.saturating_sub(3)..(i + 4).min(n) {
                let a = if i == j {
                    0.01
                } else {
                    ((i * 31 + j * 7) % 13) as f64 / 6.0 - 1.0
                };
                cols[sigma(j)].push((sigma(i), if i == j { 1.0 } else { 0.0 }, a));
            }
        }
        let mut col_ptr = vec![0];
        let (mut row_idx, mut e_val, mut a_val) = (Vec::new(), Vec::new(), Vec::new());
        for c in &mut cols {
            c.sort_by_key(|t| t.0);
            for &(i, e, a) in c.iter() {
                row_idx.push(i);
                e_val.push(e);
                a_val.push(a);
            }
            col_ptr.push(row_idx.len());
        }
        // h = 2 makes L = E - Ã: diagonal 0.99, off-diagonals up to 1.
        let step = ImplicitStep::from_pattern(n, col_ptr, row_idx, e_val, a_val, 2.0, LuKind::Banded).unwrap();
        let info = step.band_info().unwrap();
        assert!(info.pivoting && info.row_exchanges, "{info:?}");
        assert_eq!(info.components, 1);
        assert!(
            info.lower <= 6 && info.upper <= 6,
            "RCM should find a narrow band: {info:?}"
        );
        let l = step.lhs_dense();
        for c in [1, 8, 33, 40] {
            let b = DMatrix::from_fn(n, c, |i, j| ((i * 5 + j * 3) % 11) as f64 - 5.0);
            let mut x = b.clone();
            let mut scratch = step.solve_scratch(c);
            step.solve_in_place(
                MatMut::from_column_major_slice_mut(x.as_mut_slice(), n, c),
                &mut scratch,
            );
            // L is equilibrated: L x = S b
            let sb = DMatrix::from_fn(n, c, |i, j| step.row_scale[i] * b[(i, j)]);
            let want = l.clone().lu().solve(&sb).unwrap();
            let err = (&x - &want).norm() / want.norm();
            assert!(err <= 1e-13, "{c} right-hand sides: {err:.1e}");
        }
    }
}
