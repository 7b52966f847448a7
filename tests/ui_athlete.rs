//! The athlete screen read from the pool deck (issue 15, point 7): at
//! 1920×1080 the headline digits are at least 120 px tall (as painted:
//! the text's ink, and its rect in the accessibility tree), one figure per
//! tile with its label and unit, no tile over another; at 1280×800 still
//! large and apart; the run's distance, not the cursor's; a countdown and
//! a recording light while a run goes, from the app's own run state.
//! Pixels per point are 1, so points are a 1920×1080 monitor's pixels.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use poolside::model::quality::Quality;
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::results::Results;
use poolside::run::state::{RunAction, RunState};
use poolside::run::store::{RunMeta, RunStatus, RunSummary, Signals};
use poolside::ui::app::App;
use poolside::ui::athlete::{self, AthleteFeed, AthleteState, Review};
use poolside::ui::operator::LiveTrace;
use poolside::ui::rundata::{RunData, load_run};
use poolside::ui::settings::Settings;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A run folder: 12 s at about `v` m/s, its summary as Stop writes it.
fn run_folder(session: &Path, name: &str, v: f64) -> PathBuf {
    let dir = session.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let (n, t, vel, d) = ui_helpers::swim_trace(v, 0.0);
    let sig = Signals {
        line_m: d.clone(),
        distance_m: d.clone(),
        velocity_m_s: vel.clone(),
        force_n: [vec![10.0; n], vec![10.0; n], vec![10.0; n]],
        force_total_n: vec![30.0; n],
        led: vec![false; n],
        t_s: t,
    };
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    let meta = RunMeta {
        run_id: name.into(),
        number: 7,
        athlete_id: "A1".into(),
        session: "2026-01-01_s".into(),
        description: "dolphin kick".into(),
        status: RunStatus::Complete,
        created_wall: "2026-01-01T10:00:00Z".into(),
        duration_s: 12.0,
        summary: RunSummary {
            mean_velocity_m_s: Some(vel.iter().sum::<f64>() / n as f64),
            distance_m: d.last().copied(),
            ..Default::default()
        },
        ..Default::default()
    };
    meta.save(&dir).unwrap();
    dir
}

/// A valid solve's record with distinctive figures.
fn solved() -> Results {
    Results {
        kick_frequency_hz: Some(2.05),
        mean_thrust_n: Some(41.7),
        propulsive_efficiency: Some(0.294),
        quality: Quality::from_checks(Vec::new()),
        ..Default::default()
    }
}

struct Screen {
    st: AthleteState,
    run: Option<RunData>,
    results: Option<Results>,
    live: LiveTrace,
    run_state: RunState,
    countdown_until: Option<Instant>,
    recording_since: Option<Instant>,
}

fn screen(run: Option<RunData>, size: egui::Vec2) -> Harness<'static, Screen> {
    let s = Screen {
        st: AthleteState::default(),
        results: run.as_ref().map(|_| solved()),
        run,
        live: LiveTrace::default(),
        run_state: RunState::Stopped,
        countdown_until: None,
        recording_since: None,
    };
    Harness::builder()
        .with_size(size)
        .with_pixels_per_point(1.0)
        .build_ui_state(
            |ui, s: &mut Screen| {
                let Screen {
                    st,
                    run,
                    results,
                    live,
                    run_state,
                    countdown_until,
                    recording_since,
                } = s;
                let feed = AthleteFeed {
                    athlete_id: "A1",
                    run_state: *run_state,
                    countdown_until: *countdown_until,
                    recording_since: *recording_since,
                    live_trace: live,
                    last_run: None,
                    review: run.as_ref().map(|r| Review {
                        run: r,
                        // The cursor at the run's start: its distance is 0.
                        cursor_s: r.start_s(),
                        results: results.as_ref(),
                        series: None,
                        solving: false,
                    }),
                    texture: None,
                };
                egui::CentralPanel::default().show(ui, |ui| athlete::show(ui, st, &feed));
            },
            s,
        )
}

/// Every text painted this frame: its string, its rect and its ink's
/// rect (the glyphs' meshes), screen points.
fn painted_texts(out: &egui::FullOutput) -> Vec<(String, egui::Rect, egui::Rect)> {
    fn walk(s: &egui::Shape, v: &mut Vec<(String, egui::Rect, egui::Rect)>) {
        match s {
            egui::Shape::Text(t) => v.push((
                t.galley.text().to_string(),
                t.galley.rect.translate(t.pos.to_vec2()),
                t.galley.mesh_bounds.translate(t.pos.to_vec2()),
            )),
            egui::Shape::Vec(xs) => xs.iter().for_each(|x| walk(x, v)),
            _ => {}
        }
    }
    let mut v = Vec::new();
    for c in &out.shapes {
        walk(&c.shape, &mut v);
    }
    v
}

/// The tiles' (label, value, unit) texts as the run gives them.
fn expected(run: &RunData) -> Vec<(&'static str, String, &'static str)> {
    let s = &run.meta.summary;
    vec![
        (
            "mean velocity",
            format!("{:.2}", s.mean_velocity_m_s.unwrap()),
            "m/s",
        ),
        ("distance", format!("{:.1}", s.distance_m.unwrap()), "m"),
        ("kick frequency", "2.05".into(), "Hz"),
        ("mean thrust", "41.7".into(), "N"),
        ("efficiency η_P", "29.4".into(), "%"),
    ]
}

/// Checks the tiles at one window size; returns the smallest digit ink
/// height and text rect height, px.
fn check_tiles(size: egui::Vec2) -> (f32, f32) {
    let root = common::scratch(&format!("ui-athlete-{}", size.x));
    let dir = run_folder(&root.join("2026-01-01_s"), "R-athlete", 1.83);
    let run = load_run(&dir).unwrap();
    let want = expected(&run);
    let mut h = screen(Some(run), size);
    h.run_steps(3);
    let texts = painted_texts(h.output());
    let window = egui::Rect::from_min_size(egui::Pos2::ZERO, size);
    let (mut min_ink, mut min_rect) = (f32::INFINITY, f32::INFINITY);
    let mut boxes = Vec::new();
    for (label, value, unit) in &want {
        // The value, painted once, and the same text in the tree.
        // (The plot's tick labels are small and may read the same.)
        let v: Vec<_> = texts
            .iter()
            .filter(|t| &t.0 == value && t.1.height() > 40.0)
            .collect();
        assert_eq!(
            v.len(),
            1,
            "{label}: value {value} painted {} times",
            v.len()
        );
        let (_, rect, ink) = v[0];
        let node = h.get_by_label(value).rect();
        assert!(
            (node.height() - rect.height()).abs() < 1.0,
            "{label}: the tree's rect {node:?} is the painted text's {rect:?}"
        );
        min_ink = min_ink.min(ink.height());
        min_rect = min_rect.min(rect.height());
        // Its label above it and its unit on the label's row, in one tile.
        let l = texts
            .iter()
            .find(|t| t.0 == *label)
            .unwrap_or_else(|| panic!("no label {label}"));
        let u = texts
            .iter()
            .filter(|t| t.0 == *unit)
            .min_by(|a, b| {
                let d = |r: &egui::Rect| (r.center().y - l.1.center().y).abs();
                d(&a.1).total_cmp(&d(&b.1))
            })
            .unwrap_or_else(|| panic!("no unit {unit}"));
        assert!(
            l.1.bottom() <= rect.top() + 1.0,
            "{label} sits above {value}"
        );
        assert!(
            (u.1.center().y - l.1.center().y).abs() < 2.0 && u.1.left() > l.1.right(),
            "{unit} {:?} is right of {label} {:?}",
            u.1,
            l.1
        );
        let tile = rect.union(l.1).union(u.1);
        assert!(
            window.contains_rect(tile),
            "{label}'s tile {tile:?} is off the window"
        );
        boxes.push((label, tile));
    }
    for (i, (a, ra)) in boxes.iter().enumerate() {
        for (b, rb) in &boxes[i + 1..] {
            assert!(
                !ra.intersects(*rb),
                "tiles {a} {ra:?} and {b} {rb:?} overlap"
            );
        }
    }
    // Distance is the run's (about 22 m), not the cursor's at the start.
    assert!(h.query_by_label("0.0").is_none());
    println!(
        "{}×{}: value font {:.0} pt, digits' ink ≥ {min_ink:.0} px, text rect ≥ {min_rect:.0} px",
        size.x,
        size.y,
        h.state().st.value_size
    );
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
    (min_ink, min_rect)
}

#[test]
fn digits_are_120_px_tall_at_1920x1080_and_the_tiles_apart() {
    let (ink, rect) = check_tiles(egui::vec2(1920.0, 1080.0));
    // Point 7: readable at 3 m on a 24-inch screen. The digits' ink (the
    // "2" of "2.05" is a cap-height glyph) is the stricter measure.
    assert!(ink >= 120.0, "digits {ink} px tall");
    assert!(rect >= 120.0, "text rect {rect} px tall");
}

#[test]
fn tiles_stay_large_and_apart_at_1280x800() {
    let (ink, _) = check_tiles(egui::vec2(1280.0, 800.0));
    // Scaled with the window's width (1280/1920 of 120 px = 80), less a
    // tenth for the margins and gaps, which do not scale: 72 px (19 mm on
    // a 15.6-inch 1280×800 laptop, read from nearer than 3 m).
    assert!(ink >= 72.0, "digits {ink} px tall");
}

#[test]
fn the_figures_grow_with_the_window() {
    let size_at = |w: f32, hgt: f32| {
        let mut h = screen(None, egui::vec2(w, hgt));
        h.run_steps(2);
        h.state().st.value_size
    };
    let (small, big) = (size_at(1000.0, 680.0), size_at(1920.0, 1080.0));
    assert!(
        big > 1.5 * small,
        "{small} pt at 1000×680, {big} pt at 1920×1080"
    );
}

#[test]
fn countdown_then_recording_light_and_time() {
    let mut h = screen(None, egui::vec2(1920.0, 1080.0));
    h.state_mut().run_state = RunState::Countdown;
    h.state_mut().countdown_until = Some(Instant::now() + Duration::from_millis(2500));
    h.run_steps(2);
    assert!(h.query_by_label("starting in 3").is_some());
    assert!(h.query_by_label("starts in").is_some());
    let three = painted_texts(h.output())
        .into_iter()
        .find(|t| t.0 == "3")
        .expect("the countdown's 3");
    assert!(three.2.height() >= 120.0, "countdown digit {:?}", three.2);
    h.state_mut().run_state = RunState::Recording;
    h.state_mut().countdown_until = None;
    h.state_mut().recording_since = Some(Instant::now() - Duration::from_millis(5400));
    h.run_steps(2);
    assert!(h.query_by_label("REC 5 s").is_some(), "the recording light");
    assert!(h.query_by_label("time").is_some());
    assert!(
        h.query_by_label("5.4").is_some(),
        "time from the run's start"
    );
    assert!(h.query_by_label("starts in").is_none());
}

/// The app's feed: its run state drives the light, and the reviewed run
/// gives the distance tile its distance.
#[test]
fn the_app_feeds_the_run_state_and_the_runs_distance() {
    let root = common::scratch("ui-athlete-app");
    let settings = Settings {
        data_root: root.clone(),
        session_name: "2026-01-01_uitest".into(),
        athlete_id: "T1".into(),
        countdown_s: 3.0,
        zero_s: 0.3,
        ..Default::default()
    };
    // Review: a saved run on the feedback screen, its cursor at the start.
    let dir = run_folder(&root.join("2026-01-01_s"), "R-app", 1.83);
    let mut app = App::new(&egui::Context::default(), settings.clone(), false);
    app.open_in_feedback(dir.clone());
    app.athlete.open = true;
    let mut h = ui_helpers::harness(app);
    ui_helpers::wait(&mut h, "the run", 10.0, |a| a.feedback.run.is_some());
    h.run_steps(3);
    let d = RunMeta::load(&dir).unwrap().summary.distance_m.unwrap();
    assert!(
        h.query_by_label(&format!("{d:.1}")).is_some(),
        "distance {d:.1}"
    );
    assert!(h.query_by_label("not recording").is_some());
    drop(h);

    // Live: the simulated rig armed and triggered.
    let mut h = ui_helpers::harness(App::new(&egui::Context::default(), settings, true));
    ui_helpers::rig_up(&mut h);
    // Pressed as the buttons do: the embedded athlete window covers them.
    h.state_mut().athlete.open = true;
    h.state_mut().press(RunAction::Arm);
    ui_helpers::wait(&mut h, "armed", 5.0, |a| a.run_state == RunState::Armed);
    assert!(h.query_by_label("armed: wait for the start").is_some());
    h.state_mut().press(RunAction::Trigger);
    ui_helpers::wait(&mut h, "countdown", 5.0, |a| {
        a.run_state == RunState::Countdown
    });
    h.step();
    assert!(
        h.query_all_by_label_contains("starting in")
            .next()
            .is_some(),
        "the countdown on the athlete screen"
    );
    ui_helpers::wait(&mut h, "recording", 10.0, |a| {
        a.run_state == RunState::Recording
    });
    h.step();
    assert!(h.query_all_by_label_contains("REC ").next().is_some());
    h.state_mut().press(RunAction::Stop);
    ui_helpers::wait(&mut h, "stopped", 20.0, |a| {
        a.run_state == RunState::Stopped
    });
    drop(h);
    let _ = std::fs::remove_dir_all(&root);
}
