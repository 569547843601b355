//! Without damping, contact or loads, the exact linear step conserves
//! ½ ḋᵀ M ḋ + ½ dᵀ K d.

use rotor_model::{InitialCondition, Rayleigh, Rotor, TruthIntegrator, TruthSettings, presets};

/// The paper rotor without contact, unbalance or gravity (and, if
/// `undamped`, without any damping), released at rest from the static sag
/// shape of the paper rotor.
fn released_from_sag(undamped: bool) -> (Rotor, TruthIntegrator) {
    let mut cfg = presets::paper();
    if undamped {
        cfg.rayleigh = Rayleigh { alpha: 0.0, beta: 0.0 };
        for b in &mut cfg.bearings {
            b.damping = 0.0;
        }
    }
    cfg.contacts.clear();
    cfg.unbalance.clear();
    cfg.gravity = None;
    let r = Rotor::new(cfg).unwrap();
    let sag = Rotor::new(presets::paper()).unwrap().static_deflection().unwrap();
    let mut eta = vec![0.0; r.n_states()];
    eta[..sag.len()].copy_from_slice(sag.as_slice());
    let settings = TruthSettings {
        initial: InitialCondition::State(eta),
        ..Default::default()
    };
    let sim = TruthIntegrator::new(&r, settings).unwrap();
    (r, sim)
}

#[test]
fn free_vibration_energy_is_conserved() {
    let (r, mut sim) = released_from_sag(true);
    let e0 = r.mechanical_energy(&sim.state());
    let mut worst: f64 = 0.0;
    for i in 1..=100 {
        sim.advance_to(i as f64 * 0.01);
        let e = r.mechanical_energy(&sim.state());
        worst = worst.max((e - e0).abs() / e0);
    }
    println!("energy drift over 1 s (100,000 steps): {worst:.2e} relative");
    assert!(worst < 1e-9, "energy drift {worst:.3e}");
    assert_eq!(sim.steps(), 100_000);
}

/// With damping, energy only decreases.
#[test]
fn damped_free_vibration_loses_energy() {
    let (r, mut sim) = released_from_sag(false);
    let mut last = r.mechanical_energy(&sim.state());
    for i in 1..=50 {
        sim.advance_to(i as f64 * 0.002);
        let e = r.mechanical_energy(&sim.state());
        assert!(e < last, "energy grew at step {i}: {e} > {last}");
        last = e;
    }
}
