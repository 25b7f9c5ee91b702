//! `MarkerFrame`: the one stream type every capture source produces.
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

/// The clock of a stream: the device's frame numbers (u32, wrapping) extended to 64 bits, with
/// gaps counted as dropped frames and repeats reported as duplicates. After [`Self::restart`]
/// (a reconnect: the device may count from anew) numbering continues from the last frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameClock {
    last_raw: Option<u32>,
    last_no: u64,
    started: bool,
}

impl FrameClock {
    /// Forgets the device's last frame number (keeps the extended count).
    pub fn restart(&mut self) {
        self.last_raw = None;
    }

    /// The extended number of a frame and the frames dropped just before it, or `None` for a
    /// repeat of the previous number. A frame without a device number takes `host_frame`.
    pub fn tick(&mut self, raw: Option<u32>, host_frame: u64) -> Option<(u64, u64)> {
        let (no, dropped) = match (raw, self.last_raw) {
            (Some(raw), Some(last)) => {
                let step = raw.wrapping_sub(last);
                if step == 0 {
                    return None;
                }
                if step < 1 << 31 {
                    (self.last_no + u64::from(step), u64::from(step - 1))
                } else {
                    // Went backwards: the device restarted its count.
                    (self.last_no + 1, 0)
                }
            }
            (Some(raw), None) if self.started => (u64::from(raw).max(self.last_no + 1), 0),
            (Some(raw), None) => (u64::from(raw), 0),
            (None, _) => (host_frame, 0),
        };
        self.last_raw = raw;
        self.started = true;
        self.last_no = no;
        Some((no, dropped))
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

    #[test]
    fn clock_counts_gaps_repeats_and_restarts() {
        let mut c = FrameClock::default();
        assert_eq!(c.tick(Some(10), 0), Some((10, 0)));
        assert_eq!(c.tick(Some(13), 0), Some((13, 2)));
        assert_eq!(c.tick(Some(13), 0), None);
        assert_eq!(c.tick(Some(5), 0), Some((14, 0)));
        c.restart();
        assert_eq!(c.tick(Some(1), 0), Some((15, 0)));
        let mut w = FrameClock::default();
        w.tick(Some(u32::MAX), 0);
        assert_eq!(w.tick(Some(1), 0), Some((u64::from(u32::MAX) + 2, 1)));
    }
}
