//! The rapier multibody of the robot, built from the same model file as the kinematics.
//!
//! - The pelvis (the first frame with mass) is the dynamic root. Its rapier body frame sits at
//!   the pelvis's centre of mass (pelvis axes): rapier integrates a free root's origin with the
//!   root's centre-of-mass velocity, which is only right when the two coincide.
//! - Every revolute frame driven by q1..q15 is one link with a one-axis revolute joint: the
//!   joint's frames map rapier's free local X axis onto the Khalil-Kleinfinger z axis, placed at
//!   q = 0 (with the posture's body dimensions), so the rapier angle is `sign · q`.
//! - Masses, centres of mass and inertias are set explicitly (inertias made positive as in the
//!   URDF: [`bip_model::urdf::positive_inertia`]); colliders have zero density.
//! - Armature (rotor inertia × gear ratio²) on each joint, optional; rapier's default 0.1
//!   damping set to zero on every DOF, the root's included; nothing sleeps; CCD off.
//! - Feet: the boxes of [`bip_model::feet`] (spanning the sole corners, tags 1–4 and 11–14,
//!   bottom face on the sole); a fixed ground box whose top face is the ground plane. Feet
//!   collide with the ground only (collision groups), and the multibody has no self-contacts.

use bip_model::{Joint, Model, NQ, Q, actuators, urdf::positive_inertia, with_dims};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, GenericJointBuilder, Group, InteractionGroups,
    InteractionTestMode, JointAxesMask, MassProperties, MultibodyJointHandle, PhysicsWorld,
    RigidBodyBuilder, RigidBodyHandle,
};

use super::SimError;
use super::convert::{to_mat, to_pose, to_vec};
use crate::rnea::NV;
use crate::sim::reference::RefSample;

/// Number of actuated joints (q1..q15).
pub const NJ: usize = 15;

/// Half extent of the ground box along X and Z [m].
const GROUND_HALF_EXTENT: f32 = 100.0;

/// One actuated link.
#[derive(Clone, Debug)]
pub(crate) struct LinkSpec {
    /// Model frame of the link.
    pub frame: usize,
    /// 0-based q index and sign: rapier angle = sign · q.
    pub q: usize,
    pub sign: f64,
    /// Index of the parent link in [`Layout::links`], `None` for the pelvis.
    pub parent: Option<usize>,
    /// Joint frame in the parent body's rapier frame (the KK placement at q = 0, turned so that
    /// rapier's X is the joint's z).
    pub joint_in_parent: Isometry3<f64>,
    pub mass: f64,
    pub com: Vector3<f64>,
    pub inertia_com: Matrix3<f64>,
}

/// One foot: its frame, its box (in the foot frame) and its sole rectangle.
#[derive(Clone, Debug)]
pub(crate) struct FootSpec {
    /// Index in [`Layout::links`].
    pub link: usize,
    pub center: Vector3<f64>,
    pub half_extents: Vector3<f64>,
    /// The four bottom corners of the box (the simulated sole), foot frame.
    pub sole: [Vector3<f64>; 4],
}

/// Everything constant about the simulated robot at given body dimensions.
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    /// The pelvis frame.
    pub root_frame: usize,
    pub root_mass: f64,
    pub root_com: Vector3<f64>,
    pub root_inertia_com: Matrix3<f64>,
    /// Frames of the pelvis chain that carry q16..q21, with their joints (for velocities).
    pub base_chain: Vec<(usize, Joint)>,
    pub links: Vec<LinkSpec>,
    /// Right foot, left foot.
    pub feet: [FootSpec; 2],
    /// Pelvis origin and rotation at q = 0 (the posture's dimensions).
    pub root_origin0: Vector3<f64>,
    pub root_rotation0: Matrix3<f64>,
    pub armature: [f64; NJ],
    pub dims: [f64; 4],
}

impl Layout {
    /// The robot at body dimensions `dims`; each foot's box moved `sole_heights` (right, left)
    /// down from the kinematic sole ([`super::SimConfig::sole_heights`]).
    pub(crate) fn new(
        model: &Model,
        dims: [f64; 4],
        armature: bool,
        sole_heights: [f64; 2],
    ) -> Result<Self, SimError> {
        let q0: Q = with_dims(&[0.0; NQ], dims);
        let mut data = model.new_data();
        model.forward_kinematics(&mut data, &q0);
        let root_frame = (1..model.n_frames())
            .find(|&j| model.frame(j).body().mass > 0.0)
            .ok_or(SimError::Model("no body with mass"))?;
        let root_body = model.frame(root_frame).body();
        let root_com = root_body.com;
        // The rapier frame of a body: the KK frame, shifted to the COM for the root.
        let rapier_frame = |j: usize| -> Isometry3<f64> {
            let pose = *data.frame_pose(j);
            if j == root_frame {
                pose * Translation3::from(root_com)
            } else {
                pose
            }
        };
        // Rapier's revolute X axis onto the KK z axis: a −90° turn about y.
        let x_to_z =
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2);
        let mut links: Vec<LinkSpec> = Vec::new();
        for j in 1..model.n_frames() {
            let f = model.frame(j);
            let Joint::Revolute { q, sign } = f.joint() else {
                continue;
            };
            if q >= NJ {
                continue;
            }
            let p = f.parent();
            let parent = if p == root_frame {
                None
            } else {
                Some(
                    links
                        .iter()
                        .position(|l| l.frame == p)
                        .ok_or(SimError::Model(
                            "a joint whose antecedent is not a simulated body",
                        ))?,
                )
            };
            let b = f.body();
            links.push(LinkSpec {
                frame: j,
                q,
                sign,
                parent,
                joint_in_parent: rapier_frame(p).inverse() * data.frame_pose(j) * x_to_z,
                mass: b.mass,
                com: b.com,
                inertia_com: positive_inertia(&b.inertia_com()),
            });
        }
        let mut seen = [false; NJ];
        for l in &links {
            seen[l.q] = true;
        }
        if seen.iter().any(|s| !s) {
            return Err(SimError::Model("q1..q15 are not all revolute joints"));
        }
        let base_chain = {
            let mut chain = Vec::new();
            let mut j = root_frame;
            while j != 0 {
                chain.push((j, model.frame(j).joint()));
                j = model.frame(j).parent();
            }
            chain
        };
        let boxes = bip_model::feet::foot_boxes(model, &q0).map_err(SimError::Model)?;
        let feet = [0, 1].map(|side| {
            let b = &boxes[side];
            // Foot frames: local x points down to the sole.
            let down = Vector3::x() * sole_heights[side];
            links
                .iter()
                .position(|l| l.frame == b.frame)
                .map(|link| FootSpec {
                    link,
                    center: b.center + down,
                    half_extents: b.half_extents,
                    sole: b.sole_corners().map(|c| c + down),
                })
        });
        let [Some(right), Some(left)] = feet else {
            return Err(SimError::Model("a foot is not a simulated link"));
        };
        let arm = actuators::armature();
        Ok(Self {
            root_frame,
            root_mass: root_body.mass,
            root_com,
            root_inertia_com: positive_inertia(&root_body.inertia_com()),
            base_chain,
            links,
            feet: [right, left],
            root_origin0: data.frame_origin(root_frame),
            root_rotation0: *data.frame_rotation(root_frame),
            armature: if armature { arm } else { [0.0; NJ] },
            dims,
        })
    }
}

/// Handles into a built world.
#[derive(Clone, Debug)]
pub(crate) struct Handles {
    pub root: RigidBodyHandle,
    pub links: Vec<RigidBodyHandle>,
    pub joints: Vec<MultibodyJointHandle>,
    /// Index of each link's DOF in the multibody's generalized vectors.
    pub dofs: Vec<usize>,
    /// Right foot, left foot.
    pub feet: [ColliderHandle; 2],
    pub ground: ColliderHandle,
}

/// Rapier parameters of the simulation (see `docs/dynamics.md`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Integration {
    pub dt: f64,
    pub substeps: usize,
    pub pgs_iterations: usize,
    pub mu: f64,
}

const FEET_GROUP: Group = Group::GROUP_1;
const GROUND_GROUP: Group = Group::GROUP_2;

/// A world with the robot at the reference sample `r` (posture and velocities), the ground's top
/// face at height `ground_y`.
pub(crate) fn build_world(
    model: &Model,
    layout: &Layout,
    integ: Integration,
    r: &RefSample,
    ground_y: f64,
) -> (PhysicsWorld, Handles) {
    let mut world = PhysicsWorld::new();
    world.gravity = to_vec(&crate::rnea::GRAVITY);
    let p = &mut world.integration_parameters;
    p.dt = integ.dt as f32;
    p.num_solver_iterations = integ.substeps;
    p.num_internal_pgs_iterations = integ.pgs_iterations;
    p.max_ccd_substeps = 0; // CCD off (also the automatic CCD of fast bodies)
    p.contact_recycling = false; // fresh contact points every step: an honest COP

    let mut data = model.new_data();
    let q = with_dims(&r.q, layout.dims);
    model.forward_kinematics(&mut data, &q);

    let ground_body =
        world
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(to_vec(&Vector3::new(
                0.0,
                ground_y - 0.5,
                0.0,
            ))));
    let ground = world.colliders.insert_with_parent(
        ColliderBuilder::cuboid(GROUND_HALF_EXTENT, 0.5, GROUND_HALF_EXTENT)
            .friction(integ.mu as f32)
            .restitution(0.0)
            .collision_groups(InteractionGroups::new(
                GROUND_GROUP,
                FEET_GROUP,
                InteractionTestMode::And,
            )),
        ground_body,
        &mut world.bodies,
    );

    let dynamic = |pose: Isometry3<f64>, mass: f64, com: Vector3<f64>, inertia: &Matrix3<f64>| {
        RigidBodyBuilder::dynamic()
            .pose(to_pose(&pose))
            .additional_mass_properties(MassProperties::with_inertia_matrix(
                to_vec(&com),
                mass as f32,
                to_mat(inertia),
            ))
            .linear_damping(0.0)
            .angular_damping(0.0)
            .can_sleep(false)
            .ccd_enabled(false)
    };
    let root_pose = *data.frame_pose(layout.root_frame) * Translation3::from(layout.root_com);
    let root = world.bodies.insert(dynamic(
        root_pose,
        layout.root_mass,
        Vector3::zeros(),
        &layout.root_inertia_com,
    ));
    let x_to_z = to_pose(&Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2),
    ));
    let mut links = Vec::with_capacity(layout.links.len());
    let mut joints = Vec::with_capacity(layout.links.len());
    for l in &layout.links {
        let h = world.bodies.insert(dynamic(
            *data.frame_pose(l.frame),
            l.mass,
            l.com,
            &l.inertia_com,
        ));
        let parent = l.parent.map_or(root, |i| links[i]);
        let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(to_pose(&l.joint_in_parent))
            .local_frame2(x_to_z)
            .contacts_enabled(false);
        let jh = world
            .multibody_joints
            .insert(parent, h, joint, true)
            .expect("a tree of new bodies is a valid multibody");
        links.push(h);
        joints.push(jh);
    }
    let feet = [0, 1].map(|side| {
        let f = &layout.feet[side];
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(
                f.half_extents.x as f32,
                f.half_extents.y as f32,
                f.half_extents.z as f32,
            )
            .translation(to_vec(&f.center))
            .density(0.0)
            .friction(integ.mu as f32)
            .restitution(0.0)
            .collision_groups(InteractionGroups::new(
                FEET_GROUP,
                GROUND_GROUP,
                InteractionTestMode::And,
            )),
            links[f.link],
            &mut world.bodies,
        )
    });

    // Joint coordinates; then the root pose from its body, damping, armature and velocities
    // (the root's six DOFs come first), and the link poses.
    let ids: Vec<usize> = joints
        .iter()
        .map(|&jh| world.multibody_joints.get(jh).expect("inserted joint").1)
        .collect();
    let (v_root, w_root) = base_twist(layout, &data, &r.qd);
    let (mb, _) = world
        .multibody_joints
        .get_mut(joints[0])
        .expect("inserted joint");
    mb.set_self_contacts_enabled(false);
    for (l, &id) in layout.links.iter().zip(&ids) {
        let link = mb.link_mut(id).expect("link of an inserted joint");
        link.joint.apply_displacement(&[(l.sign * q[l.q]) as f32]);
    }
    mb.forward_kinematics(&world.bodies, true);
    mb.damping_mut().fill(0.0);
    let dofs: Vec<usize> = ids
        .iter()
        .map(|&id| mb.link(id).expect("link").assembly_id())
        .collect();
    for (l, &dof) in layout.links.iter().zip(&dofs) {
        mb.armature_mut()[dof] = layout.armature[l.q] as f32;
    }
    let mut gv = mb.generalized_velocity_mut();
    for c in 0..3 {
        gv[c] = v_root[c] as f32;
        gv[3 + c] = w_root[c] as f32;
    }
    for (l, &dof) in layout.links.iter().zip(&dofs) {
        gv[dof] = (l.sign * r.qd[l.q]) as f32;
    }
    mb.update_rigid_bodies(&mut world.bodies, true);
    (
        world,
        Handles {
            root,
            links,
            joints,
            dofs,
            feet,
            ground,
        },
    )
}

/// Linear velocity of the pelvis's centre of mass and angular velocity of the pelvis (world)
/// for the pelvis rates `qd[15..21]`, on the kinematics `data` of the same posture.
pub(crate) fn base_twist(
    layout: &Layout,
    data: &bip_model::Data,
    qd: &[f64; NV],
) -> (Vector3<f64>, Vector3<f64>) {
    let o = data.frame_origin(layout.root_frame);
    let mut v = Vector3::zeros();
    let mut w = Vector3::zeros();
    for &(j, joint) in &layout.base_chain {
        let z = data.frame_rotation(j).column(2).into_owned();
        match joint {
            Joint::Revolute { q, sign } if q < NV => {
                w += z * (sign * qd[q]);
                v += z.cross(&(o - data.frame_origin(j))) * (sign * qd[q]);
            }
            Joint::Prismatic { q, sign } if q < NV => v += z * (sign * qd[q]),
            _ => {}
        }
    }
    let c = data.frame_rotation(layout.root_frame) * layout.root_com;
    (v + w.cross(&c), w)
}
