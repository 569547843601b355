//! The validation against Spiller & Söffker 2021, Section 4, in one command:
//! eigenfrequencies, the reading study, Figures 3–6, Table 2 over 10 noise
//! seeds, the whirl-regime map and the robustness study, into one folder
//! with `REPORT.md` (see the `validation` crate docs and `scripts/validation.sh`).
//!
//! ```text
//! validation report --out out/validation [--quick] [--seeds N] [--robustness-seeds N]
//!                   [--estimators paper,stabilised,constrained,mhe] [--map 12x12] [--no-progress]
//! ```

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use validation::{ESTIMATORS, ReportSettings};

#[derive(Parser)]
#[command(about = "Reproduces the paper's Section 4 and writes REPORT.md")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Regenerates everything into one folder.
    Report {
        /// Output folder.
        #[arg(long, default_value = "out/validation")]
        out: std::path::PathBuf,
        /// The reduced version of CI (1 seed, 3 × 3 map, robustness forward only).
        #[arg(long)]
        quick: bool,
        /// Table 2 seeds (1 ..= N).
        #[arg(long)]
        seeds: Option<u64>,
        /// Robustness seeds (1 ..= N).
        #[arg(long)]
        robustness_seeds: Option<u64>,
        /// Estimators, comma-separated, from the built-in list (default: all of it).
        #[arg(long, value_delimiter = ',')]
        estimators: Option<Vec<String>>,
        /// Regime map grid, e.g. 12x12 (μ × k_s).
        #[arg(long)]
        map: Option<String>,
        /// No progress bars.
        #[arg(long)]
        no_progress: bool,
    },
}

fn main() -> anyhow::Result<()> {
    let Command::Report {
        out,
        quick,
        seeds,
        robustness_seeds,
        estimators,
        map,
        no_progress,
    } = Cli::parse().command;
    let mut s = if quick {
        ReportSettings::quick(&out)
    } else {
        ReportSettings::full(&out)
    };
    if let Some(n) = seeds {
        s.seeds = n.max(1);
    }
    if let Some(n) = robustness_seeds {
        s.robustness_seeds = n;
    }
    if let Some(names) = estimators {
        s.estimators = names
            .iter()
            .map(|n| {
                ESTIMATORS.iter().find(|c| c.name == n).copied().with_context(|| {
                    format!(
                        "unknown estimator `{n}`; the list is {}",
                        ESTIMATORS.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
                    )
                })
            })
            .collect::<anyhow::Result<_>>()?;
    }
    if let Some(g) = map {
        let Some((a, b)) = g.split_once('x') else {
            bail!("--map {g}: expected N_MUxN_KS, e.g. 12x12");
        };
        s.map = (
            a.parse().context("--map: μ points")?,
            b.parse().context("--map: k_s points")?,
        );
        if s.map.0 < 2 || s.map.1 < 2 {
            bail!("--map {g}: at least 2 × 2");
        }
    }
    s.progress = !no_progress;
    let r = validation::generate(&s)?;
    println!(
        "wrote {}/REPORT.md in {:.0} s wall time, {} CPU time; load average {} at the start, {} at the end",
        out.display(),
        r.total_wall_time_s,
        r.cpu_time_s.map_or("unknown".into(), |c| format!("{c:.0} s")),
        r.load_average[0].as_deref().unwrap_or("unknown"),
        r.load_average[1].as_deref().unwrap_or("unknown")
    );
    for e in &r.estimators {
        if let Some(why) = &e.unavailable {
            println!("  estimator {}: unavailable ({why})", e.name);
        }
    }
    for g in &r.goal {
        println!(
            "  {} {}: max median {:.2} %, max mean |F|>5000 {:.2} %, goal {}",
            g.scenario,
            g.estimator,
            g.median,
            g.mean_5000,
            if g.met { "met" } else { "NOT met" }
        );
    }
    println!(
        "  regime map: {} run-ups, {:.2} per second on {} threads",
        r.map_cells, r.map_runs_per_second, r.threads
    );
    Ok(())
}
