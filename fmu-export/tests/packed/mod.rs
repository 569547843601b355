//! Test helper: `RotorContact.fmu` packed by the `pack-fmu` binary into a
//! directory of the test's own.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Packs the FMU into `CARGO_TARGET_TMPDIR/<dir_name>/RotorContact.fmu` and
/// returns (directory, FMU path).
pub fn pack_fmu(dir_name: &str) -> (PathBuf, PathBuf) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(dir_name);
    std::fs::create_dir_all(&dir).unwrap();
    let fmu = dir.join("RotorContact.fmu");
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
