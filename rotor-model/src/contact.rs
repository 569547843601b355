//! Stator contact with dry friction (eqs. 5–8) and its Jacobian
//! (eqs. 22–30, generalised to any plane).
//!
//! ```text
//! d   = √(y² + x²)                               (6)
//! d_c = d − r0                                   (5)
//! Θ   = 1 if d_c ≥ 0 else 0
//! F_N = k_s 10⁹ d_c
//! F_c = Θ k_s 10⁹ d_c / d · [−y − Γ μ x,  −x + Γ μ y]   ((y, x) order, eq. 7)
//! Γ   = sgn(v)
//! v   = (x ẏ − y ẋ)/d + Ω r_r       geometric (default, docs/reading.md)
//! v   = −(y ẋ + x ẏ)/d + Ω r_r      the paper's literal eq. (8)
//! ```
//!
//! The normal part −F_N (y, x)/d points to the axis. The friction part is
//! −Γ μ F_N t with t = (x, −y)/d in (y, x) order, the counter-clockwise
//! tangent of the x–y plane, along which v is measured: friction opposes
//! the slip.

use crate::config::{ContactPlane, SlipVelocity};

/// Scale of the penalty stiffness: k̄ = k_s · 10⁹ N/m.
pub const STIFFNESS_SCALE: f64 = 1e9;

/// The contact force and the switching quantities at one plane.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Force on the rotor, y component, in N.
    pub fy: f64,
    /// Force on the rotor, x component, in N.
    pub fx: f64,
    /// Normal force F_N = k̄ d_c in N (0 without contact).
    pub normal: f64,
    /// Θ: true if d_c ≥ 0.
    pub in_contact: bool,
    /// Γ = sgn(v): +1, −1 or 0.
    pub gamma: f64,
    /// Radial displacement d in m.
    pub radial: f64,
    /// Slip velocity v in m/s.
    pub slip: f64,
}

/// The kinematic state of the contact node.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeMotion {
    /// Displacement y in m.
    pub y: f64,
    /// Displacement x in m.
    pub x: f64,
    /// Velocity ẏ in m/s.
    pub vy: f64,
    /// Velocity ẋ in m/s.
    pub vx: f64,
}

/// Sign with sgn(0) = 0.
fn sgn(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Slip velocity v of the chosen form (eq. 8 or the geometric form).
pub fn slip_velocity(form: SlipVelocity, m: NodeMotion, omega: f64, rotor_radius: f64) -> f64 {
    let d = m.y.hypot(m.x);
    let whirl = if d > 0.0 {
        match form {
            SlipVelocity::Geometric => (m.x * m.vy - m.y * m.vx) / d,
            SlipVelocity::Literal => -(m.y * m.vx + m.x * m.vy) / d,
        }
    } else {
        0.0
    };
    whirl + omega * rotor_radius
}

/// Contact force of eq. (7) at one plane, with the plane's geometry and the
/// given parameters `k_s` and `mu` (which the estimator replaces by its own).
pub fn contact_force(plane: &ContactPlane, m: NodeMotion, omega: f64, k_s: f64, mu: f64) -> ContactForce {
    let d = m.y.hypot(m.x);
    let dc = d - plane.clearance;
    let slip = slip_velocity(plane.slip_velocity, m, omega, plane.rotor_radius);
    let gamma = sgn(slip);
    if dc < 0.0 || d == 0.0 {
        return ContactForce {
            radial: d,
            slip,
            gamma,
            ..Default::default()
        };
    }
    let kbar = k_s * STIFFNESS_SCALE;
    let s = kbar * dc / d;
    ContactForce {
        fy: s * (-m.y - gamma * mu * m.x),
        fx: s * (-m.x + gamma * mu * m.y),
        normal: kbar * dc,
        in_contact: true,
        gamma,
        radial: d,
        slip,
    }
}

/// ∂(F_cy, F_cx)/∂(y, x, k_s, μ) with Θ and Γ frozen (eqs. 23–30). Row 0 is
/// F_cy, row 1 is F_cx. Zero when `in_contact` is false (eq. 22's Θ factor).
pub fn contact_jacobian(
    clearance: f64,
    y: f64,
    x: f64,
    k_s: f64,
    mu: f64,
    gamma: f64,
    in_contact: bool,
) -> [[f64; 4]; 2] {
    let d = y.hypot(x);
    if !in_contact || d == 0.0 {
        return [[0.0; 4]; 2];
    }
    let c = STIFFNESS_SCALE;
    let kbar = k_s * c;
    let s = 1.0 - clearance / d; // d_c / d
    let d3 = d * d * d;
    let ds_dy = clearance * y / d3;
    let ds_dx = clearance * x / d3;
    let gy = -y - gamma * mu * x; // F_cy = k̄ s gy
    let gx = -x + gamma * mu * y; // F_cx = k̄ s gx
    [
        [
            kbar * (ds_dy * gy - s),
            kbar * (ds_dx * gy - s * gamma * mu),
            c * s * gy,
            kbar * s * (-gamma * x),
        ],
        [
            kbar * (ds_dy * gx + s * gamma * mu),
            kbar * (ds_dx * gx - s),
            c * s * gx,
            kbar * s * (gamma * y),
        ],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane() -> ContactPlane {
        crate::presets::paper().contacts[0].clone()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let p = plane();
        for &(y, x, ks, mu) in &[
            (1.2e-3, 1.4e-3, 1.0, 0.2),
            (-1.7e-3, 0.3e-3, 2.5, 0.5),
            (0.1e-3, -1.9e-3, 0.7, 0.05),
        ] {
            let m = NodeMotion {
                y,
                x,
                vy: 0.01,
                vx: -0.02,
            };
            let f = contact_force(&p, m, 100.0, ks, mu);
            assert!(f.in_contact);
            let jac = contact_jacobian(p.clearance, y, x, ks, mu, f.gamma, true);
            let z = [y, x, ks, mu];
            let steps = [1e-9, 1e-9, 1e-6, 1e-6];
            for col in 0..4 {
                let eval = |delta: f64| {
                    let mut zz = z;
                    zz[col] += delta;
                    let mm = NodeMotion {
                        y: zz[0],
                        x: zz[1],
                        ..m
                    };
                    // frozen Γ: evaluate eq. (7) with the same sign
                    let d = zz[0].hypot(zz[1]);
                    let s = zz[2] * STIFFNESS_SCALE * (d - p.clearance) / d;
                    let _ = mm;
                    [
                        s * (-zz[0] - f.gamma * zz[3] * zz[1]),
                        s * (-zz[1] + f.gamma * zz[3] * zz[0]),
                    ]
                };
                let (fp, fm) = (eval(steps[col]), eval(-steps[col]));
                for row in 0..2 {
                    let fd = (fp[row] - fm[row]) / (2.0 * steps[col]);
                    let an = jac[row][col];
                    let scale = an.abs().max(1e-3 * jac[row].iter().fold(0.0f64, |a, v| a.max(v.abs())));
                    assert!(
                        (fd - an).abs() <= 1e-6 * scale,
                        "row {row} col {col}: fd {fd} analytic {an}"
                    );
                }
            }
        }
    }

    /// Eqs. (23)–(30) as printed, with ζ17 = y, ζ18 = x, ζ73 = k_s, ζ74 = μ.
    #[test]
    fn jacobian_equals_paper_eqs_23_to_30() {
        let r0 = 1.55e-3;
        let (y, x, ks, mu, g): (f64, f64, f64, f64, f64) = (1.3e-3, -1.1e-3, 1.3, 0.4, -1.0);
        let d = (y * y + x * x).sqrt();
        let d3 = d * d * d;
        let e9 = 1e9;
        let paper = [
            [
                -e9 * ks + r0 * e9 * x * ks * (x - g * y * mu) / d3,
                -e9 * g * ks * mu + r0 * e9 * y * ks * (g * y * mu - x) / d3,
                -e9 * y - e9 * g * x * mu + r0 * e9 * (y + g * x * mu) / d,
                -e9 * g * x * ks + r0 * e9 * g * x * ks / d,
            ],
            [
                e9 * g * ks * mu - r0 * e9 * x * ks * (g * x * mu + y) / d3,
                -e9 * ks + r0 * e9 * y * ks * (y + g * x * mu) / d3,
                -e9 * x + e9 * g * y * mu + r0 * e9 * (x - g * y * mu) / d,
                e9 * g * y * ks - r0 * e9 * g * y * ks / d,
            ],
        ];
        let ours = contact_jacobian(r0, y, x, ks, mu, g, true);
        for r in 0..2 {
            for c in 0..4 {
                let tol = 1e-12 * paper[r][c].abs().max(1.0);
                assert!(
                    (ours[r][c] - paper[r][c]).abs() <= tol,
                    "({r},{c}) {} vs {}",
                    ours[r][c],
                    paper[r][c]
                );
            }
        }
    }

    #[test]
    fn no_force_inside_clearance() {
        let p = plane();
        for k in 0..100 {
            let a = k as f64 * 0.0629;
            let r = p.clearance * (k as f64 / 100.0);
            let f = contact_force(
                &p,
                NodeMotion {
                    y: r * a.sin(),
                    x: r * a.cos(),
                    vy: 1.0,
                    vx: 1.0,
                },
                200.0,
                1.0,
                0.5,
            );
            assert!(!f.in_contact);
            assert_eq!((f.fy, f.fx, f.normal), (0.0, 0.0, 0.0));
        }
    }

    #[test]
    fn normal_points_to_axis_and_magnitude_is_exact() {
        let p = plane();
        for k in 0..36 {
            let a = k as f64 * std::f64::consts::PI / 18.0;
            let pen = 0.2e-3;
            let r = p.clearance + pen;
            let m = NodeMotion {
                y: r * a.sin(),
                x: r * a.cos(),
                vy: 0.0,
                vx: 0.0,
            };
            // no friction: purely radial, pointing inward
            let f0 = contact_force(&p, m, 100.0, 1.0, 0.0);
            let radial = (f0.fy * m.y + f0.fx * m.x) / r;
            assert!((radial + 1e9 * pen).abs() <= 1e-9 * 1e9 * pen, "radial {radial}");
            let tangential = f0.fy * m.x - f0.fx * m.y;
            assert!(tangential.abs() <= 1e-9 * 1e9 * pen * r);
            // with friction: |F| = k̄ (d − r0) √(1 + μ²)
            let mu = 0.37;
            let f = contact_force(&p, m, 100.0, 2.0, mu);
            let mag = f.fy.hypot(f.fx);
            let want = 2e9 * pen * (1.0 + mu * mu).sqrt();
            assert!((mag - want).abs() <= 1e-12 * want, "{mag} vs {want}");
            // the normal part still points inward
            assert!(f.fy * m.y + f.fx * m.x < 0.0);
        }
    }

    /// Friction opposes the slip velocity of the rotor surface at the contact
    /// point, for both senses of rotation and of whirl.
    #[test]
    fn friction_opposes_slip_in_both_rotation_senses() {
        let p = plane();
        let r = p.clearance + 0.1e-3;
        for &omega in &[200.0, -200.0, 0.0] {
            for &whirl in &[3.0, -3.0] {
                for k in 0..12 {
                    let a = k as f64 * std::f64::consts::FRAC_PI_6 + 0.1;
                    let (y, x) = (r * a.sin(), r * a.cos());
                    // node moving along the orbit with angular rate `whirl`
                    let (vy, vx) = (whirl * x, -whirl * y);
                    let m = NodeMotion { y, x, vy: vy * 1.0, vx };
                    let f = contact_force(&p, m, omega, 1.0, 0.3);
                    // slip velocity vector of the surface point, (y, x) order:
                    // centre velocity + Ω ẑ × r_r n̂, n̂ = (y, x)/d, ẑ × (x, y) = (−y, x)
                    let (ny, nx) = (y / r, x / r);
                    let sy = m.vy + omega * p.rotor_radius * nx;
                    let sx = m.vx - omega * p.rotor_radius * ny;
                    // tangential slip (remove the radial part)
                    let radial = sy * ny + sx * nx;
                    let (ty, tx) = (sy - radial * ny, sx - radial * nx);
                    // friction = total force minus its normal part
                    let fn_ = f.fy * ny + f.fx * nx;
                    let (fty, ftx) = (f.fy - fn_ * ny, f.fx - fn_ * nx);
                    let power = fty * ty + ftx * tx;
                    let slip = ty.hypot(tx);
                    if slip > 1e-9 {
                        assert!(power < 0.0, "Ω {omega} whirl {whirl}: friction does work {power}");
                        let ft = fty.hypot(ftx);
                        assert!((ft - 0.3 * f.normal).abs() <= 1e-9 * f.normal);
                    }
                }
            }
        }
    }

    #[test]
    fn literal_form_is_the_paper_eq_8() {
        let m = NodeMotion {
            y: 1e-3,
            x: 2e-3,
            vy: 0.3,
            vx: -0.1,
        };
        let d = (m.y * m.y + m.x * m.x).sqrt();
        let lit = slip_velocity(SlipVelocity::Literal, m, 10.0, 0.2);
        assert!((lit - (-(m.y * m.vx + m.x * m.vy) / d + 2.0)).abs() < 1e-15);
        let geo = slip_velocity(SlipVelocity::Geometric, m, 10.0, 0.2);
        assert!((geo - ((m.x * m.vy - m.y * m.vx) / d + 2.0)).abs() < 1e-15);
    }
}
