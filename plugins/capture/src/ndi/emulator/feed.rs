//! What the emulator streams: any source of [`MarkerFrame`]s with fixed labels and a rate.

use crate::MarkerFrame;
use std::sync::Arc;

/// A source of frames for the emulator (a recording, the synthetic subject, a test script).
pub trait FrameFeed: Send {
    /// Labels of every frame, in the order the device reports its markers.
    fn labels(&self) -> Arc<[String]>;
    /// Frames per second the device produces.
    fn rate_hz(&self) -> f64;
    /// The next frame, or `None` when the feed has ended.
    fn next_frame(&mut self) -> Option<MarkerFrame>;
}

/// Frames held in memory (e.g. a recording read from a file), optionally looped.
pub struct VecFeed {
    labels: Arc<[String]>,
    rate_hz: f64,
    frames: Vec<MarkerFrame>,
    next: usize,
    looped: bool,
}

impl VecFeed {
    pub fn new(
        labels: Arc<[String]>,
        rate_hz: f64,
        frames: Vec<MarkerFrame>,
        looped: bool,
    ) -> Self {
        VecFeed {
            labels,
            rate_hz,
            frames,
            next: 0,
            looped,
        }
    }
}

impl FrameFeed for VecFeed {
    fn labels(&self) -> Arc<[String]> {
        self.labels.clone()
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
    fn next_frame(&mut self) -> Option<MarkerFrame> {
        if self.next >= self.frames.len() {
            if !self.looped || self.frames.is_empty() {
                return None;
            }
            self.next = 0;
        }
        self.next += 1;
        self.frames.get(self.next - 1).cloned()
    }
}

/// Any iterator of frames (the synthetic subject implements `Iterator<Item = MarkerFrame>`).
pub struct IterFeed<I> {
    labels: Arc<[String]>,
    rate_hz: f64,
    frames: I,
}

impl<I: Iterator<Item = MarkerFrame> + Send> IterFeed<I> {
    pub fn new(labels: Arc<[String]>, rate_hz: f64, frames: I) -> Self {
        IterFeed {
            labels,
            rate_hz,
            frames,
        }
    }
}

impl<I: Iterator<Item = MarkerFrame> + Send> FrameFeed for IterFeed<I> {
    fn labels(&self) -> Arc<[String]> {
        self.labels.clone()
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
    fn next_frame(&mut self) -> Option<MarkerFrame> {
        self.frames.next()
    }
}
