//! The one boundary between the model's nalgebra `f64` types and rapier's glam `f32` types
//! (rapier 0.36's public math is glam 0.33). Everything outside `sim` sees nalgebra only.

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Mat3, Pose, Rotation, Vector};

/// nalgebra vector → rapier vector.
pub(crate) fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// rapier vector → nalgebra vector.
pub(crate) fn from_vec(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// nalgebra isometry → rapier pose.
pub(crate) fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        to_vec(&iso.translation.vector),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// rapier pose → nalgebra isometry.
pub(crate) fn from_pose(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::from(from_vec(p.translation)),
        UnitQuaternion::new_normalize(Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}

/// nalgebra matrix → rapier matrix.
pub(crate) fn to_mat(m: &Matrix3<f64>) -> Mat3 {
    let col = |c: usize| to_vec(&m.column(c).into_owned());
    Mat3::from_cols(col(0), col(1), col(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_round_trip() {
        let iso = Isometry3::new(Vector3::new(0.1, -2.0, 3.5), Vector3::new(0.3, -1.2, 0.7));
        let back = from_pose(&to_pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        let m = iso.rotation.to_rotation_matrix().into_inner();
        let v = Vector3::new(0.2, 0.5, -0.9);
        assert!((from_vec(to_mat(&m) * to_vec(&v)) - m * v).norm() < 1e-6);
    }
}
