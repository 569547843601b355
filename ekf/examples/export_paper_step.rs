//! Writes one step of the paper-configuration contact-force EKF (74 states,
//! 4 measurements) to JSON, for the filterpy baseline
//! (`python/baselines/filterpy_step.py`, issue 8).
//!
//! ```text
//! cargo run --release -p ekf --example export_paper_step -- out/baselines/paper_step.json
//! ```
//!
//! The estimator runs the forward-whirl truth (seed 1) to sample 700
//! (t = 0.700 s, in contact since 0.663 s). The file holds the estimate
//! x̂, P before the next step, the Jacobian F = blockdiag(A_d, I) + ΔF of
//! that step (eq. 20), the propagated state f(x̂) (eq. 17), Q, R, the
//! selected indices of H, the measurement z, and our x̂, P after the step
//! (dense nalgebra back end, eqs. 36–41), against which filterpy's result is
//! compared.

use std::fmt::Write as _;

use ekf::scenario::truth_run;
use ekf::{ContactForceEstimator, DenseNalgebra, EstimatorSettings, JacobianStructure, ProcessModel};
use nalgebra::{DMatrix, DVector};
use rotor_model::{Rotor, TruthSettings, presets};

fn vector(out: &mut String, name: &str, v: &DVector<f64>) {
    write!(out, "\"{name}\": [").unwrap();
    for (i, x) in v.iter().enumerate() {
        write!(out, "{}{x:e}", if i > 0 { "," } else { "" }).unwrap();
    }
    out.push_str("],\n");
}

fn matrix(out: &mut String, name: &str, m: &DMatrix<f64>) {
    write!(out, "\"{name}\": [").unwrap();
    for i in 0..m.nrows() {
        out.push_str(if i > 0 { ",[" } else { "[" });
        for j in 0..m.ncols() {
            write!(out, "{}{:e}", if j > 0 { "," } else { "" }, m[(i, j)]).unwrap();
        }
        out.push(']');
    }
    out.push_str("],\n");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "out/baselines/paper_step.json".into());
    const SAMPLE: usize = 700;
    let rotor = Rotor::new(presets::paper())?;
    let settings = EstimatorSettings::paper();
    let run = truth_run(
        &rotor,
        TruthSettings::default(),
        &settings.sensor_nodes,
        settings.sigma_r,
        settings.sample_time,
        (SAMPLE + 1) as f64 * settings.sample_time,
        1,
    )?;
    let mut est = ContactForceEstimator::new(&rotor, settings.clone(), DenseNalgebra::default())?;
    for z in &run.measurements[..SAMPLE] {
        est.step(z)?;
    }
    let filter = est.filter();
    let (x, p, k) = (filter.state().clone(), filter.covariance().clone(), filter.step_index());
    let n = x.len();
    let mut process = filter.process().clone();
    let mut fx = DVector::zeros(n);
    process.propagate(k, &x, &mut fx);
    let JacobianStructure::BasePlusColumns { base, columns } = process.jacobian_structure() else {
        return Err("the paper configuration declares a base-plus-columns Jacobian".into());
    };
    let mut values = DMatrix::zeros(n, columns.len());
    process.jacobian(k, &x, &mut values);
    let mut f = base;
    for (c, &col) in columns.iter().enumerate() {
        let mut dst = f.column_mut(col);
        dst += values.column(c);
    }
    let in_contact = values.iter().any(|v| *v != 0.0);
    let n_eta = process.n_mechanical();
    let n_dof = n_eta / 2;
    let mut q = DVector::zeros(n);
    for i in 0..n_dof {
        q[i] = settings.sigma_displacement.powi(2);
        q[n_dof + i] = settings.sigma_velocity.powi(2);
    }
    q[n_eta] = settings.sigma_ks.powi(2);
    q[n_eta + 1] = settings.sigma_mu.powi(2);
    let q = DMatrix::from_diagonal(&q);
    let indices: Vec<usize> = settings
        .sensor_nodes
        .iter()
        .flat_map(|&node| [rotor_model::fe::dof_y(node), rotor_model::fe::dof_x(node)])
        .collect();
    let m = indices.len();
    let r = DMatrix::<f64>::identity(m, m) * settings.sigma_r.powi(2);
    let z = DVector::from_column_slice(&run.measurements[SAMPLE]);
    est.step(z.as_slice())?;
    let (x1, p1) = (est.filter().state().clone(), est.filter().covariance().clone());

    let mut s = String::from("{\n");
    writeln!(
        s,
        "\"n\": {n}, \"m\": {m}, \"step\": {k}, \"in_contact\": {in_contact},"
    )?;
    writeln!(
        s,
        "\"indices\": [{}],",
        indices.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",")
    )?;
    vector(&mut s, "x", &x);
    vector(&mut s, "fx", &fx);
    vector(&mut s, "z", &z);
    vector(&mut s, "x_after", &x1);
    matrix(&mut s, "P", &p);
    matrix(&mut s, "F", &f);
    matrix(&mut s, "Q", &q);
    matrix(&mut s, "R", &r);
    matrix(&mut s, "P_after", &p1);
    s.push_str("\"backend\": \"dense-nalgebra\"\n}\n");
    if let Some(dir) = std::path::Path::new(&path).parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&path, s)?;
    println!("wrote {path} (step {k}, in contact: {in_contact})");
    Ok(())
}
