//! RotorContact.fmu with FMPy 0.3.32 as the host, through `tests/fmpy_valgrind.py`:
//! simulate_fmu, FMPy's FMU2Slave through a lifecycle with an FMU-state round trip, and
//! instantiate/free cycles. FMPy unloads the library at every `freeInstance`, so each cycle is
//! a dlopen and a dlclose of RotorContact.so.
//!
//! - natively, 2,000 cycles: the resident set must not grow between the 200th and the 2,000th
//!   (before the fix of docs/reliability.md every unload lost 13 kB: +24 MB here);
//! - under valgrind memcheck (ignored in CI, about a minute: run it with
//!   `cargo test -p fmu-export --release --test fmpy_host_cycles -- --ignored`): no error and
//!   no leak with a frame in RotorContact.so (CPython's and numpy's own records are left out).

mod packed;

use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_owned()
}

fn venv_python() -> PathBuf {
    let py = workspace_root().join(".venv/bin/python");
    assert!(
        py.is_file(),
        "{} is missing: run scripts/setup.sh first (it creates the venv with fmpy==0.3.32)",
        py.display()
    );
    py
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fmpy_valgrind.py")
}

/// The packed FMU in a directory of its own (removed when the `TempDir` is dropped).
fn packed(name: &str) -> (tempfile::TempDir, PathBuf) {
    packed::pack_fmu(&format!("fmpy_host_{name}"))
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?} failed ({}):\n{text}", out.status);
    text
}

#[test]
fn fmpy_loads_instantiates_frees_and_unloads_the_fmu_2000_times_in_flat_memory() {
    let (_dir, fmu) = packed("native");
    let text = run(Command::new(venv_python())
        .arg(script())
        .arg("run")
        .arg(&fmu)
        .arg("2000"));
    // "fmpy host: rss after 200 cycles A kB, after 2000 cycles B kB"
    let line = text
        .lines()
        .find(|l| l.starts_with("fmpy host: rss"))
        .unwrap_or_else(|| panic!("{text}"));
    let kb: Vec<i64> = line
        .split(' ')
        .filter_map(|w| w.parse().ok())
        .collect::<Vec<i64>>()
        .chunks(2)
        .map(|c| c[1])
        .collect();
    assert_eq!(kb.len(), 2, "{line}");
    let growth = kb[1] - kb[0];
    eprintln!("{line}: {growth} kB over 1800 load/free/unload cycles");
    // 13 kB a cycle would be 23 MB; Python's own noise is a few hundred kB.
    assert!(growth < 4 * 1024, "resident set grew by {growth} kB: {line}");
}

#[test]
#[ignore = "about a minute under valgrind; run on demand (docs/reliability.md)"]
fn fmpy_as_host_is_clean_under_valgrind() {
    let (_dir, fmu) = packed("valgrind");
    let xml = fmu.with_file_name("valgrind.xml");
    let mut cmd = Command::new("valgrind");
    cmd.args([
        "--leak-check=full",
        "--show-leak-kinds=definite,indirect",
        "--errors-for-leak-kinds=definite,indirect",
        "--num-callers=40",
        "--keep-debuginfo=yes",
        "--xml=yes",
    ])
    .arg(format!("--xml-file={}", xml.display()))
    .arg(venv_python())
    .arg(script())
    .args(["run".as_ref(), fmu.as_os_str(), "20".as_ref()])
    // Python's own allocator hides its allocations from valgrind.
    .env("PYTHONMALLOC", "malloc");
    run(&mut cmd);
    let verdict = run(Command::new(venv_python()).arg(script()).arg("report").arg(&xml));
    eprintln!("{verdict}");
    assert!(verdict.contains(", 0 with a frame in RotorContact.so"), "{verdict}");
}
