//! Shaft speed Ω(t), its derivative and the exact angle φ(t) = ∫₀ᵗ Ω dτ.

use crate::config::SpeedProfile;

impl SpeedProfile {
    /// Ω(t) in rad/s, t in s since the start of the run.
    pub fn omega(&self, t: f64) -> f64 {
        match self {
            Self::RunUp { omega_final, tau } => omega_final * (-(-t / tau).exp_m1()),
            Self::Constant { omega } => *omega,
            Self::Table { time, omega } => {
                let (i, s) = locate(time, t);
                match s {
                    Segment::Before => omega[0],
                    Segment::After => omega[omega.len() - 1],
                    Segment::Inside(w) => omega[i] + w * (omega[i + 1] - omega[i]),
                }
            }
        }
    }

    /// (Ω(t), dΩ/dt, φ(t)) at once, bit for bit the values of
    /// [`SpeedProfile::omega`], [`SpeedProfile::omega_dot`] and
    /// [`SpeedProfile::phi`]: the run-up's Ω and φ share one expm1(−t/τ).
    pub fn omega_rate_phi(&self, t: f64) -> (f64, f64, f64) {
        match self {
            Self::RunUp { omega_final, tau } => {
                let e = (-t / tau).exp_m1();
                (
                    omega_final * (-e),
                    omega_final / tau * (-t / tau).exp(),
                    omega_final * (t + tau * e),
                )
            }
            _ => (self.omega(t), self.omega_dot(t), self.phi(t)),
        }
    }

    /// dΩ/dt in rad/s² (one-sided at table corners: the right derivative).
    pub fn omega_dot(&self, t: f64) -> f64 {
        match self {
            Self::RunUp { omega_final, tau } => omega_final / tau * (-t / tau).exp(),
            Self::Constant { .. } => 0.0,
            Self::Table { time, omega } => match locate(time, t) {
                (i, Segment::Inside(_)) => (omega[i + 1] - omega[i]) / (time[i + 1] - time[i]),
                _ => 0.0,
            },
        }
    }

    /// φ(t) = ∫₀ᵗ Ω dτ in rad, exact for every profile.
    pub fn phi(&self, t: f64) -> f64 {
        match self {
            // Ω_f (t − τ (1 − e^(−t/τ))) = Ω_f (t + τ expm1(−t/τ))
            Self::RunUp { omega_final, tau } => omega_final * (t + tau * (-t / tau).exp_m1()),
            Self::Constant { omega } => omega * t,
            Self::Table { time, omega } => {
                // integral of the piecewise-linear, end-extended Ω from 0 to t
                let integral_to = |t: f64| -> f64 {
                    let n = time.len();
                    if t <= time[0] {
                        return omega[0] * (t - time[0]);
                    }
                    let mut acc = 0.0;
                    for i in 0..n - 1 {
                        let (t0, t1) = (time[i], time[i + 1]);
                        if t >= t1 {
                            acc += 0.5 * (omega[i] + omega[i + 1]) * (t1 - t0);
                        } else {
                            let w = omega[i] + (t - t0) / (t1 - t0) * (omega[i + 1] - omega[i]);
                            return acc + 0.5 * (omega[i] + w) * (t - t0);
                        }
                    }
                    acc + omega[n - 1] * (t - time[n - 1])
                };
                integral_to(t) - integral_to(0.0)
            }
        }
    }
}

enum Segment {
    Before,
    After,
    Inside(f64),
}

fn locate(time: &[f64], t: f64) -> (usize, Segment) {
    let n = time.len();
    if t < time[0] {
        return (0, Segment::Before);
    }
    if t >= time[n - 1] {
        return (n - 1, Segment::After);
    }
    let i = time.partition_point(|&ti| ti <= t) - 1;
    (i, Segment::Inside((t - time[i]) / (time[i + 1] - time[i])))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trapezoid(p: &SpeedProfile, t: f64, n: usize) -> f64 {
        let h = t / n as f64;
        (0..n)
            .map(|k| 0.5 * h * (p.omega(k as f64 * h) + p.omega((k + 1) as f64 * h)))
            .sum()
    }

    #[test]
    fn run_up_satisfies_eq_43() {
        let p = SpeedProfile::default();
        let (wf, tau) = (35.0 * 2.0 * std::f64::consts::PI, 0.5);
        for &t in &[0.0, 0.1, 0.67, 2.0, 5.0] {
            // τ Ω̇ + Ω = Ω_f
            assert!((tau * p.omega_dot(t) + p.omega(t) - wf).abs() < 1e-12 * wf);
            // φ matches a fine quadrature of Ω
            let q = trapezoid(&p, t, 200_000);
            assert!(
                (p.phi(t) - q).abs() <= 1e-8 * q.abs().max(1.0),
                "{t}: {} vs {q}",
                p.phi(t)
            );
        }
        assert_eq!(p.omega(0.0), 0.0);
        assert_eq!(p.phi(0.0), 0.0);
    }

    #[test]
    fn table_is_linear_and_phi_exact() {
        let p = SpeedProfile::Table {
            time: vec![0.0, 1.0, 3.0],
            omega: vec![0.0, 10.0, 10.0],
        };
        assert_eq!(p.omega(0.5), 5.0);
        assert_eq!(p.omega(4.0), 10.0);
        assert_eq!(p.omega_dot(0.5), 10.0);
        assert!((p.phi(1.0) - 5.0).abs() < 1e-14);
        assert!((p.phi(2.0) - 15.0).abs() < 1e-14);
        assert!((p.phi(4.0) - 35.0).abs() < 1e-14);
    }
}
