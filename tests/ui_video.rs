//! Video review (issue 15, point 9), headless through egui_kittest: the
//! transport keys step by frames and play at the chosen rate, a looped
//! kick wraps inside the kick, and the Compare tab draws two runs' frames
//! side by side and superimposed at the frames their alignment asks for.
//! The frames drawn are read back from the painted shapes: each frame is
//! a mesh on the texture the decoder named `video-frame-<index>`, tinted
//! with its opacity.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::store::{RunMeta, RunStatus, SyncCheck};
use poolside::ui::app::{App, Tab};
use poolside::ui::compare::{AlignOn, Layout};
use poolside::ui::settings::Settings;
use std::path::{Path, PathBuf};
use ui_helpers::{click, wait};

const SESSION: &str = "2026-01-01_s";
/// Each harness step is 40 ms of egui time (under the 0.1 s cap playback
/// puts on one frame's step), so playback advances exactly by steps.
const STEP_S: f64 = 0.04;
/// The LED offset every test run carries (run.json), seconds.
const LED_OFFSET_S: f64 = 0.030;

fn settings(root: &Path) -> Settings {
    Settings {
        data_root: root.to_path_buf(),
        session_name: "2026-01-01_uitest".into(),
        athlete_id: "T1".into(),
        ..Default::default()
    }
}

fn harness(app: App) -> Harness<'static, App> {
    Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .with_step_dt(STEP_S as f32)
        .build_ui_state(|ui, app: &mut App| app.show(ui), app)
}

/// A run at 1.8 m/s with a 1.5 Hz kick `phase_s` late, an LED flash at
/// `led_at` s and 200 frames at 50 fps (irregular stamps) whose colour
/// channel `channel` carries the frame index.
fn run_with_video(
    name: &str,
    root: &Path,
    led_at: f64,
    phase_s: f64,
    channel: usize,
) -> (PathBuf, Vec<f64>) {
    use poolside::protocol::image::RgbImage;
    use poolside::video::avi::AviWriter;
    let dir = root.join(SESSION).join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let sig = ui_helpers::swim_signals(1.8, phase_s, Some(led_at));
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    let mut w = AviWriter::create(&dir.join("video.avi"), 64, 48, 50, 1).unwrap();
    let mut csv = String::from("frame,camera_index,t_s\n");
    let mut stamps = Vec::new();
    for i in 0..200usize {
        let t = 100.0 + i as f64 * 0.02 + if i % 3 == 0 { 0.004 } else { 0.0 };
        let mut px = [0u8; 3];
        px[channel] = i as u8;
        let mut img = RgbImage::new(64, 48);
        for y in 0..48 {
            for x in 0..64 {
                img.set(x, y, px);
            }
        }
        w.push(&img.encode_jpeg(90).unwrap()).unwrap();
        csv.push_str(&format!("{i},{i},{t:.6}\n"));
        stamps.push(t);
    }
    w.finish().unwrap();
    std::fs::write(dir.join("video_frames.csv"), csv).unwrap();
    let meta = RunMeta {
        run_id: name.into(),
        athlete_id: "A1".into(),
        session: SESSION.into(),
        description: format!("LED at {led_at} s"),
        status: RunStatus::Complete,
        created_wall: "2026-01-01T10:00:00Z".into(),
        duration_s: 12.0,
        sync: SyncCheck {
            verified: true,
            reason: String::new(),
            offset_mean_ms: Some(LED_OFFSET_S * 1e3),
            offset_sd_ms: Some(0.5),
            edges_used: 8,
        },
        ..Default::default()
    };
    meta.save(&dir).unwrap();
    // The frames on the DAQ clock, as the app corrects them.
    (dir, stamps.iter().map(|t| t - LED_OFFSET_S).collect())
}

fn nearest(stamps: &[f64], t: f64) -> usize {
    (0..stamps.len())
        .min_by(|&a, &b| (stamps[a] - t).abs().total_cmp(&(stamps[b] - t).abs()))
        .unwrap()
}

/// A video frame as painted: the decoded frame's index, where, and its
/// tint (the opacity is the tint's alpha).
#[derive(Debug, Clone)]
struct Painted {
    frame: usize,
    rect: egui::Rect,
    tint: egui::Color32,
}

/// The video frames painted last step, in paint order.
fn painted_frames(h: &Harness<'static, App>) -> Vec<Painted> {
    let tex = h.ctx.tex_manager();
    let tex = tex.read();
    let mut out = Vec::new();
    for cs in &h.output().shapes {
        let egui::Shape::Mesh(m) = &cs.shape else {
            continue;
        };
        let Some(name) = tex.meta(m.texture_id).map(|t| t.name.clone()) else {
            continue;
        };
        let Some(i) = name.strip_prefix("video-frame-") else {
            continue;
        };
        let mut r = egui::Rect::NOTHING;
        for v in &m.vertices {
            r.extend_with(v.pos);
        }
        out.push(Painted {
            frame: i.parse().unwrap(),
            rect: r.intersect(cs.clip_rect),
            tint: m.vertices[0].color,
        });
    }
    out
}

/// The combo box showing `value`.
fn combo<'h>(h: &'h Harness<'static, App>, value: &str) -> egui_kittest::Node<'h> {
    h.query_all_by_role(Role::ComboBox)
        .find(|n| n.accesskit_node().value().as_deref() == Some(value))
        .unwrap_or_else(|| panic!("no combo box showing {value}"))
}

/// Opens the combo box showing `value` and picks `item`.
fn pick(h: &mut Harness<'static, App>, value: &str, item: &str) {
    combo(h, value).click();
    for _ in 0..10 {
        h.step();
        if h.query_by_label(item).is_some() {
            break;
        }
    }
    click(h, item);
}

fn cursor(h: &Harness<'static, App>) -> f64 {
    h.state().feedback.traces.cursor_s
}

fn press(h: &mut Harness<'static, App>, k: egui::Key) {
    h.key_press(k);
    h.step();
}

#[test]
fn keys_step_frames_and_play_at_the_chosen_rate() {
    let root = common::scratch("ui-video-keys");
    let (dir, stamps) = run_with_video("R-keys", &root, 1.0, 0.0, 0);
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.open_in_feedback(dir);
    let mut h = harness(app);
    wait(&mut h, "the run", 10.0, |a| a.feedback.run.is_some());
    h.state_mut().feedback.traces.cursor_s = stamps[40];
    wait(&mut h, "frame 40", 10.0, |a| {
        a.feedback.shown_frame == Some(40)
    });
    assert!(
        h.query_by_role_and_label(Role::Image, "video frame 40")
            .is_some()
    );
    // → one frame on, ← ← two back: the cursor sits on the frame's stamp.
    press(&mut h, egui::Key::ArrowRight);
    assert_eq!(h.state().feedback.wanted_frame, Some(41));
    assert_eq!(cursor(&h), stamps[41]);
    press(&mut h, egui::Key::ArrowLeft);
    press(&mut h, egui::Key::ArrowLeft);
    assert_eq!(h.state().feedback.wanted_frame, Some(39));
    // K held + L: one frame, as in the editing programs.
    h.key_down(egui::Key::K);
    h.key_press(egui::Key::L);
    h.key_up(egui::Key::K);
    h.step();
    assert_eq!(h.state().feedback.wanted_frame, Some(40));
    assert!(!h.state().feedback.playback.playing);
    // shift+→ one second; Home the run's start; ctrl+→ the next kick.
    h.key_press_modifiers(egui::Modifiers::SHIFT, egui::Key::ArrowRight);
    h.step();
    assert!(
        (cursor(&h) - (stamps[40] + 1.0)).abs() < 1e-9,
        "{}",
        cursor(&h)
    );
    press(&mut h, egui::Key::Home);
    assert_eq!(cursor(&h), 100.0);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::ArrowRight);
    h.step();
    let first_kick = h.state().feedback.run.as_ref().unwrap().kicks[0].start_s;
    assert_eq!(cursor(&h), first_kick);
    // The rate chooser: ×0.5, then L plays forward at it.
    pick(&mut h, "×1", "×0.5");
    assert_eq!(h.state().feedback.playback.rate(), 0.5);
    h.state_mut().feedback.traces.cursor_s = stamps[50];
    press(&mut h, egui::Key::L);
    assert!(h.state().feedback.playback.playing);
    let c0 = cursor(&h);
    for _ in 0..10 {
        h.step();
    }
    // 10 steps × 40 ms × 0.5; egui's frame time is an f32 (40 ms is
    // 39.99999911 ms), so within 1 µs.
    assert!(
        (cursor(&h) - (c0 + 0.2)).abs() < 1e-6,
        "{} {c0}",
        cursor(&h)
    );
    assert_eq!(
        h.state().feedback.wanted_frame,
        Some(nearest(&stamps, cursor(&h)))
    );
    // L again: ×1; J turns round at ×1; K pauses.
    press(&mut h, egui::Key::L);
    assert_eq!(h.state().feedback.playback.rate(), 1.0);
    press(&mut h, egui::Key::J);
    let c1 = cursor(&h);
    for _ in 0..5 {
        h.step();
    }
    assert!(
        (cursor(&h) - (c1 - 0.2)).abs() < 1e-6,
        "{} {c1}",
        cursor(&h)
    );
    press(&mut h, egui::Key::K);
    let c2 = cursor(&h);
    h.step();
    h.step();
    assert_eq!(cursor(&h), c2);
    // The keys are told in the tooltip's text.
    assert!(h.query_by_label("Keys (?)").is_some());
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_looped_kick_wraps_inside_the_kick() {
    let root = common::scratch("ui-video-loop");
    let (dir, _) = run_with_video("R-loop", &root, 1.0, 0.0, 0);
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.open_in_feedback(dir);
    let mut h = harness(app);
    wait(&mut h, "the run", 10.0, |a| a.feedback.run.is_some());
    let k = h.state().feedback.run.as_ref().unwrap().kicks[2].clone();
    h.state_mut().feedback.traces.cursor_s = 0.5 * (k.start_s + k.end_s);
    h.step();
    click(&mut h, "Loop kick");
    assert_eq!(
        h.state().feedback.playback.loop_span(),
        Some((k.start_s, k.end_s))
    );
    assert!(h.query_by_label_contains("looping kick 3").is_some());
    // Two L: ×2, 80 ms of run per step; ~4 s is ~6 passes of the kick.
    press(&mut h, egui::Key::L);
    press(&mut h, egui::Key::L);
    assert_eq!(h.state().feedback.playback.rate(), 2.0);
    let (mut wraps, mut last) = (0, cursor(&h));
    for _ in 0..50 {
        h.step();
        let c = cursor(&h);
        assert!(c >= k.start_s && c <= k.end_s, "{c} outside {k:?}");
        if c < last {
            wraps += 1;
        }
        last = c;
    }
    // 50 × 0.08 s = 4 s over a 0.667 s kick: 5 or 6 wraps.
    assert!((5..=6).contains(&wraps), "{wraps}");
    assert!(h.state().feedback.playback.playing);
    // The mean window loops the same way.
    let (a, b) = (k.start_s - 1.0, k.end_s + 0.5);
    {
        let fb = &mut h.state_mut().feedback;
        let r = fb.run.take().unwrap();
        fb.traces.set_span(&r, a, b);
        fb.run = Some(r);
    }
    h.step();
    click(&mut h, "Loop window");
    assert_eq!(h.state().feedback.playback.loop_span(), Some((a, b)));
    assert!(h.query_by_label_contains("looping mean window").is_some());
    for _ in 0..50 {
        h.step();
        let c = cursor(&h);
        assert!(c >= a && c <= b, "{c} outside the window {a}..{b}");
    }
    // Off again: plays on past the window.
    click(&mut h, "Loop window");
    // 40 × 0.08 s = 3.2 s, longer than the 2.2 s window.
    for _ in 0..40 {
        h.step();
    }
    assert!(cursor(&h) > b, "{}", cursor(&h));
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

/// Two runs open on the Compare tab: A with its LED flash at 1 s, B at
/// 2 s with its kick 0.2 s later; A's cursor on frame 60.
fn compare_two_runs(root: &Path) -> (Harness<'static, App>, Vec<f64>, Vec<f64>) {
    let (a, stamps_a) = run_with_video("R-a", root, 1.0, 0.0, 0);
    let (_, stamps_b) = run_with_video("R-b", root, 2.0, 0.2, 1);
    let mut app = App::new(&egui::Context::default(), settings(root), false);
    app.open_in_feedback(a);
    app.tab = Tab::Compare;
    let mut h = harness(app);
    wait(&mut h, "run A and the run list", 10.0, |a| {
        a.feedback.run.is_some() && a.browser.entries.len() == 2
    });
    assert!(h.query_by_label_contains("Choose run B").is_some());
    // Run B from the list.
    pick(&mut h, "choose a run", "R-b · A1 · LED at 2 s");
    wait(&mut h, "run B", 10.0, |a| a.compare.other.is_some());
    h.state_mut().feedback.traces.cursor_s = stamps_a[60];
    (h, stamps_a, stamps_b)
}

#[test]
fn side_by_side_shows_both_runs_at_the_aligned_frames() {
    let root = common::scratch("ui-video-side");
    let (mut h, stamps_a, stamps_b) = compare_two_runs(&root);
    assert_eq!(h.state().compare.layout, Layout::SideBySide);
    assert_eq!(h.state().compare.align_on, AlignOn::FirstLed);
    // B's flash is 1 s after A's (to the DAQ's 1 ms sample).
    let off = h.state().compare.offset_s.unwrap();
    assert!((off - 1.0).abs() <= 1.5e-3, "{off}");
    let want_b = nearest(&stamps_b, stamps_a[60] + 1.0);
    assert_eq!(want_b, 110);
    wait(&mut h, "both frames", 10.0, |a| {
        a.compare.shown == [Some(60), Some(want_b)]
    });
    assert!(
        h.query_by_role_and_label(Role::Image, "run A frame 60")
            .is_some()
    );
    assert!(
        h.query_by_role_and_label(Role::Image, &format!("run B frame {want_b}"))
            .is_some()
    );
    let p = painted_frames(&h);
    assert_eq!(p.len(), 2, "{p:?}");
    assert_eq!((p[0].frame, p[1].frame), (60, want_b));
    // Side by side: B to the right of A, neither faded.
    assert!(p[1].rect.min.x >= p[0].rect.max.x, "{p:?}");
    assert!(p.iter().all(|x| x.tint == egui::Color32::WHITE), "{p:?}");
    // The two step together.
    press(&mut h, egui::Key::ArrowRight);
    wait(&mut h, "the next frames", 10.0, |a| {
        a.compare.shown == [Some(61), Some(want_b + 1)]
    });
    // Aligned on kick 3's start: B's kicks are A's 0.2 s later, so the
    // offset is 0.2 s plus whole kick periods (2/3 s); the troughs are
    // found on 1 ms samples, hence 2 ms.
    click(&mut h, "kick start");
    h.state_mut().compare.kick = 2;
    h.step();
    let off = h.state().compare.offset_s.unwrap();
    let period = 1.0 / 1.5;
    let r = (off - 0.2).rem_euclid(period);
    assert!(r.min(period - r) < 2e-3, "{off}");
    let ka = h.state().feedback.run.as_ref().unwrap().kicks[2].start_s;
    let kb = h.state().compare.other.as_ref().unwrap().kicks[2].start_s;
    assert!((ka + off - kb).abs() < 1e-9);
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn superimposed_draws_b_over_a_at_the_chosen_opacity() {
    let root = common::scratch("ui-video-super");
    let (mut h, stamps_a, stamps_b) = compare_two_runs(&root);
    click(&mut h, "Superimposed");
    h.state_mut().compare.opacity = 0.3;
    let want_b = nearest(&stamps_b, stamps_a[60] + 1.0);
    wait(&mut h, "both frames", 10.0, |a| {
        a.compare.shown == [Some(60), Some(want_b)]
    });
    h.step();
    let label = format!("run A frame 60 with run B frame {want_b} over it at 30 %");
    assert!(
        h.query_by_role_and_label(Role::Image, &label).is_some(),
        "{label}"
    );
    let p = painted_frames(&h);
    assert_eq!(p.len(), 2, "{p:?}");
    // A first and opaque, B over it in the same place at 30 %.
    assert_eq!((p[0].frame, p[1].frame), (60, want_b));
    assert_eq!(p[0].tint, egui::Color32::WHITE);
    assert_eq!(p[1].tint, egui::Color32::WHITE.gamma_multiply(0.3));
    assert_eq!(p[1].tint.a(), 77, "{:?}", p[1].tint);
    assert!(
        (p[0].rect.min - p[1].rect.min).length() < 0.5
            && (p[0].rect.max - p[1].rect.max).length() < 0.5,
        "{p:?}"
    );
    // The opacity slider moves B's alpha.
    h.state_mut().compare.opacity = 0.8;
    h.step();
    let p = painted_frames(&h);
    assert_eq!(p[1].tint.a(), 204, "{:?}", p[1].tint);
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_video_zooms_about_the_pointer_pans_and_fits_again() {
    let root = common::scratch("ui-video-zoom");
    let (dir, _) = run_with_video("R-zoom", &root, 1.0, 0.0, 0);
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.open_in_feedback(dir);
    let mut h = harness(app);
    wait(&mut h, "a frame", 10.0, |a| {
        a.feedback.video_transform.is_some()
    });
    let fb = &h.state().feedback;
    let (rect, t) = (fb.video_rect.unwrap(), fb.video_transform.unwrap());
    // Fitted: the frame's 64 × 48 pixels fill the box.
    // To 0.01 pt, the zoom's own tolerance below: the zoom and pan are
    // composed in f32, which leaves a few thousandths at ~500 pt.
    let d0 = (t.transform_pos(egui::pos2(0.0, 0.0)) - rect.min).length();
    let d1 = (t.transform_pos(egui::pos2(64.0, 48.0)) - rect.max).length();
    assert!(d0 < 0.01 && d1 < 0.01, "{d0} {d1} {t:?} {rect:?}");
    // A pinch of 2× with the pointer right of centre: the image point
    // under the pointer stays there (float rect maps: 0.01 pt).
    let p = rect.center() + egui::vec2(rect.width() * 0.25, -rect.height() * 0.1);
    let under = t.inverse().transform_pos(p);
    h.hover_at(p);
    h.step();
    h.event(egui::Event::Zoom(2.0));
    h.step();
    h.step();
    let fb = &h.state().feedback;
    assert!((fb.zoom.zoom - 2.0).abs() < 1e-6, "{:?}", fb.zoom);
    let t2 = fb.video_transform.unwrap();
    assert!((t2.transform_pos(under) - p).length() < 0.01);
    // Twice the pixels per point.
    let sx = |t: &egui::emath::RectTransform| t.scale().x;
    assert!((sx(&t2) / sx(&t) - 2.0).abs() < 1e-4);
    // A drag of 30 pt left pans the frame with it.
    let before = fb.zoom.pan;
    h.drag_at(p);
    h.step();
    for k in 1..=3 {
        h.hover_at(p - egui::vec2(10.0 * k as f32, 0.0));
        h.step();
    }
    h.drop_at(p - egui::vec2(30.0, 0.0));
    h.step();
    let pan = h.state().feedback.zoom.pan;
    assert!(
        (pan.x - (before.x - 30.0)).abs() < 0.5,
        "{before:?} {pan:?}"
    );
    // Fit video: back to the whole frame.
    click(&mut h, "Fit video");
    let fb = &h.state().feedback;
    assert!(fb.zoom.is_fitted(), "{:?}", fb.zoom);
    let back = fb
        .video_transform
        .unwrap()
        .transform_pos(egui::pos2(0.0, 0.0));
    assert!((back - rect.min).length() < 0.01, "{back:?} {rect:?}");
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}
