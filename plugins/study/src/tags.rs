//! Influence of each single hidden marker (Annexe H and §3.3.2 of the report, which found the
//! rank of the approximated Hessian always full with one tag hidden).

use super::hidden::{Bench, HEADER, HiddenResult};
use super::output::{Chart, Series, Style, Table};
use super::{StudyError, StudyOptions, TAGS, progress_bar};
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct TagsSummary {
    /// Nothing hidden.
    pub baseline: HiddenResult,
    /// Each of the 13 tags hidden alone, in the order of [`TAGS`].
    pub tags: Vec<HiddenResult>,
    /// Number of single tags whose hiding loses exact rank at some walking posture.
    pub rank_deficient: usize,
    /// Worst joint/pelvis angle error of a static reconstruction over all single tags, degrees.
    pub worst_angle_deg: f64,
}

pub fn run(options: &StudyOptions) -> Result<TagsSummary, StudyError> {
    let mut bench = Bench::new(options)?;
    let bar = progress_bar(options, TAGS.len() as u64 + 1, "tags");
    let baseline = bench.evaluate(&[]);
    bar.inc(1);
    let mut tags = Vec::with_capacity(TAGS.len());
    for t in TAGS {
        tags.push(bench.evaluate(&[t]));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = TagsSummary {
        rank_deficient: tags.iter().filter(|r| r.rank_walking < 25).count(),
        worst_angle_deg: tags
            .iter()
            .map(|r| r.worst.angle_max_deg)
            .fold(0.0, f64::max),
        baseline,
        tags,
    };
    if let Some(dir) = &options.out_dir {
        let mut table = Table::new(&HEADER);
        table.push(summary.baseline.row(&bench.model));
        for r in &summary.tags {
            table.push(r.row(&bench.model));
        }
        let intro = format!(
            "Each of the report's 13 tags hidden alone; {} static walking postures, each \
             reconstructed from standing with free body dimensions. Ranks are of the 39×25 J \
             (exact: σ/σmax > 1e-9; Scilab-like rank of JᵀJ: σ/σmax > 7.45e-8; conditioned: > 1e-3).",
            options.postures
        );
        table.write(dir, "tags", "Single hidden tags (report Annexe H)", &intro)?;
        let points = |f: fn(&HiddenResult) -> f64| -> Vec<(f64, f64)> {
            summary
                .tags
                .iter()
                .map(|r| (r.hidden[0] as f64, f(r)))
                .collect()
        };
        Chart {
            title: "One tag hidden: static reconstruction error".into(),
            x_label: "hidden tag".into(),
            y_label: "error".into(),
            log_y: true,
            series: vec![
                Series {
                    label: "worst angle error (deg)".into(),
                    points: points(|r| r.worst.angle_max_deg),
                    style: Style::Points,
                },
                Series {
                    label: "worst dims error (mm)".into(),
                    points: points(|r| r.worst.dims_sum_mm),
                    style: Style::Points,
                },
                Series {
                    label: "min σ/σmax".into(),
                    points: points(|r| r.inverse_condition),
                    style: Style::Points,
                },
            ],
        }
        .write(&dir.join("tags.png"))?;
    }
    Ok(summary)
}
