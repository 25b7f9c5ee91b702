//! # bip_study: the numerical study of the 2002 report
//!
//! Part II ch. 3 of the report, reproduced on the synthetic walking subject (`bip_capture`)
//! with the real-time solver (`bip_posture`). It writes reports (CSV, PNG plots, markdown
//! tables, progress bars), so it lives beside the solver rather than in it.
//!
//! * [`tags`]: each single marker hidden (Annexe H);
//! * [`doublets`]: all 78 pairs of the 13 markers hidden: rank of the approximated Hessian JᵀJ
//!   (Fig. 3.2), error against rank (Fig. 3.3, 3.4), and each pair hidden for 1 s of walking;
//! * [`triplets`]: the two triplets of Fig. 3.5, then one more marker hidden;
//! * [`convergence`]: error per iteration over 400 frames, without and with occlusion
//!   (Fig. 3.6, 3.7);
//! * [`noise`]: error against marker noise (Fig. 3.8).
//!
//! Each study returns a serialisable summary and, when [`StudyOptions::out_dir`] is set, writes a
//! CSV, a PNG plot and a markdown table there. [`output`] holds the chart and table writers the
//! command-line reports share.
//!
//! ```
//! // The 78 hidden pairs of the report's Fig. 3.2, in its order: "(2 1)", "(5 1)", "(5 2)", …
//! let pairs = bip_study::doublet_indices();
//! assert_eq!(pairs.len(), 78);
//! assert_eq!(&pairs[..3], &[(0, 1), (0, 2), (1, 2)]);
//! ```

pub mod convergence;
pub mod doublets;
mod hidden;
mod metrics;
pub mod noise;
pub mod output;
mod postures;
pub mod rank;
mod reconstruct;
pub mod tags;
pub mod triplets;

pub use hidden::HiddenResult;
pub use metrics::QError;
pub use rank::{Spectrum, spectrum};

use bip_capture::synthetic::SyntheticError;
use std::path::PathBuf;

/// What every study needs to know.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyOptions {
    /// Where the CSV, PNG and markdown files go; `None` writes nothing.
    pub out_dir: Option<PathBuf>,
    /// Seed of the synthetic subject (noise, random gaps).
    pub seed: u64,
    /// Static postures per configuration (the report used 20).
    pub postures: usize,
    /// Frames of the convergence and noise studies (the report used 400).
    pub frames: usize,
    /// Frame rate of the walking (tracking) experiments, Hz.
    pub rate_hz: f64,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for StudyOptions {
    fn default() -> Self {
        StudyOptions {
            out_dir: Some(PathBuf::from("docs/study")),
            seed: 1,
            postures: 20,
            frames: 400,
            rate_hz: 600.0,
            progress: false,
        }
    }
}

/// Errors of the study runs (configuration of the subject, writing outputs).
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot draw {path}: {message}")]
    Plot { path: PathBuf, message: String },
    #[error("synthetic subject: {0}")]
    Subject(#[from] SyntheticError),
    #[error("{what} must be at least {min}, got {value}")]
    TooSmall {
        what: &'static str,
        value: usize,
        min: usize,
    },
}

/// The 13 tags of the report, in the order of its figures (1-based tag numbers).
pub const TAGS: [usize; 13] = bip_capture::synthetic::REPORT_TAGS;

/// All 78 pairs of the 13 tags as (i, j) indices into [`TAGS`], i < j, in the report's
/// order (Fig. 3.2 lists "(2 1)", "(5 1)", "(5 2)", …: by second tag, then first).
pub fn doublet_indices() -> Vec<(usize, usize)> {
    let mut pairs = Vec::with_capacity(78);
    for j in 1..TAGS.len() {
        for i in 0..j {
            pairs.push((i, j));
        }
    }
    pairs
}

fn progress_bar(options: &StudyOptions, total: u64, what: &str) -> indicatif::ProgressBar {
    if !options.progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg:12} [{bar:40}] {pos}/{len} {elapsed_precise} (eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}
