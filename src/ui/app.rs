//! The application: owns the settings (persisted) apart from the live
//! resources (the rig worker, loaded runs, textures), routes the rig's
//! events, draws the tabs and the athlete window, keeps the frame-time
//! histogram; the scripted walk-through for screenshots is in
//! `walkthrough.rs`.

use super::athlete::{self, AthleteState};
use super::browser::{self, BrowserState};
use super::calibration::{self, CalibrationWizard};
use super::feedback::{self, FeedbackState};
use super::operator::{self, OperatorFeed, OperatorState};
use super::overlay::{self, OverlayState};
use super::panel::{Command, PanelCtx};
use super::rig::{DeviceStatus, Rig, RigCmd, RigConfig, RigEvent};
use super::rundata::{Job, RunData, load_run, poll_job};
use super::settings::{STORAGE_KEY, Settings};
use super::timing::FrameTimes;
use super::walkthrough::Walkthrough;
use crate::run::state::{RunAction, RunState};
use crate::run::store::MeanWindow;
use crate::station::recorder::LiveBuffer;
use eframe::egui;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What a press refused for the run form says (and how it is found again
/// to be dropped once the form is fixed).
const REFUSED: &str = "refused (run form)";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    Operator,
    Calibration,
    Feedback,
    Compare,
    Overlay,
    Digitise,
    Browser,
    Studies,
}

impl Tab {
    const ALL: [Tab; 8] = [
        Tab::Operator,
        Tab::Calibration,
        Tab::Feedback,
        Tab::Compare,
        Tab::Overlay,
        Tab::Digitise,
        Tab::Browser,
        Tab::Studies,
    ];
    fn label(self) -> &'static str {
        match self {
            Tab::Operator => "Operator",
            Tab::Calibration => "Calibration",
            Tab::Feedback => "Feedback",
            Tab::Compare => "Compare",
            Tab::Overlay => "Overlay",
            Tab::Digitise => "Digitise",
            Tab::Browser => "Runs",
            Tab::Studies => "Studies",
        }
    }
}

/// The app: the saved settings apart from the live resources, the
/// session as the rig reports it, and each panel's own state. The fields
/// the UI tests read are public; the rest are the `ui` module's.
pub struct App {
    /// Saved between launches (eframe storage, `serde(default)`).
    pub(super) settings: Settings,
    /// Threads, channels and background jobs: never saved.
    res: Resources,
    /// The script that drives the app for screenshots, if asked for.
    pub(super) walkthrough: Option<Walkthrough>,
    // The session as the rig reports it.
    simulated: bool,
    pub run_state: RunState,
    pub busy: Option<String>,
    countdown_until: Option<Instant>,
    recording_since: Option<Instant>,
    pub status: DeviceStatus,
    /// The status bar's messages (true: an error), newest last.
    pub messages: VecDeque<(bool, String)>,
    /// The recording IMUs' live traces.
    pub imu_live: Option<crate::station::imu::SharedImuLive>,
    /// A write failed in the last run (the banner on the operator screen,
    /// until the next run starts).
    pub write_failure: Option<crate::run::disk::WriteFailure>,
    /// The last stopped run's folder, and its data once loaded.
    pub last_run: Option<PathBuf>,
    pub last_run_data: Option<RunData>,
    pub solves: Vec<super::solver::SolveTask>,
    /// When the last Stop was pressed (the auto solve counts from it).
    stop_pressed: Option<Instant>,
    /// A run just stopped whose operator-screen load and runs-list rescan
    /// wait for its auto-solve.
    after_stop: Option<PathBuf>,
    /// A stop signal (SIGINT/SIGTERM) and whether a run was recording then:
    /// the run is stopped as by Stop, marked cut, and the window closes.
    signal_stop: Option<(i32, bool)>,
    /// The run a stop signal ended is saved and marked.
    pub signal_run_saved: bool,
    timing: FrameTimes,
    // Each panel's own state.
    pub tab: Tab,
    pub operator: OperatorState,
    pub calib: CalibrationWizard,
    pub feedback: FeedbackState,
    /// The compare screen (its run A is the feedback screen's run).
    pub compare: super::compare::CompareState,
    pub overlay: OverlayState,
    pub browser: BrowserState,
    pub athlete: AthleteState,
    pub digitiser: super::digitiser::DigitiserState,
    /// The Studies tab (studies run on their own thread).
    pub studies: super::studies::StudiesState,
    /// What the panels asked for this frame (applied after they ran).
    commands: Vec<Command>,
}

/// The live resources: threads, channels and jobs (nothing here is saved).
struct Resources {
    /// The rig thread: devices, recorder and run controller.
    rig: Option<Rig>,
    /// The recorder's live buffer, once the devices are up.
    live: Option<Arc<Mutex<LiveBuffer>>>,
    /// The background solver.
    solver: Option<crate::solve_run::queue::SolverQueue>,
    last_run_job: Option<Job<Result<RunData, String>>>,
    mean_job: Option<Job<Result<MeanWindow, String>>>,
    ctx: egui::Context,
}

/// The panels' view of the session, borrowed field by field from the app
/// so that it can sit beside a `&mut` to one panel's own state.
macro_rules! panel_ctx {
    ($app:ident) => {
        PanelCtx {
            settings: &mut $app.settings,
            run_state: $app.run_state,
            busy: $app.busy.as_deref(),
            has_rig: $app.res.rig.is_some(),
            rig_ready: $app.res.rig.is_some() && $app.res.live.is_some(),
            simulated: $app.simulated,
            status: &$app.status,
            solves: &$app.solves,
            out: &mut $app.commands,
        }
    };
}

impl App {
    /// The app on `ctx`; `start_rig` brings up the devices (simulated in
    /// demo mode) on the rig thread.
    pub fn new(ctx: &egui::Context, settings: Settings, start_rig: bool) -> Self {
        let mut app = Self {
            settings,
            res: Resources {
                rig: None,
                live: None,
                solver: Some(super::solver::new_queue(ctx)),
                last_run_job: None,
                mean_job: None,
                ctx: ctx.clone(),
            },
            walkthrough: None,
            simulated: false,
            run_state: RunState::Idle,
            busy: None,
            countdown_until: None,
            recording_since: None,
            status: DeviceStatus::default(),
            messages: VecDeque::new(),
            imu_live: None,
            write_failure: None,
            last_run: None,
            last_run_data: None,
            solves: Vec::new(),
            stop_pressed: None,
            after_stop: None,
            signal_stop: None,
            signal_run_saved: false,
            timing: FrameTimes::default(),
            tab: Tab::Operator,
            operator: OperatorState::new(ctx),
            calib: CalibrationWizard::default(),
            feedback: FeedbackState::default(),
            compare: Default::default(),
            overlay: OverlayState::default(),
            browser: BrowserState::default(),
            athlete: AthleteState::default(),
            digitiser: Default::default(),
            studies: Default::default(),
            commands: Vec::new(),
        };
        if start_rig {
            app.start_rig();
        }
        app
    }

    /// From eframe: settings from storage (missing fields take defaults).
    pub fn from_creation(cc: &eframe::CreationContext<'_>) -> Self {
        let mut settings: Settings = cc
            .storage
            .and_then(|s| eframe::get_value::<Settings>(s, STORAGE_KEY))
            .map(Settings::migrated)
            .unwrap_or_default();
        if let Some(p) = std::env::var_os("POOLSIDE_DATA") {
            settings.data_root = PathBuf::from(p);
        }
        if let Err(e) = crate::run::signals::install() {
            eprintln!("warning: SIGINT/SIGTERM not caught ({e})");
        }
        let walk = std::env::var_os("POOLSIDE_WALKTHROUGH").map(PathBuf::from);
        if walk.is_some() {
            settings.simulate = true;
            settings.countdown_s = 3.0;
            settings.auto_led = true;
        }
        let mut app = Self::new(&cc.egui_ctx, settings, true);
        app.walkthrough = walk.map(Walkthrough::new);
        app
    }

    pub fn start_rig(&mut self) {
        self.res.rig = None;
        self.res.live = None;
        let name = self.settings.session_name.trim();
        if !name.is_empty()
            && let Err(e) = crate::run::store::validate_session_name(name)
        {
            self.error(e.to_string());
            return;
        }
        let ctx = self.res.ctx.clone();
        let cfg = RigConfig {
            simulate: self.settings.simulate,
            daq_port: self.settings.daq_port.clone(),
            camera_index: self.settings.camera_index,
            rate_hz: self.settings.daq_rate_hz,
            seed: self.settings.demo_seed,
            session: self.settings.session_dir(),
        };
        self.res.rig = Some(Rig::spawn(cfg, Arc::new(move || ctx.request_repaint())));
    }

    pub fn ctx(&self) -> &egui::Context {
        &self.res.ctx
    }

    pub fn rig_ready(&self) -> bool {
        self.res.rig.is_some() && self.res.live.is_some()
    }

    pub fn recording(&self) -> bool {
        self.run_state == RunState::Recording
    }

    /// SIGINT/SIGTERM: Stop a recording run (it is saved as by the button
    /// and marked cut by the signal), then close the window.
    fn stop_signal(&mut self, ctx: &egui::Context) {
        if self.signal_stop.is_none()
            && let Some(sig) = crate::run::signals::received()
        {
            let recording = self.recording();
            self.signal_stop = Some((sig, recording));
            self.error(format!(
                "{}: {}closing",
                crate::run::signals::name(sig),
                if recording {
                    "stopping the run and "
                } else {
                    ""
                }
            ));
            if recording {
                self.press(RunAction::Stop);
            }
        }
        if let Some((_, was_recording)) = self.signal_stop {
            let done = !was_recording || self.signal_run_saved;
            if done {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            ctx.request_repaint_after(std::time::Duration::from_millis(50));
        }
    }

    /// Queues a solve (its failure to queue goes to the status bar).
    fn submit_solve(
        &mut self,
        dir: PathBuf,
        settings: crate::solve_run::RunSolveSettings,
        since: Instant,
    ) {
        if let Err(e) = super::solver::submit(
            self.res.solver.as_ref(),
            &mut self.solves,
            dir,
            settings,
            since,
        ) {
            self.error(e);
        }
    }

    /// Starts the calibration wizard as its Start button does (the
    /// walk-through); the rig gets the request after this frame's panels.
    pub fn start_calibration(&mut self) {
        calibration::start(&mut self.calib, &mut panel_ctx!(self));
    }

    /// A run button (or the script, or a stop signal) asks for `a`.
    pub fn press(&mut self, a: RunAction) {
        let Some(rig) = &self.res.rig else { return };
        match a {
            RunAction::Calibrate => self.tab = Tab::Calibration,
            RunAction::AcquireZero => rig.send(RigCmd::AcquireZero(self.settings.zero_s)),
            // Refused, as the buttons are disabled, while the form holds a
            // value the run cannot be saved with (the field shows why; the
            // log says so only for a press the buttons did not allow).
            RunAction::Arm | RunAction::Trigger
                if operator::arm_blocker(&self.settings).is_some() =>
            {
                let why = operator::arm_blocker(&self.settings).unwrap_or_default();
                self.error(format!("{} {REFUSED}: {why}", a.label()));
            }
            RunAction::Arm => rig.send(RigCmd::Arm),
            RunAction::Trigger => {
                rig.send(RigCmd::AutoLed(self.settings.auto_led));
                rig.send(RigCmd::Trigger {
                    countdown_s: self.settings.countdown_s,
                    setup: operator::setup_of(&self.settings),
                });
            }
            RunAction::Stop => {
                self.stop_pressed = Some(Instant::now());
                rig.send(RigCmd::Stop);
            }
            RunAction::Reset => rig.send(RigCmd::Reset),
            RunAction::CountdownDone | RunAction::MeanWindow => {}
        }
    }

    /// A refusal's message goes once the form is fixed: it would be
    /// stale.
    fn drop_fixed_refusals(&mut self) {
        if operator::arm_blocker(&self.settings).is_none() {
            self.messages.retain(|(_, m)| !m.contains(REFUSED));
        }
    }

    pub fn info(&mut self, m: String) {
        self.messages.push_back((false, m));
        while self.messages.len() > 6 {
            self.messages.pop_front();
        }
    }

    pub fn error(&mut self, m: String) {
        self.messages.push_back((true, m));
        while self.messages.len() > 6 {
            self.messages.pop_front();
        }
    }

    pub fn open_in_feedback(&mut self, dir: PathBuf) {
        let loaded = self.feedback.run.as_ref().is_some_and(|r| r.dir == dir);
        if !loaded {
            self.feedback.open(dir, &self.res.ctx);
        }
        self.tab = Tab::Feedback;
    }

    /// Stores a mean window in the run's run.json (job thread).
    pub fn save_mean_window(&mut self, dir: PathBuf, a: f64, b: f64) {
        // Both screens show the window now (each holds its own copy of the run).
        super::traces::show_saved_window(
            &mut self.feedback.run,
            &mut self.feedback.traces,
            &dir,
            a,
            b,
        );
        super::traces::show_saved_window(
            &mut self.last_run_data,
            &mut self.operator.traces,
            &dir,
            a,
            b,
        );
        self.res.mean_job = Some(Job::spawn("mean window", &self.res.ctx, move || {
            crate::station::finish::set_mean_window(&dir, a, b).map_err(|e| e.to_string())
        }));
    }

    /// Routes the rig's events, within a small time budget per frame.
    fn rig_events(&mut self) {
        let budget = Instant::now() + Duration::from_millis(3);
        while let Some(ev) = self.res.rig.as_ref().and_then(|r| r.events.try_recv().ok()) {
            match ev {
                RigEvent::Started { live, simulated } => {
                    self.res.live = Some(live);
                    self.simulated = simulated;
                    self.info(if simulated {
                        "demo mode: simulated DAQ box and camera".into()
                    } else {
                        "devices started".into()
                    });
                }
                RigEvent::State(s) => {
                    if s == RunState::Recording && self.recording_since.is_none() {
                        self.recording_since = Some(Instant::now());
                    }
                    if s != RunState::Recording {
                        self.recording_since = None;
                    }
                    self.run_state = s;
                }
                RigEvent::Busy(b) => self.busy = b,
                RigEvent::Info(m) => self.info(m),
                RigEvent::Error(m) => self.error(m),
                RigEvent::ZeroLevels(z) => self.info(format!(
                    "zero levels {:.0} {:.0} {:.0} counts",
                    z[0], z[1], z[2]
                )),
                RigEvent::CountdownEnds(t) => self.countdown_until = Some(t),
                RigEvent::Recording(dir) => {
                    self.recording_since = Some(Instant::now());
                    self.write_failure = None;
                    self.info(format!("recording into {}", dir.display()));
                }
                RigEvent::Stopped(dir) => {
                    self.info(format!("saved {}", dir.display()));
                    if let Some((sig, true)) = self.signal_stop {
                        let at_s = self
                            .recording_since
                            .map_or(f64::INFINITY, |t| t.elapsed().as_secs_f64());
                        let reason = format!("signal: {}", crate::run::signals::name(sig));
                        if let Err(e) = crate::run::store::RunMeta::mark_cut(&dir, at_s, &reason) {
                            self.error(format!(
                                "{}: could not mark the run cut: {e}",
                                dir.display()
                            ));
                        }
                        self.signal_run_saved = true;
                    }
                    self.last_run = Some(dir.clone());
                    self.last_run_data = None;
                    self.operator.traces = Default::default();
                    if let Some(p) = self.stop_pressed {
                        self.timing.stop_to_saved_s.push(p.elapsed().as_secs_f64());
                    }
                    if self.settings.auto_solve {
                        let since = self.stop_pressed.take().unwrap_or_else(Instant::now);
                        let s = crate::solve_run::RunSolveSettings {
                            label: None,
                            ..self.settings.solve.clone()
                        };
                        self.submit_solve(dir.clone(), s, since);
                    }
                    // The solve and the feedback screen's load first (on two
                    // cores the results are on screen sooner); the operator
                    // screen's copy of the run and the runs list after the
                    // solve (see `after_stop`).
                    self.feedback.open(dir.clone(), &self.res.ctx);
                    self.after_stop = Some(dir);
                }
                RigEvent::Status(s) => self.status = *s,
                RigEvent::ImuLive(l) => self.imu_live = l,
                RigEvent::CalStep(s) => self.calib.on_step(s),
                RigEvent::CalOutcome(o) => {
                    self.info(o.verification.message());
                    self.calib.on_outcome(*o);
                }
                RigEvent::WriteFailed(f) => {
                    self.error(format!(
                        "write failed: {}: {}; the run was stopped and saved as cut",
                        f.file, f.error
                    ));
                    self.write_failure = Some(*f);
                }
                RigEvent::CalFailed(e) => {
                    self.error(format!("calibration: {e}"));
                    self.calib.on_failed(e);
                }
            }
            if Instant::now() > budget {
                self.res.ctx.request_repaint();
                break;
            }
        }
        match poll_job(&mut self.res.last_run_job) {
            Some(Ok(r)) => {
                self.operator.traces.cursor_s = r.t_range().0;
                self.last_run_data = Some(r);
            }
            Some(Err(e)) => self.error(e),
            None => {}
        }
        let news = super::solver::poll_events(self.res.solver.as_ref(), &mut self.solves);
        for (err, m) in news.messages {
            if err { self.error(m) } else { self.info(m) }
        }
        self.timing.stop_to_results_s.extend(news.auto_took_s);
        for (dir, label) in news.finished {
            if self.feedback.run.as_ref().is_some_and(|r| r.dir == dir) {
                self.feedback
                    .results
                    .reload(&dir, label.clone(), &self.res.ctx);
                if let Some(r) = self.feedback.run.as_mut() {
                    r.results = super::rundata::read_results(&dir);
                }
            }
        }
        if let Some(d) = self.after_stop.clone()
            && !self.solves.iter().any(|t| t.run_dir == d && t.active())
        {
            self.after_stop = None;
            self.res.last_run_job = Some(Job::spawn("open last run", &self.res.ctx, move || {
                load_run(&d)
            }));
            let root = self.settings.data_root.clone();
            self.browser.rescan(&root, &self.res.ctx);
        }
        match poll_job(&mut self.res.mean_job) {
            Some(Ok(w)) => self.info(format!(
                "mean window {:.2}–{:.2} s saved: {:.3} ± {:.3} m/s, {} peaks, {} troughs",
                w.from_s,
                w.to_s,
                w.mean_velocity_m_s.unwrap_or(f64::NAN),
                w.sd_velocity_m_s.unwrap_or(f64::NAN),
                w.velocity_peaks,
                w.velocity_troughs
            )),
            Some(Err(e)) => self.error(e),
            None => {}
        }
    }

    /// The whole UI for one frame (also what the UI tests drive).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let started = Instant::now();
        let ctx = ui.ctx().clone();
        self.rig_events();
        self.drop_fixed_refusals();
        self.stop_signal(&ctx);
        // Runs open in the background whichever tab is up.
        self.feedback.poll(&ctx);
        let root = self.settings.data_root.clone();
        self.browser.poll(&root, &ctx);
        if self.walkthrough.is_some() {
            super::walkthrough::step(self);
        }
        egui::Panel::top("tabs").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.heading("poolside");
                for t in Tab::ALL {
                    ui.selectable_value(&mut self.tab, t, t.label());
                }
                ui.separator();
                ui.toggle_value(&mut self.athlete.open, "Athlete screen");
                if self.athlete.open {
                    ui.checkbox(&mut self.athlete.here, "in this window")
                        .on_hover_text("show the athlete screen here instead of the tab (one screen on the deck); untick to see the tabs again");
                }
                ui.toggle_value(&mut self.settings.show_debug, "Debug");
            });
        });
        egui::Panel::bottom("status-bar").show(ui, |ui| {
            for (err, m) in self.messages.iter().rev().take(2) {
                if *err {
                    ui.colored_label(egui::Color32::RED, m);
                } else {
                    ui.label(m);
                }
            }
            if self.settings.show_debug {
                ui.monospace(self.timing.report().to_string());
                self.devices_settings(ui);
            }
        });
        if self.athlete.open && self.athlete.here {
            let (st, feed) = self.athlete_feed(&ctx);
            egui::CentralPanel::default().show(ui, |ui| athlete::show(ui, st, &feed));
        } else {
            egui::CentralPanel::default().show(ui, |ui| match self.tab {
                Tab::Operator => {
                    let feed = OperatorFeed {
                        live: self.res.live.as_deref(),
                        imu_live: self.imu_live.as_ref(),
                        has_last_run: self.last_run.is_some(),
                        last_run: self.last_run_data.as_ref(),
                        countdown_until: self.countdown_until,
                        recording_since: self.recording_since,
                        write_failure: self.write_failure.as_ref(),
                    };
                    operator::show(ui, &mut self.operator, &mut panel_ctx!(self), feed)
                }
                Tab::Calibration => calibration::show(ui, &mut self.calib, &mut panel_ctx!(self)),
                Tab::Feedback => feedback::show(ui, &mut self.feedback, &mut panel_ctx!(self)),
                Tab::Compare => super::compare::show(
                    ui,
                    &mut self.compare,
                    &mut self.feedback,
                    &mut panel_ctx!(self),
                    &self.browser.entries,
                ),
                Tab::Overlay => overlay::show(
                    ui,
                    &mut self.overlay,
                    &mut panel_ctx!(self),
                    &self.browser.entries,
                ),
                Tab::Digitise => super::digitiser::show(
                    ui,
                    &mut self.digitiser,
                    self.feedback.run.as_ref(),
                    self.feedback.frames.as_mut(),
                ),
                Tab::Browser => browser::show(ui, &mut self.browser, &mut panel_ctx!(self)),
                Tab::Studies => super::studies::show(
                    ui,
                    &mut self.studies,
                    self.feedback.run.as_ref().map(|r| r.dir.as_path()),
                ),
            });
        }
        if self.athlete.open {
            let (st, feed) = self.athlete_feed(&ctx);
            athlete::show_viewport(&ctx, st, feed);
        }
        let commands = std::mem::take(&mut self.commands);
        self.apply(commands);
        let solving = self.solves.iter().any(|t| t.active());
        if self.recording()
            || self.run_state == RunState::Countdown
            || self.busy.is_some()
            || solving
        {
            ctx.request_repaint();
        } else {
            ctx.request_repaint_after(Duration::from_millis(250));
        }
        let rec = self.recording();
        self.timing.add_ui(started.elapsed().as_secs_f64(), rec);
    }

    /// The athlete screen's view: live while a run is armed or recording
    /// (or no run is open), else the feedback screen's run at its cursor;
    /// beside the athlete screen's own state.
    fn athlete_feed(
        &mut self,
        ctx: &egui::Context,
    ) -> (&mut AthleteState, athlete::AthleteFeed<'_>) {
        let live = matches!(
            self.run_state,
            RunState::Armed | RunState::Countdown | RunState::Recording
        ) || self.feedback.run.is_none();
        let fb = &mut self.feedback;
        let texture = if live {
            self.operator.preview.texture.clone()
        } else {
            match (&mut fb.frames, fb.wanted_frame) {
                (Some(c), Some(w)) => c.get(ctx, w, 0).map(|x| x.1),
                _ => None,
            }
        };
        let review = match &fb.run {
            Some(run) if !live => Some(athlete::Review {
                run,
                cursor_s: fb.traces.cursor_s,
                results: fb.results.current().map(|s| &s.results),
                series: fb.results.series.as_ref(),
                solving: self
                    .solves
                    .iter()
                    .any(|t| t.active() && t.run_dir == run.dir),
            }),
            _ => None,
        };
        let feed = athlete::AthleteFeed {
            athlete_id: &self.settings.athlete_id,
            run_state: self.run_state,
            countdown_until: self.countdown_until,
            recording_since: self.recording_since,
            live_trace: &self.operator.live,
            last_run: self.last_run_data.as_ref(),
            review,
            texture,
        };
        (&mut self.athlete, feed)
    }

    /// Does what the panels asked for, in their order.
    fn apply(&mut self, commands: Vec<Command>) {
        for c in commands {
            match c {
                Command::Press(a) => self.press(a),
                Command::Rig(c) => {
                    if let Some(r) = &self.res.rig {
                        r.send(c);
                    }
                }
                Command::CalReply(c) => {
                    if let Some(r) = &self.res.rig {
                        r.cal_reply(c);
                    }
                }
                Command::Led(on) => {
                    if let Some(r) = &self.res.rig {
                        r.send(RigCmd::Led(on));
                        self.status.led = on;
                    }
                }
                Command::Busy(b) => self.busy = Some(b),
                Command::OpenInFeedback(dir) => self.open_in_feedback(dir),
                Command::SaveMeanWindow { dir, from_s, to_s } => {
                    self.save_mean_window(dir, from_s, to_s)
                }
                Command::Solve {
                    dir,
                    settings,
                    since,
                } => self.submit_solve(dir, *settings, since),
                Command::CancelSolve(job) => {
                    if let Some(q) = &self.res.solver {
                        q.cancel(job);
                    }
                }
                Command::DismissWriteFailure => self.write_failure = None,
            }
        }
    }

    fn devices_settings(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label("Data folder");
            let mut s = self.settings.data_root.display().to_string();
            if ui.text_edit_singleline(&mut s).changed() {
                self.settings.data_root = PathBuf::from(s);
            }
            ui.label("Session");
            ui.text_edit_singleline(&mut self.settings.session_name);
            // Checked as typed, with the rule Restart devices applies.
            let name = self.settings.session_name.trim();
            if !name.is_empty()
                && let Err(e) = crate::run::store::validate_session_name(name)
            {
                ui.colored_label(
                    operator::grade_color(crate::clock::Grade::Bad),
                    e.to_string(),
                );
            }
            ui.checkbox(&mut self.settings.simulate, "simulated devices");
            ui.checkbox(&mut self.settings.auto_solve, "solve each run after Stop");
            ui.label("DAQ port");
            ui.text_edit_singleline(&mut self.settings.daq_port);
            let idle = matches!(self.run_state, RunState::Idle | RunState::Stopped);
            if ui
                .add_enabled(idle, egui::Button::new("Restart devices"))
                .clicked()
            {
                self.start_rig();
            }
        });
    }

    /// Prints and saves the frame-time figures (on exit).
    pub fn report_timing(&self) -> String {
        let r = self.timing.report();
        let text = r.to_string();
        let path = self.settings.data_root.join("frame-times.json");
        if let Ok(j) = serde_json::to_string_pretty(&r) {
            let _ = std::fs::create_dir_all(&self.settings.data_root);
            let _ = std::fs::write(&path, j);
        }
        text
    }
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        if let Some(c) = frame.info().cpu_usage {
            let rec = self.recording();
            self.timing.add_frame(c as f64, rec);
        }
        self.show(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, STORAGE_KEY, &self.settings);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        eprintln!("{}", self.report_timing());
        // Stops a recording cleanly and the devices.
        self.res.rig = None;
        // Queued solves are dropped; a running one finishes its run. A
        // solve whose results are shown may still be adding their
        // uncertainty (its task is done): that stops too.
        if let Some(q) = self.res.solver.take() {
            for t in self.solves.iter() {
                q.cancel(t.job);
            }
            q.shutdown();
        }
    }
}
