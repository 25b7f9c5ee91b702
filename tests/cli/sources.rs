//! Live sources through the command line: `record` from the QTM and NatNet emulators (every
//! frame the server sent, in order, to a C3D that ezc3d opens), `floor` measuring a tilted
//! tracker's lab from a replayed recording, the simulation beside a network source across the
//! breaks of a looped recording, and the options every source shares refused cleanly when
//! wrong.

use super::bipmirror;
use bip_capture::files::{Format, ReadOptions, Recording};
use bip_capture::synthetic::{Subject, SubjectConfig};
use nalgebra::{Point3, Rotation3, Unit, Vector3};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;

/// An emulator run as the user runs it, killed when dropped.
struct Emulator {
    child: Child,
    addr: String,
}

impl Emulator {
    /// `bipmirror emulate --qtm|--natnet [extra]` on a free loopback port: its address, printed
    /// first.
    fn start(kind: &str, extra: &[&str]) -> Emulator {
        let mut child = Command::new(env!("CARGO_BIN_EXE_bipmirror"))
            .args([
                "emulate",
                kind,
                "--listen",
                "127.0.0.1:0",
                "--seconds",
                "60",
            ])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("run bipmirror emulate");
        let mut line = String::new();
        let stdout = child.stdout.take().expect("the emulator's stdout");
        BufReader::new(stdout)
            .read_line(&mut line)
            .expect("the emulator's address");
        Emulator {
            child,
            addr: line.trim().to_string(),
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("UTF-8 temp path")
}

/// The recording holds consecutive frames of the emulator's synthetic walk, starting wherever
/// the server was when the client joined: every position within `tol` of the subject's, except
/// the empty frames the recorder put where frames were lost (their count is returned).
fn is_the_walk(rec: &Recording, tol: f64) -> u64 {
    let mut subject = Subject::new(bip_model::Model::bip2000(), SubjectConfig::default())
        .expect("the emulator's subject");
    assert_eq!(&*rec.labels, &*subject.labels(), "labels");
    let first = &rec.frames[0];
    let distance = |a: &[Option<Point3<f64>>], b: &[Option<Point3<f64>>]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| match (p, q) {
                (Some(p), Some(q)) => (p - q).norm(),
                (None, None) => 0.0,
                _ => f64::INFINITY,
            })
            .fold(0.0, f64::max)
    };
    let start = (0..subject.len())
        .find(|&j| distance(&first.markers, &subject.frame(j).markers) < tol)
        .expect("the first recorded frame is a frame of the walk");
    let mut gaps = 0;
    for (k, f) in rec.frames.iter().enumerate() {
        if f.markers.iter().all(Option::is_none) {
            gaps += 1;
            continue;
        }
        let j = start + k as u64;
        let d = distance(&f.markers, &subject.frame(j).markers);
        assert!(d < tol, "recorded frame {k} is {d} m from walk frame {j}");
    }
    gaps
}

#[test]
fn record_from_qtm_and_natnet_keeps_every_frame_in_a_c3d_ezc3d_opens() {
    let dir = tempfile::tempdir().expect("temp dir");
    // NatNet both ways: unicast, and to a multicast group (on a free port) the client joins.
    let group = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| format!("239.255.42.99:{}", a.port()))
        .expect("a free port");
    let cases: [(&str, &[&str]); 3] = [
        ("--qtm", &[]),
        ("--natnet", &[]),
        ("--natnet", &["--multicast", &group]),
    ];
    for (case, (kind, extra)) in cases.into_iter().enumerate() {
        let emu = Emulator::start(kind, extra);
        let out = dir.path().join(format!("{case}{}.c3d", &kind[2..]));
        let run = bipmirror(&[
            "record",
            kind,
            &emu.addr,
            "--seconds",
            "2",
            "-o",
            path_str(&out),
            "--json",
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{kind}: {stderr}");
        let j: serde_json::Value = serde_json::from_slice(&run.stdout).expect("JSON figures");
        // TCP loses nothing; UDP datagrams may be lost on a loaded machine, but then every
        // one is reported and stands as an empty frame in the C3D: the recorder lost nothing.
        let lost = j["source"]["lost"].as_u64().expect("lost");
        let name = j["source"]["name"].as_str().unwrap_or_default();
        assert_eq!(
            name.contains(&format!("multicast {group}")),
            !extra.is_empty(),
            "{kind} {extra:?}: {name}"
        );
        if kind == "--qtm" {
            assert_eq!(lost, 0, "{kind}: {j}");
        }
        assert_eq!(
            j["recording"]["gap_frames"].as_u64(),
            Some(lost),
            "{kind}: {j}"
        );
        let frames = j["recording"]["frames"].as_u64().expect("frame count");
        // Two seconds at 600 Hz, less the time to connect on a loaded machine.
        assert!(frames > 300, "{kind}: {frames} frames");
        let rec = bip_capture::files::read(&out, &ReadOptions::default()).expect("our C3D");
        assert_eq!(rec.frames.len() as u64, frames, "{kind}");
        assert!(
            (rec.rate_hz - 600.0).abs() < 1e-9,
            "{kind}: {} Hz",
            rec.rate_hz
        );
        // f32 millimetres (QTM) or metres (NatNet) on the wire, float C3D on disk.
        assert_eq!(is_the_walk(&rec, 1e-4), lost, "{kind}");
        if !bip_testkit::python(&["ezc3d"]) {
            continue;
        }
        let dump = bip_testkit::workspace_dir().join("plugins/capture/tests/interop/ezc3d_dump.py");
        let py = Command::new("python3")
            .arg(&dump)
            .arg(&out)
            .output()
            .expect("run python3");
        assert!(
            py.status.success(),
            "{}",
            String::from_utf8_lossy(&py.stderr)
        );
        let e: serde_json::Value = serde_json::from_slice(&py.stdout).expect("ezc3d's JSON");
        assert_eq!(e["ok"], true, "{kind}: {e}");
        assert_eq!(e["n_frames"].as_u64(), Some(frames), "{kind}");
        let labels: Vec<String> = serde_json::from_value(e["labels"].clone()).expect("labels");
        assert_eq!(labels, rec.labels.to_vec(), "{kind}");
        assert!(
            e["missing"]
                .as_array()
                .expect("missing")
                .iter()
                .all(|m| m.as_u64() == Some(lost)),
            "{kind}: {e}"
        );
    }
}

/// A QTM and a NatNet server streaming a one-second walk over and over (the subject jumps
/// 1.2 m back every second): `run --headless` simulates beside the stream, starting again after
/// each break, and the robot neither falls nor needs forces of another order than beside the
/// built-in NDI source (231 N RMS, docs/performance.md; 57 kN RMS and 24 falls in 30 s when the
/// simulation tracked through the jumps).
#[test]
fn the_simulation_beside_a_network_source_starts_again_where_a_looped_walk_jumps() {
    let dir = tempfile::tempdir().expect("temp dir");
    let walk = dir.path().join("walk.c3d");
    let mut subject = Subject::new(bip_model::Model::bip2000(), SubjectConfig::default())
        .expect("the synthetic subject");
    let frames = (0..600).map(|k| subject.frame(k)).collect();
    let rec = Recording::new(subject.labels(), 600.0, frames, Format::C3d);
    bip_capture::files::write(&walk, &rec).expect("write the walk");
    for kind in ["--qtm", "--natnet"] {
        let emu = Emulator::start(kind, &["--recording", path_str(&walk)]);
        let run = bipmirror(&[
            "run",
            "--headless",
            kind,
            &emu.addr,
            "--seconds",
            "4",
            "--json",
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{kind}: {stderr}");
        let j: serde_json::Value = serde_json::from_slice(&run.stdout).expect("JSON figures");
        let sim = &j["simulation"];
        let figure = |key: &str| sim[key].as_f64().unwrap_or_else(|| panic!("{key}: {j}"));
        assert!(figure("restarts") >= 1.0, "{kind}: {j}");
        assert_eq!(figure("falls"), 0.0, "{kind}: {j}");
        assert!(figure("residual_n_rms") < 2000.0, "{kind}: {j}");
        assert!(figure("pelvis_rms_mm") < 50.0, "{kind}: {j}");
    }
}

/// A QTM server that drops the link every second and sends malformed packets: `record` says in
/// one line each time the link is lost (and why) and back, reconnects, and every frame lost on
/// the way is reported and stands as a gap frame in the C3D.
#[test]
fn record_says_when_the_link_is_lost_and_back_and_accounts_for_every_frame() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("faults.c3d");
    let emu = Emulator::start("--qtm", &["--faults", "malformed=100,disconnect=600"]);
    let run = bipmirror(&[
        "record",
        "--qtm",
        &emu.addr,
        "--seconds",
        "4",
        "-o",
        path_str(&out),
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let j: serde_json::Value = serde_json::from_slice(&run.stdout).expect("JSON figures");
    let reconnects = j["source"]["reconnects"].as_u64().expect("reconnects");
    assert!(reconnects >= 1, "{j}");
    assert!(j["source"]["corrupt"].as_u64() > Some(0), "{j}");
    assert_eq!(
        j["recording"]["gap_frames"].as_u64(),
        j["source"]["lost"].as_u64(),
        "{j}"
    );
    let lines = |what: &str| stderr.lines().filter(|l| l.contains(what)).count();
    assert!(lines(": link lost") >= 1, "{stderr}");
    assert!(lines("back (reconnection ") >= 1, "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn floor_measures_a_tilted_trackers_lab_and_every_source_takes_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    // A tracker turned and tilted: lab points seen in its frame (lab = model axes, metres).
    let rot = Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::new(0.2, 1.0, -0.4)), 0.9);
    let shift = Vector3::new(0.3, 0.8, -1.5);
    let seen = |p: Point3<f64>| rot * p + shift;
    let floor = [
        ("O", Point3::new(0.0, 0.0, 0.0)),
        ("F", Point3::new(1.2, 0.0, 0.0)),
        ("L", Point3::new(0.0, 0.0, -0.6)),
        ("X", Point3::new(0.8, 0.0, 0.5)),
    ];
    let head = Point3::new(0.5, 0.9, 0.1);
    let labels: Arc<[String]> = floor
        .iter()
        .map(|(n, _)| n.to_string())
        .chain(["HEAD".to_string()])
        .collect();
    let frames = (0..200)
        .map(|k| {
            let mut f = bip_capture::MarkerFrame::empty(labels.clone(), k as f64 / 100.0, k);
            for (slot, (_, p)) in f.markers.iter_mut().zip(floor) {
                *slot = Some(seen(p));
            }
            f.markers[4] = Some(seen(head));
            f
        })
        .collect();
    let rec = Recording::new(labels.clone(), 100.0, frames, Format::Trc);
    let trc = dir.path().join("floor.trc");
    bip_capture::files::write(&trc, &rec).expect("write the TRC");
    let lab = dir.path().join("lab.ron");
    let run = bipmirror(&[
        "floor",
        "--replay",
        path_str(&trc),
        "--replay-speed",
        "4",
        "--seconds",
        "1",
        "--floor",
        "O,F,L,X",
        "-o",
        path_str(&lab),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    // Recorded through the transform, the markers are back in the lab.
    let out = dir.path().join("in-lab.c3d");
    let run = bipmirror(&[
        "record",
        "--replay",
        path_str(&trc),
        "--replay-speed",
        "4",
        "--lab",
        path_str(&lab),
        "--seconds",
        "1",
        "-o",
        path_str(&out),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let back = bip_capture::files::read(&out, &ReadOptions::default()).expect("our C3D");
    assert!(back.frames.len() > 50, "{} frames", back.frames.len());
    for f in &back.frames {
        let got = f.markers[4].expect("the head marker");
        // TRC and C3D keep about 1e-5 m.
        assert!(
            (got - head).norm() < 1e-3,
            "frame {}: {got} vs {head}",
            f.frame_no
        );
        let origin = f.markers[0].expect("the origin marker");
        assert!(origin.coords.norm() < 1e-3, "origin at {origin}");
    }
}

#[test]
fn source_options_that_cannot_work_fail_with_one_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad_lab = dir.path().join("bad.ron");
    std::fs::write(&bad_lab, "not ron").expect("write");
    let out = dir.path().join("x.c3d");
    let cases: [(Vec<&str>, &str); 4] = [
        (vec!["--lab", path_str(&bad_lab)], "bad.ron"),
        (
            vec!["--labelling", "predict", "--gate-mm", "0"],
            "--gate-mm",
        ),
        (
            vec!["--source", "synthetic", "--labels", "A,B"],
            "2 labels given",
        ),
        (vec!["--qtm", "127.0.0.1:1"], "QTM"),
    ];
    for (extra, expect) in cases {
        let mut args = vec!["record", "--seconds", "1", "-o", path_str(&out)];
        args.extend(&extra);
        let run = bipmirror(&args);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{extra:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{extra:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{extra:?}: {stderr}");
        assert!(
            stderr.contains(expect),
            "{extra:?}: {expect:?} not in {stderr}"
        );
    }
}
