//! A virtual QTM RT server on TCP (the little-endian port's protocol, versions 1.0 to 1.25),
//! streaming a [`FrameFeed`] (the synthetic subject, a recording) to any number of clients.
//!
//! It greets with `QTM RT Interface connected` and answers `Version [x]`, `QTMVersion`,
//! `ByteOrder`, `GetState` (an event), `GetParameters` (General and 3D: frequency, up axis,
//! labels), `GetCurrentFrame` and `StreamFrames … | Stop` with the 3D components (`3D`,
//! `3DNoLabels`, `3DRes`, `3DNoLabelsRes`; every frame is sent whatever the frame option); other
//! commands get an error packet. The feed advances only while a client streams (as QTM's "RT
//! from file": nothing is lost while nobody listens); when it ends, streaming clients get "no
//! more data".
//! Frames are numbered from 1 with timestamps from 0, coordinates in mm in a lab whose up
//! axis is [`QtmEmulatorConfig::up`]. One thread serves everything on non-blocking sockets; a
//! client too slow to take its frames (8 MB behind) is dropped. Faults: [`NetFaults`].

use super::packet::{self, Component3d, Framer, PacketType};
use super::xml::{Parameters, write_parameters};
use crate::MarkerFrame;
use crate::files::{Axis, Conversion, LabAxes, LengthUnit};
use crate::ndi::emulator::FrameFeed;
use crate::net::NetFaults;
use crate::net::faults::Fault;
use crate::net::serve::{EmulatorStats, NetEmulator, Schedule, Shared};
use nalgebra::Point3;
use std::io::{ErrorKind, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

/// The protocol version the emulator speaks by default and at most.
pub const VERSION: &str = "1.25";
/// Bytes queued for one client before it is dropped as too slow.
const MAX_BACKLOG: usize = 8 << 20;

/// Emulator settings.
pub struct QtmEmulatorConfig {
    pub feed: Box<dyn FrameFeed>,
    pub faults: NetFaults,
    /// Up axis of the lab coordinates sent (QTM's default: +Z).
    pub up: Axis,
}

impl QtmEmulatorConfig {
    pub fn new(feed: Box<dyn FrameFeed>) -> Self {
        QtmEmulatorConfig {
            feed,
            faults: NetFaults::default(),
            up: Axis::Z,
        }
    }
}

/// Starts the emulator listening on `listen` (e.g. `127.0.0.1:0` for a free port).
pub fn spawn(listen: &str, cfg: QtmEmulatorConfig) -> std::io::Result<NetEmulator> {
    let listener = TcpListener::bind(listen)?;
    listener.set_nonblocking(true)?;
    let addr = listener.local_addr()?;
    NetEmulator::spawn("qtm-emulator", addr, move |shared| {
        Server::new(listener, cfg).run(shared)
    })
}

struct Client {
    stream: TcpStream,
    framer: Framer,
    out: Vec<u8>,
    streaming: Option<Component3d>,
    version: String,
    alive: bool,
}

struct Server {
    listener: TcpListener,
    feed: Box<dyn FrameFeed>,
    faults: NetFaults,
    conv: Conversion,
    params: Parameters,
    schedule: Schedule,
    clients: Vec<Client>,
    stats: EmulatorStats,
    current: Option<MarkerFrame>,
    counter: u32,
    ended: bool,
    /// One encoded frame per component kind (reused).
    scratch: Vec<u8>,
}

impl Server {
    fn new(listener: TcpListener, cfg: QtmEmulatorConfig) -> Self {
        let rate = cfg.feed.rate_hz();
        Server {
            listener,
            params: Parameters {
                frequency_hz: Some(rate),
                up: cfg.up,
                labels: cfg.feed.labels().to_vec(),
            },
            feed: cfg.feed,
            faults: cfg.faults,
            conv: Conversion::new(LengthUnit::Mm, LabAxes::with_up(cfg.up)),
            schedule: Schedule::new(rate),
            clients: Vec::new(),
            stats: EmulatorStats::default(),
            current: None,
            counter: 0,
            ended: false,
            scratch: Vec::with_capacity(4096),
        }
    }

    fn run(mut self, shared: &Shared) -> std::io::Result<()> {
        while !shared.stopping() {
            self.accept()?;
            for i in 0..self.clients.len() {
                self.serve_client(i);
            }
            let stall = self.produce();
            for c in &mut self.clients {
                flush(c);
            }
            self.clients.retain(|c| c.alive);
            self.stats.clients = self.clients.len();
            shared.publish(self.stats);
            match stall {
                // A stalled server answers nothing, then sends on from where it stopped.
                Some(d) => {
                    let end = Instant::now() + d;
                    while Instant::now() < end && !shared.stopping() {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                    self.schedule.delay(d);
                }
                None => std::thread::sleep(Duration::from_micros(400)),
            }
        }
        Ok(())
    }

    fn accept(&mut self) -> std::io::Result<()> {
        loop {
            match self.listener.accept() {
                Ok((stream, _)) => {
                    stream.set_nonblocking(true)?;
                    stream.set_nodelay(true)?;
                    let mut c = Client {
                        stream,
                        framer: Framer::default(),
                        out: Vec::new(),
                        streaming: None,
                        version: VERSION.into(),
                        alive: true,
                    };
                    packet::put_text(
                        &mut c.out,
                        PacketType::Command,
                        "QTM RT Interface connected",
                    );
                    self.clients.push(c);
                    self.stats.connections += 1;
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                // A client that vanished between connect and accept.
                Err(e) if e.kind() == ErrorKind::ConnectionAborted => {}
                Err(e) => return Err(e),
            }
        }
    }

    fn serve_client(&mut self, i: usize) {
        loop {
            let c = &mut self.clients[i];
            match c.framer.read_from(&mut c.stream) {
                Ok(0) => {
                    c.alive = false;
                    return;
                }
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => {
                    c.alive = false;
                    return;
                }
            }
        }
        let mut commands = Vec::new();
        loop {
            match self.clients[i].framer.next_packet() {
                Ok(Some((PacketType::Command, body))) => {
                    commands.push(Ok(packet::text(body).into_owned()))
                }
                Ok(Some((PacketType::Xml, _))) => commands.push(Err(())),
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(_) => {
                    self.clients[i].alive = false;
                    return;
                }
            }
        }
        for cmd in commands {
            self.stats.commands += 1;
            match cmd {
                Ok(text) => self.command(i, &text),
                Err(()) => packet::put_text(
                    &mut self.clients[i].out,
                    PacketType::Error,
                    "Settings cannot be changed in the emulator",
                ),
            }
        }
    }

    fn command(&mut self, i: usize, text: &str) {
        let mut words = text.split_whitespace();
        let verb = words.next().unwrap_or("").to_ascii_lowercase();
        let args: Vec<String> = words.map(str::to_ascii_lowercase).collect();
        let c = &mut self.clients[i];
        let reply = |c: &mut Client, ty, t: &str| packet::put_text(&mut c.out, ty, t);
        match verb.as_str() {
            "version" => match args.first() {
                None => reply(c, PacketType::Command, &format!("Version is {}", c.version)),
                Some(v) if supported(v) => {
                    c.version = v.clone();
                    reply(c, PacketType::Command, &format!("Version set to {v}"));
                }
                Some(_) => reply(c, PacketType::Error, "Version NOT supported"),
            },
            "qtmversion" => reply(
                c,
                PacketType::Command,
                concat!(
                    "QTM Version is bipmirror emulator ",
                    env!("CARGO_PKG_VERSION")
                ),
            ),
            "byteorder" => reply(c, PacketType::Command, "Byte order is little endian"),
            "getstate" => packet::put_event(&mut c.out, if self.ended { 4 } else { 3 }),
            "getparameters" => {
                if args
                    .iter()
                    .any(|a| matches!(a.as_str(), "all" | "general" | "3d"))
                {
                    let general = args.iter().any(|a| a == "all" || a == "general");
                    let p = Parameters {
                        frequency_hz: self.params.frequency_hz.filter(|_| general),
                        ..self.params.clone()
                    };
                    let xml = write_parameters(&c.version, &p);
                    reply(c, PacketType::Xml, &xml);
                } else {
                    reply(
                        c,
                        PacketType::Error,
                        "The emulator has only General and 3D parameters",
                    );
                }
            }
            "streamframes" if args.first().is_some_and(|a| a == "stop") => c.streaming = None,
            "streamframes" | "getcurrentframe" => {
                let udp = args.iter().any(|a| a.starts_with("udp"));
                let kind = args.iter().find_map(|a| Component3d::from_name(a));
                match (udp, kind) {
                    (true, _) => reply(c, PacketType::Error, "UDP streaming is not emulated"),
                    (false, None) => reply(c, PacketType::Error, "No 3D component requested"),
                    (false, Some(k)) if verb == "streamframes" => c.streaming = Some(k),
                    (false, Some(k)) => match &self.current {
                        Some(f) => packet::put_data(
                            &mut c.out,
                            header(self.counter, self.schedule.rate_hz()),
                            k,
                            &f.markers,
                            &self.conv,
                            0,
                        ),
                        None => packet::put_packet(&mut c.out, PacketType::NoMoreData, |_| {}),
                    },
                }
            }
            _ => reply(
                c,
                PacketType::Error,
                "Command not supported by the emulator",
            ),
        }
    }

    /// Sends the frames that are due; returns a stall to observe.
    fn produce(&mut self) -> Option<Duration> {
        if !self.clients.iter().any(|c| c.streaming.is_some()) {
            self.schedule.pause();
            return None;
        }
        while !self.ended && self.schedule.take() {
            let Some(frame) = self.feed.next_frame() else {
                self.ended = true;
                for c in self.clients.iter_mut().filter(|c| c.streaming.is_some()) {
                    packet::put_packet(&mut c.out, PacketType::NoMoreData, |_| {});
                }
                return None;
            };
            let fault = self.stats.take_frame(&mut self.counter, &self.faults);
            match fault {
                Fault::Disconnect => {
                    for c in &mut self.clients {
                        let _ = c.stream.shutdown(std::net::Shutdown::Both);
                        c.alive = false;
                    }
                }
                Fault::Garbage => {
                    for c in self.clients.iter_mut().filter(|c| c.streaming.is_some()) {
                        c.out
                            .extend_from_slice(&[3, 0, 0, 0, 0xEE, 0xEE, 0xEE, 0xEE]);
                    }
                }
                _ => {
                    let extra = if fault == Fault::Malformed { 1000 } else { 0 };
                    self.send_frame(&frame.markers, extra);
                }
            }
            self.current = Some(frame);
            if let Fault::Stall(d) = fault {
                return Some(d);
            }
        }
        None
    }

    fn send_frame(&mut self, markers: &[Option<Point3<f64>>], extra: u32) {
        let h = header(self.counter, self.schedule.rate_hz());
        for kind in [
            Component3d::Labelled,
            Component3d::Unlabelled,
            Component3d::LabelledResidual,
            Component3d::UnlabelledResidual,
        ] {
            if !self.clients.iter().any(|c| c.streaming == Some(kind)) {
                continue;
            }
            self.scratch.clear();
            packet::put_data(&mut self.scratch, h, kind, markers, &self.conv, extra);
            for c in self
                .clients
                .iter_mut()
                .filter(|c| c.streaming == Some(kind))
            {
                c.out.extend_from_slice(&self.scratch);
            }
        }
    }
}

/// Timestamp (µs) and frame number of the `counter`-th frame (1-based).
fn header(counter: u32, rate_hz: f64) -> (i64, u32) {
    let t = f64::from(counter.saturating_sub(1)) / rate_hz;
    ((t * 1e6).round() as i64, counter)
}

/// Versions 1.0 to 1.25 (`1.N`).
fn supported(v: &str) -> bool {
    v.split_once('.')
        .and_then(|(a, b)| Some((a.parse::<u32>().ok()?, b.parse::<u32>().ok()?)))
        .is_some_and(|(major, minor)| major == 1 && minor <= 25)
}

fn flush(c: &mut Client) {
    while c.alive && !c.out.is_empty() {
        match c.stream.write(&c.out) {
            Ok(0) => c.alive = false,
            Ok(n) => {
                c.out.drain(..n);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => c.alive = false,
        }
    }
    if c.out.len() > MAX_BACKLOG {
        c.alive = false;
    }
}
