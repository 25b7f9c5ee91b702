//! `TX` ASCII replies, the fallback when a device does not answer `BX`.
//!
//! Layout (ndicapi `ndiTXHelper`, sawNDITracker): handle count (2 hex); per handle: handle
//! (2 hex), then `MISSING`, `DISABLED`, `UNOCCUPIED` or a 51-character transform (Q0 Qx Qy Qz
//! as sign + 5 digits ×1e-4, Tx Ty Tz as sign + 6 digits ×0.01 mm, error sign + 5 digits
//! ×1e-4), port status (8 hex), frame number (8 hex), `<LF>`. With 0x1000: stray count (2 hex),
//! out-of-volume flags (one hex digit per 4 markers), 21 characters per marker; without 0x0800
//! the positions of out-of-volume markers are omitted (the count still includes them: ndicapi's
//! `ndiTXHelper` comment, MITK's `TX1000`). System status (4 hex) last. TX carries no per-tool
//! marker positions (option 0x0008 is BX only).

use super::bx::{
    HANDLE_DISABLED, HANDLE_MISSING, HANDLE_VALID, HandleData, MAX_MARKERS, Marker,
    OPT_NOT_NORMALLY_REPORTED, OPT_STRAYS, OPT_TRANSFORMS, TrackingData, Transform,
};
use super::crc::{parse_hex, push_hex};
use std::io::Write;
use thiserror::Error;

/// Option bits TX supports here.
pub const SUPPORTED: u16 = OPT_TRANSFORMS | OPT_NOT_NORMALLY_REPORTED | OPT_STRAYS;

/// Why a TX payload could not be decoded.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum TxError {
    #[error("TX reply ends at character {at} while reading {field}")]
    Truncated { at: usize, field: &'static str },
    #[error("TX field {field} at character {at} is not a number")]
    BadNumber { at: usize, field: &'static str },
    #[error("TX option bits 0x{bits:04X} are not supported")]
    Unsupported { bits: u16 },
}

impl TrackingData {
    /// Decodes a TX payload (CRC already removed) requested with `options`.
    pub fn parse_tx(&mut self, options: u16, text: &[u8]) -> Result<(), TxError> {
        if options & !SUPPORTED != 0 {
            return Err(TxError::Unsupported {
                bits: options & !SUPPORTED,
            });
        }
        self.clear();
        let mut r = Text { s: text, at: 0 };
        let n = r.hex(2, "handle count")?;
        for _ in 0..n {
            let handle = r.hex(2, "handle")? as u8;
            let first = self.tool_markers.len();
            let mut h = HandleData {
                handle,
                status: HANDLE_VALID,
                transform: None,
                port_status: 0,
                frame: None,
                markers: first..first,
            };
            if options & OPT_TRANSFORMS != 0 {
                if r.eat(b"MISSING") {
                    h.status = HANDLE_MISSING;
                } else if r.eat(b"DISABLED") || r.eat(b"UNOCCUPIED") {
                    h.status = HANDLE_DISABLED;
                } else {
                    let mut q = [0f32; 4];
                    for v in &mut q {
                        *v = r.fixed(5, 1e-4, "quaternion")?;
                    }
                    let mut t = [0f32; 3];
                    for v in &mut t {
                        *v = r.fixed(6, 1e-2, "translation")?;
                    }
                    let error = r.fixed(5, 1e-4, "error")?;
                    h.transform = Some(Transform { q, t, error });
                }
                h.port_status = r.hex(8, "port status")?;
                h.frame = Some(r.hex(8, "frame number")?);
            }
            // Tolerate unknown trailing fields: skip to the end of the handle's line.
            r.skip_line();
            self.handles.push(h);
        }
        if options & OPT_STRAYS != 0 {
            let n = r.hex(2, "stray count")? as usize;
            let flags_at = r.at;
            let flags = r.take(n.div_ceil(4), "out-of-volume flags")?;
            let with_oov = options & OPT_NOT_NORMALLY_REPORTED != 0;
            for i in 0..n {
                let out_of_volume = oov_flag(flags, n, i).ok_or(TxError::BadNumber {
                    at: flags_at,
                    field: "out-of-volume flags",
                })?;
                if out_of_volume && !with_oov {
                    // Without 0x0800 the device omits the positions of out-of-volume markers.
                    continue;
                }
                let p = [
                    r.fixed(6, 1e-2, "stray")?,
                    r.fixed(6, 1e-2, "stray")?,
                    r.fixed(6, 1e-2, "stray")?,
                ];
                self.strays.push(Marker {
                    pos: Some(p),
                    out_of_volume,
                });
            }
        }
        self.system_status = r.hex(4, "system status")? as u16;
        Ok(())
    }

    /// Encodes this data as the payload of a reply to `TX:options` (appending, no CRC).
    pub fn encode_tx(&self, options: u16, out: &mut Vec<u8>) {
        let with_handles = options & OPT_TRANSFORMS != 0;
        push_hex(
            out,
            if with_handles {
                self.handles.len() as u32
            } else {
                0
            },
            2,
        );
        if with_handles {
            for h in &self.handles {
                push_hex(out, u32::from(h.handle), 2);
                match h.transform {
                    _ if h.status & HANDLE_DISABLED != 0 => out.extend_from_slice(b"DISABLED"),
                    Some(t) if h.status & HANDLE_MISSING == 0 => {
                        for v in t.q {
                            push_fixed(out, v, 5, 1e-4);
                        }
                        for v in t.t {
                            push_fixed(out, v, 6, 1e-2);
                        }
                        push_fixed(out, t.error, 5, 1e-4);
                    }
                    _ => out.extend_from_slice(b"MISSING"),
                }
                push_hex(out, h.port_status, 8);
                push_hex(out, h.frame.unwrap_or(0), 8);
                out.push(b'\n');
            }
        }
        if options & OPT_STRAYS != 0 {
            let with_oov = options & OPT_NOT_NORMALLY_REPORTED != 0;
            // TX cannot say "missing" for a stray: only markers with a position are reported.
            let seen = || {
                self.strays
                    .iter()
                    .filter(|m| m.pos.is_some())
                    .take(MAX_MARKERS)
            };
            let n = seen().count();
            push_hex(out, n as u32, 2);
            let digits = n.div_ceil(4);
            let flags_at = out.len();
            out.resize(flags_at + digits, 0);
            for (i, m) in seen().enumerate() {
                if m.out_of_volume {
                    let bit = 4 * digits - n + i;
                    out[flags_at + bit / 4] |= 8 >> (bit % 4);
                }
            }
            for d in &mut out[flags_at..] {
                *d = HEX[usize::from(*d)];
            }
            for m in seen().filter(|m| with_oov || !m.out_of_volume) {
                for v in m.pos.unwrap_or_default() {
                    push_fixed(out, v, 6, 1e-2);
                }
            }
        }
        push_hex(out, u32::from(self.system_status), 4);
    }
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

/// Whether stray `i` of `n` is flagged out of volume: the flags are hex digits read most
/// significant bit first, padding bits in front, so marker `i` is bit `4·digits − n + i` from
/// the most significant (sawNDITracker's reading; `None` for a digit that is not hex).
fn oov_flag(flags: &[u8], n: usize, i: usize) -> Option<bool> {
    let bit = 4 * flags.len() - n + i;
    let digit = (flags[bit / 4] as char).to_digit(16)?;
    Some(digit & (8 >> (bit % 4)) != 0)
}

/// Sign and `digits` decimal digits of `v / unit`, clamped to the field's range.
fn push_fixed(out: &mut Vec<u8>, v: f32, digits: u32, unit: f64) {
    let max = 10i64.pow(digits) - 1;
    let n = ((f64::from(v) / unit).round() as i64).clamp(-max, max);
    let sign = if n < 0 { b'-' } else { b'+' };
    out.push(sign);
    // Writing into a Vec cannot fail.
    let _ = write!(out, "{:0width$}", n.abs(), width = digits as usize);
}

struct Text<'a> {
    s: &'a [u8],
    at: usize,
}

impl<'a> Text<'a> {
    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], TxError> {
        let b = self.s.get(self.at..self.at + n).ok_or(TxError::Truncated {
            at: self.s.len(),
            field,
        })?;
        self.at += n;
        Ok(b)
    }
    fn eat(&mut self, word: &[u8]) -> bool {
        let hit = self.s[self.at..].starts_with(word);
        if hit {
            self.at += word.len();
        }
        hit
    }
    fn skip_line(&mut self) {
        match self.s[self.at..].iter().position(|&b| b == b'\n') {
            Some(p) => self.at += p + 1,
            None => self.at = self.s.len(),
        }
    }
    fn hex(&mut self, n: usize, field: &'static str) -> Result<u32, TxError> {
        let at = self.at;
        parse_hex(self.take(n, field)?).ok_or(TxError::BadNumber { at, field })
    }
    fn fixed(&mut self, digits: usize, unit: f64, field: &'static str) -> Result<f32, TxError> {
        let at = self.at;
        let b = self.take(digits + 1, field)?;
        let sign = match b[0] {
            b'+' => 1.0,
            b'-' => -1.0,
            _ => return Err(TxError::BadNumber { at, field }),
        };
        let mut v = 0i64;
        for &c in &b[1..] {
            let d = (c as char)
                .to_digit(10)
                .ok_or(TxError::BadNumber { at, field })?;
            v = v * 10 + i64::from(d);
        }
        Ok((sign * v as f64 * unit) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tx_1801_round_trips_at_its_resolution() {
        let mut d = TrackingData::default();
        d.handles.push(HandleData {
            handle: 1,
            status: HANDLE_VALID,
            transform: Some(Transform {
                q: [0.5, -0.5, 0.5, -0.5],
                t: [12.34, -5678.9, 0.01],
                error: 0.1234,
            }),
            port_status: 0x31,
            frame: Some(1234),
            markers: 0..0,
        });
        d.handles.push(HandleData {
            handle: 2,
            status: HANDLE_MISSING,
            transform: None,
            port_status: 0x11,
            frame: Some(1234),
            markers: 0..0,
        });
        d.strays = vec![
            Marker {
                pos: Some([10.5, -20.25, -1500.0]),
                out_of_volume: false,
            },
            Marker {
                pos: Some([1.0, 2.0, 3.0]),
                out_of_volume: true,
            },
            Marker {
                pos: Some([-1.0, -2.0, -3.0]),
                out_of_volume: false,
            },
        ];
        d.system_status = 0x40;
        let mut text = Vec::new();
        d.encode_tx(0x1801, &mut text);
        let mut back = TrackingData::default();
        back.parse_tx(0x1801, &text).unwrap();
        assert_eq!(back.handles[1], d.handles[1]);
        assert_eq!(back.handles[0].frame, Some(1234));
        let t = back.handles[0].transform.unwrap();
        assert!((t.t[1] + 5678.9).abs() < 0.006 && (t.q[3] + 0.5).abs() < 1e-6);
        assert_eq!(back.strays.len(), 3);
        assert_eq!(
            back.strays
                .iter()
                .map(|m| m.out_of_volume)
                .collect::<Vec<_>>(),
            [false, true, false]
        );
        assert_eq!(back.strays[0].pos, Some([10.5, -20.25, -1500.0]));
        assert_eq!(back.system_status, 0x40);
        // The OOV digit for 3 markers with the middle one out: bits 0b0010.
        assert_eq!(&text[text.len() - 4 - 63 - 1..text.len() - 4 - 63], b"2");
    }

    #[test]
    fn tx_errors_are_reported_not_panics() {
        let mut text = Vec::new();
        TrackingData::default().encode_tx(0x1801, &mut text);
        let mut d = TrackingData::default();
        d.parse_tx(0x1801, &text).unwrap();
        for cut in 0..text.len() {
            assert!(d.parse_tx(0x1801, &text[..cut]).is_err());
        }
        assert!(matches!(
            d.parse_tx(0x1801, b"0G"),
            Err(TxError::BadNumber { .. })
        ));
        assert!(matches!(
            d.parse_tx(0x0008, b"00"),
            Err(TxError::Unsupported { bits: 8 })
        ));
    }
}
