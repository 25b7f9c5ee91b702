//! The NDI CAPI driver against the emulator over a pseudo-terminal (`TTYPort::pair()`).

use bip_capture::MarkerFrame;
use bip_capture::ndi::emulator::{Delivery, EmulatorConfig, Faults, MarkerMode, VecFeed};
use bip_capture::ndi::{DriverConfig, Emulator, EmulatorHandle, LabelMode, Tracker};
use nalgebra::Point3;
use std::sync::Arc;
use std::time::{Duration, Instant};

const N_MARKERS: usize = 19;

/// Markers on circles of different radii and phases, marker 3 hidden every 50th frame.
fn scripted_frames(n: usize, rate: f64) -> (Arc<[String]>, Vec<MarkerFrame>) {
    let labels: Arc<[String]> = (1..=N_MARKERS)
        .map(|i| format!("T{i:02}"))
        .collect::<Vec<_>>()
        .into();
    let frames = (0..n)
        .map(|k| {
            let t = k as f64 / rate;
            let mut f = MarkerFrame::empty(labels.clone(), t, k as u64);
            for (i, m) in f.markers.iter_mut().enumerate() {
                let (r, w) = (0.1 + 0.02 * i as f64, 1.0 + 0.1 * i as f64);
                *m = Some(Point3::new(
                    r * (w * t).cos() + 0.3 * i as f64,
                    1.0 + 0.05 * i as f64,
                    r * (w * t).sin(),
                ));
            }
            if k % 50 == 0 {
                f.markers[3] = None;
            }
            f
        })
        .collect();
    (labels, frames)
}

fn emulator(
    device: impl FnOnce(&mut EmulatorConfig),
    rate: f64,
) -> (String, EmulatorHandle, Vec<MarkerFrame>) {
    let (labels, frames) = scripted_frames(4000, rate);
    let mut cfg = EmulatorConfig::new(Box::new(VecFeed::new(labels, rate, frames.clone(), true)));
    cfg.pace_bytes = false;
    device(&mut cfg);
    let (path, handle) = Emulator::spawn_pty(cfg).expect("pty");
    (path.to_string_lossy().into_owned(), handle, frames)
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

fn assert_matches_feed(got: &[MarkerFrame], feed: &[MarkerFrame]) {
    for f in got {
        let src = &feed[(f.frame_no as usize) % feed.len()];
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
