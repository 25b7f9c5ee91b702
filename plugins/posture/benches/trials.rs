//! Per-frame solve on the real trials of `docs/validation.md` (issue 8 §3: ≤ 100 µs at p99 for
//! 60–250 Hz trials with 20–45 markers): OpenSim's subject01 walk calibrated on its static
//! trial, opensim-core's walking2 and walking5 (joint-centres set) and c3d.org's gait-pig (Plug-in Gait),
//! both calibrated on the trial itself as `bipmirror solve` does. Criterion gives the mean time
//! of a frame solved in order (the trial loops, restarting cold at its start); a plain pass
//! afterwards prints the distribution of the solver's own per-frame timing (nearest-rank
//! percentiles: the smallest time that at least the fraction p of the frames do not exceed)
//! and the frames at or above its p99 (iterations, markers, unobserved and damped directions,
//! flags).
//!
//! `cargo bench -p bip_posture --no-default-features --bench trials` (needs `../shared/data` or
//! `BIPMIRROR_DATA`; prints a skip without it).

use std::hint::black_box;
use std::path::Path;

use bip_capture::MarkerFrame;
use bip_capture::files::{self, ReadOptions};
use bip_model::{MarkerSet, Model};
use bip_posture::calibration::user_markers;
use bip_posture::{PostureFlags, Solver, SolverConfig, Subject, calibrate_frames, replace_markers};
use criterion::Criterion;

/// A calibrated solver at the start of the trial, and its frames.
struct Trial {
    name: &'static str,
    solver: Solver,
    frames: Vec<MarkerFrame>,
}

/// Reads `trial`, detects its marker set, calibrates on `static_trial` (window 60, as
/// `bipmirror calibrate`, then the segments the trial wears otherwise placed again on it, as
/// `bipmirror solve --subject`) or on the trial itself (window 300, as `bipmirror solve`).
fn trial(name: &'static str, trial: &Path, static_trial: Option<&Path>) -> Trial {
    let read = |p: &Path| {
        files::read(p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    };
    let rec = read(trial);
    let model = Model::bip2000();
    let set: MarkerSet = MarkerSet::detect(&rec.labels, &model)
        .set
        .unwrap_or_else(|| panic!("no built-in set fits {}", trial.display()));
    let cfg = SolverConfig {
        calibrate_offsets: !user_markers(&model, set.points()).is_empty(),
        ..SolverConfig::default()
    };
    let window = 300.min(rec.frames.len());
    let solver = match static_trial {
        Some(s) => {
            // As `solve --subject`: the static trial's subject, its segments whose layout the
            // walk does not keep placed again on the walk.
            let c = calibrate_frames(&model, &set, &cfg, &read(s).frames, 60).expect("calibrates");
            let (subject, _) = Subject::new(&set, set.name(), "static", &c, &[]).apply(&set);
            let mut solver = Solver::new(model.clone(), subject.clone(), cfg);
            match replace_markers(&model, &subject, &cfg, &rec.frames, window, c.dims)
                .expect("places the markers")
            {
                Some(r) => solver.apply_calibration(r.calibration),
                None => solver.fix_dims(c.dims),
            }
            solver
        }
        None => {
            let c = calibrate_frames(&model, &set, &cfg, &rec.frames, window).expect("calibrates");
            let mut solver = Solver::new(model, set, cfg);
            solver.apply_calibration(c);
            solver
        }
    };
    Trial {
        name,
        solver,
        frames: rec.frames,
    }
}

fn bench(c: &mut Criterion, t: &Trial) {
    let mut solver = t.solver.clone();
    let mut k = 0;
    c.bench_function(&format!("trials/{}", t.name), |b| {
        b.iter(|| {
            if k == t.frames.len() {
                k = 0;
                solver.reset();
            }
            let p = solver.solve(black_box(&t.frames[k]));
            k += 1;
            black_box(p)
        })
    });
}

/// Passes over the trial in [`distribution`], and repeats of each frame within a pass.
const PASSES: usize = 4;
const REPEATS: usize = 5;

/// The distribution of the per-frame solve times: each frame's time the shortest of
/// [`REPEATS`] solves from the same state in each of [`PASSES`] passes over the trial (the
/// solver is deterministic: a frame starts from the same state in every pass). On a shared
/// machine a single solve is often preempted, and a slow spell of seconds spoils every repeat
/// of the frames it falls on; passes a few seconds apart leave each frame some quiet ones. The
/// raw times of the first pass are printed too.
fn distribution(t: &Trial) {
    let mut times = vec![f64::INFINITY; t.frames.len()];
    let mut raw = Vec::with_capacity(t.frames.len());
    let mut reports = Vec::with_capacity(t.frames.len());
    for pass in 0..PASSES {
        let mut solver = t.solver.clone();
        for (k, f) in t.frames.iter().enumerate() {
            for _ in 1..REPEATS {
                let mut again = solver.clone();
                times[k] = times[k].min(again.solve(f).report.solve_time_us);
            }
            let p = solver.solve(f);
            times[k] = times[k].min(p.report.solve_time_us);
            if pass == 0 {
                raw.push(p.report.solve_time_us);
                reports.push(p.report);
            }
        }
    }
    let mut slowest: Vec<_> = times.iter().copied().zip(0..).zip(&reports).collect();
    let iterations: u64 = reports.iter().map(|r| u64::from(r.iterations)).sum();
    let outliers: u64 = reports.iter().map(|r| u64::from(r.outliers)).sum();
    let restarted = reports
        .iter()
        .filter(|r| r.flags.contains(PostureFlags::RESTARTED))
        .count();
    times.sort_by(f64::total_cmp);
    raw.sort_by(f64::total_cmp);
    let at = |v: &[f64], p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    println!(
        "{}: {} frames, {} markers, solve time (best of {REPEATS} in each of {PASSES} passes) median {:.1} µs, p99 {:.1} µs, max {:.1} µs (single solve: median {:.1}, p99 {:.1}, max {:.1} µs); {:.2} iterations/frame, {} outliers dropped, {} frames restarted",
        t.name,
        times.len(),
        t.solver.marker_set().len(),
        at(&times, 0.5),
        at(&times, 0.99),
        at(&times, 1.0),
        at(&raw, 0.5),
        at(&raw, 0.99),
        at(&raw, 1.0),
        iterations as f64 / times.len() as f64,
        outliers,
        restarted
    );
    // The frames at or above the p99 (on 142–151 frames, the two slowest).
    slowest.sort_by(|a, b| b.0.0.total_cmp(&a.0.0));
    let tail = slowest.len() + 1 - ((0.99 * slowest.len() as f64).ceil() as usize).max(1);
    for ((us, k), r) in slowest.iter().take(tail) {
        println!(
            "  frame {k}: {us:.1} µs, {} iterations, {} markers, {} unobserved + {} damped directions, flags {:#b}",
            r.iterations, r.markers_used, r.null_directions, r.damped_directions, r.flags.0
        );
    }
}

fn main() {
    let Some(data) = bip_testkit::shared_data() else {
        println!("trials: no shared data (../shared/data or BIPMIRROR_DATA): skipped");
        return;
    };
    let gait = data.join("walking/opensim-gait2354");
    let trials = [
        trial(
            "subject01_walk1",
            &gait.join("subject01_walk1.trc"),
            Some(&gait.join("subject01_static.trc")),
        ),
        trial(
            "walking2",
            &data.join("walking/opensim-core-c3d/walking2.c3d"),
            None,
        ),
        trial(
            "walking5",
            &data.join("walking/opensim-core-c3d/walking5.c3d"),
            None,
        ),
        trial(
            "gait-pig",
            &data.join("c3d/c3d.org/sample03/gait-pig.c3d"),
            None,
        ),
    ];
    let mut c = Criterion::default().configure_from_args();
    for t in &trials {
        bench(&mut c, t);
    }
    c.final_summary();
    for t in &trials {
        distribution(t);
    }
}
