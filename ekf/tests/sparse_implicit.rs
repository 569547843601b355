//! The sparse faer back end on the real rotor: the trapezoidal step of
//! `E η̇ = Ã η` on sparse LU factors against a dense run of the same scheme
//! (dense `Φ = (E - h/2 Ã)⁻¹ (E + h/2 Ã)`, formed here for the test only).

use ekf::samples::{ImplicitForm, ImplicitRotorProblem, implicit_rotor_problem, simulate_implicit};
use ekf::{
    Backend, DenseFaer, DenseNalgebra, Ekf, ImplicitStep, LuKind, SelectionMeasurement, SparseFaer, StepStatus,
    StructuredFaer,
};
use nalgebra::{DMatrix, DVector};

const STEPS: usize = 20;

fn rel_vec(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

fn rel_mat(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// States and covariances after every predict and every update.
fn trace<B: Backend + Default>(
    problem: &ImplicitRotorProblem,
    form: ImplicitForm,
    zs: &[Vec<f64>],
) -> Vec<(DVector<f64>, DMatrix<f64>)> {
    let n = problem.setup.x0.len();
    let mut filter = Ekf::new(
        problem.process.with_form(form),
        SelectionMeasurement::new(n, problem.measured.clone()),
        problem.setup.clone(),
        B::default(),
    )
    .expect("valid problem");
    let mut out = Vec::new();
    for z in zs {
        assert_eq!(filter.predict().unwrap(), StepStatus::Predicted);
        out.push((filter.state().clone(), filter.covariance().clone()));
        assert!(matches!(filter.update(z).unwrap(), StepStatus::Updated { .. }));
        out.push((filter.state().clone(), filter.covariance().clone()));
    }
    out
}

fn worst(got: &[(DVector<f64>, DMatrix<f64>)], want: &[(DVector<f64>, DMatrix<f64>)]) -> (f64, f64) {
    got.iter()
        .zip(want)
        .fold((0.0f64, 0.0f64), |(wx, wp), ((x, p), (x0, p0))| {
            (wx.max(rel_vec(x, x0)), wp.max(rel_mat(p, p0)))
        })
}

/// 2-norm condition number of the equilibrated `L = S (E - h/2 Ã)`.
fn condition(step: &ImplicitStep) -> f64 {
    let sv = step.lhs_dense().singular_values();
    sv.max() / sv.min()
}

/// The tolerance: two backward-stable solves with `L` (sparse LU with its
/// column ordering, dense LU) may differ by up to about `κ(L) ε` in the
/// forward error, and `κ(L)` of the rotor grows with the mesh (the stiff
/// rotational modes: 4.5e5 at 8 elements, 7.8e6 at 16, 1.3e8 at 32). So the
/// agreement is asserted to `κ(L) ε`, not to a fixed 1e-12.
fn tolerance(step: &ImplicitStep) -> f64 {
    condition(step) * f64::EPSILON
}

fn agree(refine: usize, lu_kind: LuKind) {
    let problem = implicit_rotor_problem(refine, ImplicitForm::Sparse, lu_kind, 7).unwrap();
    let kappa = condition(problem.process.step());
    let tol = tolerance(problem.process.step());
    println!("{} elements: κ(L) = {kappa:.2e}, tolerance κ ε = {tol:.1e}", 8 * refine);
    let (_, zs) = simulate_implicit(&problem, STEPS, 8);
    // Reference: dense nalgebra on the dense Φ of the same scheme.
    let reference = trace::<DenseNalgebra>(&problem, ImplicitForm::DenseBase, &zs);
    for (name, t) in [
        ("sparse-faer", trace::<SparseFaer>(&problem, ImplicitForm::Sparse, &zs)),
        (
            "dense-nalgebra (densified)",
            trace::<DenseNalgebra>(&problem, ImplicitForm::Sparse, &zs),
        ),
        (
            "dense-faer (densified)",
            trace::<DenseFaer>(&problem, ImplicitForm::Sparse, &zs),
        ),
        (
            "structured-faer (densified)",
            trace::<StructuredFaer>(&problem, ImplicitForm::Sparse, &zs),
        ),
        (
            "sparse-faer on dense base",
            trace::<SparseFaer>(&problem, ImplicitForm::DenseBase, &zs),
        ),
    ] {
        let (wx, wp) = worst(&t, &reference);
        println!(
            "{} elements, {lu_kind:?}, {name}: worst x {wx:.1e}, P {wp:.1e}",
            8 * refine
        );
        assert!(wx <= tol && wp <= tol, "{name}: x {wx:.1e}, P {wp:.1e} > {tol:.0e}");
    }
}

#[test]
fn sparse_agrees_with_dense_implicit_scheme_8_elements() {
    agree(1, LuKind::Auto);
}

#[test]
fn sparse_agrees_with_dense_implicit_scheme_32_elements() {
    agree(4, LuKind::Auto);
}

#[test]
fn simplicial_and_supernodal_agree_with_dense() {
    agree(2, LuKind::Simplicial);
    agree(2, LuKind::Supernodal);
}

/// `Φ x` on the sparse factors equals the dense `Φ` times `x`.
#[test]
fn sparse_step_matches_dense_transition() {
    let problem = implicit_rotor_problem(2, ImplicitForm::Sparse, LuKind::Auto, 3).unwrap();
    let step = problem.process.step();
    let n = step.dim();
    let x = &problem.setup.x0;
    let mut y = DVector::zeros(n);
    let mut scratch = step.solve_scratch(1);
    step.apply(
        faer::MatMut::from_column_major_slice_mut(y.as_mut_slice(), n, 1),
        faer::MatRef::from_column_major_slice(x.as_slice(), n, 1),
        &mut scratch,
    );
    let want = step.dense_transition() * x;
    let err = rel_vec(&y, &want);
    let tol = tolerance(step);
    assert!(err <= tol, "Φ x: {err:.1e} > {tol:.1e}");
    // L Φ = R, with Φ from the dense LU
    let res = rel_mat(&(step.lhs_dense() * step.dense_transition()), &step.rhs_dense());
    assert!(res <= 1e-14, "L Φ - R: {res:.1e}");
}

/// A-stability: the trapezoidal Φ of the 32-element rotor (stiff rotational
/// modes with |λ| h ≫ 1) has spectral radius at most 1; its parameter
/// block is the identity, so exactly 1 up to rounding.
#[test]
fn implicit_step_is_stable_on_fine_mesh() {
    let problem = implicit_rotor_problem(4, ImplicitForm::Sparse, LuKind::Auto, 3).unwrap();
    let step = problem.process.step();
    let nd = (step.dim() - 2) / 2;
    let phi = step.dense_transition().view((0, 0), (2 * nd, 2 * nd)).into_owned();
    let rho = phi
        .complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0f64, f64::max);
    println!("spectral radius of the trapezoidal Φ, 32 elements: {rho:.15}");
    assert!(rho < 1.0, "spectral radius {rho}");
}

/// The symbolic factorisation is made once; a new step size only redoes the
/// numeric LU, and gives bit for bit the factors of a fresh construction.
#[test]
fn set_step_reuses_symbolic_and_equals_fresh_construction() {
    let rotor = rotor_model::Rotor::new(ekf::samples::refined_paper_config(2)).unwrap();
    let (m, k, d) = (rotor.mass(), rotor.stiffness(), rotor.damping());
    let mut a = ImplicitStep::from_second_order(m, k, d, 1e-3, 2, LuKind::Auto).unwrap();
    a.set_step(5e-5).unwrap();
    let b = ImplicitStep::from_second_order(m, k, d, 5e-5, 2, LuKind::Auto).unwrap();
    let n = a.dim();
    let x = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
    let apply = |s: &ImplicitStep| {
        let mut y = DVector::zeros(n);
        let mut scratch = s.solve_scratch(1);
        s.apply(
            faer::MatMut::from_column_major_slice_mut(y.as_mut_slice(), n, 1),
            faer::MatRef::from_column_major_slice(x.as_slice(), n, 1),
            &mut scratch,
        );
        y
    };
    assert_eq!(apply(&a), apply(&b));
    assert_eq!(a, b);
    assert!(a.set_step(0.0).is_err());
    assert!(a.set_step(f64::NAN).is_err());
}

/// The implicit step's dimension must match the state: a typed error.
#[test]
fn wrong_step_dimension_is_rejected() {
    let problem = implicit_rotor_problem(1, ImplicitForm::Sparse, LuKind::Auto, 3).unwrap();
    let n = problem.setup.x0.len();
    let mut setup = problem.setup.clone();
    // A selection of a larger state with a matching process is fine; here
    // the measurement claims n + 1 states.
    setup.x0 = DVector::zeros(n);
    let err = Ekf::new(
        problem.process.clone(),
        SelectionMeasurement::new(n + 1, problem.measured.clone()),
        setup,
        SparseFaer::default(),
    )
    .unwrap_err();
    assert!(matches!(err, ekf::EkfError::DimensionMismatch { .. }), "{err:?}");
}

#[test]
fn banded_agrees_with_dense_implicit_scheme() {
    agree(1, LuKind::Banded);
    agree(4, LuKind::Banded);
}

/// Plane of a displacement or velocity state of the rotor: `y, θx` (DOFs
/// `4i`, `4i + 3`) form one bending plane, `x, θy` the other; the two
/// parameters are their own.
fn plane(state: usize, nd: usize) -> usize {
    if state >= 2 * nd {
        return 2 + state - 2 * nd;
    }
    match (state % nd) % 4 {
        0 | 3 => 0,
        _ => 1,
    }
}

/// The band structure the band LU relies on: `L` does not couple the two
/// bending planes (no gyroscopic terms in the model), reverse Cuthill–McKee
/// finds the four parts (two planes, two parameters) and numbers each plane
/// to bandwidth 7 (4 states per node, neighbouring nodes coupled), and the
/// factorisation makes no row exchange, so `U` keeps bandwidth 7.
#[test]
fn band_structure_of_the_rotor() {
    for refine in [1, 4, 16] {
        let rotor = rotor_model::Rotor::new(ekf::samples::refined_paper_config(refine)).unwrap();
        let step = ImplicitStep::from_second_order(
            rotor.mass(),
            rotor.stiffness(),
            rotor.damping(),
            1e-3,
            2,
            LuKind::Banded,
        )
        .unwrap();
        let nd = rotor.n_dof();
        let l = step.lhs_dense();
        let mut cross = 0usize;
        for i in 0..step.dim() {
            for j in 0..step.dim() {
                if plane(i, nd) != plane(j, nd) && l[(i, j)] != 0.0 {
                    cross += 1;
                }
            }
        }
        assert_eq!(cross, 0, "entries of L coupling the planes");
        let info = step.band_info().unwrap();
        println!("{} elements: {info:?}", 8 * refine);
        assert_eq!(info.components, 4);
        assert_eq!((info.lower, info.upper, info.upper_u), (7, 6, 6));
        assert!(!info.pivoting && !info.row_exchanges);
        // No growth (the argument in `ImplicitStep::from_second_order`).
        assert!(info.growth <= 2.0, "{info:?}");
        // The order keeps each part contiguous.
        let order = step.band_order().unwrap();
        let changes = order.windows(2).filter(|w| plane(w[0], nd) != plane(w[1], nd)).count();
        assert_eq!(changes, 3);
    }
}

/// The band LU (no pivoting) against faer's simplicial LU (partial
/// pivoting) of the same `L`, on `Φ B` and `L⁻¹ B` for a dense `B` (n
/// right-hand sides, both layouts): 1e-12 relative. On a 20-step filter run
/// (x̂, P after every predict and update), where the gain's solve amplifies
/// the difference of the two factorisations, to `κ(L) ε` as in [`agree`]
/// (1e-10 at 8 elements, 1.7e-9 at 16; measured 1.1e-12 and below).
#[test]
fn banded_agrees_with_faer_lu() {
    for refine in [1, 2] {
        let rotor = rotor_model::Rotor::new(ekf::samples::refined_paper_config(refine)).unwrap();
        let make = |kind| {
            ImplicitStep::from_second_order(rotor.mass(), rotor.stiffness(), rotor.damping(), 1e-3, 2, kind).unwrap()
        };
        let (band, faer_lu) = (make(LuKind::Banded), make(LuKind::Simplicial));
        let n = band.dim();
        let b = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 13) % 17) as f64 - 8.0);
        let apply = |s: &ImplicitStep| {
            let mut y = DMatrix::zeros(n, n);
            let mut scratch = s.solve_scratch(n);
            s.apply(
                faer::MatMut::from_column_major_slice_mut(y.as_mut_slice(), n, n),
                faer::MatRef::from_column_major_slice(b.as_slice(), n, n),
                &mut scratch,
            );
            y
        };
        let want = apply(&faer_lu);
        let err = rel_mat(&apply(&band), &want);
        // rows layout: B by rows (the transpose's column-major storage)
        let mut rows = b.transpose().as_slice().to_vec();
        band.solve_rows_in_place(&mut rows, n);
        let mut cols = b.clone();
        let mut scratch = faer_lu.solve_scratch(n);
        faer_lu.solve_in_place(
            faer::MatMut::from_column_major_slice_mut(cols.as_mut_slice(), n, n),
            &mut scratch,
        );
        let err_rows = rel_mat(&DMatrix::from_row_slice(n, n, &rows), &cols);
        println!("{} elements: Φ B {err:.1e}, L⁻¹ B by rows {err_rows:.1e}", 8 * refine);
        assert!(err <= 1e-12 && err_rows <= 1e-12, "{err:.1e} {err_rows:.1e}");
    }
    for refine in [1, 2] {
        let banded = implicit_rotor_problem(refine, ImplicitForm::Sparse, LuKind::Banded, 7).unwrap();
        let simplicial = implicit_rotor_problem(refine, ImplicitForm::Sparse, LuKind::Simplicial, 7).unwrap();
        let (_, zs) = simulate_implicit(&simplicial, STEPS, 8);
        let (wx, wp) = worst(
            &trace::<SparseFaer>(&banded, ImplicitForm::Sparse, &zs),
            &trace::<SparseFaer>(&simplicial, ImplicitForm::Sparse, &zs),
        );
        println!("{} elements, filter run: worst x {wx:.1e}, P {wp:.1e}", 8 * refine);
        let tol = tolerance(banded.process.step());
        assert!(wx <= tol && wp <= tol, "x {wx:.1e}, P {wp:.1e} > {tol:.1e}");
    }
}

/// A new step size on the band factors equals a fresh construction bit for
/// bit.
#[test]
fn banded_set_step_equals_fresh_construction() {
    let rotor = rotor_model::Rotor::new(ekf::samples::refined_paper_config(2)).unwrap();
    let (m, k, d) = (rotor.mass(), rotor.stiffness(), rotor.damping());
    let mut a = ImplicitStep::from_second_order(m, k, d, 1e-3, 2, LuKind::Banded).unwrap();
    a.set_step(5e-5).unwrap();
    let b = ImplicitStep::from_second_order(m, k, d, 5e-5, 2, LuKind::Banded).unwrap();
    let n = a.dim();
    let x: Vec<f64> = (0..3 * n).map(|i| (i as f64 * 0.37).sin()).collect();
    let (mut xa, mut xb) = (x.clone(), x);
    a.solve_rows_in_place(&mut xa, 3);
    b.solve_rows_in_place(&mut xb, 3);
    assert_eq!(xa, xb);
    assert_eq!(a.band_info(), b.band_info());
}
