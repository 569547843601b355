//! The paper's contact-force estimator (Section 3): an EKF on the augmented
//! rotor model with the displacement sensors, and the force estimate of
//! eq. (42).

use nalgebra::{DMatrix, DVector};
use rotor_model::Rotor;
use rotor_model::contact::contact_force;
use rotor_model::fe::{dof_x, dof_y};

use crate::constrained::{CovarianceCorrection, ParameterProjection, ProjectionStats};
use crate::model::{MeasurementModel, MeasurementStructure};
use crate::rotor_process::RotorProcess;
use crate::settings::{BoundEnforcement, Coordinates, EstimatorSettings};
use crate::{
    Backend, Ekf, EkfError, FilterSetup, LinearMeasurement, SelectionMeasurement, StateBound, StepStatus,
    StructuredFaer,
};

/// The displacement sensors of the estimator: a selection of the state in
/// physical coordinates (eq. 32), `m` dense rows of `S = blockdiag(T, I)` in
/// modal ones.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorMeasurement {
    selection: SelectionMeasurement,
    /// `H` in modal coordinates.
    modal: Option<LinearMeasurement>,
}

impl SensorMeasurement {
    /// The measured physical state indices (`y, x` of each sensor node).
    pub fn indices(&self) -> &[usize] {
        self.selection.indices()
    }

    /// The dense `H` of modal coordinates (`None` in physical ones).
    pub fn modal_matrix(&self) -> Option<&DMatrix<f64>> {
        self.modal.as_ref().map(LinearMeasurement::matrix)
    }
}

impl MeasurementModel for SensorMeasurement {
    fn state_dim(&self) -> usize {
        self.selection.state_dim()
    }
    fn measurement_dim(&self) -> usize {
        self.selection.measurement_dim()
    }
    fn structure(&self) -> MeasurementStructure {
        match &self.modal {
            None => self.selection.structure(),
            Some(h) => h.structure(),
        }
    }
    fn predict(&self, x: &DVector<f64>, z: &mut DVector<f64>) {
        match &self.modal {
            None => self.selection.predict(x, z),
            Some(h) => h.predict(x, z),
        }
    }
    fn jacobian(&self, x: &DVector<f64>, h: &mut DMatrix<f64>) {
        match &self.modal {
            None => self.selection.jacobian(x, h),
            Some(m) => m.jacobian(x, h),
        }
    }
    fn jacobian_is_constant(&self) -> bool {
        // both a selection and the rows of S are constant
        true
    }
}

/// The estimate at one contact plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEstimate {
    /// 1-based node of the plane.
    pub node: usize,
    /// Estimated radial displacement d̂ (eq. 34), m.
    pub radial: f64,
    /// Θ̂: whether d̂ >= r0 (eq. 35).
    pub in_contact: bool,
    /// Estimated stiffness factor k̂_s.
    pub k_s: f64,
    /// Estimated friction coefficient μ̂.
    pub mu: f64,
    /// Estimated contact force, y component (eq. 42), N.
    pub fy: f64,
    /// Estimated contact force, x component (eq. 42), N.
    pub fx: f64,
}

/// The contact-force estimator: [`RotorProcess`] and the sensor selection
/// in an [`Ekf`] on back end `B` (default: [`StructuredFaer`]).
///
/// With `coordinates = "modal"` the filter runs on `ζ_m = S⁻¹ ζ`
/// (`S = blockdiag(T, I)`); [`Self::filter`] then holds modal state and
/// covariance, while [`Self::state`], [`Self::covariance`] and
/// [`Self::contact_estimates`] are physical. Use [`crate::ModalBackend`]
/// with it: other back ends take its Jacobian as dense.
#[derive(Debug)]
pub struct ContactForceEstimator<B: Backend = StructuredFaer> {
    filter: Ekf<RotorProcess, SensorMeasurement, B>,
    settings: EstimatorSettings,
    channels: Vec<String>,
    /// The P-metric projection replacing the clamp (`bound_enforcement`).
    projection: Option<ParameterProjection>,
}

impl<B: Backend> ContactForceEstimator<B> {
    /// Builds the estimator for `rotor` (its contact planes are the ones
    /// estimated; its configured `k_s`, μ are *not* used) with `settings`.
    ///
    /// The augmented state is `[η; k_s,1; μ_1; …]`; `x̂₀ = [0; initial_ks;
    /// initial_mu; …]`; `P0`, `Q` are diagonal with the settings' variances;
    /// `R = σ_r² I`. Sensors measure `y` and `x` of each sensor node, in that
    /// order (eq. 32). Known inputs: unbalance and gravity; an external
    /// force configured on the rotor is unknown to the estimator and taken
    /// as zero.
    ///
    /// # Errors
    /// [`EkfError::BadSetting`] / [`EkfError::NonPositiveSigma`] for invalid
    /// settings (including sensors at nodes that do not exist),
    /// [`EkfError::Model`] if the discretisation fails.
    pub fn new(rotor: &Rotor, settings: EstimatorSettings, backend: B) -> Result<Self, EkfError> {
        let process = RotorProcess::new(rotor, &settings)?;
        let n_eta = process.n_mechanical();
        let n_dof = n_eta / 2;
        let planes = process.planes().len();
        let n = n_eta + 2 * planes;
        let mut indices = Vec::new();
        let mut channels = Vec::new();
        for &node in &settings.sensor_nodes {
            indices.extend([dof_y(node), dof_x(node)]);
            channels.extend([format!("y{node}"), format!("x{node}")]);
        }
        let m = indices.len();
        let mut q = DVector::zeros(n);
        let mut p0 = DVector::zeros(n);
        let mut x0 = DVector::zeros(n);
        for i in 0..n_dof {
            q[i] = settings.sigma_displacement.powi(2);
            q[n_dof + i] = settings.sigma_velocity.powi(2);
            p0[i] = settings.p0_displacement;
            p0[n_dof + i] = settings.p0_velocity;
        }
        for p in 0..planes {
            let i = n_eta + 2 * p;
            q[i] = settings.sigma_ks.powi(2);
            q[i + 1] = settings.sigma_mu.powi(2);
            p0[i] = settings.p0_ks;
            p0[i + 1] = settings.p0_mu;
            x0[i] = settings.initial_ks;
            x0[i + 1] = settings.initial_mu;
        }
        let (p0, q) = (DMatrix::from_diagonal(&p0), DMatrix::from_diagonal(&q));
        // In modal coordinates: x̂₀ = S⁻¹ x̂₀, P0 = S⁻¹ P0 S⁻ᵀ, Q = S⁻¹ Q S⁻ᵀ
        // (dense), H = rows of S.
        let setup = FilterSetup {
            x0: process.state_from_physical(&x0),
            p0: process.covariance_transform(&p0, false),
            q: process.covariance_transform(&q, false),
            r: DMatrix::identity(m, m) * settings.sigma_r.powi(2),
        };
        let modal = (settings.coordinates == Coordinates::Modal)
            .then(|| LinearMeasurement::new(process.sensor_matrix(&indices)));
        let measurement = SensorMeasurement {
            selection: SelectionMeasurement::new(n, indices),
            modal,
        };
        let mut filter = Ekf::new(process, measurement, setup, backend)?;
        filter.set_nis_gate(settings.nis_gate_threshold(), settings.nis_gate_max_run)?;
        let mut projection = None;
        if settings.clamp_parameters {
            let bounds: Vec<StateBound> = (0..planes)
                .flat_map(|p| {
                    let i = n_eta + 2 * p;
                    [
                        StateBound {
                            index: i,
                            lower: 0.0,
                            upper: settings.ks_max,
                        },
                        StateBound {
                            index: i + 1,
                            lower: 0.0,
                            upper: settings.mu_max,
                        },
                    ]
                })
                .collect();
            let correction = match settings.bound_enforcement {
                BoundEnforcement::Clamp => None,
                BoundEnforcement::Project => Some(CovarianceCorrection::None),
                BoundEnforcement::ProjectCovariance => Some(CovarianceCorrection::ActiveSet),
            };
            match correction {
                None => filter.set_bounds(bounds)?,
                Some(c) => {
                    let mut proj = ParameterProjection::new(n, bounds, c)?;
                    let (mut x, mut p) = (filter.state().clone(), filter.covariance().clone());
                    proj.project(&mut x, &mut p);
                    filter.set_estimate(&x, Some(&p))?;
                    projection = Some(proj);
                }
            }
        }
        Ok(Self {
            filter,
            settings,
            channels,
            projection,
        })
    }

    /// One sample: predict to `t_{k+1}` and update with the measurement
    /// `z = (y, x of each sensor node)` taken at `t_{k+1}`.
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`] if `z` has the wrong length.
    pub fn step(&mut self, z: &[f64]) -> Result<StepStatus, EkfError> {
        let status = self.filter.step(z)?;
        if let (StepStatus::Updated { .. }, Some(proj)) = (&status, self.projection.as_mut()) {
            let (mut x, mut p) = (self.filter.state().clone(), self.filter.covariance().clone());
            proj.project(&mut x, &mut p);
            self.filter.set_estimate(&x, Some(&p))?;
        }
        Ok(status)
    }

    /// Counters of the P-metric projection, if `bound_enforcement` selects
    /// it (and `clamp_parameters` is set).
    pub fn projection_stats(&self) -> Option<ProjectionStats> {
        self.projection.as_ref().map(ParameterProjection::stats)
    }

    /// Prediction only (a missing sample).
    ///
    /// # Errors
    /// As [`Ekf::predict`].
    pub fn predict(&mut self) -> Result<StepStatus, EkfError> {
        self.filter.predict()
    }

    /// Time of the current estimate, `k t_s`.
    pub fn time(&self) -> f64 {
        self.filter.process().time(self.filter.step_index())
    }

    /// Names of the measurement channels, e.g. `["y2", "x2", "y8", "x8"]`.
    pub fn channels(&self) -> &[String] {
        &self.channels
    }

    /// The settings.
    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// The underlying filter (state, covariance, innovation, NIS, stats),
    /// in the coordinates of the settings.
    pub fn filter(&self) -> &Ekf<RotorProcess, SensorMeasurement, B> {
        &self.filter
    }

    /// The estimate `ζ̂ = [η̂; k̂_s; μ̂; …]` in physical coordinates (for
    /// modal ones `S ζ̂_m`, `O(n²)`).
    pub fn state(&self) -> DVector<f64> {
        self.filter.process().state_to_physical(self.filter.state())
    }

    /// The error covariance in physical coordinates (for modal ones
    /// `S P_m Sᵀ`, `O(n³)`).
    pub fn covariance(&self) -> DMatrix<f64> {
        self.filter
            .process()
            .covariance_transform(self.filter.covariance(), true)
    }

    /// The estimate at contact plane `plane` (an index into
    /// [`RotorProcess::planes`]) from the current `ζ̂`, as in
    /// [`Self::contact_estimates`] (the same bits) without building the
    /// list: for a caller that reads it after every step. In modal
    /// coordinates the node motion is four dot products with the plane's
    /// rows of `T`, stored contiguously when the estimator is built.
    ///
    /// # Panics
    /// If `plane` is not below the number of contact planes.
    pub fn contact_estimate(&self, plane: usize) -> ContactEstimate {
        let process = self.filter.process();
        let x = self.filter.state();
        let omega = process.omega(self.time());
        let cp = &process.planes()[plane];
        let i = process.parameter_index(plane);
        let (k_s, mu) = (x[i], x[i + 1]);
        let f = contact_force(cp, process.plane_motion(x, plane), omega, k_s, mu);
        ContactEstimate {
            node: cp.node,
            radial: f.radial,
            in_contact: f.in_contact,
            k_s,
            mu,
            fy: f.fy,
            fx: f.fx,
        }
    }

    /// Estimates at every contact plane from the current `ζ̂` (eqs. 34, 35
    /// and 42): the force is eq. (7) at the estimated displacement, velocity,
    /// `k̂_s`, `μ̂` and the known Ω.
    pub fn contact_estimates(&self) -> Vec<ContactEstimate> {
        (0..self.filter.process().planes().len())
            .map(|p| self.contact_estimate(p))
            .collect()
    }
}
