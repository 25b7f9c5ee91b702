//! Force platforms (C3D `FORCE_PLATFORM`, types 1–4): the ground reaction force, centre of
//! pressure and free moment of each plate, at every analog sample and per point frame, in lab
//! axes (SI units) or model axes.
//!
//! The plate parameters are read as ezc3d reads them (`TYPE`, `CORNERS`, `ORIGIN` with its sign
//! made negative along the plate's z, `CHANNEL`, `CAL_MATRIX` for type 4, `FPCOPPOLY` for type
//! 3), except a type 3 `ORIGIN` of positive z, whose sensor offsets keep their sign. The
//! channels are the scaled analog values (`ANALOG:SCALE`, `OFFSET`, `GEN_SCALE`). Each plate's
//! wrench is kept at the centre of its top surface (the mean of its corners); the centre of
//! pressure is where the wrench's moment is along the plate normal, and the free moment is that
//! remaining moment about the vertical. See `docs/formats.md`.

use super::c3d::Params;
use super::{Analog, Conversion};
use nalgebra::{Matrix3, Matrix6, Point3, Vector3, Vector6};

/// How a plate's channels make a wrench (the C3D `FORCE_PLATFORM:TYPE`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum PlateType {
    /// Type 1: Fx Fy Fz, the centre of pressure (x, y) and the free moment Tz.
    ForcePosition,
    /// Type 2: Fx Fy Fz Mx My Mz (AMTI, Bertec).
    SixChannel,
    /// Type 3: the eight channels of a Kistler plate (fx12 fx34 fy14 fy23 fz1..fz4).
    Kistler,
    /// Type 4: six channels through the plate's 6 × 6 `CAL_MATRIX`.
    Calibrated,
}

impl PlateType {
    fn from_code(code: f64) -> Option<PlateType> {
        match code as i64 {
            1 => Some(PlateType::ForcePosition),
            2 => Some(PlateType::SixChannel),
            3 => Some(PlateType::Kistler),
            4 => Some(PlateType::Calibrated),
            _ => None,
        }
    }

    /// The C3D type number.
    pub fn code(self) -> u8 {
        match self {
            PlateType::ForcePosition => 1,
            PlateType::SixChannel => 2,
            PlateType::Kistler => 3,
            PlateType::Calibrated => 4,
        }
    }

    fn channels(self) -> usize {
        if self == PlateType::Kistler { 8 } else { 6 }
    }
}

/// Which axes a [`ForcePlates`] is expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum PlateAxes {
    /// The file's own lab axes, in metres (positions) and N, N·m.
    Lab,
    /// The model frame (X forward, Y up, Z right), through the recording's [`Conversion`].
    Model,
}

/// One plate: where it is and its wrench at every analog sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Plate {
    /// 1-based, in `FORCE_PLATFORM` order.
    pub number: usize,
    pub kind: PlateType,
    /// Corners of the top surface (m), in the order the file gives them.
    pub corners: [Point3<f64>; 4],
    /// Centre of the top surface (the mean of the corners, m): the wrench's reference point.
    pub centre: Point3<f64>,
    /// The plate's axes (columns x, y, z) in the current axes.
    pub rotation: Matrix3<f64>,
    /// Analog channels of the plate (0-based indices into the recording's analog channels).
    pub channels: Vec<usize>,
    /// +1 when the channels, turned into lab axes by the plate's corners, give the force of the
    /// ground on the subject (upward under a foot, as in every shared sample file), −1 when
    /// they give its opposite: chosen from the sign of the plate's vertical impulse, so that
    /// [`PlateSample::force`] is always the reaction.
    pub sign: f64,
    /// Type 3 centre-of-pressure correction (`FPCOPPOLY`, in the file's length unit).
    cop_poly: Option<[f64; 12]>,
    /// Metres per file length unit (for the CoP correction).
    unit_m: f64,
    /// Ground reaction on the subject at each analog sample: force (N) and moment about
    /// `centre` (N·m); `None` where a channel is not finite.
    wrench: Vec<Option<[f64; 6]>>,
}

/// The ground reaction under one plate at one instant.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PlateSample {
    /// Seconds from the first point frame.
    pub time_s: f64,
    /// Force of the ground on the subject (N).
    pub force: Vector3<f64>,
    /// Its moment about the plate's surface centre (N·m).
    pub moment: Vector3<f64>,
    /// Centre of pressure on the plate's surface (m); `None` while the vertical force is below
    /// the threshold (the point is then undefined or noise).
    pub cop: Option<Point3<f64>>,
    /// Free moment about the vertical at the centre of pressure (N·m), with `cop`.
    pub free_moment: Option<f64>,
}

/// Every plate of a recording, sampled at the analog rate.
#[derive(Clone, Debug, PartialEq)]
pub struct ForcePlates {
    pub plates: Vec<Plate>,
    pub axes: PlateAxes,
    /// Unit vector of the vertical (up) in the current axes.
    pub up: Vector3<f64>,
    pub rate_hz: f64,
    /// Analog samples per point frame.
    pub samples_per_frame: usize,
    /// Vertical force (N) below which the centre of pressure and free moment are not given.
    pub cop_threshold_n: f64,
    /// Plates declared but not usable (bad parameters, missing channels) and why, and plates
    /// whose surface is not level with the up axis (a file whose up axis is not the one read).
    pub warnings: Vec<String>,
}

/// The default [`ForcePlates::cop_threshold_n`]: above the offsets of unloaded plates in the
/// shared samples (walking2's read 14 to 21 N at rest), far below a foot's load.
pub const COP_THRESHOLD_N: f64 = 25.0;

impl ForcePlates {
    /// No plates (a file without `FORCE_PLATFORM`).
    pub fn none(conversion: &Conversion) -> Self {
        ForcePlates {
            plates: Vec::new(),
            axes: PlateAxes::Lab,
            up: conversion.axes.up.vector(),
            rate_hz: 0.0,
            samples_per_frame: 0,
            cop_threshold_n: COP_THRESHOLD_N,
            warnings: Vec::new(),
        }
    }

    /// The plates of a C3D's parameters over its analog data; `conversion` gives the file's
    /// length unit and which lab axis is up. Plates that cannot be used are left out, each
    /// with a warning.
    pub fn from_params(params: &Params, analog: Option<&Analog>, conversion: &Conversion) -> Self {
        let mut out = ForcePlates::none(conversion);
        let used = params
            .first("FORCE_PLATFORM", "USED")
            .filter(|u| u.is_finite() && *u > 0.0)
            .map_or(0, |u| u as usize);
        if used == 0 {
            return out;
        }
        let Some(analog) = analog else {
            out.warnings
                .push(format!("{used} force plates declared, but no analog data"));
            return out;
        };
        out.rate_hz = analog.rate_hz;
        out.samples_per_frame = analog.samples_per_frame;
        let setup = Setup::read(params, conversion);
        // A channel feeds one plate: this also bounds the plates' memory by the analog data's.
        let mut taken = vec![false; analog.channels()];
        for i in 0..used {
            let plate = setup.plate(i, analog, &taken);
            match plate {
                Ok(p) => {
                    p.channels.iter().for_each(|&c| taken[c] = true);
                    if p.rotation.column(2).dot(&out.up).abs() < 0.9 {
                        out.warnings.push(format!(
                            "force plate {}: its surface is not level with the lab's up axis {} \
                             (give the lab's vertical axis: --up)",
                            p.number, conversion.axes.up
                        ));
                    }
                    out.plates.push(p);
                }
                Err(why) => out.warnings.push(format!("force plate {}: {why}", i + 1)),
            }
            if out.warnings.len() > 100 {
                out.warnings
                    .push(format!("… the other force plates of {used} are not read"));
                break;
            }
        }
        out
    }

    /// Number of analog samples of each plate.
    pub fn n_samples(&self) -> usize {
        self.plates.first().map_or(0, |p| p.wrench.len())
    }

    /// Plate `plate` (index into [`Self::plates`]) at analog sample `s`; `None` out of range
    /// or where a channel is not finite.
    pub fn sample(&self, plate: usize, s: usize) -> Option<PlateSample> {
        let p = self.plates.get(plate)?;
        let w = (*p.wrench.get(s)?)?;
        Some(self.resolve(p, s as f64 / self.rate_hz, w))
    }

    /// Plate `plate` at point frame `frame`: the mean wrench of the frame's analog samples
    /// (`samples_per_frame` of them, starting with the one simultaneous with the frame), its
    /// centre of pressure and free moment. `None` when none of them is finite.
    pub fn at_frame(&self, plate: usize, frame: usize) -> Option<PlateSample> {
        let p = self.plates.get(plate)?;
        let spf = self.samples_per_frame.max(1);
        let start = frame.checked_mul(spf)?;
        let block = p.wrench.get(start..(start + spf).min(p.wrench.len()))?;
        let (sum, n) = block
            .iter()
            .flatten()
            .fold(([0.0; 6], 0usize), |(mut acc, n), w| {
                acc.iter_mut().zip(w).for_each(|(a, v)| *a += v);
                (acc, n + 1)
            });
        if n == 0 {
            return None;
        }
        let mean = sum.map(|v| v / n as f64);
        Some(self.resolve(p, start as f64 / self.rate_hz, mean))
    }

    /// The centre of pressure `r` (from the centre, in the plate's surface) solves
    /// `M = r × F + T·n`: `r = n × M / (n · F)`; the free moment is `up · (M − r × F)`.
    fn resolve(&self, p: &Plate, time_s: f64, w: [f64; 6]) -> PlateSample {
        let force = Vector3::new(w[0], w[1], w[2]);
        let moment = Vector3::new(w[3], w[4], w[5]);
        let n = p.rotation.column(2).into_owned();
        let loaded = force.dot(&self.up) >= self.cop_threshold_n;
        let (cop, free_moment) = if loaded && force.dot(&n).abs() > 0.0 {
            let mut r = n.cross(&moment) / force.dot(&n);
            if let Some(poly) = &p.cop_poly {
                r = p.rotation * kistler_cop_correction(poly, p.rotation.transpose() * r, p.unit_m);
            }
            let free = self.up.dot(&(moment - r.cross(&force)));
            let cop = p.centre + r;
            if cop.coords.iter().all(|v| v.is_finite()) && free.is_finite() {
                (Some(cop), Some(free))
            } else {
                (None, None)
            }
        } else {
            (None, None)
        };
        PlateSample {
            time_s,
            force,
            moment,
            cop,
            free_moment,
        }
    }

    /// The same plates in model axes (`conversion` must be the recording's).
    pub fn to_model(&self, conversion: &Conversion) -> ForcePlates {
        if self.axes == PlateAxes::Model {
            return self.clone();
        }
        let a = conversion.axes.rotation();
        let rotate = |w: &[f64; 6]| {
            let f = a * Vector3::new(w[0], w[1], w[2]);
            let m = a * Vector3::new(w[3], w[4], w[5]);
            [f.x, f.y, f.z, m.x, m.y, m.z]
        };
        let plates = self
            .plates
            .iter()
            .map(|p| Plate {
                corners: p.corners.map(|c| Point3::from(a * c.coords)),
                centre: Point3::from(a * p.centre.coords),
                rotation: a * p.rotation,
                wrench: p.wrench.iter().map(|w| w.as_ref().map(rotate)).collect(),
                ..p.clone()
            })
            .collect();
        ForcePlates {
            plates,
            axes: PlateAxes::Model,
            up: a * self.up,
            warnings: self.warnings.clone(),
            ..*self
        }
    }
}

/// Kistler's polynomial correction of a type 3 centre of pressure (plate axes, metres), as
/// ezc3d applies it: the coefficients work in the file's length unit.
fn kistler_cop_correction(poly: &[f64; 12], r: Vector3<f64>, unit_m: f64) -> Vector3<f64> {
    let (x, y) = (r.x / unit_m, r.y / unit_m);
    let dx = (poly[0] * y.powi(4) + poly[1] * y.powi(2) + poly[2]) * x.powi(3)
        + (poly[3] * y.powi(4) + poly[4] * y.powi(2) + poly[5]) * x;
    let dy = (poly[6] * x.powi(4) + poly[7] * x.powi(2) + poly[8]) * y.powi(3)
        + (poly[9] * x.powi(4) + poly[10] * x.powi(2) + poly[11]) * y;
    Vector3::new(r.x - dx * unit_m, r.y - dy * unit_m, r.z)
}

/// The `FORCE_PLATFORM` parameters of a file, before they are split per plate.
struct Setup {
    types: Vec<f64>,
    corners: Vec<f64>,
    origins: Vec<f64>,
    channel: Vec<f64>,
    channel_rows: usize,
    cal: Option<(Vec<f64>, Vec<u8>)>,
    cop_poly: Vec<f64>,
    /// Metres per file length unit.
    unit_m: f64,
    up: Vector3<f64>,
}

impl Setup {
    fn read(params: &Params, conversion: &Conversion) -> Self {
        let numbers = |name: &str| params.numbers("FORCE_PLATFORM", name).unwrap_or_default();
        let channel_rows = params
            .get("FORCE_PLATFORM", "CHANNEL")
            .and_then(|p| p.dims.first().copied())
            .map_or(0, usize::from);
        Setup {
            types: numbers("TYPE"),
            corners: numbers("CORNERS"),
            origins: numbers("ORIGIN"),
            channel: numbers("CHANNEL"),
            channel_rows,
            cal: params
                .get("FORCE_PLATFORM", "CAL_MATRIX")
                .map(|p| (numbers("CAL_MATRIX"), p.dims.clone())),
            cop_poly: numbers("FPCOPPOLY"),
            unit_m: conversion.unit.metres(),
            up: conversion.axes.up.vector(),
        }
    }

    /// Plate `i` (0-based) with its wrench at every sample of `analog`; `taken` marks the
    /// channels of the plates before it.
    fn plate(&self, i: usize, analog: &Analog, taken: &[bool]) -> Result<Plate, String> {
        let code = *self
            .types
            .get(i)
            .ok_or("FORCE_PLATFORM:TYPE has no entry")?;
        let kind = PlateType::from_code(code)
            .ok_or_else(|| format!("type {code} is not supported (types 1 to 4 are)"))?;
        let c = self
            .corners
            .get(12 * i..12 * i + 12)
            .ok_or("FORCE_PLATFORM:CORNERS has no entry")?;
        let corner = |k: usize| Point3::new(c[3 * k], c[3 * k + 1], c[3 * k + 2]) * self.unit_m;
        let corners = [corner(0), corner(1), corner(2), corner(3)];
        let centre = Point3::from(corners.iter().map(|p| p.coords).sum::<Vector3<f64>>() / 4.0);
        let rotation = plate_axes(&corners).ok_or("its corners do not span a plane")?;
        let o = self
            .origins
            .get(3 * i..3 * i + 3)
            .ok_or("FORCE_PLATFORM:ORIGIN has no entry")?;
        let mut origin = Vector3::new(o[0], o[1], o[2]) * self.unit_m;
        if kind == PlateType::ForcePosition {
            origin.x = 0.0;
            origin.y = 0.0;
        }
        // The surface centre lies at negative z in the plate's axes (z points down into it).
        // Writers that store a positive z stored the opposite vector (ezc3d negates it, as we
        // do), except for type 3, whose x and y are Kistler's sensor offsets a and b: only the
        // depth's sign is changed there (ezc3d negates a and b too, which mirrors the centre of
        // pressure through the plate's centre: sample26's Kistler plates, checked against the
        // foot markers).
        if origin.z > 0.0 {
            if kind == PlateType::Kistler {
                origin.z = -origin.z;
            } else {
                origin = -origin;
            }
        }
        let rows = self.channel_rows;
        let n = kind.channels();
        if rows < n {
            return Err(format!(
                "FORCE_PLATFORM:CHANNEL has {rows} rows, type {} needs {n}",
                kind.code()
            ));
        }
        let channels = self
            .channel
            .get(rows * i..rows * i + n)
            .ok_or("FORCE_PLATFORM:CHANNEL has no column for it")?
            .iter()
            .map(|&ch| {
                (ch >= 1.0 && (ch as usize) <= analog.channels())
                    .then(|| ch as usize - 1)
                    .ok_or_else(|| {
                        format!(
                            "channel {ch} is not one of the {} analog channels",
                            analog.channels()
                        )
                    })
            })
            .collect::<Result<Vec<usize>, String>>()?;
        if let Some(&c) = channels.iter().find(|&&c| taken[c]) {
            return Err(format!("channel {} already feeds another plate", c + 1));
        }
        let cal = if kind == PlateType::Calibrated {
            Some(self.cal_matrix(i)?)
        } else {
            None
        };
        let cop_poly = (kind == PlateType::Kistler)
            .then(|| self.cop_poly.get(12 * i..12 * i + 12))
            .flatten()
            .and_then(|p| <[f64; 12]>::try_from(p).ok())
            .filter(|p| p.iter().all(|v| v.is_finite()));
        // Moments are in N × the points' length unit, as ezc3d reads them: the moment channels'
        // own `ANALOG:UNITS` are not trusted (gait-pig.c3d and Vicon_analysis.c3d say `Nm` over
        // N·mm values; read as N·m their centres of pressure fall metres off the plates).
        let moment_m = self.unit_m;
        let mut measured: Vec<Option<[f64; 6]>> = Vec::with_capacity(analog.n_samples());
        let mut ch = [0.0; 8];
        for s in 0..analog.n_samples() {
            let finite = channels.iter().zip(&mut ch).all(|(&c, v)| {
                *v = analog.value(s, c).unwrap_or(f64::NAN);
                v.is_finite()
            });
            measured.push(finite.then(|| {
                plate_wrench(
                    kind,
                    &ch,
                    origin,
                    cal.as_ref(),
                    moment_m,
                    self.unit_m,
                    rotation,
                )
            }));
        }
        if measured
            .iter()
            .flatten()
            .any(|w| w.iter().any(|v| !v.is_finite()))
        {
            return Err("its calibration gives non-finite values".into());
        }
        let impulse: f64 = measured
            .iter()
            .flatten()
            .map(|w| self.up.dot(&Vector3::new(w[0], w[1], w[2])))
            .sum();
        let sign = if impulse > 0.0 { 1.0 } else { -1.0 };
        let wrench = measured
            .into_iter()
            .map(|w| w.map(|w| w.map(|v| sign * v)))
            .collect();
        Ok(Plate {
            number: i + 1,
            kind,
            corners,
            centre,
            rotation,
            channels,
            sign,
            cop_poly,
            unit_m: self.unit_m,
            wrench,
        })
    }

    /// The 6 × 6 matrix of plate `i` (`CAL_MATRIX` `[6, 6, n]`, first index fastest, read as
    /// ezc3d does: element (row i, column j) at `i + 6·j`); an empty parameter is the identity.
    fn cal_matrix(&self, i: usize) -> Result<Matrix6<f64>, String> {
        let (values, dims) = self
            .cal
            .as_ref()
            .ok_or("type 4 needs FORCE_PLATFORM:CAL_MATRIX, which is missing")?;
        if values.is_empty() {
            return Ok(Matrix6::identity());
        }
        if dims.len() < 3 || (dims[2] as usize) <= i || dims[0] < 6 || dims[1] < 6 {
            return Err(format!(
                "FORCE_PLATFORM:CAL_MATRIX {dims:?} has no 6 × 6 entry for it"
            ));
        }
        let skip = dims[0] as usize * dims[1] as usize;
        let m = values
            .get(skip * i..skip * i + 36)
            .ok_or("FORCE_PLATFORM:CAL_MATRIX is cut short")?;
        let cal = Matrix6::from_fn(|r, c| m[c * 6 + r]);
        if cal.iter().all(|v| v.is_finite()) {
            Ok(cal)
        } else {
            Err("FORCE_PLATFORM:CAL_MATRIX holds non-finite values".into())
        }
    }
}

/// The plate's wrench (force N, moment N·m about the surface centre) in lab axes, from one sample
/// of its channels, as ezc3d computes it. `origin` (m) is the plate's `ORIGIN` with its z made
/// negative; `moment_m` metres per the moment channels' length unit.
fn plate_wrench(
    kind: PlateType,
    ch: &[f64; 8],
    origin: Vector3<f64>,
    cal: Option<&Matrix6<f64>>,
    moment_m: f64,
    unit_m: f64,
    rotation: Matrix3<f64>,
) -> [f64; 6] {
    let (force, moment) = match kind {
        PlateType::ForcePosition => {
            // The plate gives the centre of pressure (file length unit) and the free moment.
            let f = Vector3::new(ch[0], ch[1], ch[2]);
            let r = Vector3::new(ch[3], ch[4], 0.0) * unit_m;
            (f, r.cross(&f) + Vector3::new(0.0, 0.0, ch[5] * moment_m))
        }
        PlateType::SixChannel | PlateType::Calibrated => {
            let mut v = Vector6::new(ch[0], ch[1], ch[2], ch[3], ch[4], ch[5]);
            if let Some(cal) = cal {
                v = cal * v;
            }
            let f = Vector3::new(v[0], v[1], v[2]);
            let m = Vector3::new(v[3], v[4], v[5]) * moment_m;
            (f, m + f.cross(&origin))
        }
        PlateType::Kistler => {
            // ORIGIN holds the sensor offsets a, b (and the depth): sensors 1..4 at (a, b),
            // (−a, b), (−a, −b), (a, −b).
            let (a, b) = (origin.x, origin.y);
            let f = Vector3::new(ch[0] + ch[1], ch[2] + ch[3], ch[4] + ch[5] + ch[6] + ch[7]);
            let m = Vector3::new(
                b * (ch[4] + ch[5] - ch[6] - ch[7]),
                a * (ch[5] + ch[6] - ch[4] - ch[7]),
                b * (ch[1] - ch[0]) + a * (ch[2] - ch[3]),
            );
            (f, m + f.cross(&Vector3::new(0.0, 0.0, origin.z)))
        }
    };
    let (f, m) = (rotation * force, rotation * moment);
    [f.x, f.y, f.z, m.x, m.y, m.z]
}

/// The plate's axes from its corners: x from corner 2 to 1, y from corner 4 to 1 (made
/// perpendicular), z = x × y. `None` when the corners do not span a plane.
fn plate_axes(c: &[Point3<f64>; 4]) -> Option<Matrix3<f64>> {
    let x = c[0] - c[1];
    let y0 = c[0] - c[3];
    let z = x.cross(&y0);
    let y = z.cross(&x);
    let (x, y, z) = (
        x.try_normalize(1e-12)?,
        y.try_normalize(1e-12)?,
        z.try_normalize(1e-12)?,
    );
    Some(Matrix3::from_columns(&[x, y, z]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degenerate_corners_have_no_axes() {
        let p = Point3::new(1.0, 2.0, 0.0);
        assert!(plate_axes(&[p; 4]).is_none());
        let sq = [
            Point3::new(-1.0, -1.0, 0.0),
            Point3::new(-1.0, 1.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(1.0, -1.0, 0.0),
        ];
        let r = plate_axes(&sq).unwrap();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        // Corners listed clockwise seen from above (as walking2.c3d's): the plate's z points down.
        assert!((r.column(2) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    }

    use crate::files::c3d::Param;
    use crate::files::{LabAxes, LengthUnit};

    fn param(name: &str, kind: i8, dims: &[u8], values: &[f64]) -> Param {
        let data = match kind {
            2 => values
                .iter()
                .flat_map(|&v| (v as i16).to_le_bytes())
                .collect(),
            _ => values
                .iter()
                .flat_map(|&v| (v as f32).to_le_bytes())
                .collect(),
        };
        Param {
            group: "FORCE_PLATFORM".into(),
            name: name.into(),
            kind,
            dims: dims.to_vec(),
            data,
            description: String::new(),
        }
    }

    /// A plate 0.4 × 0.6 m centred at (1, 2, 0) m in a Z-up lab, its z pointing down, its x
    /// along lab −Y: corners listed clockwise seen from above, as walking2.c3d's (mm).
    const CORNERS_MM: [f64; 12] = [
        800.0, 1700.0, 0.0, 800.0, 2300.0, 0.0, 1200.0, 2300.0, 0.0, 1200.0, 1700.0, 0.0,
    ];

    /// What a subject does to the plate: a reaction `f` (N, lab) at `cop` (m, lab, on the
    /// surface) with free moment `tau` (N·m) about lab +Z.
    struct Load {
        f: Vector3<f64>,
        cop: Point3<f64>,
        tau: f64,
    }

    /// The channels of plate `kind` under `load`, one sample, with the plate's ORIGIN (mm).
    fn channels(kind: PlateType, load: &Load, origin_mm: [f64; 3], cal: &Matrix6<f64>) -> Vec<f64> {
        let c: Vec<Point3<f64>> = CORNERS_MM
            .chunks(3)
            .map(|v| Point3::new(v[0], v[1], v[2]) * 1e-3)
            .collect();
        let r = plate_axes(&[c[0], c[1], c[2], c[3]]).unwrap();
        let centre = Point3::new(1.0, 2.0, 0.0);
        // The load on the plate, in plate axes: force and moment about the surface centre.
        let f = r.transpose() * -load.f;
        let arm = r.transpose() * (load.cop - centre);
        let m_centre = arm.cross(&f) + r.transpose() * Vector3::new(0.0, 0.0, -load.tau);
        let o = Vector3::from(origin_mm) * 1e-3;
        match kind {
            PlateType::ForcePosition => {
                let tz = (m_centre - arm.cross(&f)).z;
                vec![f.x, f.y, f.z, arm.x * 1e3, arm.y * 1e3, tz * 1e3]
            }
            PlateType::SixChannel | PlateType::Calibrated => {
                let m = m_centre - f.cross(&o);
                let v = Vector6::new(f.x, f.y, f.z, m.x * 1e3, m.y * 1e3, m.z * 1e3);
                let v = if kind == PlateType::Calibrated {
                    cal.try_inverse().unwrap() * v
                } else {
                    v
                };
                v.iter().copied().collect()
            }
            PlateType::Kistler => {
                let (a, b) = (o.x, o.y);
                let m = m_centre - f.cross(&Vector3::new(0.0, 0.0, o.z));
                let (f12, f34) = ((f.x - m.z / b) / 2.0, (f.x + m.z / b) / 2.0);
                let (s, u, v) = (f.z, m.x / b, m.y / a);
                vec![
                    f12,
                    f34,
                    f.y / 2.0,
                    f.y / 2.0,
                    (s + u - v) / 4.0,
                    (s + u + v) / 4.0,
                    (s - u + v) / 4.0,
                    (s - u - v) / 4.0,
                ]
            }
        }
    }

    fn plates_of(
        kind: PlateType,
        samples: &[Vec<f64>],
        origin: [f64; 3],
        cal: &Matrix6<f64>,
    ) -> ForcePlates {
        let n = kind.channels();
        let mut params = vec![
            param("USED", 2, &[], &[1.0]),
            param("TYPE", 2, &[1], &[kind.code() as f64]),
            param("CORNERS", 4, &[3, 4, 1], &CORNERS_MM),
            param("ORIGIN", 4, &[3, 1], &origin),
            param(
                "CHANNEL",
                2,
                &[n as u8, 1],
                &(1..=n).map(|c| c as f64).collect::<Vec<_>>(),
            ),
        ];
        if kind == PlateType::Calibrated {
            let flat: Vec<f64> = (0..36).map(|k| cal[(k % 6, k / 6)]).collect();
            params.push(param("CAL_MATRIX", 4, &[6, 6, 1], &flat));
        }
        let params = Params {
            proc: None,
            params,
            groups: vec!["FORCE_PLATFORM".into()],
        };
        let mut units = vec!["N".to_string(); n];
        if matches!(kind, PlateType::SixChannel | PlateType::Calibrated) {
            units[3..6].fill("Nmm".into());
        }
        let analog = Analog {
            labels: (1..=n).map(|c| format!("A{c}")).collect(),
            descriptions: vec![String::new(); n],
            units,
            rate_hz: 1000.0,
            samples_per_frame: 2,
            raw: samples.iter().flatten().map(|&v| v as f32).collect(),
            scale: vec![1.0; n],
            offset: vec![0.0; n],
            gen_scale: 1.0,
        };
        ForcePlates::from_params(
            &params,
            Some(&analog),
            &Conversion::new(LengthUnit::Mm, LabAxes::Z_UP),
        )
    }

    #[test]
    fn every_type_gives_back_the_load_it_measured() {
        let loads = [
            Load {
                f: Vector3::new(30.0, -45.0, 700.0),
                cop: Point3::new(1.05, 1.9, 0.0),
                tau: 2.5,
            },
            Load {
                f: Vector3::new(-80.0, 10.0, 350.0),
                cop: Point3::new(0.9, 2.2, 0.0),
                tau: -1.0,
            },
            Load {
                f: Vector3::new(5.0, 5.0, 10.0),
                cop: Point3::new(1.0, 2.0, 0.0),
                tau: 0.0,
            },
        ];
        // A non-symmetric calibration, so that a transposed reading would fail.
        let cal = Matrix6::from_fn(|r, c| {
            if r == c {
                1.0 + 0.1 * r as f64
            } else {
                0.02 * (r as f64 - 2.0 * c as f64)
            }
        });
        for (kind, origin) in [
            (PlateType::ForcePosition, [0.0, 0.0, 0.0]),
            (PlateType::SixChannel, [1.5, -0.7, -37.5]),
            (PlateType::Calibrated, [0.8, -0.2, -43.5]),
            (PlateType::Kistler, [120.0, 200.0, -58.0]),
        ] {
            let samples: Vec<Vec<f64>> = loads
                .iter()
                .map(|l| channels(kind, l, origin, &cal))
                .collect();
            let fp = plates_of(kind, &samples, origin, &cal);
            assert!(fp.warnings.is_empty(), "{kind:?}: {:?}", fp.warnings);
            assert_eq!((fp.plates.len(), fp.n_samples()), (1, 3), "{kind:?}");
            assert_eq!(
                fp.plates[0].sign, -1.0,
                "{kind:?}: these channels give the load"
            );
            for (s, l) in loads.iter().enumerate() {
                let got = fp.sample(0, s).unwrap();
                assert!(
                    (got.force - l.f).norm() < 1e-3 * l.f.norm(),
                    "{kind:?} {s}: {got:?}"
                );
                assert!((got.time_s - s as f64 / 1000.0).abs() < 1e-12);
                if l.f.z < COP_THRESHOLD_N {
                    assert_eq!((got.cop, got.free_moment), (None, None), "{kind:?} {s}");
                    continue;
                }
                let cop = got.cop.unwrap();
                assert!(
                    (cop - l.cop).norm() < 1e-4,
                    "{kind:?} {s}: CoP {cop} vs {}",
                    l.cop
                );
                let tau = got.free_moment.unwrap();
                assert!(
                    (tau - l.tau).abs() < 1e-3,
                    "{kind:?} {s}: free moment {tau} vs {}",
                    l.tau
                );
            }
            // Per point frame (2 samples): the mean wrench of samples 0 and 1.
            let f0 = fp.at_frame(0, 0).unwrap();
            assert!(
                (f0.force - (loads[0].f + loads[1].f) / 2.0).norm() < 1e-2,
                "{kind:?}"
            );
            let f1 = fp.at_frame(0, 1).unwrap();
            assert!((f1.force - loads[2].f).norm() < 1e-3, "{kind:?}");
            assert!(fp.at_frame(0, 2).is_none());
            // Model axes: forward = lab X, up = lab Z, right = −lab Y.
            let model = fp.to_model(&Conversion::new(LengthUnit::Mm, LabAxes::Z_UP));
            let m = model.sample(0, 0).unwrap();
            let l = &loads[0];
            assert!((m.force - Vector3::new(l.f.x, l.f.z, -l.f.y)).norm() < 1e-3 * l.f.norm());
            let cop = m.cop.unwrap();
            assert!(
                (cop - Point3::new(l.cop.x, l.cop.z, -l.cop.y)).norm() < 1e-4,
                "{kind:?}"
            );
            assert!((m.free_moment.unwrap() - l.tau).abs() < 1e-3);
            // An ORIGIN stored with a positive depth reads the same (type 3: a and b kept).
            let flipped = [-origin[0], -origin[1], -origin[2]];
            let flipped = if kind == PlateType::Kistler {
                [origin[0], origin[1], -origin[2]]
            } else {
                flipped
            };
            if origin[2] != 0.0 {
                let again = plates_of(kind, &samples, flipped, &cal);
                assert_eq!(again.sample(0, 0), fp.sample(0, 0), "{kind:?}");
            }
        }
    }

    #[test]
    fn unusable_plates_are_left_out_with_a_reason() {
        let cal = Matrix6::identity();
        let samples = vec![vec![0.0; 6]];
        let mut fp = plates_of(PlateType::SixChannel, &samples, [0.0, 0.0, -40.0], &cal);
        assert_eq!(fp.plates.len(), 1);
        // Type 4 without a CAL_MATRIX; a channel past the analog channels; flat corners.
        let mut params = Params {
            proc: None,
            params: vec![
                param("USED", 2, &[], &[3.0]),
                param("TYPE", 2, &[3], &[4.0, 2.0, 2.0]),
                param(
                    "CORNERS",
                    4,
                    &[3, 4, 3],
                    &[CORNERS_MM.as_slice(), &CORNERS_MM, &[0.0; 12]].concat(),
                ),
                param("ORIGIN", 4, &[3, 3], &[0.0; 9]),
                param(
                    "CHANNEL",
                    2,
                    &[6, 3],
                    &[
                        1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 1.0, 2.0, 3.0, 4.0, 5.0, 9.0, 1.0, 2.0, 3.0,
                        4.0, 5.0, 6.0,
                    ],
                ),
            ],
            groups: vec!["FORCE_PLATFORM".into()],
        };
        let analog = Analog {
            labels: vec!["A".into(); 6],
            descriptions: vec![String::new(); 6],
            units: vec![String::new(); 6],
            rate_hz: 100.0,
            samples_per_frame: 1,
            raw: vec![f32::NAN; 6],
            scale: vec![1.0; 6],
            offset: vec![0.0; 6],
            gen_scale: 1.0,
        };
        let conv = Conversion::new(LengthUnit::Mm, LabAxes::Z_UP);
        fp = ForcePlates::from_params(&params, Some(&analog), &conv);
        assert!(fp.plates.is_empty());
        assert_eq!(fp.warnings.len(), 3, "{:?}", fp.warnings);
        assert!(fp.warnings[0].contains("CAL_MATRIX"), "{}", fp.warnings[0]);
        assert!(fp.warnings[1].contains("channel 9"), "{}", fp.warnings[1]);
        assert!(fp.warnings[2].contains("corners"), "{}", fp.warnings[2]);
        // A plate over non-finite samples: no sample at all, never NaN.
        params.params[1] = param("TYPE", 2, &[3], &[2.0, 2.0, 2.0]);
        params.params[0] = param("USED", 2, &[], &[1.0]);
        fp = ForcePlates::from_params(&params, Some(&analog), &conv);
        assert_eq!(fp.plates.len(), 1);
        assert_eq!((fp.sample(0, 0), fp.at_frame(0, 0)), (None, None));
        assert!(ForcePlates::from_params(&params, None, &conv).warnings[0].contains("no analog"));
    }
}
