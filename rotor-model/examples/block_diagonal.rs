//! Block diagonalisation of the paper rotor's A and of refined meshes:
//! block sizes, cond(T), off-block residual and the error of e^(A h)
//! rebuilt from the blocks, h = 10 µs.
//!
//! ```text
//! cargo run --release -p rotor-model --example block_diagonal [-- 8 16 32 64 128]
//! BD_KAPPA=10 BD_PAIRS=1 cargo run ...   (other max_condition; list the blocks' eigenvalues)
//! ```

use nalgebra::DMatrix;
use rotor_model::{BlockDiagSettings, Rotor, block_diagonalize_with, discretize_polynomial, presets};

fn main() -> anyhow::Result<()> {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse()).collect::<Result<_, _>>()?;
    let meshes = if args.is_empty() {
        vec![8, 16, 32, 64, 128]
    } else {
        args
    };
    let h = 1e-5;
    for elements in meshes {
        let rotor = Rotor::new(presets::paper_refined(elements / 8))?;
        let a = rotor.state_matrix();
        let n = a.nrows();
        let start = std::time::Instant::now();
        // BD_KAPPA overrides BlockDiagSettings::max_condition (default 3)
        let mut settings = BlockDiagSettings::default();
        if let Some(k) = std::env::var("BD_KAPPA").ok().and_then(|v| v.parse().ok()) {
            settings.max_condition = k;
        }
        let bd = block_diagonalize_with(a, &settings)?;
        let secs = start.elapsed().as_secs_f64();
        let mut sizes = std::collections::BTreeMap::new();
        for s in bd.block_sizes() {
            *sizes.entry(s).or_insert(0usize) += 1;
        }
        // e^(Ah) from the blocks against the block-matrix exponential
        let mut e = DMatrix::zeros(n, n);
        for r in &bd.blocks {
            let lb = bd.lambda.view((r.start, r.start), (r.len(), r.len())) * h;
            e.view_mut((r.start, r.start), (r.len(), r.len())).copy_from(&lb.exp());
        }
        let phi_blocks = &bd.t * &e * &bd.t_inv;
        let zero = DMatrix::zeros(n, 0);
        let (phi, _) = discretize_polynomial(a, &zero, h, 0)?;
        let err = (&phi_blocks - &phi).abs().max() / phi.abs().max();
        // the same difference scaled entry by entry by the row and column
        // norms of Φ (the state mixes m, rad, m/s: a max-relative error is
        // dominated by the largest unit)
        let rows: Vec<f64> = (0..n).map(|i| phi.row(i).abs().max()).collect();
        let cols: Vec<f64> = (0..n).map(|j| phi.column(j).abs().max()).collect();
        let scaled = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| (phi_blocks[(i, j)] - phi[(i, j)]).abs() / (rows[i] * cols[j]).sqrt().max(f64::MIN_POSITIVE))
            .fold(0.0f64, f64::max);
        let modal = (&bd.t_inv * &phi * &bd.t - &e).abs().max();
        let ad = (&bd.t_inv * a * &bd.t - &bd.lambda).abs().max() / bd.lambda.abs().max();
        let pairs: Vec<_> = bd.eigenvalues.iter().filter(|e| e.len() == 2).map(|e| e[0]).collect();
        if std::env::var("BD_PAIRS").is_ok() {
            for p in &pairs {
                println!("   pair {:.6e} {:+.6e}i", p.re, p.im);
            }
            for e in bd.eigenvalues.iter().filter(|e| e.len() > 2) {
                let re: Vec<f64> = e.iter().map(|c| c.re).collect();
                println!(
                    "   group of {}: re in [{:.4e}, {:.4e}], max |im| {:.3e}",
                    e.len(),
                    re.iter().copied().fold(f64::INFINITY, f64::min),
                    re.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    e.iter().map(|c| c.im.abs()).fold(0.0, f64::max)
                );
            }
        }
        println!("   scaled err {scaled:.3e}  modal err of reference {modal:.3e}  recomputed residual {ad:.3e}");
        println!(
            "elements {elements:3}  n {n:5}  blocks {:?} (size: count)  cond(T_b) {:.3e}  residual {:.3e} (global {:.3e})  exp(Ah) rel err {:.3e}  [{secs:.2} s]",
            sizes, bd.condition, bd.residual, bd.residual_global, err
        );
    }
    Ok(())
}
