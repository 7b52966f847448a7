//! The plots and the exports (issue 15, points 2–5): the exported figure's
//! traces stay inside their axes; rows share one x origin (the cursor on
//! the same pixel column in every row); the mean-window drag follows the
//! pointer without moving the plots and both screens show the saved
//! window; time is shown from the run's start.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use plotters::prelude::*;
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::store::{RunMeta, RunStatus, Signals};
use poolside::ui::settings::Settings;
use std::path::{Path, PathBuf};

#[allow(dead_code)]
fn settings(root: &Path) -> Settings {
    Settings {
        data_root: root.to_path_buf(),
        session_name: "2026-01-01_uitest".into(),
        athlete_id: "T1".into(),
        countdown_s: 0.5,
        zero_s: 0.3,
        calibration_record_s: 0.4,
        ..Default::default()
    }
}

/// A 12 s run on the session clock from 100 s: velocity a 1.5 Hz sine, the
/// force noisy with spikes (a trace that reaches its axes' edges).
fn synthetic_run(session: &Path, name: &str, v: f64) -> PathBuf {
    let dir = session.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let n = 12_000;
    let t: Vec<f64> = (0..n).map(|i| 100.0 + i as f64 * 1e-3).collect();
    let vel: Vec<f64> = t
        .iter()
        .map(|&x| v + 0.1 * (2.0 * std::f64::consts::PI * 1.5 * x).sin())
        .collect();
    let mut d = vec![0.0; n];
    for i in 1..n {
        d[i] = d[i - 1] + 0.5 * (vel[i] + vel[i - 1]) * 1e-3;
    }
    // Deterministic noise (an LCG) and a spike every second.
    let mut s: u64 = 12345;
    let force: Vec<f64> = (0..n)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (s >> 33) as f64 / (1u64 << 31) as f64 - 0.5;
            30.0 + 8.0 * u + if i % 1000 == 500 { 400.0 } else { 0.0 }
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
