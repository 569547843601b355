//! Importing FMI 2.0 Co-Simulation FMUs through the `fmi` crate 0.8.
//!
//! [`Fmu::load`] unpacks the archive into a temporary folder
//! ([`Fmu::load_cached`]: links its verified entry in the unpack cache,
//! [`crate::cache`]), reads the
//! model description (with a tolerant reader, see [`description`]), checks
//! that there is a Co-Simulation interface and a linux64 binary, loads
//! libpython first if the FMU was made by pythonfmu ([`python`]), and hands
//! a sanitised copy of the description to `fmi::fmi2::import::Fmi2Import`.
//! [`Fmu::instantiate`] makes a [`Slave`]. Each slave holds the import (and
//! so the unpacked folder) alive until the slave is dropped; the folder is
//! deleted when the last of the `Fmu` and its slaves is gone.
//!
//! The instances themselves run on the `fmi` crate's raw bindings with the
//! harness's own callbacks (the private module `raw`: a NULL-safe logger,
//! see there why).
//! FMU log messages are captured ([`logs`]) and quoted in every error and
//! failure report.

pub mod description;
pub mod logs;
pub mod python;
mod raw;

use std::collections::HashMap;
use std::ffi::CString;
use std::fs::File;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fmi::fmi2::import::Fmi2Import;
use fmi::traits::FmiImport as _;
use fmu_export::fmi2::Status;
use fmu_export::fmi2::model_description::{BaseType, Causality, ScalarVariable, VariableType};

pub use description::Description;

use crate::HarnessError;

/// A loaded FMU: its unpacked folder, its model description, its import.
pub struct Fmu {
    path: PathBuf,
    description: Description,
    by_name: HashMap<String, usize>,
    import: Arc<Fmi2Import>,
    /// The shared libraries of an FMU that needs libpython (its own binary,
    /// those of FMUs it holds), whose pythonfmu state is released at exit
    /// ([`python::finalize_at_exit`]); empty for other FMUs.
    python_libraries: Vec<PathBuf>,
}

impl std::fmt::Debug for Fmu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fmu")
            .field("path", &self.path)
            .field("model", &self.description.model.model_name)
            .finish()
    }
}

impl Fmu {
    /// Unpacks and checks the FMU at `path` (see the module docs).
    pub fn load(path: &Path) -> Result<Fmu, HarnessError> {
        Self::load_from(path, false)
    }

    /// As [`Fmu::load`], from the unpack cache ([`crate::cache`]) if it is
    /// on: for an FMU loaded run after run (the harness uses it for
    /// `builtin:RotorContact`, however provided), not for one-off FMUs,
    /// which would only fill the cache.
    pub fn load_cached(path: &Path) -> Result<Fmu, HarnessError> {
        Self::load_from(path, true)
    }

    fn load_from(path: &Path, use_cache: bool) -> Result<Fmu, HarnessError> {
        let path = path.to_owned();
        if !path.is_file() {
            return Err(HarnessError::MissingFmu { path });
        }
        let file = File::open(&path).map_err(HarnessError::io(&path))?;
        let mut zip = zip::ZipArchive::new(file).map_err(|e| HarnessError::NotAZip {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let names: Vec<String> = zip
            .file_names()
            .map(|n| {
                n.map(|n| n.into_owned())
                    .unwrap_or_else(|e| format!("<unreadable name: {e}>"))
            })
            .collect();
        if !names.iter().any(|n| n == "modelDescription.xml") {
            return Err(HarnessError::NoModelDescription {
                path,
                found: listing(names.iter().map(String::as_str)),
            });
        }
        // From the unpack cache (crate::cache) if it is on and works, else
        // into a fresh temporary folder.
        let cached = use_cache.then(crate::cache::root).flatten().and_then(|r| {
            let entry = crate::cache::unpacked(&mut zip, &r.join("unpacked")).ok()?;
            Some((entry.link().ok()?, entry.py_initialize))
        });
        let (dir, py_initialize) = match cached {
            Some((dir, py)) => (dir, Some(py)),
            None => {
                let dir = tempfile::Builder::new()
                    .prefix("rotorsim-fmu-")
                    .tempdir()
                    .map_err(HarnessError::io(std::env::temp_dir()))?;
                zip.extract(dir.path()).map_err(|e| HarnessError::NotAZip {
                    path: path.clone(),
                    reason: format!("cannot unpack it: {e}"),
                })?;
                (dir, None)
            }
        };
        let md_path = dir.path().join("modelDescription.xml");
        let bytes = std::fs::read(&md_path).map_err(HarnessError::io(&md_path))?;
        let xml = String::from_utf8(bytes).map_err(|e| HarnessError::BadModelDescription {
            path: path.clone(),
            reason: format!("not UTF-8: {e}"),
        })?;
        let description = description::read(&xml).map_err(|reason| {
            if reason == description::NO_COSIM {
                HarnessError::NotCoSimulation { path: path.clone() }
            } else {
                HarnessError::BadModelDescription {
                    path: path.clone(),
                    reason,
                }
            }
        })?;
        let identifier = description.model.co_simulation.model_identifier.clone();
        let library = dir
            .path()
            .join("binaries")
            .join("linux64")
            .join(format!("{identifier}.so"));
        if !library.is_file() {
            return Err(HarnessError::NoBinary {
                path,
                identifier,
                found: listing(names.iter().map(String::as_str).filter(|n| n.starts_with("binaries/"))),
            });
        }
        let needs_libpython = match py_initialize {
            Some(py) => py || python::made_by_pythonfmu(description.generation_tool.as_deref()),
            None => python::needs_libpython(description.generation_tool.as_deref(), dir.path()),
        };
        let mut python_libraries = Vec::new();
        if needs_libpython {
            python::ensure_libpython().map_err(|reason| HarnessError::Python {
                path: path.clone(),
                reason,
            })?;
            python_libraries = python::shared_libraries(dir.path(), 0);
        }
        let clean = description::sanitise(&xml).map_err(|reason| HarnessError::BadModelDescription {
            path: path.clone(),
            reason,
        })?;
        let import = Fmi2Import::new(dir, &clean).map_err(|e| HarnessError::BadModelDescription {
            path: path.clone(),
            reason: format!("the fmi crate rejects it: {e}"),
        })?;
        let by_name = description
            .model
            .variables
            .iter()
            .enumerate()
            .map(|(i, v)| (v.name.clone(), i))
            .collect();
        Ok(Fmu {
            path,
            description,
            by_name,
            import: Arc::new(import),
            python_libraries,
        })
    }

    /// The file this FMU was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The model description.
    pub fn description(&self) -> &Description {
        &self.description
    }

    /// The folder the FMU was unpacked into (deleted when the `Fmu` and all
    /// its slaves are dropped).
    pub fn unpacked(&self) -> &Path {
        self.import.archive_path()
    }

    /// The variable called `name`.
    pub fn variable(&self, name: &str) -> Option<&ScalarVariable> {
        self.by_name.get(name).map(|&i| &self.description.model.variables[i])
    }

    /// The name closest to `name` (for "did you mean" hints).
    pub fn closest_name(&self, name: &str) -> Option<&str> {
        self.description
            .model
            .variables
            .iter()
            .map(|v| {
                (
                    edit_distance(&v.name.to_lowercase(), &name.to_lowercase()),
                    v.name.as_str(),
                )
            })
            .filter(|(d, _)| *d <= 3)
            .min_by_key(|(d, _)| *d)
            .map(|(_, n)| n)
    }

    /// Instantiates the FMU for Co-Simulation as `name`.
    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Slave, HarnessError> {
        if name.is_empty() || name.contains('\0') {
            return Err(HarnessError::setting(
                "name",
                format!("{name:?}"),
                "a non-empty instance name without NUL",
            ));
        }
        let identifier = &self.description.model.co_simulation.model_identifier;
        let binding = catch_unwind(AssertUnwindSafe(|| self.import.binding(identifier)))
            .map_err(|_| "the fmi crate panicked while loading the binary".to_owned())
            .and_then(|r| r.map_err(|e| e.to_string()))
            .map_err(|reason| HarnessError::LoadLibrary {
                path: self.path.clone(),
                reason,
            })?;
        let mark = logs::mark();
        let uri = self.import.canonical_resource_path_string();
        let raw = raw::RawInstance::instantiate(binding, name, &self.description.model.guid, &uri, logging_on);
        // After the libraries were loaded, and whether or not the instance
        // was made (pythonfmu makes its state before the instance).
        python::finalize_at_exit(&self.python_libraries);
        let raw = raw.map_err(|reason| HarnessError::Instantiate {
            instance: name.to_owned(),
            path: self.path.clone(),
            messages: format!("{reason}; {}", logs::summary_since(name, mark)),
        })?;
        Ok(Slave {
            raw,
            import: Arc::clone(&self.import),
            name: name.to_owned(),
        })
    }
}

/// A value of one of FMI 2.0's types.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

impl Value {
    /// The base type.
    pub fn base_type(&self) -> BaseType {
        match self {
            Value::Real(_) => BaseType::Real,
            Value::Integer(_) => BaseType::Integer,
            Value::Boolean(_) => BaseType::Boolean,
            Value::String(_) => BaseType::String,
        }
    }

    /// As a number for CSV output: booleans as 0/1, strings as NaN.
    pub fn as_f64(&self) -> f64 {
        match self {
            Value::Real(x) => *x,
            Value::Integer(i) => f64::from(*i),
            Value::Boolean(b) => f64::from(u8::from(*b)),
            Value::String(_) => f64::NAN,
        }
    }
}

/// A failed FMU call: which function, the status, what the FMU logged.
#[derive(Debug, Clone, PartialEq)]
pub struct CallFailure {
    /// The instance name.
    pub instance: String,
    /// The C function, for example `"fmi2DoStep"`.
    pub function: &'static str,
    /// What it returned (fmi2Discard, fmi2Error, fmi2Fatal or fmi2Pending).
    pub status: Status,
    /// The FMU's log messages during the call, as one line.
    pub messages: String,
}

impl CallFailure {
    /// As a set-up error.
    pub fn into_error(self) -> HarnessError {
        HarnessError::FmuCall {
            instance: self.instance,
            function: self.function,
            status: self.status.name().to_owned(),
            messages: self.messages,
        }
    }
}

/// One instance of an FMU, with the import it came from.
///
/// Field order matters: the instance is freed (`fmi2FreeInstance`) before
/// the import (and with it the unpacked binary) can go.
pub struct Slave {
    raw: raw::RawInstance,
    import: Arc<Fmi2Import>,
    name: String,
}

impl std::fmt::Debug for Slave {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slave")
            .field("name", &self.name)
            .field("unpacked", &self.import.archive_path())
            .finish()
    }
}

impl Slave {
    /// The instance name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Runs one FMU call: OK and Warning pass; anything else, or a status
    /// outside FMI 2.0's six, is a failure with the FMU's messages.
    fn call(
        &mut self,
        function: &'static str,
        f: impl FnOnce(&mut raw::RawInstance) -> raw::RawStatus,
    ) -> Result<(), CallFailure> {
        let mark = logs::mark();
        let fail = |status: Status, prefix: String, name: &str| CallFailure {
            instance: name.to_owned(),
            function,
            status,
            messages: format!("{prefix}{}", logs::summary_since(name, mark)),
        };
        match catch_unwind(AssertUnwindSafe(|| f(&mut self.raw))) {
            Ok(Ok(Status::fmi2OK | Status::fmi2Warning)) => Ok(()),
            Ok(Ok(status)) => Err(fail(status, String::new(), &self.name)),
            Ok(Err(v)) => Err(fail(
                Status::fmi2Fatal,
                format!("it returned {v}, which is not an fmi2Status; "),
                &self.name,
            )),
            Err(_) => Err(fail(Status::fmi2Fatal, "the call panicked; ".to_owned(), &self.name)),
        }
    }

    /// `fmi2SetupExperiment` + `fmi2EnterInitializationMode`.
    pub fn enter_initialization(&mut self, start: f64, stop: Option<f64>) -> Result<(), CallFailure> {
        self.call("fmi2SetupExperiment", |i| i.setup_experiment(start, stop))?;
        self.call("fmi2EnterInitializationMode", |i| i.enter_initialization_mode())
    }

    /// `fmi2ExitInitializationMode`.
    pub fn exit_initialization(&mut self) -> Result<(), CallFailure> {
        self.call("fmi2ExitInitializationMode", |i| i.exit_initialization_mode())
    }

    /// `fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)`.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), CallFailure> {
        self.call("fmi2DoStep", |i| i.do_step(t, h))
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) -> Result<(), CallFailure> {
        self.call("fmi2Terminate", |i| i.terminate())
    }

    /// `fmi2GetReal` of several variables.
    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), CallFailure> {
        self.call("fmi2GetReal", |i| i.get_real(vrs, out))
    }

    /// `fmi2SetReal` of several variables.
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), CallFailure> {
        self.call("fmi2SetReal", |i| i.set_real(vrs, values))
    }

    /// `fmi2GetInteger`.
    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), CallFailure> {
        self.call("fmi2GetInteger", |i| i.get_integer(vrs, out))
    }

    /// `fmi2SetInteger`.
    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), CallFailure> {
        self.call("fmi2SetInteger", |i| i.set_integer(vrs, values))
    }

    /// `fmi2GetBoolean`.
    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [bool]) -> Result<(), CallFailure> {
        // The master reads the Booleans at every step: a few of them go
        // through a buffer on the stack rather than a new Vec each time.
        let mut small = [0; 16];
        let mut large = Vec::new();
        let raw: &mut [i32] = if vrs.len() <= small.len() {
            &mut small[..vrs.len()]
        } else {
            large.resize(vrs.len(), 0);
            &mut large
        };
        self.call("fmi2GetBoolean", |i| i.get_boolean(vrs, &mut *raw))?;
        for (o, r) in out.iter_mut().zip(raw.iter()) {
            *o = *r != 0;
        }
        Ok(())
    }

    /// `fmi2SetBoolean`.
    pub fn set_boolean(&mut self, vrs: &[u32], values: &[bool]) -> Result<(), CallFailure> {
        let raw: Vec<i32> = values.iter().map(|&b| i32::from(b)).collect();
        self.call("fmi2SetBoolean", |i| i.set_boolean(vrs, &raw))
    }

    /// Reads one value of any type.
    pub fn get(&mut self, vr: u32, ty: BaseType) -> Result<Value, CallFailure> {
        Ok(match ty {
            BaseType::Real => {
                let mut v = [0.0];
                self.get_real(&[vr], &mut v)?;
                Value::Real(v[0])
            }
            BaseType::Integer => {
                let mut v = [0];
                self.get_integer(&[vr], &mut v)?;
                Value::Integer(v[0])
            }
            BaseType::Boolean => {
                let mut v = [false];
                self.get_boolean(&[vr], &mut v)?;
                Value::Boolean(v[0])
            }
            BaseType::String => {
                let mut out = None;
                self.call("fmi2GetString", |i| {
                    let (s, v) = i.get_string(vr);
                    out = v;
                    s
                })?;
                Value::String(out.unwrap_or_default())
            }
        })
    }

    /// Writes one value of any type.
    pub fn set(&mut self, vr: u32, value: &Value) -> Result<(), CallFailure> {
        match value {
            Value::Real(x) => self.set_real(&[vr], &[*x]),
            Value::Integer(i) => self.set_integer(&[vr], &[*i]),
            Value::Boolean(b) => self.set_boolean(&[vr], &[*b]),
            Value::String(s) => {
                let c = CString::new(s.as_str()).map_err(|_| CallFailure {
                    instance: self.name.clone(),
                    function: "fmi2SetString",
                    status: Status::fmi2Error,
                    messages: "the string holds a NUL character".to_owned(),
                })?;
                self.call("fmi2SetString", |i| i.set_string(vr, &c))
            }
        }
    }
}

/// Whether a variable is something the master may write before
/// initialisation: a parameter, an input, or a variable with an exact or
/// approximate start value (FMI 2.0 §4.2.4, state "instantiated").
pub fn settable_before_init(v: &ScalarVariable) -> bool {
    v.settable_in(fmu_export::fmi2::SlaveState::Instantiated)
}

/// The base type of a variable.
pub fn base_type(v: &ScalarVariable) -> BaseType {
    v.ty.base_type()
}

/// Whether a variable is an output in the sense of connections: causality
/// output (or local/independent ones, which FMI 2.0 also lets a master
/// read, are excluded on purpose: only declared outputs are connected).
pub fn is_output(v: &ScalarVariable) -> bool {
    v.causality == Causality::Output
}

/// A type's name as in the XML.
pub fn type_name(t: BaseType) -> &'static str {
    match t {
        BaseType::Real => "Real",
        BaseType::Integer => "Integer",
        BaseType::Boolean => "Boolean",
        BaseType::String => "String",
    }
}

/// The start value written in the description, if any.
pub fn start_value(v: &ScalarVariable) -> Option<Value> {
    match &v.ty {
        VariableType::Real { start, .. } => start.map(Value::Real),
        VariableType::Integer { start, .. } => start.map(Value::Integer),
        VariableType::Boolean { start } => start.map(Value::Boolean),
        VariableType::String { start } => start.clone().map(Value::String),
    }
}

/// "a, b, c" of at most 12 names, with "…" after.
fn listing<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let all: Vec<&str> = names.collect();
    if all.is_empty() {
        return "nothing".to_owned();
    }
    let mut s = all.iter().take(12).copied().collect::<Vec<_>>().join(", ");
    if all.len() > 12 {
        s.push_str(&format!(", … ({} entries)", all.len()));
    }
    s
}

/// Levenshtein distance (for "did you mean").
pub(crate) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb)).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_edits() {
        assert_eq!(edit_distance("mu", "mu"), 0);
        assert_eq!(edit_distance("F_ext_y", "F_ext_x"), 1);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
    }

    #[test]
    fn listing_is_short() {
        assert_eq!(listing(std::iter::empty()), "nothing");
        let many: Vec<String> = (0..20).map(|i| format!("f{i}")).collect();
        let s = listing(many.iter().map(String::as_str));
        assert!(s.ends_with("… (20 entries)"), "{s}");
    }
}
