//! Bevy plugin of bip_posture: postures of captured frames as [`PostureSolved`] messages.
//!
//! Two ways in: with a [`PostureSolver`] resource, every `FrameArrived` message is solved in
//! the update it arrives (replays, tests); with a [`SolvedFeed`], postures solved by a thread
//! next to the device (the live pipeline, where latency matters) are drained into the same
//! messages. Either way the rest of the app sees one stream.

use crate::{Posture, Solver};
use bevy::prelude::*;
use bip_model::MarkerFrame;
use bip_model::plugin::{CaptureSystems, FrameArrived};
use crossbeam_channel::Receiver;

/// A frame and its posture.
#[derive(Message, Clone, Debug)]
pub struct PostureSolved {
    pub frame: MarkerFrame,
    pub posture: Posture,
}

/// Solves arrived frames inside the ECS.
#[derive(Resource)]
pub struct PostureSolver(pub Solver);

/// Frames solved elsewhere (a solver thread).
#[derive(Resource)]
pub struct SolvedFeed {
    pub rx: Receiver<(MarkerFrame, Posture)>,
}

/// Systems that produce [`PostureSolved`] (in `PreUpdate`, after capture).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PostureSystems;

#[derive(Default)]
pub struct PosturePlugin;

impl Plugin for PosturePlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<PostureSolved>()
            .configure_sets(PreUpdate, PostureSystems.after(CaptureSystems))
            .add_systems(
                PreUpdate,
                (
                    solve_arrived_frames.run_if(resource_exists::<PostureSolver>),
                    drain_solved_feed.run_if(resource_exists::<SolvedFeed>),
                )
                    .in_set(PostureSystems),
            );
    }
}

fn solve_arrived_frames(
    mut solver: ResMut<PostureSolver>,
    mut frames: MessageReader<FrameArrived>,
    mut out: MessageWriter<PostureSolved>,
) {
    for FrameArrived(frame) in frames.read() {
        let posture = solver.0.solve(frame);
        out.write(PostureSolved {
            frame: frame.clone(),
            posture,
        });
    }
}

fn drain_solved_feed(feed: Res<SolvedFeed>, mut out: MessageWriter<PostureSolved>) {
    while let Ok((frame, posture)) = feed.rx.try_recv() {
        out.write(PostureSolved { frame, posture });
    }
}
