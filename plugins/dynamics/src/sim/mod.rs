//! # Forward simulation: a rapier3d multibody of BIP2000 tracking a posture series
//!
//! [`Simulation`] owns one rapier world with the robot as a single multibody (see [`build`] for
//! how the model becomes links, joints, masses and feet), a [`Reference`] to track, and a cache
//! of [`Snapshot`]s. Each [`Simulation::step`] (1 ms by default):
//! 1. feedforward torques from our inverse dynamics of the reference with the contact forces
//!    that best explain it ([`crate::contact`]); PD on the joint error ([`controller`]);
//! 2. with [`Assist::Residual`], a bounded wrench on the pelvis: the reference's residual (from
//!    the same inverse dynamics) plus a PD toward the reference pelvis pose — the "residual" help
//!    the motion needed, as OpenSim's RRA reports it;
//! 3. one rapier step (one substep, [`SimConfig::pgs_iterations`] PGS iterations, CCD off,
//!    contact points recomputed every step);
//! 4. the new [`SimState`]: q1..q25 in the model's coordinates, the torques applied, the contact
//!    of each foot and the assist; a non-finite state or a fall (pelvis below half its standing
//!    height, or a joint error over 45°) is recorded as a [`SimEvent`] and the robot restarted
//!    from the reference.
//!
//! The same input gives the same bits (no threads, no clock, no randomness): a test runs twice
//! and compares. Every [`SimConfig::snapshot_every`] steps a snapshot goes into the cache;
//! [`Simulation::seek`] restores the last one before a time and steps to it, which gives exactly
//! the straight run's state (test).
//!
//! ```no_run
//! use bip_dynamics::sim::{Reference, SimConfig, Simulation};
//! use bip_model::{Model, standing};
//!
//! let reference = Reference::new(vec![0.0, 10.0], vec![standing(); 2]).unwrap();
//! let mut sim = Simulation::new(Model::bip2000(), reference, SimConfig::default()).unwrap();
//! sim.step_to(1.0);
//! println!("pelvis height {:.3} m", sim.state().q[16] + 0.903);
//! sim.seek(0.25); // back in time, from the snapshot cache
//! ```

pub mod build;
pub mod contact;
pub mod controller;
mod convert;
#[cfg(test)]
mod mass_matrix_test;
pub mod metrics;
pub mod reference;
mod snapshot;

use std::sync::Arc;

use bip_model::{Data, Joint, Model, Q, with_dims};
use nalgebra::{Matrix3, Rotation3, Vector3};
use rapier3d::prelude::PhysicsWorld;

pub use build::NJ;
pub use contact::FootContact;
pub use controller::{AssistGains, Gains};
pub use metrics::{RunMetrics, RunSummary};
pub use reference::{RefSample, Reference, ReferenceError};
pub use snapshot::Snapshot;

use crate::contact::{ContactConfig, ContactSolver, FrameDynamics};
use crate::rnea::NV;
use build::{Handles, Integration, Layout};
use controller::BaseState;
use convert::{from_pose, from_vec, to_vec};
use snapshot::PhysicsState;

/// Largest joint error before the robot counts as fallen [rad] (45°).
pub const FALL_JOINT_ERROR: f64 = std::f64::consts::FRAC_PI_4;

/// Largest |[`SimConfig::sole_heights`]| accepted [m]: a lab's left/right difference is 1–2 cm,
/// more is a kinematics gone wrong.
pub const MAX_SOLE_HEIGHT: f64 = 0.05;

/// Help at the pelvis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Assist {
    /// The reference's residual plus a PD toward the reference pelvis pose, bounded (reported
    /// every step).
    Residual,
    /// None: BIP on its own.
    None,
}

/// How to simulate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// Time step [s].
    pub dt: f64,
    pub assist: Assist,
    /// Friction coefficient of the feet on the ground.
    pub mu: f64,
    /// Rotor inertias reflected through the gear ratios ([`bip_model::actuators`]); off for a
    /// human-like body.
    pub armature: bool,
    pub gains: Gains,
    pub assist_gains: AssistGains,
    /// Largest joint torque [N·m] (then the PD is explicit and clamped); `None`: unlimited.
    pub torque_limit: Option<f64>,
    /// Rapier substeps (`num_solver_iterations`): each recomputes the multibody mass matrix.
    pub substeps: usize,
    /// PGS iterations per substep (`num_internal_pgs_iterations`): cheap.
    pub pgs_iterations: usize,
    /// A snapshot every this many steps (0: none).
    pub snapshot_every: usize,
    /// After a fall, restart from the reference (otherwise keep simulating the fallen robot).
    pub restart_on_fall: bool,
    /// Height of the ground plane [m] (world Y), the trial's ([`crate::ground::Ground::estimate`]);
    /// `None`: the lowest sole corner of the first posture.
    pub ground_y: Option<f64>,
    /// Height of the right and left kinematic soles above the ground in stance [m]
    /// ([`crate::ground::Ground::stance_m`]): each simulated foot's box reaches this much below
    /// its kinematic sole, so a foot the kinematics holds above (or in) the ground stands on it.
    pub sole_heights: [f64; 2],
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            assist: Assist::Residual,
            mu: 0.8,
            armature: true,
            gains: Gains::default(),
            assist_gains: AssistGains::default(),
            torque_limit: None,
            substeps: 1,
            pgs_iterations: 4,
            snapshot_every: 100,
            restart_on_fall: true,
            ground_y: None,
            sole_heights: [0.0; 2],
        }
    }
}

impl SimConfig {
    /// These settings on a trial's ground (its height and its feet's stance heights, from
    /// [`crate::ground::Ground::estimate`]); `None`: under the first posture, soles as in the
    /// kinematics.
    pub fn standing_on(self, ground: Option<&crate::ground::Ground>) -> Self {
        Self {
            ground_y: ground.map(|g| g.height_m),
            sole_heights: ground.map_or([0.0; 2], |g| g.stance_m),
            ..self
        }
    }
}

/// A simulation cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("model not simulable: {0}")]
    Model(&'static str),
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    #[error("invalid setting: {0}")]
    Config(&'static str),
}

/// A wrench at the pelvis origin, world axes.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Wrench {
    /// Force [N].
    pub force: Vector3<f64>,
    /// Moment about the pelvis origin [N·m].
    pub moment: Vector3<f64>,
}

/// What happened at a time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventKind {
    /// The pelvis dropped below half its standing height or a joint error exceeded 45°.
    Fell,
    /// A step produced a non-finite state.
    NonFinite,
}

/// An event and its simulated time [s].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimEvent {
    pub time: f64,
    pub kind: EventKind,
}

/// The simulated robot after a step.
#[derive(Clone, Debug, PartialEq)]
pub struct SimState {
    /// Simulated time [s].
    pub time: f64,
    /// Simulated q1..q21 in the model's coordinates, then the body dimensions.
    pub q: Q,
    /// Their rates.
    pub qd: [f64; NV],
    /// Generalized forces applied: q1..q15 the joint torques of the controller [N·m], q16..q21
    /// the assist conjugate to the pelvis coordinates (N, then N·m about roll, yaw, pitch axes).
    pub tau: [f64; NV],
    /// Ground contact of the right and left feet over the step.
    pub feet: [FootContact; 2],
    /// The assist wrench (zero without assist).
    pub assist: Wrench,
    /// Largest |q − q_ref| over q1..q15 [rad], and the pelvis origin's distance to the
    /// reference's [m].
    pub joint_error_max: f64,
    pub pelvis_error: f64,
    /// This step ended in an event (the state shown is then the restarted one).
    pub event: Option<EventKind>,
}

impl SimState {
    /// The robot placed at `q` with rates `qd` at `time`: no torque, contact or error yet.
    fn placed(time: f64, q: Q, qd: [f64; NV]) -> Self {
        Self {
            time,
            q,
            qd,
            tau: [0.0; NV],
            feet: [FootContact::default(); 2],
            assist: Wrench::default(),
            joint_error_max: 0.0,
            pelvis_error: 0.0,
            event: None,
        }
    }
}

/// A rapier multibody of the robot tracking a [`Reference`].
pub struct Simulation {
    model: Arc<Model>,
    config: SimConfig,
    layout: Layout,
    integration: Integration,
    reference: Reference,
    /// Height of the ground plane ([`SimConfig::ground_y`], or the lowest sole corner of the first posture).
    ground_y: f64,
    world: PhysicsWorld,
    handles: Handles,
    /// Link id of each link in the multibody.
    link_ids: Vec<usize>,
    /// Inverse dynamics with contact of the reference (the feedforward).
    contacts: ContactSolver,
    frame_dynamics: FrameDynamics,
    /// Kinematics of the simulated posture (after each step) and of the target.
    data_sim: Data,
    data_target: Data,
    /// Explicit part of each link's torque in rapier's coordinate (sign · τ).
    explicit: [f64; NJ],
    state: SimState,
    origin_time: f64,
    steps_since_origin: u64,
    total_steps: u64,
    events: Vec<SimEvent>,
    cache: Vec<Snapshot>,
}

impl Simulation {
    /// A simulation of `model` tracking `reference`, spawned from its first posture with the
    /// soles on the ground (which is placed under the lowest sole corner).
    pub fn new(
        model: Arc<Model>,
        reference: Reference,
        config: SimConfig,
    ) -> Result<Self, SimError> {
        if !(config.dt > 0.0 && config.dt.is_finite()) {
            return Err(SimError::Config("the time step must be positive"));
        }
        if !(config.mu >= 0.0 && config.mu.is_finite()) {
            return Err(SimError::Config("the friction coefficient must be ≥ 0"));
        }
        if config.ground_y.is_some_and(|y| !y.is_finite()) {
            return Err(SimError::Config("the ground height must be finite"));
        }
        if config
            .sole_heights
            .iter()
            .any(|h| h.abs() > MAX_SOLE_HEIGHT)
        {
            return Err(SimError::Config("a sole height is not within ±5 cm"));
        }
        if config.substeps == 0 || config.pgs_iterations == 0 {
            return Err(SimError::Config("substeps and iterations must be ≥ 1"));
        }
        let layout = Layout::new(
            &model,
            reference.dims(),
            config.armature,
            config.sole_heights,
        )?;
        let integration = Integration {
            dt: config.dt,
            substeps: config.substeps,
            pgs_iterations: config.pgs_iterations,
            mu: config.mu,
        };
        let first = reference.sample(reference.span().0);
        let mut data_sim = model.new_data();
        model.forward_kinematics(&mut data_sim, &first.q);
        let lowest_corner = || {
            layout
                .feet
                .iter()
                .flat_map(|f| {
                    let pose = data_sim.frame_pose(layout.links[f.link].frame);
                    f.sole
                        .iter()
                        .map(move |c| (pose * nalgebra::Point3::from(*c)).y)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let ground_y = config.ground_y.unwrap_or_else(lowest_corner);
        let contacts = ContactSolver::new(
            &model,
            ContactConfig {
                mu: config.mu,
                ground_y,
                ..ContactConfig::default()
            },
        )
        .map_err(|_| SimError::Model("no sole corner tags"))?;
        let (world, handles) = build::build_world(&model, &layout, integration, &first, ground_y);
        let mut sim = Self {
            contacts,
            frame_dynamics: FrameDynamics::default(),
            data_target: model.new_data(),
            data_sim,
            link_ids: Vec::new(),
            model,
            config,
            layout,
            integration,
            reference,
            ground_y,
            world,
            handles,
            explicit: [0.0; NJ],
            state: SimState::placed(0.0, first.q, first.qd),
            origin_time: 0.0,
            steps_since_origin: 0,
            total_steps: 0,
            events: Vec::new(),
            cache: Vec::new(),
        };
        sim.link_ids = sim.find_link_ids();
        sim.restart_internal(sim.reference.span().0);
        Ok(sim)
    }

    fn find_link_ids(&self) -> Vec<usize> {
        self.handles
            .joints
            .iter()
            .map(|&jh| {
                self.world
                    .multibody_joints
                    .get(jh)
                    .expect("inserted joint")
                    .1
            })
            .collect()
    }

    /// The model simulated.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The reference tracked.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// Cuts the reference at its posture at `t` (see [`Reference::start_segment_at`]): a step
    /// that would pass it places the robot on the reference there instead.
    pub fn start_reference_segment_at(&mut self, t: f64) -> bool {
        self.reference.start_segment_at(t)
    }

    /// Appends a reference posture (live feeding; see [`Reference::push`]).
    pub fn push_reference(&mut self, time: f64, q: Q) -> Result<(), ReferenceError> {
        self.reference.push(time, q)
    }

    /// Appends a reference posture with its derivatives (a causally filtered live stream; see
    /// [`Reference::push_with_derivatives`]).
    pub fn push_reference_with_derivatives(
        &mut self,
        time: f64,
        q: Q,
        qd: [f64; NV],
        qdd: [f64; NV],
    ) -> Result<(), ReferenceError> {
        self.reference.push_with_derivatives(time, q, qd, qdd)
    }

    /// Forgets the reference before `t` (at most the current time; see
    /// [`Reference::forget_before`]): restarts and new settings then start from there at the
    /// earliest.
    pub fn forget_reference_before(&mut self, t: f64) {
        self.reference.forget_before(t.min(self.state.time));
    }

    /// The inverse dynamics of the reference at the start of the last step (the feedforward's
    /// torques, the contact forces that best explain the kinematics and their residual).
    pub fn reference_dynamics(&self) -> &FrameDynamics {
        &self.frame_dynamics
    }

    /// The reference, giving the simulation up (to start another with other settings).
    pub fn into_reference(self) -> Reference {
        self.reference
    }

    /// The state after the last step.
    pub fn state(&self) -> &SimState {
        &self.state
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.state.time
    }

    /// Steps taken since the simulation was created (restored snapshots rewind it).
    pub fn steps(&self) -> u64 {
        self.total_steps
    }

    /// Height of the ground plane [m].
    pub fn ground_height(&self) -> f64 {
        self.ground_y
    }

    /// Falls and non-finite steps so far, in time order.
    pub fn events(&self) -> &[SimEvent] {
        &self.events
    }

    /// The snapshots cached so far.
    pub fn snapshots(&self) -> &[Snapshot] {
        &self.cache
    }

    /// Steps until the simulated time reaches `t` (to within half a step).
    pub fn step_to(&mut self, t: f64) {
        while self.state.time + 0.5 * self.config.dt <= t {
            self.step();
        }
    }

    /// A new timeline from the reference at time `t`: the robot placed on the reference posture
    /// and velocities; the snapshot cache is cleared.
    pub fn restart_at(&mut self, t: f64) {
        self.cache.clear();
        self.events.retain(|e| e.time <= t);
        self.restart_internal(t);
    }

    /// The current state as a snapshot.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            physics: PhysicsState::capture(&self.world),
            state: self.state.clone(),
            origin_time: self.origin_time,
            steps_since_origin: self.steps_since_origin,
            total_steps: self.total_steps,
            events: self.events.len(),
        }
    }

    /// Puts the simulation back in the state of `s` (a snapshot of this simulation).
    pub fn restore(&mut self, s: &Snapshot) {
        s.physics.restore(&mut self.world);
        self.state.clone_from(&s.state);
        self.origin_time = s.origin_time;
        self.steps_since_origin = s.steps_since_origin;
        self.total_steps = s.total_steps;
        self.events.truncate(s.events);
        self.model
            .forward_kinematics(&mut self.data_sim, &self.state.q);
    }

    /// The state at time `t`: from the last cached snapshot at or before `t` (or the start),
    /// stepped forward to `t`.
    pub fn seek(&mut self, t: f64) {
        let k = self
            .cache
            .partition_point(|s| s.time() <= t + 0.5 * self.config.dt);
        if k == 0 {
            let start = self.reference.span().0;
            self.events.clear();
            self.total_steps = 0;
            self.restart_internal(start);
        } else {
            let s = self.cache[k - 1].clone();
            self.restore(&s);
        }
        self.step_to(t);
    }

    fn restart_internal(&mut self, t: f64) {
        let r = self.reference.sample(t);
        let (world, handles) = build::build_world(
            &self.model,
            &self.layout,
            self.integration,
            &r,
            self.ground_y,
        );
        self.world = world;
        self.handles = handles;
        self.origin_time = t;
        self.steps_since_origin = 0;
        let q = with_dims(&r.q, self.layout.dims);
        self.model.forward_kinematics(&mut self.data_sim, &q);
        self.state = SimState::placed(t, q, r.qd);
        self.cache_snapshot();
    }

    fn cache_snapshot(&mut self) {
        let every = self.config.snapshot_every as u64;
        if every == 0 || !self.steps_since_origin.is_multiple_of(every) {
            return;
        }
        if self
            .cache
            .last()
            .is_some_and(|s| s.time() >= self.state.time)
        {
            return;
        }
        self.cache.push(self.snapshot());
    }

    /// One time step; where the reference is cut within it, the restart at the cut instead.
    pub fn step(&mut self) -> &SimState {
        let dt = self.config.dt;
        let t0 = self.state.time;
        let t1 = self.origin_time + (self.steps_since_origin + 1) as f64 * dt;
        if let Some(cut) = self.reference.cut_within(t0, t1) {
            // The reference starts a new segment (after a gap): the robot is placed on it there
            // instead of tracking across, on every run through it.
            let total = self.total_steps;
            self.restart_internal(cut);
            self.total_steps = total;
            return &self.state;
        }
        let now = self.reference.sample(t0);
        let target = self.reference.sample(t1);

        let mut ff = [0.0; NJ];
        self.feedforward(&now, &mut ff);
        self.apply_joint_controls(&ff, &target);
        let assist_com = self.apply_assist(&target);

        self.world.step();
        self.steps_since_origin += 1;
        self.total_steps += 1;
        self.read_state(t1, &target, assist_com);

        let bad = self.state_is_not_finite();
        let fell = !bad && self.has_fallen();
        if bad || fell {
            let kind = if bad {
                EventKind::NonFinite
            } else {
                EventKind::Fell
            };
            self.events.push(SimEvent { time: t1, kind });
            if bad || self.config.restart_on_fall {
                let total = self.total_steps;
                self.restart_internal(t1);
                self.total_steps = total;
            }
            self.state.event = Some(kind);
        } else {
            self.cache_snapshot();
        }
        &self.state
    }

    /// Joint torques of the reference from our inverse dynamics with the contact forces that
    /// best explain it ([`crate::contact::ContactSolver`], on the simulation's ground plane),
    /// plus what the rotors' armature takes to follow the reference's accelerations (else the PD
    /// has to supply that torque, by an error).
    fn feedforward(&mut self, now: &RefSample, ff: &mut [f64; NJ]) {
        self.contacts.solve(
            &self.model,
            &now.q,
            &now.qd,
            &now.qdd,
            &mut self.frame_dynamics,
        );
        for (i, f) in ff.iter_mut().enumerate() {
            *f = self.frame_dynamics.tau[i] + self.layout.armature[i] * now.qdd[i];
        }
    }

    fn apply_joint_controls(&mut self, ff: &[f64; NJ], target: &RefSample) {
        let gains = self.config.gains;
        let limit = self.config.torque_limit;
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.handles.joints[0])
            .expect("inserted joint");
        for (k, l) in self.layout.links.iter().enumerate() {
            let dof = self.handles.dofs[k];
            let (kp, kd) = (gains.kp[l.q], gains.kd[l.q]);
            let a_ref = (l.sign * target.q[l.q]) as f32;
            let v_ref = l.sign * target.qd[l.q];
            self.explicit[k] = match limit {
                None => {
                    let link = mb.link_mut(self.link_ids[k]).expect("link");
                    link.joint.set_spring(3, kp as f32, a_ref);
                    mb.damping_mut()[dof] = kd as f32;
                    l.sign * ff[l.q] + kd * v_ref
                }
                Some(max) => {
                    let a = mb.link(self.link_ids[k]).expect("link").joint.coords()[3] as f64;
                    let v = mb.generalized_velocity()[dof] as f64;
                    let tau_r = l.sign * ff[l.q] + kp * (a_ref as f64 - a) + kd * (v_ref - v);
                    tau_r.clamp(-max, max)
                }
            };
        }
        // Each joint torque as an action-reaction pair on the link and its parent.
        let bodies = &mut self.world.bodies;
        bodies[self.handles.root].reset_forces(false);
        bodies[self.handles.root].reset_torques(false);
        for &h in &self.handles.links {
            bodies[h].reset_forces(false);
            bodies[h].reset_torques(false);
        }
        for (k, l) in self.layout.links.iter().enumerate() {
            let child = self.handles.links[k];
            let parent = l
                .parent
                .map_or(self.handles.root, |i| self.handles.links[i]);
            let axis = from_pose(bodies[child].position()).rotation * Vector3::z();
            let t = to_vec(&(axis * self.explicit[k]));
            bodies[child].add_torque(t, false);
            bodies[parent].add_torque(-t, false);
        }
    }

    /// The target pose and twist of the pelvis's centre of mass.
    fn target_base(&mut self, target: &RefSample) -> BaseState {
        self.model
            .forward_kinematics(&mut self.data_target, &target.q);
        let pose = self.data_target.frame_pose(self.layout.root_frame);
        let (velocity, angular) = build::base_twist(&self.layout, &self.data_target, &target.qd);
        BaseState {
            com: (pose * nalgebra::Point3::from(self.layout.root_com)).coords,
            rotation: pose.rotation,
            velocity,
            angular,
        }
    }

    fn base_now(&self) -> BaseState {
        let rb = &self.world.bodies[self.handles.root];
        let pose = from_pose(rb.position());
        BaseState {
            com: pose.translation.vector,
            rotation: pose.rotation,
            velocity: from_vec(rb.linvel()),
            angular: from_vec(rb.angvel()),
        }
    }

    /// Applies the assist; returns the wrench at the pelvis centre of mass (and that point).
    fn apply_assist(&mut self, target: &RefSample) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let now = self.base_now();
        if self.config.assist == Assist::None {
            return (Vector3::zeros(), Vector3::zeros(), now.com);
        }
        let goal = self.target_base(target);
        // The reference's residual (at the pelvis origin of the reference) moved to the COM.
        let fd = &self.frame_dynamics;
        let lever = goal.com - self.data_target.frame_origin(self.layout.root_frame);
        let ff = (
            fd.residual_force,
            fd.residual_moment - lever.cross(&fd.residual_force),
        );
        let (f, m) = controller::assist(&self.config.assist_gains, &now, &goal, ff);
        let rb = &mut self.world.bodies[self.handles.root];
        rb.add_force(to_vec(&f), false);
        rb.add_torque(to_vec(&m), false);
        (f, m, now.com)
    }

    fn read_state(
        &mut self,
        t1: f64,
        target: &RefSample,
        (force, moment_com, com): (Vector3<f64>, Vector3<f64>, Vector3<f64>),
    ) {
        let gains = self.config.gains;
        let target_origin = self.data_target_origin(target);
        let (mb, _) = self
            .world
            .multibody_joints
            .get(self.handles.joints[0])
            .expect("inserted joint");
        let gv = mb.generalized_velocity();
        let s = &mut self.state;
        s.time = t1;
        s.event = None;
        for (k, l) in self.layout.links.iter().enumerate() {
            let a = mb.link(self.link_ids[k]).expect("link").joint.coords()[3] as f64;
            let v = gv[self.handles.dofs[k]] as f64;
            s.q[l.q] = l.sign * a;
            s.qd[l.q] = l.sign * v;
            let tau_r = match self.config.torque_limit {
                None => {
                    self.explicit[k] + gains.kp[l.q] * (l.sign * target.q[l.q] - a)
                        - gains.kd[l.q] * v
                }
                Some(_) => self.explicit[k],
            };
            s.tau[l.q] = l.sign * tau_r;
        }
        // The pelvis: origin and rotation from the root body (its frame is at the COM).
        let root = from_pose(self.world.bodies[self.handles.root].position());
        let rot = root.rotation.to_rotation_matrix();
        let origin = root.translation.vector - rot * self.layout.root_com;
        let chain_start = origin - self.layout.root_origin0;
        s.q[15..18].copy_from_slice(chain_start.as_slice());
        let angles = controller::pelvis_angles(
            &rot,
            &Rotation3::from_matrix_unchecked(self.layout.root_rotation0),
        );
        for (k, i) in [18, 19, 20].into_iter().enumerate() {
            s.q[i] = controller::unwrap_near(angles[k], target.q[i]);
        }
        self.model.forward_kinematics(&mut self.data_sim, &s.q);
        // Pelvis rates: the root's twist through the pelvis chain's axes.
        let v_com = Vector3::new(gv[0] as f64, gv[1] as f64, gv[2] as f64);
        let w = Vector3::new(gv[3] as f64, gv[4] as f64, gv[5] as f64);
        let v_origin = v_com - w.cross(&(rot * self.layout.root_com));
        let mut axes = Matrix3::zeros();
        let mut cols = [0usize; 3];
        let mut n = 0;
        for &(j, joint) in &self.layout.base_chain {
            match joint {
                Joint::Revolute { q, sign } if (18..21).contains(&q) && n < 3 => {
                    axes.set_column(n, &(self.data_sim.frame_rotation(j).column(2) * sign));
                    cols[n] = q;
                    n += 1;
                }
                _ => {}
            }
        }
        let rates = axes.lu().solve(&w).unwrap_or_else(Vector3::zeros);
        for c in 0..3 {
            s.qd[15 + c] = v_origin[c];
            s.qd[cols[c]] = rates[c];
        }
        // The assist, at the pelvis origin and as generalized forces of the pelvis chain.
        let moment = moment_com + (com - origin).cross(&force);
        s.assist = Wrench { force, moment };
        for &(j, joint) in &self.layout.base_chain {
            let z = self.data_sim.frame_rotation(j).column(2).into_owned();
            match joint {
                Joint::Prismatic { q, sign } if q < NV => s.tau[q] = sign * z.dot(&force),
                Joint::Revolute { q, sign } if q < NV => {
                    let arm = com - self.data_sim.frame_origin(j);
                    s.tau[q] = sign * z.dot(&(moment_com + arm.cross(&force)));
                }
                _ => {}
            }
        }
        s.feet = contact::read(
            &self.world,
            &self.handles,
            &self.layout.feet,
            &s.feet.clone(),
            self.ground_y,
            self.config.dt,
        );
        s.joint_error_max = (0..NJ)
            .map(|i| (s.q[i] - target.q[i]).abs())
            .fold(0.0, f64::max);
        s.pelvis_error = (origin - target_origin).norm();
    }

    /// The reference pelvis origin at `target` (kinematics already computed by the assist, or
    /// computed here without it).
    fn data_target_origin(&mut self, target: &RefSample) -> Vector3<f64> {
        if self.config.assist == Assist::None {
            self.model
                .forward_kinematics(&mut self.data_target, &target.q);
        }
        self.data_target.frame_origin(self.layout.root_frame)
    }

    fn state_is_not_finite(&self) -> bool {
        let s = &self.state;
        !(s.q.iter().chain(&s.qd).chain(&s.tau).all(|x| x.is_finite())
            && s.feet.iter().all(|f| {
                f.force.iter().all(|x| x.is_finite()) && f.cop.coords.iter().all(|x| x.is_finite())
            })
            && s.assist.moment.iter().all(|x| x.is_finite()))
    }

    fn has_fallen(&self) -> bool {
        let height = self.data_sim.frame_origin(self.layout.root_frame).y - self.ground_y;
        let standing = self.layout.root_origin0.y;
        height < 0.5 * standing || self.state.joint_error_max > FALL_JOINT_ERROR
    }
}
