//! A solver made ready for a whole recording, as `solve` and the window's replay both need it:
//! the marker set (named, the subject file's, or detected from the labels), the subject's
//! offsets and dimensions, or else a calibration of the dimensions (and of the skin markers'
//! offsets) on a window chosen over the recording. With a subject, the recording's marker
//! layout is checked against the subject's first, and the markers of the segments worn
//! otherwise are placed again on the recording, the subject's dimensions held
//! ([`bip_posture::layout`]; unless [`RecordingPlan::offsets_as_given`]). Choosing the set is
//! quick and says at once why a recording does not fit; the calibration solves the recording
//! once and runs where the caller wants it (the window does it on its background thread).

use bip_capture::MarkerFrame;
use bip_model::{MarkerSet, Model, SetMatch};
use bip_posture::calibration::user_markers;
use bip_posture::{
    DimensionMode, ReplacedSegment, Solver, SolverConfig, SolverError, Subject, calibrate_frames,
    replace_markers,
};
use std::sync::Arc;

/// How a recording is to be solved.
#[derive(Clone, Debug, Default)]
pub struct RecordingPlan {
    /// A built-in set name or a set file; `None`: the subject's set, else detected.
    pub markers: Option<String>,
    /// Dimensions and marker offsets from `bipmirror calibrate`.
    pub subject: Option<Subject>,
    /// Keep the subject's offsets as given, even on segments whose layout in the recording
    /// differs.
    pub offsets_as_given: bool,
    pub cfg: SolverConfig,
}

/// The built-in marker set called `name`, or the set file at `name`.
pub fn named_set(name: &str, model: &Model) -> Result<MarkerSet, String> {
    match MarkerSet::builtin(name, model) {
        Some(s) => Ok(s),
        None => MarkerSet::load(name, model).map_err(|e| e.to_string()),
    }
}

/// The marker set named by `name`, or detected from `labels`; the name used. A recording that
/// fits no built-in set gets the message saying which come closest and what they lack.
pub fn choose_set(
    name: Option<&str>,
    labels: &[String],
    model: &Model,
) -> Result<(MarkerSet, String), String> {
    match name {
        Some(n) => named_set(n, model).map(|s| (s, n.to_string())),
        None => {
            let d = MarkerSet::detect(labels, model);
            match d.set {
                Some(s) => {
                    let n = s.name().to_string();
                    Ok((s, n))
                }
                None => Err(d.explain()),
            }
        }
    }
}

/// The marker set `markers` names, else the one `subject` was calibrated with, else
/// `unnamed()`; with the subject's marker offsets applied, and a note naming the subject's
/// markers the set lacks. Live sources and recordings choose their set so.
pub fn subject_set(
    markers: Option<&str>,
    subject: Option<&Subject>,
    model: &Model,
    unnamed: impl FnOnce() -> Result<MarkerSet, String>,
) -> Result<(MarkerSet, Option<String>), String> {
    let set = match markers.or(subject.map(|s| s.marker_set.as_str())) {
        Some(name) => named_set(name, model)?,
        None => unnamed()?,
    };
    let Some(subject) = subject else {
        return Ok((set, None));
    };
    let (applied, unknown) = subject.apply(&set);
    let note = (!unknown.is_empty()).then(|| {
        format!(
            "subject markers not in set {}: {}",
            set.name(),
            unknown.join(" ")
        )
    });
    Ok((applied, note))
}

/// A solver for one recording, before and after its calibration.
pub struct RecordingSolver {
    solver: Solver,
    model: Arc<Model>,
    set: MarkerSet,
    cfg: SolverConfig,
    subject_dims: Option<[f64; 4]>,
    offsets_as_given: bool,
    /// The segments whose markers [`Self::calibrate`] placed again on the recording.
    pub replaced: Vec<ReplacedSegment>,
    /// Which markers of the set the recording has, lacks, and which labels it does not use.
    pub matching: SetMatch,
    /// Things the user should know (subject markers the set lacks, …), one line each.
    pub notes: Vec<String>,
}

impl RecordingSolver {
    /// The set for `labels` by `plan`, with the subject's offsets applied, and a solver that
    /// accepts those labels.
    pub fn new(
        model: &Arc<Model>,
        plan: &RecordingPlan,
        labels: &[String],
    ) -> Result<Self, String> {
        let (set, note) = subject_set(
            plan.markers.as_deref(),
            plan.subject.as_ref(),
            model,
            || choose_set(None, labels, model).map(|(set, _)| set),
        )?;
        let solver =
            Solver::try_new(model.clone(), set.clone(), plan.cfg).map_err(|e| e.to_string())?;
        solver.check_labels(labels).map_err(|e| e.to_string())?;
        Ok(Self {
            solver,
            model: model.clone(),
            matching: set.matching(labels),
            set,
            cfg: plan.cfg,
            subject_dims: plan.subject.as_ref().map(|s| s.dims),
            offsets_as_given: plan.offsets_as_given,
            replaced: Vec::new(),
            notes: note.into_iter().collect(),
        })
    }

    pub fn set(&self) -> &MarkerSet {
        &self.set
    }

    /// What comes before solving `frames`: the subject's dimensions fixed and the markers of the
    /// segments whose layout differs placed again (a note each; if that fit fails, a note and
    /// the subject's offsets), or (dimensions calibrated) a calibration on a window chosen over
    /// them, skin markers' offsets included. With free dimensions, nothing.
    pub fn calibrate(&mut self, frames: &[MarkerFrame]) -> Result<(), SolverError> {
        if let Some(dims) = self.subject_dims {
            self.solver.fix_dims(dims);
            if self.offsets_as_given {
                return Ok(());
            }
            let window_frames = self.cfg.dims.window_frames();
            match replace_markers(&self.model, &self.set, &self.cfg, frames, window_frames, dims) {
                Ok(None) => {}
                Ok(Some(r)) => {
                    self.notes.extend(r.segments.iter().map(ReplacedSegment::note));
                    self.replaced = r.segments;
                    self.solver.apply_calibration(r.calibration);
                }
                Err(e) => self.notes.push(format!(
                    "the subject's offsets are kept: placing the markers of the segments worn otherwise failed ({e})"
                )),
            }
        } else if let DimensionMode::Calibrated { window_frames } = self.cfg.dims {
            let cfg = SolverConfig {
                calibrate_offsets: self.cfg.calibrate_offsets
                    || !user_markers(&self.model, self.set.points()).is_empty(),
                ..self.cfg
            };
            let c = calibrate_frames(&self.model, &self.set, &cfg, frames, window_frames)?;
            self.solver.apply_calibration(c);
        }
        Ok(())
    }

    /// The solver, calibrated when [`Self::calibrate`] was called.
    pub fn into_solver(self) -> Solver {
        self.solver
    }
}
