//! TODO(owner of this module): replace this placeholder.
use super::CliResult;
#[derive(clap::Args, Default)] pub struct RecoverArgs {}
#[derive(clap::Args, Default)] pub struct InspectArgs {}
#[derive(clap::Args, Default)] pub struct ConvertArgs {}
pub fn recover(_a: RecoverArgs) -> CliResult { Err("not built yet".into()) }
pub fn inspect(_a: InspectArgs) -> CliResult { Err("not built yet".into()) }
pub fn convert(_a: ConvertArgs) -> CliResult { Err("not built yet".into()) }
