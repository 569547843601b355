//! The packed FMU from a C host, natively and under valgrind memcheck.
//!
//! Packs `RotorContact.fmu` with `pack-fmu`, takes `binaries/linux64/RotorContact.so` out of
//! the archive, compiles `tests/c_host/host.c` with gcc and runs it (see that file for the
//! calls): instantiate → setup → initialisation → steps → get/set/serialise state →
//! terminate → free, then 10,000 instantiate/free cycles and cycles with a model.
//!
//! - natively, with glibc's tcache off (it holds freed chunks that `mallinfo2` counts as in
//!   use): the heap in use must be the same after 100 and after 10,000 cycles, and after 2 and
//!   after 20 cycles with a model, so nothing accumulates, not even in the FMU's registry;
//! - under valgrind memcheck: no invalid access, no use of uninitialised memory, and
//!   "definitely lost: 0" and "indirectly lost: 0", also after the library is unloaded;
//! - unloading (FMPy unloads the library at every `fmi2FreeInstance`): under valgrind the host
//!   ends with dlclose, and natively 20 rounds of dlopen / instantiate / free / dlclose must not
//!   leave heap behind; before the fix each round lost 13 kB (docs/reliability.md).
//!
//! Needs gcc and valgrind (scripts/setup.sh installs valgrind).

mod packed;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The packed library and the compiled host, in a directory of their own (removed when
/// the returned `TempDir` is dropped).
fn setup(name: &str) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let (tmp, fmu) = packed::pack_fmu(&format!("c_host_{name}"));
    let dir = tmp.path();
    let mut zip = zip::ZipArchive::new(std::fs::File::open(&fmu).unwrap()).unwrap();
    let mut so = zip.by_name("binaries/linux64/RotorContact.so").unwrap();
    let lib = dir.join("RotorContact.so");
    std::io::copy(&mut so, &mut std::fs::File::create(&lib).unwrap()).unwrap();
    let host = dir.join("host");
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/c_host/host.c");
    let out = Command::new("gcc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", "-g", "-o"])
        .arg(&host)
        .arg(&source)
        .args(["-ldl", "-lm"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run gcc: {e}"));
    assert!(out.status.success(), "gcc: {}", String::from_utf8_lossy(&out.stderr));
    (tmp, lib, host)
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn native(host: &Path, lib: &Path, args: &[&str]) -> Output {
    Command::new(host)
        .arg(lib)
        .arg(fmu_export::guid())
        .args(args)
        .env("GLIBC_TUNABLES", "glibc.malloc.tcache_count=0")
        .output()
        .unwrap()
}

#[test]
fn the_c_host_runs_the_packed_fmu_and_the_heap_stays_flat() {
    let (_dir, lib, host) = setup("native");
    let out = native(&host, &lib, &["10000", "20"]);
    let text = text(&out);
    assert!(out.status.success(), "host failed:\n{text}");
    assert!(
        text.contains("host: ok: lifecycle ok, 10000 instantiate/free cycles, 20 full cycles, 0 failures"),
        "{text}"
    );
}

/// The value of a valgrind summary line such as `definitely lost: 0 bytes in 0 blocks`.
fn summary<'a>(log: &'a str, key: &str) -> &'a str {
    let line = log
        .lines()
        .find(|l| l.contains(key))
        .unwrap_or_else(|| panic!("no `{key}` in the valgrind output:\n{log}"));
    line.split_once(key).unwrap().1.trim()
}

#[test]
fn the_c_host_is_clean_under_valgrind_over_10000_cycles() {
    let (_dir, lib, host) = setup("valgrind");
    let out = Command::new("valgrind")
        .args([
            "--leak-check=full",
            "--show-leak-kinds=definite,indirect",
            "--errors-for-leak-kinds=definite,indirect",
            "--error-exitcode=99",
            "--num-callers=30",
            // Stack traces into the library stay readable after dlclose.
            "--keep-debuginfo=yes",
        ])
        .arg(&host)
        .arg(&lib)
        .arg(fmu_export::guid())
        .args(["10000", "2", "dlclose"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run valgrind ({e}): install it (scripts/setup.sh does)"));
    let log = text(&out);
    assert!(
        out.status.success(),
        "valgrind or the host failed ({}):\n{log}",
        out.status
    );
    assert!(
        log.contains("10000 instantiate/free cycles, 2 full cycles, 0 failures"),
        "{log}"
    );
    assert_eq!(summary(&log, "ERROR SUMMARY:").split(' ').next(), Some("0"), "{log}");
    assert_eq!(summary(&log, "definitely lost:"), "0 bytes in 0 blocks", "{log}");
    assert_eq!(summary(&log, "indirectly lost:"), "0 bytes in 0 blocks", "{log}");
    eprintln!(
        "valgrind: in use at exit {}; possibly lost {}; still reachable {}",
        summary(&log, "in use at exit:"),
        summary(&log, "possibly lost:"),
        summary(&log, "still reachable:")
    );
}

#[test]
fn each_unload_of_the_library_releases_all_its_heap() {
    let (_dir, lib, host) = setup("reload");
    let out = native(&host, &lib, &["0", "0", "reload=20"]);
    let text = text(&out);
    assert!(out.status.success(), "host failed:\n{text}");
    // "host: reload k: heap in use +n bytes"
    let heap: Vec<i64> = text
        .lines()
        .filter_map(|l| l.strip_prefix("host: reload "))
        .map(|l| l.split(' ').nth(4).unwrap().trim_start_matches('+').parse().unwrap())
        .collect();
    assert_eq!(heap.len(), 20, "{text}");
    eprintln!("heap in use after each dlopen/instantiate/free/dlclose round: {heap:?}");
    // The first two rounds grow the dynamic loader's own tables (about 6 kB on
    // glibc 2.36); after that a round leaves nothing behind. Before the fix,
    // the cached model description and the registry's table stayed behind at
    // every unload: 13 kB a round (docs/reliability.md).
    assert!(heap[2..].iter().all(|&h| h == heap[1]), "{heap:?}");
}
