//! Writes the paper rotor's state-space model and the reference statistics
//! of our truth integrator to JSON, for the numpy/scipy baseline
//! (`python/baselines/numpy_truth.py`, issue 8).
//!
//! ```text
//! cargo run --release -p rotor-model --example export_truth_model -- out/baselines/truth_model.json
//! ```
//!
//! The file holds A and B of eq. (13) (row-major), the input layout, the
//! contact plane, the unbalance and the speed profile, and what our
//! integrator gives for the 5 s run-up at 10 µs: the state at 0.5 s
//! (before the first contact), the first-contact time, and over the last
//! second the whirl rate, the contact fraction and the mean |F_c| (sampled
//! every 0.1 ms), the statistics `docs/truth-step.md` compares.

use std::fmt::Write as _;

use rotor_model::fe::{dof_x, dof_y};
use rotor_model::{Rotor, SpeedProfile, TruthIntegrator, TruthSettings, presets};

fn matrix(out: &mut String, m: &nalgebra::DMatrix<f64>) {
    out.push('[');
    for i in 0..m.nrows() {
        if i > 0 {
            out.push(',');
        }
        out.push('[');
        for j in 0..m.ncols() {
            if j > 0 {
                out.push(',');
            }
            write!(out, "{:e}", m[(i, j)]).unwrap();
        }
        out.push(']');
    }
    out.push(']');
}

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "out/baselines/truth_model.json".into());
    let rotor = Rotor::new(presets::paper())?;
    let cfg = rotor.config();
    let layout = rotor.input_layout();
    let plane = &cfg.contacts[0];
    let unb = &cfg.unbalance[0];
    let SpeedProfile::RunUp { omega_final, tau } = cfg.speed else {
        anyhow::bail!("the paper preset has a run-up profile");
    };
    let n = rotor.n_dof();
    let node = plane.node;

    // Reference run of our integrator (default settings: 10 µs, blocked).
    let settings = TruthSettings::default();
    let h = settings.step;
    let mut sim = TruthIntegrator::new(&rotor, settings)?;
    sim.advance_to(0.5);
    let eta_05 = sim.state();
    sim.advance_to(4.0);
    let (w0, c0) = (sim.whirl_angle(), sim.contact_steps()[0]);
    let mut force_sum = 0.0;
    let mut samples = 0usize;
    for k in 1..=10_000 {
        sim.advance_to(4.0 + k as f64 * 1e-4);
        let f = sim.contact_forces()[0];
        force_sum += f.fy.hypot(f.fx);
        samples += 1;
    }
    let whirl_rate = sim.whirl_angle() - w0;
    let contact_fraction = (sim.contact_steps()[0] - c0) as f64 / 100_000.0;

    let mut s = String::from("{\n");
    writeln!(s, "\"n_dof\": {n},")?;
    writeln!(s, "\"h\": {h:e},")?;
    writeln!(s, "\"duration\": 5.0,")?;
    s.push_str("\"A\": ");
    matrix(&mut s, rotor.state_matrix());
    s.push_str(",\n\"B\": ");
    matrix(&mut s, rotor.input_matrix());
    s.push_str(",\n");
    let u = &layout.unbalance[0];
    writeln!(s, "\"unbalance_cols\": [{}, {}],", u.start, u.start + 1)?;
    writeln!(s, "\"gravity_col\": {},", layout.gravity.expect("gravity"))?;
    let c = &layout.contacts[0];
    writeln!(s, "\"contact_cols\": [{}, {}],", c.start, c.start + 1)?;
    writeln!(s, "\"n_inputs\": {},", layout.n_inputs)?;
    writeln!(
        s,
        "\"contact_dofs\": [{}, {}, {}, {}],",
        dof_y(node),
        dof_x(node),
        n + dof_y(node),
        n + dof_x(node)
    )?;
    writeln!(s, "\"clearance\": {:e},", plane.clearance)?;
    writeln!(s, "\"rotor_radius\": {:e},", plane.rotor_radius)?;
    writeln!(s, "\"k_s\": {:e},", plane.stiffness_factor)?;
    writeln!(s, "\"mu\": {:e},", plane.friction)?;
    writeln!(s, "\"unbalance_me\": {:e},", unb.mass * unb.eccentricity)?;
    writeln!(s, "\"unbalance_phase\": {:e},", unb.phase)?;
    writeln!(s, "\"omega_final\": {omega_final:e},")?;
    writeln!(s, "\"tau\": {tau:e},")?;
    s.push_str("\"ours\": {\n");
    write!(s, "\"eta_0_5\": [")?;
    for (i, v) in eta_05.iter().enumerate() {
        write!(s, "{}{v:e}", if i > 0 { "," } else { "" })?;
    }
    writeln!(s, "],")?;
    writeln!(
        s,
        "\"first_contact\": {:e},",
        sim.first_contact_time().unwrap_or(f64::NAN)
    )?;
    writeln!(s, "\"whirl_rate_4_5\": {whirl_rate:e},")?;
    writeln!(s, "\"contact_fraction_4_5\": {contact_fraction:e},")?;
    writeln!(s, "\"mean_force_4_5\": {:e}", force_sum / samples as f64)?;
    s.push_str("}\n}\n");
    if let Some(dir) = std::path::Path::new(&path).parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&path, s)?;
    println!("wrote {path}");
    Ok(())
}
