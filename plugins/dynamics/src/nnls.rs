//! Non-negative least squares with a small Tikhonov term: minimise ½|b − Cx|² + ½ε|x|² subject
//! to x ≥ 0 (some variables may be held at zero), for a matrix C of [`ROWS`] rows and at most `N`
//! columns, and ε > 0. In normal-equation form this is ½ xᵀHx − gᵀx with H = CᵀC + εI, g = Cᵀb.
//!
//! It is solved in its dual, which has only six unknowns whatever the number of columns: with
//! x(u) = max(0, Cᵀu), the dual function
//!
//! `D(u) = uᵀb − ½ε|u|² − ½ Σᵢ max(0, cᵢᵀu)²`
//!
//! is strongly concave and piecewise quadratic, its maximiser u* gives the solution x(u*), and
//! its gradient is `b − εu − C x(u)` (the primal residual minus εu). A semismooth Newton method
//! maximises it: each step solves `(εI + C_A C_Aᵀ) Δ = ∇D` (A: the columns with cᵢᵀu > 0), one
//! 6 × 6 Cholesky, with a backtracking line search, from the answer with every column active;
//! on a piecewise quadratic it ends when the active set stops changing, usually in a few steps. (Lawson and Hanson's primal active-set
//! method, used before, frees one variable per step: in double support the smallest-force
//! distribution spreads over most of the 32 pyramid edges, so it took 30 and more.) At the
//! answer, `x ≥ 0` and complementarity hold exactly by construction, and the primal gradient
//! `cᵢᵀ(b − Cx) − εxᵢ` equals `cᵢᵀ∇D` on the positive variables and is at most that on the
//! others: the stopping test `|∇D| ≤ 1e-10 |b|` is the optimality test (or a full Newton step
//! that leaves the active set unchanged, which is exact on a piecewise quadratic). Everything is
//! in fixed-size arrays: `solve` allocates nothing.

/// Rows of C (a wrench: force and moment).
pub const ROWS: usize = 6;

/// Newton steps at most.
const MAX_ITERATIONS: usize = 60;

/// Facts about one solve.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NnlsInfo {
    /// Newton steps taken.
    pub iterations: usize,
    /// Variables positive at the solution.
    pub positive: usize,
    /// False when the iteration limit stopped it (the last iterate is feasible).
    pub converged: bool,
}

/// Workspace of the solver for up to `N` variables.
#[derive(Clone, Debug, Default)]
pub struct Nnls<const N: usize>;

impl<const N: usize> Nnls<N> {
    pub fn new() -> Self {
        Self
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
        let tol = 1e-10 * norm(b).max(f64::MIN_POSITIVE);
        // Start from every allowed column active: u = (εI + C Cᵀ)⁻¹ b, the unconstrained
        // least-squares answer (from u = 0 the first step would be b/ε, far out).
        let mut u =
            cholesky_solve(&normal_matrix(c, eps, |i| allowed[i]), b).unwrap_or([0.0; ROWS]);
        let mut info = NnlsInfo::default();
        let mut value = dual(c, b, eps, allowed, &u, x);
        loop {
            let grad = gradient(c, b, eps, allowed, &u, x);
            if norm(&grad) <= tol {
                info.converged = true;
                break;
            }
            if info.iterations == MAX_ITERATIONS {
                break;
            }
            info.iterations += 1;
            // Newton direction on the active columns (x > 0 there).
            let Some(step) = cholesky_solve(&normal_matrix(c, eps, |i| x[i] > 0.0), &grad) else {
                break; // not definite: ε too small for the input
            };
            // Backtracking (Armijo) on the concave dual.
            let was_active: [bool; N] = std::array::from_fn(|i| x[i] > 0.0);
            let slope = dot(&grad, &step);
            let mut t = 1.0;
            let trial = loop {
                let mut v = u;
                for (vk, sk) in v.iter_mut().zip(&step) {
                    *vk += t * sk;
                }
                let d = dual(c, b, eps, allowed, &v, x);
                if d >= value + 1e-4 * t * slope || t < 1e-10 {
                    value = d;
                    break v;
                }
                t *= 0.5;
            };
            u = trial;
            // A full step on an unchanged active set lands on the maximiser of that quadratic
            // piece, which is D's: done (to rounding, which may keep |∇D| above `tol` when
            // b is far outside the cone of the columns and u is large).
            if t == 1.0 && (0..N).all(|i| (x[i] > 0.0) == was_active[i]) {
                info.converged = true;
                break;
            }
        }
        dual(c, b, eps, allowed, &u, x); // x = x(u)
        info.positive = x.iter().filter(|&&v| v > 0.0).count();
        info
    }
}

/// D(u), leaving x(u) in `x`.
fn dual<const N: usize>(
    c: &[[f64; ROWS]; N],
    b: &[f64; ROWS],
    eps: f64,
    allowed: &[bool; N],
    u: &[f64; ROWS],
    x: &mut [f64; N],
) -> f64 {
    let mut d = dot(u, b) - 0.5 * eps * dot(u, u);
    for i in 0..N {
        x[i] = if allowed[i] {
            dot(&c[i], u).max(0.0)
        } else {
            0.0
        };
        d -= 0.5 * x[i] * x[i];
    }
    d
}

/// ∇D(u) = b − εu − C x(u), for the `x` of [`dual`] at the same `u`.
fn gradient<const N: usize>(
    c: &[[f64; ROWS]; N],
    b: &[f64; ROWS],
    eps: f64,
    allowed: &[bool; N],
    u: &[f64; ROWS],
    x: &[f64; N],
) -> [f64; ROWS] {
    let mut g: [f64; ROWS] = std::array::from_fn(|k| b[k] - eps * u[k]);
    for i in (0..N).filter(|&i| allowed[i] && x[i] > 0.0) {
        for (gk, ck) in g.iter_mut().zip(&c[i]) {
            *gk -= ck * x[i];
        }
    }
    g
}

/// `εI + Σ cᵢcᵢᵀ` over the columns `i` with `take(i)`.
fn normal_matrix<const N: usize>(
    c: &[[f64; ROWS]; N],
    eps: f64,
    take: impl Fn(usize) -> bool,
) -> [[f64; ROWS]; ROWS] {
    let mut m = [[0.0; ROWS]; ROWS];
    for (k, row) in m.iter_mut().enumerate() {
        row[k] = eps;
    }
    for i in (0..N).filter(|&i| take(i)) {
        for a in 0..ROWS {
            for k in 0..ROWS {
                m[a][k] += c[i][a] * c[i][k];
            }
        }
    }
    m
}

/// Solves `m z = r` for a symmetric `m` by Cholesky; `None` if a pivot is not positive.
fn cholesky_solve(m: &[[f64; ROWS]; ROWS], r: &[f64; ROWS]) -> Option<[f64; ROWS]> {
    let mut l = [[0.0; ROWS]; ROWS];
    for a in 0..ROWS {
        for k in 0..=a {
            let s = m[a][k] - dot_k(&l[a], &l[k], k);
            if a == k {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[a][a] = s.sqrt();
            } else {
                l[a][k] = s / l[k][k];
            }
        }
    }
    let mut z = *r;
    for a in 0..ROWS {
        for p in 0..a {
            z[a] -= l[a][p] * z[p];
        }
        z[a] /= l[a][a];
    }
    for a in (0..ROWS).rev() {
        for p in a + 1..ROWS {
            z[a] -= l[p][a] * z[p];
        }
        z[a] /= l[a][a];
    }
    Some(z)
}

fn dot(a: &[f64; ROWS], b: &[f64; ROWS]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The dot product of the first `k` entries.
fn dot_k(a: &[f64; ROWS], b: &[f64; ROWS], k: usize) -> f64 {
    a[..k].iter().zip(&b[..k]).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64; ROWS]) -> f64 {
    dot(a, a).sqrt()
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
        // Some solutions have more positive variables than C has rows (double support's case).
        assert!(largest_set > ROWS, "{largest_set}");
    }
}
