//! TODO(owner of this module): replace this placeholder.
use super::CliResult;
#[derive(clap::Args, Default)] pub struct LiveArgs {}
#[derive(clap::Args, Default)] pub struct ViewArgs {}
pub fn live(_a: LiveArgs) -> CliResult { Err("not built yet".into()) }
pub fn view(_a: ViewArgs) -> CliResult { Err("not built yet".into()) }
