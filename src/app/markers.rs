//! Markers of the frame on screen: observed positions as white spheres, the model's tags as
//! smaller cyan spheres, a line between each pair coloured by the residual (green 0 mm → red
//! ≥ 20 mm), and the predicted position of an occluded marker ghosted.

use super::scene::SceneToggles;
use super::session::Displayed;
use bevy::prelude::*;
use std::sync::Arc;

/// Residual at which the line is fully red (m).
const RED_AT_M: f32 = 0.020;

/// Observed marker `k` of the session's labels.
#[derive(Component)]
pub struct ObservedMarker(pub usize);

/// Model tag of marker `k`.
#[derive(Component)]
pub struct PredictedMarker(pub usize);

#[derive(Resource)]
struct MarkerMaterials {
    predicted: Handle<StandardMaterial>,
    ghost: Handle<StandardMaterial>,
}

pub struct MarkersPlugin;

impl Plugin for MarkersPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Update,
            (spawn_markers, place_markers, draw_residuals)
                .chain()
                .after(super::session::SessionSystems::Show),
        );
    }
}

/// (Re)spawns one observed and one predicted sphere per label when the labels change.
fn spawn_markers(
    mut commands: Commands,
    shown: Res<Displayed>,
    existing: Query<Entity, Or<(With<ObservedMarker>, With<PredictedMarker>)>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut spawned_for: Local<Option<Arc<[String]>>>,
) {
    let Some(labels) = &shown.labels else { return };
    if spawned_for.as_ref().is_some_and(|l| Arc::ptr_eq(l, labels)) {
        return;
    }
    *spawned_for = Some(labels.clone());
    for e in &existing {
        commands.entity(e).despawn();
    }
    let observed_mesh = meshes.add(Sphere::new(0.018));
    let predicted_mesh = meshes.add(Sphere::new(0.011));
    let observed = materials.add(StandardMaterial {
        base_color: Color::WHITE,
        unlit: true,
        ..default()
    });
    let predicted = materials.add(StandardMaterial {
        base_color: Color::srgb(0.2, 0.95, 0.95),
        unlit: true,
        ..default()
    });
    let ghost = materials.add(StandardMaterial {
        base_color: Color::srgba(0.8, 0.8, 0.9, 0.35),
        alpha_mode: AlphaMode::Blend,
        unlit: true,
        ..default()
    });
    for k in 0..labels.len() {
        commands.spawn((
            ObservedMarker(k),
            Mesh3d(observed_mesh.clone()),
            MeshMaterial3d(observed.clone()),
            Transform::default(),
            Visibility::Hidden,
        ));
        commands.spawn((
            PredictedMarker(k),
            Mesh3d(predicted_mesh.clone()),
            MeshMaterial3d(predicted.clone()),
            Transform::default(),
            Visibility::Hidden,
        ));
    }
    commands.insert_resource(MarkerMaterials { predicted, ghost });
}

fn place_markers(
    shown: Res<Displayed>,
    toggles: Res<SceneToggles>,
    materials: Option<Res<MarkerMaterials>>,
    mut observed: Query<
        (&ObservedMarker, &mut Transform, &mut Visibility),
        Without<PredictedMarker>,
    >,
    mut predicted: Query<
        (
            &PredictedMarker,
            &mut Transform,
            &mut Visibility,
            &mut MeshMaterial3d<StandardMaterial>,
        ),
        Without<ObservedMarker>,
    >,
) {
    for (m, mut t, mut v) in &mut observed {
        let p = shown
            .observed
            .get(m.0)
            .copied()
            .flatten()
            .filter(|_| toggles.observed);
        set(&mut t, &mut v, p);
    }
    let Some(materials) = materials else { return };
    for (m, mut t, mut v, mut mat) in &mut predicted {
        let occluded = shown.observed.get(m.0).is_some_and(Option::is_none);
        let p = shown
            .predicted
            .get(m.0)
            .copied()
            .flatten()
            .filter(|_| toggles.tags || occluded);
        set(&mut t, &mut v, p);
        let want = if occluded {
            &materials.ghost
        } else {
            &materials.predicted
        };
        if mat.0 != *want {
            mat.0 = want.clone();
        }
    }
}

fn set(t: &mut Transform, v: &mut Visibility, p: Option<Vec3>) {
    match p {
        Some(p) => {
            t.translation = p;
            *v = Visibility::Visible;
        }
        None => *v = Visibility::Hidden,
    }
}

/// Colour of a residual: green at 0, yellow at half of `RED_AT_M`, red beyond.
pub fn residual_colour(d: f32) -> Color {
    let x = (d / RED_AT_M).clamp(0.0, 1.0);
    Color::srgb((2.0 * x).min(1.0), (2.0 * (1.0 - x)).min(1.0), 0.1)
}

fn draw_residuals(mut gizmos: Gizmos, shown: Res<Displayed>, toggles: Res<SceneToggles>) {
    if !toggles.residuals {
        return;
    }
    for (o, p) in shown.observed.iter().zip(&shown.predicted) {
        if let (Some(o), Some(p)) = (o, p) {
            gizmos.line(*o, *p, residual_colour(o.distance(*p)));
        }
    }
}
