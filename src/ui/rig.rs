//! The rig worker: one thread owns the devices (simulated or real) and the
//! [`RunController`], so the blocking parts of a run (zero capture, Stop's
//! signal derivation and LED check, the calibration recordings) never stall
//! the UI. The UI sends [`RigCmd`]s and reads [`RigEvent`]s; live traces
//! come straight from the station's shared [`LiveBuffer`].

use crate::acquisition::units::ForceCalibration;
use crate::demo::{DaqSimSettings, Demo, SyntheticCameraSettings};
use crate::rng::Rng;
use crate::run::state::RunState;
use crate::run::store::{CalibrationRef, RunMeta, SessionDir};
use crate::station::config::{CameraConfig, StationConfig, build};
use crate::station::controller::{
    CalibrationOutcome, CalibrationStep, RunController, RunError, RunSetup,
};
use crate::station::imu::{ImuRecorder, SharedImuLive, start_imus, stop_with_failure};
use crate::station::recorder::LiveBuffer;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded, unbounded};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How the rig is built.
#[derive(Debug, Clone)]
pub struct RigConfig {
    pub simulate: bool,
    pub daq_port: String,
    pub camera_index: Option<u32>,
    pub rate_hz: u16,
    pub seed: u64,
    pub session: PathBuf,
}

pub enum RigCmd {
    AcquireZero(f64),
    Arm,
    Trigger {
        countdown_s: f64,
        setup: RunSetup,
    },
    Stop,
    Reset,
    Led(bool),
    AutoLed(bool),
    Calibrate {
        mass_kg: f64,
        record_s: f64,
        /// Demo mode: the mass really hung for the verification run.
        demo_rig_kg: Option<f64>,
    },
    UseCalibration(PathBuf),
    SetSession(PathBuf),
    Quit,
}

/// The operator's answer to a calibration step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalReply {
    Done,
    Cancel,
}

#[derive(Debug, Clone, Default)]
pub struct DeviceStatus {
    pub daq_port: String,
    pub daq_device: Option<String>,
    pub daq_connected: bool,
    pub daq_rate_hz: f64,
    pub daq_frames: u64,
    pub daq_missing_frames: u64,
    pub daq_crc_errors: u64,
    pub clock_residual_rms_ms: Option<f64>,
    pub clock_residual_max_ms: Option<f64>,
    pub clock_drift_ppm: Option<f64>,
    pub camera: Option<String>,
    pub camera_error: Option<String>,
    pub camera_fps: f64,
    /// The frame rate the camera was set to (its frame period sets the
    /// timing limits; the measured rate falls on a loaded machine).
    pub camera_nominal_fps: Option<f64>,
    pub camera_frames: u64,
    pub calibration: String,
    pub calibration_nominal: bool,
    /// The last run's LED check (the operator screen grades it).
    pub last_sync: Option<crate::run::store::SyncCheck>,
    pub led: bool,
    pub last_warning: Option<String>,
    /// Per IMU while recording: segment, connected, rate (Hz), packets,
    /// lost packets, clock-fit residual (ms).
    pub imus: Vec<ImuStatus>,
    /// The session's disk has less free space than a run needs.
    pub disk_warning: Option<String>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImuStatus {
    pub segment: String,
    pub connected: bool,
    pub rate_hz: Option<f64>,
    pub packets: u64,
    pub lost_packets: u64,
    pub clock_residual_rms_ms: Option<f64>,
}

pub enum RigEvent {
    Started {
        live: Arc<Mutex<LiveBuffer>>,
        simulated: bool,
    },
    State(RunState),
    Busy(Option<String>),
    Info(String),
    Error(String),
    ZeroLevels([f64; 3]),
    CountdownEnds(Instant),
    Recording(PathBuf),
    Stopped(PathBuf),
    Status(Box<DeviceStatus>),
    /// The IMUs' live traces of the run now recording (None: stopped).
    ImuLive(Option<SharedImuLive>),
    CalStep(CalibrationStep),
    CalOutcome(Box<CalibrationOutcome>),
    CalFailed(String),
    /// A write failed while recording: the run was stopped and saved cut.
    WriteFailed(Box<crate::run::disk::WriteFailure>),
}

pub struct Rig {
    tx: Sender<RigCmd>,
    pub events: Receiver<RigEvent>,
    cal_tx: Sender<CalReply>,
    thread: Option<JoinHandle<()>>,
}

impl Rig {
    /// Starts the worker; devices come up on it and `Started` reports them.
    pub fn spawn(cfg: RigConfig, wake: Arc<dyn Fn() + Send + Sync>) -> Self {
        let (tx, rx) = bounded(64);
        let (ev_tx, events) = unbounded();
        let (cal_tx, cal_rx) = bounded(4);
        let thread = std::thread::Builder::new()
            .name("rig".into())
            .spawn(move || {
                let notify = Notify { tx: ev_tx, wake };
                match build_rig(&cfg) {
                    Ok((ctl, sim, cal)) => Worker::new(ctl, sim, cal, notify, rx, cal_rx).run(),
                    Err(e) => notify.send(RigEvent::Error(format!("devices: {e}"))),
                }
            })
            .ok();
        Self {
            tx,
            events,
            cal_tx,
            thread,
        }
    }

    pub fn send(&self, c: RigCmd) {
        let _ = self.tx.send(c);
    }

    pub fn cal_reply(&self, r: CalReply) {
        let _ = self.cal_tx.send(r);
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        let _ = self.tx.send(RigCmd::Quit);
        let _ = self.cal_tx.send(CalReply::Cancel);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[derive(Clone)]
struct Notify {
    tx: Sender<RigEvent>,
    wake: Arc<dyn Fn() + Send + Sync>,
}

impl Notify {
    fn send(&self, e: RigEvent) {
        let _ = self.tx.send(e);
        (self.wake)();
    }
}

type Built = (RunController, Option<Demo>, CalibrationRef);

/// Builds the station through the recipe `poolside record` uses, on the
/// demo's simulated devices or on the configured ports.
fn build_rig(cfg: &RigConfig) -> Result<Built, String> {
    let demo = if cfg.simulate {
        Some(Demo::spawn(&DaqSimSettings {
            seed: cfg.seed,
            ..Default::default()
        })?)
    } else {
        None
    };
    let daq_port = match &demo {
        Some(d) => d.daq_port().to_path_buf(),
        None => {
            if cfg.daq_port.trim().is_empty() {
                return Err(
                    "no DAQ port set (Debug: DAQ port), or switch to simulated devices".into(),
                );
            }
            PathBuf::from(cfg.daq_port.trim())
        }
    };
    let station = StationConfig {
        session: cfg.session.clone(),
        calibration_file: None,
        daq_port,
        daq_rate_hz: cfg.rate_hz,
        // The camera as `poolside record --simulate` has it by default.
        camera: CameraConfig {
            device_index: cfg.camera_index,
            ..Default::default()
        },
    };
    let synthetic = SyntheticCameraSettings::default();
    let built = build(&station, demo.as_ref().map(|d| d.camera(&synthetic)))?;
    Ok((built.controller, demo, built.calibration))
}

struct Worker {
    ctl: RunController,
    /// The simulated devices in demo mode.
    demo: Option<Demo>,
    cal: CalibrationRef,
    out: Notify,
    rx: Receiver<RigCmd>,
    cal_rx: Receiver<CalReply>,
    auto_led: bool,
    led: bool,
    rng: Rng,
    next_led_toggle: Option<Instant>,
    last_status: Instant,
    last_counts: (Instant, u64, u64),
    last_sync: Option<crate::run::store::SyncCheck>,
    /// The IMUs of the run recording now.
    imu: Option<ImuRecorder>,
    /// The run's write failure was sent to the UI (once per run).
    failure_sent: bool,
}

impl Worker {
    fn new(
        ctl: RunController,
        demo: Option<Demo>,
        cal: CalibrationRef,
        out: Notify,
        rx: Receiver<RigCmd>,
        cal_rx: Receiver<CalReply>,
    ) -> Self {
        let live = ctl.station.live.clone();
        out.send(RigEvent::Started {
            live,
            simulated: demo.is_some(),
        });
        out.send(RigEvent::State(ctl.state()));
        Self {
            ctl,
            demo,
            cal,
            out,
            rx,
            cal_rx,
            auto_led: true,
            led: false,
            rng: Rng::new(0x1ED),
            next_led_toggle: None,
            last_status: Instant::now() - Duration::from_secs(10),
            last_counts: (Instant::now(), 0, 0),
            last_sync: None,
            imu: None,
            failure_sent: false,
        }
    }

    fn state(&self) {
        self.out.send(RigEvent::State(self.ctl.state()));
    }

    fn result<T>(&self, r: Result<T, RunError>) -> Option<T> {
        match r {
            Ok(v) => Some(v),
            Err(e) => {
                self.out.send(RigEvent::Error(e.to_string()));
                None
            }
        }
    }

    fn busy(&self, what: Option<&str>) {
        self.out.send(RigEvent::Busy(what.map(str::to_string)));
    }

    fn run(mut self) {
        loop {
            let timeout = Duration::from_millis(10);
            match self.rx.recv_timeout(timeout) {
                Ok(RigCmd::Quit) | Err(RecvTimeoutError::Disconnected) => break,
                Ok(c) => self.on_cmd(c),
                Err(RecvTimeoutError::Timeout) => {}
            }
            self.tick();
        }
        if self.ctl.state() == RunState::Recording {
            let _ = self.ctl.stop();
        }
        self.set_led(false);
    }

    fn set_led(&mut self, on: bool) {
        self.led = on;
        self.ctl.station.set_led(on);
    }

    /// Auto LED flashes and the once-a-second device status.
    fn tick(&mut self) {
        let now = Instant::now();
        if self.ctl.state() == RunState::Recording
            && let Some(f) = crate::station::poll_failure(&self.ctl.station, self.imu.as_ref())
        {
            // Nothing more can be written: stop now, keeping what was.
            self.failure_sent = true;
            self.out.send(RigEvent::WriteFailed(Box::new(f)));
            self.stop();
            self.state();
            return;
        }
        if self.ctl.state() == RunState::Recording && self.auto_led {
            let due = *self
                .next_led_toggle
                .get_or_insert(now + Duration::from_secs_f64(self.rng.range(0.5, 1.5)));
            if now >= due {
                let on = !self.led;
                self.set_led(on);
                let wait = if on {
                    self.rng.range(0.15, 0.35)
                } else {
                    self.rng.range(0.6, 2.0)
                };
                self.next_led_toggle = Some(now + Duration::from_secs_f64(wait));
            }
        } else if self.next_led_toggle.take().is_some() && self.led {
            self.set_led(false);
        }
        if now.duration_since(self.last_status) >= Duration::from_millis(1000) {
            self.last_status = now;
            self.status();
        }
    }

    fn status(&mut self) {
        let mut s = DeviceStatus {
            daq_port: self.ctl.station.daq_port.clone(),
            calibration: self.cal.id.clone(),
            calibration_nominal: self.cal.nominal,
            last_sync: self.last_sync.clone(),
            led: self.led,
            ..Default::default()
        };
        let (samples, frames) = match self.ctl.station.live.lock() {
            Ok(l) => {
                s.daq_connected = l.connected;
                s.camera = l.camera.as_ref().map(|c| {
                    format!(
                        "{} {}×{} {:.0} fps {}",
                        c.source, c.width, c.height, c.fps, c.format
                    )
                });
                s.camera_nominal_fps = l.camera.as_ref().map(|c| c.fps);
                s.camera_error = l.camera_error.clone();
                s.camera_frames = l.video_frames_seen;
                s.last_warning = l.last_warning.clone();
                (l.samples_seen, l.video_frames_seen)
            }
            Err(_) => (0, 0),
        };
        let (t0, n0, f0) = self.last_counts;
        let dt = t0.elapsed().as_secs_f64().max(1e-3);
        s.daq_rate_hz = samples.saturating_sub(n0) as f64 / dt;
        s.camera_fps = frames.saturating_sub(f0) as f64 / dt;
        self.last_counts = (Instant::now(), samples, frames);
        if let Some(st) = self.ctl.station.daq_stats() {
            s.daq_frames = st.frames;
            s.daq_missing_frames = st.missing_frames;
            s.daq_crc_errors = st.crc_errors;
            if let Some(f) = st.clock_fits.last() {
                s.clock_residual_rms_ms = Some(f.residual_rms_s * 1e3);
                s.clock_residual_max_ms = Some(f.residual_max_s * 1e3);
                s.clock_drift_ppm = Some(f.map.drift_ppm);
            }
            s.daq_device = st
                .device
                .as_ref()
                .map(|d| format!("{} serial {} firmware {}", d.board, d.serial, d.firmware));
        }
        let imus = if self.demo.is_some() { Demo::IMUS } else { 0 };
        // The rate measured over the last second (the configured one).
        let figures = self.ctl.station.stream_figures(s.daq_rate_hz, imus);
        let needs =
            crate::run::disk::RunNeeds::estimate(&figures, crate::run::disk::APP_RUN_ESTIMATE_S);
        s.disk_warning = crate::run::disk::space_warning(&self.ctl.session.path, &needs);
        if let Some(imu) = &self.imu {
            s.imus = imu
                .snapshot()
                .iter()
                .map(|st| ImuStatus {
                    segment: st.segment.map(|x| x.to_string()).unwrap_or_default(),
                    connected: st.device.is_some()
                        && st
                            .disconnects
                            .last()
                            .is_none_or(|d| d.reconnected_at_s.is_some()),
                    rate_hz: st.measured_rate_hz(),
                    packets: st.packets,
                    lost_packets: st.lost_packets,
                    clock_residual_rms_ms: st.clock_fits.last().map(|f| f.residual_rms_s * 1e3),
                })
                .collect();
        }
        self.out.send(RigEvent::Status(Box::new(s)));
    }

    fn on_cmd(&mut self, c: RigCmd) {
        match c {
            RigCmd::AcquireZero(secs) => {
                self.busy(Some("Acquiring zero levels…"));
                let r = self.ctl.acquire_zero(secs);
                if let Some(z) = self.result(r) {
                    self.out.send(RigEvent::ZeroLevels(z));
                }
                self.busy(None);
            }
            RigCmd::Arm => {
                let r = self.ctl.arm();
                self.result(r);
            }
            RigCmd::Trigger { countdown_s, setup } => self.trigger(countdown_s, setup),
            RigCmd::Stop => self.stop(),
            RigCmd::Reset => {
                let r = self.ctl.reset();
                self.result(r);
                self.led = false;
            }
            RigCmd::Led(on) => self.set_led(on),
            RigCmd::AutoLed(on) => self.auto_led = on,
            RigCmd::Calibrate {
                mass_kg,
                record_s,
                demo_rig_kg,
            } => self.calibrate(mass_kg, record_s, demo_rig_kg),
            RigCmd::UseCalibration(path) => match ForceCalibration::load(&path) {
                Ok(c) => {
                    self.cal = CalibrationRef {
                        id: c.id.clone(),
                        source: path.display().to_string(),
                        nominal: c.nominal,
                    };
                    self.ctl.use_calibration(c, path.display().to_string());
                    self.out.send(RigEvent::Info(format!(
                        "using calibration {}",
                        path.display()
                    )));
                }
                Err(e) => self.out.send(RigEvent::Error(e.to_string())),
            },
            RigCmd::SetSession(p) => match SessionDir::open_or_create(&p) {
                Ok(s) => self.ctl.session = s,
                Err(e) => self.out.send(RigEvent::Error(e.to_string())),
            },
            RigCmd::Quit => {}
        }
        self.state();
    }

    fn trigger(&mut self, countdown_s: f64, mut setup: RunSetup) {
        let r = self.ctl.trigger();
        if self.result(r).is_none() {
            return;
        }
        self.state();
        let ends = Instant::now() + Duration::from_secs_f64(countdown_s.clamp(0.0, 60.0));
        self.out.send(RigEvent::CountdownEnds(ends));
        // Wait out the countdown; Stop cancels it.
        loop {
            let left = ends.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            match self.rx.recv_timeout(left.min(Duration::from_millis(50))) {
                Ok(RigCmd::Stop) => {
                    let r = self.ctl.stop();
                    if let Err(e) = r {
                        self.out.send(RigEvent::Info(e.to_string()));
                    }
                    return;
                }
                Ok(RigCmd::Led(on)) => self.set_led(on),
                Ok(RigCmd::AutoLed(on)) => self.auto_led = on,
                Ok(_) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
            self.tick();
        }
        setup.simulated = self.demo.is_some();
        setup.simulation = self.demo.as_ref().and_then(Demo::simulation);
        let r = self.ctl.start_recording(&setup);
        if let Some(dir) = self.result(r) {
            // Demo mode: four simulated Shimmer3s (shank, thigh, pelvis,
            // trunk) through the real readers, recorded with the run.
            if let Some(demo) = self.demo.as_mut() {
                // Scales the calibration posture to stand 2 s, lie 1.3 s.
                let sensors = demo.start_imus(8.0);
                let s = start_imus(self.ctl.station.clock, &dir, &[], Some(sensors));
                self.out.send(RigEvent::ImuLive(
                    s.recorder.as_ref().map(|r| r.live.clone()),
                ));
                if s.recorder.is_none() {
                    self.out.send(RigEvent::Error(format!(
                        "IMUs did not start: {}",
                        s.notes.join("; ")
                    )));
                } else {
                    for n in s.notes.into_iter().filter(|l| !is_routine_imu_line(l)) {
                        self.out.send(RigEvent::Info(n));
                    }
                }
                self.imu = s.recorder;
            }
            self.failure_sent = false;
            self.out.send(RigEvent::Recording(dir));
        }
    }

    fn stop_imus(&mut self) {
        if self.imu.is_some() || self.demo.as_ref().is_some_and(Demo::has_imus) {
            let (_, lines, failure) = stop_with_failure(self.imu.take());
            // Only what went wrong: the counts are in imu.json, and routine
            // lines would push the run's own messages out of the app's list.
            for l in lines.into_iter().filter(|l| !is_routine_imu_line(l)) {
                self.out.send(RigEvent::Info(l));
            }
            if let Some(f) = failure
                && !self.failure_sent
            {
                self.failure_sent = true;
                // Refused as the IMUs closed: the run is cut there too.
                self.ctl.station.report_failure(f.clone());
                self.out.send(RigEvent::WriteFailed(Box::new(f)));
            }
            if let Some(d) = self.demo.as_mut() {
                d.stop_imus();
            }
            self.out.send(RigEvent::ImuLive(None));
        }
    }

    fn stop(&mut self) {
        let recording = self.ctl.state() == RunState::Recording;
        if recording {
            self.set_led(false);
            self.busy(Some("Stopping: deriving signals, checking the LED sync…"));
        }
        self.stop_imus();
        let r = self.ctl.stop();
        match r {
            Ok(dir) => {
                if let Ok(m) = RunMeta::load(&dir) {
                    self.last_sync = Some(m.sync);
                }
                for w in self.ctl.take_warnings() {
                    self.out.send(RigEvent::Info(format!("warning: {w}")));
                }
                self.out.send(RigEvent::Stopped(dir));
            }
            Err(e) => self.out.send(RigEvent::Info(e.to_string())),
        }
        if recording {
            self.busy(None);
        }
    }

    fn calibrate(&mut self, mass_kg: f64, record_s: f64, demo_rig_kg: Option<f64>) {
        self.busy(Some("Calibrating…"));
        let out = self.out.clone();
        let cal_rx = self.cal_rx.clone();
        // Forget answers left from an earlier, cancelled wizard.
        while cal_rx.try_recv().is_ok() {}
        let demo = self.demo.as_ref();
        let mut operator = |step: CalibrationStep| -> Result<(), String> {
            out.send(RigEvent::CalStep(step));
            match cal_rx.recv() {
                Ok(CalReply::Done) => {}
                Ok(CalReply::Cancel) | Err(_) => {
                    return Err("calibration cancelled by the operator".into());
                }
            }
            // Demo mode: the wizard's confirmation moves the simulated
            // weights, as the operator's hands would.
            if let Some(d) = demo {
                d.load_for(step, mass_kg, demo_rig_kg.unwrap_or(mass_kg));
                std::thread::sleep(Duration::from_millis(100));
            }
            Ok(())
        };
        let r = self.ctl.calibrate(mass_kg, record_s, &mut operator);
        match r {
            Ok(o) => {
                if let Some(p) = &o.saved_to {
                    self.cal = CalibrationRef {
                        id: o.calibration.id.clone(),
                        source: p.display().to_string(),
                        nominal: false,
                    };
                }
                self.out.send(RigEvent::CalOutcome(Box::new(o)));
            }
            Err(e) => self.out.send(RigEvent::CalFailed(e.to_string())),
        }
        self.busy(None);
        self.last_status = Instant::now() - Duration::from_secs(10);
    }
}

/// An IMU line that reports no failure (counts, "IMUs: 4 streaming", the
/// angles' outcome, all in imu.json): the app lists only failures, as the
/// run's own messages must not be pushed out of its list.
fn is_routine_imu_line(l: &str) -> bool {
    !(l.starts_with("IMU FAILED") || l.starts_with("IMU files:"))
}
