//! The paper's forward-whirl scenario (Section 4, Figures 3–4, Table 2's
//! first row): a truth run of the fine-step integrator (μ = 0.2, k_s = 1,
//! 10 µs), sensors at nodes 2 and 8 with seeded noise σ_r = 1e-6 m sampled
//! at 1 ms, and the estimator in the `paper` or `stabilised` configuration.
//! Prints the d5 tracking error after the first contact, the final k_s and
//! μ, and the mean and median of eqs. (44)–(45); writes the estimates as
//! CSV to `out/ekf/paper_scenario_<config>.csv`.
//!
//! `cargo run --release -p ekf --example paper_scenario -- <paper|stabilised> [key=value ...]`
//!
//! `key=value` pairs override settings (TOML syntax), e.g. `substeps=10`;
//! the environment variable `EKF_SEED` overrides the noise seed.

use ekf::scenario::{evaluate, run_estimator, truth_run};
use ekf::{ContactForceEstimator, EstimatorSettings, StepStatus, StructuredFaer};
use rotor_model::{Rotor, TruthSettings, presets};

/// Seed of the measurement noise.
const SEED: u64 = 20210503;

fn settings_from_args(args: &[String]) -> EstimatorSettings {
    let base = match args.first().map(String::as_str) {
        Some("paper") => EstimatorSettings::paper(),
        _ => EstimatorSettings::stabilised(),
    };
    let mut table: toml::Table = toml::from_str(&base.to_toml_string()).expect("own TOML");
    for kv in args.iter().skip(1) {
        let extra: toml::Table = toml::from_str(kv).expect("key=value in TOML syntax");
        table.extend(extra);
    }
    EstimatorSettings::from_toml_str(&toml::to_string(&table).unwrap()).expect("valid settings")
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().cloned().unwrap_or_else(|| "stabilised".into());
    let settings = settings_from_args(&args);
    let seed = std::env::var("EKF_SEED").map_or(SEED, |s| s.parse().expect("EKF_SEED is an integer"));
    let rotor = Rotor::new(presets::paper()).expect("paper rotor");

    let t0 = std::time::Instant::now();
    let run = truth_run(
        &rotor,
        TruthSettings::default(),
        &settings.sensor_nodes,
        settings.sigma_r,
        settings.sample_time,
        5.0,
        seed,
    )
    .expect("truth run");
    let truth_wall = t0.elapsed().as_secs_f64();

    let t1 = std::time::Instant::now();
    let mut est =
        ContactForceEstimator::new(&rotor, settings.clone(), StructuredFaer::default()).expect("valid estimator");
    let estimates = run_estimator(&mut est, &run).expect("run");
    let wall = t1.elapsed().as_secs_f64();
    let steps = estimates.len();
    let m = evaluate(&run, &estimates);

    println!("configuration: {name}, seed {seed}");
    println!("{}", settings.to_toml_string().trim().replace('\n', "; "));
    println!(
        "truth: first contact {:?} s; {} of {steps} samples in contact; truth run {truth_wall:.2} s",
        run.first_contact,
        run.truth.iter().filter(|t| t.fy != 0.0 || t.fx != 0.0).count()
    );
    let updated = estimates
        .iter()
        .filter(|e| matches!(e.status, StepStatus::Updated { .. }))
        .count();
    println!(
        "estimator: {wall:.2} s for {steps} samples ({:.0} µs per sample, {updated} updates)",
        wall / steps as f64 * 1e6
    );
    if let Some(t) = m.diverged_at {
        let d = estimates.iter().find_map(|e| match &e.status {
            StepStatus::Diverged(d) => Some(d.clone()),
            _ => None,
        });
        println!("DIVERGED at t = {t:.3} s: {d:?}");
    }
    println!(
        "d5 from the first contact on: relative error max {:.3} %, median {:.3} %",
        m.radial_max_rel * 100.0,
        m.radial_median_rel * 100.0
    );
    println!(
        "final k_s = {:.4} (error {:.2} %), mu = {:.4} (error {:.2} %)",
        m.final_ks,
        m.ks_rel_error(&run) * 100.0,
        m.final_mu,
        m.mu_rel_error(&run) * 100.0
    );
    println!(
        "eqs. (44)-(45): mean p_x {:.2} %, p_y {:.2} %; median p_x {:.2} %, p_y {:.2} % (n = {}, {})",
        m.px.mean, m.py.mean, m.px.median, m.py.median, m.px.count, m.py.count
    );
    println!(
        "|F| > 5000 N:  mean p_x {:.2} %, p_y {:.2} %; median p_x {:.2} %, p_y {:.2} % (n = {}, {})",
        m.px_large.mean, m.py_large.mean, m.px_large.median, m.py_large.median, m.px_large.count, m.py_large.count
    );
    println!("filter stats: {:?}", est.filter().stats());
    println!(
        "summary: diverged {} | d5 max {:.2} % | k_s {:.2} % | mu {:.2} % | median p_x {:.2} % p_y {:.2} % | mean p_x {:.2} % p_y {:.2} % | {:.0} us/sample",
        m.diverged_at.map_or("no".to_string(), |t| format!("at {t:.3} s")),
        m.radial_max_rel * 100.0,
        m.ks_rel_error(&run) * 100.0,
        m.mu_rel_error(&run) * 100.0,
        m.px.median,
        m.py.median,
        m.px.mean,
        m.py.mean,
        wall / steps as f64 * 1e6
    );

    let mut csv = String::from("time,d5_true,d5_est,Fy_true,Fy_est,Fx_true,Fx_est,ks_est,mu_est\n");
    for (t, e) in run.truth.iter().zip(&estimates) {
        let c = &e.contact;
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}\n",
            t.time, t.radial, c.radial, t.fy, c.fy, t.fx, c.fx, c.k_s, c.mu
        ));
    }
    std::fs::create_dir_all("out/ekf").unwrap();
    let path = format!("out/ekf/paper_scenario_{name}.csv");
    std::fs::write(&path, csv).unwrap();
    println!("wrote {path}");
}
