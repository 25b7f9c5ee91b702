//! The rapier simulation: standing still without help, tracking a squat with little assist,
//! determinism, snapshots, falls.

use super::motion::squat;
use bip_dynamics::contact::CORNER_TAGS;
use bip_dynamics::sim::{Assist, EventKind, Reference, SimConfig, SimState, Simulation};
use bip_dynamics::track::{ForceSource, TrackSample};
use bip_model::{Model, Q, standing};
use nalgebra::Point3;

fn run(reference: Reference, config: SimConfig, until: f64) -> (Simulation, Vec<SimState>) {
    let mut sim = Simulation::new(Model::bip2000(), reference, config).unwrap();
    let mut states = Vec::new();
    while sim.time() < until - 1e-9 {
        states.push(sim.step().clone());
    }
    (sim, states)
}

#[test]
fn standing_still_ten_seconds_without_assist() {
    let reference = Reference::new(vec![0.0, 10.0], vec![standing(); 2]).unwrap();
    let config = SimConfig {
        assist: Assist::None,
        ..SimConfig::default()
    };
    let (sim, states) = run(reference, config, 10.0);
    assert!(sim.events().is_empty(), "{:?}", sim.events());
    let start: Q = standing();
    for s in &states[100..] {
        let drift = (0..3)
            .map(|i| (s.q[15 + i] - start[15 + i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(drift <= 0.01, "t = {}: pelvis drift {drift} m", s.time);
        for f in &s.feet {
            assert!(f.in_contact() && f.cop_inside, "t = {}: {f:?}", s.time);
            assert!(
                f.lift < 2e-3 && f.penetration < 2e-3,
                "t = {}: sole not flat {f:?}",
                s.time
            );
        }
        let weight = s.feet[0].force.y + s.feet[1].force.y;
        assert!(
            (weight / (104.81 * 9.81) - 1.0).abs() < 0.05,
            "t = {}: {weight} N",
            s.time
        );
    }
}

/// Kinematic soles 12 mm above the ground (a lab's joint centres placed high): with soles of that
/// height the robot stands where the kinematics puts it; without, it drops onto the plane.
#[test]
fn soles_of_the_stance_height_stand_where_the_kinematics_does() {
    let reference = Reference::new(vec![0.0, 2.0], vec![standing(); 2]).unwrap();
    let on = |sole_heights: [f64; 2]| {
        let config = SimConfig {
            assist: Assist::None,
            ground_y: Some(-0.012),
            sole_heights,
            ..SimConfig::default()
        };
        let (sim, states) = run(reference.clone(), config, 2.0);
        assert!(sim.events().is_empty(), "{:?}", sim.events());
        let last = states.last().unwrap();
        for f in &last.feet {
            assert!(f.in_contact() && f.cop_inside, "{f:?}");
        }
        last.q[16] - standing()[16]
    };
    let drop = on([0.012; 2]);
    assert!(drop.abs() < 2e-3, "the pelvis moved {drop} m");
    let drop = on([0.0; 2]);
    assert!(drop < -0.009, "without the soles the pelvis moved {drop} m");
}

/// Whether `p` lies within `tolerance` [m] of the box of the four sole corners of `foot` (0
/// right, 1 left) in the foot's frame at posture `q`.
fn on_sole(model: &Model, q: &Q, foot: usize, p: Point3<f64>, tolerance: f64) -> bool {
    let mut data = model.new_data();
    model.forward_kinematics(&mut data, q);
    let corners: [&str; 4] = CORNER_TAGS[4 * foot..4 * foot + 4].try_into().unwrap();
    let corners = corners.map(|name| model.tag_point(model.tag_index(name).unwrap()));
    let to_foot = data.frame_pose(corners[0].frame).inverse();
    let local = corners.map(|c| to_foot * model.point_position(&data, q, &c));
    let p = to_foot * p;
    (0..3).all(|k| {
        let lo = local.iter().map(|c| c[k]).fold(f64::INFINITY, f64::min);
        let hi = local.iter().map(|c| c[k]).fold(f64::NEG_INFINITY, f64::max);
        p[k] >= lo - tolerance && p[k] <= hi + tolerance
    })
}

#[test]
fn standing_ground_forces_carry_the_weight_from_inside_the_soles() {
    let model = Model::bip2000();
    let reference = Reference::new(vec![0.0, 2.0], vec![standing(); 2]).unwrap();
    let config = SimConfig {
        assist: Assist::None,
        ..SimConfig::default()
    };
    let mut sim = Simulation::new(model.clone(), reference, config).unwrap();
    let weight = 104.81 * 9.81;
    while sim.time() < 2.0 - 1e-9 {
        sim.step();
        if sim.time() < 0.2 {
            continue;
        }
        let reference = sim.reference().sample(sim.time()).q;
        let s = TrackSample::new(sim.state(), sim.reference_dynamics(), &reference);
        let q = s.posture(&reference);
        for source in [ForceSource::Simulated, ForceSource::Kinematic] {
            let feet = [0, 1].map(|foot| {
                s.ground_force(source, foot)
                    .unwrap_or_else(|| panic!("t = {}: {source:?} foot {foot} in the air", s.time))
            });
            let sum = |k: usize| feet[0].force[k] + feet[1].force[k];
            assert!(
                (f64::from(sum(1)) / weight - 1.0).abs() < 0.05
                    && f64::from(sum(0).hypot(sum(2))) < 0.02 * weight,
                "t = {}: {source:?} {feet:?}",
                s.time
            );
            for (foot, a) in feet.iter().enumerate() {
                let cop = Point3::from(a.cop.map(f64::from));
                assert!(
                    on_sole(&model, &q, foot, cop, 3e-3),
                    "t = {}: {source:?} foot {foot} CoP {cop} off the sole",
                    s.time
                );
            }
        }
        // What the sample gives back is what was measured, to its resolution.
        for (foot, f) in sim.state().feet.iter().enumerate() {
            let a = s.ground_force(ForceSource::Simulated, foot).unwrap();
            let err = (0..3)
                .map(|k| (f64::from(a.force[k]) - f.force[k]).abs())
                .fold(0.0, f64::max);
            let off = (Point3::from(a.cop.map(f64::from)) - f.cop).norm();
            assert!(err <= 0.006 * f.force.y && off < 1e-3, "{a:?} vs {f:?}");
        }
    }
}

#[test]
fn squat_is_tracked_with_the_assist() {
    let (sim, states) = run(squat(0.5, 2.0, 4.0), SimConfig::default(), 4.0);
    assert!(sim.events().is_empty(), "{:?}", sim.events());
    let mut sq = 0.0;
    for s in &states {
        let r = sim.reference().sample(s.time).q;
        sq += (0..15).map(|i| (s.q[i] - r[i]).powi(2)).sum::<f64>() / 15.0;
        assert!(
            s.pelvis_error < 0.01,
            "t = {}: pelvis error {}",
            s.time,
            s.pelvis_error
        );
    }
    let rms = (sq / states.len() as f64).sqrt().to_degrees();
    assert!(rms < 1.0, "joint RMS {rms}°");
    // A squat with flat feet is dynamically consistent: the assist has little to do.
    let force = states
        .iter()
        .map(|s| s.assist.force.norm())
        .fold(0.0, f64::max);
    let moment = states
        .iter()
        .map(|s| s.assist.moment.norm())
        .fold(0.0, f64::max);
    // Under 5 % of body weight, a fraction of a millimetre of pelvis error at 150 kN/m.
    assert!(
        force < 0.05 * 104.81 * 9.81 && moment < 5.0,
        "assist peak {force} N, {moment} N·m"
    );
}

#[test]
fn the_same_input_gives_the_same_bits() {
    let a = run(squat(0.6, 1.0, 1.5), SimConfig::default(), 1.5).1;
    let b = run(squat(0.6, 1.0, 1.5), SimConfig::default(), 1.5).1;
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        // Debug prints every f64 exactly (shortest round-trip), so equal text is equal bits.
        assert_eq!(format!("{x:?}"), format!("{y:?}"));
    }
}

#[test]
fn seeking_from_a_snapshot_gives_the_straight_run() {
    let config = SimConfig {
        snapshot_every: 50,
        ..SimConfig::default()
    };
    let (_, straight) = run(squat(0.6, 1.0, 1.0), config, 1.0);
    let mut sim = Simulation::new(Model::bip2000(), squat(0.6, 1.0, 1.0), config).unwrap();
    sim.step_to(0.8);
    assert!(sim.snapshots().len() >= 16);
    for t in [0.333, 0.05, 0.701] {
        sim.seek(t);
        let k = straight
            .iter()
            .position(|s| (s.time - sim.time()).abs() < 1e-9)
            .unwrap();
        assert_eq!(
            format!("{:?}", sim.state()),
            format!("{:?}", straight[k]),
            "seek {t}"
        );
    }
    sim.step_to(1.0);
    assert_eq!(
        format!("{:?}", sim.state()),
        format!("{:?}", straight.last().unwrap())
    );
    // A manual snapshot restores too.
    let snap = sim.snapshot();
    let before = sim.state().clone();
    sim.seek(0.2);
    sim.restore(&snap);
    assert_eq!(sim.state(), &before);
}

#[test]
fn a_fall_is_reported_and_the_robot_restarted() {
    // Leaning the whole body 40° forward on straight legs: no assist can hold it.
    let mut lean = standing();
    lean[1] = -0.7;
    let reference = Reference::new(vec![0.0, 0.3, 3.0], vec![standing(), lean, lean]).unwrap();
    let config = SimConfig {
        assist: Assist::None,
        ..SimConfig::default()
    };
    let (sim, states) = run(reference, config, 3.0);
    let first = sim.events().first().copied().expect("a fall");
    assert_eq!(first.kind, EventKind::Fell);
    assert!(first.time > 0.2 && first.time < 3.0, "{first:?}");
    let k = states.iter().position(|s| s.event.is_some()).unwrap();
    assert!(
        states[k].joint_error_max == 0.0,
        "restarted on the reference"
    );
    assert!(states.iter().all(|s| s.q.iter().all(|x| x.is_finite())));
}
