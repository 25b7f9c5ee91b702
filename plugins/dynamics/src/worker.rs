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
//!
//! A live stream is noisy and cannot be filtered both ways: with [`ReferenceFilter::Causal`] the
//! kept postures go through a [`CausalFilter`] (2nd-order Butterworth, [`LIVE_CUTOFF_HZ`] by
//! default) that also gives their velocities and accelerations, so the feedforward no longer
//! differentiates noise twice; the simulated robot then tracks the motion delayed by the
//! filter's [`ReferenceFilter::delay_s`]. Recordings are best filtered zero-phase before they are
//! fed ([`crate::series`]), with [`ReferenceFilter::None`].
//!
//! Memory: the track is 196 MB per simulated hour. The postures are kept too (208 B each with
//! their rates computed when sampled, 150 MB per hour at 200 Hz; 544 B with the rates a causal
//! filter gives): all of them for a recording (a restart anywhere, new settings from the
//! start), only the last [`Feed::keep_reference_s`] behind the simulated time for a live stream
//! ([`Feed::LIVE`]: 60 s, forgotten in 60 s pieces, so at most 18 MB however long it runs);
//! restarts and new settings then start at the oldest posture kept at the earliest.

use crate::filter::{CausalFilter, FilterError};
use crate::rnea::NV;
use crate::sim::reference::TIME_EPS;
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

/// Cutoff of the causal filter of live postures [Hz]: the zero-phase default of recordings
/// (walking's kinematics lie below it); delay 37.5 ms.
pub const LIVE_CUTOFF_HZ: f64 = 6.0;

/// How long the postures of a live stream are kept behind the simulated time [s].
pub const LIVE_KEEP_S: f64 = 60.0;

/// How the thread takes its postures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feed {
    pub filter: ReferenceFilter,
    /// Postures older than this behind the simulated time are forgotten [s]; `None`: all kept.
    pub keep_reference_s: Option<f64>,
}

impl Feed {
    /// A recording (or any series fed whole): postures as they come, all kept.
    pub const RECORDING: Self = Self {
        filter: ReferenceFilter::None,
        keep_reference_s: None,
    };
    /// A live stream: causally filtered, the last [`LIVE_KEEP_S`] kept.
    pub const LIVE: Self = Self {
        filter: ReferenceFilter::LIVE,
        keep_reference_s: Some(LIVE_KEEP_S),
    };
}

/// How the postures fed to the thread are filtered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReferenceFilter {
    /// As they come; velocities and accelerations by central differences (a recording already
    /// filtered, or noise-free postures).
    None,
    /// A causal 2nd-order Butterworth low-pass with this cutoff [Hz], which also gives the
    /// derivatives (live streams).
    Causal { cutoff_hz: f64 },
}

impl ReferenceFilter {
    /// The causal filter of live streams at [`LIVE_CUTOFF_HZ`].
    pub const LIVE: Self = Self::Causal {
        cutoff_hz: LIVE_CUTOFF_HZ,
    };

    /// How far behind the postures the filtered reference is for slow motions [s].
    pub fn delay_s(&self) -> f64 {
        match self {
            Self::None => 0.0,
            Self::Causal { cutoff_hz } => {
                std::f64::consts::SQRT_2 / (std::f64::consts::TAU * cutoff_hz)
            }
        }
    }

    fn build(&self) -> Result<Option<CausalFilter<NV>>, FilterError> {
        match *self {
            Self::None => Ok(None),
            Self::Causal { cutoff_hz } => CausalFilter::new(cutoff_hz).map(Some),
        }
    }
}

/// The reference's cuts a run went through up to its time (each a restart at the kinematics).
fn sim_cuts(sim: Option<&Simulation>) -> usize {
    sim.map_or(0, |s| s.reference().cuts_until(s.time()))
}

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
    StartOverAt(f64),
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
    /// Postures kept, and their memory [bytes].
    pub reference_postures: usize,
    pub reference_bytes: usize,
    /// Restarts asked for, and the cuts of the reference gone through (after a gap in a
    /// recording: each places the robot on the kinematics).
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
            reference_postures: 0,
            reference_bytes: 0,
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
    /// Starts the thread; it simulates `model` with `config` once postures arrive, taking them
    /// as they come and keeping them all ([`Feed::RECORDING`]).
    pub fn start(model: Arc<Model>, config: SimConfig) -> std::io::Result<Self> {
        Self::start_with(model, config, Feed::RECORDING)
    }

    /// Starts the thread taking postures as `feed` says (a bad cutoff is an `InvalidInput`
    /// error).
    pub fn start_with(model: Arc<Model>, config: SimConfig, feed: Feed) -> std::io::Result<Self> {
        let causal = feed
            .filter
            .build()
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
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
            filter: causal,
            keep_reference_s: feed.keep_reference_s,
            finished: false,
            restarts_asked: 0,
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

    /// The posture at `time`, sent already, follows a gap (a recording's subject gone a while,
    /// back elsewhere): the reference is cut there ([`crate::sim::Reference::start_segment_at`])
    /// and, on every run through it, the robot is placed on the kinematics there instead of
    /// tracking across the gap.
    pub fn start_over_at(&self, time: f64) {
        self.send(Command::StartOverAt(time));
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
            // The guard goes before the sleep: held through it, the status lock would starve
            // the thread, which takes it at every sample.
            let reached = {
                let s = self.status();
                s.handled >= sent && s.simulated_until.is_some_and(|t| t + 1e-9 >= time)
            };
            if reached {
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

/// A posture kept for the simulation, with its derivatives when filtered.
#[derive(Clone, Copy)]
struct Kept {
    t: f64,
    q: Q,
    rates: Option<([f64; NV], [f64; NV])>,
}

impl Kept {
    fn push_to(&self, sim: &mut Simulation) -> Result<(), crate::sim::ReferenceError> {
        match self.rates {
            None => sim.push_reference(self.t, self.q),
            Some((v, a)) => sim.push_reference_with_derivatives(self.t, self.q, v, a),
        }
    }

    /// The reference of this posture and the next.
    fn with(&self, next: &Kept) -> Result<Reference, crate::sim::ReferenceError> {
        let (t, q) = (vec![self.t, next.t], vec![self.q, next.q]);
        match (self.rates, next.rates) {
            (Some((v0, a0)), Some((v1, a1))) => {
                Reference::with_derivatives(t, q, vec![v0, v1], vec![a0, a1])
            }
            _ => Reference::new(t, q),
        }
    }
}

/// The thread's side.
struct Runner {
    model: Arc<Model>,
    config: SimConfig,
    sim: Option<Simulation>,
    /// The first posture, until the second arrives.
    first: Option<Kept>,
    gate: PostureGate,
    /// The causal filter of the postures, if any.
    filter: Option<CausalFilter<NV>>,
    keep_reference_s: Option<f64>,
    /// No more postures will come.
    finished: bool,
    /// Restarts asked for ([`SimWorker::restart_at`]).
    restarts_asked: usize,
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
        self.sim.as_ref().is_none_or(|s| !self.may_step(s))
    }

    /// Whether the next step's postures are final: its end within [`Self::end`] (a step that
    /// ended past the last posture would take the reference held there, and a run would depend
    /// on when the next posture arrived); once finished, as [`Simulation::step_to`] goes, to
    /// within half a step of the last.
    fn may_step(&self, sim: &Simulation) -> bool {
        let (t, dt, end) = (sim.time(), sim.config().dt, self.end(sim));
        if self.finished {
            t + 0.5 * dt <= end
        } else {
            t + dt <= end + TIME_EPS
        }
    }

    /// How far the simulation may go: the postures' derivatives are final up to the one before
    /// the last (central differences; all of them when filtered), so a run does not depend on
    /// when postures arrived.
    fn end(&self, sim: &Simulation) -> f64 {
        let times = sim.reference().times();
        let last = if self.finished || self.filter.is_some() {
            1
        } else {
            2
        };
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
                    self.restarts_asked += 1;
                    let cuts = sim_cuts(self.sim.as_ref());
                    self.status().restarts = self.restarts_asked + cuts;
                }
            }
            Command::StartOverAt(t) => {
                if let Some(sim) = self.sim.as_mut() {
                    sim.start_reference_segment_at(t);
                }
            }
            Command::Finish => self.finished = true,
            Command::Clear => {
                self.finished = false;
                self.restarts_asked = 0;
                self.sim = None;
                self.first = None;
                self.gate = PostureGate::default();
                if let Some(f) = self.filter.as_mut() {
                    f.reset();
                }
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
        let kept = self.filtered(t, q)?;
        match (self.sim.as_mut(), self.first.take()) {
            (Some(sim), _) => kept.push_to(sim).map_err(|e| e.to_string())?,
            (None, None) => {
                Reference::new(vec![t], vec![q]).map_err(|e| e.to_string())?;
                self.first = Some(kept);
            }
            (None, Some(first)) => {
                let r = first.with(&kept).map_err(|e| {
                    self.first = Some(first);
                    e.to_string()
                })?;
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

    /// The posture at `t` as kept: through the filter if there is one (refused when not finite,
    /// so the filter never takes a NaN).
    fn filtered(&mut self, t: f64, q: Q) -> Result<Kept, String> {
        let Some(filter) = self.filter.as_mut() else {
            return Ok(Kept { t, q, rates: None });
        };
        if let Some(i) = q.iter().position(|x| !x.is_finite()) {
            return Err(format!("q{} is not a finite number", i + 1));
        }
        if let Some(last) = self.gate.last.filter(|&last| t <= last) {
            return Err(format!("time {t} s does not increase (previous {last} s)"));
        }
        let mut u = [0.0; NV];
        u.copy_from_slice(&q[..NV]);
        let (mut x, mut v, mut a) = ([0.0; NV], [0.0; NV], [0.0; NV]);
        filter.push(t, &u, &mut x, &mut v, &mut a);
        let mut qf = q;
        qf[..NV].copy_from_slice(&x);
        Ok(Kept {
            t,
            q: qf,
            rates: Some((v, a)),
        })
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
        while self.sim.as_ref().is_some_and(|s| self.may_step(s)) {
            let sim = self.sim.as_mut().expect("simulating");
            dt = sim.config().dt;
            let s = sim.step();
            let due = s.event.is_some() || s.time + 0.5 * dt >= self.next_sample;
            if due {
                self.record();
            }
            steps += 1;
            if steps.is_multiple_of(16) && started.elapsed() > SLICE {
                break;
            }
        }
        let Some(sim) = self.sim.as_ref() else { return };
        if steps == 0 {
            return;
        }
        self.simulated_s += steps as f64 * dt;
        self.stepping += started.elapsed();
        if let Some(keep) = self.keep_reference_s {
            // Forget in pieces of `keep` (each drain moves what is kept).
            let now = sim.time();
            if now - sim.reference().span().0 > 2.0 * keep {
                self.sim
                    .as_mut()
                    .expect("simulating")
                    .forget_reference_before(now - keep);
            }
        }
        let Some(sim) = self.sim.as_ref() else { return };
        let (falls, until) = (sim.events().len(), sim.time());
        let factor = self.simulated_s / self.stepping.as_secs_f64().max(1e-9);
        let mut status = self.status();
        status.simulated_until = Some(until);
        status.restarts = self.restarts_asked + sim_cuts(Some(sim));
        status.falls = falls;
        status.realtime_factor = factor;
        status.reference_postures = sim.reference().len();
        status.reference_bytes = sim.reference().heap_bytes();
    }
}
