//! Profile target of the contact-force estimate read after every step (the
//! co-simulation harness reads it once per communication step, issue 8):
//! runs the forward-whirl record's first 1000 samples through the modal
//! estimator and reads the estimate of the first plane after each step in
//! three ways, each in a function of its own for a callgrind toggle:
//! `read_strided`, the way `contact_estimates` computed it up to session 6
//! (the node motion from [`ekf::RotorProcess::node_motion`], four strided
//! rows of `T`), `read_all` ([`ContactForceEstimator::contact_estimates`],
//! a list) and `read_one` ([`ContactForceEstimator::contact_estimate`]).
//! Prints how many reads gave the same bits all three ways.
//!
//! ```text
//! cargo build --release -p ekf --example contact_estimate_profile
//! valgrind --tool=callgrind --toggle-collect='*read_one*' target/release/examples/contact_estimate_profile
//! ```
//!
//! Under callgrind, the instruction count of a toggle divided by 1000 is
//! the cost of one read (session 6: 9,894 strided, 754 for `read_one`).

use ekf::scenario::truth_run;
use ekf::{ContactEstimate, ContactForceEstimator, Coordinates, EstimatorSettings, ModalBackend};
use rotor_model::contact::contact_force;
use rotor_model::{Rotor, TruthSettings, presets};

/// The estimate of plane 0 with the node motion from four strided rows of
/// `T` (the computation of `contact_estimates` before session 6).
#[inline(never)]
fn read_strided(est: &ContactForceEstimator<ModalBackend>) -> ContactEstimate {
    let process = est.filter().process();
    let x = est.filter().state();
    let omega = process.omega(est.time());
    let plane = &process.planes()[0];
    let i = process.parameter_index(0);
    let (k_s, mu) = (x[i], x[i + 1]);
    let f = contact_force(plane, process.node_motion(x, plane.node), omega, k_s, mu);
    ContactEstimate {
        node: plane.node,
        radial: f.radial,
        in_contact: f.in_contact,
        k_s,
        mu,
        fy: f.fy,
        fx: f.fx,
    }
}

/// The estimate of plane 0 through the allocating list.
#[inline(never)]
fn read_all(est: &ContactForceEstimator<ModalBackend>) -> ContactEstimate {
    est.contact_estimates()[0]
}

/// The estimate of plane 0 alone.
#[inline(never)]
fn read_one(est: &ContactForceEstimator<ModalBackend>) -> ContactEstimate {
    est.contact_estimate(0)
}

fn bits(c: &ContactEstimate) -> [u64; 6] {
    [
        c.radial.to_bits(),
        c.k_s.to_bits(),
        c.mu.to_bits(),
        c.fy.to_bits(),
        c.fx.to_bits(),
        u64::from(c.in_contact),
    ]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rotor = Rotor::new(presets::paper())?;
    let run = truth_run(&rotor, TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 1.0, 1)?;
    let settings = EstimatorSettings {
        coordinates: Coordinates::Modal,
        ..EstimatorSettings::paper()
    };
    let mut est = ContactForceEstimator::new(&rotor, settings, ModalBackend::default())?;
    let (mut same, mut in_contact) = (0usize, 0usize);
    let zs = &run.measurements[..1000];
    for z in zs {
        est.step(z)?;
        let (s, a, b) = (
            std::hint::black_box(read_strided(&est)),
            std::hint::black_box(read_all(&est)),
            std::hint::black_box(read_one(&est)),
        );
        same += usize::from(bits(&s) == bits(&b) && bits(&a) == bits(&b));
        in_contact += usize::from(b.in_contact);
    }
    println!(
        "{} reads, {same} bit-identical all three ways, {in_contact} in contact",
        zs.len()
    );
    Ok(())
}
