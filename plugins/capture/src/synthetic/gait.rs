//! Joint, pelvis and trunk curves of normal walking, as functions of the gait phase.
//!
//! Phase 0 is the right heel strike; the left leg follows the same curves half a cycle later.
//! The keypoints are the usual normal-gait values (hip flexed ~30° at heel strike, ~10° of
//! extension at 50 %; knee 15–20° in loading response and ~65° in swing; ankle plantarflexed
//! ~25° at toe-off; small frontal and transverse motions), written in clinical terms and turned
//! into BIP2000 coordinates with the signs of the model: hip flexion is negative q4/q8, knee
//! flexion positive q3/q7, plantar flexion positive q2/q6. Each curve is a smooth Fourier series.
//! The pelvis height (q17) is not a curve here: the subject derives it from the feet.

use super::fourier::Fourier;
use bip_model::Q;

/// Harmonics kept in the joint curves.
const HARMONICS: usize = 8;

/// One curve: which q it drives (right side, and the mirrored left side if any), with the
/// factor that turns the clinical keypoints into q units (rad or m, with the model's sign).
struct CurveSpec {
    right: usize,
    left: Option<usize>,
    scale: f64,
    keys: &'static [(f64, f64)],
}

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Hip flexion (deg, + flexion).
const HIP_FLEXION: &[(f64, f64)] = &[
    (0.0, 30.0),
    (10.0, 27.0),
    (20.0, 18.0),
    (30.0, 8.0),
    (40.0, -3.0),
    (50.0, -11.0),
    (55.0, -9.0),
    (62.0, 0.0),
    (70.0, 14.0),
    (78.0, 26.0),
    (86.0, 31.0),
    (93.0, 30.0),
    (100.0, 30.0),
];
/// Knee flexion (deg, + flexion).
const KNEE_FLEXION: &[(f64, f64)] = &[
    (0.0, 4.0),
    (6.0, 12.0),
    (14.0, 18.0),
    (22.0, 14.0),
    (32.0, 6.0),
    (40.0, 4.0),
    (47.0, 7.0),
    (54.0, 18.0),
    (60.0, 37.0),
    (66.0, 58.0),
    (72.0, 66.0),
    (78.0, 58.0),
    (85.0, 37.0),
    (92.0, 12.0),
    (97.0, 4.0),
    (100.0, 4.0),
];
/// Ankle dorsiflexion (deg, + dorsiflexion, − plantar flexion).
const ANKLE_DORSIFLEXION: &[(f64, f64)] = &[
    (0.0, 0.0),
    (6.0, -6.0),
    (13.0, 1.0),
    (25.0, 6.0),
    (40.0, 10.0),
    (48.0, 8.0),
    (54.0, 0.0),
    (59.0, -16.0),
    (63.0, -27.0),
    (67.0, -19.0),
    (75.0, -4.0),
    (82.0, 1.0),
    (90.0, 1.0),
    (100.0, 0.0),
];
/// Hip abduction (deg, + abduction): adducted in stance, abducted in swing.
const HIP_ABDUCTION: &[(f64, f64)] = &[
    (0.0, -2.0),
    (15.0, -7.0),
    (30.0, -5.0),
    (45.0, -2.0),
    (55.0, 0.0),
    (65.0, 5.0),
    (75.0, 4.0),
    (90.0, 0.0),
    (100.0, -2.0),
];
/// Hip external rotation (deg): internal in stance, external in swing.
const HIP_EXTERNAL_ROTATION: &[(f64, f64)] = &[
    (0.0, 0.0),
    (20.0, -4.0),
    (45.0, -2.0),
    (60.0, 3.0),
    (75.0, 5.0),
    (90.0, 2.0),
    (100.0, 0.0),
];
/// Ankle eversion (deg, + eversion).
const ANKLE_EVERSION: &[(f64, f64)] = &[
    (0.0, -2.0),
    (15.0, 4.0),
    (40.0, 3.0),
    (55.0, 0.0),
    (65.0, -4.0),
    (80.0, -2.0),
    (100.0, -2.0),
];
/// Pelvis roll q19 (deg, + raises the left side): the swing side drops.
const PELVIS_ROLL: &[(f64, f64)] = &[
    (0.0, 0.0),
    (15.0, -4.0),
    (30.0, -2.0),
    (50.0, 0.0),
    (65.0, 4.0),
    (80.0, 2.0),
    (100.0, 0.0),
];
/// Pelvis yaw q20 (deg, + turns left, i.e. brings the right hip forward).
const PELVIS_YAW: &[(f64, f64)] = &[
    (0.0, 5.0),
    (25.0, 0.0),
    (50.0, -5.0),
    (75.0, 0.0),
    (100.0, 5.0),
];
/// Pelvis pitch q21 (deg, + leans back): twice per cycle.
const PELVIS_PITCH: &[(f64, f64)] = &[
    (0.0, 1.0),
    (25.0, -1.0),
    (50.0, 1.0),
    (75.0, -1.0),
    (100.0, 1.0),
];
/// Lateral sway q18 (m, + right): toward the stance leg.
const PELVIS_SWAY: &[(f64, f64)] = &[
    (0.0, 0.0),
    (28.0, 0.025),
    (50.0, 0.0),
    (78.0, -0.025),
    (100.0, 0.0),
];
/// Forward speed fluctuation of the pelvis about the mean progression (m).
const PELVIS_SURGE: &[(f64, f64)] = &[
    (0.0, 0.0),
    (12.5, 0.008),
    (25.0, 0.0),
    (37.5, -0.008),
    (50.0, 0.0),
    (62.5, 0.008),
    (75.0, 0.0),
    (87.5, -0.008),
    (100.0, 0.0),
];
/// Trunk yaw q13 (deg, + left): counter-rotates against the pelvis.
const TRUNK_YAW: &[(f64, f64)] = &[
    (0.0, -6.0),
    (25.0, 0.0),
    (50.0, 6.0),
    (75.0, 0.0),
    (100.0, -6.0),
];
/// Trunk lateral bend q14 (deg, + right): keeps the trunk upright over the rolling pelvis.
const TRUNK_BEND: &[(f64, f64)] = &[
    (0.0, 0.0),
    (15.0, 3.0),
    (30.0, 1.5),
    (50.0, 0.0),
    (65.0, -3.0),
    (80.0, -1.5),
    (100.0, 0.0),
];
/// Trunk sagittal q15 (deg, + extension): a slight forward lean, twice per cycle.
const TRUNK_EXTENSION: &[(f64, f64)] = &[
    (0.0, -1.0),
    (25.0, -3.0),
    (50.0, -1.0),
    (75.0, -3.0),
    (100.0, -1.0),
];

/// Index in Q of the pelvis forward translation (q16), which the surge curve drives.
pub(crate) const PELVIS_X: usize = 15;
/// Index in Q of the pelvis vertical translation (q17), set by the subject.
pub(crate) const PELVIS_Y: usize = 16;

const SPECS: [CurveSpec; 14] = [
    CurveSpec {
        right: 0,
        left: Some(4),
        scale: DEG,
        keys: ANKLE_EVERSION,
    },
    CurveSpec {
        right: 1,
        left: Some(5),
        scale: -DEG,
        keys: ANKLE_DORSIFLEXION,
    },
    CurveSpec {
        right: 2,
        left: Some(6),
        scale: DEG,
        keys: KNEE_FLEXION,
    },
    CurveSpec {
        right: 3,
        left: Some(7),
        scale: -DEG,
        keys: HIP_FLEXION,
    },
    CurveSpec {
        right: 8,
        left: Some(10),
        scale: DEG,
        keys: HIP_ABDUCTION,
    },
    CurveSpec {
        right: 9,
        left: Some(11),
        scale: DEG,
        keys: HIP_EXTERNAL_ROTATION,
    },
    CurveSpec {
        right: 12,
        left: None,
        scale: DEG,
        keys: TRUNK_YAW,
    },
    CurveSpec {
        right: 13,
        left: None,
        scale: DEG,
        keys: TRUNK_BEND,
    },
    CurveSpec {
        right: 14,
        left: None,
        scale: DEG,
        keys: TRUNK_EXTENSION,
    },
    CurveSpec {
        right: PELVIS_X,
        left: None,
        scale: 1.0,
        keys: PELVIS_SURGE,
    },
    CurveSpec {
        right: 17,
        left: None,
        scale: 1.0,
        keys: PELVIS_SWAY,
    },
    CurveSpec {
        right: 18,
        left: None,
        scale: DEG,
        keys: PELVIS_ROLL,
    },
    CurveSpec {
        right: 19,
        left: None,
        scale: DEG,
        keys: PELVIS_YAW,
    },
    CurveSpec {
        right: 20,
        left: None,
        scale: DEG,
        keys: PELVIS_PITCH,
    },
];

/// The fitted curves of one gait cycle.
pub(crate) struct GaitCurves {
    curves: Vec<(usize, Option<usize>, Fourier)>,
}

impl GaitCurves {
    pub(crate) fn normal() -> GaitCurves {
        let curves = SPECS
            .iter()
            .map(|s| {
                (
                    s.right,
                    s.left,
                    Fourier::fit_keypoints(s.keys, s.scale, HARMONICS),
                )
            })
            .collect();
        GaitCurves { curves }
    }

    /// Writes q1..q21 at `phase` (cycles since a right heel strike) into `q`: joint angles,
    /// pelvis rotations, lateral sway and the forward fluctuation (q16, without progression);
    /// q17 is left at 0 and the dimensions q22..q25 are not touched.
    pub(crate) fn pose(&self, phase: f64, q: &mut Q) {
        for (right, left, curve) in &self.curves {
            q[*right] = curve.eval(phase);
            if let Some(l) = left {
                q[*l] = curve.eval(phase - 0.5);
            }
        }
        q[PELVIS_Y] = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(q_index: usize) -> (f64, f64, f64, f64) {
        let gait = GaitCurves::normal();
        let mut q = [0.0; bip_model::NQ];
        let (mut lo, mut hi, mut at_lo, mut at_hi) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0);
        for k in 0..1000 {
            let phase = k as f64 / 1000.0;
            gait.pose(phase, &mut q);
            let v = q[q_index] / DEG;
            if v < lo {
                (lo, at_lo) = (v, phase);
            }
            if v > hi {
                (hi, at_hi) = (v, phase);
            }
        }
        (lo, at_lo, hi, at_hi)
    }

    #[test]
    fn sagittal_curves_have_normal_gait_peaks_with_model_signs() {
        // q4: hip flexion is negative. ~30° flexion near heel strike / late swing, ~10° extension at 50 %.
        let (lo, at_lo, hi, at_hi) = sweep(3);
        assert!(
            (-34.0..=-27.0).contains(&lo) && at_lo > 0.8,
            "hip flexion peak {lo} at {at_lo}"
        );
        assert!(
            (7.0..=13.0).contains(&hi) && (0.45..0.58).contains(&at_hi),
            "hip ext {hi} at {at_hi}"
        );
        // q3: knee ~65° in swing, never hyperextended.
        let (lo, _, hi, at_hi) = sweep(2);
        assert!(lo > 1.0, "knee min {lo}");
        assert!(
            (60.0..=70.0).contains(&hi) && (0.65..0.8).contains(&at_hi),
            "knee swing {hi} at {at_hi}"
        );
        // q2: plantar flexion positive, ~25° just after toe-off (~62 %).
        let (_, _, hi, at_hi) = sweep(1);
        assert!(
            (20.0..=28.0).contains(&hi) && (0.58..0.68).contains(&at_hi),
            "plantar {hi} at {at_hi}"
        );
    }

    #[test]
    fn left_leg_is_half_a_cycle_behind() {
        let gait = GaitCurves::normal();
        let (mut a, mut b) = ([0.0; bip_model::NQ], [0.0; bip_model::NQ]);
        gait.pose(0.13, &mut a);
        gait.pose(0.63, &mut b);
        for (r, l) in [(0, 4), (1, 5), (2, 6), (3, 7), (8, 10), (9, 11)] {
            assert!((a[r] - b[l]).abs() < 1e-12);
        }
    }
}
