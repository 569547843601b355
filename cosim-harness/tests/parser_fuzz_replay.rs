//! Replays the committed corpora of the four parser fuzz targets
//! (`fuzz/corpus/{scenario_toml,measurement_csv,fmu_zip,model_description}`)
//! through the very drivers the fuzzer ran (`tests/parser_fuzz/mod.rs`), on
//! stable Rust and without libFuzzer: every input must give `Ok` or an
//! error, never a panic or a broken promise. The floors on accepted and
//! refused inputs catch a corpus that lost its meaning (for example after
//! a change of what the parsers accept). How the corpora were made:
//! docs/reliability.md.

mod parser_fuzz;

use std::path::Path;

use parser_fuzz::Verdict;

fn replay(target: &str, driver: fn(&[u8]) -> Result<Verdict, String>) -> (usize, usize) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(target);
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    let (mut accepted, mut refused) = (0, 0);
    for path in &entries {
        let data = std::fs::read(path).unwrap();
        match driver(&data) {
            Ok(Verdict::Accepted) => accepted += 1,
            Ok(Verdict::Refused) => refused += 1,
            Err(violation) => panic!("{target}: {}: {violation}", path.display()),
        }
    }
    println!(
        "{target}: {} inputs, {accepted} accepted, {refused} refused",
        entries.len()
    );
    (accepted, refused)
}

#[test]
fn scenario_toml_corpus() {
    let (accepted, refused) = replay("scenario_toml", parser_fuzz::scenario);
    assert!(accepted >= 5 && refused >= 20, "{accepted} accepted, {refused} refused");
}

#[test]
fn measurement_csv_corpus() {
    let (accepted, refused) = replay("measurement_csv", parser_fuzz::measurements);
    assert!(accepted >= 2 && refused >= 20, "{accepted} accepted, {refused} refused");
}

#[test]
fn fmu_zip_corpus() {
    let (accepted, refused) = replay("fmu_zip", parser_fuzz::fmu_zip);
    assert!(accepted >= 2 && refused >= 20, "{accepted} accepted, {refused} refused");
}

#[test]
fn model_description_corpus() {
    let (accepted, refused) = replay("model_description", parser_fuzz::model_description);
    assert!(accepted >= 2 && refused >= 20, "{accepted} accepted, {refused} refused");
}
