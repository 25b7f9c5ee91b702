//! Foot flat on a real trial: opensim-core's walking2 calibrated on itself tilts its stance feet
//! 16–24° (the ankle near its dorsiflexion bound at mid-stance); with `foot_flat` the feet are
//! levelled and the fit stays as good. Needs the shared data (a failure under
//! `BIPMIRROR_STRICT=1` without it).

use bip_capture::files::{self, ReadOptions};
use bip_model::{MarkerSet, Model};
use bip_posture::{PostureFlags, Solver, SolverConfig, calibrate_frames};

/// Median of the right and left ankle sagittal angles (q2, q6) over the solved frames [deg],
/// the feet levelled, and the marker RMS over those frames [m].
fn solve(foot_flat: bool) -> Option<([f64; 2], usize, f64)> {
    let data = bip_testkit::shared_data()?;
    let path = data.join("walking/opensim-core-c3d/walking2.c3d");
    let trial = files::read(&path, &ReadOptions::default()).expect("walking2 reads");
    let model = Model::bip2000();
    let set = MarkerSet::detect(&trial.labels, &model)
        .set
        .expect("a set fits");
    let cfg = SolverConfig {
        calibrate_offsets: true,
        foot_flat,
        ..SolverConfig::default()
    };
    let c = calibrate_frames(&model, &set, &cfg, &trial.frames, 60).expect("calibrates");
    let levelled = c.feet_levelled.len();
    let mut solver = Solver::new(model, set, cfg);
    solver.apply_calibration(c);
    let (mut ankles, mut sum2, mut n) = ([Vec::new(), Vec::new()], 0.0, 0);
    for f in &trial.frames {
        let p = solver.solve(f);
        if p.report.flags.contains(PostureFlags::HELD_PREDICTION) {
            continue;
        }
        ankles[0].push(p.q[1].to_degrees());
        ankles[1].push(p.q[5].to_degrees());
        sum2 += p.report.residual_rms_m.powi(2);
        n += 1;
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [mut r, mut l] = ankles;
    Some((
        [median(&mut r), median(&mut l)],
        levelled,
        (sum2 / n as f64).sqrt(),
    ))
}

#[test]
fn walking2_feet_are_levelled_and_still_fit() {
    let Some((tilted, none, rms_tilted)) = solve(false) else {
        return;
    };
    let (level, both, rms_level) = solve(true).expect("the data was there");
    assert_eq!((none, both), (0, 2));
    assert!(
        tilted.iter().all(|a| *a < -15.0),
        "without foot flat the ankles sit at {tilted:?} deg"
    );
    assert!(
        level.iter().all(|a| a.abs() < 8.0),
        "with foot flat the ankles sit at {level:?} deg"
    );
    assert!(
        rms_level < rms_tilted + 0.001,
        "marker RMS {rms_level} m against {rms_tilted} m"
    );
}
