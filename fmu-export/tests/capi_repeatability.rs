//! Repeatability through the C API: FMU states saved and restored, states
//! serialised into a fresh instance, and two instances on two threads, all
//! bit for bit.

#![allow(unsafe_code)]

mod common;

use common::{Fmu, assert_bits_eq};
use fmu_export::Var;
use fmu_export::capi::*;
use fmu_export::fmi2::sys::*;

/// FMPy-like communication grid of the paper scenario: 1 ms, 5 s.
const DT: f64 = 1e-3;
const N: usize = 5000;
const HALF: usize = 2500;

#[test]
fn saved_and_serialized_states_continue_bit_identically() {
    let f = Fmu::new("original");
    f.init(0.0, Some(5.0));
    let start = std::time::Instant::now();
    f.run(0.0, DT, 0, HALF);
    eprintln!("2.5 s of simulation took {:?}", start.elapsed());
    let saved = f.get_state();
    let bytes = f.serialize(saved);
    let first = f.run(0.0, DT, HALF, N);

    // Restore and run again.
    assert_eq!(f.set_state(saved), fmi2Status::fmi2OK);
    let (_, t) = f.get_real(&[Var::time]);
    assert_eq!(t[0], 0.0 + HALF as f64 * DT);
    let again = f.run(0.0, DT, HALF, N);
    assert_bits_eq(&first, &again, "restored state");

    // Serialise, deserialise into a fresh instance (never initialised), go on.
    let g = Fmu::new("fresh");
    let (s, state) = g.deserialize(&bytes);
    assert_eq!(s, fmi2Status::fmi2OK, "{:?}", g.log.messages());
    assert_eq!(g.set_state(state), fmi2Status::fmi2OK, "{:?}", g.log.messages());
    let resumed = g.run(0.0, DT, HALF, N);
    assert_bits_eq(&first, &resumed, "deserialized state");

    // The run reached contact, so the comparison covers the rub.
    let contact_col = common::output_vars().iter().position(|v| *v == Var::contact).unwrap();
    assert!(first.iter().any(|r| r[contact_col] == 1.0), "no contact in 2.5..5 s");

    // Re-serialising the deserialised state gives the same bytes.
    assert_eq!(g.serialize(state), bytes);
    let mut s = state;
    assert_eq!(unsafe { fmi2FreeFMUstate(g.c, &mut s) }, fmi2Status::fmi2OK);
    assert!(s.is_null());
}

#[test]
fn reset_restores_the_start_values() {
    let f = Fmu::new("reset");
    assert_eq!(f.set_real(&[(Var::mu, 0.5), (Var::r0, 2e-3)]), fmi2Status::fmi2OK);
    f.init(0.0, None);
    let a = f.run(0.0, DT, 0, 50);
    assert_eq!(unsafe { fmi2Reset(f.c) }, fmi2Status::fmi2OK);
    assert_eq!(
        f.get_real(&[Var::mu]).0,
        fmi2Status::fmi2Error,
        "GetReal is illegal when instantiated"
    );
    assert_eq!(unsafe { fmi2Reset(f.c) }, fmi2Status::fmi2OK);
    assert_eq!(f.setup(0.0, None), fmi2Status::fmi2OK);
    assert_eq!(f.enter(), fmi2Status::fmi2OK);
    let (_, p) = f.get_real(&[Var::mu, Var::r0]);
    assert_eq!(p, vec![0.2, 1.55e-3]);
    assert_eq!(f.exit(), fmi2Status::fmi2OK);
    let b = f.run(0.0, DT, 0, 50);
    let g = Fmu::new("reference");
    assert_eq!(g.set_real(&[(Var::mu, 0.5), (Var::r0, 2e-3)]), fmi2Status::fmi2OK);
    g.init(0.0, None);
    assert_bits_eq(&a, &g.run(0.0, DT, 0, 50), "same parameters");
    let h = Fmu::new("defaults");
    h.init(0.0, None);
    assert_bits_eq(&b, &h.run(0.0, DT, 0, 50), "after reset");
}

fn run_with_mu(name: &str, mu: f64, n: usize) -> Vec<Vec<f64>> {
    let f = Fmu::new(name);
    assert_eq!(f.set_real(&[(Var::mu, mu)]), fmi2Status::fmi2OK);
    f.init(0.0, None);
    f.run(0.0, DT, 0, n)
}

#[test]
fn two_instances_on_two_threads_match_each_alone() {
    // 2 s: past the first contact (about 0.7 s), where mu matters.
    let n = 2000;
    let alone_a = run_with_mu("alone 0.2", 0.2, n);
    let alone_b = run_with_mu("alone 0.5", 0.5, n);
    let (par_a, par_b) = std::thread::scope(|s| {
        let a = s.spawn(|| run_with_mu("thread 0.2", 0.2, n));
        let b = s.spawn(|| run_with_mu("thread 0.5", 0.5, n));
        (a.join().unwrap(), b.join().unwrap())
    });
    assert_bits_eq(&alone_a, &par_a, "mu = 0.2 on a thread");
    assert_bits_eq(&alone_b, &par_b, "mu = 0.5 on a thread");
    // The two differ, so the test would see a mix-up of the instances.
    let fc = common::output_vars().iter().position(|v| *v == Var::Fc_y).unwrap();
    assert!(alone_a.iter().zip(&alone_b).any(|(a, b)| a[fc] != b[fc]));
}

#[test]
fn a_diverging_step_is_discarded_and_the_model_kept() {
    // A held contact force is unstable in contact when the contact period
    // is short against the internal step (docs/reading.md): with a 1000
    // times stiffer stator and a 1 ms step the state overflows soon after
    // the first contact.
    let f = Fmu::new("diverging");
    assert_eq!(
        f.set_real(&[(Var::internal_step, 1e-3), (Var::k_s, 1e3)]),
        fmi2Status::fmi2OK
    );
    f.init(0.0, None);
    let mut t = 0.0;
    let status = loop {
        let next = t + 1e-3;
        let s = f.do_step(t, next - t);
        if s != fmi2Status::fmi2OK || t > 5.0 {
            break s;
        }
        t = next;
    };
    assert_eq!(status, fmi2Status::fmi2Discard, "no divergence by t = {t}");
    assert!(t > 0.4, "diverged already at {t}");
    let messages = f.log.messages();
    assert!(
        messages
            .iter()
            .any(|m| m.status == fmi2Status::fmi2Discard && m.message.contains("is not finite")),
        "{messages:?}"
    );
    let (mut last, mut terminated) = (f64::NAN, 0);
    assert_eq!(unsafe { fmi2GetRealStatus(f.c, 2, &mut last) }, fmi2Status::fmi2OK);
    assert_eq!(
        unsafe { fmi2GetBooleanStatus(f.c, 3, &mut terminated) },
        fmi2Status::fmi2OK
    );
    assert_eq!(last, t);
    assert_eq!(terminated, fmi2True);
    // The outputs are those at the start of the failed step, all finite.
    assert!(f.outputs().iter().all(|x| x.is_finite()));
    // In the step-failed state DoStep is illegal and Terminate is fine.
    assert_eq!(f.do_step(t, 1e-3), fmi2Status::fmi2Error);
}
