//! The variable table of `RotorContact`: the single source of truth for the
//! value references, the C API and `modelDescription.xml`.
//!
//! The value reference of a variable is its discriminant in [`Var`], and its
//! 1-based index in `<ModelVariables>` is that plus one. Value references are
//! unique across all base types.

use std::sync::OnceLock;

use crate::fmi2::model_description::{
    BaseType, Causality, CoSimulation, DefaultExperiment, Initial, ModelDescription, ScalarVariable, Unit, Variability,
    VariableType,
};
use crate::fmi2::{LogCategory, SlaveState};

/// The modelIdentifier, also the name of the shared library inside the FMU.
pub const MODEL_IDENTIFIER: &str = "RotorContact";

/// Every variable of the FMU, in `<ModelVariables>` order. `Var::X as u32`
/// is the value reference.
#[allow(non_camel_case_types)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum Var {
    time,
    k_s,
    mu,
    r0,
    r_r,
    m_u,
    gamma,
    Omega_final,
    tau_runup,
    E,
    rho,
    k_b,
    d_b,
    alpha,
    beta,
    m_gravity,
    g,
    internal_step,
    ext_node,
    slip_velocity_literal,
    speed_from_input,
    initial_static_sag,
    Omega_in,
    F_ext_y,
    F_ext_x,
    y2,
    x2,
    y8,
    x8,
    y5,
    x5,
    vy5,
    vx5,
    d5,
    Fc_y,
    Fc_x,
    F_N,
    contact,
    Omega,
    phi,
    phi_whirl,
}

/// Type and start value of a variable in the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// A Real with its start value (None for calculated outputs), unit and
    /// lower bound.
    Real {
        start: Option<f64>,
        unit: Option<&'static str>,
        min: Option<f64>,
    },
    /// An Integer with its start and range.
    Integer { start: i32, min: i32, max: i32 },
    /// A Boolean with its start value (None for calculated outputs).
    Boolean { start: Option<bool> },
}

/// One row of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    pub name: &'static str,
    pub causality: Causality,
    pub variability: Variability,
    pub kind: Kind,
    pub description: &'static str,
}

const fn param(start: f64, unit: &'static str, min: f64, description: &'static str) -> (Kind, &'static str) {
    (
        Kind::Real {
            start: Some(start),
            unit: if unit.is_empty() { None } else { Some(unit) },
            min: Some(min),
        },
        description,
    )
}

const fn output(unit: &'static str, description: &'static str) -> (Kind, &'static str) {
    (
        Kind::Real {
            start: None,
            unit: Some(unit),
            min: None,
        },
        description,
    )
}

impl Var {
    /// All variables, in value-reference order.
    pub const ALL: [Var; 41] = {
        use Var::*;
        [
            time,
            k_s,
            mu,
            r0,
            r_r,
            m_u,
            gamma,
            Omega_final,
            tau_runup,
            E,
            rho,
            k_b,
            d_b,
            alpha,
            beta,
            m_gravity,
            g,
            internal_step,
            ext_node,
            slip_velocity_literal,
            speed_from_input,
            initial_static_sag,
            Omega_in,
            F_ext_y,
            F_ext_x,
            y2,
            x2,
            y8,
            x8,
            y5,
            x5,
            vy5,
            vx5,
            d5,
            Fc_y,
            Fc_x,
            F_N,
            contact,
            Omega,
            phi,
            phi_whirl,
        ]
    };

    /// The Real outputs, in table order: what `fmi2DoStep` checks for
    /// finite values at the end of every step (a test checks the list
    /// against the table).
    pub(crate) const REAL_OUTPUTS: [Var; 15] = {
        use Var::*;
        [
            y2, x2, y8, x8, y5, x5, vy5, vx5, d5, Fc_y, Fc_x, F_N, Omega, phi, phi_whirl,
        ]
    };

    /// The value reference.
    pub fn vr(self) -> u32 {
        self as u32
    }

    /// The variable with value reference `vr`, if any.
    pub fn from_vr(vr: u32) -> Option<Var> {
        Self::ALL.get(vr as usize).copied()
    }

    /// The variable named `name`, if any.
    pub fn from_name(name: &str) -> Option<Var> {
        Self::ALL.into_iter().find(|v| v.spec().name == name)
    }

    /// The row of the table. Defaults are those of
    /// `rotor_model::presets::paper()` (Table 1 with E = 190 GPa, Section 4's
    /// forward whirl); a test checks that they agree.
    pub fn spec(self) -> Spec {
        use Causality::*;
        use Var::*;
        use Variability::*;
        let (causality, variability, (kind, description)) = match self {
            time => (
                Independent,
                Continuous,
                (
                    Kind::Real {
                        start: None,
                        unit: Some("s"),
                        min: None,
                    },
                    "Simulation time",
                ),
            ),
            k_s => (
                Parameter,
                Tunable,
                param(
                    1.0,
                    "",
                    0.0,
                    "Contact stiffness factor: penalty stiffness k_s * 1e9 N/m (eq. 7, Section 4)",
                ),
            ),
            mu => (
                Parameter,
                Tunable,
                param(
                    0.2,
                    "",
                    0.0,
                    "Dry-friction coefficient (eq. 7; Section 4: 0.2 forward, 0.5 backward whirl)",
                ),
            ),
            r0 => (
                Parameter,
                Fixed,
                param(1.55e-3, "m", 0.0, "Radial clearance at node 5 (Table 1)"),
            ),
            r_r => (
                Parameter,
                Fixed,
                param(
                    0.225,
                    "m",
                    0.0,
                    "Rotor radius at the contact, for the slip velocity (eq. 8)",
                ),
            ),
            m_u => (
                Parameter,
                Fixed,
                param(20.0, "kg", 0.0, "Unbalance mass at node 5 (Table 1)"),
            ),
            gamma => (
                Parameter,
                Fixed,
                param(35e-3, "m", 0.0, "Unbalance eccentricity (Table 1)"),
            ),
            Omega_final => (
                Parameter,
                Fixed,
                param(
                    35.0 * 2.0 * std::f64::consts::PI,
                    "rad/s",
                    0.0,
                    "Final speed of the run-up tau dOmega/dt + Omega = Omega_final (eq. 43)",
                ),
            ),
            tau_runup => (
                Parameter,
                Fixed,
                param(0.5, "s", 0.0, "Time constant of the run-up (eq. 43)"),
            ),
            E => (
                Parameter,
                Fixed,
                param(
                    1.9e11,
                    "Pa",
                    0.0,
                    "Young's modulus of all elements (Table 1 read as 190 GPa)",
                ),
            ),
            rho => (
                Parameter,
                Fixed,
                param(7850.0, "kg/m3", 0.0, "Density of all elements (Table 1)"),
            ),
            k_b => (
                Parameter,
                Fixed,
                param(1e9, "N/m", 0.0, "Stiffness of both bearings, nodes 1 and 9 (Table 1)"),
            ),
            d_b => (
                Parameter,
                Fixed,
                param(1000.0, "N.s/m", 0.0, "Damping of both bearings (Table 1)"),
            ),
            alpha => (
                Parameter,
                Fixed,
                param(0.002, "s", 0.0, "Rayleigh factor of K0 (eq. A2, Table 1)"),
            ),
            beta => (
                Parameter,
                Fixed,
                param(0.002, "1/s", 0.0, "Rayleigh factor of M0 (eq. A2, Table 1)"),
            ),
            m_gravity => (
                Parameter,
                Fixed,
                param(
                    863.0,
                    "kg",
                    0.0,
                    "Shaft mass for the lumped gravity load G = m g (eq. 4, Table 1)",
                ),
            ),
            g => (
                Parameter,
                Fixed,
                param(9.81, "m/s2", 0.0, "Gravitational acceleration, along +y"),
            ),
            internal_step => (
                Parameter,
                Fixed,
                param(
                    1e-5,
                    "s",
                    0.0,
                    "Internal step of the truth integrator; steps fall at startTime + k*internal_step",
                ),
            ),
            ext_node => (
                Parameter,
                Fixed,
                (
                    Kind::Integer {
                        start: 5,
                        min: 1,
                        max: 9,
                    },
                    "Node (1-based) at which F_ext_y, F_ext_x act",
                ),
            ),
            slip_velocity_literal => (
                Parameter,
                Fixed,
                (
                    Kind::Boolean { start: Some(false) },
                    "Use the paper's literal eq. (8) for the slip velocity instead of the geometric form",
                ),
            ),
            speed_from_input => (
                Parameter,
                Fixed,
                (
                    Kind::Boolean { start: Some(false) },
                    "Take the shaft speed from the input Omega_in instead of the run-up of eq. (43)",
                ),
            ),
            initial_static_sag => (
                Parameter,
                Fixed,
                (
                    Kind::Boolean { start: Some(false) },
                    "Start from the static deflection under gravity instead of rest",
                ),
            ),
            Omega_in => (
                Input,
                Continuous,
                param(
                    0.0,
                    "rad/s",
                    f64::NEG_INFINITY,
                    "Shaft speed, used when speed_from_input = true",
                ),
            ),
            F_ext_y => (
                Input,
                Continuous,
                param(
                    0.0,
                    "N",
                    f64::NEG_INFINITY,
                    "External force on node ext_node, y (held over each step)",
                ),
            ),
            F_ext_x => (
                Input,
                Continuous,
                param(
                    0.0,
                    "N",
                    f64::NEG_INFINITY,
                    "External force on node ext_node, x (held over each step)",
                ),
            ),
            y2 => (Output, Continuous, output("m", "Displacement y of node 2 (sensor)")),
            x2 => (Output, Continuous, output("m", "Displacement x of node 2 (sensor)")),
            y8 => (Output, Continuous, output("m", "Displacement y of node 8 (sensor)")),
            x8 => (Output, Continuous, output("m", "Displacement x of node 8 (sensor)")),
            y5 => (
                Output,
                Continuous,
                output("m", "Displacement y of node 5 (contact node)"),
            ),
            x5 => (
                Output,
                Continuous,
                output("m", "Displacement x of node 5 (contact node)"),
            ),
            vy5 => (Output, Continuous, output("m/s", "Velocity y of node 5")),
            vx5 => (Output, Continuous, output("m/s", "Velocity x of node 5")),
            d5 => (Output, Continuous, output("m", "Radial displacement of node 5 (eq. 6)")),
            Fc_y => (Output, Continuous, output("N", "Contact force on the rotor, y (eq. 7)")),
            Fc_x => (Output, Continuous, output("N", "Contact force on the rotor, x (eq. 7)")),
            F_N => (
                Output,
                Continuous,
                output("N", "Normal contact force k_s 1e9 (d5 - r0) in contact"),
            ),
            contact => (
                Output,
                Discrete,
                (Kind::Boolean { start: None }, "Theta: true while d5 >= r0 (eq. 5)"),
            ),
            Omega => (Output, Continuous, output("rad/s", "Shaft speed")),
            phi => (Output, Continuous, output("rad", "Shaft angle")),
            phi_whirl => (
                Output,
                Continuous,
                output(
                    "rad",
                    "Unwrapped orbit angle atan2(y5, x5) of node 5 (phi* of Figure 3a)",
                ),
            ),
        };
        Spec {
            name: spec_name(self),
            causality,
            variability,
            kind,
            description,
        }
    }
}

fn spec_name(v: Var) -> &'static str {
    // The Rust variant names are the FMU names; Debug prints them.
    const NAMES: [&str; 41] = [
        "time",
        "k_s",
        "mu",
        "r0",
        "r_r",
        "m_u",
        "gamma",
        "Omega_final",
        "tau_runup",
        "E",
        "rho",
        "k_b",
        "d_b",
        "alpha",
        "beta",
        "m_gravity",
        "g",
        "internal_step",
        "ext_node",
        "slip_velocity_literal",
        "speed_from_input",
        "initial_static_sag",
        "Omega_in",
        "F_ext_y",
        "F_ext_x",
        "y2",
        "x2",
        "y8",
        "x8",
        "y5",
        "x5",
        "vy5",
        "vx5",
        "d5",
        "Fc_y",
        "Fc_x",
        "F_N",
        "contact",
        "Omega",
        "phi",
        "phi_whirl",
    ];
    NAMES[v as usize]
}

/// The `<ScalarVariable>` of `v`, built on each call (see [`guid`]).
pub(crate) fn to_scalar_variable(v: Var) -> ScalarVariable {
    let s = v.spec();
    let ty = match s.kind {
        Kind::Real { start, unit, min } => VariableType::Real {
            start,
            unit: unit.map(str::to_owned),
            min: min.filter(|m| m.is_finite()),
            max: None,
        },
        Kind::Integer { start, min, max } => VariableType::Integer {
            start: Some(start),
            min: Some(min),
            max: Some(max),
        },
        Kind::Boolean { start } => VariableType::Boolean { start },
    };
    let initial = match s.causality {
        Causality::Parameter => Some(Initial::Exact),
        Causality::Output => Some(Initial::Calculated),
        _ => None,
    };
    ScalarVariable {
        name: s.name.to_owned(),
        value_reference: v.vr(),
        description: s.description.to_owned(),
        causality: s.causality,
        variability: s.variability,
        initial,
        ty,
    }
}

/// What the C API checks of a variable at every `fmi2Get*` / `fmi2Set*`:
/// its row, its base type and the states in which it may be set, worked out
/// once per process from [`to_scalar_variable`] (which allocates its strings
/// on each call, and was the largest FMI cost of `fmi2GetReal`, issue 8).
/// Plain data: the table holds no heap memory (see [`guid`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Access {
    /// The row of the table.
    pub spec: Spec,
    /// The base type of the `<ScalarVariable>`.
    pub base: BaseType,
    /// Bit `s as u16` is set if `ScalarVariable::settable_in(s)` holds.
    settable: u16,
}

impl Access {
    /// `ScalarVariable::settable_in(state)` of the variable.
    pub fn settable_in(&self, state: SlaveState) -> bool {
        self.settable & (1 << state as u16) != 0
    }
}

/// The [`Access`] row of `v`.
pub(crate) fn access(v: Var) -> &'static Access {
    static TABLE: OnceLock<[Access; Var::ALL.len()]> = OnceLock::new();
    &TABLE.get_or_init(|| {
        Var::ALL.map(|v| {
            let sv = to_scalar_variable(v);
            let settable = SlaveState::ALL
                .iter()
                .filter(|&&s| sv.settable_in(s))
                .fold(0u16, |m, &s| m | (1 << s as u16));
            Access {
                spec: v.spec(),
                base: sv.ty.base_type(),
                settable,
            }
        })
    })[v as usize]
}

/// The SI units that the table uses.
fn units() -> Vec<Unit> {
    vec![
        Unit::si("1/s", 0, 0, -1, 0),
        Unit::si("N", 1, 1, -2, 0),
        Unit::si("N.s/m", 1, 0, -1, 0),
        Unit::si("N/m", 1, 0, -2, 0),
        Unit::si("Pa", 1, -1, -2, 0),
        Unit::si("kg", 1, 0, 0, 0),
        Unit::si("kg/m3", 1, -3, 0, 0),
        Unit::si("m", 0, 1, 0, 0),
        Unit::si("m/s", 0, 1, -1, 0),
        Unit::si("m/s2", 0, 1, -2, 0),
        Unit::si("rad", 0, 0, 0, 1),
        Unit::si("rad/s", 0, 0, -1, 1),
        Unit::si("s", 0, 0, 1, 0),
    ]
}

/// The model description of `RotorContact`, with its content GUID. Built
/// once per process; `pack-fmu` writes exactly this text. The C API does not
/// use it (see [`guid`]).
pub fn model_description() -> &'static ModelDescription {
    static MD: OnceLock<ModelDescription> = OnceLock::new();
    MD.get_or_init(build_model_description)
}

fn build_model_description() -> ModelDescription {
    let md = ModelDescription {
        model_name: MODEL_IDENTIFIER.to_owned(),
        guid: String::new(),
        description: "Finite-element rotor with stator rub and dry friction (Spiller & Soeffker 2021), \
                      integrated with an anchored fixed internal step"
            .to_owned(),
        author: "rotor contact-force workspace developers".to_owned(),
        version: env!("CARGO_PKG_VERSION").to_owned(),
        generation_tool: format!("fmu-export {}", env!("CARGO_PKG_VERSION")),
        co_simulation: CoSimulation {
            model_identifier: MODEL_IDENTIFIER.to_owned(),
            needs_execution_tool: false,
            can_handle_variable_communication_step_size: true,
            can_interpolate_inputs: false,
            max_output_derivative_order: 0,
            can_run_asynchronuously: false,
            can_be_instantiated_only_once_per_process: false,
            can_not_use_memory_management_functions: true,
            can_get_and_set_fmu_state: true,
            can_serialize_fmu_state: true,
            provides_directional_derivative: false,
        },
        units: units(),
        log_categories: LogCategory::ALL
            .iter()
            .map(|c| (c.name().to_owned(), c.description().to_owned()))
            .collect(),
        default_experiment: Some(DefaultExperiment {
            start_time: Some(0.0),
            stop_time: Some(5.0),
            tolerance: None,
            step_size: Some(1e-3),
        }),
        variables: Var::ALL.iter().map(|&v| to_scalar_variable(v)).collect(),
    };
    md.with_content_guid()
}

/// The GUID of `RotorContact`, a hash of its model description.
///
/// Kept in a fixed buffer rather than in a cached [`model_description`]:
/// the process-wide state that the C API uses holds no heap memory, because
/// a host that unloads the library loses whatever it holds (FMPy unloads it
/// at every `fmi2FreeInstance`; the cached description was 9.6 kB lost per
/// unload, docs/reliability.md).
pub fn guid() -> &'static str {
    static GUID: OnceLock<[u8; 38]> = OnceLock::new();
    let bytes = GUID.get_or_init(|| {
        let md = build_model_description();
        md.guid.as_bytes().try_into().expect("a GUID is {8-4-4-4-12}")
    });
    std::str::from_utf8(bytes).expect("ASCII")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_complete_and_ordered() {
        for (i, v) in Var::ALL.iter().enumerate() {
            assert_eq!(v.vr() as usize, i, "{v:?}");
            assert_eq!(format!("{v:?}"), v.spec().name, "Rust name and FMU name differ");
            assert_eq!(Var::from_name(v.spec().name), Some(*v));
        }
        assert_eq!(Var::ALL.len(), Var::phi_whirl as usize + 1);
        assert_eq!(Var::from_vr(Var::ALL.len() as u32), None);
    }

    #[test]
    fn access_rows_agree_with_the_scalar_variables() {
        let real_outputs: Vec<Var> = Var::ALL
            .into_iter()
            .filter(|v| v.spec().causality == Causality::Output && matches!(v.spec().kind, Kind::Real { .. }))
            .collect();
        assert_eq!(real_outputs, Var::REAL_OUTPUTS);
        for v in Var::ALL {
            let (a, sv) = (access(v), to_scalar_variable(v));
            assert_eq!(a.spec, v.spec(), "{v:?}");
            assert_eq!(a.base, sv.ty.base_type(), "{v:?}");
            for s in SlaveState::ALL {
                assert_eq!(a.settable_in(s), sv.settable_in(s), "{v:?} in {s:?}");
            }
        }
    }

    #[test]
    fn readme_lists_every_variable_with_its_start() {
        let readme = include_str!("../README.md");
        for v in &model_description().variables {
            let start = match &v.ty {
                VariableType::Real { start, .. } => start.map(|s| format!("{s}")),
                VariableType::Integer { start, .. } => start.map(|s| s.to_string()),
                VariableType::Boolean { start } => start.map(|s| s.to_string()),
                VariableType::String { start } => start.clone(),
            };
            let row = format!("| {} | `{}` | {} |", v.value_reference, v.name, v.causality.as_str());
            let line = readme
                .lines()
                .find(|l| l.starts_with(&row))
                .unwrap_or_else(|| panic!("README has no row `{row}`"));
            if let Some(s) = start {
                let cell = line.split(" | ").nth(6).unwrap();
                assert_eq!(cell.parse::<f64>().ok(), s.parse::<f64>().ok(), "{}: {line}", v.name);
                if s.parse::<f64>().is_err() {
                    assert_eq!(cell, s, "{}", v.name);
                }
            }
        }
    }

    #[test]
    fn description_is_valid_and_deterministic() {
        let md = model_description();
        md.validate().unwrap();
        assert_eq!(md.content_guid(), md.guid);
        assert_eq!(guid(), md.guid, "the C API's GUID is the description's");
        let xml = md.to_xml();
        assert!(!xml.contains("canHandleMultipleSetPerTimeInstant"));
        assert!(!xml.contains("<Annotations"));
        assert_eq!(md.variables[0].name, "time");
        assert_eq!(md.outputs().len(), 16);
        assert_eq!(md.outputs(), md.initial_unknowns());
    }
}
