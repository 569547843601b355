//! FMI 2.0 pieces shared by the exporter (this crate) and importers
//! (`cosim-harness`): the C types ([`sys`]), the log categories, the
//! Co-Simulation state machine of §4.2.4 ([`SlaveState`], [`Function`]) and
//! the `modelDescription.xml` writer ([`model_description`]).
//!
//! Nothing here is specific to the rotor.

pub mod model_description;
pub mod sys;

pub use sys::fmi2Status as Status;

/// The standard log categories of FMI 2.0 (§2.2.4). The rotor FMU declares
/// all of them, so that `fmi2SetDebugLogging` accepts every standard name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LogCategory {
    /// Events: here the lifecycle (initialisation, termination, reset, state
    /// save and restore).
    Events,
    SingularLinearSystems,
    NonlinearSystems,
    DynamicStateSelection,
    /// Messages that come with `fmi2Warning`.
    StatusWarning,
    /// Messages that come with `fmi2Discard`.
    StatusDiscard,
    /// Messages that come with `fmi2Error`.
    StatusError,
    /// Messages that come with `fmi2Fatal`.
    StatusFatal,
    StatusPending,
    /// Everything, including a trace of every call.
    All,
}

impl LogCategory {
    /// All standard categories, in the order of the standard.
    pub const ALL: [LogCategory; 10] = [
        Self::Events,
        Self::SingularLinearSystems,
        Self::NonlinearSystems,
        Self::DynamicStateSelection,
        Self::StatusWarning,
        Self::StatusDiscard,
        Self::StatusError,
        Self::StatusFatal,
        Self::StatusPending,
        Self::All,
    ];

    /// The standard's name, for example `"logStatusError"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Events => "logEvents",
            Self::SingularLinearSystems => "logSingularLinearSystems",
            Self::NonlinearSystems => "logNonlinearSystems",
            Self::DynamicStateSelection => "logDynamicStateSelection",
            Self::StatusWarning => "logStatusWarning",
            Self::StatusDiscard => "logStatusDiscard",
            Self::StatusError => "logStatusError",
            Self::StatusFatal => "logStatusFatal",
            Self::StatusPending => "logStatusPending",
            Self::All => "logAll",
        }
    }

    /// The standard's name as a C string, for logger calls.
    pub fn c_name(self) -> &'static std::ffi::CStr {
        match self {
            Self::Events => c"logEvents",
            Self::SingularLinearSystems => c"logSingularLinearSystems",
            Self::NonlinearSystems => c"logNonlinearSystems",
            Self::DynamicStateSelection => c"logDynamicStateSelection",
            Self::StatusWarning => c"logStatusWarning",
            Self::StatusDiscard => c"logStatusDiscard",
            Self::StatusError => c"logStatusError",
            Self::StatusFatal => c"logStatusFatal",
            Self::StatusPending => c"logStatusPending",
            Self::All => c"logAll",
        }
    }

    /// The category with this name, if it is a standard one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The description written into `<LogCategories>`.
    pub fn description(self) -> &'static str {
        match self {
            Self::Events => "Lifecycle events: initialization, termination, reset, FMU states",
            Self::SingularLinearSystems => "Singular linear systems (not used by this FMU)",
            Self::NonlinearSystems => "Nonlinear systems (not used by this FMU)",
            Self::DynamicStateSelection => "Dynamic state selection (not used by this FMU)",
            Self::StatusWarning => "Messages that accompany fmi2Warning",
            Self::StatusDiscard => "Messages that accompany fmi2Discard",
            Self::StatusError => "Messages that accompany fmi2Error",
            Self::StatusFatal => "Messages that accompany fmi2Fatal",
            Self::StatusPending => "Messages that accompany fmi2Pending (not used by this FMU)",
            Self::All => "Everything, including a trace of every function call",
        }
    }

    /// The category that goes with a status (`logStatusError` for
    /// `fmi2Error`, …); `logAll` for `fmi2OK`.
    pub fn for_status(status: Status) -> Self {
        match status {
            Status::fmi2OK => Self::All,
            Status::fmi2Warning => Self::StatusWarning,
            Status::fmi2Discard => Self::StatusDiscard,
            Status::fmi2Error => Self::StatusError,
            Status::fmi2Fatal => Self::StatusFatal,
            Status::fmi2Pending => Self::StatusPending,
        }
    }
}

/// The states of an FMI 2.0 Co-Simulation slave (§4.2.4, Figure 10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SlaveState {
    /// After `fmi2Instantiate` and `fmi2Reset`.
    Instantiated,
    /// Between `fmi2EnterInitializationMode` and `fmi2ExitInitializationMode`.
    InitializationMode,
    /// After `fmi2ExitInitializationMode` and every successful `fmi2DoStep`.
    StepComplete,
    /// While an asynchronous `fmi2DoStep` runs (never, for a synchronous slave).
    StepInProgress,
    /// After `fmi2DoStep` returned `fmi2Discard`.
    StepFailed,
    /// After `fmi2CancelStep`.
    StepCanceled,
    /// After `fmi2Terminate`.
    Terminated,
    /// After any function returned `fmi2Error`.
    Error,
    /// After any function returned `fmi2Fatal`.
    Fatal,
}

impl SlaveState {
    /// Every state, in declaration order.
    pub const ALL: [SlaveState; 9] = [
        Self::Instantiated,
        Self::InitializationMode,
        Self::StepComplete,
        Self::StepInProgress,
        Self::StepFailed,
        Self::StepCanceled,
        Self::Terminated,
        Self::Error,
        Self::Fatal,
    ];

    const fn bit(self) -> u16 {
        1 << self as u16
    }

    /// A readable name, as used in log messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Instantiated => "instantiated",
            Self::InitializationMode => "initialization mode",
            Self::StepComplete => "step complete",
            Self::StepInProgress => "step in progress",
            Self::StepFailed => "step failed",
            Self::StepCanceled => "step canceled",
            Self::Terminated => "terminated",
            Self::Error => "error",
            Self::Fatal => "fatal",
        }
    }
}

/// The functions of FMI 2.0 Co-Simulation that act on an instance, for the
/// table of §4.2.4 that says in which state each may be called.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Function {
    SetDebugLogging,
    FreeInstance,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFMUstate,
    SetFMUstate,
    FreeFMUstate,
    SerializedFMUstateSize,
    SerializeFMUstate,
    DeSerializeFMUstate,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
}

impl Function {
    /// The C name, for example `"fmi2DoStep"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::SetDebugLogging => "fmi2SetDebugLogging",
            Self::FreeInstance => "fmi2FreeInstance",
            Self::SetupExperiment => "fmi2SetupExperiment",
            Self::EnterInitializationMode => "fmi2EnterInitializationMode",
            Self::ExitInitializationMode => "fmi2ExitInitializationMode",
            Self::Terminate => "fmi2Terminate",
            Self::Reset => "fmi2Reset",
            Self::GetReal => "fmi2GetReal",
            Self::GetInteger => "fmi2GetInteger",
            Self::GetBoolean => "fmi2GetBoolean",
            Self::GetString => "fmi2GetString",
            Self::SetReal => "fmi2SetReal",
            Self::SetInteger => "fmi2SetInteger",
            Self::SetBoolean => "fmi2SetBoolean",
            Self::SetString => "fmi2SetString",
            Self::GetFMUstate => "fmi2GetFMUstate",
            Self::SetFMUstate => "fmi2SetFMUstate",
            Self::FreeFMUstate => "fmi2FreeFMUstate",
            Self::SerializedFMUstateSize => "fmi2SerializedFMUstateSize",
            Self::SerializeFMUstate => "fmi2SerializeFMUstate",
            Self::DeSerializeFMUstate => "fmi2DeSerializeFMUstate",
            Self::GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            Self::SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            Self::GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            Self::DoStep => "fmi2DoStep",
            Self::CancelStep => "fmi2CancelStep",
            Self::GetStatus => "fmi2GetStatus",
            Self::GetRealStatus => "fmi2GetRealStatus",
            Self::GetIntegerStatus => "fmi2GetIntegerStatus",
            Self::GetBooleanStatus => "fmi2GetBooleanStatus",
            Self::GetStringStatus => "fmi2GetStringStatus",
        }
    }

    /// The states in which the function may be called (the table of FMI 2.0
    /// §4.2.4). For the `fmi2Set*` functions this is the state test only;
    /// which variables may be set in which state depends on their causality,
    /// variability and initial attribute (the table's footnotes 1–3), see
    /// [`model_description::ScalarVariable::settable_in`].
    pub fn allowed_in(self, state: SlaveState) -> bool {
        use SlaveState::*;
        const fn mask(states: &[SlaveState]) -> u16 {
            let mut m = 0;
            let mut i = 0;
            while i < states.len() {
                m |= states[i].bit();
                i += 1;
            }
            m
        }
        const AFTER_INIT: u16 = mask(&[
            InitializationMode,
            StepComplete,
            StepFailed,
            StepCanceled,
            Terminated,
            Error,
        ]);
        const ANY_BUT_PROGRESS: u16 = mask(&[
            Instantiated,
            InitializationMode,
            StepComplete,
            StepFailed,
            StepCanceled,
            Terminated,
            Error,
        ]);
        const SETTABLE: u16 = mask(&[Instantiated, InitializationMode, StepComplete]);
        const STATUS: u16 = mask(&[StepComplete, StepInProgress, StepFailed, StepCanceled, Terminated]);
        let allowed = match self {
            Self::SetDebugLogging => ANY_BUT_PROGRESS | StepInProgress.bit(),
            // Freeing is also allowed after fmi2Fatal: the host must be able
            // to release the memory of a broken instance.
            Self::FreeInstance => ANY_BUT_PROGRESS | Fatal.bit(),
            Self::SetupExperiment | Self::EnterInitializationMode => Instantiated.bit(),
            Self::ExitInitializationMode => InitializationMode.bit(),
            Self::Terminate => mask(&[StepComplete, StepFailed, StepCanceled]),
            Self::Reset => ANY_BUT_PROGRESS,
            Self::GetReal | Self::GetInteger | Self::GetBoolean | Self::GetString => AFTER_INIT,
            Self::SetReal | Self::SetInteger | Self::SetBoolean | Self::SetString => SETTABLE,
            Self::GetFMUstate
            | Self::SetFMUstate
            | Self::FreeFMUstate
            | Self::SerializedFMUstateSize
            | Self::SerializeFMUstate
            | Self::DeSerializeFMUstate => ANY_BUT_PROGRESS,
            Self::GetDirectionalDerivative => AFTER_INIT,
            Self::SetRealInputDerivatives => SETTABLE,
            Self::GetRealOutputDerivatives => mask(&[StepComplete, StepFailed, StepCanceled, Terminated, Error]),
            Self::DoStep => StepComplete.bit(),
            Self::CancelStep => StepInProgress.bit(),
            Self::GetStatus
            | Self::GetRealStatus
            | Self::GetIntegerStatus
            | Self::GetBooleanStatus
            | Self::GetStringStatus => STATUS,
        };
        allowed & state.bit() != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_category_names_round_trip() {
        for c in LogCategory::ALL {
            assert_eq!(LogCategory::from_name(c.name()), Some(c));
            assert_eq!(c.c_name().to_str().unwrap(), c.name());
        }
        assert_eq!(LogCategory::from_name("logNothing"), None);
    }

    #[test]
    fn state_table_spot_checks() {
        use SlaveState::*;
        assert!(Function::DoStep.allowed_in(StepComplete));
        for s in [Instantiated, InitializationMode, StepFailed, Terminated, Error, Fatal] {
            assert!(!Function::DoStep.allowed_in(s), "{s:?}");
        }
        assert!(!Function::GetReal.allowed_in(Instantiated));
        assert!(Function::GetReal.allowed_in(Error));
        assert!(Function::SetReal.allowed_in(StepComplete));
        assert!(!Function::SetReal.allowed_in(Terminated));
        assert!(!Function::Reset.allowed_in(Fatal));
        assert!(Function::FreeInstance.allowed_in(Fatal));
        assert!(!Function::CancelStep.allowed_in(StepComplete));
        assert!(!Function::GetStatus.allowed_in(InitializationMode));
    }
}
