//! Waiting for the next frame without falling asleep between frames.
//!
//! A thread blocked on a channel is woken by the kernel when a frame arrives; on a loaded or
//! virtual machine that wake-up alone can take milliseconds (measured here: p99 1.3 ms, p99.9
//! 5 ms, against 4 µs for a polling thread). While a stream is flowing, the pipeline's threads
//! therefore poll, yielding the core to any other runnable thread between polls, and only block
//! once no frame has come for [`POLL_SPAN`].

use crossbeam_channel::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};

/// How long after the last frame a thread keeps polling before it blocks.
pub const POLL_SPAN: Duration = Duration::from_millis(20);

/// The next message of `rx`, or `Err(Timeout)` after `timeout` (so the caller can look at its
/// stop flag). `last` is when the previous message came; polling lasts until `last + POLL_SPAN`.
pub fn next<T>(rx: &Receiver<T>, last: Instant, timeout: Duration) -> Result<T, RecvTimeoutError> {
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
