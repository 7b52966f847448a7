//! Exports: the feedback screen as a high-resolution PNG (2400 px wide) and
//! as SVG, drawn with plotters and an embedded font (no font lookup); run
//! data as CSV; the database as a spreadsheet; the run's video clip.
//! Everything here runs on a job thread.

use super::browser::RunEntry;
use super::rundata::{RunData, decimate};
use crate::model::quality::Verdict;
use crate::run::layout::SIGNALS_FILE;
use crate::run::results::{Figure, Results};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

pub const PNG_WIDTH: u32 = 2400;
pub const PNG_HEIGHT: u32 = 1350;
const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            FONT,
            plotters::style::FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// What the figure shows: a snapshot of the feedback screen.
#[derive(Debug, Clone)]
pub struct FeedbackFigure {
    pub run_id: String,
    pub subtitle: String,
    pub t: Vec<f64>,
    pub v: Vec<f64>,
    pub f: Vec<f64>,
    pub cursor_s: f64,
    pub span: Option<(f64, f64)>,
    pub video: Option<PathBuf>,
    pub frame: Option<usize>,
    pub frame_t: Option<f64>,
    pub headline: String,
    /// The solver's figures and verdict (no numbers for an invalid result).
    pub solver_line: String,
}

impl FeedbackFigure {
    pub fn of(run: &RunData, cursor_s: f64, span: Option<(f64, f64)>) -> Self {
        let (a, b) = run.t_range();
        let v = decimate(&run.sig.t_s, &run.sig.velocity_m_s, a, b, 1600);
        let f = decimate(&run.sig.t_s, &run.sig.force_total_n, a, b, 1600);
        let frame = super::rundata::nearest_frame(&run.frame_t, cursor_s);
        let s = &run.meta.summary;
        let mut headline = format!(
            "mean velocity {} ± {} m/s · distance {} m",
            s.mean_velocity_m_s
                .map(|x| format!("{x:.3}"))
                .unwrap_or("–".into()),
            s.sd_velocity_m_s
                .map(|x| format!("{x:.3}"))
                .unwrap_or("–".into()),
            s.distance_m
                .map(|x| format!("{x:.2}"))
                .unwrap_or("–".into()),
        );
        if let Some((a, b)) = span
            && let Some(st) = super::traces::span_stats(run, a, b)
        {
            headline.push_str(&format!(
                " · window {a:.2}–{b:.2} s: {:.3} ± {:.3} m/s",
                st.mean_velocity_m_s.unwrap_or(f64::NAN),
                st.sd_velocity_m_s.unwrap_or(f64::NAN)
            ));
        }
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
            t: v.iter().map(|p| p[0]).collect(),
            v: v.iter().map(|p| p[1]).collect(),
            f: f.iter().map(|p| p[1]).collect(),
            cursor_s,
            span,
            video: run.video.clone(),
            frame,
            frame_t: frame.and_then(|i| run.frame_t.get(i).copied()),
            headline,
            solver_line: match &run.results {
                None => "not solved".into(),
                Some(r) => {
                    let mut parts: Vec<String> = [
                        Figure::MeanThrust,
                        Figure::PropulsiveEfficiency,
                        Figure::Strouhal,
                    ]
                    .iter()
                    .map(|&f| format!("{} {}", f.label(), super::verdict::figure_text(r, f).0))
                    .collect();
                    parts.push(super::verdict::line(r));
                    parts.join(" · ")
                }
            },
        }
    }

    /// Writes `<run>_feedback.png` and `.svg` into `out`.
    pub fn export(&self, out: &Path) -> Result<Vec<PathBuf>, String> {
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        let frame = match (&self.video, self.frame) {
            (Some(p), Some(i)) => super::rundata::FrameCache::decoded_now(p, i),
            _ => None,
        };
        let png = out.join(format!("{}_feedback.png", self.run_id));
        let svg = out.join(format!("{}_feedback.svg", self.run_id));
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
        Ok(vec![png, svg])
    }

    pub fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        frame: Option<&crate::protocol::image::RgbImage>,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        register_font();
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (w, h) = root.dim_in_pixel();
        let (title, body) = root.split_vertically(170);
        title
            .draw(&Text::new(
                self.run_id.clone(),
                (30, 14),
                (FONT, 52).into_font().color(&BLACK),
            ))
            .map_err(e)?;
        title
            .draw(&Text::new(
                format!("{} · {}", self.subtitle, self.headline),
                (30, 78),
                (FONT, 30).into_font().color(&RGBColor(60, 60, 60)),
            ))
            .map_err(e)?;
        title
            .draw(&Text::new(
                self.solver_line.clone(),
                (30, 120),
                (FONT, 30).into_font().color(&RGBColor(60, 60, 60)),
            ))
            .map_err(e)?;
        let video_w = (w as f64 * 0.4) as u32;
        let (left, right) = body.split_horizontally(video_w);
        // The video frame at the cursor, scaled to the panel.
        if let Some(img) = frame {
            let tw = video_w - 40;
            let th = (tw as f64 * img.height as f64 / img.width as f64) as u32;
            let buf = scale(img, tw as usize, th as usize);
            if let Some(el) = BitMapElement::with_owned_buffer((20, 20), (tw, th), buf) {
                left.draw(&el).map_err(e)?;
            }
            left.draw(&Text::new(
                format!(
                    "frame {} at {:.3} s (cursor {:.3} s)",
                    self.frame.unwrap_or(0),
                    self.frame_t.unwrap_or(f64::NAN),
                    self.cursor_s
                ),
                (20, 40 + th as i32),
                (FONT, 30).into_font(),
            ))
            .map_err(e)?;
        } else {
            left.draw(&Text::new("no video", (20, 40), (FONT, 30).into_font()))
                .map_err(e)?;
        }
        let _ = h;
        let (top, bottom) = right.split_vertically((right.dim_in_pixel().1) / 2);
        let (t0, t1) = (
            self.t.first().copied().unwrap_or(0.0),
            self.t
                .last()
                .copied()
                .unwrap_or(1.0)
                .max(self.t.first().copied().unwrap_or(0.0) + 1e-3),
        );
        for (area, y, label, color) in [
            (&top, &self.v, "velocity (m/s)", RGBColor(30, 110, 220)),
            (&bottom, &self.f, "total force (N)", RGBColor(220, 90, 30)),
        ] {
            let finite = y.iter().copied().filter(|x| x.is_finite());
            let lo = finite.clone().fold(f64::INFINITY, f64::min);
            let hi = finite.fold(f64::NEG_INFINITY, f64::max);
            let (lo, hi) = if lo.is_finite() && hi > lo {
                let pad = 0.08 * (hi - lo);
                (lo - pad, hi + pad)
            } else {
                (-1.0, 1.0)
            };
            let mut chart = ChartBuilder::on(area)
                .margin(24)
                .x_label_area_size(80)
                .y_label_area_size(120)
                .build_cartesian_2d(t0..t1, lo..hi)
                .map_err(e)?;
            chart
                .configure_mesh()
                .x_desc("time (s)")
                .y_desc(label)
                .label_style((FONT, 28))
                .axis_desc_style((FONT, 32))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(e)?;
            if let Some((a, b)) = self.span {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(a, lo), (b, hi)],
                        RGBColor(250, 200, 40).mix(0.25).filled(),
                    )))
                    .map_err(e)?;
            }
            chart
                .draw_series(LineSeries::new(
                    self.t
                        .iter()
                        .zip(y.iter())
                        .filter(|p| p.1.is_finite())
                        .map(|(a, b)| (*a, *b)),
                    color.stroke_width(3),
                ))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(self.cursor_s, lo), (self.cursor_s, hi)],
                    RGBColor(200, 0, 120).stroke_width(3),
                )))
                .map_err(e)?;
        }
        Ok(())
    }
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

/// Copies the run's signals as `<run>_signals.csv`; where the run was
/// solved, also `<run>_results.csv` with the headline figures and the
/// verdict (an invalid result's values left empty).
pub fn run_csv(dir: &Path, run_id: &str, out: &Path) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let to = out.join(format!("{run_id}_signals.csv"));
    std::fs::copy(dir.join(SIGNALS_FILE), &to).map_err(|e| format!("{}: {e}", to.display()))?;
    let mut files = vec![to];
    if let Some(r) = super::rundata::read_results(dir) {
        let p = out.join(format!("{run_id}_results.csv"));
        std::fs::write(&p, results_csv(&r)).map_err(|e| format!("{}: {e}", p.display()))?;
        files.push(p);
    }
    Ok(files)
}

/// The headline figures as CSV: figure, value (SI; empty when the result
/// is invalid), verdict, reason.
pub fn results_csv(r: &Results) -> String {
    let q = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut s = String::from("figure,value,verdict,reason\n");
    for f in Figure::HEADLINE {
        let v = r.quality.verdict_of(f);
        s.push_str(&format!(
            "{},{},{},{}\n",
            q(f.column()),
            r.trusted(f).map(|x| x.to_string()).unwrap_or_default(),
            v.as_str(),
            q(&if v == Verdict::Valid {
                String::new()
            } else {
                r.quality.reason_of(f)
            })
        ));
    }
    s
}

/// Copies the run's video (Motion-JPEG AVI) as `<run>.avi`.
/// The clip from in to out (times from the run's start) with the velocity
/// and cursor burned in (`video::clip`), as AVI, and MP4 through ffmpeg
/// when `mp4`.
pub fn video_clip(
    dir: &Path,
    run_id: &str,
    out: &Path,
    spec: crate::video::clip::ClipSpec,
    mp4: bool,
) -> Result<Vec<PathBuf>, String> {
    let (clip, mp4) =
        crate::video::clip::export(dir, run_id, out, &spec, mp4).map_err(|e| e.to_string())?;
    Ok([Some(clip.avi), mp4].into_iter().flatten().collect())
}

pub const XLSX_COLUMNS: [&str; 34] = [
    "session",
    "run",
    "athlete",
    "description",
    "comments",
    "created",
    "status",
    "duration (s)",
    "tow speed (m/s)",
    "mean velocity (m/s)",
    "SD velocity (m/s)",
    "min velocity (m/s)",
    "max velocity (m/s)",
    "distance (m)",
    "mean force (N)",
    "SD force (N)",
    "sync verified",
    "sync offset (ms)",
    "calibration",
    "window from (s)",
    "window to (s)",
    "window mean velocity (m/s)",
    "mean thrust (N)",
    "peak thrust (N)",
    "useful work W_O (J)",
    "muscle work W_M (J)",
    "propulsive efficiency",
    "Strouhal number",
    "kick frequency (Hz)",
    "kick amplitude (m)",
    "mean largest activity",
    "cost per metre C_S (J/m)",
    "result verdict",
    "result reason",
];

/// The database as a spreadsheet: one row per run, headline figures.
pub fn database_xlsx(entries: &[RunEntry], path: &Path) -> Result<(), String> {
    use rust_xlsxwriter::{Format, Workbook};
    let e = |x: rust_xlsxwriter::XlsxError| x.to_string();
    let mut wb = Workbook::new();
    let ws = wb.add_worksheet();
    ws.set_name("runs").map_err(e)?;
    let bold = Format::new().set_bold();
    for (c, h) in XLSX_COLUMNS.iter().enumerate() {
        ws.write_string_with_format(0, c as u16, *h, &bold)
            .map_err(e)?;
    }
    for (i, en) in entries.iter().enumerate() {
        let r = (i + 1) as u32;
        let m = &en.meta;
        let s = &m.summary;
        let text = [
            en.session.clone(),
            m.run_id.clone(),
            m.athlete_id.clone(),
            m.description.clone(),
            m.comments.clone(),
            m.created_wall.clone(),
            format!("{:?}", m.status).to_lowercase(),
        ];
        for (c, t) in text.iter().enumerate() {
            ws.write_string(r, c as u16, t).map_err(e)?;
        }
        let nums = [
            Some(m.duration_s),
            m.tow_speed_m_s,
            s.mean_velocity_m_s,
            s.sd_velocity_m_s,
            s.min_velocity_m_s,
            s.max_velocity_m_s,
            s.distance_m,
            s.mean_force_n,
            s.sd_force_n,
        ];
        for (k, v) in nums.iter().enumerate() {
            if let Some(v) = v.filter(|x| x.is_finite()) {
                ws.write_number(r, (7 + k) as u16, v).map_err(e)?;
            }
        }
        ws.write_boolean(r, 16, m.sync.verified).map_err(e)?;
        if let Some(o) = m.sync.offset_mean_ms {
            ws.write_number(r, 17, o).map_err(e)?;
        }
        ws.write_string(r, 18, &m.calibration.id).map_err(e)?;
        if let Some(w) = &m.mean_window {
            ws.write_number(r, 19, w.from_s).map_err(e)?;
            ws.write_number(r, 20, w.to_s).map_err(e)?;
            if let Some(v) = w.mean_velocity_m_s {
                ws.write_number(r, 21, v).map_err(e)?;
            }
        }
        // The default solve's headline figures, where the run was solved;
        // an invalid result's cells stay empty, and its verdict says why.
        if let Some(res) = en
            .results
            .clone()
            .or_else(|| super::rundata::read_results(&en.dir))
        {
            for (k, f) in Figure::HEADLINE.iter().enumerate() {
                if let Some(v) = res.trusted(*f) {
                    ws.write_number(r, (22 + k) as u16, v).map_err(e)?;
                }
            }
            ws.write_string(r, 32, res.verdict().as_str()).map_err(e)?;
            ws.write_string(r, 33, res.quality.reason()).map_err(e)?;
        }
    }
    ws.set_freeze_panes(1, 0).map_err(e)?;
    ws.autofit();
    wb.save(path).map_err(e)
}
