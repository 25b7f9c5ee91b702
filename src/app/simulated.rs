//! The simulated BIP beside the kinematic one. The postures of the session on screen feed the
//! simulation (bip_dynamics' plugin, on its own thread), the playhead's time is its target, and a
//! second robot, the ghost, shows the simulated state there, overlaid or beside the kinematic
//! one. [`DynamicsSettings`] (on/off, assist, μ, gains, side by side) is saved with the session.

use super::session::AppMode;
use super::session::{Displayed, SessionSystems};
use crate::pipeline::simulation::Continuity;
pub use crate::pipeline::simulation::{DynamicsSettings, GainsPreset};
use bevy::prelude::*;
use bip_dynamics::floor::{Tracked, TrackedError, motion_to_track};
use bip_dynamics::ground::Ground;
use bip_dynamics::plugin::{
    DynamicsPlugin, DynamicsSystems, ReferencePosture, SimulatedState, SimulationTarget, Simulator,
};
use bip_dynamics::series::{DEFAULT_CUTOFF_HZ, PostureSeries, determined_span};
use bip_dynamics::sim::SimConfig;
use bip_dynamics::worker::{Feed, PostureGate};
use bip_model::plugin::{Robot, spawn_robot};
use bip_model::{Model, NQ, Q};
use bip_posture::legs_and_pelvis_determined;
use bip_timeline::plugin::SessionTimeline;
use bip_timeline::store::FrameStore;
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

/// How long after a fall the ghost is drawn fallen [s].
pub const FALL_SHOWN_S: f64 = 1.0;

/// The fall the ghost shows: the time of the last one within [`FALL_SHOWN_S`] before the
/// simulated state shown (the simulation restarted from the kinematics there).
#[derive(Resource, Default, Debug, Clone, Copy, PartialEq)]
pub struct GhostFell(pub Option<f64>);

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
            feed: Feed::LIVE,
        })
        .insert_resource(self.settings)
        .init_resource::<Fed>()
        .init_resource::<GhostFell>()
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
pub struct Fed {
    /// Postures of the timeline looked at.
    postures: usize,
    gate: PostureGate,
    /// A recording's postures, filtered, still to be fed (oldest last), each with whether it
    /// follows a gap.
    pending: Vec<(f64, Q, bool)>,
    /// The simulation was told the postures are complete.
    finished: bool,
    /// Where a live stream breaks (a jump or a gap).
    continuity: Continuity,
    /// A break was found: the simulation starts over on the next frame, once the postures
    /// before it have reached the thread.
    start_over: bool,
    /// Why the postures are not fed as they should be (shown in the HUD).
    pub note: Option<String>,
    /// A recording's ground (the height of its stance soles, as `bipmirror simulate` finds it),
    /// once solved; `None`: the first posture's lowest sole corner.
    ground: Option<Ground>,
}

/// The thread simulates on `ground` (`None`: under the first posture).
fn stand_on(sim: &Simulator, ground: Option<&Ground>) {
    sim.worker
        .configure(sim.worker.status().config.standing_on(ground));
}

/// The thread's settings: the user's, on the ground of the session.
fn sim_config(settings: &DynamicsSettings, fed: &Fed) -> SimConfig {
    settings.sim_config().standing_on(fed.ground.as_ref())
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
    let config = sim_config(&settings, &fed);
    if sim.worker.status().config != config {
        sim.worker.configure(config);
    }
}

/// The session on screen to the simulation. A live stream: the timeline's new postures as they
/// come (every [`bip_dynamics::worker::REFERENCE_INTERVAL_S`] at most), filtered causally by the
/// thread ([`Feed::LIVE`]). A recording: once it is solved, its postures low-passed zero-phase
/// as `bipmirror simulate` does ([`PostureSeries::motion`] at [`DEFAULT_CUTOFF_HZ`]), so the
/// window and the command line simulate the same reference. A new session on screen, or its
/// postures cleared, starts the simulation again.
fn feed_postures(
    timeline: Option<Res<SessionTimeline>>,
    mode: Res<State<AppMode>>,
    mut sim: ResMut<Simulator>,
    mut fed: ResMut<Fed>,
    mut out: MessageWriter<ReferencePosture>,
) {
    let Some(timeline) = timeline else { return };
    let store = &timeline.store;
    let live = *mode.get() == AppMode::Live;
    if timeline.is_added() || store.solved() < fed.postures {
        *fed = Fed::default();
        let feed = if live { Feed::LIVE } else { Feed::RECORDING };
        if let Err(e) = sim.use_feed(feed) {
            fed.note = Some(format!("the simulation thread could not restart: {e}"));
        }
        stand_on(&sim, None);
        sim.belt = None;
    }
    if !sim.enabled {
        return;
    }
    if live {
        feed_live(store, &sim, &mut fed, &mut out);
    } else {
        // Postures go to the thread as messages later in this frame, `finish` at once: it is
        // sent a frame after the last posture, so it reaches the thread after it (sent with
        // it, the last posture undid it and the run stopped one posture short of the end).
        let all_sent = fed.pending.is_empty() && fed.postures == store.len();
        feed_recording(store, &mut sim, &mut fed, &mut out);
        if all_sent && !fed.finished {
            // No posture will follow the last one.
            sim.worker.finish();
            fed.finished = true;
        }
    }
}

/// The live timeline's new postures; at a break of the stream (a looped source, a long gap:
/// [`Continuity`]) the simulation starts over from the posture after it, as `run --headless`
/// does, instead of tracking a jump.
fn feed_live(
    store: &FrameStore,
    sim: &Simulator,
    fed: &mut Fed,
    out: &mut MessageWriter<ReferencePosture>,
) {
    if std::mem::take(&mut fed.start_over) {
        sim.worker.clear();
        fed.gate = PostureGate::default();
    }
    let end = store.solved().min(fed.postures + FEED_PER_FRAME);
    let mut q = [0.0; NQ];
    for k in fed.postures..end {
        let (Some(p), Some(time)) = (store.posture(k), store.time(k)) else {
            break;
        };
        if fed.gate.admit(time) {
            p.q_into(&mut q);
            if fed.continuity.breaks(time, &q) {
                fed.note = Some(format!(
                    "the stream broke at {time:.2} s (a jump or a gap): simulated again from there"
                ));
                fed.start_over = true;
                fed.postures = k;
                return;
            }
            out.write(ReferencePosture {
                time,
                q,
                start_over: false,
            });
            fed.gate.kept(time);
        }
    }
    fed.postures = end;
}

/// Once every frame of the recording is solved: its filtered postures, a slice a frame.
/// The simulation stands on the recording's ground.
fn feed_recording(
    store: &FrameStore,
    sim: &mut Simulator,
    fed: &mut Fed,
    out: &mut MessageWriter<ReferencePosture>,
) {
    let n = store.len();
    if fed.postures < n && store.solved() == n {
        fed.postures = n;
        fed.pending = match filtered_postures(store, sim.model()) {
            Ok((postures, ground, belt_from)) => {
                stand_on(sim, Some(&ground));
                // A treadmill's postures go in the belt's frame; the ghost is shown back on it.
                sim.belt = belt_from.map(|t0| (ground, t0));
                fed.ground = Some(ground);
                postures
            }
            Err(e) => {
                fed.note = Some(format!("postures simulated unfiltered: {e}"));
                Vec::new()
            }
        };
        if fed.pending.is_empty() {
            fed.pending = raw_postures(store)
                .into_iter()
                .map(|(t, q)| (t, q, false))
                .collect();
        }
        fed.pending.reverse();
    }
    for _ in 0..FEED_PER_FRAME {
        let Some((time, q, start_over)) = fed.pending.pop() else {
            break;
        };
        out.write(ReferencePosture {
            time,
            q,
            start_over,
        });
    }
}

/// The store's postures in time order, one every [`bip_dynamics::worker::REFERENCE_INTERVAL_S`]
/// at most, from the first whose markers determine the legs and pelvis to the last, as
/// `bipmirror simulate` takes a recording (before and after, a subject entering or leaving the
/// volume is the solver's prior).
fn raw_postures(store: &FrameStore) -> Vec<(f64, Q)> {
    let mut gate = PostureGate::default();
    let (mut out, mut determined) = (Vec::new(), Vec::new());
    for k in 0..store.len() {
        let (Some(p), Some(time)) = (store.posture(k), store.time(k)) else {
            break;
        };
        if gate.admit(time) {
            let mut q = [0.0; NQ];
            p.q_into(&mut q);
            out.push((time, q));
            determined.push(legs_and_pelvis_determined(
                p.summary.flags,
                p.summary.unobserved,
            ));
            gate.kept(time);
        }
    }
    match determined_span(&determined) {
        Some(span) => out[span].to_vec(),
        None => out,
    }
}

/// A recording's postures as the simulation takes them, their ground, and on a treadmill the
/// time from which they are in the belt's frame.
type Filtered = (Vec<(f64, Q, bool)>, Ground, Option<f64>);

/// [`raw_postures`] as `bipmirror simulate` tracks them ([`motion_to_track`]: feet out of the
/// floor, low-passed zero-phase, a treadmill's in the belt's frame), each marked when it starts a segment after a gap
/// ([`bip_dynamics::series::Motion::segment_starts`], the first excepted): the simulation starts
/// over there; and the ground they stand on.
fn filtered_postures(store: &FrameStore, model: &Model) -> Result<Filtered, TrackedError> {
    let series = PostureSeries::from_rows(raw_postures(store))?;
    let Tracked {
        motion,
        ground,
        belt_from,
        ..
    } = motion_to_track(model, &series, DEFAULT_CUTOFF_HZ, true)?;
    let mut starts = motion.segment_starts.iter().skip(1).peekable();
    let postures = motion
        .time
        .into_iter()
        .zip(motion.q)
        .map(|(t, q)| (t, q, starts.next_if(|&&s| s == t).is_some()))
        .collect();
    Ok((postures, ground, belt_from))
}

fn set_target(shown: Res<Displayed>, mut target: ResMut<SimulationTarget>) {
    target.0 = shown.index.map(|_| shown.time);
}

fn pose_ghost(
    ghost: Option<Res<GhostRobot>>,
    simulated: Res<SimulatedState>,
    settings: Res<DynamicsSettings>,
    shown: Res<Displayed>,
    sim: Res<Simulator>,
    mut fell: ResMut<GhostFell>,
    mut robots: Query<(&mut Robot, &mut Visibility)>,
) {
    let Some((mut robot, mut visibility)) = ghost.and_then(|g| robots.get_mut(g.0).ok()) else {
        return;
    };
    let Some(sample) = simulated.0 else {
        *visibility = Visibility::Hidden;
        fell.set_if_neq(GhostFell(None));
        return;
    };
    let last_fall = sim
        .worker
        .track()
        .range(sample.time - FALL_SHOWN_S, sample.time, 1)
        .filter(|s| s.event.is_some())
        .last()
        .map(|s| s.time);
    fell.set_if_neq(GhostFell(last_fall));
    let mut q = sample.posture(&shown.q);
    q[17] += settings.ghost_offset_m();
    robot.q = q;
    *visibility = Visibility::Inherited;
}
