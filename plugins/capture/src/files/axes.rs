//! Lab axes and length units, and the explicit conversion of lab coordinates into the model
//! frame (metres, X forward, Y up, Z right).

use nalgebra::{Matrix3, Point3, Vector3};
use std::fmt;
use std::str::FromStr;

/// Errors of axis and unit specifications.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AxesError {
    #[error("axis {text:?} is not one of +X, -X, +Y, -Y, +Z, -Z")]
    BadAxis { text: String },
    #[error("length unit {text:?} is not one of m, cm, mm")]
    BadUnit { text: String },
    #[error("up axis {up} and forward axis {forward} are not perpendicular")]
    NotPerpendicular { up: Axis, forward: Axis },
}

/// A signed lab axis, e.g. `+Z`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Axis {
    /// 0 = X, 1 = Y, 2 = Z.
    pub index: u8,
    pub negative: bool,
}

impl Axis {
    pub const X: Axis = Axis {
        index: 0,
        negative: false,
    };
    pub const Y: Axis = Axis {
        index: 1,
        negative: false,
    };
    pub const Z: Axis = Axis {
        index: 2,
        negative: false,
    };

    /// The unit vector of this axis in lab coordinates.
    pub fn vector(self) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        v[self.index as usize] = if self.negative { -1.0 } else { 1.0 };
        v
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sign = if self.negative { '-' } else { '+' };
        write!(f, "{sign}{}", ['X', 'Y', 'Z'][self.index as usize])
    }
}

impl FromStr for Axis {
    type Err = AxesError;
    fn from_str(s: &str) -> Result<Self, AxesError> {
        let t = s.trim().to_ascii_uppercase();
        let (negative, letter) = match t.as_bytes() {
            [b'-', l] => (true, *l),
            [b'+', l] | [l] => (false, *l),
            _ => {
                return Err(AxesError::BadAxis {
                    text: s.to_string(),
                });
            }
        };
        let index = match letter {
            b'X' => 0,
            b'Y' => 1,
            b'Z' => 2,
            _ => {
                return Err(AxesError::BadAxis {
                    text: s.to_string(),
                });
            }
        };
        Ok(Axis { index, negative })
    }
}

/// Length unit of a file's coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LengthUnit {
    M,
    Cm,
    Mm,
}

impl LengthUnit {
    /// Metres per file unit.
    pub fn metres(self) -> f64 {
        match self {
            LengthUnit::M => 1.0,
            LengthUnit::Cm => 0.01,
            LengthUnit::Mm => 0.001,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            LengthUnit::M => "m",
            LengthUnit::Cm => "cm",
            LengthUnit::Mm => "mm",
        }
    }
}

impl fmt::Display for LengthUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for LengthUnit {
    type Err = AxesError;
    fn from_str(s: &str) -> Result<Self, AxesError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "m" | "meter" | "meters" | "metre" | "metres" => Ok(LengthUnit::M),
            "cm" => Ok(LengthUnit::Cm),
            "mm" => Ok(LengthUnit::Mm),
            _ => Err(AxesError::BadUnit {
                text: s.to_string(),
            }),
        }
    }
}

/// Lab up and forward axes; the model's right axis (Z) is `forward × up`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LabAxes {
    pub up: Axis,
    pub forward: Axis,
}

impl LabAxes {
    /// The model's own convention (Y up, X forward): no rotation.
    pub const MODEL: LabAxes = LabAxes {
        up: Axis::Y,
        forward: Axis::X,
    };
    /// The usual gait-lab convention: Z up, X forward.
    pub const Z_UP: LabAxes = LabAxes {
        up: Axis::Z,
        forward: Axis::X,
    };

    /// Checks that the axes are perpendicular.
    pub fn new(up: Axis, forward: Axis) -> Result<Self, AxesError> {
        if up.index == forward.index {
            return Err(AxesError::NotPerpendicular { up, forward });
        }
        Ok(LabAxes { up, forward })
    }

    /// Up axis `up` with the default forward axis: +X, or +Y when up is along X.
    pub fn with_up(up: Axis) -> Self {
        let forward = if up.index == 0 { Axis::Y } else { Axis::X };
        LabAxes { up, forward }
    }

    /// Rotation taking lab coordinates to model coordinates (rows: forward, up, right).
    pub fn rotation(&self) -> Matrix3<f64> {
        let f = self.forward.vector();
        let u = self.up.vector();
        let r = f.cross(&u);
        Matrix3::from_rows(&[f.transpose(), u.transpose(), r.transpose()])
    }
}

/// The conversion applied at a file boundary: lab unit and axes to model metres and axes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Conversion {
    pub unit: LengthUnit,
    pub axes: LabAxes,
    rotation: [[f64; 3]; 3],
}

impl Conversion {
    pub fn new(unit: LengthUnit, axes: LabAxes) -> Self {
        let m = axes.rotation() * unit.metres();
        let rotation = [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ];
        Conversion {
            unit,
            axes,
            rotation,
        }
    }

    /// Lab coordinates (file units) to a model point (metres); `None` if any value is not finite.
    pub fn to_model(&self, lab: [f64; 3]) -> Option<Point3<f64>> {
        if !lab.iter().all(|v| v.is_finite()) {
            return None;
        }
        let r = &self.rotation;
        let p = Point3::new(
            r[0][0] * lab[0] + r[0][1] * lab[1] + r[0][2] * lab[2],
            r[1][0] * lab[0] + r[1][1] * lab[1] + r[1][2] * lab[2],
            r[2][0] * lab[0] + r[2][1] * lab[1] + r[2][2] * lab[2],
        );
        p.coords.iter().all(|v| v.is_finite()).then_some(p)
    }

    /// Model point (metres) back to lab coordinates in file units (inverse of [`Self::to_model`]).
    pub fn to_lab(&self, p: &Point3<f64>) -> [f64; 3] {
        let r = &self.rotation;
        let s = 1.0 / (self.unit.metres() * self.unit.metres());
        // The matrix is a rotation times a scale: its inverse is its transpose divided by scale².
        [
            s * (r[0][0] * p.x + r[1][0] * p.y + r[2][0] * p.z),
            s * (r[0][1] * p.x + r[1][1] * p.y + r[2][1] * p.z),
            s * (r[0][2] * p.x + r[1][2] * p.y + r[2][2] * p.z),
        ]
    }

    /// One-line description, e.g. `mm → m, lab +Z up / +X forward → model +Y up / +X forward`.
    pub fn describe(&self) -> String {
        format!(
            "{} → m, lab {} up / {} forward → model +Y up / +X forward",
            self.unit, self.axes.up, self.axes.forward
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_up_lab_maps_to_model_y_up_right_handed() {
        let c = Conversion::new(LengthUnit::Mm, LabAxes::Z_UP);
        let p = c.to_model([1000.0, 2000.0, 3000.0]).unwrap();
        // forward = lab X, up = lab Z, right = forward × up = -lab Y.
        assert!((p - Point3::new(1.0, 3.0, -2.0)).norm() < 1e-12);
        let back = c.to_lab(&p);
        assert!(
            (back[0] - 1000.0).abs() < 1e-9
                && (back[1] - 2000.0).abs() < 1e-9
                && (back[2] - 3000.0).abs() < 1e-9
        );
        assert!((c.axes.rotation().determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn axes_parse_and_reject() {
        assert_eq!(
            "-z".parse::<Axis>().unwrap(),
            Axis {
                index: 2,
                negative: true
            }
        );
        assert_eq!("Y".parse::<Axis>().unwrap(), Axis::Y);
        assert!("W".parse::<Axis>().is_err());
        assert!(LabAxes::new(Axis::Z, "-Z".parse().unwrap()).is_err());
        assert_eq!("Metres".parse::<LengthUnit>().unwrap(), LengthUnit::M);
        assert!("in".parse::<LengthUnit>().is_err());
    }

    #[test]
    fn non_finite_lab_values_are_missing() {
        let c = Conversion::new(LengthUnit::M, LabAxes::MODEL);
        assert_eq!(c.to_model([f64::NAN, 0.0, 0.0]), None);
        assert_eq!(
            c.to_model([1.0, 2.0, 3.0]),
            Some(Point3::new(1.0, 2.0, 3.0))
        );
    }
}
