//! The binding of `rotor-model`'s truth integrator to the FMU's variables.
//!
//! ```text
//! k_s, mu           → contacts[0].stiffness_factor, .friction (tunable)
//! r0, r_r           → contacts[0].clearance, .rotor_radius
//! slip_velocity_literal → contacts[0].slip_velocity = Literal
//! m_u, gamma        → unbalance[0].mass, .eccentricity
//! Omega_final, tau_runup → speed = RunUp (eq. 43)
//! speed_from_input  → Ω from the input Omega_in, held over each step
//! E, rho            → every element's youngs_modulus, density
//! k_b, d_b          → both bearings
//! alpha, beta       → rayleigh
//! m_gravity, g      → gravity = Lumped (eq. 4)
//! ext_node          → external_force.node (F_ext_y, F_ext_x)
//! internal_step     → TruthSettings.step
//! initial_static_sag → TruthSettings.initial = StaticSag (else Rest)
//! ```
//!
//! Everything else is `rotor_model::presets::paper()`.

use rotor_model::{
    ExternalForce, Gravity, InitialCondition, ModelError, Rotor, RotorConfig, SlipVelocity, SpeedProfile,
    TruthIntegrator, TruthSettings, TruthState,
};

use crate::simulator::{ParamError, Simulator, Values, check_inputs, check_parameters};
use crate::variables::Var;

/// The contact node, whose motion and force are outputs.
const CONTACT_NODE: usize = 5;
/// The sensor nodes (Section 4).
const SENSOR_NODES: [usize; 2] = [2, 8];

/// The rotor settings and the truth-integrator settings that the FMU's
/// parameters describe, for a run starting at `start_time`.
pub fn rotor_settings(values: &Values, start_time: f64) -> Result<(RotorConfig, TruthSettings), ParamError> {
    use Var::*;
    check_parameters(values)?;
    let mut cfg = rotor_model::presets::paper();
    for e in &mut cfg.elements {
        e.youngs_modulus = values.real(E);
        e.density = values.real(rho);
    }
    for b in &mut cfg.bearings {
        b.stiffness = values.real(k_b);
        b.damping = values.real(d_b);
    }
    cfg.rayleigh.alpha = values.real(alpha);
    cfg.rayleigh.beta = values.real(beta);
    let u = &mut cfg.unbalance[0];
    u.mass = values.real(m_u);
    u.eccentricity = values.real(gamma);
    cfg.gravity = Some(Gravity::Lumped {
        mass: values.real(m_gravity),
        g: values.real(g),
    });
    cfg.speed = SpeedProfile::RunUp {
        omega_final: values.real(Omega_final),
        tau: values.real(tau_runup),
    };
    cfg.external_force = Some(ExternalForce {
        node: values.integer(ext_node) as usize,
    });
    let c = &mut cfg.contacts[0];
    c.clearance = values.real(r0);
    c.rotor_radius = values.real(r_r);
    c.stiffness_factor = values.real(k_s);
    c.friction = values.real(mu);
    c.slip_velocity = if values.boolean(slip_velocity_literal) {
        SlipVelocity::Literal
    } else {
        SlipVelocity::Geometric
    };
    let settings = TruthSettings {
        step: values.real(internal_step),
        initial: if values.boolean(initial_static_sag) {
            InitialCondition::StaticSag
        } else {
            InitialCondition::Rest
        },
        start_time,
        ..TruthSettings::default()
    };
    Ok((cfg, settings))
}

/// The FMU variable that a `rotor-model` settings path comes from, for
/// errors that only the model detects.
fn fmu_name(field: &str) -> &'static str {
    const MAP: [(&str, &str); 16] = [
        ("contacts[0].clearance", "r0"),
        ("contacts[0].rotor_radius", "r_r"),
        ("contacts[0].stiffness_factor", "k_s"),
        ("contacts[0].friction", "mu"),
        ("stiffness_factor", "k_s"),
        ("friction", "mu"),
        ("unbalance[0].mass", "m_u"),
        ("unbalance[0].eccentricity", "gamma"),
        ("speed.omega_final", "Omega_final"),
        ("speed.tau", "tau_runup"),
        ("rayleigh.alpha", "alpha"),
        ("rayleigh.beta", "beta"),
        ("gravity.mass", "m_gravity"),
        ("gravity.g", "g"),
        ("external_force.node", "ext_node"),
        ("step", "internal_step"),
    ];
    if let Some((_, n)) = MAP.iter().find(|(f, _)| *f == field) {
        return n;
    }
    if field.ends_with(".youngs_modulus") {
        "E"
    } else if field.ends_with(".density") {
        "rho"
    } else if field.starts_with("bearings") && field.ends_with(".stiffness") {
        "k_b"
    } else if field.starts_with("bearings") && field.ends_with(".damping") {
        "d_b"
    } else {
        "(rotor settings)"
    }
}

fn model_error(e: ModelError) -> ParamError {
    match e {
        ModelError::BadParameter { field, value, allowed } => ParamError {
            name: fmu_name(&field).to_owned(),
            value,
            allowed: format!("{allowed} (rotor-model setting `{field}`)"),
        },
        other => ParamError {
            name: "(rotor settings)".to_owned(),
            value: String::new(),
            allowed: other.to_string(),
        },
    }
}

/// The rotor of `rotor-model` with its truth integrator, as an FMU model.
#[derive(Debug, Clone)]
pub struct RotorSim {
    truth: TruthIntegrator,
    speed_from_input: bool,
}

impl Simulator for RotorSim {
    type Snapshot = TruthState;

    fn build(values: &Values, start_time: f64) -> Result<Self, ParamError> {
        let (cfg, settings) = rotor_settings(values, start_time)?;
        let rotor = Rotor::new(cfg).map_err(model_error)?;
        let truth = TruthIntegrator::new(&rotor, settings).map_err(model_error)?;
        let mut sim = RotorSim {
            truth,
            speed_from_input: values.boolean(Var::speed_from_input),
        };
        sim.apply_inputs(values)?;
        Ok(sim)
    }

    fn apply_inputs(&mut self, values: &Values) -> Result<(), ParamError> {
        check_inputs(values)?;
        self.truth
            .set_external_force(values.real(Var::F_ext_y), values.real(Var::F_ext_x))
            .map_err(model_error)?;
        if self.speed_from_input {
            self.truth.set_speed_input(Some(values.real(Var::Omega_in)));
        }
        self.truth
            .set_contact_parameters(0, values.real(Var::k_s), values.real(Var::mu))
            .map_err(model_error)?;
        Ok(())
    }

    fn advance_to(&mut self, t: f64) {
        self.truth.advance_to(t);
    }

    fn steps_to(&self, t: f64) -> i128 {
        i128::from(self.truth.grid_index(t)) - i128::from(self.truth.steps())
    }

    fn write_outputs(&self, values: &mut Values) {
        use crate::simulator::Value::{Boolean, Real};
        use Var::*;
        let [s1, s2] = SENSOR_NODES.map(|n| self.truth.node_motion(n));
        let m = self.truth.node_motion(CONTACT_NODE);
        let f = self.truth.contact_forces()[0];
        for (v, x) in [
            (y2, s1.y),
            (x2, s1.x),
            (y8, s2.y),
            (x8, s2.x),
            (y5, m.y),
            (x5, m.x),
            (vy5, m.vy),
            (vx5, m.vx),
            (d5, f.radial),
            (Fc_y, f.fy),
            (Fc_x, f.fx),
            (F_N, f.normal),
            (Omega, self.truth.omega()),
            (phi, self.truth.phi()),
            (phi_whirl, self.truth.whirl_angle()),
        ] {
            values.set(v, Real(x));
        }
        values.set(contact, Boolean(f.in_contact));
    }

    fn snapshot(&self) -> TruthState {
        self.truth.snapshot()
    }

    fn restore(&mut self, snapshot: &TruthState) -> Result<(), String> {
        self.truth.restore(snapshot).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_paper_preset() {
        let (cfg, settings) = rotor_settings(&Values::start(), 0.0).unwrap();
        let mut paper = rotor_model::presets::paper();
        paper.external_force = Some(ExternalForce { node: 5 });
        assert_eq!(cfg, paper);
        assert_eq!(settings, TruthSettings::default());
    }

    #[test]
    fn model_errors_name_the_fmu_variable() {
        let e = model_error(ModelError::BadParameter {
            field: "contacts[0].clearance".into(),
            value: "-1".into(),
            allowed: "> 0".into(),
        });
        assert_eq!(e.name, "r0");
        assert_eq!(fmu_name("elements[3].youngs_modulus"), "E");
        assert_eq!(fmu_name("bearings[1].damping"), "d_b");
    }
}
