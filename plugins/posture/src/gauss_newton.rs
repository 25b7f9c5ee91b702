//! The bounded Gauss-Newton iteration of the report (Part II §3.2.2) for one frame.
//!
//! Each iteration linearises the marker positions T(q) and solves the bounded quadratic
//! subproblem on the step δ:
//!
//! min ½ δᵀ(JᵀJ + W + μD)δ + (Jᵀ(T(q) − T_obs) + W(q − q_prior))ᵀδ,  lo − q ≤ δ ≤ hi − q,
//!
//! where only the rows of visible markers enter J, each marker's rows weighted by its weight
//! (the marker set's weight times the robust weight of the frame), W is the optional prior (along unobserved
//! directions), μD a Levenberg-Marquardt damping (zero while steps succeed, so the method is pure
//! Gauss-Newton near the solution), and unknowns that are not estimated have δ = 0. A step is
//! kept only if it lowers the cost; otherwise μ grows and the subproblem is solved again. Pelvis
//! rotations have no bounds and are wrapped. All buffers are sized once: no allocation.
//!
//! The iteration stops when the residual vanishes, the step is negligible, the next step would
//! lower the cost by less than `decrease_tolerance` of it or would move the solution by less than
//! [`SIGNIFICANT_STEP`] of its uncertainty (squared, in standard deviations that the residual
//! variance per degree of freedom gives: a flat valley of few markers, where the model promises
//! decreases of 0.1 % that the next step then misses), or an accepted undamped step moved no
//! marker by more than `step_fraction` of the residual RMS (on real markers, whose residual
//! never vanishes, this last one saves the iteration that would only find the step small), or
//! an accepted step, undamped or nearly, lowered the cost by less than [`STALL_FRACTION`] of it
//! (a flat valley of few markers, where steps of several degrees move the markers by tenths of
//! a millimetre and the fit would otherwise run out of iterations: the residual RMS changes by
//! under 0.005 % a step).
//!
//! A solve that stops with some unknown at a bound and the markers not fitted to the tolerance
//! is checked once more: if the Gauss-Newton step without bounds would lower the cost by more
//! than [`BLOCKED_FRACTION`] of it, the bounds stop the fit, not its convergence (a minimum of
//! the bounded problem, typically the wrong one a cold start falls into: a foot or a knee
//! flipped against its limit with millimetres of residual). Such a solve is reported
//! `bound_blocked` and not converged.

use nalgebra::{Point3, SMatrix, SVector};

use bip_model::{BodyPoint, Bounds, Data, Model, NQ, Q};

use crate::angles::{difference, is_rotation, wrap_q};
use crate::qp::BoxQp;

/// The observations of one frame, in marker-set order.
pub struct Observations<'a> {
    pub points: &'a [BodyPoint],
    pub positions: &'a [Point3<f64>],
    pub visible: &'a [bool],
    /// Markers with a position on this frame: the visible ones and those dropped as outliers
    /// (their residual is still looked at); only these are linearised.
    pub measured: &'a [bool],
    /// Weight of each marker's squared residual in the cost (positive).
    pub weights: &'a [f64],
}

/// Optional quadratic prior ½ (q − target)ᵀ W (q − target).
pub struct Prior<'a> {
    pub weight: &'a SMatrix<f64, NQ, NQ>,
    pub target: &'a Q,
}

/// Limits and stopping rules of a solve.
pub struct Settings<'a> {
    /// Unknowns that are estimated; the others keep their value.
    pub free: &'a [bool; NQ],
    pub bounds: &'a [Bounds; NQ],
    pub max_iterations: usize,
    pub tolerance_m: f64,
    pub step_tolerance: f64,
    /// Converged when an undamped step would lower the cost by less than this fraction.
    pub decrease_tolerance: f64,
    /// Converged after an undamped step that moved no marker by more than this fraction of
    /// the residual RMS after it.
    pub step_fraction: f64,
    /// Degrees of freedom the markers leave to the residual (3 per marker less the observed
    /// unknowns; 0: unknown): the residual's variance per degree of freedom is the scale of
    /// [`SIGNIFICANT_STEP`].
    pub residual_dof: usize,
}

/// What a solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outcome {
    pub iterations: u32,
    pub converged: bool,
    pub residual_rms_m: f64,
    pub residual_max_m: f64,
    pub markers_used: u32,
    /// Some bounded unknown ends at one of its bounds.
    pub at_limit: bool,
    /// The bounds block a significant decrease of the cost (then `converged` is false).
    pub bound_blocked: bool,
}

/// Linearisation of T(q) at one q: the model workspace, positions and Jacobian (computed only
/// when asked for: a rejected step, or the last of a fit, needs none).
#[derive(Clone, Debug)]
struct Linearisation {
    data: Data,
    q: Q,
    pos: Vec<Point3<f64>>,
    jac: Vec<[f64; NQ]>,
    /// `jac` is that of `q`.
    linearised: bool,
    cost: f64,
    /// The markers' part of `cost` (the prior's left out).
    marker_cost: f64,
}

impl Linearisation {
    fn new(model: &Model, n: usize) -> Self {
        Linearisation {
            data: model.new_data(),
            q: [0.0; NQ],
            pos: vec![Point3::origin(); n],
            jac: vec![[0.0; NQ]; 3 * n],
            linearised: false,
            cost: 0.0,
            marker_cost: 0.0,
        }
    }

    /// The measured markers' positions and the cost at `q`.
    fn evaluate(&mut self, model: &Model, q: &Q, obs: &Observations, prior: Option<&Prior>) {
        model.forward_kinematics(&mut self.data, q);
        self.q = *q;
        self.linearised = false;
        let mut cost = 0.0;
        for i in 0..obs.points.len() {
            if obs.measured[i] {
                self.pos[i] = model.point_position(&self.data, q, &obs.points[i]);
            }
            if obs.visible[i] {
                cost += obs.weights[i] * (self.pos[i] - obs.positions[i]).norm_squared();
            }
        }
        self.marker_cost = 0.5 * cost;
        if let Some(p) = prior {
            let d = SVector::<f64, NQ>::from(difference(q, p.target));
            cost += d.dot(&(p.weight * d));
        }
        self.cost = 0.5 * cost;
    }

    /// The Jacobian of the measured markers at the evaluated `q`.
    fn linearise(&mut self, model: &Model, obs: &Observations) {
        if self.linearised {
            return;
        }
        model.points_jacobian_where(
            &self.data,
            &self.q,
            obs.points,
            |i| obs.measured[i],
            &mut self.pos,
            &mut self.jac,
        );
        self.linearised = true;
    }
}

/// Workspace of the Gauss-Newton solver for a marker set of a given size.
#[derive(Clone, Debug)]
pub struct GaussNewton {
    current: Linearisation,
    trial: Linearisation,
    qp: BoxQp<NQ>,
    normal: SMatrix<f64, NQ, NQ>,
    /// Row-major lower triangle of JᵀJ while it is summed.
    accumulator: [[f64; NQ]; NQ],
    /// Jᵀ W (T(q) − T_obs) over the free unknowns, at the linearisation of `normal`.
    marker_gradient: SVector<f64, NQ>,
    h: SMatrix<f64, NQ, NQ>,
    g: SVector<f64, NQ>,
    lo: SVector<f64, NQ>,
    hi: SVector<f64, NQ>,
}

/// Damping factor of the first rejected step, and the largest before giving up.
const MU_START: f64 = 1e-4;
const MU_MAX: f64 = 1e8;
/// Damping below this after a kept step is dropped (three kept steps after the first rejected
/// one): the steps are Gauss-Newton steps again, and the convergence tests, which only an
/// undamped step can pass, apply again.
const MU_MIN: f64 = 5e-7;
/// A solve at a bound is blocked when the step without bounds would lower the cost by more than
/// this fraction of it.
pub const BLOCKED_FRACTION: f64 = 0.01;
/// An undamped step shorter than this many (squared) standard deviations of the solution, as
/// the residuals measure it, is not taken: the fit has converged as far as the markers tell.
pub const SIGNIFICANT_STEP: f64 = 0.05;
/// A step taken with at most [`MU_START`] of damping that lowered the cost by less than this
/// fraction of it ends the fit.
pub const STALL_FRACTION: f64 = 1e-4;

impl GaussNewton {
    /// A workspace for `n_points` markers of `model`.
    pub fn new(model: &Model, n_points: usize) -> Self {
        GaussNewton {
            current: Linearisation::new(model, n_points),
            trial: Linearisation::new(model, n_points),
            qp: BoxQp::new(),
            normal: SMatrix::zeros(),
            accumulator: [[0.0; NQ]; NQ],
            marker_gradient: SVector::zeros(),
            h: SMatrix::zeros(),
            g: SVector::zeros(),
            lo: SVector::zeros(),
            hi: SVector::zeros(),
        }
    }

    /// Linearises at `q` and returns the normal matrix JᵀJ of the visible markers over the
    /// `free` unknowns (full symmetric), e.g. for [`crate::Observability`].
    pub fn normal_matrix_at(
        &mut self,
        model: &Model,
        q: &Q,
        obs: &Observations,
        free: &[bool; NQ],
    ) -> &SMatrix<f64, NQ, NQ> {
        self.current.evaluate(model, q, obs, None);
        self.build_normal(model, obs, free);
        &self.normal
    }

    /// The normal matrix JᵀJ of the last [`GaussNewton::solve`], at its last linearisation
    /// (one step, usually below 1e-5, from the solution: indistinguishable for the analysis).
    pub fn normal_matrix(&self) -> &SMatrix<f64, NQ, NQ> {
        &self.normal
    }

    /// Solves from `q` (which must be finite) and leaves the solution in `q`.
    pub fn solve(
        &mut self,
        model: &Model,
        obs: &Observations,
        prior: Option<&Prior>,
        settings: &Settings,
        q: &mut Q,
    ) -> Outcome {
        for i in 0..NQ {
            if !is_rotation(i) {
                q[i] = settings.bounds[i].clamp(q[i]);
            }
        }
        wrap_q(q);
        self.current.evaluate(model, q, obs, prior);
        let mut outcome = Outcome::default();
        let mut mu = 0.0;
        let mut converged = self.residuals(obs, &mut outcome) <= settings.tolerance_m;
        // JᵀJ of the current linearisation is built once (a rejected step keeps it).
        let mut stale = true;
        while !converged && (outcome.iterations as usize) < settings.max_iterations {
            outcome.iterations += 1;
            if stale {
                self.build_normal(model, obs, settings.free);
                stale = false;
            }
            self.build_subproblem(prior, settings, q, mu);
            let mut step = SVector::<f64, NQ>::zeros();
            let solved = self
                .qp
                .solve(&self.h, &self.g, &self.lo, &self.hi, &mut step)
                .is_ok();
            let step_norm = step.amax();
            // Undamped model decrease of this step: tiny relative to the cost means the
            // minimum is reached (the noisy case, where the residual never vanishes).
            if solved && mu == 0.0 {
                let decrease = -(self.g.dot(&step) + 0.5 * step.dot(&(self.h * step)));
                if decrease <= settings.decrease_tolerance * self.current.cost
                    || self.insignificant(decrease, settings.residual_dof)
                {
                    converged = true;
                    break;
                }
            }
            let mut trial_q = *q;
            for i in 0..NQ {
                trial_q[i] += step[i];
            }
            wrap_q(&mut trial_q);
            if solved {
                self.trial.evaluate(model, &trial_q, obs, prior);
            }
            let tiny = 1e-15 * (1.0 + self.current.cost);
            if solved && self.trial.cost <= self.current.cost + tiny {
                // (μ is a product of tenfold steps: "at most MU_START" up to their rounding.)
                let stalled = mu < 2.0 * MU_START
                    && self.current.cost - self.trial.cost <= STALL_FRACTION * self.current.cost;
                // How far the step moved the markers (on the linearisation it was taken from).
                let moved = if mu == 0.0 {
                    self.marker_step(obs, &step)
                } else {
                    f64::INFINITY
                };
                std::mem::swap(&mut self.current, &mut self.trial);
                *q = trial_q;
                stale = true;
                // A damped step is short by construction: only an undamped one tells.
                let small = mu == 0.0 && step_norm <= settings.step_tolerance;
                mu *= 0.1;
                if mu < MU_MIN {
                    mu = 0.0;
                }
                converged = self.residuals(obs, &mut outcome) <= settings.tolerance_m
                    || small
                    || stalled
                    || moved <= settings.step_fraction * outcome.residual_rms_m;
            } else {
                // A step this small that does not lower the cost means we sit at the minimum.
                if solved && mu == 0.0 && step_norm <= settings.step_tolerance {
                    converged = true;
                    break;
                }
                mu = if mu == 0.0 { MU_START } else { mu * 10.0 };
                if mu > MU_MAX {
                    break;
                }
            }
        }
        self.residuals(obs, &mut outcome);
        if outcome.iterations == 0 {
            self.build_normal(model, obs, settings.free);
        }
        outcome.at_limit = (0..NQ).any(|i| {
            let b = settings.bounds[i];
            settings.free[i] && !is_rotation(i) && (q[i] <= b.lo || q[i] >= b.hi)
        });
        outcome.bound_blocked = converged
            && outcome.at_limit
            && outcome.residual_max_m > settings.tolerance_m
            && self.blocked_by_bounds(model, obs, prior, settings, q);
        outcome.converged = converged && !outcome.bound_blocked;
        outcome
    }

    /// Whether a step whose model decrease is `decrease` is lost in the marker noise: its
    /// squared length in units of the solution's standard deviation, 2·decrease / σ̂², is at most
    /// [`SIGNIFICANT_STEP`], σ̂² = 2·(marker cost) / `dof` the residual variance per degree of
    /// freedom (false without any).
    fn insignificant(&self, decrease: f64, dof: usize) -> bool {
        dof > 0 && decrease * dof as f64 <= SIGNIFICANT_STEP * self.current.marker_cost
    }

    /// Whether the Gauss-Newton step from `q` without bounds would lower the cost by more than
    /// [`BLOCKED_FRACTION`] of it (after a solve: `current` is the linearisation at `q`).
    fn blocked_by_bounds(
        &mut self,
        model: &Model,
        obs: &Observations,
        prior: Option<&Prior>,
        settings: &Settings,
        q: &Q,
    ) -> bool {
        self.build_normal(model, obs, settings.free);
        self.build_subproblem(prior, settings, q, 0.0);
        for i in 0..NQ {
            if settings.free[i] {
                self.lo[i] = f64::NEG_INFINITY;
                self.hi[i] = f64::INFINITY;
            }
        }
        let mut step = SVector::<f64, NQ>::zeros();
        if self
            .qp
            .solve(&self.h, &self.g, &self.lo, &self.hi, &mut step)
            .is_err()
        {
            return false;
        }
        let decrease = -(self.g.dot(&step) + 0.5 * step.dot(&(self.h * step)));
        decrease > BLOCKED_FRACTION * self.current.cost
    }

    /// The largest displacement |J_i δ| of a visible marker by the step δ, at the current
    /// linearisation.
    fn marker_step(&self, obs: &Observations, step: &SVector<f64, NQ>) -> f64 {
        let mut max2 = 0.0f64;
        for i in 0..obs.points.len() {
            if !obs.visible[i] {
                continue;
            }
            let mut d2 = 0.0;
            for row in &self.current.jac[3 * i..3 * i + 3] {
                let mut v = 0.0;
                for k in 0..NQ {
                    v += row[k] * step[k];
                }
                d2 += v * v;
            }
            max2 = max2.max(d2);
        }
        max2.sqrt()
    }

    /// Distance of measured marker `i` (visible, or dropped as an outlier), observed at
    /// `observed`, to its model position at the last linearisation [m].
    pub fn marker_residual(&self, i: usize, observed: &Point3<f64>) -> f64 {
        (self.current.pos[i] - observed).norm()
    }

    /// Residual statistics at the current linearisation; returns the largest residual.
    fn residuals(&self, obs: &Observations, outcome: &mut Outcome) -> f64 {
        let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0u32);
        for i in 0..obs.points.len() {
            if obs.visible[i] {
                let d2 = (self.current.pos[i] - obs.positions[i]).norm_squared();
                sum += d2;
                max = max.max(d2.sqrt());
                n += 1;
            }
        }
        outcome.markers_used = n;
        outcome.residual_rms_m = if n > 0 { (sum / n as f64).sqrt() } else { 0.0 };
        outcome.residual_max_m = max;
        max
    }

    /// JᵀJ and the markers' gradient over the visible rows and free columns, exploiting the
    /// zeros of J.
    fn build_normal(&mut self, model: &Model, obs: &Observations, free: &[bool; NQ]) {
        self.current.linearise(model, obs);
        let acc = &mut self.accumulator;
        for row in acc.iter_mut() {
            row.fill(0.0);
        }
        let gradient = &mut self.marker_gradient;
        gradient.fill(0.0);
        // Per marker: the free columns any of its three rows touches (its frame's ancestors),
        // gathered once, and each entry of the triangle updated once for the three rows.
        let mut nz = [0usize; NQ];
        let mut vals = [[0.0; NQ]; 3];
        for i in 0..obs.points.len() {
            if !obs.visible[i] {
                continue;
            }
            let w = obs.weights[i];
            let [r0, r1, r2] = [0, 1, 2].map(|k| &self.current.jac[3 * i + k]);
            let mut n = 0;
            for c in 0..NQ {
                if free[c] && (r0[c] != 0.0 || r1[c] != 0.0 || r2[c] != 0.0) {
                    nz[n] = c;
                    vals[0][n] = r0[c];
                    vals[1][n] = r1[c];
                    vals[2][n] = r2[c];
                    n += 1;
                }
            }
            let r = (self.current.pos[i] - obs.positions[i]) * w;
            for a in 0..n {
                gradient[nz[a]] += vals[0][a] * r.x + vals[1][a] * r.y + vals[2][a] * r.z;
                let target = &mut acc[nz[a]];
                let (x, y, z) = (w * vals[0][a], w * vals[1][a], w * vals[2][a]);
                for b in 0..=a {
                    target[nz[b]] += x * vals[0][b] + y * vals[1][b] + z * vals[2][b];
                }
            }
        }
        for i in 0..NQ {
            for j in 0..=i {
                let v = acc[i][j];
                self.normal[(i, j)] = v;
                self.normal[(j, i)] = v;
            }
        }
    }

    /// H, g and the step bounds of the subproblem at `q` (after `build_normal`).
    fn build_subproblem(&mut self, prior: Option<&Prior>, settings: &Settings, q: &Q, mu: f64) {
        self.h = self.normal;
        self.g = self.marker_gradient;
        if let Some(p) = prior {
            let d = SVector::<f64, NQ>::from(difference(q, p.target));
            self.h += p.weight;
            self.g += p.weight * d;
        }
        for i in 0..NQ {
            if !settings.free[i] {
                self.lo[i] = 0.0;
                self.hi[i] = 0.0;
                self.g[i] = 0.0;
                continue;
            }
            self.h[(i, i)] += mu * (self.normal[(i, i)] + 1e-6) + 1e-14;
            if is_rotation(i) {
                self.lo[i] = f64::NEG_INFINITY;
                self.hi[i] = f64::INFINITY;
            } else {
                let b = settings.bounds[i];
                self.lo[i] = (b.lo - q[i]).min(0.0);
                self.hi[i] = (b.hi - q[i]).max(0.0);
            }
        }
    }
}
