//! The IMU recorder: [`ImuRecorder`] starts one Shimmer3 reader per
//! sensor, appends `imu_<segment>.csv` while recording (raw counts,
//! physical units and the live orientation), and at Stop refits each
//! device clock, finds the calibration posture, computes the joint angles
//! into `imu_angles.csv` and writes `imu.json`, whose [`ImuSummary`] it
//! returns (per sensor: rate, packets, losses, clock fit) for `run.json`
//! and `poolside inspect`. The files' layout is `run::imu`'s.

use crate::acquisition::AcqError;
use crate::acquisition::shimmer::{
    ImuEvent, ImuReaderStats, ImuSample, ShimmerReader, ShimmerReaderConfig,
};
use crate::analysis::orientation::{FilterSettings, OrientationFilter};
use crate::body::ImuSegment;
use crate::clock::SessionClock;
use crate::files::{StoreError, write_json_atomic};
use crate::model::imu_angles::SensorSeries;
use crate::protocol::shimmer::{DeviceCalibration, GAUSS_TO_MICROTESLA};
use crate::run::disk::{
    ANGLES_ROW_BYTES, IMU_RESERVE_FILE, RESERVE_BASE_BYTES, Reserve, SinkOpener, WriteAlarm,
    WriteFailure,
};
use crate::run::imu::{
    IMU_HEADER, IMU_SCHEMA, IMU_SUMMARY_FILE, IMU_VERSION, ImuOptions, ImuRunCounts,
    ImuSensorSummary, ImuSummary, imu_file_name, joint_angles, pick_accel,
};
use crate::run::store::StreamWriter;
use crossbeam_channel::Receiver;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
/// One sensor to record.
#[derive(Debug, Clone)]
pub struct ImuSensorSpec {
    pub segment: ImuSegment,
    pub port: PathBuf,
    pub calibration: DeviceCalibration,
}

impl ImuSensorSpec {
    pub fn new(segment: ImuSegment, port: impl Into<PathBuf>) -> Self {
        Self {
            segment,
            port: port.into(),
            calibration: DeviceCalibration::default(),
        }
    }
}

/// Per-sensor state of the writer thread.
struct Track {
    writer: Option<StreamWriter>,
    filter: OrientationFilter,
    last_device_s: Option<f64>,
    device_s: Vec<f64>,
    series: SensorSeries,
    /// The orientation the live trace is measured from.
    first: Option<crate::analysis::orientation::Quat>,
    n: u64,
}

/// What the UI draws while recording: per sensor, the segment's rotation
/// from its first orientation (degrees) against session time, thinned to
/// about 100 Hz and bounded in length.
#[derive(Debug, Clone, Default)]
pub struct ImuLive {
    pub rotation_deg: BTreeMap<ImuSegment, std::collections::VecDeque<[f64; 2]>>,
}

/// Live points kept per sensor (60 s at ~100 Hz).
const LIVE_POINTS: usize = 6000;
/// Every n-th sample goes to the live trace (512 Hz → ~100 Hz).
const LIVE_EVERY: u64 = 5;

pub type SharedImuLive = std::sync::Arc<std::sync::Mutex<ImuLive>>;

struct WriterOutcome {
    tracks: BTreeMap<ImuSegment, Track>,
    events: Vec<String>,
    errors: Vec<String>,
}

fn csv_row(s: &ImuSample, q: crate::analysis::orientation::Quat) -> String {
    use std::fmt::Write as _;
    let mut r = String::with_capacity(320);
    let _ = write!(
        r,
        "{:.6},{:.6},{:.6},{}",
        s.t_s, s.device_s, s.arrival_s, s.device_ticks
    );
    let tri = |r: &mut String, v: Option<[f64; 3]>, k: f64| match v {
        Some(v) => {
            let _ = write!(r, ",{:.5},{:.5},{:.5}", v[0] * k, v[1] * k, v[2] * k);
        }
        None => r.push_str(",,,"),
    };
    tri(&mut r, s.units.accel_ln_m_s2, 1.0);
    tri(&mut r, s.units.accel_wr_m_s2, 1.0);
    tri(&mut r, s.units.gyro_rad_s, 1.0);
    tri(&mut r, s.units.mag_gauss, GAUSS_TO_MICROTESLA);
    let _ = write!(r, ",{:.6},{:.6},{:.6},{:.6}", q.w, q.x, q.y, q.z);
    for v in &s.raw {
        let _ = write!(r, ",{v}");
    }
    r
}

/// Where the IMU writer thread writes and whom it tells of a failed write.
struct WriterSeam {
    clock: SessionClock,
    alarm: WriteAlarm,
    open: SinkOpener,
}

fn writer_loop(
    run_dir: PathBuf,
    events: Receiver<ImuEvent>,
    filter: FilterSettings,
    live: SharedImuLive,
    seam: WriterSeam,
) -> WriterOutcome {
    let mut out = WriterOutcome {
        tracks: BTreeMap::new(),
        events: Vec::new(),
        errors: Vec::new(),
    };
    let new_track = || Track {
        writer: None,
        filter: OrientationFilter::new(filter),
        last_device_s: None,
        device_s: Vec::new(),
        series: SensorSeries::default(),
        first: None,
        n: 0,
    };
    // Room for imu_angles.csv and imu.json at Stop, grown with the run.
    let mut reserve = Reserve::create(&run_dir, IMU_RESERVE_FILE);
    let started_s = seam.clock.now_s();
    let mut samples = 0u64;
    // A write failed: every IMU file stops there (the run is cut).
    let mut cut = false;
    // Ends when every reader has stopped and dropped its sender.
    for e in events.iter() {
        match e {
            ImuEvent::Connected {
                segment,
                at_s,
                device,
            } => {
                out.events.push(format!(
                    "{at_s:.3} s {segment}: connected, {} at {:.2} Hz",
                    device.firmware, device.rate_hz
                ));
                let t = out.tracks.entry(segment).or_insert_with(new_track);
                if t.writer.is_none() {
                    let path = run_dir.join(imu_file_name(segment));
                    let mut header = IMU_HEADER.to_string();
                    for c in &device.channels {
                        header.push_str(",raw_");
                        header.push_str(c);
                    }
                    match StreamWriter::create_with(&path, &header, &seam.open) {
                        Ok(w) => t.writer = Some(w),
                        Err(e) => {
                            out.errors.push(e.to_string());
                            if let StoreError::Io { source, .. } = &e
                                && !cut
                            {
                                cut = true;
                                let mut f =
                                    WriteFailure::from_io(&path, source, seam.clock.now_s());
                                f.reported_s = seam.clock.now_s();
                                seam.alarm.raise(f);
                            }
                        }
                    }
                }
            }
            ImuEvent::Sample(s) => {
                let t = out.tracks.entry(s.segment).or_insert_with(new_track);
                let dt = t.last_device_s.map_or(0.0, |l| s.device_s - l);
                t.last_device_s = Some(s.device_s);
                let accel = pick_accel(&s.units);
                let mag = s
                    .units
                    .mag_gauss
                    .map(|m| m.map(|v| v * GAUSS_TO_MICROTESLA));
                if let (Some(a), Some(g)) = (accel, s.units.gyro_rad_s) {
                    t.filter.update(g, a, mag, dt);
                    t.series.push(s.t_s, a, g, mag);
                    t.device_s.push(s.device_s);
                }
                let q = t.filter.quaternion();
                t.n += 1;
                if t.n.is_multiple_of(LIVE_EVERY)
                    && let Ok(mut l) = live.lock()
                {
                    let first = *t.first.get_or_insert(q);
                    let v = l.rotation_deg.entry(s.segment).or_default();
                    v.push_back([s.t_s, q.angle_to(&first).to_degrees()]);
                    while v.len() > LIVE_POINTS {
                        v.pop_front();
                    }
                }
                if cut {
                    continue;
                }
                let row = csv_row(&s, q);
                if let Some(w) = t.writer.as_mut()
                    && let Err(e) = w.row(&row)
                {
                    let at_s = seam.clock.now_s();
                    out.errors.push(e.to_string());
                    let Some(a) = w.failure() else {
                        t.writer = None;
                        continue;
                    };
                    let mut f = WriteFailure::new(w.path(), a, 1, at_s);
                    f.reported_s = seam.clock.now_s();
                    out.errors.push(f.kept_text());
                    seam.alarm.raise(f);
                    cut = true;
                    // The other files keep what they hold, and stop.
                    for t in out.tracks.values_mut() {
                        if let Some(w) = t.writer.as_mut() {
                            if w.failure().is_none() {
                                let _ = w.flush();
                            }
                            w.abandon();
                        }
                    }
                    continue;
                }
                samples += 1;
                if samples.is_multiple_of(512)
                    && let Some(r) = reserve.as_mut()
                {
                    let run_s = seam.clock.now_s() - started_s;
                    r.ensure(RESERVE_BASE_BYTES + (run_s * 200.0) as u64 * ANGLES_ROW_BYTES);
                }
            }
            ImuEvent::Disconnected {
                segment,
                at_s,
                reason,
            } => out
                .events
                .push(format!("{at_s:.3} s {segment}: DISCONNECTED: {reason}")),
            ImuEvent::Reconnected { segment, at_s } => out
                .events
                .push(format!("{at_s:.3} s {segment}: reconnected")),
            ImuEvent::Warning {
                segment,
                at_s,
                message,
            } => out.events.push(format!("{at_s:.3} s {segment}: {message}")),
        }
    }
    for t in out.tracks.values_mut() {
        let Some(mut w) = t.writer.take() else {
            continue;
        };
        if cut {
            w.abandon();
            continue;
        }
        // The last rows go to disk here: a refusal now cuts the run too.
        if let Err(e) = w.flush() {
            out.errors.push(e.to_string());
            if let Some(a) = w.failure() {
                let mut f = WriteFailure::new(w.path(), a, 1, seam.clock.now_s());
                f.reported_s = seam.clock.now_s();
                out.errors.push(f.kept_text());
                seam.alarm.raise(f);
            }
            cut = true;
        } else if let Err(e) = w.finish() {
            out.errors.push(e.to_string());
        }
    }
    if let Some(mut r) = reserve.take() {
        r.release();
    }
    out
}

/// A requested sensor that did not start, and why.
pub type FailedSensor = (ImuSensorSpec, AcqError);

/// The IMUs of one run, recording.
pub struct ImuRecorder {
    run_dir: PathBuf,
    options: ImuOptions,
    readers: Vec<ShimmerReader>,
    writer: Option<JoinHandle<WriterOutcome>>,
    /// The live traces (for the UI).
    pub live: SharedImuLive,
    /// Raised at the first failed write of an IMU file.
    pub alarm: WriteAlarm,
}

/// One sensor's reader settings for a run.
fn reader_config(s: &ImuSensorSpec, options: &ImuOptions) -> ShimmerReaderConfig {
    ShimmerReaderConfig {
        segment: s.segment,
        port: s.port.clone(),
        rate_hz: options.rate_hz,
        calibration: s.calibration.clone(),
        ..Default::default()
    }
}

/// The writer thread "imu-recorder" appending the readers' samples to
/// `run_dir`, with the live view and the write alarm it keeps.
fn spawn_writer(
    clock: SessionClock,
    run_dir: &Path,
    options: &ImuOptions,
    rx: Receiver<ImuEvent>,
) -> Result<(JoinHandle<WriterOutcome>, SharedImuLive, WriteAlarm), AcqError> {
    let dir = run_dir.to_path_buf();
    let filter = options.filter;
    let live: SharedImuLive = Default::default();
    let l = live.clone();
    let alarm = WriteAlarm::default();
    let seam = WriterSeam {
        clock,
        alarm: alarm.clone(),
        open: crate::run::disk::file_opener(),
    };
    let writer = std::thread::Builder::new()
        .name("imu-recorder".into())
        .spawn(move || writer_loop(dir, rx, filter, l, seam))
        .map_err(|e| AcqError::Thread(e.to_string()))?;
    Ok((writer, live, alarm))
}

impl ImuRecorder {
    /// Starts every reader (each configures its device and starts
    /// streaming) and the writer thread "imu-recorder" appending to
    /// `run_dir`. Fails, stopping what started, if a sensor does not answer.
    pub fn start(
        clock: SessionClock,
        run_dir: &Path,
        sensors: &[ImuSensorSpec],
        options: ImuOptions,
    ) -> Result<Self, AcqError> {
        let (tx, rx) = crossbeam_channel::bounded(1 << 17);
        let (writer, live, alarm) = spawn_writer(clock, run_dir, &options, rx)?;
        let mut readers = Vec::new();
        for s in sensors {
            match ShimmerReader::start(reader_config(s, &options), clock, tx.clone()) {
                Ok(r) => readers.push(r),
                Err(e) => {
                    for r in readers {
                        r.stop();
                    }
                    drop(tx);
                    let _ = writer.join();
                    return Err(match e {
                        AcqError::NoReply { command } => AcqError::NoReply {
                            command: format!("{command} on the {} IMU", s.segment),
                        },
                        AcqError::Open { port, reason } => AcqError::Open {
                            port: format!("{port} ({} IMU)", s.segment),
                            reason,
                        },
                        other => other,
                    });
                }
            }
        }
        drop(tx);
        Ok(Self {
            run_dir: run_dir.to_path_buf(),
            options,
            readers,
            writer: Some(writer),
            live,
            alarm,
        })
    }

    /// Starts the sensors that answer and the writer thread; the ones that
    /// do not are returned with their error (`None`: none started).
    pub fn start_available(
        clock: SessionClock,
        run_dir: &Path,
        sensors: &[ImuSensorSpec],
        options: ImuOptions,
    ) -> Result<(Option<Self>, Vec<FailedSensor>), AcqError> {
        let (tx, rx) = crossbeam_channel::bounded(1 << 17);
        let mut readers = Vec::new();
        let mut failed = Vec::new();
        for s in sensors {
            match ShimmerReader::start(reader_config(s, &options), clock, tx.clone()) {
                Ok(r) => readers.push(r),
                Err(e) => failed.push((s.clone(), e)),
            }
        }
        drop(tx);
        if readers.is_empty() {
            return Ok((None, failed));
        }
        let (writer, live, alarm) = spawn_writer(clock, run_dir, &options, rx)?;
        Ok((
            Some(Self {
                run_dir: run_dir.to_path_buf(),
                options,
                readers,
                writer: Some(writer),
                live,
                alarm,
            }),
            failed,
        ))
    }

    /// Counts so far, per sensor.
    pub fn snapshot(&self) -> Vec<ImuReaderStats> {
        self.readers.iter().filter_map(|r| r.snapshot()).collect()
    }

    /// Stops the readers, closes the files, computes the joint angles and
    /// writes `imu_angles.csv` and `imu.json`.
    pub fn stop(mut self) -> Result<ImuSummary, StoreError> {
        let stats: Vec<ImuReaderStats> = self.readers.drain(..).map(|r| r.stop()).collect();
        let outcome = self
            .writer
            .take()
            .and_then(|w| w.join().ok())
            .ok_or_else(|| StoreError::Invalid("the IMU writer thread failed".into()))?;
        finish_run(&self.run_dir, &self.options, stats, outcome)
    }
}

impl Drop for ImuRecorder {
    fn drop(&mut self) {
        for r in self.readers.drain(..) {
            r.stop();
        }
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

fn finish_run(
    run_dir: &Path,
    options: &ImuOptions,
    stats: Vec<ImuReaderStats>,
    mut outcome: WriterOutcome,
) -> Result<ImuSummary, StoreError> {
    let mut sensors = Vec::new();
    for st in stats {
        let Some(seg) = st.segment else { continue };
        let refit = st.clock_fits.last().copied();
        if let (Some(track), Some(fit), 1) = (
            outcome.tracks.get_mut(&seg),
            refit.as_ref(),
            st.clock_fits.len(),
        ) {
            // One device clock throughout: every sample on the final fit.
            for (t, d) in track.series.t_s.iter_mut().zip(&track.device_s) {
                *t = fit.map.map(*d);
            }
        }
        // Packets per session second over the stream, on the refit clock
        // (the online first stamp can be off by a late first arrival).
        let measured = match (outcome.tracks.get(&seg), refit.as_ref()) {
            (Some(t), Some(f)) if t.device_s.len() > 1 => {
                let (a, b) = (t.device_s[0], t.device_s[t.device_s.len() - 1]);
                let span = f.map.map(b) - f.map.map(a);
                (span > 0.0).then(|| (st.packets.max(1) - 1) as f64 / span)
            }
            _ => st.measured_rate_hz(),
        };
        sensors.push(ImuSensorSummary {
            segment: seg,
            file: imu_file_name(seg),
            samples: outcome
                .tracks
                .get(&seg)
                .map_or(0, |t| t.series.len() as u64),
            measured_rate_hz: measured,
            refit,
            reader: st,
        });
    }
    let refs: Vec<(ImuSegment, &SensorSeries)> = outcome
        .tracks
        .iter()
        .filter(|(_, t)| !t.series.is_empty())
        .map(|(s, t)| (*s, &t.series))
        .collect();
    let (angles, calibration, angles_error) = joint_angles(run_dir, &refs, options, true)?;
    let summary = ImuSummary {
        schema: IMU_SCHEMA.into(),
        schema_version: IMU_VERSION,
        sensors,
        calibration,
        angles,
        angles_error,
        events: std::mem::take(&mut outcome.events),
        write_errors: std::mem::take(&mut outcome.errors),
    };
    write_json_atomic(&run_dir.join(IMU_SUMMARY_FILE), &summary)?;
    Ok(summary)
}

/// The IMUs of a run, started.
pub struct ImuStart {
    pub recorder: Option<ImuRecorder>,
    /// Requested sensors that did not start (for `run.json`).
    pub failures: Vec<ImuRunCounts>,
    /// Plain-words lines for the operator.
    pub notes: Vec<String>,
}

/// Starts the IMUs given as `SEGMENT=PORT` and the `simulated` ones (the
/// demo's sensors, or why they did not start). Each sensor that cannot
/// start is a failure, reported, not a reason to lose the others.
pub fn start_imus(
    clock: SessionClock,
    run_dir: &Path,
    imus: &[String],
    simulated: Option<Result<Vec<ImuSensorSpec>, String>>,
) -> ImuStart {
    let mut out = ImuStart {
        recorder: None,
        failures: Vec::new(),
        notes: Vec::new(),
    };
    let fail = |segment: &str, port: &str, why: String| ImuRunCounts {
        segment: segment.into(),
        port: port.into(),
        failed: Some(why),
        ..Default::default()
    };
    let mut specs = Vec::new();
    for item in imus {
        let parsed = item.split_once('=').and_then(|(seg, port)| {
            seg.parse::<ImuSegment>()
                .ok()
                .map(|s| ImuSensorSpec::new(s, port))
        });
        match parsed {
            Some(s) => specs.push(s),
            None => out.failures.push(fail(
                item,
                "",
                format!("--imu {item}: expected SEGMENT=PORT, e.g. shank=/dev/rfcomm0"),
            )),
        }
    }
    match simulated {
        Some(Ok(s)) => specs.extend(s),
        Some(Err(why)) => out.failures.push(fail("simulated", "", why)),
        None => {}
    }
    if specs.is_empty() {
        return out;
    }
    match ImuRecorder::start_available(clock, run_dir, &specs, ImuOptions::default()) {
        Ok((rec, failed)) => {
            for (spec, e) in failed {
                let port = spec.port.display().to_string();
                out.failures.push(fail(
                    spec.segment.name(),
                    &port,
                    format!("the {} IMU on {port} did not start: {e}", spec.segment),
                ));
            }
            if let Some(r) = &rec {
                out.notes
                    .push(format!("IMUs: {} streaming", r.readers.len()));
            }
            out.recorder = rec;
        }
        Err(e) => out
            .failures
            .push(fail("all", "", format!("IMUs not recorded: {e}"))),
    }
    for f in &out.failures {
        if let Some(w) = &f.failed {
            out.notes.push(format!("IMU FAILED: {w}"));
        }
    }
    out
}

/// Stops the IMUs; per sensor its counts (a sensor
/// that dropped out and never came back is a failure) and plain-words
/// lines for the operator.
pub fn stop_imus(rec: Option<ImuRecorder>) -> (Vec<ImuRunCounts>, Vec<String>) {
    let Some(r) = rec else {
        return (Vec::new(), Vec::new());
    };
    let mut lines = Vec::new();
    let mut counts = Vec::new();
    match r.stop() {
        Ok(s) => {
            for x in &s.sensors {
                let st = &x.reader;
                let failed = st
                    .disconnects
                    .last()
                    .filter(|o| o.reconnected_at_s.is_none())
                    .map(|o| {
                        format!(
                            "the {} IMU dropped out at {:.2} s ({}) and did not come back",
                            x.segment, o.at_s, o.reason
                        )
                    });
                lines.push(format!(
                    "IMU {}: {} packets, {} lost, {} dropped as impossible ({} out of range, {} timestamps off the stream)",
                    x.segment,
                    st.packets,
                    st.lost_packets,
                    st.out_of_range_packets + st.timestamp_misfits,
                    st.out_of_range_packets,
                    st.timestamp_misfits
                ));
                if let Some(f) = &failed {
                    lines.push(format!("IMU FAILED: {f}"));
                }
                counts.push(ImuRunCounts {
                    segment: x.segment.name().into(),
                    port: st.port.clone(),
                    packets: st.packets,
                    lost_packets: st.lost_packets,
                    out_of_range_packets: st.out_of_range_packets,
                    timestamp_misfits: st.timestamp_misfits,
                    failed,
                });
            }
            if let Some(e) = &s.angles_error {
                lines.push(format!("IMU angles: {e}"));
            }
        }
        Err(e) => lines.push(format!("IMU files: {e}")),
    }
    (counts, lines)
}

/// The first write failure of the IMU files, then [`stop_imus`].
pub fn stop_with_failure(
    rec: Option<ImuRecorder>,
) -> (Vec<ImuRunCounts>, Vec<String>, Option<WriteFailure>) {
    let alarm = rec.as_ref().map(|r| r.alarm.clone());
    let (counts, lines) = stop_imus(rec);
    (counts, lines, alarm.and_then(|a| a.get()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::acquisition::shimmer::ImuDeviceInfo;
    use crate::protocol::shimmer::KinematicSample;
    use crate::run::disk::FaultyDisk;

    /// Two IMU files on a disk that takes 60 kB: the first refused row
    /// raises the IMU alarm, both files stop at whole rows, and the
    /// summary's write errors say what was kept.
    #[test]
    fn a_refused_imu_row_raises_the_alarm_and_keeps_whole_rows() {
        let dir = std::env::temp_dir().join(format!("poolside-imu-disk-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let disk = FaultyDisk::new(60_000);
        let clock = SessionClock::start();
        let alarm = WriteAlarm::default();
        let (tx, rx) = crossbeam_channel::bounded(1 << 16);
        let seam = WriterSeam {
            clock,
            alarm: alarm.clone(),
            open: disk.opener(),
        };
        let d = dir.clone();
        let writer = std::thread::spawn(move || {
            writer_loop(d, rx, FilterSettings::default(), Default::default(), seam)
        });
        let segments = [ImuSegment::Shank, ImuSegment::Thigh];
        for segment in segments {
            tx.send(ImuEvent::Connected {
                segment,
                at_s: 0.0,
                device: ImuDeviceInfo {
                    firmware: "test".into(),
                    rate_hz: 512.0,
                    sampling_ticks: 64,
                    channels: vec!["accel_ln_x".into()],
                    config_bytes: [0; 4],
                    gyro_range_dps: 500,
                    accel_wr_range_g: 2,
                },
            })
            .unwrap();
        }
        for i in 0..2000u64 {
            if i % 20 == 0 {
                // Paced, so the flush by time writes during the stream.
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            for segment in segments {
                tx.send(ImuEvent::Sample(ImuSample {
                    segment,
                    device_ticks: i * 64,
                    device_s: i as f64 / 512.0,
                    arrival_s: i as f64 / 512.0,
                    t_s: i as f64 / 512.0,
                    raw: vec![i as i32],
                    units: KinematicSample {
                        accel_ln_m_s2: Some([0.1, 0.2, 9.8]),
                        gyro_rad_s: Some([0.01, 0.02, 0.03]),
                        ..Default::default()
                    },
                }))
                .unwrap();
            }
        }
        drop(tx);
        let out = writer.join().unwrap();
        let f = alarm.get().expect("the IMU alarm");
        assert!(f.no_space && f.file.starts_with("imu_"), "{f:?}");
        assert!(
            out.errors.iter().any(|e| e.contains("kept")),
            "{:?}",
            out.errors
        );
        for segment in segments {
            let text = std::fs::read_to_string(dir.join(imu_file_name(segment))).unwrap();
            assert!(text.ends_with('\n'));
            let fields = text.lines().next().unwrap().split(',').count();
            assert!(text.lines().all(|l| l.split(',').count() == fields));
            if f.file == imu_file_name(segment) {
                assert_eq!(text.lines().count() as u64, f.rows_kept + 1);
            }
        }
        assert!(!dir.join(crate::run::disk::IMU_RESERVE_FILE).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
