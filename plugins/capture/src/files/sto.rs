//! OpenSim storage tables (`.sto`, `.mot`: inverse kinematics and dynamics results, ground
//! forces): a free header up to the line `endheader`, then a row of column names and one row of
//! numbers a sample, tab-separated (cells may be padded with spaces; a file whose names row has
//! no tab is read as separated by runs of spaces). Rows and cells are split by the `csv` crate.
//!
//! ```
//! use bip_capture::files::sto;
//! let t = sto::read(b"Coordinates\nendheader\ntime\tknee_angle_r\n0\t5.5\n0.01\t6\n").unwrap();
//! assert_eq!(t.column("knee_angle_r"), Some(vec![5.5, 6.0]));
//! ```

use super::cells::{self, Separator, Table, TableError};

/// Errors of the storage-table reader.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StoError {
    #[error("no `endheader` line")]
    NoEndHeader,
    #[error("no row of column names after `endheader`")]
    NoColumns,
    #[error("line {line}, column {column}: {text:?} is not a finite number")]
    BadNumber {
        line: usize,
        column: usize,
        text: String,
    },
    #[error("line {line}: {cells} cells, the names row has {columns}")]
    RowLength {
        line: usize,
        cells: usize,
        columns: usize,
    },
    #[error(transparent)]
    Table(#[from] TableError),
}

/// The table of a storage file: its column names and its rows, each as long as the names.
#[derive(Clone, Debug, PartialEq)]
pub struct Storage {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Storage {
    /// The index of the column called `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The values of the column called `name`, one per row.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.index(name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }
}

/// Reads a storage table from memory.
pub fn read(bytes: &[u8]) -> Result<Storage, StoError> {
    let text = String::from_utf8_lossy(bytes);
    let mut offset = 0;
    let mut header_lines = 0;
    let mut found = false;
    for line in text.split_inclusive('\n') {
        offset += line.len();
        header_lines += 1;
        if line.trim() == "endheader" {
            found = true;
            break;
        }
    }
    if !found {
        return Err(StoError::NoEndHeader);
    }
    let body = &text[offset..];
    let names_line = body.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let mut table = Table::new(body, Separator::of_line(names_line), header_lines);
    let mut columns: Vec<String> = Vec::new();
    while let Some((_, cells)) = table.next_row()? {
        if !cells::is_blank(&cells) {
            columns = cells.iter().map(|c| c.to_string()).collect();
            break;
        }
    }
    // Tab-padded files (OpenSim's GRF `.mot`) end their lines with empty cells.
    while columns.last().is_some_and(String::is_empty) {
        columns.pop();
    }
    if columns.is_empty() {
        return Err(StoError::NoColumns);
    }
    let mut rows = Vec::new();
    while let Some((line, mut cells)) = table.next_row()? {
        while cells.len() > columns.len() && cells.last().is_some_and(|c| c.is_empty()) {
            cells.pop();
        }
        if cells::is_blank(&cells) {
            continue;
        }
        if cells.len() != columns.len() {
            return Err(StoError::RowLength {
                line,
                cells: cells.len(),
                columns: columns.len(),
            });
        }
        let row = cells
            .iter()
            .enumerate()
            .map(|(i, c)| match cells::number(c, i) {
                Ok(Some(v)) => Ok(v),
                _ => Err(StoError::BadNumber {
                    line,
                    column: i + 1,
                    text: c.chars().take(40).collect(),
                }),
            })
            .collect::<Result<Vec<f64>, _>>()?;
        rows.push(row);
    }
    Ok(Storage { columns, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_padded_tab_tables_and_names_bad_rows() {
        let good = b"name x.sto\nendheader\t\t\n   time\t  f1_1\t\n\n 0.0\t  2.5\t\n0.5\t-1e3\n";
        let t = read(good).unwrap();
        assert_eq!(t.columns, ["time", "f1_1"]);
        assert_eq!(t.rows, [vec![0.0, 2.5], vec![0.5, -1000.0]]);
        assert_eq!(t.index("f1_1"), Some(1));
        assert_eq!(t.column("nope"), None);

        let spaces = read(b"endheader\ntime  a\n  1   2\n").unwrap();
        assert_eq!(spaces.rows, [vec![1.0, 2.0]]);

        assert_eq!(read(b"time\ta\n1\t2\n"), Err(StoError::NoEndHeader));
        assert_eq!(read(b"endheader\n\n"), Err(StoError::NoColumns));
        let e = read(b"h\nendheader\ntime\ta\n0\t1\n0.1\tx2\n").unwrap_err();
        assert_eq!(
            e,
            StoError::BadNumber {
                line: 5,
                column: 2,
                text: "x2".into()
            }
        );
        assert_eq!(
            e.to_string(),
            "line 5, column 2: \"x2\" is not a finite number"
        );
        assert_eq!(
            read(b"endheader\ntime\ta\tb\n0\t1\n"),
            Err(StoError::RowLength {
                line: 3,
                cells: 2,
                columns: 3
            })
        );
        assert!(matches!(
            read(b"endheader\ntime\ta\n0\tnan\n"),
            Err(StoError::BadNumber { line: 3, .. })
        ));
    }
}
