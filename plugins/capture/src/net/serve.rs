//! What the network emulators share: the frame schedule (the feed's rate, pushed back by
//! stalls), their counters, and [`NetEmulator`], the handle of the thread that serves them.

use super::faults::{Fault, NetFaults};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// An emulator's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct EmulatorStats {
    /// Clients that connected since the start.
    pub connections: u64,
    /// Clients connected now.
    pub clients: usize,
    pub commands: u64,
    /// Frames taken from the feed.
    pub frames: u64,
    pub faults: u64,
}

impl EmulatorStats {
    /// Counts a frame taken from the feed, numbered by `counter` (from 1), and returns the
    /// fault due at it (counted too).
    pub fn take_frame(&mut self, counter: &mut u32, faults: &NetFaults) -> Fault {
        *counter = counter.wrapping_add(1);
        self.frames += 1;
        let fault = faults.at(u64::from(*counter));
        if fault != Fault::None {
            self.faults += 1;
        }
        fault
    }
}

/// When the next frame of a feed is due; paused, it resumes where it stopped.
pub struct Schedule {
    /// When frame 0 was (or would have been) due; `None` while paused.
    start: Option<Instant>,
    rate_hz: f64,
    produced: u64,
}

impl Schedule {
    pub fn new(rate_hz: f64) -> Self {
        Schedule {
            start: None,
            rate_hz: if rate_hz.is_finite() && rate_hz > 0.0 {
                rate_hz
            } else {
                100.0
            },
            produced: 0,
        }
    }

    /// Whether another frame is due now (then it counts as produced).
    pub fn take(&mut self) -> bool {
        let (produced, rate) = (self.produced, self.rate_hz);
        let start = self.start.get_or_insert_with(|| {
            let now = Instant::now();
            now.checked_sub(Duration::from_secs_f64(produced as f64 / rate))
                .unwrap_or(now)
        });
        let due = start.elapsed().as_secs_f64() * self.rate_hz;
        if (self.produced as f64) <= due {
            self.produced += 1;
            true
        } else {
            false
        }
    }

    /// Pushes every later frame back by `d` (a stall delays the stream, loses nothing).
    pub fn delay(&mut self, d: Duration) {
        if let Some(s) = &mut self.start {
            *s += d;
        }
    }

    /// Stops the clock until the next [`Self::take`].
    pub fn pause(&mut self) {
        self.start = None;
    }

    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
}

pub(crate) struct Shared {
    pub stop: AtomicBool,
    pub stats: Mutex<EmulatorStats>,
}

impl Shared {
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    pub fn publish(&self, s: EmulatorStats) {
        if let Ok(mut g) = self.stats.lock() {
            *g = s;
        }
    }
}

/// A running network emulator (on its own thread).
pub struct NetEmulator {
    addr: SocketAddr,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<std::io::Result<()>>>,
}

impl NetEmulator {
    /// Runs `serve` on a new thread; it returns when [`Shared::stopping`].
    pub(crate) fn spawn(
        name: &str,
        addr: SocketAddr,
        serve: impl FnOnce(&Shared) -> std::io::Result<()> + Send + 'static,
    ) -> std::io::Result<NetEmulator> {
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            stats: Mutex::new(EmulatorStats::default()),
        });
        let sh = shared.clone();
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || serve(&sh))?;
        Ok(NetEmulator {
            addr,
            shared,
            thread: Some(thread),
        })
    }

    /// The address clients connect to (the port chosen when listening on port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn stats(&self) -> EmulatorStats {
        self.shared.stats.lock().map(|s| *s).unwrap_or_default()
    }

    /// Whether the serving thread has ended (it only does on an I/O failure or [`Self::stop`]).
    pub fn finished(&self) -> bool {
        self.thread.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Stops the emulator, waits for its thread and returns its counters.
    pub fn stop(mut self) -> std::io::Result<EmulatorStats> {
        self.shared.stop.store(true, Ordering::SeqCst);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r.map(|()| self.stats()),
            Some(Err(_)) => Err(std::io::Error::other("the emulator thread panicked")),
            None => Ok(self.stats()),
        }
    }
}

impl Drop for NetEmulator {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
