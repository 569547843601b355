//! Standard sample problems, shared by the tests, the benches and the
//! filterpy cross-check: a bilinear process model with a low-rank Jacobian
//! correction shaped like the paper's contact term, and seeded random
//! problems of any size.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use std::sync::Arc;

use rotor_model::{Rotor, RotorConfig, presets};

use crate::{
    BlockDiagonalMatrix, EkfError, FilterSetup, ImplicitStep, JacobianStructure, LinearMeasurement, LuKind,
    ProcessModel,
};

/// One bilinear term `g · a · x[i] · x[j]` of a [`BilinearProcess`].
#[derive(Debug, Clone, PartialEq)]
pub struct Coupling {
    /// Direction `g` (length `n`).
    pub direction: DVector<f64>,
    /// Scalar gain `a`.
    pub gain: f64,
    /// First factor's index `i`.
    pub i: usize,
    /// Second factor's index `j`.
    pub j: usize,
}

/// How a [`BilinearProcess`] declares its Jacobian; both give the same
/// matrix, through different back-end code paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JacobianForm {
    /// [`JacobianStructure::Dense`]: the model fills `F₀ + ΔF` every step.
    Dense,
    /// [`JacobianStructure::BasePlusColumns`]: `F₀` once, the `2 c`
    /// correction columns every step.
    BasePlusColumns,
}

/// `f(x) = F₀ x + Σ_c g_c a_c x[i_c] x[j_c]`, whose Jacobian
/// `F₀ + Σ_c g_c a_c (x[j_c] e_{i_c}ᵀ + x[i_c] e_{j_c}ᵀ)` has the structure of
/// the paper's eq. (20): a constant base plus a correction in a few columns
/// (`y₅ k_s` and `x₅ μ` terms touch the columns of `y₅, x₅, k_s, μ`).
#[derive(Debug, Clone, PartialEq)]
pub struct BilinearProcess {
    f0: DMatrix<f64>,
    couplings: Vec<Coupling>,
    form: JacobianForm,
}

impl BilinearProcess {
    /// The model with base `f0` (`n × n`) and the given couplings.
    pub fn new(f0: DMatrix<f64>, couplings: Vec<Coupling>, form: JacobianForm) -> Self {
        Self { f0, couplings, form }
    }

    /// The same model, declaring its Jacobian as `form`.
    pub fn with_form(&self, form: JacobianForm) -> Self {
        Self { form, ..self.clone() }
    }

    /// The base matrix `F₀`.
    pub fn base(&self) -> &DMatrix<f64> {
        &self.f0
    }

    /// The couplings.
    pub fn couplings(&self) -> &[Coupling] {
        &self.couplings
    }

    /// `f(x)`.
    pub fn eval(&self, x: &DVector<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(x.len());
        self.eval_into(x, &mut out);
        out
    }

    fn eval_into(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.f0, x, 0.0);
        for c in &self.couplings {
            out.axpy(c.gain * x[c.i] * x[c.j], &c.direction, 1.0);
        }
    }

    /// The full Jacobian `∂f/∂x` at `x`.
    pub fn dense_jacobian(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let mut f = self.f0.clone();
        for c in &self.couplings {
            let mut col = f.column_mut(c.i);
            col.axpy(c.gain * x[c.j], &c.direction, 1.0);
            let mut col = f.column_mut(c.j);
            col.axpy(c.gain * x[c.i], &c.direction, 1.0);
        }
        f
    }
}

impl ProcessModel for BilinearProcess {
    fn state_dim(&self) -> usize {
        self.f0.nrows()
    }

    fn jacobian_structure(&self) -> JacobianStructure {
        match self.form {
            JacobianForm::Dense => JacobianStructure::Dense,
            JacobianForm::BasePlusColumns => JacobianStructure::BasePlusColumns {
                base: self.f0.clone(),
                columns: self.couplings.iter().flat_map(|c| [c.i, c.j]).collect(),
            },
        }
    }

    fn propagate(&mut self, _step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        self.eval_into(x, x_next);
    }

    fn jacobian(&mut self, _step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        match self.form {
            JacobianForm::Dense => values.copy_from(&self.dense_jacobian(x)),
            JacobianForm::BasePlusColumns => {
                for (k, c) in self.couplings.iter().enumerate() {
                    values.column_mut(2 * k).axpy(c.gain * x[c.j], &c.direction, 0.0);
                    values.column_mut(2 * k + 1).axpy(c.gain * x[c.i], &c.direction, 0.0);
                }
            }
        }
    }
}

/// A seeded random filter problem: process, measured indices and setup.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomProblem {
    /// The process model.
    pub process: BilinearProcess,
    /// Zero-based measured state indices (`H` selects them).
    pub measured: Vec<usize>,
    /// Initial estimate and noise covariances.
    pub setup: FilterSetup,
}

/// State size of a paper-style augmented state for a mesh of `elements`
/// beam elements: 4 DOFs per node, positions and velocities, plus `k_s` and
/// `μ`: `2 · 4 · (elements + 1) + 2` (74 for the paper's 8 elements).
pub fn mesh_state_dim(elements: usize) -> usize {
    2 * 4 * (elements + 1) + 2
}

fn normal_matrix(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.sample::<f64, _>(StandardNormal))
}

fn spd(rng: &mut ChaCha8Rng, n: usize, scale: f64, floor: f64) -> DMatrix<f64> {
    let a = normal_matrix(rng, n, n);
    let mut s = (&a * a.transpose()) * (scale / n as f64);
    for i in 0..n {
        s[(i, i)] += floor;
    }
    crate::validate::symmetrised(&s)
}

/// A random problem of size `n`:
///
/// - `F₀ = 0.9 G / √n` with `G` standard normal (spectral radius about 0.9);
/// - one coupling per pair in `couplings`, with direction `N(0, 1/n)` and
///   gain `coupling_gain`;
/// - `P₀ = A Aᵀ / n + 0.5 I`, `Q = 0.01 (B Bᵀ / n + I)`,
///   `R = 0.1 (C Cᵀ / m + I)` (all SPD, fully dense);
/// - `x̂₀` standard normal.
///
/// Same `seed`, same problem (ChaCha8).
pub fn random_problem(
    n: usize,
    measured: Vec<usize>,
    couplings: &[(usize, usize)],
    coupling_gain: f64,
    form: JacobianForm,
    seed: u64,
) -> RandomProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f0 = normal_matrix(&mut rng, n, n) * (0.9 / (n as f64).sqrt());
    let couplings = couplings
        .iter()
        .map(|&(i, j)| Coupling {
            direction: DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal) / (n as f64).sqrt()),
            gain: coupling_gain,
            i,
            j,
        })
        .collect();
    let m = measured.len();
    let p0 = spd(&mut rng, n, 1.0, 0.5);
    let q = spd(&mut rng, n, 0.01, 0.01);
    let r = spd(&mut rng, m, 0.1, 0.1);
    let x0 = DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal));
    RandomProblem {
        process: BilinearProcess::new(f0, couplings, form),
        measured,
        setup: FilterSetup { x0, p0, q, r },
    }
}

/// A random problem shaped like the paper's estimator for a mesh of
/// `elements` elements ([`mesh_state_dim`] states): sensors at `y, x` of
/// nodes 2 and `elements` (one-based; the paper's nodes 2 and 8), and two
/// couplings `y_c · k_s`, `x_c · μ` at the middle node `c` (node 5 for 8
/// elements), so the Jacobian correction touches 4 columns and has rank 2.
/// For 8 elements the measured indices are `[4, 5, 28, 29]` and the
/// correction columns `[16, 72, 17, 73]`, as in eqs. (22) and (32).
///
/// # Panics
/// If `elements < 2`.
pub fn mesh_sized_problem(elements: usize, form: JacobianForm, seed: u64) -> RandomProblem {
    assert!(elements >= 2, "a mesh needs at least 2 elements");
    let n = mesh_state_dim(elements);
    let last = 4 * (elements - 1);
    let c = 4 * (elements / 2);
    random_problem(
        n,
        vec![4, 5, last, last + 1],
        &[(c, n - 2), (c + 1, n - 1)],
        0.3,
        form,
        seed,
    )
}

/// Simulates `steps` steps of the problem's own model with Gaussian noise
/// (`q_k ~ N(0, Q)`, `r_k ~ N(0, R)`) from a truth drawn as `x̂₀` plus
/// `N(0, P₀)`. Returns the truths `x_1 … x_steps` and the measurements
/// `z_1 … z_steps`.
///
/// # Panics
/// If `P0`, `Q` or `R` is not positive definite (the sample problems'
/// are).
pub fn simulate(problem: &RandomProblem, steps: usize, seed: u64) -> (Vec<DVector<f64>>, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = problem.setup.x0.len();
    let m = problem.measured.len();
    let chol = |a: &DMatrix<f64>| {
        nalgebra::Cholesky::new(a.clone())
            .expect("sample covariances are SPD")
            .l()
    };
    let (lp, lq, lr) = (chol(&problem.setup.p0), chol(&problem.setup.q), chol(&problem.setup.r));
    let mut draw = |l: &DMatrix<f64>, k: usize| l * DVector::from_fn(k, |_, _| rng.sample::<f64, _>(StandardNormal));
    let mut x = &problem.setup.x0 + draw(&lp, n);
    let mut truths = Vec::with_capacity(steps);
    let mut zs = Vec::with_capacity(steps);
    for _ in 0..steps {
        x = problem.process.eval(&x) + draw(&lq, n);
        let noise = draw(&lr, m);
        zs.push(
            problem
                .measured
                .iter()
                .enumerate()
                .map(|(a, &i)| x[i] + noise[a])
                .collect(),
        );
        truths.push(x.clone());
    }
    (truths, zs)
}

/// The paper's rotor (`rotor_model::presets::paper()`) with each of its 8
/// elements cut into `refine` equal pieces: `8 · refine` elements, bearings
/// at the end nodes, unbalance and contact at the middle node `4 refine + 1`
/// (one-based): `rotor_model::presets::paper_refined`.
///
/// # Panics
/// If `refine == 0`.
pub fn refined_paper_config(refine: usize) -> RotorConfig {
    assert!(refine >= 1, "refine must be at least 1");
    presets::paper_refined(refine)
}

/// How an [`ImplicitRotorProcess`] declares its Jacobian; both give the
/// same matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImplicitForm {
    /// [`JacobianStructure::SparseImplicit`]: the sparse step itself.
    Sparse,
    /// [`JacobianStructure::BasePlusColumns`] with the dense `Φ` of the same
    /// scheme as base (formed once, by a dense LU).
    DenseBase,
}

/// The linear FE rotor stepped by the trapezoidal rule on sparse factors
/// ([`ImplicitStep`]), augmented by two parameters `k_s, μ` (random walks),
/// with two contact-shaped bilinear terms at the contact node `c`:
///
/// ```text
/// f(ζ) = blockdiag(Φ, I₂) ζ + g_y a y_c k_s + g_x a x_c μ,
/// g_y = L⁻¹ h e_(ẏ_c),   g_x = L⁻¹ h e_(ẋ_c)    (a force on node c, through the scheme)
/// ```
///
/// Its Jacobian is `blockdiag(Φ, I₂)` plus 4 columns (`y_c, k_s, x_c, μ`,
/// rank 2), the shape of eq. (20). The state is propagated on the sparse
/// factors whatever the declared [`ImplicitForm`].
#[derive(Debug, Clone)]
pub struct ImplicitRotorProcess {
    step: Arc<ImplicitStep>,
    couplings: Vec<Coupling>,
    form: ImplicitForm,
}

impl ImplicitRotorProcess {
    /// The sparse step.
    pub fn step(&self) -> &Arc<ImplicitStep> {
        &self.step
    }

    /// The same model, declaring its Jacobian as `form`.
    pub fn with_form(&self, form: ImplicitForm) -> Self {
        Self { form, ..self.clone() }
    }

    /// The couplings.
    pub fn couplings(&self) -> &[Coupling] {
        &self.couplings
    }

    /// `f(x)`.
    pub fn eval(&self, x: &DVector<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(x.len());
        self.eval_into(x, &mut out);
        out
    }

    fn eval_into(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        let n = x.len();
        let mut scratch = self.step.solve_scratch(1);
        self.step.apply(
            faer::MatMut::from_column_major_slice_mut(out.as_mut_slice(), n, 1),
            faer::MatRef::from_column_major_slice(x.as_slice(), n, 1),
            &mut scratch,
        );
        for c in &self.couplings {
            out.axpy(c.gain * x[c.i] * x[c.j], &c.direction, 1.0);
        }
    }
}

impl ProcessModel for ImplicitRotorProcess {
    fn state_dim(&self) -> usize {
        self.step.dim()
    }

    fn jacobian_structure(&self) -> JacobianStructure {
        let columns = self.couplings.iter().flat_map(|c| [c.i, c.j]).collect();
        match self.form {
            ImplicitForm::Sparse => JacobianStructure::SparseImplicit {
                step: Arc::clone(&self.step),
                columns,
            },
            ImplicitForm::DenseBase => JacobianStructure::BasePlusColumns {
                base: self.step.dense_transition().clone(),
                columns,
            },
        }
    }

    fn propagate(&mut self, _step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        self.eval_into(x, x_next);
    }

    fn jacobian(&mut self, _step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        for (k, c) in self.couplings.iter().enumerate() {
            values.column_mut(2 * k).axpy(c.gain * x[c.j], &c.direction, 0.0);
            values.column_mut(2 * k + 1).axpy(c.gain * x[c.i], &c.direction, 0.0);
        }
    }
}

/// A filter problem on the real rotor: [`ImplicitRotorProcess`] for
/// [`refined_paper_config`]`(refine)`, sampled at `h = 1 ms`.
#[derive(Debug, Clone)]
pub struct ImplicitRotorProblem {
    /// The process model.
    pub process: ImplicitRotorProcess,
    /// Zero-based measured state indices: `y, x` of the original nodes 2
    /// and 8 (one-based nodes `1 + refine` and `1 + 7 refine`).
    pub measured: Vec<usize>,
    /// Initial estimate and noise covariances (diagonal; the `stabilised`
    /// configuration's standard deviations).
    pub setup: FilterSetup,
}

/// Contact-shaped coupling gain `a` of [`ImplicitRotorProcess`] in N/m (a
/// contact stiffness of the order of the paper's, scaled by `k_s`).
pub const IMPLICIT_COUPLING_GAIN: f64 = 1e7;

/// The [`ImplicitRotorProblem`] for `8 · refine` elements with LU kind
/// `lu_kind`; `seed` draws `x̂₀` (ChaCha8).
///
/// Setup: `x̂₀` displacements `N(0, (1e-4 m)²)`, velocities
/// `N(0, (1e-2 m/s)²)`, `k_s = 1`, `μ = 0.2`; `P₀ = diag(1e-8, 1e-6, 1,
/// 0.25)` and `Q = diag((1e-6)², (3e-3)², (1e-3)², (1e-3)²)` over
/// (displacements, velocities, k_s, μ); `R = (1e-6 m)² I₄`.
///
/// # Errors
/// From the rotor model or the sparse factorisation.
pub fn implicit_rotor_problem(
    refine: usize,
    form: ImplicitForm,
    lu_kind: LuKind,
    seed: u64,
) -> Result<ImplicitRotorProblem, EkfError> {
    let rotor = Rotor::new(refined_paper_config(refine))?;
    let h = 1e-3;
    let nd = rotor.n_dof();
    let step = ImplicitStep::from_second_order(rotor.mass(), rotor.stiffness(), rotor.damping(), h, 2, lu_kind)?;
    let n = step.dim();
    let mid = 4 * refine + 1;
    let (yc, xc) = (rotor.state_index_y(mid), rotor.state_index_x(mid));
    let mut scratch = step.solve_scratch(1);
    let mut direction = |dof: usize| {
        let mut g = DVector::zeros(n);
        g[nd + dof] = h;
        step.solve_in_place(
            faer::MatMut::from_column_major_slice_mut(g.as_mut_slice(), n, 1),
            &mut scratch,
        );
        g
    };
    let couplings = vec![
        Coupling {
            direction: direction(yc),
            gain: IMPLICIT_COUPLING_GAIN,
            i: yc,
            j: n - 2,
        },
        Coupling {
            direction: direction(xc),
            gain: IMPLICIT_COUPLING_GAIN,
            i: xc,
            j: n - 1,
        },
    ];
    let measured = vec![
        rotor.state_index_y(1 + refine),
        rotor.state_index_x(1 + refine),
        rotor.state_index_y(1 + 7 * refine),
        rotor.state_index_x(1 + 7 * refine),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x0 = DVector::zeros(n);
    let mut p0 = DVector::zeros(n);
    let mut q = DVector::zeros(n);
    for i in 0..nd {
        x0[i] = 1e-4 * rng.sample::<f64, _>(StandardNormal);
        x0[nd + i] = 1e-2 * rng.sample::<f64, _>(StandardNormal);
        p0[i] = 1e-8;
        p0[nd + i] = 1e-6;
        q[i] = 1e-12;
        q[nd + i] = 9e-6;
    }
    x0[n - 2] = 1.0;
    x0[n - 1] = 0.2;
    p0[n - 2] = 1.0;
    p0[n - 1] = 0.25;
    q[n - 2] = 1e-6;
    q[n - 1] = 1e-6;
    Ok(ImplicitRotorProblem {
        process: ImplicitRotorProcess {
            step: Arc::new(step),
            couplings,
            form,
        },
        measured,
        setup: FilterSetup {
            x0,
            p0: DMatrix::from_diagonal(&p0),
            q: DMatrix::from_diagonal(&q),
            r: DMatrix::from_diagonal_element(4, 4, 1e-12),
        },
    })
}

/// Simulates `steps` steps of the problem's own model with Gaussian noise
/// (diagonal `Q`, `R`) from `x̂₀` plus `N(0, P₀)`. Returns the truths and
/// the measurements, as [`simulate`].
pub fn simulate_implicit(
    problem: &ImplicitRotorProblem,
    steps: usize,
    seed: u64,
) -> (Vec<DVector<f64>>, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = problem.setup.x0.len();
    let mut draw = |cov: &DMatrix<f64>, i: usize| cov[(i, i)].sqrt() * rng.sample::<f64, _>(StandardNormal);
    let mut x = DVector::from_fn(n, |i, _| problem.setup.x0[i] + draw(&problem.setup.p0, i));
    let mut truths = Vec::with_capacity(steps);
    let mut zs = Vec::with_capacity(steps);
    for _ in 0..steps {
        x = problem.process.eval(&x);
        for i in 0..n {
            x[i] += draw(&problem.setup.q, i);
        }
        zs.push(
            problem
                .measured
                .iter()
                .enumerate()
                .map(|(a, &i)| x[i] + draw(&problem.setup.r, a))
                .collect(),
        );
        truths.push(x.clone());
    }
    (truths, zs)
}

/// The same filter problem in the modal coordinates of
/// `rotor_model::block_diagonalize` (`A = T Λ_A T⁻¹`, `A = E⁻¹ Ã` the
/// rotor's state matrix): `ζ = [T⁻¹ η; k_s; μ]`, transition
/// `Λ = blockdiag(Λ_b, I₂)` with `Λ_b = (I - h/2 Λ_A,b)⁻¹ (I + h/2 Λ_A,b)`
/// on each block (the trapezoidal step of the same `A`, block by block),
/// the two contact-shaped couplings as `F = Λ + L Rᵀ` of rank 4, `H` the
/// measured rows of `T` (dense), `P₀`, `Q` transformed. The problem of
/// [`crate::ModalBackend`]'s `ekf_step/modal/<elements>` bench and of the
/// modal mesh tests.
#[derive(Debug, Clone)]
pub struct ModalRotorProblem {
    lambda: std::sync::Arc<BlockDiagonalMatrix>,
    /// `T` rows of the coupling states `y_c, x_c` (length `n`, zero on the
    /// parameters).
    rows: Vec<DVector<f64>>,
    /// `T⁻¹ g` of each coupling, zero on the parameters.
    dirs: Vec<DVector<f64>>,
    gains: Vec<f64>,
    params: Vec<usize>,
}

impl ModalRotorProblem {
    /// The model, the measurement and the setup of `problem` (made by
    /// [`implicit_rotor_problem`] with this `refine`) in the modal
    /// coordinates that `settings` give.
    ///
    /// # Errors
    /// From the rotor model, or the block diagonalisation's error if it
    /// fails its bounds.
    pub fn new(
        problem: &ImplicitRotorProblem,
        refine: usize,
        settings: &rotor_model::BlockDiagSettings,
    ) -> Result<(Self, LinearMeasurement, FilterSetup), EkfError> {
        let rotor = Rotor::new(refined_paper_config(refine))?;
        let bd = rotor_model::block_diagonalize_with(rotor.state_matrix(), settings)?;
        let h = problem.process.step().step_size();
        let nd2 = rotor.n_states();
        let n = nd2 + 2;
        let blocks: Vec<DMatrix<f64>> = bd
            .blocks
            .iter()
            .map(|r| {
                let a = bd.lambda.view((r.start, r.start), (r.len(), r.len()));
                let id = DMatrix::<f64>::identity(r.len(), r.len());
                (&id - a * (0.5 * h))
                    .lu()
                    .solve(&(&id + a * (0.5 * h)))
                    .expect("I - h/2 Λ_b regular")
            })
            .collect();
        let lambda = BlockDiagonalMatrix::new(blocks)?.with_identity(2);
        let mut t_inv = DMatrix::<f64>::identity(n, n);
        t_inv.view_mut((0, 0), (nd2, nd2)).copy_from(&bd.t_inv);
        let mut t = DMatrix::<f64>::identity(n, n);
        t.view_mut((0, 0), (nd2, nd2)).copy_from(&bd.t);
        let cs = problem.process.couplings();
        let this = Self {
            lambda: std::sync::Arc::new(lambda),
            rows: cs.iter().map(|c| t.row(c.i).transpose()).collect(),
            dirs: cs.iter().map(|c| &t_inv * &c.direction).collect(),
            gains: cs.iter().map(|c| c.gain).collect(),
            params: cs.iter().map(|c| c.j).collect(),
        };
        let mut hm = DMatrix::zeros(problem.measured.len(), n);
        for (k, &i) in problem.measured.iter().enumerate() {
            hm.row_mut(k).copy_from(&t.row(i));
        }
        let s = &problem.setup;
        let setup = FilterSetup {
            x0: &t_inv * &s.x0,
            p0: &t_inv * &s.p0 * t_inv.transpose(),
            q: &t_inv * &s.q * t_inv.transpose(),
            r: s.r.clone(),
        };
        Ok((this, LinearMeasurement::new(hm), setup))
    }
}

impl ProcessModel for ModalRotorProblem {
    fn state_dim(&self) -> usize {
        self.lambda.dim()
    }

    fn jacobian_structure(&self) -> JacobianStructure {
        JacobianStructure::BlockLowRank {
            base: std::sync::Arc::clone(&self.lambda),
            rank: 2 * self.dirs.len(),
        }
    }

    /// `ζ⁺ = Λ ζ + Σ_c a_c (T ζ)_(i_c) ζ_(j_c) T⁻¹ g_c`.
    fn propagate(&mut self, _step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        self.lambda.mul_vec(x, x_next);
        for (((row, dir), &a), &j) in self.rows.iter().zip(&self.dirs).zip(&self.gains).zip(&self.params) {
            x_next.axpy(a * row.dot(x) * x[j], dir, 1.0);
        }
    }

    /// `[L | R]`: per coupling `L = T⁻¹ g` twice, `R = a ζ_j (T row i)ᵀ`
    /// and `a (T ζ)_i e_j`.
    fn jacobian(&mut self, _step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        let r = 2 * self.dirs.len();
        values.fill(0.0);
        for (c, (((row, dir), &a), &j)) in self
            .rows
            .iter()
            .zip(&self.dirs)
            .zip(&self.gains)
            .zip(&self.params)
            .enumerate()
        {
            values.column_mut(2 * c).copy_from(dir);
            values.column_mut(2 * c + 1).copy_from(dir);
            values.column_mut(r + 2 * c).axpy(a * x[j], row, 0.0);
            values[(j, r + 2 * c + 1)] = a * row.dot(x);
        }
    }
}
