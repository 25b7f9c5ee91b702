//! `bipmirror simulate INPUT`: a rapier3d simulation of BIP2000 tracking a posture series (a CSV
//! as `solve` writes, or any recording, solved first with the default settings). Writes one CSV
//! row per input frame (`time`, simulated `q1..q25`, `tau1..tau21`, ground reaction and centre of
//! pressure per foot, the assist wrench, the ZMP), prints a summary or `--json` figures, and with
//! `--report DIR` a markdown page with PNG plots.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use bip_dynamics::floor::{FloorFix, Tracked, motion_to_track};
use bip_dynamics::series::{DEFAULT_CUTOFF_HZ, PostureSeries, determined_span};
use bip_dynamics::sim::{
    Assist, AssistGains, EventKind, Reference, RunMetrics, RunSummary, SimConfig, SimState,
    Simulation,
};
use bip_model::{Model, NQ};
use bip_study::output::{Chart, Series, Style};
use indicatif::{ProgressBar, ProgressStyle};

use super::{CliResult, report};
use crate::pipeline::simulation::GainsPreset;

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Posture CSV (`time,q1..q25`, as `solve` writes) or a recording (.c3d, .trc, .csv).
    pub input: PathBuf,
    /// The subject to solve a recording with (as `solve`).
    #[command(flatten)]
    pub subject: super::solve::SubjectArgs,
    /// CSV of the simulated frames.
    #[arg(short, long, value_name = "OUTPUT.csv")]
    pub output: Option<PathBuf>,
    /// Print the figures as JSON instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Help at the pelvis: a bounded PD wrench toward the reference pelvis pose, or none.
    #[arg(long, value_enum, default_value_t = AssistArg::Residual)]
    pub assist: AssistArg,
    /// Friction coefficient of the feet on the ground.
    #[arg(long, default_value_t = 0.8)]
    pub mu: f64,
    /// Time step [s].
    #[arg(long, default_value_t = 1e-3)]
    pub dt: f64,
    /// Low-pass cutoff of the reference before differentiation [Hz] (0: plain differences).
    #[arg(long, default_value_t = DEFAULT_CUTOFF_HZ)]
    pub cutoff: f64,
    /// No rotor inertias (armature): a human-like body instead of BIP's geared joints.
    #[arg(long)]
    pub no_armature: bool,
    /// Joint PD gains.
    #[arg(long, value_enum, default_value_t = GainsPreset::Default)]
    pub gains: GainsPreset,
    /// Largest force of the assist [N].
    #[arg(long, value_name = "N", default_value_t = AssistGains::default().force_max)]
    pub assist_force_max: f64,
    /// Largest moment of the assist [N·m].
    #[arg(long, value_name = "NM", default_value_t = AssistGains::default().moment_max)]
    pub assist_moment_max: f64,
    /// Factor on the assist's stiffness and damping (translation and rotation).
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    pub assist_stiffness: f64,
    /// Rapier substeps per step (each recomputes the multibody's mass matrix).
    #[arg(long, value_name = "N", default_value_t = SimConfig::default().substeps)]
    pub substeps: usize,
    /// Rapier PGS iterations per substep.
    #[arg(long, value_name = "N", default_value_t = SimConfig::default().pgs_iterations)]
    pub pgs_iterations: usize,
    /// A snapshot of the physics every N steps (0: none), as the window's timeline would keep.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub snapshot_every: usize,
    /// Track the postures as given: without turning each foot about its ankle out of the floor
    /// (BIP's flat foot cannot roll on a heel as a person does; `docs/dynamics.md`).
    #[arg(long)]
    pub feet_as_given: bool,
    /// Directory for a markdown report with PNG plots.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum AssistArg {
    Residual,
    None,
}

/// One output row per input frame, and what the plots need.
struct Run {
    rows: Vec<SimState>,
    reference: Vec<bip_model::Q>,
    summary: RunSummary,
    step_us: Vec<f64>,
    steps: u64,
    fell_at: Option<f64>,
    /// Times the robot was placed on the kinematics again after a gap.
    restarts: usize,
}

pub fn run(a: SimulateArgs) -> CliResult {
    let input = a.input.display().to_string();
    let (series, determined) = super::dynamics::load_postures(&a.input, &a.subject)?;
    let (series, untracked) = tracked_rows(&input, series, determined.as_deref(), !a.json);
    let model = Model::bip2000();
    let Tracked {
        mut motion,
        ground,
        fix,
        refix,
        belt_from,
    } = motion_to_track(&model, &series, a.cutoff, !a.feet_as_given)
        .map_err(|e| format!("{input}: {e}"))?;
    if fix.rows + refix.rows > 0 && !a.json {
        eprintln!(
            "{input}: feet turned out of the floor on {} frames, ankles by {:.1}° at most, {:.1}° RMS (deepest corner {:.0} → {:.0} mm); after the low-pass on {} frames, by {:.1}° at most",
            fix.rows,
            fix.max_deg,
            fix.rms_deg,
            fix.depth_before_m * 1e3,
            fix.depth_after_m * 1e3,
            refix.rows,
            refix.max_deg,
        );
    }
    // A treadmill trial is simulated on still ground, in the belt's frame (same forces).
    if belt_from.is_some() {
        let [vx, vz] = ground.velocity_m_s;
        eprintln!(
            "{input}: a treadmill trial (belt at ({vx:.2}, {vz:.2}) m/s): simulated in the belt's frame, the pelvis advancing at the belt's speed"
        );
    }
    let starts = std::mem::take(&mut motion.segment_starts);
    let mut reference = Reference::with_derivatives(motion.time, motion.q, motion.qd, motion.qdd)
        .map_err(|e| format!("{input}: {e}"))?;
    // After a gap the series says nothing of (a subject out of the volume), the simulated robot
    // is placed on the kinematics again instead of tracking the jump.
    for &t in starts.iter().skip(1) {
        reference.start_segment_at(t);
    }
    let config = SimConfig {
        dt: a.dt,
        assist: match a.assist {
            AssistArg::Residual => Assist::Residual,
            AssistArg::None => Assist::None,
        },
        mu: a.mu,
        armature: !a.no_armature,
        gains: a.gains.gains(),
        assist_gains: assist_gains(&a)?,
        substeps: a.substeps,
        pgs_iterations: a.pgs_iterations,
        snapshot_every: a.snapshot_every,
        ..SimConfig::default()
    }
    .standing_on(Some(&ground));
    let sim = Simulation::new(model, reference, config)?;
    let run = simulate(sim, !a.json)?;
    if let Some(path) = &a.output {
        std::fs::write(path, csv_text(&run.rows))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    let json = figures(&run, &config, [&fix, &refix], untracked);
    if let Some(dir) = &a.report {
        write_report(dir, &input, &run, &json)?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        print_summary(&run, &json);
    }
    Ok(())
}

/// The rows of a solved recording a simulation tracks: from the first frame whose markers
/// determine the legs and pelvis to the last ([`determined_span`]); before and after it (a subject
/// entering and leaving the volume) the postures are the solver's prior and are not simulated.
/// All rows of a posture file (it does not say), or when no frame is determined. Also the number
/// of rows left out.
fn tracked_rows(
    input: &str,
    series: PostureSeries,
    determined: Option<&[bool]>,
    say: bool,
) -> (PostureSeries, usize) {
    let n = series.len();
    match determined.and_then(determined_span) {
        Some(span) if span.len() < n => {
            if say {
                eprintln!(
                    "{input}: frames {}–{} of {n} simulated ({:.2}–{:.2} s): before and after, the markers do not determine the legs and pelvis",
                    span.start + 1,
                    span.end,
                    series.time[span.start],
                    series.time[span.end - 1]
                );
            }
            let left_out = n - span.len();
            (series.rows(span), left_out)
        }
        _ => (series, 0),
    }
}

/// The assist's gains with the bounds and stiffness factor asked for.
fn assist_gains(a: &SimulateArgs) -> Result<AssistGains, String> {
    let positive = |name: &str, v: f64| {
        if v > 0.0 && v.is_finite() {
            Ok(v)
        } else {
            Err(format!("--{name} must be a positive number, got {v}"))
        }
    };
    let g = AssistGains::default();
    let x = positive("assist-stiffness", a.assist_stiffness)?;
    Ok(AssistGains {
        kp: g.kp * x,
        kd: g.kd * x,
        kr: g.kr * x,
        dr: g.dr * x,
        force_max: positive("assist-force-max", a.assist_force_max)?,
        moment_max: positive("assist-moment-max", a.assist_moment_max)?,
    })
}

/// Steps `sim` through its reference.
fn simulate(mut sim: Simulation, progress: bool) -> Result<Run, Box<dyn std::error::Error>> {
    let times = sim.reference().times().to_vec();
    let dt = sim.config().dt;
    let total_steps = ((times[times.len() - 1] - times[0]) / dt).round() as usize;
    let bar = if progress && total_steps > 20_000 {
        ProgressBar::new(times.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} simulating [{bar:40}] {pos}/{len} frames ({per_sec}, {eta})",
        )?
        .progress_chars("=> "),
    );
    let mut rows = Vec::with_capacity(times.len());
    let mut reference = Vec::with_capacity(times.len());
    let mut metrics = RunMetrics::new();
    let mut step_us = Vec::with_capacity(total_steps + 1);
    for (k, &t) in times.iter().enumerate() {
        while sim.time() + 0.5 * dt <= t {
            let start = Instant::now();
            sim.step();
            step_us.push(start.elapsed().as_secs_f64() * 1e6);
        }
        let s = sim.state().clone();
        let r = sim.reference().sample(s.time).q;
        metrics.add(&s, &r);
        rows.push(s);
        reference.push(r);
        if k % 64 == 0 {
            bar.set_position(k as u64);
        }
    }
    bar.finish_and_clear();
    let fell_at = sim
        .events()
        .iter()
        .find(|e| e.kind == EventKind::Fell)
        .map(|e| e.time);
    Ok(Run {
        rows,
        reference,
        summary: metrics.summary(),
        step_us,
        steps: sim.steps(),
        fell_at,
        restarts: sim.reference().cuts_until(sim.time()),
    })
}

/// The output CSV: the columns of `dynamics inverse` after `time` and the simulated q.
fn csv_text(rows: &[SimState]) -> String {
    let mut s = String::from("time");
    for i in 1..=NQ {
        let _ = write!(s, ",q{i}");
    }
    for i in 1..=21 {
        let _ = write!(s, ",tau{i}");
    }
    for side in ["r", "l"] {
        for c in ["grf", "cop"] {
            for axis in ["x", "y", "z"] {
                let _ = write!(s, ",{c}_{side}_{axis}");
            }
        }
    }
    s.push_str(",res_fx,res_fy,res_fz,res_mx,res_my,res_mz,zmp_x,zmp_z\n");
    for r in rows {
        let _ = write!(s, "{}", r.time);
        for v in r.q.iter().chain(&r.tau) {
            let _ = write!(s, ",{v}");
        }
        for f in &r.feet {
            for v in f.force.iter() {
                let _ = write!(s, ",{v}");
            }
            for v in f.cop.coords.iter() {
                if f.in_contact() {
                    let _ = write!(s, ",{v}");
                } else {
                    s.push(',');
                }
            }
        }
        for v in r.assist.force.iter().chain(r.assist.moment.iter()) {
            let _ = write!(s, ",{v}");
        }
        match zmp(r) {
            Some([x, z]) => {
                let _ = write!(s, ",{x},{z}");
            }
            None => s.push_str(",,"),
        }
        s.push('\n');
    }
    s
}

/// The zero-moment point of the simulated contacts: the centre of pressure of both feet.
fn zmp(r: &SimState) -> Option<[f64; 2]> {
    let n: f64 = r.feet.iter().map(|f| f.normal.max(0.0)).sum();
    (n > 0.0).then(|| {
        let x = r
            .feet
            .iter()
            .map(|f| f.normal.max(0.0) * f.cop.x)
            .sum::<f64>()
            / n;
        let z = r
            .feet
            .iter()
            .map(|f| f.normal.max(0.0) * f.cop.z)
            .sum::<f64>()
            / n;
        [x, z]
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The `--json` figures (keys as in issue 9).
/// The `--json` figures; `turned`: the feet's turns out of the floor before and after the
/// low-pass ([`motion_to_track`]); `untracked`: the recording's frames not simulated
/// ([`tracked_rows`]).
fn figures(
    run: &Run,
    config: &SimConfig,
    turned: [&FloorFix; 2],
    untracked: usize,
) -> serde_json::Value {
    let s = &run.summary;
    let duration = match (run.rows.first(), run.rows.last()) {
        (Some(a), Some(b)) => b.time - a.time,
        _ => 0.0,
    };
    let mut sorted = run.step_us.clone();
    sorted.sort_by(f64::total_cmp);
    let wall_s: f64 = run.step_us.iter().sum::<f64>() * 1e-6;
    let torque: serde_json::Map<String, serde_json::Value> = s
        .torque_peak_nm
        .iter()
        .enumerate()
        .map(|(i, v)| (format!("q{}", i + 1), (*v).into()))
        .collect();
    serde_json::json!({
        "frames": run.rows.len(),
        "duration_s": duration,
        "dt_s": config.dt,
        "steps": run.steps,
        "realtime_factor": if wall_s > 0.0 { duration / wall_s } else { 0.0 },
        "step_us": { "median": percentile(&sorted, 0.5), "p99": percentile(&sorted, 0.99) },
        "assist": match config.assist { Assist::Residual => "residual", Assist::None => "none" },
        "fell_at_s": run.fell_at,
        "restarts_after_gaps": run.restarts,
        "untracked_frames": untracked,
        "feet_turned": { "postures": turned[0], "low_passed": turned[1] },
        "tracking": {
            "joint_rms_deg": s.joint_rms_deg,
            "joint_max_deg": s.joint_max_deg,
            "pelvis_rms_m": s.pelvis_rms_m,
            "pelvis_max_m": s.pelvis_max_m,
        },
        "residual": {
            "force_peak_n": s.force_peak_n,
            "force_rms_n": s.force_rms_n,
            "moment_peak_nm": s.moment_peak_nm,
            "moment_rms_nm": s.moment_rms_nm,
        },
        "contact": {
            "foot_slip_m": s.foot_slip_m,
            "penetration_max_m": s.penetration_max_m,
            "cop_outside_frames": s.cop_outside_frames,
        },
        "torque_peak_nm": torque,
    })
}

fn print_summary(run: &Run, j: &serde_json::Value) {
    let s = &run.summary;
    println!(
        "simulated {} frames, {:.2} s in {} steps of {} s: {:.1}× real time (step median {:.0} µs, p99 {:.0} µs)",
        j["frames"],
        j["duration_s"].as_f64().unwrap_or(0.0),
        j["steps"],
        j["dt_s"],
        j["realtime_factor"].as_f64().unwrap_or(0.0),
        j["step_us"]["median"].as_f64().unwrap_or(0.0),
        j["step_us"]["p99"].as_f64().unwrap_or(0.0)
    );
    match run.fell_at {
        Some(t) => println!("fell at {t:.3} s (restarted from the reference)"),
        None => println!("no fall"),
    }
    println!(
        "tracking: joints RMS {:.3}° (max {:.2}°), pelvis RMS {:.2} mm (max {:.1} mm)",
        s.joint_rms_deg,
        s.joint_max_deg,
        s.pelvis_rms_m * 1e3,
        s.pelvis_max_m * 1e3
    );
    println!(
        "assist ({}): force peak {:.1} N, RMS {:.1} N; moment peak {:.1} N·m, RMS {:.1} N·m",
        j["assist"].as_str().unwrap_or(""),
        s.force_peak_n,
        s.force_rms_n,
        s.moment_peak_nm,
        s.moment_rms_nm
    );
    println!(
        "contact: slip {:.1} mm, penetration {:.1} mm, centre of pressure outside the sole on {} frames",
        s.foot_slip_m * 1e3,
        s.penetration_max_m * 1e3,
        s.cop_outside_frames
    );
}

/// Markdown and PNG plots: tracking error per joint, the assist with OpenSim's residual band,
/// vertical ground force per foot, hip/knee/ankle torques, kinematic vs simulated pelvis path.
fn write_report(
    dir: &Path,
    input: &str,
    run: &Run,
    j: &serde_json::Value,
) -> Result<(), Box<dyn std::error::Error>> {
    let t: Vec<f64> = run.rows.iter().map(|r| r.time).collect();
    let joint_names = ["r ankle", "r knee", "r hip", "l ankle", "l knee", "l hip"];
    let joints = [1usize, 2, 3, 5, 6, 7];
    let err = report::over_time(
        "Tracking error (sagittal joints)",
        "simulated − reference [deg]",
        joints
            .iter()
            .zip(joint_names)
            .map(|(&i, n)| {
                report::line(
                    &format!("q{} {n}", i + 1),
                    &t,
                    run.rows
                        .iter()
                        .zip(&run.reference)
                        .map(|(r, q)| (r.q[i] - q[i]).to_degrees()),
                )
            })
            .collect(),
    );
    // OpenSim's RRA checklist: residual forces peak under 10–25 N (the band's top: 25 N).
    let residual = report::over_time(
        "Assist (residual) force at the pelvis",
        "|F| [N]",
        vec![
            report::line(
                "assist force",
                &t,
                run.rows.iter().map(|r| r.assist.force.norm()),
            ),
            report::level("RRA band (25 N)", &t, 25.0),
        ],
    );
    let grf = report::over_time(
        "Vertical ground reaction",
        "F_y [N]",
        vec![
            report::line("right foot", &t, run.rows.iter().map(|r| r.feet[0].force.y)),
            report::line("left foot", &t, run.rows.iter().map(|r| r.feet[1].force.y)),
        ],
    );
    let torques = report::over_time(
        "Joint torques (right leg, sagittal)",
        "τ [N·m]",
        [(1usize, "q2 ankle"), (2, "q3 knee"), (3, "q4 hip")]
            .iter()
            .map(|&(i, n)| report::line(n, &t, run.rows.iter().map(|r| r.tau[i])))
            .collect(),
    );
    let path = Chart {
        title: "Pelvis path (top view)".to_string(),
        x_label: "x (forward) [m]".to_string(),
        y_label: "z (right) [m]".to_string(),
        log_y: false,
        series: vec![
            Series {
                label: "kinematic".to_string(),
                points: run.reference.iter().map(|q| (q[15], q[17])).collect(),
                style: Style::Line,
            },
            Series {
                label: "simulated".to_string(),
                points: run.rows.iter().map(|r| (r.q[15], r.q[17])).collect(),
                style: Style::Line,
            },
        ],
    };
    report::write(
        dir,
        "simulation.md",
        &format!("Simulation of {input}"),
        j,
        "",
        &[
            ("tracking_error.png", err),
            ("residual.png", residual),
            ("ground_force.png", grf),
            ("torques.png", torques),
            ("pelvis_path.png", path),
        ],
    )
}
