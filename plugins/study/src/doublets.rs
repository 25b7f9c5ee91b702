//! Every pair of the 13 tags hidden (report §3.3.2, Fig. 3.2–3.4): rank of the approximated
//! Hessian JᵀJ over static postures, static reconstruction error against rank, and each pair
//! hidden for 1 s while the solver tracks a walk.

use super::hidden::{Bench, HEADER, HiddenResult};
use super::metrics::QError;
use super::output::{Chart, Series, Style, Table, f};
use super::reconstruct::{calibration_frames, tracking_solver};
use super::{StudyError, StudyOptions, TAGS, doublet_indices, progress_bar};
use bip_capture::synthetic::Subject;
use bip_posture::Solver;
use serde::Serialize;

/// The doublets of the report's Fig. 3.2 whose Hessian rank was below 25, as
/// (second tag, first tag, rank) in the report's order.
pub const REPORT_FIG_3_2: [(usize, usize, usize); 31] = [
    (2, 1, 23),
    (5, 1, 24),
    (5, 2, 24),
    (6, 1, 24),
    (6, 2, 24),
    (6, 5, 24),
    (7, 1, 24),
    (7, 2, 24),
    (7, 6, 23),
    (8, 6, 24),
    (8, 7, 23),
    (9, 6, 23),
    (9, 7, 24),
    (9, 8, 23),
    (10, 9, 24),
    (11, 8, 24),
    (11, 9, 24),
    (11, 10, 24),
    (12, 8, 24),
    (12, 9, 24),
    (12, 10, 24),
    (12, 11, 23),
    (16, 7, 24),
    (16, 8, 24),
    (18, 7, 24),
    (18, 8, 24),
    (18, 16, 23),
    (19, 7, 24),
    (19, 8, 24),
    (19, 16, 23),
    (19, 18, 23),
];

/// The report's rank for the doublet of tags `a` and `b` (25 when it lists no drop).
pub fn report_rank(a: usize, b: usize) -> usize {
    REPORT_FIG_3_2
        .iter()
        .find(|&&(x, y, _)| (x, y) == (a.max(b), a.min(b)))
        .map_or(25, |&(_, _, r)| r)
}

/// Walking tracked before the occlusion starts, s: enough for the solver's motion matching to
/// hold about two gait cycles (1.09 s each at the default cadence).
pub const WALK_BEFORE_GAP_S: f64 = 2.5;
/// Length of the occlusion while tracking, s.
pub const GAP_S: f64 = 1.0;
/// The first part of the gap over which rank-deficient doublets are judged, s.
pub const HALF_GAP_S: f64 = 0.5;
/// An angle error above this (or a non-finite q) counts as a divergence, degrees.
pub const DIVERGED_DEG: f64 = 45.0;

/// A doublet hidden for [`GAP_S`] while tracking the walk.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GapResult {
    /// Smallest rank the solver reported during the gap (over its estimated unknowns).
    pub solver_rank_min: u32,
    /// DOFs the solver named as unobserved during the gap (bit i: q_{i+1}).
    pub null_dofs: u32,
    /// Worst angle error over the whole gap, all 18 angles, degrees.
    pub angle_max_deg: f64,
    /// Worst angle error over the first [`HALF_GAP_S`], all angles, degrees.
    pub angle_max_half_deg: f64,
    /// Worst angle error over the gap, leaving out the DOFs the solver named unobserved.
    pub observed_angle_max_deg: f64,
    /// Worst pelvis position error over the gap, mm.
    pub pelvis_max_mm: f64,
    /// Mean iterations per frame during the gap.
    pub iterations_mean: f64,
    pub diverged: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct DoubletResult {
    #[serde(flatten)]
    pub static_result: HiddenResult,
    /// Rank listed by the report's Fig. 3.2 (25 when not listed).
    pub report_rank: usize,
    pub gap: GapResult,
}

#[derive(Clone, Debug, Serialize)]
pub struct DoubletsSummary {
    pub doublets: Vec<DoubletResult>,
    /// Doublets with an exact rank loss at some walking posture.
    pub rank_deficient: Vec<String>,
    /// Doublets that the Scilab-like rank of JᵀJ would call deficient.
    pub rank_deficient_scilab: Vec<String>,
    /// Doublets whose exact rank matches the report's.
    pub agree_with_report: usize,
    /// Worst gap error of the full-rank doublets, degrees.
    pub full_rank_worst_gap_deg: f64,
    /// Worst error over the first half-second of the gap of the rank-deficient doublets.
    pub deficient_worst_half_gap_deg: f64,
    /// Worst error of the rank-deficient doublets on the DOFs that stay observed.
    pub deficient_worst_observed_deg: f64,
    pub diverged: usize,
}

/// A walking stream tracked up to the start of the gap, to be cloned for each hidden set.
pub struct GapBench {
    subject: Subject,
    solver: Solver,
    start: u64,
    end: u64,
    half: u64,
}

impl GapBench {
    /// Tracks the subject's walk up to the gap start: [`WALK_BEFORE_GAP_S`], and past the
    /// calibration window of the solver.
    pub fn new(subject: Subject) -> GapBench {
        let model = subject.model().clone();
        let mut solver = tracking_solver(&model);
        let rate = subject.rate_hz();
        let window = calibration_frames();
        let start = ((WALK_BEFORE_GAP_S * rate) as u64).max(window + (rate * 0.1) as u64);
        let mut subject = subject;
        for i in 0..start {
            let frame = subject.frame(i);
            solver.solve(&frame);
        }
        GapBench {
            end: start + (GAP_S * rate) as u64,
            half: start + (HALF_GAP_S * rate) as u64,
            subject,
            solver,
            start,
        }
    }

    /// Hides the markers `hidden` (indices) for the gap and measures the tracking errors.
    pub fn run(&mut self, hidden: &[usize]) -> GapResult {
        let mut solver = self.solver.clone();
        let mut out = GapResult {
            solver_rank_min: u32::MAX,
            ..GapResult::default()
        };
        let mut iterations = 0.0;
        for i in self.start..self.end {
            let mut frame = self.subject.frame(i);
            for &k in hidden {
                frame.markers[k] = None;
            }
            let posture = solver.solve(&frame);
            let truth = self.subject.truth(i);
            let r = &posture.report;
            out.solver_rank_min = out.solver_rank_min.min(r.rank);
            out.null_dofs |= r.null_dofs;
            iterations += r.iterations as f64;
            let all = QError::of(&posture.q, &truth);
            let observed = QError::excluding(&posture.q, &truth, r.null_dofs);
            out.angle_max_deg = out.angle_max_deg.max(all.angle_max_deg);
            out.observed_angle_max_deg = out.observed_angle_max_deg.max(observed.angle_max_deg);
            out.pelvis_max_mm = out.pelvis_max_mm.max(all.pelvis_mm);
            if i < self.half {
                out.angle_max_half_deg = out.angle_max_half_deg.max(all.angle_max_deg);
            }
            if !all.is_finite() || all.angle_max_deg > DIVERGED_DEG {
                out.diverged = true;
            }
        }
        out.iterations_mean = iterations / (self.end - self.start).max(1) as f64;
        out
    }
}

pub fn run(options: &StudyOptions) -> Result<DoubletsSummary, StudyError> {
    let mut bench = Bench::new(options)?;
    let pairs = doublet_indices();
    let bar = progress_bar(options, pairs.len() as u64, "doublets");
    let walk = super::postures::subject(&bench.model, options, bench.subject.config().clone())?;
    let mut gaps = GapBench::new(walk);
    let mut doublets = Vec::with_capacity(pairs.len());
    for (i, j) in pairs {
        let static_result = bench.evaluate(&[TAGS[i], TAGS[j]]);
        let gap = gaps.run(&bench.marker_indices(&[TAGS[i], TAGS[j]]));
        doublets.push(DoubletResult {
            report_rank: report_rank(TAGS[i], TAGS[j]),
            static_result,
            gap,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = summarise(doublets);
    if let Some(dir) = &options.out_dir {
        write(&summary, &bench, options, dir)?;
    }
    Ok(summary)
}

fn summarise(doublets: Vec<DoubletResult>) -> DoubletsSummary {
    let full = |d: &&DoubletResult| d.static_result.rank_walking == 25;
    let worst = |it: &mut dyn Iterator<Item = f64>| it.fold(0.0, f64::max);
    DoubletsSummary {
        rank_deficient: doublets
            .iter()
            .filter(|d| !full(d))
            .map(|d| d.static_result.label())
            .collect(),
        rank_deficient_scilab: doublets
            .iter()
            .filter(|d| d.static_result.rank_walking_scilab < 25)
            .map(|d| d.static_result.label())
            .collect(),
        agree_with_report: doublets
            .iter()
            .filter(|d| d.static_result.rank_walking == d.report_rank)
            .count(),
        full_rank_worst_gap_deg: worst(
            &mut doublets.iter().filter(full).map(|d| d.gap.angle_max_deg),
        ),
        deficient_worst_half_gap_deg: worst(
            &mut doublets
                .iter()
                .filter(|d| !full(d))
                .map(|d| d.gap.angle_max_half_deg),
        ),
        deficient_worst_observed_deg: worst(
            &mut doublets
                .iter()
                .filter(|d| !full(d))
                .map(|d| d.gap.observed_angle_max_deg),
        ),
        diverged: doublets.iter().filter(|d| d.gap.diverged).count(),
        doublets,
    }
}

fn write(
    summary: &DoubletsSummary,
    bench: &Bench,
    options: &StudyOptions,
    dir: &std::path::Path,
) -> Result<(), StudyError> {
    let mut header: Vec<&str> = HEADER.to_vec();
    header.extend([
        "report_rank",
        "gap_angle_max_deg",
        "gap_first_0.5s_deg",
        "gap_observed_max_deg",
        "gap_pelvis_mm",
        "gap_null_dofs",
        "diverged",
    ]);
    let mut table = Table::new(&header);
    for d in &summary.doublets {
        let mut row = d.static_result.row(&bench.model);
        let names: Vec<String> = super::rank::dof_names(&bench.model, d.gap.null_dofs)
            .into_iter()
            .map(|n| n.split('_').next().unwrap_or("").to_string())
            .collect();
        row.extend([
            d.report_rank.to_string(),
            f(d.gap.angle_max_deg, 3),
            f(d.gap.angle_max_half_deg, 3),
            f(d.gap.observed_angle_max_deg, 3),
            f(d.gap.pelvis_max_mm, 2),
            names.join(" "),
            d.gap.diverged.to_string(),
        ]);
        table.push(row);
    }
    let intro = format!(
        "All 78 doublets of the 13 tags. Static part: {} walking postures reconstructed from \
         standing (free dimensions); ranks as in tags.md. Gap part: the doublet hidden for {GAP_S} s \
         after {WALK_BEFORE_GAP_S} s of tracking the {} Hz walk (warm start, calibrated \
         dimensions).",
        options.postures, options.rate_hz
    );
    table.write(
        dir,
        "doublets",
        "Hidden doublets (report Fig. 3.2–3.4)",
        &intro,
    )?;
    // Fig. 3.3: error per doublet in the report's order, with the rank.
    let err = |d: &DoubletResult| d.static_result.worst.angle_max_deg.max(1e-9);
    let by_rank = |rank: usize| -> Vec<(f64, f64)> {
        summary
            .doublets
            .iter()
            .enumerate()
            .filter(|(_, d)| d.static_result.rank_walking == rank)
            .map(|(k, d)| (k as f64 + 1.0, err(d)))
            .collect()
    };
    let ranks = [25, 24, 23, 22];
    Chart {
        title: "Doublets hidden: static error (deg) vs doublet, by rank of J".into(),
        x_label: "doublet (report order)".into(),
        y_label: "worst angle error (deg)".into(),
        log_y: true,
        series: ranks
            .iter()
            .map(|&r| Series {
                label: format!("rank {r}"),
                points: by_rank(r),
                style: Style::Points,
            })
            .filter(|s| !s.points.is_empty())
            .collect(),
    }
    .write(&dir.join("doublets_error_vs_rank.png"))?;
    // Fig. 3.4: the same, grouped by rank; and the tracking error over the gap.
    let mut sorted: Vec<&DoubletResult> = summary.doublets.iter().collect();
    sorted.sort_by_key(|d| std::cmp::Reverse(d.static_result.rank_walking));
    let series = |name: &str, g: fn(&DoubletResult) -> f64| Series {
        label: name.into(),
        points: sorted
            .iter()
            .enumerate()
            .map(|(k, d)| (k as f64 + 1.0, g(d).max(1e-9)))
            .collect(),
        style: Style::Points,
    };
    Chart {
        title: "Doublets grouped by rank (25 first): errors".into(),
        x_label: "doublet, sorted by decreasing rank".into(),
        y_label: "error (deg)".into(),
        log_y: true,
        series: vec![
            series("static, worst angle", |d| {
                d.static_result.worst.angle_max_deg
            }),
            series("tracking 1 s gap, worst angle", |d| d.gap.angle_max_deg),
            series("tracking gap, observed DOFs", |d| {
                d.gap.observed_angle_max_deg
            }),
        ],
    }
    .write(&dir.join("doublets_by_rank.png"))
}
