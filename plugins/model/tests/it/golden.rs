//! Forward kinematics against the independent golden vectors, and the centre of mass.

use std::path::PathBuf;

use bip_model::{Model, NQ, Q, standing};

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/golden/bip2000-fk.json")
}

fn golden_cases() -> Vec<(Q, Vec<(String, [f64; 3])>)> {
    let path = golden_path();
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "golden FK file {} is needed by this test and cannot be read: {e}",
            path.display()
        )
    });
    let json: serde_json::Value = serde_json::from_str(&text).expect("golden file is JSON");
    let cases = json["cases"]
        .as_array()
        .expect("golden file has a `cases` array");
    cases
        .iter()
        .map(|c| {
            let qv: Vec<f64> = serde_json::from_value(c["q"].clone()).expect("q is a number list");
            let q: Q = qv.try_into().expect("q has 25 entries");
            let tags = c["tags"]
                .as_object()
                .expect("tags is an object")
                .iter()
                .map(|(k, v)| {
                    (
                        k.clone(),
                        serde_json::from_value(v.clone()).expect("tag is [x, y, z]"),
                    )
                })
                .collect();
            (q, tags)
        })
        .collect()
}

#[test]
fn all_tags_match_the_golden_postures() {
    let model = Model::bip2000();
    let mut data = model.new_data();
    let cases = golden_cases();
    assert_eq!(cases.len(), 20);
    let mut worst = 0.0f64;
    for (k, (q, tags)) in cases.iter().enumerate() {
        assert_eq!(tags.len(), 25, "case {k}");
        model.forward_kinematics(&mut data, q);
        for (name, want) in tags {
            let t = model
                .tag_index(name)
                .unwrap_or_else(|| panic!("unknown tag {name}"));
            let p = model.point_position(&data, q, &model.tag_point(t));
            let err = (0..3).map(|c| (p[c] - want[c]).abs()).fold(0.0, f64::max);
            worst = worst.max(err);
            assert!(err < 1e-9, "case {k} tag {name}: got {p:?}, want {want:?}");
        }
    }
    assert!(worst < 1e-9);
}

#[test]
fn centre_of_mass_and_mass_at_zero() {
    let model = Model::bip2000();
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, &standing());
    let com = model.center_of_mass(&data);
    let want = [-0.0219, 1.0110, 0.0041];
    for c in 0..3 {
        assert!((com[c] - want[c]).abs() < 5e-5, "COM {com:?} vs {want:?}");
    }
    assert!((model.total_mass() - 104.81).abs() < 1e-9);
    assert_eq!(NQ, 25);
}
