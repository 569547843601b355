//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong while regenerating the validation. How a run ends (a
/// diverged filter, a kind the harness does not know) is not an error: it is
/// reported in the tables.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    /// The rotor model rejected a configuration.
    #[error(transparent)]
    Model(#[from] rotor_model::ModelError),
    /// The estimator rejected its settings.
    #[error(transparent)]
    Ekf(#[from] ekf::EkfError),
    /// The co-simulation harness failed (scenario, FMU, output).
    #[error(transparent)]
    Harness(#[from] cosim_harness::HarnessError),
    /// Reading or writing a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A results file that does not parse.
    #[error("{path}: line {line}: {reason}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A column the validation needs is not in a results file.
    #[error("{path}: no column `{column}`")]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The column.
        column: String,
    },
    /// Drawing a PNG failed.
    #[error("plot {path}: {reason}")]
    Plot {
        /// The PNG.
        path: PathBuf,
        /// The cause.
        reason: String,
    },
    /// A run did not complete (an FMU failed mid-run).
    #[error("run {run}: {reason}")]
    RunFailed {
        /// The run's folder name.
        run: String,
        /// The harness's outcome.
        reason: String,
    },
}

impl ValidationError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, source }
    }
}
