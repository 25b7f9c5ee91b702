//! Solving a whole recording on a worker thread, in frame order, with progress: the recording's
//! calibration first (see [`RecordingSolver::calibrate`]), then every frame; the app shows the
//! frames already solved while the rest is computed, and can cancel to solve again with other
//! settings.

use super::recording::RecordingSolver;
use bip_capture::MarkerFrame;
use bip_posture::Posture;
use crossbeam_channel::{Receiver, unbounded};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

/// A recording being solved.
pub struct BackgroundSolve {
    /// Postures in frame order.
    pub rx: Receiver<Posture>,
    done: Arc<AtomicUsize>,
    total: usize,
    cancel: Arc<AtomicBool>,
    calibrating: Arc<AtomicBool>,
    failure: Arc<Mutex<Option<String>>>,
    notes: Arc<Mutex<Vec<String>>>,
    thread: Option<JoinHandle<()>>,
}

impl BackgroundSolve {
    pub fn start(frames: Arc<[MarkerFrame]>, mut ready: RecordingSolver) -> std::io::Result<Self> {
        let (tx, rx) = unbounded();
        let done = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let calibrating = Arc::new(AtomicBool::new(true));
        let failure = Arc::new(Mutex::new(None));
        let notes = Arc::new(Mutex::new(Vec::new()));
        let total = frames.len();
        let (d, c, cal, fail, n) = (
            done.clone(),
            cancel.clone(),
            calibrating.clone(),
            failure.clone(),
            notes.clone(),
        );
        let thread = std::thread::Builder::new()
            .name("background-solve".into())
            .spawn(move || {
                let before = ready.notes.len();
                let calibrated = ready.calibrate(&frames);
                *n.lock().unwrap_or_else(PoisonError::into_inner) = ready.notes[before..].to_vec();
                cal.store(false, Ordering::Relaxed);
                if let Err(e) = calibrated {
                    *fail.lock().unwrap_or_else(PoisonError::into_inner) =
                        Some(format!("calibration failed: {e}"));
                    return;
                }
                let mut solver = ready.into_solver();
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
            calibrating,
            failure,
            notes,
            thread: Some(thread),
        })
    }

    /// The calibration on a window of the recording is still running (no frame solved yet).
    pub fn is_calibrating(&self) -> bool {
        self.calibrating.load(Ordering::Relaxed)
    }

    /// Why solving stopped before the end, if it did.
    pub fn failure(&self) -> Option<String> {
        self.failure
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// What the calibration added to the recording's notes (segments whose markers it placed
    /// again), once it has run.
    pub fn notes(&self) -> Vec<String> {
        self.notes
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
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
        // A calibration cannot be interrupted: its thread is left to end on its own (it sends
        // nothing once cancelled) rather than holding up the caller.
        if let Some(t) = self.thread.take().filter(|_| !self.is_calibrating()) {
            let _ = t.join();
        }
    }
}
