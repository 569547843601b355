//! Determinism across processes and thread counts (issue 9): the same
//! scenario file and seed give bit-identical `results.csv` from separate
//! `rotorsim` processes, with the rayon pool (which faer's global
//! parallelism uses) at 1 thread, at 2 threads and at its default. The
//! scenario records both estimators and the noisy measurements they
//! received, over 1.5 s of the forward whirl (first contact at 0.664 s).
//! In-process determinism and the seed's effect are tested in
//! `harness_estimators.rs`.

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
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rotorsim"));
    cmd.args(["run", "det.toml", "--out", out, "--quiet"]).current_dir(dir);
    cmd.env_remove("RAYON_NUM_THREADS");
    if let Some(n) = threads {
        cmd.env("RAYON_NUM_THREADS", n);
    }
    let o = cmd.output().unwrap();
    assert!(
        o.status.success(),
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
