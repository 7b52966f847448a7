//! Issue 15 points 6 and 8 and the kick review, headless (egui_kittest):
//! the operator's side panel keeps its width when the IMU lines appear
//! and nothing of the operator screen is cut off at 1280 px; the overlay's
//! runs carry a colour key inside the window; the athlete ID is checked as
//! it is typed, its message sits under the field and goes when fixed, and
//! Arm waits for it; clock-fit and sync figures show their grade; the kick
//! table lists the solver's kicks, follows the cursor and moves it.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::results::{KickRow, Results};
use poolside::run::state::{RunAction, RunState};
use poolside::run::store::{RunMeta, RunStatus, SyncCheck};
use poolside::ui::app::{App, Tab};
use poolside::ui::rig::ImuStatus;
use poolside::ui::settings::Settings;
use std::path::{Path, PathBuf};
use ui_helpers::{click, enabled, wait};

fn settings(root: &Path) -> Settings {
    ui_helpers::test_settings(root)
}

/// A harness on the app at a window size.
fn harness_at(app: App, w: f32, h: f32) -> Harness<'static, App> {
    Harness::builder()
        .with_size(egui::vec2(w, h))
        .build_ui_state(|ui, app: &mut App| app.show(ui), app)
}

fn steps(h: &mut Harness<'static, App>, n: usize) {
    for _ in 0..n {
        h.step();
    }
}

/// The rectangle of the one node labelled exactly `label`.
fn rect_of(h: &Harness<'static, App>, label: &str) -> egui::Rect {
    h.get_by_label(label).rect()
}

fn inside(r: egui::Rect, w: f32, h: f32) -> bool {
    r.min.x >= 0.0 && r.min.y >= 0.0 && r.max.x <= w && r.max.y <= h
}

/// The status of a rig with four IMUs and long lines (a long device name,
/// a warning), as the rig reports it once the IMUs stream.
fn imu_lines(s: &mut poolside::ui::rig::DeviceStatus) {
    s.imus = ["shank", "thigh", "pelvis", "sternum"]
        .iter()
        .map(|seg| ImuStatus {
            segment: seg.to_string(),
            connected: true,
            rate_hz: Some(102.4),
            packets: 123_456,
            lost_packets: 0,
            clock_residual_rms_ms: Some(3.25),
        })
        .collect();
    s.daq_device = Some("poolside-sim serial 20481 firmware 1.0.0 (a long board name)".into());
    s.last_warning = Some(
        "the camera dropped 87 of 531 frames (16 %): it or this machine could not keep up at 50 fps".into(),
    );
}

/// Point 6: at 1280×800 (and 1920×1080) the side panel's width is the same before and
/// after the IMU lines appear and within its bounds; its lines stay inside
/// it; the run buttons and "auto flash" are inside the window.
#[test]
fn the_operator_side_panel_holds_its_width_at_1280() {
    side_panel_holds_at(1280.0, 800.0);
}

#[test]
fn the_operator_side_panel_holds_its_width_at_1920() {
    side_panel_holds_at(1920.0, 1080.0);
}

fn side_panel_holds_at(w: f32, hh: f32) {
    let root = common::scratch(&format!("uil-side-{w}"));
    let mut h = harness_at(
        App::new(&egui::Context::default(), settings(&root), false),
        w,
        hh,
    );
    steps(&mut h, 6);
    let before = rect_of(&h, "Calibrate").min.x;
    imu_lines(&mut h.state_mut().status);
    steps(&mut h, 12);
    let after = rect_of(&h, "Calibrate").min.x;
    println!("central panel starts at {before:.0} px, {after:.0} px with the IMU lines");
    // The panel's right edge sits a margin and a separator left of the
    // buttons: 24 px covers egui's default margins.
    assert!(
        (after - before).abs() < 1.0,
        "the side panel widened from {before} to {after} px"
    );
    assert!(
        after <= poolside::ui::operator::SIDE_MAX_W + 24.0,
        "side panel beyond its bound: {after}"
    );
    for seg in ["shank", "thigh", "pelvis", "sternum"] {
        let r = rect_of(&h, &format!("IMU {seg}"));
        assert!(r.max.x < after, "IMU {seg} at {r:?} is outside the panel");
    }
    for n in h.query_all_by_label_contains("packets") {
        assert!(
            n.rect().max.x < after,
            "{:?} runs past the panel ({:?})",
            n.accesskit_node().label(),
            n.rect()
        );
    }
    for b in [
        "Calibrate",
        "Acquire Zero",
        "Arm",
        "Trigger",
        "Stop",
        "Reset",
        "LED",
        "auto flash",
    ] {
        let r = rect_of(&h, b);
        assert!(inside(r, w, hh), "{b} at {r:?} is cut off at {w}×{hh}");
    }
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

/// The athlete ID's text field (its label is the other node named so).
fn athlete_field<'a>(h: &'a Harness<'static, App>) -> egui_kittest::Node<'a> {
    h.query_all_by_label("Athlete ID")
        .find(|n| n.accesskit_node().role() == egui::accesskit::Role::TextInput)
        .expect("no Athlete ID field")
}

/// Point 8: an ID with a space shows its message under the field as soon
/// as it is typed, Arm is disabled and a press of it refused; fixed, the
/// message goes and Arm arms.
#[test]
fn the_athlete_id_is_checked_as_it_is_typed() {
    let root = common::scratch("uil-athlete");
    let mut s = settings(&root);
    s.athlete_id = String::new();
    let mut h = harness_at(App::new(&egui::Context::default(), s, true), 1280.0, 800.0);
    // The simulated rig, given time on a loaded machine.
    wait(&mut h, "the simulated rig", 90.0, |a| {
        a.rig_ready() && a.status.daq_connected
    });
    let field = athlete_field(&h).rect();
    athlete_field(&h).focus();
    h.step();
    athlete_field(&h).type_text("Jane Doe");
    h.step();
    h.step();
    assert_eq!(athlete_field(&h).value().as_deref(), Some("Jane Doe"));
    let msg = h
        .query_all_by_label_contains("athlete ID 'Jane Doe' contains a space")
        .map(|n| n.rect())
        // The one under the field (Arm's note beside the buttons says it too).
        .min_by(|a, b| {
            let d = |r: &egui::Rect| (r.min.y - field.max.y).abs() + (r.min.x - field.min.x).abs();
            d(a).total_cmp(&d(b))
        })
        .expect("no message for 'Jane Doe'");
    // Beside the field: right under it, in its column.
    assert!(
        msg.min.y >= field.max.y - 1.0 && msg.min.y - field.max.y < 30.0,
        "message at {msg:?}, field at {field:?}"
    );
    assert!(
        (msg.min.x - field.min.x).abs() < 20.0,
        "message at {msg:?}, field at {field:?}"
    );
    assert!(
        h.query_all_by_label_contains("Jane-Doe").next().is_some(),
        "the message suggests no fix"
    );
    assert!(!enabled(&h, "Arm"), "Arm is enabled with 'Jane Doe'");
    // A press that bypasses the button (a script) is refused as well.
    h.state_mut().press(RunAction::Arm);
    steps(&mut h, 10);
    assert_eq!(h.state().run_state, RunState::Idle);
    assert!(
        h.query_all_by_label_contains("Arm refused")
            .next()
            .is_some(),
        "no word of the refusal"
    );
    // Fixed: the message goes, Arm is enabled and arms.
    athlete_field(&h).focus();
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    athlete_field(&h).type_text("Jane-Doe");
    steps(&mut h, 3);
    assert_eq!(athlete_field(&h).value().as_deref(), Some("Jane-Doe"));
    for stale in ["athlete ID '", "Arm refused", "Arm waits"] {
        assert!(
            h.query_all_by_label_contains(stale).next().is_none(),
            "a stale message '{stale}' stayed after the fix"
        );
    }
    assert!(enabled(&h, "Arm"));
    click(&mut h, "Arm");
    wait(&mut h, "armed", 10.0, |a| a.run_state == RunState::Armed);
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

/// Point 8: the DAQ clock fit's figures carry their grade: the issue's
/// 806 ms largest delay is bad (with the reason, and a note by Arm), the
/// demo's 2.2 ms rms / 13 ms max is ok; an LED check whose spread is
/// past a quarter frame is bad, one within a tenth of a frame ok.
#[test]
fn clock_fit_and_sync_show_their_grade() {
    let root = common::scratch("uil-clock");
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.status.daq_connected = true;
    app.status.daq_rate_hz = 1000.0;
    app.status.camera_fps = 50.0;
    app.status.clock_residual_rms_ms = Some(2.2);
    app.status.clock_residual_max_ms = Some(806.0);
    let mut h = harness_at(app, 1280.0, 800.0);
    steps(&mut h, 3);
    let count = |h: &Harness<'static, App>, l: &str| h.query_all_by_label(l).count();
    let has =
        |h: &Harness<'static, App>, l: &str| h.query_all_by_label_contains(l).next().is_some();
    assert_eq!(count(&h, "bad"), 1, "the clock fit's grade");
    assert_eq!(count(&h, "ok"), 0);
    assert!(has(&h, "largest delay 806 ms over 256 ms"));
    assert!(has(&h, "DAQ clock fit bad"), "no note beside Arm");
    h.state_mut().status.clock_residual_max_ms = Some(13.0);
    steps(&mut h, 3);
    assert_eq!(count(&h, "ok"), 1);
    assert_eq!(count(&h, "bad"), 0);
    assert!(!has(&h, "largest delay"));
    assert!(!has(&h, "DAQ clock fit"), "a stale note beside Arm");
    // Warn between the limits: rms 8 ms is over a quarter frame (5 ms).
    h.state_mut().status.clock_residual_rms_ms = Some(8.0);
    steps(&mut h, 3);
    assert_eq!(count(&h, "warn"), 1);
    assert!(has(&h, "delay rms 8.0 ms over 5 ms"));
    h.state_mut().status.clock_residual_rms_ms = Some(2.2);
    // The LED check: 8 ms spread (over 5 ms) bad; 0.5 ms ok.
    let sync = |sd: f64| SyncCheck {
        verified: true,
        reason: String::new(),
        offset_mean_ms: Some(30.0),
        offset_sd_ms: Some(sd),
        edges_used: 8,
    };
    h.state_mut().status.last_sync = Some(sync(8.0));
    steps(&mut h, 3);
    assert!(has(&h, "spread 8.0 ms over 5 ms"));
    assert_eq!(count(&h, "bad"), 1, "the sync's grade");
    h.state_mut().status.last_sync = Some(sync(0.5));
    steps(&mut h, 3);
    assert!(!has(&h, "spread"));
    assert_eq!(count(&h, "bad"), 0);
    assert!(has(&h, "LED sync verified: offset 30.0 ± 0.5 ms"));
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

/// A run folder with signals at constant velocity `v` (and a 1.5 Hz
/// ripple) from 100 s on the session clock, athlete A1, description
/// "v <v>"; as tests/ui.rs makes them.
fn synthetic_run(session: &Path, name: &str, v: f64, number: u32) -> PathBuf {
    let dir = session.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let sig = ui_helpers::swim_signals(v, 0.0, Some(1.0));
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    let meta = RunMeta {
        run_id: name.into(),
        number,
        athlete_id: "A1".into(),
        session: "2026-01-01_s".into(),
        description: format!("v {v}"),
        status: RunStatus::Complete,
        created_wall: format!("2026-01-01T10:00:{:02}Z", number),
        duration_s: 12.0,
        ..Default::default()
    };
    meta.save(&dir).unwrap();
    dir
}

/// Point 6: the overlay names runs by athlete and description, not by
/// their folders, and every run's colour swatch and label (in the key
/// above the plots, the race table and the solver results' header) lies
/// inside the window, at 1280×800 and 1920×1080.
#[test]
fn overlay_runs_have_a_colour_key_inside_the_window() {
    overlay_key_inside(1280.0, 800.0);
}

#[test]
fn overlay_runs_have_a_colour_key_inside_the_window_at_1920() {
    overlay_key_inside(1920.0, 1080.0);
}

fn overlay_key_inside(w: f32, hh: f32) {
    let root = common::scratch(&format!("uil-overlay-{w}"));
    let session = root.join("2026-01-01_s");
    let ids = [
        "2026-December-18_Athlete_A1_001",
        "2026-December-18_Athlete_A1_002",
        "2026-December-18_Athlete_A1_003",
    ];
    let dirs: Vec<PathBuf> = [1.6, 2.0, 1.8]
        .iter()
        .zip(ids)
        .enumerate()
        .map(|(k, (v, id))| synthetic_run(&session, id, *v, k as u32 + 1))
        .collect();
    // One solved run: the solver results' table opens.
    let r = Results {
        mean_thrust_n: Some(41.5),
        ..Default::default()
    };
    std::fs::write(dirs[0].join("results.json"), r.to_json_pretty()).unwrap();
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.tab = Tab::Overlay;
    let mut h = harness_at(app, w, hh);
    wait(&mut h, "the run list", 10.0, |a| {
        a.browser.entries.len() == 3
    });
    h.state_mut().overlay.selected = dirs.clone();
    click(&mut h, "Overlay the ticked runs");
    wait(&mut h, "aligned runs", 10.0, |a| {
        a.overlay.aligned.len() == 3
    });
    h.get_by_label("Solver results of these runs").click();
    steps(&mut h, 4);
    for id in ids {
        assert!(
            h.query_all_by_label_contains(id).next().is_none(),
            "the screen names a run by its folder {id}"
        );
    }
    for v in ["1.6", "2", "1.8"] {
        let label = format!("A1 · v {v}");
        let swatches: Vec<egui::Rect> = h
            .query_all_by_label(&format!("colour of {label}"))
            .map(|n| n.rect())
            .collect();
        // The key above the plots, the race table, the results' header.
        assert_eq!(swatches.len(), 3, "{label}: {swatches:?}");
        for r in swatches {
            assert!(inside(r, w, hh), "{label}'s swatch at {r:?} is cut off");
        }
        let labels: Vec<egui::Rect> = h.query_all_by_label(&label).map(|n| n.rect()).collect();
        assert!(labels.len() >= 3, "{label}: {labels:?}");
        for r in labels {
            assert!(inside(r, w, hh), "{label} at {r:?} is cut off");
        }
    }
    // The fastest run is named so in the headline.
    assert!(
        h.query_all_by_label_contains("A1 · v 2 reaches 15 m first")
            .next()
            .is_some()
    );
    // The results table's last figure row is inside the window too.
    let last = poolside::run::results::Figure::HEADLINE
        .last()
        .unwrap()
        .label();
    let r = rect_of(&h, last);
    assert!(inside(r, w, hh), "{last} at {r:?}");
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

/// A selectable label shows its selection as "toggled" to assistive
/// technology.
fn selected(n: &egui_kittest::Node<'_>) -> bool {
    n.accesskit_node().toggled() == Some(egui::accesskit::Toggled::True)
}

/// The kick review: with a result the table lists the solver's 33 kicks
/// (not the velocity's), says so, gives times from the run's start, marks
/// an activity over 1 with its meaning; it follows the cursor (the
/// current kick highlighted and scrolled into view) and a click on a row
/// moves the cursor to that kick's start.
#[test]
fn the_kick_table_lists_the_solvers_kicks_and_follows_the_cursor() {
    let root = common::scratch("uil-kicks");
    let dir = synthetic_run(&root.join("2026-01-01_s"), "R-kicks", 1.8, 1);
    let kick = |i: usize| {
        let start = 100.5 + i as f64 * 0.33;
        KickRow {
            index: i,
            start_s: start,
            end_s: start + 0.33,
            duration_s: 0.33,
            frequency_hz: Some(3.03),
            mean_velocity_m_s: Some(1.8),
            mean_thrust_n: Some(40.0 + i as f64),
            mean_max_activity: Some(if i == 7 { 1.89 } else { 0.4 }),
            ..Default::default()
        }
    };
    let r = Results {
        kick_count: 33,
        kicks: (0..33).map(kick).collect(),
        ..Default::default()
    };
    std::fs::write(dir.join("results.json"), r.to_json_pretty()).unwrap();
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.open_in_feedback(dir.clone());
    let mut h = harness_at(app, 1280.0, 800.0);
    wait(&mut h, "the results", 10.0, |a| {
        a.feedback.run.is_some() && !a.feedback.results.stored.is_empty()
    });
    steps(&mut h, 4);
    let velocity_kicks = h.state().feedback.run.as_ref().unwrap().kicks.len();
    assert_ne!(velocity_kicks, 33, "the test needs two different counts");
    assert!(h.query_by_label("Kicks (33)").is_some());
    assert!(
        h.query_all_by_label_contains("from the solver's result")
            .next()
            .is_some()
    );
    assert!(
        h.query_all_by_label_contains("over 1 the muscles would need more than their strength")
            .next()
            .is_some()
    );
    assert!(
        h.query_by_label("largest activity\n(× max strength)")
            .is_some()
    );
    // Kick 8 starts 100.5 + 7 × 0.33 s on the session clock: 2.81 s after
    // the run's start at 100 s.
    assert!(h.query_by_label("2.81").is_some(), "no time from the start");
    assert!(h.query_by_label("102.81").is_none(), "a session time shown");
    assert!(h.query_by_label("1.89").is_some());
    // The cursor in kick 30: its row is selected and scrolled into view.
    let table_bottom = h.query_by_label("Kicks (33)").unwrap().rect().min.y;
    h.state_mut().feedback.traces.cursor_s = 100.5 + 29.5 * 0.33;
    steps(&mut h, 6);
    let row = h.get_by_label("#30");
    assert!(selected(&row), "#30 not highlighted");
    let r = row.rect();
    assert!(
        r.min.y > table_bottom && r.max.y < 800.0,
        "#30 at {r:?} is not in view"
    );
    assert!(!selected(&h.get_by_label("#29")));
    // Back in kick 7 (the table scrolls there), a click on kick 5's row
    // moves the cursor to its start.
    h.state_mut().feedback.traces.cursor_s = 100.5 + 6.5 * 0.33;
    steps(&mut h, 6);
    assert!(selected(&h.get_by_label("#7")));
    let r5 = h.get_by_label("#5").rect();
    assert!(r5.min.y > table_bottom && r5.max.y < 800.0, "#5 at {r5:?}");
    h.get_by_label("#5").click();
    steps(&mut h, 3);
    let c = h.state().feedback.traces.cursor_s;
    assert!((c - (100.5 + 4.0 * 0.33)).abs() < 1e-9, "cursor at {c}");
    assert!(selected(&h.get_by_label("#5")));
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}
