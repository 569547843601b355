//! A truth run for profiling (callgrind), issue 8's profile pass:
//!
//! ```text
//! cargo build --release -p rotor-model --example truth_profile
//! valgrind --tool=callgrind --callgrind-out-file=out/callgrind.truth.blocked \
//!     target/release/examples/truth_profile blocked 0.8
//! callgrind_annotate out/callgrind.truth.blocked | head -40
//! ```
//!
//! Arguments: the linear method (`blocked`, `blocked-gemv`, `full`, `modal`) and the
//! end time in s of the paper run-up (default 0.8: the first contact is at
//! 0.663 s, so the run includes 0.14 s of rub).

use rotor_model::{LinearMethod, Rotor, TruthIntegrator, TruthSettings, presets};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let linear = match args.next().as_deref().unwrap_or("blocked") {
        "blocked" => LinearMethod::Blocked,
        "blocked-gemv" => LinearMethod::BlockedGemv,
        "full" => LinearMethod::Full,
        "modal" => LinearMethod::Modal,
        other => anyhow::bail!("unknown method {other}: blocked, blocked-gemv, full or modal"),
    };
    let end: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.8);
    let rotor = Rotor::new(presets::paper())?;
    let mut sim = TruthIntegrator::new(
        &rotor,
        TruthSettings {
            linear,
            ..Default::default()
        },
    )?;
    let steps = sim.advance_to(end);
    // the bits of the end state, to compare two builds (a change that is
    // meant to be bit for bit the same must print the same line)
    let digest = sim
        .state()
        .iter()
        .chain([sim.whirl_angle(), sim.phi()].iter())
        .fold(0u64, |h, v| h.rotate_left(5) ^ v.to_bits());
    println!(
        "{linear:?}: {steps} sub-steps, {} in contact, whirl angle {:.6} rad, state digest {digest:016x}",
        sim.contact_steps()[0],
        sim.whirl_angle()
    );
    Ok(())
}
