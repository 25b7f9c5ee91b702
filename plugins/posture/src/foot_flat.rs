//! Foot flat: the soles made level at mid-stance by turning each foot's calibrated markers about
//! the ankle (Plug-in Gait's "foot flat" option of a static trial, applied to the stance frames of
//! any calibration window).
//!
//! The markers of a foot (a heel and one or two metatarsal markers) say little about how the
//! sole lies under them: turning the whole marker cloud about the ankle and the ankle the other
//! way fits them nearly as well, so a calibration of their offsets is free to tilt the sole. On
//! opensim-core's walking2 it did: the calibrated heel marker 33 mm higher and the metatarsal
//! ones 32–43 mm lower than their anatomical places, the stance foot pitched 16–18° toes-up with
//! the ankle near its dorsiflexion bound, so the soles went through the floor and the dynamics
//! found no stance. Here, once the offsets are fitted, each foot's mid-stance frames of the
//! window (its ankle within [`STANCE_BAND_M`] of the lowest it gets, at least
//! [`MIN_STANCE_FRAMES`] of them) give the mean direction of the world's down in the foot's axes;
//! the foot's calibrated markers are turned by the rotation that takes it onto the sole's normal
//! (the foot frame's x), so the solver, fitting the same markers, puts the sole level there. A
//! turn under [`MIN_TURN_RAD`] is not applied.

use nalgebra::{UnitQuaternion, Vector3};

use bip_model::{BodyPoint, DIMS_START, Model, Q};

/// A foot is at mid-stance when its ankle is at most this much above the lowest it gets [m].
pub const STANCE_BAND_M: f64 = 0.010;
/// Mid-stance frames needed to level a foot.
pub const MIN_STANCE_FRAMES: usize = 3;
/// Smaller turns are not applied [rad] (1°).
pub const MIN_TURN_RAD: f64 = 0.017_453_292_519_943_295;
/// Sole corner tags of the right and left feet (their frames are the feet).
const FOOT_TAGS: [&str; 2] = ["T01", "T11"];

/// How one foot was levelled.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Levelled {
    /// Model frame of the foot.
    pub frame: usize,
    /// Mid-stance frames of the window it was levelled on.
    pub stance_frames: usize,
    /// Angle the foot's markers were turned by [rad].
    pub turn_rad: f64,
}

/// Levels the feet (module doc): turns, in `offsets` (indexed like `offset_markers`, added to
/// `base`'s local positions), the calibrated markers of each foot whose sole is tilted at
/// mid-stance in `poses` (the window's solved poses; `dims` the calibrated dimensions).
pub fn level_feet(
    model: &Model,
    base: &[BodyPoint],
    offset_markers: &[usize],
    offsets: &mut [Vector3<f64>],
    poses: &[Q],
    dims: &[f64; 4],
) -> Vec<Levelled> {
    let mut data = model.new_data();
    let mut out = Vec::new();
    for tag in FOOT_TAGS {
        let Some(frame) = model.tag_index(tag).map(|t| model.tag_point(t).frame) else {
            continue;
        };
        let on_foot: Vec<usize> = (0..offset_markers.len())
            .filter(|&k| base[offset_markers[k]].frame == frame)
            .collect();
        if on_foot.is_empty() {
            continue;
        }
        // The ankle's height and the world's down in the foot's axes, per frame.
        let mut seen = Vec::with_capacity(poses.len());
        for pose in poses {
            let mut q = *pose;
            q[DIMS_START..].copy_from_slice(dims);
            model.forward_kinematics(&mut data, &q);
            let f = data.frame_pose(frame);
            let down = f.rotation.inverse() * -Vector3::y();
            seen.push((f.translation.vector.y, down));
        }
        let lowest = seen.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
        let stance: Vec<Vector3<f64>> = seen
            .iter()
            .filter(|s| s.0 <= lowest + STANCE_BAND_M)
            .map(|s| s.1)
            .collect();
        if stance.len() < MIN_STANCE_FRAMES {
            continue;
        }
        let mean = stance.iter().sum::<Vector3<f64>>();
        let Some(turn) = UnitQuaternion::rotation_between(&mean, &Vector3::x()) else {
            continue;
        };
        if turn.angle() < MIN_TURN_RAD {
            continue;
        }
        let mut q = poses[0];
        q[DIMS_START..].copy_from_slice(dims);
        for k in on_foot {
            let local = base[offset_markers[k]].local_at(&q);
            offsets[k] = turn * (local + offsets[k]) - local;
        }
        out.push(Levelled {
            frame,
            stance_frames: stance.len(),
            turn_rad: turn.angle(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;

    /// Stance poses with the right foot pitched 15° at the ankle: its markers are turned so
    /// that the level foot (standing) puts them where the pitched one did.
    #[test]
    fn a_pitched_stance_foot_is_levelled() {
        let model = Model::bip2000();
        let frame = model.tag_point(model.tag_index("T01").unwrap()).frame;
        let locals = [
            Vector3::new(0.03, 0.0, -0.09),
            Vector3::new(0.045, 0.04, 0.147),
        ];
        let base: Vec<BodyPoint> = locals.iter().map(|l| BodyPoint::fixed(frame, *l)).collect();
        let level = standing();
        let mut pitched = level;
        pitched[1] += 15f64.to_radians();
        let dims = [level[21], level[22], level[23], level[24]];
        let mut offsets = vec![Vector3::zeros(); 2];
        let done = level_feet(&model, &base, &[0, 1], &mut offsets, &[pitched; 5], &dims);
        assert_eq!(done.len(), 1, "{done:?}");
        assert_eq!((done[0].frame, done[0].stance_frames), (frame, 5));
        assert!(
            (done[0].turn_rad - 15f64.to_radians()).abs() < 1e-9,
            "{done:?}"
        );
        let world = |q: &Q, p: &BodyPoint| {
            let mut data = model.new_data();
            model.forward_kinematics(&mut data, q);
            model.point_position(&data, q, p)
        };
        for (b, o) in base.iter().zip(&offsets) {
            let d = world(&pitched, b) - world(&level, &b.offset_by(*o));
            assert!(d.norm() < 1e-9, "{d}");
        }
        // Level already: nothing to do.
        let mut offsets = vec![Vector3::zeros(); 2];
        assert!(level_feet(&model, &base, &[0, 1], &mut offsets, &[level; 5], &dims).is_empty());
    }
}
