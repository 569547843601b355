//! What the FMI machinery needs from the model inside the FMU, and the
//! variable store that connects the two.
//!
//! [`crate::instance::Instance`] implements FMI 2.0 against the small
//! [`Simulator`] trait, so that its state machine, argument checks and
//! state bytes are tested on a cheap model, and the rotor binding
//! ([`crate::rotor::RotorSim`]) stays a thin translation.

use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::variables::{Kind, Var};

/// The value of one variable.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

impl Value {
    /// Bit-level equality (NaN equals NaN, −0 differs from +0): the test for
    /// "same parameters" when reusing a built model.
    pub fn same_bits(&self, other: &Value) -> bool {
        match (self, other) {
            (Value::Real(a), Value::Real(b)) => a.to_bits() == b.to_bits(),
            _ => self == other,
        }
    }
}

/// The current value of every variable, indexed by value reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Values(Vec<Value>);

impl Default for Values {
    fn default() -> Self {
        Self::start()
    }
}

impl Values {
    /// The start values of the table; calculated outputs start at 0 / false.
    pub fn start() -> Self {
        Values(
            Var::ALL
                .iter()
                .map(|v| match v.spec().kind {
                    Kind::Real { start, .. } => Value::Real(start.unwrap_or(0.0)),
                    Kind::Integer { start, .. } => Value::Integer(start),
                    Kind::Boolean { start } => Value::Boolean(start.unwrap_or(false)),
                })
                .collect(),
        )
    }

    /// Checks that the store matches the table (used after decoding bytes).
    pub fn conforms(&self) -> bool {
        self.0.len() == Var::ALL.len()
            && Var::ALL.iter().zip(&self.0).all(|(v, x)| {
                matches!(
                    (v.spec().kind, x),
                    (Kind::Real { .. }, Value::Real(_))
                        | (Kind::Integer { .. }, Value::Integer(_))
                        | (Kind::Boolean { .. }, Value::Boolean(_))
                )
            })
    }

    /// Makes `self` a copy of `other`, reusing its buffer (no allocation).
    pub(crate) fn assign(&mut self, other: &Values) {
        self.0.clone_from(&other.0);
    }

    /// The value of `v`.
    pub fn get(&self, v: Var) -> Value {
        self.0[v as usize]
    }

    /// A Real variable. Panics if `v` is not Real (a bug in the caller).
    pub fn real(&self, v: Var) -> f64 {
        match self.0[v as usize] {
            Value::Real(x) => x,
            other => panic!("{v:?} is not Real but {other:?}"),
        }
    }

    /// An Integer variable. Panics if `v` is not Integer.
    pub fn integer(&self, v: Var) -> i32 {
        match self.0[v as usize] {
            Value::Integer(x) => x,
            other => panic!("{v:?} is not Integer but {other:?}"),
        }
    }

    /// A Boolean variable. Panics if `v` is not Boolean.
    pub fn boolean(&self, v: Var) -> bool {
        match self.0[v as usize] {
            Value::Boolean(x) => x,
            other => panic!("{v:?} is not Boolean but {other:?}"),
        }
    }

    /// Sets `v`. Panics if the type differs from the table's.
    pub fn set(&mut self, v: Var, x: Value) {
        assert!(
            std::mem::discriminant(&self.0[v as usize]) == std::mem::discriminant(&x),
            "{v:?}: wrong type {x:?}"
        );
        self.0[v as usize] = x;
    }

    /// The values of all parameters that are not tunable, for deciding
    /// whether a built model can be reused.
    pub fn structural_key(&self) -> Vec<Value> {
        Var::ALL
            .iter()
            .filter(|v| {
                let s = v.spec();
                s.causality == crate::fmi2::model_description::Causality::Parameter
                    && s.variability != crate::fmi2::model_description::Variability::Tunable
            })
            .map(|&v| self.get(v))
            .collect()
    }
}

/// A parameter that the model refuses, named by its FMU variable name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter `{name}` = {value} is invalid: expected {allowed}")]
pub struct ParamError {
    /// The FMU variable name, for example `r0`.
    pub name: String,
    /// The rejected value, as text.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

/// The model inside an FMU instance.
pub trait Simulator: Sized + Send + 'static {
    /// Everything that evolves, as plain data.
    type Snapshot: Clone + Send + Serialize + DeserializeOwned;

    /// Builds the model from the parameters in `values`, at rest at
    /// `start_time`. Called at `fmi2ExitInitializationMode` (and earlier if
    /// outputs are read in initialisation mode).
    fn build(values: &Values, start_time: f64) -> Result<Self, ParamError>;

    /// Takes the inputs and tunable parameters from `values`; they hold
    /// until the next call.
    fn apply_inputs(&mut self, values: &Values) -> Result<(), ParamError>;

    /// Advances over the internal grid t0 + k h up to `t` (grid points at or
    /// before `t`, within a tiny tolerance).
    fn advance_to(&mut self, t: f64);

    /// The number of internal steps from the model's grid point to that of
    /// `t`: what [`Simulator::advance_to`] would take if positive, and
    /// negative if the model is past `t`. Lets the instance refuse a step
    /// before doing any work.
    fn steps_to(&self, t: f64) -> i128;

    /// Writes every output at the current grid point into `values`.
    fn write_outputs(&self, values: &mut Values);

    /// A snapshot of everything that evolves.
    fn snapshot(&self) -> Self::Snapshot;

    /// Stores a snapshot in `into`; what [`Simulator::snapshot`] returns.
    /// A model whose snapshot can be refreshed in place overrides this, so
    /// that `fmi2DoStep`, which saves the model before each step, reuses the
    /// buffers of the last one.
    fn snapshot_into(&self, into: &mut Option<Self::Snapshot>) {
        *into = Some(self.snapshot());
    }

    /// Restores a snapshot taken from a model built with the same
    /// parameters.
    fn restore(&mut self, snapshot: &Self::Snapshot) -> Result<(), String>;
}

/// The rules shared by every simulator for the FMU's own parameters, so that
/// each error names the FMU variable: finite and positive (`> 0`) or
/// non-negative (`≥ 0`).
pub fn check_parameters(values: &Values) -> Result<(), ParamError> {
    use Var::*;
    let positive = [r0, r_r, tau_runup, E, rho, internal_step];
    let non_negative = [k_s, mu, m_u, gamma, Omega_final, k_b, d_b, alpha, beta, m_gravity, g];
    for v in positive {
        let x = values.real(v);
        if !(x.is_finite() && x > 0.0) {
            return Err(bad(v, x, "a finite number > 0"));
        }
    }
    for v in non_negative {
        let x = values.real(v);
        if !(x.is_finite() && x >= 0.0) {
            return Err(bad(v, x, "a finite number >= 0"));
        }
    }
    if let Kind::Integer { min, max, .. } = ext_node.spec().kind {
        let n = values.integer(ext_node);
        if !(min..=max).contains(&n) {
            return Err(ParamError {
                name: "ext_node".into(),
                value: n.to_string(),
                allowed: format!("a node number in {min}..={max}"),
            });
        }
    }
    Ok(())
}

/// The rule for inputs: finite.
pub fn check_inputs(values: &Values) -> Result<(), ParamError> {
    for v in [Var::Omega_in, Var::F_ext_y, Var::F_ext_x] {
        let x = values.real(v);
        if !x.is_finite() {
            return Err(bad(v, x, "a finite number"));
        }
    }
    Ok(())
}

/// A [`ParamError`] for a Real variable.
pub fn bad(v: Var, x: f64, allowed: &str) -> ParamError {
    ParamError {
        name: v.spec().name.to_owned(),
        value: format!("{x}"),
        allowed: allowed.to_owned(),
    }
}
