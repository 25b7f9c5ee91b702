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

/// A deterministic test pattern: `n` markers on horizontal circles of different radii and
/// speeds (labels `T01`...), marker 4 (index 3) hidden every 50th frame. Frame `k` can be
/// recomputed with [`PatternFeed::frame`] to check what a host received.
pub struct PatternFeed {
    labels: Arc<[String]>,
    rate_hz: f64,
    next: u64,
}

impl PatternFeed {
    pub fn new(n: usize, rate_hz: f64) -> Self {
        let labels: Arc<[String]> = (1..=n)
            .map(|i| format!("T{i:02}"))
            .collect::<Vec<_>>()
            .into();
        PatternFeed {
            labels,
            rate_hz,
            next: 0,
        }
    }

    /// Frame `k` of the pattern.
    pub fn frame(&self, k: u64) -> MarkerFrame {
        let t = k as f64 / self.rate_hz;
        let mut f = MarkerFrame::empty(self.labels.clone(), t, k);
        for (i, m) in f.markers.iter_mut().enumerate() {
            let (r, w) = (0.1 + 0.02 * i as f64, 1.0 + 0.1 * i as f64);
            let p = nalgebra::Point3::new(
                r * (w * t).cos() + 0.3 * i as f64,
                1.0 + 0.05 * i as f64,
                r * (w * t).sin(),
            );
            *m = Some(p);
        }
        if k.is_multiple_of(50) && f.markers.len() > 3 {
            f.markers[3] = None;
        }
        f
    }
}

impl FrameFeed for PatternFeed {
    fn labels(&self) -> Arc<[String]> {
        self.labels.clone()
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
    fn next_frame(&mut self) -> Option<MarkerFrame> {
        self.next += 1;
        Some(self.frame(self.next - 1))
    }
}

/// A feed padded to `total` markers, as many as a full lab marker set carries (e.g. 40): the
/// extra markers (labels `X01`...) ride on the feed's markers in turn, 3 cm apart along the
/// lab's lateral axis (Z) for each round, and are hidden with them. Their motion is the
/// subject's, so labelling, transport and the solver's input see a realistic stream; a marker
/// set that does not name them ignores them.
pub struct PaddedFeed {
    inner: Box<dyn FrameFeed>,
    labels: Arc<[String]>,
}

impl PaddedFeed {
    /// `inner` padded to `total` markers; `None` when `total` is below its own count (or the
    /// feed has no marker to ride on).
    pub fn new(inner: Box<dyn FrameFeed>, total: usize) -> Option<Self> {
        let own = inner.labels();
        if total < own.len() || own.is_empty() {
            return None;
        }
        let labels: Arc<[String]> = own
            .iter()
            .cloned()
            .chain((1..=total - own.len()).map(|j| format!("X{j:02}")))
            .collect::<Vec<_>>()
            .into();
        Some(PaddedFeed { inner, labels })
    }
}

impl FrameFeed for PaddedFeed {
    fn labels(&self) -> Arc<[String]> {
        self.labels.clone()
    }
    fn rate_hz(&self) -> f64 {
        self.inner.rate_hz()
    }
    fn next_frame(&mut self) -> Option<MarkerFrame> {
        let mut f = self.inner.next_frame()?;
        let own = f.markers.len();
        if own == 0 {
            return Some(f);
        }
        f.markers.reserve_exact(self.labels.len() - own);
        for j in 0..self.labels.len() - own {
            let round = (j / own + 1) as f64;
            let base = f.markers[j % own];
            f.markers
                .push(base.map(|p| p + nalgebra::Vector3::new(0.0, 0.0, 0.03 * round)));
        }
        f.labels = self.labels.clone();
        Some(f)
    }
}
