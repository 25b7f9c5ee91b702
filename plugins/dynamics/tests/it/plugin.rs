//! The Bevy plugin under `MinimalPlugins`: postures written as messages are simulated on the
//! thread, and the state shown at a target is the track's, forward and back.

use super::motion::squat;
use bevy::prelude::*;
use bip_dynamics::plugin::{
    DynamicsPlugin, ReferencePosture, SimulatedState, SimulationTarget, Simulator,
};
use std::time::Duration;

#[test]
fn plugin_shows_the_track_at_the_target_forward_and_back() {
    let reference = squat(0.3, 1.0, 1.0);
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, DynamicsPlugin::default()));
    for (t, q) in reference.times().iter().zip(reference.postures()) {
        app.world_mut().write_message(ReferencePosture {
            time: *t,
            q: *q,
            start_over: false,
        });
    }
    app.update();
    app.world().resource::<Simulator>().worker.finish();
    assert!(
        app.world()
            .resource::<Simulator>()
            .worker
            .wait_until(1.0, Duration::from_secs(60))
    );
    assert!(
        app.world().resource::<SimulatedState>().0.is_none(),
        "no target, nothing shown"
    );

    for t in [0.8, 0.35, 0.351, 1.0] {
        app.world_mut().resource_mut::<SimulationTarget>().0 = Some(t);
        app.update();
        let shown = app.world().resource::<SimulatedState>().0.expect("a state");
        let track = app.world().resource::<Simulator>().worker.track();
        assert_eq!(shown, *track.at(t).unwrap(), "the track's sample at {t}");
        assert!(shown.time <= t + 1e-9 && t - shown.time < 0.005 + 1e-9);
    }

    // Off: nothing shown, postures dropped.
    app.world_mut().resource_mut::<Simulator>().enabled = false;
    app.update();
    assert!(app.world().resource::<SimulatedState>().0.is_none());
}
