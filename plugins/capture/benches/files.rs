//! Files and recorder figures: reading and writing a real walking C3D (walking2.c3d, 44 markers,
//! 1249 frames, 12 analog channels at 2000 Hz) and its 2 force plates, and the recorder's
//! per-frame push (19 markers, one write(2) per frame to a temporary journal, fdatasync every
//! 100 ms).
//!
//! `cargo bench -p bip_capture --no-default-features --bench files`

use bip_capture::MarkerFrame;
use bip_capture::files::{self, Format, ReadOptions, WriteOptions};
use bip_capture::recorder::Recorder;
use criterion::{Criterion, Throughput};
use nalgebra::Point3;
use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let path = std::env::var_os("BIPMIRROR_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"))
        .join("walking/opensim-core-c3d/walking2.c3d");
    if let Ok(bytes) = std::fs::read(&path) {
        let rec = files::read_bytes(&bytes, Format::C3d, &ReadOptions::default())
            .expect("walking2.c3d reads");
        let mut g = c.benchmark_group("c3d");
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function("read walking2.c3d", |b| {
            b.iter(|| {
                files::read_bytes(black_box(&bytes), Format::C3d, &ReadOptions::default())
                    .map(|r| r.frames.len())
            })
        });
        g.bench_function("write walking2 as C3D", |b| {
            b.iter(|| files::c3d::write(black_box(&rec), &WriteOptions::default()).map(|v| v.len()))
        });
        // Its 2 plates × 9992 analog samples: the wrenches, then every CoP and free moment.
        g.bench_function("force plates of walking2.c3d", |b| {
            b.iter(|| files::c3d::force_plates(black_box(&bytes), &rec).map(|p| p.n_samples()))
        });
        let plates = files::c3d::force_plates(&bytes, &rec).expect("walking2 plates");
        g.bench_function(
            "CoP and free moment of walking2's 19984 plate samples",
            |b| {
                b.iter(|| {
                    (0..plates.plates.len())
                        .flat_map(|k| (0..plates.n_samples()).map(move |s| (k, s)))
                        .filter_map(|(k, s)| black_box(&plates).sample(k, s)?.free_moment)
                        .count()
                })
            },
        );
        g.finish();
    } else {
        eprintln!("{} not found: C3D benchmarks skipped", path.display());
    }

    let labels: Arc<[String]> = (1..=19)
        .map(|i| format!("T{i:02}"))
        .collect::<Vec<_>>()
        .into();
    let dir = tempfile::tempdir().expect("temp dir");
    let mut rec =
        Recorder::create(&dir.path().join("bench.bipj"), labels.clone(), 600.0).expect("journal");
    let mut frame = MarkerFrame::empty(labels, 0.0, 0);
    for (i, m) in frame.markers.iter_mut().enumerate() {
        *m = Some(Point3::new(i as f64 * 0.01, 1.0, -0.2));
    }
    let mut g = c.benchmark_group("recorder");
    g.throughput(Throughput::Elements(1));
    g.bench_function("push 19 markers", |b| {
        b.iter(|| {
            frame.frame_no += 1;
            rec.push(black_box(&frame)).expect("push")
        })
    });
    g.finish();
    c.final_summary();
}
