//! Helpers shared by the integration tests.
#![allow(dead_code)]

use ekf::samples::{BilinearProcess, JacobianForm, RandomProblem};
use ekf::{
    Backend, Ekf, FilterSetup, Jacobian, LinearMeasurement, MeasurementModel, ModalBackend, Observation,
    SelectionMeasurement,
};
use nalgebra::{DMatrix, DVector};
use rotor_model::{Rotor, TruthSettings, presets};
use std::sync::OnceLock;

use ekf::scenario::{TruthRun, truth_run};

/// The bits of every entry of `v` (a matrix's or a vector's `iter()`), to
/// compare results bit for bit.
pub fn bits<'a>(v: impl IntoIterator<Item = &'a f64>) -> Vec<u64> {
    v.into_iter().map(|x| x.to_bits()).collect()
}

/// How the measurement model is declared: the same `H`, two code paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeasKind {
    Selection,
    DenseH,
}

pub const FORMS: [JacobianForm; 2] = [JacobianForm::Dense, JacobianForm::BasePlusColumns];
pub const MEAS: [MeasKind; 2] = [MeasKind::Selection, MeasKind::DenseH];

pub fn measurement(kind: MeasKind, n: usize, measured: &[usize]) -> Box<dyn MeasurementModel> {
    match kind {
        MeasKind::Selection => Box::new(SelectionMeasurement::new(n, measured.to_vec())),
        MeasKind::DenseH => Box::new(LinearMeasurement::from_selection(n, measured)),
    }
}

pub type Filter<B> = Ekf<BilinearProcess, Box<dyn MeasurementModel>, B>;

pub fn build<B: Backend + Default>(problem: &RandomProblem, form: JacobianForm, kind: MeasKind) -> Filter<B> {
    let n = problem.setup.x0.len();
    Ekf::new(
        problem.process.with_form(form),
        measurement(kind, n, &problem.measured),
        problem.setup.clone(),
        B::default(),
    )
    .expect("valid sample problem")
}

pub fn rel_vec(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

pub fn rel_mat(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// A textbook EKF written out with nalgebra's operators, independent of the
/// crate's code: `P⁻ = F P Fᵀ + Q`, `K = P⁻ Hᵀ (H P⁻ Hᵀ + R)⁻¹`,
/// `P = (I - K H) P⁻ (I - K H)ᵀ + K R Kᵀ`.
pub struct Textbook {
    pub process: BilinearProcess,
    pub h: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    pub x: DVector<f64>,
    pub p: DMatrix<f64>,
}

impl Textbook {
    pub fn new(problem: &RandomProblem) -> Self {
        let FilterSetup { x0, p0, q, r } = problem.setup.clone();
        let n = x0.len();
        Self {
            process: problem.process.clone(),
            h: LinearMeasurement::from_selection(n, &problem.measured).matrix().clone(),
            q,
            r,
            x: x0,
            p: p0,
        }
    }

    pub fn predict(&mut self) {
        let f = self.process.dense_jacobian(&self.x);
        self.x = self.process.eval(&self.x);
        self.p = &f * &self.p * f.transpose() + &self.q;
    }

    /// Returns the NIS.
    pub fn update(&mut self, z: &[f64]) -> f64 {
        let n = self.x.len();
        let z = DVector::from_column_slice(z);
        let nu = &z - &self.h * &self.x;
        let s = &self.h * &self.p * self.h.transpose() + &self.r;
        let s_inv = s.clone().try_inverse().expect("S invertible");
        let k = &self.p * self.h.transpose() * &s_inv;
        self.x = &self.x + &k * &nu;
        let a = DMatrix::identity(n, n) - &k * &self.h;
        self.p = &a * &self.p * a.transpose() + &k * &self.r * k.transpose();
        (nu.transpose() * s_inv * nu)[(0, 0)]
    }
}

/// The measurement-noise seed of [`paper_truth_to_0_8s`].
pub const PAPER_SEED: u64 = 20210503;

/// The paper's rotor (`presets::paper`), built once per test binary.
pub fn paper_rotor() -> &'static Rotor {
    static R: OnceLock<Rotor> = OnceLock::new();
    R.get_or_init(|| Rotor::new(presets::paper()).unwrap())
}

/// The paper's forward run-up to 0.8 s (137 ms into the rub) on the default
/// truth settings: sensors at nodes 2 and 8, σ = 1e-6 m, 1 ms samples,
/// noise seed [`PAPER_SEED`]. Built once per test binary.
pub fn paper_truth_to_0_8s() -> &'static TruthRun {
    static T: OnceLock<TruthRun> = OnceLock::new();
    T.get_or_init(|| {
        truth_run(
            paper_rotor(),
            TruthSettings::default(),
            &[2, 8],
            1e-6,
            1e-3,
            0.8,
            PAPER_SEED,
        )
        .unwrap()
    })
}

/// `ModalBackend` without its fused path (the trait's default
/// `prior_cross_covariance` returns `false`): `Ekf::step` on it takes the
/// separate predict and update (`modal_fused_step.rs`, `modal_fine_mesh.rs`).
#[derive(Debug, Default)]
pub struct Unfused(pub ModalBackend);

impl Backend for Unfused {
    fn name(&self) -> String {
        "modal-unfused".into()
    }
    fn prepare(&mut self, n: usize, m: usize) {
        self.0.prepare(n, m)
    }
    fn predict_covariance(&mut self, p: &DMatrix<f64>, f: Jacobian<'_>, q: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        self.0.predict_covariance(p, f, q, out)
    }
    fn cross_covariance(&mut self, p: &DMatrix<f64>, h: Observation<'_>, u: &mut DMatrix<f64>) {
        self.0.cross_covariance(p, h, u)
    }
    fn joseph_update(
        &mut self,
        p: &DMatrix<f64>,
        h: Observation<'_>,
        k: &DMatrix<f64>,
        r: &DMatrix<f64>,
        u: &DMatrix<f64>,
        s: &DMatrix<f64>,
        out: &mut DMatrix<f64>,
    ) {
        self.0.joseph_update(p, h, k, r, u, s, out)
    }
}
