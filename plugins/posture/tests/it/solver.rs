//! The posture solver on the synthetic walking subject and on postures from the model's FK:
//! the figures of issue 2 that do not depend on timing.

use std::sync::Arc;

use bip_capture::MarkerFrame;
use bip_capture::synthetic::{REPORT_TAGS, Subject, SubjectConfig};
use bip_model::{BodyPoint, DIMS_START, MarkerSet, Model, NQ, Q, standing};
use bip_posture::angles::{difference, is_rotation};
use bip_posture::{DimensionMode, PostureFlags, Solver, SolverConfig};
use nalgebra::{Point3, Vector3};

fn free_dims() -> SolverConfig {
    SolverConfig {
        dims: DimensionMode::Free,
        ..SolverConfig::default()
    }
}

fn subject(cfg: SubjectConfig) -> Subject {
    Subject::new(Model::bip2000(), cfg).expect("valid subject")
}

fn solver(cfg: SolverConfig) -> Solver {
    let model = Model::bip2000();
    let set = MarkerSet::report13(&model);
    Solver::new(model, set, cfg)
}

/// Largest joint-angle error (q1..q15, pelvis rotations q19..q21) in degrees.
fn max_angle_error_deg(q: &Q, truth: &Q) -> f64 {
    let d = difference(q, truth);
    (0..NQ)
        .filter(|&i| i < 15 || is_rotation(i))
        .map(|i| d[i].abs().to_degrees())
        .fold(0.0, f64::max)
}

#[test]
fn noise_free_walk_converges_to_1e_9_m_in_at_most_4_iterations_on_every_frame() {
    for cfg in [free_dims(), SolverConfig::default()] {
        let mut s = subject(SubjectConfig::default());
        let mut solver = solver(cfg);
        let mut total_iterations = 0;
        for i in 0..400 {
            let p = solver.solve(&s.frame(i));
            let r = p.report;
            assert!(r.converged, "frame {i}: {r:?}");
            assert!(
                r.residual_max_m < 1e-9,
                "frame {i}: residual {}",
                r.residual_max_m
            );
            assert!(
                i == 0 || r.iterations <= 4,
                "frame {i}: {} iterations",
                r.iterations
            );
            assert_eq!(r.markers_used, 13);
            assert_eq!(r.rank, r.unknowns, "frame {i}: rank");
            assert!(max_angle_error_deg(&p.q, &s.truth(i)) < 1e-6, "frame {i}");
            total_iterations += r.iterations;
        }
        assert!(
            total_iterations <= 600,
            "{total_iterations} iterations in 400 frames"
        );
    }
}

#[test]
fn cold_start_from_standing_converges_on_every_frame() {
    let mut s = subject(SubjectConfig::default());
    let mut solver = solver(free_dims());
    for i in (0..1200).step_by(29) {
        solver.reset();
        let p = solver.solve(&s.frame(i));
        let r = p.report;
        assert!(r.flags.contains(PostureFlags::COLD_START));
        assert!(r.converged && r.residual_max_m < 1e-9, "frame {i}: {r:?}");
        assert!(max_angle_error_deg(&p.q, &s.truth(i)) < 1e-5, "frame {i}");
    }
}

#[test]
fn one_millimetre_noise_gives_small_angle_errors_and_calibrated_dimensions() {
    let mut s = subject(SubjectConfig {
        noise_std_m: 0.001,
        seed: 7,
        ..SubjectConfig::default()
    });
    let window = 300;
    let mut solver = solver(SolverConfig {
        dims: DimensionMode::Calibrated {
            window_frames: window,
        },
        ..SolverConfig::default()
    });
    let (mut sum2, mut n) = (0.0, 0);
    for i in 0..1500 {
        let p = solver.solve(&s.frame(i));
        assert!(p.q.iter().all(|v| v.is_finite()));
        if i as usize >= window {
            assert!(!p.report.flags.contains(PostureFlags::CALIBRATING));
            let d = difference(&p.q, &s.truth(i));
            for k in (0..NQ).filter(|&k| k < 15 || is_rotation(k)) {
                sum2 += d[k] * d[k];
                n += 1;
            }
        }
    }
    let rms_deg = (sum2 / n as f64).sqrt().to_degrees();
    assert!(rms_deg <= 0.5, "joint-angle RMS {rms_deg:.3} deg");
    let c = solver.calibration().expect("calibrated");
    let truth = s.truth(0);
    for d in 0..4 {
        let err = (c.dims[d] - truth[DIMS_START + d]).abs();
        assert!(
            err <= 0.002,
            "dimension q{}: {} vs {} ({err:.4} m)",
            22 + d,
            c.dims[d],
            truth[DIMS_START + d]
        );
    }
    assert!(c.rms_m <= c.rms_before_m && c.rms_m < 0.0015, "{c:?}");
    assert_eq!(solver.dims(), c.dims);
}

#[test]
fn a_deferred_calibration_finds_what_the_inline_one_finds_while_frames_go_on() {
    let mut s = subject(SubjectConfig {
        noise_std_m: 0.0005,
        seed: 11,
        ..SubjectConfig::default()
    });
    let cfg = SolverConfig {
        dims: DimensionMode::Calibrated { window_frames: 200 },
        ..SolverConfig::default()
    };
    let (mut inline, mut deferred) = (solver(cfg.clone()), solver(cfg));
    deferred.defer_calibration(true);
    let mut job = None;
    for i in 0..200 {
        let frame = s.frame(i);
        inline.solve(&frame);
        let p = deferred.solve(&frame);
        assert!(p.report.flags.contains(PostureFlags::CALIBRATING));
        job = job.or(deferred.take_calibration_job());
    }
    let expected = inline.calibration().expect("inline calibration").clone();
    let job = job.expect("the window's last frame hands the job out");
    assert!(deferred.calibration().is_none() && deferred.take_calibration_job().is_none());
    // Frames solved while the job runs elsewhere: dimensions estimated, not calibrating.
    for i in 200..230 {
        let p = deferred.solve(&s.frame(i));
        assert!(p.report.converged && p.q.iter().all(|v| v.is_finite()));
        assert!(!p.report.flags.contains(PostureFlags::CALIBRATING));
    }
    assert!(deferred.finish_calibration(job.run()));
    assert_eq!(deferred.calibration(), Some(&expected));
    assert_eq!(deferred.dims(), expected.dims);
    let p = deferred.solve(&s.frame(230));
    assert!(p.report.flags.contains(PostureFlags::CALIBRATED));
    assert_eq!(&p.q[DIMS_START..], &expected.dims[..]);
    let p = deferred.solve(&s.frame(231));
    assert!(!p.report.flags.contains(PostureFlags::CALIBRATED));
}

/// One doublet of the report's 13 markers hidden for [`GAP_S`] after [`GAP_START_S`] of walking.
struct DoubletGap {
    labels: [String; 2],
    /// J lost rank on some frame of the gap.
    exact: bool,
    /// Some direction was held by the prior (rank-deficient or weakly observed).
    weak: bool,
    /// Names of the DOFs reported unobserved on some frame of the gap.
    names: Vec<String>,
    /// Largest angle error over the first [`JUDGED_S`] of the gap and over all of it [deg].
    err_judged: f64,
    err_gap: f64,
}

impl DoubletGap {
    fn flagged(&self) -> bool {
        self.exact || self.weak
    }
}

const GAP_RATE_HZ: f64 = 300.0;
const GAP_START_S: f64 = 2.5;
const GAP_S: f64 = 1.0;
const JUDGED_S: f64 = 0.5;

/// Walks for [`GAP_START_S`] (so the motion matching holds two gait cycles), then hides each of
/// the 78 doublets of the report's 13 markers for [`GAP_S`], at 300 Hz with marker noise of
/// `noise_std_m` (`seed`), dimensions calibrated on the first 150 frames. Checks every frame
/// (finite posture, 11 markers used, visible markers fitted within `fit_m`, or `at_limit_fit_m`
/// when some unknown is at a bound, rank losses flagged and named) and returns, besides the
/// doublets, the largest angle error over the same second without occlusion (the noise floor).
fn doublet_gaps(
    noise_std_m: f64,
    seed: u64,
    fit_m: f64,
    at_limit_fit_m: f64,
) -> (Vec<DoubletGap>, f64) {
    let model = Model::bip2000();
    let rate = GAP_RATE_HZ;
    let (start, end) = (
        (GAP_START_S * rate) as u64,
        ((GAP_START_S + GAP_S) * rate) as u64,
    );
    let judged_end = ((GAP_START_S + JUDGED_S) * rate) as u64;
    let mut s = subject(SubjectConfig {
        rate_hz: rate,
        duration_s: GAP_START_S + GAP_S,
        noise_std_m,
        seed,
        ..SubjectConfig::default()
    });
    let cfg = SolverConfig {
        dims: DimensionMode::Calibrated { window_frames: 150 },
        ..SolverConfig::default()
    };
    // The walk up to the gap is the same for every doublet: tracked once.
    let mut walked = solver(cfg);
    for i in 0..start {
        let p = walked.solve(&s.frame(i));
        let fitted = if noise_std_m == 0.0 {
            1e-9
        } else {
            f64::INFINITY
        };
        assert!(
            p.report.converged && p.report.residual_max_m < fitted,
            "frame {i}: {:?}",
            p.report
        );
    }
    let mut unoccluded = walked.clone();
    let floor = (start..end)
        .map(|i| max_angle_error_deg(&unoccluded.solve(&s.frame(i)).q, &s.truth(i)))
        .fold(0.0, f64::max);
    let mut gaps = Vec::new();
    for (a, ta) in REPORT_TAGS.iter().enumerate() {
        for tb in &REPORT_TAGS[a + 1..] {
            let labels = [format!("T{ta:02}"), format!("T{tb:02}")];
            let mut solver = walked.clone();
            let (mut exact, mut weak, mut named) = (false, false, 0u32);
            let (mut err_gap, mut err_judged) = (0.0f64, 0.0f64);
            for i in start..end {
                let mut frame = s.frame(i);
                for (k, l) in frame.labels.iter().enumerate() {
                    if labels.contains(l) {
                        frame.markers[k] = None;
                    }
                }
                let p = solver.solve(&frame);
                let r = p.report;
                assert!(p.q.iter().all(|v| v.is_finite()), "{labels:?} frame {i}");
                let fit = if r.flags.contains(PostureFlags::AT_LIMIT) {
                    at_limit_fit_m
                } else {
                    fit_m
                };
                assert!(
                    r.residual_max_m < fit,
                    "{labels:?} frame {i}: visible markers not fitted {r:?}"
                );
                assert_eq!(r.markers_used, 11);
                exact |= r.rank < r.unknowns;
                weak |= r.flags.contains(PostureFlags::PRIOR_APPLIED);
                named |= r.null_dofs;
                if r.rank < r.unknowns {
                    assert!(
                        r.flags.contains(PostureFlags::RANK_DEFICIENT)
                            && !r.null_dof_names(&model).is_empty(),
                        "{labels:?} frame {i}"
                    );
                }
                let err = max_angle_error_deg(&p.q, &s.truth(i));
                err_gap = err_gap.max(err);
                if i < judged_end {
                    err_judged = err_judged.max(err);
                }
            }
            let names = (0..NQ)
                .filter(|k| named & (1 << k) != 0)
                .map(|k| model.q_name(k).to_string())
                .collect();
            let gap = DoubletGap {
                labels,
                exact,
                weak,
                names,
                err_judged,
                err_gap,
            };
            println!(
                "{:?} exact {} weak {} error {:.2} deg over {JUDGED_S} s, {:.2} deg over \
                 {GAP_S} s {:?}",
                gap.labels, gap.exact, gap.weak, gap.err_judged, gap.err_gap, gap.names
            );
            gaps.push(gap);
        }
    }
    (gaps, floor)
}

/// Per class: the worst error of the full-rank doublets over the whole gap, and of the flagged
/// ones (rank-deficient or weakly observed) over the judged first part and over the whole gap.
fn class_maxima(gaps: &[DoubletGap]) -> (f64, f64, f64) {
    let worst = |flagged: bool, f: fn(&DoubletGap) -> f64| {
        gaps.iter()
            .filter(|g| g.flagged() == flagged)
            .map(f)
            .fold(0.0, f64::max)
    };
    (
        worst(false, |g| g.err_gap),
        worst(true, |g| g.err_judged),
        worst(true, |g| g.err_gap),
    )
}

/// Every doublet of the report's 13 markers hidden for 1 s while walking, noise-free. Full
/// rank: ≤ 1° over the whole second; rank-deficient or weakly observed: no divergence over the
/// second, the unobserved DOFs named, ≤ 5° over the first 0.5 s.
#[test]
fn doublet_occlusions_full_rank_track_and_rank_deficient_are_named_and_bounded() {
    // Visible markers stay fitted to 0.1 mm (after weakly observed stretches the iteration can
    // settle 10 µm off), unless a DOF held by the prior pushes another one to its limit.
    let (gaps, _) = doublet_gaps(0.0, 0, 1e-4, 5e-3);
    let mut failures = Vec::new();
    for g in &gaps {
        let labels = &g.labels;
        if !g.flagged() {
            if g.err_gap > 1.0 {
                failures.push(format!("{labels:?}: full rank, {:.3} deg", g.err_gap));
            }
        } else {
            assert!(!g.names.is_empty(), "{labels:?}: unobserved DOFs not named");
            assert!(
                g.err_gap < 45.0,
                "{labels:?}: diverged ({:.1} deg, {:?})",
                g.err_gap,
                g.names
            );
            if g.err_judged > 5.0 {
                failures.push(format!(
                    "{labels:?}: {:.2} deg over {JUDGED_S} s ({:?})",
                    g.err_judged, g.names
                ));
            }
        }
        // The two toes of a foot leave its ankle unobserved, and only it.
        if labels == &["T01", "T02"] {
            assert_eq!(g.names, ["q1_r_ankle_frontal", "q2_r_ankle_sagittal"]);
        }
        if labels == &["T11", "T12"] {
            assert_eq!(g.names, ["q5_l_ankle_frontal", "q6_l_ankle_sagittal"]);
        }
        // Without the bottom and one top trunk marker the trunk yaw is unobserved.
        if labels == &["T16", "T18"] || labels == &["T16", "T19"] {
            assert!(
                g.names.iter().any(|n| n == "q13_trunk_yaw"),
                "{labels:?}: {:?}",
                g.names
            );
        }
    }
    let deficient = gaps.iter().filter(|g| g.flagged()).count();
    let within = gaps
        .iter()
        .filter(|g| g.flagged() && g.err_judged <= 5.0)
        .count();
    let (full_worst, deficient_worst, _) = class_maxima(&gaps);
    println!(
        "full rank: worst {full_worst:.3} deg; rank-deficient or weak: {within} of {deficient} \
         within 5 deg, worst {deficient_worst:.2} deg"
    );
    assert!(
        (10..=40).contains(&deficient),
        "{deficient} doublets lose rank or observability"
    );
    assert!(
        failures.is_empty(),
        "issue 2's figures missed: {failures:#?}"
    );
}

/// The same 78 doublets with 1 mm marker noise. Without the damping of weakly observed
/// directions, hiding a toe or a knee let the foot or leg jump to its mirror configuration
/// (15-75 degrees, one 180). Measured (seed 3): the same second without occlusion has a worst
/// frame of 2.0 deg; full rank worst 3.35 deg; flagged: all but (T05 T06) within 5 deg over
/// 0.5 s, that one 19.3 deg.
#[test]
fn doublet_occlusions_with_1_mm_noise_do_not_flip_to_a_mirror_configuration() {
    let (gaps, floor) = doublet_gaps(0.001, 3, f64::INFINITY, f64::INFINITY);
    let (full, flagged_judged, flagged_gap) = class_maxima(&gaps);
    let flagged = gaps.iter().filter(|g| g.flagged()).count();
    let within = gaps
        .iter()
        .filter(|g| g.flagged() && g.err_judged <= 5.0)
        .count();
    println!(
        "1 mm noise: unoccluded {floor:.2} deg; full rank ({}) worst {full:.2} deg; flagged \
         ({flagged}): {within} within 5 deg over {JUDGED_S} s, worst {flagged_judged:.2} deg, \
         {flagged_gap:.2} deg over {GAP_S} s",
        gaps.len() - flagged
    );
    for g in &gaps {
        assert!(
            g.err_gap < 45.0,
            "{:?}: diverged ({:.1} deg)",
            g.labels,
            g.err_gap
        );
    }
    assert!(full <= 4.0, "full rank: worst {full:.2} deg");
    assert!(
        within + 1 >= flagged,
        "{within} of {flagged} flagged doublets within 5 deg"
    );
    assert!(
        flagged_judged <= 25.0,
        "flagged: worst {flagged_judged:.2} deg"
    );
}

/// A gap that starts before the history holds a gait cycle: the motion matching finds nothing
/// close enough after a while and the prior falls back to the last fully observed posture,
/// without diverging.
#[test]
fn occlusion_before_a_cycle_of_history_falls_back_to_the_anchor() {
    let rate = 300.0;
    let (gap_start, gap_end) = (0.4, 1.4);
    let hidden = ["T01", "T02"];
    let mut s = subject(SubjectConfig {
        rate_hz: rate,
        duration_s: gap_end,
        ..SubjectConfig::default()
    });
    let mut solver = solver(free_dims());
    let (mut matched, mut fallback, mut err_max) = (0, 0, 0.0f64);
    for i in 0..(gap_end * rate) as u64 {
        let mut frame = s.frame(i);
        let in_gap = i as f64 >= gap_start * rate;
        if in_gap {
            for (k, l) in frame.labels.iter().enumerate() {
                if hidden.contains(&l.as_str()) {
                    frame.markers[k] = None;
                }
            }
        }
        let p = solver.solve(&frame);
        if !in_gap {
            continue;
        }
        let f = p.report.flags;
        assert!(f.contains(PostureFlags::PRIOR_APPLIED), "frame {i}");
        if f.contains(PostureFlags::MOTION_MATCHED) {
            matched += 1;
        } else {
            fallback += 1;
        }
        err_max = err_max.max(max_angle_error_deg(&p.q, &s.truth(i)));
    }
    println!("{matched} frames matched, {fallback} fell back, worst error {err_max:.2} deg");
    assert!(
        matched > 0 && fallback > 0,
        "{matched} matched, {fallback} fell back"
    );
    assert!(err_max < 45.0, "diverged: {err_max:.1} deg");
}

/// Started from standing, a bounded Gauss-Newton can stop against a bound in a wrong minimum
/// (a foot or knee flipped, millimetres of residual): such a stop is not reported converged.
/// (A stop inside the bounds with a residual, rarer, is a stationary point the iteration cannot
/// tell from noise: it stays converged and its residual is in the report.)
#[test]
fn cold_starts_stopped_against_a_bound_are_not_reported_converged() {
    let model = Model::bip2000();
    let s = subject(SubjectConfig::default());
    let mut solver = solver(SolverConfig {
        max_iterations: 30,
        ..free_dims()
    });
    let set = MarkerSet::report13(&model);
    let (mut wrong, mut blocked) = (0, 0);
    for hidden in [[0usize, 1], [0, 3], [2, 3], [1, 9], [3, 8], [6, 9]] {
        for k in 0..20 {
            let q = s.truth(k * 33);
            let mut frame = frame_from(&model, &set, &q, 0.0);
            for &h in &hidden {
                frame.markers[h] = None;
            }
            solver.reset();
            let r = solver.solve(&frame).report;
            if r.residual_max_m > 1e-4 && r.flags.contains(PostureFlags::AT_LIMIT) {
                wrong += 1;
                assert!(!r.converged, "{hidden:?} posture {k}: {r:?}");
                assert!(r.flags.contains(PostureFlags::NOT_CONVERGED));
            }
            if r.flags.contains(PostureFlags::BOUND_BLOCKED) {
                blocked += 1;
                assert!(!r.converged && r.flags.contains(PostureFlags::AT_LIMIT));
            }
        }
    }
    println!("{wrong} wrong minima at a bound, {blocked} blocked by a bound");
    assert!(wrong > 0 && blocked > 0, "the case was exercised");
}

fn frame_from(model: &Model, set: &MarkerSet, q: &Q, time: f64) -> MarkerFrame {
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, q);
    let mut frame = MarkerFrame::empty(set.labels().clone(), time, (time * 100.0) as u64);
    for (slot, p) in frame.markers.iter_mut().zip(set.points()) {
        *slot = Some(model.point_position(&data, q, p));
    }
    frame
}

#[test]
fn nan_markers_are_occluded_and_too_few_markers_hold_the_prediction() {
    let model = Model::bip2000();
    let set = MarkerSet::report13(&model);
    let mut solver = Solver::new(model.clone(), set.clone(), free_dims());
    let mut q = standing();
    q[2] = 0.4;
    let mut frame = frame_from(&model, &set, &q, 0.0);
    frame.markers[0] = Some(Point3::new(f64::NAN, 0.0, 0.0));
    frame.markers[5] = Some(Point3::new(0.0, f64::INFINITY, 0.0));
    let p = solver.solve(&frame);
    assert!(p.report.flags.contains(PostureFlags::NON_FINITE_INPUT));
    assert_eq!(p.report.markers_used, 11);
    assert!(p.q.iter().all(|v| v.is_finite()));
    let kept = p.q;
    // Two markers left: the frame holds the prediction (the last posture) and says so.
    let mut sparse = frame_from(&model, &set, &q, 0.01);
    for m in sparse.markers.iter_mut().skip(2) {
        *m = None;
    }
    let p = solver.solve(&sparse);
    assert!(p.report.flags.contains(PostureFlags::HELD_PREDICTION) && p.report.flags.is_flagged());
    assert!(!p.report.converged);
    assert_eq!(p.q, kept);
    // Nothing at all on a cold start: standing, never NaN.
    solver.reset();
    let empty = MarkerFrame::empty(set.labels().clone(), 0.02, 2);
    let p = solver.solve(&empty);
    assert_eq!(p.q, standing());
}

#[test]
fn labels_are_matched_by_name_and_a_missing_required_marker_is_reported() {
    let model = Model::bip2000();
    let set = MarkerSet::report13(&model);
    let mut q = standing();
    q[3] = -0.3;
    q[19] = 0.5;
    let frame = frame_from(&model, &set, &q, 0.0);
    // Same markers in reverse order, plus an unknown one.
    let mut labels: Vec<String> = frame.labels.iter().rev().cloned().collect();
    labels.push("EXTRA".into());
    let mut markers: Vec<_> = frame.markers.iter().rev().copied().collect();
    markers.push(Some(Point3::new(9.0, 9.0, 9.0)));
    let shuffled = MarkerFrame {
        markers,
        labels: labels.into(),
        ..frame.clone()
    };
    let mut solver = Solver::new(model.clone(), set.clone(), free_dims());
    let p = solver.solve(&shuffled);
    assert!(p.report.converged && p.report.residual_max_m < 1e-9);
    assert!((p.q[3] + 0.3).abs() < 1e-9 && (p.q[19] - 0.5).abs() < 1e-9);
    // Without T16 the labels do not fit the set.
    let short: Arc<[String]> = frame
        .labels
        .iter()
        .filter(|l| *l != "T16")
        .cloned()
        .collect();
    assert!(solver.check_labels(&short).is_err());
    let mut bad = MarkerFrame::empty(short, 0.01, 1);
    for (k, m) in bad.markers.iter_mut().enumerate() {
        *m = frame.markers[if k < 10 { k } else { k + 1 }];
    }
    let p = solver.solve(&bad);
    assert!(
        p.report
            .flags
            .contains(PostureFlags::LABEL_MISMATCH | PostureFlags::HELD_PREDICTION)
    );
}

#[test]
fn pelvis_yaw_turning_through_pi_is_tracked_and_wrapped() {
    let model = Model::bip2000();
    let set = MarkerSet::report13(&model);
    let mut solver = Solver::new(model.clone(), set.clone(), free_dims());
    for k in 0..200 {
        let t = k as f64 / 100.0;
        let mut q = standing();
        q[19] = 2.5 + 1.5 * t; // yaw from 2.5 rad through pi to 5.5 rad
        q[15] = 0.3 * t;
        q[3] = -0.3 * (3.0 * t).sin();
        let p = solver.solve(&frame_from(&model, &set, &q, t));
        assert!(
            p.report.converged && p.report.residual_max_m < 1e-9,
            "t = {t}: {:?}",
            p.report
        );
        assert!(p.q[19] > -std::f64::consts::PI && p.q[19] <= std::f64::consts::PI);
        assert!(max_angle_error_deg(&p.q, &q) < 1e-6, "t = {t}");
    }
}

#[test]
fn calibration_recovers_user_marker_offsets() {
    let model = Model::bip2000();
    let base = MarkerSet::report13(&model);
    // Skin markers beside the knees and on the thighs, 2-4 cm off where the solver first puts them.
    let extra = [
        ("RTHI", 9, Vector3::new(0.20, 0.0, 0.06)),
        ("LTHI", 16, Vector3::new(0.20, 0.0, -0.06)),
        ("RSHK", 10, Vector3::new(0.2, 0.05, 0.0)),
    ];
    let truth_offsets = [
        Vector3::new(0.02, -0.01, 0.03),
        Vector3::new(-0.02, 0.03, 0.0),
        Vector3::new(0.0, -0.02, 0.02),
    ];
    let mut entries: Vec<(String, BodyPoint, bool)> = (0..base.len())
        .map(|i| (base.labels()[i].clone(), base.points()[i], true))
        .collect();
    let mut true_entries = entries.clone();
    for (k, (label, frame, local)) in extra.iter().enumerate() {
        entries.push((label.to_string(), BodyPoint::fixed(*frame, *local), true));
        true_entries.push((
            label.to_string(),
            BodyPoint::fixed(*frame, local + truth_offsets[k]),
            true,
        ));
    }
    let set = MarkerSet::from_entries("skin", entries).expect("valid set");
    let true_set = MarkerSet::from_entries("skin", true_entries).expect("valid set");
    let s = subject(SubjectConfig::default());
    let cfg = SolverConfig {
        dims: DimensionMode::Calibrated { window_frames: 200 },
        calibrate_offsets: true,
        ..SolverConfig::default()
    };
    let mut solver = Solver::new(model.clone(), set, cfg);
    let mut last = None;
    for i in 0..300 {
        let q = s.truth(i * 3);
        last = Some(solver.solve(&frame_from(&model, &true_set, &q, i as f64 / 200.0)));
    }
    let c = solver.calibration().expect("calibrated");
    assert_eq!(
        c.offsets.iter().map(|o| o.0).collect::<Vec<_>>(),
        [13, 14, 15]
    );
    for (k, (_, o)) in c.offsets.iter().enumerate() {
        assert!(
            (o - truth_offsets[k]).norm() < 0.002,
            "offset {k}: {o} vs {}",
            truth_offsets[k]
        );
    }
    let truth = s.truth(0);
    for d in 0..4 {
        assert!((c.dims[d] - truth[DIMS_START + d]).abs() < 0.002, "{c:?}");
    }
    let r = last.expect("solved").report;
    assert!(r.residual_max_m < 0.002, "{r:?}");
}

#[test]
fn empty_frames_between_the_frames_of_a_recording_do_not_throw_the_solve_off() {
    // What `record` writes when a paced device skipped frames: every other frame empty.
    let mut s = subject(SubjectConfig::default());
    let mut solver = solver(SolverConfig::default());
    let mut worst = (0.0f64, 0);
    for i in 0..1200 {
        let mut frame = s.frame(i);
        if i % 2 == 1 {
            frame = MarkerFrame::empty(frame.labels.clone(), frame.time, frame.frame_no);
        }
        let p = solver.solve(&frame);
        assert!(p.q.iter().all(|v| v.is_finite()));
        if i % 2 == 0 && i > 0 {
            assert!(p.report.converged, "frame {i}: {:?}", p.report);
            if p.report.residual_max_m > worst.0 {
                worst = (p.report.residual_max_m, i);
            }
        }
    }
    assert!(
        worst.0 < 1e-6,
        "largest residual {:.3e} m on frame {}",
        worst.0,
        worst.1
    );
}
