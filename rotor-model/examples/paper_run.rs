//! Runs the paper's run-up (eq. 43) with the truth integrator and prints the
//! key figures: first modes of both readings of Table 1, static sag, the
//! first-contact time, the whirl over the last second and the wall time.
//!
//! `cargo run --release -p rotor-model --example paper_run -- [mu] [k_s] [rest|sag] [step]`

use rotor_model::{InitialCondition, Rotor, Table1Reading, TruthIntegrator, TruthSettings, presets};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let mu: f64 = args.get(1).map_or(Ok(0.2), |s| s.parse())?;
    let ks: f64 = args.get(2).map_or(Ok(1.0), |s| s.parse())?;
    let initial = match args.get(3).map(String::as_str) {
        Some("sag") => InitialCondition::StaticSag,
        _ => InitialCondition::Rest,
    };
    let step: f64 = args.get(4).map_or(Ok(1e-5), |s| s.parse())?;
    for reading in [Table1Reading::AsPrinted, Table1Reading::Steel] {
        let r = Rotor::new(presets::paper_with(reading))?;
        let w = r.natural_frequencies()?;
        let sag = r.static_deflection()?;
        println!(
            "{reading:?}: first modes {:.2} {:.2} {:.2} rad/s ({:.3} Hz); sag at node 5 {:.3} mm",
            w[0],
            w[2],
            w[4],
            w[0] / (2.0 * std::f64::consts::PI),
            sag[rotor_model::fe::dof_y(5)] * 1e3
        );
    }
    let mut cfg = presets::paper();
    cfg.contacts[0].friction = mu;
    cfg.contacts[0].stiffness_factor = ks;
    let rotor = Rotor::new(cfg)?;
    let mut sim = TruthIntegrator::new(
        &rotor,
        TruthSettings {
            step,
            initial,
            ..Default::default()
        },
    )?;
    println!("linear blocks: {}", sim.linear_blocks());
    let t0 = std::time::Instant::now();
    let mut out = Vec::new();
    for i in 1..=5000 {
        sim.advance_to(i as f64 * 1e-3);
        let f = sim.contact_forces()[0];
        out.push((sim.time(), f.radial, f.fy.hypot(f.fx), sim.whirl_angle(), sim.phi()));
    }
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "5 s in {wall:.3} s wall; first contact {:?}; contact steps {:?}",
        sim.first_contact_time(),
        sim.contact_steps()
    );
    let last: Vec<_> = out.iter().filter(|o| o.0 > 4.0).collect();
    let whirl_rate = (last.last().unwrap().3 - last[0].3) / (last.last().unwrap().0 - last[0].0);
    let omega = rotor.config().speed.omega(5.0);
    let frac = last.iter().filter(|o| o.2 > 0.0).count() as f64 / last.len() as f64;
    let meanf = last.iter().map(|o| o.2).sum::<f64>() / last.len() as f64;
    let maxf = last.iter().map(|o| o.2).fold(0.0, f64::max);
    println!(
        "last second: whirl rate {whirl_rate:.2} rad/s (Ω = {omega:.2}); contact fraction {frac:.3}; mean |F| {meanf:.0} N; max |F| {maxf:.0} N"
    );
    let maxd = out.iter().map(|o| o.1).fold(0.0, f64::max);
    println!("max d5 {:.3} mm", maxd * 1e3);
    for o in out.iter().step_by(250) {
        println!(
            "t {:.3} d5 {:.3} mm |F| {:.0} N phi* {:.1} phi {:.1}",
            o.0,
            o.1 * 1e3,
            o.2,
            o.3,
            o.4
        );
    }
    Ok(())
}
