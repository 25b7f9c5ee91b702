//! Calibration of the body dimensions q22..q25 (and optionally of the local offsets of user
//! markers) over a window of frames: one least-squares problem with the dimensions and offsets
//! shared by every frame and one pose (q1..q21) per frame.
//!
//! Solved by a joint Levenberg-Marquardt (Gauss-Newton) iteration, not by alternation: the
//! normal equations have an arrow structure (a 21 × 21 block per frame, coupled only through
//! the shared parameters), so each iteration eliminates the per-frame blocks (Schur
//! complement), solves the small shared system, and back-substitutes the per-frame steps.
//! Alternating poses and dimensions converges slowly because they are strongly coupled (femur
//! length against knee and hip angles). Joint bounds are enforced by projecting the steps.
//! Markers are weighted by their set weight. Priors keep the fit plausible where the markers
//! cannot decide: each offset is pulled toward zero with the weight (σ/placement_sd)², σ =
//! [`RESIDUAL_SD_M`] the expected skin-marker residual, so a bony landmark (1 cm) moves less
//! than a cluster marker (4 cm) and a gauge freedom (an offset the pose or a dimension can
//! absorb) stays pinned; the dimensions are held weakly toward an adult's ([`DIMS_PRIOR`]). With
//! [`Problem::held_dims`] the dimensions are not unknowns at all (a calibrated subject's, when
//! only some markers are placed again: [`crate::layout`]): the shared parameters are the
//! offsets alone, the dimensions stay exactly as given and their reported deviation is zero. The
//! result says how well it is determined: the posterior standard deviation of each dimension
//! and the condition number of the shared normal matrix, each marker's residual, and warnings
//! (poorly determined, at a bound, implausible proportions, large residuals) that make it
//! untrusted. Runs once, so it may allocate; a live solver can hand it to another thread as a
//! [`CalibrationJob`] so the frame loop does not wait for it.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Point3, SMatrix, SVector, Vector3};

use bip_model::{BodyPoint, Bounds, DIMS_START, Model, NQ, Q};

use crate::angles::{is_rotation, wrap_q};
use crate::config::{SolverConfig, SolverError};
use crate::foot_flat::{Levelled, level_feet};

/// Pose unknowns of one frame (q1..q21).
const NP: usize = DIMS_START;
/// A frame enters the window only with at least this many visible markers.
pub const MIN_WINDOW_MARKERS: usize = 7;
/// Expected residual of a skin marker after calibration [m]: scales the priors.
pub const RESIDUAL_SD_M: f64 = 0.005;
/// Prior of the dimensions (value, standard deviation) [m]: a 1.80 m adult (HuMAnS human36:
/// hip half-width 0.090, femur 0.437, tibia 0.449; ankle height 0.08 with shoes), loosely.
pub const DIMS_PRIOR: [(f64, f64); 4] = [(0.09, 0.02), (0.43, 0.05), (0.43, 0.05), (0.08, 0.02)];
/// Weight of that prior [m² of squared residual per squared standard deviation]: weak, so it
/// only holds a dimension the markers leave undetermined and biases a determined one by far
/// less than the noise (below 1e-11 m on noise-free data).
pub const DIMS_PRIOR_WEIGHT: f64 = 1e-10;
/// Tibia / femur ratios outside this range are not a person's.
pub const TIBIA_FEMUR_RATIO: (f64, f64) = (0.75, 1.25);
/// A dimension whose posterior standard deviation exceeds this [m] is poorly determined.
pub const DIM_SD_WARNING_M: f64 = 0.01;
/// A calibration RMS residual above this [m] is not trusted.
pub const RMS_WARNING_M: f64 = 0.02;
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
    /// RMS residual of each marker of the set over the window [m] (`None`: never seen).
    pub marker_rms_m: Vec<Option<f64>>,
    /// Posterior standard deviation of each dimension [m] (residual variance × the inverse of
    /// the reduced normal matrix; the priors included).
    pub dims_sd_m: [f64; 4],
    /// Condition number of the reduced normal matrix of the shared parameters.
    pub condition: f64,
    /// Why the calibration should not be trusted (empty: trusted).
    pub warnings: Vec<String>,
    /// Feet whose calibrated markers were turned to put the sole level at mid-stance
    /// ([`crate::foot_flat`]; the residuals above are those of the fit before).
    pub feet_levelled: Vec<Levelled>,
}

impl Calibration {
    /// No warning was raised.
    pub fn trusted(&self) -> bool {
        self.warnings.is_empty()
    }
}

/// A calibration taken out of the frame loop ([`crate::Solver::defer_calibration`]): run it
/// anywhere, then give what it returns to [`crate::Solver::finish_calibration`].
#[derive(Clone, Debug)]
pub struct CalibrationJob {
    pub(crate) model: Arc<Model>,
    pub(crate) points: Vec<BodyPoint>,
    /// Fit weight and placement standard deviation of every marker.
    pub(crate) weights: Vec<f64>,
    pub(crate) placement_sd: Vec<f64>,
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
        let problem = Problem {
            model: &self.model,
            base: &self.points,
            weights: &self.weights,
            offset_ridge: self
                .offset_markers
                .iter()
                .map(|&i| (RESIDUAL_SD_M / self.placement_sd[i]).powi(2))
                .collect(),
            offset_markers: &self.offset_markers,
            held_dims: None,
            window: &self.window,
        };
        let result = calibrate(&problem, &self.bounds, &self.cfg);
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

/// Shared parameters: dimensions (unknowns unless held), then three offset coordinates per
/// calibrated marker.
struct Shared {
    dims: [f64; 4],
    offsets: Vec<Vector3<f64>>,
}

/// A calibration problem: the markers, their weights and priors, and the window.
pub struct Problem<'a> {
    pub model: &'a Model,
    /// Body points before calibration, in set order.
    pub base: &'a [BodyPoint],
    /// Fit weight of each marker.
    pub weights: &'a [f64],
    /// Markers whose offsets are calibrated, and the prior weight of each.
    pub offset_markers: &'a [usize],
    pub offset_ridge: Vec<f64>,
    /// `Some`: the dimensions are held at these values (no unknowns, no prior); `None`: fitted.
    pub held_dims: Option<[f64; 4]>,
    pub window: &'a Window,
}

/// Normal-equation blocks of one frame.
struct FrameBlock {
    u: SMatrix<f64, NP, NP>,
    w: DMatrix<f64>,
    e: SVector<f64, NP>,
}

impl Problem<'_> {
    /// Dimensions among the shared unknowns (0 when held, else 4): the first offset's index.
    fn n_dims(&self) -> usize {
        if self.held_dims.is_some() { 0 } else { 4 }
    }

    fn n_shared(&self) -> usize {
        self.n_dims() + 3 * self.offset_markers.len()
    }

    fn points(&self, shared: &Shared) -> Vec<BodyPoint> {
        let mut pts = self.base.to_vec();
        for (k, &i) in self.offset_markers.iter().enumerate() {
            pts[i] = pts[i].offset_by(shared.offsets[k]);
        }
        pts
    }

    /// Weighted data cost ½Σw|r|², and per marker the sum of |r|² and the count.
    fn cost(&self, poses: &[Q], shared: &Shared) -> (f64, Vec<(f64, usize)>) {
        let pts = self.points(shared);
        let mut data = self.model.new_data();
        let mut cost = 0.0;
        let mut per = vec![(0.0, 0usize); pts.len()];
        for (k, pose) in poses.iter().enumerate() {
            let mut q = *pose;
            q[DIMS_START..].copy_from_slice(&shared.dims);
            self.model.forward_kinematics(&mut data, &q);
            let (obs, vis) = self.window.frame(k);
            for i in 0..pts.len() {
                if vis[i] {
                    let d2 =
                        (self.model.point_position(&data, &q, &pts[i]) - obs[i]).norm_squared();
                    cost += self.weights[i] * d2;
                    per[i].0 += d2;
                    per[i].1 += 1;
                }
            }
        }
        (0.5 * cost, per)
    }

    fn objective(&self, poses: &[Q], shared: &Shared) -> f64 {
        let ridge: f64 = shared
            .offsets
            .iter()
            .zip(&self.offset_ridge)
            .map(|(o, w)| w * o.norm_squared())
            .sum();
        let dims: f64 = (0..self.n_dims())
            .map(|d| ((shared.dims[d] - DIMS_PRIOR[d].0) / DIMS_PRIOR[d].1).powi(2))
            .sum();
        self.cost(poses, shared).0 + 0.5 * (ridge + DIMS_PRIOR_WEIGHT * dims)
    }

    /// Per-frame blocks and the shared block V and gradient e_s at the current parameters.
    fn linearise(
        &self,
        poses: &[Q],
        shared: &Shared,
    ) -> (Vec<FrameBlock>, DMatrix<f64>, DVector<f64>) {
        let (nd, ns) = (self.n_dims(), self.n_shared());
        let pts = self.points(shared);
        let mut data = self.model.new_data();
        let mut pos = vec![Point3::origin(); pts.len()];
        let mut jac = vec![[0.0; NQ]; 3 * pts.len()];
        let mut v = DMatrix::zeros(ns, ns);
        let mut es = DVector::zeros(ns);
        for (k, s) in shared.offsets.iter().enumerate() {
            for c in 0..3 {
                v[(nd + 3 * k + c, nd + 3 * k + c)] += self.offset_ridge[k];
                es[nd + 3 * k + c] += self.offset_ridge[k] * s[c];
            }
        }
        for d in 0..nd {
            let w = DIMS_PRIOR_WEIGHT / DIMS_PRIOR[d].1.powi(2);
            v[(d, d)] += w;
            es[d] += w * (shared.dims[d] - DIMS_PRIOR[d].0);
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
                let sw = self.weights[i].sqrt();
                let r = (pos[i] - obs[i]) * sw;
                let offset_slot = self.offset_markers.iter().position(|&m| m == i);
                let rot = data.frame_rotation(pts[i].frame);
                for c in 0..3 {
                    let row = &jac[3 * i + c];
                    let a = SVector::<f64, NP>::from_fn(|j, _| sw * row[j]);
                    b_row.fill(0.0);
                    for d in 0..nd {
                        b_row[d] = sw * row[DIMS_START + d];
                    }
                    if let Some(slot) = offset_slot {
                        for d in 0..3 {
                            b_row[nd + 3 * slot + d] = sw * rot[(c, d)];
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
        let (s, rhs, solved) = self.reduce(blocks, v, es, mu)?;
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

    /// The shared system with the per-frame blocks eliminated (Schur complement S, its right
    /// side, and per frame U⁻¹W and U⁻¹e for the back-substitution), damped by `mu`.
    #[allow(clippy::type_complexity)]
    fn reduce(
        &self,
        blocks: &[FrameBlock],
        v: &DMatrix<f64>,
        es: &DVector<f64>,
        mu: f64,
    ) -> Option<(
        DMatrix<f64>,
        DVector<f64>,
        Vec<(DMatrix<f64>, SVector<f64, NP>)>,
    )> {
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
        Some((s, rhs, solved))
    }
}

/// Fits the body dimensions (unless held) and the offsets of the problem's offset markers on
/// its window.
pub fn calibrate(
    problem: &Problem,
    bounds: &[Bounds; NQ],
    cfg: &SolverConfig,
) -> Result<Calibration, SolverError> {
    let window = problem.window;
    let offset_markers = problem.offset_markers;
    let needed = 1;
    if window.len() < needed {
        return Err(SolverError::NotEnoughFrames {
            needed,
            min_markers: MIN_WINDOW_MARKERS.max(cfg.min_markers),
            got: window.len(),
        });
    }
    let mut poses: Vec<Q> = window.poses.clone();
    let dims = problem.held_dims.unwrap_or_else(|| {
        std::array::from_fn(|d| {
            let n = poses.len() as f64;
            bounds[DIMS_START + d].clamp(poses.iter().map(|p| p[DIMS_START + d] / n).sum())
        })
    });
    let mut shared = Shared {
        dims,
        offsets: vec![Vector3::zeros(); offset_markers.len()],
    };
    let rms_of = |per: &[(f64, usize)]| {
        let (sum, n) = per.iter().fold((0.0, 0), |(s, n), p| (s + p.0, n + p.1));
        (sum / n.max(1) as f64).sqrt()
    };
    let rms_before_m = rms_of(&problem.cost(&poses, &shared).1);
    let mut iterations = fit(problem, bounds, &mut poses, &mut shared);
    let feet_levelled = if cfg.foot_flat {
        level_feet(
            problem.model,
            problem.base,
            offset_markers,
            &mut shared.offsets,
            &poses,
            &shared.dims,
        )
    } else {
        Vec::new()
    };
    if !feet_levelled.is_empty() {
        iterations += refit_around_feet(problem, bounds, &feet_levelled, &mut poses, &mut shared);
    }
    let (cost, per) = problem.cost(&poses, &shared);
    let rms_m = rms_of(&per);
    let marker_rms_m = per
        .iter()
        .map(|&(sum, n)| (n > 0).then(|| (sum / n as f64).sqrt()))
        .collect();
    // Posterior spread: residual variance per degree of freedom times diag(S⁻¹).
    let (blocks, v, es) = problem.linearise(&poses, &shared);
    let rows: usize = 3 * per.iter().map(|p| p.1).sum::<usize>();
    let unknowns = NP * poses.len() + problem.n_shared();
    let variance = 2.0 * cost / rows.saturating_sub(unknowns).max(1) as f64;
    let (dims_sd_m, condition) = match problem.reduce(&blocks, &v, &es, 0.0) {
        Some((s, _, _)) => {
            let eig = s.clone().symmetric_eigenvalues();
            let (lo, hi) = eig.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
                (lo.min(e), hi.max(e))
            });
            let inv = s.try_inverse().unwrap_or_else(|| DMatrix::zeros(0, 0));
            let sd = std::array::from_fn(|d| {
                if problem.held_dims.is_some() {
                    0.0
                } else if inv.nrows() > d {
                    (variance.max(RESIDUAL_SD_M.powi(2)) * inv[(d, d)].max(0.0)).sqrt()
                } else {
                    f64::INFINITY
                }
            });
            (sd, if lo > 0.0 { hi / lo } else { f64::INFINITY })
        }
        None => ([f64::INFINITY; 4], f64::INFINITY),
    };
    let warnings = plausibility(
        problem
            .held_dims
            .is_none()
            .then_some((&shared.dims, &dims_sd_m, bounds)),
        rms_m,
    );
    Ok(Calibration {
        dims: shared.dims,
        offsets: offset_markers.iter().copied().zip(shared.offsets).collect(),
        frames_used: window.len(),
        iterations,
        rms_before_m,
        rms_m,
        marker_rms_m,
        dims_sd_m,
        condition,
        warnings,
        feet_levelled,
    })
}

/// Levenberg-Marquardt on `problem` from `poses` and `shared`; returns the iterations taken.
fn fit(problem: &Problem, bounds: &[Bounds; NQ], poses: &mut Vec<Q>, shared: &mut Shared) -> usize {
    let mut objective = problem.objective(poses, shared);
    let mut mu = 1e-3;
    let mut iterations = 0;
    let mut done = false;
    while !done && iterations < MAX_ITERATIONS {
        iterations += 1;
        let (blocks, v, es) = problem.linearise(poses, shared);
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
            let nd = problem.n_dims();
            for d in 0..nd {
                trial.dims[d] = bounds[DIMS_START + d].clamp(trial.dims[d] + ds[d]);
            }
            for (k, o) in trial.offsets.iter_mut().enumerate() {
                *o += Vector3::from_fn(|c, _| ds[nd + 3 * k + c]);
            }
            let trial_objective = problem.objective(&trial_poses, &trial);
            let step_norm = ds
                .amax()
                .max(dx.iter().map(|d| d.amax()).fold(0.0, f64::max));
            if trial_objective <= objective {
                let decrease = objective - trial_objective;
                *poses = trial_poses;
                *shared = trial;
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
    iterations
}

/// After [`level_feet`]: the levelled feet's markers held where they now are, the poses, the
/// dimensions and the other offsets fitted again around them; returns the iterations taken.
fn refit_around_feet(
    problem: &Problem,
    bounds: &[Bounds; NQ],
    levelled: &[Levelled],
    poses: &mut Vec<Q>,
    shared: &mut Shared,
) -> usize {
    let held = |k: usize| {
        let frame = problem.base[problem.offset_markers[k]].frame;
        levelled.iter().any(|l| l.frame == frame)
    };
    let mut base = problem.base.to_vec();
    let mut free = Vec::new();
    for (k, &i) in problem.offset_markers.iter().enumerate() {
        if held(k) {
            base[i] = base[i].offset_by(shared.offsets[k]);
        } else {
            free.push(k);
        }
    }
    let markers: Vec<usize> = free.iter().map(|&k| problem.offset_markers[k]).collect();
    let around = Problem {
        model: problem.model,
        base: &base,
        weights: problem.weights,
        offset_markers: &markers,
        offset_ridge: free.iter().map(|&k| problem.offset_ridge[k]).collect(),
        held_dims: problem.held_dims,
        window: problem.window,
    };
    let mut rest = Shared {
        dims: shared.dims,
        offsets: free.iter().map(|&k| shared.offsets[k]).collect(),
    };
    let iterations = fit(&around, bounds, poses, &mut rest);
    shared.dims = rest.dims;
    for (j, &k) in free.iter().enumerate() {
        shared.offsets[k] = rest.offsets[j];
    }
    iterations
}

/// What makes a calibration untrustworthy: (`fitted`: the dimensions, their deviations and
/// bounds, when they were unknowns) dimensions poorly determined, stopped at a bound, or in
/// proportions no person has; markers not fitted.
fn plausibility(fitted: Option<(&[f64; 4], &[f64; 4], &[Bounds; NQ])>, rms_m: f64) -> Vec<String> {
    const NAMES: [&str; 4] = ["hip half-width", "femur", "tibia", "ankle height"];
    let mut w = Vec::new();
    if let Some((dims, sd, bounds)) = fitted {
        for d in 0..4 {
            if !(sd[d] <= DIM_SD_WARNING_M) {
                w.push(format!(
                    "{} poorly determined (±{:.1} mm)",
                    NAMES[d],
                    sd[d] * 1e3
                ));
            }
            let b = bounds[DIMS_START + d];
            if dims[d] <= b.lo + 1e-6 || dims[d] >= b.hi - 1e-6 {
                w.push(format!("{} at its bound ({:.3} m)", NAMES[d], dims[d]));
            }
        }
        let ratio = dims[2] / dims[1];
        if !(TIBIA_FEMUR_RATIO.0..=TIBIA_FEMUR_RATIO.1).contains(&ratio) {
            w.push(format!(
                "tibia {:.3} m with femur {:.3} m is not a person's proportion",
                dims[2], dims[1]
            ));
        }
    }
    if rms_m > RMS_WARNING_M {
        w.push(format!("markers fitted to {:.1} mm RMS only", rms_m * 1e3));
    }
    w
}
