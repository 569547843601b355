//! Runs of the rotor FMU through the co-simulation harness.
//!
//! The truth is the FMU's (`builtin:RotorContact`, the fine-step truth
//! integrator inside the FMU), never the filter's own model. One FMU run
//! carries many estimator blocks (estimator kinds, model mismatches, noise
//! levels); each block draws its own seeded measurement noise. The
//! harness's summary gives eqs. (44)–(45) (`cosim_harness::analysis`); the
//! contact-interval measures below are computed from its `results.csv`.

use std::path::{Path, PathBuf};

use cosim_harness::{Plan, PlanOptions, RunOptions, Scenario, ScenarioFile, Summary};
use serde::Serialize;

use crate::ValidationError;

/// One estimator of the validation: a name and the harness configurations
/// that realise it, in order of preference (the first the harness accepts
/// is used). `settings` is TOML text of `ekf::EstimatorSettings` fields
/// over the kind's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EstimatorChoice {
    /// Name (CSV column prefix, table row).
    pub name: &'static str,
    /// (harness kind, settings overrides as TOML), preferred first.
    pub realisations: &'static [(&'static str, &'static str)],
}

/// The estimators the validation compares. Adding one is one line here; a
/// kind the harness does not know is reported as unavailable.
pub const ESTIMATORS: &[EstimatorChoice] = &[
    EstimatorChoice {
        name: "paper",
        realisations: &[("paper", "")],
    },
    EstimatorChoice {
        name: "stabilised",
        realisations: &[("stabilised", "")],
    },
    // The constrained EKF (issue 7): the harness kind once it exists, until
    // then the stabilised kind with the P-metric projection and covariance
    // conditioning of the parameter bounds.
    EstimatorChoice {
        name: "constrained",
        realisations: &[
            ("constrained", ""),
            ("stabilised", "bound_enforcement = \"project-covariance\""),
        ],
    },
    EstimatorChoice {
        name: "mhe",
        realisations: &[("mhe", "")],
    },
];

/// An estimator choice after asking the harness.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResolvedEstimator {
    /// The choice's name.
    pub name: String,
    /// The harness kind used, or `None` if no realisation was accepted.
    pub kind: Option<String>,
    /// Settings overrides (TOML text) of the realisation used.
    pub settings: String,
    /// Why it is unavailable (the harness's messages), if it is.
    pub unavailable: Option<String>,
}

impl ResolvedEstimator {
    /// The estimator block of this choice with the given noise and seed.
    pub fn block(&self, name: &str, noise_std: f64, seed: u64) -> Option<Block> {
        let kind = self.kind.clone()?;
        Some(Block {
            name: name.to_owned(),
            kind,
            settings: toml::from_str(&self.settings).expect("settings were parsed when resolved"),
            noise_std,
            seed,
            model: None,
        })
    }
}

/// One `[[estimator]]` block of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Block name (letters, digits, `_`, `-`).
    pub name: String,
    /// Harness kind.
    pub kind: String,
    /// `ekf::EstimatorSettings` overrides.
    pub settings: toml::Table,
    /// Measurement noise σ in m (also the estimator's σ_r).
    pub noise_std: f64,
    /// Noise seed.
    pub seed: u64,
    /// The estimator's own rotor model, if it differs from the FMU's.
    pub model: Option<rotor_model::RotorConfig>,
}

impl Block {
    fn to_toml(&self) -> toml::Table {
        let mut t = toml::Table::new();
        t.insert("name".into(), self.name.clone().into());
        t.insert("kind".into(), self.kind.clone().into());
        t.insert("noise_std".into(), self.noise_std.into());
        t.insert("seed".into(), toml::Value::Integer(self.seed as i64));
        if !self.settings.is_empty() {
            t.insert("settings".into(), toml::Value::Table(self.settings.clone()));
        }
        if let Some(m) = &self.model {
            let table: toml::Table = toml::from_str(&m.to_toml_string()).expect("a RotorConfig round-trips");
            t.insert("model".into(), toml::Value::Table(table));
        }
        t
    }
}

/// The rotor FMU's scenario parameters: Section 4's run-up with the given
/// μ and k_s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunUp {
    /// Short name: `forward` or `backward` for Section 4's two.
    pub name: &'static str,
    /// Friction coefficient of the FMU.
    pub mu: f64,
    /// Stiffness prefactor of the FMU.
    pub k_s: f64,
    /// Stop time in s (Section 4: 5).
    pub duration: f64,
}

/// Section 4's two scenarios: μ = 0.2 (forward whirl in the paper) and
/// μ = 0.5 (backward whirl in the paper), k_s = 1, 5 s.
pub const SECTION_4: [RunUp; 2] = [
    RunUp {
        name: "forward",
        mu: 0.2,
        k_s: 1.0,
        duration: 5.0,
    },
    RunUp {
        name: "backward",
        mu: 0.5,
        k_s: 1.0,
        duration: 5.0,
    },
];

/// Section 4's sampling time t_s (the communication step), s.
pub const SAMPLE_TIME: f64 = 1e-3;

/// Section 4's measurement noise σ_r = 1e-3 mm, in m.
pub const SIGMA_R: f64 = 1e-6;

/// The harness scenario of `run_up` with `blocks`, no harness plots.
pub fn scenario(run_up: &RunUp, blocks: &[Block]) -> Result<Scenario, ValidationError> {
    let mut root = toml::Table::new();
    root.insert(
        "description".into(),
        format!(
            "validation: run-up of eq. (43) with mu = {}, k_s = {}, {} estimator blocks",
            run_up.mu,
            run_up.k_s,
            blocks.len()
        )
        .into(),
    );
    let mut exp = toml::Table::new();
    exp.insert("start_time".into(), 0.0.into());
    exp.insert("stop_time".into(), run_up.duration.into());
    exp.insert("step".into(), SAMPLE_TIME.into());
    exp.insert("algorithm".into(), "gauss-seidel".into());
    root.insert("experiment".into(), toml::Value::Table(exp));
    let mut fmu = toml::Table::new();
    fmu.insert("name".into(), "rotor".into());
    fmu.insert("file".into(), "builtin:RotorContact".into());
    let mut params = toml::Table::new();
    params.insert("mu".into(), run_up.mu.into());
    params.insert("k_s".into(), run_up.k_s.into());
    fmu.insert("parameters".into(), toml::Value::Table(params));
    root.insert("fmu".into(), toml::Value::Array(vec![toml::Value::Table(fmu)]));
    root.insert(
        "estimator".into(),
        toml::Value::Array(blocks.iter().map(|b| toml::Value::Table(b.to_toml())).collect()),
    );
    let mut analysis = toml::Table::new();
    analysis.insert("plots".into(), false.into());
    root.insert("analysis".into(), toml::Value::Table(analysis));
    let text = toml::to_string(&root).expect("a TOML table serialises");
    let file = ScenarioFile::from_toml_str(&text, Path::new("validation"))?;
    Ok(Scenario {
        name: format!("validation-{}", run_up.name),
        source: None,
        base_dir: std::env::current_dir().unwrap_or_default(),
        file,
    })
}

/// Asks the harness which realisation of each choice it accepts: a plan
/// with that one block is built (scenario parsing, estimator settings,
/// estimator construction), nothing is run.
pub fn resolve_estimators(choices: &[EstimatorChoice]) -> Vec<ResolvedEstimator> {
    let probe = RunUp {
        name: "probe",
        mu: 0.2,
        k_s: 1.0,
        duration: 0.01,
    };
    choices
        .iter()
        .map(|c| {
            let mut reasons = Vec::new();
            for (kind, settings) in c.realisations {
                let parsed: Result<toml::Table, _> = toml::from_str(settings);
                let outcome = match parsed {
                    Err(e) => Err(format!("settings `{settings}`: {e}")),
                    Ok(settings_table) => {
                        let block = Block {
                            name: c.name.to_owned(),
                            kind: (*kind).to_owned(),
                            settings: settings_table,
                            noise_std: SIGMA_R,
                            seed: 1,
                            model: None,
                        };
                        scenario(&probe, &[block])
                            .and_then(|s| Plan::new(s, &PlanOptions::default()).map_err(ValidationError::from))
                            .map(|_| ())
                            .map_err(|e| e.to_string())
                    }
                };
                match outcome {
                    Ok(()) => {
                        return ResolvedEstimator {
                            name: c.name.to_owned(),
                            kind: Some((*kind).to_owned()),
                            settings: (*settings).to_owned(),
                            unavailable: None,
                        };
                    }
                    Err(e) => reasons.push(format!("kind `{kind}`: {}", one_line(&e))),
                }
            }
            ResolvedEstimator {
                name: c.name.to_owned(),
                kind: None,
                settings: String::new(),
                unavailable: Some(reasons.join("; ")),
            }
        })
        .collect()
}

/// The message on one line (TOML errors span several), at most 200 characters.
fn one_line(s: &str) -> String {
    let l = s
        .lines()
        .map(str::trim)
        .filter(|l| {
            let gutter = l
                .split_once('|')
                .is_some_and(|(a, _)| a.trim().chars().all(|c| c.is_ascii_digit()));
            !l.is_empty() && !gutter && !l.chars().all(|c| c == '^' || c == ' ')
        })
        .collect::<Vec<_>>()
        .join(" ");
    let l = l.as_str();
    if l.len() > 200 {
        format!("{}…", &l[..l.char_indices().nth(200).map_or(l.len(), |(i, _)| i)])
    } else {
        l.to_owned()
    }
}

/// A completed FMU run: the harness's summary and its `results.csv`.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Folder of the run.
    pub dir: PathBuf,
    /// The harness's `summary.json`.
    pub summary: Summary,
    /// `results.csv`.
    pub table: ResultsTable,
}

/// Runs `scenario` into `dir` through the harness (Plan → Session → run).
/// `progress` gets the number of steps done since its last call.
pub fn run(scenario: Scenario, dir: &Path, progress: &mut dyn FnMut(u64)) -> Result<RunResult, ValidationError> {
    let session = Plan::new(scenario, &PlanOptions::default())?.start()?;
    let mut last = 0u64;
    let mut cb = |done: u64, _planned: u64| {
        progress(done.saturating_sub(last));
        last = done;
    };
    let summary = session.run(
        dir,
        RunOptions {
            progress: Some(&mut cb),
            no_plots: true,
            ..Default::default()
        },
    )?;
    if summary.outcome != cosim_harness::Outcome::Completed {
        return Err(ValidationError::RunFailed {
            run: dir.display().to_string(),
            reason: format!("{:?}", summary.outcome),
        });
    }
    let table = ResultsTable::read(&Summary::results_csv(dir))?;
    Ok(RunResult {
        dir: dir.to_owned(),
        summary,
        table,
    })
}

/// A numeric CSV with a header row (the harness's `results.csv`), by column.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultsTable {
    /// Where it was read from.
    pub path: PathBuf,
    /// Column names.
    pub names: Vec<String>,
    /// Columns.
    pub columns: Vec<Vec<f64>>,
}

impl ResultsTable {
    /// Reads `path`; every field must parse as f64 (`NaN` and `inf` do).
    pub fn read(path: &Path) -> Result<Self, ValidationError> {
        let text = std::fs::read_to_string(path).map_err(ValidationError::io(path))?;
        Self::parse(&text, path)
    }

    /// Parses CSV text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ValidationError> {
        let mut lines = text.lines();
        let header = lines.next().ok_or_else(|| ValidationError::Csv {
            path: path.to_owned(),
            line: 1,
            reason: "empty file".into(),
        })?;
        let names: Vec<String> = header.split(',').map(str::to_owned).collect();
        let mut columns = vec![Vec::new(); names.len()];
        for (i, line) in lines.enumerate() {
            let mut n = 0;
            for (j, field) in line.split(',').enumerate() {
                let v: f64 = field.parse().map_err(|_| ValidationError::Csv {
                    path: path.to_owned(),
                    line: i + 2,
                    reason: format!("field {} `{field}` is not a number", j + 1),
                })?;
                if j < columns.len() {
                    columns[j].push(v);
                }
                n = j + 1;
            }
            if n != names.len() {
                return Err(ValidationError::Csv {
                    path: path.to_owned(),
                    line: i + 2,
                    reason: format!("{n} fields, the header has {}", names.len()),
                });
            }
        }
        Ok(Self {
            path: path.to_owned(),
            names,
            columns,
        })
    }

    /// The column `name`.
    pub fn column(&self, name: &str) -> Result<&[f64], ValidationError> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
            .ok_or_else(|| ValidationError::MissingColumn {
                path: self.path.clone(),
                column: name.to_owned(),
            })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }
}

/// Measures of one estimator over the contact intervals of the truth, from
/// `results.csv`: Table 2's relative error blows up near zero force, these
/// do not.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ContactMeasures {
    /// RMS of |F̂_c − F_c| (both components) over the samples with Θ = 1, N.
    pub rms_error_n: f64,
    /// RMS of |F_c| over the same samples, N (the scale of the error).
    pub rms_force_n: f64,
    /// Estimated first contact minus the true first contact, ms (negative:
    /// the estimate flags contact early). `NaN` if either never touches.
    pub first_contact_delay_ms: f64,
    /// Median over the true contact intervals of the delay from the interval's
    /// start to the first sample of it with Θ̂ = 1, ms (`NaN`: none detected).
    pub median_onset_delay_ms: f64,
    /// True contact intervals.
    pub intervals: usize,
    /// True contact intervals without any Θ̂ = 1 sample.
    pub missed_intervals: usize,
}

/// [`ContactMeasures`] of estimator block `name` in `table`.
pub fn contact_measures(table: &ResultsTable, name: &str) -> Result<ContactMeasures, ValidationError> {
    let t = table.column("time")?;
    let contact = table.column("rotor.contact")?;
    let fy = table.column("rotor.Fc_y")?;
    let fx = table.column("rotor.Fc_x")?;
    let ey = table.column(&format!("{name}.Fc_y"))?;
    let ex = table.column(&format!("{name}.Fc_x"))?;
    let ec = table.column(&format!("{name}.contact"))?;
    let (mut se, mut sf, mut n) = (0.0, 0.0, 0usize);
    let mut intervals = 0;
    let mut missed = 0;
    let mut onset_delays = Vec::new();
    let mut k = 1; // row 0 is t0, before any estimator step
    while k < t.len() {
        if contact[k] != 0.0 {
            n += 1;
            se += (ey[k] - fy[k]).powi(2) + (ex[k] - fx[k]).powi(2);
            sf += fy[k].powi(2) + fx[k].powi(2);
            if contact[k - 1] == 0.0 || k == 1 {
                intervals += 1;
                let mut j = k;
                while j < t.len() && contact[j] != 0.0 && ec[j] == 0.0 {
                    j += 1;
                }
                if j < t.len() && contact[j] != 0.0 {
                    onset_delays.push((t[j] - t[k]) * 1e3);
                } else {
                    missed += 1;
                }
            }
        }
        k += 1;
    }
    let first = |c: &[f64]| (1..t.len()).find(|&k| c[k] != 0.0).map(|k| t[k]);
    let first_contact_delay_ms = match (first(contact), first(ec)) {
        (Some(a), Some(b)) => (b - a) * 1e3,
        _ => f64::NAN,
    };
    let rms = |s: f64| if n == 0 { f64::NAN } else { (s / n as f64).sqrt() };
    Ok(ContactMeasures {
        rms_error_n: rms(se),
        rms_force_n: rms(sf),
        first_contact_delay_ms,
        median_onset_delay_ms: cosim_harness::analysis::median(&onset_delays).unwrap_or(f64::NAN),
        intervals,
        missed_intervals: missed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(rows: &[[f64; 8]]) -> ResultsTable {
        let mut text = String::from("time,rotor.contact,rotor.Fc_y,rotor.Fc_x,e.Fc_y,e.Fc_x,e.contact,rotor.d5\n");
        for r in rows {
            text.push_str(&r.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","));
            text.push('\n');
        }
        ResultsTable::parse(&text, Path::new("t.csv")).unwrap()
    }

    #[test]
    fn contact_measures_by_hand() {
        // Two true intervals: rows 2–3 (detected at row 3, 1 ms late) and
        // row 5 (missed). Errors: row 2: (3,4) → 25, row 3: 0, row 5: (0,1) → 1.
        let t = table(&[
            [0.000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.002, 1.0, 10.0, 0.0, 13.0, 4.0, 0.0, 0.0],
            [0.003, 1.0, 10.0, 0.0, 10.0, 0.0, 1.0, 0.0],
            [0.004, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            [0.005, 1.0, 0.0, 5.0, 0.0, 6.0, 0.0, 0.0],
        ]);
        let m = contact_measures(&t, "e").unwrap();
        assert_eq!((m.intervals, m.missed_intervals), (2, 1));
        assert!((m.rms_error_n - (26.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((m.rms_force_n - (225.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((m.first_contact_delay_ms - 1.0).abs() < 1e-9);
        assert!((m.median_onset_delay_ms - 1.0).abs() < 1e-9);
    }

    #[test]
    fn csv_errors_name_the_line() {
        let e = ResultsTable::parse("a,b\n1,2\n3,x\n", Path::new("r.csv")).unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
        let e = ResultsTable::parse("a,b\n1\n", Path::new("r.csv")).unwrap_err();
        assert!(e.to_string().contains("1 fields"), "{e}");
        let t = ResultsTable::parse("a,b\n1,NaN\n", Path::new("r.csv")).unwrap();
        assert!(t.column("b").unwrap()[0].is_nan());
        assert!(t.column("c").is_err());
    }

    #[test]
    fn the_estimator_list_names_each_choice_once() {
        let mut names: Vec<_> = ESTIMATORS.iter().map(|c| c.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), ESTIMATORS.len());
        for c in ESTIMATORS {
            assert!(!c.realisations.is_empty());
            for (_, s) in c.realisations {
                assert!(toml::from_str::<toml::Table>(s).is_ok(), "{s}");
            }
        }
    }
}
