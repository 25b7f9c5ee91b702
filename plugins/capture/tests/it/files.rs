//! Files and recorder: C3D/TRC/CSV against the shared sample files and ezc3d / py `c3d`, and
//! the crash-safe recorder (a child process killed with SIGKILL mid-recording, failed writes).
//!
//! The interop tests need `pip install ezc3d c3d` and the shared data: without them they print
//! why they skip, and fail under `BIPMIRROR_STRICT=1` (CI).

use bip_capture::MarkerFrame;
use bip_capture::files::{
    self, Analog, Axis, Event, Format, LengthUnit, Origin, ReadOptions, Recording, WriteOptions,
};
use bip_capture::recorder::{self, Recorder, Tail};
use nalgebra::Point3;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;

/// Every C3D file under the shared data's `c3d/` and `walking/` folders, sorted.
pub fn c3d_files(dir: &Path) -> Vec<PathBuf> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(d) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if Format::from_path(&p) == Some(Format::C3d) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&dir.join("c3d"), &mut out);
    walk(&dir.join("walking"), &mut out);
    out.sort();
    out
}

/// Coordinates exactly as stored (file units, lab axes): identity conversion.
const RAW: ReadOptions = ReadOptions {
    up_axis: Some(Axis::Y),
    forward_axis: Some(Axis::X),
    units: Some(LengthUnit::M),
};

fn interop_script(name: &str) -> PathBuf {
    crate::package_dir().join("tests/interop").join(name)
}

/// Runs a dump script on files, one JSON object per file.
pub fn python_dump(script: &str, files: &[PathBuf]) -> Vec<Value> {
    let out = Command::new("python3")
        .arg(interop_script(script))
        .args(files)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Compares one recording (read with [`RAW`]) with an ezc3d-style dump; returns mismatches.
fn compare(rec: &Recording, d: &Value) -> Vec<String> {
    let mut bad = Vec::new();
    let labels: Vec<String> = d["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap().to_string())
        .collect();
    if rec.labels.len() != d["n_points"].as_u64().unwrap() as usize {
        bad.push(format!("points {} vs {}", rec.labels.len(), d["n_points"]));
        return bad;
    }
    if rec.frames.len() != d["n_frames"].as_u64().unwrap() as usize {
        bad.push(format!("frames {} vs {}", rec.frames.len(), d["n_frames"]));
        return bad;
    }
    let ours: Vec<String> = rec
        .original_labels
        .iter()
        .map(|l| l.trim().to_string())
        .collect();
    if ours[..labels.len()] != labels[..] {
        bad.push("labels differ".into());
    }
    if let Some(r) = d["rate"].as_f64()
        && !close(rec.rate_hz, r, 1e-6)
    {
        bad.push(format!("rate {} vs {r}", rec.rate_hz));
    }
    let missing: Vec<u64> = d["missing"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let our_missing: Vec<u64> = rec.missing_per_label().iter().map(|&m| m as u64).collect();
    if missing != our_missing {
        let n: u64 = missing.iter().sum();
        let o: u64 = our_missing.iter().sum();
        bad.push(format!(
            "missing per label differs (ezc3d {n} in all, ours {o})"
        ));
    }
    for (k, f) in d["sample_frames"].as_array().unwrap().iter().enumerate() {
        let f = f.as_u64().unwrap() as usize;
        for (p, v) in d["frames"][k].as_array().unwrap().iter().enumerate() {
            let ours = rec.frames[f].markers[p];
            match (v.as_array(), ours) {
                (None, None) => {}
                (Some(xyz), Some(o)) => {
                    let e: Vec<f64> = xyz.iter().map(|c| c.as_f64().unwrap_or(f64::NAN)).collect();
                    if !(close(o.x, e[0], 1e-6) && close(o.y, e[1], 1e-6) && close(o.z, e[2], 1e-6))
                    {
                        bad.push(format!("frame {f} point {p}: {o:?} vs {e:?}"));
                    }
                }
                (e, o) => bad.push(format!(
                    "frame {f} point {p}: validity {} vs {}",
                    o.is_some(),
                    e.is_some()
                )),
            }
        }
    }
    for (p, s) in d["sums"].as_array().unwrap().iter().enumerate() {
        let ours: f64 = rec
            .frames
            .iter()
            .filter_map(|f| f.markers[p])
            .map(|q| q.x + q.y + q.z)
            .sum();
        if let Some(s) = s.as_f64()
            && !close(ours, s, 1e-6)
        {
            bad.push(format!("sum of point {p}: {ours} vs {s}"));
        }
    }
    let channels = d["analog_channels"].as_u64().unwrap() as usize;
    let samples = d["analog_samples"].as_u64().unwrap() as usize;
    let (oc, os) = rec
        .analog
        .as_ref()
        .map(|a| (a.channels(), a.n_samples()))
        .unwrap_or((0, 0));
    if channels > 0 && (oc, os) != (channels, samples) {
        bad.push(format!("analog {oc}x{os} vs {channels}x{samples}"));
    } else if let Some(a) = &rec.analog {
        for s in d["analog_sample"].as_array().unwrap() {
            let i = s["index"].as_u64().unwrap() as usize;
            for (c, v) in s["values"].as_array().unwrap().iter().enumerate() {
                let ours = a.value(i, c).unwrap();
                if let Some(v) = v.as_f64()
                    && !close(ours, v, 1e-5)
                {
                    bad.push(format!("analog sample {i} channel {c}: {ours} vs {v}"));
                }
            }
        }
    }
    if let Some(ev) = d["events"].as_object().filter(|e| !e.is_empty()) {
        let labels = ev["labels"].as_array().unwrap();
        let times = ev["times"].as_array().unwrap();
        let contexts = ev["contexts"].as_array().unwrap();
        if rec.events.len() != labels.len().min(times.len()) {
            bad.push(format!("{} events vs {}", rec.events.len(), labels.len()));
        } else {
            for (i, e) in rec.events.iter().enumerate() {
                let t = times[i].as_array().unwrap();
                // Ours count from the first stored frame (ezc3d's first_frame is 0-based).
                let shift = d["first_frame"].as_f64().unwrap_or(0.0) / rec.rate_hz;
                let want = t[0].as_f64().unwrap() * 60.0 + t[1].as_f64().unwrap() - shift;
                if e.label != labels[i].as_str().unwrap()
                    || e.context != contexts.get(i).and_then(|c| c.as_str()).unwrap_or("")
                    || !close(e.time_s, want, 1e-6)
                {
                    bad.push(format!("event {i}: {e:?} vs {} {want}", labels[i]));
                }
            }
        }
    }
    bad
}

/// Files whose header lays out 6 analog words per frame (`ANALOG:USED` says 6 too) but that have
/// no `ANALOG:RATE`: ezc3d takes the rate as 0, so no analog sample per frame, sets `USED` to 0,
/// drops the words from the frame layout and so reads every frame after the first at the wrong
/// offset. We follow the header, whose layout fills the data section exactly and gives smooth
/// trajectories.
const EZC3D_MISALIGNED: [&str; 2] = ["dynamic.C3D", "type1.C3D"];

/// Fraction of frame-to-frame steps longer than `limit` (file units) over all points.
fn jump_fraction(rec: &Recording, limit: f64) -> f64 {
    let (mut steps, mut jumps) = (0usize, 0usize);
    for w in rec.frames.windows(2) {
        for (a, b) in w[0].markers.iter().zip(&w[1].markers) {
            if let (Some(a), Some(b)) = (a, b) {
                steps += 1;
                jumps += usize::from((a - b).norm() > limit);
            }
        }
    }
    jumps as f64 / steps.max(1) as f64
}

/// Files on which ezc3d 1.7.2 spends 13 to 29 s before failing (both are broken or
/// non-standard, see SOURCES.md): left out of the ezc3d run to keep the test fast.
const EZC3D_SLOW_FAILURES: [&str; 2] = ["bad_parameter_section.c3d", "BKINtechnologies.c3d"];

#[test]
fn every_sample_reads_or_fails_cleanly() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let files = c3d_files(&dir);
    assert!(files.len() >= 50, "{} sample files", files.len());
    let mut failed = Vec::new();
    for f in &files {
        match files::read(f, &ReadOptions::default()) {
            Ok(rec) => {
                rec.validate().unwrap();
                for fr in &rec.frames {
                    assert!(
                        fr.markers
                            .iter()
                            .flatten()
                            .all(|p| p.coords.iter().all(|v| v.is_finite()))
                    );
                }
            }
            Err(e) => failed.push((
                f.file_name().unwrap().to_string_lossy().into_owned(),
                e.to_string(),
            )),
        }
    }
    println!("failed cleanly: {failed:#?}");
    // Only the corrupt parameter section is unreadable (every reader fails on it); the other
    // odd files (Dance.c3d, BKIN, phasespace, MIPS) read.
    let names: Vec<&str> = failed.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["bad_parameter_section.c3d"]);
    assert!(
        failed[0].1.contains("bad parameter section at byte"),
        "{}",
        failed[0].1
    );
}

#[test]
fn c3d_reading_agrees_with_ezc3d() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    if !bip_testkit::python(&["ezc3d", "numpy"]) {
        return;
    }
    let files: Vec<PathBuf> = c3d_files(&dir)
        .into_iter()
        .filter(|f| !EZC3D_SLOW_FAILURES.iter().any(|s| f.ends_with(s)))
        .collect();
    let dumps = python_dump("ezc3d_dump.py", &files);
    assert_eq!(dumps.len(), files.len());
    let (mut compared, mut problems) = (0, Vec::new());
    for (f, d) in files.iter().zip(&dumps) {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        if d["ok"] != Value::Bool(true) {
            println!("ezc3d cannot read {name}: {}", d["error"]);
            continue;
        }
        let rec = match files::read(f, &RAW) {
            Ok(r) => r,
            Err(e) => {
                problems.push(format!("{name}: ezc3d reads it, we fail: {e}"));
                continue;
            }
        };
        if d["n_points"] == 0 && !rec.labels.is_empty() {
            // phasespace_sample.c3d has no parameter section: ezc3d reports 0 points, we take
            // the header's counts (as py c3d does). Nothing else to compare.
            println!(
                "{name}: ezc3d 0 points, ours {} from the header",
                rec.labels.len()
            );
            continue;
        }
        if EZC3D_MISALIGNED.iter().any(|m| name == *m) {
            let frame0 = &d["frames"][0];
            for (p, v) in frame0.as_array().unwrap().iter().enumerate() {
                if let (Some(xyz), Some(o)) = (v.as_array(), rec.frames[0].markers[p]) {
                    assert!(
                        close(o.x, xyz[0].as_f64().unwrap(), 1e-6),
                        "{name} frame 0 point {p}"
                    );
                }
            }
            let j = jump_fraction(&rec, 100.0);
            assert!(j < 0.01, "{name}: {j} of steps jump > 100 mm");
            println!("{name}: ezc3d misaligns frames after the first; ours are smooth ({j} jumps)");
            continue;
        }
        let bad = compare(&rec, d);
        if bad.is_empty() {
            compared += 1;
        } else {
            problems.push(format!(
                "{name}: {}",
                bad.into_iter().take(5).collect::<Vec<_>>().join("; ")
            ));
        }
    }
    println!("agree with ezc3d on {compared} files");
    assert!(problems.is_empty(), "{problems:#?}");
    assert!(compared >= 40, "only {compared} files compared");
}

#[test]
fn sgi_and_dec_files_equal_their_intel_twins() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let c3d = dir.join("c3d/c3d.org");
    let twins = [
        (
            "sample01/Eb015pi.c3d",
            [
                "sample01/Eb015si.c3d",
                "sample01/Eb015vi.c3d",
                "sample01/Eb015pr.c3d",
            ],
        ),
        (
            "sample01/Eb015pr.c3d",
            [
                "sample01/Eb015sr.c3d",
                "sample01/Eb015vr.c3d",
                "sample08/TESTDPI.c3d",
            ],
        ),
        (
            "sample02/pc_int.c3d",
            [
                "sample02/sgi_int.c3d",
                "sample02/dec_int.c3d",
                "sample02/pc_real.c3d",
            ],
        ),
        (
            "sample02/pc_real.c3d",
            [
                "sample02/sgi_real.c3d",
                "sample02/dec_real.c3d",
                "sample02/dec_int.c3d",
            ],
        ),
    ];
    for (base, others) in twins {
        let a = files::read(&c3d.join(base), &RAW).unwrap();
        assert!(a.frames.len() > 80);
        for o in others {
            let b = files::read(&c3d.join(o), &RAW).unwrap();
            assert_eq!(a.labels, b.labels, "{o}");
            assert_eq!(a.frames.len(), b.frames.len(), "{o}");
            // dec_int.c3d's header lists 8 of the 9 events of its twins.
            assert!(
                !b.events.is_empty() && a.events.starts_with(&b.events),
                "{o}"
            );
            // Within one integer step (sample02's scale is 0.28 mm; its twins differ by a step here and there).
            for (fa, fb) in a.frames.iter().zip(&b.frames) {
                for (pa, pb) in fa.markers.iter().zip(&fb.markers) {
                    match (pa, pb) {
                        (Some(pa), Some(pb)) => assert!(
                            (pa - pb).amax() < 0.3,
                            "{o} frame {}: {pa} vs {pb}",
                            fa.frame_no
                        ),
                        (None, None) => {}
                        _ => panic!("{o}: validity differs at frame {}", fa.frame_no),
                    }
                }
            }
            let (aa, ab) = (a.analog.as_ref().unwrap(), b.analog.as_ref().unwrap());
            assert_eq!(aa.n_samples(), ab.n_samples(), "{o}");
            for s in (0..aa.n_samples()).step_by(7) {
                for c in 0..aa.channels() {
                    assert!(
                        (aa.value(s, c).unwrap() - ab.value(s, c).unwrap()).abs() < 1e-3,
                        "{o} analog {s} {c}"
                    );
                }
            }
        }
    }
}

/// A small recording with everything a writer must keep: gaps, analog, events.
fn sample_recording() -> Recording {
    let labels: Arc<[String]> = ["T01", "T05", "LHEE", "R.ASIS", "M5"]
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .into();
    let rate = 100.0;
    let frames = (0..120u64)
        .map(|i| {
            let mut f = MarkerFrame::empty(labels.clone(), i as f64 / rate, i);
            for (m, slot) in f.markers.iter_mut().enumerate() {
                if !(i as usize + m).is_multiple_of(9) {
                    let t = i as f64 / rate;
                    *slot = Some(Point3::new(
                        0.8 * t + 0.1 * m as f64,
                        0.9 + 0.05 * (t * 6.0).sin(),
                        -0.2 + 0.1 * m as f64,
                    ));
                }
            }
            f
        })
        .collect();
    let mut rec = Recording::new(labels, rate, frames, Format::C3d);
    let spf = 4;
    rec.analog = Some(Analog {
        labels: vec!["EMG1".into(), "FZ".into()],
        descriptions: vec!["left TA".into(), "plate 1".into()],
        units: vec!["V".into(), "N".into()],
        rate_hz: rate * spf as f64,
        samples_per_frame: spf,
        raw: (0..120 * spf * 2).map(|k| (k % 97) as f32 - 40.0).collect(),
        scale: vec![0.5, -2.0],
        offset: vec![3.0, 0.0],
        gen_scale: 0.25,
    });
    rec.events = vec![
        Event {
            label: "Foot Strike".into(),
            context: "Left".into(),
            description: "heel".into(),
            time_s: 0.31,
        },
        Event {
            label: "Foot Off".into(),
            context: "Right".into(),
            description: String::new(),
            time_s: 0.72,
        },
        Event {
            label: "Foot Strike".into(),
            context: "Right".into(),
            description: String::new(),
            time_s: 61.05,
        },
    ];
    rec
}

fn assert_same_frames(a: &Recording, b: &Recording, tol: f64) {
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.frames.len(), b.frames.len());
    assert!((a.rate_hz - b.rate_hz).abs() < 1e-4);
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        assert!(
            (fa.time - fb.time).abs() < 1e-6,
            "time {} vs {}",
            fa.time,
            fb.time
        );
        for (pa, pb) in fa.markers.iter().zip(&fb.markers) {
            match (pa, pb) {
                (Some(pa), Some(pb)) => assert!((pa - pb).norm() < tol, "{pa} vs {pb}"),
                (None, None) => {}
                _ => panic!("validity differs at {}", fa.time),
            }
        }
    }
}

#[test]
fn c3d_write_read_roundtrip_keeps_points_analog_events() {
    let dir = tempfile::tempdir().unwrap();
    let rec = sample_recording();
    for units in [LengthUnit::M, LengthUnit::Mm] {
        let path = dir.path().join(format!("out_{units}.c3d"));
        files::write_with(&path, &rec, &WriteOptions { units }).unwrap();
        let back = files::read(&path, &ReadOptions::default()).unwrap();
        assert_eq!(back.source.units_from, Origin::File);
        assert_eq!(back.source.axes_from, Origin::File);
        assert_eq!(back.source.conversion.unit, units);
        assert_same_frames(&rec, &back, 1e-6);
        assert_eq!(back.analog, rec.analog);
        assert_eq!(back.events.len(), 3);
        for (a, b) in rec.events.iter().zip(&back.events) {
            assert_eq!(
                (&a.label, &a.context, &a.description),
                (&b.label, &b.context, &b.description)
            );
            assert!((a.time_s - b.time_s).abs() < 1e-5);
        }
    }
}

#[test]
fn c3d_we_write_opens_in_ezc3d_and_py_c3d_with_same_values() {
    let dir = tempfile::tempdir().unwrap();
    let rec = sample_recording();
    let path = dir.path().join("ours.c3d");
    files::write(&path, &rec).unwrap();
    // Read back as stored (metres, model axes) so the dumps compare directly.
    let ours = files::read(&path, &RAW).unwrap();
    let mut checked = 0;
    for (modules, script) in [
        (["ezc3d", "numpy"], "ezc3d_dump.py"),
        (["c3d", "numpy"], "pyc3d_dump.py"),
    ] {
        if !bip_testkit::python(&modules) {
            continue;
        }
        let d = &python_dump(script, std::slice::from_ref(&path))[0];
        assert_eq!(d["ok"], Value::Bool(true), "{script}: {}", d["error"]);
        let bad = compare(&ours, d);
        assert!(bad.is_empty(), "{script}: {bad:#?}");
        assert_eq!(d["analog_channels"], 2, "{script}");
        assert_eq!(
            d["missing"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .sum::<u64>(),
            rec.missing_per_label().iter().sum::<usize>() as u64
        );
        checked += 1;
    }
    println!("checked by {checked} Python readers");
}

#[test]
fn trc_and_csv_roundtrip() {
    let dir = tempfile::tempdir().unwrap();
    let rec = sample_recording();
    for name in ["a.trc", "a.csv"] {
        let path = dir.path().join(name);
        files::write(&path, &rec).unwrap();
        let back = files::read(&path, &ReadOptions::default()).unwrap();
        assert_same_frames(&rec, &back, 1e-9);
    }
    let trc = dir.path().join("mm.trc");
    files::write_with(
        &trc,
        &rec,
        &WriteOptions {
            units: LengthUnit::Mm,
        },
    )
    .unwrap();
    let text = std::fs::read_to_string(&trc).unwrap();
    assert!(text.lines().nth(2).unwrap().contains("\tmm\t"));
    let back = files::read(&trc, &ReadOptions::default()).unwrap();
    assert_eq!(back.source.units_from, Origin::File);
    assert_same_frames(&rec, &back, 1e-9);
    // Overriding the axes is explicit and shows in the summary.
    let opts = ReadOptions {
        up_axis: Some(Axis::Z),
        ..ReadOptions::default()
    };
    let z = files::read(&trc, &opts).unwrap();
    assert_eq!(z.source.axes_from, Origin::Option);
    assert!(
        z.source.conversion_summary().contains("+Z up"),
        "{}",
        z.source.conversion_summary()
    );
    let (p, q) = (
        rec.frames[1].markers[1].unwrap(),
        z.frames[1].markers[1].unwrap(),
    );
    assert!((q - Point3::new(p.x, p.z, -p.y)).norm() < 1e-9);
}

/// `text` with cell `column` (1-based) of line `line` (1-based) replaced by `cell`.
fn with_cell(text: &str, sep: char, line: usize, column: usize, cell: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<&str> = lines[line - 1].split(sep).collect();
    cells[column - 1] = cell;
    lines[line - 1] = cells.join(&sep.to_string());
    lines.join("\n") + "\n"
}

/// A malformed row is an error naming the file, the line and the column (as counted in the
/// file, blank lines included); a TRC whose tabs became runs of spaces reads the same; a quoted
/// CSV header cell is one cell.
#[test]
fn malformed_rows_name_the_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = sample_recording();
    for (name, sep, line) in [("bad.trc", '\t', 9), ("bad.csv", ',', 4)] {
        let path = dir.path().join(name);
        files::write(&path, &rec).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, with_cell(&text, sep, line, 4, "0.5e")).unwrap();
        let e = files::read(&path, &ReadOptions::default()).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with(&path.display().to_string())
                && msg.ends_with(&format!("line {line}, column 4: \"0.5e\" is not a number")),
            "{msg}"
        );
        // A row cut short of its markers reads them as missing, as before.
        let short: String = text
            .lines()
            .enumerate()
            .map(|(k, l)| {
                if k + 1 == line {
                    l.split(sep)
                        .take(3)
                        .collect::<Vec<_>>()
                        .join(&sep.to_string())
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(&path, short).unwrap();
        let back = files::read(&path, &ReadOptions::default()).unwrap();
        let row = if name.ends_with("trc") {
            line - 7
        } else {
            line - 2
        };
        assert!(back.frames[row].markers.iter().all(Option::is_none));
        assert_eq!(back.frames.len(), rec.frames.len());
    }

    // Runs of spaces instead of tabs (every marker present: spaces cannot mark a gap).
    for f in &mut rec.frames {
        for (m, p) in f.markers.iter_mut().enumerate() {
            p.get_or_insert(Point3::new(0.1 * m as f64, 1.0, f.time));
        }
    }
    let tabs = dir.path().join("tabs.trc");
    files::write(&tabs, &rec).unwrap();
    let spaced = dir.path().join("spaces.trc");
    let text = std::fs::read_to_string(&tabs).unwrap();
    std::fs::write(&spaced, text.replace('\t', "   ")).unwrap();
    let (a, b) = (
        files::read(&tabs, &ReadOptions::default()).unwrap(),
        files::read(&spaced, &ReadOptions::default()).unwrap(),
    );
    assert_same_frames(&a, &b, 1e-12);

    let quoted = dir.path().join("quoted.csv");
    std::fs::write(
        &quoted,
        "\"time\",\"a,b_x\",\"a,b_y\",\"a,b_z\"\n0,1,2,3\n0.5,1,2,\n",
    )
    .unwrap();
    let q = files::read(&quoted, &ReadOptions::default()).unwrap();
    assert_eq!(q.labels[0], "a,b");
    assert_eq!(q.frames[0].markers[0], Some(Point3::new(1.0, 2.0, 3.0)));
    assert_eq!(q.frames[1].markers[0], None);
}

#[test]
fn opensim_trc_reads_in_metres_y_up() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let rec = files::read(
        &dir.join("walking/opensim-gait2354/subject01_walk1.trc"),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(
        (rec.labels.len(), rec.frames.len(), rec.rate_hz),
        (41, 151, 60.0)
    );
    assert_eq!(rec.labels[0], "R.ASIS");
    assert_eq!(rec.source.units_from, Origin::File);
    let p = rec.frames[0].markers[0].unwrap();
    assert!(
        (p - Point3::new(0.61724762, 1.05527502, 0.17078198)).norm() < 1e-9,
        "{p}"
    );
}

#[test]
fn walking_c3d_matches_its_reference_trc_after_conversion() {
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let base = dir.join("walking/opensim-core-c3d");
    for n in [2, 5] {
        let c3d = files::read(
            &base.join(format!("walking{n}.c3d")),
            &ReadOptions::default(),
        )
        .unwrap();
        // The C3D says Z up (POINT:Y_SCREEN +Z), X forward, mm.
        assert_eq!(
            (c3d.source.units_from, c3d.source.axes_from),
            (Origin::File, Origin::File)
        );
        assert_eq!(c3d.source.conversion.axes.up, Axis::Z);
        // The Mokka export keeps the lab frame but cannot say so: tell the reader.
        let opts = ReadOptions {
            up_axis: Some(Axis::Z),
            forward_axis: Some(Axis::X),
            units: None,
        };
        let trc = files::read(
            &base.join(format!("reference/std_walking{n}_markers.trc")),
            &opts,
        )
        .unwrap();
        assert_eq!(trc.labels, c3d.labels);
        let (mut compared, mut missing) = (0, 0);
        for row in &trc.frames {
            let i = (row.time * c3d.rate_hz).round() as usize;
            let f = &c3d.frames[i];
            for (a, b) in row.markers.iter().zip(&f.markers) {
                match (a, b) {
                    // 5 significant digits in the export: 0.05 mm on metres-scale values.
                    (Some(a), Some(b)) => assert!(
                        (a - b).amax() < 1e-4 * (1.0 + b.coords.amax()),
                        "walking{n} t={}: {a} vs {b}",
                        row.time
                    ),
                    (None, None) => missing += 1,
                    _ => panic!("walking{n} t={}: validity differs", row.time),
                }
                compared += 1;
            }
        }
        assert!(compared > 4000 && missing > 0, "{compared} {missing}");
        // Z-up lab → Y-up model: a standing subject's markers are above the floor in model Y.
        let heights: Vec<f64> = c3d
            .frames
            .iter()
            .flat_map(|f| f.markers.iter().flatten().map(|p| p.y))
            .collect();
        let mean = heights.iter().sum::<f64>() / heights.len() as f64;
        assert!((0.3..1.5).contains(&mean), "mean marker height {mean} m");
    }
}

fn child_labels() -> Arc<[String]> {
    (1..=5)
        .map(|i| format!("T{i:02}"))
        .collect::<Vec<_>>()
        .into()
}

/// Frame `i` of the child recorder: a known pattern with some markers missing.
fn child_frame(labels: &Arc<[String]>, i: u64) -> MarkerFrame {
    let mut f = MarkerFrame::empty(labels.clone(), i as f64 / 600.0, i);
    for (m, slot) in f.markers.iter_mut().enumerate() {
        if !(i + m as u64).is_multiple_of(7) {
            *slot = Some(Point3::new(
                1e-3 * i as f64 + m as f64,
                0.1 * m as f64,
                -1e-4 * i as f64,
            ));
        }
    }
    f
}

const CHILD_ENV: &str = "BIPMIRROR_RECORDER_CHILD";

#[test]
#[ignore = "helper: the recorder tests run it as a child process (it records until killed)"]
fn recorder_child_process() {
    let Some(journal) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let labels = child_labels();
    let mut rec = Recorder::create(Path::new(&journal), labels.clone(), 600.0).unwrap();
    for i in 0..2_000_000u64 {
        match rec.push(&child_frame(&labels, i)) {
            Ok(()) => println!("pushed {}", i + 1),
            Err(e) => {
                println!("error: {e}");
                println!("again: {}", rec.push(&child_frame(&labels, i)).unwrap_err());
                return;
            }
        }
        if i % 16 == 0 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
}

fn spawn_child(journal: &Path, shell_prefix: Option<&str>) -> std::process::Child {
    let exe = std::env::current_exe().unwrap();
    let args = [
        "files::recorder_child_process",
        "--exact",
        "--ignored",
        "--nocapture",
        "--test-threads=1",
    ];
    let mut cmd = match shell_prefix {
        Some(prefix) => {
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(format!("{prefix}; exec \"$0\" \"$@\""))
                .arg(&exe)
                .args(args);
            c
        }
        None => {
            let mut c = Command::new(&exe);
            c.args(args);
            c
        }
    };
    cmd.env(CHILD_ENV, journal)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Checks the recovered C3D holds frames 0..n of the child pattern, exactly.
fn check_recovered(c3d: &Path, at_least: u64) -> u64 {
    let rec = files::read(c3d, &ReadOptions::default()).unwrap();
    let labels = child_labels();
    assert_eq!(rec.labels, labels);
    assert!(
        rec.frames.len() as u64 >= at_least,
        "{} frames recovered, {at_least} were pushed",
        rec.frames.len()
    );
    for (i, f) in rec.frames.iter().enumerate() {
        let want = child_frame(&labels, i as u64);
        for (a, b) in f.markers.iter().zip(&want.markers) {
            match (a, b) {
                (Some(a), Some(b)) => assert!(
                    (a - b).norm() < 1e-5 * (1.0 + b.coords.norm()),
                    "frame {i}: {a} vs {b}"
                ),
                (None, None) => {}
                _ => panic!("frame {i}: validity differs"),
            }
        }
    }
    rec.frames.len() as u64
}

#[test]
fn recorder_survives_kill_9_and_recovers_every_pushed_frame() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().unwrap();
    let journal = dir.path().join("live.bipj");
    let mut child = spawn_child(&journal, None);
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let mut pushed = 0;
    while pushed < 400 {
        let line = lines.next().expect("child ended early").unwrap();
        if let Some(n) = line.strip_prefix("pushed ") {
            pushed = n.parse().unwrap();
        }
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let c3d = dir.path().join("recovered.c3d");
    let summary = recorder::recover(&journal, &c3d).unwrap();
    assert!(
        matches!(summary.tail, Tail::Clean | Tail::Torn),
        "{summary:?}"
    );
    let n = check_recovered(&c3d, pushed);
    assert_eq!(summary.frames, n);
    // `files::read` (so `bipmirror inspect`) reads the journal itself too.
    let direct = files::read(&journal, &ReadOptions::default()).unwrap();
    assert_eq!(
        (direct.frames.len() as u64, direct.source.format),
        (n, Format::Journal)
    );
    assert!(matches!(
        files::write(&journal, &direct),
        Err(files::FileError::ReadOnlyFormat { .. })
    ));
    println!(
        "pushed ≥ {pushed} before SIGKILL, recovered {n} ({:?} tail)",
        summary.tail
    );
}

#[test]
fn failed_write_stops_recording_and_keeps_what_was_written() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().unwrap();
    let journal = dir.path().join("full.bipj");
    // File size limit (SIGXFSZ ignored, so write(2) fails with EFBIG), like a disk filling up.
    let mut child = spawn_child(&journal, Some("trap '' XFSZ; ulimit -f 64"));
    let (mut pushed, mut error, mut again) = (0, String::new(), String::new());
    for line in std::io::BufReader::new(child.stdout.take().unwrap()).lines() {
        let line = line.unwrap();
        if let Some(n) = line.strip_prefix("pushed ") {
            pushed = n.parse().unwrap();
        } else if let Some(e) = line.strip_prefix("error: ") {
            error = e.to_string();
        } else if let Some(e) = line.strip_prefix("again: ") {
            again = e.to_string();
        }
    }
    assert!(child.wait().unwrap().success());
    assert!(
        error.contains("recording stopped") && error.contains(&format!("after {pushed} frames")),
        "{error}"
    );
    assert!(again.contains("stopped earlier"), "{again}");
    let c3d = dir.path().join("kept.c3d");
    let summary = recorder::recover(&journal, &c3d).unwrap();
    assert_eq!(summary.frames, pushed);
    assert_eq!(check_recovered(&c3d, pushed), pushed);
    println!(
        "write failed after {pushed} frames ({error}); recovered all, tail {:?}",
        summary.tail
    );
}

#[test]
fn recorder_cannot_create_on_full_or_missing_paths() {
    let labels = child_labels();
    if Path::new("/dev/full").exists() {
        let e = Recorder::create(Path::new("/dev/full"), labels.clone(), 600.0)
            .err()
            .expect("/dev/full accepted");
        assert!(e.to_string().contains("/dev/full"), "{e}");
    }
    let e = Recorder::create(Path::new("/nonexistent-dir/x.bipj"), labels.clone(), 600.0)
        .err()
        .unwrap();
    assert!(e.to_string().contains("cannot create journal"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    assert!(Recorder::create(&dir.path().join("x"), labels, 0.0).is_err());
}

#[test]
fn recorder_finish_writes_c3d_and_fills_frame_gaps() {
    let dir = tempfile::tempdir().unwrap();
    let labels = child_labels();
    let journal = dir.path().join("j.bipj");
    let mut rec = Recorder::create(&journal, labels.clone(), 600.0).unwrap();
    for i in (0..50).chain(53..60) {
        rec.push(&child_frame(&labels, i)).unwrap();
    }
    let bad = MarkerFrame::empty(Arc::from(vec!["X".to_string()]), 0.0, 99);
    assert!(rec.push(&bad).is_err());
    let renamed: Arc<[String]> = (1..=5).map(|i| format!("R{i}")).collect::<Vec<_>>().into();
    let e = rec.push(&MarkerFrame::empty(renamed, 0.0, 99)).unwrap_err();
    assert!(e.to_string().contains("labelled differently"), "{e}");
    let c3d = dir.path().join("out.c3d");
    let summary = rec.finish(&c3d).unwrap();
    assert_eq!(
        (summary.frames, summary.gap_frames, summary.tail),
        (60, 3, Tail::Clean)
    );
    assert!(!journal.exists(), "journal removed after finish");
    let back = files::read(&c3d, &ReadOptions::default()).unwrap();
    assert_eq!(back.frames.len(), 60);
    assert!(back.frames[51].markers.iter().all(Option::is_none));
    assert!(
        (back.frames[55].markers[2].unwrap() - child_frame(&labels, 55).markers[2].unwrap()).norm()
            < 1e-6
    );
}

/// Frame numbers are CRC-protected but not trusted: a journal whose numbers jump by 10^12 (at a
/// claimed 1 GHz) or sit at `u64::MAX` reads at once, without filling the jump.
#[test]
fn crafted_frame_number_jumps_are_not_filled() {
    let dir = tempfile::tempdir().unwrap();
    let labels = child_labels();
    let journal = dir.path().join("j.bipj");
    let mut rec = Recorder::create(&journal, labels.clone(), 1e9).unwrap();
    for i in [
        0,
        1_000_000_000_000,
        1_000_000_000_003,
        u64::MAX,
        u64::MAX,
        7,
    ] {
        let mut f = MarkerFrame::empty(labels.clone(), 0.0, i);
        f.markers[1] = Some(Point3::new(0.5, 1.0, -0.25));
        rec.push(&f).unwrap();
    }
    drop(rec);
    let (back, summary) = recorder::read_journal(&journal).unwrap();
    let budget = std::fs::metadata(&journal).unwrap().len() / labels.len() as u64;
    assert!(summary.gap_frames <= budget, "{summary:?}");
    assert_eq!(back.frames.len() as u64, 6 + summary.gap_frames);
    assert_eq!(
        summary.gap_frames + summary.unfilled_gap_frames,
        1_000_000_000_000 - 1 + 2 + (u64::MAX - 1_000_000_000_003 - 1)
    );
    // The two-frame gap within the budget is filled as before, and the whole converts to C3D.
    assert_eq!(summary.gap_frames, 2);
    let c3d = dir.path().join("j.c3d");
    assert_eq!(recorder::recover(&journal, &c3d).unwrap().frames, 8);
    assert_eq!(
        files::read(&c3d, &ReadOptions::default())
            .unwrap()
            .frames
            .len(),
        8
    );
}

#[test]
fn recover_stops_cleanly_at_a_corrupt_record() {
    let dir = tempfile::tempdir().unwrap();
    let labels = child_labels();
    let journal = dir.path().join("j.bipj");
    let mut rec = Recorder::create(&journal, labels.clone(), 600.0).unwrap();
    for i in 0..30 {
        rec.push(&child_frame(&labels, i)).unwrap();
    }
    drop(rec);
    let mut bytes = std::fs::read(&journal).unwrap();
    let len = bytes.len();
    bytes[len - 200] ^= 0x40; // inside one of the last records
    std::fs::write(&journal, &bytes).unwrap();
    let summary = recorder::recover(&journal, &dir.path().join("r.c3d")).unwrap();
    assert_eq!(summary.tail, Tail::Corrupt);
    assert!(summary.frames < 30 && summary.frames >= 27, "{summary:?}");
    assert!(summary.dropped_bytes > 0);
    std::fs::write(&journal, b"not a journal").unwrap();
    assert!(recorder::recover(&journal, &dir.path().join("r2.c3d")).is_err());
}

#[path = "../../examples/fuzz_readers/mutate.rs"]
mod mutate;

/// A short deterministic run of the fuzzer's mutations (the long runs are in docs/fuzzing.md):
/// every mutated file reads or fails with an error, never a panic; a C3D's force plates never
/// give a non-finite value.
#[test]
fn mutated_samples_never_panic() {
    use rand::SeedableRng;
    let Some(dir) = bip_testkit::shared_data() else {
        return;
    };
    let seeds = [
        (dir.join("c3d/c3d.org/sample02/pc_int.c3d"), Format::C3d),
        (dir.join("c3d/c3d.org/sample02/dec_real.c3d"), Format::C3d),
        (dir.join("c3d/c3d.org/sample02/sgi_int.c3d"), Format::C3d),
        (dir.join("c3d/ezc3d-testFiles/FP_Type3.c3d"), Format::C3d),
        (
            dir.join("walking/opensim-gait2354/subject01_walk1.trc"),
            Format::Trc,
        ),
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut ok, mut rejected) = (0, 0);
    for (path, format) in &seeds {
        let base = std::fs::read(path).unwrap();
        let runs = if *format == Format::Trc { 60 } else { 300 };
        for _ in 0..runs {
            let mut input = base.clone();
            mutate::mutate(&mut rng, &mut input, 2048, *format == Format::Trc);
            match files::read_bytes(&input, *format, &ReadOptions::default()) {
                Ok(rec) => {
                    ok += 1;
                    assert!(
                        rec.frames
                            .iter()
                            .all(|f| f.markers.len() == rec.labels.len())
                    );
                    if *format == Format::C3d {
                        let fp = files::c3d::force_plates(&input, &rec).unwrap();
                        for (k, s) in (0..fp.plates.len())
                            .flat_map(|k| (0..fp.n_samples()).map(move |s| (k, s)))
                        {
                            if let Some(p) = fp.sample(k, s) {
                                assert!(p.force.iter().chain(&p.moment).all(|v| v.is_finite()));
                            }
                        }
                    }
                }
                Err(_) => rejected += 1,
            }
        }
    }
    println!("mutated inputs: {ok} read, {rejected} rejected");
    assert!(ok > 0 && rejected > 0);
}

#[test]
fn c3d_with_more_than_65535_frames_roundtrips() {
    let labels: Arc<[String]> = vec!["A".to_string(), "B".to_string()].into();
    let n = 70_000u64;
    let frames = (0..n)
        .map(|i| {
            let mut f = MarkerFrame::empty(labels.clone(), i as f64 / 1000.0, i);
            f.markers[0] = Some(Point3::new(i as f64 * 1e-5, 1.0, 0.0));
            f
        })
        .collect();
    let rec = Recording::new(labels, 1000.0, frames, Format::C3d);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.c3d");
    files::write(&path, &rec).unwrap();
    let back = files::read(&path, &ReadOptions::default()).unwrap();
    assert_eq!(back.frames.len(), n as usize);
    let last = back.frames.last().unwrap().markers[0].unwrap();
    assert!((last.x - (n - 1) as f64 * 1e-5).abs() < 1e-6);
    if bip_testkit::python(&["ezc3d", "numpy"]) {
        let d = &python_dump("ezc3d_dump.py", std::slice::from_ref(&path))[0];
        assert_eq!(d["n_frames"], n, "ezc3d: {}", d["error"]);
    }
}

/// Sets 16-bit word `word` (1-based, as the C3D manual numbers them) of an Intel header.
fn set_header_word(bytes: &mut [u8], word: usize, v: u16) {
    bytes[2 * (word - 1)..2 * word].copy_from_slice(&v.to_le_bytes());
}

/// Sets the scalar int16 `ANALOG:USED` of a file our writer wrote (group 2, after `POINT`).
fn set_analog_used(bytes: &mut [u8], v: i16) {
    let at = bytes
        .windows(6)
        .position(|w| w == [4, 2, b'U', b'S', b'E', b'D'])
        .expect("ANALOG:USED");
    // name length, group id, "USED", offset (2 bytes), type 2, no dimensions, value.
    assert_eq!(&bytes[at + 8..at + 10], [2, 0]);
    bytes[at + 10..at + 12].copy_from_slice(&v.to_le_bytes());
}

fn read_c3d_bytes(bytes: &[u8]) -> Recording {
    files::read_bytes(bytes, Format::C3d, &ReadOptions::default()).unwrap()
}

/// Issue 8 §5: the header's analog words per frame disagree with `ANALOG:USED` × samples per
/// frame, and only the latter fills the data section (The MotionMonitor): the latter is right.
/// The opposite (`ANALOG:USED` 0 under a header layout that fills the data, as BTS writes) keeps
/// the header. ezc3d reads the first file as we do.
#[test]
fn c3d_analog_layout_is_the_one_that_fills_the_data_section() {
    let rec = sample_recording();
    let bytes = files::c3d::write(&rec, &WriteOptions::default()).unwrap();
    let (channels, spf) = (2, 4);
    let mut wrong_header = bytes.clone();
    set_header_word(&mut wrong_header, 3, (channels * spf * 3) as u16);
    let back = read_c3d_bytes(&wrong_header);
    assert_same_frames(&rec, &back, 1e-6);
    assert_eq!(back.analog, rec.analog);
    assert!(
        back.source
            .warnings
            .iter()
            .any(|w| w.contains("fills the data section")),
        "{:?}",
        back.source.warnings
    );
    // Before the fix the header's 24 words were trusted: fewer frames, analog read as points.
    let mut wrong_used = bytes.clone();
    set_analog_used(&mut wrong_used, 0);
    let back = read_c3d_bytes(&wrong_used);
    assert_same_frames(&rec, &back, 1e-6);
    assert_eq!(
        back.analog.as_ref().map(|a| a.raw.len()),
        Some(rec.analog.as_ref().unwrap().raw.len())
    );
    if bip_testkit::python(&["ezc3d", "numpy"]) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("motionmonitor-like.c3d");
        std::fs::write(&path, &wrong_header).unwrap();
        let ours = files::read(&path, &RAW).unwrap();
        let d = &python_dump("ezc3d_dump.py", std::slice::from_ref(&path))[0];
        assert_eq!(d["ok"], Value::Bool(true), "{}", d["error"]);
        let bad = compare(&ours, d);
        assert!(bad.is_empty(), "{bad:#?}");
    }
}

/// Issue 8 §5: a header first frame of 0 counts `last − 0 + 1` frames, or `POINT:FRAMES` when the
/// data section holds that many; the frames keep the file's numbering from 0.
#[test]
fn c3d_first_frame_zero_keeps_every_frame() {
    let rec = sample_recording();
    let n = rec.frames.len();
    let bytes = files::c3d::write(&rec, &WriteOptions::default()).unwrap();
    let mut zero_based = bytes.clone();
    set_header_word(&mut zero_based, 4, 0);
    set_header_word(&mut zero_based, 5, (n - 1) as u16);
    let back = read_c3d_bytes(&zero_based);
    assert_same_frames(&rec, &back, 1e-6);
    assert_eq!(back.source.first_frame, 0);
    assert_eq!(
        (back.frames[0].frame_no, back.frames[n - 1].frame_no),
        (0, n as u64 - 1)
    );
    assert!(
        back.source.warnings.is_empty(),
        "{:?}",
        back.source.warnings
    );
    // A header range of one frame (0..0) under POINT:FRAMES = n that the data holds: n frames.
    let mut frames_param = zero_based.clone();
    set_header_word(&mut frames_param, 5, 0);
    assert_same_frames(&rec, &read_c3d_bytes(&frames_param), 1e-6);
    // POINT:FRAMES beyond what the data holds is not taken: the header's count (capped) is.
    let cut = &zero_based[..zero_based.len() - 3 * 512];
    let short = read_c3d_bytes(cut);
    assert!(short.frames.len() < n && short.frames.len() > n - 20);
    // A file numbering from 1 still reads as before.
    assert_eq!(read_c3d_bytes(&bytes).source.first_frame, 1);
}
