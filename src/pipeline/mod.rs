//! The live pipeline without Bevy, shared by the window and `run --headless`: a [`source`] of
//! marker frames, a solver thread that solves each frame the moment it arrives, and the
//! statistics of the path (latency from arrival to posture, solve time, queue depth). The
//! calibration of the body dimensions runs on a thread of its own, so no frame waits for it.

pub mod background;
pub mod histogram;
pub mod lab;
pub mod postures;
pub mod priority;
pub mod recording;
pub mod simulation;
pub mod source;
pub mod wait;

use bip_capture::MarkerFrame;
use bip_model::{MarkerSet, Model};
use bip_posture::{CalibrationDone, Posture, PostureFlags, SolveReport, Solver, SolverConfig};
use bip_timeline::store::SolveSummary;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded, unbounded};
use histogram::Histogram;
use source::{Source, SourceError, SourceSpec};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

/// What the pipeline measured so far.
#[derive(Clone, Default)]
pub struct PipelineStats {
    /// Arrival of a frame to its posture being handed to the consumer (µs).
    pub latency: Histogram,
    /// Time in the solver (µs), as the solver reports it.
    pub solve: Histogram,
    pub solved: u64,
    pub not_converged: u64,
    /// Largest number of frames waiting for the solver.
    pub max_queue: usize,
    /// Solver iterations summed (for the mean).
    pub iterations: u64,
    /// Frames solved before the calibrated body dimensions took over (calibrated mode).
    pub calibrated_after: Option<u64>,
}

/// A running source plus its solver thread.
pub struct LivePipeline {
    pub source: Source,
    /// Frames with their postures, in arrival order.
    pub solved: Receiver<(MarkerFrame, Posture)>,
    pub stats: Arc<Mutex<PipelineStats>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl LivePipeline {
    pub fn start(
        spec: SourceSpec,
        model: Arc<Model>,
        set: MarkerSet,
        cfg: SolverConfig,
    ) -> Result<Self, SourceError> {
        let mut solver = Solver::new(model.clone(), set, cfg);
        if let Some(dims) = spec.subject_dims {
            solver.fix_dims(dims);
        }
        let source = Source::open(spec, model)?;
        let (tx, solved) = unbounded();
        let stats = Arc::new(Mutex::new(PipelineStats::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (rx, st, sp) = (source.rx.clone(), stats.clone(), stop.clone());
        let rate_hz = source.rate_hz;
        let thread = std::thread::Builder::new()
            .name("solver".into())
            .spawn(move || solve_loop(solver, rx, rate_hz, tx, &st, &sp))?;
        Ok(LivePipeline {
            source,
            solved,
            stats,
            stop,
            thread: Some(thread),
        })
    }

    /// A copy of the statistics.
    pub fn stats(&self) -> PipelineStats {
        self.stats
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

impl Drop for LivePipeline {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn solve_loop(
    mut solver: Solver,
    rx: Receiver<source::Arrival>,
    rate_hz: f64,
    tx: Sender<(MarkerFrame, Posture)>,
    stats: &Mutex<PipelineStats>,
    stop: &AtomicBool,
) {
    solver.defer_calibration(true);
    let (calibrated_tx, calibrated) = bounded::<CalibrationDone>(1);
    let mut waiter = wait::Waiter::new(rate_hz);
    while !stop.load(Ordering::Relaxed) {
        let arrival = match waiter.next(&rx, Duration::from_millis(50)) {
            Ok(a) => a,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        if let Ok(done) = calibrated.try_recv() {
            solver.finish_calibration(done);
        }
        let queued = rx.len();
        let posture = solver.solve(&arrival.frame);
        if let Some(job) = solver.take_calibration_job() {
            let tx = calibrated_tx.clone();
            // If no thread can be started the dimensions stay estimated frame by frame.
            let _ = std::thread::Builder::new()
                .name("calibration".into())
                .spawn(move || {
                    priority::background();
                    tx.send(job.run())
                });
        }
        if tx.send((arrival.frame, posture)).is_err() {
            break;
        }
        let latency_us = arrival.at.elapsed().as_secs_f64() * 1e6;
        let mut s = stats.lock().unwrap_or_else(PoisonError::into_inner);
        s.latency.record(latency_us);
        s.solve.record(posture.report.solve_time_us);
        s.solved += 1;
        s.iterations += posture.report.iterations as u64;
        s.not_converged += u64::from(!posture.report.converged);
        s.max_queue = s.max_queue.max(queued);
        if posture.report.flags.contains(PostureFlags::CALIBRATED) {
            s.calibrated_after = Some(s.solved);
        }
    }
}

/// What the timeline keeps of a solver report.
pub fn summary(r: &SolveReport) -> SolveSummary {
    SolveSummary {
        residual_rms_m: r.residual_rms_m as f32,
        residual_max_m: r.residual_max_m as f32,
        solve_time_us: r.solve_time_us as f32,
        unobserved: r.null_dofs,
        flags: r.flags.0,
        iterations: r.iterations.min(u16::MAX as u32) as u16,
        rank: r.rank.min(u8::MAX as u32) as u8,
        markers_used: r.markers_used.min(u8::MAX as u32) as u8,
        converged: r.converged,
    }
}
