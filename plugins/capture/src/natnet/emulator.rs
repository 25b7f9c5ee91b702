//! A virtual Motive NatNet server streaming a [`FrameFeed`] in NatNet 3.x or 4.x framing (see
//! [`packet`]), unicast to each client or, as Motive does by default, to a multicast group
//! ([`NatNetEmulatorConfig::multicast`]; sent from the command socket, so from the interface of
//! the listen address: loopback in tests).
//!
//! It answers on one socket: `NAT_CONNECT` (the sender becomes a client and gets the server
//! info), `NAT_KEEPALIVE` (a known client stays; clients silent for 10 s are forgotten),
//! `NAT_REQUEST_MODELDEF` (two marker sets: Motive's `all`, then the subject's, both with the
//! feed's labels), `NAT_REQUEST` `FrameRate` (an f32) and `Bitstream,M.m` (switches the stream
//! version from 4.0 on, as Motive does in unicast; answered with an i32 0), other requests with
//! `NAT_UNRECOGNIZED_REQUEST`, `NAT_REQUEST_FRAMEOFDATA` (the last frame) and `NAT_DISCONNECT`.
//! Frames go to every client (or once to the group) from the same socket, numbered from 1, timestamps from 0, in
//! metres in a lab whose up axis is [`NatNetEmulatorConfig::up`]; the feed advances only while
//! a client is connected. Faults: [`NetFaults`] (`disconnect` forgets every client).

use super::packet::{
    self, Connection, FrameInfo, FrameSet, MarkerSetDesc, ServerInfo, Version, id,
};
use crate::MarkerFrame;
use crate::files::{Axis, Conversion, LabAxes, LengthUnit};
use crate::ndi::emulator::FrameFeed;
use crate::net::NetFaults;
use crate::net::faults::Fault;
use crate::net::serve::{EmulatorStats, NetEmulator, Schedule, Shared};
use crate::net::wire::Put;
use std::io::ErrorKind;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

/// Name of the subject's marker set.
pub const SET: &str = "bipmirror";
/// Clients forgotten after this long without a message.
const CLIENT_TIMEOUT: Duration = Duration::from_secs(10);

/// Emulator settings.
pub struct NatNetEmulatorConfig {
    pub feed: Box<dyn FrameFeed>,
    pub faults: NetFaults,
    /// NatNet version of the stream (3.0 to 4.1 are written).
    pub version: Version,
    /// Up axis of the lab coordinates sent (Motive's default: +Y).
    pub up: Axis,
    /// Send frames to this multicast group and port instead of to each client (Motive's
    /// default group is [`MOTIVE_GROUP`], port 1511); the server info says so.
    pub multicast: Option<SocketAddrV4>,
}

/// Motive's default multicast group.
pub const MOTIVE_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 42, 99);

impl NatNetEmulatorConfig {
    pub fn new(feed: Box<dyn FrameFeed>) -> Self {
        NatNetEmulatorConfig {
            feed,
            faults: NetFaults::default(),
            version: Version::V4_1,
            up: Axis::Y,
            multicast: None,
        }
    }
}

/// Starts the emulator on `listen` (e.g. `127.0.0.1:0` for a free port).
pub fn spawn(listen: &str, cfg: NatNetEmulatorConfig) -> std::io::Result<NetEmulator> {
    let socket = UdpSocket::bind(listen)?;
    socket.set_read_timeout(Some(Duration::from_micros(400)))?;
    let addr = socket.local_addr()?;
    NetEmulator::spawn("natnet-emulator", addr, move |shared| {
        Server::new(socket, cfg).run(shared)
    })
}

struct Server {
    socket: UdpSocket,
    feed: Box<dyn FrameFeed>,
    faults: NetFaults,
    version: Version,
    multicast: Option<SocketAddrV4>,
    conv: Conversion,
    sets: Vec<MarkerSetDesc>,
    schedule: Schedule,
    clients: Vec<(SocketAddr, Instant)>,
    stats: EmulatorStats,
    current: Option<MarkerFrame>,
    counter: u32,
    out: Vec<u8>,
    buf: Vec<u8>,
}

impl Server {
    fn new(socket: UdpSocket, cfg: NatNetEmulatorConfig) -> Self {
        let labels = cfg.feed.labels().to_vec();
        let rate = cfg.feed.rate_hz();
        Server {
            socket,
            sets: ["all", SET]
                .map(|name| MarkerSetDesc {
                    name: name.into(),
                    labels: labels.clone(),
                })
                .to_vec(),
            feed: cfg.feed,
            faults: cfg.faults,
            version: cfg.version,
            multicast: cfg.multicast,
            conv: Conversion::new(LengthUnit::M, LabAxes::with_up(cfg.up)),
            schedule: Schedule::new(rate),
            clients: Vec::new(),
            stats: EmulatorStats::default(),
            current: None,
            counter: 0,
            out: Vec::with_capacity(4096),
            buf: vec![0; 65536],
        }
    }

    fn run(mut self, shared: &Shared) -> std::io::Result<()> {
        while !shared.stopping() {
            self.receive()?;
            self.clients
                .retain(|(_, seen)| seen.elapsed() < CLIENT_TIMEOUT);
            let stall = self.produce();
            self.stats.clients = self.clients.len();
            shared.publish(self.stats);
            if let Some(d) = stall {
                let end = Instant::now() + d;
                while Instant::now() < end && !shared.stopping() {
                    std::thread::sleep(Duration::from_millis(5));
                }
                self.schedule.delay(d);
            }
        }
        Ok(())
    }

    fn send(&self, to: SocketAddr, bytes: &[u8]) {
        // UDP: a datagram nobody takes is lost, as with Motive.
        let _ = self.socket.send_to(bytes, to);
    }

    /// Handles every datagram waiting (the read timeout paces the loop).
    fn receive(&mut self) -> std::io::Result<()> {
        loop {
            let (n, from) = match self.socket.recv_from(&mut self.buf) {
                Ok(r) => r,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Ok(());
                }
                // ICMP "port unreachable" from a client that left.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(e),
            };
            let Ok((msg, payload)) = packet::split(&self.buf[..n]) else {
                continue;
            };
            let text = String::from_utf8_lossy(payload.split(|&b| b == 0).next().unwrap_or(&[]))
                .into_owned();
            self.stats.commands += 1;
            self.message(msg, &text, from);
        }
    }

    fn message(&mut self, msg: u16, text: &str, from: SocketAddr) {
        self.out.clear();
        let known = self.clients.iter().position(|(a, _)| *a == from);
        match msg {
            id::CONNECT => {
                match known {
                    Some(i) => self.clients[i].1 = Instant::now(),
                    None => {
                        self.clients.push((from, Instant::now()));
                        self.stats.connections += 1;
                    }
                }
                let port = self.socket.local_addr().map_or(0, |a| a.port());
                let info = ServerInfo {
                    app: "bipmirror NatNet emulator".into(),
                    app_version: [3, 1, 0, 0],
                    natnet: [self.version.major, self.version.minor, 0, 0],
                    connection: Connection {
                        data_port: self.multicast.map_or(port, |g| g.port()),
                        multicast: self.multicast.map(|g| *g.ip()),
                    },
                };
                packet::put_server_info(&mut self.out, &info);
            }
            id::KEEPALIVE => {
                if let Some(i) = known {
                    self.clients[i].1 = Instant::now();
                }
            }
            id::DISCONNECT => {
                if let Some(i) = known {
                    self.clients.remove(i);
                }
            }
            id::REQUEST_MODELDEF => {
                packet::put_descriptions(&mut self.out, self.version, &self.sets);
            }
            id::REQUEST_FRAME => {
                if let Some(f) = self.current.take() {
                    self.encode(&f, false);
                    self.current = Some(f);
                }
            }
            id::REQUEST if text.eq_ignore_ascii_case("FrameRate") => {
                let rate = self.schedule.rate_hz() as f32;
                packet::put_message(&mut self.out, id::RESPONSE, |b| b.put_f32(rate));
            }
            id::REQUEST if text.to_ascii_lowercase().starts_with("bitstream,") => {
                let v = text[10..].parse::<Version>();
                let code: u32 = match v {
                    Ok(v)
                        if self.version >= Version::V4_0
                            && (Version::V3_0..=Version::V4_1).contains(&v) =>
                    {
                        self.version = v;
                        0
                    }
                    _ => u32::MAX,
                };
                packet::put_message(&mut self.out, id::RESPONSE, |b| b.put_u32(code));
            }
            _ => packet::put_message(&mut self.out, id::UNRECOGNIZED, |_| {}),
        }
        if !self.out.is_empty() {
            self.send(from, &self.out);
        }
    }

    /// The frame `f` as numbered by the counter, into `out`; `malformed` cuts it in half.
    fn encode(&mut self, f: &MarkerFrame, malformed: bool) {
        self.out.clear();
        let info = FrameInfo {
            frame_number: self.counter,
            timestamp: f64::from(self.counter.saturating_sub(1)) / self.schedule.rate_hz(),
        };
        let sets = [
            FrameSet {
                name: "all",
                model_id: 1,
                markers: &f.markers,
            },
            FrameSet {
                name: SET,
                model_id: 2,
                markers: &f.markers,
            },
        ];
        packet::put_frame(&mut self.out, self.version, info, &sets, &self.conv);
        if malformed {
            // The header still claims the whole payload: the datagram is short.
            let half = 4 + (self.out.len() - 4) / 2;
            self.out.truncate(half);
        }
    }

    fn produce(&mut self) -> Option<Duration> {
        if self.clients.is_empty() {
            self.schedule.pause();
            return None;
        }
        while self.schedule.take() {
            let frame = self.feed.next_frame()?;
            let fault = self.stats.take_frame(&mut self.counter, &self.faults);
            match fault {
                Fault::Disconnect => self.clients.clear(),
                Fault::Garbage => {
                    self.out.clear();
                    self.out
                        .extend((0..64u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
                }
                _ => self.encode(&frame, fault == Fault::Malformed),
            }
            match self.multicast {
                Some(group) => self.send(group.into(), &self.out),
                None => {
                    for &(to, _) in &self.clients {
                        self.send(to, &self.out);
                    }
                }
            }
            self.current = Some(frame);
            if let Fault::Stall(d) = fault {
                return Some(d);
            }
        }
        None
    }
}
