//! The reference ("truth") integrator.
//!
//! ```text
//! sub-step k → k+1, t_k = t0 + k h (anchored at the start time)
//!   F_c  = F_c(η_k, Ω(t_k))           contact, held over the step (ZOH)
//!   F_u  ≈ cubic Hermite of F_u(t) on [t_k, t_k+1] from F_u, dF_u/dt at both ends
//!   η_{k+1} = Φ η_k + Γ₀ u₀ + Γ₁ c₁ + Γ₂ c₂ + Γ₃ c₃    (exact for these inputs)
//! ```
//!
//! The linear part is exact over the step, so the only errors are the
//! Hermite interpolation of the unbalance, O(h⁴) globally (verified by
//! `tests/truth_convergence.rs`), and the held contact force, O(h) once in
//! contact. The default step is 10 µs: the contact oscillation with
//! k̄ = 10⁹ N/m has a period of about 2 ms, so 10 µs resolves it with ~200
//! steps, and the statistics of the rub (first-contact time, whirl direction
//! and rate, contact fraction, mean force) agree with a 5 µs run
//! (`docs/truth-step.md`). Holding the contact force for the paper's 1 ms is
//! unstable (`docs/reading.md`).
//!
//! Grid: [`TruthIntegrator::advance_to`] runs every sub-step whose end lies at
//! or before the target, with a tolerance of 10⁻⁶ h, so that a master's
//! communication points such as 0.1000000000000003 s give exactly the
//! trajectory of exact ones. Outputs are those of the last grid point.
//!
//! Inputs of the sub-step: the run-up's Ω, Ω̇ and φ come from
//! `speed::RunUpGrid` (one expm1 and exp per 256 sub-steps) and sin/cos of
//! the unbalance angle from the table `speed::sin_cos`, each within a few
//! ulp of the exact `SpeedProfile` functions and libm (measured in
//! `tests::grid_inputs_agree_with_the_exact_ones`); both are pure functions
//! of k and φ, so snapshots and restores continue bit for bit.
//!
//! Whirl angle: φ* = atan2(y, x) + 2π n of the monitor node, with n the turns
//! counted where the orbit crosses the negative x axis, under the rule of
//! unwrapping by the increment of atan2 in (−π, π]. The sign of y decides
//! most sub-steps without an atan2 (see [`whirl_turn`]); atan2 runs when the
//! angle is read.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use std::f64::consts::{PI, TAU};

use crate::config::{SpeedProfile, positive};
use crate::contact::{ContactForce, NodeMotion, contact_force};
use crate::fe::{dof_x, dof_y};
use crate::linear::{Linear, LinearMethod, LinearScratch};
use crate::model::hermite_from_ends;
use crate::speed::{RunUpGrid, sin_cos};
use crate::{ModelError, Rotor};

/// Initial state of a truth run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum InitialCondition {
    /// η = 0 (default): the paper's filter starts from ζ̂₀ = 0 and Ω(t0) = 0.
    #[default]
    Rest,
    /// The static deflection under gravity, K d = f_g, at rest.
    StaticSag,
    /// A given state η (2 n_dof values).
    State(Vec<f64>),
}

/// Settings of the truth integrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TruthSettings {
    /// Internal step h in s, > 0 (default: 1e-5, `docs/truth-step.md`).
    pub step: f64,
    /// Initial state (default: rest).
    pub initial: InitialCondition,
    /// Start time t0 in s (default: 0). The speed profile's time is t − t0.
    pub start_time: f64,
    /// Representation of the linear part (default: modal; see
    /// [`LinearMethod`]).
    pub linear: LinearMethod,
}

impl Default for TruthSettings {
    fn default() -> Self {
        Self {
            step: 1e-5,
            initial: InitialCondition::Rest,
            start_time: 0.0,
            linear: LinearMethod::Modal,
        }
    }
}

impl TruthSettings {
    /// Checks the values.
    pub fn validate(&self, n_states: usize) -> Result<(), ModelError> {
        positive("step", self.step)?;
        crate::config::finite("start_time", self.start_time)?;
        if let InitialCondition::State(v) = &self.initial {
            if v.len() != n_states {
                return Err(ModelError::Dimension {
                    what: "initial state",
                    expected: n_states,
                    got: v.len(),
                });
            }
            for (i, x) in v.iter().enumerate() {
                crate::config::finite(&format!("initial.state[{i}]"), *x)?;
            }
        }
        Ok(())
    }
}

/// Everything that evolves during a run: a plain-data snapshot that
/// [`TruthIntegrator::restore`] brings back bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthState {
    /// Sub-steps taken since t0.
    pub k: u64,
    /// Internal coordinates: η permuted plane by plane (Blocked,
    /// BlockedGemv), η (Full), or the modal coordinates z, η = T z, followed
    /// by one tag value [`MODAL_TAG`] (Modal). The tag lets
    /// [`TruthIntegrator::restore`] refuse a snapshot of another method
    /// while the serialised layout of this struct stays the one of earlier
    /// versions (the FMU's state bytes are postcard, positional).
    pub coords: Vec<f64>,
    /// φ at the current grid point (rad).
    pub phi: f64,
    /// Ω from the input, if the speed comes from an input.
    pub omega_input: Option<f64>,
    /// External force (y, x) in N, held.
    pub external: [f64; 2],
    /// (k_s, μ) of each contact plane.
    pub contact_params: Vec<[f64; 2]>,
    /// Unwrapped orbit angle φ* of the monitor node (rad), whirl_raw + 2π n
    /// (n whole turns; see the module docs).
    pub whirl: f64,
    /// atan2(y, x) of the monitor node at the current grid point.
    pub whirl_raw: f64,
    /// Contact sub-steps so far, per plane.
    pub contact_steps: Vec<u64>,
    /// Time of the first contact, if any (s).
    pub first_contact: Option<f64>,
}

/// The last entry of the `coords` of a [`LinearMethod::Modal`] snapshot.
pub const MODAL_TAG: f64 = -7.0e-300;

/// The truth integrator. See the module docs.
#[derive(Debug, Clone)]
pub struct TruthIntegrator {
    rotor: Rotor,
    settings: TruthSettings,
    linear: Linear,
    /// Everything that evolves except `coords` (held in `q`) and the whirl
    /// angle (held as `whirl_turns`): [`TruthIntegrator::snapshot`] fills
    /// those in.
    state: TruthState,
    q: DVector<f64>,
    scratch: LinearScratch,
    /// Physical indices of the probed coordinates (the displacements the
    /// step computes with the new state), each once.
    probe_coords: Vec<usize>,
    /// Per contact plane, where the sub-step reads and writes.
    planes: Vec<PlaneSlots>,
    /// The slots of the monitor node's [y, x] in `probe_coords` /
    /// `probe_vals`.
    monitor_probe: [usize; 2],
    /// Values of `probe_coords` at the current grid point.
    probe_vals: Vec<f64>,
    monitor: usize,
    /// Input columns (F_uy, F_ux) of each unbalance, in order.
    unbalance_cols: Vec<usize>,
    /// Input column of the external force's F_y (F_x follows), if any.
    external_col: Option<usize>,
    /// The inputs of the sub-step: u₀ (`n_u0` values, the columns of the
    /// input matrix), then the Hermite coefficients c_hi.
    inputs: Vec<f64>,
    n_u0: usize,
    /// Ω, Ω̇, φ and the unbalance forces and rates at the end of the last
    /// sub-step, reused as the start of the next (the same pure functions
    /// of the same arguments, so the same bits; see [`Carry`]).
    carry: Carry,
    /// Ω, Ω̇, φ of a run-up profile on the grid (`None`: another profile,
    /// or the exact reference of the tests).
    grid: Option<RunUpGrid>,
    /// sin/cos of the unbalance angle by libm instead of the table (the
    /// exact reference of the tests).
    exact_trig: bool,
    /// Whole turns n of the whirl angle, φ* = atan2(y, x) + 2π n (an integer
    /// held as f64, so that a non-finite restored angle stays non-finite).
    whirl_turns: f64,
}

/// The change of the turn count n of the whirl angle over a sub-step from
/// (y0, x0) to (y1, x1), whose y have different signs, under the rule of
/// unwrapping by the increment d = atan2(y1, x1) − atan2(y0, x0): n − 1 if
/// d > π, n + 1 if d < −π. atan2 has the sign of y (also for ±0), so a
/// sub-step that keeps the sign of y has |d| ≤ π and keeps n; the caller
/// checks that. With both points within 1e-8 rad of the positive x axis
/// side (|y| < 1e8 x) |d| < π − 2e-8, with both on the negative side
/// |d| > π + 2e-8, far outside atan2's rounding; any other sub-step (near
/// the origin, a jump of over a quarter turn, non-finite values) computes d
/// as before.
fn whirl_turn(y0: f64, x0: f64, y1: f64, x1: f64) -> f64 {
    const SLOPE: f64 = 1e8;
    if x0 > 0.0 && x1 > 0.0 && y0.abs() < SLOPE * x0 && y1.abs() < SLOPE * x1 {
        return 0.0;
    }
    if x0 < 0.0 && x1 < 0.0 && y0.abs() < -SLOPE * x0 && y1.abs() < -SLOPE * x1 {
        return if y1.is_sign_negative() { 1.0 } else { -1.0 };
    }
    let d = y1.atan2(x1) - y0.atan2(x0);
    if d > PI {
        -1.0
    } else if d < -PI {
        1.0
    } else {
        0.0
    }
}

/// φ* = raw + 2π n; raw itself while n = 0 (also its sign for ±0).
fn unwrapped(raw: f64, turns: f64) -> f64 {
    if turns == 0.0 { raw } else { raw + TAU * turns }
}

/// Where the sub-step reads and writes for one contact plane.
#[derive(Debug, Clone, Copy)]
struct PlaneSlots {
    /// The slots of the node's [y, x] in `probe_coords` / `probe_vals`.
    probe: [usize; 2],
    /// Physical indices of the node's velocities [ẏ, ẋ]: computed only when
    /// the contact law needs them (the node is not clearly inside the
    /// clearance), with the same function as the probes
    /// (`Linear::coordinate`), so the same bits.
    velocity: [usize; 2],
    /// Input column of F_cy (F_cx follows).
    input: usize,
}

/// True if the node at (y, x) is certainly inside the clearance circle,
/// √(y² + x²) < r0, decided without the two `hypot` of [`contact_force`]
/// (most sub-steps of a run): y² + x² in floating point is within 3 ulp of
/// its exact value, so y² + x² < r0² (1 − 1e-10) implies d < r0 (1 − 4e-11),
/// and hypot (within 1 ulp) then is below r0 too, so `contact_force`
/// would return no force: the same (+0, +0) bit for bit. Used only for
/// r0² > 1e-280, where an underflow of y² or x² is far below the margin.
fn clearly_inside(y: f64, x: f64, clearance: f64) -> bool {
    let c2 = clearance * clearance;
    c2 > 1e-280 && y * y + x * x < c2 * (1.0 - 1e-10)
}

/// Values at grid point `k` computed by the sub-step that ended there.
#[derive(Debug, Clone)]
struct Carry {
    /// Grid index, `u64::MAX` when nothing is carried.
    k: u64,
    /// Ω and Ω̇ came from the speed profile (not from the speed input).
    profile: bool,
    omega: f64,
    omega_dot: f64,
    phi: f64,
    /// Per unbalance: (F_u, dF_u/dt) at (Ω, Ω̇, φ).
    unbalance: Vec<([f64; 2], [f64; 2])>,
}

impl Carry {
    fn none(n_unbalance: usize) -> Self {
        Self {
            k: u64::MAX,
            profile: false,
            omega: 0.0,
            omega_dot: 0.0,
            phi: 0.0,
            unbalance: vec![([0.0; 2], [0.0; 2]); n_unbalance],
        }
    }
}

impl TruthIntegrator {
    /// Discretises the rotor at the internal step and sets the initial state.
    pub fn new(rotor: &Rotor, settings: TruthSettings) -> Result<Self, ModelError> {
        settings.validate(rotor.n_states())?;
        let layout = rotor.input_layout().clone();
        let unbalance_cols: Vec<usize> = layout.unbalance.iter().flat_map(|r| r.clone()).collect();
        let contact_cols: Vec<usize> = layout.contacts.iter().flat_map(|r| r.clone()).collect();
        let linear = Linear::new(
            rotor.state_matrix(),
            rotor.input_matrix(),
            settings.step,
            &unbalance_cols,
            &contact_cols,
            settings.linear,
        )?;
        let cfg = rotor.config();
        let monitor = cfg
            .contacts
            .first()
            .map(|c| c.node)
            .or(cfg.unbalance.first().map(|u| u.node))
            .unwrap_or(cfg.n_nodes().div_ceil(2));
        let n = rotor.n_dof();
        let mut probe_index = Vec::new();
        for c in &cfg.contacts {
            probe_index.extend([dof_y(c.node), dof_x(c.node)]);
        }
        probe_index.extend([dof_y(monitor), dof_x(monitor)]);
        let mut probe_coords: Vec<usize> = Vec::new();
        let probes: Vec<usize> = probe_index
            .iter()
            .map(|&i| match probe_coords.iter().position(|&c| c == i) {
                Some(slot) => slot,
                None => {
                    probe_coords.push(i);
                    probe_coords.len() - 1
                }
            })
            .collect();
        let n_internal = linear.n_internal();
        let scratch = linear.scratch();
        // every column is written by each sub-step, except the gravity
        // switch, which is constant
        let mut inputs = vec![0.0; layout.n_inputs + 3 * unbalance_cols.len()];
        if let Some(g) = layout.gravity {
            inputs[g] = 1.0;
        }
        let grid = RunUpGrid::new(&cfg.speed, settings.step);
        let mut me = Self {
            rotor: rotor.clone(),
            inputs,
            n_u0: layout.n_inputs,
            unbalance_cols,
            settings,
            linear,
            state: TruthState {
                k: 0,
                coords: vec![],
                phi: 0.0,
                omega_input: None,
                external: [0.0; 2],
                contact_params: cfg.contacts.iter().map(|c| [c.stiffness_factor, c.friction]).collect(),
                whirl: 0.0,
                whirl_raw: 0.0,
                contact_steps: vec![0; cfg.contacts.len()],
                first_contact: None,
            },
            q: DVector::zeros(n_internal),
            scratch,
            probe_vals: vec![0.0; probe_coords.len()],
            probe_coords,
            planes: cfg
                .contacts
                .iter()
                .zip(&layout.contacts)
                .enumerate()
                .map(|(i, (c, cols))| PlaneSlots {
                    probe: [probes[2 * i], probes[2 * i + 1]],
                    velocity: [n + dof_y(c.node), n + dof_x(c.node)],
                    input: cols.start,
                })
                .collect(),
            monitor_probe: [probes[2 * cfg.contacts.len()], probes[2 * cfg.contacts.len() + 1]],
            external_col: layout.external.as_ref().map(|cols| cols.start),
            monitor,
            carry: Carry::none(cfg.unbalance.len()),
            grid,
            exact_trig: false,
            whirl_turns: 0.0,
        };
        me.reset()?;
        Ok(me)
    }

    /// Back to the initial state of the settings (time t0, parameters and
    /// inputs as configured).
    pub fn reset(&mut self) -> Result<(), ModelError> {
        let eta = match &self.settings.initial {
            InitialCondition::Rest => DVector::zeros(self.rotor.n_states()),
            InitialCondition::StaticSag => {
                let d = self.rotor.static_deflection()?;
                let mut eta = DVector::zeros(self.rotor.n_states());
                eta.rows_mut(0, d.len()).copy_from(&d);
                eta
            }
            InitialCondition::State(v) => DVector::from_column_slice(v),
        };
        self.q = self.linear.to_internal(&eta);
        self.state.k = 0;
        self.state.omega_input = None;
        self.state.phi = self.profile_at(0).2;
        self.state.external = [0.0; 2];
        let cfg = self.rotor.config();
        self.state.contact_params = cfg.contacts.iter().map(|c| [c.stiffness_factor, c.friction]).collect();
        self.state.contact_steps = vec![0; cfg.contacts.len()];
        self.state.first_contact = None;
        self.carry.k = u64::MAX;
        self.refresh_probes();
        let (y, x) = self.monitor_yx();
        self.state.whirl_raw = y.atan2(x);
        self.state.whirl = self.state.whirl_raw;
        self.whirl_turns = 0.0;
        Ok(())
    }

    /// The rotor being integrated.
    pub fn rotor(&self) -> &Rotor {
        &self.rotor
    }

    /// The settings.
    pub fn settings(&self) -> &TruthSettings {
        &self.settings
    }

    /// Number of decoupled blocks the linear step runs on (2 for a rotor
    /// without plane coupling with [`LinearMethod::Blocked`]; the blocks of
    /// Λ with [`LinearMethod::Modal`]).
    pub fn linear_blocks(&self) -> usize {
        self.linear.n_blocks()
    }

    /// Size of the largest block of the linear step.
    pub fn linear_max_block(&self) -> usize {
        self.linear.max_block()
    }

    /// Condition number of the internal basis: 1 for the permuted methods,
    /// cond(T) of the balanced basis for [`LinearMethod::Modal`].
    pub fn linear_condition(&self) -> f64 {
        self.linear.condition()
    }

    /// Current time t0 + k h.
    pub fn time(&self) -> f64 {
        self.settings.start_time + self.state.k as f64 * self.settings.step
    }

    /// Sub-steps taken since t0.
    pub fn steps(&self) -> u64 {
        self.state.k
    }

    /// Ω at the current grid point.
    pub fn omega(&self) -> f64 {
        self.omega_at(self.state.k)
    }

    /// φ at the current grid point.
    pub fn phi(&self) -> f64 {
        self.state.phi
    }

    /// Unwrapped orbit angle φ* = atan2(y, x) of the contact node (or the
    /// unbalance node, or the middle node), rad.
    pub fn whirl_angle(&self) -> f64 {
        let (y, x) = self.monitor_yx();
        unwrapped(y.atan2(x), self.whirl_turns)
    }

    /// The node whose orbit angle is tracked.
    pub fn monitor_node(&self) -> usize {
        self.monitor
    }

    /// Time of the first contact sub-step, if any.
    pub fn first_contact_time(&self) -> Option<f64> {
        self.state.first_contact
    }

    /// Number of sub-steps in contact per plane.
    pub fn contact_steps(&self) -> &[u64] {
        &self.state.contact_steps
    }

    /// Sets the external force (y, x) in N, held until changed. An error if
    /// the rotor has no external-force input.
    pub fn set_external_force(&mut self, fy: f64, fx: f64) -> Result<(), ModelError> {
        if self.rotor.input_layout().external.is_none() {
            return Err(ModelError::bad(
                "external_force",
                "none",
                "an external_force node in the rotor settings",
            ));
        }
        self.state.external = [fy, fx];
        Ok(())
    }

    /// Takes Ω from an input (held over each step, φ integrated exactly) or,
    /// with `None`, from the speed profile again.
    pub fn set_speed_input(&mut self, omega: Option<f64>) {
        self.carry.k = u64::MAX;
        self.state.omega_input = omega;
        if omega.is_none() {
            self.state.phi = self.profile_at(self.state.k).2;
        }
    }

    /// Sets (k_s, μ) of contact plane `plane`.
    pub fn set_contact_parameters(&mut self, plane: usize, k_s: f64, mu: f64) -> Result<(), ModelError> {
        let n = self.state.contact_params.len();
        if plane >= n {
            return Err(ModelError::bad(
                "plane",
                plane,
                format!("a contact plane index in 0..{n}"),
            ));
        }
        crate::config::non_negative("stiffness_factor", k_s)?;
        crate::config::non_negative("friction", mu)?;
        self.state.contact_params[plane] = [k_s, mu];
        Ok(())
    }

    /// (k_s, μ) of contact plane `plane`.
    pub fn contact_parameters(&self, plane: usize) -> [f64; 2] {
        self.state.contact_params[plane]
    }

    /// True if every coordinate of the state is finite (a run that blew up,
    /// for example with an internal step far too long for the contact
    /// stiffness, is not).
    pub fn is_finite(&self) -> bool {
        self.q.iter().all(|v| v.is_finite())
    }

    /// The full physical state η at the current grid point.
    pub fn state(&self) -> DVector<f64> {
        let mut out = DVector::zeros(self.rotor.n_states());
        self.state_into(&mut out);
        out
    }

    /// The full physical state η into `out` (no allocation; `out` must hold
    /// 2 n_dof values). O(n) per value for [`LinearMethod::Modal`] (rows of
    /// T over the plane), a copy otherwise.
    pub fn state_into(&self, out: &mut DVector<f64>) {
        assert_eq!(out.len(), self.rotor.n_states(), "state_into: output length");
        self.linear.to_physical_into(&self.q, out);
    }

    /// Displacement and velocity of a 1-based node (four coordinates, O(n)
    /// each for [`LinearMethod::Modal`]).
    pub fn node_motion(&self, node: usize) -> NodeMotion {
        let n = self.rotor.n_dof();
        let c = |i: usize| self.linear.coordinate(i, &self.q);
        NodeMotion {
            y: c(dof_y(node)),
            x: c(dof_x(node)),
            vy: c(n + dof_y(node)),
            vx: c(n + dof_x(node)),
        }
    }

    /// Contact force of every plane at the current grid point: the force
    /// applied over the next sub-step.
    pub fn contact_forces(&self) -> Vec<ContactForce> {
        let omega = self.omega();
        self.rotor
            .config()
            .contacts
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let [ks, mu] = self.state.contact_params[i];
                contact_force(c, self.node_motion(c.node), omega, ks, mu)
            })
            .collect()
    }

    /// A snapshot of everything that evolves.
    pub fn snapshot(&self) -> TruthState {
        let mut s = self.state.clone();
        let (y, x) = self.monitor_yx();
        s.whirl_raw = y.atan2(x);
        s.whirl = unwrapped(s.whirl_raw, self.whirl_turns);
        s.coords = self.linear.pack(&self.q);
        if self.settings.linear == LinearMethod::Modal {
            s.coords.push(MODAL_TAG);
        }
        s
    }

    /// Restores a snapshot taken from an integrator of the same rotor and
    /// settings.
    pub fn restore(&mut self, s: &TruthState) -> Result<(), ModelError> {
        let n = self.rotor.n_states();
        let modal = self.settings.linear == LinearMethod::Modal;
        let tagged = s.coords.len() == n + 1 && s.coords[n].to_bits() == MODAL_TAG.to_bits();
        if (s.coords.len() == n && modal) || (tagged && !modal) {
            return Err(ModelError::bad(
                "snapshot.coords",
                if tagged {
                    "modal coordinates"
                } else {
                    "permuted physical coordinates"
                },
                format!(
                    "a snapshot of the integrator's linear method {:?} (internal coordinates differ between methods)",
                    self.settings.linear
                ),
            ));
        }
        if s.coords.len() != n + usize::from(modal) || (modal && !tagged) {
            return Err(ModelError::Dimension {
                what: "snapshot coordinates",
                expected: n + usize::from(modal),
                got: s.coords.len(),
            });
        }
        if s.contact_params.len() != self.state.contact_params.len()
            || s.contact_steps.len() != self.state.contact_steps.len()
        {
            return Err(ModelError::Dimension {
                what: "snapshot contact planes",
                expected: self.state.contact_params.len(),
                got: s.contact_params.len(),
            });
        }
        self.linear.unpack(&s.coords[..n], &mut self.q);
        self.state = s.clone();
        self.state.coords.clear();
        // whirl = whirl_raw + 2π n as the snapshot wrote it: n exactly
        self.whirl_turns = ((s.whirl - s.whirl_raw) / TAU).round();
        self.carry.k = u64::MAX;
        self.refresh_probes();
        Ok(())
    }

    /// The grid index reached by advancing to `t`: every sub-step whose end
    /// is at or before t, within 10⁻⁶ h.
    pub fn grid_index(&self, t: f64) -> u64 {
        let x = (t - self.settings.start_time) / self.settings.step + 1e-6;
        if x <= 0.0 { 0 } else { x.floor() as u64 }
    }

    /// Advances over the grid up to time `t` (see the module docs). Returns
    /// the number of sub-steps taken. A target before the current time takes
    /// no step.
    pub fn advance_to(&mut self, t: f64) -> u64 {
        let target = self.grid_index(t);
        let start = self.state.k;
        self.run(target.saturating_sub(start));
        self.state.k - start
    }

    /// Advances by exactly `n` sub-steps.
    pub fn advance_steps(&mut self, n: u64) {
        self.run(n);
    }

    /// `n` sub-steps. With the Modal method the whole run is one `pulp`
    /// dispatch, the linear step inlined into it (one dispatch per sub-step
    /// cost about 110 instructions of the ≈ 1,460 of a sub-step: the call,
    /// and the step's arguments written and read back); the same
    /// operations, so the same bits.
    fn run(&mut self, n: u64) {
        struct Run<'a> {
            sim: &'a mut TruthIntegrator,
            n: u64,
        }
        impl pulp::WithSimd for Run<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _simd: S) {
                for _ in 0..self.n {
                    self.sim.substep::<true>();
                }
            }
        }
        match self.linear.modal().map(|m| m.arch()) {
            Some(arch) => arch.dispatch(Run { sim: self, n }),
            None => {
                for _ in 0..n {
                    self.substep::<false>();
                }
            }
        }
    }

    fn profile(&self) -> &SpeedProfile {
        &self.rotor.config().speed
    }

    /// (Ω, Ω̇, φ) of the speed profile at grid point k: the values the
    /// sub-steps use.
    fn profile_at(&self, k: u64) -> (f64, f64, f64) {
        match &self.grid {
            Some(g) => g.at_uncached(k),
            None => self.profile().omega_rate_phi(k as f64 * self.settings.step),
        }
    }

    fn omega_at(&self, k: u64) -> f64 {
        match self.state.omega_input {
            Some(w) => w,
            None => match &self.grid {
                Some(g) => g.at_uncached(k).0,
                None => self.profile().omega(k as f64 * self.settings.step),
            },
        }
    }

    /// Switches the sub-step to the exact inputs (`SpeedProfile` functions
    /// and libm's sin/cos), the reference of the tests.
    #[cfg(test)]
    fn use_exact_inputs(&mut self) {
        self.grid = None;
        self.exact_trig = true;
    }

    /// Recomputes the probed coordinates from the internal state.
    fn refresh_probes(&mut self) {
        for (v, &i) in self.probe_vals.iter_mut().zip(&self.probe_coords) {
            *v = self.linear.coordinate(i, &self.q);
        }
    }

    fn monitor_yx(&self) -> (f64, f64) {
        let [iy, ix] = self.monitor_probe;
        (self.probe_vals[iy], self.probe_vals[ix])
    }

    /// Ω, Ω̇, φ at the start and the end of the sub-step from grid point k.
    #[inline(always)]
    fn speeds(&mut self, k: u64) -> ([f64; 3], [f64; 3]) {
        let h = self.settings.step;
        match self.state.omega_input {
            Some(w) => ([w, 0.0, self.state.phi], [w, 0.0, self.state.phi + w * h]),
            None => {
                let (omega0, domega0) = if self.carry.k == k && self.carry.profile {
                    (self.carry.omega, self.carry.omega_dot)
                } else {
                    let (w, dw, _) = self.profile_at(k);
                    (w, dw)
                };
                let (omega1, domega1, phi1) = match &mut self.grid {
                    Some(g) => g.at(k + 1),
                    None => self.rotor.config().speed.omega_rate_phi((k + 1) as f64 * h),
                };
                ([omega0, domega0, self.state.phi], [omega1, domega1, phi1])
            }
        }
    }

    /// One sub-step from grid point k to k+1. `DISPATCHED`: the caller runs
    /// inside the dispatch of the Modal stepper's instruction set
    /// ([`TruthIntegrator::run`]).
    #[inline(always)]
    fn substep<const DISPATCHED: bool>(&mut self) {
        let h = self.settings.step;
        let k = self.state.k;
        let ([omega0, domega0, phi0], end_speed) = self.speeds(k);
        let carry = &mut self.carry;
        let start_carried = carry.k == k
            && carry.omega.to_bits() == omega0.to_bits()
            && carry.omega_dot.to_bits() == domega0.to_bits()
            && carry.phi.to_bits() == phi0.to_bits();
        let (u0, taylor) = self.inputs.split_at_mut(self.n_u0);
        // unbalance: cubic Hermite on [0, h] → Taylor coefficients c0..c3
        let m_u = self.unbalance_cols.len();
        let (t1, rest) = taylor.split_at_mut(m_u);
        let (t2, t3) = rest.split_at_mut(m_u);
        for (i, (end_carry, cols)) in carry
            .unbalance
            .iter_mut()
            .zip(self.unbalance_cols.chunks_exact(2))
            .enumerate()
        {
            let start = if start_carried {
                *end_carry
            } else {
                unbalance(&self.rotor, self.exact_trig, i, [omega0, domega0, phi0])
            };
            let end = unbalance(&self.rotor, self.exact_trig, i, end_speed);
            *end_carry = end;
            let hu = hermite_from_ends(start, end, h);
            for comp in 0..2 {
                let col = 2 * i + comp;
                u0[cols[comp]] = hu.value[comp];
                t1[col] = hu.taylor[0][comp];
                t2[col] = hu.taylor[1][comp];
                t3[col] = hu.taylor[2][comp];
            }
        }
        carry.k = k + 1;
        carry.profile = self.state.omega_input.is_none();
        [carry.omega, carry.omega_dot, carry.phi] = end_speed;
        if let Some(c) = self.external_col {
            u0[c..c + 2].copy_from_slice(&self.state.external);
        }
        let probe = &self.probe_vals;
        for (i, (plane, slots)) in self.rotor.config().contacts.iter().zip(&self.planes).enumerate() {
            let (y, x) = (probe[slots.probe[0]], probe[slots.probe[1]]);
            let f = if clearly_inside(y, x, plane.clearance) {
                // what `contact_force` returns for these fields without contact
                ContactForce::default()
            } else {
                let [ks, mu] = self.state.contact_params[i];
                let [iy, ix] = slots.velocity;
                let m = NodeMotion {
                    y,
                    x,
                    vy: self.linear.coordinate(iy, &self.q),
                    vx: self.linear.coordinate(ix, &self.q),
                };
                let f = contact_force(plane, m, omega0, ks, mu);
                if f.in_contact {
                    self.state.contact_steps[i] += 1;
                    if self.state.first_contact.is_none() {
                        self.state.first_contact = Some(self.settings.start_time + k as f64 * h);
                    }
                }
                f
            };
            u0[slots.input] = f.fy;
            u0[slots.input + 1] = f.fx;
        }
        let (y0, x0) = self.monitor_yx();
        match (DISPATCHED, &self.linear, &mut self.scratch) {
            (true, Linear::Modal(m), LinearScratch::Modal(s)) => {
                m.step_dispatched(&mut self.q, s, &self.inputs, &self.probe_coords, &mut self.probe_vals)
            }
            _ => self.linear.step(
                &mut self.q,
                &mut self.scratch,
                &self.inputs,
                self.n_u0,
                &self.probe_coords,
                &mut self.probe_vals,
            ),
        }
        self.state.k = k + 1;
        self.state.phi = end_speed[2];
        let (y1, x1) = self.monitor_yx();
        if (y0.to_bits() ^ y1.to_bits()) >> 63 != 0 {
            self.whirl_turns += whirl_turn(y0, x0, y1, x1);
        }
    }
}

/// (F_u, dF_u/dt) of unbalance `i` at (Ω, Ω̇, φ), with the table sin/cos or,
/// for the exact reference, libm's.
#[inline(always)]
fn unbalance(rotor: &Rotor, exact_trig: bool, i: usize, [w, dw, phi]: [f64; 3]) -> ([f64; 2], [f64; 2]) {
    if exact_trig {
        rotor.unbalance_force_and_rate(i, w, dw, phi)
    } else {
        rotor.unbalance_force_and_rate_with(i, w, dw, phi, sin_cos)
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::{TruthIntegrator, TruthSettings, clearly_inside, whirl_turn};
    use crate::contact::{ContactForce, NodeMotion, contact_force};
    use crate::{Rotor, presets};

    /// The increment rule that the whirl angle had before the turn count:
    /// d = atan2 difference, unwrapped into [−π, π].
    fn reference_increment(raw: f64, prev: f64) -> f64 {
        let mut d = raw - prev;
        if d > PI {
            d -= 2.0 * PI;
        } else if d < -PI {
            d += 2.0 * PI;
        }
        d
    }

    /// The turn count decides every sub-step like the atan2 rule: pairs of
    /// points whose y differ in sign, on circles from 1e-300 to 1e3 around
    /// the origin, at angles near 0, ±π/2 and ±π (and where |y| = 1e8 |x|,
    /// the edge of the shortcut), with steps from 1e-12 rad to jumps across
    /// the origin, signed zeros and non-finite values; and pairs with the
    /// same sign of y never turn.
    #[test]
    fn whirl_turn_follows_the_atan2_rule() {
        let mut pts: Vec<(f64, f64)> = Vec::new();
        for r in [1e-300, 1e-20, 1e-3, 1.0, 1e3] {
            for a0 in [
                0.0,
                PI / 2.0,
                PI,
                -PI / 2.0,
                -PI,
                1.0,
                -2.5,
                (1e-8f64).atan2(1.0),
                PI / 2.0 - 1e-8,
            ] {
                for da in [
                    0.0, 1e-12, -1e-12, 1e-9, -1e-9, 1e-8, -1e-8, 2e-3, -2e-3, 0.3, -0.3, 1.6, -1.6, 3.1, -3.1,
                ] {
                    let a = a0 + da;
                    pts.push((r * a.sin(), r * a.cos()));
                }
            }
        }
        for v in [
            0.0,
            -0.0,
            1e-320,
            -1e-320,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            for w in [
                0.0,
                -0.0,
                1e-320,
                -1e-320,
                1.0,
                -1.0,
                1e8,
                -1e8,
                1e8 + 2.0,
                f64::INFINITY,
                f64::NAN,
            ] {
                pts.push((v, w));
                pts.push((w, v));
            }
        }
        let (mut checked, mut turns) = (0usize, 0usize);
        for &(y0, x0) in &pts {
            for &(y1, x1) in &pts {
                let d = reference_increment(y1.atan2(x1), y0.atan2(x0));
                let raw_d = y1.atan2(x1) - y0.atan2(x0);
                let want = if d.is_nan() {
                    0.0
                } else {
                    ((d - raw_d) / (2.0 * PI)).round()
                };
                if (y0.to_bits() ^ y1.to_bits()) >> 63 == 0 {
                    assert_eq!(want, 0.0, "same sign of y: ({y0:e}, {x0:e}) → ({y1:e}, {x1:e})");
                    continue;
                }
                let got = whirl_turn(y0, x0, y1, x1);
                assert_eq!(got, want, "({y0:e}, {x0:e}) → ({y1:e}, {x1:e})");
                checked += 1;
                turns += usize::from(got != 0.0);
            }
        }
        assert!(checked > 300_000 && turns > 100_000, "{checked} pairs, {turns} turns");
    }

    fn paper_sim() -> TruthIntegrator {
        TruthIntegrator::new(&Rotor::new(presets::paper()).unwrap(), TruthSettings::default()).unwrap()
    }

    /// The whirl angle atan2 + 2π n against the sum of increments it
    /// replaced, after every sub-step of the paper's run-up from rest
    /// (through the origin at the start) well into the rub (0.663 s on):
    /// the same turns, and the difference stays within the rounding that
    /// the sum accumulates, k ε max |φ*| after k sub-steps. Measured over
    /// 1.2 s: max |Δ| 1.3e-12 rad (155.8 rad at 1.2 s); the new form rounds
    /// once per read.
    #[test]
    fn whirl_angle_equals_the_summed_increments() {
        let mut sim = paper_sim();
        let (y, x) = sim.monitor_yx();
        let mut prev = y.atan2(x);
        let mut sum = prev;
        let (mut max_d, mut max_angle) = (0.0f64, 0.0f64);
        for k in 1..=120_000u64 {
            sim.advance_steps(1);
            let (y, x) = sim.monitor_yx();
            let raw = y.atan2(x);
            sum += reference_increment(raw, prev);
            prev = raw;
            let got = sim.whirl_angle();
            max_angle = max_angle.max(got.abs());
            let d = (got - sum).abs();
            max_d = max_d.max(d);
            assert!(
                d <= k as f64 * f64::EPSILON * max_angle.max(PI),
                "k {k}: {got} vs {sum}"
            );
        }
        println!("whirl angle at 1.2 s {sum:.6} rad; max |Δ| against the summed increments {max_d:.2e} rad");
        assert!(sim.contact_steps()[0] > 1000 && max_angle > 100.0);
    }

    /// What a user reads off the last second of a 5 s run, as in
    /// `docs/truth-step.md`.
    #[derive(Debug, Default)]
    struct RubStats {
        first_contact: f64,
        whirl_rate: f64,
        contact_fraction: f64,
        mean_force: f64,
    }

    impl RubStats {
        /// The digits that `docs/truth-step.md` prints.
        fn printed(&self) -> String {
            format!(
                "{:.5} s, {:.3} rad/s, {:.3}, {:.0} N",
                self.first_contact, self.whirl_rate, self.contact_fraction, self.mean_force
            )
        }
    }

    /// The sub-step's inputs from the grid run-up and the table sin/cos
    /// against the exact ones (`SpeedProfile`'s functions and libm's
    /// sin_cos, the formulation before), over the paper's 5 s run-up
    /// sampled every 0.1 ms. Measured: max |Δφ| 2.3e-13 rad, max |ΔΩ| / Ω_f
    /// 2.6e-16 (the speed's own rounding, `speed::tests`); before the first
    /// contact the displacements differ by at most 9.9e-15 of their size
    /// (asserted 1e-12, the agreement issue 8 asks of an optimised path);
    /// the first contact falls on the same sub-step; the rub statistics
    /// of `docs/truth-step.md` (0.66325 s, 219.684 rad/s, 0.356, 50,790 N)
    /// agree to the printed digits (measured: whirl rate 219.6837457546061
    /// against 219.683745754607 rad/s, contact fraction 0.3559 both, mean
    /// force 50789.73343692 N both).
    #[test]
    fn grid_inputs_agree_with_the_exact_ones() {
        let rotor = Rotor::new(presets::paper()).unwrap();
        let n = rotor.n_dof();
        let omega_final = 35.0 * 2.0 * PI;
        let mut sims = [paper_sim(), paper_sim()];
        sims[1].use_exact_inputs();
        let (mut dphi, mut domega, mut pre_contact) = (0.0f64, 0.0f64, 0.0f64);
        let mut stats = [RubStats::default(), RubStats::default()];
        let mut w0 = [0.0; 2];
        let mut counts = [(0usize, 0.0f64); 2];
        for i in 1..=50_000 {
            let t = i as f64 * 1e-4;
            for (j, sim) in sims.iter_mut().enumerate() {
                sim.advance_to(t);
                if i == 40_000 {
                    w0[j] = sim.whirl_angle();
                }
                if i > 40_000 {
                    let f = sim.contact_forces()[0];
                    if f.in_contact {
                        counts[j].0 += 1;
                        counts[j].1 += f.fy.hypot(f.fx);
                    }
                }
            }
            let [fast, exact] = &sims;
            dphi = dphi.max((fast.phi() - exact.phi()).abs());
            domega = domega.max((fast.omega() - exact.omega()).abs() / omega_final);
            if exact.first_contact_time().is_none() {
                assert!(fast.first_contact_time().is_none(), "t {t}");
                let (a, b) = (fast.state(), exact.state());
                pre_contact = pre_contact.max((a - &b).rows(0, n).amax() / b.rows(0, n).amax());
            }
        }
        for (j, sim) in sims.iter().enumerate() {
            stats[j] = RubStats {
                first_contact: sim.first_contact_time().unwrap(),
                whirl_rate: sim.whirl_angle() - w0[j],
                contact_fraction: counts[j].0 as f64 / 10_000.0,
                mean_force: counts[j].1 / 10_000.0,
            };
        }
        println!(
            "max |Δφ| {dphi:.2e} rad, max |ΔΩ|/Ω_f {domega:.2e}, displacements before contact {pre_contact:.2e}\n  grid/table: {:?}\n  exact:      {:?}",
            stats[0], stats[1]
        );
        assert!(dphi <= 4.0 * f64::EPSILON * (1000.0 + omega_final * 0.5), "{dphi:e}");
        assert!(domega <= 1e-15, "{domega:e}");
        assert!(pre_contact <= 1e-12, "{pre_contact:e}");
        assert_eq!(stats[0].first_contact.to_bits(), stats[1].first_contact.to_bits());
        // docs/truth-step.md, μ = 0.2, 10 µs
        let documented = "0.66325 s, 219.684 rad/s, 0.356, 50790 N";
        assert_eq!(stats[1].printed(), documented);
        assert_eq!(stats[0].printed(), documented);
    }

    /// Wherever the shortcut says "inside", `contact_force` returns no force,
    /// bit for bit: 200,000 points at radii within 1e-9 of the clearance and
    /// far inside, at every angle; and the shortcut does take most of them.
    #[test]
    fn clearly_inside_implies_no_contact_force() {
        let plane = crate::presets::paper().contacts[0].clone();
        let r0 = plane.clearance;
        let mut taken = 0;
        for k in 0..200_000u32 {
            let a = f64::from(k) * 0.618_033_988_75 * std::f64::consts::TAU;
            let rel = if k % 2 == 0 {
                1.0 + (f64::from(k % 2001) - 1000.0) * 1e-12
            } else {
                f64::from(k % 997) / 997.0
            };
            let (y, x) = (r0 * rel * a.sin(), r0 * rel * a.cos());
            if clearly_inside(y, x, r0) {
                taken += 1;
                let m = NodeMotion {
                    y,
                    x,
                    vy: 1.0,
                    vx: -2.0,
                };
                let f = contact_force(&plane, m, 100.0, 1.0, 0.2);
                let d = ContactForce::default();
                assert!(!f.in_contact, "({y:e}, {x:e})");
                assert_eq!((f.fy.to_bits(), f.fx.to_bits()), (d.fy.to_bits(), d.fx.to_bits()));
            }
        }
        assert!(taken > 100_000, "{taken}");
    }
}
