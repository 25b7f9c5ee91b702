//! `bipmirror emulate` (a virtual NDI tracker, or with `--qtm` / `--natnet` a Qualisys QTM or
//! OptiTrack Motive server on the network) and `bipmirror record` (a live device to C3D).

use super::CliResult;
use bip_capture::ndi::emulator::{
    Delivery, EmulatorConfig, Faults, FrameFeed, IterFeed, MarkerMode, PaddedFeed, VecFeed,
};
use bip_capture::ndi::{DriverConfig, Emulator, LabelMode, ResetOp, Tracker};
use bip_capture::recorder::Recorder;
use bip_capture::synthetic::{Subject, SubjectConfig};
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct EmulateArgs {
    /// Stream this recording (C3D, TRC, CSV), looped.
    #[arg(long, conflicts_with = "synthetic")]
    recording: Option<PathBuf>,
    /// Stream the synthetic walking subject (the default).
    #[arg(long)]
    synthetic: bool,
    /// Frame rate of the synthetic subject (Hz).
    #[arg(long, default_value_t = 600.0)]
    rate: f64,
    /// Pad every frame to this many markers (a full lab set, e.g. 40): extra labels `X01`...
    /// ride 3 cm beside the subject's markers.
    #[arg(long)]
    markers_total: Option<usize>,
    /// Serve a new pseudo-terminal; the first line printed is the device path (the default).
    #[arg(long, conflicts_with_all = ["port", "qtm", "natnet"])]
    pty: bool,
    /// Emulate Qualisys QTM's real-time server (TCP) instead of an NDI tracker; the first line
    /// printed is the address listened on.
    #[arg(long, conflicts_with_all = ["port", "natnet"])]
    qtm: bool,
    /// Emulate OptiTrack Motive's NatNet server (UDP unicast) instead of an NDI tracker.
    #[arg(long, conflicts_with = "port")]
    natnet: bool,
    /// Address to listen on with --qtm or --natnet (default 127.0.0.1:22223, 127.0.0.1:1510).
    #[arg(long)]
    listen: Option<String>,
    /// NatNet version of the stream with --natnet (3.0 to 4.1).
    #[arg(long, default_value = "4.1")]
    natnet_version: String,
    /// Serve a real serial port instead.
    #[arg(long)]
    port: Option<String>,
    /// Keep this symbolic link pointing at the current pty (survives hang-up faults).
    #[arg(long)]
    link: Option<PathBuf>,
    /// Faults to inject, e.g. `garbage=50,bad-crc=70,cut=90,error=110,ghost=20,swap=200,shuffle=1,drop=40:300,gap=300,silence=500:800,hangup=1000`;
    /// with --qtm or --natnet: `malformed=50,garbage=400,stall=300:800,disconnect=1000`.
    #[arg(long, default_value = "")]
    faults: String,
    /// How markers are reported: `tool` (identity by index, BX 0x0008) or `stray` (0x1000).
    #[arg(long, default_value = "tool")]
    markers: String,
    /// Which frame a request gets: `latest` (a real tracker), `buffered` (none lost) or `free` (no frame clock).
    #[arg(long, default_value = "latest")]
    delivery: String,
    /// Do not pace bytes to the negotiated baud rate.
    #[arg(long)]
    no_pace: bool,
    /// Highest baud rate that works (a `COMM` above it garbles the line until a reset).
    #[arg(long, default_value_t = 1_228_739)]
    max_baud: u32,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    seconds: Option<f64>,
}

#[derive(clap::Args)]
pub struct RecordArgs {
    /// Serial device of the tracker (e.g. /dev/ttyUSB0, or the path `emulate --pty` printed).
    #[arg(long)]
    port: String,
    /// Output C3D file.
    #[arg(short, long)]
    output: PathBuf,
    /// Record for this long (default: until Enter is pressed or stdin closes).
    #[arg(long)]
    seconds: Option<f64>,
    /// Labels of the tool's markers in index order, comma-separated (default: the device's, else T01...).
    #[arg(long, value_delimiter = ',')]
    labels: Option<Vec<String>>,
    /// Label stray markers by prediction with this gate (m) instead of trusting the device.
    #[arg(long)]
    predict_gate: Option<f64>,
    /// Device frame rate (Hz) when the device does not report it.
    #[arg(long)]
    rate: Option<f64>,
    /// Reset by sending a NUL byte instead of a line BREAK (ptys, where a BREAK does not travel).
    #[arg(long)]
    nul_reset: bool,
    /// Print the final statistics as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn feed(a: &EmulateArgs) -> Result<Box<dyn FrameFeed>, Box<dyn std::error::Error>> {
    let feed = unpadded_feed(a)?;
    let Some(total) = a.markers_total else {
        return Ok(feed);
    };
    let own = feed.labels().len();
    match PaddedFeed::new(feed, total) {
        Some(padded) => Ok(Box::new(padded)),
        None => Err(format!("--markers-total {total} is below the feed's {own} markers").into()),
    }
}

fn unpadded_feed(a: &EmulateArgs) -> Result<Box<dyn FrameFeed>, Box<dyn std::error::Error>> {
    if let Some(path) = &a.recording {
        let rec = bip_capture::files::read(path, &bip_capture::files::ReadOptions::default())?;
        if rec.frames.is_empty() {
            return Err(format!("{} holds no frames", path.display()).into());
        }
        return Ok(Box::new(VecFeed::new(
            rec.labels.clone(),
            rec.rate_hz,
            rec.frames,
            true,
        )));
    }
    let cfg = SubjectConfig {
        rate_hz: a.rate,
        ..SubjectConfig::default()
    };
    let mut subject = Subject::new(bip_model::Model::bip2000(), cfg)?;
    let (labels, rate) = (subject.labels(), subject.rate_hz());
    // Loop the subject's walk for as long as the emulator runs.
    let frames = std::iter::from_fn(move || {
        subject.next().or_else(|| {
            subject.seek(0);
            subject.next()
        })
    });
    Ok(Box::new(IterFeed::new(labels, rate, frames)))
}

fn emulator_config(a: &EmulateArgs) -> Result<EmulatorConfig, Box<dyn std::error::Error>> {
    let mut cfg = EmulatorConfig::new(feed(a)?);
    cfg.device.faults = a.faults.parse::<Faults>()?;
    cfg.device.markers = match a.markers.as_str() {
        "tool" => MarkerMode::Tool,
        "stray" => MarkerMode::Stray,
        m => return Err(format!("--markers {m:?}: expected tool or stray").into()),
    };
    cfg.device.delivery = match a.delivery.as_str() {
        "latest" => Delivery::Latest,
        "buffered" => Delivery::Buffered(65_536),
        "free" => Delivery::FreeRun,
        d => return Err(format!("--delivery {d:?}: expected latest, buffered or free").into()),
    };
    cfg.device.max_baud = a.max_baud;
    cfg.pace_bytes = !a.no_pace;
    cfg.link = a.link.clone();
    Ok(cfg)
}

/// `emulate --qtm` / `--natnet`: the server until `--seconds` passed (or forever).
fn emulate_network(a: &EmulateArgs) -> CliResult {
    let faults = a.faults.parse::<bip_capture::net::NetFaults>()?;
    let emu = if a.qtm {
        let mut cfg = bip_capture::qtm::QtmEmulatorConfig::new(feed(a)?);
        cfg.faults = faults;
        let listen = a.listen.as_deref().unwrap_or("127.0.0.1:22223");
        bip_capture::qtm::emulator::spawn(listen, cfg)
            .map_err(|e| format!("cannot listen on {listen}: {e}"))?
    } else {
        let mut cfg = bip_capture::natnet::NatNetEmulatorConfig::new(feed(a)?);
        cfg.faults = faults;
        cfg.version = a.natnet_version.parse()?;
        let listen = a.listen.as_deref().unwrap_or("127.0.0.1:1510");
        bip_capture::natnet::emulator::spawn(listen, cfg)
            .map_err(|e| format!("cannot listen on {listen}: {e}"))?
    };
    let mut out = std::io::stdout();
    writeln!(out, "{}", emu.addr())?;
    out.flush()?;
    let start = Instant::now();
    while a.seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s) && !emu.finished() {
        std::thread::sleep(Duration::from_millis(100));
    }
    let s = emu.stop()?;
    eprintln!(
        "emulator: {} connections, {} commands, {} frames, {} faults",
        s.connections, s.commands, s.frames, s.faults
    );
    Ok(())
}

pub fn emulate(a: EmulateArgs) -> CliResult {
    let _ = a.synthetic;
    if a.qtm || a.natnet {
        return emulate_network(&a);
    }
    let cfg = emulator_config(&a)?;
    if let Some(port) = &a.port {
        eprintln!("emulating an NDI tracker on {port}");
        Emulator::serve_path(port, cfg)?;
        return Ok(());
    }
    let _ = a.pty;
    let (path, handle) = Emulator::spawn_pty(cfg)?;
    let mut out = std::io::stdout();
    writeln!(out, "{}", path.display())?;
    out.flush()?;
    let start = Instant::now();
    while a.seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let s = handle.stop()?;
    eprintln!(
        "emulator: {} commands, {} data replies, {} frames, {} faults",
        s.commands, s.data_replies, s.frames, s.faults
    );
    Ok(())
}

pub fn record(a: RecordArgs) -> CliResult {
    let cfg =
        DriverConfig {
            labels: a.labels.clone(),
            frame_rate_hz: a.rate,
            label_mode: a.predict_gate.map_or(LabelMode::Identity, |gate_m| {
                LabelMode::Prediction { gate_m }
            }),
            reset: if a.nul_reset {
                ResetOp::NulByte
            } else {
                DriverConfig::default().reset
            },
            ..DriverConfig::default()
        };
    if bip_capture::files::Format::from_path(&a.output) != Some(bip_capture::files::Format::C3d) {
        return Err(format!(
            "-o {}: the recording is written as C3D (.c3d)",
            a.output.display()
        )
        .into());
    }
    let tracker = Tracker::connect(&a.port, &cfg)?;
    let labels = tracker.labels();
    eprintln!(
        "connected to {}: {} markers at {} Hz, {} baud",
        a.port,
        labels.len(),
        tracker.rate_hz(),
        tracker.stats().baud
    );
    let stop = Arc::new(AtomicBool::new(false));
    if a.seconds.is_none() {
        eprintln!("recording; press Enter to stop");
        let s = stop.clone();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = std::io::stdin().read_line(&mut line);
            s.store(true, Ordering::SeqCst);
        });
    }
    // Frames go to a crash-safe journal as they arrive; the C3D is written when recording stops
    // (after a crash: `bipmirror recover JOURNAL`).
    let journal = a.output.with_extension("journal");
    let mut rec = Recorder::create(&journal, labels, tracker.rate_hz())?;
    eprintln!("journal: {}", journal.display());
    let start = Instant::now();
    let bar = indicatif::ProgressBar::new_spinner();
    let mut failure = None;
    while !stop.load(Ordering::SeqCst)
        && a.seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s)
    {
        let Ok(f) = tracker.frames().recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        if let Err(e) = rec.push(&f) {
            // A full disk or a failed write stops the recording; what was written is kept.
            failure = Some(e);
            break;
        }
        if rec.frames() % 100 == 0 {
            let s = tracker.stats();
            bar.set_message(format!(
                "{} frames, {:.0} /s, {} dropped",
                s.frames, s.achieved_hz, s.dropped
            ));
            bar.tick();
        }
    }
    let frames = tracker.frames().clone();
    let stats = tracker.stop();
    // Frames the reader delivered before it stopped are recorded too.
    if failure.is_none()
        && let Err(e) = frames.try_iter().try_for_each(|f| rec.push(&f))
    {
        failure = Some(e);
    }
    bar.finish_and_clear();
    let summary = rec.finish(&a.output).map_err(|e| {
        let why = failure
            .as_ref()
            .map(|f| format!("recording stopped: {f}; "))
            .unwrap_or_default();
        format!(
            "{why}{e}; the frames stay in {} (bipmirror recover {0})",
            journal.display()
        )
    })?;
    eprintln!(
        "{} frames to {} ({} gap frames; driver: {} dropped, {} corrupt, {} resyncs, {} reconnects)",
        summary.frames,
        a.output.display(),
        summary.gap_frames,
        stats.dropped,
        stats.corrupt,
        stats.resyncs,
        stats.reconnects
    );
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "driver": stats, "recording": summary })
            )?
        );
    }
    match failure {
        Some(e) => Err(format!("recording stopped: {e} (the frames before were kept)").into()),
        None => Ok(()),
    }
}
