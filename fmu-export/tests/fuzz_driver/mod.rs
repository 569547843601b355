//! The driver of the C-API fuzz target: it reads a byte string as a
//! sequence of calls of the 34 `fmi2*` functions, makes them exactly as a
//! host would (through the `extern "C"` functions of the rlib), and checks
//! every status and every message against what FMI 2.0 and the crate README
//! promise.
//!
//! Shared, unchanged, by the libFuzzer target `fuzz/fuzz_targets/capi.rs`
//! (included there with `#[path]`) and by the corpus replay test
//! `tests/capi_fuzz_replay.rs`, so that CI replays the committed corpus with
//! exactly the logic the fuzzer ran.
//!
//! ```text
//! input  = op*                      (at most MAX_OPS ops; a short input ends early,
//!                                    missing bytes read as 0)
//! op     = opcode byte (mod 32), then the op's argument bytes
//! args   : handles   1 byte  live instance / NULL / freed / made-up / FMU-state handle
//!          reals     1 byte  a table of hostile values (NaN, ±inf, ±0, MAX, subnormal,
//!                            1e±300, the FMU's defaults, ...) or 8 raw bytes
//!          VRs       1 byte  a valid VR 0..=40, or 41, 1000, u32::MAX, 4 raw bytes
//!          pointers  1 byte  valid / NULL / misaligned (valid memory, never dangling)
//! ```
//!
//! The format is part of the committed corpus: change it and the corpus must
//! be regenerated (docs/reliability.md).
//!
//! Checks (a violation is returned as `Err` and is a crash for the fuzzer):
//! - no call returns `fmi2Fatal` (the FMU returns it only for a caught panic),
//!   `fmi2Warning` or `fmi2Pending`; `fmi2Discard` only from `fmi2DoStep`;
//! - a call on a handle that is not a live instance returns `fmi2Error`;
//! - every `fmi2Error` of a live instance comes with an error message to the
//!   host's logger, with the right `componentEnvironment`, instance name,
//!   a standard category and the format `"%s"`;
//! - `fmi2Instantiate` returns NULL exactly when an argument is bad;
//! - the FMU never calls the memory callbacks or `stepFinished`;
//! - after `fmi2OK` from `fmi2DoStep` every Real output is finite and `time`
//!   is the end of the step; after `fmi2Discard` the model stays at the start
//!   of the step and `fmi2Terminated` is true;
//! - a step of more than `2 × MAX_INTERNAL_STEPS_PER_DO_STEP` internal steps
//!   is refused (the FMU's cap);
//! - `fmi2GetFMUstate` into a NULL slot always works; serialising is
//!   deterministic and deserialising own bytes gives the same bytes back;
//!   bytes with a flipped bit, cut or extended are refused;
//! - after freeing every instance the registry is empty again (no instance
//!   leaks).
//!
//! Cost bound: at most [`MAX_INTERNAL_STEPS`] internal steps of the model per
//! input (estimated from `time`, `internal_step` and the step, queried
//! before each `fmi2DoStep`; a step over the budget is skipped unless it is
//! one the FMU must refuse), so one input runs in milliseconds.

#![allow(unsafe_code, dead_code)]

use std::cell::{Cell, RefCell};
use std::collections::{BTreeMap, HashSet};
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::ptr;

use fmu_export::capi::*;
use fmu_export::fmi2::sys::*;
use fmu_export::{FORMAT_VERSION, MAX_INTERNAL_STEPS_PER_DO_STEP, Var};
use sha2::{Digest, Sha256};

/// Ops per input.
pub const MAX_OPS: usize = 64;
/// Internal steps of the model per input (estimated, see the module docs).
pub const MAX_INTERNAL_STEPS: f64 = 5_000.0;
/// Live instances at a time.
const MAX_LIVE: usize = 4;
/// FMU-state handles and serialised byte strings kept.
const MAX_STATES: usize = 16;
const MAX_BYTES: usize = 4;
/// Bytes of the state frame before the payload and after it (see
/// `src/state_bytes.rs`; `tests/capi_fuzz_replay.rs` checks that
/// [`frame`] matches the FMU's own bytes).
pub const FRAME_HEADER: usize = 8 + 4 + 8 + 38;
pub const FRAME_DIGEST: usize = 32;

/// What an input exercised: calls by (function, status), for the corpus
/// statistics of docs/reliability.md and the replay test's coverage checks.
#[derive(Debug, Default, Clone)]
pub struct Stats {
    pub ops: u64,
    pub calls: BTreeMap<(&'static str, &'static str), u64>,
    /// `fmi2DoStep` calls skipped because they exceeded the step budget.
    pub skipped_steps: u64,
    /// Estimated internal steps of the model.
    pub internal_steps: f64,
    /// `fmi2Instantiate` calls that returned an instance / NULL.
    pub instantiated: u64,
    pub refused: u64,
    /// States restored from forged (re-framed) bytes.
    pub forged_restores: u64,
    /// Steps of more than twice the FMU's cap, refused as they must be.
    pub cap_refusals: u64,
}

impl Stats {
    /// Adds `other` to `self`.
    pub fn merge(&mut self, other: &Stats) {
        self.ops += other.ops;
        for (k, n) in &other.calls {
            *self.calls.entry(*k).or_default() += n;
        }
        self.skipped_steps += other.skipped_steps;
        self.internal_steps += other.internal_steps;
        self.instantiated += other.instantiated;
        self.refused += other.refused;
        self.forged_restores += other.forged_restores;
        self.cap_refusals += other.cap_refusals;
    }

    /// Calls of `function` that returned `status`.
    pub fn count(&self, function: &str, status: fmi2Status) -> u64 {
        self.calls
            .iter()
            .filter(|((f, s), _)| *f == function && *s == status.name())
            .map(|(_, n)| n)
            .sum()
    }
}

/// Frames `payload` as the FMU's serialised-state bytes (magic, version,
/// length, GUID, payload, SHA-256): the way a host can forge a state that
/// passes the checksum.
pub fn frame(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(FRAME_HEADER + payload.len() + FRAME_DIGEST);
    out.extend_from_slice(b"RotorFMU");
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(fmu_export::guid().as_bytes());
    out.extend_from_slice(payload);
    let digest = Sha256::digest(&out);
    out.extend_from_slice(&digest);
    out
}

/// Runs one input. `Err` is a violation of the FMU's promises.
pub fn run(data: &[u8]) -> Result<Stats, String> {
    let baseline = live_instances();
    let mut d = Driver::new(data);
    let result = d.run_ops();
    let cleanup = d.free_all();
    let violations = take_violations();
    result?;
    cleanup?;
    if let Some(v) = violations.first() {
        return Err(format!("{v} ({} violations in callbacks)", violations.len()));
    }
    let live = live_instances();
    if live != baseline {
        return Err(format!(
            "{live} instances are registered after freeing all, {baseline} before the input"
        ));
    }
    Ok(d.stats)
}

// ---- input bytes -------------------------------------------------------------

struct Input<'a> {
    data: &'a [u8],
    pos: usize,
}

/// Hostile and typical reals; a selector byte beyond the table reads eight
/// raw bytes (any bit pattern, signalling NaNs included).
const REALS: [f64; 40] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    f64::MIN,
    f64::MIN_POSITIVE,
    5e-324,
    -5e-324,
    1e-300,
    1e300,
    1e-5,
    2e-5,
    1e-4,
    1e-3,
    2e-3,
    0.1,
    0.1000000000000003,
    0.2,
    0.5,
    0.9,
    5.0,
    1e9,
    1e-12,
    1.0 + f64::EPSILON,
    219.9114857512855,
    0.00155,
    1e-9,
    -1e-3,
    -1e-5,
    1e6,
    1e15,
    -1e15,
    2.5,
    1.9e11,
    7850.0,
    863.0,
];

const INTEGERS: [i32; 10] = [0, 1, 5, 9, 10, -1, 2, i32::MIN, i32::MAX, 8];

impl<'a> Input<'a> {
    fn done(&self) -> bool {
        self.pos >= self.data.len()
    }

    fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos = self.pos.saturating_add(1);
        b
    }

    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    fn flag(&mut self) -> c_int {
        match self.u8() % 4 {
            0 => 0,
            1 | 2 => 1,
            _ => -7, // a non-canonical fmi2Boolean: any non-zero is true
        }
    }

    fn real(&mut self) -> f64 {
        let b = self.u8() as usize;
        if b < REALS.len() {
            REALS[b]
        } else if b < 200 {
            // Small physical values 1e-4 .. 1.6e-2 and their negatives.
            let x = (b - REALS.len()) as f64 * 1e-4;
            if b.is_multiple_of(2) { x } else { -x }
        } else {
            f64::from_bits(u64::from_le_bytes(std::array::from_fn(|_| self.u8())))
        }
    }

    fn integer(&mut self) -> i32 {
        let b = self.u8() as usize;
        if b < INTEGERS.len() {
            INTEGERS[b]
        } else if b < 200 {
            (b % 12) as i32
        } else {
            self.u32() as i32
        }
    }

    /// A value reference: mostly valid, sometimes out of range.
    fn vr(&mut self) -> u32 {
        let b = self.u8();
        match b {
            0..=199 => u32::from(b) % Var::ALL.len() as u32,
            200..=219 => Var::ALL.len() as u32,
            220..=229 => 1000,
            230..=239 => u32::MAX,
            _ => self.u32(),
        }
    }

    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.u8()).collect()
    }
}

/// How an array argument is passed.
#[derive(Clone, Copy, PartialEq)]
enum PtrKind {
    Valid,
    Null,
    Misaligned,
}

fn ptr_kind(b: u8) -> PtrKind {
    match b % 8 {
        6 => PtrKind::Null,
        7 => PtrKind::Misaligned,
        _ => PtrKind::Valid,
    }
}

/// An array of `n` `T`s passed as `kind`; the storage stays alive as long as
/// the value, and a misaligned pointer still points into it.
struct Arr<T: Copy> {
    typed: Vec<T>,
    raw: Vec<u64>,
    kind: PtrKind,
}

impl<T: Copy> Arr<T> {
    fn new(values: Vec<T>, kind: PtrKind) -> Self {
        let words = (values.len() * size_of::<T>()).div_ceil(8) + 2;
        Arr {
            typed: values,
            raw: vec![0; words],
            kind,
        }
    }

    fn ptr(&mut self) -> *mut T {
        match self.kind {
            PtrKind::Valid => self.typed.as_mut_ptr(),
            PtrKind::Null => ptr::null_mut(),
            // 8-aligned storage plus one byte: misaligned for every T with an
            // alignment above 1, and every byte of n T's lies inside it.
            PtrKind::Misaligned => self.raw.as_mut_ptr().cast::<u8>().wrapping_add(1).cast::<T>(),
        }
    }

    fn len(&self) -> usize {
        self.typed.len()
    }
}

// ---- the host's callbacks ------------------------------------------------------

thread_local! {
    /// Addresses of the `LogState`s that are live `componentEnvironment`s.
    static ENVS: RefCell<HashSet<usize>> = RefCell::new(HashSet::new());
    /// Violations seen inside callbacks (they must not panic across C).
    static VIOLATIONS: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
}

fn violation(msg: String) {
    VIOLATIONS.with(|v| v.borrow_mut().push(msg));
}

fn take_violations() -> Vec<String> {
    VIOLATIONS.with(|v| std::mem::take(&mut *v.borrow_mut()))
}

/// What the logger's `componentEnvironment` points to.
struct LogState {
    name: String,
    messages: Cell<u64>,
    errors: Cell<u64>,
    last: RefCell<String>,
}

const CATEGORIES: [&str; 10] = [
    "logEvents",
    "logSingularLinearSystems",
    "logNonlinearSystems",
    "logDynamicStateSelection",
    "logStatusWarning",
    "logStatusDiscard",
    "logStatusError",
    "logStatusFatal",
    "logStatusPending",
    "logAll",
];

/// The logger. FMI 2.0's logger is C-variadic, which stable Rust cannot
/// define; the FMU always calls it with the format "%s" and one string, and
/// on the x86-64 System V and AArch64 Linux ABIs a variadic call passes
/// those six arguments exactly as a call of this non-variadic function does
/// (as in `tests/common/mod.rs`).
unsafe extern "C" fn logger6(
    env: fmi2ComponentEnvironment,
    instance: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    format: fmi2String,
    arg: *const c_char,
) {
    let known = ENVS.with(|e| e.borrow().contains(&env.addr()));
    if !known {
        violation(format!("logger called with an unknown componentEnvironment {env:p}"));
        return;
    }
    // SAFETY: `env` is a live `LogState` of this driver (checked above).
    let log = unsafe { &*env.cast::<LogState>() };
    let text = |p: *const c_char, what: &str| -> Option<String> {
        if p.is_null() {
            violation(format!("logger: {what} is NULL"));
            return None;
        }
        // SAFETY: the FMU passes NUL-terminated strings.
        Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
    };
    let (Some(instance), Some(category), Some(format), Some(message)) = (
        text(instance, "instanceName"),
        text(category, "category"),
        text(format, "message"),
        text(arg, "the %s argument"),
    ) else {
        return;
    };
    if instance != log.name {
        violation(format!("logger: instance name `{instance}`, expected `{}`", log.name));
    }
    if format != "%s" {
        violation(format!("logger: format `{format}` instead of \"%s\""));
    }
    if !CATEGORIES.contains(&category.as_str()) {
        violation(format!("logger: non-standard category `{category}`"));
    }
    log.messages.set(log.messages.get() + 1);
    if status == fmi2Status::fmi2Error {
        log.errors.set(log.errors.get() + 1);
    }
    *log.last.borrow_mut() = message;
}

unsafe extern "C" fn allocate(_nobj: usize, _size: usize) -> *mut c_void {
    violation("the FMU called allocateMemory (canNotUseMemoryManagementFunctions)".into());
    ptr::null_mut()
}

unsafe extern "C" fn free_memory(_obj: *mut c_void) {
    violation("the FMU called freeMemory (canNotUseMemoryManagementFunctions)".into());
}

unsafe extern "C" fn step_finished(_env: fmi2ComponentEnvironment, _status: fmi2Status) {
    violation("the FMU called stepFinished (canRunAsynchronuously=false)".into());
}

fn callbacks(log: &LogState, with_logger: bool, with_memory: bool) -> fmi2CallbackFunctions {
    type Variadic = unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    // SAFETY: see `logger6`.
    let logger: Variadic = unsafe { std::mem::transmute(logger6 as unsafe extern "C" fn(_, _, _, _, _, _)) };
    fmi2CallbackFunctions {
        logger: with_logger.then_some(logger),
        allocateMemory: with_memory.then_some(allocate as unsafe extern "C" fn(usize, usize) -> *mut c_void),
        freeMemory: with_memory.then_some(free_memory as unsafe extern "C" fn(*mut c_void)),
        stepFinished: with_memory
            .then_some(step_finished as unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)),
        componentEnvironment: ptr::from_ref(log).cast_mut().cast(),
    }
}

// ---- the driver ------------------------------------------------------------------

/// One live instance with what its callbacks point to.
struct Inst {
    c: fmi2Component,
    log: Box<LogState>,
    _callbacks: Box<fmi2CallbackFunctions>,
    /// The instance runs from a state restored from forged bytes, whose
    /// internal step count need not match its time (so the estimate of a
    /// step's work is only an upper bound).
    tainted: bool,
}

impl Drop for Inst {
    fn drop(&mut self) {
        let addr = ptr::from_ref(&*self.log).addr();
        ENVS.with(|e| e.borrow_mut().remove(&addr));
    }
}

fn register(log: &LogState) {
    ENVS.with(|e| e.borrow_mut().insert(ptr::from_ref(log).addr()));
}

/// A handle as the FMU makes them (opaque, never dereferenced by the host).
fn handle(h: usize) -> *mut c_void {
    ptr::without_provenance_mut(h)
}

/// The Real outputs (every output but the Boolean `contact`).
fn real_outputs() -> Vec<u32> {
    use fmu_export::fmi2::model_description::Causality;
    Var::ALL
        .into_iter()
        .filter(|v| v.spec().causality == Causality::Output && *v != Var::contact)
        .map(Var::vr)
        .collect()
}

const OK: fmi2Status = fmi2Status::fmi2OK;
const ERROR: fmi2Status = fmi2Status::fmi2Error;
const DISCARD: fmi2Status = fmi2Status::fmi2Discard;

struct Driver<'a> {
    inp: Input<'a>,
    live: Vec<Inst>,
    freed: Vec<fmi2Component>,
    states: Vec<fmi2FMUstate>,
    freed_states: Vec<fmi2FMUstate>,
    /// FMU states that come from forged bytes (or were saved from a tainted
    /// instance).
    forged: HashSet<usize>,
    /// Serialised states, and whether they are forged.
    bytes: Vec<(Vec<u8>, bool)>,
    steps_left: f64,
    stats: Stats,
}

type Res = Result<(), String>;

impl<'a> Driver<'a> {
    fn new(data: &'a [u8]) -> Self {
        Driver {
            inp: Input { data, pos: 0 },
            live: Vec::new(),
            freed: Vec::new(),
            states: Vec::new(),
            freed_states: Vec::new(),
            forged: HashSet::new(),
            bytes: Vec::new(),
            steps_left: MAX_INTERNAL_STEPS,
            stats: Stats::default(),
        }
    }

    fn run_ops(&mut self) -> Res {
        while !self.inp.done() && (self.stats.ops as usize) < MAX_OPS {
            self.stats.ops += 1;
            let op = self.inp.u8() % 32;
            self.op(op)?;
        }
        Ok(())
    }

    fn free_all(&mut self) -> Res {
        while let Some(inst) = self.live.pop() {
            let c = inst.c;
            // SAFETY: any value is accepted.
            unsafe { fmi2FreeInstance(c) };
            drop(inst);
        }
        Ok(())
    }

    /// Picks a component handle; returns it with the index of the live
    /// instance it denotes, if any.
    fn comp(&mut self) -> (fmi2Component, Option<usize>) {
        let b = self.inp.u8();
        let c = match b % 16 {
            0..=11 if !self.live.is_empty() => self.live[b as usize % self.live.len()].c,
            12 => self.freed.last().copied().unwrap_or(ptr::null_mut()),
            13 => handle(0xdead_0000 + 8 * usize::from(self.inp.u8())),
            14 => self.states.first().copied().unwrap_or(ptr::null_mut()),
            _ => ptr::null_mut(),
        };
        (c, self.live.iter().position(|i| i.c == c))
    }

    /// Picks an FMU-state handle (value).
    fn state(&mut self) -> fmi2FMUstate {
        let b = self.inp.u8();
        match b % 8 {
            0..=4 if !self.states.is_empty() => self.states[b as usize % self.states.len()],
            5 => self.freed_states.last().copied().unwrap_or(ptr::null_mut()),
            6 => handle(0xbeef_0000 + 16 * usize::from(self.inp.u8())),
            7 => self.live.first().map_or(ptr::null_mut(), |i| i.c),
            _ => ptr::null_mut(),
        }
    }

    fn errors(&self, target: Option<usize>) -> u64 {
        target.map_or(0, |i| self.live[i].log.errors.get())
    }

    fn last_message(&self, target: Option<usize>) -> String {
        target.map_or_else(String::new, |i| self.live[i].log.last.borrow().clone())
    }

    /// Makes one call and checks its status (see the module docs).
    fn call(
        &mut self,
        f: &'static str,
        target: Option<usize>,
        body: impl FnOnce() -> fmi2Status,
    ) -> Result<fmi2Status, String> {
        let errors = self.errors(target);
        let s = body();
        *self.stats.calls.entry((f, s.name())).or_default() += 1;
        let msg = || self.last_message(target);
        match s {
            fmi2Status::fmi2Fatal => return Err(format!("{f} returned fmi2Fatal (a panic inside the FMU): {}", msg())),
            fmi2Status::fmi2Warning | fmi2Status::fmi2Pending => {
                return Err(format!("{f} returned {s}, which this FMU never does: {}", msg()));
            }
            DISCARD if f != "fmi2DoStep" => return Err(format!("{f} returned fmi2Discard")),
            _ => {}
        }
        match target {
            None if s != ERROR => Err(format!("{f} on a handle that is no live instance returned {s}")),
            Some(_) if s == ERROR && self.errors(target) == errors => {
                Err(format!("{f} returned fmi2Error without an error message to the logger"))
            }
            _ => Ok(s),
        }
    }

    fn op(&mut self, op: u8) -> Res {
        match op {
            0 => self.instantiate(),
            1 => self.free_instance(),
            2 => self.set_debug_logging(),
            3 => self.setup_experiment(),
            4 => self.simple("fmi2EnterInitializationMode", fmi2EnterInitializationMode),
            5 => self.simple("fmi2ExitInitializationMode", fmi2ExitInitializationMode),
            6 => self.simple("fmi2Terminate", fmi2Terminate),
            7 => self.simple("fmi2Reset", fmi2Reset),
            8 => self.get_real(),
            9 => self.get_int("fmi2GetInteger", fmi2GetInteger),
            10 => self.get_int("fmi2GetBoolean", fmi2GetBoolean),
            11 => self.get_string(),
            12 => self.set_real(),
            13 => self.set_int(false),
            14 => self.set_int(true),
            15 => self.set_string(),
            16 => self.get_fmu_state(),
            17 => self.set_fmu_state(),
            18 => self.free_fmu_state(),
            19 => self.serialized_size(),
            20 => self.serialize(),
            21 => self.deserialize(),
            22 => self.unsupported(),
            23..=25 => self.do_step(),
            26 => self.simple("fmi2CancelStep", fmi2CancelStep),
            27 => self.status_functions(),
            28 => self.platform(),
            // The two ops that move a run forward, twice as likely.
            29 => self.initialize(),
            30 => self.set_real(),
            _ => self.instantiate(),
        }
    }

    // ---- lifecycle --------------------------------------------------------------

    fn instantiate(&mut self) -> Res {
        let name_sel = self.inp.u8() % 8;
        let fmu_type = match self.inp.u8() % 8 {
            0..=4 => 1,
            5 => 0,
            6 => 2,
            _ => self.inp.u32() as i32,
        };
        let guid_sel = self.inp.u8() % 8;
        let res_sel = self.inp.u8() % 8;
        let cb_sel = self.inp.u8() % 8;
        let (visible, logging_on) = (self.inp.flag(), self.inp.flag());
        if self.live.len() >= MAX_LIVE {
            return Ok(());
        }
        let name: Option<CString> = match name_sel {
            0 => None,
            1 => Some(CString::new("").unwrap()),
            2 => Some(CString::new("100%s%n%x %p").unwrap()),
            3 => Some(CString::new("x".repeat(300)).unwrap()),
            4 => Some(CString::new(vec![0xff, 0xfe, b'a']).unwrap()),
            _ => Some(CString::new(format!("fuzz{}", self.live.len())).unwrap()),
        };
        let right = CString::new(fmu_export::guid()).unwrap();
        let guid: Option<CString> = match guid_sel {
            0 => None,
            1 => Some(CString::new("").unwrap()),
            2 => Some(CString::new(fmu_export::guid().replace('-', "_")).unwrap()),
            _ => Some(right.clone()),
        };
        let resource: Option<&CStr> = match res_sel {
            0 | 1 => None,
            2 => Some(c"http://example.invalid/resources"),
            3 => Some(c""),
            4 => Some(c"file:/tmp/resources"),
            _ => Some(c"file:///tmp/resources"),
        };
        let log = Box::new(LogState {
            name: name
                .as_ref()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            messages: Cell::new(0),
            errors: Cell::new(0),
            last: RefCell::new(String::new()),
        });
        register(&log);
        let with_logger = cb_sel != 1;
        let cb = Box::new(callbacks(&log, with_logger, cb_sel >= 6));
        let cb_ptr: *const fmi2CallbackFunctions = if cb_sel == 0 { ptr::null() } else { &*cb };
        let expect_ok = cb_sel > 1
            && name.as_ref().is_some_and(|n| !n.is_empty())
            && guid.as_ref() == Some(&right)
            && fmu_type == 1
            && resource.is_none_or(|r| r.to_bytes().starts_with(b"file:/"));
        let ptr_of = |s: &Option<CString>| s.as_ref().map_or(ptr::null(), |s| s.as_ptr());
        let live_before = live_instances();
        // SAFETY: every pointer is NULL or valid for the call.
        let c = unsafe {
            fmi2Instantiate(
                ptr_of(&name),
                fmu_type,
                ptr_of(&guid),
                resource.map_or(ptr::null(), CStr::as_ptr),
                cb_ptr,
                visible,
                logging_on,
            )
        };
        let inst = Inst {
            c,
            log,
            _callbacks: cb,
            tainted: false,
        };
        *self
            .stats
            .calls
            .entry(("fmi2Instantiate", if c.is_null() { "NULL" } else { "instance" }))
            .or_default() += 1;
        if c.is_null() {
            self.stats.refused += 1;
            if expect_ok {
                return Err(format!(
                    "fmi2Instantiate refused good arguments: {}",
                    inst.log.last.borrow()
                ));
            }
            if with_logger && cb_sel > 1 && inst.log.errors.get() == 0 {
                return Err("fmi2Instantiate returned NULL without an error message".into());
            }
            if live_instances() != live_before {
                return Err("fmi2Instantiate returned NULL but registered an instance".into());
            }
            return Ok(());
        }
        self.stats.instantiated += 1;
        if !expect_ok {
            let c = inst.c;
            // SAFETY: a handle the FMU just returned.
            unsafe { fmi2FreeInstance(c) };
            return Err(format!(
                "fmi2Instantiate accepted bad arguments (name {name_sel}, type {fmu_type}, guid {guid_sel}, \
                 resource {res_sel}, callbacks {cb_sel})"
            ));
        }
        self.live.push(inst);
        Ok(())
    }

    fn free_instance(&mut self) -> Res {
        let (c, target) = self.comp();
        let before = live_instances();
        // SAFETY: any value is accepted.
        unsafe { fmi2FreeInstance(c) };
        *self.stats.calls.entry(("fmi2FreeInstance", "void")).or_default() += 1;
        let after = live_instances();
        match target {
            Some(i) => {
                if after + 1 != before {
                    return Err(format!("fmi2FreeInstance of a live instance left {after} of {before}"));
                }
                let inst = self.live.remove(i);
                self.freed.push(inst.c);
                self.freed.truncate(MAX_STATES);
            }
            None if after != before => {
                return Err(format!(
                    "fmi2FreeInstance of an unknown handle {c:p} changed the registry"
                ));
            }
            None => {}
        }
        Ok(())
    }

    fn simple(&mut self, f: &'static str, func: unsafe extern "C" fn(fmi2Component) -> fmi2Status) -> Res {
        let (c, target) = self.comp();
        // SAFETY: a plain handle.
        self.call(f, target, || unsafe { func(c) })?;
        Ok(())
    }

    /// Setup, enter and exit initialisation in one op, with a sensible stop
    /// time: gets the fuzzer to stepping quickly.
    fn initialize(&mut self) -> Res {
        let (c, target) = self.comp();
        let stop = match self.inp.u8() % 4 {
            0 => None,
            1 => Some(0.01),
            2 => Some(1.0),
            _ => Some(self.inp.real()),
        };
        let (defined, stop_time) = (c_int::from(stop.is_some()), stop.unwrap_or(0.0));
        // SAFETY: plain values.
        let s = self.call("fmi2SetupExperiment", target, || unsafe {
            fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, defined, stop_time)
        })?;
        if s == OK {
            // SAFETY: a plain handle.
            if self.call("fmi2EnterInitializationMode", target, || unsafe {
                fmi2EnterInitializationMode(c)
            })? == OK
            {
                // SAFETY: a plain handle.
                self.call("fmi2ExitInitializationMode", target, || unsafe {
                    fmi2ExitInitializationMode(c)
                })?;
            }
        }
        Ok(())
    }

    fn setup_experiment(&mut self) -> Res {
        let (c, target) = self.comp();
        let (tol_defined, tol, start, stop_defined, stop) = (
            self.inp.flag(),
            self.inp.real(),
            self.inp.real(),
            self.inp.flag(),
            self.inp.real(),
        );
        // SAFETY: plain values.
        self.call("fmi2SetupExperiment", target, || unsafe {
            fmi2SetupExperiment(c, tol_defined, tol, start, stop_defined, stop)
        })?;
        Ok(())
    }

    fn set_debug_logging(&mut self) -> Res {
        let (c, target) = self.comp();
        let on = self.inp.flag();
        let n = usize::from(self.inp.u8() % 5);
        let kind = ptr_kind(self.inp.u8());
        let names: Vec<Option<CString>> = (0..n)
            .map(|_| match self.inp.u8() % 14 {
                b @ 0..=9 => Some(CString::new(CATEGORIES[usize::from(b)]).unwrap()),
                10 => Some(CString::new("logEverything").unwrap()),
                11 => Some(CString::new("").unwrap()),
                12 => Some(CString::new("logStatusError%s%s%n").unwrap()),
                _ => None,
            })
            .collect();
        let mut arr = Arr::new(
            names
                .iter()
                .map(|s| s.as_ref().map_or(ptr::null(), |s| s.as_ptr()))
                .collect::<Vec<fmi2String>>(),
            kind,
        );
        let (p, len) = (arr.ptr().cast_const(), arr.len());
        // SAFETY: `p` is NULL, misaligned (rejected), or `len` valid entries.
        self.call("fmi2SetDebugLogging", target, || unsafe {
            fmi2SetDebugLogging(c, on, len, p)
        })?;
        Ok(())
    }

    // ---- getters and setters ---------------------------------------------------------

    fn vrs(&mut self) -> (Vec<u32>, PtrKind) {
        let n = usize::from(self.inp.u8() % 6);
        let kind = ptr_kind(self.inp.u8());
        ((0..n).map(|_| self.inp.vr()).collect(), kind)
    }

    fn get_real(&mut self) -> Res {
        let (c, target) = self.comp();
        let (vr, vk) = self.vrs();
        let mut vr = Arr::new(vr, vk);
        let mut out = Arr::new(vec![f64::NAN; vr.len()], ptr_kind(self.inp.u8()));
        let (pv, po, n) = (vr.ptr().cast_const(), out.ptr(), vr.len());
        // SAFETY: NULL, misaligned (rejected) or n valid elements.
        self.call("fmi2GetReal", target, || unsafe { fmi2GetReal(c, pv, n, po) })?;
        Ok(())
    }

    fn get_int(
        &mut self,
        f: &'static str,
        func: unsafe extern "C" fn(fmi2Component, *const u32, usize, *mut c_int) -> fmi2Status,
    ) -> Res {
        let (c, target) = self.comp();
        let (vr, vk) = self.vrs();
        let mut vr = Arr::new(vr, vk);
        let mut out = Arr::new(vec![-99; vr.len()], ptr_kind(self.inp.u8()));
        let (pv, po, n) = (vr.ptr().cast_const(), out.ptr(), vr.len());
        // SAFETY: NULL, misaligned (rejected) or n valid elements.
        let s = self.call(f, target, || unsafe { func(c, pv, n, po) })?;
        if s == OK
            && f == "fmi2GetBoolean"
            && out.kind == PtrKind::Valid
            && let Some(b) = out.typed.iter().find(|b| !matches!(**b, 0 | 1))
        {
            return Err(format!("fmi2GetBoolean wrote {b}, not fmi2True or fmi2False"));
        }
        Ok(())
    }

    fn get_string(&mut self) -> Res {
        let (c, target) = self.comp();
        let (vr, vk) = self.vrs();
        let mut vr = Arr::new(vr, vk);
        let mut out = Arr::new(vec![ptr::null::<c_char>(); vr.len()], ptr_kind(self.inp.u8()));
        let (pv, po, n) = (vr.ptr().cast_const(), out.ptr(), vr.len());
        // SAFETY: NULL, misaligned (rejected) or n valid elements.
        self.call("fmi2GetString", target, || unsafe { fmi2GetString(c, pv, n, po) })?;
        Ok(())
    }

    fn set_real(&mut self) -> Res {
        let (c, target) = self.comp();
        let (vr, vk) = self.vrs();
        let values: Vec<f64> = (0..vr.len()).map(|_| self.inp.real()).collect();
        let mut vr = Arr::new(vr, vk);
        let mut vals = Arr::new(values, ptr_kind(self.inp.u8()));
        let (pv, px, n) = (vr.ptr().cast_const(), vals.ptr().cast_const(), vr.len());
        // SAFETY: NULL, misaligned (rejected) or n valid elements.
        self.call("fmi2SetReal", target, || unsafe { fmi2SetReal(c, pv, n, px) })?;
        Ok(())
    }

    fn set_int(&mut self, boolean: bool) -> Res {
        let (c, target) = self.comp();
        let (vr, vk) = self.vrs();
        let values: Vec<c_int> = (0..vr.len())
            .map(|_| if boolean { self.inp.flag() } else { self.inp.integer() })
            .collect();
        let mut vr = Arr::new(vr, vk);
        let mut vals = Arr::new(values, ptr_kind(self.inp.u8()));
        let (pv, px, n) = (vr.ptr().cast_const(), vals.ptr().cast_const(), vr.len());
        if boolean {
            // SAFETY: NULL, misaligned (rejected) or n valid elements.
            self.call("fmi2SetBoolean", target, || unsafe { fmi2SetBoolean(c, pv, n, px) })?;
        } else {
            // SAFETY: as above.
            self.call("fmi2SetInteger", target, || unsafe { fmi2SetInteger(c, pv, n, px) })?;
        }
        Ok(())
    }

    fn set_string(&mut self) -> Res {
        let (c, target) = self.comp();
        let (vr, vk) = self.vrs();
        let strings: Vec<CString> = (0..vr.len())
            .map(|i| CString::new(format!("s{i}%s")).unwrap())
            .collect();
        let mut vr = Arr::new(vr, vk);
        let mut vals = Arr::new(
            strings.iter().map(|s| s.as_ptr()).collect::<Vec<fmi2String>>(),
            ptr_kind(self.inp.u8()),
        );
        let (pv, px, n) = (vr.ptr().cast_const(), vals.ptr().cast_const(), vr.len());
        // SAFETY: NULL, misaligned (rejected) or n valid elements.
        self.call("fmi2SetString", target, || unsafe { fmi2SetString(c, pv, n, px) })?;
        Ok(())
    }

    // ---- stepping ----------------------------------------------------------------------

    fn do_step(&mut self) -> Res {
        let (c, target) = self.comp();
        let cp_sel = self.inp.u8() % 4;
        let h = self.inp.real();
        let cp_raw = self.inp.real();
        let no_prior = self.inp.flag();
        // time and internal_step, to bound the work. GetReal is allowed in
        // every state that allows fmi2DoStep, so a refusal here means the
        // step would be refused as well.
        let vrs = [Var::time.vr(), Var::internal_step.vr()];
        let mut q = [f64::NAN; 2];
        let qp = q.as_mut_ptr();
        // SAFETY: two valid elements each.
        let qs = self.call("fmi2GetReal", target, || unsafe { fmi2GetReal(c, vrs.as_ptr(), 2, qp) })?;
        let [time, step] = q;
        if qs == OK && !time.is_finite() {
            return Err(format!("fmi2GetReal(time) = {time}"));
        }
        let cp = match (qs == OK, cp_sel) {
            (true, 0 | 1) => time,
            // Within the FMU's tolerance of 1e-12 relative.
            (true, 2) => time + time.abs() * 1e-13,
            _ => cp_raw,
        };
        // An upper bound of the internal steps: the model is never behind
        // its time (the FMU refuses such states), but a forged one can be
        // ahead of it.
        let estimate = if qs == OK { (cp + h - time) / step } else { 0.0 };
        let bad_args = !(cp.is_finite() && h.is_finite() && h > 0.0);
        let tainted = target.is_some_and(|i| self.live[i].tainted);
        let must_refuse = bad_args || (estimate > 2.0 * MAX_INTERNAL_STEPS_PER_DO_STEP as f64 && !tainted);
        // (NaN: an unknown amount of work.)
        let within_budget = estimate <= self.steps_left;
        if qs == OK && !must_refuse && !within_budget {
            self.stats.skipped_steps += 1;
            return Ok(());
        }
        // SAFETY: plain values.
        let s = self.call("fmi2DoStep", target, || unsafe { fmi2DoStep(c, cp, h, no_prior) })?;
        if must_refuse && s != ERROR {
            return Err(format!(
                "fmi2DoStep(currentCommunicationPoint = {cp:e}, communicationStepSize = {h:e}) of about \
                 {estimate:e} internal steps (internal_step = {step:e}) returned {s}: the FMU must refuse \
                 non-finite or non-positive steps and more than {MAX_INTERNAL_STEPS_PER_DO_STEP} internal steps"
            ));
        }
        if must_refuse && !bad_args {
            self.stats.cap_refusals += 1;
        }
        if s == OK || s == DISCARD {
            let work = estimate.max(0.0) + 1.0;
            self.steps_left -= work;
            self.stats.internal_steps += work;
        }
        if s == OK {
            self.check_outputs(c, target, cp + h)?;
        } else if s == DISCARD {
            self.check_discard(c, target, time)?;
        }
        Ok(())
    }

    fn check_outputs(&mut self, c: fmi2Component, target: Option<usize>, end: f64) -> Res {
        let vrs = real_outputs();
        let mut x = vec![f64::NAN; vrs.len()];
        let xp = x.as_mut_ptr();
        // SAFETY: valid arrays of equal length.
        let s = self.call("fmi2GetReal", target, || unsafe {
            fmi2GetReal(c, vrs.as_ptr(), vrs.len(), xp)
        })?;
        if s != OK {
            return Err(format!(
                "fmi2GetReal of the outputs after a successful step returned {s}"
            ));
        }
        if let Some((vr, v)) = vrs.iter().zip(&x).find(|(_, v)| !v.is_finite()) {
            return Err(format!("output vr {vr} = {v} after fmi2DoStep returned fmi2OK"));
        }
        let mut t = f64::NAN;
        // SAFETY: one element each.
        self.call("fmi2GetReal", target, || unsafe {
            fmi2GetReal(c, &Var::time.vr(), 1, &mut t)
        })?;
        if t.to_bits() != end.to_bits() {
            return Err(format!("time = {t:e} after a step to {end:e}"));
        }
        Ok(())
    }

    fn check_discard(&mut self, c: fmi2Component, target: Option<usize>, start: f64) -> Res {
        let mut terminated = -1;
        // SAFETY: one element.
        let s = self.call("fmi2GetBooleanStatus", target, || unsafe {
            fmi2GetBooleanStatus(c, fmi2StatusKind::fmi2Terminated as c_int, &mut terminated)
        })?;
        if s != OK || terminated != fmi2True {
            return Err(format!("after fmi2Discard: fmi2Terminated = {terminated} ({s})"));
        }
        let mut t = f64::NAN;
        // SAFETY: one element.
        self.call("fmi2GetRealStatus", target, || unsafe {
            fmi2GetRealStatus(c, fmi2StatusKind::fmi2LastSuccessfulTime as c_int, &mut t)
        })?;
        if t.to_bits() != start.to_bits() {
            return Err(format!(
                "after fmi2Discard the model is at {t:e}, not at the step start {start:e}"
            ));
        }
        Ok(())
    }

    fn status_functions(&mut self) -> Res {
        let (c, target) = self.comp();
        let kind = match self.inp.u8() % 8 {
            b @ 0..=3 => c_int::from(b),
            4 => -1,
            5 => 4,
            _ => self.inp.u32() as c_int,
        };
        let pk = ptr_kind(self.inp.u8());
        let mut real = Arr::new(vec![0.0f64], pk);
        let mut int = Arr::new(vec![0 as c_int], pk);
        let mut string = Arr::new(vec![ptr::null::<c_char>()], pk);
        let mut status = Arr::new(vec![fmi2Status::fmi2OK], pk);
        let (pr, pi, ps, pst) = (real.ptr(), int.ptr(), string.ptr(), status.ptr());
        match self.inp.u8() % 5 {
            // SAFETY: each pointer is NULL, misaligned (rejected or unused) or one valid element.
            0 => self.call("fmi2GetStatus", target, || unsafe { fmi2GetStatus(c, kind, pst) })?,
            // SAFETY: as above.
            1 => self.call("fmi2GetRealStatus", target, || unsafe {
                fmi2GetRealStatus(c, kind, pr)
            })?,
            // SAFETY: as above.
            2 => self.call("fmi2GetIntegerStatus", target, || unsafe {
                fmi2GetIntegerStatus(c, kind, pi)
            })?,
            // SAFETY: as above.
            3 => self.call("fmi2GetBooleanStatus", target, || unsafe {
                fmi2GetBooleanStatus(c, kind, pi)
            })?,
            // SAFETY: as above.
            _ => self.call("fmi2GetStringStatus", target, || unsafe {
                fmi2GetStringStatus(c, kind, ps)
            })?,
        };
        Ok(())
    }

    fn unsupported(&mut self) -> Res {
        let (c, target) = self.comp();
        let (vr, vk) = self.vrs();
        let n = vr.len();
        let mut vr = Arr::new(vr, vk);
        let mut real = Arr::new(vec![1.0f64; n], ptr_kind(self.inp.u8()));
        let mut order = Arr::new(vec![1 as c_int; n], ptr_kind(self.inp.u8()));
        let (pv, pr, po) = (vr.ptr().cast_const(), real.ptr(), order.ptr().cast_const());
        match self.inp.u8() % 3 {
            // SAFETY: the FMU reads none of the arrays; they are valid anyway.
            0 => self.call("fmi2GetDirectionalDerivative", target, || unsafe {
                fmi2GetDirectionalDerivative(c, pv, n, pv, n, pr.cast_const(), pr)
            })?,
            // SAFETY: as above.
            1 => self.call("fmi2SetRealInputDerivatives", target, || unsafe {
                fmi2SetRealInputDerivatives(c, pv, n, po, pr.cast_const())
            })?,
            // SAFETY: as above.
            _ => self.call("fmi2GetRealOutputDerivatives", target, || unsafe {
                fmi2GetRealOutputDerivatives(c, pv, n, po, pr)
            })?,
        };
        Ok(())
    }

    fn platform(&mut self) -> Res {
        let (platform, version) = (fmi2GetTypesPlatform(), fmi2GetVersion());
        *self.stats.calls.entry(("fmi2GetTypesPlatform", "string")).or_default() += 1;
        *self.stats.calls.entry(("fmi2GetVersion", "string")).or_default() += 1;
        // SAFETY: static C strings of the FMU.
        let (p, v) = unsafe { (CStr::from_ptr(platform), CStr::from_ptr(version)) };
        if p != c"default" || v != c"2.0" {
            return Err(format!("fmi2GetTypesPlatform = {p:?}, fmi2GetVersion = {v:?}"));
        }
        Ok(())
    }

    // ---- FMU states ------------------------------------------------------------------

    fn keep_state(&mut self, s: fmi2FMUstate, forged: bool) {
        if s.is_null() {
            return;
        }
        if forged {
            self.forged.insert(s.addr());
        } else {
            self.forged.remove(&s.addr());
        }
        if !self.states.contains(&s) {
            if self.states.len() >= MAX_STATES {
                self.states.remove(0);
            }
            self.states.push(s);
        }
    }

    /// A slot for the `fmi2FMUstate*` argument: (NULL pointer?, initial value).
    fn slot(&mut self) -> (bool, fmi2FMUstate) {
        match self.inp.u8() % 8 {
            0..=4 => (false, ptr::null_mut()),
            5 => (false, self.state()),
            6 => (false, handle(0xbeef_0000 + 16 * usize::from(self.inp.u8()))),
            _ => (true, ptr::null_mut()),
        }
    }

    fn get_fmu_state(&mut self) -> Res {
        let (c, target) = self.comp();
        let (null, mut slot) = self.slot();
        let fresh = !null && slot.is_null();
        let p: *mut fmi2FMUstate = if null { ptr::null_mut() } else { &mut slot };
        // SAFETY: NULL or one valid slot.
        let s = self.call("fmi2GetFMUstate", target, || unsafe { fmi2GetFMUstate(c, p) })?;
        if s == OK {
            let tainted = target.is_some_and(|i| self.live[i].tainted);
            self.keep_state(slot, tainted);
        } else if fresh && target.is_some() {
            return Err(format!(
                "fmi2GetFMUstate into a NULL slot of a live instance failed: {}",
                self.last_message(target)
            ));
        }
        Ok(())
    }

    fn set_fmu_state(&mut self) -> Res {
        let (c, target) = self.comp();
        let st = self.state();
        self.restore(c, target, st)?;
        Ok(())
    }

    fn restore(&mut self, c: fmi2Component, target: Option<usize>, st: fmi2FMUstate) -> Result<fmi2Status, String> {
        // SAFETY: the handle is only looked up.
        let s = self.call("fmi2SetFMUstate", target, || unsafe { fmi2SetFMUstate(c, st) })?;
        if s == OK
            && let Some(i) = target
        {
            let forged = self.forged.contains(&st.addr());
            self.live[i].tainted = forged;
            if forged {
                self.stats.forged_restores += 1;
            }
        }
        Ok(s)
    }

    fn free_fmu_state(&mut self) -> Res {
        let (c, target) = self.comp();
        let (null, mut slot) = self.slot();
        if !null && slot.is_null() && self.inp.u8().is_multiple_of(2) {
            slot = self.state();
        }
        let before = slot;
        let p: *mut fmi2FMUstate = if null { ptr::null_mut() } else { &mut slot };
        // SAFETY: NULL or one valid slot.
        let s = self.call("fmi2FreeFMUstate", target, || unsafe { fmi2FreeFMUstate(c, p) })?;
        if s == OK && !null {
            if !slot.is_null() {
                return Err("fmi2FreeFMUstate returned fmi2OK but did not set the handle to NULL".into());
            }
            if !before.is_null() {
                self.states.retain(|x| *x != before);
                self.freed_states.push(before);
                self.freed_states.truncate(MAX_STATES);
            }
        }
        Ok(())
    }

    fn serialized_size(&mut self) -> Res {
        let (c, target) = self.comp();
        let st = self.state();
        let mut size = Arr::new(vec![0usize], ptr_kind(self.inp.u8()));
        let p = size.ptr();
        // SAFETY: NULL, misaligned (rejected) or one valid element.
        self.call("fmi2SerializedFMUstateSize", target, || unsafe {
            fmi2SerializedFMUstateSize(c, st, p)
        })?;
        Ok(())
    }

    /// Size query, then serialisation into a buffer that is exact, larger,
    /// smaller, empty or NULL; exact bytes are kept for deserialisation.
    fn serialize(&mut self) -> Res {
        let (c, target) = self.comp();
        let st = self.state();
        let buf_sel = self.inp.u8() % 8;
        let mut size = 0usize;
        // SAFETY: one valid element.
        let s = self.call("fmi2SerializedFMUstateSize", target, || unsafe {
            fmi2SerializedFMUstateSize(c, st, &mut size)
        })?;
        let len = match (s == OK, buf_sel) {
            (true, 0..=3) => size,
            (true, 4) => size + 3,
            (true, 5) => size.saturating_sub(1),
            (_, 6) => 0,
            _ => 64,
        };
        let null = buf_sel == 7;
        let mut buf = vec![0u8; len];
        let p: *mut fmi2Byte = if null { ptr::null_mut() } else { buf.as_mut_ptr().cast() };
        // SAFETY: NULL or `len` writable bytes.
        let s2 = self.call("fmi2SerializeFMUstate", target, || unsafe {
            fmi2SerializeFMUstate(c, st, p, len)
        })?;
        if s == OK && s2 == OK && !null && len >= size {
            buf.truncate(size);
            let mut again = vec![0u8; size];
            let pa = again.as_mut_ptr().cast();
            // SAFETY: `size` writable bytes.
            let s3 = self.call("fmi2SerializeFMUstate", target, || unsafe {
                fmi2SerializeFMUstate(c, st, pa, size)
            })?;
            if s3 != OK || again != buf {
                return Err("serialising the same FMU state twice gave different bytes".into());
            }
            if self.bytes.len() >= MAX_BYTES {
                self.bytes.remove(0);
            }
            let forged = self.forged.contains(&st.addr());
            self.bytes.push((buf, forged));
        } else if s == OK && s2 == OK && (null || len < size) {
            return Err(format!(
                "fmi2SerializeFMUstate into {len} bytes (NULL: {null}) of a {size}-byte state returned fmi2OK"
            ));
        }
        Ok(())
    }

    /// Deserialises own bytes, mutated own bytes, a mutated and re-framed
    /// payload, or raw input bytes (framed or not).
    fn deserialize(&mut self) -> Res {
        let (c, target) = self.comp();
        let mut source = self.inp.u8() % 5;
        if self.bytes.is_empty() && source <= 2 {
            source = 3;
        }
        let pick = usize::from(self.inp.u8());
        let own_forged = !self.bytes.is_empty() && self.bytes[pick % self.bytes.len()].1;
        let (bytes, expect): (Vec<u8>, Option<fmi2Status>) = match source {
            0 => (self.bytes[pick % self.bytes.len()].0.clone(), Some(OK)),
            1 => {
                let mut b = self.bytes[pick % self.bytes.len()].0.clone();
                let at = usize::from(self.inp.u16()) % b.len();
                match self.inp.u8() % 3 {
                    0 => b[at] ^= 1 << (self.inp.u8() % 8),
                    1 => b.truncate(at),
                    _ => b.push(self.inp.u8()),
                }
                (b, Some(ERROR))
            }
            2 => {
                let own = &self.bytes[pick % self.bytes.len()].0;
                let mut payload = own[FRAME_HEADER..own.len() - FRAME_DIGEST].to_vec();
                for _ in 0..=self.inp.u8() % 4 {
                    let at = usize::from(self.inp.u16()) % payload.len().max(1);
                    match self.inp.u8() % 4 {
                        0 if !payload.is_empty() => payload[at] ^= 1 << (self.inp.u8() % 8),
                        1 if !payload.is_empty() => payload[at] = self.inp.u8(),
                        2 => payload.insert(at.min(payload.len()), self.inp.u8()),
                        _ if !payload.is_empty() => {
                            payload.remove(at);
                        }
                        _ => {}
                    }
                }
                (frame(&payload), None)
            }
            3 => {
                let n = usize::from(self.inp.u8()) * 2;
                (self.inp.bytes(n), None)
            }
            _ => {
                let n = usize::from(self.inp.u8()) * 2;
                (frame(&self.inp.bytes(n)), None)
            }
        };
        let (null, mut slot) = self.slot();
        let fresh = !null && slot.is_null();
        let buf_null = self.inp.u8() % 16 == 15 && !bytes.is_empty();
        let p: *mut fmi2FMUstate = if null { ptr::null_mut() } else { &mut slot };
        let (bp, n) = (
            if buf_null {
                ptr::null()
            } else {
                bytes.as_ptr().cast::<fmi2Byte>()
            },
            bytes.len(),
        );
        // SAFETY: NULL or `n` valid bytes; NULL or one valid slot.
        let s = self.call("fmi2DeSerializeFMUstate", target, || unsafe {
            fmi2DeSerializeFMUstate(c, bp, n, p)
        })?;
        if target.is_some()
            && fresh
            && !buf_null
            && let Some(e) = expect
            && s != e
        {
            return Err(format!(
                "fmi2DeSerializeFMUstate of {} bytes (source {source}) returned {s}, expected {e}: {}",
                bytes.len(),
                self.last_message(target)
            ));
        }
        if s == OK {
            let forged = source != 0 || own_forged;
            self.keep_state(slot, forged);
            if source == 0 {
                // Own bytes back through the FMU: the same bytes.
                let mut size = 0usize;
                // SAFETY: one valid element.
                self.call("fmi2SerializedFMUstateSize", target, || unsafe {
                    fmi2SerializedFMUstateSize(c, slot, &mut size)
                })?;
                let mut again = vec![0u8; size];
                let pa = again.as_mut_ptr().cast();
                // SAFETY: `size` writable bytes.
                let s2 = self.call("fmi2SerializeFMUstate", target, || unsafe {
                    fmi2SerializeFMUstate(c, slot, pa, size)
                })?;
                if s2 != OK || again != bytes {
                    return Err("deserialised own bytes do not serialise to the same bytes".into());
                }
            } else if self.inp.u8().is_multiple_of(2) {
                // Restore the forged state right away, so that the fuzzer
                // reaches stepping from it.
                self.restore(c, target, slot)?;
            }
        }
        Ok(())
    }
}
