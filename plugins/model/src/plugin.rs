//! Bevy plugin of bip_model: a robot is one entity per model frame in a `ChildOf` tree (frame 0,
//! the world, is the root entity), posed from its `q` every frame by forward kinematics. Display
//! shapes (cylinders between joints, boxes around groups of tags, spheres at joints) are children
//! of the solids, placed from the current posture and body dimensions; the renderer attaches
//! meshes to them (this plugin needs no renderer, so it runs under `MinimalPlugins`).
//!
//! The marker stream's message ([`FrameArrived`]) and the set of systems that write it
//! ([`CaptureSystems`]) are declared here too, below capture (which writes them) and posture
//! (which reads them), so neither plugin depends on the other.

use crate::{Data, MarkerFrame, Model, Q, standing};
use bevy::prelude::*;
use nalgebra::{Isometry3, Point3};
use std::sync::Arc;

/// A frame that reached the app this update, in arrival order (written by the capture plugin,
/// which registers it).
#[derive(Message, Clone, Debug)]
pub struct FrameArrived(pub MarkerFrame);

/// Systems that move frames into the ECS as [`FrameArrived`] (in `PreUpdate`).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CaptureSystems;

/// Systems that pose robots (in `PostUpdate`, before transform propagation).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ModelSystems;

/// Poses every [`Robot`] from its `q`.
#[derive(Default)]
pub struct ModelPlugin;

impl Plugin for ModelPlugin {
    fn build(&self, app: &mut App) {
        app.configure_sets(PostUpdate, ModelSystems.before(TransformSystems::Propagate))
            .add_systems(PostUpdate, pose_robots.in_set(ModelSystems));
    }
}

/// The root of a robot: its model, the posture to show, and the entity of every frame.
#[derive(Component)]
pub struct Robot {
    pub model: Arc<Model>,
    /// The posture shown (set it; the robot follows in the same frame).
    pub q: Q,
    /// Bit i set: coordinate i is unobserved (shapes it moves are highlighted by the app).
    pub unobserved: u32,
    data: Data,
    frames: Vec<Entity>,
    shapes: Vec<(Entity, ShapeSpec)>,
}

impl Robot {
    /// Entity of model frame `j` (0 = the robot root).
    pub fn frame_entity(&self, j: usize) -> Option<Entity> {
        self.frames.get(j).copied()
    }
    /// Frame poses at the posture last shown.
    pub fn data(&self) -> &Data {
        &self.data
    }
}

/// One frame of a robot's tree.
#[derive(Component, Debug, Clone, Copy)]
pub struct RobotFrame {
    pub frame: usize,
}

/// Which side of the body a shape belongs to (for colours).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    Left,
    Right,
    Centre,
}

/// The mesh a shape needs: unit cube, unit-height cylinder of a radius, or sphere of a radius
/// (the shape's transform scales the first two).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    Cuboid,
    Cylinder { radius: f32 },
    Sphere { radius: f32 },
}

/// A display shape of a robot, child of the solid entity it moves with.
#[derive(Component, Debug, Clone, Copy)]
pub struct RobotShape {
    pub kind: ShapeKind,
    pub side: Side,
    /// Bits of the coordinates that move this shape relative to the previous shape up the tree.
    pub driven_by: u32,
    /// The robot (its root entity) the shape belongs to.
    pub robot: Entity,
}

#[derive(Debug, Clone, Copy)]
enum ShapePoint {
    Origin(usize),
    Tag(usize),
}

#[derive(Debug, Clone)]
enum Placement {
    /// From one point to another (cylinder).
    Segment(ShapePoint, ShapePoint),
    /// Box around points, in the solid's axes, padded.
    Around(Vec<ShapePoint>, f32),
    /// At a point (sphere).
    At(ShapePoint),
}

#[derive(Debug, Clone)]
struct ShapeSpec {
    solid: usize,
    placement: Placement,
}

/// Spawns a robot standing at the origin and returns its root entity.
pub fn spawn_robot(commands: &mut Commands, model: Arc<Model>) -> Entity {
    let root = commands
        .spawn((
            Transform::IDENTITY,
            Visibility::default(),
            RobotFrame { frame: 0 },
        ))
        .id();
    let mut frames = vec![root];
    for j in 1..model.n_frames() {
        let parent = frames[model.frame_parent(j).unwrap_or(0)];
        let e = commands
            .spawn((
                Transform::IDENTITY,
                Visibility::default(),
                RobotFrame { frame: j },
                ChildOf(parent),
            ))
            .id();
        frames.push(e);
    }
    let mut shapes = Vec::new();
    for (spec, kind, side) in shape_specs(&model) {
        let driven_by = driving_bits(&model, spec.solid, &shapes);
        let e = commands
            .spawn((
                Transform::IDENTITY,
                Visibility::default(),
                RobotShape {
                    kind,
                    side,
                    driven_by,
                    robot: root,
                },
                ChildOf(frames[spec.solid]),
            ))
            .id();
        shapes.push((e, spec));
    }
    let data = model.new_data();
    commands.entity(root).insert(Robot {
        model,
        q: standing(),
        unobserved: 0,
        data,
        frames,
        shapes,
    });
    root
}

/// Coordinates driving `solid` and its ancestors up to the nearest one that already has a shape.
fn driving_bits(model: &Model, solid: usize, shapes: &[(Entity, ShapeSpec)]) -> u32 {
    let mut bits = 0u32;
    let mut j = solid;
    while j != 0 {
        if let Some(q) = model.frame(j).joint().q_index() {
            bits |= 1 << q;
        }
        j = model.frame_parent(j).unwrap_or(0);
        if shapes.iter().any(|(_, s)| s.solid == j) {
            break;
        }
    }
    bits
}

/// The display shapes of a biped built from the BIP2000 names; shapes whose frames or tags the
/// model lacks are left out.
fn shape_specs(model: &Model) -> Vec<(ShapeSpec, ShapeKind, Side)> {
    let frame = |n: &str| model.frame_index(n);
    let tag = |n: &str| model.tag_index(n).map(ShapePoint::Tag);
    let tags = |names: &[&str]| names.iter().map(|n| tag(n)).collect::<Option<Vec<_>>>();
    let mut out = Vec::new();
    let mut push = |solid: Option<usize>, placement: Option<Placement>, kind, side| {
        if let (Some(solid), Some(placement)) = (solid, placement) {
            out.push((ShapeSpec { solid, placement }, kind, side));
        }
    };
    let cyl = |radius| ShapeKind::Cylinder { radius };
    let ball = |radius| ShapeKind::Sphere { radius };
    push(
        frame("pelvis"),
        tags(&["T07", "T08", "T15"]).map(|t| Placement::Around(t, 0.05)),
        ShapeKind::Cuboid,
        Side::Centre,
    );
    let trunk_tags = ["T16", "T17", "T18", "T19", "T22", "T23", "T24", "T25"];
    push(
        frame("trunk"),
        tags(&trunk_tags).map(|t| Placement::Around(t, 0.02)),
        ShapeKind::Cuboid,
        Side::Centre,
    );
    for (p, side, foot_tags) in [
        ("r", Side::Right, ["T01", "T02", "T03", "T04", "T20", "T05"]),
        ("l", Side::Left, ["T11", "T12", "T13", "T14", "T21", "T10"]),
    ] {
        let thigh = frame(&format!("{p}_thigh"));
        let shank = frame(&format!("{p}_shank"));
        let ankle = frame(&format!("{p}_ankle_cardan"));
        let foot = frame(&format!("{p}_foot"));
        let origin = |f: Option<usize>| f.map(ShapePoint::Origin);
        let segment =
            |a: Option<usize>, b: Option<usize>| Some(Placement::Segment(origin(a)?, origin(b)?));
        push(thigh, segment(thigh, shank), cyl(0.05), side);
        push(shank, segment(shank, ankle), cyl(0.04), side);
        push(
            foot,
            tags(&foot_tags).map(|t| Placement::Around(t, 0.01)),
            ShapeKind::Cuboid,
            side,
        );
        push(thigh, origin(thigh).map(Placement::At), ball(0.065), side);
        push(shank, origin(shank).map(Placement::At), ball(0.055), side);
        push(ankle, origin(ankle).map(Placement::At), ball(0.045), side);
    }
    out
}

/// Bevy transform of a model pose.
pub fn to_transform(iso: &Isometry3<f64>) -> Transform {
    let t = iso.translation.vector;
    let r = iso.rotation;
    Transform {
        translation: Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        rotation: Quat::from_xyzw(r.i as f32, r.j as f32, r.k as f32, r.w as f32).normalize(),
        scale: Vec3::ONE,
    }
}

/// A model point as a Bevy vector.
pub fn to_vec3(p: &Point3<f64>) -> Vec3 {
    Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

fn pose_robots(mut robots: Query<&mut Robot>, mut transforms: Query<&mut Transform>) {
    for mut robot in &mut robots {
        let robot = &mut *robot;
        let q = robot.q;
        robot.model.forward_kinematics(&mut robot.data, &q);
        for j in 1..robot.frames.len() {
            let parent = robot.model.frame_parent(j).unwrap_or(0);
            let local = robot.data.frame_pose(parent).inverse() * robot.data.frame_pose(j);
            if let Ok(mut t) = transforms.get_mut(robot.frames[j]) {
                *t = to_transform(&local);
            }
        }
        for (e, spec) in &robot.shapes {
            if let Ok(mut t) = transforms.get_mut(*e) {
                *t = place_shape(&robot.model, &robot.data, &q, spec);
            }
        }
    }
}

fn place_shape(model: &Model, data: &Data, q: &Q, spec: &ShapeSpec) -> Transform {
    let to_local = data.frame_pose(spec.solid).inverse();
    let local = |p: &ShapePoint| {
        let world = match *p {
            ShapePoint::Origin(j) => Point3::from(data.frame_origin(j)),
            ShapePoint::Tag(t) => model.point_position(data, q, &model.tag_point(t)),
        };
        to_vec3(&(to_local * world))
    };
    match &spec.placement {
        Placement::At(p) => Transform::from_translation(local(p)),
        Placement::Segment(a, b) => {
            let (a, b) = (local(a), local(b));
            let d = b - a;
            let len = d.length().max(1e-4);
            Transform {
                translation: (a + b) / 2.0,
                rotation: Quat::from_rotation_arc(Vec3::Y, d / len),
                scale: Vec3::new(1.0, len, 1.0),
            }
        }
        Placement::Around(points, pad) => {
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for p in points {
                let v = local(p);
                lo = lo.min(v);
                hi = hi.max(v);
            }
            Transform {
                translation: (lo + hi) / 2.0,
                rotation: Quat::IDENTITY,
                scale: hi - lo + Vec3::splat(2.0 * pad),
            }
        }
    }
}
