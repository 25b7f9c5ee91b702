//! One set of hidden markers evaluated the report's way: rank of J over a set of static
//! postures (walking, the same postures made planar, standing) and the static reconstruction
//! error of the solver on the walking postures.

use super::metrics::{QError, mean};
use super::postures::{frame_of, over_one_cycle, sagittal, subject, visible_mask};
use super::rank::{Spectrum, spectrum};
use super::reconstruct::{solve_cold, static_solver};
use super::{StudyError, StudyOptions};
use bip_capture::synthetic::{Subject, SubjectConfig};
use bip_model::{Data, Model, Q, with_dims};
use bip_posture::Solver;
use serde::Serialize;
use std::sync::Arc;

/// Iterations allowed to a static reconstruction (the report's FSQP/qld runs stopped by 10).
const STATIC_ITERATIONS: usize = 30;

/// Rank and error of one hidden set.
#[derive(Clone, Debug, Serialize)]
pub struct HiddenResult {
    /// Hidden tags (1-based tag numbers).
    pub hidden: Vec<usize>,
    /// Smallest exact rank of J over the walking postures.
    pub rank_walking: usize,
    /// Smallest exact rank of the 21 pose columns (dimensions known) over the walking postures.
    pub rank_pose_walking: usize,
    /// Smallest Scilab-like rank of JᵀJ over the walking postures.
    pub rank_walking_scilab: usize,
    /// Smallest number of σ/σmax > 1e-3 over the walking postures.
    pub rank_walking_conditioned: usize,
    /// Smallest exact rank over the planar (sagittal-only) postures.
    pub rank_sagittal: usize,
    /// Exact rank at the standing posture (all joints 0).
    pub rank_standing: usize,
    /// Smallest σmin/σmax over the walking postures.
    pub inverse_condition: f64,
    /// DOFs (bit i: q_{i+1}) in a direction with σ/σmax ≤ 1e-3 at some walking posture.
    pub weak_dofs: u32,
    /// Static reconstruction from standing: worst error over the walking postures.
    pub worst: QError,
    /// ... and the mean error.
    pub mean: QError,
    /// Mean iterations of the static reconstructions.
    pub iterations: f64,
    /// Static reconstructions that stopped in a local minimum: residual above
    /// [`LOCAL_MINIMUM_M`] on noise-free markers.
    pub local_minima: usize,
    /// ... of which the solver reported converged (it should not: such a stop is
    /// `BOUND_BLOCKED` or `NOT_CONVERGED`).
    pub local_minima_converged: usize,
}

/// A noise-free reconstruction whose largest marker residual exceeds this is a wrong minimum.
pub const LOCAL_MINIMUM_M: f64 = 1e-4;

/// The postures and workspaces shared by all the hidden sets of a study.
pub(crate) struct Bench {
    pub model: Arc<Model>,
    pub subject: Subject,
    walking: Vec<Q>,
    planar: Vec<Q>,
    standing: Q,
    solver: Solver,
    data: Data,
}

impl Bench {
    pub fn new(options: &StudyOptions) -> Result<Bench, StudyError> {
        if options.postures == 0 {
            return Err(StudyError::TooSmall {
                what: "postures",
                value: 0,
                min: 1,
            });
        }
        let model = bip_model::Model::bip2000();
        let subject = subject(&model, options, SubjectConfig::default())?;
        let walking = over_one_cycle(&subject, options.postures);
        let planar = walking.iter().map(sagittal).collect();
        let standing = with_dims(&[0.0; bip_model::NQ], subject.config().dims);
        Ok(Bench {
            solver: static_solver(&model, STATIC_ITERATIONS),
            data: model.new_data(),
            model,
            subject,
            walking,
            planar,
            standing,
        })
    }

    /// Index in the subject's markers of each tag number of `tags`.
    pub fn marker_indices(&self, tags: &[usize]) -> Vec<usize> {
        let labels = self.subject.labels();
        tags.iter()
            .filter_map(|t| labels.iter().position(|l| *l == format!("T{t:02}")))
            .collect()
    }

    fn spectrum_at(&mut self, q: &Q, visible: &[bool]) -> Spectrum {
        spectrum(
            &self.model,
            &mut self.data,
            q,
            self.subject.points(),
            visible,
        )
    }

    /// Rank and static reconstruction error with the tags `hidden_tags` hidden.
    pub fn evaluate(&mut self, hidden_tags: &[usize]) -> HiddenResult {
        let hidden = self.marker_indices(hidden_tags);
        let visible = visible_mask(self.subject.points().len(), &hidden);
        let mut out = HiddenResult {
            hidden: hidden_tags.to_vec(),
            rank_walking: usize::MAX,
            rank_pose_walking: usize::MAX,
            rank_walking_scilab: usize::MAX,
            rank_walking_conditioned: usize::MAX,
            rank_sagittal: usize::MAX,
            rank_standing: 0,
            inverse_condition: f64::INFINITY,
            weak_dofs: 0,
            worst: QError::default(),
            mean: QError::default(),
            iterations: 0.0,
            local_minima: 0,
            local_minima_converged: 0,
        };
        let mut errors = Vec::with_capacity(self.walking.len());
        let mut iterations = 0.0;
        for k in 0..self.walking.len() {
            let q = self.walking[k];
            let s = self.spectrum_at(&q, &visible);
            out.rank_walking = out.rank_walking.min(s.rank);
            out.rank_walking_scilab = out.rank_walking_scilab.min(s.rank_scilab);
            out.rank_pose_walking = out.rank_pose_walking.min(s.rank_pose);
            out.rank_walking_conditioned =
                out.rank_walking_conditioned.min(s.rank_well_conditioned);
            out.inverse_condition = out.inverse_condition.min(s.inverse_condition());
            out.weak_dofs |= s.weak_dofs;
            let planar = self.planar[k];
            out.rank_sagittal = out
                .rank_sagittal
                .min(self.spectrum_at(&planar, &visible).rank);
            let frame = frame_of(&mut self.subject, &q, &hidden, k as u64);
            let posture = solve_cold(&mut self.solver, &frame);
            let e = QError::of(&posture.q, &q);
            out.worst = out.worst.max(e);
            errors.push(e);
            iterations += posture.report.iterations as f64;
            let local_minimum = posture.report.residual_max_m > LOCAL_MINIMUM_M;
            out.local_minima += local_minimum as usize;
            out.local_minima_converged += (local_minimum && posture.report.converged) as usize;
        }
        let standing = self.standing;
        out.rank_standing = self.spectrum_at(&standing, &visible).rank;
        out.mean = mean(&errors);
        out.iterations = iterations / self.walking.len() as f64;
        out
    }
}

/// Columns of [`HiddenResult::row`].
pub(crate) const HEADER: [&str; 15] = [
    "hidden",
    "rank_walking",
    "rank_pose_of_21",
    "rank_walking_scilab",
    "rank_walking_cond1e-3",
    "rank_sagittal",
    "rank_standing",
    "min_sigma_ratio",
    "worst_angle_deg",
    "mean_angle_rms_deg",
    "worst_dims_mm",
    "mean_report_l1",
    "local_minima",
    "local_minima_reported_converged",
    "weak_dofs",
];

impl HiddenResult {
    /// Tag numbers as the report writes them: "(5 1)".
    pub fn label(&self) -> String {
        let tags: Vec<String> = self.hidden.iter().rev().map(|t| t.to_string()).collect();
        format!("({})", tags.join(" "))
    }

    /// One table row (see [`HEADER`]); DOF names without their `qN_` description.
    pub(crate) fn row(&self, model: &Model) -> Vec<String> {
        use super::output::{e, f};
        let weak: Vec<String> = super::rank::dof_names(model, self.weak_dofs)
            .into_iter()
            .map(|n| n.split('_').next().unwrap_or("").to_string())
            .collect();
        vec![
            self.label(),
            self.rank_walking.to_string(),
            self.rank_pose_walking.to_string(),
            self.rank_walking_scilab.to_string(),
            self.rank_walking_conditioned.to_string(),
            self.rank_sagittal.to_string(),
            self.rank_standing.to_string(),
            e(self.inverse_condition),
            f(self.worst.angle_max_deg, 3),
            f(self.mean.angle_rms_deg, 4),
            f(self.worst.dims_sum_mm, 3),
            e(self.mean.report_l1),
            self.local_minima.to_string(),
            self.local_minima_converged.to_string(),
            weak.join(" "),
        ]
    }
}
