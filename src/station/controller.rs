//! The run controller: the state machine driving the station and the run
//! folders, from Acquire Zero to Reset, and the calibration procedure.
//! Finishing and recovering a run folder is [`super::finish`].

use crate::acquisition::units::{DaqUnits, ForceCalibration};
use crate::analysis::stats;
use crate::files::StoreError;
use crate::run::layout::LOCK_FILE;
use crate::run::state::{RunAction, RunState};
use crate::run::store::{
    CalibrationRef, DaqRunInfo, MeanWindow, RunMeta, RunStatus, SessionDir, StreamCut,
};
use crate::station::recorder::Station;
use std::fs::File;
use std::path::PathBuf;
use thiserror::Error;

use super::finish::{finish_run, index_in_db, set_mean_window};

#[derive(Debug, Error)]
pub enum RunError {
    #[error("{0}")]
    NotNow(String),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{0}")]
    Data(String),
}

/// What the operator enters for a run.
#[derive(Debug, Clone, Default)]
pub struct RunSetup {
    pub athlete_id: String,
    pub description: String,
    pub comments: String,
    pub tow_speed_m_s: Option<f64>,
    pub simulated: bool,
    pub simulation: Option<serde_json::Value>,
}

struct ActiveRun {
    dir: PathBuf,
    meta: RunMeta,
    lock: File,
    stats_before: Option<crate::acquisition::daq::DaqReaderStats>,
}

pub struct RunController {
    pub station: Station,
    pub session: SessionDir,
    state: RunState,
    calibration: CalibrationRef,
    active: Option<ActiveRun>,
    pub last_run: Option<PathBuf>,
    /// Warnings for the operator that are not the run's own (the
    /// database's index); the caller prints or shows them.
    warnings: Vec<String>,
}

impl RunController {
    pub fn new(station: Station, session: SessionDir, calibration: CalibrationRef) -> Self {
        Self {
            station,
            session,
            state: RunState::Idle,
            calibration,
            active: None,
            last_run: None,
            warnings: Vec::new(),
        }
    }

    /// The warnings gathered since the last call (see the field).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    pub fn state(&self) -> RunState {
        self.state
    }

    fn step(&mut self, a: RunAction) -> Result<(), RunError> {
        self.state = self.state.next(a).map_err(RunError::NotNow)?;
        Ok(())
    }

    /// Uses a calibration from now on (the wizard's result, or a file).
    pub fn use_calibration(&mut self, cal: ForceCalibration, source: String) {
        self.calibration = CalibrationRef {
            id: cal.id.clone(),
            source,
            nominal: cal.nominal,
        };
        let units = DaqUnits {
            force: cal,
            zero_counts: None,
            ..self.station.units().clone()
        };
        self.station.set_units(units);
    }

    /// Acquire Zero: the mean of each block over `duration_s` with no load
    /// becomes its zero level.
    pub fn acquire_zero(&mut self, duration_s: f64) -> Result<[f64; 3], RunError> {
        self.state
            .next(RunAction::AcquireZero)
            .map_err(RunError::NotNow)?;
        let samples = self.station.capture(duration_s);
        if samples.is_empty() {
            return Err(RunError::Data(
                "no DAQ samples arrived while taking the zero levels".into(),
            ));
        }
        let mut zero = [0.0; 3];
        for (k, z) in zero.iter_mut().enumerate() {
            // Flagged samples (e.g. counts beyond the ADC) are no zero level.
            let v = samples
                .iter()
                .filter(|s| s.flags == 0)
                .map(|s| s.force_counts[k] as f64);
            // The population rule, as the calibration's offsets have it.
            *z = stats::mean_sd_population(v).map_or(0.0, |m| m.mean);
        }
        let mut units = self.station.units().clone();
        units.zero_counts = Some(zero);
        self.station.set_units(units);
        self.step(RunAction::AcquireZero)?;
        Ok(zero)
    }

    pub fn arm(&mut self) -> Result<(), RunError> {
        self.step(RunAction::Arm)
    }

    /// Trigger: the countdown starts (the UI shows it; `start_recording`
    /// ends it).
    pub fn trigger(&mut self) -> Result<(), RunError> {
        self.step(RunAction::Trigger)
    }

    /// The countdown is over: create the run folder and record into it.
    pub fn start_recording(&mut self, setup: &RunSetup) -> Result<PathBuf, RunError> {
        self.state
            .next(RunAction::CountdownDone)
            .map_err(RunError::NotNow)?;
        let today = chrono::Local::now().date_naive();
        let (dir, number) = self.session.create_run_folder(&setup.athlete_id, today)?;
        // A start that fails (a full disk) leaves no folder behind.
        let unless_started = crate::run::disk::RemoveUnlessKept::new(&dir);
        let lock_path = dir.join(LOCK_FILE);
        let lock = File::create(&lock_path).map_err(|e| StoreError::io(&lock_path, e))?;
        lock.lock().map_err(|e| StoreError::io(&lock_path, e))?;
        self.station
            .units()
            .force
            .save(&dir.join("calibration.json"))?;
        let now = self.station.clock.now_s();
        let meta = RunMeta {
            run_id: dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            number,
            session: self.session.name(),
            athlete_id: setup.athlete_id.clone(),
            description: setup.description.clone(),
            comments: setup.comments.clone(),
            tow_speed_m_s: setup.tow_speed_m_s,
            status: RunStatus::Recording,
            session_epoch_wall: self.station.clock.epoch_wall().to_rfc3339(),
            created_wall: chrono::Utc::now().to_rfc3339(),
            started_s: now,
            simulated: setup.simulated,
            simulation: setup.simulation.clone(),
            calibration: self.calibration.clone(),
            zero_counts: self.station.units().zero_counts,
            daq: Some(DaqRunInfo {
                port: self.station.daq_port.clone(),
                reel_circumference_m: self.station.units().reel_circumference_m,
                ..Default::default()
            }),
            // Written now so that a crash keeps what only the camera knew
            // (source, format, the latency calibration).
            video: self
                .station
                .live
                .lock()
                .ok()
                .and_then(|l| l.camera.clone())
                .map(|c| crate::run::store::VideoInfo {
                    file: crate::run::layout::VIDEO_FILE.into(),
                    frames_file: crate::run::layout::VIDEO_FRAMES_FILE.into(),
                    width: c.width,
                    height: c.height,
                    fps_nominal: c.fps,
                    source: c.source,
                    format: c.format,
                    latency_calibration_ms: c.latency_calibration_ms,
                    ..Default::default()
                }),
            ..Default::default()
        };
        meta.save(&dir)?;
        let stats_before = self.station.daq_stats();
        self.station.begin_run(&dir)?;
        unless_started.keep();
        self.station.note("run_started", &meta.run_id);
        self.active = Some(ActiveRun {
            dir: dir.clone(),
            meta,
            lock,
            stats_before,
        });
        self.step(RunAction::CountdownDone)?;
        Ok(dir)
    }

    /// Stop: close the streams, derive the signals, write run.json and the
    /// database row. Returns the run folder.
    pub fn stop(&mut self) -> Result<PathBuf, RunError> {
        self.state.next(RunAction::Stop).map_err(RunError::NotNow)?;
        if self.state == RunState::Countdown {
            self.step(RunAction::Stop)?;
            return Err(RunError::NotNow(
                "the countdown was cancelled; nothing was recorded".into(),
            ));
        }
        let stopped_s = self.station.clock.now_s();
        self.station.note("run_stopped", "");
        let stream = self.station.end_run();
        let stats_after = self.station.daq_stats();
        let active = self
            .active
            .take()
            .ok_or_else(|| RunError::NotNow("no run is recording".into()))?;
        let ActiveRun {
            dir,
            mut meta,
            lock,
            stats_before,
        } = active;
        meta.stopped_s = Some(stopped_s);
        meta.duration_s = stopped_s - meta.started_s;
        if let Some(f) = &stream.write_failure {
            if !crate::run::disk::holds_data(&dir) {
                drop(lock);
                let _ = std::fs::remove_dir_all(&dir);
                self.step(RunAction::Stop)?;
                return Err(RunError::Data(format!(
                    "{}: nothing was recorded; the empty run folder {} was removed",
                    f.reason(),
                    dir.display()
                )));
            }
            crate::run::disk::mark_failed(&mut meta, f);
        }
        if let Some(e) = stream
            .write_error
            .as_ref()
            .filter(|_| stream.write_failure.is_none())
        {
            meta.warnings
                .push(format!("writing the stream failed: {e}"));
        }
        meta.warnings.extend(stream.warnings.iter().cloned());
        if let Some(info) = meta.daq.as_mut() {
            if let (Some(after), Some(before)) = (&stats_after, &stats_before) {
                info.reader = after.since(before, meta.started_s);
            } else if let Some(after) = stats_after {
                info.reader = after;
            }
            if let Some((at_s, reason)) = stream.disconnects.first() {
                info.cut = Some(StreamCut {
                    at_s: *at_s,
                    reason: reason.clone(),
                    reconnected_at_s: stream.reconnects.iter().copied().find(|&r| r >= *at_s),
                });
            }
        }
        if let Some(v) = &stream.video {
            let info = v.info.clone();
            meta.video = Some(crate::run::store::VideoInfo {
                file: crate::run::layout::VIDEO_FILE.into(),
                frames_file: crate::run::layout::VIDEO_FRAMES_FILE.into(),
                frames: v.frames,
                width: 0,
                height: 0,
                fps_nominal: info.as_ref().map(|i| i.fps).unwrap_or(0.0),
                dropped: v.dropped,
                source: info.as_ref().map(|i| i.source.clone()).unwrap_or_default(),
                format: info.as_ref().map(|i| i.format.clone()).unwrap_or_default(),
                latency_calibration_ms: info.as_ref().and_then(|i| i.latency_calibration_ms),
                failed: v.failed.clone(),
                ..Default::default()
            });
        }
        match finish_run(&dir, &mut meta, false) {
            // A cut run is saved whatever could be derived from it.
            Err(e) if stream.write_failure.is_some() => meta
                .warnings
                .push(format!("the signals could not be derived: {e}")),
            r => {
                r?;
            }
        }
        meta.status = RunStatus::Complete;
        meta.save(&dir)?;
        self.warnings
            .extend(index_in_db(&self.session, &dir, &meta));
        drop(lock);
        let _ = std::fs::remove_file(dir.join(LOCK_FILE));
        self.step(RunAction::Stop)?;
        self.last_run = Some(dir.clone());
        Ok(dir)
    }

    /// Mean & Eggers: statistics over a span of the last run.
    pub fn mean_window(&mut self, from_s: f64, to_s: f64) -> Result<MeanWindow, RunError> {
        self.state
            .next(RunAction::MeanWindow)
            .map_err(RunError::NotNow)?;
        let dir = self
            .last_run
            .clone()
            .ok_or_else(|| RunError::NotNow("no run to take a mean over".into()))?;
        let w = set_mean_window(&dir, from_s, to_s)?;
        Ok(w)
    }

    /// Reset: clear for the next run (zero levels are per run, as in iDAQ).
    pub fn reset(&mut self) -> Result<(), RunError> {
        self.step(RunAction::Reset)?;
        let mut units = self.station.units().clone();
        units.zero_counts = None;
        self.station.set_units(units);
        self.station.set_led(false);
        Ok(())
    }
}

/// A step of the calibration procedure the operator must carry out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationStep {
    /// Remove every load: the no-load recording follows.
    Unload,
    /// Hang the weight on one block (0-based).
    HangOnBlock(usize),
    /// Hang the weight on the tow rig for the verification run.
    HangOnRig,
}

impl CalibrationStep {
    pub fn instruction(&self, mass_kg: f64) -> String {
        match self {
            CalibrationStep::Unload => "Remove all weights from the force blocks.".into(),
            CalibrationStep::HangOnBlock(k) => {
                format!("Hang the {mass_kg} kg weight on force block {}.", k + 1)
            }
            CalibrationStep::HangOnRig => {
                format!("Hang the {mass_kg} kg weight on the tow rig (verification run).")
            }
        }
    }
}

/// The outcome of a calibration: the fit and its verification.
#[derive(Debug, Clone)]
pub struct CalibrationOutcome {
    pub calibration: ForceCalibration,
    pub verification: crate::acquisition::units::Verification,
    pub saved_to: Option<PathBuf>,
}

impl RunController {
    /// The calibration procedure: no-load recording, loaded recording per
    /// block, fit, verification with the weight on the rig. `operator` is
    /// called before each recording and must return once the step is done.
    /// An accepted calibration is saved in the session and used from now on;
    /// a rejected one is returned but not used.
    pub fn calibrate(
        &mut self,
        mass_kg: f64,
        record_s: f64,
        operator: &mut dyn FnMut(CalibrationStep) -> Result<(), String>,
    ) -> Result<CalibrationOutcome, RunError> {
        self.state
            .next(RunAction::Calibrate)
            .map_err(RunError::NotNow)?;
        let g = crate::acquisition::units::DEFAULT_G_M_S2;
        let block = |s: &[crate::acquisition::daq::DaqSample], k: usize| -> Vec<i32> {
            s.iter()
                .filter(|x| x.flags == 0)
                .map(|x| x.force_counts[k])
                .collect()
        };
        let capture = |this: &Self,
                       what: &str|
         -> Result<Vec<crate::acquisition::daq::DaqSample>, RunError> {
            let s = this.station.capture(record_s);
            if s.len() < 10 {
                return Err(RunError::Data(format!(
                    "too few DAQ samples during the {what} recording ({})",
                    s.len()
                )));
            }
            Ok(s)
        };
        operator(CalibrationStep::Unload).map_err(RunError::NotNow)?;
        let noload = capture(self, "no-load")?;
        let noload = [block(&noload, 0), block(&noload, 1), block(&noload, 2)];
        let mut loaded: [Vec<i32>; 3] = Default::default();
        for (k, l) in loaded.iter_mut().enumerate() {
            operator(CalibrationStep::HangOnBlock(k)).map_err(RunError::NotNow)?;
            *l = block(&capture(self, "loaded")?, k);
        }
        let id = format!("calib_{}", chrono::Local::now().format("%Y%m%d_%H%M%S"));
        let mut cal =
            ForceCalibration::fit(id, &noload, &loaded, mass_kg, g).map_err(RunError::Data)?;
        operator(CalibrationStep::HangOnRig).map_err(RunError::NotNow)?;
        let check = capture(self, "verification")?;
        let total: Vec<f64> = check
            .iter()
            .map(|s| {
                (0..3)
                    .map(|k| cal.force_n(k, s.force_counts[k] as f64, None))
                    .sum()
            })
            .collect();
        let measured = total.iter().sum::<f64>() / total.len() as f64;
        let verification = crate::acquisition::units::Verification::check(measured, mass_kg, g);
        cal.verification = Some(verification);
        operator(CalibrationStep::Unload).map_err(RunError::NotNow)?;
        let mut saved_to = None;
        if verification.accepted {
            let dir = self.session.path.join("calibration");
            std::fs::create_dir_all(&dir).map_err(|e| StoreError::io(&dir, e))?;
            let path = dir.join(format!("{}.json", cal.id));
            cal.save(&path)?;
            self.use_calibration(cal.clone(), path.display().to_string());
            saved_to = Some(path);
        }
        Ok(CalibrationOutcome {
            calibration: cal,
            verification,
            saved_to,
        })
    }
}
