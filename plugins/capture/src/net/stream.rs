//! The reader thread every network source runs: it polls a protocol [`Session`] for frames,
//! hands them over on a bounded channel (never blocking: a full channel counts an overflow),
//! keeps the frame clock and the counters, and when the session fails (the server went away,
//! stalled, or broke the framing) reconnects with exponential back-off. Errors are kept as one
//! line each, for the HUD.

use super::reader::{Backoff, LinkClock, ReaderHandle, Shared};
use crate::{FrameFlags, MarkerFrame};
use crossbeam_channel::{Sender, TrySendError};
use nalgebra::Point3;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// One frame as a session decoded it, before the clock and the labels are applied.
pub struct Sample {
    /// The server's frame number.
    pub frame_no: u32,
    /// The server's time of the frame (s), if it sends one.
    pub time_s: Option<f64>,
    /// One slot per label of the stream, in model units.
    pub markers: Vec<Option<Point3<f64>>>,
    pub flags: FrameFlags,
}

/// A connected protocol session.
pub trait Session: Send + 'static {
    type Error: std::error::Error + From<std::io::Error> + Send + 'static;
    /// Waits (about the session's read timeout at most) for the next frame: `Ok(None)` when
    /// none came or a packet was not a frame; `Err` when the link is lost.
    fn poll(&mut self, stats: &mut NetStats) -> Result<Option<Sample>, Self::Error>;
    /// Tells the server the client leaves (best effort).
    fn close(&mut self);
}

/// A session just opened, and what its handshake learnt.
pub struct Connected<S> {
    pub session: S,
    pub labels: Arc<[String]>,
    pub rate_hz: f64,
    /// Server and protocol, for display (e.g. `QTM 2024.2, RT protocol 1.25`).
    pub server: String,
}

/// Opens a new session (the first, and each reconnection).
pub type Connector<S> =
    Box<dyn FnMut() -> Result<Connected<S>, <S as Session>::Error> + Send + 'static>;

/// Reconnection and hand-over settings.
#[derive(Clone, Debug)]
pub struct StreamConfig {
    pub reconnect: bool,
    pub backoff_min: Duration,
    pub backoff_max: Duration,
    pub channel_capacity: usize,
}

impl Default for StreamConfig {
    fn default() -> Self {
        StreamConfig {
            reconnect: true,
            backoff_min: Duration::from_millis(100),
            backoff_max: Duration::from_secs(2),
            channel_capacity: 4096,
        }
    }
}

/// Streaming statistics (a snapshot, refreshed every few tens of milliseconds).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct NetStats {
    pub frames: u64,
    /// Frames missing from the server's frame-number sequence.
    pub dropped: u64,
    pub duplicates: u64,
    /// Packets that did not parse (the link kept).
    pub malformed: u64,
    /// Error packets or messages from the server.
    pub server_errors: u64,
    /// Events from the server (QTM: capture started, stopped, ...).
    pub events: u64,
    /// Times the server said the stream ended (QTM "no more data").
    pub no_more_data: u64,
    /// Links given up because the server fell silent.
    pub timeouts: u64,
    pub reconnects: u64,
    /// Frames not delivered because the consumer's channel was full.
    pub overflow: u64,
    /// Frames per second over the last second.
    pub achieved_hz: f64,
    pub connected: bool,
    /// Server and protocol version of the current (or last) session.
    pub server: String,
    pub last_error: Option<String>,
    pub last_event: Option<String>,
}

/// A network source streaming on its own thread; frames arrive on [`NetSource::frames`].
pub type NetSource = ReaderHandle<NetStats>;

/// How often the shared statistics are refreshed (they hold strings: not on every frame).
const SHARE_EVERY: Duration = Duration::from_millis(25);

impl ReaderHandle<NetStats> {
    /// Opens the first session with `connect` (its error is returned) and starts the reader.
    pub(crate) fn start<S: Session>(
        name: &str,
        mut connect: Connector<S>,
        cfg: &StreamConfig,
    ) -> Result<NetSource, S::Error> {
        let first = connect()?;
        let (tx, rx) = crossbeam_channel::bounded(cfg.channel_capacity.max(1));
        let stats = NetStats {
            connected: true,
            server: first.server.clone(),
            ..Default::default()
        };
        let shared = Shared::new(stats.clone());
        let (labels, rate_hz) = (first.labels.clone(), first.rate_hz);
        let mut reader = Reader {
            session: Some(first.session),
            connect,
            cfg: cfg.clone(),
            labels: labels.clone(),
            rate_hz,
            tx,
            shared: shared.clone(),
            stats,
            clock: LinkClock::default(),
            host_frame: 0,
            origin: None,
            last_time: 0.0,
            window: (Instant::now(), 0),
            shared_at: Instant::now(),
        };
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || reader.run())?;
        Ok(NetSource::new(shared, rx, labels, rate_hz, thread))
    }
}

struct Reader<S: Session> {
    session: Option<S>,
    connect: Connector<S>,
    cfg: StreamConfig,
    labels: Arc<[String]>,
    rate_hz: f64,
    tx: Sender<MarkerFrame>,
    shared: Arc<Shared<NetStats>>,
    stats: NetStats,
    clock: LinkClock,
    host_frame: u64,
    /// Server time of the stream's time zero.
    origin: Option<f64>,
    last_time: f64,
    window: (Instant, u64),
    shared_at: Instant,
}

impl<S: Session> Reader<S> {
    fn run(&mut self) {
        let mut backoff = Backoff::new(self.cfg.backoff_min, self.cfg.backoff_max);
        let mut lost_at = Instant::now();
        while !self.shared.stopping() {
            if let Some(session) = self.session.as_mut() {
                match session.poll(&mut self.stats) {
                    Ok(Some(sample)) => self.publish(sample),
                    Ok(None) => {}
                    Err(e) => {
                        session.close();
                        self.session = None;
                        lost_at = Instant::now();
                        self.stats.connected = false;
                        self.stats.achieved_hz = 0.0;
                        self.stats.last_error = Some(e.to_string());
                        self.share();
                        if !self.cfg.reconnect {
                            break;
                        }
                    }
                }
            } else {
                if !backoff.wait(&self.shared.stop) {
                    break;
                }
                match (self.connect)() {
                    Ok(c) if c.labels == self.labels => {
                        self.session = Some(c.session);
                        self.stats.server = c.server;
                        self.stats.reconnects += 1;
                        self.stats.connected = true;
                        self.clock.reconnected(lost_at.elapsed(), self.rate_hz);
                        backoff.succeeded();
                    }
                    Ok(mut c) => {
                        c.session.close();
                        self.stats.last_error = Some(format!(
                            "the server now streams {} labels ({}), not the {} this stream started with; waiting for them",
                            c.labels.len(),
                            c.labels.join(", "),
                            self.labels.len()
                        ));
                        backoff.failed();
                    }
                    Err(e) => {
                        self.stats.last_error = Some(e.to_string());
                        backoff.failed();
                    }
                }
                self.share();
            }
            if self.shared_at.elapsed() >= SHARE_EVERY {
                self.share();
            }
        }
        if let Some(s) = self.session.as_mut() {
            s.close();
        }
        self.stats.connected = false;
        self.share();
    }

    fn publish(&mut self, s: Sample) {
        self.host_frame += 1;
        let Some((frame_no, dropped)) = self.clock.tick(Some(s.frame_no), self.host_frame) else {
            self.stats.duplicates += 1;
            return;
        };
        self.stats.dropped += dropped;
        let step = 1.0 / self.rate_hz;
        let time = match s.time_s.filter(|t| t.is_finite()) {
            Some(t) => {
                let origin = *self.origin.get_or_insert(t);
                if t - origin < self.last_time {
                    // The server's clock restarted (a new session): continue from here.
                    self.origin = Some(t - self.last_time - step * (1 + dropped) as f64);
                }
                t - self.origin.unwrap_or(t)
            }
            None => frame_no as f64 * step,
        };
        self.last_time = time;
        let mut frame = MarkerFrame {
            time,
            frame_no,
            markers: s.markers,
            labels: self.labels.clone(),
            flags: s.flags,
        };
        if dropped > 0 {
            frame.flags.insert(FrameFlags::AFTER_GAP);
        }
        frame.sanitize();
        self.stats.frames += 1;
        match self.tx.try_send(frame) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => self.stats.overflow += 1,
        }
        let (t0, n0) = self.window;
        let dt = t0.elapsed().as_secs_f64();
        if dt >= 1.0 {
            self.stats.achieved_hz = (self.stats.frames - n0) as f64 / dt;
            self.window = (Instant::now(), self.stats.frames);
        }
    }

    fn share(&mut self) {
        self.shared_at = Instant::now();
        self.shared.publish(&self.stats);
    }
}
