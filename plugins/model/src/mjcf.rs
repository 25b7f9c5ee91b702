//! MJCF export (MuJoCo's model format) of a model at fixed body dimensions, for comparing with
//! the robotics field's reference simulator.
//!
//! The world stays Y-up as in the model: gravity is written along −Y (`<option gravity="0 -9.81
//! 0">`) and the ground plane is turned so its normal is +Y, at height 0 (the soles at q = 0).
//! The pelvis (the first frame with mass) is a body with a free joint, placed at its q = 0 pose,
//! so MuJoCo's default pose `qpos0` is the model's q = 0 standing on the ground; its frame is the
//! Khalil-Kleinfinger frame (free-joint position = pelvis origin). Every other frame that carries
//! something is a body placed at its q = 0 placement in its antecedent; a revolute (prismatic)
//! frame gets a hinge (slide) on its z axis with the model's sign, so a joint value is the
//! model's q, named as in the URDF (`q4_r_hip_sagittal`). Joint stops are not written (the
//! simulation has none). Masses, centres of mass and inertias are those of the URDF (inertias
//! about the centre of mass, made realizable by [`crate::urdf::positive_inertia`]); each actuated
//! joint gets its armature ([`crate::actuators::armature`]) and no damping. The feet are the boxes
//! of [`crate::feet`]; they collide with the ground only (contype/conaffinity), with friction
//! `mu`. Tags are sites named `T01` … .

use std::fmt::Write;

use nalgebra::{UnitQuaternion, Vector3};

use crate::model::{Joint, Model};
use crate::urdf::{carries_nothing, placement, positive_inertia, triple};
use crate::{NQ, Q, actuators, feet, with_dims};

/// Time step written in `<option>` [s] (the simulation's default).
pub const TIMESTEP: f64 = 1e-3;

/// The MJCF text of `model` with body dimensions `dims`, feet friction `mu`, and the rotors'
/// armature when `armature` is true. `Err` when the model's feet cannot be built.
pub fn export(
    model: &Model,
    dims: [f64; 4],
    mu: f64,
    armature: bool,
) -> Result<String, &'static str> {
    let q0: Q = with_dims(&[0.0; NQ], dims);
    let boxes = feet::foot_boxes(model, &q0)?;
    let root = (1..model.n_frames())
        .find(|&j| model.frame(j).body().mass > 0.0)
        .ok_or("the model has no body with mass")?;
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, &q0);
    let pose = data.frame_pose(root);
    let arm = if armature {
        actuators::armature()
    } else {
        [0.0; 15]
    };
    let mut w = Writer {
        model,
        q0,
        boxes,
        arm,
        mu,
        out: String::new(),
    };
    let o = &mut w.out;
    let _ = writeln!(
        o,
        "<!-- {} exported by bip_model; body dimensions (q22..q25) = {dims:?} m. Y up: gravity along -Y. Joint values are the model's q (rad). -->",
        model.name()
    );
    let _ = writeln!(o, r#"<mujoco model="{}">"#, model.name());
    let _ = writeln!(o, r#"  <compiler angle="radian" autolimits="true"/>"#);
    let _ = writeln!(
        o,
        r#"  <option timestep="{TIMESTEP}" gravity="0 -9.81 0" integrator="implicitfast"/>"#
    );
    let _ = writeln!(o, "  <worldbody>");
    // Plane normal (its local z) turned onto +Y: −90° about X.
    let _ = writeln!(
        o,
        r#"    <geom name="ground" type="plane" size="50 50 0.1" quat="{}" contype="2" conaffinity="1" friction="{mu} 0.005 0.0001"/>"#,
        quat(&UnitQuaternion::from_axis_angle(
            &Vector3::x_axis(),
            -std::f64::consts::FRAC_PI_2
        ))
    );
    w.body(root, &pose.translation.vector, &pose.rotation, 2);
    let _ = writeln!(w.out, "  </worldbody>");
    let _ = writeln!(w.out, "</mujoco>");
    Ok(w.out)
}

struct Writer<'a> {
    model: &'a Model,
    q0: Q,
    boxes: [feet::FootBox; 2],
    arm: [f64; 15],
    mu: f64,
    out: String,
}

impl Writer<'_> {
    fn body(&mut self, j: usize, pos: &Vector3<f64>, rot: &UnitQuaternion<f64>, depth: usize) {
        let model = self.model;
        let f = model.frame(j);
        let pad = "  ".repeat(depth);
        let _ = writeln!(
            self.out,
            r#"{pad}<body name="{}" pos="{}" quat="{}">"#,
            f.name(),
            triple(pos),
            quat(rot)
        );
        let is_root = depth == 2;
        match f.joint() {
            _ if is_root => {
                let _ = writeln!(self.out, r#"{pad}  <freejoint name="{}_free"/>"#, f.name());
            }
            Joint::Fixed => {}
            Joint::Revolute { q, sign } | Joint::Prismatic { q, sign } => {
                let kind = if matches!(f.joint(), Joint::Revolute { .. }) {
                    "hinge"
                } else {
                    "slide"
                };
                let armature = self.arm.get(q).copied().unwrap_or(0.0);
                let _ = writeln!(
                    self.out,
                    r#"{pad}  <joint name="{}" type="{kind}" axis="0 0 {sign}" armature="{armature}" damping="0"/>"#,
                    model.q_name(q)
                );
            }
        }
        let b = f.body();
        if b.mass > 0.0 {
            let i = positive_inertia(&b.inertia_com());
            let _ = writeln!(
                self.out,
                r#"{pad}  <inertial pos="{}" mass="{}" fullinertia="{} {} {} {} {} {}"/>"#,
                triple(&b.com),
                b.mass,
                i[(0, 0)],
                i[(1, 1)],
                i[(2, 2)],
                i[(0, 1)],
                i[(0, 2)],
                i[(1, 2)]
            );
        }
        for (side, fb) in self
            .boxes
            .iter()
            .enumerate()
            .filter(|(_, fb)| fb.frame == j)
        {
            let _ = writeln!(
                self.out,
                r#"{pad}  <geom name="{}_sole" type="box" pos="{}" size="{}" contype="1" conaffinity="2" friction="{} 0.005 0.0001" density="0"/>"#,
                ["right", "left"][side],
                triple(&fb.center),
                triple(&fb.half_extents),
                self.mu
            );
        }
        for t in (0..model.n_tags()).filter(|&t| model.tag_point(t).frame == j) {
            let _ = writeln!(
                self.out,
                r#"{pad}  <site name="{}" pos="{}"/>"#,
                model.tag_name(t),
                triple(&model.tag_point(t).local_at(&self.q0))
            );
        }
        for k in (1..model.n_frames()).filter(|&k| model.frame_parent(k) == Some(j)) {
            if !carries_nothing(model, k) {
                let (xyz, r) = placement(model, k, &self.q0);
                self.body(k, &xyz, &r, depth + 1);
            }
        }
        let _ = writeln!(self.out, "{pad}</body>");
    }
}

/// MuJoCo's quaternion order: w x y z.
fn quat(r: &UnitQuaternion<f64>) -> String {
    let q = r.quaternion();
    let clean = |x: f64| if x.abs() < 1e-12 { 0.0 } else { x };
    format!(
        "{} {} {} {}",
        clean(q.w),
        clean(q.i),
        clean(q.j),
        clean(q.k)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NOMINAL_DIMS;

    #[test]
    fn every_actuated_joint_and_both_soles_are_written() {
        let model = Model::bip2000();
        let xml = export(&model, NOMINAL_DIMS, 0.8, true).unwrap();
        for i in 0..15 {
            let name = format!(r#"<joint name="{}" type="hinge""#, model.q_name(i));
            assert_eq!(xml.matches(&name).count(), 1, "{name}");
        }
        assert_eq!(xml.matches("<freejoint").count(), 1);
        assert_eq!(xml.matches("_sole\" type=\"box\"").count(), 2);
        assert_eq!(
            xml.matches("<body ").count(),
            xml.matches("</body>").count()
        );
        assert_eq!(xml.matches("<site ").count(), 25);
    }
}
