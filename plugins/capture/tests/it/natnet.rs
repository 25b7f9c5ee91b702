//! The NatNet client against the NatNet emulator over UDP loopback (NatNet 3.1, 4.0, 4.1; unicast
//! and multicast), and
//! the PyPI `natnet` client against the emulator.

use super::net_common::{N, RATE, assert_marker, assert_pattern, pattern, python_client, take};
use bip_capture::files::{Conversion, LabAxes, LengthUnit};
use bip_capture::natnet::emulator::{self, NatNetEmulatorConfig, SET};
use bip_capture::natnet::{NatNetConfig, NatNetError, Version, connect};
use bip_capture::net::NetEmulator;
use std::time::Duration;

fn start(cfg: impl FnOnce(&mut NatNetEmulatorConfig)) -> NetEmulator {
    let mut c = NatNetEmulatorConfig::new(Box::new(pattern()));
    cfg(&mut c);
    emulator::spawn("127.0.0.1:0", c).expect("bind on loopback")
}

/// The default 1 s stall timeout: long enough for a loaded machine not to see false stalls.
fn client_cfg() -> NatNetConfig {
    NatNetConfig::default()
}

#[test]
fn client_reads_the_emulator_in_natnet_3_and_4() {
    for version in [Version { major: 3, minor: 1 }, Version::V4_0, Version::V4_1] {
        let emu = start(|c| c.version = version);
        let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
        assert_eq!(src.labels().len(), N);
        assert_eq!(src.rate_hz(), RATE);
        let frames = take(&src, 80, Duration::from_secs(10));
        assert_eq!(frames.len(), 80, "NatNet {version}");
        assert_pattern(&frames);
        // Frame 51 (pattern frame 50) has marker 4 hidden: occluded, not at the origin.
        if let Some(f) = frames.iter().find(|f| f.frame_no == 51) {
            assert_eq!(f.markers[3], None);
        }
        for w in frames.windows(2) {
            assert!(
                (w[1].time - w[0].time - (w[1].frame_no - w[0].frame_no) as f64 / RATE).abs()
                    < 1e-6
            );
        }
        let s = src.stop();
        assert!(
            s.server.contains(&format!("NatNet {version}")),
            "{}",
            s.server
        );
        assert!(
            s.server.contains(SET),
            "the subject's set, not `all`: {}",
            s.server
        );
        assert_eq!(s.malformed, 0);
    }
}

#[test]
fn client_joins_the_multicast_group_the_server_sends_to() {
    // A free port for the group's traffic (taken from the system, then given back).
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free port")
        .port();
    let group = std::net::SocketAddrV4::new(emulator::MOTIVE_GROUP, port);
    let emu = start(|c| c.multicast = Some(group));
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    let frames = take(&src, 80, Duration::from_secs(10));
    assert_eq!(frames.len(), 80, "frames through the group");
    assert_pattern(&frames);
    let s = src.stop();
    assert!(
        s.server.contains(&format!("multicast {group}")),
        "{}",
        s.server
    );
    assert_eq!(s.malformed, 0);
}

#[test]
fn a_named_marker_set_is_streamed_or_refused() {
    let emu = start(|_| {});
    let cfg = NatNetConfig {
        marker_set: Some("all".into()),
        ..client_cfg()
    };
    let src = connect(&emu.addr().to_string(), &cfg).expect("connect");
    assert_pattern(&take(&src, 20, Duration::from_secs(5)));
    drop(src);
    let cfg = NatNetConfig {
        marker_set: Some("nobody".into()),
        ..client_cfg()
    };
    let e = connect(&emu.addr().to_string(), &cfg)
        .err()
        .expect("no such set");
    assert!(matches!(e, NatNetError::NoMarkerSet { .. }), "{e}");
    assert!(e.to_string().contains("bipmirror"), "{e}");
}

#[test]
fn reconnects_when_the_server_forgets_the_client() {
    let emu = start(|c| c.faults = "disconnect=60".parse().unwrap());
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    let frames = take(&src, 200, Duration::from_secs(20));
    assert_eq!(frames.len(), 200);
    assert_pattern(&frames);
    let s = src.stats();
    assert!(s.reconnects >= 2 && s.timeouts >= 2, "{s:?}");
    assert!(frames.windows(2).all(|w| w[1].frame_no > w[0].frame_no));
}

#[test]
fn malformed_and_garbage_datagrams_are_counted_not_fatal() {
    let emu = start(|c| c.faults = "malformed=10,garbage=15".parse().unwrap());
    let src = connect(&emu.addr().to_string(), &client_cfg()).expect("connect");
    let frames = take(&src, 100, Duration::from_secs(15));
    assert_eq!(frames.len(), 100);
    assert_pattern(&frames);
    let s = src.stats();
    assert!(s.malformed >= 10, "{s:?}");
    assert_eq!(s.reconnects, 0, "{s:?}");
    assert!(
        frames
            .iter()
            .all(|f| f.frame_no % 10 != 0 && f.frame_no % 15 != 0)
    );
    assert!(s.dropped > 0);
}

#[test]
fn no_server_is_a_timeout() {
    let free = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let cfg = NatNetConfig {
        command_timeout: Duration::from_millis(300),
        ..client_cfg()
    };
    let e = connect(&free.local_addr().unwrap().to_string(), &cfg)
        .err()
        .expect("nobody answers");
    assert!(matches!(e, NatNetError::Timeout { .. }), "{e}");
}

#[test]
fn a_pypi_natnet_client_reads_the_emulator() {
    if !bip_testkit::python(&["natnet"]) {
        return;
    }
    for version in [Version { major: 3, minor: 1 }, Version::V4_1] {
        let emu = start(|c| c.version = version);
        let v = python_client(
            "natnet/read_emulator.py",
            emu.addr().port(),
            &format!("natnet (NatNet {version})"),
        );
        assert_eq!(v["version"].as_str(), Some(version.to_string().as_str()));
        let pattern = pattern();
        let labels: Vec<String> = pattern.frame(0).labels.to_vec();
        let set: Vec<String> = serde_json::from_value(v["sets"][SET].clone()).expect("labels");
        assert_eq!(set, labels);
        let lab = Conversion::new(LengthUnit::M, LabAxes::MODEL);
        let frames = v["frames"].as_array().expect("frames");
        assert!(frames.len() >= 60);
        for f in frames {
            let no = f["frame"].as_u64().expect("frame number");
            let want = pattern.frame(no - 1);
            let got = f["sets"][SET].as_array().expect("the subject's set");
            assert_eq!(got.len(), N);
            let occluded: Vec<(u64, u64)> = serde_json::from_value(f["occluded"].clone()).unwrap();
            for (i, (g, w)) in got.iter().zip(&want.markers).enumerate() {
                if assert_marker(g, *w, &lab, 1e-6, no) {
                    assert!(
                        occluded.contains(&(2, i as u64 + 1)),
                        "frame {no}: {occluded:?}"
                    );
                }
            }
        }
    }
}
