//! Feet out of the floor: the postures of a trial with each foot turned about its ankle (q1, q2
//! right; q5, q6 left) by the smallest angles that bring its sole corners up to the ground.
//!
//! BIP's foot is a flat rectangle whose heel corners sit 12 cm behind the ankle and whose toe
//! corners 17 cm ahead; a human foot rolls on a rounded heel under the ankle, on a compressing
//! shoe, and over the toes' joints. Mapped on BIP, a captured heel strike pitches BIP's foot toe
//! up about the ankle and drives its heel corners up to 2 cm into the floor, and push-off its toe
//! corners 1 cm (walking2 of opensim-core). A simulated foot cannot go there: the leg stays that
//! much too long and the pelvis is pushed up by it at every heel strike (3 cm). Turned out of the
//! floor, the posture is one BIP can take with the same pelvis, hips and knees; only the ankles
//! differ, by the angles [`FloorFix`] reports.
//!
//! Each foot's floor is the ground plus its stance height ([`Ground::stance_m`]): the simulated
//! foot is given a sole of that thickness ([`crate::sim::SimConfig::sole_heights`]), so the
//! kinematic sole may rest that far above (or below) the plane.
//!
//! Per frame and foot, a few Gauss-Newton steps on the two ankle angles: the corners below the
//! floor are the residuals (an active set, so a corner a turn brings down joins), each
//! angle changed at most [`MAX_TURN_RAD`], each turn weighed against the depth it removes
//! ([`TURN_COST`]). A sole entirely below the floor (the ankle itself too
//! low) cannot be lifted by turning: what is left is left to the contact.

use bip_model::{BodyPoint, Model, NQ, Q};
use nalgebra::{Matrix2, Point3, Vector2};

use crate::contact::{ContactError, corner_points};
use crate::ground::Ground;
use crate::series::{Motion, PostureSeries, SeriesError};

/// Largest change of an ankle angle [rad] (30°).
pub const MAX_TURN_RAD: f64 = 0.52;

/// The ankle angles of each foot (0-based q indices: frontal, sagittal), right then left.
const ANKLES: [[usize; 2]; 2] = [[0, 1], [4, 5]];

/// Gauss-Newton steps per foot and frame.
const STEPS: usize = 4;

/// A corner counts as in the floor below this depth [m].
const TOLERANCE_M: f64 = 1e-4;

/// Cost of a turn against the depth it removes [m²/rad²]: a radian weighs as 1 cm of depth, so a
/// heel 2 cm deep comes up to within 0.1 mm, and a flat sole a little low is not tilted far for
/// it. (Ten times more left subject01's heel strikes 1–2 mm in the floor and doubled its pelvis
/// error in the simulation.)
const TURN_COST: f64 = 1e-4;

/// What turning the feet out of the floor changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct FloorFix {
    /// Rows where a foot was turned.
    pub rows: usize,
    /// Largest and RMS (over the turned feet of those rows) change of an ankle angle [deg].
    pub max_deg: f64,
    pub rms_deg: f64,
    /// Deepest corner before and after [m] (0 when none was below its floor).
    pub depth_before_m: f64,
    pub depth_after_m: f64,
}

/// What a simulation of a trial tracks: its postures with the feet out of the floor, low-passed
/// and differentiated; the ground they stand on; what the turns changed.
#[derive(Clone, Debug)]
pub struct Tracked {
    pub motion: Motion,
    pub ground: Ground,
    /// The turns of the postures before the low-pass, and those the low-passed ones needed (the
    /// filter rounds a heel strike a few millimetres back into the floor), which were added to
    /// the postures before low-passing them again.
    pub fix: FloorFix,
    pub refix: FloorFix,
    /// On a treadmill, the motion is in the belt's frame ([`Ground::to_belt_frame`]) from this
    /// time on [s]; `None` overground.
    pub belt_from: Option<f64>,
}

/// A trial's postures cannot be tracked.
#[derive(Debug, thiserror::Error)]
pub enum TrackedError {
    #[error(transparent)]
    Series(#[from] SeriesError),
    #[error(transparent)]
    Contact(#[from] ContactError),
}

/// The motion a simulation of `series` tracks (`bipmirror simulate` and the window): the ground
/// found from the postures low-passed at `cutoff_hz` ([`Ground::estimate`]); with `turn_feet`,
/// the postures with their feet turned out of its floor, low-passed and differentiated, then, as
/// the filter rounds a heel strike back into the floor, the turns the low-passed postures need
/// added to the postures and all low-passed again; without, the postures as given, low-passed.
/// A treadmill trial is then put in its belt's frame (same forces, still ground).
pub fn motion_to_track(
    model: &Model,
    series: &PostureSeries,
    cutoff_hz: f64,
    turn_feet: bool,
) -> Result<Tracked, TrackedError> {
    let as_given = series.motion(cutoff_hz)?;
    let ground = Ground::estimate(model, &as_given)?;
    let (mut motion, fix, refix) = if turn_feet {
        turned_out_of_floor(model, series, cutoff_hz, &ground)?
    } else {
        (as_given, FloorFix::default(), FloorFix::default())
    };
    let belt_from = ground.is_moving().then(|| {
        ground.to_belt_frame(&mut motion);
        motion.time[0]
    });
    Ok(Tracked {
        motion,
        ground,
        fix,
        refix,
        belt_from,
    })
}

/// The postures of `series` turned out of the floor of `ground`, low-passed; then the turns the
/// low-passed postures need added to the postures and all low-passed again ([`motion_to_track`]).
fn turned_out_of_floor(
    model: &Model,
    series: &PostureSeries,
    cutoff_hz: f64,
    ground: &Ground,
) -> Result<(Motion, FloorFix, FloorFix), TrackedError> {
    let (mut lifted, fix) = feet_out_of_floor(model, series, ground)?;
    let mut motion = lifted.motion(cutoff_hz)?;
    let mut turned = motion.q.clone();
    let refix = FloorTurner::new(model, ground)?.turn_all(&mut turned);
    if refix.rows > 0 {
        // The turns the low-passed postures need, added to the postures they came from (held
        // rows stay held) and low-passed with them: the rates follow the turned angles.
        for (k, (after, before)) in turned.iter().zip(&motion.q).enumerate() {
            if series.is_held(k) {
                lifted.q[k] = lifted.q[k - 1];
                continue;
            }
            for &i in ANKLES.iter().flatten() {
                lifted.q[k][i] += after[i] - before[i];
            }
        }
        motion = lifted.motion(cutoff_hz)?;
    }
    Ok((motion, fix, refix))
}

/// `series` with its feet turned out of the floor of `ground` (module doc).
pub fn feet_out_of_floor(
    model: &Model,
    series: &PostureSeries,
    ground: &Ground,
) -> Result<(PostureSeries, FloorFix), ContactError> {
    let mut out = series.clone();
    let fix = FloorTurner::new(model, ground)?.turn_all(&mut out.q);
    Ok((out, fix))
}

/// Turns postures' feet out of one ground's floor.
struct FloorTurner<'a> {
    model: &'a Model,
    ground: &'a Ground,
    corners: [BodyPoint; 8],
    data: bip_model::Data,
}

impl<'a> FloorTurner<'a> {
    fn new(model: &'a Model, ground: &'a Ground) -> Result<Self, ContactError> {
        Ok(Self {
            model,
            ground,
            corners: corner_points(model)?,
            data: model.new_data(),
        })
    }

    /// Turns every posture of `qs` (module doc); what changed.
    fn turn_all(&mut self, qs: &mut [Q]) -> FloorFix {
        let model = self.model;
        let mut fix = FloorFix::default();
        let (mut sq, mut turned) = (0.0, 0usize);
        for q in qs {
            let mut row_turned = false;
            for (side, &ankle) in ANKLES.iter().enumerate() {
                let floor = self.ground.height_m + self.ground.stance_m[side];
                let feet = &self.corners[4 * side..4 * side + 4];
                let before = depth(model, &mut self.data, q, feet, floor);
                if before <= TOLERANCE_M {
                    continue;
                }
                let start = ankle.map(|i| q[i]);
                turn(model, &mut self.data, q, feet, floor, ankle, start);
                let after = depth(model, &mut self.data, q, feet, floor);
                fix.depth_before_m = fix.depth_before_m.max(before);
                fix.depth_after_m = fix.depth_after_m.max(after);
                for (k, &i) in ankle.iter().enumerate() {
                    let d = (q[i] - start[k]).to_degrees();
                    fix.max_deg = fix.max_deg.max(d.abs());
                    sq += d * d;
                }
                turned += 2;
                row_turned = true;
            }
            fix.rows += usize::from(row_turned);
        }
        fix.rms_deg = if turned > 0 {
            (sq / turned as f64).sqrt()
        } else {
            0.0
        };
        fix
    }
}

/// How far the lowest of `feet` is below `floor` at `q` [m] (≤ 0: none is).
fn depth(model: &Model, data: &mut bip_model::Data, q: &Q, feet: &[BodyPoint], floor: f64) -> f64 {
    model.forward_kinematics(data, q);
    feet.iter()
        .map(|c| floor - model.point_position(data, q, c).y)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Gauss-Newton on the ankle angles `ankle` of `q` (module doc), `start` their values before:
/// least squares of the corners' depths plus [`TURN_COST`] times the turn; the angles of the
/// lowest cost are kept.
fn turn(
    model: &Model,
    data: &mut bip_model::Data,
    q: &mut Q,
    feet: &[BodyPoint],
    floor: f64,
    ankle: [usize; 2],
    start: [f64; 2],
) {
    let mut pos = [Point3::origin(); 4];
    let mut jac = [[0.0; NQ]; 12];
    let (mut best, mut best_cost) = (start, f64::INFINITY);
    for step in 0..=STEPS {
        model.forward_kinematics(data, q);
        model.points_jacobian(data, q, feet, &mut pos, &mut jac);
        let turned = Vector2::new(q[ankle[0]] - start[0], q[ankle[1]] - start[1]);
        let (mut a, mut b) = (Matrix2::identity() * TURN_COST, -turned * TURN_COST);
        let mut cost = TURN_COST * turned.norm_squared();
        for (c, p) in pos.iter().enumerate() {
            let below = floor - p.y;
            if below > TOLERANCE_M {
                // Heights of the corners in the floor: y + J Δ; wanted: the floor.
                let j = Vector2::new(jac[3 * c + 1][ankle[0]], jac[3 * c + 1][ankle[1]]);
                a += j * j.transpose();
                b += j * below;
                cost += below * below;
            }
        }
        if cost < best_cost {
            (best, best_cost) = (ankle.map(|i| q[i]), cost);
        }
        if step == STEPS || b.norm() < 1e-12 {
            break;
        }
        let Some(delta) = a.cholesky().map(|ch| ch.solve(&b)) else {
            break;
        };
        for k in 0..2 {
            let i = ankle[k];
            q[i] = (q[i] + delta[k]).clamp(start[k] - MAX_TURN_RAD, start[k] + MAX_TURN_RAD);
        }
    }
    for (k, &i) in ankle.iter().enumerate() {
        q[i] = best[k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;

    /// Standing with the right foot pitched about its ankle so one end of its sole dips below
    /// the floor: turned back flat, the left foot untouched.
    #[test]
    fn a_pitched_foot_is_turned_back_onto_the_floor() {
        let model = Model::bip2000();
        let mut q = standing();
        q[1] = 0.2;
        let series = PostureSeries::from_rows([(0.0, q), (0.01, standing())]).unwrap();
        let ground = Ground::default();
        let mut data = model.new_data();
        let feet = &corner_points(&model).unwrap()[..4];
        let before = depth(&model, &mut data, &series.q[0], feet, 0.0);
        assert!(before > 0.01, "the pitch puts a corner {before} m deep");
        let (out, fix) = feet_out_of_floor(&model, &series, &ground).unwrap();
        let after = depth(&model, &mut data, &out.q[0], feet, 0.0);
        assert!(after < 2.0 * TOLERANCE_M, "still {after} m deep");
        assert!(out.q[0][1].abs() < 0.02, "ankle pitch {}", out.q[0][1]);
        assert_eq!(out.q[1], series.q[1], "a flat posture is not changed");
        assert_eq!(
            out.q[0][4..],
            series.q[0][4..],
            "only the right ankle turns"
        );
        assert_eq!(fix.rows, 1);
        assert!((fix.depth_before_m - before).abs() < 1e-12);
        assert!(fix.max_deg > 10.0 && fix.max_deg <= MAX_TURN_RAD.to_degrees());
    }

    /// The stance height of a foot is its floor: soles 1 cm into the plane but on their feet's
    /// floors (stance heights −1 cm) are not turned.
    #[test]
    fn each_foot_has_its_own_floor() {
        let model = Model::bip2000();
        let series = PostureSeries::from_rows([(0.0, standing())]).unwrap();
        let ground = Ground {
            height_m: 0.01,
            stance_m: [-0.01, -0.01],
            ..Ground::default()
        };
        let (out, fix) = feet_out_of_floor(&model, &series, &ground).unwrap();
        assert_eq!(out.q, series.q);
        assert_eq!(fix, FloorFix::default());
    }
}
