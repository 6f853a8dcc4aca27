//! Puts memory.x where the linker (cortex-m-rt's link.x) finds it, and compiles the weld spec
//! in: the spec file named by `WELDSTEREO_SPEC` at build time (a path relative to this folder,
//! or absolute; default `spec.toml` here), in the format `weldstereo run --spec` reads, becomes
//! `$OUT_DIR/spec.rs`, one `SpecSource` constant. It is checked here, for both joints, so a bad
//! spec fails the build with the file and field named, never the firmware at run time.
use std::path::{Path, PathBuf};
use weldstereo_core::quality::{Joint, SpecSource};

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default());
    let memory = include_bytes!("memory.x");
    if std::fs::write(out.join("memory.x"), memory).is_ok() {
        println!("cargo:rustc-link-search={}", out.display());
    }
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-env-changed=WELDSTEREO_SPEC");
    let spec = std::env::var_os("WELDSTEREO_SPEC").map_or("spec.toml".into(), PathBuf::from);
    println!("cargo:rerun-if-changed={}", spec.display());
    let code = match compile(&spec) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: WELDSTEREO_SPEC: {}: {e}", spec.display());
            std::process::exit(1);
        }
    };
    if let Err(e) = std::fs::write(out.join("spec.rs"), code) {
        eprintln!("error: cannot write spec.rs: {e}");
        std::process::exit(1);
    }
}

/// The spec file as Rust: `SpecSource`'s derived `Debug` is its struct expression.
fn compile(path: &Path) -> Result<String, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read: {e}"))?;
    let source: SpecSource = toml::from_str(&text).map_err(|e| e.message().to_string())?;
    for joint in [Joint::Butt, Joint::Fillet] {
        source.build(joint).map_err(|e| e.to_string())?;
    }
    let name = source
        .standard
        .map_or("none".to_string(), |s| s.to_string());
    Ok(format!(
        "use weldstereo_core::quality::{{Level::*, SpecSource, Standard::*, Tolerance}};\n\
         /// The spec compiled in (`{}`).\n\
         pub const SPEC: SpecSource = {source:?};\n\
         /// Its standard, as on the command line.\n\
         pub const STANDARD: &str = {name:?};\n",
        path.display()
    ))
}
