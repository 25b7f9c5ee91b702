//! Waiting for the next frame without oversleeping it.
//!
//! A thread blocked on a channel is woken by the kernel when a frame arrives; on a loaded or
//! virtual machine that wake-up alone can take milliseconds (measured here: p99 1.3 ms, p99.9
//! 5 ms, against 4 µs for a polling thread). A stream's frames come at a known rate, so a
//! [`Waiter`] sleeps until [`GUARD`] before the next frame is due, then polls (yielding the core
//! to any other runnable thread between polls) until it comes. Polling stops [`POLL_SPAN`] after
//! the last frame: a stopped stream costs no CPU.

use crossbeam_channel::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};

/// How long before a frame is due the waiter starts polling.
pub const GUARD: Duration = Duration::from_micros(1000);
/// How long after the last frame a waiter keeps polling before it only blocks.
pub const POLL_SPAN: Duration = Duration::from_millis(20);

/// Waits for the frames of a stream of a given rate.
pub struct Waiter {
    period: Duration,
    last: Option<Instant>,
}

impl Waiter {
    /// A waiter for frames every `1 / rate_hz` s (a rate that is not a positive number: poll
    /// all the time while frames flow).
    pub fn new(rate_hz: f64) -> Self {
        let period = if rate_hz.is_finite() && rate_hz > 0.0 {
            Duration::from_secs_f64(1.0 / rate_hz)
        } else {
            Duration::ZERO
        };
        Waiter { period, last: None }
    }

    /// The next message of `rx`, or `Err(Timeout)` after about `timeout` (so the caller can look
    /// at its stop flag).
    pub fn next<T>(&mut self, rx: &Receiver<T>, timeout: Duration) -> Result<T, RecvTimeoutError> {
        let got = self.wait(rx, timeout);
        if got.is_ok() {
            self.last = Some(Instant::now());
        }
        got
    }

    fn wait<T>(&self, rx: &Receiver<T>, timeout: Duration) -> Result<T, RecvTimeoutError> {
        let Some(last) = self.last else {
            return rx.recv_timeout(timeout);
        };
        let now = Instant::now();
        let poll_from = last + self.period.saturating_sub(GUARD);
        if poll_from > now {
            match rx.recv_timeout(poll_from - now) {
                Err(RecvTimeoutError::Timeout) => {}
                got => return got,
            }
        }
        let poll_until = last + POLL_SPAN;
        loop {
            match rx.try_recv() {
                Ok(v) => return Ok(v),
                Err(TryRecvError::Disconnected) => return Err(RecvTimeoutError::Disconnected),
                Err(TryRecvError::Empty) if Instant::now() < poll_until => std::thread::yield_now(),
                Err(TryRecvError::Empty) => return rx.recv_timeout(timeout),
            }
        }
    }
}
