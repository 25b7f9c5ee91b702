//! Fuzzer for the C3D (with its force plates), TRC and journal readers (stable Rust, no
//! cargo-fuzz): mutates the real sample files for a time budget and checks that every read
//! returns (Ok or Err) without a panic,
//! without a hang (a read over 2 s is a finding) and without allocating more than a bound
//! proportional to the input (never trusting a count from a header).
//!
//! `cargo run -p bip_capture --no-default-features --example fuzz_readers -- c3d 600 [SEED]`
//! (target `c3d`, `trc` or `journal`, seconds). Findings are saved to `fuzz-findings/`; replay one with
//! `... --example fuzz_readers -- c3d --replay FILE`. See docs/fuzzing.md.

// A counting allocator needs `unsafe impl GlobalAlloc`; it only forwards to the system allocator.
#![allow(unsafe_code)]

mod mutate;

use bip_capture::files::{Format, ReadOptions, c3d, read_bytes};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(l.size(), Ordering::Relaxed) + l.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: `p` came from `System.alloc` with this layout.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Peak memory a read may use: the reader's structures are a bounded multiple of the input.
fn allocation_bound(input: usize) -> usize {
    64 * input + (8 << 20)
}

fn samples(dir: &Path, format: Format, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            samples(&p, format, out);
        } else if Format::from_path(&p) == Some(format)
            && p.metadata().is_ok_and(|m| m.len() <= 600_000)
        {
            out.push(p);
        }
    }
}

/// Journals written by the recorder (there are none in the shared data): 3 sizes, gaps, misses.
fn journals() -> Vec<Vec<u8>> {
    use bip_capture::MarkerFrame;
    use bip_capture::recorder::Recorder;
    let dir = tempfile::tempdir().expect("temp dir");
    [(3usize, 20u64), (19, 200), (40, 50)]
        .iter()
        .map(|&(n, frames)| {
            let labels: std::sync::Arc<[String]> =
                (0..n).map(|i| format!("M{i}")).collect::<Vec<_>>().into();
            let path = dir.path().join(format!("{n}.journal"));
            let mut rec = Recorder::create(&path, labels.clone(), 600.0).expect("journal");
            for i in (0..frames).filter(|i| i % 17 != 5) {
                let mut f = MarkerFrame::empty(labels.clone(), i as f64 / 600.0, i);
                for (m, slot) in f
                    .markers
                    .iter_mut()
                    .enumerate()
                    .filter(|(m, _)| !(*m as u64 + i).is_multiple_of(4))
                {
                    *slot = Some(nalgebra::Point3::new(i as f64, m as f64, 1.0));
                }
                rec.push(&f).expect("push");
            }
            drop(rec);
            std::fs::read(&path).expect("read journal")
        })
        .collect()
}

/// One read; a C3D's force plates too.
fn read(input: &[u8], format: Format, opts: &ReadOptions) -> bool {
    match read_bytes(input, format, opts) {
        Ok(rec) if format == Format::C3d => c3d::force_plates(input, &rec).is_ok(),
        Ok(_) => true,
        Err(_) => false,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let format = match args.get(1).map(String::as_str) {
        Some("c3d") => Format::C3d,
        Some("trc") => Format::Trc,
        Some("journal") => Format::Journal,
        _ => {
            eprintln!("usage: fuzz_readers c3d|trc|journal SECONDS [SEED]");
            std::process::exit(2);
        }
    };
    if args.get(2).map(String::as_str) == Some("--replay") {
        // Replays one saved finding with the default panic message.
        for f in &args[3..] {
            let bytes = std::fs::read(f).unwrap_or_default();
            println!(
                "{f}: {:?}",
                read_bytes(&bytes, format, &ReadOptions::default()).map(|r| r.frames.len())
            );
        }
        return;
    }
    let seconds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(60);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let data = std::env::var_os("BIPMIRROR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    let mut corpus_paths = Vec::new();
    samples(&data, format, &mut corpus_paths);
    corpus_paths.sort();
    let mut corpus: Vec<Vec<u8>> = corpus_paths
        .iter()
        .filter_map(|p| std::fs::read(p).ok())
        .collect();
    if format == Format::Journal {
        corpus = journals();
    }
    if corpus.is_empty() {
        eprintln!("no {format:?} samples under {}", data.display());
        std::process::exit(2);
    }
    let findings = Path::new("fuzz-findings");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hot = if format == Format::C3d { 2048 } else { 600 };
    let opts = ReadOptions::default();
    std::panic::set_hook(Box::new(|_| {}));
    let start = Instant::now();
    let budget = Duration::from_secs(seconds);
    let (mut execs, mut ok, mut found) = (0u64, 0u64, 0u64);
    let (mut slowest, mut worst_ratio) = (Duration::ZERO, 0.0f64);
    let mut last_report = Instant::now();
    let (mut slowest_input, mut worst_input) = (Vec::new(), Vec::new());
    while start.elapsed() < budget {
        let base = &corpus[rand::Rng::random_range(&mut rng, 0..corpus.len())];
        let mut input = base.clone();
        mutate::mutate(&mut rng, &mut input, hot, format != Format::C3d);
        let live_before = LIVE.load(Ordering::Relaxed);
        PEAK.store(live_before, Ordering::Relaxed);
        let t = Instant::now();
        let result = std::panic::catch_unwind(|| read(&input, format, &opts));
        let took = t.elapsed();
        let used = PEAK.load(Ordering::Relaxed).saturating_sub(live_before);
        execs += 1;
        // The slowest and the most allocating inputs are kept for study (not findings).
        if took > slowest {
            slowest = took;
            slowest_input = input.clone();
        }
        let ratio = used as f64 / allocation_bound(input.len()) as f64;
        if ratio > worst_ratio {
            worst_ratio = ratio;
            worst_input = input.clone();
        }
        let problem = match result {
            Err(_) => Some("panic"),
            Ok(_) if took > Duration::from_secs(2) => Some("slow"),
            Ok(_) if used > allocation_bound(input.len()) => Some("alloc"),
            Ok(good) => {
                ok += u64::from(good);
                None
            }
        };
        if let Some(kind) = problem {
            found += 1;
            let _ = std::fs::create_dir_all(findings);
            let path =
                findings.join(format!("{format:?}-{kind}-{seed}-{execs}.bin").to_lowercase());
            let _ = std::fs::write(&path, &input);
            eprintln!(
                "finding: {kind} ({} bytes, {took:?}, {used} bytes allocated) saved to {}",
                input.len(),
                path.display()
            );
        }
        if last_report.elapsed() > Duration::from_secs(60) {
            eprintln!(
                "{:>5} s: {execs} execs, {ok} read ok, {found} findings",
                start.elapsed().as_secs()
            );
            last_report = Instant::now();
        }
    }
    println!(
        "target {format:?}: {} s, {execs} executions ({ok} read ok, {} rejected), {found} findings, slowest read {:.1} ms, peak allocation {:.2} of the bound (64 × input + 8 MiB), largest single allocation {} bytes, corpus {} files",
        start.elapsed().as_secs(),
        execs - ok - found,
        slowest.as_secs_f64() * 1e3,
        worst_ratio,
        LARGEST.load(Ordering::Relaxed),
        corpus.len()
    );
    let _ = std::fs::create_dir_all(findings);
    let name = |kind: &str| findings.join(format!("{format:?}-{kind}-{seed}.bin").to_lowercase());
    let _ = std::fs::write(name("slowest"), &slowest_input);
    let _ = std::fs::write(name("peak"), &worst_input);
    if found > 0 {
        std::process::exit(1);
    }
}
