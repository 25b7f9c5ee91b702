//! The NatNet client: [`connect`] says `NAT_CONNECT` to Motive's command port (or our
//! emulator), learns the server, its NatNet version and its data channel from `NAT_SERVERINFO`
//! (3.0 and later are read: unicast, or the multicast group it sends to, which the client then
//! joins on the interface that reaches the server: loopback for a local server, any otherwise), the frame rate from the `FrameRate` request, and the labels from the marker set
//! of `NAT_REQUEST_MODELDEF`'s data descriptions (the one named in the settings, else the first
//! that is not Motive's `all`), then streams that set's frames on a [`NetSource`] reader thread.
//! Keep-alives go out every second; a silence longer than the stall timeout ends the session
//! (the reader then connects again). Frames are accepted from the server's address on any
//! port (Motive sends data from its data port, our emulator from its command port).

use super::packet::{self, FrameInfo, MarkerSetDesc, PacketError, ServerInfo, Target, Version, id};
use crate::FrameFlags;
use crate::files::{Axis, Conversion, LabAxes, LengthUnit};
use crate::net::stream::{Connected, NetSource, NetStats, Sample, Session, StreamConfig};
use crate::net::{is_timeout, resolve};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Motive's command port.
pub const DEFAULT_PORT: u16 = 1510;
/// Motive's default frame rate, used when the server does not answer `FrameRate`.
const FALLBACK_RATE_HZ: f64 = 120.0;

/// Client settings.
#[derive(Clone, Debug)]
pub struct NatNetConfig {
    /// Marker set to stream (default: the first that is not `all`).
    pub marker_set: Option<String>,
    /// The lab's up axis (Motive's default: +Y).
    pub up: Axis,
    /// Time allowed for each answer of the handshake (requests are repeated meanwhile).
    pub command_timeout: Duration,
    /// Silence after which the session is given up.
    pub stall_timeout: Duration,
    pub keepalive: Duration,
    /// Longest a poll waits for a datagram.
    pub read_timeout: Duration,
    pub stream: StreamConfig,
}

impl Default for NatNetConfig {
    fn default() -> Self {
        NatNetConfig {
            marker_set: None,
            up: Axis::Y,
            command_timeout: Duration::from_secs(2),
            stall_timeout: Duration::from_secs(1),
            keepalive: Duration::from_secs(1),
            read_timeout: Duration::from_millis(50),
            stream: StreamConfig::default(),
        }
    }
}

#[derive(Debug, Error)]
pub enum NatNetError {
    #[error("cannot resolve {addr:?}: {reason}")]
    Address { addr: String, reason: String },
    #[error("NatNet socket failed: {0}")]
    Io(#[from] std::io::Error),
    #[error("no {what} from the NatNet server at {addr} within {after:?}")]
    Timeout {
        what: &'static str,
        addr: SocketAddr,
        after: Duration,
    },
    #[error("the server speaks NatNet {version}; this client reads 3.0 and later")]
    OldVersion { version: Version },
    #[error("NatNet message: {0}")]
    Packet(#[from] PacketError),
    #[error("the data descriptions hold no marker set{}", match .wanted { Some(w) => format!(" named {w:?} (found: {})", .found.join(", ")), None => String::new() })]
    NoMarkerSet {
        wanted: Option<String>,
        found: Vec<String>,
    },
    #[error("no frame from the NatNet server for {after:?}")]
    Stalled { after: Duration },
}

/// Connects to a NatNet server at `addr` (`HOST[:PORT]`, command port 1510 by default).
pub fn connect(addr: &str, cfg: &NatNetConfig) -> Result<NetSource, NatNetError> {
    let server = resolve(addr, DEFAULT_PORT)
        .map_err(|reason| NatNetError::Address {
            addr: addr.to_string(),
            reason,
        })?
        .into_iter()
        .find(SocketAddr::is_ipv4)
        .ok_or_else(|| NatNetError::Address {
            addr: addr.to_string(),
            reason: "no IPv4 address".into(),
        })?;
    let c = cfg.clone();
    NetSource::start(
        "natnet-reader",
        Box::new(move || open(server, &c)),
        &cfg.stream,
    )
}

/// A streaming NatNet session.
pub struct NatNetSession {
    socket: UdpSocket,
    /// The multicast group's socket, when the server sends there.
    data: Option<UdpSocket>,
    server: SocketAddr,
    buf: Vec<u8>,
    version: Version,
    set: String,
    model_id: u16,
    labels: usize,
    conv: Conversion,
    last_frame: Instant,
    last_keepalive: Instant,
    cfg: NatNetConfig,
}

fn send(socket: &UdpSocket, to: SocketAddr, msg: u16, text: &str) -> std::io::Result<()> {
    let mut b = Vec::with_capacity(text.len() + 5);
    packet::put_message(&mut b, msg, |b| {
        b.extend_from_slice(text.as_bytes());
        b.push(0);
    });
    socket.send_to(&b, to).map(|_| ())
}

/// Waits for a message `want` from the server, repeating `request` every 250 ms.
fn exchange<'b>(
    socket: &UdpSocket,
    server: SocketAddr,
    buf: &'b mut [u8],
    request: (u16, &str),
    want: u16,
    what: &'static str,
    timeout: Duration,
) -> Result<&'b [u8], NatNetError> {
    let deadline = Instant::now() + timeout;
    let mut next_send = Instant::now();
    loop {
        if Instant::now() >= deadline {
            return Err(NatNetError::Timeout {
                what,
                addr: server,
                after: timeout,
            });
        }
        if Instant::now() >= next_send {
            send(socket, server, request.0, request.1)?;
            next_send = Instant::now() + Duration::from_millis(250);
        }
        match socket.recv_from(buf) {
            Ok((n, from)) if from.ip() == server.ip() => {
                // Anything else (frames already streaming, a malformed datagram) is skipped.
                if let Ok((msg, payload)) = packet::split(&buf[..n])
                    && msg == want
                {
                    let len = payload.len();
                    return Ok(&buf[4..4 + len]);
                }
            }
            Ok(_) => {}
            Err(e) if is_timeout(&e) => {}
            Err(e) => return Err(e.into()),
        }
    }
}

/// The marker set to stream and its model id (index among the described sets + 1).
fn choose<'a>(
    sets: &'a [MarkerSetDesc],
    wanted: Option<&str>,
) -> Option<(usize, &'a MarkerSetDesc)> {
    let mut it = sets.iter().enumerate();
    match wanted {
        Some(w) => it.find(|(_, s)| s.name == w),
        None => it
            .clone()
            .find(|(_, s)| !s.name.eq_ignore_ascii_case("all") && !s.labels.is_empty())
            .or_else(|| it.find(|(_, s)| !s.labels.is_empty())),
    }
}

/// A socket on `group`:`port`, joined on the interface that reaches `server`.
fn join(
    group: Ipv4Addr,
    port: u16,
    server: SocketAddr,
    cfg: &NatNetConfig,
) -> Result<UdpSocket, NatNetError> {
    let interface = if server.ip().is_loopback() {
        Ipv4Addr::LOCALHOST
    } else {
        Ipv4Addr::UNSPECIFIED
    };
    // Bound to the group: only its datagrams arrive on this socket.
    let socket = UdpSocket::bind((group, port))?;
    socket.join_multicast_v4(&group, &interface)?;
    socket.set_read_timeout(Some(cfg.read_timeout))?;
    Ok(socket)
}

fn open(server: SocketAddr, cfg: &NatNetConfig) -> Result<Connected<NatNetSession>, NatNetError> {
    let local: IpAddr = if server.ip().is_loopback() {
        [127, 0, 0, 1].into()
    } else {
        [0, 0, 0, 0].into()
    };
    let socket = UdpSocket::bind((local, 0))?;
    socket.set_read_timeout(Some(cfg.read_timeout))?;
    let mut buf = vec![0u8; 65536];
    let t = cfg.command_timeout;
    let p = exchange(
        &socket,
        server,
        &mut buf,
        (id::CONNECT, "Ping"),
        id::SERVER_INFO,
        "server info",
        t,
    )?;
    let info: ServerInfo = packet::parse_server_info(p)?;
    let data = match info.connection.multicast {
        Some(group) => Some(join(group, info.connection.data_port, server, cfg)?),
        None => None,
    };
    let version = info.version();
    if version < Version::V3_0 {
        return Err(NatNetError::OldVersion { version });
    }
    let rate_hz = match exchange(
        &socket,
        server,
        &mut buf,
        (id::REQUEST, "FrameRate"),
        id::RESPONSE,
        "frame rate",
        t,
    ) {
        Ok(p) if p.len() >= 4 => {
            let r = f64::from(f32::from_le_bytes([p[0], p[1], p[2], p[3]]));
            if r.is_finite() && r > 0.0 {
                r
            } else {
                FALLBACK_RATE_HZ
            }
        }
        Ok(_) | Err(NatNetError::Timeout { .. }) => FALLBACK_RATE_HZ,
        Err(e) => return Err(e),
    };
    let p = exchange(
        &socket,
        server,
        &mut buf,
        (id::REQUEST_MODELDEF, ""),
        id::MODELDEF,
        "data descriptions",
        t,
    )?;
    let sets = packet::parse_descriptions(p, version)?;
    let (index, set) =
        choose(&sets, cfg.marker_set.as_deref()).ok_or_else(|| NatNetError::NoMarkerSet {
            wanted: cfg.marker_set.clone(),
            found: sets.iter().map(|s| s.name.clone()).collect(),
        })?;
    let v = info.app_version;
    let channel = match info.connection.multicast {
        Some(g) => format!(", multicast {g}:{}", info.connection.data_port),
        None => String::new(),
    };
    Ok(Connected {
        labels: set.labels.clone().into(),
        rate_hz,
        server: format!(
            "{} {}.{}.{} at {server}, NatNet {version}{channel}, marker set {:?}, {rate_hz} Hz",
            info.app, v[0], v[1], v[2], set.name
        ),
        session: NatNetSession {
            socket,
            data,
            server,
            buf,
            version,
            set: set.name.clone(),
            model_id: u16::try_from(index + 1).unwrap_or(u16::MAX),
            labels: set.labels.len(),
            conv: Conversion::new(LengthUnit::M, LabAxes::with_up(cfg.up)),
            last_frame: Instant::now(),
            last_keepalive: Instant::now(),
            cfg: cfg.clone(),
        },
    })
}

impl Session for NatNetSession {
    type Error = NatNetError;

    fn poll(&mut self, stats: &mut NetStats) -> Result<Option<Sample>, NatNetError> {
        if self.last_keepalive.elapsed() >= self.cfg.keepalive {
            send(&self.socket, self.server, id::KEEPALIVE, "")?;
            self.last_keepalive = Instant::now();
        }
        if self.last_frame.elapsed() >= self.cfg.stall_timeout {
            stats.timeouts += 1;
            return Err(NatNetError::Stalled {
                after: self.cfg.stall_timeout,
            });
        }
        let from_socket = self.data.as_ref().unwrap_or(&self.socket);
        let n = match from_socket.recv_from(&mut self.buf) {
            Ok((n, from)) if from.ip() == self.server.ip() => n,
            Ok(_) => return Ok(None),
            Err(e) if is_timeout(&e) => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        let (msg, p) = match packet::split(&self.buf[..n]) {
            Ok(m) => m,
            Err(e) => {
                stats.malformed += 1;
                stats.last_error = Some(format!("NatNet message: {e}"));
                return Ok(None);
            }
        };
        match msg {
            id::FRAME => {
                let mut markers = vec![None; self.labels];
                let target = Target {
                    name: &self.set,
                    model_id: self.model_id,
                };
                match packet::parse_frame(p, self.version, &target, &self.conv, &mut markers) {
                    Ok(FrameInfo {
                        frame_number,
                        timestamp,
                    }) => {
                        self.last_frame = Instant::now();
                        return Ok(Some(Sample {
                            frame_no: frame_number,
                            time_s: Some(timestamp),
                            markers,
                            flags: FrameFlags::default(),
                        }));
                    }
                    Err(e) => {
                        stats.malformed += 1;
                        stats.last_error = Some(format!("NatNet frame: {e}"));
                    }
                }
            }
            id::MESSAGE => {
                stats.events += 1;
                stats.last_event = Some(
                    String::from_utf8_lossy(p.split(|&b| b == 0).next().unwrap_or(&[]))
                        .into_owned(),
                );
            }
            id::UNRECOGNIZED => {
                stats.server_errors += 1;
                stats.last_error = Some("the NatNet server did not recognise a request".into());
            }
            _ => {}
        }
        Ok(None)
    }

    fn close(&mut self) {
        let _ = send(&self.socket, self.server, id::DISCONNECT, "");
    }
}
