//! The simulated run kept for scrubbing and plots: one compact sample every
//! [`SAMPLE_INTERVAL_S`] of simulated time (and at every fall), in `f32`, in fixed-size chunks
//! that are allocated once and never moved.
//!
//! A sample is 272 bytes, so an hour simulated costs 196 MB at 200 samples per second. Showing a
//! time is a lookup of the sample at or before it, never a re-simulation: the state on screen is
//! the one the run went through, whichever way the playhead moved.
//!
//! Each foot's ground force is kept twice, simulated and estimated from the kinematics: its
//! vertical part in `f32` ([`TrackSample::grf_simulated`], [`TrackSample::grf_kinematic`]), the
//! rest in a 6-byte [`FootPressure`] (the horizontal part as a fraction of the vertical one, the
//! centre of pressure in millimetres from the pelvis's q16, q18); [`TrackSample::ground_force`]
//! gives both back as an arrow in world axes.

use crate::contact::FrameDynamics;
use crate::rnea::NV;
use crate::sim::{EventKind, NJ, SimState};

/// Simulated time between two samples [s] (200 per second).
pub const SAMPLE_INTERVAL_S: f64 = 0.005;

/// Samples per chunk (~1 MB, 20 s simulated).
const CHUNK: usize = 4096;

/// Which of a sample's two ground forces of a foot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceSource {
    /// The simulated contact.
    Simulated,
    /// The contact forces that best explain the kinematics (the inverse dynamics' contact solve).
    Kinematic,
}

/// A foot's ground reaction force as drawn: `force` [N] applied at `cop` [m], world (model) axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundArrow {
    /// Centre of pressure, on the ground plane.
    pub cop: [f32; 3],
    /// Ground reaction force on the foot.
    pub force: [f32; 3],
}

/// A foot's ground force beside its vertical part, in 6 bytes: the horizontal part (world X, Z)
/// over the vertical one in steps of 1/100 (saturating at ±1.27, beyond any friction
/// coefficient used; the error is at most 0.5 % of the vertical force), and the centre of
/// pressure (world X, Z) relative to the simulated pelvis position (q16, q18) in millimetres
/// (saturating at ±32.767 m).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FootPressure {
    ratio: [i8; 2],
    cop_mm: [i16; 2],
}

/// `cop_mm` of a foot without a centre of pressure.
const NO_COP: i16 = i16::MIN;

impl FootPressure {
    /// No contact.
    pub const NONE: Self = Self {
        ratio: [0; 2],
        cop_mm: [NO_COP; 2],
    };

    /// `force` [N] at `cop` [m] (world) relative to the pelvis at `pelvis` (world X, Z) [m].
    fn new(force: &nalgebra::Vector3<f64>, cop: [f64; 2], pelvis: [f64; 2]) -> Self {
        let ratio = |h: f64| (100.0 * h / force.y).round().clamp(-127.0, 127.0) as i8;
        let mm = |x: f64, p: f64| millimetres(x - p).max(-i16::MAX);
        if force.y > 0.0 {
            Self {
                ratio: [ratio(force.x), ratio(force.z)],
                cop_mm: [mm(cop[0], pelvis[0]), mm(cop[1], pelvis[1])],
            }
        } else {
            Self::NONE
        }
    }
}

impl Default for FootPressure {
    fn default() -> Self {
        Self::NONE
    }
}

/// `m` metres in millimetres, saturating (NaN gives 0).
fn millimetres(m: f64) -> i16 {
    (m * 1e3)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// The simulated robot at one time, and what the kinematics said at that time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackSample {
    /// Simulated time [s].
    pub time: f64,
    /// Simulated q1..q21 (model coordinates).
    pub q: [f32; NV],
    /// Joint torques of the simulation's controller τ1..τ15 [N·m].
    pub tau: [f32; NJ],
    /// Joint torques of the inverse dynamics of the kinematic replay [N·m].
    pub tau_kinematic: [f32; NJ],
    /// Vertical ground force on the right and left feet: the simulated contact [N].
    pub grf_simulated: [f32; 2],
    /// The same estimated from the kinematics (the contact forces that best explain them) [N].
    pub grf_kinematic: [f32; 2],
    /// The rest of the simulated ground force and its centre of pressure, right and left foot
    /// (read them with [`TrackSample::ground_force`]).
    pub pressure_simulated: [FootPressure; 2],
    /// The same estimated from the kinematics.
    pub pressure_kinematic: [FootPressure; 2],
    /// Height of the ground plane relative to the simulated pelvis height q17 [mm].
    pub ground_mm: i16,
    /// Magnitude of the kinematics' residual force at the pelvis [N].
    pub residual_n: f32,
    /// Magnitude of the simulation's assist force at the pelvis [N].
    pub assist_n: f32,
    /// RMS over q1..q15 of simulated − kinematic [rad].
    pub joint_rms: f32,
    /// Distance between the simulated and kinematic pelvis origins [m].
    pub pelvis_error: f32,
    /// The step that produced this sample ended in a fall or a non-finite state (the state is
    /// then the restarted one).
    pub event: Option<EventKind>,
}

impl TrackSample {
    /// The sample of simulated `state` given the kinematics' dynamics `kinematic` and the
    /// kinematic posture `reference` at that time.
    pub fn new(state: &SimState, kinematic: &FrameDynamics, reference: &[f64]) -> Self {
        let f32s = |v: &[f64], out: &mut [f32]| {
            for (o, x) in out.iter_mut().zip(v) {
                *o = *x as f32;
            }
        };
        let mut s = Self {
            time: state.time,
            q: [0.0; NV],
            tau: [0.0; NJ],
            tau_kinematic: [0.0; NJ],
            grf_simulated: state.feet.map(|f| f.force.y as f32),
            grf_kinematic: kinematic.feet.map(|f| f.force.y as f32),
            pressure_simulated: [FootPressure::NONE; 2],
            pressure_kinematic: [FootPressure::NONE; 2],
            ground_mm: 0,
            residual_n: kinematic.residual_force.norm() as f32,
            assist_n: state.assist.force.norm() as f32,
            joint_rms: 0.0,
            pelvis_error: state.pelvis_error as f32,
            event: state.event,
        };
        f32s(&state.q[..NV], &mut s.q);
        f32s(&state.tau[..NJ], &mut s.tau);
        f32s(&kinematic.tau[..NJ], &mut s.tau_kinematic);
        // Relative to the pelvis as stored, so that `ground_force` gives back what was measured.
        let pelvis = [15, 16, 17].map(|i| f64::from(s.q[i]));
        let horizontal = [pelvis[0], pelvis[2]];
        let mut ground = None;
        for (side, f) in state.feet.iter().enumerate() {
            if f.in_contact() {
                s.pressure_simulated[side] =
                    FootPressure::new(&f.force, [f.cop.x, f.cop.z], horizontal);
                ground = Some(f.cop.y);
            }
        }
        for (side, f) in kinematic.feet.iter().enumerate() {
            if let Some(cop) = f.cop {
                s.pressure_kinematic[side] =
                    FootPressure::new(&f.force, [cop.x, cop.z], horizontal);
                ground = ground.or(Some(cop.y));
            }
        }
        // Both contacts share the simulation's ground plane; without contact it is not needed.
        s.ground_mm = ground.map_or(0, |y| millimetres(y - pelvis[1]));
        let sq: f64 = (0..NJ).map(|i| (state.q[i] - reference[i]).powi(2)).sum();
        s.joint_rms = (sq / NJ as f64).sqrt() as f32;
        s
    }

    /// The ground reaction force on foot `foot` (0 right, 1 left) from `source`, as an arrow from
    /// its centre of pressure; `None` when that foot bears no weight (or `foot` > 1).
    pub fn ground_force(&self, source: ForceSource, foot: usize) -> Option<GroundArrow> {
        let (vertical, p) = match source {
            ForceSource::Simulated => {
                (self.grf_simulated.get(foot)?, self.pressure_simulated[foot])
            }
            ForceSource::Kinematic => {
                (self.grf_kinematic.get(foot)?, self.pressure_kinematic[foot])
            }
        };
        if p.cop_mm[0] == NO_COP {
            return None;
        }
        let at = |i: usize, mm: i16| self.q[i] + f32::from(mm) * 1e-3;
        Some(GroundArrow {
            cop: [
                at(15, p.cop_mm[0]),
                at(16, self.ground_mm),
                at(17, p.cop_mm[1]),
            ],
            force: [
                f32::from(p.ratio[0]) * 0.01 * vertical,
                *vertical,
                f32::from(p.ratio[1]) * 0.01 * vertical,
            ],
        })
    }

    /// The simulated posture with the body dimensions of `like` (q22..q25).
    pub fn posture(&self, like: &bip_model::Q) -> bip_model::Q {
        let mut q = *like;
        for (o, x) in q.iter_mut().zip(&self.q) {
            *o = *x as f64;
        }
        q
    }
}

/// The samples of a run, in time order.
#[derive(Default)]
pub struct SimTrack {
    chunks: Vec<Vec<TrackSample>>,
    len: usize,
}

impl SimTrack {
    /// An empty track.
    pub fn new() -> Self {
        Self::default()
    }

    /// Samples stored.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sample `i` (0 = the first).
    pub fn get(&self, i: usize) -> Option<&TrackSample> {
        (i < self.len).then(|| &self.chunks[i / CHUNK][i % CHUNK])
    }

    /// The first and last sample times [s].
    pub fn span(&self) -> Option<(f64, f64)> {
        Some((self.get(0)?.time, self.get(self.len.checked_sub(1)?)?.time))
    }

    /// Appends a sample later than the last one (an earlier or equal time is ignored: the run
    /// only moves forward; [`SimTrack::truncate_from`] rewinds it).
    pub fn push(&mut self, s: TrackSample) {
        if self.len > 0 && self.get(self.len - 1).is_some_and(|l| l.time >= s.time) {
            return;
        }
        if self.len == self.chunks.len() * CHUNK {
            self.chunks.push(Vec::with_capacity(CHUNK));
        }
        self.chunks[self.len / CHUNK].push(s);
        self.len += 1;
    }

    /// Index of the last sample at or before `t`, `None` before the first.
    pub fn index_at(&self, t: f64) -> Option<usize> {
        // Binary search over the samples' times (increasing).
        let (mut lo, mut hi) = (0, self.len);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.get(mid).is_some_and(|s| s.time <= t + 1e-9) {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo.checked_sub(1)
    }

    /// The sample at or before `t`.
    pub fn at(&self, t: f64) -> Option<&TrackSample> {
        self.get(self.index_at(t)?)
    }

    /// The sample at or before `t` if the track's last sample is at most `tolerance` [s] before
    /// `t`: what to show at `t`, `None` where not simulated (nearly) that far yet.
    pub fn covering(&self, t: f64, tolerance: f64) -> Option<&TrackSample> {
        let (_, last) = self.span()?;
        if t > last + tolerance + 1e-9 {
            return None;
        }
        self.at(t)
    }

    /// Drops the samples at `t` and after (a restart there).
    pub fn truncate_from(&mut self, t: f64) {
        let keep = self.index_at(t - 1e-6).map_or(0, |i| i + 1);
        self.len = keep;
        self.chunks.truncate(keep.div_ceil(CHUNK));
        let full = self.chunks.len().saturating_sub(1) * CHUNK;
        if let Some(last) = self.chunks.last_mut() {
            last.truncate(keep - full);
        }
    }

    /// Drops every sample.
    pub fn clear(&mut self) {
        self.chunks.clear();
        self.len = 0;
    }

    /// The samples with time in `[t0, t1]`, every `step`-th (≥ 1).
    pub fn range(&self, t0: f64, t1: f64, step: usize) -> impl Iterator<Item = &TrackSample> {
        let start = self.index_at(t0).unwrap_or(0);
        let end = self.index_at(t1).map_or(0, |i| i + 1);
        (start..end)
            .step_by(step.max(1))
            .filter_map(|i| self.get(i))
    }

    /// Heap memory of the track [bytes].
    pub fn heap_bytes(&self) -> usize {
        self.chunks
            .iter()
            .map(|c| c.capacity() * size_of::<TrackSample>())
            .sum()
    }
}
