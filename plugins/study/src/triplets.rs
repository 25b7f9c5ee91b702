//! The two triplets of the report's Fig. 3.5 ([16 2 12]: one toe per foot and the lower trunk
//! tag; [16 5 10]: both ankles and the lower trunk tag) hidden, then one more tag hidden.

use super::hidden::{Bench, HEADER, HiddenResult};
use super::output::{Chart, Series, Style, Table};
use super::{StudyError, StudyOptions, TAGS, progress_bar};
use serde::Serialize;

/// The report's two triplets.
pub const TRIPLETS: [[usize; 3]; 2] = [[16, 2, 12], [16, 5, 10]];

/// Ranks the report's Fig. 3.5 gives with the triplet and one more tag hidden: (tag, rank).
pub const REPORT_FIG_3_5: [[(usize, usize); 10]; 2] = [
    [
        (1, 23),
        (5, 24),
        (6, 24),
        (7, 23),
        (8, 23),
        (9, 24),
        (10, 24),
        (11, 23),
        (18, 23),
        (19, 23),
    ],
    [
        (1, 24),
        (2, 24),
        (6, 24),
        (7, 24),
        (8, 24),
        (9, 24),
        (12, 24),
        (11, 24),
        (18, 23),
        (19, 23),
    ],
];

#[derive(Clone, Debug, Serialize)]
pub struct TripletResult {
    pub triplet: [usize; 3],
    /// The triplet alone.
    pub alone: HiddenResult,
    /// The triplet and each of the other 10 tags, with the report's rank for it.
    pub with_one_more: Vec<(HiddenResult, usize)>,
}

#[derive(Clone, Debug, Serialize)]
pub struct TripletsSummary {
    pub triplets: Vec<TripletResult>,
    /// Cases (of 20) where our exact rank equals the report's.
    pub agree_with_report: usize,
}

pub fn run(options: &StudyOptions) -> Result<TripletsSummary, StudyError> {
    let mut bench = Bench::new(options)?;
    let bar = progress_bar(options, 22, "triplets");
    let mut triplets = Vec::new();
    for (t, triplet) in TRIPLETS.iter().enumerate() {
        let alone = bench.evaluate(triplet);
        bar.inc(1);
        let mut with_one_more = Vec::new();
        for &(tag, report) in &REPORT_FIG_3_5[t] {
            let mut hidden = triplet.to_vec();
            hidden.push(tag);
            with_one_more.push((bench.evaluate(&hidden), report));
            bar.inc(1);
        }
        triplets.push(TripletResult {
            triplet: *triplet,
            alone,
            with_one_more,
        });
    }
    bar.finish_and_clear();
    let agree_with_report = triplets
        .iter()
        .flat_map(|t| t.with_one_more.iter())
        .filter(|(r, report)| r.rank_walking == *report)
        .count();
    let summary = TripletsSummary {
        triplets,
        agree_with_report,
    };
    if let Some(dir) = &options.out_dir {
        let mut header = HEADER.to_vec();
        header.push("report_rank");
        let mut table = Table::new(&header);
        let mut series = Vec::new();
        for t in &summary.triplets {
            let mut row = t.alone.row(&bench.model);
            row.push("25".into());
            table.push(row);
            let mut points = Vec::new();
            for (r, report) in &t.with_one_more {
                let mut row = r.row(&bench.model);
                row.push(report.to_string());
                table.push(row);
                let tag = r.hidden[3];
                let x = TAGS.iter().position(|&x| x == tag).unwrap_or(0) as f64 + 1.0;
                points.push((x, r.worst.angle_max_deg));
            }
            series.push(Series {
                label: format!("{:?} + one tag", t.triplet),
                points,
                style: Style::Points,
            });
        }
        let intro = format!(
            "The report's two triplets hidden, alone and with one more tag; {} walking postures, \
             ranks and errors as in tags.md. report_rank: Fig. 3.5.",
            options.postures
        );
        table.write(dir, "triplets", "Hidden triplets (report Fig. 3.5)", &intro)?;
        Chart {
            title: "Triplet + one more tag hidden: static error".into(),
            x_label: "extra hidden tag (position in 1 2 5 6 7 8 9 10 11 12 16 18 19)".into(),
            y_label: "worst angle error (deg)".into(),
            log_y: true,
            series,
        }
        .write(&dir.join("triplets.png"))?;
    }
    Ok(summary)
}
