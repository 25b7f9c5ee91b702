//! TODO(owner of this module): replace this placeholder.
use super::CliResult;
#[derive(clap::Args, Default)] pub struct StudyArgs {}
pub fn run(_a: StudyArgs) -> CliResult { Err("not built yet".into()) }
