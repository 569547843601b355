//! The NIS of the estimators on the paper's two scenarios (Section 4,
//! 5 s, μ = 0.2 forward and μ = 0.5 backward whirl), gate off: the
//! measurement behind the outlier gate's threshold
//! (`EstimatorSettings::nis_gate_probability`, χ²(4) at 1 − 1e-6 = 33.4).
//! Prints mean, quantiles, the largest values with their times (is the
//! contact onset among them?) and the counts over several thresholds.
//! About 10 s in release, so not in CI:
//!
//! ```text
//! cargo test --release -p ekf --test robustness_nis_survey -- --ignored --nocapture
//! ```

use ekf::scenario::truth_run;
use ekf::{ContactForceEstimator, EstimatorSettings, StepStatus, StructuredFaer};
use rotor_model::{Rotor, TruthSettings, presets};

#[test]
#[ignore]
fn nis_of_the_paper_scenarios() {
    for mu in [0.2, 0.5] {
        let mut cfg = presets::paper();
        cfg.contacts[0].friction = mu;
        let rotor = Rotor::new(cfg).unwrap();
        let run = truth_run(&rotor, TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 5.0, 20210503).unwrap();
        let fc = run.first_contact.unwrap();
        for (name, s) in [
            ("stabilised", EstimatorSettings::stabilised()),
            ("paper", EstimatorSettings::paper()),
        ] {
            let s = EstimatorSettings {
                nis_gate_probability: 0.0,
                ..s
            };
            let mut est = ContactForceEstimator::new(&rotor, s, StructuredFaer::default()).unwrap();
            let mut nis = Vec::new();
            for (k, z) in run.measurements.iter().enumerate() {
                if let StepStatus::Updated { nis: v } = est.step(z).unwrap() {
                    nis.push((k, v));
                }
            }
            let mut all: Vec<f64> = nis.iter().map(|x| x.1).collect();
            all.sort_by(f64::total_cmp);
            let q = |p: f64| all[((all.len() as f64 - 1.0) * p) as usize];
            println!(
                "mu = {mu}, {name}: {} updates, NIS mean {:.3e}, median {:.3e}, 99 % {:.3e}, 99.9 % {:.3e}, max {:.3e}",
                all.len(),
                all.iter().sum::<f64>() / all.len() as f64,
                q(0.5),
                q(0.99),
                q(0.999),
                q(1.0)
            );
            let onset = nis
                .iter()
                .filter(|(k, _)| ((*k + 1) as f64 * 1e-3 - fc).abs() <= 0.05)
                .map(|x| x.1)
                .fold(0.0, f64::max);
            println!("   largest NIS within 50 ms of the first contact ({fc} s): {onset:.3e}");
            let mut top = nis.clone();
            top.sort_by(|a, b| b.1.total_cmp(&a.1));
            for (k, v) in top.iter().take(5) {
                println!("   t = {:.3} s: NIS {v:.3e}", (*k + 1) as f64 * 1e-3);
            }
            let over = |g: f64| all.iter().filter(|&&v| v > g).count();
            println!(
                "   over 13.28 (p = 1e-2): {}, over 18.47 (1e-3): {}, over 33.38 (1e-6): {}",
                over(13.28),
                over(18.47),
                over(33.38)
            );
        }
    }
}
