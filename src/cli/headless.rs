//! `bipmirror run --headless`: the live pipeline of the window (source → solver thread →
//! timeline store, and the simulation beside it unless `--no-simulation`) for a given time
//! without a window, then its statistics: frames, drops, latency from arrival to posture
//! (p50/p99/max), solve time, memory per stored frame, and the simulation's real-time factor
//! and lag behind the stream.

use super::CliResult;
use super::gui::{DynamicsArgs, SourceArgs};
use super::serial::LOOK_EVERY;
use crate::pipeline::simulation::{LiveSimulation, SimulationReport};
use crate::pipeline::source::LinkWatch;
use crate::pipeline::{LivePipeline, summary};
use bip_timeline::store::FrameStore;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct RunArgs {
    /// Run without a window (the only mode of `run`; the window is `bipmirror live`).
    #[arg(long)]
    pub headless: bool,
    /// How long to run (s).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Print the statistics as one JSON object.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub dynamics: DynamicsArgs,
}

/// The figures of one headless run.
#[derive(serde::Serialize)]
struct RunReport {
    source: String,
    seconds: f64,
    rate_hz: f64,
    frames_received: u64,
    frames_solved: u64,
    frames_stored: usize,
    dropped: u64,
    corrupt: u64,
    /// Times the source was lost and joined again, and why it was last lost.
    reconnects: u64,
    last_error: Option<String>,
    not_converged: u64,
    latency_p50_us: f64,
    latency_p99_us: f64,
    latency_max_us: f64,
    solve_mean_us: f64,
    solve_p99_us: f64,
    iterations_mean: f64,
    max_queue: usize,
    /// Frames solved before the calibrated body dimensions took over (calibrated mode).
    calibrated_after_frames: Option<u64>,
    /// Body dimensions at the end: hip half-width, femur, tibia, ankle height (mm).
    dims_mm: Option<[f64; 4]>,
    /// Heap held by the timeline store per frame (chunks are allocated 8192 frames at a time).
    store_bytes_per_frame: f64,
    /// The same once chunks are full (what long sessions converge to).
    store_steady_bytes_per_frame: usize,
    /// Growth of the resident set per stored frame after the warm-up.
    rss_growth_bytes_per_frame: Option<f64>,
    /// The simulation beside the stream (`null` with `--no-simulation`).
    simulation: Option<SimulationReport>,
}

pub fn run(a: RunArgs) -> CliResult {
    if !a.headless {
        return Err(
            "`run` needs --headless (the window is `bipmirror live` or no subcommand)".into(),
        );
    }
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        return Err(format!("--seconds must be a positive number, got {}", a.seconds).into());
    }
    let (spec, model, set, cfg) = a.source.resolve()?;
    let settings = a.dynamics.settings()?;
    let pipeline = LivePipeline::start(spec, model.clone(), set, cfg)?;
    let mut simulation = if settings.enabled {
        Some(LiveSimulation::start(model.clone(), &settings)?)
    } else {
        None
    };
    // Memory growth is measured from the end of a warm-up (a quarter of the run), when the
    // buffers sized once (channels, histograms, the first chunks) are already resident.
    let warm_up = Duration::from_secs_f64(a.seconds / 4.0);
    let mut rss0: Option<(u64, usize)> = None;
    let mut store: Option<FrameStore> = None;
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(a.seconds);
    let progress = (!a.json).then(|| {
        let bar = indicatif::ProgressBar::new((a.seconds * 10.0) as u64);
        bar.set_message(pipeline.source.name.clone());
        bar
    });
    let (mut link, mut looked) = (LinkWatch::default(), Instant::now());
    while Instant::now() < end {
        if looked.elapsed() >= LOOK_EVERY {
            looked = Instant::now();
            let source = &pipeline.source;
            if let Some(line) = link.changed(&source.name, &source.counters) {
                match &progress {
                    Some(bar) => bar.suspend(|| eprintln!("{line}")),
                    None => eprintln!("{line}"),
                }
            }
        }
        while let Ok((frame, posture)) = pipeline.solved.try_recv() {
            let s =
                store.get_or_insert_with(|| FrameStore::new(frame.labels.len(), posture.q.len()));
            s.push_frame(frame.time, frame.frame_no, frame.flags.0, &frame.markers)?;
            s.push_posture(&posture.q, summary(&posture.report))?;
            if let Some(sim) = simulation.as_mut() {
                sim.push(frame.time, &posture.q);
            }
        }
        if let Some(sim) = simulation.as_mut() {
            sim.collect();
        }
        if rss0.is_none() && start.elapsed() >= warm_up {
            rss0 = resident_bytes().map(|b| (b, store.as_ref().map_or(0, FrameStore::len)));
        }
        if let Some(bar) = &progress {
            bar.set_position((start.elapsed().as_secs_f64() * 10.0) as u64);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    let elapsed = start.elapsed().as_secs_f64();
    let stats = pipeline.stats();
    let stored = store.as_ref().map_or(0, FrameStore::len);
    let counters = &pipeline.source.counters;
    let load = std::sync::atomic::Ordering::Relaxed;
    let report = RunReport {
        source: pipeline.source.name.clone(),
        seconds: elapsed,
        rate_hz: pipeline.source.rate_hz,
        frames_received: counters.frames.load(load),
        frames_solved: stats.solved,
        frames_stored: stored,
        dropped: counters.lost(),
        corrupt: counters.corrupt.load(load),
        reconnects: counters.reconnects.load(load),
        last_error: counters.last_error(),
        not_converged: stats.not_converged,
        latency_p50_us: stats.latency.quantile(0.5),
        latency_p99_us: stats.latency.quantile(0.99),
        latency_max_us: stats.latency.max(),
        solve_mean_us: stats.solve.mean(),
        solve_p99_us: stats.solve.quantile(0.99),
        iterations_mean: if stats.solved == 0 {
            0.0
        } else {
            stats.iterations as f64 / stats.solved as f64
        },
        max_queue: stats.max_queue,
        calibrated_after_frames: stats.calibrated_after,
        dims_mm: store.as_ref().and_then(|s| {
            let q = s.posture(s.solved().checked_sub(1)?)?.q;
            Some(std::array::from_fn(|k| {
                f64::from(q[bip_model::DIMS_START + k]) * 1000.0
            }))
        }),
        store_bytes_per_frame: store
            .as_ref()
            .map_or(0.0, |s| s.heap_bytes() as f64 / s.len().max(1) as f64),
        store_steady_bytes_per_frame: store.as_ref().map_or(0, FrameStore::bytes_per_frame),
        rss_growth_bytes_per_frame: match (rss0, resident_bytes()) {
            (Some((a, n0)), Some(b)) if stored > n0 => {
                Some((b as f64 - a as f64) / (stored - n0) as f64)
            }
            _ => None,
        },
        simulation: simulation.as_mut().map(LiveSimulation::report),
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn print_report(r: &RunReport) {
    println!(
        "source            {} at {:.0} Hz, {:.1} s",
        r.source, r.rate_hz, r.seconds
    );
    println!(
        "frames            {} received, {} solved, {} stored, {} dropped, {} corrupt, {} not converged",
        r.frames_received, r.frames_solved, r.frames_stored, r.dropped, r.corrupt, r.not_converged
    );
    if r.reconnects > 0 {
        println!(
            "reconnects        {} (last lost: {})",
            r.reconnects,
            r.last_error.as_deref().unwrap_or("no reason given")
        );
    }
    println!(
        "latency           p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs (arrival → posture)",
        r.latency_p50_us, r.latency_p99_us, r.latency_max_us
    );
    println!(
        "solver            mean {:.0} µs, p99 {:.0} µs, {:.1} iterations, queue ≤ {}",
        r.solve_mean_us, r.solve_p99_us, r.iterations_mean, r.max_queue
    );
    let dims = r.dims_mm.map_or("n/a".to_string(), |d| {
        format!("{:.1} / {:.1} / {:.1} / {:.1} mm", d[0], d[1], d[2], d[3])
    });
    let calibrated = r
        .calibrated_after_frames
        .map_or("not calibrated".to_string(), |n| {
            format!("calibrated after {n} frames")
        });
    println!("dimensions        {dims} (hip, femur, tibia, ankle), {calibrated}");
    let rss = r
        .rss_growth_bytes_per_frame
        .map_or("n/a".to_string(), |b| format!("{b:.0}"));
    println!(
        "memory            {:.0} B/frame in the timeline store ({} when chunks are full), RSS growth {rss} B/frame",
        r.store_bytes_per_frame, r.store_steady_bytes_per_frame
    );
    match &r.simulation {
        Some(s) => println!(
            "simulation        {:.1} s simulated, {:.1}× real time, lag p50 {:.1} ms, p99 {:.1} ms, {} falls, track {:.0} MB per hour{}",
            s.simulated_s,
            s.realtime_factor,
            s.lag_ms_p50,
            s.lag_ms_p99,
            s.falls,
            s.track_mb_per_hour,
            s.last_error
                .as_ref()
                .map_or(String::new(), |e| format!(" ({} refused: {e})", s.refused))
        ),
        None => println!("simulation        off"),
    }
}

/// Resident set size of this process (Linux), if known.
fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}
