//! Prediction of the next posture, the warm start of every frame: constant acceleration
//! (second-order extrapolation) from the last solved frames.
//!
//! At 600 Hz the second-order prediction is within about 1e-6 rad of a smooth motion, so a
//! single Gauss-Newton step reaches the solution. Velocity and acceleration are re-estimated
//! from each solved frame. Along directions the markers did not observe (held by the prior) the
//! acceleration is dropped and the velocity decays with a time constant, as on frames that only
//! held the prediction, so an unobserved DOF keeps going where it was heading for a moment and
//! then stops instead of drifting away. Body dimensions are never extrapolated.
//!
//! A held frame (too few markers, e.g. the empty frames a recorder writes for frames a device
//! skipped) is not a measurement: the prediction stays anchored on the last solved posture, and
//! the next velocity is measured from it across the held frames. Differencing against held
//! predictions instead feeds each prediction's error back into the next one, which diverges
//! when every other frame is empty.

use nalgebra::{SMatrix, SVector};

use bip_model::{DIMS_START, NQ, Q};

use crate::angles::{difference, wrap_q};

/// How the prediction of a frame was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// No usable history: the caller starts from standing.
    Cold,
    /// From the last solved posture, extrapolated.
    Warm,
}

/// State of the predictor: the last solved posture, its velocity and acceleration.
#[derive(Clone, Debug, Default)]
pub struct Predictor {
    last: Option<(f64, Q)>,
    velocity: [f64; NQ],
    acceleration: [f64; NQ],
    /// Whether `velocity` was measured between the last two solved frames, with no frame held
    /// since (needed for an acceleration).
    has_velocity: bool,
    /// Time up to which the velocity has decayed on held frames.
    decayed_to: f64,
}

impl Predictor {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the history (the next frame starts cold).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Prediction at time `t` into `out`; `Cold` (and `out` untouched) without a history or
    /// after a gap longer than `max_gap_s`.
    pub fn predict(&self, t: f64, max_gap_s: f64, out: &mut Q) -> Start {
        let Some((t_last, q_last)) = self.last else {
            return Start::Cold;
        };
        let dt = t - t_last;
        if !(dt.is_finite() && dt.abs() <= max_gap_s) {
            return Start::Cold;
        }
        let dt = dt.max(0.0);
        for i in 0..NQ {
            // Backward differences: the velocity is that of the last interval, so a
            // quadratic motion is extrapolated exactly by q + (v + a·dt)·dt.
            out[i] = q_last[i] + (self.velocity[i] + self.acceleration[i] * dt) * dt;
        }
        wrap_q(out);
        Start::Warm
    }

    /// Records the solved posture `q` at time `t`. `unobserved` projects onto the directions
    /// held by the prior on this frame: there the acceleration is dropped and the velocity
    /// decays by `exp(−dt/τ)`.
    pub fn update(&mut self, t: f64, q: &Q, unobserved: Option<&SMatrix<f64, NQ, NQ>>, tau_s: f64) {
        let mut measured = false;
        if let Some((t_last, q_last)) = self.last {
            let dt = t - t_last;
            if dt.is_finite() && dt > 0.0 {
                let d = difference(q, &q_last);
                let mut velocity = [0.0; NQ];
                let mut acceleration = [0.0; NQ];
                for i in 0..DIMS_START {
                    velocity[i] = d[i] / dt;
                    if self.has_velocity {
                        acceleration[i] = (velocity[i] - self.velocity[i]) / dt;
                    }
                }
                if let Some(p) = unobserved {
                    let keep = (-dt / tau_s).exp();
                    let v = SVector::<f64, NQ>::from(velocity);
                    let a = SVector::<f64, NQ>::from(acceleration);
                    velocity = (v - p * v * (1.0 - keep)).into();
                    acceleration = (a - p * a).into();
                }
                self.velocity = velocity;
                self.acceleration = acceleration;
                measured = true;
            }
        }
        self.has_velocity = measured;
        self.last = Some((t, *q));
        self.decayed_to = t;
    }

    /// Records a frame at `t` that only held the prediction: no acceleration, the velocity
    /// decays, and the next frames are still predicted from the last solved posture.
    pub fn hold(&mut self, t: f64, tau_s: f64) {
        if self.last.is_some() {
            let dt = (t - self.decayed_to).max(0.0);
            let keep = (-dt / tau_s).exp();
            for v in &mut self.velocity {
                *v *= keep;
            }
            self.decayed_to = self.decayed_to.max(t);
        }
        self.acceleration = [0.0; NQ];
        self.has_velocity = false;
    }

    /// Records `q` at `t` as a new start, at rest: a restart found it away from the
    /// trajectory so far (another minimum of the fit), and the jump to it is not a velocity.
    pub fn restart(&mut self, t: f64, q: &Q) {
        *self = Self::default();
        self.last = Some((t, *q));
        self.decayed_to = t;
    }

    /// Replaces the body dimensions of the stored posture (after a calibration).
    pub fn set_dims(&mut self, dims: &[f64; 4]) {
        if let Some((_, q)) = &mut self.last {
            q[DIMS_START..].copy_from_slice(dims);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extrapolates_at_constant_acceleration_and_decays_when_held() {
        let mut p = Predictor::new();
        let mut out = [0.0; NQ];
        assert_eq!(p.predict(0.0, 0.5, &mut out), Start::Cold);
        let mut q = [0.0; NQ];
        p.update(0.0, &q, None, 0.05);
        q[3] = 0.01;
        q[22] = 0.5; // dimensions never get a velocity
        p.update(0.01, &q, None, 0.05);
        assert_eq!(p.predict(0.02, 0.5, &mut out), Start::Warm);
        assert!((out[3] - 0.02).abs() < 1e-12 && out[22] == 0.5);
        p.hold(0.02, 0.05);
        let mut next = [0.0; NQ];
        p.predict(0.03, 0.5, &mut next);
        let step = next[3] - out[3];
        assert!(step > 0.0 && step < 0.01 * (-0.2f64).exp() + 1e-12);
        assert_eq!(p.predict(1.0, 0.5, &mut next), Start::Cold);
        // A restart: predicted at rest from there.
        q[3] = 0.5;
        p.restart(1.0, &q);
        assert_eq!(p.predict(1.01, 0.5, &mut next), Start::Warm);
        assert_eq!(next, q);
    }

    #[test]
    fn quadratic_motion_is_extrapolated_exactly() {
        let mut p = Predictor::new();
        let mut q = [0.0; NQ];
        for k in 0..3 {
            let t = k as f64 * 0.01;
            q[4] = t * t;
            p.update(t, &q, None, 0.05);
        }
        let mut out = [0.0; NQ];
        p.predict(0.03, 0.5, &mut out);
        assert!((out[4] - 0.0009).abs() < 1e-15, "{}", out[4]);
    }

    #[test]
    fn velocity_decays_only_along_unobserved_directions() {
        let mut p = Predictor::new();
        let mut q = [0.0; NQ];
        p.update(0.0, &q, None, 0.05);
        q[0] = 0.01;
        q[1] = 0.01;
        let mut proj = SMatrix::<f64, NQ, NQ>::zeros();
        proj[(0, 0)] = 1.0;
        p.update(0.01, &q, Some(&proj), 0.01);
        let mut out = [0.0; NQ];
        p.predict(0.02, 0.5, &mut out);
        assert!((out[1] - 0.02).abs() < 1e-12);
        assert!((out[0] - (0.01 + 0.01 * (-1.0f64).exp())).abs() < 1e-12);
    }
}
