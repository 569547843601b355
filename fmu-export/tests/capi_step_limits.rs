//! The cap on the work of one `fmi2DoStep` (`MAX_INTERNAL_STEPS_PER_DO_STEP`),
//! found by the fuzz target `capi` (docs/reliability.md): before it, a huge
//! communication step or a tiny `internal_step` made one call run for hours
//! or for ever. A step over the cap is refused with `fmi2Error` and a message
//! before any work; a step of exactly the cap runs.

#![allow(unsafe_code)]

mod common;

use common::Fmu;
use fmu_export::fmi2::sys::*;
use fmu_export::{MAX_INTERNAL_STEPS_PER_DO_STEP, Var};

const OK: fmi2Status = fmi2Status::fmi2OK;
const ERR: fmi2Status = fmi2Status::fmi2Error;

fn time(f: &Fmu) -> f64 {
    let (s, t) = f.get_real(&[Var::time]);
    assert_eq!(s, OK);
    t[0]
}

#[test]
fn a_tiny_internal_step_cannot_hang_a_step() {
    // 1e-3 s at 1e-12 s: 1e9 internal steps, about 25 minutes of work in
    // one call. (Far smaller steps are refused at initialisation: their
    // discretisation is not finite.)
    let f = Fmu::new("tiny");
    assert_eq!(f.set_real(&[(Var::internal_step, 1e-12)]), OK);
    f.init(0.0, None);
    assert_eq!(f.do_step(0.0, 1e-3), ERR);
    assert!(
        f.log
            .has_error("takes 1000000000 internal steps of internal_step = 1e-12 s, more than the 1000000"),
        "{:?}",
        f.log.messages()
    );
    assert_eq!(time(&f), 0.0, "the refused step moved the model");
}

#[test]
fn a_huge_step_is_refused_and_a_saved_state_recovers_the_instance() {
    let f = Fmu::new("huge");
    f.init(0.0, None);
    assert_eq!(f.do_step(0.0, 1e-3), OK);
    let before = f.outputs();
    let saved = f.get_state();
    // 1e6 s at the default 1e-5 s: 1e11 internal steps, hours of work.
    assert_eq!(f.do_step(1e-3, 1e6), ERR);
    assert!(
        f.log.has_error("takes 100000000000 internal steps"),
        "{:?}",
        f.log.messages()
    );
    // fmi2Error leaves the instance in the error state; the host restores
    // the state it saved and goes on with shorter steps.
    assert_eq!(f.do_step(1e-3, 1e-3), ERR);
    assert_eq!(f.set_state(saved), OK);
    assert_eq!(f.outputs(), before);
    assert_eq!(f.do_step(1e-3, 1e-3), OK);
    assert_eq!(time(&f), 2e-3);
}

#[test]
fn exactly_the_cap_runs_and_one_more_step_is_refused() {
    // internal_step = 1 ms and k_s = 0 (no contact stiffness, so the held
    // contact force cannot make the coarse step diverge): the cap is 1000 s.
    let cap = MAX_INTERNAL_STEPS_PER_DO_STEP as f64;
    let over = Fmu::new("over");
    assert_eq!(over.set_real(&[(Var::internal_step, 1e-3), (Var::k_s, 0.0)]), OK);
    over.init(0.0, None);
    assert_eq!(over.do_step(0.0, (cap + 1.0) * 1e-3), ERR);
    assert!(
        over.log.has_error("takes 1000001 internal steps"),
        "{:?}",
        over.log.messages()
    );

    let at = Fmu::new("at");
    assert_eq!(at.set_real(&[(Var::internal_step, 1e-3), (Var::k_s, 0.0)]), OK);
    at.init(0.0, None);
    assert_eq!(at.do_step(0.0, cap * 1e-3), OK, "{:?}", at.log.messages());
    assert_eq!(time(&at), 1000.0);
    // The run-up of eq. (43) is complete after 1000 s: Omega = Omega_final.
    let (s, w) = at.get_real(&[Var::Omega, Var::Omega_final]);
    assert_eq!(s, OK);
    assert!(
        (w[0] - w[1]).abs() <= 1e-12 * w[1],
        "Omega = {} after 1000 s, Omega_final = {}",
        w[0],
        w[1]
    );
}
