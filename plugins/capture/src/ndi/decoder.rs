//! Splits the byte stream from a device into replies, resynchronising after garbage.
//!
//! Binary replies start with `C4 A5`; their length is trusted only once the header CRC
//! matches, and the body is delivered only when its CRC matches too. ASCII replies end with
//! `<CR>` and must carry a valid CRC; bytes before a valid reply are skipped and counted. The
//! buffer is allocated once; decoding allocates nothing.

use super::crc::crc16;
use super::reply::{AsciiReply, is_reply_byte, parse_ascii};

/// First two bytes of a binary reply (0xA5C4, little-endian).
pub const BINARY_START: [u8; 2] = [0xC4, 0xA5];
/// Longest binary body accepted (BX replies of hundreds of markers fit).
pub const MAX_BODY: usize = 16 * 1024;

/// One reply found in the stream.
#[derive(Debug, PartialEq, Eq)]
pub enum Decoded<'a> {
    /// Body of a binary reply whose two CRCs matched.
    Binary(&'a [u8]),
    Ascii(AsciiReply<'a>),
}

/// Counters of what the decoder had to skip.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderCounts {
    /// Times bytes were skipped to find the next reply.
    pub resyncs: u64,
    /// Bytes skipped in total.
    pub skipped_bytes: u64,
    /// Replies recognised as such whose CRC failed (binary body, or a printable ASCII line).
    pub corrupt: u64,
}

/// Incremental reply decoder over a fixed-capacity buffer.
pub struct Decoder {
    buf: Vec<u8>,
    start: usize,
    end: usize,
    /// Bytes at the start of the buffer already known to hold no `<CR>`.
    scanned: usize,
    pub counts: DecoderCounts,
}

enum Step {
    NeedMore,
    Skip(usize),
    Corrupt(usize),
    Binary(usize, usize),
    Ascii(usize, usize),
}

impl Decoder {
    /// A decoder able to hold `capacity` bytes of undecoded input (at least one full reply).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(MAX_BODY + 8);
        Decoder {
            buf: vec![0; capacity],
            start: 0,
            end: 0,
            scanned: 0,
            counts: DecoderCounts::default(),
        }
    }

    /// Drops every buffered byte (after a reconnect or a deliberate flush).
    pub fn clear(&mut self) {
        self.start = 0;
        self.end = 0;
        self.scanned = 0;
    }

    /// Number of undecoded bytes held.
    pub fn pending(&self) -> usize {
        self.end - self.start
    }

    /// The free tail of the buffer to read into; call [`Decoder::filled`] with the count read.
    pub fn space(&mut self) -> &mut [u8] {
        if self.start > 0 && (self.end == self.buf.len() || self.start > self.buf.len() / 2) {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        if self.end == self.buf.len() {
            // Full of bytes that never formed a reply: keep the newest half.
            let keep = self.buf.len() / 2;
            self.counts.resyncs += 1;
            self.counts.skipped_bytes += (self.end - keep) as u64;
            self.buf.copy_within(self.end - keep..self.end, 0);
            self.end = keep;
            self.scanned = 0;
        }
        &mut self.buf[self.end..]
    }

    /// Marks `n` bytes of [`Decoder::space`] as filled.
    pub fn filled(&mut self, n: usize) {
        self.end = (self.end + n).min(self.buf.len());
    }

    /// Appends bytes (convenience for tests and in-memory sources).
    pub fn push(&mut self, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            let space = self.space();
            let n = space.len().min(bytes.len());
            space[..n].copy_from_slice(&bytes[..n]);
            self.filled(n);
            bytes = &bytes[n..];
        }
    }

    /// The next complete reply, or `None` when more bytes are needed.
    pub fn next_reply(&mut self) -> Option<Decoded<'_>> {
        loop {
            match self.step() {
                Step::NeedMore => return None,
                Step::Skip(n) => {
                    self.counts.resyncs += 1;
                    self.counts.skipped_bytes += n as u64;
                    self.consume(n);
                }
                Step::Corrupt(n) => {
                    self.counts.corrupt += 1;
                    self.consume(n);
                }
                Step::Binary(body, total) => {
                    let at = self.start;
                    self.consume(total);
                    return Some(Decoded::Binary(&self.buf[at + 6..at + 6 + body]));
                }
                Step::Ascii(from, len) => {
                    let at = self.start;
                    self.consume(from + len + 1);
                    if from > 0 {
                        self.counts.resyncs += 1;
                        self.counts.skipped_bytes += from as u64;
                    }
                    let line = &self.buf[at + from..at + from + len];
                    return parse_ascii(line).ok().map(Decoded::Ascii);
                }
            }
        }
    }

    fn consume(&mut self, n: usize) {
        self.start += n;
        self.scanned = self.scanned.saturating_sub(n);
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
            self.scanned = 0;
        }
    }

    fn step(&mut self) -> Step {
        let data = &self.buf[self.start..self.end];
        if data.is_empty() {
            return Step::NeedMore;
        }
        if data.len() >= 2 && data[..2] == BINARY_START {
            return binary_step(data);
        }
        if data.len() == 1 && data[0] == BINARY_START[0] {
            return Step::NeedMore;
        }
        // ASCII (or garbage): find the first <CR> or binary start.
        let from = self.scanned.min(data.len());
        let cr = data[from..]
            .iter()
            .position(|&b| b == b'\r')
            .map(|p| p + from);
        let bin = data.windows(2).position(|w| w == BINARY_START);
        match (cr, bin) {
            (_, Some(b)) if cr.is_none_or(|c| b < c) && b > 0 => {
                // Printable text cut short by a binary reply: a truncated ASCII reply.
                if data[..b].iter().all(|&x| is_reply_byte(x)) && b >= 4 {
                    Step::Corrupt(b)
                } else {
                    Step::Skip(b)
                }
            }
            (Some(c), _) => ascii_step(&data[..c]),
            _ => {
                self.scanned = data.len().saturating_sub(1);
                Step::NeedMore
            }
        }
    }
}

fn binary_step(data: &[u8]) -> Step {
    if data.len() < 6 {
        return Step::NeedMore;
    }
    let header_crc = u16::from_le_bytes([data[4], data[5]]);
    let len = usize::from(u16::from_le_bytes([data[2], data[3]]));
    if crc16(&data[..4]) != header_crc || len > MAX_BODY {
        return Step::Skip(1);
    }
    let total = 6 + len + 2;
    if data.len() < total {
        return Step::NeedMore;
    }
    let body_crc = u16::from_le_bytes([data[6 + len], data[7 + len]]);
    if crc16(&data[6..6 + len]) != body_crc {
        // Length was trusted but the body is damaged (or cut and overrun by the next reply):
        // skip only the start sequence so a reply hidden inside is still found.
        return Step::Corrupt(2);
    }
    Step::Binary(len, total)
}

/// A line ending at `<CR>`: the valid reply it ends with, if any.
fn ascii_step(line: &[u8]) -> Step {
    for from in 0..line.len().saturating_sub(3) {
        let tail = &line[from..];
        if tail.iter().all(|&b| is_reply_byte(b)) && parse_ascii(tail).is_ok() {
            return Step::Ascii(from, tail.len());
        }
    }
    if line.len() >= 4 && line.iter().all(|&b| is_reply_byte(b)) {
        Step::Corrupt(line.len() + 1)
    } else {
        Step::Skip(line.len() + 1)
    }
}

/// Wraps a binary body into a complete reply (start, length, header CRC, body, body CRC).
pub fn push_binary_reply(out: &mut Vec<u8>, body: &[u8]) {
    let start = out.len();
    out.extend_from_slice(&BINARY_START);
    out.extend_from_slice(&(body.len() as u16).to_le_bytes());
    let hc = crc16(&out[start..start + 4]);
    out.extend_from_slice(&hc.to_le_bytes());
    out.extend_from_slice(body);
    out.extend_from_slice(&crc16(body).to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binary(body: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        push_binary_reply(&mut v, body);
        v
    }

    #[test]
    fn decodes_ascii_and_binary_in_sequence() {
        let mut d = Decoder::new(0);
        d.push(b"OKAYA896\r");
        d.push(&binary(&[1, 2, 3, 0x0D, 0xC4]));
        d.push(b"ERROR046802\r");
        assert_eq!(d.next_reply(), Some(Decoded::Ascii(AsciiReply::Okay)));
        assert_eq!(
            d.next_reply(),
            Some(Decoded::Binary(&[1, 2, 3, 0x0D, 0xC4]))
        );
        assert_eq!(d.next_reply(), Some(Decoded::Ascii(AsciiReply::Error(4))));
        assert_eq!(d.next_reply(), None);
        assert_eq!(d.counts, DecoderCounts::default());
    }

    #[test]
    fn waits_for_split_replies() {
        let mut d = Decoder::new(0);
        let b = binary(&[9; 40]);
        d.push(&b[..1]);
        assert_eq!(d.next_reply(), None);
        d.push(&b[1..5]);
        assert_eq!(d.next_reply(), None);
        d.push(&b[5..30]);
        assert_eq!(d.next_reply(), None);
        d.push(&b[30..]);
        assert_eq!(d.next_reply(), Some(Decoded::Binary(&[9; 40])));
        d.push(b"OKA");
        assert_eq!(d.next_reply(), None);
        d.push(b"YA896\r");
        assert_eq!(d.next_reply(), Some(Decoded::Ascii(AsciiReply::Okay)));
    }

    #[test]
    fn resyncs_after_garbage_and_fake_headers() {
        let mut d = Decoder::new(0);
        // Garbage with a fake start sequence whose header CRC is wrong, and a length of 60000.
        d.push(&[0x00, 0xC4, 0xA5, 0x60, 0xEA, 0x12, 0x34, 0x7F]);
        d.push(&binary(&[5, 6, 7]));
        d.push(b"\x01\x02zzOKAYA896\r");
        assert_eq!(d.next_reply(), Some(Decoded::Binary(&[5, 6, 7])));
        assert_eq!(d.next_reply(), Some(Decoded::Ascii(AsciiReply::Okay)));
        assert!(d.counts.resyncs >= 2);
        assert_eq!(d.counts.corrupt, 0);
    }

    #[test]
    fn bad_body_crc_is_corrupt_and_the_next_reply_survives() {
        let mut d = Decoder::new(0);
        let mut bad = binary(&[1; 20]);
        bad[10] ^= 0x40;
        d.push(&bad);
        d.push(&binary(&[2; 4]));
        assert_eq!(d.next_reply(), Some(Decoded::Binary(&[2; 4])));
        assert_eq!(d.counts.corrupt, 1);
    }

    #[test]
    fn cut_binary_reply_overrun_by_the_next_one() {
        let mut d = Decoder::new(0);
        let first = binary(&[3; 30]);
        d.push(&first[..20]);
        d.push(&binary(&[4; 30]));
        assert_eq!(d.next_reply(), Some(Decoded::Binary(&[4; 30])));
        assert_eq!(d.counts.corrupt, 1);
    }

    #[test]
    fn error_reply_is_not_a_crc_failure() {
        let mut d = Decoder::new(0);
        let mut line = Vec::new();
        crate::ndi::reply::push_error_reply(&mut line, 0x0D);
        d.push(&line);
        assert_eq!(
            d.next_reply(),
            Some(Decoded::Ascii(AsciiReply::Error(0x0D)))
        );
        assert_eq!(d.counts, DecoderCounts::default());
    }

    #[test]
    fn never_grows_and_survives_endless_garbage() {
        let mut d = Decoder::new(0);
        let cap = d.space().len();
        for i in 0..200_000u32 {
            d.push(&[(i % 251) as u8 | 0x80]);
            while d.next_reply().is_some() {}
        }
        assert!(d.pending() <= cap);
        d.push(b"\rOKAYA896\r");
        assert_eq!(d.next_reply(), Some(Decoded::Ascii(AsciiReply::Okay)));
    }

    mod fuzz {
        //! Property tests (also the fuzz target: `PROPTEST_CASES=... cargo test ... fuzz`).
        use super::*;
        use crate::ndi::bx::TrackingData;
        use proptest::prelude::*;

        proptest! {
            /// Arbitrary bytes, split anywhere, then a valid reply: no panic, bounded buffer,
            /// every decoded body parses or fails cleanly, and the valid reply is still found.
            #[test]
            fn garbage_then_a_valid_reply(chunks in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..300), 0..20), options in any::<u16>()) {
                let mut d = Decoder::new(0);
                let mut data = TrackingData::default();
                for c in &chunks {
                    d.push(c);
                    while let Some(r) = d.next_reply() {
                        match r {
                            Decoded::Binary(body) => { let _ = data.parse_bx(options, body); }
                            Decoded::Ascii(AsciiReply::Text(t)) => { let _ = data.parse_tx(options, t); }
                            Decoded::Ascii(_) => {}
                        }
                    }
                    prop_assert!(d.pending() <= MAX_BODY + 8 + 300);
                }
                // Whatever came before, a CR-terminated garbage line and two replies resync.
                d.push(b"\r");
                let mut ok = Vec::new();
                push_binary_reply(&mut ok, &[0, 0, 0]);
                ok.extend_from_slice(b"OKAYA896\r");
                d.push(&ok);
                d.push(&ok);
                let mut found = 0;
                // Zeros complete any long frame whose random header happened to pass its CRC.
                for _ in 0..=MAX_BODY / 1024 {
                    while let Some(r) = d.next_reply() {
                        found += usize::from(matches!(r, Decoded::Ascii(AsciiReply::Okay)));
                    }
                    d.push(&[0; 1024]);
                }
                prop_assert!(found >= 1);
            }

            /// The BX and TX parsers on arbitrary input: an error or data, never a panic.
            #[test]
            fn parsers_never_panic(body in prop::collection::vec(any::<u8>(), 0..600), options in any::<u16>()) {
                let mut data = TrackingData::default();
                let _ = data.parse_bx(options & crate::ndi::bx::SUPPORTED, &body);
                let _ = data.parse_tx(options & crate::ndi::tx::SUPPORTED, &body);
                let _ = crate::ndi::reply::parse_ascii(&body);
                let _ = crate::ndi::command::parse_command(&body);
            }
        }
    }
}
