//! TODO(owner of this module): replace this placeholder.
use super::CliResult;
#[derive(clap::Args, Default)] pub struct EmulateArgs {}
#[derive(clap::Args, Default)] pub struct RecordArgs {}
pub fn emulate(_a: EmulateArgs) -> CliResult { Err("not built yet".into()) }
pub fn record(_a: RecordArgs) -> CliResult { Err("not built yet".into()) }
