//! The operator screen: device status, the run's description, the run
//! buttons in iDAQ's order, the LED, live traces while recording, and the
//! last run with the mean-window tool after Stop.

use super::panel::{Command, PanelCtx};
use super::rig::{DeviceStatus, RigCmd};
use super::rundata::{LivePreview, RunData};
use super::settings::Settings;
use super::traces::{self, FORCE_COLOR, VELOCITY_COLOR};
use crate::clock::{FitLimits, Grade};
use crate::run::disk::WriteFailure;
use crate::run::state::{RunAction, RunState};
use crate::station::controller::RunSetup;
use crate::station::imu::SharedImuLive;
use crate::station::recorder::LiveBuffer;
use eframe::egui;
use egui_plot::{Line, Plot, PlotPoints, VLine};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Live samples binned at 100 Hz: the UI copies only what is new each
/// frame (a few samples at 1 kHz), so drawing costs the same at any rate.
#[derive(Debug, Default)]
pub struct LiveTrace {
    seen: u64,
    pub t: VecDeque<f64>,
    pub line: VecDeque<f64>,
    pub force: VecDeque<f64>,
    pub led: VecDeque<bool>,
    acc: Option<(f64, f64, f64, usize, bool)>,
    pub frame: Option<(f64, Arc<Vec<u8>>)>,
    pub samples_seen: u64,
    pub connected: bool,
    /// The recording run's start on the session clock (None between runs).
    pub run_from_s: Option<f64>,
}

const BIN_S: f64 = 0.01;
const KEEP_S: f64 = 60.0;

impl LiveTrace {
    /// Takes what arrived since the last call.
    pub fn ingest(&mut self, live: &Mutex<LiveBuffer>) {
        let Ok(l) = live.lock() else { return };
        let new = l.samples_seen.saturating_sub(self.seen) as usize;
        self.seen = l.samples_seen;
        self.samples_seen = l.samples_seen;
        self.connected = l.connected;
        self.run_from_s = l.run_from_s;
        self.frame = l.last_frame.clone();
        let n = l.t_s.len();
        let from = n.saturating_sub(new);
        let items: Vec<(f64, f64, f64, bool)> = (from..n)
            .map(|i| (l.t_s[i], l.line_m[i], l.force_total_n[i], l.led[i]))
            .collect();
        drop(l);
        for (t, x, f, led) in items {
            self.push(t, x, f, led);
        }
    }

    fn push(&mut self, t: f64, x: f64, f: f64, led: bool) {
        let bin = (t / BIN_S).floor() * BIN_S;
        match &mut self.acc {
            Some((b, sx, sf, n, l)) if *b == bin => {
                *sx += x;
                *sf += f;
                *n += 1;
                *l |= led;
            }
            _ => {
                if let Some((b, sx, sf, n, l)) = self.acc.take() {
                    self.t.push_back(b + BIN_S / 2.0);
                    self.line.push_back(sx / n as f64);
                    self.force.push_back(sf / n as f64);
                    self.led.push_back(l);
                }
                self.acc = Some((bin, x, f, 1, led));
            }
        }
        while self.t.front().is_some_and(|&t0| t - t0 > KEEP_S) {
            self.t.pop_front();
            self.line.pop_front();
            self.force.pop_front();
            self.led.pop_front();
        }
    }

    /// Velocity from the line over ±50 ms, for the last `window_s`.
    pub fn velocity(&self, window_s: f64) -> Vec<[f64; 2]> {
        let n = self.t.len();
        let k = 5;
        let Some(&last) = self.t.back() else {
            return Vec::new();
        };
        let start = self.t.partition_point(|&t| t < last - window_s).max(k);
        (start..n.saturating_sub(k))
            .map(|i| {
                let dt = self.t[i + k] - self.t[i - k];
                [
                    self.t[i],
                    (self.line[i + k] - self.line[i - k]) / dt.max(1e-6),
                ]
            })
            .collect()
    }

    pub fn series(&self, y: &VecDeque<f64>, window_s: f64) -> Vec<[f64; 2]> {
        let Some(&last) = self.t.back() else {
            return Vec::new();
        };
        let start = self.t.partition_point(|&t| t < last - window_s);
        (start..self.t.len()).map(|i| [self.t[i], y[i]]).collect()
    }

    pub fn last_velocity(&self) -> Option<f64> {
        self.velocity(1.0).last().map(|p| p[1])
    }
}

/// A live trace's plot: the last window, linked in time with the others,
/// not draggable (it follows the data). Every live row has the same
/// y-axis width, so their time axes line up.
fn live_plot<'a>(
    id: &'a str,
    y_label: &'a str,
    h: f32,
    group: egui::Id,
    (x0, x1): (f64, f64),
    x_label: &'a str,
) -> Plot<'a> {
    Plot::new(id)
        .height(h)
        .link_axis(group, [true, false])
        .x_axis_label(x_label)
        .y_axis_label(y_label)
        .y_axis_min_width(traces::Y_AXIS_W)
        .include_x(x0)
        .include_x(x1)
        .auto_bounds([true, true])
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_axis_zoom_drag(false)
}

/// The live traces' time axis: from the run's start while one records
/// (its trigger, ≤ 1 ms before its first sample), else seconds before the
/// newest sample. Returns the session time shown as 0 and the axis name.
fn live_origin(lt: &LiveTrace) -> (f64, &'static str) {
    match lt.run_from_s {
        Some(t) => (t, traces::TIME_AXIS),
        None => (
            lt.t.back().copied().unwrap_or(0.0),
            "time (s) before the newest sample",
        ),
    }
}

fn shift(pts: Vec<[f64; 2]>, t0: f64) -> Vec<[f64; 2]> {
    pts.into_iter().map(|p| [p[0] - t0, p[1]]).collect()
}

const IMU_COLORS: [egui::Color32; 4] = [
    egui::Color32::from_rgb(40, 160, 70),
    egui::Color32::from_rgb(150, 60, 190),
    egui::Color32::from_rgb(20, 150, 160),
    egui::Color32::from_rgb(200, 40, 90),
];

pub struct OperatorState {
    pub live: LiveTrace,
    /// The newest camera frame, decoded off the UI thread.
    pub preview: LivePreview,
    pub traces: traces::TraceState,
    pub demo_rig_note: bool,
}

impl OperatorState {
    pub fn new(ctx: &egui::Context) -> Self {
        Self {
            live: LiveTrace::default(),
            preview: LivePreview::new(ctx),
            traces: traces::TraceState::default(),
            demo_rig_note: false,
        }
    }
}

/// What the operator screen shows beyond its own state and the session.
pub struct OperatorFeed<'a> {
    /// The recorder's live buffer, once the devices are up.
    pub live: Option<&'a Mutex<LiveBuffer>>,
    /// The recording IMUs' live traces.
    pub imu_live: Option<&'a SharedImuLive>,
    /// A run was stopped (its folder is known).
    pub has_last_run: bool,
    /// The stopped run, once loaded.
    pub last_run: Option<&'a RunData>,
    pub countdown_until: Option<Instant>,
    pub recording_since: Option<Instant>,
    /// A write failed in the last run.
    pub write_failure: Option<&'a WriteFailure>,
}

/// One run button, enabled only when the run state allows it.
/// Arm and Trigger also wait for a form the run can be saved with.
fn run_button(ui: &mut egui::Ui, cx: &PanelCtx, a: RunAction) -> bool {
    let blocked = matches!(a, RunAction::Arm | RunAction::Trigger)
        .then(|| arm_blocker(cx.settings))
        .flatten();
    let enabled = cx.rig_ready && cx.busy.is_none() && cx.run_state.allows(a) && blocked.is_none();
    let b = egui::Button::new(egui::RichText::new(a.label()).size(16.0))
        .min_size(egui::vec2(96.0, 32.0));
    let r = ui.add_enabled(enabled, b);
    match blocked {
        Some(why) if cx.run_state.allows(a) => r.on_disabled_hover_text(why),
        _ => r,
    }
    .clicked()
}

pub fn setup_of(s: &Settings) -> RunSetup {
    RunSetup {
        athlete_id: s.athlete_id.trim().to_string(),
        description: s.description.clone(),
        comments: s.comments.clone(),
        tow_speed_m_s: s.tow_speed_m_s,
        simulated: s.simulate,
        simulation: None,
    }
}

/// The colour of a grade: green, orange, red.
pub fn grade_color(g: Grade) -> egui::Color32 {
    match g {
        Grade::Ok => egui::Color32::from_rgb(30, 160, 60),
        Grade::Warn => egui::Color32::from_rgb(200, 120, 0),
        Grade::Bad => egui::Color32::from_rgb(200, 50, 40),
    }
}

/// One device's line: its grade as a tag, its name and what it reports,
/// wrapped to the panel's width (the panel must not grow with its text).
/// `None`: nothing to judge yet (grey).
fn status_line(ui: &mut egui::Ui, g: impl Into<Option<Grade>>, name: &str, text: String) {
    let g = g.into();
    ui.horizontal_wrapped(|ui| {
        let (tag, color) = match g {
            Some(Grade::Ok) => ("[ok]", grade_color(Grade::Ok)),
            Some(Grade::Warn) => ("[warn]", grade_color(Grade::Warn)),
            Some(Grade::Bad) => ("[--]", grade_color(Grade::Bad)),
            None => ("[--]", egui::Color32::GRAY),
        };
        ui.colored_label(color, tag);
        ui.strong(name);
        ui.label(text);
    });
}

fn ok_or_bad(ok: bool) -> Grade {
    if ok { Grade::Ok } else { Grade::Bad }
}

/// A figure's line under a device: key, value and, when judged, the
/// verdict in its colour with the reason below it while not ok.
fn figure_line(ui: &mut egui::Ui, key: &str, value: String, judged: Option<(Grade, String)>) {
    ui.horizontal_wrapped(|ui| {
        ui.add_space(12.0);
        ui.weak(key);
        ui.label(value);
        if let Some((g, why)) = &judged {
            ui.colored_label(grade_color(*g), egui::RichText::new(g.as_str()).strong())
                .on_hover_text(why);
        }
    });
    if let Some((g, why)) = judged
        && g != Grade::Ok
    {
        ui.horizontal_wrapped(|ui| {
            ui.add_space(12.0);
            ui.colored_label(grade_color(g), egui::RichText::new(why).small());
        });
    }
}

/// The camera's frame rate for the timing limits: the one it was set to,
/// else the measured one, else 50 fps.
fn camera_fps(s: &DeviceStatus) -> f64 {
    match s.camera_nominal_fps {
        Some(f) if f > 1.0 => f,
        _ if s.camera_fps > 1.0 => s.camera_fps,
        _ => 50.0,
    }
}

/// The DAQ clock fit's grade, when there is a fit (the instruments'
/// limits: [`FitLimits::for_instruments`]).
pub fn clock_fit_grade(s: &DeviceStatus) -> Option<(Grade, String)> {
    let (rms, max) = (s.clock_residual_rms_ms?, s.clock_residual_max_ms?);
    let fps = camera_fps(s);
    Some(FitLimits::for_instruments(s.daq_rate_hz, fps).judge(rms * 1e-3, max * 1e-3))
}

pub fn device_status(ui: &mut egui::Ui, s: &DeviceStatus, simulated: bool) {
    ui.heading("Devices");
    if simulated {
        ui.label(
            egui::RichText::new("DEMO MODE: simulated devices")
                .color(egui::Color32::from_rgb(180, 120, 0)),
        );
    }
    let ms = |v: Option<f64>| {
        v.map(|x| format!("{x:.2} ms"))
            .unwrap_or_else(|| "–".into())
    };
    let fps = camera_fps(s);
    status_line(
        ui,
        ok_or_bad(s.daq_connected),
        "DAQ",
        format!(
            "{} · {:.0} Hz",
            if s.daq_connected {
                "connected"
            } else {
                "not connected"
            },
            s.daq_rate_hz
        ),
    );
    figure_line(ui, "port", s.daq_port.clone(), None);
    if let Some(d) = &s.daq_device {
        figure_line(ui, "device", d.clone(), None);
    }
    figure_line(
        ui,
        "frames",
        format!(
            "{} good, {} lost, {} CRC err.",
            s.daq_frames, s.daq_missing_frames, s.daq_crc_errors
        ),
        None,
    );
    figure_line(
        ui,
        "clock fit",
        format!(
            "delay rms {}, max {}",
            ms(s.clock_residual_rms_ms),
            ms(s.clock_residual_max_ms),
        ),
        clock_fit_grade(s),
    );
    figure_line(
        ui,
        "clock drift",
        s.clock_drift_ppm
            .map(|d| format!("{d:+.1} ppm"))
            .unwrap_or_else(|| "–".into()),
        None,
    );
    let cam_ok = s.camera.is_some() && s.camera_error.is_none();
    status_line(
        ui,
        ok_or_bad(cam_ok),
        "Camera",
        match (&s.camera, &s.camera_error) {
            (_, Some(e)) => format!("failed: {e}"),
            (Some(c), None) => format!("{c} · {:.1} fps", s.camera_fps),
            (None, None) => "none".into(),
        },
    );
    figure_line(ui, "frames", format!("{} seen", s.camera_frames), None);
    match &s.last_sync {
        Some(check) => {
            let (g, why) = check.grade(fps);
            status_line(ui, g, "Sync", sync_text(check));
            // Unverified, the line gives the reason already.
            if g != Grade::Ok && check.verified {
                figure_line(ui, "", String::new(), Some((g, why)));
            }
        }
        None => status_line(ui, None, "Sync", "checked after each run (LED)".into()),
    }
    if s.imus.is_empty() {
        status_line(
            ui,
            None,
            "IMU",
            if simulated {
                "four simulated Shimmer3s start with each run".into()
            } else {
                "none".into()
            },
        );
    }
    // The IMUs' fits: the RMS limits (the largest delay is the DAQ box's).
    let imu_limits = FitLimits::for_instruments(f64::NAN, fps);
    for m in &s.imus {
        let fit = m.clock_residual_rms_ms.map(|r| imu_limits.rms(r * 1e-3));
        let link = ok_or_bad(m.connected && m.lost_packets == 0);
        status_line(
            ui,
            fit.map_or(link, |f| f.max(link)),
            &format!("IMU {}", m.segment),
            format!(
                "{} · {} · {} packets, {} lost · clock fit rms {}{}",
                if m.connected {
                    "streaming"
                } else {
                    "DISCONNECTED"
                },
                m.rate_hz
                    .map(|r| format!("{r:.0} Hz"))
                    .unwrap_or_else(|| "–".into()),
                m.packets,
                m.lost_packets,
                ms(m.clock_residual_rms_ms),
                match fit {
                    Some(g @ (Grade::Warn | Grade::Bad)) => format!(
                        " ({}: over {:.0} ms)",
                        g.as_str(),
                        if g == Grade::Bad {
                            imu_limits.rms_warn_s
                        } else {
                            imu_limits.rms_ok_s
                        } * 1e3
                    ),
                    _ => String::new(),
                }
            ),
        );
    }
    status_line(
        ui,
        ok_or_bad(!s.calibration_nominal),
        "Forces",
        if s.calibration_nominal {
            "NOMINAL gains: not calibrated".into()
        } else {
            format!("calibrated: {}", s.calibration)
        },
    );
    if let Some(w) = &s.last_warning {
        ui.add(
            egui::Label::new(
                egui::RichText::new(format!("warning: {w}"))
                    .color(egui::Color32::from_rgb(200, 120, 0)),
            )
            .wrap(),
        );
    }
}

/// The LED check in a line.
fn sync_text(m: &crate::run::store::SyncCheck) -> String {
    if m.verified {
        format!(
            "LED sync verified: offset {:.1} ± {:.1} ms ({} edges)",
            m.offset_mean_ms.unwrap_or(f64::NAN),
            m.offset_sd_ms.unwrap_or(f64::NAN),
            m.edges_used
        )
    } else {
        m.reason.clone()
    }
}

/// Why the athlete ID cannot be used, if it cannot: the one rule
/// ([`crate::run::store::validate_athlete_id`]) the field applies as it is
/// typed, and Arm and Trigger before they go to the rig.
pub fn athlete_id_problem(s: &Settings) -> Option<String> {
    crate::run::store::validate_athlete_id(s.athlete_id.trim())
        .err()
        .map(|e| e.to_string())
}

/// What stops Arm (and Trigger): a field the run cannot be saved with.
pub fn arm_blocker(s: &Settings) -> Option<String> {
    athlete_id_problem(s)
}

/// The run form's fields' width: the form fits the narrowest side panel.
const FIELD_W: f32 = 170.0;

/// The operator's side panel: resizable within these bounds, its text
/// wrapped to its width so that it never grows with what it shows. A new
/// id from the one before bounds were kept: egui persists panel widths,
/// and a width saved wide would otherwise stay.
const SIDE_ID: &str = "operator-side";
pub const SIDE_MIN_W: f32 = 280.0;
pub const SIDE_MAX_W: f32 = 400.0;
const SIDE_DEFAULT_W: f32 = 320.0;

fn run_form(ui: &mut egui::Ui, cx: &mut PanelCtx) {
    ui.heading("Run");
    let editable = !matches!(cx.run_state, RunState::Recording | RunState::Countdown);
    ui.add_enabled_ui(editable, |ui| {
        egui::Grid::new("run-form").num_columns(2).show(ui, |ui| {
            let s = &mut *cx.settings;
            let l = ui.label("Athlete ID");
            // Checked as typed with the rule Arm and Trigger apply; the
            // message sits under the field and goes when it is fixed.
            let problem = athlete_id_problem(s);
            ui.vertical(|ui| {
                ui.set_max_width(FIELD_W);
                let mut edit = egui::TextEdit::singleline(&mut s.athlete_id)
                    .desired_width(FIELD_W)
                    .hint_text("e.g. A7 or Jane-Doe");
                if problem.is_some() {
                    edit = edit
                        .background_color(egui::Color32::from_rgb(90, 20, 20))
                        .text_color(egui::Color32::from_rgb(255, 190, 190));
                }
                ui.add(edit).labelled_by(l.id);
                if let Some(p) = &problem {
                    ui.add(
                        egui::Label::new(
                            egui::RichText::new(p)
                                .color(grade_color(Grade::Bad))
                                .small(),
                        )
                        .wrap(),
                    );
                }
            });
            ui.end_row();
            let l = ui.label("Description");
            ui.add(egui::TextEdit::singleline(&mut s.description).desired_width(FIELD_W))
                .labelled_by(l.id);
            ui.end_row();
            ui.label("Tow speed");
            ui.horizontal(|ui| {
                let mut tow = s.tow_speed_m_s.is_some();
                ui.checkbox(&mut tow, "tow rig");
                if tow {
                    let mut v = s.tow_speed_m_s.unwrap_or(1.8);
                    ui.add(
                        egui::DragValue::new(&mut v)
                            .speed(0.01)
                            .range(0.1..=4.0)
                            .suffix(" m/s"),
                    );
                    s.tow_speed_m_s = Some(v);
                } else {
                    s.tow_speed_m_s = None;
                }
            });
            ui.end_row();
            let l = ui.label("Comments");
            ui.add(
                egui::TextEdit::multiline(&mut s.comments)
                    .desired_rows(2)
                    .desired_width(FIELD_W),
            )
            .labelled_by(l.id);
            ui.end_row();
            let l = ui.label("Countdown");
            ui.add(
                egui::DragValue::new(&mut s.countdown_s)
                    .range(0.0..=30.0)
                    .suffix(" s"),
            )
            .labelled_by(l.id);
            ui.end_row();
            let l = ui.label("Zero recording");
            ui.add(
                egui::DragValue::new(&mut s.zero_s)
                    .range(0.2..=10.0)
                    .suffix(" s"),
            )
            .labelled_by(l.id);
            ui.end_row();
        });
    });
    ui.add(egui::Label::new(format!("Session: {}", cx.settings.session_dir().display())).wrap());
}

/// A failed write in the last run (red, until the next run starts), and
/// before a run a disk with less room than a run needs (orange).
fn disk_banners(ui: &mut egui::Ui, cx: &mut PanelCtx, feed: &OperatorFeed) {
    if let Some(f) = feed.write_failure {
        let text = format!(
            "WRITE FAILED: {}: {} at {:.2} s. The run was stopped and saved as cut; everything written before is kept ({}). Free space or change the data folder before the next run.",
            f.file,
            f.error,
            f.at_s,
            f.kept_text()
        );
        egui::Frame::new()
            .fill(egui::Color32::from_rgb(255, 215, 215))
            .inner_margin(6.0)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.colored_label(
                        egui::Color32::from_rgb(160, 0, 0),
                        egui::RichText::new(text).strong(),
                    );
                    if ui.button("Dismiss").clicked() {
                        cx.send(Command::DismissWriteFailure);
                    }
                });
            });
    }
    if cx.run_state != RunState::Recording
        && let Some(w) = &cx.status.disk_warning
    {
        egui::Frame::new()
            .fill(egui::Color32::from_rgb(255, 235, 200))
            .inner_margin(6.0)
            .show(ui, |ui| {
                ui.colored_label(
                    egui::Color32::from_rgb(150, 70, 0),
                    format!("Disk space: {w}"),
                );
            });
    }
}

pub fn show(ui: &mut egui::Ui, op: &mut OperatorState, cx: &mut PanelCtx, feed: OperatorFeed) {
    egui::Panel::left(SIDE_ID)
        .resizable(true)
        .default_size(SIDE_DEFAULT_W)
        .size_range(SIDE_MIN_W..=SIDE_MAX_W)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                ui.set_max_width(ui.available_width());
                device_status(ui, cx.status, cx.simulated);
                ui.separator();
                run_form(ui, cx);
            });
        });
    egui::CentralPanel::default().show(ui, |ui| {
        disk_banners(ui, cx, &feed);
        buttons_row(ui, cx, &feed);
        ui.separator();
        if matches!(
            cx.run_state,
            RunState::Armed | RunState::Countdown | RunState::Recording
        ) || cx.settings.tow_speed_m_s.is_some()
        {
            egui::Frame::new()
                .fill(egui::Color32::from_rgb(255, 235, 200))
                .inner_margin(6.0)
                .show(ui, |ui| {
                    ui.colored_label(
                        egui::Color32::from_rgb(150, 40, 0),
                        egui::RichText::new(
                            "Tow-rig runs: the EMERGENCY STOP is yours. Keep it within reach for every run.",
                        )
                        .strong(),
                    );
                });
        }
        let stopped_run = cx.run_state == RunState::Stopped && feed.has_last_run;
        if stopped_run {
            last_run_view(ui, op, cx, feed.last_run);
        } else {
            live_view(ui, op, cx, &feed);
        }
    });
}

fn buttons_row(ui: &mut egui::Ui, cx: &mut PanelCtx, feed: &OperatorFeed) {
    // Wrapped: at 1280 px beside the side panel the row must not clip.
    ui.horizontal_wrapped(|ui| {
        let mut pressed = None;
        for a in RunAction::BUTTONS {
            if run_button(ui, cx, a) {
                pressed = Some(a);
            }
        }
        if let Some(a) = pressed {
            cx.send(Command::Press(a));
        }
        ui.separator();
        let led_on = cx.status.led;
        let led = egui::Button::new(
            egui::RichText::new(if led_on { "LED on" } else { "LED" }).size(16.0),
        )
        .fill(if led_on {
            egui::Color32::from_rgb(255, 220, 60)
        } else {
            egui::Color32::from_gray(70)
        })
        .min_size(egui::vec2(70.0, 34.0));
        if ui.add_enabled(cx.rig_ready, led).clicked() {
            cx.send(Command::Led(!led_on));
        }
        if ui
            .checkbox(&mut cx.settings.auto_led, "auto flash")
            .on_hover_text("random LED flashes while recording, for the video sync check")
            .changed()
        {
            let on = cx.settings.auto_led;
            cx.send(Command::Rig(RigCmd::AutoLed(on)));
        }
    });
    arm_notes(ui, cx);
    ui.horizontal_wrapped(|ui| {
        ui.label(
            egui::RichText::new(format!("State: {}", cx.run_state.describe()))
                .size(18.0)
                .strong(),
        );
        if let Some(until) = feed.countdown_until
            && cx.run_state == RunState::Countdown
        {
            let left = until
                .saturating_duration_since(Instant::now())
                .as_secs_f64();
            ui.label(
                egui::RichText::new(format!("recording in {:.0}", left.ceil()))
                    .size(28.0)
                    .color(egui::Color32::from_rgb(220, 60, 0)),
            );
            ui.ctx().request_repaint();
        }
        if cx.run_state == RunState::Recording {
            ui.label(
                egui::RichText::new(format!(
                    "REC {:.1} s",
                    feed.recording_since
                        .map(|t| t.elapsed().as_secs_f64())
                        .unwrap_or(0.0)
                ))
                .size(20.0)
                .color(egui::Color32::RED),
            );
        }
        if let Some(b) = cx.busy {
            super::busy_mark(ui);
            ui.label(b);
        }
    });
}

/// Beside the buttons while a run may be armed: what holds Arm back (it
/// is disabled), and a clock fit outside its limits (Arm still records:
/// the delays do not enter the timestamps, but a DAQ link that stalls past
/// the box's buffer loses samples).
fn arm_notes(ui: &mut egui::Ui, cx: &PanelCtx) {
    let before_run = matches!(
        cx.run_state,
        RunState::Idle | RunState::Zeroed | RunState::Armed
    );
    if !before_run {
        return;
    }
    if let Some(why) = arm_blocker(cx.settings) {
        ui.colored_label(
            grade_color(Grade::Bad),
            format!("Arm waits for the run form: {why}"),
        );
    }
    if let Some((g, why)) = clock_fit_grade(cx.status)
        && g != Grade::Ok
    {
        ui.add(
            egui::Label::new(egui::RichText::new(format!(
                "DAQ clock fit {}: {why}. Arm still records; check the DAQ's USB link, or Restart devices (Debug).",
                g.as_str()
            ))
            .color(grade_color(g)))
            .wrap(),
        );
    }
}

fn live_view(ui: &mut egui::Ui, op: &mut OperatorState, cx: &PanelCtx, feed: &OperatorFeed) {
    if let Some(live) = feed.live {
        op.live.ingest(live);
    }
    let ctx = ui.ctx().clone();
    op.preview.update(&ctx, op.live.frame.clone());
    let w = cx.settings.live_window_s;
    let lt = &op.live;
    ui.horizontal(|ui| {
        ui.label(format!(
            "live: {} samples · velocity {} m/s",
            lt.samples_seen,
            lt.last_velocity()
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "–".into())
        ));
    });
    let avail = ui.available_size();
    ui.horizontal_top(|ui| {
        let plot_w = (avail.x * 0.62).max(200.0);
        ui.vertical(|ui| {
            ui.set_width(plot_w);
            // The IMUs' traces, copied out under the lock, window only.
            let imu: Vec<(String, Vec<[f64; 2]>)> = feed
                .imu_live
                .and_then(|l| l.lock().ok())
                .map(|l| {
                    l.rotation_deg
                        .iter()
                        .map(|(seg, v)| {
                            let last = v.back().map_or(0.0, |p| p[0]);
                            let s = v.partition_point(|p| p[0] < last - w);
                            let (t, y): (Vec<f64>, Vec<f64>) =
                                v.range(s..).map(|p| (p[0], p[1])).unzip();
                            let pts = super::rundata::decimate(&t, &y, last - w, last, 400);
                            (seg.to_string(), pts)
                        })
                        .collect()
                })
                .unwrap_or_default();
            let rows = if imu.is_empty() { 2.0 } else { 3.0 };
            let h = (avail.y / rows - 12.0).max(90.0);
            let group = ui.scope_id().with("live-traces");
            let (origin, x_label) = live_origin(lt);
            let v = shift(lt.velocity(w), origin);
            let last = lt.t.back().copied().unwrap_or(0.0);
            let led_times: Vec<f64> = {
                let s = lt.t.partition_point(|&t| t < last - w);
                (s.max(1)..lt.t.len())
                    .filter(|&i| lt.led[i] && !lt.led[i - 1])
                    .map(|i| lt.t[i] - origin)
                    .collect()
            };
            let span = (last - w - origin, last - origin);
            live_plot("live-velocity", "velocity (m/s)", h, group, span, x_label).show(ui, |p| {
                p.line(
                    Line::new("velocity", PlotPoints::from(v))
                        .color(VELOCITY_COLOR)
                        .width(1.5),
                );
                for t in &led_times {
                    p.vline(
                        VLine::new("LED flash", *t).color(egui::Color32::from_rgb(230, 190, 0)),
                    );
                }
            });
            let force = shift(lt.series(&lt.force, w), origin);
            live_plot("live-force", "force (N)", h, group, span, x_label).show(ui, |p| {
                p.line(
                    Line::new("force", PlotPoints::from(force))
                        .color(FORCE_COLOR)
                        .width(1.5),
                );
            });
            if !imu.is_empty() {
                // The segments' colours name them (no legend over the data).
                ui.horizontal(|ui| {
                    for (k, (name, _)) in imu.iter().enumerate() {
                        ui.colored_label(IMU_COLORS[k % IMU_COLORS.len()], format!("— {name}"));
                    }
                });
                live_plot("live-imu", "rotation (deg)", h - 20.0, group, span, x_label).show(
                    ui,
                    |p| {
                        for (k, (name, pts)) in imu.into_iter().enumerate() {
                            p.line(
                                Line::new(name, PlotPoints::from(shift(pts, origin)))
                                    .color(IMU_COLORS[k % IMU_COLORS.len()])
                                    .width(1.2),
                            );
                        }
                    },
                );
            }
        });
        ui.vertical(|ui| {
            ui.strong("Camera");
            if let Some(tex) = &op.preview.texture {
                let size = tex.size_vec2();
                let wmax = ui.available_width().min(size.x);
                ui.add(
                    egui::Image::new(tex)
                        .fit_to_exact_size(egui::vec2(wmax, wmax * size.y / size.x)),
                );
                if let Some(t) = op.preview.shown_t {
                    match op.live.run_from_s {
                        Some(t0) => ui.label(format!("frame at {:.2} s from the start", t - t0)),
                        None => ui.label(format!("frame at {t:.2} s (session clock)")),
                    };
                }
            } else {
                ui.label("no video yet");
            }
        });
    });
    if cx.run_state == RunState::Recording || feed.live.is_some() {
        ui.ctx().request_repaint();
    }
}

fn last_run_view(
    ui: &mut egui::Ui,
    op: &mut OperatorState,
    cx: &mut PanelCtx,
    last_run: Option<&RunData>,
) {
    let Some(run) = last_run else {
        ui.horizontal(|ui| {
            super::busy_mark(ui);
            ui.label("opening the last run…");
        });
        return;
    };
    // Wrapped (a sync reason is long); the sync in its grade's colour.
    ui.horizontal_wrapped(|ui| {
        ui.strong(format!("Last run: {}", run.meta.run_id));
        let m = &run.meta.summary;
        ui.label(format!(
            "mean velocity {} m/s · distance {} m ·",
            m.mean_velocity_m_s
                .map(|v| format!("{v:.3}"))
                .unwrap_or_else(|| "–".into()),
            m.distance_m
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "–".into()),
        ));
        let fps = run.meta.video.as_ref().map_or(50.0, |v| v.fps_nominal);
        let (g, why) = run.meta.sync.grade(fps);
        ui.colored_label(grade_color(g), sync_text(&run.meta.sync))
            .on_hover_text(why);
    });
    let dir = run.dir.clone();
    let mut review = false;
    ui.horizontal(|ui| {
        ui.toggle_value(&mut op.traces.span_tool, "Mean window (drag a span)");
        if op.traces.span.is_some() && ui.button("Clear window").clicked() {
            op.traces.clear_span();
        }
        review = ui.button("Review on the feedback screen").clicked();
    });
    if review {
        cx.send(Command::OpenInFeedback(dir));
        return;
    }
    // The window's figures are one fixed line inside `traces::show`: a
    // grid appearing here pushed the plots down under the pointer.
    let h = ui.available_height() - 8.0;
    traces::show(ui, "operator-last", run, &mut op.traces, h, None);
    if let Some((from_s, to_s)) = op.traces.span_done.take() {
        let dir = run.dir.clone();
        cx.send(Command::SaveMeanWindow { dir, from_s, to_s });
    }
}
