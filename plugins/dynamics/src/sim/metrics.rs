//! Figures of a run, accumulated state by state: tracking error against the reference, the
//! assist (residual) wrench, contact quality and peak joint torques. No allocation per state.

use bip_model::Q;

use super::SimState;
use super::build::NJ;

/// Running sums and extremes over the states given to [`RunMetrics::add`].
#[derive(Clone, Debug, Default)]
pub struct RunMetrics {
    states: usize,
    joint_sq: f64,
    joint_max: f64,
    pelvis_sq: f64,
    pelvis_max: f64,
    force_sq: f64,
    force_peak: f64,
    moment_sq: f64,
    moment_peak: f64,
    slip_max: f64,
    penetration_max: f64,
    cop_outside: usize,
    torque_peak: [f64; NJ],
}

/// The figures of a run (SI units; angles in degrees).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunSummary {
    pub states: usize,
    pub joint_rms_deg: f64,
    pub joint_max_deg: f64,
    pub pelvis_rms_m: f64,
    pub pelvis_max_m: f64,
    pub force_peak_n: f64,
    pub force_rms_n: f64,
    pub moment_peak_nm: f64,
    pub moment_rms_nm: f64,
    pub foot_slip_m: f64,
    pub penetration_max_m: f64,
    pub cop_outside_frames: usize,
    pub torque_peak_nm: [f64; NJ],
}

impl RunMetrics {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a simulated state and the reference posture at its time.
    pub fn add(&mut self, s: &SimState, reference: &Q) {
        self.states += 1;
        for (i, peak) in self.torque_peak.iter_mut().enumerate() {
            let e = s.q[i] - reference[i];
            self.joint_sq += e * e;
            self.joint_max = self.joint_max.max(e.abs());
            *peak = peak.max(s.tau[i].abs());
        }
        let d = (0..3)
            .map(|c| (s.q[15 + c] - reference[15 + c]).powi(2))
            .sum::<f64>();
        self.pelvis_sq += d;
        self.pelvis_max = self.pelvis_max.max(d.sqrt());
        let (f, m) = (s.assist.force.norm(), s.assist.moment.norm());
        self.force_sq += f * f;
        self.force_peak = self.force_peak.max(f);
        self.moment_sq += m * m;
        self.moment_peak = self.moment_peak.max(m);
        for c in &s.feet {
            self.slip_max = self.slip_max.max(c.slip);
            self.penetration_max = self.penetration_max.max(c.penetration);
        }
        if s.feet.iter().any(|c| c.in_contact() && !c.cop_inside) {
            self.cop_outside += 1;
        }
    }

    /// The figures so far (zeros before any state).
    pub fn summary(&self) -> RunSummary {
        let n = self.states.max(1) as f64;
        RunSummary {
            states: self.states,
            joint_rms_deg: (self.joint_sq / (n * NJ as f64)).sqrt().to_degrees(),
            joint_max_deg: self.joint_max.to_degrees(),
            pelvis_rms_m: (self.pelvis_sq / n).sqrt(),
            pelvis_max_m: self.pelvis_max,
            force_peak_n: self.force_peak,
            force_rms_n: (self.force_sq / n).sqrt(),
            moment_peak_nm: self.moment_peak,
            moment_rms_nm: (self.moment_sq / n).sqrt(),
            foot_slip_m: self.slip_max,
            penetration_max_m: self.penetration_max,
            cop_outside_frames: self.cop_outside,
            torque_peak_nm: self.torque_peak,
        }
    }
}
