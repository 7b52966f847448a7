//! IMUs in a run: [`ImuRecorder`] starts one Shimmer3 reader per sensor,
//! appends `imu_<segment>.csv` while recording (raw counts, physical units
//! and the live orientation), and at Stop refits each device clock, finds
//! the calibration posture, computes the joint angles into
//! `imu_angles.csv` and writes `imu.json`, whose [`ImuSummary`] it returns
//! (per sensor: rate, packets, losses, clock fit) for `run.json` and
//! `poolside inspect`.

use super::files::{StoreError, write_atomic, write_json_atomic};
use super::store::StreamWriter;
use crate::acquisition::AcqError;
use crate::acquisition::shimmer::{
    ImuEvent, ImuReaderStats, ImuSample, ShimmerReader, ShimmerReaderConfig,
};
use crate::analysis::imu_angles::{
    PostureCalibration, SensorSeries, StillnessSettings, angles_from_sensors,
};
use crate::analysis::orientation::{FilterSettings, OrientationFilter, Vec3};
use crate::clock::{ClockFitReport, SessionClock};
use crate::protocol::shimmer::{DeviceCalibration, GAUSS_TO_MICROTESLA, KinematicSample};
use crate::sim::shimmer::ImuSegment;
use crossbeam_channel::Receiver;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

pub const IMU_SCHEMA: &str = "poolside.imu";
pub const IMU_VERSION: u32 = 1;
pub const IMU_SUMMARY_FILE: &str = "imu.json";
pub const IMU_ANGLES_FILE: &str = "imu_angles.csv";

pub fn imu_file_name(segment: ImuSegment) -> String {
    format!("imu_{segment}.csv")
}

/// Columns of `imu_<segment>.csv` before the raw counts (which follow as
/// `raw_<channel>` in packet order). Orientation: the live filter's
/// sensor-to-Earth quaternion (Earth frame NWU: x magnetic north, y west,
/// z up); `t_s` is the online clock fit (the angles use the refit).
pub const IMU_HEADER: &str = "t_s,device_s,arrival_s,device_ticks,accel_ln_x_m_s2,accel_ln_y_m_s2,accel_ln_z_m_s2,accel_wr_x_m_s2,accel_wr_y_m_s2,accel_wr_z_m_s2,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,mag_x_ut,mag_y_ut,mag_z_ut,q_w,q_x,q_y,q_z";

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

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuOptions {
    pub rate_hz: f64,
    /// Rate of `imu_angles.csv`.
    pub angles_rate_hz: f64,
    pub filter: FilterSettings,
    pub still: StillnessSettings,
}

impl Default for ImuOptions {
    fn default() -> Self {
        Self {
            rate_hz: 512.0,
            angles_rate_hz: 200.0,
            filter: FilterSettings::default(),
            still: StillnessSettings::default(),
        }
    }
}

/// The accelerometer the filter uses: the low-noise one unless it is near
/// its ±2.5 g end, then the wide-range one.
pub fn pick_accel(k: &KinematicSample) -> Option<Vec3> {
    match (k.accel_ln_m_s2, k.accel_wr_m_s2) {
        (Some(ln), _) if ln.iter().all(|v| v.abs() < 20.0) => Some(ln),
        (_, Some(wr)) => Some(wr),
        (ln, None) => ln,
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImuSensorSummary {
    pub segment: ImuSegment,
    pub file: String,
    pub samples: u64,
    pub measured_rate_hz: Option<f64>,
    /// The whole stream fitted again at Stop (the angles use these times).
    pub refit: Option<ClockFitReport>,
    pub reader: ImuReaderStats,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImuAnglesInfo {
    pub file: String,
    pub samples: usize,
    pub rate_hz: f64,
    pub first_t_s: Option<f64>,
    pub last_t_s: Option<f64>,
}

/// `imu.json`: what the IMUs did in one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImuSummary {
    pub schema: String,
    pub schema_version: u32,
    pub sensors: Vec<ImuSensorSummary>,
    pub calibration: Option<PostureCalibration>,
    pub angles: Option<ImuAnglesInfo>,
    /// Why there are no angles (no calibration posture found, ...).
    pub angles_error: Option<String>,
    /// Connects, drop-outs, reconnects and warnings, in plain words.
    pub events: Vec<String>,
    pub write_errors: Vec<String>,
}

impl ImuSummary {
    pub fn load(run_dir: &Path) -> Result<Self, StoreError> {
        super::files::read_json(
            &run_dir.join(IMU_SUMMARY_FILE),
            IMU_SCHEMA,
            IMU_VERSION,
            "IMU summary",
        )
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

fn writer_loop(
    run_dir: PathBuf,
    events: Receiver<ImuEvent>,
    filter: FilterSettings,
    live: SharedImuLive,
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
                    match StreamWriter::create(&path, &header) {
                        Ok(w) => t.writer = Some(w),
                        Err(e) => out.errors.push(e.to_string()),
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
                let row = csv_row(&s, q);
                if let Some(w) = t.writer.as_mut()
                    && let Err(e) = w.row(&row)
                {
                    out.errors.push(e.to_string());
                    t.writer = None;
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
        if let Some(w) = t.writer.take()
            && let Err(e) = w.finish()
        {
            out.errors.push(e.to_string());
        }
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
        let dir = run_dir.to_path_buf();
        let filter = options.filter;
        let live: SharedImuLive = Default::default();
        let l = live.clone();
        let writer = std::thread::Builder::new()
            .name("imu-recorder".into())
            .spawn(move || writer_loop(dir, rx, filter, l))
            .map_err(|e| AcqError::Thread(e.to_string()))?;
        let mut readers = Vec::new();
        for s in sensors {
            let cfg = ShimmerReaderConfig {
                segment: s.segment,
                port: s.port.clone(),
                rate_hz: options.rate_hz,
                calibration: s.calibration.clone(),
                ..Default::default()
            };
            match ShimmerReader::start(cfg, clock, tx.clone()) {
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
            let cfg = ShimmerReaderConfig {
                segment: s.segment,
                port: s.port.clone(),
                rate_hz: options.rate_hz,
                calibration: s.calibration.clone(),
                ..Default::default()
            };
            match ShimmerReader::start(cfg, clock, tx.clone()) {
                Ok(r) => readers.push(r),
                Err(e) => failed.push((s.clone(), e)),
            }
        }
        drop(tx);
        if readers.is_empty() {
            return Ok((None, failed));
        }
        let dir = run_dir.to_path_buf();
        let filter = options.filter;
        let live: SharedImuLive = Default::default();
        let l = live.clone();
        let writer = std::thread::Builder::new()
            .name("imu-recorder".into())
            .spawn(move || writer_loop(dir, rx, filter, l))
            .map_err(|e| AcqError::Thread(e.to_string()))?;
        Ok((
            Some(Self {
                run_dir: run_dir.to_path_buf(),
                options,
                readers,
                writer: Some(writer),
                live,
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
    let (angles, calibration, angles_error) = match angles_from_sensors(
        &refs,
        options.angles_rate_hz,
        options.filter,
        &options.still,
    ) {
        Ok((a, c)) => {
            write_atomic(&run_dir.join(IMU_ANGLES_FILE), a.to_csv().as_bytes())?;
            (
                Some(ImuAnglesInfo {
                    file: IMU_ANGLES_FILE.into(),
                    samples: a.len(),
                    rate_hz: options.angles_rate_hz,
                    first_t_s: a.t_s.first().copied(),
                    last_t_s: a.t_s.last().copied(),
                }),
                Some(c),
                None,
            )
        }
        Err(e) => (None, None, Some(e)),
    };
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

/// The IMU section of `poolside inspect` (nothing if the run has no IMUs).
pub fn inspect_lines(run_dir: &Path) -> Vec<String> {
    let s = match ImuSummary::load(run_dir) {
        Ok(s) => s,
        Err(StoreError::Io { .. }) => return Vec::new(),
        Err(e) => return vec![format!("IMU  {e}")],
    };
    let mut out = Vec::new();
    let opt = |v: Option<f64>, d: usize| v.map_or_else(|| "–".into(), |x| format!("{x:.d$}"));
    for x in &s.sensors {
        let r = &x.reader;
        out.push(format!(
            "IMU {:<8} {}  {}",
            x.segment.name(),
            r.port,
            r.device
                .as_ref()
                .map_or("(no device info)", |d| d.firmware.as_str())
        ));
        out.push(format!(
            "  rate          {} Hz set, {} Hz measured; {} packets in {}",
            opt(r.device.as_ref().map(|d| d.rate_hz), 2),
            opt(x.measured_rate_hz, 3),
            r.packets,
            x.file
        ));
        out.push(format!(
            "  losses        {} lost (timestamp gaps), {} in outages, {} drop-outs; {} protocol errors ({} bytes skipped)",
            r.lost_packets,
            r.missing_in_outages,
            r.disconnects.len(),
            r.protocol_errors,
            r.skipped_bytes
        ));
        out.push(format!(
            "  plausibility  {} packets dropped: {} out of range, {} timestamps off the stream",
            r.out_of_range_packets + r.timestamp_misfits,
            r.out_of_range_packets,
            r.timestamp_misfits
        ));
        if let Some(f) = &x.refit {
            out.push(format!(
                "  clock fit     offset {:.6} s at device {:.3} s, drift {:+.2} ppm, residual rms {:.3} ms (max {:.3} ms), {} packets",
                f.map.offset_s,
                f.map.device_origin_s,
                f.map.drift_ppm,
                f.residual_rms_s * 1e3,
                f.residual_max_s * 1e3,
                f.packets
            ));
        }
    }
    match (&s.angles, &s.angles_error) {
        (Some(a), _) => out.push(format!(
            "IMU angles     {} rows at {:.0} Hz in {} (knee, hip, pelvis-thorax, pelvic pitch){}",
            a.samples,
            a.rate_hz,
            a.file,
            s.calibration.as_ref().map_or(String::new(), |c| format!(
                "; calibration posture: stand {:.1}–{:.1} s, lie {:.1}–{:.1} s",
                c.stand_s.0, c.stand_s.1, c.lie_s.0, c.lie_s.1
            ))
        )),
        (None, Some(e)) => out.push(format!("IMU angles     none: {e}")),
        _ => {}
    }
    for w in &s.write_errors {
        out.push(format!("IMU write error {w}"));
    }
    out
}

/// One IMU of a run in `run.json` (issue 13): its counts, or why it failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct ImuRunCounts {
    pub segment: String,
    pub port: String,
    pub packets: u64,
    pub lost_packets: u64,
    /// Dropped: a value impossible for the sensor's configured range.
    pub out_of_range_packets: u64,
    /// Dropped: a timestamp that does not fit the stream.
    pub timestamp_misfits: u64,
    /// The requested sensor could not be opened, did not answer, or dropped
    /// out and did not come back.
    pub failed: Option<String>,
}

/// The IMUs of a `poolside record` run, started.
pub struct ImuStart {
    pub recorder: Option<ImuRecorder>,
    pub sims: Vec<crate::sim::shimmer::ShimmerSimulator>,
    /// Requested sensors that did not start (for `run.json`).
    pub failures: Vec<ImuRunCounts>,
    /// Plain-words lines for the operator.
    pub notes: Vec<String>,
}

/// For `poolside record`: starts the IMUs given as `SEGMENT=PORT`, or the
/// four simulated ones (their calibration posture scaled to fit a short
/// run: standing up to 10 s, lying up to 5 s). Each sensor that cannot
/// start is a failure, reported, not a reason to lose the others.
pub fn start_imus(
    clock: SessionClock,
    run_dir: &Path,
    imus: &[String],
    simulate: bool,
    swimmer: &crate::sim::swimmer::SwimmerParams,
    duration_s: f64,
) -> ImuStart {
    use crate::sim::shimmer::{CalibrationPosture, spawn_four};
    let mut out = ImuStart {
        recorder: None,
        sims: Vec::new(),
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
    if simulate {
        let posture = CalibrationPosture {
            stand_s: (duration_s / 4.0).min(10.0),
            lie_s: (duration_s / 6.0).min(5.0),
            ..CalibrationPosture::default()
        };
        // The same swimmer as the tow line's and the camera's.
        match spawn_four(swimmer, posture, swimmer.seed, std::time::Instant::now()) {
            Ok(s) => out.sims = s,
            Err(e) => out.failures.push(fail(
                "simulated",
                "",
                format!("could not start the IMU simulators: {e}"),
            )),
        }
        specs.extend(
            out.sims
                .iter()
                .map(|s| ImuSensorSpec::new(s.config.segment, s.path())),
        );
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

/// For `poolside record`: stops the IMUs; per sensor its counts (a sensor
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

/// Writes the IMUs' counts and failures into the saved `run.json`, each
/// failure and each count of dropped packets also as a warning.
pub fn note_in_run(
    run_dir: &Path,
    imus: &[ImuRunCounts],
) -> Result<super::store::RunMeta, StoreError> {
    let mut m = super::store::RunMeta::load(run_dir)?;
    for x in imus {
        if let Some(f) = &x.failed {
            m.warnings.push(format!("IMU failed: {f}"));
        }
        let dropped = x.out_of_range_packets + x.timestamp_misfits;
        if dropped > 0 {
            m.warnings.push(format!(
                "IMU {}: {dropped} packets dropped as impossible ({} with values beyond the sensor's range, {} with timestamps that do not fit the stream); the Shimmer stream has no checksum",
                x.segment, x.out_of_range_packets, x.timestamp_misfits
            ));
        }
    }
    m.imu = imus.to_vec();
    m.save(run_dir)?;
    Ok(m)
}

/// The devices that failed in a saved run: IMUs, and a DAQ stream that was
/// cut and did not come back.
pub fn failed_devices(m: &super::store::RunMeta) -> Vec<String> {
    let mut v: Vec<String> = m.imu.iter().filter_map(|x| x.failed.clone()).collect();
    if let Some(c) = m.daq.as_ref().and_then(|d| d.cut.as_ref())
        && c.reconnected_at_s.is_none()
    {
        v.push(format!(
            "the DAQ stream was cut at {:.2} s ({}) and did not come back",
            c.at_s, c.reason
        ));
    }
    v
}

/// The desktop app's start: [`start_imus`], its lines on stderr.
pub fn start_for_record(
    clock: SessionClock,
    run_dir: &Path,
    imus: &[String],
    simulate: bool,
    swimmer: &crate::sim::swimmer::SwimmerParams,
    duration_s: f64,
) -> (
    Option<ImuRecorder>,
    Vec<crate::sim::shimmer::ShimmerSimulator>,
) {
    let s = start_imus(clock, run_dir, imus, simulate, swimmer, duration_s);
    for n in &s.notes {
        eprintln!("{n}");
    }
    (s.recorder, s.sims)
}

/// The desktop app's stop: [`stop_imus`], its lines on stderr.
pub fn stop_for_record(rec: Option<ImuRecorder>) {
    for l in stop_imus(rec).1 {
        eprintln!("{l}");
    }
}
