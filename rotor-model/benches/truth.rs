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
/// the regime map's work (`validation::run_regime_map` sets the integrator
/// up once, since μ and k_s enter only the contact force, and runs a copy
/// per (μ, k_s) cell on every core). The set-up is inside the timing, once
/// per four run-ups. Run-ups per second = 4 / median. The default linear
/// method (Modal since 2026-12-13, Blocked before).
fn runups_two_threads(c: &mut Criterion) {
    let mut g = c.benchmark_group("truth_runups_2_threads");
    g.sample_size(10).warm_up_time(std::time::Duration::from_secs(1));
    let rotor = Rotor::new(presets::paper()).unwrap();
    let k_s = presets::paper().contacts[0].stiffness_factor;
    let mus = [0.1, 0.2, 0.3, 0.5];
    g.bench_function("4_runups", |b| {
        b.iter(|| {
            let base = integrator(&rotor, LinearMethod::default());
            let base = &base;
            std::thread::scope(|s| {
                let handles: Vec<_> = mus
                    .chunks(2)
                    .map(|pair| {
                        s.spawn(move || {
                            pair.iter()
                                .map(|&mu| {
                                    let mut sim = base.clone();
                                    sim.set_contact_parameters(0, k_s, mu).unwrap();
                                    run_5s(sim)
                                })
                                .sum::<u64>()
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap()).sum::<u64>()
            })
        })
    });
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
