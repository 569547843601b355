//! Scenario files: what to co-simulate, as TOML.
//!
//! ```toml
//! description = "forward whirl, Section 4"
//!
//! [experiment]
//! start_time = 0.0          # s (default: 0)
//! stop_time = 5.0           # s, > start_time (default: 5, Section 4)
//! step = 1e-3               # communication step in s, > 0 (default: 1e-3, Section 4's t_s)
//! algorithm = "gauss-seidel" # or "jacobi" (default: gauss-seidel)
//!
//! [[fmu]]
//! name = "rotor"
//! file = "builtin:RotorContact"   # or a path, relative to the scenario file
//! parameters = { mu = 0.2, k_s = 1.0 }   # causality parameter, set before initialisation
//! start = { F_ext_y = 0.0 }              # start values of inputs and other settable variables
//! logging = false                        # the FMU's loggingOn (errors are always logged)
//!
//! [[connection]]
//! from = "controller.F_y"   # an output
//! to = "rotor.F_ext_y"      # an input of the same type
//!
//! [[estimator]]
//! name = "stabilised"
//! kind = "stabilised"       # or "paper", "constrained", "mhe" (see `EstimatorKind`)
//! rotor = "rotor"           # the FMU instance whose truth it is compared with
//! measurements = ["rotor.y2", "rotor.x2", "rotor.y8", "rotor.x8"]  # (default: these of `rotor`)
//! noise_std = 1e-6          # σ of the Gaussian noise added to each measurement, m, ≥ 0 (default: 1e-6, Section 4)
//! seed = 1                  # noise seed (ChaCha8) (default: 1)
//! settings = { substeps = 10 }  # ekf::EstimatorSettings fields over the kind's values
//!                               # (kind "mhe": also a table `mhe` of ekf::MheSettings fields,
//!                               #  e.g. settings = { mhe = { window = 10, force_substeps = 4 } })
//!
//! [record]
//! variables = ["rotor.y5", "rotor.x5"]  # (default: every output of every FMU)
//! estimates = true                      # the estimators' columns (default: true)
//! measurements = false                  # the noisy measurements (default: false)
//!
//! [analysis]
//! rotor = "rotor"   # instance whose whirl, contact and forces go into summary.json and the plots
//!                   # (default: the one RotorContact instance, if there is exactly one)
//! plots = true      # (default: true)
//! ```
//!
//! Every table rejects unknown keys. [`ScenarioFile::validate`] checks the
//! values and names the field, the value and what is allowed; names of
//! instances and variables are checked when the FMUs are loaded
//! ([`crate::Plan::new`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::HarnessError;

/// The master algorithm of a fixed-step co-simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// Sequential: each FMU in the order of the file gets its inputs from
    /// the outputs as they are *now* (already at t_{k+1} for the FMUs
    /// stepped before it), then steps.
    #[default]
    GaussSeidel,
    /// Parallel: all inputs are set from the outputs at t_k, then every FMU
    /// steps (FMPy's container_fmu does the same).
    Jacobi,
}

impl Algorithm {
    /// "gauss-seidel" or "jacobi".
    pub fn as_str(self) -> &'static str {
        match self {
            Self::GaussSeidel => "gauss-seidel",
            Self::Jacobi => "jacobi",
        }
    }
}

/// `[experiment]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Experiment {
    /// Start time in s, finite (default: 0).
    pub start_time: f64,
    /// Stop time in s, finite, > `start_time` (default: 5, Section 4).
    pub stop_time: f64,
    /// Communication step in s, finite, > 0, at most `stop_time −
    /// start_time` (default: 1e-3, Section 4's sampling time t_s).
    pub step: f64,
    /// Master algorithm (default: gauss-seidel).
    pub algorithm: Algorithm,
}

impl Default for Experiment {
    fn default() -> Self {
        Self {
            start_time: 0.0,
            stop_time: 5.0,
            step: 1e-3,
            algorithm: Algorithm::GaussSeidel,
        }
    }
}

/// `[[fmu]]`: one FMU instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FmuSpec {
    /// Instance name, unique among instances and estimators: letters,
    /// digits, `_` and `-`.
    pub name: String,
    /// The FMU: a path (relative to the scenario file's folder) or
    /// `builtin:RotorContact` for this workspace's rotor FMU.
    pub file: String,
    /// Values of variables with causality parameter, set before
    /// initialisation (default: none).
    #[serde(default)]
    pub parameters: BTreeMap<String, toml::Value>,
    /// Start values of inputs and other variables that may be set before
    /// initialisation (default: none).
    #[serde(default)]
    pub start: BTreeMap<String, toml::Value>,
    /// The FMU's `loggingOn` (default: false; errors are logged anyway).
    #[serde(default)]
    pub logging: bool,
}

/// `[[connection]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConnectionSpec {
    /// `instance.variable`, an output.
    pub from: String,
    /// `instance.variable`, an input of the same type.
    pub to: String,
}

/// The estimator configurations of `ekf`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    /// `ekf::EstimatorSettings::paper()`: Section 4 as printed.
    Paper,
    /// `ekf::EstimatorSettings::stabilised()`: the project's estimator.
    Stabilised,
    /// `stabilised` with `bound_enforcement = "project"`: the P-metric
    /// projection of k_s, μ onto their bounds (ekf's constrained EKF,
    /// issue 7) instead of the clamp.
    Constrained,
    /// `ekf::MovingHorizonEstimator` (issue 7): the window QP with contact
    /// forces as decision variables, on a `stabilised` arrival EKF; the
    /// window's settings in `settings.mhe` (`ekf::MheSettings`).
    Mhe,
}

impl EstimatorKind {
    /// "paper", "stabilised", "constrained" or "mhe".
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Stabilised => "stabilised",
            Self::Constrained => "constrained",
            Self::Mhe => "mhe",
        }
    }
}

/// `[[estimator]]`: a contact-force estimator fed by FMU outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorSpec {
    /// Name, unique among instances and estimators; prefixes its CSV
    /// columns and is its key in `summary.json`.
    pub name: String,
    /// Configuration.
    pub kind: EstimatorKind,
    /// The RotorContact instance it observes: its truth (`Fc_y`, `Fc_x`,
    /// `d5`) is what the estimate is compared with, and its parameters give
    /// the estimator's model (default: the one RotorContact instance).
    #[serde(default)]
    pub rotor: Option<String>,
    /// The measured outputs, `instance.variable`, in the estimator's channel
    /// order (default: `y2, x2, y8, x8` of `rotor`, i.e. the sensor nodes of
    /// Section 4).
    #[serde(default)]
    pub measurements: Option<Vec<String>>,
    /// σ of the Gaussian noise added to each measurement, m, finite, ≥ 0;
    /// also the estimator's σ_r unless `settings` sets `sigma_r` (default:
    /// 1e-6 = 1e-3 mm, Section 4).
    #[serde(default = "default_noise")]
    pub noise_std: f64,
    /// Seed of the measurement noise (ChaCha8, one stream per estimator;
    /// equal seeds give equal noise) (default: 1).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Fields of `ekf::EstimatorSettings` that replace the kind's values
    /// (default: none). `sample_time` is always the communication step.
    #[serde(default)]
    pub settings: toml::Table,
    /// The estimator's rotor model as a `rotor_model::RotorConfig` table
    /// (default: the model of `rotor`'s parameters).
    #[serde(default)]
    pub model: Option<toml::Table>,
}

fn default_noise() -> f64 {
    1e-6
}
fn default_seed() -> u64 {
    1
}

/// `[record]`: what goes into the CSV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSpec {
    /// `instance.variable` names (Real, Integer or Boolean) (default: every
    /// output of every FMU, in the order of the FMUs and their variables).
    pub variables: Option<Vec<String>>,
    /// The estimators' columns (default: true).
    pub estimates: bool,
    /// The noisy measurements each estimator received (default: false).
    pub measurements: bool,
}

impl Default for RecordSpec {
    fn default() -> Self {
        Self {
            variables: None,
            estimates: true,
            measurements: false,
        }
    }
}

/// `[analysis]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisSpec {
    /// The RotorContact instance analysed (default: the only one).
    pub rotor: Option<String>,
    /// Draw the PNG plots (default: true).
    pub plots: bool,
}

impl Default for AnalysisSpec {
    fn default() -> Self {
        Self {
            rotor: None,
            plots: true,
        }
    }
}

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// What the scenario is (default: empty).
    #[serde(default)]
    pub description: String,
    /// Time grid and algorithm.
    #[serde(default)]
    pub experiment: Experiment,
    /// FMU instances, in Gauss–Seidel order.
    #[serde(default, rename = "fmu")]
    pub fmus: Vec<FmuSpec>,
    /// Connections.
    #[serde(default, rename = "connection")]
    pub connections: Vec<ConnectionSpec>,
    /// Estimators.
    #[serde(default, rename = "estimator")]
    pub estimators: Vec<EstimatorSpec>,
    /// What to record.
    #[serde(default)]
    pub record: RecordSpec,
    /// What to analyse.
    #[serde(default)]
    pub analysis: AnalysisSpec,
}

/// A scenario with the folder its relative paths start from.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Its name: the built-in name or the file stem.
    pub name: String,
    /// The file, if it came from one.
    pub source: Option<PathBuf>,
    /// Folder for relative FMU paths.
    pub base_dir: PathBuf,
    /// The content, validated.
    pub file: ScenarioFile,
}

/// The largest number of communication steps a run may have.
pub const MAX_STEPS: f64 = 1e9;

impl ScenarioFile {
    /// Parses TOML text (`origin` names it in errors) and validates it.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self, HarnessError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| HarnessError::ScenarioParse {
            path: origin.to_owned(),
            reason: e.to_string().trim_end().to_owned(),
        })?;
        file.validate()?;
        Ok(file)
    }

    /// The scenario as TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a scenario serialises")
    }

    /// Checks every value that can be checked without the FMUs.
    pub fn validate(&self) -> Result<(), HarnessError> {
        let e = &self.experiment;
        let finite = "a finite number";
        if !e.start_time.is_finite() {
            return Err(HarnessError::setting("experiment.start_time", e.start_time, finite));
        }
        if !(e.stop_time.is_finite() && e.stop_time > e.start_time) {
            return Err(HarnessError::setting(
                "experiment.stop_time",
                e.stop_time,
                format!("a finite number > start_time = {}", e.start_time),
            ));
        }
        let span = e.stop_time - e.start_time;
        if !(e.step.is_finite() && e.step > 0.0) {
            return Err(HarnessError::setting(
                "experiment.step",
                e.step,
                "a finite number > 0 (seconds)",
            ));
        }
        if e.step > span * (1.0 + 1e-12) {
            return Err(HarnessError::setting(
                "experiment.step",
                e.step,
                format!("at most stop_time − start_time = {span}"),
            ));
        }
        if span / e.step > MAX_STEPS {
            return Err(HarnessError::setting(
                "experiment.step",
                e.step,
                format!("a step that gives at most {MAX_STEPS:e} steps over {span} s"),
            ));
        }
        // The times t_k = start_time + k·step are doubles near
        // max(|start_time|, |stop_time|): a step under 1e-12 of that (about
        // 4,500 of their spacings) could make consecutive t_k equal, a step
        // of length 0 (found by fuzzing, docs/reliability.md).
        let scale = e.start_time.abs().max(e.stop_time.abs());
        if e.step < 1e-12 * scale {
            return Err(HarnessError::setting(
                "experiment.step",
                e.step,
                format!(
                    "at least 1e-12 × max(|start_time|, |stop_time|) = {:e}, so that the times resolve it",
                    1e-12 * scale
                ),
            ));
        }
        if self.fmus.is_empty() {
            return Err(HarnessError::setting("fmu", "[]", "at least one [[fmu]] table"));
        }
        let mut names: Vec<(String, String)> = Vec::new();
        let mut check_name = |field: String, name: &str| -> Result<(), HarnessError> {
            let ok = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !ok {
                return Err(HarnessError::setting(
                    field,
                    format!("\"{name}\""),
                    "a non-empty name of ASCII letters, digits, `_` and `-`",
                ));
            }
            if let Some((_, other)) = names.iter().find(|(n, _)| *n == name) {
                return Err(HarnessError::setting(
                    field,
                    format!("\"{name}\""),
                    format!("a name not used before (`{other}` has it)"),
                ));
            }
            names.push((name.to_owned(), field));
            Ok(())
        };
        for (i, f) in self.fmus.iter().enumerate() {
            check_name(format!("fmu[{i}].name"), &f.name)?;
            if f.file.trim().is_empty() {
                return Err(HarnessError::setting(
                    format!("fmu[{i}].file"),
                    "\"\"",
                    "a path to an .fmu file or `builtin:RotorContact`",
                ));
            }
            if f.file.starts_with("builtin:") && !crate::builtin::BUILTIN_FMUS.contains(&f.file.as_str()) {
                return Err(HarnessError::setting(
                    format!("fmu[{i}].file"),
                    format!("\"{}\"", f.file),
                    format!("a path or one of {}", crate::builtin::BUILTIN_FMUS.join(", ")),
                ));
            }
        }
        for (i, est) in self.estimators.iter().enumerate() {
            check_name(format!("estimator[{i}].name"), &est.name)?;
            if !(est.noise_std.is_finite() && est.noise_std >= 0.0) {
                return Err(HarnessError::setting(
                    format!("estimator[{i}].noise_std"),
                    est.noise_std,
                    "a finite standard deviation ≥ 0 (m)",
                ));
            }
            if est.settings.contains_key("sample_time") {
                return Err(HarnessError::setting(
                    format!("estimator[{i}].settings.sample_time"),
                    est.settings["sample_time"].to_string(),
                    "not settable here: the sample time is the communication step `experiment.step`",
                ));
            }
            if let Some(m) = &est.measurements
                && m.is_empty()
            {
                return Err(HarnessError::setting(
                    format!("estimator[{i}].measurements"),
                    "[]",
                    "at least one `instance.variable`",
                ));
            }
        }
        if !self.estimators.is_empty() && e.start_time != 0.0 {
            return Err(HarnessError::setting(
                "experiment.start_time",
                e.start_time,
                "0 when there are estimators (their model's clock starts at t = 0)",
            ));
        }
        Ok(())
    }

    /// The number of communication steps and the time of step `k`:
    /// `t_k = start + k·step`, the last one clipped to `stop_time`.
    pub fn grid(&self) -> Grid {
        Grid::new(
            self.experiment.start_time,
            self.experiment.stop_time,
            self.experiment.step,
        )
    }
}

/// The fixed communication grid `t_k = t0 + k h`, k = 0..=n, with `t_n =
/// stop` (a last step shorter than h when the span is not a multiple of h
/// within 1e-9 h).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Start time.
    pub start: f64,
    /// Stop time.
    pub stop: f64,
    /// Step.
    pub step: f64,
    /// Number of steps.
    pub steps: u64,
}

impl Grid {
    /// The grid from `start` to `stop` with step `step` (validated values).
    pub fn new(start: f64, stop: f64, step: f64) -> Self {
        let ratio = (stop - start) / step;
        let steps = if (ratio - ratio.round()).abs() <= 1e-9 * ratio.max(1.0) {
            ratio.round()
        } else {
            ratio.ceil()
        };
        Self {
            start,
            stop,
            step,
            steps: steps.max(1.0) as u64,
        }
    }

    /// `t_k`.
    pub fn time(&self, k: u64) -> f64 {
        if k >= self.steps {
            self.stop
        } else {
            self.start + k as f64 * self.step
        }
    }
}

/// Splits `instance.variable` at the first dot.
pub fn split_name(s: &str) -> Option<(&str, &str)> {
    let (a, b) = s.split_once('.')?;
    (!a.is_empty() && !b.is_empty()).then_some((a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ScenarioFile, HarnessError> {
        ScenarioFile::from_toml_str(text, Path::new("test.toml"))
    }

    const MINIMAL: &str = "[[fmu]]\nname = \"rotor\"\nfile = \"builtin:RotorContact\"\n";

    #[test]
    fn defaults_are_section_4() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.experiment, Experiment::default());
        assert_eq!(s.experiment.step, 1e-3);
        assert_eq!(s.experiment.stop_time, 5.0);
        assert_eq!(s.grid().steps, 5000);
        assert_eq!(s.grid().time(5000), 5.0);
        assert_eq!(s.grid().time(1), 1e-3);
        assert!(s.record.estimates && !s.record.measurements && s.analysis.plots);
    }

    #[test]
    fn round_trip_through_toml() {
        let s = parse(&format!(
            "{MINIMAL}parameters = {{ mu = 0.5 }}\n[[estimator]]\nname = \"p\"\nkind = \"paper\"\n"
        ))
        .unwrap();
        let again = parse(&s.to_toml_string()).unwrap();
        assert_eq!(s, again);
        assert_eq!(again.estimators[0].noise_std, 1e-6);
        assert_eq!(again.estimators[0].seed, 1);
    }

    fn message(text: &str) -> String {
        parse(text).unwrap_err().to_string()
    }

    #[test]
    fn bad_steps_are_rejected_with_field_and_value() {
        for (step, shown) in [("nan", "NaN"), ("-1e-3", "-0.001"), ("0.0", "0"), ("inf", "inf")] {
            let m = message(&format!("[experiment]\nstep = {step}\n{MINIMAL}"));
            assert_eq!(
                m,
                format!("invalid setting `experiment.step` = {shown}: a finite number > 0 (seconds)"),
                "{step}"
            );
        }
        let m = message(&format!("[experiment]\nstop_time = -1.0\n{MINIMAL}"));
        assert!(
            m.contains("`experiment.stop_time` = -1") && m.contains("> start_time = 0"),
            "{m}"
        );
        let m = message(&format!("[experiment]\nstep = 10.0\n{MINIMAL}"));
        assert!(m.contains("at most stop_time − start_time = 5"), "{m}");
    }

    #[test]
    fn unknown_keys_and_variants_are_rejected() {
        let m = message(&format!("[experiment]\nstepsize = 1e-3\n{MINIMAL}"));
        assert!(m.contains("unknown field `stepsize`"), "{m}");
        let m = message(&format!("[experiment]\nalgorithm = \"euler\"\n{MINIMAL}"));
        assert!(
            m.contains("euler") && m.contains("gauss-seidel") && m.contains("jacobi"),
            "{m}"
        );
        let m = message(&format!("{MINIMAL}colour = 1\n"));
        assert!(m.contains("unknown field `colour`"), "{m}");
        let m = message(&format!("{MINIMAL}[[estimator]]\nname = \"e\"\nkind = \"magic\"\n"));
        assert!(
            m.contains("magic") && m.contains("paper") && m.contains("stabilised"),
            "{m}"
        );
    }

    #[test]
    fn names_noise_and_builtins_are_checked() {
        let m = message(&format!("{MINIMAL}[[fmu]]\nname = \"rotor\"\nfile = \"x.fmu\"\n"));
        assert!(
            m.contains("`fmu[1].name` = \"rotor\"") && m.contains("`fmu[0].name` has it"),
            "{m}"
        );
        let m = message("[[fmu]]\nname = \"a.b\"\nfile = \"x.fmu\"\n");
        assert!(m.contains("`fmu[0].name` = \"a.b\""), "{m}");
        let m = message("[[fmu]]\nname = \"a\"\nfile = \"builtin:Other\"\n");
        assert!(m.contains("builtin:RotorContact, builtin:PDController"), "{m}");
        let m = message(&format!(
            "{MINIMAL}[[estimator]]\nname = \"e\"\nkind = \"paper\"\nnoise_std = -1.0\n"
        ));
        assert!(m.contains("`estimator[0].noise_std` = -1"), "{m}");
        let m = message(&format!(
            "{MINIMAL}[[estimator]]\nname = \"e\"\nkind = \"paper\"\nsettings = {{ sample_time = 0.01 }}\n"
        ));
        assert!(m.contains("estimator[0].settings.sample_time"), "{m}");
        let m = message("description = \"empty\"\n");
        assert!(m.contains("`fmu`") && m.contains("at least one"), "{m}");
    }

    #[test]
    fn grid_handles_spans_that_are_not_multiples() {
        let g = Grid::new(0.0, 1.0, 0.3);
        assert_eq!(g.steps, 4);
        assert_eq!(g.time(3), 0.8999999999999999);
        assert_eq!(g.time(4), 1.0);
        let g = Grid::new(0.0, 5.0, 1e-3);
        assert_eq!(g.steps, 5000);
        let g = Grid::new(0.0, 0.3, 0.1);
        assert_eq!(g.steps, 3, "0.3/0.1 = 2.9999999999999996 is 3 steps");
    }

    #[test]
    fn split_names() {
        assert_eq!(split_name("rotor.y5"), Some(("rotor", "y5")));
        assert_eq!(split_name("a.b.c"), Some(("a", "b.c")));
        assert_eq!(split_name("rotor"), None);
        assert_eq!(split_name(".y"), None);
    }
}
