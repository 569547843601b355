//! The plane-blocked, full and modal (block-diagonal) representations of
//! the exact linear step give the same trajectory up to rounding, contact
//! included, and the same rub statistics.

use rotor_model::{LinearMethod, Rotor, TruthIntegrator, TruthSettings, presets};

#[test]
fn blocked_and_full_agree() {
    for (name, cfg) in [
        ("paper", presets::paper()),
        ("jeffcott", presets::jeffcott(presets::JeffcottParams::standard())),
        ("pinned beam", {
            let mut c = presets::pinned_pinned_beam(6);
            c.gravity = Some(rotor_model::Gravity::Consistent { g: 9.81 });
            c
        }),
    ] {
        let rotor = Rotor::new(cfg).unwrap();
        let mut full = TruthIntegrator::new(
            &rotor,
            TruthSettings {
                linear: LinearMethod::Full,
                ..Default::default()
            },
        )
        .unwrap();
        let mut blocked = TruthIntegrator::new(
            &rotor,
            TruthSettings {
                linear: LinearMethod::Blocked,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(full.linear_blocks(), 1);
        assert_eq!(blocked.linear_blocks(), 2, "{name}: the y and x planes decouple");
        // the paper rotor touches the stator at 0.663 s; compare just after,
        // before rounding differences grow through the rub
        let t = if name == "paper" { 0.67 } else { 0.2 };
        full.advance_to(t);
        blocked.advance_to(t);
        let (a, b) = (full.state(), blocked.state());
        let rel = (&a - &b).amax() / a.amax();
        println!("{name}: blocked vs full at {t} s: {rel:.2e}");
        assert!(rel < 1e-10, "{name}: differ by {rel:.2e}");
        assert_eq!(full.contact_steps(), blocked.contact_steps());
    }
}

/// Max-relative difference of the displacements (the first n_dof states).
fn rel_displacements(a: &nalgebra::DVector<f64>, b: &nalgebra::DVector<f64>, n_dof: usize) -> f64 {
    let (a, b) = (a.rows(0, n_dof), b.rows(0, n_dof));
    (a - b).amax() / a.amax()
}

fn with(method: LinearMethod) -> TruthSettings {
    TruthSettings {
        linear: method,
        ..Default::default()
    }
}

/// The modal (block-diagonal) step against the blocked one on the paper
/// run-up, before the first contact (0.1 and 0.5 s) and just after it
/// (0.67 s). Measured: 2.2e-11, 4.1e-11 and 8.6e-11 of the largest
/// displacement with Modal's fused multiply–add kernels (2.9e-11, 4.2e-11
/// and 9.2e-11 with the separate multiply and add before, 2026-12-19).
/// Tolerance 1e-9, not 1e-12: both methods carry a relative
/// error of about 2e-11 in their discretisations (the drift from the static
/// sag below: 1.9e-11 and 2.2e-11, cond(T) = 137 for Modal, the balanced
/// 36×36 exponential for Blocked), and these add up over 50,000 sub-steps.
#[test]
fn modal_agrees_with_blocked_before_contact() {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let mut blocked = TruthIntegrator::new(&rotor, with(LinearMethod::Blocked)).unwrap();
    let mut modal = TruthIntegrator::new(&rotor, with(LinearMethod::Modal)).unwrap();
    println!(
        "modal: {} blocks, largest {}, cond(T) {:.1}",
        modal.linear_blocks(),
        modal.linear_max_block(),
        modal.linear_condition()
    );
    // the blocks split each plane (36 states); their sizes are
    // `block_diagonalize`'s choice (14 and 3 with the grouping of
    // 2026-12-12, smaller with later ones)
    assert!(modal.linear_max_block() < rotor.n_states() / 2);
    assert!(modal.linear_blocks() > 2);
    for t in [0.1, 0.5, 0.67] {
        blocked.advance_to(t);
        modal.advance_to(t);
        let rel = rel_displacements(&blocked.state(), &modal.state(), rotor.n_dof());
        println!("modal vs blocked at {t} s: displacements {rel:.3e}");
        assert!(rel < 1e-9, "t = {t}: {rel:.3e}");
    }
    assert!(blocked.contact_steps()[0] > 0);
    assert_eq!(blocked.contact_steps(), modal.contact_steps());
    assert_eq!(blocked.first_contact_time(), modal.first_contact_time());
}

/// Which of Modal and Blocked is closer to the exact answer: a rotor under
/// gravity only, started at its static sag (K d = f_g), stays there.
/// Measured over 0.1 s: Blocked 1.9e-11, Modal 2.2e-11 (2.5e-11 before the
/// fused multiply–add kernels).
#[test]
fn static_sag_is_a_fixed_point() {
    let mut cfg = presets::paper();
    cfg.unbalance.clear();
    let rotor = Rotor::new(cfg).unwrap();
    for method in [LinearMethod::Blocked, LinearMethod::Modal] {
        let mut sim = TruthIntegrator::new(
            &rotor,
            TruthSettings {
                linear: method,
                initial: rotor_model::InitialCondition::StaticSag,
                ..Default::default()
            },
        )
        .unwrap();
        let start = sim.state();
        sim.advance_to(0.1);
        let rel = rel_displacements(&start, &sim.state(), rotor.n_dof());
        println!("{method:?}: drift from the static sag over 0.1 s {rel:.3e}");
        assert!(rel < 1e-10, "{method:?}: {rel:.3e}");
    }
}

#[derive(Debug)]
struct RubStats {
    first_contact: f64,
    whirl_rate: f64,
    contact_fraction: f64,
    mean_force: f64,
}

/// Statistics over the last second of the paper's 5 s run-up, sampled every
/// 0.1 ms (as `tests/truth_convergence.rs`).
fn rub_stats(rotor: &Rotor, method: LinearMethod) -> RubStats {
    let mut sim = TruthIntegrator::new(rotor, with(method)).unwrap();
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
        whirl_rate: sim.whirl_angle() - w0,
        contact_fraction: contact as f64 / samples as f64,
        mean_force: force / samples as f64,
    }
}

/// Over the rub the statistics of the two methods must agree. Measured
/// (μ = 0.2): the same first contact (0.66325 s) and contact fraction
/// (0.3559), whirl rate 219.683745769 vs 219.683745755 rad/s, mean force
/// 50789.7334385 vs 50789.7334369 N (Modal with fused multiply–adds; before,
/// 219.683745754 and 50789.7334370): the synchronous partial rub of this
/// reading is a stable orbit, so the 1e-11 differences do not grow. The
/// tolerances (whirl rate 1e-5, contact fraction 0.005, mean force 1e-3,
/// relative) leave room for a rub that does amplify them
/// (`docs/truth-step.md`) and are still far tighter than the step-size
/// study's 1 %, 0.02 and 5 %.
#[test]
fn modal_rub_statistics_equal_blocked() {
    for mu in [0.2, 0.5] {
        let mut cfg = presets::paper();
        cfg.contacts[0].friction = mu;
        let rotor = Rotor::new(cfg).unwrap();
        let b = rub_stats(&rotor, LinearMethod::Blocked);
        let m = rub_stats(&rotor, LinearMethod::Modal);
        println!("μ = {mu}\n  blocked: {b:?}\n  modal:   {m:?}");
        assert_eq!(b.first_contact, m.first_contact, "μ {mu}");
        // the tolerances of the doc comment (the code had looser ones, 1e-3,
        // 0.01 and 0.02, than it said)
        assert!(
            (b.whirl_rate - m.whirl_rate).abs() <= 1e-5 * b.whirl_rate.abs(),
            "μ {mu}"
        );
        assert!((b.contact_fraction - m.contact_fraction).abs() <= 0.005, "μ {mu}");
        assert!(
            (b.mean_force - m.mean_force).abs() <= 1e-3 * b.mean_force.max(1.0),
            "μ {mu}"
        );
    }
}

/// A snapshot restores only into an integrator of the same linear method
/// (Modal coordinates end in `MODAL_TAG`).
#[test]
fn restore_across_methods_is_refused() {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let mut blocked = TruthIntegrator::new(&rotor, with(LinearMethod::Blocked)).unwrap();
    let mut modal = TruthIntegrator::new(&rotor, with(LinearMethod::Modal)).unwrap();
    blocked.advance_to(0.01);
    modal.advance_to(0.01);
    let err = modal.restore(&blocked.snapshot()).unwrap_err();
    assert!(err.to_string().contains("linear method"), "{err}");
    let err = blocked.restore(&modal.snapshot()).unwrap_err();
    assert!(err.to_string().contains("modal coordinates"), "{err}");
    assert_eq!(modal.snapshot().coords.last(), Some(&rotor_model::MODAL_TAG));
    assert_eq!(modal.snapshot().coords.len(), rotor.n_states() + 1);
}

/// Modal: snapshot and restore are bit-exact through the rub, and
/// `state_into` equals `state`.
#[test]
fn modal_snapshot_restore_is_bit_exact() {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let mut sim = TruthIntegrator::new(&rotor, with(LinearMethod::Modal)).unwrap();
    sim.advance_to(0.7);
    let snap = sim.snapshot();
    sim.advance_to(0.75);
    let want = sim.snapshot();
    let mut out = nalgebra::DVector::zeros(rotor.n_states());
    sim.state_into(&mut out);
    assert_eq!(out, sim.state());
    let mut other = TruthIntegrator::new(&rotor, with(LinearMethod::Modal)).unwrap();
    other.restore(&snap).unwrap();
    other.advance_to(0.75);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&other.snapshot().coords), bits(&want.coords));
    assert_eq!(other.snapshot(), want);
    assert!(want.contact_steps[0] > 0);
}

/// Modal works on every preset, including a free–free shaft (a singular A
/// with defective zero eigenvalues: the rigid-body modes) and the paper's
/// Table 1 as printed, and agrees with Blocked over 0.05 s (displacements;
/// measured: at most 7e-11).
#[test]
fn modal_works_on_every_preset() {
    for (name, cfg) in [
        ("paper table 1", presets::paper_table1()),
        ("jeffcott", presets::jeffcott(presets::JeffcottParams::standard())),
        ("pinned beam", presets::pinned_pinned_beam(6)),
        ("free-free beam", presets::uniform_beam(4, 1.0, 0.02)),
        ("paper 16 elements", presets::paper_refined(2)),
    ] {
        let mut cfg = cfg;
        // a load, so that the state is not zero
        cfg.gravity = Some(rotor_model::Gravity::Consistent { g: 9.81 });
        let rotor = Rotor::new(cfg).unwrap();
        let mut blocked = TruthIntegrator::new(&rotor, with(LinearMethod::Blocked)).unwrap();
        let mut modal = match TruthIntegrator::new(&rotor, with(LinearMethod::Modal)) {
            Ok(m) => m,
            Err(e) => panic!("{name}: {e}"),
        };
        blocked.advance_to(0.05);
        modal.advance_to(0.05);
        let rel = rel_displacements(&blocked.state(), &modal.state(), rotor.n_dof());
        println!(
            "{name}: largest block {}, cond(T) {:.1}, modal vs blocked {rel:.2e}",
            modal.linear_max_block(),
            modal.linear_condition()
        );
        assert!(rel < 1e-9, "{name}: {rel:.3e}");
    }
}
