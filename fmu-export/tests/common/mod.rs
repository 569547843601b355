//! Test helpers: a host for the C API of the rlib, as FMPy or any other
//! importer would drive it, with a logger that records every message.

#![allow(dead_code, unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_void};
use std::sync::Mutex;

use fmu_export::Var;
use fmu_export::capi::*;
use fmu_export::fmi2::sys::*;

/// One logger call: status, category, message.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub instance: String,
    pub status: fmi2Status,
    pub category: String,
    pub message: String,
}

/// What the logger's componentEnvironment points to.
#[derive(Default)]
pub struct Log(pub Mutex<Vec<Message>>);

impl Log {
    pub fn messages(&self) -> Vec<Message> {
        self.0.lock().unwrap().clone()
    }

    /// True if an fmi2Error message containing `needle` was logged.
    pub fn has_error(&self, needle: &str) -> bool {
        self.messages()
            .iter()
            .any(|m| m.status == fmi2Status::fmi2Error && m.category == "logStatusError" && m.message.contains(needle))
    }
}

/// The logger. FMI 2.0's logger is C-variadic, which stable Rust cannot
/// define; the FMU always calls it with the format "%s" and one string, and
/// on the x86-64 System V and AArch64 Linux ABIs a variadic call passes
/// those six arguments exactly as a call of this non-variadic function does.
unsafe extern "C" fn logger6(
    env: fmi2ComponentEnvironment,
    instance: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    format: fmi2String,
    arg: *const c_char,
) {
    let s = |p: *const c_char| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned();
    assert_eq!(s(format), "%s", "the FMU must pass its message as an argument");
    let log = unsafe { &*(env as *const Log) };
    log.0.lock().unwrap().push(Message {
        instance: s(instance),
        status,
        category: s(category),
        message: s(arg),
    });
}

pub fn callbacks(log: &Log) -> fmi2CallbackFunctions {
    type Variadic = unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    // SAFETY: see `logger6`.
    let logger: Variadic = unsafe { std::mem::transmute(logger6 as unsafe extern "C" fn(_, _, _, _, _, _)) };
    fmi2CallbackFunctions {
        logger: Some(logger),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: log as *const Log as *mut c_void,
    }
}

pub fn guid() -> CString {
    CString::new(fmu_export::guid()).unwrap()
}

/// An instance driven through the C API.
pub struct Fmu {
    pub c: fmi2Component,
    pub log: Box<Log>,
    _callbacks: Box<fmi2CallbackFunctions>,
}

impl Fmu {
    /// Instantiates with the right GUID; panics if that fails.
    pub fn new(name: &str) -> Fmu {
        match Self::try_new(
            name,
            &guid(),
            fmi2Type::fmi2CoSimulation as i32,
            Some(c"file:///tmp/resources"),
        ) {
            Ok(f) => f,
            Err(log) => panic!("fmi2Instantiate failed: {:?}", log.messages()),
        }
    }

    /// Instantiates; on NULL returns the log.
    pub fn try_new(name: &str, guid: &CStr, fmu_type: i32, resources: Option<&CStr>) -> Result<Fmu, Box<Log>> {
        let log = Box::new(Log::default());
        let cb = Box::new(callbacks(&log));
        let name = CString::new(name).unwrap();
        let c = unsafe {
            fmi2Instantiate(
                name.as_ptr(),
                fmu_type,
                guid.as_ptr(),
                resources.map_or(std::ptr::null(), CStr::as_ptr),
                &*cb,
                fmi2False,
                fmi2False,
            )
        };
        if c.is_null() {
            Err(log)
        } else {
            Ok(Fmu { c, log, _callbacks: cb })
        }
    }

    pub fn set_real(&self, vars: &[(Var, f64)]) -> fmi2Status {
        let vr: Vec<u32> = vars.iter().map(|(v, _)| v.vr()).collect();
        let x: Vec<f64> = vars.iter().map(|(_, x)| *x).collect();
        unsafe { fmi2SetReal(self.c, vr.as_ptr(), vr.len(), x.as_ptr()) }
    }

    pub fn set_integer(&self, v: Var, x: i32) -> fmi2Status {
        unsafe { fmi2SetInteger(self.c, &v.vr(), 1, &x) }
    }

    pub fn set_boolean(&self, v: Var, x: bool) -> fmi2Status {
        let b = i32::from(x);
        unsafe { fmi2SetBoolean(self.c, &v.vr(), 1, &b) }
    }

    pub fn get_real(&self, vars: &[Var]) -> (fmi2Status, Vec<f64>) {
        let vr: Vec<u32> = vars.iter().map(|v| v.vr()).collect();
        let mut x = vec![f64::NAN; vr.len()];
        let s = unsafe { fmi2GetReal(self.c, vr.as_ptr(), vr.len(), x.as_mut_ptr()) };
        (s, x)
    }

    /// Every output in table order, the Boolean `contact` as 0.0 or 1.0.
    pub fn outputs(&self) -> Vec<f64> {
        let vars = output_vars();
        let reals: Vec<Var> = vars.iter().copied().filter(|v| *v != Var::contact).collect();
        let (s, x) = self.get_real(&reals);
        assert_eq!(s, fmi2Status::fmi2OK);
        let mut b = 0;
        let s = unsafe { fmi2GetBoolean(self.c, &Var::contact.vr(), 1, &mut b) };
        assert_eq!(s, fmi2Status::fmi2OK);
        let mut x = x.into_iter();
        vars.iter()
            .map(|v| {
                if *v == Var::contact {
                    f64::from(b)
                } else {
                    x.next().unwrap()
                }
            })
            .collect()
    }

    pub fn setup(&self, start: f64, stop: Option<f64>) -> fmi2Status {
        unsafe {
            fmi2SetupExperiment(
                self.c,
                fmi2False,
                0.0,
                start,
                i32::from(stop.is_some()),
                stop.unwrap_or(0.0),
            )
        }
    }

    pub fn enter(&self) -> fmi2Status {
        unsafe { fmi2EnterInitializationMode(self.c) }
    }

    pub fn exit(&self) -> fmi2Status {
        unsafe { fmi2ExitInitializationMode(self.c) }
    }

    /// Setup, enter and exit initialisation; panics on failure.
    pub fn init(&self, start: f64, stop: Option<f64>) {
        assert_eq!(self.setup(start, stop), fmi2Status::fmi2OK);
        assert_eq!(self.enter(), fmi2Status::fmi2OK);
        assert_eq!(self.exit(), fmi2Status::fmi2OK, "{:?}", self.log.messages());
    }

    pub fn do_step(&self, cp: f64, h: f64) -> fmi2Status {
        unsafe { fmi2DoStep(self.c, cp, h, fmi2False) }
    }

    pub fn terminate(&self) -> fmi2Status {
        unsafe { fmi2Terminate(self.c) }
    }

    /// Steps from `t0` with points t0 + n·dt (as FMPy does) for `n` steps and
    /// records the outputs after each.
    pub fn run(&self, t0: f64, dt: f64, from: usize, to: usize) -> Vec<Vec<f64>> {
        let mut rows = Vec::new();
        let mut t = t0 + from as f64 * dt;
        for n in from..to {
            let next = t0 + (n + 1) as f64 * dt;
            assert_eq!(
                self.do_step(t, next - t),
                fmi2Status::fmi2OK,
                "{:?}",
                self.log.messages()
            );
            t = next;
            rows.push(self.outputs());
        }
        rows
    }

    pub fn get_state(&self) -> fmi2FMUstate {
        let mut s: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(unsafe { fmi2GetFMUstate(self.c, &mut s) }, fmi2Status::fmi2OK);
        s
    }

    pub fn set_state(&self, s: fmi2FMUstate) -> fmi2Status {
        unsafe { fmi2SetFMUstate(self.c, s) }
    }

    pub fn serialize(&self, s: fmi2FMUstate) -> Vec<u8> {
        let mut n = 0usize;
        assert_eq!(
            unsafe { fmi2SerializedFMUstateSize(self.c, s, &mut n) },
            fmi2Status::fmi2OK
        );
        let mut bytes = vec![0u8; n];
        assert_eq!(
            unsafe { fmi2SerializeFMUstate(self.c, s, bytes.as_mut_ptr().cast(), n) },
            fmi2Status::fmi2OK
        );
        bytes
    }

    pub fn deserialize(&self, bytes: &[u8]) -> (fmi2Status, fmi2FMUstate) {
        let mut s: fmi2FMUstate = std::ptr::null_mut();
        let st = unsafe { fmi2DeSerializeFMUstate(self.c, bytes.as_ptr().cast(), bytes.len(), &mut s) };
        (st, s)
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        unsafe { fmi2FreeInstance(self.c) }
    }
}

/// The outputs, in table order.
pub fn output_vars() -> Vec<Var> {
    use fmu_export::fmi2::model_description::Causality;
    Var::ALL
        .into_iter()
        .filter(|v| v.spec().causality == Causality::Output)
        .collect()
}

/// Asserts bit-for-bit equality of two trajectories.
pub fn assert_bits_eq(a: &[Vec<f64>], b: &[Vec<f64>], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    for (i, (ra, rb)) in a.iter().zip(b).enumerate() {
        for (j, (x, y)) in ra.iter().zip(rb).enumerate() {
            assert!(
                x.to_bits() == y.to_bits(),
                "{what}: row {i}, output {:?}: {x:e} != {y:e}",
                output_vars()[j]
            );
        }
    }
}
