//! Observability of a frame: the numerical rank of the marker Jacobian J over the estimated
//! unknowns, its smallest singular values and the directions of q it does not see.
//!
//! Works on the normal matrix JᵀJ (25 × 25, σ(J)² are its eigenvalues). Unknowns that are not
//! estimated (calibrated body dimensions) are split off by replacing their rows and columns with
//! a large multiple of the identity, so the remaining spectrum is exactly that of the estimated
//! block. The usual frame takes a fast path: block inverse iteration on the three smallest
//! eigenpairs through a Cholesky factor, warm-started from the previous frame's vectors (two
//! iterations, Rayleigh-Ritz, residual check), then certified: a Cholesky factor of JᵀJ
//! shifted past the third Ritz value, the three found directions lifted, proves that no other
//! eigenvalue lies below (so a warm start from another occlusion pattern, which could miss a
//! direction the new one leaves weak, is safe). The full symmetric eigendecomposition runs on
//! the first frame, when the fast path does not converge or is not certified, and whenever some
//! direction is unobserved (to span all of them); it runs at once after an analysis that found
//! [`N_SINGULAR`] or more directions unobserved or damped (then the fast path, which spans that
//! many, could not do).
//! Unknowns that no visible marker moves (an exactly zero row of JᵀJ) are split off first and
//! reported unobserved along their own axes, so a lower-body recording (no trunk marker) keeps
//! the fast path. The rank counts singular values above `rank_tolerance · √trace(JᵀJ)` (√trace is within a
//! factor √n of σ_max).
//!
//! Between unobserved and well observed lie the *weakly observed* directions: a singular value
//! σ that the noise of the markers can barely resolve (an error of ε m on the markers moves q by
//! about ε/σ along that direction). Given a damping scale λ (marker noise over the expected
//! error of the prior's target, see [`crate::solver`]), every direction with σ < [`DAMPING_RANGE`]·λ
//! gets a damping weight λ²·w(σ/λ), w(x) = 1/(1+x²) shifted to vanish at x = [`DAMPING_RANGE`]
//! (continuous, 1 at σ = 0, ½ about σ = λ): the Tikhonov regularisation of a Gaussian prior,
//! tapered so that well observed directions keep none. They span [`Observability::damping`]. With
//! noise-free markers λ ≈ 0 and no direction is damped. Allocation-free (fixed-size nalgebra
//! matrices).
//!
//! JᵀJ changes smoothly with the posture and not at all with the pelvis translation (every
//! marker and joint axis moves with it), so an analysis stays valid on the next frames that use
//! the same markers while the angles have moved by less than [`KEEP_ANGLE_RAD`] since it:
//! [`Kept`] holds it for up to [`KEEP_USES`] uses.

use nalgebra::{SMatrix, SVector, SymmetricEigen};

use bip_model::{DIMS_START, NQ, Q, is_angle};

use crate::angles::difference;
use crate::config::SolverConfig;
use crate::report::N_SINGULAR;

/// Result of [`Observability::analyse`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Analysis {
    pub rank: u32,
    pub unknowns: u32,
    /// Smallest singular values of J over the unknowns, ascending (`NaN`-free; zero-padded).
    pub smallest_singular: [f64; N_SINGULAR],
    /// Directions whose singular value is below the observability threshold (or the rank
    /// tolerance): they span [`Observability::projector`].
    pub null_directions: u32,
    /// Bit i: q_{i+1} has a significant component in one of those directions.
    pub null_dofs: u32,
    /// Observed directions weak enough for the damping scale to give them a damping weight:
    /// they span [`Observability::damping`].
    pub damped_directions: u32,
}

/// Workspace of the analysis; keeps the projector onto the unobserved directions of the last
/// analysis.
#[derive(Clone, Debug)]
pub struct Observability {
    scratch: SMatrix<f64, NQ, NQ>,
    projector: SMatrix<f64, NQ, NQ>,
    /// Σ w v vᵀ over the damped directions of the last analysis.
    damping: SMatrix<f64, NQ, NQ>,
    /// Orthonormal basis of the unobserved directions of the last analysis (the first
    /// `null_directions` columns), then of the damped ones (the next `damped_directions`).
    null_basis: SMatrix<f64, NQ, NQ>,
    /// Eigenvectors of the smallest eigenvalues at the last analysis (warm start): the
    /// reported ones and a guard vector, so the third converges at the rate λ3/λ5.
    basis: SMatrix<f64, NQ, BLOCK>,
    basis_valid: bool,
    /// The last analysis found as many unobserved and damped directions as the fast path
    /// reports, or more: the next takes the full path at once (the fast path would only find
    /// that out).
    many_weak: bool,
}

/// Vectors of the block inverse iteration (the reported ones plus a guard).
const BLOCK: usize = N_SINGULAR + 1;
/// Block inverse iterations of the fast path at most, and the relative residual it accepts
/// on the reported eigenpairs (a Ritz value is within the residual norm r of an eigenvalue,
/// and within r²/gap in practice: 1 % of residual leaves the singular values far more accurate
/// than reported; that they are the smallest is certified apart).
const FAST_ITERATIONS: usize = 4;
const FAST_RESIDUAL: f64 = 1e-2;
/// Directions with a singular value below this many damping scales λ are damped.
pub const DAMPING_RANGE: f64 = 3.0;

/// Largest change of an angle since a kept analysis [rad], of a body dimension [m], and the
/// uses of a kept analysis before a new one.
pub const KEEP_ANGLE_RAD: f64 = 0.087;
pub const KEEP_DIMS_M: f64 = 1e-3;
pub const KEEP_USES: u32 = 8;

/// The last analysis and what it was made for (posture, used markers, unknowns, damping
/// scale), to be used again while those do not change and the angles move little.
#[derive(Clone, Debug)]
pub struct Kept {
    analysis: Option<Analysis>,
    q: Q,
    visible: Vec<bool>,
    free: [bool; NQ],
    lambda: f64,
    uses: u32,
}

impl Kept {
    /// For a marker set of `n` markers.
    pub fn new(n: usize) -> Self {
        Kept {
            analysis: None,
            q: [0.0; NQ],
            visible: vec![false; n],
            free: [false; NQ],
            lambda: 0.0,
            uses: 0,
        }
    }

    /// Drops the kept analysis.
    pub fn forget(&mut self) {
        self.analysis = None;
    }

    /// Keeps `analysis`, made at `q` with markers `visible`, unknowns `free` and damping scale
    /// `lambda`.
    pub fn keep(
        &mut self,
        analysis: Analysis,
        q: &Q,
        visible: &[bool],
        free: &[bool; NQ],
        lambda: f64,
    ) {
        self.analysis = Some(analysis);
        self.q = *q;
        self.visible.copy_from_slice(visible);
        self.free = *free;
        self.lambda = lambda;
        self.uses = 0;
    }

    /// The kept analysis if it holds at `q` with these markers, unknowns and damping scale
    /// (counted as a use).
    pub fn get(
        &mut self,
        q: &Q,
        visible: &[bool],
        free: &[bool; NQ],
        lambda: f64,
    ) -> Option<Analysis> {
        let a = self.analysis?;
        let d = difference(q, &self.q);
        // The pelvis translation (the lengths before the dimensions) does not enter JᵀJ.
        let near = (0..NQ).all(|i| {
            if is_angle(i) {
                d[i].abs() <= KEEP_ANGLE_RAD
            } else {
                i < DIMS_START || d[i].abs() <= KEEP_DIMS_M
            }
        });
        if !near
            || self.uses >= KEEP_USES
            || self.lambda != lambda
            || self.free != *free
            || self.visible[..] != visible[..]
        {
            return None;
        }
        self.uses += 1;
        Some(a)
    }
}

/// Damping weight of a direction of singular value `sigma` at damping scale `lambda`:
/// λ²·(1/(1+x²) − c)/(1 − c), x = σ/λ, c = 1/(1 + DAMPING_RANGE²); zero beyond the range.
pub fn damping_weight(sigma: f64, lambda: f64) -> f64 {
    if lambda.is_nan() || lambda <= 0.0 || sigma >= DAMPING_RANGE * lambda {
        return 0.0;
    }
    let x = sigma / lambda;
    let c = 1.0 / (1.0 + DAMPING_RANGE * DAMPING_RANGE);
    lambda * lambda * (1.0 / (1.0 + x * x) - c) / (1.0 - c)
}

impl Default for Observability {
    fn default() -> Self {
        Self::new()
    }
}

impl Observability {
    pub fn new() -> Self {
        Observability {
            scratch: SMatrix::zeros(),
            projector: SMatrix::zeros(),
            damping: SMatrix::zeros(),
            null_basis: SMatrix::zeros(),
            basis: SMatrix::zeros(),
            basis_valid: false,
            many_weak: false,
        }
    }

    /// Orthogonal projector (Σ v vᵀ) onto the unobserved directions of the last analysis;
    /// zero when every direction was observed.
    pub fn projector(&self) -> &SMatrix<f64, NQ, NQ> {
        &self.projector
    }

    /// Damping matrix Σ λ²w(σ/λ) v vᵀ over the damped directions of the last analysis (zero
    /// when none).
    pub fn damping(&self) -> &SMatrix<f64, NQ, NQ> {
        &self.damping
    }

    /// Orthonormal basis of the unobserved directions of the last analysis: its first
    /// `null_directions` columns span [`Observability::projector`], the next
    /// `damped_directions` the damped ones.
    pub fn null_basis(&self) -> &SMatrix<f64, NQ, NQ> {
        &self.null_basis
    }

    /// Analyses the symmetric normal matrix `jtj` (full or lower triangle) over the unknowns
    /// marked in `free`, with damping scale `lambda` [m per unit of q] (0: no damping).
    ///
    /// Unknowns that no visible marker moves at all (a zero row of JᵀJ: e.g. the trunk of a
    /// lower-body recording) are unobserved along their own axis: they are split off like the
    /// fixed ones, so that the rest can take the fast path, and added back as unobserved
    /// directions (first in [`Observability::null_basis`]).
    pub fn analyse(
        &mut self,
        jtj: &SMatrix<f64, NQ, NQ>,
        free: &[bool; NQ],
        cfg: &SolverConfig,
        lambda: f64,
    ) -> Analysis {
        let lower = |i: usize, j: usize| if j <= i { jtj[(i, j)] } else { jtj[(j, i)] };
        let mut structural = [false; NQ];
        let mut observed = *free;
        for i in 0..NQ {
            structural[i] = free[i] && (0..NQ).all(|j| !free[j] || lower(i, j) == 0.0);
            observed[i] &= !structural[i];
        }
        let mut out = self.analyse_observed(jtj, &observed, cfg, lambda);
        self.many_weak = (out.null_directions + out.damped_directions) as usize >= N_SINGULAR;
        if structural.contains(&true) && jtj.iter().all(|v| v.is_finite()) {
            self.add_structural(&structural, &mut out);
        }
        out
    }

    /// Adds the axes `structural` (unobserved, split off the analysis) to `out`, the projector
    /// and the front of the null basis.
    fn add_structural(&mut self, structural: &[bool; NQ], out: &mut Analysis) {
        let z = structural.iter().filter(|s| **s).count();
        let used = (out.null_directions + out.damped_directions) as usize;
        for k in (0..used.min(NQ - z)).rev() {
            let c = self.null_basis.column(k).into_owned();
            self.null_basis.set_column(k + z, &c);
        }
        for (k, i) in (0..NQ).filter(|&i| structural[i]).enumerate() {
            self.null_basis.column_mut(k).fill(0.0);
            self.null_basis[(i, k)] = 1.0;
            self.projector[(i, i)] += 1.0;
            out.null_dofs |= 1 << i;
        }
        out.null_directions += z as u32;
        out.unknowns += z as u32;
        let mut smallest = [0.0; N_SINGULAR];
        let z = z.min(N_SINGULAR);
        smallest[z..].copy_from_slice(&out.smallest_singular[..N_SINGULAR - z]);
        out.smallest_singular = smallest;
    }

    /// [`Observability::analyse`] over unknowns that some marker moves.
    fn analyse_observed(
        &mut self,
        jtj: &SMatrix<f64, NQ, NQ>,
        free: &[bool; NQ],
        cfg: &SolverConfig,
        lambda: f64,
    ) -> Analysis {
        self.projector.fill(0.0);
        self.damping.fill(0.0);
        let unknowns = free.iter().filter(|f| **f).count();
        let mut out = Analysis {
            unknowns: unknowns as u32,
            ..Analysis::default()
        };
        if unknowns == 0 || !jtj.iter().all(|v| v.is_finite()) {
            return out;
        }
        let mut trace = 0.0;
        for i in 0..NQ {
            if free[i] {
                trace += jtj[(i, i)];
            }
        }
        let split = 10.0 * trace.max(1.0);
        for i in 0..NQ {
            for j in 0..=i {
                self.scratch[(i, j)] = if free[i] && free[j] {
                    jtj[(i, j)]
                } else if i == j {
                    split
                } else {
                    0.0
                };
                self.scratch[(j, i)] = self.scratch[(i, j)];
            }
        }
        let rank_floor = cfg.rank_tolerance * trace.max(0.0).sqrt();
        let null_floor = cfg.observability_threshold.max(rank_floor);
        let damped_floor = DAMPING_RANGE * lambda.max(0.0);
        if !self.many_weak
            && let Some(smallest) = self.fast_smallest(trace, null_floor, damped_floor)
        {
            for (s, l) in out.smallest_singular.iter_mut().zip(smallest) {
                *s = l.max(0.0).sqrt();
            }
            out.rank = unknowns as u32;
            for k in 0..N_SINGULAR {
                let w = damping_weight(out.smallest_singular[k], lambda);
                if w > 0.0 {
                    let v = self.basis.column(k);
                    self.damping.ger(w, &v, &v, 1.0);
                    self.null_basis.set_column(k, &v);
                    out.damped_directions += 1;
                }
            }
            return out;
        }
        self.full(
            free, unknowns, rank_floor, null_floor, lambda, cfg, &mut out,
        );
        out
    }

    /// The three smallest eigenvalues by block inverse iteration from the previous basis, when
    /// they are all the analysis needs: every singular value above `null_floor` and the third
    /// above `damped_floor` (else some direction is unobserved, or the damped ones may be more
    /// than three: `None`, as without a basis, positive definiteness or convergence).
    fn fast_smallest(
        &mut self,
        trace: f64,
        null_floor: f64,
        damped_floor: f64,
    ) -> Option<[f64; N_SINGULAR]> {
        if !self.basis_valid {
            return None;
        }
        let chol = self.scratch.cholesky()?;
        let mut v = self.basis;
        for _ in 0..FAST_ITERATIONS {
            let w = chol.solve(&v);
            v = orthonormal(w)?;
            let sv = self.scratch * v;
            let t: SMatrix<f64, BLOCK, BLOCK> = v.transpose() * sv;
            let ritz = SymmetricEigen::try_new(t, f64::EPSILON, 1000)?;
            let mut order: [usize; BLOCK] = std::array::from_fn(|k| k);
            order.sort_unstable_by(|&a, &b| ritz.eigenvalues[a].total_cmp(&ritz.eigenvalues[b]));
            let lambda = order.map(|k| ritz.eigenvalues[k]);
            // A Ritz value is at least the eigenvalue of its rank: below a floor already, the
            // eigenvalue is too, converged or not.
            if lambda[0] < null_floor * null_floor
                || lambda[N_SINGULAR - 1] < damped_floor * damped_floor
            {
                return None;
            }
            let y = SMatrix::<f64, BLOCK, BLOCK>::from_fn(|r, c| ritz.eigenvectors[(r, order[c])]);
            v *= y;
            // S (v y) = (S v) y.
            let residual =
                sv * y - v * SMatrix::<f64, BLOCK, BLOCK>::from_diagonal(&SVector::from(lambda));
            let converged = (0..N_SINGULAR).all(|k| {
                residual.column(k).norm() <= FAST_RESIDUAL * lambda[k].abs() + 1e-13 * trace
            });
            if converged {
                self.basis = v;
                return self
                    .certified(lambda)
                    .then_some([lambda[0], lambda[1], lambda[2]]);
            }
        }
        None
    }

    /// Whether the reported Ritz pairs (the first [`N_SINGULAR`] columns of the basis, Ritz
    /// values `ritz`, ascending, the guard's last) are the smallest eigenpairs: the scratch
    /// matrix S shifted by τ between the last reported value and the guard's, with the
    /// reported directions lifted by trace(S), is positive definite (Cholesky), so every
    /// direction orthogonal to them has a Rayleigh quotient above τ, and by min-max the next
    /// eigenvalue lies above τ. A start from another occlusion pattern's basis, which might
    /// miss a direction the new pattern leaves weak, is safe: the check then fails.
    fn certified(&self, ritz: [f64; BLOCK]) -> bool {
        let (last, guard) = (ritz[N_SINGULAR - 1], ritz[BLOCK - 1]);
        if !(guard > last) {
            return false;
        }
        let tau = last + 0.5 * (guard - last);
        let mut shifted = self.scratch;
        let lift = shifted.trace();
        for k in 0..N_SINGULAR {
            let v = self.basis.column(k);
            shifted.ger(lift, &v, &v, 1.0);
        }
        for i in 0..NQ {
            shifted[(i, i)] -= tau;
        }
        shifted.cholesky().is_some()
    }

    /// Full eigendecomposition: spectrum, unobserved and damped directions, and a new
    /// warm-start basis.
    #[allow(clippy::too_many_arguments)]
    fn full(
        &mut self,
        free: &[bool; NQ],
        unknowns: usize,
        rank_floor: f64,
        null_floor: f64,
        lambda: f64,
        cfg: &SolverConfig,
        out: &mut Analysis,
    ) {
        self.basis_valid = false;
        let Some(decomposition) = SymmetricEigen::try_new(self.scratch, f64::EPSILON, 10_000)
        else {
            return;
        };
        let mut order: [usize; NQ] = std::array::from_fn(|k| k);
        order.sort_unstable_by(|&a, &b| {
            decomposition.eigenvalues[a].total_cmp(&decomposition.eigenvalues[b])
        });
        let sigma = |k: usize| decomposition.eigenvalues[order[k]].max(0.0).sqrt();
        for (k, s) in out.smallest_singular.iter_mut().enumerate().take(unknowns) {
            *s = sigma(k);
        }
        out.rank = (0..unknowns).filter(|&k| sigma(k) > rank_floor).count() as u32;
        out.null_directions = (0..unknowns).filter(|&k| sigma(k) < null_floor).count() as u32;
        for k in 0..BLOCK {
            self.basis
                .set_column(k, &decomposition.eigenvectors.column(order[k]));
        }
        self.basis_valid = unknowns >= BLOCK;
        for k in 0..out.null_directions as usize {
            let v = decomposition.eigenvectors.column(order[k]);
            self.projector.ger(1.0, &v, &v, 1.0);
            self.null_basis.set_column(k, &v);
            for i in 0..NQ {
                if free[i] && v[i].abs() >= cfg.null_component_threshold {
                    out.null_dofs |= 1 << i;
                }
            }
        }
        let held = out.null_directions as usize;
        for (k, &o) in order.iter().enumerate().take(unknowns).skip(held) {
            let w = damping_weight(decomposition.eigenvalues[o].max(0.0).sqrt(), lambda);
            if w <= 0.0 {
                break;
            }
            let v = decomposition.eigenvectors.column(o);
            self.damping.ger(w, &v, &v, 1.0);
            self.null_basis.set_column(k, &v);
            out.damped_directions += 1;
        }
    }
}

/// Orthonormal columns spanning those of `w` (modified Gram-Schmidt), or `None` if degenerate.
fn orthonormal(mut w: SMatrix<f64, NQ, BLOCK>) -> Option<SMatrix<f64, NQ, BLOCK>> {
    for k in 0..BLOCK {
        for j in 0..k {
            let d = w.column(j).dot(&w.column(k));
            let cj = w.column(j).into_owned();
            let mut ck = w.column_mut(k);
            ck -= cj * d;
        }
        let n = w.column(k).norm();
        if !(n > 1e-300) {
            return None;
        }
        w.column_mut(k).unscale_mut(n);
    }
    Some(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_null_space_and_names_of_a_known_matrix() {
        // J sees every unknown but q1 and the combination q2 - q3.
        let mut jtj = SMatrix::<f64, NQ, NQ>::identity();
        jtj[(0, 0)] = 0.0;
        jtj[(1, 1)] = 1.0;
        jtj[(2, 2)] = 1.0;
        jtj[(1, 2)] = 1.0;
        jtj[(2, 1)] = 1.0;
        let cfg = SolverConfig::default();
        let mut obs = Observability::new();
        let all = [true; NQ];
        let a = obs.analyse(&jtj, &all, &cfg, 0.0);
        assert_eq!((a.rank, a.unknowns, a.null_directions), (23, 25, 2));
        assert_eq!(a.null_dofs, 0b111);
        assert!(a.smallest_singular[0] < 1e-7 && a.smallest_singular[1] < 1e-7);
        assert!((a.smallest_singular[2] - 1.0).abs() < 1e-12);
        let p = obs.projector();
        assert!((p[(0, 0)] - 1.0).abs() < 1e-12 && (p[(1, 2)] + 0.5).abs() < 1e-12);
        // The basis of those directions spans the projector.
        let v = obs.null_basis().fixed_columns::<2>(0);
        assert!((v * v.transpose() - p).amax() < 1e-12);
        // Fixing q1 removes it from the unknowns and from the null space.
        let mut free = all;
        free[0] = false;
        let a = obs.analyse(&jtj, &free, &cfg, 0.0);
        assert_eq!(
            (a.rank, a.unknowns, a.null_directions, a.null_dofs),
            (23, 24, 1, 0b110)
        );
    }

    #[test]
    fn an_unknown_no_marker_moves_is_split_off_and_the_fast_path_kept() {
        let cfg = SolverConfig::default();
        let all = [true; NQ];
        let m = SMatrix::<f64, NQ, NQ>::from_fn(|i, j| ((i * 5 + j * 11) as f64 * 0.29).cos());
        let mut jtj = m.transpose() * m + SMatrix::identity() * 1e-2;
        for k in 0..NQ {
            jtj[(14, k)] = 0.0;
            jtj[(k, 14)] = 0.0;
        }
        let mut obs = Observability::new();
        for pass in 0..3 {
            let a = obs.analyse(&jtj, &all, &cfg, 0.0);
            assert_eq!(
                (a.rank, a.unknowns, a.null_directions),
                (24, 25, 1),
                "{pass}"
            );
            assert_eq!(a.null_dofs, 1 << 14);
            assert_eq!(a.smallest_singular[0], 0.0);
            assert!(a.smallest_singular[1] > 0.0);
            assert!((obs.projector()[(14, 14)] - 1.0).abs() < 1e-12);
            assert!((obs.projector().trace() - 1.0).abs() < 1e-9);
            assert!((obs.null_basis()[(14, 0)] - 1.0).abs() < 1e-12);
            // After the first (full) analysis the warm start holds: the fast path.
            assert!(obs.basis_valid);
        }
    }

    #[test]
    fn a_kept_analysis_holds_while_markers_and_angles_stay() {
        let a = Analysis {
            rank: 20,
            ..Analysis::default()
        };
        let (visible, free) = ([true, false, true], [true; NQ]);
        let mut kept = Kept::new(3);
        let q = [0.1; NQ];
        assert_eq!(kept.get(&q, &visible, &free, 0.0), None);
        kept.keep(a, &q, &visible, &free, 0.0);
        // The pelvis translation does not matter, a small turn of a joint does not either.
        let mut moved = q;
        moved[15] += 0.5;
        moved[3] += 0.5 * KEEP_ANGLE_RAD;
        assert_eq!(kept.get(&moved, &visible, &free, 0.0), Some(a));
        moved[3] += KEEP_ANGLE_RAD;
        assert_eq!(
            kept.get(&moved, &visible, &free, 0.0),
            None,
            "a joint moved"
        );
        let mut dims = q;
        dims[DIMS_START] += 2.0 * KEEP_DIMS_M;
        assert_eq!(kept.get(&dims, &visible, &free, 0.0), None, "a dimension");
        assert_eq!(kept.get(&q, &[true; 3], &free, 0.0), None, "other markers");
        assert_eq!(kept.get(&q, &visible, &free, 1e-3), None, "other damping");
        // Bounded uses (one already made above).
        for _ in 1..KEEP_USES {
            assert_eq!(kept.get(&q, &visible, &free, 0.0), Some(a));
        }
        assert_eq!(kept.get(&q, &visible, &free, 0.0), None, "used up");
        kept.keep(a, &q, &visible, &free, 0.0);
        kept.forget();
        assert_eq!(kept.get(&q, &visible, &free, 0.0), None, "forgotten");
    }

    #[test]
    fn a_weak_direction_the_warm_start_misses_is_found() {
        // Diagonal: inverse iteration from the basis of the four smallest axes stays in their
        // span exactly, converges at once, and would report them. The new weakest axis (q11,
        // σ = 0.5, another occlusion pattern's) must come out all the same.
        let cfg = SolverConfig::default();
        let all = [true; NQ];
        let before =
            SMatrix::<f64, NQ, NQ>::from_diagonal(&SVector::from_fn(|i, _| (1 + i) as f64));
        let mut obs = Observability::new();
        obs.analyse(&before, &all, &cfg, 0.0);
        assert!(obs.basis_valid);
        let mut after = before;
        after[(10, 10)] = 0.25;
        let a = obs.analyse(&after, &all, &cfg, 0.0);
        let expected = [0.5, 1.0, 2f64.sqrt()];
        for k in 0..N_SINGULAR {
            assert!(
                (a.smallest_singular[k] - expected[k]).abs() < 1e-9,
                "{:?}",
                a.smallest_singular
            );
        }
        // And on the unchanged matrix the fast path, certified, reports the same.
        let again = obs.analyse(&after, &all, &cfg, 0.0);
        for k in 0..N_SINGULAR {
            assert!((again.smallest_singular[k] - expected[k]).abs() < 1e-6);
        }
    }

    #[test]
    fn warm_started_fast_path_matches_the_full_spectrum() {
        let cfg = SolverConfig::default();
        let all = [true; NQ];
        let spd = |e: f64| {
            let m =
                SMatrix::<f64, NQ, NQ>::from_fn(|i, j| ((i * 7 + j * 3) as f64 * 0.37 + e).sin());
            m.transpose() * m + SMatrix::identity() * 1e-3
        };
        let mut obs = Observability::new();
        obs.analyse(&spd(0.0), &all, &cfg, 0.0); // full path, sets the warm start
        assert!(obs.basis_valid);
        for step in 1..5 {
            let h = spd(1e-3 * step as f64);
            let a = obs.analyse(&h, &all, &cfg, 0.0);
            assert!(obs.basis_valid, "warm start kept");
            let mut eig: Vec<f64> = h.symmetric_eigenvalues().iter().copied().collect();
            eig.sort_by(f64::total_cmp);
            for k in 0..N_SINGULAR {
                let exact = eig[k].sqrt();
                assert!(
                    (a.smallest_singular[k] - exact).abs() <= 1e-3 * exact,
                    "{k}: {} vs {exact}",
                    a.smallest_singular[k]
                );
            }
            assert_eq!((a.rank, a.null_directions), (25, 0));
        }
    }
}
