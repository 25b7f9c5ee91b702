//! Orbit camera framed on the subject: left drag orbits, right or middle drag pans, the wheel
//! zooms; F toggles following the subject, 1/2/3 look from the front, the right side and the
//! top. Input over an egui panel is left to egui.

use super::session::Displayed;
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll, MouseScrollUnit};
use bevy::prelude::*;

/// Whether egui uses the pointer or the keyboard this frame (set by the HUD).
#[derive(Resource, Default, Clone, Copy)]
pub struct UiCapture {
    pub pointer: bool,
    pub keyboard: bool,
}

/// Height of the point the camera looks at: the middle of a standing BIP [m].
const FOCUS_HEIGHT: f32 = 0.85;

/// An orbit around `focus`.
#[derive(Component, Debug, Clone, Copy)]
pub struct OrbitCamera {
    pub focus: Vec3,
    /// Angle about Y from +X (the subject's forward) toward +Z (its right) [rad].
    pub yaw: f32,
    pub pitch: f32,
    pub distance: f32,
    /// Keep the focus on the pelvis.
    pub follow: bool,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera {
            focus: Vec3::new(0.0, FOCUS_HEIGHT, 0.0),
            yaw: 0.85,
            pitch: 0.22,
            distance: 3.6,
            follow: true,
        }
    }
}

impl OrbitCamera {
    pub fn transform(&self) -> Transform {
        let dir = Vec3::new(
            self.pitch.cos() * self.yaw.cos(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.sin(),
        );
        Transform::from_translation(self.focus + dir * self.distance)
            .looking_at(self.focus, Vec3::Y)
    }
}

pub struct OrbitCameraPlugin;

impl Plugin for OrbitCameraPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<UiCapture>()
            .add_systems(Startup, spawn_camera)
            .add_systems(
                Update,
                (control_camera, follow_subject, place_camera)
                    .chain()
                    .after(super::session::SessionSystems::Show),
            );
    }
}

fn spawn_camera(mut commands: Commands) {
    let orbit = OrbitCamera::default();
    commands.spawn((Camera3d::default(), orbit.transform(), orbit));
}

fn control_camera(
    mut cams: Query<&mut OrbitCamera>,
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    ui: Res<UiCapture>,
) {
    for mut c in &mut cams {
        if !ui.keyboard {
            if keys.just_pressed(KeyCode::KeyF) {
                c.follow = !c.follow;
            }
            let view = [
                (KeyCode::Digit1, 0.0, 0.05),
                (KeyCode::Digit2, std::f32::consts::FRAC_PI_2, 0.05),
                (KeyCode::Digit3, 0.0, 1.55),
            ];
            for (key, yaw, pitch) in view {
                if keys.just_pressed(key) {
                    (c.yaw, c.pitch) = (yaw, pitch);
                }
            }
        }
        if ui.pointer {
            continue;
        }
        let d = motion.delta;
        if buttons.pressed(MouseButton::Left) {
            c.yaw += d.x * 0.008;
            c.pitch = (c.pitch + d.y * 0.008).clamp(-0.2, 1.55);
        } else if buttons.pressed(MouseButton::Right) || buttons.pressed(MouseButton::Middle) {
            let t = c.transform();
            let k = c.distance * 0.0015;
            c.focus += (-t.right() * d.x + t.up() * d.y) * k;
            c.follow = false;
        }
        let lines = match scroll.unit {
            MouseScrollUnit::Line => scroll.delta.y,
            MouseScrollUnit::Pixel => scroll.delta.y / 40.0,
        };
        c.distance = (c.distance * (1.0 - 0.1 * lines)).clamp(0.5, 40.0);
    }
}

/// Time constant of the camera's follow [s]: short enough that the subject stays in the middle
/// of the view even at a few rendered frames per second.
const FOLLOW_TIME_S: f32 = 0.15;

fn follow_subject(mut cams: Query<&mut OrbitCamera>, shown: Res<Displayed>, time: Res<Time>) {
    if shown.index.is_none() {
        return;
    }
    let pull = 1.0 - (-time.delta_secs() / FOLLOW_TIME_S).exp();
    for mut c in &mut cams {
        if c.follow {
            let target = Vec3::new(shown.q[15] as f32, FOCUS_HEIGHT, shown.q[17] as f32);
            c.focus = c.focus.lerp(target, pull);
        }
    }
}

fn place_camera(mut cams: Query<(&OrbitCamera, &mut Transform), Changed<OrbitCamera>>) {
    for (c, mut t) in &mut cams {
        *t = c.transform();
    }
}
