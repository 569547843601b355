//! Finite-element matrices of the shaft (Appendix A, eqs. A1–A11).
//!
//! DOF ordering of eq. (2): node i (1-based) owns the coordinates
//! `4(i−1) + [0, 1, 2, 3]` = [y_i, x_i, θy_i, θx_i]. With this ordering the
//! element matrices of eqs. (A4)–(A5) are consistent with θy = dx/dz and
//! θx = −dy/dz.

use nalgebra::{DMatrix, DVector, SMatrix};

use crate::config::{Gravity, RotorConfig};

/// DOFs per node: [y, x, θy, θx].
pub const DOF_PER_NODE: usize = 4;

/// Index of the y coordinate of a 1-based node.
pub fn dof_y(node: usize) -> usize {
    DOF_PER_NODE * (node - 1)
}

/// Index of the x coordinate of a 1-based node.
pub fn dof_x(node: usize) -> usize {
    DOF_PER_NODE * (node - 1) + 1
}

/// Consistent mass matrix M_i of one element, eq. (A4).
pub fn element_mass(rho: f64, area: f64, l: f64) -> SMatrix<f64, 8, 8> {
    let l2 = l * l;
    #[rustfmt::skip]
    let m = SMatrix::<f64, 8, 8>::from_row_slice(&[
        156.0,     0.0,      0.0,      -22.0 * l, 54.0,      0.0,      0.0,      13.0 * l,
        0.0,       156.0,    22.0 * l,  0.0,      0.0,       54.0,    -13.0 * l,  0.0,
        0.0,       22.0 * l, 4.0 * l2,  0.0,      0.0,       13.0 * l, -3.0 * l2, 0.0,
        -22.0 * l, 0.0,      0.0,       4.0 * l2, -13.0 * l, 0.0,      0.0,      -3.0 * l2,
        54.0,      0.0,      0.0,      -13.0 * l, 156.0,     0.0,      0.0,      22.0 * l,
        0.0,       54.0,     13.0 * l,  0.0,      0.0,       156.0,   -22.0 * l,  0.0,
        0.0,      -13.0 * l, -3.0 * l2, 0.0,      0.0,      -22.0 * l, 4.0 * l2,  0.0,
        13.0 * l,  0.0,      0.0,      -3.0 * l2, 22.0 * l,  0.0,      0.0,       4.0 * l2,
    ]);
    m * (rho * area * l / 420.0)
}

/// Stiffness matrix K_i of one element, eq. (A5).
pub fn element_stiffness(e: f64, j: f64, l: f64) -> SMatrix<f64, 8, 8> {
    let l2 = l * l;
    #[rustfmt::skip]
    let k = SMatrix::<f64, 8, 8>::from_row_slice(&[
        12.0,     0.0,     0.0,     -6.0 * l, -12.0,    0.0,     0.0,     -6.0 * l,
        0.0,      12.0,    6.0 * l,  0.0,     0.0,     -12.0,    6.0 * l,  0.0,
        0.0,      6.0 * l, 4.0 * l2, 0.0,     0.0,     -6.0 * l, 2.0 * l2, 0.0,
        -6.0 * l, 0.0,     0.0,      4.0 * l2, 6.0 * l, 0.0,     0.0,      2.0 * l2,
        -12.0,    0.0,     0.0,      6.0 * l, 12.0,     0.0,     0.0,      6.0 * l,
        0.0,     -12.0,   -6.0 * l,  0.0,     0.0,      12.0,   -6.0 * l,  0.0,
        0.0,      6.0 * l, 2.0 * l2, 0.0,     0.0,     -6.0 * l, 4.0 * l2, 0.0,
        -6.0 * l, 0.0,     0.0,      2.0 * l2, 6.0 * l, 0.0,     0.0,      4.0 * l2,
    ]);
    k * (e * j / (l2 * l))
}

/// Consistent load vector of a uniform load w (N/m) in +y over one element:
/// w l [1/2, 0, 0, −l/12, 1/2, 0, 0, l/12] (θx = −dy/dz).
fn element_uniform_y_load(w: f64, l: f64) -> [f64; 8] {
    [
        w * l / 2.0,
        0.0,
        0.0,
        -w * l * l / 12.0,
        w * l / 2.0,
        0.0,
        0.0,
        w * l * l / 12.0,
    ]
}

/// Assembled matrices: M0, K0 of the free shaft (eq. A2, the sum over
/// elements equivalent to T_Aᵀ M̄ T_A), and M, D, K with the bearings
/// (eq. A11) and disks.
#[derive(Debug, Clone)]
pub struct Assembled {
    /// Shaft mass matrix M0 (with disks).
    pub m0: DMatrix<f64>,
    /// Shaft stiffness matrix K0 (free–free).
    pub k0: DMatrix<f64>,
    /// M = M0.
    pub m: DMatrix<f64>,
    /// D = α K0 + β M0 + d_b Π.
    pub d: DMatrix<f64>,
    /// K = K0 + k_b Π.
    pub k: DMatrix<f64>,
    /// Gravity load vector in N (zero if no gravity).
    pub gravity: DVector<f64>,
}

/// Assembles M0 and K0 by the connectivity of eqs. (A6)–(A7): element i maps
/// to the DOFs of nodes i and i+1.
pub fn assemble(cfg: &RotorConfig) -> Assembled {
    let n = cfg.n_nodes() * DOF_PER_NODE;
    let mut m0 = DMatrix::zeros(n, n);
    let mut k0 = DMatrix::zeros(n, n);
    let mut gravity = DVector::zeros(n);
    for (i, e) in cfg.elements.iter().enumerate() {
        let me = element_mass(e.density, e.area, e.length);
        let ke = element_stiffness(e.youngs_modulus, e.second_moment, e.length);
        let base = DOF_PER_NODE * i;
        for r in 0..8 {
            for c in 0..8 {
                m0[(base + r, base + c)] += me[(r, c)];
                k0[(base + r, base + c)] += ke[(r, c)];
            }
        }
        if let Some(Gravity::Consistent { g }) = cfg.gravity {
            let load = element_uniform_y_load(e.density * e.area * g, e.length);
            for (r, v) in load.iter().enumerate() {
                gravity[base + r] += v;
            }
        }
    }
    for disk in &cfg.disks {
        let y = dof_y(disk.node);
        m0[(y, y)] += disk.mass;
        m0[(y + 1, y + 1)] += disk.mass;
        m0[(y + 2, y + 2)] += disk.diametral_inertia;
        m0[(y + 3, y + 3)] += disk.diametral_inertia;
    }
    match cfg.gravity {
        Some(Gravity::Lumped { mass, g }) => {
            // eq. (4): B̄_g = 1/n_nodes [1 0 0 0 1 0 0 0 ...]ᵀ, G = m g.
            let per_node = mass * g / cfg.n_nodes() as f64;
            for node in 1..=cfg.n_nodes() {
                gravity[dof_y(node)] += per_node;
            }
        }
        Some(Gravity::Consistent { g }) => {
            for disk in &cfg.disks {
                gravity[dof_y(disk.node)] += disk.mass * g;
            }
        }
        None => {}
    }
    let mut d = &k0 * cfg.rayleigh.alpha + &m0 * cfg.rayleigh.beta;
    let mut k = k0.clone();
    for b in &cfg.bearings {
        for dof in [dof_y(b.node), dof_x(b.node)] {
            k[(dof, dof)] += b.stiffness;
            d[(dof, dof)] += b.damping;
        }
    }
    Assembled {
        m: m0.clone(),
        m0,
        k0,
        d,
        k,
        gravity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's 8×8 matrices equal the textbook in-plane Hermite matrices
    /// mapped to (y, θx = −y') and (x, θy = x').
    #[test]
    fn element_matrices_match_hermite_planes() {
        let (rho, a, l, e, j) = (7850.0, 0.01, 0.3, 2e11, 1e-5);
        let hm = |l: f64| {
            SMatrix::<f64, 4, 4>::from_row_slice(&[
                156.0,
                22.0 * l,
                54.0,
                -13.0 * l,
                22.0 * l,
                4.0 * l * l,
                13.0 * l,
                -3.0 * l * l,
                54.0,
                13.0 * l,
                156.0,
                -22.0 * l,
                -13.0 * l,
                -3.0 * l * l,
                -22.0 * l,
                4.0 * l * l,
            ]) * (rho * a * l / 420.0)
        };
        let hk = |l: f64| {
            SMatrix::<f64, 4, 4>::from_row_slice(&[
                12.0,
                6.0 * l,
                -12.0,
                6.0 * l,
                6.0 * l,
                4.0 * l * l,
                -6.0 * l,
                2.0 * l * l,
                -12.0,
                -6.0 * l,
                12.0,
                -6.0 * l,
                6.0 * l,
                2.0 * l * l,
                -6.0 * l,
                4.0 * l * l,
            ]) * (e * j / l.powi(3))
        };
        let me = element_mass(rho, a, l);
        let ke = element_stiffness(e, j, l);
        // x-plane: (x_l, θy_l, x_r, θy_r) = indices (1, 2, 5, 6), slope sign +1.
        // y-plane: (y_l, θx_l, y_r, θx_r) = indices (0, 3, 4, 7), slope sign −1.
        for (idx, sign) in [([1usize, 2, 5, 6], 1.0), ([0usize, 3, 4, 7], -1.0)] {
            let s = [1.0, sign, 1.0, sign];
            for r in 0..4 {
                for c in 0..4 {
                    let want_m = hm(l)[(r, c)] * s[r] * s[c];
                    let want_k = hk(l)[(r, c)] * s[r] * s[c];
                    assert!((me[(idx[r], idx[c])] - want_m).abs() <= 1e-12 * want_m.abs().max(1.0));
                    assert!((ke[(idx[r], idx[c])] - want_k).abs() <= 1e-9 * want_k.abs().max(1.0));
                }
            }
        }
        // and the two planes do not couple
        for r in [0usize, 3, 4, 7] {
            for c in [1usize, 2, 5, 6] {
                assert_eq!(me[(r, c)], 0.0);
                assert_eq!(ke[(r, c)], 0.0);
            }
        }
    }
}
