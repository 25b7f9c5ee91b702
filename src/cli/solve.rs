//! `bipmirror solve`: the posture of every frame of a recording (C3D, TRC, CSV) or of the
//! synthetic walking subject, written as CSV (`time,q1,…,q25`, SI units) and/or an OpenSim
//! `.mot` (named coordinates, degrees for angles, then the clinical angles), with a summary or
//! `--json` statistics (per-marker residuals and outliers included). The marker set is
//! detected from the labels unless named; a subject file (`calibrate`) gives the dimensions and
//! offsets (the markers of segments whose layout in the recording differs from the subject's
//! are placed again on it, unless `--subject-offsets-as-given`), else they are calibrated on a
//! window chosen over the recording. Solve-time
//! percentiles come from the pipeline's [`Histogram`] (one definition for the whole program);
//! `--report DIR` compares the angles with a reference ([`super::validation`]).

use std::ffi::OsStr;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bip_capture::MarkerFrame;
use bip_capture::files::{self, Axis, LengthUnit, ReadOptions};
use bip_capture::synthetic::{Subject, SubjectConfig};
use bip_model::{DIMS_START, LimitSet, MarkerSet, Model, NQ, Q, is_angle};
use bip_posture::angles::difference;
use bip_posture::clinical::mot_text;
use bip_posture::{DimensionMode, Posture, ReplacedSegment, Solver, SolverConfig};

use crate::pipeline::histogram::Histogram;
use crate::pipeline::recording::{RecordingPlan, RecordingSolver, choose_set};

use super::validation::{self, Comparison};
use indicatif::{ProgressBar, ProgressStyle};

use super::CliResult;

#[derive(clap::Args)]
pub struct SolveArgs {
    /// Recording to solve (.c3d, .trc, .csv). Omit with --synthetic.
    pub input: Option<PathBuf>,
    /// Output: OUTPUT.csv and OUTPUT.mot, or only the one named by its extension.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Solve this many seconds of the synthetic walking subject instead of a file.
    #[arg(long, value_name = "SECONDS", conflicts_with = "input")]
    pub synthetic: Option<f64>,
    /// Marker noise of the synthetic subject [mm].
    #[arg(long, default_value_t = 0.0, requires = "synthetic")]
    pub noise_mm: f64,
    /// Marker set: plug-in-gait, opensim-gait2354, joint-centres, report13, all19 or a
    /// marker-set file (RON); detected from the labels when omitted (report13 for --synthetic).
    #[arg(long)]
    pub markers: Option<String>,
    #[command(flatten)]
    pub subject: SubjectArgs,
    /// Body dimensions: estimated on every frame, or calibrated once on the first frames.
    #[arg(long, value_enum, default_value_t = DimsArg::Calibrated)]
    pub dims: DimsArg,
    /// Frames of the calibration window (with --dims calibrated).
    #[arg(long, default_value_t = 300)]
    pub window: usize,
    /// Also calibrate the local offsets of user markers (with --dims calibrated; the default
    /// whenever the set has markers that are not model tags).
    #[arg(long)]
    pub calibrate_offsets: bool,
    /// Level the soles at mid-stance in the calibration (turn each foot's calibrated markers
    /// about the ankle; Plug-in Gait's "foot flat"): for the dynamics, whose contacts need the
    /// stance foot on the floor (docs/dynamics.md).
    #[arg(long)]
    pub foot_flat: bool,
    /// Joint limits: human ranges or the robot's stops.
    #[arg(long, value_enum, default_value_t = LimitsArg::Human)]
    pub limits: LimitsArg,
    /// Weight of the prior along unobserved directions [m² per unit²].
    #[arg(long)]
    pub prior_weight: Option<f64>,
    /// Gauss-Newton iterations per frame at most.
    #[arg(long)]
    pub max_iterations: Option<usize>,
    /// Lab up axis of the file (e.g. +Z), overriding what the file says.
    #[arg(long)]
    pub up_axis: Option<Axis>,
    /// Length unit of the file (m, cm, mm), overriding what the file says.
    #[arg(long)]
    pub units: Option<LengthUnit>,
    /// Print machine-readable statistics (JSON) instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Write a validation report into DIR (validation.md, knee.png, hip.png, ankle.png): BIP's
    /// clinical knee, hip and ankle angles against --reference, or against the Plug-in Gait
    /// angles the C3D itself carries.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// OpenSim's IK of the same trial (.mot) for --report.
    #[arg(long, value_name = "IK.mot", requires = "report")]
    pub reference: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DimsArg {
    Free,
    Calibrated,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LimitsArg {
    Human,
    Robot,
}

/// What `--json` prints.
#[derive(serde::Serialize)]
struct Stats {
    frames: usize,
    rate_hz: f64,
    marker_set: String,
    solve_time_us_median: f64,
    solve_time_us_p99: f64,
    solve_time_us_max: f64,
    iterations_mean: f64,
    iterations_max: u32,
    residual_rms_m: f64,
    residual_max_m: f64,
    /// Markers dropped as outliers, over all frames, and the frames restarted from standing.
    outliers: usize,
    restarted_frames: usize,
    converged_frames: usize,
    flagged_frames: usize,
    rank_deficient_frames: usize,
    held_frames: usize,
    dims_m: [f64; 4],
    calibration_rms_m: Option<f64>,
    /// Why the calibration should not be trusted (empty: trusted or no calibration).
    calibration_warnings: Vec<String>,
    /// With --subject: the segments whose markers were placed again on the recording.
    replaced_markers: Vec<ReplacedSegment>,
    /// Per marker of the set: frames used, residual RMS and max, frames dropped as outlier.
    markers: Vec<MarkerStats>,
    /// Synthetic input only: RMS error of the joint and pelvis angles against the truth.
    truth_angle_rms_deg: Option<f64>,
    /// With --report: BIP's angles against the reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    validation: Option<Vec<Comparison>>,
    outputs: Vec<PathBuf>,
}

/// Residuals of one marker over the recording.
#[derive(serde::Serialize)]
struct MarkerStats {
    label: String,
    frames_used: usize,
    residual_rms_m: f64,
    residual_max_m: f64,
    outlier_frames: usize,
}

/// Frames to solve, with the ground truth when synthetic.
struct Input {
    frames: Vec<MarkerFrame>,
    labels: Arc<[String]>,
    rate_hz: f64,
    truth: Option<Vec<Q>>,
}

pub fn run(a: SolveArgs) -> CliResult {
    let model = Model::bip2000();
    let (input, solver, postures, markers, replaced) = solve_all(&a, &model)?;

    let outputs = output_paths(&a.output);
    for path in &outputs {
        let text = if path.extension().is_some_and(|e| e == "mot") {
            let rows: Vec<(f64, Q)> = input
                .frames
                .iter()
                .zip(&postures)
                .map(|(f, p)| (f.time, p.q))
                .collect();
            mot_text(&model, "bipmirror_posture", &rows)
        } else {
            csv_text(&input.frames, &postures)
        };
        std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    let mut stats = statistics(&solver, &input, &postures, markers, replaced, outputs);
    if let Some(dir) = &a.report {
        let path = a
            .input
            .as_deref()
            .ok_or("--report needs an INPUT recording")?;
        let reference = match &a.reference {
            Some(r) => validation::opensim_mot(r)?,
            None => validation::vicon_angles(path)?,
        };
        let times: Vec<f64> = input.frames.iter().map(|f| f.time).collect();
        let qs: Vec<Q> = postures.iter().map(|p| p.q).collect();
        let comparisons = validation::compare(&reference, &times, &qs);
        stats.validation = Some(comparisons.clone());
        let trial = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        validation::write_report(
            dir,
            &trial,
            &reference,
            &times,
            &qs,
            &comparisons,
            &serde_json::to_value(&stats)?,
        )?;
    }
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&stats)?)?;
    } else {
        print_summary(&mut out, &stats)?;
    }
    Ok(())
}

/// What [`solve_all`] returns.
type Solved = (
    Input,
    Solver,
    Vec<Posture>,
    Vec<MarkerStats>,
    Vec<ReplacedSegment>,
);

/// The subject of a recording, for the commands that solve one (`solve`, `simulate`,
/// `dynamics inverse`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct SubjectArgs {
    /// Subject file from `bipmirror calibrate`: the dimensions, the marker offsets and the
    /// marker set (`solve --markers` names another).
    #[arg(long, value_name = "SUBJECT.ron")]
    pub subject: Option<PathBuf>,
    /// Keep the subject's marker offsets as given: do not place again on the recording the
    /// markers of segments whose layout in it differs from the subject's.
    #[arg(long, requires = "subject")]
    pub subject_offsets_as_given: bool,
}

/// Solves every frame of the input of `a` (calibrating first when asked): the frames, the
/// solver after the last frame, one posture per frame, each marker's residual statistics and
/// the segments whose markers were placed again.
fn solve_all(a: &SolveArgs, model: &Arc<Model>) -> Result<Solved, Box<dyn std::error::Error>> {
    let subject = a
        .subject
        .subject
        .as_deref()
        .map(bip_posture::Subject::load)
        .transpose()?;
    // The synthetic subject wears the report's tags.
    let markers = a
        .markers
        .clone()
        .or_else(|| a.synthetic.map(|_| "report13".to_string()));
    let probe = match markers.as_ref().or(subject.as_ref().map(|s| &s.marker_set)) {
        Some(n) => choose_set(Some(n), &[], model)?.0,
        None => MarkerSet::report13(model),
    };
    let input = load_input(a, model, &probe)?;
    let plan = RecordingPlan {
        markers,
        subject,
        offsets_as_given: a.subject.subject_offsets_as_given,
        cfg: solver_config(a, input.frames.len())?,
    };
    let mut ready = RecordingSolver::new(model, &plan, &input.labels)?;
    // Offline, the calibration comes first, on a window chosen over the whole recording;
    // then every frame is solved with it.
    ready.calibrate(&input.frames)?;
    if !a.json {
        for note in &ready.notes {
            eprintln!("note: {note}");
        }
    }
    let set = ready.set().clone();
    let replaced = std::mem::take(&mut ready.replaced);
    let mut solver = ready.into_solver();

    let bar = if a.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(input.frames.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} solving [{bar:40}] {pos}/{len} frames ({per_sec}, {eta})",
        )?
        .progress_chars("=> "),
    );
    let mut postures = Vec::with_capacity(input.frames.len());
    let mut sums = vec![(0usize, 0.0f64, 0.0f64, 0usize); set.len()];
    for (k, f) in input.frames.iter().enumerate() {
        postures.push(solver.solve(f));
        for (i, (r, dropped)) in solver
            .marker_residuals()
            .iter()
            .zip(solver.dropped_outliers())
            .enumerate()
        {
            if !r.is_nan() {
                sums[i].0 += 1;
                sums[i].1 += r * r;
                sums[i].2 = sums[i].2.max(*r);
            }
            sums[i].3 += usize::from(*dropped);
        }
        if k % 256 == 0 {
            bar.set_position(k as u64);
        }
    }
    bar.finish_and_clear();
    let markers = sums
        .iter()
        .zip(set.labels().iter())
        .map(|(&(n, sum2, max, outliers), label)| MarkerStats {
            label: label.clone(),
            frames_used: n,
            residual_rms_m: (sum2 / n.max(1) as f64).sqrt(),
            residual_max_m: max,
            outlier_frames: outliers,
        })
        .collect();
    Ok((input, solver, postures, markers, replaced))
}

/// The postures of a recording solved with `solve`'s default settings (as `time`, q rows), and
/// whether each frame's markers determine its legs and pelvis, for the commands that take "a
/// posture CSV or any recording"; with `subject`, as `solve --subject` does.
pub fn solve_recording(
    path: &Path,
    subject: &SubjectArgs,
) -> Result<(Vec<f64>, Vec<Q>, Vec<bool>), Box<dyn std::error::Error>> {
    use clap::{Args, FromArgMatches};
    let mut argv = vec![
        OsStr::new("solve"),
        path.as_os_str(),
        OsStr::new("-o"),
        OsStr::new("unused.csv"),
        OsStr::new("--json"),
    ];
    if let Some(s) = &subject.subject {
        argv.extend([OsStr::new("--subject"), s.as_os_str()]);
    }
    if subject.subject_offsets_as_given {
        argv.push(OsStr::new("--subject-offsets-as-given"));
    }
    let matches =
        SolveArgs::augment_args(clap::Command::new("solve")).try_get_matches_from(argv)?;
    let a = SolveArgs::from_arg_matches(&matches)?;
    let (input, _, postures, _, _) = solve_all(&a, &Model::bip2000())?;
    Ok((
        input.frames.iter().map(|f| f.time).collect(),
        postures.iter().map(|p| p.q).collect(),
        postures
            .iter()
            .map(|p| bip_posture::legs_and_pelvis_determined(p.report.flags.0, p.report.null_dofs))
            .collect(),
    ))
}

/// The solver settings of the options; the calibration window is at most the recording.
fn solver_config(
    a: &SolveArgs,
    n_frames: usize,
) -> Result<SolverConfig, Box<dyn std::error::Error>> {
    let mut cfg = SolverConfig {
        dims: match a.dims {
            DimsArg::Free => DimensionMode::Free,
            DimsArg::Calibrated => DimensionMode::Calibrated {
                window_frames: a.window.min(n_frames).max(1),
            },
        },
        limits: match a.limits {
            LimitsArg::Human => LimitSet::Human,
            LimitsArg::Robot => LimitSet::Robot,
        },
        calibrate_offsets: a.calibrate_offsets,
        foot_flat: a.foot_flat,
        ..SolverConfig::default()
    };
    if let Some(w) = a.prior_weight {
        cfg.prior_weight = w;
    }
    if let Some(n) = a.max_iterations {
        cfg.max_iterations = n;
    }
    cfg.validate()?;
    Ok(cfg)
}

fn load_input(
    a: &SolveArgs,
    model: &Arc<Model>,
    set: &MarkerSet,
) -> Result<Input, Box<dyn std::error::Error>> {
    if let Some(seconds) = a.synthetic {
        let tags = set
            .labels()
            .iter()
            .map(|l| l.strip_prefix('T').and_then(|n| n.parse::<usize>().ok()))
            .collect::<Option<Vec<usize>>>()
            .ok_or("--synthetic needs a marker set of model tags (report13 or all19)")?;
        let cfg = SubjectConfig {
            duration_s: seconds,
            noise_std_m: a.noise_mm * 1e-3,
            tags,
            ..SubjectConfig::default()
        };
        let mut subject = Subject::new(model.clone(), cfg)?;
        let n = subject.len();
        let frames: Vec<MarkerFrame> = (0..n).map(|i| subject.frame(i)).collect();
        let truth = (0..n).map(|i| subject.truth(i)).collect();
        return Ok(Input {
            labels: subject.labels(),
            rate_hz: subject.rate_hz(),
            frames,
            truth: Some(truth),
        });
    }
    let path = a
        .input
        .as_deref()
        .ok_or("give an INPUT recording or --synthetic SECONDS")?;
    let opts = ReadOptions {
        up_axis: a.up_axis,
        units: a.units,
        ..ReadOptions::default()
    };
    let rec = files::read(path, &opts)?;
    if rec.frames.is_empty() {
        return Err(format!("{} has no frames", path.display()).into());
    }
    Ok(Input {
        labels: rec.labels.clone(),
        rate_hz: rec.rate_hz,
        frames: rec.frames,
        truth: None,
    })
}

/// `out.csv` / `out.mot` as given, or both when the name has no such extension.
fn output_paths(output: &Path) -> Vec<PathBuf> {
    match output.extension().and_then(|e| e.to_str()) {
        Some("csv") | Some("mot") => vec![output.to_path_buf()],
        _ => ["csv", "mot"]
            .iter()
            .map(|ext| {
                let mut p = output.as_os_str().to_owned();
                p.push(".");
                p.push(ext);
                PathBuf::from(p)
            })
            .collect(),
    }
}

fn csv_text(frames: &[MarkerFrame], postures: &[Posture]) -> String {
    let mut s = String::from("time");
    for i in 1..=NQ {
        let _ = write!(s, ",q{i}");
    }
    s.push('\n');
    for (f, p) in frames.iter().zip(postures) {
        let _ = write!(s, "{}", f.time);
        for v in &p.q {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    s
}

fn statistics(
    solver: &Solver,
    input: &Input,
    postures: &[Posture],
    markers: Vec<MarkerStats>,
    replaced_markers: Vec<ReplacedSegment>,
    outputs: Vec<PathBuf>,
) -> Stats {
    let mut times = Histogram::default();
    for p in postures {
        times.record(p.report.solve_time_us);
    }
    let n = postures.len().max(1) as f64;
    let fitted: Vec<&Posture> = postures
        .iter()
        .filter(|p| p.report.markers_used > 0 && p.report.iterations > 0)
        .collect();
    let residual_rms = (fitted
        .iter()
        .map(|p| p.report.residual_rms_m.powi(2))
        .sum::<f64>()
        / fitted.len().max(1) as f64)
        .sqrt();
    let truth_angle_rms_deg = input.truth.as_ref().map(|truth| {
        let (mut sum, mut count) = (0.0, 0usize);
        for (p, t) in postures.iter().zip(truth) {
            let d = difference(&p.q, t);
            for i in (0..NQ).filter(|&i| is_angle(i)) {
                sum += d[i] * d[i];
                count += 1;
            }
        }
        (sum / count.max(1) as f64).sqrt().to_degrees()
    });
    let count = |bit: u32| {
        postures
            .iter()
            .filter(|p| p.report.flags.contains(bit))
            .count()
    };
    Stats {
        frames: postures.len(),
        rate_hz: input.rate_hz,
        marker_set: solver.marker_set().name().to_string(),
        solve_time_us_median: times.quantile(0.5),
        solve_time_us_p99: times.quantile(0.99),
        solve_time_us_max: times.max(),
        iterations_mean: postures
            .iter()
            .map(|p| p.report.iterations as f64)
            .sum::<f64>()
            / n,
        iterations_max: postures
            .iter()
            .map(|p| p.report.iterations)
            .max()
            .unwrap_or(0),
        residual_rms_m: residual_rms,
        residual_max_m: fitted
            .iter()
            .map(|p| p.report.residual_max_m)
            .fold(0.0, f64::max),
        outliers: postures.iter().map(|p| p.report.outliers as usize).sum(),
        restarted_frames: count(bip_posture::PostureFlags::RESTARTED),
        converged_frames: postures.iter().filter(|p| p.report.converged).count(),
        flagged_frames: postures
            .iter()
            .filter(|p| p.report.flags.is_flagged())
            .count(),
        rank_deficient_frames: count(bip_posture::PostureFlags::RANK_DEFICIENT),
        held_frames: count(bip_posture::PostureFlags::HELD_PREDICTION),
        dims_m: match solver.calibration() {
            Some(c) => c.dims,
            None => mean_dims(postures),
        },
        calibration_rms_m: solver.calibration().map(|c| c.rms_m),
        calibration_warnings: solver
            .calibration()
            .map(|c| c.warnings.clone())
            .unwrap_or_default(),
        replaced_markers,
        markers,
        truth_angle_rms_deg,
        validation: None,
        outputs,
    }
}

/// Mean of the per-frame body dimensions (free mode).
fn mean_dims(postures: &[Posture]) -> [f64; 4] {
    let mut d = [0.0; 4];
    for p in postures {
        for (k, v) in d.iter_mut().enumerate() {
            *v += p.q[DIMS_START + k] / postures.len().max(1) as f64;
        }
    }
    d
}

fn print_summary(out: &mut impl std::io::Write, s: &Stats) -> std::io::Result<()> {
    writeln!(
        out,
        "solved {} frames at {} Hz with marker set {}",
        s.frames, s.rate_hz, s.marker_set
    )?;
    writeln!(
        out,
        "  solve time: median {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        s.solve_time_us_median, s.solve_time_us_p99, s.solve_time_us_max
    )?;
    writeln!(
        out,
        "  iterations: mean {:.2}, max {}",
        s.iterations_mean, s.iterations_max
    )?;
    writeln!(
        out,
        "  residual: RMS {:.3} mm, max {:.3} mm",
        s.residual_rms_m * 1e3,
        s.residual_max_m * 1e3
    )?;
    writeln!(
        out,
        "  frames: {} converged, {} flagged ({} rank-deficient, {} held, {} restarted); {} outliers dropped",
        s.converged_frames,
        s.flagged_frames,
        s.rank_deficient_frames,
        s.held_frames,
        s.restarted_frames,
        s.outliers
    )?;
    let d = s.dims_m;
    write!(
        out,
        "  body dimensions: hip half-width {:.4} m, femur {:.4} m, tibia {:.4} m, ankle height {:.4} m",
        d[0], d[1], d[2], d[3]
    )?;
    match s.calibration_rms_m {
        Some(rms) => writeln!(out, " (calibrated, RMS {:.3} mm)", rms * 1e3)?,
        None => writeln!(out, " (mean of the per-frame estimates)")?,
    }
    for w in &s.calibration_warnings {
        writeln!(out, "  WARNING (calibration): {w}")?;
    }
    let mut worst: Vec<&MarkerStats> = s.markers.iter().filter(|m| m.frames_used > 0).collect();
    worst.sort_by(|a, b| b.residual_rms_m.total_cmp(&a.residual_rms_m));
    let listed: Vec<String> = worst
        .iter()
        .take(5)
        .map(|m| format!("{} {:.1}", m.label, m.residual_rms_m * 1e3))
        .collect();
    writeln!(
        out,
        "  largest marker residuals (RMS mm): {}",
        listed.join(", ")
    )?;
    if let Some(e) = s.truth_angle_rms_deg {
        writeln!(out, "  against the synthetic truth: angle RMS {e:.4} deg")?;
    }
    for c in s.validation.iter().flatten() {
        writeln!(
            out,
            "  {:<22} r {:.3}, offset-free RMS {:.1} deg, offset {:+.1} deg ({} samples)",
            c.angle, c.r, c.rms_deg, c.offset_deg, c.samples
        )?;
    }
    for p in &s.outputs {
        writeln!(out, "  wrote {}", p.display())?;
    }
    Ok(())
}
