//! The ground of a trial, found from the sole corners of its postures: its height and, on a
//! treadmill, the velocity of the belt.
//!
//! In walking some sole corner touches the ground in every frame, so in most frames the lowest
//! corner is a stance corner, and medians over the frames ignore the others:
//! - **height**: the median height of the lowest corner, so a recording whose soles sit a little
//!   above or below y = 0 (ankle height calibration, floor offset) still gets its contacts;
//! - **each foot's stance height** above that plane: the median of a foot's lowest corner over
//!   the frames where it is clearly the lower foot (by [`SINGLE_SUPPORT_GAP_M`]). The two differ
//!   when a lab places its left and right joint centres differently (walking2 of opensim-core:
//!   `LAJC` 9 mm above `RAJC` in stance, the left stance sole 1.7 cm above the right) while BIP
//!   has one ankle height; the simulation gives each foot a sole of its own thickness
//!   ([`crate::sim::SimConfig::sole_heights`]) so both stand where the kinematics puts them;
//! - **velocity**: the median horizontal velocity of the lowest corner. Overground the stance
//!   foot stands still and this is noise (under [`MIN_BELT_SPEED_M_S`] the ground is still); on a
//!   treadmill the stance foot rides backward on the belt (subject01 of OpenSim's gait example:
//!   1.1 m/s, faster than any speed a contact test can allow), so contacts are judged relative to
//!   the belt ([`crate::contact::ContactConfig::ground_velocity`]).
//!
//! A belt at constant velocity changes no force: in the belt's frame the trial is an overground
//! walk with the same dynamics ([`Ground::to_belt_frame`], what the simulation tracks).

use bip_model::{BodyPoint, Model, NQ};
use nalgebra::Point3;

use crate::contact::{ContactError, corner_points};
use crate::rnea::NV;
use crate::series::Motion;

/// Below this median stance-corner speed the ground is taken as still [m/s].
pub const MIN_BELT_SPEED_M_S: f64 = 0.2;

/// A foot is clearly the lower one (single support) when its lowest corner is this much below
/// the other foot's [m].
pub const SINGLE_SUPPORT_GAP_M: f64 = 0.005;

/// The ground plane of a trial.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Ground {
    /// Height [m] (world Y).
    pub height_m: f64,
    /// Velocity of its surface [m/s], world X and Z (zero overground).
    pub velocity_m_s: [f64; 2],
    /// Height above the plane of the right and left feet's lowest corners in single support
    /// [m] (module doc; 0 for a foot never clearly the lower one).
    pub stance_m: [f64; 2],
}

impl Ground {
    /// The ground of `motion` (module doc); `Err` when the model lacks a sole corner tag.
    pub fn estimate(model: &Model, motion: &Motion) -> Result<Self, ContactError> {
        let corners = corner_points(model)?;
        let mut data = model.new_data();
        let n = motion.q.len();
        let (mut heights, mut vx, mut vz) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        let mut stance = [Vec::with_capacity(n), Vec::with_capacity(n)];
        let mut pos = [Point3::origin()];
        let mut jac = [[0.0; NQ]; 3];
        for (q, qd) in motion.q.iter().zip(&motion.qd) {
            model.forward_kinematics(&mut data, q);
            let height = |c: &BodyPoint| model.point_position(&data, q, c).y;
            let lowest = corners
                .iter()
                .min_by(|a, b| height(a).total_cmp(&height(b)))
                .expect("eight corners");
            let foot_low = |side: usize| {
                corners[4 * side..4 * side + 4]
                    .iter()
                    .map(height)
                    .fold(f64::INFINITY, f64::min)
            };
            let (right, left) = (foot_low(0), foot_low(1));
            if right + SINGLE_SUPPORT_GAP_M < left {
                stance[0].push(right);
            } else if left + SINGLE_SUPPORT_GAP_M < right {
                stance[1].push(left);
            }
            model.points_jacobian(&data, q, std::slice::from_ref(lowest), &mut pos, &mut jac);
            let v = |row: &[f64; NQ]| (0..NV).map(|i| row[i] * qd[i]).sum::<f64>();
            heights.push(pos[0].y);
            vx.push(v(&jac[0]));
            vz.push(v(&jac[2]));
        }
        let velocity = [median(vx), median(vz)];
        let still = velocity[0].hypot(velocity[1]) < MIN_BELT_SPEED_M_S;
        let height_m = median(heights);
        let stance_m = stance.map(|h| {
            if h.is_empty() {
                0.0
            } else {
                median(h) - height_m
            }
        });
        Ok(Self {
            height_m,
            velocity_m_s: if still { [0.0; 2] } else { velocity },
            stance_m,
        })
    }

    /// True on a treadmill.
    pub fn is_moving(&self) -> bool {
        self.velocity_m_s != [0.0; 2]
    }

    /// `motion` seen from the belt (a frame moving with the ground, which coincides with the
    /// world's at the first frame): the pelvis translations q16 and q18 gain `−v (t − t₀)`, their
    /// rates `−v`; accelerations, and so every force, are unchanged. Nothing changes overground.
    pub fn to_belt_frame(&self, motion: &mut Motion) {
        let [vx, vz] = self.velocity_m_s;
        let t0 = motion.time.first().copied().unwrap_or(0.0);
        for ((t, q), qd) in motion.time.iter().zip(&mut motion.q).zip(&mut motion.qd) {
            let [dx, dz] = self.travel_m(t0, *t);
            q[15] -= dx;
            q[17] -= dz;
            qd[15] -= vx;
            qd[17] -= vz;
        }
    }

    /// How far the surface moved from `t0` to `t` [m], world X and Z: what a posture in the
    /// belt's frame ([`Ground::to_belt_frame`] from `t0`) adds to its q16, q18 back in the world.
    pub fn travel_m(&self, t0: f64, t: f64) -> [f64; 2] {
        self.velocity_m_s.map(|v| v * (t - t0))
    }
}

/// The median (the upper one of an even count); 0 for none.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::PostureSeries;
    use bip_model::standing;

    /// Standing on both flat feet 2 cm above y = 0, riding at `v` m/s along X, 100 Hz for 1 s.
    fn riding(v: f64) -> Motion {
        let mut s = PostureSeries::default();
        for k in 0..100 {
            let t = k as f64 / 100.0;
            let mut q = standing();
            q[15] = v * t;
            q[16] = 0.02;
            q[13] = 0.05 * (6.0 * t).sin(); // some trunk motion
            s.time.push(t);
            s.q.push(q);
        }
        s.motion(0.0).unwrap()
    }

    #[test]
    fn a_treadmill_belt_is_found_and_removed() {
        let model = Model::bip2000();
        let mut m = riding(-1.1);
        let g = Ground::estimate(&model, &m).unwrap();
        assert!((g.height_m - 0.02).abs() < 1e-9, "{g:?}");
        assert!(g.is_moving());
        assert!((g.velocity_m_s[0] + 1.1).abs() < 1e-9 && g.velocity_m_s[1].abs() < 1e-9);
        g.to_belt_frame(&mut m);
        assert!(m.q.iter().all(|q| q[15].abs() < 1e-9));
        assert!(m.qd.iter().all(|qd| qd[15].abs() < 1e-9));
        assert_eq!(Ground::estimate(&model, &m).unwrap().velocity_m_s, [0.0; 2]);
    }

    /// Single support on the right foot for 60 frames at 1 cm below y = 0, then on the left at
    /// 5 mm above (the other knee bent 1 rad, its foot 20 cm up): the plane is the right's (the
    /// median lowest corner), the left foot's stance 15 mm above it.
    #[test]
    fn each_foot_stands_at_its_own_height() {
        let mut s = PostureSeries::default();
        for k in 0..100 {
            let right = k < 60;
            let mut q = standing();
            q[if right { 6 } else { 2 }] = 1.0;
            q[16] += if right { -0.01 } else { 0.005 };
            q[13] = 0.001 * k as f64; // no row repeats the one before
            s.time.push(k as f64 / 100.0);
            s.q.push(q);
        }
        let g = Ground::estimate(&Model::bip2000(), &s.motion(0.0).unwrap()).unwrap();
        assert!((g.height_m + 0.01).abs() < 1e-9, "{g:?}");
        assert!(g.stance_m[0].abs() < 1e-9, "{g:?}");
        assert!((g.stance_m[1] - 0.015).abs() < 1e-9, "{g:?}");
    }

    #[test]
    fn slow_drift_is_still_ground() {
        let model = Model::bip2000();
        let g = Ground::estimate(&model, &riding(0.1)).unwrap();
        assert!(!g.is_moving(), "{g:?}");
    }
}
