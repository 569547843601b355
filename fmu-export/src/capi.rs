//! The 34 `extern "C"` functions of FMI 2.0 Co-Simulation: the only `unsafe`
//! code of the crate.
//!
//! Each function converts its C arguments (checking NULL pointers, lengths
//! and alignment) and forwards to the crate's `Instance`, inside `catch_unwind`: a
//! panic becomes `fmi2Fatal` plus a log message and never unwinds into the
//! host.
//!
//! `fmi2Component` and `fmi2FMUstate` are opaque handles, not addresses:
//! the instances live in a process-wide registry, so that NULL, a freed or a
//! made-up handle gives `fmi2Error` instead of undefined behaviour, and two
//! instances on two threads never share anything but the registry's lock.
//!
//! The functions are public so that the tests can call them through the
//! rlib exactly as a host calls them through the shared library.

#![allow(unsafe_code, non_snake_case)]

use std::collections::HashMap;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::hash::{BuildHasherDefault, Hasher};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use crate::fmi2::sys::{self, *};
use crate::fmi2::{Function, LogCategory, Status};
use crate::instance::{Instance, LogSink, check_instantiate, next_handle};
use crate::rotor::RotorSim;

/// The instance type behind the C API.
pub type RotorInstance = Instance<RotorSim>;

type Cell = Arc<Mutex<RotorInstance>>;

/// The hasher of the registry. Its keys are handles from
/// [`next_handle`], distinct multiples of 16 made by this crate, not input
/// an attacker chooses, so SipHash's protection against chosen collisions
/// buys nothing; a Fibonacci multiply spreads them over the table's high
/// bits. (SipHash was a visible share of every call's cost, issue 8.)
#[derive(Default)]
struct HandleHasher(u64);

impl Hasher for HandleHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }

    fn write_usize(&mut self, h: usize) {
        self.0 = (h as u64 ^ self.0).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

type Registry = HashMap<usize, Cell, BuildHasherDefault<HandleHasher>>;

static INSTANCES: Mutex<Registry> = Mutex::new(HashMap::with_hasher(BuildHasherDefault::new()));

fn registry() -> MutexGuard<'static, Registry> {
    INSTANCES.lock().unwrap_or_else(PoisonError::into_inner)
}

fn lock(cell: &Cell) -> MutexGuard<'_, RotorInstance> {
    cell.lock().unwrap_or_else(PoisonError::into_inner)
}

fn handle_of(p: *mut c_void) -> usize {
    p.addr()
}

fn pointer_of(h: usize) -> *mut c_void {
    std::ptr::without_provenance_mut(h)
}

/// The number of live instances (for tests).
pub fn live_instances() -> usize {
    registry().len()
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_owned()
    }
}

/// Runs `body` on the instance behind `c`, inside `catch_unwind`. An
/// unknown handle gives `fmi2Error` (there is no logger to tell).
fn with_instance(c: fmi2Component, f: Function, body: impl FnOnce(&mut RotorInstance) -> Status) -> fmi2Status {
    let Ok(Some(cell)) = catch_unwind(|| registry().get(&handle_of(c)).cloned()) else {
        return fmi2Status::fmi2Error;
    };
    match catch_unwind(AssertUnwindSafe(|| body(&mut lock(&cell)))) {
        Ok(s) => s,
        Err(payload) => {
            let msg = panic_message(payload.as_ref());
            catch_unwind(AssertUnwindSafe(|| lock(&cell).fatal(f, &msg))).unwrap_or(fmi2Status::fmi2Fatal)
        }
    }
}

/// A C array argument as a slice; `None` if NULL (with n > 0), misaligned
/// or impossibly long.
///
/// # Safety
/// If `p` is non-NULL it must point to `n` initialised `T`s that stay valid
/// and unaliased by writes for `'a`.
unsafe fn slice_in<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        return Some(&[]);
    }
    if p.is_null() || !p.is_aligned() || n > isize::MAX as usize / size_of::<T>().max(1) {
        return None;
    }
    // SAFETY: non-NULL, aligned, length checked; validity is the caller's
    // contract (the FMI standard's for the host).
    Some(unsafe { std::slice::from_raw_parts(p, n) })
}

/// A C output array as a mutable slice; as [`slice_in`].
///
/// # Safety
/// If `p` is non-NULL it must point to `n` writable `T`s, not aliased for `'a`.
unsafe fn slice_out<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        return Some(&mut []);
    }
    if p.is_null() || !p.is_aligned() || n > isize::MAX as usize / size_of::<T>().max(1) {
        return None;
    }
    // SAFETY: as in `slice_in`.
    Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// A C string argument; `None` if NULL.
///
/// # Safety
/// If non-NULL, `p` must point to a NUL-terminated string.
unsafe fn string_in(p: *const c_char) -> Option<String> {
    if p.is_null() {
        return None;
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract.
    Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

/// The host's logger with its environment pointer and the instance name.
struct HostLogger {
    logger: unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...),
    env: fmi2ComponentEnvironment,
    name: CString,
}

// SAFETY: `env` is the host's opaque pointer; this crate never dereferences
// it, it only hands it back to the host's logger, as FMI 2.0 requires.
unsafe impl Send for HostLogger {}

impl HostLogger {
    fn send(&self, status: Status, category: LogCategory, message: &str) {
        let msg = CString::new(message.replace('\0', " ")).expect("NULs replaced");
        // SAFETY: the logger comes from the host's fmi2CallbackFunctions; the
        // format "%s" consumes exactly the one string argument passed, so
        // '%' in the message is printed literally.
        unsafe {
            (self.logger)(
                self.env,
                self.name.as_ptr(),
                status,
                category.c_name().as_ptr(),
                c"%s".as_ptr(),
                msg.as_ptr(),
            )
        }
    }
}

fn bad_pointer(inst: &mut RotorInstance, f: Function, what: &str) -> fmi2Status {
    let msg = format!("{what} is NULL, misaligned or too long");
    inst.fail(f, &msg)
}

// ---- platform ---------------------------------------------------------------

/// `fmi2GetTypesPlatform`: `"default"`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    sys::fmi2TypesPlatform.as_ptr()
}

/// `fmi2GetVersion`: `"2.0"`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    sys::fmi2Version.as_ptr()
}

// ---- creation and destruction ---------------------------------------------

/// `fmi2Instantiate`. Returns NULL, with a log message where a logger is
/// known, for: NULL callbacks or logger, a NULL or empty instance name, a
/// NULL or wrong GUID, Model Exchange, or a resource location that is not a
/// `file:` URI. NULL as resource location is accepted (the FMU has no
/// resources).
///
/// # Safety
/// Pointers must be NULL or valid as FMI 2.0 specifies.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: c_int,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let made = catch_unwind(|| {
        if functions.is_null() || !functions.is_aligned() {
            return None;
        }
        // SAFETY: non-NULL and aligned; the host passes a valid struct.
        let cb = unsafe { *functions };
        let logger = cb.logger?;
        // SAFETY: NULL or NUL-terminated (FMI 2.0).
        let name = unsafe { string_in(instanceName) }.unwrap_or_default();
        let host = HostLogger {
            logger,
            env: cb.componentEnvironment,
            name: CString::new(name.clone()).expect("from a C string"),
        };
        let refuse = |msg: &str| {
            host.send(
                Status::fmi2Error,
                LogCategory::StatusError,
                &format!("fmi2Instantiate: {msg}"),
            );
            None
        };
        if name.is_empty() {
            return refuse("instanceName is NULL or empty");
        }
        // SAFETY: as above.
        let Some(guid) = (unsafe { string_in(fmuGUID) }) else {
            return refuse("fmuGUID is NULL");
        };
        // SAFETY: as above.
        let resource = unsafe { string_in(fmuResourceLocation) };
        if let Err(msg) = check_instantiate(fmuType, &guid, resource.as_deref()) {
            return refuse(&msg);
        }
        let sink: LogSink = Box::new(move |status, category, message| host.send(status, category, message));
        let inst = Instance::new(&name, sink, loggingOn != 0);
        let handle = next_handle();
        registry().insert(handle, Arc::new(Mutex::new(inst)));
        Some(handle)
    });
    match made {
        Ok(Some(h)) => pointer_of(h),
        _ => std::ptr::null_mut(),
    }
}

/// `fmi2FreeInstance`. NULL or an unknown handle is ignored.
///
/// # Safety
/// None beyond FMI 2.0's: `c` is any value.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    let _ = catch_unwind(|| {
        let Some(cell) = registry().get(&handle_of(c)).cloned() else {
            return;
        };
        let mut inst = lock(&cell);
        if inst.check_state(Function::FreeInstance) == Status::fmi2OK {
            inst.free();
            drop(inst);
            let mut reg = registry();
            reg.remove(&handle_of(c));
            if reg.is_empty() {
                // No heap memory in process-wide state once every instance
                // is freed: a host that then unloads the library (FMPy does
                // at every fmi2FreeInstance) would lose it.
                reg.shrink_to_fit();
            }
        }
    });
}

/// `fmi2SetDebugLogging` with the standard categories.
///
/// # Safety
/// `categories` must be NULL or point to `nCategories` C strings.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    with_instance(c, Function::SetDebugLogging, |inst| {
        // SAFETY: the host's array of nCategories strings.
        let Some(ptrs) = (unsafe { slice_in(categories, nCategories) }) else {
            return bad_pointer(inst, Function::SetDebugLogging, "categories");
        };
        let mut names = Vec::with_capacity(ptrs.len());
        for &p in ptrs {
            // SAFETY: each entry is NULL or a C string.
            match unsafe { string_in(p) } {
                Some(s) => names.push(s),
                None => return inst.fail(Function::SetDebugLogging, "a category name is NULL"),
            }
        }
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        inst.set_debug_logging(loggingOn != 0, &refs)
    })
}

// ---- initialisation, termination -------------------------------------------

/// `fmi2SetupExperiment`.
///
/// # Safety
/// None beyond FMI 2.0's.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    with_instance(c, Function::SetupExperiment, |inst| {
        inst.setup_experiment(
            (toleranceDefined != 0).then_some(tolerance),
            startTime,
            (stopTimeDefined != 0).then_some(stopTime),
        )
    })
}

/// `fmi2EnterInitializationMode`.
///
/// # Safety
/// None beyond FMI 2.0's.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    with_instance(c, Function::EnterInitializationMode, |i| i.enter_initialization_mode())
}

/// `fmi2ExitInitializationMode`: validates the parameters and builds the
/// rotor.
///
/// # Safety
/// None beyond FMI 2.0's.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    with_instance(c, Function::ExitInitializationMode, |i| i.exit_initialization_mode())
}

/// `fmi2Terminate`.
///
/// # Safety
/// None beyond FMI 2.0's.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    with_instance(c, Function::Terminate, |i| i.terminate())
}

/// `fmi2Reset`.
///
/// # Safety
/// None beyond FMI 2.0's.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    with_instance(c, Function::Reset, |i| i.reset())
}

// ---- getters and setters -----------------------------------------------------

macro_rules! getter {
    ($(#[$doc:meta])* $name:ident, $ty:ty, $method:ident, $f:expr) => {
        $(#[$doc])*
        ///
        /// # Safety
        /// `vr` and `value` must be NULL or point to `nvr` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            nvr: usize,
            value: *mut $ty,
        ) -> fmi2Status {
            with_instance(c, $f, |inst| {
                // SAFETY: the host's arrays of nvr elements.
                let Some(vrs) = (unsafe { slice_in(vr, nvr) }) else {
                    return bad_pointer(inst, $f, "vr");
                };
                // SAFETY: as above.
                let Some(out) = (unsafe { slice_out(value, nvr) }) else {
                    return bad_pointer(inst, $f, "value");
                };
                inst.$method(vrs, out)
            })
        }
    };
}

macro_rules! setter {
    ($(#[$doc:meta])* $name:ident, $ty:ty, $method:ident, $f:expr) => {
        $(#[$doc])*
        ///
        /// # Safety
        /// `vr` and `value` must be NULL or point to `nvr` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            nvr: usize,
            value: *const $ty,
        ) -> fmi2Status {
            with_instance(c, $f, |inst| {
                // SAFETY: the host's arrays of nvr elements.
                let Some(vrs) = (unsafe { slice_in(vr, nvr) }) else {
                    return bad_pointer(inst, $f, "vr");
                };
                // SAFETY: as above.
                let Some(vals) = (unsafe { slice_in(value, nvr) }) else {
                    return bad_pointer(inst, $f, "value");
                };
                inst.$method(vrs, vals)
            })
        }
    };
}

getter!(
    /// `fmi2GetReal`.
    fmi2GetReal, fmi2Real, get_real, Function::GetReal
);
getter!(
    /// `fmi2GetInteger`.
    fmi2GetInteger, fmi2Integer, get_integer, Function::GetInteger
);
getter!(
    /// `fmi2GetBoolean`.
    fmi2GetBoolean, fmi2Boolean, get_boolean, Function::GetBoolean
);
setter!(
    /// `fmi2SetReal`.
    fmi2SetReal, fmi2Real, set_real, Function::SetReal
);
setter!(
    /// `fmi2SetInteger`.
    fmi2SetInteger, fmi2Integer, set_integer, Function::SetInteger
);
setter!(
    /// `fmi2SetBoolean`.
    fmi2SetBoolean, fmi2Boolean, set_boolean, Function::SetBoolean
);

/// `fmi2GetString`: the FMU has no String variables.
///
/// # Safety
/// `vr` must be NULL or point to `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *mut fmi2String,
) -> fmi2Status {
    with_instance(c, Function::GetString, |inst| {
        // SAFETY: the host's array of nvr elements.
        let Some(vrs) = (unsafe { slice_in(vr, nvr) }) else {
            return bad_pointer(inst, Function::GetString, "vr");
        };
        inst.get_string(vrs)
    })
}

/// `fmi2SetString`: the FMU has no String variables.
///
/// # Safety
/// `vr` must be NULL or point to `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *const fmi2String,
) -> fmi2Status {
    with_instance(c, Function::SetString, |inst| {
        // SAFETY: the host's array of nvr elements.
        let Some(vrs) = (unsafe { slice_in(vr, nvr) }) else {
            return bad_pointer(inst, Function::SetString, "vr");
        };
        inst.set_string(vrs)
    })
}

// ---- FMU states ------------------------------------------------------------

/// Reads the handle behind an `fmi2FMUstate*`.
///
/// # Safety
/// `p` must be NULL or point to an `fmi2FMUstate`.
unsafe fn read_slot(p: *mut fmi2FMUstate) -> Option<usize> {
    if p.is_null() || !p.is_aligned() {
        return None;
    }
    // SAFETY: non-NULL and aligned.
    Some(handle_of(unsafe { *p }))
}

/// # Safety
/// As [`read_slot`], writable.
unsafe fn write_slot(p: *mut fmi2FMUstate, h: usize) {
    // SAFETY: checked by `read_slot` before.
    unsafe { *p = pointer_of(h) }
}

/// `fmi2GetFMUstate`.
///
/// # Safety
/// `FMUstate` must be NULL or point to an `fmi2FMUstate`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    with_instance(c, Function::GetFMUstate, |inst| {
        // SAFETY: see the function's contract.
        let Some(mut slot) = (unsafe { read_slot(FMUstate) }) else {
            return bad_pointer(inst, Function::GetFMUstate, "FMUstate");
        };
        let s = inst.get_fmu_state(&mut slot);
        // SAFETY: checked by read_slot.
        unsafe { write_slot(FMUstate, slot) };
        s
    })
}

/// `fmi2SetFMUstate`.
///
/// # Safety
/// None beyond FMI 2.0's: the handle is checked.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    with_instance(c, Function::SetFMUstate, |inst| inst.set_fmu_state(handle_of(FMUstate)))
}

/// `fmi2FreeFMUstate`: frees and sets `*FMUstate` to NULL.
///
/// # Safety
/// `FMUstate` must be NULL or point to an `fmi2FMUstate`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    with_instance(c, Function::FreeFMUstate, |inst| {
        // SAFETY: see the function's contract.
        let Some(mut slot) = (unsafe { read_slot(FMUstate) }) else {
            return bad_pointer(inst, Function::FreeFMUstate, "FMUstate");
        };
        let s = inst.free_fmu_state(&mut slot);
        // SAFETY: checked by read_slot.
        unsafe { write_slot(FMUstate, slot) };
        s
    })
}

/// `fmi2SerializedFMUstateSize`.
///
/// # Safety
/// `size` must be NULL or point to a `size_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    with_instance(c, Function::SerializedFMUstateSize, |inst| {
        // SAFETY: one size_t.
        let Some(out) = (unsafe { slice_out(size, 1) }) else {
            return bad_pointer(inst, Function::SerializedFMUstateSize, "size");
        };
        inst.serialized_fmu_state_size(handle_of(FMUstate), &mut out[0])
    })
}

/// `fmi2SerializeFMUstate`.
///
/// # Safety
/// `serializedState` must be NULL or point to `size` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    with_instance(c, Function::SerializeFMUstate, |inst| {
        // SAFETY: the host's buffer of `size` bytes.
        let Some(out) = (unsafe { slice_out(serializedState.cast::<u8>(), size) }) else {
            return bad_pointer(inst, Function::SerializeFMUstate, "serializedState");
        };
        inst.serialize_fmu_state(handle_of(FMUstate), out)
    })
}

/// `fmi2DeSerializeFMUstate`. Corrupt, truncated or foreign bytes give
/// `fmi2Error`.
///
/// # Safety
/// `serializedState` must be NULL or point to `size` bytes; `FMUstate` NULL
/// or point to an `fmi2FMUstate`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    with_instance(c, Function::DeSerializeFMUstate, |inst| {
        // SAFETY: the host's `size` bytes.
        let Some(bytes) = (unsafe { slice_in(serializedState.cast::<u8>(), size) }) else {
            return bad_pointer(inst, Function::DeSerializeFMUstate, "serializedState");
        };
        // SAFETY: see the function's contract.
        let Some(mut slot) = (unsafe { read_slot(FMUstate) }) else {
            return bad_pointer(inst, Function::DeSerializeFMUstate, "FMUstate");
        };
        let s = inst.deserialize_fmu_state(bytes, &mut slot);
        // SAFETY: checked by read_slot.
        unsafe { write_slot(FMUstate, slot) };
        s
    })
}

// ---- unsupported features ------------------------------------------------------

/// `fmi2GetDirectionalDerivative`: not provided
/// (`providesDirectionalDerivative="false"`), `fmi2Error`.
///
/// # Safety
/// None: no argument is read.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _vUnknown_ref: *const fmi2ValueReference,
    _nUnknown: usize,
    _vKnown_ref: *const fmi2ValueReference,
    _nKnown: usize,
    _dvKnown: *const fmi2Real,
    _dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    with_instance(c, Function::GetDirectionalDerivative, |i| {
        i.unsupported(
            Function::GetDirectionalDerivative,
            "providesDirectionalDerivative=\"false\"",
        )
    })
}

/// `fmi2SetRealInputDerivatives`: inputs are held, not interpolated
/// (`canInterpolateInputs="false"`), `fmi2Error`.
///
/// # Safety
/// None: no argument is read.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    with_instance(c, Function::SetRealInputDerivatives, |i| {
        i.unsupported(Function::SetRealInputDerivatives, "canInterpolateInputs=\"false\"")
    })
}

/// `fmi2GetRealOutputDerivatives`: `maxOutputDerivativeOrder="0"`,
/// `fmi2Error`.
///
/// # Safety
/// None: no argument is read.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    with_instance(c, Function::GetRealOutputDerivatives, |i| {
        i.unsupported(Function::GetRealOutputDerivatives, "maxOutputDerivativeOrder=\"0\"")
    })
}

// ---- stepping and status ----------------------------------------------------------

/// `fmi2DoStep`.
///
/// # Safety
/// None beyond FMI 2.0's.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    with_instance(c, Function::DoStep, |i| {
        i.do_step(currentCommunicationPoint, communicationStepSize)
    })
}

/// `fmi2CancelStep`: steps are synchronous, `fmi2Error`.
///
/// # Safety
/// None beyond FMI 2.0's.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    with_instance(c, Function::CancelStep, |i| i.cancel_step())
}

/// `fmi2GetStatus`: no status is available (no asynchronous steps),
/// `fmi2Error`.
///
/// # Safety
/// None: `value` is not written.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(c: fmi2Component, s: c_int, _value: *mut fmi2Status) -> fmi2Status {
    with_instance(c, Function::GetStatus, |i| i.get_status(s))
}

/// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime`.
///
/// # Safety
/// `value` must be NULL or point to an `fmi2Real`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(c: fmi2Component, s: c_int, value: *mut fmi2Real) -> fmi2Status {
    with_instance(c, Function::GetRealStatus, |i| {
        // SAFETY: one fmi2Real.
        let Some(out) = (unsafe { slice_out(value, 1) }) else {
            return bad_pointer(i, Function::GetRealStatus, "value");
        };
        i.get_real_status(s, &mut out[0])
    })
}

/// `fmi2GetIntegerStatus`: FMI 2.0 defines no Integer status, `fmi2Error`.
///
/// # Safety
/// None: `value` is not written.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: fmi2Component, s: c_int, _value: *mut fmi2Integer) -> fmi2Status {
    with_instance(c, Function::GetIntegerStatus, |i| i.get_integer_status(s))
}

/// `fmi2GetBooleanStatus`: `fmi2Terminated`.
///
/// # Safety
/// `value` must be NULL or point to an `fmi2Boolean`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: fmi2Component, s: c_int, value: *mut fmi2Boolean) -> fmi2Status {
    with_instance(c, Function::GetBooleanStatus, |i| {
        // SAFETY: one fmi2Boolean.
        let Some(out) = (unsafe { slice_out(value, 1) }) else {
            return bad_pointer(i, Function::GetBooleanStatus, "value");
        };
        i.get_boolean_status(s, &mut out[0])
    })
}

/// `fmi2GetStringStatus`: nothing pending, `fmi2Error`.
///
/// # Safety
/// None: `value` is not written.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(c: fmi2Component, s: c_int, _value: *mut fmi2String) -> fmi2Status {
    with_instance(c, Function::GetStringStatus, |i| i.get_string_status(s))
}

// Every function has exactly the signature of fmi2FunctionTypes.h: these
// coercions fail to compile otherwise.
const _: sys::fmi2GetTypesPlatformTYPE = fmi2GetTypesPlatform;
const _: sys::fmi2GetVersionTYPE = fmi2GetVersion;
const _: sys::fmi2SetDebugLoggingTYPE = fmi2SetDebugLogging;
const _: sys::fmi2InstantiateTYPE = fmi2Instantiate;
const _: sys::fmi2FreeInstanceTYPE = fmi2FreeInstance;
const _: sys::fmi2SetupExperimentTYPE = fmi2SetupExperiment;
const _: sys::fmi2EnterInitializationModeTYPE = fmi2EnterInitializationMode;
const _: sys::fmi2ExitInitializationModeTYPE = fmi2ExitInitializationMode;
const _: sys::fmi2TerminateTYPE = fmi2Terminate;
const _: sys::fmi2ResetTYPE = fmi2Reset;
const _: sys::fmi2GetRealTYPE = fmi2GetReal;
const _: sys::fmi2GetIntegerTYPE = fmi2GetInteger;
const _: sys::fmi2GetBooleanTYPE = fmi2GetBoolean;
const _: sys::fmi2GetStringTYPE = fmi2GetString;
const _: sys::fmi2SetRealTYPE = fmi2SetReal;
const _: sys::fmi2SetIntegerTYPE = fmi2SetInteger;
const _: sys::fmi2SetBooleanTYPE = fmi2SetBoolean;
const _: sys::fmi2SetStringTYPE = fmi2SetString;
const _: sys::fmi2GetFMUstateTYPE = fmi2GetFMUstate;
const _: sys::fmi2SetFMUstateTYPE = fmi2SetFMUstate;
const _: sys::fmi2FreeFMUstateTYPE = fmi2FreeFMUstate;
const _: sys::fmi2SerializedFMUstateSizeTYPE = fmi2SerializedFMUstateSize;
const _: sys::fmi2SerializeFMUstateTYPE = fmi2SerializeFMUstate;
const _: sys::fmi2DeSerializeFMUstateTYPE = fmi2DeSerializeFMUstate;
const _: sys::fmi2GetDirectionalDerivativeTYPE = fmi2GetDirectionalDerivative;
const _: sys::fmi2SetRealInputDerivativesTYPE = fmi2SetRealInputDerivatives;
const _: sys::fmi2GetRealOutputDerivativesTYPE = fmi2GetRealOutputDerivatives;
const _: sys::fmi2DoStepTYPE = fmi2DoStep;
const _: sys::fmi2CancelStepTYPE = fmi2CancelStep;
const _: sys::fmi2GetStatusTYPE = fmi2GetStatus;
const _: sys::fmi2GetRealStatusTYPE = fmi2GetRealStatus;
const _: sys::fmi2GetIntegerStatusTYPE = fmi2GetIntegerStatus;
const _: sys::fmi2GetBooleanStatusTYPE = fmi2GetBooleanStatus;
const _: sys::fmi2GetStringStatusTYPE = fmi2GetStringStatus;

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_panic_becomes_fmi2fatal_with_a_message() {
        let seen: Arc<Mutex<Vec<(Status, String)>>> = Arc::default();
        let sink_seen = Arc::clone(&seen);
        let sink: LogSink = Box::new(move |s, _, m| sink_seen.lock().unwrap().push((s, m.to_owned())));
        let handle = next_handle();
        registry().insert(handle, Arc::new(Mutex::new(Instance::new("p", sink, false))));
        let c = pointer_of(handle);
        let status = with_instance(c, Function::DoStep, |_| panic!("boom in the model"));
        assert_eq!(status, fmi2Status::fmi2Fatal);
        let log = seen.lock().unwrap().clone();
        assert!(
            log.iter()
                .any(|(s, m)| *s == Status::fmi2Fatal && m.contains("fmi2DoStep: internal error (panic): boom")),
            "{log:?}"
        );
        // The instance is fatal now: every call but fmi2FreeInstance fails.
        // SAFETY: plain values only.
        assert_eq!(unsafe { fmi2Reset(c) }, fmi2Status::fmi2Error);
        // SAFETY: as above.
        unsafe { fmi2FreeInstance(c) };
        assert!(!registry().contains_key(&handle));
    }
}
