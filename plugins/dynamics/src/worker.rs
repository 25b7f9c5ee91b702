//! The simulation on its own thread, ahead of whoever watches it: postures of the kinematic
//! replay go in (live or from a recording, in time order), the thread steps the [`Simulation`] as
//! far as they reach and appends a [`TrackSample`] every [`SAMPLE_INTERVAL_S`] to a shared
//! [`SimTrack`]. A window shows the track at its playhead; nothing is re-simulated to scrub.
//!
//! Settings changes rebuild the simulation from the postures it has (the track restarts from
//! the first one); a restart at a time places the robot back on the kinematics there and drops
//! the track after it. Postures closer than [`REFERENCE_INTERVAL_S`] to the previous one are
//! skipped, so a 600 Hz stream is tracked at 200 Hz (memory: see `docs/comparison.md`). The
//! simulation's own snapshot cache is off: the track is what is kept.

use crate::sim::{Reference, SimConfig, Simulation};
use crate::track::{SAMPLE_INTERVAL_S, SimTrack, TrackSample};
use bip_model::{Model, Q};
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TryRecvError, unbounded};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, RwLock, RwLockReadGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Shortest time between two tracked reference postures [s].
pub const REFERENCE_INTERVAL_S: f64 = 0.005;

/// Wall time the thread steps before it looks at new postures and commands again.
const SLICE: Duration = Duration::from_millis(5);

/// Lag observations kept until drained (older ones are dropped).
const LAG_LOG: usize = 100_000;

/// Keeps a posture when it is at least [`REFERENCE_INTERVAL_S`] after the last one kept (or
/// out of order, to be refused by the simulation and said): what the thread tracks, and what a
/// feeder need not send.
#[derive(Clone, Copy, Debug, Default)]
pub struct PostureGate {
    last: Option<f64>,
}

impl PostureGate {
    /// Whether to keep a posture at `time` [s].
    pub fn admit(&self, time: f64) -> bool {
        self.last
            .is_none_or(|last| !(time > last && time < last + REFERENCE_INTERVAL_S - 1e-9))
    }

    /// A posture at `time` was kept.
    pub fn kept(&mut self, time: f64) {
        self.last = Some(time);
    }
}

enum Command {
    Reference(f64, Q),
    Configure(SimConfig),
    RestartAt(f64),
    Finish,
    Clear,
}

/// What the simulation thread is doing, for the HUD and `run --json`.
#[derive(Clone, Debug)]
pub struct WorkerStatus {
    /// The settings simulated with.
    pub config: SimConfig,
    /// Simulated up to this time [s]; `None` until two postures arrived.
    pub simulated_until: Option<f64>,
    /// The last posture received [s].
    pub reference_until: Option<f64>,
    /// Simulated seconds per second of stepping, over the run so far.
    pub realtime_factor: f64,
    /// Falls and non-finite steps (each restarted from the kinematics).
    pub falls: usize,
    /// Restarts asked for.
    pub restarts: usize,
    /// Postures refused (non-finite, out of time order) and the last reason.
    pub refused: u64,
    pub last_error: Option<String>,
    /// Postures and commands taken so far.
    handled: u64,
    /// Lags behind the postures (last posture − simulated time) [s], each taken when new
    /// postures arrived, not yet drained.
    lags: Vec<f32>,
}

impl WorkerStatus {
    fn new(config: SimConfig) -> Self {
        Self {
            config,
            simulated_until: None,
            reference_until: None,
            realtime_factor: 0.0,
            falls: 0,
            restarts: 0,
            refused: 0,
            last_error: None,
            handled: 0,
            lags: Vec::new(),
        }
    }

    /// The current lag behind the postures [s].
    pub fn lag(&self) -> Option<f64> {
        Some((self.reference_until? - self.simulated_until?).max(0.0))
    }

    /// Moves the lag observations taken since the last call into `out`.
    pub fn drain_lags(&mut self, out: &mut Vec<f32>) {
        out.append(&mut self.lags);
    }
}

/// A simulation running on its own thread.
pub struct SimWorker {
    tx: Option<Sender<Command>>,
    /// Postures and commands sent.
    sent: AtomicU64,
    track: Arc<RwLock<SimTrack>>,
    status: Arc<Mutex<WorkerStatus>>,
    thread: Option<JoinHandle<()>>,
}

impl SimWorker {
    /// Starts the thread; it simulates `model` with `config` once postures arrive.
    pub fn start(model: Arc<Model>, config: SimConfig) -> std::io::Result<Self> {
        let config = without_snapshots(config);
        let (tx, rx) = unbounded();
        let track = Arc::new(RwLock::new(SimTrack::new()));
        let status = Arc::new(Mutex::new(WorkerStatus::new(config)));
        let mut runner = Runner {
            model,
            config,
            sim: None,
            first: None,
            gate: PostureGate::default(),
            finished: false,
            next_sample: 0.0,
            track: track.clone(),
            status: status.clone(),
            simulated_s: 0.0,
            stepping: Duration::ZERO,
        };
        let thread = std::thread::Builder::new()
            .name("simulation".into())
            .spawn(move || runner.run(&rx))?;
        Ok(Self {
            tx: Some(tx),
            sent: AtomicU64::new(0),
            track,
            status,
            thread: Some(thread),
        })
    }

    fn send(&self, c: Command) {
        if let Some(tx) = &self.tx {
            self.sent.fetch_add(1, Ordering::Relaxed);
            // The thread only stops when this handle is dropped.
            let _ = tx.send(c);
        }
    }

    /// A posture of the kinematic replay at `time` [s] (after the previous one).
    pub fn push_reference(&self, time: f64, q: Q) {
        self.send(Command::Reference(time, q));
    }

    /// Simulates again from the first posture with `config`.
    pub fn configure(&self, config: SimConfig) {
        self.send(Command::Configure(config));
    }

    /// Places the robot back on the kinematics at `time` and simulates on from there.
    pub fn restart_at(&self, time: f64) {
        self.send(Command::RestartAt(time));
    }

    /// No more postures: simulate up to the last one (until then the thread stays one posture
    /// behind the last, whose velocity the next posture still changes).
    pub fn finish(&self) {
        self.send(Command::Finish);
    }

    /// Forgets everything (another session): the next postures start a new simulation.
    pub fn clear(&self) {
        self.send(Command::Clear);
    }

    /// The samples simulated so far (hold the guard briefly: the thread waits to write).
    pub fn track(&self) -> RwLockReadGuard<'_, SimTrack> {
        self.track.read().unwrap_or_else(PoisonError::into_inner)
    }

    /// The thread's status.
    pub fn status(&self) -> MutexGuard<'_, WorkerStatus> {
        self.status.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Waits until the thread took everything sent so far and simulated up to `time`, or
    /// `timeout` passed; true when reached.
    pub fn wait_until(&self, time: f64, timeout: Duration) -> bool {
        let start = Instant::now();
        loop {
            let sent = self.sent.load(Ordering::Relaxed);
            let s = self.status();
            if s.handled >= sent && s.simulated_until.is_some_and(|t| t + 1e-9 >= time) {
                return true;
            }
            if start.elapsed() > timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

impl Drop for SimWorker {
    fn drop(&mut self) {
        self.tx = None; // the thread sees the channel close and returns
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn without_snapshots(mut c: SimConfig) -> SimConfig {
    c.snapshot_every = 0;
    c
}

/// The thread's side.
struct Runner {
    model: Arc<Model>,
    config: SimConfig,
    sim: Option<Simulation>,
    /// The first posture, until the second arrives.
    first: Option<(f64, Q)>,
    gate: PostureGate,
    /// No more postures will come.
    finished: bool,
    next_sample: f64,
    track: Arc<RwLock<SimTrack>>,
    status: Arc<Mutex<WorkerStatus>>,
    simulated_s: f64,
    stepping: Duration,
}

impl Runner {
    fn run(&mut self, rx: &Receiver<Command>) {
        loop {
            let first = if self.caught_up() {
                match rx.recv_timeout(Duration::from_millis(20)) {
                    Ok(c) => Some(c),
                    Err(RecvTimeoutError::Timeout) => None,
                    Err(RecvTimeoutError::Disconnected) => return,
                }
            } else {
                match rx.try_recv() {
                    Ok(c) => Some(c),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return,
                }
            };
            let mut postures = false;
            let mut next = first;
            let mut handled = 0;
            while let Some(c) = next {
                postures |= matches!(c, Command::Reference(..));
                self.handle(c);
                handled += 1;
                next = rx.try_recv().ok();
            }
            self.status().handled += handled;
            if postures {
                self.log_lag();
            }
            self.advance();
        }
    }

    fn caught_up(&self) -> bool {
        self.sim
            .as_ref()
            .is_none_or(|s| s.time() + 0.5 * s.config().dt > self.end(s))
    }

    /// How far the simulation may go: the postures' derivatives are final up to the one before
    /// the last (central differences), so a run does not depend on when postures arrived.
    fn end(&self, sim: &Simulation) -> f64 {
        let times = sim.reference().times();
        let last = if self.finished { 1 } else { 2 };
        times[times.len().saturating_sub(last)]
    }

    fn track(&self) -> std::sync::RwLockWriteGuard<'_, SimTrack> {
        self.track.write().unwrap_or_else(PoisonError::into_inner)
    }

    fn status(&self) -> MutexGuard<'_, WorkerStatus> {
        self.status.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn handle(&mut self, c: Command) {
        match c {
            Command::Reference(t, q) => {
                if let Err(e) = self.add_reference(t, q) {
                    let mut s = self.status();
                    s.refused += 1;
                    s.last_error = Some(format!("posture at {t:.3} s refused: {e}"));
                }
            }
            Command::Configure(config) => {
                self.config = without_snapshots(config);
                self.status().config = self.config;
                if let Some(sim) = self.sim.take() {
                    let reference = sim.into_reference();
                    self.track().clear();
                    self.begin(reference);
                }
            }
            Command::RestartAt(t) => {
                if let Some(sim) = self.sim.as_mut() {
                    let (start, end) = sim.reference().span();
                    sim.restart_at(t.clamp(start, end));
                    let now = sim.time();
                    self.track().truncate_from(now);
                    self.next_sample = now;
                    self.record();
                    self.status().restarts += 1;
                }
            }
            Command::Finish => self.finished = true,
            Command::Clear => {
                self.finished = false;
                self.sim = None;
                self.first = None;
                self.gate = PostureGate::default();
                self.track().clear();
                self.simulated_s = 0.0;
                self.stepping = Duration::ZERO;
                let mut s = self.status();
                let handled = s.handled;
                *s = WorkerStatus::new(self.config);
                s.handled = handled;
            }
        }
    }

    fn add_reference(&mut self, t: f64, q: Q) -> Result<(), String> {
        if !self.gate.admit(t) {
            return Ok(());
        }
        match (self.sim.as_mut(), self.first) {
            (Some(sim), _) => sim.push_reference(t, q).map_err(|e| e.to_string())?,
            (None, None) => {
                Reference::new(vec![t], vec![q]).map_err(|e| e.to_string())?;
                self.first = Some((t, q));
            }
            (None, Some((t0, q0))) => {
                let r = Reference::new(vec![t0, t], vec![q0, q]).map_err(|e| e.to_string())?;
                self.first = None;
                self.begin(r);
                if self.sim.is_none() {
                    return Err(self.status().last_error.clone().unwrap_or_default());
                }
            }
        }
        self.gate.kept(t);
        self.finished = false;
        self.status().reference_until = Some(t);
        Ok(())
    }

    /// A new simulation of `reference` from its first posture.
    fn begin(&mut self, reference: Reference) {
        match Simulation::new(self.model.clone(), reference, self.config) {
            Ok(sim) => {
                self.next_sample = sim.time();
                self.sim = Some(sim);
                self.record();
            }
            Err(e) => self.status().last_error = Some(format!("cannot simulate: {e}")),
        }
    }

    /// Appends the current state to the track.
    fn record(&mut self) {
        let Some(sim) = self.sim.as_ref() else { return };
        let state = sim.state();
        let reference = sim.reference().sample(state.time).q;
        let sample = TrackSample::new(state, sim.reference_dynamics(), &reference);
        self.track().push(sample);
        self.status().simulated_until = Some(state.time);
        while self.next_sample <= state.time + 1e-9 {
            self.next_sample += SAMPLE_INTERVAL_S;
        }
    }

    fn log_lag(&mut self) {
        let lag = self.sim.as_ref().map(|s| s.reference().span().1 - s.time());
        let mut status = self.status();
        if let Some(lag) = lag
            && status.lags.len() < LAG_LOG
        {
            status.lags.push(lag.max(0.0) as f32);
        }
    }

    /// Steps toward the last posture for at most one slice of wall time.
    fn advance(&mut self) {
        let started = Instant::now();
        let mut steps = 0u32;
        let mut dt = 0.0;
        loop {
            let Some(end) = self.sim.as_ref().map(|s| self.end(s)) else {
                break;
            };
            let sim = self.sim.as_mut().expect("simulating");
            dt = sim.config().dt;
            if sim.time() + 0.5 * dt > end {
                break;
            }
            let s = sim.step();
            let due = s.event.is_some() || s.time + 0.5 * dt >= self.next_sample;
            if due {
                self.record();
            }
            steps += 1;
            if steps % 16 == 0 && started.elapsed() > SLICE {
                break;
            }
        }
        let Some(sim) = self.sim.as_ref() else { return };
        if steps == 0 {
            return;
        }
        self.simulated_s += steps as f64 * dt;
        self.stepping += started.elapsed();
        let (falls, until) = (sim.events().len(), sim.time());
        let factor = self.simulated_s / self.stepping.as_secs_f64().max(1e-9);
        let mut status = self.status();
        status.simulated_until = Some(until);
        status.falls = falls;
        status.realtime_factor = factor;
    }
}
