//! Forward kinematics, point positions, the analytic point Jacobian and the centre of mass.
//!
//! Frame j is placed on its antecedent p by `T = Rot_x(α)·Trans_x(r)·Rot_z(θ)·Trans_z(λ)`, so
//! `R_j = R_p·Rx(α)·Rz(θ)` and `o_j = o_p + r·x_p + λ·z_j`. For a point P moving with a frame
//! below j: `∂P/∂θ_j = z_j × (P − o_j)`, `∂P/∂λ_j = z_j`, `∂P/∂r_j = x_p`, and a local
//! coordinate c of P on its frame f gives `∂P/∂local_c = R_f e_c`. Each of these is spread over
//! q by the affine coefficients of the table; only ancestors of the point's frame contribute.

use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::affine::Affine;
use crate::body_point::BodyPoint;
use crate::model::{Frame, Model};
use crate::{NQ, Q};

/// Per-user workspace of a [`Model`]: the world pose of every frame after
/// [`Model::forward_kinematics`]. Sized once by [`Model::new_data`].
#[derive(Clone, Debug)]
pub struct Data {
    pose: Vec<Isometry3<f64>>,
    rot: Vec<Matrix3<f64>>,
}

impl Data {
    pub(crate) fn new(n_frames: usize) -> Self {
        Self {
            pose: vec![Isometry3::identity(); n_frames],
            rot: vec![Matrix3::identity(); n_frames],
        }
    }

    /// World pose of frame `j` (HuMAnS frame number, 0 = world).
    pub fn frame_pose(&self, j: usize) -> &Isometry3<f64> {
        &self.pose[j]
    }

    /// World rotation matrix of frame `j` (columns: its x, y, z axes in world).
    pub fn frame_rotation(&self, j: usize) -> &Matrix3<f64> {
        &self.rot[j]
    }

    /// World position of the origin of frame `j`.
    pub fn frame_origin(&self, j: usize) -> Vector3<f64> {
        self.pose[j].translation.vector
    }
}

/// Which table entry of a frame a Jacobian term differentiates.
#[derive(Clone, Copy, Debug)]
enum Partial {
    /// θ of `frame`: `z_frame × (P − o_frame)`.
    Theta,
    /// λ of `frame`: `z_frame`.
    Lambda,
    /// r of a child of `frame`: `x_frame` (the antecedent's x axis).
    R,
}

/// `coef · ∂P/∂(entry)` goes into column `q`.
#[derive(Clone, Copy, Debug)]
struct ChainTerm {
    frame: usize,
    partial: Partial,
    q: usize,
    coef: f64,
}

/// For every frame, the flattened Jacobian terms of the frame and all its ancestors, built
/// once with the model so the per-point loop neither walks parents nor tests for constants.
#[derive(Clone, Debug)]
pub(crate) struct Chains {
    terms: Vec<ChainTerm>,
    ranges: Vec<std::ops::Range<usize>>,
}

impl Chains {
    /// Needs antecedents that come before their children (checked by the model file).
    pub(crate) fn new(frames: &[Frame]) -> Self {
        let mut terms = Vec::new();
        let mut ranges = Vec::with_capacity(frames.len());
        for f in 0..frames.len() {
            let start = terms.len();
            let mut j = f;
            while j != 0 {
                let fr = &frames[j];
                let entries = [
                    (&fr.theta, Partial::Theta, j),
                    (&fr.lambda, Partial::Lambda, j),
                    (&fr.r, Partial::R, fr.parent),
                ];
                for (a, partial, frame) in entries {
                    terms.extend(a.terms().iter().map(|&(q, coef)| ChainTerm {
                        frame,
                        partial,
                        q,
                        coef,
                    }));
                }
                j = fr.parent;
            }
            ranges.push(start..terms.len());
        }
        Self { terms, ranges }
    }

    fn of(&self, frame: usize) -> &[ChainTerm] {
        &self.terms[self.ranges[frame].clone()]
    }
}

#[inline]
fn spread(row: &mut [[f64; NQ]], a: &Affine, d: &Vector3<f64>) {
    for &(i, k) in a.terms() {
        for c in 0..3 {
            row[c][i] += k * d[c];
        }
    }
}

impl Model {
    /// World pose of every frame at `q` into `data` (no allocation).
    ///
    /// # Panics
    /// If `data` was made by a model with another number of frames.
    pub fn forward_kinematics(&self, data: &mut Data, q: &Q) {
        assert_eq!(
            data.pose.len(),
            self.frames.len(),
            "Data belongs to another model"
        );
        for j in 1..self.frames.len() {
            let f = &self.frames[j];
            let p = f.parent;
            let [ca, sa, cha, sha] = f.alpha_trig;
            // One sin_cos of θ/2 gives both the matrix and the quaternion of Rx(α)·Rz(θ).
            let (sh, ch) = (0.5 * f.theta.eval(q)).sin_cos();
            let (st, ct) = (2.0 * sh * ch, ch * ch - sh * sh);
            let local = Matrix3::new(ct, -st, 0.0, ca * st, ca * ct, -sa, sa * st, sa * ct, ca);
            let local_q = Quaternion::new(cha * ch, sha * ch, -sha * sh, cha * sh);
            let rm = data.rot[p] * local;
            let rotation =
                UnitQuaternion::new_unchecked(data.pose[p].rotation.into_inner() * local_q);
            let origin = data.pose[p].translation.vector
                + data.rot[p].column(0) * f.r.eval(q)
                + rm.column(2) * f.lambda.eval(q);
            data.pose[j] = Isometry3::from_parts(Translation3::from(origin), rotation);
            data.rot[j] = rm;
        }
    }

    /// World position of `p` (after [`Model::forward_kinematics`] at the same `q`).
    pub fn point_position(&self, data: &Data, q: &Q, p: &BodyPoint) -> Point3<f64> {
        Point3::from(data.pose[p.frame].translation.vector + data.rot[p.frame] * p.local_at(q))
    }

    /// Positions of `pts` and their 3m × 25 Jacobian (row `3i + c` = ∂pos_i[c]/∂q), after
    /// [`Model::forward_kinematics`] at the same `q`. No allocation.
    ///
    /// # Panics
    /// If `pos.len() != pts.len()` or `jac.len() != 3 * pts.len()`.
    pub fn points_jacobian(
        &self,
        data: &Data,
        q: &Q,
        pts: &[BodyPoint],
        pos: &mut [Point3<f64>],
        jac: &mut [[f64; NQ]],
    ) {
        self.points_jacobian_where(data, q, pts, |_| true, pos, jac);
    }

    /// [`Model::points_jacobian`] of the points `wanted(i)` says (the markers a frame measures);
    /// the others' positions and rows are left as they were.
    ///
    /// # Panics
    /// If `pos.len() != pts.len()` or `jac.len() != 3 * pts.len()`.
    pub fn points_jacobian_where(
        &self,
        data: &Data,
        q: &Q,
        pts: &[BodyPoint],
        wanted: impl Fn(usize) -> bool,
        pos: &mut [Point3<f64>],
        jac: &mut [[f64; NQ]],
    ) {
        assert_eq!(pos.len(), pts.len(), "one position per point");
        assert_eq!(jac.len(), 3 * pts.len(), "three Jacobian rows per point");
        for (i, pt) in pts.iter().enumerate() {
            if !wanted(i) {
                continue;
            }
            let p = self.point_position(data, q, pt);
            pos[i] = p;
            let rows = &mut jac[3 * i..3 * i + 3];
            for row in rows.iter_mut() {
                *row = [0.0; NQ];
            }
            let rf = &data.rot[pt.frame];
            for (c, a) in pt.local().iter().enumerate() {
                spread(rows, a, &rf.column(c).into_owned());
            }
            for t in self.chains.of(pt.frame) {
                let d = match t.partial {
                    Partial::Theta => data.rot[t.frame]
                        .column(2)
                        .cross(&(p.coords - data.pose[t.frame].translation.vector)),
                    Partial::Lambda => data.rot[t.frame].column(2).into_owned(),
                    Partial::R => data.rot[t.frame].column(0).into_owned(),
                };
                for c in 0..3 {
                    rows[c][t.q] += t.coef * d[c];
                }
            }
        }
    }

    /// Whole-body centre of mass in world (after [`Model::forward_kinematics`]).
    pub fn center_of_mass(&self, data: &Data) -> Point3<f64> {
        let first_moment = self
            .frames
            .iter()
            .enumerate()
            .fold(Vector3::zeros(), |acc, (j, f)| {
                acc + (data.pose[j].translation.vector + data.rot[j] * f.body.com) * f.body.mass
            });
        Point3::from(first_moment / self.total_mass)
    }
}

#[cfg(test)]
mod tests {
    use crate::{Model, standing};

    #[test]
    fn pose_quaternions_agree_with_rotation_matrices() {
        let model = Model::bip2000();
        let mut data = model.new_data();
        let mut q = standing();
        for (i, v) in q.iter_mut().enumerate().take(21) {
            *v = 0.1 * (i as f64 + 1.0).sin();
        }
        model.forward_kinematics(&mut data, &q);
        for j in 0..model.n_frames() {
            let from_quat = data
                .frame_pose(j)
                .rotation
                .to_rotation_matrix()
                .into_inner();
            assert!(
                (from_quat - data.frame_rotation(j)).norm() < 1e-12,
                "frame {j}"
            );
            assert!((data.frame_pose(j).rotation.norm() - 1.0).abs() < 1e-12);
        }
        // Pelvis origin: (q16, q23 + q24 + q25 + q17, q18).
        let o = data.frame_origin(6);
        assert!((o - nalgebra::Vector3::new(q[15], 0.903 + q[16], q[17])).norm() < 1e-12);
    }
}
