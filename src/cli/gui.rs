//! `bipmirror` / `bipmirror live` / `bipmirror view FILE`: the window. The arguments choose the
//! source (built-in emulated subject, a device, or the subject fed directly), the marker set and
//! the solver settings; `--screenshot PATH --frames N` renders N frames, saves the picture and
//! exits. Without a display the commands say so and point to `run --headless`.

use super::{CliError, CliResult};
use crate::pipeline::lab::LabTransform;
use crate::pipeline::simulation::{DynamicsSettings, GainsPreset};
use crate::pipeline::source::{FrameOptions, Input, Labelling, SourceSpec};
use bip_capture::synthetic::SubjectConfig;
use bip_model::{LimitSet, MarkerSet, Model};
use bip_posture::{DimensionMode, SolverConfig};
use std::path::PathBuf;
use std::sync::Arc;

/// How the body dimensions are obtained (command-line form of [`DimensionMode`]).
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DimsArg {
    /// Estimated with the pose on every frame, as in the 2002 report.
    Free,
    /// Calibrated over the first frames, then fixed.
    #[default]
    Calibrated,
}

/// Which live source to use.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SourceKind {
    /// The synthetic subject streamed by the built-in NDI emulator over a pseudo-terminal and
    /// read by the real serial driver.
    #[default]
    Emulated,
    /// The synthetic subject handed to the solver directly (no serial link).
    Synthetic,
}

/// Marker set and solver settings, shared by the window and `run --headless`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct SolveOptions {
    /// Marker set: `report13`, `all19`, a lab protocol (`plug-in-gait`, `opensim-gait2354`,
    /// `joint-centres`) or a marker-set RON file (default: the subject's, else report13 live and
    /// detected from the labels for a recording).
    #[arg(long)]
    pub markers: Option<String>,
    /// Subject file from `bipmirror calibrate` (dimensions held fixed, marker offsets; its marker
    /// set unless --markers names one). Without it, a recording calibrates itself.
    #[arg(long, value_name = "SUBJECT.ron")]
    pub subject: Option<PathBuf>,
    /// A recording keeps the subject's marker offsets as given: the markers of segments whose
    /// layout in it differs from the subject's are not placed again on it.
    #[arg(long, requires = "subject")]
    pub subject_offsets_as_given: bool,
    /// How the body dimensions q22..q25 are obtained.
    #[arg(long, value_enum, default_value_t)]
    pub dims: DimsArg,
    /// Frames used to calibrate the dimensions (with `--dims calibrated`).
    #[arg(long, default_value_t = 300)]
    pub calibration_frames: usize,
    /// Use the robot's joint limits instead of the human ones.
    #[arg(long)]
    pub robot_limits: bool,
    /// Weight of the prior on unobserved directions.
    #[arg(long)]
    pub prior_weight: Option<f64>,
}

impl SolveOptions {
    pub fn solver_config(&self) -> Result<SolverConfig, CliError> {
        let mut cfg = SolverConfig {
            dims: match self.dims {
                DimsArg::Free => DimensionMode::Free,
                DimsArg::Calibrated => DimensionMode::Calibrated {
                    window_frames: self.calibration_frames,
                },
            },
            limits: if self.robot_limits {
                LimitSet::Robot
            } else {
                LimitSet::Human
            },
            ..SolverConfig::default()
        };
        if let Some(w) = self.prior_weight {
            cfg.prior_weight = w;
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

/// How markers get their labels (command-line form of [`Labelling`]).
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LabellingArg {
    /// The source's labels (NDI tool markers by index, QTM's trajectories, NatNet's set).
    #[default]
    Source,
    /// Every marker by prediction from the previous frames, within `--gate-mm` (NDI's strays
    /// and QTM's unlabelled markers included).
    Predict,
}

/// Where live frames come from and what is done to them (`live`, `run --headless`, `record`,
/// `floor`).
#[derive(clap::Args, Clone, Debug)]
pub struct InputArgs {
    /// Where frames come from.
    #[arg(long, value_enum, default_value_t)]
    pub source: SourceKind,
    /// Serial port of a real NDI tracker (overrides `--source`).
    #[arg(long, conflicts_with_all = ["qtm", "natnet", "replay"])]
    pub port: Option<String>,
    /// Qualisys QTM's real-time server, HOST[:PORT] (port 22223 by default; overrides `--source`).
    #[arg(long, conflicts_with_all = ["natnet", "replay"])]
    pub qtm: Option<String>,
    /// OptiTrack Motive's NatNet server, HOST[:PORT] (command port 1510 by default; unicast).
    #[arg(long, conflicts_with = "replay")]
    pub natnet: Option<String>,
    /// A recording (C3D, TRC, CSV) streamed as a live source at its own rate.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// Speed of `--replay` (1 = the recording's own rate).
    #[arg(long, default_value_t = 1.0)]
    pub replay_speed: f64,
    /// Names of the stream's markers in order, comma-separated (replacing the source's, e.g.
    /// NDI's T01...).
    #[arg(long, value_delimiter = ',')]
    pub labels: Option<Vec<String>>,
    /// How markers get their labels.
    #[arg(long, value_enum, default_value_t)]
    pub labelling: LabellingArg,
    /// Gate of `--labelling predict` (mm): farther from every prediction, a marker is a ghost.
    #[arg(long, default_value_t = 50.0)]
    pub gate_mm: f64,
    /// Camera-to-lab transform applied to every frame (from `bipmirror floor`).
    #[arg(long, value_name = "LAB.ron")]
    pub lab: Option<PathBuf>,
    /// Frame rate of an NDI tracker that does not report it (Hz).
    #[arg(long)]
    pub device_rate: Option<f64>,
    /// Reset an NDI tracker by a NUL byte instead of a line BREAK (ptys, where a BREAK does
    /// not travel).
    #[arg(long)]
    pub nul_reset: bool,
    /// Standard deviation of the noise on the synthetic markers (mm).
    #[arg(long, default_value_t = 0.5)]
    pub noise_mm: f64,
    /// Walking speed of the synthetic subject (m/s).
    #[arg(long, default_value_t = 1.2)]
    pub speed: f64,
}

impl Default for InputArgs {
    fn default() -> Self {
        InputArgs {
            source: SourceKind::default(),
            port: None,
            qtm: None,
            natnet: None,
            replay: None,
            replay_speed: 1.0,
            labels: None,
            labelling: LabellingArg::default(),
            gate_mm: 50.0,
            lab: None,
            device_rate: None,
            nul_reset: false,
            noise_mm: 0.5,
            speed: 1.2,
        }
    }
}

/// How long the synthetic subject of a live source or an emulator walks before it starts over
/// [s]: a day, so that a stream never jumps back to the start of the walk (which the
/// simulation beside it would see as a break).
pub const WALK_S: f64 = 24.0 * 3600.0;

impl InputArgs {
    /// The source these arguments describe (no subject: that is the solver's).
    pub fn spec(&self) -> Result<SourceSpec, CliError> {
        let subject = SubjectConfig {
            speed_mps: self.speed,
            noise_std_m: self.noise_mm / 1000.0,
            duration_s: WALK_S,
            ..SubjectConfig::default()
        };
        let input = if let Some(port) = &self.port {
            Input::Device {
                port: port.clone(),
                rate_hz: self.device_rate,
                nul_reset: self.nul_reset,
            }
        } else if let Some(addr) = &self.qtm {
            Input::Qtm { addr: addr.clone() }
        } else if let Some(addr) = &self.natnet {
            Input::NatNet { addr: addr.clone() }
        } else if let Some(path) = &self.replay {
            Input::Replay {
                path: path.clone(),
                speed: self.replay_speed,
            }
        } else {
            match self.source {
                SourceKind::Emulated => Input::Emulated(subject),
                SourceKind::Synthetic => Input::Synthetic(subject),
            }
        };
        if self.labelling == LabellingArg::Predict
            && !(self.gate_mm.is_finite() && self.gate_mm > 0.0)
        {
            return Err(
                format!("--gate-mm must be a positive length, got {}", self.gate_mm).into(),
            );
        }
        let frames = FrameOptions {
            labels: self.labels.clone(),
            labelling: match self.labelling {
                LabellingArg::Source => Labelling::Source,
                LabellingArg::Predict => Labelling::Predict {
                    gate_m: self.gate_mm / 1000.0,
                },
            },
            lab: self.lab.as_deref().map(LabTransform::load).transpose()?,
        };
        Ok(SourceSpec {
            input,
            frames,
            subject_dims: None,
        })
    }
}

/// The live source and its solver settings.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct SourceArgs {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub solve: SolveOptions,
}

impl SourceArgs {
    /// The source, model, marker set and solver settings these arguments describe; with
    /// `--subject`, the set carries the subject's marker offsets and the source its dimensions.
    pub fn resolve(&self) -> Result<(SourceSpec, Arc<Model>, MarkerSet, SolverConfig), CliError> {
        let model = Model::bip2000();
        let subject = self
            .solve
            .subject
            .as_deref()
            .map(bip_posture::Subject::load)
            .transpose()?;
        let (set, note) = crate::pipeline::recording::subject_set(
            self.solve.markers.as_deref(),
            subject.as_ref(),
            &model,
            || Ok(MarkerSet::report13(&model)),
        )?;
        if let Some(note) = note {
            eprintln!("note: {note}");
        }
        let cfg = self.solve.solver_config()?;
        let mut spec = self.input.spec()?;
        spec.subject_dims = subject.map(|s| s.dims);
        Ok((spec, model, set, cfg))
    }
}

/// The simulated BIP beside the kinematic replay (the window and `run --headless`).
#[derive(clap::Args, Clone, Debug)]
pub struct DynamicsArgs {
    /// Do not simulate BIP beside the kinematic replay.
    #[arg(long)]
    pub no_simulation: bool,
    /// Simulate without the pelvis assist: BIP on its own (it may fall).
    #[arg(long)]
    pub no_assist: bool,
    /// Friction coefficient of the feet on the ground.
    #[arg(long, default_value_t = DynamicsSettings::default().mu)]
    pub mu: f64,
    /// Joint PD gains of the simulation's controller.
    #[arg(long, value_enum, default_value_t = GainsPreset::Default)]
    pub gains: GainsPreset,
    /// Show the simulated robot beside the kinematic one instead of over it.
    #[arg(long)]
    pub side_by_side: bool,
}

impl Default for DynamicsArgs {
    fn default() -> Self {
        let d = DynamicsSettings::default();
        Self {
            no_simulation: !d.enabled,
            no_assist: !d.assist,
            mu: d.mu,
            gains: d.gains,
            side_by_side: d.side_by_side,
        }
    }
}

impl DynamicsArgs {
    /// The settings these arguments describe.
    pub fn settings(&self) -> Result<DynamicsSettings, CliError> {
        if !(self.mu.is_finite() && self.mu >= 0.0) {
            return Err(format!("--mu must be a number ≥ 0, got {}", self.mu).into());
        }
        Ok(DynamicsSettings {
            enabled: !self.no_simulation,
            assist: !self.no_assist,
            mu: self.mu,
            gains: self.gains,
            side_by_side: self.side_by_side,
            ..DynamicsSettings::default()
        })
    }
}

/// Render N frames, save a screenshot and exit.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ScreenshotArgs {
    /// Save a screenshot of the window to this PNG and exit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Frames to render before the screenshot.
    #[arg(long, default_value_t = 120)]
    pub frames: u32,
}

#[cfg(feature = "gui")]
impl ScreenshotArgs {
    fn plan(&self) -> Option<crate::app::ScreenshotPlan> {
        self.screenshot
            .clone()
            .map(|path| crate::app::ScreenshotPlan {
                path,
                frames: self.frames.max(1),
            })
    }
}

#[derive(clap::Args, Clone, Debug, Default)]
pub struct LiveArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub dynamics: DynamicsArgs,
    #[command(flatten)]
    pub screenshot: ScreenshotArgs,
}

#[derive(clap::Args, Clone, Debug)]
pub struct ViewArgs {
    /// A recording (C3D, TRC or CSV), a posture file (`time,q1..q25` CSV as `solve` writes, or
    /// its `.mot`) or a saved session (its `.json`).
    pub file: PathBuf,
    /// Open paused at this time, in seconds from the recording's first frame.
    #[arg(long, value_name = "SECONDS")]
    pub at: Option<f64>,
    #[command(flatten)]
    pub solve: SolveOptions,
    #[command(flatten)]
    pub dynamics: DynamicsArgs,
    #[command(flatten)]
    pub screenshot: ScreenshotArgs,
}

/// Where to go when there is no window to open.
const HEADLESS_HINT: &str =
    "run the same pipeline without a window with `bipmirror run --headless --seconds 10`";

pub fn live(a: LiveArgs) -> CliResult {
    #[cfg(feature = "gui")]
    return window(&a.screenshot, || {
        let (spec, model, set, cfg) = a.source.resolve()?;
        Ok(crate::app::Launch::Live {
            spec,
            model,
            set,
            cfg,
            dynamics: a.dynamics.settings()?,
        })
    });
    #[cfg(not(feature = "gui"))]
    without_gui(a)
}

pub fn view(a: ViewArgs) -> CliResult {
    #[cfg(feature = "gui")]
    return window(&a.screenshot, || {
        use crate::app::session::Opened;
        let model = Model::bip2000();
        let subject = a
            .solve
            .subject
            .as_deref()
            .map(bip_posture::Subject::load)
            .transpose()?;
        let (opened, markers, cfg, dynamics) = if crate::app::save::is_session(&a.file) {
            let (recording, set, cfg, dynamics) = crate::app::save::open_session(&a.file, &model)?;
            let opened = Opened::Recording {
                name: a.file.display().to_string(),
                recording,
                plates: None,
            };
            (opened, Some(set.name().to_string()), cfg, dynamics)
        } else {
            (
                Opened::read(&a.file)?,
                a.solve.markers.clone(),
                a.solve.solver_config()?,
                a.dynamics.settings()?,
            )
        };
        Ok(crate::app::Launch::Replay {
            opened,
            model,
            options: crate::app::session::ReplayOptions {
                markers,
                subject,
                offsets_as_given: a.solve.subject_offsets_as_given,
            },
            start_at: a.at.map(crate::app::session::StartAt::new).transpose()?,
            cfg,
            dynamics,
        })
    });
    #[cfg(not(feature = "gui"))]
    without_gui(a)
}

/// Opens the window on what `launch` prepares, once a display and an adapter are known.
#[cfg(feature = "gui")]
fn window(
    screenshot: &ScreenshotArgs,
    launch: impl FnOnce() -> Result<crate::app::Launch, CliError>,
) -> CliResult {
    check_display()?;
    crate::app::run(launch()?, screenshot.plan())
}

/// A display and a graphics adapter, or the one line that says which is missing.
#[cfg(feature = "gui")]
fn check_display() -> CliResult {
    let has = |v: &str| std::env::var_os(v).is_some_and(|s| !s.is_empty());
    if !(has("DISPLAY") || has("WAYLAND_DISPLAY")) {
        return Err(format!(
            "no display found (DISPLAY and WAYLAND_DISPLAY are unset): {HEADLESS_HINT}"
        )
        .into());
    }
    crate::app::gpu::check_adapter()
        .map(|adapter| eprintln!("bipmirror: rendering on {adapter}"))
        .map_err(|why| format!("{why}: {HEADLESS_HINT}").into())
}

#[cfg(not(feature = "gui"))]
fn without_gui<A>(_: A) -> CliResult {
    Err(format!("this bipmirror was built without the `gui` feature; {HEADLESS_HINT}").into())
}
