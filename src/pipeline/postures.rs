//! Posture files, the other kind of input beside marker recordings: the `time,q1..q25` CSV that
//! `bipmirror solve` writes and our `.mot`. [`read`] tells them from recordings and reads them
//! as a [`PostureSeries`] (checked: finite values, increasing times).

use bip_dynamics::series::PostureSeries;
use bip_model::Model;
use std::path::Path;

/// The postures of `path` if it is a posture file (`Ok(None)`: it is not, e.g. a C3D or a
/// marker CSV); errors are one line naming the file (and the row).
pub fn read(path: &Path, model: &Model) -> Result<Option<PostureSeries>, String> {
    let named = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let is_mot = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mot"));
    let bytes = std::fs::read(path).map_err(|e| named(&e))?;
    let Ok(text) = std::str::from_utf8(&bytes) else {
        return Ok(None);
    };
    if is_mot {
        let rows = bip_posture::clinical::parse_mot(model, text).map_err(|e| named(&e))?;
        return PostureSeries::from_rows(rows)
            .map(Some)
            .map_err(|e| named(&e));
    }
    let header = text.lines().find(|l| !l.trim().is_empty());
    if header.is_none_or(|h| h.split(',').any(|c| c.trim() == "q1")) {
        return PostureSeries::parse_csv(text)
            .map(Some)
            .map_err(|e| named(&e));
    }
    Ok(None)
}

/// Frames per second of a series (from its median time step; 100 Hz for a single row).
pub fn rate_hz(series: &PostureSeries) -> f64 {
    let mut dt: Vec<f64> = series.time.windows(2).map(|w| w[1] - w[0]).collect();
    if dt.is_empty() {
        return 100.0;
    }
    let mid = dt.len() / 2;
    let (_, m, _) = dt.select_nth_unstable_by(mid, f64::total_cmp);
    1.0 / *m
}
