//! The issue-7 estimator kinds in the harness: `constrained` (the
//! P-metric projection) and `mhe` (the moving-horizon estimator) run next
//! to `stabilised` on the FMU's first second of the forward-whirl run-up
//! (first contact at 0.664 s); the MHE's solver fallbacks are in
//! `summary.json` and in the printed summary; no estimate has a negative normal force; a bad window
//! setting is an error naming the field.

mod common;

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

[[estimator]]
name = "cons"
kind = "constrained"

[[estimator]]
name = "mhe"
kind = "mhe"
settings = { mhe = MHE }
"#;

#[test]
fn constrained_and_mhe_kinds_run_and_report_fallbacks() -> anyhow::Result<()> {
    let tmp = tempfile::tempdir()?;
    let (summary, csv) = run_scenario(
        tmp.path(),
        "run",
        &SCENARIO.replace("MHE", "{ window = 10, force_substeps = 4 }"),
    )?;
    let e = &summary.estimators;
    assert_eq!(
        (e["stab"].kind.as_str(), e["cons"].kind.as_str(), e["mhe"].kind.as_str()),
        ("stabilised", "constrained", "mhe")
    );
    assert_eq!(e["mhe"].solver_fallbacks, Some(0));
    assert_eq!(e["stab"].solver_fallbacks, None);
    assert_eq!(e["cons"].solver_fallbacks, None);
    assert!(!summary.diverged);
    let json = std::fs::read_to_string(tmp.path().join("run/summary.json"))?;
    assert!(json.contains("\"solver_fallbacks\": 0"), "{json}");
    // The printed summary of `rotorsim run` names them too, for the MHE only.
    let report = summary.short_report(&tmp.path().join("run"));
    let line = |name: &str| {
        report
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("estimator {name} ")))
            .unwrap_or_else(|| panic!("no line for {name}:\n{report}"))
            .to_owned()
    };
    assert!(line("mhe").contains(", 0 solver fallbacks"), "{report}");
    assert!(!line("stab").contains("solver fallbacks"), "{report}");

    // Normal force F_N = −F · d/|d| along the true contact-node direction
    // (the estimated direction differs by far less than 90°): never
    // negative. In contact the estimates are not zero.
    let (y5, x5) = (csv.column("rotor.y5")?, csv.column("rotor.x5")?);
    let truth_fy = csv.column("rotor.Fc_y")?;
    for name in ["stab", "cons", "mhe"] {
        let (fy, fx) = (
            csv.column(&format!("{name}.Fc_y"))?,
            csv.column(&format!("{name}.Fc_x"))?,
        );
        let mut in_contact = 0;
        for k in 0..fy.len() {
            let d = y5[k].hypot(x5[k]);
            if d == 0.0 {
                continue; // t = 0: the rotor at rest on the axis, no force
            }
            let normal = -(fy[k] * y5[k] + fx[k] * x5[k]) / d;
            assert!(normal >= 0.0, "{name}: F_N = {normal} N at row {k}");
            if truth_fy[k].abs() > 5000.0 {
                in_contact += 1;
                assert!(normal > 0.0, "{name}: no force at row {k} with |F_cy| > 5000 N");
            }
        }
        assert!(in_contact > 50, "{name}: {in_contact} rows above 5000 N");
    }
    let (mhe, stab) = (e["mhe"].errors.median_px.unwrap(), e["stab"].errors.median_px.unwrap());
    println!("first second: median p_x: mhe {mhe:.3} %, stabilised {stab:.3} %");
    Ok(())
}

#[test]
fn bad_window_settings_name_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let err = run_scenario(tmp.path(), "bad", &SCENARIO.replace("MHE", "{ window = 0 }"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`estimator[2].settings.mhe.window` = 0") && err.contains("1 ..= 200"),
        "{err}"
    );
    let err = run_scenario(tmp.path(), "typo", &SCENARIO.replace("MHE", "{ windows = 10 }"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`estimator[2].settings.mhe.windows`") && err.contains("force_substeps"),
        "{err}"
    );
}
