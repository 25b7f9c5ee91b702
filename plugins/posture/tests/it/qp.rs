//! The box QP solver against the `clarabel` interior-point solver on random convex problems.

use bip_posture::qp::BoxQp;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use nalgebra::{DMatrix, SMatrix, SVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Problem<const N: usize> {
    h: SMatrix<f64, N, N>,
    g: SVector<f64, N>,
    lo: SVector<f64, N>,
    hi: SVector<f64, N>,
}

/// A random convex problem: H = AᵀA (+ εI when `definite`), some bounds infinite, some fixed.
/// Semidefinite problems keep g in the range of H or every bound finite, so they are bounded.
fn random_problem<const N: usize>(rng: &mut ChaCha8Rng, definite: bool) -> Problem<N> {
    let rows = if definite {
        N + rng.random_range(0..5)
    } else {
        rng.random_range(1..N.max(2))
    };
    let a = DMatrix::<f64>::from_fn(rows, N, |_, _| rng.random_range(-1.0..1.0));
    let ata = a.transpose() * &a;
    let mut h = SMatrix::<f64, N, N>::from_fn(|i, j| ata[(i, j)]);
    if definite {
        h += SMatrix::identity() * 1e-3;
    }
    let all_finite = !definite && rng.random_bool(0.5);
    let mut g = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-3.0..3.0));
    if !definite && !all_finite {
        g = h * g; // in the range of H: bounded below along the null space
    }
    let mut lo = SVector::<f64, N>::zeros();
    let mut hi = SVector::<f64, N>::zeros();
    for i in 0..N {
        let centre = rng.random_range(-1.0..1.0);
        let half = rng.random_range(0.05..1.5);
        lo[i] = if all_finite || rng.random_bool(0.7) {
            centre - half
        } else {
            f64::NEG_INFINITY
        };
        hi[i] = if all_finite || rng.random_bool(0.7) {
            centre + half
        } else {
            f64::INFINITY
        };
        if rng.random_bool(0.04) {
            lo[i] = centre;
            hi[i] = centre;
        }
    }
    Problem { h, g, lo, hi }
}

fn objective<const N: usize>(p: &Problem<N>, x: &SVector<f64, N>) -> f64 {
    0.5 * (x.transpose() * p.h * x)[0] + p.g.dot(x)
}

/// Largest violation of the optimality conditions of a box QP (projected gradient).
fn kkt_violation<const N: usize>(p: &Problem<N>, x: &SVector<f64, N>) -> f64 {
    let grad = p.h * x + p.g;
    let mut worst: f64 = 0.0;
    for i in 0..N {
        assert!(
            x[i] >= p.lo[i] && x[i] <= p.hi[i],
            "infeasible x[{i}] = {}",
            x[i]
        );
        let v = if p.lo[i] == p.hi[i] {
            0.0
        } else if x[i] == p.lo[i] {
            (-grad[i]).max(0.0)
        } else if x[i] == p.hi[i] {
            grad[i].max(0.0)
        } else {
            grad[i].abs()
        };
        worst = worst.max(v);
    }
    worst
}

fn clarabel_solution<const N: usize>(p: &Problem<N>) -> Vec<f64> {
    let pm: Vec<Vec<f64>> = (0..N)
        .map(|i| (0..N).map(|j| p.h[(i, j)]).collect())
        .collect();
    let pcsc = CscMatrix::from(&pm);
    let mut eq_rows = Vec::new();
    let mut eq_b = Vec::new();
    let mut ineq_rows = Vec::new();
    let mut ineq_b = Vec::new();
    let unit = |i: usize, s: f64| {
        (0..N)
            .map(|j| if j == i { s } else { 0.0 })
            .collect::<Vec<_>>()
    };
    for i in 0..N {
        if p.lo[i] == p.hi[i] {
            eq_rows.push(unit(i, 1.0));
            eq_b.push(p.lo[i]);
            continue;
        }
        if p.hi[i].is_finite() {
            ineq_rows.push(unit(i, 1.0));
            ineq_b.push(p.hi[i]);
        }
        if p.lo[i].is_finite() {
            ineq_rows.push(unit(i, -1.0));
            ineq_b.push(-p.lo[i]);
        }
    }
    let n_eq = eq_rows.len();
    let n_ineq = ineq_rows.len();
    let rows: Vec<Vec<f64>> = eq_rows.into_iter().chain(ineq_rows).collect();
    let b: Vec<f64> = eq_b.into_iter().chain(ineq_b).collect();
    let acsc = if rows.is_empty() {
        CscMatrix::new(0, N, vec![0; N + 1], vec![], vec![])
    } else {
        CscMatrix::from(&rows)
    };
    let mut cones = Vec::new();
    if n_eq > 0 {
        cones.push(ZeroConeT(n_eq));
    }
    if n_ineq > 0 {
        cones.push(NonnegativeConeT(n_ineq));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .max_iter(200)
        .build()
        .expect("valid settings");
    let q: Vec<f64> = p.g.iter().copied().collect();
    let mut solver =
        DefaultSolver::new(&pcsc, &q, &acsc, &b, &cones, settings).expect("valid problem");
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "clarabel: {:?}",
        solver.solution.status
    );
    solver.solution.x.clone()
}

fn compare_on_random_problems<const N: usize>(seed: u64, count: usize) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut qp = BoxQp::<N>::new();
    let mut with_active = 0;
    for k in 0..count {
        let definite = k % 3 != 0;
        let p = random_problem::<N>(&mut rng, definite);
        let mut x = SVector::<f64, N>::zeros();
        let info = qp
            .solve(&p.h, &p.g, &p.lo, &p.hi, &mut x)
            .unwrap_or_else(|e| panic!("problem {k}: {e}"));
        let reference = clarabel_solution(&p);
        let xr = SVector::<f64, N>::from_fn(|i, _| reference[i].clamp(p.lo[i], p.hi[i]));
        let (f, fr) = (objective(&p, &x), objective(&p, &xr));
        let scale = 1.0 + f.abs();
        assert!(
            kkt_violation(&p, &x) <= 1e-9 * (1.0 + p.g.amax()),
            "problem {k}: KKT {}",
            kkt_violation(&p, &x)
        );
        // Ours is exact up to rounding; clarabel is an interior point method, so it may only
        // be worse, and by no more than its tolerance.
        assert!(
            f <= fr + 1e-9 * scale,
            "problem {k} (N = {N}): ours {f}, clarabel {fr}"
        );
        assert!(
            fr - f <= 1e-7 * scale,
            "problem {k} (N = {N}): ours {f}, clarabel {fr}"
        );
        if definite {
            let dx = (x - xr).amax();
            assert!(dx <= 1e-7, "problem {k} (N = {N}): |x - x_clarabel| = {dx}");
        }
        if info.active > 0 {
            with_active += 1;
        }
    }
    with_active
}

#[test]
fn box_qp_matches_clarabel_on_random_problems() {
    let mut active = 0;
    active += compare_on_random_problems::<25>(1, 120);
    active += compare_on_random_problems::<21>(2, 50);
    active += compare_on_random_problems::<6>(3, 30);
    active += compare_on_random_problems::<1>(4, 10);
    assert!(
        active >= 150,
        "only {active} of 210 problems had an active bound"
    );
}
