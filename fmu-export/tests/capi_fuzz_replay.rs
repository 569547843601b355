//! Replays the committed corpus of the `capi` fuzz target
//! (`fuzz/corpus/capi/`) through the fuzz driver, on stable Rust, as CI's
//! regression test for the C API: every input must keep every promise the
//! driver checks (`tests/fuzz_driver/mod.rs`), and the corpus as a whole must
//! still reach every one of the 34 functions and the interesting outcomes
//! (successful, discarded and refused steps, forged states restored, refused
//! instantiations), so that a corpus that lost its coverage fails too.
//!
//! The counts it prints are the corpus figures of docs/reliability.md.

#![allow(unsafe_code)]

mod common;
mod fuzz_driver;

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use fmu_export::fmi2::sys::fmi2Status;
use fuzz_driver::{FRAME_DIGEST, FRAME_HEADER, Stats, frame};

/// The driver checks the registry of instances before and after each input:
/// the tests of this file must not run concurrently.
static SERIAL: Mutex<()> = Mutex::new(());

/// Every function of FMI 2.0 Co-Simulation.
const FUNCTIONS: [&str; 34] = fmu_export::fmi2::sys::CO_SIMULATION_FUNCTIONS;

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/capi")
}

fn corpus() -> Vec<(String, Vec<u8>)> {
    let dir = corpus_dir();
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let path = e.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&path).unwrap())
        })
        .collect();
    files.sort();
    files
}

#[test]
fn every_corpus_input_keeps_the_promises_of_the_c_api() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let files = corpus();
    // The committed corpus has about 400 minimised inputs; far fewer means
    // it was lost or truncated.
    assert!(
        files.len() >= 200,
        "{} holds only {} inputs",
        corpus_dir().display(),
        files.len()
    );
    let mut total = Stats::default();
    let mut failures = Vec::new();
    for (name, bytes) in &files {
        match fuzz_driver::run(bytes) {
            Ok(s) => total.merge(&s),
            Err(e) => failures.push(format!("{name}: {e}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} corpus inputs violate the FMU's promises:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );

    let bytes: usize = files.iter().map(|(_, b)| b.len()).sum();
    let calls: u64 = total.calls.values().sum();
    eprintln!(
        "corpus: {} inputs, {bytes} bytes, {} ops, {calls} calls, {:.0} internal steps (estimated), \
         {} steps skipped for the budget, {} steps over the cap refused, {} instances, {} refused \
         instantiations, {} forged states restored",
        files.len(),
        total.ops,
        total.internal_steps,
        total.skipped_steps,
        total.cap_refusals,
        total.instantiated,
        total.refused,
        total.forged_restores
    );
    for ((f, s), n) in &total.calls {
        eprintln!("  {f:<30} {s:<12} {n}");
    }

    // What the corpus must keep reaching.
    let missing: Vec<&str> = FUNCTIONS
        .iter()
        .copied()
        .filter(|f| !total.calls.keys().any(|(g, _)| g == f))
        .collect();
    assert!(missing.is_empty(), "the corpus never calls {missing:?}");
    // Floors at about half of what the committed corpus reaches (the counts
    // above), so that a corpus that lost its coverage fails.
    use fmi2Status::*;
    for (f, s, at_least) in [
        ("fmi2DoStep", fmi2OK, 30),
        ("fmi2DoStep", fmi2Discard, 1),
        ("fmi2DoStep", fmi2Error, 40),
        ("fmi2ExitInitializationMode", fmi2OK, 60),
        ("fmi2ExitInitializationMode", fmi2Error, 40),
        ("fmi2GetFMUstate", fmi2OK, 150),
        ("fmi2SetFMUstate", fmi2OK, 10),
        ("fmi2DeSerializeFMUstate", fmi2OK, 10),
        ("fmi2DeSerializeFMUstate", fmi2Error, 40),
        ("fmi2SerializeFMUstate", fmi2OK, 60),
        ("fmi2SetReal", fmi2OK, 15),
        ("fmi2SetReal", fmi2Error, 20),
        ("fmi2Reset", fmi2OK, 10),
        ("fmi2Terminate", fmi2OK, 2),
    ] {
        let n = total.count(f, s);
        assert!(
            n >= at_least,
            "{f} returned {s} {n} times over the corpus, expected at least {at_least}"
        );
    }
    assert!(total.refused >= 200, "{} refused instantiations", total.refused);
    assert!(
        total.forged_restores >= 8,
        "{} forged states restored",
        total.forged_restores
    );
    assert!(total.cap_refusals >= 1, "no step over the cap was tried");
}

#[test]
fn the_drivers_state_frame_is_the_fmus() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let f = common::Fmu::new("frame");
    f.init(0.0, None);
    assert_eq!(f.do_step(0.0, 1e-3), fmi2Status::fmi2OK);
    let s = f.get_state();
    let bytes = f.serialize(s);
    let payload = &bytes[FRAME_HEADER..bytes.len() - FRAME_DIGEST];
    // Forging works only if the driver frames payloads exactly as the FMU
    // does; a change of the FMU's format must show here, not as a silently
    // weaker fuzz target.
    assert_eq!(frame(payload), bytes);
    drop(f);
}
