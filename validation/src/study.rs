//! Table 2 over measurement-noise seeds and the robustness study, as one
//! set of FMU runs.
//!
//! Each job is one FMU run (one scenario, one seed) through the harness,
//! carrying one estimator block per available estimator, and, for the
//! robustness seeds, the robustness variants of the robustness estimator:
//! its model off by ±5 % in k_b and in the unbalance (the block's own
//! `model`, while the FMU keeps the nominal rotor), and σ_r = 1e-5 m. The
//! sensors at nodes 3 and 7 cannot go through the FMU, which outputs the
//! displacements of nodes 2, 5 and 8 only; those runs (and their nodes 2
//! and 8 baseline) take the truth from `rotor_model::TruthIntegrator`, the
//! integrator the FMU runs, through `ekf::scenario`; [`Study::truth_crosscheck_n`]
//! compares its forces with the FMU's.
//! The truth never comes from the filter's own process model.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use cosim_harness::analysis::{ForceErrorSummary, ForceErrors};
use cosim_harness::scenario::EstimatorKind;
use indicatif::ProgressBar;
use rayon::prelude::*;
use rotor_model::{Rotor, RotorConfig, TruthSettings, presets};
use serde::Serialize;

use crate::ValidationError;
use crate::cosim::{
    ContactMeasures, ResolvedEstimator, ResultsTable, RunUp, SAMPLE_TIME, SIGMA_R, contact_measures, run, scenario,
};

/// A robustness variant of the estimator (the FMU is always nominal).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Variant {
    /// Section 4's set-up: the FMU's model, σ_r = 1e-6 m, sensors at 2 and 8.
    Nominal,
    /// The filter's bearing stiffness k_b times this factor.
    BearingStiffness(f64),
    /// The filter's unbalance m_u times this factor.
    Unbalance(f64),
    /// Measurement noise (and the filter's σ_r), m.
    SigmaR(f64),
    /// Sensors at these nodes, truth from the truth integrator directly.
    Sensors([usize; 2]),
}

impl Variant {
    /// The variants of the robustness study (issue 6), after the nominal.
    pub const STUDY: [Variant; 7] = [
        Variant::BearingStiffness(0.95),
        Variant::BearingStiffness(1.05),
        Variant::Unbalance(0.95),
        Variant::Unbalance(1.05),
        Variant::SigmaR(1e-5),
        Variant::Sensors([2, 8]),
        Variant::Sensors([3, 7]),
    ];

    /// A block-name suffix (letters, digits, `_`, `-`).
    pub fn tag(&self) -> String {
        let pct = |f: f64| {
            let p = ((f - 1.0) * 100.0).round() as i64;
            if p < 0 { format!("m{}", -p) } else { format!("p{p}") }
        };
        match *self {
            Variant::Nominal => "nominal".into(),
            Variant::BearingStiffness(f) => format!("kb_{}", pct(f)),
            Variant::Unbalance(f) => format!("unb_{}", pct(f)),
            Variant::SigmaR(s) => format!("sr_{s:e}").replace('.', "_"),
            Variant::Sensors([a, b]) => format!("nodes_{a}_{b}_direct"),
        }
    }

    /// A label for the tables.
    pub fn label(&self) -> String {
        let pct = |f: f64| format!("{:+.0} %", (f - 1.0) * 100.0);
        match *self {
            Variant::Nominal => "nominal (FMU model, σ_r = 1e-6 m, nodes 2, 8)".into(),
            Variant::BearingStiffness(f) => format!("filter's k_b {}", pct(f)),
            Variant::Unbalance(f) => format!("filter's unbalance m_u {}", pct(f)),
            Variant::SigmaR(s) => format!("σ_r = {s:e} m"),
            Variant::Sensors([a, b]) => format!("sensors at nodes {a}, {b} (truth integrator direct)"),
        }
    }

    /// The filter's rotor model for a model variant.
    fn model(&self) -> Option<RotorConfig> {
        let mut cfg = presets::paper();
        match *self {
            Variant::BearingStiffness(f) => {
                for b in &mut cfg.bearings {
                    b.stiffness *= f;
                }
            }
            Variant::Unbalance(f) => {
                for u in &mut cfg.unbalance {
                    u.mass *= f;
                }
            }
            _ => return None,
        }
        Some(cfg)
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct StudySettings {
    /// The scenarios (Section 4's two).
    pub scenarios: Vec<RunUp>,
    /// The estimators, resolved against the harness.
    pub estimators: Vec<ResolvedEstimator>,
    /// Measurement-noise seeds of Table 2.
    pub seeds: Vec<u64>,
    /// The estimator of the robustness study (a name in `estimators`).
    pub robust_estimator: String,
    /// Seeds of the robustness study (empty: no robustness study).
    pub robustness_seeds: Vec<u64>,
    /// Scenarios of the robustness study (names in `scenarios`).
    pub robustness_scenarios: Vec<String>,
    /// The robustness variants.
    pub variants: Vec<Variant>,
    /// Check that a block given the FMU's model explicitly equals the
    /// nominal block bit for bit (costs one more estimator per robustness run).
    pub check_explicit_model: bool,
    /// Folder for the runs.
    pub runs_dir: PathBuf,
}

/// One estimator block of one run, evaluated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlockResult {
    /// Scenario name.
    pub scenario: String,
    /// Noise seed.
    pub seed: u64,
    /// Estimator name.
    pub estimator: String,
    /// Variant.
    pub variant: Variant,
    /// Where the truth came from: `fmu` or `truth-integrator`.
    pub truth: &'static str,
    /// Whether the filter diverged.
    pub diverged: bool,
    /// Eqs. (44)–(45).
    pub errors: ForceErrorSummary,
    /// Contact-interval measures (`None` for the direct runs' when not computed).
    pub contact: Option<ContactMeasures>,
}

/// What the FMU did in one scenario (from the harness's summary, first seed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioFacts {
    /// The scenario.
    pub run_up: RunUp,
    /// Whirl over the last second.
    pub whirl: Option<String>,
    /// Rub over the last second.
    pub rub: Option<String>,
    /// Mean dφ*/dt over the last second, rad/s.
    pub whirl_rate_rad_s: Option<f64>,
    /// Share of the last second in contact.
    pub contact_fraction_last_s: Option<f64>,
    /// First contact, s.
    pub first_contact_s: Option<f64>,
    /// Last sample in contact, s.
    pub last_contact_s: Option<f64>,
    /// Largest d5, m.
    pub max_d5_m: Option<f64>,
    /// Largest |F_c|, N.
    pub max_contact_force_n: Option<f64>,
    /// Clearance, m.
    pub clearance_m: f64,
    /// Samples in contact over the run.
    pub contact_samples: usize,
}

/// The study's results.
#[derive(Debug, Clone)]
pub struct Study {
    /// Every block of every run.
    pub blocks: Vec<BlockResult>,
    /// Per scenario: what the FMU did.
    pub facts: Vec<ScenarioFacts>,
    /// Per scenario: the first seed's `results.csv` (for the figures).
    pub first_seed_tables: Vec<(String, ResultsTable)>,
    /// Largest |F_c| difference between the FMU's truth and the truth
    /// integrator's, per scenario (first robustness seed), N; 0 = bit for bit.
    pub truth_crosscheck_n: Vec<(String, f64)>,
    /// Blocks given the FMU's model explicitly that differ from the nominal
    /// block: (scenario, largest |ΔF̂|, N) (0 = bit for bit).
    pub explicit_model_check_n: Vec<(String, f64)>,
    /// Wall time of the runs, s.
    pub wall_time_s: f64,
}

enum Job {
    Fmu {
        run_up: RunUp,
        seed: u64,
        robust: bool,
    },
    Direct {
        run_up: RunUp,
        seed: u64,
        nodes: [usize; 2],
    },
}

impl Job {
    fn cost(&self) -> f64 {
        match self {
            Job::Fmu { run_up, robust, .. } => run_up.mu * if *robust { 3.0 } else { 1.0 },
            Job::Direct { run_up, .. } => run_up.mu * 0.3,
        }
    }
}

/// Runs Table 2 and the robustness study. `bar` counts communication steps.
pub fn run_study(s: &StudySettings, bar: &ProgressBar) -> Result<Study, ValidationError> {
    let start = std::time::Instant::now();
    let robust = s
        .estimators
        .iter()
        .find(|e| e.name == s.robust_estimator && e.kind.is_some());
    let mut jobs = Vec::new();
    for run_up in &s.scenarios {
        let robust_here = robust.is_some() && s.robustness_scenarios.iter().any(|n| n == run_up.name);
        for &seed in &s.seeds {
            jobs.push(Job::Fmu {
                run_up: *run_up,
                seed,
                robust: robust_here && s.robustness_seeds.contains(&seed),
            });
        }
        if !robust_here {
            continue;
        }
        for &seed in &s.robustness_seeds {
            if !s.seeds.contains(&seed) {
                jobs.push(Job::Fmu {
                    run_up: *run_up,
                    seed,
                    robust: true,
                });
            }
            for v in &s.variants {
                if let Variant::Sensors(nodes) = v {
                    jobs.push(Job::Direct {
                        run_up: *run_up,
                        seed,
                        nodes: *nodes,
                    });
                }
            }
        }
    }
    jobs.sort_by(|a, b| b.cost().total_cmp(&a.cost()));
    let steps = |r: &RunUp| (r.duration / SAMPLE_TIME).round() as u64;
    bar.set_length(
        jobs.iter()
            .map(|j| match j {
                Job::Fmu { run_up, .. } | Job::Direct { run_up, .. } => steps(run_up) + 1,
            })
            .sum(),
    );
    let first_seed = s.seeds.first().copied();
    let tables: Mutex<Vec<(String, ResultsTable)>> = Mutex::new(Vec::new());
    let facts: Mutex<Vec<ScenarioFacts>> = Mutex::new(Vec::new());
    // (scenario, seed, truth F_y series) of the FMU and of the integrator, for the crosscheck.
    let fmu_truth: Mutex<Vec<(String, u64, Vec<f64>)>> = Mutex::new(Vec::new());
    let direct_truth: Mutex<Vec<(String, u64, Vec<f64>)>> = Mutex::new(Vec::new());
    let explicit: Mutex<Vec<(String, f64)>> = Mutex::new(Vec::new());
    let results: Vec<Vec<BlockResult>> = jobs
        .par_iter()
        .map(|job| -> Result<Vec<BlockResult>, ValidationError> {
            match job {
                Job::Fmu {
                    run_up,
                    seed,
                    robust: with_robust,
                } => {
                    let mut blocks = Vec::new();
                    let mut meta = Vec::new();
                    for e in &s.estimators {
                        if let Some(b) = e.block(&e.name, SIGMA_R, *seed) {
                            meta.push((e.name.clone(), Variant::Nominal));
                            blocks.push(b);
                        }
                    }
                    if *with_robust && let Some(r) = robust {
                        for v in &s.variants {
                            let mut b = match v {
                                Variant::SigmaR(sr) => r.block(&format!("{}-{}", r.name, v.tag()), *sr, *seed),
                                Variant::BearingStiffness(_) | Variant::Unbalance(_) => {
                                    r.block(&format!("{}-{}", r.name, v.tag()), SIGMA_R, *seed)
                                }
                                _ => None,
                            };
                            if let Some(b) = &mut b {
                                b.model = v.model();
                                meta.push((r.name.clone(), *v));
                            }
                            blocks.extend(b);
                        }
                        if s.check_explicit_model
                            && let Some(mut b) = r.block(&format!("{}-explicit_model", r.name), SIGMA_R, *seed)
                        {
                            b.model = Some(presets::paper());
                            blocks.push(b);
                        }
                    }
                    let dir = s.runs_dir.join(format!("{}-seed{seed}", run_up.name));
                    let res = run(scenario(run_up, &blocks)?, &dir, &mut |d| bar.inc(d))?;
                    let mut out = Vec::new();
                    for (b, (estimator, variant)) in blocks.iter().zip(&meta) {
                        let e = &res.summary.estimators[&b.name];
                        out.push(BlockResult {
                            scenario: run_up.name.to_owned(),
                            seed: *seed,
                            estimator: estimator.clone(),
                            variant: *variant,
                            truth: "fmu",
                            diverged: e.diverged,
                            errors: e.errors,
                            contact: Some(contact_measures(&res.table, &b.name)?),
                        });
                    }
                    if let Some(r) = robust.filter(|_| s.check_explicit_model && *with_robust) {
                        let a = res.table.column(&format!("{}.Fc_y", r.name))?;
                        let b = res.table.column(&format!("{}-explicit_model.Fc_y", r.name))?;
                        let d = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
                        explicit.lock().expect("no panics").push((run_up.name.to_owned(), d));
                    }
                    if *with_robust {
                        fmu_truth.lock().expect("no panics").push((
                            run_up.name.to_owned(),
                            *seed,
                            res.table.column("rotor.Fc_y")?.to_vec(),
                        ));
                    }
                    if Some(*seed) == first_seed {
                        facts.lock().expect("no panics").push(scenario_facts(run_up, &res)?);
                        tables
                            .lock()
                            .expect("no panics")
                            .push((run_up.name.to_owned(), res.table));
                    } else {
                        // Only the first seed's CSV is kept (the figures); the
                        // others' numbers are in runs.csv.
                        let _ = std::fs::remove_file(cosim_harness::Summary::results_csv(&dir));
                    }
                    Ok(out)
                }
                Job::Direct { run_up, seed, nodes } => {
                    let r = robust.expect("direct jobs only with a robustness estimator");
                    let (block, truth_fy) = direct_run(run_up, r, *seed, *nodes)?;
                    bar.inc(steps(run_up) + 1);
                    if *nodes == [2, 8] {
                        direct_truth
                            .lock()
                            .expect("no panics")
                            .push((run_up.name.to_owned(), *seed, truth_fy));
                    }
                    Ok(block.into_iter().collect())
                }
            }
        })
        .collect::<Result<_, _>>()?;
    let mut truth_crosscheck_n = Vec::new();
    let fmu_truth = fmu_truth.into_inner().expect("no panics");
    for (name, seed, direct) in direct_truth.into_inner().expect("no panics") {
        if let Some((_, _, f)) = fmu_truth.iter().find(|(n, s, _)| *n == name && *s == seed)
            && !truth_crosscheck_n.iter().any(|(n, _)| *n == name)
        {
            // The FMU's CSV has t0 as its first row; the direct run starts at t1.
            let d = f[1..]
                .iter()
                .zip(&direct)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            truth_crosscheck_n.push((name, d));
        }
    }
    let mut facts = facts.into_inner().expect("no panics");
    facts.sort_by_key(|f| s.scenarios.iter().position(|r| r.name == f.run_up.name));
    let mut first_seed_tables = tables.into_inner().expect("no panics");
    first_seed_tables.sort_by_key(|(n, _)| s.scenarios.iter().position(|r| r.name == n));
    let mut blocks: Vec<BlockResult> = results.into_iter().flatten().collect();
    blocks.sort_by(|a, b| {
        let pos = |x: &BlockResult| s.scenarios.iter().position(|r| r.name == x.scenario);
        (pos(a), &a.estimator, a.variant.tag(), a.seed).cmp(&(pos(b), &b.estimator, b.variant.tag(), b.seed))
    });
    Ok(Study {
        blocks,
        facts,
        first_seed_tables,
        truth_crosscheck_n,
        explicit_model_check_n: explicit.into_inner().expect("no panics"),
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

fn scenario_facts(run_up: &RunUp, res: &crate::cosim::RunResult) -> Result<ScenarioFacts, ValidationError> {
    let t = res.table.column("time")?;
    let c = res.table.column("rotor.contact")?;
    let last = (0..t.len()).rev().find(|&k| c[k] != 0.0).map(|k| t[k]);
    let m = &res.summary;
    Ok(ScenarioFacts {
        run_up: *run_up,
        whirl: m.whirl.clone(),
        rub: m.rub.clone(),
        whirl_rate_rad_s: m.whirl_rate_rad_s,
        contact_fraction_last_s: m.contact_fraction_last_s,
        first_contact_s: m.first_contact_s,
        last_contact_s: last,
        max_d5_m: m.max_d5_m,
        max_contact_force_n: m.max_contact_force_n,
        clearance_m: m.clearance_m.unwrap_or(f64::NAN),
        contact_samples: c.iter().filter(|&&v| v != 0.0).count(),
    })
}

/// The sensors variant: truth integrator → noisy measurements at `nodes`
/// (`ekf::scenario`: ChaCha8 from `seed`, one N(0, σ_r) draw per channel per
/// sample, as the harness draws it) → the robustness estimator with the
/// FMU's model. Returns the block and the truth F_cy series.
fn direct_run(
    run_up: &RunUp,
    r: &ResolvedEstimator,
    seed: u64,
    nodes: [usize; 2],
) -> Result<(Option<BlockResult>, Vec<f64>), ValidationError> {
    let mut cfg = presets::paper();
    cfg.contacts[0].friction = run_up.mu;
    cfg.contacts[0].stiffness_factor = run_up.k_s;
    let truth_rotor = Rotor::new(cfg)?;
    let truth = ekf::scenario::truth_run(
        &truth_rotor,
        TruthSettings::default(),
        &nodes,
        SIGMA_R,
        SAMPLE_TIME,
        run_up.duration,
        seed,
    )?;
    let fy: Vec<f64> = truth.truth.iter().map(|t| t.fy).collect();
    // The estimator's settings exactly as the harness builds them for this kind.
    let kind: Result<EstimatorKind, _> = toml::Value::String(r.kind.clone().unwrap_or_default()).try_into();
    let Ok(kind) = kind else {
        return Ok((None, fy));
    };
    if kind == EstimatorKind::Mhe {
        // `ekf::scenario::run_estimator` drives a `ContactForceEstimator`;
        // building one from the `mhe` kind's settings would silently run its
        // arrival EKF instead of the moving-horizon estimator.
        return Err(ValidationError::RunFailed {
            run: format!("{}-{}-nodes_{}_{}", run_up.name, r.name, nodes[0], nodes[1]),
            reason: "the sensors variant (truth integrator direct) supports EKF kinds only, not `mhe`; \
                     choose an EKF kind as the robustness estimator"
                .into(),
        });
    }
    let overrides: toml::Table = toml::from_str(&r.settings).expect("parsed when resolved");
    let mut settings = cosim_harness::EkfEstimator::settings(kind, &overrides, SIGMA_R, SAMPLE_TIME, &r.name)?;
    settings.sensor_nodes = nodes.to_vec();
    let mut est =
        ekf::ContactForceEstimator::new(&Rotor::new(presets::paper())?, settings, ekf::StructuredFaer::default())?;
    let samples = ekf::scenario::run_estimator(&mut est, &truth)?;
    let mut errors = ForceErrors::default();
    let mut diverged = false;
    for (t, e) in truth.truth.iter().zip(&samples) {
        errors.push(t.fy, t.fx, e.contact.fy, e.contact.fx);
        diverged |= matches!(e.status, ekf::StepStatus::Diverged(_));
    }
    Ok((
        Some(BlockResult {
            scenario: run_up.name.to_owned(),
            seed,
            estimator: r.name.clone(),
            variant: Variant::Sensors(nodes),
            truth: "truth-integrator",
            diverged,
            errors: errors.summary(),
            contact: None,
        }),
        fy,
    ))
}

/// Mean and sample standard deviation (n − 1) of the finite values; `None`
/// if there are none (sd `NaN` for one value).
pub fn mean_sd(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64, usize)> {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    Some((m, sd, v.len()))
}

/// Table 2's eight figures of one block, in the paper's column order
/// (mean p_x, mean p_y, median p_x, median p_y; all steps, then |F| > 5000 N).
pub fn table2_figures(e: &ForceErrorSummary) -> [Option<f64>; 8] {
    [
        e.mean_px,
        e.mean_py,
        e.median_px,
        e.median_py,
        e.mean_px_5000,
        e.mean_py_5000,
        e.median_px_5000,
        e.median_py_5000,
    ]
}

/// The paper's Table 2 (Spiller & Söffker 2021): rows forward, backward,
/// forward *, backward * (* = |F| > 5000 N); columns mean p_x, mean p_y,
/// median p_x, median p_y, in percent.
pub const PAPER_TABLE_2: [(&str, bool, [f64; 4]); 4] = [
    ("forward", false, [219.54, 257.34, 21.03, 21.01]),
    ("backward", false, [78.89, 80.51, 15.89, 16.36]),
    ("forward", true, [24.30, 24.21, 16.90, 17.09]),
    ("backward", true, [22.44, 23.05, 12.26, 13.06]),
];

/// The paper's Table 2 figures of `scenario` in [`table2_figures`] order.
pub fn paper_figures(scenario: &str) -> Option<[f64; 8]> {
    let row = |large: bool| {
        PAPER_TABLE_2
            .iter()
            .find(|(n, l, _)| *n == scenario && *l == large)
            .map(|r| r.2)
    };
    let (a, b) = (row(false)?, row(true)?);
    Some([a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]])
}

/// Where the runs of a study go.
pub fn runs_dir(out: &Path) -> PathBuf {
    out.join("runs")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_sd() {
        let (m, sd, n) = mean_sd([1.0, 2.0, 3.0, f64::NAN]).unwrap();
        assert_eq!((m, n), (2.0, 3));
        assert!((sd - 1.0).abs() < 1e-15);
        assert!(mean_sd([f64::NAN]).is_none());
        assert!(mean_sd([4.0]).unwrap().1.is_nan());
    }

    #[test]
    fn variant_tags_are_block_names() {
        let ok = |s: &str| s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        for v in Variant::STUDY {
            assert!(ok(&v.tag()), "{}", v.tag());
        }
        assert_eq!(Variant::BearingStiffness(0.95).tag(), "kb_m5");
        assert_eq!(Variant::Unbalance(1.05).tag(), "unb_p5");
        let m = Variant::BearingStiffness(1.05).model().unwrap();
        let p = presets::paper();
        assert_eq!(m.bearings[0].stiffness, 1.05 * p.bearings[0].stiffness);
        assert_eq!(m.unbalance, p.unbalance);
        let u = Variant::Unbalance(0.95).model().unwrap();
        assert_eq!(u.unbalance[0].mass, 0.95 * p.unbalance[0].mass);
        assert_eq!(u.bearings, p.bearings);
    }

    #[test]
    fn paper_table_2_as_printed() {
        let f = paper_figures("forward").unwrap();
        assert_eq!(f[2], 21.03);
        assert_eq!(f[4], 24.30);
        assert_eq!(paper_figures("backward").unwrap()[7], 13.06);
        assert!(paper_figures("other").is_none());
    }
}
