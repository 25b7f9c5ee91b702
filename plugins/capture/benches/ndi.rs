//! NDI CAPI figures: BX decoding and parsing (19 markers), what the driver sustains over a pty
//! (emulator unpaced, one frame per request), and the reader thread's CPU time when idle.
//!
//! `cargo bench -p bip_capture --no-default-features --bench ndi`

use bip_capture::ndi::bx::{HANDLE_VALID, HandleData, Marker, TrackingData, Transform};
use bip_capture::ndi::decoder::{Decoded, Decoder, push_binary_reply};
use bip_capture::ndi::emulator::{Delivery, EmulatorConfig, PatternFeed};
use bip_capture::ndi::{DriverConfig, Emulator, Tracker};
use criterion::{Criterion, Throughput};
use std::hint::black_box;
use std::time::{Duration, Instant};

const N: usize = 19;
const OPTIONS: u16 = 0x1809;

fn bx_reply() -> Vec<u8> {
    let mut d = TrackingData {
        tool_markers: (0..N)
            .map(|i| Marker {
                pos: Some([i as f32 * 10.5, 1000.0 - i as f32, -250.25]),
                out_of_volume: false,
            })
            .collect(),
        ..Default::default()
    };
    let transform = Some(Transform {
        q: [1.0, 0.0, 0.0, 0.0],
        t: [1.0, 2.0, 3.0],
        error: 0.1,
    });
    d.handles.push(HandleData {
        handle: 1,
        status: HANDLE_VALID,
        transform,
        port_status: 0x31,
        frame: Some(42),
        markers: 0..N,
    });
    let mut body = Vec::new();
    d.encode_bx(OPTIONS, &mut body);
    let mut reply = Vec::new();
    push_binary_reply(&mut reply, &body);
    reply
}

fn bench_parse(c: &mut Criterion) {
    let reply = bx_reply();
    let mut dec = Decoder::new(0);
    let mut data = TrackingData::with_capacity(4, 64);
    let mut g = c.benchmark_group("bx");
    g.throughput(Throughput::Elements(1));
    g.bench_function("decode_and_parse_19_markers", |b| {
        b.iter(|| {
            dec.push(black_box(&reply));
            if let Some(Decoded::Binary(body)) = dec.next_reply() {
                data.parse_bx(OPTIONS, body).expect("valid reply");
            }
            black_box(data.tool_markers.len())
        })
    });
    g.finish();
}

fn connect(delivery: Delivery, rate: f64) -> (Tracker, bip_capture::ndi::EmulatorHandle) {
    let mut cfg = EmulatorConfig::new(Box::new(PatternFeed::new(N, rate)));
    cfg.pace_bytes = false;
    cfg.device.delivery = delivery;
    let (path, emu) = Emulator::spawn_pty(cfg).expect("pty");
    let driver = DriverConfig {
        reset: emu.reset_op(),
        comm_settle: Duration::from_millis(5),
        ..DriverConfig::default()
    };
    let tracker = Tracker::connect(&path.to_string_lossy(), &driver).expect("connect");
    (tracker, emu)
}

fn bench_pty(c: &mut Criterion) {
    let (tracker, emu) = connect(Delivery::FreeRun, 600.0);
    let mut g = c.benchmark_group("pty");
    g.throughput(Throughput::Elements(1000));
    g.sample_size(20);
    g.bench_function("driver_frames_19_markers", |b| {
        b.iter(|| {
            for _ in 0..1000 {
                black_box(tracker.frames().recv().expect("frame"));
            }
        })
    });
    g.finish();
    let s = tracker.stop();
    println!(
        "pty stream: {} frames, dropped {}, corrupt {}, overflow {}, timeouts {}",
        s.frames, s.dropped, s.corrupt, s.overflow, s.timeouts
    );
    drop(emu);
}

/// A plain run: 50 000 consecutive frames received, frame numbers checked for gaps.
fn sustained() {
    let (tracker, emu) = connect(Delivery::FreeRun, 600.0);
    let start = Instant::now();
    let (mut last, mut gaps) = (None::<u64>, 0u64);
    for _ in 0..50_000 {
        let f = tracker.frames().recv().expect("frame");
        gaps += last.map_or(0, |l| f.frame_no - l - 1);
        last = Some(f.frame_no);
    }
    let rate = 50_000.0 / start.elapsed().as_secs_f64();
    let s = tracker.stop();
    println!(
        "pty sustained: {rate:.0} frames/s of {N} markers, {gaps} frame-number gaps seen, stats dropped {} overflow {} corrupt {}",
        s.dropped, s.overflow, s.corrupt
    );
    drop(emu);
}

/// utime + stime (clock ticks) of the thread named `name` in this process.
fn thread_ticks(name: &str) -> Option<u64> {
    for task in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
        if comm.trim() == name {
            let stat = std::fs::read_to_string(task.path().join("stat")).ok()?;
            let after = &stat[stat.rfind(')')? + 2..];
            let f: Vec<&str> = after.split_whitespace().collect();
            return Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?);
        }
    }
    None
}

/// CPU of the reader thread over 5 s: streaming a real tracker's 60 Hz, and with the device
/// silent (the reader blocks in read with a timeout and re-requests once per command timeout).
fn idle_cpu() {
    let (tracker, emu) = connect(Delivery::Latest, 60.0);
    for (what, silence) in [("streaming 60 Hz", false), ("device silent", true)] {
        if silence {
            while tracker.frames().try_recv().is_ok() {}
            emu.set_silent(true);
        }
        std::thread::sleep(Duration::from_millis(500));
        let (t0, c0) = (Instant::now(), thread_ticks("ndi-reader").unwrap_or(0));
        let f0 = tracker.stats().frames;
        std::thread::sleep(Duration::from_secs(5));
        let ticks = thread_ticks("ndi-reader").unwrap_or(0) - c0;
        let dt = t0.elapsed().as_secs_f64();
        let frames = tracker.stats().frames - f0;
        println!(
            "reader CPU, {what}: {:.2} % of one core ({ticks} ticks of 10 ms in {dt:.1} s, {frames} frames)",
            ticks as f64 * 1.0 / dt
        );
        while tracker.frames().try_recv().is_ok() {}
    }
    drop(tracker);
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench_parse(&mut c);
    bench_pty(&mut c);
    sustained();
    idle_cpu();
    c.final_summary();
}
