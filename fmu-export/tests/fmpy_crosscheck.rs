//! RotorContact.fmu in FMPy 0.3.32 against rotor-model run directly.
//!
//! Packs the FMU with the `pack-fmu` binary, runs `fmpy validate` and
//! `tests/fmpy_check.py` in the venv that `scripts/setup.sh` creates, and
//! compares every output of every FMPy sample with the truth integrator of
//! `rotor-model` driven straight to the same times:
//! - `simulate_fmu`, forward whirl (paper preset), 0–5 s, 1 ms;
//! - the same with 0.1 s, where FMPy's steps are 0.1000000000000003 s and
//!   similar: the anchored internal grid must give the same states;
//! - FMPy's container_fmu wrapping the FMU, 1 ms.
//!
//! The promise is bit-for-bit equality; the test reports the largest
//! relative error (scaled by each output's largest magnitude) and fails
//! above 1e-12.

use std::path::{Path, PathBuf};
use std::process::Command;

use fmu_export::Var;
use fmu_export::fmi2::model_description::Causality;
use rotor_model::{ExternalForce, Rotor, TruthIntegrator, TruthSettings};

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_owned()
}

fn venv_python() -> PathBuf {
    let py = workspace_root().join(".venv/bin/python");
    assert!(
        py.is_file(),
        "{} is missing: run scripts/setup.sh first (it creates the venv with fmpy==0.3.32 from \
         python/requirements.txt; CI runs it before the tests)",
        py.display()
    );
    py
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?} failed ({}):\n{text}", out.status);
    text
}

fn outputs() -> Vec<Var> {
    Var::ALL
        .into_iter()
        .filter(|v| v.spec().causality == Causality::Output)
        .collect()
}

/// Reads a CSV written by fmpy_check.py: header, then time and the outputs.
fn read_csv(path: &Path) -> (Vec<f64>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let names: Vec<&str> = outputs().iter().map(|v| v.spec().name).collect();
    assert_eq!(header[0], "time");
    assert_eq!(&header[1..], &names[..], "{}: columns", path.display());
    let (mut t, mut rows) = (Vec::new(), Vec::new());
    for line in lines {
        let vals: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
        t.push(vals[0]);
        rows.push(vals[1..].to_vec());
    }
    (t, rows)
}

/// rotor-model directly: the paper preset (with the FMU's external-force
/// input at node 5, left at zero), default truth settings, advanced to each
/// time.
fn reference(times: &[f64]) -> Vec<Vec<f64>> {
    let mut cfg = rotor_model::presets::paper();
    cfg.external_force = Some(ExternalForce { node: 5 });
    let rotor = Rotor::new(cfg).unwrap();
    let mut truth = TruthIntegrator::new(&rotor, TruthSettings::default()).unwrap();
    truth.set_external_force(0.0, 0.0).unwrap();
    times
        .iter()
        .map(|&t| {
            truth.advance_to(t);
            let (s2, s8, m) = (truth.node_motion(2), truth.node_motion(8), truth.node_motion(5));
            let f = truth.contact_forces()[0];
            outputs()
                .iter()
                .map(|v| match v {
                    Var::y2 => s2.y,
                    Var::x2 => s2.x,
                    Var::y8 => s8.y,
                    Var::x8 => s8.x,
                    Var::y5 => m.y,
                    Var::x5 => m.x,
                    Var::vy5 => m.vy,
                    Var::vx5 => m.vx,
                    Var::d5 => f.radial,
                    Var::Fc_y => f.fy,
                    Var::Fc_x => f.fx,
                    Var::F_N => f.normal,
                    Var::contact => f64::from(u8::from(f.in_contact)),
                    Var::Omega => truth.omega(),
                    Var::phi => truth.phi(),
                    Var::phi_whirl => truth.whirl_angle(),
                    other => unreachable!("{other:?} is not an output"),
                })
                .collect()
        })
        .collect()
}

/// (largest scaled relative error, number of values not bit-identical).
fn compare(what: &str, got: &[Vec<f64>], want: &[Vec<f64>]) -> (f64, usize) {
    assert_eq!(got.len(), want.len(), "{what}: rows");
    let vars = outputs();
    let mut worst = 0.0f64;
    let mut differ = 0;
    for (j, v) in vars.iter().enumerate() {
        let scale = want
            .iter()
            .map(|r| r[j].abs())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            if g[j].to_bits() != w[j].to_bits() {
                differ += 1;
                let e = (g[j] - w[j]).abs() / scale;
                assert!(e.is_finite(), "{what}: {v:?} at row {i}: {} vs {}", g[j], w[j]);
                worst = worst.max(e);
            }
        }
    }
    eprintln!(
        "{what}: {} rows x {} outputs, {differ} values not bit-identical, max scaled relative error {worst:e}",
        got.len(),
        vars.len()
    );
    (worst, differ)
}

/// The archive holds exactly the three files, with the XML of the table,
/// and packing again gives the same bytes (same GUID, fixed timestamps).
fn check_archive(fmu: &Path, dir: &Path) {
    use std::io::Read;
    let mut zip = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    let mut names: Vec<String> = (0..zip.len())
        .map(|i| zip.by_index(i).unwrap().name().unwrap().to_string())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "binaries/linux64/RotorContact.so",
            "documentation/index.html",
            "modelDescription.xml"
        ]
    );
    let mut xml = String::new();
    zip.by_name("modelDescription.xml")
        .unwrap()
        .read_to_string(&mut xml)
        .unwrap();
    assert_eq!(xml, fmu_export::model_description().to_xml());
    assert!(xml.contains(&format!("guid=\"{}\"", fmu_export::guid())));
    let again = dir.join("again.fmu");
    run(Command::new(env!("CARGO_BIN_EXE_pack-fmu")).arg("--out").arg(&again));
    assert_eq!(
        std::fs::read(fmu).unwrap(),
        std::fs::read(&again).unwrap(),
        "packing is not reproducible"
    );
}

#[test]
fn fmpy_validates_simulates_and_wraps_the_fmu() {
    let python = venv_python();
    // A fresh folder per run (removed at the end): two runs at once (two cargo
    // invocations, two checkouts sharing a target folder) must not write into each other's
    // FMU and CSV files.
    let tmp = tempfile::Builder::new()
        .prefix("fmpy-crosscheck-")
        .tempdir_in(env!("CARGO_TARGET_TMPDIR"))
        .unwrap();
    let dir = tmp.path();
    let fmu = dir.join("RotorContact.fmu");

    let printed = run(Command::new(env!("CARGO_BIN_EXE_pack-fmu")).arg("--out").arg(&fmu));
    assert!(
        printed.contains(&*fmu.to_string_lossy()),
        "pack-fmu did not print the path: {printed}"
    );

    check_archive(&fmu, dir);

    let fmpy = python.with_file_name("fmpy");
    let validated = run(Command::new(&fmpy).arg("validate").arg(&fmu));
    assert!(validated.contains("No problems found"), "{validated}");

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fmpy_check.py");
    eprintln!("{}", run(Command::new(&python).arg(&script).arg(&fmu).arg(dir)));

    let (t1, fmpy_1ms) = read_csv(&dir.join("fmpy_1ms.csv"));
    assert_eq!(t1.len(), 5001);
    assert_eq!(*t1.last().unwrap(), 5.0);
    let want_1ms = reference(&t1);
    let (e, _) = compare("simulate_fmu 1 ms vs rotor-model", &fmpy_1ms, &want_1ms);
    assert!(e <= 1e-12, "simulate_fmu 1 ms: max relative error {e:e}");

    // The scenario is the forward whirl of Section 4: contact, and φ* grows.
    let col = |v: Var| outputs().iter().position(|x| *x == v).unwrap();
    assert!(fmpy_1ms.iter().filter(|r| r[col(Var::contact)] == 1.0).count() > 100);
    let whirl = &fmpy_1ms;
    assert!(whirl[5000][col(Var::phi_whirl)] - whirl[4000][col(Var::phi_whirl)] > 2.0 * std::f64::consts::PI);

    let (t100, fmpy_100ms) = read_csv(&dir.join("fmpy_100ms.csv"));
    assert_eq!(t100.len(), 51);
    let (e, _) = compare("simulate_fmu 0.1 s vs rotor-model", &fmpy_100ms, &reference(&t100));
    assert!(e <= 1e-12, "simulate_fmu 0.1 s: max relative error {e:e}");
    // and the same states as the 1 ms run at the common times
    for (i, t) in t100.iter().enumerate() {
        let k = (t / 1e-3).round() as usize;
        assert_eq!(
            fmpy_100ms[i], fmpy_1ms[k],
            "t = {t}: 0.1 s run differs from the 1 ms run"
        );
    }

    let (tc, container) = read_csv(&dir.join("container_1ms.csv"));
    assert_eq!(tc, t1);
    let (e, _) = compare("container_fmu 1 ms vs rotor-model", &container, &want_1ms);
    assert!(e <= 1e-12, "container_fmu: max relative error {e:e}");
}
