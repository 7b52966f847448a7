//! The athlete screen: a second window (an egui viewport) that can go
//! full-screen on a poolside monitor, read from the pool deck: a run light
//! with the countdown and the recording time, the headline figures one per
//! tile (label, number, unit) in digits sized from the tile, then the
//! video and the velocity trace. While a run is armed or records it is
//! live; otherwise it shows the run on the feedback screen.

use super::operator::LiveTrace;
use super::rundata::RunData;
use super::solver::ResultSeries;
use super::traces::{THRUST_COLOR, VELOCITY_COLOR};
use super::trends::mean_velocity;
use crate::model::quality::Verdict;
use crate::run::results::{Figure, NOT_SHOWN, Results};
use crate::run::state::RunState;
use eframe::egui::{self, Color32, FontId, Vec2};
use egui_plot::{Line, Plot, PlotPoints, VLine};
use std::time::Instant;

pub const VIEWPORT: &str = "poolside-athlete";

/// The recording light's red.
pub const REC_COLOR: Color32 = Color32::from_rgb(230, 30, 30);
/// Armed and counting down: amber.
pub const ARMED_COLOR: Color32 = Color32::from_rgb(240, 170, 0);

#[derive(Debug, Default)]
pub struct AthleteState {
    pub open: bool,
    /// Shown in the main window instead of the tab (one screen on the
    /// deck, or the screenshots), not in a window of its own.
    pub here: bool,
    pub fullscreen: bool,
    /// The tiles' value font size last drawn, points (what the layout chose
    /// from the tile size; the UI tests read it).
    pub value_size: f32,
}

pub fn viewport_id() -> egui::ViewportId {
    egui::ViewportId::from_hash_of(VIEWPORT)
}

/// What the athlete screen shows, handed over by the app: live while a run
/// is armed or recording (or nothing is open), else the run on the
/// feedback screen at its cursor.
pub struct AthleteFeed<'a> {
    pub athlete_id: &'a str,
    pub run_state: RunState,
    /// When the Trigger's countdown ends (recording starts).
    pub countdown_until: Option<Instant>,
    /// When recording started (the run's start).
    pub recording_since: Option<Instant>,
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

/// One headline figure as a tile shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Tile {
    pub label: &'static str,
    /// The number ("—" when there is none, a word when it is not shown).
    pub value: String,
    pub unit: &'static str,
    /// Not the normal text colour: a verdict's, or the countdown's.
    pub color: Option<Color32>,
}

impl Tile {
    fn new(label: &'static str, value: Option<f64>, decimals: usize, unit: &'static str) -> Self {
        Self {
            label,
            value: value
                .filter(|v| v.is_finite())
                .map(|v| format!("{v:.decimals$}"))
                .unwrap_or_else(|| NOT_SHOWN.into()),
            unit,
            color: None,
        }
    }
}

/// A solver figure's tile: the athlete never sees an invalid figure, only
/// the word; a questionable one in its colour.
fn figure_tile(label: &'static str, res: Option<&Results>, f: Figure, solving: bool) -> Tile {
    let mut t = Tile::new(label, None, 0, f.unit());
    match res {
        Some(r) => {
            let s = r.show(f);
            match s.verdict {
                Verdict::Invalid => {
                    t.value = "not available".into();
                    t.unit = "";
                    t.color = Some(super::verdict::color(s.verdict));
                }
                Verdict::Questionable => {
                    t.value = s.text;
                    t.color = Some(super::verdict::color(s.verdict));
                }
                Verdict::Valid => t.value = s.text,
            }
        }
        None if solving => {
            t.value = "solving…".into();
            t.unit = "";
        }
        None => {}
    }
    t
}

/// Seconds left of the countdown, whole (3, 2, 1), while it runs.
pub fn countdown_left(feed: &AthleteFeed, now: Instant) -> Option<u64> {
    (feed.run_state == RunState::Countdown)
        .then_some(feed.countdown_until?)
        .map(|u| u.saturating_duration_since(now).as_secs_f64().ceil() as u64)
}

/// The tiles for this moment: the countdown or the recording time with
/// the live velocity while a run goes; the reviewed run's headline figures
/// (the run's distance, not the cursor's) otherwise.
pub fn tiles(feed: &AthleteFeed, now: Instant) -> Vec<Tile> {
    let Some(rv) = &feed.review else {
        let mut v = Vec::new();
        if let Some(left) = countdown_left(feed, now) {
            v.push(Tile {
                color: Some(ARMED_COLOR),
                ..Tile::new("starts in", Some(left as f64), 0, "s")
            });
        } else if feed.run_state == RunState::Recording {
            let t = feed.recording_since.map(|t| (now - t).as_secs_f64());
            v.push(Tile::new("time", t.or(Some(0.0)), 1, "s"));
        }
        v.push(Tile::new(
            "velocity now",
            feed.live_trace.last_velocity(),
            2,
            "m/s",
        ));
        if let Some(r) = feed.last_run {
            v.push(Tile::new(
                "last run: mean velocity",
                mean_velocity(&r.meta),
                2,
                "m/s",
            ));
        }
        return v;
    };
    let m = &rv.run.meta;
    vec![
        Tile::new("mean velocity", mean_velocity(m), 2, "m/s"),
        Tile::new("distance", m.summary.distance_m, 1, "m"),
        figure_tile(
            "kick frequency",
            rv.results,
            Figure::KickFrequency,
            rv.solving,
        ),
        figure_tile("mean thrust", rv.results, Figure::MeanThrust, rv.solving),
        figure_tile(
            "efficiency η_P",
            rv.results,
            Figure::PropulsiveEfficiency,
            rv.solving,
        ),
    ]
}

/// How tiles fill an area: columns × rows and the value font size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileLayout {
    pub cols: usize,
    pub rows: usize,
    pub tile: Vec2,
    /// Value font size, points.
    pub value_size: f32,
    /// Label (and unit) font size, points.
    pub label_size: f32,
}

/// Space between tiles and inside a tile's edge, points.
const GAP: f32 = 8.0;

/// The columns that give the largest value font in `area`, and that size:
/// every value must fit its tile's width (`widths_em`: each value's width
/// per point of font size) and the row under the label (`row_em`: a text
/// row's height per point); every label with its unit fits the width too
/// (`labels_em`). The same sizes for every tile, so that the figures read
/// alike.
pub fn fit_tiles(area: Vec2, widths_em: &[f32], labels_em: &[f32], row_em: f32) -> TileLayout {
    let n = widths_em.len().max(1);
    let widest = widths_em.iter().copied().fold(1.0f32, f32::max);
    let widest_label = labels_em.iter().copied().fold(1.0f32, f32::max);
    let mut best: Option<TileLayout> = None;
    for cols in 1..=n {
        let rows = n.div_ceil(cols);
        let tile = Vec2::new(
            (area.x - GAP * (cols - 1) as f32) / cols as f32,
            (area.y - GAP * (rows - 1) as f32) / rows as f32,
        );
        // The label takes a seventh of the tile (at least a readable 16 pt).
        let label_size = (tile.y / 7.0)
            .min((tile.x - 2.0 * GAP) / widest_label)
            .clamp(12.0, 48.0);
        let value_h = tile.y - label_size * row_em - 2.0 * GAP;
        let by_h = value_h / row_em;
        // A twentieth of the width kept clear, so neighbours' digits stay apart.
        let by_w = 0.95 * (tile.x - 2.0 * GAP) / widest;
        let value_size = by_h.min(by_w).max(8.0);
        // No taller than the label and the value need: the rest goes to
        // the video and the trace.
        let need = (label_size + value_size) * row_em + 2.0 * GAP + 4.0;
        let l = TileLayout {
            cols,
            rows,
            tile: Vec2::new(tile.x, tile.y.min(need)),
            value_size,
            label_size,
        };
        if best.is_none_or(|b| l.value_size > b.value_size) {
            best = Some(l);
        }
    }
    best.unwrap_or(TileLayout {
        cols: 1,
        rows: 1,
        tile: area,
        value_size: 8.0,
        label_size: 16.0,
    })
}

pub fn show_viewport(ctx: &egui::Context, st: &mut AthleteState, feed: AthleteFeed) {
    if !st.open || st.here {
        return;
    }
    let builder = egui::ViewportBuilder::default()
        .with_title("poolside — athlete")
        .with_inner_size([1280.0, 800.0]);
    ctx.show_viewport_immediate(viewport_id(), builder, |ui, _class| {
        if ui.input(|i| i.viewport().close_requested()) {
            st.open = false;
        }
        egui::CentralPanel::default().show(ui, |ui| show(ui, st, &feed));
    });
}

/// The screen's run light: red while recording, amber while armed or
/// counting down, grey otherwise; with what it means in words.
fn run_light(ui: &mut egui::Ui, h: f32, feed: &AthleteFeed, now: Instant) {
    let (color, text) = match feed.run_state {
        RunState::Recording => {
            let t = feed
                .recording_since
                .map_or(0.0, |t| (now - t).as_secs_f64());
            (REC_COLOR, format!("REC {t:.0} s"))
        }
        RunState::Countdown => (
            ARMED_COLOR,
            match countdown_left(feed, now) {
                Some(s) => format!("starting in {s}"),
                None => "starting".into(),
            },
        ),
        RunState::Armed => (ARMED_COLOR, "armed: wait for the start".into()),
        _ => (Color32::from_gray(110), "not recording".into()),
    };
    let (r, _) = ui.allocate_exact_size(egui::vec2(h, h), egui::Sense::hover());
    ui.painter().circle_filled(r.center(), h * 0.42, color);
    ui.label(egui::RichText::new(text).size(h * 0.6).strong().color(
        if feed.run_state == RunState::Recording {
            REC_COLOR
        } else {
            ui.visuals().strong_text_color()
        },
    ));
}

fn tile_grid(ui: &mut egui::Ui, st: &mut AthleteState, tiles: &[Tile], area: Vec2) {
    let (row_em, widths_em, labels_em) = ui.ctx().fonts_mut(|f| {
        let mut em = |s: &str| {
            f.layout_no_wrap(s.to_string(), FontId::proportional(100.0), Color32::WHITE)
                .rect
                .width()
                / 100.0
        };
        let w: Vec<f32> = tiles.iter().map(|t| em(&t.value)).collect();
        // The label, a gap of two spaces and the unit on one row.
        let l: Vec<f32> = tiles
            .iter()
            .map(|t| em(&format!("{}  {}", t.label, t.unit)))
            .collect();
        let row = f
            .layout_no_wrap("0".into(), FontId::proportional(100.0), Color32::WHITE)
            .rect
            .height()
            / 100.0;
        (row, w, l)
    });
    let l = fit_tiles(area, &widths_em, &labels_em, row_em);
    st.value_size = l.value_size;
    let strong = ui.visuals().strong_text_color();
    let weak = ui.visuals().weak_text_color();
    let fill = ui.visuals().faint_bg_color;
    let origin = ui.cursor().min;
    for (i, t) in tiles.iter().enumerate() {
        let (c, r) = (i % l.cols, i / l.cols);
        let min = origin + egui::vec2(c as f32 * (l.tile.x + GAP), r as f32 * (l.tile.y + GAP));
        let rect = egui::Rect::from_min_size(min, l.tile);
        ui.painter().rect_filled(rect, 8.0, fill);
        let inner = rect.shrink(GAP);
        ui.scope_builder(egui::UiBuilder::new().max_rect(inner), |ui| {
            ui.horizontal(|ui| {
                ui.label(egui::RichText::new(t.label).size(l.label_size).color(weak));
                if !t.unit.is_empty() {
                    ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                        ui.label(egui::RichText::new(t.unit).size(l.label_size).strong());
                    });
                }
            });
            ui.vertical_centered(|ui| {
                ui.label(
                    egui::RichText::new(&t.value)
                        .size(l.value_size)
                        .strong()
                        .color(t.color.unwrap_or(strong)),
                );
            });
        });
    }
    let h = l.rows as f32 * l.tile.y + GAP * (l.rows - 1) as f32;
    ui.allocate_rect(
        egui::Rect::from_min_size(origin, egui::vec2(area.x, h)),
        egui::Sense::hover(),
    );
}

/// The screen's content (the viewport's central panel; the UI tests draw
/// it at a chosen window size).
pub fn show(ui: &mut egui::Ui, st: &mut AthleteState, feed: &AthleteFeed) {
    let now = Instant::now();
    let live = feed.review.is_none();
    let full = ui.available_size();
    // The header grows with the window: 5 % of its height, 28–80 points.
    let head_h = (full.y * 0.05).clamp(28.0, 80.0);
    ui.horizontal(|ui| {
        run_light(ui, head_h, feed, now);
        ui.separator();
        let who = match &feed.review {
            Some(rv) => {
                let m = &rv.run.meta;
                let mut s = format!("{} · run {}", m.athlete_id, m.number);
                if !m.description.is_empty() {
                    s.push_str(&format!(" · {}", m.description));
                }
                s
            }
            None => format!("athlete {}", feed.athlete_id),
        };
        ui.label(egui::RichText::new(who).size(head_h * 0.45));
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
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
    });
    if matches!(feed.run_state, RunState::Countdown | RunState::Recording) {
        // The countdown and the recording time tick.
        ui.ctx()
            .request_repaint_after(std::time::Duration::from_millis(100));
    }
    let tiles = tiles(feed, now);
    let avail = ui.available_size();
    // The figures first: a third of the height (more without a video).
    let share = if feed.texture.is_some() { 0.34 } else { 0.45 };
    tile_grid(ui, st, &tiles, egui::vec2(avail.x, avail.y * share));
    ui.add_space(GAP);
    let avail = ui.available_size();
    let video_h = avail.y * 0.6;
    if let Some(tex) = &feed.texture {
        let s = tex.size_vec2();
        let w = avail.x.min(video_h * s.x / s.y);
        ui.vertical_centered(|ui| {
            ui.add(egui::Image::new(tex).fit_to_exact_size(egui::vec2(w, w * s.y / s.x)));
        });
    }
    // Borrowed, not cloned: this runs every frame.
    let series = feed.review.as_ref().and_then(|r| r.series);
    let plot_h = if series.is_some() {
        ui.available_height() / 2.0 - 4.0
    } else {
        ui.available_height() - 4.0
    };
    let plot = |id: &str, h: f32, x_label: &str, y_label: &str| {
        Plot::new(id.to_string())
            .height(h.max(60.0))
            .x_axis_label(x_label.to_string())
            .y_axis_label(y_label.to_string())
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
    };
    if live {
        // Seconds before now: the run's start is not known here until the
        // run is saved.
        let mut pts = feed.live_trace.velocity(10.0);
        if let Some(last) = pts.last().map(|p| p[0]) {
            for p in &mut pts {
                p[0] -= last;
            }
        }
        plot(
            "athlete-velocity",
            plot_h,
            "time before now (s)",
            "velocity (m/s)",
        )
        .show(ui, |p| {
            p.line(
                Line::new("velocity", PlotPoints::from(pts))
                    .color(VELOCITY_COLOR)
                    .width(3.0),
            );
        });
    } else if let Some(rv) = &feed.review {
        let r = rv.run;
        let c = r.since_start_s(rv.cursor_s);
        let (a, b) = r.t_range();
        let from_start = |mut pts: Vec<[f64; 2]>| {
            for p in &mut pts {
                p[0] = r.since_start_s(p[0]);
            }
            pts
        };
        let pts = from_start(super::rundata::decimate(
            &r.sig.t_s,
            &r.sig.velocity_m_s,
            a,
            b,
            1000,
        ));
        let cursor = Color32::from_rgb(200, 0, 120);
        plot(
            "athlete-velocity",
            plot_h,
            "time from the run's start (s)",
            "velocity (m/s)",
        )
        .show(ui, |p| {
            p.line(
                Line::new("velocity", PlotPoints::from(pts))
                    .color(VELOCITY_COLOR)
                    .width(3.0),
            );
            p.vline(VLine::new("now", c).color(cursor).width(3.0));
        });
        if let Some(sr) = series {
            let pts = from_start(super::rundata::decimate(
                &sr.thrust_t_s,
                &sr.thrust_n,
                a,
                b,
                1000,
            ));
            plot(
                "athlete-thrust",
                ui.available_height() - 4.0,
                "time from the run's start (s)",
                "thrust (N)",
            )
            .include_x(0.0)
            .include_x(b - a)
            .show(ui, |p| {
                p.line(
                    Line::new("thrust", PlotPoints::from(pts))
                        .color(THRUST_COLOR)
                        .width(3.0),
                );
                p.vline(VLine::new("now", c).color(cursor).width(3.0));
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_picks_the_columns_that_give_the_largest_digits() {
        // Five 4-character values (about 2 em wide), rows 1.2 em high.
        let w = [2.0; 5];
        let labels = [3.0; 5];
        let wide = fit_tiles(Vec2::new(1900.0, 340.0), &w, &labels, 1.2);
        assert_eq!((wide.cols, wide.rows), (5, 1));
        let tall = fit_tiles(Vec2::new(500.0, 1400.0), &w, &labels, 1.2);
        assert_eq!(tall.cols, 1, "a narrow, tall area stacks the tiles");
        for l in [wide, tall] {
            // The value and the label fit the tile in both directions.
            assert!(
                l.value_size * 2.0 <= 0.95 * (l.tile.x - 2.0 * GAP) + 1e-3,
                "{l:?}"
            );
            assert!(l.label_size * 3.0 <= l.tile.x - 2.0 * GAP + 1e-3, "{l:?}");
            assert!(
                (l.value_size + l.label_size) * 1.2 <= l.tile.y - 2.0 * GAP + 1e-3,
                "{l:?}"
            );
        }
        // A wider window gives larger digits.
        let wider = fit_tiles(Vec2::new(2400.0, 440.0), &w, &labels, 1.2);
        assert!(wider.value_size > wide.value_size);
        // The widest value decides everyone's size.
        let one_long = fit_tiles(
            Vec2::new(1900.0, 340.0),
            &[2.0, 2.0, 2.0, 2.0, 6.0],
            &labels,
            1.2,
        );
        assert!(one_long.value_size < wide.value_size);
    }
}
