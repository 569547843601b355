//! Round trip η → T⁻¹ η → T (T⁻¹ η) of `rotor_model::block_diagonalize` on
//! the paper rotor, for a state of the run-up at 0.2 s (realistic scales of
//! displacements and velocities), with 0, 1, 2 and 6 refinement levels
//! (`BlockDiagSettings::levels`): relative error, cond(T), max |T⁻¹T − I|.
//!
//! ```text
//! cargo run --release -p ekf --example blockdiag_roundtrip
//! ```

use nalgebra::{DMatrix, DVector};
use rotor_model::{BlockDiagSettings, Rotor, TruthIntegrator, block_diagonalize_with, presets};

fn main() {
    let rotor = Rotor::new(presets::paper()).expect("paper rotor");
    let a = rotor.state_matrix();
    let n = a.nrows();
    let mut run = TruthIntegrator::new(&rotor, Default::default()).expect("default truth settings");
    run.advance_to(0.2);
    let eta: DVector<f64> = run.state();
    for levels in [0, 1, 2, 6] {
        let s = BlockDiagSettings {
            levels,
            ..Default::default()
        };
        let bd = block_diagonalize_with(a, &s).expect("paper rotor block-diagonalises");
        let back = &bd.t * (&bd.t_inv * &eta);
        let rt = (&back - &eta).amax() / eta.amax();
        let e = (&bd.t_inv * &bd.t - DMatrix::<f64>::identity(n, n)).amax();
        println!(
            "levels {levels}: largest block {:2}, cond(T) {:.3e}, |T T⁻¹ η − η|/|η| {rt:.2e}, max|T⁻¹T − I| {e:.2e}",
            bd.max_block(),
            bd.condition,
        );
    }
}
