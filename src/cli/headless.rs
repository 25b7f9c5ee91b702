//! TODO(owner of this module): replace this placeholder.
use super::CliResult;
#[derive(clap::Args, Default)] pub struct RunArgs {}
pub fn run(_a: RunArgs) -> CliResult { Err("not built yet".into()) }
