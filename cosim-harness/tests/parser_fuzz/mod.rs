//! The parser fuzz drivers (issue 9), shared by the cargo-fuzz targets in
//! `fuzz/fuzz_targets/{scenario_toml,measurement_csv,fmu_zip,model_description}.rs`
//! and the corpus replay test `tests/parser_fuzz_replay.rs`, so CI replays
//! the corpora with exactly the checks the fuzzer ran.
//!
//! Each driver feeds one input to a parser the harness exposes to files from
//! outside and returns `Err` for a broken promise. A panic is a finding too
//! (libFuzzer aborts on it; the replay test fails). The promises:
//!
//! - scenario TOML: `ScenarioFile::from_toml_str` gives `Ok` or a
//!   `ScenarioParse` / setting error; an accepted file serialises, reads
//!   back to the same value, and has a grid of at most `MAX_STEPS` steps
//!   ending at its stop time;
//! - measurement CSV: `ekf::parse_measurements` gives `Ok` or
//!   `EkfError::Csv` with a line number inside the text; accepted rows
//!   have finite, strictly increasing times and one value per channel;
//! - foreign FMU (zip): `Fmu::load` of the bytes as a file gives `Ok` or an
//!   error, and removes its unpacked folder again;
//! - foreign `modelDescription.xml`: the tolerant reader
//!   (`fmu::description::read`), the sanitiser and the `fmi` crate's
//!   parser of the sanitised text (the three steps of `Fmu::load`) give
//!   `Ok` or an error.

#![allow(dead_code)]

use std::path::Path;

use cosim_harness::scenario::MAX_STEPS;
use cosim_harness::{HarnessError, ScenarioFile};

/// The channels of the default sensors (nodes 2 and 8).
pub const CHANNELS: [&str; 4] = ["y2", "x2", "y8", "x8"];

/// Inputs longer than this are not read (libFuzzer's `-max_len` of the
/// recorded runs; the replay must see what the fuzzer saw).
pub const MAX_LEN: usize = 16384;

fn text(data: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(&data[..data.len().min(MAX_LEN)])
}

/// What one input did, for the replay test's floors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Accepted.
    Accepted,
    /// Refused with an error.
    Refused,
}

/// The scenario TOML driver.
pub fn scenario(data: &[u8]) -> Result<Verdict, String> {
    let text = text(data);
    let origin = Path::new("fuzz.toml");
    let file = match ScenarioFile::from_toml_str(&text, origin) {
        Ok(f) => f,
        Err(HarnessError::ScenarioParse { path, reason }) => {
            if path != origin || reason.is_empty() {
                return Err(format!("parse error without origin or reason: {path:?} {reason:?}"));
            }
            return Ok(Verdict::Refused);
        }
        Err(e) => {
            if e.to_string().is_empty() {
                return Err("an error with no message".into());
            }
            return Ok(Verdict::Refused);
        }
    };
    let again = file.to_toml_string();
    let back = ScenarioFile::from_toml_str(&again, origin)
        .map_err(|e| format!("an accepted scenario does not read back: {e}\n{again}"))?;
    if back != file {
        return Err(format!("the round trip changed the scenario:\n{again}"));
    }
    let e = &file.experiment;
    let grid = file.grid();
    if !(grid.steps >= 1 && (grid.steps as f64) <= MAX_STEPS) {
        return Err(format!("grid of {} steps accepted", grid.steps));
    }
    // Every communication step is a positive step forward (the master
    // calls doStep(t_k, t_{k+1} − t_k)): checked at both ends and in the
    // middle of the grid.
    let n = grid.steps;
    for k in [0, 1, n / 2, n.saturating_sub(2), n - 1] {
        let (a, b) = (grid.time(k), grid.time(k + 1));
        if !(a.is_finite() && b.is_finite() && b > a) {
            return Err(format!(
                "step {k} of {n} goes from {a} to {b} (start {}, stop {}, step {})",
                e.start_time, e.stop_time, e.step
            ));
        }
    }
    Ok(Verdict::Accepted)
}

/// The measurement CSV driver.
pub fn measurements(data: &[u8]) -> Result<Verdict, String> {
    let text = text(data);
    let channels: Vec<String> = CHANNELS.iter().map(|c| (*c).to_owned()).collect();
    match ekf::parse_measurements(&text, &channels) {
        Ok(records) => {
            let lines = text.lines().count().max(1);
            let mut prev = f64::NEG_INFINITY;
            for r in &records {
                if r.values.len() != channels.len() {
                    return Err(format!("line {}: {} values", r.line, r.values.len()));
                }
                if !(r.time.is_finite() && r.time > prev) {
                    return Err(format!("line {}: time {} after {prev}", r.line, r.time));
                }
                if r.values.iter().any(|v| !v.is_finite()) {
                    return Err(format!("line {}: a non-finite value accepted", r.line));
                }
                if r.line == 0 || r.line > lines {
                    return Err(format!("line number {} outside 1..={lines}", r.line));
                }
                prev = r.time;
            }
            Ok(Verdict::Accepted)
        }
        Err(ekf::EkfError::Csv { line, reason }) => {
            let lines = text.lines().count().max(1);
            if line == 0 || line > lines || reason.is_empty() {
                return Err(format!("CSV error at line {line} of {lines}: {reason:?}"));
            }
            Ok(Verdict::Refused)
        }
        Err(other) => Err(format!("not a CSV error: {other}")),
    }
}

/// A temporary directory of this process alone, made the process's
/// `TMPDIR` at the first call, so that the count of unpacked folders
/// cannot see those of other processes (a concurrent `rotorsim` made the
/// first recorded run report a false leak).
fn private_tmpdir() -> &'static Path {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("rotorsim-parser-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a private temporary directory");
        // SAFETY: set once, before any folder is unpacked; the fuzzer runs
        // one thread, and in the replay test the other tests of the binary
        // read no environment variable from C code meanwhile (Rust's own
        // reads take std's environment lock).
        unsafe { std::env::set_var("TMPDIR", &dir) };
        dir
    })
}

/// The foreign-FMU (zip) driver: the bytes as an `.fmu` file.
pub fn fmu_zip(data: &[u8]) -> Result<Verdict, String> {
    let data = &data[..data.len().min(MAX_LEN)];
    private_tmpdir();
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let path = dir.path().join("Foreign.fmu");
    std::fs::write(&path, data).map_err(|e| e.to_string())?;
    let before = unpacked_folders();
    let verdict = match cosim_harness::Fmu::load(&path) {
        Ok(fmu) => {
            let d = fmu.description();
            if d.model.co_simulation.model_identifier.is_empty() {
                return Err("an FMU without modelIdentifier accepted".into());
            }
            drop(fmu);
            Verdict::Accepted
        }
        Err(e) => {
            if e.to_string().is_empty() {
                return Err("an error with no message".into());
            }
            Verdict::Refused
        }
    };
    let after = unpacked_folders();
    if after > before {
        return Err(format!("{} unpacked folders left behind", after - before));
    }
    Ok(verdict)
}

/// The `rotorsim-fmu-*` folders in the temporary directory.
fn unpacked_folders() -> usize {
    std::fs::read_dir(std::env::temp_dir())
        .map(|d| {
            d.filter_map(Result::ok)
                .filter(|e| e.file_name().to_string_lossy().starts_with("rotorsim-fmu-"))
                .count()
        })
        .unwrap_or(0)
}

/// The `modelDescription.xml` driver.
pub fn model_description(data: &[u8]) -> Result<Verdict, String> {
    let xml = text(data);
    let described = cosim_harness::fmu::description::read(&xml);
    let clean = cosim_harness::fmu::description::sanitise(&xml);
    match (&described, &clean) {
        (Ok(d), Ok(clean)) => {
            use std::str::FromStr as _;
            if d.model.co_simulation.model_identifier.is_empty() {
                return Err("a description without modelIdentifier accepted".into());
            }
            // `Fmu::load` hands the sanitised text to the fmi crate.
            match fmi::fmi2::schema::Fmi2ModelDescription::from_str(clean) {
                Ok(_) => Ok(Verdict::Accepted),
                Err(_) => Ok(Verdict::Refused),
            }
        }
        (Err(r), _) | (_, Err(r)) if r.is_empty() => Err("an error with no message".into()),
        _ => Ok(Verdict::Refused),
    }
}
