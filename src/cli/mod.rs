//! One module per subcommand: its arguments (clap) and a `run`-style entry point that returns a
//! [`CliError`]. The algorithms live in the `plugins/` crates; these modules only wire them.

pub mod calibrate;
pub mod dynamics;
pub mod files;
pub mod forces;
pub mod gui;
pub mod headless;
pub mod model;
pub mod pipe;
pub mod report;
pub mod serial;
pub mod simulate;
pub mod solve;
pub mod study;
pub mod validation;

/// What a subcommand reports to `main` on failure: one line for the user.
pub type CliError = Box<dyn std::error::Error>;
pub type CliResult = Result<(), CliError>;
