//! Built-in scenarios and built-in FMUs.
//!
//! Scenarios (the TOML files in `cosim-harness/scenarios/`, compiled in):
//!
//! | name | what |
//! |---|---|
//! | `paper-forward` | Section 4, μ = 0.2, k_s = 1: the rotor FMU and the `paper` and `stabilised` estimators, 1 ms, 5 s |
//! | `paper-backward` | the same with μ = 0.5 |
//! | `pd-controller` | a pythonfmu 0.7.0 PD controller acting on node 5 through `F_ext_y`/`F_ext_x` (Jacobi) |
//!
//! FMUs named `builtin:…` in a scenario's `file`:
//!
//! - `builtin:RotorContact`: this workspace's rotor FMU. [`rotor_fmu`]
//!   takes, in this order, an explicit path (`rotorsim --rotor-fmu`), the
//!   environment variable `ROTORSIM_ROTOR_FMU`, or the FMU packed with
//!   `fmu_export::cached_fmu` (the pack cache of [`crate::cache`], keyed by
//!   the library's bytes; `fmu_export::write_fmu` into a temporary folder
//!   when the cache is off) from the `libfmu_export.so` that Cargo builds
//!   next to the running binary (`target/<profile>/deps/`, because
//!   `cosim-harness` depends on `fmu-export`, whose crate types include
//!   `cdylib`). So `cargo run -p cosim-harness --bin rotorsim` works on a
//!   fresh clone, and the FMU always matches the code of the binary.
//! - `builtin:PDController`: `scenarios/PDController.py`, built with
//!   `python -m pythonfmu build` by the first interpreter of
//!   [`crate::fmu::python`]'s list that has pythonfmu.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::HarnessError;
use crate::scenario::{Scenario, ScenarioFile};

/// The built-in scenarios: (name, TOML text).
pub const SCENARIOS: [(&str, &str); 3] = [
    ("paper-forward", include_str!("../scenarios/paper-forward.toml")),
    ("paper-backward", include_str!("../scenarios/paper-backward.toml")),
    ("pd-controller", include_str!("../scenarios/pd-controller.toml")),
];

/// The pythonfmu script of `builtin:PDController`.
pub const PD_CONTROLLER_SCRIPT: &str = include_str!("../scenarios/PDController.py");

/// The built-in FMU names a scenario may use as `file`.
pub const BUILTIN_FMUS: [&str; 2] = ["builtin:RotorContact", "builtin:PDController"];

/// The names of the built-in scenarios, comma-separated.
pub fn scenario_names() -> String {
    SCENARIOS.map(|(n, _)| n).join(", ")
}

/// A built-in scenario by name, or a scenario file by path.
pub fn scenario(name_or_file: &str) -> Result<Scenario, HarnessError> {
    if let Some((name, text)) = SCENARIOS.iter().find(|(n, _)| *n == name_or_file) {
        let origin = PathBuf::from(format!("builtin:{name}"));
        return Ok(Scenario {
            name: (*name).to_owned(),
            source: None,
            base_dir: std::env::current_dir().unwrap_or_default(),
            file: ScenarioFile::from_toml_str(text, &origin)?,
        });
    }
    let path = Path::new(name_or_file);
    if !path.is_file() {
        return Err(HarnessError::UnknownScenario {
            name: name_or_file.to_owned(),
            builtins: scenario_names(),
        });
    }
    let text = std::fs::read_to_string(path).map_err(HarnessError::io(path))?;
    let file = ScenarioFile::from_toml_str(&text, path)?;
    let base_dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map(Path::to_owned)
        .unwrap_or_else(|| PathBuf::from("."));
    Ok(Scenario {
        name: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scenario".into()),
        source: Some(path.to_owned()),
        base_dir,
        file,
    })
}

/// An FMU file the harness provides, possibly in a temporary folder that
/// lives as long as this value.
#[derive(Debug)]
pub struct ProvidedFmu {
    /// Where the `.fmu` is.
    pub path: PathBuf,
    /// Where it came from, for the summary.
    pub origin: String,
    _dir: Option<tempfile::TempDir>,
}

impl ProvidedFmu {
    /// An existing file.
    pub fn file(path: PathBuf, origin: impl Into<String>) -> Self {
        Self {
            path,
            origin: origin.into(),
            _dir: None,
        }
    }
}

/// The places where Cargo leaves `libfmu_export.so` relative to the running
/// binary: `deps/` next to a binary in `target/<profile>/`, the binary's own
/// folder for a test binary in `target/<profile>/deps/`.
pub fn library_candidates() -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        v.push(dir.join("deps").join("libfmu_export.so"));
        v.push(dir.join("libfmu_export.so"));
        if let Some(up) = dir.parent() {
            v.push(up.join("libfmu_export.so"));
        }
    }
    v
}

/// The rotor FMU: `explicit`, else `$ROTORSIM_ROTOR_FMU`, else packed
/// from the library next to the running binary (from the pack cache if it
/// is on: the path is then in the cache; copy the file before changing it).
pub fn rotor_fmu(explicit: Option<&Path>) -> Result<ProvidedFmu, HarnessError> {
    if let Some(p) = explicit {
        return Ok(ProvidedFmu::file(
            p.to_owned(),
            format!("{} (--rotor-fmu)", p.display()),
        ));
    }
    if let Some(p) = std::env::var_os("ROTORSIM_ROTOR_FMU") {
        let p = PathBuf::from(p);
        return Ok(ProvidedFmu::file(
            p.clone(),
            format!("{} (ROTORSIM_ROTOR_FMU)", p.display()),
        ));
    }
    let candidates = library_candidates();
    let Some(lib) = candidates.iter().find(|p| p.is_file()) else {
        return Err(HarnessError::RotorFmu {
            reason: format!(
                "no libfmu_export.so next to the running binary (looked at {}); build it with \
                 `cargo build --release -p fmu-export` (or run rotorsim through `cargo run --release -p cosim-harness \
                 --bin rotorsim`), or pass --rotor-fmu PATH / set ROTORSIM_ROTOR_FMU",
                candidates
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        });
    };
    // From the pack cache (crate::cache) if it is on and works.
    if let Some(root) = crate::cache::root()
        && let Ok(c) = fmu_export::cached_fmu(lib, &root.join("fmu"))
    {
        return Ok(ProvidedFmu::file(c.path, format!("packed from {}", lib.display())));
    }
    let dir = tempfile::Builder::new()
        .prefix("rotorsim-pack-")
        .tempdir()
        .map_err(HarnessError::io(std::env::temp_dir()))?;
    let path = dir.path().join(format!("{}.fmu", fmu_export::MODEL_IDENTIFIER));
    fmu_export::write_fmu(lib, &path)?;
    Ok(ProvidedFmu {
        path,
        origin: format!("packed from {}", lib.display()),
        _dir: Some(dir),
    })
}

/// Builds `builtin:PDController` with pythonfmu into a temporary folder.
pub fn pd_controller_fmu() -> Result<ProvidedFmu, HarnessError> {
    let dir = tempfile::Builder::new()
        .prefix("rotorsim-pythonfmu-")
        .tempdir()
        .map_err(HarnessError::io(std::env::temp_dir()))?;
    let script = dir.path().join("PDController.py");
    std::fs::write(&script, PD_CONTROLLER_SCRIPT).map_err(HarnessError::io(&script))?;
    let mut tried = Vec::new();
    for python in crate::fmu::python::interpreters() {
        let out = Command::new(&python)
            .args(["-m", "pythonfmu", "build", "-f"])
            .arg(&script)
            .arg("-d")
            .arg(dir.path())
            .output();
        match out {
            Ok(o) if o.status.success() => {
                let path = dir.path().join("PDController.fmu");
                if path.is_file() {
                    return Ok(ProvidedFmu {
                        path,
                        origin: format!("built by {} -m pythonfmu build", python.display()),
                        _dir: Some(dir),
                    });
                }
                tried.push(format!("{}: no PDController.fmu was written", python.display()));
            }
            Ok(o) => tried.push(format!(
                "{}: {}",
                python.display(),
                String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("failed")
            )),
            Err(e) => tried.push(format!("{}: {e}", python.display())),
        }
    }
    Err(HarnessError::Python {
        path: PathBuf::from("builtin:PDController"),
        reason: format!(
            "no Python with pythonfmu could build it (set ROTORSIM_PYTHON to the venv's python, e.g. .venv/bin/python); tried {}",
            tried.join("; ")
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_scenarios_parse_and_say_section_4() {
        for (name, _) in SCENARIOS {
            let s = scenario(name).unwrap();
            assert_eq!(s.name, name);
            assert_eq!(s.file.experiment.step, 1e-3);
            assert_eq!(s.file.experiment.stop_time, 5.0);
            assert_eq!(s.file.fmus[0].file, "builtin:RotorContact");
        }
        let fwd = scenario("paper-forward").unwrap().file;
        let bwd = scenario("paper-backward").unwrap().file;
        assert_eq!(fwd.fmus[0].parameters["mu"].as_float(), Some(0.2));
        assert_eq!(bwd.fmus[0].parameters["mu"].as_float(), Some(0.5));
        for f in [&fwd, &bwd] {
            assert_eq!(f.fmus[0].parameters["k_s"].as_float(), Some(1.0));
            let kinds: Vec<_> = f.estimators.iter().map(|e| e.kind.as_str()).collect();
            assert_eq!(kinds, ["paper", "stabilised"]);
            assert!(f.estimators.iter().all(|e| e.noise_std == 1e-6));
        }
    }

    #[test]
    fn unknown_scenarios_list_the_builtins() {
        let e = scenario("paper-sideways").unwrap_err().to_string();
        assert!(e.contains("paper-forward, paper-backward, pd-controller"), "{e}");
    }
}
