//! Joint angles from the four IMUs (shank, thigh, pelvis, sternum).
//!
//! Offline, on a whole recording (run at Stop):
//! 1. find the calibration posture: the first stretch where every sensor is
//!    still (standing), then the next still stretch whose gravity direction
//!    has turned by more than 45° (lying prone, head in the direction of
//!    travel) — thesis section 8.1.2;
//! 2. per sensor, the gyro bias is the mean rate over both still stretches,
//!    and the mounting (sensor axes against segment axes) is the TRIAD
//!    rotation between the two measured gravity directions and the ones the
//!    postures define ([`crate::analysis::orientation::calibration_up_vectors`]);
//! 3. the fusion filter runs over the whole stream from that bias; the pool's
//!    heading in the Earth frame comes from the lying posture (each
//!    sensor's segment must point along or against the direction of travel);
//! 4. each segment's inclination in the pool's x–z plane, unwrapped and
//!    interpolated onto one time grid, gives the joint angles through
//!    [`crate::body::joint_angles_from_segments`]: the same ISB signs
//!    and prone mapping as the video kinematics (knee flexion, hip flexion,
//!    pelvis–thorax flexion positive; pelvic pitch positive for anterior tilt).

use crate::analysis::orientation::{
    FilterSettings, Mounting, OrientationFilter, Quat, STANDARD_GRAVITY, Vec3, add, angle_between,
    calibration_up_vectors, heading_rotation, mounting_from_postures, norm, sagittal_inclination,
    sagittal_rotation, scale,
};
use crate::body::{ImuSegment, SegmentAngles, joint_angles_from_segments};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One sensor's calibrated stream on the session clock.
#[derive(Debug, Clone, Default)]
pub struct SensorSeries {
    pub t_s: Vec<f64>,
    /// Specific force, m/s², sensor axes.
    pub accel_m_s2: Vec<Vec3>,
    pub gyro_rad_s: Vec<Vec3>,
    /// Any unit (µT in the files); `None` where there was no magnetometer.
    pub mag: Vec<Option<Vec3>>,
}

impl SensorSeries {
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    pub fn push(&mut self, t_s: f64, accel: Vec3, gyro: Vec3, mag: Option<Vec3>) {
        self.t_s.push(t_s);
        self.accel_m_s2.push(accel);
        self.gyro_rad_s.push(gyro);
        self.mag.push(mag);
    }

    fn index_range(&self, from_s: f64, to_s: f64) -> std::ops::Range<usize> {
        let a = self.t_s.partition_point(|&t| t < from_s);
        let b = self.t_s.partition_point(|&t| t <= to_s);
        a..b.max(a)
    }

    fn mean_of(v: &[Vec3], r: std::ops::Range<usize>) -> Option<Vec3> {
        let n = r.len();
        if n == 0 {
            return None;
        }
        let s = v[r].iter().fold([0.0; 3], |acc, x| add(acc, *x));
        Some(scale(s, 1.0 / n as f64))
    }
}

/// Thresholds for "still" (a standing or lying athlete, not a machine).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StillnessSettings {
    /// Largest rate (bias included), °/s.
    pub max_rate_dps: f64,
    /// Largest |‖a‖ − g|, m/s².
    pub max_accel_dev_m_s2: f64,
    /// Shortest still stretch that counts, seconds.
    pub min_still_s: f64,
    /// Trimmed off both ends of a stretch before averaging.
    pub trim_s: f64,
}

impl Default for StillnessSettings {
    fn default() -> Self {
        Self {
            max_rate_dps: 6.0,
            max_accel_dev_m_s2: 0.5,
            min_still_s: 1.5,
            trim_s: 0.25,
        }
    }
}

/// Still stretches of one sensor, (start, end) session seconds. Each
/// sample is judged on a 0.25 s moving average, so noise does not split
/// a stretch.
pub fn still_windows(s: &SensorSeries, st: &StillnessSettings) -> Vec<(f64, f64)> {
    let n = s.len();
    let mut out = Vec::new();
    if n < 2 {
        return out;
    }
    let rate = (n - 1) as f64 / (s.t_s[n - 1] - s.t_s[0]).max(1e-9);
    let half = ((0.125 * rate).round() as usize).max(1);
    // Prefix sums of rate and accel-deviation magnitudes.
    let mut cg = vec![0.0; n + 1];
    let mut ca = vec![0.0; n + 1];
    for i in 0..n {
        cg[i + 1] = cg[i] + norm(s.gyro_rad_s[i]);
        ca[i + 1] = ca[i] + (norm(s.accel_m_s2[i]) - STANDARD_GRAVITY).abs();
    }
    let mut start: Option<usize> = None;
    for i in 0..=n {
        let still = i < n && {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
            let k = (b - a) as f64;
            (cg[b] - cg[a]) / k <= st.max_rate_dps.to_radians()
                && (ca[b] - ca[a]) / k <= st.max_accel_dev_m_s2
        };
        match (still, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                let (t0, t1) = (s.t_s[a], s.t_s[i - 1]);
                if t1 - t0 >= st.min_still_s {
                    out.push((t0, t1));
                }
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// Stretches where every sensor is still at once.
pub fn common_still_windows(per_sensor: &[Vec<(f64, f64)>], min_s: f64) -> Vec<(f64, f64)> {
    let Some(first) = per_sensor.first() else {
        return Vec::new();
    };
    let mut acc = first.clone();
    for other in &per_sensor[1..] {
        let mut next = Vec::new();
        for &(a0, a1) in &acc {
            for &(b0, b1) in other {
                let (s, e) = (a0.max(b0), a1.min(b1));
                if e - s >= min_s {
                    next.push((s, e));
                }
            }
        }
        acc = next;
    }
    acc
}

/// What the calibration posture gave for one sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorCalibration {
    pub segment: ImuSegment,
    pub gyro_bias_rad_s: Vec3,
    pub mounting: Mounting,
}

/// The calibration posture of one recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PostureCalibration {
    /// Session seconds of the standing and lying stretches used.
    pub stand_s: (f64, f64),
    pub lie_s: (f64, f64),
    pub sensors: Vec<SensorCalibration>,
}

/// Finds the calibration posture and each sensor's bias and mounting.
pub fn calibrate_postures(
    sensors: &[(ImuSegment, &SensorSeries)],
    st: &StillnessSettings,
) -> Result<PostureCalibration, String> {
    if sensors.is_empty() {
        return Err("no IMU data".into());
    }
    let per: Vec<_> = sensors.iter().map(|(_, s)| still_windows(s, st)).collect();
    let common = common_still_windows(&per, st.min_still_s);
    let trim = |w: (f64, f64)| (w.0 + st.trim_s, w.1 - st.trim_s);
    let up_in = |s: &SensorSeries, w: (f64, f64)| {
        SensorSeries::mean_of(&s.accel_m_s2, s.index_range(w.0, w.1))
    };
    let Some(&stand) = common.first() else {
        return Err(
            "no calibration posture: the sensors were never still together (stand still ~10 s, then lie still)"
                .into(),
        );
    };
    let stand = trim(stand);
    let lie = common[1..]
        .iter()
        .map(|&w| trim(w))
        .find(|&w| {
            sensors.iter().all(|(_, s)| match (up_in(s, stand), up_in(s, w)) {
                (Some(a), Some(b)) => angle_between(a, b) > PI / 4.0,
                _ => false,
            })
        })
        .ok_or("no lying posture: after standing still the sensors were not still again with gravity turned (lie prone, head in the direction of travel)")?;
    let mut out = Vec::new();
    for (seg, s) in sensors {
        let (a, b) = (
            up_in(s, stand).ok_or("empty standing window")?,
            up_in(s, lie).ok_or("empty lying window")?,
        );
        let (sb, lb) = calibration_up_vectors(seg.anatomical_angle_at_zero());
        let mounting = mounting_from_postures(a, b, sb, lb)
            .ok_or_else(|| format!("{seg}: the two postures gave parallel gravity directions"))?;
        let ga = SensorSeries::mean_of(&s.gyro_rad_s, s.index_range(stand.0, stand.1));
        let gb = SensorSeries::mean_of(&s.gyro_rad_s, s.index_range(lie.0, lie.1));
        let (na, nb) = (
            s.index_range(stand.0, stand.1).len() as f64,
            s.index_range(lie.0, lie.1).len() as f64,
        );
        let bias = match (ga, gb) {
            (Some(x), Some(y)) => scale(add(scale(x, na), scale(y, nb)), 1.0 / (na + nb)),
            (Some(x), None) | (None, Some(x)) => x,
            _ => [0.0; 3],
        };
        out.push(SensorCalibration {
            segment: *seg,
            gyro_bias_rad_s: bias,
            mounting,
        });
    }
    Ok(PostureCalibration {
        stand_s: stand,
        lie_s: lie,
        sensors: out,
    })
}

/// Runs the fusion filter over a stream: sensor-to-Earth orientation per sample.
pub fn fuse(s: &SensorSeries, bias: Vec3, settings: FilterSettings) -> Vec<Quat> {
    let mut f = OrientationFilter::new(settings).with_bias(bias);
    let mut out = Vec::with_capacity(s.len());
    let mut last_t: Option<f64> = None;
    for i in 0..s.len() {
        let dt = last_t.map_or(0.0, |l| s.t_s[i] - l);
        last_t = Some(s.t_s[i]);
        f.update(s.gyro_rad_s[i], s.accel_m_s2[i], s.mag[i], dt);
        out.push(f.quaternion());
    }
    out
}

/// Mean of orientations over an index range (normalised sum, sign-aligned).
fn mean_quat(q: &[Quat]) -> Option<Quat> {
    let first = *q.first()?;
    let mut acc = Quat::new(0.0, 0.0, 0.0, 0.0);
    for p in q {
        let d = first.w * p.w + first.x * p.x + first.y * p.y + first.z * p.z;
        let s = if d < 0.0 { -1.0 } else { 1.0 };
        acc = Quat::new(
            acc.w + s * p.w,
            acc.x + s * p.x,
            acc.y + s * p.y,
            acc.z + s * p.z,
        );
    }
    Some(acc.normalize())
}

/// One segment's orientation through the recording.
#[derive(Debug, Clone)]
pub struct SegmentTrack {
    pub segment: ImuSegment,
    pub t_s: Vec<f64>,
    /// Segment body to pool frame.
    pub body_to_pool: Vec<Quat>,
    /// Inclination in the pool's x–z plane, unwrapped, radians.
    pub inclination: Vec<f64>,
}

/// Segment orientations in the pool frame for every sensor.
pub fn segment_tracks(
    sensors: &[(ImuSegment, &SensorSeries)],
    cal: &PostureCalibration,
    settings: FilterSettings,
) -> Vec<SegmentTrack> {
    let mut fused = Vec::new();
    let mut headings = Vec::new();
    for ((seg, s), c) in sensors.iter().zip(&cal.sensors) {
        let q = fuse(s, c.gyro_bias_rad_s, settings);
        let r = s.index_range(cal.lie_s.0, cal.lie_s.1);
        if let Some(q_es) = mean_quat(&q[r]) {
            // Earth ← body in the lying posture, against pool ← body.
            let q_eb = q_es.compose(c.mounting.sensor_from_body);
            let q_pb = Quat::from_matrix(&sagittal_rotation(
                seg.anatomical_angle_at_zero() - PI / 2.0,
            ));
            let q_ep = q_eb.compose(q_pb.conj());
            let x = q_ep.rotate([1.0, 0.0, 0.0]);
            headings.push(x[1].atan2(x[0]));
        }
        fused.push((seg, s, q));
    }
    // Circular mean of the sensors' headings of the pool.
    let (sx, sy) = headings
        .iter()
        .fold((0.0, 0.0), |(a, b), h| (a + h.cos(), b + h.sin()));
    let psi = sy.atan2(sx);
    let pool_from_earth = Quat::from_matrix(&heading_rotation(psi)).conj();
    let mut out = Vec::new();
    for ((seg, s, q), c) in fused.into_iter().zip(&cal.sensors) {
        let mut body_to_pool = Vec::with_capacity(q.len());
        let mut inclination: Vec<f64> = Vec::with_capacity(q.len());
        for q_es in &q {
            let q_pb = pool_from_earth
                .compose(*q_es)
                .compose(c.mounting.sensor_from_body);
            let mut g = sagittal_inclination(&q_pb);
            if let Some(&prev) = inclination.last() {
                g = prev + (g - prev + PI).rem_euclid(2.0 * PI) - PI;
            }
            body_to_pool.push(q_pb);
            inclination.push(g);
        }
        out.push(SegmentTrack {
            segment: *seg,
            t_s: s.t_s.clone(),
            body_to_pool,
            inclination,
        });
    }
    out
}

/// Linear interpolation of `v(t)` at `at` (`None` outside `t`'s span).
pub fn linear_interp(t: &[f64], v: &[f64], at: f64) -> Option<f64> {
    if t.is_empty() || at < t[0] || at > t[t.len() - 1] {
        return None;
    }
    let i = t.partition_point(|&x| x <= at);
    if i == 0 {
        return Some(v[0]);
    }
    if i >= t.len() {
        return Some(v[t.len() - 1]);
    }
    let (t0, t1) = (t[i - 1], t[i]);
    let f = if t1 > t0 { (at - t0) / (t1 - t0) } else { 0.0 };
    Some(v[i - 1] + f * (v[i] - v[i - 1]))
}

/// Joint angles on one time grid, radians (NaN where a sensor is missing).
#[derive(Debug, Clone, Default)]
pub struct ImuAngles {
    pub t_s: Vec<f64>,
    pub knee: Vec<f64>,
    pub hip: Vec<f64>,
    pub pelvis_thorax: Vec<f64>,
    pub pelvic_pitch: Vec<f64>,
    /// Anatomical segment angles (CCW from anterior, as
    /// [`crate::body::SegmentAngles`]), radians.
    pub shank: Vec<f64>,
    pub thigh: Vec<f64>,
    pub pelvis: Vec<f64>,
    pub trunk: Vec<f64>,
}

pub const ANGLES_HEADER: &str = "t_s,knee_deg,hip_deg,pelvis_thorax_deg,pelvic_pitch_deg,shank_deg,thigh_deg,pelvis_deg,trunk_deg";

impl ImuAngles {
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// CSV text (degrees, empty cells for NaN).
    pub fn to_csv(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::with_capacity(self.len() * 80 + 100);
        s.push_str(ANGLES_HEADER);
        s.push('\n');
        let f = |v: f64| {
            if v.is_finite() {
                format!("{:.4}", v.to_degrees())
            } else {
                String::new()
            }
        };
        for i in 0..self.len() {
            let _ = writeln!(
                s,
                "{:.6},{},{},{},{},{},{},{},{}",
                self.t_s[i],
                f(self.knee[i]),
                f(self.hip[i]),
                f(self.pelvis_thorax[i]),
                f(self.pelvic_pitch[i]),
                f(self.shank[i]),
                f(self.thigh[i]),
                f(self.pelvis[i]),
                f(self.trunk[i])
            );
        }
        s
    }
}

/// Joint angles from the segment tracks on a grid at `rate_hz` over the
/// time all tracks cover.
pub fn joint_angles(tracks: &[SegmentTrack], rate_hz: f64) -> ImuAngles {
    let mut out = ImuAngles::default();
    if tracks.is_empty() || rate_hz.is_nan() || rate_hz <= 0.0 {
        return out;
    }
    let t0 = tracks
        .iter()
        .filter_map(|t| t.t_s.first())
        .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
    let t1 = tracks
        .iter()
        .filter_map(|t| t.t_s.last())
        .fold(f64::INFINITY, |a, &b| a.min(b));
    if t1.is_nan() || t0.is_nan() || t1 <= t0 {
        return out;
    }
    let find = |seg: ImuSegment| tracks.iter().find(|t| t.segment == seg);
    let n = ((t1 - t0) * rate_hz).floor() as usize + 1;
    for k in 0..n {
        let t = t0 + k as f64 / rate_hz;
        // Anatomical = global inclination + 90° (the prone mapping, reversed).
        let ang = |seg: ImuSegment| {
            find(seg)
                .and_then(|tr| linear_interp(&tr.t_s, &tr.inclination, t))
                .map_or(f64::NAN, |g| g + PI / 2.0)
        };
        let sa = SegmentAngles {
            foot: 0.0,
            shank: ang(ImuSegment::Shank),
            thigh: ang(ImuSegment::Thigh),
            pelvis: ang(ImuSegment::Pelvis),
            trunk: ang(ImuSegment::Sternum),
            arm: 0.0,
            hand: 0.0,
        };
        let j = joint_angles_from_segments(&sa);
        out.t_s.push(t);
        out.knee.push(j.knee);
        out.hip.push(j.hip);
        out.pelvis_thorax.push(j.pelvis_thorax);
        out.pelvic_pitch.push(j.pelvic_pitch);
        let wrap = |a: f64| (a + PI).rem_euclid(2.0 * PI) - PI;
        out.shank.push(wrap(sa.shank));
        out.thigh.push(wrap(sa.thigh));
        out.pelvis.push(wrap(sa.pelvis));
        out.trunk.push(wrap(sa.trunk));
    }
    out
}

/// The whole offline chain: posture calibration, fusion, joint angles.
pub fn angles_from_sensors(
    sensors: &[(ImuSegment, &SensorSeries)],
    rate_hz: f64,
    filter: FilterSettings,
    still: &StillnessSettings,
) -> Result<(ImuAngles, PostureCalibration), String> {
    let cal = calibrate_postures(sensors, still)?;
    let tracks = segment_tracks(sensors, &cal, filter);
    Ok((joint_angles(&tracks, rate_hz), cal))
}
