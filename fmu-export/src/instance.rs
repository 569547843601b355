//! One FMU instance: the FMI 2.0 Co-Simulation state machine (§4.2.4), the
//! argument checks, the variable store, FMU states and logging, in safe Rust.
//! [`crate::capi`] only converts C arguments and forwards here.
//!
//! Every failure is reported by status and log message, never by a panic:
//! a call in the wrong state logs "illegal call sequence"; any `fmi2Error`
//! puts the instance into the error state, from which only `fmi2Reset`,
//! `fmi2FreeInstance`, the getters and the FMU-state functions lead on.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use crate::fmi2::model_description::{BaseType, Causality};
use crate::fmi2::sys::fmi2StatusKind;
use crate::fmi2::{Function, LogCategory, SlaveState, Status};
use crate::simulator::{ParamError, Simulator, Value, Values};
use crate::state_bytes;
use crate::variables::{Access, Var, access, guid};

/// Relative tolerance within which `currentCommunicationPoint` must equal
/// the end of the previous step: a few hundred ulps, enough for a master
/// that computes its points as t0 + n Δt rather than by summing steps.
pub const COMMUNICATION_POINT_TOLERANCE: f64 = 1e-12;
/// Relative tolerance by which a step may end after the stop time, as
/// FMPy's `isclose` (1e-9) does when it reaches the stop time.
pub const STOP_TIME_TOLERANCE: f64 = 1e-9;

/// The most internal steps one `fmi2DoStep` may take: 10⁶, about 1.5 s of
/// computing on one core, and 10 s of simulated time at the default
/// `internal_step`. A longer step is refused with `fmi2Error` before any
/// work, so that no host can make one call run for hours: a huge step
/// (10⁶ s are 10¹¹ internal steps), or a tiny `internal_step` (at 1e-12 s a
/// 1 ms step is 10⁹). Found by the fuzz target `capi` (docs/reliability.md);
/// split such a step into shorter communication steps.
pub const MAX_INTERNAL_STEPS_PER_DO_STEP: u64 = 1_000_000;

/// Where log messages go: status, category, message.
pub type LogSink = Box<dyn Fn(Status, LogCategory, &str) + Send>;

/// A source of unique, non-zero handles for FMU states (and components).
pub fn next_handle() -> usize {
    static NEXT: AtomicUsize = AtomicUsize::new(0x5107_0000);
    NEXT.fetch_add(16, Ordering::Relaxed)
}

/// Checks the arguments of `fmi2Instantiate` other than the callbacks.
pub fn check_instantiate(fmu_type: i32, guid: &str, resource_location: Option<&str>) -> Result<(), String> {
    use crate::fmi2::sys::fmi2Type;
    match fmi2Type::from_raw(fmu_type) {
        Some(fmi2Type::fmi2CoSimulation) => {}
        Some(fmi2Type::fmi2ModelExchange) => {
            return Err("fmuType = fmi2ModelExchange: this FMU implements Co-Simulation only".into());
        }
        None => {
            return Err(format!(
                "fmuType = {fmu_type} is neither fmi2ModelExchange (0) nor fmi2CoSimulation (1)"
            ));
        }
    }
    let expected = crate::variables::guid();
    if guid != expected {
        return Err(format!(
            "GUID {guid} does not match this FMU's {expected}: the modelDescription.xml belongs to another build"
        ));
    }
    if let Some(uri) = resource_location
        && !(uri.starts_with("file:/"))
    {
        return Err(format!(
            "fmuResourceLocation `{uri}` is not a file URI (file:///path or file:/path)"
        ));
    }
    Ok(())
}

/// A saved FMU state (`fmi2GetFMUstate`), also the payload of the state
/// bytes.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Saved<T> {
    lifecycle: u8,
    values: Values,
    start_time: f64,
    stop_time: Option<f64>,
    time: f64,
    terminate_requested: bool,
    sim: Option<T>,
}

const LIFECYCLE: [SlaveState; 9] = [
    SlaveState::Instantiated,
    SlaveState::InitializationMode,
    SlaveState::StepComplete,
    SlaveState::StepInProgress,
    SlaveState::StepFailed,
    SlaveState::StepCanceled,
    SlaveState::Terminated,
    SlaveState::Error,
    SlaveState::Fatal,
];

fn lifecycle_code(s: SlaveState) -> u8 {
    LIFECYCLE.iter().position(|x| *x == s).expect("listed") as u8
}

/// The state of the state machine that a saved state restores: one in
/// which `fmi2GetFMUstate` can have saved it. Decoded bytes can say
/// anything; restoring "step in progress", from which not even
/// `fmi2FreeInstance` leads on, leaked the instance (found by the fuzz
/// target `capi`, docs/reliability.md).
fn saved_lifecycle(code: u8) -> Outcome<SlaveState> {
    match LIFECYCLE.get(usize::from(code)) {
        Some(&s) if Function::GetFMUstate.allowed_in(s) => Ok(s),
        Some(s) => Err(format!(
            "the saved lifecycle state `{}` cannot have been saved",
            s.name()
        )),
        None => Err(format!("invalid lifecycle state {code}")),
    }
}

type Outcome<T> = Result<T, String>;

impl<T> Saved<T> {
    /// Checks what decoded bytes can get wrong and a saved state never has:
    /// the lifecycle state (see [`saved_lifecycle`]), the variable table, and
    /// finite times (a NaN time passed every continuity check of
    /// `fmi2DoStep`; found by the fuzz target `capi`). Returns the lifecycle
    /// state.
    fn check(&self) -> Outcome<SlaveState> {
        let lifecycle = saved_lifecycle(self.lifecycle)?;
        if !self.values.conforms() {
            return Err("the saved variables do not match this FMU's variable table".into());
        }
        for (what, t) in [("start time", self.start_time), ("time", self.time)] {
            if !t.is_finite() {
                return Err(format!("the saved {what} {t} is not finite"));
            }
        }
        if let Some(t) = self.stop_time
            && !t.is_finite()
        {
            return Err(format!("the saved stop time {t} is not finite"));
        }
        Ok(lifecycle)
    }
}

/// One instance of the FMU with model `S`.
pub struct Instance<S: Simulator> {
    name: String,
    sink: LogSink,
    enabled: [bool; LogCategory::ALL.len()],
    state: SlaveState,
    values: Values,
    /// Reused by `fmi2DoStep` and `fmi2Set*` for the values they stage, so
    /// that a step allocates nothing for them (issue 8).
    scratch: Values,
    /// The model at the start of the current `fmi2DoStep`, to return to if
    /// the step is discarded; kept between steps so that its buffers are
    /// reused.
    before: Option<S::Snapshot>,
    sim: Option<S>,
    sim_key: Option<(Vec<Value>, u64)>,
    start_time: f64,
    stop_time: Option<f64>,
    time: f64,
    terminate_requested: bool,
    saved: HashMap<usize, Saved<S::Snapshot>>,
}

impl<S: Simulator> Instance<S> {
    /// A new instance in the instantiated state. `logging_on` enables the
    /// debug categories (`logEvents`, `logAll`, …). Messages that explain a
    /// status other than `fmi2OK` are on from the start: `logStatusWarning`
    /// and `logStatusDiscard` until `fmi2SetDebugLogging` switches them off,
    /// `fmi2Error` and `fmi2Fatal` always, since a master needs them to make
    /// sense of the status.
    pub fn new(name: &str, sink: LogSink, logging_on: bool) -> Self {
        let enabled = LogCategory::ALL.map(|c| {
            logging_on
                || matches!(
                    c,
                    LogCategory::StatusWarning
                        | LogCategory::StatusDiscard
                        | LogCategory::StatusError
                        | LogCategory::StatusFatal
                )
        });
        let me = Self {
            name: name.to_owned(),
            sink,
            enabled,
            state: SlaveState::Instantiated,
            values: Values::start(),
            scratch: Values::start(),
            before: None,
            sim: None,
            sim_key: None,
            start_time: 0.0,
            stop_time: None,
            time: 0.0,
            terminate_requested: false,
            saved: HashMap::new(),
        };
        me.event(|| format!("fmi2Instantiate: instance `{name}` of RotorContact created"));
        me
    }

    /// The instance name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The current state of the state machine.
    pub fn state(&self) -> SlaveState {
        self.state
    }

    fn is_enabled(&self, c: LogCategory) -> bool {
        let i = LogCategory::ALL.iter().position(|x| *x == c).expect("listed");
        self.enabled[i] || self.enabled[LogCategory::ALL.len() - 1]
    }

    /// Sends a message, subject to the log settings.
    pub fn log(&self, status: Status, category: LogCategory, message: &str) {
        let always = matches!(status, Status::fmi2Error | Status::fmi2Fatal);
        if always || self.is_enabled(category) {
            (self.sink)(status, category, message);
        }
    }

    fn event(&self, message: impl FnOnce() -> String) {
        if self.is_enabled(LogCategory::Events) {
            (self.sink)(Status::fmi2OK, LogCategory::Events, &message());
        }
    }

    fn trace(&self, message: impl FnOnce() -> String) {
        if self.is_enabled(LogCategory::All) {
            (self.sink)(Status::fmi2OK, LogCategory::All, &message());
        }
    }

    /// Reports a failure of `f`: logs it, enters the error state and returns
    /// `fmi2Error`.
    pub fn fail(&mut self, f: Function, message: &str) -> Status {
        if self.state != SlaveState::Fatal {
            self.state = SlaveState::Error;
        }
        self.log(
            Status::fmi2Error,
            LogCategory::StatusError,
            &format!("{}: {message}", f.name()),
        );
        Status::fmi2Error
    }

    /// Reports a panic caught at the C boundary: logs it, enters the fatal
    /// state and returns `fmi2Fatal`.
    pub fn fatal(&mut self, f: Function, message: &str) -> Status {
        self.state = SlaveState::Fatal;
        self.log(
            Status::fmi2Fatal,
            LogCategory::StatusFatal,
            &format!("{}: internal error (panic): {message}", f.name()),
        );
        Status::fmi2Fatal
    }

    fn run(&mut self, f: Function, body: impl FnOnce(&mut Self) -> Outcome<Status>) -> Status {
        if !f.allowed_in(self.state) {
            let msg = format!("illegal call sequence: not allowed in state `{}`", self.state.name());
            return self.fail(f, &msg);
        }
        match body(self) {
            Ok(s) => s,
            Err(msg) => self.fail(f, &msg),
        }
    }

    /// Checks the state for `f` only (for the functions whose arguments
    /// `capi` must reject before calling in).
    pub fn check_state(&mut self, f: Function) -> Status {
        self.run(f, |_| Ok(Status::fmi2OK))
    }

    // ---- logging and lifecycle -------------------------------------------

    /// `fmi2SetDebugLogging`.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Status {
        self.run(Function::SetDebugLogging, |me| {
            if categories.is_empty() {
                me.enabled = [on; LogCategory::ALL.len()];
                return Ok(Status::fmi2OK);
            }
            let mut idx = Vec::new();
            for c in categories {
                match LogCategory::from_name(c) {
                    Some(cat) => idx.push(LogCategory::ALL.iter().position(|x| *x == cat).expect("listed")),
                    None => {
                        let known: Vec<_> = LogCategory::ALL.iter().map(|c| c.name()).collect();
                        return Err(format!("unknown log category `{c}` (known: {})", known.join(", ")));
                    }
                }
            }
            for i in idx {
                me.enabled[i] = on;
            }
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2SetupExperiment`. The tolerance is ignored: the model runs with
    /// its fixed internal step.
    pub fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> Status {
        self.trace(|| format!("fmi2SetupExperiment(tolerance={tolerance:?}, startTime={start}, stopTime={stop:?})"));
        self.run(Function::SetupExperiment, |me| {
            if !start.is_finite() {
                return Err(format!("startTime = {start} is not finite"));
            }
            if let Some(t) = stop
                && !(t.is_finite() && t >= start)
            {
                return Err(format!("stopTime = {t} must be finite and >= startTime = {start}"));
            }
            me.start_time = start;
            me.time = start;
            me.stop_time = stop;
            if let Some(tol) = tolerance {
                me.event(|| format!("tolerance {tol} ignored: fixed internal step `internal_step`"));
            }
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization_mode(&mut self) -> Status {
        self.run(Function::EnterInitializationMode, |me| {
            me.state = SlaveState::InitializationMode;
            me.time = me.start_time;
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2ExitInitializationMode`: validates the parameters (an error
    /// names the FMU variable) and builds the model.
    pub fn exit_initialization_mode(&mut self) -> Status {
        self.run(Function::ExitInitializationMode, |me| {
            me.refresh_initial_outputs()?;
            me.state = SlaveState::StepComplete;
            me.event(|| format!("initialized at t = {}", me.start_time));
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) -> Status {
        self.run(Function::Terminate, |me| {
            me.state = SlaveState::Terminated;
            me.event(|| format!("terminated at t = {}", me.time));
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2Reset`: back to the instantiated state with all start values.
    /// Saved FMU states stay valid.
    pub fn reset(&mut self) -> Status {
        self.run(Function::Reset, |me| {
            me.state = SlaveState::Instantiated;
            me.values = Values::start();
            me.sim = None;
            me.sim_key = None;
            me.start_time = 0.0;
            me.stop_time = None;
            me.time = 0.0;
            me.terminate_requested = false;
            me.event(|| "reset to the start values".into());
            Ok(Status::fmi2OK)
        })
    }

    /// Logs the end of the instance (`fmi2FreeInstance`); dropping frees it.
    pub fn free(&self) {
        self.event(|| format!("fmi2FreeInstance: instance `{}` freed", self.name));
    }

    // ---- the model --------------------------------------------------------

    fn key(&self) -> (Vec<Value>, u64) {
        (self.values.structural_key(), self.start_time.to_bits())
    }

    fn ensure_sim(&mut self) -> Result<(), ParamError> {
        let key = self.key();
        if self.sim.is_none() || self.sim_key.as_ref() != Some(&key) {
            self.sim = None;
            self.sim_key = None;
            let sim = S::build(&self.values, self.start_time)?;
            self.sim = Some(sim);
            self.sim_key = Some(key);
        }
        Ok(())
    }

    /// In initialisation mode: builds the model if the parameters changed,
    /// applies the inputs and computes the outputs at the start time.
    fn refresh_initial_outputs(&mut self) -> Outcome<()> {
        self.ensure_sim().map_err(|e| e.to_string())?;
        let sim = self.sim.as_mut().expect("built");
        sim.apply_inputs(&self.values).map_err(|e| e.to_string())?;
        sim.write_outputs(&mut self.values);
        Ok(())
    }

    // ---- getters and setters ----------------------------------------------

    fn lookup(vr: u32, ty: BaseType) -> Outcome<(Var, &'static Access)> {
        let v = Var::from_vr(vr).ok_or_else(|| format!("unknown value reference {vr}"))?;
        let a = access(v);
        if a.base != ty {
            return Err(format!(
                "value reference {vr} (`{}`) is a {} variable, not a {} one",
                a.spec.name,
                base_name(a.base),
                base_name(ty)
            ));
        }
        Ok((v, a))
    }

    fn get<T>(&mut self, f: Function, ty: BaseType, vrs: &[u32], out: &mut [T], conv: fn(Value) -> T) -> Status {
        self.run(f, |me| {
            if out.len() != vrs.len() {
                return Err(format!("{} value references but {} values", vrs.len(), out.len()));
            }
            // Check every reference before writing anything (no buffer:
            // this runs at every communication step).
            let mut needs_outputs = false;
            for &vr in vrs {
                needs_outputs |= Self::lookup(vr, ty)?.1.spec.causality == Causality::Output;
            }
            if me.state == SlaveState::InitializationMode && needs_outputs {
                me.refresh_initial_outputs()?;
            }
            for (o, &vr) in out.iter_mut().zip(vrs) {
                let v = Var::from_vr(vr).expect("checked above");
                *o = if v == Var::time {
                    conv(Value::Real(me.time))
                } else {
                    conv(me.values.get(v))
                };
            }
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2GetReal`.
    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Status {
        self.get(Function::GetReal, BaseType::Real, vrs, out, |v| match v {
            Value::Real(x) => x,
            _ => unreachable!("type checked"),
        })
    }

    /// `fmi2GetInteger`.
    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Status {
        self.get(Function::GetInteger, BaseType::Integer, vrs, out, |v| match v {
            Value::Integer(x) => x,
            _ => unreachable!("type checked"),
        })
    }

    /// `fmi2GetBoolean`.
    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [i32]) -> Status {
        self.get(Function::GetBoolean, BaseType::Boolean, vrs, out, |v| match v {
            Value::Boolean(x) => i32::from(x),
            _ => unreachable!("type checked"),
        })
    }

    /// `fmi2GetString`: the FMU has no String variables, so any value
    /// reference is unknown.
    pub fn get_string(&mut self, vrs: &[u32]) -> Status {
        self.run(Function::GetString, |_| match vrs.first() {
            None => Ok(Status::fmi2OK),
            Some(vr) => Err(format!(
                "unknown value reference {vr}: this FMU has no String variables"
            )),
        })
    }

    fn set<T: Copy>(&mut self, f: Function, ty: BaseType, vrs: &[u32], values: &[T], conv: fn(T) -> Value) -> Status {
        self.run(f, |me| {
            if values.len() != vrs.len() {
                return Err(format!("{} value references but {} values", vrs.len(), values.len()));
            }
            // Check everything first: a rejected call changes nothing. The
            // values are staged in the reused scratch store.
            me.scratch.assign(&me.values);
            for (&vr, &x) in vrs.iter().zip(values) {
                let (v, a) = Self::lookup(vr, ty)?;
                let sv = &a.spec;
                if matches!(sv.causality, Causality::Output | Causality::Independent) {
                    return Err(format!(
                        "`{}` has causality=\"{}\" and cannot be set",
                        sv.name,
                        sv.causality.as_str()
                    ));
                }
                if !a.settable_in(me.state) {
                    return Err(format!(
                        "`{}` (causality=\"{}\", variability=\"{}\") cannot be set in state `{}`",
                        sv.name,
                        sv.causality.as_str(),
                        sv.variability.as_str(),
                        me.state.name()
                    ));
                }
                me.scratch.set(v, conv(x));
            }
            crate::simulator::check_inputs(&me.scratch).map_err(|e| e.to_string())?;
            if me.state == SlaveState::StepComplete {
                // Only tunable parameters and inputs get here; the model
                // takes them at the next step, and checks them now.
                crate::simulator::check_parameters(&me.scratch).map_err(|e| e.to_string())?;
            }
            std::mem::swap(&mut me.values, &mut me.scratch);
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2SetReal`.
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Status {
        self.set(Function::SetReal, BaseType::Real, vrs, values, Value::Real)
    }

    /// `fmi2SetInteger`.
    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Status {
        self.set(Function::SetInteger, BaseType::Integer, vrs, values, Value::Integer)
    }

    /// `fmi2SetBoolean` (any non-zero value is true).
    pub fn set_boolean(&mut self, vrs: &[u32], values: &[i32]) -> Status {
        self.set(Function::SetBoolean, BaseType::Boolean, vrs, values, |x| {
            Value::Boolean(x != 0)
        })
    }

    /// `fmi2SetString`: no String variables.
    pub fn set_string(&mut self, vrs: &[u32]) -> Status {
        self.run(Function::SetString, |_| match vrs.first() {
            None => Ok(Status::fmi2OK),
            Some(vr) => Err(format!(
                "unknown value reference {vr}: this FMU has no String variables"
            )),
        })
    }

    // ---- stepping -----------------------------------------------------------

    /// `fmi2DoStep`: advances the model over its internal grid to
    /// `cp + h`.
    pub fn do_step(&mut self, cp: f64, h: f64) -> Status {
        self.trace(|| format!("fmi2DoStep(currentCommunicationPoint={cp:e}, communicationStepSize={h:e})"));
        self.run(Function::DoStep, |me| {
            if !cp.is_finite() {
                return Err(format!("currentCommunicationPoint = {cp} is not finite"));
            }
            if !(h.is_finite() && h > 0.0) {
                return Err(format!("communicationStepSize = {h}: must be finite and > 0"));
            }
            let tol = COMMUNICATION_POINT_TOLERANCE * me.time.abs().max(h);
            if (cp - me.time).abs() > tol {
                return Err(format!(
                    "currentCommunicationPoint = {cp:e} does not continue the last step, which ended at {:e} \
                     (to go back in time, restore an FMU state with fmi2SetFMUstate)",
                    me.time
                ));
            }
            let target = cp + h;
            if let Some(stop) = me.stop_time
                && target > stop + STOP_TIME_TOLERANCE * stop.abs().max(h)
            {
                return Err(format!(
                    "the step from {cp:e} by {h:e} ends at {target:e}, after the stop time {stop:e}"
                ));
            }
            let Some(sim) = me.sim.as_mut() else {
                return Err("no model: the restored FMU state has none".into());
            };
            let n = sim.steps_to(target);
            if n > i128::from(MAX_INTERNAL_STEPS_PER_DO_STEP) {
                return Err(format!(
                    "the step from {cp:e} by {h:e} takes {n} internal steps of internal_step = {:e} s, more than \
                     the {MAX_INTERNAL_STEPS_PER_DO_STEP} one fmi2DoStep may take: use shorter communication steps",
                    me.values.real(Var::internal_step)
                ));
            }
            sim.apply_inputs(&me.values).map_err(|e| e.to_string())?;
            sim.snapshot_into(&mut me.before);
            sim.advance_to(target);
            me.scratch.assign(&me.values);
            sim.write_outputs(&mut me.scratch);
            let out = &me.scratch;
            let bad = Var::REAL_OUTPUTS
                .iter()
                .find(|&&v| matches!(out.get(v), Value::Real(x) if !x.is_finite()));
            if let Some(v) = bad {
                let before = me.before.as_ref().expect("saved above");
                sim.restore(before)
                    .map_err(|e| format!("cannot return to the step start: {e}"))?;
                me.state = SlaveState::StepFailed;
                me.terminate_requested = true;
                me.log(
                    Status::fmi2Discard,
                    LogCategory::StatusDiscard,
                    &format!(
                        "fmi2DoStep: output `{}` is not finite at the end of the step from {cp:e} to {target:e}; \
                         the model stays at {cp:e}",
                        v.spec().name
                    ),
                );
                return Ok(Status::fmi2Discard);
            }
            std::mem::swap(&mut me.values, &mut me.scratch);
            me.time = target;
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2CancelStep`: steps are synchronous, so there is never one to
    /// cancel.
    pub fn cancel_step(&mut self) -> Status {
        self.run(Function::CancelStep, |_| {
            Err("no asynchronous step to cancel (canRunAsynchronuously=false)".into())
        })
    }

    // ---- status -------------------------------------------------------------

    /// `fmi2GetStatus`: not available (no asynchronous steps).
    pub fn get_status(&mut self, kind: i32) -> Status {
        self.run(Function::GetStatus, |_| {
            Err(format!(
                "status kind {} is not available: fmi2DoStep never returns fmi2Pending",
                kind_name(kind)
            ))
        })
    }

    /// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime` is the end of the last
    /// completed step.
    pub fn get_real_status(&mut self, kind: i32, out: &mut f64) -> Status {
        self.run(Function::GetRealStatus, |me| {
            if fmi2StatusKind::from_raw(kind) == Some(fmi2StatusKind::fmi2LastSuccessfulTime) {
                *out = me.time;
                Ok(Status::fmi2OK)
            } else {
                Err(format!("status kind {} is not available as a Real", kind_name(kind)))
            }
        })
    }

    /// `fmi2GetIntegerStatus`: FMI 2.0 defines none.
    pub fn get_integer_status(&mut self, kind: i32) -> Status {
        self.run(Function::GetIntegerStatus, |_| {
            Err(format!(
                "status kind {} is not available as an Integer",
                kind_name(kind)
            ))
        })
    }

    /// `fmi2GetBooleanStatus`: `fmi2Terminated` is true after a discarded
    /// step.
    pub fn get_boolean_status(&mut self, kind: i32, out: &mut i32) -> Status {
        self.run(Function::GetBooleanStatus, |me| {
            if fmi2StatusKind::from_raw(kind) == Some(fmi2StatusKind::fmi2Terminated) {
                *out = i32::from(me.terminate_requested);
                Ok(Status::fmi2OK)
            } else {
                Err(format!("status kind {} is not available as a Boolean", kind_name(kind)))
            }
        })
    }

    /// `fmi2GetStringStatus`: no pending steps, so nothing to describe.
    pub fn get_string_status(&mut self, kind: i32) -> Status {
        self.run(Function::GetStringStatus, |_| {
            Err(format!("status kind {} is not available as a String", kind_name(kind)))
        })
    }

    /// A function that this FMU does not provide, with the reason.
    pub fn unsupported(&mut self, f: Function, reason: &str) -> Status {
        self.run(f, |_| Err(format!("not supported: {reason}")))
    }

    // ---- FMU states ---------------------------------------------------------

    fn capture(&self) -> Saved<S::Snapshot> {
        Saved {
            lifecycle: lifecycle_code(self.state),
            values: self.values.clone(),
            start_time: self.start_time,
            stop_time: self.stop_time,
            time: self.time,
            terminate_requested: self.terminate_requested,
            sim: self.sim.as_ref().map(|s| s.snapshot()),
        }
    }

    /// `fmi2GetFMUstate`: `slot` is the handle in and out; 0 (NULL) makes a
    /// new state, an existing handle of this instance is overwritten.
    pub fn get_fmu_state(&mut self, slot: &mut usize) -> Status {
        self.run(Function::GetFMUstate, |me| {
            if *slot != 0 && !me.saved.contains_key(slot) {
                return Err(format!(
                    "*FMUstate = {:#x} is not NULL and not a state of this instance",
                    *slot
                ));
            }
            let handle = if *slot == 0 { next_handle() } else { *slot };
            let saved = me.capture();
            me.saved.insert(handle, saved);
            *slot = handle;
            me.event(|| format!("FMU state {handle:#x} saved at t = {}", me.time));
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2SetFMUstate`.
    pub fn set_fmu_state(&mut self, handle: usize) -> Status {
        self.run(Function::SetFMUstate, |me| {
            let saved = me
                .saved
                .get(&handle)
                .ok_or_else(|| format!("FMUstate {handle:#x} is not a state of this instance"))?
                .clone();
            me.apply(saved)?;
            me.event(|| format!("FMU state {handle:#x} restored, t = {}", me.time));
            Ok(Status::fmi2OK)
        })
    }

    fn apply(&mut self, saved: Saved<S::Snapshot>) -> Outcome<()> {
        let lifecycle = saved.check()?;
        let old_values = std::mem::replace(&mut self.values, saved.values);
        let old_start = std::mem::replace(&mut self.start_time, saved.start_time);
        let result = match &saved.sim {
            None => {
                self.sim = None;
                self.sim_key = None;
                Ok(())
            }
            Some(snapshot) => self
                .ensure_sim()
                .map_err(|e| format!("cannot rebuild the model of the saved state: {e}"))
                .and_then(|()| {
                    let sim = self.sim.as_mut().expect("built");
                    sim.restore(snapshot)?;
                    // A saved model is never behind its time (each step ends
                    // on the grid point of its end); forged bytes can say
                    // otherwise, and the next step would silently run the gap.
                    match sim.steps_to(saved.time) {
                        n if n > 0 => Err(format!(
                            "the saved model is {n} internal steps behind the saved time {:e}: the state is inconsistent",
                            saved.time
                        )),
                        _ => Ok(()),
                    }
                }),
        };
        if let Err(e) = result {
            self.values = old_values;
            self.start_time = old_start;
            return Err(e);
        }
        self.stop_time = saved.stop_time;
        self.time = saved.time;
        self.terminate_requested = saved.terminate_requested;
        self.state = lifecycle;
        Ok(())
    }

    /// `fmi2FreeFMUstate`: frees the state and sets the handle to 0 (NULL).
    /// A NULL handle is a no-op.
    pub fn free_fmu_state(&mut self, slot: &mut usize) -> Status {
        self.run(Function::FreeFMUstate, |me| {
            if *slot == 0 {
                return Ok(Status::fmi2OK);
            }
            if me.saved.remove(slot).is_none() {
                return Err(format!("FMUstate {:#x} is not a state of this instance", *slot));
            }
            *slot = 0;
            Ok(Status::fmi2OK)
        })
    }

    fn encode(&self, handle: usize) -> Outcome<Vec<u8>> {
        let saved = self
            .saved
            .get(&handle)
            .ok_or_else(|| format!("FMUstate {handle:#x} is not a state of this instance"))?;
        let payload = postcard::to_stdvec(saved).map_err(|e| format!("cannot encode the state: {e}"))?;
        Ok(state_bytes::encode(guid(), &payload))
    }

    /// `fmi2SerializedFMUstateSize`.
    pub fn serialized_fmu_state_size(&mut self, handle: usize, size: &mut usize) -> Status {
        self.run(Function::SerializedFMUstateSize, |me| {
            *size = me.encode(handle)?.len();
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2SerializeFMUstate`: `out` must hold at least the size that
    /// `fmi2SerializedFMUstateSize` gave.
    pub fn serialize_fmu_state(&mut self, handle: usize, out: &mut [u8]) -> Status {
        self.run(Function::SerializeFMUstate, |me| {
            let bytes = me.encode(handle)?;
            if out.len() < bytes.len() {
                return Err(format!(
                    "size = {} is smaller than the serialized state ({} bytes, see fmi2SerializedFMUstateSize)",
                    out.len(),
                    bytes.len()
                ));
            }
            out[..bytes.len()].copy_from_slice(&bytes);
            Ok(Status::fmi2OK)
        })
    }

    /// `fmi2DeSerializeFMUstate`: decodes into a new state of this instance
    /// (or overwrites `*slot` if it is one). Nothing is applied until
    /// `fmi2SetFMUstate`.
    pub fn deserialize_fmu_state(&mut self, bytes: &[u8], slot: &mut usize) -> Status {
        self.run(Function::DeSerializeFMUstate, |me| {
            if *slot != 0 && !me.saved.contains_key(slot) {
                return Err(format!(
                    "*FMUstate = {:#x} is not NULL and not a state of this instance",
                    *slot
                ));
            }
            let payload = state_bytes::decode(guid(), bytes).map_err(|e| e.to_string())?;
            let saved: Saved<S::Snapshot> =
                postcard::from_bytes(payload).map_err(|e| format!("the payload cannot be decoded: {e}"))?;
            saved
                .check()
                .map_err(|e| format!("the decoded state is invalid: {e}"))?;
            let handle = if *slot == 0 { next_handle() } else { *slot };
            me.saved.insert(handle, saved);
            *slot = handle;
            Ok(Status::fmi2OK)
        })
    }
}

fn base_name(ty: BaseType) -> &'static str {
    match ty {
        BaseType::Real => "Real",
        BaseType::Integer => "Integer",
        BaseType::Boolean => "Boolean",
        BaseType::String => "String",
    }
}

fn kind_name(kind: i32) -> String {
    match fmi2StatusKind::from_raw(kind) {
        Some(k) => format!("{k:?}"),
        None => format!("{kind} (not an fmi2StatusKind)"),
    }
}
