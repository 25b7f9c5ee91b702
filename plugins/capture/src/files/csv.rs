//! CSV marker tables: `time,<label>_x,<label>_y,<label>_z,…`, one row per frame, an empty cell
//! for a missing marker. bipmirror writes model coordinates in metres; reading assumes the same
//! unless [`ReadOptions`] says otherwise. The rate comes from the time column. Rows and cells
//! (with CSV quoting) are split by the `csv` crate.

use super::cells::{self, BadCell, Separator, Table, TableError};
use super::{Format, LabAxes, LengthUnit, ReadOptions, Recording, SourceInfo, labels};
use crate::MarkerFrame;
use std::fmt::Write as _;
use std::sync::Arc;

/// Errors of the CSV reader.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CsvError {
    #[error("header: {reason}")]
    BadHeader { reason: String },
    #[error("line {line}, column {column}: {text:?} is not a number")]
    BadNumber {
        line: usize,
        column: usize,
        text: String,
    },
    #[error("line {line}: rows hold fewer cells than the header's {markers} markers need")]
    RowsTooShort { line: usize, markers: usize },
    #[error("cannot tell the frame rate: {reason}")]
    NoRate { reason: String },
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Axes(#[from] super::AxesError),
}

/// The error of a bad cell on line `line`.
fn bad(line: usize) -> impl Fn(BadCell) -> CsvError {
    move |b| CsvError::BadNumber {
        line,
        column: b.column,
        text: b.text,
    }
}

/// Whether a row is a line of spaces only (skipped; a row of empty cells is not).
fn is_space_only(cells: &[&str]) -> bool {
    cells == [""]
}

/// Reads a CSV table from memory.
pub fn read(bytes: &[u8], opts: &ReadOptions) -> Result<Recording, CsvError> {
    let text = String::from_utf8_lossy(bytes);
    let mut table = Table::new(&text, Separator::Comma, 0);
    let mut cols: Vec<String> = Vec::new();
    while let Some((_, cells)) = table.next_row()? {
        if !is_space_only(&cells) {
            cols = cells.iter().map(|c| c.to_string()).collect();
            break;
        }
    }
    if cols.is_empty() {
        return Err(CsvError::BadHeader {
            reason: "empty file".into(),
        });
    }
    if cols.first().map(|c| c.eq_ignore_ascii_case("time")) != Some(true) {
        return Err(CsvError::BadHeader {
            reason: "first column must be `time`".into(),
        });
    }
    if !(cols.len() - 1).is_multiple_of(3) {
        return Err(CsvError::BadHeader {
            reason: format!(
                "{} coordinate columns is not a multiple of 3",
                cols.len() - 1
            ),
        });
    }
    let mut raw_labels = Vec::with_capacity((cols.len() - 1) / 3);
    for triple in cols[1..].chunks(3) {
        let base = triple[0]
            .strip_suffix("_x")
            .or_else(|| triple[0].strip_suffix("_X"));
        let ok = base.is_some_and(|b| {
            [("_y", "_Y", 1), ("_z", "_Z", 2)]
                .iter()
                .all(|(lo, up, k)| {
                    triple[*k] == format!("{b}{lo}") || triple[*k] == format!("{b}{up}")
                })
        });
        match (ok, base) {
            (true, Some(b)) => raw_labels.push(b.to_string()),
            _ => {
                return Err(CsvError::BadHeader {
                    reason: format!("columns {triple:?} are not <label>_x,<label>_y,<label>_z"),
                });
            }
        }
    }
    let (unique, warnings) = labels::unique(&raw_labels);
    let labels: Arc<[String]> = unique.into();
    let (conversion, units_from, axes_from) =
        opts.resolve(None, None, LengthUnit::M, LabAxes::MODEL)?;
    let mut frames = Vec::new();
    // Each marker slot must be paid for by a byte of the file (see the TRC reader).
    let mut slot_budget = bytes.len();
    while let Some((line, c)) = table.next_row()? {
        if is_space_only(&c) {
            continue;
        }
        slot_budget = slot_budget
            .checked_sub(labels.len())
            .ok_or(CsvError::RowsTooShort {
                line,
                markers: labels.len(),
            })?;
        let t = cells::number(c[0], 0).map_err(bad(line))?.ok_or_else(|| {
            bad(line)(BadCell {
                column: 1,
                text: c[0].chars().take(40).collect(),
            })
        })?;
        let mut f = MarkerFrame::empty(labels.clone(), t, frames.len() as u64);
        cells::markers(&c, 1, &conversion, &mut f.markers).map_err(bad(line))?;
        frames.push(f);
    }
    let rate = match (frames.first(), frames.last()) {
        (Some(a), Some(b)) if frames.len() >= 2 && b.time > a.time => {
            (frames.len() - 1) as f64 / (b.time - a.time)
        }
        _ => {
            return Err(CsvError::NoRate {
                reason: "need two rows with increasing times".into(),
            });
        }
    };
    let mut source = SourceInfo::model(Format::Csv);
    source.conversion = conversion;
    source.units_from = units_from;
    source.axes_from = axes_from;
    source.warnings = warnings;
    Ok(Recording {
        original_labels: raw_labels,
        labels,
        rate_hz: rate,
        frames,
        source,
        events: Vec::new(),
        analog: None,
    })
}

/// Writes the table in model coordinates, metres.
pub fn write(rec: &Recording) -> Vec<u8> {
    let mut s = String::with_capacity(24 * (3 * rec.labels.len() + 1) * (rec.frames.len() + 1));
    s.push_str("time");
    for l in rec.labels.iter() {
        let _ = write!(s, ",{l}_x,{l}_y,{l}_z");
    }
    s.push('\n');
    for f in &rec.frames {
        let _ = write!(s, "{}", f.time);
        for p in &f.markers {
            match p {
                Some(p) => {
                    let _ = write!(s, ",{},{},{}", p.x, p.y, p.z);
                }
                None => s.push_str(",,,"),
            }
        }
        s.push('\n');
    }
    s.into_bytes()
}
