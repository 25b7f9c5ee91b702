//! `bipmirror emulate` (a virtual NDI tracker, or with `--qtm` / `--natnet` a Qualisys QTM or
//! OptiTrack Motive server on the network), `bipmirror record` (any live source to C3D) and
//! `bipmirror floor` (the camera-to-lab transform of any live source, from floor markers).

use super::CliResult;
use super::gui::InputArgs;
use crate::pipeline::lab::{LabError, LabTransform};
use crate::pipeline::source::{LinkWatch, Source, SourceCounters};
use bip_capture::ndi::Emulator;
use bip_capture::ndi::emulator::{
    Delivery, EmulatorConfig, Faults, FrameFeed, IterFeed, MarkerMode, PaddedFeed, VecFeed,
};
use bip_capture::recorder::Recorder;
use bip_capture::synthetic::{Subject, SubjectConfig};
use bip_model::Model;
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
    /// With --natnet: send frames to this multicast group, `GROUP:PORT` (Motive's default
    /// `239.255.42.99:1511`), over the interface of the --listen address, instead of to each
    /// client.
    #[arg(long, requires = "natnet", value_name = "GROUP:PORT")]
    multicast: Option<std::net::SocketAddrV4>,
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
    /// The source: `--port PATH` (an NDI tracker), `--qtm HOST`, `--natnet HOST`, `--replay
    /// FILE`, or the built-in emulated subject; with the labels, labelling and lab transform
    /// of every live source.
    #[command(flatten)]
    input: InputArgs,
    /// Output C3D file.
    #[arg(short, long)]
    output: PathBuf,
    /// Record for this long (default: until Enter is pressed or stdin closes).
    #[arg(long)]
    seconds: Option<f64>,
    /// Print the final statistics as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
pub struct FloorArgs {
    /// The source whose frame is calibrated (any live source; `--lab` is ignored).
    #[command(flatten)]
    input: InputArgs,
    /// Labels of the floor markers: the lab's origin, one ahead on the walking direction, one
    /// on its left, then any more lying on the floor.
    #[arg(long, value_delimiter = ',', required = true, num_args = 1..)]
    floor: Vec<String>,
    /// Seconds of frames averaged.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Radius of the floor markers (mm): their centres sit this high above the floor.
    #[arg(long, default_value_t = 0.0)]
    marker_radius_mm: f64,
    /// Where to save the transform (RON), for `--lab` of every source.
    #[arg(short, long)]
    output: PathBuf,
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
        duration_s: super::gui::WALK_S,
        ..SubjectConfig::default()
    };
    let mut subject = Subject::new(bip_model::Model::bip2000(), cfg)?;
    let (labels, rate) = (subject.labels(), subject.rate_hz());
    // Walk on for as long as the emulator runs (starting over after a day).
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
        cfg.multicast = a.multicast;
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

/// How often `record` looks at the source's link (to say when it is lost or back).
pub const LOOK_EVERY: Duration = Duration::from_millis(100);

pub fn record(a: RecordArgs) -> CliResult {
    if bip_capture::files::Format::from_path(&a.output) != Some(bip_capture::files::Format::C3d) {
        return Err(format!(
            "-o {}: the recording is written as C3D (.c3d)",
            a.output.display()
        )
        .into());
    }
    let source = Source::open(a.input.spec()?, Model::bip2000())?;
    eprintln!(
        "connected to {}: {} markers at {} Hz",
        source.name,
        source.labels.len(),
        source.rate_hz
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
    let mut rec = Recorder::create(&journal, source.labels.clone(), source.rate_hz)?;
    eprintln!("journal: {}", journal.display());
    let (name, counters) = (source.name.clone(), source.counters.clone());
    let start = Instant::now();
    let bar = indicatif::ProgressBar::new_spinner();
    let mut failure = None;
    let (mut link, mut looked) = (LinkWatch::default(), Instant::now());
    while !stop.load(Ordering::SeqCst)
        && a.seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s)
    {
        if looked.elapsed() >= LOOK_EVERY {
            looked = Instant::now();
            if let Some(line) = link.changed(&name, &counters) {
                bar.suspend(|| eprintln!("{line}"));
            }
        }
        let Ok(arrival) = source.rx.recv_timeout(LOOK_EVERY) else {
            continue;
        };
        if let Err(e) = rec.push(&arrival.frame) {
            // A full disk or a failed write stops the recording; what was written is kept.
            failure = Some(e);
            break;
        }
        if rec.frames() % 100 == 0 {
            bar.set_message(format!(
                "{} frames, {} lost, {} reconnects",
                rec.frames(),
                counters.lost(),
                counters.reconnects.load(Ordering::Relaxed)
            ));
            bar.tick();
        }
    }
    // Frames the source delivered before it stopped are recorded too.
    let rest = source.stop();
    if failure.is_none()
        && let Err(e) = rest.try_iter().try_for_each(|f| rec.push(&f.frame))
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
    let stats = SourceReport::of(name, &counters);
    eprintln!(
        "{} frames to {} ({} gap frames; source: {} lost before the recorder, {} corrupt, {} reconnects)",
        summary.frames,
        a.output.display(),
        summary.gap_frames,
        stats.lost,
        stats.corrupt,
        stats.reconnects
    );
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "source": stats, "recording": summary })
            )?
        );
    }
    match failure {
        Some(e) => Err(format!("recording stopped: {e} (the frames before were kept)").into()),
        None => Ok(()),
    }
}

/// A source's final counts, as `record --json` prints them.
#[derive(serde::Serialize)]
struct SourceReport {
    name: String,
    frames: u64,
    /// Lost anywhere before the recorder: frame-number gaps, full queues.
    lost: u64,
    corrupt: u64,
    reconnects: u64,
}

impl SourceReport {
    fn of(name: String, c: &SourceCounters) -> Self {
        SourceReport {
            name,
            frames: c.frames.load(Ordering::Relaxed),
            lost: c.lost(),
            corrupt: c.corrupt.load(Ordering::Relaxed),
            reconnects: c.reconnects.load(Ordering::Relaxed),
        }
    }
}

/// `bipmirror floor`: the camera-to-lab transform from markers laid on the floor, averaged
/// over `--seconds` of frames of any live source, saved for `--lab`.
pub fn floor(a: FloorArgs) -> CliResult {
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        return Err(format!("--seconds must be a positive number, got {}", a.seconds).into());
    }
    if !(a.marker_radius_mm.is_finite() && a.marker_radius_mm >= 0.0) {
        return Err(format!(
            "--marker-radius-mm must be a length ≥ 0, got {}",
            a.marker_radius_mm
        )
        .into());
    }
    let mut spec = a.input.spec()?;
    spec.frames.lab = None;
    let source = Source::open(spec, Model::bip2000())?;
    let index: Vec<usize> = a
        .floor
        .iter()
        .map(|l| {
            source.labels.iter().position(|s| s == l).ok_or_else(|| {
                format!(
                    "floor marker {l} is not in the stream ({})",
                    source.labels.join(", ")
                )
            })
        })
        .collect::<Result<_, _>>()?;
    let mut sums = vec![(nalgebra::Vector3::zeros(), 0u32); index.len()];
    let mut frames = 0u64;
    let end = Instant::now() + Duration::from_secs_f64(a.seconds);
    while Instant::now() < end {
        let Ok(arrival) = source.rx.recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        frames += 1;
        for (sum, &i) in sums.iter_mut().zip(&index) {
            if let Some(p) = arrival.frame.markers[i] {
                sum.0 += p.coords;
                sum.1 += 1;
            }
        }
    }
    let name = source.name.clone();
    drop(source);
    let mean = a
        .floor
        .iter()
        .zip(&sums)
        .map(|(l, &(sum, n))| {
            if n == 0 {
                Err(LabError::Unseen(l.clone()))
            } else {
                Ok((l.clone(), nalgebra::Point3::from(sum / f64::from(n))))
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    let measured = format!(
        "floor markers {} over {frames} frames of {name}",
        a.floor.join(", ")
    );
    let lab = LabTransform::from_floor(&mean, a.marker_radius_mm / 1000.0, measured)?;
    lab.save(&a.output)?;
    eprintln!(
        "{}: floor plane fitted through {} markers ({:.2} mm RMS) over {frames} frames",
        a.output.display(),
        mean.len(),
        lab.plane_rms_mm
    );
    Ok(())
}
