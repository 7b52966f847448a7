//! Drawing and measuring on the feedback screen's video (egui_kittest,
//! headless): a line and an angle placed by clicks on the frame measure
//! what their points say, the scale line turns pixels into metres, a
//! stopwatch runs on the run's time, I and O set the clip; everything is
//! saved to annotations.json and shown again when the run is reopened; a
//! damaged file is reported and left alone.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use poolside::protocol::image::RgbImage;
use poolside::run::annotations::{ANNOTATIONS_FILE, Annotations, Shape};
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::store::{RunMeta, RunStatus, Signals};
use poolside::ui::annotate::Tool;
use poolside::ui::app::App;
use poolside::ui::settings::Settings;
use poolside::video::avi::AviWriter;
use std::path::{Path, PathBuf};
use ui_helpers::{click, harness, wait};

fn settings(root: &Path) -> Settings {
    ui_helpers::test_settings(root)
}

/// A 12 s run (DAQ from 100 s) with 200 frames of 320×240 at 50 fps.
fn run_with_video(root: &Path) -> PathBuf {
    let dir = root.join("2026-01-01_s").join("R-ann");
    std::fs::create_dir_all(&dir).unwrap();
    let n = 12_000;
    let t: Vec<f64> = (0..n).map(|i| 100.0 + i as f64 * 1e-3).collect();
    let sig = Signals {
        line_m: vec![0.0; n],
        distance_m: vec![0.0; n],
        velocity_m_s: vec![1.8; n],
        force_n: [vec![10.0; n], vec![10.0; n], vec![10.0; n]],
        force_total_n: vec![30.0; n],
        led: vec![false; n],
        t_s: t,
    };
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    RunMeta {
        run_id: "R-ann".into(),
        athlete_id: "A1".into(),
        session: "2026-01-01_s".into(),
        status: RunStatus::Complete,
        duration_s: 12.0,
        ..Default::default()
    }
    .save(&dir)
    .unwrap();
    let mut w = AviWriter::create(&dir.join("video.avi"), 320, 240, 50, 1).unwrap();
    let mut csv = String::from("frame,camera_index,t_s\n");
    for i in 0..200usize {
        let mut img = RgbImage::new(320, 240);
        img.data.fill(90);
        w.push(&img.encode_jpeg(80).unwrap()).unwrap();
        csv.push_str(&format!("{i},{i},{:.6}\n", 100.0 + i as f64 * 0.02));
    }
    w.finish().unwrap();
    std::fs::write(dir.join("video_frames.csv"), csv).unwrap();
    dir
}

fn open(root: &Path, dir: &Path) -> Harness<'static, App> {
    let mut app = App::new(&egui::Context::default(), settings(root), false);
    app.open_in_feedback(dir.to_path_buf());
    let mut h = harness(app);
    wait(&mut h, "the frame", 10.0, |a| {
        a.feedback.shown_frame.is_some() && a.feedback.annotate.to_screen.is_some()
    });
    h
}

/// A click on the frame at image pixel `p`, through the transform the
/// screen drew with.
fn click_image(h: &mut Harness<'static, App>, p: [f32; 2]) {
    let tr = h.state().feedback.annotate.to_screen.unwrap();
    let pos = tr.transform_pos(egui::pos2(p[0], p[1]));
    assert!(tr.to().contains(pos), "{pos:?} off the frame {:?}", tr.to());
    h.hover_at(pos);
    h.step();
    h.drag_at(pos);
    h.step();
    h.drop_at(pos);
    h.step();
}

fn near(a: [f64; 2], b: [f32; 2]) -> bool {
    // Screen positions are f32: a round trip through the transform keeps
    // image pixels within a thousandth.
    (a[0] - b[0] as f64).abs() < 1e-3 && (a[1] - b[1] as f64).abs() < 1e-3
}

/// A solve's points (metres, as `kinematics.csv` holds them) of markers
/// at pixel u = 50 + 10·landmark + frame, v = 100, and its scale.
fn solved_points(dir: &Path, px_per_m: f64) {
    use poolside::body::{N_POINTS, PointSeries, Units};
    let mut s = PointSeries::new(Units::Metres);
    for f in 0..200 {
        let mut p = [[0.0; 2]; N_POINTS];
        for (i, q) in p.iter_mut().enumerate() {
            *q = [
                (50.0 + 10.0 * i as f64 + f as f64) / px_per_m,
                -100.0 / px_per_m,
            ];
        }
        s.push(100.0 + f as f64 * 0.02, p, [1.0; N_POINTS]);
    }
    std::fs::write(dir.join("kinematics.csv"), s.to_csv()).unwrap();
    std::fs::write(
        dir.join("results.json"),
        format!(r#"{{"px_per_m": {px_per_m}}}"#),
    )
    .unwrap();
}

#[test]
fn lines_and_angles_by_clicks_are_measured_saved_and_shown_again() {
    let root = common::scratch("ui-annotate");
    let dir = run_with_video(&root);
    let h = open(&root, &dir);
    assert!(
        h.query_by_label_contains("no scale: lengths in pixels")
            .is_some()
    );
    assert!(h.state().feedback.annotate.tracks.is_none());
    drop(h);
    // With a solve: its scale, and the markers back in pixels.
    solved_points(&dir, 30.0);
    let mut h = open(&root, &dir);
    assert!(
        h.query_by_label_contains("scale 30.0 px/m (the solve's)")
            .is_some()
    );
    let tracks = h.state().feedback.annotate.tracks.clone().unwrap();
    let p = tracks.points[10][poolside::body::Landmark::Knee.index()];
    assert!(
        (p[0] - 80.0).abs() < 1e-3 && (p[1] - 100.0).abs() < 1e-3,
        "{p:?}"
    );
    click(&mut h, "Trajectories");
    assert!(Annotations::read(&dir).unwrap().trajectories.shown);
    // A line of 120 px: (40, 60) → (160, 60).
    click(&mut h, "Line");
    assert_eq!(h.state().feedback.annotate.tool, Tool::Line);
    click_image(&mut h, [40.0, 60.0]);
    assert!(h.state().feedback.annotate.ann.items.is_empty());
    click_image(&mut h, [160.0, 60.0]);
    let items = h.state().feedback.annotate.ann.items.clone();
    assert_eq!(items.len(), 1);
    let Shape::Line { a, b } = items[0].shape else {
        panic!("{:?}", items[0])
    };
    assert!(
        near(a, [40.0, 60.0]) && near(b, [160.0, 60.0]),
        "{a:?} {b:?}"
    );
    h.step();
    assert!(
        h.query_by_label("line 1: 120.0 px (4.000 m)").is_some(),
        "no line label"
    );
    // An angle: one end (200, 100), the vertex (150, 100), the other end
    // (150 + 50, 100 − 50·√3 ≈ 13.4): 60 degrees.
    click(&mut h, "Angle");
    let end = [200.0f32, 100.0 - 50.0 * 3f32.sqrt()];
    for p in [[200.0, 100.0], [150.0, 100.0], end] {
        click_image(&mut h, p);
    }
    let items = h.state().feedback.annotate.ann.items.clone();
    assert_eq!(items.len(), 2);
    let Shape::Angle { a, vertex, b } = items[1].shape else {
        panic!("{:?}", items[1])
    };
    let deg = poolside::run::annotations::angle_deg(a, vertex, b).unwrap();
    assert!((deg - 60.0).abs() < 0.01, "{deg}");
    h.step();
    assert!(h.query_by_label("angle 2: 60.0°").is_some());
    // The scale: 1 m marks 60 px apart → 2 m for the line.
    click(&mut h, "Scale");
    click_image(&mut h, [20.0, 220.0]);
    click_image(&mut h, [80.0, 220.0]);
    h.step();
    assert!(h.query_by_label("line 1: 120.0 px (2.000 m)").is_some());
    assert!(
        h.query_by_label_contains("scale 60.0 px/m (reference line)")
            .is_some()
    );
    // A stopwatch started at 1.0 s from the run's start, stopped at 1.5 s.
    click(&mut h, "Stopwatch");
    h.state_mut().feedback.traces.cursor_s = 101.0;
    h.step();
    click_image(&mut h, [280.0, 30.0]);
    h.state_mut().feedback.traces.cursor_s = 101.5;
    h.step();
    click(&mut h, "Stop stopwatch");
    assert!(h.query_by_label("stopwatch 3: 0.500 s").is_some());
    // In and out by the keys, on the run's time.
    h.state_mut().feedback.traces.cursor_s = 102.0;
    h.step();
    h.key_press(egui::Key::I);
    h.step();
    h.state_mut().feedback.traces.cursor_s = 103.25;
    h.step();
    h.key_press(egui::Key::O);
    h.step();
    h.step();
    assert!(h.query_by_label("clip 2.00–3.25 s (1.25 s)").is_some());
    // Export video clip writes only those frames (times from the run's
    // start; frames are 20 ms apart, so the edges are not in doubt).
    click(&mut h, "Export video clip");
    wait(&mut h, "the clip", 30.0, |a| a.feedback.export.is_none());
    let msg = h.state().feedback.export_msg.clone().unwrap_or_default();
    let avi = root.join("exports").join("R-ann_clip_2.00-3.25s.avi");
    assert!(msg.contains(avi.to_str().unwrap()), "{msg}");
    let frame_t = h.state().feedback.run.as_ref().unwrap().frame_t.clone();
    let want = frame_t
        .iter()
        .filter(|&&t| (2.0 - 1e-6..=3.25 + 1e-6).contains(&(t - 100.0)))
        .count();
    assert_eq!(want, 63);
    let r = poolside::video::avi::AviReader::open(&avi).unwrap();
    assert_eq!(r.frame_count(), want);
    // Delete takes the drawing clicked on.
    click(&mut h, "Delete");
    click_image(&mut h, [281.0, 31.0]);
    assert_eq!(h.state().feedback.annotate.ann.items.len(), 2);
    let saved = h.state().feedback.annotate.ann.clone();
    drop(h);
    // On disk, and the same when the run is opened again.
    let on_disk = Annotations::read(&dir).unwrap();
    assert_eq!(on_disk, saved);
    assert_eq!(on_disk.in_out(), Some((2.0, 3.25)));
    let mut h = open(&root, &dir);
    h.step();
    assert_eq!(h.state().feedback.annotate.ann, saved);
    assert!(h.query_by_label("line 1: 120.0 px (2.000 m)").is_some());
    assert!(h.query_by_label("angle 2: 60.0°").is_some());
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_damaged_annotations_file_is_reported_and_left_alone() {
    let root = common::scratch("ui-annotate-bad");
    let dir = run_with_video(&root);
    let bad = r#"{"schema":"poolside.annotations","schema_version":1,"items":[{"shape":{"kind":"line","a":[0,0]}}]}"#;
    std::fs::write(dir.join(ANNOTATIONS_FILE), bad).unwrap();
    let mut h = open(&root, &dir);
    h.step();
    assert!(
        h.query_by_label_contains("annotations not loaded")
            .is_some(),
        "no error shown"
    );
    // The app goes on: a line can be drawn, but the damaged file is not
    // overwritten until the user says so.
    click(&mut h, "Line");
    click_image(&mut h, [10.0, 10.0]);
    click_image(&mut h, [50.0, 10.0]);
    assert_eq!(h.state().feedback.annotate.ann.items.len(), 1);
    assert_eq!(
        std::fs::read_to_string(dir.join(ANNOTATIONS_FILE)).unwrap(),
        bad
    );
    click(&mut h, "Replace the damaged annotations file");
    let back = Annotations::read(&dir).unwrap();
    assert_eq!(back.items.len(), 1);
    assert!(
        h.query_by_label_contains("annotations not loaded")
            .is_none()
    );
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}
