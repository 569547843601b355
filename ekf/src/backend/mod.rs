//! Covariance back ends: the operations of the filter whose cost grows with
//! `n²` or `n³`, behind one trait. The filter itself (`crate::Ekf`) does the
//! `O(n m²)` rest once, for every back end.
//!
//! Why the interface sits at this level, and not at single matrix products:
//! a structure-exploiting back end gains by changing *which* products it
//! forms (a selection `H` makes `P Hᵀ` a gather; the Joseph form becomes a
//! rank-`2m` update), so the unit a back end may replace is a covariance
//! operation. Inside, the dense and structured back ends are written once
//! against [`crate::DenseKernels`] and run on nalgebra or faer.
//!
//! | back end | predict `F P Fᵀ + Q` | update (eq. 41) |
//! |---|---|---|
//! | [`DenseBackend`] | forms `F`; two full products, `4 n³` flops | forms `I - K H`; two full products, `4 n³` flops |
//! | [`StructuredBackend`] | `F₀ P` plus rank-`r` terms, lower half of `(F P) Fᵀ`: `3 n³` flops (faer), never forms `F` | `P + K Vᵀ + V Kᵀ`, lower half: `2 n² m` flops, never forms `K H` |
//!
//! | [`ModalBackend`] | for [`Jacobian::BlockLowRank`] `F = Λ + L Rᵀ`: `W = P Λᵀ` (`O(n² b̄)`), then one sweep of the lower half (`Λ W`, `Q`, rank-`2r` terms `O(n² r)`) writing both halves | `U = P⁻ Hᵀ` by a register-tile panel product, `P⁺` by the same sweep in its plain mode (rank-`2m` Joseph terms on `P⁻`); `Ekf::step` runs both in one call ([`Backend::prior_cross_covariance`]), bit for bit the separate path, or, where every block of `Λ` is 1 × 1 or a nearly normal 2 × 2 ([`BlockDiagonalMatrix::allows_one_sweep`]), `U` from the old `P` and `P⁺` in one sweep (rank `2r + m`), to rounding |
//! | [`SparseBackend`] | for [`Jacobian::SparseImplicit`]: sparse `R P`, LU solves `L⁻¹ (·)` with `n` right-hand sides, twice; never forms `Φ` | as the structured one |
//!
//! The sparse back end's Jacobian is the implicit step of `E η̇ = Ã η`
//! ([`ImplicitStep`]); the other back ends take its dense `Φ`.

mod dense;
mod modal;
mod sparse;
mod structured;

pub use dense::DenseBackend;
pub use modal::{BlockDiagonalMatrix, ModalBackend};
pub use sparse::{ImplicitStep, LuKind, SparseBackend};
pub use structured::StructuredBackend;

use nalgebra::DMatrix;

/// The process Jacobian of one step, as the back end sees it.
#[derive(Debug, Clone, Copy)]
pub enum Jacobian<'a> {
    /// The full `n × n` matrix `F`.
    Dense(&'a DMatrix<f64>),
    /// `F = base + Σ_c values[:, c] e_{columns[c]}ᵀ`.
    BasePlusColumns {
        /// Constant part `F₀` (`n × n`).
        base: &'a DMatrix<f64>,
        /// Columns touched by the correction.
        columns: &'a [usize],
        /// The correction's non-zero columns (`n × r`).
        values: &'a DMatrix<f64>,
    },
    /// `F = L⁻¹ R + Σ_c values[:, c] e_{columns[c]}ᵀ` with the sparse
    /// implicit step `step`.
    SparseImplicit {
        /// The implicit step `Φ = L⁻¹ R`.
        step: &'a ImplicitStep,
        /// Columns touched by the correction.
        columns: &'a [usize],
        /// The correction's non-zero columns (`n × r`).
        values: &'a DMatrix<f64>,
    },
    /// `F = base + L Rᵀ` with a block-diagonal `base` (the modal transition
    /// `Λ`) and `values = [L | R]` (`n × 2r`: `L` the first `r` columns, `R`
    /// the last `r`), of which only the first `pairs` pairs (columns
    /// `0 .. pairs` and `r .. r + pairs`) are read. A pair whose `L` or `R`
    /// column is zero is skipped by [`ModalBackend`]; other back ends
    /// assemble the dense `F`.
    BlockLowRank {
        /// The block-diagonal part `Λ`.
        base: &'a BlockDiagonalMatrix,
        /// `[L | R]`, `n × 2r`.
        values: &'a DMatrix<f64>,
        /// The pairs in use, `≤ r` (the rest of `values` is not read).
        pairs: usize,
    },
}

/// `out ← base + L Rᵀ` (the dense `F` of [`Jacobian::BlockLowRank`]) from
/// the first `pairs` pairs of `values`, `O(n² pairs)`.
pub(crate) fn assemble_block_low_rank(
    base: &BlockDiagonalMatrix,
    values: &DMatrix<f64>,
    pairs: usize,
    out: &mut DMatrix<f64>,
) {
    let r = values.ncols() / 2;
    assert!(pairs <= r, "pairs in use: at most the rank");
    out.fill(0.0);
    for (s, b) in base.blocks() {
        out.view_mut((s, s), b.shape()).copy_from(b);
    }
    if pairs > 0 {
        out.gemm(
            1.0,
            &values.columns(0, pairs),
            &values.columns(r, pairs).transpose(),
            1.0,
        );
    }
}

impl<'a> Jacobian<'a> {
    /// The same Jacobian with a sparse implicit step replaced by its dense
    /// `Φ` (for back ends without sparse kernels).
    pub(crate) fn densified(self) -> Jacobian<'a> {
        match self {
            Jacobian::SparseImplicit { step, columns, values } => Jacobian::BasePlusColumns {
                base: step.dense_transition(),
                columns,
                values,
            },
            other => other,
        }
    }
}

/// The measurement Jacobian of one update, as the back end sees it.
#[derive(Debug, Clone, Copy)]
pub enum Observation<'a> {
    /// `H` selects the entries `x[indices[0]], x[indices[1]], …`.
    Selection(&'a [usize]),
    /// The full `m × n` matrix `H`.
    Dense(&'a DMatrix<f64>),
}

/// The covariance operations of an EKF step.
///
/// Contract: `p` is exactly symmetric on entry; every output covariance is
/// written to `out` (the filter swaps it in only if it is finite, so a
/// diverged filter keeps its last finite `P`) and is exactly symmetric on
/// return (the filter's "symmetrise P after each step"). Between two calls
/// of [`Backend::prepare`], `q` is the same matrix in every call (the
/// filter's `Q`, fixed when it is built), so a back end may keep products
/// of it.
pub trait Backend: std::fmt::Debug {
    /// Name used in reports and bench ids, e.g. `"dense-faer"`.
    fn name(&self) -> String;

    /// Allocates workspaces for state dimension `n` and measurement
    /// dimension `m`; called once by [`crate::Ekf::new`].
    fn prepare(&mut self, n: usize, m: usize);

    /// `out ← F P Fᵀ + Q` (eq. 37).
    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>);

    /// `u ← P Hᵀ` (`n × m`), the cross covariance that gives the innovation
    /// covariance `S = H U + R` and the gain `K = U S⁻¹` (eq. 40).
    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>);

    /// `out ← (I - K H) P (I - K H)ᵀ + K R Kᵀ` (eq. 41), for any gain `K`.
    /// `u = P Hᵀ` and `s = H P Hᵀ + R` of this update are passed for back
    /// ends that use them.
    #[allow(clippy::too_many_arguments)]
    fn joseph_update(
        &mut self,
        p: &DMatrix<f64>,
        h: Observation<'_>,
        k: &DMatrix<f64>,
        r: &DMatrix<f64>,
        u: &DMatrix<f64>,
        s: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    );

    /// Fused step, first half: `u ← P⁻ Hᵀ` for `P⁻ = F P Fᵀ + Q`, so that
    /// the filter can compute `S`, the NIS and the gate's decision before
    /// the update; the back end may keep `P⁻` for the second half. `u` must
    /// be the product with the `P⁻` that [`Backend::fused_covariance`]
    /// updates, to rounding of that product: the Joseph form
    /// `P⁻ - K Uᵀ - U Kᵀ + K S Kᵀ` forgives errors in `K` but not a `U`
    /// that belongs to another `P⁻`. An algebraically equal `U` computed
    /// from the old `P` meets this only where the sums it reorders do not
    /// cancel much: it made the modal filter diverge at 128 elements
    /// (blocks of 301 states), and [`crate::ModalBackend`] takes it only
    /// where `Λ` has 1 × 1 and nearly normal 2 × 2 blocks. A back end that
    /// does not form `P⁻` here may return `true` for a `P⁻` that is not
    /// finite: [`Backend::fused_covariance`] then reports `out` not finite.
    /// Returns `false` (leaving `u` unspecified) if the back end has no
    /// fused path for this `f` and `h`: the filter then calls
    /// [`Backend::predict_covariance`], [`Backend::cross_covariance`] and
    /// [`Backend::joseph_update`] one after the other (the default).
    fn prior_cross_covariance(
        &mut self,
        p: &DMatrix<f64>,
        f: Jacobian<'_>,
        q: &DMatrix<f64>,
        h: Observation<'_>,
        u: &mut DMatrix<f64>,
    ) -> bool {
        let _ = (p, f, q, h, u);
        false
    }

    /// Fused step, second half, called only after
    /// [`Backend::prior_cross_covariance`] returned `true` for the same
    /// `p`, `f`, `q` and `h`: `out ← P⁻` if `update` is `None` (the gate
    /// rejected the measurement), otherwise the Joseph form (eq. 41) of the
    /// update of `P⁻` with the given terms (`u = P⁻ Hᵀ` from the first
    /// half). Same output contract as the other operations.
    ///
    /// Returns whether every entry of `out` is finite (the filter keeps the
    /// old `P` and takes the separate path otherwise), so that a back end
    /// can check the values as it writes them instead of in a second pass
    /// over `out`; the answer must be exactly that of such a pass.
    ///
    /// The default forms `P⁻` with [`Backend::predict_covariance`], updates
    /// a copy of it with [`Backend::joseph_update`] and then checks `out`.
    fn fused_covariance(
        &mut self,
        p: &DMatrix<f64>,
        f: Jacobian<'_>,
        q: &DMatrix<f64>,
        h: Observation<'_>,
        update: Option<UpdateTerms<'_>>,
        out: &mut DMatrix<f64>,
    ) -> bool {
        self.predict_covariance(p, f, q, out);
        if let Some(t) = update {
            let prior = out.clone();
            self.joseph_update(&prior, h, t.gain, t.r, t.u, t.s, out);
        }
        crate::linalg::simd::all_finite(out.as_slice())
    }
}

/// The terms of a measurement update passed to
/// [`Backend::fused_covariance`].
#[derive(Debug, Clone, Copy)]
pub struct UpdateTerms<'a> {
    /// The gain `K` (`n × m`).
    pub gain: &'a DMatrix<f64>,
    /// The measurement noise `R` (`m × m`).
    pub r: &'a DMatrix<f64>,
    /// `U = P⁻ Hᵀ` (`n × m`).
    pub u: &'a DMatrix<f64>,
    /// `S = H P⁻ Hᵀ + R` (`m × m`).
    pub s: &'a DMatrix<f64>,
}

/// Copies the strict lower triangle onto the upper one.
pub(crate) fn mirror_lower(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    crate::linalg::simd::mirror_lower(a.as_mut_slice(), n);
}

/// `out[:, c] ← a[:, columns[c]]`.
pub(crate) fn gather_columns(a: &DMatrix<f64>, columns: &[usize], out: &mut DMatrix<f64>) {
    for (c, &col) in columns.iter().enumerate() {
        out.column_mut(c).copy_from(&a.column(col));
    }
}
