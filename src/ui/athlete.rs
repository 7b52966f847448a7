//! The athlete screen: a second window (an egui viewport) that can go
//! full-screen on a poolside monitor: big video, the velocity trace and the
//! headline numbers. While a run records it shows the live camera and
//! velocity; otherwise the run on the feedback screen at its cursor.

use super::operator::LiveTrace;
use super::rundata::RunData;
use super::solver::ResultSeries;
use super::traces::{THRUST_COLOR, VELOCITY_COLOR};
use crate::model::quality::Verdict;
use crate::run::results::{Figure, Results};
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

/// What the athlete screen shows, handed over by the app: live while a run
/// is armed or recording (or nothing is open), else the run on the
/// feedback screen at its cursor.
pub struct AthleteFeed<'a> {
    pub athlete_id: &'a str,
    /// The operator screen's live trace (velocity now, last 10 s).
    pub live_trace: &'a LiveTrace,
    /// The last stopped run (its mean beside the live velocity).
    pub last_run: Option<&'a RunData>,
    /// `None`: the live view.
    pub review: Option<Review<'a>>,
    /// The live camera frame, or the reviewed run's frame at its cursor.
    pub texture: Option<egui::TextureHandle>,
}

/// The run on the feedback screen, as the athlete screen shows it.
pub struct Review<'a> {
    pub run: &'a RunData,
    pub cursor_s: f64,
    /// The result picked on the feedback screen.
    pub results: Option<&'a Results>,
    pub series: Option<&'a ResultSeries>,
    /// A solve of this run is queued or running.
    pub solving: bool,
}

pub fn show_viewport(ctx: &egui::Context, st: &mut AthleteState, feed: AthleteFeed) {
    if !st.open {
        return;
    }
    let builder = egui::ViewportBuilder::default()
        .with_title("poolside — athlete")
        .with_inner_size([1000.0, 680.0]);
    ctx.show_viewport_immediate(viewport_id(), builder, |ui, _class| {
        if ui.input(|i| i.viewport().close_requested()) {
            st.open = false;
        }
        egui::CentralPanel::default().show(ui, |ui| content(ui, st, &feed));
    });
}

fn big(ui: &mut egui::Ui, label: &str, value: String) {
    ui.vertical(|ui| {
        ui.label(egui::RichText::new(label).size(18.0));
        ui.label(egui::RichText::new(value).size(44.0).strong());
    });
}

fn content(ui: &mut egui::Ui, st: &mut AthleteState, feed: &AthleteFeed) {
    let live = feed.review.is_none();
    ui.horizontal(|ui| {
        ui.heading(format!("Athlete {}", feed.athlete_id));
        let fs = st.fullscreen;
        if ui
            .button(if fs {
                "Leave full screen (F11)"
            } else {
                "Full screen (F11)"
            })
            .clicked()
            || ui.input(|i| i.key_pressed(egui::Key::F11))
        {
            st.fullscreen = !fs;
            ui.ctx()
                .send_viewport_cmd(egui::ViewportCommand::Fullscreen(st.fullscreen));
        }
    });
    let f = |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "–".into());
    ui.horizontal(|ui| {
        if live {
            big(
                ui,
                "velocity now (m/s)",
                f(feed.live_trace.last_velocity(), 2),
            );
            if let Some(r) = feed.last_run {
                big(
                    ui,
                    "last run mean (m/s)",
                    f(r.meta.summary.mean_velocity_m_s, 2),
                );
            }
        } else if let Some(rv) = &feed.review {
            let (r, c) = (rv.run, rv.cursor_s);
            big(ui, "velocity (m/s)", f(r.velocity_at(c), 2));
            big(ui, "mean (m/s)", f(r.meta.summary.mean_velocity_m_s, 2));
            big(ui, "max (m/s)", f(r.meta.summary.max_velocity_m_s, 2));
            big(ui, "distance (m)", f(r.distance_at(c), 1));
            if let Some(res) = rv.results {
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
            } else if rv.solving {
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
    if let Some(tex) = &feed.texture {
        let s = tex.size_vec2();
        let w = avail.x.min(video_h * s.x / s.y);
        ui.vertical_centered(|ui| {
            ui.add(egui::Image::new(tex).fit_to_exact_size(egui::vec2(w, w * s.y / s.x)));
        });
    } else {
        ui.allocate_space(egui::vec2(avail.x, video_h));
    }
    // Borrowed, not cloned: this runs every frame.
    let series = feed.review.as_ref().and_then(|r| r.series);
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
        let pts = feed.live_trace.velocity(10.0);
        plot.show(ui, |p| {
            p.line(
                Line::new("velocity", PlotPoints::from(pts))
                    .color(VELOCITY_COLOR)
                    .width(3.0),
            );
        });
    } else if let Some(rv) = &feed.review {
        let (r, c) = (rv.run, rv.cursor_s);
        let (a, b) = r.t_range();
        let pts = super::rundata::decimate(&r.sig.t_s, &r.sig.velocity_m_s, a, b, 1000);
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
