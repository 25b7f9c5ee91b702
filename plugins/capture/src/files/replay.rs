//! A recording replayed as a live source: [`Replay`] yields its [`MarkerFrame`]s in order,
//! either at the recording's own rate (each frame when its time has come, measured from the
//! first `next`) or as fast as the consumer takes them.
//!
//! ```
//! use bip_capture::files::{Format, Recording, Replay, Pace};
//! use bip_capture::MarkerFrame;
//! let labels: std::sync::Arc<[String]> = vec!["T01".to_string()].into();
//! let frames = (0..3).map(|i| MarkerFrame::empty(labels.clone(), i as f64 / 100.0, i)).collect();
//! let rec = Recording::new(labels, 100.0, frames, Format::Csv);
//! let numbers: Vec<u64> = Replay::new(rec, Pace::AsFastAsPossible).map(|f| f.frame_no).collect();
//! assert_eq!(numbers, [0, 1, 2]);
//! ```

use super::Recording;
use crate::MarkerFrame;
use std::time::{Duration, Instant};

/// How fast a [`Replay`] hands out frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pace {
    /// Frame `i` is handed out `i / rate` seconds after the first (the recording's own rate).
    OwnRate,
    /// Every frame at once.
    AsFastAsPossible,
}

/// Iterator over the frames of a recording, paced by [`Pace`].
pub struct Replay {
    frames: std::vec::IntoIter<MarkerFrame>,
    rate_hz: f64,
    pace: Pace,
    start: Option<Instant>,
    handed: u64,
}

impl Replay {
    pub fn new(rec: Recording, pace: Pace) -> Self {
        Replay {
            rate_hz: rec.rate_hz,
            frames: rec.frames.into_iter(),
            pace,
            start: None,
            handed: 0,
        }
    }

    /// Frames not handed out yet.
    pub fn remaining(&self) -> usize {
        self.frames.len()
    }
}

impl Iterator for Replay {
    type Item = MarkerFrame;

    fn next(&mut self) -> Option<MarkerFrame> {
        let frame = self.frames.next()?;
        if self.pace == Pace::OwnRate && self.rate_hz.is_finite() && self.rate_hz > 0.0 {
            let start = *self.start.get_or_insert_with(Instant::now);
            let due = start + Duration::from_secs_f64(self.handed as f64 / self.rate_hz);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        self.handed += 1;
        Some(frame)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        self.frames.size_hint()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::files::Format;
    use std::sync::Arc;

    fn recording(n: u64, rate_hz: f64) -> Recording {
        let labels: Arc<[String]> = vec!["A".to_string(), "B".to_string()].into();
        let frames = (0..n)
            .map(|i| MarkerFrame::empty(labels.clone(), i as f64 / rate_hz, 10 + i))
            .collect();
        Recording::new(labels, rate_hz, frames, Format::Trc)
    }

    #[test]
    fn hands_out_every_frame_in_order_at_either_pace() {
        for pace in [Pace::AsFastAsPossible, Pace::OwnRate] {
            let mut r = Replay::new(recording(5, 1000.0), pace);
            assert_eq!(r.remaining(), 5);
            let numbers: Vec<u64> = r.by_ref().map(|f| f.frame_no).collect();
            assert_eq!(numbers, [10, 11, 12, 13, 14]);
            assert_eq!(r.remaining(), 0);
            assert!(r.next().is_none());
        }
    }
}
