//! A synthetic walking subject: ground-truth postures of BIP2000 walking, and the marker frames
//! an optical tracker would see (noise, occlusions), reproducible from a seed.
//!
//! The joint, pelvis and trunk curves are smooth periodic functions of the gait phase
//! ([`gait`]); the pelvis height is derived from the feet so that the lowest sole point touches
//! the ground; the markers are the model's tags seen through forward kinematics of the truth.
//!
//! ```no_run
//! use bip_capture::synthetic::{Subject, SubjectConfig};
//! let mut subject = Subject::new(bip_model::Model::bip2000(), SubjectConfig::default()).unwrap();
//! let frame = subject.frame(10);
//! let truth = subject.truth(10);
//! assert_eq!(frame.markers.len(), 13);
//! assert!(truth[2] >= 0.0); // right knee flexion
//! ```

mod fourier;
mod gait;
mod occlusion;

pub use occlusion::{Occlusion, OcclusionPlan, OcclusionWindow};

use crate::MarkerFrame;
use bip_model::{BodyPoint, Data, LimitSet, Model, NQ, Q};
use fourier::Fourier;
use gait::GaitCurves;
use occlusion::{check_non_negative, check_positive};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::sync::Arc;

/// The 13 tags kept by the 2002 report (tag numbers, 1-based as in the report).
pub const REPORT_TAGS: [usize; 13] = [1, 2, 5, 6, 7, 8, 9, 10, 11, 12, 16, 18, 19];
/// Tags on the soles of the feet (toes, heels, sole centres), used to keep the feet on the ground.
pub const SOLE_TAGS: [usize; 10] = [1, 2, 3, 4, 11, 12, 13, 14, 20, 21];
/// Body dimensions of the default subject (q22..q25: hip half-width, femur, tibia, ankle
/// height), deliberately not the model's nominal ones.
pub const DEFAULT_DIMS: [f64; 4] = [0.105, 0.43, 0.42, 0.075];

/// Default cadence (steps per minute).
pub const NATURAL_CADENCE_SPM: f64 = 110.0;
/// Walking speed at which the stance foot of the gait curves stays in place at
/// [`NATURAL_CADENCE_SPM`] (step length 0.61 m; measured on the stance ankle at mid-stance).
pub const NATURAL_SPEED_MPS: f64 = 1.12;

/// Phases sampled over one cycle to derive the pelvis height from the feet.
const HEIGHT_SAMPLES: usize = 240;
/// Harmonics kept in the pelvis height curve.
const HEIGHT_HARMONICS: usize = 24;
/// Phases sampled to check the curves against the joint limits.
const LIMIT_SAMPLES: usize = 200;

/// Errors of the synthetic subject's configuration.
#[derive(Debug, thiserror::Error)]
pub enum SyntheticError {
    #[error("{field} must be {expected}, got {value}")]
    InvalidParameter {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("tag number {tag} is not a tag of the model (1..={max})")]
    UnknownTag { tag: usize, max: usize },
    #[error("tag number {tag} is listed twice")]
    DuplicateTag { tag: usize },
    #[error("the occlusion pattern names marker {label:?}, which the subject does not carry")]
    UnknownMarker { label: String },
    #[error(
        "occlusion window of {label}: start {start_s} s must be finite and before end {end_s} s"
    )]
    BadWindow {
        label: String,
        start_s: f64,
        end_s: f64,
    },
    #[error(
        "{name} reaches {value:.4} at phase {phase:.3}, outside the human range [{lo:.4}, {hi:.4}]"
    )]
    OutOfLimits {
        name: String,
        value: f64,
        phase: f64,
        lo: f64,
        hi: f64,
    },
}

/// How the synthetic subject walks and how it is observed.
#[derive(Clone, Debug, PartialEq)]
pub struct SubjectConfig {
    /// Mean walking speed (m/s); the pelvis advances along +X unless `treadmill`. The
    /// default, [`NATURAL_SPEED_MPS`], is the speed at which the stance foot does not slide
    /// with the default cadence; other speeds make the feet skate a little.
    pub speed_mps: f64,
    /// Steps per minute (two steps per gait cycle).
    pub cadence_spm: f64,
    /// Walk in place (the pelvis keeps only its small fluctuations about X = 0).
    pub treadmill: bool,
    /// Frame rate of the marker stream (Hz); 600 is the OPTOTRAK's.
    pub rate_hz: f64,
    /// Body dimensions q22..q25 (m).
    pub dims: [f64; 4],
    /// Standard deviation of the Gaussian noise on every marker coordinate (m).
    pub noise_std_m: f64,
    pub occlusion: Occlusion,
    pub seed: u64,
    /// Tag numbers (1..=25) carried as markers, labelled "T01".."T25".
    pub tags: Vec<usize>,
    /// Length of the stream (s): the iterator's end and the span of random gaps.
    pub duration_s: f64,
}

impl Default for SubjectConfig {
    fn default() -> Self {
        SubjectConfig {
            speed_mps: NATURAL_SPEED_MPS,
            cadence_spm: NATURAL_CADENCE_SPM,
            treadmill: false,
            rate_hz: 600.0,
            dims: DEFAULT_DIMS,
            noise_std_m: 0.0,
            occlusion: Occlusion::None,
            seed: 0,
            tags: REPORT_TAGS.to_vec(),
            duration_s: 10.0,
        }
    }
}

/// The walking subject: truth and marker frames for any frame number.
pub struct Subject {
    model: Arc<Model>,
    config: SubjectConfig,
    gait: GaitCurves,
    /// Pelvis height q17 as a function of the phase.
    height: Fourier,
    points: Vec<BodyPoint>,
    labels: Arc<[String]>,
    plan: OcclusionPlan,
    noise: Option<Normal<f64>>,
    data: Data,
    n_frames: u64,
    cursor: u64,
}

impl Subject {
    pub fn new(model: Arc<Model>, config: SubjectConfig) -> Result<Subject, SyntheticError> {
        check_non_negative("speed_mps", config.speed_mps)?;
        check_positive("cadence_spm", config.cadence_spm)?;
        check_positive("rate_hz", config.rate_hz)?;
        check_positive("duration_s", config.duration_s)?;
        check_non_negative("noise_std_m", config.noise_std_m)?;
        for (k, &d) in config.dims.iter().enumerate() {
            check_positive(["dims[0]", "dims[1]", "dims[2]", "dims[3]"][k], d)?;
        }
        let n_tags = model.n_tags();
        for (k, &tag) in config.tags.iter().enumerate() {
            if tag == 0 || tag > n_tags {
                return Err(SyntheticError::UnknownTag { tag, max: n_tags });
            }
            if config.tags[..k].contains(&tag) {
                return Err(SyntheticError::DuplicateTag { tag });
            }
        }
        let points = config
            .tags
            .iter()
            .map(|&t| model.tag_point(t - 1))
            .collect();
        let labels: Arc<[String]> = config.tags.iter().map(|t| format!("T{t:02}")).collect();
        let n_frames = (config.duration_s * config.rate_hz).round().max(1.0) as u64;
        let plan = OcclusionPlan::new(
            &config.occlusion,
            &labels,
            config.rate_hz,
            n_frames,
            config.seed,
        )?;
        let noise = (config.noise_std_m > 0.0)
            .then(|| Normal::new(0.0, config.noise_std_m))
            .and_then(Result::ok);
        let gait = GaitCurves::normal();
        let mut data = model.new_data();
        let height = ground_contact_height(&model, &mut data, &gait, &config.dims);
        let subject = Subject {
            model,
            config,
            gait,
            height,
            points,
            labels,
            plan,
            noise,
            data,
            n_frames,
            cursor: 0,
        };
        subject.check_limits()?;
        Ok(subject)
    }

    pub fn config(&self) -> &SubjectConfig {
        &self.config
    }
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    pub fn labels(&self) -> Arc<[String]> {
        self.labels.clone()
    }
    /// The body points of the markers, in label order.
    pub fn points(&self) -> &[BodyPoint] {
        &self.points
    }
    pub fn rate_hz(&self) -> f64 {
        self.config.rate_hz
    }
    /// Frames in the stream (`duration_s × rate_hz`).
    pub fn len(&self) -> u64 {
        self.n_frames
    }
    pub fn is_empty(&self) -> bool {
        self.n_frames == 0
    }
    pub fn occlusion_plan(&self) -> &OcclusionPlan {
        &self.plan
    }

    /// Gait cycles per second.
    pub fn stride_hz(&self) -> f64 {
        self.config.cadence_spm / 120.0
    }

    /// Ground-truth posture of frame `i`.
    pub fn truth(&self, i: u64) -> Q {
        self.truth_at(i as f64 / self.config.rate_hz)
    }

    /// Ground-truth posture at time `t` (s); phase 0 (right heel strike) at t = 0.
    pub fn truth_at(&self, t: f64) -> Q {
        let phase = t * self.stride_hz();
        let mut q = [0.0; NQ];
        self.gait.pose(phase, &mut q);
        if !self.config.treadmill {
            q[gait::PELVIS_X] += self.config.speed_mps * t;
        }
        q[gait::PELVIS_Y] = self.height.eval(phase);
        q[21..25].copy_from_slice(&self.config.dims);
        q
    }

    /// Noise-free marker positions at posture `q`, in label order, written into `out`.
    pub fn true_positions(&mut self, q: &Q, out: &mut [nalgebra::Point3<f64>]) {
        self.model.forward_kinematics(&mut self.data, q);
        for (o, p) in out.iter_mut().zip(&self.points) {
            *o = self.model.point_position(&self.data, q, p);
        }
    }

    /// The marker frame `i` as the tracker sees it: FK of the truth, plus noise, minus the
    /// occluded markers.
    pub fn frame(&mut self, i: u64) -> MarkerFrame {
        let q = self.truth(i);
        let mut frame = MarkerFrame::empty(self.labels.clone(), i as f64 / self.config.rate_hz, i);
        self.model.forward_kinematics(&mut self.data, &q);
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed);
        rng.set_stream(i);
        for (k, slot) in frame.markers.iter_mut().enumerate() {
            let mut p = self.model.point_position(&self.data, &q, &self.points[k]);
            if let Some(normal) = &self.noise {
                for c in p.coords.iter_mut() {
                    *c += normal.sample(&mut rng);
                }
            }
            if !self.plan.is_hidden(k, i) {
                *slot = Some(p);
            }
        }
        frame
    }

    /// Moves the iterator to frame `i`.
    pub fn seek(&mut self, i: u64) {
        self.cursor = i;
    }

    /// Every q1..q21 curve (sampled over one cycle) within the model's human limits.
    fn check_limits(&self) -> Result<(), SyntheticError> {
        let limits = self.model.limits(LimitSet::Human);
        let period = 1.0 / self.stride_hz();
        for k in 0..LIMIT_SAMPLES {
            let phase = k as f64 / LIMIT_SAMPLES as f64;
            let q = self.truth_at(phase * period);
            for (j, b) in limits.iter().enumerate() {
                // The forward progression grows without bound by design; it has no limit.
                if j == gait::PELVIS_X && !self.config.treadmill {
                    continue;
                }
                if q[j] < b.lo || q[j] > b.hi {
                    return Err(SyntheticError::OutOfLimits {
                        name: self.model.q_name(j).to_string(),
                        value: q[j],
                        phase,
                        lo: b.lo,
                        hi: b.hi,
                    });
                }
            }
        }
        Ok(())
    }
}

impl Iterator for Subject {
    type Item = MarkerFrame;
    fn next(&mut self) -> Option<MarkerFrame> {
        if self.cursor >= self.n_frames {
            return None;
        }
        let frame = self.frame(self.cursor);
        self.cursor += 1;
        Some(frame)
    }
}

/// The pelvis height q17 over one cycle that puts the lowest sole point of either foot on the
/// ground (y = 0), as a smooth Fourier series.
fn ground_contact_height(
    model: &Model,
    data: &mut Data,
    gait: &GaitCurves,
    dims: &[f64; 4],
) -> Fourier {
    let soles: Vec<BodyPoint> = SOLE_TAGS.iter().map(|&t| model.tag_point(t - 1)).collect();
    let samples: Vec<f64> = (0..HEIGHT_SAMPLES)
        .map(|k| {
            let mut q = [0.0; NQ];
            gait.pose(k as f64 / HEIGHT_SAMPLES as f64, &mut q);
            q[21..25].copy_from_slice(dims);
            model.forward_kinematics(data, &q);
            let lowest = soles
                .iter()
                .map(|p| model.point_position(data, &q, p).y)
                .fold(f64::INFINITY, f64::min);
            -lowest
        })
        .collect();
    Fourier::fit_samples(&samples, HEIGHT_HARMONICS)
}
