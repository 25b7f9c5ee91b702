//! Random and mutated bytes thrown at the QTM and NatNet parsers: errors, never a panic, and
//! output bounded by the input (no count in a packet makes a parser allocate or loop beyond
//! the bytes it was given).

use bip_capture::files::{Conversion, LabAxes, LengthUnit};
use bip_capture::natnet::packet::{
    self as nn, FrameInfo, FrameSet, MarkerSetDesc, Target, Version,
};
use bip_capture::qtm::packet::{self as qp, Component3d, Framer, Markers};
use bip_capture::qtm::xml;
use nalgebra::Point3;
use proptest::prelude::*;

fn conv() -> Conversion {
    Conversion::new(LengthUnit::Mm, LabAxes::Z_UP)
}

fn markers() -> Vec<Option<Point3<f64>>> {
    (0..6)
        .map(|i| (i != 2).then(|| Point3::new(0.1 * i as f64, 1.0, -0.2)))
        .collect()
}

/// A valid QTM stream (greeting, XML, data in every 3D kind) to mutate.
fn qtm_stream() -> Vec<u8> {
    let mut b = Vec::new();
    qp::put_text(
        &mut b,
        qp::PacketType::Command,
        "QTM RT Interface connected",
    );
    let p = xml::Parameters {
        frequency_hz: Some(100.0),
        up: bip_capture::files::Axis::Z,
        labels: (0..6).map(|i| format!("M{i}")).collect(),
    };
    qp::put_text(
        &mut b,
        qp::PacketType::Xml,
        &xml::write_parameters("1.25", &p),
    );
    for kind in [
        Component3d::Labelled,
        Component3d::Unlabelled,
        Component3d::LabelledResidual,
        Component3d::UnlabelledResidual,
    ] {
        qp::put_data(&mut b, (10, 1), kind, &markers(), &conv(), 0);
    }
    b
}

/// Feeds `bytes` to the QTM framer and every parser behind it.
fn qtm(bytes: &[u8]) {
    let mut f = Framer::default();
    f.push(bytes);
    let mut slots = vec![None; 6];
    let mut seen = Vec::new();
    while let Ok(Some((ty, body))) = f.next_packet() {
        match ty {
            qp::PacketType::Data => {
                let _ = qp::parse_data(body, &conv(), Markers::Labelled(&mut slots));
                if qp::parse_data(body, &conv(), Markers::Unlabelled(&mut seen)).is_ok() {
                    assert!(seen.len() <= body.len() / 12);
                }
            }
            _ => {
                let _ = xml::parse_parameters(&qp::text(body));
            }
        }
    }
    let _ = qp::parse_data(bytes, &conv(), Markers::Labelled(&mut slots));
}

const VERSIONS: [Version; 3] = [Version::V3_0, Version::V4_0, Version::V4_1];

/// A valid NatNet frame and descriptions in `v`, to mutate.
fn natnet_messages(v: Version) -> Vec<Vec<u8>> {
    let m = markers();
    let sets = [FrameSet {
        name: "s",
        model_id: 1,
        markers: &m,
    }];
    let mut f = Vec::new();
    let info = FrameInfo {
        frame_number: 3,
        timestamp: 0.5,
    };
    nn::put_frame(&mut f, v, info, &sets, &conv());
    let mut d = Vec::new();
    let desc = MarkerSetDesc {
        name: "s".into(),
        labels: (0..6).map(|i| format!("M{i}")).collect(),
    };
    nn::put_descriptions(&mut d, v, &[desc]);
    vec![f, d]
}

fn natnet(bytes: &[u8]) {
    let mut out = vec![None; 6];
    let t = Target {
        name: "s",
        model_id: 1,
    };
    for v in VERSIONS {
        let payload = nn::split(bytes).map(|(_, p)| p).unwrap_or(bytes);
        let _ = nn::parse_frame(payload, v, &t, &conv(), &mut out);
        if let Ok(sets) = nn::parse_descriptions(payload, v) {
            assert!(sets.iter().map(|s| s.labels.len()).sum::<usize>() <= payload.len());
        }
        let _ = nn::parse_server_info(payload);
    }
}

proptest! {
    // 2000 cases a run; a longer fuzz: `PROPTEST_CASES=1000000 cargo test ... net_fuzz`.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2000),
        ..ProptestConfig::default()
    })]

    #[test]
    fn qtm_parsers_survive_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        qtm(&bytes);
    }

    #[test]
    fn qtm_parsers_survive_mutated_packets(
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        cut in any::<usize>(),
    ) {
        let mut b = qtm_stream();
        for (at, x) in flips {
            let i = at % b.len();
            b[i] ^= x;
        }
        let n = b.len();
        qtm(&b[..cut % (n + 1)]);
    }

    #[test]
    fn natnet_parsers_survive_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        natnet(&bytes);
    }

    #[test]
    fn natnet_parsers_survive_mutated_messages(
        which in 0usize..6,
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        cut in any::<usize>(),
    ) {
        let mut b = natnet_messages(VERSIONS[which % 3]).swap_remove(which / 3);
        for (at, x) in flips {
            let i = at % b.len();
            b[i] ^= x;
        }
        let n = b.len();
        natnet(&b[..cut % (n + 1)]);
    }
}
