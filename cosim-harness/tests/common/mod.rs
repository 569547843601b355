//! Helpers of the integration tests: the pinned venv, the FMPy reference
//! script, harness runs from TOML text, CSV comparison.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, bail, ensure};
use cosim_harness::{Plan, PlanOptions, RunOptions, Summary};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_owned()
}

/// The pinned venv's Python (FMPy 0.3.32, pythonfmu 0.7.0). Panics with a
/// clear message if it is missing: these tests compare against FMPy and CI
/// always creates the venv.
pub fn python() -> PathBuf {
    let p = std::env::var_os("ROTORSIM_TEST_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"));
    assert!(
        p.is_file(),
        "the pinned Python venv is missing: {} does not exist. Create it with `bash scripts/setup.sh` \
         (it installs python/requirements.txt: fmpy 0.3.32, pythonfmu 0.7.0), or set ROTORSIM_TEST_PYTHON",
        p.display()
    );
    p
}

/// Runs `tests/fmpy_reference.py` with `args`.
pub fn fmpy(args: &[&str]) -> anyhow::Result<()> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fmpy_reference.py");
    let out = Command::new(python())
        .arg(&script)
        .args(args)
        .output()
        .context("running the FMPy reference script")?;
    ensure!(
        out.status.success(),
        "fmpy_reference.py {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(())
}

/// A CSV with a header.
#[derive(Debug, Clone)]
pub struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    pub fn read(path: &Path) -> anyhow::Result<Csv> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .context("empty CSV")?
            .split(',')
            .map(str::to_owned)
            .collect();
        let mut rows = Vec::new();
        for (i, l) in lines.enumerate() {
            let row: Vec<f64> = l
                .split(',')
                .map(|f| f.parse::<f64>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("{}:{}: {l}", path.display(), i + 2))?;
            ensure!(
                row.len() == header.len(),
                "{}:{}: {} fields",
                path.display(),
                i + 2,
                row.len()
            );
            rows.push(row);
        }
        Ok(Csv { header, rows })
    }

    pub fn column(&self, name: &str) -> anyhow::Result<Vec<f64>> {
        let j = self
            .header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("no column {name} in {:?}", self.header))?;
        Ok(self.rows.iter().map(|r| r[j]).collect())
    }
}

/// The largest relative difference `|a − b| / max(|a|, |b|)` (0 where both
/// are 0) between column `ours` of `a` and column `theirs` of `b`, over all
/// rows, with the row where it occurs.
pub fn max_relative(a: &Csv, ours: &str, b: &Csv, theirs: &str) -> anyhow::Result<(f64, usize)> {
    let (x, y) = (a.column(ours)?, b.column(theirs)?);
    ensure!(x.len() == y.len(), "{ours}: {} rows against {}", x.len(), y.len());
    let mut worst = (0.0, 0);
    for (k, (p, q)) in x.iter().zip(&y).enumerate() {
        let scale = p.abs().max(q.abs());
        let r = if p == q {
            0.0
        } else if scale == 0.0 || !scale.is_finite() {
            f64::INFINITY
        } else {
            (p - q).abs() / scale
        };
        if r > worst.0 || r.is_nan() {
            worst = (r, k);
        }
    }
    Ok(worst)
}

/// Asserts that every column `theirs` of the reference equals column
/// `prefix + theirs` of ours to `tol` relative; returns the number of
/// columns compared and the largest difference seen.
pub fn assert_agree(ours: &Csv, prefix: &str, reference: &Csv, tol: f64) -> anyhow::Result<(usize, f64)> {
    ensure!(
        ours.rows.len() == reference.rows.len(),
        "{} rows against FMPy's {}",
        ours.rows.len(),
        reference.rows.len()
    );
    let mut worst = 0.0f64;
    let mut n = 0;
    for name in &reference.header {
        let mine = if name == "time" {
            "time".to_owned()
        } else {
            format!("{prefix}{name}")
        };
        let (r, k) = max_relative(ours, &mine, reference, name)?;
        if r > tol {
            bail!(
                "{mine} differs from FMPy's {name} by {r:e} relative at row {k} (t = {}): {} against {}",
                reference.rows[k][0],
                ours.column(&mine)?[k],
                reference.column(name)?[k]
            );
        }
        worst = worst.max(r);
        n += 1;
    }
    Ok((n, worst))
}

/// Writes `toml` as `dir/name.toml` and runs it through the harness into
/// `dir/name/`.
pub fn run_scenario(dir: &Path, name: &str, toml: &str) -> anyhow::Result<(Summary, Csv)> {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, toml)?;
    let scenario = cosim_harness::builtin::scenario(file.to_str().unwrap())?;
    let plan = Plan::new(scenario, &PlanOptions::default())?;
    let out = dir.join(name);
    let summary = plan.start()?.run(
        &out,
        RunOptions {
            no_plots: true,
            ..RunOptions::default()
        },
    )?;
    let csv = Csv::read(&out.join("results.csv"))?;
    Ok((summary, csv))
}
