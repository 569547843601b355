//! Fuzz target `measurement_csv`: the measurement CSV (`ekf::parse_measurements` with the channels y2, x2, y8, x8).
//! Every input must give `Ok` or an error, never a panic or a hang. The
//! driver, with every check it makes, is
//! `cosim-harness/tests/parser_fuzz/mod.rs`, shared with the corpus replay
//! test `cosim-harness/tests/parser_fuzz_replay.rs` that CI runs.
//!
//! ```text
//! RUSTC_BOOTSTRAP=1 cargo fuzz run measurement_csv corpus/measurement_csv -- -max_total_time=240
//! ```
//! (see docs/reliability.md for the recorded runs).

#![no_main]

#[path = "../../cosim-harness/tests/parser_fuzz/mod.rs"]
mod parser_fuzz;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(violation) = parser_fuzz::measurements(data) {
        panic!("parser promise violated: {violation}");
    }
});
