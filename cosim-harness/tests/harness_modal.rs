//! An estimator block with `coordinates = "modal"` runs on `ekf::ModalBackend`
//! (`summary.json` says `backend = "modal"`) and gives the estimates of the
//! physical block (`StructuredFaer`) on the same measurements, along the
//! paper's forward-whirl run into contact (0.8 s, first contact at 0.664 s),
//! for the `paper` and the `stabilised` configuration. Run with `--release`.
//!
//! Tolerance, and its reason (as `ekf/tests/modal_equivalence.rs`, which
//! compares the two filters outside the harness): the two blocks are the
//! same algorithm on two discretisations of the same model (the per-block
//! exponentials of `Λ = T⁻¹ A T` against the exponential of the balanced
//! `A`: 4.4e-12 of the largest entry apart, plus `cond(T) ε`), and the
//! filter amplifies model differences (R = σ_r² = 1e-12 against states of
//! 1e-4 m), so the estimates agree to about 1e-8, not to the last bit.
//! Asserted, with `TOL` = 1e-6 as there: d̂5 relative to the largest d̂5 of
//! the run, k̂_s and μ̂ relative to themselves (at least 1e-3), the forces
//! relative to the largest estimated force of the run; the contact decision
//! Θ̂ and the gated/skipped counts identical; and both blocks saw the same
//! measurements, bit for bit (same seed). Measured (2026-12-13): `paper`
//! d̂5 1.6e-11, k̂_s/μ̂ 3.6e-8, forces 2.1e-10; `stabilised` 2.7e-11,
//! 1.2e-8, 6.4e-10 (printed by the test with `--nocapture`).

mod common;

use common::{Csv, run_scenario};

/// Asserted bound (see the module docs).
const TOL: f64 = 1e-6;

const SCENARIO: &str = r#"
[experiment]
stop_time = 0.8

[[fmu]]
name = "rotor"
file = "builtin:RotorContact"
parameters = { mu = 0.2, k_s = 1.0 }

[[estimator]]
name = "phys"
kind = "KIND"

[[estimator]]
name = "modal"
kind = "KIND"
settings = { coordinates = "modal" }

[record]
variables = ["rotor.Fc_y", "rotor.d5"]
measurements = true
"#;

/// Largest `|a − b|` over the run divided by `scale`.
fn worst(a: &[f64], b: &[f64], scale: impl Fn(usize) -> f64) -> f64 {
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(k, (x, y))| (x - y).abs() / scale(k))
        .fold(0.0, f64::max)
}

fn compare(kind: &str) -> anyhow::Result<()> {
    let tmp = tempfile::tempdir()?;
    let (summary, csv) = run_scenario(tmp.path(), kind, &SCENARIO.replace("KIND", kind))?;
    let (p, m) = (&summary.estimators["phys"], &summary.estimators["modal"]);
    assert_eq!(p.backend, "structured-faer");
    assert_eq!(m.backend, "modal", "coordinates = \"modal\" runs on the modal back end");
    assert!(!summary.diverged);
    assert_eq!(
        (p.gated_updates, p.skipped_updates),
        (m.gated_updates, m.skipped_updates)
    );
    let col = |c: &Csv, n: &str| c.column(n).unwrap();
    for ch in ["y2", "x2", "y8", "x8"] {
        assert_eq!(
            col(&csv, &format!("phys.z.rotor.{ch}")),
            col(&csv, &format!("modal.z.rotor.{ch}")),
            "same seed, same measurements"
        );
    }
    let contact_p = col(&csv, "phys.contact");
    assert_eq!(contact_p, col(&csv, "modal.contact"), "Θ̂ identical");
    let in_contact = contact_p.iter().filter(|c| **c != 0.0).count();
    assert!(
        in_contact > 20,
        "the run reaches the rub: {in_contact} samples with Θ̂ = 1"
    );
    let true_contact = col(&csv, "rotor.Fc_y").iter().filter(|f| **f != 0.0).count();
    assert!(true_contact > 20, "{true_contact} samples of true contact");

    let d5 = col(&csv, "phys.d5");
    let d5_max = d5.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let e_d5 = worst(&d5, &col(&csv, "modal.d5"), |_| d5_max);
    let mut e_par = 0.0f64;
    for n in ["k_s", "mu"] {
        let a = col(&csv, &format!("phys.{n}"));
        e_par = e_par.max(worst(&a, &col(&csv, &format!("modal.{n}")), |k| a[k].abs().max(1e-3)));
    }
    let (fy, fx) = (col(&csv, "phys.Fc_y"), col(&csv, "phys.Fc_x"));
    let f_max = fy.iter().zip(&fx).fold(0.0f64, |a, (y, x)| a.max(y.hypot(*x)));
    assert!(f_max > 100.0, "an estimated contact force: {f_max} N");
    let e_f = worst(&fy, &col(&csv, "modal.Fc_y"), |_| f_max).max(worst(&fx, &col(&csv, "modal.Fc_x"), |_| f_max));
    eprintln!(
        "{kind}: modal against physical over {} samples ({in_contact} in contact): d5 {e_d5:.2e}, k_s/mu {e_par:.2e}, forces {e_f:.2e} (max |F| {f_max:.0} N)",
        d5.len()
    );
    assert!(e_d5 <= TOL, "{kind}: d5 differs by {e_d5:e}");
    assert!(e_par <= TOL, "{kind}: k_s/mu differ by {e_par:e}");
    assert!(e_f <= TOL, "{kind}: forces differ by {e_f:e}");
    Ok(())
}

#[test]
fn modal_blocks_use_the_modal_back_end_and_match_the_physical_ones_paper() -> anyhow::Result<()> {
    compare("paper")
}

#[test]
fn modal_blocks_use_the_modal_back_end_and_match_the_physical_ones_stabilised() -> anyhow::Result<()> {
    compare("stabilised")
}
