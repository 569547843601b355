//! Standard sample problems: the paper's rotor in both readings of Table 1,
//! and two rotors with analytic answers. Tests, benches, the FMU and the
//! validation all build from these.

use std::f64::consts::PI;

use crate::config::*;

/// Which reading of Table 1's Young's modulus to use (`docs/reading.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Table1Reading {
    /// E = 190 × 10⁴ kg/(mm s²) = 1.9 × 10⁹ Pa, exactly as printed. The shaft
    /// then sags about 14 mm under gravity, nine times the clearance, so it
    /// lies on the stator from t = 0, contradicting Section 4.
    AsPrinted,
    /// E = 1.9 × 10¹¹ Pa (steel), the project's default: the first mode is
    /// 162.5 rad/s, the sag 0.14 mm, and the run-up of eq. (43) crosses the
    /// first critical speed at about 0.67 s, as Section 4 describes.
    #[default]
    Steel,
}

impl Table1Reading {
    /// Young's modulus in Pa.
    pub fn youngs_modulus(self) -> f64 {
        match self {
            Self::AsPrinted => 190e4 * 1e3, // kg/(mm s²) → kg/(m s²)
            Self::Steel => 1.9e11,
        }
    }
}

/// Paper's rotor element areas (m²) and second moments (m⁴): elements 4 and 5
/// are thick (set 𝓑), the others thin (set 𝓒). Table 1.
const AREA_THICK: f64 = 159_043e-6;
const AREA_THIN: f64 = 31_416e-6;
const J_THICK: f64 = 2.01e9 * 1e-12;
const J_THIN: f64 = 7.85e7 * 1e-12;

/// The paper's sensor nodes: displacements y and x of nodes 2 and 8 are
/// measured (Figure 1a, eq. 32).
pub const PAPER_SENSOR_NODES: [usize; 2] = [2, 8];

/// The paper's contact node (Section 2.2).
pub const PAPER_CONTACT_NODE: usize = 5;

/// Rotor radius at node 5 (m), from the area of elements 4 and 5:
/// √(159,043 mm² / π) = 225 mm. Not in Table 1 (`docs/reading.md`).
pub const PAPER_ROTOR_RADIUS: f64 = 0.225;

/// Table 1 exactly as printed, with E = 1.9 GPa ([`Table1Reading::AsPrinted`]).
pub fn paper_table1() -> RotorConfig {
    paper_with(Table1Reading::AsPrinted)
}

/// The project's default reading of the paper: Table 1 with E = 190 GPa
/// ([`Table1Reading::Steel`]), forward-whirl contact (μ = 0.2, k_s = 1) and
/// the run-up of eq. (43).
pub fn paper() -> RotorConfig {
    paper_with(Table1Reading::Steel)
}

/// [`paper`] with every element split into `refine` equal elements
/// (8 · `refine` elements, 8 (8 · refine + 1) states): bearings on the end
/// nodes, unbalance and contact on the middle node. The mesh sweeps of the
/// benches, `ekf::samples::refined_paper_config` and the
/// block-diagonalisation tests use it. `refine` ≥ 1 (1 gives [`paper`]).
pub fn paper_refined(refine: usize) -> RotorConfig {
    let refine = refine.max(1);
    let mut cfg = paper();
    cfg.elements = cfg
        .elements
        .iter()
        .flat_map(|e| {
            let mut f = e.clone();
            f.length /= refine as f64;
            std::iter::repeat_n(f, refine)
        })
        .collect();
    let mid = 4 * refine + 1;
    cfg.bearings[0].node = 1;
    cfg.bearings[1].node = 8 * refine + 1;
    for u in &mut cfg.unbalance {
        u.node = mid;
    }
    for c in &mut cfg.contacts {
        c.node = mid;
    }
    cfg
}

/// The paper's rotor (Table 1, Section 4) with the chosen reading of E.
///
/// - 8 elements of 437.5 mm (printed "m"; the shaft is 3.5 m long);
/// - bearings at nodes 1 and 9, k_b = 1e9 N/m, d_b = 1000 N s/m;
/// - Rayleigh α = β = 0.002;
/// - unbalance 20 kg at 35 mm on node 5;
/// - gravity by eq. (4), m = 863 kg, g = 9.81 m/s²;
/// - contact at node 5, r0 = 1.55 mm, r_r = 225 mm, k_s = 1, μ = 0.2;
/// - run-up 0.5 Ω̇ + Ω = 35 × 2π (eq. 43).
pub fn paper_with(reading: Table1Reading) -> RotorConfig {
    let e = reading.youngs_modulus();
    let elements = (1..=8)
        .map(|i| {
            let thick = i == 4 || i == 5;
            BeamElement {
                length: 0.4375,
                area: if thick { AREA_THICK } else { AREA_THIN },
                second_moment: if thick { J_THICK } else { J_THIN },
                density: 7850.0,
                youngs_modulus: e,
            }
        })
        .collect();
    RotorConfig {
        elements,
        bearings: vec![
            Bearing {
                node: 1,
                stiffness: 10e8,
                damping: 1000.0,
            },
            Bearing {
                node: 9,
                stiffness: 10e8,
                damping: 1000.0,
            },
        ],
        disks: vec![],
        rayleigh: Rayleigh {
            alpha: 0.002,
            beta: 0.002,
        },
        unbalance: vec![Unbalance {
            node: 5,
            mass: 20.0,
            eccentricity: 35e-3,
            phase: 0.0,
        }],
        gravity: Some(Gravity::Lumped { mass: 863.0, g: 9.81 }),
        speed: SpeedProfile::RunUp {
            omega_final: 35.0 * 2.0 * PI,
            tau: 0.5,
        },
        external_force: None,
        contacts: vec![ContactPlane {
            node: 5,
            clearance: 1.55e-3,
            stiffness_factor: 1.0,
            friction: 0.2,
            rotor_radius: PAPER_ROTOR_RADIUS,
            slip_velocity: SlipVelocity::Geometric,
        }],
    }
}

/// A uniform steel beam of circular section, of length `length` (m) and radius
/// `radius` (m), in `n_elements` equal elements, with no bearings, loads or
/// contact: free–free. Use with [`crate::modal::natural_frequencies_constrained`]
/// and pinned ends for the analytic (nπ/L)² √(EI/ρA).
pub fn uniform_beam(n_elements: usize, length: f64, radius: f64) -> RotorConfig {
    let area = PI * radius * radius;
    let j = PI * radius.powi(4) / 4.0;
    RotorConfig {
        elements: vec![
            BeamElement {
                length: length / n_elements as f64,
                area,
                second_moment: j,
                density: 7850.0,
                youngs_modulus: 2.1e11,
            };
            n_elements
        ],
        bearings: vec![],
        disks: vec![],
        rayleigh: Rayleigh { alpha: 0.0, beta: 0.0 },
        unbalance: vec![],
        gravity: None,
        speed: SpeedProfile::Constant { omega: 0.0 },
        external_force: None,
        contacts: vec![],
    }
}

/// A pinned–pinned uniform beam (1 m, radius 20 mm, steel), simulated with
/// end bearings of stiffness `1e6 · 48 E J / L³` (a penalty that the modal
/// tests replace by exact constraints). Analytic natural frequencies:
/// ω_n = (nπ/L)² √(EJ/ρΣ).
pub fn pinned_pinned_beam(n_elements: usize) -> RotorConfig {
    let mut cfg = uniform_beam(n_elements, 1.0, 0.02);
    let e = &cfg.elements[0];
    let k_pin = 1e6 * 48.0 * e.youngs_modulus * e.second_moment;
    cfg.bearings = vec![
        Bearing {
            node: 1,
            stiffness: k_pin,
            damping: 0.0,
        },
        Bearing {
            node: n_elements + 1,
            stiffness: k_pin,
            damping: 0.0,
        },
    ];
    cfg
}

/// Parameters of the Jeffcott preset, for analytic checks.
#[derive(Debug, Clone, Copy)]
pub struct JeffcottParams {
    /// Disk mass in kg.
    pub disk_mass: f64,
    /// Shaft length in m.
    pub length: f64,
    /// Shaft bending stiffness E J in N m².
    pub ej: f64,
    /// Stiffness of each of the two bearings in N/m.
    pub bearing_stiffness: f64,
    /// Damping of each bearing in N s/m.
    pub bearing_damping: f64,
}

impl JeffcottParams {
    /// The default: 100 kg disk on a 1 m shaft with E J = 2.1e11 · π 0.02⁴/4,
    /// bearings of 1e8 N/m and 200 N s/m.
    pub fn standard() -> Self {
        Self {
            disk_mass: 100.0,
            length: 1.0,
            ej: 2.1e11 * PI * 0.02f64.powi(4) / 4.0,
            bearing_stiffness: 1e8,
            bearing_damping: 200.0,
        }
    }

    /// Effective stiffness at the disk: the midspan shaft stiffness 48 E J/L³
    /// in series with the two bearings in parallel.
    pub fn effective_stiffness(&self) -> f64 {
        1.0 / (self.length.powi(3) / (48.0 * self.ej) + 1.0 / (2.0 * self.bearing_stiffness))
    }

    /// Undamped natural frequency √(k_eff/m) in rad/s.
    pub fn natural_frequency(&self) -> f64 {
        (self.effective_stiffness() / self.disk_mass).sqrt()
    }
}

/// A Jeffcott rotor: a disk at midspan (node 2) of a nearly massless shaft
/// of two elements on two flexible bearings (nodes 1 and 3). The shaft's
/// density is 10⁻⁶ of the disk's mass per metre so that the analytic
/// single-degree-of-freedom answers of [`JeffcottParams`] hold to about 1e-6.
/// Mass-proportional damping β = 20 1/s (c = β m on the disk) lets transients
/// decay within a fraction of a second.
pub fn jeffcott(p: JeffcottParams) -> RotorConfig {
    let radius: f64 = 0.02;
    let area = PI * radius * radius;
    let j = PI * radius.powi(4) / 4.0;
    let density = 1e-6 * p.disk_mass / (area * p.length);
    let element = BeamElement {
        length: p.length / 2.0,
        area,
        second_moment: j,
        density,
        youngs_modulus: p.ej / j,
    };
    let bearing = |node| Bearing {
        node,
        stiffness: p.bearing_stiffness,
        damping: p.bearing_damping,
    };
    RotorConfig {
        elements: vec![element.clone(), element],
        bearings: vec![bearing(1), bearing(3)],
        disks: vec![Disk {
            node: 2,
            mass: p.disk_mass,
            diametral_inertia: 0.0,
        }],
        // mass-proportional damping on the disk: c = β m, ζ ≈ β/(2ω) ≈ 0.09
        rayleigh: Rayleigh { alpha: 0.0, beta: 20.0 },
        unbalance: vec![Unbalance {
            node: 2,
            mass: 0.01,
            eccentricity: 0.1,
            phase: 0.0,
        }],
        gravity: None,
        speed: SpeedProfile::Constant { omega: 100.0 },
        external_force: None,
        contacts: vec![],
    }
}
