//! Why one level of `rotor_model::block_diagonalize` (`levels = 0`) keeps
//! the overdamped cluster as one dense block, measured: for every block
//! larger than 3×3 of that decomposition, the spread and the
//! smallest gap of its eigenvalues, ‖Λ_c‖ (max |entry| and Frobenius), the
//! condition number of the eigenvector matrix of Λ_c (columns of unit
//! length, faer's complex `eigen`), what a second (one-level) block
//! diagonalisation of Λ_c at its own scale gives, and what repeating that on
//! every block larger than 2 until nothing splits gives ("recursive",
//! without the bounds of the refinement in `blockdiag.rs`).
//!
//! ```text
//! cargo run --release -p ekf --example blockdiag_cluster [-- 8 16 32 64 128]
//! ```

use nalgebra::DMatrix;
use rotor_model::{BlockDiagSettings, Rotor, block_diagonalize_with, presets};

/// The single-level decomposition.
fn one_level(a: &DMatrix<f64>) -> Result<rotor_model::BlockDiagonal, rotor_model::ModelError> {
    let settings = BlockDiagSettings {
        levels: 0,
        ..Default::default()
    };
    block_diagonalize_with(a, &settings)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse()).collect::<Result<_, _>>()?;
    let meshes = if args.is_empty() {
        vec![8, 16, 32, 64, 128]
    } else {
        args
    };
    for elements in meshes {
        let rotor = Rotor::new(presets::paper_refined(elements / 8))?;
        let a = rotor.state_matrix();
        let bd = one_level(a)?;
        let anorm = a.abs().max();
        println!(
            "elements {elements}: n {}, max|A| {anorm:.3e}, cond(T) {:.3e}, max block {}",
            a.nrows(),
            bd.condition,
            bd.max_block()
        );
        for (r, ev) in bd.blocks.iter().zip(&bd.eigenvalues) {
            if r.len() <= 3 {
                continue;
            }
            let lc = bd.lambda.view((r.start, r.start), (r.len(), r.len())).into_owned();
            let mut re: Vec<f64> = ev.iter().filter(|l| l.im == 0.0).map(|l| l.re).collect();
            re.sort_by(f64::total_cmp);
            let gap = re.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
            let ncplx = ev.iter().filter(|l| l.im != 0.0).count();
            let near = ev
                .iter()
                .filter(|l| (l.re + 500.0).abs() < 5.0 && l.im.abs() < 5.0)
                .count();
            let fro = lc.norm();
            let cond_v = eigvec_condition(&lc);
            println!(
                "  block {:4}: {} real in [{:.6e}, {:.6e}] (min gap {gap:.2e}, {near} within 5 of -500), {ncplx} complex; max|Λc| {:.3e} ‖Λc‖F {fro:.3e}; cond(V of Λc) {cond_v:.3e}",
                r.len(),
                re.len(),
                re.first().copied().unwrap_or(f64::NAN),
                re.last().copied().unwrap_or(f64::NAN),
                lc.abs().max(),
            );
            let (tc, sizes_c) = recurse(&lc, 0);
            let tci = tc.clone().lu().try_inverse().unwrap();
            let lam2 = &tci * &lc * &tc;
            let mut off = 0.0f64;
            let mut c0 = 0;
            let mut blk = vec![0; lc.nrows()];
            for (b, s) in sizes_c.iter().enumerate() {
                blk[c0..c0 + s].fill(b);
                c0 += s;
            }
            for i in 0..lc.nrows() {
                for j in 0..lc.nrows() {
                    if blk[i] != blk[j] {
                        off = off.max(lam2[(i, j)].abs());
                    }
                }
            }
            let mut hist = std::collections::BTreeMap::new();
            for s in &sizes_c {
                *hist.entry(*s).or_insert(0usize) += 1;
            }
            let n1 = |m: &DMatrix<f64>| m.abs().row_sum().max();
            println!(
                "    recursive: blocks {hist:?}, cond1(Tc) {:.3e}, max off-block {off:.3e}",
                n1(&tc) * n1(&tci)
            );
            match one_level(&lc) {
                Ok(b2) => {
                    let mut sizes = std::collections::BTreeMap::new();
                    for s in b2.block_sizes() {
                        *sizes.entry(s).or_insert(0usize) += 1;
                    }
                    println!(
                        "    second level: blocks {sizes:?}, cond {:.3e}, residual {:.3e}",
                        b2.condition, b2.residual
                    );
                }
                Err(e) => println!("    second level failed: {e}"),
            }
        }
    }
    Ok(())
}

/// Block diagonalisation applied again to every block larger than 2 until
/// nothing splits: the basis and the block sizes.
fn recurse(m: &DMatrix<f64>, depth: usize) -> (DMatrix<f64>, Vec<usize>) {
    let n = m.nrows();
    let Ok(bd) = one_level(m) else {
        return (DMatrix::identity(n, n), vec![n]);
    };
    if bd.blocks.len() == 1 || depth > 6 {
        return (DMatrix::identity(n, n), vec![n]);
    }
    let mut inner = DMatrix::<f64>::zeros(n, n);
    let mut sizes = Vec::new();
    for r in &bd.blocks {
        let lb = bd.lambda.view((r.start, r.start), (r.len(), r.len())).into_owned();
        let (tb, sb) = if r.len() > 2 {
            recurse(&lb, depth + 1)
        } else {
            (DMatrix::identity(r.len(), r.len()), vec![r.len()])
        };
        inner.view_mut((r.start, r.start), (r.len(), r.len())).copy_from(&tb);
        sizes.extend(sb);
    }
    (&bd.t * inner, sizes)
}

/// σ_max/σ_min of the complex eigenvector matrix of `m`, columns of unit
/// length.
fn eigvec_condition(m: &DMatrix<f64>) -> f64 {
    let n = m.nrows();
    let fm = faer::Mat::<f64>::from_fn(n, n, |i, j| m[(i, j)]);
    let Ok(e) = fm.eigen() else { return f64::NAN };
    let u = e.U();
    let mut un = faer::Mat::<faer::c64>::zeros(n, n);
    for j in 0..n {
        let s: f64 = (0..n).map(|i| u[(i, j)].norm_sqr()).sum::<f64>().sqrt();
        for i in 0..n {
            un[(i, j)] = u[(i, j)] / s;
        }
    }
    let Ok(s) = un.singular_values() else { return f64::NAN };
    s[0] / s[n - 1]
}
