//! A calibrated subject: body dimensions, each marker's offset and noise, from a static trial or
//! from a window of the trial itself; saved as `SUBJECT.ron` and applied to a solver.
//!
//! [`calibrate_frames`] solves every frame once with the adult prior dimensions held
//! ([`crate::calibration::DIMS_PRIOR`]), chooses the window (the frames that fitted with the
//! most markers visible, spread evenly over the recording so that the joints move through
//! their range), and runs the joint calibration of dimensions and user-marker offsets on it.
//! [`calibrate_window`] is the same with the dimensions held (a subject's) and chosen markers'
//! offsets fitted: how [`crate::layout`] places a segment's markers again on a recording.
//! [`marker_noise`] measures each marker's jitter (the standard deviation, per axis, of its
//! position about a centred moving average of [`JITTER_WINDOW_S`]) and the peak of its
//! spectrum (the strongest non-zero frequency of the mean-removed positions of its longest
//! visible run): the noise study the 2002 report asked for, on real data.

use std::sync::Arc;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use bip_model::MarkerFrame;
use bip_model::{MarkerSet, Model, NQ};

use crate::calibration::{
    Calibration, DIMS_PRIOR, Problem, RESIDUAL_SD_M, Window, calibrate, user_markers,
};
use crate::config::{DimensionMode, SolverConfig, SolverError};
use crate::solver::{Solver, is_measured};

/// Width of the moving average that jitter is measured about [s].
pub const JITTER_WINDOW_S: f64 = 0.1;
/// At most this many samples enter a marker's spectrum.
const SPECTRUM_SAMPLES: usize = 2048;

/// Noise of one marker.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerNoise {
    /// Standard deviation per axis about the moving average [mm].
    pub jitter_mm: f64,
    /// Strongest non-zero frequency of the positions [Hz].
    pub peak_hz: f64,
}

/// One marker of a subject: its offset from the set's local position and what was measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SubjectMarker {
    pub label: String,
    /// Added to the set's local position, frame axes [m].
    pub offset: [f64; 3],
    /// RMS residual over the calibration window [mm] (`None`: not seen).
    pub rms_mm: Option<f64>,
    pub noise: Option<MarkerNoise>,
}

/// A subject file (`SUBJECT.ron`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Subject {
    /// The marker set it was calibrated with (a built-in name or a set file).
    pub marker_set: String,
    /// The recording it was calibrated on.
    pub source: String,
    /// Hip half-width, femur, tibia, ankle height [m].
    pub dims: [f64; 4],
    /// Posterior standard deviation of each dimension [mm].
    pub dims_sd_mm: [f64; 4],
    /// Condition number of the calibration's reduced normal matrix.
    pub condition: f64,
    pub frames_used: usize,
    pub rms_mm: f64,
    pub markers: Vec<SubjectMarker>,
    /// Why the calibration should not be trusted (empty: trusted).
    pub warnings: Vec<String>,
}

/// What is wrong with a subject file.
#[derive(Debug, thiserror::Error)]
pub enum SubjectError {
    #[error("cannot read subject {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("subject file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("subject file {path}: {reason}")]
    Invalid { path: String, reason: String },
}

impl Subject {
    /// The subject of a calibration of `set` on the recording `source`.
    pub fn new(
        set: &MarkerSet,
        set_name: &str,
        source: &str,
        c: &Calibration,
        noise: &[Option<MarkerNoise>],
    ) -> Subject {
        let markers = (0..set.len())
            .map(|i| SubjectMarker {
                label: set.labels()[i].clone(),
                offset: c
                    .offsets
                    .iter()
                    .find(|(k, _)| *k == i)
                    .map(|(_, o)| [o.x, o.y, o.z])
                    .unwrap_or([0.0; 3]),
                rms_mm: c.marker_rms_m.get(i).copied().flatten().map(|r| r * 1e3),
                noise: noise.get(i).copied().flatten(),
            })
            .collect();
        Subject {
            marker_set: set_name.to_string(),
            source: source.to_string(),
            dims: c.dims,
            dims_sd_mm: c.dims_sd_m.map(|s| s * 1e3),
            condition: c.condition,
            frames_used: c.frames_used,
            rms_mm: c.rms_m * 1e3,
            markers,
            warnings: c.warnings.clone(),
        }
    }

    /// Reads and checks a subject file.
    pub fn load(path: &std::path::Path) -> Result<Subject, SubjectError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SubjectError::Io {
            path: p.clone(),
            source,
        })?;
        let s: Subject = ron::from_str(&text).map_err(|e| SubjectError::Parse {
            path: p.clone(),
            message: e.to_string(),
        })?;
        let finite = s.dims.iter().all(|d| d.is_finite() && *d > 0.0)
            && s.markers
                .iter()
                .all(|m| m.offset.iter().all(|v| v.is_finite()));
        if !finite {
            return Err(SubjectError::Invalid {
                path: p,
                reason: "dimensions must be positive and offsets finite".into(),
            });
        }
        Ok(s)
    }

    /// The subject as RON text.
    pub fn to_ron(&self) -> String {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .unwrap_or_else(|e| format!("// cannot serialise the subject: {e}"))
    }

    /// `set` with this subject's offsets applied by label (labels the subject lacks keep the
    /// set's position), and the labels of the subject that the set does not have.
    pub fn apply(&self, set: &MarkerSet) -> (MarkerSet, Vec<String>) {
        let mut out = set.clone();
        let mut unknown = Vec::new();
        for m in &self.markers {
            match set.index_of(&m.label) {
                Some(i) => {
                    let o = Vector3::from(m.offset);
                    out = out.with_point(i, set.points()[i].offset_by(o));
                }
                None => unknown.push(m.label.clone()),
            }
        }
        (out, unknown)
    }
}

/// Calibrates the dimensions and the offsets of the user markers of `set` on `frames` (a static
/// trial, or a trial without one): at most `window_frames` frames chosen as described in the
/// module documentation.
pub fn calibrate_frames(
    model: &Arc<Model>,
    set: &MarkerSet,
    cfg: &SolverConfig,
    frames: &[MarkerFrame],
    window_frames: usize,
) -> Result<Calibration, SolverError> {
    let offset_markers = if cfg.calibrate_offsets {
        user_markers(model, set.points())
    } else {
        Vec::new()
    };
    calibrate_window(
        model,
        set,
        cfg,
        frames,
        window_frames,
        None,
        &offset_markers,
    )
}

/// For each marker of `set`, its index in the labels of `frames` (those of the first frame).
pub(crate) fn label_index(set: &MarkerSet, frames: &[MarkerFrame]) -> Vec<Option<usize>> {
    let mut index = vec![None; set.len()];
    if let Some(f) = frames.first() {
        for (k, l) in f.labels.iter().enumerate() {
            if let Some(i) = set.index_of(l) {
                index[i].get_or_insert(k);
            }
        }
    }
    index
}

/// The position of the marker at `index` in `f`, if measured ([`is_measured`]).
pub(crate) fn measured(f: &MarkerFrame, index: Option<usize>) -> Option<Point3<f64>> {
    index
        .and_then(|k| f.markers.get(k).copied().flatten())
        .filter(is_measured)
}

/// The calibration of [`calibrate_frames`] with the dimensions held at `held_dims` when given
/// (the frames that choose the window solved with them, not with the adult prior's), and the
/// offsets of `offset_markers` fitted.
pub fn calibrate_window(
    model: &Arc<Model>,
    set: &MarkerSet,
    cfg: &SolverConfig,
    frames: &[MarkerFrame],
    window_frames: usize,
    held_dims: Option<[f64; 4]>,
    offset_markers: &[usize],
) -> Result<Calibration, SolverError> {
    let n = set.len();
    let mut solver = Solver::try_new(
        model.clone(),
        set.clone(),
        SolverConfig {
            dims: DimensionMode::Free,
            ..*cfg
        },
    )?;
    solver.fix_dims(held_dims.unwrap_or(DIMS_PRIOR.map(|p| p.0)));
    // Per frame: visible markers, and the solution when it converged.
    let mut candidates = Vec::with_capacity(frames.len());
    let mut solved = Vec::with_capacity(frames.len());
    for (k, f) in frames.iter().enumerate() {
        let p = solver.solve(f);
        let seen = solver
            .marker_residuals()
            .iter()
            .filter(|r| !r.is_nan())
            .count();
        if p.report.converged && seen >= crate::calibration::MIN_WINDOW_MARKERS {
            candidates.push((k, seen));
            solved.push(p.q);
        }
    }
    let most = candidates.iter().map(|c| c.1).max().unwrap_or(0);
    let keep: Vec<usize> = (0..candidates.len())
        .filter(|&c| candidates[c].1 + 1 >= most)
        .collect();
    let take = window_frames.max(1).min(keep.len());
    let mut window = Window::new(take, n);
    let index = label_index(set, frames);
    let mut positions = vec![Point3::origin(); n];
    let mut visible = vec![false; n];
    for j in 0..take {
        let c = keep[j * keep.len() / take];
        let f = &frames[candidates[c].0];
        for i in 0..n {
            let p = measured(f, index[i]);
            visible[i] = p.is_some();
            if let Some(p) = p {
                positions[i] = p;
            }
        }
        window.push(&solved[c], &positions, &visible);
    }
    let problem = Problem {
        model,
        base: set.points(),
        weights: set.weights(),
        offset_ridge: offset_markers
            .iter()
            .map(|&i| (RESIDUAL_SD_M / set.placement_sd(i)).powi(2))
            .collect(),
        offset_markers,
        held_dims,
        window: &window,
    };
    let mut bounds = *model.limits(cfg.limits);
    for (i, b) in bounds.iter_mut().enumerate().take(NQ) {
        if crate::angles::is_rotation(i) {
            *b = bip_model::Bounds::FREE;
        }
    }
    calibrate(&problem, &bounds, cfg)
}

/// The noise of each marker of `set` in `frames` recorded at `rate_hz` (`None`: a marker with
/// too few visible frames).
pub fn marker_noise(
    set: &MarkerSet,
    frames: &[MarkerFrame],
    rate_hz: f64,
) -> Vec<Option<MarkerNoise>> {
    let index = label_index(set, frames);
    let half = ((JITTER_WINDOW_S * rate_hz / 2.0).round() as usize).max(1);
    (0..set.len())
        .map(|i| {
            let k = index[i]?;
            // Runs of consecutive visible frames.
            let mut runs: Vec<Vec<Point3<f64>>> = vec![Vec::new()];
            for f in frames {
                match measured(f, Some(k)) {
                    Some(p) => {
                        runs.last_mut().map(|r| r.push(p));
                    }
                    None => {
                        if runs.last().is_some_and(|r| !r.is_empty()) {
                            runs.push(Vec::new());
                        }
                    }
                }
            }
            let (mut sum2, mut count) = (0.0, 0usize);
            for run in runs.iter().filter(|r| r.len() > 2 * half) {
                for t in half..run.len() - half {
                    let mean = run[t - half..=t + half]
                        .iter()
                        .fold(Vector3::zeros(), |a, p| a + p.coords)
                        / (2 * half + 1) as f64;
                    sum2 += (run[t].coords - mean).norm_squared();
                    count += 1;
                }
            }
            if count == 0 {
                return None;
            }
            let longest = runs.iter().max_by_key(|r| r.len())?;
            Some(MarkerNoise {
                jitter_mm: (sum2 / (3 * count) as f64).sqrt() * 1e3,
                peak_hz: spectrum_peak(&longest[..longest.len().min(SPECTRUM_SAMPLES)], rate_hz),
            })
        })
        .collect()
}

/// The strongest non-zero frequency of `run` (mean removed, power summed over the axes).
fn spectrum_peak(run: &[Point3<f64>], rate_hz: f64) -> f64 {
    let n = run.len();
    if n < 4 {
        return 0.0;
    }
    let mean = run.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n as f64;
    let (mut best, mut best_power) = (0, -1.0);
    for f in 1..=n / 2 {
        let mut power = 0.0;
        for axis in 0..3 {
            let (mut re, mut im) = (0.0, 0.0);
            for (t, p) in run.iter().enumerate() {
                let phase = std::f64::consts::TAU * (f * t) as f64 / n as f64;
                let v = p.coords[axis] - mean[axis];
                re += v * phase.cos();
                im -= v * phase.sin();
            }
            power += re * re + im * im;
        }
        if power > best_power {
            best_power = power;
            best = f;
        }
    }
    best as f64 * rate_hz / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 Hz sway with white jitter: the peak is at 3 Hz and the jitter near the noise.
    #[test]
    fn noise_of_a_swaying_jittering_marker() {
        let model = Model::bip2000();
        let set = MarkerSet::report13(&model);
        let labels = set.labels().clone();
        let rate = 100.0;
        let mut state = 12345u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let frames: Vec<MarkerFrame> = (0..400)
            .map(|k| {
                let t = k as f64 / rate;
                let mut f = MarkerFrame::empty(labels.clone(), t, k);
                let sway = 0.002 * (std::f64::consts::TAU * 3.0 * t).sin();
                // Uniform noise of ±1.73 mm: 1 mm standard deviation per axis.
                let j = Vector3::new(uniform(), uniform(), uniform()) * 0.00346;
                f.markers[0] = Some(Point3::new(sway, 1.0, 0.0) + j);
                f
            })
            .collect();
        let noise = marker_noise(&set, &frames, rate);
        let n0 = noise[0].expect("marker 0 is visible");
        assert!((n0.peak_hz - 3.0).abs() < 0.3, "{n0:?}");
        // The moving average keeps some of the jitter out: between 0.8 and 1.1 mm.
        assert!(n0.jitter_mm > 0.8 && n0.jitter_mm < 1.1, "{n0:?}");
        assert!(noise[1].is_none());
    }
}
