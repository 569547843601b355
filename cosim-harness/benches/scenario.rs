//! Throughput of the paper scenario through the harness, in-process, as
//! `rotorsim run --quiet --no-plots paper-forward` runs it (issue 8):
//! plan (unpack and load the FMU), instantiate and initialise, 5,000
//! communication steps of 1 ms over the paper's 5 s run-up (Section 4,
//! forward whirl), `results.csv` streamed to a temporary folder and
//! `summary.json` written. Only the estimator blocks differ:
//!
//! - `scenario_paper_forward_5s/fmu_only`: the RotorContact FMU alone
//!   (truth, FMI calls, harness loop and CSV);
//! - `scenario_paper_forward_5s/fmu_paper_ekf`: plus the `paper` EKF (one
//!   1 ms predict + update per step): the issue's "truth in the FMU, plus
//!   the EKF, plus FMI overhead";
//! - `scenario_paper_forward_5s/fmu_both_estimators`: the built-in
//!   scenario as shipped, with its `paper` and `stabilised` estimators;
//! - `scenario_paper_forward_5s/fmu_paper_ekf_modal` and
//!   `…/fmu_both_estimators_modal`: the same two with
//!   `coordinates = "modal"` in every estimator's settings (back end
//!   `ekf::ModalBackend`; the estimates agree with the physical ones to
//!   1e-6, `tests/harness_modal.rs`).
//!
//! - `scenario_paper_forward_5s/fmu_paper_ekf_modal_serial`:
//!   `fmu_paper_ekf_modal` with `RunOptions::serial` (the FMU stepped on
//!   the bench thread between the EKF's steps, one core); the others are
//!   pipelined (the default: the FMU steps on a second thread ahead of the
//!   estimators and the CSV, the same results to the bit; `fmu_only` has
//!   no estimator and always runs serially).
//!
//! Each iteration simulates 5 s, so "× real time" is 5 s / median. The FMU
//! is packed once, outside the timing (rotorsim takes it from the pack
//! cache at start-up, or packs it); the loading inside the timing goes
//! through the unpack cache (`cosim_harness::cache`) unless
//! `ROTORSIM_CACHE_DIR=off`.
//!
//! Group `fmu_load` times loading the rotor FMU alone (open the archive,
//! get the unpacked folder, read and check the description, libpython
//! check, `fmi` import; no instance): `fmu_load/unpack` inflates it into a
//! fresh temporary folder each time (`Fmu::load`), `fmu_load/cached` checks
//! and links the unpack cache's entry (`Fmu::load_cached`).
//!
//! `cargo bench -p cosim-harness --bench scenario`

use std::hint::black_box;
use std::time::Duration;

use cosim_harness::{Fmu, Outcome, Plan, PlanOptions, RunOptions, Scenario, builtin};
use criterion::{Criterion, criterion_group, criterion_main};

/// The built-in `paper-forward` with only the estimators named in `keep`,
/// in modal coordinates if `modal`.
fn paper_forward(keep: &[&str], modal: bool) -> Scenario {
    let mut s = builtin::scenario("paper-forward").expect("a built-in scenario");
    s.file.estimators.retain(|e| keep.contains(&e.name.as_str()));
    assert_eq!(s.file.estimators.len(), keep.len(), "paper-forward has {keep:?}");
    if modal {
        for e in &mut s.file.estimators {
            e.settings.insert("coordinates".into(), "modal".into());
        }
    }
    s
}

fn scenario(c: &mut Criterion) {
    let fmu =
        builtin::rotor_fmu(None).expect("libfmu_export.so next to the bench: cargo build --release -p fmu-export");
    let options = PlanOptions {
        rotor_fmu: Some(fmu.path.clone()),
    };
    let out = tempfile::tempdir().expect("a temporary folder");
    let mut g = c.benchmark_group("scenario_paper_forward_5s");
    g.warm_up_time(Duration::from_millis(100))
        .measurement_time(Duration::from_secs(5))
        .sample_size(10);
    for (id, keep, modal, serial) in [
        ("fmu_only", &[][..], false, false),
        ("fmu_paper_ekf", &["paper"][..], false, false),
        ("fmu_both_estimators", &["paper", "stabilised"][..], false, false),
        ("fmu_paper_ekf_modal", &["paper"][..], true, false),
        ("fmu_paper_ekf_modal_serial", &["paper"][..], true, true),
        ("fmu_both_estimators_modal", &["paper", "stabilised"][..], true, false),
    ] {
        let s = paper_forward(keep, modal);
        let dir = out.path().join(id);
        g.bench_function(id, |b| {
            b.iter(|| {
                let plan = Plan::new(s.clone(), &options).expect("a valid plan");
                let session = plan.start().expect("the FMU initialises");
                let summary = session
                    .run(
                        &dir,
                        RunOptions {
                            no_plots: true,
                            serial,
                            ..RunOptions::default()
                        },
                    )
                    .expect("the run writes its results");
                assert_eq!(summary.outcome, Outcome::Completed);
                assert_eq!(summary.steps_done, 5000);
                let backend = if modal { "modal" } else { "structured-faer" };
                assert!(summary.estimators.values().all(|e| e.backend == backend));
                black_box(summary.max_contact_force_n)
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("fmu_load");
    g.warm_up_time(Duration::from_millis(200))
        .measurement_time(Duration::from_secs(3))
        .sample_size(20);
    g.bench_function("unpack", |b| b.iter(|| black_box(Fmu::load(&fmu.path).expect("loads"))));
    g.bench_function("cached", |b| {
        b.iter(|| black_box(Fmu::load_cached(&fmu.path).expect("loads")))
    });
    g.finish();
}

criterion_group!(benches, scenario);
criterion_main!(benches);
