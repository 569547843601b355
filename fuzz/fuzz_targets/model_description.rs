//! Fuzz target `model_description`: a foreign `modelDescription.xml`: the harness's tolerant reader, its sanitiser and the `fmi` crate's parser of the sanitised text.
//! Every input must give `Ok` or an error, never a panic or a hang. The
//! driver, with every check it makes, is
//! `cosim-harness/tests/parser_fuzz/mod.rs`, shared with the corpus replay
//! test `cosim-harness/tests/parser_fuzz_replay.rs` that CI runs.
//!
//! ```text
//! RUSTC_BOOTSTRAP=1 cargo fuzz run model_description corpus/model_description -- -max_total_time=240
//! ```
//! (see docs/reliability.md for the recorded runs).

#![no_main]

#[path = "../../cosim-harness/tests/parser_fuzz/mod.rs"]
mod parser_fuzz;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(violation) = parser_fuzz::model_description(data) {
        panic!("parser promise violated: {violation}");
    }
});
