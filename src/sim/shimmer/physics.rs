//! The IMU physics: the body's motion at each sensor, the earth's fields,
//! each sensor's errors, and the raw counts a Shimmer3 would report.

use crate::analysis::orientation::{
    Mat3, Quat, STANDARD_GRAVITY, Vec3, heading_rotation, mat_mul, mat_t_vec, mat_vec,
    sagittal_rotation,
};
use crate::body::{JointAngles, Segment, segment_angles};
use crate::protocol::shimmer::{ActiveCalibration, Calibration, ChannelId};
use crate::rng::Rng;
use crate::sim::swimmer::{SwimmerParams, VirtualSwimmer};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::body::ImuSegment;

/// Timeline of the calibration posture before the swimming, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CalibrationPosture {
    /// Standing still in the anatomical position (thesis: ten seconds).
    pub stand_s: f64,
    /// Lying down: the whole body turns −90° about the lateral axis.
    pub transition_s: f64,
    /// Lying still, prone, head in the direction of travel.
    pub lie_s: f64,
    /// Swimming blends in from the lying posture over this long.
    pub ramp_s: f64,
}

impl Default for CalibrationPosture {
    fn default() -> Self {
        Self {
            stand_s: 10.0,
            transition_s: 2.0,
            lie_s: 5.0,
            ramp_s: 1.5,
        }
    }
}

impl CalibrationPosture {
    pub fn swim_start_s(&self) -> f64 {
        self.stand_s + self.transition_s + self.lie_s
    }
}

/// 6t⁵ − 15t⁴ + 10t³ on [0, 1]: zero first and second derivatives at both ends.
fn smootherstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (x * (6.0 * x - 15.0) + 10.0)
}

/// The whole trial's body motion: calibration posture, then the virtual
/// swimmer. Time `t` is the trial's own time (0 = start of standing).
#[derive(Debug, Clone)]
pub struct BodyMotion {
    pub swimmer: VirtualSwimmer,
    pub posture: CalibrationPosture,
}

impl BodyMotion {
    pub fn new(swimmer: SwimmerParams, posture: CalibrationPosture) -> Self {
        Self {
            swimmer: VirtualSwimmer::new(swimmer),
            posture,
        }
    }

    /// The swimmer's own time at trial time `t` (negative before swimming).
    pub fn swimmer_time(&self, t: f64) -> f64 {
        t - self.posture.swim_start_s()
    }

    fn ramp(&self, t: f64) -> f64 {
        let tau = self.swimmer_time(t);
        if tau <= 0.0 {
            0.0
        } else if self.posture.ramp_s <= 0.0 {
            1.0
        } else {
            smootherstep(tau / self.posture.ramp_s)
        }
    }

    /// Truth: joint angles at trial time `t`, radians.
    pub fn joint_angles(&self, t: f64) -> JointAngles {
        let w = self.ramp(t);
        if w == 0.0 {
            return JointAngles::default();
        }
        let j = self.swimmer.joint_angles(self.swimmer_time(t));
        JointAngles {
            ankle: w * j.ankle,
            knee: w * j.knee,
            hip: w * j.hip,
            pelvis_thorax: w * j.pelvis_thorax,
            pelvic_pitch: w * j.pelvic_pitch,
            shoulder: w * j.shoulder,
            wrist: w * j.wrist,
        }
    }

    /// 0 standing, −π/2 lying prone (the prone mapping of the swimmer).
    fn body_turn(&self, t: f64) -> f64 {
        let p = &self.posture;
        let x = if p.transition_s > 0.0 {
            (t - p.stand_s) / p.transition_s
        } else if t >= p.stand_s {
            1.0
        } else {
            0.0
        };
        -PI / 2.0 * smootherstep(x)
    }

    /// A segment's inclination in the pool's x–z plane (CCW from +x).
    pub fn segment_global(&self, t: f64, s: Segment) -> f64 {
        segment_angles(&self.joint_angles(t)).get(s) + self.body_turn(t)
    }

    /// The hip joint centre in the pool (x forward, z up), metres.
    pub fn hip_position(&self, t: f64) -> [f64; 2] {
        let depth = self.swimmer.params.depth_m;
        let w = self.ramp(t);
        if w == 0.0 {
            return [0.0, -depth];
        }
        let tau = self.swimmer_time(t);
        [
            w * self.swimmer.distance_m(tau),
            -depth + w * (self.swimmer.hip_z_m(tau) + depth),
        ]
    }

    /// Where the sensor sits: along its segment, a few centimetres off the
    /// bone axis (thigh and shank anterior, pelvis on the sacrum, sternum
    /// on the chest).
    pub fn sensor_position(&self, t: f64, seg: ImuSegment) -> [f64; 2] {
        let sa = segment_angles(&self.joint_angles(t));
        let turn = self.body_turn(t);
        let g = |s: Segment| sa.get(s) + turn;
        let dir = |a: f64| [a.cos(), a.sin()];
        let at = |p: [f64; 2], a: f64, along: f64, across: f64| {
            let (d, n) = (dir(a), dir(a + PI / 2.0));
            [
                p[0] + along * d[0] + across * n[0],
                p[1] + along * d[1] + across * n[1],
            ]
        };
        let l = &self.swimmer.lengths;
        let hip = self.hip_position(t);
        match seg {
            ImuSegment::Thigh => at(hip, g(Segment::Thigh), 0.5 * l.thigh_m, 0.06),
            ImuSegment::Shank => {
                let knee = at(hip, g(Segment::Thigh), l.thigh_m, 0.0);
                at(knee, g(Segment::Shank), 0.45 * l.shank_m, 0.05)
            }
            ImuSegment::Pelvis => at(hip, g(Segment::Pelvis), 0.10, 0.10),
            ImuSegment::Sternum => at(hip, g(Segment::Trunk), 0.75 * l.trunk_m, -0.10),
        }
    }
}

/// The Earth's field where the pool is, and the pool's heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EarthField {
    pub total_ut: f64,
    /// Dip below the horizontal, degrees.
    pub inclination_deg: f64,
    /// Heading of the pool's +x axis, degrees counter-clockwise (seen from
    /// above) from magnetic north.
    pub pool_heading_deg: f64,
}

impl Default for EarthField {
    fn default() -> Self {
        Self {
            total_ut: 49.0,
            inclination_deg: 66.0,
            pool_heading_deg: 37.0,
        }
    }
}

impl EarthField {
    /// Earth frame (NWU) vector, µT.
    pub fn earth_ut(&self) -> Vec3 {
        let i = self.inclination_deg.to_radians();
        [self.total_ut * i.cos(), 0.0, -self.total_ut * i.sin()]
    }

    /// Pool frame to Earth frame.
    pub fn pool_to_earth(&self) -> Mat3 {
        heading_rotation(self.pool_heading_deg.to_radians())
    }
}

/// Sensor imperfections (one standard deviation or bound, per axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SensorErrors {
    /// Turn-on gyro bias left after the factory calibration: uniform in ±this, °/s.
    pub gyro_bias_dps: f64,
    /// Bias random walk, °/s per √s.
    pub gyro_bias_walk_dps: f64,
    /// White noise per sample, °/s.
    pub gyro_noise_dps: f64,
    /// Scale-factor error, fraction (normal, per axis).
    pub gyro_scale: f64,
    pub accel_bias_m_s2: f64,
    pub accel_noise_m_s2: f64,
    pub accel_scale: f64,
    /// Hard-iron residual after the field calibration, µT.
    pub mag_offset_ut: f64,
    pub mag_noise_ut: f64,
    pub mag_scale: f64,
}

impl Default for SensorErrors {
    /// Near the Shimmer3's parts (MPU9150 gyro noise 0.005 °/s/√Hz, KXRB5
    /// accel, LSM303DLHC mag at 1.3 Ga) after a Consensys calibration.
    fn default() -> Self {
        Self {
            gyro_bias_dps: 1.0,
            gyro_bias_walk_dps: 0.005,
            gyro_noise_dps: 0.1,
            gyro_scale: 0.005,
            accel_bias_m_s2: 0.05,
            accel_noise_m_s2: 0.02,
            accel_scale: 0.005,
            mag_offset_ut: 0.5,
            mag_noise_ut: 0.3,
            mag_scale: 0.005,
        }
    }
}

impl SensorErrors {
    pub fn none() -> Self {
        Self {
            gyro_bias_dps: 0.0,
            gyro_bias_walk_dps: 0.0,
            gyro_noise_dps: 0.0,
            gyro_scale: 0.0,
            accel_bias_m_s2: 0.0,
            accel_noise_m_s2: 0.0,
            accel_scale: 0.0,
            mag_offset_ut: 0.0,
            mag_noise_ut: 0.0,
            mag_scale: 0.0,
        }
    }
}

/// Noise-free readings of one sensor at one instant, and its true pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueReading {
    /// Specific force in sensor axes, m/s².
    pub accel_m_s2: Vec3,
    pub gyro_rad_s: Vec3,
    pub mag_ut: Vec3,
    /// Sensor frame to Earth (NWU).
    pub sensor_to_earth: Quat,
    /// Segment body frame to pool frame.
    pub body_to_pool: Quat,
}

/// A measured sample in physical units (before conversion to counts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredReading {
    pub accel_m_s2: Vec3,
    pub gyro_rad_s: Vec3,
    pub mag_ut: Vec3,
}

/// Per-segment mounting of the sensor housing (sensor axes to segment axes),
/// turned a few degrees by the seed: the host never knows it.
pub fn default_mounting(seg: ImuSegment, seed: u64) -> Quat {
    let (axis, deg) = match seg {
        ImuSegment::Shank => ([0.3, 1.0, 0.2], 100.0),
        ImuSegment::Thigh => ([1.0, 0.2, -0.5], -70.0),
        ImuSegment::Pelvis => ([0.1, 0.3, 1.0], 160.0),
        ImuSegment::Sternum => ([-0.4, 1.0, 0.3], 45.0),
    };
    let mut rng = Rng::new(seed).fork(0x30_0000 + seg.index());
    let jitter = Quat::from_rotation_vector([
        rng.range(-5.0, 5.0).to_radians(),
        rng.range(-5.0, 5.0).to_radians(),
        rng.range(-5.0, 5.0).to_radians(),
    ]);
    jitter.compose(Quat::from_axis_angle(axis, f64::to_radians(deg)))
}

/// One sensor on one segment: the physics and the sensor's own errors.
#[derive(Debug, Clone)]
pub struct ImuPhysics {
    pub body: BodyMotion,
    pub segment: ImuSegment,
    pub field: EarthField,
    /// Sensor frame to segment body frame.
    pub body_from_sensor: Quat,
    errors: SensorErrors,
    gyro_bias: Vec3,
    accel_bias: Vec3,
    mag_offset: Vec3,
    scales: [Vec3; 3],
    rng: Rng,
    last_t: Option<f64>,
}

impl ImuPhysics {
    pub fn new(
        body: BodyMotion,
        segment: ImuSegment,
        field: EarthField,
        body_from_sensor: Quat,
        errors: SensorErrors,
        seed: u64,
    ) -> Self {
        let mut rng = Rng::new(seed).fork(0x1_0000 + segment.index());
        let mut uni3 = |k: f64| [rng.range(-k, k), rng.range(-k, k), rng.range(-k, k)];
        let gyro_bias = uni3(errors.gyro_bias_dps.to_radians());
        let accel_bias = uni3(errors.accel_bias_m_s2);
        let mag_offset = uni3(errors.mag_offset_ut);
        let scales = [
            uni3(errors.accel_scale),
            uni3(errors.gyro_scale),
            uni3(errors.mag_scale),
        ];
        Self {
            body,
            segment,
            field,
            body_from_sensor,
            errors,
            gyro_bias,
            accel_bias,
            mag_offset,
            scales,
            rng: rng.fork(7),
            last_t: None,
        }
    }

    /// The gyro bias right now, rad/s (for tests).
    pub fn gyro_bias(&self) -> Vec3 {
        self.gyro_bias
    }

    /// Noise-free readings at trial time `t`.
    pub fn true_reading(&self, t: f64) -> TrueReading {
        let seg = self.segment;
        let h = 1e-3;
        let p = |t: f64| self.body.sensor_position(t, seg);
        let (p0, pm, pp) = (p(t), p(t - h), p(t + h));
        let ax = (pp[0] - 2.0 * p0[0] + pm[0]) / (h * h);
        let az = (pp[1] - 2.0 * p0[1] + pm[1]) / (h * h);
        let bs = self.body_from_sensor.to_matrix();
        let g = |t: f64| self.body.segment_global(t, seg.body_segment());
        let hg = 1e-4;
        let gdot = {
            let d = g(t + hg) - g(t - hg);
            ((d + PI).rem_euclid(2.0 * PI) - PI) / (2.0 * hg)
        };
        let pb = sagittal_rotation(g(t));
        let ps = mat_mul(&pb, &bs);
        let specific = [ax, 0.0, az + STANDARD_GRAVITY];
        let accel = mat_t_vec(&ps, specific);
        let gyro = mat_t_vec(&bs, [0.0, -gdot, 0.0]);
        let pe = self.field.pool_to_earth();
        let field_pool = mat_t_vec(&pe, self.field.earth_ut());
        let mag = mat_t_vec(&ps, field_pool);
        TrueReading {
            accel_m_s2: accel,
            gyro_rad_s: gyro,
            mag_ut: mag,
            sensor_to_earth: Quat::from_matrix(&mat_mul(&pe, &ps)),
            body_to_pool: Quat::from_matrix(&pb),
        }
    }

    /// What the sensor measures at `t` (calls must come in time order: the
    /// gyro bias wanders).
    pub fn measure(&mut self, t: f64) -> MeasuredReading {
        let tr = self.true_reading(t);
        let e = self.errors;
        if let Some(last) = self.last_t {
            let dt = (t - last).max(0.0);
            let walk = e.gyro_bias_walk_dps.to_radians() * dt.sqrt();
            for b in &mut self.gyro_bias {
                *b += walk * self.rng.normal();
            }
        }
        self.last_t = Some(t);
        let mut apply = |v: Vec3, scale: Vec3, bias: Vec3, noise: f64| -> Vec3 {
            let mut out = [0.0; 3];
            for i in 0..3 {
                out[i] = v[i] * (1.0 + scale[i]) + bias[i] + noise * self.rng.normal();
            }
            out
        };
        let accel = apply(
            tr.accel_m_s2,
            self.scales[0],
            self.accel_bias,
            e.accel_noise_m_s2,
        );
        let gyro = apply(
            tr.gyro_rad_s,
            self.scales[1],
            self.gyro_bias,
            e.gyro_noise_dps.to_radians(),
        );
        let mag = apply(tr.mag_ut, self.scales[2], self.mag_offset, e.mag_noise_ut);
        MeasuredReading {
            accel_m_s2: accel,
            gyro_rad_s: gyro,
            mag_ut: mag,
        }
    }
}

/// Raw counts for a calibrated value: the inverse of
/// [`Calibration::apply`], `u = b + K R v`, rounded and clipped.
pub fn counts_for(cal: &Calibration, v: Vec3, lo: f64, hi: f64) -> [i32; 3] {
    let rv = mat_vec(&cal.alignment, v);
    let mut out = [0i32; 3];
    for i in 0..3 {
        out[i] = (cal.offset[i] + cal.sensitivity[i] * rv[i])
            .round()
            .clamp(lo, hi) as i32;
    }
    out
}

/// Raw channel values of a measured reading, in `channels` order.
pub fn raw_values(
    m: &MeasuredReading,
    cal: &ActiveCalibration,
    channels: &[ChannelId],
) -> Vec<i32> {
    use ChannelId::*;
    let ln = counts_for(&cal.accel_ln, m.accel_m_s2, 0.0, 4095.0);
    let wr = counts_for(&cal.accel_wr, m.accel_m_s2, -32768.0, 32767.0);
    let dps = m.gyro_rad_s.map(f64::to_degrees);
    let gy = counts_for(&cal.gyro, dps, -32768.0, 32767.0);
    let gauss = m.mag_ut.map(|v| v / 100.0);
    let mg = cal
        .mag
        .map(|c| counts_for(&c, gauss, -2048.0, 2047.0))
        .unwrap_or([0; 3]);
    channels
        .iter()
        .map(|c| match c {
            AccelLnX => ln[0],
            AccelLnY => ln[1],
            AccelLnZ => ln[2],
            AccelWrX => wr[0],
            AccelWrY => wr[1],
            AccelWrZ => wr[2],
            GyroX => gy[0],
            GyroY => gy[1],
            GyroZ => gy[2],
            MagX => mg[0],
            MagY => mg[1],
            MagZ => mg[2],
            // About 3.9 V on the battery divider.
            VBatt => 2420,
            _ => 0,
        })
        .collect()
}
