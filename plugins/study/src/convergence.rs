//! Convergence over 400 frames (report §3.3.3, Fig. 3.6 and 3.7): the error after k
//! iterations of a static reconstruction (each frame solved from standing, as the report did),
//! without occlusion and averaged over the 78 doublets; and the iterations the solver needs
//! when it tracks the walk (warm start).

use super::metrics::QError;
use super::output::{Chart, Series, Style, Table, e, f};
use super::postures::{frame_of, subject};
use super::reconstruct::{solve_cold, static_solver, tracking_solver};
use super::{StudyError, StudyOptions, doublet_indices, progress_bar};
use bip_capture::synthetic::SubjectConfig;
use bip_model::{Model, Q};
use serde::Serialize;

/// Iterations examined (the report found the error settled by 10).
pub const MAX_K: usize = 12;
/// Sampling of the static postures: the report's robot simulator gave one every 10 ms.
pub const REPORT_RATE_HZ: f64 = 100.0;

/// Errors after k iterations, over the frames (and doublets).
#[derive(Clone, Debug, Default, Serialize)]
pub struct IterationRow {
    pub k: usize,
    /// No occlusion: the report's Σ|Δq| (mixed units): mean, worst and best over the frames.
    pub clean_mean_l1: f64,
    pub clean_max_l1: f64,
    pub clean_min_l1: f64,
    /// No occlusion: mean of the worst angle error, degrees.
    pub clean_mean_angle_deg: f64,
    /// Each doublet hidden: Σ|Δq| and worst angle error, mean over doublets and frames.
    pub doublets_mean_l1: f64,
    pub doublets_mean_angle_deg: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ConvergenceSummary {
    pub frames: usize,
    pub per_iteration: Vec<IterationRow>,
    /// Full static solves (solver's default iteration cap) from standing, no occlusion.
    pub cold_iterations_mean: f64,
    pub cold_iterations_max: u32,
    pub cold_converged: usize,
    pub cold_residual_max_m: f64,
    /// Tracking the walk at the study rate (warm start, frames after the first), no occlusion.
    pub warm_frames: usize,
    pub warm_iterations_mean: f64,
    pub warm_iterations_max: u32,
    pub warm_converged: usize,
    pub warm_residual_max_m: f64,
    pub warm_angle_max_deg: f64,
}

/// Worst angle error and Σ|Δq| of static solves of `postures` after `k` iterations.
fn static_errors(
    model: &std::sync::Arc<Model>,
    sub: &mut bip_capture::synthetic::Subject,
    postures: &[Q],
    hidden: &[usize],
    k: usize,
) -> Vec<QError> {
    let mut solver = static_solver(model, k);
    postures
        .iter()
        .enumerate()
        .map(|(i, q)| {
            QError::of(
                &solve_cold(&mut solver, &frame_of(sub, q, hidden, i as u64)).q,
                q,
            )
        })
        .collect()
}

pub fn run(options: &StudyOptions) -> Result<ConvergenceSummary, StudyError> {
    if options.frames == 0 {
        return Err(StudyError::TooSmall {
            what: "frames",
            value: 0,
            min: 1,
        });
    }
    let model = Model::bip2000();
    let report_options = StudyOptions {
        rate_hz: REPORT_RATE_HZ,
        ..options.clone()
    };
    let mut sub = subject(&model, &report_options, SubjectConfig::default())?;
    let postures: Vec<Q> = (0..options.frames as u64).map(|i| sub.truth(i)).collect();
    let pairs = doublet_indices();
    let bar = progress_bar(options, (MAX_K * (pairs.len() + 1)) as u64, "convergence");
    let n = postures.len() as f64;
    let mut per_iteration = Vec::with_capacity(MAX_K);
    for k in 1..=MAX_K {
        let clean = static_errors(&model, &mut sub, &postures, &[], k);
        bar.inc(1);
        let (mut l1, mut angle) = (0.0, 0.0);
        for &(i, j) in &pairs {
            for err in static_errors(&model, &mut sub, &postures, &[i, j], k) {
                l1 += err.report_l1;
                angle += err.angle_max_deg;
            }
            bar.inc(1);
        }
        let count = n * pairs.len() as f64;
        per_iteration.push(IterationRow {
            k,
            clean_mean_l1: clean.iter().map(|e| e.report_l1).sum::<f64>() / n,
            clean_max_l1: clean.iter().map(|e| e.report_l1).fold(0.0, f64::max),
            clean_min_l1: clean
                .iter()
                .map(|e| e.report_l1)
                .fold(f64::INFINITY, f64::min),
            clean_mean_angle_deg: clean.iter().map(|e| e.angle_max_deg).sum::<f64>() / n,
            doublets_mean_l1: l1 / count,
            doublets_mean_angle_deg: angle / count,
        });
    }
    bar.finish_and_clear();
    let mut summary = ConvergenceSummary {
        frames: postures.len(),
        per_iteration,
        cold_iterations_mean: 0.0,
        cold_iterations_max: 0,
        cold_converged: 0,
        cold_residual_max_m: 0.0,
        warm_frames: 0,
        warm_iterations_mean: 0.0,
        warm_iterations_max: 0,
        warm_converged: 0,
        warm_residual_max_m: 0.0,
        warm_angle_max_deg: 0.0,
    };
    let mut cold = static_solver(&model, bip_posture::SolverConfig::default().max_iterations);
    for (i, q) in postures.iter().enumerate() {
        let r = solve_cold(&mut cold, &frame_of(&mut sub, q, &[], i as u64)).report;
        summary.cold_iterations_mean += r.iterations as f64 / n;
        summary.cold_iterations_max = summary.cold_iterations_max.max(r.iterations);
        summary.cold_converged += r.converged as usize;
        summary.cold_residual_max_m = summary.cold_residual_max_m.max(r.residual_max_m);
    }
    let mut walk = subject(&model, options, SubjectConfig::default())?;
    let mut warm = tracking_solver(&model);
    // Frame 0 is the cold start of the stream; the warm-start figures are over the others.
    warm.solve(&walk.frame(0));
    let n = (options.frames.max(2) - 1) as f64;
    for i in 1..options.frames as u64 {
        let p = warm.solve(&walk.frame(i));
        let r = p.report;
        summary.warm_iterations_mean += r.iterations as f64 / n;
        summary.warm_iterations_max = summary.warm_iterations_max.max(r.iterations);
        summary.warm_converged += r.converged as usize;
        summary.warm_frames += 1;
        summary.warm_residual_max_m = summary.warm_residual_max_m.max(r.residual_max_m);
        summary.warm_angle_max_deg = summary
            .warm_angle_max_deg
            .max(QError::of(&p.q, &walk.truth(i)).angle_max_deg);
    }
    if let Some(dir) = &options.out_dir {
        write(&summary, options, dir)?;
    }
    Ok(summary)
}

fn write(
    s: &ConvergenceSummary,
    options: &StudyOptions,
    dir: &std::path::Path,
) -> Result<(), StudyError> {
    let mut table = Table::new(&[
        "k",
        "clean_mean_l1",
        "clean_max_l1",
        "clean_min_l1",
        "clean_mean_angle_deg",
        "doublets_mean_l1",
        "doublets_mean_angle_deg",
    ]);
    for r in &s.per_iteration {
        table.push(vec![
            r.k.to_string(),
            e(r.clean_mean_l1),
            e(r.clean_max_l1),
            e(r.clean_min_l1),
            e(r.clean_mean_angle_deg),
            e(r.doublets_mean_l1),
            f(r.doublets_mean_angle_deg, 3),
        ]);
    }
    let intro = format!(
        "{} frames of the walk sampled at {REPORT_RATE_HZ} Hz, each reconstructed from standing \
         (free dimensions) with at most k iterations; l1 = Σ|Δq_i| over the 25 entries (rad and m \
         mixed, the report's measure). Full solves from standing: {:.2} iterations on average, \
         {} at most, {}/{} converged, worst residual {:.1e} m. Tracking at {} Hz (warm start): \
         {:.2} iterations on average, {} at most, {}/{} converged, worst residual {:.1e} m, worst \
         angle error {:.2e} deg.",
        s.frames,
        s.cold_iterations_mean,
        s.cold_iterations_max,
        s.cold_converged,
        s.frames,
        s.cold_residual_max_m,
        options.rate_hz,
        s.warm_iterations_mean,
        s.warm_iterations_max,
        s.warm_converged,
        s.warm_frames,
        s.warm_residual_max_m,
        s.warm_angle_max_deg
    );
    table.write(
        dir,
        "convergence",
        "Convergence (report Fig. 3.6, 3.7)",
        &intro,
    )?;
    let line = |label: &str, g: fn(&IterationRow) -> f64| Series {
        label: label.into(),
        points: s.per_iteration.iter().map(|r| (r.k as f64, g(r))).collect(),
        style: Style::Line,
    };
    Chart {
        title: format!(
            "Static reconstruction, {} frames, no occlusion (Fig. 3.6)",
            s.frames
        ),
        x_label: "iterations".into(),
        y_label: "Σ|Δq| (rad, m)".into(),
        log_y: true,
        series: vec![
            line("mean", |r| r.clean_mean_l1),
            line("worst", |r| r.clean_max_l1),
            line("best", |r| r.clean_min_l1),
        ],
    }
    .write(&dir.join("convergence_clean.png"))?;
    Chart {
        title: "Static reconstruction, mean over the 78 doublets (Fig. 3.7)".into(),
        x_label: "iterations".into(),
        y_label: "error".into(),
        log_y: true,
        series: vec![
            line("Σ|Δq| (rad, m)", |r| r.doublets_mean_l1),
            line("worst angle (deg)", |r| r.doublets_mean_angle_deg),
        ],
    }
    .write(&dir.join("convergence_doublets.png"))
}
