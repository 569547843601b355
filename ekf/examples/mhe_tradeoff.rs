//! Issue 7: accuracy against time per step of the moving-horizon estimator
//! for window lengths N and force grids S, with the `stabilised` EKF as
//! reference, on one forward-whirl truth run (Section 4, 5 s, noise seed
//! 1). Accuracy: the median of eq. (44) over F_cx ≠ 0 (Table 2). Time: wall
//! time per step of the whole run, measured here (the criterion bench
//! `cargo bench -p ekf --bench mhe -- rotor_step` times the steps in the
//! rub). Writes `docs/mhe-tradeoff.png` and prints the table.
//!
//! `cargo run --release -p ekf --example mhe_tradeoff -- [out.png]`

use std::time::Instant;

use ekf::scenario::{EstimateSample, evaluate, run_estimator, truth_run};
use ekf::{ContactForceEstimator, EstimatorSettings, MheSettings, MovingHorizonEstimator, StructuredFaer};
use plotters::prelude::*;
use plotters::style::FontStyle;
use rotor_model::{Rotor, TruthSettings, presets};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/mhe-tradeoff.png".into());
    let rotor = Rotor::new(presets::paper())?;
    let s = EstimatorSettings::stabilised();
    let run = truth_run(
        &rotor,
        TruthSettings::default(),
        &s.sensor_nodes,
        s.sigma_r,
        1e-3,
        5.0,
        1,
    )?;
    let mut ekf = ContactForceEstimator::new(&rotor, s.clone(), StructuredFaer::default())?;
    let t = Instant::now();
    let est = run_estimator(&mut ekf, &run)?;
    let ekf_ms = t.elapsed().as_secs_f64() / est.len() as f64 * 1e3;
    let ekf_px = evaluate(&run, &est).px.median;
    println!("| estimator | N | S | median p_x % | ms per step |");
    println!("| stabilised EKF | – | – | {ekf_px:.3} | {ekf_ms:.3} |");
    let mut points = Vec::new();
    for (window, force_substeps) in [(5, 1), (5, 2), (5, 4), (10, 2), (10, 4), (20, 4), (10, 8)] {
        let mhe = MheSettings {
            window,
            force_substeps,
            ..MheSettings::default()
        };
        let mut est = MovingHorizonEstimator::new(&rotor, s.clone(), mhe)?;
        let t = Instant::now();
        let mut samples = Vec::with_capacity(run.measurements.len());
        for z in &run.measurements {
            let status = est.step(z)?;
            samples.push(EstimateSample {
                status,
                contact: est.contact_estimates()[0],
            });
        }
        let ms = t.elapsed().as_secs_f64() / samples.len() as f64 * 1e3;
        let px = evaluate(&run, &samples).px.median;
        println!("| mhe | {window} | {force_substeps} | {px:.3} | {ms:.3} |");
        points.push((window, force_substeps, ms, px));
    }

    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| "the embedded DejaVu Sans font is invalid")?;
    let root = BitMapBackend::new(&out, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let t_max = points.iter().map(|p| p.2).fold(ekf_ms, f64::max) * 1.15;
    let px_max = points.iter().map(|p| p.3).fold(ekf_px, f64::max) * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "MHE accuracy vs time per step (forward whirl, 5 s, seed 1)",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.0..px_max)?;
    chart
        .configure_mesh()
        .x_desc("wall time per step (ms), whole run, 2 shared cores")
        .y_desc("median p_x, eq. (44) (%)")
        .draw()?;
    let goal = 0.7 * ekf_px;
    chart.draw_series(LineSeries::new(
        [(0.0, goal), (t_max, goal)],
        ShapeStyle::from(&RGBColor(44, 160, 44)).stroke_width(1),
    ))?;
    chart.draw_series(LineSeries::new(
        [(1.0, 0.0), (1.0, px_max)],
        ShapeStyle::from(&RGBColor(128, 128, 128)).stroke_width(1),
    ))?;
    chart.draw_series(std::iter::once(Circle::new(
        (ekf_ms, ekf_px),
        6,
        RGBColor(214, 39, 40).filled(),
    )))?;
    chart.draw_series(std::iter::once(Text::new(
        "stabilised EKF",
        (ekf_ms, ekf_px * 1.03),
        ("sans-serif", 15),
    )))?;
    chart.draw_series(std::iter::once(Text::new(
        "goal: 30 % below the EKF",
        (t_max * 0.6, goal * 0.95),
        ("sans-serif", 15),
    )))?;
    for &(n, sub, ms, px) in &points {
        chart.draw_series(std::iter::once(Circle::new(
            (ms, px),
            5,
            RGBColor(31, 119, 180).filled(),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("N={n}, S={sub}"),
            (ms, px * 1.03),
            ("sans-serif", 14),
        )))?;
    }
    root.present()?;
    println!("wrote {out}");
    Ok(())
}
