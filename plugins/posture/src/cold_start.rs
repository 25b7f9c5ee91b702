//! The cold start: standing, placed and turned as a rigid body onto the visible markers.
//!
//! Gauss-Newton from plain standing converges when the subject faces +X, but not from a
//! subject turned by more than a right angle. So the standing posture is first aligned
//! rigidly (Kabsch: SVD of the 3 × 3 cross-covariance of the model and observed markers) and the
//! rotation turned into the pelvis angles: R = R_Y(q20)·R_Z(q21)·R_X(q19) (bip2000-model.md
//! §1.2), pelvis origin (q16, H + q17, q18) with H the standing pelvis height.

use nalgebra::{Matrix3, Point3, Vector3};

use bip_model::{BodyPoint, Data, Model, Q};

/// Needs at least this many visible markers, not all on a line.
const MIN_POINTS: usize = 3;

/// Moves the pelvis of `q` (a standing posture) so that its markers best match the visible
/// observed ones. Leaves `q` unchanged when fewer than three markers or a degenerate layout.
pub fn align_pelvis(
    model: &Model,
    data: &mut Data,
    points: &[BodyPoint],
    observed: &[Point3<f64>],
    visible: &[bool],
    q: &mut Q,
) {
    let n = visible.iter().filter(|v| **v).count();
    if n < MIN_POINTS {
        return;
    }
    model.forward_kinematics(data, q);
    let (mut cm, mut co) = (Vector3::zeros(), Vector3::zeros());
    for i in 0..points.len() {
        if visible[i] {
            cm += model.point_position(data, q, &points[i]).coords;
            co += observed[i].coords;
        }
    }
    cm /= n as f64;
    co /= n as f64;
    let mut cov = Matrix3::zeros();
    for i in 0..points.len() {
        if visible[i] {
            let m = model.point_position(data, q, &points[i]).coords - cm;
            cov += (observed[i].coords - co) * m.transpose();
        }
    }
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return;
    };
    if svd.singular_values[1] <= 1e-9 * svd.singular_values[0].max(1e-300) {
        return; // markers on a line: the rotation about it is unknown
    }
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    // Pelvis origin at standing, and where the rigid motion takes it.
    let origin = data.frame_origin(6);
    let moved = r * (origin - cm) + co;
    let height = origin.y - q[16];
    q[15] = moved.x;
    q[16] = moved.y - height;
    q[17] = moved.z;
    q[18] = (-r[(1, 2)]).atan2(r[(1, 1)]);
    q[19] = (-r[(2, 0)]).atan2(r[(0, 0)]);
    q[20] = r[(1, 0)].clamp(-1.0, 1.0).asin();
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::{MarkerSet, standing};

    #[test]
    fn recovers_the_pelvis_pose_of_a_turned_standing_subject() {
        let model = Model::bip2000();
        let set = MarkerSet::report13(&model);
        let mut data = model.new_data();
        for (yaw, pitch, roll) in [(2.5, 0.1, -0.2), (-3.0, -0.4, 0.3), (0.3, 0.0, 0.0)] {
            let mut truth = standing();
            truth[15] = 1.2;
            truth[16] = -0.05;
            truth[17] = -0.4;
            truth[18] = roll;
            truth[19] = yaw;
            truth[20] = pitch;
            model.forward_kinematics(&mut data, &truth);
            let obs: Vec<Point3<f64>> = set
                .points()
                .iter()
                .map(|p| model.point_position(&data, &truth, p))
                .collect();
            let mut q = standing();
            align_pelvis(
                &model,
                &mut data,
                set.points(),
                &obs,
                &vec![true; obs.len()],
                &mut q,
            );
            for i in 15..21 {
                assert!(
                    (q[i] - truth[i]).abs() < 1e-9,
                    "q{}: {} vs {}",
                    i + 1,
                    q[i],
                    truth[i]
                );
            }
        }
    }
}
