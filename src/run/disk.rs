//! Disk full and I/O errors while recording (issue 13, point 1).
//!
//! Every stream file of a run (`daq.csv`, `events.csv`, `video.avi`,
//! `video_frames.csv`, `imu_<segment>.csv`) is written through an
//! [`Appender`]: whole records (a CSV line, a video frame) are buffered and
//! handed to the OS together; when a write fails, the file is cut back to
//! its last whole record, so what is on disk always reads back. The first
//! failure of a run is a [`WriteFailure`], raised at once on a
//! [`WriteAlarm`] the command line and the app watch; the run is then
//! stopped and saved as cut with the reason.
//!
//! A full disk would also refuse `signals.csv` and `run.json` at Stop: a
//! [`Reserve`] file, grown with the recording, holds their room and is
//! given back just before they are written.
//!
//! [`FaultyDisk`] is the fault injector of the tests: a disk that takes so
//! many bytes, then answers ENOSPC, behind the same [`Sink`] seam the real
//! files use.

use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Where a stream's bytes go: a file, or a test's faulty disk in front of
/// one.
pub trait Sink: Write + Seek + Send {
    fn set_len(&mut self, len: u64) -> io::Result<()>;
    fn sync_all(&mut self) -> io::Result<()>;
}

impl Sink for File {
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        File::set_len(self, len)
    }
    fn sync_all(&mut self) -> io::Result<()> {
        File::sync_all(self)
    }
}

/// Opens a new stream file (never over an existing one).
pub type SinkOpener = Arc<dyn Fn(&Path) -> io::Result<Box<dyn Sink>> + Send + Sync>;

/// The real opener: a new file, `create_new` so a run never overwrites.
pub fn file_opener() -> SinkOpener {
    Arc::new(|p: &Path| {
        let f = File::options().write(true).create_new(true).open(p)?;
        Ok(Box::new(f) as Box<dyn Sink>)
    })
}

/// The OS's words for an I/O error, lower case as in a sentence:
/// "no space left on device (os error 28)".
pub fn os_error_text(e: &io::Error) -> String {
    let s = e.to_string();
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_lowercase().chain(c).collect(),
        None => s,
    }
}

/// How an append failed, for the file that failed.
#[derive(Debug, Clone, PartialEq)]
pub struct AppendFailure {
    pub kind: io::ErrorKind,
    pub raw_os_error: Option<i32>,
    pub message: String,
    /// Whole records on disk (the header counts as one).
    pub records_kept: u64,
    /// Records buffered when the write failed, not on disk.
    pub records_lost: u64,
    /// Bytes of a half-written last record cut off the file.
    pub partial_bytes: u64,
    /// The file could not be cut back to its last whole record.
    pub truncate_error: Option<String>,
}

impl AppendFailure {
    pub fn io_error(&self) -> io::Error {
        match self.raw_os_error {
            Some(code) => io::Error::from_raw_os_error(code),
            None => io::Error::new(self.kind, self.message.clone()),
        }
    }
}

/// Appends whole records and hands them to the OS in batches; a failed
/// write leaves the file ending at its last whole record.
pub struct Appender {
    sink: Box<dyn Sink>,
    buf: Vec<u8>,
    /// End of each buffered record in `buf`.
    ends: Vec<usize>,
    capacity: usize,
    /// Bytes of whole records on disk.
    pub committed_bytes: u64,
    pub committed_records: u64,
    failure: Option<AppendFailure>,
    /// Stopped by the owner (the run was cut): nothing more is written.
    abandoned: bool,
}

impl Appender {
    pub fn new(sink: Box<dyn Sink>, capacity: usize) -> Self {
        Self {
            sink,
            buf: Vec::with_capacity(capacity.min(1 << 20)),
            ends: Vec::new(),
            capacity,
            committed_bytes: 0,
            committed_records: 0,
            failure: None,
            abandoned: false,
        }
    }

    pub fn failure(&self) -> Option<&AppendFailure> {
        self.failure.as_ref()
    }

    /// Buffers one record (written at the next flush, or now when the
    /// buffer is full).
    pub fn push(&mut self, parts: &[&[u8]]) -> io::Result<()> {
        if let Some(f) = &self.failure {
            return Err(f.io_error());
        }
        if self.abandoned {
            return Err(io::Error::other("the stream was stopped"));
        }
        for p in parts {
            self.buf.extend_from_slice(p);
        }
        self.ends.push(self.buf.len());
        if self.buf.len() >= self.capacity {
            self.flush()?;
        }
        Ok(())
    }

    /// Bytes buffered, not yet handed to the OS.
    pub fn pending_bytes(&self) -> usize {
        self.buf.len()
    }

    /// Hands the buffered records to the OS. On an error the file is cut
    /// back to the last whole record that reached it.
    pub fn flush(&mut self) -> io::Result<()> {
        if let Some(f) = &self.failure {
            return Err(f.io_error());
        }
        if self.abandoned || self.buf.is_empty() {
            return Ok(());
        }
        let mut written = 0usize;
        let result = loop {
            if written == self.buf.len() {
                break Ok(());
            }
            match self.sink.write(&self.buf[written..]) {
                Ok(0) => break Err(io::Error::from(io::ErrorKind::WriteZero)),
                Ok(n) => written += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => break Err(e),
            }
        };
        match result {
            Ok(()) => {
                self.committed_bytes += self.buf.len() as u64;
                self.committed_records += self.ends.len() as u64;
                self.buf.clear();
                self.ends.clear();
                Ok(())
            }
            Err(e) => {
                let whole = self.ends.iter().take_while(|&&end| end <= written).count();
                let keep = if whole == 0 { 0 } else { self.ends[whole - 1] };
                let partial = (written - keep) as u64;
                self.committed_bytes += keep as u64;
                self.committed_records += whole as u64;
                let truncate_error = if partial > 0 {
                    let len = self.committed_bytes;
                    self.sink
                        .set_len(len)
                        .and_then(|_| self.sink.seek(SeekFrom::Start(len)).map(|_| ()))
                        .err()
                        .map(|e| os_error_text(&e))
                } else {
                    None
                };
                self.failure = Some(AppendFailure {
                    kind: e.kind(),
                    raw_os_error: e.raw_os_error(),
                    message: os_error_text(&e),
                    records_kept: self.committed_records,
                    records_lost: (self.ends.len() - whole) as u64,
                    partial_bytes: partial,
                    truncate_error,
                });
                self.buf.clear();
                self.ends.clear();
                Err(e)
            }
        }
    }

    /// Stops writing: what is buffered is dropped, not flushed (the run
    /// was cut at an earlier failure).
    pub fn abandon(&mut self) {
        self.abandoned = true;
        self.buf.clear();
        self.ends.clear();
    }

    pub fn sync_all(&mut self) -> io::Result<()> {
        self.sink.sync_all()
    }

    /// The sink, for writes outside the record stream (the AVI's closing
    /// index and header); the buffer must be flushed first.
    pub fn sink_mut(&mut self) -> &mut dyn Sink {
        &mut *self.sink
    }
}

impl Drop for Appender {
    fn drop(&mut self) {
        // As a BufWriter: what was accepted reaches the OS if it can.
        if self.failure.is_none() && !self.abandoned {
            let _ = self.flush();
        }
    }
}

/// The first write that failed in a run: which file, what the OS said,
/// when, and what of that file was kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct WriteFailure {
    /// The file's name in the run folder, e.g. `daq.csv`.
    pub file: String,
    pub path: PathBuf,
    /// The OS's words: "no space left on device (os error 28)".
    pub error: String,
    pub no_space: bool,
    /// Session time of the failed write.
    pub at_s: f64,
    /// Session time the recorder raised the alarm.
    pub reported_s: f64,
    /// Whole rows (or video frames) of that file kept, header excluded.
    pub rows_kept: u64,
    /// Rows that were waiting to be written and are lost.
    pub rows_lost: u64,
    /// A half-written last row was cut off (its bytes).
    pub partial_bytes: u64,
}

impl WriteFailure {
    pub fn new(path: &Path, f: &AppendFailure, header_records: u64, at_s: f64) -> Self {
        Self {
            rows_kept: f.records_kept.saturating_sub(header_records),
            rows_lost: f.records_lost,
            partial_bytes: f.partial_bytes,
            ..Self::base(path, f.message.clone(), f.raw_os_error, at_s)
        }
    }

    /// A failure without an append (creating a file, an I/O error from
    /// elsewhere).
    pub fn from_io(path: &Path, e: &io::Error, at_s: f64) -> Self {
        Self::base(path, os_error_text(e), e.raw_os_error(), at_s)
    }

    fn base(path: &Path, error: String, os_error: Option<i32>, at_s: f64) -> Self {
        Self {
            file: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            path: path.to_path_buf(),
            error,
            no_space: os_error == Some(libc::ENOSPC),
            at_s,
            reported_s: at_s,
            ..Default::default()
        }
    }

    /// `write error: daq.csv: no space left on device (os error 28)`, the
    /// reason a cut run carries.
    pub fn reason(&self) -> String {
        format!("write error: {}: {}", self.file, self.error)
    }

    /// What was kept and dropped, in words.
    pub fn kept_text(&self) -> String {
        let unit = if self.file.ends_with(".avi") {
            "frame"
        } else {
            "row"
        };
        format!(
            "{} kept {} whole {unit}s, {} waiting {unit}s lost{}",
            self.file,
            self.rows_kept,
            self.rows_lost,
            if self.partial_bytes > 0 {
                format!(
                    ", a partial last {unit} ({} bytes) dropped",
                    self.partial_bytes
                )
            } else {
                String::new()
            }
        )
    }
}

/// The first write failure of a run, shared between the thread that
/// writes and those that watch (the command line, the app's rig worker).
#[derive(Debug, Clone, Default)]
pub struct WriteAlarm(Arc<Mutex<Option<WriteFailure>>>);

impl WriteAlarm {
    /// Keeps the first failure; later ones are the caller's to log.
    /// Returns whether this one was the first.
    pub fn raise(&self, f: WriteFailure) -> bool {
        let Ok(mut g) = self.0.lock() else {
            return false;
        };
        if g.is_some() {
            return false;
        }
        *g = Some(f);
        true
    }

    pub fn get(&self) -> Option<WriteFailure> {
        self.0.lock().ok().and_then(|g| g.clone())
    }

    /// Ready for the next run.
    pub fn clear(&self) {
        if let Ok(mut g) = self.0.lock() {
            *g = None;
        }
    }
}

/// The reserve files in a run folder, the recorder's and the IMUs'
/// (removed at Stop; a crash can leave them, and recovery removes them).
pub const RESERVE_FILE: &str = ".poolside-reserve";
pub const IMU_RESERVE_FILE: &str = ".poolside-reserve-imu";

/// Removes reserve files a crash left.
pub fn remove_reserves(dir: &Path) {
    for n in [RESERVE_FILE, IMU_RESERVE_FILE] {
        let _ = std::fs::remove_file(dir.join(n));
    }
}
/// Room for `run.json`, `imu.json` and the like.
pub const RESERVE_BASE_BYTES: u64 = 128 * 1024;
/// The reserve grows in steps this big.
const RESERVE_STEP_BYTES: u64 = 256 * 1024;
/// A `signals.csv` row is at most this long (measured: 69 bytes on a
/// typical run; 100 leaves room for larger numbers).
pub const SIGNALS_ROW_BYTES: u64 = 100;
/// An `imu_angles.csv` row (5 numbers): at most this long.
pub const ANGLES_ROW_BYTES: u64 = 100;

/// Disk space held for the files written at Stop, given back just before
/// they are written. Space is allocated (`posix_fallocate`), not written.
pub struct Reserve {
    path: PathBuf,
    file: Option<File>,
    held: u64,
    /// The disk refused to give more; not asked again.
    refused: bool,
}

impl Reserve {
    /// Creates the reserve with `RESERVE_BASE_BYTES`; `None` if even the
    /// file cannot be made (the first stream write will say why).
    pub fn create(dir: &Path, name: &str) -> Option<Self> {
        let path = dir.join(name);
        let file = File::options()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .ok()?;
        let mut r = Self {
            path,
            file: Some(file),
            held: 0,
            refused: false,
        };
        r.ensure(RESERVE_BASE_BYTES);
        Some(r)
    }

    pub fn held_bytes(&self) -> u64 {
        self.held
    }

    /// Holds at least `bytes` (in whole steps), if the disk has them.
    pub fn ensure(&mut self, bytes: u64) {
        if bytes <= self.held || self.refused {
            return;
        }
        let Some(f) = &self.file else { return };
        let want = bytes.div_ceil(RESERVE_STEP_BYTES) * RESERVE_STEP_BYTES;
        use std::os::fd::AsRawFd;
        // SAFETY: a valid open descriptor; the range is within off_t.
        let rc = unsafe { libc::posix_fallocate(f.as_raw_fd(), 0, want as libc::off_t) };
        if rc == 0 {
            self.held = want;
        } else {
            self.refused = true;
        }
    }

    /// Gives the space back (removes the file).
    pub fn release(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.path);
            self.held = 0;
        }
    }
}

impl Drop for Reserve {
    fn drop(&mut self) {
        self.release();
    }
}

/// Removes a run folder unless told to keep it: a run whose start failed
/// (the disk full before the first row) leaves nothing behind.
pub struct RemoveUnlessKept {
    dir: Option<PathBuf>,
}

impl RemoveUnlessKept {
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: Some(dir.to_path_buf()),
        }
    }
    pub fn keep(mut self) {
        self.dir = None;
    }
}

impl Drop for RemoveUnlessKept {
    fn drop(&mut self) {
        if let Some(d) = self.dir.take() {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// Whether a run folder holds recorded data: a stream file with a row
/// after its header.
pub fn holds_data(dir: &Path) -> bool {
    let has_row = |p: &Path| -> bool {
        use std::io::Read;
        let Ok(f) = File::open(p) else { return false };
        let mut head = Vec::new();
        let _ = f.take(64 * 1024).read_to_end(&mut head);
        head.iter().filter(|&&b| b == b'\n').count() >= 2
    };
    if has_row(&dir.join(super::layout::DAQ_FILE))
        || has_row(&dir.join(super::layout::VIDEO_FRAMES_FILE))
    {
        return true;
    }
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .any(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with("imu_") && n.ends_with(".csv") && has_row(&e.path())
        })
}

/// Marks a run cut by a write failure: `cut` with the reason, the failure
/// itself in `write_failure`, and a warning in words.
pub fn mark_failed(meta: &mut super::store::RunMeta, f: &WriteFailure) {
    let at_s = (f.at_s - meta.started_s).max(0.0);
    meta.cut = Some(super::store::StreamCut {
        at_s,
        reason: f.reason(),
        reconnected_at_s: None,
    });
    meta.warnings.push(format!(
        "recording ended at {at_s:.2} s: {}; {}",
        f.reason(),
        f.kept_text()
    ));
    meta.write_failure = Some(f.clone());
}

/// The command line's line for a failed write, `seen_s` being when it is
/// printed (session time, as the failure's own times).
pub fn failure_line(f: &WriteFailure, seen_s: f64) -> String {
    format!(
        "WRITE FAILED at {:.3} s (reported {:.3} s, seen {:.3} s): {}: {}; stopping the run, what was written is kept and the run marked cut",
        f.at_s,
        f.reported_s,
        seen_s,
        f.path.display(),
        f.error
    )
}

/// Free bytes for an unprivileged writer on the filesystem holding `path`
/// (or its nearest existing ancestor).
pub fn free_bytes(path: &Path) -> io::Result<u64> {
    let mut p = std::path::absolute(path)?;
    while !p.exists() {
        if !p.pop() {
            return Err(io::Error::from(io::ErrorKind::NotFound));
        }
    }
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(p.as_os_str().as_bytes())
        .map_err(|_| io::Error::from(io::ErrorKind::InvalidInput))?;
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: a NUL-terminated path and a zeroed struct to fill.
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok((s.f_bavail as u64).saturating_mul(s.f_frsize as u64))
}

/// The synthetic camera's JPEG, bytes per pixel (measured: 40.6 kB per
/// 640×480 frame at quality 85 with noise, `poolside record --simulate`),
/// used until the camera has delivered frames to measure.
pub const JPEG_BYTES_PER_PIXEL: f64 = 0.132;
/// An `imu_<segment>.csv` row with the Shimmer3's nine channels (measured:
/// 233 bytes on a simulated run).
pub const IMU_ROW_BYTES: f64 = 240.0;
/// A Shimmer3 streams at this rate (Hz) in a run.
pub const IMU_RATE_HZ: f64 = 512.0;
/// How long the desktop app assumes a run lasts (it has no duration) when
/// it checks the free space.
pub const APP_RUN_ESTIMATE_S: f64 = 120.0;

/// What a run will write, bytes per second per stream.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunNeeds {
    pub daq_bytes_per_s: f64,
    pub video_bytes_per_s: f64,
    pub imu_bytes_per_s: f64,
    /// `signals.csv` and `imu_angles.csv`, written at Stop.
    pub derived_bytes_per_s: f64,
    pub duration_s: f64,
}

/// The recorder's view of the devices before a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct StreamFigures {
    pub daq_rate_hz: f64,
    /// Bytes of a `daq.csv` row with its newline (measured on a live
    /// sample when there is one).
    pub daq_row_bytes: f64,
    pub video_fps: f64,
    /// Mean JPEG bytes per frame the camera has delivered.
    pub jpeg_bytes: f64,
    pub imus: usize,
}

impl RunNeeds {
    pub fn estimate(s: &StreamFigures, duration_s: f64) -> Self {
        // An AVI frame costs its chunk header (8), a pad byte on average
        // (0.5) and an index entry (16) besides the JPEG;
        // video_frames.csv adds a row (~20).
        let frame = if s.jpeg_bytes > 0.0 {
            s.jpeg_bytes + 8.5 + 16.0 + 20.0
        } else {
            0.0
        };
        let angles = if s.imus > 0 {
            200.0 * ANGLES_ROW_BYTES as f64
        } else {
            0.0
        };
        Self {
            daq_bytes_per_s: s.daq_rate_hz * s.daq_row_bytes,
            video_bytes_per_s: s.video_fps * frame,
            imu_bytes_per_s: s.imus as f64 * IMU_RATE_HZ * IMU_ROW_BYTES,
            derived_bytes_per_s: s.daq_rate_hz * SIGNALS_ROW_BYTES as f64 + angles,
            duration_s,
        }
    }

    pub fn bytes_per_s(&self) -> f64 {
        self.daq_bytes_per_s
            + self.video_bytes_per_s
            + self.imu_bytes_per_s
            + self.derived_bytes_per_s
    }

    /// The whole run, with the reserve files' base.
    pub fn total_bytes(&self) -> u64 {
        (self.bytes_per_s() * self.duration_s) as u64 + 2 * RESERVE_BASE_BYTES
    }

    /// How long the free space lasts at this rate.
    pub fn seconds_for(&self, free: u64) -> f64 {
        free.saturating_sub(2 * RESERVE_BASE_BYTES) as f64 / self.bytes_per_s().max(1.0)
    }
}

fn mib(b: f64) -> String {
    format!("{:.1} MiB", b / (1024.0 * 1024.0))
}

/// The warning before a run when `dir`'s filesystem has less free space
/// than the run needs; `None` when there is room (or it cannot be told).
pub fn space_warning(dir: &Path, needs: &RunNeeds) -> Option<String> {
    let free = free_bytes(dir).ok()?;
    let need = needs.total_bytes();
    (free < need).then(|| {
        format!(
            "only {} free for {}; a {:.0} s run needs about {} ({}/s: DAQ {}/s, video {}/s, IMU {}/s, signals {}/s): it will be cut after about {:.1} s when the disk is full",
            mib(free as f64),
            dir.display(),
            needs.duration_s,
            mib(need as f64),
            mib(needs.bytes_per_s()),
            mib(needs.daq_bytes_per_s),
            mib(needs.video_bytes_per_s),
            mib(needs.imu_bytes_per_s),
            mib(needs.derived_bytes_per_s),
            needs.seconds_for(free)
        )
    })
}

/// A disk for the tests: takes `bytes`, then fails every write with
/// ENOSPC (short writes first, as a real filesystem gives). Shared by all
/// files it opens; cutting a file back gives its bytes back.
#[derive(Clone)]
pub struct FaultyDisk {
    left: Arc<Mutex<u64>>,
    /// When the first write was refused.
    pub first_refusal: Arc<Mutex<Option<Instant>>>,
    errno: i32,
}

impl FaultyDisk {
    pub fn new(bytes: u64) -> Self {
        Self::failing_with(bytes, libc::ENOSPC)
    }

    /// Any OS error, e.g. `libc::EIO`.
    pub fn failing_with(bytes: u64, errno: i32) -> Self {
        Self {
            left: Arc::new(Mutex::new(bytes)),
            first_refusal: Arc::new(Mutex::new(None)),
            errno,
        }
    }

    pub fn left(&self) -> u64 {
        self.left.lock().map(|g| *g).unwrap_or(0)
    }

    pub fn refused_at(&self) -> Option<Instant> {
        self.first_refusal.lock().ok().and_then(|g| *g)
    }

    pub fn wrap<S: Sink + 'static>(&self, inner: S) -> FaultyWriter<S> {
        FaultyWriter {
            inner,
            disk: self.clone(),
            pos: 0,
            end: 0,
        }
    }

    /// Opens new files on this disk (the recorder's seam).
    pub fn opener(&self) -> SinkOpener {
        let d = self.clone();
        Arc::new(move |p: &Path| {
            let f = File::options().write(true).create_new(true).open(p)?;
            Ok(Box::new(d.wrap(f)) as Box<dyn Sink>)
        })
    }
}

/// A [`Sink`] on a [`FaultyDisk`].
pub struct FaultyWriter<S> {
    inner: S,
    disk: FaultyDisk,
    pos: u64,
    end: u64,
}

impl<S: Sink> Write for FaultyWriter<S> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let mut left = self
            .disk
            .left
            .lock()
            .map_err(|_| io::Error::other("poisoned"))?;
        // Overwriting what is there costs nothing; growing costs bytes.
        let grow = (self.pos + buf.len() as u64).saturating_sub(self.end);
        let room = buf.len() as u64 - grow + grow.min(*left);
        if room == 0 {
            if let Ok(mut t) = self.disk.first_refusal.lock() {
                t.get_or_insert_with(Instant::now);
            }
            return Err(io::Error::from_raw_os_error(self.disk.errno));
        }
        let n = self.inner.write(&buf[..room as usize])?;
        let grew = (self.pos + n as u64).saturating_sub(self.end);
        *left -= grew.min(*left);
        self.pos += n as u64;
        self.end = self.end.max(self.pos);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl<S: Sink> Seek for FaultyWriter<S> {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }
}

impl<S: Sink> Sink for FaultyWriter<S> {
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        self.inner.set_len(len)?;
        if len < self.end {
            if let Ok(mut left) = self.disk.left.lock() {
                *left += self.end - len;
            }
            self.end = len;
        }
        Ok(())
    }
    fn sync_all(&mut self) -> io::Result<()> {
        self.inner.sync_all()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("poolside-disk-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_failed_write_leaves_the_file_at_its_last_whole_record() {
        let d = tmp("appender");
        let p = d.join("a.csv");
        let disk = FaultyDisk::new(100);
        let mut a = Appender::new((disk.opener())(&p).unwrap(), 1 << 20);
        a.push(&[b"header\n"]).unwrap();
        a.flush().unwrap();
        for i in 0..20 {
            a.push(&[format!("row {i:02}").as_bytes(), b"\n"]).unwrap();
        }
        let e = a.flush().unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::ENOSPC));
        assert!(disk.refused_at().is_some());
        let f = a.failure().unwrap().clone();
        // 100 bytes: the 7-byte header, 13 rows of 7 bytes, 2 bytes of a
        // 14th row, which is cut off.
        assert_eq!(f.records_kept, 14);
        assert_eq!(f.records_lost, 7);
        assert_eq!(f.partial_bytes, 2);
        assert!(
            f.message.starts_with("no space left on device"),
            "{}",
            f.message
        );
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.ends_with("row 12\n"), "{text:?}");
        assert_eq!(text.lines().count(), 14);
        // Later rows fail at once, without writing.
        assert!(a.push(&[b"more\n"]).is_err());
        drop(a);
        assert_eq!(std::fs::read_to_string(&p).unwrap(), text);
        // The cut gave the two bytes back.
        assert_eq!(disk.left(), 2);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn other_errors_are_named_in_the_os_words() {
        let d = tmp("eio");
        let disk = FaultyDisk::failing_with(0, libc::EIO);
        let p = d.join("b.csv");
        let mut a = Appender::new((disk.opener())(&p).unwrap(), 16);
        // The buffer fills: the push itself writes, and fails.
        let e = a.push(&[b"0123456789abcdef\n"]).unwrap_err();
        let f = WriteFailure::new(&p, a.failure().unwrap(), 0, 1.5);
        assert_eq!(e.raw_os_error(), Some(libc::EIO));
        assert!(!f.no_space);
        assert_eq!(
            f.reason(),
            "write error: b.csv: input/output error (os error 5)"
        );
        assert_eq!(std::fs::metadata(&p).unwrap().len(), 0);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_alarm_keeps_the_first_failure() {
        let a = WriteAlarm::default();
        let f = |file: &str| WriteFailure {
            file: file.into(),
            ..Default::default()
        };
        assert!(a.raise(f("video.avi")));
        assert!(!a.clone().raise(f("daq.csv")));
        assert_eq!(a.get().unwrap().file, "video.avi");
        a.clear();
        assert!(a.get().is_none());
    }

    #[test]
    fn the_reserve_holds_space_and_gives_it_back() {
        let d = tmp("reserve");
        let mut r = Reserve::create(&d, RESERVE_FILE).unwrap();
        assert_eq!(r.held_bytes(), RESERVE_STEP_BYTES);
        r.ensure(RESERVE_STEP_BYTES + 1);
        assert_eq!(r.held_bytes(), 2 * RESERVE_STEP_BYTES);
        let on_disk = std::fs::metadata(d.join(RESERVE_FILE)).unwrap().len();
        assert_eq!(on_disk, 2 * RESERVE_STEP_BYTES);
        r.release();
        assert!(!d.join(RESERVE_FILE).exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn free_space_is_read_and_a_short_disk_warned_about() {
        let d = tmp("free");
        let free = free_bytes(&d.join("not/yet/made")).unwrap();
        assert!(free > 0);
        let figures = StreamFigures {
            daq_rate_hz: 1000.0,
            daq_row_bytes: 125.0,
            video_fps: 50.0,
            jpeg_bytes: 40_600.0,
            imus: 4,
        };
        let n = RunNeeds::estimate(&figures, 20.0);
        // 2.03 MB/s of video, 0.125 of DAQ, 0.49 of IMU, 0.12 derived.
        assert!((n.video_bytes_per_s - 50.0 * 40_644.5).abs() < 1e-6);
        // 125 000 + 2 032 225 + 491 520 + 120 000 bytes a second.
        assert!((n.bytes_per_s() - 2_768_745.0).abs() < 1e-6, "{n:?}");
        assert_eq!(n.total_bytes(), 20 * 2_768_745 + 2 * RESERVE_BASE_BYTES);
        // Nothing but the reserve's base fits any disk this test runs on.
        assert!(space_warning(&d, &RunNeeds::estimate(&figures, 0.0)).is_none());
        let huge = RunNeeds::estimate(&figures, free as f64 / 1e5);
        let w = space_warning(&d, &huge).expect("a warning");
        assert!(w.contains("free") && w.contains("cut after"), "{w}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn only_a_folder_with_rows_holds_data() {
        let d = tmp("holds");
        std::fs::write(d.join("run.json"), "{}").unwrap();
        std::fs::write(d.join("daq.csv"), "header\n").unwrap();
        assert!(!holds_data(&d));
        std::fs::write(d.join("imu_shank.csv"), "header\n1,2\n").unwrap();
        assert!(holds_data(&d));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
