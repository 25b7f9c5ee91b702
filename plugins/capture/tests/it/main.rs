//! Integration tests of bip_capture: one binary, one module per area.
mod files;
mod natnet;
mod ndi_golden;
mod net_common;
mod net_fuzz;
mod plates;
mod qtm;
mod serial;
mod synthetic;

/// This package's directory, looked up when the test runs: `cargo test` sets it, and a test
/// binary reused from another checkout that shares the target directory would otherwise read
/// the files of that checkout (or of one since deleted).
pub fn package_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
