//! Convergence of the truth integrator (module docs of `truth.rs`,
//! `docs/truth-step.md`). Run in release mode: 5 s runs at 5 µs are
//! 1,000,000 sub-steps.

use rotor_model::{Rotor, TruthIntegrator, TruthSettings, presets};

fn run_to(rotor: &Rotor, step: f64, t: f64) -> TruthIntegrator {
    let mut sim = TruthIntegrator::new(
        rotor,
        TruthSettings {
            step,
            ..Default::default()
        },
    )
    .unwrap();
    sim.advance_to(t);
    sim
}

/// Before the first contact the only approximation is the cubic Hermite
/// interpolation of the unbalance force over a sub-step, so the error at a
/// fixed time falls as h⁴ (a held force would give h¹, a linear one h²).
#[test]
fn converges_at_fourth_order_before_contact() {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let t = 0.5; // first contact is at 0.663 s
    let reference = run_to(&rotor, 1.25e-5, t);
    assert!(reference.first_contact_time().is_none());
    let want = reference.state();
    let n = rotor.n_dof();
    let scale = want.rows(0, n).amax();
    let errs: Vec<f64> = [4e-4, 2e-4, 1e-4]
        .iter()
        .map(|&h| {
            let sim = run_to(&rotor, h, t);
            assert!((sim.time() - t).abs() < 1e-12);
            (sim.state() - &want).rows(0, n).amax() / scale
        })
        .collect();
    let orders: Vec<f64> = errs.windows(2).map(|p| (p[0] / p[1]).log2()).collect();
    println!("errors at h = 400, 200, 100 µs: {errs:?}; observed orders {orders:?}");
    for p in &orders {
        assert!((3.7..=4.3).contains(p), "observed order {p}, errors {errs:?}");
    }
    // and at the default 10 µs the pre-contact error is at rounding level
    let sim = run_to(&rotor, 1e-5, t);
    let e = (sim.state() - &want).rows(0, n).amax() / scale;
    assert!(e < 1e-9, "10 µs vs 12.5 µs: {e:.2e}");
}

#[derive(Debug)]
struct RubStats {
    first_contact: f64,
    whirl_rate: f64,
    contact_fraction: f64,
    mean_force: f64,
}

/// Statistics over the last second of the paper's 5 s run-up, sampled every
/// 0.1 ms.
fn rub_stats(rotor: &Rotor, step: f64) -> RubStats {
    let mut sim = TruthIntegrator::new(
        rotor,
        TruthSettings {
            step,
            ..Default::default()
        },
    )
    .unwrap();
    sim.advance_to(4.0);
    let w0 = sim.whirl_angle();
    let (mut contact, mut force, mut samples) = (0usize, 0.0, 0usize);
    for i in 1..=10_000 {
        sim.advance_to(4.0 + i as f64 * 1e-4);
        let f = sim.contact_forces()[0];
        samples += 1;
        if f.in_contact {
            contact += 1;
            force += f.fy.hypot(f.fx);
        }
    }
    RubStats {
        first_contact: sim.first_contact_time().unwrap(),
        whirl_rate: (sim.whirl_angle() - w0) / 1.0,
        contact_fraction: contact as f64 / samples as f64,
        mean_force: force / samples as f64,
    }
}

/// After contact the trajectory is sensitive to rounding, so runs with
/// different steps separate; the statistics a user relies on must not.
#[test]
fn rub_statistics_converge_with_the_step() {
    for mu in [0.2, 0.5] {
        let mut cfg = presets::paper();
        cfg.contacts[0].friction = mu;
        let rotor = Rotor::new(cfg).unwrap();
        let fine = rub_stats(&rotor, 5e-6);
        let default = rub_stats(&rotor, 1e-5);
        let coarse = rub_stats(&rotor, 2e-5);
        println!("μ = {mu}\n  5 µs: {fine:?}\n 10 µs: {default:?}\n 20 µs: {coarse:?}");
        for (h, s) in [(1e-5, &default), (2e-5, &coarse)] {
            assert!(
                (s.first_contact - fine.first_contact).abs() <= h,
                "μ {mu}, h {h}: first contact"
            );
            assert_eq!(
                s.whirl_rate.signum(),
                fine.whirl_rate.signum(),
                "μ {mu}, h {h}: whirl direction"
            );
            assert!(
                (s.whirl_rate - fine.whirl_rate).abs() <= 0.01 * fine.whirl_rate.abs(),
                "μ {mu}, h {h}: whirl rate"
            );
            assert!(
                (s.contact_fraction - fine.contact_fraction).abs() <= 0.02,
                "μ {mu}, h {h}: contact fraction"
            );
            assert!(
                (s.mean_force - fine.mean_force).abs() <= 0.05 * fine.mean_force.max(1.0),
                "μ {mu}, h {h}: mean force"
            );
        }
    }
}
