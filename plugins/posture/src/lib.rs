//! # bip_posture: the posture of the BIP2000 biped from labelled markers
//!
//! Inverse kinematics of the 2002 report (Part II), done properly: every frame, a bounded
//! Gauss-Newton iteration fits q ∈ R^25 (15 joints, the free-floating pelvis, 4 body
//! dimensions) to the visible markers. Each iteration solves a small box-constrained quadratic
//! program ([`qp`], the report's `qld`) with the rows of occluded markers removed; pelvis
//! rotations are unbounded and wrapped. Frames are warm-started from a constant-acceleration
//! prediction (one Gauss-Newton step per frame on smooth motion at 600 Hz). Every frame reports its observability (rank of the marker Jacobian, smallest
//! singular values, the DOFs it cannot see); unobserved directions are held by a prior and
//! flagged. The prior's target comes from motion matching ([`history`]): the recent fully
//! observed posture whose observed angles best match the prediction (in walking, the same phase
//! one cycle earlier), or, without one, the last fully observed posture. Body dimensions are either estimated every frame or calibrated once
//! over a window of frames. After a warm-up the per-frame path allocates nothing.
//!
//! ```
//! use bip_model::MarkerFrame;
//! use bip_model::{MarkerSet, Model, standing};
//! use bip_posture::{Solver, SolverConfig, DimensionMode};
//!
//! let model = Model::bip2000();
//! let set = MarkerSet::report13(&model);
//! // Markers of a known posture: the right knee bent by 0.3 rad.
//! let mut truth = standing();
//! truth[2] = 0.3;
//! let mut data = model.new_data();
//! model.forward_kinematics(&mut data, &truth);
//! let mut frame = MarkerFrame::empty(set.labels().clone(), 0.0, 0);
//! for (i, p) in set.points().iter().enumerate() {
//!     frame.markers[i] = Some(model.point_position(&data, &truth, p));
//! }
//! let cfg = SolverConfig { dims: DimensionMode::Free, ..SolverConfig::default() };
//! let mut solver = Solver::new(model.clone(), set, cfg);
//! let posture = solver.solve(&frame); // cold start from standing
//! assert!(posture.report.converged);
//! assert!((posture.q[2] - 0.3).abs() < 1e-9);
//! assert_eq!(posture.report.rank, 25);
//! ```

pub mod angles;
pub mod calibration;
pub mod clinical;
pub mod cold_start;
pub mod config;
mod dot;
pub mod foot_flat;
pub mod gauss_newton;
pub mod history;
pub mod layout;
pub mod observability;
#[cfg(feature = "bevy")]
pub mod plugin;
pub mod prediction;
pub mod qp;
pub mod report;
pub mod solver;
pub mod subject;

pub use calibration::{Calibration, CalibrationDone, CalibrationJob};
pub use config::{DimensionMode, SolverConfig, SolverError};
pub use layout::{ReplacedSegment, Replacement, replace_markers};
pub use observability::{Analysis, Observability};
pub use report::{N_SINGULAR, Posture, PostureFlags, SolveReport, legs_and_pelvis_determined};
pub use solver::Solver;
pub use subject::{MarkerNoise, Subject, SubjectError, calibrate_frames, marker_noise};
