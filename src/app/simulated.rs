//! The simulated BIP beside the kinematic one. The postures of the session on screen feed the
//! simulation (bip_dynamics' plugin, on its own thread), the playhead's time is its target, and a
//! second robot, the ghost, shows the simulated state there, overlaid or beside the kinematic
//! one. [`DynamicsSettings`] (on/off, assist, μ, gains, side by side) is saved with the session.

use super::session::{Displayed, SessionSystems};
pub use crate::pipeline::simulation::{DynamicsSettings, GainsPreset, SIDE_OFFSET_M};
use bevy::prelude::*;
use bip_dynamics::plugin::{
    DynamicsPlugin, DynamicsSystems, ReferencePosture, SimulatedState, SimulationTarget, Simulator,
};
use bip_dynamics::worker::PostureGate;
use bip_model::plugin::{Robot, spawn_robot};
use bip_model::{Model, NQ};
use bip_timeline::plugin::SessionTimeline;
use std::sync::Arc;

/// Postures fed to the simulation per app frame at most (a long pause buffer is fed over a few
/// frames when the simulation is switched on).
const FEED_PER_FRAME: usize = 20_000;

/// The ghost robot's root entity.
#[derive(Resource, Clone, Copy)]
pub struct GhostRobot(pub Entity);

/// Marks the ghost robot's root (its shapes are drawn translucent).
#[derive(Component)]
pub struct Ghost;

/// Asks the simulation to restart from the kinematics at the time shown.
#[derive(Message, Clone, Copy, Debug)]
pub struct RestartHere;

/// The simulation beside the replay (no renderer needed).
pub struct SimulatedPlugin {
    pub model: Arc<Model>,
    pub settings: DynamicsSettings,
}

impl Plugin for SimulatedPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(DynamicsPlugin {
            model: self.model.clone(),
            config: self.settings.sim_config(),
            enabled: self.settings.enabled,
        })
        .insert_resource(self.settings)
        .init_resource::<Fed>()
        .add_message::<RestartHere>()
        .add_systems(PreStartup, spawn_ghost)
        .configure_sets(Update, DynamicsSystems.after(SessionSystems::Show))
        .add_systems(
            Update,
            (apply_settings, feed_postures, set_target)
                .chain()
                .after(SessionSystems::Show)
                .before(DynamicsSystems),
        )
        .add_systems(Update, pose_ghost.after(DynamicsSystems));
    }
}

fn spawn_ghost(mut commands: Commands, model: Option<Res<super::MirrorModel>>) {
    let Some(model) = model else { return };
    let ghost = spawn_robot(&mut commands, model.model.clone());
    commands.entity(ghost).insert((Ghost, Visibility::Hidden));
    commands.insert_resource(GhostRobot(ghost));
}

/// How much of the session on screen the simulation was given.
#[derive(Resource, Default)]
struct Fed {
    /// Postures of the timeline looked at.
    postures: usize,
    gate: PostureGate,
    /// The simulation was told the postures are complete.
    finished: bool,
}

fn apply_settings(
    settings: Res<DynamicsSettings>,
    mut sim: ResMut<Simulator>,
    mut fed: ResMut<Fed>,
    mut restarts: MessageReader<RestartHere>,
    shown: Res<Displayed>,
) {
    for _ in restarts.read() {
        sim.worker.restart_at(shown.time);
    }
    if !settings.is_changed() || settings.is_added() {
        return;
    }
    if settings.enabled != sim.enabled {
        sim.enabled = settings.enabled;
        // Switched on: simulate the session from its start; off: forget it.
        sim.worker.clear();
        *fed = Fed::default();
    }
    if sim.worker.status().config != settings.sim_config() {
        sim.worker.configure(settings.sim_config());
    }
}

/// The timeline's new postures (every [`bip_dynamics::worker::REFERENCE_INTERVAL_S`] at most) to the simulation; a
/// new session on screen, or its postures cleared, starts the simulation again.
fn feed_postures(
    timeline: Option<Res<SessionTimeline>>,
    sim: Res<Simulator>,
    mut fed: ResMut<Fed>,
    mut out: MessageWriter<ReferencePosture>,
) {
    let Some(timeline) = timeline else { return };
    let store = &timeline.store;
    if timeline.is_added() || store.solved() < fed.postures {
        sim.worker.clear();
        *fed = Fed::default();
    }
    if !sim.enabled {
        return;
    }
    let end = store.solved().min(fed.postures + FEED_PER_FRAME);
    let mut q = [0.0; NQ];
    for k in fed.postures..end {
        let (Some(p), Some(time)) = (store.posture(k), store.time(k)) else {
            break;
        };
        if !fed.gate.admit(time) {
            continue;
        }
        p.q_into(&mut q);
        out.write(ReferencePosture { time, q });
        fed.gate.kept(time);
    }
    fed.postures = end;
    // A recording fully solved: no posture will follow the last one.
    let complete = !timeline.span().growing && end == store.len() && end > 0;
    if complete && !fed.finished {
        sim.worker.finish();
        fed.finished = true;
    }
}

fn set_target(shown: Res<Displayed>, mut target: ResMut<SimulationTarget>) {
    target.0 = shown.index.map(|_| shown.time);
}

fn pose_ghost(
    ghost: Option<Res<GhostRobot>>,
    simulated: Res<SimulatedState>,
    settings: Res<DynamicsSettings>,
    shown: Res<Displayed>,
    mut robots: Query<(&mut Robot, &mut Visibility)>,
) {
    let Some((mut robot, mut visibility)) = ghost.and_then(|g| robots.get_mut(g.0).ok()) else {
        return;
    };
    let Some(sample) = simulated.0 else {
        *visibility = Visibility::Hidden;
        return;
    };
    let mut q = sample.posture(&shown.q);
    if settings.side_by_side {
        q[17] += SIDE_OFFSET_M;
    }
    robot.q = q;
    *visibility = Visibility::Inherited;
}
