//! Rank of the tag Jacobian J (and so of the approximated Hessian JᵀJ) with some markers
//! hidden, and the directions of q it no longer sees, from an SVD of J itself.
//!
//! The solver's per-frame analysis works on JᵀJ, whose eigenvalues are σ(J)²: in floating point
//! (and in Scilab's `rank`, `λ > n·ε·λmax`) its rank drops as soon as `σ/σmax < √(n·ε) ≈ 7·10⁻⁸`,
//! while an exact (structural) loss gives `σ/σmax ≈ 10⁻¹⁶`. We count three ranks: exact,
//! Scilab-like on JᵀJ, and "well conditioned" (`σ/σmax > 10⁻³`).

use bip_model::{BodyPoint, DIMS_START, Data, Model, NQ, Q};
use nalgebra::{DMatrix, Point3};
use serde::Serialize;

/// Below this σ/σmax a singular value is an exact zero (rounding noise is ~1e-15).
pub const EXACT_TOL: f64 = 1e-9;
/// Scilab's `rank(JᵀJ)` tolerance expressed on σ(J): √(25·ε).
pub const SCILAB_TOL: f64 = 7.45e-8;
/// Below this σ/σmax a direction is "near singular" (condition number above 1000).
pub const NEAR_TOL: f64 = 1e-3;
/// A q entry takes part in a null direction when its component exceeds this.
const NULL_COMPONENT: f64 = 0.25;

/// Singular structure of J at one posture with some markers hidden.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spectrum {
    /// Singular values of J, descending (J has rank ≤ 25).
    pub singular: Vec<f64>,
    /// Number of σ with σ/σmax > [`EXACT_TOL`].
    pub rank: usize,
    /// Exact rank of the 21 pose columns of J (q1..q21): what a solver with calibrated body
    /// dimensions sees.
    pub rank_pose: usize,
    /// Number of σ with σ/σmax > [`SCILAB_TOL`] (what a rank of JᵀJ in floating point reports).
    pub rank_scilab: usize,
    /// Number of σ with σ/σmax > [`NEAR_TOL`].
    pub rank_well_conditioned: usize,
    /// Bit i set: q_{i+1} takes part in a direction with σ/σmax ≤ [`NEAR_TOL`].
    pub weak_dofs: u32,
}

impl Spectrum {
    /// σmin/σmax.
    pub fn inverse_condition(&self) -> f64 {
        match (self.singular.first(), self.singular.last()) {
            (Some(&max), Some(&min)) if max > 0.0 => min / max,
            _ => 0.0,
        }
    }
}

/// Analyses J of the `visible` points at posture `q` (`data` is overwritten by FK).
pub fn spectrum(
    model: &Model,
    data: &mut Data,
    q: &Q,
    points: &[BodyPoint],
    visible: &[bool],
) -> Spectrum {
    model.forward_kinematics(data, q);
    let mut pos = vec![Point3::origin(); points.len()];
    let mut jac = vec![[0.0; NQ]; 3 * points.len()];
    model.points_jacobian(data, q, points, &mut pos, &mut jac);
    let rows: Vec<&[f64; NQ]> = jac
        .chunks(3)
        .zip(visible)
        .filter(|(_, v)| **v)
        .flat_map(|(r, _)| r.iter())
        .collect();
    // Pad to at least 25 rows so the SVD returns all 25 right singular vectors.
    let m = rows.len().max(NQ);
    let j = DMatrix::from_fn(m, NQ, |r, c| rows.get(r).map_or(0.0, |row| row[c]));
    // The pose block alone (body dimensions known, as after a calibration).
    let pose = j.columns(0, DIMS_START).into_owned();
    let pose_singular = pose.singular_values();
    let pose_max = pose_singular.max().max(f64::MIN_POSITIVE);
    let rank_pose = pose_singular
        .iter()
        .filter(|&&s| s / pose_max > EXACT_TOL)
        .count();
    let svd = j.svd(false, true);
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let singular: Vec<f64> = order.iter().map(|&k| svd.singular_values[k]).collect();
    let max = singular
        .first()
        .copied()
        .unwrap_or(0.0)
        .max(f64::MIN_POSITIVE);
    let count = |tol: f64| singular.iter().filter(|&&s| s / max > tol).count();
    let mut weak_dofs = 0u32;
    if let Some(v_t) = &svd.v_t {
        for &k in &order {
            if svd.singular_values[k] / max <= NEAR_TOL {
                for i in 0..NQ {
                    if v_t[(k, i)].abs() > NULL_COMPONENT {
                        weak_dofs |= 1 << i;
                    }
                }
            }
        }
    }
    Spectrum {
        rank_pose,
        rank: count(EXACT_TOL),
        rank_scilab: count(SCILAB_TOL),
        rank_well_conditioned: count(NEAR_TOL),
        singular,
        weak_dofs,
    }
}

/// Names (`q4_r_hip_sagittal`, …) of the q entries set in `bits`.
pub fn dof_names(model: &Model, bits: u32) -> Vec<String> {
    (0..NQ)
        .filter(|i| bits & (1 << i) != 0)
        .map(|i| model.q_name(i).to_string())
        .collect()
}
