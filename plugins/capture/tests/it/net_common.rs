//! What the QTM and NatNet tests share: the emulators' pattern feed, taking frames from a
//! client, checking them against the pattern, and running a Python client on an emulator.

use bip_capture::MarkerFrame;
use bip_capture::files::Conversion;
use bip_capture::ndi::emulator::PatternFeed;
use bip_capture::net::NetSource;
use nalgebra::Point3;
use std::time::{Duration, Instant};

/// Markers and rate of the emulators' pattern feed.
pub const N: usize = 13;
pub const RATE: f64 = 200.0;

pub fn pattern() -> PatternFeed {
    PatternFeed::new(N, RATE)
}

/// Frames until `n` arrived or `within` passed.
pub fn take(src: &NetSource, n: usize, within: Duration) -> Vec<MarkerFrame> {
    let end = Instant::now() + within;
    let mut got = Vec::new();
    while got.len() < n && Instant::now() < end {
        if let Ok(f) = src.frames().recv_timeout(Duration::from_millis(50)) {
            got.push(f);
        }
    }
    got
}

/// Every received frame equals the pattern's frame (emulator frame `k` = pattern frame `k-1`).
pub fn assert_pattern(frames: &[MarkerFrame]) {
    let pattern = pattern();
    for f in frames {
        let want = pattern.frame(f.frame_no - 1);
        assert_eq!(f.labels, want.labels);
        for (i, (g, w)) in f.markers.iter().zip(&want.markers).enumerate() {
            match (g, w) {
                (Some(g), Some(w)) => assert!(
                    (g - w).norm() < 1e-6,
                    "frame {} marker {i}: {g} vs {w}",
                    f.frame_no
                ),
                (None, None) => {}
                _ => panic!("frame {} marker {i}: {g:?} vs {w:?}", f.frame_no),
            }
        }
    }
}

/// Runs `tests/SCRIPT PORT 60` (a Python client reading 60 frames of the emulator on PORT) and
/// returns the JSON it prints.
pub fn python_client(script: &str, port: u16, what: &str) -> serde_json::Value {
    let script = crate::package_dir().join("tests").join(script);
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(port.to_string())
        .arg("60")
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json from the script")
}

/// A marker a Python client received (`[x, y, z]` in lab units, or null) against the pattern's
/// (`None` when hidden); true when it was hidden.
pub fn assert_marker(
    got: &serde_json::Value,
    want: Option<Point3<f64>>,
    lab: &Conversion,
    tol: f64,
    frame: u64,
) -> bool {
    let Some(p) = want else {
        assert!(
            got.is_null(),
            "frame {frame}: a hidden marker was sent as {got}"
        );
        return true;
    };
    let e = lab.to_lab(&p);
    for (c, e) in e.iter().enumerate() {
        let g = got[c].as_f64().expect("coordinate");
        assert!((g - e).abs() < tol, "frame {frame}: {g} vs {e}");
    }
    false
}
