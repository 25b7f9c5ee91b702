//! Marker labels from files: trimmed, blanks named by position, duplicates made unique.

use std::collections::HashSet;

/// Unique labels for `raw` (trimmed; blank → `P<n>`; a repeated label gets `_2`, `_3`, ...).
/// Returns the labels and one warning per label that had to change.
pub fn unique(raw: &[String]) -> (Vec<String>, Vec<String>) {
    let mut seen = HashSet::with_capacity(raw.len());
    let mut out = Vec::with_capacity(raw.len());
    let mut warnings = Vec::new();
    for (i, r) in raw.iter().enumerate() {
        let base = r.trim();
        let base = if base.is_empty() {
            format!("P{}", i + 1)
        } else {
            base.to_string()
        };
        let mut label = base.clone();
        let mut n = 2;
        while seen.contains(&label) {
            label = format!("{base}_{n}");
            n += 1;
        }
        if label != base {
            warnings.push(format!(
                "duplicate label {base:?} (point {}) renamed {label:?}",
                i + 1
            ));
        }
        seen.insert(label.clone());
        out.push(label);
    }
    (out, warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blanks_and_duplicates() {
        let raw: Vec<String> = ["A ", "", "A", "A_2", "A"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let (l, w) = unique(&raw);
        assert_eq!(l, ["A", "P2", "A_2", "A_2_2", "A_3"]);
        assert_eq!(w.len(), 3);
    }
}
