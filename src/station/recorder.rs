//! The station: the session clock, the device readers and the recorder
//! thread that fans samples out to the active run's files, to captures
//! (zero levels, calibration) and to the live buffers the UI draws.

use crate::acquisition::AcqError;
use crate::acquisition::camera::{CameraEvent, CameraInfo, CameraReader, CameraStats};
use crate::acquisition::daq::{
    DaqControl, DaqEvent, DaqReader, DaqReaderConfig, DaqReaderStats, DaqSample,
};
use crate::acquisition::units::DaqUnits;
use crate::clock::SessionClock;
use crate::files::StoreError;
use crate::run::disk::{
    AppendFailure, Reserve, SinkOpener, StreamFigures, WriteAlarm, WriteFailure,
};
use crate::run::layout::EVENTS_HEADER;
use crate::run::store::{StreamWriter, daq_row};
use crate::video::avi::AviWriter;
use crossbeam_channel::{Receiver, Sender, bounded, select};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// Samples waiting between reader and recorder: minutes at 1 kHz, so a slow
/// disk stalls nothing.
const DAQ_QUEUE: usize = 1 << 17;
/// The live view keeps this much history.
const LIVE_HISTORY_S: f64 = 30.0;

/// Decimated recent history for live traces.
#[derive(Debug, Default, Clone)]
pub struct LiveBuffer {
    pub t_s: VecDeque<f64>,
    pub line_m: VecDeque<f64>,
    pub force_total_n: VecDeque<f64>,
    pub led: VecDeque<bool>,
    pub samples_seen: u64,
    pub connected: bool,
    pub last_warning: Option<String>,
    /// The newest video frame (JPEG) and its time, for previews.
    pub last_frame: Option<(f64, std::sync::Arc<Vec<u8>>)>,
    pub camera: Option<CameraInfo>,
    pub camera_error: Option<String>,
    pub video_frames_seen: u64,
    /// JPEG bytes of those frames (what a run's video will cost).
    pub video_bytes_seen: u64,
    /// The newest sample (its `daq.csv` row is what a run's rows cost).
    pub last_sample: Option<DaqSample>,
    /// While a run records: its start (the trigger) on the session clock,
    /// so live traces show time from the run's start.
    pub run_from_s: Option<f64>,
}

impl LiveBuffer {
    fn push(&mut self, s: &DaqSample) {
        self.samples_seen += 1;
        self.last_sample = Some(*s);
        // A flagged sample (issue 13: e.g. counts beyond the ADC) is no
        // point of the live traces; it is recorded as received.
        if s.flags != 0 {
            return;
        }
        self.t_s.push_back(s.t_s);
        self.line_m.push_back(s.line_m);
        self.force_total_n.push_back(s.force_n.iter().sum());
        self.led.push_back(s.led);
        while let Some(&t0) = self.t_s.front() {
            if s.t_s - t0 > LIVE_HISTORY_S {
                self.t_s.pop_front();
                self.line_m.pop_front();
                self.force_total_n.pop_front();
                self.led.pop_front();
            } else {
                break;
            }
        }
    }
}

/// What the recorder saw during one run.
#[derive(Debug, Clone, Default)]
pub struct RunStream {
    pub samples: u64,
    pub first_t_s: Option<f64>,
    pub last_t_s: Option<f64>,
    pub disconnects: Vec<(f64, String)>,
    pub reconnects: Vec<f64>,
    pub warnings: Vec<String>,
    pub write_error: Option<String>,
    /// The first write that failed; the run ends there (cut).
    pub write_failure: Option<WriteFailure>,
    pub video: Option<VideoStream>,
}

/// What the recorder wrote of the video during one run.
#[derive(Debug, Clone, Default)]
pub struct VideoStream {
    pub frames: u64,
    pub first_t_s: Option<f64>,
    pub last_t_s: Option<f64>,
    /// Frames missing from the camera's own numbering during the run.
    pub dropped: u64,
    pub info: Option<CameraInfo>,
    pub failed: Option<String>,
}

/// Frames waiting for the recorder: two seconds at 50 fps.
const CAMERA_QUEUE: usize = 100;
use crate::run::layout::{VIDEO_FILE, VIDEO_FRAMES_FILE, VIDEO_FRAMES_HEADER};

enum RecCmd {
    Begin {
        daq: Box<StreamWriter>,
        events: Box<StreamWriter>,
        /// Opens the run's other stream files.
        open: SinkOpener,
        dir: std::path::PathBuf,
        /// Samples stamped from here on belong to the run, even those the
        /// recorder had already seen before the command reached it.
        from_s: f64,
    },
    /// Close the run once every sample stamped up to `until_s` is written.
    End {
        until_s: f64,
        reply: Sender<RunStream>,
    },
    Capture {
        duration_s: f64,
        reply: Sender<Vec<DaqSample>>,
    },
    Note {
        t_s: f64,
        kind: String,
        detail: String,
    },
    /// A write failed elsewhere (the IMUs' files): the run is cut here too.
    Failed(WriteFailure),
    Quit,
}

pub struct Station {
    pub clock: SessionClock,
    daq: Option<DaqReader>,
    pub daq_port: String,
    units: DaqUnits,
    rec_tx: Sender<RecCmd>,
    recorder: Option<JoinHandle<()>>,
    pub live: Arc<Mutex<LiveBuffer>>,
    cam_tx: Sender<CameraEvent>,
    camera: Option<CameraReader>,
    /// Raised by the recorder at the first failed write of a run.
    pub alarm: WriteAlarm,
    opener: SinkOpener,
}

impl Station {
    /// Starts the DAQ reader on `port` and the recorder thread.
    pub fn start(
        clock: SessionClock,
        daq: DaqReaderConfig,
        units: DaqUnits,
    ) -> Result<Self, AcqError> {
        let (ev_tx, ev_rx) = bounded(DAQ_QUEUE);
        let port = daq.port.display().to_string();
        let reader = DaqReader::start(daq, units.clone(), clock, ev_tx)?;
        let (rec_tx, rec_rx) = bounded(64);
        let (cam_tx, cam_rx) = bounded(CAMERA_QUEUE);
        let live = Arc::new(Mutex::new(LiveBuffer::default()));
        let live2 = live.clone();
        let alarm = WriteAlarm::default();
        let alarm2 = alarm.clone();
        let recorder = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || Recorder::new(live2, clock, alarm2).run(ev_rx, cam_rx, rec_rx))
            .map_err(|e| AcqError::Thread(e.to_string()))?;
        Ok(Self {
            clock,
            daq: Some(reader),
            daq_port: port,
            units,
            rec_tx,
            recorder: Some(recorder),
            live,
            cam_tx,
            camera: None,
            alarm,
            opener: crate::run::disk::file_opener(),
        })
    }

    /// Where the next runs' stream files are opened: real files, or a
    /// test's [`crate::run::disk::FaultyDisk`].
    pub fn set_opener(&mut self, open: SinkOpener) {
        self.opener = open;
    }

    /// The first write failure of the run recording now, if any.
    pub fn write_failure(&self) -> Option<WriteFailure> {
        self.alarm.get()
    }

    /// A write failed outside the recorder (an IMU file): the recorder
    /// cuts the run's streams there too and the failure goes to run.json.
    pub fn report_failure(&self, f: WriteFailure) {
        let _ = self.rec_tx.send(RecCmd::Failed(f));
    }

    /// What the devices stream now, for the free-space check before a
    /// run: the `daq.csv` row of the newest sample, the camera's frame
    /// rate and mean JPEG size.
    pub fn stream_figures(&self, daq_rate_hz: f64, imus: usize) -> StreamFigures {
        let Ok(l) = self.live.lock() else {
            return StreamFigures::default();
        };
        let row = l
            .last_sample
            .map(|s| daq_row(&s).len() + 1)
            // Measured on a simulated run: 124 bytes a row.
            .unwrap_or(125) as f64;
        let (fps, jpeg) = match &l.camera {
            Some(c) if l.camera_error.is_none() => {
                let jpeg = if l.video_frames_seen > 0 {
                    l.video_bytes_seen as f64 / l.video_frames_seen as f64
                } else {
                    c.width as f64 * c.height as f64 * crate::run::disk::JPEG_BYTES_PER_PIXEL
                };
                (c.fps, jpeg)
            }
            _ => (0.0, 0.0),
        };
        StreamFigures {
            daq_rate_hz,
            // Digits grow during a run (sequence, times): a tenth more.
            daq_row_bytes: row * 1.1,
            video_fps: fps,
            jpeg_bytes: jpeg,
            imus,
        }
    }

    /// Where a camera thread sends its frames.
    pub fn camera_sender(&self) -> Sender<CameraEvent> {
        self.cam_tx.clone()
    }

    /// Keeps a camera thread for the station's lifetime.
    pub fn attach_camera(&mut self, camera: CameraReader) {
        self.camera = Some(camera);
    }

    pub fn camera_stats(&mut self) -> Option<CameraStats> {
        self.camera.take().map(|c| c.stop())
    }

    pub fn units(&self) -> &DaqUnits {
        &self.units
    }

    pub fn set_units(&mut self, units: DaqUnits) {
        if let Some(d) = &self.daq {
            d.set_units(units.clone());
        }
        self.units = units;
    }

    pub fn set_led(&self, on: bool) {
        if let Some(d) = &self.daq {
            d.set_led(on);
        }
        self.note("led", if on { "on" } else { "off" });
    }

    pub fn daq_control(&self) -> Option<Sender<DaqControl>> {
        self.daq.as_ref().map(|d| d.control())
    }

    /// A snapshot of the reader's counts (for per-run differences).
    pub fn daq_stats(&self) -> Option<DaqReaderStats> {
        let ctl = self.daq_control()?;
        let (tx, rx) = bounded(1);
        ctl.send(DaqControl::Snapshot(tx)).ok()?;
        rx.recv_timeout(Duration::from_secs(2)).ok()
    }

    /// Collects every sample for `duration_s` of session time.
    pub fn capture(&self, duration_s: f64) -> Vec<DaqSample> {
        let (tx, rx) = bounded(1);
        if self
            .rec_tx
            .send(RecCmd::Capture {
                duration_s,
                reply: tx,
            })
            .is_err()
        {
            return Vec::new();
        }
        rx.recv_timeout(Duration::from_secs_f64(duration_s + 5.0))
            .unwrap_or_default()
    }

    /// Starts writing the stream files of a run folder.
    pub fn begin_run(&self, run_dir: &Path) -> Result<(), StoreError> {
        let daq = StreamWriter::create_with(
            &run_dir.join(crate::run::layout::DAQ_FILE),
            crate::run::layout::DAQ_HEADER,
            &self.opener,
        )?;
        let events = StreamWriter::create_with(
            &run_dir.join(crate::run::layout::EVENTS_FILE),
            EVENTS_HEADER,
            &self.opener,
        )?;
        self.alarm.clear();
        self.rec_tx
            .send(RecCmd::Begin {
                daq: Box::new(daq),
                events: Box::new(events),
                open: self.opener.clone(),
                dir: run_dir.to_path_buf(),
                from_s: self.clock.now_s(),
            })
            .map_err(|_| StoreError::Invalid("the recorder thread has stopped".into()))
    }

    /// Flushes and closes the run's files.
    pub fn end_run(&self) -> RunStream {
        let (tx, rx) = bounded(1);
        let until_s = self.clock.now_s();
        if self
            .rec_tx
            .send(RecCmd::End { until_s, reply: tx })
            .is_err()
        {
            return RunStream::default();
        }
        rx.recv_timeout(Duration::from_secs(10)).unwrap_or_default()
    }

    /// Writes a line to the run's events file.
    pub fn note(&self, kind: &str, detail: &str) {
        let _ = self.rec_tx.send(RecCmd::Note {
            t_s: self.clock.now_s(),
            kind: kind.into(),
            detail: detail.into(),
        });
    }

    pub fn shutdown(&mut self) -> Option<DaqReaderStats> {
        if let Some(c) = self.camera.take() {
            c.stop();
        }
        let stats = self.daq.take().map(|d| d.stop());
        let _ = self.rec_tx.send(RecCmd::Quit);
        if let Some(r) = self.recorder.take() {
            let _ = r.join();
        }
        stats
    }
}

impl Drop for Station {
    fn drop(&mut self) {
        self.shutdown();
    }
}

struct Capture {
    until_s: Option<f64>,
    duration_s: f64,
    samples: Vec<DaqSample>,
    reply: Sender<Vec<DaqSample>>,
}

struct Recorder {
    live: Arc<Mutex<LiveBuffer>>,
    daq: Option<StreamWriter>,
    events: Option<StreamWriter>,
    stream: RunStream,
    captures: Vec<Capture>,
    run_dir: Option<std::path::PathBuf>,
    avi: Option<AviWriter>,
    frames_csv: Option<StreamWriter>,
    /// Decodes the run's frames as they are written (LED and markers), so
    /// the results can follow Stop within a second.
    analyser: Option<crate::video::live::LiveAnalyser>,
    last_cam_index: Option<u64>,
    camera: Option<CameraInfo>,
    /// The last seconds of samples, so a run starts exactly at its trigger
    /// however far behind the recorder is.
    recent: VecDeque<DaqSample>,
    from_s: f64,
    /// A Stop waiting for the samples stamped before it.
    ending: Option<(f64, Sender<RunStream>, std::time::Instant)>,
    clock: crate::clock::SessionClock,
    alarm: WriteAlarm,
    /// Opens the run's video files (the tests' faulty disk goes here).
    opener: SinkOpener,
    /// Room for signals.csv and run.json at Stop.
    reserve: Option<Reserve>,
    /// A write failed: the run's streams are cut, nothing more is written.
    cut: bool,
}

/// Samples kept for a late Begin.
const RECENT_S: f64 = 2.0;
/// How long a Stop waits for samples stamped before it.
const END_GRACE: Duration = Duration::from_millis(1500);

impl Recorder {
    fn new(
        live: Arc<Mutex<LiveBuffer>>,
        clock: crate::clock::SessionClock,
        alarm: WriteAlarm,
    ) -> Self {
        Self {
            live,
            daq: None,
            events: None,
            stream: RunStream::default(),
            captures: Vec::new(),
            run_dir: None,
            avi: None,
            frames_csv: None,
            analyser: None,
            last_cam_index: None,
            camera: None,
            recent: VecDeque::new(),
            from_s: f64::NEG_INFINITY,
            ending: None,
            clock,
            alarm,
            opener: crate::run::disk::file_opener(),
            reserve: None,
            cut: false,
        }
    }

    fn write_sample(&mut self, s: &DaqSample) {
        if s.t_s < self.from_s || self.cut {
            return;
        }
        if let Some(w) = &mut self.daq {
            match w.row(&daq_row(s)) {
                Ok(()) => {
                    self.stream.samples += 1;
                    self.stream.first_t_s.get_or_insert(s.t_s);
                    self.stream.last_t_s = Some(s.t_s);
                    if self.stream.samples.is_multiple_of(1000)
                        && let Some(r) = self.reserve.as_mut()
                    {
                        r.ensure(
                            crate::run::disk::RESERVE_BASE_BYTES
                                + self.stream.samples * crate::run::disk::SIGNALS_ROW_BYTES,
                        );
                    }
                }
                Err(e) => {
                    self.stream.write_error.get_or_insert(e.to_string());
                    let (path, f) = (w.path().to_path_buf(), w.failure().cloned());
                    self.failed(&path, f, 1, &e.to_string());
                }
            }
        }
    }

    /// A write to `path` failed: the first failure of the run raises the
    /// alarm at once, then the other streams are flushed (what they hold
    /// is older than the failure) and every stream stops.
    fn failed(&mut self, path: &Path, f: Option<AppendFailure>, header_records: u64, error: &str) {
        let at_s = self.clock.now_s();
        let failure = match f {
            Some(a) => WriteFailure::new(path, &a, header_records, at_s),
            None => WriteFailure {
                file: path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                path: path.to_path_buf(),
                error: error.to_string(),
                at_s,
                reported_s: at_s,
                ..Default::default()
            },
        };
        self.on_failure(failure);
    }

    fn on_failure(&mut self, mut f: WriteFailure) {
        if self.cut {
            // Flushing the other streams after the first failure.
            self.stream.warnings.push(format!(
                "also at {:.3} s: {}; {}",
                f.at_s,
                f.reason(),
                f.kept_text()
            ));
            return;
        }
        self.cut = true;
        f.reported_s = self.clock.now_s();
        self.alarm.raise(f.clone());
        if let Ok(mut l) = self.live.lock() {
            l.last_warning = Some(f.reason());
        }
        self.stream.write_error.get_or_insert(f.reason());
        self.stream.write_failure = Some(f);
        // What the others hold was recorded before the failure.
        let mut also: Vec<(PathBuf, Option<AppendFailure>, u64, String)> = Vec::new();
        for w in [&mut self.daq, &mut self.events, &mut self.frames_csv]
            .into_iter()
            .flatten()
        {
            if w.failure().is_none()
                && let Err(e) = w.flush()
            {
                also.push((
                    w.path().to_path_buf(),
                    w.failure().cloned(),
                    1,
                    e.to_string(),
                ));
            }
            w.abandon();
        }
        if let Some(a) = self.avi.as_mut() {
            if a.failure().is_none()
                && let Err(e) = a.flush()
            {
                also.push((
                    self.run_dir
                        .as_deref()
                        .map(|d| d.join(VIDEO_FILE))
                        .unwrap_or_default(),
                    a.failure().cloned(),
                    1,
                    e.to_string(),
                ));
            }
            a.abandon();
        }
        for (p, f, h, e) in also {
            self.failed(&p, f, h, &e);
        }
        if let Some(v) = self.stream.video.as_mut()
            && let Some(a) = &self.avi
        {
            v.frames = v.frames.min(a.frames_on_disk());
        }
    }

    /// Closes the run's files and answers the Stop.
    fn finish_run(&mut self) {
        let Some((_, reply, _)) = self.ending.take() else {
            return;
        };
        self.close_video();
        self.run_dir = None;
        if let Ok(mut l) = self.live.lock() {
            l.run_from_s = None;
        }
        if let Some(w) = self.daq.take()
            && !self.cut
        {
            let path = w.path().to_path_buf();
            if let Err(e) = w.finish() {
                self.stream.write_error.get_or_insert(e.to_string());
                self.failed(&path, None, 1, &e.to_string());
            }
        }
        if let Some(w) = self.events.take()
            && !self.cut
        {
            let _ = w.finish();
        }
        // signals.csv and run.json are written next, into this room.
        if let Some(mut r) = self.reserve.take() {
            r.release();
        }
        self.cut = false;
        self.from_s = f64::NEG_INFINITY;
        let _ = reply.send(std::mem::take(&mut self.stream));
    }

    fn check_ending(&mut self, latest_t_s: Option<f64>) {
        let done = match &self.ending {
            Some((until, _, since)) => {
                latest_t_s.is_some_and(|t| t > *until) || since.elapsed() > END_GRACE
            }
            None => false,
        };
        if done {
            self.finish_run();
        }
    }

    fn video_error(&mut self, message: String) {
        if let Some(v) = self.stream.video.as_mut() {
            v.failed.get_or_insert(message.clone());
        }
        self.stream.warnings.push(format!("video: {message}"));
        self.avi = None;
    }

    fn on_camera(&mut self, e: CameraEvent) {
        match e {
            CameraEvent::Started(info) => {
                if let Ok(mut l) = self.live.lock() {
                    l.camera = Some(info.clone());
                    l.camera_error = None;
                }
                self.camera = Some(info);
            }
            CameraEvent::Failed { at_s, message } => {
                if let Ok(mut l) = self.live.lock() {
                    l.camera_error = Some(message.clone());
                }
                self.event_row(at_s, "camera_failed", &message);
                if self.run_dir.is_some() {
                    if let Some(v) = self.stream.video.as_mut() {
                        v.failed.get_or_insert(message.clone());
                    }
                    self.stream.warnings.push(format!("camera: {message}"));
                }
            }
            CameraEvent::Dropped { at_s, count } => {
                self.event_row(at_s, "camera_dropped", &count.to_string());
            }
            CameraEvent::Frame(f) => {
                if let Ok(mut l) = self.live.lock() {
                    l.video_frames_seen += 1;
                    l.last_frame = Some((f.t_s, f.jpeg.clone()));
                }
                if let Ok(mut l) = self.live.lock() {
                    l.video_bytes_seen += f.jpeg.len() as u64;
                }
                let Some(dir) = self.run_dir.clone() else {
                    return;
                };
                if self.cut {
                    return;
                }
                if self.avi.is_none()
                    && self
                        .stream
                        .video
                        .as_ref()
                        .is_none_or(|v| v.failed.is_none())
                {
                    let fps = self.camera.as_ref().map(|c| c.fps).unwrap_or(25.0);
                    let (num, den) = if (fps - fps.round()).abs() < 1e-6 {
                        (fps.round() as u32, 1)
                    } else {
                        ((fps * 1000.0).round() as u32, 1000)
                    };
                    let open = self.opener.clone();
                    match AviWriter::create_with(
                        &dir.join(VIDEO_FILE),
                        f.width,
                        f.height,
                        num,
                        den,
                        &open,
                    )
                    .map_err(|e| e.to_string())
                    .and_then(|w| {
                        StreamWriter::create_with(
                            &dir.join(VIDEO_FRAMES_FILE),
                            VIDEO_FRAMES_HEADER,
                            &open,
                        )
                        .map(|c| (w, c))
                        .map_err(|e| e.to_string())
                    }) {
                        Ok((w, c)) => {
                            self.avi = Some(w);
                            self.frames_csv = Some(c);
                            let tracker = crate::video::tracking::TrackerSettings {
                                elbow_ratio: crate::model::body::BodyModel::default_model()
                                    .elbow_ratio,
                                ..Default::default()
                            };
                            self.analyser = crate::video::live::LiveAnalyser::start(
                                tracker,
                                &crate::video::led::LedCheckSettings::default(),
                            )
                            .ok();
                            self.stream.video = Some(VideoStream {
                                info: self.camera.clone(),
                                ..Default::default()
                            });
                        }
                        Err(e) => {
                            self.stream.video = Some(VideoStream::default());
                            self.video_error(e);
                            return;
                        }
                    }
                }
                let Some(avi) = self.avi.as_mut() else { return };
                let n = avi.frames();
                match avi.push(&f.jpeg) {
                    Ok(()) => {}
                    Err(e @ crate::video::avi::AviError::Io { .. }) => {
                        let fail = avi.failure().cloned();
                        self.failed(&dir.join(VIDEO_FILE), fail, 1, &e.to_string());
                        return;
                    }
                    Err(e) => {
                        self.video_error(e.to_string());
                        return;
                    }
                }
                if let Some(a) = self.analyser.as_mut() {
                    a.offer(n, f.jpeg.clone());
                }
                if let Some(c) = self.frames_csv.as_mut()
                    && let Err(e) = c.row(&format!("{n},{},{:.6}", f.index, f.t_s))
                {
                    self.stream.write_error.get_or_insert(e.to_string());
                    let (path, fail) = (c.path().to_path_buf(), c.failure().cloned());
                    self.failed(&path, fail, 1, &e.to_string());
                }
                let v = self.stream.video.get_or_insert_with(Default::default);
                if let Some(last) = self.last_cam_index {
                    v.dropped += f.index.saturating_sub(last + 1);
                }
                self.last_cam_index = Some(f.index);
                v.frames += 1;
                v.first_t_s.get_or_insert(f.t_s);
                v.last_t_s = Some(f.t_s);
            }
        }
    }

    fn close_video(&mut self) {
        // After a failure the video is left as cut (its frames on disk are
        // whole; the reader rebuilds the index): writing the index now
        // would only meet the full disk again.
        if let Some(w) = self.avi.take()
            && !self.cut
            && let Err(e) = w.finish()
        {
            self.stream.write_error.get_or_insert(e.to_string());
            if let Some(dir) = self.run_dir.clone() {
                self.failed(&dir.join(VIDEO_FILE), None, 1, &e.to_string());
            }
        }
        if let (Some(a), Some(dir)) = (self.analyser.take(), self.run_dir.as_deref()) {
            a.finish(dir);
        }
        if let Some(c) = self.frames_csv.take()
            && !self.cut
        {
            let _ = c.finish();
        }
        self.last_cam_index = None;
    }

    fn event_row(&mut self, t_s: f64, kind: &str, detail: &str) {
        if self.cut {
            return;
        }
        if let Some(w) = &mut self.events {
            let clean = detail.replace([',', '\n'], ";");
            if let Err(e) = w.row(&format!("{t_s:.6},{kind},{clean}")) {
                self.stream.write_error.get_or_insert(e.to_string());
                let (path, f) = (w.path().to_path_buf(), w.failure().cloned());
                self.failed(&path, f, 1, &e.to_string());
            }
        }
    }

    fn on_event(&mut self, e: DaqEvent) {
        match e {
            DaqEvent::Sample(s) => {
                self.recent.push_back(s);
                while self
                    .recent
                    .front()
                    .is_some_and(|r| s.t_s - r.t_s > RECENT_S)
                {
                    self.recent.pop_front();
                }
                let past_end = self.ending.as_ref().is_some_and(|e| s.t_s > e.0);
                if !past_end {
                    self.write_sample(&s);
                }
                self.check_ending(Some(s.t_s));
                for c in &mut self.captures {
                    let until = *c.until_s.get_or_insert(s.t_s + c.duration_s);
                    if s.t_s <= until {
                        c.samples.push(s);
                    }
                }
                let mut done = Vec::new();
                self.captures.retain_mut(|c| {
                    if c.until_s.is_some_and(|u| s.t_s > u) {
                        done.push((c.reply.clone(), std::mem::take(&mut c.samples)));
                        false
                    } else {
                        true
                    }
                });
                for (reply, samples) in done {
                    let _ = reply.send(samples);
                }
                if let Ok(mut l) = self.live.lock() {
                    l.push(&s);
                }
            }
            DaqEvent::Connected { at_s, device } => {
                if let Ok(mut l) = self.live.lock() {
                    l.connected = true;
                }
                self.event_row(
                    at_s,
                    "daq_connected",
                    &format!("{} serial {}", device.board, device.serial),
                );
            }
            DaqEvent::Disconnected { at_s, reason } => {
                if let Ok(mut l) = self.live.lock() {
                    l.connected = false;
                    l.last_warning = Some(reason.clone());
                }
                if self.daq.is_some() {
                    self.stream.disconnects.push((at_s, reason.clone()));
                }
                self.event_row(at_s, "daq_disconnected", &reason);
            }
            DaqEvent::Reconnected { at_s } => {
                if let Ok(mut l) = self.live.lock() {
                    l.connected = true;
                }
                if self.daq.is_some() {
                    self.stream.reconnects.push(at_s);
                }
                self.event_row(at_s, "daq_reconnected", "");
            }
            DaqEvent::Warning { at_s, message } => {
                if let Ok(mut l) = self.live.lock() {
                    l.last_warning = Some(message.clone());
                }
                if self.daq.is_some() {
                    self.stream.warnings.push(format!("{at_s:.3} s: {message}"));
                }
                self.event_row(at_s, "warning", &message);
            }
        }
    }

    fn run(
        mut self,
        events: Receiver<DaqEvent>,
        camera: Receiver<CameraEvent>,
        cmds: Receiver<RecCmd>,
    ) {
        let tick = Duration::from_millis(50);
        // Flushed by time, not only when idle: with the DAQ at 1 kHz the
        // loop is never idle, and a crash must lose at most ~50 ms of any
        // stream (the video's 1 MiB buffer held 20 s of frames at 5 fps).
        let mut last_flush = std::time::Instant::now();
        loop {
            select! {
                recv(camera) -> e => if let Ok(e) = e { self.on_camera(e) },
                recv(events) -> e => match e {
                    Ok(e) => self.on_event(e),
                    // The reader is gone; keep serving commands.
                    Err(_) => {
                        match cmds.recv() {
                            Ok(RecCmd::Quit) | Err(_) => return,
                            Ok(c) => { if !self.on_cmd(c) { return; } }
                        }
                    }
                },
                recv(cmds) -> c => match c {
                    Ok(c) => { if !self.on_cmd(c) { return; } }
                    Err(_) => return,
                },
                default(tick) => {
                    // Idle: flush what is buffered.
                    self.flush_all();
                    last_flush = std::time::Instant::now();
                }
            }
            if last_flush.elapsed() >= tick {
                self.flush_all();
                last_flush = std::time::Instant::now();
            }
            // A busy camera keeps `default` from firing: the grace period of
            // a Stop is checked on every pass.
            self.check_ending(None);
        }
    }

    /// Hands what is buffered to the OS; the first failure cuts the run.
    fn flush_all(&mut self) {
        if self.cut {
            return;
        }
        let mut failed = None;
        for w in [&mut self.daq, &mut self.events, &mut self.frames_csv]
            .into_iter()
            .flatten()
        {
            if let Err(e) = w.flush() {
                failed = Some((w.path().to_path_buf(), w.failure().cloned(), e.to_string()));
                break;
            }
        }
        if failed.is_none()
            && let (Some(w), Some(dir)) = (&mut self.avi, &self.run_dir)
            && let Err(e) = w.flush()
        {
            failed = Some((dir.join(VIDEO_FILE), w.failure().cloned(), e.to_string()));
        }
        if let Some((path, f, e)) = failed {
            self.failed(&path, f, 1, &e);
        }
    }

    fn on_cmd(&mut self, c: RecCmd) -> bool {
        match c {
            RecCmd::Begin {
                daq,
                events,
                open,
                dir,
                from_s,
            } => {
                self.opener = open;
                self.daq = Some(*daq);
                self.events = Some(*events);
                self.stream = RunStream::default();
                self.cut = false;
                self.reserve = Reserve::create(&dir, crate::run::disk::RESERVE_FILE);
                self.run_dir = Some(dir);
                self.from_s = from_s;
                if let Ok(mut l) = self.live.lock() {
                    l.run_from_s = Some(from_s);
                }
                // Samples stamped after the trigger that arrived before it.
                let early: Vec<DaqSample> = self
                    .recent
                    .iter()
                    .filter(|r| r.t_s >= from_s)
                    .copied()
                    .collect();
                for r in &early {
                    self.write_sample(r);
                }
            }
            RecCmd::End { until_s, reply } => {
                self.ending = Some((until_s, reply, std::time::Instant::now()));
                let latest = self.recent.back().map(|r| r.t_s);
                self.check_ending(latest);
            }
            RecCmd::Capture { duration_s, reply } => self.captures.push(Capture {
                until_s: None,
                duration_s,
                samples: Vec::new(),
                reply,
            }),
            RecCmd::Note { t_s, kind, detail } => self.event_row(t_s, &kind, &detail),
            RecCmd::Failed(f) => {
                if self.run_dir.is_some() {
                    self.on_failure(f);
                }
            }
            RecCmd::Quit => {
                self.close_video();
                if let Some(w) = self.daq.take()
                    && !self.cut
                {
                    let _ = w.finish();
                }
                if let Some(w) = self.events.take()
                    && !self.cut
                {
                    let _ = w.finish();
                }
                self.reserve = None;
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::disk::FaultyDisk;
    use crate::run::layout::{DAQ_FILE, DAQ_HEADER, EVENTS_FILE};
    use crate::run::store::DaqTable;
    use std::time::Instant;

    fn sample(seq: u32, t_s: f64) -> DaqSample {
        DaqSample {
            seq,
            device_s: 3.7 + t_s,
            arrival_s: t_s,
            t_s,
            encoder: seq as i32,
            force_counts: [1000, -2000, 3000],
            led: seq % 500 < 100,
            n_analog: 0,
            analog: [0; crate::protocol::daq::MAX_ANALOG],
            line_m: seq as f64 * 1e-3,
            force_n: [1.0, 2.0, 3.0],
            flags: 0,
        }
    }

    /// The recorder thread on a disk that takes 200 kB, with the DAQ at
    /// 1 kHz and 10 kB video frames at 50 fps: the first refused write
    /// raises the alarm within 100 ms, every stream stops there, and each
    /// file holds only whole records (the video's frames byte for byte).
    #[test]
    fn a_refused_write_cuts_every_stream_and_keeps_whole_records() {
        let dir = std::env::temp_dir().join(format!("poolside-rec-disk-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let disk = FaultyDisk::new(200_000);
        let open = disk.opener();
        let clock = SessionClock::start();
        let alarm = WriteAlarm::default();
        let live = Arc::new(Mutex::new(LiveBuffer::default()));
        let mut rec = Recorder::new(live, clock, alarm.clone());
        rec.opener = open.clone();
        let (ev_tx, ev_rx) = bounded(1 << 16);
        let (cam_tx, cam_rx) = bounded(CAMERA_QUEUE);
        let (cmd_tx, cmd_rx) = bounded(64);
        let thread = std::thread::spawn(move || rec.run(ev_rx, cam_rx, cmd_rx));
        cmd_tx
            .send(RecCmd::Begin {
                daq: Box::new(
                    StreamWriter::create_with(&dir.join(DAQ_FILE), DAQ_HEADER, &open).unwrap(),
                ),
                events: Box::new(
                    StreamWriter::create_with(&dir.join(EVENTS_FILE), EVENTS_HEADER, &open)
                        .unwrap(),
                ),
                open: open.clone(),
                dir: dir.clone(),
                from_s: 0.0,
            })
            .unwrap();
        cam_tx
            .send(CameraEvent::Started(CameraInfo {
                source: "test".into(),
                width: 64,
                height: 48,
                fps: 50.0,
                format: "MJPG".into(),
                latency_calibration_ms: None,
            }))
            .unwrap();
        let frame = |i: u64| -> Vec<u8> { (0..10_000).map(|k| (k as u64 * 7 + i) as u8).collect() };
        let start = Instant::now();
        let mut seq = 0u32;
        let seen = loop {
            let t = clock.now_s();
            ev_tx.send(DaqEvent::Sample(sample(seq, t))).unwrap();
            if seq.is_multiple_of(20) {
                let i = (seq / 20) as u64;
                cam_tx
                    .send(CameraEvent::Frame(
                        crate::acquisition::camera::CameraFrame {
                            index: i,
                            t_s: t,
                            jpeg: Arc::new(frame(i)),
                            width: 64,
                            height: 48,
                        },
                    ))
                    .unwrap();
            }
            seq += 1;
            if alarm.get().is_some() {
                break Instant::now();
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no alarm");
            std::thread::sleep(Duration::from_millis(1));
        };
        let refused = disk.refused_at().unwrap();
        assert!(seen.duration_since(refused) < Duration::from_millis(100));
        let f = alarm.get().unwrap();
        assert!(f.no_space && f.reported_s - f.at_s < 0.1, "{f:?}");
        // The recorder writes nothing more.
        let sizes = || -> Vec<u64> {
            let mut v: Vec<u64> = std::fs::read_dir(&dir)
                .unwrap()
                .flatten()
                .filter(|e| e.file_name() != crate::run::disk::RESERVE_FILE)
                .map(|e| e.metadata().unwrap().len())
                .collect();
            v.sort();
            v
        };
        let before = sizes();
        for k in 0..200 {
            ev_tx
                .send(DaqEvent::Sample(sample(seq + k, clock.now_s())))
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(200));
        assert_eq!(sizes(), before);
        let (tx, rx) = bounded(1);
        cmd_tx
            .send(RecCmd::End {
                until_s: clock.now_s(),
                reply: tx,
            })
            .unwrap();
        let stream = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(stream.write_failure.as_ref(), Some(&f));
        assert!(!dir.join(crate::run::disk::RESERVE_FILE).exists());
        let table = DaqTable::read(&dir.join(DAQ_FILE), false).unwrap();
        assert!(!table.is_empty());
        let frames = crate::run::store::read_video_frames(&dir.join(VIDEO_FRAMES_FILE), false)
            .expect("video_frames.csv whole");
        let mut avi = crate::video::avi::AviReader::open(&dir.join(VIDEO_FILE)).unwrap();
        assert!(avi.repaired, "the index is rebuilt from the whole frames");
        assert!(avi.frame_count() > 0);
        for i in 0..avi.frame_count() {
            assert_eq!(avi.read_jpeg(i).unwrap(), frame(i as u64), "frame {i}");
        }
        if f.file == VIDEO_FILE {
            assert_eq!(f.rows_kept, avi.frame_count() as u64);
        }
        if f.file == DAQ_FILE {
            assert_eq!(f.rows_kept, table.len() as u64);
        }
        println!(
            "{}; daq.csv {} rows, video.avi {} frames, video_frames.csv {} rows",
            f.kept_text(),
            table.len(),
            avi.frame_count(),
            frames.len()
        );
        cmd_tx.send(RecCmd::Quit).unwrap();
        drop(ev_tx);
        thread.join().unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
