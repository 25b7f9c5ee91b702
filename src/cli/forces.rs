//! `bipmirror forces` and `bipmirror events`: a C3D's force plates as a CSV of the ground
//! reaction (`time,plate,fx,fy,fz,cop_x,cop_y,cop_z,tz`, N, m, N·m, lab or model axes), and its
//! gait events as a CSV (`time,frame,context,label,description`); plus the plate summary that
//! `inspect` prints.

use super::CliResult;
use super::files::ReadArgs;
use bip_capture::files::plates::COP_THRESHOLD_N;
use bip_capture::files::{self, ForcePlates, PlateSample, Recording};
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ForcesArgs {
    /// A C3D file with force plates (FORCE_PLATFORM types 1 to 4).
    pub file: PathBuf,
    /// CSV to write: one row per analog sample per plate.
    #[arg(short, long, value_name = "FILE.csv")]
    pub output: PathBuf,
    /// Model axes (X forward, Y up, Z right) instead of the file's lab axes.
    #[arg(long)]
    pub model_axes: bool,
    /// One row per point frame (the mean of its analog samples) instead of per analog sample.
    #[arg(long)]
    pub per_frame: bool,
    /// Vertical force [N] below which the centre of pressure and free moment are left empty.
    #[arg(long, value_name = "N", default_value_t = COP_THRESHOLD_N)]
    pub cop_threshold: f64,
    #[command(flatten)]
    pub read: ReadArgs,
}

#[derive(clap::Args)]
pub struct EventsArgs {
    /// A recording with events (C3D `EVENT` group or header events).
    pub file: PathBuf,
    /// CSV to write (`time,frame,context,label,description`); without it, a table on stdout.
    #[arg(short, long, value_name = "FILE.csv")]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
}

pub fn forces(a: ForcesArgs) -> CliResult {
    if !(a.cop_threshold.is_finite() && a.cop_threshold >= 0.0) {
        return Err(format!("--cop-threshold {} is not a force ≥ 0 N", a.cop_threshold).into());
    }
    let (rec, lab) = files::read_with_plates(&a.file, &a.read.options())?;
    if lab.plates.is_empty() {
        return Err(format!("{}: no usable force plate", a.file.display()).into());
    }
    let mut fp = if a.model_axes {
        lab.to_model(&rec.source.conversion)
    } else {
        lab
    };
    fp.cop_threshold_n = a.cop_threshold;
    let rows = if a.per_frame {
        rec.frames.len()
    } else {
        fp.n_samples()
    };
    let at = |plate: usize, row: usize| {
        if a.per_frame {
            fp.at_frame(plate, row)
        } else {
            fp.sample(plate, row)
        }
    };
    let mut csv = String::from("time,plate,fx,fy,fz,cop_x,cop_y,cop_z,tz\n");
    for row in 0..rows {
        for (k, plate) in fp.plates.iter().enumerate() {
            let time = if a.per_frame {
                row as f64 / rec.rate_hz
            } else {
                row as f64 / fp.rate_hz
            };
            write_row(&mut csv, time, plate.number, at(k, row).as_ref());
        }
    }
    std::fs::write(&a.output, csv)
        .map_err(|e| format!("cannot write {}: {e}", a.output.display()))?;
    println!(
        "{}: {} plates, {rows} {} at {} Hz, {} axes → {}",
        a.file.display(),
        fp.plates.len(),
        if a.per_frame { "frames" } else { "samples" },
        if a.per_frame { rec.rate_hz } else { fp.rate_hz },
        if a.model_axes { "model" } else { "lab" },
        a.output.display()
    );
    for line in PlatesReport::new(&fp, &rec).lines() {
        println!("  {line}");
    }
    Ok(())
}

/// One CSV row; a sample whose channels are not finite has empty values, as has the centre of
/// pressure and free moment under the threshold.
fn write_row(csv: &mut String, time: f64, plate: usize, s: Option<&PlateSample>) {
    let cell = |v: Option<f64>| v.map(|v| format!("{v:.6}")).unwrap_or_default();
    let f = |i: usize| cell(s.map(|s| s.force[i]));
    let c = |i: usize| cell(s.and_then(|s| s.cop).map(|p| p[i]));
    let tz = cell(s.and_then(|s| s.free_moment));
    let _ = writeln!(
        csv,
        "{time:.6},{plate},{},{},{},{},{},{},{tz}",
        f(0),
        f(1),
        f(2),
        c(0),
        c(1),
        c(2)
    );
}

/// One plate as `inspect` and `forces` report it.
#[derive(serde::Serialize)]
pub struct PlateReport {
    pub number: usize,
    /// The C3D type (1 to 4).
    pub kind: u8,
    /// Centre of the top surface (m, lab axes).
    pub centre_m: [f64; 3],
    /// Labels of its analog channels.
    pub channels: Vec<String>,
    /// True when the channels give the ground reaction as they are (`Plate::sign` +1).
    pub channels_give_reaction: bool,
    pub peak_vertical_force_n: f64,
}

/// The plates of a recording, and warnings (plates left out and why, plates not level).
#[derive(serde::Serialize)]
pub struct PlatesReport {
    pub plates: Vec<PlateReport>,
    pub warnings: Vec<String>,
}

impl PlatesReport {
    pub fn new(fp: &ForcePlates, rec: &Recording) -> Self {
        let label = |c: usize| {
            rec.analog
                .as_ref()
                .and_then(|a| a.labels.get(c))
                .cloned()
                .unwrap_or_default()
        };
        let plates = fp
            .plates
            .iter()
            .enumerate()
            .map(|(k, p)| PlateReport {
                number: p.number,
                kind: p.kind.code(),
                centre_m: [p.centre.x, p.centre.y, p.centre.z],
                channels: p.channels.iter().map(|&c| label(c)).collect(),
                channels_give_reaction: p.sign > 0.0,
                peak_vertical_force_n: (0..fp.n_samples())
                    .filter_map(|s| fp.sample(k, s))
                    .map(|s| s.force.dot(&fp.up))
                    .fold(0.0, f64::max),
            })
            .collect();
        PlatesReport {
            plates,
            warnings: fp.warnings.clone(),
        }
    }

    /// One line per plate, and one per warning.
    pub fn lines(&self) -> Vec<String> {
        let plates = self.plates.iter().map(|p| {
            format!(
                "plate {}: type {}, centre ({:.4}, {:.4}, {:.4}) m, channels {}; {}; peak vertical force {:.1} N",
                p.number,
                p.kind,
                p.centre_m[0],
                p.centre_m[1],
                p.centre_m[2],
                p.channels.join(" "),
                if p.channels_give_reaction {
                    "channels give the reaction"
                } else {
                    "channels give the load on the plate (negated)"
                },
                p.peak_vertical_force_n
            )
        });
        let warnings = self.warnings.iter().map(|w| format!("warning: {w}"));
        plates.chain(warnings).collect()
    }
}

pub fn events(a: EventsArgs) -> CliResult {
    let rec = files::read(&a.file, &a.read.options())?;
    let frame = |t: f64| rec.source.first_frame as i64 + (t * rec.rate_hz).round() as i64;
    match &a.output {
        Some(out) => {
            let mut csv = String::from("time,frame,context,label,description\n");
            for e in &rec.events {
                let _ = writeln!(
                    csv,
                    "{:.6},{},{},{},{}",
                    e.time_s,
                    frame(e.time_s),
                    quote(&e.context),
                    quote(&e.label),
                    quote(&e.description)
                );
            }
            std::fs::write(out, csv).map_err(|e| format!("cannot write {}: {e}", out.display()))?;
            println!(
                "{}: {} events → {}",
                a.file.display(),
                rec.events.len(),
                out.display()
            );
        }
        None => {
            println!("{}: {} events", a.file.display(), rec.events.len());
            for e in &rec.events {
                println!(
                    "  {:>9.4} s  frame {:>6}  {:<8} {}",
                    e.time_s,
                    frame(e.time_s),
                    e.context,
                    e.label
                );
            }
        }
    }
    Ok(())
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn rows_leave_undefined_values_empty() {
        let mut csv = String::new();
        let s = PlateSample {
            time_s: 0.5,
            force: Vector3::new(1.0, -2.0, 700.25),
            moment: Vector3::zeros(),
            cop: Some(Point3::new(0.1, 0.2, 0.0)),
            free_moment: Some(-1.5),
        };
        write_row(&mut csv, 0.5, 2, Some(&s));
        write_row(
            &mut csv,
            0.5,
            2,
            Some(&PlateSample {
                cop: None,
                free_moment: None,
                ..s
            }),
        );
        write_row(&mut csv, 0.5, 1, None);
        assert_eq!(
            csv,
            "0.500000,2,1.000000,-2.000000,700.250000,0.100000,0.200000,0.000000,-1.500000\n\
             0.500000,2,1.000000,-2.000000,700.250000,,,,\n\
             0.500000,1,,,,,,,\n"
        );
        assert_eq!(quote("Foot Strike"), "Foot Strike");
        assert_eq!(quote("a, \"b\""), "\"a, \"\"b\"\"\"");
    }
}
