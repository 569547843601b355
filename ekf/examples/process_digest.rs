//! Bit digest of the estimator's state and covariance after the
//! forward-whirl record's first 1000 samples (the steps 700..1000 are in
//! contact), for every configuration the process model serves: `paper` and
//! `stabilised`, physical (structured faer) and modal coordinates. A kernel
//! change that is meant to be bit for bit the same must print the same
//! digests before and after (issue 8).
//!
//! ```text
//! cargo build --release -p ekf --example process_digest
//! target/release/examples/process_digest
//! ```

use ekf::scenario::truth_run;
use ekf::{Backend, ContactForceEstimator, Coordinates, EstimatorSettings, ModalBackend, StructuredFaer};
use rotor_model::{Rotor, TruthSettings, presets};

/// FNV-1a over the bits of the values.
fn digest(values: impl Iterator<Item = f64>) -> u64 {
    values.fold(0xcbf2_9ce4_8422_2325, |h, v| {
        (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn run<B: Backend + Default>(
    rotor: &Rotor,
    settings: EstimatorSettings,
    zs: &[Vec<f64>],
) -> Result<(u64, u64), Box<dyn std::error::Error>> {
    let mut est = ContactForceEstimator::new(rotor, settings, B::default())?;
    for z in zs {
        est.step(z)?;
    }
    Ok((
        digest(est.state().iter().copied()),
        digest(est.covariance().iter().copied()),
    ))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rotor = Rotor::new(presets::paper())?;
    let run_up = truth_run(&rotor, TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 1.0, 1)?;
    let zs = &run_up.measurements[..1000];
    for name in ["paper", "stabilised"] {
        let physical = match name {
            "paper" => EstimatorSettings::paper(),
            _ => EstimatorSettings::stabilised(),
        };
        let modal = EstimatorSettings {
            coordinates: Coordinates::Modal,
            ..physical.clone()
        };
        let (xp, pp) = run::<StructuredFaer>(&rotor, physical, zs)?;
        let (xm, pm) = run::<ModalBackend>(&rotor, modal, zs)?;
        println!("{name:10} physical x {xp:016x} P {pp:016x}   modal x {xm:016x} P {pm:016x}");
    }
    Ok(())
}
