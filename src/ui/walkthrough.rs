//! The scripted walk-through (POOLSIDE_WALKTHROUGH=<dir>, used by
//! scripts/walkthrough.sh for the screenshots): it drives the app as an
//! operator would, button by button, so it reaches into every panel's
//! state on purpose; nothing else does.

use super::app::{App, Tab};
use super::athlete;
use super::calibration;
use super::overlay;
use super::rundata::Job;
use crate::run::state::{RunAction, RunState};
use eframe::egui;
use std::path::PathBuf;
use std::time::Instant;

pub fn save_png(path: &std::path::Path, img: &egui::ColorImage) -> Result<(), String> {
    use plotters::prelude::*;
    let [w, h] = img.size;
    let rgb: Vec<u8> = img
        .pixels
        .iter()
        .flat_map(|p| [p.r(), p.g(), p.b()])
        .collect();
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| e.to_string())?;
    }
    let root = BitMapBackend::new(path, (w as u32, h as u32)).into_drawing_area();
    let el = BitMapElement::with_owned_buffer((0, 0), (w as u32, h as u32), rgb)
        .ok_or("bad screenshot buffer")?;
    root.draw(&el).map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// The scripted walk-through (POOLSIDE_WALKTHROUGH=<dir>): calibrate,
/// record three runs button by button, review the last on the feedback
/// screen, overlay all three, open the athlete screen, take a screenshot
/// of each, export, print the frame times and quit.
pub struct Walkthrough {
    pub dir: PathBuf,
    step: u32,
    since: Instant,
    runs_done: usize,
    pub runs: usize,
    pub record_s: f64,
}

impl Walkthrough {
    pub fn new(dir: PathBuf) -> Self {
        Self {
            dir,
            step: 0,
            since: Instant::now(),
            runs_done: 0,
            runs: 3,
            record_s: 10.0,
        }
    }
}

/// Asks for a screenshot of `viewport`; it is saved off the UI thread.
fn shot(app: &App, name: &str, viewport: egui::ViewportId) {
    let Some(w) = &app.walkthrough else { return };
    let path = w.dir.join(format!("{name}.png"));
    app.ctx().send_viewport_cmd_to(
        viewport,
        egui::ViewportCommand::Screenshot(egui::ScreenshotCallback::new(move |img| {
            std::thread::spawn(move || match save_png(&path, &img) {
                Ok(()) => eprintln!("screenshot {}", path.display()),
                Err(e) => eprintln!("screenshot {}: {e}", path.display()),
            });
        })),
    );
}

/// One step of the script (called each frame while it runs).
pub fn step(app: &mut App) {
    let Some(w) = app.walkthrough.as_ref() else {
        return;
    };
    let (step, el) = (w.step, w.since.elapsed().as_secs_f64());
    let record_s = w.record_s;
    let next = |app: &mut App| {
        if let Some(w) = app.walkthrough.as_mut() {
            w.step += 1;
            w.since = Instant::now();
        }
    };
    let goto = |app: &mut App, s: u32| {
        if let Some(w) = app.walkthrough.as_mut() {
            w.step = s;
            w.since = Instant::now();
        }
    };
    let idle = app.busy.is_none();
    let root = egui::ViewportId::ROOT;
    app.ctx().request_repaint();
    if app.athlete.open {
        app.ctx().request_repaint_of(athlete::viewport_id());
    }
    match step {
        // Devices up: calibrate with the simulated weights.
        0 if app.rig_ready() && app.status.daq_connected && el > 2.0 => {
            app.tab = Tab::Calibration;
            app.settings.calibration_record_s = 1.0;
            app.calib.auto_confirm = true;
            app.start_calibration();
            next(app);
        }
        1 if matches!(app.calib.stage, calibration::Stage::Done(_)) && idle && el > 1.0 => {
            shot(app, "calibration", root);
            next(app);
        }
        2 if el > 1.0 => {
            app.tab = Tab::Operator;
            app.settings.description = format!(
                "UUS T1 trial {}",
                app.walkthrough
                    .as_ref()
                    .map(|w| w.runs_done + 1)
                    .unwrap_or(1)
            );
            app.press(RunAction::AcquireZero);
            next(app);
        }
        3 if app.run_state == RunState::Zeroed && idle && el > 0.5 => {
            app.press(RunAction::Arm);
            next(app);
        }
        4 if app.run_state == RunState::Armed && el > 1.0 => {
            if app.walkthrough.as_ref().is_some_and(|w| w.runs_done == 0) {
                shot(app, "operator-armed", root);
            }
            app.press(RunAction::Trigger);
            next(app);
        }
        5 if app.run_state == RunState::Recording => next(app),
        6 if el > record_s * 0.75
            // The first run is short (about ten kicks), for the
            // Stop-to-results figure; the others long enough to race 15 m.
            || (app.walkthrough.as_ref().is_some_and(|w| w.runs_done == 0)
                && el > 4.5 * 0.75) =>
        {
            if app.walkthrough.as_ref().is_some_and(|w| w.runs_done == 0) {
                shot(app, "operator", root);
            }
            next(app);
        }
        7 if el > record_s * 0.25
            || (app.walkthrough.as_ref().is_some_and(|w| w.runs_done == 0) && el > 4.5 * 0.25) =>
        {
            app.press(RunAction::Stop);
            next(app);
        }
        8 if app.run_state == RunState::Stopped
            && app.last_run_data.is_some()
            && idle
            && el > 1.0 =>
        {
            if app.walkthrough.as_ref().is_some_and(|w| w.runs_done == 0)
                && let Some(r) = &app.last_run_data
            {
                let (a, b) = r.t_range();
                let (x, y) = (a + 0.3 * (b - a), a + 0.7 * (b - a));
                app.operator.traces.set_span(r, x, y);
                shot(app, "operator-stopped", root);
            }
            next(app);
        }
        9 if el > 1.0 => {
            app.press(RunAction::Reset);
            next(app);
        }
        10 if app.run_state == RunState::Idle && el > 0.5 => {
            let w = app.walkthrough.as_mut().expect("walkthrough");
            w.runs_done += 1;
            if w.runs_done < w.runs {
                goto(app, 2);
            } else {
                next(app);
            }
        }
        // Review the last run on the feedback screen, once solved.
        11 if app.feedback.run.is_some()
            && (app.feedback.results.series.is_some() || el > 60.0)
            && !app.solves.iter().any(|t| t.active()) =>
        {
            app.tab = Tab::Feedback;
            if let Some(r) = &app.feedback.run {
                let (a, b) = r.t_range();
                app.feedback.traces.cursor_s = a + 0.55 * (b - a);
                let (x, y) = (a + 0.3 * (b - a), a + 0.8 * (b - a));
                app.feedback.traces.set_span(r, x, y);
            }
            next(app);
        }
        12 if el > 1.5 && app.feedback.shown_frame == app.feedback.wanted_frame => {
            shot(app, "feedback", root);
            if let Some(r) = &app.feedback.run {
                let fig = super::export::FeedbackFigure::of(
                    r,
                    app.feedback.traces.cursor_s,
                    app.feedback.traces.span,
                )
                .with_series(r, app.feedback.results.series.as_ref());
                let out = app.settings.export_dir();
                let dir = r.dir.clone();
                let id = r.meta.run_id.clone();
                let clip = app.feedback.annotate.clip_spec(r);
                app.feedback.export = Some(Job::spawn("export", app.ctx(), move || {
                    let mut v = fig.export(&out)?;
                    v.extend(super::export::run_csv(&dir, &id, &out)?);
                    v.extend(super::export::video_clip(&dir, &id, &out, clip, false)?);
                    Ok(v)
                }));
            }
            next(app);
        }
        // Overlay the three runs.
        13 if app.feedback.export.is_none() && el > 1.0 => {
            app.tab = Tab::Overlay;
            let n = app.walkthrough.as_ref().map(|w| w.runs).unwrap_or(3);
            // The two newest runs of this session and the newest of each
            // other session (scripts/walkthrough.sh records a t2 run there).
            let session = app.settings.session_dir();
            let mut dirs: Vec<PathBuf> = Vec::new();
            for e in app.browser.entries.iter().rev() {
                let mine = e.session_dir == session;
                let taken = dirs
                    .iter()
                    .filter(|d| d.starts_with(&e.session_dir))
                    .count();
                if dirs.len() < n && taken < if mine { 2 } else { 1 } {
                    dirs.push(e.dir.clone());
                }
            }
            app.overlay.selected = dirs;
            app.overlay.align_on = overlay::AlignOn::FirstLed;
            app.overlay.load_selected(&app.ctx().clone());
            next(app);
        }
        14 if !app.overlay.aligned.is_empty() && el > 1.5 => {
            shot(app, "overlay", root);
            next(app);
        }
        15 if el > 1.0 => {
            app.tab = Tab::Browser;
            let out = app.settings.export_dir();
            let entries = app.browser.entries.clone();
            app.browser.export = Some(Job::spawn("export xlsx", app.ctx(), move || {
                std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
                let p = out.join("poolside-runs.xlsx");
                super::export::database_xlsx(&entries, &p).map(|_| vec![p])
            }));
            next(app);
        }
        16 if el > 1.5 => {
            shot(app, "browser", root);
            next(app);
        }
        // The athlete's runs across the two sessions.
        17 if el > 1.0 => {
            app.browser.filter.athlete = app.settings.athlete_id.clone();
            app.browser.show_trend = true;
            next(app);
        }
        18 if el > 1.5 => {
            shot(app, "browser-trend", root);
            next(app);
        }
        // The last run beside the one before it, aligned on the LED flash.
        19 if el > 1.0 => {
            app.browser.filter = Default::default();
            app.browser.show_trend = false;
            app.tab = Tab::Compare;
            let a = app.feedback.run.as_ref().map(|r| r.dir.clone());
            let b = app
                .browser
                .entries
                .iter()
                .rev()
                .map(|e| e.dir.clone())
                .find(|d| Some(d) != a.as_ref());
            if let Some(b) = b {
                app.compare.layout = super::compare::Layout::SideBySide;
                app.compare.open(b, &app.ctx().clone());
            }
            next(app);
        }
        20 if (app.compare.other.is_some() && app.compare.shown[1].is_some() && el > 2.0)
            || el > 20.0 =>
        {
            shot(app, "compare-side-by-side", root);
            next(app);
        }
        // A screenshot is of the frame drawn after its step: the next
        // change waits for the step after.
        21 if el > 1.0 => {
            app.compare.layout = super::compare::Layout::Superimposed;
            app.compare.opacity = 0.5;
            next(app);
        }
        22 if el > 2.0 => {
            shot(app, "compare-superimposed", root);
            next(app);
        }
        // Drawings on the video: the knee angle and the shank's length
        // from the tracked markers at the cursor, and the trajectories.
        23 if el > 1.0 => {
            app.tab = Tab::Feedback;
            draw_on_knee(app);
            next(app);
        }
        24 if el > 2.0 => {
            shot(app, "feedback-drawings", root);
            next(app);
        }
        25 if el > 1.0 => {
            app.athlete.open = true;
            app.athlete.here = true;
            eprintln!("walkthrough: athlete screen open");
            next(app);
        }
        26 if el > 3.0 => {
            shot(app, "athlete", root);
            next(app);
        }
        // Digitising the last run by hand: the cursor frame's points
        // clicked at the tracked markers, the last two still to set.
        27 if el > 1.0 => {
            app.athlete.open = false;
            app.tab = Tab::Digitise;
            digitise_at_cursor(app);
            next(app);
        }
        28 if el > 2.0 => {
            shot(app, "digitise", root);
            next(app);
        }
        // A short Monte Carlo on the last run from the Studies tab, to its
        // summary and figure.
        29 if el > 1.0 => {
            app.tab = Tab::Studies;
            start_study(app);
            next(app);
        }
        30 if (app.studies.running.is_none() && app.studies.outcome.is_some() && el > 1.5)
            || el > 180.0 =>
        {
            match &app.studies.outcome {
                Some(Ok(_)) => eprintln!("walkthrough: study done"),
                Some(Err(e)) => eprintln!("walkthrough: study failed: {e}"),
                None => eprintln!("walkthrough: study still running after 180 s"),
            }
            shot(app, "studies", root);
            next(app);
        }
        31 if el > 2.0 => {
            eprintln!("{}", app.report_timing());
            app.ctx()
                .send_viewport_cmd_to(root, egui::ViewportCommand::Close);
            next(app);
        }
        _ => {}
    }
}

/// Opens the feedback run on the Digitise tab at the cursor's frame (mid
/// run, where the tracker is steady) and clicks its landmarks at the
/// tracked markers, all but the last two.
fn digitise_at_cursor(app: &mut App) {
    use crate::body::Landmark;
    let Some(run) = app.feedback.run.as_ref() else {
        eprintln!("walkthrough: no run to digitise");
        return;
    };
    let st = &mut app.digitiser;
    st.start(run.dir.clone(), &run.frame_t);
    let Some(tracks) = app.feedback.annotate.tracks.as_ref() else {
        eprintln!("walkthrough: no tracked markers to digitise at");
        return;
    };
    let cursor_s = app.feedback.traces.cursor_s;
    let Some(f) = super::rundata::nearest_frame(&run.frame_t, cursor_s) else {
        return;
    };
    st.frame = f;
    let i = tracks
        .t_s
        .partition_point(|&x| x < run.frame_t[f])
        .min(tracks.frames().saturating_sub(1));
    for &l in &Landmark::ALL[..Landmark::ALL.len().saturating_sub(2)] {
        let p = tracks.get(i, l);
        if p[0].is_finite() && p[1].is_finite() {
            st.click(p);
        } else {
            st.landmark += 1;
        }
    }
}

/// Starts a five-repetition Monte Carlo of the feedback run, as a user
/// would by picking it and typing the option on the Studies tab.
fn start_study(app: &mut App) {
    use super::studies::StudyRequest;
    let Some(base) = app.feedback.run.as_ref().map(|r| r.dir.clone()) else {
        eprintln!("walkthrough: no run for the study");
        return;
    };
    let st = &mut app.studies;
    let Some(pick) = st.kinds.iter().position(|k| k.name == "montecarlo") else {
        return;
    };
    st.pick = pick;
    let kind = st.kinds[pick].clone();
    let flags = "--repetitions 5".to_string();
    st.flags.insert(kind.name.clone(), flags.clone());
    let req = StudyRequest {
        kind: kind.name.clone(),
        out_dir: base.join("studies").join(&kind.name),
        base_dir: base,
        flags,
        seed: st.seed,
    };
    let ctx = app.ctx().clone();
    app.studies.start(&kind, req, &ctx);
}

/// Places an angle at hip–knee–ankle and a line ankle–knee from the
/// tracked markers at the feedback cursor, and shows the trajectories.
fn draw_on_knee(app: &mut App) {
    use super::annotate::Tool;
    use crate::body::Landmark;
    let fb = &mut app.feedback;
    let Some(run) = fb.run.as_ref() else { return };
    fb.annotate.sync(run);
    let t = run.since_start_s(fb.traces.cursor_s);
    let Some(tracks) = fb.annotate.tracks.as_ref() else {
        eprintln!("walkthrough: no tracked markers to draw on");
        return;
    };
    let i = tracks
        .t_s
        .partition_point(|&x| x < fb.traces.cursor_s)
        .min(tracks.frames().saturating_sub(1));
    let [hip, knee, ankle] =
        [Landmark::Hip, Landmark::Knee, Landmark::Ankle].map(|l| tracks.get(i, l));
    if [hip, knee, ankle]
        .iter()
        .any(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        eprintln!("walkthrough: markers missing at the cursor");
        return;
    }
    let st = &mut fb.annotate;
    st.ann.trajectories.shown = true;
    st.tool = Tool::Angle;
    for p in [hip, knee, ankle] {
        st.click(p, t);
    }
    st.tool = Tool::Line;
    for p in [ankle, knee] {
        st.click(p, t);
    }
    st.tool = Tool::Off;
}
