//! One FMU instance on the raw FMI 2.0 bindings of the `fmi` crate
//! (`fmi::fmi2::binding::Fmi2Binding`, loaded by `Fmi2Import::binding`).
//!
//! The harness does not use `fmi::fmi2::instance::Instance` because its
//! logger callback (fmi-sys 0.6's `callback_log`) builds a `CStr` from the
//! category pointer without checking for NULL, and pythonfmu 0.7.0 FMUs log
//! with a NULL category: the first message crashes the host (seen as a
//! SIGSEGV in `strlen` under gdb). Here the callbacks are the harness's own:
//! a NULL-safe logger ([`rotorsim_log_message`], behind the C shim
//! `logger.c` that does the printf formatting), `calloc`/`free`, and a
//! per-instance `componentEnvironment` that names the instance, so every
//! message is attributed exactly even when two runs in one process use the
//! same instance name. Status codes outside the six of FMI 2.0 are reported,
//! not trusted.
//!
//! This is the only module of the crate besides [`super::python`] with
//! `unsafe` code: calls into foreign FMU code.

#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use fmi::fmi2::binding::{self, Fmi2Binding, fmi2CallbackFunctions, fmi2Component};
use fmu_export::fmi2::Status;

use super::logs;

unsafe extern "C" {
    /// `logger.c`: formats and forwards to [`rotorsim_log_message`].
    fn rotorsim_fmi2_logger(
        env: binding::fmi2ComponentEnvironment,
        instance: binding::fmi2String,
        status: binding::fmi2Status,
        category: binding::fmi2String,
        message: binding::fmi2String,
        ...
    );
    fn calloc(n: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

/// What `componentEnvironment` points to.
struct LogEnv {
    instance: String,
}

fn string(p: *const c_char) -> Option<String> {
    // SAFETY: FMI 2.0 strings are NULL or NUL-terminated.
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

/// The Rust half of the logger: records the message (see [`logs`]). Every
/// pointer may be NULL; nothing unwinds into the FMU.
#[unsafe(no_mangle)]
pub extern "C" fn rotorsim_log_message(
    env: *mut c_void,
    instance: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    let _ = catch_unwind(|| {
        let name = if env.is_null() {
            string(instance).unwrap_or_else(|| "?".to_owned())
        } else {
            // SAFETY: `env` is the `LogEnv` this module passed to
            // fmi2Instantiate, alive until after fmi2FreeInstance.
            unsafe { &*(env as *const LogEnv) }.instance.clone()
        };
        logs::record(
            name,
            Status::from_raw(status),
            string(category).unwrap_or_default(),
            string(message).unwrap_or_else(|| "(NULL message)".to_owned()),
        );
    });
}

/// The functions the harness calls; an FMU binary without one of them is
/// refused at instantiation.
const REQUIRED: [&str; 12] = [
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2DoStep",
    "fmi2Terminate",
    "fmi2GetReal",
    "fmi2SetReal",
    "fmi2GetInteger",
    "fmi2SetInteger",
    "fmi2GetBoolean",
];

fn missing(b: &Fmi2Binding) -> Vec<&'static str> {
    let present = [
        b.fmi2Instantiate.is_ok(),
        b.fmi2FreeInstance.is_ok(),
        b.fmi2SetupExperiment.is_ok(),
        b.fmi2EnterInitializationMode.is_ok(),
        b.fmi2ExitInitializationMode.is_ok(),
        b.fmi2DoStep.is_ok(),
        b.fmi2Terminate.is_ok(),
        b.fmi2GetReal.is_ok(),
        b.fmi2SetReal.is_ok(),
        b.fmi2GetInteger.is_ok(),
        b.fmi2SetInteger.is_ok(),
        b.fmi2GetBoolean.is_ok(),
    ];
    REQUIRED
        .iter()
        .zip(present)
        .filter(|(_, p)| !p)
        .map(|(n, _)| *n)
        .collect()
}

/// A raw status, or the integer if it is none of FMI 2.0's six.
pub type RawStatus = Result<Status, u32>;

fn status(s: binding::fmi2Status) -> RawStatus {
    c_int::try_from(s).ok().and_then(Status::from_raw).ok_or(s)
}

/// An instantiated FMU. Dropping it calls `fmi2FreeInstance` before the
/// library, the callbacks and the environment go.
pub struct RawInstance {
    binding: Fmi2Binding,
    component: fmi2Component,
    _callbacks: Box<fmi2CallbackFunctions>,
    _env: Box<LogEnv>,
}

// SAFETY: FMI 2.0 asks of the functions of one instance only that they are
// not called concurrently ("the FMU functions of one instance don't need to
// be thread safe"); nothing ties an instance to the thread that
// instantiated it. `&mut self` on every call keeps them sequential, the
// callbacks (`rotorsim_fmi2_logger`, calloc, free) are thread-safe, and the
// environment and callbacks boxes are only read. pythonfmu's binary takes
// the GIL in each call (PyGILState_Ensure). This lets a pipelined run
// (`master::Session::run`) step the FMUs on a second thread.
unsafe impl Send for RawInstance {}

impl Drop for RawInstance {
    fn drop(&mut self) {
        // SAFETY: `component` came from this binding's fmi2Instantiate and
        // is freed once; the callbacks and environment outlive the call.
        let _ = catch_unwind(AssertUnwindSafe(|| unsafe {
            self.binding.fmi2FreeInstance(self.component)
        }));
    }
}

impl RawInstance {
    /// `fmi2Instantiate` for Co-Simulation. `Err` carries the reason
    /// (missing functions, or NULL returned).
    pub fn instantiate(
        binding: Fmi2Binding,
        name: &str,
        guid: &str,
        resource_uri: &str,
        logging_on: bool,
    ) -> Result<Self, String> {
        let absent = missing(&binding);
        if !absent.is_empty() {
            return Err(format!("the binary does not export {}", absent.join(", ")));
        }
        let env = Box::new(LogEnv {
            instance: name.to_owned(),
        });
        let callbacks = Box::new(fmi2CallbackFunctions {
            logger: Some(rotorsim_fmi2_logger),
            allocateMemory: Some(calloc),
            freeMemory: Some(free),
            stepFinished: None,
            componentEnvironment: &*env as *const LogEnv as *mut c_void,
        });
        let c = |s: &str, what: &str| CString::new(s).map_err(|_| format!("the {what} holds a NUL character"));
        let (cname, cguid, curi) = (
            c(name, "instance name")?,
            c(guid, "GUID")?,
            c(resource_uri, "resource URI")?,
        );
        // SAFETY: valid NUL-terminated strings and a callbacks struct that
        // lives as long as the instance (it is freed in Drop first).
        let component = unsafe {
            binding.fmi2Instantiate(
                cname.as_ptr(),
                binding::fmi2Type_fmi2CoSimulation,
                cguid.as_ptr(),
                curi.as_ptr(),
                &*callbacks,
                binding::fmi2False as _,
                c_int::from(logging_on),
            )
        };
        if component.is_null() {
            return Err("fmi2Instantiate returned NULL".to_owned());
        }
        Ok(Self {
            binding,
            component,
            _callbacks: callbacks,
            _env: env,
        })
    }

    /// `fmi2SetupExperiment` (no tolerance).
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> RawStatus {
        // SAFETY: a live component of this binding.
        status(unsafe {
            self.binding.fmi2SetupExperiment(
                self.component,
                binding::fmi2False as _,
                0.0,
                start,
                c_int::from(stop.is_some()),
                stop.unwrap_or(0.0),
            )
        })
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization_mode(&mut self) -> RawStatus {
        // SAFETY: as above.
        status(unsafe { self.binding.fmi2EnterInitializationMode(self.component) })
    }

    /// `fmi2ExitInitializationMode`.
    pub fn exit_initialization_mode(&mut self) -> RawStatus {
        // SAFETY: as above.
        status(unsafe { self.binding.fmi2ExitInitializationMode(self.component) })
    }

    /// `fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)`.
    pub fn do_step(&mut self, t: f64, h: f64) -> RawStatus {
        // SAFETY: as above.
        status(unsafe { self.binding.fmi2DoStep(self.component, t, h, binding::fmi2True as _) })
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) -> RawStatus {
        // SAFETY: as above.
        status(unsafe { self.binding.fmi2Terminate(self.component) })
    }

    /// `fmi2GetReal`; `out` has the length of `vrs`.
    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> RawStatus {
        assert_eq!(vrs.len(), out.len());
        // SAFETY: buffers of `vrs.len()` entries.
        status(unsafe {
            self.binding
                .fmi2GetReal(self.component, vrs.as_ptr(), vrs.len(), out.as_mut_ptr())
        })
    }

    /// `fmi2SetReal`.
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> RawStatus {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: as above.
        status(unsafe {
            self.binding
                .fmi2SetReal(self.component, vrs.as_ptr(), vrs.len(), values.as_ptr())
        })
    }

    /// `fmi2GetInteger`.
    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> RawStatus {
        assert_eq!(vrs.len(), out.len());
        // SAFETY: as above.
        status(unsafe {
            self.binding
                .fmi2GetInteger(self.component, vrs.as_ptr(), vrs.len(), out.as_mut_ptr())
        })
    }

    /// `fmi2SetInteger`.
    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> RawStatus {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: as above.
        status(unsafe {
            self.binding
                .fmi2SetInteger(self.component, vrs.as_ptr(), vrs.len(), values.as_ptr())
        })
    }

    /// `fmi2GetBoolean` (fmi2Boolean is a C int).
    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [i32]) -> RawStatus {
        assert_eq!(vrs.len(), out.len());
        // SAFETY: as above.
        status(unsafe {
            self.binding
                .fmi2GetBoolean(self.component, vrs.as_ptr(), vrs.len(), out.as_mut_ptr())
        })
    }

    /// `fmi2SetBoolean`.
    pub fn set_boolean(&mut self, vrs: &[u32], values: &[i32]) -> RawStatus {
        assert_eq!(vrs.len(), values.len());
        if self.binding.fmi2SetBoolean.is_err() {
            return Ok(Status::fmi2Error);
        }
        // SAFETY: as above.
        status(unsafe {
            self.binding
                .fmi2SetBoolean(self.component, vrs.as_ptr(), vrs.len(), values.as_ptr())
        })
    }

    /// `fmi2GetString` of one variable (copied before the next call).
    pub fn get_string(&mut self, vr: u32) -> (RawStatus, Option<String>) {
        if self.binding.fmi2GetString.is_err() {
            return (Ok(Status::fmi2Error), None);
        }
        let mut p: binding::fmi2String = std::ptr::null();
        // SAFETY: one value reference, one out pointer.
        let s = status(unsafe { self.binding.fmi2GetString(self.component, &vr, 1, &mut p) });
        (s, string(p))
    }

    /// `fmi2SetString` of one variable.
    pub fn set_string(&mut self, vr: u32, value: &CStr) -> RawStatus {
        if self.binding.fmi2SetString.is_err() {
            return Ok(Status::fmi2Error);
        }
        let p = value.as_ptr();
        // SAFETY: one value reference, one valid string.
        status(unsafe { self.binding.fmi2SetString(self.component, &vr, 1, &p) })
    }
}
