//! Recordings on disk: C3D, TRC (OpenSim) and CSV, read into and written from one
//! [`Recording`] type whose frames are in the model frame (metres, X forward, Y up, Z right).
//!
//! Files keep their own units and axes; [`read`] converts at the boundary, from what the file
//! says (C3D `POINT:UNITS`/`POINT:Y_SCREEN`, TRC `Units`) or from [`ReadOptions`], and records
//! the conversion in [`SourceInfo`]; [`read_with_plates`] adds a C3D's force plates
//! ([`plates`]). [`Replay`] hands a recording's frames out as a live source
//! (at its own rate or as fast as possible). [`sto`] reads OpenSim's storage tables (`.sto`,
//! `.mot`: the results of its IK and ID, ground forces). The text tables are split by the `csv`
//! crate. See `docs/formats.md`.

pub mod axes;
pub mod c3d;
mod cells;
pub mod csv;
mod labels;
pub mod plates;
mod replay;
pub mod sto;
pub mod trc;

pub use axes::{AxesError, Axis, Conversion, LabAxes, LengthUnit};
pub use cells::TableError;
pub use plates::{ForcePlates, Plate, PlateAxes, PlateSample, PlateType};
pub use replay::{Pace, Replay};

use crate::MarkerFrame;
use std::path::Path;
use std::sync::Arc;

/// Errors of reading or writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: unknown recording format (expected .c3d, .trc or .csv)")]
    UnknownFormat { path: String },
    #[error("{path}: {source}")]
    C3d { path: String, source: c3d::C3dError },
    #[error("{path}: {source}")]
    Trc { path: String, source: trc::TrcError },
    #[error("{path}: {source}")]
    Csv { path: String, source: csv::CsvError },
    #[error("{path}: {source}")]
    Journal {
        path: String,
        source: Box<crate::recorder::RecorderError>,
    },
    #[error("{path}: journals are written by the recorder only (write .c3d, .trc or .csv)")]
    ReadOnlyFormat { path: String },
    #[error("recording is inconsistent: {reason}")]
    Inconsistent { reason: String },
}

/// File formats handled here.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Format {
    C3d,
    Trc,
    Csv,
    /// The recorder's journal (see [`crate::recorder`]; extension `.journal` or `.bipj`): read
    /// only, the recorder writes it.
    Journal,
}

impl Format {
    /// The format named by a path's extension (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "c3d" => Some(Format::C3d),
            "trc" => Some(Format::Trc),
            "csv" => Some(Format::Csv),
            "journal" | "bipj" => Some(Format::Journal),
            _ => None,
        }
    }
}

/// Where a unit or axis convention came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Origin {
    /// Stated by the file.
    File,
    /// Given by the caller ([`ReadOptions`]).
    Option,
    /// Neither: the format's usual convention.
    Default,
}

/// What a recording was read from and how its coordinates were converted.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SourceInfo {
    pub format: Format,
    /// Lab unit and axes converted from, to model metres / Y up.
    pub conversion: Conversion,
    pub units_from: Origin,
    pub axes_from: Origin,
    /// Frame number of the first frame in the file's own numbering.
    pub first_frame: u64,
    /// Format-specific facts (e.g. C3D processor, storage, scale), for summaries.
    pub details: Vec<(String, String)>,
    /// Things that were odd but readable (truncated data, duplicate labels, ...).
    pub warnings: Vec<String>,
}

impl SourceInfo {
    /// Source info of a recording made in model units (nothing converted).
    pub fn model(format: Format) -> Self {
        SourceInfo {
            format,
            conversion: Conversion::new(LengthUnit::M, LabAxes::MODEL),
            units_from: Origin::Default,
            axes_from: Origin::Default,
            first_frame: 0,
            details: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// Human-readable conversion summary, with where each convention came from.
    pub fn conversion_summary(&self) -> String {
        format!(
            "{} (units from {:?}, axes from {:?})",
            self.conversion.describe(),
            self.units_from,
            self.axes_from
        )
    }
}

/// A labelled event (heel strike, toe off, ...).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Event {
    pub label: String,
    /// E.g. "Left", "Right", "General"; empty when the file has none.
    pub context: String,
    pub description: String,
    /// Seconds from the file's time origin.
    pub time_s: f64,
}

/// Analog channels, kept as the file stores them (raw values, with their scaling).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Analog {
    pub labels: Vec<String>,
    pub descriptions: Vec<String>,
    pub units: Vec<String>,
    pub rate_hz: f64,
    /// Samples of each channel per marker frame.
    pub samples_per_frame: usize,
    /// Raw values, sample-major: `raw[s * channels + c]`.
    pub raw: Vec<f32>,
    /// Per-channel scale (`ANALOG:SCALE`).
    pub scale: Vec<f64>,
    /// Per-channel offset (`ANALOG:OFFSET`).
    pub offset: Vec<f64>,
    /// `ANALOG:GEN_SCALE`.
    pub gen_scale: f64,
}

impl Analog {
    pub fn channels(&self) -> usize {
        self.labels.len()
    }
    /// Number of samples per channel.
    pub fn n_samples(&self) -> usize {
        self.raw.len().checked_div(self.channels()).unwrap_or(0)
    }
    /// Value of sample `s` of channel `c` in the channel's units: `(raw − offset)·scale·gen_scale`.
    pub fn value(&self, s: usize, c: usize) -> Option<f64> {
        let raw = *self.raw.get(s * self.channels() + c)? as f64;
        Some(
            (raw - self.offset.get(c).copied().unwrap_or(0.0))
                * self.scale.get(c).copied().unwrap_or(1.0)
                * self.gen_scale,
        )
    }
}

/// A recording: labelled marker frames in model units, plus what came with them.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// Unique, trimmed labels (shared by every frame).
    pub labels: Arc<[String]>,
    /// Labels exactly as the file had them (may be duplicated or blank).
    pub original_labels: Vec<String>,
    pub rate_hz: f64,
    pub frames: Vec<MarkerFrame>,
    pub source: SourceInfo,
    pub events: Vec<Event>,
    pub analog: Option<Analog>,
}

impl Recording {
    /// A recording in model units, without events or analog data.
    pub fn new(
        labels: Arc<[String]>,
        rate_hz: f64,
        frames: Vec<MarkerFrame>,
        format: Format,
    ) -> Self {
        Recording {
            original_labels: labels.to_vec(),
            labels,
            rate_hz,
            frames,
            source: SourceInfo::model(format),
            events: Vec::new(),
            analog: None,
        }
    }

    /// Missing-frame count of each label.
    pub fn missing_per_label(&self) -> Vec<usize> {
        let mut missing = vec![0; self.labels.len()];
        for f in &self.frames {
            for (m, p) in missing.iter_mut().zip(&f.markers) {
                *m += usize::from(p.is_none());
            }
        }
        missing
    }

    /// Checks what a writer relies on: a positive finite rate, one marker slot per label.
    pub fn validate(&self) -> Result<(), FileError> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(FileError::Inconsistent {
                reason: format!("rate {} Hz is not positive", self.rate_hz),
            });
        }
        if let Some((i, f)) = self
            .frames
            .iter()
            .enumerate()
            .find(|(_, f)| f.markers.len() != self.labels.len())
        {
            return Err(FileError::Inconsistent {
                reason: format!(
                    "frame {i} has {} markers for {} labels",
                    f.markers.len(),
                    self.labels.len()
                ),
            });
        }
        Ok(())
    }
}

/// How to interpret a file whose units or axes it does not state (or to override them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// Lab up axis; overrides the file.
    pub up_axis: Option<Axis>,
    /// Lab forward axis (default +X, or +Y when up is along X); overrides the file.
    pub forward_axis: Option<Axis>,
    /// Length unit of the coordinates; overrides the file.
    pub units: Option<LengthUnit>,
}

impl ReadOptions {
    /// Resolves the conversion: options first, then the file, then the format's default.
    pub fn resolve(
        &self,
        file_unit: Option<LengthUnit>,
        file_axes: Option<LabAxes>,
        default_unit: LengthUnit,
        default_axes: LabAxes,
    ) -> Result<(Conversion, Origin, Origin), AxesError> {
        let (unit, units_from) = match (self.units, file_unit) {
            (Some(u), _) => (u, Origin::Option),
            (None, Some(u)) => (u, Origin::File),
            (None, None) => (default_unit, Origin::Default),
        };
        let base = file_axes.unwrap_or(default_axes);
        let axes_from = if self.up_axis.is_some() || self.forward_axis.is_some() {
            Origin::Option
        } else if file_axes.is_some() {
            Origin::File
        } else {
            Origin::Default
        };
        let axes = match (self.up_axis, self.forward_axis) {
            (None, None) => base,
            (Some(up), None) => LabAxes::with_up(up),
            (None, Some(f)) => LabAxes::new(base.up, f)?,
            (Some(up), Some(f)) => LabAxes::new(up, f)?,
        };
        Ok((Conversion::new(unit, axes), units_from, axes_from))
    }
}

/// How to write a recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WriteOptions {
    /// Unit of the written coordinates (the model frame's axes are kept: Y up, X forward).
    pub units: LengthUnit,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            units: LengthUnit::M,
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> FileError + '_ {
    move |source| FileError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn format_of(path: &Path) -> Result<Format, FileError> {
    Format::from_path(path).ok_or_else(|| FileError::UnknownFormat {
        path: path.display().to_string(),
    })
}

/// Reads a C3D, TRC or CSV file (by extension) into model units.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Recording, FileError> {
    let format = format_of(path)?;
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    read_bytes(&bytes, format, opts).map_err(|e| e.at(path))
}

/// Reads a recording and its force plates (a C3D's `FORCE_PLATFORM`; none for other formats).
pub fn read_with_plates(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Recording, ForcePlates), FileError> {
    let format = format_of(path)?;
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let rec = read_bytes(&bytes, format, opts).map_err(|e| e.at(path))?;
    let plates = match format {
        Format::C3d => c3d::force_plates(&bytes, &rec).map_err(|e| FormatError::C3d(e).at(path))?,
        _ => ForcePlates::none(&rec.source.conversion),
    };
    Ok((rec, plates))
}

/// Reads a recording from memory.
pub fn read_bytes(
    bytes: &[u8],
    format: Format,
    opts: &ReadOptions,
) -> Result<Recording, FormatError> {
    match format {
        Format::C3d => c3d::read(bytes, opts).map_err(FormatError::C3d),
        Format::Trc => trc::read(bytes, opts).map_err(FormatError::Trc),
        Format::Csv => csv::read(bytes, opts).map_err(FormatError::Csv),
        Format::Journal => crate::recorder::read_journal_bytes(bytes)
            .map(|(rec, _)| rec)
            .map_err(|e| FormatError::Journal(Box::new(e))),
    }
}

/// A format error not yet tied to a path.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error(transparent)]
    C3d(c3d::C3dError),
    #[error(transparent)]
    Trc(trc::TrcError),
    #[error(transparent)]
    Csv(csv::CsvError),
    #[error(transparent)]
    Journal(Box<crate::recorder::RecorderError>),
}

impl FormatError {
    fn at(self, path: &Path) -> FileError {
        let path = path.display().to_string();
        match self {
            FormatError::C3d(source) => FileError::C3d { path, source },
            FormatError::Trc(source) => FileError::Trc { path, source },
            FormatError::Csv(source) => FileError::Csv { path, source },
            FormatError::Journal(source) => FileError::Journal { path, source },
        }
    }
}

/// Writes a recording as C3D, TRC or CSV (by extension), in metres.
pub fn write(path: &Path, rec: &Recording) -> Result<(), FileError> {
    write_with(path, rec, &WriteOptions::default())
}

/// Writes a recording with explicit options. The file is written whole, then renamed into
/// place, so a failed write never leaves a half file under the target name.
pub fn write_with(path: &Path, rec: &Recording, opts: &WriteOptions) -> Result<(), FileError> {
    let format = format_of(path)?;
    rec.validate()?;
    let bytes = match format {
        Format::C3d => c3d::write(rec, opts).map_err(FormatError::C3d),
        Format::Trc => {
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok(trc::write(rec, opts, &name))
        }
        Format::Csv => Ok(csv::write(rec)),
        Format::Journal => {
            return Err(FileError::ReadOnlyFormat {
                path: path.display().to_string(),
            });
        }
    }
    .map_err(|e| e.at(path))?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, &bytes).map_err(io_err(path))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}
