//! The postures the studies reconstruct: static postures sampled over a gait cycle of the
//! synthetic subject (the report used 20 postures of the robot simulator), their sagittal-only
//! variant (what a planar robot gait looks like), and marker frames built from them.

use super::{StudyError, StudyOptions};
use bip_capture::synthetic::{Subject, SubjectConfig};
use bip_model::MarkerFrame;
use bip_model::{Model, Q};
use nalgebra::Point3;
use std::sync::Arc;

/// Frontal and transverse joints, lateral sway and pelvis roll/yaw (0-based indices): zeroed
/// in the sagittal variant.
const OUT_OF_PLANE: [usize; 11] = [0, 4, 8, 9, 10, 11, 12, 13, 17, 18, 19];

/// The default walking subject of the studies (600 Hz unless told otherwise).
pub(crate) fn subject(
    model: &Arc<Model>,
    options: &StudyOptions,
    config: SubjectConfig,
) -> Result<Subject, StudyError> {
    let config = SubjectConfig {
        seed: options.seed,
        rate_hz: options.rate_hz,
        ..config
    };
    Ok(Subject::new(model.clone(), config)?)
}

/// `n` postures evenly spread over one gait cycle (mid-bins, so none sits exactly on a heel
/// strike).
pub(crate) fn over_one_cycle(subject: &Subject, n: usize) -> Vec<Q> {
    let period = 1.0 / subject.stride_hz();
    (0..n)
        .map(|k| subject.truth_at(period * (k as f64 + 0.5) / n as f64))
        .collect()
}

/// The same posture with every out-of-plane coordinate set to zero.
pub(crate) fn sagittal(q: &Q) -> Q {
    let mut out = *q;
    for i in OUT_OF_PLANE {
        out[i] = 0.0;
    }
    out
}

/// The noise-free marker frame of posture `q` with the markers of `hidden` (indices into the
/// subject's markers) removed.
pub(crate) fn frame_of(
    subject: &mut Subject,
    q: &Q,
    hidden: &[usize],
    frame_no: u64,
) -> MarkerFrame {
    let mut pos = vec![Point3::origin(); subject.points().len()];
    subject.true_positions(q, &mut pos);
    let mut frame = MarkerFrame::empty(
        subject.labels(),
        frame_no as f64 / subject.rate_hz(),
        frame_no,
    );
    for (k, (slot, p)) in frame.markers.iter_mut().zip(pos).enumerate() {
        if !hidden.contains(&k) {
            *slot = Some(p);
        }
    }
    frame
}

/// Visibility mask of the subject's markers with `hidden` removed.
pub(crate) fn visible_mask(n: usize, hidden: &[usize]) -> Vec<bool> {
    (0..n).map(|k| !hidden.contains(&k)).collect()
}
