//! # bip_testkit: the shared data and the Python oracles, for tests
//!
//! Interop and shared-data tests need things outside the code: `../shared/data` (or
//! `BIPMIRROR_DATA`) and Python packages (ezc3d, ndicapi, pin, mujoco). On a developer's machine
//! a test without them says so and returns; with `BIPMIRROR_STRICT=1` (set by `.ci/run`) a
//! missing one is a failure, so CI cannot pass a test that compared nothing.
//!
//! [`alloc`] is the counting allocator of the no-allocation tests.
//!
//! ```no_run
//! if let Some(dir) = bip_testkit::shared_data() {
//!     let _trial = dir.join("walking/opensim-core-c3d/walking2.c3d");
//! }
//! if bip_testkit::python(&["ezc3d"]) {
//!     // run the python oracle
//! }
//! ```

pub mod alloc;

use std::path::PathBuf;
use std::process::Command;

/// True when a missing oracle or data folder must fail the test (`BIPMIRROR_STRICT=1`).
pub fn strict() -> bool {
    std::env::var("BIPMIRROR_STRICT").is_ok_and(|v| v == "1")
}

/// Reports a missing prerequisite: a panic under [`strict`], a printed skip otherwise.
fn missing(what: &str) {
    assert!(!strict(), "BIPMIRROR_STRICT=1 and {what}");
    eprintln!("SKIPPED: {what}");
}

/// The shared data folder: `BIPMIRROR_DATA`, or `shared/data` beside the checkout (found from
/// the workspace root, two levels above every crate). `None` (after saying why) when absent.
pub fn shared_data() -> Option<PathBuf> {
    let dir = std::env::var_os("BIPMIRROR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_dir().join("../shared/data"));
    if dir.is_dir() {
        Some(dir)
    } else {
        missing(&format!(
            "the shared data is not at {} (set BIPMIRROR_DATA)",
            dir.display()
        ));
        None
    }
}

/// The workspace root of the running test: from the runtime `CARGO_MANIFEST_DIR` (a test binary
/// reused from another checkout must read this checkout's files), else this crate's build-time
/// location.
pub fn workspace_dir() -> PathBuf {
    let crate_dir = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    crate_dir
        .ancestors()
        .find(|d| d.join("Cargo.lock").is_file())
        .map(PathBuf::from)
        .unwrap_or(crate_dir)
}

/// True when `python3` imports every module in `modules`; otherwise says which is missing (a
/// failure under [`strict`]).
pub fn python(modules: &[&str]) -> bool {
    let code = modules
        .iter()
        .map(|m| format!("import {m}"))
        .collect::<Vec<_>>()
        .join("; ");
    match Command::new("python3").args(["-c", &code]).output() {
        Ok(o) if o.status.success() => true,
        Ok(o) => {
            missing(&format!(
                "python3 cannot import {} ({})",
                modules.join(", "),
                String::from_utf8_lossy(&o.stderr).trim()
            ));
            false
        }
        Err(e) => {
            missing(&format!("python3 cannot be run ({e})"));
            false
        }
    }
}
