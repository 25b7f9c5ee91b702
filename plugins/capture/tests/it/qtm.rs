//! The QTM RT client against the QTM emulator over TCP loopback, and the official Qualisys
//! SDK (`qtm-rt`) against the emulator.

use super::net_common::{N, RATE, assert_marker, assert_pattern, pattern, python_client, take};
use bip_capture::MarkerFrame;
use bip_capture::files::{Conversion, LabAxes, LengthUnit};
use bip_capture::ndi::emulator::VecFeed;
use bip_capture::net::NetEmulator;
use bip_capture::qtm::emulator::{self, QtmEmulatorConfig};
use bip_capture::qtm::{QtmConfig, QtmError, Stream3d, connect};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn start(cfg: impl FnOnce(&mut QtmEmulatorConfig)) -> NetEmulator {
    let mut c = QtmEmulatorConfig::new(Box::new(pattern()));
    cfg(&mut c);
    emulator::spawn("127.0.0.1:0", c).expect("listen on loopback")
}

/// A stall is probed after 0.5 s and given up after 1 s (the stall fault lasts 1.5 s).
fn client_cfg() -> QtmConfig {
    QtmConfig {
        stall_timeout: Duration::from_millis(500),
        ..QtmConfig::default()
    }
}

#[test]
fn client_reads_the_emulator_frame_by_frame() {
    let emu = start(|_| {});
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    assert_eq!(src.labels().len(), N);
    assert_eq!(src.labels()[0], "T01");
    assert_eq!(src.rate_hz(), RATE);
    let frames = take(&src, 120, Duration::from_secs(10));
    assert_eq!(frames.len(), 120);
    assert_pattern(&frames);
    // Consecutive numbers, times on the frame clock, frame 50's hidden marker (index 3) missing.
    for w in frames.windows(2) {
        assert_eq!(w[1].frame_no, w[0].frame_no + 1);
        assert!((w[1].time - w[0].time - 1.0 / RATE).abs() < 1e-6);
    }
    let f51 = frames.iter().find(|f| f.frame_no == 51).expect("frame 51");
    assert_eq!(f51.markers[3], None);
    let s = src.stop();
    assert_eq!((s.dropped, s.malformed, s.reconnects), (0, 0, 0));
    assert!(s.server.contains("RT protocol 1.25"), "{}", s.server);
    assert!(emu.stats().commands >= 4);
}

#[test]
fn unlabelled_markers_are_labelled_by_prediction() {
    let emu = start(|_| {});
    let cfg = QtmConfig {
        components: Stream3d::Unlabelled { gate_m: 0.05 },
        ..client_cfg()
    };
    let src = connect(&emu.addr().to_string(), &cfg).expect("connect");
    let frames = take(&src, 100, Duration::from_secs(10));
    assert_eq!(frames.len(), 100);
    // The first frame with every marker gives the order; from then on prediction keeps it,
    // through the frames where marker 4 is hidden.
    let first_full = frames
        .iter()
        .position(|f| f.visible() == N)
        .expect("a full frame");
    assert_pattern(&frames[first_full..]);
    assert!(
        frames[first_full + 1..]
            .iter()
            .all(|f| f.flags.contains(bip_capture::FrameFlags::RELABELLED))
    );
}

#[test]
fn reconnects_after_the_emulator_drops_the_connection() {
    let emu = start(|c| c.faults = "disconnect=60".parse().unwrap());
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    let frames = take(&src, 200, Duration::from_secs(15));
    assert_eq!(frames.len(), 200);
    assert_pattern(&frames);
    let s = src.stats();
    assert!(s.reconnects >= 2, "{s:?}");
    assert!(emu.stats().connections >= 3);
    // The feed waits while nobody streams: only the frames in flight when the link closed are
    // lost, and every one is counted (the server's numbers continue across the sessions).
    assert!(frames.windows(2).all(|w| w[1].frame_no > w[0].frame_no));
    let missing: u64 = frames
        .windows(2)
        .map(|w| w[1].frame_no - w[0].frame_no - 1)
        .sum();
    assert!(missing <= s.dropped, "{missing} missing: {s:?}");
    assert!(s.last_error.unwrap_or_default().contains("closed"));
}

#[test]
fn a_stalled_server_is_probed_then_left_and_rejoined() {
    let emu = start(|c| c.faults = "stall=40:1500".parse().unwrap());
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    let frames = take(&src, 100, Duration::from_secs(15));
    assert_eq!(frames.len(), 100);
    assert_pattern(&frames);
    let s = src.stats();
    assert!(s.timeouts >= 1 && s.reconnects >= 1, "{s:?}");
}

#[test]
fn malformed_packets_are_counted_and_garbage_reconnects() {
    let emu = start(|c| c.faults = "malformed=10,garbage=75".parse().unwrap());
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    let frames = take(&src, 150, Duration::from_secs(15));
    assert_eq!(frames.len(), 150);
    assert_pattern(&frames);
    let s = src.stats();
    assert!(s.malformed >= 5, "{s:?}");
    assert!(s.reconnects >= 1, "{s:?}");
    // The malformed frames are the missing numbers (multiples of 10 were never delivered).
    assert!(frames.iter().all(|f| f.frame_no % 10 != 0));
}

#[test]
fn a_finished_recording_says_no_more_data() {
    let labels: Arc<[String]> = vec!["A".to_string(), "B".to_string()].into();
    let frames: Vec<MarkerFrame> = (0..20)
        .map(|i| {
            let mut f = MarkerFrame::empty(labels.clone(), i as f64 / 100.0, i);
            f.markers[0] = Some(nalgebra::Point3::new(0.01 * i as f64, 1.0, 0.0));
            f
        })
        .collect();
    let feed = VecFeed::new(labels.clone(), 100.0, frames, false);
    let emu = emulator::spawn("127.0.0.1:0", QtmEmulatorConfig::new(Box::new(feed))).unwrap();
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    let got = take(&src, 20, Duration::from_secs(5));
    assert_eq!(got.len(), 20);
    assert_eq!(
        got[19].markers[0],
        Some(nalgebra::Point3::new(0.19, 1.0, 0.0))
    );
    assert_eq!(got[19].markers[1], None);
    let end = Instant::now() + Duration::from_secs(3);
    while src.stats().no_more_data == 0 && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(src.stats().no_more_data, 1);
}

#[test]
fn clear_errors_for_no_server_and_bad_addresses() {
    let free = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = free.local_addr().unwrap();
    drop(free);
    let e = connect(&addr.to_string(), &client_cfg())
        .err()
        .expect("nothing listens");
    assert!(matches!(e, QtmError::Connect { .. }), "{e}");
    let e = connect("no such host.invalid", &client_cfg())
        .err()
        .expect("bad name");
    assert!(matches!(e, QtmError::Address { .. }), "{e}");
    // A server that accepts but never greets.
    let mute = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let cfg = QtmConfig {
        command_timeout: Duration::from_millis(200),
        ..client_cfg()
    };
    let e = connect(&mute.local_addr().unwrap().to_string(), &cfg)
        .err()
        .expect("no greeting");
    assert!(matches!(e, QtmError::Timeout { .. }), "{e}");
}

#[test]
fn the_official_python_sdk_reads_the_emulator() {
    if !bip_testkit::python(&["qtm_rt"]) {
        return;
    }
    let emu = start(|_| {});
    let v = python_client("qtm_rt/read_emulator.py", emu.addr().port(), "qtm-rt");
    let pattern = pattern();
    let labels: Vec<&str> = v["labels"]
        .as_array()
        .expect("labels")
        .iter()
        .map(|l| l.as_str().unwrap_or(""))
        .collect();
    assert_eq!(
        labels,
        pattern
            .frame(0)
            .labels
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>()
    );
    assert_eq!(v["frequency"].as_f64(), Some(RATE));
    assert_eq!(v["up"].as_str(), Some("+Z"));
    assert!(v["version"].as_str().unwrap_or("").contains("bipmirror"));
    let lab = Conversion::new(LengthUnit::Mm, LabAxes::Z_UP);
    let frames = v["frames"].as_array().expect("frames");
    assert!(frames.len() >= 60);
    let mut hidden_seen = false;
    for f in frames {
        let no = f["frame"].as_u64().expect("frame number");
        let want = pattern.frame(no - 1);
        let got = f["markers"].as_array().expect("markers");
        assert_eq!(got.len(), N);
        for (g, w) in got.iter().zip(&want.markers) {
            hidden_seen |= assert_marker(g, *w, &lab, 1e-3, no);
        }
    }
    assert!(hidden_seen || frames.len() < 50);
}
