//! Clinical joint angles from q, with their usual names and signs, and the one `.mot` writer.
//!
//! BIP's q follow the robot's axes (bip2000-model.md §1.2: q4 > 0 is hip *extension*, q2 > 0
//! plantar flexion, q9 > 0 abduction …). Gait labs report flexion, dorsiflexion, adduction,
//! internal rotation and inversion positive on both sides (Plug-in Gait, marker-protocols.md §5),
//! so each clinical angle is ± one q. They are BIP's joint angles, not a human model's: the
//! pelvis frame differs from a lab's (a constant offset in hip flexion), the knee is one hinge,
//! the ankle a two-axis cardan without subtalar joint.
//!
//! The `.mot` file (OpenSim's motion format) holds q1..q25 (degrees for angles, metres for
//! lengths) followed by the clinical angles (degrees); `solve` and the app both write it here,
//! and [`parse_mot`] reads it back (the window opens it as a replay without markers).

use std::fmt::Write as _;

use bip_model::{Model, NQ, Q, is_angle};

/// A clinical angle: its name, the 0-based q index it is read from, and the sign.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClinicalAngle {
    pub name: &'static str,
    pub q: usize,
    pub sign: f64,
}

const fn angle(name: &'static str, q: usize, sign: f64) -> ClinicalAngle {
    ClinicalAngle { name, q, sign }
}

/// The clinical angles, right side then left, then pelvis and trunk.
pub const CLINICAL_ANGLES: [ClinicalAngle; 16] = [
    angle("hip_flexion_r", 3, -1.0),
    angle("hip_adduction_r", 8, -1.0),
    angle("hip_rotation_r", 9, -1.0),
    angle("knee_flexion_r", 2, 1.0),
    angle("ankle_dorsiflexion_r", 1, -1.0),
    angle("ankle_inversion_r", 0, -1.0),
    angle("hip_flexion_l", 7, -1.0),
    angle("hip_adduction_l", 10, -1.0),
    angle("hip_rotation_l", 11, -1.0),
    angle("knee_flexion_l", 6, 1.0),
    angle("ankle_dorsiflexion_l", 5, -1.0),
    angle("ankle_inversion_l", 4, -1.0),
    angle("pelvis_tilt_anterior", 20, -1.0),
    angle("trunk_flexion", 14, -1.0),
    angle("trunk_bending_r", 13, 1.0),
    angle("trunk_rotation_l", 12, 1.0),
];

/// Index in [`CLINICAL_ANGLES`] of a clinical angle by name.
pub fn clinical_index(name: &str) -> Option<usize> {
    CLINICAL_ANGLES.iter().position(|a| a.name == name)
}

/// The clinical angles of `q` [rad], in [`CLINICAL_ANGLES`] order.
pub fn clinical_angles(q: &Q) -> [f64; CLINICAL_ANGLES.len()] {
    CLINICAL_ANGLES.map(|a| a.sign * q[a.q])
}

/// An OpenSim `.mot` table: `time`, q1..q25 by the model's names (angles in degrees, lengths
/// in metres), then the clinical angles in degrees; one row per `(time [s], q)`.
pub fn mot_text(model: &Model, name: &str, rows: &[(f64, Q)]) -> String {
    let mut s = String::with_capacity(64 + rows.len() * (NQ + CLINICAL_ANGLES.len() + 1) * 14);
    let _ = write!(
        s,
        "{name}\nversion=1\nnRows={}\nnColumns={}\ninDegrees=yes\n\n\
         Units are S.I. units (second, meters, Newtons, ...)\n\
         Angles are in degrees. q1..q25 are BIP2000's coordinates; the clinical angles after \
         them are flexion, adduction, internal rotation, dorsiflexion and inversion positive.\n\n\
         endheader\ntime",
        rows.len(),
        1 + NQ + CLINICAL_ANGLES.len()
    );
    for i in 0..NQ {
        let _ = write!(s, "\t{}", model.q_name(i));
    }
    for a in &CLINICAL_ANGLES {
        let _ = write!(s, "\t{}", a.name);
    }
    s.push('\n');
    for (t, q) in rows {
        let _ = write!(s, "{t:.6}");
        for (i, v) in q.iter().enumerate() {
            let v = if is_angle(i) { v.to_degrees() } else { *v };
            let _ = write!(s, "\t{v:.8}");
        }
        for v in clinical_angles(q) {
            let _ = write!(s, "\t{:.8}", v.to_degrees());
        }
        s.push('\n');
    }
    s
}

/// Why a `.mot` text is not a BIP motion.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MotError {
    #[error("no `endheader` line: not a .mot file")]
    NoHeader,
    #[error("no column {0} (a .mot of BIP's coordinates names q1..q25 as `bipmirror solve` does)")]
    MissingColumn(String),
    #[error("row {row}: {found} fields where the header has {expected}")]
    FieldCount {
        row: usize,
        expected: usize,
        found: usize,
    },
    #[error("row {row}, column {column}: `{text}` is not a finite number")]
    BadNumber {
        row: usize,
        column: String,
        text: String,
    },
}

/// The `(time [s], q)` rows of a `.mot` text with BIP's coordinate names (what [`mot_text`]
/// writes; the clinical and any other columns are ignored). Angles are read in degrees unless
/// the header says `inDegrees=no`. Rows are numbered from 1 at the first line of the file.
pub fn parse_mot(model: &Model, text: &str) -> Result<Vec<(f64, Q)>, MotError> {
    let mut lines = text.lines().enumerate();
    let mut degrees = true;
    for (_, l) in lines.by_ref() {
        let l = l.trim();
        if let Some(v) = l.strip_prefix("inDegrees=") {
            degrees = !v.trim().eq_ignore_ascii_case("no");
        }
        if l == "endheader" {
            break;
        }
    }
    let (_, header) = lines
        .by_ref()
        .find(|(_, l)| !l.trim().is_empty())
        .ok_or(MotError::NoHeader)?;
    let names: Vec<&str> = header.split('\t').map(str::trim).collect();
    let find = |name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| MotError::MissingColumn(name.to_string()))
    };
    let time_col = find("time")?;
    let mut cols = [0usize; NQ];
    for (i, c) in cols.iter_mut().enumerate() {
        *c = find(model.q_name(i))?;
    }
    let mut rows = Vec::new();
    for (k, line) in lines.filter(|(_, l)| !l.trim().is_empty()) {
        let row = k + 1;
        let fields: Vec<&str> = line.split('\t').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(MotError::FieldCount {
                row,
                expected: names.len(),
                found: fields.len(),
            });
        }
        let number = |c: usize| {
            fields[c]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| MotError::BadNumber {
                    row,
                    column: names[c].to_string(),
                    text: fields[c].to_string(),
                })
        };
        let mut q = [0.0; NQ];
        for (i, (v, &c)) in q.iter_mut().zip(&cols).enumerate() {
            let x = number(c)?;
            *v = if degrees && is_angle(i) {
                x.to_radians()
            } else {
                x
            };
        }
        rows.push((number(time_col)?, q));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;

    #[test]
    fn a_written_mot_reads_back_to_the_same_postures() {
        let model = Model::bip2000();
        let mut q = standing();
        q[2] = 0.7;
        q[16] = 0.93;
        let rows = [(0.0, standing()), (0.01, q)];
        let back = parse_mot(&model, &mot_text(&model, "trial", &rows)).unwrap();
        assert_eq!(back.len(), 2);
        for ((t, q), (bt, bq)) in rows.iter().zip(&back) {
            assert_eq!(t, bt);
            for (a, b) in q.iter().zip(bq) {
                assert!((a - b).abs() < 1e-9, "{a} vs {b}");
            }
        }
        let text = mot_text(&model, "trial", &rows).replace("\t0.93000000", "\tnan");
        let err = parse_mot(&model, &text).unwrap_err();
        assert!(matches!(err, MotError::BadNumber { .. }), "{err}");
        assert_eq!(parse_mot(&model, "time\tq1\n"), Err(MotError::NoHeader));
    }

    /// Each clinical angle has the sign of the motion it names (bip2000-model.md §1.2).
    #[test]
    fn signs_follow_the_clinical_convention() {
        let mut q = standing();
        q[3] = -0.3; // right hip: negative q4 is flexion
        q[2] = 0.5; // right knee flexion
        q[1] = 0.2; // right ankle: positive q2 is plantar flexion
        q[8] = 0.1; // right hip abduction
        let c = clinical_angles(&q);
        let at = |n: &str| c[clinical_index(n).unwrap()];
        assert!((at("hip_flexion_r") - 0.3).abs() < 1e-15);
        assert!((at("knee_flexion_r") - 0.5).abs() < 1e-15);
        assert!((at("ankle_dorsiflexion_r") + 0.2).abs() < 1e-15);
        assert!((at("hip_adduction_r") + 0.1).abs() < 1e-15);
        assert_eq!(at("knee_flexion_l"), 0.0);
    }

    #[test]
    fn mot_has_every_column_in_every_row() {
        let model = Model::bip2000();
        let mut q = standing();
        q[6] = 1.0;
        let text = mot_text(&model, "trial", &[(0.0, standing()), (0.01, q)]);
        let body: Vec<&str> = text.split("endheader\n").nth(1).unwrap().lines().collect();
        let cols = 1 + NQ + CLINICAL_ANGLES.len();
        assert!(text.contains(&format!("nColumns={cols}")));
        assert_eq!(body.len(), 3);
        for l in &body {
            assert_eq!(l.split('\t').count(), cols);
        }
        let header: Vec<&str> = body[0].split('\t').collect();
        let k = header.iter().position(|h| *h == "knee_flexion_l").unwrap();
        let v: f64 = body[2].split('\t').nth(k).unwrap().parse().unwrap();
        assert!((v - 1f64.to_degrees()).abs() < 1e-6);
    }
}
