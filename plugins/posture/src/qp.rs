//! A small dense convex quadratic program with box constraints:
//! minimise ½ xᵀHx + gᵀx subject to lo ≤ x ≤ hi (bounds may be infinite, lo = hi fixes a
//! variable), for at most a few dozen variables.
//!
//! This replaces the Fortran `qld` of the 2002 report. It is a primal active-set method: the
//! variables held at a bound form the working set; on the free ones it takes the Newton step
//! through a Cholesky factor of the free block of H, stops at the first bound met (which joins
//! the working set) and, once stationary on the free set, releases the bound whose multiplier
//! has the wrong sign. H only needs to be positive semidefinite: a free column that is (nearly)
//! dependent on the others is detected by its Cholesky pivot; if the gradient is not orthogonal
//! to the corresponding null direction, the method walks along that zero-curvature descent
//! direction to the next bound (or reports an unbounded problem).
//!
//! The factor is updated, not recomputed, as the working set changes while every pivot is
//! positive (the usual case): a bound met deletes the variable's row, the triangle restored by
//! Givens rotations; a bound released appends a row. Each costs O(n²) instead of the O(n³) of a
//! new factorisation; a solve that meets several bounds (a long step of a Gauss-Newton fit
//! through a flat valley) pays one factorisation, not one per bound.
//!
//! Everything lives in fixed-size arrays: `solve` allocates nothing.

use nalgebra::{SMatrix, SVector};

use crate::dot::dot;

/// What can go wrong in [`BoxQp::solve`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum QpError {
    #[error("bounds of variable {index} are inverted or NaN (lo = {lo}, hi = {hi})")]
    InvalidBounds { index: usize, lo: f64, hi: f64 },
    #[error("non-finite value in the {what} at index {index}")]
    NonFinite { what: &'static str, index: usize },
    #[error("the problem is unbounded below along a zero-curvature direction of variable {index}")]
    Unbounded { index: usize },
    #[error("no optimum after {iterations} active-set iterations")]
    MaxIterations { iterations: usize },
}

/// Facts about one solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct QpInfo {
    /// Active-set iterations (one Cholesky factorisation each).
    pub iterations: usize,
    /// Variables at a bound at the optimum (fixed variables included).
    pub active: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Free,
    Lower,
    Upper,
    Fixed,
}

/// Relative size under which a Cholesky pivot marks a dependent column.
const PIVOT_TOL: f64 = 1e-11;
/// Relative size of a gradient component that counts as zero.
const GRAD_TOL: f64 = 1e-12;

/// Workspace of the box-constrained QP solver for `N` variables.
#[derive(Clone, Debug)]
pub struct BoxQp<const N: usize> {
    state: [State; N],
    /// Free variables, in order; `free[..nfree]` is valid.
    free: [usize; N],
    nfree: usize,
    /// H restricted to the free variables (compact indices, row-major).
    block: [[f64; N]; N],
    /// Lower Cholesky factor of `block` (row-major).
    chol: [[f64; N]; N],
    /// 1 / the factor's diagonal, 0 at dependent positions (a product is faster than the
    /// division each entry of the factor would wait on).
    inv_diag: [f64; N],
    /// Compact free positions whose pivot vanished (column dependent on earlier ones).
    dependent: [bool; N],
    /// Largest diagonal entry of H over the free variables factored (pivot tolerance).
    diag_max: f64,
    step: SVector<f64, N>,
    rhs: SVector<f64, N>,
    grad: SVector<f64, N>,
    max_iterations: usize,
}

impl<const N: usize> Default for BoxQp<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> BoxQp<N> {
    pub fn new() -> Self {
        BoxQp {
            state: [State::Free; N],
            free: [0; N],
            nfree: 0,
            block: [[0.0; N]; N],
            chol: [[0.0; N]; N],
            inv_diag: [0.0; N],
            dependent: [false; N],
            diag_max: 0.0,
            step: SVector::zeros(),
            rhs: SVector::zeros(),
            grad: SVector::zeros(),
            max_iterations: 4 * N + 20,
        }
    }

    /// Solves the problem from the starting point `x` (projected onto the box first) and leaves
    /// the optimum in `x`. `h` must be symmetric (both triangles filled) positive
    /// semidefinite. On error `x` holds the last feasible iterate.
    pub fn solve(
        &mut self,
        h: &SMatrix<f64, N, N>,
        g: &SVector<f64, N>,
        lo: &SVector<f64, N>,
        hi: &SVector<f64, N>,
        x: &mut SVector<f64, N>,
    ) -> Result<QpInfo, QpError> {
        let scale = check_inputs(h, g, lo, hi)?;
        for i in 0..N {
            if !x[i].is_finite() {
                x[i] = 0.0;
            }
            x[i] = x[i].clamp(lo[i], hi[i]);
        }
        self.gradient(h, g, x);
        for i in 0..N {
            self.state[i] = if lo[i] == hi[i] {
                State::Fixed
            } else if x[i] == lo[i] && self.grad[i] > 0.0 {
                State::Lower
            } else if x[i] == hi[i] && self.grad[i] < 0.0 {
                State::Upper
            } else {
                State::Free
            };
        }
        let gtol = GRAD_TOL * scale;
        // `chol` is the factor of the free block in `free`'s order, every pivot positive: it
        // is then updated as variables leave or join the free set.
        let mut factored = false;
        // `grad` is the gradient at `x` (computed above, and after each full step).
        let mut grad_at_x = true;
        for iteration in 1..=self.max_iterations {
            if !factored {
                factored = self.factor_free(h);
            }
            if !grad_at_x {
                self.gradient(h, g, x);
            }
            // Newton step on the independent free variables.
            for a in 0..self.nfree {
                self.rhs[a] = -self.grad[self.free[a]];
            }
            self.solve_factored();
            self.step.fill(0.0);
            for a in 0..self.nfree {
                self.step[self.free[a]] = self.rhs[a];
            }
            if let Some(a) = self.block_along_step(lo, hi, x, 1.0) {
                grad_at_x = false;
                if factored {
                    self.remove_free(a);
                }
                continue;
            }
            // x + step is feasible: move there.
            *x += self.step;
            self.gradient(h, g, x);
            grad_at_x = true;
            if let Some(a) = self.inconsistent_dependent(gtol) {
                self.null_direction(h, a);
                grad_at_x = false;
                if self.block_along_step(lo, hi, x, f64::INFINITY).is_none() {
                    return Err(QpError::Unbounded {
                        index: self.free[a],
                    });
                }
                continue;
            }
            // Stationary on the free set: check the multipliers of the working set.
            let mut worst = None;
            let mut worst_violation = gtol;
            for i in 0..N {
                let violation = match self.state[i] {
                    State::Lower => -self.grad[i],
                    State::Upper => self.grad[i],
                    State::Free | State::Fixed => continue,
                };
                if violation > worst_violation {
                    worst_violation = violation;
                    worst = Some(i);
                }
            }
            match worst {
                Some(i) => {
                    self.state[i] = State::Free;
                    factored = factored && self.append_free(h, i);
                }
                None => {
                    let active = self.state.iter().filter(|s| **s != State::Free).count();
                    return Ok(QpInfo {
                        iterations: iteration,
                        active,
                    });
                }
            }
        }
        Err(QpError::MaxIterations {
            iterations: self.max_iterations,
        })
    }

    fn gradient(&mut self, h: &SMatrix<f64, N, N>, g: &SVector<f64, N>, x: &SVector<f64, N>) {
        h.mul_to(x, &mut self.grad);
        self.grad += g;
    }

    /// Cholesky factor of the free block, skipping dependent columns; true when there is none.
    fn factor_free(&mut self, h: &SMatrix<f64, N, N>) -> bool {
        self.nfree = 0;
        let mut diag_max: f64 = 0.0;
        for i in 0..N {
            if self.state[i] == State::Free {
                self.free[self.nfree] = i;
                self.nfree += 1;
                diag_max = diag_max.max(h[(i, i)].abs());
            }
        }
        let m = self.nfree;
        let hs = h.as_slice();
        for a in 0..m {
            let column = &hs[self.free[a] * N..(self.free[a] + 1) * N];
            for b in 0..=a {
                self.block[a][b] = column[self.free[b]];
            }
        }
        self.diag_max = diag_max;
        let tol = self.pivot_tolerance();
        for a in 0..m {
            let (done, rest) = self.chol.split_at_mut(a);
            let row = &mut rest[0];
            for b in 0..a {
                row[b] = (self.block[a][b] - dot(&row[..b], &done[b][..b])) * self.inv_diag[b];
            }
            let pivot = self.block[a][a] - dot(&row[..a], &row[..a]);
            if pivot > tol {
                self.dependent[a] = false;
                row[a] = pivot.sqrt();
                self.inv_diag[a] = 1.0 / row[a];
            } else {
                self.dependent[a] = true;
                row[..=a].fill(0.0);
                self.inv_diag[a] = 0.0;
            }
        }
        !self.dependent[..m].contains(&true)
    }

    fn pivot_tolerance(&self) -> f64 {
        PIVOT_TOL * self.diag_max.max(f64::MIN_POSITIVE)
    }

    /// Takes compact position `a` out of the factor: the rows below it move up, each with one
    /// entry right of its diagonal, which a rotation of columns (c, c + 1) zeroes (L Lᵀ is
    /// unchanged by rotations of L's columns).
    fn remove_free(&mut self, a: usize) {
        let m = self.nfree;
        for r in a..m - 1 {
            self.free[r] = self.free[r + 1];
            self.chol[r] = self.chol[r + 1];
        }
        for c in a..m - 1 {
            let (x, y) = (self.chol[c][c], self.chol[c][c + 1]);
            // (Entries of a Cholesky factor: no overflow for `hypot` to guard against.)
            let r = (x * x + y * y).sqrt();
            let (cos, sin) = (x / r, y / r);
            for row in &mut self.chol[c..m - 1] {
                let (u, v) = (row[c], row[c + 1]);
                row[c] = cos * u + sin * v;
                row[c + 1] = cos * v - sin * u;
            }
            self.inv_diag[c] = 1.0 / r;
        }
        self.nfree = m - 1;
    }

    /// Appends free variable `i` to the factor (a new last row); false, and the factor left
    /// as it was, when its pivot vanishes (the next iteration factors the free block anew).
    fn append_free(&mut self, h: &SMatrix<f64, N, N>, i: usize) -> bool {
        let m = self.nfree;
        let column = &h.as_slice()[i * N..(i + 1) * N];
        self.diag_max = self.diag_max.max(column[i].abs());
        let tol = self.pivot_tolerance();
        let (done, rest) = self.chol.split_at_mut(m);
        let row = &mut rest[0];
        for b in 0..m {
            row[b] = (column[self.free[b]] - dot(&row[..b], &done[b][..b])) * self.inv_diag[b];
        }
        let pivot = column[i] - dot(&row[..m], &row[..m]);
        if pivot <= tol {
            return false;
        }
        row[m] = pivot.sqrt();
        self.inv_diag[m] = 1.0 / row[m];
        self.free[m] = i;
        self.dependent[m] = false;
        self.nfree = m + 1;
        true
    }

    /// Solves (L Lᵀ) z = rhs in place on the independent compact positions; zero elsewhere.
    fn solve_factored(&mut self) {
        let n = self.nfree;
        let z = self.rhs.as_mut_slice();
        // A dependent position's inverse pivot is 0: its unknown comes out 0.
        for a in 0..n {
            z[a] = (z[a] - dot(&self.chol[a][..a], &z[..a])) * self.inv_diag[a];
        }
        // Lᵀ by rows of L: each unknown found is taken out of the ones above it at once (the
        // factor's rows are contiguous, its columns are not).
        for a in (0..n).rev() {
            z[a] *= self.inv_diag[a];
            let za = z[a];
            for (zb, l) in z[..a].iter_mut().zip(&self.chol[a][..a]) {
                *zb -= l * za;
            }
        }
    }

    /// A dependent free position whose gradient is not zero (after the Newton step).
    fn inconsistent_dependent(&self, gtol: f64) -> Option<usize> {
        let mut best = None;
        let mut best_abs = gtol;
        for a in 0..self.nfree {
            let v = self.grad[self.free[a]].abs();
            if self.dependent[a] && v > best_abs {
                best_abs = v;
                best = Some(a);
            }
        }
        best
    }

    /// Sets `step` to the zero-curvature descent direction of dependent compact position `a`.
    fn null_direction(&mut self, h: &SMatrix<f64, N, N>, a: usize) {
        let k = self.free[a];
        for b in 0..self.nfree {
            self.rhs[b] = h[(self.free[b], k)];
        }
        self.solve_factored();
        let sign = -self.grad[k].signum();
        self.step.fill(0.0);
        for b in 0..self.nfree {
            self.step[self.free[b]] = -sign * self.rhs[b];
        }
        self.step[k] = sign;
    }

    /// Moves x along `step` by at most `max_len`, stopping at the first bound met. Returns the
    /// compact position of the variable whose bound blocks before `max_len` (that bound joins
    /// the working set).
    fn block_along_step(
        &mut self,
        lo: &SVector<f64, N>,
        hi: &SVector<f64, N>,
        x: &mut SVector<f64, N>,
        max_len: f64,
    ) -> Option<usize> {
        let mut alpha = max_len;
        let mut blocking = None;
        for a in 0..self.nfree {
            let i = self.free[a];
            let d = self.step[i];
            let room = if d > 0.0 {
                hi[i] - x[i]
            } else if d < 0.0 {
                lo[i] - x[i]
            } else {
                continue;
            };
            let t = room / d;
            if t < alpha {
                alpha = t.max(0.0);
                blocking = Some((a, d > 0.0));
            }
        }
        let (blocked, upper) = blocking?;
        let i = self.free[blocked];
        for a in 0..self.nfree {
            let j = self.free[a];
            x[j] = (x[j] + alpha * self.step[j]).clamp(lo[j], hi[j]);
        }
        if upper {
            x[i] = hi[i];
            self.state[i] = State::Upper;
        } else {
            x[i] = lo[i];
            self.state[i] = State::Lower;
        }
        Some(blocked)
    }
}

/// Validates the data and returns the scale used by the relative tolerances.
fn check_inputs<const N: usize>(
    h: &SMatrix<f64, N, N>,
    g: &SVector<f64, N>,
    lo: &SVector<f64, N>,
    hi: &SVector<f64, N>,
) -> Result<f64, QpError> {
    let mut scale: f64 = 1.0;
    for i in 0..N {
        if !(lo[i] <= hi[i]) || lo[i] == f64::INFINITY || hi[i] == f64::NEG_INFINITY {
            return Err(QpError::InvalidBounds {
                index: i,
                lo: lo[i],
                hi: hi[i],
            });
        }
        if !g[i].is_finite() {
            return Err(QpError::NonFinite {
                what: "gradient",
                index: i,
            });
        }
        for j in 0..N {
            if !h[(i, j)].is_finite() {
                return Err(QpError::NonFinite {
                    what: "Hessian",
                    index: i * N + j,
                });
            }
        }
        scale = scale.max(h[(i, i)].abs()).max(g[i].abs());
    }
    Ok(scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unconstrained_minimum_of_a_diagonal_problem() {
        let h = SMatrix::<f64, 2, 2>::new(2.0, 0.0, 0.0, 4.0);
        let g = SVector::<f64, 2>::new(-2.0, 8.0);
        let inf = SVector::<f64, 2>::repeat(f64::INFINITY);
        let mut x = SVector::zeros();
        let info = BoxQp::<2>::new()
            .solve(&h, &g, &-inf, &inf, &mut x)
            .unwrap();
        assert!(
            (x[0] - 1.0).abs() < 1e-15 && (x[1] + 2.0).abs() < 1e-15,
            "{x}"
        );
        assert_eq!(info.active, 0);
    }

    #[test]
    fn active_bound_and_fixed_variable() {
        let h = SMatrix::<f64, 3, 3>::identity();
        let g = SVector::<f64, 3>::new(-5.0, 1.0, 3.0);
        let lo = SVector::<f64, 3>::new(-1.0, 0.5, 2.0);
        let hi = SVector::<f64, 3>::new(1.0, 1.0, 2.0);
        let mut x = SVector::zeros();
        let info = BoxQp::<3>::new().solve(&h, &g, &lo, &hi, &mut x).unwrap();
        assert_eq!(x, SVector::<f64, 3>::new(1.0, 0.5, 2.0));
        assert_eq!(info.active, 3);
    }

    #[test]
    fn singular_hessian_walks_to_the_bound() {
        // H = [1 1; 1 1] has the null direction (1, -1); g pushes along it.
        let h = SMatrix::<f64, 2, 2>::new(1.0, 1.0, 1.0, 1.0);
        let g = SVector::<f64, 2>::new(-1.0, 1.0);
        let lo = SVector::<f64, 2>::new(-3.0, -3.0);
        let hi = SVector::<f64, 2>::new(3.0, 3.0);
        let mut x = SVector::zeros();
        BoxQp::<2>::new().solve(&h, &g, &lo, &hi, &mut x).unwrap();
        // Optimum: x0 - x1 as large as possible with x0 + x1 = 0.
        assert!(
            (x[0] - 3.0).abs() < 1e-12 && (x[1] + 3.0).abs() < 1e-12,
            "{x}"
        );
    }

    #[test]
    fn unbounded_and_invalid_inputs_are_errors() {
        let h = SMatrix::<f64, 2, 2>::zeros();
        let g = SVector::<f64, 2>::new(1.0, 0.0);
        let inf = SVector::<f64, 2>::repeat(f64::INFINITY);
        let mut x = SVector::zeros();
        let mut qp = BoxQp::<2>::new();
        assert_eq!(
            qp.solve(&h, &g, &-inf, &inf, &mut x),
            Err(QpError::Unbounded { index: 0 })
        );
        let lo = SVector::<f64, 2>::new(1.0, 0.0);
        let hi = SVector::<f64, 2>::new(0.0, 1.0);
        assert!(matches!(
            qp.solve(&h, &g, &lo, &hi, &mut x),
            Err(QpError::InvalidBounds { index: 0, .. })
        ));
        let g = SVector::<f64, 2>::new(f64::NAN, 0.0);
        assert!(matches!(
            qp.solve(&h, &g, &-inf, &inf, &mut x),
            Err(QpError::NonFinite { .. })
        ));
    }
}
