//! One EKF predict + update per iteration, on every back end, on the real
//! rotor: `rotor_model::presets::paper()` refined to 8, 16, 32, 64 and 128
//! elements (`ekf::samples::refined_paper_config`; `n = 2·4·(elements + 1)
//! + 2` = 74, 138, 266, 522, 1034), its `M`, `K`, `D` stepped by the
//! trapezoidal rule at 1 ms (`ekf::samples::implicit_rotor_problem`), 4
//! sensors (y, x at the original nodes 2 and 8), a rank-2 contact-shaped
//! Jacobian correction in 4 columns at the middle node. The sparse back end
//! runs the step on sparse LU factors; the dense and structured back ends
//! run the dense `Φ` of the same scheme (formed once).
//!
//! A second group, `lu_solve_n_rhs`, times the kernel behind issue 8's
//! question: `L⁻¹ B` for a dense `n × n` `B` at 128 elements, with faer's
//! simplicial and supernodal sparse LU and with a dense LU of the same `L`.
//!
//! Run with `cargo bench -p ekf --bench step`; after criterion's own report
//! a table of medians and speed-ups over dense nalgebra is printed, read
//! back from criterion's `estimates.json` files. With `EKF_STEP_PNG=path`
//! the medians are also drawn as a log–log PNG of step time against the
//! number of elements, one line per back end (`docs/performance.md`).
//! With `EKF_STEP_NOTES=path`, a modal filter that diverges before its
//! bench (see `bench_modal`) is reported in that file, one line each.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion};
use ekf::samples::{
    ImplicitForm, ImplicitRotorProblem, ModalRotorProblem, implicit_rotor_problem, mesh_state_dim, simulate_implicit,
};
use ekf::{
    Backend, DenseFaer, DenseNalgebra, Ekf, ImplicitStep, LuKind, ModalBackend, SelectionMeasurement, SparseFaer,
    StepStatus, StructuredFaer,
};

const GROUP: &str = "ekf_step";
const ELEMENTS: [usize; 5] = [8, 16, 32, 64, 128];
/// Steps the modal filter runs untimed before its bench (see `bench_modal`):
/// about as many as the bench's warm-up and samples take at 128 elements.
const PRECHECK_STEPS: usize = 600;
const BACKENDS: [&str; 6] = [
    "dense-nalgebra",
    "dense-faer",
    "structured-faer",
    "sparse-faer",
    "sparse-banded",
    "modal",
];

/// One `ekf_step/<id>/<elements>` bench, `id` the back end's name unless
/// given.
fn bench_backend<B: Backend + Default>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    elements: usize,
    problem: &ImplicitRotorProblem,
    zs: &[Vec<f64>],
    id: Option<&str>,
) {
    let n = problem.setup.x0.len();
    let mut filter = Ekf::new(
        problem.process.with_form(ImplicitForm::Sparse),
        SelectionMeasurement::new(n, problem.measured.clone()),
        problem.setup.clone(),
        B::default(),
    )
    .expect("valid sample problem");
    let name = id.map_or_else(|| filter.backend_name(), str::to_string);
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

/// `ekf_step/modal/<elements>` with `rotor_model::block_diagonalize`'s
/// default settings, or `ekf_step/<id>/<elements>` with other settings.
fn bench_modal(
    group: &mut BenchmarkGroup<'_, WallTime>,
    elements: usize,
    problem: &ImplicitRotorProblem,
    zs: &[Vec<f64>],
    variant: Option<(&str, rotor_model::BlockDiagSettings)>,
) {
    let (id, settings) = variant.unwrap_or(("modal", Default::default()));
    let (process, measurement, setup) = match ModalRotorProblem::new(problem, elements / 8, &settings) {
        Ok(made) => made,
        Err(e) => {
            eprintln!("{id}, {elements} elements: no modal bench: {e}");
            return;
        }
    };
    let mut filter = Ekf::new(process, measurement, setup, ModalBackend::default()).expect("valid modal problem");
    // The modal filter at the finest mesh is at the edge of its numerics
    // (cond(T) ≈ 630 and 301-state blocks against R = 1e-12 m²): whether it
    // stays positive definite depends on the rounding of the CPU's SIMD
    // path. Run it first, outside the timing, for about as many steps as
    // the bench takes; if it diverges there, say so (stderr and
    // `EKF_STEP_NOTES`) and leave the id out instead of aborting the group.
    for k in 0..PRECHECK_STEPS {
        let status = filter.step(&zs[k % zs.len()]).expect("valid step");
        if !matches!(status, StepStatus::Updated { .. }) {
            let note = format!("{id} {elements} diverged at step {}: {status:?}", k + 1);
            eprintln!("ekf_step/{id}/{elements} not timed: {note}");
            if let Some(path) = std::env::var_os("EKF_STEP_NOTES") {
                use std::io::Write;
                let written = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&path)
                    .and_then(|mut f| writeln!(f, "{note}"));
                if let Err(e) = written {
                    eprintln!("could not append to EKF_STEP_NOTES={}: {e}", Path::new(&path).display());
                }
            }
            return;
        }
    }
    let mut k = PRECHECK_STEPS;
    group.bench_with_input(BenchmarkId::new(id, elements), &elements, |b, _| {
        b.iter(|| {
            let status = filter.step(&zs[k % zs.len()]).expect("valid step");
            k += 1;
            assert!(
                matches!(status, StepStatus::Updated { .. }),
                "modal, {elements} elements, step {k}: {status:?}"
            );
            black_box(filter.covariance()[(0, 0)])
        })
    });
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group(GROUP);
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2));
    for elements in ELEMENTS {
        group.sample_size(if elements >= 64 { 10 } else { 20 });
        let problem =
            implicit_rotor_problem(elements / 8, ImplicitForm::Sparse, LuKind::Auto, 1).expect("valid rotor problem");
        let (_, zs) = simulate_implicit(&problem, 64, 2);
        bench_backend::<DenseNalgebra>(&mut group, elements, &problem, &zs, None);
        bench_backend::<DenseFaer>(&mut group, elements, &problem, &zs, None);
        bench_backend::<StructuredFaer>(&mut group, elements, &problem, &zs, None);
        bench_backend::<SparseFaer>(&mut group, elements, &problem, &zs, None);
        // The sparse back end on the band LU of the same L (same problem,
        // same measurements; the step differs only by rounding).
        let banded =
            implicit_rotor_problem(elements / 8, ImplicitForm::Sparse, LuKind::Banded, 1).expect("valid rotor problem");
        bench_backend::<SparseFaer>(&mut group, elements, &banded, &zs, Some("sparse-banded"));
        bench_modal(&mut group, elements, &problem, &zs, None);
        // With EKF_STEP_ONE_LEVEL set, also the modal back end on the
        // single-level decomposition of earlier versions (`levels = 0`,
        // largest block 14/26/75/150/301): `ekf_step/modal-one-level/<e>`,
        // the before of docs/blockdiag.md (not in the table or the PNG).
        if std::env::var_os("EKF_STEP_ONE_LEVEL").is_some() {
            let one = rotor_model::BlockDiagSettings {
                levels: 0,
                ..Default::default()
            };
            bench_modal(&mut group, elements, &problem, &zs, Some(("modal-one-level", one)));
        }
    }
    group.finish();
}

const SOLVE_GROUP: &str = "lu_solve_n_rhs";
/// The kinds of `lu_solve_n_rhs`, see [`bench_solve`].
const SOLVE_KINDS: [&str; 7] = [
    "sparse-simplicial",
    "sparse-supernodal",
    "simplicial-natural",
    "simplicial-band-order",
    "banded",
    "banded-kernel",
    "dense-lu",
];

/// A faer simplicial LU of `a` with a given column order (the low-level
/// API: faer's `SymbolicLu` always orders by COLAMD).
struct SimplicialWithOrder {
    lu: faer::sparse::linalg::lu::simplicial::SimplicialLu<usize, f64>,
    row_fwd: Vec<usize>,
    row_inv: Vec<usize>,
    col_fwd: Vec<usize>,
    col_inv: Vec<usize>,
}

impl SimplicialWithOrder {
    fn new(a: faer::sparse::SparseColMatRef<'_, usize, f64>, col_fwd: Vec<usize>) -> Self {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::sparse::linalg::lu::simplicial;
        let n = a.nrows();
        let mut col_inv = vec![0; n];
        for (p, &i) in col_fwd.iter().enumerate() {
            col_inv[i] = p;
        }
        let mut this = Self {
            lu: simplicial::SimplicialLu::new(),
            row_fwd: vec![0; n],
            row_inv: vec![0; n],
            col_fwd,
            col_inv,
        };
        let mut mem = MemBuffer::new(simplicial::factorize_simplicial_numeric_lu_scratch::<usize, f64>(n, n));
        simplicial::factorize_simplicial_numeric_lu(
            &mut this.row_fwd,
            &mut this.row_inv,
            &mut this.lu,
            a,
            faer::perm::PermRef::new_checked(&this.col_fwd, &this.col_inv, n),
            MemStack::new(&mut mem),
        )
        .expect("non-singular");
        this
    }

    /// Flops of one solve per right-hand side: a multiply and a subtraction
    /// per off-diagonal entry of L and U, one division per diagonal entry.
    fn flops_per_rhs(&self) -> usize {
        let off = |m: faer::sparse::SparseColMatRef<'_, usize, f64>| {
            (0..m.ncols())
                .map(|j| m.row_idx_of_col_raw(j).iter().filter(|&&i| i != j).count())
                .sum::<usize>()
        };
        let n = self.row_fwd.len();
        2 * (off(self.lu.l_factor_unsorted()) + off(self.lu.u_factor_unsorted())) + n
    }

    fn solve(&self, x: faer::MatMut<'_, f64>, mem: &mut faer::dyn_stack::MemBuffer) {
        let n = self.row_fwd.len();
        self.lu.solve_in_place_with_conj(
            faer::perm::PermRef::new_checked(&self.row_fwd, &self.row_inv, n),
            faer::perm::PermRef::new_checked(&self.col_fwd, &self.col_inv, n),
            faer::Conj::No,
            x,
            faer::Par::Seq,
            faer::dyn_stack::MemStack::new(mem),
        );
    }
}

/// `L⁻¹ B`, `B` dense `n × n`, at 128 elements (n = 1034), `L` the
/// equilibrated trapezoidal `E - h/2 Ã` at 1 ms:
///
/// - `sparse-simplicial`, `sparse-supernodal`: faer's `SymbolicLu` (COLAMD
///   column order) forced simplicial or supernodal, `B` column-major;
/// - `simplicial-natural`, `simplicial-band-order`: faer's simplicial LU
///   with the natural order `[d; ḋ; k_s, μ]` and with the band order of
///   [`LuKind::Banded`] as column orders;
/// - `banded`: [`LuKind::Banded`], `B` stored by rows, with the row
///   scaling and the permutations in and out
///   ([`ImplicitStep::solve_rows_in_place`]);
/// - `banded-kernel`: the band solve alone, `B` already permuted
///   ([`ImplicitStep::solve_band_rows_in_place`], what the predict runs);
/// - `dense-lu`: faer's dense partial-pivoting LU of the same `L`.
///
/// Returns the flops per right-hand side of each kind (counted from the
/// factors) for the throughput column of the printed table.
fn bench_solve(c: &mut Criterion) -> Vec<(&'static str, usize)> {
    let rotor = rotor_model::Rotor::new(ekf::samples::refined_paper_config(16)).expect("valid rotor");
    let step = |kind| {
        ImplicitStep::from_second_order(rotor.mass(), rotor.stiffness(), rotor.damping(), 1e-3, 2, kind)
            .expect("non-singular")
    };
    let simplicial = step(LuKind::Simplicial);
    let supernodal = step(LuKind::Supernodal);
    let banded = step(LuKind::Banded);
    let n = simplicial.dim();
    let a = simplicial.lhs_sparse();
    let colamd = faer::sparse::linalg::lu::factorize_symbolic_lu(a.symbolic(), Default::default())
        .expect("symbolic LU")
        .col_perm()
        .arrays()
        .0
        .to_vec();
    let with_colamd = SimplicialWithOrder::new(a, colamd);
    let natural = SimplicialWithOrder::new(a, (0..n).collect());
    let band_order = SimplicialWithOrder::new(a, banded.band_order().expect("banded").to_vec());
    let b = faer::Mat::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 13) % 17) as f64 - 8.0);
    let mut x = b.clone();
    let mut group = c.benchmark_group(SOLVE_GROUP);
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2))
        .sample_size(10);
    for (name, s) in [(SOLVE_KINDS[0], &simplicial), (SOLVE_KINDS[1], &supernodal)] {
        let mut scratch = s.solve_scratch(n);
        group.bench_function(BenchmarkId::new(name, 128), |bch| {
            bch.iter(|| {
                x.copy_from(&b);
                s.solve_in_place(x.as_mut(), &mut scratch);
                black_box(x[(0, 0)])
            })
        });
    }
    let mut mem = faer::dyn_stack::MemBuffer::new(faer::sparse::linalg::lu::simplicial::solve_in_place_scratch::<
        usize,
        f64,
    >(n, n, faer::Par::Seq));
    for (name, s) in [(SOLVE_KINDS[2], &natural), (SOLVE_KINDS[3], &band_order)] {
        group.bench_function(BenchmarkId::new(name, 128), |bch| {
            bch.iter(|| {
                x.copy_from(&b);
                s.solve(x.as_mut(), &mut mem);
                black_box(x[(0, 0)])
            })
        });
    }
    // B by rows: the same values, row i of all right-hand sides contiguous.
    let rows: Vec<f64> = (0..n * n).map(|k| b[(k / n, k % n)]).collect();
    let mut y = rows.clone();
    group.bench_function(BenchmarkId::new(SOLVE_KINDS[4], 128), |bch| {
        bch.iter(|| {
            y.copy_from_slice(&rows);
            banded.solve_rows_in_place(&mut y, n);
            black_box(y[0])
        })
    });
    group.bench_function(BenchmarkId::new(SOLVE_KINDS[5], 128), |bch| {
        bch.iter(|| {
            y.copy_from_slice(&rows);
            banded.solve_band_rows_in_place(&mut y, n);
            black_box(y[0])
        })
    });
    let l = simplicial.lhs_dense();
    let dense = faer::Mat::<f64>::from_fn(n, n, |i, j| l[(i, j)]);
    let lu = dense.partial_piv_lu();
    group.bench_function(BenchmarkId::new(SOLVE_KINDS[6], 128), |bch| {
        bch.iter(|| {
            x.copy_from(&b);
            faer::linalg::solvers::SolveCore::solve_in_place_with_conj(&lu, faer::Conj::No, x.as_mut());
            black_box(x[(0, 0)])
        })
    });
    group.finish();
    // The same answers: each kind against the dense LU (relative).
    let mut want = b.clone();
    faer::linalg::solvers::SolveCore::solve_in_place_with_conj(&lu, faer::Conj::No, want.as_mut());
    let rel = |got: &faer::Mat<f64>| (got - &want).norm_l2() / want.norm_l2();
    for (name, s) in [
        ("simplicial (COLAMD)", &with_colamd),
        ("natural", &natural),
        ("band order", &band_order),
    ] {
        let mut t = b.clone();
        s.solve(t.as_mut(), &mut mem);
        println!("{name}: relative difference from the dense LU {:.1e}", rel(&t));
    }
    // `solve_rows_in_place` solves with `E - h/2 Ã` (the row scaling
    // included), as faer's `solve_in_place`: compared with the latter.
    let mut t = rows.clone();
    banded.solve_rows_in_place(&mut t, n);
    let t = faer::Mat::<f64>::from_fn(n, n, |i, j| t[i * n + j]);
    let mut want = b.clone();
    let mut scratch = simplicial.solve_scratch(n);
    simplicial.solve_in_place(want.as_mut(), &mut scratch);
    println!(
        "banded: relative difference from faer's simplicial LU {:.1e}",
        (&t - &want).norm_l2() / want.norm_l2()
    );
    let info = banded.band_info().expect("banded");
    println!("banded: {info:?}");
    vec![
        (SOLVE_KINDS[0], with_colamd.flops_per_rhs()),
        // the supernodal factors have the same column order; their useful
        // flops are counted as the simplicial ones (padding not counted)
        (SOLVE_KINDS[1], with_colamd.flops_per_rhs()),
        (SOLVE_KINDS[2], natural.flops_per_rhs()),
        (SOLVE_KINDS[3], band_order.flops_per_rhs()),
        (SOLVE_KINDS[4], info.solve_flops_per_rhs),
        (SOLVE_KINDS[5], info.solve_flops_per_rhs),
        (SOLVE_KINDS[6], 2 * n * n - n),
    ]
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
    median_in(home, GROUP, backend, elements)
}

fn median_in(home: &Path, group: &str, backend: &str, elements: usize) -> Option<f64> {
    let path = home
        .join(group)
        .join(backend)
        .join(elements.to_string())
        .join("new")
        .join("estimates.json");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    Some(json["median"]["point_estimate"].as_f64()? * 1e-9)
}

fn print_table(flops: &[(&str, usize)]) {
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
    println!(
        "\nL⁻¹ B with a dense n × n B, 128 elements (n = {}):\n",
        mesh_state_dim(128)
    );
    println!("| solver | median | vs dense LU | flops per right-hand side | GFLOP/s |\n|---|---:|---:|---:|---:|");
    let n = mesh_state_dim(128);
    let dense = median_in(&home, SOLVE_GROUP, "dense-lu", 128);
    for &(k, f) in flops {
        if let (Some(t), Some(t0)) = (median_in(&home, SOLVE_GROUP, k, 128), dense) {
            println!(
                "| {k} | {} | {:.2}× | {f} | {:.2} |",
                fmt_time(t),
                t0 / t,
                (f * n) as f64 / t * 1e-9
            );
        }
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
    // Single-threaded everywhere (faer's dense LU solve follows the global
    // setting; the back ends pass `Par::Seq` themselves).
    faer::set_global_parallelism(faer::Par::Seq);
    let mut criterion = Criterion::default().configure_from_args();
    bench_step(&mut criterion);
    let flops = bench_solve(&mut criterion);
    criterion.final_summary();
    print_table(&flops);
    if let (Some(path), Some(home)) = (std::env::var_os("EKF_STEP_PNG"), criterion_home()) {
        match plot(&home, Path::new(&path)) {
            Ok(()) => println!("\nwrote {}", Path::new(&path).display()),
            Err(e) => eprintln!("plot failed: {e}"),
        }
    }
}

/// Log–log plot of the medians: step time against elements, per back end.
fn plot(home: &Path, path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    use plotters::style::FontStyle;
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| "the embedded DejaVu Sans font is invalid")?;
    let series: Vec<(&str, Vec<(f64, f64)>)> = BACKENDS
        .iter()
        .map(|b| {
            let pts = ELEMENTS
                .iter()
                .filter_map(|&e| median_seconds(home, b, e).map(|t| (e as f64, t)))
                .collect();
            (*b, pts)
        })
        .collect();
    let all: Vec<f64> = series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)).collect();
    if all.is_empty() {
        return Err("no medians found".into());
    }
    let lo = all.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let hi = all.iter().cloned().fold(0.0, f64::max) * 2.0;
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "EKF predict + update, real rotor, 1 ms trapezoidal step, 4 sensors",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((6.0..170.0).log_scale(), (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("elements (n = 8 (elements + 1) + 2 states)")
        .y_desc("median step time (s)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()?;
    let colours = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    for ((name, pts), colour) in series.iter().zip(colours) {
        let style = ShapeStyle::from(&colour).stroke_width(2);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), style))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
