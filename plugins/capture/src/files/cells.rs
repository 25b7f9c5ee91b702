//! Numeric cells of the text tables (TRC, CSV): an empty, `NaN` or non-finite cell is missing,
//! and markers are x y z triples of cells.

use super::Conversion;
use nalgebra::Point3;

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
