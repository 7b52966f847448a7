//! The traces of a saved run, shared by the operator's post-run view and
//! the feedback screen: rows stacked on one time axis from the run's start
//! (one x origin: every row's y axis has the same width), a vertical
//! cursor at the shown frame's time, and the mean-window tool (drag a span
//! → mean and spread of velocity and force, peaks and troughs; iDAQ's
//! "Mean & Eggers"). Times are kept on the session clock and shown from
//! the run's start (`RunData::since_start_s`).

use super::rundata::{RunData, decimate};
use super::solver::ResultSeries;
use crate::analysis::stats;
use eframe::egui;
use egui_plot::{Line, Plot, PlotPoints, PlotTransform, Points, Span, VLine};
use std::collections::BTreeSet;
use std::path::PathBuf;

pub const VELOCITY_COLOR: egui::Color32 = egui::Color32::from_rgb(30, 110, 220);
pub const FORCE_COLOR: egui::Color32 = egui::Color32::from_rgb(220, 90, 30);
pub const THRUST_COLOR: egui::Color32 = egui::Color32::from_rgb(30, 150, 70);
pub const ACTIVITY_COLOR: egui::Color32 = egui::Color32::from_rgb(150, 60, 190);
pub const IMU_KNEE_COLOR: egui::Color32 = egui::Color32::from_rgb(20, 150, 160);
pub const IMU_HIP_COLOR: egui::Color32 = egui::Color32::from_rgb(200, 40, 90);

/// Statistics over an operator-chosen span.
#[derive(Debug, Clone, PartialEq)]
pub struct SpanStats {
    pub from_s: f64,
    pub to_s: f64,
    pub mean_velocity_m_s: Option<f64>,
    pub sd_velocity_m_s: Option<f64>,
    pub mean_force_n: Option<f64>,
    pub sd_force_n: Option<f64>,
    /// (t, v) of velocity peaks and troughs.
    pub peaks: Vec<[f64; 2]>,
    pub troughs: Vec<[f64; 2]>,
}

pub fn span_stats(run: &RunData, from_s: f64, to_s: f64) -> Option<SpanStats> {
    let sig = &run.sig;
    let st = stats::window_stats(
        &sig.t_s,
        &sig.velocity_m_s,
        &sig.force_total_n,
        from_s,
        to_s,
    )?;
    let (mut peaks, mut troughs) = (Vec::new(), Vec::new());
    for (k, is_peak) in st.velocity_extrema {
        let p = [sig.t_s[k], sig.velocity_m_s[k]];
        if is_peak {
            peaks.push(p);
        } else {
            troughs.push(p);
        }
    }
    Some(SpanStats {
        from_s: st.from_s,
        to_s: st.to_s,
        mean_velocity_m_s: st.velocity.map(|m| m.mean),
        sd_velocity_m_s: st.velocity.map(|m| m.sd),
        mean_force_n: st.force.map(|m| m.mean),
        sd_force_n: st.force.map(|m| m.sd),
        peaks,
        troughs,
    })
}

/// The shortest a plot row is drawn: rows beyond what fits at this height
/// scroll (or are hidden with the row chooser) rather than squash.
pub const ROW_MIN_H: f32 = 120.0;
/// Every row's y axis is this wide (tick labels are kept within it), so
/// the rows share one x origin and the cursor is on one pixel column.
pub const Y_AXIS_W: f32 = 78.0;
pub const TIME_AXIS: &str = "time (s) from the run's start";

/// What the pointer is dragging (kept while the button is held, wherever
/// the pointer goes).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Drag {
    Cursor,
    /// The mean window from this session time.
    Span(f64),
}

/// Where a row was drawn in the last frame (for alignment checks).
#[derive(Debug, Clone, PartialEq)]
pub struct RowGeom {
    pub id: String,
    /// The plot's data area on screen.
    pub rect: egui::Rect,
    /// The cursor's screen x in this row.
    pub cursor_x: f32,
}

#[derive(Debug, Clone, Default)]
pub struct TraceState {
    /// The cursor on the session clock (shown from the run's start).
    pub cursor_s: f64,
    /// The mean-window tool is on: drags select a span instead of moving
    /// the cursor.
    pub span_tool: bool,
    /// The mean window on the session clock.
    pub span: Option<(f64, f64)>,
    pub stats: Option<SpanStats>,
    drag: Option<Drag>,
    /// The transform of the row the drag started on (the rows share x).
    drag_transform: Option<PlotTransform>,
    /// Visible time range of the last frame (for decimation), from the
    /// run's start.
    view: Option<(f64, f64)>,
    /// A finished span the caller should save (to run.json).
    pub span_done: Option<(f64, f64)>,
    pub cursor_moved: bool,
    /// Row ids the user hid with the row chooser.
    pub hidden: BTreeSet<String>,
    /// The rows drawn in the last frame, top to bottom.
    pub rows_drawn: Vec<RowGeom>,
    reset_view: bool,
    /// The run whose saved window this state took up.
    run_dir: Option<PathBuf>,
}

impl TraceState {
    pub fn set_span(&mut self, run: &RunData, a: f64, b: f64) {
        self.span = Some((a.min(b), a.max(b)));
        self.stats = span_stats(run, a, b);
    }

    pub fn clear_span(&mut self) {
        self.span = None;
        self.stats = None;
    }

    /// Takes up `run`'s saved mean window once, when the run is new to
    /// this state (each screen shows the window stored in run.json).
    pub fn follow_run(&mut self, run: &RunData) {
        if self.run_dir.as_deref() == Some(run.dir.as_path()) {
            return;
        }
        // A window set on a fresh state before its first frame stays.
        let set_before = self.run_dir.is_none() && self.span.is_some();
        self.run_dir = Some(run.dir.clone());
        if set_before {
            return;
        }
        match &run.meta.mean_window {
            Some(w) => self.set_span(run, w.from_s, w.to_s),
            None => self.clear_span(),
        }
    }

    /// The view goes back to the whole run on the next frame.
    pub fn reset_view(&mut self) {
        self.reset_view = true;
    }
}

/// Shows a window being saved for the run in `dir` on a screen holding
/// that run: its copy of run.json's window and its span.
pub fn show_saved_window(
    run: &mut Option<RunData>,
    st: &mut TraceState,
    dir: &std::path::Path,
    a: f64,
    b: f64,
) {
    let Some(run) = run.as_mut().filter(|r| r.dir == dir) else {
        return;
    };
    let s = span_stats(run, a, b);
    run.meta.mean_window = Some(crate::run::store::MeanWindow {
        from_s: a.min(b),
        to_s: a.max(b),
        mean_velocity_m_s: s.as_ref().and_then(|s| s.mean_velocity_m_s),
        sd_velocity_m_s: s.as_ref().and_then(|s| s.sd_velocity_m_s),
        mean_force_n: s.as_ref().and_then(|s| s.mean_force_n),
        sd_force_n: s.as_ref().and_then(|s| s.sd_force_n),
        velocity_peaks: s.as_ref().map_or(0, |s| s.peaks.len()),
        velocity_troughs: s.as_ref().map_or(0, |s| s.troughs.len()),
    });
    st.set_span(run, a, b);
}

/// A line: name, colour, times and values.
type Series<'a> = (&'a str, egui::Color32, &'a [f64], &'a [f64]);
/// A plot row: its id, chooser name, axis label (with unit) and lines.
type Row<'a> = (&'a str, &'a str, &'a str, Vec<Series<'a>>);

fn rows<'a>(run: &'a RunData, results: Option<&'a ResultSeries>) -> Vec<Row<'a>> {
    let mut rows: Vec<Row> = vec![
        (
            "velocity",
            "velocity",
            "velocity (m/s)",
            vec![(
                "velocity",
                VELOCITY_COLOR,
                &run.sig.t_s,
                &run.sig.velocity_m_s,
            )],
        ),
        (
            "force",
            "force",
            "force (N)",
            vec![("force", FORCE_COLOR, &run.sig.t_s, &run.sig.force_total_n)],
        ),
    ];
    if let Some(a) = &run.imu_angles {
        rows.push((
            "imu",
            "IMU angles",
            "angle (deg)",
            vec![
                ("knee", IMU_KNEE_COLOR, &a.t_s, &a.knee_deg),
                ("hip", IMU_HIP_COLOR, &a.t_s, &a.hip_deg),
            ],
        ));
    }
    if let Some(r) = results {
        if !r.thrust_n.is_empty() {
            rows.push((
                "thrust",
                "thrust",
                "thrust (N)",
                vec![("thrust", THRUST_COLOR, &r.thrust_t_s, &r.thrust_n)],
            ));
        }
        if !r.max_activity.is_empty() {
            rows.push((
                "activity",
                "activity",
                "activity (× max)",
                vec![(
                    "largest activity",
                    ACTIVITY_COLOR,
                    &r.activity_t_s,
                    &r.max_activity,
                )],
            ));
        }
    }
    rows
}

/// Tick labels short enough for `Y_AXIS_W` (at most 6 characters).
fn y_tick(mark: egui_plot::GridMark, _range: &std::ops::RangeInclusive<f64>) -> String {
    let v = mark.value;
    let step = mark.step_size.abs().max(1e-12);
    let decimals = (-step.log10().floor()).clamp(0.0, 3.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.len() <= 6 { s } else { format!("{v:.1e}") }
}

/// The one line above the rows: the mean window's figures, or how to get
/// them. Always one line high, so the plots never move when it changes.
fn window_line(ui: &mut egui::Ui, run: &RunData, st: &TraceState) {
    let text = match &st.stats {
        Some(s) => format!(
            "window {:.2}–{:.2} s ({:.2} s): velocity {} ± {} m/s · force {} ± {} N · {} peaks / {} troughs",
            run.since_start_s(s.from_s),
            run.since_start_s(s.to_s),
            s.to_s - s.from_s,
            figure(s.mean_velocity_m_s, 3),
            figure(s.sd_velocity_m_s, 3),
            figure(s.mean_force_n, 1),
            figure(s.sd_force_n, 1),
            s.peaks.len(),
            s.troughs.len()
        ),
        None if st.span_tool => "drag across a plot to choose the mean window".into(),
        None => "no mean window (turn on \"Mean window\" and drag across a plot)".into(),
    };
    ui.add(egui::Label::new(text).truncate());
}

/// Draws the run's rows (velocity, force, IMU angles, and the solver's
/// thrust and largest muscle activity when `results` are given) stacked
/// on one time axis from the run's start, in `height` points: a row
/// chooser and a "Reset view" button above them, each row at least
/// `ROW_MIN_H` high (scrolled when they do not fit).
pub fn show(
    ui: &mut egui::Ui,
    id: &str,
    run: &RunData,
    st: &mut TraceState,
    height: f32,
    results: Option<&ResultSeries>,
) {
    st.follow_run(run);
    let start = run.start_s();
    let (t0, t1) = run.t_range();
    let (x0, x1) = (0.0, t1 - t0);
    let view = st.view.unwrap_or((x0, x1));
    let group = ui.scope_id().with((id, "traces"));
    st.cursor_moved = false;
    let all = rows(run, results);
    let top = ui.cursor().top();
    ui.horizontal(|ui| {
        ui.label("rows:");
        for (rid, name, _, lines) in &all {
            let mut on = !st.hidden.contains(*rid);
            let mut text = egui::text::LayoutJob::default();
            for (k, (line_name, c, _, _)) in lines.iter().enumerate() {
                let style = egui::TextFormat {
                    color: *c,
                    ..Default::default()
                };
                text.append("— ", if k == 0 { 0.0 } else { 6.0 }, style);
                if lines.len() > 1 {
                    text.append(line_name, 0.0, egui::TextFormat::default());
                }
            }
            if lines.len() == 1 {
                text.append(name, 0.0, egui::TextFormat::default());
            }
            if ui
                .checkbox(&mut on, text)
                .on_hover_text(format!("show the {name} row"))
                .changed()
            {
                if on {
                    st.hidden.remove(*rid);
                } else {
                    st.hidden.insert(rid.to_string());
                }
            }
        }
        ui.separator();
        if ui
            .button("Reset view")
            .on_hover_text("the whole run (or double-click a plot)")
            .clicked()
        {
            st.reset_view = true;
        }
        ui.weak("double-click: whole run · ctrl+scroll: zoom time · shift+scroll: pan");
    });
    window_line(ui, run, st);
    let shown: Vec<Row> = all
        .into_iter()
        .filter(|r| !st.hidden.contains(r.0))
        .collect();
    let used = ui.cursor().top() - top;
    let height = (height - used).max(ROW_MIN_H);
    let n = shown.len().max(1) as f32;
    // The bottom row also carries the time axis (~28 points).
    let gap = ui.spacing().item_spacing.y;
    let row_h = ((height - 28.0) / n - gap).max(ROW_MIN_H);
    let reset = std::mem::take(&mut st.reset_view);
    let mut new_view = None;
    let mut drawn = Vec::new();
    let mut pressed: Option<(Drag, PlotTransform)> = None;
    let last = shown.len().saturating_sub(1);
    let cursor_x = st.cursor_s - start;
    let span = st.span.map(|(a, b)| (a - start, b - start));
    let peaks = st.stats.as_ref().map(|s| {
        let shift = |v: &Vec<[f64; 2]>| v.iter().map(|p| [p[0] - start, p[1]]).collect::<Vec<_>>();
        (shift(&s.peaks), shift(&s.troughs))
    });
    let span_tool = st.span_tool;
    egui::ScrollArea::vertical()
        .id_salt((id, "rows"))
        .max_height(height)
        // Drags belong to the plots (cursor, mean window).
        .scroll_source(egui::containers::scroll_area::ScrollSource {
            drag: egui::containers::scroll_area::DragScroll::Never,
            ..Default::default()
        })
        .auto_shrink([false, true])
        .show(ui, |ui| {
            for (k, (rid, _, unit, lines)) in shown.into_iter().enumerate() {
                let is_last = k == last;
                let mut plot = Plot::new((id, rid))
                    .height(if is_last { row_h + 28.0 } else { row_h })
                    .link_axis(group, [true, false])
                    .link_cursor(group, [true, false])
                    .allow_drag(false)
                    .allow_axis_zoom_drag(false)
                    .allow_boxed_zoom(false)
                    .allow_zoom([true, false])
                    .allow_scroll([true, false])
                    .allow_double_click_reset(true)
                    .include_x(x0)
                    .include_x(x1)
                    // The run fills the width: no time before its start.
                    .set_margin_fraction(egui::vec2(0.0, 0.05))
                    .y_axis_min_width(Y_AXIS_W)
                    .y_axis_formatter(y_tick)
                    .y_axis_label(unit)
                    .show_axes([is_last, true]);
                if is_last {
                    plot = plot.x_axis_label(TIME_AXIS);
                }
                let resp = plot.show(ui, |p| {
                    if reset {
                        p.set_auto_bounds(true);
                    }
                    for (name, color, t, y) in lines {
                        let pts: Vec<[f64; 2]> =
                            decimate(t, y, view.0 + start, view.1 + start, 1500)
                                .into_iter()
                                .map(|q| [q[0] - start, q[1]])
                                .collect();
                        p.line(
                            Line::new(name.to_string(), PlotPoints::from(pts))
                                .color(color)
                                .width(1.5),
                        );
                    }
                    if let Some((a, b)) = span {
                        p.span(
                            Span::new("mean window", a..=b)
                                .fill(egui::Color32::from_rgba_unmultiplied(250, 200, 40, 50)),
                        );
                    }
                    if k == 0
                        && let Some((pk, tr)) = &peaks
                    {
                        p.points(
                            Points::new("peaks", PlotPoints::from(pk.clone()))
                                .radius(3.5)
                                .color(egui::Color32::DARK_GREEN),
                        );
                        p.points(
                            Points::new("troughs", PlotPoints::from(tr.clone()))
                                .radius(3.5)
                                .color(egui::Color32::DARK_RED),
                        );
                    }
                    p.vline(
                        VLine::new("cursor", cursor_x)
                            .color(egui::Color32::from_rgb(200, 0, 120))
                            .width(2.0),
                    );
                    let b = p.plot_bounds();
                    (b.min()[0], b.max()[0])
                });
                let (v0, v1) = resp.inner;
                if k == 0 {
                    new_view = Some((v0, v1));
                }
                let tf = resp.transform;
                drawn.push(RowGeom {
                    id: rid.to_string(),
                    rect: *tf.frame(),
                    cursor_x: tf.position_from_point_x(cursor_x),
                });
                let r = &resp.response;
                if r.drag_started_by(egui::PointerButton::Primary)
                    || r.clicked_by(egui::PointerButton::Primary)
                {
                    let origin = ui
                        .input(|i| i.pointer.press_origin())
                        .or(r.interact_pointer_pos());
                    if let Some(o) = origin {
                        let x = (tf.value_from_position(o).x + start).clamp(t0, t1);
                        let d = if span_tool {
                            Drag::Span(x)
                        } else {
                            Drag::Cursor
                        };
                        pressed = Some((d, tf));
                    }
                }
            }
        });
    if let Some((d, tf)) = pressed {
        st.drag = Some(d);
        st.drag_transform = Some(tf);
    }
    follow_drag(ui, run, st);
    st.rows_drawn = drawn;
    st.view = new_view;
}

/// Follows the pointer while the button that started a drag is held, in
/// or out of the plot (its x through the row's transform), and ends the
/// drag on release: a mean window wider than 50 ms is handed to the
/// caller to save.
fn follow_drag(ui: &egui::Ui, run: &RunData, st: &mut TraceState) {
    let (Some(drag), Some(tf)) = (st.drag, st.drag_transform) else {
        return;
    };
    let (t0, t1) = run.t_range();
    let (down, pos) = ui.input(|i| (i.pointer.primary_down(), i.pointer.latest_pos()));
    if let Some(p) = pos {
        let x = (tf.value_from_position(p).x + run.start_s()).clamp(t0, t1);
        match drag {
            Drag::Cursor => {
                if st.cursor_s != x {
                    st.cursor_s = x;
                    st.cursor_moved = true;
                }
            }
            Drag::Span(a) => {
                if (x - a).abs() > 0.0 {
                    st.set_span(run, a, x);
                }
            }
        }
    }
    if !down {
        st.drag = None;
        st.drag_transform = None;
        if let (Drag::Span(_), Some((a, b))) = (drag, st.span)
            && b - a > 0.05
        {
            st.span_done = Some((a, b));
        }
    }
}

/// A figure in a grid, "–" when absent.
pub fn figure(v: Option<f64>, decimals: usize) -> String {
    v.map(|x| format!("{x:.decimals$}"))
        .unwrap_or_else(|| "–".into())
}

/// One grid row `label | mean ± sd unit`.
pub fn mean_sd_row(
    ui: &mut egui::Ui,
    label: &str,
    mean_sd: (Option<f64>, Option<f64>),
    decimals: usize,
    unit: &str,
) {
    ui.label(label);
    ui.label(format!(
        "{} ± {} {unit}",
        figure(mean_sd.0, decimals),
        figure(mean_sd.1, decimals)
    ));
    ui.end_row();
}

/// The mean window's figures in words (times from the run's start).
pub fn stats_grid(ui: &mut egui::Ui, run: &RunData, s: &SpanStats) {
    egui::Grid::new("span-stats").num_columns(2).show(ui, |ui| {
        ui.label("window (from the start)");
        ui.label(format!(
            "{:.2}–{:.2} s ({:.2} s)",
            run.since_start_s(s.from_s),
            run.since_start_s(s.to_s),
            s.to_s - s.from_s
        ));
        ui.end_row();
        mean_sd_row(
            ui,
            "velocity",
            (s.mean_velocity_m_s, s.sd_velocity_m_s),
            3,
            "m/s",
        );
        mean_sd_row(ui, "force", (s.mean_force_n, s.sd_force_n), 1, "N");
        ui.label("peaks / troughs");
        ui.label(format!("{} / {}", s.peaks.len(), s.troughs.len()));
        ui.end_row();
    });
}
