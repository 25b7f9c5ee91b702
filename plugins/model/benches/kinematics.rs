//! FK + positions + Jacobian of the report's 13 tags at a walking-like posture.

use std::hint::black_box;

use bip_model::{MarkerSet, Model, NQ, standing};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point3;

fn fk_and_jacobian(c: &mut Criterion) {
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
    c.bench_function("fk_positions_jacobian_report13", |b| {
        b.iter(|| {
            model.forward_kinematics(&mut data, black_box(&q));
            model.points_jacobian(&data, &q, set.points(), &mut pos, &mut jac);
            black_box(&jac);
        })
    });
    c.bench_function("fk_only", |b| {
        b.iter(|| model.forward_kinematics(&mut data, black_box(&q)))
    });
}

criterion_group!(benches, fk_and_jacobian);
criterion_main!(benches);
