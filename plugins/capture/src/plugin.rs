//! Bevy plugin of bip_capture: marker frames from any source into the ECS. A source (driver,
//! emulator, synthetic subject, file) runs outside Bevy and hands frames over a channel; the
//! plugin drains it once per update into [`FrameArrived`] messages and keeps a
//! [`SourceStatus`] for the HUD.

use crate::MarkerFrame;
use bevy::prelude::*;
/// The message and system set of the marker stream, declared in `bip_model` (below capture and
/// posture) and re-exported here.
pub use bip_model::plugin::{CaptureSystems, FrameArrived};
use crossbeam_channel::{Receiver, TryRecvError};

/// The channel frames arrive on, with the name of their source.
#[derive(Resource)]
pub struct MarkerFeed {
    pub rx: Receiver<MarkerFrame>,
}

/// Connection state of the source, for display.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SourceState {
    #[default]
    Connecting,
    Streaming,
    /// The source ended (end of a recording) or its channel closed.
    Ended,
    /// Lost and trying again.
    Reconnecting,
}

/// What the HUD shows about the source.
#[derive(Resource, Debug, Clone, Default)]
pub struct SourceStatus {
    pub name: String,
    pub state: SourceState,
    /// Nominal or measured frame rate (Hz).
    pub rate_hz: f64,
    pub frames: u64,
    /// Frames lost by the device or the link (frame-number gaps).
    pub dropped: u64,
    /// Replies rejected (bad CRC or framing).
    pub corrupt: u64,
    /// Times the link was opened again after it broke.
    pub reconnects: u64,
    /// Why the link last broke or a reply was refused, one line.
    pub last_error: Option<String>,
}

/// Drains [`MarkerFeed`] into [`FrameArrived`] messages.
#[derive(Default)]
pub struct CapturePlugin;

impl Plugin for CapturePlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<FrameArrived>()
            .init_resource::<SourceStatus>()
            .add_systems(
                PreUpdate,
                drain_marker_feed
                    .in_set(CaptureSystems)
                    .run_if(resource_exists::<MarkerFeed>),
            );
    }
}

fn drain_marker_feed(
    feed: Res<MarkerFeed>,
    mut status: ResMut<SourceStatus>,
    mut out: MessageWriter<FrameArrived>,
) {
    loop {
        match feed.rx.try_recv() {
            Ok(frame) => {
                status.frames += 1;
                status.state = SourceState::Streaming;
                out.write(FrameArrived(frame));
            }
            Err(TryRecvError::Empty) => break,
            Err(TryRecvError::Disconnected) => {
                status.state = SourceState::Ended;
                break;
            }
        }
    }
}
