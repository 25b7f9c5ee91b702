//! The model file format (RON) and its validation into a [`Model`].
//!
//! Layout: see `assets/models/bip2000.ron`. Frames are listed from frame 1 (frame 0, the world,
//! is implicit); q indices in the file are 1-based (`q: 4` is q4); lengths are affine in q.

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

use crate::NQ;
use crate::affine::{Affine, AffineError, MAX_TERMS};
use crate::body_point::BodyPoint;
use crate::kinematics::Chains;
use crate::limits::Bounds;
use crate::model::{Body, Frame, Joint, Model, Tag};

/// What is wrong with a model file; `field` names the place (e.g. `frame 10 "r_shank".r`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Not RON, or a field missing, misspelled or of the wrong type.
    #[error("model file, line {line}, column {col}: {message}")]
    Parse {
        line: usize,
        col: usize,
        message: String,
    },
    /// An antecedent that is not an earlier frame.
    #[error("{field}: antecedent {antecedent} is not an earlier frame")]
    BadAntecedent { field: String, antecedent: usize },
    /// A q index outside q1..q25.
    #[error("{field}: q{q} is not in q1..q{NQ}")]
    BadQIndex { field: String, q: usize },
    /// NaN or infinity where a finite number is needed.
    #[error("{field}: {value} is not a finite number")]
    NonFinite { field: String, value: f64 },
    /// A list of the wrong length.
    #[error("{field}: expected {expected} entries, found {found}")]
    WrongCount {
        field: String,
        expected: usize,
        found: usize,
    },
    /// A joint sign other than +1 or -1.
    #[error("{field}: joint sign must be 1.0 or -1.0, found {sign}")]
    BadSign { field: String, sign: f64 },
    /// An affine quantity with too many q terms.
    #[error("{field}: more than {MAX_TERMS} q terms")]
    TooManyTerms { field: String },
    /// A tag on a frame that does not exist.
    #[error("{field}: frame {frame} does not exist")]
    BadFrame { field: String, frame: usize },
    /// A name used twice.
    #[error("{field}: name {name:?} is used twice")]
    Duplicate { field: String, name: String },
    /// A value out of its domain (negative mass, lower bound above upper bound).
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: &'static str },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelSpec {
    name: String,
    q_names: Vec<String>,
    frames: Vec<FrameSpec>,
    tags: Vec<TagSpec>,
    limits: LimitsSpec,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FrameSpec {
    name: String,
    antecedent: usize,
    #[serde(default)]
    r: AffineSpec,
    #[serde(default)]
    lambda: AffineSpec,
    alpha: f64,
    theta: f64,
    joint: JointSpec,
    #[serde(default)]
    body: BodySpec,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct AffineSpec {
    #[serde(default)]
    c: f64,
    #[serde(default)]
    q: Vec<(usize, f64)>,
}

#[derive(Deserialize)]
enum JointSpec {
    Fixed,
    Revolute { q: usize, sign: f64 },
    Prismatic { q: usize, sign: f64 },
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct BodySpec {
    mass: f64,
    com: (f64, f64, f64),
    #[serde(default)]
    inertia: (f64, f64, f64, f64, f64, f64),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TagSpec {
    name: String,
    description: String,
    frame: usize,
    local: (AffineSpec, AffineSpec, AffineSpec),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsSpec {
    robot: Vec<BoundSpec>,
    human: Vec<BoundSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoundSpec {
    #[serde(default = "neg_inf")]
    lo: f64,
    #[serde(default = "pos_inf")]
    hi: f64,
}

fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}

fn pos_inf() -> f64 {
    f64::INFINITY
}

/// Parses and validates a model file.
pub(crate) fn parse(s: &str) -> Result<Model, ModelError> {
    let spec: ModelSpec = ron::from_str(s).map_err(|e| ModelError::Parse {
        line: e.position.line,
        col: e.position.col,
        message: e.code.to_string(),
    })?;
    build(spec)
}

fn finite(field: impl FnOnce() -> String, value: f64) -> Result<f64, ModelError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ModelError::NonFinite {
            field: field(),
            value,
        })
    }
}

fn q_index(field: impl FnOnce() -> String, q: usize) -> Result<usize, ModelError> {
    if (1..=NQ).contains(&q) {
        Ok(q - 1)
    } else {
        Err(ModelError::BadQIndex { field: field(), q })
    }
}

pub(crate) fn affine(field: &str, spec: &AffineSpec) -> Result<Affine, ModelError> {
    let mut a = Affine::constant(finite(|| format!("{field}.c"), spec.c)?);
    for (k, &(q, coef)) in spec.q.iter().enumerate() {
        let i = q_index(|| format!("{field}.q[{k}]"), q)?;
        let coef = finite(|| format!("{field}.q[{k}]"), coef)?;
        add_term(field, &mut a, i, coef)?;
    }
    Ok(a)
}

fn add_term(field: &str, a: &mut Affine, i: usize, coef: f64) -> Result<(), ModelError> {
    a.add_term(i, coef).map_err(|e| match e {
        AffineError::BadIndex { index } => ModelError::BadQIndex {
            field: field.into(),
            q: index + 1,
        },
        AffineError::TooManyTerms => ModelError::TooManyTerms {
            field: field.into(),
        },
    })
}

fn check_count(field: &str, expected: usize, found: usize) -> Result<(), ModelError> {
    if expected == found {
        Ok(())
    } else {
        Err(ModelError::WrongCount {
            field: field.into(),
            expected,
            found,
        })
    }
}

fn check_unique<'a>(field: &str, names: impl Iterator<Item = &'a str>) -> Result<(), ModelError> {
    let mut seen = std::collections::HashSet::new();
    for n in names {
        if !seen.insert(n) {
            return Err(ModelError::Duplicate {
                field: field.into(),
                name: n.into(),
            });
        }
    }
    Ok(())
}

fn build(spec: ModelSpec) -> Result<Model, ModelError> {
    check_count("q_names", NQ, spec.q_names.len())?;
    check_unique("q_names", spec.q_names.iter().map(String::as_str))?;
    let mut frames = vec![Frame {
        name: "world".into(),
        parent: 0,
        alpha: 0.0,
        alpha_trig: [1.0, 0.0, 1.0, 0.0],
        r: Affine::constant(0.0),
        theta: Affine::constant(0.0),
        lambda: Affine::constant(0.0),
        joint: Joint::Fixed,
        body: Body {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia_origin: Matrix3::zeros(),
        },
    }];
    for (k, f) in spec.frames.iter().enumerate() {
        frames.push(build_frame(k + 1, f)?);
    }
    check_unique("frames.name", frames.iter().map(|f| f.name.as_str()))?;
    let tags = spec
        .tags
        .iter()
        .enumerate()
        .map(|(k, t)| build_tag(k, t, frames.len()))
        .collect::<Result<Vec<_>, _>>()?;
    check_unique("tags.name", tags.iter().map(|t| t.name.as_str()))?;
    let robot_limits = build_limits("limits.robot", &spec.limits.robot)?;
    let human_limits = build_limits("limits.human", &spec.limits.human)?;
    let total_mass: f64 = frames.iter().map(|f| f.body.mass).sum();
    if total_mass <= 0.0 {
        // The centre of mass would be undefined.
        return Err(ModelError::Invalid {
            field: "frames.body.mass".into(),
            reason: "total mass is zero",
        });
    }
    Ok(Model {
        name: spec.name,
        tags,
        q_names: spec.q_names,
        robot_limits,
        human_limits,
        total_mass,
        chains: Chains::new(&frames),
        frames,
    })
}

fn build_frame(j: usize, f: &FrameSpec) -> Result<Frame, ModelError> {
    let field = format!("frame {j} {:?}", f.name);
    if f.antecedent >= j {
        return Err(ModelError::BadAntecedent {
            field: format!("{field}.antecedent"),
            antecedent: f.antecedent,
        });
    }
    let alpha = finite(|| format!("{field}.alpha"), f.alpha)?;
    let r = affine(&format!("{field}.r"), &f.r)?;
    let mut lambda = affine(&format!("{field}.lambda"), &f.lambda)?;
    let mut theta = Affine::constant(finite(|| format!("{field}.theta"), f.theta)?);
    let joint = match f.joint {
        JointSpec::Fixed => Joint::Fixed,
        JointSpec::Revolute { q, sign } | JointSpec::Prismatic { q, sign } => {
            let jf = format!("{field}.joint");
            let i = q_index(|| format!("{jf}.q"), q)?;
            if sign != 1.0 && sign != -1.0 {
                return Err(ModelError::BadSign {
                    field: format!("{jf}.sign"),
                    sign,
                });
            }
            if matches!(f.joint, JointSpec::Revolute { .. }) {
                add_term(&format!("{field}.theta"), &mut theta, i, sign)?;
                Joint::Revolute { q: i, sign }
            } else {
                add_term(&format!("{field}.lambda"), &mut lambda, i, sign)?;
                Joint::Prismatic { q: i, sign }
            }
        }
    };
    Ok(Frame {
        name: f.name.clone(),
        parent: f.antecedent,
        alpha,
        alpha_trig: [
            alpha.cos(),
            alpha.sin(),
            (0.5 * alpha).cos(),
            (0.5 * alpha).sin(),
        ],
        r,
        theta,
        lambda,
        joint,
        body: build_body(&field, &f.body)?,
    })
}

fn build_body(field: &str, b: &BodySpec) -> Result<Body, ModelError> {
    let mass = finite(|| format!("{field}.body.mass"), b.mass)?;
    if mass < 0.0 {
        return Err(ModelError::Invalid {
            field: format!("{field}.body.mass"),
            reason: "negative mass",
        });
    }
    let (gx, gy, gz) = b.com;
    let (xx, yy, zz, xy, xz, yz) = b.inertia;
    for v in [gx, gy, gz] {
        finite(|| format!("{field}.body.com"), v)?;
    }
    for v in [xx, yy, zz, xy, xz, yz] {
        finite(|| format!("{field}.body.inertia"), v)?;
    }
    Ok(Body {
        mass,
        com: Vector3::new(gx, gy, gz),
        inertia_origin: Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz),
    })
}

fn build_tag(k: usize, t: &TagSpec, n_frames: usize) -> Result<Tag, ModelError> {
    let field = format!("tag {} {:?}", k + 1, t.name);
    if t.frame >= n_frames {
        return Err(ModelError::BadFrame {
            field: format!("{field}.frame"),
            frame: t.frame,
        });
    }
    let local = [
        affine(&format!("{field}.local.x"), &t.local.0)?,
        affine(&format!("{field}.local.y"), &t.local.1)?,
        affine(&format!("{field}.local.z"), &t.local.2)?,
    ];
    Ok(Tag {
        name: t.name.clone(),
        description: t.description.clone(),
        point: BodyPoint::affine(t.frame, local),
    })
}

fn build_limits(field: &str, spec: &[BoundSpec]) -> Result<[Bounds; NQ], ModelError> {
    check_count(field, NQ, spec.len())?;
    let mut out = [Bounds::FREE; NQ];
    for (i, b) in spec.iter().enumerate() {
        if b.lo.is_nan() || b.hi.is_nan() {
            return Err(ModelError::NonFinite {
                field: format!("{field}[{i}]"),
                value: f64::NAN,
            });
        }
        if b.lo > b.hi {
            return Err(ModelError::Invalid {
                field: format!("{field}[{i}]"),
                reason: "lo is above hi",
            });
        }
        out[i] = Bounds { lo: b.lo, hi: b.hi };
    }
    Ok(out)
}
