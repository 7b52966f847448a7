//! Session and run folders, `run.json`, and the stream files (their
//! names and columns are [`super::layout`]'s).

use crate::acquisition::daq::{DaqReaderStats, DaqSample};
use crate::files::{StoreError, read_json, write_json_atomic};
use crate::protocol::daq::MAX_ANALOG;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::layout::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Being recorded (or the recorder died: see recovery).
    #[default]
    Recording,
    Complete,
    /// Cut short by a crash and rebuilt from the stream files.
    Recovered,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CalibrationRef {
    pub id: String,
    /// Where it came from (session calibration file or "nominal").
    pub source: String,
    pub nominal: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct DaqRunInfo {
    pub port: String,
    pub reel_circumference_m: f64,
    pub samples: u64,
    pub first_t_s: Option<f64>,
    pub last_t_s: Option<f64>,
    pub measured_rate_hz: Option<f64>,
    /// Set when the stream ended before the run did.
    pub cut: Option<StreamCut>,
    pub reader: DaqReaderStats,
    /// What the plausibility checks found in `daq.csv` (issue 13).
    #[serde(default)]
    pub plausibility: crate::acquisition::daq_checks::DaqPlausibility,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StreamCut {
    pub at_s: f64,
    pub reason: String,
    pub reconnected_at_s: Option<f64>,
}

/// Headline figures, also indexed in the database.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RunSummary {
    pub mean_velocity_m_s: Option<f64>,
    pub sd_velocity_m_s: Option<f64>,
    pub max_velocity_m_s: Option<f64>,
    pub min_velocity_m_s: Option<f64>,
    pub distance_m: Option<f64>,
    pub mean_force_n: Option<f64>,
    pub sd_force_n: Option<f64>,
    pub led_edges: usize,
}

/// iDAQ's "Mean & Eggers": statistics over an operator-chosen span.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeanWindow {
    pub from_s: f64,
    pub to_s: f64,
    pub mean_velocity_m_s: Option<f64>,
    pub sd_velocity_m_s: Option<f64>,
    pub mean_force_n: Option<f64>,
    pub sd_force_n: Option<f64>,
    pub velocity_peaks: usize,
    pub velocity_troughs: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recovery {
    pub recovered_at: String,
    pub samples: u64,
    pub last_t_s: Option<f64>,
    /// A half-written last line was dropped.
    pub dropped_partial_line: bool,
    /// Damaged lines of `daq.csv` skipped (the good ones all kept).
    #[serde(default)]
    pub damaged_lines: DamagedLines,
    /// The IMU files recovered (imu.json rebuilt from them), in words.
    #[serde(default)]
    pub imu: Option<String>,
}

/// The run's video, in run.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct VideoInfo {
    pub file: String,
    pub frames_file: String,
    pub frames: u64,
    pub width: u32,
    pub height: u32,
    pub fps_nominal: f64,
    pub fps_measured: Option<f64>,
    /// Frames missing from the camera's numbering during the run.
    pub dropped: u64,
    pub source: String,
    pub format: String,
    pub latency_calibration_ms: Option<f64>,
    /// The file was cut short and its index rebuilt.
    pub repaired: bool,
    /// Whole frames in the AVI and rows in the frame list when the run was
    /// finished or recovered: they must agree (a crash may leave a frame
    /// in one and not the other; the shorter count is used).
    pub frames_in_file: u64,
    pub frames_listed: u64,
    /// Damaged rows of the frame list skipped.
    pub list_damaged: DamagedLines,
    /// A recovery wrote the missing index into the AVI (players open it)
    /// and cut this many bytes of a half-written frame.
    pub index_written: bool,
    pub cut_bytes: u64,
    pub failed: Option<String>,
    /// LED region found (or given), x, y, w, h in pixels.
    pub led_roi: Option<[usize; 4]>,
    pub led_correlation: Option<f64>,
    /// Matched (video edge, DAQ edge) times, seconds, for the record.
    pub led_pairs: Vec<(f64, f64, bool)>,
}

/// `video_frames.csv` read back, damaged rows skipped and counted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameList {
    /// (frame, camera index, t_s).
    pub rows: Vec<(usize, u64, f64)>,
    pub damaged: DamagedLines,
    /// A half-written last row (a crash) was dropped.
    pub dropped_partial_line: bool,
}

impl FrameList {
    /// The rows up to the first whose frame number is not its position:
    /// where row i is frame i (after a skipped damaged row the positions
    /// shift; a reader by position stops there, one by frame number need
    /// not).
    pub fn in_order(&self) -> &[(usize, u64, f64)] {
        in_order(&self.rows)
    }
}

/// [`FrameList::in_order`] on rows already read.
pub fn in_order(rows: &[(usize, u64, f64)]) -> &[(usize, u64, f64)] {
    let n = rows
        .iter()
        .enumerate()
        .take_while(|(i, r)| r.0 == *i)
        .count();
    &rows[..n]
}

/// Reads `video_frames.csv` keeping every good row (a recovery must not
/// discard frames for one bad line).
pub fn read_frame_list(path: &Path) -> Result<FrameList, StoreError> {
    let bytes = std::fs::read(path).map_err(|e| StoreError::io(path, e))?;
    let text = String::from_utf8_lossy(&bytes);
    let mut lines = text.split('\n').peekable();
    if lines.next().map(str::trim_end) != Some(VIDEO_FRAMES_HEADER) {
        return Err(StoreError::BadCsv {
            path: path.to_path_buf(),
            line: 1,
            message: "not a poolside video frame list (header differs)".into(),
        });
    }
    let mut out = FrameList::default();
    let mut i = 1;
    while let Some(line) = lines.next() {
        i += 1;
        let last = lines.peek().is_none();
        if last && line.is_empty() {
            break;
        }
        let f: Vec<&str> = line.trim_end_matches('\r').split(',').collect();
        let parsed = (f.len() == 3)
            .then(|| {
                Some((
                    f[0].parse().ok()?,
                    f[1].parse().ok()?,
                    f[2].parse::<f64>().ok().filter(|t| t.is_finite())?,
                ))
            })
            .flatten();
        match parsed {
            Some(row) => out.rows.push(row),
            // No newline after it: the row a crash cut short.
            None if last => out.dropped_partial_line = true,
            None => out.damaged.add(
                i,
                line.len(),
                &format!("bad row '{}'", crate::text::excerpt(line, 40)),
            ),
        }
    }
    Ok(out)
}

/// Frame times from `video_frames.csv`: (frame, camera index, t_s). A
/// damaged row is an error; with `tolerate_partial_tail` a half-written
/// last row is dropped.
pub fn read_video_frames(
    path: &Path,
    tolerate_partial_tail: bool,
) -> Result<Vec<(usize, u64, f64)>, StoreError> {
    let l = read_frame_list(path)?;
    let bad = |line: usize, message: String| StoreError::BadCsv {
        path: path.to_path_buf(),
        line,
        message,
    };
    if let (Some(line), Some(first)) = (l.damaged.first_line, l.damaged.first.first()) {
        return Err(bad(
            line,
            format!(
                "{} damaged rows (first {first}); `poolside inspect` reports them",
                l.damaged.count
            ),
        ));
    }
    if l.dropped_partial_line && !tolerate_partial_tail {
        return Err(bad(l.rows.len() + 2, "the last row is cut short".into()));
    }
    Ok(l.rows)
}

/// Frame times for playback on the DAQ's clock: each exposure's end
/// ([`super::frame_time::FrameClock`]).
pub fn video_playback_times(run_dir: &Path, meta: &RunMeta) -> Result<Vec<f64>, StoreError> {
    let frames = read_video_frames(&run_dir.join(VIDEO_FRAMES_FILE), true)?;
    let clock = super::frame_time::FrameClock::of_run(meta);
    Ok(frames.iter().map(|f| clock.exposure_end_s(f.2)).collect())
}

/// What `poolside inspect` and the LED check report about sync.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyncCheck {
    pub verified: bool,
    pub reason: String,
    pub offset_mean_ms: Option<f64>,
    pub offset_sd_ms: Option<f64>,
    pub edges_used: usize,
}

impl Default for SyncCheck {
    fn default() -> Self {
        Self {
            verified: false,
            reason: "sync not verified: no camera in this run".into(),
            offset_mean_ms: None,
            offset_sd_ms: None,
            edges_used: 0,
        }
    }
}

/// `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunMeta {
    pub schema: String,
    pub schema_version: u32,
    pub run_id: String,
    pub number: u32,
    pub session: String,
    pub athlete_id: String,
    pub description: String,
    pub comments: String,
    pub tow_speed_m_s: Option<f64>,
    pub status: RunStatus,
    /// Wall-clock time of the session clock's epoch (RFC 3339, UTC).
    pub session_epoch_wall: String,
    pub created_wall: String,
    pub started_s: f64,
    pub stopped_s: Option<f64>,
    pub duration_s: f64,
    pub simulated: bool,
    pub simulation: Option<serde_json::Value>,
    pub calibration: CalibrationRef,
    pub zero_counts: Option<[f64; 3]>,
    pub daq: Option<DaqRunInfo>,
    pub summary: RunSummary,
    pub mean_window: Option<MeanWindow>,
    pub sync: SyncCheck,
    pub video: Option<VideoInfo>,
    pub recovery: Option<Recovery>,
    /// The run was ended by something other than Stop or its duration
    /// (e.g. `signal: SIGTERM`), at `at_s` of the run.
    pub cut: Option<StreamCut>,
    pub warnings: Vec<String>,
    /// The write that failed and cut the run (disk full, I/O error).
    #[serde(default)]
    pub write_failure: Option<super::disk::WriteFailure>,
    /// Per IMU: plausibility counts, or why it failed (issue 13).
    pub imu: Vec<crate::run::imu::ImuRunCounts>,
}

impl Default for RunMeta {
    fn default() -> Self {
        Self {
            schema: RUN_SCHEMA.into(),
            schema_version: RUN_VERSION,
            run_id: String::new(),
            number: 0,
            session: String::new(),
            athlete_id: String::new(),
            description: String::new(),
            comments: String::new(),
            tow_speed_m_s: None,
            status: RunStatus::Recording,
            session_epoch_wall: String::new(),
            created_wall: String::new(),
            started_s: 0.0,
            stopped_s: None,
            duration_s: 0.0,
            simulated: false,
            simulation: None,
            calibration: CalibrationRef::default(),
            zero_counts: None,
            daq: None,
            summary: RunSummary::default(),
            mean_window: None,
            sync: SyncCheck::default(),
            video: None,
            recovery: None,
            cut: None,
            warnings: Vec::new(),
            write_failure: None,
            imu: Vec::new(),
        }
    }
}

impl RunMeta {
    pub fn load(run_dir: &Path) -> Result<Self, StoreError> {
        read_json(&run_dir.join(RUN_FILE), RUN_SCHEMA, RUN_VERSION, "run")
    }

    pub fn save(&self, run_dir: &Path) -> Result<(), StoreError> {
        write_json_atomic(&run_dir.join(RUN_FILE), self)
    }

    /// Marks a saved run as ended at `at_s` (run time, clamped to its
    /// duration) by something other than Stop, e.g. `signal: SIGTERM`,
    /// with a warning saying so.
    pub fn mark_cut(run_dir: &Path, at_s: f64, reason: &str) -> Result<Self, StoreError> {
        let mut m = Self::load(run_dir)?;
        let at_s = at_s.min(m.duration_s);
        m.cut = Some(StreamCut {
            at_s,
            reason: reason.to_string(),
            reconnected_at_s: None,
        });
        m.warnings
            .push(format!("recording ended at {at_s:.2} s: {reason}"));
        m.save(run_dir)?;
        Ok(m)
    }
}

/// English month names, as in iDAQ's folder names.
const MONTHS: [&str; 12] = [
    "January",
    "February",
    "March",
    "April",
    "May",
    "June",
    "July",
    "August",
    "September",
    "October",
    "November",
    "December",
];

/// `YYYY-Month-DD`, the date part of a run folder.
pub fn run_date(date: chrono::NaiveDate) -> String {
    use chrono::Datelike;
    format!(
        "{:04}-{}-{:02}",
        date.year(),
        MONTHS[date.month0() as usize],
        date.day()
    )
}

/// Athlete IDs go into folder names: keep them to safe characters. The
/// one rule for every place that takes an ID (the operator's field as it
/// is typed, Arm, Trigger, `poolside record`, the run folder); the message
/// says what to change.
pub fn validate_athlete_id(id: &str) -> Result<(), StoreError> {
    const RULE: &str = "1–32 letters, digits or '-'";
    let why = if id.is_empty() {
        "is empty".to_string()
    } else if id.chars().count() > 32 {
        format!("has {} characters", id.chars().count())
    } else if let Some(c) = id
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '-'))
    {
        let name = match c {
            ' ' => "a space".to_string(),
            c if c.is_control() => "a control character".to_string(),
            c => format!("'{c}'"),
        };
        format!("contains {name}")
    } else {
        return Ok(());
    };
    Err(StoreError::Invalid(format!(
        "athlete ID '{}' {why}: use {RULE} (e.g. '{}')",
        crate::text::excerpt(id, 40),
        suggest_athlete_id(id)
    )))
}

/// An ID the rule accepts, made from `id`: runs of other characters become
/// one '-', at most 32 characters ("Jane Doe" → "Jane-Doe").
fn suggest_athlete_id(id: &str) -> String {
    let mut out = String::new();
    for c in id.trim().chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c);
        } else if !out.ends_with('-') && !out.is_empty() {
            out.push('-');
        }
    }
    let out: String = out.trim_end_matches('-').chars().take(32).collect();
    if out.is_empty() { "A1".into() } else { out }
}

/// A session name is one folder name under the data root: not empty, not
/// `.` or `..` (which would put the session, and the index beside it,
/// somewhere else), no path separator, no control character.
pub fn validate_session_name(name: &str) -> Result<(), StoreError> {
    let why = if name.is_empty() {
        Some("is empty")
    } else if name == "." || name == ".." {
        Some("names no folder of its own")
    } else if name.contains(['/', '\\']) {
        Some("contains a path separator")
    } else if name.chars().any(char::is_control) {
        Some("contains a control character")
    } else if name.len() > 200 {
        Some("is longer than 200 bytes")
    } else {
        None
    };
    match why {
        Some(why) => Err(StoreError::Invalid(format!(
            "session name '{}' {why}: a session is one folder name, e.g. 2026-12-14_pool",
            crate::text::terminal_safe(name)
        ))),
        None => Ok(()),
    }
}

/// The session name a session path ends in, checked as
/// [`validate_session_name`] (`..`, `.`, `/` and the like name no session).
pub fn session_name_of(path: &Path) -> Result<String, StoreError> {
    let shown = path.display().to_string();
    match path.components().next_back() {
        Some(std::path::Component::Normal(n)) => {
            let name = n.to_str().ok_or_else(|| {
                StoreError::Invalid(format!(
                    "session folder '{}': the name is not valid Unicode",
                    crate::text::terminal_safe(&shown)
                ))
            })?;
            validate_session_name(name)?;
            Ok(name.to_string())
        }
        _ => Err(StoreError::Invalid(format!(
            "session folder '{}' does not end in a session name (e.g. 2026-12-14_pool)",
            crate::text::terminal_safe(&shown)
        ))),
    }
}

/// Orders run folder names (`YYYY-Month-DD_Athlete_ID_NNN`) by date, then
/// run number as a number (so `_1000` follows `_999`); other names after
/// them, by name.
pub fn run_order_key(name: &str) -> (bool, Option<(chrono::NaiveDate, u64)>, String) {
    let parsed = (|| {
        let (date, rest) = name.split_once('_')?;
        let mut p = date.splitn(3, '-');
        let y: i32 = p.next()?.parse().ok()?;
        let month = p.next()?;
        let m = MONTHS.iter().position(|&m| m == month)? as u32 + 1;
        let d: u32 = p.next()?.parse().ok()?;
        let n: u64 = rest.rsplit('_').next()?.parse().ok()?;
        Some((chrono::NaiveDate::from_ymd_opt(y, m, d)?, n))
    })();
    (parsed.is_none(), parsed, name.to_string())
}

#[derive(Debug, Clone)]
pub struct SessionDir {
    pub path: PathBuf,
}

#[derive(Serialize, Deserialize, Default)]
struct Counter {
    schema: String,
    schema_version: u32,
    /// Last run number used per date.
    last: std::collections::BTreeMap<String, u32>,
}

impl SessionDir {
    /// Opens a session folder, creating it if needed; refuses a path that
    /// does not end in a valid session name.
    pub fn open_or_create(path: &Path) -> Result<Self, StoreError> {
        session_name_of(path)?;
        // Without its `.` components (`x/.` is `x`).
        let path: PathBuf = path.components().collect();
        std::fs::create_dir_all(&path).map_err(|e| StoreError::io(&path, e))?;
        Ok(Self { path })
    }

    pub fn name(&self) -> String {
        self.path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// The folder that holds sessions and the database.
    pub fn data_root(&self) -> PathBuf {
        let abs = std::path::absolute(&self.path).unwrap_or_else(|_| self.path.clone());
        abs.parent().map(Path::to_path_buf).unwrap_or(abs)
    }

    /// Creates the next run folder. Numbers increase per day across all
    /// athletes, are never reused (a counter file remembers deleted ones)
    /// and a folder is never overwritten (`create_dir` fails if it exists).
    /// An OS lock on the session folder makes the whole step one at a time
    /// across processes; past the largest number the day's runs are
    /// refused, never wrapped.
    pub fn create_run_folder(
        &self,
        athlete_id: &str,
        date: chrono::NaiveDate,
    ) -> Result<(PathBuf, u32), StoreError> {
        validate_athlete_id(athlete_id)?;
        let day = run_date(date);
        // The folder itself is locked (flock takes a directory's
        // descriptor): no lock file to leave behind, and the counter file,
        // replaced by rename, could not carry the lock.
        let lock = File::open(&self.path).map_err(|e| StoreError::io(&self.path, e))?;
        lock.lock().map_err(|e| StoreError::io(&self.path, e))?;
        let counter_path = self.path.join(COUNTER_FILE);
        let mut counter: Counter = std::fs::read(&counter_path)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        let mut n = counter.last.get(&day).copied().unwrap_or(0);
        // Folders copied in from elsewhere count too.
        if let Ok(rd) = std::fs::read_dir(&self.path) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if let Some(rest) = name.strip_prefix(&format!("{day}_Athlete_"))
                    && let Some(num) = rest.rsplit('_').next().and_then(|s| s.parse::<u32>().ok())
                {
                    n = n.max(num);
                }
            }
        }
        loop {
            n = n.checked_add(1).ok_or_else(|| {
                StoreError::Invalid(format!(
                    "{}: run numbers for {day} have reached the largest ({}); record into a new session folder",
                    self.path.display(),
                    u32::MAX
                ))
            })?;
            let dir = self.path.join(format!("{day}_Athlete_{athlete_id}_{n:03}"));
            match std::fs::create_dir(&dir) {
                Ok(()) => {
                    counter.schema = "poolside.run-counter".into();
                    counter.schema_version = 1;
                    counter.last.insert(day, n);
                    // A full disk refusing the counter leaves no empty folder.
                    write_json_atomic(&counter_path, &counter).inspect_err(|_| {
                        let _ = std::fs::remove_dir(&dir);
                    })?;
                    return Ok((dir, n));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(StoreError::io(&dir, e)),
            }
        }
    }

    /// Run folders in this session, oldest first (by date and number).
    pub fn runs(&self) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&self.path)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.join(RUN_FILE).exists())
            .collect();
        v.sort_by_cached_key(|p| {
            run_order_key(&p.file_name().unwrap_or_default().to_string_lossy())
        });
        v
    }
}

/// Appends CSV rows and flushes on a time budget, so a crash loses at most
/// the last `flush_every` of data while the disk sees few writes. A failed
/// write cuts the file back to its last whole row (see [`super::disk`]).
pub struct StreamWriter {
    out: super::disk::Appender,
    path: PathBuf,
    last_flush: Instant,
    flush_every: Duration,
    pub rows: u64,
}

impl StreamWriter {
    pub fn create(path: &Path, header: &str) -> Result<Self, StoreError> {
        Self::create_with(path, header, &super::disk::file_opener())
    }

    /// As [`StreamWriter::create`], the file opened by `open` (the tests'
    /// faulty disk, or a real file).
    pub fn create_with(
        path: &Path,
        header: &str,
        open: &super::disk::SinkOpener,
    ) -> Result<Self, StoreError> {
        let f = open(path).map_err(|e| StoreError::io(path, e))?;
        let mut w = Self {
            out: super::disk::Appender::new(f, 256 * 1024),
            path: path.to_path_buf(),
            last_flush: Instant::now(),
            flush_every: Duration::from_millis(50),
            rows: 0,
        };
        w.out
            .push(&[header.as_bytes(), b"\n"])
            .map_err(|e| StoreError::io(path, e))?;
        w.flush()?;
        Ok(w)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn row(&mut self, line: &str) -> Result<(), StoreError> {
        self.out
            .push(&[line.as_bytes(), b"\n"])
            .map_err(|e| StoreError::io(&self.path, e))?;
        self.rows += 1;
        if self.last_flush.elapsed() >= self.flush_every {
            self.flush()?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), StoreError> {
        self.last_flush = Instant::now();
        self.out.flush().map_err(|e| StoreError::io(&self.path, e))
    }

    /// Set once a write failed: what the file kept and lost.
    pub fn failure(&self) -> Option<&super::disk::AppendFailure> {
        self.out.failure()
    }

    /// Stops writing without flushing (the run was cut earlier).
    pub fn abandon(&mut self) {
        self.out.abandon();
    }

    /// Flush and fsync: used at Stop.
    pub fn finish(mut self) -> Result<(), StoreError> {
        self.flush()?;
        self.out
            .sync_all()
            .map_err(|e| StoreError::io(&self.path, e))
    }
}

/// One `daq.csv` row.
pub fn daq_row(s: &DaqSample) -> String {
    use std::fmt::Write as _;
    let mut r = String::with_capacity(200);
    let _ = write!(
        r,
        "{},{:.6},{:.6},{:.6},{},{},{},{},{},{:.6},{:.4},{:.4},{:.4}",
        s.seq,
        s.device_s,
        s.arrival_s,
        s.t_s,
        s.encoder,
        s.force_counts[0],
        s.force_counts[1],
        s.force_counts[2],
        s.led as u8,
        s.line_m,
        s.force_n[0],
        s.force_n[1],
        s.force_n[2]
    );
    for i in 0..MAX_ANALOG {
        if i < s.n_analog as usize {
            let _ = write!(r, ",{}", s.analog[i]);
        } else {
            r.push(',');
        }
    }
    r
}

/// A DAQ stream read back from `daq.csv`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DaqTable {
    pub seq: Vec<u32>,
    pub device_s: Vec<f64>,
    pub arrival_s: Vec<f64>,
    pub t_s: Vec<f64>,
    pub encoder: Vec<i32>,
    pub force_counts: [Vec<i32>; 3],
    pub led: Vec<bool>,
    pub line_m: Vec<f64>,
    pub force_n: [Vec<f64>; 3],
    /// A half-written last line (a crash) was dropped.
    pub dropped_partial_line: bool,
    /// Damaged lines skipped (recovering only): what power loss or a bad
    /// sector leaves inside a file, and the first few, shown safely.
    pub damaged: DamagedLines,
}

/// Lines of a stream file that could not be read and were skipped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DamagedLines {
    pub count: u64,
    pub bytes: u64,
    /// The first damaged line's number (1 = the header).
    pub first_line: Option<usize>,
    /// The first few, as `line N: reason` with control characters escaped.
    pub first: Vec<String>,
}

impl DamagedLines {
    const KEPT: usize = 5;

    pub fn add(&mut self, line: usize, raw_len: usize, reason: &str) {
        self.count += 1;
        self.bytes += raw_len as u64 + 1;
        self.first_line.get_or_insert(line);
        if self.first.len() < Self::KEPT {
            self.first
                .push(format!("line {line}: {}", crate::text::excerpt(reason, 80)));
        }
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
}

impl DaqTable {
    pub fn len(&self) -> usize {
        self.seq.len()
    }

    pub fn is_empty(&self) -> bool {
        self.seq.is_empty()
    }

    /// Reads `daq.csv`. With `recovering`, a damaged last line (what a
    /// crash leaves) is dropped and noted, and damaged lines elsewhere are
    /// skipped and counted (good data is never discarded for bad lines);
    /// without, any bad line is an error naming it.
    pub fn read(path: &Path, recovering: bool) -> Result<Self, StoreError> {
        let f = File::open(path).map_err(|e| StoreError::io(path, e))?;
        let mut lines = BufReader::new(f).split(b'\n').enumerate().peekable();
        let bad = |line: usize, message: String| StoreError::BadCsv {
            path: path.to_path_buf(),
            line,
            message,
        };
        match lines.next() {
            Some((_, Ok(h))) if String::from_utf8_lossy(&h).trim_end() == DAQ_HEADER => {}
            Some((_, Ok(h))) => {
                return Err(bad(
                    1,
                    format!(
                        "not a poolside DAQ stream (header '{}')",
                        String::from_utf8_lossy(&h)
                            .chars()
                            .take(60)
                            .collect::<String>()
                    ),
                ));
            }
            Some((_, Err(e))) => return Err(StoreError::io(path, e)),
            None => return Err(bad(1, "the file is empty (no header)".into())),
        }
        let mut t = DaqTable::default();
        while let Some((i, line)) = lines.next() {
            let line = line.map_err(|e| StoreError::io(path, e))?;
            let is_last = lines.peek().is_none();
            if line.is_empty() && is_last {
                break;
            }
            match parse_daq_line(&line) {
                Ok(row) => t.push(row),
                Err(_) if is_last && recovering => t.dropped_partial_line = true,
                Err(msg) if recovering => t.damaged.add(i + 1, line.len(), &msg),
                Err(msg) => return Err(bad(i + 1, crate::text::excerpt(&msg, 80))),
            }
        }
        Ok(t)
    }

    fn push(&mut self, r: DaqRow) {
        self.seq.push(r.seq);
        self.device_s.push(r.device_s);
        self.arrival_s.push(r.arrival_s);
        self.t_s.push(r.t_s);
        self.encoder.push(r.encoder);
        self.led.push(r.led);
        self.line_m.push(r.line_m);
        for k in 0..3 {
            self.force_counts[k].push(r.force_counts[k]);
            self.force_n[k].push(r.force_n[k]);
        }
    }
}

struct DaqRow {
    seq: u32,
    device_s: f64,
    arrival_s: f64,
    t_s: f64,
    encoder: i32,
    force_counts: [i32; 3],
    led: bool,
    line_m: f64,
    force_n: [f64; 3],
}

fn parse_daq_line(line: &[u8]) -> Result<DaqRow, String> {
    let s = std::str::from_utf8(line).map_err(|_| "not text".to_string())?;
    let f: Vec<&str> = s.trim_end_matches('\r').split(',').collect();
    if f.len() != 13 + MAX_ANALOG {
        return Err(format!("{} fields, expected {}", f.len(), 13 + MAX_ANALOG));
    }
    fn p<T: std::str::FromStr>(f: &[&str], i: usize, name: &str) -> Result<T, String> {
        f[i].parse::<T>()
            .map_err(|_| format!("bad {name} '{}'", crate::text::excerpt(f[i], 24)))
    }
    let led = match f[8] {
        "0" => false,
        "1" => true,
        other => return Err(format!("bad led '{}'", crate::text::excerpt(other, 24))),
    };
    Ok(DaqRow {
        seq: p(&f, 0, "seq")?,
        device_s: p(&f, 1, "device_s")?,
        arrival_s: p(&f, 2, "arrival_s")?,
        t_s: p(&f, 3, "t_s")?,
        encoder: p(&f, 4, "encoder_counts")?,
        force_counts: [
            p(&f, 5, "force1_counts")?,
            p(&f, 6, "force2_counts")?,
            p(&f, 7, "force3_counts")?,
        ],
        led,
        line_m: p(&f, 9, "line_m")?,
        force_n: [
            p(&f, 10, "force1_n")?,
            p(&f, 11, "force2_n")?,
            p(&f, 12, "force3_n")?,
        ],
    })
}

/// `signals.csv` read back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Signals {
    pub t_s: Vec<f64>,
    pub line_m: Vec<f64>,
    pub distance_m: Vec<f64>,
    pub velocity_m_s: Vec<f64>,
    pub force_n: [Vec<f64>; 3],
    pub force_total_n: Vec<f64>,
    pub led: Vec<bool>,
}

impl Signals {
    pub fn write(&self, path: &Path) -> Result<(), StoreError> {
        use std::fmt::Write as _;
        let mut s = String::with_capacity(self.t_s.len() * 90 + 100);
        s.push_str(SIGNALS_HEADER);
        s.push('\n');
        for i in 0..self.t_s.len() {
            let _ = writeln!(
                s,
                "{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:.4},{}",
                self.t_s[i],
                self.line_m[i],
                self.distance_m[i],
                self.velocity_m_s[i],
                self.force_n[0][i],
                self.force_n[1][i],
                self.force_n[2][i],
                self.force_total_n[i],
                self.led[i] as u8
            );
        }
        crate::files::write_atomic(path, s.as_bytes())
    }

    pub fn read(path: &Path) -> Result<Self, StoreError> {
        let text = std::fs::read_to_string(path).map_err(|e| StoreError::io(path, e))?;
        let bad = |line: usize, message: String| StoreError::BadCsv {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = text.lines();
        if lines.next().map(str::trim_end) != Some(SIGNALS_HEADER) {
            return Err(bad(
                1,
                "not a poolside signals file (header differs)".into(),
            ));
        }
        let mut s = Signals::default();
        for (i, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 9 {
                return Err(bad(i + 2, format!("{} fields, expected 9", f.len())));
            }
            let num = |k: usize| -> Result<f64, StoreError> {
                f[k].parse::<f64>()
                    .map_err(|_| bad(i + 2, format!("bad number '{}' in column {}", f[k], k + 1)))
            };
            s.t_s.push(num(0)?);
            s.line_m.push(num(1)?);
            s.distance_m.push(num(2)?);
            s.velocity_m_s.push(num(3)?);
            for k in 0..3 {
                s.force_n[k].push(num(4 + k)?);
            }
            s.force_total_n.push(num(7)?);
            s.led.push(f[8] == "1");
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one athlete-ID rule says what is wrong and how to fix it.
    #[test]
    fn athlete_id_messages_name_the_fault_and_a_fix() {
        let msg = |id: &str| validate_athlete_id(id).unwrap_err().to_string();
        assert!(validate_athlete_id("A7").is_ok() && validate_athlete_id("Jane-Doe").is_ok());
        let m = msg("Jane Doe");
        assert!(
            m.contains("contains a space") && m.contains("'Jane-Doe'"),
            "{m}"
        );
        assert!(msg("").contains("is empty"));
        assert!(msg(&"x".repeat(33)).contains("has 33 characters"));
        assert!(msg("Zoë").contains("contains 'ë'"), "{}", msg("Zoë"));
        assert!(msg("a/b").contains("'a-b'"));
        assert!(msg("a\u{1b}[2J").contains("a control character"));
        assert!(
            !msg("a\u{1b}[2J").contains('\u{1b}'),
            "the message carries an ESC"
        );
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("poolside-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn run_folders_number_per_day_and_never_reuse() {
        let d = tmp("numbers");
        let s = SessionDir::open_or_create(&d.join("2026-12-14_test")).unwrap();
        let day = chrono::NaiveDate::from_ymd_opt(2026, 12, 14).unwrap();
        let (a, n1) = s.create_run_folder("A1", day).unwrap();
        let (b, n2) = s.create_run_folder("B7", day).unwrap();
        assert_eq!((n1, n2), (1, 2));
        assert!(a.ends_with("2026-December-14_Athlete_A1_001"));
        assert!(b.ends_with("2026-December-14_Athlete_B7_002"));
        std::fs::remove_dir(&b).unwrap();
        let (_, n3) = s.create_run_folder("A1", day).unwrap();
        assert_eq!(n3, 3, "a deleted run's number is not reused");
        let next_day = day.succ_opt().unwrap();
        assert_eq!(s.create_run_folder("A1", next_day).unwrap().1, 1);
        assert!(s.create_run_folder("../evil", day).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn session_names_that_name_no_folder_of_their_own_are_refused() {
        for bad in ["", ".", "..", "a/b", "a\\b", "x\u{1b}[2Jy", "tab\there"] {
            let e = validate_session_name(bad).unwrap_err().to_string();
            assert!(e.starts_with("session name '"), "{bad:?}: {e}");
            assert!(!e.contains('\u{1b}'), "the message itself is safe: {e:?}");
        }
        validate_session_name("2026-12-14_pool ünï").unwrap();
        let d = tmp("session-names");
        let inner = d.join("inner");
        for p in [
            inner.join(".."),
            inner.join("x/.."),
            PathBuf::from("."),
            PathBuf::from(".."),
            PathBuf::from("/"),
            PathBuf::new(),
        ] {
            let e = SessionDir::open_or_create(&p).unwrap_err().to_string();
            assert!(e.contains("session"), "{p:?}: {e}");
        }
        assert!(
            !d.join("inner").exists(),
            "a refused session makes no folder"
        );
        // A trailing `/.` still names the folder before it.
        let s = SessionDir::open_or_create(&d.join("2026-12-14_x/.")).unwrap();
        assert_eq!(s.name(), "2026-12-14_x");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_run_counter_refuses_at_its_largest_and_numbers_sort_as_numbers() {
        let d = tmp("counter-max");
        let s = SessionDir::open_or_create(&d.join("2026-12-14_max")).unwrap();
        let day = chrono::NaiveDate::from_ymd_opt(2026, 12, 14).unwrap();
        let counter = s.path.join(COUNTER_FILE);
        let at = |n: u32| {
            std::fs::write(
                &counter,
                format!(
                    r#"{{"schema":"poolside.run-counter","schema_version":1,"last":{{"2026-December-14":{n}}}}}"#
                ),
            )
            .unwrap()
        };
        at(u32::MAX - 1);
        let (dir, n) = s.create_run_folder("A1", day).unwrap();
        assert_eq!(n, u32::MAX);
        assert!(dir.ends_with("2026-December-14_Athlete_A1_4294967295"));
        let before = std::fs::read(&counter).unwrap();
        let e = s.create_run_folder("A1", day).unwrap_err().to_string();
        assert!(
            e.contains("largest (4294967295)") && e.contains("new session"),
            "{e}"
        );
        assert_eq!(
            std::fs::read(&counter).unwrap(),
            before,
            "the counter is kept"
        );
        assert!(!s.path.join("2026-December-14_Athlete_A1_000").exists());
        assert_eq!(
            std::fs::read_dir(&s.path)
                .unwrap()
                .flatten()
                .filter(|e| e.path().is_dir())
                .count(),
            1
        );
        std::fs::remove_dir_all(&dir).unwrap();

        // Past 999 the numbers keep their order; months sort by date.
        at(997);
        let mut made = Vec::new();
        for _ in 0..4 {
            made.push(s.create_run_folder("A1", day).unwrap().0);
        }
        let april = s
            .create_run_folder("B2", chrono::NaiveDate::from_ymd_opt(2026, 4, 2).unwrap())
            .unwrap()
            .0;
        for r in made.iter().chain([&april]) {
            RunMeta::default().save(r).unwrap();
        }
        let names: Vec<String> = s
            .runs()
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "2026-April-02_Athlete_B2_001",
                "2026-December-14_Athlete_A1_998",
                "2026-December-14_Athlete_A1_999",
                "2026-December-14_Athlete_A1_1000",
                "2026-December-14_Athlete_A1_1001",
            ]
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn daq_csv_round_trip_and_damaged_files() {
        let d = tmp("csv");
        let p = d.join(DAQ_FILE);
        let mut w = StreamWriter::create(&p, DAQ_HEADER).unwrap();
        let s = DaqSample {
            seq: 7,
            device_s: 3.5,
            arrival_s: 1.25,
            t_s: 1.2,
            encoder: 1234,
            force_counts: [1, 2, 3],
            led: true,
            n_analog: 2,
            analog: [5, -6, 0, 0, 0, 0, 0, 0],
            line_m: 0.3875,
            force_n: [0.5, 1.5, -2.0],
            flags: 0,
        };
        w.row(&daq_row(&s)).unwrap();
        w.row(&daq_row(&DaqSample { seq: 8, ..s })).unwrap();
        w.finish().unwrap();
        let t = DaqTable::read(&p, false).unwrap();
        assert_eq!(t.seq, vec![7, 8]);
        assert_eq!(t.force_counts[2], vec![3, 3]);
        assert!(t.led[0]);

        // Truncated last line: an error normally, dropped when recovering.
        let mut text = std::fs::read_to_string(&p).unwrap();
        text.push_str("9,3.6,1.3");
        std::fs::write(&p, &text).unwrap();
        let e = DaqTable::read(&p, false).unwrap_err();
        assert!(e.to_string().contains("line 4"), "{e}");
        let t = DaqTable::read(&p, true).unwrap();
        assert_eq!(t.len(), 2);
        assert!(t.dropped_partial_line);

        // A bad line in the middle: an error on a complete run; skipped,
        // counted and shown safely when recovering (the good lines kept).
        let lines: Vec<&str> = text.lines().collect();
        std::fs::write(
            &p,
            format!(
                "{}\n{}\n\0\x1b[2J{}\n{}\n",
                lines[0],
                lines[1],
                ",0".repeat(20),
                lines[2]
            ),
        )
        .unwrap();
        let e = DaqTable::read(&p, false).unwrap_err().to_string();
        assert!(e.contains("line 3"), "{e}");
        let t = DaqTable::read(&p, true).unwrap();
        assert_eq!(t.seq, vec![7, 8]);
        assert_eq!(t.damaged.count, 1);
        assert!(!t.damaged.first[0].contains('\x1b'), "{:?}", t.damaged);
        assert!(t.damaged.first[0].contains("line 3"), "{:?}", t.damaged);
        // Wrong file entirely.
        std::fs::write(&p, "a,b,c\n1,2,3\n").unwrap();
        assert!(
            DaqTable::read(&p, true)
                .unwrap_err()
                .to_string()
                .contains("not a poolside DAQ stream")
        );
        std::fs::write(&p, "").unwrap();
        assert!(DaqTable::read(&p, true).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn run_json_errors_are_clear() {
        let d = tmp("json");
        std::fs::write(
            d.join(RUN_FILE),
            "{\"schema\": \"poolside.run\", \"schema_version\": 1, \"number\": \"x\"}",
        )
        .unwrap();
        let e = RunMeta::load(&d).unwrap_err().to_string();
        assert!(
            e.contains("run.json") && e.contains("not valid JSON"),
            "{e}"
        );
        std::fs::write(
            d.join(RUN_FILE),
            "{\"schema\": \"poolside.run\", \"schema_version\": 7}",
        )
        .unwrap();
        assert!(RunMeta::load(&d).unwrap_err().to_string().contains("newer"));
        let m = RunMeta {
            athlete_id: "A1".into(),
            ..Default::default()
        };
        m.save(&d).unwrap();
        assert_eq!(RunMeta::load(&d).unwrap(), m);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn signals_reader_rejects_malformed() {
        let d = tmp("signals");
        let p = d.join(SIGNALS_FILE);
        std::fs::write(&p, format!("{SIGNALS_HEADER}\n1,2,3\n")).unwrap();
        assert!(
            Signals::read(&p)
                .unwrap_err()
                .to_string()
                .contains("line 2")
        );
        std::fs::write(&p, format!("{SIGNALS_HEADER}\n1,2,3,x,5,6,7,8,1\n")).unwrap();
        assert!(
            Signals::read(&p)
                .unwrap_err()
                .to_string()
                .contains("bad number")
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
