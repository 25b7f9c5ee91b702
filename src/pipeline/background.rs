//! Solving a whole recording on a worker thread, in frame order, with progress: the app shows
//! the frames already solved while the rest is computed, and can cancel to solve again with
//! other settings.

use bip_capture::MarkerFrame;
use bip_posture::{Posture, Solver};
use crossbeam_channel::{Receiver, unbounded};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread::JoinHandle;

/// A recording being solved.
pub struct BackgroundSolve {
    /// Postures in frame order.
    pub rx: Receiver<Posture>,
    done: Arc<AtomicUsize>,
    total: usize,
    cancel: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl BackgroundSolve {
    pub fn start(frames: Arc<[MarkerFrame]>, mut solver: Solver) -> std::io::Result<Self> {
        let (tx, rx) = unbounded();
        let done = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let total = frames.len();
        let (d, c) = (done.clone(), cancel.clone());
        let thread = std::thread::Builder::new()
            .name("background-solve".into())
            .spawn(move || {
                solver.reset();
                for frame in frames.iter() {
                    if c.load(Ordering::Relaxed) || tx.send(solver.solve(frame)).is_err() {
                        return;
                    }
                    d.fetch_add(1, Ordering::Relaxed);
                }
            })?;
        Ok(BackgroundSolve {
            rx,
            done,
            total,
            cancel,
            thread: Some(thread),
        })
    }

    /// Frames solved so far and in all.
    pub fn progress(&self) -> (usize, usize) {
        (self.done.load(Ordering::Relaxed), self.total)
    }

    pub fn is_finished(&self) -> bool {
        self.progress().0 >= self.total
    }
}

impl Drop for BackgroundSolve {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
