//! Issue 7: the P-metric projection against the plain clamp at equal
//! settings on the paper's forward-whirl scenario (Section 4, eqs. 44–45).
//! For each seed one truth run; then the `stabilised` estimator with
//! `bound_enforcement` = clamp, project and project-covariance (every other
//! setting equal). Prints the median and mean of eqs. (44)–(45), the
//! number of estimated samples with a negative normal force, how often the
//! bounds were active, and the wall time per sample.
//!
//! `cargo run --release -p ekf --example constrained_scenario -- [seeds]`
//! (default: 3 seeds, 20210503 + i).

use ekf::scenario::{evaluate, run_estimator, truth_run};
use ekf::{BoundEnforcement, ContactForceEstimator, EstimatorSettings, StructuredFaer};
use rotor_model::{Rotor, TruthSettings, presets};

fn main() {
    let seeds: u64 = std::env::args().nth(1).map_or(3, |s| s.parse().expect("seed count"));
    let rotor = Rotor::new(presets::paper()).expect("paper rotor");
    let methods = [
        ("clamp", BoundEnforcement::Clamp),
        ("project", BoundEnforcement::Project),
        ("project-covariance", BoundEnforcement::ProjectCovariance),
    ];
    println!(
        "seed | method | median p_x % | median p_y % | mean p_x % | mean p_y % | F_N < 0 | bound events | us/sample"
    );
    let mut medians = vec![Vec::new(); methods.len()];
    for i in 0..seeds {
        let seed = 20210503 + i;
        let base = EstimatorSettings::stabilised();
        let run = truth_run(
            &rotor,
            TruthSettings::default(),
            &base.sensor_nodes,
            base.sigma_r,
            base.sample_time,
            5.0,
            seed,
        )
        .expect("truth run");
        for (k, (name, method)) in methods.iter().enumerate() {
            let settings = EstimatorSettings {
                bound_enforcement: *method,
                ..base.clone()
            };
            let mut est = ContactForceEstimator::new(&rotor, settings, StructuredFaer::default()).expect("estimator");
            let t = std::time::Instant::now();
            let estimates = run_estimator(&mut est, &run).expect("run");
            let us = t.elapsed().as_secs_f64() / estimates.len() as f64 * 1e6;
            let m = evaluate(&run, &estimates);
            // Normal force F_N = −(F · d̂/|d̂|) of eq. (7): negative means pulling.
            let negative = estimates
                .iter()
                .filter(|e| e.contact.in_contact && e.contact.k_s < 0.0)
                .count();
            let events = match est.projection_stats() {
                Some(s) => format!("{} solved, {} fallbacks", s.solved, s.fallbacks),
                None => format!("{} clamped", est.filter().stats().clamped_entries),
            };
            println!(
                "{seed} | {name} | {:.3} | {:.3} | {:.2} | {:.2} | {negative} | {events} | {us:.0}",
                m.px.median, m.py.median, m.px.mean, m.py.mean
            );
            medians[k].push(0.5 * (m.px.median + m.py.median));
        }
    }
    for (k, (name, _)) in methods.iter().enumerate() {
        let mut v = medians[k].clone();
        v.sort_by(f64::total_cmp);
        println!(
            "{name}: median over seeds of (median p_x + median p_y)/2 = {:.3} %",
            v[v.len() / 2]
        );
    }
}
