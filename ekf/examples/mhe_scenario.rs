//! Issue 7: the moving-horizon estimator against the `stabilised` EKF on
//! the paper's forward-whirl scenario (Section 4, eqs. 44–45), one truth
//! run per seed. Optional settings: window N, σ_law (N, `inf` drops the
//! contact-law residual), iterations.
//!
//! `cargo run --release -p ekf --example mhe_scenario -- [seeds] [N] [sigma_law] [iterations] [duration_s] [sigma_velocity] [sigma_displacement] [force_substeps]`
//! (default: 1 seed (20210503), N = 10, σ_law = 100 N, 1 iteration, 5 s).

use ekf::scenario::{EstimateSample, evaluate, run_estimator, truth_run};
use ekf::{ContactForceEstimator, EstimatorSettings, MheSettings, MovingHorizonEstimator, StructuredFaer};
use rotor_model::{Rotor, TruthSettings, presets};

fn main() {
    let arg = |i: usize| std::env::args().nth(i);
    let seeds: u64 = arg(1).map_or(1, |s| s.parse().expect("seed count"));
    let mut mhe = MheSettings::default();
    if let Some(n) = arg(2) {
        mhe.window = n.parse().expect("window");
    }
    if let Some(s) = arg(3) {
        mhe.sigma_law = s.parse().expect("sigma_law");
    }
    if let Some(s) = arg(4) {
        mhe.iterations = s.parse().expect("iterations");
    }
    let duration: f64 = arg(5).map_or(5.0, |s| s.parse().expect("duration"));
    if let Some(s) = arg(6) {
        mhe.sigma_velocity = s.parse().expect("sigma_velocity");
    }
    if let Some(s) = arg(7) {
        mhe.sigma_displacement = s.parse().expect("sigma_displacement");
    }
    if let Some(s) = arg(8) {
        mhe.force_substeps = s.parse().expect("force_substeps");
    }
    let rotor = Rotor::new(presets::paper()).expect("paper rotor");
    println!("seed | estimator | median p_x % | median p_y % | mean p_x % | mean p_y % | F_N < 0 | us/sample | stats");
    for i in 0..seeds {
        let seed = 20210503 + i;
        let base = EstimatorSettings::stabilised();
        let run = truth_run(
            &rotor,
            TruthSettings::default(),
            &base.sensor_nodes,
            base.sigma_r,
            base.sample_time,
            duration,
            seed,
        )
        .expect("truth run");
        let mut ekf = ContactForceEstimator::new(&rotor, base.clone(), StructuredFaer::default()).expect("ekf");
        let t = std::time::Instant::now();
        let est = run_estimator(&mut ekf, &run).expect("run");
        let us = t.elapsed().as_secs_f64() / est.len() as f64 * 1e6;
        let m = evaluate(&run, &est);
        println!(
            "{seed} | stabilised | {:.3} | {:.3} | {:.2} | {:.2} | - | {us:.0} |",
            m.px.median, m.py.median, m.px.mean, m.py.mean
        );
        let mut est = MovingHorizonEstimator::new(&rotor, base.clone(), mhe.clone()).expect("mhe");
        let t = std::time::Instant::now();
        let mut negative = 0;
        let samples: Vec<EstimateSample> = run
            .measurements
            .iter()
            .map(|z| {
                let status = est.step(z).expect("step");
                let c = est.contact_estimates()[0];
                // F_N = −F · d̂ / |d̂| (eq. 7): negative means the stator pulls.
                let pos = est.window_state().map(|eta| (eta[16], eta[17]));
                if let Some((y, x)) = pos {
                    let d = y.hypot(x);
                    if d > 0.0 && -(c.fy * y + c.fx * x) / d < 0.0 {
                        negative += 1;
                    }
                }
                EstimateSample { status, contact: c }
            })
            .collect();
        let us = t.elapsed().as_secs_f64() / samples.len() as f64 * 1e6;
        let m = evaluate(&run, &samples);
        println!(
            "{seed} | mhe N={} | {:.3} | {:.3} | {:.2} | {:.2} | {negative} | {us:.0} | {:?}",
            mhe.window,
            m.px.median,
            m.py.median,
            m.px.mean,
            m.py.mean,
            est.stats()
        );
    }
}
