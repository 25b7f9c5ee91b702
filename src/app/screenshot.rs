//! `--screenshot PATH --frames N`: render N frames, save the window to PATH, exit. Anyone can
//! then check the picture without a person at the screen (see `.ci/screenshot-check`).

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use std::path::PathBuf;

/// Frames to wait for a capture before giving up.
const CAPTURE_TIMEOUT_FRAMES: u32 = 600;

pub struct ScreenshotPlugin {
    pub path: PathBuf,
    pub frames: u32,
}

#[derive(Resource)]
struct ScreenshotPlan {
    path: PathBuf,
    frames: u32,
    elapsed: u32,
}

impl Plugin for ScreenshotPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(ScreenshotPlan {
            path: self.path.clone(),
            frames: self.frames,
            elapsed: 0,
        })
        .add_systems(Last, take_screenshot);
    }
}

fn take_screenshot(
    mut commands: Commands,
    mut plan: ResMut<ScreenshotPlan>,
    mut exit: MessageWriter<AppExit>,
) {
    plan.elapsed += 1;
    if plan.elapsed == plan.frames {
        let mut save = save_to_disk(plan.path.clone());
        commands.spawn(Screenshot::primary_window()).observe(
            move |captured: On<ScreenshotCaptured>, mut exit: MessageWriter<AppExit>| {
                save(captured);
                exit.write(AppExit::Success);
            },
        );
    } else if plan.elapsed > plan.frames + CAPTURE_TIMEOUT_FRAMES {
        error!("no screenshot captured after {CAPTURE_TIMEOUT_FRAMES} frames");
        exit.write(AppExit::from_code(3));
    }
}
