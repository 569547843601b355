#![doc = include_str!("../README.md")]
// `unsafe` is allowed in one module only: `fmu::python`, which loads
// libpython RTLD_GLOBAL for pythonfmu FMUs. (`forbid` cannot be lifted for
// one module, hence `deny` here and `allow` there.)
#![deny(unsafe_code)]

mod error;
pub mod fmu;

pub use error::HarnessError;
pub use fmu::python::set_python;
pub use fmu::{CallFailure, Fmu, Slave, Value};
