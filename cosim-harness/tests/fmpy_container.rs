//! FMPy's container_fmu (FMPy's own FMI 2.0 importer and exporter) as a
//! foreign FMU in the harness: the container holding the rotor FMU, and the
//! container holding the rotor and the pythonfmu PD controller. Each runs
//! through the harness and through FMPy's `simulate_fmu`, to 1e-12
//! relative; the rotor container also agrees with the bare rotor FMU.

mod common;

use common::{Csv, assert_agree, fmpy, python, run_scenario};

const TOL: f64 = 1e-12;

#[test]
fn container_fmus_through_the_harness_equal_fmpy() -> anyhow::Result<()> {
    cosim_harness::set_python(python());
    let tmp = tempfile::tempdir()?;
    let rotor = tmp.path().join("RotorContact.fmu");
    std::fs::copy(cosim_harness::builtin::rotor_fmu(None)?.path, &rotor)?;
    let ctrl = tmp.path().join("PDController.fmu");
    std::fs::copy(cosim_harness::builtin::pd_controller_fmu()?.path, &ctrl)?;
    let single = tmp.path().join("RotorContainer.fmu");
    fmpy(&["container-rotor", rotor.to_str().unwrap(), single.to_str().unwrap()])?;
    let coupled = tmp.path().join("RotorWithPD.fmu");
    fmpy(&[
        "container-coupled",
        rotor.to_str().unwrap(),
        ctrl.to_str().unwrap(),
        coupled.to_str().unwrap(),
    ])?;

    let info = cosim_harness::Fmu::load(&single)?;
    assert_eq!(info.description().model.co_simulation.model_identifier, "container_fmu");

    let (bare_summary, bare) = run_scenario(
        tmp.path(),
        "bare",
        "[experiment]\nstop_time = 1.5\n[[fmu]]\nname = \"rotor\"\nfile = \"RotorContact.fmu\"\n",
    )?;
    assert_eq!(bare_summary.steps_done, 1500);
    for (name, file) in [("single", "RotorContainer.fmu"), ("coupled", "RotorWithPD.fmu")] {
        let toml = format!("[experiment]\nstop_time = 1.5\n[[fmu]]\nname = \"c\"\nfile = \"{file}\"\n");
        let (summary, ours) = run_scenario(tmp.path(), name, &toml)?;
        assert_eq!(summary.steps_done, 1500);
        assert_eq!(summary.analysed_rotor, None, "a container is not RotorContact");
        let reference = tmp.path().join(format!("{name}_fmpy.csv"));
        fmpy(&[
            "simulate",
            tmp.path().join(file).to_str().unwrap(),
            reference.to_str().unwrap(),
            "1.5",
            "1e-3",
        ])?;
        let reference = Csv::read(&reference)?;
        let (n, worst) = assert_agree(&ours, "c.", &reference, TOL)?;
        eprintln!(
            "{name} container: {n} columns × {} rows, largest relative difference {worst:e}",
            ours.rows.len()
        );
        if name == "single" {
            // The container only forwards: it equals the bare rotor FMU.
            let mut as_rotor = ours.clone();
            for h in &mut as_rotor.header {
                if let Some(v) = h.strip_prefix("c.") {
                    *h = v.to_owned();
                }
            }
            let mut bare_plain = bare.clone();
            for h in &mut bare_plain.header {
                if let Some(v) = h.strip_prefix("rotor.") {
                    *h = v.to_owned();
                }
            }
            let (n, worst) = assert_agree(&as_rotor, "", &bare_plain, TOL)?;
            eprintln!("single container against the bare rotor: {n} columns, {worst:e}");
        } else {
            // The controller acts inside the container: no contact there,
            // where the bare rotor rubs from 0.66 s on.
            assert!(bare.column("rotor.contact")?.contains(&1.0));
            assert!(!ours.column("c.contact")?.contains(&1.0));
        }
    }
    Ok(())
}
