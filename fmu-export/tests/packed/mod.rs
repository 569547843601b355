//! Test helper: `RotorContact.fmu` packed by the `pack-fmu` binary into a
//! directory of the test's own.

use std::path::PathBuf;
use std::process::Command;

/// Packs the FMU into a fresh directory `CARGO_TARGET_TMPDIR/<dir_name>-XXXXXX`
/// (unique per call, so that two runs of the same test, from two cargo
/// invocations or two checkouts sharing a target folder, never write into
/// each other's files) and returns (directory, FMU path). The directory is
/// removed when the returned `TempDir` is dropped: keep it alive while the
/// FMU is in use.
pub fn pack_fmu(dir_name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::Builder::new()
        .prefix(&format!("{dir_name}-"))
        .tempdir_in(env!("CARGO_TARGET_TMPDIR"))
        .unwrap();
    let fmu = dir.path().join("RotorContact.fmu");
    let out = Command::new(env!("CARGO_BIN_EXE_pack-fmu"))
        .arg("--out")
        .arg(&fmu)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pack-fmu: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (dir, fmu)
}
