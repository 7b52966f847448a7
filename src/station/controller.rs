//! The run controller: the state machine driving the station and the run
//! folders, from Acquire Zero to Reset, plus finishing and recovering runs.

use crate::analysis::stats;
use crate::analysis::velocity::{DEFAULT_VELOCITY_CUTOFF_HZ, velocity_from_line};
use crate::clock::{ClockFit, ClockFitReport};
use crate::run::calibration::{DaqUnits, ForceCalibration};
use crate::run::db::{DB_FILE, Database};
use crate::run::files::StoreError;
use crate::run::state::{RunAction, RunState};
use crate::run::store::{
    CalibrationRef, DAQ_FILE, DaqRunInfo, DaqTable, LOCK_FILE, MeanWindow, Recovery, RunMeta,
    RunStatus, RunSummary, SIGNALS_FILE, SessionDir, Signals, StreamCut,
};
use crate::station::recorder::Station;
use std::fs::File;
use std::path::{Path, PathBuf};
use thiserror::Error;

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
                    file: crate::station::recorder::VIDEO_FILE.into(),
                    frames_file: crate::station::recorder::VIDEO_FRAMES_FILE.into(),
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
                file: crate::station::recorder::VIDEO_FILE.into(),
                frames_file: crate::station::recorder::VIDEO_FRAMES_FILE.into(),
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

/// Indexes the run in the data root's database; a warning for the
/// operator when the index was rebuilt or could not be written.
fn index_in_db(session: &SessionDir, dir: &Path, meta: &RunMeta) -> Option<String> {
    let db = session.data_root().join(DB_FILE);
    match Database::open(&db).and_then(|d| d.index_run(&session.path, dir, meta).map(|_| d)) {
        Ok(d) => d.rebuilt,
        // The folder is the truth; a database failure must not lose a run.
        Err(e) => Some(format!("could not index the run in {}: {e}", db.display())),
    }
}

/// Offline clock fit over the whole stream (better than the online one at
/// the start), one per clock segment of the plausibility checks (a device
/// reset or a timestamp jump starts one; no fit spans a jump).
pub fn refit_times(table: &DaqTable) -> (Vec<f64>, Vec<ClockFitReport>) {
    let lim = crate::acquisition::daq_checks::run_limits(table, None);
    let checks = crate::acquisition::daq_checks::check_table(table, lim);
    refit_segments(table, &checks.segment)
}

/// Fits each segment's samples (in `segment` order of first appearance; a
/// glitch leaves its segment for a few samples and comes back to it).
pub fn refit_segments(table: &DaqTable, segment: &[u32]) -> (Vec<f64>, Vec<ClockFitReport>) {
    let mut order: Vec<u32> = Vec::new();
    for &g in segment {
        if !order.contains(&g) {
            order.push(g);
        }
    }
    let mut t = table.t_s.clone();
    let mut reports = Vec::new();
    for g in order {
        let idx: Vec<usize> = (0..table.len()).filter(|&i| segment[i] == g).collect();
        let mut fit = ClockFit::new();
        for &j in &idx {
            fit.add(table.device_s[j], table.arrival_s[j]);
        }
        let mut max_delay: f64 = 0.0;
        for &j in &idx {
            let tj = fit.to_session(table.device_s[j]).unwrap_or(table.t_s[j]);
            max_delay = max_delay.max(table.arrival_s[j] - tj);
            t[j] = tj;
        }
        if let Some(mut r) = fit.report() {
            r.residual_max_s = max_delay;
            reports.push(r);
        }
    }
    (t, reports)
}

/// Derives `signals.csv` and the summary from `daq.csv`.
pub fn finish_run(dir: &Path, meta: &mut RunMeta, recovering: bool) -> Result<Signals, RunError> {
    let table = DaqTable::read(&dir.join(DAQ_FILE), recovering)?;
    let (checks, keep) = check_run(dir, meta, &table)?;
    let (t_all, fits) = refit_segments(&table, &checks.segment);
    // Derived signals from the samples the checks believe; a bridged
    // encoder jump is taken out of the line length.
    let mpc = crate::acquisition::daq_checks::run_metres_per_count(meta.daq.as_ref());
    let t: Vec<f64> = keep.iter().map(|&i| t_all[i]).collect();
    let line_m: Vec<f64> = keep
        .iter()
        .map(|&i| table.line_m[i] - checks.encoder_offset[i] as f64 * mpc)
        .collect();
    let pick = |v: &Vec<f64>| keep.iter().map(|&i| v[i]).collect::<Vec<f64>>();
    let force_n = [
        pick(&table.force_n[0]),
        pick(&table.force_n[1]),
        pick(&table.force_n[2]),
    ];
    let mut sig = Signals {
        t_s: t.clone(),
        line_m: line_m.clone(),
        distance_m: vec![],
        velocity_m_s: vec![],
        force_total_n: (0..keep.len())
            .map(|i| force_n[0][i] + force_n[1][i] + force_n[2][i])
            .collect(),
        force_n,
        led: keep.iter().map(|&i| table.led[i]).collect(),
    };
    match velocity_from_line(&t, &line_m, DEFAULT_VELOCITY_CUTOFF_HZ) {
        Ok(v) => {
            sig.velocity_m_s = v.velocity_m_s;
            // Distance from the raw counts: exact to one count.
            sig.distance_m = line_m.iter().map(|x| x - line_m[0]).collect();
        }
        Err(e) => {
            meta.warnings.push(format!("no velocity: {e}"));
            sig.velocity_m_s = vec![f64::NAN; t.len()];
            sig.distance_m = vec![f64::NAN; t.len()];
        }
    }
    sig.write(&dir.join(SIGNALS_FILE))?;
    let v = stats::mean_sd(sig.velocity_m_s.iter().copied());
    let f = stats::mean_sd(sig.force_total_n.iter().copied());
    meta.summary = RunSummary {
        mean_velocity_m_s: v.map(|m| m.mean),
        sd_velocity_m_s: v.map(|m| m.sd),
        max_velocity_m_s: sig
            .velocity_m_s
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .reduce(f64::max),
        min_velocity_m_s: sig
            .velocity_m_s
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .reduce(f64::min),
        distance_m: sig.distance_m.last().copied().filter(|x| x.is_finite()),
        mean_force_n: f.map(|m| m.mean),
        sd_force_n: f.map(|m| m.sd),
        led_edges: sig.led.windows(2).filter(|w| w[0] != w[1]).count(),
    };
    if let Some(info) = meta.daq.as_mut() {
        info.samples = table.len() as u64;
        info.plausibility = checks.counts;
        info.first_t_s = t.first().copied();
        info.last_t_s = t.last().copied();
        info.measured_rate_hz = match (t.first(), t.last()) {
            (Some(a), Some(b)) if b > a => Some((t.len() - 1) as f64 / (b - a)),
            _ => None,
        };
        if !fits.is_empty() {
            info.reader.clock_fits = fits;
        }
    }
    check_video(dir, meta, &sig, recovering);
    if recovering {
        if !table.damaged.is_empty() {
            meta.warnings.push(format!(
                "daq.csv: {} damaged lines ({} bytes) skipped, the {} good samples kept; first {}",
                table.damaged.count,
                table.damaged.bytes,
                table.len(),
                table.damaged.first.join("; ")
            ));
        }
        meta.recovery = Some(Recovery {
            recovered_at: chrono::Utc::now().to_rfc3339(),
            samples: table.len() as u64,
            last_t_s: t.last().copied(),
            dropped_partial_line: table.dropped_partial_line,
            damaged_lines: table.damaged.clone(),
            imu: None,
        });
        if let (Some(last), true) = (t.last(), meta.stopped_s.is_none()) {
            meta.stopped_s = Some(*last);
            meta.duration_s = last - meta.started_s;
        }
    }
    Ok(sig)
}

/// The plausibility checks over the run's `daq.csv`: `daq_flags.csv` lists
/// what they flag, and a warning says it; returns the checks and the rows
/// the derived signals use.
fn check_run(
    dir: &Path,
    meta: &mut RunMeta,
    table: &DaqTable,
) -> Result<(crate::acquisition::daq_checks::StreamChecks, Vec<usize>), RunError> {
    use crate::acquisition::daq_checks as dc;
    let lim = dc::run_limits(table, meta.daq.as_ref());
    let checks = dc::check_table(table, lim);
    let keep: Vec<usize> = (0..table.len()).filter(|&i| checks.flags[i] == 0).collect();
    if let Some(what) = checks.counts.flagged_summary() {
        if checks.counts.flagged_samples > 0 {
            crate::run::files::write_atomic(
                &dir.join(dc::DAQ_FLAGS_FILE),
                dc::flags_csv(table, &checks).as_bytes(),
            )?;
        }
        meta.warnings.push(format!(
            "DAQ plausibility: {what}; {} of {} samples flagged and left out of velocity, force, distance and the summary (kept in {DAQ_FILE}, listed in {}); {} clock segment(s)",
            checks.counts.flagged_samples,
            table.len(),
            dc::DAQ_FLAGS_FILE,
            checks.counts.clock_segments
        ));
    }
    Ok((checks, keep))
}

/// Opens the run's video (if any), fills in its figures and runs the LED
/// check on sync against the DAQ's LED line.
fn check_video(dir: &Path, meta: &mut RunMeta, sig: &Signals, recovering: bool) {
    use crate::station::recorder::{VIDEO_FILE, VIDEO_FRAMES_FILE};
    use crate::video::avi::AviReader;
    use crate::video::led::{LedCheckSettings, check};
    let avi_path = dir.join(VIDEO_FILE);
    if !avi_path.exists() {
        if meta.video.as_ref().is_some_and(|v| v.failed.is_some()) {
            meta.sync.reason = "sync not verified: the camera failed, no video".into();
        }
        return;
    }
    let info = meta
        .video
        .get_or_insert_with(|| crate::run::store::VideoInfo {
            file: VIDEO_FILE.into(),
            frames_file: VIDEO_FRAMES_FILE.into(),
            ..Default::default()
        });
    // A recovery keeps every good row; a finished run's list must be whole.
    let frames = match crate::run::store::read_frame_list(&dir.join(VIDEO_FRAMES_FILE)) {
        Ok(l) if recovering || (l.damaged.is_empty() && !l.dropped_partial_line) => {
            info.frames_listed = l.rows.len() as u64;
            info.list_damaged = l.damaged;
            l.rows
        }
        Ok(l) => {
            meta.sync.reason = format!(
                "sync not verified: {VIDEO_FRAMES_FILE} has {} damaged rows",
                l.damaged.count + u64::from(l.dropped_partial_line)
            );
            return;
        }
        Err(e) => {
            meta.sync.reason = format!("sync not verified: {e}");
            return;
        }
    };
    let mut reader = match AviReader::open(&avi_path) {
        Ok(r) => r,
        Err(e) => {
            meta.sync.reason = format!("sync not verified: {e}");
            return;
        }
    };
    if reader.repaired {
        // Players need the index a crash (or a full disk) never wrote:
        // write it now. A read-only folder keeps the reader's scan.
        match crate::video::avi::repair_index(&avi_path)
            .and_then(|fix| Ok((fix, AviReader::open(&avi_path)?)))
        {
            Ok((fix, r)) => {
                info.index_written = fix.written;
                info.cut_bytes = fix.cut_bytes;
                reader = r;
            }
            Err(e) => meta
                .warnings
                .push(format!("{VIDEO_FILE}: the index could not be written: {e}")),
        }
    }
    // The check reads frames by position: up to a skipped damaged row.
    let n = reader
        .frame_count()
        .min(crate::run::store::in_order(&frames).len());
    info.frames = n as u64;
    info.frames_in_file = reader.frame_count() as u64;
    info.width = reader.width;
    info.height = reader.height;
    if info.fps_nominal == 0.0 {
        info.fps_nominal = reader.fps;
    }
    info.repaired = reader.repaired || info.index_written;
    if reader.frame_count() != frames.len() {
        meta.warnings.push(format!(
            "{VIDEO_FILE} holds {} whole frames and {VIDEO_FRAMES_FILE} lists {}: the first {n} are used",
            reader.frame_count(),
            frames.len()
        ));
    }
    let t: Vec<f64> = frames[..n].iter().map(|f| f.2).collect();
    info.fps_measured = match (t.first(), t.last()) {
        (Some(a), Some(b)) if b > a => Some((n - 1) as f64 / (b - a)),
        _ => None,
    };
    if recovering && n > 1 {
        info.dropped = frames[..n]
            .windows(2)
            .map(|w| w[1].1.saturating_sub(w[0].1 + 1))
            .sum();
    }
    let expected = info.frames + info.dropped;
    if expected > 0 && info.dropped * 20 > expected {
        meta.warnings.push(format!(
            "the camera dropped {} of {expected} frames ({:.0} %): it or this machine could not keep up at {:.0} fps, {}×{}; lower the frame rate or the size",
            info.dropped,
            100.0 * info.dropped as f64 / expected as f64,
            info.fps_nominal,
            info.width,
            info.height
        ));
    }
    let settings = LedCheckSettings::default();
    // Brightness measured while recording saves decoding every frame again;
    // the frames the analyser skipped are decoded now.
    let measured = crate::video::live::frames_of(dir)
        .and_then(|l| l.led_series(n, &settings, |i| reader.decode(i).ok()));
    let c = match measured {
        Some((series, grid)) => {
            crate::video::led::check_series(&t, &series, grid, &sig.t_s, &sig.led, &settings)
        }
        None => check(&t, |i| reader.decode(i), &sig.t_s, &sig.led, &settings),
    };
    info.led_roi = c.roi.map(|r| [r.x, r.y, r.w, r.h]);
    info.led_correlation = c.correlation;
    info.led_pairs = c.pairs.clone();
    meta.sync = c.sync;
    if meta.sync.verified && expected > 0 && info.dropped * 5 > expected {
        // An edge between frames that far apart cannot be timed to a
        // fraction of a frame (a 240 fps overload dropping 2283 of 2470
        // frames was once "verified" at 4.82 ± 13.69 ms; normal runs give
        // 37.2 ± 0.5 ms).
        meta.sync.verified = false;
        meta.sync.reason = format!(
            "sync not verified: the camera dropped {} of {expected} frames (over 20 %): LED edges cannot be timed",
            info.dropped
        );
    }
}

/// Computes and stores a mean window for a saved run.
pub fn set_mean_window(dir: &Path, from_s: f64, to_s: f64) -> Result<MeanWindow, RunError> {
    if !(from_s.is_finite() && to_s.is_finite() && to_s > from_s) {
        return Err(RunError::Data(format!(
            "the window {from_s}–{to_s} s is empty"
        )));
    }
    let mut meta = RunMeta::load(dir)?;
    let sig = Signals::read(&dir.join(SIGNALS_FILE))?;
    let Some(st) = stats::window_stats(
        &sig.t_s,
        &sig.velocity_m_s,
        &sig.force_total_n,
        from_s,
        to_s,
    ) else {
        return Err(RunError::Data(format!(
            "fewer than two samples between {from_s:.2} s and {to_s:.2} s"
        )));
    };
    let w = MeanWindow {
        from_s,
        to_s,
        mean_velocity_m_s: st.velocity.map(|m| m.mean),
        sd_velocity_m_s: st.velocity.map(|m| m.sd),
        mean_force_n: st.force.map(|m| m.mean),
        sd_force_n: st.force.map(|m| m.sd),
        velocity_peaks: st.velocity_extrema.iter().filter(|p| p.1).count(),
        velocity_troughs: st.velocity_extrema.iter().filter(|p| !p.1).count(),
    };
    meta.mean_window = Some(w.clone());
    meta.save(dir)?;
    Ok(w)
}

/// How a run folder was found when opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenState {
    Complete,
    /// Was cut short by a crash; now rebuilt and marked recovered.
    RecoveredNow,
    /// Recovered earlier.
    Recovered,
    /// A live recorder holds it.
    Recording,
    /// Was cut short, and rebuilt in memory only: its folder is
    /// read-only, so nothing was written.
    RecoveredReadOnly,
}

/// Opens a run folder; a run left in `recording` with no live recorder (the
/// lock is free) is recovered from its stream files and marked so.
pub fn open_run(dir: &Path) -> Result<(RunMeta, OpenState), RunError> {
    open_run_with_warnings(dir).map(|(m, s, _)| (m, s))
}

/// [`open_run`], with the warnings for the operator that are not the
/// run's own (the database's index rebuilt or not written).
pub fn open_run_with_warnings(dir: &Path) -> Result<(RunMeta, OpenState, Vec<String>), RunError> {
    let mut meta = RunMeta::load(dir)?;
    match meta.status {
        RunStatus::Complete => return Ok((meta, OpenState::Complete, Vec::new())),
        RunStatus::Recovered => return Ok((meta, OpenState::Recovered, Vec::new())),
        RunStatus::Recording => {}
    }
    let lock_path = dir.join(LOCK_FILE);
    // flock needs no write access: a read-only folder still tells a live
    // recorder (writing through another mount) from a dead one.
    if let Ok(f) = File::open(&lock_path)
        && f.try_lock().is_err()
    {
        return Ok((meta, OpenState::Recording, Vec::new()));
    }
    if !writable(dir) {
        return recover_without_writing(dir, meta).map(|(m, s)| (m, s, Vec::new()));
    }
    // A crash leaves the recorder's reserve: its room is for what follows.
    crate::run::disk::remove_reserves(dir);
    finish_run(dir, &mut meta, true)?;
    meta.status = RunStatus::Recovered;
    meta.warnings
        .push("the recording was cut short (the recorder stopped unexpectedly); recovered from the stream files".into());
    match crate::run::imu::recover(dir, true) {
        Ok(Some(s)) => {
            let words = format!("{} IMU files: {}", s.sensors.len(), s.events.join("; "));
            if let Some(r) = meta.recovery.as_mut() {
                r.imu = Some(words);
            }
        }
        Ok(None) => {}
        Err(e) => meta
            .warnings
            .push(format!("the IMU files could not be recovered: {e}")),
    }
    meta.save(dir)?;
    let _ = std::fs::remove_file(&lock_path);
    let mut warnings = Vec::new();
    if let Some(session) = crate::run::db::absolute_path(dir).parent() {
        let s = SessionDir {
            path: session.to_path_buf(),
        };
        warnings.extend(index_in_db(&s, dir, &meta));
    }
    Ok((meta, OpenState::RecoveredNow, warnings))
}

/// Whether this process may create files in `dir`: asks the kernel
/// (`access`, which also answers for a read-only mount or an immutable
/// folder, for root too) without writing anything.
fn writable(dir: &Path) -> bool {
    use std::os::unix::ffi::OsStrExt;
    let Ok(c) = std::ffi::CString::new(dir.as_os_str().as_bytes()) else {
        return false;
    };
    // SAFETY: `c` is a valid NUL-terminated path for the call's duration.
    unsafe { libc::access(c.as_ptr(), libc::W_OK) == 0 }
}

/// Recovers a cut-short run whose folder cannot be written: the run is
/// derived in a scratch folder (links to the run's files, in the temp
/// folder, removed after) and returned, nothing in the run folder or the
/// index changes, and a warning says so.
fn recover_without_writing(
    dir: &Path,
    mut meta: RunMeta,
) -> Result<(RunMeta, OpenState), RunError> {
    static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let scratch = std::env::temp_dir().join(format!(
        "poolside-recover-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let cannot = |e: std::io::Error| {
        RunError::Data(format!(
            "{}: the run was cut short and needs recovery, but its folder is read-only and no scratch folder could be made at {}: {e}",
            dir.display(),
            scratch.display()
        ))
    };
    std::fs::create_dir(&scratch).map_err(cannot)?;
    let result = (|| {
        let src = crate::run::db::absolute_path(dir);
        for e in std::fs::read_dir(&src).map_err(|e| StoreError::io(&src, e))? {
            let e = e.map_err(|e| StoreError::io(&src, e))?;
            let to = scratch.join(e.file_name());
            std::os::unix::fs::symlink(e.path(), &to).map_err(|e| StoreError::io(&to, e))?;
        }
        finish_run(&scratch, &mut meta, true)
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    result?;
    if let Ok(Some(s)) = crate::run::imu::recover(dir, false)
        && let Some(r) = meta.recovery.as_mut()
    {
        r.imu = Some(format!(
            "{} IMU files (in memory): {}",
            s.sensors.len(),
            s.events.join("; ")
        ));
    }
    meta.status = RunStatus::Recovered;
    meta.warnings.push(format!(
        "the recording was cut short; recovered in memory only: {} is read-only, so nothing was written (run.json still says recording; open it where it can be written to keep the recovery)",
        dir.display()
    ));
    Ok((meta, OpenState::RecoveredReadOnly))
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
    pub verification: crate::run::calibration::Verification,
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
        let g = crate::run::calibration::DEFAULT_G_M_S2;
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
        let verification = crate::run::calibration::Verification::check(measured, mass_kg, g);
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
