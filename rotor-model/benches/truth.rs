//! Truth-integrator benchmarks: the paper's 5 s run-up at the default 10 µs
//! step (500,000 sub-steps, 72 states, rub from 0.66 s): the fused,
//! vectorised plane-blocked product, the same blocks as a chain
//! of nalgebra `gemv` calls (before the profile pass), the full n×n
//! product (the naive dense path) and the modal (block-diagonal) step
//! (the default), each with its set-up (discretisation, block
//! diagonalisation) inside the timing; `Modal_integration`, the default
//! method with the set-up outside the timing, as the numpy baseline times
//! only its loop;
//! run-ups on both cores (regime-map throughput); 1000 sub-steps on finer
//! meshes.
//!
//! `cargo bench -p rotor-model --bench truth`

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use rotor_model::{LinearMethod, Rotor, TruthIntegrator, TruthSettings, presets};

/// The integrator of `rotor` with `method` (the set-up: discretisation and,
/// for Modal, block diagonalisation).
fn integrator(rotor: &Rotor, method: LinearMethod) -> TruthIntegrator {
    TruthIntegrator::new(
        rotor,
        TruthSettings {
            linear: method,
            ..Default::default()
        },
    )
    .unwrap()
}

/// The paper's 5 s run-up on `sim`; its contact sub-steps.
fn run_5s(mut sim: TruthIntegrator) -> u64 {
    sim.advance_to(5.0);
    assert_eq!(sim.steps(), 500_000);
    sim.contact_steps()[0]
}

fn paper_run(c: &mut Criterion) {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let mut g = c.benchmark_group("truth_paper_5s_10us");
    g.sample_size(10).warm_up_time(std::time::Duration::from_secs(1));
    for method in [
        LinearMethod::Blocked,
        LinearMethod::BlockedGemv,
        LinearMethod::Full,
        LinearMethod::Modal,
    ] {
        g.bench_function(BenchmarkId::from_parameter(format!("{method:?}")), |b| {
            b.iter(|| run_5s(integrator(&rotor, method)))
        });
    }
    // Like for like with `python/baselines/numpy_truth.py`, whose timer starts
    // after scipy's expm: TruthIntegrator::new (discretisation and block
    // diagonalisation, ≈ 8 % of the instructions of the 5 s run) is the
    // untimed set-up of each iteration.
    g.bench_function("Modal_integration", |b| {
        b.iter_batched(
            || integrator(&rotor, LinearMethod::Modal),
            run_5s,
            BatchSize::PerIteration,
        )
    });
    g.finish();
}

/// Four 5 s run-ups (μ = 0.1, 0.2, 0.3, 0.5), two on each of two threads:
/// the regime map's work (`validation::run_regime_map` runs one run-up per
/// (μ, k_s) cell on every core). Run-ups per second = 4 / median.
/// `4_runups` with the default linear method (Modal since 2026-12-13,
/// Blocked before), `4_runups_modal` with Modal.
fn runups_two_threads(c: &mut Criterion) {
    let mut g = c.benchmark_group("truth_runups_2_threads");
    g.sample_size(10).warm_up_time(std::time::Duration::from_secs(1));
    let rotors: Vec<Rotor> = [0.1, 0.2, 0.3, 0.5]
        .iter()
        .map(|&mu| {
            let mut cfg = presets::paper();
            cfg.contacts[0].friction = mu;
            Rotor::new(cfg).unwrap()
        })
        .collect();
    for (id, method) in [
        ("4_runups", LinearMethod::default()),
        ("4_runups_modal", LinearMethod::Modal),
    ] {
        let rotors = &rotors;
        g.bench_function(id, |b| {
            b.iter(|| {
                std::thread::scope(|s| {
                    let handles: Vec<_> = rotors
                        .chunks(2)
                        .map(|pair| s.spawn(move || pair.iter().map(|r| run_5s(integrator(r, method))).sum::<u64>()))
                        .collect();
                    handles.into_iter().map(|h| h.join().unwrap()).sum::<u64>()
                })
            })
        });
    }
    g.finish();
}

/// The paper rotor refined: the same shaft cut into 8·r elements.
fn refined_paper(refine: usize) -> Rotor {
    Rotor::new(presets::paper_refined(refine)).unwrap()
}

fn substep_vs_mesh(c: &mut Criterion) {
    let mut g = c.benchmark_group("truth_1000_substeps");
    g.sample_size(20);
    for refine in [1usize, 2, 4, 8] {
        let rotor = refined_paper(refine);
        let mut sim = TruthIntegrator::new(&rotor, TruthSettings::default()).unwrap();
        sim.advance_to(0.7); // in contact
        let start = sim.snapshot();
        g.bench_function(BenchmarkId::new("elements", 8 * refine), |b| {
            b.iter(|| {
                sim.restore(&start).unwrap();
                sim.advance_steps(1000);
                sim.steps()
            })
        });
    }
    g.finish();
}

fn discretisation(c: &mut Criterion) {
    let rotor = Rotor::new(presets::paper()).unwrap();
    c.bench_function("discretize_zoh_1ms_paper", |b| {
        b.iter(|| rotor.discretize(1e-3).unwrap().phi[(0, 0)])
    });
}

criterion_group!(benches, paper_run, runups_two_threads, substep_vs_mesh, discretisation);
criterion_main!(benches);
