//! Per-frame solve on the 600 Hz synthetic walk, warm start, calibrated dimensions: criterion
//! gives the median; a plain loop afterwards prints the distribution (median, p99, max) from
//! the solver's own per-frame timing, also with both right toes hidden after 2 s (every frame
//! then rank-deficient: the observability analysis and the motion-matching search run on each).
//!
//! `cargo bench -p bip_posture --no-default-features --bench solve`

use std::hint::black_box;

use bip_capture::MarkerFrame;
use bip_capture::synthetic::{Occlusion, OcclusionWindow, Subject, SubjectConfig};
use bip_model::{MarkerSet, Model};
use bip_posture::{Solver, SolverConfig};
use criterion::Criterion;

/// A warmed-up solver (calibration done) and the frames that follow.
fn setup(noise_std_m: f64, occlusion: Occlusion) -> (Solver, Vec<MarkerFrame>) {
    let model = Model::bip2000();
    let cfg = SubjectConfig {
        noise_std_m,
        occlusion,
        duration_s: 40.0,
        ..SubjectConfig::default()
    };
    let mut subject = Subject::new(model.clone(), cfg).expect("valid subject");
    let frames: Vec<MarkerFrame> = (0..subject.len()).map(|i| subject.frame(i)).collect();
    let mut solver = Solver::new(
        model.clone(),
        MarkerSet::report13(&model),
        SolverConfig::default(),
    );
    for f in &frames[..600] {
        solver.solve(f);
    }
    (solver, frames[600..].to_vec())
}

fn bench(c: &mut Criterion, name: &str, noise_std_m: f64) {
    let (mut solver, frames) = setup(noise_std_m, Occlusion::None);
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            if k == frames.len() {
                k = 0;
                solver.reset(); // one cold start per 39 s of walk
            }
            let p = solver.solve(black_box(&frames[k]));
            k += 1;
            black_box(p)
        })
    });
}

fn distribution(name: &str, noise_std_m: f64, occlusion: Occlusion) {
    let (mut solver, frames) = setup(noise_std_m, occlusion);
    let mut times: Vec<f64> = Vec::with_capacity(frames.len());
    let mut iterations = 0u64;
    for f in &frames {
        let p = solver.solve(f);
        times.push(p.report.solve_time_us);
        iterations += u64::from(p.report.iterations);
    }
    times.sort_by(f64::total_cmp);
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    println!(
        "{name}: {} frames, solve time median {:.2} µs, p90 {:.2} µs, p99 {:.2} µs, max {:.2} µs, {:.2} iterations/frame",
        times.len(),
        at(0.5),
        at(0.9),
        at(0.99),
        at(1.0),
        iterations as f64 / times.len() as f64
    );
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c, "solve/walk_600hz_noise_free", 0.0);
    bench(&mut c, "solve/walk_600hz_1mm_noise", 0.001);
    c.final_summary();
    distribution("walk_600hz_noise_free", 0.0, Occlusion::None);
    distribution("walk_600hz_1mm_noise", 0.001, Occlusion::None);
    let toes = ["T01", "T02"].map(|l| OcclusionWindow::new(l, 2.0, 40.0));
    distribution(
        "walk_600hz_toes_hidden_after_2s",
        0.0,
        Occlusion::Windows(toes.to_vec()),
    );
}
