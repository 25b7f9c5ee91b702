//! `bipmirror dynamics inverse`: the joint torques, ground reaction forces, residual wrench and
//! ZMP of every frame of a posture series (`time,q1..q25` as `solve` writes it) or of a recording
//! (solved first with `solve`'s default settings), as CSV, with a summary or `--json` statistics.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use bip_dynamics::inverse::{self, InverseConfig, InverseStats};
use bip_dynamics::series::{DEFAULT_CUTOFF_HZ, PostureSeries};
use bip_model::Model;
use indicatif::{ProgressBar, ProgressStyle};

use super::{CliError, CliResult};

#[derive(clap::Args)]
pub struct DynamicsArgs {
    #[command(subcommand)]
    pub command: DynamicsCommand,
}

#[derive(clap::Subcommand)]
pub enum DynamicsCommand {
    /// Joint torques, contact forces and the pelvis residual of a motion.
    Inverse(InverseArgs),
}

#[derive(clap::Args)]
pub struct InverseArgs {
    /// Posture CSV (`time,q1,…,q25`, as `solve` writes) or a recording (.c3d, .trc, .csv).
    pub input: PathBuf,
    /// Output CSV: time, tau1..tau21, per foot grf and cop, res_fx..res_mz, zmp_x, zmp_z.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print machine-readable statistics (JSON) instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Low-pass cutoff of the postures [Hz] (zero-phase 4th-order Butterworth); 0 for plain
    /// central differences.
    #[arg(long, default_value_t = DEFAULT_CUTOFF_HZ)]
    pub cutoff: f64,
    /// Friction coefficient of the ground.
    #[arg(long, default_value_t = InverseConfig::default().mu)]
    pub mu: f64,
}

pub fn run(a: DynamicsArgs) -> CliResult {
    match a.command {
        DynamicsCommand::Inverse(a) => run_inverse(a),
    }
}

fn run_inverse(a: InverseArgs) -> CliResult {
    let model = Model::bip2000();
    let series = load_postures(&a.input)?;
    let cfg = InverseConfig {
        cutoff_hz: a.cutoff,
        mu: a.mu,
        ..InverseConfig::default()
    };
    let bar = if a.json || series.len() < 2000 {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(series.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} inverse dynamics [{bar:40}] {pos}/{len} frames ({per_sec}, {eta})",
        )?
        .progress_chars("=> "),
    );
    let trial = inverse::run(&model, &series, &cfg, |k| bar.set_position(k as u64))
        .map_err(|e| format!("{}: {e}", a.input.display()))?;
    bar.finish_and_clear();
    std::fs::write(&a.output, trial.csv())
        .map_err(|e| format!("cannot write {}: {e}", a.output.display()))?;
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&trial.stats)?)?;
    } else {
        print_summary(&mut out, &trial.stats, &a.output)?;
    }
    Ok(())
}

/// The posture series of `path`: a posture CSV read as it is (a file whose header names `q1`, or
/// an empty one), any other recording solved with `solve`'s defaults. Errors are one line naming
/// the file (and the row).
pub fn load_postures(path: &Path) -> Result<PostureSeries, CliError> {
    let named = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let bytes = std::fs::read(path).map_err(|e| named(&e))?;
    if let Ok(text) = std::str::from_utf8(&bytes) {
        let header = text.lines().find(|l| !l.trim().is_empty());
        if header.is_none_or(|h| h.split(',').any(|c| c.trim() == "q1")) {
            return Ok(PostureSeries::parse_csv(text).map_err(|e| named(&e))?);
        }
    }
    let (time, q) = super::solve::solve_recording(path)?;
    Ok(PostureSeries::from_rows(time.into_iter().zip(q)).map_err(|e| named(&e))?)
}

fn print_summary(
    out: &mut impl std::io::Write,
    s: &InverseStats,
    path: &Path,
) -> std::io::Result<()> {
    let r = &s.residual;
    let g = &s.guidelines;
    let yes = |b: bool| if b { "met" } else { "NOT met" };
    let [vx, vz] = s.ground_velocity_m_s;
    let belt = if [vx, vz] == [0.0; 2] {
        String::new()
    } else {
        format!(", a treadmill: belt at ({vx:.2}, {vz:.2}) m/s")
    };
    writeln!(
        out,
        "inverse dynamics of {} frames (cutoff {} Hz, μ {}, ground at y = {:.4} m{belt}, {} held rows)",
        s.frames, s.cutoff_hz, s.mu, s.ground_y_m, s.held_rows
    )?;
    writeln!(
        out,
        "  residual force: peak {:.1} N ({:.1} % BW), RMS {:.1} N; moment: peak {:.1} N·m, RMS {:.1} N·m",
        r.force_peak_n, r.force_peak_pct_bw, r.force_rms_n, r.moment_peak_nm, r.moment_rms_nm
    )?;
    writeln!(
        out,
        "  OpenSim guidelines: force ≤ 5 % of peak external ({:.1} N) {}; moment ≤ 1 % COM height × peak external ({:.1} N·m) {}; {} frames outside (force), {} (moment)",
        g.force_band_n,
        yes(g.force_within_band),
        g.moment_band_nm,
        yes(g.moment_within_band),
        s.frames_outside_bands.force,
        s.frames_outside_bands.moment
    )?;
    writeln!(
        out,
        "  RRA checklist: force peak {:?}, force RMS {:?}, moment peak {:?}",
        g.rra_force_peak, g.rra_force_rms, g.rra_moment_peak
    )?;
    writeln!(
        out,
        "  time per frame: median {:.1} µs, p99 {:.1} µs",
        s.time_per_frame_us.median, s.time_per_frame_us.p99
    )?;
    writeln!(out, "  wrote {}", path.display())
}
