//! Scenario errors through the `rotorsim` binary: each gives a clear
//! message on stderr, exit code 1, and leaves an earlier result in the
//! output folder untouched (no file changed, none added).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use zip::write::SimpleFileOptions;

const EARLIER_CSV: &str = "time,earlier\n0.0,1.0\n";
const EARLIER_JSON: &str = "{\"earlier\": true}\n";

struct Case {
    _tmp: tempfile::TempDir,
    dir: PathBuf,
    rotor: PathBuf,
}

impl Case {
    fn new() -> Case {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_owned();
        let rotor = dir.join("RotorContact.fmu");
        std::fs::copy(cosim_harness::builtin::rotor_fmu(None).unwrap().path, &rotor).unwrap();
        Case { _tmp: tmp, dir, rotor }
    }

    /// Runs `rotorsim run <scenario> --out <dir>/out` on a folder holding an
    /// earlier result; returns (exit code, stderr) after checking that the
    /// earlier result is intact.
    fn run(&self, scenario: &str) -> (i32, String) {
        let out = self.dir.join("out");
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join("results.csv"), EARLIER_CSV).unwrap();
        std::fs::write(out.join("summary.json"), EARLIER_JSON).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
            .args(["run", scenario, "--quiet", "--out"])
            .arg(&out)
            .current_dir(&self.dir)
            .output()
            .unwrap();
        assert_eq!(std::fs::read_to_string(out.join("results.csv")).unwrap(), EARLIER_CSV);
        assert_eq!(std::fs::read_to_string(out.join("summary.json")).unwrap(), EARLIER_JSON);
        let mut files: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        files.sort();
        assert_eq!(
            files,
            ["results.csv", "summary.json"],
            "files added to the output folder"
        );
        (
            o.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    }

    /// Writes a scenario file with one rotor instance plus `extra`.
    fn scenario(&self, name: &str, text: &str) -> String {
        let p = self.dir.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_owned()
    }
}

fn rotor_scenario(file: &str, extra: &str) -> String {
    format!("[experiment]\nstop_time = 0.1\n[[fmu]]\nname = \"rotor\"\nfile = \"{file}\"\n{extra}")
}

/// A zip at `path` with the given (name, bytes) entries.
fn write_zip(path: &Path, entries: &[(&str, &[u8])]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes) in entries {
        z.start_file(*name, SimpleFileOptions::default()).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// The entries of the rotor FMU, with `edit` applied.
fn rotor_entries(rotor: &Path) -> Vec<(String, Vec<u8>)> {
    let mut z = zip::ZipArchive::new(std::fs::File::open(rotor).unwrap()).unwrap();
    (0..z.len())
        .map(|i| {
            let mut f = z.by_index(i).unwrap();
            let mut v = Vec::new();
            std::io::Read::read_to_end(&mut f, &mut v).unwrap();
            (f.name().unwrap().into_owned(), v)
        })
        .collect()
}

fn assert_error(code: i32, stderr: &str, needles: &[&str]) {
    assert_eq!(code, 1, "exit code; stderr: {stderr}");
    assert!(stderr.starts_with("rotorsim: error: "), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "`{n}` not in: {stderr}");
    }
}

#[test]
fn unknown_variable_names() {
    let c = Case::new();
    let s = c.scenario("a", &rotor_scenario("RotorContact.fmu", "parameters = { muu = 0.3 }\n"));
    let (code, err) = c.run(&s);
    assert_error(
        code,
        &err,
        &["`fmu[0].parameters.muu`: instance `rotor` has no variable `muu`; did you mean `mu`?"],
    );
    let s = c.scenario(
        "b",
        &rotor_scenario(
            "RotorContact.fmu",
            "[[fmu]]\nname = \"r2\"\nfile = \"RotorContact.fmu\"\n[[connection]]\nfrom = \"rotor.y55\"\nto = \"r2.F_ext_y\"\n",
        ),
    );
    let (code, err) = c.run(&s);
    assert_error(
        code,
        &err,
        &["`connection[0].from`: instance `rotor` has no variable `y55`; did you mean `y5`?"],
    );
    let s = c.scenario(
        "c",
        &rotor_scenario("RotorContact.fmu", "[record]\nvariables = [\"stator.y5\"]\n"),
    );
    let (code, err) = c.run(&s);
    assert_error(
        code,
        &err,
        &["`record.variables[0]`: no FMU instance or estimator named `stator` (defined: rotor)"],
    );
}

#[test]
fn connections_between_different_types_or_wrong_causalities() {
    let c = Case::new();
    let two = "[[fmu]]\nname = \"r2\"\nfile = \"RotorContact.fmu\"\n";
    let s = c.scenario(
        "types",
        &rotor_scenario(
            "RotorContact.fmu",
            &format!("{two}[[connection]]\nfrom = \"rotor.contact\"\nto = \"r2.F_ext_y\"\n"),
        ),
    );
    let (code, err) = c.run(&s);
    assert_error(
        code,
        &err,
        &["connection `rotor.contact` -> `r2.F_ext_y`: `rotor.contact` is Boolean but `r2.F_ext_y` is Real"],
    );
    let s = c.scenario(
        "causality",
        &rotor_scenario(
            "RotorContact.fmu",
            &format!("{two}[[connection]]\nfrom = \"rotor.y5\"\nto = \"r2.y5\"\n"),
        ),
    );
    let (code, err) = c.run(&s);
    assert_error(
        code,
        &err,
        &["`r2.y5` has causality output, a connection ends at an input"],
    );
}

#[test]
fn missing_file_not_a_zip_and_zip_without_model_description() {
    let c = Case::new();
    let (code, err) = c.run(&c.scenario("missing", &rotor_scenario("nope.fmu", "")));
    assert_error(code, &err, &["FMU file ", "nope.fmu does not exist"]);

    std::fs::write(c.dir.join("text.fmu"), "not a zip").unwrap();
    let (code, err) = c.run(&c.scenario("text", &rotor_scenario("text.fmu", "")));
    assert_error(code, &err, &["text.fmu is not an FMU: it is not a zip archive"]);

    write_zip(&c.dir.join("empty.fmu"), &[("hello.txt", b"hi")]);
    let (code, err) = c.run(&c.scenario("nomd", &rotor_scenario("empty.fmu", "")));
    assert_error(
        code,
        &err,
        &["empty.fmu is not an FMU: the archive has no modelDescription.xml at its top level (it holds: hello.txt)"],
    );

    let (code, err) = c.run("paper-sideways");
    assert_error(
        code,
        &err,
        &["`paper-sideways` is neither a built-in scenario (paper-forward, paper-backward, pd-controller)"],
    );
}

#[test]
fn model_descriptions_that_fail_to_parse() {
    let c = Case::new();
    write_zip(
        &c.dir.join("broken.fmu"),
        &[(
            "modelDescription.xml",
            b"<fmiModelDescription fmiVersion=\"2.0\"\n<oops/>",
        )],
    );
    let (code, err) = c.run(&c.scenario("broken", &rotor_scenario("broken.fmu", "")));
    assert_error(
        code,
        &err,
        &[
            "the modelDescription.xml of ",
            "broken.fmu does not parse: not well-formed XML",
        ],
    );

    // Well-formed but not an FMI 2.0 description: a ScalarVariable without
    // valueReference.
    let mut entries = rotor_entries(&c.rotor);
    let md = entries.iter_mut().find(|(n, _)| n == "modelDescription.xml").unwrap();
    let text = String::from_utf8(md.1.clone())
        .unwrap()
        .replacen("valueReference=\"0\"", "", 1);
    md.1 = text.into_bytes();
    let refs: Vec<(&str, &[u8])> = entries.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
    write_zip(&c.dir.join("novr.fmu"), &refs);
    let (code, err) = c.run(&c.scenario("novr", &rotor_scenario("novr.fmu", "")));
    assert_error(
        code,
        &err,
        &["does not parse: ScalarVariable 1 (`time`): <ScalarVariable> has no `valueReference` attribute"],
    );
}

#[test]
fn guid_mismatch() {
    let c = Case::new();
    let mut entries = rotor_entries(&c.rotor);
    let md = entries.iter_mut().find(|(n, _)| n == "modelDescription.xml").unwrap();
    let text = String::from_utf8(md.1.clone()).unwrap();
    let guid = fmu_export::guid();
    assert!(text.contains(guid));
    md.1 = text
        .replace(guid, "{00000000-0000-0000-0000-000000000000}")
        .into_bytes();
    let refs: Vec<(&str, &[u8])> = entries.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
    write_zip(&c.dir.join("guid.fmu"), &refs);
    let (code, err) = c.run(&c.scenario("guid", &rotor_scenario("guid.fmu", "")));
    assert_error(
        code,
        &err,
        &[
            "instantiating `rotor` from ",
            "guid.fmu failed: fmi2Instantiate returned NULL; the FMU logged: fmi2Instantiate: GUID {00000000-0000-0000-0000-000000000000} does not match",
        ],
    );
}

#[test]
fn no_linux64_binary() {
    let c = Case::new();
    let entries = rotor_entries(&c.rotor);
    let moved: Vec<(String, Vec<u8>)> = entries
        .into_iter()
        .map(|(n, b)| {
            (
                n.replace("binaries/linux64/RotorContact.so", "binaries/win64/RotorContact.dll"),
                b,
            )
        })
        .collect();
    let refs: Vec<(&str, &[u8])> = moved.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
    write_zip(&c.dir.join("win.fmu"), &refs);
    let (code, err) = c.run(&c.scenario("win", &rotor_scenario("win.fmu", "")));
    assert_error(
        code,
        &err,
        &[
            "win.fmu has no linux64 binary: expected binaries/linux64/RotorContact.so, the archive's binaries are: binaries/win64/RotorContact.dll",
        ],
    );
}

#[test]
fn nan_zero_and_negative_steps() {
    let c = Case::new();
    for (step, shown) in [("nan", "NaN"), ("-1e-3", "-0.001"), ("0.0", "0"), ("-inf", "-inf")] {
        let text = format!("[experiment]\nstep = {step}\n[[fmu]]\nname = \"rotor\"\nfile = \"RotorContact.fmu\"\n");
        let (code, err) = c.run(&c.scenario("step", &text));
        assert_error(
            code,
            &err,
            &[&format!(
                "invalid setting `experiment.step` = {shown}: a finite number > 0 (seconds)"
            )],
        );
    }
    let text = "[experiment]\nstop_time = nan\n[[fmu]]\nname = \"rotor\"\nfile = \"RotorContact.fmu\"\n";
    let (code, err) = c.run(&c.scenario("stop", text));
    assert_error(code, &err, &["invalid setting `experiment.stop_time` = NaN"]);
    let text = "[experiment]\nstep = 1e-3\n[[fmu]]\nname = \"rotor\"\nfile = \"RotorContact.fmu\"\n[[estimator]]\nname = \"e\"\nkind = \"paper\"\nnoise_std = -1e-6\n";
    let (code, err) = c.run(&c.scenario("noise", text));
    assert_error(code, &err, &["invalid setting `estimator[0].noise_std` = -0.000001"]);
    // A value ekf's settings refuse: the message names the scenario's field.
    let text = "[experiment]\nstep = 1e-3\n[[fmu]]\nname = \"rotor\"\nfile = \"RotorContact.fmu\"\n[[estimator]]\nname = \"e\"\nkind = \"stabilised\"\nsettings = { substeps = 0 }\n";
    let (code, err) = c.run(&c.scenario("substeps", text));
    assert_error(
        code,
        &err,
        &["invalid setting `estimator[0].settings.substeps` = 0: an integer in 1 ..= 10000"],
    );
}

#[test]
fn bad_values_for_fmu_variables() {
    let c = Case::new();
    let (code, err) = c.run(&c.scenario(
        "bool",
        &rotor_scenario("RotorContact.fmu", "parameters = { mu = true }\n"),
    ));
    assert_error(
        code,
        &err,
        &["invalid setting `fmu[0].parameters.mu` = true: a number (the variable is Real)"],
    );
    let (code, err) = c.run(&c.scenario(
        "input",
        &rotor_scenario("RotorContact.fmu", "parameters = { F_ext_y = 1.0 }\n"),
    ));
    assert_error(
        code,
        &err,
        &[
            "`fmu[0].parameters.F_ext_y`",
            "causality parameter; `F_ext_y` has causality input",
        ],
    );
    // A value the FMU itself refuses at initialisation: its message is quoted.
    let (code, err) = c.run(&c.scenario(
        "r0",
        &rotor_scenario("RotorContact.fmu", "parameters = { r0 = -1.0 }\n"),
    ));
    assert_error(
        code,
        &err,
        &[
            "instance `rotor`: fmi2ExitInitializationMode returned fmi2Error (the FMU logged: ",
            "r0",
        ],
    );
}
