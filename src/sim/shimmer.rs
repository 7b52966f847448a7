//! The Shimmer3 IMU simulator: a 9-axis sensor strapped to one segment of
//! the virtual swimmer, speaking the Shimmer3 Bluetooth protocol
//! ([`crate::protocol::shimmer`]) over a pseudo-terminal, the way the
//! LogAndStream firmware does over `/dev/rfcommN`.
//!
//! The trial (the same for every sensor, so four simulators started on one
//! epoch see one body): the athlete stands still in the anatomical position
//! (every joint angle zero), lies down over a couple of seconds, lies still,
//! prone, head in the direction of travel (thesis section 8.1.2), then
//! starts swimming: the joint angles, forward motion and heave blend in from
//! the lying posture over a ramp (a C² smootherstep, so accelerations stay
//! continuous). See [`BodyMotion`].
//!
//! Signals ([`ImuPhysics`]): the accelerometer reads the specific force
//! (segment acceleration at the sensor's point minus gravity, from a
//! second difference of the point's position), the gyro the segment's
//! angular rate, the magnetometer the Earth's field (by default about the
//! UK's: 49 µT, dip 66°), all in the sensor's own axes, which are turned
//! against the segment by a mounting rotation the host does not know. Each
//! sensor has its own bias, scale error and white noise (gyro bias also
//! wanders), then the values are turned into raw counts through the
//! Shimmer3 default calibrations (inverted) and clipped to the sensor
//! ranges. The device clock is a 32768 Hz RTC with its own start value and
//! drift; packet timestamps are its low 24 bits.

use super::faults::{Cable, corrupt_bytes, write_queued};
use super::pty::SimPort;
use crate::analysis::orientation::{
    Mat3, Quat, STANDARD_GRAVITY, Vec3, heading_rotation, mat_mul, mat_t_vec, mat_vec,
    sagittal_rotation,
};
use crate::body::{JointAngles, Segment, segment_angles};
use crate::protocol::shimmer::{
    AccelWrRange, ActiveCalibration, Calibration, ChannelId, DeviceCalibration, DeviceConfig,
    DeviceDecoder, GyroRange, HostCommand, MagGain, SensorRanges, TICKS_PER_SECOND,
    TIMESTAMP_MODULUS, WireFormat, sensor_bits,
};
use crate::rng::Rng;
use crate::sim::swimmer::{SwimmerParams, VirtualSwimmer};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::body::ImuSegment;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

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

/// Everything about one simulated Shimmer3 and its faults.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct ShimmerSimConfig {
    pub segment: ImuSegment,
    pub swimmer: SwimmerParams,
    pub posture: CalibrationPosture,
    pub field: EarthField,
    pub errors: SensorErrors,
    /// Gyro range code (0 ±250, 1 ±500, 2 ±1000, 3 ±2000 °/s). The shank
    /// turns at up to about 700 °/s in a dolphin kick: ±2000 by default.
    pub gyro_range: u8,
    /// Wide-range accel range code (0 ±2 g .. 3 ±16 g).
    pub accel_wr_range: u8,
    /// LSM303DLHC magnetometer gain code (1 = ±1.3 Ga).
    pub mag_gain: u8,
    /// The RTC's value when the simulator starts, ticks (32768 Hz).
    pub clock_start_ticks: u64,
    /// RTC rate error, ppm (positive: runs fast).
    pub drift_ppm: f64,
    /// Send the magnetometer big-endian, as the firmware does (pyshimmer
    /// reads little-endian; see `hardware/shimmer/PROTOCOL-NOTES.md`).
    pub mag_big_endian: bool,
    /// Probability that a data packet is lost (device buffer overflow).
    pub drop_packet_rate: f64,
    /// Probability that a byte is corrupted on the link.
    pub corrupt_byte_rate: f64,
    pub disconnect_after_s: Option<f64>,
    pub reconnect_after_s: Option<f64>,
    /// Stable symlink to the current pty (needed to reconnect).
    pub link: Option<PathBuf>,
    pub seed: u64,
}

impl Default for ShimmerSimConfig {
    fn default() -> Self {
        Self {
            segment: ImuSegment::Shank,
            swimmer: SwimmerParams::default(),
            posture: CalibrationPosture::default(),
            field: EarthField::default(),
            errors: SensorErrors::default(),
            gyro_range: GyroRange::Dps2000 as u8,
            accel_wr_range: AccelWrRange::G16 as u8,
            mag_gain: MagGain::Ga1p3 as u8,
            clock_start_ticks: 1_234_567,
            drift_ppm: -25.0,
            mag_big_endian: false,
            drop_packet_rate: 0.0,
            corrupt_byte_rate: 0.0,
            disconnect_after_s: None,
            reconnect_after_s: None,
            link: None,
            seed: 1,
        }
    }
}

impl ShimmerSimConfig {
    pub fn for_segment(segment: ImuSegment, seed: u64) -> Self {
        Self {
            segment,
            seed,
            clock_start_ticks: 1_234_567 + 7_654_321 * segment.index(),
            drift_ppm: [-25.0, 12.0, 31.0, -8.0][segment as usize],
            ..Default::default()
        }
    }

    pub fn ranges(&self) -> SensorRanges {
        SensorRanges {
            accel_wr: AccelWrRange::from_code(self.accel_wr_range).unwrap_or(AccelWrRange::G16),
            gyro: GyroRange::from_code(self.gyro_range).unwrap_or(GyroRange::Dps2000),
            mag: MagGain::from_code(self.mag_gain),
        }
    }

    pub fn wire(&self) -> WireFormat {
        if self.mag_big_endian {
            WireFormat::SHIMMER3_FIRMWARE
        } else {
            WireFormat::PYSHIMMER
        }
    }

    /// The physics of this sensor (same body for every segment of a seed).
    pub fn physics(&self) -> ImuPhysics {
        ImuPhysics::new(
            BodyMotion::new(self.swimmer.clone(), self.posture),
            self.segment,
            self.field,
            default_mounting(self.segment, self.seed),
            self.errors,
            self.seed,
        )
    }

    /// The device's initial state: LogAndStream 0.15.4, these ranges.
    pub fn device_config(&self) -> DeviceConfig {
        let wire = self.wire();
        let mut dc = DeviceConfig {
            wire,
            channels: crate::protocol::shimmer::channels_for_sensors(
                sensor_bits::ACCEL_LN | sensor_bits::GYRO | sensor_bits::MAG,
                wire,
            ),
            ..DeviceConfig::default()
        };
        self.ranges().write_config_bytes(&mut dc.config_bytes);
        dc
    }
}

/// The simulator's own account, for tests to compare with.
#[derive(Debug, Clone, Default)]
pub struct ShimmerSimRecord {
    pub commands: Vec<HostCommand>,
    pub unknown_command_bytes: u64,
    pub packets_generated: u64,
    pub packets_sent: u64,
    /// Unwrapped RTC ticks of packets dropped / corrupted.
    pub dropped: Vec<u64>,
    pub corrupted: Vec<u64>,
    pub first_ticks: Option<u64>,
    pub last_ticks: Option<u64>,
    /// Simulator times (s since spawn) of link loss and return.
    pub disconnects: Vec<(f64, Option<f64>)>,
    pub streams_started: u32,
    /// Largest |gyro| and |accel| sent, for checking ranges.
    pub peak_gyro_dps: f64,
    pub peak_accel_m_s2: f64,
    pub saturated_samples: u64,
}

const OUT_QUEUE_LIMIT: usize = 1 << 20;

/// A running simulated Shimmer3.
pub struct ShimmerSimulator {
    pub config: ShimmerSimConfig,
    host_path: PathBuf,
    record: Arc<Mutex<ShimmerSimRecord>>,
    epoch: Arc<Mutex<Option<Instant>>>,
    spawn: Instant,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl ShimmerSimulator {
    /// Starts the simulator thread on a new pty. `epoch` is the instant the
    /// trial starts (standing); `None` starts it at the first
    /// StartStreaming command. Give several simulators one epoch so that
    /// they see one body.
    pub fn spawn(config: ShimmerSimConfig, epoch: Option<Instant>) -> std::io::Result<Self> {
        let port = SimPort::open(config.link.as_deref())?;
        let host_path = port.host_path().to_path_buf();
        let record = Arc::new(Mutex::new(ShimmerSimRecord::default()));
        let epoch = Arc::new(Mutex::new(epoch));
        let stop = Arc::new(AtomicBool::new(false));
        let spawn = Instant::now();
        let mut engine = Engine {
            physics: config.physics(),
            device: config.device_config(),
            calibration: DeviceCalibration::default().select(&config.ranges()),
            faults: Rng::new(config.seed).fork(0xFA17 + config.segment.index()),
            cfg: config.clone(),
            spawn,
            record: record.clone(),
            epoch: epoch.clone(),
            next_ticks: None,
            streaming: false,
        };
        let stop2 = stop.clone();
        let thread = std::thread::Builder::new()
            .name(format!("sim-shimmer-{}", config.segment))
            .spawn(move || engine.run(port, &stop2))?;
        Ok(Self {
            config,
            host_path,
            record,
            epoch,
            spawn,
            stop,
            thread: Some(thread),
        })
    }

    pub fn path(&self) -> &std::path::Path {
        &self.host_path
    }

    pub fn record(&self) -> ShimmerSimRecord {
        self.record
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The instant the trial started (standing), once known.
    pub fn epoch(&self) -> Option<Instant> {
        *self.epoch.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Trial time of an unwrapped device timestamp (ticks).
    pub fn trial_time_of_ticks(&self, ticks: u64) -> Option<f64> {
        let epoch = self.epoch()?;
        let since_spawn = ticks_to_spawn_s(&self.config, ticks);
        Some(since_spawn - (epoch - self.spawn).as_secs_f64())
    }

    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for ShimmerSimulator {
    fn drop(&mut self) {
        self.stop();
    }
}

fn ticks_rate(cfg: &ShimmerSimConfig) -> f64 {
    f64::from(TICKS_PER_SECOND) * (1.0 + cfg.drift_ppm * 1e-6)
}

/// Seconds since spawn at which the RTC reads `ticks` (unwrapped).
fn ticks_to_spawn_s(cfg: &ShimmerSimConfig, ticks: u64) -> f64 {
    (ticks as f64 - cfg.clock_start_ticks as f64) / ticks_rate(cfg)
}

struct Engine {
    cfg: ShimmerSimConfig,
    physics: ImuPhysics,
    device: DeviceConfig,
    calibration: ActiveCalibration,
    faults: Rng,
    spawn: Instant,
    record: Arc<Mutex<ShimmerSimRecord>>,
    epoch: Arc<Mutex<Option<Instant>>>,
    /// Unwrapped RTC ticks of the next sample.
    next_ticks: Option<u64>,
    streaming: bool,
}

impl Engine {
    fn rec(&self) -> std::sync::MutexGuard<'_, ShimmerSimRecord> {
        self.record.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn rtc_now(&self) -> u64 {
        let s = self.spawn.elapsed().as_secs_f64();
        self.cfg.clock_start_ticks + (s * ticks_rate(&self.cfg)) as u64
    }

    fn on_command(&mut self, cmd: HostCommand, out: &mut Vec<u8>) {
        self.rec().commands.push(cmd);
        self.device.apply(&cmd);
        out.extend(self.device.reply(&cmd));
        match cmd {
            HostCommand::StartStreaming => {
                self.streaming = true;
                self.next_ticks = None;
                let mut e = self.epoch.lock().unwrap_or_else(|e| e.into_inner());
                e.get_or_insert_with(Instant::now);
                drop(e);
                self.rec().streams_started += 1;
            }
            HostCommand::StopStreaming => self.streaming = false,
            _ => {}
        }
    }

    fn run(&mut self, first: SimPort, stop: &AtomicBool) {
        let mut port = Some(first);
        let mut decoder = DeviceDecoder::new();
        let mut out: Vec<u8> = Vec::with_capacity(16 * 1024);
        let mut buf = [0u8; 256];
        let mut cable = Cable::new(
            self.cfg.disconnect_after_s,
            self.cfg.reconnect_after_s,
            self.cfg.link.clone(),
        );
        while !stop.load(Ordering::SeqCst) {
            let now = self.spawn.elapsed().as_secs_f64();
            if port.is_some() && cable.pull_due(now) {
                // The link drops: the firmware stops streaming.
                port = None;
                out.clear();
                self.streaming = false;
                self.device.apply(&HostCommand::StopStreaming);
                self.rec().disconnects.push((now, None));
            }
            if port.is_none() {
                if let Some(p) = cable.replug(now) {
                    port = Some(p);
                    decoder = DeviceDecoder::new();
                    if let Some(last) = self.rec().disconnects.last_mut() {
                        last.1 = Some(now);
                    }
                }
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
            let p = port.as_mut().expect("port checked above");
            if let Ok(n) = p.master.read(&mut buf)
                && n > 0
            {
                let before = decoder.stats().unknown_bytes;
                let cmds = decoder.push(&buf[..n]);
                let unknown = decoder.stats().unknown_bytes - before;
                self.rec().unknown_command_bytes += unknown;
                for c in cmds {
                    self.on_command(c, &mut out);
                }
            }
            if self.streaming {
                self.emit_due(&mut out);
            }
            write_queued(&mut p.master, &mut out, OUT_QUEUE_LIMIT);
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn emit_due(&mut self, out: &mut Vec<u8>) {
        let period = u64::from(self.device.sampling_ticks.max(1));
        let now = self.rtc_now();
        let mut next = self.next_ticks.unwrap_or(now);
        let epoch = *self.epoch.lock().unwrap_or_else(|e| e.into_inner());
        let epoch_s = epoch.map_or(0.0, |e| {
            if e >= self.spawn {
                (e - self.spawn).as_secs_f64()
            } else {
                -(self.spawn - e).as_secs_f64()
            }
        });
        while next <= now {
            let t = ticks_to_spawn_s(&self.cfg, next) - epoch_s;
            let m = self.physics.measure(t);
            let raw = raw_values(&m, &self.calibration, &self.device.channels);
            let ts = (next % u64::from(TIMESTAMP_MODULUS)) as u32;
            let packet = self.device.encode_data_packet(ts, &raw);
            let lost = self.faults.chance(self.cfg.drop_packet_rate);
            let mut rec = self.record.lock().unwrap_or_else(|e| e.into_inner());
            rec.packets_generated += 1;
            rec.first_ticks.get_or_insert(next);
            rec.last_ticks = Some(next);
            rec.peak_gyro_dps = rec
                .peak_gyro_dps
                .max(crate::analysis::orientation::norm(m.gyro_rad_s).to_degrees());
            rec.peak_accel_m_s2 = rec
                .peak_accel_m_s2
                .max(crate::analysis::orientation::norm(m.accel_m_s2));
            if raw.iter().any(|&v| v == 32767 || v == -32768) {
                rec.saturated_samples += 1;
            }
            match packet {
                Ok(mut bytes) if !lost => {
                    if corrupt_bytes(&mut bytes, self.cfg.corrupt_byte_rate, &mut self.faults) {
                        rec.corrupted.push(next);
                    } else {
                        rec.packets_sent += 1;
                    }
                    out.extend_from_slice(&bytes);
                }
                _ => rec.dropped.push(next),
            }
            drop(rec);
            next += period;
        }
        self.next_ticks = Some(next);
    }
}

/// A whole trial for one sensor without a port: (unwrapped RTC ticks,
/// trial time, raw values) per sample at `rate_hz` from trial time 0 to
/// `duration_s`, through the same physics, errors and counts as the
/// simulator sends. For tests and benchmarks of the offline chain.
pub fn simulate_offline(
    cfg: &ShimmerSimConfig,
    channels: &[ChannelId],
    rate_hz: f64,
    duration_s: f64,
) -> Vec<(u64, f64, Vec<i32>)> {
    let mut ph = cfg.physics();
    let cal = DeviceCalibration::default().select(&cfg.ranges());
    let period = u64::from(crate::protocol::shimmer::sampling_ticks(rate_hz));
    let mut out = Vec::new();
    let mut ticks = cfg.clock_start_ticks;
    loop {
        let t = ticks_to_spawn_s(cfg, ticks);
        if t > duration_s {
            break;
        }
        let m = ph.measure(t);
        out.push((ticks, t, raw_values(&m, &cal, channels)));
        ticks += period;
    }
    out
}

/// The four sensors of thesis section 8.1.2 on one athlete, started on one
/// epoch (so they see one body). Each has its own clock and errors.
pub fn spawn_four(
    swimmer: &SwimmerParams,
    posture: CalibrationPosture,
    seed: u64,
    epoch: Instant,
) -> std::io::Result<Vec<ShimmerSimulator>> {
    ImuSegment::ALL
        .iter()
        .map(|&seg| {
            let cfg = ShimmerSimConfig {
                swimmer: swimmer.clone(),
                posture,
                ..ShimmerSimConfig::for_segment(seg, seed)
            };
            ShimmerSimulator::spawn(cfg, Some(epoch))
        })
        .collect()
}

/// `poolside sim shimmer` options.
#[derive(clap::Args, Debug, Clone)]
pub struct ShimmerSimArgs {
    /// Where the sensor is strapped: shank, thigh, pelvis or sternum.
    #[arg(long, default_value = "shank")]
    pub segment: ImuSegment,
    #[arg(long, default_value = "t1")]
    pub technique: super::swimmer::Technique,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Keep a stable symlink to the current pty (needed to reconnect).
    #[arg(long)]
    pub link: Option<PathBuf>,
    /// Seconds standing still, then lying still, before the swimming.
    #[arg(long, default_value_t = 10.0, value_parser = crate::cli_values::settle_s)]
    pub stand_s: f64,
    #[arg(long, default_value_t = 5.0, value_parser = crate::cli_values::settle_s)]
    pub lie_s: f64,
    /// RTC value at start, ticks (16777216 − 5·32768 starts 5 s before the rollover).
    #[arg(long)]
    pub clock_start_ticks: Option<u64>,
    /// Send the magnetometer big-endian, as the real firmware does.
    #[arg(long)]
    pub mag_big_endian: bool,
    #[arg(long, default_value_t = 0.0, value_parser = crate::cli_values::share)]
    pub drop_rate: f64,
    #[arg(long, default_value_t = 0.0, value_parser = crate::cli_values::share)]
    pub corrupt_rate: f64,
    #[arg(long, value_parser = crate::cli_values::fault_at_s)]
    pub disconnect_after: Option<f64>,
    #[arg(long, value_parser = crate::cli_values::fault_at_s)]
    pub reconnect_after: Option<f64>,
}

/// Runs a simulated Shimmer3 until stdin closes; prints the pty path first.
pub fn run_cli(a: &ShimmerSimArgs) -> Result<(), String> {
    for (name, v) in [
        ("--drop-rate", a.drop_rate),
        ("--corrupt-rate", a.corrupt_rate),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(format!("{name} must be within 0..1, got {v}"));
        }
    }
    if !(a.stand_s >= 0.0 && a.lie_s >= 0.0) {
        return Err("--stand-s and --lie-s must not be negative".into());
    }
    let base = ShimmerSimConfig::for_segment(a.segment, a.seed);
    let cfg = ShimmerSimConfig {
        swimmer: SwimmerParams::preset(a.technique, a.seed),
        posture: CalibrationPosture {
            stand_s: a.stand_s,
            lie_s: a.lie_s,
            ..CalibrationPosture::default()
        },
        clock_start_ticks: a.clock_start_ticks.unwrap_or(base.clock_start_ticks),
        mag_big_endian: a.mag_big_endian,
        drop_packet_rate: a.drop_rate,
        corrupt_byte_rate: a.corrupt_rate,
        disconnect_after_s: a.disconnect_after,
        reconnect_after_s: a.reconnect_after,
        link: a.link.clone(),
        ..base
    };
    let sim = ShimmerSimulator::spawn(cfg, None)
        .map_err(|e| format!("could not start the Shimmer3 simulator: {e}"))?;
    println!("{}", sim.path().display());
    let _ = std::io::stdout().flush();
    let mut sink = String::new();
    while std::io::stdin().read_line(&mut sink).is_ok_and(|n| n > 0) {
        sink.clear();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::orientation::{angle_between, norm};

    #[test]
    fn still_postures_read_gravity_and_the_field() {
        let cfg = ShimmerSimConfig {
            errors: SensorErrors::none(),
            ..ShimmerSimConfig::for_segment(ImuSegment::Thigh, 3)
        };
        let ph = cfg.physics();
        for t in [2.0, 15.0] {
            let r = ph.true_reading(t);
            assert!((norm(r.accel_m_s2) - STANDARD_GRAVITY).abs() < 1e-6);
            assert!(norm(r.gyro_rad_s) < 1e-9);
            assert!((norm(r.mag_ut) - 49.0).abs() < 1e-9);
            // The accel is "up" seen from the sensor, the field agrees with truth.
            let up = r.sensor_to_earth.rotate(r.accel_m_s2);
            assert!(angle_between(up, [0.0, 0.0, 1.0]) < 1e-6);
            let m = r.sensor_to_earth.rotate(r.mag_ut);
            assert!(angle_between(m, cfg.field.earth_ut()) < 1e-9);
        }
    }

    #[test]
    fn the_gyro_integrates_to_the_true_orientation() {
        let cfg = ShimmerSimConfig {
            errors: SensorErrors::none(),
            ..ShimmerSimConfig::for_segment(ImuSegment::Shank, 5)
        };
        let ph = cfg.physics();
        let dt = 1.0 / 2048.0;
        let t0 = 8.0;
        let mut q = ph.true_reading(t0).sensor_to_earth;
        let n = (16.0 / dt) as usize;
        for k in 0..n {
            let t = t0 + k as f64 * dt;
            // Midpoint rule.
            let w = ph.true_reading(t + dt / 2.0).gyro_rad_s;
            q = q
                .compose(Quat::from_rotation_vector(w.map(|v| v * dt)))
                .normalize();
        }
        let truth = ph.true_reading(t0 + n as f64 * dt).sensor_to_earth;
        let err = q.angle_to(&truth).to_degrees();
        assert!(err < 0.05, "{err}");
    }

    #[test]
    fn ranges_hold_during_the_kick() {
        let mut peak_gyro: f64 = 0.0;
        let mut peak_acc: f64 = 0.0;
        for seg in ImuSegment::ALL {
            let ph = ShimmerSimConfig::for_segment(seg, 1).physics();
            let (mut lo, mut hi, mut pg, mut pa) = (9.0f64, -9.0f64, 0.0f64, 0.0f64);
            for k in 0..4000 {
                let t = 18.5 + k as f64 * 0.002;
                let r = ph.true_reading(t);
                let g = ph.body.segment_global(t, seg.body_segment());
                lo = lo.min(g);
                hi = hi.max(g);
                pg = pg.max(norm(r.gyro_rad_s).to_degrees());
                pa = pa.max(norm(r.accel_m_s2));
            }
            println!(
                "{seg}: inclination {:.0}..{:.0}°, peak gyro {pg:.0} °/s, accel {pa:.1} m/s²",
                lo.to_degrees(),
                hi.to_degrees()
            );
            peak_gyro = peak_gyro.max(pg);
            peak_acc = peak_acc.max(pa);
        }
        println!("peak gyro {peak_gyro:.0} °/s, peak accel {peak_acc:.1} m/s²");
        // A real kick: the shank turns at a few hundred °/s and sees several
        // g, inside the simulated ranges (±2000 °/s, ±16 g) with margin.
        assert!(peak_gyro > 150.0 && peak_gyro < 1000.0, "{peak_gyro}");
        assert!(peak_acc < 0.8 * 16.0 * 9.81, "{peak_acc}");
    }
}
