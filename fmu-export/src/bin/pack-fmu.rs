//! Packs `RotorContact.fmu` from the `libfmu_export.so` built next to this
//! binary (same target directory and profile):
//!
//! ```text
//! cargo run -p fmu-export --bin pack-fmu --release [-- --out PATH]
//! ```
//!
//! Default output: `<target>/fmu/RotorContact.fmu`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Parser;

#[derive(Parser)]
#[command(about = "Packs the RotorContact FMI 2.0 Co-Simulation FMU")]
struct Args {
    /// Where to write the FMU (default: `<target>/fmu/RotorContact.fmu`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The shared library to pack (default: libfmu_export.so next to this
    /// binary).
    #[arg(long)]
    library: Option<PathBuf>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let exe = std::env::current_exe().context("cannot locate the running binary")?;
    // <target>/<profile>/pack-fmu → the profile directory and the target one.
    let profile_dir = exe.parent().context("binary has no parent directory")?.to_owned();
    let library = args.library.unwrap_or_else(|| profile_dir.join("libfmu_export.so"));
    if !library.is_file() {
        bail!(
            "{} not found: build the library with the same profile first \
             (`cargo build -p fmu-export --release`, which `cargo run -p fmu-export --bin pack-fmu --release` does)",
            library.display()
        );
    }
    let out = match args.out {
        Some(p) => p,
        None => {
            let target = profile_dir.parent().context("profile directory has no parent")?;
            target.join("fmu").join(format!("{}.fmu", fmu_export::MODEL_IDENTIFIER))
        }
    };
    let written = fmu_export::write_fmu(&library, &out)?;
    println!("{}", written.display());
    eprintln!(
        "pack-fmu: wrote {} (GUID {}, library {})",
        written.display(),
        fmu_export::guid(),
        library.display()
    );
    Ok(())
}
