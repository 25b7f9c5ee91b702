//! `bipmirror calibrate STATIC -o SUBJECT.ron`: a subject's body dimensions and marker offsets
//! from a static trial (or any recording: the window is chosen automatically), with the fit
//! report (per-marker residuals, posterior spread and conditioning, warnings) and each marker's
//! noise (jitter, spectrum peak). `solve --subject SUBJECT.ron` uses the result.

use std::io::Write as _;
use std::path::PathBuf;

use bip_capture::files;
use bip_model::Model;

use crate::pipeline::recording::choose_set;
use bip_posture::{SolverConfig, Subject, calibrate_frames, marker_noise};

use super::CliResult;
use super::files::ReadArgs;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// Static trial (or any recording) to calibrate on: .c3d, .trc, .csv.
    pub input: PathBuf,
    /// Subject file to write (RON).
    #[arg(short, long, value_name = "SUBJECT.ron")]
    pub output: PathBuf,
    /// Marker set: a built-in name (plug-in-gait, opensim-gait2354, joint-centres, report13,
    /// all19) or a set file; detected from the labels when omitted.
    #[arg(long)]
    pub markers: Option<String>,
    /// Frames of the calibration window, chosen over the recording.
    #[arg(long, default_value_t = 60)]
    pub window: usize,
    /// Calibrate the body dimensions only (keep the set's marker positions).
    #[arg(long)]
    pub no_offsets: bool,
    /// Level the soles at mid-stance (turn each foot's calibrated markers about the ankle;
    /// Plug-in Gait's "foot flat"; all frames of a static trial are mid-stance).
    #[arg(long)]
    pub foot_flat: bool,
    /// Print the subject as JSON instead of the report.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub read: ReadArgs,
}

pub fn run(a: CalibrateArgs) -> CliResult {
    let model = Model::bip2000();
    let rec = files::read(&a.input, &a.read.options())?;
    if rec.frames.is_empty() {
        return Err(format!("{} has no frames", a.input.display()).into());
    }
    let (set, set_name) = choose_set(a.markers.as_deref(), &rec.labels, &model)?;
    set.resolve(&rec.labels)?;
    let cfg = SolverConfig {
        calibrate_offsets: !a.no_offsets,
        foot_flat: a.foot_flat,
        ..SolverConfig::default()
    };
    let c = calibrate_frames(&model, &set, &cfg, &rec.frames, a.window)?;
    let noise = marker_noise(&set, &rec.frames, rec.rate_hz);
    let subject = Subject::new(&set, &set_name, &a.input.display().to_string(), &c, &noise);
    std::fs::write(&a.output, subject.to_ron())
        .map_err(|e| format!("cannot write {}: {e}", a.output.display()))?;
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&subject)?)?;
        return Ok(());
    }
    let d = subject.dims;
    let sd = subject.dims_sd_mm;
    writeln!(
        out,
        "calibrated {} on {} frames of {} with marker set {}",
        a.output.display(),
        subject.frames_used,
        a.input.display(),
        set_name
    )?;
    writeln!(
        out,
        "  hip half-width {:.4} m ±{:.1} mm, femur {:.4} m ±{:.1} mm, tibia {:.4} m ±{:.1} mm, ankle height {:.4} m ±{:.1} mm",
        d[0], sd[0], d[1], sd[1], d[2], sd[2], d[3], sd[3]
    )?;
    writeln!(
        out,
        "  residual RMS {:.2} mm (before {:.2} mm); condition number {:.3e}",
        subject.rms_mm,
        c.rms_before_m * 1e3,
        subject.condition
    )?;
    for l in &c.feet_levelled {
        writeln!(
            out,
            "  foot flat: {} markers turned {:.1}° about the ankle (level on {} mid-stance frames)",
            model.frame_name(l.frame),
            l.turn_rad.to_degrees(),
            l.stance_frames
        )?;
    }
    writeln!(
        out,
        "  {:<16} {:>9} {:>10} {:>9}  offset [mm]",
        "marker", "RMS [mm]", "jitter[mm]", "peak[Hz]"
    )?;
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
    for m in &subject.markers {
        writeln!(
            out,
            "  {:<16} {:>9} {:>10} {:>9}  ({:.0}, {:.0}, {:.0})",
            m.label,
            opt(m.rms_mm),
            opt(m.noise.map(|n| n.jitter_mm)),
            opt(m.noise.map(|n| n.peak_hz)),
            m.offset[0] * 1e3,
            m.offset[1] * 1e3,
            m.offset[2] * 1e3
        )?;
    }
    if subject.warnings.is_empty() {
        writeln!(out, "  trusted: no warning")?;
    } else {
        for w in &subject.warnings {
            writeln!(out, "  WARNING: {w}")?;
        }
        writeln!(out, "  this calibration should not be trusted")?;
    }
    Ok(())
}
