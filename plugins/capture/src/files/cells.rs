//! The text tables (TRC, CSV, OpenSim `.sto`/`.mot`), split into rows and cells by the `csv`
//! crate; numeric cells: an empty, `NaN` or non-finite cell is missing, and markers are x y z
//! triples of cells.

use super::Conversion;
use ::csv::{ReaderBuilder, StringRecord, Trim};
use nalgebra::Point3;

/// How the cells of a table are separated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Separator {
    /// Commas, with CSV quoting.
    Comma,
    /// Tabs (TRC, OpenSim storage files); an empty cell between two tabs is kept.
    Tab,
    /// Runs of spaces (a tab table saved by an editor that replaced the tabs).
    Spaces,
}

impl Separator {
    /// Tabs if `line` holds one, else runs of spaces.
    pub fn of_line(line: &str) -> Separator {
        if line.contains('\t') {
            Separator::Tab
        } else {
            Separator::Spaces
        }
    }
}

/// A table read row by row: cells trimmed, any number of cells a row, empty lines skipped.
pub struct Table<'a> {
    reader: ::csv::Reader<&'a [u8]>,
    record: StringRecord,
    separator: Separator,
    /// Added to the reader's line numbers (the lines before `text` in the file).
    line_offset: usize,
}

/// An error of the table reader itself (it reads text already in memory, so none is expected).
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("line {line}: {message}")]
pub struct TableError {
    pub line: usize,
    pub message: String,
}

impl<'a> Table<'a> {
    /// The rows of `text`, which starts on line `line_offset + 1` of its file.
    pub fn new(text: &'a str, separator: Separator, line_offset: usize) -> Self {
        let delimiter = match separator {
            Separator::Comma => b',',
            Separator::Tab => b'\t',
            Separator::Spaces => b' ',
        };
        let reader = ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(Trim::All)
            .delimiter(delimiter)
            .quoting(separator == Separator::Comma)
            .from_reader(text.as_bytes());
        Table {
            reader,
            record: StringRecord::new(),
            separator,
            line_offset,
        }
    }

    /// The next row: its 1-based line number in the file and its cells, or `None` at the end.
    /// A line of spaces only is one empty cell (no cell with [`Separator::Spaces`]).
    pub fn next_row(&mut self) -> Result<Option<(usize, Vec<&str>)>, TableError> {
        let line = |r: &StringRecord| r.position().map_or(0, |p| p.line() as usize);
        match self.reader.read_record(&mut self.record) {
            Ok(false) => Ok(None),
            Ok(true) => {
                let cells = match self.separator {
                    Separator::Spaces => self.record.iter().filter(|c| !c.is_empty()).collect(),
                    _ => self.record.iter().collect(),
                };
                Ok(Some((self.line_offset + line(&self.record), cells)))
            }
            Err(e) => Err(TableError {
                line: self.line_offset + e.position().map_or(0, |p| p.line() as usize),
                message: e.to_string(),
            }),
        }
    }
}

/// Whether a row's cells are all empty.
pub fn is_blank(cells: &[&str]) -> bool {
    cells.iter().all(|c| c.is_empty())
}

/// A cell that is not a number: its 1-based column and the start of its text.
#[derive(Debug)]
pub struct BadCell {
    pub column: usize,
    pub text: String,
}

/// Parses the cell of 0-based column `index`: `None` when empty, `NaN` or not finite.
pub fn number(cell: &str, index: usize) -> Result<Option<f64>, BadCell> {
    let s = cell.trim();
    if s.is_empty() || s.eq_ignore_ascii_case("nan") {
        return Ok(None);
    }
    s.parse::<f64>()
        .map(|v| v.is_finite().then_some(v))
        .map_err(|_| BadCell {
            column: index + 1,
            text: s.chars().take(40).collect(),
        })
}

/// Fills `markers` from the x y z triples starting at cell `first`, through `conversion`; a
/// marker with a missing or absent coordinate is `None`.
pub fn markers(
    cells: &[&str],
    first: usize,
    conversion: &Conversion,
    markers: &mut [Option<Point3<f64>>],
) -> Result<(), BadCell> {
    for (m, slot) in markers.iter_mut().enumerate() {
        let mut xyz = [0.0; 3];
        let mut present = true;
        for (a, v) in xyz.iter_mut().enumerate() {
            let col = first + 3 * m + a;
            match cells
                .get(col)
                .map(|s| number(s, col))
                .transpose()?
                .flatten()
            {
                Some(x) => *v = x,
                None => present = false,
            }
        }
        *slot = if present {
            conversion.to_model(xyz)
        } else {
            None
        };
    }
    Ok(())
}
