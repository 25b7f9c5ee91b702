//! Motion matching: a prior for the directions the markers do not observe, taken from the
//! solver's own recent history.
//!
//! Walking is cyclic: when some DOFs are unobserved, the posture the subject had one gait
//! cycle earlier at the same phase is a much better guess for them than holding their last
//! value. [`History`] keeps a fixed-size ring buffer of recent postures solved with every
//! direction observed, decimated in time (one every `history_step_s`, over the last
//! `history_s`), allocated once. On a frame where some directions are unobserved,
//! [`History::matched_target`] searches it for the past posture whose *observed* angles best
//! match the prediction (the distance ‖(I − P)·d‖ over the angle DOFs, P the projector onto the
//! unobserved directions, computed as ‖d‖² − ‖Vᵀd‖² from their orthonormal basis V), refines the
//! match between neighbouring samples (parabola through the three costs, linear interpolation of
//! the postures: the local trend), and returns the prediction moved along the unobserved
//! directions only, so that its angles come as close as possible to the matched posture's
//! (a small least-squares problem in the coefficients of those directions; translations and body
//! dimensions move only as far as the unobserved directions carry them). The match is refused
//! (the caller falls back to its own target) when the history is empty or its best match
//! differs from the prediction by more than `match_tolerance_rad` RMS over the observed angles:
//! no gait cycle in the history yet, or a motion not seen before. Generic: nothing here knows
//! the model beyond which q entries are angles. The search runs only on frames with unobserved
//! directions; it costs O(samples · NQ · directions) and allocates nothing.

use nalgebra::{SMatrix, SVector};

use bip_model::{NQ, Q};

use crate::angles::{difference, is_rotation, wrap, wrap_q};

/// The ring buffer of recent fully observed postures.
#[derive(Clone, Debug)]
pub struct History {
    times: Vec<f64>,
    postures: Vec<Q>,
    /// Index of the oldest sample and number of samples.
    head: usize,
    len: usize,
    step_s: f64,
    /// Which q entries are angles (the only ones compared: translations drift with walking).
    angles: [bool; NQ],
    /// The compared angles of every sample, by angle: angle a of slot k at `a · stride + k`
    /// (the search runs down these columns, [`LANES`] samples at a time).
    columns: Vec<f64>,
    /// The capacity rounded up to whole blocks of [`LANES`].
    stride: usize,
    /// The search's workspace: the differences to the reference, in the same layout, and each
    /// slot's cost.
    differences: Vec<f64>,
    costs: Vec<f64>,
    compared: Compared,
}

/// The compared angles: their indices in q (`index[..m]`) and which of them wrap.
#[derive(Clone, Copy, Debug)]
struct Compared {
    index: [usize; NQ],
    m: usize,
    /// Positions in `index[..m]` of the pelvis rotations.
    wrapped: [usize; NQ],
    n_wrapped: usize,
}

impl Compared {
    fn new(angles: &[bool; NQ]) -> Self {
        let mut c = Compared {
            index: [0; NQ],
            m: 0,
            wrapped: [0; NQ],
            n_wrapped: 0,
        };
        for i in (0..NQ).filter(|&i| angles[i]) {
            if is_rotation(i) {
                c.wrapped[c.n_wrapped] = c.m;
                c.n_wrapped += 1;
            }
            c.index[c.m] = i;
            c.m += 1;
        }
        c
    }

    /// The compared angles of `q`, packed.
    fn pack(&self, q: &Q) -> [f64; NQ] {
        let mut p = [0.0; NQ];
        for (c, &i) in self.index[..self.m].iter().enumerate() {
            p[c] = q[i];
        }
        p
    }
}

/// A past posture matched to the prediction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    /// Time of the matched (interpolated) past posture [s].
    pub time: f64,
    /// RMS distance over the observed angles [rad].
    pub rms_rad: f64,
}

/// Samples whose costs the search forms together (in registers, down the angle columns).
const LANES: usize = 8;
/// Two samples further apart than this many steps are not interpolated between.
const CONTIGUOUS_STEPS: f64 = 1.5;

impl History {
    /// A buffer of `span_s / step_s + 1` samples (at least 2); `angles` marks the q entries
    /// that are angles.
    pub fn new(span_s: f64, step_s: f64, angles: [bool; NQ]) -> History {
        let capacity = ((span_s / step_s).ceil() as usize + 1).max(2);
        let stride = capacity.div_ceil(LANES) * LANES;
        History {
            times: vec![0.0; capacity],
            postures: vec![[0.0; NQ]; capacity],
            head: 0,
            len: 0,
            step_s,
            angles,
            columns: vec![0.0; NQ * stride],
            stride,
            differences: vec![0.0; NQ * stride],
            costs: vec![0.0; stride],
            compared: Compared::new(&angles),
        }
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Time span covered by the samples [s] (0 with fewer than two).
    pub fn span_s(&self) -> f64 {
        if self.len < 2 {
            return 0.0;
        }
        self.time(self.len - 1) - self.time(0)
    }

    /// Records the fully observed posture `q` at `t`, if at least one step has passed since the
    /// newest sample (a time going backwards restarts the history); overwrites the oldest
    /// sample when full.
    pub fn push(&mut self, t: f64, q: &Q) {
        if !t.is_finite() {
            return;
        }
        if self.len > 0 {
            let newest = self.time(self.len - 1);
            if t < newest {
                self.clear();
            } else if t - newest < (1.0 - 1e-6) * self.step_s {
                return;
            }
        }
        let capacity = self.times.len();
        let slot = (self.head + self.len) % capacity;
        self.times[slot] = t;
        self.postures[slot] = *q;
        for (a, &i) in self.compared.index[..self.compared.m].iter().enumerate() {
            self.columns[a * self.stride + slot] = q[i];
        }
        if self.len < capacity {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % capacity;
        }
    }

    fn slot(&self, k: usize) -> usize {
        (self.head + k) % self.times.len()
    }

    /// Time of the k-th sample, oldest first.
    fn time(&self, k: usize) -> f64 {
        self.times[self.slot(k)]
    }

    /// The k-th sample, oldest first.
    fn posture(&self, k: usize) -> &Q {
        &self.postures[self.slot(k)]
    }

    /// The squared distance over the observed angles between every sample and the packed
    /// `reference`, less its components along the unobserved `directions`, into `costs` (by
    /// slot: the first `len` are the samples').
    fn search_costs(&mut self, reference: &[f64; NQ], directions: &Directions) {
        let (stride, c) = (self.stride, &self.compared);
        // Whole blocks: the slots past `len` are computed too, and not read.
        let n = self.len.div_ceil(LANES) * LANES;
        for a in 0..c.m {
            let column = a * stride..a * stride + n;
            for (d, v) in self.differences[column.clone()]
                .iter_mut()
                .zip(&self.columns[column])
            {
                *d = v - reference[a];
            }
        }
        for &a in &c.wrapped[..c.n_wrapped] {
            for d in &mut self.differences[a * stride..a * stride + n] {
                *d = wrap(*d);
            }
        }
        let differences = &self.differences;
        for k in (0..n).step_by(LANES) {
            // The block of samples k..k + LANES of angle a.
            let d = |a: usize| -> &[f64; LANES] {
                differences[a * stride + k..a * stride + k + LANES]
                    .try_into()
                    .expect("a whole block")
            };
            let mut cost = [0.0; LANES];
            match &directions.gram {
                // Σ_a d_a (Σ_{b ≤ a} g_ab d_b).
                Some(g) => {
                    for a in 0..c.m {
                        let mut y = [0.0; LANES];
                        for (b, &w) in g[a][..=a].iter().enumerate() {
                            let db = d(b);
                            for l in 0..LANES {
                                y[l] += w * db[l];
                            }
                        }
                        let da = d(a);
                        for l in 0..LANES {
                            cost[l] += y[l] * da[l];
                        }
                    }
                }
                // ‖d‖² − Σ_j (r_j · d)².
                None => {
                    for a in 0..c.m {
                        let da = d(a);
                        for l in 0..LANES {
                            cost[l] += da[l] * da[l];
                        }
                    }
                    for row in &directions.rows[..directions.n] {
                        let mut y = [0.0; LANES];
                        for (a, &w) in row[..c.m].iter().enumerate() {
                            let da = d(a);
                            for l in 0..LANES {
                                y[l] += w * da[l];
                            }
                        }
                        for l in 0..LANES {
                            cost[l] -= y[l] * y[l];
                        }
                    }
                }
            }
            for (out, v) in self.costs[k..k + LANES].iter_mut().zip(cost) {
                *out = v.max(0.0);
            }
        }
    }

    /// The cost of the k-th sample, oldest first, of the last [`History::search_costs`].
    fn cost(&self, k: usize) -> f64 {
        self.costs[self.slot(k)]
    }

    /// `a − b` over the angle entries (zero elsewhere; pelvis rotations wrapped).
    fn angle_difference(&self, a: &Q, b: &Q) -> SVector<f64, NQ> {
        let d = difference(a, b);
        SVector::from_fn(|i, _| if self.angles[i] { d[i] } else { 0.0 })
    }

    /// Matches `prediction` against the history along the observed directions and writes into
    /// `target` the prediction moved along the unobserved directions (the first `n` columns of
    /// `basis`, orthonormal) toward the matched posture. `None` (and `target` untouched) when
    /// nothing in the history is within `tolerance_rad` RMS over the observed angles.
    pub fn matched_target(
        &mut self,
        prediction: &Q,
        basis: &SMatrix<f64, NQ, NQ>,
        n: usize,
        tolerance_rad: f64,
        target: &mut Q,
    ) -> Option<Match> {
        if self.len == 0 || n == 0 {
            return None;
        }
        let observed = self.angles.iter().filter(|a| **a).count().saturating_sub(n);
        if observed == 0 {
            return None;
        }
        let directions = Directions::new(&self.compared, basis, n);
        self.search_costs(&self.compared.pack(prediction), &directions);
        let (mut best, mut best_cost) = (0, f64::INFINITY);
        for k in 0..self.len {
            let c = self.cost(k);
            if c < best_cost {
                best = k;
                best_cost = c;
            }
        }
        let rms_rad = (best_cost / observed as f64).sqrt();
        if rms_rad.is_nan() || rms_rad > tolerance_rad {
            return None;
        }
        // Sub-sample refinement: the vertex of the parabola through the neighbouring costs,
        // between contiguous samples only.
        let contiguous =
            |a: usize, b: usize| self.time(b) - self.time(a) <= CONTIGUOUS_STEPS * self.step_s;
        let mut matched = *self.posture(best);
        let mut time = self.time(best);
        if best > 0
            && best + 1 < self.len
            && contiguous(best - 1, best)
            && contiguous(best, best + 1)
        {
            let (c0, c2) = (self.cost(best - 1), self.cost(best + 1));
            let curvature = c0 - 2.0 * best_cost + c2;
            if curvature > 0.0 {
                let s = (0.5 * (c0 - c2) / curvature).clamp(-0.5, 0.5);
                let (other, w) = if s >= 0.0 {
                    (best + 1, s)
                } else {
                    (best - 1, -s)
                };
                let d = difference(self.posture(other), &matched);
                for i in 0..NQ {
                    matched[i] += w * d[i];
                }
                wrap_q(&mut matched);
                time += w * (self.time(other) - time);
            }
        }
        // Coefficients s of the unobserved directions: min ‖A(prediction + V s − matched)‖²
        // over the angles A, lightly regularised (a direction without angles stays put).
        let d = self.angle_difference(&matched, prediction);
        let mut gram = SMatrix::<f64, NQ, NQ>::identity();
        let mut rhs = SVector::<f64, NQ>::zeros();
        for a in 0..n {
            let va = basis.column(a);
            rhs[a] = va.dot(&d);
            for b in 0..=a {
                let vb = basis.column(b);
                let g: f64 = (0..NQ)
                    .filter(|&i| self.angles[i])
                    .map(|i| va[i] * vb[i])
                    .sum();
                gram[(a, b)] = g + if a == b { 1e-9 } else { 0.0 };
                gram[(b, a)] = gram[(a, b)];
            }
        }
        let s = gram.cholesky()?.solve(&rhs);
        let mut moved = SVector::<f64, NQ>::from(*prediction);
        for a in 0..n {
            moved += basis.column(a) * s[a];
        }
        *target = moved.into();
        wrap_q(target);
        Some(Match { time, rms_rad })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn angles() -> [bool; NQ] {
        std::array::from_fn(|i| i < 3)
    }

    /// A cyclic motion of the first three entries (period 1 s).
    fn cycle(t: f64) -> Q {
        let mut q = [0.0; NQ];
        let w = std::f64::consts::TAU * t;
        q[0] = w.sin();
        q[1] = w.cos();
        q[2] = 0.5 * (2.0 * w).sin();
        q[3] = t; // a translation that drifts
        q
    }

    #[test]
    fn decimates_wraps_around_and_restarts_when_time_goes_back() {
        let mut h = History::new(1.0, 0.1, angles());
        for k in 0..200 {
            h.push(k as f64 * 0.01, &cycle(k as f64 * 0.01));
        }
        assert_eq!(h.len(), 11);
        assert!((h.span_s() - 1.0).abs() < 1e-9, "{}", h.span_s());
        h.push(0.5, &cycle(0.5));
        assert_eq!(h.len(), 1);
        h.clear();
        assert!(h.is_empty());
    }

    #[test]
    fn finds_the_same_phase_one_cycle_earlier_for_the_unobserved_entry() {
        let mut h = History::new(2.0, 0.01, angles());
        for k in 0..=150 {
            let t = k as f64 / 100.0;
            h.push(t, &cycle(t));
        }
        // Now (t = 2.637) q2 is unobserved: the basis is e2; the prediction has it wrong.
        let t = 2.637;
        let mut prediction = cycle(t);
        prediction[2] = 0.0;
        prediction[3] = 9.0;
        let mut basis = SMatrix::<f64, NQ, NQ>::zeros();
        basis[(2, 0)] = 1.0;
        let mut target = [0.0; NQ];
        let m = h
            .matched_target(&prediction, &basis, 1, 0.05, &mut target)
            .expect("a match");
        assert!((m.time - 0.637).abs() < 2e-3, "{m:?}");
        assert!((target[2] - cycle(t)[2]).abs() < 5e-3, "{}", target[2]);
        // Only the unobserved direction moves.
        assert_eq!(
            (target[0], target[1], target[3]),
            (prediction[0], prediction[1], 9.0)
        );
        // A posture never seen is refused.
        prediction[0] = 3.0;
        assert!(
            h.matched_target(&prediction, &basis, 1, 0.05, &mut target)
                .is_none()
        );
    }
}

/// The unobserved directions of a match over the angles it compares, packed: the search's
/// inner products run over these only.
struct Directions {
    /// The first `n` columns of the basis at the compared angles, `rows[j][..m]`.
    rows: [[f64; NQ]; NQ],
    n: usize,
    /// With many directions, the quadratic form of the search instead: the lower triangle of
    /// I − RᵀR (R the rows above), its off-diagonal entries doubled (`gram[a][..=a]`).
    gram: Option<[[f64; NQ]; NQ]>,
}

impl Directions {
    fn new(compared: &Compared, basis: &SMatrix<f64, NQ, NQ>, n: usize) -> Self {
        let m = compared.m;
        let mut rows = [[0.0; NQ]; NQ];
        for (j, row) in rows[..n].iter_mut().enumerate() {
            for (c, &i) in compared.index[..m].iter().enumerate() {
                row[c] = basis[(i, j)];
            }
        }
        // ‖d‖² − Σ (r·d)² takes m(n + 1) products a sample, the triangle m(m + 1)/2.
        let gram = (2 * (n + 1) > m + 1).then(|| {
            let mut g = [[0.0; NQ]; NQ];
            for a in 0..m {
                for b in 0..=a {
                    let rr: f64 = rows[..n].iter().map(|r| r[a] * r[b]).sum();
                    let v = if a == b { 1.0 - rr } else { -2.0 * rr };
                    g[a][b] = v;
                }
            }
            g
        });
        Directions { rows, n, gram }
    }
}
