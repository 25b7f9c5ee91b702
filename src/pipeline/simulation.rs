//! The simulation beside the live pipeline, without Bevy: its settings as the window and
//! `run --headless` share them, and the feed of a live posture stream into a
//! [`SimWorker`](bip_dynamics::worker::SimWorker) with the figures `run --json` reports.

use super::histogram::Histogram;
use bip_dynamics::sim::{Assist, Gains, NJ, SimConfig};
use bip_dynamics::track::SAMPLE_INTERVAL_S;
use bip_dynamics::worker::{PostureGate, SimWorker};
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
    /// 3000 N·m/rad, 60 N·m·s/rad (`bip_dynamics`' default).
    Default,
    /// 10 000 N·m/rad, 200 N·m·s/rad: tracks closely.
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

    fn gains(self) -> Gains {
        let (kp, kd) = match self {
            Self::Soft => (1000.0, 20.0),
            Self::Default => return Gains::default(),
            Self::Stiff => (10_000.0, 200.0),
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

/// A live posture stream simulated on its own thread, for `run --headless`.
pub struct LiveSimulation {
    worker: SimWorker,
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
    pub falls: usize,
    pub simulated_s: f64,
    /// Memory of the simulated track, and the same per simulated hour [MB].
    pub track_mb: f64,
    pub track_mb_per_hour: f64,
    /// Postures the simulation refused, and why the last was.
    pub refused: u64,
    pub last_error: Option<String>,
}

impl LiveSimulation {
    /// Starts the simulation thread for `model` with `settings`.
    pub fn start(model: Arc<Model>, settings: &DynamicsSettings) -> std::io::Result<Self> {
        Ok(Self {
            worker: SimWorker::start(model, settings.sim_config())?,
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
        SimulationReport {
            realtime_factor: status.realtime_factor,
            lag_ms_p50: self.lag_us.quantile(0.5) / 1e3,
            lag_ms_p99: self.lag_us.quantile(0.99) / 1e3,
            lag_ms_max: self.lag_us.max() / 1e3,
            lag_ms_end: status.lag().unwrap_or(0.0) * 1e3,
            falls: status.falls,
            simulated_s,
            track_mb,
            track_mb_per_hour: per_sample * 3600.0 / SAMPLE_INTERVAL_S / 1e6,
            refused: status.refused,
            last_error: status.last_error,
        }
    }
}
