//! Key figures of a run: the estimation error of eqs. (44)–(45), the whirl
//! of the last second, the first contact.
//!
//! ```text
//! ∀ F_cx,k ≠ 0:  p_x,k = |F̂_cx,k − F_cx,k| / |F_cx,k| · 100 %      (44)
//! ∀ F_cy,k ≠ 0:  p_y,k = |F̂_cy,k − F_cy,k| / |F_cy,k| · 100 %      (45)
//! ```
//!
//! over every communication point k after t0 with a non-zero true force
//! component, and again over those with |F_c·,k| > 5000 N (Table 2's
//! starred rows). The mean and the median of each set are reported; the
//! median of an even count is the mean of the two middle values. A set
//! with no member gives `null` in `summary.json`.

use serde::Serialize;

/// The threshold of Table 2's second set, N.
pub const LARGE_FORCE: f64 = 5000.0;

/// Collects p_x,k and p_y,k (eqs. 44–45) over a run.
#[derive(Debug, Clone, Default)]
pub struct ForceErrors {
    px: Vec<f64>,
    py: Vec<f64>,
    px_large: Vec<f64>,
    py_large: Vec<f64>,
}

/// Mean and median of eqs. (44)–(45), in percent, over both sets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForceErrorSummary {
    /// Median of p_x,k over F_cx,k ≠ 0.
    pub median_px: Option<f64>,
    /// Median of p_y,k over F_cy,k ≠ 0.
    pub median_py: Option<f64>,
    /// Mean of p_x,k over F_cx,k ≠ 0.
    pub mean_px: Option<f64>,
    /// Mean of p_y,k over F_cy,k ≠ 0.
    pub mean_py: Option<f64>,
    /// Median of p_x,k over |F_cx,k| > 5000 N.
    pub median_px_5000: Option<f64>,
    /// Median of p_y,k over |F_cy,k| > 5000 N.
    pub median_py_5000: Option<f64>,
    /// Mean of p_x,k over |F_cx,k| > 5000 N.
    pub mean_px_5000: Option<f64>,
    /// Mean of p_y,k over |F_cy,k| > 5000 N.
    pub mean_py_5000: Option<f64>,
    /// Number of steps with F_cx,k ≠ 0.
    pub n_x: usize,
    /// Number of steps with F_cy,k ≠ 0.
    pub n_y: usize,
    /// Number of steps with |F_cx,k| > 5000 N.
    pub n_x_5000: usize,
    /// Number of steps with |F_cy,k| > 5000 N.
    pub n_y_5000: usize,
}

fn relative_error(estimate: f64, truth: f64) -> f64 {
    (estimate - truth).abs() / truth.abs() * 100.0
}

impl ForceErrors {
    /// Adds step k: the true force (F_cy, F_cx) and the estimate.
    pub fn push(&mut self, truth_y: f64, truth_x: f64, est_y: f64, est_x: f64) {
        if truth_x != 0.0 {
            let p = relative_error(est_x, truth_x);
            self.px.push(p);
            if truth_x.abs() > LARGE_FORCE {
                self.px_large.push(p);
            }
        }
        if truth_y != 0.0 {
            let p = relative_error(est_y, truth_y);
            self.py.push(p);
            if truth_y.abs() > LARGE_FORCE {
                self.py_large.push(p);
            }
        }
    }

    /// Means and medians.
    pub fn summary(&self) -> ForceErrorSummary {
        ForceErrorSummary {
            median_px: median(&self.px),
            median_py: median(&self.py),
            mean_px: mean(&self.px),
            mean_py: mean(&self.py),
            median_px_5000: median(&self.px_large),
            median_py_5000: median(&self.py_large),
            mean_px_5000: mean(&self.px_large),
            mean_py_5000: mean(&self.py_large),
            n_x: self.px.len(),
            n_y: self.py.len(),
            n_x_5000: self.px_large.len(),
            n_y_5000: self.py_large.len(),
        }
    }
}

/// The mean, or `None` for an empty set. A NaN (an estimate that is not
/// finite) makes the mean NaN, reported as `null`.
pub fn mean(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    m.is_finite().then_some(m)
}

/// The median (mean of the two middle values for an even count), or
/// `None` for an empty set; NaNs sort last.
pub fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let m = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    m.is_finite().then_some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_mean_of_small_sets() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0]), Some(3.0));
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(mean(&[1.0, 2.0, 6.0]), Some(3.0));
        assert_eq!(mean(&[1.0, f64::NAN]), None);
    }

    #[test]
    fn eqs_44_45_by_hand() {
        let mut e = ForceErrors::default();
        // Zero true force: excluded from both sets (eqs. 44–45 quantify ∀F ≠ 0).
        e.push(0.0, 0.0, 10.0, -3.0);
        // |F| = 1000: 10 % and 50 %, in the first set only.
        e.push(1000.0, -1000.0, 1100.0, -500.0);
        // |F| = 10 000: 1 % and 20 %, in both sets.
        e.push(-10_000.0, 10_000.0, -10_100.0, 8_000.0);
        // Exactly 5000 N is not "> 5000".
        e.push(5000.0, 5000.0, 5000.0, 5000.0);
        let s = e.summary();
        assert_eq!((s.n_x, s.n_y, s.n_x_5000, s.n_y_5000), (3, 3, 1, 1));
        assert_eq!(s.median_py, Some(1.0));
        assert_eq!(s.median_px, Some(20.0));
        assert!((s.mean_py.unwrap() - 11.0 / 3.0).abs() < 1e-12);
        assert!((s.mean_px.unwrap() - 70.0 / 3.0).abs() < 1e-12);
        assert!((s.median_py_5000.unwrap() - 1.0).abs() < 1e-12);
        assert!((s.mean_px_5000.unwrap() - 20.0).abs() < 1e-12);
    }

    #[test]
    fn no_contact_gives_no_figures() {
        let mut e = ForceErrors::default();
        e.push(0.0, 0.0, 0.0, 0.0);
        let s = e.summary();
        assert_eq!(s.median_px, None);
        assert_eq!(s.mean_py_5000, None);
        assert_eq!(s.n_y, 0);
    }
}
