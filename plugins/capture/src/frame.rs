//! The stream clock of capture sources; [`MarkerFrame`] itself lives in `bip_model` (below
//! capture and posture) and is re-exported here.

pub use bip_model::marker_frame::{FrameFlags, MarkerFrame};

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
