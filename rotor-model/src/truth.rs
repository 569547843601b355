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

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::config::{SpeedProfile, positive};
use crate::contact::{ContactForce, NodeMotion, contact_force};
use crate::fe::{dof_x, dof_y};
use crate::linear::{Linear, LinearMethod, LinearScratch};
use crate::model::hermite_from_ends;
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
    /// Unwrapped orbit angle φ* of the monitor node (rad).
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
    state: TruthState,
    q: DVector<f64>,
    scratch: LinearScratch,
    /// Physical indices of the probed coordinates (the displacements the
    /// step computes with the new state), each once.
    probe_coords: Vec<usize>,
    /// Per contact plane [y, x], then the monitor node [y, x]: the slot in
    /// `probe_coords` / `probe_vals`.
    probes: Vec<usize>,
    /// Per contact plane, the physical indices of the node's velocities
    /// [ẏ, ẋ]: computed only when the contact law needs them (the node is
    /// not clearly inside the clearance), with the same function as the
    /// probes (`Linear::coordinate`), so the same bits.
    velocity_coords: Vec<[usize; 2]>,
    /// Values of `probe_coords` at the current grid point.
    probe_vals: Vec<f64>,
    monitor: usize,
    unbalance_cols: Vec<usize>,
    /// The inputs of the sub-step: u₀ (`n_u0` values, the columns of the
    /// input matrix), then the Hermite coefficients c_hi.
    inputs: Vec<f64>,
    n_u0: usize,
    /// Ω, Ω̇, φ and the unbalance forces and rates at the end of the last
    /// sub-step, reused as the start of the next (the same pure functions
    /// of the same arguments, so the same bits; see [`Carry`]).
    carry: Carry,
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
        let probes = probe_index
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
        let mut me = Self {
            rotor: rotor.clone(),
            inputs: vec![0.0; layout.n_inputs + 3 * unbalance_cols.len()],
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
            probes,
            velocity_coords: cfg
                .contacts
                .iter()
                .map(|c| [n + dof_y(c.node), n + dof_x(c.node)])
                .collect(),
            monitor,
            carry: Carry::none(cfg.unbalance.len()),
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
        let cfg = self.rotor.config();
        self.q = self.linear.to_internal(&eta);
        self.state.k = 0;
        self.state.phi = cfg.speed.phi(0.0);
        self.state.omega_input = None;
        self.state.external = [0.0; 2];
        self.state.contact_params = cfg.contacts.iter().map(|c| [c.stiffness_factor, c.friction]).collect();
        self.state.contact_steps = vec![0; cfg.contacts.len()];
        self.state.first_contact = None;
        self.carry.k = u64::MAX;
        self.refresh_probes();
        let (y, x) = self.monitor_yx();
        self.state.whirl_raw = y.atan2(x);
        self.state.whirl = self.state.whirl_raw;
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
        self.state.whirl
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
            self.state.phi = self.profile().phi(self.profile_time(self.state.k));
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
        while self.state.k < target {
            self.substep();
        }
        self.state.k - start
    }

    /// Advances by exactly `n` sub-steps.
    pub fn advance_steps(&mut self, n: u64) {
        for _ in 0..n {
            self.substep();
        }
    }

    fn profile(&self) -> &SpeedProfile {
        &self.rotor.config().speed
    }

    fn profile_time(&self, k: u64) -> f64 {
        k as f64 * self.settings.step
    }

    fn omega_at(&self, k: u64) -> f64 {
        match self.state.omega_input {
            Some(w) => w,
            None => self.profile().omega(self.profile_time(k)),
        }
    }

    fn probe(&self, p: usize) -> f64 {
        self.probe_vals[self.probes[p]]
    }

    /// Recomputes the probed coordinates from the internal state.
    fn refresh_probes(&mut self) {
        for (v, &i) in self.probe_vals.iter_mut().zip(&self.probe_coords) {
            *v = self.linear.coordinate(i, &self.q);
        }
    }

    fn monitor_yx(&self) -> (f64, f64) {
        let p = 2 * self.rotor.config().contacts.len();
        (self.probe(p), self.probe(p + 1))
    }

    /// One sub-step from grid point k to k+1.
    fn substep(&mut self) {
        let h = self.settings.step;
        let k = self.state.k;
        let layout = self.rotor.input_layout();
        let carried = self.carry.k == k;
        let (omega0, domega0, phi0, omega1, domega1, phi1) = match self.state.omega_input {
            Some(w) => (w, 0.0, self.state.phi, w, 0.0, self.state.phi + w * h),
            None => {
                let p = &self.rotor.config().speed;
                let (omega0, domega0) = if carried && self.carry.profile {
                    (self.carry.omega, self.carry.omega_dot)
                } else {
                    let t0 = k as f64 * h;
                    (p.omega(t0), p.omega_dot(t0))
                };
                let (omega1, domega1, phi1) = p.omega_rate_phi((k + 1) as f64 * h);
                (omega0, domega0, self.state.phi, omega1, domega1, phi1)
            }
        };
        let start_carried = carried
            && self.carry.omega.to_bits() == omega0.to_bits()
            && self.carry.omega_dot.to_bits() == domega0.to_bits()
            && self.carry.phi.to_bits() == phi0.to_bits();
        let n_u0 = self.n_u0;
        self.inputs[..n_u0].iter_mut().for_each(|v| *v = 0.0);
        // unbalance: cubic Hermite on [0, h] → Taylor coefficients c0..c3
        let cfg = self.rotor.config();
        let m_u = self.unbalance_cols.len();
        for i in 0..cfg.unbalance.len() {
            let start = if start_carried {
                self.carry.unbalance[i]
            } else {
                self.rotor.unbalance_force_and_rate(i, omega0, domega0, phi0)
            };
            let end = self.rotor.unbalance_force_and_rate(i, omega1, domega1, phi1);
            self.carry.unbalance[i] = end;
            let hu = hermite_from_ends(start, end, h);
            for comp in 0..2 {
                let col = 2 * i + comp;
                self.inputs[self.unbalance_cols[col]] = hu.value[comp];
                for (j, c) in hu.taylor.iter().enumerate() {
                    self.inputs[n_u0 + j * m_u + col] = c[comp];
                }
            }
        }
        self.carry.k = k + 1;
        self.carry.profile = self.state.omega_input.is_none();
        self.carry.omega = omega1;
        self.carry.omega_dot = domega1;
        self.carry.phi = phi1;
        if let Some(g) = layout.gravity {
            self.inputs[g] = 1.0;
        }
        if let Some(cols) = &layout.external {
            self.inputs[cols.start] = self.state.external[0];
            self.inputs[cols.start + 1] = self.state.external[1];
        }
        let t_now = self.settings.start_time + k as f64 * h;
        for (i, c) in cfg.contacts.iter().enumerate() {
            let (y, x) = (self.probe(2 * i), self.probe(2 * i + 1));
            let [ks, mu] = self.state.contact_params[i];
            let f = if clearly_inside(y, x, c.clearance) {
                // what `contact_force` returns for these fields without contact
                ContactForce::default()
            } else {
                let [iy, ix] = self.velocity_coords[i];
                let m = NodeMotion {
                    y,
                    x,
                    vy: self.linear.coordinate(iy, &self.q),
                    vx: self.linear.coordinate(ix, &self.q),
                };
                contact_force(c, m, omega0, ks, mu)
            };
            if f.in_contact {
                self.state.contact_steps[i] += 1;
                if self.state.first_contact.is_none() {
                    self.state.first_contact = Some(t_now);
                }
            }
            let cols = &layout.contacts[i];
            self.inputs[cols.start] = f.fy;
            self.inputs[cols.start + 1] = f.fx;
        }
        self.linear.step(
            &mut self.q,
            &mut self.scratch,
            &self.inputs,
            self.n_u0,
            &self.probe_coords,
            &mut self.probe_vals,
        );
        self.state.k = k + 1;
        self.state.phi = phi1;
        let (y, x) = self.monitor_yx();
        let raw = y.atan2(x);
        let mut d = raw - self.state.whirl_raw;
        if d > std::f64::consts::PI {
            d -= 2.0 * std::f64::consts::PI;
        } else if d < -std::f64::consts::PI {
            d += 2.0 * std::f64::consts::PI;
        }
        self.state.whirl += d;
        self.state.whirl_raw = raw;
    }
}

#[cfg(test)]
mod tests {
    use super::clearly_inside;
    use crate::contact::{ContactForce, NodeMotion, contact_force};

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
