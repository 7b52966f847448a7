//! Finishing a run folder: at Stop, and when a cut-short run is opened.
//! [`finish_run`] derives `signals.csv` and the summary from `daq.csv`
//! (offline clock refit, plausibility checks, velocity) and checks the
//! video and its LED sync; [`open_run`] recovers a run the recorder left
//! in `recording`. It reads the video, so it is the station's, not `run`'s.

use super::controller::RunError;
use crate::analysis::stats;
use crate::analysis::velocity::{DEFAULT_VELOCITY_CUTOFF_HZ, velocity_from_line};
use crate::clock::{ClockFit, ClockFitReport};
use crate::files::StoreError;
use crate::run::db::{DB_FILE, Database};
use crate::run::layout::{DAQ_FILE, LOCK_FILE, SIGNALS_FILE};
use crate::run::store::{
    DaqTable, MeanWindow, Recovery, RunMeta, RunStatus, RunSummary, SessionDir, Signals,
};
use std::fs::File;
use std::path::Path;

/// Indexes the run in the data root's database; a warning for the
/// operator when the index was rebuilt or could not be written.
pub(super) fn index_in_db(session: &SessionDir, dir: &Path, meta: &RunMeta) -> Option<String> {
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
    let lim = crate::run::daq_flags::run_limits(table, None);
    let checks = crate::run::daq_flags::check_table(table, lim);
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
    let mpc = crate::run::daq_flags::run_metres_per_count(meta.daq.as_ref());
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
    use crate::run::daq_flags;
    let lim = daq_flags::run_limits(table, meta.daq.as_ref());
    let checks = daq_flags::check_table(table, lim);
    let keep: Vec<usize> = (0..table.len()).filter(|&i| checks.flags[i] == 0).collect();
    if let Some(what) = checks.counts.flagged_summary() {
        if checks.counts.flagged_samples > 0 {
            crate::files::write_atomic(
                &dir.join(daq_flags::DAQ_FLAGS_FILE),
                daq_flags::flags_csv(table, &checks).as_bytes(),
            )?;
        }
        meta.warnings.push(format!(
            "DAQ plausibility: {what}; {} of {} samples flagged and left out of velocity, force, distance and the summary (kept in {DAQ_FILE}, listed in {}); {} clock segment(s)",
            checks.counts.flagged_samples,
            table.len(),
            daq_flags::DAQ_FLAGS_FILE,
            checks.counts.clock_segments
        ));
    }
    Ok((checks, keep))
}

/// Opens the run's video (if any), fills in its figures and runs the LED
/// check on sync against the DAQ's LED line.
fn check_video(dir: &Path, meta: &mut RunMeta, sig: &Signals, recovering: bool) {
    use crate::run::layout::{VIDEO_FILE, VIDEO_FRAMES_FILE};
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
