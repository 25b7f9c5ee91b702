//! The NDI reply decoder against golden bytes written from the protocol note
//! (`shared/reference/ndi-capi-and-streaming-protocols.md` §1.3, §1.6, §1.7), not from our
//! encoder: BX replies with tool markers (option 0x0008) and strays (0x1000), TX replies with
//! strays with and without 0x0800. The bytes were laid out by hand from the note's tables (an
//! independent Python `struct.pack` and bitwise CRC-16/ARC), framing and CRCs included; each
//! field is checked against the value written, then our encoder must give the same bytes back.

use bip_capture::ndi::bx::{
    HANDLE_DISABLED, HANDLE_MISSING, HANDLE_VALID, Marker, TrackingData, Transform,
};
use bip_capture::ndi::decoder::{Decoded, Decoder};
use bip_capture::ndi::reply::AsciiReply;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).expect("hex byte"))
        .collect()
}

/// The body of the one binary reply in `bytes` (both CRCs checked by the decoder).
fn binary_body(bytes: &[u8]) -> Vec<u8> {
    let mut d = Decoder::new(0);
    d.push(bytes);
    let body = match d.next_reply() {
        Some(Decoded::Binary(b)) => b.to_vec(),
        other => panic!("not a binary reply: {other:?}"),
    };
    assert_eq!(d.pending(), 0);
    assert_eq!(d.counts.corrupt + d.counts.resyncs, 0);
    body
}

/// The payload of the one ASCII text reply in `bytes` (CRC checked, removed).
fn text_payload(bytes: &[u8]) -> Vec<u8> {
    let mut d = Decoder::new(0);
    d.push(bytes);
    let text = match d.next_reply() {
        Some(Decoded::Ascii(AsciiReply::Text(t))) => t.to_vec(),
        other => panic!("not a text reply: {other:?}"),
    };
    assert_eq!(d.pending(), 0);
    text
}

fn at(pos: [f32; 3]) -> Marker {
    Marker {
        pos: Some(pos),
        out_of_volume: false,
    }
}

fn oov(pos: [f32; 3]) -> Marker {
    Marker {
        pos: Some(pos),
        out_of_volume: true,
    }
}

/// `BX:1809`: three handles (valid with transform and three tool markers, one `EE EE EE EE`
/// and one out of volume; missing; disabled), nine strays (out-of-volume bits over two bytes,
/// the ninth set), system status 0x8001. Header: `C4 A5`, length 0x00CF, CRC `78 E3`.
const BX_1809: &str = "C4 A5 CF 00 78 E3 03 0A 01 00 00 00 3F 00 00 00 BF 00 00 00 3F 00 00 00 BF \
    00 00 28 41 00 00 A2 C1 00 80 BB C4 00 00 00 3E 31 00 00 00 80 FF FF FF 03 04 00 00 C0 3F \
    00 00 10 C0 00 00 7A 44 EE EE EE EE EE EE EE EE EE EE EE EE 00 08 2F C4 00 00 40 40 00 80 \
    BB C4 0B 02 11 00 00 00 80 FF FF FF 00 0C 04 09 00 01 00 00 00 00 00 00 A2 C1 00 80 BB C4 \
    00 00 28 41 00 00 A2 C1 00 60 BB C4 00 00 A8 41 00 00 A2 C1 00 40 BB C4 00 00 FC 41 00 00 \
    A2 C1 00 20 BB C4 00 00 28 42 00 00 A2 C1 00 00 BB C4 00 00 52 42 00 00 A2 C1 00 E0 BA C4 \
    00 00 7C 42 00 00 A2 C1 00 C0 BA C4 00 00 93 42 00 00 A2 C1 00 A0 BA C4 00 00 A8 42 00 00 \
    A2 C1 00 80 BA C4 01 80 4B 08";

/// `BX:0008`: tool markers without transforms (no port status, no frame number): handle 1
/// valid with two markers (the second out of volume), handle 2 missing with none.
const BX_0008: &str = "C4 A5 22 00 35 B3 02 01 01 02 02 00 00 C8 42 00 00 48 43 00 00 96 C3 00 00 \
    00 BF 00 00 80 3E 00 00 FA C4 02 02 00 00 00 9C 1C";

/// `TX:1801`: handle 0A with its transform, handle 0B `MISSING`, five strays of which the
/// second and fifth are out of volume (flags `09`: padding 3 bits, then markers 0..4 from the
/// most significant bit), system status 0040, CRC 602A.
const TX_1801: &[u8] = b"020A+05000-05000+05000-05000+001050-002025-150000+0125000000031FFFFFF80\n\
0BMISSING00000011FFFFFF80\n\
0509+001234-005678-150000+000100+000200+000300-000001+000000+240050+009999-009999+000000\
-123456+000700-0008000040602A\r";

/// `TX:1001`, the same strays without 0x0800: the count (5) and flags (`09`) include the
/// out-of-volume markers, whose positions are omitted (three triplets follow).
const TX_1001: &[u8] =
    b"000509+001234-005678-150000-000001+000000+240050+009999-009999+000000004035A0\r";

const FRAME: u32 = 0xFFFF_FF80;

fn strays_of_bx_1809() -> Vec<Marker> {
    (0..9)
        .map(|i| Marker {
            pos: Some([10.5 * i as f32, -20.25, -1500.0 + i as f32]),
            out_of_volume: i == 8,
        })
        .collect()
}

#[test]
fn bx_1809_tool_markers_and_strays_field_by_field() {
    let bytes = hex(BX_1809);
    let body = binary_body(&bytes);
    assert_eq!(body.len(), 0xCF);
    let mut d = TrackingData::default();
    d.parse_bx(0x1809, &body).expect("golden BX:1809");

    assert_eq!(d.handles.len(), 3);
    let h = &d.handles[0];
    assert_eq!((h.handle, h.status), (0x0A, HANDLE_VALID));
    assert_eq!(
        h.transform,
        Some(Transform {
            q: [0.5, -0.5, 0.5, -0.5],
            t: [10.5, -20.25, -1500.0],
            error: 0.125,
        })
    );
    // Parsed from unsigned bytes: no sign extension (the note's pitfall 4).
    assert_eq!((h.port_status, h.frame), (0x31, Some(FRAME)));
    assert_eq!(h.markers, 0..3);
    assert_eq!(
        d.tool_markers,
        [
            at([1.5, -2.25, 1000.0]),
            Marker {
                pos: None,
                out_of_volume: false
            },
            oov([-700.125, 3.0, -1500.0]),
        ]
    );
    let h = &d.handles[1];
    assert_eq!(
        (h.handle, h.status, h.transform),
        (0x0B, HANDLE_MISSING, None)
    );
    assert_eq!(
        (h.port_status, h.frame, h.markers.len()),
        (0x11, Some(FRAME), 0)
    );
    let h = &d.handles[2];
    assert_eq!((h.handle, h.status, h.frame), (0x0C, HANDLE_DISABLED, None));
    assert_eq!(d.strays, strays_of_bx_1809());
    assert_eq!(d.system_status, 0x8001);
    assert_eq!(d.frame_number(), Some(FRAME));

    // Our encoder (the emulator's) writes the same body.
    let mut again = Vec::new();
    d.encode_bx(0x1809, &mut again);
    assert_eq!(again, body);
}

#[test]
fn bx_0008_tool_markers_without_transforms() {
    let body = binary_body(&hex(BX_0008));
    let mut d = TrackingData::default();
    d.parse_bx(0x0008, &body).expect("golden BX:0008");
    assert_eq!(d.handles.len(), 2);
    let (a, b) = (&d.handles[0], &d.handles[1]);
    assert_eq!(
        (a.handle, a.status, a.transform, a.frame),
        (1, HANDLE_VALID, None, None)
    );
    assert_eq!((b.handle, b.status, b.frame), (2, HANDLE_MISSING, None));
    assert_eq!((a.markers.clone(), b.markers.clone()), (0..2, 2..2));
    assert_eq!(
        d.tool_markers,
        [at([100.0, 200.0, -300.0]), oov([-0.5, 0.25, -2000.0])]
    );
    assert!(d.strays.is_empty());
    assert_eq!(d.system_status, 0);
    let mut again = Vec::new();
    d.encode_bx(0x0008, &mut again);
    assert_eq!(again, body);
}

#[test]
fn golden_bx_with_a_flipped_bit_is_not_delivered() {
    for i in [3, 5, 40, 200] {
        let mut bytes = hex(BX_1809);
        bytes[i] ^= 0x10;
        let mut d = Decoder::new(0);
        d.push(&bytes);
        assert!(d.next_reply().is_none(), "bit flipped at byte {i} accepted");
    }
}

fn tx_strays() -> Vec<Marker> {
    vec![
        at([12.34, -56.78, -1500.0]),
        oov([1.0, 2.0, 3.0]),
        at([-0.01, 0.0, 2400.5]),
        at([99.99, -99.99, 0.0]),
        oov([-1234.56, 7.0, -8.0]),
    ]
}

#[test]
fn tx_1801_handles_and_strays_field_by_field() {
    let text = text_payload(TX_1801);
    let mut d = TrackingData::default();
    d.parse_tx(0x1801, &text).expect("golden TX:1801");
    assert_eq!(d.handles.len(), 2);
    let h = &d.handles[0];
    assert_eq!((h.handle, h.status), (0x0A, HANDLE_VALID));
    let t = h.transform.expect("transform");
    let close = |a: &[f32], b: &[f32], tol: f32| a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol);
    assert!(close(&t.q, &[0.5, -0.5, 0.5, -0.5], 1e-6), "{t:?}");
    assert!(close(&t.t, &[10.5, -20.25, -1500.0], 1e-3), "{t:?}");
    assert!((t.error - 0.125).abs() < 1e-6);
    assert_eq!((h.port_status, h.frame), (0x31, Some(FRAME)));
    let h = &d.handles[1];
    assert_eq!(
        (h.handle, h.status, h.transform),
        (0x0B, HANDLE_MISSING, None)
    );
    assert_eq!((h.port_status, h.frame), (0x11, Some(FRAME)));
    assert_eq!(d.strays.len(), 5);
    for (got, want) in d.strays.iter().zip(tx_strays()) {
        assert_eq!(got.out_of_volume, want.out_of_volume);
        assert!(
            close(&got.pos.unwrap(), &want.pos.unwrap(), 1e-3),
            "{got:?}"
        );
    }
    assert_eq!(d.system_status, 0x0040);

    let mut again = Vec::new();
    d.encode_tx(0x1801, &mut again);
    assert_eq!(
        String::from_utf8_lossy(&again),
        String::from_utf8_lossy(&text)
    );
}

#[test]
fn tx_1001_omits_out_of_volume_positions() {
    let text = text_payload(TX_1001);
    let mut d = TrackingData::default();
    d.parse_tx(0x1001, &text).expect("golden TX:1001");
    assert!(d.handles.is_empty());
    let want: Vec<Marker> = tx_strays()
        .into_iter()
        .filter(|m| !m.out_of_volume)
        .collect();
    assert_eq!(d.strays.len(), want.len());
    for (got, want) in d.strays.iter().zip(&want) {
        assert!(!got.out_of_volume);
        let (g, w) = (got.pos.unwrap(), want.pos.unwrap());
        assert!(g.iter().zip(&w).all(|(a, b)| (a - b).abs() < 1e-3), "{g:?}");
    }
    assert_eq!(d.system_status, 0x0040);

    // The emulator, asked TX:1001 with all five strays, writes the golden payload.
    let all = TrackingData {
        strays: tx_strays(),
        system_status: 0x0040,
        ..Default::default()
    };
    let mut again = Vec::new();
    all.encode_tx(0x1001, &mut again);
    assert_eq!(
        String::from_utf8_lossy(&again),
        String::from_utf8_lossy(&text)
    );
}

#[test]
fn tx_with_more_than_32_flagged_strays_encodes_and_decodes() {
    let strays: Vec<Marker> = (0..40)
        .map(|i| Marker {
            pos: Some([i as f32, 0.0, 1.0]),
            out_of_volume: i % 3 == 0,
        })
        .collect();
    let d = TrackingData {
        strays: strays.clone(),
        ..Default::default()
    };
    let mut text = Vec::new();
    d.encode_tx(0x1801, &mut text);
    let mut back = TrackingData::default();
    back.parse_tx(0x1801, &text).unwrap();
    assert_eq!(back.strays, strays);
}
