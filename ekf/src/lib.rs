#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod backend;
mod constrained;
mod error;
mod estimator;
mod filter;
mod linalg;
mod mhe;
mod mhe_estimator;
mod model;
mod offline;
mod rotor_process;
pub mod samples;
pub mod scenario;
mod settings;
mod validate;

pub use backend::{
    Backend, BlockDiagonalMatrix, DenseBackend, ImplicitStep, Jacobian, LuKind, ModalBackend, Observation,
    SparseBackend, StructuredBackend, UpdateTerms,
};
pub use constrained::{CovarianceCorrection, ParameterProjection, ProjectionOutcome, ProjectionStats};
pub use error::EkfError;
pub use estimator::{ContactEstimate, ContactForceEstimator, SensorMeasurement};
pub use filter::{Divergence, Ekf, FilterSetup, Stage, StateBound, Stats, StepStatus};
pub use linalg::{DenseKernels, Faer, Nalgebra, Op};
pub use mhe::{LinearWindow, WindowSolution, solve_window};
pub use mhe_estimator::{MheSettings, MheStats, MovingHorizonEstimator};
pub use model::{
    JacobianStructure, LinearMeasurement, MeasurementModel, MeasurementStructure, ProcessModel, SelectionMeasurement,
};
pub use offline::{EstimateRecord, MeasurementRecord, estimates_to_csv, parse_measurements};
pub use rotor_process::RotorProcess;
pub use settings::{BoundEnforcement, Coordinates, EstimatorSettings, InputHold, PAPER_SIGMA_ETA};
pub use validate::{PSD_FACTOR, SYMMETRY_RTOL, diagonal_covariance, isotropic_covariance};

/// Dense back end on nalgebra's products: the literal reference.
pub type DenseNalgebra = DenseBackend<Nalgebra>;
/// Dense back end on faer's products.
pub type DenseFaer = DenseBackend<Faer>;
/// Structure-exploiting back end on faer's products (half-work lower
/// triangles).
pub type StructuredFaer = StructuredBackend<Faer>;
/// Structure-exploiting back end on nalgebra's products.
pub type StructuredNalgebra = StructuredBackend<Nalgebra>;
/// Sparse faer back end: the implicit step of `E η̇ = Ã η` on sparse LU
/// factors.
pub type SparseFaer = SparseBackend;
