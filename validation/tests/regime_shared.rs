//! The regime map sets the truth integrator up once (μ and k_s enter only
//! the contact force) and runs a copy per cell with the cell's (k_s, μ).
//! Each cell must be the run of a rotor built from scratch with those
//! parameters, bit for bit.
//!
//! `cargo test --release -p validation --test regime_shared`

use rotor_model::{Rotor, TruthSettings, presets};
use validation::{RegimeSettings, run_regime_map, run_up_summary};

#[test]
fn shared_set_up_is_the_fresh_run_bit_for_bit() {
    let base = presets::paper();
    let truth = TruthSettings::default();
    // 1.2 s: first contact at 0.66 s, so every cell rubs for half a second
    let s = RegimeSettings {
        mu: vec![0.1, 0.6],
        k_s: vec![0.5, 2.0],
        duration: 1.2,
        sample: 1e-4,
    };
    let map = run_regime_map(&base, &truth, &s).unwrap();
    assert_eq!(map.cells.len(), 4);
    for cell in &map.cells {
        let mut cfg = base.clone();
        cfg.contacts[0].friction = cell.mu;
        cfg.contacts[0].stiffness_factor = cell.k_s;
        let fresh = run_up_summary(&Rotor::new(cfg).unwrap(), truth.clone(), s.duration, s.sample).unwrap();
        assert_eq!(cell.run, fresh, "cell mu {} k_s {}", cell.mu, cell.k_s);
        assert!(
            fresh.first_contact.is_some(),
            "cell mu {} k_s {}: no rub",
            cell.mu,
            cell.k_s
        );
    }
    // the cells see their own parameters: different (μ, k_s), different rub
    let forces: Vec<u64> = map
        .cells
        .iter()
        .map(|c| c.run.max_force_last_second.to_bits())
        .collect();
    for (i, a) in forces.iter().enumerate() {
        for b in &forces[i + 1..] {
            assert_ne!(a, b, "two cells with the same largest force: {forces:?}");
        }
    }
}
