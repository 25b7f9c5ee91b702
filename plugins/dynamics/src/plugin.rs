//! Bevy plugin of bip_dynamics: a simulated BIP beside the kinematic replay.
//!
//! The app writes a [`ReferencePosture`] for every posture of the session on screen (live or
//! from a recording, in time order) and sets [`SimulationTarget`] to the time it shows. The
//! simulation runs ahead on its own thread ([`Simulator`], a [`SimWorker`]), so stepping never
//! holds a frame; [`SimulatedState`] is the track's sample at the target, the state the run went
//! through at that time, however the playhead moved. How the thread takes its postures (a live
//! stream filtered causally, a recording as it comes) is its [`Feed`]; the app changes it with
//! the session ([`Simulator::use_feed`]). No renderer is needed (tests run it under
//! `MinimalPlugins`).

use crate::sim::SimConfig;
use crate::track::TrackSample;
use crate::worker::{Feed, SimWorker};
use bevy::prelude::*;
use bip_model::{Model, Q};
use std::sync::Arc;

/// At the live head the simulation is behind (it waits for the next posture, then steps, at a
/// few times real time): the newest simulated state is shown up to this far behind the target
/// [s] (the HUD says how far); further, nothing is (the playhead is beyond what has been
/// simulated).
pub const MAX_SHOWN_LAG_S: f64 = 5.0;

/// Systems that feed the simulation and read its state (in `Update`).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DynamicsSystems;

/// A posture of the kinematic replay for the simulation to track.
#[derive(Message, Clone, Copy, Debug)]
pub struct ReferencePosture {
    /// Time of the posture [s] (increasing from one message to the next).
    pub time: f64,
    pub q: Q,
    /// It follows a gap in a recording: the simulation starts over from it
    /// ([`SimWorker::start_over_at`]) instead of tracking across.
    pub start_over: bool,
}

/// The simulation thread; postures are dropped while it is off.
#[derive(Resource)]
pub struct Simulator {
    pub worker: SimWorker,
    pub enabled: bool,
    /// The postures are fed in a treadmill belt's frame (the ground, and the time from which
    /// it is: [`crate::ground::Ground::to_belt_frame`]); the samples shown are moved back to the
    /// world's.
    pub belt: Option<(crate::ground::Ground, f64)>,
    model: Arc<Model>,
    feed: Feed,
}

impl Simulator {
    /// The robot simulated.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// How the thread takes its postures.
    pub fn feed(&self) -> Feed {
        self.feed
    }

    /// Takes postures as `feed` says from now on: a new thread with the same settings, nothing
    /// simulated yet, when it differs from the running one's (as [`SimWorker::clear`] otherwise).
    pub fn use_feed(&mut self, feed: Feed) -> std::io::Result<()> {
        if feed == self.feed {
            self.worker.clear();
            return Ok(());
        }
        let config = self.worker.status().config;
        self.worker = SimWorker::start_with(self.model.clone(), config, feed)?;
        self.feed = feed;
        Ok(())
    }
}

/// The time the app shows [s]; `None`: nothing to show.
#[derive(Resource, Default, Debug, Clone, Copy, PartialEq)]
pub struct SimulationTarget(pub Option<f64>);

/// The simulated robot at the target: `None` while off, or before the simulation got (within
/// [`MAX_SHOWN_LAG_S`] of) there.
#[derive(Resource, Default, Debug, Clone, Copy)]
pub struct SimulatedState(pub Option<TrackSample>);

/// Simulates BIP beside the kinematic replay.
pub struct DynamicsPlugin {
    pub model: Arc<Model>,
    pub config: SimConfig,
    pub enabled: bool,
    /// How the postures of the first session are taken.
    pub feed: Feed,
}

impl Default for DynamicsPlugin {
    fn default() -> Self {
        Self {
            model: Model::bip2000(),
            config: SimConfig::default(),
            enabled: true,
            feed: Feed::RECORDING,
        }
    }
}

impl Plugin for DynamicsPlugin {
    fn build(&self, app: &mut App) {
        let worker = match SimWorker::start_with(self.model.clone(), self.config, self.feed) {
            Ok(w) => w,
            Err(e) => {
                eprintln!("bipmirror: the simulation thread could not start: {e}");
                return;
            }
        };
        app.add_message::<ReferencePosture>()
            .insert_resource(Simulator {
                worker,
                enabled: self.enabled,
                belt: None,
                model: self.model.clone(),
                feed: self.feed,
            })
            .init_resource::<SimulationTarget>()
            .init_resource::<SimulatedState>()
            .add_systems(
                Update,
                (feed_references, show_simulated)
                    .chain()
                    .in_set(DynamicsSystems),
            );
    }
}

fn feed_references(sim: Res<Simulator>, mut postures: MessageReader<ReferencePosture>) {
    for p in postures.read() {
        if sim.enabled {
            sim.worker.push_reference(p.time, p.q);
            if p.start_over {
                sim.worker.start_over_at(p.time);
            }
        }
    }
}

fn show_simulated(
    sim: Res<Simulator>,
    target: Res<SimulationTarget>,
    mut shown: ResMut<SimulatedState>,
) {
    shown.0 = match (sim.enabled, target.0) {
        (true, Some(t)) => sim.worker.track().covering(t, MAX_SHOWN_LAG_S).copied(),
        _ => None,
    };
    if let (Some(s), Some((ground, t0))) = (shown.0.as_mut(), sim.belt) {
        let [dx, dz] = ground.travel_m(t0, s.time);
        s.q[15] += dx as f32;
        s.q[17] += dz as f32;
    }
}
