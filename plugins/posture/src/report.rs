//! What the solver returns for every frame: the posture and a fixed-size report (`Copy`, so
//! it can be streamed and stored without allocation).

use bip_model::{Model, NQ, Q};

/// Number of smallest singular values of J kept in the report.
pub const N_SINGULAR: usize = 3;

/// Status bits of a solved frame.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct PostureFlags(pub u32);

impl PostureFlags {
    /// J has lower rank than the number of estimated unknowns.
    pub const RANK_DEFICIENT: u32 = 1 << 0;
    /// Some directions were unobserved (singular value below the observability threshold):
    /// the prior held them (toward the last fully observed posture).
    pub const PRIOR_APPLIED: u32 = 1 << 1;
    /// Too few markers: the posture is the prediction, not a fit.
    pub const HELD_PREDICTION: u32 = 1 << 2;
    /// The iterations stopped before the convergence test passed, or stopped against a bound
    /// that blocks the fit ([`PostureFlags::BOUND_BLOCKED`]).
    pub const NOT_CONVERGED: u32 = 1 << 3;
    /// Started from standing (first frame, after a reset or a long gap).
    pub const COLD_START: u32 = 1 << 4;
    /// Body dimensions were estimated on this frame while the calibration window filled.
    pub const CALIBRATING: u32 = 1 << 5;
    /// The calibration of body dimensions ran on this frame (the dimensions are fixed from
    /// the next frame on).
    pub const CALIBRATED: u32 = 1 << 6;
    /// Some markers were NaN/inf and counted as occluded.
    pub const NON_FINITE_INPUT: u32 = 1 << 7;
    /// The frame's labels do not fit the marker set (a required marker is missing).
    pub const LABEL_MISMATCH: u32 = 1 << 8;
    /// At least one bounded DOF ended at its limit.
    pub const AT_LIMIT: u32 = 1 << 9;
    /// The iteration stopped against a bound that blocks a further decrease of the cost: a
    /// minimum of the bounded problem that does not fit the markers as well as the free
    /// problem would (typically a local minimum of a cold start); counted as not converged.
    pub const BOUND_BLOCKED: u32 = 1 << 10;
    /// The prior's target along the unobserved directions came from motion matching (a past
    /// posture of the history), not from the last fully observed posture.
    pub const MOTION_MATCHED: u32 = 1 << 11;
    /// Markers were dropped as outliers on this frame (their residual stood out; see
    /// [`SolveReport::outliers`]).
    pub const OUTLIERS_DROPPED: u32 = 1 << 12;
    /// The warm-started solve did not fit (not converged or a residual above the outlier
    /// threshold) and a restart from the rigidly aligned standing posture fitted better.
    pub const RESTARTED: u32 = 1 << 13;

    pub fn contains(self, bit: u32) -> bool {
        self.0 & bit != 0
    }
    pub fn insert(&mut self, bit: u32) {
        self.0 |= bit;
    }
    /// True for frames a user should look at: held, not converged, rank-deficient or
    /// mislabelled.
    pub fn is_flagged(self) -> bool {
        self.contains(
            Self::HELD_PREDICTION
                | Self::NOT_CONVERGED
                | Self::RANK_DEFICIENT
                | Self::PRIOR_APPLIED
                | Self::LABEL_MISMATCH,
        )
    }
}

/// Facts about the solve of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolveReport {
    /// Gauss-Newton iterations (rejected damped steps included).
    pub iterations: u32,
    /// The convergence test passed and no bound blocks a further decrease of the cost (a solve
    /// stopped against a bound with the markers unfitted is not converged: `BOUND_BLOCKED`).
    pub converged: bool,
    /// RMS and maximum over the used markers of the distance model marker ↔ observed [m].
    pub residual_rms_m: f64,
    pub residual_max_m: f64,
    /// Visible markers of the set used in the fit.
    pub markers_used: u32,
    /// Numerical rank of J restricted to the estimated unknowns, and their number
    /// (25 with free dimensions, 21 with calibrated ones).
    pub rank: u32,
    pub unknowns: u32,
    /// Smallest singular values of J over the estimated unknowns, ascending [m per unit].
    pub smallest_singular: [f64; N_SINGULAR],
    /// Bit i set: q_{i+1} has a significant component in an unobserved direction.
    pub null_dofs: u32,
    /// Number of unobserved directions (singular value below the observability threshold).
    pub null_directions: u32,
    /// Number of weakly observed directions damped toward the prior's target (singular value
    /// within a few noise-resolved units of zero; see [`crate::observability`]).
    #[serde(default)]
    pub damped_directions: u32,
    /// Markers dropped as outliers on this frame (not counted in `markers_used`).
    #[serde(default)]
    pub outliers: u32,
    pub flags: PostureFlags,
    /// Wall time of the solve [µs].
    pub solve_time_us: f64,
}

/// Bits of q1..q12 (the legs) and q16..q21 (the pelvis) in [`SolveReport::null_dofs`].
pub const LEGS_AND_PELVIS: u32 = 0x0FFF | (0x3F << 15);

/// Whether a frame's markers determine its legs and pelvis, from its solver flags and
/// [`SolveReport::null_dofs`]: not the held prediction, and none of q1..q12, q16..q21 in an
/// unobserved direction. (Frames of a subject entering or leaving the volume with a few markers
/// are not: their posture is the solver's prior there.)
pub fn legs_and_pelvis_determined(flags: u32, null_dofs: u32) -> bool {
    flags & PostureFlags::HELD_PREDICTION == 0 && null_dofs & LEGS_AND_PELVIS == 0
}

impl SolveReport {
    /// Indices (0-based) of the DOFs named in `null_dofs`.
    pub fn null_dof_indices(&self) -> impl Iterator<Item = usize> + '_ {
        (0..NQ).filter(|i| self.null_dofs & (1 << i) != 0)
    }

    /// Names of the DOFs named in `null_dofs` (e.g. "q1_r_ankle_frontal").
    pub fn null_dof_names<'m>(&self, model: &'m Model) -> Vec<&'m str> {
        self.null_dof_indices().map(|i| model.q_name(i)).collect()
    }
}

/// The solution of one frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Posture {
    pub q: Q,
    pub report: SolveReport,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legs_and_pelvis_are_determined_unless_held_or_unobserved() {
        assert!(legs_and_pelvis_determined(0, 0));
        // The trunk (q13..q15) unobserved does not matter; a knee (q3) or the pelvis's x (q16) does.
        assert!(legs_and_pelvis_determined(0, 0b111 << 12));
        assert!(!legs_and_pelvis_determined(0, 1 << 2));
        assert!(!legs_and_pelvis_determined(0, 1 << 15));
        assert!(!legs_and_pelvis_determined(
            PostureFlags::HELD_PREDICTION,
            0
        ));
    }
}
