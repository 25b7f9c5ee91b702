//! Errors of a reconstructed q against the truth, in the report's metric and in physical ones.

use bip_model::{NQ, Q};
use serde::Serialize;
use std::f64::consts::{PI, TAU};

/// Joint angles q1..q15 and pelvis rotations q19..q21 (0-based indices).
const ANGLES: [usize; 18] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 18, 19, 20];
/// Pelvis translation q16..q18.
const PELVIS: [usize; 3] = [15, 16, 17];
/// Body dimensions q22..q25.
const DIMS: [usize; 4] = [21, 22, 23, 24];

/// How far a reconstruction is from the truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct QError {
    /// Largest error over the 18 angles (15 joints, 3 pelvis rotations), degrees.
    pub angle_max_deg: f64,
    /// RMS error over the same 18 angles, degrees.
    pub angle_rms_deg: f64,
    /// Error of the pelvis position (norm of q16..q18), mm.
    pub pelvis_mm: f64,
    /// Sum of the absolute errors of the 4 body dimensions, mm (the report's "erreur cumulée").
    pub dims_sum_mm: f64,
    /// The report's metric: Σ |Δq_i| over all 25 entries, rad and m mixed.
    pub report_l1: f64,
}

/// Difference of two angles, wrapped into (−π, π].
fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    if d > PI { d - TAU } else { d }
}

impl QError {
    pub fn of(q: &Q, truth: &Q) -> QError {
        QError::excluding(q, truth, 0)
    }

    /// As [`QError::of`], but the angles whose bit is set in `skip` (bit i: q_{i+1}) do not
    /// count in the angle errors (e.g. the DOFs no marker observes).
    pub fn excluding(q: &Q, truth: &Q, skip: u32) -> QError {
        let mut diff = [0.0; NQ];
        for i in 0..NQ {
            diff[i] = q[i] - truth[i];
        }
        for i in [18, 19, 20] {
            diff[i] = angle_diff(q[i], truth[i]);
        }
        let angles = || ANGLES.iter().filter(|&&i| skip & (1 << i) == 0);
        let n_angles = angles().count().max(1) as f64;
        let angle_sq: f64 = angles().map(|&i| diff[i] * diff[i]).sum();
        QError {
            angle_max_deg: angles()
                .map(|&i| diff[i].abs())
                .fold(0.0, f64::max)
                .to_degrees(),
            angle_rms_deg: (angle_sq / n_angles).sqrt().to_degrees(),
            pelvis_mm: 1e3
                * PELVIS
                    .iter()
                    .map(|&i| diff[i] * diff[i])
                    .sum::<f64>()
                    .sqrt(),
            dims_sum_mm: 1e3 * DIMS.iter().map(|&i| diff[i].abs()).sum::<f64>(),
            report_l1: diff.iter().map(|d| d.abs()).sum(),
        }
    }

    /// Entry-wise maximum (for worst cases over frames).
    pub fn max(self, o: QError) -> QError {
        QError {
            angle_max_deg: self.angle_max_deg.max(o.angle_max_deg),
            angle_rms_deg: self.angle_rms_deg.max(o.angle_rms_deg),
            pelvis_mm: self.pelvis_mm.max(o.pelvis_mm),
            dims_sum_mm: self.dims_sum_mm.max(o.dims_sum_mm),
            report_l1: self.report_l1.max(o.report_l1),
        }
    }

    /// False when any entry is NaN or infinite (a diverged reconstruction).
    pub fn is_finite(&self) -> bool {
        [
            self.angle_max_deg,
            self.angle_rms_deg,
            self.pelvis_mm,
            self.dims_sum_mm,
            self.report_l1,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// Mean of some errors, entry-wise (zero for none).
pub fn mean(errors: &[QError]) -> QError {
    let n = errors.len().max(1) as f64;
    let sum = |f: fn(&QError) -> f64| errors.iter().map(f).sum::<f64>() / n;
    QError {
        angle_max_deg: sum(|e| e.angle_max_deg),
        angle_rms_deg: sum(|e| e.angle_rms_deg),
        pelvis_mm: sum(|e| e.pelvis_mm),
        dims_sum_mm: sum(|e| e.dims_sum_mm),
        report_l1: sum(|e| e.report_l1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_pelvis_rotations_and_separates_units() {
        let truth = [0.0; NQ];
        let mut q = truth;
        q[19] = TAU - 0.01; // yaw one turn away: 0.01 rad error
        q[2] = 0.02; // knee
        q[16] = 0.003; // pelvis height
        q[22] = -0.002; // femur
        let e = QError::of(&q, &truth);
        assert!((e.angle_max_deg - 0.02f64.to_degrees()).abs() < 1e-9);
        assert!((e.pelvis_mm - 3.0).abs() < 1e-9);
        assert!((e.dims_sum_mm - 2.0).abs() < 1e-9);
        assert!((e.report_l1 - 0.035).abs() < 1e-9);
    }
}
