//! Determinism across processes and thread counts (issue 9): the same
//! scenario file and seed give bit-identical `results.csv` from separate
//! `rotorsim` processes, with the rayon pool (which faer's global
//! parallelism uses) at 1 thread, at 2 threads and at its default. The
//! scenario records both estimators and the noisy measurements they
//! received, over 1.5 s of the forward whirl (first contact at 0.664 s).
//! In-process determinism and the seed's effect are tested in
//! `harness_estimators.rs`. A pipelined run (the FMU stepped on a second
//! thread ahead of the estimators, the default) and a `--serial` one give
//! the same bits too, on a completed run and on one that an FMU ends.

use std::path::Path;
use std::process::Command;

const SCENARIO: &str = r#"
[experiment]
stop_time = 1.5
step = 1e-3

[[fmu]]
name = "rotor"
file = "builtin:RotorContact"
parameters = { mu = 0.2, k_s = 1.0 }

[[estimator]]
name = "paper"
kind = "paper"
rotor = "rotor"
noise_std = 1e-6
seed = 11

[[estimator]]
name = "stabilised"
kind = "stabilised"
rotor = "rotor"
noise_std = 1e-6
seed = 12

[record]
measurements = true

[analysis]
plots = false
"#;

fn run(dir: &Path, out: &str, threads: Option<&str>) -> Vec<u8> {
    run_with(dir, "det.toml", out, threads, &[])
}

fn run_with(dir: &Path, scenario: &str, out: &str, threads: Option<&str>, extra: &[&str]) -> Vec<u8> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rotorsim"));
    cmd.args(["run", scenario, "--out", out, "--quiet"])
        .args(extra)
        .current_dir(dir);
    cmd.env_remove("RAYON_NUM_THREADS");
    if let Some(n) = threads {
        cmd.env("RAYON_NUM_THREADS", n);
    }
    let o = cmd.output().unwrap();
    assert!(
        o.status.success() || (scenario == "discard.toml" && o.status.code() == Some(3)),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read(dir.join(out).join("results.csv")).unwrap()
}

#[test]
fn same_scenario_and_seed_give_identical_csvs_across_processes_and_threads() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("det.toml"), SCENARIO).unwrap();
    let one = run(tmp.path(), "one", Some("1"));
    let two = run(tmp.path(), "two", Some("2"));
    let default = run(tmp.path(), "default", None);
    let text = String::from_utf8(one.clone()).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert_eq!(text.lines().count(), 1 + 1501, "header and t = 0 .. 1.5 s");
    for col in ["paper.Fc_y", "stabilised.Fc_y", "stabilised.z.rotor.y2", "rotor.Fc_y"] {
        assert!(header.contains(&col), "{col} not in {header:?}");
    }
    // The run reaches contact, so the estimators' contact branches ran.
    let fc = header.iter().position(|c| *c == "rotor.Fc_y").unwrap();
    let contact_rows = text
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(fc).unwrap().parse::<f64>().unwrap() != 0.0)
        .count();
    assert!(contact_rows > 100, "{contact_rows} rows in contact");
    assert!(one == two, "RAYON_NUM_THREADS=1 and =2 differ");
    assert!(one == default, "RAYON_NUM_THREADS=1 and the default differ");
}

/// summary.json without what differs between any two runs (wall time,
/// memory).
fn summary_without_timing(dir: &Path) -> serde_json::Value {
    let mut s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let m = s.as_object_mut().unwrap();
    for key in ["wall_time_s", "memory"] {
        assert!(m.remove(key).is_some(), "summary.json has {key}");
    }
    s
}

#[test]
fn pipelined_and_serial_runs_give_identical_results() {
    let tmp = tempfile::tempdir().unwrap();
    // The determinism scenario with the `paper` filter also in modal
    // coordinates (the back end of the scenario bench), and a run that the
    // FMU ends with fmi2Discard (1 ms internal step, 1000 times stiffer
    // stator: cli_run_outcomes.rs), observed by an estimator.
    let modal = format!(
        "{SCENARIO}\n[[estimator]]\nname = \"modal\"\nkind = \"paper\"\nrotor = \"rotor\"\nnoise_std = 1e-6\nseed = 13\n\
         settings = {{ coordinates = \"modal\" }}\n"
    );
    std::fs::write(tmp.path().join("det.toml"), modal).unwrap();
    std::fs::write(
        tmp.path().join("discard.toml"),
        "[experiment]\nstop_time = 5.0\nstep = 1e-3\n[[fmu]]\nname = \"rotor\"\nfile = \"builtin:RotorContact\"\n\
         parameters = { internal_step = 1e-3, k_s = 1e3 }\n[[estimator]]\nname = \"paper\"\nkind = \"paper\"\n\
         rotor = \"rotor\"\nnoise_std = 1e-6\nseed = 11\n[analysis]\nplots = false\n",
    )
    .unwrap();
    for scenario in ["det.toml", "discard.toml"] {
        let pipelined = run_with(tmp.path(), scenario, "pipelined", None, &[]);
        let serial = run_with(tmp.path(), scenario, "serial", None, &["--serial"]);
        assert!(
            pipelined == serial,
            "{scenario}: the pipelined and serial results.csv differ"
        );
        let (p, s) = (
            summary_without_timing(&tmp.path().join("pipelined")),
            summary_without_timing(&tmp.path().join("serial")),
        );
        assert_eq!(p, s, "{scenario}: summary.json differs");
        let rows = String::from_utf8(pipelined).unwrap().lines().count() as u64;
        assert_eq!(
            rows,
            2 + p["steps_done"].as_u64().unwrap(),
            "header, t0 and one row per step"
        );
        if scenario == "discard.toml" {
            assert_eq!(p["outcome"], "failed", "{p}");
            assert_eq!(p["status"], "fmi2Discard");
            // 781 steps (t = 0.781 s), not a multiple of the 16-step
            // chunks: the failure ends a chunk part-way.
            let done = p["steps_done"].as_u64().unwrap();
            assert!(done < 5000 && done % 16 != 0, "{done}");
        } else {
            assert_eq!(p["outcome"], "completed");
            assert_eq!(p["estimators"]["modal"]["backend"], "modal");
        }
    }
}
