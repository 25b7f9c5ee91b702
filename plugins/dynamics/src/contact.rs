//! Ground contact from the kinematics, the contact forces that best explain a motion, and the
//! residual wrench at the pelvis that no feasible contact force supplies.
//!
//! Per frame ([`ContactSolver::solve`]):
//! 1. The inverse dynamics without contact gives the wrench `W` (force, moment about the pelvis
//!    origin, world axes) that the motion needs from outside.
//! 2. A sole corner (tags T01–T04 right, T11–T14 left) touches the ground when it is at most
//!    [`ContactConfig::height_m`] above the ground plane `y = ground_y` and moves slower than
//!    [`ContactConfig::speed_m_s`] relative to the ground's surface (a treadmill belt moves:
//!    [`crate::ground`]).
//! 3. Each touching corner carries a force inside a **linearized friction cone**: the pyramid
//!    `|f_x|, |f_z| ≤ μ/√2 · f_y` inscribed in the cone `|f_t| ≤ μ f_y` (so it never exceeds the
//!    true friction; it loses at most 29 % of it along the diagonals), written as a non-negative
//!    combination of its four edges. Unilateral normal force and a centre of pressure inside the
//!    sole (the convex hull of the touching corners) follow from this corner model.
//! 4. The edge magnitudes β ≥ 0 minimise `|W − Cβ|² + ε|β|²` (C maps them to the wrench at the
//!    pelvis origin; forces in N and moments in N·m weigh the same, a 1 m lever;
//!    ε = [`REGULARIZATION`] × the largest squared column norm of C picks the smallest forces
//!    where several distributions explain W, e.g. in double support), solved by [`crate::nnls`]
//!    directly on the 6 × 32 matrix C (never its 32 × 32 normal equations).
//! 5. Residual = `W − Cβ`. Joint torques = inverse dynamics minus `Jᵀf` of every corner force;
//!    their pelvis entries τ16..τ21 are then the residual as generalized forces.
//!
//! Per foot the result is the total force and its centre of pressure on the ground plane (the
//! vertical free moment of the corner forces acts in the torques but is not reported). The ZMP is
//! the point of the ground plane where the wrench W has no horizontal moment: the centre of
//! pressure that the contacts would need (it may lie outside the feet: then a residual is needed).
//! Centres of pressure and the ZMP are `None` under [`MIN_NORMAL_N`] of normal force.

use bip_model::{BodyPoint, Data, Model, Q};
use nalgebra::Vector3;

use crate::nnls::{Nnls, NnlsInfo, ROWS};
use crate::rnea::{InverseDynamics, NV};

/// Sole corner tags, right foot then left (T01–T04, T11–T14).
pub const CORNER_TAGS: [&str; 8] = ["T01", "T02", "T03", "T04", "T11", "T12", "T13", "T14"];

/// The sole corners of `model` ([`CORNER_TAGS`], right foot first); `Err` names a missing tag.
pub fn corner_points(model: &Model) -> Result<[BodyPoint; 8], ContactError> {
    let mut corners = [model.tag_point(0); 8];
    for (c, name) in corners.iter_mut().zip(CORNER_TAGS) {
        *c = model.tag_point(
            model
                .tag_index(name)
                .ok_or(ContactError::MissingTag(name))?,
        );
    }
    Ok(corners)
}

/// Edges of each corner's friction pyramid.
const EDGES: usize = 4;

/// Unknowns of the contact problem: 8 corners × 4 edges.
pub const N_EDGES: usize = CORNER_TAGS.len() * EDGES;

/// Relative Tikhonov weight ε of the contact problem (module doc, step 4).
pub const REGULARIZATION: f64 = 1e-9;

/// Normal force under which a centre of pressure or ZMP is not defined [N].
pub const MIN_NORMAL_N: f64 = 1.0;

/// Contact detection and friction settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactConfig {
    /// Friction coefficient μ.
    pub mu: f64,
    /// Highest corner height above the ground that can touch [m].
    pub height_m: f64,
    /// Fastest corner speed that can touch [m/s].
    pub speed_m_s: f64,
    /// Height of the ground plane [m] (world Y).
    pub ground_y: f64,
    /// Velocity of the ground's surface [m/s], world X and Z (a treadmill belt; zero overground).
    pub ground_velocity: [f64; 2],
}

impl Default for ContactConfig {
    /// μ 0.8; a corner within 3 cm of the ground moving under 1 m/s touches; ground at y = 0.
    /// (On the synthetic walk solved back, the stance foot rolls and skates at up to 0.5 m/s and
    /// its toes stay up to 4 cm high in mid-stance; with 0.5 m/s, 787 of 2 400 frames had no
    /// contact at all, with 3 cm and 1 m/s none; a swing foot near the ground moves at 3–5 m/s.)
    fn default() -> Self {
        Self {
            mu: 0.8,
            height_m: 0.03,
            speed_m_s: 1.0,
            ground_y: 0.0,
            ground_velocity: [0.0; 2],
        }
    }
}

/// What is wrong with a contact setting or model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContactError {
    #[error("the model has no sole corner tag {0}")]
    MissingTag(&'static str),
    #[error("{name} = {value} must be a finite number (≥ 0 for μ and the thresholds)")]
    BadSetting { name: &'static str, value: f64 },
}

/// One foot's share of a frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FootForce {
    /// Ground reaction force on the foot [N], world axes.
    pub force: Vector3<f64>,
    /// Centre of pressure on the ground plane [m]; `None` under [`MIN_NORMAL_N`].
    pub cop: Option<Vector3<f64>>,
    /// Corners touching the ground (0–4).
    pub corners: u8,
}

/// The dynamics of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameDynamics {
    /// Generalized forces with the contact forces applied: joint torques τ1..τ15 and the pelvis
    /// residual as generalized forces τ16..τ21.
    pub tau: [f64; NV],
    /// Right foot, left foot.
    pub feet: [FootForce; 2],
    /// Residual force [N] and moment about the pelvis origin [N·m], world axes.
    pub residual_force: Vector3<f64>,
    pub residual_moment: Vector3<f64>,
    /// What the motion needs from outside (no contact), same point and axes.
    pub needed_force: Vector3<f64>,
    pub needed_moment: Vector3<f64>,
    /// Zero-moment point (x, z) on the ground plane; `None` under [`MIN_NORMAL_N`].
    pub zmp: Option<[f64; 2]>,
    /// The contact problem's solver facts.
    pub solver: NnlsInfo,
}

/// Per-frame inverse dynamics with contact: workspace sized once, no allocation per frame.
#[derive(Clone, Debug)]
pub struct ContactSolver {
    id: InverseDynamics,
    cfg: ContactConfig,
    corners: [BodyPoint; 8],
    /// Edge directions (unit normal component) of the friction pyramid.
    edges: [Vector3<f64>; EDGES],
    nnls: Nnls<N_EDGES>,
    /// The last frame's contact problem and its solution.
    problem: ContactProblem,
}

/// One frame's contact problem: minimise `|W − Cβ|² + ε|β|²` over β ≥ 0 on the allowed edges
/// (edge `4k + e` is edge `e` of corner `k`), and its solution; for benchmarks and oracles.
#[derive(Clone, Debug)]
pub struct ContactProblem {
    /// Columns of C: the wrench of each edge at the pelvis origin (force, moment).
    pub columns: [[f64; ROWS]; N_EDGES],
    /// W: the wrench the motion needs (force, moment).
    pub wrench: [f64; ROWS],
    /// ε.
    pub eps: f64,
    /// The edges of touching corners.
    pub allowed: [bool; N_EDGES],
    /// β.
    pub beta: [f64; N_EDGES],
}

impl ContactProblem {
    /// The normal equations ½ βᵀHβ − gᵀβ of the problem on the allowed edges: H = CᵀC + εI and
    /// g = CᵀW (rows and columns of other edges are zero).
    pub fn normal_equations(&self) -> ([[f64; N_EDGES]; N_EDGES], [f64; N_EDGES]) {
        let on = |a: usize| self.allowed[a];
        let h = std::array::from_fn(|a| {
            std::array::from_fn(|b| match (on(a) && on(b), a == b) {
                (false, _) => 0.0,
                (true, diag) => {
                    dot6(&self.columns[a], &self.columns[b]) + if diag { self.eps } else { 0.0 }
                }
            })
        });
        let g = std::array::from_fn(|a| {
            if on(a) {
                dot6(&self.columns[a], &self.wrench)
            } else {
                0.0
            }
        });
        (h, g)
    }
}

impl ContactSolver {
    /// A solver for `model` with the sole corners T01–T04 and T11–T14.
    pub fn new(model: &Model, cfg: ContactConfig) -> Result<Self, ContactError> {
        for (name, value) in [
            ("mu", cfg.mu),
            ("contact height", cfg.height_m),
            ("contact speed", cfg.speed_m_s),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ContactError::BadSetting { name, value });
            }
        }
        for (name, value) in [
            ("ground height", cfg.ground_y),
            ("ground velocity x", cfg.ground_velocity[0]),
            ("ground velocity z", cfg.ground_velocity[1]),
        ] {
            if !value.is_finite() {
                return Err(ContactError::BadSetting { name, value });
            }
        }
        let corners = corner_points(model)?;
        let t = cfg.mu / std::f64::consts::SQRT_2;
        Ok(Self {
            id: InverseDynamics::new(model),
            cfg,
            corners,
            edges: [
                Vector3::new(t, 1.0, t),
                Vector3::new(t, 1.0, -t),
                Vector3::new(-t, 1.0, t),
                Vector3::new(-t, 1.0, -t),
            ],
            nnls: Nnls::new(),
            problem: ContactProblem {
                columns: [[0.0; ROWS]; N_EDGES],
                wrench: [0.0; ROWS],
                eps: 0.0,
                allowed: [false; N_EDGES],
                beta: [0.0; N_EDGES],
            },
        })
    }

    /// The settings.
    pub fn config(&self) -> &ContactConfig {
        &self.cfg
    }

    /// The inverse dynamics workspace (its kinematics are those of the last frame).
    pub fn inverse_dynamics(&self) -> &InverseDynamics {
        &self.id
    }

    /// The last frame's contact problem and its solution.
    pub fn last_problem(&self) -> &ContactProblem {
        &self.problem
    }

    /// World positions of the eight sole corners at `q` (right T01–T04, left T11–T14), with
    /// `data` as the kinematics workspace.
    pub fn corner_positions(&self, model: &Model, data: &mut Data, q: &Q) -> [Vector3<f64>; 8] {
        model.forward_kinematics(data, q);
        self.corners
            .map(|c| model.point_position(data, q, &c).coords)
    }

    /// The dynamics of one frame (module doc).
    pub fn solve(
        &mut self,
        model: &Model,
        q: &Q,
        qd: &[f64; NV],
        qdd: &[f64; NV],
        out: &mut FrameDynamics,
    ) {
        let mut tau = [0.0; NV];
        self.id.rnea(model, q, qd, qdd, &mut tau);
        let (wf, wm) = self.id.base_wrench();
        let origin = self.id.frame_origin(self.id.base_frame());
        let p = &mut self.problem;
        p.wrench = [wf.x, wf.y, wf.z, wm.x, wm.y, wm.z];

        // Touching corners and the wrench of each of their pyramid edges.
        let mut touching = [false; 8];
        let mut points = [Vector3::zeros(); 8];
        let mut col_max = 0.0f64;
        let [gx, gz] = self.cfg.ground_velocity;
        let ground_velocity = Vector3::new(gx, 0.0, gz);
        for (k, c) in self.corners.iter().enumerate() {
            let pos = self.id.point_position(q, c);
            let v = self.id.point_velocity(c.frame, &pos) - ground_velocity;
            points[k] = pos;
            touching[k] =
                pos.y - self.cfg.ground_y <= self.cfg.height_m && v.norm() <= self.cfg.speed_m_s;
            for (e, u) in self.edges.iter().enumerate() {
                let m = (pos - origin).cross(u);
                let col = [u.x, u.y, u.z, m.x, m.y, m.z];
                p.columns[k * EDGES + e] = col;
                p.allowed[k * EDGES + e] = touching[k];
                if touching[k] {
                    col_max = col_max.max(dot6(&col, &col));
                }
            }
        }
        p.eps = REGULARIZATION * col_max;
        out.solver = self
            .nnls
            .solve(&p.columns, &p.wrench, p.eps, &p.allowed, &mut p.beta);

        // Corner forces: per foot, into the torques, out of the residual.
        let mut supplied = [0.0; 6];
        out.feet = [FootForce::default(); 2];
        for side in 0..2 {
            let foot = &mut out.feet[side];
            let mut moment = Vector3::zeros(); // about the world origin
            for k in 4 * side..4 * side + 4 {
                if !touching[k] {
                    continue;
                }
                foot.corners += 1;
                let mut f = Vector3::zeros();
                for e in 0..EDGES {
                    let b = self.problem.beta[k * EDGES + e];
                    f += self.edges[e] * b;
                    for (s, c) in supplied
                        .iter_mut()
                        .zip(&self.problem.columns[k * EDGES + e])
                    {
                        *s += c * b;
                    }
                }
                self.id
                    .subtract_point_force(self.corners[k].frame, &points[k], &f, &mut tau);
                foot.force += f;
                moment += points[k].cross(&f);
            }
            foot.cop = centre_of_pressure(&foot.force, &moment, self.cfg.ground_y)
                .map(|[x, z]| Vector3::new(x, self.cfg.ground_y, z));
        }
        out.tau = tau;
        out.needed_force = wf;
        out.needed_moment = wm;
        out.residual_force = wf - Vector3::new(supplied[0], supplied[1], supplied[2]);
        out.residual_moment = wm - Vector3::new(supplied[3], supplied[4], supplied[5]);
        out.zmp = centre_of_pressure(&wf, &(wm + origin.cross(&wf)), self.cfg.ground_y);
    }
}

fn dot6(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The point (x, z) of the plane `y = ground_y` about which the force `f` with moment `m` about
/// the world origin has no horizontal moment; `None` under [`MIN_NORMAL_N`] of normal force.
fn centre_of_pressure(f: &Vector3<f64>, m: &Vector3<f64>, ground_y: f64) -> Option<[f64; 2]> {
    (f.y >= MIN_NORMAL_N).then(|| [(m.z + ground_y * f.x) / f.y, (ground_y * f.z - m.x) / f.y])
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;

    #[test]
    fn standing_still_the_feet_carry_the_weight_without_residual() {
        let model = Model::bip2000();
        let mut solver = ContactSolver::new(&model, ContactConfig::default()).unwrap();
        let mut out = FrameDynamics::default();
        solver.solve(&model, &standing(), &[0.0; NV], &[0.0; NV], &mut out);
        let weight = model.total_mass() * 9.81;
        assert!(
            out.residual_force.norm() < 1e-3 && out.residual_moment.norm() < 1e-3,
            "{out:?}"
        );
        let total = out.feet[0].force + out.feet[1].force;
        assert!((total - Vector3::new(0.0, weight, 0.0)).norm() < 1e-3);
        assert_eq!([out.feet[0].corners, out.feet[1].corners], [4, 4]);
        // The ZMP is under the centre of mass.
        let mut data = model.new_data();
        model.forward_kinematics(&mut data, &standing());
        let com = model.center_of_mass(&data);
        let zmp = out.zmp.unwrap();
        assert!(
            (zmp[0] - com.x).abs() < 1e-9 && (zmp[1] - com.z).abs() < 1e-9,
            "{zmp:?} {com:?}"
        );
        // Each centre of pressure is inside its sole.
        for (foot, side) in out.feet.iter().zip([1.0, -1.0]) {
            let cop = foot.cop.unwrap();
            assert!((-0.12..=0.17).contains(&cop.x), "{cop:?}");
            assert!((0.02..=0.20).contains(&(side * cop.z)), "{cop:?}");
        }
        // Pelvis entries of τ: the residual as generalized forces, nearly zero.
        assert!(
            out.tau[15..].iter().all(|t| t.abs() < 1e-3),
            "{:?}",
            out.tau
        );
    }

    #[test]
    fn in_the_air_everything_is_residual() {
        let model = Model::bip2000();
        let mut solver = ContactSolver::new(&model, ContactConfig::default()).unwrap();
        let mut q = standing();
        q[16] = 0.1; // pelvis 10 cm up: no corner touches
        let mut out = FrameDynamics::default();
        solver.solve(&model, &q, &[0.0; NV], &[0.0; NV], &mut out);
        assert_eq!([out.feet[0].corners, out.feet[1].corners], [0, 0]);
        assert!((out.residual_force.y - model.total_mass() * 9.81).abs() < 1e-9);
        assert!(out.feet[0].cop.is_none());
    }

    #[test]
    fn on_a_belt_contacts_are_judged_relative_to_it() {
        // Standing on a treadmill belt at 1.1 m/s: the whole robot rides backward with it.
        let model = Model::bip2000();
        let mut qd = [0.0; NV];
        qd[15] = -1.1;
        let mut out = FrameDynamics::default();
        let still = ContactConfig::default();
        let mut solver = ContactSolver::new(&model, still).unwrap();
        solver.solve(&model, &standing(), &qd, &[0.0; NV], &mut out);
        assert_eq!([out.feet[0].corners, out.feet[1].corners], [0, 0]);
        let belt = ContactConfig {
            ground_velocity: [-1.1, 0.0],
            ..still
        };
        let mut solver = ContactSolver::new(&model, belt).unwrap();
        solver.solve(&model, &standing(), &qd, &[0.0; NV], &mut out);
        assert_eq!([out.feet[0].corners, out.feet[1].corners], [4, 4]);
        assert!(out.residual_force.norm() < 1e-3, "{out:?}");
    }

    #[test]
    fn friction_limits_the_horizontal_force() {
        let model = Model::bip2000();
        let cfg = ContactConfig {
            mu: 0.2,
            ..ContactConfig::default()
        };
        let mut solver = ContactSolver::new(&model, cfg).unwrap();
        let mut qdd = [0.0; NV];
        qdd[15] = 5.0; // the pelvis accelerates forward at 5 m/s²: needs μ ≈ 0.51
        let mut out = FrameDynamics::default();
        solver.solve(&model, &standing(), &[0.0; NV], &qdd, &mut out);
        let f = out.feet[0].force + out.feet[1].force;
        assert!(f.x <= 0.2 / std::f64::consts::SQRT_2 * f.y + 1e-6, "{f:?}");
        assert!(out.residual_force.x > 100.0, "{out:?}");
        assert!(ContactSolver::new(&model, ContactConfig { mu: -1.0, ..cfg }).is_err());
    }
}
