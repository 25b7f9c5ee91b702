//! The per-frame posture solver: labelled markers in, q ∈ R^25 and a report out.
//!
//! For each frame: map the frame's labels to the marker set (once per label list), drop
//! occluded and non-finite markers, predict from the history (constant acceleration; on a cold
//! start, standing placed rigidly onto the markers), then run the bounded Gauss-Newton
//! iteration. The observability of the solution (rank of J, smallest singular values,
//! unobserved directions) is analysed on every frame. Unobserved directions get a damped prior
//! (weight `prior_weight`, only along those directions) on the next frame, and on this one too
//! when they appear (the frame is then solved again from the prediction with the prior). Its
//! target comes from motion matching ([`crate::history`]): the prediction moved along the
//! unobserved directions toward the recent fully observed posture whose observed angles best
//! match it (in a cyclic motion such as walking, the same phase one cycle earlier). Without a
//! good enough match (no cycle in the history yet) the target is the prediction for the pelvis
//! translation and the last fully observed posture for the angles: anchoring the angles there
//! keeps them from creeping while the null space turns with the motion, and the prediction's
//! velocity along those directions decays. With too few
//! markers the frame holds the prediction. In `Calibrated` mode the first frames fill a window,
//! the body dimensions are fitted once on it ([`crate::calibration`]) and held fixed
//! afterwards.
//!
//! Marker noise makes some observed directions hardly better than unobserved ones: hiding a
//! toe or a knee leaves the foot or the leg a second configuration (its mirror through a fold
//! of the marker map) that fits the visible markers almost as well, and near the fold 1 mm of
//! noise is enough to jump to it. So on warm frames with some marker missing, every direction
//! whose singular value σ is within a few λ of zero is also damped toward the prior's target
//! ([`crate::observability`]), and the unobserved ones are held with at least the weight λ²:
//! λ = σ̂ / `target_std`, σ̂ the marker noise estimated from the residuals of the frames solved
//! with every marker (Σr² over the 3m − n degrees of freedom of the fit, averaged over
//! [`NOISE_TIME_S`]; restarted after the calibration), so the damping is that of a Gaussian
//! prior of standard deviation `target_std` around the target, and vanishes with noise-free
//! markers. Along damped directions the target is the motion matched posture as for
//! unobserved ones, or else the prediction.
//!
//! Real markers fail: a swapped or ghost marker stands out by its residual. After a fit, the
//! marker whose residual exceeds `outlier_threshold_m` and three times the RMS of the others is
//! dropped and the fit goes on from where it stands (up to `max_outliers` markers); a marker
//! dropped on one frame starts the next one dropped and is taken back as soon as the solution
//! without it lies within the threshold of it, so a persistent outlier costs no extra solve.
//! Once the dimensions are fixed, a marker whose distances to the other measured markers of its
//! segment match the calibrated layout (`rigidity_tolerance_m`) is never dropped, and comes back
//! at once if it was: it moves with its segment, so a large residual means the fit misplaces the
//! segment (one poorly observed by the other markers), and without it the test above is
//! circular (the segment, then held by the prior, never comes back within the threshold).
//! Markers are weighted by their set weight. A warm fit that a joint limit stops with every
//! residual within the threshold and their RMS within half of it is kept
//! (`BOUND_BLOCKED`: the subject goes beyond BIP's range). A warm solve that still does not fit (not converged, or a
//! residual above the threshold) is tried once more from the rigidly aligned standing posture
//! and the better fit kept (`RESTARTED`; the next frame is predicted at rest from it, the jump
//! to it being no velocity); a frame that fits neither way is flagged and does not become the
//! state the next frame is predicted from. The restart runs in workspaces of its own, so a
//! futile one leaves the warm fit in place; after one, the next frames whose warm fit is alike
//! skip it (up to [`FUTILE_RESTART_FRAMES`]), and a frame held mostly by the prior
//! ([`FEW_MARKER_NULL`] unobserved directions) whose markers fit is neither restarted nor run
//! for more than [`FEW_MARKER_ITERATIONS`] iterations; nor is a warm fit that ran out of
//! iterations with its markers fitted (slow, not wrong). A fit whose residual RMS exceeds
//! [`DAMPING_YIELD`] times the noise goes on with the damping released
//! ([`Solver::yield_damping`]), and a marker off its segment's calibrated layout is an outlier
//! from `off_layout_outlier_m`. The analysis of a fit is the one made
//! at its start or on an earlier frame while it holds ([`crate::observability::Kept`]). The residual of each marker of the last
//! frame is kept ([`Solver::marker_residuals`]). After the warm-up, `solve` allocates nothing.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Point3, SMatrix, SVector};

use bip_model::MarkerFrame;
use bip_model::{
    BodyPoint, Bounds, DIMS_START, Data, Joint, MarkerSet, Model, NOMINAL_DIMS, NQ, Q, standing,
    with_dims,
};

use crate::angles::{PELVIS_ROTATIONS, difference, is_rotation, wrap_q};
use crate::calibration::{Calibration, CalibrationDone, CalibrationJob, Window, user_markers};
use crate::cold_start::align_pelvis;
use crate::config::{DimensionMode, SolverConfig, SolverError};
use crate::gauss_newton::{GaussNewton, Observations, Outcome, Prior, Settings};
use crate::history::History;
use crate::observability::{Analysis, Kept, Observability};
use crate::prediction::{Predictor, Start};
use crate::report::{Posture, PostureFlags, SolveReport};

/// A fit whose residual RMS exceeds this many times the estimated marker noise releases its
/// damping ([`Solver::yield_damping`]).
pub const DAMPING_YIELD: f64 = 3.0;
/// Time constant of the running estimate of the marker noise [s].
pub const NOISE_TIME_S: f64 = 0.5;

/// Whether a recorded marker position is a measurement: finite, and not exactly the lab origin.
/// Some writers (Vicon's, e.g. `c3d.org/sample23/Vicon_analysis.c3d`) store a missing marker
/// as (0, 0, 0) with a valid residual word instead of a negative one; a real marker is never at
/// the origin to the last bit in all three coordinates.
pub fn is_measured(p: &Point3<f64>) -> bool {
    p.coords.iter().all(|v| v.is_finite()) && p.coords != nalgebra::Vector3::zeros()
}

/// Frames on which a restart is skipped after one that found no better fit, before the next
/// is tried (see [`Solver::solve`]).
pub const FUTILE_RESTART_FRAMES: u32 = 10;
/// A warm fit is "like" the one whose restart was futile when its residual RMS is within this
/// factor of it.
const FUTILE_RESTART_RMS: f64 = 1.1;

/// A frame with this many unobserved directions or more is mostly held by the prior: its fit
/// runs at most [`FEW_MARKER_ITERATIONS`] iterations, and it is not restarted when its markers
/// are fitted (`Solver::markers_fitted`: only the prior's slow directions keep it from
/// converging: a cold start has the same prior and no better fit of the markers to find).
pub const FEW_MARKER_NULL: u32 = 8;
pub const FEW_MARKER_ITERATIONS: usize = 6;

/// The state a restart works in: swapped with the solver's own while it runs, so that a
/// restart that does not fit better leaves the warm fit's linearisation, analysis and prior in
/// place (no third solve to restore them).
#[derive(Clone, Debug)]
struct RestartState {
    gn: Box<GaussNewton>,
    observability: Box<Observability>,
    kept: Kept,
    prior: SMatrix<f64, NQ, NQ>,
    prior_directions: u32,
    damped_directions: u32,
    target: Q,
    target_of: Option<Q>,
    matched: bool,
}

/// A restart that fitted no better than the warm fit: its warm residual RMS, whether that fit
/// had converged, and the frames it has been skipped on since.
#[derive(Clone, Copy, Debug)]
struct FutileRestart {
    rms: f64,
    converged: bool,
    skipped: u32,
}

/// Where the body dimensions stand.
#[derive(Clone, Debug)]
enum Dims {
    /// Estimated on every frame.
    Free,
    /// Calibrated mode, filling the window.
    Collecting(Window),
    /// Calibrated mode, the full window out as a [`CalibrationJob`]: estimated on every frame
    /// meanwhile.
    Pending,
    /// Calibrated and held fixed.
    Fixed,
}

/// The posture solver of one marker stream. See the crate documentation for an example.
#[derive(Clone, Debug)]
pub struct Solver {
    model: Arc<Model>,
    set: MarkerSet,
    points: Vec<BodyPoint>,
    cfg: SolverConfig,
    bounds: [Bounds; NQ],
    /// Labels of the last frame and, for each set marker, its index in such a frame.
    labels: Option<Arc<[String]>>,
    frame_index: Vec<Option<usize>>,
    labels_ok: bool,
    positions: Vec<Point3<f64>>,
    visible: Vec<bool>,
    /// Markers with a position on this frame (visible, or dropped as outliers).
    measured: Vec<bool>,
    last_visible: Vec<bool>,
    /// Fit weight of each marker (the set's weights).
    weights: Vec<f64>,
    /// Residual of each marker on the last frame [m]; NaN when not used (hidden or dropped).
    residuals: Vec<f64>,
    /// Markers dropped as outliers on the last frame.
    dropped: Vec<bool>,
    /// Markers of this frame kept dropped from the last one (until they fit again).
    carried: Vec<bool>,
    /// Pairs of markers on the same segment.
    pairs: Vec<(usize, usize)>,
    /// Markers of this frame that move rigidly with the other measured markers of their
    /// segment (never outliers).
    rigid: Vec<bool>,
    /// Per marker, its pairs within and beyond the rigidity tolerance on this frame.
    pair_counts: Vec<(u32, u32)>,
    /// Boxed, as the analysis below: a restart swaps them with its own.
    gn: Box<GaussNewton>,
    /// Model workspace of the cold-start alignment.
    cold_data: Data,
    observability: Box<Observability>,
    /// The last analysis, used again on the next frames while it holds.
    kept: Kept,
    /// Prior weight matrix (held weight × projector onto the unobserved directions, plus the
    /// damping of the weakly observed ones) and the number of unobserved directions.
    prior: SMatrix<f64, NQ, NQ>,
    prior_directions: u32,
    /// Weakly observed directions damped on this frame (their weights are in `prior`).
    damped_directions: u32,
    /// Running estimate of the marker noise variance [m²] and the time of its last update.
    noise: Option<(f64, f64)>,
    /// Last posture solved with every direction observed: the target of the prior along the
    /// unobserved joint and rotation directions (anchoring them there, rather than to the
    /// prediction, keeps them from creeping while the null space turns with the motion).
    anchor: Option<Q>,
    /// Recent fully observed postures, searched for the prior's target (motion matching).
    history: History,
    /// Whether the prior's target of this frame came from the history.
    matched: bool,
    /// Target of the prior on this frame, and the prediction it was made for (`None` after
    /// the prior changed).
    target: Q,
    target_of: Option<Q>,
    predictor: Predictor,
    dims_value: [f64; 4],
    dims: Dims,
    calibration: Option<Calibration>,
    /// Hand the calibration out as a job instead of running it in `solve`.
    defer_calibration: bool,
    job: Option<CalibrationJob>,
    /// A calibration was applied: the next report to pass the calibration step says so.
    announce_calibration: bool,
    /// Workspaces of a restart.
    restart: Box<RestartState>,
    /// The last restart found no better fit (cleared by a frame that fits, a cold start or a
    /// new occlusion pattern).
    futile: Option<FutileRestart>,
}

impl Solver {
    /// A solver for `set` on `model`.
    ///
    /// # Panics
    /// If `cfg` is invalid (see [`SolverConfig::validate`]; [`Solver::try_new`] returns the
    /// error instead).
    pub fn new(model: Arc<Model>, set: MarkerSet, cfg: SolverConfig) -> Solver {
        match Self::try_new(model, set, cfg) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        }
    }

    /// A solver for `set` on `model`, or the reason the configuration is invalid.
    pub fn try_new(
        model: Arc<Model>,
        set: MarkerSet,
        cfg: SolverConfig,
    ) -> Result<Solver, SolverError> {
        cfg.validate()?;
        let n = set.len();
        let weights = set.weights().to_vec();
        let mut bounds = *model.limits(cfg.limits);
        for (i, b) in bounds.iter_mut().enumerate() {
            if is_rotation(i) {
                *b = Bounds::FREE;
            }
        }
        let dims = match cfg.dims {
            DimensionMode::Free => Dims::Free,
            DimensionMode::Calibrated { window_frames } => {
                Dims::Collecting(Window::new(window_frames, n))
            }
        };
        let points = set.points();
        let pairs: Vec<(usize, usize)> = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .filter(|&(i, j)| points[i].frame == points[j].frame)
            .collect();
        let mut angles = [false; NQ];
        for k in 0..model.n_frames() {
            if let Joint::Revolute { q, .. } = model.frame(k).joint() {
                angles[q] = true;
            }
        }
        Ok(Solver {
            history: History::new(cfg.history_s, cfg.history_step_s, angles),
            matched: false,
            gn: Box::new(GaussNewton::new(&model, n)),
            restart: Box::new(RestartState {
                gn: Box::new(GaussNewton::new(&model, n)),
                observability: Box::new(Observability::new()),
                kept: Kept::new(n),
                prior: SMatrix::zeros(),
                prior_directions: 0,
                damped_directions: 0,
                target: [0.0; NQ],
                target_of: None,
                matched: false,
            }),
            futile: None,
            cold_data: model.new_data(),
            points: set.points().to_vec(),
            model,
            set,
            cfg,
            bounds,
            labels: None,
            frame_index: vec![None; n],
            labels_ok: false,
            positions: vec![Point3::origin(); n],
            visible: vec![false; n],
            measured: vec![false; n],
            last_visible: vec![false; n],
            weights,
            residuals: vec![f64::NAN; n],
            dropped: vec![false; n],
            carried: vec![false; n],
            pairs,
            rigid: vec![false; n],
            pair_counts: vec![(0, 0); n],
            observability: Box::new(Observability::new()),
            kept: Kept::new(n),
            prior: SMatrix::zeros(),
            prior_directions: 0,
            damped_directions: 0,
            noise: None,
            anchor: None,
            target: [0.0; NQ],
            target_of: None,
            predictor: Predictor::new(),
            dims_value: NOMINAL_DIMS,
            dims,
            calibration: None,
            defer_calibration: false,
            job: None,
            announce_calibration: false,
        })
    }

    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    pub fn marker_set(&self) -> &MarkerSet {
        &self.set
    }

    pub fn config(&self) -> &SolverConfig {
        &self.cfg
    }

    /// The body points in use (user markers moved by their calibrated offsets).
    pub fn points(&self) -> &[BodyPoint] {
        &self.points
    }

    /// The result of the calibration of body dimensions, once it has run.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// The current body dimensions q22..q25 (nominal until estimated).
    pub fn dims(&self) -> [f64; 4] {
        self.dims_value
    }

    /// Residual of each set marker on the last solved frame [m], in set order; NaN for markers
    /// not used (hidden, or dropped as outliers: [`Solver::dropped_outliers`]).
    pub fn marker_residuals(&self) -> &[f64] {
        &self.residuals
    }

    /// Which set markers were dropped as outliers on the last solved frame.
    pub fn dropped_outliers(&self) -> &[bool] {
        &self.dropped
    }

    /// Checks that frames with these labels can be solved (every required marker present).
    pub fn check_labels(&self, labels: &[String]) -> Result<(), SolverError> {
        self.set
            .resolve(labels)
            .map(|_| ())
            .map_err(|e| SolverError::Labels {
                set: self.set.name().to_string(),
                reason: e.to_string(),
            })
    }

    /// Applies a calibration (its offsets and dimensions, held fixed from now on), e.g. one run
    /// by [`crate::calibrate_frames`] on a window chosen over a whole recording.
    pub fn apply_calibration(&mut self, c: Calibration) {
        for &(i, offset) in &c.offsets {
            if i < self.points.len() {
                self.points[i] = self.points[i].offset_by(offset);
            }
        }
        self.fix_dims(c.dims);
        self.calibration = Some(c);
        self.announce_calibration = true;
    }

    /// Holds the body dimensions at `dims` from now on (a calibrated subject): no calibration
    /// window is collected.
    pub fn fix_dims(&mut self, dims: [f64; 4]) {
        self.dims_value = dims;
        self.predictor.set_dims(&dims);
        // The residuals so far measured the model before calibration, not the noise.
        self.noise = None;
        self.dims = Dims::Fixed;
    }

    /// Forgets the motion history: the next frame starts cold (the calibration is kept).
    pub fn reset(&mut self) {
        self.predictor.reset();
        self.prior_directions = 0;
        self.damped_directions = 0;
        self.anchor = None;
        self.history.clear();
        self.last_visible.fill(false);
        self.dropped.fill(false);
        self.futile = None;
        self.kept.forget();
    }

    /// Solves the posture of one frame. Never fails and never returns NaN: problems are in
    /// the report's flags.
    pub fn solve(&mut self, frame: &MarkerFrame) -> Posture {
        let started = Instant::now();
        let mut flags = PostureFlags::default();
        self.map_labels(&frame.labels);
        if !self.labels_ok {
            flags.insert(PostureFlags::LABEL_MISMATCH);
        }
        let n_visible = self.gather(frame, &mut flags);

        let mut pred = with_dims(&standing(), self.dims_value);
        let cold = self
            .predictor
            .predict(frame.time, self.cfg.max_gap_s, &mut pred)
            == Start::Cold;
        if cold {
            flags.insert(PostureFlags::COLD_START);
            self.prior_directions = 0;
            self.damped_directions = 0;
            align_pelvis(
                &self.model,
                &mut self.cold_data,
                &self.points,
                &self.positions,
                &self.visible,
                &mut pred,
            );
        }
        for i in 0..NQ {
            if !is_rotation(i) {
                pred[i] = self.bounds[i].clamp(pred[i]);
            }
        }
        let free = self.free_mask();
        // Damping only on warm frames with markers missing (never toward a cold start's guess;
        // with every marker the set observes the body well and the residuals measure the noise).
        let complete = n_visible == self.points.len();
        let lambda = match self.noise {
            Some((variance, _)) if !cold && !complete => variance.sqrt() / self.cfg.target_std,
            _ => 0.0,
        };
        if !self.labels_ok || n_visible < self.cfg.min_markers {
            flags.insert(PostureFlags::HELD_PREDICTION | PostureFlags::NOT_CONVERGED);
            self.predictor.hold(frame.time, self.cfg.velocity_decay_s);
            self.residuals.fill(f64::NAN);
            self.dropped.fill(false);
            let report = SolveReport {
                markers_used: n_visible as u32,
                unknowns: free.iter().filter(|f| **f).count() as u32,
                flags,
                solve_time_us: started.elapsed().as_secs_f64() * 1e6,
                ..SolveReport::default()
            };
            return Posture { q: pred, report };
        }

        // A marker dropped as an outlier on the last frame starts this one dropped (a swapped,
        // ghost or badly placed marker usually stays so for a while) and is taken back once the
        // solution without it fits it again: no solve is spent rediscovering it every frame.
        // One that moves rigidly with the other markers of its segment comes back at once.
        self.check_rigidity();
        let mut outliers = 0u32;
        for i in 0..self.points.len() {
            let keep_dropped = !cold
                && self.dropped[i]
                && !self.rigid[i]
                && self.visible[i]
                && n_visible - (outliers as usize) > self.cfg.min_markers;
            self.dropped[i] = keep_dropped;
            self.carried[i] = keep_dropped;
            if keep_dropped {
                self.visible[i] = false;
                outliers += 1;
            }
        }
        if cold || self.visible != self.last_visible {
            self.futile = None;
            self.analyse_at(&pred, &free, lambda);
        }
        let mut q = pred;
        let mut outcome = self.fit(&pred, &free, &mut q);
        // Outliers: a marker whose residual stands out is dropped, one kept dropped that now
        // fits is taken back, and the fit goes on from where it is (a few iterations); the
        // observability analysis comes once, at the end.
        let mut changes = 0usize;
        while changes < 2 * self.cfg.max_outliers.max(1) {
            let back = (0..self.points.len()).find(|&i| self.carried[i] && self.fits_again(i));
            let change = match back {
                Some(i) => {
                    self.visible[i] = true;
                    self.dropped[i] = false;
                    self.carried[i] = false;
                    outliers -= 1;
                    true
                }
                None if (outliers as usize) < self.cfg.max_outliers
                    && n_visible - (outliers as usize) > self.cfg.min_markers =>
                {
                    match self.outlier() {
                        Some(worst) => {
                            self.visible[worst] = false;
                            self.dropped[worst] = true;
                            outliers += 1;
                            true
                        }
                        None => false,
                    }
                }
                None => false,
            };
            if !change {
                break;
            }
            changes += 1;
            let first = outcome.iterations;
            outcome = self.fit(&pred, &free, &mut q);
            outcome.iterations += first;
        }
        let (mut outcome, mut analysis) = self.settle(&pred, &free, lambda, &pred, &mut q, outcome);
        if !cold {
            outcome = self.yield_damping(&pred, &free, lambda, &mut q, outcome);
        }
        if outliers > 0 {
            flags.insert(PostureFlags::OUTLIERS_DROPPED);
        }
        if !cold && outcome.bound_blocked && self.markers_fitted(&outcome) {
            // Warm, fitted (every residual within the outlier threshold, their RMS within half
            // of it), and a joint limit stops the fit: the subject goes beyond BIP's range (a
            // human knee or ankle past the robot's), not a wrong minimum (those come from cold
            // starts). Kept, and flagged BOUND_BLOCKED.
            outcome.converged = true;
        }
        if !cold
            && !self.fits(&outcome)
            && (!self.markers_fitted(&outcome)
                || (analysis.null_directions < FEW_MARKER_NULL
                    && (outcome.iterations as usize) < self.cfg.max_iterations))
            && !self.skip_restart(&outcome)
        {
            // Try once from scratch: standing, placed rigidly onto the markers, in the restart
            // workspaces (the warm fit's stay as they are). Not for a warm fit that ran out of
            // iterations with its markers fitted: it is slow (a flat valley, e.g. before the
            // noise is known and the damping holds the weak directions), not wrong, and a
            // restart would run as long for the same fit.
            let mut restart = with_dims(&standing(), self.dims_value);
            align_pelvis(
                &self.model,
                &mut self.cold_data,
                &self.points,
                &self.positions,
                &self.visible,
                &mut restart,
            );
            self.swap_restart_state();
            let mut q2 = restart;
            let (o2, a2) = self.solve_visible(&restart, &free, lambda, &mut q2);
            if self.fits(&o2) || o2.residual_rms_m < outcome.residual_rms_m {
                flags.insert(PostureFlags::RESTARTED);
                self.futile = None;
                outcome = Outcome {
                    iterations: outcome.iterations + o2.iterations,
                    ..o2
                };
                analysis = a2;
                q = q2;
            } else {
                // Back to the warm solution, its prior and linearisation; the next frames whose
                // warm fit is like this one skip the restart for a while.
                self.swap_restart_state();
                outcome.iterations += o2.iterations;
                self.futile = Some(FutileRestart {
                    rms: outcome.residual_rms_m,
                    converged: outcome.converged,
                    skipped: 0,
                });
            }
        }
        if self.fits(&outcome) {
            self.futile = None;
        }
        self.store_residuals();
        let good = self.fits(&outcome);

        self.fill_flags(&outcome, &analysis, &mut flags);
        let unobserved = (self.prior_directions > 0).then_some(self.observability.projector());
        if good && flags.contains(PostureFlags::RESTARTED) {
            // Not a continuation of the motion so far: the next frame starts from here.
            self.predictor.restart(frame.time, &q);
        } else if good || cold {
            self.predictor
                .update(frame.time, &q, unobserved, self.cfg.velocity_decay_s);
        } else {
            // Not a state to predict from: the next frame starts from the last good one.
            self.predictor.hold(frame.time, self.cfg.velocity_decay_s);
        }
        if self.prior_directions == 0 && good {
            self.anchor = Some(q);
            self.history.push(frame.time, &q);
        }
        if good && complete && outliers == 0 {
            self.update_noise(frame.time, &outcome, &analysis);
        }
        if self.matched {
            flags.insert(PostureFlags::MOTION_MATCHED);
        }
        self.collect_for_calibration(&q, &mut flags);

        let report = SolveReport {
            iterations: outcome.iterations,
            converged: outcome.converged,
            residual_rms_m: outcome.residual_rms_m,
            residual_max_m: outcome.residual_max_m,
            markers_used: outcome.markers_used,
            rank: analysis.rank,
            unknowns: analysis.unknowns,
            smallest_singular: analysis.smallest_singular,
            null_dofs: analysis.null_dofs,
            null_directions: analysis.null_directions,
            damped_directions: analysis.damped_directions,
            outliers,
            flags,
            solve_time_us: started.elapsed().as_secs_f64() * 1e6,
        };
        Posture { q, report }
    }

    /// Fits `q` (from its value, on `pred`'s prior target) to the visible markers: the
    /// observability analysis and prior before (a restart can change what is observed) and
    /// after ([`Solver::settle`]).
    fn solve_visible(
        &mut self,
        pred: &Q,
        free: &[bool; NQ],
        lambda: f64,
        q: &mut Q,
    ) -> (Outcome, Analysis) {
        let start = *q;
        self.analyse_at(&start, free, lambda);
        let outcome = self.fit(pred, free, q);
        self.settle(pred, free, lambda, &start, q, outcome)
    }

    /// The damping holds weakly observed directions near the prior's target against marker
    /// noise; a fit whose residual RMS exceeds [`DAMPING_YIELD`] times the noise σ̂ says the
    /// target is wrong, not the markers (a few markers as the subject leaves the volume, the
    /// target an old posture): the fit goes on from where it is with the damping released,
    /// the unobserved directions still held, and is kept if it fits better. The damped prior
    /// is restored for the next frame.
    fn yield_damping(
        &mut self,
        pred: &Q,
        free: &[bool; NQ],
        lambda: f64,
        q: &mut Q,
        outcome: Outcome,
    ) -> Outcome {
        let noise = lambda * self.cfg.target_std;
        if self.damped_directions == 0 || outcome.residual_rms_m <= DAMPING_YIELD * noise {
            return outcome;
        }
        let damped = self.prior;
        self.prior = self.held_prior(lambda);
        let mut q2 = *q;
        let o2 = self.fit(pred, free, &mut q2);
        self.prior = damped;
        let iterations = outcome.iterations + o2.iterations;
        if o2.residual_rms_m < outcome.residual_rms_m {
            *q = q2;
            Outcome { iterations, ..o2 }
        } else {
            Outcome {
                iterations,
                ..outcome
            }
        }
    }

    /// Whether the restart of a warm fit that does not fit (`warm`) is skipped: the last
    /// restart, on a frame with the same markers, found no better fit, its warm fit was like
    /// this one (same convergence, a residual RMS within [`FUTILE_RESTART_RMS`]), and fewer than
    /// [`FUTILE_RESTART_FRAMES`] frames have skipped it since. The frame keeps the warm fit and
    /// stays unfitted (not a state to predict from), as after a futile restart.
    fn skip_restart(&mut self, warm: &Outcome) -> bool {
        let Some(f) = &mut self.futile else {
            return false;
        };
        let like = f.converged == warm.converged
            && warm.residual_rms_m <= FUTILE_RESTART_RMS * f.rms
            && f.skipped < FUTILE_RESTART_FRAMES;
        if like {
            f.skipped += 1;
        }
        like
    }

    /// Swaps the solver's fit workspaces, analysis and prior with the restart's.
    fn swap_restart_state(&mut self) {
        let r = &mut *self.restart;
        std::mem::swap(&mut self.gn, &mut r.gn);
        std::mem::swap(&mut self.observability, &mut r.observability);
        std::mem::swap(&mut self.kept, &mut r.kept);
        std::mem::swap(&mut self.prior, &mut r.prior);
        std::mem::swap(&mut self.prior_directions, &mut r.prior_directions);
        std::mem::swap(&mut self.damped_directions, &mut r.damped_directions);
        std::mem::swap(&mut self.target, &mut r.target);
        std::mem::swap(&mut self.target_of, &mut r.target_of);
        std::mem::swap(&mut self.matched, &mut r.matched);
    }

    /// The observability analysis at `q`, from scratch, and its prior; kept, so that a fit
    /// that ends near `q` uses it again ([`Solver::analysis_of`]).
    fn analyse_at(&mut self, q: &Q, free: &[bool; NQ], lambda: f64) {
        let obs = Observations {
            points: &self.points,
            positions: &self.positions,
            visible: &self.visible,
            measured: &self.measured,
            weights: &self.weights,
        };
        let normal = self.gn.normal_matrix_at(&self.model, q, &obs, free);
        let a = self.observability.analyse(normal, free, &self.cfg, lambda);
        self.kept.keep(a, q, &self.visible, free, lambda);
        self.set_prior(&a, lambda);
    }

    /// After a fit (`outcome`, from `start` to `q`): the observability analysis of the
    /// solution and the prior of the next solves; solves again from `start` when the solution
    /// sees other unobserved directions than the start did.
    fn settle(
        &mut self,
        pred: &Q,
        free: &[bool; NQ],
        lambda: f64,
        start: &Q,
        q: &mut Q,
        mut outcome: Outcome,
    ) -> (Outcome, Analysis) {
        self.last_visible.copy_from_slice(&self.visible);
        let mut analysis = self.analysis_of(q, free, lambda);
        if analysis.null_directions != self.prior_directions {
            self.set_prior(&analysis, lambda);
            let first = outcome.iterations;
            *q = *start;
            outcome = self.fit(pred, free, q);
            outcome.iterations += first;
            analysis = self.analysis_of(q, free, lambda);
        }
        self.set_prior(&analysis, lambda);
        (outcome, analysis)
    }

    /// The observability analysis of the last fit (at `q`): the kept one while it holds, else
    /// a new one on the fit's normal matrix, kept.
    fn analysis_of(&mut self, q: &Q, free: &[bool; NQ], lambda: f64) -> Analysis {
        if let Some(a) = self.kept.get(q, &self.visible, free, lambda) {
            return a;
        }
        let a = self
            .observability
            .analyse(self.gn.normal_matrix(), free, &self.cfg, lambda);
        self.kept.keep(a, q, &self.visible, free, lambda);
        a
    }

    /// Whether a solve fits its markers, converged or not: every residual within the outlier
    /// threshold and their RMS within half of it.
    fn markers_fitted(&self, o: &Outcome) -> bool {
        o.residual_max_m <= self.cfg.outlier_threshold_m
            && o.residual_rms_m <= 0.5 * self.cfg.outlier_threshold_m
    }

    /// Whether a solve fits: converged, every residual within the outlier threshold.
    fn fits(&self, o: &Outcome) -> bool {
        o.converged && o.residual_max_m <= self.cfg.outlier_threshold_m
    }

    /// Whether marker `i`, kept dropped from the last frame, lies within its outlier threshold
    /// ([`Solver::outlier_threshold`], the one that dropped it) of the solution found without
    /// it (an absolute test only: a marker just above it stays out rather than flipping in and
    /// out from frame to frame; taken back at the general threshold, a marker off its layout
    /// was dropped again within the frame, three fits instead of one).
    fn fits_again(&self, i: usize) -> bool {
        self.gn.marker_residual(i, &self.positions[i]) <= self.outlier_threshold(i)
    }

    /// The residual beyond which marker `i` may be an outlier: lower for a marker off the
    /// calibrated layout of its segment (its distance to a mate beyond the rigidity
    /// tolerance), which is not where its segment is.
    fn outlier_threshold(&self, i: usize) -> f64 {
        if self.pair_counts[i].1 > 0 {
            self.cfg.off_layout_outlier_m
        } else {
            self.cfg.outlier_threshold_m
        }
    }

    /// The visible marker whose residual (at the last linearisation) exceeds the outlier
    /// threshold and three times the RMS of the other visible markers' residuals.
    fn outlier(&self) -> Option<usize> {
        let (mut worst, mut worst_r, mut sum2, mut n) = (None, 0.0, 0.0, 0usize);
        for i in 0..self.points.len() {
            if self.visible[i] {
                let r = self.gn.marker_residual(i, &self.positions[i]);
                sum2 += r * r;
                n += 1;
                if r > worst_r {
                    worst_r = r;
                    worst = Some(i);
                }
            }
        }
        if n < 2 || worst.is_none_or(|i| worst_r <= self.outlier_threshold(i)) {
            return None;
        }
        let others = ((sum2 - worst_r * worst_r).max(0.0) / (n - 1) as f64).sqrt();
        // A marker that moves rigidly with the rest of its segment is where that segment is:
        // its residual says the fit misplaces the segment (a poorly observed one), not that the
        // marker is wrong.
        worst.filter(|&i| worst_r > 3.0 * others && !self.rigid[i])
    }

    /// Sets [`Solver::rigid`] on the calibrated layout (dimensions fixed): a measured marker
    /// whose distance to each other measured marker of its segment, one at least, is that of
    /// their body points within `rigidity_tolerance_m`. Allocation-free.
    fn check_rigidity(&mut self) {
        self.rigid.fill(false);
        if !matches!(self.dims, Dims::Fixed) {
            return;
        }
        self.pair_counts.fill((0, 0));
        let q = with_dims(&standing(), self.dims_value);
        for &(i, j) in &self.pairs {
            if !self.visible[i] || !self.visible[j] {
                continue;
            }
            let layout = (self.points[i].local_at(&q) - self.points[j].local_at(&q)).norm();
            let d = ((self.positions[i] - self.positions[j]).norm() - layout).abs();
            for m in [i, j] {
                let c = &mut self.pair_counts[m];
                if d <= self.cfg.rigidity_tolerance_m {
                    c.0 += 1;
                } else {
                    c.1 += 1;
                }
            }
        }
        for (r, &(within, beyond)) in self.rigid.iter_mut().zip(&self.pair_counts) {
            *r = within > 0 && beyond == 0;
        }
    }

    /// Keeps the residual of each used marker of the last linearisation (NaN for the others).
    fn store_residuals(&mut self) {
        for i in 0..self.points.len() {
            self.residuals[i] = if self.visible[i] {
                self.gn.marker_residual(i, &self.positions[i])
            } else {
                f64::NAN
            };
        }
    }

    /// Which unknowns are estimated on this frame.
    fn free_mask(&self) -> [bool; NQ] {
        let mut free = [true; NQ];
        if matches!(self.dims, Dims::Fixed) {
            free[DIMS_START..].fill(false);
        }
        free
    }

    fn map_labels(&mut self, labels: &Arc<[String]>) {
        if let Some(known) = &self.labels
            && (Arc::ptr_eq(known, labels) || known[..] == labels[..])
        {
            return;
        }
        self.labels = Some(labels.clone());
        self.frame_index.fill(None);
        match self.set.resolve(labels) {
            Ok(map) => {
                for (k, m) in map.iter().enumerate() {
                    if let Some(i) = *m {
                        self.frame_index[i] = Some(k);
                    }
                }
                self.labels_ok = true;
            }
            Err(_) => self.labels_ok = false,
        }
    }

    /// Copies the visible, measured markers of `frame` ([`is_measured`]) into the set-ordered
    /// buffers.
    fn gather(&mut self, frame: &MarkerFrame, flags: &mut PostureFlags) -> usize {
        let mut n = 0;
        for i in 0..self.points.len() {
            let p = self.frame_index[i].and_then(|k| frame.markers.get(k).copied().flatten());
            self.visible[i] = false;
            if let Some(p) = p {
                if is_measured(&p) {
                    self.positions[i] = p;
                    self.visible[i] = true;
                    n += 1;
                } else if !p.coords.iter().all(|v| v.is_finite()) {
                    flags.insert(PostureFlags::NON_FINITE_INPUT);
                }
            }
        }
        self.measured.copy_from_slice(&self.visible);
        n
    }

    /// The prior of the next solves from analysis `a` at damping scale `lambda`: unobserved
    /// directions get `prior_weight`, or the damping of a direction of zero singular value
    /// (λ²) when that is larger, the weakly observed ones their damping.
    fn set_prior(&mut self, a: &Analysis, lambda: f64) {
        self.target_of = None;
        self.prior_directions = a.null_directions;
        self.damped_directions = a.damped_directions;
        if a.null_directions + a.damped_directions > 0 {
            self.prior = self.held_prior(lambda) + self.observability.damping();
        }
    }

    /// The prior along the unobserved directions of the last analysis: weight `prior_weight`,
    /// at least λ².
    fn held_prior(&self, lambda: f64) -> SMatrix<f64, NQ, NQ> {
        self.observability.projector() * self.cfg.prior_weight.max(lambda * lambda)
    }

    /// Updates the running estimate of the marker noise with the residuals of a solved frame:
    /// Σr² over the degrees of freedom of the fit (3 per marker, less the observed unknowns).
    fn update_noise(&mut self, t: f64, outcome: &Outcome, a: &Analysis) {
        let dof = residual_dof(
            outcome.markers_used as usize,
            a.unknowns as usize,
            a.null_directions as usize,
        );
        if dof == 0 || !t.is_finite() {
            return;
        }
        let sum2 = outcome.residual_rms_m.powi(2) * outcome.markers_used as f64;
        let sample = sum2 / dof as f64;
        if !sample.is_finite() {
            return;
        }
        self.noise = Some(match self.noise {
            Some((variance, last)) => {
                let keep = (-(t - last).abs() / NOISE_TIME_S).exp();
                (keep * variance + (1.0 - keep) * sample, t)
            }
            None => (sample, t),
        });
    }

    /// The prior's target for prediction `pred` with `held` directions held (unobserved and
    /// damped): `pred` moved along them toward the motion matched posture, or toward the anchor
    /// along the unobserved ones.
    fn prior_target(&mut self, pred: &Q, held: usize) {
        self.target = *pred;
        self.matched = held > 0
            && self
                .history
                .matched_target(
                    pred,
                    self.observability.null_basis(),
                    held,
                    self.cfg.match_tolerance_rad,
                    &mut self.target,
                )
                .is_some();
        if !self.matched
            && self.prior_directions > 0
            && let Some(anchor) = &self.anchor
        {
            // Along the unobserved directions only (the damped ones keep the prediction).
            let d = difference(anchor, pred);
            let mut angles = SVector::<f64, NQ>::zeros();
            for i in (0..15).chain(PELVIS_ROTATIONS) {
                angles[i] = d[i];
            }
            let moved = self.observability.projector() * angles;
            for i in 0..NQ {
                self.target[i] += moved[i];
            }
            wrap_q(&mut self.target);
        }
    }

    fn fit(&mut self, pred: &Q, free: &[bool; NQ], q: &mut Q) -> Outcome {
        // The prior's target, once per prediction and prior (the fits of one frame share it).
        let held = (self.prior_directions + self.damped_directions) as usize;
        if self.target_of != Some(*pred) {
            self.target_of = Some(*pred);
            self.prior_target(pred, held);
        }
        let obs = Observations {
            points: &self.points,
            positions: &self.positions,
            visible: &self.visible,
            measured: &self.measured,
            weights: &self.weights,
        };
        let prior = Prior {
            weight: &self.prior,
            target: &self.target,
        };
        let settings = Settings {
            free,
            bounds: &self.bounds,
            max_iterations: if self.prior_directions >= FEW_MARKER_NULL {
                self.cfg.max_iterations.min(FEW_MARKER_ITERATIONS)
            } else {
                self.cfg.max_iterations
            },
            tolerance_m: self.cfg.tolerance_m,
            step_tolerance: self.cfg.step_tolerance,
            decrease_tolerance: self.cfg.decrease_tolerance,
            step_fraction: self.cfg.step_fraction,
            residual_dof: residual_dof(
                self.visible.iter().filter(|v| **v).count(),
                free.iter().filter(|f| **f).count(),
                self.prior_directions as usize,
            ),
        };
        let prior = (held > 0).then_some(&prior);
        let outcome = self.gn.solve(&self.model, &obs, prior, &settings, q);
        if !q.iter().all(|v| v.is_finite()) {
            // Cannot happen with finite inputs; never hand out a NaN posture.
            *q = *pred;
            return Outcome {
                converged: false,
                ..outcome
            };
        }
        outcome
    }

    fn fill_flags(&self, outcome: &Outcome, analysis: &Analysis, flags: &mut PostureFlags) {
        if !outcome.converged {
            flags.insert(PostureFlags::NOT_CONVERGED);
        }
        if outcome.at_limit {
            flags.insert(PostureFlags::AT_LIMIT);
        }
        if outcome.bound_blocked {
            flags.insert(PostureFlags::BOUND_BLOCKED);
        }
        if analysis.rank < analysis.unknowns {
            flags.insert(PostureFlags::RANK_DEFICIENT);
        }
        if analysis.null_directions > 0 {
            flags.insert(PostureFlags::PRIOR_APPLIED);
        }
    }

    /// In `Calibrated` mode: stores the frame in the window and, once it is full, fits the
    /// body dimensions (and user-marker offsets) and holds them fixed from then on. The frame on
    /// which the calibrated dimensions take over is flagged `CALIBRATED`.
    fn collect_for_calibration(&mut self, q: &Q, flags: &mut PostureFlags) {
        self.fill_calibration_window(q, flags);
        if std::mem::take(&mut self.announce_calibration) {
            flags.insert(PostureFlags::CALIBRATED);
        }
    }

    /// Adds the frame to the window; a full window becomes a [`CalibrationJob`], run here or
    /// handed out ([`Solver::defer_calibration`]).
    fn fill_calibration_window(&mut self, q: &Q, flags: &mut PostureFlags) {
        let Dims::Collecting(window) = &mut self.dims else {
            return;
        };
        flags.insert(PostureFlags::CALIBRATING);
        window.push(q, &self.positions, &self.visible);
        if !window.is_full() {
            return;
        }
        let Dims::Collecting(window) = std::mem::replace(&mut self.dims, Dims::Pending) else {
            unreachable!("matched above");
        };
        let job = CalibrationJob {
            offset_markers: if self.cfg.calibrate_offsets {
                user_markers(&self.model, &self.points)
            } else {
                Vec::new()
            },
            model: self.model.clone(),
            points: self.points.clone(),
            weights: self.weights.clone(),
            placement_sd: (0..self.set.len())
                .map(|i| self.set.placement_sd(i))
                .collect(),
            window,
            bounds: self.bounds,
            cfg: self.cfg.clone(),
        };
        if self.defer_calibration {
            self.job = Some(job);
        } else {
            self.finish_calibration(job.run());
        }
    }

    /// In `Calibrated` mode, whether the calibration waits to be taken with
    /// [`Solver::take_calibration_job`] (a live loop runs it on another thread and keeps
    /// solving with estimated dimensions meanwhile) instead of running inside the `solve` whose
    /// frame fills the window, which then takes as long as the calibration.
    pub fn defer_calibration(&mut self, defer: bool) {
        self.defer_calibration = defer;
    }

    /// The calibration to run, once a deferred window is full.
    pub fn take_calibration_job(&mut self) -> Option<CalibrationJob> {
        self.job.take()
    }

    /// Applies a calibration's outcome; true if the dimensions are now calibrated. Without a
    /// usable calibration (too few good frames) the window starts filling again.
    pub fn finish_calibration(&mut self, done: CalibrationDone) -> bool {
        match done.result {
            Ok(c) => {
                self.apply_calibration(c);
                true
            }
            Err(_) => {
                let mut window = done.window;
                window.clear();
                self.dims = Dims::Collecting(window);
                false
            }
        }
    }
}

/// Degrees of freedom `markers` leave to their residual: three rows each, less the `unknowns`
/// not `unobserved` (those the prior holds instead); 0 when they do not outnumber them.
fn residual_dof(markers: usize, unknowns: usize, unobserved: usize) -> usize {
    (3 * markers).saturating_sub(unknowns.saturating_sub(unobserved))
}
