//! `BX` binary reply bodies: tool transforms, tool marker positions and stray markers.
//!
//! Layout (little-endian, ndicapi `ndiBXHelper`): handle count u8; per handle: handle u8,
//! status u8 (0x01 valid, 0x02 missing, 0x04 disabled: nothing follows); with option 0x0001
//! eight f32 (Q0 Qx Qy Qz Tx Ty Tz error, absent when missing), port status u32, frame number
//! u32; with 0x0008 marker count u8, out-of-volume bits, 3×f32 per marker. With 0x1000 the
//! passive strays: count u8, out-of-volume bits, 3×f32 each. Then system status u16.
//! Positions are in millimetres in the device frame. NDI/OAPI's `BAD_FLOAT` (and anything below
//! `MAX_NEGATIVE`, or non-finite) becomes a missing marker here, at the boundary.

use std::ops::Range;
use thiserror::Error;

/// Option bit: transforms, port status and frame number per handle.
pub const OPT_TRANSFORMS: u16 = 0x0001;
/// Option bit (BX only): 3D positions of the markers of each tool.
pub const OPT_TOOL_MARKERS: u16 = 0x0008;
/// Option bit: also report data not normally reported (out-of-volume markers).
pub const OPT_NOT_NORMALLY_REPORTED: u16 = 0x0800;
/// Option bit: passive stray markers.
pub const OPT_STRAYS: u16 = 0x1000;
/// Every option bit this module reads and writes.
pub const SUPPORTED: u16 =
    OPT_TRANSFORMS | OPT_TOOL_MARKERS | OPT_NOT_NORMALLY_REPORTED | OPT_STRAYS;

/// Handle status bits.
pub const HANDLE_VALID: u8 = 0x01;
pub const HANDLE_MISSING: u8 = 0x02;
pub const HANDLE_DISABLED: u8 = 0x04;

/// The OAPI / NDI "no value" float (bit pattern `EE EE EE EE`).
pub const BAD_FLOAT: f32 = -3.697314e28;
/// Values at or below this are invalid (OAPI `MAX_NEGATIVE`).
pub const MAX_NEGATIVE: f32 = -3.0e28;

/// Hard limit of markers per list (the count is one byte).
pub const MAX_MARKERS: usize = 255;

/// A tool transform: unit quaternion (Q0 first), translation (mm), RMS error (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub q: [f32; 4],
    pub t: [f32; 3],
    pub error: f32,
}

/// One reported marker (mm, device frame); `pos` is `None` when the device sent `BAD_FLOAT`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Marker {
    pub pos: Option<[f32; 3]>,
    pub out_of_volume: bool,
}

/// What one handle (port) reported.
#[derive(Clone, Debug, PartialEq)]
pub struct HandleData {
    pub handle: u8,
    pub status: u8,
    pub transform: Option<Transform>,
    pub port_status: u32,
    /// Device frame number (only with option 0x0001).
    pub frame: Option<u32>,
    /// This handle's markers in [`TrackingData::tool_markers`].
    pub markers: Range<usize>,
}

/// The decoded content of one `BX` (or `TX`) reply; buffers are reused between replies.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrackingData {
    pub handles: Vec<HandleData>,
    pub tool_markers: Vec<Marker>,
    pub strays: Vec<Marker>,
    pub system_status: u16,
}

/// Why a BX body could not be decoded.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum BxError {
    #[error("BX body ends at byte {at} while reading {field}")]
    Truncated { at: usize, field: &'static str },
    #[error("BX option bits 0x{bits:04X} are not supported")]
    Unsupported { bits: u16 },
    #[error("BX body has {extra} bytes after the system status")]
    TrailingBytes { extra: usize },
}

impl TrackingData {
    /// Empty data with room for `handles` handles and `markers` markers per list.
    pub fn with_capacity(handles: usize, markers: usize) -> Self {
        TrackingData {
            handles: Vec::with_capacity(handles),
            tool_markers: Vec::with_capacity(markers),
            strays: Vec::with_capacity(markers),
            system_status: 0,
        }
    }

    pub fn clear(&mut self) {
        self.handles.clear();
        self.tool_markers.clear();
        self.strays.clear();
        self.system_status = 0;
    }

    /// The frame number of the first handle that reports one.
    pub fn frame_number(&self) -> Option<u32> {
        self.handles.iter().find_map(|h| h.frame)
    }

    /// Decodes a BX body requested with `options`, replacing the current content.
    pub fn parse_bx(&mut self, options: u16, body: &[u8]) -> Result<(), BxError> {
        if options & !SUPPORTED != 0 {
            return Err(BxError::Unsupported {
                bits: options & !SUPPORTED,
            });
        }
        self.clear();
        let mut r = Reader { body, at: 0 };
        let n_handles = r.u8("handle count")?;
        for _ in 0..n_handles {
            let handle = r.u8("handle")?;
            let status = r.u8("handle status")?;
            let first = self.tool_markers.len();
            let mut h = HandleData {
                handle,
                status,
                transform: None,
                port_status: 0,
                frame: None,
                markers: first..first,
            };
            if status & HANDLE_DISABLED == 0 {
                if options & OPT_TRANSFORMS != 0 {
                    if status & HANDLE_MISSING == 0 {
                        let mut v = [0f32; 8];
                        for x in &mut v {
                            *x = r.f32("transform")?;
                        }
                        h.transform = Some(Transform {
                            q: [v[0], v[1], v[2], v[3]],
                            t: [v[4], v[5], v[6]],
                            error: v[7],
                        });
                    }
                    h.port_status = r.u32("port status")?;
                    h.frame = Some(r.u32("frame number")?);
                }
                if options & OPT_TOOL_MARKERS != 0 {
                    r.markers(&mut self.tool_markers, "tool markers")?;
                    h.markers = first..self.tool_markers.len();
                }
            }
            self.handles.push(h);
        }
        if options & OPT_STRAYS != 0 {
            r.markers(&mut self.strays, "stray markers")?;
        }
        self.system_status = r.u16("system status")?;
        match body.len() - r.at {
            0 => Ok(()),
            extra => Err(BxError::TrailingBytes { extra }),
        }
    }

    /// Encodes this data as the body of a reply to `BX:options` (appending to `out`).
    pub fn encode_bx(&self, options: u16, out: &mut Vec<u8>) {
        let with_handles = options & (OPT_TRANSFORMS | OPT_TOOL_MARKERS) != 0;
        out.push(if with_handles {
            self.handles.len() as u8
        } else {
            0
        });
        if with_handles {
            for h in &self.handles {
                out.push(h.handle);
                out.push(h.status);
                if h.status & HANDLE_DISABLED != 0 {
                    continue;
                }
                if options & OPT_TRANSFORMS != 0 {
                    if let (Some(t), false) = (h.transform, h.status & HANDLE_MISSING != 0) {
                        for v in t.q.iter().chain(&t.t).chain(std::iter::once(&t.error)) {
                            out.extend_from_slice(&v.to_le_bytes());
                        }
                    }
                    out.extend_from_slice(&h.port_status.to_le_bytes());
                    out.extend_from_slice(&h.frame.unwrap_or(0).to_le_bytes());
                }
                if options & OPT_TOOL_MARKERS != 0 {
                    encode_markers(&self.tool_markers[h.markers.clone()], true, out);
                }
            }
        }
        if options & OPT_STRAYS != 0 {
            encode_markers(&self.strays, options & OPT_NOT_NORMALLY_REPORTED != 0, out);
        }
        out.extend_from_slice(&self.system_status.to_le_bytes());
    }
}

/// Count, out-of-volume bits (marker i = bit i % 8 of byte i / 8) and positions.
fn encode_markers(markers: &[Marker], with_oov: bool, out: &mut Vec<u8>) {
    let n = markers
        .iter()
        .filter(|m| with_oov || !m.out_of_volume)
        .take(MAX_MARKERS)
        .count();
    out.push(n as u8);
    let bits_at = out.len();
    out.resize(bits_at + n.div_ceil(8), 0);
    let kept = markers
        .iter()
        .filter(|m| with_oov || !m.out_of_volume)
        .take(n);
    for (i, m) in kept.enumerate() {
        if m.out_of_volume {
            out[bits_at + i / 8] |= 1 << (i % 8);
        }
        let p = m.pos.unwrap_or([BAD_FLOAT; 3]);
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}

/// A position is valid when every coordinate is finite and above `MAX_NEGATIVE`.
pub fn valid_position(p: [f32; 3]) -> Option<[f32; 3]> {
    p.iter()
        .all(|v| v.is_finite() && *v > MAX_NEGATIVE)
        .then_some(p)
}

struct Reader<'a> {
    body: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], BxError> {
        let bytes = self
            .body
            .get(self.at..self.at + N)
            .ok_or(BxError::Truncated {
                at: self.body.len(),
                field,
            })?;
        self.at += N;
        let mut a = [0u8; N];
        a.copy_from_slice(bytes);
        Ok(a)
    }
    fn u8(&mut self, field: &'static str) -> Result<u8, BxError> {
        Ok(self.take::<1>(field)?[0])
    }
    fn u16(&mut self, field: &'static str) -> Result<u16, BxError> {
        Ok(u16::from_le_bytes(self.take(field)?))
    }
    fn u32(&mut self, field: &'static str) -> Result<u32, BxError> {
        Ok(u32::from_le_bytes(self.take(field)?))
    }
    fn f32(&mut self, field: &'static str) -> Result<f32, BxError> {
        Ok(f32::from_le_bytes(self.take(field)?))
    }
    fn markers(&mut self, into: &mut Vec<Marker>, field: &'static str) -> Result<(), BxError> {
        let n = usize::from(self.u8(field)?);
        let bits_at = self.at;
        let n_bits = n.div_ceil(8);
        if self.body.len() < bits_at + n_bits + 12 * n {
            return Err(BxError::Truncated {
                at: self.body.len(),
                field,
            });
        }
        self.at += n_bits;
        for i in 0..n {
            let p = [self.f32(field)?, self.f32(field)?, self.f32(field)?];
            let out_of_volume = self.body[bits_at + i / 8] & (1 << (i % 8)) != 0;
            into.push(Marker {
                pos: valid_position(p),
                out_of_volume,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn sample() -> TrackingData {
        let mut d = TrackingData::with_capacity(4, 32);
        d.tool_markers.extend([
            Marker {
                pos: Some([1.5, -2.25, 1000.0]),
                out_of_volume: false,
            },
            Marker {
                pos: None,
                out_of_volume: false,
            },
            Marker {
                pos: Some([-700.125, 3.0, -1500.0]),
                out_of_volume: true,
            },
        ]);
        d.handles.push(HandleData {
            handle: 1,
            status: HANDLE_VALID,
            transform: Some(Transform {
                q: [1.0, 0.0, 0.0, 0.0],
                t: [10.0, 20.0, 30.0],
                error: 0.25,
            }),
            port_status: 0x31,
            frame: Some(0xFFFF_FF00),
            markers: 0..3,
        });
        d.handles.push(HandleData {
            handle: 2,
            status: HANDLE_MISSING,
            transform: None,
            port_status: 0x11,
            frame: Some(7),
            markers: 3..3,
        });
        d.handles.push(HandleData {
            handle: 3,
            status: HANDLE_DISABLED,
            transform: None,
            port_status: 0,
            frame: None,
            markers: 3..3,
        });
        d.strays.extend([Marker {
            pos: Some([10.5, -20.25, -1500.0]),
            out_of_volume: false,
        }]);
        d.system_status = 0x0040;
        d
    }

    #[test]
    fn bx_1809_round_trips() {
        let d = sample();
        let mut body = Vec::new();
        d.encode_bx(0x1809, &mut body);
        let mut back = TrackingData::with_capacity(4, 32);
        back.parse_bx(0x1809, &body).unwrap();
        assert_eq!(back, d);
        assert_eq!(back.frame_number(), Some(0xFFFF_FF00));
    }

    #[test]
    fn bad_float_is_missing_at_the_boundary() {
        assert_eq!(BAD_FLOAT.to_bits(), 0xEEEE_EEEE);
        assert_eq!(valid_position([BAD_FLOAT, 0.0, 0.0]), None);
        assert_eq!(valid_position([0.0, f32::NAN, 0.0]), None);
        assert_eq!(valid_position([1.0, 2.0, 3.0]), Some([1.0, 2.0, 3.0]));
        let mut body = vec![0u8, 1, 0];
        body.extend_from_slice(&[0xEE; 12]);
        body.extend_from_slice(&[0, 0]);
        let mut d = TrackingData::default();
        d.parse_bx(OPT_STRAYS, &body).unwrap();
        assert_eq!(
            d.strays,
            vec![Marker {
                pos: None,
                out_of_volume: false
            }]
        );
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let mut body = Vec::new();
        sample().encode_bx(0x1809, &mut body);
        let mut d = TrackingData::default();
        for cut in 0..body.len() {
            assert!(d.parse_bx(0x1809, &body[..cut]).is_err(), "cut at {cut}");
        }
        body.push(0);
        assert_eq!(
            d.parse_bx(0x1809, &body),
            Err(BxError::TrailingBytes { extra: 1 })
        );
        assert_eq!(
            d.parse_bx(0x0002, &body),
            Err(BxError::Unsupported { bits: 2 })
        );
    }

    #[test]
    fn strays_without_0800_omit_out_of_volume_markers() {
        let d = TrackingData {
            strays: vec![
                Marker {
                    pos: Some([1.0; 3]),
                    out_of_volume: true,
                },
                Marker {
                    pos: Some([2.0; 3]),
                    out_of_volume: false,
                },
            ],
            ..Default::default()
        };
        let mut body = Vec::new();
        d.encode_bx(OPT_STRAYS, &mut body);
        let mut back = TrackingData::default();
        back.parse_bx(OPT_STRAYS, &body).unwrap();
        assert_eq!(
            back.strays,
            vec![Marker {
                pos: Some([2.0; 3]),
                out_of_volume: false
            }]
        );
    }
}
