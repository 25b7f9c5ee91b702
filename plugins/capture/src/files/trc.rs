//! OpenSim TRC marker files (tab-separated; a file whose first line has no tab is read as
//! separated by runs of spaces): `Units` in the header gives the length unit; the axes are
//! OpenSim's (Y up, X forward) unless [`ReadOptions`] says otherwise. Empty or NaN cells are
//! missing markers. Rows and cells are split by the `csv` crate.

use super::cells::{self, BadCell, Separator, Table, TableError};
use super::{
    Format, LabAxes, LengthUnit, ReadOptions, Recording, SourceInfo, WriteOptions, labels,
};
use crate::MarkerFrame;
use std::fmt::Write as _;
use std::sync::Arc;

/// Errors of the TRC reader.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrcError {
    #[error("not a TRC file: {reason}")]
    NotTrc { reason: String },
    #[error("line {line}: header field {field} is missing or not a number ({text:?})")]
    BadHeader {
        line: usize,
        field: String,
        text: String,
    },
    #[error("line {line}, column {column}: {text:?} is not a number")]
    BadNumber {
        line: usize,
        column: usize,
        text: String,
    },
    #[error("line {line}: rows hold fewer cells than NumMarkers ({markers}) needs")]
    RowsTooShort { line: usize, markers: usize },
    #[error("no usable frame rate (DataRate {rate})")]
    NoRate { rate: f64 },
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Axes(#[from] super::AxesError),
}

/// Lines of the TRC header: the file type, the keys, their values, the labels, the axes.
const HEADER_LINES: usize = 5;

/// The error of a bad cell on line `line`.
fn bad(line: usize) -> impl Fn(BadCell) -> TrcError {
    move |b| TrcError::BadNumber {
        line,
        column: b.column,
        text: b.text,
    }
}

/// Reads a TRC file from memory.
pub fn read(bytes: &[u8], opts: &ReadOptions) -> Result<Recording, TrcError> {
    let text = String::from_utf8_lossy(bytes);
    let first = text.lines().next().unwrap_or_default();
    if !first.starts_with("PathFileType") {
        return Err(TrcError::NotTrc {
            reason: "first line does not start with PathFileType".into(),
        });
    }
    let separator = Separator::of_line(first);
    let body_start = text
        .match_indices('\n')
        .nth(HEADER_LINES - 1)
        .map_or(text.len(), |(i, _)| i + 1);
    // The header's rows by line number (an empty line has none).
    let mut header: [Vec<String>; HEADER_LINES] = Default::default();
    let mut head = Table::new(&text[..body_start], separator, 0);
    while let Some((line, cells)) = head.next_row()? {
        if let Some(row) = line.checked_sub(1).and_then(|i| header.get_mut(i)) {
            *row = cells.iter().map(|c| c.to_string()).collect();
        }
    }
    let [_, keys, values, label_cells, _] = &header;
    let field = |name: &str| {
        keys.iter()
            .position(|k| k.eq_ignore_ascii_case(name))
            .and_then(|i| values.get(i))
            .map(String::as_str)
    };
    let header_number = |name: &str| -> Result<f64, TrcError> {
        let text = field(name).unwrap_or_default();
        text.parse::<f64>().map_err(|_| TrcError::BadHeader {
            line: 3,
            field: name.into(),
            text: text.into(),
        })
    };
    let rate = header_number("DataRate")?;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(TrcError::NoRate { rate });
    }
    let mut raw_labels: Vec<String> = label_cells
        .iter()
        .skip(2)
        .filter(|c| !c.is_empty())
        .map(|c| c.to_string())
        .collect();
    let n_markers = match header_number("NumMarkers") {
        Ok(n) if n >= 0.0 && n <= (bytes.len() as f64) => n as usize,
        _ => raw_labels.len(),
    };
    // Every marker slot of every row must be paid for by at least one byte of the file, so a
    // header count cannot make the reader allocate more than the file can hold.
    let mut slot_budget = bytes.len() + n_markers;
    let mut warnings = Vec::new();
    if raw_labels.len() != n_markers {
        warnings.push(format!(
            "NumMarkers is {n_markers}, the label row names {}",
            raw_labels.len()
        ));
        raw_labels.resize(n_markers, String::new());
    }
    let (unique, label_warnings) = labels::unique(&raw_labels);
    warnings.extend(label_warnings);
    let labels: Arc<[String]> = unique.into();
    let unit_text = field("Units").unwrap_or_default();
    let file_unit = unit_text.parse::<LengthUnit>().ok();
    if file_unit.is_none() {
        warnings.push(format!(
            "Units {unit_text:?} is not a length unit; assuming mm"
        ));
    }
    let (conversion, units_from, axes_from) =
        opts.resolve(file_unit, None, LengthUnit::Mm, LabAxes::MODEL)?;
    let mut frames = Vec::new();
    let mut first_frame = None;
    let mut rows = Table::new(&text[body_start..], separator, HEADER_LINES);
    while let Some((line_no, c)) = rows.next_row()? {
        if cells::is_blank(&c) {
            continue;
        }
        let i = frames.len();
        slot_budget = slot_budget
            .checked_sub(n_markers)
            .ok_or(TrcError::RowsTooShort {
                line: line_no,
                markers: n_markers,
            })?;
        let frame_no = cells::number(c[0], 0)
            .map_err(bad(line_no))?
            .map(|f| f.max(0.0) as u64)
            .unwrap_or(i as u64 + 1);
        first_frame.get_or_insert(frame_no);
        let time = match c.get(1) {
            Some(t) => cells::number(t, 1)
                .map_err(bad(line_no))?
                .unwrap_or(i as f64 / rate),
            None => i as f64 / rate,
        };
        let mut frame = MarkerFrame::empty(labels.clone(), time, frame_no);
        cells::markers(&c, 2, &conversion, &mut frame.markers).map_err(bad(line_no))?;
        frames.push(frame);
    }
    Ok(Recording {
        original_labels: raw_labels,
        labels,
        rate_hz: rate,
        frames,
        source: SourceInfo {
            format: Format::Trc,
            conversion,
            units_from,
            axes_from,
            first_frame: first_frame.unwrap_or(1),
            details: vec![("units".into(), unit_text.to_string())],
            warnings,
        },
        events: Vec::new(),
        analog: None,
    })
}

/// Writes an OpenSim TRC (model axes: Y up, X forward) in `opts.units`; `name` goes on line 1.
pub fn write(rec: &Recording, opts: &WriteOptions, name: &str) -> Vec<u8> {
    let conversion = super::Conversion::new(opts.units, LabAxes::MODEL);
    let n = rec.frames.len();
    let m = rec.labels.len();
    let rate = rec.rate_hz;
    let mut s = String::with_capacity(64 * (m + 1) * (n + 6));
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{name}");
    s.push_str("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n");
    let _ = writeln!(
        s,
        "{rate}\t{rate}\t{n}\t{m}\t{}\t{rate}\t1\t{n}",
        opts.units
    );
    s.push_str("Frame#\tTime");
    for l in rec.labels.iter() {
        let _ = write!(s, "\t{l}\t\t");
    }
    s.push_str("\n\t");
    for i in 1..=m {
        let _ = write!(s, "\tX{i}\tY{i}\tZ{i}");
    }
    s.push_str("\n\n");
    for (i, f) in rec.frames.iter().enumerate() {
        let _ = write!(s, "{}\t{}", i + 1, f.time);
        for p in &f.markers {
            match p {
                Some(p) => {
                    let [x, y, z] = conversion.to_lab(p);
                    let _ = write!(s, "\t{x}\t{y}\t{z}");
                }
                None => s.push_str("\t\t\t"),
            }
        }
        s.push('\n');
    }
    s.into_bytes()
}
