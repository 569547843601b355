//! How runs end, through the `rotorsim` binary: an FMU that discards a step
//! (the rotor with a diverging held contact force), an FMU that returns
//! fmi2Error (a pythonfmu FMU that raises), and Ctrl-C. Each ends the run
//! cleanly: a non-zero exit code, a report naming the instance, the time and
//! the FMU's message, and every step done so far written and flushed.

mod common;

use std::path::Path;
use std::process::Command;

use common::{Csv, python};

fn rotorsim(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
        .args(args)
        .current_dir(dir)
        .env("ROTORSIM_PYTHON", python())
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_discarded_step_ends_the_run_with_the_data_kept() {
    let tmp = tempfile::tempdir().unwrap();
    // A held contact force with a 1 ms internal step and a 1000 times
    // stiffer stator overflows soon after the first contact: the FMU
    // returns fmi2Discard (fmu-export's own test of this behaviour).
    let text = "[experiment]\nstop_time = 5.0\n[[fmu]]\nname = \"rotor\"\nfile = \"builtin:RotorContact\"\n\
                parameters = { internal_step = 1e-3, k_s = 1e3 }\n";
    std::fs::write(tmp.path().join("discard.toml"), text).unwrap();
    let (code, stdout, stderr) = rotorsim(tmp.path(), &["run", "discard.toml", "--out", "out", "--quiet"]);
    assert_eq!(code, 3, "stdout: {stdout}\nstderr: {stderr}");
    let out = tmp.path().join("out");
    let s = summary(&out);
    assert_eq!(s["outcome"], "failed");
    assert_eq!(s["instance"], "rotor");
    assert_eq!(s["function"], "fmi2DoStep");
    assert_eq!(s["status"], "fmi2Discard");
    let message = s["message"].as_str().unwrap();
    assert!(message.contains("is not finite"), "{message}");
    let t_fail = s["time_s"].as_f64().unwrap();
    assert!(t_fail > 0.4 && t_fail < 5.0, "{t_fail}");
    assert!(
        stdout.contains("FAILED: instance `rotor`: fmi2DoStep at t = "),
        "{stdout}"
    );
    // Every step before the failed one is in the CSV, the last at t_fail.
    let csv = Csv::read(&out.join("results.csv")).unwrap();
    let done = s["steps_done"].as_u64().unwrap();
    assert_eq!(csv.rows.len() as u64, done + 1);
    let t = csv.column("time").unwrap();
    assert_eq!(*t.last().unwrap(), t_fail);
    assert!((t_fail - done as f64 * 1e-3).abs() < 1e-12);
    assert!(csv.column("rotor.d5").unwrap().iter().all(|v| v.is_finite()));
    assert_eq!(
        s["whirl"],
        serde_json::Value::Null,
        "no verdict on a run that did not reach the last second"
    );
    assert!(out.join("d5.png").exists(), "plots of the steps done");
}

#[test]
fn a_pythonfmu_fatal_error_or_discard_ends_the_run_and_quotes_the_fmu() {
    let tmp = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/Failing.py");
    let o = Command::new(python())
        .args(["-m", "pythonfmu", "build", "-f"])
        .arg(&script)
        .arg("-d")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // pythonfmu 0.7.0 turns an exception in do_step into fmi2Fatal and a
    // `False` into fmi2Discard, and logs only with loggingOn (and then with
    // a NULL category, which the harness's logger must survive).
    for (mode, status, needle) in [
        ("raise", "fmi2Fatal", "RuntimeError('deliberate failure at t = 0.25')"),
        ("false", "fmi2Discard", "deliberate refusal at t = 0.25"),
    ] {
        let text = format!(
            "[experiment]\nstop_time = 1.0\nstep = 0.01\n\
             [[fmu]]\nname = \"rotor\"\nfile = \"builtin:RotorContact\"\n\
             [[fmu]]\nname = \"bad\"\nfile = \"Failing.fmu\"\nlogging = true\n\
             parameters = {{ fail_at = 0.25, mode = \"{mode}\" }}\n"
        );
        std::fs::write(tmp.path().join("error.toml"), text).unwrap();
        let (code, stdout, stderr) = rotorsim(tmp.path(), &["run", "error.toml", "--out", mode, "--quiet"]);
        assert_eq!(code, 3, "{mode}: stdout: {stdout}\nstderr: {stderr}");
        let out = tmp.path().join(mode);
        let s = summary(&out);
        assert_eq!(s["outcome"], "failed");
        assert_eq!(s["instance"], "bad");
        assert_eq!(s["function"], "fmi2DoStep");
        assert_eq!(s["status"], status);
        assert_eq!(s["time_s"].as_f64().unwrap(), 0.25);
        let message = s["message"].as_str().unwrap();
        assert!(message.contains(needle), "{mode}: {message}");
        let csv = Csv::read(&out.join("results.csv")).unwrap();
        assert_eq!(csv.rows.len(), 26, "t = 0, 0.01, …, 0.25");
        assert_eq!(csv.column("bad.t_out").unwrap()[25], 0.25);
        assert_eq!(csv.column("time").unwrap()[25], 0.25);
    }
}

#[test]
fn ctrl_c_leaves_a_flushed_csv_and_an_interrupted_summary() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(tmp.path().join("out")).unwrap();
    std::fs::write(tmp.path().join("out/summary.json"), "{\"earlier\": true}").unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
        .args(["run", "paper-backward", "--out", "out", "--quiet", "--no-plots"])
        .current_dir(tmp.path())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run is streaming rows, then send SIGINT.
    let partial = tmp.path().join("out/.results.partial.csv");
    let started = std::time::Instant::now();
    while std::fs::metadata(&partial).map(|m| m.len()).unwrap_or(0) < 200_000 {
        assert!(started.elapsed().as_secs() < 120, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(
        std::fs::read_to_string(tmp.path().join("out/summary.json")).unwrap(),
        "{\"earlier\": true}",
        "the earlier summary stays until the run ends"
    );
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", String::from_utf8_lossy(&o.stdout));
    let out = tmp.path().join("out");
    let s = summary(&out);
    assert_eq!(s["outcome"], "interrupted");
    let done = s["steps_done"].as_u64().unwrap();
    assert!(done > 0 && done < 5000, "{done}");
    let csv = Csv::read(&out.join("results.csv")).unwrap();
    assert_eq!(csv.rows.len() as u64, done + 1);
    assert_eq!(
        *csv.column("time").unwrap().last().unwrap(),
        s["time_s"].as_f64().unwrap()
    );
    assert!(!partial.exists());
}

/// Without `--quiet` and with stderr not a terminal (here a pipe, as with a
/// log file or nohup), the progress is a line every tenth of the run; with
/// `--quiet`, nothing.
#[test]
fn progress_lines_when_stderr_is_not_a_terminal() {
    let tmp = tempfile::tempdir().unwrap();
    let text = "[experiment]\nstop_time = 0.1\n[[fmu]]\nname = \"rotor\"\nfile = \"builtin:RotorContact\"\n";
    std::fs::write(tmp.path().join("short.toml"), text).unwrap();
    let (code, stdout, stderr) = rotorsim(tmp.path(), &["run", "short.toml", "--out", "out", "--no-plots"]);
    assert_eq!(code, 0, "stdout: {stdout}\nstderr: {stderr}");
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("rotorsim: short.toml: "))
        .collect();
    assert_eq!(lines.len(), 10, "{stderr}");
    assert!(lines[0].contains(" 10/100 steps (10 %) in "), "{}", lines[0]);
    assert!(lines[9].contains(" 100/100 steps (100 %) in "), "{}", lines[9]);
    let (code, _, stderr) = rotorsim(
        tmp.path(),
        &["run", "short.toml", "--out", "out", "--no-plots", "--quiet"],
    );
    assert_eq!(code, 0);
    assert!(!stderr.contains("steps ("), "{stderr}");
}
