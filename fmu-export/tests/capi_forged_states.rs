//! FMU-state bytes that pass the checksum but describe a state that no
//! `fmi2GetFMUstate` can have saved (a host can re-frame any payload: the
//! SHA-256 guards against corruption, not forgery). Found by the fuzz target
//! `capi` (docs/reliability.md):
//! - the lifecycle state "step in progress", from which not even
//!   `fmi2FreeInstance` leads on: the instance could never be freed;
//! - a NaN time, which passed every continuity check of `fmi2DoStep`;
//! - a model behind its time, whose next step silently ran the gap.
//!
//! Each is refused with `fmi2Error` and a message, and the instance stays
//! usable (and freeable).

#![allow(unsafe_code)]

mod common;
mod fuzz_driver;

use std::sync::Mutex;

use common::Fmu;
use fmu_export::capi::live_instances;
use fmu_export::fmi2::sys::*;
use fuzz_driver::{FRAME_DIGEST, FRAME_HEADER, frame};

const OK: fmi2Status = fmi2Status::fmi2OK;
const ERR: fmi2Status = fmi2Status::fmi2Error;

/// The tests count the registry's instances: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// An instance at t = 0.01 s (stop time 0.75 s) and the payload of its
/// serialised state.
fn saved() -> (Fmu, Vec<u8>) {
    let f = Fmu::new("forged");
    f.init(0.0, Some(0.75));
    assert_eq!(f.do_step(0.0, 0.01), OK);
    let s = f.get_state();
    let bytes = f.serialize(s);
    (f, bytes[FRAME_HEADER..bytes.len() - FRAME_DIGEST].to_vec())
}

/// The offset of the one occurrence of `x` in the payload.
fn offset_of(payload: &[u8], x: f64) -> usize {
    let pat = x.to_le_bytes();
    let at: Vec<usize> = (0..=payload.len() - 8).filter(|&i| payload[i..i + 8] == pat).collect();
    assert_eq!(at.len(), 1, "{x} occurs at {at:?} in the payload");
    at[0]
}

fn forge_f64(payload: &[u8], old: f64, new: f64) -> Vec<u8> {
    let mut p = payload.to_vec();
    let i = offset_of(&p, old);
    p[i..i + 8].copy_from_slice(&new.to_le_bytes());
    frame(&p)
}

#[test]
fn a_state_in_a_lifecycle_state_that_cannot_be_saved_is_refused() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (f, payload) = saved();
    // postcard writes the lifecycle code first: 2 = step complete.
    assert_eq!(payload[0], 2);
    for (code, name) in [(3u8, "step in progress"), (8, "fatal")] {
        let mut p = payload.clone();
        p[0] = code;
        let (s, _) = f.deserialize(&frame(&p));
        assert_eq!(s, ERR, "lifecycle {code}");
        assert!(
            f.log
                .has_error(&format!("the saved lifecycle state `{name}` cannot have been saved")),
            "{:?}",
            f.log.messages()
        );
    }
    // A valid code still works (the refusal is not the frame's).
    let mut p = payload.clone();
    p[0] = 6; // terminated
    assert_eq!(f.deserialize(&frame(&p)).0, OK);
    // And the instance can be freed.
    let live = live_instances();
    drop(f);
    assert_eq!(live_instances(), live - 1);
}

#[test]
fn non_finite_saved_times_are_refused() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (f, payload) = saved();
    for (old, new, what) in [
        (0.01, f64::NAN, "the saved time NaN is not finite"),
        (0.01, f64::INFINITY, "the saved time inf is not finite"),
        (0.75, f64::NAN, "the saved stop time NaN is not finite"),
    ] {
        let (s, _) = f.deserialize(&forge_f64(&payload, old, new));
        assert_eq!(s, ERR, "{what}");
        assert!(f.log.has_error(what), "{what}: {:?}", f.log.messages());
    }
}

#[test]
fn a_model_behind_its_time_is_refused() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (f, payload) = saved();
    // The model is at grid point 1000 (0.01 s); say the time is 0.02 s.
    let (s, state) = f.deserialize(&forge_f64(&payload, 0.01, 0.02));
    assert_eq!(s, OK, "the bytes themselves are well-formed");
    assert_eq!(f.set_state(state), ERR);
    assert!(
        f.log
            .has_error("the saved model is 1000 internal steps behind the saved time 2e-2"),
        "{:?}",
        f.log.messages()
    );
    // Ahead of its time is what a legal step that ends just before a grid
    // point can leave (within the communication-point tolerance): allowed.
    let (s, ahead) = f.deserialize(&forge_f64(&payload, 0.01, 0.0099999));
    assert_eq!(s, OK);
    assert_eq!(f.set_state(ahead), OK, "{:?}", f.log.messages());
}
