//! TODO(owner of this module): replace this placeholder.
use super::CliResult;
#[derive(clap::Args, Default)] pub struct ModelArgs {}
pub fn run(_a: ModelArgs) -> CliResult { Err("not built yet".into()) }
