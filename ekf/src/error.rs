//! The crate's one error type. Misuse and bad input are errors; how a run
//! ends (divergence, a skipped measurement) is a [`crate::StepStatus`].

/// Errors of the `ekf` crate: bad input detected when a filter is built, or a
/// call with wrongly sized data. None of them is raised for a filter that
/// merely diverges; that is reported as [`crate::StepStatus::Diverged`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EkfError {
    /// A vector or matrix has the wrong shape. Vectors are reported as
    /// `(len, 1)`.
    #[error("dimension mismatch in {what}: expected {expected:?}, got {got:?}")]
    DimensionMismatch {
        /// What was being checked, e.g. `"P0"`.
        what: &'static str,
        /// Expected `(rows, cols)`.
        expected: (usize, usize),
        /// Actual `(rows, cols)`.
        got: (usize, usize),
    },

    /// A state or measurement dimension is zero.
    #[error("{what} must be at least 1, got 0")]
    ZeroDimension {
        /// Which dimension.
        what: &'static str,
    },

    /// An input matrix or vector holds a NaN or an infinity.
    #[error("{name}[{row},{col}] = {value} is not finite")]
    NonFinite {
        /// Name of the input, e.g. `"Q"`.
        name: &'static str,
        /// Row of the first non-finite entry.
        row: usize,
        /// Column of the first non-finite entry (0 for vectors).
        col: usize,
        /// The offending value.
        value: f64,
    },

    /// A covariance is not symmetric within the tolerance.
    #[error("{name} is not symmetric: |{name}[{row},{col}] - {name}[{col},{row}]| = {asymmetry:e} > {tolerance:e}")]
    NotSymmetric {
        /// Name of the input.
        name: &'static str,
        /// Row of the worst pair.
        row: usize,
        /// Column of the worst pair.
        col: usize,
        /// Absolute asymmetry of the worst pair.
        asymmetry: f64,
        /// Tolerance used (absolute).
        tolerance: f64,
    },

    /// A covariance that must be positive semidefinite (P0, Q) has a
    /// negative eigenvalue beyond the rounding tolerance.
    #[error("{name} is not positive semidefinite: smallest eigenvalue {min_eigenvalue:e} < -{tolerance:e}")]
    NotPositiveSemidefinite {
        /// Name of the input.
        name: &'static str,
        /// Smallest eigenvalue (or diagonal entry for a diagonal matrix).
        min_eigenvalue: f64,
        /// Tolerance used (absolute).
        tolerance: f64,
    },

    /// A covariance that must be positive definite (R) failed its Cholesky
    /// factorisation.
    #[error("{name} is not positive definite: Cholesky pivot {pivot} is {value:e}")]
    NotPositiveDefinite {
        /// Name of the input.
        name: &'static str,
        /// Index of the failing pivot.
        pivot: usize,
        /// Value of the failing pivot (before the square root).
        value: f64,
    },

    /// A standard deviation is zero, negative or not finite.
    #[error("{name}[{index}] = {value} must be a finite number > 0")]
    NonPositiveSigma {
        /// Name of the standard deviation, e.g. `"sigma_r"`.
        name: &'static str,
        /// Index within the list of standard deviations.
        index: usize,
        /// The offending value.
        value: f64,
    },

    /// An index (selected state, Jacobian column) is outside the state.
    #[error("{what} index {index} is out of range for dimension {dim}")]
    IndexOutOfRange {
        /// What the index selects.
        what: &'static str,
        /// The offending index.
        index: usize,
        /// The dimension it must be below.
        dim: usize,
    },

    /// A process model's [`crate::ProcessModel::jacobian_pairs`] exceeds
    /// the rank of its [`crate::JacobianStructure::BlockLowRank`].
    #[error("process model Jacobian: {used} low-rank pairs used, more than the declared rank {rank}")]
    TooManyPairs {
        /// The pairs the model said it wrote.
        used: usize,
        /// The rank it declared.
        rank: usize,
    },

    /// A setting is out of its allowed range. `name` is the setting's path
    /// as in a TOML file, e.g. `sensor_nodes[1]`.
    #[error("invalid setting `{name}` = {value}: {reason}")]
    BadSetting {
        /// Path of the setting.
        name: String,
        /// The offending value, as text.
        value: String,
        /// What is allowed.
        reason: &'static str,
    },

    /// Estimator settings could not be parsed from TOML (syntax, unknown key,
    /// wrong type).
    #[error("cannot read estimator settings: {0}")]
    Toml(String),

    /// The rotor model rejected its input.
    #[error(transparent)]
    Model(#[from] rotor_model::ModelError),

    /// A measurement CSV file is malformed.
    #[error("measurement CSV, line {line}: {reason}")]
    Csv {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
}
