//! Bit-exact replay: anchored sub-steps, snapshot and restore.

use rotor_model::{Rotor, TruthIntegrator, TruthSettings, presets};

fn sim() -> TruthIntegrator {
    TruthIntegrator::new(&Rotor::new(presets::paper()).unwrap(), TruthSettings::default()).unwrap()
}

/// A master whose communication points carry rounding (FMPy's
/// 0.1000000000000003 s) gets exactly the trajectory of exact points: the
/// sub-steps fall at t0 + k h.
#[test]
fn communication_points_with_rounding_give_the_same_trajectory() {
    let mut exact = sim();
    let mut sloppy = sim();
    let mut t_sloppy = 0.0;
    for i in 1..=15 {
        exact.advance_to(i as f64 * 0.1);
        t_sloppy += 0.1000000000000003; // accumulates like a master's sum
        sloppy.advance_to(t_sloppy);
        assert_eq!(exact.steps(), sloppy.steps());
        assert_eq!(exact.snapshot(), sloppy.snapshot(), "after {i} steps");
    }
    // slightly short points land on the same grid point, too
    let mut short = sim();
    short.advance_to(0.1 - 1e-15);
    assert_eq!(short.steps(), 10_000);
    // many tiny communication steps equal one big one
    let mut tiny = sim();
    for i in 1..=1000 {
        tiny.advance_to(i as f64 * 1e-4);
    }
    let mut big = sim();
    big.advance_to(0.1);
    assert_eq!(tiny.snapshot(), big.snapshot());
}

/// Save at 1 s (in contact from 0.66 s), run to 1.5 s, restore, run again:
/// bit-identical, including the contact counters and the whirl angle.
#[test]
fn snapshot_restore_is_bit_exact() {
    let mut s = sim();
    s.advance_to(1.0);
    let saved = s.snapshot();
    s.advance_to(1.5);
    let first = (s.snapshot(), s.contact_forces());
    s.restore(&saved).unwrap();
    assert_eq!(s.time(), 1.0);
    s.advance_to(1.5);
    assert_eq!(s.snapshot(), first.0);
    assert_eq!(s.contact_forces(), first.1);
    assert!(s.contact_steps()[0] > 0, "the run must include contact");
    // into a fresh integrator
    let mut fresh = sim();
    fresh.restore(&saved).unwrap();
    fresh.advance_to(1.5);
    assert_eq!(fresh.snapshot(), first.0);
}

/// reset() gives back the start: a second run is bit-identical.
#[test]
fn reset_replays_exactly() {
    let mut s = sim();
    s.advance_to(0.8);
    let a = s.snapshot();
    s.set_contact_parameters(0, 2.0, 0.4).unwrap();
    s.reset().unwrap();
    assert_eq!(s.contact_parameters(0), [1.0, 0.2]);
    s.advance_to(0.8);
    assert_eq!(s.snapshot(), a);
}

/// The snapshot must come from the same rotor.
#[test]
fn restore_rejects_a_foreign_snapshot() {
    let other = TruthIntegrator::new(
        &Rotor::new(presets::pinned_pinned_beam(4)).unwrap(),
        TruthSettings::default(),
    )
    .unwrap();
    let mut s = sim();
    assert!(s.restore(&other.snapshot()).is_err());
}
