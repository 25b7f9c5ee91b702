//! Where live frames come from: the built-in emulated tracker (the synthetic subject streamed
//! over a pseudo-terminal) read by the real serial driver, a real device, a Qualisys QTM or
//! OptiTrack Motive (NatNet) server on the network, a recording replayed at its own rate, or
//! the synthetic subject fed directly (no serial link). Each source runs its own thread and
//! delivers [`Arrival`]s, stamped the moment the driver hands the frame over.

use bip_capture::MarkerFrame;
use bip_capture::files::{FileError, Pace, ReadOptions, Replay};
use bip_capture::natnet::{NatNetConfig, NatNetError};
use bip_capture::ndi::emulator::{Delivery, EmulatorError, IterFeed};
use bip_capture::ndi::{DriverConfig, Emulator, EmulatorConfig, EmulatorHandle, NdiError, Tracker};
use bip_capture::net::NetSource;
use bip_capture::qtm::{QtmConfig, QtmError};
use bip_capture::synthetic::{Subject, SubjectConfig, SyntheticError};
use bip_model::Model;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A frame and when it reached the app.
pub struct Arrival {
    pub frame: MarkerFrame,
    pub at: Instant,
}

/// Which source to open.
#[derive(Clone, Debug)]
pub enum SourceSpec {
    /// The synthetic subject streamed by the device emulator over a pty, read by the driver.
    Emulated(SubjectConfig),
    /// An NDI tracker on a serial port.
    Device { port: String },
    /// The synthetic walking subject, paced in real time, handed over without a serial link.
    Synthetic(SubjectConfig),
    /// Qualisys QTM's real-time server, `HOST[:PORT]`.
    Qtm { addr: String },
    /// OptiTrack Motive's NatNet server (unicast), `HOST[:PORT]`.
    NatNet { addr: String },
    /// A recording (C3D, TRC, CSV) streamed at `speed` times its own rate.
    Replay { path: PathBuf, speed: f64 },
}

/// Errors opening a source.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("synthetic subject: {0}")]
    Synthetic(#[from] SyntheticError),
    #[error("device emulator: {0}")]
    Emulator(#[from] EmulatorError),
    #[error("tracker: {0}")]
    Tracker(#[from] NdiError),
    #[error("QTM: {0}")]
    Qtm(#[from] QtmError),
    #[error("NatNet: {0}")]
    NatNet(#[from] NatNetError),
    #[error("replay: {0}")]
    Replay(#[from] FileError),
    #[error("replay speed must be a positive number, got {0}")]
    ReplaySpeed(f64),
    #[error("could not start the source thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// Counters a source keeps for display.
#[derive(Default)]
pub struct SourceCounters {
    pub connected: AtomicBool,
    pub frames: AtomicU64,
    /// Frames the app could not take (its queue was full).
    pub dropped: AtomicU64,
    /// Frames lost before the app: device frame-number gaps, driver channel overflow.
    pub device_dropped: AtomicU64,
    pub corrupt: AtomicU64,
}

impl SourceCounters {
    /// Frames lost anywhere between the device and the solver.
    pub fn lost(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed) + self.device_dropped.load(Ordering::Relaxed)
    }
}

/// A running source.
pub struct Source {
    pub name: String,
    pub rate_hz: f64,
    pub rx: Receiver<Arrival>,
    pub counters: Arc<SourceCounters>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// The built-in device, when emulated (stopped after the driver).
    emulator: Option<EmulatorHandle>,
}

/// Frames buffered between the source and the solver (a second at 600 Hz).
const QUEUE: usize = 600;

impl Source {
    pub fn open(spec: SourceSpec, model: Arc<Model>) -> Result<Source, SourceError> {
        match spec {
            SourceSpec::Emulated(cfg) => {
                let subject = Subject::new(model, cfg)?;
                let (labels, rate_hz) = (subject.labels(), subject.rate_hz());
                let mut emu =
                    EmulatorConfig::new(Box::new(IterFeed::new(labels.clone(), rate_hz, subject)));
                // A pty has no line timing; the device's frame clock still paces the frames.
                emu.pace_bytes = false;
                emu.device.delivery = Delivery::Buffered(4096);
                let (path, handle) = Emulator::spawn_pty(emu)?;
                let driver = DriverConfig {
                    reset: handle.reset_op(),
                    labels: Some(labels.to_vec()),
                    frame_rate_hz: Some(rate_hz),
                    ..DriverConfig::default()
                };
                let tracker = Tracker::connect(&path.to_string_lossy(), &driver)?;
                let name = format!("built-in emulated NDI tracker on {}", path.display());
                let mut source = Source::from_driver(name, tracker)?;
                source.emulator = Some(handle);
                Ok(source)
            }
            SourceSpec::Device { port } => {
                let tracker = Tracker::connect(&port, &DriverConfig::default())?;
                Source::from_driver(format!("NDI tracker on {port}"), tracker)
            }
            SourceSpec::Qtm { addr } => {
                let src = bip_capture::qtm::connect(&addr, &QtmConfig::default())?;
                Source::from_driver(format!("QTM: {}", src.stats().server), src)
            }
            SourceSpec::NatNet { addr } => {
                let src = bip_capture::natnet::connect(&addr, &NatNetConfig::default())?;
                Source::from_driver(format!("NatNet: {}", src.stats().server), src)
            }
            SourceSpec::Replay { path, speed } => {
                if !(speed.is_finite() && speed > 0.0) {
                    return Err(SourceError::ReplaySpeed(speed));
                }
                let mut rec = bip_capture::files::read(&path, &ReadOptions::default())?;
                let rate_hz = rec.rate_hz * speed;
                rec.rate_hz = rate_hz;
                let replay = Replay::new(rec, Pace::OwnRate);
                Source::spawn(
                    format!("replay of {} at {speed}x", path.display()),
                    rate_hz,
                    move |tx, s, c| forward_replay(replay, tx, s, c),
                )
            }
            SourceSpec::Synthetic(cfg) => {
                let subject = Subject::new(model, cfg)?;
                let rate_hz = subject.rate_hz();
                Source::spawn(
                    "synthetic subject (direct)".into(),
                    rate_hz,
                    move |tx, s, c| pace_subject(subject, tx, s, c),
                )
            }
        }
    }

    /// A source reading a connected driver: a thread stamps each frame as the driver hands it
    /// over and keeps the driver's counters.
    fn from_driver(name: String, driver: impl Driver) -> Result<Source, SourceError> {
        let rate_hz = driver.rate_hz();
        Source::spawn(name, rate_hz, move |tx, s, c| forward(driver, tx, s, c))
    }

    /// A source whose frames `produce` sends from its own thread until told to stop.
    fn spawn(
        name: String,
        rate_hz: f64,
        produce: impl FnOnce(Sender<Arrival>, &AtomicBool, &SourceCounters) + Send + 'static,
    ) -> Result<Source, SourceError> {
        let (tx, rx) = bounded(QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(SourceCounters::default());
        let (s, c) = (stop.clone(), counters.clone());
        let thread = std::thread::Builder::new()
            .name(format!("source: {name}"))
            .spawn(move || produce(tx, &s, &c))?;
        Ok(Source {
            name,
            rate_hz,
            rx,
            counters,
            stop,
            thread: Some(thread),
            emulator: None,
        })
    }
}

impl Drop for Source {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(e) = self.emulator.take() {
            let _ = e.stop();
        }
    }
}

/// What a source reads from a driver's counters.
struct DriverCounts {
    connected: bool,
    frames: u64,
    corrupt: u64,
    /// Frames lost before the app (frame-number gaps, channel overflow).
    lost: u64,
}

/// A driver with a reader thread of its own (the NDI tracker, the network clients).
trait Driver: Send + 'static {
    fn frames(&self) -> &Receiver<MarkerFrame>;
    fn rate_hz(&self) -> f64;
    fn counts(&self) -> DriverCounts;
    /// Stops the driver; its final counts.
    fn finish(self) -> DriverCounts;
}

impl Driver for Tracker {
    fn frames(&self) -> &Receiver<MarkerFrame> {
        Tracker::frames(self)
    }
    fn rate_hz(&self) -> f64 {
        Tracker::rate_hz(self)
    }
    fn counts(&self) -> DriverCounts {
        tracker_counts(self.stats())
    }
    fn finish(self) -> DriverCounts {
        tracker_counts(self.stop())
    }
}

fn tracker_counts(s: bip_capture::ndi::TrackerStats) -> DriverCounts {
    DriverCounts {
        connected: s.connected,
        frames: s.frames,
        corrupt: s.corrupt + s.malformed,
        lost: s.dropped + s.overflow,
    }
}

impl Driver for NetSource {
    fn frames(&self) -> &Receiver<MarkerFrame> {
        NetSource::frames(self)
    }
    fn rate_hz(&self) -> f64 {
        NetSource::rate_hz(self)
    }
    fn counts(&self) -> DriverCounts {
        net_counts(&self.stats())
    }
    fn finish(self) -> DriverCounts {
        net_counts(&self.stop())
    }
}

fn net_counts(s: &bip_capture::net::NetStats) -> DriverCounts {
    DriverCounts {
        connected: s.connected,
        frames: s.frames,
        corrupt: s.malformed,
        lost: s.dropped + s.overflow,
    }
}

fn forward(driver: impl Driver, tx: Sender<Arrival>, stop: &AtomicBool, counters: &SourceCounters) {
    let frames = driver.frames().clone();
    let mut last_stats = Instant::now();
    let mut waiter = super::wait::Waiter::new(driver.rate_hz());
    while !stop.load(Ordering::Relaxed) {
        match waiter.next(&frames, Duration::from_millis(50)) {
            Ok(frame) => {
                let at = Instant::now();
                if tx.try_send(Arrival { frame, at }).is_err() {
                    counters.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if last_stats.elapsed() > Duration::from_millis(100) {
            last_stats = Instant::now();
            let c = driver.counts();
            counters.connected.store(c.connected, Ordering::Relaxed);
            counters.frames.store(c.frames, Ordering::Relaxed);
            counters.corrupt.store(c.corrupt, Ordering::Relaxed);
            counters.device_dropped.store(c.lost, Ordering::Relaxed);
        }
    }
    let c = driver.finish();
    counters.frames.store(c.frames, Ordering::Relaxed);
    counters.connected.store(false, Ordering::Relaxed);
}

/// Hands a recording's frames over as their time comes (the replay paces itself).
fn forward_replay(
    replay: Replay,
    tx: Sender<Arrival>,
    stop: &AtomicBool,
    counters: &SourceCounters,
) {
    counters.connected.store(true, Ordering::Relaxed);
    for frame in replay {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        counters.frames.fetch_add(1, Ordering::Relaxed);
        if tx
            .try_send(Arrival {
                frame,
                at: Instant::now(),
            })
            .is_err()
        {
            counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
    counters.connected.store(false, Ordering::Relaxed);
}

/// Sends the subject's frames at their real-time pace (bursts of whatever is due, every ms).
fn pace_subject(
    mut subject: Subject,
    tx: Sender<Arrival>,
    stop: &AtomicBool,
    counters: &SourceCounters,
) {
    counters.connected.store(true, Ordering::Relaxed);
    let start = Instant::now();
    let rate = subject.rate_hz();
    let mut next = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let due = (start.elapsed().as_secs_f64() * rate) as u64;
        while next <= due {
            let frame = subject.frame(next);
            next += 1;
            counters.frames.fetch_add(1, Ordering::Relaxed);
            if tx
                .try_send(Arrival {
                    frame,
                    at: Instant::now(),
                })
                .is_err()
            {
                counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}
