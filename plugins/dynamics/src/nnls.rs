//! Non-negative least squares with a small Tikhonov term: minimise ½|b − Cx|² + ½ε|x|² subject
//! to x ≥ 0 (some variables may be held at zero), for a matrix C of [`ROWS`] rows and at most `N`
//! columns, and ε > 0. In normal-equation form this is ½ xᵀHx − gᵀx with H = CᵀC + εI, g = Cᵀb.
//!
//! This is Lawson and Hanson's active-set method (Solving Least Squares Problems, 1974, ch. 23):
//! starting from x = 0, it frees the variable with the largest gradient component, solves the
//! unconstrained problem on the free (positive) set, and when that solution leaves the orthant
//! it steps back to the boundary and drops the variables that reached zero.
//!
//! The free set may grow past the six rows (the smallest-force distribution of a double-support
//! wrench spreads over most of the 32 pyramid edges), so the problem on the set is solved in the
//! row space, never in the set's n × n normal equations: with C_S the free columns,
//! `(C_SᵀC_S + εI)⁻¹ C_Sᵀ b = C_Sᵀ (C_S C_Sᵀ + εI)⁻¹ b`, a 6 × 6 Cholesky whatever the set's
//! size (ε > 0 keeps it definite when the set spans fewer than six directions). The 6 × 6 matrix
//! gains one rank-one term when a variable is freed and is rebuilt when variables are dropped;
//! the gradient is `Cᵀ(b − Cx) − εx`. Everything is in fixed-size arrays: `solve` allocates
//! nothing.

/// Rows of C (a wrench: force and moment).
pub const ROWS: usize = 6;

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
    /// `C_S C_Sᵀ + εI` of the free set, and its lower Cholesky factor.
    m: [[f64; ROWS]; ROWS],
    chol: [[f64; ROWS]; ROWS],
    /// The solution on the free set (compact indices).
    z: [f64; N],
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
            m: [[0.0; ROWS]; ROWS],
            chol: [[0.0; ROWS]; ROWS],
            z: [0.0; N],
        }
    }

    /// Solves for the variables with `allowed[i]` (the others are 0), column `i` of C being
    /// `c[i]`, and leaves the solution in `x`. `eps` must be positive.
    pub fn solve(
        &mut self,
        c: &[[f64; ROWS]; N],
        b: &[f64; ROWS],
        eps: f64,
        allowed: &[bool; N],
        x: &mut [f64; N],
    ) -> NnlsInfo {
        x.fill(0.0);
        self.n_set = 0;
        self.rebuild(c, eps);
        let scale = (0..N)
            .filter(|&i| allowed[i])
            .fold(0.0f64, |m, i| m.max(dot(&c[i], b).abs()))
            .max(f64::MIN_POSITIVE);
        let tol = 1e-11 * scale;
        let mut info = NnlsInfo::default();
        let max_iterations = 3 * N + 10;
        loop {
            // Residual r = b − Cx, then the best gradient component cᵢᵀr − εxᵢ off the set
            // (variables off the set are at zero).
            let mut r = *b;
            for &i in &self.set[..self.n_set] {
                for (rk, ck) in r.iter_mut().zip(&c[i]) {
                    *rk -= ck * x[i];
                }
            }
            let mut best: Option<(usize, f64)> = None;
            for i in (0..N).filter(|&i| allowed[i] && x[i] == 0.0) {
                let w = dot(&c[i], &r);
                if w > tol && best.is_none_or(|(_, bw)| w > bw) && !self.in_set(i) {
                    best = Some((i, w));
                }
            }
            let Some((j, _)) = best else {
                info.converged = true;
                break;
            };
            if info.iterations == max_iterations {
                break;
            }
            info.iterations += 1;
            self.set[self.n_set] = j;
            self.n_set += 1;
            add_outer(&mut self.m, &c[j]);
            loop {
                if !self.solve_on_set(c, b) {
                    // Not definite (ε too small for the input): drop the newcomer and stop.
                    self.n_set -= 1;
                    self.rebuild(c, eps);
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
                    }
                }
                self.n_set = kept;
                self.rebuild(c, eps);
                if kept == 0 {
                    break;
                }
            }
        }
        self.finish(x, info)
    }

    fn in_set(&self, i: usize) -> bool {
        self.set[..self.n_set].contains(&i)
    }

    fn finish(&self, x: &[f64; N], mut info: NnlsInfo) -> NnlsInfo {
        info.positive = x.iter().filter(|&&v| v > 0.0).count();
        info
    }

    /// `m = C_S C_Sᵀ + εI` of the current set.
    fn rebuild(&mut self, c: &[[f64; ROWS]; N], eps: f64) {
        self.m = [[0.0; ROWS]; ROWS];
        for (k, row) in self.m.iter_mut().enumerate() {
            row[k] = eps;
        }
        for &i in &self.set[..self.n_set] {
            add_outer(&mut self.m, &c[i]);
        }
    }

    /// z = C_Sᵀ (C_S C_Sᵀ + εI)⁻¹ b on the current set; false if a pivot is not positive.
    fn solve_on_set(&mut self, c: &[[f64; ROWS]; N], b: &[f64; ROWS]) -> bool {
        let l = &mut self.chol;
        for a in 0..ROWS {
            for k in 0..=a {
                let mut s = self.m[a][k];
                for p in 0..k {
                    s -= l[a][p] * l[k][p];
                }
                if a == k {
                    if !(s > 0.0) {
                        return false;
                    }
                    l[a][a] = s.sqrt();
                } else {
                    l[a][k] = s / l[k][k];
                }
            }
        }
        let mut y = *b;
        for a in 0..ROWS {
            for p in 0..a {
                y[a] -= l[a][p] * y[p];
            }
            y[a] /= l[a][a];
        }
        for a in (0..ROWS).rev() {
            for p in a + 1..ROWS {
                y[a] -= l[p][a] * y[p];
            }
            y[a] /= l[a][a];
        }
        for a in 0..self.n_set {
            self.z[a] = dot(&c[self.set[a]], &y);
        }
        true
    }
}

fn dot(a: &[f64; ROWS], b: &[f64; ROWS]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `m += v vᵀ` (both triangles).
fn add_outer(m: &mut [[f64; ROWS]; ROWS], v: &[f64; ROWS]) {
    for a in 0..ROWS {
        for k in 0..ROWS {
            m[a][k] += v[a] * v[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A random 6 × 12 C (rank 6, like a contact problem), a b (inside the cone of the columns
    /// when `inside`, where the smallest solution is dense) and the normal equations.
    fn problem(
        rng: &mut impl Rng,
        inside: bool,
    ) -> ([[f64; ROWS]; 12], [f64; ROWS], [[f64; 12]; 12], [f64; 12]) {
        let c: [[f64; ROWS]; 12] =
            std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
        let mut b: [f64; ROWS] = std::array::from_fn(|_| rng.random_range(-100.0..100.0));
        if inside {
            b = [0.0; ROWS];
            for col in &c {
                let u = rng.random_range(0.0..10.0);
                for (bk, ck) in b.iter_mut().zip(col) {
                    *bk += u * ck;
                }
            }
        }
        let h = std::array::from_fn(|i| {
            std::array::from_fn(|k| dot(&c[i], &c[k]) + if i == k { EPS } else { 0.0 })
        });
        let g = std::array::from_fn(|i| dot(&c[i], &b));
        (c, b, h, g)
    }

    const EPS: f64 = 1e-6;

    #[test]
    fn solutions_satisfy_the_optimality_conditions() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut solver = Nnls::<12>::new();
        let mut largest_set = 0;
        for case in 0..500 {
            let (c, b, h, g) = problem(&mut rng, case % 2 == 1);
            let allowed: [bool; 12] = std::array::from_fn(|i| case % 3 != 0 || i % 4 != 0);
            let mut x = [1.0; 12];
            let info = solver.solve(&c, &b, EPS, &allowed, &mut x);
            assert!(info.converged, "case {case}: {info:?}");
            largest_set = largest_set.max(info.positive);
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
        // Some solutions have more positive variables than rows: the row-space solve is used
        // past six.
        assert!(largest_set > ROWS, "{largest_set}");
    }
}
