//! Observability of a frame: the numerical rank of the marker Jacobian J over the estimated
//! unknowns, its smallest singular values and the directions of q it does not see.
//!
//! Works on the normal matrix JᵀJ (25 × 25, σ(J)² are its eigenvalues). Unknowns that are not
//! estimated (calibrated body dimensions) are split off by replacing their rows and columns with
//! a large multiple of the identity, so the remaining spectrum is exactly that of the estimated
//! block. The eigenvalues are computed every frame; the eigenvectors only when some direction is
//! unobserved. Allocation-free (fixed-size nalgebra matrices).

use nalgebra::{SMatrix, SymmetricEigen};

use bip_model::NQ;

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
}

/// Workspace of the analysis; keeps the projector onto the unobserved directions of the last
/// analysis.
#[derive(Clone, Debug)]
pub struct Observability {
    scratch: SMatrix<f64, NQ, NQ>,
    projector: SMatrix<f64, NQ, NQ>,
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
        }
    }

    /// Orthogonal projector (Σ v vᵀ) onto the unobserved directions of the last analysis;
    /// zero when every direction was observed.
    pub fn projector(&self) -> &SMatrix<f64, NQ, NQ> {
        &self.projector
    }

    /// Analyses the symmetric normal matrix `jtj` (full or lower triangle) over the unknowns
    /// marked in `free`.
    pub fn analyse(
        &mut self,
        jtj: &SMatrix<f64, NQ, NQ>,
        free: &[bool; NQ],
        cfg: &SolverConfig,
    ) -> Analysis {
        self.projector.fill(0.0);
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
        let mut eig: [f64; NQ] = self.scratch.symmetric_eigenvalues().into();
        eig.sort_unstable_by(f64::total_cmp);
        let sigma = |k: usize| eig[k].max(0.0).sqrt();
        let sigma_max = sigma(unknowns - 1);
        let rank_floor = cfg.rank_tolerance * sigma_max;
        let null_floor = cfg.observability_threshold.max(rank_floor);
        for (k, s) in out.smallest_singular.iter_mut().enumerate().take(unknowns) {
            *s = sigma(k);
        }
        out.rank = (0..unknowns).filter(|&k| sigma(k) > rank_floor).count() as u32;
        out.null_directions = (0..unknowns).filter(|&k| sigma(k) < null_floor).count() as u32;
        if out.null_directions == 0 {
            return out;
        }
        let Some(decomposition) = SymmetricEigen::try_new(self.scratch, f64::EPSILON, 10_000)
        else {
            return out;
        };
        for k in 0..NQ {
            if decomposition.eigenvalues[k].max(0.0).sqrt() >= null_floor {
                continue;
            }
            let v = decomposition.eigenvectors.column(k);
            self.projector += v * v.transpose();
            for i in 0..NQ {
                if free[i] && v[i].abs() >= cfg.null_component_threshold {
                    out.null_dofs |= 1 << i;
                }
            }
        }
        out
    }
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
        let a = obs.analyse(&jtj, &all, &cfg);
        assert_eq!((a.rank, a.unknowns, a.null_directions), (23, 25, 2));
        assert_eq!(a.null_dofs, 0b111);
        assert!(a.smallest_singular[0] < 1e-7 && a.smallest_singular[1] < 1e-7);
        assert!((a.smallest_singular[2] - 1.0).abs() < 1e-12);
        let p = obs.projector();
        assert!((p[(0, 0)] - 1.0).abs() < 1e-12 && (p[(1, 2)] + 0.5).abs() < 1e-12);
        // Fixing q1 removes it from the unknowns and from the null space.
        let mut free = all;
        free[0] = false;
        let a = obs.analyse(&jtj, &free, &cfg);
        assert_eq!(
            (a.rank, a.unknowns, a.null_directions, a.null_dofs),
            (23, 24, 1, 0b110)
        );
    }
}
