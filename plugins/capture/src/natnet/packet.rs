//! NatNet messages (OptiTrack Motive's streaming protocol, versions 3.0 to 4.x, little-endian):
//! u16 message id, u16 payload size, payload. Parsed here: the server info, the marker sets of
//! the data descriptions, and frames of data (one marker set's positions, with the labelled
//! markers' occlusion flags); built here: the same messages, for the emulator.
//!
//! Version differences (as the NatNet SDK's clients read them): from 4.1 every list of a frame
//! and every data description carries its byte size after its count or type (so unknown parts
//! can be skipped), frames carry assets after the skeletons, and the suffix two more u32
//! (precision timestamp) before its parameters; 4.0 adds marker names to rigid body
//! descriptions. 3.x and 4.x frames hold: frame number; marker sets (name, count, positions);
//! unlabelled markers; rigid bodies (38 bytes each); skeletons; [assets]; labelled markers
//! (u32 id = model << 16 | marker, position, size, u16 flags, residual: 26 bytes); force plates;
//! devices; suffix (timecode, f64 timestamp, three u64 stamps, [precision], u16 flags).
//! Positions are metres; a marker with flag 0x01 is occluded. Parsing never allocates for a
//! frame and never reads past the payload: counts are checked against the bytes left.

use crate::files::Conversion;
use crate::net::wire::{Cursor, Put};
use nalgebra::Point3;
use thiserror::Error;

/// Message ids.
pub mod id {
    pub const CONNECT: u16 = 0;
    pub const SERVER_INFO: u16 = 1;
    pub const REQUEST: u16 = 2;
    pub const RESPONSE: u16 = 3;
    pub const REQUEST_MODELDEF: u16 = 4;
    pub const MODELDEF: u16 = 5;
    pub const REQUEST_FRAME: u16 = 6;
    pub const FRAME: u16 = 7;
    pub const MESSAGE: u16 = 8;
    pub const DISCONNECT: u16 = 9;
    pub const KEEPALIVE: u16 = 10;
    pub const UNRECOGNIZED: u16 = 100;
}

/// Labelled-marker flag: not seen in this frame.
pub const OCCLUDED: u16 = 0x01;
/// Bytes of a rigid body in a 3.x/4.x frame (id, position, orientation, error, flags).
const RIGID_BODY: usize = 4 + 12 + 16 + 4 + 2;
/// Bytes of a labelled marker in a 3.x/4.x frame.
const LABELLED_MARKER: usize = 4 + 12 + 4 + 2 + 4;

/// A NatNet protocol version (major.minor).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Version {
    pub major: u8,
    pub minor: u8,
}

impl Version {
    pub const V3_0: Version = Version { major: 3, minor: 0 };
    pub const V4_0: Version = Version { major: 4, minor: 0 };
    pub const V4_1: Version = Version { major: 4, minor: 1 };

    /// Whether lists and descriptions carry their byte size (4.1 and later).
    fn sized(self) -> bool {
        self >= Version::V4_1
    }
}

impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.major, self.minor)
    }
}

impl std::str::FromStr for Version {
    type Err = PacketError;
    fn from_str(s: &str) -> Result<Self, PacketError> {
        let bad = || PacketError::BadVersion { text: s.into() };
        let (a, b) = s.trim().split_once('.').ok_or_else(bad)?;
        Ok(Version {
            major: a.parse().map_err(|_| bad())?,
            minor: b.parse().map_err(|_| bad())?,
        })
    }
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum PacketError {
    #[error("message cut short in {what}")]
    Truncated { what: &'static str },
    #[error("message header gives {declared} payload bytes, the datagram holds {actual}")]
    SizeMismatch { declared: usize, actual: usize },
    #[error("frame has no marker set named {name:?}")]
    NoMarkerSet { name: String },
    #[error("marker set {name:?} holds {got} markers, its description lists {want}")]
    MarkerCount { name: String, got: u32, want: usize },
    #[error("{text:?} is not a NatNet version (major.minor)")]
    BadVersion { text: String },
}

fn cut(what: &'static str) -> PacketError {
    PacketError::Truncated { what }
}

/// Splits a datagram into message id and payload.
pub fn split(datagram: &[u8]) -> Result<(u16, &[u8]), PacketError> {
    let mut c = Cursor::new(datagram);
    let id = c.u16().ok_or(cut("the header"))?;
    let size = usize::from(c.u16().ok_or(cut("the header"))?);
    let payload = &datagram[4..];
    // Motive pads some messages; a payload shorter than declared is cut.
    if payload.len() < size {
        return Err(PacketError::SizeMismatch {
            declared: size,
            actual: payload.len(),
        });
    }
    Ok((id, &payload[..size]))
}

/// Appends a message whose payload `body` writes.
pub fn put_message(out: &mut Vec<u8>, id: u16, body: impl FnOnce(&mut Vec<u8>)) {
    let at = out.len();
    out.put_u16(id);
    out.put_u16(0);
    body(out);
    let size = (out.len() - at - 4).min(usize::from(u16::MAX)) as u16;
    out[at + 2..at + 4].copy_from_slice(&size.to_le_bytes());
}

/// What `NAT_SERVERINFO` says.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServerInfo {
    pub app: String,
    pub app_version: [u8; 4],
    pub natnet: [u8; 4],
    /// How frames are sent (NatNet 3's connection info; unicast when the message ends before).
    pub connection: Connection,
}

/// The server's data channel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Connection {
    /// The port frames are sent from (unicast) or to (multicast); 0: not said.
    pub data_port: u16,
    /// The multicast group frames are sent to; `None`: unicast to each client.
    pub multicast: Option<std::net::Ipv4Addr>,
}

impl ServerInfo {
    pub fn version(&self) -> Version {
        Version {
            major: self.natnet[0],
            minor: self.natnet[1],
        }
    }
}

pub fn parse_server_info(p: &[u8]) -> Result<ServerInfo, PacketError> {
    let mut c = Cursor::new(p);
    let app = c.fixed_str(256).ok_or(cut("the server info"))?;
    let v = c.take(8).ok_or(cut("the server info"))?;
    // Clock frequency (u64), data port (u16), multicast (u8), group (4 bytes).
    let connection = match c.take(8).and_then(|_| c.take(7)) {
        Some(k) => Connection {
            data_port: u16::from_le_bytes([k[0], k[1]]),
            multicast: (k[2] != 0).then(|| std::net::Ipv4Addr::new(k[3], k[4], k[5], k[6])),
        },
        None => Connection::default(),
    };
    Ok(ServerInfo {
        app: String::from_utf8_lossy(app).into_owned(),
        app_version: [v[0], v[1], v[2], v[3]],
        natnet: [v[4], v[5], v[6], v[7]],
        connection,
    })
}

/// `NAT_SERVERINFO` with its connection info (a 1 GHz clock, the data port, unicast or the
/// multicast group).
pub fn put_server_info(out: &mut Vec<u8>, info: &ServerInfo) {
    put_message(out, id::SERVER_INFO, |b| {
        let mut name = [0u8; 256];
        let n = info.app.len().min(255);
        name[..n].copy_from_slice(&info.app.as_bytes()[..n]);
        b.extend_from_slice(&name);
        b.extend_from_slice(&info.app_version);
        b.extend_from_slice(&info.natnet);
        b.put_u64(1_000_000_000);
        b.put_u16(info.connection.data_port);
        b.push(u8::from(info.connection.multicast.is_some()));
        b.extend_from_slice(&info.connection.multicast.map_or([0; 4], |g| g.octets()));
    });
}

/// One marker set of the data descriptions.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MarkerSetDesc {
    pub name: String,
    pub labels: Vec<String>,
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Skips one rigid body description (before 4.1, where descriptions carry no size).
fn skip_rigid_body_desc(c: &mut Cursor<'_>, v: Version) -> Option<()> {
    c.cstr()?;
    c.skip(4 + 4 + 12)?;
    let n = c.u32()?;
    c.skip_items(n, 12 + 4)?;
    if v >= Version::V4_0 {
        for _ in 0..n {
            c.cstr()?;
        }
    }
    Some(())
}

/// The marker sets of `NAT_MODELDEF`. Before 4.1 only marker sets, rigid bodies and skeletons
/// can be stepped over; a description of another kind ends the list (Motive sends the marker
/// sets first).
pub fn parse_descriptions(p: &[u8], v: Version) -> Result<Vec<MarkerSetDesc>, PacketError> {
    let mut c = Cursor::new(p);
    let count = c.u32().ok_or(cut("the description count"))?;
    let mut sets = Vec::new();
    for _ in 0..count {
        let ty = c.u32().ok_or(cut("a description"))?;
        let size = if v.sized() {
            Some(c.u32().ok_or(cut("a description"))?)
        } else {
            None
        };
        let start = c.position();
        match ty {
            0 => {
                let name = text(c.cstr().ok_or(cut("a marker set name"))?);
                let n = c.u32().ok_or(cut("a marker set"))?;
                // Each label takes one byte at least: the count cannot exceed what is left.
                if n as usize > c.remaining() {
                    return Err(cut("the marker set labels"));
                }
                let mut labels = Vec::with_capacity(n as usize);
                for _ in 0..n {
                    labels.push(text(c.cstr().ok_or(cut("a marker label"))?));
                }
                sets.push(MarkerSetDesc { name, labels });
            }
            _ if size.is_some() => {}
            1 => skip_rigid_body_desc(&mut c, v).ok_or(cut("a rigid body description"))?,
            2 => {
                c.cstr().ok_or(cut("a skeleton description"))?;
                c.skip(4).ok_or(cut("a skeleton description"))?;
                let n = c.u32().ok_or(cut("a skeleton description"))?;
                for _ in 0..n {
                    skip_rigid_body_desc(&mut c, v).ok_or(cut("a skeleton description"))?;
                }
            }
            _ => break,
        }
        if let Some(size) = size {
            let used = c.position() - start;
            c.skip(
                (size as usize)
                    .checked_sub(used)
                    .ok_or(cut("a description"))?,
            )
            .ok_or(cut("a description"))?;
        }
    }
    Ok(sets)
}

/// `NAT_MODELDEF` listing these marker sets.
pub fn put_descriptions(out: &mut Vec<u8>, v: Version, sets: &[MarkerSetDesc]) {
    put_message(out, id::MODELDEF, |b| {
        b.put_u32(sets.len() as u32);
        for s in sets {
            b.put_u32(0);
            let at = b.len();
            if v.sized() {
                b.put_u32(0);
            }
            b.put_cstr(&s.name);
            b.put_u32(s.labels.len() as u32);
            for l in &s.labels {
                b.put_cstr(l);
            }
            if v.sized() {
                let size = (b.len() - at - 4) as u32;
                b.patch_u32(at, size);
            }
        }
    });
}

/// What a frame says besides the markers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameInfo {
    pub frame_number: u32,
    /// Seconds since Motive started.
    pub timestamp: f64,
}

/// Which marker set a frame is read for.
pub struct Target<'a> {
    pub name: &'a str,
    /// Model id of the set's labelled markers (its index among the described sets + 1).
    pub model_id: u16,
}

/// A list's count, and in 4.1 its byte size.
fn list(
    c: &mut Cursor<'_>,
    v: Version,
    what: &'static str,
) -> Result<(u32, Option<u32>), PacketError> {
    let n = c.u32().ok_or(cut(what))?;
    let size = if v.sized() {
        Some(c.u32().ok_or(cut(what))?)
    } else {
        None
    };
    Ok((n, size))
}

/// Skips a list of `n` items: by its byte size when given, else item by item with `item`.
fn skip_list(
    c: &mut Cursor<'_>,
    (n, size): (u32, Option<u32>),
    what: &'static str,
    mut item: impl FnMut(&mut Cursor<'_>) -> Option<()>,
) -> Result<(), PacketError> {
    match size {
        Some(s) => c.skip(s as usize).ok_or(cut(what)),
        None => {
            for _ in 0..n {
                item(c).ok_or(cut(what))?;
            }
            Ok(())
        }
    }
}

/// Force plates and devices: id, channel count, per channel a frame count and f32 values.
fn skip_channels(c: &mut Cursor<'_>) -> Option<()> {
    c.skip(4)?;
    let channels = c.u32()?;
    for _ in 0..channels {
        let frames = c.u32()?;
        c.skip_items(frames, 4)?;
    }
    Some(())
}

/// Reads a frame of data for the marker set `target` into `out` (one slot per label). A
/// marker is missing when its position is not finite or its labelled marker is occluded.
pub fn parse_frame(
    p: &[u8],
    v: Version,
    target: &Target<'_>,
    conv: &Conversion,
    out: &mut [Option<Point3<f64>>],
) -> Result<FrameInfo, PacketError> {
    let mut c = Cursor::new(p);
    let frame_number = c.u32().ok_or(cut("the frame number"))?;
    let (sets, _) = list(&mut c, v, "the marker sets")?;
    let mut found = false;
    for _ in 0..sets {
        let name = c.cstr().ok_or(cut("a marker set name"))?;
        let n = c.u32().ok_or(cut("a marker set"))?;
        if name == target.name.as_bytes() && !found {
            if n as usize != out.len() {
                return Err(PacketError::MarkerCount {
                    name: target.name.into(),
                    got: n,
                    want: out.len(),
                });
            }
            for slot in out.iter_mut() {
                *slot = conv.to_model(c.vec3().ok_or(cut("the marker positions"))?);
            }
            found = true;
        } else {
            c.skip_items(n, 12).ok_or(cut("the marker positions"))?;
        }
    }
    if !found {
        return Err(PacketError::NoMarkerSet {
            name: target.name.into(),
        });
    }
    let l = list(&mut c, v, "the unlabelled markers")?;
    skip_list(&mut c, l, "the unlabelled markers", |c| c.skip(12))?;
    let l = list(&mut c, v, "the rigid bodies")?;
    skip_list(&mut c, l, "the rigid bodies", |c| c.skip(RIGID_BODY))?;
    let l = list(&mut c, v, "the skeletons")?;
    skip_list(&mut c, l, "the skeletons", |c| {
        c.skip(4)?;
        let n = c.u32()?;
        c.skip_items(n, RIGID_BODY)
    })?;
    if v.sized() {
        let l = list(&mut c, v, "the assets")?;
        skip_list(&mut c, l, "the assets", |_| None)?;
    }
    let (n, _) = list(&mut c, v, "the labelled markers")?;
    for _ in 0..n {
        let m = c.take(LABELLED_MARKER).ok_or(cut("the labelled markers"))?;
        let mut m = Cursor::new(m);
        let id = m.u32().ok_or(cut("a labelled marker"))?;
        m.skip(16).ok_or(cut("a labelled marker"))?;
        let flags = m.u16().ok_or(cut("a labelled marker"))?;
        let (model, marker) = ((id >> 16) as u16, (id & 0xFFFF) as usize);
        if model == target.model_id && flags & OCCLUDED != 0 && (1..=out.len()).contains(&marker) {
            out[marker - 1] = None;
        }
    }
    let l = list(&mut c, v, "the force plates")?;
    skip_list(&mut c, l, "the force plates", skip_channels)?;
    let l = list(&mut c, v, "the devices")?;
    skip_list(&mut c, l, "the devices", skip_channels)?;
    c.skip(8).ok_or(cut("the frame suffix"))?;
    let timestamp = c.f64().ok_or(cut("the frame suffix"))?;
    // Three u64 stamps, [the precision timestamp], the u16 flags.
    c.skip(24 + if v.sized() { 8 } else { 0 } + 2)
        .ok_or(cut("the frame suffix"))?;
    Ok(FrameInfo {
        frame_number,
        timestamp,
    })
}

/// The markers of one marker set in a frame being built.
pub struct FrameSet<'a> {
    pub name: &'a str,
    pub model_id: u16,
    pub markers: &'a [Option<Point3<f64>>],
}

/// `NAT_FRAMEOFDATA` with these marker sets (missing markers NaN) and their labelled markers
/// (missing ones flagged occluded), nothing else.
pub fn put_frame(
    out: &mut Vec<u8>,
    v: Version,
    info: FrameInfo,
    sets: &[FrameSet<'_>],
    conv: &Conversion,
) {
    let lab = |p: &Option<Point3<f64>>| p.map_or([f64::NAN; 3], |p| conv.to_lab(&p));
    put_message(out, id::FRAME, |b| {
        b.put_u32(info.frame_number);
        let sized = |b: &mut Vec<u8>, n: usize, items: &dyn Fn(&mut Vec<u8>)| {
            b.put_u32(n as u32);
            let at = b.len();
            if v.sized() {
                b.put_u32(0);
            }
            items(b);
            if v.sized() {
                let size = (b.len() - at - 4) as u32;
                b.patch_u32(at, size);
            }
        };
        sized(b, sets.len(), &|b| {
            for s in sets {
                b.put_cstr(s.name);
                b.put_u32(s.markers.len() as u32);
                for p in s.markers {
                    lab(p).iter().for_each(|&x| b.put_f32(x as f32));
                }
            }
        });
        for _ in 0..3 {
            // Unlabelled markers, rigid bodies, skeletons: none.
            sized(b, 0, &|_| {});
        }
        if v.sized() {
            sized(b, 0, &|_| {});
        }
        let labelled: usize = sets.iter().map(|s| s.markers.len()).sum();
        sized(b, labelled, &|b| {
            for s in sets {
                for (i, p) in s.markers.iter().enumerate() {
                    b.put_u32(u32::from(s.model_id) << 16 | (i as u32 + 1));
                    lab(p).iter().for_each(|&x| b.put_f32(x as f32));
                    b.put_f32(0.014);
                    b.put_u16(if p.is_some() { 0x04 } else { OCCLUDED });
                    b.put_f32(if p.is_some() { 0.0002 } else { 0.0 });
                }
            }
        });
        sized(b, 0, &|_| {});
        sized(b, 0, &|_| {});
        b.put_u32(0);
        b.put_u32(0);
        b.put_f64(info.timestamp);
        let stamp = (info.timestamp * 1e9) as u64;
        for _ in 0..3 {
            b.put_u64(stamp);
        }
        if v.sized() {
            b.put_u32(info.timestamp as u32);
            b.put_u32((info.timestamp.fract() * 4_294_967_296.0) as u32);
        }
        b.put_u16(0);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::files::{LabAxes, LengthUnit};

    fn sets() -> Vec<MarkerSetDesc> {
        vec![
            MarkerSetDesc {
                name: "all".into(),
                labels: vec!["A".into(), "B".into()],
            },
            MarkerSetDesc {
                name: "subject".into(),
                labels: vec!["A".into(), "B".into()],
            },
        ]
    }

    #[test]
    fn frames_and_descriptions_round_trip_in_3_and_4() {
        let conv = Conversion::new(LengthUnit::M, LabAxes::MODEL);
        let markers = [Some(Point3::new(0.5, 1.0, -0.25)), None];
        for v in [
            Version::V3_0,
            Version { major: 3, minor: 1 },
            Version::V4_0,
            Version::V4_1,
        ] {
            let mut b = Vec::new();
            put_descriptions(&mut b, v, &sets());
            let (i, p) = split(&b).unwrap();
            assert_eq!(
                (i, parse_descriptions(p, v).unwrap()),
                (id::MODELDEF, sets())
            );
            let mut b = Vec::new();
            let info = FrameInfo {
                frame_number: 42,
                timestamp: 1.25,
            };
            let fs = [
                FrameSet {
                    name: "all",
                    model_id: 1,
                    markers: &[None, None],
                },
                FrameSet {
                    name: "subject",
                    model_id: 2,
                    markers: &markers,
                },
            ];
            put_frame(&mut b, v, info, &fs, &conv);
            let (i, p) = split(&b).unwrap();
            assert_eq!(i, id::FRAME);
            let mut out = [None; 2];
            let t = Target {
                name: "subject",
                model_id: 2,
            };
            assert_eq!(parse_frame(p, v, &t, &conv, &mut out), Ok(info), "{v}");
            assert!((out[0].unwrap() - markers[0].unwrap()).norm() < 1e-6);
            assert_eq!(out[1], None);
            // Every shorter payload is an error, never a panic.
            for n in 0..p.len() {
                assert!(
                    parse_frame(&p[..n], v, &t, &conv, &mut out).is_err(),
                    "{v} {n}"
                );
            }
            let t = Target {
                name: "other",
                model_id: 3,
            };
            assert!(matches!(
                parse_frame(p, v, &t, &conv, &mut out),
                Err(PacketError::NoMarkerSet { .. })
            ));
        }
    }

    #[test]
    fn server_info_and_versions() {
        let mut info = ServerInfo {
            app: "Motive".into(),
            app_version: [3, 1, 0, 0],
            natnet: [4, 1, 0, 0],
            connection: Connection {
                data_port: 1511,
                multicast: None,
            },
        };
        for multicast in [None, Some(std::net::Ipv4Addr::new(239, 255, 42, 99))] {
            info.connection.multicast = multicast;
            let mut b = Vec::new();
            put_server_info(&mut b, &info);
            let (i, p) = split(&b).unwrap();
            assert_eq!(i, id::SERVER_INFO);
            assert_eq!(parse_server_info(p), Ok(info.clone()));
            // A server info that ends before its connection info: unicast.
            let short = parse_server_info(&p[..264]).unwrap();
            assert_eq!(short.connection, Connection::default());
        }
        assert_eq!(info.version(), Version::V4_1);
        assert!(Version::V3_0 < Version::V4_0 && Version::V4_0 < Version::V4_1);
        assert_eq!("4.1".parse::<Version>(), Ok(Version::V4_1));
        assert!("four".parse::<Version>().is_err());
        assert!(split(&[7, 0, 10, 0, 1]).is_err());
    }
}
