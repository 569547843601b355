//! Whirl classification of a run (Section 4, Figures 3a and 5a): from the
//! unwrapped orbit angle φ* of the contact node and the contact indicator Θ,
//! sampled over a window (the paper's scenarios use the last second).
//!
//! ```text
//! rate     = (φ*(t_end) − φ*(t_start)) / (t_end − t_start)
//! fraction = share of samples with Θ = 1
//! whirl    = none      if fraction = 0 (no rub in the window)
//!            forward   if rate has the sign of Ω (the unbalance's sense)
//!            backward  otherwise
//! rub      = none | partial (0 < fraction < 0.95) | full annular (fraction ≥ 0.95)
//! ```

use serde::{Deserialize, Serialize};

/// Contact fraction from which a rub counts as full annular.
pub const FULL_ANNULAR_FRACTION: f64 = 0.95;

/// Whirl direction of a rubbing rotor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Whirl {
    /// No contact in the window.
    None,
    /// The orbit turns with the shaft.
    Forward,
    /// The orbit turns against the shaft.
    Backward,
}

impl Whirl {
    /// "none", "forward" or "backward".
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Forward => "forward",
            Self::Backward => "backward",
        }
    }
}

/// Kind of rub in the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rub {
    /// No contact.
    None,
    /// Intermittent contact.
    Partial,
    /// Contact in at least [`FULL_ANNULAR_FRACTION`] of the samples.
    FullAnnular,
}

/// The classification of one window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WhirlSummary {
    /// Direction.
    pub whirl: Whirl,
    /// Kind of rub.
    pub rub: Rub,
    /// Mean orbit angular rate dφ*/dt in rad/s.
    pub rate: f64,
    /// Share of samples in contact.
    pub contact_fraction: f64,
    /// Number of samples.
    pub samples: usize,
}

/// Accumulates samples (t, φ*, Θ) from a start time on and classifies them.
#[derive(Debug, Clone)]
pub struct WhirlWindow {
    start: f64,
    first: Option<(f64, f64)>,
    last: Option<(f64, f64)>,
    samples: usize,
    contact: usize,
    omega_sign: f64,
}

impl WhirlWindow {
    /// A window that takes samples at t ≥ `start`. `omega_sign` is the sign of
    /// the shaft speed (+1 for the paper's counter-clockwise rotation).
    pub fn new(start: f64, omega_sign: f64) -> Self {
        Self {
            start,
            first: None,
            last: None,
            samples: 0,
            contact: 0,
            omega_sign: if omega_sign < 0.0 { -1.0 } else { 1.0 },
        }
    }

    /// Adds a sample; samples before the start are ignored.
    pub fn push(&mut self, t: f64, whirl_angle: f64, in_contact: bool) {
        if t < self.start {
            return;
        }
        if self.first.is_none() {
            self.first = Some((t, whirl_angle));
        }
        self.last = Some((t, whirl_angle));
        self.samples += 1;
        if in_contact {
            self.contact += 1;
        }
    }

    /// The classification, or `None` with fewer than two samples.
    pub fn summary(&self) -> Option<WhirlSummary> {
        let ((t0, a0), (t1, a1)) = (self.first?, self.last?);
        if self.samples < 2 || t1 <= t0 {
            return None;
        }
        let rate = (a1 - a0) / (t1 - t0);
        let fraction = self.contact as f64 / self.samples as f64;
        let whirl = if self.contact == 0 {
            Whirl::None
        } else if rate * self.omega_sign > 0.0 {
            Whirl::Forward
        } else {
            Whirl::Backward
        };
        let rub = if self.contact == 0 {
            Rub::None
        } else if fraction >= FULL_ANNULAR_FRACTION {
            Rub::FullAnnular
        } else {
            Rub::Partial
        };
        Some(WhirlSummary {
            whirl,
            rub,
            rate,
            contact_fraction: fraction,
            samples: self.samples,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(rate: f64, contact_every: usize) -> WhirlSummary {
        let mut w = WhirlWindow::new(4.0, 1.0);
        for i in 0..=2000 {
            let t = 3.0 + i as f64 * 1e-3;
            w.push(t, rate * t, contact_every > 0 && i % contact_every == 0);
        }
        w.summary().unwrap()
    }

    #[test]
    fn classifies_direction_and_rub() {
        let f = window(200.0, 1);
        assert_eq!((f.whirl, f.rub), (Whirl::Forward, Rub::FullAnnular));
        assert!((f.rate - 200.0).abs() < 1e-9);
        assert_eq!(f.samples, 1001);
        let b = window(-800.0, 3);
        assert_eq!((b.whirl, b.rub), (Whirl::Backward, Rub::Partial));
        let n = window(220.0, 0);
        assert_eq!((n.whirl, n.rub, n.contact_fraction), (Whirl::None, Rub::None, 0.0));
        // reversed shaft: a decreasing angle is then forward
        let mut w = WhirlWindow::new(0.0, -1.0);
        w.push(0.0, 0.0, true);
        w.push(1.0, -5.0, true);
        assert_eq!(w.summary().unwrap().whirl, Whirl::Forward);
        assert!(WhirlWindow::new(0.0, 1.0).summary().is_none());
    }
}
