//! Forward kinematics against the independent golden vectors, and the centre of mass.

use std::path::PathBuf;

use bip_model::{Model, NQ, Q, standing};

/// The shared data directory: `BIPMIRROR_DATA`, or `shared/data` beside the checkout.
fn golden_path() -> PathBuf {
    std::env::var_os("BIPMIRROR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::common::package_dir().join("../../../shared/data"))
        .join("golden/bip2000-fk.json")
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

#[test]
fn body_centres_and_com_inertias_match_the_reference_table() {
    // Reference 1.4 (derived there from DynamicData.maple): COM in world and the diagonal of
    // the COM inertia in world axes at q = 0, for frames 6 (pelvis), 9 (R thigh), 10 (R shank),
    // 12 (R foot) and 23 (trunk).
    let rows: [(usize, [f64; 3], [f64; 3]); 5] = [
        (6, [-0.068, 0.891, 0.0], [0.049, 0.099, 0.088]),
        (9, [-0.005, 0.743, 0.155], [0.109, 0.038, 0.101]),
        (10, [-0.028, 0.341, 0.110], [0.073, 0.015, 0.068]),
        (12, [0.019, 0.024, 0.110], [0.002, 0.019, 0.021]),
        (23, [-0.013, 1.436, 0.009], [2.873, 1.248, 2.379]),
    ];
    let model = Model::bip2000();
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, &standing());
    for (j, com, diag) in rows {
        let body = model.frame(j).body();
        let r = data.frame_rotation(j);
        let g = data.frame_origin(j) + r * body.com;
        let i_world = r * body.inertia_com() * r.transpose();
        for c in 0..3 {
            assert!(
                (g[c] - com[c]).abs() < 6e-4,
                "frame {j} COM {g:?} vs {com:?}"
            );
            assert!(
                (i_world[(c, c)] - diag[c]).abs() < 6e-4,
                "frame {j} inertia {i_world} vs {diag:?}"
            );
        }
    }
}
