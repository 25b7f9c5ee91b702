//! `bipmirror study tags|doublets|triplets|convergence|noise`: the numerical study of the 2002
//! report on the synthetic walking subject (see `bip_study`). Writes CSV, PNG and
//! markdown tables into `--out`; `--json` prints the summary statistics.

use super::CliResult;
use bip_study::StudyOptions;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct StudyArgs {
    /// Which part of the study to run.
    #[arg(value_enum)]
    pub which: Which,
    /// Output directory of the CSV, PNG and markdown files.
    #[arg(long, default_value = "docs/study")]
    pub out: PathBuf,
    /// Print the summary statistics as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Seed of the synthetic subject.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Static postures per configuration (the report used 20).
    #[arg(long, default_value_t = 20)]
    pub postures: usize,
    /// Frames of the convergence and noise studies (the report used 400).
    #[arg(long, default_value_t = 400)]
    pub frames: usize,
    /// Frame rate of the walking experiments, Hz.
    #[arg(long, default_value_t = 600.0)]
    pub rate: f64,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    Tags,
    Doublets,
    Triplets,
    Convergence,
    Noise,
}

pub fn run(a: StudyArgs) -> CliResult {
    if !(a.rate.is_finite() && a.rate > 0.0) {
        return Err(format!("--rate must be a positive number of Hz, got {}", a.rate).into());
    }
    let options = StudyOptions {
        out_dir: Some(a.out.clone()),
        seed: a.seed,
        postures: a.postures,
        frames: a.frames,
        rate_hz: a.rate,
        progress: true,
    };
    let json = match a.which {
        Which::Tags => serde_json::to_string_pretty(&bip_study::tags::run(&options)?)?,
        Which::Doublets => serde_json::to_string_pretty(&bip_study::doublets::run(&options)?)?,
        Which::Triplets => serde_json::to_string_pretty(&bip_study::triplets::run(&options)?)?,
        Which::Convergence => {
            serde_json::to_string_pretty(&bip_study::convergence::run(&options)?)?
        }
        Which::Noise => serde_json::to_string_pretty(&bip_study::noise::run(&options)?)?,
    };
    if a.json {
        println!("{json}");
    } else {
        eprintln!(
            "study {:?}: outputs written to {}",
            a.which,
            a.out.display()
        );
    }
    Ok(())
}
