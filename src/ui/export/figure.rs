//! The feedback screen as a printable figure, drawn with plotters and an
//! embedded font (no font lookup): the video frame at the cursor, the
//! headline results with their verdicts, the kick table, and every row the
//! screen shows (velocity, force, IMU angles, thrust, activity) stacked on
//! one time axis from the run's start. Traces are clipped to their axes
//! in data coordinates and drawn segment by segment: plotters joins a wide
//! polyline with unbounded mitres, which shot the force trace's spikes
//! across the other rows.

use super::super::rundata::{RunData, decimate};
use super::super::solver::ResultSeries;
use super::super::traces;
use crate::run::results::Figure;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// A4's proportions (√2), so the PDF page holds the figure whole.
pub const PNG_WIDTH: u32 = 2400;
pub const PNG_HEIGHT: u32 = 1697;
use crate::plot_font::FONT;
/// Points per trace in the figure.
const POINTS: usize = 1600;
/// The y-axis label area of every row: one x origin for the stack.
const Y_AREA: u32 = 150;

/// One line of a row: name, colour, (time from the run's start, value).
#[derive(Debug, Clone)]
pub struct FigLine {
    pub name: String,
    pub rgb: [u8; 3],
    pub pts: Vec<(f64, f64)>,
}

/// One plot row: its axis label (with the unit) and lines.
#[derive(Debug, Clone)]
pub struct FigRow {
    pub label: String,
    pub lines: Vec<FigLine>,
}

/// What the figure shows: a snapshot of the feedback screen. Times are
/// from the run's start (`RunData::since_start_s`).
#[derive(Debug, Clone)]
pub struct FeedbackFigure {
    pub run_id: String,
    pub subtitle: String,
    pub rows: Vec<FigRow>,
    /// The time axis: 0 to the run's duration.
    pub t_end_s: f64,
    pub cursor_s: f64,
    pub span: Option<(f64, f64)>,
    pub video: Option<PathBuf>,
    pub frame: Option<usize>,
    pub frame_t: Option<f64>,
    pub headline: String,
    /// The solver's verdict line ("not solved" without results).
    pub solver_line: String,
    pub verdict: Option<crate::model::quality::Verdict>,
    /// The headline figures: label, value with unit (no number for an
    /// invalid figure), verdict.
    pub results: Vec<(String, String, crate::model::quality::Verdict)>,
    /// The kick table: #, start (s from the run's start), duration (s),
    /// rate (Hz), mean v (m/s), swing (m/s).
    pub kicks: Vec<[String; 6]>,
    /// The run's start on the session clock (printed with the time axis).
    pub start_session_s: f64,
}

fn rgb(c: eframe::egui::Color32) -> [u8; 3] {
    [c.r(), c.g(), c.b()]
}

fn line(name: &str, c: eframe::egui::Color32, run: &RunData, t: &[f64], y: &[f64]) -> FigLine {
    let (a, b) = (t.first().copied(), t.last().copied());
    let pts = match (a, b) {
        (Some(a), Some(b)) => decimate(t, y, a, b, POINTS),
        _ => Vec::new(),
    };
    FigLine {
        name: name.into(),
        rgb: rgb(c),
        pts: pts
            .into_iter()
            .map(|p| (run.since_start_s(p[0]), p[1]))
            .collect(),
    }
}

impl FeedbackFigure {
    /// The figure of `run` at `cursor_s` with the mean window `span`
    /// (both on the session clock, as the screens keep them).
    pub fn of(run: &RunData, cursor_s: f64, span: Option<(f64, f64)>) -> Self {
        let frame = super::super::rundata::nearest_frame(&run.frame_t, cursor_s);
        let s = &run.meta.summary;
        let f = |v: Option<f64>, d: usize| traces::figure(v, d);
        let mut headline = format!(
            "mean velocity {} ± {} m/s · distance {} m",
            f(s.mean_velocity_m_s, 3),
            f(s.sd_velocity_m_s, 3),
            f(s.distance_m, 2),
        );
        if let Some((a, b)) = span
            && let Some(st) = traces::span_stats(run, a, b)
        {
            headline.push_str(&format!(
                " · window {:.2}–{:.2} s: {} ± {} m/s",
                run.since_start_s(a),
                run.since_start_s(b),
                f(st.mean_velocity_m_s, 3),
                f(st.sd_velocity_m_s, 3)
            ));
        }
        let sig = &run.sig;
        let mut rows = vec![
            FigRow {
                label: "velocity (m/s)".into(),
                lines: vec![line(
                    "velocity",
                    traces::VELOCITY_COLOR,
                    run,
                    &sig.t_s,
                    &sig.velocity_m_s,
                )],
            },
            FigRow {
                label: "total force (N)".into(),
                lines: vec![line(
                    "force",
                    traces::FORCE_COLOR,
                    run,
                    &sig.t_s,
                    &sig.force_total_n,
                )],
            },
        ];
        if let Some(a) = &run.imu_angles {
            rows.push(FigRow {
                label: "IMU angle (deg)".into(),
                lines: vec![
                    line("knee", traces::IMU_KNEE_COLOR, run, &a.t_s, &a.knee_deg),
                    line("hip", traces::IMU_HIP_COLOR, run, &a.t_s, &a.hip_deg),
                ],
            });
        }
        let (results, solver_line) = match &run.results {
            None => (Vec::new(), "not solved".to_string()),
            Some(r) => (
                Figure::HEADLINE
                    .iter()
                    .map(|&fig| {
                        let (text, v, _) = super::super::verdict::figure_text(r, fig);
                        (fig.label().to_string(), text, v)
                    })
                    .collect(),
                match &r.uncertainty {
                    // What the ± are: the SD over the stated repetitions.
                    Some(u) => format!(
                        "{} · ± SD over N={} perturbed solves",
                        super::super::verdict::line(r),
                        u.solved
                    ),
                    None => super::super::verdict::line(r),
                },
            ),
        };
        let kicks = run
            .kicks
            .iter()
            .enumerate()
            .map(|(i, k)| {
                [
                    format!("{}", i + 1),
                    format!("{:.2}", run.since_start_s(k.start_s)),
                    format!("{:.3}", k.duration_s),
                    format!("{:.2}", k.rate_hz),
                    format!("{:.3}", k.mean_velocity_m_s),
                    format!("{:.3}", k.swing_m_s),
                ]
            })
            .collect();
        let (t0, t1) = run.t_range();
        Self {
            run_id: run.meta.run_id.clone(),
            subtitle: format!(
                "athlete {} · {} · {}",
                run.meta.athlete_id,
                run.meta.description,
                if run.meta.sync.verified {
                    format!("video synced by LED ({:+.1} ms)", run.sync_offset_s * 1e3)
                } else {
                    run.meta.sync.reason.clone()
                }
            ),
            rows,
            t_end_s: (t1 - t0).max(1e-3),
            cursor_s: run.since_start_s(cursor_s),
            span: span.map(|(a, b)| (run.since_start_s(a), run.since_start_s(b))),
            video: run.video.clone(),
            frame,
            frame_t: frame.and_then(|i| run.frame_t.get(i).map(|&t| run.since_start_s(t))),
            headline,
            solver_line,
            verdict: run.results.as_ref().map(|r| r.verdict()),
            results,
            kicks,
            start_session_s: t0,
        }
    }

    /// Adds the solver's thrust and largest-activity rows (as the
    /// feedback screen shows them: after the IMU row).
    pub fn with_series(mut self, run: &RunData, series: Option<&ResultSeries>) -> Self {
        let Some(r) = series else { return self };
        if !r.thrust_n.is_empty() {
            self.rows.push(FigRow {
                label: "thrust (N)".into(),
                lines: vec![line(
                    "thrust (Lighthill)",
                    traces::THRUST_COLOR,
                    run,
                    &r.thrust_t_s,
                    &r.thrust_n,
                )],
            });
        }
        if !r.max_activity.is_empty() {
            self.rows.push(FigRow {
                label: "activity (× max)".into(),
                lines: vec![line(
                    "largest activity",
                    traces::ACTIVITY_COLOR,
                    run,
                    &r.activity_t_s,
                    &r.max_activity,
                )],
            });
        }
        self
    }

    /// Writes `<run>_feedback.png`, `.svg` and `_report.pdf` into `out`.
    pub fn export(&self, out: &Path) -> Result<Vec<PathBuf>, String> {
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        let frame = match (&self.video, self.frame) {
            (Some(p), Some(i)) => super::super::rundata::FrameCache::decoded_now(p, i),
            _ => None,
        };
        let png = out.join(format!("{}_feedback.png", self.run_id));
        let svg = out.join(format!("{}_feedback.svg", self.run_id));
        let pdf = out.join(format!("{}_report.pdf", self.run_id));
        {
            let root = BitMapBackend::new(&png, (PNG_WIDTH, PNG_HEIGHT)).into_drawing_area();
            self.draw(&root, frame.as_ref())
                .map_err(|e| format!("PNG: {e}"))?;
            root.present().map_err(|e| format!("PNG: {e}"))?;
        }
        {
            let root = SVGBackend::new(&svg, (PNG_WIDTH, PNG_HEIGHT)).into_drawing_area();
            self.draw(&root, frame.as_ref())
                .map_err(|e| format!("SVG: {e}"))?;
            root.present().map_err(|e| format!("SVG: {e}"))?;
        }
        let image = self.raster(frame.as_ref())?;
        let footer = format!(
            "exported {} - times in seconds from the run's start (its first DAQ sample)",
            chrono::Utc::now().format("%Y-%m-%d %H:%M UTC")
        );
        let bytes = super::pdf::one_page(&image, &self.run_id, &footer)?;
        std::fs::write(&pdf, bytes).map_err(|e| format!("{}: {e}", pdf.display()))?;
        Ok(vec![png, svg, pdf])
    }

    /// The figure as an RGB image (PNG_WIDTH × PNG_HEIGHT).
    pub fn raster(
        &self,
        frame: Option<&crate::protocol::image::RgbImage>,
    ) -> Result<crate::protocol::image::RgbImage, String> {
        let (w, h) = (PNG_WIDTH as usize, PNG_HEIGHT as usize);
        let mut img = crate::protocol::image::RgbImage::new(w, h);
        {
            let root = BitMapBackend::with_buffer(&mut img.data, (PNG_WIDTH, PNG_HEIGHT))
                .into_drawing_area();
            self.draw(&root, frame)?;
            root.present().map_err(|e| e.to_string())?;
        }
        Ok(img)
    }

    pub fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        frame: Option<&crate::protocol::image::RgbImage>,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        crate::plot_font::register();
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (w, _) = root.dim_in_pixel();
        let grey = RGBColor(60, 60, 60);
        let (title, body) = root.split_vertically(170);
        title
            .draw(&Text::new(
                self.run_id.clone(),
                (30, 14),
                (FONT, 52).into_font().color(&BLACK),
            ))
            .map_err(e)?;
        for (k, text) in [&self.subtitle, &self.headline].into_iter().enumerate() {
            title
                .draw(&Text::new(
                    text.clone(),
                    (30, 78 + 42 * k as i32),
                    (FONT, 30).into_font().color(&grey),
                ))
                .map_err(e)?;
        }
        let left_w = (w as f64 * 0.36) as u32;
        let (left, right) = body.split_horizontally(left_w);
        let y = self.draw_left(&left, frame).map_err(e)?;
        let _ = y;
        self.draw_rows(&right).map_err(e)?;
        Ok(())
    }

    /// The video frame, the results and the kick table; returns the y
    /// below what was drawn.
    fn draw_left<DB: DrawingBackend>(
        &self,
        left: &DrawingArea<DB, Shift>,
        frame: Option<&crate::protocol::image::RgbImage>,
    ) -> Result<i32, DrawingAreaErrorKind<DB::ErrorType>> {
        let (lw, lh) = left.dim_in_pixel();
        let small = (FONT, 26).into_font();
        let mut y = 10i32;
        if let Some(img) = frame {
            let tw = lw.saturating_sub(40).max(1);
            let th = ((tw as f64 * img.height as f64 / img.width.max(1) as f64) as u32)
                .min(lh / 2)
                .max(1);
            let tw = (th as f64 * img.width as f64 / img.height.max(1) as f64) as u32;
            let buf = scale(img, tw as usize, th as usize);
            if let Some(el) = BitMapElement::with_owned_buffer((20, y), (tw, th), buf) {
                left.draw(&el)?;
            }
            y += th as i32 + 10;
            left.draw(&Text::new(
                format!(
                    "frame {} at {:.3} s (cursor {:.3} s from the start)",
                    self.frame.unwrap_or(0),
                    self.frame_t.unwrap_or(f64::NAN),
                    self.cursor_s
                ),
                (20, y),
                small.clone(),
            ))?;
        } else {
            left.draw(&Text::new("no video", (20, y), small.clone()))?;
        }
        y += 50;
        let bold = (FONT, 30).into_font().color(&BLACK);
        left.draw(&Text::new("Results", (20, y), bold.clone()))?;
        y += 40;
        let vcol = |v: crate::model::quality::Verdict| {
            let c = super::super::verdict::color(v);
            RGBColor(c.r(), c.g(), c.b())
        };
        let verdict_c = self.verdict.map_or(RGBColor(60, 60, 60), vcol);
        left.draw(&Text::new(
            self.solver_line.clone(),
            (20, y),
            small.clone().color(&verdict_c),
        ))?;
        y += 36;
        for (label, value, v) in &self.results {
            left.draw(&Text::new(label.clone(), (20, y), small.clone()))?;
            left.draw(&Text::new(
                format!("{value}  {}", v.as_str()),
                (20 + (lw as i32) * 11 / 20, y),
                small.clone().color(&vcol(*v)),
            ))?;
            y += 32;
        }
        y += 24;
        left.draw(&Text::new(
            format!("Kicks ({})", self.kicks.len()),
            (20, y),
            bold,
        ))?;
        y += 40;
        let cols = [
            "#",
            "start (s)",
            "duration (s)",
            "rate (Hz)",
            "mean v (m/s)",
            "swing (m/s)",
        ];
        let col_x = |c: usize| 20 + [0, 50, 170, 320, 440, 600][c] * lw as i32 / 820;
        let head = (FONT, 24).into_font().color(&BLACK);
        for (c, h) in cols.iter().enumerate() {
            left.draw(&Text::new(h.to_string(), (col_x(c), y), head.clone()))?;
        }
        y += 32;
        let row_h = 28;
        let room = ((lh as i32 - y - 40) / row_h).max(0) as usize;
        let shown = if self.kicks.len() > room {
            room.saturating_sub(1)
        } else {
            self.kicks.len()
        };
        let cell = (FONT, 22).into_font();
        for k in &self.kicks[..shown] {
            for (c, v) in k.iter().enumerate() {
                left.draw(&Text::new(v.clone(), (col_x(c), y), cell.clone()))?;
            }
            y += row_h;
        }
        if shown < self.kicks.len() {
            left.draw(&Text::new(
                format!(
                    "… and {} more kicks (the feedback screen lists all)",
                    self.kicks.len() - shown
                ),
                (20, y),
                cell,
            ))?;
            y += row_h;
        }
        Ok(y)
    }

    /// The stacked rows: one time axis (from the run's start), the same
    /// y-label width on every row so the rows' x origins align.
    fn draw_rows<DB: DrawingBackend>(
        &self,
        right: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let n = self.rows.len().max(1);
        let (_, rh) = right.dim_in_pixel();
        // The bottom row carries the time axis's name.
        let bottom_extra = 40u32;
        let each = (rh.saturating_sub(bottom_extra)) / n as u32;
        let mut rest = right.clone();
        for (k, row) in self.rows.iter().enumerate() {
            let last = k + 1 == n;
            let (area, below) = if last {
                (rest.clone(), rest.clone())
            } else {
                rest.split_vertically(each)
            };
            rest = below;
            self.draw_row(&area, row, last)?;
        }
        Ok(())
    }

    fn draw_row<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        row: &FigRow,
        last: bool,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (t0, t1) = (0.0, self.t_end_s);
        let ys = row
            .lines
            .iter()
            .flat_map(|l| l.pts.iter().map(|p| p.1))
            .filter(|y| y.is_finite());
        let lo = ys.clone().fold(f64::INFINITY, f64::min);
        let hi = ys.fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            let pad = 0.06 * (hi - lo);
            (lo - pad, hi + pad)
        } else if lo.is_finite() {
            (lo - 1.0, lo + 1.0)
        } else {
            (-1.0, 1.0)
        };
        let mut chart = ChartBuilder::on(area)
            .margin_top(12)
            .margin_right(30)
            .margin_left(10)
            .margin_bottom(4)
            .x_label_area_size(if last { 90 } else { 44 })
            .y_label_area_size(Y_AREA)
            .build_cartesian_2d(t0..t1, lo..hi)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(row.label.as_str())
            .label_style((FONT, 26))
            .axis_desc_style((FONT, 28))
            .y_labels(5)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(220, 220, 220));
        if last {
            mesh.x_desc(format!(
                "time (s) from the run's start (session clock {:.3} s)",
                self.start_session_s
            ));
        }
        mesh.draw()?;
        if let Some((a, b)) = self.span {
            let (a, b) = (a.clamp(t0, t1), b.clamp(t0, t1));
            chart.draw_series(std::iter::once(Rectangle::new(
                [(a, lo), (b, hi)],
                RGBColor(250, 200, 40).mix(0.25).filled(),
            )))?;
        }
        let rect = (t0, t1, lo, hi);
        for l in &row.lines {
            let c = RGBColor(l.rgb[0], l.rgb[1], l.rgb[2]);
            let segs = clip_polyline(&l.pts, rect);
            chart.draw_series(
                segs.into_iter()
                    .map(|s| PathElement::new(vec![s.0, s.1], c.stroke_width(3))),
            )?;
        }
        if row.lines.len() > 1 {
            // A key above the data, outside the plotting area.
            let mut x = (Y_AREA + 30) as i32;
            for l in &row.lines {
                let c = RGBColor(l.rgb[0], l.rgb[1], l.rgb[2]);
                area.draw(&Rectangle::new([(x, 2), (x + 30, 10)], c.filled()))?;
                area.draw(&Text::new(
                    l.name.clone(),
                    (x + 38, -6),
                    (FONT, 22).into_font(),
                ))?;
                x += 60 + 12 * l.name.len() as i32;
            }
        }
        if (t0..=t1).contains(&self.cursor_s) {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(self.cursor_s, lo), (self.cursor_s, hi)],
                RGBColor(200, 0, 120).stroke_width(3),
            )))?;
        }
        // The axes' box, over the traces' edges.
        let plot = chart.plotting_area().strip_coord_spec();
        let (pw, ph) = plot.dim_in_pixel();
        plot.draw(&Rectangle::new(
            [(0, 0), (pw as i32 - 1, ph as i32 - 1)],
            BLACK.stroke_width(1),
        ))?;
        Ok(())
    }
}

/// The segments of a polyline inside `(x0, x1, y0, y1)`, clipped at its
/// edges (Liang–Barsky); non-finite points break the line.
pub fn clip_polyline(pts: &[(f64, f64)], r: (f64, f64, f64, f64)) -> Vec<((f64, f64), (f64, f64))> {
    let mut out = Vec::with_capacity(pts.len());
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
            continue;
        }
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut u0, mut u1) = (0.0f64, 1.0f64);
        let mut keep = true;
        for (p, q) in [
            (-dx, a.0 - r.0),
            (dx, r.1 - a.0),
            (-dy, a.1 - r.2),
            (dy, r.3 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    keep = false;
                    break;
                }
            } else {
                let u = q / p;
                if p < 0.0 {
                    u0 = u0.max(u);
                } else {
                    u1 = u1.min(u);
                }
            }
        }
        if keep && u0 <= u1 {
            out.push((
                (a.0 + u0 * dx, a.1 + u0 * dy),
                (a.0 + u1 * dx, a.1 + u1 * dy),
            ));
        }
    }
    out
}

/// Nearest-neighbour scaling of an RGB image into a `w`×`h` RGB buffer.
fn scale(img: &crate::protocol::image::RgbImage, w: usize, h: usize) -> Vec<u8> {
    let mut out = vec![0u8; w * h * 3];
    for y in 0..h {
        let sy = (y * img.height / h.max(1)).min(img.height.saturating_sub(1));
        for x in 0..w {
            let sx = (x * img.width / w.max(1)).min(img.width.saturating_sub(1));
            let s = (sy * img.width + sx) * 3;
            let d = (y * w + x) * 3;
            out[d..d + 3].copy_from_slice(&img.data[s..s + 3]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::clip_polyline;

    #[test]
    fn clipping_keeps_segments_inside_the_rectangle() {
        let pts = [
            (0.0, 0.0),
            (1.0, 10.0),
            (2.0, 0.5),
            (3.0, -10.0),
            (4.0, 0.2),
        ];
        let segs = clip_polyline(&pts, (0.0, 4.0, -1.0, 1.0));
        assert!(!segs.is_empty());
        for (a, b) in segs {
            for p in [a, b] {
                assert!((-1.0 - 1e-12..=1.0 + 1e-12).contains(&p.1), "{p:?}");
            }
        }
        // A segment wholly outside is dropped.
        assert!(clip_polyline(&[(0.0, 5.0), (1.0, 6.0)], (0.0, 1.0, -1.0, 1.0)).is_empty());
    }
}
