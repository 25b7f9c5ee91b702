//! A posture series (what `bipmirror solve` writes: `time,q1..q25`) and its velocities and
//! accelerations.
//!
//! [`PostureSeries::parse_csv`] reads the CSV text and checks it row by row (rows are numbered as
//! in the file, the header is row 1). [`PostureSeries::motion`] then estimates q̇ and q̈:
//! - **held frames** (a row whose q1..q21 repeat the previous row bit for bit: the solver held
//!   its prediction, no marker) carry no information and are left out of the samples;
//! - the samples are linearly interpolated onto a uniform grid at the series' median time step,
//!   which bridges gaps and held frames; a gap between samples longer than [`MAX_BRIDGE_S`]
//!   splits the series into segments processed independently;
//! - the pelvis rotations q19..q21 are unwrapped (no 2π jumps) before anything else;
//! - each of q1..q21 is low-pass filtered ([`crate::filter::Butterworth`], zero phase,
//!   [`DEFAULT_CUTOFF_HZ`] by default, none with a cutoff of 0) and differentiated by central
//!   differences; q, q̇, q̈ are then read back at every row's time (held rows included);
//! - the body dimensions q22..q25 are held constant at their median over the series.

use bip_model::{DIMS_START, NQ, Q};

use crate::filter::{Butterworth, FilterError, differentiate};
use crate::rnea::NV;

/// Default low-pass cutoff [Hz]: the usual choice for walking kinematics (Winter's 6 Hz).
pub const DEFAULT_CUTOFF_HZ: f64 = 6.0;

/// Longest gap between two samples bridged by interpolation [s]; longer gaps split the series.
pub const MAX_BRIDGE_S: f64 = 0.5;

/// What is wrong with a posture series; `row` is the 1-based line of the file (header = 1).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeriesError {
    #[error("the file is empty")]
    Empty,
    #[error("row 1: no column {name:?} in the header (expected time,q1,…,q25)")]
    MissingColumn { name: String },
    #[error("row {row}: {found} fields, the header has {expected}")]
    FieldCount {
        row: usize,
        expected: usize,
        found: usize,
    },
    #[error("row {row}: column {column}: {text:?} is not a finite number")]
    BadNumber {
        row: usize,
        column: String,
        text: String,
    },
    #[error("row {row}: time {time} s does not increase (previous row {previous} s)")]
    TimeNotIncreasing {
        row: usize,
        time: f64,
        previous: f64,
    },
    #[error("no posture rows after the header")]
    NoRows,
    #[error("{0}")]
    Filter(#[from] FilterError),
}

/// The rows from the first `determined` one to the last (`None`: none is): what a simulation
/// tracks of a trial whose first and last frames the markers do not determine (a subject
/// entering and leaving the volume).
pub fn determined_span(determined: &[bool]) -> Option<std::ops::Range<usize>> {
    let first = determined.iter().position(|&d| d)?;
    let last = determined.iter().rposition(|&d| d)?;
    Some(first..last + 1)
}

/// Postures over time: one row per frame, times strictly increasing, every value finite.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PostureSeries {
    pub time: Vec<f64>,
    pub q: Vec<Q>,
}

/// q, q̇, q̈ of every row of a series, ready for the inverse dynamics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Motion {
    pub time: Vec<f64>,
    /// Filtered postures (pelvis rotations unwrapped), the dimensions constant.
    pub q: Vec<Q>,
    pub qd: Vec<[f64; NV]>,
    pub qdd: Vec<[f64; NV]>,
    /// Grid time step [s] (the median time step of the rows).
    pub dt: f64,
    /// Rows left out of the samples as held frames.
    pub held_rows: usize,
    /// Independent segments (1 unless a gap exceeded [`MAX_BRIDGE_S`]).
    pub segments: usize,
    /// Time of each segment's first sample: where a simulation tracking the motion must start
    /// again, since nothing is known of the motion in the gap before it.
    pub segment_starts: Vec<f64>,
}

impl PostureSeries {
    /// Reads `time,q1..q25` CSV text (the columns found by name, extra columns ignored).
    pub fn parse_csv(text: &str) -> Result<Self, SeriesError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or(SeriesError::Empty)?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |name: &str| {
            names
                .iter()
                .position(|n| *n == name)
                .ok_or_else(|| SeriesError::MissingColumn { name: name.into() })
        };
        let time_col = find("time")?;
        let mut q_cols = [0usize; NQ];
        for (i, c) in q_cols.iter_mut().enumerate() {
            *c = find(&format!("q{}", i + 1))?;
        }
        let mut series = PostureSeries::default();
        for (k, line) in lines {
            let row = k + 1;
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != names.len() {
                return Err(SeriesError::FieldCount {
                    row,
                    expected: names.len(),
                    found: fields.len(),
                });
            }
            let number = |col: usize| {
                fields[col]
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| SeriesError::BadNumber {
                        row,
                        column: names[col].into(),
                        text: fields[col].into(),
                    })
            };
            let t = number(time_col)?;
            let mut q = [0.0; NQ];
            for (v, &c) in q.iter_mut().zip(&q_cols) {
                *v = number(c)?;
            }
            series.push(row, t, q)?;
        }
        if series.time.is_empty() {
            return Err(SeriesError::NoRows);
        }
        Ok(series)
    }

    /// A series from its rows (the `k`-th is row `k + 1`), checked as [`PostureSeries::parse_csv`]
    /// checks a file: finite values, increasing times, at least one row.
    pub fn from_rows(rows: impl IntoIterator<Item = (f64, Q)>) -> Result<Self, SeriesError> {
        let mut series = PostureSeries::default();
        for (k, (t, q)) in rows.into_iter().enumerate() {
            series.push(k + 1, t, q)?;
        }
        if series.time.is_empty() {
            return Err(SeriesError::NoRows);
        }
        Ok(series)
    }

    /// Appends row `row` after checking that its values are finite and its time increases.
    fn push(&mut self, row: usize, t: f64, q: Q) -> Result<(), SeriesError> {
        let bad = |column: String, v: f64| SeriesError::BadNumber {
            row,
            column,
            text: v.to_string(),
        };
        if !t.is_finite() {
            return Err(bad("time".into(), t));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("q{}", i + 1), q[i]));
        }
        if let Some(&previous) = self.time.last()
            && t <= previous
        {
            return Err(SeriesError::TimeNotIncreasing {
                row,
                time: t,
                previous,
            });
        }
        self.time.push(t);
        self.q.push(q);
        Ok(())
    }

    /// Row `k` repeats the previous row's q1..q21 bit for bit: a held frame (module doc).
    pub fn is_held(&self, k: usize) -> bool {
        k > 0 && self.q[k][..NV] == self.q[k - 1][..NV]
    }

    /// Rows `range` of the series.
    pub fn rows(&self, range: std::ops::Range<usize>) -> PostureSeries {
        PostureSeries {
            time: self.time[range.clone()].to_vec(),
            q: self.q[range].to_vec(),
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// True when there is no row.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Velocities and accelerations of every row (module doc); `cutoff_hz` 0 for none.
    pub fn motion(&self, cutoff_hz: f64) -> Result<Motion, SeriesError> {
        let n = self.len();
        if n == 0 {
            return Err(SeriesError::NoRows);
        }
        let dt = median(
            self.time
                .windows(2)
                .map(|w| w[1] - w[0])
                .collect::<Vec<_>>(),
        )
        .unwrap_or(1.0);
        let filter = if cutoff_hz > 0.0 {
            Some(Butterworth::new(cutoff_hz, 1.0 / dt)?)
        } else if cutoff_hz == 0.0 {
            None
        } else {
            return Err(FilterError::BadCutoff {
                cutoff_hz,
                rate_hz: 1.0 / dt,
            }
            .into());
        };
        let mut dims = [0.0; 4];
        for (k, d) in dims.iter_mut().enumerate() {
            *d = median(self.q.iter().map(|q| q[DIMS_START + k]).collect()).unwrap_or(0.0);
        }
        let unwrapped = self.unwrapped();
        let samples: Vec<usize> = (0..n).filter(|&k| !self.is_held(k)).collect();

        let mut m = Motion {
            time: self.time.clone(),
            q: vec![[0.0; NQ]; n],
            qd: vec![[0.0; NV]; n],
            qdd: vec![[0.0; NV]; n],
            dt,
            held_rows: n - samples.len(),
            segments: 0,
            segment_starts: Vec::new(),
        };
        // Segments of samples; each owns the rows up to the next segment's first sample.
        let mut start = 0;
        let mut ext = Vec::new();
        while start < samples.len() {
            let mut end = start + 1;
            while end < samples.len()
                && self.time[samples[end]] - self.time[samples[end - 1]] <= MAX_BRIDGE_S
            {
                end += 1;
            }
            let seg = &samples[start..end];
            let rows_from = if start == 0 { 0 } else { seg[0] };
            let rows_to = samples.get(end).copied().unwrap_or(n);
            self.segment(
                &unwrapped,
                seg,
                dt,
                filter.as_ref(),
                &mut ext,
                rows_from..rows_to,
                &mut m,
            );
            m.segments += 1;
            m.segment_starts.push(self.time[seg[0]]);
            start = end;
        }
        for q in &mut m.q {
            q[DIMS_START..].copy_from_slice(&dims);
        }
        Ok(m)
    }

    /// q with the pelvis rotations q19..q21 made continuous (no jump of more than π).
    fn unwrapped(&self) -> Vec<Q> {
        let tau = std::f64::consts::TAU;
        let mut out = self.q.clone();
        for k in 1..out.len() {
            let (before, after) = out.split_at_mut(k);
            let previous = &before[k - 1];
            for (x, p) in after[0][18..NV].iter_mut().zip(&previous[18..NV]) {
                *x -= tau * ((*x - p) / tau).round();
            }
        }
        out
    }

    /// Grid, filter and derivatives of one segment (`seg`: sample rows), read back at `rows`.
    fn segment(
        &self,
        q: &[Q],
        seg: &[usize],
        dt: f64,
        filter: Option<&Butterworth>,
        ext: &mut Vec<f64>,
        rows: std::ops::Range<usize>,
        m: &mut Motion,
    ) {
        let t0 = self.time[seg[0]];
        let span = self.time[seg[seg.len() - 1]] - t0;
        let len = (span / dt - 1e-9).ceil().max(0.0) as usize + 1;
        let step = if len > 1 { span / (len - 1) as f64 } else { dt };
        let mut x = vec![0.0; len];
        let (mut v, mut a) = (vec![0.0; len], vec![0.0; len]);
        for c in 0..NV {
            let mut s = 0;
            for (g, xg) in x.iter_mut().enumerate() {
                let t = t0 + g as f64 * step;
                while s + 2 < seg.len() && self.time[seg[s + 1]] < t {
                    s += 1;
                }
                *xg = interpolate(self, q, seg, s, t, c);
            }
            if let Some(f) = filter {
                f.filtfilt(&mut x, ext);
            }
            differentiate(&x, step, &mut v, &mut a);
            for r in rows.clone() {
                let (g, w) = grid_position(self.time[r] - t0, step, len);
                let at = |y: &[f64]| {
                    if w == 0.0 {
                        y[g]
                    } else {
                        y[g] * (1.0 - w) + y[g + 1] * w
                    }
                };
                m.q[r][c] = at(&x);
                m.qd[r][c] = at(&v);
                m.qdd[r][c] = at(&a);
            }
        }
    }
}

/// Coordinate `c` at time `t` on the segment of samples `seg`, from sample `s` to `s + 1`
/// (clamped at the ends).
fn interpolate(series: &PostureSeries, q: &[Q], seg: &[usize], s: usize, t: f64, c: usize) -> f64 {
    let a = seg[s];
    let Some(&b) = seg.get(s + 1) else {
        return q[a][c];
    };
    let (ta, tb) = (series.time[a], series.time[b]);
    let w = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
    q[a][c] + (q[b][c] - q[a][c]) * w
}

/// Grid index and weight toward the next point of time `t` after the grid start (clamped).
fn grid_position(t: f64, step: f64, len: usize) -> (usize, f64) {
    if len == 1 || t <= 0.0 {
        return (0, 0.0);
    }
    let u = t / step;
    let g = (u.floor() as usize).min(len - 1);
    if g == len - 1 {
        return (g, 0.0);
    }
    (g, u - g as f64)
}

/// Median of positive finite values (`None` when there is none).
fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;
    use std::f64::consts::{PI, TAU};

    #[test]
    fn the_determined_span_runs_from_the_first_determined_row_to_the_last() {
        let d = [false, false, true, false, true, true, false];
        assert_eq!(determined_span(&d), Some(2..6));
        assert_eq!(determined_span(&[false; 3]), None);
        let s = PostureSeries::from_rows((0..7).map(|k| (k as f64, standing()))).unwrap();
        let span = s.rows(2..6);
        assert_eq!(span.time, vec![2.0, 3.0, 4.0, 5.0]);
        assert_eq!(span.q.len(), 4);
    }

    fn csv(rows: &[(f64, Q)]) -> String {
        let mut s = String::from("time");
        for i in 1..=NQ {
            s += &format!(",q{i}");
        }
        s.push('\n');
        for (t, q) in rows {
            s += &t.to_string();
            for v in q {
                s += &format!(",{v}");
            }
            s.push('\n');
        }
        s
    }

    fn walk(t: f64) -> Q {
        let mut q = standing();
        q[2] = 0.5 + 0.4 * (2.0 * t).sin();
        q[15] = 1.2 * t;
        q[19] = 3.0 + 0.5 * t; // crosses π
        q
    }

    #[test]
    fn bad_rows_are_named() {
        let good: Vec<_> = (0..4).map(|k| (k as f64 * 0.01, standing())).collect();
        let text = csv(&good);
        assert_eq!(PostureSeries::parse_csv(&text).unwrap().len(), 4);
        assert_eq!(PostureSeries::parse_csv(""), Err(SeriesError::Empty));
        assert!(matches!(
            PostureSeries::parse_csv("time,q1\n0,0\n"),
            Err(SeriesError::MissingColumn { .. })
        ));
        let nan = text.replacen(",0.083\n", ",NaN\n", 1);
        assert!(matches!(
            PostureSeries::parse_csv(&nan),
            Err(SeriesError::BadNumber { row: 2, .. })
        ));
        let back = text.replace("\n0.03,", "\n0.005,");
        assert!(matches!(
            PostureSeries::parse_csv(&back),
            Err(SeriesError::TimeNotIncreasing { row: 5, .. })
        ));
        let short = text.replacen(",0.083\n", "\n", 1);
        assert!(matches!(
            PostureSeries::parse_csv(&short),
            Err(SeriesError::FieldCount { row: 2, .. })
        ));
    }

    #[test]
    fn central_differences_across_held_frames_gaps_and_wraps() {
        let dt = 0.01;
        let mut rows = Vec::new();
        for k in 0..300 {
            let t = k as f64 * dt;
            if (100..110).contains(&k) {
                continue; // a 0.1 s gap
            }
            let q = match rows.last() {
                Some(&(_, held)) if (150..155).contains(&k) => held,
                _ => {
                    let mut q = walk(t);
                    q[19] = (q[19] + PI).rem_euclid(TAU) - PI;
                    q[22] = 0.41 + if k % 2 == 0 { 1e-3 } else { -1e-3 };
                    q
                }
            };
            rows.push((t, q));
        }
        let series = PostureSeries::parse_csv(&csv(&rows)).unwrap();
        let m = series.motion(0.0).unwrap();
        assert_eq!((m.held_rows, m.segments), (5, 1));
        assert!((m.dt - dt).abs() < 1e-12);
        for (r, &t) in m.time.iter().enumerate() {
            let near_bridge = (0.95..1.12).contains(&t) || (1.47..1.57).contains(&t);
            if near_bridge || r == 0 || r + 1 == m.time.len() {
                continue;
            }
            assert!((m.qd[r][2] - 0.8 * (2.0 * t).cos()).abs() < 1e-3, "t = {t}");
            assert!(
                (m.qdd[r][2] + 1.6 * (2.0 * t).sin()).abs() < 1e-2,
                "t = {t}"
            );
            assert!((m.qd[r][15] - 1.2).abs() < 1e-9);
            assert!((m.qd[r][19] - 0.5).abs() < 1e-9, "t = {t}: {}", m.qd[r][19]);
            assert!((m.q[r][22] - m.q[0][22]).abs() == 0.0);
        }
    }

    #[test]
    fn filtered_derivatives_follow_a_slow_motion() {
        let dt = 1.0 / 600.0;
        let rows: Vec<_> = (0..1200)
            .map(|k| (k as f64 * dt, walk(k as f64 * dt)))
            .collect();
        let m = PostureSeries::parse_csv(&csv(&rows))
            .unwrap()
            .motion(DEFAULT_CUTOFF_HZ)
            .unwrap();
        // Away from the ends (the odd extension bends the accelerations of the last 0.25 s).
        for r in (150..1050).step_by(50) {
            let t = m.time[r];
            assert!((m.q[r][2] - walk(t)[2]).abs() < 1e-4);
            assert!((m.qd[r][2] - 0.8 * (2.0 * t).cos()).abs() < 1e-3);
            assert!(
                (m.qdd[r][2] + 1.6 * (2.0 * t).sin()).abs() < 1e-2,
                "t = {t}: {} vs {}",
                m.qdd[r][2],
                -1.6 * (2.0 * t).sin()
            );
        }
    }

    #[test]
    fn long_gaps_split_the_series() {
        let rows: Vec<_> = (0..40)
            .map(|k| {
                let t = k as f64 * 0.01 + if k >= 20 { 2.0 } else { 0.0 };
                (t, walk(t))
            })
            .collect();
        let m = PostureSeries::parse_csv(&csv(&rows))
            .unwrap()
            .motion(6.0)
            .unwrap();
        assert_eq!(m.segments, 2);
        assert_eq!(m.segment_starts, vec![rows[0].0, rows[20].0]);
        assert!(m.qd.iter().flatten().all(|v| v.is_finite()));
        assert!((m.qd[30][15] - 1.2).abs() < 0.1, "{}", m.qd[30][15]);
    }
}
