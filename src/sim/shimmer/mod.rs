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

use crate::protocol::shimmer::{
    AccelWrRange, ActiveCalibration, ChannelId, DeviceCalibration, DeviceConfig, DeviceDecoder,
    GyroRange, HostCommand, MagGain, SensorRanges, TICKS_PER_SECOND, TIMESTAMP_MODULUS, WireFormat,
    sensor_bits,
};
use crate::rng::Rng;
use crate::sim::faults::{Cable, corrupt_bytes, write_queued};
use crate::sim::pty::SimPort;
use crate::sim::swimmer::SwimmerParams;
use serde::{Deserialize, Serialize};

use crate::body::ImuSegment;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

mod physics;
pub use physics::*;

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
    use crate::analysis::orientation::{Quat, STANDARD_GRAVITY};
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
