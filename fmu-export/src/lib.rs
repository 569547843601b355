#![doc = include_str!("../README.md")]
// `unsafe` is allowed only in `capi`, the C boundary of the FMU.
#![deny(unsafe_code)]

pub mod capi;
pub mod fmi2;
mod instance;
mod pack;
mod rotor;
mod simulator;
mod state_bytes;
mod variables;

pub use instance::{COMMUNICATION_POINT_TOLERANCE, MAX_INTERNAL_STEPS_PER_DO_STEP, STOP_TIME_TOLERANCE};
pub use pack::{
    CACHE_GRACE, CACHE_KEEP, CachedFmu, PACKER_VERSION, PackError, cached_fmu, documentation_files, pack_key, write_fmu,
};
pub use rotor::rotor_settings;
pub use simulator::{ParamError, Values};
pub use state_bytes::{DecodeError, FORMAT_VERSION};
pub use variables::{Kind, MODEL_IDENTIFIER, Spec, Var, guid, model_description};
