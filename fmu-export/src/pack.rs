//! Packing `RotorContact.fmu`: `modelDescription.xml`, the shared library as
//! `binaries/linux64/RotorContact.so`, and `documentation/index.html`
//! (generated from the same variable table as the XML).
//!
//! Entries carry the fixed zip timestamp 1980-01-01, so that packing the
//! same library twice gives the same bytes.
//!
//! [`cached_fmu`] keeps packed FMUs in a cache folder, keyed by
//! [`pack_key`]: the SHA-256 of the packer's inputs (the library's bytes,
//! `modelDescription.xml`, the documentation and [`PACKER_VERSION`]). An
//! entry is `<cache>/RotorContact-<key>.fmu` with the SHA-256 of its own
//! bytes beside it in `….fmu.sha256`; both are written under temporary
//! names and renamed into place, so a concurrent reader sees a complete
//! file or none, and an entry whose bytes do not match their digest
//! (truncated, corrupted, half-replaced) is packed again. The key of a
//! library file that has not changed since it was last hashed is taken
//! from a stamp of its metadata (`LibraryStamp`), so that a run does not
//! read and hash the 25 MB library each time.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime};

use sha2::{Digest, Sha256};

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipWriter};

use crate::fmi2::model_description::{VariableType, escape, real};
use crate::variables::{MODEL_IDENTIFIER, model_description};

/// Why the FMU could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PackError {
    #[error("the shared library {path} does not exist: build it first (cargo build -p fmu-export --release)")]
    MissingLibrary { path: PathBuf },
    #[error("I/O error on {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("zip error: {0}")]
    Zip(#[from] zip::result::ZipError),
    #[error(transparent)]
    Description(#[from] crate::fmi2::model_description::DescriptionError),
}

/// The files of `documentation/`: (path inside the FMU, content).
pub fn documentation_files() -> Vec<(String, String)> {
    let md = model_description();
    let mut rows = String::new();
    for v in &md.variables {
        let (ty, unit, start) = match &v.ty {
            VariableType::Real { start, unit, .. } => ("Real", unit.clone().unwrap_or_default(), start.map(real)),
            VariableType::Integer { start, .. } => ("Integer", String::new(), start.map(|s| s.to_string())),
            VariableType::Boolean { start } => ("Boolean", String::new(), start.map(|s| s.to_string())),
            VariableType::String { start } => ("String", String::new(), start.clone()),
        };
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            v.value_reference,
            escape(&v.name),
            v.causality.as_str(),
            v.variability.as_str(),
            ty,
            escape(&unit),
            escape(&start.unwrap_or_default()),
            escape(&v.description),
        ));
    }
    let html = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{name}</title></head><body>\n\
         <h1>{name}</h1>\n<p>{desc}</p>\n<p>FMI 2.0 Co-Simulation, GUID {guid}. The internal steps of the truth \
         integrator fall at startTime + k&#183;internal_step whatever the communication steps; outputs are \
         those of the last internal grid point at or before the communication point. Inputs are held over \
         each step.</p>\n<table border=\"1\">\n<tr><th>VR</th><th>name</th><th>causality</th><th>variability</th>\
         <th>type</th><th>unit</th><th>start</th><th>description</th></tr>\n{rows}</table>\n</body></html>\n",
        name = MODEL_IDENTIFIER,
        desc = escape(&md.description),
        guid = escape(&md.guid),
    );
    vec![("documentation/index.html".to_owned(), html)]
}

/// The deflate level of the shared library in the archive (1 = fastest).
const PACK_LEVEL: i64 = 1;

/// The packer's version, part of [`pack_key`]: bumped whenever
/// [`write_fmu`] writes other bytes for the same library and model
/// description (entry order, compression, timestamps, documentation
/// layout), so that a cache never serves the output of an older packer.
pub const PACKER_VERSION: u32 = 1;

/// Writes the FMU to `out` from the shared library at `library`, and
/// returns `out`.
pub fn write_fmu(library: &Path, out: &Path) -> Result<PathBuf, PackError> {
    let so = read_library(library)?;
    if let Some(dir) = out.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    // Write to a temporary name and rename, so that a failed pack never
    // leaves a truncated .fmu behind.
    let tmp = out.with_extension("fmu.partial");
    pack_to(&so, &tmp)?;
    std::fs::rename(&tmp, out).map_err(io(out))?;
    Ok(out.to_owned())
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> PackError + use<> {
    let path = path.to_owned();
    move |source| PackError::Io { path, source }
}

/// The library's bytes, after checking the model description.
fn read_library(library: &Path) -> Result<Vec<u8>, PackError> {
    model_description().validate()?;
    if !library.is_file() {
        return Err(PackError::MissingLibrary {
            path: library.to_owned(),
        });
    }
    std::fs::read(library).map_err(io(library))
}

/// The files of the archive in order: (path inside the FMU, bytes, whether
/// it is the library).
fn entries(so: Vec<u8>) -> Vec<(String, Vec<u8>, bool)> {
    let mut v = vec![
        (
            "modelDescription.xml".to_owned(),
            model_description().to_xml().into_bytes(),
            false,
        ),
        (format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), so, true),
    ];
    for (path, text) in documentation_files() {
        v.push((path, text.into_bytes(), false));
    }
    v
}

/// Packs the archive of library bytes `so` into the file `path`.
fn pack_to(so: &[u8], path: &Path) -> Result<(), PackError> {
    let file = std::fs::File::create(path).map_err(io(path))?;
    let mut zip = ZipWriter::new(std::io::BufWriter::with_capacity(1 << 20, file));
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .last_modified_time(DateTime::default())
        .unix_permissions(0o644);
    // Deflate level 1 for the library (some 20 MB with its line tables):
    // packing at the default level 6 took about 1 s (issue 8); level 1 is
    // several times faster for an archive a little larger.
    let library_options = options.unix_permissions(0o755).compression_level(Some(PACK_LEVEL));
    for (name, bytes, is_library) in entries(so.to_vec()) {
        zip.start_file(name, if is_library { library_options } else { options })?;
        zip.write_all(&bytes).map_err(io(path))?;
    }
    zip.finish()?.flush().map_err(io(path))?;
    Ok(())
}

/// The cache key of packing library bytes `so`: SHA-256, in lower-case
/// hex, of [`PACKER_VERSION`] and every file of the archive (path, length,
/// bytes: `modelDescription.xml`, the library, the documentation).
pub fn pack_key(so: &[u8]) -> String {
    let mut h = Sha256::new();
    h.update(b"RotorContact.fmu packer\0");
    h.update(PACKER_VERSION.to_le_bytes());
    for (name, bytes, is_library) in entries(Vec::new()) {
        let bytes = if is_library { so } else { &bytes[..] };
        h.update((name.len() as u64).to_le_bytes());
        h.update(name.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    }
    hex(&h.finalize())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A packed FMU in the cache ([`cached_fmu`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CachedFmu {
    /// The `.fmu` in the cache folder. Read it, do not change it (copy it
    /// first); it may be replaced by an identical file at any time.
    pub path: PathBuf,
    /// [`pack_key`] of the inputs.
    pub key: String,
    /// Whether this call packed it (no entry, or one that failed its
    /// digest check); `false`: a verified entry was reused.
    pub packed: bool,
}

/// Entries of the cache kept by [`cached_fmu`] when it adds one: the most
/// recently used ones; older ones go unless used within [`CACHE_GRACE`].
pub const CACHE_KEEP: usize = 3;
/// Entries used this recently are never removed: a concurrent process may
/// be between checking an entry and reading it (a process that has loaded
/// a library keeps it when its file is removed).
pub const CACHE_GRACE: Duration = Duration::from_secs(60);

/// The FMU of the library at `library`, from the cache folder `cache_dir`
/// (created if needed) or packed into it (see the module docs). Costs one
/// SHA-256 of the library and one of the cached archive when the entry is
/// reused.
pub fn cached_fmu(library: &Path, cache_dir: &Path) -> Result<CachedFmu, PackError> {
    model_description().validate()?;
    let meta = std::fs::metadata(library)
        .ok()
        .filter(std::fs::Metadata::is_file)
        .ok_or_else(|| PackError::MissingLibrary {
            path: library.to_owned(),
        })?;
    std::fs::create_dir_all(cache_dir).map_err(io(cache_dir))?;
    // The key of a library file seen before, unchanged since (see
    // `LibraryStamp`): no need to read and hash its bytes again.
    let stamp = LibraryStamp::new(library, &meta, cache_dir);
    if let Some(key) = stamp.as_ref().and_then(LibraryStamp::recorded_key)
        && let Some(hit) = verified_entry(cache_dir, key)
    {
        return Ok(hit);
    }
    let so = read_library(library)?;
    let key = pack_key(&so);
    if let Some(stamp) = &stamp {
        stamp.record(&key);
    }
    if let Some(hit) = verified_entry(cache_dir, key.clone()) {
        return Ok(hit);
    }
    let name = format!("{MODEL_IDENTIFIER}-{key}.fmu");
    let path = cache_dir.join(&name);
    let sidecar = cache_dir.join(format!("{name}.sha256"));
    let tmp = unique_partial(cache_dir, &name);
    let result = pack_to(&so, &tmp).and_then(|()| {
        let digest = hex(&Sha256::digest(std::fs::read(&tmp).map_err(io(&tmp))?));
        std::fs::rename(&tmp, &path).map_err(io(&path))?;
        let tmp_sum = unique_partial(cache_dir, &format!("{name}.sha256"));
        std::fs::write(&tmp_sum, format!("{digest}\n")).map_err(io(&tmp_sum))?;
        std::fs::rename(&tmp_sum, &sidecar).map_err(io(&sidecar))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    prune(cache_dir, &name);
    Ok(CachedFmu {
        path,
        key,
        packed: true,
    })
}

/// What identifies the bytes of a library file without reading them: its
/// length, modification and status-change times (s, ns), inode and device,
/// and the digest of the packer's other inputs (`PACKER_VERSION`,
/// `modelDescription.xml`, the documentation: they come with the code of
/// this process). Any write to the file changes its status-change time, a
/// replacement (the linker's output renamed into place) its inode. The
/// key [`pack_key`] found for it is kept in
/// `<cache>/library-<SHA-256 of the path>.stamp`.
///
/// The file system's clock is coarse (a few ms), so a write in the same
/// tick as an earlier look would leave every field unchanged: a file
/// modified or changed within the last [`STAMP_SETTLED`] gets no stamp and
/// is read and hashed on every use (git's "racily clean" rule).
struct LibraryStamp {
    file: PathBuf,
    text: String,
}

/// How old a library's modification and status-change times must be for
/// its key to be recorded ([`LibraryStamp`]).
const STAMP_SETTLED: Duration = Duration::from_secs(1);

impl LibraryStamp {
    fn new(library: &Path, meta: &std::fs::Metadata, cache_dir: &Path) -> Option<Self> {
        use std::os::unix::fs::MetadataExt;
        let settled = |secs: i64, nanos: i64| {
            let t = SystemTime::UNIX_EPOCH + Duration::new(secs.max(0) as u64, nanos.clamp(0, 999_999_999) as u32);
            SystemTime::now().duration_since(t).is_ok_and(|age| age > STAMP_SETTLED)
        };
        if !(settled(meta.mtime(), meta.mtime_nsec()) && settled(meta.ctime(), meta.ctime_nsec())) {
            return None;
        }
        let absolute = std::fs::canonicalize(library).ok()?;
        let mut inputs = Sha256::new();
        inputs.update(PACKER_VERSION.to_le_bytes());
        for (name, bytes, is_library) in entries(Vec::new()) {
            if !is_library {
                inputs.update((name.len() as u64).to_le_bytes());
                inputs.update(name.as_bytes());
                inputs.update((bytes.len() as u64).to_le_bytes());
                inputs.update(&bytes);
            }
        }
        let path_digest = hex(&Sha256::digest(absolute.as_os_str().as_encoded_bytes()));
        Some(Self {
            file: cache_dir.join(format!("library-{}.stamp", &path_digest[..32])),
            text: format!(
                "{} {} {} {} {} {} {} {} {}",
                absolute.display(),
                meta.len(),
                meta.mtime(),
                meta.mtime_nsec(),
                meta.ctime(),
                meta.ctime_nsec(),
                meta.ino(),
                meta.dev(),
                hex(&inputs.finalize())
            ),
        })
    }

    /// The key recorded for this very stamp, if any.
    fn recorded_key(&self) -> Option<String> {
        let recorded = std::fs::read_to_string(&self.file).ok()?;
        let (stamp, key) = recorded.trim_end().rsplit_once('\n')?;
        (stamp == self.text && key.len() == 64 && key.bytes().all(|b| b.is_ascii_hexdigit())).then(|| key.to_owned())
    }

    /// Records `key` (temporary file and rename; failing to is harmless).
    fn record(&self, key: &str) {
        let dir = self.file.parent().unwrap_or(Path::new("."));
        let name = self
            .file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = unique_partial(dir, &name);
        if std::fs::write(&tmp, format!("{}\n{key}\n", self.text)).is_err()
            || std::fs::rename(&tmp, &self.file).is_err()
        {
            let _ = std::fs::remove_file(&tmp);
        }
    }
}

/// Whether the file at `path` exists and its SHA-256 is the one in
/// `sidecar`.
/// The cache entry of `key` if its archive matches its digest sidecar, marked
/// used (the sidecar's mtime, for the pruning; failing to mark is harmless).
fn verified_entry(cache_dir: &Path, key: String) -> Option<CachedFmu> {
    let name = format!("{MODEL_IDENTIFIER}-{key}.fmu");
    let (path, sidecar) = (cache_dir.join(&name), cache_dir.join(format!("{name}.sha256")));
    if !verify(&path, &sidecar) {
        return None;
    }
    if let Ok(f) = std::fs::File::options().write(true).open(&sidecar) {
        let _ = f.set_modified(SystemTime::now());
    }
    Some(CachedFmu {
        path,
        key,
        packed: false,
    })
}

fn verify(path: &Path, sidecar: &Path) -> bool {
    let Ok(expected) = std::fs::read_to_string(sidecar) else {
        return false;
    };
    let Ok(bytes) = std::fs::read(path) else {
        return false;
    };
    hex(&Sha256::digest(&bytes)) == expected.trim()
}

/// A temporary name in `dir` for writing `name`, unique across processes
/// and threads (`.name.<pid>.<n>.partial`).
fn unique_partial(dir: &Path, name: &str) -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    dir.join(format!(".{name}.{}.{n}.partial", std::process::id()))
}

/// Removes cache entries beyond the [`CACHE_KEEP`] most recently used
/// (`keep` always stays), except those used within [`CACHE_GRACE`], and
/// temporary files older than that.
fn prune(dir: &Path, keep: &str) {
    let Ok(list) = std::fs::read_dir(dir) else {
        return;
    };
    let now = SystemTime::now();
    let age = |m: &std::fs::Metadata| m.modified().ok().and_then(|t| now.duration_since(t).ok());
    let mut entries = Vec::new();
    for e in list.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Ok(meta) = e.metadata() else { continue };
        if name.starts_with('.') && name.ends_with(".partial") {
            if age(&meta).is_some_and(|a| a > CACHE_GRACE) {
                let _ = std::fs::remove_file(e.path());
            }
            continue;
        }
        if name.starts_with(&format!("{MODEL_IDENTIFIER}-")) && name.ends_with(".fmu") && name != keep {
            let sidecar = dir.join(format!("{name}.sha256"));
            let used = std::fs::metadata(&sidecar).unwrap_or(meta);
            entries.push((age(&used).unwrap_or_default(), name));
        }
    }
    entries.sort();
    for (a, name) in entries.into_iter().skip(CACHE_KEEP - 1) {
        if a > CACHE_GRACE {
            let _ = std::fs::remove_file(dir.join(format!("{name}.sha256")));
            let _ = std::fs::remove_file(dir.join(&name));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in library: the packer does not look inside it.
    fn library(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    #[test]
    fn the_cache_reuses_verified_entries_and_repacks_changed_or_damaged_ones() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = tmp.path().join("cache");
        let lib = library(tmp.path(), "a.so", &[7u8; 50_000]);
        let direct = write_fmu(&lib, &tmp.path().join("direct.fmu")).unwrap();
        let reference = std::fs::read(&direct).unwrap();

        let first = cached_fmu(&lib, &cache).unwrap();
        assert!(first.packed);
        assert_eq!(first.key, pack_key(&std::fs::read(&lib).unwrap()));
        assert_eq!(
            std::fs::read(&first.path).unwrap(),
            reference,
            "the cache holds write_fmu's bytes"
        );
        let again = cached_fmu(&lib, &cache).unwrap();
        assert_eq!(
            (again.packed, &again.path),
            (false, &first.path),
            "a verified entry is reused"
        );

        // Another library: another key, another entry; the first stays.
        let other = library(tmp.path(), "b.so", &[8u8; 50_000]);
        let second = cached_fmu(&other, &cache).unwrap();
        assert!(second.packed);
        assert_ne!(second.key, first.key);
        assert!(first.path.is_file());

        // Truncated, corrupted (same length, one byte flipped), digest
        // missing: each is detected and packed again, to the same bytes.
        let damage: [&dyn Fn(&Path); 3] = [
            &|p| std::fs::write(p, &reference[..reference.len() / 2]).unwrap(),
            &|p| {
                let mut b = reference.clone();
                b[reference.len() / 3] ^= 0x20;
                std::fs::write(p, b).unwrap()
            },
            &|p| std::fs::remove_file(p.with_extension("fmu.sha256")).unwrap(),
        ];
        for (i, d) in damage.iter().enumerate() {
            d(&first.path);
            let r = cached_fmu(&lib, &cache).unwrap();
            assert!(r.packed, "damage {i} detected");
            assert_eq!(r.path, first.path);
            assert_eq!(std::fs::read(&r.path).unwrap(), reference, "damage {i} repaired");
            assert!(!cached_fmu(&lib, &cache).unwrap().packed);
        }
        let left: Vec<String> = std::fs::read_dir(&cache)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".partial"))
            .collect();
        assert!(left.is_empty(), "no temporary files left: {left:?}");
    }

    /// A library file unchanged for longer than `STAMP_SETTLED` is not
    /// read again: its recorded key is used (shown by a stamp that records
    /// another library's key); a fresh file, or one rewritten in place with
    /// the same length, is hashed.
    #[test]
    fn a_settled_library_is_not_hashed_again_and_a_rewrite_is_seen() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = tmp.path().join("cache");
        let stamps = || -> Vec<PathBuf> {
            std::fs::read_dir(&cache)
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| p.to_string_lossy().ends_with(".stamp"))
                .collect()
        };
        let lib = library(tmp.path(), "a.so", &[5u8; 40_000]);
        let other = library(tmp.path(), "b.so", &[6u8; 40_000]);
        let a = cached_fmu(&lib, &cache).unwrap();
        let b = cached_fmu(&other, &cache).unwrap();
        assert_eq!(a.key, pack_key(&[5u8; 40_000]));
        assert!(stamps().is_empty(), "fresh files get no stamp: {:?}", stamps());
        std::thread::sleep(STAMP_SETTLED + Duration::from_millis(200));
        let again = cached_fmu(&lib, &cache).unwrap();
        assert_eq!((again.key.as_str(), again.packed), (a.key.as_str(), false));
        let stamp = stamps();
        assert_eq!(stamp.len(), 1);
        let text = std::fs::read_to_string(&stamp[0]).unwrap();
        assert_eq!(text.lines().last(), Some(a.key.as_str()));
        // The stamp is what is used: made to record b's key, it gives b's entry.
        std::fs::write(&stamp[0], text.replace(&a.key, &b.key)).unwrap();
        let trusted = cached_fmu(&lib, &cache).unwrap();
        assert_eq!((trusted.key.as_str(), trusted.packed), (b.key.as_str(), false));
        // A rewrite in place, same length: the status-change time moves, the
        // stamp no longer matches, the bytes are hashed.
        std::fs::write(&lib, [7u8; 40_000]).unwrap();
        let rewritten = cached_fmu(&lib, &cache).unwrap();
        assert_eq!(rewritten.key, pack_key(&[7u8; 40_000]));
        assert!(rewritten.packed);
    }

    #[test]
    fn the_key_covers_the_library_bytes_and_nothing_else_varies() {
        let a = pack_key(b"library one");
        assert_eq!(a, pack_key(b"library one"));
        assert_ne!(a, pack_key(b"library two"));
        assert_ne!(a, pack_key(b"library one "));
        assert_eq!(a.len(), 64);
    }

    #[test]
    fn old_entries_beyond_the_kept_ones_are_pruned() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = tmp.path().join("cache");
        let old = SystemTime::now() - 2 * CACHE_GRACE;
        let mut paths = Vec::new();
        for i in 0..CACHE_KEEP + 2 {
            let lib = library(tmp.path(), &format!("{i}.so"), &[i as u8; 1000]);
            let e = cached_fmu(&lib, &cache).unwrap();
            // Entries 0 and 1 unused for longer than the grace period, the
            // others in use.
            if i < 2 {
                let s = e.path.with_extension("fmu.sha256");
                std::fs::File::options()
                    .write(true)
                    .open(&s)
                    .unwrap()
                    .set_modified(old)
                    .unwrap();
            }
            paths.push(e.path);
        }
        let alive: Vec<bool> = paths.iter().map(|p| p.is_file()).collect();
        // Adding entry 4 leaves 0 beyond the CACHE_KEEP most recent, adding
        // 5 leaves 1; both are past the grace period and go. The recent
        // ones stay even beyond CACHE_KEEP (see the next check).
        assert_eq!(alive.iter().filter(|a| **a).count(), CACHE_KEEP + 2 - 2, "{alive:?}");
        assert!(!alive[0] && !alive[1], "{alive:?}");
        let lib = library(tmp.path(), "last.so", b"last");
        cached_fmu(&lib, &cache).unwrap();
        assert!(
            paths[2..].iter().all(|p| p.is_file()),
            "entries used within the grace period stay"
        );
    }
}
