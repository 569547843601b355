//! The output folder: every file is written under a temporary name and
//! renamed into place when complete, so that no half-written file ever
//! replaces an earlier result. The CSV is streamed to disk row by row.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::HarnessError;

/// The files a run may produce; after a run, those of an earlier run that
/// this run did not produce are removed, so the folder never mixes runs.
pub const KNOWN_FILES: [&str; 7] = [
    "results.csv",
    "summary.json",
    "scenario.toml",
    "orbit.png",
    "d5.png",
    "force_y.png",
    "force_x.png",
];

/// An output folder.
#[derive(Debug)]
pub struct OutputDir {
    dir: PathBuf,
    produced: Vec<String>,
}

impl OutputDir {
    /// Creates the folder (and its parents) if needed.
    pub fn create(dir: &Path) -> Result<Self, HarnessError> {
        std::fs::create_dir_all(dir).map_err(HarnessError::io(dir))?;
        Ok(Self {
            dir: dir.to_owned(),
            produced: Vec::new(),
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// The final path of `name`.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The temporary path `name` is written to first: `.stem.partial.ext`
    /// (the extension stays last, since the PNG encoder picks the format
    /// from it).
    pub fn partial(&self, name: &str) -> PathBuf {
        match name.rsplit_once('.') {
            Some((stem, ext)) => self.dir.join(format!(".{stem}.partial.{ext}")),
            None => self.dir.join(format!(".{name}.partial")),
        }
    }

    /// Renames the temporary file of `name` into place.
    pub fn commit(&mut self, name: &str) -> Result<PathBuf, HarnessError> {
        let (from, to) = (self.partial(name), self.file(name));
        std::fs::rename(&from, &to).map_err(HarnessError::io(&to))?;
        self.produced.push(name.to_owned());
        Ok(to)
    }

    /// Writes `bytes` to `name` (temporary file, flush, rename).
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<PathBuf, HarnessError> {
        let tmp = self.partial(name);
        let mut f = File::create(&tmp).map_err(HarnessError::io(&tmp))?;
        f.write_all(bytes).map_err(HarnessError::io(&tmp))?;
        f.sync_all().map_err(HarnessError::io(&tmp))?;
        drop(f);
        self.commit(name)
    }

    /// Opens a streamed CSV `name` with the header `columns`.
    pub fn csv(&self, name: &str, columns: &[String]) -> Result<CsvStream, HarnessError> {
        let tmp = self.partial(name);
        let f = File::create(&tmp).map_err(HarnessError::io(&tmp))?;
        let mut s = CsvStream {
            w: BufWriter::with_capacity(1 << 16, f),
            path: tmp,
            name: name.to_owned(),
            rows: 0,
            line: String::with_capacity(64 * columns.len()),
        };
        let header = columns.iter().map(|c| csv_field(c)).collect::<Vec<_>>().join(",");
        writeln!(s.w, "{header}").map_err(HarnessError::io(&s.path))?;
        Ok(s)
    }

    /// Names of the files committed so far.
    pub fn produced(&self) -> &[String] {
        &self.produced
    }

    /// Removes the [`KNOWN_FILES`] that this run did not produce (left over
    /// from an earlier run into the same folder).
    pub fn remove_stale(&self) -> Result<(), HarnessError> {
        for name in KNOWN_FILES {
            if !self.produced.iter().any(|p| p == name) {
                let p = self.file(name);
                if p.exists() {
                    std::fs::remove_file(&p).map_err(HarnessError::io(&p))?;
                }
            }
        }
        Ok(())
    }
}

fn csv_field(name: &str) -> String {
    if name.contains([',', '"', '\n']) {
        format!("\"{}\"", name.replace('"', "\"\""))
    } else {
        name.to_owned()
    }
}

/// A CSV written row by row to its temporary file.
#[derive(Debug)]
pub struct CsvStream {
    w: BufWriter<File>,
    path: PathBuf,
    name: String,
    rows: u64,
    line: String,
}

impl CsvStream {
    /// Writes one row. Values are written with Rust's shortest round-trip
    /// digits (`{:?}`: `0.001`, `1e-7`, `NaN`, `inf`), which Python's
    /// `float()` parses back to the same double.
    pub fn row(&mut self, values: &[f64]) -> Result<(), HarnessError> {
        use std::fmt::Write as _;
        self.line.clear();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            let _ = write!(self.line, "{v:?}");
        }
        self.line.push('\n');
        self.w
            .write_all(self.line.as_bytes())
            .map_err(HarnessError::io(&self.path))?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes what was written (the file stays under its temporary name).
    pub fn flush(&mut self) -> Result<(), HarnessError> {
        self.w.flush().map_err(HarnessError::io(&self.path))
    }

    /// Flushes, syncs and renames the file into place.
    pub fn finish(mut self, out: &mut OutputDir) -> Result<PathBuf, HarnessError> {
        self.flush()?;
        self.w.get_ref().sync_all().map_err(HarnessError::io(&self.path))?;
        drop(self.w);
        out.commit(&self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_appear_only_when_complete_and_stale_ones_go() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("results.csv"), "old").unwrap();
        std::fs::write(dir.join("orbit.png"), "old").unwrap();
        let mut out = OutputDir::create(&dir).unwrap();
        let mut csv = out.csv("results.csv", &["time".into(), "a,b".into()]).unwrap();
        csv.row(&[0.0, 1e-7]).unwrap();
        csv.row(&[0.001, f64::NAN]).unwrap();
        csv.flush().unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("results.csv")).unwrap(), "old");
        csv.finish(&mut out).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.join("results.csv")).unwrap(),
            "time,\"a,b\"\n0.0,1e-7\n0.001,NaN\n"
        );
        out.write("summary.json", b"{}").unwrap();
        out.remove_stale().unwrap();
        assert!(!dir.join("orbit.png").exists());
        assert!(dir.join("summary.json").exists());
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left.len(), 2, "no temporary files left: {left:?}");
    }
}
