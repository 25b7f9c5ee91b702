//! Our inverse dynamics against Pinocchio (`pin`) on the exported URDF: `rnea` and `crba` at
//! random states and two sets of body dimensions; forward dynamics inverts the inverse dynamics.

use std::io::Write;
use std::process::{Command, Stdio};

use bip_dynamics::InverseDynamics;
use bip_dynamics::rnea::NV;
use bip_model::{Model, NOMINAL_DIMS, Q, standing, with_dims};
use nalgebra::SMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random state: joints within ±0.8 rad, pelvis within ±1 m, rotations within ±π, joint rates
/// within ±3 rad/s (±1 m/s), accelerations within ±20 rad/s² (±5 m/s²).
fn random_state(rng: &mut impl Rng, dims: [f64; 4]) -> (Q, [f64; NV], [f64; NV]) {
    let mut q = with_dims(&standing(), dims);
    let mut qd = [0.0; NV];
    let mut qdd = [0.0; NV];
    for i in 0..NV {
        let translation = (15..18).contains(&i);
        q[i] = match i {
            0..15 => rng.random_range(-0.8..0.8),
            15..18 => rng.random_range(-1.0..1.0),
            _ => rng.random_range(-3.1..3.1),
        };
        let (vmax, amax) = if translation { (1.0, 5.0) } else { (3.0, 20.0) };
        qd[i] = rng.random_range(-vmax..vmax);
        qdd[i] = rng.random_range(-amax..amax);
    }
    (q, qd, qdd)
}

fn inf_norm(x: impl IntoIterator<Item = f64>) -> f64 {
    x.into_iter().fold(0.0, |m, v| m.max(v.abs()))
}

#[test]
fn rnea_and_crba_agree_with_pinocchio() {
    if !bip_testkit::python(&["pinocchio", "numpy"]) {
        return;
    }
    let model = Model::bip2000();
    let mut id = InverseDynamics::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/it/pinocchio_rnea.py");
    let dir = tempfile::tempdir().expect("temp dir");
    let mut compared = 0;
    for (k, dims) in [NOMINAL_DIMS, [0.125, 0.45, 0.38, 0.06]]
        .into_iter()
        .enumerate()
    {
        let urdf = dir.path().join(format!("bip2000-{k}.urdf"));
        std::fs::write(&urdf, bip_model::urdf::export(&model, dims)).expect("write the URDF");
        let states: Vec<_> = (0..120).map(|_| random_state(&mut rng, dims)).collect();
        let request = serde_json::json!({
            "urdf": urdf,
            "states": states.iter().map(|(q, v, a)| serde_json::json!({
                "q": &q[..NV], "v": v, "a": a,
            })).collect::<Vec<_>>(),
        });
        let mut child = Command::new("python3")
            .arg(&script)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run python3");
        child
            .stdin
            .take()
            .expect("stdin")
            .write_all(request.to_string().as_bytes())
            .expect("send the states");
        let out = child.wait_with_output().expect("python3 finishes");
        assert!(
            out.status.success(),
            "oracle failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let reply: serde_json::Value = serde_json::from_slice(&out.stdout).expect("oracle JSON");
        let numbers = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .expect("array")
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect()
        };
        for (s, (q, qd, qdd)) in states.iter().enumerate() {
            let theirs_tau = numbers(&reply["tau"][s]);
            let theirs_m = numbers(&reply["mass"][s]);
            let mut tau = [0.0; NV];
            id.rnea(&model, q, qd, qdd, &mut tau);
            let err = inf_norm(tau.iter().zip(&theirs_tau).map(|(a, b)| a - b));
            let scale = inf_norm(theirs_tau.iter().copied());
            assert!(
                err <= 1e-9 * scale,
                "state {s}, dims {dims:?}: τ differs by {err} (|τ| {scale})\nours   {tau:?}\ntheirs {theirs_tau:?}"
            );
            let mut m = SMatrix::<f64, NV, NV>::zeros();
            id.mass_matrix(&model, q, &mut m);
            let err = inf_norm((0..NV * NV).map(|e| m[(e / NV, e % NV)] - theirs_m[e]));
            let scale = inf_norm(theirs_m.iter().copied());
            assert!(
                err <= 1e-9 * scale,
                "state {s}, dims {dims:?}: M differs by {err} (|M| {scale})"
            );
            compared += 1;
        }
    }
    assert!(compared >= 200);
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics() {
    let model = Model::bip2000();
    let mut id = InverseDynamics::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    // Relative to what rounding allows: the mass matrix's condition number (up to 1e9 here: the
    // 1e-4 kg·m² ankle cardans beside 48 kg of trunk) times the machine epsilon.
    let mut worst = 0.0f64;
    let mut m = SMatrix::<f64, NV, NV>::zeros();
    for _ in 0..200 {
        let (q, qd, qdd) = random_state(&mut rng, NOMINAL_DIMS);
        let mut tau = [0.0; NV];
        id.rnea(&model, &q, &qd, &qdd, &mut tau);
        let mut back = [0.0; NV];
        id.forward_dynamics(&model, &q, &qd, &tau, &mut back);
        let err = inf_norm(back.iter().zip(&qdd).map(|(a, b)| a - b));
        id.mass_matrix(&model, &q, &mut m);
        let sv = m.singular_values();
        let cond = sv.max() / sv.min();
        worst = worst.max(err / inf_norm(qdd.iter().copied()) / (cond * f64::EPSILON));
    }
    assert!(
        worst < 10.0,
        "worst relative acceleration error {worst} × cond(M) × ε"
    );
}

#[test]
fn free_fall_accelerates_at_g() {
    let model = Model::bip2000();
    let mut id = InverseDynamics::new(&model);
    let mut qdd = [0.0; NV];
    let mut q = standing();
    q[3] = -0.4; // a bent hip: the fall is still pure translation
    id.forward_dynamics(&model, &q, &[0.0; NV], &[0.0; NV], &mut qdd);
    assert!((qdd[16] + 9.81).abs() < 1e-9, "{qdd:?}");
    assert!(
        inf_norm(
            qdd.iter()
                .enumerate()
                .filter(|(i, _)| *i != 16)
                .map(|(_, v)| *v)
        ) < 1e-9
    );
}
