//! The paper's augmented process model (eqs. 17–30) on a `rotor-model`
//! rotor, with optional sub-steps.
//!
//! ```text
//! ζ = [η; k_s,1; μ_1; …; k_s,p; μ_p]                     (18), one pair per plane
//! sub-step j of h = t_s / N, t_j = k t_s + j h:
//!   F_c  = Θ F_c(y, x, ẏ, ẋ, Ω(t_j); k_s, μ)            (7), Θ and Γ from the current estimate (34)–(35)
//!   η   ← Φ_h η + Γ_h u(t_j) + Γ_h,c F_c                   (17) with N d ϱ = Γ_c F_c
//!   F_j  = ∂(sub-step)/∂ζ = blockdiag(Φ_h, I) + D_j E_Jᵀ   (20)–(22), Θ, Γ frozen
//!          D_j[:, (y, x, k_s, μ)] = [Γ_h,c ∂F_c/∂(y, x, k_s, μ); 0]   (23)–(30)
//! Λ_k = F_{N-1} ⋯ F_1 F_0                                  product of the sub-step Jacobians
//! ```
//!
//! With `N = 1` this is the paper's eq. (17)–(20) exactly, and the Jacobian
//! is declared as [`JacobianStructure::BasePlusColumns`] (base
//! `blockdiag(A_d, I)`, correction in the 4 columns of each plane). With
//! `N > 1` the product is dense ([`JacobianStructure::Dense`]). Runs of
//! sub-steps without contact are applied as one precomputed power of
//! `Φ_h`, so a sample without contact costs no matrix product. In contact
//! the product is formed in low-rank form, never as `N` dense products:
//!
//! ```text
//! Λ_{j+1} = Φ Λ_j + D_j R_j,   R_j = Λ_j[J, :]   (r = 4 rows per plane)
//! ⇒ Λ_N  = Φ^N + Σ_{j in contact} (Φ^{N-1-j} D_j) R_j
//!    R_j  = Φ^j[J, :] + Σ_{i < j in contact} (Φ^{j-1-i}[J, :] D_i) R_i
//! ```
//!
//! with the powers `Φ^l = blockdiag(Φ_h^l, I)` precomputed: `O(c n² r)` for
//! `c` contact sub-steps instead of `O(c n³)`, so a stabilised step costs a
//! small multiple of the paper's whatever `N` is. The chain of `N` dense
//! products is kept as the tests' reference.

use nalgebra::{DMatrix, DVector};
use rotor_model::contact::{NodeMotion, contact_force, contact_jacobian};
use rotor_model::fe::{dof_x, dof_y};
use rotor_model::{ContactPlane, Rotor, SpeedProfile, discretize_polynomial};

#[cfg(test)]
use crate::linalg::{DenseKernels, Faer, Op};
use crate::settings::{EstimatorSettings, InputHold};
use crate::{EkfError, JacobianStructure, ProcessModel};

/// The augmented rotor process model; see the module docs. Built by
/// [`crate::ContactForceEstimator::new`], or directly.
#[derive(Debug, Clone)]
pub struct RotorProcess {
    rotor: Rotor,
    planes: Vec<ContactPlane>,
    speed: SpeedProfile,
    n_dof: usize,
    n_eta: usize,
    n: usize,
    sample_time: f64,
    substeps: usize,
    h: f64,
    hold: InputHold,
    phi: DMatrix<f64>,
    gamma0: DMatrix<f64>,
    /// Γ_1..Γ_3 restricted to the unbalance columns (Hermite input only).
    gamma_hi: Vec<DMatrix<f64>>,
    unbalance_cols: Vec<usize>,
    gravity_col: Option<usize>,
    contact_cols: Vec<usize>,
    jac_columns: Vec<usize>,
    /// `blockdiag(Φ_h^l, I)` for l = 0 ..= N (`N > 1` only).
    powers: Vec<DMatrix<f64>>,
    base: DMatrix<f64>,
    // Cache of the last propagate, for `jacobian`.
    cache: Option<(u64, DVector<f64>)>,
    contact_at: Vec<bool>,
    d_pool: Vec<DMatrix<f64>>,
    // Scratch.
    u0: DVector<f64>,
    c_hi: Vec<DVector<f64>>,
    eta: DVector<f64>,
    eta_next: DVector<f64>,
    // Work space of the chain product, the tests' reference only.
    #[cfg_attr(not(test), allow(dead_code))]
    m: DMatrix<f64>,
    #[cfg_attr(not(test), allow(dead_code))]
    tmp: DMatrix<f64>,
    #[cfg_attr(not(test), allow(dead_code))]
    rows: DMatrix<f64>,
    /// Low-rank form of Λ (`N > 1`): the stacked rows `R_j = Λ_j[J, :]` of
    /// the contact sub-steps, the stacked `Φ^{N-1-j} D_j`, a `r × r`
    /// product, the contact sub-steps.
    lr_rows: DMatrix<f64>,
    lr_w: DMatrix<f64>,
    lr_small: DMatrix<f64>,
    contact_list: Vec<usize>,
    contact_substeps: u64,
}

impl RotorProcess {
    /// The process model of `rotor` with the sampling, sub-steps and input
    /// treatment of `settings`.
    ///
    /// # Errors
    /// [`EkfError::BadSetting`] for invalid settings or a rotor without
    /// contact planes; [`EkfError::Model`] if the discretisation fails.
    pub fn new(rotor: &Rotor, settings: &EstimatorSettings) -> Result<Self, EkfError> {
        settings.validate(rotor.n_nodes())?;
        let cfg = rotor.config();
        if cfg.contacts.is_empty() {
            return Err(EkfError::BadSetting {
                name: "rotor.contacts".into(),
                value: "[]".into(),
                reason: "at least one contact plane to estimate",
            });
        }
        let planes = cfg.contacts.clone();
        let n_dof = rotor.n_dof();
        let n_eta = rotor.n_states();
        let n = n_eta + 2 * planes.len();
        let substeps = settings.substeps;
        let h = settings.sample_time / substeps as f64;
        let layout = rotor.input_layout();
        let unbalance_cols: Vec<usize> = layout.unbalance.iter().flat_map(|r| r.clone()).collect();
        let degree = match settings.input_hold {
            InputHold::Zoh => 0,
            InputHold::CubicHermite => 3,
        };
        let (phi, gammas) = discretize_polynomial(rotor.state_matrix(), rotor.input_matrix(), h, degree)?;
        let gamma0 = gammas[0].clone();
        let gamma_hi: Vec<DMatrix<f64>> = gammas[1..]
            .iter()
            .map(|g| DMatrix::from_fn(n_eta, unbalance_cols.len(), |i, c| g[(i, unbalance_cols[c])]))
            .collect();
        let jac_columns: Vec<usize> = planes
            .iter()
            .enumerate()
            .flat_map(|(p, c)| [dof_y(c.node), dof_x(c.node), n_eta + 2 * p, n_eta + 2 * p + 1])
            .collect();
        let augment = |a: &DMatrix<f64>| {
            let mut big = DMatrix::identity(n, n);
            big.view_mut((0, 0), (n_eta, n_eta)).copy_from(a);
            big
        };
        let mut powers = Vec::new();
        let base = if substeps == 1 {
            augment(&phi)
        } else {
            let mut p = DMatrix::identity(n_eta, n_eta);
            powers.push(augment(&p));
            for _ in 0..substeps {
                p = &phi * &p;
                powers.push(augment(&p));
            }
            powers[substeps].clone()
        };
        let r = jac_columns.len();
        Ok(Self {
            rotor: rotor.clone(),
            speed: cfg.speed.clone(),
            n_dof,
            n_eta,
            n,
            sample_time: settings.sample_time,
            substeps,
            h,
            hold: settings.input_hold,
            u0: DVector::zeros(layout.n_inputs),
            c_hi: (0..3).map(|_| DVector::zeros(unbalance_cols.len())).collect(),
            gravity_col: layout.gravity,
            contact_cols: layout.contacts.iter().map(|c| c.start).collect(),
            unbalance_cols,
            phi,
            gamma0,
            gamma_hi,
            jac_columns,
            powers,
            base,
            cache: None,
            contact_at: vec![false; substeps],
            d_pool: (0..substeps).map(|_| DMatrix::zeros(n, r)).collect(),
            eta: DVector::zeros(n_eta),
            eta_next: DVector::zeros(n_eta),
            m: DMatrix::zeros(n, n),
            tmp: DMatrix::zeros(n, n),
            rows: DMatrix::zeros(r, n),
            lr_rows: DMatrix::zeros(r * substeps, n),
            lr_w: DMatrix::zeros(n, r * substeps),
            lr_small: DMatrix::zeros(r, r),
            contact_list: Vec::with_capacity(substeps),
            planes,
            contact_substeps: 0,
        })
    }

    /// Number of mechanical states `2 n_dof`; the parameters follow.
    pub fn n_mechanical(&self) -> usize {
        self.n_eta
    }

    /// State index of plane `p`'s `k_s` (μ is the next one).
    pub fn parameter_index(&self, plane: usize) -> usize {
        self.n_eta + 2 * plane
    }

    /// The contact planes.
    pub fn planes(&self) -> &[ContactPlane] {
        &self.planes
    }

    /// Sampling time `t_s`.
    pub fn sample_time(&self) -> f64 {
        self.sample_time
    }

    /// Time of step `k`: `k t_s`.
    pub fn time(&self, step: u64) -> f64 {
        step as f64 * self.sample_time
    }

    /// Shaft speed Ω at time `t` (the known input of eq. 43).
    pub fn omega(&self, t: f64) -> f64 {
        self.speed.omega(t)
    }

    /// Sub-steps in contact so far (summed over planes and calls of
    /// `propagate`).
    pub fn contact_substeps(&self) -> u64 {
        self.contact_substeps
    }

    /// Motion of a 1-based node in the augmented state `x`.
    pub fn node_motion(&self, x: &DVector<f64>, node: usize) -> NodeMotion {
        let n = self.n_dof;
        NodeMotion {
            y: x[dof_y(node)],
            x: x[dof_x(node)],
            vy: x[n + dof_y(node)],
            vx: x[n + dof_x(node)],
        }
    }

    /// Unbalance Taylor coefficients over `[t, t + h]`: `u0` gets the value
    /// at `t`, `c_hi` the coefficients of `s, s²/2, s³/6` of the cubic
    /// Hermite interpolant (zero for ZOH).
    fn set_unbalance(&mut self, t: f64) {
        let h = self.h;
        let cfg = self.rotor.config();
        let (w0, dw0, ph0) = (self.speed.omega(t), self.speed.omega_dot(t), self.speed.phi(t));
        let (w1, dw1, ph1) = (
            self.speed.omega(t + h),
            self.speed.omega_dot(t + h),
            self.speed.phi(t + h),
        );
        let m_u = self.unbalance_cols.len();
        for i in 0..cfg.unbalance.len() {
            let hu = self.rotor.unbalance_hermite(i, [w0, dw0, ph0], [w1, dw1, ph1], h);
            for comp in 0..2 {
                let col = 2 * i + comp;
                self.u0[self.unbalance_cols[col]] = hu.value[comp];
                if self.hold == InputHold::CubicHermite {
                    for (j, c) in hu.taylor.iter().enumerate() {
                        self.c_hi[j][col] = c[comp];
                    }
                }
            }
        }
        debug_assert!(m_u == 2 * cfg.unbalance.len());
    }

    fn run(&mut self, step: u64, x: &DVector<f64>) {
        let n_eta = self.n_eta;
        let t0 = self.time(step);
        self.eta.copy_from(&x.rows(0, n_eta));
        self.u0.fill(0.0);
        if let Some(g) = self.gravity_col {
            self.u0[g] = 1.0;
        }
        for j in 0..self.substeps {
            let t = t0 + j as f64 * self.h;
            let omega = self.speed.omega(t);
            self.set_unbalance(t);
            self.contact_at[j] = false;
            self.d_pool[j].fill(0.0);
            for p in 0..self.planes.len() {
                let plane = &self.planes[p];
                let node = plane.node;
                let n = self.n_dof;
                let motion = NodeMotion {
                    y: self.eta[dof_y(node)],
                    x: self.eta[dof_x(node)],
                    vy: self.eta[n + dof_y(node)],
                    vx: self.eta[n + dof_x(node)],
                };
                let (ks, mu) = (x[n_eta + 2 * p], x[n_eta + 2 * p + 1]);
                let f = contact_force(plane, motion, omega, ks, mu);
                let cc = self.contact_cols[p];
                self.u0[cc] = f.fy;
                self.u0[cc + 1] = f.fx;
                if f.in_contact {
                    self.contact_at[j] = true;
                    self.contact_substeps += 1;
                    let jf = contact_jacobian(plane.clearance, motion.y, motion.x, ks, mu, f.gamma, true);
                    let d = &mut self.d_pool[j];
                    for c in 0..4 {
                        for i in 0..n_eta {
                            d[(i, 4 * p + c)] = self.gamma0[(i, cc)] * jf[0][c] + self.gamma0[(i, cc + 1)] * jf[1][c];
                        }
                    }
                }
            }
            self.eta_next.gemv(1.0, &self.phi, &self.eta, 0.0);
            self.eta_next.gemv(1.0, &self.gamma0, &self.u0, 1.0);
            if self.hold == InputHold::CubicHermite {
                for (g, c) in self.gamma_hi.iter().zip(&self.c_hi) {
                    self.eta_next.gemv(1.0, g, c, 1.0);
                }
            }
            std::mem::swap(&mut self.eta, &mut self.eta_next);
        }
        self.cache = Some((step, x.clone()));
    }

    /// `m ← blockdiag(Φ_h^l, I) m`, or `m ← powers[l]` if `m` is still the
    /// identity.
    #[cfg(test)]
    fn apply_power(&mut self, l: usize, started: &mut bool) {
        if l == 0 {
            return;
        }
        if *started {
            Faer::gemm(&mut self.tmp, false, 1.0, &self.powers[l], Op::N, &self.m, Op::N);
            std::mem::swap(&mut self.m, &mut self.tmp);
        } else {
            self.m.copy_from(&self.powers[l]);
            *started = true;
        }
    }

    /// `values ← Λ_N` in the low-rank form of the module docs. The terms
    /// `(Φ^{N-1-j} D_j) R_j` are stacked, `W = [W_1 … W_c]` (`n × c r`) and
    /// `R = [R_1; …; R_c]` (`c r × n`), and added as one product `W R`.
    fn low_rank_product(&mut self, values: &mut DMatrix<f64>) {
        let n_sub = self.substeps;
        self.contact_list.clear();
        self.contact_list.extend((0..n_sub).filter(|&j| self.contact_at[j]));
        values.copy_from(&self.powers[n_sub]);
        let r = self.jac_columns.len();
        let c = self.contact_list.len();
        for a in 0..c {
            let j = self.contact_list[a];
            // R_j = Φ^j[J, :] + Σ_{i < j} (Φ^{j-1-i}[J, :] D_i) R_i
            for (row, &col) in self.jac_columns.iter().enumerate() {
                self.lr_rows.row_mut(a * r + row).copy_from(&self.powers[j].row(col));
            }
            for b in 0..a {
                let i = self.contact_list[b];
                let (power, d) = (&self.powers[j - 1 - i], &self.d_pool[i]);
                for (row, &col) in self.jac_columns.iter().enumerate() {
                    for k in 0..r {
                        self.lr_small[(row, k)] = power.row(col).dot(&d.column(k).transpose());
                    }
                }
                let (done, mut rest) = self.lr_rows.rows_range_pair_mut(0..a * r, a * r..(a + 1) * r);
                rest.gemm(1.0, &self.lr_small, &done.rows(b * r, r), 1.0);
            }
            // W_j = Φ^{N-1-j} D_j
            self.lr_w
                .columns_mut(a * r, r)
                .gemm(1.0, &self.powers[n_sub - 1 - j], &self.d_pool[j], 0.0);
        }
        if c == 0 {
            return;
        }
        let n = values.nrows();
        let ld = self.lr_rows.nrows();
        let dst = faer::MatMut::from_column_major_slice_mut(values.as_mut_slice(), n, n);
        let w = faer::MatRef::from_column_major_slice(&self.lr_w.as_slice()[..n * c * r], n, c * r);
        let rows = faer::MatRef::from_column_major_slice_with_stride(self.lr_rows.as_slice(), c * r, n, ld);
        faer::linalg::matmul::matmul(dst, faer::Accum::Add, w, rows, 1.0, faer::Par::Seq);
    }

    /// `values ← Λ_N` as the chain of dense products
    /// `(Φ + D_j E_Jᵀ) ⋯` (the reference of the tests).
    #[cfg(test)]
    fn chain_product(&mut self, values: &mut DMatrix<f64>) {
        let mut started = false;
        let mut pending = 0;
        for j in 0..self.substeps {
            if !self.contact_at[j] {
                pending += 1;
                continue;
            }
            self.apply_power(pending, &mut started);
            pending = 0;
            // m ← (Φ_aug + D_j E_Jᵀ) m = Φ_aug m + D_j m[J, :]
            if started {
                for (r, &col) in self.jac_columns.iter().enumerate() {
                    self.rows.row_mut(r).copy_from(&self.m.row(col));
                }
                Faer::gemm(&mut self.tmp, false, 1.0, &self.powers[1], Op::N, &self.m, Op::N);
            } else {
                self.rows.fill(0.0);
                for (r, &col) in self.jac_columns.iter().enumerate() {
                    self.rows[(r, col)] = 1.0;
                }
                self.tmp.copy_from(&self.powers[1]);
                started = true;
            }
            Faer::gemm(&mut self.tmp, true, 1.0, &self.d_pool[j], Op::N, &self.rows, Op::N);
            std::mem::swap(&mut self.m, &mut self.tmp);
        }
        self.apply_power(pending, &mut started);
        if started {
            values.copy_from(&self.m);
        } else {
            values.copy_from(&self.base);
        }
    }
}

impl ProcessModel for RotorProcess {
    fn state_dim(&self) -> usize {
        self.n
    }

    fn jacobian_structure(&self) -> JacobianStructure {
        if self.substeps == 1 {
            JacobianStructure::BasePlusColumns {
                base: self.base.clone(),
                columns: self.jac_columns.clone(),
            }
        } else {
            JacobianStructure::Dense
        }
    }

    fn propagate(&mut self, step: u64, x: &DVector<f64>, x_next: &mut DVector<f64>) {
        self.run(step, x);
        x_next.rows_mut(0, self.n_eta).copy_from(&self.eta);
        let n_eta = self.n_eta;
        x_next
            .rows_mut(n_eta, self.n - n_eta)
            .copy_from(&x.rows(n_eta, self.n - n_eta));
    }

    fn jacobian(&mut self, step: u64, x: &DVector<f64>, values: &mut DMatrix<f64>) {
        let cached = matches!(&self.cache, Some((s, cx)) if *s == step && cx == x);
        if !cached {
            let saved = self.contact_substeps;
            self.run(step, x);
            self.contact_substeps = saved;
        }
        if self.substeps == 1 {
            if self.contact_at[0] {
                values.copy_from(&self.d_pool[0]);
            }
            return;
        }
        self.low_rank_product(values);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotor_model::{TruthIntegrator, TruthSettings, presets};

    fn paper_rotor() -> Rotor {
        Rotor::new(presets::paper()).unwrap()
    }

    fn settings(substeps: usize, hold: InputHold) -> EstimatorSettings {
        EstimatorSettings {
            substeps,
            input_hold: hold,
            ..EstimatorSettings::stabilised()
        }
    }

    /// A truth state in firm contact (penetration > 50 µm), with the true
    /// k_s = 1, μ = 0.2 appended, and its sample index.
    fn contact_state(rotor: &Rotor) -> (u64, DVector<f64>) {
        let mut sim = TruthIntegrator::new(rotor, TruthSettings::default()).unwrap();
        let plane = &rotor.config().contacts[0];
        for k in 660..800u64 {
            sim.advance_to(k as f64 * 1e-3);
            let m = sim.node_motion(plane.node);
            if m.y.hypot(m.x) > plane.clearance + 50e-6 {
                let eta = sim.state();
                let mut x = DVector::zeros(eta.len() + 2);
                x.rows_mut(0, eta.len()).copy_from(&eta);
                x[eta.len()] = 1.0;
                x[eta.len() + 1] = 0.2;
                return (k, x);
            }
        }
        panic!("no firm contact in the run-up");
    }

    /// Eq. (17) written out with the rotor's own ZOH model and input vector.
    #[test]
    fn one_step_is_paper_eq_17() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        let mut process = RotorProcess::new(&rotor, &settings(1, InputHold::Zoh)).unwrap();
        let mut next = DVector::zeros(x.len());
        process.propagate(k, &x, &mut next);
        let n_eta = rotor.n_states();
        let eta = x.rows(0, n_eta).into_owned();
        let t = k as f64 * 1e-3;
        let speed = &rotor.config().speed;
        let (omega, phi) = (speed.omega(t), speed.phi(t));
        let plane = &rotor.config().contacts[0];
        let f = contact_force(plane, rotor.node_motion(&eta, plane.node), omega, 1.0, 0.2);
        assert!(f.in_contact);
        let u = rotor.input_vector(omega, phi, [0.0, 0.0], &[[f.fy, f.fx]]);
        let d = rotor.discretize(1e-3).unwrap();
        let want = &d.phi * &eta + &d.gamma * u;
        let got = next.rows(0, n_eta).into_owned();
        assert!(
            (&got - &want).norm() <= 1e-12 * want.norm(),
            "{:e}",
            (&got - &want).norm() / want.norm()
        );
        assert_eq!((next[n_eta], next[n_eta + 1]), (1.0, 0.2));
    }

    fn assembled_jacobian(process: &mut RotorProcess, k: u64, x: &DVector<f64>) -> DMatrix<f64> {
        let n = x.len();
        match process.jacobian_structure() {
            JacobianStructure::Dense => {
                let mut j = DMatrix::zeros(n, n);
                process.jacobian(k, x, &mut j);
                j
            }
            JacobianStructure::BasePlusColumns { base, columns } => {
                let mut d = DMatrix::zeros(n, columns.len());
                process.jacobian(k, x, &mut d);
                let mut j = base.clone();
                for (c, &col) in columns.iter().enumerate() {
                    let mut dst = j.column_mut(col);
                    dst += d.column(c);
                }
                j
            }
            JacobianStructure::BlockLowRank { base, rank } => {
                let mut v = DMatrix::zeros(n, 2 * rank);
                process.jacobian(k, x, &mut v);
                let mut j = DMatrix::zeros(n, n);
                crate::backend::assemble_block_low_rank(&base, &v, &mut j);
                j
            }
            JacobianStructure::SparseImplicit { .. } => unreachable!("RotorProcess declares no sparse step"),
        }
    }

    /// Worst relative column error of the analytic Jacobian against central
    /// differences of the whole sample map, asserting that the contact
    /// pattern does not change under the perturbations.
    fn fd_check(process: &mut RotorProcess, k: u64, x: &DVector<f64>) -> f64 {
        let n = x.len();
        let n_dof = process.n_mechanical() / 2;
        let mut next = DVector::zeros(n);
        let before = process.contact_substeps();
        process.propagate(k, x, &mut next);
        let contacts = process.contact_substeps() - before;
        assert!(contacts > 0);
        let jac = assembled_jacobian(process, k, x);
        let mut worst = 0.0f64;
        for col in 0..n {
            // Steps of 1e-10 m (rad) for displacements, and 1e-5 m/s
            // (rad/s) for rates: the map is linear in the rates except
            // through the later displacements, and the columns of the
            // rotation rates are small (|col| ~ 1e-2), so smaller steps
            // only add rounding noise (observed 2e-6 at 1e-7 m/s).
            let scale = if col < n_dof { 1e-3 } else { 1e2 };
            let delta = 1e-7 * scale;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[col] += delta;
            xm[col] -= delta;
            let (mut fp, mut fm) = (DVector::zeros(n), DVector::zeros(n));
            let c0 = process.contact_substeps();
            process.propagate(k, &xp, &mut fp);
            process.propagate(k, &xm, &mut fm);
            assert_eq!(process.contact_substeps() - c0, 2 * contacts, "contact pattern changed");
            let fd = (fp - fm) / (2.0 * delta);
            let an = jac.column(col);
            worst = worst.max((&fd - an).norm() / an.norm().max(1e-300));
        }
        worst
    }

    /// Central differences of the whole sample map (with the contact
    /// pattern unchanged by the perturbations) against the analytic
    /// Jacobian: the paper's single step, and the product of 20 sub-steps.
    #[test]
    fn jacobian_matches_finite_differences() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        for substeps in [1, 20] {
            let mut process = RotorProcess::new(&rotor, &settings(substeps, InputHold::CubicHermite)).unwrap();
            let worst = fd_check(&mut process, k, &x);
            println!("substeps {substeps}: worst relative column error {worst:e}");
            assert!(worst <= 1e-6, "substeps {substeps}: worst column error {worst:e}");
        }
    }

    /// The low-rank Λ of 20 sub-steps equals the chain of 20 dense
    /// products to rounding (1e-12 of the largest entry: both sum the same
    /// terms, in a different order).
    #[test]
    fn low_rank_product_equals_the_chain_of_products() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        let mut process = RotorProcess::new(&rotor, &settings(20, InputHold::CubicHermite)).unwrap();
        let n = x.len();
        let mut next = DVector::zeros(n);
        process.propagate(k, &x, &mut next);
        let in_contact = process.contact_at.iter().filter(|c| **c).count();
        assert!(in_contact >= 10, "{in_contact} contact sub-steps");
        let (mut fast, mut chain) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
        process.jacobian(k, &x, &mut fast);
        process.chain_product(&mut chain);
        let err = (&fast - &chain).amax() / chain.amax();
        assert!(err <= 1e-12, "relative difference {err:e}");
        assert!(
            (&fast - &process.base).amax() > 1e-3 * chain.amax(),
            "the contact terms matter"
        );
    }

    /// Two contact planes (here both at node 5, so their Jacobian columns
    /// for y5, x5 coincide and add): state 76, one (k_s, μ) pair per plane.
    #[test]
    fn two_planes_have_two_parameter_pairs_and_a_correct_jacobian() {
        let mut cfg = presets::paper();
        let mut second = cfg.contacts[0].clone();
        second.clearance = 1.6e-3;
        cfg.contacts.push(second);
        let rotor = Rotor::new(cfg).unwrap();
        let (k, x74) = contact_state(&paper_rotor());
        let mut x = DVector::zeros(76);
        x.rows_mut(0, 74).copy_from(&x74);
        x[74] = 0.5;
        x[75] = 0.1;
        // d5 = |(y5, x5)| exceeds both clearances.
        assert!(x[16].hypot(x[17]) > 1.6e-3 + 1e-6);
        for substeps in [1, 20] {
            let mut process = RotorProcess::new(&rotor, &settings(substeps, InputHold::CubicHermite)).unwrap();
            assert_eq!(process.state_dim(), 76);
            assert_eq!((process.parameter_index(0), process.parameter_index(1)), (72, 74));
            if let JacobianStructure::BasePlusColumns { columns, .. } = process.jacobian_structure() {
                assert_eq!(columns, vec![16, 17, 72, 73, 16, 17, 74, 75]);
            }
            let worst = fd_check(&mut process, k, &x);
            assert!(worst <= 1e-6, "substeps {substeps}: worst column error {worst:e}");
        }
    }

    /// Without contact the product of the sub-step Jacobians is A_d.
    #[test]
    fn jacobian_without_contact_is_a_d() {
        let rotor = paper_rotor();
        let mut process = RotorProcess::new(&rotor, &settings(20, InputHold::CubicHermite)).unwrap();
        let n = process.state_dim();
        let x = DVector::zeros(n);
        let mut next = DVector::zeros(n);
        process.propagate(3, &x, &mut next);
        let mut j = DMatrix::zeros(n, n);
        process.jacobian(3, &x, &mut j);
        let a_d = rotor.discretize(1e-3).unwrap().phi;
        let n_eta = rotor.n_states();
        let mut want = DMatrix::identity(n, n);
        want.view_mut((0, 0), (n_eta, n_eta)).copy_from(&a_d);
        let err = (&j - &want).norm() / want.norm();
        assert!(err <= 1e-10, "{err:e}");
    }

    /// Before the first contact, 20 Hermite sub-steps per 1 ms follow the
    /// truth integrator (10 µs) to the interpolation error of 50 µs steps;
    /// held (ZOH) sub-steps are much worse.
    #[test]
    fn substeps_before_contact_follow_the_truth_integrator() {
        let rotor = paper_rotor();
        let mut sim = TruthIntegrator::new(&rotor, TruthSettings::default()).unwrap();
        sim.advance_to(0.3);
        let truth = sim.state();
        let n_dof = rotor.n_dof();
        let mut errors = Vec::new();
        for hold in [InputHold::CubicHermite, InputHold::Zoh] {
            let mut process = RotorProcess::new(&rotor, &settings(20, hold)).unwrap();
            let n = process.state_dim();
            let mut x = DVector::zeros(n);
            let mut next = DVector::zeros(n);
            for k in 0..300 {
                process.propagate(k, &x, &mut next);
                std::mem::swap(&mut x, &mut next);
            }
            let d = x.rows(0, n_dof) - truth.rows(0, n_dof);
            errors.push(d.amax() / truth.rows(0, n_dof).amax());
        }
        println!(
            "relative error at 0.3 s: Hermite {:.2e}, ZOH {:.2e}",
            errors[0], errors[1]
        );
        assert!(errors[0] <= 1e-9, "Hermite sub-steps: {:e}", errors[0]);
        assert!(
            errors[1] >= 100.0 * errors[0],
            "ZOH {:e} vs Hermite {:e}",
            errors[1],
            errors[0]
        );
    }

    /// The reason for the sub-steps: in contact, the paper's single 1 ms
    /// step with the held contact force has a Jacobian with spectral radius
    /// above 1 (the model is unstable, READING.md), while the product of 20
    /// sub-steps of 50 µs is below 1.
    #[test]
    fn single_step_is_unstable_in_contact_substeps_are_not() {
        let rotor = paper_rotor();
        let (k, x) = contact_state(&rotor);
        let n_eta = rotor.n_states();
        let mut radius = Vec::new();
        for substeps in [1, 20] {
            let mut process = RotorProcess::new(&rotor, &settings(substeps, InputHold::Zoh)).unwrap();
            let n = process.state_dim();
            let mut next = DVector::zeros(n);
            process.propagate(k, &x, &mut next);
            let j = assembled_jacobian(&mut process, k, &x);
            // The mechanical block (the parameters have eigenvalue 1).
            let block = j.view((0, 0), (n_eta, n_eta)).into_owned();
            let r = block.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
            radius.push(r);
        }
        println!(
            "spectral radius in contact: 1 step {:.4}, 20 sub-steps {:.4}",
            radius[0], radius[1]
        );
        assert!(radius[0] > 1.0, "single step: spectral radius {}", radius[0]);
        assert!(radius[1] < 1.0, "20 sub-steps: spectral radius {}", radius[1]);
    }
}
