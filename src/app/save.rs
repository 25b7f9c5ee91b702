//! Saving the session on screen: the raw markers as C3D, the solved motion as an OpenSim-style
//! `.mot` (rotations in degrees, lengths in metres), and the settings as JSON next to them.

use super::MirrorModel;
use bevy::prelude::World;
use bip_capture::MarkerFrame;
use bip_capture::files::{Format, Recording};
use bip_model::{Model, NQ};
use bip_timeline::Timeline;
use bip_timeline::plugin::SessionTimeline;
use std::error::Error;
use std::fmt::Write as _;
use std::path::Path;

/// Coordinates that are lengths (pelvis translation q16..q18, dimensions q22..q25).
fn is_length(i: usize) -> bool {
    (15..18).contains(&i) || i >= 21
}

/// Writes `<base>.c3d`, `<base>.mot` and `<base>.json`; returns what was written.
pub fn save_session(world: &mut World, base: &Path) -> Result<String, Box<dyn Error>> {
    let model = world.resource::<MirrorModel>().clone();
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
    let settings = serde_json::json!({
        "marker_set": model.set.name(),
        "labels": &*recording.labels,
        "rate_hz": recording.rate_hz,
        "frames": recording.frames.len(),
        "solved": timeline.store.solved(),
        "solver": model.cfg,
    });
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
    Recording::new(labels, t.rate_hz(), frames, Format::C3d)
}

/// The solved frames as `.mot` text.
pub fn motion_text(t: &Timeline, model: &Model, name: &str) -> String {
    let n = t.store.solved();
    let mut s = format!(
        "{name}\nversion=1\nnRows={n}\nnColumns={}\ninDegrees=yes\nendheader\ntime",
        NQ + 1
    );
    for i in 0..NQ {
        s.push('\t');
        s.push_str(model.q_name(i));
    }
    s.push('\n');
    let mut q = [0.0; NQ];
    for k in 0..n {
        let (Some(p), Some(time)) = (t.store.posture(k), t.store.time(k)) else {
            continue;
        };
        p.q_into(&mut q);
        let _ = write!(s, "{time:.6}");
        for (i, v) in q.iter().enumerate() {
            let v = if is_length(i) { *v } else { v.to_degrees() };
            let _ = write!(s, "\t{v:.6}");
        }
        s.push('\n');
    }
    s
}
