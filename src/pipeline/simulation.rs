//! The simulation beside the live pipeline, without Bevy: its settings as the window and
//! `run --headless` share them, and the feed of a live posture stream into a
//! [`SimWorker`](bip_dynamics::worker::SimWorker) with the figures `run --json` reports.

use super::histogram::Histogram;
use bip_dynamics::sim::{Assist, Gains, NJ, SimConfig};
use bip_dynamics::track::SAMPLE_INTERVAL_S;
use bip_dynamics::worker::{Feed, PostureGate, ReferenceFilter, SimWorker};
use bip_model::{Model, Q};
use std::sync::Arc;

/// How far to the side the simulated robot stands when side by side [m].
pub const SIDE_OFFSET_M: f64 = 0.9;

/// Joint PD gains, by name.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
pub enum GainsPreset {
    /// 1000 N·m/rad, 20 N·m·s/rad: compliant, tracks loosely.
    Soft,
    /// 10 000 N·m/rad, 200 N·m·s/rad (`bip_dynamics`' default).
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
    /// The ghost stands [`SIDE_OFFSET_M`] to the side instead of over the kinematic robot.
    pub side_by_side: bool,
}

impl Default for DynamicsSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            assist: true,
            mu: SimConfig::default().mu,
            gains: GainsPreset::Default,
            side_by_side: false,
        }
    }
}

impl DynamicsSettings {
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

/// A live posture stream simulated on its own thread, for `run --headless`: the postures are
/// low-passed causally ([`Feed::LIVE`], or as [`LIVE_CUTOFF_ENV`] says) before they are tracked,
/// and only the last minute of them is kept.
pub struct LiveSimulation {
    worker: SimWorker,
    feed: Feed,
    gate: PostureGate,
    lags: Vec<f32>,
    lag_us: Histogram,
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
            lags: Vec::new(),
            lag_us: Histogram::default(),
        })
    }

    /// A posture of the stream.
    pub fn push(&mut self, time: f64, q: &Q) {
        if self.gate.admit(time) {
            self.worker.push_reference(time, *q);
            self.gate.kept(time);
        }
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
        let track = self.worker.track();
        let simulated_s = track.span().map_or(0.0, |(a, b)| b - a);
        let track_mb = track.heap_bytes() as f64 / 1e6;
        let per_sample = size_of::<bip_dynamics::track::TrackSample>() as f64;
        let mut sums = [0.0f64; 4];
        let mut max = [0.0f64; 2];
        let mut n = 0usize;
        for s in track.range(f64::NEG_INFINITY, f64::INFINITY, 1) {
            let v = [s.residual_n, s.assist_n, s.joint_rms, s.pelvis_error].map(f64::from);
            for (sum, x) in sums.iter_mut().zip(v) {
                *sum += x * x;
            }
            max[0] = max[0].max(v[0]);
            max[1] = max[1].max(v[1]);
            n += 1;
        }
        let rms = sums.map(|x| (x / n.max(1) as f64).sqrt());
        SimulationReport {
            realtime_factor: status.realtime_factor,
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
            residual_n_max: max[0],
            assist_n_rms: rms[1],
            assist_n_max: max[1],
            joint_rms_deg: rms[2].to_degrees(),
            pelvis_rms_mm: rms[3] * 1e3,
            falls: status.falls,
            simulated_s,
            track_mb,
            track_mb_per_hour: per_sample * 3600.0 / SAMPLE_INTERVAL_S / 1e6,
            reference_mb: status.reference_bytes as f64 / 1e6,
            refused: status.refused,
            last_error: status.last_error,
        }
    }
}
