//! What every streaming driver shares (the NDI serial driver and the network clients): the
//! handle of its reader thread ([`ReaderHandle`]: the frames, the labels and rate, the
//! statistics, stop), the state the thread shares with it, reconnection with exponential
//! back-off ([`Backoff`]: wait, try, and on failure wait twice as long up to a bound, watching
//! the stop flag all the while), and the frame clock across reconnections ([`LinkClock`]).

use crate::MarkerFrame;
use crate::frame::FrameClock;
use crossbeam_channel::Receiver;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What a reader thread shares with its handle: the stop flag and a snapshot of its statistics.
pub(crate) struct Shared<St> {
    pub stop: AtomicBool,
    stats: Mutex<St>,
}

impl<St: Clone + Default> Shared<St> {
    pub fn new(stats: St) -> Arc<Self> {
        Arc::new(Shared {
            stop: AtomicBool::new(false),
            stats: Mutex::new(stats),
        })
    }

    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// Replaces the snapshot the handle reads.
    pub fn publish(&self, stats: &St) {
        if let Ok(mut s) = self.stats.lock() {
            s.clone_from(stats);
        }
    }

    fn snapshot(&self) -> St {
        self.stats.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

/// A driver streaming on its own reader thread; frames arrive on [`ReaderHandle::frames`],
/// statistics of type `St` are refreshed by the thread.
pub struct ReaderHandle<St: Clone + Default> {
    shared: Arc<Shared<St>>,
    frames: Receiver<MarkerFrame>,
    labels: Arc<[String]>,
    rate_hz: f64,
    thread: Option<JoinHandle<()>>,
}

impl<St: Clone + Default> ReaderHandle<St> {
    pub(crate) fn new(
        shared: Arc<Shared<St>>,
        frames: Receiver<MarkerFrame>,
        labels: Arc<[String]>,
        rate_hz: f64,
        thread: JoinHandle<()>,
    ) -> Self {
        ReaderHandle {
            shared,
            frames,
            labels,
            rate_hz,
            thread: Some(thread),
        }
    }

    /// The stream of frames (bounded; the reader never waits for the consumer).
    pub fn frames(&self) -> &Receiver<MarkerFrame> {
        &self.frames
    }

    pub fn labels(&self) -> Arc<[String]> {
        self.labels.clone()
    }

    /// Frame rate of the stream (the device's or server's, else the configured one).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    pub fn stats(&self) -> St {
        self.shared.snapshot()
    }

    /// Stops the reader (which says goodbye to the device or server) and returns the final
    /// statistics.
    pub fn stop(mut self) -> St {
        self.shutdown();
        self.stats()
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl<St: Clone + Default> Drop for ReaderHandle<St> {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The delay before the next connection attempt.
#[derive(Clone, Debug)]
pub struct Backoff {
    min: Duration,
    max: Duration,
    next: Duration,
}

/// How often a waiting reader looks at its stop flag.
const STOP_POLL: Duration = Duration::from_millis(20);

impl Backoff {
    pub fn new(min: Duration, max: Duration) -> Self {
        Backoff {
            min,
            max: max.max(min),
            next: min,
        }
    }

    /// Waits the current delay; `false` when `stop` was raised meanwhile.
    pub fn wait(&self, stop: &AtomicBool) -> bool {
        let end = Instant::now() + self.next;
        loop {
            if stop.load(Ordering::SeqCst) {
                return false;
            }
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return true;
            }
            std::thread::sleep(left.min(STOP_POLL));
        }
    }

    /// An attempt failed: the next delay doubles (up to the bound).
    pub fn failed(&mut self) {
        self.next = (self.next * 2).min(self.max);
    }

    /// Connected again: the next loss starts from the shortest delay.
    pub fn succeeded(&mut self) {
        self.next = self.min;
    }
}

/// A stream's frame clock across reconnections ([`FrameClock`] numbers the frames of one
/// link). After [`Self::reconnected`] the first frame continues the numbering past the frames
/// missed while the link was down: as many as the device's own count says when it kept
/// counting, else (it counts from anew: power lost, a new session) the time the link was down
/// at the stream's rate. The missed frames count as dropped, so the time moves on by them and
/// the solver knows the motion it did not see.
#[derive(Clone, Copy, Debug, Default)]
pub struct LinkClock {
    clock: FrameClock,
    /// Added to the clock's numbers: the frames missed while reconnecting.
    offset: i64,
    /// After a reconnect, until the next frame: the frames the host clock says were missed.
    pending: Option<u64>,
    /// The device's number and ours of the last frame.
    last: Option<(Option<u32>, u64)>,
}

impl LinkClock {
    /// The link is back after `down`, on a stream of `rate_hz` frames per second.
    pub fn reconnected(&mut self, down: Duration, rate_hz: f64) {
        self.clock.restart();
        let missed = (down.as_secs_f64() * rate_hz).floor();
        self.pending = Some(if missed.is_finite() && missed >= 1.0 {
            missed as u64
        } else {
            0
        });
    }

    /// The number of a frame (its device number `raw`, or `host_frame` without one) and the
    /// frames dropped just before it; `None` for a repeat of the previous number.
    pub fn tick(&mut self, raw: Option<u32>, host_frame: u64) -> Option<(u64, u64)> {
        let (clock_no, mut dropped) = self.clock.tick(raw, host_frame)?;
        let mut no = clock_no.saturating_add_signed(self.offset);
        if let (Some(missed), Some((last_raw, last_no))) = (self.pending.take(), self.last) {
            let step = match (raw, last_raw) {
                // The device kept counting while the link was down.
                (Some(r), Some(l)) if r != l && r.wrapping_sub(l) < 1 << 31 => {
                    u64::from(r.wrapping_sub(l))
                }
                // It counts from anew: the host's clock tells how long it was away.
                _ => missed + 1,
            };
            let want = last_no + step;
            self.offset += want as i64 - no as i64;
            no = want;
            dropped = step - 1;
        }
        self.last = Some((raw, no));
        Some((no, dropped))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reconnect_continues_the_clock_after_the_time_the_link_was_down() {
        let half_a_second = Duration::from_millis(500);
        let started = || {
            let mut c = LinkClock::default();
            c.tick(Some(500), 0);
            c.tick(Some(501), 0);
            c.reconnected(half_a_second, 100.0);
            c
        };
        // Power lost: the device counts from 0 again; the host's clock gives the gap.
        let mut c = started();
        assert_eq!(c.tick(Some(0), 0), Some((552, 50)));
        assert_eq!(c.tick(Some(1), 0), Some((553, 0)));
        // Only the link was lost: the device's own count says what was missed.
        let mut c = started();
        assert_eq!(c.tick(Some(530), 0), Some((530, 28)));
        assert_eq!(c.tick(Some(531), 0), Some((531, 0)));
        // A device that waited (the emulators' feeds pause): nothing was missed.
        let mut c = started();
        assert_eq!(c.tick(Some(502), 0), Some((502, 0)));
        // Without device numbers: the host's clock.
        let mut c = LinkClock::default();
        c.tick(None, 1);
        c.reconnected(half_a_second, 100.0);
        assert_eq!(c.tick(None, 2), Some((52, 50)));
    }

    #[test]
    fn the_delay_doubles_up_to_its_bound_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(350));
        let mut seen = Vec::new();
        for _ in 0..4 {
            seen.push(b.next);
            b.failed();
        }
        assert_eq!(seen, [100, 200, 350, 350].map(Duration::from_millis));
        b.succeeded();
        assert_eq!(b.next, Duration::from_millis(100));
    }

    #[test]
    fn a_raised_stop_flag_ends_the_wait() {
        let b = Backoff::new(Duration::from_secs(3600), Duration::from_secs(3600));
        assert!(!b.wait(&AtomicBool::new(true)));
        let b = Backoff::new(Duration::ZERO, Duration::ZERO);
        assert!(b.wait(&AtomicBool::new(false)));
    }
}
