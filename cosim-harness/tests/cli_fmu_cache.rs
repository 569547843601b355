//! The FMU caches (`cosim_harness::cache`) through the `rotorsim` binary,
//! with `ROTORSIM_CACHE_DIR` set to a fresh folder: the first run packs
//! the rotor FMU and unpacks it into the cache, the second reuses both
//! (their files untouched); a truncated unpacked library and a corrupted
//! packed FMU are each detected, rebuilt to the original bytes, and the run
//! still gives the same `results.csv`, byte for byte, as with the cache off
//! (`ROTORSIM_CACHE_DIR=off`). That a changed input gives a new entry is
//! checked by the unit tests of `fmu_export::cached_fmu` (library bytes)
//! and `cosim_harness::cache` (archive contents).

use std::path::{Path, PathBuf};
use std::process::Command;

const SCENARIO: &str = "[experiment]\nstop_time = 0.05\n[[fmu]]\nname = \"rotor\"\nfile = \"builtin:RotorContact\"\n";

fn run(dir: &Path, cache: &str, out: &str) -> Vec<u8> {
    let o = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
        .args(["run", "s.toml", "--out", out, "--quiet", "--no-plots"])
        .current_dir(dir)
        .env("ROTORSIM_CACHE_DIR", cache)
        .env_remove("ROTORSIM_ROTOR_FMU")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read(dir.join(out).join("results.csv")).unwrap()
}

/// The files in `dir` whose names end with `suffix`.
fn files(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(suffix))
        .collect();
    v.sort();
    v
}

fn modified(p: &Path) -> std::time::SystemTime {
    std::fs::metadata(p).unwrap().modified().unwrap()
}

#[test]
fn the_rotor_fmu_is_packed_and_unpacked_once_and_damaged_entries_are_rebuilt() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::write(dir.join("s.toml"), SCENARIO).unwrap();
    let cache = dir.join("cache");
    let c = cache.to_str().unwrap();

    let reference = run(dir, "off", "off");
    assert!(!cache.exists(), "ROTORSIM_CACHE_DIR=off writes no cache");
    assert_eq!(run(dir, c, "first"), reference);
    let packs = files(&cache.join("fmu"), ".fmu");
    assert_eq!(packs.len(), 1, "{packs:?}");
    let fmu = packs[0].clone();
    assert!(fmu.with_extension("fmu.sha256").is_file());
    let entries: Vec<PathBuf> = std::fs::read_dir(cache.join("unpacked"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(entries.len(), 1, "{entries:?}");
    let so = entries[0].join("binaries/linux64/RotorContact.so");
    assert!(entries[0].join(cosim_harness::cache::MANIFEST).is_file());
    let (fmu_bytes, so_bytes) = (std::fs::read(&fmu).unwrap(), std::fs::read(&so).unwrap());
    let (fmu_time, so_time) = (modified(&fmu), modified(&so));

    // Reused: nothing packed or extracted again.
    assert_eq!(run(dir, c, "second"), reference);
    assert_eq!((modified(&fmu), modified(&so)), (fmu_time, so_time), "entries reused");
    assert_eq!(files(&cache.join("fmu"), ".fmu"), packs);

    // A truncated unpacked library: detected, extracted again.
    std::fs::write(&so, &so_bytes[..so_bytes.len() / 2]).unwrap();
    assert_eq!(run(dir, c, "truncated"), reference);
    assert_eq!(std::fs::read(&so).unwrap(), so_bytes, "unpacked entry rebuilt");

    // A corrupted packed FMU (one byte of the library's data flipped, same
    // length): detected by its digest, packed again to the same bytes.
    let mut bad = fmu_bytes.clone();
    bad[fmu_bytes.len() / 2] ^= 0x01;
    std::fs::write(&fmu, bad).unwrap();
    assert_eq!(run(dir, c, "corrupted"), reference);
    assert_eq!(std::fs::read(&fmu).unwrap(), fmu_bytes, "packed entry rebuilt");

    let hidden: Vec<PathBuf> = [cache.join("fmu"), cache.join("unpacked")]
        .iter()
        .flat_map(|d| std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()))
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "no temporary files left: {hidden:?}");
}
