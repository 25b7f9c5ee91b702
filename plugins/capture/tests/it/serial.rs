//! The NDI CAPI driver against the emulator over a pseudo-terminal (`TTYPort::pair()`).

use bip_capture::MarkerFrame;
use bip_capture::ndi::emulator::{
    Delivery, EmulatorConfig, Faults, MarkerMode, PatternFeed, VecFeed,
};
use bip_capture::ndi::{DriverConfig, Emulator, EmulatorHandle, LabelMode, Tracker};
use nalgebra::Point3;
use std::sync::Arc;
use std::time::{Duration, Instant};

const N_MARKERS: usize = 19;

/// The emulator streaming the 19-marker test pattern, and the pattern (frame `k` = device frame `k`).
fn emulator(
    device: impl FnOnce(&mut EmulatorConfig),
    rate: f64,
) -> (String, EmulatorHandle, PatternFeed) {
    let mut cfg = EmulatorConfig::new(Box::new(PatternFeed::new(N_MARKERS, rate)));
    cfg.pace_bytes = false;
    device(&mut cfg);
    let (path, handle) = Emulator::spawn_pty(cfg).expect("pty");
    (
        path.to_string_lossy().into_owned(),
        handle,
        PatternFeed::new(N_MARKERS, rate),
    )
}

fn driver(handle: &EmulatorHandle) -> DriverConfig {
    DriverConfig {
        reset: handle.reset_op(),
        comm_settle: Duration::from_millis(5),
        command_timeout: Duration::from_millis(500),
        backoff_min: Duration::from_millis(50),
        ..DriverConfig::default()
    }
}

/// Receives `n` frames (or gives up after `limit`).
fn take(tracker: &Tracker, n: usize, limit: Duration) -> Vec<MarkerFrame> {
    let end = Instant::now() + limit;
    let mut out = Vec::new();
    while out.len() < n && Instant::now() < end {
        if let Ok(f) = tracker.frames().recv_timeout(Duration::from_millis(100)) {
            out.push(f);
        }
    }
    out
}

fn assert_matches_feed(got: &[MarkerFrame], feed: &PatternFeed) {
    for f in got {
        let src = feed.frame(f.frame_no);
        for (a, b) in f.markers.iter().zip(&src.markers) {
            match (a, b) {
                (Some(a), Some(b)) => {
                    assert!((a - b).norm() < 1e-6, "frame {}: {a} vs {b}", f.frame_no)
                }
                (None, None) => {}
                _ => panic!("frame {}: presence differs", f.frame_no),
            }
        }
    }
}

#[test]
fn connects_and_streams_labelled_frames() {
    let (path, emu, feed) = emulator(|_| {}, 600.0);
    let tracker = Tracker::connect(&path, &driver(&emu)).expect("connect");
    assert_eq!(tracker.labels().len(), N_MARKERS);
    assert_eq!(tracker.labels()[0], "T01");
    assert_eq!(
        tracker.rate_hz(),
        600.0,
        "rate taken from the device's VER reply"
    );
    let got = take(&tracker, 200, Duration::from_secs(10));
    assert_eq!(got.len(), 200);
    assert_matches_feed(&got, &feed);
    assert!(got.windows(2).all(|w| w[1].frame_no > w[0].frame_no));
    assert!((got[1].time - got[1].frame_no as f64 / 600.0).abs() < 1e-12);
    let stats = tracker.stop();
    assert_eq!(stats.baud, 1_228_739);
    assert_eq!(
        (stats.corrupt, stats.device_errors, stats.reconnects),
        (0, 0, 0)
    );
    std::thread::sleep(Duration::from_millis(100));
    assert!(!emu.stats().tracking, "TSTOP sent on exit");
}

/// Streams `n` frames through a faulty emulator and returns the frames and driver statistics.
fn stream_with(
    faults: &str,
    n: usize,
    marker_mode: MarkerMode,
    label_mode: LabelMode,
) -> (
    Vec<MarkerFrame>,
    bip_capture::ndi::TrackerStats,
    PatternFeed,
) {
    let (path, emu, feed) = emulator(
        |c| {
            c.device.faults = faults.parse::<Faults>().expect("faults");
            c.device.markers = marker_mode;
        },
        600.0,
    );
    let cfg = DriverConfig {
        label_mode,
        ..driver(&emu)
    };
    let tracker = Tracker::connect(&path, &cfg).expect("connect");
    let got = take(&tracker, n, Duration::from_secs(20));
    (got, tracker.stop(), feed)
}

#[test]
fn garbage_is_skipped_by_resync() {
    let (got, s, feed) = stream_with("garbage=7", 150, MarkerMode::Tool, LabelMode::Identity);
    assert_eq!(got.len(), 150);
    assert_matches_feed(&got, &feed);
    assert!(s.resyncs >= 10, "{s:?}");
    assert_eq!(s.malformed, 0);
}

#[test]
fn bad_crc_and_cut_replies_are_counted_and_streaming_goes_on() {
    let (got, s, feed) = stream_with(
        "bad-crc=9,cut=13",
        150,
        MarkerMode::Tool,
        LabelMode::Identity,
    );
    assert_eq!(got.len(), 150);
    assert_matches_feed(&got, &feed);
    assert!(s.corrupt >= 10, "{s:?}");
    assert_eq!(s.malformed, 0);
}

#[test]
fn error_replies_are_device_errors_not_crc_failures() {
    let (got, s, _) = stream_with("error=5", 100, MarkerMode::Tool, LabelMode::Identity);
    assert_eq!(got.len(), 100);
    assert!(s.device_errors >= 15, "{s:?}");
    assert_eq!(s.corrupt, 0);
}

#[test]
fn frame_number_gaps_are_counted_as_dropped() {
    let (got, s, _) = stream_with("gap=10", 100, MarkerMode::Tool, LabelMode::Identity);
    assert_eq!(got.len(), 100);
    assert!(s.dropped >= 9, "{s:?}");
    assert!(
        got.iter()
            .any(|f| f.flags.contains(bip_capture::FrameFlags::AFTER_GAP))
    );
}

#[test]
fn strays_are_labelled_by_prediction_with_ghosts_rejected() {
    let (got, s, feed) = stream_with(
        "ghost=3",
        200,
        MarkerMode::Stray,
        LabelMode::Prediction { gate_m: 0.03 },
    );
    assert_eq!(got.len(), 200);
    assert_matches_feed(&got[1..], &feed);
    assert!(s.ghosts >= 50, "{s:?}");
}

#[test]
fn swapped_tool_markers_are_relabelled_by_prediction() {
    let (got, s, feed) = stream_with(
        "swap=4",
        200,
        MarkerMode::Tool,
        LabelMode::Prediction { gate_m: 0.03 },
    );
    assert_eq!(got.len(), 200);
    assert_matches_feed(&got[1..], &feed);
    assert!(s.identity_swaps >= 40, "{s:?}");
}

/// The walking subject's markers as strays, in a new order every second reply (the first gives
/// the order), one marker after another lost for 300 frames every 400 frames (longer than a
/// held position lasts, 120 frames), over 5 s of walking (about five strides: the legs pass
/// each other ten times). No label ever receives another marker, and a lost marker is labelled
/// again within 2 frames of being seen again. (Losses that overlap along a leg, toe then ankle
/// then knee, are not covered: the dead reckoning then drifts; see docs/protocol.md.)
#[test]
fn labelling_survives_shuffled_strays_and_markers_lost_for_long() {
    use bip_capture::ndi::emulator::IterFeed;
    use bip_capture::synthetic::{Subject, SubjectConfig};
    const EVERY: u64 = 400;
    const FOR: u64 = 300;
    let subject = || Subject::new(bip_model::Model::bip2000(), SubjectConfig::default()).unwrap();
    let mut truth = subject();
    let feed = subject();
    let (labels, rate) = (feed.labels(), feed.rate_hz());
    let n = labels.len();
    let mut cfg = EmulatorConfig::new(Box::new(IterFeed::new(labels, rate, feed)));
    cfg.pace_bytes = false;
    cfg.device.markers = MarkerMode::Stray;
    cfg.device.delivery = Delivery::FreeRun;
    cfg.device.faults = format!("shuffle=2,drop={EVERY}:{FOR}").parse().unwrap();
    let (path, emu) = Emulator::spawn_pty(cfg).expect("pty");
    let tracker = Tracker::connect(
        &path.to_string_lossy(),
        &DriverConfig {
            label_mode: LabelMode::Prediction { gate_m: 0.03 },
            ..driver(&emu)
        },
    )
    .expect("connect");
    let got = take(&tracker, 3000, Duration::from_secs(60));
    let s = tracker.stop();
    assert_eq!(got.len(), 3000, "{s:?}");
    // Free-running delivery: data reply r (from 1) carries feed frame r - 1, and the m-th drop
    // (at reply m·EVERY) hides marker (m - 1) mod n for FOR frames.
    let hidden = |k: u64, i: usize| {
        (1..=(k + 1) / EVERY).any(|m| {
            let from = m * EVERY - 1;
            (m - 1) as usize % n == i && (from..from + FOR).contains(&k)
        })
    };
    let (mut lost_frames, mut longest_wait, mut late) = (0usize, 0u64, 0usize);
    let hidden_slots = got
        .iter()
        .map(|f| (0..n).filter(|&i| hidden(f.frame_no, i)).count())
        .sum::<usize>();
    for f in &got {
        let k = f.frame_no;
        let want = truth.frame(k);
        for (i, (a, b)) in f.markers.iter().zip(&want.markers).enumerate() {
            let b = b.expect("the subject hides nothing");
            match a {
                Some(a) => assert!(
                    (a - b).norm() < 1e-5,
                    "frame {k}: label {} holds another marker ({a} vs {b})",
                    want.labels[i]
                ),
                None if hidden(k, i) => lost_frames += 1,
                None => {
                    let wait = (1..=k).find(|&d| hidden(k - d, i)).unwrap_or(u64::MAX);
                    longest_wait = longest_wait.max(wait);
                    late += usize::from(wait > 2);
                    if wait > 2 {
                        eprintln!(
                            "frame {k}: {} not labelled, seen again {wait} frames ago",
                            want.labels[i]
                        );
                    }
                }
            }
        }
    }
    eprintln!("hidden slots {lost_frames}, longest wait after re-appearing {longest_wait} frames");
    // Every hidden slot is empty (none holds another marker: checked above), and the drops
    // did happen (seven of them over 3000 frames, the last one cut short by the end).
    assert_eq!(lost_frames, hidden_slots);
    assert!(lost_frames > 6 * FOR as usize, "{lost_frames} hidden slots");
    assert_eq!(
        late, 0,
        "slots not labelled 2 frames after the marker came back"
    );
}

#[test]
fn text_fallback_when_bx_is_unknown() {
    let (path, emu, feed) = emulator(
        |c| {
            c.device.bx_supported = false;
            c.device.markers = MarkerMode::Stray;
        },
        600.0,
    );
    let cfg = DriverConfig {
        label_mode: LabelMode::Prediction { gate_m: 0.03 },
        ..driver(&emu)
    };
    let tracker = Tracker::connect(&path, &cfg).expect("connect");
    let got = take(&tracker, 50, Duration::from_secs(10));
    assert_eq!(got.len(), 50);
    let s = tracker.stop();
    assert!(s.text_mode);
    // TX resolution is 0.01 mm.
    for f in &got[1..] {
        let src = feed.frame(f.frame_no);
        for (a, b) in f.markers.iter().zip(&src.markers) {
            if let (Some(a), Some(b)) = (a, b) {
                assert!((a - b).norm() < 2e-5);
            }
        }
    }
}

#[test]
fn falls_back_to_a_slower_baud_rate_that_works() {
    // Both resets: out of band, and a NUL byte in band (what a UART delivers for a BREAK).
    for in_band in [false, true] {
        let (path, emu, _) = emulator(|c| c.device.max_baud = 230_400, 600.0);
        let mut cfg = driver(&emu);
        if in_band {
            cfg.reset = bip_capture::ndi::ResetOp::NulByte;
        }
        let tracker = Tracker::connect(&path, &cfg).expect("connect");
        assert_eq!(take(&tracker, 20, Duration::from_secs(10)).len(), 20);
        let s = tracker.stop();
        assert_eq!(s.baud, 230_400);
        assert!(emu.stats().resets >= 2, "one reset per failed rate");
    }
}

#[test]
fn a_silent_device_is_detected_and_streaming_resumes() {
    let (got, s, _) = stream_with("silence=40:700", 120, MarkerMode::Tool, LabelMode::Identity);
    assert_eq!(got.len(), 120);
    assert!(s.timeouts >= 1, "{s:?}");
}

/// Unplug on a pty: the emulator closes both ends, stays away for a while, then opens a new pty
/// and re-points the symbolic link the driver opened (as udev does for /dev/serial/by-id).
#[test]
fn hang_up_reconnects_through_the_link() {
    let dir = tempfile::tempdir().expect("tempdir");
    let link = dir.path().join("ndi-tracker");
    let (path, emu, feed) = emulator(
        |c| {
            c.link = Some(link.clone());
            c.device.faults = "hangup=60".parse().expect("faults");
        },
        600.0,
    );
    assert_eq!(std::path::Path::new(&path), link);
    let before = emu.path();
    // While unplugged the link is gone, never left naming the freed pty (a pty opened meanwhile
    // by anything else on the machine would take its number, and the driver would open that).
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watcher = {
        let (link, done) = (link.clone(), done.clone());
        std::thread::spawn(move || {
            let mut dangling = 0;
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                let is_link = std::fs::symlink_metadata(&link).is_ok();
                if is_link && std::fs::metadata(&link).is_err() {
                    dangling += 1;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            dangling
        })
    };
    let tracker = Tracker::connect(&path, &driver(&emu)).expect("connect");
    let got = take(&tracker, 200, Duration::from_secs(20));
    let s = tracker.stop();
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    assert_eq!(
        watcher.join().expect("watcher"),
        0,
        "times the link named no pty"
    );
    assert_eq!(got.len(), 200, "{s:?}");
    assert_eq!(s.reconnects, 1, "{s:?}");
    assert_ne!(emu.path(), before, "a new pty was offered");
    assert_matches_feed(&got, &feed);
}

/// The full rate over a paced line: 400 frames/s of 19 tool markers at 1 228 739 baud (each BX
/// reply is 286 bytes, 2.3 ms on the wire), device buffering as OAPI does: nothing lost.
#[test]
fn zero_lost_frames_at_full_rate_on_a_paced_line() {
    let (path, emu, feed) = emulator(
        |c| {
            c.pace_bytes = true;
            c.device.delivery = Delivery::Buffered(4096);
        },
        400.0,
    );
    let tracker = Tracker::connect(&path, &driver(&emu)).expect("connect");
    let got = take(&tracker, 400, Duration::from_secs(20));
    let s = tracker.stop();
    assert_eq!(got.len(), 400);
    assert_eq!(
        (s.dropped, s.corrupt, s.overflow, s.timeouts),
        (0, 0, 0, 0),
        "{s:?}"
    );
    assert!(got.windows(2).all(|w| w[1].frame_no == w[0].frame_no + 1));
    assert_matches_feed(&got, &feed);
}

/// An independent host: PyPI `ndicapi` (module `ndicapy`) probes the emulator (paced, as at its
/// defaults) and drives it from another process over the pty, reading BX and TX replies. Skipped (with the reason printed) when
/// python3 or ndicapy is missing, a failure under `BIPMIRROR_STRICT=1` (CI installs it with
/// `pip install ndicapi`).
#[test]
fn ndicapi_from_pypi_reads_the_emulator() {
    if !bip_testkit::python(&["ndicapy"]) {
        return;
    }
    // A still subject: every reply carries the same positions, one marker hidden. Nine markers:
    // ndicapy's Python wrapper only returns BX replies shorter than 128 bytes (see the script).
    let labels: Arc<[String]> = (1..=9)
        .map(|i| format!("T{i:02}"))
        .collect::<Vec<_>>()
        .into();
    let mut still = MarkerFrame::empty(labels.clone(), 0.0, 0);
    for (i, m) in still.markers.iter_mut().enumerate() {
        *m = Some(Point3::new(
            0.1 * i as f64 - 0.9,
            1.0 + 0.01 * i as f64,
            -0.25 + 0.0125 * i as f64,
        ));
    }
    still.markers[4] = None;
    let mut cfg = EmulatorConfig::new(Box::new(VecFeed::new(
        labels,
        60.0,
        vec![still.clone()],
        true,
    )));
    cfg.device.markers = MarkerMode::Stray;
    // The emulator at its defaults, paced to the line as `bipmirror emulate --pty` is: ndicapy's
    // probe reads the 130-byte `VER` reply at 9600 baud with a 0.1 s timeout, which a reply
    // written whole after its line time (135 ms) missed.
    assert!(cfg.pace_bytes);
    let (path, emu) = Emulator::spawn_pty(cfg).expect("pty");
    let script = crate::package_dir().join("tests/ndicapi/read_emulator.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(&path)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "ndicapy failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json from the script");
    let expected: Vec<[f64; 3]> = still
        .markers
        .iter()
        .flatten()
        .map(|p| [p.x * 1000.0, p.y * 1000.0, p.z * 1000.0])
        .collect();
    for (key, tol) in [("bx", 1e-3f64), ("tx", 0.006)] {
        let got = v[key].as_array().expect(key);
        assert_eq!(got.len(), expected.len(), "{key}: stray count");
        for (g, e) in got.iter().zip(&expected) {
            for c in 0..3 {
                let g = g[c].as_f64().expect("number");
                assert!(
                    (g - e[c]).abs() < tol.max(e[c].abs() * 1e-7),
                    "{key}: {g} vs {}",
                    e[c]
                );
            }
        }
    }
    assert!(v["ver"].as_str().unwrap_or("").contains("Freeze Tag:"));
    drop(emu);
}
