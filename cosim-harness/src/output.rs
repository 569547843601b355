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

/// Appends `v` to `out` exactly as `write!(out, "{v:?}")` does: Rust's
/// shortest round-trip digits, in decimal notation (at least one fractional
/// digit: `1.0`, `0.001`, `-0.0`) for `1e-4 <= |v| < 1e16` and zero, else in
/// exponential notation without `+` or leading zeros (`1e-7`, `1.5e16`),
/// and `NaN`, `inf`, `-inf`.
///
/// The shortest digits are zmij's (Schubfach: the shortest decimal that
/// rounds back to `v`, the closest one if there are several, the digits
/// `{:?}` prints too); only the layout is redone here, since zmij's
/// thresholds and exponent style (`1e+16`) differ from `{:?}`'s.
pub fn push_f64(out: &mut String, v: f64, buf: &mut zmij::Buffer) {
    if !v.is_finite() {
        out.push_str(if v.is_nan() {
            "NaN"
        } else if v > 0.0 {
            "inf"
        } else {
            "-inf"
        });
        return;
    }
    if v == 0.0 {
        out.push_str(if v.is_sign_negative() { "-0.0" } else { "0.0" });
        return;
    }
    if may_tie(v) {
        // Rare: see `may_tie`.
        use std::fmt::Write as _;
        let _ = write!(out, "{v:?}");
        return;
    }
    let text = buf.format_finite(v);
    let decimal = (1e-4..1e16).contains(&v.abs());
    // Where zmij's layout is `{:?}`'s (decimal, or exponential up to the
    // `+` of positive exponents) its text is taken as it is: nearly always.
    match text.find('e') {
        None if decimal => {
            out.push_str(text);
            return;
        }
        Some(e) if !decimal => {
            out.push_str(&text[..=e]);
            out.push_str(text[e + 1..].strip_prefix('+').unwrap_or(&text[e + 1..]));
            return;
        }
        _ => {}
    }
    // Otherwise: zmij's text is [-]digits[.digits][e[+-]exp]. Collect the significant
    // digits d₁d₂…d_n and the exponent k with |v| = 0.d₁d₂…d_n × 10^k.
    let text = text.as_bytes();
    let (mantissa, exp) = match text.iter().position(|&b| b == b'e' || b == b'E') {
        Some(e) => {
            let rest = &text[e + 1..];
            let (neg, num) = match rest.first() {
                Some(b'-') => (true, &rest[1..]),
                Some(b'+') => (false, &rest[1..]),
                _ => (false, rest),
            };
            let mag = num.iter().fold(0i32, |a, &d| a * 10 + i32::from(d - b'0'));
            (&text[..e], if neg { -mag } else { mag })
        }
        None => (text, 0),
    };
    let mantissa = mantissa.strip_prefix(b"-").unwrap_or(mantissa);
    let mut digits = [0u8; 40];
    let mut n = 0usize;
    let mut int_digits = 0i32;
    let mut seen_point = false;
    for &b in mantissa {
        if b == b'.' {
            seen_point = true;
            continue;
        }
        if n == 0 && b == b'0' {
            // leading zero: shifts the exponent after the point only
            if seen_point {
                int_digits -= 1;
            }
            continue;
        }
        digits[n] = b;
        n += 1;
        if !seen_point {
            int_digits += 1;
        }
    }
    while n > 1 && digits[n - 1] == b'0' {
        n -= 1;
    }
    let digits = &digits[..n];
    let k = int_digits + exp;
    if v.is_sign_negative() {
        out.push('-');
    }
    let push = |out: &mut String, d: &[u8]| out.extend(d.iter().map(|&b| char::from(b)));
    if !(1e-4..1e16).contains(&v.abs()) {
        // d₁[.d₂…d_n]e(k−1)
        push(out, &digits[..1]);
        if n > 1 {
            out.push('.');
            push(out, &digits[1..]);
        }
        out.push('e');
        // |k − 1| ≤ 324
        let e = k - 1;
        if e < 0 {
            out.push('-');
        }
        let m = e.unsigned_abs();
        if m >= 100 {
            out.push(char::from(b'0' + (m / 100) as u8));
        }
        if m >= 10 {
            out.push(char::from(b'0' + (m / 10 % 10) as u8));
        }
        out.push(char::from(b'0' + (m % 10) as u8));
    } else if k <= 0 {
        out.push_str("0.");
        for _ in 0..-k {
            out.push('0');
        }
        push(out, digits);
    } else if k as usize >= n {
        push(out, digits);
        for _ in 0..k as usize - n {
            out.push('0');
        }
        out.push_str(".0");
    } else {
        push(out, &digits[..k as usize]);
        out.push('.');
        push(out, &digits[k as usize..]);
    }
}

/// Whether two shortest digit strings may be equally close to `v`, where
/// zmij (ties to even) and `{:?}` (ties up) pick different ones: for
/// example 1690060720831323.25 is printed `1690060720831323.2` by zmij and
/// `1690060720831323.3` by `{:?}`. A tie needs `v` (or the midpoint to a
/// neighbour) to be the midpoint of two decimals of at most 17 digits, so
/// its exact decimal expansion has at most 18 significant digits. With
/// `v = m 2^q`, `m` odd, that expansion is the integer `m 2^q` for `q ≥ 0`
/// and has the digits of `m 5^−q` for `q < 0`. Integers below 2^53 print
/// exactly and never tie. Such values (large integers, binary fractions
/// with few bits such as 0.5 or 1.25) go to `{:?}` itself.
fn may_tie(v: f64) -> bool {
    let bits = v.abs().to_bits();
    let (exp, frac) = ((bits >> 52) as i32, bits & ((1u64 << 52) - 1));
    let (mut m, mut q) = if exp == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), exp - 1075)
    };
    let tz = m.trailing_zeros();
    m >>= tz;
    q += tz as i32;
    const LIMIT: u128 = 1_000_000_000_000_000_000; // 1e18
    if q >= 0 {
        let abs = v.abs();
        (9007199254740992.0..1e18).contains(&abs)
    } else if -q <= 26 {
        u128::from(m) * 5u128.pow(q.unsigned_abs()) < LIMIT
    } else {
        false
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
    ///
    /// The text comes from [`push_f64`] (zmij), the same as `{:?}`'s
    /// (`tests::push_f64_writes_what_debug_writes`) for about a third of
    /// its instructions (callgrind, values in 1e-4..1e2: 380 against 1,090
    /// per value).
    pub fn row(&mut self, values: &[f64]) -> Result<(), HarnessError> {
        self.line.clear();
        let mut digits = zmij::Buffer::new();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            push_f64(&mut self.line, *v, &mut digits);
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

    /// `push_f64` against `{:?}` on the edge cases (zeros, subnormals, the
    /// layout thresholds 1e-4 and 1e16 and their neighbours, powers of ten,
    /// the extremes) and on 2,000,000 bit patterns from a fixed-seed
    /// xorshift, half of them over every exponent and half in 1e-9..1e9
    /// where the CSV's values live: the same text, byte for byte.
    #[test]
    fn push_f64_writes_what_debug_writes() {
        let mut buf = zmij::Buffer::new();
        let mut line = String::new();
        let mut check = |v: f64| {
            line.clear();
            push_f64(&mut line, v, &mut buf);
            assert_eq!(line, format!("{v:?}"), "bits {:#018x}", v.to_bits());
        };
        let mut edge = vec![
            0.0,
            -0.0,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            5e-324,
            1.0,
            0.1,
            0.3,
            2.0 / 3.0,
            123456.0,
            1e15,
            9007199254740993.0,
            1.5e-5,
            1e-3,
            0.001,
            // ties: zmij alone would print ...323.2 and 0.0 digits differently
            f64::from_bits(0x4318_0467_b3a7_ed6d),
            0.5,
            1.25,
            9007199254740994.0,
            123456789012345680.0,
        ];
        for k in 0..20_000u64 {
            // binary fractions and large integers near the tie region
            edge.push((k as f64) / 8.0 + 5e14);
            edge.push(9007199254740992.0 + 2.0 * k as f64 * 1234567.0);
            edge.push(k as f64 * 0.25);
        }
        for e in -324..=308 {
            let p: f64 = format!("1e{e}").parse().unwrap();
            edge.extend([p, p.next_up(), p.next_down(), 1.5 * p, 9.999999999999999 * p]);
        }
        for v in edge {
            check(v);
            check(-v);
        }
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..1_000_000 {
            check(f64::from_bits(next()));
            // sign, mantissa and an exponent field 993..1053 (about 1e-9..1e9)
            let b = next();
            check(f64::from_bits(
                (b & 0x800F_FFFF_FFFF_FFFF) | ((993 + (b >> 52) % 60) << 52),
            ));
        }
    }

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
