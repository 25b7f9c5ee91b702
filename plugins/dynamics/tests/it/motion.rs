//! Test motions shared by the integration tests and the benchmarks (`benches/dynamics.rs`
//! includes this file): a squat on flat feet.

use bip_dynamics::sim::Reference;
use bip_model::{Model, standing};

/// A squat with the soles flat on the ground: ankle dorsiflexion a, knee 2a, hip flexion a
/// (trunk upright), the pelvis lowered to keep the feet where they are. `a` goes 0 → `depth` →
/// 0 over `period` seconds, sampled at 100 Hz for `seconds`.
pub(crate) fn squat(depth: f64, period: f64, seconds: f64) -> Reference {
    let model = Model::bip2000();
    let mut data = model.new_data();
    let n = (seconds * 100.0) as usize + 1;
    let mut time = Vec::with_capacity(n);
    let mut postures = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 / 100.0;
        let a = 0.5 * depth * (1.0 - (std::f64::consts::TAU * t / period).cos());
        let mut q = standing();
        for (ankle, knee, hip) in [(1, 2, 3), (5, 6, 7)] {
            q[ankle] = -a;
            q[knee] = 2.0 * a;
            q[hip] = -a;
        }
        q[16] = 2.0 * 0.41 * (a.cos() - 1.0);
        model.forward_kinematics(&mut data, &q);
        for tag in [19, 20] {
            let sole = model.point_position(&data, &q, &model.tag_point(tag));
            assert!(
                sole.coords.norm() > 0.1 && sole.y.abs() < 1e-9,
                "sole at {sole}"
            );
        }
        time.push(t);
        postures.push(q);
    }
    Reference::new(time, postures).unwrap()
}
