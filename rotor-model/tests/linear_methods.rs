//! The plane-blocked and full representations of the exact linear step give
//! the same trajectory up to rounding, contact included.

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
        let mut blocked = TruthIntegrator::new(&rotor, TruthSettings::default()).unwrap();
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
