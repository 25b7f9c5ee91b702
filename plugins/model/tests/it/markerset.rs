//! Marker sets: built-in tag sets, a user skin-marker set, label resolution and errors.

use bip_model::{MarkerSet, MarkerSetError, Model, standing};

fn labels(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

fn asset(name: &str) -> String {
    let dir = crate::common::package_dir().join("../../assets/markersets");
    dir.join(name).to_string_lossy().into_owned()
}

#[test]
fn built_in_sets_are_the_report_tags() {
    let model = Model::bip2000();
    let r13 = MarkerSet::report13(&model);
    let want = [1, 2, 5, 6, 7, 8, 9, 10, 11, 12, 16, 18, 19];
    assert_eq!(r13.len(), 13);
    for (i, t) in want.iter().enumerate() {
        assert_eq!(r13.labels()[i], format!("T{t:02}"));
        assert_eq!(r13.points()[i], model.tag_point(t - 1));
    }
    let all = MarkerSet::all19(&model);
    assert_eq!(all.len(), 19);
    assert_eq!(all.index_of("T19"), Some(18));
    assert_eq!(all.index_of("T20"), None);
}

#[test]
fn resolve_maps_input_labels_and_ignores_extras() {
    let model = Model::bip2000();
    let r13 = MarkerSet::report13(&model);
    let mut input: Vec<String> = r13.labels().iter().rev().cloned().collect();
    input.insert(3, "EXTRA".into());
    let map = r13.resolve(&input).unwrap();
    assert_eq!(map.len(), 14);
    assert_eq!(map[0], Some(12));
    assert_eq!(map[3], None);
    assert_eq!(map[13], Some(0));
}

#[test]
fn missing_required_marker_is_an_error() {
    let model = Model::bip2000();
    let r13 = MarkerSet::report13(&model);
    let input: Vec<String> = r13
        .labels()
        .iter()
        .filter(|l| *l != "T07" && *l != "T16")
        .cloned()
        .collect();
    match r13.resolve(&input) {
        Err(MarkerSetError::MissingRequired { missing }) => {
            assert_eq!(missing, labels(&["T07", "T16"]))
        }
        other => panic!("unexpected {other:?}"),
    }
    let mut dup: Vec<String> = r13.labels().to_vec();
    dup.push("T01".into());
    assert!(matches!(
        r13.resolve(&dup),
        Err(MarkerSetError::DuplicateLabel { .. })
    ));
}

#[test]
fn skin_example_loads_and_places_markers_beside_the_joints() {
    let model = Model::bip2000();
    let set = MarkerSet::load(asset("skin_example.ron"), &model).expect("example set loads");
    assert_eq!(set.len(), 16);
    let q = standing();
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, &q);
    let at = |label: &str| {
        let i = set.index_of(label).unwrap();
        model.point_position(&data, &q, &set.points()[i])
    };
    // Lateral knee and ankle markers: 5 and 4.5 cm outside the joint centres (T06, T09, T05).
    let knee = model.point_position(&data, &q, &model.tag_point(5));
    assert!((at("RKNE") - knee - nalgebra::Vector3::new(0.0, 0.0, 0.05)).norm() < 1e-12);
    let lknee = model.point_position(&data, &q, &model.tag_point(8));
    assert!((at("LKNE") - lknee - nalgebra::Vector3::new(0.0, 0.0, -0.05)).norm() < 1e-12);
    let ankle = model.point_position(&data, &q, &model.tag_point(4));
    assert!((at("RANK") - ankle - nalgebra::Vector3::new(0.0, 0.0, 0.045)).norm() < 1e-12);
    // Toes forward, heels back, ASIS in front of the pelvis, C7 behind the trunk.
    assert!(at("RTOE").x > 0.1 && at("RHEE").x < -0.1 && at("LTOE").z < 0.0);
    assert!(at("RASI").x > 0.05 && at("RASI").z > 0.1 && at("LASI").z < -0.1);
    assert!(at("C7").x < -0.05 && at("C7").y > 1.5 && at("CLAV").x > 0.05);
    // Optional markers may be absent.
    let input: Vec<String> = set
        .labels()
        .iter()
        .filter(|l| !l.ends_with("THI"))
        .cloned()
        .collect();
    assert!(set.resolve(&input).is_ok());
}

#[test]
fn bad_set_files_are_clear_errors() {
    let model = Model::bip2000();
    let e = MarkerSet::from_ron_str(
        r#"(name: "x", markers: [Tag(label: "A", tag: "T99")])"#,
        &model,
    )
    .unwrap_err();
    assert!(
        matches!(&e, MarkerSetError::UnknownTag { label, tag } if label == "A" && tag == "T99"),
        "{e:?}"
    );
    assert!(e.to_string().contains("T99"));
    let e = MarkerSet::from_ron_str(
        r#"(name: "x", markers: [Attached(label: "K", frame: "r_knee", local: (0.0, 0.0, 0.05))])"#,
        &model,
    )
    .unwrap_err();
    assert!(
        matches!(&e, MarkerSetError::UnknownFrame { frame, .. } if frame == "r_knee"),
        "{e:?}"
    );
    let e = MarkerSet::from_ron_str(
        r#"(name: "x", markers: [Tag(label: "A", tag: "T01"), Tag(label: "A", tag: "T02")])"#,
        &model,
    )
    .unwrap_err();
    assert!(matches!(e, MarkerSetError::DuplicateLabel { .. }), "{e:?}");
    let e =
        MarkerSet::from_ron_str(r#"(name: "x", markers: [Tag(label: "A")])"#, &model).unwrap_err();
    assert!(
        matches!(&e, MarkerSetError::Parse { message, .. } if message.contains("tag")),
        "{e:?}"
    );
    let e = MarkerSet::from_ron_str(r#"(name: "x", markers: [])"#, &model).unwrap_err();
    assert!(matches!(e, MarkerSetError::Empty { .. }), "{e:?}");
    let e = MarkerSet::load(asset("no_such_set.ron"), &model).unwrap_err();
    assert!(matches!(e, MarkerSetError::Io { .. }), "{e:?}");
}

#[test]
fn from_tags_builds_a_set() {
    let model = Model::bip2000();
    let set = MarkerSet::from_tags(&model, "feet", &[0, 1, 2, 3]).unwrap();
    assert_eq!(set.labels().to_vec(), labels(&["T01", "T02", "T03", "T04"]));
    assert!(MarkerSet::from_tags(&model, "bad", &[25]).is_err());
}

/// Every built-in lab protocol loads, and its markers sit where the protocol puts them on a
/// standing BIP: pelvis markers at pelvis height, knee and ankle markers lateral of the joint
/// centres, heels behind and toes in front of the ankles, near the ground.
#[test]
fn lab_protocols_load_and_place_their_markers_anatomically() {
    let model = Model::bip2000();
    let q = standing();
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, &q);
    for name in ["plug-in-gait", "opensim-gait2354", "joint-centres"] {
        let set = MarkerSet::builtin(name, &model).expect("built in");
        assert_eq!(set.name(), name);
        let at = |label: &str| {
            let i = set
                .index_of(label)
                .unwrap_or_else(|| panic!("{name} lacks {label}"));
            model.point_position(&data, &q, &set.points()[i])
        };
        let (rasi, heel, toe) = match name {
            "plug-in-gait" => (at("RASI"), at("RHEE"), at("RTOE")),
            "opensim-gait2354" => (at("R.ASIS"), at("R.Heel"), at("R.Toe.Tip")),
            _ => (at("RASI"), at("RCAL"), at("RMT2")),
        };
        assert!(
            rasi.y > 0.95 && rasi.y < 1.05 && rasi.x > 0.0 && rasi.z > 0.08,
            "{name} {rasi}"
        );
        assert!(
            heel.x < -0.04 && toe.x > 0.1 && heel.y < 0.07 && toe.y < 0.07,
            "{name}"
        );
        assert!(
            heel.z > 0.05 && toe.z > 0.05,
            "{name}: right foot markers on the right"
        );
        for (i, w) in set.weights().iter().enumerate() {
            assert!(*w > 0.0 && set.placement_sd(i) > 0.0);
        }
    }
    let pig = MarkerSet::builtin("plug-in-gait", &model).unwrap();
    let knee = model.point_position(&data, &q, &model.tag_point(5));
    let rkne = model.point_position(&data, &q, &pig.points()[pig.index_of("RKNE").unwrap()]);
    assert!((rkne - knee - nalgebra::Vector3::new(0.0, 0.0, 0.06)).norm() < 1e-12);
    // Heel and toe markers follow the ankle height (affine in q25).
    let mut low = q;
    low[24] = 0.06;
    model.forward_kinematics(&mut data, &low);
    let i = pig.index_of("RTOE").unwrap();
    let toe_low = model.point_position(&data, &low, &pig.points()[i]);
    model.forward_kinematics(&mut data, &q);
    let toe = model.point_position(&data, &q, &pig.points()[i]);
    assert!(
        ((toe.y - toe_low.y) - 0.0).abs() < 1e-12,
        "the toe stays 2 cm above the sole"
    );
}

#[test]
fn labels_match_ignoring_case_and_a_vicon_subject_prefix() {
    let model = Model::bip2000();
    let pig = MarkerSet::builtin("plug-in-gait", &model).unwrap();
    assert_eq!(pig.index_of("Subject01:LASI"), pig.index_of("LASI"));
    assert_eq!(pig.index_of("lasi "), pig.index_of("LASI"));
    assert!(pig.index_of("A22:LHipAngles").is_none());
    let input = labels(&[
        "A22:RKNE",
        "A22:LKNE",
        "A22:RANK",
        "A22:LANK",
        "A22:RASI",
        "A22:LASI",
        "A22:RTOE",
        "A22:LTOE",
        "A22:SACR",
        "A22:LHipAngles",
    ]);
    let m = pig.matching(&input);
    assert!(m.fits(), "{m:?}");
    assert_eq!(m.found.len(), 9);
    assert_eq!(m.unused, ["A22:LHipAngles"]);
    assert!(m.missing_optional.contains(&"RTHI".to_string()));
    assert!(pig.resolve(&input).is_ok());
}

#[test]
fn the_protocol_is_detected_from_the_labels_and_a_misfit_says_what_is_lacking() {
    let model = Model::bip2000();
    let pig = labels(&[
        "RASI",
        "LASI",
        "SACR",
        "RTHI",
        "LTHI",
        "RKNE",
        "LKNE",
        "RTIB",
        "LTIB",
        "RANK",
        "LANK",
        "RTOE",
        "LTOE",
        "LHipAngles",
    ]);
    let d = MarkerSet::detect(&pig, &model);
    assert_eq!(d.set.as_ref().map(|s| s.name()), Some("plug-in-gait"));
    let jc = labels(&[
        "RASI", "LASI", "RPSI", "LPSI", "RTH1", "RCAL", "LCAL", "RMT1", "LMT1", "LHJC", "RHJC",
        "LKJC", "RKJC", "LAJC", "RAJC",
    ]);
    let d = MarkerSet::detect(&jc, &model);
    assert_eq!(d.set.as_ref().map(|s| s.name()), Some("joint-centres"));
    let tags: Vec<String> = (1..=19).map(|i| format!("T{i:02}")).collect();
    assert_eq!(
        MarkerSet::detect(&tags, &model).set.unwrap().name(),
        "all19"
    );
    let r13 = MarkerSet::report13(&model).labels().to_vec();
    assert_eq!(
        MarkerSet::detect(&r13, &model).set.unwrap().name(),
        "report13"
    );
    // A recording of another protocol: nothing fits; the closest set and its lacks are named.
    let odd = labels(&["RASI", "LASI", "RKNE", "LKNE", "HEAD1"]);
    let d = MarkerSet::detect(&odd, &model);
    assert!(d.set.is_none());
    assert_eq!(d.ranking[0].set, "plug-in-gait");
    let text = d.explain();
    assert!(
        text.contains("plug-in-gait") && text.contains("RANK"),
        "{text}"
    );
}
