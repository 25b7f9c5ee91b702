//! The camera-to-lab transform every live source can take (`--lab LAB.ron`): a rigid motion
//! from the tracker's frame (an NDI camera, or a QTM/Motive lab whose origin and axes are not
//! the walkway's) to the model's lab (X forward along the walkway, Y up, Z right, the floor at
//! Y = 0). It is measured by a floor calibration (`bipmirror floor`): three or more markers laid
//! on the ground as an L-frame (an origin, one ahead on the walking direction, one on its left;
//! more refine the plane), averaged over a second or two of frames, a plane fitted through them
//! by least squares. The result is saved as RON and reused.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use std::path::Path;

/// Floor markers farther than this from their best plane mean they are not lying on one floor.
pub const MAX_PLANE_RMS_M: f64 = 0.02;

/// A rigid transform from the tracker's frame to the model's lab: `lab = R · p + t`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LabTransform {
    /// Rows: the lab's X (forward), Y (up), Z (right) in the tracker's frame.
    pub rotation: [[f64; 3]; 3],
    /// Metres.
    pub translation: [f64; 3],
    /// Where it was measured (source, markers, frames), for the record.
    pub measured: String,
    /// RMS distance of the floor markers from their plane (mm).
    pub plane_rms_mm: f64,
}

/// Why a lab transform cannot be read or measured.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    #[error("cannot read lab transform {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("lab transform {path}: {reason}")]
    Parse { path: String, reason: String },
    #[error("floor calibration needs at least 3 markers (origin, forward, left), got {0}")]
    TooFew(usize),
    #[error("floor marker {0} was never seen")]
    Unseen(String),
    #[error("the floor markers origin, forward and left lie on one line: no plane")]
    Collinear,
    #[error(
        "the floor markers are not on one plane: {rms_mm:.1} mm RMS from their best plane (at most {} mm)",
        MAX_PLANE_RMS_M * 1000.0
    )]
    NotPlanar { rms_mm: f64 },
}

impl LabTransform {
    /// Measures the lab from floor markers given as (name, mean position in the tracker's
    /// frame): the first is the lab's origin, the second lies ahead (+X), the third on the
    /// left of that line (−Z); any further ones only refine the plane. Marker centres sit
    /// `marker_radius_m` above the floor.
    pub fn from_floor(
        markers: &[(String, Point3<f64>)],
        marker_radius_m: f64,
        measured: String,
    ) -> Result<LabTransform, LabError> {
        if markers.len() < 3 {
            return Err(LabError::TooFew(markers.len()));
        }
        let (o, f, l) = (markers[0].1, markers[1].1, markers[2].1);
        let normal_hint = (f - o).cross(&(l - o));
        let scale = (f - o).norm() * (l - o).norm();
        if !scale.is_finite() || scale <= 0.0 || normal_hint.norm() < 1e-3 * scale {
            return Err(LabError::Collinear);
        }
        let n = markers.len() as f64;
        let centre = markers.iter().map(|m| m.1.coords).sum::<Vector3<f64>>() / n;
        let scatter = markers.iter().fold(Matrix3::zeros(), |acc, m| {
            let d = m.1.coords - centre;
            acc + d * d.transpose()
        });
        let eig = SymmetricEigen::new(scatter);
        let k = eig.eigenvalues.imin();
        let mut up: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
        // Up is forward × left (the model's X × −Z = Y).
        if up.dot(&normal_hint) < 0.0 {
            up = -up;
        }
        let rms = (eig.eigenvalues[k].max(0.0) / n).sqrt();
        if rms > MAX_PLANE_RMS_M {
            return Err(LabError::NotPlanar { rms_mm: rms * 1e3 });
        }
        let ahead = f - o;
        let x = (ahead - up * up.dot(&ahead)).normalize();
        let z = x.cross(&up);
        // The origin: the first marker dropped onto the plane, then to the floor below it.
        let origin = o - up * (up.dot(&(o.coords - centre)) + marker_radius_m);
        let r = Matrix3::from_rows(&[x.transpose(), up.transpose(), z.transpose()]);
        let t = -(r * origin.coords);
        Ok(LabTransform {
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            translation: [t.x, t.y, t.z],
            measured,
            plane_rms_mm: rms * 1e3,
        })
    }

    /// The point in the model's lab.
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        let r = &self.rotation;
        let t = &self.translation;
        Point3::new(
            r[0][0] * p.x + r[0][1] * p.y + r[0][2] * p.z + t[0],
            r[1][0] * p.x + r[1][1] * p.y + r[1][2] * p.z + t[1],
            r[2][0] * p.x + r[2][1] * p.y + r[2][2] * p.z + t[2],
        )
    }

    pub fn load(path: &Path) -> Result<LabTransform, LabError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| LabError::Io {
            path: p.clone(),
            source,
        })?;
        let lab: LabTransform = ron::from_str(&text).map_err(|e| LabError::Parse {
            path: p.clone(),
            reason: e.to_string(),
        })?;
        let finite = lab.rotation.iter().flatten().chain(&lab.translation);
        if !finite.into_iter().all(|v| v.is_finite()) {
            return Err(LabError::Parse {
                path: p,
                reason: "a value is not a finite number".into(),
            });
        }
        let r = Matrix3::from_fn(|i, j| lab.rotation[i][j]);
        let off = (r * r.transpose() - Matrix3::identity()).abs().max();
        if off > 1e-6 || r.determinant() < 0.0 {
            return Err(LabError::Parse {
                path: p,
                reason: format!("the rotation is not a rotation (|R Rᵀ − I| = {off:.1e})"),
            });
        }
        Ok(lab)
    }

    pub fn save(&self, path: &Path) -> Result<(), LabError> {
        let text =
            ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default()).map_err(|e| {
                LabError::Parse {
                    path: path.display().to_string(),
                    reason: e.to_string(),
                }
            })?;
        std::fs::write(path, text).map_err(|source| LabError::Io {
            path: path.display().to_string(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    /// A tracker looking at the floor from 2 m, tilted and turned: the L-frame's markers (and
    /// one more) in its frame.
    fn seen(radius: f64) -> (Rotation3<f64>, Vector3<f64>, Vec<(String, Point3<f64>)>) {
        let rot =
            Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::new(0.3, -1.0, 0.5)), 2.1);
        let shift = Vector3::new(0.4, -2.0, 1.3);
        // Lab points (model axes): origin, 1 m ahead, 0.5 m to the left, one more on the floor.
        let lab = [
            Point3::new(0.0, radius, 0.0),
            Point3::new(1.0, radius, 0.0),
            Point3::new(0.0, radius, -0.5),
            Point3::new(0.7, radius, 0.4),
        ];
        let names = ["O", "F", "L", "X"];
        let cam = names
            .iter()
            .zip(lab)
            .map(|(n, p)| (n.to_string(), rot * p + shift))
            .collect();
        (rot, shift, cam)
    }

    #[test]
    fn a_floor_seen_by_a_tilted_tracker_gives_back_the_lab() {
        let (rot, shift, cam) = seen(0.007);
        let lab = LabTransform::from_floor(&cam, 0.007, "test".into()).expect("a floor");
        assert!(lab.plane_rms_mm < 1e-3, "{}", lab.plane_rms_mm);
        // Any point of the lab, seen by the tracker, comes back to where it was.
        for p in [
            Point3::new(0.3, 1.1, -0.2),
            Point3::new(-2.0, 0.0, 3.0),
            Point3::new(5.0, 0.9, 0.1),
        ] {
            let back = lab.apply(&(rot * p + shift));
            assert!((back - p).norm() < 1e-9, "{p} -> {back}");
        }
    }

    #[test]
    fn floor_markers_on_a_line_or_off_a_plane_are_refused() {
        let line: Vec<_> = (0..3)
            .map(|i| (format!("M{i}"), Point3::new(i as f64, 0.0, 0.0)))
            .collect();
        assert!(matches!(
            LabTransform::from_floor(&line, 0.0, String::new()),
            Err(LabError::Collinear)
        ));
        let (_, _, mut cam) = seen(0.0);
        cam[3].1.y += 0.3;
        assert!(matches!(
            LabTransform::from_floor(&cam, 0.0, String::new()),
            Err(LabError::NotPlanar { .. })
        ));
        assert!(matches!(
            LabTransform::from_floor(&cam[..2], 0.0, String::new()),
            Err(LabError::TooFew(2))
        ));
    }

    #[test]
    fn a_saved_transform_loads_back_and_a_bad_one_is_refused() {
        let dir = tempfile::tempdir().expect("temp dir");
        let (_, _, cam) = seen(0.0);
        let lab = LabTransform::from_floor(&cam, 0.0, "floor".into()).expect("a floor");
        let path = dir.path().join("lab.ron");
        lab.save(&path).expect("saved");
        assert_eq!(LabTransform::load(&path).expect("loaded"), lab);
        let mut bad = lab.clone();
        bad.rotation[0][0] *= 2.0;
        bad.save(&path).expect("saved");
        let err = LabTransform::load(&path)
            .expect_err("not a rotation")
            .to_string();
        assert!(err.contains("not a rotation"), "{err}");
    }
}
