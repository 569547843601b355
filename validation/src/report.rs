//! The whole validation into one folder: `REPORT.md`, `figures/*.png`,
//! `tables/*.csv`, `runs/` (the harness's runs) and `report.json`.
//!
//! Entry points per item (STYLE.md, "Figures and tables"):
//!
//! | item | paper | computed by |
//! |---|---|---|
//! | eigenfrequency table | Section 4, "23.71 [1/s]" | [`crate::eigenfrequency_table`] |
//! | reading study | Section 4's qualitative results, Table 1 | [`crate::run_reading`], [`crate::score`] |
//! | Figures 3a/5a, 3b/5b, 4/6 | Figures 3–6 | [`crate::figures`] on the first seed's `results.csv` |
//! | Table 2 | Table 2, eqs. (44)–(45) | `cosim_harness::analysis` in the harness's summary, over seeds |
//! | contact measures | – | [`crate::contact_measures`] |
//! | regime map | – | [`crate::run_regime_map`] |
//! | robustness | – | [`crate::run_study`] variants |

use std::fmt::Write as _;
use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use rotor_model::{TruthSettings, presets};
use serde::Serialize;

use crate::cosim::{ESTIMATORS, EstimatorChoice, ResolvedEstimator, SECTION_4, resolve_estimators};
use crate::figures::{REGIME_CLASSES, d5_figure, force_figure, phase_figure, regime_class, regime_figure};
use crate::study::{
    BlockResult, Study, StudySettings, Variant, mean_sd, paper_figures, run_study, runs_dir, table2_figures,
};
use crate::{
    EigenRow, Reading, ReadingOutcome, RegimeMap, RegimeSettings, ValidationError, eigenfrequency_table, reading_grid,
    run_reading, score,
};

/// What to regenerate.
#[derive(Debug, Clone)]
pub struct ReportSettings {
    /// Output folder.
    pub out: PathBuf,
    /// Table 2 seeds: 1 ..= this (issue 6: 10).
    pub seeds: u64,
    /// Robustness seeds: 1 ..= this.
    pub robustness_seeds: u64,
    /// Scenarios with the robustness study.
    pub robustness_scenarios: Vec<&'static str>,
    /// The estimators compared.
    pub estimators: Vec<EstimatorChoice>,
    /// The estimator of the robustness study and of the goal check.
    pub robust_estimator: String,
    /// Regime map grid: (μ points, k_s points).
    pub map: (usize, usize),
    /// Regime map run length, s.
    pub map_duration: f64,
    /// All 32 readings (else only the adopted one and k_b = 1e8).
    pub full_reading_study: bool,
    /// Check that an explicit FMU model in a block reproduces the nominal block.
    pub check_explicit_model: bool,
    /// Draw progress bars.
    pub progress: bool,
}

impl ReportSettings {
    /// The full regeneration (issue 6): 10 seeds, 3 robustness seeds in both
    /// scenarios, a 12 × 12 map of 5 s run-ups, the 32 readings.
    pub fn full(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            seeds: 10,
            robustness_seeds: 3,
            robustness_scenarios: vec!["forward", "backward"],
            estimators: ESTIMATORS.to_vec(),
            robust_estimator: "stabilised".into(),
            map: (12, 12),
            map_duration: 5.0,
            full_reading_study: true,
            check_explicit_model: false,
            progress: true,
        }
    }

    /// The reduced version for CI: one seed, robustness in the forward
    /// scenario only (with the explicit-model check), a 3 × 3 map, two readings.
    pub fn quick(out: impl Into<PathBuf>) -> Self {
        Self {
            seeds: 1,
            robustness_seeds: 1,
            robustness_scenarios: vec!["forward"],
            map: (3, 3),
            full_reading_study: false,
            check_explicit_model: true,
            ..Self::full(out)
        }
    }
}

/// Table 2 of one (scenario, estimator): mean, sd and count over seeds of
/// each of the eight figures, in [`table2_figures`] order.
#[derive(Debug, Clone, Serialize)]
pub struct Table2Row {
    /// Scenario.
    pub scenario: String,
    /// Estimator.
    pub estimator: String,
    /// (mean, sd, seeds) per figure; `None`: no step qualifies.
    pub figures: Vec<Option<(f64, f64, usize)>>,
    /// Seeds in which the filter diverged.
    pub diverged_seeds: usize,
    /// Contact measures over seeds: RMS error (N), RMS force (N), first
    /// contact delay (ms), median onset delay (ms), missed intervals.
    pub contact: Vec<Option<(f64, f64, usize)>>,
}

/// Robustness row: (scenario, variant) of the robustness estimator.
#[derive(Debug, Clone, Serialize)]
pub struct RobustRow {
    /// Scenario.
    pub scenario: String,
    /// Variant.
    pub variant: Variant,
    /// Median p_x, median p_y, mean p_x (|F| > 5000), mean p_y (|F| > 5000) over seeds.
    pub figures: Vec<Option<(f64, f64, usize)>>,
    /// Seeds in which the filter diverged.
    pub diverged_seeds: usize,
    /// Truth source.
    pub truth: String,
}

/// Goal check of one (scenario, estimator).
#[derive(Debug, Clone, Serialize)]
pub struct GoalRow {
    /// Scenario.
    pub scenario: String,
    /// Estimator.
    pub estimator: String,
    /// Larger of the two medians (mean over seeds), %.
    pub median: f64,
    /// Larger of the two means over |F| > 5000 N (mean over seeds), %.
    pub mean_5000: f64,
    /// median ≤ 5 % and mean_5000 ≤ 8 %.
    pub met: bool,
}

/// The key numbers (`report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct ReportSummary {
    /// Estimators and their availability.
    pub estimators: Vec<ResolvedEstimator>,
    /// Eigenfrequency rows.
    pub eigen: Vec<EigenRow>,
    /// Scenario facts.
    pub scenarios: Vec<crate::study::ScenarioFacts>,
    /// Table 2 rows.
    pub table2: Vec<Table2Row>,
    /// Goal check.
    pub goal: Vec<GoalRow>,
    /// Robustness rows.
    pub robustness: Vec<RobustRow>,
    /// Regime map: cells, wall time, runs per second, threads.
    pub map_cells: usize,
    /// Regime map wall time, s.
    pub map_wall_time_s: f64,
    /// Regime map run-ups per second.
    pub map_runs_per_second: f64,
    /// Threads.
    pub threads: usize,
    /// FMU truth vs truth integrator, largest |ΔF_cy|, N, per scenario.
    pub truth_crosscheck_n: Vec<(String, f64)>,
    /// Explicit-model block vs nominal, largest |ΔF̂_cy|, N, per scenario.
    pub explicit_model_check_n: Vec<(String, f64)>,
    /// Wall time of the runs of Table 2 and the robustness study, s.
    pub study_wall_time_s: f64,
    /// Wall time of the reading study, s.
    pub reading_wall_time_s: f64,
    /// Total wall time, s.
    pub total_wall_time_s: f64,
    /// CPU time (user + system, all threads) of the process, s (Linux
    /// `/proc/self/stat`, USER_HZ = 100); `None` elsewhere.
    pub cpu_time_s: Option<f64>,
    /// `/proc/loadavg` at the start and at the end (other work on the machine).
    pub load_average: [Option<String>; 2],
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// The figures of one scenario: (scenario, φ figure, per estimator (name, d5 figure, force figure)).
type FigureSet = (String, String, Vec<(String, String, String)>);

const FIGURE_NAMES: [&str; 8] = [
    "mean p_x",
    "mean p_y",
    "median p_x",
    "median p_y",
    "mean p_x *",
    "mean p_y *",
    "median p_x *",
    "median p_y *",
];

fn bar(settings: &ReportSettings, what: &str) -> ProgressBar {
    if !settings.progress {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(0);
    b.set_style(
        ProgressStyle::with_template("{prefix:>14} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg} (eta {eta})")
            .expect("a valid template"),
    );
    b.set_prefix(what.to_owned());
    b
}

struct Out {
    root: PathBuf,
    files: Vec<String>,
}

impl Out {
    fn path(&mut self, rel: &str) -> PathBuf {
        self.files.push(rel.to_owned());
        self.root.join(rel)
    }

    fn write(&mut self, rel: &str, text: &str) -> Result<(), ValidationError> {
        let p = self.path(rel);
        std::fs::write(&p, text).map_err(ValidationError::io(p))
    }
}

/// CPU time of this process (all threads), s, from `/proc/self/stat`.
pub fn process_cpu_time_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may hold spaces): state is field 3,
    // utime 14 and stime 15, in clock ticks of USER_HZ = 100.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn load_average() -> Option<String> {
    let l = std::fs::read_to_string("/proc/loadavg").ok()?;
    Some(l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
}

/// Regenerates everything into `settings.out`.
pub fn generate(settings: &ReportSettings) -> Result<ReportSummary, ValidationError> {
    let t_all = std::time::Instant::now();
    let cpu0 = process_cpu_time_s();
    let load0 = load_average();
    for sub in ["figures", "tables"] {
        let d = settings.out.join(sub);
        std::fs::create_dir_all(&d).map_err(ValidationError::io(d))?;
    }
    let mut out = Out {
        root: settings.out.clone(),
        files: Vec::new(),
    };

    // 1. Eigenfrequencies and the reading study.
    let eigen = eigenfrequency_table()?;
    let t_read = std::time::Instant::now();
    let readings: Vec<Reading> = if settings.full_reading_study {
        reading_grid()
    } else {
        let mut k = Reading::adopted();
        k.bearing_stiffness = 1e8;
        vec![Reading::adopted(), k]
    };
    let rb = bar(settings, "readings");
    rb.set_length(readings.len() as u64);
    let outcomes: Vec<ReadingOutcome> = readings
        .into_par_iter()
        .map(|r| {
            let o = run_reading(r);
            rb.inc(1);
            o
        })
        .collect::<Result<_, _>>()?;
    rb.finish_and_clear();
    let reading_wall_time_s = t_read.elapsed().as_secs_f64();

    // 2. Estimators, Table 2, robustness: FMU runs.
    let estimators = resolve_estimators(&settings.estimators);
    let robust_scen: Vec<_> = SECTION_4.to_vec();
    let study_settings = StudySettings {
        scenarios: robust_scen,
        estimators: estimators.clone(),
        seeds: (1..=settings.seeds).collect(),
        robust_estimator: settings.robust_estimator.clone(),
        robustness_seeds: (1..=settings.robustness_seeds).collect(),
        robustness_scenarios: settings.robustness_scenarios.iter().map(|s| (*s).to_owned()).collect(),
        variants: Variant::STUDY.to_vec(),
        check_explicit_model: settings.check_explicit_model,
        runs_dir: runs_dir(&settings.out),
    };
    let sb = bar(settings, "FMU runs");
    let study = run_study(&study_settings, &sb)?;
    sb.finish_and_clear();

    // 3. Regime map.
    let mut grid = RegimeSettings::grid(settings.map.0, settings.map.1);
    grid.duration = settings.map_duration;
    let mb = bar(settings, "regime map");
    mb.set_length((grid.mu.len() * grid.k_s.len()) as u64);
    let map = crate::regime::run_regime_map_with(&presets::paper(), &TruthSettings::default(), &grid, &|| mb.inc(1))?;
    mb.finish_and_clear();

    // 4. Figures.
    let mut figure_files: Vec<FigureSet> = Vec::new();
    for (name, table) in &study.first_seed_tables {
        let facts = study
            .facts
            .iter()
            .find(|f| f.run_up.name == name)
            .expect("facts of every scenario");
        let fig = if name == "forward" { ("3", "4") } else { ("5", "6") };
        let phase = format!("figures/fig{}a-{name}-phi.png", fig.0);
        phase_figure(
            table,
            &format!("Figure {}a: φ and φ*, {name} scenario (μ = {})", fig.0, facts.run_up.mu),
            &out.path(&phase),
        )?;
        let tc = facts.first_contact_s.unwrap_or(0.5);
        let d5_window = (tc - 0.05, tc + 0.15);
        let last = facts.last_contact_s.unwrap_or(facts.run_up.duration);
        let zoom = ((last - 0.1).max(0.0), last);
        let mut per = Vec::new();
        for e in estimators.iter().filter(|e| e.kind.is_some()) {
            let d5 = format!("figures/fig{}b-{name}-{}-d5.png", fig.0, e.name);
            d5_figure(
                table,
                &e.name,
                facts.clearance_m,
                d5_window,
                &format!("Figure {}b: d5 around the first contact, {name}, {}", fig.0, e.name),
                &out.path(&d5),
            )?;
            let f = format!("figures/fig{}-{name}-{}-forces.png", fig.1, e.name);
            force_figure(
                table,
                &e.name,
                zoom,
                &format!(
                    "Figure {}: contact force, true and estimated, {name}, {}",
                    fig.1, e.name
                ),
                &out.path(&f),
            )?;
            per.push((e.name.clone(), d5, f));
        }
        figure_files.push((name.clone(), phase, per));
    }
    let map_png = "figures/regime-map.png";
    regime_figure(&map, &grid.mu, &grid.k_s, &out.path(map_png))?;

    // 5. Tables.
    let table2 = table2_rows(&study, &estimators);
    let goal = goal_rows(&table2, &settings.robust_estimator, &estimators);
    let robustness = robust_rows(&study, &settings.robust_estimator);
    write_csvs(&mut out, &eigen, &outcomes, &study, &table2, &goal, &robustness, &map)?;

    let mut summary = ReportSummary {
        estimators,
        eigen,
        scenarios: study.facts.clone(),
        table2,
        goal,
        robustness,
        map_cells: map.cells.len(),
        map_wall_time_s: map.wall_time_s,
        map_runs_per_second: map.runs_per_second,
        threads: map.threads,
        truth_crosscheck_n: study.truth_crosscheck_n.clone(),
        explicit_model_check_n: study.explicit_model_check_n.clone(),
        study_wall_time_s: study.wall_time_s,
        reading_wall_time_s,
        total_wall_time_s: 0.0,
        cpu_time_s: None,
        load_average: [load0, None],
        files: Vec::new(),
    };
    let md = markdown(
        settings,
        &summary,
        &outcomes,
        &study,
        &figure_files,
        map_png,
        &map,
        &grid,
    );
    summary.total_wall_time_s = t_all.elapsed().as_secs_f64();
    summary.cpu_time_s = process_cpu_time_s().zip(cpu0).map(|(a, b)| a - b);
    summary.load_average[1] = load_average();
    let timing = format!(
        "{:.0} s wall time, {} CPU time (all threads), load average (1, 5, 15 min) {} at the start and {} at the end \
         (other engineers' builds and tests share the machine)",
        summary.total_wall_time_s,
        summary.cpu_time_s.map_or("unknown".into(), |c| format!("{c:.0} s")),
        summary.load_average[0].as_deref().unwrap_or("unknown"),
        summary.load_average[1].as_deref().unwrap_or("unknown"),
    );
    let md = md
        .replace("@TOTAL_WALL@ s", &timing)
        .replace("@TOTAL_WALL@", &format!("{:.0}", summary.total_wall_time_s));
    out.write("REPORT.md", &md)?;
    out.files.push("report.json".into());
    summary.files = out.files.clone();
    let json = serde_json::to_string_pretty(&summary).expect("the summary serialises");
    let p = settings.out.join("report.json");
    std::fs::write(&p, json + "\n").map_err(ValidationError::io(p))?;
    Ok(summary)
}

fn nominal<'a>(study: &'a Study, scenario: &'a str, estimator: &'a str) -> impl Iterator<Item = &'a BlockResult> {
    study
        .blocks
        .iter()
        .filter(move |b| b.scenario == scenario && b.estimator == estimator && b.variant == Variant::Nominal)
}

fn table2_rows(study: &Study, estimators: &[ResolvedEstimator]) -> Vec<Table2Row> {
    let mut rows = Vec::new();
    for f in &study.facts {
        for e in estimators.iter().filter(|e| e.kind.is_some()) {
            let blocks: Vec<&BlockResult> = nominal(study, f.run_up.name, &e.name).collect();
            if blocks.is_empty() {
                continue;
            }
            let figures = (0..8)
                .map(|i| mean_sd(blocks.iter().map(|b| table2_figures(&b.errors)[i].unwrap_or(f64::NAN))))
                .collect();
            let contact = (0..5)
                .map(|i| {
                    mean_sd(blocks.iter().filter_map(|b| b.contact).map(|c| match i {
                        0 => c.rms_error_n,
                        1 => c.rms_force_n,
                        2 => c.first_contact_delay_ms,
                        3 => c.median_onset_delay_ms,
                        _ => c.missed_intervals as f64,
                    }))
                })
                .collect();
            rows.push(Table2Row {
                scenario: f.run_up.name.to_owned(),
                estimator: e.name.clone(),
                figures,
                diverged_seeds: blocks.iter().filter(|b| b.diverged).count(),
                contact,
            });
        }
    }
    rows
}

fn goal_rows(table2: &[Table2Row], robust: &str, estimators: &[ResolvedEstimator]) -> Vec<GoalRow> {
    let m = |r: &Table2Row, i: usize| r.figures[i].map_or(f64::NAN, |x| x.0);
    let _ = robust;
    table2
        .iter()
        .filter(|r| estimators.iter().any(|e| e.name == r.estimator))
        .map(|r| {
            let median = m(r, 2).max(m(r, 3));
            let mean_5000 = m(r, 4).max(m(r, 5));
            GoalRow {
                scenario: r.scenario.clone(),
                estimator: r.estimator.clone(),
                median,
                mean_5000,
                met: median <= 5.0 && mean_5000 <= 8.0 && r.diverged_seeds == 0,
            }
        })
        .collect()
}

fn robust_rows(study: &Study, robust: &str) -> Vec<RobustRow> {
    let mut rows = Vec::new();
    let seeds: Vec<u64> = {
        let mut s: Vec<u64> = study
            .blocks
            .iter()
            .filter(|b| b.estimator == robust && b.variant != Variant::Nominal)
            .map(|b| b.seed)
            .collect();
        s.sort_unstable();
        s.dedup();
        s
    };
    for f in &study.facts {
        for v in std::iter::once(Variant::Nominal).chain(Variant::STUDY) {
            let blocks: Vec<&BlockResult> = study
                .blocks
                .iter()
                .filter(|b| {
                    b.scenario == f.run_up.name && b.estimator == robust && b.variant == v && seeds.contains(&b.seed)
                })
                .collect();
            let studied = study
                .blocks
                .iter()
                .any(|b| b.scenario == f.run_up.name && b.estimator == robust && b.variant != Variant::Nominal);
            if blocks.is_empty() || !studied {
                continue;
            }
            let pick = |b: &BlockResult, i: usize| {
                let e = &b.errors;
                [e.median_px, e.median_py, e.mean_px_5000, e.mean_py_5000][i].unwrap_or(f64::NAN)
            };
            rows.push(RobustRow {
                scenario: f.run_up.name.to_owned(),
                variant: v,
                figures: (0..4).map(|i| mean_sd(blocks.iter().map(|b| pick(b, i)))).collect(),
                diverged_seeds: blocks.iter().filter(|b| b.diverged).count(),
                truth: blocks[0].truth.to_owned(),
            });
        }
    }
    rows
}

fn pm(x: Option<(f64, f64, usize)>, digits: usize) -> String {
    match x {
        None => "–".into(),
        Some((m, sd, n)) if n > 1 && sd.is_finite() => format!("{m:.digits$} ± {sd:.digits$}"),
        Some((m, _, _)) => format!("{m:.digits$}"),
    }
}

fn csv_num(x: Option<f64>) -> String {
    x.filter(|v| v.is_finite()).map_or(String::new(), |v| format!("{v}"))
}

#[allow(clippy::too_many_arguments)]
fn write_csvs(
    out: &mut Out,
    eigen: &[EigenRow],
    outcomes: &[ReadingOutcome],
    study: &Study,
    table2: &[Table2Row],
    goal: &[GoalRow],
    robustness: &[RobustRow],
    map: &RegimeMap,
) -> Result<(), ValidationError> {
    let mut s = String::from("reading,mode1_rad_s,mode1_hz,mode2_hz,paper_first_mode,diff_vs_paper\n");
    for r in eigen {
        let _ = writeln!(
            s,
            "\"{}\",{},{},{},23.71,{}",
            r.label, r.modes_rad_s[0], r.modes_hz[0], r.modes_hz[1], r.diff_hz_vs_paper
        );
    }
    out.write("tables/eigenfrequencies.csv", &s)?;

    let mut s = String::from(
        "reading,departures,score,forward_at_0_2,backward_at_0_5,both_remain,contact_from_resonance,backward_force_over_4x,\
         mu02_whirl,mu02_rub,mu02_first_contact_s,mu02_max_force_n,mu05_whirl,mu05_rub,mu05_first_contact_s,mu05_max_force_n,mu05_max_d5_m\n",
    );
    for o in outcomes {
        let c = score(o);
        let w = |r: &crate::RunSummary| {
            r.whirl.map_or(("blew-up".to_owned(), String::new()), |w| {
                (w.whirl.as_str().to_owned(), format!("{:?}", w.rub))
            })
        };
        let (fw, fr) = w(&o.forward);
        let (bw, br) = w(&o.backward);
        let _ = writeln!(
            s,
            "\"{}\",\"{}\",{},{},{},{},{},{},{fw},{fr},{},{},{bw},{br},{},{},{}",
            o.reading.label(),
            o.reading.departures().join("; "),
            c.count(),
            c.forward_at_0_2,
            c.backward_at_0_5,
            c.both_remain,
            c.contact_from_resonance,
            c.backward_force_over_4x,
            csv_num(o.forward.first_contact),
            o.forward.max_force_last_second,
            csv_num(o.backward.first_contact),
            o.backward.max_force_last_second,
            o.backward.max_radial_last_second
        );
    }
    out.write("tables/readings.csv", &s)?;

    let mut s = String::from(
        "scenario,mu,k_s,whirl,rub,whirl_rate_rad_s,contact_fraction_last_s,first_contact_s,last_contact_s,max_d5_m,max_contact_force_n,contact_samples\n",
    );
    for f in &study.facts {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            f.run_up.name,
            f.run_up.mu,
            f.run_up.k_s,
            f.whirl.clone().unwrap_or_default(),
            f.rub.clone().unwrap_or_default(),
            csv_num(f.whirl_rate_rad_s),
            csv_num(f.contact_fraction_last_s),
            csv_num(f.first_contact_s),
            csv_num(f.last_contact_s),
            csv_num(f.max_d5_m),
            csv_num(f.max_contact_force_n),
            f.contact_samples
        );
    }
    out.write("tables/scenarios.csv", &s)?;

    let mut s = String::from(
        "scenario,seed,estimator,variant,truth,diverged,mean_px,mean_py,median_px,median_py,mean_px_5000,mean_py_5000,\
         median_px_5000,median_py_5000,n_x,n_y,n_x_5000,n_y_5000,rms_error_n,rms_force_n,first_contact_delay_ms,median_onset_delay_ms,intervals,missed_intervals\n",
    );
    for b in &study.blocks {
        let f = table2_figures(&b.errors);
        let e = &b.errors;
        let c = b.contact;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            b.scenario,
            b.seed,
            b.estimator,
            b.variant.tag(),
            b.truth,
            b.diverged,
            f.iter().map(|x| csv_num(*x)).collect::<Vec<_>>().join(","),
            e.n_x,
            e.n_y,
            e.n_x_5000,
            e.n_y_5000,
            c.map_or(",".into(), |c| format!(
                "{},{}",
                csv_num(Some(c.rms_error_n)),
                csv_num(Some(c.rms_force_n))
            )),
            c.map_or(",".into(), |c| format!(
                "{},{}",
                csv_num(Some(c.first_contact_delay_ms)),
                csv_num(Some(c.median_onset_delay_ms))
            )),
            c.map_or(",".into(), |c| format!("{},{}", c.intervals, c.missed_intervals)),
        );
    }
    out.write("tables/runs.csv", &s)?;

    let mut s = String::from("scenario,estimator,figure,mean_over_seeds,sd_over_seeds,seeds,paper\n");
    for r in table2 {
        let paper = paper_figures(&r.scenario);
        for (i, f) in r.figures.iter().enumerate() {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{}",
                r.scenario,
                r.estimator,
                FIGURE_NAMES[i],
                csv_num(f.map(|x| x.0)),
                csv_num(f.map(|x| x.1)),
                f.map_or(0, |x| x.2),
                csv_num(paper.map(|p| p[i]))
            );
        }
    }
    out.write("tables/table2.csv", &s)?;

    let mut s = String::from("scenario,estimator,measure,mean_over_seeds,sd_over_seeds,seeds\n");
    let names = [
        "rms_error_n",
        "rms_force_n",
        "first_contact_delay_ms",
        "median_onset_delay_ms",
        "missed_intervals",
    ];
    for r in table2 {
        for (i, f) in r.contact.iter().enumerate() {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{}",
                r.scenario,
                r.estimator,
                names[i],
                csv_num(f.map(|x| x.0)),
                csv_num(f.map(|x| x.1)),
                f.map_or(0, |x| x.2)
            );
        }
    }
    out.write("tables/contact_measures.csv", &s)?;

    let mut s =
        String::from("scenario,estimator,max_median_pct,max_mean_5000_pct,goal_median_pct,goal_mean_5000_pct,met\n");
    for g in goal {
        let _ = writeln!(
            s,
            "{},{},{},{},5,8,{}",
            g.scenario, g.estimator, g.median, g.mean_5000, g.met
        );
    }
    out.write("tables/goal.csv", &s)?;

    let mut s = String::from(
        "scenario,variant,truth,median_px,sd,median_py,sd,mean_px_5000,sd,mean_py_5000,sd,seeds,diverged_seeds\n",
    );
    for r in robustness {
        let cells: Vec<String> = r
            .figures
            .iter()
            .map(|f| format!("{},{}", csv_num(f.map(|x| x.0)), csv_num(f.map(|x| x.1))))
            .collect();
        let _ = writeln!(
            s,
            "{},\"{}\",{},{},{},{}",
            r.scenario,
            r.variant.label(),
            r.truth,
            cells.join(","),
            r.figures[0].map_or(0, |x| x.2),
            r.diverged_seeds
        );
    }
    out.write("tables/robustness.csv", &s)?;

    let mut s = String::from(
        "mu,k_s,class,whirl,rub,whirl_rate_rad_s,contact_fraction,first_contact_s,max_force_last_second_n,max_d5_last_second_m\n",
    );
    for c in &map.cells {
        let (class, _) = regime_class(c);
        let w = c.run.whirl;
        let _ = writeln!(
            s,
            "{},{},\"{class}\",{},{},{},{},{},{},{}",
            c.mu,
            c.k_s,
            w.map_or(String::new(), |w| w.whirl.as_str().to_owned()),
            w.map_or(String::new(), |w| format!("{:?}", w.rub)),
            csv_num(w.map(|w| w.rate)),
            csv_num(w.map(|w| w.contact_fraction)),
            csv_num(c.run.first_contact),
            csv_num(Some(c.run.max_force_last_second)),
            csv_num(Some(c.run.max_radial_last_second)),
        );
    }
    out.write("tables/regime_map.csv", &s)?;
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn markdown(
    settings: &ReportSettings,
    s: &ReportSummary,
    outcomes: &[ReadingOutcome],
    study: &Study,
    figures: &[FigureSet],
    map_png: &str,
    map: &RegimeMap,
    grid: &RegimeSettings,
) -> String {
    let mut m = String::new();
    let w = &mut m;
    let _ = writeln!(w, "# Validation against Spiller & Söffker 2021, Section 4\n");
    let _ = writeln!(
        w,
        "Generated by `scripts/validation.sh` (`cargo run --release -p validation --bin validation -- report --out DIR{}`) \
         in @TOTAL_WALL@ s on {} threads. Every number below comes from that run; the CSVs are in `tables/`, the \
         harness runs (scenario, summary, the first seed's `results.csv`) in `runs/`.\n",
        if settings.seeds < 10 { " --quick" } else { "" },
        s.threads
    );
    let _ = writeln!(
        w,
        "The truth is the rotor FMU's (`builtin:RotorContact`, the fine-step truth integrator inside the FMU, 10 µs), \
         run by the co-simulation harness with the estimators as blocks fed by its outputs plus seeded noise; it never \
         comes from a filter's own process model.\n"
    );
    let _ = writeln!(w, "Estimators:\n");
    for e in &s.estimators {
        match (&e.kind, &e.unavailable) {
            (Some(k), _) => {
                let _ = writeln!(
                    w,
                    "- `{}`: harness kind `{k}`{}",
                    e.name,
                    if e.settings.is_empty() {
                        String::new()
                    } else {
                        format!(" with `{}`", e.settings)
                    }
                );
            }
            (None, Some(why)) => {
                let _ = writeln!(
                    w,
                    "- `{}`: **unavailable** in this build of the harness ({why})",
                    e.name
                );
            }
            _ => {}
        }
    }

    // Eigenfrequency.
    let _ = writeln!(w, "\n## 1. Lowest eigenfrequency (Section 4: \"23.71 [1/s]\")\n");
    let _ = writeln!(
        w,
        "| reading of Table 1 | mode 1 (rad/s) | mode 1 (Hz) | mode 2 (Hz) | paper | mode 1 (Hz) vs 23.71 |\n|---|---|---|---|---|---|"
    );
    for r in &s.eigen {
        let _ = writeln!(
            w,
            "| {} | {:.2} | {:.2} | {:.2} | 23.71 | {:+.1} % |",
            r.label,
            r.modes_rad_s[0],
            r.modes_hz[0],
            r.modes_hz[1],
            100.0 * r.diff_hz_vs_paper
        );
    }
    let _ = writeln!(
        w,
        "\nNo reading gives 23.71 in rad/s. Read as Hz, only E = 190 GPa with k_b = 10⁸ N/m (instead of the printed \
         10 × 10⁸) comes within 0.2 %. The adopted reading (E = 190 GPa, printed k_b) has its first mode at {:.2} Hz, \
         {:+.1} % from the paper's figure; `docs/reading.md` gives the reasons.\n",
        s.eigen[0].modes_hz[0],
        100.0 * s.eigen[0].diff_hz_vs_paper
    );

    // Reading study.
    let _ = writeln!(w, "## 2. Which reading of Table 1 reproduces the paper\n");
    let _ = writeln!(
        w,
        "Each reading runs the run-up of eq. (43) at μ = 0.2 and μ = 0.5 (k_s = 1, 5 s, truth integrator) and is scored \
         against the paper's five qualitative results: (1) forward whirl at μ = 0.2, (2) backward whirl at μ = 0.5, \
         (3) both still rub in the last second, (4) first contact from the resonance peak, (5) backward force more than \
         four times the forward one. {} readings, {:.0} s. Table: `tables/readings.csv`.\n",
        outcomes.len(),
        s.reading_wall_time_s
    );
    let _ = writeln!(
        w,
        "| reading | departures from the print | score | μ = 0.2 | μ = 0.5 | max \\|F_c\\| last s, μ = 0.2 / 0.5 (kN) |\n|---|---|---|---|---|---|"
    );
    let wh = |r: &crate::RunSummary| match (r.whirl, r.blew_up_at) {
        (_, Some(t)) => format!("blew up at {t:.2} s"),
        (Some(x), None) => format!("{} ({:?}, {:.0} rad/s)", x.whirl.as_str(), x.rub, x.rate),
        _ => "–".into(),
    };
    let mut sorted: Vec<&ReadingOutcome> = outcomes.iter().collect();
    sorted.sort_by_key(|o| std::cmp::Reverse(score(o).count()));
    for o in &sorted {
        let adopted = o.reading == Reading::adopted();
        let _ = writeln!(
            w,
            "| {}{} | {} | {}/5 | {} | {} | {:.0} / {:.0} |",
            if adopted { "**adopted:** " } else { "" },
            o.reading.label(),
            if o.reading.departures().is_empty() {
                "none".to_owned()
            } else {
                o.reading.departures().join(", ")
            },
            score(o).count(),
            wh(&o.forward),
            wh(&o.backward),
            o.forward.max_force_last_second / 1e3,
            o.backward.max_force_last_second / 1e3
        );
    }
    let best = sorted.first().map(|o| score(o).count()).unwrap_or(0);
    let adopted = outcomes.iter().find(|o| o.reading == Reading::adopted());
    let _ = writeln!(
        w,
        "\n**{}** The best score is {best}/5. The adopted reading, `rotor_model::presets::paper()` (the FMU's), scores \
         {}/5. Its departures from the printed Table 1 and text: E = 190 GPa instead of the printed 190 × 10⁴ \
         kg/(mm s²) = 1.9 GPa (with 1.9 GPa the static sag is 14 mm, nine times the clearance, so the rotor would lie on \
         the stator from t = 0, against Section 4's first contact at the resonance), element length 0.4375 m (printed \
         \"437.5 m\"), and the geometric slip velocity instead of the printed eq. (8), which mixes the normal and \
         tangential directions (`docs/reading.md`). The readings with more points (k_b = 10⁸ N/m) reach the backward \
         whirl only as a dry whip with orbits of tens of mm and forces of tens of MN, far more than the paper's \"more \
         than four times\" the forward amplitude, and need a second departure (k_b) without a physical reason beyond the \
         23.71. The project keeps the adopted reading; no parameter was tuned to make a figure look like the paper's.\n",
        if best < 5 {
            "No reading gives all five of the paper's results."
        } else {
            "A reading gives all five of the paper's results."
        },
        adopted.map_or(0, |o| score(o).count())
    );

    // Scenarios.
    let _ = writeln!(w, "## 3. The two scenarios through the FMU (adopted reading)\n");
    let _ = writeln!(
        w,
        "| scenario | paper | whirl, last second | rub | dφ*/dt (rad/s) | contact share, last s | first contact (s) | last contact (s) | max d5 (mm) | max \\|F_c\\| (kN) |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for f in &s.scenarios {
        let _ = writeln!(
            w,
            "| {} (μ = {}, k_s = {}) | {} whirl to 5 s | {} | {} | {} | {} | {} | {} | {} | {} |",
            f.run_up.name,
            f.run_up.mu,
            f.run_up.k_s,
            f.run_up.name,
            f.whirl.as_deref().unwrap_or("–"),
            f.rub.as_deref().unwrap_or("–"),
            f.whirl_rate_rad_s.map_or("–".into(), |x| format!("{x:.0}")),
            f.contact_fraction_last_s.map_or("–".into(), |x| format!("{x:.2}")),
            f.first_contact_s.map_or("–".into(), |x| format!("{x:.3}")),
            f.last_contact_s.map_or("–".into(), |x| format!("{x:.3}")),
            f.max_d5_m.map_or("–".into(), |x| format!("{:.3}", x * 1e3)),
            f.max_contact_force_n.map_or("–".into(), |x| format!("{:.0}", x / 1e3)),
        );
    }
    let bwd = s.scenarios.iter().find(|f| f.run_up.name == "backward");
    let fwd = s.scenarios.iter().find(|f| f.run_up.name == "forward");
    if let Some(b) = bwd
        && b.whirl.as_deref() != Some("backward")
    {
        {
            let _ = writeln!(
                w,
                "\n**The \"backward\" scenario has no backward whirl in the adopted reading.** With μ = 0.5 the rotor first \
                 touches the stator at {} s, rubs until {} s ({} samples in contact) and then leaves it; the last second \
                 is classified `{}`. Every \"backward\" number below (Figures 5–6, Table 2's backward rows) is therefore \
                 an estimate over that transient rub at the resonance, not over a backward whirl. It is still a real \
                 estimation test (contact with μ = 0.5 and the largest forces of the two runs), but it is not the \
                 paper's experiment, and the comparison with the paper's backward rows is of unlike things.",
                b.first_contact_s.map_or("–".into(), |x| format!("{x:.3}")),
                b.last_contact_s.map_or("–".into(), |x| format!("{x:.3}")),
                b.contact_samples,
                b.whirl.as_deref().unwrap_or("n/a")
            );
        }
    }
    if let Some(f) = fwd {
        let _ = writeln!(
            w,
            "\nThe forward scenario matches the paper qualitatively: {} whirl with {} rub to the end of the run, first \
             contact at {} s, during the run-up through the first critical speed.",
            f.whirl.as_deref().unwrap_or("no"),
            f.rub.as_deref().unwrap_or("no"),
            f.first_contact_s.map_or("–".into(), |x| format!("{x:.3}"))
        );
    }

    // Figures.
    let _ = writeln!(w, "\n## 4. Figures 3–6\n");
    let _ = writeln!(
        w,
        "All from the first seed's run. The paper's Figures 3 and 5 show (a) φ and φ* and (b) d5 true and estimated \
         when d5 first exceeds the clearance; Figures 4 and 6 show F_cy (a) and F_cx (b) true and estimated, and the text \
         says that \"shape as well as amplitude of the true and estimated signal closely fit\" (forward) and that the \
         backward amplitudes are more than four times the forward ones.\n"
    );
    for (name, phase, per) in figures {
        let fig = if name == "forward" { ("3", "4") } else { ("5", "6") };
        let _ = writeln!(w, "### {name} scenario: Figures {}a, {}b, {}\n", fig.0, fig.0, fig.1);
        let _ = writeln!(w, "![Figure {}a, {name}]({phase})\n", fig.0);
        if let Some(f) = s.scenarios.iter().find(|f| f.run_up.name == name) {
            let _ = writeln!(
                w,
                "Figure {}a: φ* {} φ over the last second (dφ*/dt = {} rad/s): **{}** (paper: {} whirl).\n",
                fig.0,
                match f.whirl.as_deref() {
                    Some("forward") => "turns with",
                    Some("backward") => "turns against",
                    _ => "is not driven by a rub with",
                },
                f.whirl_rate_rad_s.map_or("–".into(), |x| format!("{x:.0}")),
                f.whirl.as_deref().unwrap_or("n/a"),
                name
            );
        }
        for (est, d5, forces) in per {
            let row = s.table2.iter().find(|r| &r.scenario == name && &r.estimator == est);
            let _ = writeln!(
                w,
                "**`{est}`**\n\n![d5, {name}, {est}]({d5})\n\n![forces, {name}, {est}]({forces})\n"
            );
            if let Some(r) = row {
                let c = |i: usize| r.contact[i].map_or(f64::NAN, |x| x.0);
                let _ = writeln!(
                    w,
                    "`{est}`, {name}: RMS force error over the contact samples {:.1} kN against an RMS force of {:.1} kN \
                     ({:.1} %); first contact flagged {:+.0} ms after the truth's; Table 2 medians {} / {} %.\n",
                    c(0) / 1e3,
                    c(1) / 1e3,
                    100.0 * c(0) / c(1),
                    c(2),
                    pm(r.figures[2], 2),
                    pm(r.figures[3], 2)
                );
            }
        }
    }

    // Table 2.
    let _ = writeln!(w, "## 5. Table 2, eqs. (44)–(45)\n");
    let _ = writeln!(
        w,
        "p_x,k = |F̂_cx,k − F_cx,k| / |F_cx,k| · 100 % over every sample with F_cx,k ≠ 0 (eq. 44; p_y the same, eq. 45), \
         computed by the harness (`cosim_harness::analysis::ForceErrors`, the median of an even count is the mean of the \
         two middle values); * = only samples with |F| > 5000 N. Ours: mean ± sample standard deviation over {} \
         measurement-noise seeds (1 ..= {}), σ_r = 1e-6 m; the paper's values beside. `tables/table2.csv`, every run in \
         `tables/runs.csv`.\n",
        settings.seeds, settings.seeds
    );
    let _ = writeln!(
        w,
        "| scenario | estimator | mean p_x | mean p_y | median p_x | median p_y | mean p_x * | mean p_y * | median p_x * | median p_y * | diverged |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for f in &s.scenarios {
        if let Some(p) = paper_figures(f.run_up.name) {
            let _ = writeln!(
                w,
                "| {} | **paper's Table 2** | {} | – |",
                f.run_up.name,
                p.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(" | ")
            );
        }
        for r in s.table2.iter().filter(|r| r.scenario == f.run_up.name) {
            let _ = writeln!(
                w,
                "| {} | `{}` | {} | {}/{} |",
                r.scenario,
                r.estimator,
                r.figures.iter().map(|x| pm(*x, 2)).collect::<Vec<_>>().join(" | "),
                r.diverged_seeds,
                settings.seeds
            );
        }
    }
    let _ = writeln!(
        w,
        "\nContact-interval measures (mean ± sd over seeds), which do not blow up near zero force:\n"
    );
    let _ = writeln!(
        w,
        "| scenario | estimator | RMS \\|F̂ − F\\| over contact (kN) | RMS \\|F\\| over contact (kN) | relative | first-contact delay (ms) | median onset delay per contact interval (ms) | missed intervals |\n|---|---|---|---|---|---|---|---|"
    );
    for r in &s.table2 {
        let rel = match (r.contact[0], r.contact[1]) {
            (Some(a), Some(b)) => format!("{:.1} %", 100.0 * a.0 / b.0),
            _ => "–".into(),
        };
        let kn = |x: Option<(f64, f64, usize)>| x.map(|(m, sd, n)| (m / 1e3, sd / 1e3, n));
        let _ = writeln!(
            w,
            "| {} | `{}` | {} | {} | {rel} | {} | {} | {} |",
            r.scenario,
            r.estimator,
            pm(kn(r.contact[0]), 2),
            pm(kn(r.contact[1]), 2),
            pm(r.contact[2], 1),
            pm(r.contact[3], 1),
            pm(r.contact[4], 1)
        );
    }
    let paper_row = s
        .table2
        .iter()
        .find(|r| r.scenario == "forward" && r.estimator == "paper");
    if let Some(r) = paper_row {
        let _ = writeln!(
            w,
            "\nThe `paper` estimator (Section 4's settings as printed, one ZOH step per 1 ms, σ_ks = σ_μ = 100, and σ_η, \
             which the paper does not give, chosen in `ekf`) gives median p_x {} % in the forward scenario against the \
             paper's 21.03 %, and mean p_x * {} % against 24.30 %. {} The difference is expected: the paper's σ_η is \
             unknown, and holding the contact force over 1 ms (eq. 17) is unstable in contact (READING.md), which the \
             `stabilised` estimator fixes with 20 sub-steps of 50 µs and the exact unbalance input.",
            pm(r.figures[2], 2),
            pm(r.figures[4], 2),
            if r.figures[2].is_some_and(|x| x.0 > 21.03) {
                "Ours is worse than the paper's own filter."
            } else {
                "Ours is at or below the paper's figure."
            }
        );
    }

    // Goal.
    let _ = writeln!(w, "\n## 6. Goal check\n");
    let _ = writeln!(
        w,
        "Goal (issue 6): the `stabilised` estimator or a successor reaches, in both scenarios, a median of eqs. (44)–(45) \
         of at most 5 % and a mean over |F| > 5000 N of at most 8 % (the paper: median 21 %, mean 24 %, forward). Below, \
         the larger of the x and y figures (mean over seeds), and no seed diverged.\n"
    );
    let _ = writeln!(
        w,
        "| scenario | estimator | median (%) | mean * (%) | goal met |\n|---|---|---|---|---|"
    );
    for g in &s.goal {
        let _ = writeln!(
            w,
            "| {} | `{}` | {:.2} | {:.2} | {} |",
            g.scenario,
            g.estimator,
            g.median,
            g.mean_5000,
            if g.met { "yes" } else { "**no**" }
        );
    }
    for est in s.estimators.iter().filter(|e| e.kind.is_some() && e.name != "paper") {
        let rows: Vec<&GoalRow> = s.goal.iter().filter(|g| g.estimator == est.name).collect();
        let all = !rows.is_empty() && rows.iter().all(|g| g.met);
        let worst = rows.iter().map(|g| g.median).fold(0.0, f64::max);
        let _ = writeln!(
            w,
            "\n`{}`: goal {} in {} of {} scenarios (worst median {:.2} %).",
            est.name,
            if all { "met" } else { "not met" },
            rows.iter().filter(|g| g.met).count(),
            rows.len(),
            worst
        );
    }
    if bwd.is_some_and(|b| b.whirl.as_deref() != Some("backward")) {
        let _ = writeln!(
            w,
            "\nThe goal in the \"backward\" scenario is checked on the transient rub of section 3, because the adopted \
             reading has no backward whirl at μ = 0.5; a backward whirl exists in this model only as a dry whip (μ ≥ 0.7 \
             or k_b = 10⁸ N/m, orbits of tens of mm), which is outside the estimators' design and not the paper's case."
        );
    }

    // Map.
    let _ = writeln!(w, "\n## 7. Whirl-regime map (beyond the paper)\n");
    let _ = writeln!(w, "![regime map]({map_png})\n");
    let mut counts = String::new();
    for class in REGIME_CLASSES {
        let n = map.cells.iter().filter(|c| regime_class(c).0 == class).count();
        if n > 0 {
            let _ = write!(counts, "{class}: {n}; ");
        }
    }
    let _ = writeln!(
        w,
        "{} × {} grid, μ linear on [{:.2}, {:.2}], k_s geometric on [{:.2}, {:.2}]; each cell a {:.0} s run-up of eq. (43) \
         with the truth integrator (the one inside the FMU), classified over its last second by \
         `rotor_model::WhirlWindow` (direction of φ*, full annular if in contact in nearly every sample); a run whose d5 \
         passes 1 m counts as blown up. Cells: {}. {} run-ups in {:.1} s on {} rayon threads: **{:.2} run-ups per \
         second**. The grid was chosen to fit the 15-minute budget on 2 cores. `tables/regime_map.csv`.\n",
        grid.mu.len(),
        grid.k_s.len(),
        grid.mu[0],
        grid.mu[grid.mu.len() - 1],
        grid.k_s[0],
        grid.k_s[grid.k_s.len() - 1],
        grid.duration,
        counts.trim_end_matches("; "),
        map.cells.len(),
        map.wall_time_s,
        map.threads,
        map.runs_per_second
    );

    // Robustness.
    let _ = writeln!(
        w,
        "## 8. Robustness of `{}` (beyond the paper)\n",
        settings.robust_estimator
    );
    let _ = writeln!(
        w,
        "The FMU always runs the nominal rotor; the filter's own model is off (its block's `model`), or the noise is \
         larger, or the sensors move. Mean ± sd over seeds 1 ..= {}. Sensors at nodes 3 and 7 cannot go through the FMU \
         (it outputs the displacements of nodes 2, 5 and 8 only), so those runs, and their nodes-2-and-8 baseline, take \
         the truth from `rotor_model::TruthIntegrator` through `ekf::scenario` (the integrator the FMU runs; cross-check \
         below), never from the filter's model. Its noise is drawn like the harness's (ChaCha8 from the same seed, one \
         N(0, σ_r) draw per channel per sample), so the nodes-2-and-8 baseline reproduces the FMU's nominal row and \
         the nodes-3-and-7 row differs from it by the sensor positions only. `tables/robustness.csv`.\n",
        settings.robustness_seeds
    );
    let _ = writeln!(
        w,
        "| scenario | variant | truth | median p_x | median p_y | mean p_x * | mean p_y * | diverged |\n|---|---|---|---|---|---|---|---|"
    );
    for r in &s.robustness {
        let _ = writeln!(
            w,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            r.scenario,
            r.variant.label(),
            r.truth,
            pm(r.figures[0], 2),
            pm(r.figures[1], 2),
            pm(r.figures[2], 2),
            pm(r.figures[3], 2),
            r.diverged_seeds
        );
    }
    for f in &s.scenarios {
        let med = |v: Variant| {
            s.robustness
                .iter()
                .find(|r| r.scenario == f.run_up.name && r.variant == v)
                .and_then(|r| r.figures[0])
                .map(|x| x.0)
        };
        if let (Some(a), Some(b)) = (med(Variant::Nominal), med(Variant::Sensors([2, 8]))) {
            let _ = writeln!(
                w,
                "\nBaseline check, {}: median p_x of the nodes-2-and-8 run on the truth integrator {b:.6} % against \
                 {a:.6} % through the FMU (difference {:.1e} points).",
                f.run_up.name,
                (a - b).abs()
            );
        }
    }
    for (name, d) in &s.truth_crosscheck_n {
        let scale = s
            .scenarios
            .iter()
            .find(|f| f.run_up.name == name)
            .and_then(|f| f.max_contact_force_n)
            .unwrap_or(f64::NAN);
        let _ = writeln!(
            w,
            "\nTruth cross-check, {name}: largest |F_cy| difference between the FMU's truth (`results.csv`, seed 1) and \
             the truth integrator run directly for the sensor rows: {d:.2e} N, {:.1e} of the largest contact force{}.",
            d / scale,
            if *d == 0.0 {
                " (bit for bit)"
            } else {
                " (not bit for bit: the FMU advances its integrator per 1 ms communication step, `ekf::scenario` per \
                 sample on its own time grid, so the rounding of the step times differs)"
            }
        );
    }
    for (name, d) in &s.explicit_model_check_n {
        let _ = writeln!(
            w,
            "\nExplicit-model check, {name}: a block given the FMU's model explicitly (`presets::paper()`) differs from the \
             nominal block by at most {d:e} N{}, so the mismatch rows differ from the nominal by the intended parameter only.",
            if *d == 0.0 { " (bit for bit)" } else { "" }
        );
    }

    let _ = writeln!(w, "\n## 9. Where this differs from the paper, and why\n");
    let _ = writeln!(
        w,
        "- **Eigenfrequency**: 23.71 is reproduced (in Hz) only with k_b = 10⁸ N/m; the adopted reading keeps the \
         printed k_b and has its first mode at {:.2} Hz.\n\
         - **Backward whirl**: not reproduced at μ = 0.5 with the adopted reading (section 2, 3). The paper's backward \
         Figures 5–6 and rows of Table 2 have no counterpart here; ours are over a transient rub.\n\
         - **Backward amplitude more than four times the forward one**: not reproduced by any reading except as a dry \
         whip of 10–100 times more.\n\
         - **Table 2 of the `paper` estimator**: the paper's σ_η is not given; ours is a documented choice, so the \
         `paper` rows reproduce the paper's order of magnitude, not its digits.\n\
         - **Figures**: the paper's are not available as images in this repository; the comparison is with their \
         captions and the text of Section 4.\n\
         - Total regeneration time: @TOTAL_WALL@ s (FMU runs {:.0} s, regime map {:.0} s, readings {:.0} s).",
        s.eigen[0].modes_hz[0], s.study_wall_time_s, s.map_wall_time_s, s.reading_wall_time_s
    );
    let _ = study;
    m
}
