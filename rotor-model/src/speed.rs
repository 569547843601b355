//! Shaft speed Ω(t), its derivative and the exact angle φ(t) = ∫₀ᵗ Ω dτ;
//! and the truth integrator's cheap evaluations of them on its grid
//! ([`RunUpGrid`]) and of sin/cos of the shaft angle ([`sin_cos`]).
//!
//! ```text
//! run-up on the grid t_k = k h, k = b N + j (N = 256):
//!   expm1(−t_k/τ) = expm1(−t_bN/τ) + exp(−t_bN/τ) · expm1(−t_j/τ)
//!   exp(−t_k/τ)   = exp(−t_bN/τ)   + exp(−t_bN/τ) · expm1(−t_j/τ)
//!   (one expm1 and one exp per block of N sub-steps, a table of N values)
//! sin/cos of x, x = i q + r, q = 2π/256, |r| ≤ q/2:
//!   sin x = sin(i q) + (sin(i q) (cos r − 1) + cos(i q) sin r)
//!   cos x = cos(i q) + (cos(i q) (cos r − 1) − sin(i q) sin r)
//!   (a table of 256 pairs, Taylor polynomials of degree 7 and 6 in r)
//! ```
//!
//! Both are pure functions of their argument (the grid index k, the angle
//! x), so a run gives the same bits however it is split into calls,
//! snapshots and restores.

use std::sync::OnceLock;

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

/// Sub-steps per block of [`RunUpGrid`].
const BLOCK: u64 = 256;

/// The run-up's Ω, Ω̇ and φ at the grid points t_k = k h (see the module
/// docs), within a few ulp of [`SpeedProfile::omega_rate_phi`]`(k h)`
/// (measured in `tests::run_up_grid_agrees_with_the_exact_profile`): one
/// expm1 and one exp per 256 sub-steps instead of both at every sub-step.
#[derive(Debug, Clone)]
pub(crate) struct RunUpGrid {
    omega_final: f64,
    tau: f64,
    /// Ω_f / τ, rounded as in [`SpeedProfile::omega_dot`].
    rate: f64,
    h: f64,
    /// expm1(−(j h)/τ) for j in 0..N.
    table: Vec<f64>,
    /// The block whose start values `block_em1`, `block_exp` hold
    /// (`u64::MAX`: none yet).
    block: u64,
    block_em1: f64,
    block_exp: f64,
}

impl RunUpGrid {
    /// The grid of step `h` for a [`SpeedProfile::RunUp`], `None` for the
    /// other profiles (their exact functions are cheap or rare).
    pub(crate) fn new(profile: &SpeedProfile, h: f64) -> Option<Self> {
        let &SpeedProfile::RunUp { omega_final, tau } = profile else {
            return None;
        };
        Some(Self {
            omega_final,
            tau,
            rate: omega_final / tau,
            h,
            table: (0..BLOCK).map(|j| (-(j as f64 * h) / tau).exp_m1()).collect(),
            block: u64::MAX,
            block_em1: 0.0,
            block_exp: 0.0,
        })
    }

    /// expm1 and exp of −t/τ at the start of block `b`.
    fn block_start(&self, b: u64) -> (f64, f64) {
        let x = -((b * BLOCK) as f64 * self.h) / self.tau;
        (x.exp_m1(), x.exp())
    }

    /// (Ω, Ω̇, φ) at grid point k, keeping the block's start values for the
    /// next call.
    #[inline(always)]
    pub(crate) fn at(&mut self, k: u64) -> (f64, f64, f64) {
        let b = k / BLOCK;
        if b != self.block {
            (self.block_em1, self.block_exp) = self.block_start(b);
            self.block = b;
        }
        self.combine(k, self.block_em1, self.block_exp)
    }

    /// (Ω, Ω̇, φ) at grid point k without the cache: the same bits as
    /// [`RunUpGrid::at`].
    pub(crate) fn at_uncached(&self, k: u64) -> (f64, f64, f64) {
        let (em1, e) = self.block_start(k / BLOCK);
        self.combine(k, em1, e)
    }

    #[inline(always)]
    fn combine(&self, k: u64, block_em1: f64, block_exp: f64) -> (f64, f64, f64) {
        let d = self.table[(k % BLOCK) as usize];
        let em1 = block_em1 + block_exp * d;
        let e = block_exp + block_exp * d;
        let t = k as f64 * self.h;
        (
            self.omega_final * (-em1),
            self.rate * e,
            self.omega_final * (t + self.tau * em1),
        )
    }
}

/// Entries of the [`sin_cos`] table per turn.
const TURN: usize = 256;
/// 256 / 2π, to find the nearest table angle.
const TABLE_PER_RAD: f64 = TURN as f64 / std::f64::consts::TAU;
/// q = 2π/256 = π/128 in three parts (Cody–Waite): Q1 keeps the leading 29
/// bits of π, so i Q1 is exact for |i| < 2²⁴; Q2 the next 24 bits (exact
/// products as well); Q3 = the low part of π (π − fl(π)), rounded.
const Q1: f64 = f64::from_bits(std::f64::consts::PI.to_bits() & !0xFF_FFFF) / 128.0;
const Q2: f64 = (std::f64::consts::PI - f64::from_bits(std::f64::consts::PI.to_bits() & !0xFF_FFFF)) / 128.0;
const Q3: f64 = 1.224_646_799_147_353_2e-16 / 128.0;
/// Largest |x| of the table path: |i| ≤ 2¹⁸ · 256/2π < 2²⁴. Beyond, libm.
const TABLE_MAX: f64 = 262_144.0;
/// 1.5 · 2⁵²: adding it rounds to an integer (ties to even) for |v| < 2⁵¹.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// (sin, cos) of i q, i in 0..256.
fn table() -> &'static [[f64; 2]; TURN] {
    static TABLE: OnceLock<[[f64; 2]; TURN]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [[0.0; 2]; TURN];
        for (i, e) in t.iter_mut().enumerate() {
            // i q = i Q1 (exact) + c, c = i (Q2 + Q3) < 1e-8: sin and cos
            // of the exact angle to within libm's rounding
            let a = i as f64 * Q1;
            let c = i as f64 * Q2 + i as f64 * Q3;
            let (s, co) = a.sin_cos();
            let c2 = 0.5 * c * c;
            *e = [s + (c * co - c2 * s), co - (c * s + c2 * co)];
        }
        t
    })
}

/// sin x and cos x, within 1.2e-16 of libm's [`f64::sin_cos`] (measured in
/// `tests::sin_cos_agrees_with_libm`), for the unbalance angle of every
/// truth sub-step: a table of 256 angles and short polynomials, about a
/// third of the instructions of libm's. |x| > 2¹⁸ and non-finite x go to
/// libm.
/// Always inlined, like `Rotor::unbalance_force_and_rate_with`, which
/// calls it in the truth's sub-step.
#[inline(always)]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= TABLE_MAX {
        return x.sin_cos();
    }
    if x == 0.0 {
        // sin(±0) = ±0 (the table path would give +0 for both)
        return (x, 1.0);
    }
    let shifted = x * TABLE_PER_RAD + ROUND;
    let i = shifted - ROUND;
    // the low bits of the mantissa of `shifted` are i mod 2⁵¹
    let [si, ci] = table()[(shifted.to_bits() as usize) % TURN];
    let r = ((x - i * Q1) - i * Q2) - i * Q3;
    let r2 = r * r;
    // Taylor terms beyond these are below 2e-20 for |r| ≤ π/256
    let sin_r = r + r * r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 - r2 * (1.0 / 5040.0)));
    let cos_r_m1 = r2 * (-0.5 + r2 * (1.0 / 24.0 - r2 * (1.0 / 720.0)));
    (si + (si * cos_r_m1 + ci * sin_r), ci + (ci * cos_r_m1 - si * sin_r))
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

    /// ulp distance of two doubles of the same sign (0 for equal bits).
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    /// The table sin/cos against libm: 4 million angles over ±1,100 rad
    /// (a 5 s run-up turns 990 rad), the table points themselves and the
    /// midpoints between them (|r| = q/2, the polynomials' worst case),
    /// small angles, and the edges of the table path. Measured: max
    /// |Δ| 1.1e-16 (half an ulp of 1), at most 2 ulp of the value where
    /// |value| > 1e-3; asserted: 2.3e-16 = 2⁻⁵², one ulp of values in
    /// [0.5, 1), far below the rounding of the angle itself (ulp(990 rad) =
    /// 1.1e-13).
    #[test]
    fn sin_cos_agrees_with_libm() {
        let q = std::f64::consts::TAU / 256.0;
        let mut xs: Vec<f64> = (0..4_000_000u64)
            .map(|i| -1100.0 + i as f64 * 5.5e-4 + 1.3e-7)
            .collect();
        for i in -70_000i64..70_000 {
            xs.extend([i as f64 * q, (i as f64 + 0.5) * q, (i as f64 - 0.5) * q]);
        }
        for e in -300..3 {
            let t = 2f64.powi(e);
            xs.extend([t, -t, 3.0 * t]);
        }
        xs.extend([0.0, -0.0, 262_143.9, -262_143.9, 200_000.3]);
        let (mut max_abs, mut max_ulp) = (0.0f64, 0u64);
        for &x in &xs {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            for (v, v0) in [(s, s0), (c, c0)] {
                max_abs = max_abs.max((v - v0).abs());
                if v0.abs() > 1e-3 {
                    max_ulp = max_ulp.max(ulps(v, v0));
                }
            }
        }
        println!(
            "sin_cos vs libm over {} angles: max |Δ| {max_abs:.3e}, max {max_ulp} ulp",
            xs.len()
        );
        assert!(max_abs <= 2f64.powi(-52), "max |Δ| {max_abs:e}");
        assert!(max_ulp <= 4, "{max_ulp} ulp");
        // exact where it must be, and libm beyond the table path
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
        for x in [262_144.0, -1e6, 1e300, f64::INFINITY, f64::NAN] {
            let ((s, c), (s0, c0)) = (sin_cos(x), x.sin_cos());
            assert_eq!((s.to_bits(), c.to_bits()), (s0.to_bits(), c0.to_bits()), "{x}");
        }
    }

    /// The run-up on the grid of a 5 s run (10 µs, and an odd 37 µs)
    /// against the exact functions at t = k h, every sub-step. Measured at
    /// 10 µs: max |ΔΩ| / Ω_f 2.6e-16, max |ΔΩ̇| / (Ω_f/τ) 1.3e-16, max |Δφ|
    /// 2.3e-13 rad = 1.03 ε (|φ| + Ω_f τ) (φ(5 s) = 990 rad, whose ulp is
    /// 1.1e-13; the exact formula itself rounds φ and τ expm1(−t/τ) at this
    /// scale); asserted 1e-15, 1e-15 and 4 ε (|φ| + Ω_f τ): a few roundings,
    /// not growing with k. The first block is the exact computation, bit
    /// for bit; `at` and `at_uncached` agree bit for bit in any order of
    /// calls.
    #[test]
    fn run_up_grid_agrees_with_the_exact_profile() {
        let p = SpeedProfile::default();
        let &SpeedProfile::RunUp { omega_final, tau } = &p else {
            unreachable!()
        };
        for h in [1e-5, 3.7e-5] {
            let mut g = RunUpGrid::new(&p, h).unwrap();
            let n = (5.0 / h) as u64;
            let (mut dw, mut ddw, mut dphi, mut dphi_ulp) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            for k in 0..=n {
                let (w, rate, phi) = g.at(k);
                let (w0, rate0, phi0) = p.omega_rate_phi(k as f64 * h);
                if k < BLOCK {
                    assert_eq!((w.to_bits(), phi.to_bits()), (w0.to_bits(), phi0.to_bits()), "k {k}");
                }
                dw = dw.max((w - w0).abs() / omega_final);
                ddw = ddw.max((rate - rate0).abs() / (omega_final / tau));
                dphi = dphi.max((phi - phi0).abs());
                // in units of ε (|φ| + Ω_f τ): the rounding of φ and of the
                // τ expm1(−t/τ) term it adds
                dphi_ulp = dphi_ulp.max((phi - phi0).abs() / (f64::EPSILON * (phi0.abs() + omega_final * tau)));
            }
            println!(
                "h {h:e}: max |ΔΩ|/Ω_f {dw:.2e}, |ΔΩ̇|/(Ω_f/τ) {ddw:.2e}, |Δφ| {dphi:.2e} rad = {dphi_ulp:.2} ε (|φ| + Ω_f τ)"
            );
            assert!(
                dw <= 1e-15 && ddw <= 1e-15 && dphi_ulp <= 4.0,
                "{dw:e} {ddw:e} {dphi:e}"
            );
            // pure in k: a fresh grid, the uncached path and jumps give the same bits
            let mut jumpy = RunUpGrid::new(&p, h).unwrap();
            for k in [n, 3, 300_001, 255, 256, 257, n / 2, 0] {
                let bits = |v: (f64, f64, f64)| (v.0.to_bits(), v.1.to_bits(), v.2.to_bits());
                assert_eq!(bits(jumpy.at(k)), bits(g.at(k)));
                assert_eq!(bits(g.at_uncached(k)), bits(g.at(k)));
            }
        }
        assert!(RunUpGrid::new(&SpeedProfile::Constant { omega: 3.0 }, 1e-5).is_none());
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
