//! Compiles the FMI 2.0 logger shim (`src/fmu/logger.c`): the callback is
//! C-variadic, which stable Rust cannot define.

fn main() {
    println!("cargo:rerun-if-changed=src/fmu/logger.c");
    cc::Build::new()
        .file("src/fmu/logger.c")
        .warnings(true)
        .compile("rotorsim_fmi2_logger");
}
