//! The assembled rotor and its state-space form (eqs. 11–14).
//!
//! ```text
//! η = [d; ḋ]                                  (state, 2 n_dof)
//! η̇ = A η + B u                               (11)
//! A = [0, I; −M⁻¹K, −M⁻¹D]                     (13)
//! B = [0; M⁻¹ B̄]                               (13, all force inputs)
//! ```
//!
//! The input vector u stacks, in this order (see [`InputLayout`]):
//! each unbalance force (F_uy, F_ux) (eq. 3), the gravity switch (1 = on; its
//! column is M⁻¹ times the full gravity load, eq. 4), the external force
//! (F_y, F_x) if configured, and each plane's contact force (F_cy, F_cx)
//! (eq. 9–10). The paper's N_d ϱ of eqs. (14)–(16) is the ZOH discretisation
//! of the contact columns of B: N_d ϱ = Γ_contact F_c.

use std::ops::Range;

use nalgebra::{DMatrix, DVector};

use crate::ModelError;
use crate::config::RotorConfig;
use crate::contact::{ContactForce, NodeMotion, contact_force};
use crate::fe::{self, Assembled, dof_x, dof_y};

/// Where each input sits in u and in the columns of B.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputLayout {
    /// Columns (F_uy, F_ux) of each unbalance.
    pub unbalance: Vec<Range<usize>>,
    /// Column of the gravity switch, if there is gravity.
    pub gravity: Option<usize>,
    /// Columns (F_y, F_x) of the external force, if configured.
    pub external: Option<Range<usize>>,
    /// Columns (F_cy, F_cx) of each contact plane.
    pub contacts: Vec<Range<usize>>,
    /// Total number of inputs.
    pub n_inputs: usize,
}

/// An unbalance force over one step as a cubic in the time s since the start
/// of the step (see [`Rotor::unbalance_hermite`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnbalanceHermite {
    /// (F_uy, F_ux) at the start of the step.
    pub value: [f64; 2],
    /// Coefficients of s, s²/2 and s³/6, each (y, x).
    pub taylor: [[f64; 2]; 3],
}

/// An assembled, validated rotor. Build it with [`Rotor::new`].
#[derive(Debug, Clone)]
pub struct Rotor {
    config: RotorConfig,
    asm: Assembled,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    /// Physical load columns B̄ (n_dof × n_inputs), before M⁻¹.
    b_bar: DMatrix<f64>,
    layout: InputLayout,
}

impl Rotor {
    /// Validates the settings and assembles M, D, K, A and B.
    pub fn new(config: RotorConfig) -> Result<Self, ModelError> {
        config.validate()?;
        let asm = fe::assemble(&config);
        let n = asm.m.nrows();
        let chol = asm
            .m
            .clone()
            .cholesky()
            .ok_or(ModelError::NotPositiveDefinite { what: "mass matrix M" })?;

        // input layout and physical load columns
        let mut col = 0;
        let mut take = |k: usize| {
            let r = col..col + k;
            col += k;
            r
        };
        let unbalance: Vec<_> = config.unbalance.iter().map(|_| take(2)).collect();
        let gravity = config.gravity.as_ref().map(|_| take(1).start);
        let external = config.external_force.as_ref().map(|_| take(2));
        let contacts: Vec<_> = config.contacts.iter().map(|_| take(2)).collect();
        let n_inputs = col;
        let mut b_bar = DMatrix::zeros(n, n_inputs);
        let mut put_node = |cols: &Range<usize>, node: usize| {
            b_bar[(dof_y(node), cols.start)] = 1.0;
            b_bar[(dof_x(node), cols.start + 1)] = 1.0;
        };
        for (u, cols) in config.unbalance.iter().zip(&unbalance) {
            put_node(cols, u.node);
        }
        if let (Some(ext), Some(cols)) = (&config.external_force, &external) {
            put_node(cols, ext.node);
        }
        for (c, cols) in config.contacts.iter().zip(&contacts) {
            put_node(cols, c.node);
        }
        if let Some(g) = gravity {
            b_bar.set_column(g, &asm.gravity);
        }
        let layout = InputLayout {
            unbalance,
            gravity,
            external,
            contacts,
            n_inputs,
        };

        let minv_k = chol.solve(&asm.k);
        let minv_d = chol.solve(&asm.d);
        let minv_b = chol.solve(&b_bar);
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n)).fill_with_identity();
        a.view_mut((n, 0), (n, n)).copy_from(&(-minv_k));
        a.view_mut((n, n), (n, n)).copy_from(&(-minv_d));
        let mut b = DMatrix::zeros(2 * n, n_inputs);
        b.view_mut((n, 0), (n, n_inputs)).copy_from(&minv_b);
        Ok(Self {
            config,
            asm,
            a,
            b,
            b_bar,
            layout,
        })
    }

    /// The validated settings.
    pub fn config(&self) -> &RotorConfig {
        &self.config
    }

    /// Number of mechanical coordinates, 4 n_nodes.
    pub fn n_dof(&self) -> usize {
        self.asm.m.nrows()
    }

    /// Number of states, 2 n_dof.
    pub fn n_states(&self) -> usize {
        2 * self.n_dof()
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.config.n_nodes()
    }

    /// M (= M0 plus disks), eq. (A11).
    pub fn mass(&self) -> &DMatrix<f64> {
        &self.asm.m
    }

    /// K = K0 + k_b Π, eq. (A11).
    pub fn stiffness(&self) -> &DMatrix<f64> {
        &self.asm.k
    }

    /// D = α K0 + β M0 + d_b Π, eqs. (A2), (A11).
    pub fn damping(&self) -> &DMatrix<f64> {
        &self.asm.d
    }

    /// The free shaft's M0 and K0 (eq. A2), without bearings.
    pub fn free_shaft(&self) -> (&DMatrix<f64>, &DMatrix<f64>) {
        (&self.asm.m0, &self.asm.k0)
    }

    /// The gravity load vector (N) on the n_dof coordinates.
    pub fn gravity_load(&self) -> &DVector<f64> {
        &self.asm.gravity
    }

    /// A of eq. (13).
    pub fn state_matrix(&self) -> &DMatrix<f64> {
        &self.a
    }

    /// B of eq. (13), all inputs (see [`InputLayout`]).
    pub fn input_matrix(&self) -> &DMatrix<f64> {
        &self.b
    }

    /// The physical load columns B̄ on the n_dof coordinates (before M⁻¹).
    pub fn load_matrix(&self) -> &DMatrix<f64> {
        &self.b_bar
    }

    /// Where each input sits in u.
    pub fn input_layout(&self) -> &InputLayout {
        &self.layout
    }

    /// Index of the y displacement of a 1-based node in η.
    pub fn state_index_y(&self, node: usize) -> usize {
        dof_y(node)
    }

    /// Index of the x displacement of a 1-based node in η.
    pub fn state_index_x(&self, node: usize) -> usize {
        dof_x(node)
    }

    /// Displacement and velocity of a 1-based node from a state η.
    pub fn node_motion(&self, eta: &DVector<f64>, node: usize) -> NodeMotion {
        let n = self.n_dof();
        NodeMotion {
            y: eta[dof_y(node)],
            x: eta[dof_x(node)],
            vy: eta[n + dof_y(node)],
            vx: eta[n + dof_x(node)],
        }
    }

    /// Unbalance force (F_uy, F_ux) of unbalance `i` at speed Ω and angle φ
    /// (eq. 3).
    pub fn unbalance_force(&self, i: usize, omega: f64, phi: f64) -> [f64; 2] {
        let u = &self.config.unbalance[i];
        let amp = u.mass * u.eccentricity * omega * omega;
        let (s, c) = (phi + u.phase).sin_cos();
        [amp * s, amp * c]
    }

    /// Unbalance force (F_uy, F_ux) of unbalance `i` and its time derivative,
    /// at speed Ω, acceleration Ω̇ and angle φ (eq. 3 differentiated:
    /// d/dt [a sin φ, a cos φ] with a = m_u γ Ω², ȧ = 2 m_u γ Ω Ω̇).
    pub fn unbalance_force_and_rate(&self, i: usize, omega: f64, omega_dot: f64, phi: f64) -> ([f64; 2], [f64; 2]) {
        self.unbalance_force_and_rate_with(i, omega, omega_dot, phi, f64::sin_cos)
    }

    /// [`Rotor::unbalance_force_and_rate`] with a given sin/cos of the
    /// angle φ + phase (the truth sub-step's table `speed::sin_cos`).
    /// Always inlined, so that the truth's dispatched run of sub-steps
    /// compiles it for its own instruction set: as a call it ran as
    /// baseline x86-64 code (10 % of a perf profile of the 5 s run-up).
    /// The same operations (Rust does not contract a multiply and add), so
    /// the same bits.
    #[inline(always)]
    pub(crate) fn unbalance_force_and_rate_with(
        &self,
        i: usize,
        omega: f64,
        omega_dot: f64,
        phi: f64,
        sin_cos: impl Fn(f64) -> (f64, f64),
    ) -> ([f64; 2], [f64; 2]) {
        let u = &self.config.unbalance[i];
        let me = u.mass * u.eccentricity;
        let (s, c) = sin_cos(phi + u.phase);
        let a = me * omega * omega;
        let da = 2.0 * me * omega * omega_dot;
        ([a * s, a * c], [da * s + a * omega * c, da * c - a * omega * s])
    }

    /// The cubic Hermite interpolant of unbalance `i` over a step of length
    /// `h`, from (Ω, Ω̇, φ) at its start and end, as Taylor coefficients:
    /// `u(s) = value + c[0] s + c[1] s²/2 + c[2] s³/6`, the form that
    /// [`crate::discretize_polynomial`]'s Γ₁..Γ₃ multiply.
    pub fn unbalance_hermite(&self, i: usize, start: [f64; 3], end: [f64; 3], h: f64) -> UnbalanceHermite {
        let (f0, d0) = self.unbalance_force_and_rate(i, start[0], start[1], start[2]);
        let (f1, d1) = self.unbalance_force_and_rate(i, end[0], end[1], end[2]);
        hermite_from_ends((f0, d0), (f1, d1), h)
    }

    /// Contact forces of every plane at state η and speed Ω, with the
    /// configured k_s and μ.
    pub fn contact_forces(&self, eta: &DVector<f64>, omega: f64) -> Vec<ContactForce> {
        self.config
            .contacts
            .iter()
            .map(|c| contact_force(c, self.node_motion(eta, c.node), omega, c.stiffness_factor, c.friction))
            .collect()
    }

    /// Static deflection under gravity alone, K d = f_g (no contact).
    pub fn static_deflection(&self) -> Result<DVector<f64>, ModelError> {
        let chol = self.asm.k.clone().cholesky().ok_or(ModelError::NotPositiveDefinite {
            what: "stiffness matrix K (is the rotor supported?)",
        })?;
        Ok(chol.solve(&self.asm.gravity))
    }

    /// Kinetic and elastic energy ½ ḋᵀ M ḋ + ½ dᵀ K d of a state η, in J.
    pub fn mechanical_energy(&self, eta: &DVector<f64>) -> f64 {
        let n = self.n_dof();
        let d = eta.rows(0, n);
        let v = eta.rows(n, n);
        0.5 * (v.dot(&(&self.asm.m * v)) + d.dot(&(&self.asm.k * d)))
    }

    /// The input vector u at speed Ω, angle φ, external force and contact
    /// forces, in the order of [`InputLayout`].
    pub fn input_vector(&self, omega: f64, phi: f64, external: [f64; 2], contact: &[[f64; 2]]) -> DVector<f64> {
        let mut u = DVector::zeros(self.layout.n_inputs);
        for (i, cols) in self.layout.unbalance.iter().enumerate() {
            let f = self.unbalance_force(i, omega, phi);
            u[cols.start] = f[0];
            u[cols.start + 1] = f[1];
        }
        if let Some(g) = self.layout.gravity {
            u[g] = 1.0;
        }
        if let Some(cols) = &self.layout.external {
            u[cols.start] = external[0];
            u[cols.start + 1] = external[1];
        }
        for (cols, f) in self.layout.contacts.iter().zip(contact) {
            u[cols.start] = f[0];
            u[cols.start + 1] = f[1];
        }
        u
    }
}

/// The cubic Hermite interpolant over a step of length `h` from the force
/// and its rate at both ends (see [`Rotor::unbalance_hermite`]).
pub(crate) fn hermite_from_ends(start: ([f64; 2], [f64; 2]), end: ([f64; 2], [f64; 2]), h: f64) -> UnbalanceHermite {
    let ((f0, d0), (f1, d1)) = (start, end);
    let mut taylor = [[0.0; 2]; 3];
    for comp in 0..2 {
        let (a0, b0, a1, b1) = (f0[comp], d0[comp], f1[comp], d1[comp]);
        // p(s) = a0 + b0 s + c2 s² + c3 s³ with p(h) = a1, p'(h) = b1
        let c2 = (3.0 * (a1 - a0) / h - 2.0 * b0 - b1) / h;
        let c3 = (2.0 * (a0 - a1) / h + b0 + b1) / (h * h);
        taylor[0][comp] = b0;
        taylor[1][comp] = 2.0 * c2;
        taylor[2][comp] = 6.0 * c3;
    }
    UnbalanceHermite { value: f0, taylor }
}
