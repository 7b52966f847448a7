//! IMU files of a run: the names and columns of `imu_<segment>.csv`,
//! `imu_angles.csv` and `imu.json` ([`ImuSummary`]), the joint-angle step
//! shared by Stop and recovery, the IMU lines of `poolside inspect`, the
//! IMUs' counts in `run.json`, and [`recover`], which rebuilds the angles
//! and the summary of a run whose recording was cut. The recorder that
//! writes these files while recording is `station::imu`.

use crate::acquisition::shimmer::ImuReaderStats;
use crate::analysis::orientation::{FilterSettings, Vec3};
use crate::body::ImuSegment;
use crate::clock::ClockFitReport;
use crate::files::{StoreError, write_atomic, write_json_atomic};
use crate::model::imu_angles::{
    PostureCalibration, SensorSeries, StillnessSettings, angles_from_sensors,
};
use crate::protocol::shimmer::KinematicSample;
use serde::{Deserialize, Serialize};
use std::path::Path;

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
    choose_accel(k.accel_ln_m_s2, k.accel_wr_m_s2)
}

/// [`pick_accel`]'s rule on the two readings (m/s²).
fn choose_accel(ln: Option<Vec3>, wr: Option<Vec3>) -> Option<Vec3> {
    match (ln, wr) {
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
        crate::files::read_json(
            &run_dir.join(IMU_SUMMARY_FILE),
            IMU_SCHEMA,
            IMU_VERSION,
            "IMU summary",
        )
    }
}

/// What imu.json says of the joint angles.
pub(crate) type AnglesOutcome = (
    Option<ImuAnglesInfo>,
    Option<PostureCalibration>,
    Option<String>,
);

/// The joint angles from the sensors' series, written to `imu_angles.csv`
/// (when `write`) and described for imu.json; or why there are none.
pub(crate) fn joint_angles(
    run_dir: &Path,
    refs: &[(ImuSegment, &SensorSeries)],
    options: &ImuOptions,
    write: bool,
) -> Result<AnglesOutcome, StoreError> {
    match angles_from_sensors(refs, options.angles_rate_hz, options.filter, &options.still) {
        Ok((a, c)) => {
            if write {
                write_atomic(&run_dir.join(IMU_ANGLES_FILE), a.to_csv().as_bytes())?;
            }
            let info = ImuAnglesInfo {
                file: IMU_ANGLES_FILE.into(),
                samples: a.len(),
                rate_hz: options.angles_rate_hz,
                first_t_s: a.t_s.first().copied(),
                last_t_s: a.t_s.last().copied(),
            };
            Ok((Some(info), Some(c), None))
        }
        Err(e) => Ok((None, None, Some(e))),
    }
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
            out.push(format!("  clock fit     {f}"));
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

/// One `imu_<segment>.csv` read back: the series on the refit clock.
struct RecoveredSensor {
    segment: ImuSegment,
    series: SensorSeries,
    refit: Option<ClockFitReport>,
    damaged: super::store::DamagedLines,
}

fn read_imu_file(path: &Path, segment: ImuSegment) -> Result<RecoveredSensor, StoreError> {
    let bytes = std::fs::read(path).map_err(|e| StoreError::io(path, e))?;
    let text = String::from_utf8_lossy(&bytes);
    let mut lines = text.split('\n').peekable();
    if !lines.next().is_some_and(|h| h.starts_with(IMU_HEADER)) {
        return Err(StoreError::BadCsv {
            path: path.to_path_buf(),
            line: 1,
            message: "not a poolside IMU stream (header differs)".into(),
        });
    }
    let mut damaged = super::store::DamagedLines::default();
    let mut rows: Vec<(f64, f64, Vec3, Vec3, Option<Vec3>)> = Vec::new();
    let mut i = 1;
    while let Some(line) = lines.next() {
        i += 1;
        let last = lines.peek().is_none();
        if line.is_empty() && last {
            break;
        }
        match parse_imu_row(line) {
            Some(r) => rows.push(r),
            // No newline after it: the row the crash cut.
            None if last => {}
            None => damaged.add(i, line.len(), "not a whole IMU row"),
        }
    }
    // One fit per continuous device clock; with more than one (a device
    // reset) the online times stay, as at Stop.
    let mut fit = crate::clock::ClockFit::new();
    let continuous = rows.windows(2).all(|w| w[1].0 >= w[0].0);
    if continuous {
        for r in &rows {
            fit.add(r.0, r.1);
        }
    }
    let mut refit = fit.report();
    let mut series = SensorSeries::default();
    let mut max_delay_s: f64 = 0.0;
    for (device_s, arrival_s, accel, gyro, mag) in rows {
        let t = fit.to_session(device_s).unwrap_or(arrival_s);
        max_delay_s = max_delay_s.max(arrival_s - t);
        series.push(t, accel, gyro, mag);
    }
    // As the DAQ's refit reports it: the longest arrival delay.
    if let Some(r) = refit.as_mut() {
        r.residual_max_s = max_delay_s;
    }
    Ok(RecoveredSensor {
        segment,
        series,
        refit,
        damaged,
    })
}

/// (device_s, arrival_s, accel, gyro, mag) of one row, None if damaged.
fn parse_imu_row(line: &str) -> Option<(f64, f64, Vec3, Vec3, Option<Vec3>)> {
    let f: Vec<&str> = line.trim_end_matches('\r').split(',').collect();
    if f.len() < 20 {
        return None;
    }
    let num = |i: usize| f[i].parse::<f64>().ok().filter(|v| v.is_finite());
    let tri = |i: usize| -> Option<Option<Vec3>> {
        if f[i..i + 3].iter().all(|x| x.is_empty()) {
            return Some(None);
        }
        Some(Some([num(i)?, num(i + 1)?, num(i + 2)?]))
    };
    let (device_s, arrival_s) = (num(1)?, num(2)?);
    num(0)?;
    let (ln, wr, gyro, mag) = (tri(4)?, tri(7)?, tri(10)?, tri(13)?);
    let accel = choose_accel(ln, wr)?;
    Some((device_s, arrival_s, accel, gyro?, mag))
}

/// Rebuilds `imu.json` (and the joint angles) of a run the recorder did not
/// finish, from its `imu_<segment>.csv` files: every good row is kept,
/// damaged rows are skipped and counted, each device clock is fitted again.
/// `Ok(None)`: nothing to recover (no IMU files, or `imu.json` exists).
/// With `write` false (a read-only folder) the summary is made in memory.
pub fn recover(run_dir: &Path, write: bool) -> Result<Option<ImuSummary>, StoreError> {
    if run_dir.join(IMU_SUMMARY_FILE).exists() {
        return Ok(None);
    }
    let mut sensors = Vec::new();
    for seg in [
        ImuSegment::Shank,
        ImuSegment::Thigh,
        ImuSegment::Pelvis,
        ImuSegment::Sternum,
    ] {
        let path = run_dir.join(imu_file_name(seg));
        if path.exists() {
            sensors.push(read_imu_file(&path, seg)?);
        }
    }
    if sensors.is_empty() {
        return Ok(None);
    }
    let options = ImuOptions::default();
    let refs: Vec<(ImuSegment, &SensorSeries)> = sensors
        .iter()
        .filter(|s| !s.series.is_empty())
        .map(|s| (s.segment, &s.series))
        .collect();
    let (angles, calibration, angles_error) = joint_angles(run_dir, &refs, &options, write)?;
    let mut events = Vec::new();
    let summaries = sensors
        .iter()
        .map(|s| {
            let n = s.series.len();
            events.push(format!(
                "{}: recovered {n} samples from {}{}",
                s.segment,
                imu_file_name(s.segment),
                if s.damaged.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; {} damaged lines skipped ({})",
                        s.damaged.count,
                        s.damaged.first.join("; ")
                    )
                }
            ));
            let span = match (s.series.t_s.first(), s.series.t_s.last()) {
                (Some(a), Some(b)) if b > a => Some(b - a),
                _ => None,
            };
            ImuSensorSummary {
                segment: s.segment,
                file: imu_file_name(s.segment),
                samples: n as u64,
                measured_rate_hz: span.map(|d| (n - 1) as f64 / d),
                refit: s.refit,
                reader: ImuReaderStats {
                    segment: Some(s.segment),
                    port: "(recovered from the file; the reader's counts were lost)".into(),
                    packets: n as u64,
                    first_t_s: s.series.t_s.first().copied(),
                    last_t_s: s.series.t_s.last().copied(),
                    clock_fits: s.refit.into_iter().collect(),
                    ..Default::default()
                },
            }
        })
        .collect();
    let summary = ImuSummary {
        schema: IMU_SCHEMA.into(),
        schema_version: IMU_VERSION,
        sensors: summaries,
        calibration,
        angles,
        angles_error,
        events,
        write_errors: Vec::new(),
    };
    if write {
        write_json_atomic(&run_dir.join(IMU_SUMMARY_FILE), &summary)?;
    }
    Ok(Some(summary))
}
