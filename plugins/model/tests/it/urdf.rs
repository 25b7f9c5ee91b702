//! The exported URDF, loaded by an independent implementation (the `k` crate), puts every tag
//! where our kinematics does, at random postures and non-nominal dimensions.

use bip_model::{LimitSet, Model, with_dims};
use rand::Rng;

use crate::common::{random_q, rng};

#[test]
fn k_places_the_tags_where_we_do() {
    let model = Model::bip2000();
    let dims = [0.12, 0.44, 0.43, 0.07];
    let text = bip_model::urdf::export(&model, dims);
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bip2000-test.urdf");
    std::fs::write(&path, &text).expect("write the URDF");
    let chain = k::Chain::<f64>::from_urdf_file(&path).expect("k loads the URDF");
    // 15 joints and 6 pelvis DOF.
    assert_eq!(chain.dof(), 21);
    let limits = model.limits(LimitSet::Robot);
    let mut data = model.new_data();
    let mut rng = rng(11);
    let mut worst = 0.0f64;
    for _ in 0..30 {
        let mut q = with_dims(&random_q(&mut rng), dims);
        for (i, b) in limits.iter().enumerate().take(15) {
            q[i] = rng.random_range(b.lo..b.hi);
        }
        for (i, v) in q.iter().enumerate().take(21) {
            let node = chain
                .find(model.q_name(i))
                .unwrap_or_else(|| panic!("no joint {}", model.q_name(i)));
            node.set_joint_position(*v)
                .unwrap_or_else(|e| panic!("{}: {e}", model.q_name(i)));
        }
        chain.update_transforms();
        model.forward_kinematics(&mut data, &q);
        for t in 0..model.n_tags() {
            let name = format!("{}_fixed", model.tag_name(t));
            let node = chain
                .find(&name)
                .unwrap_or_else(|| panic!("no joint {name}"));
            let theirs = node
                .world_transform()
                .expect("transforms updated")
                .translation
                .vector;
            let ours = model.point_position(&data, &q, &model.tag_point(t));
            for c in 0..3 {
                worst = worst.max((theirs[c] - ours[c]).abs());
            }
        }
    }
    assert!(worst < 1e-9, "largest tag difference {worst} m");
}

#[test]
fn urdf_names_joints_by_q_and_has_inertias() {
    let model = Model::bip2000();
    let text = bip_model::urdf::export(&model, bip_model::NOMINAL_DIMS);
    for i in 0..21 {
        assert!(
            text.contains(&format!(r#"<joint name="{}""#, model.q_name(i))),
            "q{}",
            i + 1
        );
    }
    for t in 1..=25 {
        assert!(text.contains(&format!(r#"<link name="T{t:02}"/>"#)));
    }
    assert_eq!(text.matches("<inertial>").count(), 16);
    assert!(text.contains(r#"name="q20_pelvis_yaw" type="continuous""#));
    assert!(!text.contains("unused_13"));
    // Stick-figure visuals: femur and tibia sticks at the nominal 0.41 m, none to the floor.
    assert_eq!(text.matches(r#"length="0.41"/>"#).count(), 4);
    assert!(!text.contains(r#"length="0.903"#));
}
