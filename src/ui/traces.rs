//! The velocity and force traces of a saved run, shared by the operator's
//! post-run view and the feedback screen: a vertical cursor at the shown
//! frame's time, and the mean-window tool (drag a span → mean and spread
//! of velocity and force, peaks and troughs; iDAQ's "Mean & Eggers").

use super::rundata::{RunData, decimate};
use super::solver::ResultSeries;
use crate::analysis::stats;
use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints, Points, Span, VLine};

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

#[derive(Debug, Clone, Default)]
pub struct TraceState {
    pub cursor_s: f64,
    /// The mean-window tool is on: drags select a span instead of moving
    /// the cursor.
    pub span_tool: bool,
    pub span: Option<(f64, f64)>,
    pub stats: Option<SpanStats>,
    drag_from: Option<f64>,
    /// Visible time range of the last frame (for decimation).
    view: Option<(f64, f64)>,
    /// A finished span the caller should save (to run.json).
    pub span_done: Option<(f64, f64)>,
    pub cursor_moved: bool,
}

impl TraceState {
    pub fn set_span(&mut self, run: &RunData, a: f64, b: f64) {
        self.span = Some((a.min(b), a.max(b)));
        self.stats = span_stats(run, a, b);
    }
}

/// A line: name, colour, times and values.
type Series<'a> = (&'a str, egui::Color32, &'a [f64], &'a [f64]);
/// A plot row: its id, axis label and lines.
type Row<'a> = (&'a str, &'a str, Vec<Series<'a>>);

/// Draws the velocity and force plots of `run`, linked in time, and the
/// solver's thrust and largest muscle activity when `results` are given.
pub fn show(
    ui: &mut egui::Ui,
    id: &str,
    run: &RunData,
    st: &mut TraceState,
    height: f32,
    results: Option<&ResultSeries>,
) {
    let (t0, t1) = run.t_range();
    let view = st.view.unwrap_or((t0, t1));
    let group = ui.scope_id().with((id, "traces"));
    let mut new_view = None;
    st.cursor_moved = false;
    let mut rows: Vec<Row> = vec![
        (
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
            "total force (N)",
            vec![("force", FORCE_COLOR, &run.sig.t_s, &run.sig.force_total_n)],
        ),
    ];
    if let Some(a) = &run.imu_angles {
        rows.push((
            "imu",
            "IMU joint angle (deg)",
            vec![
                ("knee (IMU)", IMU_KNEE_COLOR, &a.t_s, &a.knee_deg),
                ("hip (IMU)", IMU_HIP_COLOR, &a.t_s, &a.hip_deg),
            ],
        ));
    }
    if let Some(r) = results {
        if !r.thrust_n.is_empty() {
            rows.push((
                "thrust",
                "thrust (N)",
                vec![(
                    "thrust (Lighthill)",
                    THRUST_COLOR,
                    &r.thrust_t_s,
                    &r.thrust_n,
                )],
            ));
        }
        if !r.max_activity.is_empty() {
            rows.push((
                "activity",
                "largest muscle activity",
                vec![(
                    "largest activity",
                    ACTIVITY_COLOR,
                    &r.activity_t_s,
                    &r.max_activity,
                )],
            ));
        }
    }
    let h = (height / rows.len() as f32 - 4.0).max(70.0);
    for (k, (label, unit, lines)) in rows.into_iter().enumerate() {
        let resp = Plot::new((id, label))
            .height(h)
            .link_axis(group, [true, false])
            .link_cursor(group, [true, false])
            .allow_drag(false)
            .allow_zoom([true, false])
            .allow_scroll([true, false])
            .allow_boxed_zoom(false)
            .include_x(t0)
            .include_x(t1)
            .x_axis_label("time (s)")
            .y_axis_label(unit)
            .legend(Legend::default())
            .show(ui, |p| {
                for (name, color, t, y) in lines {
                    let pts = decimate(t, y, view.0, view.1, 1500);
                    p.line(
                        Line::new(name.to_string(), PlotPoints::from(pts))
                            .color(color)
                            .width(1.5),
                    );
                }
                if let Some((a, b)) = st.span {
                    p.span(
                        Span::new("mean window", a..=b)
                            .fill(egui::Color32::from_rgba_unmultiplied(250, 200, 40, 50)),
                    );
                }
                if k == 0
                    && let Some(s) = &st.stats
                {
                    p.points(
                        Points::new("peaks", PlotPoints::from(s.peaks.clone()))
                            .radius(3.5)
                            .color(egui::Color32::DARK_GREEN),
                    );
                    p.points(
                        Points::new("troughs", PlotPoints::from(s.troughs.clone()))
                            .radius(3.5)
                            .color(egui::Color32::DARK_RED),
                    );
                }
                p.vline(
                    VLine::new("cursor", st.cursor_s)
                        .color(egui::Color32::from_rgb(200, 0, 120))
                        .width(2.0),
                );
                let b = p.plot_bounds();
                (p.pointer_coordinate(), b.min()[0], b.max()[0])
            });
        let (pointer, x0, x1) = resp.inner;
        if k == 0 {
            new_view = Some((x0, x1));
        }
        let r = &resp.response;
        let x = pointer.map(|p| p.x.clamp(t0, t1));
        if st.span_tool {
            if r.drag_started()
                && let Some(x) = x
            {
                st.drag_from = Some(x);
            }
            if r.dragged()
                && let (Some(a), Some(x)) = (st.drag_from, x)
            {
                st.set_span(run, a, x);
            }
            if r.drag_stopped()
                && let Some((a, b)) = st.span
            {
                st.drag_from = None;
                if b - a > 0.05 {
                    st.span_done = Some((a, b));
                }
            }
        } else if (r.clicked() || r.dragged())
            && let Some(x) = x
        {
            st.cursor_s = x;
            st.cursor_moved = true;
        }
    }
    st.view = new_view;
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

/// The mean window's figures in words.
pub fn stats_grid(ui: &mut egui::Ui, s: &SpanStats) {
    egui::Grid::new("span-stats").num_columns(2).show(ui, |ui| {
        ui.label("window");
        ui.label(format!(
            "{:.2}–{:.2} s ({:.2} s)",
            s.from_s,
            s.to_s,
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
