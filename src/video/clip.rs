//! A trimmed clip of a run's video with its data burned in: the frames
//! between the in and out points (time from the run's start), each
//! re-encoded as MJPEG with a strip along the bottom that plots the
//! velocity over the clip, a cursor at the frame's time, the time from the
//! run's start and the velocity figure; the drawings saved with the run
//! (`run::annotations`) are drawn as the feedback screen shows them.
//! Written through our AVI writer (every player and ffmpeg open it), with a
//! frame list beside it; MP4 by handing the AVI to ffmpeg when it is
//! installed.

use super::avi::{AviError, AviReader, AviWriter};
use crate::files::StoreError;
use crate::protocol::image::RgbImage;
use crate::run::annotations::{Annotation, Annotations, Shape};
use crate::run::layout::{SIGNALS_FILE, VIDEO_FILE, VIDEO_FRAMES_FILE};
use crate::run::store::{RunMeta, Signals, read_frame_list};
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The frame list written beside a clip.
pub const CLIP_FRAMES_HEADER: &str = "clip_frame,source_frame,t_from_start_s";
use crate::plot_font::FONT;

#[derive(Debug, Error)]
pub enum ClipError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Avi(#[from] AviError),
    #[error("{0}")]
    Frame(String),
    #[error("this run has no video")]
    NoVideo,
    #[error(
        "no video frame lies between {in_s:.3} s and {out_s:.3} s (the video spans {first_s:.3}–{last_s:.3} s from the run's start)"
    )]
    Empty {
        in_s: f64,
        out_s: f64,
        first_s: f64,
        last_s: f64,
    },
    #[error("in {in_s} s and out {out_s} s: the in point must come before the out point")]
    BadSpan { in_s: f64, out_s: f64 },
    #[error(
        "MP4 needs ffmpeg, which is not installed (e.g. `sudo apt install ffmpeg`); the AVI clip {avi} was written"
    )]
    NoFfmpeg { avi: PathBuf },
    #[error("ffmpeg could not make {mp4}: {message}")]
    Ffmpeg { mp4: PathBuf, message: String },
}

/// Which part of the run, in seconds from its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClipSpec {
    pub in_s: f64,
    pub out_s: f64,
    pub jpeg_quality: u8,
}

impl ClipSpec {
    pub fn new(in_s: f64, out_s: f64) -> Self {
        Self {
            in_s,
            out_s,
            jpeg_quality: 85,
        }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub avi: PathBuf,
    pub frames_csv: PathBuf,
    /// Source frame numbers, first and last (inclusive).
    pub source_frames: (usize, usize),
    pub frames: usize,
    /// The first and last frames' times from the run's start, seconds.
    pub first_s: f64,
    pub last_s: f64,
}

/// The data a clip draws: the velocity over the clip's span, time from the
/// run's start.
#[derive(Debug, Clone, PartialEq)]
pub struct Strip {
    pub from_s: f64,
    pub to_s: f64,
    pub t_s: Vec<f64>,
    pub v_m_s: Vec<f64>,
}

impl Strip {
    fn v_at(&self, t: f64) -> Option<f64> {
        let (t_s, y) = (&self.t_s, &self.v_m_s);
        if t_s.is_empty() || !t.is_finite() {
            return None;
        }
        let i = t_s.partition_point(|&x| x < t);
        if i == 0 {
            return y.first().copied();
        }
        if i >= t_s.len() {
            return y.last().copied();
        }
        let (a, b) = (t_s[i - 1], t_s[i]);
        let f = if b > a { (t - a) / (b - a) } else { 0.0 };
        Some(y[i - 1] + f * (y[i] - y[i - 1]))
    }

    /// The strip's rectangle in a `w`×`h` frame: (x0, y0, x1, y1).
    pub fn rect(w: usize, h: usize) -> (i32, i32, i32, i32) {
        let sh = (h / 5).max(14) as i32;
        let m = (w / 80).max(2) as i32;
        (m, h as i32 - sh - m, w as i32 - m, h as i32 - m)
    }

    /// The cursor's column for time `t` in a `w`-wide frame.
    pub fn cursor_x(&self, w: usize, h: usize, t: f64) -> i32 {
        let (x0, _, x1, _) = Self::rect(w, h);
        let span = (self.to_s - self.from_s).max(1e-9);
        let f = ((t - self.from_s) / span).clamp(0.0, 1.0);
        x0 + (f * (x1 - x0 - 1) as f64).round() as i32
    }
}

/// The cursor's colour (pure yellow: easy to find in a test, and on water).
pub const CURSOR_RGB: [u8; 3] = [255, 230, 0];
const TRACE_RGB: RGBColor = RGBColor(80, 200, 255);

/// Draws the strip onto `img` for the frame at `t_s` (time from the run's
/// start): a darkened band, the velocity trace, the cursor, and the time
/// and velocity as text.
pub fn burn_in(img: &mut RgbImage, strip: &Strip, t_s: f64) {
    crate::plot_font::register();
    let (w, h) = (img.width, img.height);
    let (x0, y0, x1, y1) = Strip::rect(w, h);
    let root = BitMapBackend::with_buffer(&mut img.data, (w as u32, h as u32)).into_drawing_area();
    let _ = root.draw(&Rectangle::new(
        [(x0, y0), (x1, y1)],
        RGBAColor(0, 0, 0, 0.6).filled(),
    ));
    // The trace over the span, one point per column.
    let (lo, hi) = strip
        .t_s
        .iter()
        .zip(&strip.v_m_s)
        .filter(|(t, v)| **t >= strip.from_s && **t <= strip.to_s && v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, v)| {
            (a.min(*v), b.max(*v))
        });
    let range = (lo.is_finite() && hi.is_finite()).then(|| format!("{lo:.2}–{hi:.2} m/s"));
    let pad = ((hi - lo) * 0.1).max(0.05);
    let (lo, hi) = (lo - pad, hi + pad);
    let text_h = ((y1 - y0) as f64 * 0.34).max(9.0);
    // ab_glyph's glyphs reach ~0.3 em above the anchored top.
    let text_y = (text_h * 0.3) as i32 + 2;
    let (py0, py1) = (y0 + (text_h * 1.4) as i32 + 2, y1 - 2);
    if lo.is_finite() && hi > lo {
        let pts: Vec<(i32, i32)> = (x0..x1)
            .filter_map(|x| {
                let f = (x - x0) as f64 / (x1 - x0 - 1).max(1) as f64;
                let t = strip.from_s + f * (strip.to_s - strip.from_s);
                let v = strip.v_at(t)?;
                let y = py1 as f64 - (v - lo) / (hi - lo) * (py1 - py0) as f64;
                Some((x, y.round() as i32))
            })
            .collect();
        let _ = root.draw(&PathElement::new(pts, TRACE_RGB.stroke_width(1)));
    }
    let v = strip
        .v_at(t_s)
        .map_or("— m/s".to_string(), |v| format!("{v:.2} m/s"));
    let style =
        (FONT, text_h)
            .into_font()
            .color(&WHITE)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Top,
            ));
    // Drawn into a band-sized area: nothing spills onto the frame above.
    let band = root
        .clone()
        .shrink((x0 as u32, y0 as u32), ((x1 - x0) as u32, (y1 - y0) as u32));
    let _ = band.draw_text(&format!("{t_s:.2} s   {v}"), &style, (3, text_y));
    // The trace's range, so its height reads as a figure.
    if let Some(r) = range {
        use plotters::style::text_anchor::{HPos, Pos, VPos};
        let small = (FONT, text_h * 0.75)
            .into_font()
            .color(&RGBColor(180, 180, 180))
            .pos(Pos::new(HPos::Right, VPos::Top));
        let _ = band.draw_text(&r, &small, (x1 - x0 - 4, text_y));
    }
    let cx = strip.cursor_x(w, h, t_s);
    let c = RGBColor(CURSOR_RGB[0], CURSOR_RGB[1], CURSOR_RGB[2]);
    let cw = (w / 240).max(2) as i32;
    // Last: the cursor stays visible over the text.
    let _ = root.draw(&Rectangle::new(
        [(cx - cw / 2, y0), (cx + cw / 2, y1)],
        c.filled(),
    ));
    let _ = root.present();
}

/// The run's drawings (`annotations.json`) and the scale for their lengths.
#[derive(Debug, Clone, Default)]
pub struct Drawings {
    pub items: Vec<Annotation>,
    pub px_per_m: Option<f64>,
}

impl Drawings {
    pub fn of_run(run_dir: &Path) -> Self {
        let ann = Annotations::read(run_dir).unwrap_or_default();
        let solve = crate::run::results::Results::read(run_dir)
            .ok()
            .and_then(|r| r.px_per_m);
        Self {
            px_per_m: ann.px_per_m(solve),
            items: ann.items,
        }
    }
}

const LINE_RGB: RGBColor = RGBColor(255, 60, 200);
const ANGLE_RGB: RGBColor = RGBColor(80, 255, 120);

/// Draws the drawings visible at `t_s` (time from the run's start) as the
/// feedback screen shows them: lines, angles, stopwatches with their
/// measurements.
pub fn burn_drawings(img: &mut RgbImage, d: &Drawings, t_s: f64) {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let visible: Vec<&Annotation> = d.items.iter().filter(|a| a.visible_at(t_s)).collect();
    if visible.is_empty() {
        return;
    }
    crate::plot_font::register();
    let (w, h) = (img.width, img.height);
    let root = BitMapBackend::with_buffer(&mut img.data, (w as u32, h as u32)).into_drawing_area();
    let px = |p: [f64; 2]| (p[0].round() as i32, p[1].round() as i32);
    let size = (h as f64 / 28.0).max(9.0);
    let label = |at: (i32, i32), text: &str, c: RGBColor| {
        let style = (FONT, size)
            .into_font()
            .color(&c)
            .pos(Pos::new(HPos::Left, VPos::Top));
        let (tw, th) = root.estimate_text_size(text, &style).unwrap_or((0, 0));
        let (x, y) = (at.0 + 6, at.1 - size as i32 - 6);
        let _ = root.draw(&Rectangle::new(
            [(x - 2, y - 2), (x + tw as i32 + 2, y + th as i32 + 2)],
            RGBAColor(0, 0, 0, 0.65).filled(),
        ));
        let _ = root.draw_text(text, &style, (x, y + (size * 0.3) as i32));
    };
    let stroke = (h / 240).max(2) as u32;
    for a in visible {
        let text = a.measure_text(t_s, d.px_per_m);
        match a.shape {
            Shape::Line { a: p, b: q } => {
                let (p, q) = (px(p), px(q));
                let _ = root.draw(&PathElement::new(vec![p, q], LINE_RGB.stroke_width(stroke)));
                for e in [p, q] {
                    let _ = root.draw(&Circle::new(e, 3, LINE_RGB.filled()));
                }
                label(((p.0 + q.0) / 2, (p.1 + q.1) / 2), &text, LINE_RGB);
            }
            Shape::Angle { a: p, vertex, b: q } => {
                let (p, v, q) = (px(p), px(vertex), px(q));
                let _ = root.draw(&PathElement::new(
                    vec![p, v, q],
                    ANGLE_RGB.stroke_width(stroke),
                ));
                label(v, &text, ANGLE_RGB);
            }
            Shape::Stopwatch { at, stop_s, .. } => {
                let c = if stop_s.is_some() {
                    WHITE
                } else {
                    RGBColor(255, 255, 0)
                };
                let p = px(at);
                let _ = root.draw(&Circle::new(p, 5, c.stroke_width(2)));
                label(p, &text, c);
            }
        }
    }
    let _ = root.present();
}

/// The frames of the run's video with their times from the run's start.
fn frame_times(run_dir: &Path, meta: &RunMeta, start_s: f64) -> Result<Vec<f64>, ClipError> {
    let list = read_frame_list(&run_dir.join(VIDEO_FRAMES_FILE))?;
    let clock = crate::run::frame_time::FrameClock::of_run(meta);
    // Frame i is row i, as the feedback screen plays them.
    Ok(list
        .in_order()
        .iter()
        .map(|r| clock.exposure_end_s(r.2) - start_s)
        .collect())
}

/// A file name for a clip: `<run>_clip_<in>-<out>s`.
pub fn clip_stem(run_id: &str, spec: &ClipSpec) -> String {
    format!("{run_id}_clip_{:.2}-{:.2}s", spec.in_s, spec.out_s)
}

/// Writes the clip of `spec` to `avi` (and `<avi stem>_frames.csv` beside
/// it).
pub fn write_clip(run_dir: &Path, avi: &Path, spec: &ClipSpec) -> Result<Clip, ClipError> {
    if !(spec.in_s.is_finite() && spec.out_s.is_finite() && spec.in_s < spec.out_s) {
        return Err(ClipError::BadSpan {
            in_s: spec.in_s,
            out_s: spec.out_s,
        });
    }
    let video = run_dir.join(VIDEO_FILE);
    if !video.exists() || !run_dir.join(VIDEO_FRAMES_FILE).exists() {
        return Err(ClipError::NoVideo);
    }
    let meta = RunMeta::load(run_dir)?;
    let sig = Signals::read(&run_dir.join(SIGNALS_FILE))?;
    let start_s = sig.t_s.first().copied().unwrap_or(0.0);
    let mut reader = AviReader::open(&video)?;
    let times = frame_times(run_dir, &meta, start_s)?;
    let n = times.len().min(reader.frame_count());
    let picked: Vec<usize> = (0..n)
        .filter(|&i| times[i] >= spec.in_s - 1e-9 && times[i] <= spec.out_s + 1e-9)
        .collect();
    let (Some(&first), Some(&last)) = (picked.first(), picked.last()) else {
        return Err(ClipError::Empty {
            in_s: spec.in_s,
            out_s: spec.out_s,
            first_s: times.first().copied().unwrap_or(f64::NAN),
            last_s: times.get(n.saturating_sub(1)).copied().unwrap_or(f64::NAN),
        });
    };
    // The drawings saved with the run go on the clip too; a damaged file
    // is the feedback screen's to report, not a reason to refuse a clip.
    let drawings = Drawings::of_run(run_dir);
    let strip = Strip {
        from_s: spec.in_s,
        to_s: spec.out_s,
        t_s: sig.t_s.iter().map(|t| t - start_s).collect(),
        v_m_s: sig.velocity_m_s.clone(),
    };
    if let Some(d) = avi.parent() {
        std::fs::create_dir_all(d).map_err(|e| StoreError::io(d, e))?;
    }
    // The frame rate as the source plays it, to a thousandth.
    let fps_num = (reader.fps * 1000.0).round().max(1.0) as u32;
    let (w, h) = (reader.width, reader.height);
    let mut out = AviWriter::create(avi, w, h, fps_num, 1000)?;
    let mut csv = format!("{CLIP_FRAMES_HEADER}\n");
    for (k, &i) in picked.iter().enumerate() {
        let mut img = reader.decode(i).map_err(ClipError::Frame)?;
        burn_in(&mut img, &strip, times[i]);
        burn_drawings(&mut img, &drawings, times[i]);
        let jpeg = img
            .encode_jpeg(spec.jpeg_quality)
            .map_err(|e| ClipError::Frame(format!("frame {i}: {e}")))?;
        out.push(&jpeg)?;
        csv.push_str(&format!("{k},{i},{:.6}\n", times[i]));
    }
    out.finish()?;
    let frames_csv = avi.with_file_name(format!(
        "{}_frames.csv",
        avi.file_stem().unwrap_or_default().to_string_lossy()
    ));
    crate::files::write_atomic(&frames_csv, csv.as_bytes())?;
    Ok(Clip {
        avi: avi.to_path_buf(),
        frames_csv,
        source_frames: (first, last),
        frames: picked.len(),
        first_s: times[first],
        last_s: times[last],
    })
}

/// Whether `ffmpeg` runs here.
pub fn ffmpeg_available() -> bool {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Converts an AVI clip to H.264 MP4 with ffmpeg (yuv420p, even sizes:
/// what phones and browsers play).
pub fn to_mp4(avi: &Path, mp4: &Path) -> Result<(), ClipError> {
    let out = std::process::Command::new("ffmpeg")
        .args(["-y", "-v", "error", "-i"])
        .arg(avi)
        .args([
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-vf",
            "scale=trunc(iw/2)*2:trunc(ih/2)*2",
            "-movflags",
            "+faststart",
        ])
        .arg(mp4)
        .output();
    match out {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(ClipError::NoFfmpeg {
            avi: avi.to_path_buf(),
        }),
        Err(e) => Err(ClipError::Ffmpeg {
            mp4: mp4.to_path_buf(),
            message: e.to_string(),
        }),
        Ok(o) if !o.status.success() => Err(ClipError::Ffmpeg {
            mp4: mp4.to_path_buf(),
            message: crate::text::excerpt(String::from_utf8_lossy(&o.stderr).trim(), 300),
        }),
        Ok(_) => Ok(()),
    }
}

/// The clip of `spec` into folder `out` as `<run>_clip_<in>-<out>s.avi`,
/// and `.mp4` beside it when `mp4`; returns the files written. Without
/// ffmpeg the AVI is kept and the error says so.
pub fn export(
    run_dir: &Path,
    run_id: &str,
    out: &Path,
    spec: &ClipSpec,
    mp4: bool,
) -> Result<(Clip, Option<PathBuf>), ClipError> {
    let stem = clip_stem(run_id, spec);
    let clip = write_clip(run_dir, &out.join(format!("{stem}.avi")), spec)?;
    if !mp4 {
        return Ok((clip, None));
    }
    let p = out.join(format!("{stem}.mp4"));
    to_mp4(&clip.avi, &p)?;
    Ok((clip, Some(p)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_strip_darkens_the_band_and_draws_the_cursor() {
        let (w, h) = (320, 240);
        let mut img = RgbImage::new(w, h);
        img.data.fill(200);
        let src = img.clone();
        let strip = Strip {
            from_s: 1.0,
            to_s: 3.0,
            t_s: (0..400).map(|i| i as f64 * 0.01).collect(),
            v_m_s: (0..400)
                .map(|i| 1.5 + 0.2 * (i as f64 * 0.05).sin())
                .collect(),
        };
        burn_in(&mut img, &strip, 2.0);
        let (x0, y0, x1, y1) = Strip::rect(w, h);
        // Above the band the frame is untouched.
        for y in 0..(y0 as usize) {
            for x in 0..w {
                assert_eq!(img.get(x, y), src.get(x, y), "({x}, {y})");
            }
        }
        // The cursor sits at the middle of the band for the middle time.
        let cx = strip.cursor_x(w, h, 2.0);
        assert!((cx - (x0 + x1) / 2).abs() <= 1, "{cx}");
        assert_eq!(img.get(cx as usize, (y1 - 2) as usize), CURSOR_RGB);
        // Trace pixels: the trace's colour shows in the band's lower part.
        let blue = (x0 as usize..x1 as usize)
            .flat_map(|x| ((y0 as usize)..(y1 as usize)).map(move |y| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get(x, y);
                p[2] > 200 && p[0] < 150
            })
            .count();
        assert!(blue > (x1 - x0) as usize / 2, "{blue} trace pixels");
    }
}
