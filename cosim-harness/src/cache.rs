//! The harness's on-disk caches (issue 8): packed `RotorContact.fmu` files
//! and unpacked FMUs, so that a run neither packs the 20 MB library nor
//! inflates it again when its inputs have not changed. Only the rotor FMU
//! (`builtin:RotorContact`, also when given by `--rotor-fmu` or
//! `ROTORSIM_ROTOR_FMU`) goes through the unpack cache
//! ([`crate::Fmu::load_cached`]); the FMUs a scenario names by path are
//! unpacked into temporary folders as before, since one-off FMUs (a test's
//! edited copy, a freshly built pythonfmu FMU) would only fill it.
//!
//! Location ([`root`]): `$ROTORSIM_CACHE_DIR`, else
//! `$XDG_CACHE_HOME/rotorsim`, else `$HOME/.cache/rotorsim`.
//! `ROTORSIM_CACHE_DIR=off` (or empty) disables both caches: every run
//! packs into and unpacks into fresh temporary folders, as before. Any
//! cache failure (a read-only folder, a full disk) falls back to that too.
//!
//! ```text
//! <root>/fmu/RotorContact-<key>.fmu      fmu_export::cached_fmu: key = SHA-256 of the
//! <root>/fmu/RotorContact-<key>.fmu.sha256   library, modelDescription.xml, docs, packer version
//! <root>/fmu/library-<path digest>.stamp the library's key while its metadata is unchanged
//! <root>/unpacked/<key>/…                the FMU's files; key = SHA-256 of the archive's
//! <root>/unpacked/<key>/.rotorsim-unpack.json  listing (name, size, CRC-32 of every entry)
//! ```
//!
//! An unpacked entry is extracted into a temporary folder beside it, its
//! manifest written last, and the folder renamed into place: a concurrent
//! process sees a complete entry or none, and the first rename wins (the
//! loser verifies and uses the winner's). Every use checks every file of
//! the entry against the archive's sizes and CRC-32s (some 5 ms for the
//! rotor FMU, against some 60 ms to inflate it); an entry that fails
//! (truncated, corrupted, a missing file or manifest) is moved aside,
//! removed and extracted again. The manifest also keeps whether a library
//! of the FMU names `Py_Initialize` ([`crate::fmu::python`]), so the 20 MB
//! scan is done once per entry. Each cache keeps its
//! [`fmu_export::CACHE_KEEP`] most recently used entries; older ones go
//! when a new entry is added, unless used within
//! [`fmu_export::CACHE_GRACE`].
//!
//! The instances never see the cache folder as their own: [`Unpacked::link`]
//! makes a temporary folder of symbolic links to the entry's top-level
//! files, which the `fmi` crate's import owns and removes.

use std::io::{Read, Seek};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::SystemTime;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The format of an unpacked entry; part of its key.
const UNPACK_VERSION: u32 = 1;
/// The manifest of an unpacked entry, inside it.
pub const MANIFEST: &str = ".rotorsim-unpack.json";

/// The cache folder (see the module docs), or `None` if caching is off.
pub fn root() -> Option<PathBuf> {
    let nonempty = |v: std::ffi::OsString| (!v.is_empty()).then(|| PathBuf::from(v));
    if let Some(v) = std::env::var_os("ROTORSIM_CACHE_DIR") {
        return match v.to_str() {
            Some("" | "off" | "0" | "none") => None,
            _ => Some(PathBuf::from(v)),
        };
    }
    if let Some(p) = std::env::var_os("XDG_CACHE_HOME").and_then(nonempty)
        && p.is_absolute()
    {
        return Some(p.join("rotorsim"));
    }
    std::env::var_os("HOME")
        .and_then(nonempty)
        .map(|h| h.join(".cache").join("rotorsim"))
}

/// One file entry of an archive, as its central directory lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct Listed {
    name: String,
    size: u64,
    crc32: u32,
}

/// The manifest of an unpacked entry.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct Manifest {
    version: u32,
    files: Vec<Listed>,
    /// Whether a shared library of the FMU names `Py_Initialize`.
    py_initialize: bool,
}

/// A verified unpacked entry of the cache.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unpacked {
    /// The entry's folder (do not write into it).
    pub dir: PathBuf,
    /// Its key.
    pub key: String,
    /// Whether a shared library of the FMU names `Py_Initialize`.
    pub py_initialize: bool,
    /// Whether this call extracted it (no entry, or one that failed its
    /// check); `false`: a verified entry was reused.
    pub extracted: bool,
}

/// The listing of `zip` (files only) and its key, or `None` if the archive
/// has an entry the cache does not handle (a symbolic link, a name that
/// leaves the folder, the manifest's name).
fn listing<R: Read + Seek>(zip: &mut zip::ZipArchive<R>) -> Option<(Vec<Listed>, String)> {
    let mut h = Sha256::new();
    h.update(b"rotorsim unpack\0");
    h.update(UNPACK_VERSION.to_le_bytes());
    let mut files = Vec::new();
    for i in 0..zip.len() {
        let f = zip.by_index_raw(i).ok()?;
        let name = f.enclosed_name()?.to_str()?.to_owned();
        if f.is_symlink() || name == MANIFEST || name.is_empty() {
            return None;
        }
        h.update((name.len() as u64).to_le_bytes());
        h.update(name.as_bytes());
        h.update([u8::from(f.is_dir())]);
        h.update(f.size().to_le_bytes());
        h.update(f.crc32().to_le_bytes());
        if f.is_file() {
            files.push(Listed {
                name,
                size: f.size(),
                crc32: f.crc32(),
            });
        }
    }
    let digest = h.finalize();
    // 128 bits of the digest name the folder.
    let key = digest[..16].iter().map(|b| format!("{b:02x}")).collect();
    Some((files, key))
}

/// The entry at `dir` if its manifest matches `files` and every file has
/// the listed size and CRC-32: whether it names `Py_Initialize`.
fn verify(dir: &Path, files: &[Listed]) -> Option<bool> {
    let text = std::fs::read(dir.join(MANIFEST)).ok()?;
    let m: Manifest = serde_json::from_slice(&text).ok()?;
    if m.version != UNPACK_VERSION || m.files != files {
        return None;
    }
    // In chunks that stay in L2 (reading the 20 MB library whole into a
    // fresh buffer cost twice as much: page faults and cache misses).
    let mut buf = vec![0u8; 1 << 18];
    for f in files {
        let mut file = std::fs::File::open(dir.join(&f.name)).ok()?;
        if file.metadata().ok()?.len() != f.size {
            return None;
        }
        let mut h = crc32fast::Hasher::new();
        let mut len = 0u64;
        loop {
            match file.read(&mut buf) {
                Ok(0) => break,
                Ok(k) => {
                    h.update(&buf[..k]);
                    len += k as u64;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => return None,
            }
        }
        if len != f.size || h.finalize() != f.crc32 {
            return None;
        }
    }
    Some(m.py_initialize)
}

fn unique(dir: &Path, what: &str, key: &str) -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    dir.join(format!(".{what}-{key}-{}-{n}", std::process::id()))
}

/// The unpacked entry of `zip` under `cache` (`<root>/unpacked`): reused
/// if it passes its check, else extracted (see the module docs). `Err`:
/// the cache cannot hold this archive or cannot be written; the caller
/// unpacks without it.
pub fn unpacked<R: Read + Seek>(zip: &mut zip::ZipArchive<R>, cache: &Path) -> Result<Unpacked, String> {
    let (files, key) = listing(zip).ok_or("an entry the cache does not handle")?;
    let dir = cache.join(&key);
    // Two rounds: a concurrent process may replace a damaged entry between
    // our check and our rename.
    for _ in 0..2 {
        if let Some(py) = verify(&dir, &files) {
            touch(&dir.join(MANIFEST));
            return Ok(Unpacked {
                dir,
                key,
                py_initialize: py,
                extracted: false,
            });
        }
        std::fs::create_dir_all(cache).map_err(|e| e.to_string())?;
        let tmp = unique(cache, "partial", &key);
        let built = (|| {
            std::fs::create_dir(&tmp).map_err(|e| e.to_string())?;
            zip.extract(&tmp).map_err(|e| e.to_string())?;
            let py = crate::fmu::python::names_py_initialize(&tmp);
            let m = Manifest {
                version: UNPACK_VERSION,
                files: files.clone(),
                py_initialize: py,
            };
            let json = serde_json::to_vec(&m).map_err(|e| e.to_string())?;
            std::fs::write(tmp.join(MANIFEST), json).map_err(|e| e.to_string())?;
            Ok::<bool, String>(py)
        })();
        let py = match built {
            Ok(py) => py,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&tmp);
                return Err(e);
            }
        };
        if dir.exists() && verify(&dir, &files).is_none() {
            // Damaged: move it aside (atomically), then remove it.
            let stale = unique(cache, "stale", &key);
            if std::fs::rename(&dir, &stale).is_ok() {
                let _ = std::fs::remove_dir_all(&stale);
            }
        }
        match std::fs::rename(&tmp, &dir) {
            Ok(()) => {
                prune(cache, &key);
                return Ok(Unpacked {
                    dir,
                    key,
                    py_initialize: py,
                    extracted: true,
                });
            }
            // Another process put its entry in place first: use that one
            // if it checks out (next round).
            Err(_) => {
                let _ = std::fs::remove_dir_all(&tmp);
            }
        }
    }
    Err(format!("the cache entry {} could not be put in place", dir.display()))
}

/// Marks an entry used (for the pruning); failing to is harmless.
fn touch(path: &Path) {
    if let Ok(f) = std::fs::File::options().write(true).open(path) {
        let _ = f.set_modified(SystemTime::now());
    }
}

/// Removes unpacked entries beyond the [`fmu_export::CACHE_KEEP`] most
/// recently used (`keep` always stays) that were not used within
/// [`fmu_export::CACHE_GRACE`], and temporary folders older than that.
fn prune(cache: &Path, keep: &str) {
    let Ok(list) = std::fs::read_dir(cache) else {
        return;
    };
    let now = SystemTime::now();
    let age = |p: &Path| {
        std::fs::metadata(p)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| now.duration_since(t).ok())
            .unwrap_or_default()
    };
    let mut entries = Vec::new();
    for e in list.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let p = e.path();
        if name.starts_with('.') {
            if age(&p) > fmu_export::CACHE_GRACE {
                let _ = std::fs::remove_dir_all(&p);
            }
        } else if name != keep {
            entries.push((age(&p.join(MANIFEST)), p));
        }
    }
    entries.sort();
    for (a, p) in entries.into_iter().skip(fmu_export::CACHE_KEEP - 1) {
        if a > fmu_export::CACHE_GRACE {
            // Aside first, so that no process finds a half-removed entry.
            let stale = unique(cache, "stale", "pruned");
            if std::fs::rename(&p, &stale).is_ok() {
                let _ = std::fs::remove_dir_all(&stale);
            }
        }
    }
}

impl Unpacked {
    /// A fresh temporary folder whose top-level entries are symbolic links
    /// to the entry's (the manifest left out): the folder an import owns.
    pub fn link(&self) -> std::io::Result<tempfile::TempDir> {
        let tmp = tempfile::Builder::new().prefix("rotorsim-fmu-").tempdir()?;
        for e in std::fs::read_dir(&self.dir)? {
            let e = e?;
            if e.file_name() != MANIFEST {
                std::os::unix::fs::symlink(e.path(), tmp.path().join(e.file_name()))?;
            }
        }
        Ok(tmp)
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;

    fn archive(files: &[(&str, &[u8])]) -> zip::ZipArchive<std::io::Cursor<Vec<u8>>> {
        let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        let o = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        for (name, bytes) in files {
            w.start_file(*name, o).unwrap();
            w.write_all(bytes).unwrap();
        }
        zip::ZipArchive::new(w.finish().unwrap()).unwrap()
    }

    const FILES: [(&str, &[u8]); 3] = [
        ("modelDescription.xml", b"<fmiModelDescription/>"),
        ("binaries/linux64/M.so", &[42u8; 10_000]),
        ("resources/data.txt", b"some data"),
    ];

    #[test]
    fn entries_are_reused_rebuilt_when_damaged_and_new_for_new_content() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = tmp.path().join("unpacked");
        let first = unpacked(&mut archive(&FILES), &cache).unwrap();
        assert!(first.extracted && !first.py_initialize);
        assert_eq!(
            std::fs::read(first.dir.join("resources/data.txt")).unwrap(),
            b"some data"
        );
        let again = unpacked(&mut archive(&FILES), &cache).unwrap();
        assert_eq!(
            (again.extracted, &again.dir),
            (false, &first.dir),
            "a verified entry is reused"
        );

        // One byte of one file changed: another key, another entry.
        let mut changed = FILES;
        changed[2].1 = b"some date";
        let other = unpacked(&mut archive(&changed), &cache).unwrap();
        assert!(other.extracted);
        assert_ne!(other.key, first.key);
        assert!(first.dir.join(MANIFEST).is_file(), "the first entry stays");

        // Truncated, corrupted with the same length, removed, manifest
        // missing, manifest garbage: each detected and extracted again.
        let so = first.dir.join("binaries/linux64/M.so");
        let damage: [&dyn Fn(); 5] = [
            &|| std::fs::write(&so, [42u8; 5_000]).unwrap(),
            &|| {
                let mut b = vec![42u8; 10_000];
                b[7_777] = 43;
                std::fs::write(&so, b).unwrap()
            },
            &|| std::fs::remove_file(first.dir.join("resources/data.txt")).unwrap(),
            &|| std::fs::remove_file(first.dir.join(MANIFEST)).unwrap(),
            &|| std::fs::write(first.dir.join(MANIFEST), b"{ not json").unwrap(),
        ];
        for (i, d) in damage.iter().enumerate() {
            d();
            let r = unpacked(&mut archive(&FILES), &cache).unwrap();
            assert!(r.extracted, "damage {i} detected");
            assert_eq!(r.dir, first.dir);
            assert_eq!(std::fs::read(&so).unwrap(), vec![42u8; 10_000], "damage {i} repaired");
            assert!(!unpacked(&mut archive(&FILES), &cache).unwrap().extracted);
        }
        let hidden: Vec<_> = std::fs::read_dir(&cache)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(hidden.is_empty(), "no temporary folders left: {hidden:?}");

        // The linked folder shows the files, not the manifest.
        let link = first_link(&cache, &first.key);
        assert_eq!(
            std::fs::read(link.path().join("resources/data.txt")).unwrap(),
            b"some data"
        );
        assert!(!link.path().join(MANIFEST).exists());
    }

    fn first_link(cache: &Path, key: &str) -> tempfile::TempDir {
        Unpacked {
            dir: cache.join(key),
            key: key.to_owned(),
            py_initialize: false,
            extracted: false,
        }
        .link()
        .unwrap()
    }

    #[test]
    fn the_python_scan_is_kept_in_the_manifest() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = tmp.path().join("unpacked");
        let files: [(&str, &[u8]); 2] = [
            ("modelDescription.xml", b"<x/>"),
            ("binaries/linux64/P.so", b"\x7fELF ... Py_Initialize ..."),
        ];
        let e = unpacked(&mut archive(&files), &cache).unwrap();
        assert!(e.extracted && e.py_initialize);
        let again = unpacked(&mut archive(&files), &cache).unwrap();
        assert!(!again.extracted && again.py_initialize);
    }

    #[test]
    fn concurrent_first_uses_agree_on_one_entry() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = tmp.path().join("unpacked");
        let dirs: Vec<Unpacked> = std::thread::scope(|s| {
            let h: Vec<_> = (0..4)
                .map(|_| s.spawn(|| unpacked(&mut archive(&FILES), &cache).unwrap()))
                .collect();
            h.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert!(dirs.iter().all(|d| d.dir == dirs[0].dir));
        assert!(verify(&dirs[0].dir, &listing(&mut archive(&FILES)).unwrap().0).is_some());
        let names: Vec<_> = std::fs::read_dir(&cache)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "one entry, no temporary folders: {names:?}");
    }
}
