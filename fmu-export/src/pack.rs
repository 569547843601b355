//! Packing `RotorContact.fmu`: `modelDescription.xml`, the shared library as
//! `binaries/linux64/RotorContact.so`, and `documentation/index.html`
//! (generated from the same variable table as the XML).
//!
//! Entries carry the fixed zip timestamp 1980-01-01, so that packing the
//! same library twice gives the same bytes.

use std::io::Write;
use std::path::{Path, PathBuf};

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

/// Writes the FMU to `out` from the shared library at `library`, and
/// returns `out`.
pub fn write_fmu(library: &Path, out: &Path) -> Result<PathBuf, PackError> {
    let md = model_description();
    md.validate()?;
    if !library.is_file() {
        return Err(PackError::MissingLibrary {
            path: library.to_owned(),
        });
    }
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| PackError::Io { path, source }
    };
    let so = std::fs::read(library).map_err(io(library))?;
    if let Some(dir) = out.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    // Write to a temporary name and rename, so that a failed pack never
    // leaves a truncated .fmu behind.
    let tmp = out.with_extension("fmu.partial");
    let file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    let mut zip = ZipWriter::new(file);
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .last_modified_time(DateTime::default())
        .unix_permissions(0o644);
    let mut entries = vec![
        ("modelDescription.xml".to_owned(), md.to_xml().into_bytes(), options),
        (
            format!("binaries/linux64/{MODEL_IDENTIFIER}.so"),
            so,
            // Deflate level 1 for the library (some 20 MB with its line
            // tables): `rotorsim run` packs the FMU at every start, and the
            // default level 6 took about 1 s of it (issue 8); level 1 is
            // several times faster for an archive a little larger.
            options.unix_permissions(0o755).compression_level(Some(PACK_LEVEL)),
        ),
    ];
    for (path, text) in documentation_files() {
        entries.push((path, text.into_bytes(), options));
    }
    for (name, bytes, opts) in entries {
        zip.start_file(name, opts)?;
        zip.write_all(&bytes).map_err(io(&tmp))?;
    }
    zip.finish()?;
    std::fs::rename(&tmp, out).map_err(io(out))?;
    Ok(out.to_owned())
}
