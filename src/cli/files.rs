//! `bipmirror recover`, `inspect` and `convert`: the recorder's journal to C3D, a description of
//! a recording (header, rate, units and axes conversion, labels with missing counts, which
//! markers of the marker set were found, missing or unused, analog, force plates, events), and
//! conversion between C3D, TRC and CSV by extension.

use super::{CliError, CliResult};
use bip_capture::files::{self, Axis, LengthUnit, ReadOptions, WriteOptions};
use bip_capture::recorder::{self, RecordingSummary};
use bip_model::{MarkerSet, Model, SetMatch};
use std::path::PathBuf;

/// How to read coordinates a file does not describe (or to override what it says).
#[derive(clap::Args, Clone, Default)]
pub struct ReadArgs {
    /// Lab up axis (+X, -X, +Y, -Y, +Z, -Z); default: the file's (C3D POINT:Y_SCREEN), else +Z for C3D, +Y for TRC/CSV.
    #[arg(long, value_name = "AXIS")]
    pub up: Option<Axis>,
    /// Lab forward axis; default: the file's (C3D POINT:X_SCREEN), else +X (+Y when up is along X).
    #[arg(long, value_name = "AXIS")]
    pub forward: Option<Axis>,
    /// Length unit of the coordinates (m, cm, mm); default: the file's (C3D POINT:UNITS, TRC Units), else mm (C3D/TRC) or m (CSV).
    #[arg(long, value_name = "UNIT")]
    pub units: Option<LengthUnit>,
}

impl ReadArgs {
    pub fn options(&self) -> ReadOptions {
        ReadOptions {
            up_axis: self.up,
            forward_axis: self.forward,
            units: self.units,
        }
    }
}

#[derive(clap::Args)]
pub struct RecoverArgs {
    /// Journal of an interrupted recording.
    pub journal: PathBuf,
    /// C3D file to write (default: the journal's path with extension .c3d).
    #[arg(short, long, value_name = "FILE.c3d")]
    pub output: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct InspectArgs {
    /// A C3D, TRC or CSV file, or a recorder journal (.journal, .bipj).
    pub file: PathBuf,
    /// Print the description as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Marker set to compare the labels with: a built-in name (plug-in-gait, opensim-gait2354,
    /// joint-centres, report13, all19) or a set file; detected from the labels when omitted.
    #[arg(long)]
    pub markers: Option<String>,
    #[command(flatten)]
    pub read: ReadArgs,
}

#[derive(clap::Args)]
pub struct ConvertArgs {
    /// Input recording (C3D, TRC or CSV, by extension).
    pub input: PathBuf,
    /// Output recording (C3D, TRC or CSV, by extension); written in model axes (Y up, X forward).
    pub output: PathBuf,
    /// Unit of the written coordinates (m or mm; CSV is always m).
    #[arg(long = "out-units", value_name = "UNIT", default_value = "m")]
    pub out_units: LengthUnit,
    #[command(flatten)]
    pub read: ReadArgs,
}

pub fn recover(a: RecoverArgs) -> CliResult {
    let output = a.output.unwrap_or_else(|| a.journal.with_extension("c3d"));
    if output == a.journal {
        return Err(format!("output {} would overwrite the journal", output.display()).into());
    }
    let s = recorder::recover(&a.journal, &output)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        print_summary(&s);
    }
    Ok(())
}

fn print_summary(s: &RecordingSummary) {
    println!(
        "recovered {} frames ({:.3} s at {} Hz, {} labels, {} missing positions, {} gap frames) into {}",
        s.frames,
        s.duration_s,
        s.rate_hz,
        s.labels,
        s.missing,
        s.gap_frames,
        s.c3d.display()
    );
    if s.unfilled_gap_frames > 0 {
        println!(
            "warning: {} lost frames not filled (a gap over a minute, or too many to fill)",
            s.unfilled_gap_frames
        );
    }
    println!(
        "journal tail: {:?} ({} bytes after the last good record dropped)",
        s.tail, s.dropped_bytes
    );
}

#[derive(serde::Serialize)]
struct LabelReport<'a> {
    label: &'a str,
    original: &'a str,
    missing: usize,
}

#[derive(serde::Serialize)]
struct AnalogReport<'a> {
    channels: usize,
    rate_hz: f64,
    samples_per_frame: usize,
    samples: usize,
    labels: &'a [String],
}

/// How the labels fit a marker set: the one given with `--markers`, else the built-in set
/// detected from the labels, else the closest built-in set.
#[derive(serde::Serialize)]
struct MarkerSetReport {
    /// `markers` (given with --markers), `detected`, or `closest` (no built-in set fits).
    chosen: &'static str,
    /// Every required marker of the set is in the file.
    fits: bool,
    #[serde(flatten)]
    matching: SetMatch,
    /// When no built-in set fits: the closest ones and what they lack.
    note: Option<String>,
}

impl MarkerSetReport {
    fn new(markers: Option<&str>, labels: &[String]) -> Result<Self, CliError> {
        let model = Model::bip2000();
        if let Some(name) = markers {
            let matching = crate::pipeline::recording::named_set(name, &model)?.matching(labels);
            return Ok(MarkerSetReport {
                chosen: "markers",
                fits: matching.fits(),
                matching,
                note: None,
            });
        }
        let detection = MarkerSet::detect(labels, &model);
        let fits = detection.set.is_some();
        let note = (!fits).then(|| detection.explain());
        let matching = detection
            .ranking
            .into_iter()
            .next()
            .ok_or("no built-in marker set to compare the labels with")?;
        Ok(MarkerSetReport {
            chosen: if fits { "detected" } else { "closest" },
            fits,
            matching,
            note,
        })
    }

    /// The lines of the text report.
    fn lines(&self) -> Vec<String> {
        let m = &self.matching;
        let how = match self.chosen {
            "markers" => "given",
            other => other,
        };
        let verdict = if self.fits { "fits" } else { "does NOT fit" };
        let mut out = vec![format!(
            "marker set {} ({how}, {verdict}): {} found, {} required and {} optional missing, {} labels unused",
            m.set,
            m.found.len(),
            m.missing_required.len(),
            m.missing_optional.len(),
            m.unused.len()
        )];
        for (what, list) in [
            ("found", &m.found),
            ("missing (required)", &m.missing_required),
            ("missing (optional)", &m.missing_optional),
            ("unused", &m.unused),
        ] {
            if !list.is_empty() {
                out.push(format!("  {what:<19} {}", list.join(" ")));
            }
        }
        out.extend(self.note.iter().map(|n| format!("  {n}")));
        out
    }
}

#[derive(serde::Serialize)]
struct InspectReport<'a> {
    file: String,
    format: files::Format,
    details: &'a [(String, String)],
    rate_hz: f64,
    frames: usize,
    duration_s: f64,
    first_frame: u64,
    conversion: String,
    units: String,
    up_axis: String,
    forward_axis: String,
    units_from: files::Origin,
    axes_from: files::Origin,
    labels: Vec<LabelReport<'a>>,
    missing_total: usize,
    marker_set: MarkerSetReport,
    analog: Option<AnalogReport<'a>>,
    events: &'a [files::Event],
    force_plates: super::forces::PlatesReport,
    warnings: &'a [String],
}

pub fn inspect(a: InspectArgs) -> CliResult {
    let (rec, plates) = files::read_with_plates(&a.file, &a.read.options())?;
    let missing = rec.missing_per_label();
    let src = &rec.source;
    let report = InspectReport {
        file: a.file.display().to_string(),
        format: src.format,
        details: &src.details,
        rate_hz: rec.rate_hz,
        frames: rec.frames.len(),
        duration_s: rec.frames.len() as f64 / rec.rate_hz,
        first_frame: src.first_frame,
        conversion: src.conversion_summary(),
        units: src.conversion.unit.to_string(),
        up_axis: src.conversion.axes.up.to_string(),
        forward_axis: src.conversion.axes.forward.to_string(),
        units_from: src.units_from,
        axes_from: src.axes_from,
        labels: rec
            .labels
            .iter()
            .zip(&rec.original_labels)
            .zip(&missing)
            .map(|((label, original), &missing)| LabelReport {
                label,
                original,
                missing,
            })
            .collect(),
        missing_total: missing.iter().sum(),
        marker_set: MarkerSetReport::new(a.markers.as_deref(), &rec.labels)?,
        analog: rec.analog.as_ref().map(|an| AnalogReport {
            channels: an.channels(),
            rate_hz: an.rate_hz,
            samples_per_frame: an.samples_per_frame,
            samples: an.n_samples(),
            labels: &an.labels,
        }),
        events: &rec.events,
        force_plates: super::forces::PlatesReport::new(&plates, &rec),
        warnings: &src.warnings,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("file: {} ({:?})", report.file, report.format);
    for (k, v) in report.details {
        println!("  {k}: {v}");
    }
    println!(
        "rate: {} Hz; frames: {} ({:.3} s), first frame {}",
        report.rate_hz, report.frames, report.duration_s, report.first_frame
    );
    println!("conversion: {}", report.conversion);
    let n = report.frames.max(1) as f64;
    println!(
        "labels ({}), missing {} positions in all:",
        report.labels.len(),
        report.missing_total
    );
    for l in &report.labels {
        let renamed = if l.label != l.original.trim() {
            format!(" (file: {:?})", l.original)
        } else {
            String::new()
        };
        println!(
            "  {:<16} missing {:>6} ({:5.1} %){renamed}",
            l.label,
            l.missing,
            100.0 * l.missing as f64 / n
        );
    }
    for line in report.marker_set.lines() {
        println!("{line}");
    }
    match &report.analog {
        Some(an) => println!(
            "analog: {} channels at {} Hz ({} samples per frame, {} samples): {}",
            an.channels,
            an.rate_hz,
            an.samples_per_frame,
            an.samples,
            an.labels.join(" ")
        ),
        None => println!("analog: none"),
    }
    println!("events ({}):", report.events.len());
    for e in report.events {
        println!(
            "  {:>9.4} s  {:<8} {}{}",
            e.time_s,
            e.context,
            e.label,
            if e.description.is_empty() {
                String::new()
            } else {
                format!(" ({})", e.description)
            }
        );
    }
    println!("force plates ({}):", plates.plates.len());
    for line in report.force_plates.lines() {
        println!("  {line}");
    }
    for w in report.warnings {
        println!("warning: {w}");
    }
    Ok(())
}

pub fn convert(a: ConvertArgs) -> CliResult {
    let rec = files::read(&a.input, &a.read.options())?;
    files::write_with(&a.output, &rec, &WriteOptions { units: a.out_units })?;
    println!(
        "{} → {}: {} frames, {} labels, {} Hz; {}",
        a.input.display(),
        a.output.display(),
        rec.frames.len(),
        rec.labels.len(),
        rec.rate_hz,
        rec.source.conversion_summary()
    );
    Ok(())
}
