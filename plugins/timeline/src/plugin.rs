//! Bevy plugin of bip_timeline: the session's [`Timeline`] as a resource, playhead commands as
//! messages (from widgets, keys or tests), applied once per frame, then the playhead advanced
//! by the frame time.

use crate::Timeline;
use crate::playhead::PlayheadCommand;
use bevy::prelude::*;

/// The timeline of the session on screen (absent until a session starts).
#[derive(Resource, Deref, DerefMut)]
pub struct SessionTimeline(pub Timeline);

/// A playhead command sent by any system.
#[derive(Message, Clone, Copy, Debug)]
pub struct PlayheadMessage(pub PlayheadCommand);

/// Whether the timeline's keys act (the app turns it off while a text field has focus).
#[derive(Resource, Clone, Copy, Debug)]
pub struct TimelineKeys {
    pub enabled: bool,
}

/// Ordering of the timeline systems within `Update`.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TimelineSystems {
    /// Keys turned into commands, and the commands applied.
    Input,
    /// The playhead advanced: after this set, `current()` is the frame to show this frame.
    Playhead,
}

/// Adds the playhead messages and systems (keys: space, ←/→ step, Home/End, ↑/↓ speed, L live,
/// PageUp/PageDown the previous and next mark).
#[derive(Default)]
pub struct TimelinePlugin;

impl Plugin for TimelinePlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<PlayheadMessage>()
            .insert_resource(TimelineKeys { enabled: true })
            .configure_sets(
                Update,
                (TimelineSystems::Input, TimelineSystems::Playhead).chain(),
            )
            // Commands act on the frame on screen when they were given, before this update's
            // new frames are stored; the playhead advances (or follows the head) after.
            .add_systems(
                Update,
                (
                    read_timeline_keys,
                    apply_playhead_commands.run_if(resource_exists::<SessionTimeline>),
                )
                    .chain()
                    .in_set(TimelineSystems::Input),
            )
            .add_systems(
                Update,
                advance_playhead
                    .in_set(TimelineSystems::Playhead)
                    .run_if(resource_exists::<SessionTimeline>),
            );
    }
}

fn read_timeline_keys(
    keys: Option<Res<ButtonInput<KeyCode>>>,
    enabled: Res<TimelineKeys>,
    mut out: MessageWriter<PlayheadMessage>,
) {
    let Some(keys) = keys else { return };
    if !enabled.enabled {
        return;
    }
    let bindings = [
        (KeyCode::Space, PlayheadCommand::TogglePlayPause),
        (KeyCode::ArrowRight, PlayheadCommand::StepForward),
        (KeyCode::ArrowLeft, PlayheadCommand::StepBack),
        (KeyCode::Home, PlayheadCommand::Home),
        (KeyCode::End, PlayheadCommand::End),
        (KeyCode::ArrowUp, PlayheadCommand::Faster),
        (KeyCode::ArrowDown, PlayheadCommand::Slower),
        (KeyCode::KeyL, PlayheadCommand::Follow),
        (KeyCode::PageDown, PlayheadCommand::NextMark),
        (KeyCode::PageUp, PlayheadCommand::PreviousMark),
    ];
    for (key, command) in bindings {
        if keys.just_pressed(key) {
            out.write(PlayheadMessage(command));
        }
    }
}

fn apply_playhead_commands(
    mut timeline: ResMut<SessionTimeline>,
    mut commands: MessageReader<PlayheadMessage>,
) {
    for PlayheadMessage(c) in commands.read() {
        timeline.apply(*c);
    }
}

fn advance_playhead(mut timeline: ResMut<SessionTimeline>, time: Res<Time>) {
    timeline.advance(time.delta_secs_f64());
}
