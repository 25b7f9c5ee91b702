//! End-to-end tests of the app without a window or GPU: `MinimalPlugins` plus the mirror's core
//! (capture → posture → timeline → robot tree), driven by synthetic frames.

use bevy::prelude::*;
use bevy::transform::TransformPlugin;
use bip_capture::files::{Format, Recording};
use bip_capture::synthetic::{Subject, SubjectConfig};
use bip_model::plugin::{FrameArrived, Robot, RobotFrame};
use bip_model::{MarkerSet, Model};
use bip_posture::plugin::PostureSolver;
use bip_posture::{DimensionMode, Solver, SolverConfig};
use bip_timeline::playhead::PlayheadCommand;
use bip_timeline::plugin::{PlayheadMessage, SessionTimeline};
use bipmirror::app::save::{open_session, save_session};
use bipmirror::app::session::{
    AppMode, Displayed, ParkedLive, ReplaySession, enter_postures, enter_replay, go_live,
};
use bipmirror::app::simulated::{DynamicsSettings, GainsPreset, GhostRobot};
use bipmirror::app::{MirrorCorePlugin, MirrorModel, MirrorRobot};
use std::time::{Duration, Instant};

struct Harness {
    app: App,
    subject: Subject,
    next: u64,
}

fn harness() -> Harness {
    // The simulation beside the replay is off unless a test is about it.
    harness_with(DynamicsSettings {
        enabled: false,
        ..DynamicsSettings::default()
    })
}

fn harness_with(dynamics: DynamicsSettings) -> Harness {
    let model = Model::bip2000();
    let set = MarkerSet::report13(&model);
    let cfg = SolverConfig {
        dims: DimensionMode::Free,
        ..SolverConfig::default()
    };
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, TransformPlugin))
        .add_plugins(MirrorCorePlugin {
            model: MirrorModel {
                model: model.clone(),
                set: set.clone(),
                cfg,
            },
            dynamics,
        })
        .insert_resource(PostureSolver(Solver::new(model.clone(), set, cfg)));
    app.finish();
    app.update();
    let subject = Subject::new(
        model,
        SubjectConfig {
            noise_std_m: 0.0,
            ..SubjectConfig::default()
        },
    )
    .expect("default subject");
    Harness {
        app,
        subject,
        next: 0,
    }
}

impl Harness {
    /// `n` new synthetic frames arrive, then one update.
    fn arrive(&mut self, n: u64) {
        for _ in 0..n {
            let f = self.subject.frame(self.next);
            self.next += 1;
            self.app.world_mut().write_message(FrameArrived(f));
        }
        self.app.update();
    }

    fn command(&mut self, c: PlayheadCommand) {
        self.app.world_mut().write_message(PlayheadMessage(c));
    }

    fn timeline_len(&self) -> usize {
        self.app.world().resource::<SessionTimeline>().store.len()
    }

    fn shown(&self) -> &Displayed {
        self.app.world().resource::<Displayed>()
    }
}

#[test]
fn robot_entities_match_the_model_fk_of_the_solved_posture() {
    let mut h = harness();
    h.arrive(5);
    h.app.update(); // one more pass so that transforms of the last pose are propagated
    let shown = h.shown();
    assert_eq!(shown.index, Some(4));
    assert!(shown.solved);
    assert!(
        shown.summary.residual_rms_m < 1e-3,
        "residual {} m",
        shown.summary.residual_rms_m
    );
    let q = shown.q;
    let model = h.app.world().resource::<MirrorModel>().model.clone();
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, &q);
    let robot = h.app.world().resource::<MirrorRobot>().0;
    assert_eq!(h.app.world().get::<Robot>(robot).map(|r| r.q), Some(q));
    let world = h.app.world_mut();
    let mine: Vec<Entity> = {
        let r = world.get::<Robot>(robot).expect("the mirror robot");
        (0..model.n_frames())
            .filter_map(|j| r.frame_entity(j))
            .collect()
    };
    let mut frames = world.query::<(&RobotFrame, &GlobalTransform)>();
    let mut checked = 0;
    for (f, g) in mine.iter().filter_map(|e| frames.get(world, *e).ok()) {
        let o = data.frame_origin(f.frame);
        let t = g.translation();
        let err =
            ((t.x as f64 - o.x).powi(2) + (t.y as f64 - o.y).powi(2) + (t.z as f64 - o.z).powi(2))
                .sqrt();
        assert!(
            err < 1e-4,
            "frame {} ({}) is {err} m off",
            f.frame,
            model.frame_name(f.frame)
        );
        let z = data.frame_rotation(f.frame).column(2);
        let gz = g.rotation() * Vec3::Z;
        assert!(
            (gz.x as f64 - z[0]).abs() + (gz.y as f64 - z[1]).abs() + (gz.z as f64 - z[2]).abs()
                < 1e-4
        );
        checked += 1;
    }
    assert_eq!(checked, model.n_frames());
    // The pelvis really is where the subject walks.
    let truth = h.subject.truth(4);
    assert!((q[15] - truth[15]).abs() < 1e-3 && (q[16] - truth[16]).abs() < 1e-3);
}

#[test]
fn live_pause_buffer_keeps_growing_and_go_live_returns_to_the_head() {
    let mut h = harness();
    h.arrive(10);
    assert_eq!(h.shown().index, Some(9));
    h.command(PlayheadCommand::TogglePlayPause);
    h.arrive(10);
    for _ in 0..5 {
        h.arrive(7);
    }
    assert_eq!(h.timeline_len(), 55);
    assert_eq!(
        h.shown().index,
        Some(9),
        "paused on the frame where the pause was pressed"
    );
    h.command(PlayheadCommand::StepBack);
    h.arrive(1);
    assert_eq!(h.shown().index, Some(8));
    h.command(PlayheadCommand::Follow);
    h.arrive(1);
    assert_eq!(h.shown().index, Some(56));
}

#[test]
fn seek_shows_the_frame_in_the_next_update() {
    let mut h = harness();
    h.arrive(30);
    h.command(PlayheadCommand::Seek(12));
    h.app.update();
    let shown = h.shown();
    assert_eq!(shown.index, Some(12));
    let t = h.app.world().resource::<SessionTimeline>();
    let mut q = [0.0; bip_model::NQ];
    t.store.posture(12).expect("solved").q_into(&mut q);
    assert_eq!(h.shown().q, q);
    let robot = h.app.world().resource::<MirrorRobot>().0;
    assert_eq!(h.app.world().get::<Robot>(robot).map(|r| r.q), Some(q));
}

#[test]
fn seeking_through_an_hour_at_600_hz_shows_each_frame_in_the_next_update() {
    let mut h = harness();
    h.arrive(1);
    let frames = 3600 * 600;
    {
        let mut t = h.app.world_mut().resource_mut::<SessionTimeline>();
        let first = t.store.len();
        let markers = vec![Some(nalgebra::Point3::new(0.1, 0.2, 0.3)); 13];
        let mut q = [0.0; bip_model::NQ];
        for i in first..frames {
            let time = i as f64 / 600.0;
            t.store
                .push_frame(time, i as u64, 0, &markers)
                .expect("frame");
            q[15] = time; // the pelvis walks 1 m/s: each frame has its own posture
            t.store
                .push_posture(&q, Default::default())
                .expect("posture");
        }
    }
    h.command(PlayheadCommand::Pause);
    h.app.update();
    for k in [frames - 1, 0, 1_234_567, 600 * 1800, 17] {
        h.command(PlayheadCommand::Seek(k));
        h.app.update();
        assert_eq!(h.shown().index, Some(k));
        let t = h.app.world().resource::<SessionTimeline>();
        let mut q = [0.0; bip_model::NQ];
        t.store.posture(k).expect("solved").q_into(&mut q);
        if k > 0 {
            assert!(
                (q[15] - k as f64 / 600.0).abs() < 1e-3,
                "frame {k} holds {}",
                q[15]
            );
        }
        assert_eq!(h.shown().q, q);
        let robot = h.app.world().resource::<MirrorRobot>().0;
        assert_eq!(h.app.world().get::<Robot>(robot).map(|r| r.q), Some(q));
    }
    assert_eq!(h.timeline_len(), frames);
}

#[test]
fn replay_solves_in_the_background_while_live_is_parked() {
    let mut h = harness();
    h.arrive(20);
    let mut other = Subject::new(
        Model::bip2000(),
        SubjectConfig {
            speed_mps: 0.8,
            ..SubjectConfig::default()
        },
    )
    .expect("subject");
    let frames: Vec<_> = (0..120).map(|i| other.frame(i)).collect();
    let recording = Recording::new(other.labels(), other.rate_hz(), frames, Format::C3d);
    enter_replay(h.app.world_mut(), "synthetic.c3d".into(), recording);
    h.app.update();
    assert_eq!(
        *h.app.world().resource::<State<AppMode>>().get(),
        AppMode::Replay
    );
    assert_eq!(h.timeline_len(), 120);
    // Live frames keep arriving into the parked live timeline.
    h.arrive(15);
    assert_eq!(h.app.world().resource::<ParkedLive>().0.store.len(), 35);
    let deadline = Instant::now() + Duration::from_secs(60);
    while h.app.world().resource::<SessionTimeline>().store.solved() < 120 {
        assert!(Instant::now() < deadline, "background solve did not finish");
        std::thread::sleep(Duration::from_millis(5));
        h.app.update();
    }
    assert!(h.app.world().resource::<ReplaySession>().error.is_none());
    h.command(PlayheadCommand::Seek(100));
    h.app.update();
    assert_eq!(h.shown().index, Some(100));
    assert!(h.shown().solved);
    h.app.world_mut().commands().queue(go_live);
    h.app.update();
    h.app.update();
    assert_eq!(
        *h.app.world().resource::<State<AppMode>>().get(),
        AppMode::Live
    );
    assert_eq!(h.timeline_len(), 35);
    assert!(h.app.world().get_resource::<ReplaySession>().is_none());
}

/// Updates until the recording on screen is solved to its last frame.
fn until_solved(h: &mut Harness, what: &str) {
    update_until(h, what, |w| {
        let t = w.resource::<SessionTimeline>();
        t.store.solved() == t.store.len()
    });
}

#[test]
fn a_real_trial_opens_with_its_detected_marker_set_calibrated_on_itself() {
    let Some(data) = bip_testkit::shared_data() else {
        return;
    };
    let path = data.join("walking/opensim-gait2354/subject01_walk1.trc");
    let recording = bip_capture::files::read(&path, &Default::default()).expect("trial read");
    let n = recording.frames.len();
    let mut h = harness();
    // The window's default: dimensions calibrated (here on a window chosen over the trial).
    h.app.world_mut().resource_mut::<MirrorModel>().cfg = SolverConfig::default();
    enter_replay(h.app.world_mut(), "subject01_walk1.trc".into(), recording);
    h.app.update();
    {
        let replay = h.app.world().resource::<ReplaySession>();
        assert_eq!(replay.error, None);
        let set = replay.set.as_ref().expect("a set was detected");
        assert_eq!(set.name(), "opensim-gait2354");
        let m = replay.matching.as_ref().expect("matching said");
        assert!(
            m.found.len() >= 30 && m.missing_required.is_empty(),
            "{m:?}"
        );
    }
    until_solved(&mut h, "the trial solved in the background");
    h.command(PlayheadCommand::Seek(n / 2));
    h.app.update();
    let shown = h.shown();
    assert!(shown.solved);
    assert!(shown.q.iter().all(|v| v.is_finite()));
    // Skin markers beside the joints: a real fit, markers predicted on the detected set.
    assert!(
        shown.summary.residual_rms_m < 0.03,
        "residual RMS {} m",
        shown.summary.residual_rms_m
    );
    let predicted = shown.predicted.iter().filter(|p| p.is_some()).count();
    assert!(predicted >= 30, "{predicted} markers predicted");
    // The femur and tibia of a person (OpenSim's scaled subject01: 0.454 / 0.425 m).
    let dims = &shown.q[bip_model::DIMS_START..];
    assert!(
        (0.38..0.50).contains(&dims[1]) && (0.36..0.48).contains(&dims[2]),
        "{dims:?}"
    );
}

#[test]
fn force_plates_open_with_the_recording_in_model_axes_under_the_feet() {
    let Some(data) = bip_testkit::shared_data() else {
        return;
    };
    let path = data.join("walking/opensim-core-c3d/walking2.c3d");
    let opened = bipmirror::app::session::Opened::read(&path).expect("walking2 read");
    let mut h = harness();
    opened.enter(h.app.world_mut());
    h.app.update();
    let plates = &h
        .app
        .world()
        .get_resource::<bipmirror::app::forces::MeasuredPlates>()
        .expect("the trial's plates are kept");
    // walking2's subject: a plate's peak of 951 N (ezc3d), about 1.2 body weights.
    let weight = plates.weight_n.expect("a weight from the plates");
    assert!(
        (550.0..900.0).contains(&weight),
        "subject weight {weight} N"
    );
    let plates = &plates.plates;
    assert!(plates.plates.len() >= 2);
    let replay = h.app.world().resource::<ReplaySession>();
    let mut checked = 0;
    for (i, f) in replay.frames.iter().enumerate().step_by(10) {
        for k in 0..plates.plates.len() {
            let Some(s) = plates.at_frame(k, i) else {
                continue;
            };
            let Some(cop) = s.cop.filter(|_| s.force.y > 300.0) else {
                continue;
            };
            // Model axes: the load points up, its centre of pressure on the floor under a
            // low marker of the stance foot.
            assert!(cop.y.abs() < 0.05, "frame {i}: CoP height {}", cop.y);
            let nearest = f
                .markers
                .iter()
                .flatten()
                .filter(|m| m.y < 0.15)
                .map(|m| ((m.x - cop.x).powi(2) + (m.z - cop.z).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 0.25,
                "frame {i}, plate {k}: nearest foot marker {nearest} m"
            );
            checked += 1;
        }
    }
    assert!(checked > 10, "only {checked} loaded frames checked");
}

#[test]
fn a_recording_no_set_fits_shows_its_markers_and_says_what_comes_closest() {
    let mut h = harness();
    let mut other = Subject::new(Model::bip2000(), SubjectConfig::default()).expect("subject");
    let renamed: std::sync::Arc<[String]> = other
        .labels()
        .iter()
        .map(|l| format!("M{l}"))
        .collect::<Vec<_>>()
        .into();
    let frames: Vec<_> = (0..30)
        .map(|i| {
            let mut f = other.frame(i);
            f.labels = renamed.clone();
            f
        })
        .collect();
    let recording = Recording::new(renamed, other.rate_hz(), frames, Format::C3d);
    enter_replay(h.app.world_mut(), "unknown.c3d".into(), recording);
    h.app.update();
    h.app.update();
    let replay = h.app.world().resource::<ReplaySession>();
    let error = replay.error.as_deref().expect("no set fits");
    assert!(error.contains("closest"), "{error}");
    assert!(replay.solve.is_none() && replay.set.is_none());
    let shown = h.shown();
    assert_eq!(shown.index, Some(0));
    assert!(!shown.solved);
    let seen = shown.observed.iter().filter(|p| p.is_some()).count();
    assert!(seen >= 10, "only {seen} markers shown");
}

#[test]
fn gait_events_are_marks_the_keys_jump_to_and_the_saved_session_keeps() {
    let mut h = harness();
    let mut other = Subject::new(Model::bip2000(), SubjectConfig::default()).expect("subject");
    let frames: Vec<_> = (0..120).map(|i| other.frame(i)).collect();
    let dt = 1.0 / other.rate_hz();
    let mut recording = Recording::new(other.labels(), other.rate_hz(), frames, Format::C3d);
    let event = |label: &str, context: &str, frame: usize| bip_capture::files::Event {
        label: label.into(),
        context: context.into(),
        description: String::new(),
        time_s: frame as f64 * dt,
    };
    recording.events = vec![
        event("Foot Off", "Right", 90),
        event("Foot Strike", "Left", 30),
    ];
    enter_replay(h.app.world_mut(), "events.c3d".into(), recording);
    h.app.update();
    until_solved(&mut h, "the recording solved");
    h.command(PlayheadCommand::Seek(5));
    h.app.update();
    h.command(PlayheadCommand::NextMark);
    h.app.update();
    assert_eq!(h.shown().index, Some(30));
    h.command(PlayheadCommand::NextMark);
    h.app.update();
    assert_eq!(h.shown().index, Some(90));
    h.command(PlayheadCommand::PreviousMark);
    h.app.update();
    assert_eq!(h.shown().index, Some(30));

    let dir = tempfile::tempdir().expect("temporary directory");
    let base = dir.path().join("events");
    save_session(h.app.world_mut(), &base).expect("session saved");
    let back = bip_capture::files::read(&base.with_extension("c3d"), &Default::default())
        .expect("saved c3d read");
    let mut names: Vec<(String, String, i64)> = back
        .events
        .iter()
        .map(|e| {
            (
                e.context.clone(),
                e.label.clone(),
                (e.time_s / dt).round() as i64,
            )
        })
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            ("Left".to_string(), "Foot Strike".to_string(), 30),
            ("Right".to_string(), "Foot Off".to_string(), 90)
        ]
    );
}

#[test]
fn a_posture_file_replays_without_markers_and_its_mot_reads_back() {
    let mut h = harness();
    let other = Subject::new(Model::bip2000(), SubjectConfig::default()).expect("subject");
    let rows: Vec<(f64, bip_model::Q)> = (0..50)
        .map(|i| (i as f64 / other.rate_hz(), other.truth(i)))
        .collect();
    let dir = tempfile::tempdir().expect("temporary directory");
    let path = dir.path().join("walk.mot");
    let model = Model::bip2000();
    std::fs::write(
        &path,
        bip_posture::clinical::mot_text(&model, "walk", &rows),
    )
    .expect("write");
    let series = bipmirror::pipeline::postures::read(&path, &model)
        .expect("read")
        .expect("a posture file");
    enter_postures(h.app.world_mut(), "walk.mot".into(), &series);
    h.app.update();
    h.command(PlayheadCommand::Seek(33));
    h.app.update();
    let shown = h.shown();
    assert_eq!(shown.index, Some(33));
    assert!(shown.solved && shown.observed.is_empty());
    for (a, b) in shown.q.iter().zip(&rows[33].1) {
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }
    // A marker CSV is not a posture file; a broken posture file is an error naming its row.
    let markers = dir.path().join("markers.csv");
    std::fs::write(&markers, "time,T01_x,T01_y,T01_z\n0,1,2,3\n").expect("write");
    assert!(
        bipmirror::pipeline::postures::read(&markers, &model)
            .expect("read")
            .is_none()
    );
    let text = std::fs::read_to_string(&path).expect("read back");
    let broken = text.replacen("\n0.001667", "\nnot-a-time", 1);
    std::fs::write(&path, broken).expect("write");
    let err = bipmirror::pipeline::postures::read(&path, &model).expect_err("broken row");
    assert!(err.contains("walk.mot") && err.contains("row"), "{err}");
}

#[test]
fn view_at_opens_the_recording_paused_at_that_time() {
    use bipmirror::app::session::StartAt;
    let mut h = harness();
    let rate = h.subject.rate_hz();
    let rows: Vec<(f64, bip_model::Q)> = (0..600)
        .map(|i| (10.0 + i as f64 / rate, h.subject.truth(i)))
        .collect();
    let series = bip_dynamics::series::PostureSeries::from_rows(rows).expect("series");
    assert!(StartAt::new(-1.0).is_err() && StartAt::new(f64::NAN).is_err());
    h.app
        .world_mut()
        .insert_resource(StartAt::new(0.5).expect("a time"));
    enter_postures(h.app.world_mut(), "walk.csv".into(), &series);
    h.app.update();
    h.app.update();
    // 0.5 s after the first frame (10 s), whatever the recording's own clock.
    assert_eq!(h.shown().index, Some(300));
    assert!(!h.app.world().contains_resource::<StartAt>(), "used once");
    h.app.update();
    assert_eq!(h.shown().index, Some(300), "paused there");
}

#[test]
fn a_saved_session_opens_again_with_its_frames_and_settings() {
    let mut h = harness();
    h.arrive(40);
    // The simulation's settings as a user left them (changed while off: nothing simulates).
    let dynamics = DynamicsSettings {
        enabled: false,
        assist: false,
        mu: 0.55,
        gains: GainsPreset::Stiff,
        side_by_side: true,
        side_offset_m: 1.7,
    };
    h.app.insert_resource(dynamics);
    let dir = tempfile::tempdir().expect("temporary directory");
    let base = dir.path().join("walk");
    save_session(h.app.world_mut(), &base).expect("session saved");
    let mot = std::fs::read_to_string(base.with_extension("mot")).expect(".mot written");
    assert!(mot.contains("nRows=40"), "{}", &mot[..200.min(mot.len())]);
    assert_eq!(
        mot.lines()
            .filter(|l| l.starts_with(char::is_numeric))
            .count(),
        40
    );

    let model = Model::bip2000();
    let (recording, set, cfg, saved_dynamics) =
        open_session(&base.with_extension("json"), &model).expect("session opened");
    assert_eq!(
        saved_dynamics, dynamics,
        "the simulation's settings come back"
    );
    assert_eq!(recording.frames.len(), 40);
    assert_eq!(set.name(), "report13");
    assert_eq!(cfg, h.app.world().resource::<MirrorModel>().cfg);
    let t = h.app.world().resource::<SessionTimeline>();
    for (i, f) in recording.frames.iter().enumerate() {
        let raw = t.store.raw(i).expect("stored frame");
        for (m, p) in f.markers.iter().enumerate() {
            let (a, b) = (
                p.expect("visible marker"),
                raw.marker(m).expect("stored marker"),
            );
            assert!((a - b).norm() < 1e-5, "frame {i} marker {m}: {a} vs {b}");
        }
    }

    // A session whose recording does not match its settings is refused, not opened.
    std::fs::copy(base.with_extension("json"), dir.path().join("other.json")).expect("copy");
    let err = open_session(&dir.path().join("other.json"), &model).expect_err("no other.c3d");
    assert!(err.to_string().contains("other.c3d"), "{err}");
}

#[test]
fn the_live_pipeline_streams_the_emulated_tracker_and_calibrates_without_losing_a_frame() {
    use bipmirror::pipeline::LivePipeline;
    use bipmirror::pipeline::source::{Input, SourceSpec};
    let model = Model::bip2000();
    let subject = SubjectConfig {
        noise_std_m: 0.0005,
        ..SubjectConfig::default()
    };
    let truth = Subject::new(model.clone(), subject.clone())
        .expect("subject")
        .truth(0);
    let cfg = SolverConfig {
        dims: DimensionMode::Calibrated { window_frames: 300 },
        ..SolverConfig::default()
    };
    let set = MarkerSet::report13(&model);
    let spec = SourceSpec::from(Input::Emulated(subject));
    let pipeline = LivePipeline::start(spec, model, set, cfg).expect("pipeline");
    let deadline = Instant::now() + Duration::from_secs(60);
    let (mut frames, mut last_no, mut dims) = (0u64, None, [0.0; 4]);
    while Instant::now() < deadline && (frames < 900 || pipeline.stats().calibrated_after.is_none())
    {
        let Ok((frame, posture)) = pipeline.solved.recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        assert!(last_no < Some(frame.frame_no), "frames out of order");
        last_no = Some(frame.frame_no);
        assert!(posture.q.iter().all(|v| v.is_finite()));
        dims.copy_from_slice(&posture.q[bip_model::DIMS_START..]);
        frames += 1;
    }
    let stats = pipeline.stats();
    let after = stats.calibrated_after.expect("calibrated within a minute");
    assert!(
        after >= 300,
        "calibrated after {after} frames, before its window was full"
    );
    assert_eq!(pipeline.source.counters.lost(), 0);
    for k in 0..4 {
        let err = (dims[k] - truth[bip_model::DIMS_START + k]).abs();
        assert!(
            err < 0.002,
            "dimension {k}: {} against {}",
            dims[k],
            truth[bip_model::DIMS_START + k]
        );
    }
}

/// Updates until `done` holds or the deadline passes (the simulation runs on its own thread).
fn update_until(h: &mut Harness, what: &str, done: impl Fn(&World) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while !done(h.app.world()) {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
        h.app.update();
    }
}

/// Updates until the simulation has reached `time` [s].
fn until_simulated_to(h: &mut Harness, what: &str, time: f64) {
    update_until(h, what, |w| {
        w.resource::<bip_dynamics::plugin::Simulator>()
            .worker
            .status()
            .simulated_until
            .is_some_and(|t| t >= time)
    });
}

fn simulated_at_playhead(w: &World) -> Option<bip_dynamics::track::TrackSample> {
    w.resource::<bip_dynamics::plugin::SimulatedState>().0
}

#[test]
fn the_simulated_robot_follows_the_live_stream_and_scrubs_with_it() {
    use bip_dynamics::plugin::Simulator;
    let mut h = harness_with(DynamicsSettings::default());
    // Two seconds of the emulated subject, fed as they would arrive.
    for _ in 0..40 {
        h.arrive(30);
    }
    assert_eq!(
        h.app.world().resource::<Simulator>().feed(),
        bip_dynamics::worker::Feed::LIVE,
        "a live stream is filtered causally"
    );
    let head = h.app.world().resource::<Displayed>().time;
    until_simulated_to(&mut h, "the simulation to reach the live head", head - 0.02);
    h.app.update();
    let ghost = h.app.world().resource::<GhostRobot>().0;
    let live = simulated_at_playhead(h.app.world()).expect("a simulated state at the head");
    let shown = h.app.world().resource::<Displayed>().time;
    assert!(
        shown - live.time < 0.03,
        "the ghost lags {} s",
        shown - live.time
    );
    let robot = h.app.world().get::<Robot>(ghost).expect("ghost robot");
    assert_eq!(
        robot.q[3],
        f64::from(live.q[3]),
        "the ghost shows the simulated posture"
    );
    assert!(live.event.is_none() && live.pelvis_error < 0.2, "{live:?}");

    // Scrub back to the middle: the state shown is the track's at that time.
    h.command(PlayheadCommand::Seek(600));
    h.app.update();
    let t = h.app.world().resource::<Displayed>().time;
    let back = simulated_at_playhead(h.app.world()).expect("simulated state");
    let sim = h.app.world().resource::<Simulator>();
    assert_eq!(back, *sim.worker.track().at(t).unwrap());
    assert!(t - back.time < 0.0051 && back.time <= t);

    // Side by side, at the offset asked for (nothing simulated again).
    h.app
        .world_mut()
        .resource_mut::<DynamicsSettings>()
        .side_by_side = true;
    h.app
        .world_mut()
        .resource_mut::<DynamicsSettings>()
        .side_offset_m = 1.2;
    h.app.update();
    let ghost_q = h.app.world().get::<Robot>(ghost).expect("ghost robot").q;
    assert!((ghost_q[17] - f64::from(back.q[17]) - 1.2).abs() < 1e-9);
    assert_eq!(simulated_at_playhead(h.app.world()), Some(back));

    // Off: no ghost; on again: simulated again from the start of the pause buffer.
    h.app.world_mut().resource_mut::<DynamicsSettings>().enabled = false;
    h.app.update();
    h.app.update();
    assert!(simulated_at_playhead(h.app.world()).is_none());
    // The thread forgets the run when it takes the command.
    update_until(&mut h, "the simulation to forget its run", |w| {
        w.resource::<Simulator>().worker.track().is_empty()
    });
    h.app.world_mut().resource_mut::<DynamicsSettings>().enabled = true;
    update_until(&mut h, "the simulation to be back at the playhead", |w| {
        simulated_at_playhead(w).is_some_and(|s| s.time >= back.time)
    });
    let again = simulated_at_playhead(h.app.world()).unwrap();
    assert_eq!(again, back, "the same input gives the same run");
}

/// Opens `rows` as a posture file named `name` and updates until it is simulated to its end.
fn simulate_postures(h: &mut Harness, name: &str, rows: Vec<(f64, bip_model::Q)>) {
    let end = rows.last().expect("rows").0;
    let series = bip_dynamics::series::PostureSeries::from_rows(rows).expect("series");
    enter_postures(h.app.world_mut(), name.into(), &series);
    until_simulated_to(h, "the recording to be simulated to its end", end - 0.01);
}

#[test]
fn a_recording_is_simulated_on_its_postures_low_passed_zero_phase() {
    use bip_dynamics::plugin::Simulator;
    use bip_dynamics::worker::Feed;
    let mut h = harness_with(DynamicsSettings::default());
    // Two seconds of the walk with noise at the highest frequency the simulation samples
    // (±1 mm at the pelvis, ±0.3° at the joints, alternating every tracked posture): twice
    // differentiated as it comes, it would ask for a residual of tens of kilonewtons.
    let subject = &h.subject;
    let rows: Vec<(f64, bip_model::Q)> = (0..1200)
        .map(|i| {
            let mut q = subject.truth(i);
            let sign = if (i / 3) % 2 == 0 { 1.0 } else { -1.0 };
            for (j, v) in q.iter_mut().enumerate().take(18) {
                *v += sign * if j < 15 { 0.005 } else { 0.001 };
            }
            (i as f64 / subject.rate_hz(), q)
        })
        .collect();
    simulate_postures(&mut h, "noisy.csv", rows);
    let sim = h.app.world().resource::<Simulator>();
    assert_eq!(sim.feed(), Feed::RECORDING);
    let track = sim.worker.track();
    let peak = (0..track.len())
        .filter_map(|i| track.get(i))
        .map(|s| s.residual_n)
        .fold(0.0f32, f32::max);
    let weight = Model::bip2000().total_mass() * 9.81;
    assert!(
        f64::from(peak) < weight,
        "the kinematics' residual peaks at {peak:.0} N (weight {weight:.0} N): the noise was not filtered"
    );
    assert!(track.len() > 300, "{} samples", track.len());
}

/// A treadmill recording (the subject in place, the stance feet riding the belt backward at
/// 1.1 m/s) is simulated in the belt's frame, as `bipmirror simulate` does, and the ghost is
/// shown back on the treadmill: beside the kinematic robot, not left behind by feet that cannot
/// slide.
#[test]
fn a_treadmill_recording_is_simulated_in_the_belts_frame() {
    use bip_dynamics::plugin::Simulator;
    let mut h = harness_with(DynamicsSettings::default());
    let rows: Vec<(f64, bip_model::Q)> = (0..300)
        .map(|i| {
            let t = f64::from(i) / 100.0;
            let mut q = bip_model::standing();
            q[14] = 0.05 * (std::f64::consts::PI * t).sin();
            q[15] = -1.1 * t;
            (t, q)
        })
        .collect();
    let x = |k: usize| rows[k].1[15];
    let xs: Vec<f64> = (0..rows.len()).map(x).collect();
    simulate_postures(&mut h, "treadmill.csv", rows);
    let belt = h.app.world().resource::<Simulator>().belt;
    let (ground, _) = belt.expect("a treadmill: simulated in the belt's frame");
    assert!((ground.velocity_m_s[0] + 1.1).abs() < 0.01, "{ground:?}");
    for k in [100, 250] {
        h.command(PlayheadCommand::Seek(k));
        h.app.update();
        let s = simulated_at_playhead(h.app.world()).expect("a simulated state");
        let off = f64::from(s.q[15]) - xs[k];
        assert!(
            off.abs() < 0.02,
            "frame {k}: the ghost {off} m off the kinematics"
        );
        assert!(
            s.event.is_none() && f64::from(s.pelvis_error) < 0.01,
            "{s:?}"
        );
    }
}

/// The window simulates a recording on the recording's ground, as `bipmirror simulate` does,
/// not on its first posture's (walking2.c3d's first posture, held before the subject came into
/// view, stands 2 cm above the subject's floor).
#[test]
fn a_recording_is_simulated_on_its_own_ground() {
    use bip_dynamics::plugin::Simulator;
    let mut h = harness_with(DynamicsSettings::default());
    let rows: Vec<(f64, bip_model::Q)> = (0..500)
        .map(|i| {
            let t = f64::from(i) / 100.0;
            let mut q = bip_model::standing();
            // The trunk sways (no row repeats the one before: none is taken as held).
            q[14] = 0.05 * (std::f64::consts::PI * t).sin();
            if i > 0 {
                q[16] -= 0.02;
            }
            (t, q)
        })
        .collect();
    simulate_postures(&mut h, "lower.csv", rows);
    let sim = h.app.world().resource::<Simulator>();
    let ground = sim
        .worker
        .status()
        .config
        .ground_y
        .expect("the recording's ground");
    // The subject's floor: 2 cm under the first posture's lowest sole corner.
    let model = Model::bip2000();
    let mut data = model.new_data();
    let q = bip_model::standing();
    model.forward_kinematics(&mut data, &q);
    let first_soles = ["T01", "T03", "T11", "T13"]
        .map(|t| model.tag_index(t).expect("a sole corner tag"))
        .map(|t| model.point_position(&data, &q, &model.tag_point(t)).y)
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    assert!(
        (ground - (first_soles - 0.02)).abs() < 1e-3,
        "ground at {ground} m, the first posture's soles at {first_soles} m"
    );
    let track = sim.worker.track();
    let last = track.get(track.len() - 1).expect("a sample");
    assert!(
        f64::from(last.pelvis_error) < 0.005,
        "the pelvis is {} m off its reference",
        last.pelvis_error
    );
}

#[test]
fn a_recording_with_a_gap_is_simulated_again_after_it() {
    use bip_dynamics::plugin::Simulator;
    // As walking2.c3d: nothing seen for 0.7 s (the solver holds its standing posture at the
    // origin), then the subject walking 2 m away.
    let mut h = harness_with(DynamicsSettings::default());
    let rate = h.subject.rate_hz();
    let rows: Vec<(f64, bip_model::Q)> = (0..1200)
        .map(|i| {
            let mut q = h.subject.truth(i.max(400));
            if i < 400 {
                q = bip_model::standing();
            } else {
                q[15] += 2.0;
            }
            (i as f64 / rate, q)
        })
        .collect();
    simulate_postures(&mut h, "gap.csv", rows);
    let sim = h.app.world().resource::<Simulator>();
    assert_eq!(
        sim.worker.status().restarts,
        1,
        "started over after the gap"
    );
    let track = sim.worker.track();
    let worst = (0..track.len())
        .filter_map(|i| track.get(i))
        .map(|s| s.pelvis_error)
        .fold(0.0f32, f32::max);
    assert!(worst < 0.1, "the robot was dragged: pelvis {worst} m off");
}

#[test]
fn a_simulated_fall_is_marked_on_the_ghost_for_a_second() {
    use bip_dynamics::plugin::Simulator;
    use bipmirror::app::simulated::{FALL_SHOWN_S, GhostFell};
    // Without the assist, BIP cannot walk the captured walk: it falls within a few seconds.
    let mut h = harness_with(DynamicsSettings {
        assist: false,
        ..DynamicsSettings::default()
    });
    let rate = h.subject.rate_hz();
    let rows: Vec<(f64, bip_model::Q)> = (0..2400)
        .map(|i| (i as f64 / rate, h.subject.truth(i)))
        .collect();
    simulate_postures(&mut h, "walk.csv", rows);
    let fall = {
        let sim = h.app.world().resource::<Simulator>();
        let track = sim.worker.track();
        (0..track.len())
            .filter_map(|i| track.get(i))
            .find(|s| s.event.is_some())
            .map(|s| s.time)
            .expect("a fall without the assist")
    };
    let frame = |t: f64| (t * rate).round() as usize;
    let fell_at = |h: &mut Harness, t: f64| {
        h.command(PlayheadCommand::Seek(frame(t)));
        h.app.update();
        h.app.update();
        h.app.world().resource::<GhostFell>().0
    };
    assert_eq!(
        fell_at(&mut h, fall - 0.3),
        None,
        "not fallen before the fall"
    );
    let after = fell_at(&mut h, fall + 0.3).expect("marked fallen just after");
    assert!((after - fall).abs() < 1e-9, "{after} vs {fall}");
    let later = fell_at(&mut h, fall + FALL_SHOWN_S + 0.3);
    assert!(
        later.is_none_or(|t| t > fall),
        "the mark of the fall at {fall} s lasts {FALL_SHOWN_S} s"
    );
}

#[test]
fn a_live_stream_that_breaks_is_simulated_again_after_the_break() {
    use bip_dynamics::plugin::Simulator;
    use bipmirror::app::simulated::Fed;
    let mut h = harness_with(DynamicsSettings::default());
    for _ in 0..20 {
        h.arrive(30);
    }
    // The source comes back after a second without frames (the subject has walked on).
    h.next += 600;
    for _ in 0..20 {
        h.arrive(30);
    }
    let head = h.app.world().resource::<Displayed>().time;
    until_simulated_to(&mut h, "the simulation to reach the live head", head - 0.02);
    let note = h
        .app
        .world()
        .resource::<Fed>()
        .note
        .clone()
        .unwrap_or_default();
    assert!(note.contains("broke"), "the HUD says why: {note:?}");
    let sim = h.app.world().resource::<Simulator>();
    let track = sim.worker.track();
    let (start, _) = track.span().expect("simulated");
    assert!(
        start > 1.5,
        "simulated again from after the gap, not across it: from {start} s"
    );
    assert!(
        (0..track.len())
            .filter_map(|i| track.get(i))
            .all(|s| s.event.is_none()),
        "no fall"
    );
}

#[test]
fn restart_here_and_new_settings_do_what_they_say() {
    use bip_dynamics::plugin::Simulator;
    use bipmirror::app::simulated::RestartHere;
    let mut h = harness_with(DynamicsSettings::default());
    for _ in 0..20 {
        h.arrive(30);
    }
    h.command(PlayheadCommand::Seek(300));
    h.app.update();
    let t = h.app.world().resource::<Displayed>().time;
    update_until(&mut h, "the simulation to pass the playhead", |w| {
        simulated_at_playhead(w).is_some()
    });
    h.app.world_mut().write_message(RestartHere);
    update_until(&mut h, "the restart", |w| {
        w.resource::<Simulator>().worker.status().restarts == 1
            && simulated_at_playhead(w).is_some_and(|s| (s.time - t).abs() < 1e-6)
    });
    // The state shown was read before the thread took the restart: read it again.
    h.app.update();
    let placed = simulated_at_playhead(h.app.world()).unwrap();
    assert!((placed.time - t).abs() < 1e-6, "{} vs {t}", placed.time);
    assert_eq!(
        placed.joint_rms, 0.0,
        "placed on the kinematics at the playhead"
    );

    h.app.world_mut().resource_mut::<DynamicsSettings>().mu = 0.4;
    update_until(&mut h, "the new settings", |w| {
        w.resource::<Simulator>().worker.status().config.mu == 0.4
    });
}
