//! The one error type of the crate.
//!
//! `Err` is for misuse and for failures that cannot be recovered: a scenario
//! that does not describe a runnable co-simulation, an FMU that cannot be
//! loaded or initialised, an output folder that cannot be written. How a run
//! ends (an FMU that discards a step, an estimator that diverges, Ctrl-C) is
//! not an error but an [`crate::Outcome`].

use std::path::PathBuf;

/// Everything that can go wrong before or around a run.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// The FMU file does not exist.
    #[error("FMU file {path} does not exist")]
    MissingFmu { path: PathBuf },

    /// The file is not a zip archive.
    #[error("{path} is not an FMU: it is not a zip archive ({reason})")]
    NotAZip { path: PathBuf, reason: String },

    /// The archive has no `modelDescription.xml` at its top level.
    #[error("{path} is not an FMU: the archive has no modelDescription.xml at its top level (it holds: {found})")]
    NoModelDescription { path: PathBuf, found: String },

    /// `modelDescription.xml` is not well-formed XML or not an FMI 2.0
    /// description.
    #[error("the modelDescription.xml of {path} does not parse: {reason}")]
    BadModelDescription { path: PathBuf, reason: String },

    /// The FMU has no Co-Simulation interface.
    #[error("{path} has no <CoSimulation> element: only FMI 2.0 Co-Simulation FMUs can be run")]
    NotCoSimulation { path: PathBuf },

    /// The FMU has no binary for this platform.
    #[error(
        "{path} has no linux64 binary: expected binaries/linux64/{identifier}.so, the archive's binaries are: {found}"
    )]
    NoBinary {
        path: PathBuf,
        identifier: String,
        found: String,
    },

    /// The FMU's shared library cannot be loaded.
    #[error("cannot load the binary of {path}: {reason}")]
    LoadLibrary { path: PathBuf, reason: String },

    /// libpython, which pythonfmu FMUs need, cannot be found or loaded.
    #[error("{path} was made by pythonfmu and needs libpython loaded first: {reason}")]
    Python { path: PathBuf, reason: String },

    /// `fmi2Instantiate` returned NULL (a GUID mismatch, for example).
    #[error("instantiating `{instance}` from {path} failed: {messages}")]
    Instantiate {
        instance: String,
        path: PathBuf,
        messages: String,
    },

    /// A call during set-up (setting start values, initialisation) failed.
    #[error("instance `{instance}`: {function} returned {status} ({messages})")]
    FmuCall {
        instance: String,
        function: &'static str,
        status: String,
        messages: String,
    },

    /// A variable name that the FMU does not have.
    #[error("`{field}`: instance `{instance}` has no variable `{name}`{hint}")]
    UnknownVariable {
        field: String,
        instance: String,
        name: String,
        /// "; did you mean `…`?" or empty.
        hint: String,
    },

    /// An instance or estimator name that the scenario does not define.
    #[error("`{field}`: no FMU instance or estimator named `{name}` (defined: {defined})")]
    UnknownInstance {
        field: String,
        name: String,
        defined: String,
    },

    /// A connection whose ends have different types, or wrong causalities.
    #[error("connection `{from}` -> `{to}`: {reason}")]
    BadConnection { from: String, to: String, reason: String },

    /// A value in a scenario (or on the command line) outside its range.
    #[error("invalid setting `{field}` = {value}: {allowed}")]
    BadSetting {
        field: String,
        value: String,
        allowed: String,
    },

    /// A scenario file that is not valid TOML for a scenario.
    #[error("scenario {path}: {reason}")]
    ScenarioParse { path: PathBuf, reason: String },

    /// A name that is neither a built-in scenario nor an existing file.
    #[error("`{name}` is neither a built-in scenario ({builtins}) nor a scenario file")]
    UnknownScenario { name: String, builtins: String },

    /// The rotor FMU of this workspace cannot be located or packed.
    #[error("cannot provide RotorContact.fmu: {reason}")]
    RotorFmu { reason: String },

    /// An estimator kind that is not available.
    #[error("estimator `{name}`: {reason}")]
    Estimator { name: String, reason: String },

    /// A measurement CSV that cannot be used.
    #[error("{path}:{line}: {reason}")]
    BadCsv { path: PathBuf, line: usize, reason: String },

    /// A PNG plot that could not be drawn.
    #[error("plot {path}: {reason}")]
    Plot { path: PathBuf, reason: String },

    /// Reading or writing a file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// Packing the rotor FMU failed.
    #[error(transparent)]
    Pack(#[from] fmu_export::PackError),

    /// A rotor configuration that `rotor-model` rejects.
    #[error(transparent)]
    Model(#[from] rotor_model::ModelError),

    /// The estimator machinery rejected its set-up.
    #[error(transparent)]
    Ekf(#[from] ekf::EkfError),
}

impl HarnessError {
    /// An [`HarnessError::Io`] for `path`.
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> HarnessError {
        let path = path.into();
        move |source| HarnessError::Io { path, source }
    }

    /// A [`HarnessError::BadSetting`].
    pub(crate) fn setting(field: impl Into<String>, value: impl ToString, allowed: impl Into<String>) -> Self {
        HarnessError::BadSetting {
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }
}
