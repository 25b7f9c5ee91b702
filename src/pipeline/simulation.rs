//! The simulation beside the live pipeline, without Bevy: its settings as the window and
//! `run --headless` share them, and the feed of a live posture stream into a
//! [`SimWorker`](bip_dynamics::worker::SimWorker) with the figures `run --json` reports.

use super::histogram::Histogram;
use bip_dynamics::sim::{Assist, Gains, NJ, SimConfig};
use bip_dynamics::track::SAMPLE_INTERVAL_S;
use bip_dynamics::worker::{Feed, PostureGate, ReferenceFilter, SimWorker};
use bip_model::{Model, Q};
use std::sync::Arc;
use std::time::Duration;

/// How far to the side the simulated robot stands when side by side, by default [m].
pub const SIDE_OFFSET_M: f64 = 0.9;

/// Joint PD gains, by name.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
pub enum GainsPreset {
    /// 1000 N·m/rad, 20 N·m·s/rad: compliant, tracks loosely.
    Soft,
    /// `bip_dynamics`' default: 10 000 N·m/rad, 200 N·m·s/rad, the ankles' pitch 1500 / 100.
    Default,
    /// 30 000 N·m/rad, 600 N·m·s/rad: tracks closely.
    Stiff,
}

impl GainsPreset {
    pub const ALL: [GainsPreset; 3] = [Self::Soft, Self::Default, Self::Stiff];

    pub fn name(self) -> &'static str {
        match self {
            Self::Soft => "soft",
            Self::Default => "default",
            Self::Stiff => "stiff",
        }
    }

    /// The gains of the preset.
    pub fn gains(self) -> Gains {
        let (kp, kd) = match self {
            Self::Soft => (1000.0, 20.0),
            Self::Default => return Gains::default(),
            Self::Stiff => (30_000.0, 600.0),
        };
        Gains {
            kp: [kp; NJ],
            kd: [kd; NJ],
        }
    }
}

/// The simulation's settings in the window (saved with the session).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "gui", derive(bevy::prelude::Resource))]
#[serde(default)]
pub struct DynamicsSettings {
    /// Simulate and show the ghost.
    pub enabled: bool,
    /// The bounded pelvis assist (otherwise BIP on its own, and it may fall).
    pub assist: bool,
    /// Friction coefficient of the feet.
    pub mu: f64,
    pub gains: GainsPreset,
    /// The ghost stands [`DynamicsSettings::side_offset_m`] to the side instead of over the
    /// kinematic robot.
    pub side_by_side: bool,
    /// How far to the side (model Z) when side by side [m] ([`SIDE_OFFSET_M`] by default).
    pub side_offset_m: f64,
}

impl Default for DynamicsSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            assist: true,
            mu: SimConfig::default().mu,
            gains: GainsPreset::Default,
            side_by_side: false,
            side_offset_m: SIDE_OFFSET_M,
        }
    }
}

impl DynamicsSettings {
    /// Where the ghost stands from the kinematic robot (model Z) [m]: 0 when overlaid.
    pub fn ghost_offset_m(&self) -> f64 {
        if self.side_by_side {
            self.side_offset_m
        } else {
            0.0
        }
    }

    /// What the simulation runs with.
    pub fn sim_config(&self) -> SimConfig {
        SimConfig {
            assist: if self.assist {
                Assist::Residual
            } else {
                Assist::None
            },
            mu: self.mu,
            gains: self.gains.gains(),
            // The simulation thread keeps a track instead of snapshots.
            snapshot_every: 0,
            ..SimConfig::default()
        }
    }
}

/// Environment variable that sets the cutoff of the live postures' causal filter [Hz] (`0`: no
/// filter, as before it existed): for measurements.
pub const LIVE_CUTOFF_ENV: &str = "BIPMIRROR_LIVE_CUTOFF_HZ";

/// How long [`LiveSimulation`] waits, at a jump of the stream, for the simulation to reach the
/// posture before it (the figures of what was not reached by then are lost).
const CATCH_UP: Duration = Duration::from_secs(5);

/// A stream whose postures are farther apart in time than this has a gap [s] ...
pub const MAX_GAP_S: f64 = 0.25;
/// ... and one whose pelvis moves faster than this between two postures jumps [m/s] ...
pub const MAX_PELVIS_SPEED_MPS: f64 = 10.0;
/// ... by more than this (the noise of two solves) [m].
const JUMP_SLACK_M: f64 = 0.05;

/// Index in `Q` of the pelvis translation (q16..q18).
const PELVIS: usize = 15;

/// Tells where a posture stream breaks: a posture more than [`MAX_GAP_S`] after the previous
/// one, or whose pelvis moved faster than [`MAX_PELVIS_SPEED_MPS`] since (a looped recording or
/// walk starting over, a source back after a long gap, another subject). A simulation cannot
/// track across a break: the causal filter turns the step into a swing of huge accelerations,
/// the robot falls, is put back on a kinematics still swinging, and falls again.
#[derive(Clone, Copy, Debug, Default)]
pub struct Continuity {
    /// Time and pelvis position of the last posture taken.
    last: Option<(f64, [f64; 3])>,
}

impl Continuity {
    /// Whether the posture `q` at `time` breaks the stream. A time not after the last one, or a
    /// pelvis not finite, is neither taken nor a break (the simulation refuses those).
    pub fn breaks(&mut self, time: f64, q: &Q) -> bool {
        let pelvis = [q[PELVIS], q[PELVIS + 1], q[PELVIS + 2]];
        if !pelvis.iter().all(|x| x.is_finite()) {
            return false;
        }
        let broken = match self.last {
            None => false,
            Some((t, _)) if !(time > t) => return false,
            Some((t, p)) => {
                let dt = time - t;
                let moved = p
                    .iter()
                    .zip(&pelvis)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                dt > MAX_GAP_S || moved > JUMP_SLACK_M + MAX_PELVIS_SPEED_MPS * dt
            }
        };
        self.last = Some((time, pelvis));
        broken
    }
}

/// A live posture stream simulated on its own thread, for `run --headless`: the postures are
/// low-passed causally ([`Feed::LIVE`], or as [`LIVE_CUTOFF_ENV`] says) before they are tracked,
/// and only the last minute of them is kept. Where the stream breaks ([`Continuity`]) the
/// simulation starts again from the posture after the break, its figures so far kept.
pub struct LiveSimulation {
    worker: SimWorker,
    feed: Feed,
    gate: PostureGate,
    continuity: Continuity,
    /// Postures sent since the simulation (re)started, and the time of the last.
    sent: usize,
    last_time: f64,
    /// The figures of the simulations before the last break.
    before: Figures,
    restarts: usize,
    lags: Vec<f32>,
    lag_us: Histogram,
}

/// What a simulation's track and status add up to.
#[derive(Clone, Default)]
struct Figures {
    /// Sums of squares of the residual, assist, joint and pelvis errors, over `samples`.
    squares: [f64; 4],
    /// Largest residual and assist force.
    max: [f64; 2],
    samples: usize,
    falls: usize,
    simulated_s: f64,
    /// Wall time spent stepping [s].
    stepping_s: f64,
    refused: u64,
    last_error: Option<String>,
}

impl Figures {
    /// Adds what `worker` simulated so far.
    fn add(&mut self, worker: &SimWorker) {
        let status = worker.status().clone();
        let track = worker.track();
        let simulated_s = track.span().map_or(0.0, |(a, b)| b - a);
        for s in track.range(f64::NEG_INFINITY, f64::INFINITY, 1) {
            let v = [s.residual_n, s.assist_n, s.joint_rms, s.pelvis_error].map(f64::from);
            for (sum, x) in self.squares.iter_mut().zip(v) {
                *sum += x * x;
            }
            self.max[0] = self.max[0].max(v[0]);
            self.max[1] = self.max[1].max(v[1]);
            self.samples += 1;
        }
        self.falls += status.falls;
        self.simulated_s += simulated_s;
        if status.realtime_factor > 0.0 {
            self.stepping_s += simulated_s / status.realtime_factor;
        }
        self.refused += status.refused;
        if status.last_error.is_some() {
            self.last_error = status.last_error;
        }
    }
}

/// What `run --json` reports of the simulation (under `simulation`).
#[derive(serde::Serialize)]
pub struct SimulationReport {
    /// Simulated seconds per second of stepping.
    pub realtime_factor: f64,
    /// Lag of the simulation behind the stream when new postures arrived [ms].
    pub lag_ms_p50: f64,
    pub lag_ms_p99: f64,
    pub lag_ms_max: f64,
    /// Lag when the run ended [ms].
    pub lag_ms_end: f64,
    /// Cutoff of the causal filter of the live postures [Hz] (0: none) and its delay for slow
    /// motions [ms]: the simulated robot tracks the stream this much later, on top of the lag.
    pub filter_cutoff_hz: f64,
    pub filter_delay_ms: f64,
    /// Over the track: magnitude of the kinematics' residual force at the pelvis (RMS, max) [N],
    /// of the assist force, and the tracking errors (joint RMS [°], pelvis [mm]; RMS over the
    /// samples).
    pub residual_n_rms: f64,
    pub residual_n_max: f64,
    pub assist_n_rms: f64,
    pub assist_n_max: f64,
    pub joint_rms_deg: f64,
    pub pelvis_rms_mm: f64,
    pub falls: usize,
    /// Times the stream broke ([`Continuity`]: a loop, a long gap) and the simulation started
    /// again from the posture after the break.
    pub restarts: usize,
    pub simulated_s: f64,
    /// Memory of the simulated track, and the same per simulated hour [MB].
    pub track_mb: f64,
    pub track_mb_per_hour: f64,
    /// Memory of the postures the simulation keeps (at most the last minute) [MB].
    pub reference_mb: f64,
    /// Postures the simulation refused, and why the last was.
    pub refused: u64,
    pub last_error: Option<String>,
}

impl LiveSimulation {
    /// Starts the simulation thread for `model` with `settings`.
    pub fn start(model: Arc<Model>, settings: &DynamicsSettings) -> std::io::Result<Self> {
        let mut feed = Feed::LIVE;
        if let Ok(v) = std::env::var(LIVE_CUTOFF_ENV) {
            let bad = || {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!("{LIVE_CUTOFF_ENV}={v}: a cutoff in Hz (0: no filter) was expected"),
                )
            };
            let hz: f64 = v.trim().parse().map_err(|_| bad())?;
            feed.filter = if hz == 0.0 {
                ReferenceFilter::None
            } else if hz > 0.0 && hz.is_finite() {
                ReferenceFilter::Causal { cutoff_hz: hz }
            } else {
                return Err(bad());
            };
        }
        Ok(Self {
            worker: SimWorker::start_with(model, settings.sim_config(), feed)?,
            feed,
            gate: PostureGate::default(),
            continuity: Continuity::default(),
            sent: 0,
            last_time: 0.0,
            before: Figures::default(),
            restarts: 0,
            lags: Vec::new(),
            lag_us: Histogram::default(),
        })
    }

    /// A posture of the stream.
    pub fn push(&mut self, time: f64, q: &Q) {
        if !self.gate.admit(time) {
            return;
        }
        if self.continuity.breaks(time, q) {
            self.start_over();
        }
        self.worker.push_reference(time, *q);
        self.gate.kept(time);
        self.sent += 1;
        self.last_time = time;
    }

    /// At a break of the stream: the simulation so far is taken into the figures once it has
    /// reached the last posture (or after [`CATCH_UP`]), and the next posture starts a new one.
    fn start_over(&mut self) {
        if self.sent >= 2 {
            self.worker.finish();
            self.worker.wait_until(self.last_time, CATCH_UP);
        }
        self.collect();
        self.before.add(&self.worker);
        self.worker.clear();
        self.sent = 0;
        self.restarts += 1;
    }

    /// Takes the lags observed so far into the statistics.
    pub fn collect(&mut self) {
        self.worker.status().drain_lags(&mut self.lags);
        for lag in self.lags.drain(..) {
            self.lag_us.record(f64::from(lag) * 1e6);
        }
    }

    /// The figures so far.
    pub fn report(&mut self) -> SimulationReport {
        self.collect();
        let status = self.worker.status().clone();
        let mut f = self.before.clone();
        f.add(&self.worker);
        let track_mb = self.worker.track().heap_bytes() as f64 / 1e6;
        let per_sample = size_of::<bip_dynamics::track::TrackSample>() as f64;
        let rms = f.squares.map(|x| (x / f.samples.max(1) as f64).sqrt());
        SimulationReport {
            realtime_factor: f.simulated_s / f.stepping_s.max(1e-9),
            lag_ms_p50: self.lag_us.quantile(0.5) / 1e3,
            lag_ms_p99: self.lag_us.quantile(0.99) / 1e3,
            lag_ms_max: self.lag_us.max() / 1e3,
            lag_ms_end: status.lag().unwrap_or(0.0) * 1e3,
            filter_cutoff_hz: match self.feed.filter {
                ReferenceFilter::None => 0.0,
                ReferenceFilter::Causal { cutoff_hz } => cutoff_hz,
            },
            filter_delay_ms: self.feed.filter.delay_s() * 1e3,
            residual_n_rms: rms[0],
            residual_n_max: f.max[0],
            assist_n_rms: rms[1],
            assist_n_max: f.max[1],
            joint_rms_deg: rms[2].to_degrees(),
            pelvis_rms_mm: rms[3] * 1e3,
            falls: f.falls,
            restarts: self.restarts,
            simulated_s: f.simulated_s,
            track_mb,
            track_mb_per_hour: per_sample * 3600.0 / SAMPLE_INTERVAL_S / 1e6,
            reference_mb: status.reference_bytes as f64 / 1e6,
            refused: f.refused,
            last_error: f.last_error,
        }
    }
}

#[cfg(test)]
mod tests {
    //! Where a stream breaks: a walk at 600 Hz, noise included, never does; the walk starting
    //! over, a long gap, a jump of the solved pelvis do; postures out of time order are not
    //! taken.
    use super::*;
    use bip_capture::synthetic::{Subject, SubjectConfig};

    #[test]
    fn a_walk_continues_and_a_loop_a_gap_or_a_jump_break_it() {
        let subject = Subject::new(Model::bip2000(), SubjectConfig::default()).expect("subject");
        let at = |k: u64| (k as f64 / 600.0, subject.truth(k));
        let mut c = Continuity::default();
        for k in 0..1200 {
            let (t, mut q) = at(k);
            // A solve's noise on the pelvis (a few mm).
            q[PELVIS + 1] += if k % 2 == 0 { 0.004 } else { -0.004 };
            assert!(!c.breaks(t, &q), "frame {k}");
        }
        // Out of time order: neither taken nor a break (the next posture is compared with the
        // last one taken).
        assert!(!c.breaks(0.5, &at(0).1));
        let (t, _) = at(1200);
        // The walk starts over (the pelvis 2.4 m back).
        assert!(c.breaks(t, &at(0).1));
        assert!(!c.breaks(t + 1.0 / 600.0, &at(1).1));
        // A gap of 0.3 s, the subject standing still.
        assert!(c.breaks(t + 0.3, &at(1).1));
        // The solved pelvis 10 cm off for one frame, and back.
        let (_, mut q) = at(1);
        q[PELVIS] += 0.1;
        assert!(c.breaks(t + 0.302, &q));
        assert!(c.breaks(t + 0.304, &at(1).1));
        // A pelvis that is not a number is not taken.
        q[PELVIS] = f64::NAN;
        assert!(!c.breaks(t + 0.306, &q));
        assert!(!c.breaks(t + 0.308, &at(1).1));
    }
}
