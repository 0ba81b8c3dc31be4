//! Records where this build's artefacts go (OUT_DIR is target/PROFILE/build/…/out), so
//! that the module finds the plugins built beside it.
fn main() {
    let out = std::env::var("OUT_DIR").unwrap_or_default();
    println!("cargo:rustc-env=FULCRUM_PYTHON_OUT_DIR={out}");
}
