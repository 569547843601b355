//! The rotor FMU through the harness against the same FMU through FMPy
//! 0.3.32's `simulate_fmu` (pinned venv): every output at every 1 ms
//! communication point, to 1e-12 relative.

mod common;

use common::{Csv, assert_agree, fmpy, run_scenario};

const TOL: f64 = 1e-12;

#[test]
fn rotor_fmu_through_the_harness_equals_fmpy_simulate_fmu() -> anyhow::Result<()> {
    let tmp = tempfile::tempdir()?;
    let provided = cosim_harness::builtin::rotor_fmu(None)?;
    let fmu = tmp.path().join("RotorContact.fmu");
    std::fs::copy(&provided.path, &fmu)?;
    for (name, mu) in [("forward", 0.2), ("backward", 0.5)] {
        // 2 s: the run-up, the first contact at 0.66 s and 1.3 s of rubbing.
        let toml = format!(
            "[experiment]\nstop_time = 2.0\nstep = 1e-3\n\n\
             [[fmu]]\nname = \"rotor\"\nfile = \"RotorContact.fmu\"\nparameters = {{ mu = {mu}, k_s = 1.0 }}\n"
        );
        let (summary, ours) = run_scenario(tmp.path(), name, &toml)?;
        assert_eq!(summary.steps_done, 2000);
        assert_eq!(ours.rows.len(), 2001);
        let reference = tmp.path().join(format!("{name}_fmpy.csv"));
        fmpy(&[
            "simulate",
            fmu.to_str().unwrap(),
            reference.to_str().unwrap(),
            "2.0",
            "1e-3",
            &format!("mu={mu}"),
            "k_s=1.0",
        ])?;
        let reference = Csv::read(&reference)?;
        assert_eq!(
            reference.header.len(),
            17,
            "time and the 16 outputs: {:?}",
            reference.header
        );
        let (n, worst) = assert_agree(&ours, "rotor.", &reference, TOL)?;
        eprintln!(
            "{name}: {n} columns × {} rows, largest relative difference {worst:e}",
            ours.rows.len()
        );
        // The comparison covers the rub: contact happened in this window.
        let contact = ours.column("rotor.contact")?;
        let n = contact.iter().filter(|&&c| c == 1.0).count();
        // Forward: 1000+ samples in contact; backward (mu = 0.5): 71, 0.66 to 1.05 s.
        assert!(n > 50, "{name}: only {n} samples in contact to compare");
        assert!((summary.first_contact_s.unwrap() - 0.664).abs() < 0.01);
    }
    Ok(())
}
