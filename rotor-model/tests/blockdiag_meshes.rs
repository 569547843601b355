//! `block_diagonalize` on the paper rotor and its refined meshes, with the
//! refinement (`BlockDiagSettings::levels`, default) against the single
//! level of earlier versions (`levels = 0`): block sizes, cond(T), and the
//! reconstruction of A and of e^(A h) at h = 10 µs (the truth sub-step) and
//! 1 ms (the EKF step) against the block-matrix exponential of the whole A
//! (`discretize_polynomial`, scaling and squaring).
//!
//! Errors are measured where every quantity is O(1) per unit of |λ|:
//! - `lambda`: max |T⁻¹ A T − Λ| / max |Λ|, the dropped off-block part plus
//!   the rounding of the products (a backward error of A);
//! - `phi_z`: max |T⁻¹ Φ T − blockdiag(e^(Λ_b h))|, the reference in the
//!   block coordinates;
//! - `phi`: max |T blockdiag(e^(Λ_b h)) T⁻¹ − Φ| / max |Φ| in physical
//!   coordinates.
//!
//! Tolerances. The refinement must not make `lambda` or `phi` more than 4
//! times that of the single level on the same mesh (plus 1e-15 absolute, the
//! rounding of an O(1) entry), nor `phi_z` more than 4 cond(T')/cond(T)
//! times (`phi_z` maps the reference's own error E as T⁻¹ E T, which grows
//! with cond(T): measured 6.3 times at 32 elements where cond(T) grows 3.7
//! times, while `phi` stays at 1.16e-9). Both are limited by the same things, the
//! rounding of T⁻¹ A T at the scale of max |Λ| (5e8 at 128 elements) times
//! cond(T), and the accuracy of the reference exponential itself (|λ| h up
//! to 5e3 at 10 µs and 5e5 at 1 ms on 128 elements). A factor of 4 allows
//! the larger cond(T) of the refined basis (137 against 61 on the paper
//! rotor, 748 against 204 at 32 elements), and nothing like the 1e-9 … 1e-5
//! that a wrongly dropped coupling of size δ ~ 1e-8 … 1e-4 gives. Absolute
//! bounds on top: `lambda` below 1e-14 (measured ≤ 5e-15), `phi` below the
//! one-level bounds of `src/blockdiag.rs`'s unit tests scaled by mesh.
//!
//! `cargo test --release -p rotor-model --test blockdiag_meshes -- --nocapture`
//! prints the numbers; the 64- and 128-element meshes are `#[ignore]`
//! (about 40 s): add `--ignored`.

use nalgebra::DMatrix;
use rotor_model::{BlockDiagSettings, BlockDiagonal, Rotor, block_diagonalize_with, discretize_polynomial, presets};

/// The three errors of the module docs at one step size.
#[derive(Clone, Copy)]
struct Errors {
    lambda: f64,
    phi_z: f64,
    phi: f64,
}

fn exp_blocks(bd: &BlockDiagonal, h: f64) -> DMatrix<f64> {
    let n = bd.lambda.nrows();
    let mut e = DMatrix::zeros(n, n);
    for r in &bd.blocks {
        let lb = bd.lambda.view((r.start, r.start), (r.len(), r.len())) * h;
        e.view_mut((r.start, r.start), (r.len(), r.len())).copy_from(&lb.exp());
    }
    e
}

fn errors(a: &DMatrix<f64>, phi: &DMatrix<f64>, bd: &BlockDiagonal, h: f64) -> Errors {
    let e = exp_blocks(bd, h);
    let lambda = (&bd.t_inv * a * &bd.t - &bd.lambda).amax() / bd.lambda.amax();
    let phi_z = (&bd.t_inv * phi * &bd.t - &e).amax();
    let phi_err = (&bd.t * &e * &bd.t_inv - phi).amax() / phi.amax();
    Errors {
        lambda,
        phi_z,
        phi: phi_err,
    }
}

/// Structural checks: contiguous blocks covering 0..n, exact zeros off the
/// blocks, T⁻¹ T = I.
fn check_structure(bd: &BlockDiagonal) {
    let n = bd.t.nrows();
    let mut block_of = vec![usize::MAX; n];
    let mut next = 0;
    for (b, r) in bd.blocks.iter().enumerate() {
        assert_eq!(r.start, next);
        next = r.end;
        block_of[r.clone()].fill(b);
    }
    assert_eq!(next, n);
    for i in 0..n {
        for j in 0..n {
            if block_of[i] != block_of[j] {
                assert_eq!(bd.lambda[(i, j)], 0.0, "({i}, {j})");
            }
        }
    }
    let inv = (&bd.t_inv * &bd.t - DMatrix::<f64>::identity(n, n)).amax();
    assert!(inv < 1e-12, "T⁻¹ T − I: {inv:e}");
}

/// One mesh: the refined decomposition against the single level. Returns
/// (largest block one level, largest block refined).
fn mesh(elements: usize, max_block: usize, max_cond: f64, max_phi: [f64; 2]) -> (usize, usize) {
    let rotor = Rotor::new(presets::paper_refined(elements / 8)).unwrap();
    let a = rotor.state_matrix();
    let n = a.nrows();
    let one = block_diagonalize_with(
        a,
        &BlockDiagSettings {
            levels: 0,
            ..Default::default()
        },
    )
    .unwrap();
    let refined = block_diagonalize_with(a, &BlockDiagSettings::default()).unwrap();
    check_structure(&one);
    check_structure(&refined);
    println!(
        "{elements} elements, n {n}: largest block {} -> {}, blocks {} -> {}, cond(T) {:.3e} -> {:.3e}",
        one.max_block(),
        refined.max_block(),
        one.blocks.len(),
        refined.blocks.len(),
        one.condition,
        refined.condition
    );
    for (k, h) in [1e-5, 1e-3].into_iter().enumerate() {
        let (phi, _) = discretize_polynomial(a, &DMatrix::zeros(n, 0), h, 0).unwrap();
        let e1 = errors(a, &phi, &one, h);
        let e2 = errors(a, &phi, &refined, h);
        println!(
            "  h {h:.0e}: one level  Λ {:.2e}  Φ_z {:.2e}  Φ {:.2e}\n          refined    Λ {:.2e}  Φ_z {:.2e}  Φ {:.2e}",
            e1.lambda, e1.phi_z, e1.phi, e2.lambda, e2.phi_z, e2.phi
        );
        // T⁻¹ΦT carries the reference's own error E as T⁻¹ E T, up to
        // cond(T) ‖E‖: its bound scales with the ratio of the conditions
        let ratio = (refined.condition / one.condition).max(1.0);
        for (what, x1, x2, factor) in [
            ("T⁻¹AT − Λ", e1.lambda, e2.lambda, 4.0),
            ("T⁻¹ΦT − e^(Λh)", e1.phi_z, e2.phi_z, 4.0 * ratio),
            ("T e^(Λh) T⁻¹ − Φ", e1.phi, e2.phi, 4.0),
        ] {
            assert!(
                x2 <= factor * x1 + 1e-15,
                "{elements} elements, h {h}: {what} refined {x2:e} against one level {x1:e}"
            );
        }
        assert!(e2.lambda < 1e-14, "{elements} elements: T⁻¹AT − Λ {:e}", e2.lambda);
        assert!(e2.phi < max_phi[k], "{elements} elements, h {h}: {:e}", e2.phi);
    }
    assert!(refined.condition <= max_cond, "cond(T) {}", refined.condition);
    assert!(
        refined.max_block() <= max_block,
        "{elements} elements: {:?}",
        refined.block_sizes()
    );
    (one.max_block(), refined.max_block())
}

/// The paper rotor (8 elements), 16 and 32 elements: the dense block per
/// plane goes from 14/26/75 states to 10/12/16.
#[test]
fn coarse_meshes_split_the_cluster() {
    assert_eq!(mesh(8, 10, 300.0, [1e-10, 1e-10]), (14, 10));
    assert_eq!(mesh(16, 12, 500.0, [1e-9, 1e-9]), (26, 12));
    assert_eq!(mesh(32, 16, 2e3, [1e-8, 1e-8]), (75, 16));
}

/// 64 and 128 elements (about 40 s in release): 150 → 22; at 128 elements
/// no refinement step is within `max_condition_level`, the 301 stays.
#[test]
#[ignore = "about 40 s: cargo test --release -p rotor-model --test blockdiag_meshes -- --ignored"]
fn fine_meshes() {
    assert_eq!(mesh(64, 22, 2e4, [1e-7, 1e-7]), (150, 22));
    assert_eq!(mesh(128, 301, 2e3, [1e-5, 1e-5]), (301, 301));
}
