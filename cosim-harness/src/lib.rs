#![doc = include_str!("../README.md")]
// `unsafe` is allowed in one module only: `fmu::python`, which loads
// libpython RTLD_GLOBAL for pythonfmu FMUs. (`forbid` cannot be lifted for
// one module, hence `deny` here and `allow` there.)
#![deny(unsafe_code)]

pub mod analysis;
pub mod builtin;
pub mod cache;
mod error;
pub mod estimator;
pub mod fmu;
mod master;
pub mod output;
mod plan;
pub mod plots;
pub mod scenario;

pub use error::HarnessError;
pub use estimator::{EkfEstimator, Estimate, Estimator, StepOutcome};
pub use fmu::python::set_python;
pub use fmu::{CallFailure, Fmu, Slave, Value};
pub use master::{EstimatorSummary, FmuInfo, MemoryFigures, Outcome, RunOptions, Session, Summary, memory_now};
pub use plan::{Plan, PlanOptions};
pub use scenario::{Algorithm, Scenario, ScenarioFile};
