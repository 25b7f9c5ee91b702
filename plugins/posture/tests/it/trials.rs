//! Real trials (issue 8 §6, §7): OpenSim's gait2354 subject01 calibrated on its static trial and
//! solved on its walk, compared with OpenSim's own IK of the same walk; opensim-core's walking2
//! with the joint-centres set; neither allocates per frame. Needs the shared data (`bip_testkit::shared_data`); skipped on a
//! machine without it, a failure under `BIPMIRROR_STRICT=1`.

use std::path::Path;

use bip_capture::files::{self, ReadOptions, Recording};
use bip_model::{MarkerSet, Model};
use bip_posture::clinical::{clinical_angles, clinical_index};
use bip_posture::layout::check_layout;
use bip_posture::{
    Posture, PostureFlags, Solver, SolverConfig, Subject, calibrate_frames, replace_markers,
};
use bip_testkit::alloc::allocations;

fn read(path: &Path) -> Recording {
    files::read(path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The columns `names` of an OpenSim `.mot` (time first), one row per line.
fn mot_columns(path: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    let bytes = std::fs::read(path).expect("reference .mot");
    let table = files::sto::read(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    names
        .iter()
        .map(|n| table.column(n).unwrap_or_else(|| panic!("no column {n}")))
        .collect()
}

/// Pearson correlation and the RMS of the difference once its mean is removed.
fn compare(a: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb, mut sd, mut sd2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
        sd += x - y;
        sd2 += (x - y).powi(2);
    }
    let r = sab / (saa * sbb).sqrt();
    (r, (sd2 / n - (sd / n).powi(2)).max(0.0).sqrt())
}

/// Calibrates the subject on the first 60 frames of the calibration recording, then solves
/// every frame of `trial`.
fn solve_trial(set: &MarkerSet, calib: &Recording, trial: &Recording) -> (Solver, Vec<Posture>) {
    solve_trial_calibrated_on(set, calib, 60, trial)
}

/// [`solve_trial`] with a calibration window of `window` frames.
fn solve_trial_calibrated_on(
    set: &MarkerSet,
    calib: &Recording,
    window: usize,
    trial: &Recording,
) -> (Solver, Vec<Posture>) {
    let model = Model::bip2000();
    let cfg = SolverConfig {
        calibrate_offsets: true,
        ..SolverConfig::default()
    };
    let c = calibrate_frames(&model, set, &cfg, &calib.frames, window).expect("calibrates");
    assert!(c.trusted(), "calibration warnings: {:?}", c.warnings);
    let mut solver = Solver::new(model, set.clone(), cfg);
    solver.apply_calibration(c);
    // After a few frames (the label map, the first analyses) the solve allocates nothing,
    // outliers, restarts and held frames included.
    let warm_up = 10.min(trial.frames.len());
    let mut postures = Vec::with_capacity(trial.frames.len());
    for f in &trial.frames[..warm_up] {
        postures.push(solver.solve(f));
    }
    let before = allocations();
    for f in &trial.frames[warm_up..] {
        postures.push(solver.solve(f));
    }
    let during = allocations() - before;
    assert_eq!(during, 0, "{during} allocations while solving the trial");
    (solver, postures)
}

/// OpenSim's gait2354 subject01: its folder, the model, its built-in set, the static trial and
/// the walk; `None` without the shared data.
struct Subject01 {
    dir: std::path::PathBuf,
    model: std::sync::Arc<Model>,
    set: MarkerSet,
    stat: Recording,
    walk: Recording,
}

fn subject01() -> Option<Subject01> {
    let dir = bip_testkit::shared_data()?.join("walking/opensim-gait2354");
    let model = Model::bip2000();
    let set = MarkerSet::builtin("opensim-gait2354", &model).unwrap();
    Some(Subject01 {
        stat: read(&dir.join("subject01_static.trc")),
        walk: read(&dir.join("subject01_walk1.trc")),
        dir,
        model,
        set,
    })
}

#[test]
fn subject01_walk_matches_opensim_ik() {
    let Some(s) = subject01() else { return };
    let Subject01 {
        dir,
        model,
        set,
        stat,
        walk,
    } = s;
    assert_eq!(
        MarkerSet::detect(&walk.labels, &model)
            .set
            .map(|s| s.name().to_string()),
        Some("opensim-gait2354".into())
    );
    let (_, postures) = solve_trial(&set, &stat, &walk);
    // Marker fit: OpenSim's guideline (RMS ≤ 2 cm, max ≤ 4 cm) on the lower-body markers; the
    // head and shoulder markers ride on BIP's rigid trunk box and are reported, not bounded.
    let (mut sum2, mut n) = (0.0, 0);
    for p in &postures {
        assert!(p.q.iter().all(|v| v.is_finite()));
        assert!(!p.report.flags.contains(PostureFlags::HELD_PREDICTION));
        sum2 += p.report.residual_rms_m.powi(2);
        n += 1;
    }
    let rms = (sum2 / n as f64).sqrt();
    assert!(rms <= 0.02, "marker RMS {rms} m");
    // Angles against OpenSim's IK at its times (0.4 to 1.6 s of the walk).
    let names = [
        "time",
        "knee_angle_r",
        "knee_angle_l",
        "hip_flexion_r",
        "hip_flexion_l",
        "ankle_angle_r",
        "ankle_angle_l",
    ];
    let reference = mot_columns(&dir.join("reference/subject01_walk1_ik.mot"), &names);
    let ours = |name: &str, t: f64| {
        let k = walk
            .frames
            .iter()
            .position(|f| (f.time - t).abs() < 1e-3)
            .expect("reference time is a frame time");
        clinical_angles(&postures[k].q)[clinical_index(name).unwrap()].to_degrees()
    };
    for (col, ours_name, sign, min_r, max_rms) in [
        (1, "knee_flexion_r", -1.0, 0.95, 5.0),
        (2, "knee_flexion_l", -1.0, 0.95, 5.0),
        (3, "hip_flexion_r", 1.0, 0.95, 5.0),
        (4, "hip_flexion_l", 1.0, 0.95, 5.0),
        (5, "ankle_dorsiflexion_r", 1.0, 0.8, 5.0),
        (6, "ankle_dorsiflexion_l", 1.0, 0.8, 5.0),
    ] {
        let b: Vec<f64> = reference[col].iter().map(|v| sign * v).collect();
        let a: Vec<f64> = reference[0].iter().map(|&t| ours(ours_name, t)).collect();
        let (r, rms) = compare(&a, &b);
        assert!(
            r >= min_r && rms <= max_rms,
            "{ours_name}: r {r:.3}, offset-free RMS {rms:.2} deg"
        );
    }
}

/// The largest residual over every measured marker of `trial` solved by `solver` (dropped
/// outliers included: the model point at the solution against the measurement).
fn largest_residual(solver: &mut Solver, trial: &Recording) -> f64 {
    let model = solver.model().clone();
    let set = solver.marker_set().clone();
    let index: Vec<Option<usize>> = trial.labels.iter().map(|l| set.index_of(l)).collect();
    let mut data = model.new_data();
    let mut largest = 0.0f64;
    for f in &trial.frames {
        let q = solver.solve(f).q;
        model.forward_kinematics(&mut data, &q);
        for (k, m) in f.markers.iter().enumerate() {
            let (Some(i), Some(p)) = (index[k], m.filter(bip_posture::solver::is_measured)) else {
                continue;
            };
            largest =
                largest.max((model.point_position(&data, &q, &solver.points()[i]) - p).norm());
        }
    }
    largest
}

/// subject01's static trial wears the trunk markers otherwise than its walk (the acromia 78 mm
/// further apart walking): the layout check finds the trunk and no other segment (each
/// lower-body one within 2 mm of the static layout), and the trunk's markers placed again on
/// the walk, the static dimensions held, fit it: the largest residual over every measured
/// marker drops from the acromion's (107 mm; dropped as an outlier on every frame) to within
/// the 40 mm guideline.
#[test]
fn subject01_trunk_is_placed_again_on_the_walk() {
    let Some(Subject01 {
        model,
        set,
        stat,
        walk,
        ..
    }) = subject01()
    else {
        return;
    };
    let cfg = SolverConfig::default();
    let with_offsets = SolverConfig {
        calibrate_offsets: true,
        ..cfg
    };
    let c = calibrate_frames(&model, &set, &with_offsets, &stat.frames, 60).expect("calibrates");
    let (subject, _) = Subject::new(&set, set.name(), "static", &c, &[]).apply(&set);
    let trunk = model.frame_index("trunk").unwrap();
    let layout = check_layout(&subject, c.dims, &walk.frames);
    assert!(layout.iter().any(|s| s.frame == trunk));
    for s in &layout {
        let (name, d) = (model.frame_name(s.frame), s.worst().deviation_m());
        if s.frame == trunk {
            assert!(d > 0.07, "the acromia 78 mm further apart: {d} m");
        } else if name.ends_with("_foot") {
            // 6.5 and 4.6 mm: the feet bend at the toes (Midfoot.Sup–Toe.Tip strays by 20 mm
            // within the walk), BIP's do not; within the tolerance, so not placed again.
            assert!(
                d < cfg.rigidity_tolerance_m,
                "{name}: {d} m from the static layout"
            );
        } else {
            assert!(d < 0.002, "{name}: {d} m from the static layout");
        }
    }
    let r = replace_markers(&model, &subject, &cfg, &walk.frames, 300, c.dims)
        .expect("fits")
        .expect("a segment departs");
    let names: Vec<&str> = r.segments.iter().map(|s| s.segment.as_str()).collect();
    assert_eq!(names, ["trunk"]);
    assert_eq!(r.calibration.dims, c.dims);

    let mut given = Solver::new(model.clone(), subject.clone(), cfg);
    given.fix_dims(c.dims);
    let mut placed = Solver::new(model.clone(), subject, cfg);
    placed.apply_calibration(r.calibration);
    let before = largest_residual(&mut given, &walk);
    let after = largest_residual(&mut placed, &walk);
    assert!(before > 0.08, "{before} m with the static layout");
    assert!(after <= 0.04, "{after} m with the trunk placed again");
}

/// walking2 calibrated on itself: no segment's layout departs from the calibrated one, so a
/// subject calibrated on the trial solves it with its offsets as they are.
#[test]
fn walking2_calibrated_on_itself_keeps_its_layout() {
    let Some((trial, set)) = walking2() else {
        return;
    };
    let model = Model::bip2000();
    let cfg = SolverConfig {
        calibrate_offsets: true,
        ..SolverConfig::default()
    };
    let c = calibrate_frames(&model, &set, &cfg, &trial.frames, 60).expect("calibrates");
    let (subject, _) = Subject::new(&set, set.name(), "walking2", &c, &[]).apply(&set);
    let layout = check_layout(&subject, c.dims, &trial.frames);
    assert!(layout.len() >= 5, "{} segments checked", layout.len());
    for s in &layout {
        assert!(
            s.worst().deviation_m() <= cfg.rigidity_tolerance_m,
            "{}: {:?}",
            model.frame_name(s.frame),
            s.worst()
        );
    }
    let r = replace_markers(&model, &subject, &cfg, &trial.frames, 300, c.dims).expect("checks");
    assert!(r.is_none());
}

/// opensim-core's walking2.c3d and the set detected for it (joint-centres); `None` without the
/// shared data.
fn walking2() -> Option<(Recording, MarkerSet)> {
    opensim_core("walking2")
}

/// opensim-core's `NAME.c3d` and the set detected for it (joint-centres); `None` without the
/// shared data.
fn opensim_core(name: &str) -> Option<(Recording, MarkerSet)> {
    let data = bip_testkit::shared_data()?;
    let trial = read(&data.join(format!("walking/opensim-core-c3d/{name}.c3d")));
    let set = MarkerSet::detect(&trial.labels, &Model::bip2000())
        .set
        .unwrap_or_else(|| panic!("a built-in set fits {name}"));
    assert_eq!(set.name(), "joint-centres");
    Some((trial, set))
}

/// The largest residual of a used marker over the solved (not held) frames.
fn largest_used_residual(postures: &[Posture]) -> (f64, usize) {
    postures
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.report.flags.contains(PostureFlags::HELD_PREDICTION))
        .map(|(k, p)| (p.report.residual_max_m, k))
        .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
}

/// walking5, calibrated on itself: every used marker within OpenSim's 40 mm guideline. Two
/// frames went past it: frame 1081, three markers as the subject leaves, 44.3 mm with the
/// damping holding the posture at its old target (it now yields once the fit leaves more than
/// three times the marker noise), and frame 443, `LTH1` reappearing 15 mm off its cluster's
/// layout (to `LTH2`; 42.9 mm, now dropped as a marker off its segment's layout).
#[test]
fn walking5_markers_within_the_guideline() {
    let Some((trial, set)) = opensim_core("walking5") else {
        return;
    };
    let (_, postures) = solve_trial(&set, &trial, &trial);
    assert!(postures.iter().all(|p| p.q.iter().all(|v| v.is_finite())));
    let (max, at) = largest_used_residual(&postures);
    assert!(max <= 0.04, "largest residual {max} m on frame {at}");
}

/// walking2 with the joint-centres set, calibrated on the trial itself: never diverges (finite,
/// no residual beyond a few centimetres, no jump between frames beyond the motion), the frames
/// with the joint centres fitted closely.
#[test]
fn walking2_joint_centres_tracks_without_divergence() {
    let Some((trial, set)) = walking2() else {
        return;
    };
    let (_, postures) = solve_trial(&set, &trial, &trial);
    let mut steps = Vec::new();
    let (mut sum2, mut n) = (0.0, 0usize);
    let mut worst_rms: f64 = 0.0;
    let mut worst_max: f64 = 0.0;
    for (k, p) in postures.iter().enumerate() {
        assert!(p.q.iter().all(|v| v.is_finite()), "frame {k}");
        if p.report.flags.contains(PostureFlags::HELD_PREDICTION) {
            continue;
        }
        worst_rms = worst_rms.max(p.report.residual_rms_m);
        sum2 += p.report.residual_rms_m.powi(2);
        n += 1;
        worst_max = worst_max.max(p.report.residual_max_m);
        let unobserved = |p: &Posture| {
            p.report.flags.contains(PostureFlags::PRIOR_APPLIED)
                || p.report.flags.contains(PostureFlags::HELD_PREDICTION)
        };
        if k > 0 && !unobserved(p) && !unobserved(&postures[k - 1]) {
            // Continuity between frames that see every direction (an unobserved knee held by
            // the prior jumps when its markers appear): no knee step above 4 degrees but two,
            // under 10: where the lab's virtual joint centres appear (frame 423, right, 4.6°:
            // 15 markers more, the knee goes from the cluster-based to the centre-based angle)
            // and frame 616 (left, 8.5°: the recording's left thigh and shank markers drift
            // apart by up to 16 mm on frames 613–615 and come back on 616; the fit follows the
            // data, docs/validation.md).
            let c0 = clinical_angles(&postures[k - 1].q);
            let c1 = clinical_angles(&p.q);
            for name in ["knee_flexion_r", "knee_flexion_l"] {
                let i = clinical_index(name).unwrap();
                let step = (c1[i] - c0[i]).abs().to_degrees();
                if step > 4.0 {
                    steps.push((k, name, step));
                }
            }
        }
    }
    assert!(
        steps.len() <= 2 && steps.iter().all(|s| s.2 < 10.0),
        "knee steps (frame, angle, degrees): {steps:?}"
    );
    let restarted = postures
        .iter()
        .filter(|p| p.report.flags.contains(PostureFlags::RESTARTED))
        .count();
    assert!(restarted <= 100, "{restarted} frames restarted");
    // OpenSim's guideline (the exit frames with 3–5 markers were 42–49.5 mm before the damping
    // yielded to the markers).
    assert!(worst_max <= 0.04, "largest residual {worst_max} m");
    assert!(worst_rms < 0.04, "largest frame RMS {worst_rms} m");
    let rms = (sum2 / n.max(1) as f64).sqrt();
    assert!(rms <= 0.02, "marker RMS {rms} m over the solved frames");
}

/// walking2 calibrated on its first 300 frames (as the bench `trials` does): no marker that moves
/// rigidly with its segment is dropped as an outlier. (The frames with 3–5 markers as the subject
/// leaves the volume, 1100–1200, are restarted from the last good frame on a run: keeping their
/// bound-blocked fits instead, as the next frames' start, let the pelvis drift 0.7 m more over
/// the last 0.8 s and the simulation tracking it 27 mm off, against 11 mm.)
#[test]
fn walking2_keeps_rigid_markers() {
    let Some((trial, set)) = walking2() else {
        return;
    };
    let (_, postures) = solve_trial_calibrated_on(&set, &trial, 300, &trial);
    // RTH3 stays within 1 mm of its calibrated distance to RTH1 on frames 271–343; dropped as
    // an outlier on 271, it was kept out on all of them (the fit without it, the right thigh
    // then held by the prior, ended up to 345 mm from it) until the rigidity guard. What is
    // dropped now: LTH1 on 614–615 and RMFC, off its foot's layout, on 654–667 (16 frames;
    // RMFC came back at 50 mm on 658, to be dropped again at 25 mm, until the threshold that
    // takes a marker back became the one that dropped it).
    let outliers: u32 = postures.iter().map(|p| p.report.outliers).sum();
    assert!(outliers <= 20, "{outliers} markers dropped as outliers");
}
