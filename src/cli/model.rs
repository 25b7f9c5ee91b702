//! `bipmirror model …`: tools on the robot model (URDF and MJCF export).

use std::path::PathBuf;
use std::sync::Arc;

use bip_model::{Model, NOMINAL_DIMS};

use super::CliResult;

/// Model tools.
#[derive(clap::Args)]
pub struct ModelArgs {
    #[command(subcommand)]
    pub command: ModelCommand,
}

/// What to do with the model.
#[derive(clap::Subcommand)]
pub enum ModelCommand {
    /// Write the model as URDF to standard output (joints named q1_… q21_…, tags as links T01…).
    ExportUrdf(ExportUrdfArgs),
    /// Write the model as MJCF (MuJoCo): free pelvis, hinges on the joint axes, foot boxes,
    /// ground plane, Y up with gravity along -Y.
    ExportMjcf(ExportMjcfArgs),
}

/// Options of `model export-mjcf`.
#[derive(clap::Args)]
pub struct ExportMjcfArgs {
    /// The MJCF file to write.
    #[arg(short, long, value_name = "FILE.xml")]
    pub output: PathBuf,
    /// Friction coefficient of the feet and the ground.
    #[arg(long, default_value_t = 0.8)]
    pub mu: f64,
    /// No rotor inertias (armature) on the joints.
    #[arg(long)]
    pub no_armature: bool,
    #[command(flatten)]
    pub model: ExportUrdfArgs,
}

/// Options of `model export-urdf`.
#[derive(clap::Args)]
pub struct ExportUrdfArgs {
    /// Body dimensions q22..q25 in metres: hip half-width, femur, tibia, ankle height.
    #[arg(long, value_delimiter = ',', num_args = 1, value_name = "A,B,C,D")]
    pub dims: Option<Vec<f64>>,
    /// A model file (RON) instead of the built-in BIP2000.
    #[arg(long)]
    pub model: Option<PathBuf>,
}

/// Runs a `model` subcommand.
pub fn run(a: ModelArgs) -> CliResult {
    match a.command {
        ModelCommand::ExportUrdf(args) => export_urdf(args),
        ModelCommand::ExportMjcf(args) => export_mjcf(args),
    }
}

fn export_urdf(args: ExportUrdfArgs) -> CliResult {
    let (model, dims) = model_and_dims(&args)?;
    print!("{}", bip_model::urdf::export(&model, dims));
    Ok(())
}

fn export_mjcf(args: ExportMjcfArgs) -> CliResult {
    if !(args.mu.is_finite() && args.mu >= 0.0) {
        return Err(format!("--mu must be a number ≥ 0, got {}", args.mu).into());
    }
    let (model, dims) = model_and_dims(&args.model)?;
    let xml = bip_model::mjcf::export(&model, dims, args.mu, !args.no_armature)?;
    std::fs::write(&args.output, xml)
        .map_err(|e| format!("cannot write {}: {e}", args.output.display()))?;
    Ok(())
}

/// The model (built-in or from `--model`) and the body dimensions of the options.
fn model_and_dims(
    args: &ExportUrdfArgs,
) -> Result<(Arc<Model>, [f64; 4]), Box<dyn std::error::Error>> {
    let dims = parse_dims(args.dims.as_deref())?;
    let model = match &args.model {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read model file {}: {e}", path.display()))?;
            Arc::new(Model::from_ron_str(&text).map_err(|e| format!("{}: {e}", path.display()))?)
        }
        None => Model::bip2000(),
    };
    Ok((model, dims))
}

fn parse_dims(dims: Option<&[f64]>) -> Result<[f64; 4], String> {
    let Some(d) = dims else {
        return Ok(NOMINAL_DIMS);
    };
    let dims: [f64; 4] = d.try_into().map_err(|_| {
        format!(
            "--dims needs 4 values (hip half-width, femur, tibia, ankle height), got {}",
            d.len()
        )
    })?;
    if dims.iter().any(|v| !v.is_finite() || *v <= 0.0) {
        return Err(format!(
            "--dims must be positive lengths in metres, got {dims:?}"
        ));
    }
    Ok(dims)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dims_are_checked() {
        assert_eq!(parse_dims(None), Ok(NOMINAL_DIMS));
        assert_eq!(
            parse_dims(Some(&[0.1, 0.4, 0.4, 0.08])),
            Ok([0.1, 0.4, 0.4, 0.08])
        );
        assert!(parse_dims(Some(&[0.1, 0.4])).is_err());
        assert!(parse_dims(Some(&[0.1, 0.4, f64::NAN, 0.08])).is_err());
        assert!(parse_dims(Some(&[0.1, -0.4, 0.4, 0.08])).is_err());
    }
}
