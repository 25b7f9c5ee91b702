//! Sessions. The live timeline is fed by the pipeline and kept growing while a recording is
//! viewed (a pause buffer); a recording's timeline gets its raw frames at once and its postures
//! from a background solve, watchable while it runs. Each update, the frame on the playhead is
//! shown: the robot takes its posture and [`Displayed`] holds its markers and the model's fit.

use super::forces::MeasuredPlates;
use super::{MirrorModel, MirrorRobot};
use crate::pipeline::background::BackgroundSolve;
use crate::pipeline::recording::{RecordingPlan, RecordingSolver};
use crate::pipeline::summary;
use bevy::prelude::*;
use bip_capture::MarkerFrame;
use bip_capture::files::{ForcePlates, Recording};
use bip_capture::plugin::SourceStatus;
use bip_dynamics::series::PostureSeries;
use bip_model::plugin::{Robot, to_vec3};
use bip_model::{Data, MarkerSet, NQ, Q, SetMatch, standing};
use bip_posture::Subject;
use bip_posture::plugin::PostureSolved;
use bip_timeline::playhead::PlayheadCommand;
use bip_timeline::plugin::{PlayheadMessage, SessionTimeline, TimelineSystems};
use bip_timeline::store::SolveSummary;
use bip_timeline::{Mark, Timeline};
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
    /// The marker set it is solved with (named, the subject's or detected), once chosen.
    pub set: Option<MarkerSet>,
    /// Which markers of that set the recording has, lacks, and does not use.
    pub matching: Option<SetMatch>,
    /// Things to know about the set and subject, one line each.
    pub notes: Vec<String>,
    /// Why the recording cannot be solved (labels that fit no marker set, …).
    pub error: Option<String>,
    /// A posture file: postures given, no markers to solve.
    pub postures_only: bool,
}

/// How recordings are solved in the window (`view --markers --subject`; the HUD changes the set).
#[derive(Resource, Clone, Debug, Default)]
pub struct ReplayOptions {
    /// A built-in set or a set file; `None`: the subject's set, else detected from the labels.
    pub markers: Option<String>,
    pub subject: Option<Subject>,
    /// Keep the subject's marker offsets as given (`--subject-offsets-as-given`): no segment's
    /// markers placed again on the recording.
    pub offsets_as_given: bool,
}

/// Where the playhead goes once the session on screen has frames (`view --at`): a time from its
/// first frame [s]; the resource is removed once used.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct StartAt(f64);

impl StartAt {
    /// `seconds` after the first frame (finite, not negative).
    pub fn new(seconds: f64) -> Result<Self, String> {
        if seconds.is_finite() && seconds >= 0.0 {
            Ok(Self(seconds))
        } else {
            Err(format!(
                "--at {seconds}: a time in seconds from the first frame, ≥ 0"
            ))
        }
    }
}

/// Seeks to [`StartAt`] (the last frame when the session is shorter).
fn seek_start(
    mut commands: Commands,
    start: Option<Res<StartAt>>,
    timeline: Option<Res<SessionTimeline>>,
    mut playhead: MessageWriter<PlayheadMessage>,
) {
    let (Some(start), Some(timeline)) = (start, timeline) else {
        return;
    };
    let store = &timeline.store;
    let Some(t0) = store.time(0) else { return };
    let k = (0..store.len())
        .find(|&k| store.time(k).is_some_and(|t| t >= t0 + start.0 - 1e-9))
        .unwrap_or(store.len() - 1);
    playhead.write(PlayheadMessage(PlayheadCommand::Seek(k)));
    commands.remove_resource::<StartAt>();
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
            .init_resource::<ReplayOptions>()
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
                (store_solved_frames, drain_background_solve, seek_start)
                    .in_set(SessionSystems::Store),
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

/// Labels mapped to set points, cached per label list and set.
#[derive(Default)]
struct LabelMap {
    labels: Option<Arc<[String]>>,
    set_name: String,
    set_index: Vec<Option<usize>>,
}

fn show_current_frame(
    timeline: Option<Res<SessionTimeline>>,
    model: Res<MirrorModel>,
    mode: Res<State<AppMode>>,
    replay: Option<Res<ReplaySession>>,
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
    // A recording is solved with its own set; live frames with the pipeline's.
    let set = match (mode.get(), replay.as_deref()) {
        (AppMode::Replay, Some(ReplaySession { set: Some(s), .. })) => s,
        _ => &model.set,
    };
    if map.labels.as_ref().is_none_or(|l| !Arc::ptr_eq(l, labels)) || map.set_name != set.name() {
        map.set_index = labels.iter().map(|l| set.index_of(l)).collect();
        map.labels = Some(labels.clone());
        map.set_name = set.name().to_string();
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
    let points = set.points();
    let Displayed { predicted, .. } = &mut *shown;
    for (slot, s) in predicted.iter_mut().zip(&map.set_index) {
        *slot = s.map(|s| to_vec3(&model.model.point_position(data, &q, &points[s])));
    }
    if let Some(mut r) = robot.and_then(|r| robots.get_mut(r.0).ok()) {
        r.q = q;
        r.unobserved = posture.summary.unobserved;
    }
}

/// A file opened in the window: a marker recording (with its force plates in model axes, if
/// any) or a posture file.
pub enum Opened {
    Recording {
        name: String,
        recording: Recording,
        plates: Option<ForcePlates>,
    },
    Postures {
        name: String,
        series: PostureSeries,
    },
}

impl Opened {
    /// Reads `path`: a posture file (`solve`'s CSV, our `.mot`), else a recording and its
    /// plates. The error is one line naming the file.
    pub fn read(path: &std::path::Path) -> Result<Opened, String> {
        let name = path.display().to_string();
        let model = bip_model::Model::bip2000();
        if let Some(series) = crate::pipeline::postures::read(path, &model)? {
            return Ok(Opened::Postures { name, series });
        }
        let (recording, plates) = bip_capture::files::read_with_plates(path, &Default::default())
            .map_err(|e| e.to_string())?;
        let plates =
            (!plates.plates.is_empty()).then(|| plates.to_model(&recording.source.conversion));
        Ok(Opened::Recording {
            name,
            recording,
            plates,
        })
    }

    /// Puts it on screen ([`enter_replay`] or [`enter_postures`]).
    pub fn enter(self, world: &mut World) {
        match self {
            Opened::Recording {
                name,
                recording,
                plates,
            } => {
                let t0 = recording.frames.first().map_or(0.0, |f| f.time);
                enter_replay(world, name, recording);
                if let Some(p) = plates {
                    world.insert_resource(MeasuredPlates::new(p, t0));
                }
            }
            Opened::Postures { name, series } => enter_postures(world, name, &series),
        }
    }
}

/// Before another session goes on screen: the live timeline (if on screen) is parked, the
/// previous recording's plates dropped.
fn leave_session(world: &mut World) {
    world.remove_resource::<MeasuredPlates>();
    let mode = world
        .get_resource::<State<AppMode>>()
        .map_or(AppMode::Live, |s| *s.get());
    if mode == AppMode::Live
        && let Some(live) = world.remove_resource::<SessionTimeline>()
    {
        world.insert_resource(ParkedLive(live.0));
    }
}

/// Shows a recording: the live timeline (if any) is parked and keeps growing, the recording's
/// frames are stored and solved in the background.
pub fn enter_replay(world: &mut World, name: String, recording: Recording) {
    leave_session(world);
    let mut timeline = Timeline::recording(recording.labels.clone(), NQ, recording.rate_hz);
    for f in &recording.frames {
        if let Err(e) = timeline
            .store
            .push_frame(f.time, f.frame_no, f.flags.0, &f.markers)
        {
            warn!("{name}: frame {} not shown: {e}", f.frame_no);
        }
    }
    timeline.set_marks(
        recording
            .events
            .iter()
            .map(|e| Mark {
                time: e.time_s,
                label: e.label.clone(),
                context: e.context.clone(),
            })
            .collect(),
    );
    let frames: Arc<[MarkerFrame]> = recording.frames.into();
    world.insert_resource(SessionTimeline(timeline));
    world.insert_resource(ReplaySession {
        name,
        frames,
        rate_hz: recording.rate_hz,
        solve: None,
        set: None,
        matching: None,
        notes: Vec::new(),
        error: None,
        postures_only: false,
    });
    resolve_replay(world);
    world
        .resource_mut::<NextState<AppMode>>()
        .set(AppMode::Replay);
}

/// Shows a posture file (`solve`'s CSV or our `.mot`): a kinematic replay without markers,
/// simulated as a recording is. The live timeline (if any) is parked.
pub fn enter_postures(world: &mut World, name: String, series: &PostureSeries) {
    leave_session(world);
    let rate_hz = crate::pipeline::postures::rate_hz(series);
    let labels: Arc<[String]> = Vec::new().into();
    let mut timeline = Timeline::recording(labels, NQ, rate_hz);
    // Postures given, not solved: nothing is flagged.
    let given = SolveSummary {
        converged: true,
        ..SolveSummary::default()
    };
    for (k, (t, q)) in series.time.iter().zip(&series.q).enumerate() {
        let stored = timeline
            .store
            .push_frame(*t, k as u64, 0, &[])
            .and_then(|_| timeline.store.push_posture(q, given));
        if let Err(e) = stored {
            warn!("{name}: row {} not shown: {e}", k + 1);
            break;
        }
    }
    world.insert_resource(SessionTimeline(timeline));
    world.insert_resource(ReplaySession {
        name,
        frames: Vec::new().into(),
        rate_hz,
        solve: None,
        set: None,
        matching: None,
        notes: vec!["a posture file: no markers, the postures as they are".into()],
        error: None,
        postures_only: true,
    });
    world
        .resource_mut::<NextState<AppMode>>()
        .set(AppMode::Replay);
}

/// Solves the recording on screen again with the current [`MirrorModel`] solver settings and
/// [`ReplayOptions`]: the set is chosen (or the reason none fits said) at once, the calibration
/// and the frames are solved in the background.
pub fn resolve_replay(world: &mut World) {
    let model = world.resource::<MirrorModel>().clone();
    let options = world.resource::<ReplayOptions>().clone();
    let Some(mut replay) = world.remove_resource::<ReplaySession>() else {
        return;
    };
    if replay.postures_only {
        // A posture file: nothing to solve, its postures stay.
        world.insert_resource(replay);
        return;
    }
    replay.solve = None; // cancels the running solve before its postures are cleared
    if let Some(mut t) = world.get_resource_mut::<SessionTimeline>() {
        t.store.clear_postures();
    }
    let plan = RecordingPlan {
        markers: options.markers,
        subject: options.subject,
        offsets_as_given: options.offsets_as_given,
        cfg: model.cfg,
    };
    let ready = match replay.frames.first() {
        None => Err("the recording has no frames".to_string()),
        Some(f) => RecordingSolver::new(&model.model, &plan, &f.labels),
    };
    (replay.set, replay.matching, replay.error) = (None, None, None);
    replay.notes.clear();
    match ready {
        Err(e) => replay.error = Some(e),
        Ok(ready) => {
            replay.set = Some(ready.set().clone());
            replay.matching = Some(ready.matching.clone());
            replay.notes.clone_from(&ready.notes);
            match BackgroundSolve::start(replay.frames.clone(), ready) {
                Ok(s) => replay.solve = Some(s),
                Err(e) => replay.error = Some(format!("could not start solving: {e}")),
            }
        }
    }
    world.insert_resource(replay);
}

/// Back to the live session (the recording is closed).
pub fn go_live(world: &mut World) {
    world.remove_resource::<MeasuredPlates>();
    world.remove_resource::<ReplaySession>();
    world.remove_resource::<SessionTimeline>();
    if let Some(live) = world.remove_resource::<ParkedLive>() {
        world.insert_resource(SessionTimeline(live.0));
    }
    world
        .resource_mut::<NextState<AppMode>>()
        .set(AppMode::Live);
}
