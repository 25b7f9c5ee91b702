//! Dynamics figures (docs/performance.md, "Dynamics: inverse" and "Dynamics: simulation"): RNEA,
//! the mass matrix, forward dynamics, one frame of `dynamics inverse` (RNEA + contacts +
//! residual), the contact problem by our NNLS against clarabel (the workspace's interior-point QP
//! solver), one 1 ms step of the rapier simulation tracking a squat, and a seek in an hour of
//! simulated track (the sample shown at a time). RNEA, the inverse frame and the simulation step
//! are also timed in the thread's CPU time ("… (thread CPU)"), which other processes sharing the
//! cores disturb far less than the wall clock.
//!
//! `cargo bench -p bip_dynamics --no-default-features --bench dynamics`

use std::hint::black_box;

use bip_dynamics::InverseDynamics;
use bip_dynamics::contact::{ContactConfig, ContactSolver, FrameDynamics, N_EDGES};
use bip_dynamics::nnls::Nnls;
use bip_dynamics::rnea::NV;
use bip_dynamics::sim::{Assist, SimConfig, Simulation};
use bip_dynamics::track::{SAMPLE_INTERVAL_S, SimTrack, TrackSample};
use bip_model::{Model, Q, standing};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};
use cpu_time::ThreadTime;
use criterion::{Bencher, Criterion, criterion_group, criterion_main};
use nalgebra::SMatrix;

/// The squat of the integration tests.
#[path = "../tests/it/motion.rs"]
mod motion;

/// A walking-like state: knees and hips bent, joints moving, the pelvis accelerating.
fn state() -> (Q, [f64; NV], [f64; NV]) {
    let mut q = standing();
    let mut qd = [0.0; NV];
    let mut qdd = [0.0; NV];
    for i in 0..15 {
        q[i] = 0.1 * ((i + 1) as f64).sin();
        qd[i] = 0.8 * ((2 * i + 1) as f64).cos();
        qdd[i] = 4.0 * ((3 * i + 2) as f64).sin();
    }
    qdd[16] = 0.5;
    (q, qd, qdd)
}

/// Standing with both soles flat (all eight corners touch), the pelvis and trunk accelerating.
fn double_support() -> (Q, [f64; NV], [f64; NV]) {
    let mut qdd = [0.0; NV];
    qdd[15] = 1.0;
    qdd[14] = 3.0;
    qdd[12] = -2.0;
    (standing(), [0.0; NV], qdd)
}

/// Times `f` in the thread's CPU time.
fn thread_cpu<R>(b: &mut Bencher, mut f: impl FnMut() -> R) {
    b.iter_custom(|iters| {
        let start = ThreadTime::now();
        for _ in 0..iters {
            black_box(f());
        }
        start.elapsed()
    })
}

/// Benchmarks `f` in wall-clock time as `name` and in thread CPU time as `name (thread CPU)`.
fn wall_and_cpu<R>(c: &mut Criterion, name: &str, mut f: impl FnMut() -> R) {
    c.bench_function(name, |b| b.iter(&mut f));
    c.bench_function(&format!("{name} (thread CPU)"), |b| thread_cpu(b, &mut f));
}

fn bench_simulation(c: &mut Criterion) {
    for (name, assist) in [
        ("simulation step, squat, assist", Assist::Residual),
        ("simulation step, squat, no assist", Assist::None),
    ] {
        let config = SimConfig {
            assist,
            snapshot_every: 0,
            ..SimConfig::default()
        };
        let mut sim = Simulation::new(Model::bip2000(), motion::squat(0.5, 2.0, 60.0), config)
            .expect("simulable");
        sim.step_to(0.5);
        wall_and_cpu(c, name, || sim.step().tau[2]);
    }
}

/// An hour of track (720 000 samples, as the simulation thread keeps them) and the lookup of the
/// sample at a time anywhere in it: what the window does to show a seek.
fn bench_track(c: &mut Criterion) {
    let mut sim = Simulation::new(
        Model::bip2000(),
        motion::squat(0.5, 2.0, 2.0),
        SimConfig::default(),
    )
    .expect("simulable");
    sim.step_to(0.01);
    let reference = sim.reference().sample(sim.time()).q;
    let one = TrackSample::new(sim.state(), sim.reference_dynamics(), &reference);
    let mut track = SimTrack::new();
    let n = (3600.0 / SAMPLE_INTERVAL_S) as usize;
    for i in 0..=n {
        track.push(TrackSample {
            time: i as f64 * SAMPLE_INTERVAL_S,
            ..one
        });
    }
    eprintln!(
        "track of an hour: {} samples, {:.1} MB",
        track.len(),
        track.heap_bytes() as f64 / 1e6
    );
    let mut t = 0.0;
    c.bench_function("track: the sample at a time in an hour (seek)", |b| {
        b.iter(|| {
            t = (t + 1234.567) % 3600.0;
            black_box(track.at(black_box(t)).map(|s| s.q[0]))
        })
    });
}

fn bench(c: &mut Criterion) {
    let model = Model::bip2000();
    let mut id = InverseDynamics::new(&model);
    let (q, qd, qdd) = state();
    let mut tau = [0.0; NV];
    wall_and_cpu(c, "rnea (21 DOF)", || {
        id.rnea(
            &model,
            black_box(&q),
            black_box(&qd),
            black_box(&qdd),
            &mut tau,
        )
    });
    let mut m = SMatrix::<f64, NV, NV>::zeros();
    c.bench_function("mass matrix (CRBA)", |b| {
        b.iter(|| id.mass_matrix(&model, black_box(&q), &mut m))
    });
    let mut acc = [0.0; NV];
    c.bench_function("forward dynamics (RNEA + CRBA + Cholesky)", |b| {
        b.iter(|| {
            id.forward_dynamics(
                &model,
                black_box(&q),
                black_box(&qd),
                black_box(&tau),
                &mut acc,
            )
        })
    });

    let mut solver = ContactSolver::new(&model, ContactConfig::default()).expect("BIP2000 corners");
    let mut out = FrameDynamics::default();
    solver.solve(&model, &q, &qd, &qdd, &mut out);
    let touching = out.feet[0].corners + out.feet[1].corners;
    c.bench_function(
        &format!("inverse frame, walking state, {touching} corners touching"),
        |b| {
            b.iter(|| {
                solver.solve(
                    &model,
                    black_box(&q),
                    black_box(&qd),
                    black_box(&qdd),
                    &mut out,
                )
            })
        },
    );
    let (q2, qd2, qdd2) = double_support();
    wall_and_cpu(
        c,
        "inverse frame, double support (RNEA + contact NNLS + residual)",
        || {
            solver.solve(
                &model,
                black_box(&q2),
                black_box(&qd2),
                black_box(&qdd2),
                &mut out,
            )
        },
    );

    // The same contact problem (32 edges, all touching) by NNLS and by clarabel.
    solver.solve(&model, &q2, &qd2, &qdd2, &mut out);
    let problem = solver.last_problem().clone();
    let (h, g) = problem.normal_equations();
    let allowed = problem.allowed;
    let mut nnls = Nnls::<N_EDGES>::new();
    let mut beta = [0.0; N_EDGES];
    c.bench_function("contact problem: NNLS (ours)", |b| {
        b.iter(|| {
            nnls.solve(
                black_box(&problem.columns),
                black_box(&problem.wrench),
                problem.eps,
                &allowed,
                &mut beta,
            )
        })
    });
    let idx: Vec<usize> = (0..N_EDGES).filter(|&i| allowed[i]).collect();
    c.bench_function("contact problem: clarabel (setup + solve)", |b| {
        b.iter(|| {
            let n = idx.len();
            let p: Vec<Vec<f64>> = (0..n)
                .map(|r| {
                    (0..n)
                        .map(|k| if k >= r { h[idx[r]][idx[k]] } else { 0.0 })
                        .collect()
                })
                .collect();
            let p = CscMatrix::from(&p);
            let lin: Vec<f64> = idx.iter().map(|&i| -g[i]).collect();
            let a = CscMatrix::from(
                &(0..n)
                    .map(|r| {
                        (0..n)
                            .map(|k| if r == k { -1.0 } else { 0.0 })
                            .collect::<Vec<_>>()
                    })
                    .collect::<Vec<_>>(),
            );
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .build()
                .expect("settings");
            let mut s = DefaultSolver::new(
                &p,
                &lin,
                &a,
                &vec![0.0; n],
                &[NonnegativeConeT(n)],
                settings,
            )
            .expect("a valid QP");
            s.solve();
            black_box(s.solution.x[0])
        })
    });
}

criterion_group!(benches, bench, bench_simulation, bench_track);
criterion_main!(benches);
