//! The journal format: an 8-byte magic, then records `[len u32][crc32 u32][payload]` (little
//! endian, CRC-32/ISO-HDLC of the payload). The first record is the header (rate, labels); each
//! later record is one frame. A reader stops at the first short or mismatching record.

use crate::{FrameFlags, MarkerFrame};
use nalgebra::Point3;
use std::io::Read;
use std::sync::Arc;

pub const MAGIC: &[u8; 8] = b"BIPJRNL1";
const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
const TAG_HEADER: u8 = 0x48;
const TAG_FRAME: u8 = 0x46;
/// Largest label the header stores (bytes).
pub const MAX_LABEL: usize = 255;

/// Why reading records stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Tail {
    /// The file ends exactly after a record.
    Clean,
    /// The last record is cut short (the process died mid-write, or the disk filled).
    Torn,
    /// A record's length or checksum is wrong.
    Corrupt,
}

/// One step of reading records.
pub enum Next {
    Record(Vec<u8>),
    End(Tail),
}

/// Appends one framed record holding `payload` to `out`.
pub fn frame_record(payload: &[u8], out: &mut Vec<u8>) {
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&CRC.checksum(payload).to_le_bytes());
    out.extend_from_slice(payload);
}

/// Header payload: tag, version, rate, label count, then each label (u8 length + UTF-8).
pub fn header_payload(labels: &[String], rate_hz: f64) -> Vec<u8> {
    let mut p = vec![TAG_HEADER, 1];
    p.extend_from_slice(&rate_hz.to_le_bytes());
    p.extend_from_slice(&(labels.len() as u32).to_le_bytes());
    for l in labels {
        let b = &l.as_bytes()[..l.len().min(MAX_LABEL)];
        p.push(b.len() as u8);
        p.extend_from_slice(b);
    }
    p
}

/// Decodes a header payload.
pub fn parse_header(p: &[u8]) -> Option<(Arc<[String]>, f64)> {
    if p.len() < 14 || p[0] != TAG_HEADER || p[1] != 1 {
        return None;
    }
    let rate = f64::from_le_bytes(p[2..10].try_into().ok()?);
    let n = u32::from_le_bytes(p[10..14].try_into().ok()?) as usize;
    let mut labels = Vec::with_capacity(n.min(p.len()));
    let mut at = 14;
    for _ in 0..n {
        let len = *p.get(at)? as usize;
        labels.push(String::from_utf8_lossy(p.get(at + 1..at + 1 + len)?).into_owned());
        at += 1 + len;
    }
    Some((labels.into(), rate))
}

/// Largest frame payload for `n` markers.
pub fn max_frame_payload(n: usize) -> usize {
    1 + 8 + 8 + 4 + n.div_ceil(8) + 24 * n
}

/// Writes a frame's payload into `out` (cleared first; no allocation once it has grown).
pub fn frame_payload(f: &MarkerFrame, out: &mut Vec<u8>) {
    out.clear();
    out.push(TAG_FRAME);
    out.extend_from_slice(&f.frame_no.to_le_bytes());
    out.extend_from_slice(&f.time.to_le_bytes());
    out.extend_from_slice(&f.flags.0.to_le_bytes());
    let n = f.markers.len();
    let start = out.len();
    out.resize(start + n.div_ceil(8), 0);
    for (i, m) in f.markers.iter().enumerate() {
        if let Some(p) = m {
            out[start + i / 8] |= 1 << (i % 8);
            for v in [p.x, p.y, p.z] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
}

/// Decodes a frame payload for `labels`.
pub fn parse_frame(p: &[u8], labels: &Arc<[String]>) -> Option<MarkerFrame> {
    let n = labels.len();
    if p.first() != Some(&TAG_FRAME) || p.len() < 21 + n.div_ceil(8) {
        return None;
    }
    let u64_at = |at: usize| Some(u64::from_le_bytes(p.get(at..at + 8)?.try_into().ok()?));
    let frame_no = u64_at(1)?;
    let time = f64::from_bits(u64_at(9)?);
    let flags = FrameFlags(u32::from_le_bytes(p[17..21].try_into().ok()?));
    let bits = &p[21..21 + n.div_ceil(8)];
    let mut at = 21 + bits.len();
    let mut f = MarkerFrame::empty(labels.clone(), time, frame_no);
    f.flags = flags;
    for (i, m) in f.markers.iter_mut().enumerate() {
        if bits[i / 8] & (1 << (i % 8)) != 0 {
            let v = |k: usize| u64_at(at + 8 * k).map(f64::from_bits);
            *m = Some(Point3::new(v(0)?, v(1)?, v(2)?));
            at += 24;
        }
    }
    (at == p.len()).then_some(f)
}

/// Reads the next record; `max_len` bounds the payload (anything longer is corrupt).
pub fn next_record(r: &mut impl Read, max_len: usize) -> std::io::Result<Next> {
    let mut head = [0u8; 8];
    match read_full(r, &mut head)? {
        0 => return Ok(Next::End(Tail::Clean)),
        8 => {}
        _ => return Ok(Next::End(Tail::Torn)),
    }
    let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
    let crc = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
    if len > max_len {
        return Ok(Next::End(Tail::Corrupt));
    }
    let mut payload = vec![0u8; len];
    if read_full(r, &mut payload)? < len {
        return Ok(Next::End(Tail::Torn));
    }
    if CRC.checksum(&payload) != crc {
        return Ok(Next::End(Tail::Corrupt));
    }
    Ok(Next::Record(payload))
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> MarkerFrame {
        let labels: Arc<[String]> = (0..11).map(|i| format!("M{i}")).collect::<Vec<_>>().into();
        let mut f = MarkerFrame::empty(labels, 1.25, 42);
        f.markers[0] = Some(Point3::new(1.0, -2.0, 3.5));
        f.markers[9] = Some(Point3::new(0.1, 0.2, 0.3));
        f.flags.insert(FrameFlags::AFTER_GAP);
        f
    }

    #[test]
    fn frame_roundtrip_and_size_bound() {
        let f = frame();
        let mut p = Vec::new();
        frame_payload(&f, &mut p);
        assert!(p.len() <= max_frame_payload(11));
        assert_eq!(parse_frame(&p, &f.labels), Some(f.clone()));
        for cut in 0..p.len() {
            assert_eq!(parse_frame(&p[..cut], &f.labels), None);
        }
    }

    #[test]
    fn records_detect_torn_and_corrupt_tails() {
        let mut file = Vec::new();
        frame_record(b"hello", &mut file);
        frame_record(b"world", &mut file);
        let mut r = &file[..];
        assert!(matches!(next_record(&mut r, 64).unwrap(), Next::Record(p) if p == b"hello"));
        let mut torn = &file[..file.len() - 1];
        let _ = next_record(&mut torn, 64).unwrap();
        assert!(matches!(
            next_record(&mut torn, 64).unwrap(),
            Next::End(Tail::Torn)
        ));
        let mut bad = file.clone();
        *bad.last_mut().unwrap() ^= 1;
        let mut r = &bad[..];
        let _ = next_record(&mut r, 64).unwrap();
        assert!(matches!(
            next_record(&mut r, 64).unwrap(),
            Next::End(Tail::Corrupt)
        ));
        assert!(matches!(
            next_record(&mut &file[..], 3).unwrap(),
            Next::End(Tail::Corrupt)
        ));
    }

    #[test]
    fn header_roundtrip() {
        let labels = vec!["T01".to_string(), "T25".to_string()];
        let p = header_payload(&labels, 600.0);
        let (l, r) = parse_header(&p).unwrap();
        assert_eq!(&l[..], &labels[..]);
        assert_eq!(r, 600.0);
        assert!(parse_header(&p[..p.len() - 1]).is_none());
    }
}
