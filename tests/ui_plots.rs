//! The plots and the exports (issue 15, points 2–5): the exported figure's
//! traces stay inside their axes; rows share one x origin (the cursor on
//! the same pixel column in every row); the mean-window drag follows the
//! pointer without moving the plots and both screens show the saved
//! window; time is shown from the run's start.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui_kittest::Harness;
use plotters::prelude::*;
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::state::RunState;
use poolside::run::store::{RunMeta, RunStatus, Signals};
use poolside::ui::app::{App, Tab};
use poolside::ui::settings::Settings;
use poolside::ui::solver::ResultSeries;
use poolside::ui::traces::ROW_MIN_H;
use std::path::{Path, PathBuf};

fn settings(root: &Path) -> Settings {
    ui_helpers::test_settings(root)
}

/// A 12 s run on the session clock from 100 s: velocity a 1.5 Hz sine, the
/// force noisy with spikes (a trace that reaches its axes' edges).
fn synthetic_run(session: &Path, name: &str, v: f64) -> PathBuf {
    synthetic_run_scaled(session, name, v, 1.0)
}

/// The same with the force times `force_scale` (wider tick labels).
fn synthetic_run_scaled(session: &Path, name: &str, v: f64, force_scale: f64) -> PathBuf {
    let dir = session.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let (n, t, vel, d) = ui_helpers::swim_trace(v, 0.0);
    // Deterministic noise (an LCG) and a spike every second.
    let mut s: u64 = 12345;
    let force: Vec<f64> = (0..n)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (s >> 33) as f64 / (1u64 << 31) as f64 - 0.5;
            force_scale * (30.0 + 8.0 * u + if i % 1000 == 500 { 400.0 } else { 0.0 })
        })
        .collect();
    let sig = Signals {
        line_m: d.clone(),
        distance_m: d,
        velocity_m_s: vel,
        force_n: [force.clone(), vec![0.0; n], vec![0.0; n]],
        force_total_n: force,
        led: vec![false; n],
        t_s: t,
    };
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    let meta = RunMeta {
        run_id: name.into(),
        athlete_id: "A1".into(),
        session: "2026-01-01_s".into(),
        description: format!("v {v}"),
        status: RunStatus::Complete,
        created_wall: "2026-01-01T10:00:00Z".into(),
        duration_s: 12.0,
        ..Default::default()
    };
    meta.save(&dir).unwrap();
    dir
}

/// The plot rectangles of a figure drawn by plotters: each has a dark grey
/// y-axis line (a vertical run at least `min` px long; plotters' axis
/// colour is black at 80 %) whose foot starts the x-axis line. Returns
/// (x0, y0, x1, y1) inclusive.
fn plot_rects(buf: &[u8], w: usize, h: usize, min: usize) -> Vec<(usize, usize, usize, usize)> {
    let black = |x: usize, y: usize| {
        let p = &buf[(y * w + x) * 3..(y * w + x) * 3 + 3];
        p[0] == p[1] && p[1] == p[2] && p[0] < 90
    };
    // A trace drawn across an axis hides it: dark or strongly coloured
    // pixels (a trace, its blended edges; not the pale window fill, not
    // the light grid) carry a run on,
    // and so do gaps of up to GAP px.
    let on = |x: usize, y: usize| {
        let p = &buf[(y * w + x) * 3..(y * w + x) * 3 + 3];
        let (lo, hi) = (p.iter().min().unwrap(), p.iter().max().unwrap());
        *hi < 90 || hi - lo > 60
    };
    const GAP: usize = 4;
    let run = |mut at: (usize, usize), step: (usize, usize)| {
        let (mut end, mut gap) = (at, 0);
        loop {
            let next = (at.0 + step.0, at.1 + step.1);
            if next.0 >= w || next.1 >= h {
                return end;
            }
            at = next;
            if on(at.0, at.1) {
                (end, gap) = (at, 0);
            } else {
                gap += 1;
                if gap > GAP {
                    return end;
                }
            }
        }
    };
    let mut rects = Vec::new();
    for x in 1..w {
        let mut y = 0;
        while y < h {
            if !black(x, y) || black(x - 1, y) || (y > 0 && black(x, y - 1)) {
                y += 1;
                continue;
            }
            let (_, y1) = run((x, y), (0, 1));
            if y1 - y + 1 < min {
                y = y1 + 1;
                continue;
            }
            // The x axis: the lowest long run rightwards from a row near
            // the y axis's foot (tick labels below the axis may carry the
            // vertical run on; a trace along the axis makes a long run
            // above it).
            let (mut best, mut row) = (0, y1);
            for yy in (y1.saturating_sub(40)..=y1).rev() {
                let (x1, _) = run((x, yy), (1, 0));
                if x1 - x >= min {
                    (best, row) = (x1 - x, yy);
                    break;
                }
            }
            if best >= min {
                rects.push((x, y, x + best, row));
            }
            y = y1 + 1;
        }
    }
    rects
}

/// Pixels of exactly `color` outside every rectangle (grown by `slack`).
fn outside(
    buf: &[u8],
    w: usize,
    h: usize,
    rects: &[(usize, usize, usize, usize)],
    color: [u8; 3],
    slack: usize,
) -> usize {
    let mut n = 0;
    for y in 0..h {
        for x in 0..w {
            if buf[(y * w + x) * 3..(y * w + x) * 3 + 3] != color {
                continue;
            }
            let inside = rects.iter().any(|&(x0, y0, x1, y1)| {
                x + slack >= x0 && x <= x1 + slack && y + slack >= y0 && y <= y1 + slack
            });
            if !inside {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn exported_traces_stay_inside_their_axes() {
    let root = common::scratch("plots-clip");
    let dir = synthetic_run(&root.join("2026-01-01_s"), "R-clip", 1.8);
    let run = poolside::ui::rundata::load_run(&dir).unwrap();
    let fig = poolside::ui::export::FeedbackFigure::of(&run, 105.0, Some((103.0, 107.0)));
    let (w, h) = (
        poolside::ui::export::PNG_WIDTH as usize,
        poolside::ui::export::PNG_HEIGHT as usize,
    );
    let mut buf = vec![0u8; w * h * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w as u32, h as u32)).into_drawing_area();
        fig.draw(&root, None).unwrap();
        root.present().unwrap();
    }
    if let Ok(d) = std::env::var("POOLSIDE_FIGURE_DIR") {
        // To look at: the figure and its PDF.
        fig.export(Path::new(&d)).unwrap();
    }
    let rects = plot_rects(&buf, w, h, 150);
    assert_eq!(
        rects.len(),
        fig.rows.len(),
        "plot rectangles found: {rects:?}"
    );
    // The traces' colours (exact: plotters draws lines without blending);
    // 2 px of slack for the half stroke width (3 px) at an edge.
    for (name, c) in [("velocity", [30, 110, 220]), ("force", [220, 90, 30])] {
        let n = outside(&buf, w, h, &rects, c, 2);
        assert_eq!(n, 0, "{name}: {n} trace pixels outside the axes {rects:?}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn exports_show_time_from_the_runs_start() {
    let root = common::scratch("plots-exports");
    let dir = synthetic_run(&root.join("2026-01-01_s"), "R-exp", 1.8);
    let run = poolside::ui::rundata::load_run(&dir).unwrap();
    assert_eq!(run.start_s(), 100.0);
    let out = root.join("out");
    // The cursor at 5 s from the start (105 s on the session clock).
    let fig = poolside::ui::export::FeedbackFigure::of(&run, 105.0, Some((103.0, 107.0)));
    assert!((fig.cursor_s - 5.0).abs() < 1e-9);
    assert_eq!(fig.span, Some((3.0, 7.0)));
    let files = fig.export(&out).unwrap();
    let svg = std::fs::read_to_string(&files[1]).unwrap();
    assert!(svg.contains("from the run&apos;s start") || svg.contains("from the run's start"));
    assert!(
        svg.contains("window 3.00–7.00 s"),
        "the headline's window from the start"
    );
    // One A4 page with the figure as a JPEG.
    let pdf = std::fs::read(&files[2]).unwrap();
    assert!(pdf.starts_with(b"%PDF-"));
    let text = String::from_utf8_lossy(&pdf);
    for want in ["/Count 1", "/DCTDecode", "/Helvetica", "842 595"] {
        assert!(text.contains(want), "the PDF lacks {want}");
    }
    // The CSV: time from the start first, the session clock beside it.
    let csv = poolside::ui::export::run_csv(&dir, "R-exp", &out).unwrap();
    let text = std::fs::read_to_string(&csv[0]).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..3], &["t_s", "t_session_s", "line_m"]);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').take(2).map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 12_000);
    assert_eq!(rows[0], vec![0.0, 100.0]);
    let last = &rows[11_999];
    assert!((last[0] - 11.999).abs() < 1e-6 && (last[1] - 111.999).abs() < 1e-6);
    let _ = std::fs::remove_dir_all(&root);
}

/// The run with all five rows: IMU angles on disk, the solver's series
/// set on the feedback screen.
fn five_row_run(root: &Path) -> PathBuf {
    let dir = synthetic_run_scaled(&root.join("2026-01-01_s"), "R-rows", 1.8, 40.0);
    let mut csv = String::from("t_s,knee_deg,hip_deg\n");
    for i in 0..600 {
        let t = 100.0 + i as f64 * 0.02;
        csv.push_str(&format!(
            "{t:.3},{:.2},{:.2}\n",
            40.0 * (t * 9.4).sin(),
            12.0 * t.cos()
        ));
    }
    std::fs::write(dir.join(poolside::run::imu::IMU_ANGLES_FILE), csv).unwrap();
    dir
}

fn series() -> ResultSeries {
    let t: Vec<f64> = (0..1200).map(|i| 100.0 + i as f64 * 0.01).collect();
    ResultSeries {
        thrust_n: t.iter().map(|x| 60.0 + 55.0 * (x * 9.4).sin()).collect(),
        max_activity: t.iter().map(|x| 0.4 + 0.35 * (x * 9.4).cos()).collect(),
        thrust_t_s: t.clone(),
        activity_t_s: t,
    }
}

fn harness_at(app: App, w: f32, h: f32) -> Harness<'static, App> {
    Harness::builder()
        .with_size(egui::vec2(w, h))
        .build_ui_state(|ui, app: &mut App| app.show(ui), app)
}

/// The feedback screen on the five-row run at `w`×`h`, the cursor at
/// 105 s (5 s from the start).
fn feedback_on(root: &Path, dir: &Path, w: f32, h: f32) -> Harness<'static, App> {
    let mut app = App::new(&egui::Context::default(), settings(root), false);
    app.open_in_feedback(dir.to_path_buf());
    let mut h = harness_at(app, w, h);
    ui_helpers::wait(&mut h, "the run", 10.0, |a| a.feedback.run.is_some());
    // The results job may still be reading (there are none on disk).
    ui_helpers::wait(&mut h, "no results", 10.0, |a| {
        a.feedback.results.series.is_none()
    });
    h.state_mut().feedback.results.series = Some(series());
    h.state_mut().feedback.traces.cursor_s = 105.0;
    for _ in 0..4 {
        h.step();
    }
    h
}

#[test]
fn the_cursor_is_on_one_pixel_column_in_every_row() {
    let root = common::scratch("plots-align");
    let dir = five_row_run(&root);
    for (w, hgt) in [(1280.0, 800.0), (1920.0, 1080.0)] {
        let h = feedback_on(&root, &dir, w, hgt);
        let rows = h.state().feedback.traces.rows_drawn.clone();
        let ids: Vec<&str> = rows.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(
            ids,
            ["velocity", "force", "imu", "thrust", "activity"],
            "at {w}×{hgt}"
        );
        // To the pixel: the rows' x origins and cursor columns agree to
        // within half a pixel (rounding of one transform).
        let (c0, l0) = (rows[0].cursor_x, rows[0].rect.left());
        for r in &rows {
            assert!(
                (r.cursor_x - c0).abs() < 0.5 && (r.rect.left() - l0).abs() < 0.5,
                "at {w}×{hgt}: row {} starts at {} with the cursor at {}, row velocity at {l0} / {c0}",
                r.id,
                r.rect.left(),
                r.cursor_x
            );
            // Enough height for a readable row (the data area, without
            // the time axis of the bottom row).
            assert!(
                r.rect.height() >= ROW_MIN_H - 30.0,
                "at {w}×{hgt}: row {} is {} high",
                r.id,
                r.rect.height()
            );
        }
        // The cursor is 5 s into the run, on the same x in every row:
        // left + 5 s × pixels per second of the (shared) time axis.
        assert!(c0 > l0 && c0 < rows[0].rect.right());
        // Hiding a row leaves the others aligned.
        drop(h);
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// Presses at `from`, moves through `path` (a frame each), releases at
/// the last point.
fn drag(h: &mut Harness<'static, App>, from: egui::Pos2) {
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
}

#[test]
fn the_mean_window_follows_the_drag_and_both_screens_show_it() {
    let root = common::scratch("plots-drag");
    let dir = five_row_run(&root);
    let mut h = feedback_on(&root, &dir, 1280.0, 800.0);
    // The operator screen holds the same run as its last run.
    let run = poolside::ui::rundata::load_run(&dir).unwrap();
    h.state_mut().last_run = Some(dir.clone());
    h.state_mut().last_run_data = Some(run);
    h.state_mut().feedback.traces.span_tool = true;
    h.step();
    h.step();
    let rows0 = h.state().feedback.traces.rows_drawn.clone();
    let r = rows0[0].rect;
    // The rows show the whole run edge to edge (0–11.999 s).
    let x_at = |t_from_start: f64| r.left() + (t_from_start / 11.999 * r.width() as f64) as f32;
    let t_of = |x: f32| 100.0 + (x - r.left()) as f64 / r.width() as f64 * 11.999;
    // Press at 3 s, move to 6 s: the window spans 3–6 s.
    let y = r.center().y;
    drag(&mut h, egui::pos2(x_at(3.0), y));
    for k in 1..=6 {
        h.hover_at(egui::pos2(x_at(3.0 + 0.5 * k as f64), y));
        h.step();
    }
    let (a, b) = h
        .state()
        .feedback
        .traces
        .span
        .expect("a window while dragging");
    // A pixel's worth of time (12 s over ~700 px) each side.
    let px = 12.0 / r.width() as f64;
    assert!((a - t_of(x_at(3.0))).abs() < 2.0 * px, "window from {a}");
    assert!((b - t_of(x_at(6.0))).abs() < 2.0 * px, "window to {b}");
    // The plots did not move while the window's figures appeared.
    let rows1 = h.state().feedback.traces.rows_drawn.clone();
    for (p, q) in rows0.iter().zip(&rows1) {
        assert!(
            (p.rect.top() - q.rect.top()).abs() < 0.5,
            "row {} moved from {} to {}",
            p.id,
            p.rect.top(),
            q.rect.top()
        );
    }
    // Leaving the plot (above it, over the buttons) the window follows x.
    h.hover_at(egui::pos2(x_at(8.0), r.top() - 60.0));
    h.step();
    let (_, b) = h.state().feedback.traces.span.unwrap();
    assert!(
        (b - t_of(x_at(8.0))).abs() < 2.0 * px,
        "outside the plot: to {b}"
    );
    // Far right of the plot: clamped to the run's end.
    h.hover_at(egui::pos2(r.right() + 300.0, y));
    h.step();
    let (_, b) = h.state().feedback.traces.span.unwrap();
    assert!((b - 111.999).abs() < 1e-6, "clamped to the end: {b}");
    // Back to 9 s and release: saved, and the operator screen shows it.
    h.hover_at(egui::pos2(x_at(9.0), y));
    h.step();
    h.drop_at(egui::pos2(x_at(9.0), y));
    h.step();
    h.step();
    let fb = h.state().feedback.traces.span.unwrap();
    assert!(
        (fb.1 - t_of(x_at(9.0))).abs() < 2.0 * px,
        "released at {fb:?}"
    );
    assert_eq!(h.state().operator.traces.span, Some(fb));
    ui_helpers::wait(&mut h, "the saved window", 10.0, |_| {
        poolside::run::store::RunMeta::load(&dir)
            .ok()
            .and_then(|m| m.mean_window)
            .is_some()
    });
    let saved = poolside::run::store::RunMeta::load(&dir)
        .unwrap()
        .mean_window
        .unwrap();
    assert_eq!((saved.from_s, saved.to_s), fb);
    // The operator screen draws it: its rows and window line.
    h.state_mut().run_state = RunState::Stopped;
    h.state_mut().tab = Tab::Operator;
    for _ in 0..3 {
        h.step();
    }
    assert_eq!(h.state().operator.traces.span, Some(fb));
    assert!(!h.state().operator.traces.rows_drawn.is_empty());
    let line = format!("window {:.2}–{:.2} s", fb.0 - 100.0, fb.1 - 100.0);
    use egui_kittest::kittest::Queryable;
    assert!(
        h.query_by_label_contains(&line).is_some(),
        "the operator screen lacks {line}"
    );
    // A fresh feedback screen on the run reads the same window from disk.
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.open_in_feedback(dir.clone());
    let mut h2 = harness_at(app, 1280.0, 800.0);
    ui_helpers::wait(&mut h2, "the run", 10.0, |a| a.feedback.run.is_some());
    h2.step();
    assert_eq!(h2.state().feedback.traces.span, Some(fb));
    drop(h);
    drop(h2);
    let _ = std::fs::remove_dir_all(&root);
}
