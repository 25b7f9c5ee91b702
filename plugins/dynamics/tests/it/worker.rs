//! The simulation thread and its track: a run fed posture by posture, at any pace, is the
//! straight run; restarts, new settings, refused postures and clearing do what they say.

use super::motion::squat;
use bip_dynamics::filter::CausalFilter;
use bip_dynamics::rnea::NV;
use bip_dynamics::sim::{EventKind, Reference, SimConfig, Simulation};
use bip_dynamics::track::{FootPressure, SAMPLE_INTERVAL_S, SimTrack, TrackSample};
use bip_dynamics::worker::{Feed, LIVE_CUTOFF_HZ, ReferenceFilter, SimWorker};
use bip_model::{Model, standing};
use std::time::Duration;

const WAIT: Duration = Duration::from_secs(120);

fn feed(worker: &SimWorker, reference: &Reference, pause_every: usize) {
    for (i, (t, q)) in reference
        .times()
        .iter()
        .zip(reference.postures())
        .enumerate()
    {
        worker.push_reference(*t, *q);
        if pause_every > 0 && i % pause_every == 0 {
            // Let the thread catch up now and then, so postures arrive while it steps.
            std::thread::sleep(Duration::from_millis(3));
        }
    }
}

fn config() -> SimConfig {
    SimConfig {
        snapshot_every: 0,
        ..SimConfig::default()
    }
}

#[test]
fn a_run_fed_posture_by_posture_is_the_straight_run() {
    let reference = squat(0.3, 1.0, 1.5);
    let end = reference.span().1;
    for pause_every in [0, 7] {
        let mut straight = Simulation::new(Model::bip2000(), reference.clone(), config()).unwrap();
        let worker = SimWorker::start(Model::bip2000(), config()).unwrap();
        feed(&worker, &reference, pause_every);
        worker.finish();
        assert!(worker.wait_until(end, WAIT), "the thread reaches the end");
        let track = worker.track();
        let expected = (end / SAMPLE_INTERVAL_S).round() as usize + 1;
        assert_eq!(track.len(), expected, "a sample every 5 ms from the start");
        for i in 0..track.len() {
            let s = track.get(i).unwrap();
            straight.step_to(s.time);
            assert!((straight.time() - s.time).abs() < 1e-9);
            let sample = TrackSample::new(
                straight.state(),
                straight.reference_dynamics(),
                &reference.sample(s.time).q,
            );
            assert_eq!(
                *s, sample,
                "sample {i} at {:.3} s (pause every {pause_every})",
                s.time
            );
        }
        let status = worker.status();
        assert!(status.realtime_factor > 0.0 && status.falls == 0 && status.refused == 0);
        assert!(
            status.lag().is_some_and(|l| l < 1e-9),
            "caught up: {:?}",
            status.lag()
        );
    }
}

/// `reference` through the live feed's causal filter, as the thread filters it.
fn causally_filtered(reference: &Reference) -> Reference {
    let mut f = CausalFilter::<NV>::new(LIVE_CUTOFF_HZ).unwrap();
    let (mut qs, mut vs, mut accs) = (Vec::new(), Vec::new(), Vec::new());
    for (t, q) in reference.times().iter().zip(reference.postures()) {
        let mut u = [0.0; NV];
        u.copy_from_slice(&q[..NV]);
        let (mut x, mut v, mut a) = ([0.0; NV], [0.0; NV], [0.0; NV]);
        f.push(*t, &u, &mut x, &mut v, &mut a);
        let mut qf = *q;
        qf[..NV].copy_from_slice(&x);
        qs.push(qf);
        vs.push(v);
        accs.push(a);
    }
    Reference::with_derivatives(reference.times().to_vec(), qs, vs, accs).unwrap()
}

#[test]
fn a_live_feed_is_the_straight_run_of_the_causally_filtered_postures() {
    // Noise on the knees, as a live solver gives.
    let clean = squat(0.3, 1.0, 1.2);
    let noisy: Vec<_> = clean
        .postures()
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let mut q = *q;
            q[2] += 0.01 * ((i * 7919 % 13) as f64 / 6.0 - 1.0);
            q[6] -= 0.01 * ((i * 104_729 % 11) as f64 / 5.0 - 1.0);
            q
        })
        .collect();
    let raw = Reference::new(clean.times().to_vec(), noisy).unwrap();
    let filtered = causally_filtered(&raw);
    let end = raw.span().1;
    let mut straight = Simulation::new(Model::bip2000(), filtered.clone(), config()).unwrap();
    let worker = SimWorker::start_with(Model::bip2000(), config(), Feed::LIVE).unwrap();
    feed(&worker, &raw, 5);
    // Filtered postures come with their derivatives: the thread need not wait for the next one.
    assert!(
        worker.wait_until(end, WAIT),
        "the thread reaches the last posture"
    );
    let track = worker.track();
    for i in 0..track.len() {
        let s = track.get(i).unwrap();
        straight.step_to(s.time);
        let expected = TrackSample::new(
            straight.state(),
            straight.reference_dynamics(),
            &filtered.sample(s.time).q,
        );
        assert_eq!(*s, expected, "sample {i} at {:.3} s", s.time);
    }
    // The filter's delay is what the feed says.
    assert!((ReferenceFilter::LIVE.delay_s() - 0.0375).abs() < 1e-4);
    // The filtered knee is smoother than the raw one: less second difference.
    let roughness = |r: &Reference| -> f64 {
        let p = r.postures();
        (1..p.len() - 1)
            .map(|k| (p[k + 1][2] - 2.0 * p[k][2] + p[k - 1][2]).abs())
            .sum()
    };
    assert!(roughness(&filtered) < 0.2 * roughness(&raw));
}

#[test]
fn a_live_feed_keeps_only_its_recent_postures() {
    // 10 s of squats at 100 Hz, 1 s kept (forgotten in pieces: 1 to 2 s behind).
    let squats = squat(0.3, 1.0, 10.0);
    let end = squats.span().1;
    let live = Feed {
        keep_reference_s: Some(1.0),
        ..Feed::LIVE
    };
    let worker = SimWorker::start_with(Model::bip2000(), config(), live).unwrap();
    feed(&worker, &squats, 0);
    assert!(worker.wait_until(end, WAIT));
    let kept = worker.status().reference_postures;
    assert!((100..=202).contains(&kept), "{kept} postures kept of 1001");
    // A restart before what is kept starts at the oldest posture kept.
    worker.restart_at(1.0);
    assert!(worker.wait_until(end, WAIT));
    let track = worker.track();
    let restarted = (0..track.len())
        .rev()
        .map(|i| track.get(i).unwrap())
        .find(|s| s.joint_rms == 0.0 && s.time > 1.0)
        .expect("a sample placed on the kinematics");
    assert!(
        (end - 2.0 - 0.01..=end - 1.0).contains(&restarted.time),
        "restarted at {}",
        restarted.time
    );
    assert_eq!(worker.status().restarts, 1);
}

#[test]
fn the_thread_stays_one_posture_behind_until_told_there_are_no_more() {
    let reference = squat(0.2, 1.0, 0.5);
    let worker = SimWorker::start(Model::bip2000(), config()).unwrap();
    feed(&worker, &reference, 0);
    let times = reference.times();
    let before_last = times[times.len() - 2];
    assert!(worker.wait_until(before_last, WAIT));
    std::thread::sleep(Duration::from_millis(50));
    let until = worker.status().simulated_until.unwrap();
    assert!(
        (until - before_last).abs() < 1e-6,
        "held at the posture before the last: {until}"
    );
    worker.finish();
    assert!(worker.wait_until(reference.span().1, WAIT));
}

/// A squat whose second half stands 2 m further on (a recording's subject gone for a while):
/// told to start over where it jumps, the thread places the robot there, the same run at every
/// pace of feeding; not told, it drags the robot across.
#[test]
fn a_start_over_places_the_robot_after_a_jump_at_any_pace() {
    let squat = squat(0.3, 1.0, 1.5);
    let jump = squat.times()[squat.times().len() / 2];
    let postures: Vec<_> = squat
        .times()
        .iter()
        .zip(squat.postures())
        .map(|(&t, q)| {
            let mut q = *q;
            if t >= jump {
                q[15] += 2.0;
            }
            q
        })
        .collect();
    let reference = Reference::new(squat.times().to_vec(), postures).unwrap();
    let end = reference.span().1;
    let run = |start_over: bool, pause_every: usize| {
        let worker = SimWorker::start(Model::bip2000(), config()).unwrap();
        for (i, (&t, q)) in reference
            .times()
            .iter()
            .zip(reference.postures())
            .enumerate()
        {
            worker.push_reference(t, *q);
            if start_over && t == jump {
                worker.start_over_at(t);
            }
            if pause_every > 0 && i % pause_every == 0 {
                std::thread::sleep(Duration::from_millis(3));
            }
        }
        worker.finish();
        assert!(worker.wait_until(end, WAIT), "the thread reaches the end");
        let track = worker.track();
        let samples: Vec<TrackSample> = (0..track.len()).map(|i| *track.get(i).unwrap()).collect();
        (samples, worker.status().restarts)
    };
    let worst =
        |samples: &[TrackSample]| samples.iter().map(|s| s.pelvis_error).fold(0.0, f32::max);
    let (placed, restarts) = run(true, 0);
    assert_eq!(restarts, 1);
    assert!(worst(&placed) < 0.05, "pelvis off by {} m", worst(&placed));
    assert!(
        placed
            .iter()
            .any(|s| (s.time - jump).abs() < 1e-9 && s.pelvis_error == 0.0),
        "placed on the kinematics at the jump"
    );
    assert_eq!(run(true, 7).0, placed, "the same run whatever the pace");
    let (dragged, _) = run(false, 0);
    assert!(worst(&dragged) > 0.3, "dragged: {} m", worst(&dragged));
}

#[test]
fn restart_settings_refusals_and_clear() {
    let reference = squat(0.3, 1.0, 1.0);
    let end = reference.span().1;
    let worker = SimWorker::start(Model::bip2000(), config()).unwrap();
    feed(&worker, &reference, 0);
    worker.finish();
    assert!(worker.wait_until(end, WAIT));

    // A NaN posture is refused and said; the run goes on.
    let mut bad = standing();
    bad[4] = f64::NAN;
    worker.push_reference(end + 0.01, bad);
    assert!(worker.wait_until(end, WAIT));
    {
        let s = worker.status();
        assert_eq!(s.refused, 1);
        assert!(
            s.last_error
                .as_deref()
                .is_some_and(|e| e.contains("refused"))
        );
    }

    // Restart at 0.5 s: the track is cut there and starts again on the kinematics.
    worker.restart_at(0.5);
    assert!(worker.wait_until(end, WAIT));
    {
        let track = worker.track();
        let at = track.at(0.5).unwrap();
        assert!((at.time - 0.5).abs() < 1e-9);
        assert_eq!(at.joint_rms, 0.0, "placed on the kinematics");
        assert_eq!(at.q[3], reference.sample(0.5).q[3] as f32);
        assert!(
            track.span().unwrap().1 >= end - 1e-6,
            "simulated on to the end"
        );
        assert_eq!(worker.status().restarts, 1);
    }

    // New settings: simulated again from the first posture with them.
    let mu = 0.3;
    worker.configure(SimConfig { mu, ..config() });
    assert!(worker.wait_until(end, WAIT));
    assert_eq!(worker.status().config.mu, mu);
    assert_eq!(worker.track().span().unwrap().0, 0.0);

    worker.clear();
    std::thread::sleep(Duration::from_millis(50));
    assert!(worker.track().is_empty());
    assert!(worker.status().simulated_until.is_none());
}

fn sample(time: f64) -> TrackSample {
    TrackSample {
        time,
        q: [0.0; 21],
        tau: [0.0; 15],
        tau_kinematic: [0.0; 15],
        grf_simulated: [0.0; 2],
        grf_kinematic: [0.0; 2],
        pressure_simulated: [FootPressure::NONE; 2],
        pressure_kinematic: [FootPressure::NONE; 2],
        ground_mm: 0,
        residual_n: 0.0,
        assist_n: 0.0,
        joint_rms: 0.0,
        pelvis_error: 0.0,
        event: Some(EventKind::Fell).filter(|_| time > 1e9),
    }
}

#[test]
fn track_lookup_cut_and_memory() {
    let mut track = SimTrack::new();
    assert!(track.at(0.0).is_none() && track.span().is_none());
    let n = 10_000; // spans chunks
    for i in 0..n {
        track.push(sample(i as f64 * SAMPLE_INTERVAL_S));
    }
    track.push(sample(1.0)); // earlier than the last: ignored
    assert_eq!(track.len(), n);
    assert!(track.at(-0.001).is_none());
    assert_eq!(track.index_at(0.0), Some(0));
    assert_eq!(track.index_at(0.0074), Some(1));
    assert_eq!(track.index_at(0.010), Some(2));
    assert_eq!(track.index_at(1e6), Some(n - 1));
    assert_eq!(track.range(1.0, 2.0, 10).count(), 21);
    let last = (n - 1) as f64 * SAMPLE_INTERVAL_S;
    assert!(track.covering(last + 0.004, 0.005).is_some());
    assert!(
        track.covering(last + 0.006, 0.005).is_none(),
        "not simulated that far"
    );
    let bytes = track.heap_bytes();
    let per_hour = size_of::<TrackSample>() as f64 * 3600.0 / SAMPLE_INTERVAL_S;
    assert!(per_hour <= 200e6, "{per_hour} B per simulated hour");
    assert!(bytes >= n * size_of::<TrackSample>() && bytes < 2 * n * size_of::<TrackSample>());
    track.truncate_from(25.0); // sample 5000 and after go
    assert_eq!(track.len(), 5000);
    assert!((track.span().unwrap().1 - 4999.0 * SAMPLE_INTERVAL_S).abs() < 1e-9);
    track.push(sample(25.0));
    assert_eq!(track.len(), 5001);
    track.truncate_from(0.0);
    assert!(track.is_empty());
}
