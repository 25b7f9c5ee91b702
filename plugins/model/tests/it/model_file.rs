//! Malformed model files give errors that name the field.

use bip_model::{Model, ModelError};

fn source() -> String {
    let path = crate::common::package_dir().join("../../assets/models/bip2000.ron");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

fn broken(from: &str, to: &str) -> ModelError {
    let text = source();
    assert!(
        text.contains(from),
        "test edit {from:?} does not apply to the model file"
    );
    match Model::from_ron_str(&text.replacen(from, to, 1)) {
        Ok(_) => panic!("edit {from:?} -> {to:?} was accepted"),
        Err(e) => e,
    }
}

#[test]
fn the_shipped_file_is_valid() {
    let m = Model::from_ron_str(&source()).expect("assets/models/bip2000.ron is valid");
    assert_eq!(m.n_frames(), 24);
}

#[test]
fn missing_field_is_named() {
    let e = broken(
        r#"(name: "r_shank", antecedent: 9, "#,
        r#"(name: "r_shank", "#,
    );
    assert!(matches!(e, ModelError::Parse { .. }), "{e:?}");
    assert!(e.to_string().contains("antecedent"), "{e}");
}

#[test]
fn wrong_antecedent_is_named() {
    let e = broken(
        r#"(name: "r_shank", antecedent: 9,"#,
        r#"(name: "r_shank", antecedent: 12,"#,
    );
    assert!(
        matches!(&e, ModelError::BadAntecedent { field, antecedent: 12 }
            if field.contains("r_shank") && field.ends_with("antecedent")),
        "{e:?}"
    );
}

#[test]
fn wrong_q_index_is_named() {
    let e = broken(
        "joint: Revolute(q: 3, sign: -1.0)",
        "joint: Revolute(q: 26, sign: -1.0)",
    );
    assert!(
        matches!(&e, ModelError::BadQIndex { field, q: 26 }
            if field.contains("r_shank") && field.ends_with("joint.q")),
        "{e:?}"
    );
    let e = broken("r: (q: [(23, 1.0)])", "r: (q: [(0, 1.0)])");
    assert!(
        matches!(&e, ModelError::BadQIndex { field, q: 0 } if field.ends_with(".r.q[0]")),
        "{e:?}"
    );
}

#[test]
fn non_finite_number_is_named() {
    let e = broken(
        r#"(name: "trunk", antecedent: 22, alpha: -1.5707963267948966"#,
        r#"(name: "trunk", antecedent: 22, alpha: NaN"#,
    );
    assert!(
        matches!(&e, ModelError::NonFinite { field, value }
            if field.contains("trunk") && field.ends_with("alpha") && value.is_nan()),
        "{e:?}"
    );
    let e = broken("(mass: 48.0,", "(mass: inf,");
    assert!(
        matches!(&e, ModelError::NonFinite { field, .. } if field.ends_with("body.mass")),
        "{e:?}"
    );
}

#[test]
fn other_mistakes_are_named() {
    let e = broken(r#""q25_ankle_height","#, "");
    assert!(
        matches!(&e, ModelError::WrongCount { field, expected: 25, found: 24 } if field == "q_names"),
        "{e:?}"
    );
    let e = broken("sign: -1.0)", "sign: -2.0)");
    assert!(
        matches!(&e, ModelError::BadSign { field, .. } if field.ends_with("joint.sign")),
        "{e:?}"
    );
    let e = broken(
        r#"description: "right knee", frame: 10"#,
        r#"description: "right knee", frame: 24"#,
    );
    assert!(
        matches!(&e, ModelError::BadFrame { field, frame: 24 } if field.contains("T06")),
        "{e:?}"
    );
    let e = broken(r#"(name: "T02""#, r#"(name: "T01""#);
    assert!(
        matches!(&e, ModelError::Duplicate { name, .. } if name == "T01"),
        "{e:?}"
    );
    let e = broken("(lo: -0.21, hi: 0.21)", "(lo: 0.21, hi: -0.21)");
    assert!(
        matches!(&e, ModelError::Invalid { field, .. } if field == "limits.robot[0]"),
        "{e:?}"
    );
    let e = broken(
        "alpha: 0.0, theta: 0.0,",
        "alpha: 0.0, theta: 0.0, gamma: 1.0,",
    );
    assert!(e.to_string().contains("gamma"), "{e}");
}

/// A two-link planar arm in the same format: the engine is not BIP-specific.
fn tiny_model(body: &str) -> String {
    let names: Vec<String> = (1..=25).map(|i| format!("\"q{i}_x\"")).collect();
    let free = vec!["()"; 25].join(", ");
    format!(
        r#"(name: "arm", q_names: [{}],
            frames: [
                (name: "upper", antecedent: 0, alpha: 0.0, theta: 0.0, joint: Revolute(q: 1, sign: 1.0){body}),
                (name: "fore", antecedent: 1, r: (q: [(22, 1.0)]), alpha: 0.0, theta: 0.0, joint: Revolute(q: 2, sign: -1.0)),
            ],
            tags: [(name: "hand", description: "tip", frame: 2, local: ((c: 0.5), (), ()))],
            limits: (robot: [{free}], human: [{free}]))"#,
        names.join(", ")
    )
}

#[test]
fn a_different_tree_works_and_needs_a_mass() {
    let e = Model::from_ron_str(&tiny_model("")).unwrap_err();
    assert!(
        matches!(&e, ModelError::Invalid { reason, .. } if reason.contains("total mass")),
        "{e:?}"
    );
    let m = Model::from_ron_str(&tiny_model(", body: (mass: 2.0, com: (0.5, 0.0, 0.0))"))
        .expect("valid");
    let mut data = m.new_data();
    let mut q = [0.0; bip_model::NQ];
    q[0] = 0.3;
    q[1] = 0.5;
    q[21] = 1.0;
    m.forward_kinematics(&mut data, &q);
    let hand = m.point_position(&data, &q, &m.tag_point(0));
    // Upper arm of length q22 = 1 at angle q1, forearm 0.5 at q1 − q2.
    let want = [
        0.3f64.cos() + 0.5 * (-0.2f64).cos(),
        0.3f64.sin() + 0.5 * (-0.2f64).sin(),
    ];
    assert!(
        (hand.x - want[0]).abs() < 1e-12
            && (hand.y - want[1]).abs() < 1e-12
            && hand.z.abs() < 1e-12
    );
    let com = m.center_of_mass(&data);
    assert!((com.x - 0.5 * 0.3f64.cos()).abs() < 1e-12);
}
