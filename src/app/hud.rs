//! The egui HUD: a side panel (session, source state, solver figures with the unobserved DOFs,
//! body dimensions, display toggles, app frame rate), the timeline panel at the bottom
//! (transport bar and plots), marker labels over the scene, and the 3D viewport fitted to the
//! space the panels leave.

use super::camera::UiCapture;
use super::comparison::{DynamicsView, ghost_colour};
use super::save::save_session;
use super::scene::SceneToggles;
use super::session::{self, AppMode, Displayed, ReplayOptions, ReplaySession};
use super::{LiveHandle, MirrorModel};
use bevy::camera::Viewport;
use bevy::camera::visibility::RenderLayers;
use bevy::diagnostic::{DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, PrimaryEguiContext, egui};
use bip_capture::plugin::{SourceState, SourceStatus};
use bip_posture::{DimensionMode, PostureFlags};
use bip_timeline::playhead::PlayheadCommand;
use bip_timeline::plugin::{PlayheadMessage, SessionTimeline, TimelineKeys};
use bip_timeline::ui::{PlotPanel, coverage_band, transport_bar};
use std::sync::atomic::Ordering;

/// State of the HUD's own widgets.
#[derive(Resource)]
struct HudState {
    plots: PlotPanel,
    open_path: String,
    save_path: String,
    message: String,
    commands: Vec<PlayheadCommand>,
}

/// The display toggles and figures, and the simulation's part of the HUD.
#[derive(SystemParam)]
struct Panels<'w, 's> {
    toggles: ResMut<'w, SceneToggles>,
    replay_options: ResMut<'w, ReplayOptions>,
    diagnostics: Res<'w, DiagnosticsStore>,
    dynamics: DynamicsView<'w, 's>,
}

pub struct HudPlugin;

impl Plugin for HudPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(FrameTimeDiagnosticsPlugin::default())
            .add_systems(Startup, (init_hud, spawn_ui_camera))
            .add_systems(PreUpdate, update_source_status)
            .add_systems(EguiPrimaryContextPass, draw_hud);
    }
}

fn init_hud(mut commands: Commands, model: Res<MirrorModel>) {
    let names = (0..bip_model::NQ)
        .map(|i| model.model.q_name(i).to_string())
        .collect();
    // Right knee, right hip (sagittal) and left knee: the gait's largest angles.
    commands.insert_resource(HudState {
        plots: PlotPanel::new(names, vec![2, 3, 6]),
        open_path: String::new(),
        save_path: "session".into(),
        message: String::new(),
        commands: Vec::new(),
    });
}

/// The camera egui draws with: the whole window, after the 3D camera, drawing nothing else. The
/// egui screen is its viewport, so it must not be the 3D camera, whose viewport the panels shrink.
fn spawn_ui_camera(mut commands: Commands) {
    commands.spawn((
        PrimaryEguiContext,
        Camera2d,
        RenderLayers::none(),
        Camera {
            order: 1,
            clear_color: ClearColorConfig::None,
            ..default()
        },
    ));
}

fn update_source_status(live: Option<Res<LiveHandle>>, mut status: ResMut<SourceStatus>) {
    let Some(live) = live else { return };
    let src = &live.0.source;
    status.name.clone_from(&src.name);
    status.rate_hz = src.rate_hz;
    status.frames = src.counters.frames.load(Ordering::Relaxed);
    status.dropped = src.counters.lost();
    status.corrupt = src.counters.corrupt.load(Ordering::Relaxed);
    status.reconnects = src.counters.reconnects.load(Ordering::Relaxed);
    status.last_error = src.counters.last_error();
    status.state = if status.frames == 0 {
        SourceState::Connecting
    } else if src.counters.connected.load(Ordering::Relaxed) {
        SourceState::Streaming
    } else {
        SourceState::Reconnecting
    };
}

fn draw_hud(
    mut contexts: EguiContexts,
    mut commands: Commands,
    mut hud: ResMut<HudState>,
    timeline: Option<Res<SessionTimeline>>,
    shown: Res<Displayed>,
    status: Res<SourceStatus>,
    mode: Res<State<AppMode>>,
    replay: Option<Res<ReplaySession>>,
    mut model: ResMut<MirrorModel>,
    mut panels: Panels,
    mut capture: ResMut<UiCapture>,
    mut keys: ResMut<TimelineKeys>,
    mut playhead: MessageWriter<PlayheadMessage>,
    mut camera: Query<(&mut Camera, &GlobalTransform), With<Camera3d>>,
    window: Single<&Window, With<PrimaryWindow>>,
) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    let mut root = egui::Ui::new(
        ctx.clone(),
        "viewport".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    let hud = &mut *hud;
    let weight_n = model.model.total_mass() * 9.81;
    let right = egui::Panel::right("hud")
        .default_size(300.0)
        .resizable(true)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                session_section(
                    ui,
                    &mut commands,
                    hud,
                    *mode.get(),
                    replay.as_deref(),
                    &mut panels.replay_options,
                    &mut model,
                    has_live_source(&status),
                );
                source_section(ui, &status, *mode.get(), replay.as_deref());
                solver_section(ui, &shown, &model);
                residuals_section(ui, &shown);
                panels.dynamics.section(ui, weight_n);
                display_section(ui, &mut panels.toggles, &panels.diagnostics);
            });
        });
    let bottom = egui::Panel::bottom("timeline")
        .default_size(330.0)
        .min_size(240.0)
        .resizable(true)
        .show(&mut root, |ui| {
            if let Some(t) = &timeline {
                // A recording that fits no marker set is shown unsolved: nothing is computing.
                let solving = *mode.get() == AppMode::Live
                    || replay.as_deref().is_some_and(|r| r.solve.is_some());
                transport_bar(ui, t, solving, &mut hud.commands);
                let until = panels.dynamics.simulated_until();
                if until.is_some() {
                    let hover = format!("simulated up to {:.2} s", until.unwrap_or(0.0));
                    coverage_band(ui, t, until, ghost_colour(), &hover);
                }
                let dynamics = &panels.dynamics;
                let m = &model.model;
                hud.plots.show(
                    ui,
                    t,
                    |chosen, window| dynamics.plots(chosen, window, m, weight_n),
                    &mut hud.commands,
                );
            } else {
                ui.label("waiting for the first frame…");
            }
        });
    for c in hud.commands.drain(..) {
        playhead.write(PlayheadMessage(c));
    }
    capture.pointer = ctx.egui_wants_pointer_input() || ctx.is_pointer_over_egui();
    capture.keyboard = ctx.egui_wants_keyboard_input();
    keys.enabled = !capture.keyboard;
    let scale = window.scale_factor();
    let (w, h) = (window.physical_width(), window.physical_height());
    let right_px = (right.response.rect.width() * scale) as u32;
    let bottom_px = (bottom.response.rect.height() * scale) as u32;
    if let Ok((mut cam, cam_tf)) = camera.single_mut() {
        let size = UVec2::new(
            w.saturating_sub(right_px).max(1),
            h.saturating_sub(bottom_px).max(1),
        );
        cam.viewport = Some(Viewport {
            physical_position: UVec2::ZERO,
            physical_size: size,
            ..default()
        });
        if panels.toggles.labels {
            draw_labels(&ctx, &cam, cam_tf, &shown, scale);
        }
    }
    Ok(())
}

fn draw_labels(
    ctx: &egui::Context,
    cam: &Camera,
    tf: &GlobalTransform,
    shown: &Displayed,
    _scale: f32,
) {
    let Some(labels) = &shown.labels else { return };
    let painter = ctx.layer_painter(egui::LayerId::background());
    for (label, p) in labels.iter().zip(&shown.observed) {
        if let Some(p) = p
            && let Ok(s) = cam.world_to_viewport(tf, *p)
        {
            let at = egui::pos2(s.x + 6.0, s.y - 6.0);
            painter.text(
                at,
                egui::Align2::LEFT_BOTTOM,
                label,
                egui::FontId::monospace(11.0),
                egui::Color32::WHITE,
            );
        }
    }
}

fn session_section(
    ui: &mut egui::Ui,
    commands: &mut Commands,
    hud: &mut HudState,
    mode: AppMode,
    replay: Option<&ReplaySession>,
    replay_options: &mut ReplayOptions,
    model: &mut MirrorModel,
    has_live: bool,
) {
    ui.heading("Session");
    match (mode, replay) {
        (AppMode::Replay, Some(r)) => {
            ui.label(format!("recording: {}", r.name));
            if let Some(s) = &r.solve {
                let (done, total) = s.progress();
                if s.is_calibrating() {
                    ui.horizontal(|ui| {
                        ui.spinner();
                        ui.label("calibrating the subject on a window of the recording…");
                    });
                } else {
                    ui.add(
                        egui::ProgressBar::new(done as f32 / total.max(1) as f32)
                            .text(format!("solved {done} / {total}")),
                    );
                }
                if let Some(e) = s.failure() {
                    ui.colored_label(egui::Color32::LIGHT_RED, e);
                }
                for note in s.notes() {
                    ui.colored_label(egui::Color32::YELLOW, note);
                }
            }
            if let Some(e) = &r.error {
                ui.colored_label(egui::Color32::LIGHT_RED, e);
            }
            if !r.postures_only {
                set_chooser(ui, commands, r, replay_options);
            }
            for note in &r.notes {
                ui.colored_label(egui::Color32::YELLOW, note);
            }
            if has_live && ui.button("back to live").clicked() {
                commands.queue(session::go_live);
            }
        }
        _ => {
            ui.label("live");
        }
    }
    ui.horizontal(|ui| {
        ui.add(
            egui::TextEdit::singleline(&mut hud.open_path)
                .hint_text("recording.c3d")
                .desired_width(170.0),
        );
        if ui.button("open").clicked() {
            let path = std::path::PathBuf::from(hud.open_path.trim());
            match session::Opened::read(&path) {
                Ok(opened) => {
                    commands.queue(move |world: &mut World| opened.enter(world));
                    hud.message.clear();
                }
                Err(e) => hud.message = e,
            }
        }
    });
    ui.collapsing("solver settings", |ui| {
        let mut free = model.cfg.dims == DimensionMode::Free;
        ui.horizontal(|ui| {
            ui.label("dimensions");
            ui.radio_value(&mut free, true, "free");
            ui.radio_value(&mut free, false, "calibrated");
        });
        model.cfg.dims = if free {
            DimensionMode::Free
        } else {
            match model.cfg.dims {
                DimensionMode::Calibrated { window_frames } => {
                    DimensionMode::Calibrated { window_frames }
                }
                DimensionMode::Free => DimensionMode::Calibrated { window_frames: 300 },
            }
        };
        ui.add(
            egui::Slider::new(&mut model.cfg.prior_weight, 1e-6..=1.0)
                .logarithmic(true)
                .text("prior weight"),
        );
        if mode == AppMode::Live {
            ui.label(format!("live markers: {}", model.set.name()));
        }
        if mode == AppMode::Replay && ui.button("solve again").clicked() {
            commands.queue(session::resolve_replay);
        }
    });
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(&mut hud.save_path).desired_width(170.0));
        if ui
            .button("save session")
            .on_hover_text("<path>.c3d + <path>.mot + <path>.json")
            .clicked()
        {
            let base = std::path::PathBuf::from(hud.save_path.trim());
            commands.queue(move |world: &mut World| {
                let message = match save_session(world, &base) {
                    Ok(s) => s,
                    Err(e) => format!("not saved: {e}"),
                };
                world.resource_mut::<HudState>().message = message;
            });
        }
    });
    if !hud.message.is_empty() {
        ui.label(&hud.message);
    }
    ui.separator();
}

/// The recording's marker set, how its labels fit it, and a choice of another (or detection).
fn set_chooser(
    ui: &mut egui::Ui,
    commands: &mut Commands,
    replay: &ReplaySession,
    options: &mut ReplayOptions,
) {
    let shown = replay.set.as_ref().map_or("none", |s| s.name());
    let how = if options.markers.is_some() {
        "chosen"
    } else if options.subject.is_some() {
        "the subject's"
    } else {
        "detected"
    };
    ui.horizontal(|ui| {
        ui.label("markers:");
        let mut choice = options.markers.clone();
        egui::ComboBox::from_id_salt("marker-set")
            .selected_text(format!("{shown} ({how})"))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut choice, None, "detect from the labels");
                for name in bip_model::BUILTIN_NAMES {
                    ui.selectable_value(&mut choice, Some(name.to_string()), name);
                }
            });
        if choice != options.markers {
            options.markers = choice;
            commands.queue(session::resolve_replay);
        }
    });
    if let Some(m) = &replay.matching {
        let missing: Vec<&str> = m
            .missing_required
            .iter()
            .chain(&m.missing_optional)
            .map(String::as_str)
            .collect();
        ui.label(format!(
            "{} found, {} missing, {} unused",
            m.found.len(),
            missing.len(),
            m.unused.len()
        ))
        .on_hover_text(format!(
            "missing: {}\nunused (not in the set): {}",
            if missing.is_empty() {
                "none".into()
            } else {
                missing.join(" ")
            },
            if m.unused.is_empty() {
                "none".into()
            } else {
                m.unused.join(" ")
            }
        ));
    }
}

/// Each marker's residual on the frame on screen (observed − where the model puts it), largest
/// first; markers of the set hidden on this frame are counted.
fn residuals_section(ui: &mut egui::Ui, shown: &Displayed) {
    let Some(labels) = &shown.labels else { return };
    let mut seen: Vec<(&str, f32)> = Vec::new();
    let mut hidden = 0;
    for ((label, o), p) in labels.iter().zip(&shown.observed).zip(&shown.predicted) {
        match (o, p) {
            (Some(o), Some(p)) => seen.push((label, o.distance(*p) * 1e3)),
            (None, Some(_)) => hidden += 1,
            _ => {}
        }
    }
    if seen.is_empty() && hidden == 0 {
        return;
    }
    seen.sort_by(|a, b| b.1.total_cmp(&a.1));
    egui::CollapsingHeader::new(format!(
        "marker residuals ({} seen, {hidden} hidden)",
        seen.len()
    ))
    .id_salt("residuals")
    .show(ui, |ui| {
        egui::Grid::new("marker-residuals")
            .num_columns(2)
            .show(ui, |ui| {
                for (label, mm) in seen.iter().take(12) {
                    ui.label(*label);
                    let colour = if *mm > 40.0 {
                        egui::Color32::LIGHT_RED
                    } else if *mm > 20.0 {
                        egui::Color32::YELLOW
                    } else {
                        egui::Color32::GRAY
                    };
                    ui.colored_label(colour, format!("{mm:.1} mm"));
                    ui.end_row();
                }
            });
    });
    ui.separator();
}

/// Whether the app was started on a live source (it keeps capturing while a recording is shown).
fn has_live_source(status: &SourceStatus) -> bool {
    !status.name.is_empty()
}

fn source_section(
    ui: &mut egui::Ui,
    status: &SourceStatus,
    mode: AppMode,
    replay: Option<&ReplaySession>,
) {
    ui.heading("Source");
    if let (AppMode::Replay, Some(r)) = (mode, replay) {
        ui.label(format!("{} frames at {:.1} Hz", r.frames.len(), r.rate_hz));
    }
    let (state, colour) = match status.state {
        SourceState::Connecting => ("connecting", egui::Color32::YELLOW),
        SourceState::Streaming => ("streaming", egui::Color32::LIGHT_GREEN),
        SourceState::Ended => ("ended", egui::Color32::GRAY),
        SourceState::Reconnecting => ("reconnecting", egui::Color32::LIGHT_RED),
    };
    if !has_live_source(status) {
        ui.label("no live source (a recording opened with `view`)");
        ui.separator();
        return;
    }
    if mode == AppMode::Replay {
        ui.label("live capture, still recording in the background:");
    }
    ui.label(status.name.as_str());
    egui::Grid::new("source").num_columns(2).show(ui, |ui| {
        ui.label("state");
        ui.colored_label(colour, state);
        ui.end_row();
        ui.label("rate");
        ui.label(format!("{:.0} Hz", status.rate_hz));
        ui.end_row();
        ui.label("frames");
        ui.label(status.frames.to_string());
        ui.end_row();
        ui.label("dropped / corrupt");
        let bad = status.dropped + status.corrupt > 0;
        ui.colored_label(
            if bad {
                egui::Color32::LIGHT_RED
            } else {
                egui::Color32::GRAY
            },
            format!("{} / {}", status.dropped, status.corrupt),
        );
        ui.end_row();
        ui.label("reconnects");
        ui.label(status.reconnects.to_string());
        ui.end_row();
    });
    if let Some(e) = &status.last_error {
        ui.colored_label(egui::Color32::LIGHT_RED, format!("last error: {e}"));
    }
    ui.separator();
}

fn solver_section(ui: &mut egui::Ui, shown: &Displayed, model: &MirrorModel) {
    ui.heading("Solver");
    let s = &shown.summary;
    egui::Grid::new("solver").num_columns(2).show(ui, |ui| {
        ui.label("time");
        ui.label(format!("{:.0} µs", s.solve_time_us));
        ui.end_row();
        ui.label("iterations");
        ui.label(format!(
            "{}{}",
            s.iterations,
            if s.converged { "" } else { " (not converged)" }
        ));
        ui.end_row();
        ui.label("residual RMS / max");
        ui.label(format!(
            "{:.2} / {:.2} mm",
            s.residual_rms_m * 1e3,
            s.residual_max_m * 1e3
        ));
        ui.end_row();
        ui.label("markers used");
        ui.label(s.markers_used.to_string());
        ui.end_row();
        ui.label("rank");
        ui.label(s.rank.to_string());
        ui.end_row();
        ui.label("flags");
        ui.label(flag_names(s.flags));
        ui.end_row();
    });
    if s.unobserved != 0 {
        let names: Vec<&str> = (0..bip_model::NQ)
            .filter(|i| s.unobserved & (1 << i) != 0)
            .map(|i| model.model.q_name(i))
            .collect();
        ui.colored_label(
            egui::Color32::YELLOW,
            format!("unobserved (glowing): {}", names.join(", ")),
        );
    } else {
        ui.colored_label(egui::Color32::GRAY, "every DOF observed");
    }
    ui.label(egui::RichText::new("body dimensions").strong());
    egui::Grid::new("dims").num_columns(2).show(ui, |ui| {
        for (k, name) in ["hip half-width", "femur", "tibia", "ankle height"]
            .iter()
            .enumerate()
        {
            ui.label(*name);
            ui.label(format!(
                "{:.1} mm",
                shown.q[bip_model::DIMS_START + k] * 1e3
            ));
            ui.end_row();
        }
    });
    ui.separator();
}

/// The solver's flags of a frame in words.
fn flag_names(flags: u32) -> String {
    const NAMES: [(u32, &str); 12] = [
        (PostureFlags::RANK_DEFICIENT, "rank-deficient"),
        (PostureFlags::PRIOR_APPLIED, "prior held unobserved DOFs"),
        (PostureFlags::MOTION_MATCHED, "motion-matched"),
        (
            PostureFlags::HELD_PREDICTION,
            "too few markers: prediction held",
        ),
        (PostureFlags::NOT_CONVERGED, "not converged"),
        (PostureFlags::BOUND_BLOCKED, "blocked at a bound"),
        (PostureFlags::AT_LIMIT, "at a joint limit"),
        (PostureFlags::COLD_START, "cold start"),
        (PostureFlags::CALIBRATING, "calibrating"),
        (PostureFlags::CALIBRATED, "calibrated"),
        (PostureFlags::NON_FINITE_INPUT, "NaN/inf markers dropped"),
        (
            PostureFlags::LABEL_MISMATCH,
            "labels do not fit the marker set",
        ),
    ];
    let words: Vec<&str> = NAMES
        .iter()
        .filter(|(bit, _)| flags & bit != 0)
        .map(|(_, name)| *name)
        .collect();
    if words.is_empty() {
        "none".into()
    } else {
        words.join(", ")
    }
}

fn display_section(ui: &mut egui::Ui, toggles: &mut SceneToggles, diagnostics: &DiagnosticsStore) {
    ui.heading("Display");
    ui.horizontal_wrapped(|ui| {
        ui.checkbox(&mut toggles.observed, "markers");
        ui.checkbox(&mut toggles.tags, "model tags");
        ui.checkbox(&mut toggles.residuals, "residuals");
        ui.checkbox(&mut toggles.axes, "axes");
        ui.checkbox(&mut toggles.labels, "labels");
        ui.checkbox(&mut toggles.path, "path");
        ui.checkbox(&mut toggles.forces, "ground forces");
    });
    let fps = diagnostics
        .get(&FrameTimeDiagnosticsPlugin::FPS)
        .and_then(|d| d.smoothed())
        .unwrap_or(0.0);
    ui.label(format!(
        "app: {fps:.0} fps · keys: space, arrows, Home/End, L · F follow · 1/2/3 views"
    ));
}
