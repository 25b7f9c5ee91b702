//! The window: Bevy composition only. [`MirrorCorePlugin`] is the part without a renderer
//! (sources, solver, timeline, robot tree; tested under `MinimalPlugins`);
//! [`MirrorRenderPlugin`] adds the scene, markers, camera, HUD, timeline panel and screenshots.

pub mod camera;
pub mod comparison;
pub mod forces;
pub mod gpu;
pub mod hud;
pub mod markers;
pub mod save;
pub mod scene;
pub mod screenshot;
pub mod session;
pub mod simulated;

use crate::pipeline::LivePipeline;
use crate::pipeline::source::SourceSpec;
use bevy::prelude::*;
use bevy::state::app::StatesPlugin;
use bip_capture::plugin::CapturePlugin;
use bip_model::plugin::{ModelPlugin, spawn_robot};
use bip_model::{MarkerSet, Model};
use bip_posture::SolverConfig;
use bip_posture::plugin::{PosturePlugin, SolvedFeed};
use bip_timeline::plugin::TimelinePlugin;
use simulated::DynamicsSettings;
use std::error::Error;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::PoisonError;

/// What the window opens with.
pub enum Launch {
    /// A live source, solved by the pipeline's thread.
    Live {
        spec: SourceSpec,
        model: Arc<Model>,
        set: MarkerSet,
        cfg: SolverConfig,
        dynamics: DynamicsSettings,
    },
    /// A recording, solved in the background, or a posture file.
    Replay {
        opened: session::Opened,
        model: Arc<Model>,
        /// Its marker set (named or detected) and subject.
        options: session::ReplayOptions,
        /// Where the playhead opens (`None`: the first frame).
        start_at: Option<session::StartAt>,
        cfg: SolverConfig,
        dynamics: DynamicsSettings,
    },
}

/// The model, marker set and solver settings of the session.
#[derive(Resource, Clone)]
pub struct MirrorModel {
    pub model: Arc<Model>,
    pub set: MarkerSet,
    pub cfg: SolverConfig,
}

/// The running live pipeline (kept alive while the app runs).
#[derive(Resource)]
pub struct LiveHandle(pub LivePipeline);

/// The robot entity showing the current posture.
#[derive(Resource, Clone, Copy)]
pub struct MirrorRobot(pub Entity);

/// Everything but the renderer: capture, posture, timeline, robot tree, session logic and the
/// simulation beside the replay.
pub struct MirrorCorePlugin {
    pub model: MirrorModel,
    pub dynamics: DynamicsSettings,
}

impl Plugin for MirrorCorePlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<StatesPlugin>() {
            app.add_plugins(StatesPlugin);
        }
        app.add_plugins((
            CapturePlugin,
            PosturePlugin,
            TimelinePlugin,
            ModelPlugin,
            session::SessionPlugin,
            simulated::SimulatedPlugin {
                model: self.model.model.clone(),
                settings: self.dynamics,
            },
        ))
        .insert_resource(self.model.clone())
        .add_systems(PreStartup, spawn_mirror_robot);
    }
}

fn spawn_mirror_robot(mut commands: Commands, model: Res<MirrorModel>) {
    let robot = spawn_robot(&mut commands, model.model.clone());
    commands.insert_resource(MirrorRobot(robot));
}

/// Save a screenshot after this many frames, then exit.
#[derive(Clone, Debug)]
pub struct ScreenshotPlan {
    pub path: PathBuf,
    pub frames: u32,
}

/// The window, scene, HUD and timeline panel.
pub struct MirrorRenderPlugin {
    pub screenshot: Option<ScreenshotPlan>,
}

impl Plugin for MirrorRenderPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(DefaultPlugins.set(WindowPlugin {
            primary_window: Some(Window {
                title: "bipmirror".into(),
                resolution: bevy::window::WindowResolution::new(1280, 800),
                ..default()
            }),
            ..default()
        }))
        // The HUD spawns its own egui camera over the whole window (the 3D camera's viewport
        // would otherwise become egui's screen).
        .insert_resource(bevy_egui::EguiGlobalSettings {
            auto_create_primary_context: false,
            ..default()
        })
        .add_plugins(bevy_egui::EguiPlugin::default())
        .add_plugins((
            scene::ScenePlugin,
            markers::MarkersPlugin,
            camera::OrbitCameraPlugin,
            hud::HudPlugin,
            forces::ForcesPlugin,
        ));
        if let Some(plan) = &self.screenshot {
            app.add_plugins(screenshot::ScreenshotPlugin {
                path: plan.path.clone(),
                frames: plan.frames,
            });
        }
    }
}

/// Opens the window on `launch` and runs until it is closed.
pub fn run(launch: Launch, screenshot: Option<ScreenshotPlan>) -> Result<(), Box<dyn Error>> {
    let mut app = App::new();
    let mut live_stats = None;
    match launch {
        Launch::Live {
            spec,
            model,
            set,
            cfg,
            dynamics,
        } => {
            let pipeline = LivePipeline::start(spec, model.clone(), set.clone(), cfg)?;
            live_stats = Some(pipeline.stats.clone());
            app.add_plugins(MirrorRenderPlugin { screenshot })
                .add_plugins(MirrorCorePlugin {
                    model: MirrorModel { model, set, cfg },
                    dynamics,
                })
                .insert_resource(SolvedFeed {
                    rx: pipeline.solved.clone(),
                })
                .insert_resource(LiveHandle(pipeline));
        }
        Launch::Replay {
            opened,
            model,
            options,
            start_at,
            cfg,
            dynamics,
        } => {
            if let Some(at) = start_at {
                app.insert_resource(at);
            }
            // No live source: the live marker set is only the default one.
            let set = MarkerSet::report13(&model);
            app.add_plugins(MirrorRenderPlugin { screenshot })
                .add_plugins(MirrorCorePlugin {
                    model: MirrorModel { model, set, cfg },
                    dynamics,
                })
                .insert_resource(options)
                .add_systems(Startup, {
                    let mut pending = Some(opened);
                    move |world: &mut World| {
                        if let Some(opened) = pending.take() {
                            opened.enter(world);
                        }
                    }
                });
        }
    }
    let exit = app.run();
    if let Some(stats) = live_stats {
        // What the pipeline did while the window was open (the window's own `run --headless`).
        let s = stats.lock().unwrap_or_else(PoisonError::into_inner);
        eprintln!(
            "bipmirror: live pipeline: {} frames solved, latency arrival → posture p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            s.solved,
            s.latency.quantile(0.5),
            s.latency.quantile(0.99),
            s.latency.max()
        );
    }
    match exit {
        AppExit::Success => Ok(()),
        AppExit::Error(code) => Err(format!("the window exited with code {code}").into()),
    }
}
