//! The markdown + PNG reports of `simulate --report` and `dynamics inverse --report`: time-series
//! charts (bip_study's charts) under a page that opens with the run's JSON figures.

use std::fmt::Write as _;
use std::path::Path;

use bip_study::output::{Chart, Series, Style};

use super::CliError;

/// A line through `(t[k], y[k])`.
pub fn line(label: &str, t: &[f64], y: impl IntoIterator<Item = f64>) -> Series {
    Series {
        label: label.to_string(),
        points: t.iter().copied().zip(y).collect(),
        style: Style::Line,
    }
}

/// A horizontal line at `value` over the span of `t` (a guideline band's edge).
pub fn level(label: &str, t: &[f64], value: f64) -> Series {
    let span = [t.first(), t.last()].map(|x| x.copied().unwrap_or(0.0));
    Series {
        label: label.to_string(),
        points: span.iter().map(|&x| (x, value)).collect(),
        style: Style::Line,
    }
}

/// A chart against time.
pub fn over_time(title: &str, y_label: &str, series: Vec<Series>) -> Chart {
    Chart {
        title: title.to_string(),
        x_label: "time [s]".to_string(),
        y_label: y_label.to_string(),
        log_y: false,
        series,
    }
}

/// Writes each chart as `DIR/NAME` and `DIR/PAGE` (markdown): `heading`, the figures `json`,
/// `notes` (markdown lines) and the charts.
pub fn write(
    dir: &Path,
    page: &str,
    heading: &str,
    json: &serde_json::Value,
    notes: &str,
    charts: &[(&str, Chart)],
) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut md = format!(
        "# {heading}\n\n```json\n{}\n```\n\n{notes}",
        serde_json::to_string_pretty(json)?
    );
    for (name, c) in charts {
        c.write(&dir.join(name))?;
        let _ = writeln!(md, "## {}\n\n![{}]({name})\n", c.title, c.title);
    }
    let path = dir.join(page);
    std::fs::write(&path, md).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(())
}
