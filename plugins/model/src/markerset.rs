//! Marker sets: which input labels (C3D/TRC names, device marker indices) are which body points.
//!
//! A set is a list of markers, each a model tag (`Tag(label: "T01", tag: "T01")`) or a point
//! attached to a frame with a local offset (`Attached(label: "RKNE", frame: "r_shank",
//! local: (0.0, 0.0, 0.05))`, for skin markers beside the joint centres). Markers are required
//! unless they say `required: false`. Files live in `assets/markersets/`.

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;
use serde::Deserialize;

use crate::body_point::BodyPoint;
use crate::model::Model;

const REPORT13_RON: &str = include_str!("../../../assets/markersets/report13.ron");
const ALL19_RON: &str = include_str!("../../../assets/markersets/all19.ron");

/// What is wrong with a marker set, or with an input's labels for it.
#[derive(Debug, thiserror::Error)]
pub enum MarkerSetError {
    /// Not RON, or a field missing or misspelled.
    #[error("marker set, line {line}, column {col}: {message}")]
    Parse {
        line: usize,
        col: usize,
        message: String,
    },
    /// The file could not be read.
    #[error("cannot read marker set {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// A marker names a tag the model does not have.
    #[error("marker {label:?}: the model has no tag {tag:?}")]
    UnknownTag { label: String, tag: String },
    /// A marker names a frame the model does not have.
    #[error("marker {label:?}: the model has no frame {frame:?}")]
    UnknownFrame { label: String, frame: String },
    /// Two markers with the same label (in a set, or in an input).
    #[error("label {label:?} appears twice")]
    DuplicateLabel { label: String },
    /// A local offset that is NaN or infinite.
    #[error("marker {label:?}: local offset is not finite")]
    NonFinite { label: String },
    /// The set has no markers.
    #[error("marker set {name:?} has no markers")]
    Empty { name: String },
    /// Required markers of the set are absent from the input.
    #[error("required markers missing from the input: {}", missing.join(", "))]
    MissingRequired { missing: Vec<String> },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SetSpec {
    name: String,
    markers: Vec<MarkerSpec>,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
enum MarkerSpec {
    Tag {
        label: String,
        tag: String,
        #[serde(default = "yes")]
        required: bool,
    },
    Attached {
        label: String,
        frame: String,
        local: (f64, f64, f64),
        #[serde(default = "yes")]
        required: bool,
    },
}

/// Labelled body points, in a fixed order (the order of the solver's residual rows).
#[derive(Clone, Debug)]
pub struct MarkerSet {
    name: String,
    labels: Arc<[String]>,
    points: Vec<BodyPoint>,
    required: Vec<bool>,
}

impl MarkerSet {
    /// The report's 13 tags 1, 2, 5, 6, 7, 8, 9, 10, 11, 12, 16, 18, 19, labelled "T01".. (the default).
    ///
    /// # Panics
    /// If `model` lacks one of those tags (BIP2000 has them all).
    pub fn report13(model: &Model) -> MarkerSet {
        Self::from_ron_str(REPORT13_RON, model).expect("built-in report13 set fits this model")
    }

    /// Tags 1..19, labelled "T01".."T19".
    ///
    /// # Panics
    /// If `model` lacks one of those tags (BIP2000 has them all).
    pub fn all19(model: &Model) -> MarkerSet {
        Self::from_ron_str(ALL19_RON, model).expect("built-in all19 set fits this model")
    }

    /// A built-in set by its name (`report13`, `all19`), `None` for any other name.
    pub fn builtin(name: &str, model: &Model) -> Option<MarkerSet> {
        match name {
            "report13" => Some(MarkerSet::report13(model)),
            "all19" => Some(MarkerSet::all19(model)),
            _ => None,
        }
    }

    /// A set of model tags (0-based tag indices), labelled with the tag names, all required.
    pub fn from_tags(
        model: &Model,
        name: &str,
        tags: &[usize],
    ) -> Result<MarkerSet, MarkerSetError> {
        let mut entries = Vec::with_capacity(tags.len());
        for &t in tags {
            if t >= model.n_tags() {
                return Err(MarkerSetError::UnknownTag {
                    label: format!("tag index {t}"),
                    tag: t.to_string(),
                });
            }
            entries.push((model.tag_name(t).to_string(), model.tag_point(t), true));
        }
        Self::from_entries(name, entries)
    }

    /// Parses a set file against `model`.
    pub fn from_ron_str(s: &str, model: &Model) -> Result<MarkerSet, MarkerSetError> {
        let spec: SetSpec = ron::from_str(s).map_err(|e| MarkerSetError::Parse {
            line: e.position.line,
            col: e.position.col,
            message: e.code.to_string(),
        })?;
        let mut entries = Vec::with_capacity(spec.markers.len());
        for m in spec.markers {
            entries.push(match m {
                MarkerSpec::Tag {
                    label,
                    tag,
                    required,
                } => match model.tag_index(&tag) {
                    Some(t) => (label, model.tag_point(t), required),
                    None => return Err(MarkerSetError::UnknownTag { label, tag }),
                },
                MarkerSpec::Attached {
                    label,
                    frame,
                    local,
                    required,
                } => {
                    let Some(f) = model.frame_index(&frame) else {
                        return Err(MarkerSetError::UnknownFrame { label, frame });
                    };
                    let local = Vector3::new(local.0, local.1, local.2);
                    if !local.iter().all(|v| v.is_finite()) {
                        return Err(MarkerSetError::NonFinite { label });
                    }
                    (label, BodyPoint::fixed(f, local), required)
                }
            });
        }
        Self::from_entries(&spec.name, entries)
    }

    /// Reads a set file.
    pub fn load(path: impl AsRef<Path>, model: &Model) -> Result<MarkerSet, MarkerSetError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| MarkerSetError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_ron_str(&text, model)
    }

    /// A set from `(label, point, required)` entries.
    pub fn from_entries(
        name: &str,
        entries: Vec<(String, BodyPoint, bool)>,
    ) -> Result<MarkerSet, MarkerSetError> {
        if entries.is_empty() {
            return Err(MarkerSetError::Empty { name: name.into() });
        }
        let mut labels = Vec::with_capacity(entries.len());
        let mut points = Vec::with_capacity(entries.len());
        let mut required = Vec::with_capacity(entries.len());
        for (label, point, req) in entries {
            if labels.contains(&label) {
                return Err(MarkerSetError::DuplicateLabel { label });
            }
            labels.push(label);
            points.push(point);
            required.push(req);
        }
        Ok(MarkerSet {
            name: name.into(),
            labels: labels.into(),
            points,
            required,
        })
    }

    /// Set name ("report13").
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Marker labels, in set order.
    pub fn labels(&self) -> &Arc<[String]> {
        &self.labels
    }

    /// Body points, in set order.
    pub fn points(&self) -> &[BodyPoint] {
        &self.points
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: a set has at least one marker.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Whether marker `i` must be present in an input.
    pub fn is_required(&self, i: usize) -> bool {
        self.required[i]
    }

    /// Set index of a label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }

    /// The same set with marker `i` at another body point (calibrated offsets).
    pub fn with_point(&self, i: usize, point: BodyPoint) -> MarkerSet {
        let mut out = self.clone();
        out.points[i] = point;
        out
    }

    /// For each input label, the index of the set marker it is (`None`: not in the set,
    /// ignored). Fails if a required marker is absent or a set label appears twice.
    pub fn resolve(&self, labels: &[String]) -> Result<Vec<Option<usize>>, MarkerSetError> {
        let map: Vec<Option<usize>> = labels.iter().map(|l| self.index_of(l)).collect();
        let mut seen = vec![false; self.len()];
        for (k, m) in map.iter().enumerate() {
            if let Some(i) = *m {
                if seen[i] {
                    return Err(MarkerSetError::DuplicateLabel {
                        label: labels[k].clone(),
                    });
                }
                seen[i] = true;
            }
        }
        let missing: Vec<String> = (0..self.len())
            .filter(|&i| self.required[i] && !seen[i])
            .map(|i| self.labels[i].clone())
            .collect();
        if missing.is_empty() {
            Ok(map)
        } else {
            Err(MarkerSetError::MissingRequired { missing })
        }
    }
}
