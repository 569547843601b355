//! Structural properties of the assembled matrices (eqs. A2–A11).

use nalgebra::DMatrix;
use rotor_model::{Rotor, modal, presets};

fn asym(a: &DMatrix<f64>) -> f64 {
    let diff = (a - a.transpose()).amax();
    if diff == 0.0 { 0.0 } else { diff / a.amax() }
}

fn rotors() -> Vec<(&'static str, Rotor)> {
    let mut uneven = presets::paper();
    // elements of different lengths, areas and moduli: any mesh, not only eight
    for (i, e) in uneven.elements.iter_mut().enumerate() {
        e.length *= 0.7 + 0.1 * i as f64;
        e.youngs_modulus *= 1.0 + 0.05 * i as f64;
    }
    vec![
        ("paper", Rotor::new(presets::paper()).unwrap()),
        ("paper as printed", Rotor::new(presets::paper_table1()).unwrap()),
        ("uneven", Rotor::new(uneven).unwrap()),
        ("beam 13", Rotor::new(presets::pinned_pinned_beam(13)).unwrap()),
        (
            "jeffcott",
            Rotor::new(presets::jeffcott(presets::JeffcottParams::standard())).unwrap(),
        ),
    ]
}

#[test]
fn mass_stiffness_damping_are_symmetric() {
    for (name, r) in rotors() {
        for (what, m) in [("M", r.mass()), ("K", r.stiffness()), ("D", r.damping())] {
            let s = asym(m);
            assert!(s == 0.0, "{name}: {what} asymmetry {s}");
        }
        let (m0, k0) = r.free_shaft();
        assert_eq!(asym(m0), 0.0, "{name}: M0");
        assert_eq!(asym(k0), 0.0, "{name}: K0");
    }
}

#[test]
fn mass_is_positive_definite() {
    for (name, r) in rotors() {
        let ev = r.mass().clone().symmetric_eigenvalues();
        assert!(ev.min() > 0.0, "{name}: smallest eigenvalue of M {}", ev.min());
        assert!(r.mass().clone().cholesky().is_some(), "{name}");
    }
}

/// The free–free shaft has exactly four rigid-body modes: a translation and
/// a rotation in each plane. The fifth eigenvalue of K0 (relative to M0) is a
/// real bending mode, far from zero.
#[test]
fn free_free_k0_has_exactly_four_zero_modes() {
    for (name, r) in rotors() {
        let (m0, k0) = r.free_shaft();
        let w = modal::natural_frequencies(m0, k0).unwrap();
        let wmax = w[w.len() - 1];
        let zero = w.iter().filter(|&&x| x < 1e-6 * wmax).count();
        assert_eq!(zero, 4, "{name}: {:?}", &w[..6]);
        assert!(
            w[4] > 1e-3 * w[w.len() / 2],
            "{name}: fifth frequency {} is not a bending mode",
            w[4]
        );
    }
}

#[test]
fn stiffness_with_bearings_is_positive_definite() {
    for (name, r) in rotors() {
        let ev = r.stiffness().clone().symmetric_eigenvalues();
        assert!(ev.min() > 0.0, "{name}: smallest eigenvalue of K {}", ev.min());
    }
}

/// The total mass of the paper geometry (Table 1) is ρ Σ l summed, 1,740 kg,
/// while the gravity load of eq. (4) uses m = 863 kg: both stay visible.
#[test]
fn paper_mass_and_gravity_load() {
    let r = Rotor::new(presets::paper()).unwrap();
    let n = r.n_dof();
    // translational mass: 1ᵀ M 1 over the y coordinates
    let mut ones = nalgebra::DVector::zeros(n);
    for node in 1..=r.n_nodes() {
        ones[rotor_model::fe::dof_y(node)] = 1.0;
    }
    let mass = ones.dot(&(r.mass() * &ones));
    let want = 7850.0 * 0.4375 * (2.0 * 159_043e-6 + 6.0 * 31_416e-6);
    assert!((mass - want).abs() < 1e-9 * want, "{mass} vs {want}");
    assert!((mass - 1740.0).abs() < 2.0);
    let g = r.gravity_load().sum();
    assert!((g - 863.0 * 9.81).abs() < 1e-9 * g, "gravity load {g}");
    // + y is down: all gravity on y, none on x or rotations
    for node in 1..=r.n_nodes() {
        let y = rotor_model::fe::dof_y(node);
        assert!((r.gravity_load()[y] - 863.0 * 9.81 / 9.0).abs() < 1e-9);
        assert_eq!(r.gravity_load()[y + 1], 0.0);
    }
}
