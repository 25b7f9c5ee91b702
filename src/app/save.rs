//! Saving the session on screen: the raw markers as C3D, the solved motion as an OpenSim-style
//! `.mot` (rotations in degrees, lengths in metres), and the settings as JSON next to them; and
//! opening such a session again (`bipmirror view SESSION.json`).

use super::MirrorModel;
use super::session::{AppMode, ReplaySession};
use super::simulated::DynamicsSettings;
use bevy::prelude::{State, World};
use bip_capture::MarkerFrame;
use bip_capture::files::{Event, Format, Recording};
use bip_model::{MarkerSet, Model, NQ};
use bip_posture::SolverConfig;
use bip_timeline::Timeline;
use bip_timeline::plugin::SessionTimeline;
use std::error::Error;
use std::path::Path;

/// The settings file of a saved session: what [`save_session`] writes and [`open_session`] reads.
#[derive(serde::Serialize, serde::Deserialize)]
struct SessionSettings {
    marker_set: String,
    labels: Vec<String>,
    rate_hz: f64,
    frames: usize,
    solved: usize,
    solver: SolverConfig,
    /// The simulation's settings (absent in sessions saved before it existed: the defaults).
    #[serde(default)]
    dynamics: DynamicsSettings,
}

/// Writes `<base>.c3d`, `<base>.mot` and `<base>.json`; returns what was written.
pub fn save_session(world: &mut World, base: &Path) -> Result<String, Box<dyn Error>> {
    let model = world.resource::<MirrorModel>().clone();
    // A recording on screen was solved with its own set (named or detected).
    let set_name = world
        .get_resource::<ReplaySession>()
        .filter(|_| world.resource::<State<AppMode>>().get() == &AppMode::Replay)
        .and_then(|r| r.set.as_ref())
        .map_or_else(|| model.set.name().to_string(), |s| s.name().to_string());
    let timeline = world
        .get_resource::<SessionTimeline>()
        .ok_or("no session to save yet")?;
    let recording = recording_of(timeline);
    let c3d = base.with_extension("c3d");
    bip_capture::files::write(&c3d, &recording)?;
    let mot = base.with_extension("mot");
    std::fs::write(
        &mot,
        motion_text(timeline, &model.model, &base.display().to_string()),
    )?;
    let json = base.with_extension("json");
    let settings = SessionSettings {
        marker_set: set_name,
        labels: recording.labels.to_vec(),
        rate_hz: recording.rate_hz,
        frames: recording.frames.len(),
        solved: timeline.store.solved(),
        solver: model.cfg,
        dynamics: *world.resource::<DynamicsSettings>(),
    };
    std::fs::write(&json, serde_json::to_string_pretty(&settings)?)?;
    Ok(format!(
        "saved {} frames to {}, {}, {}",
        recording.frames.len(),
        c3d.display(),
        mot.display(),
        json.display()
    ))
}

/// The raw frames of a timeline as a recording.
pub fn recording_of(t: &Timeline) -> Recording {
    let labels = t.labels().clone();
    let frames = (0..t.store.len())
        .filter_map(|i| t.store.raw(i))
        .map(|r| {
            let mut f = MarkerFrame::empty(labels.clone(), r.time, r.frame_no);
            for (m, slot) in f.markers.iter_mut().enumerate() {
                *slot = r.marker(m);
            }
            f.flags.0 = r.flags;
            f
        })
        .collect();
    let mut recording = Recording::new(labels, t.rate_hz(), frames, Format::C3d);
    recording.events = t
        .marks()
        .iter()
        .map(|m| Event {
            label: m.label.clone(),
            context: m.context.clone(),
            description: String::new(),
            time_s: m.time,
        })
        .collect();
    recording
}

/// The solved frames as `.mot` text (the same writer as `bipmirror solve`: named coordinates,
/// then the clinical angles).
pub fn motion_text(t: &Timeline, model: &Model, name: &str) -> String {
    let mut q = [0.0; NQ];
    let rows: Vec<(f64, bip_model::Q)> = (0..t.store.solved())
        .filter_map(|k| {
            let (p, time) = (t.store.posture(k)?, t.store.time(k)?);
            p.q_into(&mut q);
            Some((time, q))
        })
        .collect();
    bip_posture::clinical::mot_text(model, name, &rows)
}

/// Whether `path` names a saved session (the `.json` of the three files).
pub fn is_session(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// Opens a saved session: the `.c3d` beside the `.json`, with the saved marker set, solver and
/// simulation settings (solved again on opening; the solver is deterministic, so this gives the
/// `.mot`).
pub fn open_session(
    path: &Path,
    model: &Model,
) -> Result<(Recording, MarkerSet, SolverConfig, DynamicsSettings), Box<dyn Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let saved: SessionSettings = serde_json::from_str(&text)
        .map_err(|e| format!("{}: not a saved session: {e}", path.display()))?;
    let set = MarkerSet::builtin(&saved.marker_set, model).ok_or_else(|| {
        format!(
            "{}: the session used the marker set `{}`: open its .c3d with \
             `bipmirror view FILE.c3d --markers SET.ron`",
            path.display(),
            saved.marker_set
        )
    })?;
    saved.solver.validate()?;
    let recording = bip_capture::files::read(&path.with_extension("c3d"), &Default::default())?;
    if recording.frames.len() != saved.frames {
        return Err(format!(
            "{}: the session has {} frames, its .c3d {}",
            path.display(),
            saved.frames,
            recording.frames.len()
        )
        .into());
    }
    Ok((recording, set, saved.solver, saved.dynamics))
}
