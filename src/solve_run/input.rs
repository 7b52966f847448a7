//! A saved run read into the chain's input: the video tracked frame by
//! frame, the velocity from `signals.csv`, height and mass from the
//! overrides or `run.json`.

use crate::model::body::BodyModel;
use crate::model::chain::{SolveError, SolveInput, SolveSettings, VelocityInput};
use crate::run::frame_time::{FrameClock, OffsetSource};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// What the command line or the app may override when solving a saved run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunOverrides {
    pub height_m: Option<f64>,
    pub mass_kg: Option<f64>,
    pub body: Option<BodyModel>,
    pub settings: Option<SolveSettings>,
    pub tracker: Option<crate::video::tracking::TrackerSettings>,
}

/// Builds the solver input from a saved run: the video tracked frame by
/// frame (`video.avi`, times from `video_frames.csv` moved to mid-exposure
/// on the DAQ clock by `run::frame_time`), the
/// velocity from `signals.csv`, height and mass from the overrides or the
/// simulation config in `run.json`.
pub fn input_from_run(dir: &Path, o: &RunOverrides) -> Result<SolveInput, SolveError> {
    input_from_run_with(dir, o, &|_, _| true)
}

/// [`input_from_run`] reporting (frames tracked, frames to track) to
/// `progress`, which returns false to cancel.
pub fn input_from_run_with(
    dir: &Path,
    o: &RunOverrides,
    progress: &(dyn Fn(usize, usize) -> bool + Sync),
) -> Result<SolveInput, SolveError> {
    use crate::run::store::{RunMeta, Signals, read_frame_list};
    use crate::video::avi::AviReader;
    use crate::video::tracking::{TrackerSettings, detect, track_with_times};
    let err = |m: String| SolveError::Input(m);
    let meta = RunMeta::load(dir).map_err(|e| err(e.to_string()))?;
    let sim_swimmer = meta
        .simulation
        .as_ref()
        .and_then(|s| s.get("swimmer"))
        .cloned();
    let num = |k: &str| {
        sim_swimmer
            .as_ref()
            .and_then(|s| s.get(k))
            .and_then(Value::as_f64)
    };
    let height_m = o
        .height_m
        .or_else(|| num("height_m"))
        .ok_or_else(|| err("the athlete's height is not in run.json: give --height M".into()))?;
    let mass_kg = o.mass_kg.or_else(|| num("mass_kg"));
    let video = meta
        .video
        .clone()
        .ok_or_else(|| err("this run has no video to track".into()))?;
    if let Some(f) = &video.failed {
        return Err(err(format!("the run's video failed: {f}")));
    }
    let frames_file = if video.frames_file.is_empty() {
        crate::run::layout::VIDEO_FRAMES_FILE.to_string()
    } else {
        video.frames_file.clone()
    };
    let video_file = if video.file.is_empty() {
        crate::run::layout::VIDEO_FILE.to_string()
    } else {
        video.file.clone()
    };
    let list = read_frame_list(&dir.join(&frames_file)).map_err(|e| err(e.to_string()))?;
    if list.damaged.count > video.list_damaged.count {
        return Err(err(format!(
            "{frames_file} has {} damaged rows (first {}): the frame times cannot be trusted; `poolside inspect` reports the damage",
            list.damaged.count,
            list.damaged.first.join("; ")
        )));
    }
    let frame_rows = list.rows;
    let signals = Signals::read(&dir.join(crate::run::layout::SIGNALS_FILE))
        .map_err(|e| err(e.to_string()))?;
    if signals.t_s.len() < 2 {
        return Err(err("signals.csv has no velocity samples".into()));
    }
    let fps = video
        .fps_measured
        .filter(|f| *f > 0.0)
        .unwrap_or(video.fps_nominal);
    if fps.is_nan() || fps <= 0.0 {
        return Err(err("the video's frame rate is unknown".into()));
    }
    let mut notes = Vec::new();
    let clock = FrameClock::of_run(&meta);
    match clock.source {
        OffsetSource::Led => {}
        OffsetSource::LatencyCalibration => notes.push(format!(
            "video sync not verified ({}): frame times corrected by the latency calibration only ({:.1} ms)",
            meta.sync.reason,
            clock.offset_s * 1e3
        )),
        OffsetSource::TakenOutWhenStamped {
            latency_calibration_s,
        } => notes.push(format!(
            "video sync not verified ({}): frame times as stamped (the camera's latency calibration, {:.1} ms, was taken out when they were stamped)",
            meta.sync.reason,
            latency_calibration_s * 1e3
        )),
    }
    let offset_s = clock.offset_s;
    let video_path = dir.join(&video_file);
    let reader = AviReader::open(&video_path).map_err(|e| err(e.to_string()))?;
    let (in_file, listed) = (reader.frame_count() as u64, frame_rows.len() as u64);
    drop(reader);
    // The counts the run was closed (or recovered) with; a run from before
    // they were kept must have one frame per row.
    let matches = if video.frames_in_file > 0 || video.frames_listed > 0 {
        (in_file, listed) == (video.frames_in_file, video.frames_listed)
    } else {
        in_file == listed && in_file == video.frames
    };
    if !matches {
        return Err(err(format!(
            "{video_file} holds {in_file} frames and {frames_file} lists {listed}, but the run was closed with {} and {}: the files were changed or damaged since; `poolside inspect` reports the damage",
            video.frames_in_file.max(video.frames),
            video.frames_listed.max(video.frames)
        )));
    }
    if in_file != listed {
        notes.push(format!(
            "{video_file} holds {in_file} frames and {frames_file} lists {listed} (a recovered run): the first {} are used",
            in_file.min(listed)
        ));
    }
    // A row's own frame number is the AVI index (a skipped damaged row
    // must not shift the frames after it onto other times).
    let in_file = in_file as usize;
    let (v0, v1) = (signals.t_s[0], signals.t_s[signals.t_s.len() - 1]);
    let tracker = o.tracker.clone().unwrap_or_else(|| TrackerSettings {
        elbow_ratio: o
            .body
            .as_ref()
            .map_or(BodyModel::default_model().elbow_ratio, |b| b.elbow_ratio),
        ..Default::default()
    });
    let t_track = Instant::now();
    // The frames inside the velocity record, at mid-exposure on the DAQ clock.
    let mut todo: Vec<(usize, f64)> = Vec::new();
    for row in frame_rows.iter().filter(|r| r.0 < in_file) {
        let i = row.0;
        let t = clock.mid_exposure_s(row.2, fps);
        if t < v0 || t > v1 || todo.last().is_some_and(|&(_, p)| t <= p) {
            continue;
        }
        todo.push((i, t));
    }
    // Decoding and detection are per frame and independent: split over the
    // cores (each worker with its own reader); assignment is sequential.
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 4)
        .min(todo.len().max(1));
    let done = std::sync::atomic::AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let chunk = todo.len().div_ceil(workers).max(1);
    type Detected = Vec<(f64, Option<crate::video::tracking::Detection>)>;
    // Frames the recorder analysed while recording need no decoding.
    let live = crate::video::live::frames_of(dir);
    let live = live.as_deref();
    let from_live = live.map_or(0, |l| {
        todo.iter()
            .filter(|(i, _)| l.detection(*i, &tracker).is_some())
            .count()
    });
    let parts: Vec<Result<Detected, String>> = std::thread::scope(|sc| {
        let handles: Vec<_> = todo
            .chunks(chunk)
            .map(|part| {
                let (tracker, video_path, done, stop) = (&tracker, &video_path, &done, &stop);
                sc.spawn(move || -> Result<Detected, String> {
                    let mut reader: Option<AviReader> = None;
                    let mut out = Vec::with_capacity(part.len());
                    for &(i, t) in part {
                        if stop.load(std::sync::atomic::Ordering::Relaxed) {
                            break;
                        }
                        let d = match live.and_then(|l| l.detection(i, tracker)) {
                            Some(d) => Some(d.clone()),
                            None => {
                                if reader.is_none() {
                                    reader = Some(
                                        AviReader::open(video_path).map_err(|e| e.to_string())?,
                                    );
                                }
                                reader
                                    .as_mut()
                                    .and_then(|r| r.decode(i).ok())
                                    .map(|img| detect(&img, tracker))
                            }
                        };
                        out.push((t, d));
                        done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    Ok(out)
                })
            })
            .collect();
        // This thread reports progress and relays cancellation.
        while handles.iter().any(|h| !h.is_finished()) {
            if !progress(done.load(std::sync::atomic::Ordering::Relaxed), todo.len()) {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a tracking worker failed".into()))
            })
            .collect()
    });
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        return Err(SolveError::Cancelled);
    }
    let mut det = Vec::with_capacity(todo.len());
    let mut times = Vec::with_capacity(todo.len());
    let mut decode_failures = 0usize;
    for part in parts {
        for (t, d) in part.map_err(err)? {
            match d {
                Some(d) => {
                    det.push(d);
                    times.push(t);
                }
                None => decode_failures += 1,
            }
        }
    }
    if decode_failures > 0 {
        notes.push(format!(
            "{decode_failures} video frames could not be decoded and were skipped"
        ));
    }
    let tr = track_with_times(&det, &times, &tracker);
    let track_s = t_track.elapsed().as_secs_f64();
    notes.extend(tr.notes.iter().cloned());
    let mut series = tr.to_point_series(&times);
    let dropped = series.fill_dropped_frames();
    if dropped > 0 {
        notes.push(format!(
            "{dropped} video frames were dropped by the camera; their points are interpolated (gaps up to {} frames)",
            o.settings.as_ref().map_or(10, |s| s.max_gap_frames)
        ));
    }
    let flagged = series.flagged().len();
    let mut extra = tr.quality_extras();
    extra.push((
        "tracking".to_string(),
        json!({
            "frames": times.len(),
            "init_frame": tr.init_frame,
            "head_right": tr.head_right,
            "marker_area_px": tr.marker_mass_px,
            "mean_confidence": tr.mean_confidence(),
            "flagged_points": flagged,
            "sync_offset_s": offset_s,
            "seconds": track_s,
            "frames_analysed_while_recording": from_live,
        }),
    ));
    Ok(SolveInput {
        kinematics: series,
        velocity: VelocityInput::Series {
            t_s: signals.t_s.clone(),
            v_m_s: signals.velocity_m_s.clone(),
        },
        height_m,
        mass_kg,
        body: o.body.clone().unwrap_or_else(BodyModel::default_model),
        settings: o.settings.clone().unwrap_or_default(),
        source: format!("marker tracking of {}", dir.join(&video_file).display()),
        notes,
        extra,
    })
}
