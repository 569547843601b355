//! Interrupted runs (issue 9), through the `rotorsim` binary. A run is
//! signalled once it streams rows; the output folder holds a complete
//! earlier result beforehand.
//!
//! - SIGTERM (handled like Ctrl-C, whose test is in `cli_run_outcomes.rs`):
//!   exit code 130; `results.csv` replaced, by rename, with a valid CSV of
//!   exactly the steps done (every row complete, times on the grid);
//!   `summary.json` says "interrupted" with the step count; no temporary
//!   file is left.
//! - SIGKILL (cannot be handled): the earlier `results.csv` and
//!   `summary.json` are byte for byte intact, and the rows written so far
//!   are in the clearly named `.results.partial.csv`, whose complete lines
//!   are valid rows in grid order.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SCENARIO: &str = r#"
[experiment]
stop_time = 60.0
step = 1e-3

[[fmu]]
name = "rotor"
file = "builtin:RotorContact"
parameters = { mu = 0.2, k_s = 1.0 }

[[estimator]]
name = "stabilised"
kind = "stabilised"
rotor = "rotor"
noise_std = 1e-6
seed = 1

[analysis]
plots = false
"#;

const EARLIER_CSV: &str = "time,x\n0.0,1.0\n0.001,2.0\n";
const EARLIER_SUMMARY: &str = "{\"earlier\": true}\n";

fn start(dir: &Path) -> Child {
    std::fs::write(dir.join("long.toml"), SCENARIO).unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("results.csv"), EARLIER_CSV).unwrap();
    std::fs::write(out.join("summary.json"), EARLIER_SUMMARY).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
        .args(["run", "long.toml", "--out", "out", "--quiet"])
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run has streamed at least two 64 kB buffers.
    let partial = out.join(".results.partial.csv");
    let started = Instant::now();
    while std::fs::metadata(&partial).map(|m| m.len()).unwrap_or(0) < 140_000 {
        assert!(started.elapsed() < Duration::from_secs(120), "the run did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(std::fs::read_to_string(out.join("results.csv")).unwrap(), EARLIER_CSV);
    child
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

/// Checks rows `lines` (after the header) as the grid t_k = k · 1 ms from
/// k = 0, each with `fields` numbers; returns the count.
fn check_rows<'a>(lines: impl Iterator<Item = &'a str>, fields: usize) -> usize {
    let mut n = 0;
    for (k, line) in lines.enumerate() {
        let values: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(values.len(), fields, "row {k}: {line}");
        let t = if k == 0 { 0.0 } else { k as f64 * 1e-3 };
        assert_eq!(values[0], t, "row {k}");
        n += 1;
    }
    n
}

#[test]
fn sigterm_commits_a_valid_csv_of_the_steps_done_and_an_interrupted_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let child = start(tmp.path());
    signal(&child, "-TERM");
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(130),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("INTERRUPTED at t = "), "{stdout}");
    let out = tmp.path().join("out");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["outcome"], "interrupted");
    let done = s["steps_done"].as_u64().unwrap();
    assert!(done > 300 && done < 60_000, "{done}");
    let text = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert!(text.ends_with('\n'));
    let mut lines = text.lines();
    let fields = lines.next().unwrap().split(',').count();
    assert_eq!(check_rows(lines, fields) as u64, done + 1);
    assert_eq!(s["time_s"].as_f64().unwrap(), done as f64 * 1e-3);
    assert!(s["files"].as_array().unwrap().iter().any(|f| f == "results.csv"));
    let left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

#[test]
fn sigkill_leaves_the_earlier_result_intact_and_the_rows_in_the_partial_file() {
    let tmp = tempfile::tempdir().unwrap();
    let mut child = start(tmp.path());
    signal(&child, "-KILL");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), None, "killed by a signal");
    let out = tmp.path().join("out");
    assert_eq!(std::fs::read_to_string(out.join("results.csv")).unwrap(), EARLIER_CSV);
    assert_eq!(
        std::fs::read_to_string(out.join("summary.json")).unwrap(),
        EARLIER_SUMMARY
    );
    let text = std::fs::read_to_string(out.join(".results.partial.csv")).unwrap();
    // Written in 64 kB buffers: the last line may be cut; every complete
    // line before it is a full row.
    let complete = &text[..=text.rfind('\n').unwrap()];
    let mut lines = complete.lines();
    let fields = lines.next().unwrap().split(',').count();
    let rows = check_rows(lines, fields);
    assert!(rows > 300, "{rows} rows");
}
