//! The P-metric projection of `ekf::ParameterProjection` (issue 7): a
//! feasible estimate is unchanged, two hand-computed 2-D cases, and the
//! reduction to the bounded coordinates against the full QP in `P⁻¹`.
//!
//! Tolerances: clarabel's default stopping tolerances are 1e-8 (relative
//! gap and feasibility), so coordinates that come out of the interior-point
//! solution are compared to 1e-7; coordinates snapped onto an active bound
//! are exact.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use ekf::{CovarianceCorrection, ParameterProjection, ProjectionOutcome, ProjectionStats, StateBound};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn bound(index: usize, lower: f64, upper: f64) -> StateBound {
    StateBound { index, lower, upper }
}

fn random_spd(n: usize, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    &a * a.transpose() + DMatrix::identity(n, n) * 0.1
}

#[test]
fn feasible_estimate_is_unchanged_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let p0 = random_spd(6, &mut rng);
    let x0 = DVector::from_vec(vec![0.3, -2.0, 5.0, 0.0, 1.0, 0.2]);
    for correction in [CovarianceCorrection::None, CovarianceCorrection::ActiveSet] {
        // x[3] = 0 sits exactly on its lower bound: still feasible.
        let bounds = vec![bound(3, 0.0, 100.0), bound(5, 0.0, 2.0)];
        let mut proj = ParameterProjection::new(6, bounds, correction).unwrap();
        let (mut x, mut p) = (x0.clone(), p0.clone());
        assert_eq!(proj.project(&mut x, &mut p), ProjectionOutcome::Feasible);
        assert_eq!(x, x0);
        assert_eq!(p, p0);
        assert_eq!(
            proj.stats(),
            ProjectionStats {
                calls: 1,
                feasible: 1,
                solved: 0,
                fallbacks: 0
            }
        );
    }
}

/// P = [[2, 1], [1, 2]], x̂ = (2, 0.5), P⁻¹ = [[2, −1], [−1, 2]] / 3.
fn case_2d() -> (DVector<f64>, DMatrix<f64>) {
    (
        DVector::from_vec(vec![2.0, 0.5]),
        DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]),
    )
}

#[test]
fn hand_computed_2d_edge() {
    // z0 <= 1, −10 <= z1 <= 10. On the edge z0 = 1 the cost
    // [2 − 2(−1)(z1 − ½)·… ] is minimised where d/dz1 = 2 + 4(z1 − ½) = 0:
    // z1 = 0 (= x̂1 + P10/P00 (1 − x̂0)). The bound on z1 is inactive.
    let (x0, p0) = case_2d();
    let mut proj = ParameterProjection::new(
        2,
        vec![bound(0, -10.0, 1.0), bound(1, -10.0, 10.0)],
        CovarianceCorrection::ActiveSet,
    )
    .unwrap();
    let (mut x, mut p) = (x0, p0);
    assert_eq!(proj.project(&mut x, &mut p), ProjectionOutcome::Projected { active: 1 });
    assert_eq!(x[0], 1.0);
    assert!(x[1].abs() < 1e-7, "z1 = {}", x[1]);
    // Conditioned on z0 = 1: [[0, 0], [0, 2 − 1/2]].
    let expect = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 1.5]);
    assert!((&p - &expect).abs().max() < 1e-12, "{p}");
}

#[test]
fn hand_computed_2d_corner() {
    // z0 <= 1, z1 >= 0.5: the edge point (1, 0) violates z1 >= 0.5, so the
    // projection is the corner (1, 0.5). KKT: ∇ = P⁻¹ (z − x̂) = (−2/3, 1/3)
    // = −λ0 e0 + λ1 e1 with λ0 = 2/3 >= 0, λ1 = 1/3 >= 0.
    let (x0, p0) = case_2d();
    let mut proj = ParameterProjection::new(
        2,
        vec![bound(0, f64::NEG_INFINITY, 1.0), bound(1, 0.5, f64::INFINITY)],
        CovarianceCorrection::None,
    )
    .unwrap();
    // x̂1 = 0.5 is on its bound, x̂0 violates its bound: the QP runs.
    let (mut x, mut p) = (x0, p0.clone());
    assert_eq!(proj.project(&mut x, &mut p), ProjectionOutcome::Projected { active: 2 });
    assert_eq!(x.as_slice(), &[1.0, 0.5]);
    assert_eq!(p, p0, "CovarianceCorrection::None keeps P");
    assert_eq!(proj.stats().solved, 1);
}

/// The full QP `min ½ (z − x̂)ᵀ P⁻¹ (z − x̂)` over all `n` entries, with `P⁻¹`
/// formed densely: the reference the reduction must reproduce.
fn full_qp(x: &DVector<f64>, p: &DMatrix<f64>, bounds: &[StateBound]) -> DVector<f64> {
    let n = x.len();
    let pinv = p.clone().try_inverse().unwrap();
    let pinv = (&pinv + pinv.transpose()) * 0.5;
    let q: Vec<f64> = (-&pinv * x).iter().copied().collect();
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(pinv[(i, j)]);
        }
        colptr.push(rowval.len());
    }
    let pm = CscMatrix::new(n, n, colptr, rowval, nzval);
    let mut a = DMatrix::zeros(2 * bounds.len(), n);
    let mut b = Vec::new();
    for (k, bd) in bounds.iter().enumerate() {
        a[(2 * k, bd.index)] = 1.0;
        b.push(bd.upper);
        a[(2 * k + 1, bd.index)] = -1.0;
        b.push(-bd.lower);
    }
    let rows: Vec<Vec<f64>> = (0..a.nrows()).map(|i| a.row(i).iter().copied().collect()).collect();
    let am = CscMatrix::from(&rows);
    let settings = DefaultSettings::<f64> {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut s = DefaultSolver::new(&pm, &q, &am, &b, &[NonnegativeConeT(b.len())], settings).unwrap();
    s.solve();
    assert_eq!(s.solution.status, SolverStatus::Solved);
    DVector::from_vec(s.solution.x.clone())
}

#[test]
fn reduction_matches_the_full_qp() {
    let mut rng = ChaCha8Rng::seed_from_u64(2021);
    let n = 8;
    let bounds = vec![bound(6, 0.0, 100.0), bound(7, 0.0, 2.0)];
    let mut moved = 0;
    for _ in 0..20 {
        let p0 = random_spd(n, &mut rng);
        let x0 = DVector::from_fn(n, |i, _| {
            if i < 6 {
                rng.random_range(-1.0..1.0)
            } else {
                rng.random_range(-1.5..3.0)
            }
        });
        let reference = full_qp(&x0, &p0, &bounds);
        let mut proj = ParameterProjection::new(n, bounds.clone(), CovarianceCorrection::None).unwrap();
        let (mut x, mut p) = (x0.clone(), p0.clone());
        let outcome = proj.project(&mut x, &mut p);
        if outcome != ProjectionOutcome::Feasible {
            moved += 1;
        }
        let err = (&x - &reference).abs().max() / reference.abs().max().max(1.0);
        assert!(
            err < 1e-6,
            "reduced vs full QP: relative error {err:e}\n{x}\n{reference}"
        );
        for b in &bounds {
            assert!((b.lower..=b.upper).contains(&x[b.index]), "{}", x[b.index]);
        }
    }
    // The draw must exercise the QP, not only the feasible shortcut.
    assert!(moved >= 10, "only {moved} of 20 draws were infeasible");
}

#[test]
fn bad_bounds_are_rejected() {
    assert!(ParameterProjection::new(2, vec![bound(2, 0.0, 1.0)], CovarianceCorrection::None).is_err());
    assert!(ParameterProjection::new(2, vec![bound(0, 1.0, 0.0)], CovarianceCorrection::None).is_err());
    assert!(
        ParameterProjection::new(
            2,
            vec![bound(0, 0.0, 1.0), bound(0, 0.0, 2.0)],
            CovarianceCorrection::None
        )
        .is_err()
    );
}
