//! The estimator blocks: determinism (same scenario and seed, bit-identical
//! CSV; another seed, other noise), the noise really is σ_r, and the online
//! estimates equal `rotorsim estimate` run offline on the very measurements
//! the block received.

mod common;

use std::process::Command;

use common::run_scenario;

const SCENARIO: &str = r#"
[experiment]
stop_time = 1.0

[[fmu]]
name = "rotor"
file = "builtin:RotorContact"
parameters = { mu = 0.2, k_s = 1.0 }

[[estimator]]
name = "stab"
kind = "stabilised"
seed = SEED

[record]
measurements = true
"#;

#[test]
fn estimator_runs_are_deterministic_and_match_the_offline_cli() -> anyhow::Result<()> {
    let tmp = tempfile::tempdir()?;
    let (s1, a) = run_scenario(tmp.path(), "a", &SCENARIO.replace("SEED", "7"))?;
    run_scenario(tmp.path(), "b", &SCENARIO.replace("SEED", "7"))?;
    let (_, c) = run_scenario(tmp.path(), "c", &SCENARIO.replace("SEED", "8"))?;
    let bytes = |n: &str| std::fs::read(tmp.path().join(n).join("results.csv")).unwrap();
    assert_eq!(bytes("a"), bytes("b"), "same scenario and seed: bit-identical CSV");
    assert_ne!(a.column("stab.z.rotor.y2")?, c.column("stab.z.rotor.y2")?);
    assert_eq!(
        a.column("rotor.y2")?,
        c.column("rotor.y2")?,
        "the seed changes only the noise"
    );

    // The noise that was added: z − y over the 1000 samples after t0, all
    // four channels, has σ = 1e-6 m (Section 4) to within 5 % (standard
    // error of a σ estimate from 4000 samples: 1.1 %).
    let mut e = Vec::new();
    for ch in ["y2", "x2", "y8", "x8"] {
        let (z, y) = (
            a.column(&format!("stab.z.rotor.{ch}"))?,
            a.column(&format!("rotor.{ch}"))?,
        );
        e.extend(z.iter().zip(&y).skip(1).map(|(z, y)| z - y));
    }
    let sigma = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
    assert!((sigma / 1e-6 - 1.0).abs() < 0.05, "σ = {sigma:e}");
    assert_eq!(s1.estimators["stab"].kind, "stabilised");

    // Offline: the same measurements through `rotorsim estimate`.
    let mut text = String::from("time,y2,x2,y8,x8\n");
    let t = a.column("time")?;
    let z: Vec<Vec<f64>> = ["y2", "x2", "y8", "x8"]
        .iter()
        .map(|ch| a.column(&format!("stab.z.rotor.{ch}")).unwrap())
        .collect();
    for k in 1..t.len() {
        text.push_str(&format!(
            "{:?},{:?},{:?},{:?},{:?}\n",
            t[k], z[0][k], z[1][k], z[2][k], z[3][k]
        ));
    }
    let meas = tmp.path().join("z.csv");
    std::fs::write(&meas, text)?;
    let o = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
        .args(["estimate", "--kind", "stabilised", "--measurements"])
        .arg(&meas)
        .arg("--out")
        .arg(tmp.path().join("offline"))
        .output()?;
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let off = std::fs::read_to_string(tmp.path().join("offline/estimates.csv"))?;
    let mut lines = off.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (fy, fx) = (
        header.iter().position(|h| *h == "Fy5").unwrap(),
        header.iter().position(|h| *h == "Fx5").unwrap(),
    );
    let (on_y, on_x) = (a.column("stab.Fc_y")?, a.column("stab.Fc_x")?);
    let mut n = 0;
    for (k, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f[fy].parse::<f64>()?, on_y[k + 1], "F_cy at sample {}", k + 1);
        assert_eq!(f[fx].parse::<f64>()?, on_x[k + 1], "F_cx at sample {}", k + 1);
        n += 1;
    }
    assert_eq!(n, 1000);
    assert!(on_y.iter().any(|&f| f != 0.0), "the comparison covers contact");
    Ok(())
}

#[test]
fn estimate_rejects_a_bad_csv_with_the_line() {
    let tmp = tempfile::tempdir().unwrap();
    let meas = tmp.path().join("bad.csv");
    std::fs::write(&meas, "time,y2,x2,y8,x8\n0.001,0,0,0,0\n0.002,0,NaN,0,0\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
        .args(["estimate", "--measurements"])
        .arg(&meas)
        .arg("--out")
        .arg(tmp.path().join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.csv:3: "), "{err}");
    assert!(!tmp.path().join("o").exists(), "no output for a bad input");
}

#[test]
fn builtin_paper_scenarios_resolve_with_both_estimators() -> anyhow::Result<()> {
    for name in ["paper-forward", "paper-backward"] {
        let plan = cosim_harness::Plan::new(cosim_harness::builtin::scenario(name)?, &Default::default())?;
        let cols = plan.column_names();
        for c in [
            "rotor.Fc_y",
            "rotor.phi_whirl",
            "paper.Fc_y",
            "paper.mu",
            "stabilised.Fc_x",
            "stabilised.k_s",
        ] {
            assert!(cols.iter().any(|x| x == c), "{name}: no column {c} in {cols:?}");
        }
        assert_eq!(plan.grid().steps, 5000);
    }
    Ok(())
}
