//! Ground forces in the scene: a recording's force plates (outline, the measured ground reaction
//! as an arrow from its centre of pressure, at the frame on screen), in model axes as the markers
//! are; and, live or replayed, each foot's ground reaction of the simulation at the feet of the
//! simulated robot and the one estimated from the kinematics (the contact forces that best
//! explain them) at the kinematic robot's feet; one metre of arrow per [`NEWTONS_PER_M`]. For the comparison plots, the plates' total
//! vertical force scaled to BIP's weight: the subject's weight is estimated from the plates
//! themselves (the highest peak of vertical force over [`PEAK_PER_WEIGHT`]: a walking step's
//! first peak is about 1.2 body weights), and the plot's legend says so.

use super::scene::SceneToggles;
use super::session::{AppMode, Displayed, SessionSystems};
use super::simulated::DynamicsSettings;
use bevy::prelude::*;
use bip_capture::files::ForcePlates;
use bip_dynamics::plugin::{DynamicsSystems, SimulatedState};
use bip_dynamics::track::{ForceSource, GroundArrow, SAMPLE_INTERVAL_S};
use bip_model::plugin::to_vec3;

/// Arrow scale: a body weight of about 800 N is an arrow of 0.8 m.
pub const NEWTONS_PER_M: f64 = 1000.0;

/// Colour of the measured ground reaction.
pub const MEASURED: Color = Color::srgb(1.0, 0.85, 0.2);

/// Colour of the simulated robot's ground reaction (cyan: it must show through the ghost).
pub const SIMULATED: Color = Color::srgb(0.1, 0.85, 1.0);

/// Colour of the ground reaction estimated from the kinematics.
pub const ESTIMATED: Color = Color::srgb(0.95, 0.35, 0.85);

/// The force plates of the recording on screen, in model axes (absent: it has none).
#[derive(Resource)]
pub struct MeasuredPlates {
    pub plates: ForcePlates,
    /// Time of the recording's first frame [s] (analog sample 0).
    pub t0: f64,
    /// The subject's weight estimated from the plates [N] (`None`: never loaded).
    pub weight_n: Option<f64>,
}

impl MeasuredPlates {
    pub fn new(plates: ForcePlates, t0: f64) -> Self {
        let weight_n = weight_estimate(&plates);
        Self {
            plates,
            t0,
            weight_n,
        }
    }

    /// The plates' total vertical force at most `max_points` times over `window` [s], scaled by
    /// `scale`.
    pub fn vertical(&self, window: (f64, f64), max_points: usize, scale: f64) -> Vec<[f64; 2]> {
        let p = &self.plates;
        let to_sample = |t: f64| ((t - self.t0) * p.rate_hz).max(0.0) as usize;
        let (a, b) = (to_sample(window.0), to_sample(window.1).min(p.n_samples()));
        let step = (b.saturating_sub(a)).div_ceil(max_points.max(1)).max(1);
        (a..b)
            .step_by(step)
            .filter_map(|s| {
                let fy: Option<f64> = (0..p.plates.len())
                    .map(|k| p.sample(k, s).map(|x| x.force.dot(&p.up)))
                    .sum();
                Some([self.t0 + s as f64 / p.rate_hz, fy? * scale])
            })
            .collect()
    }
}

/// Peak vertical ground force of a walking step per body weight (the first, loading peak).
pub const PEAK_PER_WEIGHT: f64 = 1.2;

/// The highest vertical force on any plate over [`PEAK_PER_WEIGHT`] (`None`: never loaded).
fn weight_estimate(p: &ForcePlates) -> Option<f64> {
    let peak = (0..p.plates.len())
        .flat_map(|k| (0..p.n_samples()).filter_map(move |s| p.sample(k, s)))
        .map(|x| x.force.dot(&p.up))
        .fold(0.0, f64::max);
    (peak > p.cop_threshold_n).then_some(peak / PEAK_PER_WEIGHT)
}

pub struct ForcesPlugin;

impl Plugin for ForcesPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Update,
            (draw_measured, draw_simulated)
                .after(SessionSystems::Show)
                .after(DynamicsSystems),
        );
    }
}

fn draw_measured(
    mut gizmos: Gizmos,
    plates: Option<Res<MeasuredPlates>>,
    shown: Res<Displayed>,
    toggles: Res<SceneToggles>,
    mode: Res<State<AppMode>>,
) {
    let (Some(plates), Some(frame), true, AppMode::Replay) =
        (plates, shown.index, toggles.forces, mode.get())
    else {
        return;
    };
    let plates = &plates.plates;
    for (k, plate) in plates.plates.iter().enumerate() {
        let corners = plate.corners.map(|c| to_vec3(&c));
        gizmos.linestrip(
            corners.iter().chain(corners.first()).copied(),
            Color::srgba(0.8, 0.8, 0.8, 0.6),
        );
        let Some(s) = plates.at_frame(k, frame) else {
            continue;
        };
        let Some(cop) = s.cop else { continue };
        draw_arrow(
            &mut gizmos,
            to_vec3(&cop),
            to_vec3(&s.force.into()),
            MEASURED,
        );
    }
}

/// The simulation's ground reaction per foot at the ghost's feet, and the kinematics' estimate at
/// the kinematic robot's when the ghost shows the same time (at the live head the simulation is
/// behind: the estimate of a past time would stand where the feet were).
fn draw_simulated(
    mut gizmos: Gizmos,
    simulated: Res<SimulatedState>,
    settings: Res<DynamicsSettings>,
    toggles: Res<SceneToggles>,
    shown: Res<Displayed>,
) {
    let (Some(sample), true) = (simulated.0, toggles.forces) else {
        return;
    };
    let same_time = (shown.time - sample.time).abs() <= 2.0 * SAMPLE_INTERVAL_S;
    // The ghost is drawn beside the kinematic robot when asked; its arrows go with it.
    let ghost_offset = Vec3::new(0.0, 0.0, settings.ghost_offset_m() as f32);
    for foot in 0..2 {
        for (source, colour, offset) in [
            (ForceSource::Simulated, SIMULATED, ghost_offset),
            (ForceSource::Kinematic, ESTIMATED, Vec3::ZERO),
        ] {
            if source == ForceSource::Kinematic && !same_time {
                continue;
            }
            if let Some(GroundArrow { cop, force }) = sample.ground_force(source, foot) {
                let cop = Vec3::from_array(cop) + offset;
                draw_arrow(&mut gizmos, cop, Vec3::from_array(force), colour);
            }
        }
    }
}

/// A ground reaction `force` [N] as an arrow from its centre of pressure `cop` [m].
fn draw_arrow(gizmos: &mut Gizmos, cop: Vec3, force: Vec3, colour: Color) {
    gizmos.arrow(cop, cop + force / NEWTONS_PER_M as f32, colour);
    gizmos.sphere(Isometry3d::from_translation(cop), 0.015, colour);
}
