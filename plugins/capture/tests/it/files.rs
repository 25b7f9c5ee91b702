//! Files and recorder: C3D/TRC/CSV against the shared sample files and ezc3d / py `c3d`, and
//! the crash-safe recorder (a child process killed with SIGKILL mid-recording, failed writes).
//!
//! The interop tests need `pip install ezc3d c3d`; without them they print why they skip.

use bip_capture::files::{self, Axis, Format, LengthUnit, ReadOptions, Recording, WriteOptions};
// RECORDER_IMPORT
// MF_IMPORT
// P3_IMPORT
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
// ARC_IMPORT

/// The shared data folder (`BIPMIRROR_DATA` or `../shared/data` next to the work tree).
fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("BIPMIRROR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIP: shared data not found at {} (set BIPMIRROR_DATA)",
            dir.display()
        );
        None
    }
}

fn c3d_files(dir: &Path) -> Vec<PathBuf> {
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

fn python_has(modules: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        println!("SKIP: python3 with `{modules}` not available (pip install ezc3d c3d)");
    }
    ok
}

fn interop_script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/interop")
        .join(name)
}

/// Runs a dump script on files, one JSON object per file.
fn python_dump(script: &str, files: &[PathBuf]) -> Vec<Value> {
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
    if let Some(r) = d["rate"].as_f64() {
        if !close(rec.rate_hz, r, 1e-6) {
            bad.push(format!("rate {} vs {r}", rec.rate_hz));
        }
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
        if let Some(s) = s.as_f64() {
            if !close(ours, s, 1e-6) {
                bad.push(format!("sum of point {p}: {ours} vs {s}"));
            }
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
                if let Some(v) = v.as_f64() {
                    if !close(ours, v, 1e-5) {
                        bad.push(format!("analog sample {i} channel {c}: {ours} vs {v}"));
                    }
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
                let want = t[0].as_f64().unwrap() * 60.0 + t[1].as_f64().unwrap();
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

/// Files whose header lays out analog words that `ANALOG:USED` (0) disowns: ezc3d drops them
/// from the frame layout and so reads every frame after the first at the wrong offset. We
/// follow the header, whose layout fills the data section exactly and gives smooth trajectories.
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
    let Some(dir) = data_dir() else { return };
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
    let names: Vec<&str> = failed.iter().map(|(n, _)| n.as_str()).collect();
    assert!(names.contains(&"bad_parameter_section.c3d"), "{names:?}");
    assert!(failed.len() <= 2, "{failed:#?}");
}

#[test]
fn c3d_reading_agrees_with_ezc3d() {
    let Some(dir) = data_dir() else { return };
    if !python_has("ezc3d, numpy") {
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
    let Some(dir) = data_dir() else { return };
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
