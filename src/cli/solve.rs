//! TODO(owner of this module): replace this placeholder.
use super::CliResult;
#[derive(clap::Args, Default)] pub struct SolveArgs {}
pub fn run(_a: SolveArgs) -> CliResult { Err("not built yet".into()) }
