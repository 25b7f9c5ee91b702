//! The rapier simulation: standing still without help, tracking a squat with little assist,
//! determinism, snapshots, falls.

use super::motion::squat;
use bip_dynamics::sim::{Assist, EventKind, Reference, SimConfig, SimState, Simulation};
use bip_model::{Model, Q, standing};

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
    // Under 5 % of body weight, a fraction of a millimetre of pelvis error at 100 kN/m.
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
