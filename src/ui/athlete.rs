//! The athlete screen: a second window (an egui viewport) that can go
//! full-screen on a poolside monitor: big video, the velocity trace and the
//! headline numbers. While a run records it shows the live camera and
//! velocity; otherwise the run on the feedback screen at its cursor.

use super::app::App;
use super::traces::{THRUST_COLOR, VELOCITY_COLOR};
use crate::model::results::{Figure, Verdict};
use crate::run::state::RunState;
use eframe::egui;
use egui_plot::{Line, Plot, PlotPoints, VLine};

pub const VIEWPORT: &str = "poolside-athlete";

#[derive(Debug, Default)]
pub struct AthleteState {
    pub open: bool,
    pub fullscreen: bool,
}

pub fn viewport_id() -> egui::ViewportId {
    egui::ViewportId::from_hash_of(VIEWPORT)
}

pub fn show_viewport(ctx: &egui::Context, app: &mut App) {
    if !app.athlete.open {
        return;
    }
    let builder = egui::ViewportBuilder::default()
        .with_title("poolside — athlete")
        .with_inner_size([1000.0, 680.0]);
    ctx.show_viewport_immediate(viewport_id(), builder, |ui, _class| {
        if ui.input(|i| i.viewport().close_requested()) {
            app.athlete.open = false;
        }
        egui::CentralPanel::default().show(ui, |ui| content(ui, app));
    });
}

fn big(ui: &mut egui::Ui, label: &str, value: String) {
    ui.vertical(|ui| {
        ui.label(egui::RichText::new(label).size(18.0));
        ui.label(egui::RichText::new(value).size(44.0).strong());
    });
}

fn content(ui: &mut egui::Ui, app: &mut App) {
    let live = matches!(
        app.run_state,
        RunState::Armed | RunState::Countdown | RunState::Recording
    ) || app.feedback.run.is_none();
    ui.horizontal(|ui| {
        ui.heading(format!("Athlete {}", app.settings.athlete_id));
        let fs = app.athlete.fullscreen;
        if ui
            .button(if fs {
                "Leave full screen (F11)"
            } else {
                "Full screen (F11)"
            })
            .clicked()
            || ui.input(|i| i.key_pressed(egui::Key::F11))
        {
            app.athlete.fullscreen = !fs;
            ui.ctx()
                .send_viewport_cmd(egui::ViewportCommand::Fullscreen(app.athlete.fullscreen));
        }
    });
    let f = |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "–".into());
    ui.horizontal(|ui| {
        if live {
            big(
                ui,
                "velocity now (m/s)",
                f(app.operator.live.last_velocity(), 2),
            );
            if let Some(r) = &app.last_run_data {
                big(
                    ui,
                    "last run mean (m/s)",
                    f(r.meta.summary.mean_velocity_m_s, 2),
                );
            }
        } else if let Some(r) = &app.feedback.run {
            let c = app.feedback.traces.cursor_s;
            big(ui, "velocity (m/s)", f(r.velocity_at(c), 2));
            big(ui, "mean (m/s)", f(r.meta.summary.mean_velocity_m_s, 2));
            big(ui, "max (m/s)", f(r.meta.summary.max_velocity_m_s, 2));
            big(ui, "distance (m)", f(r.distance_at(c), 1));
            let res = app.feedback.results.current().map(|s| &s.results);
            if let Some(res) = res {
                // The athlete never sees an invalid figure: only the word.
                for (label, fig) in [
                    ("mean thrust (N)", Figure::MeanThrust),
                    ("efficiency (%)", Figure::PropulsiveEfficiency),
                ] {
                    ui.vertical(|ui| {
                        ui.label(egui::RichText::new(label).size(18.0));
                        let s = res.show(fig);
                        let text = match s.verdict {
                            Verdict::Invalid => "not available".to_string(),
                            Verdict::Questionable => {
                                format!("{} {}", s.text, super::verdict::QUESTIONABLE_MARK)
                            }
                            Verdict::Valid => s.text,
                        };
                        ui.label(
                            egui::RichText::new(text)
                                .size(if s.verdict == Verdict::Invalid {
                                    28.0
                                } else {
                                    44.0
                                })
                                .strong()
                                .color(if s.verdict == Verdict::Valid {
                                    ui.visuals().strong_text_color()
                                } else {
                                    super::verdict::color(s.verdict)
                                }),
                        );
                    });
                }
            } else if app.solves.iter().any(|t| t.active() && t.run_dir == r.dir) {
                ui.vertical(|ui| {
                    ui.label(egui::RichText::new("thrust and efficiency").size(18.0));
                    ui.horizontal(|ui| {
                        super::busy_mark(ui);
                        ui.label(egui::RichText::new("solving…").size(28.0));
                    });
                });
            }
        }
    });
    let avail = ui.available_size();
    let video_h = avail.y * 0.62;
    let ctx = ui.ctx().clone();
    let tex = if live {
        app.operator.preview.texture.clone()
    } else {
        match (&mut app.feedback.frames, app.feedback.wanted_frame) {
            (Some(c), Some(w)) => c.get(&ctx, w, 0).map(|x| x.1),
            _ => None,
        }
    };
    if let Some(tex) = tex {
        let s = tex.size_vec2();
        let w = avail.x.min(video_h * s.x / s.y);
        ui.vertical_centered(|ui| {
            ui.add(egui::Image::new(&tex).fit_to_exact_size(egui::vec2(w, w * s.y / s.x)));
        });
    } else {
        ui.allocate_space(egui::vec2(avail.x, video_h));
    }
    // Borrowed, not cloned: this runs every frame.
    let series = if live {
        None
    } else {
        app.feedback.results.series.as_ref()
    };
    let plot_h = if series.is_some() {
        ui.available_height() / 2.0 - 4.0
    } else {
        ui.available_height() - 4.0
    };
    let plot = Plot::new("athlete-velocity")
        .height(plot_h)
        .x_axis_label("time (s)")
        .y_axis_label("velocity (m/s)")
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false);
    if live {
        let pts = app.operator.live.velocity(10.0);
        plot.show(ui, |p| {
            p.line(
                Line::new("velocity", PlotPoints::from(pts))
                    .color(VELOCITY_COLOR)
                    .width(3.0),
            );
        });
    } else if let Some(r) = &app.feedback.run {
        let (a, b) = r.t_range();
        let pts = super::rundata::decimate(&r.sig.t_s, &r.sig.velocity_m_s, a, b, 1000);
        let c = app.feedback.traces.cursor_s;
        plot.show(ui, |p| {
            p.line(
                Line::new("velocity", PlotPoints::from(pts))
                    .color(VELOCITY_COLOR)
                    .width(3.0),
            );
            p.vline(
                VLine::new("now", c)
                    .color(egui::Color32::from_rgb(200, 0, 120))
                    .width(3.0),
            );
        });
        if let Some(sr) = series {
            let pts = super::rundata::decimate(&sr.thrust_t_s, &sr.thrust_n, a, b, 1000);
            Plot::new("athlete-thrust")
                .height(ui.available_height() - 4.0)
                .x_axis_label("time (s)")
                .y_axis_label("thrust (N)")
                .include_x(a)
                .include_x(b)
                .allow_drag(false)
                .allow_zoom(false)
                .allow_scroll(false)
                .show(ui, |p| {
                    p.line(
                        Line::new("thrust", PlotPoints::from(pts))
                            .color(THRUST_COLOR)
                            .width(3.0),
                    );
                    p.vline(
                        VLine::new("now", c)
                            .color(egui::Color32::from_rgb(200, 0, 120))
                            .width(3.0),
                    );
                });
        }
    }
}
