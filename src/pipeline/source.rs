//! Where live frames come from: the built-in emulated tracker (the synthetic subject streamed
//! over a pseudo-terminal) read by the real serial driver, a real device, a Qualisys QTM or
//! OptiTrack Motive (NatNet) server on the network, a recording replayed at its own rate, or
//! the synthetic subject fed directly (no serial link). Each source runs its own thread and
//! delivers [`Arrival`]s, stamped the moment the driver hands the frame over. Every source's
//! frames then pass through one stage ([`FrameOptions`]): the markers' names, labelling by
//! prediction, the camera-to-lab transform.

use super::lab::LabTransform;
use bip_capture::files::{FileError, Pace, ReadOptions, Replay};
use bip_capture::natnet::{NatNetConfig, NatNetError};
use bip_capture::ndi::TrackerStats;
use bip_capture::ndi::emulator::{Delivery, EmulatorError, IterFeed};
use bip_capture::ndi::labelling::Tracks;
use bip_capture::ndi::{
    DriverConfig, Emulator, EmulatorConfig, EmulatorHandle, LabelMode, NdiError, ResetOp, Tracker,
};
use bip_capture::net::{NetSource, NetStats, ReaderHandle};
use bip_capture::qtm::{QtmConfig, QtmError, Stream3d};
use bip_capture::synthetic::{Subject, SubjectConfig, SyntheticError};
use bip_capture::{FrameFlags, MarkerFrame};
use bip_model::Model;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded};
use nalgebra::Point3;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A frame and when it reached the app.
pub struct Arrival {
    pub frame: MarkerFrame,
    pub at: Instant,
}

/// Which source to open, and what is done to every frame it delivers.
#[derive(Clone, Debug)]
pub struct SourceSpec {
    pub input: Input,
    pub frames: FrameOptions,
    /// A calibrated subject's body dimensions (`--subject`), held fixed by the live solver.
    pub subject_dims: Option<[f64; 4]>,
}

impl From<Input> for SourceSpec {
    fn from(input: Input) -> Self {
        SourceSpec {
            input,
            frames: FrameOptions::default(),
            subject_dims: None,
        }
    }
}

/// Where frames come from.
#[derive(Clone, Debug)]
pub enum Input {
    /// The synthetic subject streamed by the device emulator over a pty, read by the driver.
    Emulated(SubjectConfig),
    /// An NDI tracker on a serial port.
    Device {
        port: String,
        /// Frame rate when the device does not report it (Hz).
        rate_hz: Option<f64>,
        /// Reset by a NUL byte instead of a BREAK (a pty, where a BREAK does not travel).
        nul_reset: bool,
    },
    /// The synthetic walking subject, paced in real time, handed over without a serial link.
    Synthetic(SubjectConfig),
    /// Qualisys QTM's real-time server, `HOST[:PORT]`.
    Qtm { addr: String },
    /// OptiTrack Motive's NatNet server (unicast), `HOST[:PORT]`.
    NatNet { addr: String },
    /// A recording (C3D, TRC, CSV) streamed at `speed` times its own rate.
    Replay { path: PathBuf, speed: f64 },
}

/// What every source does to its frames, whatever the protocol (`--labels`, `--labelling`,
/// `--lab`).
#[derive(Clone, Debug, Default)]
pub struct FrameOptions {
    /// Names of the stream's markers in order, replacing the source's (NDI's `T01`...).
    pub labels: Option<Vec<String>>,
    pub labelling: Labelling,
    /// The camera-to-lab transform, applied to every marker.
    pub lab: Option<LabTransform>,
}

/// How markers get their labels.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Labelling {
    /// The source's labels (NDI: tool-marker identity, strays ignored; QTM: its labelled
    /// trajectories; NatNet: the marker set).
    #[default]
    Source,
    /// Every marker labelled by prediction from the previous frames, within `gate_m`
    /// ([`Tracks`]): NDI's strays and QTM's unlabelled markers are asked for, the other
    /// sources' markers are relabelled as they come.
    Predict { gate_m: f64 },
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
    #[error("{given} labels given for a stream of {stream} markers ({names})")]
    Labels {
        given: usize,
        stream: usize,
        names: String,
    },
    #[error("the labelling gate must be a positive length, got {0} m")]
    Gate(f64),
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
    pub reconnects: AtomicU64,
    /// The driver's last error, one line (a network source's; `None` for the others).
    last_error: Mutex<Option<String>>,
}

impl SourceCounters {
    /// Frames lost anywhere between the device and the solver.
    pub fn lost(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed) + self.device_dropped.load(Ordering::Relaxed)
    }

    /// The source's last error (why it is reconnecting), one line.
    pub fn last_error(&self) -> Option<String> {
        self.last_error
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

/// What a source's link was when last looked at, to say in one line each time it changes: lost
/// (and why), back.
pub struct LinkWatch {
    connected: bool,
    reconnects: u64,
    error: Option<String>,
}

impl Default for LinkWatch {
    /// A source just opened: connected.
    fn default() -> Self {
        LinkWatch {
            connected: true,
            reconnects: 0,
            error: None,
        }
    }
}

impl LinkWatch {
    /// The line to show if the link of source `name` changed since the last call.
    pub fn changed(&mut self, name: &str, c: &SourceCounters) -> Option<String> {
        let connected = c.connected.load(Ordering::Relaxed);
        let reconnects = c.reconnects.load(Ordering::Relaxed);
        let error = c.last_error();
        let why = error
            .as_deref()
            .map_or(String::new(), |e| format!(" ({e})"));
        let line = if reconnects > self.reconnects && connected {
            let lost = if self.connected {
                format!(" lost{why} and")
            } else {
                String::new()
            };
            Some(format!(
                "{name}: link{lost} back (reconnection {reconnects})"
            ))
        } else if self.connected && !connected {
            Some(format!("{name}: link lost{why}; reconnecting"))
        } else if !connected && error != self.error {
            Some(format!("{name}: still reconnecting{why}"))
        } else {
            None
        };
        (self.connected, self.reconnects, self.error) = (connected, reconnects, error);
        line
    }
}

/// A running source.
pub struct Source {
    pub name: String,
    pub rate_hz: f64,
    /// The labels of every frame delivered (after the stage).
    pub labels: Arc<[String]>,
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
        let SourceSpec { input, frames, .. } = spec;
        let predict = match frames.labelling {
            Labelling::Source => None,
            Labelling::Predict { gate_m } if gate_m.is_finite() && gate_m > 0.0 => Some(gate_m),
            Labelling::Predict { gate_m } => return Err(SourceError::Gate(gate_m)),
        };
        let label_mode = predict.map_or(LabelMode::Identity, |gate_m| LabelMode::Prediction {
            gate_m,
        });
        // What the protocol does itself (the NDI driver names and labels markers, QTM streams
        // unlabelled markers); the stage does the rest.
        let by_source = |labels: bool| Handled {
            labels,
            labelling: true,
        };
        let mut emulator = None;
        let (name, producer, handled) = match input {
            Input::Emulated(cfg) => {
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
                    label_mode,
                    ..DriverConfig::default()
                };
                let tracker = Tracker::connect(&path.to_string_lossy(), &driver)?;
                emulator = Some(handle);
                (
                    format!("built-in emulated NDI tracker on {}", path.display()),
                    Producer::Tracker(tracker),
                    by_source(false),
                )
            }
            Input::Device {
                port,
                rate_hz,
                nul_reset,
            } => {
                let driver = DriverConfig {
                    labels: frames.labels.clone(),
                    frame_rate_hz: rate_hz,
                    label_mode,
                    reset: if nul_reset {
                        ResetOp::NulByte
                    } else {
                        DriverConfig::default().reset
                    },
                    ..DriverConfig::default()
                };
                let tracker = Tracker::connect(&port, &driver)?;
                (
                    format!("NDI tracker on {port}"),
                    Producer::Tracker(tracker),
                    by_source(true),
                )
            }
            Input::Qtm { addr } => {
                let cfg = QtmConfig {
                    components: predict
                        .map_or(Stream3d::Labelled, |gate_m| Stream3d::Unlabelled { gate_m }),
                    ..QtmConfig::default()
                };
                let src = bip_capture::qtm::connect(&addr, &cfg)?;
                (
                    format!("QTM: {}", src.stats().server),
                    Producer::Network(src),
                    by_source(false),
                )
            }
            Input::NatNet { addr } => {
                let src = bip_capture::natnet::connect(&addr, &NatNetConfig::default())?;
                (
                    format!("NatNet: {}", src.stats().server),
                    Producer::Network(src),
                    Handled::default(),
                )
            }
            Input::Replay { path, speed } => {
                if !(speed.is_finite() && speed > 0.0) {
                    return Err(SourceError::ReplaySpeed(speed));
                }
                let mut rec = bip_capture::files::read(&path, &ReadOptions::default())?;
                rec.rate_hz *= speed;
                let (labels, rate_hz) = (rec.labels.clone(), rec.rate_hz);
                (
                    format!("replay of {} at {speed}x", path.display()),
                    Producer::Replay {
                        replay: Replay::new(rec, Pace::OwnRate),
                        labels,
                        rate_hz,
                    },
                    Handled::default(),
                )
            }
            Input::Synthetic(cfg) => (
                "synthetic subject (direct)".into(),
                Producer::Subject(Subject::new(model, cfg)?),
                Handled::default(),
            ),
        };
        let stage = Stage::new(&frames, producer.labels(), handled)?;
        let mut source = Source::spawn(name, stage, producer)?;
        source.emulator = emulator;
        Ok(source)
    }

    /// A source whose frames `producer` sends through `stage` from its own thread until told to
    /// stop.
    fn spawn(name: String, stage: Stage, producer: Producer) -> Result<Source, SourceError> {
        let rate_hz = producer.rate_hz();
        let (tx, rx) = bounded(QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(SourceCounters::default());
        let (s, c) = (stop.clone(), counters.clone());
        let labels = stage.labels.clone();
        let mut outlet = Outlet { tx, stage };
        let thread = std::thread::Builder::new()
            .name(format!("source: {name}"))
            .spawn(move || producer.run(&mut outlet, &s, &c))?;
        Ok(Source {
            name,
            rate_hz,
            labels,
            rx,
            counters,
            stop,
            thread: Some(thread),
            emulator: None,
        })
    }

    /// Stops the source; the frames it delivered and nobody took yet stay on the returned
    /// channel.
    pub fn stop(mut self) -> Receiver<Arrival> {
        self.shutdown();
        self.rx.clone()
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(e) = self.emulator.take() {
            let _ = e.stop();
        }
    }
}

impl Drop for Source {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// What a protocol already did to its frames, so the stage does not do it again.
#[derive(Clone, Copy, Default)]
struct Handled {
    labels: bool,
    labelling: bool,
}

/// What a source's thread reads its frames from.
enum Producer {
    /// An NDI tracker (its driver has a reader thread of its own).
    Tracker(Tracker),
    /// A QTM or NatNet client (the same).
    Network(NetSource),
    /// A recording, paced at `rate_hz`.
    Replay {
        replay: Replay,
        labels: Arc<[String]>,
        rate_hz: f64,
    },
    /// The synthetic subject, paced in real time.
    Subject(Subject),
}

impl Producer {
    fn labels(&self) -> Arc<[String]> {
        match self {
            Producer::Tracker(d) => d.labels(),
            Producer::Network(d) => d.labels(),
            Producer::Replay { labels, .. } => labels.clone(),
            Producer::Subject(s) => s.labels(),
        }
    }

    fn rate_hz(&self) -> f64 {
        match self {
            Producer::Tracker(d) => d.rate_hz(),
            Producer::Network(d) => d.rate_hz(),
            Producer::Replay { rate_hz, .. } => *rate_hz,
            Producer::Subject(s) => s.rate_hz(),
        }
    }

    /// Hands the frames over until told to stop (or the producer ends).
    fn run(self, out: &mut Outlet, stop: &AtomicBool, counters: &SourceCounters) {
        match self {
            Producer::Tracker(d) => forward(d, out, stop, counters),
            Producer::Network(d) => forward(d, out, stop, counters),
            Producer::Replay { replay, .. } => forward_replay(replay, out, stop, counters),
            Producer::Subject(s) => pace_subject(s, out, stop, counters),
        }
    }
}

/// The one place every source's frames pass through: new labels, labelling by prediction,
/// the camera-to-lab transform. Its buffers are sized once: a frame allocates nothing here.
struct Stage {
    /// The labels frames leave with.
    labels: Arc<[String]>,
    rename: bool,
    predict: Option<(Tracks, f64)>,
    seen: Vec<Point3<f64>>,
    lab: Option<LabTransform>,
}

impl Stage {
    fn new(
        opts: &FrameOptions,
        stream: Arc<[String]>,
        handled: Handled,
    ) -> Result<Stage, SourceError> {
        let (labels, rename) = match &opts.labels {
            Some(l) if !handled.labels => {
                if l.len() != stream.len() {
                    return Err(SourceError::Labels {
                        given: l.len(),
                        stream: stream.len(),
                        names: stream.join(", "),
                    });
                }
                (l.clone().into(), true)
            }
            _ => (stream, false),
        };
        let predict = match opts.labelling {
            Labelling::Predict { gate_m } if !handled.labelling => {
                Some((Tracks::new(labels.len()), gate_m))
            }
            _ => None,
        };
        Ok(Stage {
            seen: Vec::with_capacity(labels.len()),
            labels,
            rename,
            predict,
            lab: opts.lab.clone(),
        })
    }

    fn apply(&mut self, frame: &mut MarkerFrame) {
        if self.rename {
            frame.labels = self.labels.clone();
        }
        if let Some((tracks, gate_m)) = &mut self.predict {
            self.seen.clear();
            self.seen.extend(frame.markers.iter().flatten());
            frame.markers.iter_mut().for_each(|m| *m = None);
            if tracks
                .label(&self.seen, *gate_m, &mut frame.markers)
                .is_some()
            {
                frame.flags.insert(FrameFlags::RELABELLED);
            }
            tracks.observe(&frame.markers);
        }
        if let Some(lab) = &self.lab {
            for m in frame.markers.iter_mut().flatten() {
                *m = lab.apply(m);
            }
        }
    }
}

/// Where a source's thread sends its frames: through the [`Stage`], stamped, to the solver.
struct Outlet {
    tx: Sender<Arrival>,
    stage: Stage,
}

impl Outlet {
    /// Stamps the frame as it arrives, passes it through the stage and hands it over (a full
    /// queue counts a drop).
    fn send(&mut self, mut frame: MarkerFrame, counters: &SourceCounters) {
        let at = Instant::now();
        self.stage.apply(&mut frame);
        if self.tx.try_send(Arrival { frame, at }).is_err() {
            counters.dropped.fetch_add(1, Ordering::Relaxed);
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
    reconnects: u64,
    last_error: Option<String>,
}

/// The statistics of a driver with a reader thread of its own (the NDI tracker, the network
/// clients), as a source counts them.
trait DriverStats: Clone + Default + Send + 'static {
    fn counts(&self) -> DriverCounts;
}

impl DriverStats for TrackerStats {
    fn counts(&self) -> DriverCounts {
        DriverCounts {
            connected: self.connected,
            frames: self.frames,
            corrupt: self.corrupt + self.malformed,
            lost: self.dropped + self.overflow,
            reconnects: self.reconnects,
            last_error: None,
        }
    }
}

impl DriverStats for NetStats {
    fn counts(&self) -> DriverCounts {
        DriverCounts {
            connected: self.connected,
            frames: self.frames,
            corrupt: self.malformed,
            lost: self.dropped + self.overflow,
            reconnects: self.reconnects,
            last_error: self.last_error.clone(),
        }
    }
}

impl SourceCounters {
    fn store_driver(&self, c: &DriverCounts) {
        self.connected.store(c.connected, Ordering::Relaxed);
        self.frames.store(c.frames, Ordering::Relaxed);
        self.corrupt.store(c.corrupt, Ordering::Relaxed);
        self.device_dropped.store(c.lost, Ordering::Relaxed);
        self.reconnects.store(c.reconnects, Ordering::Relaxed);
        let mut e = self
            .last_error
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if *e != c.last_error {
            e.clone_from(&c.last_error);
        }
    }
}

fn forward<St: DriverStats>(
    driver: ReaderHandle<St>,
    out: &mut Outlet,
    stop: &AtomicBool,
    counters: &SourceCounters,
) {
    let frames = driver.frames().clone();
    let mut last_stats = Instant::now();
    let mut waiter = super::wait::Waiter::new(driver.rate_hz());
    while !stop.load(Ordering::Relaxed) {
        match waiter.next(&frames, Duration::from_millis(50)) {
            Ok(frame) => out.send(frame, counters),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if last_stats.elapsed() > Duration::from_millis(100) {
            last_stats = Instant::now();
            counters.store_driver(&driver.stats().counts());
        }
    }
    let mut c = driver.stop().counts();
    // Frames the driver delivered before it stopped are handed over too.
    while let Ok(frame) = frames.try_recv() {
        out.send(frame, counters);
    }
    c.connected = false;
    counters.store_driver(&c);
}

/// Hands a recording's frames over as their time comes (the replay paces itself).
fn forward_replay(replay: Replay, out: &mut Outlet, stop: &AtomicBool, counters: &SourceCounters) {
    counters.connected.store(true, Ordering::Relaxed);
    for frame in replay {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        counters.frames.fetch_add(1, Ordering::Relaxed);
        out.send(frame, counters);
    }
    counters.connected.store(false, Ordering::Relaxed);
}

/// Sends the subject's frames at their real-time pace (bursts of whatever is due, every ms).
fn pace_subject(
    mut subject: Subject,
    out: &mut Outlet,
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
            out.send(frame, counters);
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

#[cfg(test)]
mod tests {
    //! The pipeline through a source that goes away mid-run: it is reported (reconnections
    //! counted), rejoined, and every frame the source delivered reaches the solver, in order,
    //! each equal to the subject's frame of that number.
    use super::*;
    use crate::pipeline::LivePipeline;
    use bip_capture::ndi::emulator::Faults;
    use bip_capture::qtm::QtmEmulatorConfig;
    use bip_model::MarkerSet;
    use bip_posture::{Posture, SolverConfig};

    fn subject(model: &Arc<Model>) -> Subject {
        Subject::new(model.clone(), SubjectConfig::default()).expect("the synthetic subject")
    }

    fn feed(model: &Arc<Model>) -> IterFeed<Subject> {
        let s = subject(model);
        IterFeed::new(s.labels(), s.rate_hz(), s)
    }

    /// `n` solved frames from `spec` (or fewer after 60 s), and the source's final counters.
    fn solve(
        spec: SourceSpec,
        model: &Arc<Model>,
        n: usize,
    ) -> (Vec<(MarkerFrame, Posture)>, Arc<SourceCounters>) {
        let set = MarkerSet::report13(model);
        let pipeline = LivePipeline::start(spec, model.clone(), set, SolverConfig::default())
            .expect("the pipeline starts");
        let counters = pipeline.source.counters.clone();
        let end = Instant::now() + Duration::from_secs(60);
        let mut got = Vec::new();
        while got.len() < n && Instant::now() < end {
            if let Ok(s) = pipeline.solved.recv_timeout(Duration::from_millis(100)) {
                got.push(s);
            }
        }
        // Stopped: the counters are final.
        drop(pipeline);
        (got, counters)
    }

    /// Frames in order, every position the subject's of that frame; gaps only where the source
    /// said so (flagged, and no more than it reported lost); every posture finite.
    fn check(got: &[(MarkerFrame, Posture)], counters: &SourceCounters, model: &Arc<Model>) -> u64 {
        let mut truth = subject(model);
        let base = got[0].0.frame_no;
        let mut jumps = 0;
        for (k, (f, p)) in got.iter().enumerate() {
            if k > 0 {
                let before = got[k - 1].0.frame_no;
                assert!(f.frame_no > before, "frame {} after {before}", f.frame_no);
                if f.frame_no > before + 1 {
                    assert!(
                        f.flags.contains(FrameFlags::AFTER_GAP),
                        "frame {}",
                        f.frame_no
                    );
                    jumps += f.frame_no - before - 1;
                }
                assert!(f.time > got[k - 1].0.time, "frame {}: time", f.frame_no);
            }
            let want = truth.frame(f.frame_no - base);
            for (a, b) in f.markers.iter().zip(&want.markers) {
                let (a, b) = (a.expect("nothing hidden"), b.expect("nothing hidden"));
                assert!((a - b).norm() < 1e-4, "frame {}: {a} vs {b}", f.frame_no);
            }
            assert!(p.q.iter().all(|v| v.is_finite()), "frame {}", f.frame_no);
        }
        assert_eq!(
            counters.dropped.load(Ordering::Relaxed),
            0,
            "the pipeline lost frames"
        );
        let reported = counters.device_dropped.load(Ordering::Relaxed);
        assert!(
            jumps <= reported,
            "{jumps} frames missing, {reported} reported lost"
        );
        jumps
    }

    #[test]
    fn an_ndi_tracker_that_hangs_up_is_reconnected_and_every_loss_is_reported() {
        let model = Model::bip2000();
        let dir = tempfile::tempdir().expect("temp dir");
        let link = dir.path().join("tracker");
        let mut emu = EmulatorConfig::new(Box::new(feed(&model)));
        emu.pace_bytes = false;
        emu.device.delivery = Delivery::Buffered(4096);
        emu.device.faults = "hangup=600".parse::<Faults>().expect("faults");
        emu.link = Some(link.clone());
        let (_, handle) = Emulator::spawn_pty(emu).expect("a pty");
        let spec = SourceSpec::from(Input::Device {
            port: link.to_string_lossy().into_owned(),
            rate_hz: Some(600.0),
            nul_reset: true,
        });
        let (got, counters) = solve(spec, &model, 1500);
        let _ = handle.stop();
        assert_eq!(got.len(), 1500);
        assert!(counters.reconnects.load(Ordering::Relaxed) >= 1);
        // The frames the device held when it lost power are gone: flagged and reported.
        let missing = check(&got, &counters, &model);
        eprintln!("{missing} frames missing after the hang-up");
    }

    #[test]
    fn a_qtm_server_that_drops_the_link_is_rejoined_and_each_loss_is_reported() {
        let model = Model::bip2000();
        let mut cfg = QtmEmulatorConfig::new(Box::new(feed(&model)));
        cfg.faults = "disconnect=500".parse().expect("faults");
        let emu = bip_capture::qtm::emulator::spawn("127.0.0.1:0", cfg).expect("listen");
        let spec = SourceSpec::from(Input::Qtm {
            addr: emu.addr().to_string(),
        });
        let (got, counters) = solve(spec, &model, 1800);
        let _ = emu.stop();
        assert_eq!(got.len(), 1800);
        let reconnects = counters.reconnects.load(Ordering::Relaxed);
        assert!(reconnects >= 3, "{reconnects} reconnections");
        // The frames in flight when the server closed the link are lost: flagged and reported.
        check(&got, &counters, &model);
    }

    #[test]
    fn labels_prediction_and_the_lab_apply_to_any_source() {
        let model = Model::bip2000();
        let truth = subject(&model);
        let names: Vec<String> = (1..=truth.labels().len())
            .map(|i| format!("M{i}"))
            .collect();
        // A lab turned a quarter about the vertical and shifted.
        let lab = LabTransform {
            rotation: [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            translation: [0.5, -0.1, 2.0],
            measured: "test".into(),
            plane_rms_mm: 0.0,
        };
        let spec = SourceSpec {
            input: Input::Synthetic(SubjectConfig::default()),
            frames: FrameOptions {
                labels: Some(names.clone()),
                // Toes of the two feet pass 7.5 mm apart: a wider gate calls it a swap.
                labelling: Labelling::Predict { gate_m: 0.01 },
                lab: Some(lab.clone()),
            },
            subject_dims: None,
        };
        let source = Source::open(spec, model.clone()).expect("open");
        assert_eq!(&*source.labels, &names[..]);
        let mut truth = subject(&model);
        for _ in 0..300 {
            let a = source
                .rx
                .recv_timeout(Duration::from_secs(10))
                .expect("a frame");
            assert_eq!(&*a.frame.labels, &names[..]);
            let want = truth.frame(a.frame.frame_no);
            for (i, (got, w)) in a.frame.markers.iter().zip(&want.markers).enumerate() {
                let w = w.expect("seen");
                let got = got.unwrap_or_else(|| panic!("frame {}: marker {i}", a.frame.frame_no));
                assert!((got - lab.apply(&w)).norm() < 1e-9, "{got} vs {w}");
            }
        }
    }
}
