//! The two model traits the filter is written against, the structure
//! declarations that let a back end exploit sparsity, and two ready-made
//! measurement models.

use nalgebra::{DMatrix, DVector};

/// How the Jacobian `F_k = ∂f/∂x` of a process model is given. Declared once,
/// when the filter is built; the values are filled every step by
/// [`ProcessModel::jacobian`].
#[derive(Debug, Clone, PartialEq)]
pub enum JacobianStructure {
    /// A general `n × n` matrix, filled completely every step.
    Dense,
    /// `F_k = F₀ + ΔF_k`, with a constant dense base `F₀` (`n × n`) and a
    /// correction `ΔF_k` that is non-zero only in the listed columns. Every
    /// step the model fills the `n × r` matrix whose column `c` is column
    /// `columns[c]` of `ΔF_k` (`r = columns.len()`; a repeated index adds).
    ///
    /// This is the paper's eq. (20): `F₀ = blockdiag(A_d, I₂)` and the contact
    /// term `N_d Θ ∂ϱ/∂ζ` touches only the columns of `y₅, x₅, k_s, μ`
    /// (eq. 22), so `r = 4` and the correction has rank 2.
    BasePlusColumns {
        /// The constant part `F₀`, `n × n`.
        base: DMatrix<f64>,
        /// The columns in which `ΔF_k` may be non-zero.
        columns: Vec<usize>,
    },
    /// `F_k = Φ + ΔF_k` with `Φ = L⁻¹ R` the implicit (trapezoidal) step of
    /// the FE system `E η̇ = Ã η` on sparse factors ([`crate::ImplicitStep`],
    /// extended by identity rows for the augmented parameters), and `ΔF_k`
    /// in the listed columns as for [`JacobianStructure::BasePlusColumns`].
    /// The sparse back end never forms `Φ`; the dense and structured back
    /// ends use its dense form [`crate::ImplicitStep::dense_transition`].
    SparseImplicit {
        /// The implicit step (its symbolic LU is made once, here).
        step: std::sync::Arc<crate::ImplicitStep>,
        /// The columns in which `ΔF_k` may be non-zero.
        columns: Vec<usize>,
    },
    /// `F_k = Λ + L_k R_kᵀ` with a constant block-diagonal `Λ` (the modal
    /// transition, [`crate::BlockDiagonalMatrix`]) and a correction of rank at
    /// most `rank`. Every step the model fills the `n × 2 rank` matrix
    /// `[L_k | R_k]`; pairs it leaves zero cost nothing in
    /// [`crate::ModalBackend`]. Other back ends assemble the dense `F_k`.
    BlockLowRank {
        /// The block-diagonal part `Λ`.
        base: std::sync::Arc<crate::BlockDiagonalMatrix>,
        /// The largest rank `r` of the correction.
        rank: usize,
    },
}

/// How the Jacobian `H_k = ∂h/∂x` of a measurement model is given. Declared
/// once, when the filter is built.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MeasurementStructure {
    /// `h(x) = (x[i₀], x[i₁], …)`: `H` only selects entries (the paper's `C`
    /// of eq. 32). A model that declares this promises that
    /// [`MeasurementModel::predict`] returns exactly those entries; the
    /// filter then uses only the indices for the covariance algebra and never
    /// calls [`MeasurementModel::jacobian`].
    Selection(Vec<usize>),
    /// A general `m × n` Jacobian, filled every update by
    /// [`MeasurementModel::jacobian`].
    Dense,
}

/// A discrete-time nonlinear process model `x_{k+1} = f_k(x_k) + q_k`, with
/// `q_k ~ N(0, Q)` (eq. 18).
///
/// Known inputs `u_k` (eq. 36) belong to the model: it receives the step index
/// `k` and may hold its own input schedule or be changed between steps through
/// [`crate::Ekf::process_mut`].
pub trait ProcessModel {
    /// State dimension `n`.
    fn state_dim(&self) -> usize;

    /// The structure of the Jacobian; called once by [`crate::Ekf::new`].
    fn jacobian_structure(&self) -> JacobianStructure;

    /// `x_next = f_k(x)` (eq. 36). `x_next` has length `n` and holds
    /// garbage on entry.
    fn propagate(&mut self, step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>);

    /// The Jacobian of `f_k` at `x` (eq. 38), called after
    /// [`ProcessModel::propagate`] with the same `step` and `x`. `values` is
    /// zeroed before the call (unless [`ProcessModel::jacobian_writes_all`])
    /// and is `n × n` for
    /// [`JacobianStructure::Dense`], or `n × r` (the non-zero columns of
    /// `ΔF_k`) for [`JacobianStructure::BasePlusColumns`] and
    /// [`JacobianStructure::SparseImplicit`], or `n × 2r` (`[L | R]`) for
    /// [`JacobianStructure::BlockLowRank`].
    fn jacobian(&mut self, step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>);

    /// Whether [`ProcessModel::jacobian`] writes every entry of `values`
    /// itself (zeros included), so that the filter need not zero them
    /// before the call (default: `false`).
    fn jacobian_writes_all(&self) -> bool {
        false
    }

    /// For [`JacobianStructure::BlockLowRank`], after
    /// [`ProcessModel::jacobian`]: `Some(k)` if only the first `k ≤ r`
    /// pairs of `values = [L | R]` (columns `0 .. k` and `r .. r + k`) may
    /// be non-zero in this step. The back ends then read only those, and
    /// the model need not write the others, even with
    /// [`ProcessModel::jacobian_writes_all`] (they keep whatever they
    /// held). `None` (the default): every pair is read.
    fn jacobian_pairs(&self) -> Option<usize> {
        None
    }
}

/// A measurement model `z_k = h(x_k) + r_k`, with `r_k ~ N(0, R)` (eq. 31).
pub trait MeasurementModel {
    /// State dimension `n`.
    fn state_dim(&self) -> usize;

    /// Measurement dimension `m`.
    fn measurement_dim(&self) -> usize;

    /// The structure of the Jacobian; called once by [`crate::Ekf::new`].
    fn structure(&self) -> MeasurementStructure;

    /// `z = h(x)`; `z` has length `m`.
    fn predict(&self, x: &DVector<f64>, z: &mut DVector<f64>);

    /// `H = ∂h/∂x` at `x` (`m × n`, zeroed before the call). Called only for
    /// [`MeasurementStructure::Dense`]: every update, or only once, by
    /// [`crate::Ekf::new`], if [`MeasurementModel::jacobian_is_constant`].
    fn jacobian(&self, x: &DVector<f64>, h: &mut DMatrix<f64>);

    /// Whether `H` is the same at every `x` (a linear model `h(x) = H x`):
    /// the filter then fills it once, when it is built, instead of zeroing
    /// and refilling it at every update (default: `false`).
    fn jacobian_is_constant(&self) -> bool {
        false
    }
}

/// Measurement of selected state entries, `z = (x[i₀], x[i₁], …)`: the
/// paper's `C` of eq. (32) with the indices `[4, 5, 28, 29]` (zero-based:
/// `y₂, x₂, y₈, x₈`). Declares [`MeasurementStructure::Selection`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SelectionMeasurement {
    state_dim: usize,
    indices: Vec<usize>,
}

impl SelectionMeasurement {
    /// Selection of `indices` (zero-based) out of a state of size
    /// `state_dim`. The indices are checked by [`crate::Ekf::new`].
    pub fn new(state_dim: usize, indices: Vec<usize>) -> Self {
        Self { state_dim, indices }
    }

    /// The selected indices.
    pub fn indices(&self) -> &[usize] {
        &self.indices
    }
}

impl MeasurementModel for SelectionMeasurement {
    fn state_dim(&self) -> usize {
        self.state_dim
    }
    fn measurement_dim(&self) -> usize {
        self.indices.len()
    }
    fn structure(&self) -> MeasurementStructure {
        MeasurementStructure::Selection(self.indices.clone())
    }
    fn predict(&self, x: &DVector<f64>, z: &mut DVector<f64>) {
        for (zi, &i) in z.iter_mut().zip(&self.indices) {
            *zi = x[i];
        }
    }
    fn jacobian(&self, _x: &DVector<f64>, h: &mut DMatrix<f64>) {
        for (row, &i) in self.indices.iter().enumerate() {
            h[(row, i)] = 1.0;
        }
    }
}

/// Linear measurement `z = H x` with a general constant `H` (`m × n`).
/// Declares [`MeasurementStructure::Dense`]. Built from a selection it gives
/// the same filter as [`SelectionMeasurement`] through the general code path,
/// which the tests use.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearMeasurement {
    h: DMatrix<f64>,
}

impl LinearMeasurement {
    /// `z = H x`.
    pub fn new(h: DMatrix<f64>) -> Self {
        Self { h }
    }

    /// The dense matrix of a selection of `indices` out of `state_dim`.
    pub fn from_selection(state_dim: usize, indices: &[usize]) -> Self {
        let mut h = DMatrix::zeros(indices.len(), state_dim);
        for (row, &i) in indices.iter().enumerate() {
            h[(row, i)] = 1.0;
        }
        Self { h }
    }

    /// The matrix `H`.
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.h
    }
}

impl MeasurementModel for LinearMeasurement {
    fn state_dim(&self) -> usize {
        self.h.ncols()
    }
    fn measurement_dim(&self) -> usize {
        self.h.nrows()
    }
    fn structure(&self) -> MeasurementStructure {
        MeasurementStructure::Dense
    }
    fn predict(&self, x: &DVector<f64>, z: &mut DVector<f64>) {
        if self.h.nrows() == 4 && z.len() == 4 && x.len() == self.h.ncols() && !x.is_empty() {
            // the sensor pairs of the paper (m = 4): the four rows side by
            // side (one register), summed as nalgebra's gemv(1, H, x, 0)
            // sums them: H[:, 0] x₀, then + H[:, j] x_j in column order
            let acc = crate::linalg::simd::four_rows_times(self.h.as_slice(), x.as_slice());
            z.as_mut_slice().copy_from_slice(&acc);
            return;
        }
        z.gemv(1.0, &self.h, x, 0.0);
    }
    fn jacobian(&self, _x: &DVector<f64>, h: &mut DMatrix<f64>) {
        h.copy_from(&self.h);
    }
    fn jacobian_is_constant(&self) -> bool {
        true
    }
}

impl<T: ProcessModel + ?Sized> ProcessModel for Box<T> {
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn jacobian_structure(&self) -> JacobianStructure {
        (**self).jacobian_structure()
    }
    fn propagate(&mut self, step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        (**self).propagate(step, x, x_next);
    }
    fn jacobian(&mut self, step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        (**self).jacobian(step, x, values);
    }
    fn jacobian_writes_all(&self) -> bool {
        (**self).jacobian_writes_all()
    }
}

impl<T: MeasurementModel + ?Sized> MeasurementModel for Box<T> {
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn measurement_dim(&self) -> usize {
        (**self).measurement_dim()
    }
    fn structure(&self) -> MeasurementStructure {
        (**self).structure()
    }
    fn predict(&self, x: &DVector<f64>, z: &mut DVector<f64>) {
        (**self).predict(x, z);
    }
    fn jacobian(&self, x: &DVector<f64>, h: &mut DMatrix<f64>) {
        (**self).jacobian(x, h);
    }
    fn jacobian_is_constant(&self) -> bool {
        (**self).jacobian_is_constant()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_predict_of_four_rows_is_nalgebras_gemv_to_the_bit() {
        for n in [1usize, 3, 74] {
            let h = DMatrix::from_fn(4, n, |i, j| ((i * 5 + j * 3) as f64 * 0.41).sin() * 1e-2);
            let x = DVector::from_fn(n, |i, _| ((i * 7) as f64 * 0.29).cos() - 0.5);
            let model = LinearMeasurement::new(h.clone());
            let mut z = DVector::from_element(4, f64::NAN);
            model.predict(&x, &mut z);
            let mut want = DVector::zeros(4);
            want.gemv(1.0, &h, &x, 0.0);
            for t in 0..4 {
                assert_eq!(z[t].to_bits(), want[t].to_bits(), "n {n} row {t}");
            }
        }
        assert!(LinearMeasurement::from_selection(5, &[1, 3]).jacobian_is_constant());
    }
}
