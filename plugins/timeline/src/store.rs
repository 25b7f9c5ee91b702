//! Every frame of a session, kept compactly for scrubbing and plots: raw markers and, once
//! solved, the posture and a summary of the solve.
//!
//! Storage is a list of fixed-size chunks (allocated once each, never moved or regrown), in
//! `f32`: for 13 markers and 25 coordinates a frame costs 304 bytes, so an hour at 600 Hz fits
//! in 650 MB. Postures may arrive later than raw frames (background solving of a recording), in
//! frame order.

use nalgebra::Point3;
use std::ops::Range;

/// Frames per chunk: 8192 frames is ~14 s at 600 Hz and ~2.5 MB with 13 markers.
pub const CHUNK_FRAMES: usize = 8192;

/// What the timeline keeps of one solve (the rest of the solver's report is not needed to
/// scrub or plot).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveSummary {
    pub residual_rms_m: f32,
    pub residual_max_m: f32,
    pub solve_time_us: f32,
    /// Bit i set: coordinate i is not observed by the markers of this frame.
    pub unobserved: u32,
    /// The solver's flags of the frame (`bip_posture::PostureFlags` bits).
    pub flags: u32,
    pub iterations: u16,
    pub rank: u8,
    pub markers_used: u8,
    pub converged: bool,
}

/// Errors of [`FrameStore`] input.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StoreError {
    #[error("frame has {got} markers, the store was made for {expected}")]
    MarkerCount { expected: usize, got: usize },
    #[error("posture has {got} coordinates, the store was made for {expected}")]
    PostureLength { expected: usize, got: usize },
    #[error("posture {index} has no raw frame yet ({frames} frames stored)")]
    PostureAhead { index: usize, frames: usize },
}

struct RawChunk {
    time: Vec<f64>,
    frame_no: Vec<u64>,
    flags: Vec<u32>,
    /// 3 per marker per frame, NaN when missing.
    markers: Vec<f32>,
}

struct PostureChunk {
    q: Vec<f32>,
    summary: Vec<SolveSummary>,
}

/// One stored raw frame.
#[derive(Clone, Copy, Debug)]
pub struct RawView<'a> {
    pub time: f64,
    pub frame_no: u64,
    pub flags: u32,
    markers: &'a [f32],
}

impl RawView<'_> {
    pub fn n_markers(&self) -> usize {
        self.markers.len() / 3
    }
    /// Position of marker `m`, `None` when it was missing.
    pub fn marker(&self, m: usize) -> Option<Point3<f64>> {
        let p = self.markers.get(3 * m..3 * m + 3)?;
        if p[0].is_nan() {
            return None;
        }
        Some(Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
    }
}

/// One stored posture.
#[derive(Clone, Copy, Debug)]
pub struct PostureView<'a> {
    pub q: &'a [f32],
    pub summary: SolveSummary,
}

impl PostureView<'_> {
    /// The coordinates in `f64`, into `out` (as long as the store's posture length).
    pub fn q_into(&self, out: &mut [f64]) {
        for (o, &v) in out.iter_mut().zip(self.q) {
            *o = v as f64;
        }
    }
}

/// A quantity plotted over time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Coordinate i of the posture.
    Q(usize),
    ResidualRms,
    Rank,
    SolveTime,
    Iterations,
}

/// The frames of one session.
pub struct FrameStore {
    n_markers: usize,
    n_q: usize,
    len: usize,
    solved: usize,
    raw: Vec<RawChunk>,
    postures: Vec<PostureChunk>,
}

impl FrameStore {
    pub fn new(n_markers: usize, n_q: usize) -> Self {
        FrameStore {
            n_markers,
            n_q,
            len: 0,
            solved: 0,
            raw: Vec::new(),
            postures: Vec::new(),
        }
    }

    pub fn n_markers(&self) -> usize {
        self.n_markers
    }
    pub fn n_q(&self) -> usize {
        self.n_q
    }
    /// Raw frames stored.
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Frames whose posture is stored (always the first `solved()` frames).
    pub fn solved(&self) -> usize {
        self.solved
    }

    /// Appends a raw frame.
    pub fn push_frame(
        &mut self,
        time: f64,
        frame_no: u64,
        flags: u32,
        markers: &[Option<Point3<f64>>],
    ) -> Result<usize, StoreError> {
        if markers.len() != self.n_markers {
            return Err(StoreError::MarkerCount {
                expected: self.n_markers,
                got: markers.len(),
            });
        }
        if self.len.is_multiple_of(CHUNK_FRAMES) {
            self.raw.push(RawChunk {
                time: Vec::with_capacity(CHUNK_FRAMES),
                frame_no: Vec::with_capacity(CHUNK_FRAMES),
                flags: Vec::with_capacity(CHUNK_FRAMES),
                markers: Vec::with_capacity(CHUNK_FRAMES * 3 * self.n_markers),
            });
        }
        let chunk = self.raw.last_mut().expect("a chunk was just ensured");
        chunk.time.push(time);
        chunk.frame_no.push(frame_no);
        chunk.flags.push(flags);
        for m in markers {
            match m {
                Some(p) => chunk
                    .markers
                    .extend_from_slice(&[p.x as f32, p.y as f32, p.z as f32]),
                None => chunk.markers.extend_from_slice(&[f32::NAN; 3]),
            }
        }
        self.len += 1;
        Ok(self.len - 1)
    }

    /// Appends the posture of the next unsolved frame.
    pub fn push_posture(&mut self, q: &[f64], summary: SolveSummary) -> Result<usize, StoreError> {
        if q.len() != self.n_q {
            return Err(StoreError::PostureLength {
                expected: self.n_q,
                got: q.len(),
            });
        }
        if self.solved >= self.len {
            return Err(StoreError::PostureAhead {
                index: self.solved,
                frames: self.len,
            });
        }
        if self.postures.len() <= self.solved / CHUNK_FRAMES {
            self.postures.push(PostureChunk {
                q: Vec::with_capacity(CHUNK_FRAMES * self.n_q),
                summary: Vec::with_capacity(CHUNK_FRAMES),
            });
        }
        let chunk = &mut self.postures[self.solved / CHUNK_FRAMES];
        chunk.q.extend(q.iter().map(|&v| v as f32));
        chunk.summary.push(summary);
        self.solved += 1;
        Ok(self.solved - 1)
    }

    /// Forgets every posture (to solve again with other settings); chunks are kept for reuse.
    pub fn clear_postures(&mut self) {
        for c in &mut self.postures {
            c.q.clear();
            c.summary.clear();
        }
        self.solved = 0;
    }

    pub fn raw(&self, i: usize) -> Option<RawView<'_>> {
        if i >= self.len {
            return None;
        }
        let (c, k) = (i / CHUNK_FRAMES, i % CHUNK_FRAMES);
        let chunk = &self.raw[c];
        let w = 3 * self.n_markers;
        Some(RawView {
            time: chunk.time[k],
            frame_no: chunk.frame_no[k],
            flags: chunk.flags[k],
            markers: &chunk.markers[k * w..(k + 1) * w],
        })
    }

    pub fn posture(&self, i: usize) -> Option<PostureView<'_>> {
        if i >= self.solved {
            return None;
        }
        let (c, k) = (i / CHUNK_FRAMES, i % CHUNK_FRAMES);
        let chunk = &self.postures[c];
        Some(PostureView {
            q: &chunk.q[k * self.n_q..(k + 1) * self.n_q],
            summary: chunk.summary[k],
        })
    }

    /// Time of frame `i`.
    pub fn time(&self, i: usize) -> Option<f64> {
        (i < self.len).then(|| self.raw[i / CHUNK_FRAMES].time[i % CHUNK_FRAMES])
    }

    /// Index of the frame nearest to `t` (times are non-decreasing), `None` when empty.
    pub fn index_at_time(&self, t: f64) -> Option<usize> {
        if self.len == 0 {
            return None;
        }
        let (mut lo, mut hi) = (0usize, self.len - 1);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.time(mid).unwrap_or(f64::INFINITY) < t {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        if lo > 0 {
            let (a, b) = (
                self.time(lo - 1).unwrap_or(0.0),
                self.time(lo).unwrap_or(0.0),
            );
            if (t - a).abs() <= (b - t).abs() {
                return Some(lo - 1);
            }
        }
        Some(lo)
    }

    /// Value of a channel at solved frame `i`.
    pub fn value(&self, channel: Channel, i: usize) -> Option<f64> {
        let p = self.posture(i)?;
        Some(match channel {
            Channel::Q(j) => *p.q.get(j)? as f64,
            Channel::ResidualRms => p.summary.residual_rms_m as f64,
            Channel::Rank => p.summary.rank as f64,
            Channel::SolveTime => p.summary.solve_time_us as f64,
            Channel::Iterations => p.summary.iterations as f64,
        })
    }

    /// Points `[time, value]` of a channel over the solved frames in `range`, decimated to at
    /// most `max_points` by keeping the minimum and maximum of each bucket (peaks stay visible).
    /// `out` is cleared first and reused.
    pub fn series(
        &self,
        channel: Channel,
        range: Range<usize>,
        max_points: usize,
        out: &mut Vec<[f64; 2]>,
    ) {
        out.clear();
        let end = range.end.min(self.solved);
        let start = range.start.min(end);
        let n = end - start;
        if n == 0 || max_points < 2 {
            return;
        }
        let buckets = (max_points / 2).max(1);
        let per = n.div_ceil(buckets);
        let mut i = start;
        while i < end {
            let stop = (i + per).min(end);
            let (mut lo, mut hi) = ((i, f64::INFINITY), (i, f64::NEG_INFINITY));
            for k in i..stop {
                let v = self.value(channel, k).unwrap_or(f64::NAN);
                if v < lo.1 {
                    lo = (k, v);
                }
                if v > hi.1 {
                    hi = (k, v);
                }
            }
            let (a, b) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
            for (k, v) in [a, b] {
                if v.is_finite() && out.last().map(|l: &[f64; 2]| l[0]) != self.time(k) {
                    out.push([self.time(k).unwrap_or(0.0), v]);
                }
            }
            i = stop;
        }
    }

    /// Bytes of heap memory held (capacities, not lengths: what the process really pays).
    pub fn heap_bytes(&self) -> usize {
        let raw: usize = self
            .raw
            .iter()
            .map(|c| {
                c.time.capacity() * 8
                    + c.frame_no.capacity() * 8
                    + c.flags.capacity() * 4
                    + c.markers.capacity() * 4
            })
            .sum();
        let post: usize = self
            .postures
            .iter()
            .map(|c| c.q.capacity() * 4 + c.summary.capacity() * size_of::<SolveSummary>())
            .sum();
        raw + post
            + self.raw.capacity() * size_of::<RawChunk>()
            + self.postures.capacity() * size_of::<PostureChunk>()
    }

    /// Bytes per frame when chunks are full (the figure an hour of capture converges to).
    pub fn bytes_per_frame(&self) -> usize {
        8 + 8 + 4 + 12 * self.n_markers + 4 * self.n_q + size_of::<SolveSummary>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store_with(n: usize) -> FrameStore {
        let mut s = FrameStore::new(2, 3);
        for i in 0..n {
            let m = [
                Some(Point3::new(i as f64, 1.0, 2.0)),
                if i % 2 == 0 {
                    None
                } else {
                    Some(Point3::origin())
                },
            ];
            s.push_frame(i as f64 / 100.0, i as u64 + 7, 0, &m).unwrap();
        }
        s
    }

    #[test]
    fn frames_round_trip_across_chunks() {
        let s = store_with(CHUNK_FRAMES + 10);
        assert_eq!(s.len(), CHUNK_FRAMES + 10);
        let f = s.raw(CHUNK_FRAMES + 3).unwrap();
        assert_eq!(f.frame_no, CHUNK_FRAMES as u64 + 10);
        assert_eq!(
            f.marker(0),
            Some(Point3::new((CHUNK_FRAMES + 3) as f64, 1.0, 2.0))
        );
        assert_eq!(f.marker(1), Some(Point3::origin()));
        assert_eq!(s.raw(4).unwrap().marker(1), None);
        assert!(s.raw(CHUNK_FRAMES + 10).is_none());
    }

    #[test]
    fn wrong_sizes_are_errors() {
        let mut s = FrameStore::new(2, 3);
        assert_eq!(
            s.push_frame(0.0, 0, 0, &[None]),
            Err(StoreError::MarkerCount {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            s.push_posture(&[0.0; 3], SolveSummary::default()),
            Err(StoreError::PostureAhead {
                index: 0,
                frames: 0
            })
        );
        s.push_frame(0.0, 0, 0, &[None, None]).unwrap();
        assert_eq!(
            s.push_posture(&[0.0; 2], SolveSummary::default()),
            Err(StoreError::PostureLength {
                expected: 3,
                got: 2
            })
        );
    }

    #[test]
    fn postures_follow_frames_and_clear_for_resolve() {
        let mut s = store_with(CHUNK_FRAMES + 2);
        for i in 0..CHUNK_FRAMES + 1 {
            let sum = SolveSummary {
                rank: 21,
                ..Default::default()
            };
            s.push_posture(&[i as f64, 0.5, -0.5], sum).unwrap();
        }
        assert_eq!(s.solved(), CHUNK_FRAMES + 1);
        assert_eq!(
            s.posture(CHUNK_FRAMES).unwrap().q,
            &[CHUNK_FRAMES as f32, 0.5, -0.5]
        );
        assert!(s.posture(CHUNK_FRAMES + 1).is_none());
        let before = s.heap_bytes();
        s.clear_postures();
        assert_eq!(s.solved(), 0);
        s.push_posture(&[9.0, 0.0, 0.0], SolveSummary::default())
            .unwrap();
        assert_eq!(s.posture(0).unwrap().q[0], 9.0);
        assert_eq!(s.heap_bytes(), before, "re-solving reuses the chunks");
    }

    #[test]
    fn index_at_time_finds_nearest() {
        let s = store_with(500);
        assert_eq!(s.index_at_time(-1.0), Some(0));
        assert_eq!(s.index_at_time(1.234), Some(123));
        assert_eq!(s.index_at_time(1.236), Some(124));
        assert_eq!(s.index_at_time(99.0), Some(499));
        assert_eq!(FrameStore::new(1, 1).index_at_time(0.0), None);
    }

    #[test]
    fn series_is_decimated_and_keeps_peaks() {
        let mut s = store_with(10_000);
        for i in 0..10_000 {
            let v = if i == 4321 {
                100.0
            } else {
                (i as f64 * 0.01).sin()
            };
            s.push_posture(&[v, 0.0, 0.0], SolveSummary::default())
                .unwrap();
        }
        let mut out = Vec::new();
        s.series(Channel::Q(0), 0..10_000, 200, &mut out);
        assert!(out.len() <= 200 && out.len() > 100, "{} points", out.len());
        assert!(
            out.iter().any(|p| p[1] == 100.0),
            "the peak survives decimation"
        );
        assert!(out.windows(2).all(|w| w[0][0] < w[1][0]), "times increase");
        s.series(Channel::Q(0), 20..25, 200, &mut out);
        assert_eq!(out.len(), 5);
    }

    #[test]
    fn memory_per_frame_stays_under_400_bytes_for_19_markers() {
        let mut s = FrameStore::new(19, 25);
        let m = [Some(Point3::origin()); 19];
        let n = 4 * CHUNK_FRAMES;
        for i in 0..n {
            s.push_frame(i as f64, i as u64, 0, &m).unwrap();
            s.push_posture(&[0.0; 25], SolveSummary::default()).unwrap();
        }
        let per = s.heap_bytes() / n;
        assert!(per <= 400, "{per} bytes per frame");
        assert!(per >= s.bytes_per_frame());
    }
}
