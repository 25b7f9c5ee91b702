//! Non-negative least squares in normal-equation form: minimise ½ xᵀHx − gᵀx subject to x ≥ 0
//! (some variables may be held at zero), for H symmetric positive definite and at most `N`
//! variables.
//!
//! This is Lawson and Hanson's active-set method (Solving Least Squares Problems, 1974, ch. 23):
//! starting from x = 0, it frees the variable with the largest gradient component, solves the
//! unconstrained problem on the free (positive) set by Cholesky (freeing a variable appends one
//! row to the factor), and when that solution leaves the
//! orthant it steps back to the boundary and drops the variables that reached zero. For contact
//! forces the free set stays small (a wrench has six components), so each factorisation is tiny;
//! that is why it is used here rather than a general box-QP that factors every variable off its
//! bound. Everything is in fixed-size arrays: `solve` allocates nothing.

/// Facts about one solve.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NnlsInfo {
    /// Variables freed (outer iterations).
    pub iterations: usize,
    /// Variables positive at the solution.
    pub positive: usize,
    /// False when the iteration limit stopped it (the last iterate is feasible).
    pub converged: bool,
}

/// Workspace of the solver for up to `N` variables.
#[derive(Clone, Debug)]
pub struct Nnls<const N: usize> {
    /// Free variables, in the order they were freed; `set[..n_set]` is valid.
    set: [usize; N],
    n_set: usize,
    /// Lower Cholesky factor of H on the free set (compact indices, row-major); its first
    /// `factored` rows are valid (freeing a variable appends one row, O(n²)).
    chol: [[f64; N]; N],
    factored: usize,
    z: [f64; N],
    w: [f64; N],
}

impl<const N: usize> Default for Nnls<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Nnls<N> {
    pub fn new() -> Self {
        Self {
            set: [0; N],
            n_set: 0,
            chol: [[0.0; N]; N],
            factored: 0,
            z: [0.0; N],
            w: [0.0; N],
        }
    }

    /// Solves for the variables with `allowed[i]` (the others are 0) and leaves the solution in
    /// `x`. `h` must be symmetric positive definite on the allowed variables.
    pub fn solve(
        &mut self,
        h: &[[f64; N]; N],
        g: &[f64; N],
        allowed: &[bool; N],
        x: &mut [f64; N],
    ) -> NnlsInfo {
        x.fill(0.0);
        self.n_set = 0;
        self.factored = 0;
        let scale = g
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(f64::MIN_POSITIVE);
        let tol = 1e-12 * scale;
        let mut info = NnlsInfo::default();
        let max_iterations = 3 * N + 10;
        loop {
            // Gradient of −objective: w = g − Hx.
            for i in 0..N {
                self.w[i] = g[i] - (0..N).map(|k| h[i][k] * x[k]).sum::<f64>();
            }
            let candidate = (0..N)
                .filter(|&i| allowed[i] && !self.set[..self.n_set].contains(&i))
                .max_by(|&a, &b| self.w[a].total_cmp(&self.w[b]));
            let Some(j) = candidate.filter(|&j| self.w[j] > tol) else {
                info.converged = true;
                break;
            };
            if info.iterations == max_iterations {
                break;
            }
            info.iterations += 1;
            self.set[self.n_set] = j;
            self.n_set += 1;
            loop {
                if !self.solve_on_set(h, g) {
                    // H not positive definite on the set (degenerate input): drop the newcomer.
                    self.n_set -= 1;
                    self.factored = self.factored.min(self.n_set);
                    info.converged = false;
                    return self.finish(x, info);
                }
                if (0..self.n_set).all(|a| self.z[a] > 0.0) {
                    for a in 0..self.n_set {
                        x[self.set[a]] = self.z[a];
                    }
                    break;
                }
                // Step from x toward z until the first free variable reaches zero; drop it
                // (and any other that reached zero).
                let (mut alpha, mut blocking) = (f64::INFINITY, 0);
                for a in 0..self.n_set {
                    let (xi, zi) = (x[self.set[a]], self.z[a]);
                    if zi <= 0.0 {
                        let r = if xi - zi > 0.0 { xi / (xi - zi) } else { 0.0 };
                        if r < alpha {
                            (alpha, blocking) = (r, a);
                        }
                    }
                }
                let mut xmax = 0.0f64;
                for a in 0..self.n_set {
                    let i = self.set[a];
                    x[i] += alpha * (self.z[a] - x[i]);
                    xmax = xmax.max(x[i]);
                }
                let zero = 1e-13 * xmax;
                let mut kept = 0;
                for a in 0..self.n_set {
                    let i = self.set[a];
                    if a != blocking && x[i] > zero {
                        self.set[kept] = i;
                        kept += 1;
                    } else {
                        x[i] = 0.0;
                        // Rows from the first one dropped on must be factored again.
                        self.factored = self.factored.min(kept);
                    }
                }
                self.n_set = kept;
                if kept == 0 {
                    break;
                }
            }
        }
        self.finish(x, info)
    }

    fn finish(&self, x: &[f64; N], mut info: NnlsInfo) -> NnlsInfo {
        info.positive = x.iter().filter(|&&v| v > 0.0).count();
        info
    }

    /// z = H_SS⁻¹ g_S on the current set by Cholesky; false if a pivot is not positive.
    fn solve_on_set(&mut self, h: &[[f64; N]; N], g: &[f64; N]) -> bool {
        let n = self.n_set;
        for a in self.factored.min(n)..n {
            for b in 0..=a {
                let mut s = h[self.set[a]][self.set[b]];
                for k in 0..b {
                    s -= self.chol[a][k] * self.chol[b][k];
                }
                if a == b {
                    if !(s > 0.0) {
                        self.factored = a;
                        return false;
                    }
                    self.chol[a][a] = s.sqrt();
                } else {
                    self.chol[a][b] = s / self.chol[b][b];
                }
            }
        }
        self.factored = n;
        for a in 0..n {
            let mut s = g[self.set[a]];
            for k in 0..a {
                s -= self.chol[a][k] * self.z[k];
            }
            self.z[a] = s / self.chol[a][a];
        }
        for a in (0..n).rev() {
            let mut s = self.z[a];
            for k in a + 1..n {
                s -= self.chol[k][a] * self.z[k];
            }
            self.z[a] = s / self.chol[a][a];
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Random H = AᵀA + εI of a 6-row A (rank 6 + ε, like a contact problem) and a g.
    fn problem(rng: &mut impl Rng) -> ([[f64; 12]; 12], [f64; 12]) {
        let a: Vec<[f64; 12]> = (0..6)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
            .collect();
        let b: Vec<f64> = (0..6).map(|_| rng.random_range(-100.0..100.0)).collect();
        let mut h = [[0.0; 12]; 12];
        let mut g = [0.0; 12];
        for i in 0..12 {
            for k in 0..12 {
                h[i][k] = (0..6).map(|r| a[r][i] * a[r][k]).sum::<f64>()
                    + if i == k { 1e-6 } else { 0.0 };
            }
            g[i] = (0..6).map(|r| a[r][i] * b[r]).sum();
        }
        (h, g)
    }

    #[test]
    fn solutions_satisfy_the_optimality_conditions() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut solver = Nnls::<12>::new();
        for case in 0..500 {
            let (h, g) = problem(&mut rng);
            let allowed: [bool; 12] = std::array::from_fn(|i| case % 3 != 0 || i % 4 != 0);
            let mut x = [1.0; 12];
            let info = solver.solve(&h, &g, &allowed, &mut x);
            assert!(info.converged, "case {case}: {info:?}");
            let scale = g.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for i in 0..12 {
                let w = g[i] - (0..12).map(|k| h[i][k] * x[k]).sum::<f64>();
                assert!(x[i] >= 0.0);
                if !allowed[i] {
                    assert_eq!(x[i], 0.0);
                } else if x[i] > 0.0 {
                    assert!(
                        w.abs() < 1e-8 * scale,
                        "case {case}: free {i} has gradient {w}"
                    );
                } else {
                    assert!(
                        w < 1e-8 * scale,
                        "case {case}: {i} at zero with gradient {w}"
                    );
                }
            }
        }
    }
}
