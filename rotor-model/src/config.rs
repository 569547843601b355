//! Settings of a rotor: one struct per component, SI units throughout.
//!
//! Every struct loads from TOML with serde. Missing keys take the documented
//! defaults (those of [`crate::presets::paper`]); unknown keys are an error,
//! so that a typo cannot pass silently. [`RotorConfig::validate`] checks every
//! value before anything is assembled, and [`crate::Rotor::new`] calls it.
//!
//! Node numbers are **1-based**, as in the paper (node 5 is the contact node of
//! the paper's eight-element rotor, nodes 2 and 8 carry the sensors).

use serde::{Deserialize, Serialize};

use crate::ModelError;

/// One Euler–Bernoulli beam element (eqs. A4–A5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamElement {
    /// Element length l_i in m, > 0 (Table 1: 437.5 mm).
    pub length: f64,
    /// Cross-section area Σ_i in m², > 0 (Table 1).
    pub area: f64,
    /// Second moment of area J_i in m⁴, > 0 (Table 1).
    pub second_moment: f64,
    /// Density ρ in kg/m³, > 0 (Table 1: 7850).
    pub density: f64,
    /// Young's modulus E in Pa, > 0 (Table 1 as printed: 1.9e9; adopted: 1.9e11,
    /// see `docs/reading.md`).
    pub youngs_modulus: f64,
}

/// A linear, isotropic bearing: a spring and a damper on y and x of one node
/// (eqs. A8–A11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bearing {
    /// Node number, 1-based, in 1..=n_nodes.
    pub node: usize,
    /// Spring coefficient k_b in N/m, ≥ 0 (Table 1: 10 × 10⁸ = 1e9).
    pub stiffness: f64,
    /// Damper coefficient d_b in N s/m, ≥ 0 (Table 1: 1000).
    pub damping: f64,
}

/// A rigid disk lumped at a node: a point mass on y and x, and optionally a
/// diametral moment of inertia on both rotations. (No gyroscopic coupling,
/// as in the paper.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disk {
    /// Node number, 1-based.
    pub node: usize,
    /// Mass in kg, ≥ 0.
    pub mass: f64,
    /// Diametral moment of inertia in kg m², ≥ 0 (default: 0).
    #[serde(default)]
    pub diametral_inertia: f64,
}

/// Rayleigh damping of the shaft, D0 = α K0 + β M0 (eq. A2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rayleigh {
    /// Stiffness-proportional factor α in s, ≥ 0 (Table 1: 0.002).
    pub alpha: f64,
    /// Mass-proportional factor β in 1/s, ≥ 0 (Table 1: 0.002).
    pub beta: f64,
}

impl Default for Rayleigh {
    fn default() -> Self {
        Self {
            alpha: 0.002,
            beta: 0.002,
        }
    }
}

/// An unbalance mass at a node (eq. 3):
/// F_u = m_u Ω² γ [sin(φ + phase), cos(φ + phase)] in (y, x) order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Unbalance {
    /// Node number, 1-based (paper: 5).
    pub node: usize,
    /// Unbalance mass m_u in kg, ≥ 0 (Table 1: 20).
    pub mass: f64,
    /// Distance γ of the unbalance mass from the axis in m, ≥ 0 (Table 1: 35 mm).
    pub eccentricity: f64,
    /// Angular position at φ = 0 in rad (default: 0, the paper's).
    #[serde(default)]
    pub phase: f64,
}

/// How gravity is distributed over the nodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "distribution", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Gravity {
    /// Eq. (4): the weight G = m g is shared equally by the y coordinates of
    /// all nodes (the paper uses m = 863 kg, which is not the mass of the
    /// Table 1 geometry; see `docs/reading.md`).
    Lumped {
        /// Shaft mass m in kg, ≥ 0 (Table 1: 863).
        mass: f64,
        /// Gravitational acceleration in m/s², ≥ 0 (default 9.81).
        g: f64,
    },
    /// The consistent load vector of each element's own weight ρ Σ l g,
    /// through the cubic Hermite shape functions (and the disks' weights).
    Consistent {
        /// Gravitational acceleration in m/s², ≥ 0.
        g: f64,
    },
}

/// The shaft speed Ω(t) and angle φ(t) = ∫Ω dt, with t measured from the
/// start of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SpeedProfile {
    /// The first-order run-up of eq. (43), τ Ω̇ + Ω = Ω_f, Ω(0) = 0:
    /// Ω = Ω_f (1 − e^(−t/τ)), φ = Ω_f (t − τ (1 − e^(−t/τ))), exactly.
    RunUp {
        /// Final speed Ω_f in rad/s, ≥ 0 (eq. 43: 35 × 2π).
        omega_final: f64,
        /// Time constant τ in s, > 0 (eq. 43: 0.5).
        tau: f64,
    },
    /// Constant speed Ω, φ = Ω t.
    Constant {
        /// Speed in rad/s, finite.
        omega: f64,
    },
    /// A user table, linear in between and constant outside; φ is the exact
    /// integral of the piecewise-linear Ω.
    Table {
        /// Times in s, strictly increasing, at least two.
        time: Vec<f64>,
        /// Speeds in rad/s, one per time.
        omega: Vec<f64>,
    },
}

impl Default for SpeedProfile {
    fn default() -> Self {
        Self::RunUp {
            omega_final: 35.0 * 2.0 * std::f64::consts::PI,
            tau: 0.5,
        }
    }
}

/// An external force (y, x) at one node, an input of the simulation
/// (for example a magnetic-bearing controller). Its value is set at run
/// time and held over each step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalForce {
    /// Node number, 1-based (FMU default: 5).
    pub node: usize,
}

/// Which slip velocity sets the friction direction Γ = sgn(v).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SlipVelocity {
    /// v = (x ẏ − y ẋ)/d + Ω r_r: the velocity of the rotor surface at the
    /// contact point along the tangent of eq. (7) (`docs/reading.md`).
    #[default]
    Geometric,
    /// The paper's literal eq. (8): v = −(y ẋ + x ẏ)/d + Ω r_r.
    Literal,
}

/// A stator contact plane at one node (eqs. 5–7, 9–10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactPlane {
    /// Node number, 1-based (paper: 5).
    pub node: usize,
    /// Radial clearance r0 = r_s − r_r in m, > 0 (Table 1: 1.55 mm).
    pub clearance: f64,
    /// Stiffness prefactor k_s, ≥ 0; the penalty stiffness is k_s · 10⁹ N/m
    /// (Section 4: 1).
    pub stiffness_factor: f64,
    /// Dry-friction coefficient μ, ≥ 0 (Section 4: 0.2 forward, 0.5 backward).
    pub friction: f64,
    /// Rotor radius at the contact r_r in m, > 0 (not in Table 1; 225 mm from
    /// the area of elements 4–5, `docs/reading.md`).
    pub rotor_radius: f64,
    /// Slip-velocity form (default: geometric).
    #[serde(default)]
    pub slip_velocity: SlipVelocity,
}

/// The whole rotor. Missing keys in a TOML file take the values of
/// [`crate::presets::paper`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RotorConfig {
    /// Beam elements from left to right; element i joins nodes i and i+1.
    pub elements: Vec<BeamElement>,
    /// Bearings (default: nodes 1 and 9, Table 1).
    pub bearings: Vec<Bearing>,
    /// Rigid disks (default: none).
    pub disks: Vec<Disk>,
    /// Shaft damping (Table 1).
    pub rayleigh: Rayleigh,
    /// Unbalances (default: node 5, Table 1).
    pub unbalance: Vec<Unbalance>,
    /// Gravity (default: eq. 4 with m = 863 kg, g = 9.81 m/s²). `None` for
    /// no gravity.
    pub gravity: Option<Gravity>,
    /// Speed profile (default: eq. 43).
    pub speed: SpeedProfile,
    /// External force input (default: none).
    pub external_force: Option<ExternalForce>,
    /// Stator contact planes (default: node 5, μ = 0.2, k_s = 1).
    pub contacts: Vec<ContactPlane>,
}

impl Default for RotorConfig {
    fn default() -> Self {
        crate::presets::paper()
    }
}

impl RotorConfig {
    /// Number of nodes, n_elements + 1.
    pub fn n_nodes(&self) -> usize {
        self.elements.len() + 1
    }

    /// Parses a TOML text and validates it. Missing keys take the defaults.
    pub fn from_toml_str(text: &str) -> Result<Self, ModelError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ModelError::Toml(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The settings as TOML text.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("RotorConfig always serialises")
    }

    /// Checks every value; the error names the field, the value and what is
    /// allowed.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.elements.is_empty() {
            return Err(ModelError::bad("elements", "[]", "at least one beam element"));
        }
        for (i, e) in self.elements.iter().enumerate() {
            let f = |n: &str| format!("elements[{i}].{n}");
            positive(&f("length"), e.length)?;
            positive(&f("area"), e.area)?;
            positive(&f("second_moment"), e.second_moment)?;
            positive(&f("density"), e.density)?;
            positive(&f("youngs_modulus"), e.youngs_modulus)?;
        }
        let n = self.n_nodes();
        for (i, b) in self.bearings.iter().enumerate() {
            let f = |k: &str| format!("bearings[{i}].{k}");
            node(&f("node"), b.node, n)?;
            non_negative(&f("stiffness"), b.stiffness)?;
            non_negative(&f("damping"), b.damping)?;
        }
        for (i, d) in self.disks.iter().enumerate() {
            let f = |k: &str| format!("disks[{i}].{k}");
            node(&f("node"), d.node, n)?;
            non_negative(&f("mass"), d.mass)?;
            non_negative(&f("diametral_inertia"), d.diametral_inertia)?;
        }
        non_negative("rayleigh.alpha", self.rayleigh.alpha)?;
        non_negative("rayleigh.beta", self.rayleigh.beta)?;
        for (i, u) in self.unbalance.iter().enumerate() {
            let f = |k: &str| format!("unbalance[{i}].{k}");
            node(&f("node"), u.node, n)?;
            non_negative(&f("mass"), u.mass)?;
            non_negative(&f("eccentricity"), u.eccentricity)?;
            finite(&f("phase"), u.phase)?;
        }
        match &self.gravity {
            None => {}
            Some(Gravity::Lumped { mass, g }) => {
                non_negative("gravity.mass", *mass)?;
                non_negative("gravity.g", *g)?;
            }
            Some(Gravity::Consistent { g }) => non_negative("gravity.g", *g)?,
        }
        match &self.speed {
            SpeedProfile::RunUp { omega_final, tau } => {
                non_negative("speed.omega_final", *omega_final)?;
                positive("speed.tau", *tau)?;
            }
            SpeedProfile::Constant { omega } => finite("speed.omega", *omega)?,
            SpeedProfile::Table { time, omega } => {
                if time.len() < 2 {
                    return Err(ModelError::bad(
                        "speed.time",
                        format!("{} entries", time.len()),
                        "at least two times",
                    ));
                }
                if omega.len() != time.len() {
                    return Err(ModelError::bad(
                        "speed.omega",
                        format!("{} entries", omega.len()),
                        format!("one speed per time ({} entries)", time.len()),
                    ));
                }
                for (i, (&t, &w)) in time.iter().zip(omega).enumerate() {
                    finite(&format!("speed.time[{i}]"), t)?;
                    finite(&format!("speed.omega[{i}]"), w)?;
                }
                for i in 1..time.len() {
                    if time[i] <= time[i - 1] {
                        return Err(ModelError::bad(
                            format!("speed.time[{i}]"),
                            time[i],
                            format!("strictly greater than speed.time[{}] = {}", i - 1, time[i - 1]),
                        ));
                    }
                }
            }
        }
        if let Some(ext) = &self.external_force {
            node("external_force.node", ext.node, n)?;
        }
        for (i, c) in self.contacts.iter().enumerate() {
            let f = |k: &str| format!("contacts[{i}].{k}");
            node(&f("node"), c.node, n)?;
            positive(&f("clearance"), c.clearance)?;
            non_negative(&f("stiffness_factor"), c.stiffness_factor)?;
            non_negative(&f("friction"), c.friction)?;
            positive(&f("rotor_radius"), c.rotor_radius)?;
        }
        Ok(())
    }
}

pub(crate) fn finite(field: &str, v: f64) -> Result<(), ModelError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ModelError::bad(field, v, "a finite number"))
    }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<(), ModelError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ModelError::bad(field, v, "a finite number > 0"))
    }
}

pub(crate) fn non_negative(field: &str, v: f64) -> Result<(), ModelError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ModelError::bad(field, v, "a finite number ≥ 0"))
    }
}

fn node(field: &str, node: usize, n_nodes: usize) -> Result<(), ModelError> {
    if (1..=n_nodes).contains(&node) {
        Ok(())
    } else {
        Err(ModelError::bad(field, node, format!("a node number in 1..={n_nodes}")))
    }
}
