//! Offline use: run the estimator over a CSV of measurements and write the
//! estimates as CSV.
//!
//! Input: a header `time,<channels>` (for the default sensors
//! `time,y2,x2,y8,x8`), then one row per sample, times in s on the grid
//! `k t_s` (k >= 1) and strictly increasing. Empty lines and lines starting
//! with `#` are ignored. A missing or unknown column, a wrong number of
//! fields, a field that is not a finite number, a time that does not
//! increase or is off the grid: each is an [`EkfError::Csv`] with the
//! 1-based line number. A gap in the times (a missing sample) is bridged
//! by predictions without update.

use std::fmt::Write as _;

use crate::estimator::{ContactEstimate, ContactForceEstimator};
use crate::{Backend, EkfError, StepStatus};

/// One measurement row.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasurementRecord {
    /// 1-based line in the file.
    pub line: usize,
    /// Time in s.
    pub time: f64,
    /// Values in the order of the channels.
    pub values: Vec<f64>,
}

/// One estimate row.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateRecord {
    /// Time in s.
    pub time: f64,
    /// Outcome of the step.
    pub status: StepStatus,
    /// Estimates at each contact plane.
    pub contacts: Vec<ContactEstimate>,
}

fn csv_err(line: usize, reason: impl Into<String>) -> EkfError {
    EkfError::Csv {
        line,
        reason: reason.into(),
    }
}

/// Parses measurement CSV text with the columns `time` and `channels`.
///
/// # Errors
/// [`EkfError::Csv`] with the line number; see the module docs.
pub fn parse_measurements(text: &str, channels: &[String]) -> Result<Vec<MeasurementRecord>, EkfError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((hline, header)) = lines.next() else {
        return Err(csv_err(1, "empty file: no header"));
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut want = vec!["time".to_string()];
    want.extend(channels.iter().cloned());
    for w in &want {
        if !names.iter().any(|n| n == w) {
            return Err(csv_err(
                hline,
                format!("missing column `{w}` (expected {})", want.join(",")),
            ));
        }
    }
    for n in &names {
        if !want.iter().any(|w| w == n) {
            return Err(csv_err(
                hline,
                format!("unknown column `{n}` (expected {})", want.join(",")),
            ));
        }
    }
    if names.len() != want.len() {
        return Err(csv_err(hline, format!("repeated column (expected {})", want.join(","))));
    }
    let position: Vec<usize> = want
        .iter()
        .map(|w| names.iter().position(|n| n == w).expect("checked above"))
        .collect();
    let mut out: Vec<MeasurementRecord> = Vec::new();
    for (line, row) in lines {
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(csv_err(
                line,
                format!("{} fields, expected {}", fields.len(), names.len()),
            ));
        }
        let mut values = Vec::with_capacity(want.len());
        for (k, &pos) in position.iter().enumerate() {
            let text = fields[pos];
            let v: f64 = text
                .parse()
                .map_err(|_| csv_err(line, format!("`{text}` in column `{}` is not a number", want[k])))?;
            if !v.is_finite() {
                return Err(csv_err(line, format!("`{text}` in column `{}` is not finite", want[k])));
            }
            values.push(v);
        }
        let time = values.remove(0);
        if let Some(prev) = out.last()
            && time <= prev.time
        {
            return Err(csv_err(
                line,
                format!(
                    "time {time} does not increase (previous {} on line {})",
                    prev.time, prev.line
                ),
            ));
        }
        out.push(MeasurementRecord { line, time, values });
    }
    Ok(out)
}

impl<B: Backend> ContactForceEstimator<B> {
    /// Runs the estimator over `records` (from [`parse_measurements`]),
    /// starting from its current state. Gaps are bridged by predictions.
    ///
    /// # Errors
    /// [`EkfError::Csv`] for a time that is not on the grid `k t_s` or not
    /// after the current time. The rows before the bad one have been
    /// processed by then; parse and check a whole file with
    /// [`parse_measurements`] first to reject it as a unit.
    pub fn run_offline(&mut self, records: &[MeasurementRecord]) -> Result<Vec<EstimateRecord>, EkfError> {
        let ts = self.settings().sample_time;
        let mut out = Vec::with_capacity(records.len());
        for r in records {
            let k = (r.time / ts).round();
            if (r.time - k * ts).abs() > 1e-6 * ts {
                return Err(csv_err(
                    r.line,
                    format!("time {} is not on the sampling grid k·{ts} s", r.time),
                ));
            }
            let k = k as u64;
            let now = self.filter().step_index();
            if k <= now {
                return Err(csv_err(
                    r.line,
                    format!("time {} is not after the estimator's time {}", r.time, self.time()),
                ));
            }
            let mut status = StepStatus::Predicted;
            for _ in now + 1..k {
                status = self.predict()?;
            }
            if !matches!(status, StepStatus::Diverged(_)) {
                status = self.step(&r.values)?;
            }
            out.push(EstimateRecord {
                time: self.time().max(r.time),
                status,
                contacts: self.contact_estimates(),
            });
        }
        Ok(out)
    }
}

/// The estimates as CSV: `time,status,nis`, then per plane (node `j`)
/// `d{j},contact{j},ks{j},mu{j},Fy{j},Fx{j}` (m, 0/1, -, -, N, N). `status`
/// is `updated`, `gated`, `skipped`, `predicted` or `diverged`; `nis` is empty unless
/// updated.
pub fn estimates_to_csv(records: &[EstimateRecord]) -> String {
    let mut s = String::from("time,status,nis");
    if let Some(first) = records.first() {
        for c in &first.contacts {
            let j = c.node;
            let _ = write!(s, ",d{j},contact{j},ks{j},mu{j},Fy{j},Fx{j}");
        }
    }
    s.push('\n');
    for r in records {
        let (status, nis) = match &r.status {
            StepStatus::Updated { nis } => ("updated", format!("{nis:e}")),
            StepStatus::Gated { nis } => ("gated", format!("{nis:e}")),
            StepStatus::MeasurementSkipped { .. } => ("skipped", String::new()),
            StepStatus::Predicted => ("predicted", String::new()),
            StepStatus::Diverged(_) => ("diverged", String::new()),
        };
        let _ = write!(s, "{},{status},{nis}", r.time);
        for c in &r.contacts {
            let _ = write!(
                s,
                ",{:e},{},{:e},{:e},{:e},{:e}",
                c.radial,
                u8::from(c.in_contact),
                c.k_s,
                c.mu,
                c.fy,
                c.fx
            );
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ch() -> Vec<String> {
        ["y2", "x2", "y8", "x8"].iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn parses_reordered_columns_and_comments() {
        let text = "# a comment\ntime,x2,y2,y8,x8\n0.001,2,1,3,4\n\n0.002,6,5,7,8\n";
        let r = parse_measurements(text, &ch()).unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(
            r[0],
            MeasurementRecord {
                line: 3,
                time: 0.001,
                values: vec![1.0, 2.0, 3.0, 4.0]
            }
        );
        assert_eq!(r[1].line, 5);
    }

    #[test]
    fn bad_csv_is_rejected_with_the_line_number() {
        let cases = [
            ("time,y2,x2,y8\n0.001,1,2,3\n", 1, "missing column `x8`"),
            ("time,y2,x2,y8,x8,z\n", 1, "unknown column `z`"),
            ("time,y2,x2,y8,x8\n0.001,1,2,3\n", 2, "4 fields"),
            ("time,y2,x2,y8,x8\n0.001,1,2,3,4\n0.002,1,NaN,3,4\n", 3, "not finite"),
            ("time,y2,x2,y8,x8\n0.001,1,2,3,4\n0.002,1,abc,3,4\n", 3, "not a number"),
            (
                "time,y2,x2,y8,x8\n0.002,1,2,3,4\n0.001,1,2,3,4\n",
                3,
                "does not increase",
            ),
            (
                "time,y2,x2,y8,x8\n0.002,1,2,3,4\n0.002,1,2,3,4\n",
                3,
                "does not increase",
            ),
            ("", 1, "empty file"),
        ];
        for (text, line, what) in cases {
            match parse_measurements(text, &ch()) {
                Err(EkfError::Csv { line: l, reason }) => {
                    assert_eq!(l, line, "{text:?}: {reason}");
                    assert!(reason.contains(what), "{text:?}: {reason}");
                }
                other => panic!("{text:?}: {other:?}"),
            }
        }
    }
}
