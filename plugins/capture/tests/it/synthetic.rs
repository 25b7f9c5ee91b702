//! The synthetic walking subject: reproducibility, realism (limits, gait peaks, feet on the
//! ground), noise statistics, occlusion patterns, markers = FK of the truth.

use bip_capture::synthetic::{
    Occlusion, OcclusionWindow, SOLE_TAGS, Subject, SubjectConfig, SyntheticError,
};
use bip_model::{LimitSet, Model, NQ};
use nalgebra::Point3;

fn subject(config: SubjectConfig) -> Subject {
    Subject::new(Model::bip2000(), config).expect("valid configuration")
}

fn short() -> SubjectConfig {
    SubjectConfig {
        duration_s: 2.0,
        rate_hz: 100.0,
        ..SubjectConfig::default()
    }
}

#[test]
fn same_seed_same_frames_other_seed_other_noise() {
    let cfg = SubjectConfig {
        noise_std_m: 0.002,
        seed: 7,
        ..short()
    };
    let a: Vec<_> = subject(cfg.clone()).take(50).collect();
    let b: Vec<_> = subject(cfg.clone()).take(50).collect();
    assert_eq!(a, b);
    // Random access gives the same frame as the iterator.
    assert_eq!(subject(cfg.clone()).frame(33), a[33]);
    let c: Vec<_> = subject(SubjectConfig { seed: 8, ..cfg }).take(50).collect();
    assert_ne!(a[10].markers, c[10].markers);
}

#[test]
fn iterator_covers_duration_with_times_and_labels() {
    let s = subject(short());
    assert_eq!(s.len(), 200);
    let labels = s.labels();
    assert_eq!(labels.len(), 13);
    assert_eq!(&labels[0], "T01");
    assert_eq!(&labels[12], "T19");
    let frames: Vec<_> = s.collect();
    assert_eq!(frames.len(), 200);
    assert_eq!(frames[150].frame_no, 150);
    assert!((frames[150].time - 1.5).abs() < 1e-12);
}

#[test]
fn every_coordinate_stays_within_the_human_limits() {
    let s = subject(SubjectConfig {
        treadmill: true,
        ..short()
    });
    let model = Model::bip2000();
    let limits = model.limits(LimitSet::Human);
    for i in 0..s.len() {
        let q = s.truth(i);
        for j in 0..NQ {
            assert!(
                limits[j].contains(q[j]),
                "{} = {} at frame {i}",
                model.q_name(j),
                q[j]
            );
        }
    }
}

#[test]
fn gait_has_normal_peaks_and_the_left_leg_follows_half_a_cycle_later() {
    let s = subject(SubjectConfig {
        rate_hz: 600.0,
        ..short()
    });
    let period = 1.0 / s.stride_hz();
    let n = (period * 600.0) as u64;
    let deg = |v: f64| v.to_degrees();
    let (mut hip_flex, mut hip_ext, mut knee, mut plantar) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        let q = s.truth(i);
        hip_flex = hip_flex.max(deg(-q[3]));
        hip_ext = hip_ext.max(deg(q[3]));
        knee = knee.max(deg(q[2]));
        plantar = plantar.max(deg(q[1]));
        let later = s.truth_at(i as f64 / 600.0 + period / 2.0);
        for (r, l) in [(1, 5), (2, 6), (3, 7)] {
            assert!((q[r] - later[l]).abs() < 1e-9, "q{} vs q{}", r + 1, l + 1);
        }
    }
    assert!((25.0..=35.0).contains(&hip_flex), "hip flexion {hip_flex}");
    assert!((6.0..=14.0).contains(&hip_ext), "hip extension {hip_ext}");
    assert!((58.0..=72.0).contains(&knee), "knee {knee}");
    assert!(
        (18.0..=30.0).contains(&plantar),
        "plantar flexion {plantar}"
    );
}

/// Lowest sole point of each foot at posture `q`.
fn foot_heights(model: &Model, q: &bip_model::Q) -> (f64, f64) {
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, q);
    let (mut right, mut left) = (f64::INFINITY, f64::INFINITY);
    for tag in SOLE_TAGS {
        let y = model.point_position(&data, q, &model.tag_point(tag - 1)).y;
        if tag <= 4 || tag == 20 {
            right = right.min(y);
        } else {
            left = left.min(y);
        }
    }
    (right, left)
}

#[test]
fn feet_stay_on_the_ground_in_stance_and_never_sink() {
    let s = subject(SubjectConfig {
        rate_hz: 200.0,
        ..short()
    });
    let model = Model::bip2000();
    let period = 1.0 / s.stride_hz();
    let mut right_stance_max = 0.0f64;
    for i in 0..s.len() {
        let q = s.truth(i);
        let (right, left) = foot_heights(&model, &q);
        let lowest = right.min(left);
        assert!(
            lowest >= -0.01,
            "a foot is {lowest} m under the ground at frame {i}"
        );
        assert!(
            lowest <= 0.01,
            "both feet are off the ground ({lowest} m) at frame {i}"
        );
        let phase = (i as f64 / 200.0 / period).fract();
        // Mid-stance of the right leg: its foot carries the body.
        if (0.15..0.40).contains(&phase) {
            right_stance_max = right_stance_max.max(right.abs());
        }
    }
    assert!(
        right_stance_max < 0.01,
        "right foot lifts {right_stance_max} m in mid-stance"
    );
}

#[test]
fn the_stance_foot_does_not_skate_at_the_natural_speed() {
    let s = subject(SubjectConfig {
        rate_hz: 200.0,
        ..short()
    });
    let model = Model::bip2000();
    let mut data = model.new_data();
    let period = 1.0 / s.stride_hz();
    // The right ankle from 12 % to 45 % of the cycle (foot flat, single support).
    let ankle_x = |t: f64, data: &mut bip_model::Data| {
        let q = s.truth_at(t);
        model.forward_kinematics(data, &q);
        model.point_position(data, &q, &model.tag_point(4)).x
    };
    for cycle in 0..2 {
        let t0 = (cycle as f64 + 0.12) * period;
        let t1 = (cycle as f64 + 0.45) * period;
        let slide = ankle_x(t1, &mut data) - ankle_x(t0, &mut data);
        assert!(slide.abs() < 0.015, "stance ankle slides {slide} m");
    }
}

#[test]
fn noise_free_markers_are_the_forward_kinematics_of_the_truth() {
    let mut s = subject(short());
    let model = Model::bip2000();
    let mut data = model.new_data();
    for i in [0, 17, 123] {
        let frame = s.frame(i);
        let q = s.truth(i);
        model.forward_kinematics(&mut data, &q);
        for (k, tag) in bip_capture::synthetic::REPORT_TAGS.iter().enumerate() {
            let expected = model.point_position(&data, &q, &model.tag_point(tag - 1));
            let got = frame.markers[k].expect("no occlusion");
            assert!((got - expected).norm() < 1e-12);
        }
        // The dimensions are the subject's, not the nominal ones.
        assert_eq!(q[21..25], bip_capture::synthetic::DEFAULT_DIMS);
    }
}

#[test]
fn noise_has_the_requested_mean_and_standard_deviation() {
    let std = 0.003;
    let mut noisy = subject(SubjectConfig {
        noise_std_m: std,
        seed: 3,
        ..short()
    });
    let mut clean = subject(short());
    let (mut sum, mut sum2, mut n) = (0.0, 0.0, 0.0);
    for i in 0..200 {
        let (a, b) = (noisy.frame(i), clean.frame(i));
        for (p, r) in a.markers.iter().zip(&b.markers) {
            let d: Point3<f64> = (p.unwrap() - r.unwrap()).into();
            for c in d.coords.iter() {
                sum += c;
                sum2 += c * c;
                n += 1.0;
            }
        }
    }
    let mean = sum / n;
    let sd = (sum2 / n - mean * mean).sqrt();
    // 7800 samples: the standard error of the mean is std/88, that of the sd about 0.8 %.
    assert!(mean.abs() < 4.0 * std / n.sqrt(), "mean {mean}");
    assert!((sd / std - 1.0).abs() < 0.04, "sd {sd}");
}

#[test]
fn occlusion_patterns_are_honoured() {
    let pattern = Occlusion::All(vec![
        Occlusion::Hidden(vec!["T16".into()]),
        Occlusion::Windows(vec![OcclusionWindow::new("T05", 0.5, 0.8)]),
    ]);
    let s = subject(SubjectConfig {
        occlusion: pattern,
        ..short()
    });
    let labels = s.labels();
    let t16 = labels.iter().position(|l| l == "T16").unwrap();
    let t05 = labels.iter().position(|l| l == "T05").unwrap();
    for f in s {
        assert!(f.markers[t16].is_none());
        let in_window = (50..80).contains(&f.frame_no);
        assert_eq!(f.markers[t05].is_none(), in_window, "frame {}", f.frame_no);
        assert_eq!(f.visible(), 12 - in_window as usize);
    }
}

#[test]
fn random_gaps_are_seeded_and_have_the_expected_share_of_hidden_frames() {
    let gaps = Occlusion::RandomGaps {
        gaps_per_s: 0.5,
        min_s: 0.1,
        max_s: 0.3,
    };
    let cfg = SubjectConfig {
        occlusion: gaps,
        duration_s: 60.0,
        rate_hz: 50.0,
        ..short()
    };
    let a = subject(cfg.clone());
    let b = subject(cfg.clone());
    let c = subject(SubjectConfig { seed: 99, ..cfg });
    let mut hidden = 0usize;
    let mut differs = false;
    for k in 0..13 {
        assert_eq!(
            a.occlusion_plan().intervals(k),
            b.occlusion_plan().intervals(k)
        );
        differs |= a.occlusion_plan().intervals(k) != c.occlusion_plan().intervals(k);
    }
    assert!(differs);
    let frames: Vec<_> = a.collect();
    for f in &frames {
        hidden += 13 - f.visible();
    }
    // Each gap hides 0.2 s on average, one start per 2 s of visible time: ~9 % of frames.
    let share = hidden as f64 / (13.0 * frames.len() as f64);
    assert!((0.05..0.14).contains(&share), "hidden share {share}");
}

#[test]
fn walking_advances_at_the_speed_and_the_treadmill_stays_in_place() {
    let walk = subject(SubjectConfig {
        speed_mps: 1.1,
        ..short()
    });
    let x0 = walk.truth(0)[15];
    let x1 = walk.truth(200)[15];
    assert!(((x1 - x0) / 2.0 - 1.1).abs() < 0.02);
    let mill = subject(SubjectConfig {
        treadmill: true,
        ..short()
    });
    assert!((0..200).all(|i| mill.truth(i)[15].abs() < 0.02));
}

#[test]
fn bad_configurations_are_clear_errors() {
    let model = Model::bip2000();
    let bad_tag = SubjectConfig {
        tags: vec![1, 26],
        ..short()
    };
    assert!(matches!(
        Subject::new(model.clone(), bad_tag),
        Err(SyntheticError::UnknownTag { tag: 26, .. })
    ));
    let twice = SubjectConfig {
        tags: vec![5, 5],
        ..short()
    };
    assert!(matches!(
        Subject::new(model.clone(), twice),
        Err(SyntheticError::DuplicateTag { tag: 5 })
    ));
    let rate = SubjectConfig {
        rate_hz: f64::NAN,
        ..short()
    };
    assert!(matches!(
        Subject::new(model.clone(), rate),
        Err(SyntheticError::InvalidParameter {
            field: "rate_hz",
            ..
        })
    ));
    let unknown = SubjectConfig {
        occlusion: Occlusion::Hidden(vec!["T03".into()]),
        ..short()
    };
    assert!(matches!(
        Subject::new(model, unknown),
        Err(SyntheticError::UnknownMarker { .. })
    ));
}
