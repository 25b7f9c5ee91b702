//! Calibration of the body dimensions q22..q25 (and optionally of the local offsets of user
//! markers) over a window of frames: one least-squares problem with the dimensions and offsets
//! shared by every frame and one pose (q1..q21) per frame.
//!
//! Solved by a joint Levenberg-Marquardt (Gauss-Newton) iteration, not by alternation: the
//! normal equations have an arrow structure (a 21 × 21 block per frame, coupled only through
//! the shared parameters), so each iteration eliminates the per-frame blocks (Schur
//! complement), solves the small shared system, and back-substitutes the per-frame steps.
//! Alternating poses and dimensions converges slowly because they are strongly coupled (femur
//! length against knee and hip angles). Joint bounds are enforced by projecting the steps;
//! offsets get a weak ridge toward zero so a gauge freedom (a marker offset that the pose can
//! absorb) stays pinned. Runs once, so it may allocate; a live solver can hand it to another
//! thread as a [`CalibrationJob`] so the frame loop does not wait for it.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Point3, SMatrix, SVector, Vector3};

use bip_model::{BodyPoint, Bounds, DIMS_START, Model, NQ, Q};

use crate::angles::{is_rotation, wrap_q};
use crate::config::{SolverConfig, SolverError};

/// Pose unknowns of one frame (q1..q21).
const NP: usize = DIMS_START;
/// A frame enters the window only with at least this many visible markers.
pub const MIN_WINDOW_MARKERS: usize = 7;
/// Weight of the ridge that keeps marker offsets near zero [m² per m²].
const OFFSET_RIDGE: f64 = 1e-4;
const MAX_ITERATIONS: usize = 50;

/// Result of a calibration.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Calibration {
    /// Hip half-width, femur, tibia, ankle height [m].
    pub dims: [f64; 4],
    /// (marker index in the set, offset added to its local position [m, frame axes]).
    pub offsets: Vec<(usize, Vector3<f64>)>,
    pub frames_used: usize,
    pub iterations: usize,
    /// RMS marker residual over the window with the initial and the calibrated parameters [m].
    pub rms_before_m: f64,
    pub rms_m: f64,
}

/// A calibration taken out of the frame loop ([`crate::Solver::defer_calibration`]): run it
/// anywhere, then give what it returns to [`crate::Solver::finish_calibration`].
#[derive(Clone, Debug)]
pub struct CalibrationJob {
    pub(crate) model: Arc<Model>,
    pub(crate) points: Vec<BodyPoint>,
    pub(crate) offset_markers: Vec<usize>,
    pub(crate) window: Window,
    pub(crate) bounds: [Bounds; NQ],
    pub(crate) cfg: SolverConfig,
}

/// What a [`CalibrationJob`] found, and its window (whose buffers go back to the solver).
#[derive(Debug)]
pub struct CalibrationDone {
    pub result: Result<Calibration, SolverError>,
    pub(crate) window: Window,
}

impl CalibrationJob {
    /// Runs [`calibrate`] on the job's window.
    pub fn run(self) -> CalibrationDone {
        let result = calibrate(
            &self.model,
            &self.points,
            &self.offset_markers,
            &self.window,
            &self.bounds,
            &self.cfg,
        );
        CalibrationDone {
            result,
            window: self.window,
        }
    }
}

/// Frames collected for the calibration: observed markers and the poses solved freely.
#[derive(Clone, Debug)]
pub struct Window {
    capacity: usize,
    markers: usize,
    positions: Vec<Point3<f64>>,
    visible: Vec<bool>,
    poses: Vec<Q>,
}

impl Window {
    /// Room for `capacity` frames of `markers` markers (allocated once here).
    pub fn new(capacity: usize, markers: usize) -> Window {
        Window {
            capacity,
            markers,
            positions: Vec::with_capacity(capacity * markers),
            visible: Vec::with_capacity(capacity * markers),
            poses: Vec::with_capacity(capacity),
        }
    }

    /// Adds a frame if it has enough visible markers and there is room.
    pub fn push(&mut self, q: &Q, positions: &[Point3<f64>], visible: &[bool]) {
        if self.is_full() || visible.iter().filter(|v| **v).count() < MIN_WINDOW_MARKERS {
            return;
        }
        self.positions.extend_from_slice(&positions[..self.markers]);
        self.visible.extend_from_slice(&visible[..self.markers]);
        self.poses.push(*q);
    }

    pub fn len(&self) -> usize {
        self.poses.len()
    }

    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    pub fn is_full(&self) -> bool {
        self.poses.len() >= self.capacity
    }

    pub fn clear(&mut self) {
        self.positions.clear();
        self.visible.clear();
        self.poses.clear();
    }

    fn frame(&self, k: usize) -> (&[Point3<f64>], &[bool]) {
        let r = k * self.markers..(k + 1) * self.markers;
        (&self.positions[r.clone()], &self.visible[r])
    }
}

/// Indices of the markers of `points` that are not model tags (user markers, whose offsets can
/// be calibrated).
pub fn user_markers(model: &Model, points: &[BodyPoint]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| !(0..model.n_tags()).any(|t| model.tag_point(t) == points[i]))
        .collect()
}

/// Shared parameters: dimensions, then three offset coordinates per calibrated marker.
struct Shared {
    dims: [f64; 4],
    offsets: Vec<Vector3<f64>>,
}

struct Problem<'a> {
    model: &'a Model,
    base: &'a [BodyPoint],
    offset_markers: &'a [usize],
    window: &'a Window,
}

/// Normal-equation blocks of one frame.
struct FrameBlock {
    u: SMatrix<f64, NP, NP>,
    w: DMatrix<f64>,
    e: SVector<f64, NP>,
}

impl Problem<'_> {
    fn n_shared(&self) -> usize {
        4 + 3 * self.offset_markers.len()
    }

    fn points(&self, shared: &Shared) -> Vec<BodyPoint> {
        let mut pts = self.base.to_vec();
        for (k, &i) in self.offset_markers.iter().enumerate() {
            pts[i] = pts[i].offset_by(shared.offsets[k]);
        }
        pts
    }

    /// Data cost ½Σ|r|², number of residual markers.
    fn cost(&self, poses: &[Q], shared: &Shared) -> (f64, usize) {
        let pts = self.points(shared);
        let mut data = self.model.new_data();
        let (mut cost, mut n) = (0.0, 0);
        for (k, pose) in poses.iter().enumerate() {
            let mut q = *pose;
            q[DIMS_START..].copy_from_slice(&shared.dims);
            self.model.forward_kinematics(&mut data, &q);
            let (obs, vis) = self.window.frame(k);
            for i in 0..pts.len() {
                if vis[i] {
                    cost += (self.model.point_position(&data, &q, &pts[i]) - obs[i]).norm_squared();
                    n += 1;
                }
            }
        }
        (0.5 * cost, n)
    }

    fn objective(&self, poses: &[Q], shared: &Shared) -> f64 {
        let ridge: f64 = shared.offsets.iter().map(|o| o.norm_squared()).sum();
        self.cost(poses, shared).0 + 0.5 * OFFSET_RIDGE * ridge
    }

    /// Per-frame blocks and the shared block V and gradient e_s at the current parameters.
    fn linearise(
        &self,
        poses: &[Q],
        shared: &Shared,
    ) -> (Vec<FrameBlock>, DMatrix<f64>, DVector<f64>) {
        let ns = self.n_shared();
        let pts = self.points(shared);
        let mut data = self.model.new_data();
        let mut pos = vec![Point3::origin(); pts.len()];
        let mut jac = vec![[0.0; NQ]; 3 * pts.len()];
        let mut v = DMatrix::zeros(ns, ns);
        let mut es = DVector::zeros(ns);
        for (k, s) in shared.offsets.iter().enumerate() {
            for c in 0..3 {
                v[(4 + 3 * k + c, 4 + 3 * k + c)] += OFFSET_RIDGE;
                es[4 + 3 * k + c] += OFFSET_RIDGE * s[c];
            }
        }
        let mut blocks = Vec::with_capacity(poses.len());
        let mut b_row = DVector::zeros(ns);
        for (k, pose) in poses.iter().enumerate() {
            let mut q = *pose;
            q[DIMS_START..].copy_from_slice(&shared.dims);
            self.model.forward_kinematics(&mut data, &q);
            self.model
                .points_jacobian(&data, &q, &pts, &mut pos, &mut jac);
            let (obs, vis) = self.window.frame(k);
            let mut block = FrameBlock {
                u: SMatrix::zeros(),
                w: DMatrix::zeros(NP, ns),
                e: SVector::zeros(),
            };
            for i in 0..pts.len() {
                if !vis[i] {
                    continue;
                }
                let r = pos[i] - obs[i];
                let offset_slot = self.offset_markers.iter().position(|&m| m == i);
                let rot = data.frame_rotation(pts[i].frame);
                for c in 0..3 {
                    let row = &jac[3 * i + c];
                    let a = SVector::<f64, NP>::from_fn(|j, _| row[j]);
                    b_row.fill(0.0);
                    for d in 0..4 {
                        b_row[d] = row[DIMS_START + d];
                    }
                    if let Some(slot) = offset_slot {
                        for d in 0..3 {
                            b_row[4 + 3 * slot + d] = rot[(c, d)];
                        }
                    }
                    block.u += a * a.transpose();
                    block.e += a * r[c];
                    for j in 0..NP {
                        if a[j] != 0.0 {
                            for s in 0..ns {
                                block.w[(j, s)] += a[j] * b_row[s];
                            }
                        }
                    }
                    v += &b_row * b_row.transpose();
                    es += &b_row * r[c];
                }
            }
            blocks.push(block);
        }
        (blocks, v, es)
    }

    /// The damped joint step: per-frame pose steps and the shared step.
    fn step(
        &self,
        blocks: &[FrameBlock],
        v: &DMatrix<f64>,
        es: &DVector<f64>,
        mu: f64,
    ) -> Option<(Vec<SVector<f64, NP>>, DVector<f64>)> {
        let ns = self.n_shared();
        let mut s = v.clone();
        for i in 0..ns {
            s[(i, i)] += mu * (v[(i, i)] + 1e-9) + 1e-12;
        }
        let mut rhs = -es.clone();
        let mut solved = Vec::with_capacity(blocks.len());
        for b in blocks {
            let mut u = b.u;
            for i in 0..NP {
                u[(i, i)] += mu * (b.u[(i, i)] + 1e-9) + 1e-12;
            }
            let chol = u.cholesky()?;
            let mut yw = DMatrix::zeros(NP, ns);
            for col in 0..ns {
                let c = SVector::<f64, NP>::from_fn(|j, _| b.w[(j, col)]);
                yw.set_column(col, &DVector::from_column_slice(chol.solve(&c).as_slice()));
            }
            let ye = chol.solve(&b.e);
            s -= b.w.transpose() * &yw;
            rhs += b.w.transpose() * DVector::from_column_slice(ye.as_slice());
            solved.push((yw, ye));
        }
        let ds = s.cholesky()?.solve(&rhs);
        let dx = solved
            .iter()
            .map(|(yw, ye)| {
                let back = yw * &ds;
                SVector::<f64, NP>::from_fn(|j, _| -(ye[j] + back[j]))
            })
            .collect();
        Some((dx, ds))
    }
}

/// Fits the body dimensions (and the offsets of `offset_markers`) on `window`.
pub fn calibrate(
    model: &Model,
    points: &[BodyPoint],
    offset_markers: &[usize],
    window: &Window,
    bounds: &[Bounds; NQ],
    cfg: &SolverConfig,
) -> Result<Calibration, SolverError> {
    let needed = 1;
    if window.len() < needed {
        return Err(SolverError::NotEnoughFrames {
            needed,
            min_markers: MIN_WINDOW_MARKERS.max(cfg.min_markers),
            got: window.len(),
        });
    }
    let problem = Problem {
        model,
        base: points,
        offset_markers,
        window,
    };
    let mut poses: Vec<Q> = window.poses.clone();
    let mut dims = [0.0; 4];
    for p in &poses {
        for d in 0..4 {
            dims[d] += p[DIMS_START + d] / poses.len() as f64;
        }
    }
    for d in 0..4 {
        dims[d] = bounds[DIMS_START + d].clamp(dims[d]);
    }
    let mut shared = Shared {
        dims,
        offsets: vec![Vector3::zeros(); offset_markers.len()],
    };
    let (cost0, n_res) = problem.cost(&poses, &shared);
    let mut objective = problem.objective(&poses, &shared);
    let mut mu = 1e-3;
    let mut iterations = 0;
    let mut done = false;
    while !done && iterations < MAX_ITERATIONS {
        iterations += 1;
        let (blocks, v, es) = problem.linearise(&poses, &shared);
        let mut accepted = false;
        while mu < 1e10 {
            let Some((dx, ds)) = problem.step(&blocks, &v, &es, mu) else {
                mu *= 10.0;
                continue;
            };
            let trial_poses: Vec<Q> = poses
                .iter()
                .zip(&dx)
                .map(|(p, d)| {
                    let mut q = *p;
                    for j in 0..NP {
                        q[j] += d[j];
                        if !is_rotation(j) {
                            q[j] = bounds[j].clamp(q[j]);
                        }
                    }
                    wrap_q(&mut q);
                    q
                })
                .collect();
            let mut trial = Shared {
                dims: shared.dims,
                offsets: shared.offsets.clone(),
            };
            for d in 0..4 {
                trial.dims[d] = bounds[DIMS_START + d].clamp(trial.dims[d] + ds[d]);
            }
            for (k, o) in trial.offsets.iter_mut().enumerate() {
                *o += Vector3::new(ds[4 + 3 * k], ds[5 + 3 * k], ds[6 + 3 * k]);
            }
            let trial_objective = problem.objective(&trial_poses, &trial);
            let step_norm = ds
                .amax()
                .max(dx.iter().map(|d| d.amax()).fold(0.0, f64::max));
            if trial_objective <= objective {
                let decrease = objective - trial_objective;
                poses = trial_poses;
                shared = trial;
                objective = trial_objective;
                mu = (mu / 3.0).max(1e-12);
                accepted = true;
                done = step_norm < 1e-10 || decrease <= 1e-14 * objective.max(1e-30);
                break;
            }
            mu *= 4.0;
        }
        if !accepted {
            break;
        }
    }
    let (cost, _) = problem.cost(&poses, &shared);
    let n = n_res.max(1) as f64;
    Ok(Calibration {
        dims: shared.dims,
        offsets: offset_markers.iter().copied().zip(shared.offsets).collect(),
        frames_used: window.len(),
        iterations,
        rms_before_m: (2.0 * cost0 / n).sqrt(),
        rms_m: (2.0 * cost / n).sqrt(),
    })
}
