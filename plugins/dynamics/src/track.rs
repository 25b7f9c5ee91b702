//! The simulated run kept for scrubbing and plots: one compact sample every
//! [`SAMPLE_INTERVAL_S`] of simulated time (and at every fall), in `f32`, in fixed-size chunks
//! that are allocated once and never moved.
//!
//! A sample is 248 bytes, so an hour simulated costs 179 MB at 200 samples per second. Showing a
//! time is a lookup of the sample at or before it, never a re-simulation: the state on screen is
//! the one the run went through, whichever way the playhead moved.

use crate::contact::FrameDynamics;
use crate::rnea::NV;
use crate::sim::{EventKind, NJ, SimState};

/// Simulated time between two samples [s] (200 per second).
pub const SAMPLE_INTERVAL_S: f64 = 0.005;

/// Samples per chunk (~1 MB, 20 s simulated).
const CHUNK: usize = 4096;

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
            residual_n: kinematic.residual_force.norm() as f32,
            assist_n: state.assist.force.norm() as f32,
            joint_rms: 0.0,
            pelvis_error: state.pelvis_error as f32,
            event: state.event,
        };
        f32s(&state.q[..NV], &mut s.q);
        f32s(&state.tau[..NJ], &mut s.tau);
        f32s(&kinematic.tau[..NJ], &mut s.tau_kinematic);
        let sq: f64 = (0..NJ).map(|i| (state.q[i] - reference[i]).powi(2)).sum();
        s.joint_rms = (sq / NJ as f64).sqrt() as f32;
        s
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
