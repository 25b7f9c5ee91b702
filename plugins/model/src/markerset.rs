//! Marker sets: which input labels (C3D/TRC names, device marker indices) are which body points.
//!
//! A set is a list of markers, each a model tag (`Tag(label: "T01", tag: "T01")`) or a point
//! attached to a frame with a local offset (`Attached(label: "RKNE", frame: "r_shank",
//! local: (0.0, 0.0, 0.05))`, for skin markers beside the joint centres). A local coordinate is
//! a number or, like the model's tags, affine in q (`(c: -0.02, q: [(25, 1.0)])`: 2 cm above
//! the sole whatever the ankle height). Markers are required unless they say `required: false`;
//! `weight` (default 1) scales a marker in the fit, `placement_sd` (default
//! [`DEFAULT_PLACEMENT_SD`]) says how far from its local position the marker may sit on a
//! subject (the prior of a calibration of offsets: small for bony landmarks, large for cluster
//! markers). Files live in `assets/markersets/`; the built-in lab protocols (`plug-in-gait`,
//! `opensim-gait2354`, `joint-centres`) are documented there.
//!
//! Input labels match set labels ignoring case and a Vicon subject prefix (`Subject01:LASI` is
//! `LASI`). [`MarkerSet::detect`] picks the built-in set that fits a recording's labels.

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;
use serde::Deserialize;

use crate::body_point::BodyPoint;
use crate::model::Model;
use crate::model_file::{AffineSpec, affine};

const REPORT13_RON: &str = include_str!("../../../assets/markersets/report13.ron");
const ALL19_RON: &str = include_str!("../../../assets/markersets/all19.ron");
const PLUG_IN_GAIT_RON: &str = include_str!("../../../assets/markersets/plug-in-gait.ron");
const GAIT2354_RON: &str = include_str!("../../../assets/markersets/opensim-gait2354.ron");
const JOINT_CENTRES_RON: &str = include_str!("../../../assets/markersets/joint-centres.ron");

/// Names of the built-in sets, in the order [`MarkerSet::detect`] prefers them on a tie.
pub const BUILTIN_NAMES: [&str; 5] = [
    "report13",
    "all19",
    "plug-in-gait",
    "opensim-gait2354",
    "joint-centres",
];

/// Default `placement_sd` of a marker [m].
pub const DEFAULT_PLACEMENT_SD: f64 = 0.02;

/// A label as matched: without a Vicon subject prefix (`Subject01:`), trimmed, lower case.
pub fn normalize_label(label: &str) -> String {
    let base = label.rsplit(':').next().unwrap_or(label);
    base.trim().to_lowercase()
}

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
    /// A local coordinate given as an affine expression that is not valid.
    #[error("marker {label:?}: {reason}")]
    BadLocal { label: String, reason: String },
    /// A weight or placement deviation that is not a positive number.
    #[error("marker {label:?}: {field} must be a positive number, found {value}")]
    NotPositive {
        label: String,
        field: &'static str,
        value: f64,
    },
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

fn one() -> f64 {
    1.0
}

fn default_sd() -> f64 {
    DEFAULT_PLACEMENT_SD
}

/// A local coordinate: a number, or affine in q as in the model file.
#[derive(Deserialize)]
#[serde(untagged)]
enum Coord {
    Value(f64),
    Affine(AffineSpec),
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
        local: (Coord, Coord, Coord),
        #[serde(default = "yes")]
        required: bool,
        #[serde(default = "one")]
        weight: f64,
        #[serde(default = "default_sd")]
        placement_sd: f64,
    },
}

/// One marker of a set: its label, body point and how it enters fits.
#[derive(Clone, Debug)]
pub struct MarkerEntry {
    pub label: String,
    pub point: BodyPoint,
    /// Must be present in an input.
    pub required: bool,
    /// Weight of its residual in the fit (relative; 1 for an ordinary marker).
    pub weight: f64,
    /// How far from its local position it may sit on a subject [m] (calibration prior).
    pub placement_sd: f64,
}

impl MarkerEntry {
    /// A required marker of weight 1 and the default placement deviation.
    pub fn new(label: impl Into<String>, point: BodyPoint) -> Self {
        MarkerEntry {
            label: label.into(),
            point,
            required: true,
            weight: 1.0,
            placement_sd: DEFAULT_PLACEMENT_SD,
        }
    }
}

/// How an input's labels fit a set.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct SetMatch {
    /// The set's name.
    pub set: String,
    /// Set labels found in the input.
    pub found: Vec<String>,
    /// Required set labels absent from the input.
    pub missing_required: Vec<String>,
    /// Optional set labels absent from the input.
    pub missing_optional: Vec<String>,
    /// Input labels that are not in the set (ignored by the solver).
    pub unused: Vec<String>,
}

impl SetMatch {
    /// Every required marker is there.
    pub fn fits(&self) -> bool {
        self.missing_required.is_empty()
    }
}

/// Which built-in set fits a recording: the set (if one fits) and how each one matched, best
/// first.
#[derive(Clone, Debug)]
pub struct Detection {
    pub set: Option<MarkerSet>,
    pub ranking: Vec<SetMatch>,
}

impl Detection {
    /// One line for a user when nothing fits: the closest sets and what they lack.
    pub fn explain(&self) -> String {
        let mut s = String::from("no built-in marker set fits these labels; closest:");
        for m in self.ranking.iter().take(3) {
            let lack: Vec<&str> = m
                .missing_required
                .iter()
                .take(8)
                .map(String::as_str)
                .collect();
            let more = m.missing_required.len().saturating_sub(lack.len());
            s.push_str(&format!(
                " {} ({} found, lacks {}{})",
                m.set,
                m.found.len(),
                lack.join(" "),
                if more > 0 {
                    format!(" and {more} more")
                } else {
                    String::new()
                }
            ));
            s.push(';');
        }
        s.pop();
        s
    }
}

/// Labelled body points, in a fixed order (the order of the solver's residual rows).
#[derive(Clone, Debug)]
pub struct MarkerSet {
    name: String,
    labels: Arc<[String]>,
    /// The labels as matched ([`normalize_label`]).
    keys: Vec<String>,
    points: Vec<BodyPoint>,
    required: Vec<bool>,
    weights: Vec<f64>,
    placement_sd: Vec<f64>,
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

    /// A built-in set by its name (one of [`BUILTIN_NAMES`]), `None` for any other name.
    ///
    /// # Panics
    /// If `model` lacks a frame or tag of the set (BIP2000 has them all).
    pub fn builtin(name: &str, model: &Model) -> Option<MarkerSet> {
        let ron = match name {
            "report13" => REPORT13_RON,
            "all19" => ALL19_RON,
            "plug-in-gait" => PLUG_IN_GAIT_RON,
            "opensim-gait2354" => GAIT2354_RON,
            "joint-centres" => JOINT_CENTRES_RON,
            _ => return None,
        };
        match Self::from_ron_str(ron, model) {
            Ok(set) => Some(set),
            Err(e) => panic!("built-in marker set {name} does not fit this model: {e}"),
        }
    }

    /// The built-in set that fits `labels` best: among those whose required markers are all
    /// present, the one with the most markers found (the first of [`BUILTIN_NAMES`] on a
    /// tie). The ranking orders every set by the share of its required markers found.
    pub fn detect(labels: &[String], model: &Model) -> Detection {
        let sets: Vec<MarkerSet> = BUILTIN_NAMES
            .iter()
            .filter_map(|n| Self::builtin(n, model))
            .collect();
        let mut ranked: Vec<(usize, SetMatch)> = sets
            .iter()
            .enumerate()
            .map(|(k, s)| (k, s.matching(labels)))
            .collect();
        let score = |m: &SetMatch| {
            let required = m.found.len() + m.missing_required.len() + m.missing_optional.len();
            let req_total = (required - m.missing_optional.len()).max(1);
            (
                m.fits(),
                1.0 - m.missing_required.len() as f64 / req_total as f64,
                m.found.len(),
            )
        };
        ranked.sort_by(|(ka, a), (kb, b)| {
            let (fa, sa, na) = score(a);
            let (fb, sb, nb) = score(b);
            fb.cmp(&fa)
                .then(sb.total_cmp(&sa))
                .then(nb.cmp(&na))
                .then(ka.cmp(kb))
        });
        let set = ranked
            .first()
            .filter(|(_, m)| m.fits() && !m.found.is_empty())
            .map(|(k, _)| sets[*k].clone());
        Detection {
            set,
            ranking: ranked.into_iter().map(|(_, m)| m).collect(),
        }
    }

    /// Which of the set's markers `labels` has, lacks, and which labels the set does not use.
    pub fn matching(&self, labels: &[String]) -> SetMatch {
        let mut seen = vec![false; self.len()];
        let mut unused = Vec::new();
        for l in labels {
            match self.index_of(l) {
                Some(i) => seen[i] = true,
                None => unused.push(l.clone()),
            }
        }
        let pick = |want_seen: bool, want_req: bool| -> Vec<String> {
            (0..self.len())
                .filter(|&i| seen[i] == want_seen && (want_seen || self.required[i] == want_req))
                .map(|i| self.labels[i].clone())
                .collect()
        };
        SetMatch {
            set: self.name.clone(),
            found: pick(true, true),
            missing_required: pick(false, true),
            missing_optional: pick(false, false),
            unused,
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
            entries.push(MarkerEntry::new(model.tag_name(t), model.tag_point(t)));
        }
        Self::from_marker_entries(name, entries)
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
                    Some(t) => MarkerEntry {
                        required,
                        ..MarkerEntry::new(label, model.tag_point(t))
                    },
                    None => return Err(MarkerSetError::UnknownTag { label, tag }),
                },
                MarkerSpec::Attached {
                    label,
                    frame,
                    local,
                    required,
                    weight,
                    placement_sd,
                } => {
                    let Some(f) = model.frame_index(&frame) else {
                        return Err(MarkerSetError::UnknownFrame { label, frame });
                    };
                    let point = attached_point(&label, f, local)?;
                    for (field, value) in [("weight", weight), ("placement_sd", placement_sd)] {
                        if !(value.is_finite() && value > 0.0) {
                            return Err(MarkerSetError::NotPositive {
                                label,
                                field,
                                value,
                            });
                        }
                    }
                    MarkerEntry {
                        label,
                        point,
                        required,
                        weight,
                        placement_sd,
                    }
                }
            });
        }
        Self::from_marker_entries(&spec.name, entries)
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

    /// A set from `(label, point, required)` entries (weight 1, default placement deviation).
    pub fn from_entries(
        name: &str,
        entries: Vec<(String, BodyPoint, bool)>,
    ) -> Result<MarkerSet, MarkerSetError> {
        let entries = entries
            .into_iter()
            .map(|(label, point, required)| MarkerEntry {
                required,
                ..MarkerEntry::new(label, point)
            })
            .collect();
        Self::from_marker_entries(name, entries)
    }

    /// A set from its entries; labels must differ once normalised ([`normalize_label`]).
    pub fn from_marker_entries(
        name: &str,
        entries: Vec<MarkerEntry>,
    ) -> Result<MarkerSet, MarkerSetError> {
        if entries.is_empty() {
            return Err(MarkerSetError::Empty { name: name.into() });
        }
        let n = entries.len();
        let mut set = MarkerSet {
            name: name.into(),
            labels: Arc::from(Vec::new()),
            keys: Vec::with_capacity(n),
            points: Vec::with_capacity(n),
            required: Vec::with_capacity(n),
            weights: Vec::with_capacity(n),
            placement_sd: Vec::with_capacity(n),
        };
        let mut labels = Vec::with_capacity(n);
        for e in entries {
            let key = normalize_label(&e.label);
            if set.keys.contains(&key) {
                return Err(MarkerSetError::DuplicateLabel { label: e.label });
            }
            set.keys.push(key);
            labels.push(e.label);
            set.points.push(e.point);
            set.required.push(e.required);
            set.weights.push(e.weight);
            set.placement_sd.push(e.placement_sd);
        }
        set.labels = labels.into();
        Ok(set)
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

    /// Weight of marker `i` in the fit.
    pub fn weight(&self, i: usize) -> f64 {
        self.weights[i]
    }

    /// The weights of all markers, in set order.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// How far marker `i` may sit from its local position on a subject [m].
    pub fn placement_sd(&self, i: usize) -> f64 {
        self.placement_sd[i]
    }

    /// Set index of a label, ignoring case and a subject prefix (`Subject01:LASI`).
    pub fn index_of(&self, label: &str) -> Option<usize> {
        let key = normalize_label(label);
        self.keys.iter().position(|k| *k == key)
    }

    /// The same set with marker `i` at another body point (calibrated offsets).
    pub fn with_point(&self, i: usize, point: BodyPoint) -> MarkerSet {
        let mut out = self.clone();
        out.points[i] = point;
        out
    }

    /// The same set with marker `i` weighted by `weight` (finite and positive, else unchanged).
    pub fn with_weight(&self, i: usize, weight: f64) -> MarkerSet {
        let mut out = self.clone();
        if weight.is_finite() && weight > 0.0 {
            out.weights[i] = weight;
        }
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

/// The body point of an `Attached` marker: numbers or affine expressions on frame `frame`.
fn attached_point(
    label: &str,
    frame: usize,
    local: (Coord, Coord, Coord),
) -> Result<BodyPoint, MarkerSetError> {
    let mut out = [crate::Affine::constant(0.0); 3];
    for (c, coord) in [local.0, local.1, local.2].into_iter().enumerate() {
        out[c] = match coord {
            Coord::Value(v) if v.is_finite() => crate::Affine::constant(v),
            Coord::Value(_) => {
                return Err(MarkerSetError::NonFinite {
                    label: label.into(),
                });
            }
            Coord::Affine(spec) => {
                affine(&format!("local[{c}]"), &spec).map_err(|e| MarkerSetError::BadLocal {
                    label: label.into(),
                    reason: e.to_string(),
                })?
            }
        };
    }
    if out.iter().all(|a| a.terms().is_empty()) {
        return Ok(BodyPoint::fixed(
            frame,
            Vector3::new(out[0].c, out[1].c, out[2].c),
        ));
    }
    Ok(BodyPoint::affine(frame, out))
}
