//! The reference motion the simulation tracks: postures (time, q) with velocities and
//! accelerations, sampled at any time by linear interpolation (clamped at both ends).
//!
//! Derivatives come from the caller (a filtered series) or, by default, from central differences
//! on the (possibly non-uniform) time grid; the body dimensions q22..q25 of the first posture are
//! the robot's, for the whole series.
//!
//! A series may be cut into segments ([`Reference::start_segment_at`]: a recording's subject
//! gone for a while, back elsewhere): central differences then stay within a segment (one-sided
//! at its ends) and nothing is interpolated across a cut (the last posture before it is held).
//!
//! Central differences are not stored: they are computed from the neighbouring postures when a
//! sample needs them (208 bytes a posture instead of 544 with its rates, so an hour of a recording
//! at 200 Hz keeps 150 MB of postures instead of 392 MB), with the same arithmetic as when they
//! were stored, so the samples are the same bits.

use bip_model::{DIMS_START, NQ, Q};

use crate::rnea::NV;

/// Times this close [s] are the same time (a step's end against a posture's time).
pub const TIME_EPS: f64 = 1e-9;

/// A reference posture series is unusable.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReferenceError {
    #[error("no postures")]
    Empty,
    #[error("row {row}: q{index} is not a finite number")]
    NotFinite { row: usize, index: usize },
    #[error("row {row}: time {time} s does not increase (previous {previous} s)")]
    TimeNotIncreasing {
        row: usize,
        time: f64,
        previous: f64,
    },
    #[error("{what}: {got} values for {expected} postures")]
    Length {
        what: &'static str,
        got: usize,
        expected: usize,
    },
}

/// One sample of the reference: posture, velocity and acceleration of q1..q21.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefSample {
    pub q: Q,
    pub qd: [f64; NV],
    pub qdd: [f64; NV],
}

/// Velocities and accelerations of q1..q21 at one posture.
type Rates = ([f64; NV], [f64; NV]);

/// Where a [`Reference`]'s rates come from.
#[derive(Clone, Debug)]
enum Derivatives {
    /// Central differences on the postures, computed when sampled; `head` holds the first
    /// posture's rates when earlier postures were forgotten (they were differenced with them).
    Central { head: Option<Rates> },
    /// Given (or pushed) per posture.
    Stored {
        qd: Vec<[f64; NV]>,
        qdd: Vec<[f64; NV]>,
    },
}

/// Postures with their derivatives, strictly increasing in time.
#[derive(Clone, Debug)]
pub struct Reference {
    time: Vec<f64>,
    q: Vec<Q>,
    rates: Derivatives,
    /// Indices of the postures that start a segment (increasing, never 0).
    cuts: Vec<usize>,
}

impl Reference {
    /// A series differenced simply (central differences; one-sided at the ends).
    /// Rows in errors are 0-based posture indices.
    pub fn new(time: Vec<f64>, q: Vec<Q>) -> Result<Self, ReferenceError> {
        check(&time, &q)?;
        Ok(Self {
            time,
            q,
            rates: Derivatives::Central { head: None },
            cuts: Vec::new(),
        })
    }

    /// A series whose velocities and accelerations were computed elsewhere (e.g. filtered).
    pub fn with_derivatives(
        time: Vec<f64>,
        q: Vec<Q>,
        qd: Vec<[f64; NV]>,
        qdd: Vec<[f64; NV]>,
    ) -> Result<Self, ReferenceError> {
        check(&time, &q)?;
        for (what, got) in [("velocities", qd.len()), ("accelerations", qdd.len())] {
            if got != q.len() {
                return Err(ReferenceError::Length {
                    what,
                    got,
                    expected: q.len(),
                });
            }
        }
        for (row, (v, a)) in qd.iter().zip(&qdd).enumerate() {
            if let Some(i) = v.iter().chain(a).position(|x| !x.is_finite()) {
                return Err(ReferenceError::NotFinite {
                    row,
                    index: i % NV + 1,
                });
            }
        }
        Ok(Self {
            time,
            q,
            rates: Derivatives::Stored { qd, qdd },
            cuts: Vec::new(),
        })
    }

    /// Appends a posture (live feeding): checked like [`Reference::new`]; the derivatives of the
    /// last three postures are updated. The dimensions stay those of the first posture.
    pub fn push(&mut self, time: f64, q: Q) -> Result<(), ReferenceError> {
        let row = self.time.len();
        check_row(row, time, &q, self.time.last().copied())?;
        let mut q = q;
        q[DIMS_START..].copy_from_slice(&self.q[0][DIMS_START..]);
        self.time.push(time);
        self.q.push(q);
        match &mut self.rates {
            // The first posture's rates are differenced again once it has a new neighbour.
            Derivatives::Central { head } if row <= 2 => *head = None,
            Derivatives::Central { .. } => {}
            Derivatives::Stored { qd, qdd } => {
                qd.push([0.0; NV]);
                qdd.push([0.0; NV]);
                for i in row.saturating_sub(2)..=row {
                    (qd[i], qdd[i]) = central(&self.time, &self.q, i);
                }
            }
        }
        Ok(())
    }

    /// Appends a posture with its velocities and accelerations (a causally filtered live
    /// stream): checked like [`Reference::with_derivatives`]; nothing before it changes. The
    /// dimensions stay those of the first posture.
    pub fn push_with_derivatives(
        &mut self,
        time: f64,
        q: Q,
        qd: [f64; NV],
        qdd: [f64; NV],
    ) -> Result<(), ReferenceError> {
        let row = self.time.len();
        check_row(row, time, &q, self.time.last().copied())?;
        if let Some(i) = qd.iter().chain(&qdd).position(|x| !x.is_finite()) {
            return Err(ReferenceError::NotFinite {
                row,
                index: i % NV + 1,
            });
        }
        let mut q = q;
        q[DIMS_START..].copy_from_slice(&self.q[0][DIMS_START..]);
        if let Derivatives::Central { .. } = self.rates {
            let n = self.time.len();
            let (v, a) = (0..n).map(|i| self.rates_at(i)).unzip();
            self.rates = Derivatives::Stored { qd: v, qdd: a };
        }
        if let Derivatives::Stored { qd: v, qdd: a } = &mut self.rates {
            v.push(qd);
            a.push(qdd);
        }
        self.time.push(time);
        self.q.push(q);
        Ok(())
    }

    /// Starts a new segment at the posture at time `t` (not the first): its rates and the next
    /// ones are differenced from it on, and nothing is interpolated from the posture before.
    /// False when no posture (but the first) is at `t`.
    pub fn start_segment_at(&mut self, t: f64) -> bool {
        let k = self.time.partition_point(|&x| x < t);
        if k == 0 || self.time.get(k) != Some(&t) {
            return false;
        }
        if self.cuts.last().is_none_or(|&c| k > c) {
            self.cuts.push(k);
        }
        true
    }

    /// The time of the first cut after `t0` and at or before `t1` (a step over it must start the
    /// next segment there instead).
    pub fn cut_within(&self, t0: f64, t1: f64) -> Option<f64> {
        let k = self.cuts.partition_point(|&c| self.time[c] <= t0);
        self.cuts
            .get(k)
            .map(|&c| self.time[c])
            .filter(|&t| t <= t1 + 1e-9)
    }

    /// How many segments start at or before `t` (the cuts a run up to `t` went through).
    pub fn cuts_until(&self, t: f64) -> usize {
        self.cuts.partition_point(|&c| self.time[c] <= t + 1e-9)
    }

    /// The first and last posture indices of the segment of posture `i`.
    fn segment(&self, i: usize) -> (usize, usize) {
        let c = self.cuts.partition_point(|&c| c <= i);
        let lo = if c == 0 { 0 } else { self.cuts[c - 1] };
        let hi = self.cuts.get(c).map_or(self.time.len(), |&c| c) - 1;
        (lo, hi)
    }

    /// Drops the postures before the last one at or before `t` (a live stream keeps only its
    /// recent past): the reference then starts there. Nothing is dropped when that is the first.
    pub fn forget_before(&mut self, t: f64) {
        let k = self.time.partition_point(|&x| x <= t).saturating_sub(1);
        if k > 0 {
            match &mut self.rates {
                Derivatives::Central { .. } => {
                    let first = self.rates_at(k);
                    self.rates = Derivatives::Central { head: Some(first) };
                }
                Derivatives::Stored { qd, qdd } => {
                    qd.drain(..k);
                    qdd.drain(..k);
                }
            }
            self.time.drain(..k);
            self.q.drain(..k);
            self.cuts.retain(|&c| c > k);
            for c in &mut self.cuts {
                *c -= k;
            }
        }
    }

    /// Heap memory of the series [bytes].
    pub fn heap_bytes(&self) -> usize {
        let rates = match &self.rates {
            Derivatives::Central { .. } => 0,
            Derivatives::Stored { qd, qdd } => qd.capacity() + qdd.capacity(),
        };
        self.time.capacity() * size_of::<f64>()
            + self.q.capacity() * size_of::<Q>()
            + rates * size_of::<[f64; NV]>()
    }

    /// Number of postures.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Never true (a reference has at least one posture); for clippy's `len` convention.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Time of each posture [s].
    pub fn times(&self) -> &[f64] {
        &self.time
    }

    /// The postures.
    pub fn postures(&self) -> &[Q] {
        &self.q
    }

    /// First and last times [s].
    pub fn span(&self) -> (f64, f64) {
        (self.time[0], self.time[self.time.len() - 1])
    }

    /// The body dimensions q22..q25 of the series.
    pub fn dims(&self) -> [f64; 4] {
        let mut d = [0.0; 4];
        d.copy_from_slice(&self.q[0][DIMS_START..]);
        d
    }

    /// The reference at time `t` (linear interpolation, held before the first and after the
    /// last posture with zero velocity and acceleration outside). No allocation.
    pub fn sample(&self, t: f64) -> RefSample {
        let n = self.time.len();
        let (t0, t1) = self.span();
        let at = |i: usize, moving: bool| {
            let (qd, qdd) = if moving {
                self.rates_at(i)
            } else {
                ([0.0; NV], [0.0; NV])
            };
            RefSample {
                q: self.q[i],
                qd,
                qdd,
            }
        };
        // A step's end time is a sum of steps: it may miss a posture's time by an ulp. Within
        // `TIME_EPS` of the first or last posture the rates are those of the posture (a live run
        // at its head then takes the rates a straight run interpolates there), beyond it zero.
        if n == 1 || t <= t0 {
            return at(0, n > 1 && t0 - t <= TIME_EPS);
        }
        if t >= t1 {
            return at(n - 1, t - t1 <= TIME_EPS);
        }
        let k = self.time.partition_point(|&x| x <= t) - 1;
        if self.cuts.binary_search(&(k + 1)).is_ok() {
            // The last posture before a cut, held until the next segment starts.
            return at(k, true);
        }
        let w = (t - self.time[k]) / (self.time[k + 1] - self.time[k]);
        let mut s = at(k, true);
        let next = at(k + 1, true);
        for i in 0..NQ {
            s.q[i] += w * (next.q[i] - s.q[i]);
        }
        for i in 0..NV {
            s.qd[i] += w * (next.qd[i] - s.qd[i]);
            s.qdd[i] += w * (next.qdd[i] - s.qdd[i]);
        }
        s
    }

    /// Velocities and accelerations at posture `i`.
    fn rates_at(&self, i: usize) -> Rates {
        match &self.rates {
            Derivatives::Central { head: Some(h) } if i == 0 => *h,
            Derivatives::Central { .. } if self.cuts.is_empty() => central(&self.time, &self.q, i),
            Derivatives::Central { .. } => {
                let (lo, hi) = self.segment(i);
                central(&self.time[lo..=hi], &self.q[lo..=hi], i - lo)
            }
            Derivatives::Stored { qd, qdd } => (qd[i], qdd[i]),
        }
    }
}

/// Central differences at posture `i` (one-sided at the ends, zero for a single posture).
fn central(time: &[f64], q: &[Q], i: usize) -> Rates {
    let n = time.len();
    let (mut qd, mut qdd) = ([0.0; NV], [0.0; NV]);
    if n < 2 {
        return (qd, qdd);
    }
    let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
    let slope = |k: usize, l: usize, j: usize| (q[l][j] - q[k][j]) / (time[l] - time[k]);
    for j in 0..NV {
        qd[j] = slope(a, b, j);
        qdd[j] = if a < i && i < b {
            2.0 * (slope(i, b, j) - slope(a, i, j)) / (time[b] - time[a])
        } else {
            0.0
        };
    }
    (qd, qdd)
}

fn check(time: &[f64], q: &[Q]) -> Result<(), ReferenceError> {
    if time.is_empty() {
        return Err(ReferenceError::Empty);
    }
    if time.len() != q.len() {
        return Err(ReferenceError::Length {
            what: "times",
            got: time.len(),
            expected: q.len(),
        });
    }
    for (row, (t, qi)) in time.iter().zip(q).enumerate() {
        check_row(row, *t, qi, row.checked_sub(1).map(|p| time[p]))?;
    }
    Ok(())
}

fn check_row(row: usize, time: f64, q: &Q, previous: Option<f64>) -> Result<(), ReferenceError> {
    if !time.is_finite() {
        return Err(ReferenceError::NotFinite { row, index: 0 });
    }
    if let Some(i) = q.iter().position(|x| !x.is_finite()) {
        return Err(ReferenceError::NotFinite { row, index: i + 1 });
    }
    match previous {
        Some(p) if time <= p => Err(ReferenceError::TimeNotIncreasing {
            row,
            time,
            previous: p,
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;

    fn parabola(n: usize) -> Reference {
        let time: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        let q = time
            .iter()
            .map(|&t| {
                let mut q = standing();
                q[2] = 0.5 * 3.0 * t * t; // knee: acceleration 3 rad/s²
                q
            })
            .collect();
        Reference::new(time, q).unwrap()
    }

    #[test]
    fn differences_and_interpolation() {
        let r = parabola(11);
        let s = r.sample(0.055);
        assert!((s.q[2] - 0.5 * 3.0 * 0.055f64.powi(2)).abs() < 1e-4);
        assert!((s.qd[2] - 3.0 * 0.055).abs() < 1e-9);
        assert!((s.qdd[2] - 3.0).abs() < 1e-9);
        assert_eq!(r.sample(5.0).qd, [0.0; NV]);
    }

    #[test]
    fn a_cut_keeps_each_segment_differenced_on_its_own() {
        // The second half of the parabola 1 rad further on: a jump a cut must hide.
        let whole = parabola(11);
        let q = whole
            .postures()
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let mut q = *q;
                if i >= 5 {
                    q[2] += 1.0;
                }
                q
            })
            .collect();
        let mut r = Reference::new(whole.times().to_vec(), q).unwrap();
        assert!(!r.start_segment_at(0.0) && !r.start_segment_at(0.047));
        assert!(r.start_segment_at(0.05));
        // The rates beside the cut are the parabola's (one-sided there), not the jump's.
        for t in [0.04, 0.05, 0.06] {
            let (cut, smooth) = (r.sample(t), whole.sample(t));
            assert!(
                (cut.qd[2] - smooth.qd[2]).abs() < 0.02,
                "{t}: {} vs {}",
                cut.qd[2],
                smooth.qd[2]
            );
        }
        // Held across the cut: no interpolation toward the jump.
        assert_eq!(r.sample(0.047).q, r.sample(0.04).q);
        // Forgetting the past moves the cut with the postures.
        r.forget_before(0.02);
        assert_eq!(r.sample(0.047).q, r.sample(0.04).q);
    }

    #[test]
    fn differences_are_not_stored() {
        let central = parabola(1000);
        assert_eq!(central.heap_bytes(), 1000 * (8 + size_of::<Q>()));
        let n = central.len();
        let rates: Vec<_> = (0..n).map(|i| central.rates_at(i)).collect();
        let stored = Reference::with_derivatives(
            central.times().to_vec(),
            central.postures().to_vec(),
            rates.iter().map(|r| r.0).collect(),
            rates.iter().map(|r| r.1).collect(),
        )
        .unwrap();
        assert!(stored.heap_bytes() > 2 * central.heap_bytes());
        for t in [0.0, 0.0137, 5.5, 9.99] {
            assert_eq!(central.sample(t), stored.sample(t));
        }
    }

    #[test]
    fn push_matches_a_whole_series() {
        let whole = parabola(8);
        let mut live = parabola(1);
        for i in 1..8 {
            live.push(whole.times()[i], whole.postures()[i]).unwrap();
        }
        for t in [0.0, 0.013, 0.04, 0.069] {
            assert_eq!(live.sample(t), whole.sample(t));
        }
    }

    #[test]
    fn forgetting_the_past_keeps_the_rest_as_it_was() {
        let whole = parabola(11);
        let mut recent = whole.clone();
        recent.forget_before(0.055);
        assert_eq!(recent.span(), (0.05, 0.1));
        for t in [0.05, 0.061, 0.099] {
            assert_eq!(recent.sample(t), whole.sample(t));
        }
        recent.forget_before(0.0);
        assert_eq!(recent.len(), 6);
    }

    #[test]
    fn bad_rows_are_named() {
        let mut q = vec![standing(); 3];
        q[2][4] = f64::NAN;
        assert_eq!(
            Reference::new(vec![0.0, 0.1, 0.2], q).unwrap_err(),
            ReferenceError::NotFinite { row: 2, index: 5 }
        );
        let err = Reference::new(vec![0.0, 0.1, 0.05], vec![standing(); 3]).unwrap_err();
        assert!(matches!(
            err,
            ReferenceError::TimeNotIncreasing { row: 2, .. }
        ));
        assert_eq!(
            Reference::new(vec![], vec![]).unwrap_err(),
            ReferenceError::Empty
        );
    }
}
