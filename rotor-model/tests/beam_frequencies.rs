//! Natural frequencies of beams with analytic answers.

use std::f64::consts::PI;

use rotor_model::{Rotor, fe, modal, presets};

/// ω_n = (nπ/L)² √(EJ/ρΣ) for a uniform pinned–pinned beam.
fn analytic(n: usize) -> f64 {
    let cfg = presets::uniform_beam(1, 1.0, 0.02);
    let e = &cfg.elements[0];
    (n as f64 * PI / 1.0).powi(2) * (e.youngs_modulus * e.second_moment / (e.density * e.area)).sqrt()
}

/// Pinned ends as exact constraints (y and x of the end nodes), one plane's
/// frequencies (each appears twice, once per plane).
fn pinned_frequencies(n_el: usize) -> Vec<f64> {
    let r = Rotor::new(presets::uniform_beam(n_el, 1.0, 0.02)).unwrap();
    let last = n_el + 1;
    let fixed = [fe::dof_y(1), fe::dof_x(1), fe::dof_y(last), fe::dof_x(last)];
    let w = modal::natural_frequencies_constrained(r.mass(), r.stiffness(), &fixed).unwrap();
    w.chunks(2)
        .map(|p| {
            assert!((p[0] - p[1]).abs() <= 1e-9 * p[1], "planes differ: {p:?}");
            p[0]
        })
        .collect()
}

/// Cubic Hermite elements with the consistent mass matrix converge from
/// above with an eigenvalue error O(h⁴), so the frequency error also falls
/// by 2⁴ = 16 per halving of the element length.
#[test]
fn pinned_pinned_frequencies_converge_at_fourth_order() {
    for mode in 1..=3 {
        let want = analytic(mode);
        let errs: Vec<f64> = [4usize, 8, 16, 32]
            .iter()
            .map(|&n| {
                let w = pinned_frequencies(n)[mode - 1];
                assert!(w > want, "consistent mass converges from above: {w} < {want}");
                (w - want) / want
            })
            .collect();
        for pair in errs.windows(2) {
            let order = (pair[0] / pair[1]).log2();
            assert!(
                (3.8..=4.2).contains(&order),
                "mode {mode}: errors {errs:?}, order {order}"
            );
        }
        println!(
            "mode {mode}: relative errors at 4, 8, 16, 32 elements {:?}",
            errs.iter().map(|e| format!("{e:.2e}")).collect::<Vec<_>>()
        );
    }
}

/// The simulated preset uses penalty bearings; its frequencies agree with the
/// exact constraints.
#[test]
fn penalty_preset_matches_constraints() {
    let r = Rotor::new(presets::pinned_pinned_beam(16)).unwrap();
    let w = r.natural_frequencies().unwrap();
    let exact = pinned_frequencies(16);
    for m in 0..3 {
        let rel = (w[2 * m] - exact[m]).abs() / exact[m];
        assert!(rel < 1e-5, "mode {}: {} vs {} ({rel:.1e})", m + 1, w[2 * m], exact[m]);
    }
}

/// Jeffcott rotor: √(k_eff/m) with the midspan stiffness 48EJ/L³ in series
/// with the two bearings. The shaft's mass is 10⁻⁶ of the disk's.
#[test]
fn jeffcott_natural_frequency() {
    let p = presets::JeffcottParams::standard();
    let r = Rotor::new(presets::jeffcott(p)).unwrap();
    let w = r.natural_frequencies().unwrap();
    let want = p.natural_frequency();
    for &wi in &w[..2] {
        assert!((wi - want).abs() < 2e-6 * want, "{wi} vs {want}");
    }
}

/// Section 4 quotes "lowest eigenfrequency 23.71 [1/s]". This prints the
/// project's first mode in both readings of Table 1 next to it. The project
/// reads "[1/s]" as cycles per second (Hz): in rad/s neither reading comes
/// near (162.45 and 16.42). With E = 190 GPa (adopted) and the printed
/// k_b = 10 × 10⁸ N/m the first mode is 25.86 Hz, 9 % above; with
/// k_b = 10⁸ N/m it is 23.68 Hz, within 0.2 % of the paper's figure, which
/// suggests the paper's computation used k_b = 10⁸ N/m (docs/reading.md).
#[test]
fn paper_first_eigenfrequency_next_to_section_4() {
    let hz = |w: f64| w / (2.0 * PI);
    let steel = Rotor::new(presets::paper()).unwrap().natural_frequencies().unwrap()[0];
    let printed = Rotor::new(presets::paper_table1())
        .unwrap()
        .natural_frequencies()
        .unwrap()[0];
    let mut soft = presets::paper();
    for b in &mut soft.bearings {
        b.stiffness = 1e8;
    }
    let soft = Rotor::new(soft).unwrap().natural_frequencies().unwrap()[0];
    println!("Section 4: lowest eigenfrequency 23.71 [1/s], read as Hz");
    println!(
        "  E = 190 GPa, k_b = 1e9 N/m (adopted): {steel:.2} rad/s = {:.2} Hz",
        hz(steel)
    );
    println!(
        "  E = 1.9 GPa, k_b = 1e9 N/m (as printed): {printed:.2} rad/s = {:.3} Hz",
        hz(printed)
    );
    println!("  E = 190 GPa, k_b = 1e8 N/m: {soft:.2} rad/s = {:.2} Hz", hz(soft));
    // both planes give the same frequency; values of READING.md
    assert!((steel - 162.45).abs() < 0.01, "{steel}");
    assert!((printed - 16.42).abs() < 0.01, "{printed}");
    assert!((hz(soft) - 23.71).abs() < 0.002 * 23.71, "{}", hz(soft));
}

/// With mass-proportional damping only (D = β M), every mode of A is
/// λ = −β/2 ± i √(ω² − β²/4), with ω from the undamped symmetric problem: two
/// independent algorithms (nonsymmetric Schur on A, Cholesky plus symmetric
/// eigenproblem on K, M) must agree.
#[test]
fn proportional_damping_eigenvalues() {
    let mut cfg = presets::paper();
    cfg.rayleigh = rotor_model::Rayleigh { alpha: 0.0, beta: 3.0 };
    for b in &mut cfg.bearings {
        b.damping = 0.0;
    }
    let r = Rotor::new(cfg).unwrap();
    let w = r.natural_frequencies().unwrap();
    let ev = r.damped_eigenvalues().unwrap();
    // A backward-stable nonsymmetric solver on the balanced A is accurate to
    // about ε ‖A‖ in absolute terms for well-conditioned eigenvalues; the
    // unbalanced ‖A‖₁ ≈ 9e10 1/s (stiff rotational DOFs) bounds it at
    // 2e-5 1/s. Allow ten times that.
    let norm_a = r.state_matrix().abs().row_sum().max();
    let tol = 10.0 * f64::EPSILON * norm_a;
    println!("‖A‖₁ = {norm_a:.3e}, tolerance {tol:.1e} 1/s");
    // the first six undamped modes (three per plane) and their pairs
    for (i, &wi) in w.iter().take(6).enumerate() {
        let want_im = (wi * wi - 2.25).sqrt();
        let l = ev[2 * i];
        assert!((l.re + 1.5).abs() < tol, "mode {i}: {l}");
        assert!((l.im.abs() - want_im).abs() < tol, "mode {i}: {l} vs ±{want_im}");
    }
}
