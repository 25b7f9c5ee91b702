//! # bip_model: the BIP2000 biped as a Khalil-Kleinfinger model
//!
//! The robot is data (`assets/models/bip2000.ron`): 23 frames placed by the modified
//! Denavit-Hartenberg (Khalil-Kleinfinger) convention of HuMAnS, 25 tags, masses and inertias,
//! two limit sets. The engine is generic: world pose of every frame, positions of any body
//! points, their analytic Jacobian with respect to all 25 entries of q (21 DOF + 4 body
//! dimensions), the centre of mass. [`Model`] is immutable and shared; [`Data`] is the
//! per-user workspace, so the per-frame path allocates nothing. Marker sets ([`MarkerSet`]) and
//! the captured [`MarkerFrame`] live here too, below both capture and posture.
//!
//! q layout (0-based index i holds q_{i+1} of the report): q1..q15 joints, q16..q18 pelvis
//! translation, q19..q21 pelvis roll/yaw/pitch, q22..q25 hip half-width, femur, tibia, ankle
//! height. World axes: X forward, Y up, Z right; SI units.
//!
//! ```
//! use bip_model::{Model, MarkerSet, standing, NQ};
//! use nalgebra::Point3;
//!
//! let model = Model::bip2000();
//! let mut data = model.new_data();
//! let q = standing();
//! model.forward_kinematics(&mut data, &q);
//! let head = model.point_position(&data, &q, &model.tag_point(17)); // T18, top right of trunk
//! assert!((head.y - 1.691).abs() < 1e-9);
//!
//! let set = MarkerSet::report13(&model);
//! let mut pos = vec![Point3::origin(); set.points().len()];
//! let mut jac = vec![[0.0; NQ]; 3 * set.points().len()];
//! model.points_jacobian(&data, &q, set.points(), &mut pos, &mut jac);
//! assert_eq!(jac[3 * 4 + 1][16], 1.0); // right hip (T07) rises with q17, the pelvis height
//! ```

pub mod actuators;
pub mod affine;
pub mod body_point;
pub mod feet;
pub mod kinematics;
pub mod limits;
pub mod marker_frame;
pub mod markerset;
pub mod mjcf;
pub mod model;
pub mod model_file;
pub mod urdf;

#[cfg(feature = "bevy")]
pub mod plugin;

pub use affine::Affine;
pub use body_point::BodyPoint;
pub use kinematics::Data;
pub use limits::{Bounds, LimitSet};
pub use marker_frame::{FrameFlags, MarkerFrame};
pub use markerset::{
    BUILTIN_NAMES, Detection, MarkerEntry, MarkerSet, MarkerSetError, SetMatch, normalize_label,
};
pub use model::{Body, Frame, Joint, Model};
pub use model_file::ModelError;

/// Length of q: 21 degrees of freedom and 4 body dimensions.
pub const NQ: usize = 25;

/// A configuration; index i holds q_{i+1} of the report.
pub type Q = [f64; NQ];

/// Nominal body dimensions q22..q25 of BIP2000: hip half-width, femur, tibia, ankle height [m].
pub const NOMINAL_DIMS: [f64; 4] = [0.110, 0.410, 0.410, 0.083];

/// 0-based index of the first body dimension (q22).
pub const DIMS_START: usize = 21;

/// Whether q index `i` (0-based) is an angle (joints q1..q15, pelvis rotations q19..q21) rather
/// than a length (pelvis translation q16..q18, dimensions q22..q25).
pub const fn is_angle(i: usize) -> bool {
    i < 15 || (i >= 18 && i < DIMS_START)
}

/// Standing straight with the nominal dimensions: all joints and the pelvis at zero.
pub fn standing() -> Q {
    with_dims(&[0.0; NQ], NOMINAL_DIMS)
}

/// `q` with its body dimensions q22..q25 replaced by `dims`.
pub fn with_dims(q: &Q, dims: [f64; 4]) -> Q {
    let mut out = *q;
    out[DIMS_START..].copy_from_slice(&dims);
    out
}
