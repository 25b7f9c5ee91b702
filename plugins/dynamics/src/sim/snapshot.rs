//! Snapshots: the complete state of a simulation (rapier's sets, which are `Clone`, and the
//! controller's own state), taken every N steps into a cache so that any time can be restored.
//! Restoring a snapshot and stepping gives exactly the state of a straight run (a test checks it
//! bit for bit): the solver's warm-start impulses live in the narrow phase, which is part of it.

use rapier3d::prelude::{
    BroadPhaseBvh, ColliderSet, ImpulseJointSet, IslandManager, MultibodyJointSet, NarrowPhase,
    PhysicsWorld, RigidBodySet,
};

use super::SimState;

/// The rapier sets that change while stepping.
#[derive(Clone)]
pub(crate) struct PhysicsState {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    multibody_joints: MultibodyJointSet,
    impulse_joints: ImpulseJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
}

impl PhysicsState {
    pub(crate) fn capture(w: &PhysicsWorld) -> Self {
        Self {
            bodies: w.bodies.clone(),
            colliders: w.colliders.clone(),
            multibody_joints: w.multibody_joints.clone(),
            impulse_joints: w.impulse_joints.clone(),
            islands: w.islands.clone(),
            broad_phase: w.broad_phase.clone(),
            narrow_phase: w.narrow_phase.clone(),
        }
    }

    pub(crate) fn restore(&self, w: &mut PhysicsWorld) {
        w.bodies.clone_from(&self.bodies);
        w.colliders.clone_from(&self.colliders);
        w.multibody_joints.clone_from(&self.multibody_joints);
        w.impulse_joints.clone_from(&self.impulse_joints);
        w.islands.clone_from(&self.islands);
        w.broad_phase.clone_from(&self.broad_phase);
        w.narrow_phase.clone_from(&self.narrow_phase);
    }
}

/// A restorable simulation state at one time.
#[derive(Clone)]
pub struct Snapshot {
    pub(crate) physics: PhysicsState,
    pub(crate) state: SimState,
    pub(crate) origin_time: f64,
    pub(crate) steps_since_origin: u64,
    pub(crate) total_steps: u64,
    pub(crate) events: usize,
}

impl Snapshot {
    /// Simulated time of the snapshot [s].
    pub fn time(&self) -> f64 {
        self.state.time
    }

    /// The simulated state at that time.
    pub fn state(&self) -> &SimState {
        &self.state
    }
}
