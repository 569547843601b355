#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod blockdiag;
mod config;
pub mod contact;
mod discretize;
mod error;
pub mod fe;
mod kernel;
mod linear;
pub mod modal;
mod modal_step;
mod model;
pub mod presets;
mod speed;
mod truth;
pub mod whirl;

pub use blockdiag::{BlockDiagSettings, BlockDiagonal, block_diagonalize, block_diagonalize_with};
pub use config::{
    BeamElement, Bearing, ContactPlane, Disk, ExternalForce, Gravity, Rayleigh, RotorConfig, SlipVelocity,
    SpeedProfile, Unbalance,
};
pub use contact::{ContactForce, NodeMotion};
pub use discretize::{Discrete, discretize_polynomial};
pub use error::ModelError;
pub use linear::LinearMethod;
pub use model::{InputLayout, Rotor, UnbalanceHermite};
pub use presets::Table1Reading;
pub use truth::{InitialCondition, MODAL_TAG, TruthIntegrator, TruthSettings, TruthState};
pub use whirl::{Rub, Whirl, WhirlSummary, WhirlWindow};
