//! QTM RT packets on the little-endian port (protocol 1.x): an 8-byte header (u32 size
//! including the header, u32 type), then the body. [`Framer`] cuts a TCP byte stream into
//! packets with a capped size; [`parse_data`] reads a data packet's 3D component (labelled,
//! or unlabelled with ids; with or without residuals) into model coordinates without
//! allocating; the `put_*` functions build the packets the emulator sends.
//!
//! Data body: i64 timestamp (µs), u32 frame number, u32 component count, then components
//! (u32 size including its 8-byte header, u32 type). A 3D component: u32 marker count, u16 2D
//! drop rate, u16 out-of-sync rate, then per marker 3×f32 (mm; NaN when the labelled marker is
//! not seen), plus an i32 id when unlabelled and an f32 residual in the `…Res` forms.

use crate::files::Conversion;
use crate::net::wire::{Cursor, Put};
use nalgebra::Point3;
use std::io::Read;
use thiserror::Error;

pub const HEADER: usize = 8;
/// Largest packet accepted (XML parameters of big setups are a few hundred kB).
pub const MAX_PACKET: usize = 4 << 20;

/// Packet types (the header's second word).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PacketType {
    Error = 0,
    Command = 1,
    Xml = 2,
    Data = 3,
    NoMoreData = 4,
    C3dFile = 5,
    Event = 6,
    Discover = 7,
    QtmFile = 8,
}

impl PacketType {
    fn from_u32(v: u32) -> Option<Self> {
        use PacketType::*;
        [
            Error, Command, Xml, Data, NoMoreData, C3dFile, Event, Discover, QtmFile,
        ]
        .get(usize::try_from(v).ok()?)
        .copied()
    }
}

/// The 3D component kinds (the component header's type).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component3d {
    Labelled = 1,
    Unlabelled = 2,
    LabelledResidual = 9,
    UnlabelledResidual = 10,
}

impl Component3d {
    fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Component3d::Labelled),
            2 => Some(Component3d::Unlabelled),
            9 => Some(Component3d::LabelledResidual),
            10 => Some(Component3d::UnlabelledResidual),
            _ => None,
        }
    }

    /// Bytes per marker.
    fn stride(self) -> usize {
        match self {
            Component3d::Labelled => 12,
            Component3d::Unlabelled | Component3d::LabelledResidual => 16,
            Component3d::UnlabelledResidual => 20,
        }
    }

    pub fn labelled(self) -> bool {
        matches!(self, Component3d::Labelled | Component3d::LabelledResidual)
    }

    /// The component's name in `StreamFrames` / `GetCurrentFrame`.
    pub fn name(self) -> &'static str {
        match self {
            Component3d::Labelled => "3D",
            Component3d::Unlabelled => "3DNoLabels",
            Component3d::LabelledResidual => "3DRes",
            Component3d::UnlabelledResidual => "3DNoLabelsRes",
        }
    }

    /// The kind named `name` (case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        [
            Component3d::Labelled,
            Component3d::Unlabelled,
            Component3d::LabelledResidual,
            Component3d::UnlabelledResidual,
        ]
        .into_iter()
        .find(|c| c.name().eq_ignore_ascii_case(name))
    }
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum PacketError {
    #[error("packet header gives size {size}, outside {HEADER}..={MAX_PACKET}")]
    BadSize { size: u32 },
    #[error("unknown packet type {ty}")]
    UnknownType { ty: u32 },
    #[error("data packet cut short in {what}")]
    Truncated { what: &'static str },
    #[error("data packet has no 3D component")]
    No3d,
    #[error("3D component holds {got} markers, the parameters list {want} labels")]
    MarkerCount { got: u32, want: usize },
}

fn cut(what: &'static str) -> PacketError {
    PacketError::Truncated { what }
}

/// Cuts a byte stream into packets; the buffer grows to the largest packet seen (at most
/// [`MAX_PACKET`]) and is reused.
pub struct Framer {
    buf: Vec<u8>,
    start: usize,
    end: usize,
}

impl Default for Framer {
    fn default() -> Self {
        Framer {
            buf: vec![0; 64 << 10],
            start: 0,
            end: 0,
        }
    }
}

impl Framer {
    /// Reads once from `r` into the free space (`Ok(0)`: the peer closed the stream).
    pub fn read_from(&mut self, r: &mut impl Read) -> std::io::Result<usize> {
        if self.end == self.buf.len() {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
            if self.end == self.buf.len() {
                let grown = (self.buf.len() * 2).min(MAX_PACKET);
                self.buf.resize(grown, 0);
            }
        }
        let n = r.read(&mut self.buf[self.end..])?;
        self.end += n;
        Ok(n)
    }

    /// Appends bytes received some other way (tests, fuzzing).
    pub fn push(&mut self, mut bytes: &[u8]) {
        while let Ok(n) = self.read_from(&mut bytes)
            && n > 0
        {}
    }

    /// The next complete packet, if one has arrived. A header that cannot be right (size out
    /// of range, unknown type) is an error: the stream cannot be resynchronised after it.
    pub fn next_packet(&mut self) -> Result<Option<(PacketType, &[u8])>, PacketError> {
        let avail = &self.buf[self.start..self.end];
        let mut c = Cursor::new(avail);
        let (Some(size), Some(ty)) = (c.u32(), c.u32()) else {
            return Ok(None);
        };
        let len = usize::try_from(size).unwrap_or(usize::MAX);
        if !(HEADER..=MAX_PACKET).contains(&len) {
            return Err(PacketError::BadSize { size });
        }
        let ty = PacketType::from_u32(ty).ok_or(PacketError::UnknownType { ty })?;
        if avail.len() < len {
            return Ok(None);
        }
        let body = self.start + HEADER..self.start + len;
        self.start += len;
        if self.start == self.end {
            // Rewind; the body stays in place until the next read.
            (self.start, self.end) = (0, 0);
        }
        Ok(Some((ty, &self.buf[body])))
    }
}

/// Text of a command, error or XML packet (NUL-terminated ASCII; the NUL and anything after it
/// dropped, invalid UTF-8 replaced).
pub fn text(body: &[u8]) -> std::borrow::Cow<'_, str> {
    let n = body.iter().position(|&b| b == 0).unwrap_or(body.len());
    String::from_utf8_lossy(&body[..n])
}

/// What a data packet says besides the markers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DataHeader {
    pub timestamp_us: i64,
    pub frame_number: u32,
    pub kind: Component3d,
}

/// Where [`parse_data`] puts the markers.
pub enum Markers<'a> {
    /// One slot per label, in label order (the labelled components).
    Labelled(&'a mut [Option<Point3<f64>>]),
    /// Every marker seen, in the packet's order (the unlabelled components; capacity reused).
    Unlabelled(&'a mut Vec<Point3<f64>>),
}

/// Reads the first 3D component of a data packet, converting lab coordinates with `conv`.
/// Labelled markers must match the labels in number; a NaN position is a missing marker.
pub fn parse_data(
    body: &[u8],
    conv: &Conversion,
    out: Markers<'_>,
) -> Result<DataHeader, PacketError> {
    let mut c = Cursor::new(body);
    let timestamp_us = c.i64().ok_or(cut("the header"))?;
    let frame_number = c.u32().ok_or(cut("the header"))?;
    let count = c.u32().ok_or(cut("the header"))?;
    for _ in 0..count {
        let size = c.u32().ok_or(cut("a component header"))?;
        let ty = c.u32().ok_or(cut("a component header"))?;
        let len = usize::try_from(size)
            .ok()
            .and_then(|s| s.checked_sub(HEADER))
            .ok_or(cut("a component header"))?;
        let comp = c.take(len).ok_or(cut("a component"))?;
        let Some(kind) = Component3d::from_u32(ty) else {
            continue;
        };
        let mut m = Cursor::new(comp);
        let n = m.u32().ok_or(cut("the 3D component"))?;
        m.skip(4).ok_or(cut("the 3D component"))?;
        if m.remaining() / kind.stride() < usize::try_from(n).unwrap_or(usize::MAX) {
            return Err(cut("the 3D markers"));
        }
        let mut next = || {
            let p = m.vec3()?;
            m.skip(kind.stride() - 12)?;
            Some(conv.to_model(p))
        };
        match out {
            Markers::Labelled(slots) => {
                if n as usize != slots.len() {
                    return Err(PacketError::MarkerCount {
                        got: n,
                        want: slots.len(),
                    });
                }
                for s in slots.iter_mut() {
                    *s = next().ok_or(cut("the 3D markers"))?;
                }
            }
            Markers::Unlabelled(seen) => {
                seen.clear();
                for _ in 0..n {
                    if let Some(p) = next().ok_or(cut("the 3D markers"))? {
                        seen.push(p);
                    }
                }
            }
        }
        return Ok(DataHeader {
            timestamp_us,
            frame_number,
            kind,
        });
    }
    Err(PacketError::No3d)
}

/// Appends a packet whose body `body` writes.
pub fn put_packet(out: &mut Vec<u8>, ty: PacketType, body: impl FnOnce(&mut Vec<u8>)) {
    let at = out.len();
    out.put_u32(0);
    out.put_u32(ty as u32);
    body(out);
    let size = (out.len() - at) as u32;
    out.patch_u32(at, size);
}

/// Appends a command, error or XML packet.
pub fn put_text(out: &mut Vec<u8>, ty: PacketType, text: &str) {
    put_packet(out, ty, |b| b.put_cstr(text));
}

/// Appends an event packet (one byte: the event number).
pub fn put_event(out: &mut Vec<u8>, event: u8) {
    put_packet(out, PacketType::Event, |b| b.push(event));
}

/// Appends a data packet with one 3D component of `kind`; missing markers are NaN (labelled)
/// or left out (unlabelled, whose ids are the label index + 1). `extra_markers` claims that
/// many more markers than are written (a malformed packet, for fault injection).
pub fn put_data(
    out: &mut Vec<u8>,
    header: (i64, u32),
    kind: Component3d,
    markers: &[Option<Point3<f64>>],
    conv: &Conversion,
    extra_markers: u32,
) {
    put_packet(out, PacketType::Data, |b| {
        b.put_i64(header.0);
        b.put_u32(header.1);
        b.put_u32(1);
        let at = b.len();
        b.put_u32(0);
        b.put_u32(kind as u32);
        let listed = if kind.labelled() {
            markers.len()
        } else {
            markers.iter().flatten().count()
        };
        b.put_u32(listed as u32 + extra_markers);
        b.put_u16(0);
        b.put_u16(0);
        for (i, m) in markers.iter().enumerate() {
            let lab = match m {
                Some(p) => conv.to_lab(p),
                None if kind.labelled() => [f64::NAN; 3],
                None => continue,
            };
            for v in lab {
                b.put_f32(v as f32);
            }
            if !kind.labelled() {
                b.put_u32(i as u32 + 1);
            }
            if matches!(
                kind,
                Component3d::LabelledResidual | Component3d::UnlabelledResidual
            ) {
                b.put_f32(0.5);
            }
        }
        let size = (b.len() - at) as u32;
        b.patch_u32(at, size);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::files::{LabAxes, LengthUnit};

    fn conv() -> Conversion {
        Conversion::new(LengthUnit::Mm, LabAxes::Z_UP)
    }

    #[test]
    fn data_round_trips_in_every_kind() {
        let markers = [
            Some(Point3::new(0.5, 1.0, -0.25)),
            None,
            Some(Point3::new(-1.0, 0.1, 0.3)),
        ];
        for kind in [
            Component3d::Labelled,
            Component3d::Unlabelled,
            Component3d::LabelledResidual,
            Component3d::UnlabelledResidual,
        ] {
            let mut bytes = Vec::new();
            put_text(&mut bytes, PacketType::Command, "hello");
            put_data(&mut bytes, (1234, 7), kind, &markers, &conv(), 0);
            let mut f = Framer::default();
            f.push(&bytes[..5]);
            assert_eq!(f.next_packet(), Ok(None));
            f.push(&bytes[5..]);
            let (ty, body) = f.next_packet().unwrap().unwrap();
            assert_eq!((ty, text(body).as_ref()), (PacketType::Command, "hello"));
            let (ty, body) = f.next_packet().unwrap().unwrap();
            assert_eq!(ty, PacketType::Data);
            let body = body.to_vec();
            let mut slots = [None; 3];
            let mut seen = Vec::new();
            let out = if kind.labelled() {
                Markers::Labelled(&mut slots)
            } else {
                Markers::Unlabelled(&mut seen)
            };
            let h = parse_data(&body, &conv(), out).unwrap();
            assert_eq!((h.timestamp_us, h.frame_number, h.kind), (1234, 7, kind));
            let got: Vec<Point3<f64>> = if kind.labelled() {
                assert_eq!(slots[1], None);
                slots.iter().flatten().copied().collect()
            } else {
                seen
            };
            assert_eq!(got.len(), 2);
            for (g, w) in got.iter().zip(markers.iter().flatten()) {
                assert!((g - w).norm() < 1e-6, "{g} vs {w}");
            }
        }
    }

    #[test]
    fn bad_headers_and_short_components_are_errors() {
        let mut f = Framer::default();
        f.push(&[3, 0, 0, 0, 1, 0, 0, 0]);
        assert_eq!(f.next_packet(), Err(PacketError::BadSize { size: 3 }));
        let mut f = Framer::default();
        f.push(&[8, 0, 0, 0, 42, 0, 0, 0]);
        assert_eq!(f.next_packet(), Err(PacketError::UnknownType { ty: 42 }));
        let mut bytes = Vec::new();
        let m = [Some(Point3::new(0.0, 1.0, 0.0))];
        put_data(&mut bytes, (0, 1), Component3d::Labelled, &m, &conv(), 5);
        let mut slots = [None; 6];
        assert_eq!(
            parse_data(&bytes[HEADER..], &conv(), Markers::Labelled(&mut slots)),
            Err(cut("the 3D markers"))
        );
        let mut one = [None; 1];
        let mut ok = Vec::new();
        put_data(&mut ok, (0, 1), Component3d::Labelled, &m, &conv(), 0);
        let mut two = [None; 2];
        assert_eq!(
            parse_data(&ok[HEADER..], &conv(), Markers::Labelled(&mut two)),
            Err(PacketError::MarkerCount { got: 1, want: 2 })
        );
        assert!(parse_data(&ok[HEADER..], &conv(), Markers::Labelled(&mut one)).is_ok());
    }
}
