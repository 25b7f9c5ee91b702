//! URDF export of a model at fixed body dimensions.
//!
//! Each Khalil-Kleinfinger frame becomes a link named after the frame; the transform from its
//! antecedent becomes the joint origin (`Rot_x(α)·Trans_x(r)·Rot_z(θ0)·Trans_z(λ0)`, lengths
//! evaluated at the dimensions) and the joint moves about or along the new z axis, with the
//! model's sign in the axis, so a URDF joint value is exactly the model's q. Joints are named
//! with their q first (`q4_r_hip_sagittal`). The free-floating pelvis is the model's own chain
//! of three prismatic and three revolute joints through massless links (no `floating` joint),
//! so all 21 joint values can be set by any URDF tool. Limits are the robot's joint stops;
//! unbounded rotations are `continuous`, unbounded translations get ±[`FREE_TRANSLATION_M`].
//! Inertias are about the centre of mass, made physically realizable by [`positive_inertia`]
//! (the coarse source data makes some light solids slightly indefinite). Every tag is a fixed link
//! named after it (`T01` …). A frame carrying nothing (no joint, mass, tag or child) is left out.
//! Links get a cylinder to each child joint and tag as visual geometry (a stick figure); each foot
//! gets its collision box ([`crate::feet`]).

use std::fmt::Write;

use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion, Vector3};

use crate::feet::FootBox;
use crate::limits::LimitSet;
use crate::model::{Joint, Model};
use crate::{Q, with_dims};

/// Smallest principal inertia written [kg·m²] (reference, suggestion 5).
pub const MIN_INERTIA: f64 = 1e-4;

/// Travel written for unbounded prismatic joints [m] (URDF requires limits there).
pub const FREE_TRANSLATION_M: f64 = 100.0;

/// Radius of the stick-figure cylinders drawn between joints [m].
const BONE_RADIUS: f64 = 0.02;

/// Effort and velocity written in every joint limit (URDF requires them; the source has no
/// actuator data in these units).
const EFFORT: f64 = 1000.0;
const VELOCITY: f64 = 10.0;

/// The URDF text of `model` with body dimensions `dims` (hip half-width, femur, tibia, ankle
/// height, m).
pub fn export(model: &Model, dims: [f64; 4]) -> String {
    let q0: Q = with_dims(&[0.0; crate::NQ], dims);
    let limits = model.limits(LimitSet::Robot);
    let mut out = String::new();
    let _ = writeln!(out, r#"<?xml version="1.0"?>"#);
    let _ = writeln!(
        out,
        "<!-- {} exported by bip_model; body dimensions (q22..q25) = {:?} m. Joint values are the model's q (rad, m). -->",
        model.name(),
        dims
    );
    let _ = writeln!(out, r#"<robot name="{}">"#, model.name());
    // A model without the sole-corner tags simply has no collision geometry.
    let feet: Vec<FootBox> = crate::feet::foot_boxes(model, &q0)
        .map(Vec::from)
        .unwrap_or_default();
    for j in 0..model.n_frames() {
        if j != 0 && carries_nothing(model, j) {
            continue;
        }
        write_link(&mut out, model, j, &q0, &feet);
        if j == 0 {
            continue;
        }
        let f = model.frame(j);
        let (xyz, rpy) = joint_origin(model, j, &q0);
        let parent = model.frame_name(f.parent());
        let (name, kind, axis_sign) = match f.joint() {
            Joint::Fixed => (format!("fixed_{}", f.name()), "fixed", 0.0),
            Joint::Revolute { q, sign } => {
                let kind = if limits[q].is_free() {
                    "continuous"
                } else {
                    "revolute"
                };
                (model.q_name(q).to_string(), kind, sign)
            }
            Joint::Prismatic { q, sign } => (model.q_name(q).to_string(), "prismatic", sign),
        };
        let _ = writeln!(out, r#"  <joint name="{name}" type="{kind}">"#);
        let _ = writeln!(out, r#"    <parent link="{parent}"/>"#);
        let _ = writeln!(out, r#"    <child link="{}"/>"#, f.name());
        let _ = writeln!(
            out,
            r#"    <origin xyz="{}" rpy="{}"/>"#,
            triple(&xyz),
            triple(&rpy)
        );
        if let Some(q) = f.joint().q_index() {
            let _ = writeln!(out, r#"    <axis xyz="0 0 {axis_sign}"/>"#);
            let b = limits[q];
            if kind != "continuous" {
                let (lo, hi) = if b.is_free() {
                    (-FREE_TRANSLATION_M, FREE_TRANSLATION_M)
                } else {
                    (b.lo, b.hi)
                };
                let _ = writeln!(
                    out,
                    r#"    <limit lower="{lo}" upper="{hi}" effort="{EFFORT}" velocity="{VELOCITY}"/>"#
                );
            }
        }
        let _ = writeln!(out, "  </joint>");
    }
    for t in 0..model.n_tags() {
        let p = model.tag_point(t);
        let name = model.tag_name(t);
        let _ = writeln!(out, r#"  <link name="{name}"/>"#);
        let _ = writeln!(out, r#"  <joint name="{name}_fixed" type="fixed">"#);
        let _ = writeln!(out, r#"    <parent link="{}"/>"#, model.frame_name(p.frame));
        let _ = writeln!(out, r#"    <child link="{name}"/>"#);
        let _ = writeln!(
            out,
            r#"    <origin xyz="{}" rpy="0 0 0"/>"#,
            triple(&p.local_at(&q0))
        );
        let _ = writeln!(out, "  </joint>");
    }
    let _ = writeln!(out, "</robot>");
    out
}

pub(crate) fn carries_nothing(model: &Model, j: usize) -> bool {
    let f = model.frame(j);
    f.joint() == Joint::Fixed
        && f.body().mass == 0.0
        && !(1..model.n_frames()).any(|k| model.frame_parent(k) == Some(j))
        && !(0..model.n_tags()).any(|t| model.tag_point(t).frame == j)
}

/// Placement of frame `j` in its antecedent at `q0` (joint values zero):
/// `Rot_x(α)·Trans_x(r)·Rot_z(θ0)·Trans_z(λ0)` as a translation and a rotation.
pub(crate) fn placement(model: &Model, j: usize, q0: &Q) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let f = model.frame(j);
    let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), f.alpha())
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), f.theta().eval(q0));
    let xyz =
        Vector3::new(f.r().eval(q0), 0.0, 0.0) + rot * Vector3::new(0.0, 0.0, f.lambda().eval(q0));
    (xyz, rot)
}

/// Origin of the joint of frame `j` in its antecedent: translation and URDF roll-pitch-yaw.
fn joint_origin(model: &Model, j: usize, q0: &Q) -> (Vector3<f64>, Vector3<f64>) {
    let (xyz, rot) = placement(model, j, q0);
    let (roll, pitch, yaw) = rot.euler_angles();
    (xyz, Vector3::new(roll, pitch, yaw))
}

fn write_link(out: &mut String, model: &Model, j: usize, q0: &Q, feet: &[FootBox]) {
    let name = model.frame_name(j);
    let body = model.frame(j).body();
    // Sticks to the child joints (not along the virtual pelvis translations) and to the tags.
    let bones: Vec<Vector3<f64>> = (1..model.n_frames())
        .filter(|&k| model.frame_parent(k) == Some(j) && !carries_nothing(model, k))
        .filter(|&k| !matches!(model.frame(k).joint(), Joint::Prismatic { .. }))
        .map(|k| joint_origin(model, k, q0).0)
        .chain(
            (0..model.n_tags())
                .map(|t| model.tag_point(t))
                .filter(|p| p.frame == j)
                .map(|p| p.local_at(q0)),
        )
        .filter(|d| d.norm() > BONE_RADIUS)
        .collect();
    if body.mass <= 0.0 && bones.is_empty() {
        let _ = writeln!(out, r#"  <link name="{name}"/>"#);
        return;
    }
    let _ = writeln!(out, r#"  <link name="{name}">"#);
    if body.mass > 0.0 {
        let i = positive_inertia(&body.inertia_com());
        let _ = writeln!(out, "    <inertial>");
        let _ = writeln!(
            out,
            r#"      <origin xyz="{}" rpy="0 0 0"/>"#,
            triple(&body.com)
        );
        let _ = writeln!(out, r#"      <mass value="{}"/>"#, body.mass);
        let _ = writeln!(
            out,
            r#"      <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/>"#,
            i[(0, 0)],
            i[(0, 1)],
            i[(0, 2)],
            i[(1, 1)],
            i[(1, 2)],
            i[(2, 2)]
        );
        let _ = writeln!(out, "    </inertial>");
    }
    for d in bones {
        let rot = UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let (roll, pitch, yaw) = rot.euler_angles();
        let _ = writeln!(out, "    <visual>");
        let _ = writeln!(
            out,
            r#"      <origin xyz="{}" rpy="{}"/>"#,
            triple(&(d * 0.5)),
            triple(&Vector3::new(roll, pitch, yaw))
        );
        let _ = writeln!(
            out,
            r#"      <geometry><cylinder radius="{BONE_RADIUS}" length="{}"/></geometry>"#,
            d.norm()
        );
        let _ = writeln!(out, "    </visual>");
    }
    for f in feet.iter().filter(|f| f.frame == j) {
        let _ = writeln!(out, "    <collision>");
        let _ = writeln!(
            out,
            r#"      <origin xyz="{}" rpy="0 0 0"/>"#,
            triple(&f.center)
        );
        let _ = writeln!(
            out,
            r#"      <geometry><box size="{}"/></geometry>"#,
            triple(&(f.half_extents * 2.0))
        );
        let _ = writeln!(out, "    </collision>");
    }
    let _ = writeln!(out, "  </link>");
}

/// `inertia` made physically realizable: its principal moments raised to at least
/// [`MIN_INERTIA`], then, if one exceeds the sum of the other two (no rigid body has such
/// moments, and MuJoCo refuses them), the other two raised by half the excess each, so the
/// largest equals their sum. An inertia that is already realizable is returned unchanged
/// (symmetrized).
pub fn positive_inertia(inertia: &Matrix3<f64>) -> Matrix3<f64> {
    let sym = (inertia + inertia.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let mut moments = eig.eigenvalues.map(|l| l.max(MIN_INERTIA));
    for i in 0..3 {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        let excess = moments[i] - moments[j] - moments[k];
        if excess > 0.0 {
            moments[j] += 0.5 * excess;
            moments[k] += 0.5 * excess;
        }
    }
    if moments == eig.eigenvalues {
        return sym;
    }
    eig.eigenvectors * Matrix3::from_diagonal(&moments) * eig.eigenvectors.transpose()
}

pub(crate) fn triple(v: &Vector3<f64>) -> String {
    // Rounding noise of the zero entries (1e-16, -0) is written as 0.
    let clean = |x: f64| if x.abs() < 1e-12 { 0.0 } else { x };
    format!("{} {} {}", clean(v.x), clean(v.y), clean(v.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indefinite_inertia_is_made_positive() {
        let bad = Matrix3::new(1e-2, 0.0, 0.0, 0.0, -8e-4, 0.0, 0.0, 0.0, 1e-2);
        let fixed = positive_inertia(&bad);
        let eig = SymmetricEigen::new(fixed).eigenvalues;
        assert!(eig.iter().all(|&l| l >= MIN_INERTIA - 1e-15));
        assert!((fixed[(0, 0)] - 1e-2).abs() < 1e-12 && (fixed[(2, 2)] - 1e-2).abs() < 1e-12);
        let good = Matrix3::from_diagonal(&Vector3::new(0.1, 0.2, 0.3));
        assert_eq!(positive_inertia(&good), good);
    }

    #[test]
    fn each_foot_has_its_collision_box() {
        let urdf = export(&Model::bip2000(), crate::NOMINAL_DIMS);
        assert_eq!(urdf.matches("<collision>").count(), 2);
        let sizes: Vec<Vec<f64>> = urdf
            .split(r#"<box size=""#)
            .skip(1)
            .map(|s| {
                s.split('"')
                    .next()
                    .unwrap()
                    .split(' ')
                    .map(|v| v.parse().unwrap())
                    .collect()
            })
            .collect();
        assert_eq!(sizes.len(), 2);
        for s in sizes {
            assert!((s[0] - 0.02).abs() < 1e-12 && (s[1] - 0.18).abs() < 1e-12);
            assert!((s[2] - 0.29).abs() < 1e-12, "{s:?}");
        }
    }

    #[test]
    fn every_body_gets_a_realizable_inertia() {
        let model = Model::bip2000();
        let mut changed = 0;
        for j in 0..model.n_frames() {
            let b = model.frame(j).body();
            if b.mass > 0.0 {
                let fixed = positive_inertia(&b.inertia_com());
                let eig = SymmetricEigen::new(fixed).eigenvalues;
                assert!(
                    eig.iter().all(|&l| l >= MIN_INERTIA - 1e-12),
                    "frame {j}: {eig:?}"
                );
                let sum = eig.sum();
                assert!(
                    eig.iter().all(|&l| l <= sum - l + 1e-12),
                    "frame {j}: {eig:?} breaks the triangle inequality"
                );
                changed += usize::from((fixed - b.inertia_com()).norm() > 1e-12);
            }
        }
        // Hip brackets 7, 14 (a triangle inequality short by 6e-4 kg·m²), hip levers 8, 15 and
        // ankle cardans 11, 18 (below MIN_INERTIA), lumbar lever 21 and trunk cardan 22 (both).
        assert_eq!(changed, 8);
    }

    #[test]
    fn an_impossible_inertia_is_made_realizable() {
        // Principal moments 1e-4, 1e-4, 1e-2 (a thin rod can reach 2e-4 at most about its axis).
        let rod = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-2));
        let fixed = positive_inertia(&rod);
        let half = 0.5 * (1e-2 - 2e-4);
        let expected = Matrix3::from_diagonal(&Vector3::new(1e-4 + half, 1e-4 + half, 1e-2));
        assert!((fixed - expected).norm() < 1e-15, "{fixed}");
    }
}
