//! Where live frames come from: the built-in emulated tracker (the synthetic subject streamed
//! over a pseudo-terminal) read by the real serial driver, a real device, or the synthetic
//! subject fed directly (no serial link). Each source runs its own thread and delivers
//! [`Arrival`]s, stamped the moment the driver hands the frame over.

use bip_capture::MarkerFrame;
use bip_capture::ndi::emulator::{Delivery, EmulatorError, IterFeed};
use bip_capture::ndi::{DriverConfig, Emulator, EmulatorConfig, EmulatorHandle, NdiError, Tracker};
use bip_capture::synthetic::{Subject, SubjectConfig, SyntheticError};
use bip_model::Model;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded};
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
                let mut source = Source::from_tracker(name, tracker)?;
                source.emulator = Some(handle);
                Ok(source)
            }
            SourceSpec::Device { port } => {
                let tracker = Tracker::connect(&port, &DriverConfig::default())?;
                Source::from_tracker(format!("NDI tracker on {port}"), tracker)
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

    /// A source reading a connected tracker: a thread stamps each frame as the driver hands it
    /// over and keeps the driver's counters.
    fn from_tracker(name: String, tracker: Tracker) -> Result<Source, SourceError> {
        let rate_hz = tracker.rate_hz();
        Source::spawn(name, rate_hz, move |tx, s, c| {
            forward_tracker(tracker, tx, s, c)
        })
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

fn forward_tracker(
    tracker: Tracker,
    tx: Sender<Arrival>,
    stop: &AtomicBool,
    counters: &SourceCounters,
) {
    let frames = tracker.frames().clone();
    let mut last_stats = Instant::now();
    let mut waiter = super::wait::Waiter::new(tracker.rate_hz());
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
            let s = tracker.stats();
            counters.connected.store(s.connected, Ordering::Relaxed);
            counters.frames.store(s.frames, Ordering::Relaxed);
            counters
                .corrupt
                .store(s.corrupt + s.malformed, Ordering::Relaxed);
            counters
                .device_dropped
                .store(s.dropped + s.overflow, Ordering::Relaxed);
        }
    }
    let s = tracker.stop();
    counters.frames.store(s.frames, Ordering::Relaxed);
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
