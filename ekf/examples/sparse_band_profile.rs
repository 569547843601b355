//! Profiling driver for the band solve of `docs/sparse-study.md`: `reps`
//! solves `L⁻¹ B` with a dense `n × n` `B` at 128 elements (n = 1,034),
//! the kernel of `lu_solve_n_rhs/banded-kernel/128`, and, with `faer` as
//! second argument, faer's simplicial LU solve instead
//! (`lu_solve_n_rhs/sparse-simplicial/128`).
//!
//! ```text
//! cargo build --release -p ekf --example sparse_band_profile
//! perf record -g target/release/examples/sparse_band_profile 50
//! valgrind --tool=callgrind target/release/examples/sparse_band_profile 2 faer
//! ```
//!
//! Prints the mean wall time per solve (a profile aid only; the study's
//! numbers are criterion's).

use ekf::{ImplicitStep, LuKind};

fn main() {
    let mut args = std::env::args().skip(1);
    let reps: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(20);
    let faer_lu = args.next().as_deref() == Some("faer");
    let rotor = rotor_model::Rotor::new(ekf::samples::refined_paper_config(16)).expect("valid rotor");
    let kind = if faer_lu { LuKind::Simplicial } else { LuKind::Banded };
    let step = ImplicitStep::from_second_order(rotor.mass(), rotor.stiffness(), rotor.damping(), 1e-3, 2, kind)
        .expect("non-singular");
    let n = step.dim();
    println!("n = {n}, nnz(L) = {}, band: {:?}", step.nnz(), step.band_info());
    let b: Vec<f64> = (0..n * n)
        .map(|k| ((k / n * 7 + k % n * 13) % 17) as f64 - 8.0)
        .collect();
    let mut y = b.clone();
    let mut x = faer::Mat::<f64>::from_fn(n, n, |i, j| b[i * n + j]);
    let mut scratch = step.solve_scratch(n);
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        if faer_lu {
            step.solve_in_place(x.as_mut(), &mut scratch);
        } else {
            y.copy_from_slice(&b);
            step.solve_band_rows_in_place(&mut y, n);
        }
    }
    let dt = t0.elapsed().as_secs_f64() / reps as f64;
    println!(
        "{} solve, n = {n}: {:.3} ms per solve",
        if faer_lu { "faer simplicial" } else { "band" },
        dt * 1e3
    );
    std::hint::black_box((y[0], x[(0, 0)]));
}
