//! FK + positions + Jacobian of the report's 13 tags at a walking-like posture, and FK alone.
//!
//! Measured twice: wall-clock time (criterion's default) and the thread's CPU time, which is
//! far less disturbed when other processes share the cores.

use std::hint::black_box;
use std::time::Duration;

use bip_model::{MarkerSet, Model, NQ, standing};
use cpu_time::ThreadTime;
use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point3;

/// Thread CPU time as a criterion measurement.
struct ThreadCpu;

static WALL: WallTime = WallTime;

impl Measurement for ThreadCpu {
    type Intermediate = ThreadTime;
    type Value = Duration;
    fn start(&self) -> ThreadTime {
        ThreadTime::now()
    }
    fn end(&self, i: ThreadTime) -> Duration {
        i.elapsed()
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

fn kinematics<M: Measurement>(c: &mut Criterion<M>, clock: &str) {
    let model = Model::bip2000();
    let set = MarkerSet::report13(&model);
    let mut data = model.new_data();
    let mut q = standing();
    q[2] = 0.3;
    q[3] = -0.4;
    q[6] = 0.1;
    q[7] = 0.2;
    q[19] = 0.5;
    let mut pos = vec![Point3::origin(); set.len()];
    let mut jac = vec![[0.0; NQ]; 3 * set.len()];
    let mut group = c.benchmark_group(clock);
    group.bench_function("fk_positions_jacobian_report13", |b| {
        b.iter(|| {
            model.forward_kinematics(&mut data, black_box(&q));
            model.points_jacobian(&data, &q, set.points(), &mut pos, &mut jac);
            black_box(&jac);
        })
    });
    group.bench_function("fk_only", |b| {
        b.iter(|| model.forward_kinematics(&mut data, black_box(&q)))
    });
    group.finish();
}

fn wall(c: &mut Criterion) {
    kinematics(c, "wall");
}

fn cpu(c: &mut Criterion<ThreadCpu>) {
    kinematics(c, "thread_cpu");
}

criterion_group!(wall_clock, wall);
criterion_group! {
    name = cpu_clock;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = cpu
}
criterion_main!(wall_clock, cpu_clock);
