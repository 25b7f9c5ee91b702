//! Labels unlabelled (stray) markers by assigning them to predicted marker positions.
//!
//! The assignment minimises the total squared distance (Hungarian / Jonker-Volgenant shortest
//! augmenting paths on a square cost matrix padded with "unassigned" columns), so a stray
//! farther than the gate from every prediction stays unassigned (a ghost), and two strays that
//! could be exchanged at almost no cost are rejected as an ambiguous swap. Sizes are bounded
//! by [`MAX_LABELS`]; the workspace is fixed-size (on the stack or in the caller's struct) and
//! the call allocates nothing.

use nalgebra::Point3;

/// Most predictions and strays handled per call.
pub const MAX_LABELS: usize = 64;
/// An exchange is ambiguous when it costs less than this many times the assignment itself...
const SWAP_RATIO: f64 = 4.0;
/// ... plus this fraction of the swap margin (the prediction errors of noise-free markers).
const SWAP_FLOOR: f64 = 0.01;
const N: usize = 2 * MAX_LABELS;

/// Outcome of one labelling.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LabelCounts {
    /// Predictions that received a stray.
    pub assigned: usize,
    /// Strays assigned to no prediction (outside every gate): ghosts.
    pub ghosts: usize,
    /// Assignments withdrawn because exchanging two of them cost almost nothing.
    pub swaps_rejected: usize,
    /// Input beyond [`MAX_LABELS`] that was ignored.
    pub truncated: usize,
}

/// Fixed-capacity workspace of [`label_by_prediction`].
pub struct Labeller {
    cost: [[f64; N]; N],
    u: [f64; N + 1],
    v: [f64; N + 1],
    way: [usize; N + 1],
    col_row: [usize; N + 1],
    min_v: [f64; N + 1],
    used: [bool; N + 1],
    /// Fraction of the gate below which an exchange of two assignments is "almost free".
    pub swap_margin: f64,
}

impl Default for Labeller {
    fn default() -> Self {
        Labeller {
            cost: [[0.0; N]; N],
            u: [0.0; N + 1],
            v: [0.0; N + 1],
            way: [0; N + 1],
            col_row: [0; N + 1],
            min_v: [0.0; N + 1],
            used: [false; N + 1],
            swap_margin: 0.2,
        }
    }
}

impl Labeller {
    /// Assigns each prediction (a label; `None` = no prediction) at most one stray within
    /// `gate_m`. `assignment[i]` receives the index of the stray given label `i`.
    #[allow(clippy::needless_range_loop)] // the cost matrix is indexed by (row, column)
    pub fn label(
        &mut self,
        predicted: &[Option<Point3<f64>>],
        stray: &[Point3<f64>],
        gate_m: f64,
        assignment: &mut [Option<usize>],
    ) -> LabelCounts {
        let np = predicted.len().min(MAX_LABELS).min(assignment.len());
        let ns = stray.len().min(MAX_LABELS);
        let mut counts = LabelCounts {
            truncated: predicted.len() - np + stray.len() - ns,
            ..Default::default()
        };
        assignment.iter_mut().for_each(|a| *a = None);
        let gate2 = gate_m * gate_m;
        // Rows: strays + dummy rows; columns: predictions + one "ghost" column per stray.
        // Cost of gating out is gate², so a pair is used only when it beats leaving both free.
        let n = np + ns;
        let big = 1e6 * gate2.max(1e-12);
        for r in 0..n {
            for c in 0..n {
                self.cost[r][c] = match (r < ns, c < np) {
                    (true, true) => match predicted[c] {
                        Some(p) => {
                            let d2 = (stray[r] - p).norm_squared();
                            if d2 <= gate2 { d2 } else { big }
                        }
                        None => big,
                    },
                    (true, false) => gate2,
                    (false, true) => gate2,
                    (false, false) => 0.0,
                };
            }
        }
        self.solve(n);
        // col_row[c + 1] = row (1-based) assigned to column c.
        for c in 0..np {
            let r = self.col_row[c + 1] - 1;
            if r < ns && self.cost[r][c] < big {
                assignment[c] = Some(r);
            }
        }
        // Ambiguous swaps: two assignments whose exchange costs little more than they do (less
        // than SWAP_RATIO times their cost, plus a floor), and less than margin·gate². Two
        // markers passing close by with well predicted positions (the feet's toes, 7 mm apart
        // at 600 Hz) are told apart; two whose predictions both strays fit alike are not.
        let margin = self.swap_margin * gate2;
        for a in 0..np {
            for b in a + 1..np {
                let (Some(ra), Some(rb)) = (assignment[a], assignment[b]) else {
                    continue;
                };
                let now = self.cost[ra][a] + self.cost[rb][b];
                let swapped = self.cost[rb][a] + self.cost[ra][b];
                let ambiguous = margin.min(SWAP_RATIO * now + SWAP_FLOOR * margin);
                if swapped < big && swapped - now < ambiguous {
                    assignment[a] = None;
                    assignment[b] = None;
                    counts.swaps_rejected += 2;
                }
            }
        }
        counts.assigned = assignment[..np].iter().filter(|a| a.is_some()).count();
        // Strays assigned to nothing and not withdrawn by the swap test: ghosts.
        counts.ghosts = (ns - counts.assigned).saturating_sub(counts.swaps_rejected);
        counts
    }

    /// Hungarian algorithm (shortest augmenting paths, O(n³)) on `cost[..n][..n]`.
    fn solve(&mut self, n: usize) {
        self.u[..=n].fill(0.0);
        self.v[..=n].fill(0.0);
        self.col_row[..=n].fill(0);
        self.way[..=n].fill(0);
        for i in 1..=n {
            self.col_row[0] = i;
            let mut j0 = 0;
            self.min_v[..=n].fill(f64::INFINITY);
            self.used[..=n].fill(false);
            loop {
                self.used[j0] = true;
                let i0 = self.col_row[j0];
                let mut delta = f64::INFINITY;
                let mut j1 = 0;
                for j in 1..=n {
                    if !self.used[j] {
                        let cur = self.cost[i0 - 1][j - 1] - self.u[i0] - self.v[j];
                        if cur < self.min_v[j] {
                            self.min_v[j] = cur;
                            self.way[j] = j0;
                        }
                        if self.min_v[j] < delta {
                            delta = self.min_v[j];
                            j1 = j;
                        }
                    }
                }
                for j in 0..=n {
                    if self.used[j] {
                        self.u[self.col_row[j]] += delta;
                        self.v[j] -= delta;
                    } else {
                        self.min_v[j] -= delta;
                    }
                }
                j0 = j1;
                if self.col_row[j0] == 0 {
                    break;
                }
            }
            loop {
                let j1 = self.way[j0];
                self.col_row[j0] = self.col_row[j1];
                j0 = j1;
                if j0 == 0 {
                    break;
                }
            }
        }
    }
}

/// One-shot form of [`Labeller::label`]: `assignment[i]` = stray given to prediction `i`.
pub fn label_by_prediction(
    predicted: &[Option<Point3<f64>>],
    stray: &[Point3<f64>],
    gate_m: f64,
    assignment: &mut [Option<usize>],
) -> LabelCounts {
    Labeller::default().label(predicted, stray, gate_m, assignment)
}

/// Frames a lost label's held position stays a prediction when none of its anchors is seen.
const MAX_AGE: u32 = 120;

/// Labels whose motion carries a lost label's estimated position.
const ANCHORS: usize = 3;

/// Frames over which a difference of velocity counts as distance when anchors are chosen: a
/// marker of the other leg, passing close by in the opposite direction, is "far".
const ANCHOR_HORIZON: f64 = 50.0;

/// An anchor is kept only within this factor of the best one's (squared) distance.
const ANCHOR_SPREAD: f64 = 4.0;

/// Frames over which the distance of two labels is averaged (exponentially weighted).
const RIGID_WINDOW: f64 = 600.0;

/// Frames two labels must have been seen together before their distance is trusted.
const RIGID_SEEN: u32 = 120;

/// Two labels whose distance varies less than this (standard deviation) are on one rigid
/// segment [m] (noise of 0.5 mm a coordinate gives 0.7 mm; a joint between them, centimetres).
const RIGID_STD_M: f64 = 0.003;

/// Most rigid partners whose distances place a lost label.
const PARTNERS: usize = 3;

/// Weight of the dead-reckoned position against the partners' distances: it only decides
/// what they leave free (the turn about the line through two partners).
const PRIOR_WEIGHT: f64 = 0.01;

/// Gauss-Newton iterations of that fit.
const FIT_ITERATIONS: usize = 4;

/// A lost label is re-acquired by its distances to two or more rigid partners when they match
/// within three deviations plus this [m] ...
const RIGID_MATCH_M: f64 = 0.002;

/// ... anywhere this many tracking gates from where it was reckoned to be.
const RIGID_REACH: f64 = 8.0;

/// Inserts `item` into the short list `best`, kept sorted by cost (the last falls off).
fn insert_by_cost<T: Copy>(best: &mut [Option<(T, f64)>], item: (T, f64)) {
    let mut item = Some(item);
    for slot in best {
        match (*slot, item) {
            (None, _) => {
                *slot = item;
                break;
            }
            (Some(s), Some(it)) if it.1 < s.1 => {
                *slot = item;
                item = Some(s);
            }
            _ => {}
        }
    }
}

/// The running mean and variance of the distance between two labels.
#[derive(Clone, Copy, Default)]
struct PairDistance {
    mean: f64,
    var: f64,
    seen: u32,
}

impl PairDistance {
    fn observe(&mut self, d: f64) {
        if self.seen == 0 {
            self.mean = d;
        } else {
            let a = 1.0 / RIGID_WINDOW;
            let delta = d - self.mean;
            self.mean += a * delta;
            self.var = (1.0 - a) * (self.var + a * delta * delta);
        }
        self.seen = self.seen.saturating_add(1);
    }

    /// The distance and its standard deviation, if the two labels have kept it (one rigid
    /// segment).
    fn rigid(&self) -> Option<(f64, f64)> {
        (self.seen >= RIGID_SEEN && self.var <= RIGID_STD_M * RIGID_STD_M)
            .then(|| (self.mean, self.var.sqrt()))
    }
}

/// Constant-velocity tracks of a stream's labels, used to label the next frame's unlabelled
/// markers: the history of each label, its prediction, and the [`Labeller`] workspace (sized
/// once: labelling a frame allocates nothing).
///
/// Labels seen in the previous frame are predicted at constant velocity and assigned first,
/// within the gate. A lost label is dead-reckoned: from where it was last seen, its estimated
/// position moves each frame by the mean displacement of its anchors, the (up to three) labels
/// seen in consecutive frames nearest to it in position and velocity (distance plus
/// [`ANCHOR_HORIZON`] frames of relative motion, so the other leg passing by is not one),
/// chosen again every frame, so an anchor lost in turn is replaced by the nearest label seen.
/// The tracks also learn which labels keep their distances (one rigid segment: a foot's toes
/// and ankle, a knee and the hip or the ankle; [`RIGID_STD_M`] over [`RIGID_WINDOW`] frames):
/// the moved estimate is then fitted to the distances of the lost label from its partners in
/// view, which follows the segment's turns where anchors only translate. It is re-acquired
/// after the tracked labels are served, among the candidates left over that are not within the
/// gate of a tracked prediction: the one at its distances from two or more partners (within
/// [`RIGID_REACH`] gates of the estimate: two partners leave the turn about the line through
/// them free, and the estimate drifts along it), else the nearest within
/// [`Tracks::reacquire_factor`] × the gate. With no anchor at all the last position is held for
/// [`MAX_AGE`] frames. So a marker hidden for longer than any hold comes back with its label as
/// long as markers near it are tracked.
pub struct Tracks {
    prev: Vec<Option<Point3<f64>>>,
    prev2: Vec<Option<Point3<f64>>>,
    age: Vec<u32>,
    /// Dead-reckoned position (at the last observed frame) and velocity of each lost label.
    reckoned: Vec<Option<(Point3<f64>, nalgebra::Vector3<f64>)>>,
    anchors: Vec<[Option<usize>; ANCHORS]>,
    /// This frame's displacement of each label seen in this and the previous frame.
    moved: Vec<Option<nalgebra::Vector3<f64>>>,
    /// Distance of every pair of labels seen together (`i * n + j`, `i < j`).
    pairs: Vec<PairDistance>,
    predicted: Vec<Option<Point3<f64>>>,
    lost_predicted: Vec<Option<Point3<f64>>>,
    assignment: Vec<Option<usize>>,
    lost_assignment: Vec<Option<usize>>,
    /// Candidates offered for re-acquisition, and their index among all candidates.
    rest: Vec<Point3<f64>>,
    rest_index: Vec<usize>,
    labeller: Box<Labeller>,
    /// Re-acquisition gate of a lost label, as a multiple of the tracking gate.
    pub reacquire_factor: f64,
}

impl Tracks {
    /// Tracks of `n` labels, none seen yet.
    pub fn new(n: usize) -> Self {
        Tracks {
            prev: vec![None; n],
            prev2: vec![None; n],
            age: vec![MAX_AGE + 1; n],
            reckoned: vec![None; n],
            anchors: vec![[None; ANCHORS]; n],
            moved: vec![None; n],
            pairs: vec![PairDistance::default(); n * n],
            predicted: vec![None; n],
            lost_predicted: vec![None; n],
            assignment: vec![None; n],
            lost_assignment: vec![None; n],
            rest: Vec::with_capacity(2 * MAX_LABELS),
            rest_index: Vec::with_capacity(2 * MAX_LABELS),
            labeller: Box::default(),
            reacquire_factor: 4.0,
        }
    }

    /// Where lost label `i` should be in the frame about to be labelled.
    fn lost_prediction(&self, i: usize) -> Option<Point3<f64>> {
        let (at, v) = self.reckoned[i]?;
        let anchored = self.anchors[i].iter().any(Option::is_some);
        (anchored || self.age[i] <= MAX_AGE).then_some(at + v)
    }

    /// Chooses the anchors of lost label `i` (reckoned at `at` with velocity `v`) among the
    /// labels that moved this frame: the nearest in position and velocity, within
    /// [`ANCHOR_SPREAD`] of the best.
    fn choose_anchors(&mut self, i: usize, at: Point3<f64>, v: nalgebra::Vector3<f64>) {
        let mut best: [Option<(usize, f64)>; ANCHORS] = [None; ANCHORS];
        for j in (0..self.prev.len()).filter(|&j| j != i) {
            let (Some(q), Some(d)) = (self.prev[j], self.moved[j]) else {
                continue;
            };
            let cost = (q - at).norm_squared() + (ANCHOR_HORIZON * (d - v)).norm_squared();
            insert_by_cost(&mut best, (j, cost));
        }
        let floor = best[0].map_or(0.0, |b| b.1.max(1e-8));
        self.anchors[i] = best.map(|b| {
            b.filter(|&(_, c)| c <= ANCHOR_SPREAD * floor)
                .map(|(j, _)| j)
        });
    }

    fn pair(&self, i: usize, j: usize) -> &PairDistance {
        &self.pairs[i.min(j) * self.prev.len() + i.max(j)]
    }

    /// The candidate left over for re-acquisition that lost label `i` fits by its distances to
    /// the labels on its segment tracked in this frame (two of them at least, every one within
    /// three deviations plus [`RIGID_MATCH_M`]), the best fit no farther than `reach` from its
    /// reckoned position.
    fn rigid_match(&self, i: usize, candidates: &[Point3<f64>], reach: f64) -> Option<Point3<f64>> {
        let reckoned = self.lost_predicted[i]?;
        let mut best: Option<(f64, Point3<f64>)> = None;
        for &p in &self.rest {
            if (p - reckoned).norm() > reach {
                continue;
            }
            let (mut partners, mut worst) = (0, 0.0f64);
            for (j, a) in self.assignment.iter().enumerate() {
                let (Some(c), Some((d, std))) = (*a, self.pair(i, j).rigid()) else {
                    continue;
                };
                let misfit = ((p - candidates[c]).norm() - d).abs();
                if misfit > 3.0 * std + RIGID_MATCH_M {
                    partners = 0;
                    break;
                }
                partners += 1;
                worst = worst.max(misfit);
            }
            if partners >= 2 && best.is_none_or(|(w, _)| worst < w) {
                best = Some((worst, p));
            }
        }
        best.map(|(_, p)| p)
    }

    /// Where lost label `i` is, from `guess`: at the distances it kept from the labels on its
    /// segment ([`PairDistance::rigid`]) seen in `markers`, the nearest [`PARTNERS`] of them
    /// (a least-squares fit held to `guess` only in what they leave free). Without partners,
    /// `guess`.
    fn fit_to_partners(
        &self,
        i: usize,
        guess: Point3<f64>,
        markers: &[Option<Point3<f64>>],
    ) -> Point3<f64> {
        let width = self.prev.len();
        let mut partners: [Option<(Point3<f64>, f64)>; PARTNERS] = [None; PARTNERS];
        for (j, m) in markers.iter().enumerate().take(width) {
            let (Some(at), true) = (m, j != i) else {
                continue;
            };
            let Some((d, _)) = self.pair(i, j).rigid() else {
                continue;
            };
            insert_by_cost(&mut partners, (*at, d));
        }
        if partners[0].is_none() {
            return guess;
        }
        let mut p = guess;
        for _ in 0..FIT_ITERATIONS {
            let mut h = nalgebra::Matrix3::identity() * PRIOR_WEIGHT;
            let mut g = (p - guess) * PRIOR_WEIGHT;
            for &(at, d) in partners.iter().flatten() {
                let r = p - at;
                let len = r.norm();
                if len < 1e-9 {
                    continue;
                }
                let u = r / len;
                h += u * u.transpose();
                g += u * (len - d);
            }
            let Some(step) = h.lu().solve(&g) else { break };
            p -= step;
        }
        if p.coords.iter().all(|x| x.is_finite()) {
            p
        } else {
            guess
        }
    }

    /// Labels `candidates` into `out` (one slot per label). Without any prediction (the
    /// start, or every label lost for long) the candidates are taken in order when their count
    /// fits, and `None` is returned; otherwise the counts of the assignment.
    pub fn label(
        &mut self,
        candidates: &[Point3<f64>],
        gate_m: f64,
        out: &mut [Option<Point3<f64>>],
    ) -> Option<LabelCounts> {
        for i in 0..self.predicted.len() {
            (self.predicted[i], self.lost_predicted[i]) = match (self.prev[i], self.prev2[i]) {
                _ if self.age[i] > 0 => (None, self.lost_prediction(i)),
                (Some(p), Some(q)) => (Some(p + (p - q)), None),
                (p, _) => (p, None),
            };
        }
        let lost = self.lost_predicted.iter().any(Option::is_some);
        if !lost && self.predicted.iter().all(Option::is_none) {
            if candidates.len() == out.len() {
                for (slot, p) in out.iter_mut().zip(candidates) {
                    *slot = Some(*p);
                }
            }
            return None;
        }
        let mut counts =
            self.labeller
                .label(&self.predicted, candidates, gate_m, &mut self.assignment);
        if lost {
            // Candidates neither taken nor within the gate of a tracked label (those may be
            // the tracked markers of an ambiguous swap) are offered to the lost labels.
            self.rest.clear();
            self.rest_index.clear();
            let gate2 = gate_m * gate_m;
            for (c, p) in candidates.iter().enumerate().take(2 * MAX_LABELS) {
                let taken = self.assignment.contains(&Some(c));
                let near = self
                    .predicted
                    .iter()
                    .flatten()
                    .any(|q| (p - q).norm_squared() <= gate2);
                if !taken && !near {
                    self.rest.push(*p);
                    self.rest_index.push(c);
                }
            }
            // A lost label that fits a candidate by its rigid distances is reckoned there.
            for i in 0..self.lost_predicted.len() {
                if let Some(p) = self.rigid_match(i, candidates, gate_m * RIGID_REACH) {
                    self.lost_predicted[i] = Some(p);
                }
            }
            // The wider gate must not widen what counts as an ambiguous swap (the margin is
            // a fraction of the gate²): two markers the tracking pass tells apart are told
            // apart here too, so labels withdrawn where the feet pass come back.
            let margin = self.labeller.swap_margin;
            let factor = self.reacquire_factor.max(1.0);
            self.labeller.swap_margin = margin / (factor * factor);
            let again = self.labeller.label(
                &self.lost_predicted,
                &self.rest,
                gate_m * factor,
                &mut self.lost_assignment,
            );
            self.labeller.swap_margin = margin;
            for (a, b) in self.assignment.iter_mut().zip(&self.lost_assignment) {
                if let Some(r) = *b {
                    *a = Some(self.rest_index[r]);
                }
            }
            counts.assigned += again.assigned;
            counts.swaps_rejected += again.swaps_rejected;
            counts.ghosts = counts
                .ghosts
                .saturating_sub(again.assigned + again.swaps_rejected);
        }
        for (slot, a) in out.iter_mut().zip(&self.assignment) {
            if let Some(c) = *a {
                *slot = Some(candidates[c]);
            }
        }
        Some(counts)
    }

    /// Which candidate each label received in the last [`Self::label`].
    pub fn assignment(&self) -> &[Option<usize>] {
        &self.assignment
    }

    /// Records a frame's final markers (one per label) as the tracks' history, and moves
    /// the lost labels' estimates with their anchors.
    #[allow(clippy::needless_range_loop)] // several per-label arrays indexed together
    pub fn observe(&mut self, markers: &[Option<Point3<f64>>]) {
        let n = self.prev.len().min(markers.len());
        let width = self.prev.len();
        for i in 0..n {
            let Some(a) = markers[i] else { continue };
            for j in i + 1..n {
                if let Some(b) = markers[j] {
                    self.pairs[i * width + j].observe((a - b).norm());
                }
            }
        }
        for j in 0..n {
            self.moved[j] = match (markers[j], self.prev[j], self.age[j]) {
                (Some(now), Some(before), 0) => Some(now - before),
                _ => None,
            };
        }
        for i in 0..n {
            if markers[i].is_some() {
                self.reckoned[i] = None;
                self.anchors[i] = [None; ANCHORS];
                continue;
            }
            let start = match (self.age[i], self.prev[i], self.reckoned[i]) {
                (0, Some(p), _) => {
                    let v = self.prev2[i].map(|q| p - q).unwrap_or_default();
                    Some((p, v))
                }
                (_, _, r) => r,
            };
            let Some((at, v)) = start else { continue };
            self.choose_anchors(i, at, v);
            let (mut shift, mut count) = (nalgebra::Vector3::zeros(), 0.0);
            for &j in self.anchors[i].iter().flatten() {
                if let Some(d) = self.moved[j] {
                    shift += d;
                    count += 1.0;
                }
            }
            let shifted = if count > 0.0 { at + shift / count } else { at };
            let now = self.fit_to_partners(i, shifted, markers);
            self.reckoned[i] = Some((now, now - at));
        }
        for (i, m) in markers.iter().enumerate().take(self.prev.len()) {
            match m {
                Some(p) => {
                    self.prev2[i] = if self.age[i] == 0 { self.prev[i] } else { None };
                    self.prev[i] = Some(*p);
                    self.age[i] = 0;
                }
                None => self.age[i] = self.age[i].saturating_add(1),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    #[test]
    fn optimal_not_greedy() {
        // Greedy would give stray 0 to prediction 0 (distance 0.01) and leave prediction 1 far.
        let pred = [Some(p(0.0, 0.0, 0.0)), Some(p(0.05, 0.0, 0.0))];
        let stray = [p(0.04, 0.0, 0.0), p(-0.02, 0.0, 0.0)];
        let mut a = [None; 2];
        let c = Labeller {
            swap_margin: 0.0,
            ..Default::default()
        }
        .label(&pred, &stray, 0.1, &mut a);
        assert_eq!(a, [Some(1), Some(0)]);
        assert_eq!(c.assigned, 2);
    }

    #[test]
    fn ghosts_are_gated_out_and_counted() {
        let pred = [Some(p(0.0, 0.0, 0.0)), Some(p(1.0, 0.0, 0.0)), None];
        let stray = [p(1.01, 0.0, 0.0), p(0.5, 0.5, 0.0), p(0.0, 0.01, 0.0)];
        let mut a = [None; 3];
        let c = label_by_prediction(&pred, &stray, 0.05, &mut a);
        assert_eq!(a, [Some(2), Some(0), None]);
        assert_eq!((c.assigned, c.ghosts, c.swaps_rejected), (2, 1, 0));
    }

    #[test]
    fn ambiguous_swaps_are_rejected() {
        // Two predictions 2 mm apart, two strays between them: either labelling fits.
        let pred = [Some(p(0.0, 0.0, 0.0)), Some(p(0.002, 0.0, 0.0))];
        let stray = [p(0.0011, 0.0, 0.0), p(0.0009, 0.0, 0.0)];
        let mut a = [None; 2];
        let c = label_by_prediction(&pred, &stray, 0.03, &mut a);
        assert_eq!(a, [None, None]);
        assert_eq!(c.swaps_rejected, 2);
        assert_eq!(c.ghosts, 0);
    }

    #[test]
    fn markers_passing_close_by_with_good_predictions_are_not_a_swap() {
        // The toes of the two feet 7.5 mm apart, each predicted within 0.3 mm: exchanging them
        // costs 2·7.5² mm², far more than the assignment; a 30 mm gate's 0.2·gate² would have
        // called it ambiguous.
        let pred = [Some(p(0.0, 0.0, 0.0)), Some(p(0.0075, 0.0, 0.0))];
        let stray = [p(0.0077, 0.0001, 0.0), p(0.0002, 0.0, 0.0001)];
        let mut a = [None; 2];
        let c = label_by_prediction(&pred, &stray, 0.03, &mut a);
        assert_eq!(a, [Some(1), Some(0)]);
        assert_eq!(c.swaps_rejected, 0);
    }

    #[test]
    fn a_permuted_set_is_recovered_exactly() {
        let pred: Vec<_> = (0..19)
            .map(|i| Some(p(0.1 * i as f64, (i % 3) as f64 * 0.2, 0.0)))
            .collect();
        let perm = [
            7, 3, 18, 0, 11, 5, 2, 16, 9, 1, 14, 6, 12, 4, 17, 8, 13, 10, 15,
        ];
        let stray: Vec<_> = perm
            .iter()
            .map(|&i| pred[i].unwrap() + nalgebra::Vector3::new(0.004, -0.003, 0.002))
            .collect();
        let mut a = [None; 19];
        let c = label_by_prediction(&pred, &stray, 0.03, &mut a);
        for (k, &i) in perm.iter().enumerate() {
            assert_eq!(a[i], Some(k));
        }
        assert_eq!((c.assigned, c.ghosts), (19, 0));
    }

    /// Two "legs" of three markers each pass each other in opposite directions, 15 mm apart
    /// (half the gate), their markers given in a new random order every frame, while the
    /// ankle of one leg is hidden for 200 frames around the crossing (longer than a held
    /// position lasts): no label is ever given another marker, and the ankle is re-acquired as
    /// soon as it is seen again, its anchors being its own leg's markers (same velocity), not
    /// the other leg's (closer, opposite velocity).
    #[test]
    fn crossing_legs_and_a_long_loss_keep_their_labels() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let truth = |k: usize, i: usize| {
            let (leg, m) = (i / 3, i % 3);
            let x = if leg == 0 {
                -0.6 + 0.002 * k as f64
            } else {
                0.6 - 0.002 * k as f64
            };
            p(x, 0.015 * leg as f64, 0.10 + 0.05 * m as f64)
        };
        let hidden = |k: usize, i: usize| i == 0 && (200..400).contains(&k);
        let mut tracks = Tracks::new(6);
        let mut out = [None; 6];
        let mut cand = Vec::with_capacity(6);
        let mut truth_of = Vec::with_capacity(6);
        for k in 0..600 {
            cand.clear();
            truth_of.clear();
            for i in (0..6).filter(|&i| !hidden(k, i)) {
                cand.push(
                    truth(k, i) + nalgebra::Vector3::new(0.0, 0.0005 * rng.random::<f64>(), 0.0),
                );
                truth_of.push(i);
            }
            // The first frame gives the order (nothing predicts yet); every later one is shuffled.
            for i in (1..cand.len()).rev().filter(|_| k > 0) {
                let j = rng.random_range(0..=i);
                cand.swap(i, j);
                truth_of.swap(i, j);
            }
            out.fill(None);
            tracks.label(&cand, 0.03, &mut out);
            for (label, slot) in out.iter().enumerate() {
                if let Some(q) = slot {
                    let c = cand.iter().position(|c| c == q).unwrap();
                    assert_eq!(
                        truth_of[c], label,
                        "frame {k}: label {label} got another marker"
                    );
                } else {
                    assert!(hidden(k, label), "frame {k}: label {label} not labelled");
                }
            }
            tracks.observe(&out);
        }
    }

    /// A marker on a bar turning about the line through two others, hidden 300 frames while
    /// the bar turns 0.9 rad: its neighbours do not move, so its estimate stays where it was
    /// lost, 17 cm from where it comes back; a ghost appears 5 cm from the estimate. The
    /// marker is re-acquired on the frame it reappears, by its distances to the two, and the
    /// ghost is left alone.
    #[test]
    fn a_marker_turning_about_its_partners_is_reacquired_by_its_distances() {
        let at = |k: usize| {
            let a = 0.003 * k as f64;
            [
                p(0.0, 0.0, 0.0),
                p(0.3, 0.0, 0.0),
                p(0.15, 0.2 * a.cos(), 0.2 * a.sin()),
                p(1.0 + 0.001 * k as f64, 0.5, 0.0),
            ]
        };
        let hidden = |k: usize| (200..500).contains(&k);
        let ghost = at(200)[2] + nalgebra::Vector3::new(0.05, 0.0, 0.0);
        let mut tracks = Tracks::new(4);
        let mut out = [None; 4];
        for k in 0..600 {
            let truth = at(k);
            let mut cand: Vec<_> = (0..4)
                .filter(|&i| i != 2 || !hidden(k))
                .map(|i| truth[i])
                .collect();
            if k >= 500 {
                cand.insert(0, ghost);
            }
            out.fill(None);
            tracks.label(&cand, 0.03, &mut out);
            for (i, slot) in out.iter().enumerate() {
                if i == 2 && hidden(k) {
                    assert_eq!(*slot, None, "frame {k}");
                } else {
                    assert_eq!(*slot, Some(truth[i]), "frame {k}: label {i}");
                }
            }
            tracks.observe(&out);
        }
    }

    #[test]
    fn empty_inputs() {
        let mut a = [Some(3); 2];
        let c = label_by_prediction(&[None, None], &[], 0.03, &mut a);
        assert_eq!(a, [None, None]);
        assert_eq!(c, LabelCounts::default());
    }
}
