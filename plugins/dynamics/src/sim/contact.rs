//! Ground contact per foot after a step: the force the ground applies to the foot (normal and
//! friction), its centre of pressure, whether that lies inside the simulated sole, and how deep
//! the sole is in the ground.
//!
//! Rapier keeps one manifold per foot–ground pair; each point carries the normal impulse and the
//! world friction impulse of the last step. With contact recycling off (see `build`) the points
//! are recomputed every step, so the centre of pressure is that of this step's contacts.

use nalgebra::{Point3, Vector3};
use rapier3d::prelude::{ColliderHandle, PhysicsWorld};

use super::build::{FootSpec, Handles};
use super::convert::{from_pose, from_vec, to_vec};

/// Tolerance of the centre-of-pressure-inside-the-sole test [m].
pub const COP_TOLERANCE: f64 = 1e-3;

/// Contact of one foot with the ground over the last step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FootContact {
    /// Ground reaction force on the foot, world axes [N].
    pub force: Vector3<f64>,
    /// Its component along the ground normal [N] (zero: no contact).
    pub normal: f64,
    /// Magnitude of its tangential (friction) part [N].
    pub friction: f64,
    /// Centre of pressure on the ground (world); meaningful when `normal > 0`.
    pub cop: Point3<f64>,
    /// The centre of pressure lies inside the sole rectangle (always true without contact).
    pub cop_inside: bool,
    /// Depth of the lowest sole corner below the ground [m] (zero when above).
    pub penetration: f64,
    /// Height of the highest sole corner above the ground [m] (a flat sole on the ground: ≈ 0).
    pub lift: f64,
    /// Horizontal distance travelled by the foot's material point under the centre of pressure
    /// since this contact began [m] (rolling over the sole does not count; sliding does).
    pub slip: f64,
}

impl FootContact {
    /// The foot bears weight.
    pub fn in_contact(&self) -> bool {
        self.normal > 0.0
    }
}

/// Contacts of both feet (right, left) after a step of length `dt`.
pub(crate) fn read(
    world: &PhysicsWorld,
    h: &Handles,
    feet: &[FootSpec; 2],
    previous: &[FootContact; 2],
    ground_y: f64,
    dt: f64,
) -> [FootContact; 2] {
    [0, 1].map(|side| {
        let mut c = foot(world, h.feet[side], h.ground, &feet[side], ground_y, dt);
        if c.in_contact() {
            let body = world.colliders[h.feet[side]]
                .parent()
                .expect("feet are attached to their links");
            let v = from_vec(world.bodies[body].velocity_at_point(to_vec(&c.cop.coords)));
            let before = if previous[side].in_contact() {
                previous[side].slip
            } else {
                0.0
            };
            c.slip = before + (v.x * v.x + v.z * v.z).sqrt() * dt;
        }
        c
    })
}

fn foot(
    world: &PhysicsWorld,
    foot: ColliderHandle,
    ground: ColliderHandle,
    spec: &FootSpec,
    ground_y: f64,
    dt: f64,
) -> FootContact {
    let foot_pose = from_pose(world.colliders[foot].position());
    // The body frame of the foot: the collider's pose minus its offset in the body.
    let body_pose = foot_pose * nalgebra::Translation3::from(-spec.center);
    let heights = spec
        .sole
        .map(|c| (body_pose * Point3::from(c)).y - ground_y);
    let mut out = FootContact {
        cop_inside: true,
        penetration: heights.iter().fold(0.0f64, |a, &h| a.max(-h)),
        lift: heights.iter().fold(0.0f64, |a, &h| a.max(h)),
        ..FootContact::default()
    };
    let Some(pair) = world.narrow_phase.contact_pair(foot, ground) else {
        return out;
    };
    let foot_is_first = pair.collider1 == foot;
    let mut impulse = Vector3::zeros();
    let mut moment_arm = Vector3::zeros();
    let mut normal_sum = 0.0;
    for m in pair.solver_manifolds() {
        let n = from_vec(m.data.normal);
        for pt in &m.points {
            let lambda = pt.data.impulse as f64;
            if lambda <= 0.0 {
                continue;
            }
            // The impulses act on the first collider, along the normal pointing from it.
            let on_first = -(n * lambda) + from_vec(pt.data.warmstart_tangent_world);
            let (on_foot, local) = if foot_is_first {
                (on_first, pt.local_p1)
            } else {
                (-on_first, pt.local_p2)
            };
            let p = foot_pose * Point3::from(from_vec(local));
            impulse += on_foot;
            moment_arm += p.coords * lambda;
            normal_sum += lambda;
        }
    }
    if normal_sum <= 0.0 {
        return out;
    }
    let up = Vector3::y();
    out.force = impulse / dt;
    out.normal = out.force.dot(&up);
    out.friction = (out.force - up * out.normal).norm();
    let mut cop = Point3::from(moment_arm / normal_sum);
    cop.y = ground_y;
    out.cop = cop;
    let local = body_pose.inverse() * cop;
    let (lo, hi) = (
        spec.center - spec.half_extents,
        spec.center + spec.half_extents,
    );
    out.cop_inside = (local.y >= lo.y - COP_TOLERANCE && local.y <= hi.y + COP_TOLERANCE)
        && (local.z >= lo.z - COP_TOLERANCE && local.z <= hi.z + COP_TOLERANCE);
    out
}
