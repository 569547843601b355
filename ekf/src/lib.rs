#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod backend;
mod error;
mod filter;
mod linalg;
mod model;
pub mod samples;
mod validate;

pub use backend::{Backend, DenseBackend, Jacobian, Observation, StructuredBackend};
pub use error::EkfError;
pub use filter::{Divergence, Ekf, FilterSetup, Stage, Stats, StepStatus};
pub use linalg::{DenseKernels, Faer, Nalgebra, Op};
pub use model::{
    JacobianStructure, LinearMeasurement, MeasurementModel, MeasurementStructure, ProcessModel, SelectionMeasurement,
};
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
