//! `bipmirror dynamics inverse`: the joint torques, ground reaction forces, residual wrench and
//! ZMP of every frame of a posture series (`time,q1..q25` as `solve` writes it) or of a recording
//! (solved first with `solve`'s default settings), as CSV, with a summary or `--json` statistics,
//! and with `--report DIR` plots of the residual against OpenSim's guideline bands.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use bip_dynamics::inverse::{self, InverseConfig, InverseStats, InverseTrial};
use bip_dynamics::series::{DEFAULT_CUTOFF_HZ, PostureSeries};
use bip_model::Model;
use indicatif::{ProgressBar, ProgressStyle};

use super::{CliError, CliResult, report};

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
    /// The subject to solve a recording with (as `solve`).
    #[command(flatten)]
    pub subject: super::solve::SubjectArgs,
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
    /// Directory for a markdown report with PNG plots (torques, ground forces, the residual with
    /// OpenSim's guideline bands).
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
}

pub fn run(a: DynamicsArgs) -> CliResult {
    match a.command {
        DynamicsCommand::Inverse(a) => run_inverse(a),
    }
}

fn run_inverse(a: InverseArgs) -> CliResult {
    let model = Model::bip2000();
    let (series, _) = load_postures(&a.input, &a.subject)?;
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
    if let Some(dir) = &a.report {
        write_report(dir, &a.input, &trial)?;
    }
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&trial.stats)?)?;
    } else {
        print_summary(&mut out, &trial.stats, &a.output)?;
    }
    Ok(())
}

/// The posture series of `path`: a posture file (CSV whose header names `q1`, or an empty one;
/// our `.mot`) read as it is, any other recording solved with `solve`'s defaults, with whether
/// the markers of each frame determine its legs and pelvis
/// ([`bip_posture::legs_and_pelvis_determined`]; `None` for a posture file, which does not
/// say); a recording with `subject`'s dimensions and marker offsets (`solve --subject`). Errors
/// are one line naming the file (and the row).
pub fn load_postures(
    path: &Path,
    subject: &super::solve::SubjectArgs,
) -> Result<(PostureSeries, Option<Vec<bool>>), CliError> {
    if let Some(series) = crate::pipeline::postures::read(path, &bip_model::Model::bip2000())? {
        return Ok((series, None));
    }
    let named = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let (time, q, determined) = super::solve::solve_recording(path, subject)?;
    let series = PostureSeries::from_rows(time.into_iter().zip(q)).map_err(|e| named(&e))?;
    Ok((series, Some(determined)))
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

/// Markdown and PNG plots: the residual force and moment with OpenSim's guideline bands, the
/// vertical ground reaction per foot, the sagittal hip, knee and ankle torques of each leg.
fn write_report(dir: &Path, input: &Path, trial: &InverseTrial) -> CliResult {
    let (t, f, s) = (&trial.time, &trial.frames, &trial.stats);
    let g = &s.guidelines;
    let force = report::over_time(
        "Residual force at the pelvis",
        "|F| [N]",
        vec![
            report::line(
                "residual force",
                t,
                f.iter().map(|x| x.residual_force.norm()),
            ),
            report::level(
                &format!("5 % of peak external force ({:.1} N)", g.force_band_n),
                t,
                g.force_band_n,
            ),
            report::level("RRA: good under 10 N", t, 10.0),
            report::level("RRA: acceptable to 25 N", t, 25.0),
        ],
    );
    let moment = report::over_time(
        "Residual moment about the pelvis origin",
        "|M| [N·m]",
        vec![
            report::line(
                "residual moment",
                t,
                f.iter().map(|x| x.residual_moment.norm()),
            ),
            report::level(
                &format!(
                    "1 % of COM height × peak external force ({:.1} N·m)",
                    g.moment_band_nm
                ),
                t,
                g.moment_band_nm,
            ),
            report::level("RRA: acceptable to 75 N·m", t, 75.0),
        ],
    );
    let grf = report::over_time(
        "Vertical ground reaction",
        "F_y [N]",
        vec![
            report::line("right foot", t, f.iter().map(|x| x.feet[0].force.y)),
            report::line("left foot", t, f.iter().map(|x| x.feet[1].force.y)),
        ],
    );
    let leg = |side: &str, first: usize| {
        report::over_time(
            &format!("Joint torques ({side} leg, sagittal)"),
            "τ [N·m]",
            [(first, "ankle"), (first + 1, "knee"), (first + 2, "hip")]
                .iter()
                .map(|&(i, n)| {
                    report::line(&format!("q{} {n}", i + 1), t, f.iter().map(|x| x.tau[i]))
                })
                .collect(),
        )
    };
    let met = |b: bool| if b { "met" } else { "**not met**" };
    let notes = format!(
        "OpenSim's guidelines on this trial: peak residual force {:.1} N ≤ 5 % of the peak \
         external force ({:.1} N): {}; peak residual moment {:.1} N·m ≤ 1 % of COM height × peak \
         external force ({:.1} N·m): {}; RRA checklist: force peak {:?}, force RMS {:?} ({:.1} N), \
         moment peak {:?}. Frames outside the bands: {} (force), {} (moment) of {}.\n\n",
        s.residual.force_peak_n,
        g.force_band_n,
        met(g.force_within_band),
        s.residual.moment_peak_nm,
        g.moment_band_nm,
        met(g.moment_within_band),
        g.rra_force_peak,
        g.rra_force_rms,
        s.residual.force_rms_n,
        g.rra_moment_peak,
        s.frames_outside_bands.force,
        s.frames_outside_bands.moment,
        s.frames,
    );
    report::write(
        dir,
        "inverse_dynamics.md",
        &format!("Inverse dynamics of {}", input.display()),
        &serde_json::to_value(s)?,
        &notes,
        &[
            ("residual_force.png", force),
            ("residual_moment.png", moment),
            ("ground_force.png", grf),
            ("torques_right.png", leg("right", 1)),
            ("torques_left.png", leg("left", 5)),
        ],
    )
}
