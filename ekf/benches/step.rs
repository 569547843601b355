//! One EKF predict + update per iteration, on every back end, for
//! paper-shaped state sizes of meshes with 8, 16, 32, 64 and 128 elements
//! (`n = 2·4·(elements + 1) + 2` = 74, 138, 266, 522, 1034; 4 selected
//! measurements; a rank-2 Jacobian correction in 4 columns).
//!
//! The matrices are synthetic (`ekf::samples::mesh_sized_problem`) until the
//! rotor model's `A_d` is wired in; the cost of a step does not depend on
//! the values. Run with `cargo bench -p ekf`; after criterion's own report a
//! table of medians and speed-ups over dense nalgebra is printed, read back
//! from criterion's `estimates.json` files.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion};
use ekf::samples::{JacobianForm, RandomProblem, mesh_sized_problem, mesh_state_dim, simulate};
use ekf::{Backend, DenseFaer, DenseNalgebra, Ekf, SelectionMeasurement, StepStatus, StructuredFaer};

const GROUP: &str = "ekf_step";
const ELEMENTS: [usize; 5] = [8, 16, 32, 64, 128];
const BACKENDS: [&str; 3] = ["dense-nalgebra", "dense-faer", "structured-faer"];

fn bench_backend<B: Backend + Default>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    elements: usize,
    problem: &RandomProblem,
    zs: &[Vec<f64>],
) {
    let n = problem.setup.x0.len();
    let mut filter = Ekf::new(
        problem.process.with_form(JacobianForm::BasePlusColumns),
        SelectionMeasurement::new(n, problem.measured.clone()),
        problem.setup.clone(),
        B::default(),
    )
    .expect("valid sample problem");
    let name = filter.backend_name();
    let mut k = 0usize;
    group.bench_with_input(BenchmarkId::new(name, elements), &elements, |b, _| {
        b.iter(|| {
            let status = filter.step(&zs[k % zs.len()]).expect("valid step");
            k += 1;
            assert!(matches!(status, StepStatus::Updated { .. }));
            black_box(filter.covariance()[(0, 0)])
        })
    });
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group(GROUP);
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2))
        .sample_size(10);
    for elements in ELEMENTS {
        let problem = mesh_sized_problem(elements, JacobianForm::BasePlusColumns, 1);
        let (_, zs) = simulate(&problem, 64, 2);
        bench_backend::<DenseNalgebra>(&mut group, elements, &problem, &zs);
        bench_backend::<DenseFaer>(&mut group, elements, &problem, &zs);
        bench_backend::<StructuredFaer>(&mut group, elements, &problem, &zs);
    }
    group.finish();
}

/// Criterion's output folder, found the way criterion finds it.
fn criterion_home() -> Option<PathBuf> {
    if let Some(home) = std::env::var_os("CRITERION_HOME") {
        return Some(PathBuf::from(home));
    }
    if let Some(target) = std::env::var_os("CARGO_TARGET_DIR") {
        return Some(PathBuf::from(target).join("criterion"));
    }
    // <target>/release/deps/step-<hash>
    let exe = std::env::current_exe().ok()?;
    Some(exe.ancestors().nth(3)?.join("criterion"))
}

/// Median point estimate in seconds, from criterion's `estimates.json`.
fn median_seconds(home: &Path, backend: &str, elements: usize) -> Option<f64> {
    let path = home
        .join(GROUP)
        .join(backend)
        .join(elements.to_string())
        .join("new")
        .join("estimates.json");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    Some(json["median"]["point_estimate"].as_f64()? * 1e-9)
}

fn print_table() {
    let Some(home) = criterion_home() else {
        return;
    };
    println!("\nMedian time of one predict + update (speed-up over dense-nalgebra):\n");
    let mut header = String::from("| elements | n |");
    let mut rule = String::from("|---:|---:|");
    for b in BACKENDS {
        header.push_str(&format!(" {b} |"));
        rule.push_str("---:|");
    }
    println!("{header}\n{rule}");
    for elements in ELEMENTS {
        let base = median_seconds(&home, BACKENDS[0], elements);
        let mut row = format!("| {elements} | {} |", mesh_state_dim(elements));
        for b in BACKENDS {
            match (median_seconds(&home, b, elements), base) {
                (Some(t), Some(t0)) => row.push_str(&format!(" {} ({:.2}×) |", fmt_time(t), t0 / t)),
                (Some(t), None) => row.push_str(&format!(" {} |", fmt_time(t))),
                _ => row.push_str(" – |"),
            }
        }
        println!("{row}");
    }
}

fn fmt_time(t: f64) -> String {
    if t >= 1.0 {
        format!("{t:.2} s")
    } else if t >= 1e-3 {
        format!("{:.2} ms", t * 1e3)
    } else {
        format!("{:.1} µs", t * 1e6)
    }
}

fn main() {
    let mut criterion = Criterion::default().configure_from_args();
    bench_step(&mut criterion);
    criterion.final_summary();
    print_table();
}
