//! Fuzz target `capi`: the 34 `fmi2*` functions of RotorContact in random
//! orders with hostile arguments. The driver, with every check it makes, is
//! `fmu-export/tests/fuzz_driver/mod.rs`, shared with the corpus replay test
//! `fmu-export/tests/capi_fuzz_replay.rs` that CI runs on stable Rust.
//!
//! ```text
//! RUSTC_BOOTSTRAP=1 cargo fuzz run capi corpus/capi -- -max_total_time=600
//! ```
//! (see docs/reliability.md for the toolchain notes and the recorded runs).

#![no_main]

#[path = "../../fmu-export/tests/fuzz_driver/mod.rs"]
mod fuzz_driver;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // A violation is a crash: libFuzzer saves the input under artifacts/.
    if let Err(violation) = fuzz_driver::run(data) {
        panic!("FMU promise violated: {violation}");
    }
});
