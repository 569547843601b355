//! The crate's one error type.

/// Errors of `rotor-model`: misuse and invalid settings. A simulation that
/// was built does not fail: [`crate::TruthIntegrator::advance_to`] returns
/// the number of sub-steps it took, and a state that leaves the clearance
/// is physics (contact), not an error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A setting is out of its allowed range. `field` is the path of the
    /// setting as it appears in a TOML file (for example `elements[3].length`).
    #[error("invalid setting `{field}` = {value}: {allowed}")]
    BadParameter {
        field: String,
        value: String,
        allowed: String,
    },
    /// A TOML file could not be parsed (syntax, unknown key, wrong type).
    #[error("cannot read rotor settings: {0}")]
    Toml(String),
    /// A matrix that must be positive definite is not (for example a mass
    /// matrix with a zero density element).
    #[error("{what} is not positive definite")]
    NotPositiveDefinite { what: &'static str },
    /// A numerical decomposition failed.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// A vector or matrix given by the caller has the wrong size.
    #[error("dimension mismatch for {what}: expected {expected}, got {got}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

impl ModelError {
    pub(crate) fn bad(field: impl Into<String>, value: impl ToString, allowed: impl Into<String>) -> Self {
        Self::BadParameter {
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }
}
