//! Inverse dynamics (recursive Newton-Euler), the joint-space mass matrix (composite rigid
//! bodies) and forward dynamics, in the model's own coordinates q1..q21.
//!
//! The pelvis is the model's chain of three prismatic and three revolute joints through massless
//! frames, so τ is conjugate to q: τ1..τ15 joint torques [N·m], τ16..τ18 forces along world X, Y,
//! Z [N], τ19..τ21 torques about the roll, yaw and pitch axes [N·m] (Euler-angle torques, not a
//! world wrench: [`InverseDynamics::base_wrench`] gives the wrench). Gravity is [`GRAVITY`]. The
//! body dimensions q22..q25 are constants here (no velocity).
//!
//! Everything is in world axes. The world rotation and origin of every frame come from the
//! same recursion as [`bip_model::Model::forward_kinematics`] (`R_j = R_p·Rx(α)·Rz(θ)`, origin
//! `o_p + r·x_p + λ·z_j`), written here column by column and without the quaternions and poses
//! that the kinematics also keeps: computed once per call, shared by the RNEA, the mass matrix
//! and the point queries (forward dynamics computes them once for both). Forward pass: angular velocity and acceleration of each frame and the
//! acceleration of its origin (gravity enters as an upward acceleration of the world). Each body
//! gives the force and the moment about its frame origin, `n = I_O ω̇ + ω × I_O ω + m c × a_O`
//! (the products with `I_O` done in the body's axes); the backward pass carries them to the
//! antecedent's origin and projects them on each joint axis. The mass matrix uses composite
//! inertias (mass, first moment, rotational inertia) about one point, the pelvis origin, in world
//! axes, so composites simply add up the tree.
//!
//! Inertias: the model file holds them about the frame origin (reference §1.4); the inertia about
//! the centre of mass of the light solids 8, 15, 21, 22 comes out slightly indefinite from the
//! source's 0.01 kg·m² rounding, so it is made physically realizable by
//! [`bip_model::urdf::positive_inertia`] (principal moments raised to 1e-4 kg·m², none larger
//! than the sum of the other two): the same tensors as the exported URDF and MJCF, so the
//! Pinocchio and MuJoCo oracles see the same robot.

use bip_model::{Affine, BodyPoint, Joint, Model, Q};
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Number of degrees of freedom (q1..q21).
pub const NV: usize = 21;

/// Gravity in world axes [m/s²] (Y up).
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, -9.81, 0.0);

/// How a frame moves relative to its antecedent, for the dynamics.
#[derive(Clone, Copy, Debug)]
enum Dof {
    /// Rigid (or driven by a body dimension only, which has no velocity).
    None,
    /// Rotation about z with rate `sign · q̇[q]`.
    Revolute { q: usize, sign: f64 },
    /// Translation along z with rate `sign · q̇[q]`.
    Prismatic { q: usize, sign: f64 },
}

/// Constant data of one frame.
#[derive(Clone, Copy, Debug)]
struct Link {
    parent: usize,
    dof: Dof,
    /// cos α, sin α of the Khalil-Kleinfinger twist; θ, r, λ as functions of q.
    cos_alpha: f64,
    sin_alpha: f64,
    theta: Affine,
    /// sin θ, cos θ when θ does not depend on q (computed once instead of every call).
    fixed_theta: Option<(f64, f64)>,
    r: Affine,
    lambda: Affine,
    mass: f64,
    /// Centre of mass, frame axes.
    com: Vector3<f64>,
    /// Inertia about the frame origin, frame axes, from the positive COM inertia.
    inertia_origin: Matrix3<f64>,
    /// Inertia about the centre of mass, frame axes (made positive).
    inertia_com: Matrix3<f64>,
}

/// Composite rigid body about the reference point, world axes: mass, first moment `m c`,
/// rotational inertia `J`.
#[derive(Clone, Copy, Debug)]
struct Composite {
    mass: f64,
    first: Vector3<f64>,
    inertia: Matrix3<f64>,
}

impl Composite {
    const ZERO: Composite = Composite {
        mass: 0.0,
        first: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// The spatial force `I·(ω, v)` (moment, force).
    fn apply(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (
            self.inertia * w + self.first.cross(v),
            v * self.mass - self.first.cross(w),
        )
    }
}

/// Workspace of the inverse and forward dynamics of one model: every buffer sized once by
/// [`InverseDynamics::new`]; no call allocates.
#[derive(Clone, Debug)]
pub struct InverseDynamics {
    links: Vec<Link>,
    /// World rotation (columns: the frame's axes) and origin of each frame at the last q.
    rot: Vec<Matrix3<f64>>,
    origin: Vec<Vector3<f64>>,
    /// Frame of the free-floating base (the first frame with mass: the pelvis).
    base: usize,
    omega: Vec<Vector3<f64>>,
    domega: Vec<Vector3<f64>>,
    /// Velocity of each frame origin.
    vel: Vec<Vector3<f64>>,
    /// Acceleration of each frame origin, gravity included (the world accelerates upward).
    acc: Vec<Vector3<f64>>,
    /// Force and moment (about the frame origin) that the antecedent applies to the subtree.
    force: Vec<Vector3<f64>>,
    moment: Vec<Vector3<f64>>,
    composite: Vec<Composite>,
}

impl InverseDynamics {
    /// A workspace for `model`.
    ///
    /// # Panics
    /// If the model has no body with mass (no floating base).
    pub fn new(model: &Model) -> Self {
        let n = model.n_frames();
        let links: Vec<Link> = (0..n)
            .map(|j| {
                let f = model.frame(j);
                let dof = match f.joint() {
                    Joint::Revolute { q, sign } if q < NV && j != 0 => Dof::Revolute { q, sign },
                    Joint::Prismatic { q, sign } if q < NV && j != 0 => Dof::Prismatic { q, sign },
                    _ => Dof::None,
                };
                let b = f.body();
                let inertia_com = bip_model::urdf::positive_inertia(&b.inertia_com());
                let g = b.com;
                let inertia_origin = inertia_com
                    + (Matrix3::identity() * g.norm_squared() - g * g.transpose()) * b.mass;
                Link {
                    parent: model.frame_parent(j).unwrap_or(0),
                    dof,
                    cos_alpha: f.alpha().cos(),
                    sin_alpha: f.alpha().sin(),
                    theta: *f.theta(),
                    fixed_theta: f.theta().is_constant().then(|| f.theta().c.sin_cos()),
                    r: *f.r(),
                    lambda: *f.lambda(),
                    mass: b.mass,
                    com: g,
                    inertia_origin,
                    inertia_com,
                }
            })
            .collect();
        let base = links
            .iter()
            .position(|l| l.mass > 0.0)
            .expect("a model with at least one body with mass");
        let zeros = vec![Vector3::zeros(); n];
        Self {
            links,
            rot: vec![Matrix3::identity(); n],
            origin: zeros.clone(),
            base,
            omega: zeros.clone(),
            domega: zeros.clone(),
            vel: zeros.clone(),
            acc: zeros.clone(),
            force: zeros.clone(),
            moment: zeros,
            composite: vec![Composite::ZERO; n],
        }
    }

    /// World rotation of frame `j` at the q of the last call (columns: its x, y, z axes).
    pub fn frame_rotation(&self, j: usize) -> &Matrix3<f64> {
        &self.rot[j]
    }

    /// World origin of frame `j` at the q of the last call.
    pub fn frame_origin(&self, j: usize) -> Vector3<f64> {
        self.origin[j]
    }

    /// World position of the body point `p` at `q` (the q of the last call).
    pub fn point_position(&self, q: &Q, p: &BodyPoint) -> Vector3<f64> {
        self.origin[p.frame] + self.rot[p.frame] * p.local_at(q)
    }

    /// World rotation and origin of every frame at `q` (the recursion of
    /// [`bip_model::Model::forward_kinematics`], rotations only).
    ///
    /// # Panics
    /// If `model` has another number of frames than the one this workspace was made for.
    fn kinematics(&mut self, model: &Model, q: &Q) {
        assert_eq!(
            model.n_frames(),
            self.links.len(),
            "a workspace of another model"
        );
        for j in 1..self.links.len() {
            let l = &self.links[j];
            let rp = self.rot[l.parent];
            let (st, ct) = l.fixed_theta.unwrap_or_else(|| l.theta.eval(q).sin_cos());
            let (x, y, z) = (rp.column(0), rp.column(1), rp.column(2));
            let a1 = y * l.cos_alpha + z * l.sin_alpha;
            let zj = z * l.cos_alpha - y * l.sin_alpha;
            let xj = x * ct + a1 * st;
            let yj = a1 * ct - x * st;
            self.origin[j] = self.origin[l.parent] + x * l.r.eval(q) + zj * l.lambda.eval(q);
            self.rot[j] = Matrix3::from_columns(&[xj, yj, zj]);
        }
    }

    /// Frame number of the floating base (the pelvis).
    pub fn base_frame(&self) -> usize {
        self.base
    }

    /// The wrench (force [N], moment about the pelvis origin [N·m], world axes) that the
    /// pelvis's virtual 6-DOF chain applies to the robot in the last [`InverseDynamics::rnea`]
    /// call: everything the motion needs from outside when no contact is modelled.
    pub fn base_wrench(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.force[self.base], self.moment[self.base])
    }

    /// World velocity of the world point `p` moving with frame `frame`, at the q̇ of the last
    /// [`InverseDynamics::rnea`] call.
    pub fn point_velocity(&self, frame: usize, p: &Vector3<f64>) -> Vector3<f64> {
        self.vel[frame] + self.omega[frame].cross(&(p - self.origin[frame]))
    }

    /// Subtracts from `tau` the generalized force `Jᵀ f` of the force `f` applied at the world
    /// point `p` of frame `frame` (the kinematics of the last call): with the contact forces
    /// subtracted, `tau` is what the joints and the pelvis still have to supply.
    pub fn subtract_point_force(
        &self,
        frame: usize,
        p: &Vector3<f64>,
        f: &Vector3<f64>,
        tau: &mut [f64; NV],
    ) {
        let mut j = frame;
        while j != 0 {
            let z: Vector3<f64> = self.rot[j].column(2).into_owned();
            match self.links[j].dof {
                Dof::None => {}
                Dof::Revolute { q, sign } => {
                    tau[q] -= sign * z.dot(&(p - self.origin[j]).cross(f));
                }
                Dof::Prismatic { q, sign } => tau[q] -= sign * z.dot(f),
            }
            j = self.links[j].parent;
        }
    }

    /// τ conjugate to q1..q21 (q1..q15 joint torques N·m, q16..q18 forces N, q19..q21 torques
    /// N·m), gravity (0,-9.81,0) world; qd, qdd are time derivatives of q[0..21]; q[21..25] the
    /// body dimensions.
    ///
    /// # Panics
    /// If `model` has another number of frames than the one this workspace was made for.
    pub fn rnea(
        &mut self,
        model: &Model,
        q: &Q,
        qd: &[f64; NV],
        qdd: &[f64; NV],
        tau: &mut [f64; NV],
    ) {
        self.rnea_gravity(model, q, qd, qdd, -GRAVITY, tau);
    }

    /// RNEA with the world origin accelerating at `a0` (−gravity, or zero for the mass matrix's
    /// velocity-free products).
    fn rnea_gravity(
        &mut self,
        model: &Model,
        q: &Q,
        qd: &[f64; NV],
        qdd: &[f64; NV],
        a0: Vector3<f64>,
        tau: &mut [f64; NV],
    ) {
        self.kinematics(model, q);
        let n = self.links.len();
        self.omega[0] = Vector3::zeros();
        self.domega[0] = Vector3::zeros();
        self.vel[0] = Vector3::zeros();
        self.acc[0] = a0;
        for j in 1..n {
            let l = &self.links[j];
            let p = l.parent;
            let rot = &self.rot[j];
            let z: Vector3<f64> = rot.column(2).into_owned();
            let d = self.origin[j] - self.origin[p];
            let (wp, dwp) = (self.omega[p], self.domega[p]);
            let mut a = self.acc[p] + dwp.cross(&d) + wp.cross(&wp.cross(&d));
            let mut v = self.vel[p] + wp.cross(&d);
            let (mut w, mut dw) = (wp, dwp);
            match l.dof {
                Dof::None => {}
                Dof::Revolute { q: i, sign } => {
                    let rate = z * (sign * qd[i]);
                    w += rate;
                    dw += z * (sign * qdd[i]) + wp.cross(&rate);
                }
                Dof::Prismatic { q: i, sign } => {
                    a += wp.cross(&z) * (2.0 * sign * qd[i]) + z * (sign * qdd[i]);
                    v += z * (sign * qd[i]);
                }
            }
            self.omega[j] = w;
            self.vel[j] = v;
            self.domega[j] = dw;
            self.acc[j] = a;
            if l.mass > 0.0 {
                let c = rot * l.com;
                self.force[j] = (a + dw.cross(&c) + w.cross(&w.cross(&c))) * l.mass;
                let wl = rot.tr_mul(&w);
                let dwl = rot.tr_mul(&dw);
                let io = &l.inertia_origin;
                let nl = io * dwl + wl.cross(&(io * wl));
                self.moment[j] = rot * nl + c.cross(&a) * l.mass;
            } else {
                self.force[j] = Vector3::zeros();
                self.moment[j] = Vector3::zeros();
            }
        }
        tau.fill(0.0);
        for j in (1..n).rev() {
            let l = &self.links[j];
            let z: Vector3<f64> = self.rot[j].column(2).into_owned();
            match l.dof {
                Dof::None => {}
                Dof::Revolute { q: i, sign } => tau[i] += sign * z.dot(&self.moment[j]),
                Dof::Prismatic { q: i, sign } => tau[i] += sign * z.dot(&self.force[j]),
            }
            let p = l.parent;
            if p != 0 {
                let d = self.origin[j] - self.origin[p];
                let (f, m) = (self.force[j], self.moment[j]);
                self.force[p] += f;
                self.moment[p] += m + d.cross(&f);
            }
        }
    }

    /// The joint-space mass matrix M(q) (composite rigid bodies), both triangles filled.
    ///
    /// # Panics
    /// As [`InverseDynamics::rnea`].
    pub fn mass_matrix(&mut self, model: &Model, q: &Q, m: &mut SMatrix<f64, NV, NV>) {
        self.kinematics(model, q);
        self.mass_matrix_here(m);
    }

    /// The mass matrix at the kinematics of the last call.
    fn mass_matrix_here(&mut self, m: &mut SMatrix<f64, NV, NV>) {
        let n = self.links.len();
        let reference = self.origin[self.base];
        for j in 0..n {
            let l = &self.links[j];
            self.composite[j] = if l.mass > 0.0 {
                let rot = &self.rot[j];
                let c = self.origin[j] + rot * l.com - reference;
                let ig = rot * l.inertia_com * rot.transpose();
                Composite {
                    mass: l.mass,
                    first: c * l.mass,
                    inertia: ig
                        + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * l.mass,
                }
            } else {
                Composite::ZERO
            };
        }
        for j in (1..n).rev() {
            let p = self.links[j].parent;
            if p != 0 {
                let cj = self.composite[j];
                let cp = &mut self.composite[p];
                cp.mass += cj.mass;
                cp.first += cj.first;
                cp.inertia += cj.inertia;
            }
        }
        m.fill(0.0);
        for j in 1..n {
            let Some((qj, wj, vj)) = self.motion(j, &reference) else {
                continue;
            };
            let (nj, fj) = self.composite[j].apply(&wj, &vj);
            let mut i = j;
            while i != 0 {
                if let Some((qi, wi, vi)) = self.motion(i, &reference) {
                    let v = wi.dot(&nj) + vi.dot(&fj);
                    m[(qi, qj)] += v;
                    if qi != qj {
                        m[(qj, qi)] += v;
                    }
                }
                i = self.links[i].parent;
            }
        }
    }

    /// The motion subspace of frame `j`'s joint about `reference`, world axes: (q index, ω, v).
    fn motion(
        &self,
        j: usize,
        reference: &Vector3<f64>,
    ) -> Option<(usize, Vector3<f64>, Vector3<f64>)> {
        let z: Vector3<f64> = self.rot[j].column(2).into_owned();
        match self.links[j].dof {
            Dof::None => None,
            Dof::Revolute { q, sign } => {
                let w = z * sign;
                Some((q, w, (self.origin[j] - reference).cross(&w)))
            }
            Dof::Prismatic { q, sign } => Some((q, Vector3::zeros(), z * sign)),
        }
    }

    /// The accelerations that the generalized forces `tau` produce at (q, q̇), no contact:
    /// `M q̈ = τ − b(q, q̇)`, solved by Cholesky. M is positive definite for any finite q; with
    /// non-finite input (checked at the boundary) `qdd` is left at zero.
    ///
    /// # Panics
    /// As [`InverseDynamics::rnea`].
    pub fn forward_dynamics(
        &mut self,
        model: &Model,
        q: &Q,
        qd: &[f64; NV],
        tau: &[f64; NV],
        qdd: &mut [f64; NV],
    ) {
        let mut bias = [0.0; NV];
        self.rnea(model, q, qd, &[0.0; NV], &mut bias);
        let mut m = SMatrix::<f64, NV, NV>::zeros();
        self.mass_matrix_here(&mut m); // the kinematics of the RNEA, at the same q
        let rhs = nalgebra::SVector::<f64, NV>::from_fn(|i, _| tau[i] - bias[i]);
        qdd.fill(0.0);
        if let Some(chol) = m.cholesky() {
            let x = chol.solve(&rhs);
            if x.iter().all(|v| v.is_finite()) {
                qdd.copy_from_slice(x.as_slice());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;

    #[test]
    fn standing_still_the_pelvis_carries_the_weight() {
        let model = Model::bip2000();
        let mut id = InverseDynamics::new(&model);
        let mut tau = [0.0; NV];
        id.rnea(&model, &standing(), &[0.0; NV], &[0.0; NV], &mut tau);
        // q17 (pelvis Y) holds the whole weight; q16 and q18 nothing.
        assert!(
            (tau[16] - model.total_mass() * 9.81).abs() < 1e-9,
            "{}",
            tau[16]
        );
        assert!(tau[15].abs() < 1e-12 && tau[17].abs() < 1e-12);
        let (f, _) = id.base_wrench();
        assert!((f - Vector3::new(0.0, model.total_mass() * 9.81, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn point_velocity_and_force_agree_with_the_point_jacobian() {
        let model = Model::bip2000();
        let mut id = InverseDynamics::new(&model);
        let mut q = standing();
        let mut qd = [0.0; NV];
        for i in 0..NV {
            q[i] = 0.4 * ((i * 5) as f64).cos();
            qd[i] = 1.5 * ((i * 3) as f64).sin();
        }
        id.rnea(&model, &q, &qd, &[0.0; NV], &mut [0.0; NV]);
        let mut data = model.new_data();
        model.forward_kinematics(&mut data, &q);
        for tag in [0, 12, 17] {
            let point = model.tag_point(tag);
            let mut pos = [nalgebra::Point3::origin()];
            let mut jac = [[0.0; bip_model::NQ]; 3];
            model.points_jacobian(&data, &q, &[point], &mut pos, &mut jac);
            let v = id.point_velocity(point.frame, &pos[0].coords);
            for c in 0..3 {
                let expected: f64 = (0..NV).map(|i| jac[c][i] * qd[i]).sum();
                assert!((v[c] - expected).abs() < 1e-12, "tag {tag}: {v:?}");
            }
            let f = Vector3::new(3.0, -2.0, 5.0);
            let mut tau = [0.0; NV];
            id.subtract_point_force(point.frame, &pos[0].coords, &f, &mut tau);
            for i in 0..NV {
                let jtf: f64 = (0..3).map(|c| jac[c][i] * f[c]).sum();
                assert!((tau[i] + jtf).abs() < 1e-12, "tag {tag}, q{}", i + 1);
            }
        }
    }

    #[test]
    fn mass_matrix_is_the_rnea_of_unit_accelerations() {
        let model = Model::bip2000();
        let mut id = InverseDynamics::new(&model);
        let mut q = standing();
        for (i, v) in q.iter_mut().enumerate().take(NV) {
            *v = 0.3 * ((i * 7) as f64).sin();
        }
        let mut m = SMatrix::<f64, NV, NV>::zeros();
        id.mass_matrix(&model, &q, &mut m);
        let mut col = [0.0; NV];
        for k in 0..NV {
            let mut e = [0.0; NV];
            e[k] = 1.0;
            id.rnea_gravity(&model, &q, &[0.0; NV], &e, Vector3::zeros(), &mut col);
            for i in 0..NV {
                assert!(
                    (col[i] - m[(i, k)]).abs() < 1e-10,
                    "M[{i},{k}]: {} vs {}",
                    m[(i, k)],
                    col[i]
                );
            }
        }
        // Total mass on the three pelvis translations.
        for k in 15..18 {
            assert!((m[(k, k)] - model.total_mass()).abs() < 1e-9);
        }
    }
}
