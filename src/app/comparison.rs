//! The comparison in the HUD: the Dynamics section (simulation on/off, assist, μ, gains, side by
//! side, restart here; real-time factor, lag, the kinematics' residual now and at peak against
//! OpenSim's 5 % band, tracking error, contact per foot, falls) and the plots under the joint
//! angles on the same time axis: joint torques of the kinematics' inverse dynamics vs the
//! simulation's controller, vertical ground force per foot estimated vs simulated, the residual
//! with its guideline, and the tracking error.

use super::scene::{LEFT, RIGHT};
use super::simulated::{DynamicsSettings, Fed, GainsPreset, GhostFell, RestartHere};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::egui;
use bip_dynamics::plugin::{SimulatedState, SimulationTarget, Simulator};
use bip_dynamics::series::DEFAULT_CUTOFF_HZ;
use bip_dynamics::sim::NJ;
use bip_dynamics::track::{SimTrack, TrackSample};
use bip_dynamics::worker::ReferenceFilter;
use bip_timeline::ui::{ExtraPlot, line_colour};
use egui_plot::{HLine, Line, LineStyle, PlotPoints};

/// OpenSim's guideline: peak residual force ≤ 5 % of the peak external force (here: of body
/// weight, the external force's scale in walking).
pub const RESIDUAL_BAND: f64 = 0.05;

/// Most points drawn per line.
const MAX_POINTS: usize = 800;

/// What the Dynamics section and plots read and change.
#[derive(SystemParam)]
pub struct DynamicsView<'w, 's> {
    pub settings: ResMut<'w, DynamicsSettings>,
    pub sim: Option<Res<'w, Simulator>>,
    pub shown: Res<'w, SimulatedState>,
    pub target: Res<'w, SimulationTarget>,
    pub plates: Option<Res<'w, super::forces::MeasuredPlates>>,
    pub fed: Option<Res<'w, Fed>>,
    pub fell: Option<Res<'w, GhostFell>>,
    pub restart: MessageWriter<'w, RestartHere>,
    peak: Local<'s, Peak>,
}

/// The largest residual over the track so far, updated incrementally.
#[derive(Default)]
struct Peak {
    scanned: usize,
    residual_n: f32,
}

impl Peak {
    fn update(&mut self, track: &SimTrack) -> f32 {
        if track.len() < self.scanned {
            *self = Peak::default();
        }
        for i in self.scanned..track.len() {
            if let Some(s) = track.get(i) {
                self.residual_n = self.residual_n.max(s.residual_n);
            }
        }
        self.scanned = track.len();
        self.residual_n
    }
}

/// How the simulation's reference is filtered, for the HUD.
fn reference_text(filter: ReferenceFilter) -> String {
    match filter {
        ReferenceFilter::None => {
            format!("zero-phase {DEFAULT_CUTOFF_HZ:.0} Hz low-pass (recording)")
        }
        ReferenceFilter::Causal { cutoff_hz } => format!(
            "causal {cutoff_hz:.0} Hz low-pass, delay {:.0} ms",
            filter.delay_s() * 1e3
        ),
    }
}

fn egui_colour(c: Color) -> egui::Color32 {
    let s = c.to_srgba();
    egui::Color32::from_rgb(
        (s.red * 255.0) as u8,
        (s.green * 255.0) as u8,
        (s.blue * 255.0) as u8,
    )
}

/// The ghost's colour in the HUD.
pub fn ghost_colour() -> egui::Color32 {
    egui_colour(super::scene::GHOST)
}

impl DynamicsView<'_, '_> {
    /// The Dynamics section of the side panel; `weight_n` is the model's weight.
    pub fn section(&mut self, ui: &mut egui::Ui, weight_n: f64) {
        ui.heading("Dynamics");
        let mut s = *self.settings;
        ui.horizontal_wrapped(|ui| {
            ui.checkbox(&mut s.enabled, "simulate");
            ui.checkbox(&mut s.assist, "assist")
                .on_hover_text("a bounded pelvis wrench toward the kinematics (the residual)");
            ui.checkbox(&mut s.side_by_side, "side by side");
        });
        if s.side_by_side {
            ui.add(
                egui::Slider::new(&mut s.side_offset_m, 0.3..=3.0)
                    .text("offset")
                    .suffix(" m"),
            )
            .on_hover_text("how far beside the kinematic robot the simulated one stands");
        }
        let dragging = ui
            .horizontal(|ui| {
                let mu = ui.add(egui::Slider::new(&mut s.mu, 0.0..=1.5).text("μ"));
                egui::ComboBox::from_id_salt("dynamics-gains")
                    .selected_text(format!("gains: {}", s.gains.name()))
                    .show_ui(ui, |ui| {
                        for g in GainsPreset::ALL {
                            ui.selectable_value(&mut s.gains, g, g.name());
                        }
                    });
                mu.dragged()
            })
            .inner;
        // Changing the slider moves μ continuously; the simulation restarts once it is let go.
        if s != *self.settings && !dragging {
            *self.settings = s;
        }
        let Some(sim) = self.sim.as_deref() else {
            ui.label("the simulation thread could not start");
            return;
        };
        if !self.settings.enabled {
            ui.colored_label(egui::Color32::GRAY, "off");
            ui.separator();
            return;
        }
        if ui
            .button("restart here")
            .on_hover_text("place the simulated robot on the kinematics at the time shown")
            .clicked()
        {
            self.restart.write(RestartHere);
        }
        let status = sim.worker.status().clone();
        let peak = self.peak.update(&sim.worker.track());
        let ok = egui::Color32::LIGHT_GREEN;
        let bad = egui::Color32::LIGHT_RED;
        let band = |n: f64| {
            if n <= RESIDUAL_BAND * weight_n {
                ok
            } else {
                bad
            }
        };
        egui::Grid::new("dynamics").num_columns(2).show(ui, |ui| {
            ui.label("real time");
            ui.label(format!("{:.1}×", status.realtime_factor));
            ui.end_row();
            ui.label("simulated to");
            ui.label(
                status
                    .simulated_until
                    .map_or("waiting for postures".into(), |t| {
                        format!("{t:.2} s (lag {:.0} ms)", status.lag().unwrap_or(0.0) * 1e3)
                    }),
            );
            ui.end_row();
            ui.label("reference");
            ui.label(reference_text(sim.feed().filter)).on_hover_text(
                "a live stream is low-passed causally, so the simulated robot tracks it this \
                     much later; a recording is low-passed zero-phase once solved",
            );
            ui.end_row();
            let pct = |n: f64| 100.0 * n / weight_n;
            if let Some(x) = &self.shown.0 {
                let r = f64::from(x.residual_n);
                ui.label("residual now");
                ui.colored_label(band(r), format!("{r:.0} N ({:.1} % BW)", pct(r)));
                ui.end_row();
                ui.label("assist now");
                ui.label(format!("{:.0} N", x.assist_n));
                ui.end_row();
                ui.label("tracking");
                ui.label(format!(
                    "joints {:.1}° RMS, pelvis {:.0} mm",
                    x.joint_rms.to_degrees(),
                    x.pelvis_error * 1e3
                ));
                ui.end_row();
                for (k, foot) in ["right foot", "left foot"].into_iter().enumerate() {
                    ui.label(foot);
                    ui.label(contact_text(x, k));
                    ui.end_row();
                }
            } else {
                ui.label("at the playhead");
                match (self.target.0, status.simulated_until) {
                    // Beyond the simulated range: how far the simulation has still to go.
                    (Some(t), until) if t > 0.0 => {
                        let done = until.unwrap_or(0.0);
                        ui.add(
                            egui::ProgressBar::new((done / t).clamp(0.0, 1.0) as f32)
                                .text(format!("simulating… {done:.1} / {t:.1} s")),
                        );
                    }
                    _ => {
                        ui.label("not simulated yet");
                    }
                }
                ui.end_row();
            }
            let p = f64::from(peak);
            ui.label("residual peak");
            ui.colored_label(band(p), format!("{p:.0} N ({:.1} % BW)", pct(p)));
            ui.end_row();
            ui.label("falls / restarts");
            ui.label(format!("{} / {}", status.falls, status.restarts));
            ui.end_row();
        });
        if let Some(t) = self.fell.as_ref().and_then(|f| f.0) {
            ui.colored_label(
                bad,
                format!("fell at {t:.2} s: restarted from the kinematics (drawn red)"),
            );
        }
        ui.label(
            egui::RichText::new(format!(
                "residual band: OpenSim's 5 % ({:.0} N); assist {}",
                RESIDUAL_BAND * weight_n,
                if self.settings.assist { "on" } else { "off" }
            ))
            .small(),
        );
        if let Some(e) = &status.last_error {
            ui.colored_label(bad, e);
        }
        ui.label(
            egui::RichText::new(
                "ground forces: simulated (cyan) at the ghost's feet, estimated from the \
                 kinematics (magenta), measured plates (yellow)",
            )
            .small(),
        );
        if let Some(note) = self.fed.as_ref().and_then(|f| f.note.as_ref()) {
            ui.colored_label(bad, note);
        }
        ui.separator();
    }

    /// How far the simulation has got [s] (for the band under the scrub slider).
    pub fn simulated_until(&self) -> Option<f64> {
        let sim = self.sim.as_deref()?;
        if !self.settings.enabled {
            return None;
        }
        sim.worker.status().simulated_until
    }

    /// The comparison plots over `window` for the chosen coordinates `chosen`.
    pub fn plots(
        &self,
        chosen: &[usize],
        window: (f64, f64),
        model: &bip_model::Model,
        weight_n: f64,
    ) -> Vec<ExtraPlot> {
        let Some(sim) = self.sim.as_deref().filter(|_| self.settings.enabled) else {
            return Vec::new();
        };
        let track = sim.worker.track();
        let n = track.range(window.0, window.1, 1).count();
        let step = n.div_ceil(MAX_POINTS).max(1);
        let series = |f: &dyn Fn(&TrackSample) -> f64| -> Vec<[f64; 2]> {
            track
                .range(window.0, window.1, step)
                .map(|s| [s.time, f(s)])
                .collect()
        };
        let line = |name: String, pts: Vec<[f64; 2]>, c: egui::Color32, dashed: bool| {
            let l = Line::new(name, PlotPoints::from(pts)).color(c);
            if dashed {
                l.style(LineStyle::dashed_dense())
            } else {
                l
            }
        };
        let mut torques = Vec::new();
        for (k, &q) in chosen.iter().enumerate().filter(|(_, q)| **q < NJ) {
            let name = model.q_name(q);
            let c = line_colour(k);
            torques.push(line(
                format!("{name} kinematics"),
                series(&|s| f64::from(s.tau_kinematic[q])),
                c,
                false,
            ));
            torques.push(line(
                format!("{name} simulated"),
                series(&|s| f64::from(s.tau[q])),
                c,
                true,
            ));
        }
        let mut grf = Vec::new();
        for (k, (side, c)) in [("R", RIGHT), ("L", LEFT)].into_iter().enumerate() {
            let c = egui_colour(c);
            grf.push(line(
                format!("{side} kinematics"),
                series(&|s| f64::from(s.grf_kinematic[k])),
                c,
                false,
            ));
            grf.push(line(
                format!("{side} simulated"),
                series(&|s| f64::from(s.grf_simulated[k])),
                c,
                true,
            ));
        }
        if let Some(p) = self.plates.as_deref()
            && let Some(w) = p.weight_n
        {
            let scale = weight_n / w;
            grf.push(line(
                format!("plates × {scale:.2} (BIP / subject ≈ {:.0} kg)", w / 9.81),
                p.vertical(window, MAX_POINTS, scale),
                egui::Color32::from_rgb(255, 216, 51),
                false,
            ));
        }
        let residual = vec![
            line(
                "residual".into(),
                series(&|s| f64::from(s.residual_n)),
                egui::Color32::ORANGE,
                false,
            ),
            line(
                "assist".into(),
                series(&|s| f64::from(s.assist_n)),
                ghost_colour(),
                true,
            ),
        ];
        let tracking = vec![
            line(
                "joints RMS (°)".into(),
                series(&|s| f64::from(s.joint_rms).to_degrees()),
                egui::Color32::LIGHT_BLUE,
                false,
            ),
            line(
                "pelvis (cm)".into(),
                series(&|s| f64::from(s.pelvis_error) * 100.0),
                ghost_colour(),
                false,
            ),
        ];
        vec![
            ExtraPlot {
                id: "torque (N·m)",
                lines: torques,
                hlines: Vec::new(),
            },
            ExtraPlot {
                id: "vertical GRF (N)",
                lines: grf,
                hlines: Vec::new(),
            },
            ExtraPlot {
                id: "residual (N)",
                lines: residual,
                hlines: vec![
                    HLine::new("5 % body weight", RESIDUAL_BAND * weight_n)
                        .color(egui::Color32::LIGHT_RED)
                        .style(LineStyle::dotted_dense()),
                ],
            },
            ExtraPlot {
                id: "tracking (° / cm)",
                lines: tracking,
                hlines: Vec::new(),
            },
        ]
    }
}

/// A foot's vertical ground force, simulated and estimated from the kinematics.
fn contact_text(s: &TrackSample, foot: usize) -> String {
    let word = |n: f32| if n > 1.0 { "on" } else { "off" };
    format!(
        "sim {} {:.0} N · kin {} {:.0} N",
        word(s.grf_simulated[foot]),
        s.grf_simulated[foot],
        word(s.grf_kinematic[foot]),
        s.grf_kinematic[foot]
    )
}
