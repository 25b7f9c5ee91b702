//! The NDI CAPI host driver: [`Tracker`] connects, streams on its own thread and reconnects.
//!
//! Connection: `INIT` (a BREAK reset and retry if it gets no answer), `COMM` to the fastest
//! baud rate that answers a check command (falling back, with a reset, to slower ones), `VER`,
//! port handles (`PHSR`, `PINIT`, `PENA`), `TSTART`. Streaming: `BX:1801` requests kept in
//! flight (or `TX` when the device does not know `BX`), every reply becomes a [`MarkerFrame`]
//! on a bounded crossbeam channel (never blocking the reader: a full channel counts an
//! overflow). Unplug (EIO, hang-up, 0-byte read, repeated timeouts) triggers reconnection with
//! exponential back-off. `TSTOP` on exit.

use super::assemble::{Assembler, LabelMode};
use super::bx::{OPT_STRAYS, OPT_TOOL_MARKERS, OPT_TRANSFORMS, TrackingData};
use super::decoder::{Decoded, DecoderCounts};
use super::emulator::device::comm_baud;
use super::link::{Answer, Link};
use super::reply::AsciiReply;
use crate::MarkerFrame;
use crate::net::reader::{Backoff, ReaderHandle, Shared};
use crossbeam_channel::{Sender, TrySendError};
use serialport::SerialPort;
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};
use thiserror::Error;

/// How to reset the device (a BREAK on a real line).
#[derive(Clone)]
pub enum ResetOp {
    /// Hold the line in BREAK for this long.
    Break(Duration),
    /// Send a NUL byte, which is what a UART delivers for a BREAK (works through a pty to the
    /// bipmirror emulator).
    NulByte,
    /// Anything else (e.g. the emulator's out-of-band reset in tests).
    Custom(Arc<dyn Fn(&mut dyn SerialPort) -> std::io::Result<()> + Send + Sync>),
}

impl ResetOp {
    fn run(&self, port: &mut dyn SerialPort) -> std::io::Result<()> {
        match self {
            ResetOp::Break(d) => {
                port.set_break()?;
                std::thread::sleep(*d);
                port.clear_break()?;
                Ok(())
            }
            ResetOp::NulByte => port.write_all(&[0]),
            ResetOp::Custom(f) => f(port),
        }
    }
}

/// Driver settings.
#[derive(Clone)]
pub struct DriverConfig {
    /// Baud rates to try, fastest first (each must be in the CAPI `COMM` table).
    pub bauds: Vec<u32>,
    pub reset: ResetOp,
    /// Timeout of one command (and of a data reply).
    pub command_timeout: Duration,
    /// Timeout of the first `INIT`, before falling back to a reset.
    pub init_timeout: Duration,
    /// Wait for `RESET` after a reset.
    pub reset_timeout: Duration,
    /// Pause after `COMM` before switching the host side.
    pub comm_settle: Duration,
    /// Reply options of the data requests.
    pub options: u16,
    /// Data requests kept in flight.
    pub in_flight: usize,
    /// Labels of handle 1's markers in index order (else the device's, else `T01`...).
    pub labels: Option<Vec<String>>,
    pub label_mode: LabelMode,
    /// Device frame rate (else what the device reports, else 60 Hz, NDI's frame clock).
    pub frame_rate_hz: Option<f64>,
    /// Device units to metres.
    pub to_metres: f64,
    pub reconnect: bool,
    pub backoff_min: Duration,
    pub backoff_max: Duration,
    /// Consecutive data timeouts that mean the device is gone.
    pub max_timeouts: u32,
    pub channel_capacity: usize,
    /// Port read timeout (how often the reader looks at its stop flag when idle).
    pub read_timeout: Duration,
}

impl Default for DriverConfig {
    fn default() -> Self {
        DriverConfig {
            bauds: vec![
                1_228_739, 921_600, 230_400, 115_200, 57_600, 38_400, 19_200, 9600,
            ],
            reset: ResetOp::Break(Duration::from_millis(250)),
            command_timeout: Duration::from_secs(1),
            init_timeout: Duration::from_millis(300),
            reset_timeout: Duration::from_secs(3),
            comm_settle: Duration::from_millis(100),
            options: OPT_TRANSFORMS | OPT_TOOL_MARKERS | 0x0800 | OPT_STRAYS,
            in_flight: 2,
            labels: None,
            label_mode: LabelMode::Identity,
            frame_rate_hz: None,
            to_metres: 0.001,
            reconnect: true,
            backoff_min: Duration::from_millis(100),
            backoff_max: Duration::from_secs(2),
            max_timeouts: 3,
            channel_capacity: 4096,
            read_timeout: Duration::from_millis(100),
        }
    }
}

/// Driver errors (connection); streaming problems are counted in [`TrackerStats`].
#[derive(Debug, Error)]
pub enum NdiError {
    #[error("cannot open {path}: {source}")]
    Open {
        path: String,
        source: serialport::Error,
    },
    #[error("serial I/O failed: {0}")]
    Io(#[source] std::io::Error),
    #[error("device disconnected ({reason})")]
    Disconnected { reason: String },
    #[error("no answer to {command} within {after:?}")]
    Timeout { command: String, after: Duration },
    #[error("device answered {command} with ERROR{code:02X}")]
    Device { command: String, code: u8 },
    #[error("unexpected answer to {command}: {reply}")]
    Unexpected { command: String, reply: String },
    #[error("no RESET from the device within {after:?} after a break")]
    NoReset { after: Duration },
    #[error("no baud rate of {tried:?} works")]
    NoBaud { tried: Vec<u32> },
    #[error("cannot set the host port to {baud} baud: {source}")]
    HostBaud {
        baud: u32,
        source: serialport::Error,
    },
}

impl NdiError {
    pub(crate) fn from_io(e: std::io::Error) -> Self {
        use std::io::ErrorKind::*;
        match e.kind() {
            BrokenPipe | UnexpectedEof | NotConnected | ConnectionReset => NdiError::Disconnected {
                reason: e.to_string(),
            },
            _ if e.raw_os_error() == Some(5) || e.to_string().contains("I/O error") => {
                NdiError::Disconnected {
                    reason: e.to_string(),
                }
            }
            _ => NdiError::Io(e),
        }
    }
}

/// Streaming statistics (a snapshot).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct TrackerStats {
    pub frames: u64,
    /// Frames missing from the device's frame-number sequence.
    pub dropped: u64,
    pub duplicates: u64,
    /// Replies whose CRC failed.
    pub corrupt: u64,
    pub resyncs: u64,
    pub skipped_bytes: u64,
    /// `ERRORxx` answers to data requests.
    pub device_errors: u64,
    pub warnings: u64,
    pub timeouts: u64,
    pub reconnects: u64,
    /// Replies that decoded (CRC fine) but did not parse.
    pub malformed: u64,
    /// Strays assigned to no label (prediction mode).
    pub ghosts: u64,
    /// Ambiguous exchanges rejected (prediction mode).
    pub swaps_rejected: u64,
    /// Tool markers relabelled by prediction (their device identity was swapped).
    pub identity_swaps: u64,
    /// Frames not delivered because the consumer's channel was full.
    pub overflow: u64,
    /// Frames per second over the last second.
    pub achieved_hz: f64,
    pub baud: u32,
    pub connected: bool,
    /// Whether data comes as `TX` (the BX fallback).
    pub text_mode: bool,
}

/// A connected tracker; frames arrive on [`Tracker::frames`]; [`Tracker::stop`] sends `TSTOP`
/// and waits for the reader thread.
pub type Tracker = ReaderHandle<TrackerStats>;

/// What the handshake learnt.
struct Session {
    baud: u32,
    rate_hz: Option<f64>,
    labels: Option<Vec<String>>,
}

impl ReaderHandle<TrackerStats> {
    /// Opens `path`, runs the connection sequence and starts streaming on a reader thread.
    pub fn connect(path: &str, cfg: &DriverConfig) -> Result<Tracker, NdiError> {
        let (mut link, session) = open_and_handshake(path, cfg)?;
        let rate_hz = cfg.frame_rate_hz.or(session.rate_hz).unwrap_or(60.0);
        let labels = cfg.labels.clone().or(session.labels);
        let mut asm = Assembler::new(labels, rate_hz, cfg.to_metres, cfg.label_mode);
        let mut data = TrackingData::with_capacity(8, 2 * super::labelling::MAX_LABELS);
        // The first data reply fixes the labels, so the caller knows them before streaming.
        let (text_mode, first) = first_frame(&mut link, cfg, &mut asm, &mut data)?;
        let labels = asm.labels().ok_or(NdiError::Unexpected {
            command: "BX".into(),
            reply: "no markers".into(),
        })?;
        let (tx, rx) = crossbeam_channel::bounded(cfg.channel_capacity.max(1));
        let shared = Shared::new(TrackerStats {
            baud: session.baud,
            connected: true,
            text_mode,
            ..Default::default()
        });
        let mut reader = Reader {
            link: Some(link),
            path: path.to_string(),
            cfg: cfg.clone(),
            asm,
            data,
            tx,
            shared: shared.clone(),
            text_mode,
            stats: TrackerStats {
                baud: session.baud,
                connected: true,
                text_mode,
                ..Default::default()
            },
            host_frame: 0,
            sent: VecDeque::with_capacity(cfg.in_flight.max(1)),
            window: (Instant::now(), 0),
            req_args: format!(
                "{:04X}",
                if text_mode {
                    cfg.options & super::tx::SUPPORTED
                } else {
                    cfg.options
                }
            ),
            prior: DecoderCounts::default(),
        };
        if let Some(f) = first {
            reader.publish(f);
        }
        let thread = std::thread::Builder::new()
            .name("ndi-reader".into())
            .spawn(move || reader.run())
            .map_err(NdiError::Io)?;
        Ok(Tracker::new(shared, rx, labels, rate_hz, thread))
    }
}

fn open_port(path: &str, cfg: &DriverConfig) -> Result<Box<dyn SerialPort>, NdiError> {
    serialport::new(path, 9600)
        .timeout(cfg.read_timeout)
        .open()
        .map_err(|source| NdiError::Open {
            path: path.to_string(),
            source,
        })
}

fn open_and_handshake(path: &str, cfg: &DriverConfig) -> Result<(Link, Session), NdiError> {
    let mut link = Link::new(open_port(path, cfg)?);
    let session = handshake(&mut link, cfg)?;
    Ok((link, session))
}

/// Resets the device and waits for `RESET` at 9600 baud, then `INIT`.
fn reset_and_init(link: &mut Link, cfg: &DriverConfig) -> Result<(), NdiError> {
    link.port
        .set_baud_rate(9600)
        .map_err(|source| NdiError::HostBaud { baud: 9600, source })?;
    link.flush_input();
    cfg.reset
        .run(link.port.as_mut())
        .map_err(NdiError::from_io)?;
    let deadline = Instant::now() + cfg.reset_timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match link.answer("BREAK", left) {
            Ok(Answer::Reset) => break,
            Ok(_) => continue,
            Err(NdiError::Timeout { .. }) => {
                return Err(NdiError::NoReset {
                    after: cfg.reset_timeout,
                });
            }
            Err(e) => return Err(e),
        }
    }
    std::thread::sleep(Duration::from_millis(20));
    link.expect_okay("INIT", "", cfg.command_timeout)
}

fn handshake(link: &mut Link, cfg: &DriverConfig) -> Result<Session, NdiError> {
    link.flush_input();
    // INIT first; a device left at another baud rate (or hung) gets a reset.
    let init = link.expect_okay("INIT", "", cfg.init_timeout);
    if let Err(e) = init {
        if matches!(e, NdiError::Disconnected { .. } | NdiError::Io(_)) {
            return Err(e);
        }
        reset_and_init(link, cfg)?;
    }
    let mut baud = 9600;
    for &want in &cfg.bauds {
        if want == baud {
            break;
        }
        let Some(digit) = (b"0123456A7".iter().copied()).find(|&d| comm_baud(d) == Some(want))
        else {
            continue;
        };
        let args = format!("{}0000", digit as char);
        match link.exchange("COMM", &args, cfg.command_timeout) {
            Ok(Answer::Okay) => {}
            Ok(_) | Err(NdiError::Device { .. }) => continue,
            Err(e) => return Err(e),
        }
        std::thread::sleep(cfg.comm_settle);
        let switched = link.port.set_baud_rate(want).is_ok();
        link.flush_input();
        if switched
            && matches!(
                link.exchange("VER", "4", cfg.command_timeout),
                Ok(Answer::Text(_))
            )
        {
            baud = want;
            break;
        }
        // This rate does not work here: back to 9600 by a reset, then try the next one.
        reset_and_init(link, cfg)?;
    }
    if baud == 9600 && !cfg.bauds.contains(&9600) {
        return Err(NdiError::NoBaud {
            tried: cfg.bauds.clone(),
        });
    }
    let mut session = Session {
        baud,
        rate_hz: None,
        labels: None,
    };
    if let Ok(Answer::Text(ver)) = link.exchange("VER", "4", cfg.command_timeout) {
        for line in ver.lines() {
            if let Some(v) = line.strip_prefix("Frame Frequency:") {
                session.rate_hz = v
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|r| r.is_finite() && *r > 0.0);
            }
            if let Some(v) = line.strip_prefix("Labels:") {
                let l: Vec<String> = v
                    .split(',')
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty())
                    .collect();
                session.labels = (!l.is_empty()).then_some(l);
            }
        }
    }
    for (which, enable) in [("02", false), ("03", true)] {
        let Answer::Text(list) = link.exchange("PHSR", which, cfg.command_timeout)? else {
            continue;
        };
        for h in handles_of(&list) {
            if enable {
                link.expect_okay("PENA", &format!("{h:02X}D"), cfg.command_timeout)?;
            } else {
                link.expect_okay("PINIT", &format!("{h:02X}"), cfg.command_timeout)?;
            }
        }
    }
    link.expect_okay("TSTART", "", cfg.command_timeout)?;
    Ok(session)
}

/// Handles listed in a `PHSR` reply (count, then 2 hex handle + 3 hex status each).
fn handles_of(list: &str) -> impl Iterator<Item = u8> + '_ {
    let n = list
        .get(..2)
        .and_then(|s| u8::from_str_radix(s, 16).ok())
        .unwrap_or(0);
    (0..usize::from(n)).filter_map(move |i| {
        list.get(2 + 5 * i..4 + 5 * i)
            .and_then(|h| u8::from_str_radix(h, 16).ok())
    })
}

/// Requests data once: `BX`, or `TX` when the device does not know `BX`.
fn first_frame(
    link: &mut Link,
    cfg: &DriverConfig,
    asm: &mut Assembler,
    data: &mut TrackingData,
) -> Result<(bool, Option<MarkerFrame>), NdiError> {
    let opts = format!("{:04X}", cfg.options);
    for text_mode in [false, true] {
        let (name, opt) = if text_mode {
            ("TX", cfg.options & super::tx::SUPPORTED)
        } else {
            ("BX", cfg.options)
        };
        let args = if text_mode {
            format!("{opt:04X}")
        } else {
            opts.clone()
        };
        link.send(name, &args)?;
        let deadline = Instant::now() + cfg.command_timeout * 3;
        loop {
            if Instant::now() > deadline {
                return Err(NdiError::Timeout {
                    command: format!("{name}:{args}"),
                    after: cfg.command_timeout * 3,
                });
            }
            let parsed = match link.dec.next_reply() {
                None => {
                    link.fill()?;
                    continue;
                }
                Some(Decoded::Binary(body)) if !text_mode => data.parse_bx(opt, body).is_ok(),
                Some(Decoded::Ascii(AsciiReply::Text(t))) if text_mode => {
                    data.parse_tx(opt, t).is_ok()
                }
                Some(Decoded::Ascii(AsciiReply::Error(0x01))) if !text_mode => break,
                Some(Decoded::Ascii(AsciiReply::Error(code))) => {
                    return Err(NdiError::Device {
                        command: format!("{name}:{args}"),
                        code,
                    });
                }
                Some(_) => false,
            };
            if parsed {
                return Ok((text_mode, asm.assemble(data, 0).0));
            }
            link.send(name, &args)?;
        }
    }
    Err(NdiError::Unexpected {
        command: "BX/TX".into(),
        reply: "no data".into(),
    })
}

struct Reader {
    link: Option<Link>,
    path: String,
    cfg: DriverConfig,
    asm: Assembler,
    data: TrackingData,
    tx: Sender<MarkerFrame>,
    shared: Arc<Shared<TrackerStats>>,
    text_mode: bool,
    stats: TrackerStats,
    host_frame: u64,
    sent: VecDeque<Instant>,
    window: (Instant, u64),
    /// Option bits of the data requests, as 4 hex digits.
    req_args: String,
    /// Decoder counts of the links already closed.
    prior: DecoderCounts,
}

impl Reader {
    fn run(&mut self) {
        let mut backoff = Backoff::new(self.cfg.backoff_min, self.cfg.backoff_max);
        while !self.shared.stopping() {
            match self.stream() {
                Ok(()) => break,
                Err(_) if !self.cfg.reconnect => break,
                Err(_) => {}
            }
            self.close_link();
            self.stats.connected = false;
            self.stats.achieved_hz = 0.0;
            self.share();
            let lost_at = Instant::now();
            // Reconnect with exponential back-off.
            loop {
                if !backoff.wait(&self.shared.stop) {
                    return;
                }
                match open_and_handshake(&self.path, &self.cfg) {
                    Ok((link, session)) => {
                        self.link = Some(link);
                        self.stats.reconnects += 1;
                        self.stats.connected = true;
                        self.stats.baud = session.baud;
                        // The device counts from anew: its frames continue after the time
                        // the link was down, as a gap.
                        self.asm.restart_clock(lost_at.elapsed());
                        self.sent.clear();
                        backoff.succeeded();
                        break;
                    }
                    Err(_) => backoff.failed(),
                }
            }
        }
        self.stop_tracking();
        self.stats.connected = false;
        self.share();
    }

    fn stop_tracking(&mut self) {
        if let Some(link) = &mut self.link
            && link.send("TSTOP", "").is_ok()
        {
            // Drain the replies still in flight until TSTOP's OKAY.
            let deadline = Instant::now() + self.cfg.command_timeout;
            while Instant::now() < deadline {
                if let Ok(Answer::Okay) = link.answer("TSTOP", self.cfg.command_timeout) {
                    break;
                }
            }
        }
    }

    fn request(&mut self) -> Result<(), NdiError> {
        let link = self.link.as_mut().ok_or(NdiError::Disconnected {
            reason: "no link".into(),
        })?;
        let name = if self.text_mode { "TX" } else { "BX" };
        link.send(name, &self.req_args)?;
        self.sent.push_back(Instant::now());
        Ok(())
    }

    /// Streams until stopped (`Ok`) or the device is gone (`Err`).
    fn stream(&mut self) -> Result<(), NdiError> {
        let mut timeouts = 0;
        loop {
            if self.shared.stopping() {
                return Ok(());
            }
            while self.sent.len() < self.cfg.in_flight.max(1) {
                self.request()?;
            }
            let link = self.link.as_mut().ok_or(NdiError::Disconnected {
                reason: "no link".into(),
            })?;
            link.fill()?;
            let corrupt_before = link.dec.counts.corrupt;
            let opts = if self.text_mode {
                self.cfg.options & super::tx::SUPPORTED
            } else {
                self.cfg.options
            };
            loop {
                let link = self.link.as_mut().ok_or(NdiError::Disconnected {
                    reason: "no link".into(),
                })?;
                let Some(d) = link.dec.next_reply() else {
                    break;
                };
                let parsed = match d {
                    Decoded::Binary(body) if !self.text_mode => {
                        Some(self.data.parse_bx(opts, body).is_ok())
                    }
                    Decoded::Ascii(AsciiReply::Text(t)) if self.text_mode => {
                        Some(self.data.parse_tx(opts, t).is_ok())
                    }
                    Decoded::Ascii(AsciiReply::Error(_)) => {
                        self.stats.device_errors += 1;
                        None
                    }
                    Decoded::Ascii(AsciiReply::Warning) => {
                        self.stats.warnings += 1;
                        None
                    }
                    Decoded::Ascii(AsciiReply::Reset) => {
                        return Err(NdiError::Disconnected {
                            reason: "device reset".into(),
                        });
                    }
                    _ => Some(false),
                };
                self.sent.pop_front();
                timeouts = 0;
                match parsed {
                    Some(true) => {
                        self.host_frame += 1;
                        let (frame, c) = self.asm.assemble(&self.data, self.host_frame);
                        self.stats.dropped += c.dropped;
                        self.stats.duplicates += u64::from(c.duplicate);
                        self.stats.ghosts += c.labelling.ghosts as u64;
                        self.stats.swaps_rejected += c.labelling.swaps_rejected as u64;
                        self.stats.identity_swaps += c.identity_swaps;
                        if let Some(f) = frame {
                            self.publish(f);
                        }
                    }
                    Some(false) => self.stats.malformed += 1,
                    None => {}
                }
            }
            // A corrupt reply answered (and lost) the oldest request: ask again at once.
            if let Some(link) = &self.link {
                for _ in corrupt_before..link.dec.counts.corrupt {
                    self.sent.pop_front();
                }
            }
            // A request unanswered for too long was lost (cut reply, silence).
            if self
                .sent
                .front()
                .is_some_and(|t| t.elapsed() > self.cfg.command_timeout)
            {
                self.stats.timeouts += 1;
                self.sent.clear();
                timeouts += 1;
                if timeouts >= self.cfg.max_timeouts {
                    return Err(NdiError::Timeout {
                        command: "BX".into(),
                        after: self.cfg.command_timeout * timeouts,
                    });
                }
            }
            self.share();
        }
    }

    fn publish(&mut self, f: MarkerFrame) {
        self.stats.frames += 1;
        match self.tx.try_send(f) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.stats.overflow += 1,
            Err(TrySendError::Disconnected(_)) => {}
        }
        let (t0, n0) = self.window;
        let dt = t0.elapsed().as_secs_f64();
        if dt >= 1.0 {
            self.stats.achieved_hz = (self.stats.frames - n0) as f64 / dt;
            self.window = (Instant::now(), self.stats.frames);
        }
    }

    fn close_link(&mut self) {
        if let Some(link) = self.link.take() {
            let c = link.dec.counts;
            self.prior.corrupt += c.corrupt;
            self.prior.resyncs += c.resyncs;
            self.prior.skipped_bytes += c.skipped_bytes;
        }
    }

    fn share(&mut self) {
        let c = self.link.as_ref().map(|l| l.dec.counts).unwrap_or_default();
        self.stats.corrupt = self.prior.corrupt + c.corrupt;
        self.stats.resyncs = self.prior.resyncs + c.resyncs;
        self.stats.skipped_bytes = self.prior.skipped_bytes + c.skipped_bytes;
        self.shared.publish(&self.stats);
    }
}
