//! Settings of the posture solver and the errors of its set-up.

use bip_model::LimitSet;

/// How the four body dimensions q22..q25 are obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum DimensionMode {
    /// Estimated with the pose on every frame (the 2002 report).
    Free,
    /// Estimated once, jointly over the first `window_frames` usable frames (one least-squares
    /// problem with shared dimensions and per-frame poses), then held fixed. Frames of the
    /// window are solved as in `Free` and flagged `CALIBRATING`.
    Calibrated { window_frames: usize },
}

/// Frames of the calibration window by default.
pub const DEFAULT_WINDOW_FRAMES: usize = 300;

impl Default for DimensionMode {
    fn default() -> Self {
        DimensionMode::Calibrated {
            window_frames: DEFAULT_WINDOW_FRAMES,
        }
    }
}

impl DimensionMode {
    /// The frames of a calibration window: this mode's, or the default's with free dimensions.
    pub fn window_frames(self) -> usize {
        match self {
            DimensionMode::Calibrated { window_frames } => window_frames,
            DimensionMode::Free => DEFAULT_WINDOW_FRAMES,
        }
    }
}

/// Settings of [`crate::Solver`]. Lengths in m, angles in rad, times in s.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolverConfig {
    pub dims: DimensionMode,
    /// Bounds on q (pelvis rotations are always unbounded and wrapped).
    pub limits: LimitSet,
    /// Weight of the prior along unobserved directions [m² per unit²] (see [`crate::solver`]).
    pub prior_weight: f64,
    /// Gauss-Newton iterations per frame at most (rejected damped steps count).
    pub max_iterations: usize,
    /// Converged when the largest marker residual is below this [m] ...
    pub tolerance_m: f64,
    /// ... or when a Gauss-Newton step is below this (∞-norm, rad or m) ...
    pub step_tolerance: f64,
    /// ... or when the next step would lower the cost by less than this fraction of it ...
    pub decrease_tolerance: f64,
    /// ... or when an accepted Gauss-Newton step moved no marker by more than this fraction of
    /// the residual RMS after it (the next step, smaller still, would be lost in the marker
    /// noise: this saves the iteration that only finds the step small on real data).
    #[serde(default = "default_step_fraction")]
    pub step_fraction: f64,
    /// Fewer visible markers than this: the frame holds the prediction.
    pub min_markers: usize,
    /// Singular values of J below `rank_tolerance · σ_max` do not count in the rank.
    pub rank_tolerance: f64,
    /// Directions of q whose singular value is below this [m per unit of q] get the prior.
    pub observability_threshold: f64,
    /// Components of a null vector at least this large name their DOF as unobserved.
    pub null_component_threshold: f64,
    /// Time constant of the decay of the predicted velocity along unobserved directions and
    /// on held frames [s].
    pub velocity_decay_s: f64,
    /// A time gap larger than this since the last solved frame restarts cold [s].
    pub max_gap_s: f64,
    /// Span of the history of fully observed postures searched by the motion matching of
    /// unobserved directions ([`crate::history`]); a few gait cycles [s].
    pub history_s: f64,
    /// One posture is kept in that history every this long [s].
    pub history_step_s: f64,
    /// A matched past posture is used only if its observed angles are within this RMS of the
    /// prediction [rad]; otherwise the prior holds the last fully observed posture.
    pub match_tolerance_rad: f64,
    /// Expected error of the prior's target along weakly observed directions [rad or m]: with
    /// an estimated marker noise σ̂, directions whose singular value is within a few
    /// σ̂ / `target_std` of zero are damped toward it ([`crate::solver`]).
    #[serde(default = "default_target_std")]
    pub target_std: f64,
    /// In `Calibrated` mode, also estimate the local offsets of user markers (markers that are
    /// not model tags).
    pub calibrate_offsets: bool,
    /// With `calibrate_offsets`: turn each foot's calibrated markers so that the sole is level
    /// at mid-stance ([`crate::foot_flat`], Plug-in Gait's "foot flat"), then fit the rest again.
    #[serde(default)]
    pub foot_flat: bool,
    /// A marker whose residual exceeds this [m] and three times the RMS of the others is an
    /// outlier (a swapped or ghost marker): dropped for the frame, which is solved again.
    #[serde(default = "default_outlier_m")]
    pub outlier_threshold_m: f64,
    /// At most this many outliers are dropped on one frame.
    #[serde(default = "default_max_outliers")]
    pub max_outliers: usize,
    /// Once the markers' layout is calibrated (dimensions fixed), a marker whose distances to
    /// the other visible markers of its segment all match the layout within this [m] moves
    /// rigidly with them and is never dropped as an outlier; one whose distances to two or more
    /// of them do not, while those match among themselves, is an artefact of the frame and is
    /// dropped ([`crate::solver`]).
    #[serde(default = "default_rigidity_m")]
    pub rigidity_tolerance_m: f64,
    /// Outlier threshold [m] of a marker off its segment's calibrated layout (its distance to
    /// another visible marker of the segment beyond `rigidity_tolerance_m`), instead of
    /// `outlier_threshold_m`: such a marker is not where its segment is (a reconstruction
    /// artefact, a marker sliding on the skin), so it is dropped sooner.
    #[serde(default = "default_off_layout_m")]
    pub off_layout_outlier_m: f64,
}

fn default_target_std() -> f64 {
    0.03
}

fn default_step_fraction() -> f64 {
    0.01
}

fn default_outlier_m() -> f64 {
    0.05
}

fn default_max_outliers() -> usize {
    3
}

fn default_rigidity_m() -> f64 {
    0.01
}

fn default_off_layout_m() -> f64 {
    0.025
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            dims: DimensionMode::default(),
            limits: LimitSet::Human,
            prior_weight: 1e-6,
            max_iterations: 12,
            tolerance_m: 1e-10,
            step_tolerance: 1e-8,
            decrease_tolerance: 1e-6,
            step_fraction: default_step_fraction(),
            min_markers: 3,
            rank_tolerance: 1e-6,
            observability_threshold: 1e-4,
            null_component_threshold: 0.25,
            velocity_decay_s: 0.05,
            max_gap_s: 0.5,
            history_s: 3.0,
            history_step_s: 0.01,
            match_tolerance_rad: 0.1,
            target_std: default_target_std(),
            calibrate_offsets: false,
            foot_flat: false,
            outlier_threshold_m: default_outlier_m(),
            max_outliers: default_max_outliers(),
            rigidity_tolerance_m: default_rigidity_m(),
            off_layout_outlier_m: default_off_layout_m(),
        }
    }
}

/// Why a solver or a calibration could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolverError {
    #[error("invalid solver setting {field}: {reason}")]
    InvalidConfig { field: &'static str, reason: String },
    #[error("the input labels do not fit marker set {set}: {reason}")]
    Labels { set: String, reason: String },
    #[error(
        "calibration needs at least {needed} frames with {min_markers} markers or more, got {got}"
    )]
    NotEnoughFrames {
        needed: usize,
        min_markers: usize,
        got: usize,
    },
}

impl SolverConfig {
    /// Checks every field; called by [`crate::Solver::try_new`].
    pub fn validate(&self) -> Result<(), SolverError> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SolverError::InvalidConfig {
                    field,
                    reason: format!("{v} is not a positive number"),
                })
            }
        };
        positive("prior_weight", self.prior_weight)?;
        positive("tolerance_m", self.tolerance_m)?;
        positive("step_tolerance", self.step_tolerance)?;
        positive("decrease_tolerance", self.decrease_tolerance)?;
        positive("step_fraction", self.step_fraction)?;
        positive("rank_tolerance", self.rank_tolerance)?;
        positive("observability_threshold", self.observability_threshold)?;
        positive("null_component_threshold", self.null_component_threshold)?;
        positive("velocity_decay_s", self.velocity_decay_s)?;
        positive("max_gap_s", self.max_gap_s)?;
        positive("history_s", self.history_s)?;
        positive("history_step_s", self.history_step_s)?;
        positive("match_tolerance_rad", self.match_tolerance_rad)?;
        positive("target_std", self.target_std)?;
        positive("outlier_threshold_m", self.outlier_threshold_m)?;
        positive("rigidity_tolerance_m", self.rigidity_tolerance_m)?;
        positive("off_layout_outlier_m", self.off_layout_outlier_m)?;
        if self.history_s / self.history_step_s > 1e5 {
            return Err(SolverError::InvalidConfig {
                field: "history_step_s",
                reason: format!(
                    "{} s over {} s would keep more than 100 000 postures",
                    self.history_step_s, self.history_s
                ),
            });
        }
        if self.max_iterations == 0 {
            return Err(SolverError::InvalidConfig {
                field: "max_iterations",
                reason: "must be at least 1".into(),
            });
        }
        if self.min_markers == 0 {
            return Err(SolverError::InvalidConfig {
                field: "min_markers",
                reason: "must be at least 1".into(),
            });
        }
        if let DimensionMode::Calibrated { window_frames: 0 } = self.dims {
            return Err(SolverError::InvalidConfig {
                field: "dims.window_frames",
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_bad_values_are_named() {
        assert!(SolverConfig::default().validate().is_ok());
        let bad = SolverConfig {
            prior_weight: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(SolverError::InvalidConfig {
                field: "prior_weight",
                ..
            })
        ));
        let bad = SolverConfig {
            dims: DimensionMode::Calibrated { window_frames: 0 },
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(SolverError::InvalidConfig {
                field: "dims.window_frames",
                ..
            })
        ));
    }
}
