//! The exported MJCF in MuJoCo (`pip install mujoco`): whole-body mass and centre of mass at its
//! default pose (the reference's 104.81 kg and (−0.0219, 1.0110, 0.0041) m), and `mj_inverse`
//! (contacts disabled) against our inverse dynamics plus the armature on the joint torques.

use std::io::Write;
use std::process::{Command, Stdio};

use bip_dynamics::InverseDynamics;
use bip_dynamics::rnea::NV;
use bip_model::{Joint, Model, NOMINAL_DIMS, Q, actuators, standing};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Pelvis origin and rotation, velocity of the origin and angular velocity (world) at `q`, `qd`.
fn pelvis(
    model: &Model,
    q: &Q,
    qd: &[f64; NV],
) -> (Vector3<f64>, Rotation3<f64>, Vector3<f64>, Vector3<f64>) {
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, q);
    let (mut v, mut w) = (Vector3::zeros(), Vector3::zeros());
    let mut j = 6;
    while j != 0 {
        let z = data.frame_rotation(j).column(2).into_owned();
        match model.frame(j).joint() {
            Joint::Prismatic { q, sign } => v += z * (sign * qd[q]),
            Joint::Revolute { q, sign } => {
                assert!((data.frame_origin(j) - data.frame_origin(6)).norm() < 1e-12);
                w += z * (sign * qd[q]);
            }
            Joint::Fixed => {}
        }
        j = model.frame(j).parent();
    }
    (
        data.frame_origin(6),
        Rotation3::from_matrix_unchecked(*data.frame_rotation(6)),
        v,
        w,
    )
}

#[test]
fn mujoco_agrees_on_mass_com_and_joint_torques() {
    if !bip_testkit::python(&["mujoco", "numpy"]) {
        return;
    }
    let model = Model::bip2000();
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("bip2000.xml");
    std::fs::write(
        &path,
        bip_model::mjcf::export(&model, NOMINAL_DIMS, 0.8, true).unwrap(),
    )
    .expect("write the MJCF");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut id = InverseDynamics::new(&model);
    let arm = actuators::armature();
    let mut states = Vec::new();
    let mut expected = Vec::new();
    for _ in 0..100 {
        let mut q = standing();
        let (mut qd, mut qdd) = ([0.0; NV], [0.0; NV]);
        for i in 0..NV {
            q[i] = rng.random_range(-0.6..0.6);
            qd[i] = rng.random_range(-2.0..2.0);
            qdd[i] = rng.random_range(-10.0..10.0);
        }
        // The pelvis's accelerations: 5-point differences of its analytic velocities along
        // q(t) = q + q̇ t + q̈ t²/2.
        let h = 1e-3;
        let at = |t: f64| {
            let mut qt = q;
            let mut qdt = qd;
            for i in 0..NV {
                qt[i] += qd[i] * t + 0.5 * qdd[i] * t * t;
                qdt[i] += qdd[i] * t;
            }
            pelvis(&model, &qt, &qdt)
        };
        let [m2, m1, p1, p2] = [-2.0, -1.0, 1.0, 2.0].map(|k| at(k * h));
        let a = (m2.2 - m1.2 * 8.0 + p1.2 * 8.0 - p2.2) / (12.0 * h);
        let dw = (m2.3 - m1.3 * 8.0 + p1.3 * 8.0 - p2.3) / (12.0 * h);
        let (o, r, v, w) = pelvis(&model, &q, &qd);
        let quat = UnitQuaternion::from_rotation_matrix(&r);
        let rt = r.inverse();
        states.push(serde_json::json!({
            "pos": o.as_slice(), "quat": [quat.w, quat.i, quat.j, quat.k],
            "v": v.as_slice(), "w": (rt * w).as_slice(),
            "a": a.as_slice(), "dw": (rt * dw).as_slice(),
            "q": &q[..15], "qd": &qd[..15], "qdd": &qdd[..15],
        }));
        let mut tau = [0.0; NV];
        id.rnea(&model, &q, &qd, &qdd, &mut tau);
        expected.push(std::array::from_fn::<f64, 15, _>(|i| {
            tau[i] + arm[i] * qdd[i]
        }));
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/it/mujoco_mjcf.py");
    let mut child = Command::new("python3")
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run python3");
    let request = serde_json::json!({ "mjcf": path, "states": states });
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
    let reply: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON reply");
    assert_eq!(
        (reply["nq"].as_u64(), reply["nv"].as_u64()),
        (Some(22), Some(21))
    );
    let mass = reply["mass"].as_f64().unwrap();
    assert!((mass - 104.81).abs() < 1e-9, "mass {mass}");
    let com: Vec<f64> = serde_json::from_value(reply["com"].clone()).unwrap();
    for (c, r) in com.iter().zip([-0.0219, 1.0110, 0.0041]) {
        assert!((c - r).abs() < 5e-5, "COM {com:?}");
    }
    let tau: Vec<[f64; 15]> = serde_json::from_value(reply["tau"].clone()).unwrap();
    assert_eq!(tau.len(), expected.len());
    for (k, (m, e)) in tau.iter().zip(&expected).enumerate() {
        let scale = e.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        for i in 0..15 {
            assert!(
                (m[i] - e[i]).abs() <= 1e-6 * scale,
                "state {k}, q{}: MuJoCo {} vs ours {}",
                i + 1,
                m[i],
                e[i]
            );
        }
    }
}
