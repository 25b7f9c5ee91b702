//! `solve --report DIR`: BIP's clinical knee, hip and ankle angles against a reference of the
//! same trial (issue 8 §6), either OpenSim's IK (`--reference IK.mot`) or the Plug-in Gait
//! angles a Vicon C3D carries (points `*KneeAngles`, `*HipAngles`, `*AnkleAngles`, component x:
//! flexion, dorsiflexion), with each angle's correlation and offset-free RMS (the RMS of the
//! difference once its mean, the constant offset of two different pelvis and foot frames, is
//! removed), as PNG plots and a markdown page (`DIR/validation.md`).

use std::path::Path;

use bip_capture::files::{self, Axis, LengthUnit, ReadOptions};
use bip_model::Q;
use bip_posture::clinical::{clinical_angles, clinical_index};

use super::CliError;
use super::report::{line, over_time, write};

/// The compared angles: BIP's clinical name, OpenSim's coordinate and its sign against the
/// clinical one, and the Vicon point whose x component it is.
const ANGLES: [(&str, &str, f64, &str); 6] = [
    ("knee_flexion_r", "knee_angle_r", -1.0, "RKneeAngles"),
    ("knee_flexion_l", "knee_angle_l", -1.0, "LKneeAngles"),
    ("hip_flexion_r", "hip_flexion_r", 1.0, "RHipAngles"),
    ("hip_flexion_l", "hip_flexion_l", 1.0, "LHipAngles"),
    ("ankle_dorsiflexion_r", "ankle_angle_r", 1.0, "RAnkleAngles"),
    ("ankle_dorsiflexion_l", "ankle_angle_l", 1.0, "LAnkleAngles"),
];

/// Reference angles of a trial [deg] at its own times (NaN where it has none).
pub struct Reference {
    /// What the reference is, for the report ("OpenSim IK", "Vicon Plug-in Gait").
    pub name: String,
    pub time: Vec<f64>,
    /// One series per entry of [`ANGLES`].
    pub angles: Vec<Vec<f64>>,
}

/// One angle's agreement.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Comparison {
    pub angle: String,
    pub samples: usize,
    pub r: f64,
    pub rms_deg: f64,
    /// Mean of BIP − reference [deg].
    pub offset_deg: f64,
}

/// OpenSim's `.mot`/`.sto` (a header up to `endheader`, then a whitespace-separated table with
/// a `time` column); angles in degrees unless the header says `inDegrees=no`.
pub fn opensim_mot(path: &Path) -> Result<Reference, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let bad = |what: &str| format!("{}: {what}", path.display());
    let degrees = !text
        .lines()
        .take_while(|l| l.trim() != "endheader")
        .any(|l| l.trim().eq_ignore_ascii_case("inDegrees=no"));
    let mut lines = text
        .lines()
        .skip_while(|l| l.trim() != "endheader")
        .skip(1)
        .filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad("no table after endheader"))?
        .split_whitespace()
        .collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| bad(&format!("no column {name}")))
    };
    let t = column("time")?;
    let cols = ANGLES
        .iter()
        .map(|a| column(a.1))
        .collect::<Result<Vec<_>, _>>()?;
    let scale = if degrees { 1.0 } else { 1f64.to_degrees() };
    let mut r = Reference {
        name: "OpenSim IK".into(),
        time: Vec::new(),
        angles: vec![Vec::new(); ANGLES.len()],
    };
    for (n, l) in lines.enumerate() {
        let v = l
            .split_whitespace()
            .map(str::parse::<f64>)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| bad(&format!("row {}: {e}", n + 1)))?;
        if v.len() != header.len() {
            return Err(bad(&format!(
                "row {} has {} of {} columns",
                n + 1,
                v.len(),
                header.len()
            ))
            .into());
        }
        r.time.push(v[t]);
        for (k, &c) in cols.iter().enumerate() {
            r.angles[k].push(ANGLES[k].2 * v[c] * scale);
        }
    }
    Ok(r)
}

/// The Plug-in Gait angles a C3D carries as points (in degrees, read without any unit or axis
/// conversion; a label may have a `Subject:` prefix).
pub fn vicon_angles(path: &Path) -> Result<Reference, CliError> {
    let raw = ReadOptions {
        up_axis: Some(Axis::Y),
        forward_axis: Some(Axis::X),
        units: Some(LengthUnit::M),
    };
    let rec = files::read(path, &raw)?;
    let bare = |l: &str| {
        l.rsplit(':')
            .next()
            .unwrap_or(l)
            .trim()
            .to_ascii_lowercase()
    };
    let index = ANGLES
        .iter()
        .map(|a| {
            rec.labels
                .iter()
                .position(|l| bare(l) == a.3.to_ascii_lowercase())
                .ok_or_else(|| {
                    format!(
                        "{} has no point {} (Plug-in Gait angles): give --reference",
                        path.display(),
                        a.3
                    )
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut r = Reference {
        name: "Vicon Plug-in Gait".into(),
        time: rec.frames.iter().map(|f| f.time).collect(),
        angles: vec![Vec::with_capacity(rec.frames.len()); ANGLES.len()],
    };
    for f in &rec.frames {
        for (k, &i) in index.iter().enumerate() {
            // Missing (and Vicon's all-zero "missing") samples are NaN.
            let x = f
                .markers
                .get(i)
                .copied()
                .flatten()
                .filter(|p| p.coords.norm() > 0.0);
            r.angles[k].push(x.map_or(f64::NAN, |p| p.x));
        }
    }
    Ok(r)
}

/// BIP's clinical angles [deg] at the reference's times (the frame within half a frame period;
/// NaN where none), one series per entry of [`ANGLES`].
fn ours_at(reference: &Reference, times: &[f64], postures: &[Q]) -> Vec<Vec<f64>> {
    let half = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min)
        / 2.0;
    let half = if half.is_finite() { half } else { 1e-3 };
    let idx: Vec<usize> = ANGLES
        .iter()
        .map(|a| clinical_index(a.0).expect("a clinical angle"))
        .collect();
    let mut out = vec![Vec::with_capacity(reference.time.len()); ANGLES.len()];
    let mut k = 0;
    for &t in &reference.time {
        while k + 1 < times.len() && (times[k + 1] - t).abs() <= (times[k] - t).abs() {
            k += 1;
        }
        let c = (k < times.len() && (times[k] - t).abs() <= half)
            .then(|| clinical_angles(&postures[k]));
        for (s, &i) in idx.iter().enumerate() {
            out[s].push(c.map_or(f64::NAN, |c| c[i].to_degrees()));
        }
    }
    out
}

/// Pearson correlation, offset-free RMS and mean difference of `a` − `b` over the samples where
/// both are finite.
fn agreement(a: &[f64], b: &[f64]) -> (usize, f64, f64, f64) {
    let pairs: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x, *y))
        .collect();
    let n = pairs.len() as f64;
    if pairs.len() < 2 {
        return (pairs.len(), f64::NAN, f64::NAN, f64::NAN);
    }
    let ma = pairs.iter().map(|p| p.0).sum::<f64>() / n;
    let mb = pairs.iter().map(|p| p.1).sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb, mut sd2) = (0.0, 0.0, 0.0, 0.0);
    for (x, y) in &pairs {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
        sd2 += ((x - y) - (ma - mb)).powi(2);
    }
    (
        pairs.len(),
        sab / (saa * sbb).sqrt(),
        (sd2 / n).sqrt(),
        ma - mb,
    )
}

/// Compares the solved postures (at `times`) with `reference`.
pub fn compare(reference: &Reference, times: &[f64], postures: &[Q]) -> Vec<Comparison> {
    let ours = ours_at(reference, times, postures);
    ANGLES
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let (samples, r, rms_deg, offset_deg) = agreement(&ours[k], &reference.angles[k]);
            Comparison {
                angle: a.0.to_string(),
                samples,
                r,
                rms_deg,
                offset_deg,
            }
        })
        .collect()
}

/// Writes `DIR/validation.md` with `figures` (the run's JSON) and one plot per joint
/// (`knee.png`, `hip.png`, `ankle.png`): BIP (its mean offset removed) and the reference, right
/// and left.
pub fn write_report(
    dir: &Path,
    trial: &str,
    reference: &Reference,
    times: &[f64],
    postures: &[Q],
    comparisons: &[Comparison],
    figures: &serde_json::Value,
) -> Result<(), CliError> {
    let ours = ours_at(reference, times, postures);
    let mut notes = String::from(
        "| angle | samples | r | offset-free RMS [deg] | offset [deg] |\n|---|---|---|---|---|\n",
    );
    for c in comparisons {
        notes += &format!(
            "| {} | {} | {:.3} | {:.1} | {:.1} |\n",
            c.angle, c.samples, c.r, c.rms_deg, c.offset_deg
        );
    }
    notes += "\nBIP's curves are drawn with their mean offset from the reference removed.\n\n";
    let charts: Vec<(&str, _)> = [
        ("knee.png", "knee flexion", 0),
        ("hip.png", "hip flexion", 2),
        ("ankle.png", "ankle dorsiflexion", 4),
    ]
    .into_iter()
    .map(|(file, joint, k)| {
        let mut series = Vec::new();
        for (side, s) in [("right", k), ("left", k + 1)] {
            let off = comparisons[s].offset_deg;
            let off = if off.is_finite() { off } else { 0.0 };
            series.push(line(
                &format!("{side}: BIP, mean offset {off:+.1}° removed"),
                &reference.time,
                ours[s].iter().map(|v| v - off),
            ));
            series.push(line(
                &format!("{side}: {}", reference.name),
                &reference.time,
                reference.angles[s].iter().copied(),
            ));
        }
        for s in &mut series {
            s.points.retain(|p| p.1.is_finite());
        }
        (
            file,
            over_time(
                &format!("{trial}: {joint}, BIP vs {}", reference.name),
                "angle [deg]",
                series,
            ),
        )
    })
    .collect();
    write(
        dir,
        "validation.md",
        &format!("{trial}: BIP against {}", reference.name),
        figures,
        &notes,
        &charts,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_of_a_shifted_copy() {
        let a: Vec<f64> = (0..100).map(|k| (k as f64 * 0.1).sin() * 30.0).collect();
        let mut b: Vec<f64> = a.iter().map(|v| v - 5.0).collect();
        b[3] = f64::NAN;
        let (n, r, rms, off) = agreement(&a, &b);
        assert_eq!(n, 99);
        assert!((r - 1.0).abs() < 1e-12 && rms < 1e-12 && (off - 5.0).abs() < 1e-12);
    }
}
