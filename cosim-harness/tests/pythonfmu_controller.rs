//! A PD controller FMU made by pythonfmu 0.7.0 (pinned venv), coupled to the
//! rotor through F_ext_y / F_ext_x, through the harness (Jacobi) against
//! FMPy 0.3.32: `simulate_fmu` of FMPy's container_fmu holding the same two
//! FMUs with the same connections (the container steps its components
//! Jacobi-style: all connections first, then every doStep).

mod common;

use common::{Csv, assert_agree, fmpy, python, run_scenario};

const TOL: f64 = 1e-12;

const CONNECTIONS: &str = r#"
[[connection]]
from = "rotor.y5"
to = "controller.y"
[[connection]]
from = "rotor.x5"
to = "controller.x"
[[connection]]
from = "rotor.vy5"
to = "controller.vy"
[[connection]]
from = "rotor.vx5"
to = "controller.vx"
[[connection]]
from = "controller.F_y"
to = "rotor.F_ext_y"
[[connection]]
from = "controller.F_x"
to = "rotor.F_ext_x"
"#;

#[test]
fn pd_controller_on_the_rotor_equals_fmpy_container_fmu() -> anyhow::Result<()> {
    cosim_harness::set_python(python());
    let tmp = tempfile::tempdir()?;
    let rotor = tmp.path().join("RotorContact.fmu");
    std::fs::copy(cosim_harness::builtin::rotor_fmu(None)?.path, &rotor)?;
    let ctrl = tmp.path().join("PDController.fmu");
    std::fs::copy(cosim_harness::builtin::pd_controller_fmu()?.path, &ctrl)?;

    let toml = format!(
        "[experiment]\nstop_time = 2.0\nstep = 1e-3\nalgorithm = \"jacobi\"\n\n\
         [[fmu]]\nname = \"rotor\"\nfile = \"RotorContact.fmu\"\n\n\
         [[fmu]]\nname = \"controller\"\nfile = \"PDController.fmu\"\n{CONNECTIONS}"
    );
    let (summary, ours) = run_scenario(tmp.path(), "coupled", &toml)?;
    assert_eq!(summary.steps_done, 2000);

    let container = tmp.path().join("RotorWithPD.fmu");
    fmpy(&[
        "container-coupled",
        rotor.to_str().unwrap(),
        ctrl.to_str().unwrap(),
        container.to_str().unwrap(),
    ])?;
    let reference = tmp.path().join("coupled_fmpy.csv");
    fmpy(&[
        "simulate",
        container.to_str().unwrap(),
        reference.to_str().unwrap(),
        "2.0",
        "1e-3",
    ])?;
    let reference = Csv::read(&reference)?;
    // The controller's outputs are `controller.F_*` here, the rotor's `rotor.*`.
    let mut renamed = ours.clone();
    for h in &mut renamed.header {
        if let Some(v) = h.strip_prefix("controller.") {
            *h = format!("rotor.{v}");
        }
    }
    let (n, worst) = assert_agree(&renamed, "rotor.", &reference, TOL)?;
    eprintln!(
        "coupled: {n} columns × {} rows, largest relative difference {worst:e}",
        ours.rows.len()
    );

    // The coupling acts: the controller's force is the PD law on the rotor
    // state of the previous sample (Jacobi), and it keeps node 5 off the
    // stator, which the uncontrolled rotor hits at 0.66 s.
    let (kp, kd) = (2.0e7, 2.0e5);
    let (y5, vy5, fy) = (
        ours.column("rotor.y5")?,
        ours.column("rotor.vy5")?,
        ours.column("controller.F_y")?,
    );
    let fext = ours.column("rotor.F_ext_y");
    assert!(fext.is_err(), "F_ext_y is an input, not recorded by default");
    for k in 1..ours.rows.len() {
        let want = -(kp * y5[k - 1] + kd * vy5[k - 1]);
        assert!(
            (fy[k] - want).abs() <= 1e-12 * want.abs().max(1.0),
            "row {k}: F_y {} against {want}",
            fy[k]
        );
    }
    assert!(fy.iter().any(|f| f.abs() > 1e3), "the controller never pushed");
    assert_eq!(
        summary.first_contact_s, None,
        "the PD controller should keep the rotor off the stator"
    );
    let max_d5 = summary.max_d5_m.unwrap();
    assert!(max_d5 < 0.8 * 1.55e-3, "max d5 = {max_d5}");
    Ok(())
}
