//! Static gravity sag and the steady unbalance response against closed forms.

use nalgebra::{Complex, DMatrix, DVector};
use rotor_model::{
    Bearing, Gravity, InitialCondition, Rotor, SpeedProfile, TruthIntegrator, TruthSettings, Unbalance, fe, presets,
};

/// Uniform beam on two end springs k under its own weight w = ρ Σ g per
/// metre (consistent load): midspan deflection 5 w L⁴/(384 E J) + w L/(2k).
/// Cubic Hermite elements with consistent loads are nodally exact for a
/// uniform load, so the agreement is to rounding.
#[test]
fn static_sag_matches_beam_theory() {
    for n_el in [2usize, 4, 8, 16] {
        let mut cfg = presets::uniform_beam(n_el, 2.0, 0.05);
        let k = 5e7;
        cfg.bearings = vec![
            Bearing {
                node: 1,
                stiffness: k,
                damping: 0.0,
            },
            Bearing {
                node: n_el + 1,
                stiffness: k,
                damping: 0.0,
            },
        ];
        cfg.gravity = Some(Gravity::Consistent { g: 9.81 });
        let e = cfg.elements[0].clone();
        let r = Rotor::new(cfg).unwrap();
        let d = r.static_deflection().unwrap();
        let (l, w): (f64, f64) = (2.0, e.density * e.area * 9.81);
        let mid = n_el / 2 + 1;
        let want = 5.0 * w * l.powi(4) / (384.0 * e.youngs_modulus * e.second_moment) + w * l / (2.0 * k);
        let got = d[fe::dof_y(mid)];
        assert!((got - want).abs() < 1e-10 * want, "{n_el} elements: {got} vs {want}");
        // +y is down: the sag is positive, and nothing moves in x
        assert!(got > 0.0);
        assert!(d[fe::dof_x(mid)].abs() < 1e-15 * want);
    }
}

/// The paper rotor's sag at node 5 in both readings (docs/reading.md).
#[test]
fn paper_sag_in_both_readings() {
    let steel = Rotor::new(presets::paper()).unwrap().static_deflection().unwrap()[fe::dof_y(5)];
    let printed = Rotor::new(presets::paper_table1())
        .unwrap()
        .static_deflection()
        .unwrap()[fe::dof_y(5)];
    assert!((steel * 1e3 - 0.145).abs() < 0.001, "{steel}");
    assert!((printed * 1e3 - 14.03).abs() < 0.01, "{printed}");
    assert!(printed > 9.0 * 1.55e-3, "as printed, the rotor lies on the stator");
}

/// H(iΩ) = (K − Ω² M + iΩ D)⁻¹ on the physical coordinates.
fn frf(r: &Rotor, omega: f64) -> DMatrix<Complex<f64>> {
    let n = r.n_dof();
    let z = DMatrix::from_fn(n, n, |i, j| {
        Complex::new(
            r.stiffness()[(i, j)] - omega * omega * r.mass()[(i, j)],
            omega * r.damping()[(i, j)],
        )
    });
    z.try_inverse().unwrap()
}

/// At constant speed without contact, after the transient, y5 and x5 follow
/// Re(H(iΩ) F̂ e^{iΩt}) with F̂ the phasor of m_u Ω² γ [sin Ωt, cos Ωt]:
/// F̂_x = m_u Ω² γ, F̂_y = −i m_u Ω² γ. Checked over one revolution.
#[test]
fn steady_unbalance_response_matches_frf() {
    for (name, mut cfg, omega, node) in [
        ("paper", presets::paper(), 120.0, 5usize),
        ("paper above critical", presets::paper(), 200.0, 5),
        (
            "jeffcott",
            presets::jeffcott(presets::JeffcottParams::standard()),
            150.0,
            2,
        ),
    ] {
        cfg.contacts.clear();
        cfg.gravity = None;
        cfg.speed = SpeedProfile::Constant { omega };
        let Unbalance {
            mass,
            eccentricity,
            node: un,
            ..
        } = cfg.unbalance[0].clone();
        let r = Rotor::new(cfg).unwrap();
        let mut sim = TruthIntegrator::new(
            &r,
            TruthSettings {
                initial: InitialCondition::Rest,
                ..Default::default()
            },
        )
        .unwrap();
        let h = frf(&r, omega);
        let amp = mass * eccentricity * omega * omega;
        let mut f = DVector::from_element(r.n_dof(), Complex::new(0.0, 0.0));
        f[fe::dof_y(un)] = Complex::new(0.0, -amp);
        f[fe::dof_x(un)] = Complex::new(amp, 0.0);
        let x = &h * f;
        let (py, px) = (x[fe::dof_y(node)], x[fe::dof_x(node)]);
        sim.advance_to(3.0); // transients decay as e^{-ζωt}
        let period = 2.0 * std::f64::consts::PI / omega;
        let scale = py.norm().max(px.norm());
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            sim.advance_steps(((period / 200.0) / 1e-5).ceil() as u64);
            let t = sim.time();
            let e = Complex::new(0.0, omega * t).exp();
            let m = sim.node_motion(node);
            worst = worst.max((m.y - (py * e).re).abs()).max((m.x - (px * e).re).abs());
        }
        println!(
            "{name}: |H F| = {:.4e} m, worst deviation {:.2e} relative",
            scale,
            worst / scale
        );
        assert!(
            worst < 1e-6 * scale,
            "{name}: deviation {worst:.3e} of amplitude {scale:.3e}"
        );
        // the orbit is circular for isotropic bearings: |y| = |x|
        assert!((py.norm() - px.norm()).abs() < 1e-9 * scale);
    }
}
