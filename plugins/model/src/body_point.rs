//! A point attached to a frame of the model: a tag, or a user's skin marker.

use nalgebra::Vector3;

use crate::Q;
use crate::affine::Affine;

/// A point fixed on frame `frame`, at a local position (frame axes) that may be affine in q
/// (the foot tags sit `q25` = ankle height below the ankle axis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyPoint {
    /// Frame the point moves with (HuMAnS frame number, 0 = world).
    pub frame: usize,
    local: [Affine; 3],
}

impl BodyPoint {
    /// A point at a constant local position on `frame` (a user marker).
    pub fn fixed(frame: usize, local: Vector3<f64>) -> Self {
        Self {
            frame,
            local: [0, 1, 2].map(|c| Affine::constant(local[c])),
        }
    }

    /// A point whose local coordinates (x, y, z) are affine in q.
    pub fn affine(frame: usize, local: [Affine; 3]) -> Self {
        Self { frame, local }
    }

    /// Local position at `q`, in the axes of `frame`.
    #[inline]
    pub fn local_at(&self, q: &Q) -> Vector3<f64> {
        Vector3::new(
            self.local[0].eval(q),
            self.local[1].eval(q),
            self.local[2].eval(q),
        )
    }

    /// The affine local coordinates (x, y, z).
    pub fn local(&self) -> &[Affine; 3] {
        &self.local
    }

    /// The same point moved by `offset` (frame axes): for calibrated marker offsets.
    pub fn offset_by(&self, offset: Vector3<f64>) -> Self {
        let mut p = *self;
        for c in 0..3 {
            p.local[c].c += offset[c];
        }
        p
    }
}
