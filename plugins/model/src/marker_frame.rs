//! `MarkerFrame`: the one stream type every capture source produces and the solver consumes.
//! It lives here, below capture and posture, so neither depends on the other.
//!
//! Positions are in the model's frame and units (metres, Y up, X forward, Z right): files and
//! devices convert at their boundary. A missing marker is `None`, never a sentinel value.

use nalgebra::Point3;
use std::sync::Arc;

/// Status flags of one captured frame (bit set).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct FrameFlags(pub u32);

impl FrameFlags {
    /// The device reported a problem with this frame (e.g. NDI system-status bits).
    pub const DEVICE_WARNING: u32 = 1 << 0;
    /// One or more frames were lost just before this one (frame-number gap).
    pub const AFTER_GAP: u32 = 1 << 1;
    /// Some input values were NaN/inf and were turned into missing markers.
    pub const NON_FINITE_INPUT: u32 = 1 << 2;
    /// Stray (unlabelled) markers were labelled by prediction for this frame.
    pub const RELABELLED: u32 = 1 << 3;

    pub fn contains(self, bit: u32) -> bool {
        self.0 & bit != 0
    }
    pub fn insert(&mut self, bit: u32) {
        self.0 |= bit;
    }
}

/// One frame of marker positions, labelled.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerFrame {
    /// Device (or file) time of the frame, in seconds since the start of the stream.
    pub time: f64,
    /// Device frame number: the clock of the stream.
    pub frame_no: u64,
    /// One entry per label; `None` when the marker is occluded or invalid.
    pub markers: Vec<Option<Point3<f64>>>,
    /// Labels of `markers`, shared by every frame of a stream.
    pub labels: Arc<[String]>,
    pub flags: FrameFlags,
}

impl MarkerFrame {
    /// A frame with every marker missing.
    pub fn empty(labels: Arc<[String]>, time: f64, frame_no: u64) -> Self {
        MarkerFrame {
            time,
            frame_no,
            markers: vec![None; labels.len()],
            labels,
            flags: FrameFlags::default(),
        }
    }

    /// Number of markers present in this frame.
    pub fn visible(&self) -> usize {
        self.markers.iter().filter(|m| m.is_some()).count()
    }

    /// Replaces non-finite positions by `None` and flags the frame if any were found.
    pub fn sanitize(&mut self) {
        let mut bad = false;
        for m in &mut self.markers {
            if let Some(p) = m
                && !p.coords.iter().all(|v| v.is_finite())
            {
                *m = None;
                bad = true;
            }
        }
        if bad {
            self.flags.insert(FrameFlags::NON_FINITE_INPUT);
        }
    }

    /// Position of the marker with this label, if present.
    pub fn get(&self, label: &str) -> Option<Point3<f64>> {
        let i = self.labels.iter().position(|l| l == label)?;
        self.markers[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitize_turns_nan_into_missing_and_flags() {
        let labels: Arc<[String]> = vec!["T01".to_string(), "T02".to_string()].into();
        let mut f = MarkerFrame::empty(labels, 0.0, 0);
        f.markers[0] = Some(Point3::new(f64::NAN, 0.0, 0.0));
        f.markers[1] = Some(Point3::new(1.0, 2.0, 3.0));
        f.sanitize();
        assert_eq!(f.markers[0], None);
        assert_eq!(f.get("T02"), Some(Point3::new(1.0, 2.0, 3.0)));
        assert!(f.flags.contains(FrameFlags::NON_FINITE_INPUT));
        assert_eq!(f.visible(), 1);
    }
}
