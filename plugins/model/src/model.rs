//! The immutable model: frames of the Khalil-Kleinfinger tree, bodies, tags, q names, limits.

use std::sync::{Arc, OnceLock};

use nalgebra::{Matrix3, Vector3};

use crate::affine::Affine;
use crate::body_point::BodyPoint;
use crate::kinematics::Chains;
use crate::limits::{Bounds, LimitSet};
use crate::model_file::{self, ModelError};
use crate::{Data, NQ};

/// The embedded BIP2000 model file.
const BIP2000_RON: &str = include_str!("../../../assets/models/bip2000.ron");

/// What moves a frame relative to its antecedent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Joint {
    /// Nothing: the frame is rigidly attached (its lengths may still depend on dimensions).
    Fixed,
    /// Rotation `sign · q[q]` about the frame's z axis (0-based q index).
    Revolute { q: usize, sign: f64 },
    /// Translation `sign · q[q]` along the frame's z axis (0-based q index).
    Prismatic { q: usize, sign: f64 },
}

impl Joint {
    /// The 0-based q index that drives the joint, if any.
    pub fn q_index(&self) -> Option<usize> {
        match *self {
            Joint::Fixed => None,
            Joint::Revolute { q, .. } | Joint::Prismatic { q, .. } => Some(q),
        }
    }
}

/// Mass properties of the solid carried by a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Mass [kg].
    pub mass: f64,
    /// Centre of mass in frame axes [m].
    pub com: Vector3<f64>,
    /// Inertia tensor about the frame ORIGIN, in frame axes [kg·m²] (as in HuMAnS).
    pub inertia_origin: Matrix3<f64>,
}

impl Body {
    /// Inertia tensor about the centre of mass, frame axes: `I_O − m(|G|²·1 − G Gᵀ)`.
    /// For the coarse source data of light solids this may be slightly indefinite.
    pub fn inertia_com(&self) -> Matrix3<f64> {
        let g = self.com;
        self.inertia_origin
            - (Matrix3::identity() * g.norm_squared() - g * g.transpose()) * self.mass
    }
}

/// One frame of the tree (frame 0 is the world).
#[derive(Clone, Debug)]
pub struct Frame {
    pub(crate) name: String,
    pub(crate) parent: usize,
    pub(crate) alpha: f64,
    /// cos α, sin α, cos α/2, sin α/2: the constant part of the local rotation.
    pub(crate) alpha_trig: [f64; 4],
    pub(crate) r: Affine,
    pub(crate) theta: Affine,
    pub(crate) lambda: Affine,
    pub(crate) joint: Joint,
    pub(crate) body: Body,
}

impl Frame {
    /// Frame name (e.g. "r_thigh").
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Antecedent frame number (0 for the world itself).
    pub fn parent(&self) -> usize {
        self.parent
    }
    /// Constant twist α about the antecedent's x axis [rad].
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
    /// Offset along the antecedent's x axis (HuMAnS `r`, KK `d`), affine in q.
    pub fn r(&self) -> &Affine {
        &self.r
    }
    /// Rotation about the new z axis, joint term included, affine in q.
    pub fn theta(&self) -> &Affine {
        &self.theta
    }
    /// Offset along the new z axis (HuMAnS `lambda`, KK `r`), joint term included, affine in q.
    pub fn lambda(&self) -> &Affine {
        &self.lambda
    }
    /// The joint variable driving this frame.
    pub fn joint(&self) -> Joint {
        self.joint
    }
    /// Mass properties of the solid of this frame (zero mass for virtual frames).
    pub fn body(&self) -> &Body {
        &self.body
    }
}

/// A named point of the model (HuMAnS tag).
#[derive(Clone, Debug)]
pub struct Tag {
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) point: BodyPoint,
}

/// Immutable kinematic and mass model, shared (`Arc`) by every user; per-user buffers are in
/// [`Data`].
#[derive(Clone, Debug)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) frames: Vec<Frame>,
    pub(crate) tags: Vec<Tag>,
    pub(crate) q_names: Vec<String>,
    pub(crate) robot_limits: [Bounds; NQ],
    pub(crate) human_limits: [Bounds; NQ],
    pub(crate) total_mass: f64,
    /// Per frame, the q-dependent table entries of the frame and its ancestors (Jacobian terms).
    pub(crate) chains: Chains,
}

impl Model {
    /// The BIP2000 model embedded from `assets/models/bip2000.ron` (parsed once, then shared).
    pub fn bip2000() -> Arc<Model> {
        static MODEL: OnceLock<Arc<Model>> = OnceLock::new();
        MODEL
            .get_or_init(|| {
                // The embedded file is part of the crate; `tests::embedded_model_parses` checks it.
                Arc::new(Model::from_ron_str(BIP2000_RON).expect("embedded bip2000.ron is valid"))
            })
            .clone()
    }

    /// Parses and validates a model file (format: see `assets/models/bip2000.ron`).
    pub fn from_ron_str(s: &str) -> Result<Model, ModelError> {
        model_file::parse(s)
    }

    /// Model name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// A workspace for this model, sized once.
    pub fn new_data(&self) -> Data {
        Data::new(self.frames.len())
    }

    /// Number of frames, the world (frame 0) included.
    pub fn n_frames(&self) -> usize {
        self.frames.len()
    }

    /// Name of frame `j` ("world" for 0).
    pub fn frame_name(&self, j: usize) -> &str {
        &self.frames[j].name
    }

    /// Antecedent of frame `j`; `None` for the world.
    pub fn frame_parent(&self, j: usize) -> Option<usize> {
        (j != 0).then(|| self.frames[j].parent)
    }

    /// Frame number by name.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }

    /// Full description of frame `j`.
    pub fn frame(&self, j: usize) -> &Frame {
        &self.frames[j]
    }

    /// Number of tags (25 for BIP2000).
    pub fn n_tags(&self) -> usize {
        self.tags.len()
    }

    /// Tag `tag` as a body point (tag 0 is "T01").
    pub fn tag_point(&self, tag: usize) -> BodyPoint {
        self.tags[tag].point
    }

    /// Tag index by name ("T01" → 0).
    pub fn tag_index(&self, name: &str) -> Option<usize> {
        self.tags.iter().position(|t| t.name == name)
    }

    /// Tag name ("T01").
    pub fn tag_name(&self, tag: usize) -> &str {
        &self.tags[tag].name
    }

    /// What the tag is ("right exterior toe").
    pub fn tag_description(&self, tag: usize) -> &str {
        &self.tags[tag].description
    }

    /// Name of q entry `i` (0-based), e.g. "q4_r_hip_sagittal".
    pub fn q_name(&self, i: usize) -> &str {
        &self.q_names[i]
    }

    /// Bounds of every q entry for a limit set; free entries are ±infinity.
    pub fn limits(&self, set: LimitSet) -> &[Bounds; NQ] {
        match set {
            LimitSet::Robot => &self.robot_limits,
            LimitSet::Human => &self.human_limits,
        }
    }

    /// Sum of the masses of all bodies [kg].
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_model_parses() {
        let m = Model::from_ron_str(BIP2000_RON).unwrap();
        assert_eq!(m.n_frames(), 24);
        assert_eq!(m.n_tags(), 25);
        assert_eq!(m.frame_parent(12), Some(11));
        assert_eq!(m.frame_parent(0), None);
        assert_eq!(m.tag_index("T07"), Some(6));
        assert_eq!(m.q_name(3), "q4_r_hip_sagittal");
        assert!(m.limits(LimitSet::Robot)[19].is_free());
        for i in 0..NQ {
            assert!(
                m.q_name(i).starts_with(&format!("q{}_", i + 1)),
                "{}",
                m.q_name(i)
            );
        }
        // Knee stops (reference 1.6b) and the free pelvis in both sets.
        assert_eq!(m.limits(LimitSet::Robot)[2], Bounds { lo: 0.11, hi: 1.41 });
        for set in [LimitSet::Robot, LimitSet::Human] {
            assert!((15..21).all(|i| m.limits(set)[i].is_free()));
            assert!((0..15).chain(21..NQ).all(|i| !m.limits(set)[i].is_free()));
        }
    }

    #[test]
    fn com_inertia_of_a_point_mass_offset_is_removed() {
        let g = Vector3::new(0.0, 0.0, 2.0);
        let body = Body {
            mass: 3.0,
            com: g,
            inertia_origin: Matrix3::from_diagonal(&Vector3::new(12.0, 12.0, 0.0)),
        };
        assert!(body.inertia_com().norm() < 1e-12);
    }
}
