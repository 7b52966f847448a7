//! UI tests, headless (egui_kittest, no GPU, no display): the run state
//! machine through the buttons on the simulated rig, the calibration
//! wizard's accept and reject paths (198.5 N for 20 kg rejected, 196.4 N
//! accepted), the overlay of three runs, the cursor–frame link, exports.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use poolside::acquisition::units::{DEFAULT_G_M_S2, ForceCalibration, Verification};
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::state::RunState;
use poolside::run::store::{RunMeta, RunStatus, SyncCheck};
use poolside::station::controller::CalibrationOutcome;
use poolside::ui::app::{App, Tab};
use poolside::ui::calibration::Stage;
use poolside::ui::settings::Settings;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use ui_helpers::{click, enabled, harness, rig_up, wait};

fn settings(root: &Path) -> Settings {
    ui_helpers::test_settings(root)
}

#[test]
fn run_state_machine_through_the_buttons() {
    let root = common::scratch("ui-run");
    let app = App::new(&egui::Context::default(), settings(&root), true);
    let mut h = harness(app);
    rig_up(&mut h);
    let buttons = [
        "Calibrate",
        "Acquire Zero",
        "Arm",
        "Trigger",
        "Stop",
        "Reset",
    ];
    let state_of = |h: &Harness<'static, App>| -> Vec<bool> {
        buttons.iter().map(|b| enabled(h, b)).collect()
    };
    // Idle: Calibrate, Acquire Zero, Arm (iDAQ's order).
    assert_eq!(state_of(&h), [true, true, true, false, false, false]);
    click(&mut h, "Acquire Zero");
    wait(&mut h, "zeroed", 10.0, |a| {
        a.run_state == RunState::Zeroed && a.busy.is_none()
    });
    click(&mut h, "Arm");
    wait(&mut h, "armed", 5.0, |a| a.run_state == RunState::Armed);
    assert_eq!(state_of(&h), [false, true, false, true, false, true]);
    // The emergency-stop reminder is up for an armed run.
    assert!(
        h.query_all_by_label_contains("EMERGENCY STOP")
            .next()
            .is_some()
    );
    click(&mut h, "Trigger");
    wait(&mut h, "recording", 10.0, |a| {
        a.run_state == RunState::Recording
    });
    assert_eq!(state_of(&h), [false, false, false, false, true, false]);
    // Record a little with live traces flowing.
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(3) {
        h.step();
        std::thread::sleep(Duration::from_millis(15));
    }
    assert!(h.state().operator.live.t.len() > 100, "live trace empty");
    // Four simulated Shimmer3s stream with the run: status and live traces.
    wait(&mut h, "four IMUs streaming", 30.0, |a| {
        a.status.imus.len() == 4 && a.status.imus.iter().all(|m| m.packets > 200)
    });
    let live = h.state().imu_live.clone().expect("IMU live traces");
    assert_eq!(live.lock().unwrap().rotation_deg.len(), 4);
    assert!(h.query_all_by_label_contains("IMU shank").next().is_some());
    click(&mut h, "Stop");
    wait(&mut h, "stopped and opened", 30.0, |a| {
        a.run_state == RunState::Stopped && a.last_run_data.is_some() && a.busy.is_none()
    });
    assert_eq!(state_of(&h), [false, false, false, false, false, true]);
    let dir = h.state().last_run.clone().unwrap();
    let meta = RunMeta::load(&dir).unwrap();
    assert_eq!(meta.status, RunStatus::Complete);
    assert_eq!(meta.athlete_id, "T1");
    assert!(meta.duration_s > 2.5, "{}", meta.duration_s);
    assert!(meta.video.as_ref().is_some_and(|v| v.frames > 50));
    let imu = poolside::run::imu::ImuSummary::load(&dir).expect("imu.json");
    assert_eq!(imu.sensors.len(), 4, "{imu:?}");
    // The stopped run is ready on the feedback screen too.
    wait(&mut h, "feedback loaded", 20.0, |a| {
        a.feedback.run.is_some()
    });
    click(&mut h, "Reset");
    wait(&mut h, "idle", 5.0, |a| a.run_state == RunState::Idle);
    assert_eq!(state_of(&h), [true, true, true, false, false, false]);
    // Feedback: the video and a cursor, the frame nearest it.
    h.state_mut().tab = Tab::Feedback;
    wait(&mut h, "a decoded frame", 10.0, |a| {
        a.feedback.shown_frame.is_some() && a.feedback.shown_frame == a.feedback.wanted_frame
    });
    // The cursor starts at the run's first sample; the frame shown is the
    // one nearest it on the LED-corrected clock (frame 0 or 1, as the
    // latency falls), and its label says so.
    let wanted = h.state().feedback.wanted_frame.unwrap();
    assert!(wanted <= 2, "{wanted}");
    let label = format!("frame {wanted} / ");
    assert!(
        h.query_all_by_label_contains(&label).next().is_some(),
        "no label '{label}'"
    );
    // The run was queued for the solver at Stop; its results land on the
    // feedback screen (headline figures and the thrust trace) while the
    // screen stays live.
    wait(&mut h, "the solve after Stop", 120.0, |a| {
        a.solves.iter().any(|t| !t.active()) && a.feedback.results.series.is_some()
    });
    let task = h.state().solves[0].clone();
    println!(
        "solve after Stop: {:?} in {:.2} s",
        task.state,
        task.took_s.unwrap_or(f64::NAN)
    );
    assert!(
        matches!(task.state, poolside::ui::solver::TaskState::Done { .. }),
        "{:?}",
        task.state
    );
    assert!(dir.join("results.json").exists());
    // The thrust row is drawn (it may be scrolled below the window at this
    // size, so its plot is looked for in the rows drawn, not the labels).
    assert!(
        h.state()
            .feedback
            .traces
            .rows_drawn
            .iter()
            .any(|r| r.id == "thrust"),
        "no thrust row: {:?}",
        h.state()
            .feedback
            .traces
            .rows_drawn
            .iter()
            .map(|r| &r.id)
            .collect::<Vec<_>>()
    );
    assert!(
        h.query_all_by_label_contains("propulsive efficiency")
            .next()
            .is_some()
    );
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

fn run_wizard(h: &mut Harness<'static, App>, rig_kg: f64) -> CalibrationOutcome {
    h.state_mut().tab = Tab::Calibration;
    h.state_mut().calib.demo_rig_kg = Some(rig_kg);
    h.step();
    click(h, "Start calibration");
    let t = Instant::now();
    loop {
        assert!(t.elapsed() < Duration::from_secs(40), "wizard stuck");
        if let Stage::Done(o) = &h.state().calib.stage
            && h.state().busy.is_none()
        {
            let o = (**o).clone();
            h.step();
            return o;
        }
        if let Stage::Failed(e) = &h.state().calib.stage {
            panic!("calibration failed: {e}");
        }
        if h.query_by_label("Done").is_some() {
            h.get_by_label("Done").click();
        }
        h.step();
        std::thread::sleep(Duration::from_millis(15));
    }
}

#[test]
fn calibration_wizard_rejects_and_accepts_on_the_simulated_rig() {
    let root = common::scratch("ui-cal");
    let app = App::new(&egui::Context::default(), settings(&root), true);
    let mut h = harness(app);
    rig_up(&mut h);
    // The weight on the rig reads 198.5 N instead of 196.2 N: rejected.
    let o = run_wizard(&mut h, 198.5 / DEFAULT_G_M_S2);
    assert!(!o.verification.accepted, "{:?}", o.verification);
    assert!(
        (o.verification.measured_n - 198.5).abs() < 0.6,
        "{:?}",
        o.verification
    );
    assert!(o.saved_to.is_none());
    assert!(
        h.query_all_by_label_contains("verification rejected: read 19")
            .next()
            .is_some()
    );
    assert!(
        h.query_all_by_label_contains("limit ±0.5 %")
            .next()
            .is_some()
    );
    assert!(
        h.query_all_by_label_contains("Repeat the calibration")
            .next()
            .is_some()
    );
    // Repeat; now 196.4 N: accepted, saved, used.
    let o = run_wizard(&mut h, 196.4 / DEFAULT_G_M_S2);
    assert!(o.verification.accepted, "{:?}", o.verification);
    let saved = o.saved_to.clone().expect("saved");
    assert!(saved.exists());
    assert!(ForceCalibration::load(&saved).is_ok());
    assert!(
        h.query_all_by_label_contains("verification accepted")
            .next()
            .is_some()
    );
    assert!(h.query_all_by_label_contains("Saved to").next().is_some());
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

fn outcome(measured_n: f64) -> CalibrationOutcome {
    CalibrationOutcome {
        calibration: ForceCalibration::nominal(),
        verification: Verification::check(measured_n, 20.0, DEFAULT_G_M_S2),
        saved_to: None,
    }
}

#[test]
fn wizard_shows_the_exact_figures_of_the_issue() {
    let root = common::scratch("ui-cal-exact");
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.tab = Tab::Calibration;
    app.calib.on_outcome(outcome(198.5));
    let mut h = harness(app);
    h.step();
    h.step();
    assert!(
        h.query_by_label_contains(
            "verification rejected: read 198.5 N but the weight gives 196.2 N (+1.17 %, limit ±0.5 %)"
        )
        .is_some()
    );
    assert!(
        h.query_all_by_label_contains("Not saved. Repeat the calibration")
            .next()
            .is_some()
    );
    h.state_mut().calib.on_outcome(outcome(196.4));
    h.step();
    h.step();
    assert!(
        h.query_all_by_label_contains("verification accepted: 196.4 N for 196.2 N expected")
            .next()
            .is_some()
    );
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

/// A run folder with signals at constant velocity `v` and an LED flash.
fn synthetic_run(session: &Path, name: &str, v: f64, led_at: f64) -> PathBuf {
    let dir = session.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let sig = ui_helpers::swim_signals(v, 0.0, Some(led_at));
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    let meta = RunMeta {
        run_id: name.into(),
        athlete_id: "A1".into(),
        session: "2026-01-01_s".into(),
        description: format!("v {v}"),
        status: RunStatus::Complete,
        created_wall: format!("2026-01-01T10:00:{:02}Z", (v * 10.0) as u32),
        duration_s: 12.0,
        ..Default::default()
    };
    meta.save(&dir).unwrap();
    dir
}

#[test]
fn overlay_of_three_runs_names_the_first_to_15_m() {
    let root = common::scratch("ui-overlay");
    let session = root.join("2026-01-01_s");
    synthetic_run(&session, "R-slow", 1.6, 1.0);
    synthetic_run(&session, "R-fast", 2.0, 2.0);
    synthetic_run(&session, "R-mid", 1.8, 0.5);
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.tab = Tab::Overlay;
    let mut h = harness(app);
    wait(&mut h, "the run list", 10.0, |a| {
        a.browser.entries.len() == 3
    });
    // The list names runs by athlete and description ("v 1.6").
    for n in ["v 1.6 ·", "v 2 ·", "v 1.8 ·"] {
        h.get_by_label_contains(n).click();
        h.step();
    }
    h.step();
    assert_eq!(h.state().overlay.selected.len(), 3);
    click(&mut h, "Overlay the ticked runs");
    wait(&mut h, "aligned runs", 10.0, |a| {
        a.overlay.aligned.len() == 3
    });
    let r = h.state().overlay.ranking.clone();
    let names: Vec<&str> = r.iter().map(|x| x.0.as_str()).collect();
    assert_eq!(names, ["R-fast", "R-mid", "R-slow"]);
    let (t_fast, t_mid) = (r[0].1.unwrap(), r[1].1.unwrap());
    assert!((t_fast - 7.5).abs() < 0.1, "{t_fast}");
    assert!((t_mid - 15.0 / 1.8).abs() < 0.1, "{t_mid}");
    // The screen names runs by athlete and description (run.json's "v 2").
    let verdict = format!(
        "A1 · v 2 reaches 15 m first ({t_fast:.3} s), {:.3} s ahead of A1 · v 1.8",
        t_mid - t_fast
    );
    assert!(h.query_by_label(&verdict).is_some(), "no label {verdict}");
    // Aligned on the first LED flash: times count from each run's flash.
    h.state_mut().overlay.align_on = poolside::ui::overlay::AlignOn::FirstLed;
    h.step();
    h.step();
    let a = &h.state().overlay.aligned;
    let fast = a.iter().find(|x| x.name == "R-fast").unwrap();
    assert!((fast.t[0] + 2.0).abs() < 0.01, "{}", fast.t[0]);
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

/// A run with a short video whose frames carry their index in brightness,
/// stamped irregularly, and an LED offset of +30 ms in run.json.
fn run_with_video(session: &Path) -> (PathBuf, Vec<f64>) {
    use poolside::protocol::image::RgbImage;
    use poolside::video::avi::AviWriter;
    let dir = synthetic_run(session, "R-video", 1.8, 1.0);
    let mut w = AviWriter::create(&dir.join("video.avi"), 64, 48, 50, 1).unwrap();
    let mut csv = String::from("frame,camera_index,t_s\n");
    let mut stamps = Vec::new();
    for i in 0..200usize {
        // 50 fps with jitter, all on the session clock (DAQ starts at 100 s).
        let t = 100.0 + i as f64 * 0.02 + if i % 3 == 0 { 0.004 } else { 0.0 };
        let mut img = RgbImage::new(64, 48);
        for y in 0..48 {
            for x in 0..64 {
                img.set(x, y, [i as u8, 0, 0]);
            }
        }
        w.push(&img.encode_jpeg(90).unwrap()).unwrap();
        csv.push_str(&format!("{i},{i},{t:.6}\n"));
        stamps.push(t);
    }
    w.finish().unwrap();
    std::fs::write(dir.join("video_frames.csv"), csv).unwrap();
    let mut m = RunMeta::load(&dir).unwrap();
    m.sync = SyncCheck {
        verified: true,
        reason: String::new(),
        offset_mean_ms: Some(30.0),
        offset_sd_ms: Some(0.5),
        edges_used: 8,
    };
    m.save(&dir).unwrap();
    (dir, stamps)
}

#[test]
fn cursor_shows_the_frame_nearest_in_time() {
    let root = common::scratch("ui-cursor");
    let (dir, stamps) = run_with_video(&root.join("2026-01-01_s"));
    let corrected: Vec<f64> = stamps.iter().map(|t| t - 0.030).collect();
    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.open_in_feedback(dir.clone());
    let mut h = harness(app);
    wait(&mut h, "the run", 10.0, |a| a.feedback.run.is_some());
    for cursor in [100.5, 101.013, 102.0071, 103.2] {
        h.state_mut().feedback.traces.cursor_s = cursor;
        let want = corrected
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1 - cursor).abs().total_cmp(&(b.1 - cursor).abs()))
            .map(|x| x.0)
            .unwrap();
        // Without the LED correction another frame would be nearest.
        wait(&mut h, "the frame", 10.0, |a| {
            a.feedback.wanted_frame == Some(want) && a.feedback.shown_frame == Some(want)
        });
        // Time from the run's start, the session clock beside it.
        let start = h.state().feedback.run.as_ref().unwrap().start_s();
        let label = format!(
            "frame {want} / 200 at {:.3} s from the start (session {:.3} s",
            corrected[want] - start,
            corrected[want]
        );
        assert!(
            h.query_by_label_contains(&label).is_some(),
            "no label '{label}'"
        );
    }
    // → steps one frame, space plays.
    let before = h.state().feedback.wanted_frame.unwrap();
    h.key_press(egui::Key::ArrowRight);
    h.step();
    h.step();
    assert_eq!(h.state().feedback.wanted_frame, Some(before + 1));
    h.key_press(egui::Key::Space);
    h.step();
    assert!(h.state().feedback.playback.playing);
    // No solver results yet.
    assert!(h.query_by_label("no solver results yet").is_some());
    // Results written by another tool are picked up.
    std::fs::write(dir.join("results.json"), r#"{"mean_thrust_n": 41.5}"#).unwrap();
    h.state_mut().feedback.results_checked = None;
    wait(&mut h, "the results", 10.0, |a| {
        !a.feedback.results.stored.is_empty()
    });
    h.step();
    assert!(h.query_by_label_contains("41.5 N").is_some());
    // The digitiser on the same run: ten clicks set frame 0's points in
    // body order and move to frame 1; undo takes the last back; saved and
    // reopened, the points are the same.
    h.state_mut().tab = Tab::Digitise;
    h.step();
    click(&mut h, "Digitise this run");
    assert!(h.query_by_label_contains("frame 0 / 200").is_some());
    for k in 0..10 {
        h.state_mut().digitiser.click([3.0 + k as f64, 20.5]);
    }
    h.step();
    assert_eq!(h.state().digitiser.frame, 1);
    assert!(h.query_by_label_contains("frame 1 / 200").is_some());
    h.state_mut().digitiser.click([7.0, 8.0]);
    click(&mut h, "Undo");
    let st = &h.state().digitiser;
    assert_eq!((st.frame, st.landmark), (1, 0));
    let pts = st.dig.as_ref().unwrap().series.points[0];
    assert!(st.dig.as_ref().unwrap().series.points[1][0][0].is_nan());
    click(&mut h, "Save");
    assert!(dir.join("digitised.csv").exists());
    let frame_t = h.state().feedback.run.as_ref().unwrap().frame_t.clone();
    h.state_mut().digitiser.start(dir.clone(), &frame_t);
    let back = h.state().digitiser.dig.as_ref().unwrap().series.points[0];
    for (a, b) in pts.iter().zip(&back) {
        assert!((a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3);
    }
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn exports_png_svg_and_spreadsheet() {
    use calamine::{Reader, Xlsx, open_workbook};
    let root = common::scratch("ui-export");
    let session = root.join("2026-01-01_s");
    let (dir, _) = run_with_video(&session);
    synthetic_run(&session, "R-two", 2.0, 1.0);
    // A solved run carries its headline results into the spreadsheet.
    std::fs::write(
        dir.join("results.json"),
        r#"{"valid": true, "mean_thrust_n": 99.1, "propulsive_efficiency": 0.174}"#,
    )
    .unwrap();
    let run = poolside::ui::rundata::load_run(&dir).unwrap();
    let fig = poolside::ui::export::FeedbackFigure::of(&run, 101.0, Some((101.0, 105.0)));
    let out = root.join("exports");
    let files = fig.export(&out).unwrap();
    let png = std::fs::read(&files[0]).unwrap();
    // PNG header: width and height, big-endian, at bytes 16..24.
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let hgt = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert!(w >= 1920, "{w}");
    assert!(hgt >= 1000, "{hgt}");
    let svg = std::fs::read_to_string(&files[1]).unwrap();
    for label in ["time (s)", "velocity (m/s)", "total force (N)"] {
        assert!(svg.contains(label), "SVG lacks {label}");
    }
    let entries = poolside::ui::browser::scan(&root);
    assert_eq!(entries.len(), 2);
    let x = out.join("runs.xlsx");
    poolside::ui::export::database_xlsx(&entries, &x).unwrap();
    let mut wb: Xlsx<_> = open_workbook(&x).unwrap();
    let range = wb.worksheet_range("runs").unwrap();
    assert_eq!(range.height(), 3, "header + one row per run");
    let header: Vec<String> = range
        .rows()
        .next()
        .unwrap()
        .iter()
        .map(|c| c.to_string())
        .collect();
    assert_eq!(header[1], "run");
    assert_eq!(header[9], "mean velocity (m/s)");
    let runs: Vec<String> = range.rows().skip(1).map(|r| r[1].to_string()).collect();
    assert!(runs.contains(&"R-video".to_string()) && runs.contains(&"R-two".to_string()));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (ct, ce) = (col("mean thrust (N)"), col("propulsive efficiency"));
    for r in range.rows().skip(1) {
        let solved = r[1] == "R-video";
        assert_eq!(r[ct].to_string(), if solved { "99.1" } else { "" });
        assert_eq!(r[ce].to_string(), if solved { "0.174" } else { "" });
    }
    let csv = poolside::ui::export::run_csv(&dir, "R-video", &out).unwrap();
    assert!(
        std::fs::read_to_string(&csv[0])
            .unwrap()
            .starts_with("t_s,")
    );
    // The results CSV carries the verdict (this hand-written v1 file has no
    // checks behind it: questionable).
    let res = std::fs::read_to_string(&csv[1]).unwrap();
    assert!(
        res.contains("\"mean thrust (N)\",99.1,questionable"),
        "{res}"
    );
    // The clip is in → out with the data burned in (tests/clip.rs checks
    // it); here the whole run's 200 frames.
    let spec = poolside::video::clip::ClipSpec::new(-1.0, 20.0);
    let clip = poolside::ui::export::video_clip(&dir, "R-video", &out, spec, false).unwrap();
    let r = poolside::video::avi::AviReader::open(&clip[0]).unwrap();
    assert_eq!(r.frame_count(), 200);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn settings_round_trip_through_storage_values() {
    let mut s = Settings {
        athlete_id: "X9".into(),
        ..Default::default()
    };
    s.tow_speed_m_s = Some(1.9);
    let j = serde_json::to_string(&s).unwrap();
    let back: Settings = serde_json::from_str(&j).unwrap();
    assert_eq!(back, s);
}

/// A run whose solve failed its checks: no screen shows its thrust or
/// efficiency as a number (feedback, athlete, overlay, runs browser), and
/// no export writes them (PNG/SVG figure, results CSV, spreadsheet).
#[test]
fn a_broken_run_shows_its_figures_nowhere() {
    use calamine::{Reader, Xlsx, open_workbook};
    use poolside::model::quality::Verdict;
    use poolside::run::results::Results;
    let root = common::scratch("ui-broken");
    let session = root.join("2026-01-01_s");
    let (dir, _) = run_with_video(&session);
    // The real solver on kinematics with one absurd coordinate: the checks
    // find it (the rigid links and the body's extent) and say invalid.
    let mut input = poolside::bench::synthetic_solve_input(4);
    input.kinematics.points[40][poolside::body::Landmark::ToeTip.index()][1] = 1e308;
    let out = poolside::model::chain::solve_chain(&input).unwrap();
    assert_eq!(
        out.quality.verdict,
        Verdict::Invalid,
        "{:?}",
        out.quality.reasons
    );
    poolside::solve_run::write_outputs(&dir, &out).unwrap();
    // Distinctive figures to look for (the checks behind the verdict stay
    // the solver's own).
    let mut r = Results::read(&dir).unwrap();
    r.mean_thrust_n = Some(15843.25);
    r.propulsive_efficiency = Some(0.4321);
    std::fs::write(dir.join("results.json"), r.to_json_pretty()).unwrap();
    let banned = ["15843", "43.2", "0.4321"];
    let none_shown = |h: &Harness<'static, App>, screen: &str| {
        for b in banned {
            assert!(h.query_by_label_contains(b).is_none(), "{screen} shows {b}");
        }
    };

    let mut app = App::new(&egui::Context::default(), settings(&root), false);
    app.open_in_feedback(dir.clone());
    let mut h = harness(app);
    wait(&mut h, "the results", 10.0, |a| {
        !a.feedback.results.stored.is_empty()
    });
    for _ in 0..4 {
        h.step();
    }
    assert!(
        h.query_all_by_label_contains("result invalid")
            .next()
            .is_some()
    );
    none_shown(&h, "the feedback screen");
    // The athlete screen (an embedded viewport here) says only that the
    // figures are not available.
    h.state_mut().athlete.open = true;
    for _ in 0..4 {
        h.step();
    }
    assert!(
        h.query_all_by_label_contains("not available")
            .next()
            .is_some()
    );
    none_shown(&h, "the athlete screen");
    h.state_mut().athlete.open = false;
    // The overlay's results table.
    h.state_mut().tab = Tab::Overlay;
    h.state_mut().overlay.selected = vec![dir.clone()];
    let ctx = h.ctx.clone();
    h.state_mut().overlay.load_selected(&ctx);
    wait(&mut h, "the overlay", 10.0, |a| {
        !a.overlay.loaded.is_empty()
    });
    h.get_by_label("Solver results of these runs").click();
    for _ in 0..4 {
        h.step();
    }
    assert!(h.query_all_by_label_contains("invalid").next().is_some());
    none_shown(&h, "the overlay");
    // The runs browser.
    h.state_mut().tab = Tab::Browser;
    let ctx = h.ctx.clone();
    let root2 = root.clone();
    h.state_mut().browser.rescan(&root2, &ctx);
    wait(&mut h, "the run list", 10.0, |a| {
        !a.browser.entries.is_empty()
    });
    for _ in 0..4 {
        h.step();
    }
    assert!(h.query_all_by_label_contains("invalid").next().is_some());
    none_shown(&h, "the runs browser");
    drop(h);

    // Exports.
    let run = poolside::ui::rundata::load_run(&dir).unwrap();
    let fig = poolside::ui::export::FeedbackFigure::of(&run, 101.0, None);
    let out_dir = root.join("exports");
    let files = fig.export(&out_dir).unwrap();
    let svg = std::fs::read_to_string(&files[1]).unwrap();
    assert!(
        svg.contains("result invalid"),
        "the figure lacks the verdict"
    );
    for b in banned {
        assert!(!svg.contains(b), "the SVG shows {b}");
    }
    let csv = poolside::ui::export::run_csv(&dir, "R-video", &out_dir).unwrap();
    let res = std::fs::read_to_string(&csv[1]).unwrap();
    assert!(res.contains("\"mean thrust (N)\",,invalid"), "{res}");
    for b in banned {
        assert!(!res.contains(b), "the results CSV shows {b}");
    }
    let entries = poolside::ui::browser::scan(&root);
    let x = out_dir.join("runs.xlsx");
    poolside::ui::export::database_xlsx(&entries, &x).unwrap();
    let mut wb: Xlsx<_> = open_workbook(&x).unwrap();
    let range = wb.worksheet_range("runs").unwrap();
    let header: Vec<String> = range
        .rows()
        .next()
        .unwrap()
        .iter()
        .map(|c| c.to_string())
        .collect();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let row = range.rows().nth(1).unwrap();
    assert_eq!(row[col("mean thrust (N)")].to_string(), "");
    assert_eq!(row[col("propulsive efficiency")].to_string(), "");
    assert_eq!(row[col("result verdict")].to_string(), "invalid");
    let _ = std::fs::remove_dir_all(&root);
}
