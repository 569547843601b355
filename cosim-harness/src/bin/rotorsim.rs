//! `rotorsim`: run co-simulation scenarios of the rotor FMU with the
//! contact-force estimators, estimate offline from measurements, pack the
//! rotor FMU, and inspect any FMI 2.0 FMU.
//!
//! ```text
//! rotorsim run paper-forward --out out/paper-forward
//! rotorsim run my-scenario.toml --out out/mine
//! rotorsim estimate --measurements z.csv --out out/est [--kind paper] [--model rotor.toml]
//! rotorsim pack-fmu [--out RotorContact.fmu]
//! rotorsim info SOME.fmu
//! rotorsim show paper-backward        # a built-in scenario as TOML, a template for your own
//! ```
//!
//! Exit codes: 0 completed; 1 error (bad scenario, FMU that cannot be
//! loaded, I/O); 2 usage; 3 an FMU failed mid-run (results up to then are
//! written); 130 interrupted by Ctrl-C, SIGTERM or SIGHUP (results up to
//! then are written; see `run_scenario`).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};
use cosim_harness::fmu::{self, Fmu};
use cosim_harness::{Outcome, Plan, PlanOptions, RunOptions, builtin};
use fmu_export::fmi2::Status;
use fmu_export::fmi2::model_description::VariableType;

#[derive(Parser)]
#[command(
    name = "rotorsim",
    version,
    about = "FMI 2.0 co-simulation of the rotor-stator rub FMU with contact-force estimators (Spiller & Söffker 2021)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Runs a built-in scenario (paper-forward, paper-backward, pd-controller) or a scenario file.
    Run {
        /// Built-in scenario name or path to a scenario TOML file.
        scenario: String,
        /// Output folder (created; earlier results are replaced only by complete new ones).
        #[arg(long)]
        out: PathBuf,
        /// The rotor FMU for `builtin:RotorContact` (default: packed from the library built with rotorsim).
        #[arg(long)]
        rotor_fmu: Option<PathBuf>,
        /// Python interpreter for pythonfmu FMUs (libpython, building builtin:PDController).
        #[arg(long)]
        python: Option<PathBuf>,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Step the FMUs on the main thread between the estimators' steps (default: a second thread steps
        /// them ahead of the estimators; the same results either way).
        #[arg(long)]
        serial: bool,
        /// Echo FMU log messages with at least this status to stderr (they are always captured for reports).
        #[arg(long, value_enum)]
        fmu_log: Option<LogLevel>,
    },
    /// Runs a contact-force estimator over a measurement CSV (columns time,y2,x2,y8,x8).
    Estimate {
        /// Measurement CSV: header `time,y2,x2,y8,x8` (the sensor channels), times k·t_s, k ≥ 1.
        #[arg(long)]
        measurements: PathBuf,
        /// Output folder: estimates.csv and summary.json.
        #[arg(long)]
        out: PathBuf,
        /// Estimator configuration.
        #[arg(long, value_enum, default_value = "stabilised")]
        kind: Kind,
        /// Rotor model as a rotor_model::RotorConfig TOML file (default: rotor_model::presets::paper()).
        #[arg(long)]
        model: Option<PathBuf>,
        /// ekf::EstimatorSettings TOML file replacing the kind's values.
        #[arg(long)]
        settings: Option<PathBuf>,
    },
    /// Packs RotorContact.fmu from the library built with rotorsim (same as `cargo run -p fmu-export --bin pack-fmu`).
    PackFmu {
        /// Where to write the FMU.
        #[arg(long, default_value = "RotorContact.fmu")]
        out: PathBuf,
    },
    /// Shows an FMU's variables, capabilities and default experiment.
    Info {
        /// The .fmu file.
        fmu: PathBuf,
        /// Python interpreter for pythonfmu FMUs.
        #[arg(long)]
        python: Option<PathBuf>,
    },
    /// Prints a built-in scenario as TOML.
    Show {
        /// paper-forward, paper-backward or pd-controller.
        scenario: String,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Kind {
    Paper,
    Stabilised,
}

/// The least FMU status whose messages are echoed.
#[derive(Clone, Copy, ValueEnum)]
enum LogLevel {
    All,
    Warning,
    Discard,
    Error,
}

fn main() {
    let cli = Cli::parse();
    let code = match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("rotorsim: error: {e:#}");
            1
        }
    };
    std::process::exit(code);
}

fn run(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        Command::Run {
            scenario,
            out,
            rotor_fmu,
            python,
            no_plots,
            quiet,
            serial,
            fmu_log,
        } => {
            if let Some(p) = python {
                cosim_harness::set_python(p);
            }
            fmu::logs::set_echo(fmu_log.map(|l| match l {
                LogLevel::All => Status::fmi2OK,
                LogLevel::Warning => Status::fmi2Warning,
                LogLevel::Discard => Status::fmi2Discard,
                LogLevel::Error => Status::fmi2Error,
            }));
            run_scenario(&scenario, &out, rotor_fmu, no_plots, quiet, serial)
        }
        Command::Estimate {
            measurements,
            out,
            kind,
            model,
            settings,
        } => estimate(&measurements, &out, kind, model.as_deref(), settings.as_deref()).map(|()| 0),
        Command::PackFmu { out } => {
            let lib = builtin::library_candidates()
                .into_iter()
                .find(|p| p.is_file())
                .context("no libfmu_export.so next to rotorsim: build with `cargo build --release -p cosim-harness`")?;
            let written = fmu_export::write_fmu(&lib, &out)?;
            println!("{}", written.display());
            eprintln!(
                "rotorsim: packed {} (GUID {}) from {}",
                written.display(),
                fmu_export::guid(),
                lib.display()
            );
            Ok(0)
        }
        Command::Info { fmu, python } => {
            if let Some(p) = python {
                cosim_harness::set_python(p);
            }
            info(&fmu).map(|()| 0)
        }
        Command::Show { scenario } => {
            let Some((_, text)) = builtin::SCENARIOS.iter().find(|(n, _)| *n == scenario) else {
                bail!(
                    "no built-in scenario `{scenario}` (built-ins: {})",
                    builtin::scenario_names()
                );
            };
            print!("{text}");
            Ok(0)
        }
    }
}

fn run_scenario(
    name: &str,
    out: &Path,
    rotor_fmu: Option<PathBuf>,
    no_plots: bool,
    quiet: bool,
    serial: bool,
) -> anyhow::Result<i32> {
    // Everything that can fail on a bad scenario happens before the output
    // folder is touched.
    let scenario = builtin::scenario(name)?;
    let plan = Plan::new(scenario, &PlanOptions { rotor_fmu })?;
    let session = plan.start()?;

    // Ctrl-C, SIGTERM or SIGHUP: stop after the current step and write the
    // results of the steps done (results.csv complete up to there, and
    // summary.json with "outcome": "interrupted"). A second signal exits at
    // once: then nothing is committed, the earlier results stay as they
    // were and the rows so far are in `.results.partial.csv`.
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        })
        .context("installing the Ctrl-C / SIGTERM handler")?;
    }
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} steps (eta {eta})",
            )
            .expect("a valid template"),
        );
        b.set_prefix(name.to_owned());
        b
    };
    // The bar draws only on a terminal; with stderr redirected (a log file,
    // nohup, CI) a line every tenth of the run says how far it is instead.
    let lines = !quiet && !std::io::stderr().is_terminal();
    let started = std::time::Instant::now();
    let mut progress = |done: u64, total: u64| {
        if done.is_multiple_of(50) || done == total {
            bar.set_length(total);
            bar.set_position(done);
        }
        if lines && done > 0 && (done == total || done.is_multiple_of(total.div_ceil(10).max(1))) {
            let elapsed = started.elapsed().as_secs_f64();
            eprintln!(
                "rotorsim: {name}: {done}/{total} steps ({:.0} %) in {elapsed:.1} s, eta {:.1} s",
                100.0 * done as f64 / total as f64,
                elapsed * (total - done) as f64 / done as f64
            );
        }
    };
    let summary = session.run(
        out,
        RunOptions {
            stop: Some(Arc::clone(&stop)),
            progress: Some(&mut progress),
            no_plots,
            serial,
        },
    )?;
    bar.finish_and_clear();
    print!("{}", summary.short_report(out));
    Ok(match summary.outcome {
        Outcome::Completed => 0,
        Outcome::Failed { .. } => 3,
        Outcome::Interrupted { .. } => 130,
    })
}

fn estimate(
    measurements: &Path,
    out: &Path,
    kind: Kind,
    model: Option<&Path>,
    settings: Option<&Path>,
) -> anyhow::Result<()> {
    let config = match model {
        Some(p) => rotor_model::RotorConfig::from_toml_str(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("rotor model {}", p.display()))?,
        None => rotor_model::presets::paper(),
    };
    let rotor = rotor_model::Rotor::new(config)?;
    let mut s = match kind {
        Kind::Paper => ekf::EstimatorSettings::paper(),
        Kind::Stabilised => ekf::EstimatorSettings::stabilised(),
    };
    if let Some(p) = settings {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let mut table: toml::Table = toml::from_str(&s.to_toml_string())?;
        let overrides: toml::Table = toml::from_str(&text).with_context(|| format!("settings {}", p.display()))?;
        for (k, v) in overrides {
            if !table.contains_key(&k) {
                bail!(
                    "settings {}: unknown field `{k}` of ekf::EstimatorSettings",
                    p.display()
                );
            }
            table.insert(k, v);
        }
        s = toml::Value::Table(table)
            .try_into()
            .with_context(|| format!("settings {}", p.display()))?;
    }
    // The back end as in the harness's estimator blocks: modal for modal
    // coordinates, structured faer otherwise.
    let coordinates = s.coordinates;
    let text = std::fs::read_to_string(measurements).with_context(|| format!("reading {}", measurements.display()))?;
    let (rows, wall, backend) = match coordinates {
        ekf::Coordinates::Physical => offline(
            ekf::ContactForceEstimator::new(&rotor, s, ekf::StructuredFaer::default())?,
            &text,
            measurements,
        )?,
        ekf::Coordinates::Modal => offline(
            ekf::ContactForceEstimator::new(&rotor, s, ekf::ModalBackend::default())?,
            &text,
            measurements,
        )?,
    };
    let diverged = rows.iter().find(|r| matches!(r.status, ekf::StepStatus::Diverged(_)));
    let mut dir = cosim_harness::output::OutputDir::create(out)?;
    dir.write("estimates.csv", ekf::estimates_to_csv(&rows).as_bytes())?;
    let summary = serde_json::json!({
        "measurements": measurements.display().to_string(),
        "kind": match kind { Kind::Paper => "paper", Kind::Stabilised => "stabilised" },
        "backend": backend,
        "samples": rows.len(),
        "wall_time_s": wall,
        "diverged": diverged.is_some(),
        "diverged_at_s": diverged.map(|r| r.time),
        "final": rows.last().and_then(|r| r.contacts.first()).map(|c| serde_json::json!({
            "k_s": c.k_s, "mu": c.mu, "d5_m": c.radial, "Fc_y": c.fy, "Fc_x": c.fx
        })),
    });
    dir.write(
        "summary.json",
        format!("{}\n", serde_json::to_string_pretty(&summary)?).as_bytes(),
    )?;
    println!(
        "estimate: {} samples in {wall:.1} s{}; results: {}",
        rows.len(),
        match diverged {
            Some(r) => format!(", DIVERGED at t = {} s", r.time),
            None => String::new(),
        },
        out.join("estimates.csv").display()
    );
    Ok(())
}

/// Runs `est` over the measurement CSV `text`: (rows, wall time s, back end).
fn offline<B: ekf::Backend>(
    mut est: ekf::ContactForceEstimator<B>,
    text: &str,
    measurements: &Path,
) -> anyhow::Result<(Vec<ekf::EstimateRecord>, f64, String)> {
    let records = ekf::parse_measurements(text, est.channels()).map_err(|e| match e {
        ekf::EkfError::Csv { line, reason } => cosim_harness::HarnessError::BadCsv {
            path: measurements.to_owned(),
            line,
            reason,
        },
        other => other.into(),
    })?;
    let started = std::time::Instant::now();
    let rows = est.run_offline(&records)?;
    Ok((rows, started.elapsed().as_secs_f64(), est.filter().backend_name()))
}

fn info(path: &Path) -> anyhow::Result<()> {
    let fmu = Fmu::load(path)?;
    let d = fmu.description();
    let m = &d.model;
    let cs = &m.co_simulation;
    println!("{}", path.display());
    println!(
        "  model       {} (FMI {}, Co-Simulation, modelIdentifier {})",
        m.model_name, d.fmi_version, cs.model_identifier
    );
    println!("  GUID        {}", m.guid);
    for (k, v) in [
        ("description", &m.description),
        ("tool", &m.generation_tool),
        ("author", &m.author),
        ("version", &m.version),
    ] {
        if !v.is_empty() {
            println!("  {k:<11} {v}");
        }
    }
    if d.has_model_exchange {
        println!("  also        Model Exchange (not used by rotorsim)");
    }
    println!("  capabilities:");
    for (k, v) in [
        (
            "canHandleVariableCommunicationStepSize",
            cs.can_handle_variable_communication_step_size,
        ),
        ("canGetAndSetFMUstate", cs.can_get_and_set_fmu_state),
        ("canSerializeFMUstate", cs.can_serialize_fmu_state),
        (
            "canNotUseMemoryManagementFunctions",
            cs.can_not_use_memory_management_functions,
        ),
        ("canInterpolateInputs", cs.can_interpolate_inputs),
        ("canRunAsynchronuously", cs.can_run_asynchronuously),
        (
            "canBeInstantiatedOnlyOncePerProcess",
            cs.can_be_instantiated_only_once_per_process,
        ),
        ("needsExecutionTool", cs.needs_execution_tool),
        ("providesDirectionalDerivative", cs.provides_directional_derivative),
    ] {
        println!("    {k:<40} {v}");
    }
    println!(
        "    {:<40} {}",
        "maxOutputDerivativeOrder", cs.max_output_derivative_order
    );
    match &m.default_experiment {
        Some(e) => {
            let f = |x: Option<f64>| x.map_or("-".to_owned(), |v| v.to_string());
            println!(
                "  default experiment: startTime {}, stopTime {}, stepSize {}, tolerance {}",
                f(e.start_time),
                f(e.stop_time),
                f(e.step_size),
                f(e.tolerance)
            );
        }
        None => println!("  default experiment: none"),
    }
    println!("  variables ({}):", m.variables.len());
    println!(
        "    {:>5}  {:<24} {:<12} {:<12} {:<8} {:<10} {:<14} description",
        "vr", "name", "causality", "variability", "type", "unit", "start"
    );
    for v in &m.variables {
        let (ty, unit, start) = match &v.ty {
            VariableType::Real { start, unit, .. } => {
                ("Real", unit.clone().unwrap_or_default(), start.map(|s| s.to_string()))
            }
            VariableType::Integer { start, .. } => {
                let t = if d.enumerations.contains(&v.value_reference) {
                    "Enum"
                } else {
                    "Integer"
                };
                (t, String::new(), start.map(|s| s.to_string()))
            }
            VariableType::Boolean { start } => ("Boolean", String::new(), start.map(|s| s.to_string())),
            VariableType::String { start } => ("String", String::new(), start.clone()),
        };
        println!(
            "    {:>5}  {:<24} {:<12} {:<12} {:<8} {:<10} {:<14} {}",
            v.value_reference,
            v.name,
            v.causality.as_str(),
            v.variability.as_str(),
            ty,
            unit,
            start.unwrap_or_default(),
            v.description
        );
    }
    Ok(())
}
