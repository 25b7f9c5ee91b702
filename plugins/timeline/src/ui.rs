//! egui widgets of the timeline: the transport bar (play/pause, step, home/end, live, speed,
//! loop range, scrub slider), a band under the slider showing how far something computed
//! alongside (a simulation) has got, and the plots under it (chosen joint angles, the caller's
//! own [`ExtraPlot`]s, residual RMS, rank) with the playhead as a cursor; clicking a plot seeks.
//! Widgets never change the playhead: they push [`PlayheadCommand`]s that the caller applies.

use crate::Timeline;
use crate::playhead::{LoopMode, PlayState, PlayheadCommand};
use crate::store::Channel;
use egui_plot::{HLine, Line, Plot, PlotPoints, VLine};

const SPEEDS: [(f64, &str); 5] = [
    (0.25, "¼×"),
    (0.5, "½×"),
    (1.0, "1×"),
    (2.0, "2×"),
    (4.0, "4×"),
];

/// The transport bar and scrub slider, with the marks under it; `solving` says whether the
/// postures not yet there are being computed (else they never will be: nothing is said).
pub fn transport_bar(
    ui: &mut egui::Ui,
    timeline: &Timeline,
    solving: bool,
    out: &mut Vec<PlayheadCommand>,
) {
    let span = timeline.span();
    let current = timeline.current();
    let playhead = &timeline.playhead;
    ui.horizontal(|ui| {
        if ui.button("⏮").on_hover_text("first frame (Home)").clicked() {
            out.push(PlayheadCommand::Home);
        }
        if ui
            .button("⏪")
            .on_hover_text("one frame back (Left arrow)")
            .clicked()
        {
            out.push(PlayheadCommand::StepBack);
        }
        let playing = playhead.state() != PlayState::Paused;
        if ui
            .button(if playing { "⏸" } else { "▶" })
            .on_hover_text("play / pause (space)")
            .clicked()
        {
            out.push(PlayheadCommand::TogglePlayPause);
        }
        if ui
            .button("⏩")
            .on_hover_text("one frame forward (Right arrow)")
            .clicked()
        {
            out.push(PlayheadCommand::StepForward);
        }
        if ui.button("⏭").on_hover_text("last frame (End)").clicked() {
            out.push(PlayheadCommand::End);
        }
        if span.growing {
            let live = playhead.state() == PlayState::Following;
            let text = egui::RichText::new("LIVE").strong().color(if live {
                egui::Color32::RED
            } else {
                egui::Color32::GRAY
            });
            if ui
                .button(text)
                .on_hover_text("follow the newest frame (L)")
                .clicked()
            {
                out.push(PlayheadCommand::Follow);
            }
        }
        ui.separator();
        let speed_text = SPEEDS
            .iter()
            .find(|s| s.0 == playhead.speed())
            .map_or("?", |s| s.1);
        egui::ComboBox::from_id_salt("timeline-speed")
            .selected_text(speed_text)
            .width(50.0)
            .show_ui(ui, |ui| {
                for (s, label) in SPEEDS {
                    if ui.selectable_label(playhead.speed() == s, label).clicked() {
                        out.push(PlayheadCommand::SetSpeed(s));
                    }
                }
            });
        ui.separator();
        loop_controls(ui, timeline, current, out);
        ui.separator();
        match (current, current.and_then(|i| timeline.store.raw(i))) {
            (Some(i), Some(raw)) => ui.monospace(format!(
                "frame {:>7} / {:<7} t = {:>9.3} s  #{}",
                i,
                span.len.saturating_sub(1),
                raw.time,
                raw.frame_no
            )),
            _ => ui.monospace("no frame yet"),
        };
        let behind = span.len - timeline.store.solved();
        if behind > 0 && solving {
            ui.label(
                egui::RichText::new(format!("solving: {behind} to go"))
                    .color(egui::Color32::YELLOW),
            );
        }
    });
    if let Some(mut i) = current {
        // The scrub slider spans the panel; the widgets after it keep the normal slider width.
        ui.scope(|ui| {
            ui.spacing_mut().slider_width = (ui.available_width() - 20.0).max(100.0);
            let last = span.len.saturating_sub(1);
            if ui
                .add(egui::Slider::new(&mut i, 0..=last).show_value(false))
                .changed()
            {
                out.push(PlayheadCommand::Seek(i));
            }
        });
    }
    marks_band(ui, timeline, out);
}

/// Colour of a mark by its context (left/right as gait plots draw them).
fn mark_colour(context: &str) -> egui::Color32 {
    match context.to_ascii_lowercase().as_str() {
        "left" => egui::Color32::from_rgb(230, 80, 80),
        "right" => egui::Color32::from_rgb(80, 160, 255),
        _ => egui::Color32::from_gray(200),
    }
}

/// The marks (gait events) as ticks under the scrub slider: hover names one, a click seeks to
/// it. Nothing is drawn when the timeline has no marks.
fn marks_band(ui: &mut egui::Ui, timeline: &Timeline, out: &mut Vec<PlayheadCommand>) {
    let last = timeline.span().len.saturating_sub(1);
    if timeline.marks().is_empty() || last == 0 {
        return;
    }
    let width = (ui.available_width() - 20.0).max(100.0);
    let (rect, response) = ui.allocate_exact_size(egui::vec2(width, 10.0), egui::Sense::click());
    let x_of = |i: usize| rect.left() + rect.width() * i as f32 / last as f32;
    let painter = ui.painter();
    painter.rect_filled(rect, 1.0, egui::Color32::from_gray(35));
    let mut nearest: Option<(f32, usize, String)> = None;
    let pointer = response.hover_pos();
    for (i, m) in timeline.mark_frames() {
        let x = x_of(i);
        let strike = m.label.to_ascii_lowercase().contains("strike");
        let (top, bottom) = if strike {
            (rect.top(), rect.bottom())
        } else {
            (rect.center().y, rect.bottom())
        };
        painter.line_segment(
            [egui::pos2(x, top), egui::pos2(x, bottom)],
            egui::Stroke::new(2.0, mark_colour(&m.context)),
        );
        if let Some(p) = pointer {
            let d = (p.x - x).abs();
            if nearest.as_ref().is_none_or(|n| d < n.0) {
                nearest = Some((d, i, format!("{} at {:.3} s", m.name(), m.time)));
            }
        }
    }
    let Some((_, i, text)) = nearest else {
        response.on_hover_text("gait events: PageUp / PageDown jump between them");
        return;
    };
    if response.clicked() {
        out.push(PlayheadCommand::Seek(i));
    }
    response.on_hover_text(format!("{text} (click to go there; PageUp / PageDown)"));
}

/// A thin band under the scrub slider, filled from the first frame up to `until` [s] (how far a
/// computation alongside the frames has got), with `hover` as its tooltip.
pub fn coverage_band(
    ui: &mut egui::Ui,
    timeline: &Timeline,
    until: Option<f64>,
    colour: egui::Color32,
    hover: &str,
) {
    let store = &timeline.store;
    let (Some(first), Some(last)) = (store.time(0), store.time(store.len().saturating_sub(1)))
    else {
        return;
    };
    let width = (ui.available_width() - 20.0).max(100.0);
    let (rect, response) = ui.allocate_exact_size(egui::vec2(width, 5.0), egui::Sense::hover());
    let painter = ui.painter();
    painter.rect_filled(rect, 1.0, egui::Color32::from_gray(50));
    let fraction = match until {
        Some(t) if last > first => ((t - first) / (last - first)).clamp(0.0, 1.0) as f32,
        Some(t) if t >= last => 1.0,
        _ => 0.0,
    };
    let mut filled = rect;
    filled.set_width(rect.width() * fraction);
    painter.rect_filled(filled, 1.0, colour);
    response.on_hover_text(hover);
}

/// A plot the caller adds under the joint angles, on the same time axis.
pub struct ExtraPlot {
    /// The plot's id and y-axis label.
    pub id: &'static str,
    pub lines: Vec<Line<'static>>,
    /// Horizontal reference lines (guideline bands).
    pub hlines: Vec<HLine>,
}

fn loop_controls(
    ui: &mut egui::Ui,
    timeline: &Timeline,
    current: Option<usize>,
    out: &mut Vec<PlayheadCommand>,
) {
    let playhead = &timeline.playhead;
    let sel = playhead.selection();
    if let Some(i) = current {
        if ui
            .button("[")
            .on_hover_text("loop range starts here")
            .clicked()
        {
            let end = sel
                .map_or(timeline.span().len.saturating_sub(1), |s| s.1)
                .max(i);
            out.push(PlayheadCommand::SetSelection(Some((i, end))));
        }
        if ui
            .button("]")
            .on_hover_text("loop range ends here")
            .clicked()
        {
            let start = sel.map_or(0, |s| s.0).min(i);
            out.push(PlayheadCommand::SetSelection(Some((start, i))));
        }
    }
    let mut looping = playhead.loop_mode() != LoopMode::Off;
    if ui.checkbox(&mut looping, "loop").changed() {
        let mode = match (looping, sel) {
            (false, _) => LoopMode::Off,
            (true, Some(_)) => LoopMode::Selection,
            (true, None) => LoopMode::All,
        };
        out.push(PlayheadCommand::SetLoopMode(mode));
    }
    if let Some((a, b)) = sel {
        ui.label(format!("{a}–{b}"));
        if ui
            .small_button("×")
            .on_hover_text("clear the loop range")
            .clicked()
        {
            out.push(PlayheadCommand::SetSelection(None));
        }
    }
}

/// Colour of the `k`-th chosen joint's line, and of its name in the joint picker (the legend).
pub fn line_colour(k: usize) -> egui::Color32 {
    const COLOURS: [egui::Color32; 4] = [
        egui::Color32::LIGHT_BLUE,
        egui::Color32::LIGHT_RED,
        egui::Color32::LIGHT_GREEN,
        egui::Color32::GOLD,
    ];
    COLOURS[k % COLOURS.len()]
}

/// What the plots show, and their reusable point buffers.
pub struct PlotPanel {
    /// Names of the plottable coordinates (index = coordinate).
    pub q_names: Vec<String>,
    /// Coordinates plotted as joint angles (degrees).
    pub chosen: Vec<usize>,
    /// Width of the time window around the playhead (s).
    pub window_s: f64,
    buffer: Vec<[f64; 2]>,
}

impl PlotPanel {
    pub fn new(q_names: Vec<String>, chosen: Vec<usize>) -> Self {
        PlotPanel {
            q_names,
            chosen,
            window_s: 10.0,
            buffer: Vec::new(),
        }
    }

    /// The time window the plots show around the playhead: (start, end, playhead) [s].
    pub fn window(&self, timeline: &Timeline) -> Option<(f64, f64, f64)> {
        let i = timeline.current()?;
        let store = &timeline.store;
        let t_now = store.time(i)?;
        Some(if timeline.span().growing && i + 1 == store.len() {
            (t_now - self.window_s, t_now, t_now)
        } else {
            (
                t_now - self.window_s / 2.0,
                t_now + self.window_s / 2.0,
                t_now,
            )
        })
    }

    /// The joint picker and the plots (angles, `extra`'s, residual, rank), stacked and linked in
    /// time. `extra` gets the window (start, end) [s] and returns its plots.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        timeline: &Timeline,
        extra: impl FnOnce(&[usize], (f64, f64)) -> Vec<ExtraPlot>,
        out: &mut Vec<PlayheadCommand>,
    ) {
        let Some((t0, t1, t_now)) = self.window(timeline) else {
            return;
        };
        let store = &timeline.store;
        let range =
            store.index_at_time(t0).unwrap_or(0)..store.index_at_time(t1).map_or(0, |k| k + 1);
        self.joint_picker(ui);
        let extra = extra(&self.chosen, (t0, t1));
        // Each plot's share of the panel, less the spacing between them (otherwise the panel
        // grows by that spacing every frame).
        let n = (3 + extra.len()) as f32;
        let spacing = ui.spacing().item_spacing.y + 4.0;
        let view = PlotView {
            height: ((ui.available_height() - 10.0 - n * spacing) / n).max(24.0),
            window: (t0, t1),
            t_now,
        };
        let mut lines = Vec::with_capacity(self.chosen.len());
        for (k, &q) in self.chosen.iter().enumerate() {
            store.series(Channel::Q(q), range.clone(), 800, &mut self.buffer);
            let deg: Vec<[f64; 2]> = self
                .buffer
                .iter()
                .map(|p| [p[0], p[1].to_degrees()])
                .collect();
            let name = self
                .q_names
                .get(q)
                .cloned()
                .unwrap_or_else(|| format!("q{}", q + 1));
            lines.push(Line::new(name, PlotPoints::from(deg)).color(line_colour(k)));
        }
        view.plot(ui, "angle (°)", false, lines, Vec::new(), timeline, out);
        for p in extra {
            view.plot(ui, p.id, false, p.lines, p.hlines, timeline, out);
        }
        store.series(Channel::ResidualRms, range.clone(), 800, &mut self.buffer);
        let mm: Vec<[f64; 2]> = self.buffer.iter().map(|p| [p[0], p[1] * 1000.0]).collect();
        let residual =
            Line::new("residual RMS (mm)", PlotPoints::from(mm)).color(egui::Color32::ORANGE);
        view.plot(
            ui,
            "RMS (mm)",
            false,
            vec![residual],
            Vec::new(),
            timeline,
            out,
        );
        store.series(Channel::Rank, range, 800, &mut self.buffer);
        let rank =
            Line::new("rank", PlotPoints::from(self.buffer.clone())).color(egui::Color32::WHITE);
        view.plot(ui, "rank", true, vec![rank], Vec::new(), timeline, out);
    }

    fn joint_picker(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label("joints:");
            let mut remove = None;
            for (k, &q) in self.chosen.iter().enumerate() {
                let name = self.q_names.get(q).map_or("?", String::as_str);
                let chip = egui::RichText::new(format!("{name} ×")).color(line_colour(k));
                if ui.small_button(chip).clicked() {
                    remove = Some(k);
                }
            }
            if let Some(k) = remove {
                self.chosen.remove(k);
            }
            egui::ComboBox::from_id_salt("plot-add-joint")
                .selected_text("+ add")
                .show_ui(ui, |ui| {
                    for (q, name) in self.q_names.iter().enumerate() {
                        if !self.chosen.contains(&q) && ui.selectable_label(false, name).clicked() {
                            self.chosen.push(q);
                        }
                    }
                });
            ui.add(
                egui::Slider::new(&mut self.window_s, 1.0..=120.0)
                    .logarithmic(true)
                    .text("s window"),
            );
        });
    }
}

/// The time window the stacked plots share.
struct PlotView {
    height: f32,
    window: (f64, f64),
    t_now: f64,
}

impl PlotView {
    /// One plot of `lines` over the window with the playhead; a click seeks. Only the bottom
    /// plot (`time_axis`) draws the time axis.
    fn plot(
        &self,
        ui: &mut egui::Ui,
        id: &str,
        time_axis: bool,
        lines: Vec<Line<'static>>,
        hlines: Vec<HLine>,
        timeline: &Timeline,
        out: &mut Vec<PlayheadCommand>,
    ) {
        let ((t0, t1), t_now) = (self.window, self.t_now);
        let marks: Vec<VLine> = timeline
            .marks()
            .iter()
            .filter(|m| (t0..=t1).contains(&m.time))
            .map(|m| {
                VLine::new(m.name(), m.time)
                    .color(mark_colour(&m.context).gamma_multiply(0.6))
                    .width(1.0)
            })
            .collect();
        let plot = Plot::new(id)
            .height(self.height)
            .show_axes([time_axis, true])
            .y_axis_label(id)
            .y_axis_min_width(64.0)
            .link_axis("timeline-plots", [true, false])
            .link_cursor("timeline-plots", [true, false])
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .allow_double_click_reset(false);
        let response = plot.show(ui, move |plot_ui| {
            plot_ui.set_plot_bounds_x(t0..=t1);
            for line in lines {
                plot_ui.line(line);
            }
            for h in hlines {
                plot_ui.hline(h);
            }
            for m in marks {
                plot_ui.vline(m);
            }
            plot_ui.vline(VLine::new("playhead", t_now).color(egui::Color32::RED));
            plot_ui.pointer_coordinate()
        });
        if response.response.clicked()
            && let Some(p) = response.inner
            && let Some(k) = timeline.store.index_at_time(p.x)
        {
            out.push(PlayheadCommand::Seek(k));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::SolveSummary;
    use nalgebra::Point3;
    use std::sync::Arc;

    /// Lays the transport bar and the plots out in a `width`-wide screen; returns the right
    /// edge of what they drew.
    fn lay_out(width: f32, timeline: &Timeline) -> f32 {
        let ctx = egui::Context::default();
        let mut panel = PlotPanel::new((0..7).map(|i| format!("q{i}")).collect(), vec![2, 3, 6]);
        let mut right = 0.0;
        for _ in 0..3 {
            let input = egui::RawInput {
                screen_rect: Some(egui::Rect::from_min_size(
                    egui::Pos2::ZERO,
                    egui::vec2(width, 400.0),
                )),
                ..Default::default()
            };
            let _ = ctx.run_ui(input, |ui| {
                let mut out = Vec::new();
                transport_bar(ui, timeline, true, &mut out);
                coverage_band(ui, timeline, Some(5.0), egui::Color32::GREEN, "simulated");
                let extra = |chosen: &[usize], (t0, t1): (f64, f64)| {
                    assert_eq!(chosen, [2, 3, 6]);
                    assert!(t0 < t1);
                    vec![ExtraPlot {
                        id: "extra",
                        lines: vec![Line::new("x", PlotPoints::from(vec![[t0, 0.0], [t1, 1.0]]))],
                        hlines: vec![HLine::new("band", 0.5)],
                    }]
                };
                panel.show(ui, timeline, extra, &mut out);
                right = ui.min_rect().right();
            });
        }
        right
    }

    #[test]
    fn transport_bar_and_plots_stay_within_the_panel() {
        let labels: Arc<[String]> = vec!["A".to_string()].into();
        let mut t = Timeline::recording(labels, 7, 100.0);
        for i in 0..2000 {
            let time = i as f64 * 0.01;
            t.store
                .push_frame(time, i, 0, &[Some(Point3::origin())])
                .unwrap();
            t.store
                .push_posture(&[time.sin(); 7], SolveSummary::default())
                .unwrap();
        }
        t.set_marks(
            [(2.0, "Left"), (14.9, "Right")]
                .map(|(time, context)| crate::Mark {
                    time,
                    label: "Foot Strike".into(),
                    context: context.into(),
                })
                .to_vec(),
        );
        t.apply(PlayheadCommand::Seek(1500));
        for width in [700.0, 1000.0] {
            let right = lay_out(width, &t);
            assert!(
                right <= width + 1.0,
                "drawn to x = {right} in a {width} px panel"
            );
        }
    }
}
