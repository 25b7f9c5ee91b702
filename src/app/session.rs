//! Sessions. The live timeline is fed by the pipeline and kept growing while a recording is
//! viewed (a pause buffer); a recording's timeline gets its raw frames at once and its postures
//! from a background solve, watchable while it runs. Each update, the frame on the playhead is
//! shown: the robot takes its posture and [`Displayed`] holds its markers and the model's fit.

use super::{MirrorModel, MirrorRobot};
use crate::pipeline::background::BackgroundSolve;
use crate::pipeline::summary;
use bevy::prelude::*;
use bip_capture::MarkerFrame;
use bip_capture::files::Recording;
use bip_capture::plugin::SourceStatus;
use bip_model::plugin::{Robot, to_vec3};
use bip_model::{Data, NQ, Q, standing};
use bip_posture::Solver;
use bip_posture::plugin::PostureSolved;
use bip_timeline::Timeline;
use bip_timeline::plugin::{SessionTimeline, TimelineSystems};
use bip_timeline::store::SolveSummary;
use std::sync::Arc;

/// Playback rate of a live timeline when the source does not say (the OPTOTRAK's).
const DEFAULT_RATE_HZ: f64 = 600.0;

/// Which session is on screen.
#[derive(States, Default, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AppMode {
    #[default]
    Live,
    Replay,
}

/// The live timeline while a recording is on screen: it keeps receiving frames.
#[derive(Resource)]
pub struct ParkedLive(pub Timeline);

/// The recording on screen and its background solve.
#[derive(Resource)]
pub struct ReplaySession {
    pub name: String,
    pub frames: Arc<[MarkerFrame]>,
    pub rate_hz: f64,
    pub solve: Option<BackgroundSolve>,
    /// Why the recording cannot be solved (labels that do not fit the marker set).
    pub error: Option<String>,
}

/// The frame on screen.
#[derive(Resource, Default)]
pub struct Displayed {
    pub index: Option<usize>,
    pub time: f64,
    pub frame_no: u64,
    /// The frame has its own posture (not the newest one before it, while solving is behind).
    pub solved: bool,
    pub summary: SolveSummary,
    pub q: Q,
    /// Observed marker positions, per label of the session.
    pub observed: Vec<Option<Vec3>>,
    /// Where the model puts each label's marker (None: not in the marker set, or not solved).
    pub predicted: Vec<Option<Vec3>>,
    pub labels: Option<Arc<[String]>>,
}

/// Session systems: after the playhead set, the frame to show is ready.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SessionSystems {
    Store,
    Show,
}

pub struct SessionPlugin;

impl Plugin for SessionPlugin {
    fn build(&self, app: &mut App) {
        app.init_state::<AppMode>()
            .init_resource::<Displayed>()
            .configure_sets(
                Update,
                SessionSystems::Store
                    .after(TimelineSystems::Input)
                    .before(TimelineSystems::Playhead),
            )
            .configure_sets(
                Update,
                SessionSystems::Show.after(TimelineSystems::Playhead),
            )
            .add_systems(
                Update,
                (store_solved_frames, drain_background_solve).in_set(SessionSystems::Store),
            )
            .add_systems(Update, show_current_frame.in_set(SessionSystems::Show));
    }
}

/// Live frames into the live timeline (on screen or parked), created on the first frame.
fn store_solved_frames(
    mut commands: Commands,
    mut solved: MessageReader<PostureSolved>,
    mode: Res<State<AppMode>>,
    status: Res<SourceStatus>,
    mut on_screen: Option<ResMut<SessionTimeline>>,
    mut parked: Option<ResMut<ParkedLive>>,
) {
    let mut created: Option<Timeline> = None;
    for PostureSolved { frame, posture } in solved.read() {
        let timeline = match (mode.get(), on_screen.as_deref_mut(), parked.as_deref_mut()) {
            (AppMode::Live, Some(t), _) => &mut t.0,
            (AppMode::Replay, _, Some(p)) => &mut p.0,
            _ => {
                let rate = if status.rate_hz > 0.0 {
                    status.rate_hz
                } else {
                    DEFAULT_RATE_HZ
                };
                created.get_or_insert_with(|| Timeline::live(frame.labels.clone(), NQ, rate))
            }
        };
        if let Err(e) =
            timeline
                .store
                .push_frame(frame.time, frame.frame_no, frame.flags.0, &frame.markers)
        {
            warn!("live frame {} not stored: {e}", frame.frame_no);
            continue;
        }
        if let Err(e) = timeline
            .store
            .push_posture(&posture.q, summary(&posture.report))
        {
            warn!("posture of live frame {} not stored: {e}", frame.frame_no);
        }
    }
    if let Some(t) = created {
        if *mode.get() == AppMode::Live {
            commands.insert_resource(SessionTimeline(t));
        } else {
            commands.insert_resource(ParkedLive(t));
        }
    }
}

fn drain_background_solve(
    replay: Option<Res<ReplaySession>>,
    mode: Res<State<AppMode>>,
    timeline: Option<ResMut<SessionTimeline>>,
) {
    let (Some(replay), Some(mut timeline), AppMode::Replay) = (replay, timeline, mode.get()) else {
        return;
    };
    let Some(solve) = &replay.solve else { return };
    while let Ok(posture) = solve.rx.try_recv() {
        if timeline
            .store
            .push_posture(&posture.q, summary(&posture.report))
            .is_err()
        {
            break;
        }
    }
}

/// Labels mapped to set points, cached per label list.
#[derive(Default)]
struct LabelMap {
    labels: Option<Arc<[String]>>,
    set_index: Vec<Option<usize>>,
}

fn show_current_frame(
    timeline: Option<Res<SessionTimeline>>,
    model: Res<MirrorModel>,
    robot: Option<Res<MirrorRobot>>,
    mut robots: Query<&mut Robot>,
    mut shown: ResMut<Displayed>,
    mut data: Local<Option<Data>>,
    mut map: Local<LabelMap>,
) {
    let Some(timeline) = timeline else { return };
    let store = &timeline.store;
    let Some(i) = timeline.current() else { return };
    let labels = timeline.labels();
    if map.labels.as_ref().is_none_or(|l| !Arc::ptr_eq(l, labels)) {
        map.set_index = labels.iter().map(|l| model.set.index_of(l)).collect();
        map.labels = Some(labels.clone());
        shown.labels = Some(labels.clone());
    }
    let Some(raw) = store.raw(i) else { return };
    shown.index = Some(i);
    shown.time = raw.time;
    shown.frame_no = raw.frame_no;
    shown.observed.clear();
    shown
        .observed
        .extend((0..raw.n_markers()).map(|m| raw.marker(m).map(|p| to_vec3(&p))));
    shown.predicted.clear();
    shown.predicted.resize(raw.n_markers(), None);
    let Some(k) = timeline.current_solved() else {
        shown.solved = false;
        shown.q = standing();
        return;
    };
    let Some(posture) = store.posture(k) else {
        return;
    };
    shown.solved = k == i;
    shown.summary = posture.summary;
    let mut q = [0.0; NQ];
    posture.q_into(&mut q);
    shown.q = q;
    let data = data.get_or_insert_with(|| model.model.new_data());
    model.model.forward_kinematics(data, &q);
    let points = model.set.points();
    let Displayed { predicted, .. } = &mut *shown;
    for (slot, s) in predicted.iter_mut().zip(&map.set_index) {
        *slot = s.map(|s| to_vec3(&model.model.point_position(data, &q, &points[s])));
    }
    if let Some(mut r) = robot.and_then(|r| robots.get_mut(r.0).ok()) {
        r.q = q;
        r.unobserved = posture.summary.unobserved;
    }
}

/// Shows a recording: the live timeline (if any) is parked and keeps growing, the recording's
/// frames are stored and solved in the background.
pub fn enter_replay(world: &mut World, name: String, recording: Recording) {
    let mode = world
        .get_resource::<State<AppMode>>()
        .map_or(AppMode::Live, |s| *s.get());
    if mode == AppMode::Live
        && let Some(live) = world.remove_resource::<SessionTimeline>()
    {
        world.insert_resource(ParkedLive(live.0));
    }
    let mut timeline = Timeline::recording(recording.labels.clone(), NQ, recording.rate_hz);
    for f in &recording.frames {
        if let Err(e) = timeline
            .store
            .push_frame(f.time, f.frame_no, f.flags.0, &f.markers)
        {
            warn!("{name}: frame {} not shown: {e}", f.frame_no);
        }
    }
    let frames: Arc<[MarkerFrame]> = recording.frames.into();
    world.insert_resource(SessionTimeline(timeline));
    world.insert_resource(ReplaySession {
        name,
        frames,
        rate_hz: recording.rate_hz,
        solve: None,
        error: None,
    });
    resolve_replay(world);
    world
        .resource_mut::<NextState<AppMode>>()
        .set(AppMode::Replay);
}

/// Solves the recording on screen again with the current [`MirrorModel`] settings.
pub fn resolve_replay(world: &mut World) {
    let model = world.resource::<MirrorModel>().clone();
    let Some(mut replay) = world.remove_resource::<ReplaySession>() else {
        return;
    };
    replay.solve = None; // cancels the running solve before its postures are cleared
    if let Some(mut t) = world.get_resource_mut::<SessionTimeline>() {
        t.store.clear_postures();
    }
    let solver = Solver::new(model.model.clone(), model.set.clone(), model.cfg);
    let labels = replay.frames.first().map(|f| f.labels.clone());
    replay.error = match labels.map(|l| solver.check_labels(&l)) {
        Some(Err(e)) => Some(e.to_string()),
        None => Some("the recording has no frames".into()),
        Some(Ok(())) => match BackgroundSolve::start(replay.frames.clone(), solver) {
            Ok(s) => {
                replay.solve = Some(s);
                None
            }
            Err(e) => Some(format!("could not start solving: {e}")),
        },
    };
    world.insert_resource(replay);
}

/// Back to the live session (the recording is closed).
pub fn go_live(world: &mut World) {
    world.remove_resource::<ReplaySession>();
    world.remove_resource::<SessionTimeline>();
    if let Some(live) = world.remove_resource::<ParkedLive>() {
        world.insert_resource(SessionTimeline(live.0));
    }
    world
        .resource_mut::<NextState<AppMode>>()
        .set(AppMode::Live);
}
