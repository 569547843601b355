//! A table of illegal call sequences and bad arguments, each driven through
//! the C API as a host would: every one returns fmi2Error (or NULL from
//! fmi2Instantiate) with a log message, and the process survives.

#![allow(unsafe_code)]

mod common;

use std::ffi::{CStr, CString};

use common::{Fmu, Log, callbacks, guid};
use fmu_export::Var;
use fmu_export::capi::*;
use fmu_export::fmi2::sys::*;

const OK: fmi2Status = fmi2Status::fmi2OK;
const ERR: fmi2Status = fmi2Status::fmi2Error;

type Case = (&'static str, &'static str, fn(&Fmu) -> fmi2Status);

fn initialized(f: &Fmu) {
    f.init(0.0, Some(1.0));
}

fn in_init_mode(f: &Fmu) {
    assert_eq!(f.setup(0.0, Some(1.0)), OK);
    assert_eq!(f.enter(), OK);
}

/// (case, text the error message must contain, calls).
const CASES: &[Case] = &[
    ("DoStep before initialisation", "illegal call sequence", |f| {
        f.do_step(0.0, 1e-3)
    }),
    ("DoStep in initialisation mode", "illegal call sequence", |f| {
        in_init_mode(f);
        f.do_step(0.0, 1e-3)
    }),
    ("DoStep after Terminate", "illegal call sequence", |f| {
        initialized(f);
        assert_eq!(f.terminate(), OK);
        f.do_step(0.0, 1e-3)
    }),
    ("SetReal on an output", "`y5` has causality=\"output\"", |f| {
        initialized(f);
        f.set_real(&[(Var::y5, 1.0)])
    }),
    ("SetReal on time", "`time` has causality=\"independent\"", |f| {
        initialized(f);
        f.set_real(&[(Var::time, 1.0)])
    }),
    (
        "GetReal of an unknown value reference",
        "unknown value reference 4242",
        |f| {
            initialized(f);
            let mut x = 0.0;
            unsafe { fmi2GetReal(f.c, &4242, 1, &mut x) }
        },
    ),
    (
        "SetReal of an unknown value reference",
        "unknown value reference 77",
        |f| unsafe { fmi2SetReal(f.c, &77, 1, &1.0) },
    ),
    (
        "GetReal of a Boolean variable",
        "is a Boolean variable, not a Real one",
        |f| {
            initialized(f);
            f.get_real(&[Var::contact]).0
        },
    ),
    ("GetString of any value reference", "no String variables", |f| {
        initialized(f);
        let mut s: fmi2String = std::ptr::null();
        unsafe { fmi2GetString(f.c, &0, 1, &mut s) }
    }),
    ("step size 0", "communicationStepSize = 0", |f| {
        initialized(f);
        f.do_step(0.0, 0.0)
    }),
    ("negative step size", "communicationStepSize = -0.001", |f| {
        initialized(f);
        f.do_step(0.0, -1e-3)
    }),
    ("NaN step size", "communicationStepSize = NaN", |f| {
        initialized(f);
        f.do_step(0.0, f64::NAN)
    }),
    ("NaN communication point", "currentCommunicationPoint = NaN", |f| {
        initialized(f);
        f.do_step(f64::NAN, 1e-3)
    }),
    (
        "a communication point that jumps",
        "does not continue the last step",
        |f| {
            initialized(f);
            assert_eq!(f.do_step(0.0, 1e-3), OK);
            f.do_step(0.5, 1e-3)
        },
    ),
    (
        "a communication point that goes back",
        "does not continue the last step",
        |f| {
            initialized(f);
            assert_eq!(f.do_step(0.0, 1e-3), OK);
            f.do_step(0.0, 1e-3)
        },
    ),
    ("a step past the stop time", "after the stop time", |f| {
        initialized(f);
        f.do_step(0.0, 1.5)
    }),
    ("NaN parameter E", "parameter `E` = NaN", |f| {
        assert_eq!(f.set_real(&[(Var::E, f64::NAN)]), OK);
        in_init_mode(f);
        f.exit()
    }),
    ("r0 = 0", "parameter `r0` = 0", |f| {
        assert_eq!(f.set_real(&[(Var::r0, 0.0)]), OK);
        in_init_mode(f);
        f.exit()
    }),
    ("r0 < 0", "parameter `r0` = -0.001", |f| {
        in_init_mode(f);
        assert_eq!(f.set_real(&[(Var::r0, -1e-3)]), OK);
        f.exit()
    }),
    ("mu < 0", "parameter `mu` = -0.1", |f| {
        assert_eq!(f.set_real(&[(Var::mu, -0.1)]), OK);
        in_init_mode(f);
        f.exit()
    }),
    ("internal_step = 0", "parameter `internal_step` = 0", |f| {
        assert_eq!(f.set_real(&[(Var::internal_step, 0.0)]), OK);
        in_init_mode(f);
        f.exit()
    }),
    ("internal_step < 0", "parameter `internal_step` = -0.00001", |f| {
        assert_eq!(f.set_real(&[(Var::internal_step, -1e-5)]), OK);
        in_init_mode(f);
        f.exit()
    }),
    ("ext_node out of range", "parameter `ext_node` = 0", |f| {
        assert_eq!(f.set_integer(Var::ext_node, 0), OK);
        in_init_mode(f);
        f.exit()
    }),
    ("tunable mu < 0 during the run", "parameter `mu` = -1", |f| {
        initialized(f);
        f.set_real(&[(Var::mu, -1.0)])
    }),
    ("NaN input", "parameter `F_ext_y` = NaN", |f| {
        initialized(f);
        f.set_real(&[(Var::F_ext_y, f64::NAN)])
    }),
    (
        "fixed parameter E after initialisation",
        "cannot be set in state `step complete`",
        |f| {
            initialized(f);
            f.set_real(&[(Var::E, 2e11)])
        },
    ),
    ("GetReal before initialisation mode", "illegal call sequence", |f| {
        f.get_real(&[Var::k_s]).0
    }),
    ("SetupExperiment after initialisation", "illegal call sequence", |f| {
        initialized(f);
        f.setup(0.0, None)
    }),
    ("EnterInitializationMode twice", "illegal call sequence", |f| {
        in_init_mode(f);
        f.enter()
    }),
    ("ExitInitializationMode without Enter", "illegal call sequence", |f| {
        f.exit()
    }),
    ("Terminate before initialisation", "illegal call sequence", |f| {
        f.terminate()
    }),
    (
        "stop time before start time",
        "stopTime = 1 must be finite and >= startTime = 2",
        |f| f.setup(2.0, Some(1.0)),
    ),
    ("unknown log category", "unknown log category `logEverything`", |f| {
        let cat = c"logEverything".as_ptr();
        unsafe { fmi2SetDebugLogging(f.c, fmi2True, 1, &cat) }
    }),
    ("NULL value array", "value is NULL", |f| {
        initialized(f);
        unsafe { fmi2GetReal(f.c, &Var::y5.vr(), 1, std::ptr::null_mut()) }
    }),
    (
        "SetFMUstate with a made-up handle",
        "is not a state of this instance",
        |f| {
            initialized(f);
            f.set_state(std::ptr::without_provenance_mut(0xdead_0000))
        },
    ),
    ("corrupt serialized bytes", "checksum mismatch", |f| {
        initialized(f);
        let s = f.get_state();
        let mut bytes = f.serialize(s);
        let n = bytes.len();
        bytes[n / 2] ^= 0x01;
        f.deserialize(&bytes).0
    }),
    ("truncated serialized bytes", "truncated", |f| {
        initialized(f);
        let s = f.get_state();
        let bytes = f.serialize(s);
        f.deserialize(&bytes[..bytes.len() - 7]).0
    }),
    ("bytes that are no FMU state", "magic", |f| {
        initialized(f);
        f.deserialize(&[0x42; 200]).0
    }),
    (
        "serialize into a short buffer",
        "smaller than the serialized state",
        |f| {
            initialized(f);
            let s = f.get_state();
            let mut buf = [0u8; 10];
            unsafe { fmi2SerializeFMUstate(f.c, s, buf.as_mut_ptr().cast(), buf.len()) }
        },
    ),
    ("GetDirectionalDerivative", "providesDirectionalDerivative", |f| {
        initialized(f);
        let (mut dv, z) = (0.0, 0.0);
        unsafe { fmi2GetDirectionalDerivative(f.c, &Var::y5.vr(), 1, &Var::F_ext_y.vr(), 1, &z, &mut dv) }
    }),
    ("SetRealInputDerivatives", "canInterpolateInputs", |f| {
        initialized(f);
        unsafe { fmi2SetRealInputDerivatives(f.c, &Var::F_ext_y.vr(), 1, &1, &1.0) }
    }),
    ("GetRealOutputDerivatives", "maxOutputDerivativeOrder", |f| {
        initialized(f);
        let mut x = 0.0;
        unsafe { fmi2GetRealOutputDerivatives(f.c, &Var::y5.vr(), 1, &1, &mut x) }
    }),
    ("CancelStep", "illegal call sequence", |f| {
        initialized(f);
        unsafe { fmi2CancelStep(f.c) }
    }),
    (
        "GetStatus(fmi2DoStepStatus)",
        "fmi2DoStepStatus is not available",
        |f| {
            initialized(f);
            let mut s = OK;
            unsafe { fmi2GetStatus(f.c, 0, &mut s) }
        },
    ),
    (
        "DoStep after an error",
        "illegal call sequence: not allowed in state `error`",
        |f| {
            initialized(f);
            assert_eq!(f.do_step(0.0, -1.0), ERR);
            f.do_step(0.0, 1e-3)
        },
    ),
];

#[test]
fn illegal_calls_return_fmi2error_with_a_message() {
    assert!(CASES.len() >= 20);
    let mut failures = Vec::new();
    for (name, needle, call) in CASES {
        let f = Fmu::new(name);
        let status = call(&f);
        let ok = status == ERR && f.log.has_error(needle);
        if !ok {
            failures.push(format!("{name}: status {status:?}, log {:?}", f.log.messages()));
        }
        // The instance says who it is in every message.
        assert!(f.log.messages().iter().all(|m| m.instance == *name), "{name}");
        // After an error only Reset, FreeInstance and the getters remain;
        // Reset makes the instance usable again.
        assert_eq!(unsafe { fmi2Reset(f.c) }, OK, "{name}: reset");
        f.init(0.0, Some(1.0));
        assert_eq!(f.do_step(0.0, 1e-3), OK, "{name}: step after reset");
    }
    assert!(
        failures.is_empty(),
        "{} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn bad_instantiate_arguments_return_null() {
    let cs = fmi2Type::fmi2CoSimulation as i32;
    let good = guid();
    let wrong = CString::new("{00000000-0000-0000-0000-000000000000}").unwrap();
    let cases: [(&str, &CStr, i32, Option<&CStr>, &str); 5] = [
        ("wrong GUID", &wrong, cs, None, "does not match this FMU's"),
        (
            "Model Exchange",
            &good,
            fmi2Type::fmi2ModelExchange as i32,
            None,
            "Co-Simulation only",
        ),
        ("no such fmuType", &good, 7, None, "fmuType = 7"),
        (
            "http resource URI",
            &good,
            cs,
            Some(c"http://example.invalid/r"),
            "not a file URI",
        ),
        ("empty instance name", &good, cs, None, "instanceName is NULL or empty"),
    ];
    for (name, g, ty, res, needle) in cases {
        let inst = if name == "empty instance name" { "" } else { name };
        match Fmu::try_new(inst, g, ty, res) {
            Ok(_) => panic!("{name}: instantiated"),
            Err(log) => assert!(log.has_error(needle), "{name}: {:?}", log.messages()),
        }
    }
    // The accepted resource URIs.
    for uri in [c"file:///tmp/x/resources", c"file:/tmp/x/resources"] {
        assert!(Fmu::try_new("uri", &good, cs, Some(uri)).is_ok(), "{uri:?}");
    }
    assert!(Fmu::try_new("null uri", &good, cs, None).is_ok());

    // NULL callbacks, a NULL logger, a NULL instance name, a NULL GUID:
    // NULL, no crash (without a logger nothing can be told).
    let log = Log::default();
    let mut cb = callbacks(&log);
    let n = c"x".as_ptr();
    let c = unsafe { fmi2Instantiate(n, cs, good.as_ptr(), std::ptr::null(), std::ptr::null(), 0, 0) };
    assert!(c.is_null());
    let c = unsafe { fmi2Instantiate(std::ptr::null(), cs, good.as_ptr(), std::ptr::null(), &cb, 0, 0) };
    assert!(c.is_null());
    let c = unsafe { fmi2Instantiate(n, cs, std::ptr::null(), std::ptr::null(), &cb, 0, 0) };
    assert!(c.is_null());
    assert!(log.has_error("fmuGUID is NULL"));
    cb.logger = None;
    let c = unsafe { fmi2Instantiate(n, cs, good.as_ptr(), std::ptr::null(), &cb, 0, 0) };
    assert!(c.is_null());
}

#[test]
fn unknown_component_handles_are_refused() {
    let junk = std::ptr::without_provenance_mut(0x1234_5678);
    for c in [std::ptr::null_mut(), junk] {
        assert_eq!(unsafe { fmi2DoStep(c, 0.0, 1e-3, 0) }, ERR);
        assert_eq!(unsafe { fmi2Reset(c) }, ERR);
        unsafe { fmi2FreeInstance(c) };
    }
    // A freed handle is unknown afterwards: no double free, no use after free.
    let f = Fmu::new("freed");
    let c = f.c;
    drop(f);
    assert_eq!(unsafe { fmi2EnterInitializationMode(c) }, ERR);
    unsafe { fmi2FreeInstance(c) };
}

#[test]
fn debug_logging_follows_the_categories() {
    let f = Fmu::new("logging");
    let set = |on: i32, cats: &[&CStr]| {
        let p: Vec<_> = cats.iter().map(|c| c.as_ptr()).collect();
        unsafe { fmi2SetDebugLogging(f.c, on, p.len(), p.as_ptr()) }
    };
    // Instantiated with loggingOn = false: no debug messages.
    assert_eq!(f.setup(0.0, None), OK);
    assert!(f.log.messages().is_empty(), "{:?}", f.log.messages());
    assert_eq!(set(1, &[c"logEvents"]), OK);
    assert_eq!(f.enter(), OK);
    assert_eq!(f.exit(), OK);
    let events: Vec<_> = f
        .log
        .messages()
        .into_iter()
        .filter(|m| m.category == "logEvents")
        .collect();
    assert_eq!(events.len(), 1, "{events:?}");
    assert!(events[0].message.contains("initialized at t = 0"));
    // logAll traces every step.
    assert_eq!(set(1, &[c"logAll"]), OK);
    assert_eq!(f.do_step(0.0, 1e-3), OK);
    assert!(
        f.log
            .messages()
            .iter()
            .any(|m| m.category == "logAll" && m.message.contains("fmi2DoStep"))
    );
    // Everything off: nothing but errors.
    assert_eq!(set(0, &[]), OK);
    let before = f.log.messages().len();
    assert_eq!(f.do_step(1e-3, 1e-3), OK);
    assert_eq!(f.log.messages().len(), before);
    // Every standard category is accepted.
    let all: Vec<CString> = fmu_export::fmi2::LogCategory::ALL
        .iter()
        .map(|c| CString::new(c.name()).unwrap())
        .collect();
    let refs: Vec<&CStr> = all.iter().map(|c| c.as_c_str()).collect();
    assert_eq!(set(0, &refs), OK);
}
