//! The feet as collision boxes: for each foot, the box spanning its sole corners (tags 1–4 on
//! the right foot, 11–14 on the left), its bottom face on the sole plane, [`FOOT_THICKNESS`]
//! thick. The same boxes go into the simulation, the URDF and the MJCF.

use nalgebra::Vector3;

use crate::{Model, Q};

/// Thickness of a foot box above the sole [m].
pub const FOOT_THICKNESS: f64 = 0.02;

/// Sole-corner tags of the right and left feet (1-based tag numbers).
pub const SOLE_TAGS: [[usize; 4]; 2] = [[1, 2, 3, 4], [11, 12, 13, 14]];

/// A foot's collision box in its frame's axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootBox {
    /// The foot's frame.
    pub frame: usize,
    /// Centre of the box in the frame [m].
    pub center: Vector3<f64>,
    /// Half extents along the frame's axes [m].
    pub half_extents: Vector3<f64>,
}

impl FootBox {
    /// The four corners of the bottom face (the sole), in the frame, going round.
    pub fn sole_corners(&self) -> [Vector3<f64>; 4] {
        let (c, h) = (self.center, self.half_extents);
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .map(|(sy, sz)| Vector3::new(c.x + h.x, c.y + sy * h.y, c.z + sz * h.z))
    }
}

/// The right and left foot boxes at posture `q` (only its body dimensions matter). `Err` names
/// what is wrong when the model's sole tags do not describe two flat feet.
pub fn foot_boxes(model: &Model, q: &Q) -> Result<[FootBox; 2], &'static str> {
    let one = |tags: [usize; 4]| -> Result<FootBox, &'static str> {
        if tags.iter().any(|&t| t == 0 || t > model.n_tags()) {
            return Err("the model has no sole-corner tags 1-4 and 11-14");
        }
        let pts = tags.map(|t| model.tag_point(t - 1));
        let frame = pts[0].frame;
        if pts.iter().any(|p| p.frame != frame) {
            return Err("the sole corners of a foot are on different frames");
        }
        let local = pts.map(|p| p.local_at(q));
        let lo = local
            .iter()
            .fold(Vector3::repeat(f64::INFINITY), |a, v| a.inf(v));
        let hi = local
            .iter()
            .fold(Vector3::repeat(f64::NEG_INFINITY), |a, v| a.sup(v));
        if hi.x - lo.x > 1e-9 {
            return Err("the sole corners of a foot are not on one plane x = const");
        }
        // Foot frames: local x points down to the sole.
        let half = Vector3::new(
            0.5 * FOOT_THICKNESS,
            0.5 * (hi.y - lo.y),
            0.5 * (hi.z - lo.z),
        );
        Ok(FootBox {
            frame,
            center: Vector3::new(hi.x - half.x, 0.5 * (hi.y + lo.y), 0.5 * (hi.z + lo.z)),
            half_extents: half,
        })
    };
    Ok([one(SOLE_TAGS[0])?, one(SOLE_TAGS[1])?])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::standing;

    #[test]
    fn boxes_span_the_sole_corners_at_ground_level() {
        let model = Model::bip2000();
        let q = standing();
        let mut data = model.new_data();
        model.forward_kinematics(&mut data, &q);
        let feet = foot_boxes(&model, &q).unwrap();
        for f in &feet {
            // Tags: toes at +0.170, heels at -0.120, width 0.18 at the toes.
            assert!((f.half_extents.z - 0.145).abs() < 1e-12);
            assert!((f.half_extents.y - 0.090).abs() < 1e-12);
            let pose = data.frame_pose(f.frame);
            for c in f.sole_corners() {
                let w = pose * nalgebra::Point3::from(c);
                assert!(w.y.abs() < 1e-12, "sole corner {w} not on the ground");
            }
        }
        assert_eq!([feet[0].frame, feet[1].frame], [12, 19]);
    }
}
