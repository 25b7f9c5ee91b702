//! The 3D scene: meshes and colours for the robot's shapes (right orange, left blue, trunk and
//! pelvis grey; shapes moved by unobserved coordinates glow yellow; the simulated ghost
//! translucent green, red for a while after it fell), the ground with a grid and the subject's path, the lights, and the
//! frames' axes when asked.

use super::session::Displayed;
use super::simulated::{Ghost, GhostFell, GhostRobot};
use super::{MirrorModel, MirrorRobot};
use bevy::prelude::*;
use bip_model::plugin::{Robot, RobotFrame, RobotShape, ShapeKind, Side};
use bip_timeline::plugin::SessionTimeline;

/// Colour of the right side of the robot.
pub const RIGHT: Color = Color::srgb(0.95, 0.42, 0.08);
/// Colour of the left side.
pub const LEFT: Color = Color::srgb(0.12, 0.42, 0.95);
const CENTRE: Color = Color::srgb(0.78, 0.78, 0.80);
/// Colour of the simulated robot (translucent).
pub const GHOST: Color = Color::srgba(0.15, 0.95, 0.45, 0.45);
/// Colour of the simulated robot just after it fell.
pub const FALLEN: Color = Color::srgba(0.95, 0.12, 0.12, 0.55);
const UNOBSERVED_GLOW: LinearRgba = LinearRgba::rgb(0.9, 0.75, 0.0);

/// What the scene draws besides the robot (toggled from the HUD).
#[derive(Resource, Debug, Clone, Copy)]
pub struct SceneToggles {
    pub observed: bool,
    pub tags: bool,
    pub residuals: bool,
    pub axes: bool,
    pub labels: bool,
    pub path: bool,
    /// Ground forces (a recording's force plates).
    pub forces: bool,
}

impl Default for SceneToggles {
    fn default() -> Self {
        SceneToggles {
            observed: true,
            tags: true,
            residuals: true,
            axes: false,
            labels: false,
            path: true,
            forces: true,
        }
    }
}

pub struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SceneToggles>()
            .insert_resource(ClearColor(Color::srgb(0.09, 0.10, 0.12)))
            .insert_resource(GlobalAmbientLight {
                brightness: 400.0,
                ..default()
            })
            .add_systems(Startup, spawn_ground_and_lights)
            .add_systems(
                Update,
                (
                    dress_robot_shapes,
                    highlight_unobserved,
                    tint_fallen_ghost,
                    draw_ground_grid,
                    draw_path,
                    draw_axes,
                )
                    .after(super::session::SessionSystems::Show),
            );
    }
}

fn spawn_ground_and_lights(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: false,
            ..default()
        },
        Transform::from_xyz(3.0, 6.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(400.0, 400.0))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.16, 0.17, 0.19),
            perceptual_roughness: 1.0,
            ..default()
        })),
        Transform::from_xyz(0.0, -0.001, 0.0),
    ));
}

/// Meshes and materials for shapes that have none yet (one material each, to glow alone).
fn dress_robot_shapes(
    mut commands: Commands,
    shapes: Query<(Entity, &RobotShape), Without<Mesh3d>>,
    ghosts: Query<(), With<Ghost>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    for (e, shape) in &shapes {
        let mesh = match shape.kind {
            ShapeKind::Cuboid => meshes.add(Cuboid::new(1.0, 1.0, 1.0)),
            ShapeKind::Cylinder { radius } => meshes.add(Cylinder::new(radius, 1.0)),
            ShapeKind::Sphere { radius } => meshes.add(Sphere::new(radius)),
        };
        let base_color = match shape.side {
            Side::Right => RIGHT,
            Side::Left => LEFT,
            Side::Centre => CENTRE,
        };
        let material = if ghosts.contains(shape.robot) {
            materials.add(StandardMaterial {
                base_color: GHOST,
                alpha_mode: AlphaMode::Blend,
                perceptual_roughness: 0.8,
                ..default()
            })
        } else {
            materials.add(StandardMaterial {
                base_color,
                perceptual_roughness: 0.55,
                metallic: 0.05,
                ..default()
            })
        };
        commands
            .entity(e)
            .insert((Mesh3d(mesh), MeshMaterial3d(material)));
    }
}

fn highlight_unobserved(
    mirror: Option<Res<MirrorRobot>>,
    robots: Query<&Robot>,
    shapes: Query<(&RobotShape, &MeshMaterial3d<StandardMaterial>)>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut last: Local<Option<u32>>,
) {
    let Some(mirror) = mirror else { return };
    let Ok(unobserved) = robots.get(mirror.0).map(|r| r.unobserved) else {
        return;
    };
    if *last == Some(unobserved) {
        return;
    }
    *last = Some(unobserved);
    for (shape, handle) in shapes.iter().filter(|(s, _)| s.robot == mirror.0) {
        if let Some(mut m) = materials.get_mut(&handle.0) {
            m.emissive = if shape.driven_by & unobserved != 0 {
                UNOBSERVED_GLOW
            } else {
                LinearRgba::BLACK
            };
        }
    }
}

/// The ghost red while [`GhostFell`] says it just fell, its own colour otherwise.
fn tint_fallen_ghost(
    fell: Option<Res<GhostFell>>,
    ghost: Option<Res<GhostRobot>>,
    dressed: Query<
        (&RobotShape, &MeshMaterial3d<StandardMaterial>),
        Added<MeshMaterial3d<StandardMaterial>>,
    >,
    all: Query<(&RobotShape, &MeshMaterial3d<StandardMaterial>)>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let (Some(fell), Some(ghost)) = (fell, ghost) else {
        return;
    };
    let colour = if fell.0.is_some() { FALLEN } else { GHOST };
    let mut paint = |(shape, handle): (&RobotShape, &MeshMaterial3d<StandardMaterial>)| {
        if shape.robot == ghost.0
            && let Some(mut m) = materials.get_mut(&handle.0)
        {
            m.base_color = colour;
        }
    };
    // Every ghost shape when the state changes, and shapes dressed since.
    if fell.is_changed() {
        all.iter().for_each(&mut paint);
    } else {
        dressed.iter().for_each(&mut paint);
    }
}

fn draw_ground_grid(mut gizmos: Gizmos, shown: Res<Displayed>) {
    // The grid follows the subject in whole metres, so a long walk stays on a grid.
    let x = shown.q[15].floor() as f32;
    let iso = Isometry3d::new(
        Vec3::new(x, 0.0, 0.0),
        Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
    );
    gizmos.grid(
        iso,
        UVec2::splat(24),
        Vec2::splat(0.5),
        Color::srgba(0.5, 0.5, 0.55, 0.35),
    );
}

/// The pelvis's path on the ground over the last 20 s up to the frame shown.
fn draw_path(
    mut gizmos: Gizmos,
    timeline: Option<Res<SessionTimeline>>,
    toggles: Res<SceneToggles>,
) {
    let (Some(t), true) = (timeline, toggles.path) else {
        return;
    };
    let Some(end) = t.current_solved() else {
        return;
    };
    let span = (20.0 * t.rate_hz()) as usize;
    let step = (t.rate_hz() / 30.0).max(1.0) as usize;
    let start = end.saturating_sub(span);
    let points = (start..=end).step_by(step).filter_map(|i| {
        let p = t.store.posture(i)?;
        Some(Vec3::new(p.q[15], 0.002, p.q[17]))
    });
    gizmos.linestrip(points, Color::srgb(0.9, 0.9, 0.3));
}

fn draw_axes(
    mut gizmos: Gizmos,
    toggles: Res<SceneToggles>,
    frames: Query<(&RobotFrame, &GlobalTransform)>,
    model: Res<MirrorModel>,
    robot: Option<Res<MirrorRobot>>,
) {
    if !toggles.axes || robot.is_none() {
        return;
    }
    for (f, g) in &frames {
        if f.frame != 0 && model.model.frame(f.frame).body().mass > 0.0 {
            gizmos.axes(*g, 0.12);
        }
    }
}
