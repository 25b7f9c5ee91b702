//! The QTM RT client: [`connect`] opens a TCP session with QTM (or our emulator), negotiates
//! the protocol version, reads the labels, frequency and up axis from the 3D parameters, and
//! streams 3D frames on a [`NetSource`] reader thread that reconnects when QTM goes away.
//!
//! Handshake: QTM greets with `QTM RT Interface connected`; `Version 1.25` (falling back to
//! older versions on an error) → `Version set to 1.25`; `QTMVersion` (for display);
//! `GetParameters General 3D` → XML; `StreamFrames AllFrames 3D` (or `3DNoLabels`, whose
//! markers are labelled here by prediction). Streaming: data packets become frames; "no more
//! data", events and error packets are counted; a silence longer than the stall timeout gets a
//! `QTMVersion` probe, and a second one ends the link (then: reconnect).

use super::packet;
use super::packet::{Component3d, DataHeader, Framer, Markers, PacketError, PacketType};
use super::xml::{XmlError, parse_parameters};
use crate::FrameFlags;
use crate::files::{Axis, Conversion, LabAxes, LengthUnit};
use crate::ndi::labelling::Tracks;
use crate::net::stream::{Connected, NetSource, NetStats, Sample, Session, StreamConfig};
use crate::net::{is_timeout, resolve};
use nalgebra::Point3;
use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};
use thiserror::Error;

/// The little-endian port of QTM's RT server (the base port 22222 + 1).
pub const DEFAULT_PORT: u16 = 22223;

/// Which 3D frames to ask for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stream3d {
    /// Labelled trajectories (`3D`): QTM's labels, in order.
    Labelled,
    /// Unlabelled markers (`3DNoLabels`), labelled here by prediction within `gate_m`; the
    /// first frame with as many markers as labels gives the order.
    Unlabelled { gate_m: f64 },
}

/// Client settings.
#[derive(Clone, Debug)]
pub struct QtmConfig {
    /// Protocol versions to ask for, preferred first.
    pub versions: Vec<String>,
    pub components: Stream3d,
    /// The lab's up axis, overriding `AxisUpwards` of the parameters.
    pub up: Option<Axis>,
    pub connect_timeout: Duration,
    /// Time allowed for each answer of the handshake.
    pub command_timeout: Duration,
    /// Silence after which the server is probed, and after a second one given up.
    pub stall_timeout: Duration,
    /// Longest a poll waits for bytes (how often the reader looks at its stop flag).
    pub read_timeout: Duration,
    pub stream: StreamConfig,
}

impl Default for QtmConfig {
    fn default() -> Self {
        QtmConfig {
            versions: ["1.25", "1.22", "1.19", "1.13"].map(String::from).to_vec(),
            components: Stream3d::Labelled,
            up: None,
            connect_timeout: Duration::from_secs(2),
            command_timeout: Duration::from_secs(2),
            stall_timeout: Duration::from_secs(1),
            read_timeout: Duration::from_millis(50),
            stream: StreamConfig::default(),
        }
    }
}

#[derive(Debug, Error)]
pub enum QtmError {
    #[error("cannot resolve {addr:?}: {reason}")]
    Address { addr: String, reason: String },
    #[error("cannot connect to QTM at {addr}: {source}")]
    Connect {
        addr: String,
        source: std::io::Error,
    },
    #[error("QTM connection failed: {0}")]
    Io(#[from] std::io::Error),
    #[error("QTM closed the connection")]
    Closed,
    #[error("no answer from QTM to {command:?} within {after:?}")]
    Timeout { command: String, after: Duration },
    #[error("QTM answered {command:?} with an error: {message}")]
    Server { command: String, message: String },
    #[error("QTM accepts none of the protocol versions {tried:?}")]
    Version { tried: Vec<String> },
    #[error("QTM parameters: {0}")]
    Parameters(#[from] XmlError),
    #[error("QTM has no labelled trajectories (3D parameters list no label)")]
    NoLabels,
    #[error("QTM stream broken: {0}")]
    Framing(#[source] PacketError),
    #[error("QTM sent nothing for {after:?}, not even an answer to a probe")]
    Stalled { after: Duration },
}

/// Connects to QTM at `addr` (`HOST[:PORT]`, port 22223 by default) and starts streaming.
pub fn connect(addr: &str, cfg: &QtmConfig) -> Result<NetSource, QtmError> {
    let targets = resolve(addr, DEFAULT_PORT).map_err(|reason| QtmError::Address {
        addr: addr.to_string(),
        reason,
    })?;
    let (name, c) = (addr.to_string(), cfg.clone());
    NetSource::start(
        "qtm-reader",
        Box::new(move || open(&name, &targets, &c)),
        &cfg.stream,
    )
}

/// A streaming QTM session.
pub struct QtmSession {
    stream: TcpStream,
    framer: Framer,
    conv: Conversion,
    components: Stream3d,
    labels: usize,
    /// Unlabelled mode: the markers of a packet, and the tracks that label them.
    seen: Vec<Point3<f64>>,
    tracks: Tracks,
    last_rx: Instant,
    probed: bool,
    stall_timeout: Duration,
}

fn open(
    name: &str,
    targets: &[SocketAddr],
    cfg: &QtmConfig,
) -> Result<Connected<QtmSession>, QtmError> {
    let mut last = None;
    let mut stream = None;
    for t in targets {
        match TcpStream::connect_timeout(t, cfg.connect_timeout) {
            Ok(s) => {
                stream = Some(s);
                break;
            }
            Err(e) => last = Some(e),
        }
    }
    let Some(stream) = stream else {
        return Err(QtmError::Connect {
            addr: name.to_string(),
            source: last.unwrap_or_else(|| std::io::ErrorKind::NotFound.into()),
        });
    };
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(cfg.read_timeout))?;
    let mut h = Handshake {
        stream,
        framer: Framer::default(),
        timeout: cfg.command_timeout,
    };
    // The greeting.
    h.answer("(connect)")?;
    let mut version = None;
    for v in &cfg.versions {
        match h.command(&format!("Version {v}")) {
            Ok(_) => {
                version = Some(v.clone());
                break;
            }
            Err(QtmError::Server { .. }) => continue,
            Err(e) => return Err(e),
        }
    }
    let version = version.ok_or_else(|| QtmError::Version {
        tried: cfg.versions.clone(),
    })?;
    let qtm = h
        .command("QTMVersion")
        .map(|a| a.trim_start_matches("QTM Version is ").to_string())
        .unwrap_or_else(|_| "QTM".into());
    let xml = h.command("GetParameters General 3D")?;
    let params = parse_parameters(&xml)?;
    if params.labels.is_empty() {
        return Err(QtmError::NoLabels);
    }
    let kind = match cfg.components {
        Stream3d::Labelled => Component3d::Labelled,
        Stream3d::Unlabelled { .. } => Component3d::Unlabelled,
    };
    h.send(&format!("StreamFrames AllFrames {}", kind.name()))?;
    let n = params.labels.len();
    let up = cfg.up.unwrap_or(params.up);
    let rate_hz = params.frequency_hz.unwrap_or(100.0);
    Ok(Connected {
        labels: params.labels.into(),
        rate_hz,
        server: format!("{qtm} at {name}, RT protocol {version}, {rate_hz} Hz"),
        session: QtmSession {
            stream: h.stream,
            framer: h.framer,
            conv: Conversion::new(LengthUnit::Mm, LabAxes::with_up(up)),
            components: cfg.components,
            labels: n,
            seen: Vec::with_capacity(2 * n),
            tracks: Tracks::new(match cfg.components {
                Stream3d::Labelled => 0,
                Stream3d::Unlabelled { .. } => n,
            }),
            last_rx: Instant::now(),
            probed: false,
            stall_timeout: cfg.stall_timeout,
        },
    })
}

/// The command exchange before streaming.
struct Handshake {
    stream: TcpStream,
    framer: Framer,
    timeout: Duration,
}

impl Handshake {
    fn send(&mut self, command: &str) -> Result<(), QtmError> {
        let mut b = Vec::with_capacity(command.len() + 9);
        packet::put_text(&mut b, PacketType::Command, command);
        self.stream.write_all(&b)?;
        Ok(())
    }

    fn command(&mut self, command: &str) -> Result<String, QtmError> {
        self.send(command)?;
        self.answer(command)
    }

    /// The next command, XML or error packet (events and data before it are skipped).
    fn answer(&mut self, command: &str) -> Result<String, QtmError> {
        let deadline = Instant::now() + self.timeout;
        loop {
            match self.framer.next_packet().map_err(QtmError::Framing)? {
                Some((PacketType::Command | PacketType::Xml, body)) => {
                    return Ok(packet::text(body).into_owned());
                }
                Some((PacketType::Error, body)) => {
                    return Err(QtmError::Server {
                        command: command.to_string(),
                        message: packet::text(body).into_owned(),
                    });
                }
                Some(_) => continue,
                None => {}
            }
            if Instant::now() > deadline {
                return Err(QtmError::Timeout {
                    command: command.to_string(),
                    after: self.timeout,
                });
            }
            match self.framer.read_from(&mut self.stream) {
                Ok(0) => return Err(QtmError::Closed),
                Ok(_) => {}
                Err(e) if is_timeout(&e) => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
}

/// QTM's event numbers, named.
fn event_name(e: u8) -> &'static str {
    match e {
        1 => "connected",
        2 => "connection closed",
        3 => "capture started",
        4 => "capture stopped",
        6 => "calibration started",
        7 => "calibration stopped",
        8 => "RT from file started",
        9 => "RT from file stopped",
        10 => "waiting for trigger",
        11 => "camera settings changed",
        12 => "QTM shutting down",
        13 => "capture saved",
        16 => "trigger",
        _ => "other event",
    }
}

impl QtmSession {
    /// One data packet to a sample.
    fn data(
        body: &[u8],
        conv: &Conversion,
        components: Stream3d,
        labels: usize,
        seen: &mut Vec<Point3<f64>>,
        tracks: &mut Tracks,
    ) -> Result<Sample, PacketError> {
        let mut markers = vec![None; labels];
        let mut flags = FrameFlags::default();
        let h: DataHeader = match components {
            Stream3d::Labelled => packet::parse_data(body, conv, Markers::Labelled(&mut markers))?,
            Stream3d::Unlabelled { gate_m } => {
                let h = packet::parse_data(body, conv, Markers::Unlabelled(seen))?;
                if tracks.label(seen, gate_m, &mut markers).is_some() {
                    flags.insert(FrameFlags::RELABELLED);
                }
                tracks.observe(&markers);
                h
            }
        };
        Ok(Sample {
            frame_no: h.frame_number,
            time_s: Some(h.timestamp_us as f64 * 1e-6),
            markers,
            flags,
        })
    }
}

impl Session for QtmSession {
    type Error = QtmError;

    fn poll(&mut self, stats: &mut NetStats) -> Result<Option<Sample>, QtmError> {
        loop {
            let got = self.framer.next_packet().map_err(|e| {
                stats.malformed += 1;
                QtmError::Framing(e)
            })?;
            let Some((ty, body)) = got else { break };
            self.last_rx = Instant::now();
            self.probed = false;
            match ty {
                PacketType::Data => {
                    match Self::data(
                        body,
                        &self.conv,
                        self.components,
                        self.labels,
                        &mut self.seen,
                        &mut self.tracks,
                    ) {
                        Ok(s) => return Ok(Some(s)),
                        Err(e) => {
                            stats.malformed += 1;
                            stats.last_error = Some(format!("QTM data packet: {e}"));
                        }
                    }
                }
                PacketType::NoMoreData => {
                    stats.no_more_data += 1;
                    stats.last_event = Some("no more data".into());
                }
                PacketType::Event => {
                    stats.events += 1;
                    let name = event_name(body.first().copied().unwrap_or(0));
                    stats.last_event = Some(name.into());
                }
                PacketType::Error => {
                    stats.server_errors += 1;
                    stats.last_error = Some(format!("QTM: {}", packet::text(body)));
                }
                _ => {}
            }
        }
        match self.framer.read_from(&mut self.stream) {
            Ok(0) => Err(QtmError::Closed),
            Ok(_) => Ok(None),
            Err(e) if is_timeout(&e) => {
                if self.last_rx.elapsed() < self.stall_timeout {
                    return Ok(None);
                }
                if self.probed {
                    stats.timeouts += 1;
                    return Err(QtmError::Stalled {
                        after: self.stall_timeout * 2,
                    });
                }
                let mut b = Vec::with_capacity(24);
                packet::put_text(&mut b, PacketType::Command, "QTMVersion");
                self.stream.write_all(&b)?;
                self.probed = true;
                self.last_rx = Instant::now();
                Ok(None)
            }
            Err(e) => Err(e.into()),
        }
    }

    fn close(&mut self) {
        let mut b = Vec::with_capacity(32);
        packet::put_text(&mut b, PacketType::Command, "StreamFrames Stop");
        let _ = self.stream.write_all(&b);
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }
}
