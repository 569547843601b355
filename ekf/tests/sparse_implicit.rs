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
