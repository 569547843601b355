//! The scaled-down long run of CI (issue 9): `scenarios/long-run-ci.toml`,
//! 20 s at 1 kHz (20,000 steps of the rotor FMU and the `stabilised`
//! estimator) through `rotorsim`, with the CSV streamed to disk. The
//! resident set that `summary.json` reports (from `/proc/self/status`)
//! may grow by at most 4 MB (200 bytes per step) from the first step to
//! the last: an output held in memory (about 500 bytes per row here) or a
//! per-step leak of that size fails. The 10-minute run (600,000 steps,
//! `scenarios/long-run.toml`) is run by hand, see docs/reliability.md.

use std::process::Command;

#[test]
fn twenty_seconds_at_1_khz_stream_to_disk_with_flat_memory() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/long-run-ci.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_rotorsim"))
        .args(["run", scenario.to_str().unwrap(), "--out", "out", "--quiet"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    println!("{stdout}");
    let out = tmp.path().join("out");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["steps_done"], 20_000);
    assert_eq!(s["diverged"], false);
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 20_001);
    let bytes_per_row = csv.len() / 20_001;
    assert!(bytes_per_row > 300, "{bytes_per_row} bytes per row");
    let m = &s["memory"];
    let kb = |k: &str| m[k].as_u64().unwrap_or_else(|| panic!("memory.{k} missing: {m}"));
    let (hwm0, rss0, hwm1, rss1) = (
        kb("peak_rss_start_kb"),
        kb("rss_start_kb"),
        kb("peak_rss_end_kb"),
        kb("rss_end_kb"),
    );
    println!("peak RSS {hwm0} -> {hwm1} kB, RSS {rss0} -> {rss1} kB, {bytes_per_row} bytes per row");
    assert!(rss0 > 1000 && hwm0 >= rss0 && hwm1 >= hwm0);
    assert!(
        hwm1 - hwm0 <= 4096,
        "peak RSS grew by {} kB over 20,000 steps",
        hwm1 - hwm0
    );
    assert!(rss1.saturating_sub(rss0) <= 4096, "RSS grew by {} kB", rss1 - rss0);
}
