//! The Shimmer3 reader: a named thread per device that owns its serial port
//! (`/dev/rfcommN` for Bluetooth SPP, a pty for the simulator), configures
//! the device (status ACK off, sampling rate, sensors), learns the packet
//! layout from the inquiry, streams, and sends calibrated samples on the
//! session clock over a bounded channel. Lost packets are counted from
//! timestamp gaps; a silent or vanished port is a drop-out: the reader
//! reports it, reopens the port and streams again. It never panics on what
//! the device sends: the codec counts and skips what it cannot place.

use super::AcqError;
use super::serial_reader::{self, LinkTiming, Outage, SerialDevice};
use crate::body::ImuSegment;
use crate::clock::{ClockFit, ClockFitReport, SessionClock};
use crate::protocol::shimmer::{
    ActiveCalibration, ChannelId, DataPacket, DecoderStats, DeviceCalibration, FirmwareVersion,
    HostCommand, HostDecoder, HostEvent, InquiryInfo, KinematicSample, WireFormat, fw_type,
    place_timestamp, sampling_rate_hz, sampling_ticks, sensor_bits, ticks_to_seconds,
};
use crossbeam_channel::Sender;
use serde::{Deserialize, Serialize};
use std::io::{ErrorKind, Read, Write};
use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The sensors the reader enables unless told otherwise: low-noise accel
/// (precise when still), wide-range accel (±16 g for the kick), gyro, mag.
pub const DEFAULT_SENSORS: u32 =
    sensor_bits::ACCEL_LN | sensor_bits::ACCEL_WR | sensor_bits::GYRO | sensor_bits::MAG;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct ShimmerReaderConfig {
    pub segment: ImuSegment,
    pub port: PathBuf,
    pub rate_hz: f64,
    /// `SET_SENSORS` bitfield ([`sensor_bits`]).
    pub sensors: u32,
    /// The unit's calibration (default: Shimmer3 defaults).
    #[serde(skip)]
    pub calibration: DeviceCalibration,
    #[serde(skip)]
    pub wire: WireFormat,
    pub reconnect: bool,
    pub reconnect_interval_s: f64,
    /// No bytes for this long while streaming: a warning.
    pub stall_timeout_s: f64,
    /// No bytes for this long: the link is taken as lost and reopened.
    pub dropout_timeout_s: f64,
}

impl Default for ShimmerReaderConfig {
    fn default() -> Self {
        Self {
            segment: ImuSegment::Shank,
            port: PathBuf::new(),
            rate_hz: 512.0,
            sensors: DEFAULT_SENSORS,
            calibration: DeviceCalibration::default(),
            wire: WireFormat::default(),
            reconnect: true,
            reconnect_interval_s: 0.3,
            stall_timeout_s: 0.5,
            dropout_timeout_s: 3.0,
        }
    }
}

/// One sample on the session clock, raw and in physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuSample {
    pub segment: ImuSegment,
    /// Unwrapped RTC ticks (32768 Hz).
    pub device_ticks: u64,
    pub device_s: f64,
    pub arrival_s: f64,
    /// Session time from the online clock fit.
    pub t_s: f64,
    /// Raw values in `channels` order (see [`ImuDeviceInfo::channels`]).
    pub raw: Vec<i32>,
    pub units: KinematicSample,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImuDeviceInfo {
    pub firmware: String,
    pub rate_hz: f64,
    pub sampling_ticks: u16,
    /// Channel ids in packet order (names as pyshimmer's).
    pub channels: Vec<String>,
    pub config_bytes: [u8; 4],
    pub gyro_range_dps: u16,
    pub accel_wr_range_g: u8,
}

impl ImuDeviceInfo {
    fn new(fw: Option<FirmwareVersion>, info: &InquiryInfo) -> Self {
        let r = info.sensor_ranges();
        Self {
            firmware: fw.map_or_else(
                || "unknown".into(),
                |v| {
                    let kind = match v.hw_type {
                        fw_type::BT_STREAM => "BtStream",
                        fw_type::SD_LOG => "SDLog",
                        fw_type::LOG_AND_STREAM => "LogAndStream",
                        _ => "firmware",
                    };
                    format!("{kind} {}.{}.{}", v.major, v.minor, v.release)
                },
            ),
            rate_hz: info.rate_hz,
            sampling_ticks: info.sampling_ticks,
            channels: info.channels.iter().map(|c| format!("{c:?}")).collect(),
            config_bytes: info.config_bytes,
            gyro_range_dps: [250, 500, 1000, 2000][r.gyro as usize],
            accel_wr_range_g: [2, 4, 8, 16][r.accel_wr as usize],
        }
    }
}

/// Counts kept by one reader; saved with the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImuReaderStats {
    pub segment: Option<ImuSegment>,
    pub port: String,
    pub device: Option<ImuDeviceInfo>,
    pub packets: u64,
    /// Packets missing from the timestamp sequence while connected.
    pub lost_packets: u64,
    /// Packets the device would have sent while the link was down.
    pub missing_in_outages: u64,
    /// Decoder counts: bytes that fit no frame, rejected packet candidates,
    /// malformed responses (unknown channel ids among them), truncated
    /// frames, confirmed timestamp jumps.
    pub skipped_bytes: u64,
    pub implausible_packets: u64,
    pub invalid_responses: u64,
    pub unknown_channel_ids: u64,
    pub truncated_responses: u64,
    pub timestamp_discontinuities: u64,
    pub protocol_errors: u64,
    pub stalls: u64,
    pub device_resets: u64,
    pub disconnects: Vec<Outage>,
    /// One per continuous device clock.
    pub clock_fits: Vec<ClockFitReport>,
    pub first_t_s: Option<f64>,
    pub last_t_s: Option<f64>,
    /// Packets dropped because a value is impossible for the sensor's
    /// configured range ([`ImuLimits`]); the stream has no checksum.
    #[serde(default)]
    pub out_of_range_packets: u64,
    /// Packets dropped because their timestamp does not fit the stream: off
    /// the sampling grid, or further ahead than the host's clock allows.
    #[serde(default)]
    pub timestamp_misfits: u64,
}

impl ImuReaderStats {
    /// Packets per second between the first and last sample.
    pub fn measured_rate_hz(&self) -> Option<f64> {
        let (a, b) = (self.first_t_s?, self.last_t_s?);
        (b > a && self.packets > 1).then(|| (self.packets - 1) as f64 / (b - a))
    }

    fn add_decoder(&mut self, d: &DecoderStats) {
        self.skipped_bytes += d.skipped_bytes;
        self.implausible_packets += d.implausible_packets;
        self.invalid_responses += d.invalid_responses;
        self.unknown_channel_ids += d.unknown_channel_ids;
        self.truncated_responses += d.truncated_responses;
        self.timestamp_discontinuities += d.timestamp_discontinuities;
        self.protocol_errors += d.errors();
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum ImuEvent {
    Connected {
        segment: ImuSegment,
        at_s: f64,
        device: ImuDeviceInfo,
    },
    Sample(ImuSample),
    Disconnected {
        segment: ImuSegment,
        at_s: f64,
        reason: String,
    },
    Reconnected {
        segment: ImuSegment,
        at_s: f64,
    },
    Warning {
        segment: ImuSegment,
        at_s: f64,
        message: String,
    },
}

#[derive(Debug, Clone)]
pub enum ImuControl {
    /// Reply with the counts so far.
    Snapshot(Sender<ImuReaderStats>),
    Stop,
}

/// Handle of a running reader thread.
pub struct ShimmerReader {
    control: Sender<ImuControl>,
    thread: Option<JoinHandle<ImuReaderStats>>,
    pub segment: ImuSegment,
}

impl ShimmerReader {
    /// Opens the port, configures the device and starts streaming, then
    /// hands the port to the reader thread "imu-<segment>". A silent or
    /// unknown device is an error here.
    pub fn start(
        cfg: ShimmerReaderConfig,
        clock: SessionClock,
        events: Sender<ImuEvent>,
    ) -> Result<Self, AcqError> {
        let mut link = Link::open(&cfg)?;
        let setup = link.handshake(&cfg)?;
        let (ctl_tx, ctl_rx) = crossbeam_channel::bounded(16);
        let segment = cfg.segment;
        let thread = std::thread::Builder::new()
            .name(format!("imu-{}", cfg.segment))
            .spawn(move || {
                let timing = LinkTiming {
                    reconnect: cfg.reconnect,
                    reconnect_interval_s: cfg.reconnect_interval_s,
                    stall_timeout_s: cfg.stall_timeout_s,
                    // Bluetooth out of range goes quiet rather than failing the read.
                    dropout_timeout_s: Some(cfg.dropout_timeout_s),
                };
                let mut r = ReaderLoop::new(cfg, clock, events);
                r.connected(&setup);
                serial_reader::run(&mut r, link, timing, clock, &ctl_rx)
            })
            .map_err(|e| AcqError::Thread(e.to_string()))?;
        Ok(Self {
            control: ctl_tx,
            thread: Some(thread),
            segment,
        })
    }

    pub fn snapshot(&self) -> Option<ImuReaderStats> {
        let (tx, rx) = crossbeam_channel::bounded(1);
        self.control.send(ImuControl::Snapshot(tx)).ok()?;
        rx.recv_timeout(Duration::from_secs(2)).ok()
    }

    /// Stops streaming (sending `STOP_STREAMING`, keeping what was in
    /// flight) and returns the reader's counts.
    pub fn stop(mut self) -> ImuReaderStats {
        self.finish()
    }

    fn finish(&mut self) -> ImuReaderStats {
        let _ = self.control.send(ImuControl::Stop);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for ShimmerReader {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.finish();
        }
    }
}

/// What the handshake learnt.
#[derive(Debug, Clone)]
struct Setup {
    firmware: Option<FirmwareVersion>,
    inquiry: InquiryInfo,
}

struct Link {
    port: Box<dyn serialport::SerialPort>,
    decoder: HostDecoder,
    wire: WireFormat,
}

impl Link {
    fn open(cfg: &ShimmerReaderConfig) -> Result<Self, AcqError> {
        Ok(Self {
            // The baud rate is ignored on RFCOMM and on a pty.
            port: serial_reader::open_port(&cfg.port, 115_200)?,
            decoder: HostDecoder::with_wire_format(cfg.wire),
            wire: cfg.wire,
        })
    }

    fn send(&mut self, cmd: &HostCommand) -> Result<(), AcqError> {
        self.decoder.expect(cmd);
        self.port
            .write_all(&cmd.encode())
            .and_then(|_| self.port.flush())
            .map_err(|e| AcqError::Io(e.to_string()))
    }

    /// Reads and throws away whatever arrives until the line is quiet.
    fn drain(&mut self, quiet: Duration, max: Duration) {
        let end = Instant::now() + max;
        let mut last = Instant::now();
        let mut buf = [0u8; 1024];
        while Instant::now() < end && last.elapsed() < quiet {
            match self.port.read(&mut buf) {
                Ok(n) if n > 0 => last = Instant::now(),
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::TimedOut => {}
                Err(_) => break,
            }
        }
    }

    /// Sends a command and waits for its ACK (and its response, if it has
    /// one). Data packets in between are ignored.
    fn transact(
        &mut self,
        cmd: HostCommand,
        timeout: Duration,
    ) -> Result<Option<HostEvent>, AcqError> {
        self.decoder.clear_pending();
        self.send(&cmd)?;
        let wants_response = matches!(
            cmd,
            HostCommand::Inquiry
                | HostCommand::GetSamplingRate
                | HostCommand::GetFirmwareVersion
                | HostCommand::GetStatus
        );
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 1024];
        let mut acked = false;
        while Instant::now() < deadline {
            let n = match self.port.read(&mut buf) {
                Ok(n) => n,
                Err(e) if e.kind() == ErrorKind::TimedOut => 0,
                Err(e) => return Err(AcqError::Io(e.to_string())),
            };
            let mut events = self.decoder.push(&buf[..n]);
            if n == 0 {
                // A response is only released by the next byte or a flush.
                events.extend(self.decoder.flush());
            }
            for e in events {
                match e {
                    HostEvent::Ack(Some(c)) if c == cmd => {
                        acked = true;
                        if !wants_response {
                            return Ok(None);
                        }
                    }
                    HostEvent::Nack(Some(c)) if c == cmd => {
                        return Err(AcqError::Refused {
                            command: format!("{cmd:?}"),
                            status: 0xFE,
                        });
                    }
                    ev @ (HostEvent::Inquiry(_)
                    | HostEvent::SamplingRate(_)
                    | HostEvent::FirmwareVersion(_)
                    | HostEvent::Status(_))
                        if wants_response =>
                    {
                        let _ = acked;
                        return Ok(Some(ev));
                    }
                    _ => {}
                }
            }
        }
        Err(AcqError::NoReply {
            command: format!("{cmd:?}"),
        })
    }

    /// A command, retried: a corrupted reply is not a dead device.
    fn retry(&mut self, cmd: HostCommand) -> Result<Option<HostEvent>, AcqError> {
        let mut last = Err(AcqError::NoReply {
            command: format!("{cmd:?}"),
        });
        for _ in 0..3 {
            last = self.transact(cmd, Duration::from_millis(400));
            if last.is_ok() {
                break;
            }
        }
        last
    }

    /// Stop whatever was streaming, status ACK off, rate, sensors,
    /// inquiry (the packet layout), start.
    fn handshake(&mut self, cfg: &ShimmerReaderConfig) -> Result<Setup, AcqError> {
        let _ = self.port.write_all(&HostCommand::StopStreaming.encode());
        self.drain(Duration::from_millis(60), Duration::from_millis(600));
        let _ = self.port.clear(serialport::ClearBuffer::Input);
        self.decoder = HostDecoder::with_wire_format(self.wire);
        let firmware = match self.retry(HostCommand::GetFirmwareVersion) {
            Ok(Some(HostEvent::FirmwareVersion(v))) => Some(v),
            Ok(_) => None,
            Err(AcqError::NoReply { .. }) => {
                return Err(AcqError::NoReply {
                    command: "GetFirmwareVersion (is this a Shimmer3, paired and switched on?)"
                        .into(),
                });
            }
            Err(e) => return Err(e),
        };
        // The status ACK would make an unsolicited status look like an
        // ACK; LogAndStream ≥ 0.15.4 can turn it off (as pyshimmer does).
        if firmware.is_some_and(|v| {
            v.hw_type == fw_type::LOG_AND_STREAM && (v.major, v.minor, v.release) >= (0, 15, 4)
        }) {
            self.retry(HostCommand::EnableStatusAck(false))?;
        }
        self.retry(HostCommand::SetSamplingRate {
            ticks: sampling_ticks(cfg.rate_hz),
        })?;
        self.retry(HostCommand::SetSensors { bits: cfg.sensors })?;
        let inquiry = match self.retry(HostCommand::Inquiry)? {
            Some(HostEvent::Inquiry(i)) => i,
            other => {
                return Err(AcqError::Protocol(format!(
                    "unexpected reply to the inquiry: {other:?}"
                )));
            }
        };
        if inquiry.sampling_ticks != sampling_ticks(cfg.rate_hz) {
            return Err(AcqError::Protocol(format!(
                "asked for {} Hz, the device samples at {:.2} Hz",
                cfg.rate_hz,
                sampling_rate_hz(inquiry.sampling_ticks)
            )));
        }
        self.retry(HostCommand::StartStreaming)?;
        Ok(Setup { firmware, inquiry })
    }
}

/// How far a calibrated value may exceed the configured full scale before
/// it is taken for a corrupted byte, not a measurement: calibration gain
/// and offset errors are a few per cent; a saturated sensor reads its full
/// scale, not more.
pub const RANGE_MARGIN: f64 = 0.10;
/// A packet cannot arrive before it was sent: a timestamp that the clock
/// fit maps to more than this after the packet's own arrival is garbled.
/// (The fit lies below every arrival; a real packet maps at most the
/// arrival jitter, a few ms, after its arrival.)
pub const FIT_AHEAD_S: f64 = 0.05;
/// The firmware samples on an RTC timer: every timestamp of a stream lies
/// on its grid of `sampling_ticks`, within this many ticks (61 µs) for the
/// latency of the sampling interrupt.
pub const GRID_TOLERANCE_TICKS: u64 = 2;
/// Standard gravity for the accelerometer ranges, m/s².
const G_M_S2: f64 = 9.806_65;

/// What the configured sensors can report (Shimmer3: the low-noise
/// KXRB5-2042 through a 12-bit ADC, 0..=4095; the wide-range LSM303DLHC at
/// ±2..16 g; the MPU9150 gyro at ±250..2000 °/s; the LSM303DLHC
/// magnetometer at ±1.3..8.1 gauss).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuLimits {
    pub accel_wr_m_s2: f64,
    pub gyro_dps: f64,
    pub mag_gauss: Option<f64>,
}

impl ImuLimits {
    pub fn from_ranges(r: &crate::protocol::shimmer::SensorRanges) -> Self {
        let g = [2.0, 4.0, 8.0, 16.0][r.accel_wr as usize];
        let dps = [250.0, 500.0, 1000.0, 2000.0][r.gyro as usize];
        let mag = r
            .mag
            .map(|m| [1.3, 1.9, 2.5, 4.0, 4.7, 5.6, 8.1][m as usize - 1]);
        Self {
            accel_wr_m_s2: g * G_M_S2 * (1.0 + RANGE_MARGIN),
            gyro_dps: dps * (1.0 + RANGE_MARGIN),
            mag_gauss: mag.map(|m| m * (1.0 + RANGE_MARGIN)),
        }
    }

    /// Why a packet cannot be a measurement, or `None`.
    pub fn impossible(
        &self,
        units: &KinematicSample,
        raw: &[i32],
        channels: &[ChannelId],
    ) -> Option<&'static str> {
        use ChannelId::*;
        let ln_adc = channels
            .iter()
            .zip(raw)
            .any(|(c, v)| matches!(c, AccelLnX | AccelLnY | AccelLnZ) && !(0..=4095).contains(v));
        if ln_adc {
            return Some("low-noise accelerometer beyond its 12-bit ADC");
        }
        let over = |v: Option<[f64; 3]>, lim: f64| {
            v.is_some_and(|v| v.iter().any(|x| !x.is_finite() || x.abs() > lim))
        };
        if over(units.accel_wr_m_s2, self.accel_wr_m_s2) {
            return Some("wide-range accelerometer beyond its range");
        }
        if over(
            units.gyro_rad_s.map(|w| w.map(f64::to_degrees)),
            self.gyro_dps,
        ) {
            return Some("gyro beyond its range");
        }
        if let Some(lim) = self.mag_gauss
            && over(units.mag_gauss, lim)
        {
            return Some("magnetometer beyond its range");
        }
        None
    }
}

/// A packet held until the next one confirms its timestamp.
struct Held {
    ticks: u64,
    packet: DataPacket,
    arrival_s: f64,
    after_outage: bool,
}

struct ReaderLoop {
    cfg: ShimmerReaderConfig,
    clock: SessionClock,
    events: Sender<ImuEvent>,
    stats: ImuReaderStats,
    fit: ClockFit,
    held: Option<Held>,
    /// Ticks of the last packet sent on.
    last_ticks: Option<u64>,
    last_arrival: f64,
    strays: u32,
    period_ticks: u64,
    channels: Vec<ChannelId>,
    calibration: ActiveCalibration,
    limits: ImuLimits,
    after_outage: bool,
    /// Session time of the last plausibility warning, and those held back.
    last_warning: Option<(f64, u64)>,
}

impl ReaderLoop {
    fn new(cfg: ShimmerReaderConfig, clock: SessionClock, events: Sender<ImuEvent>) -> Self {
        let stats = ImuReaderStats {
            segment: Some(cfg.segment),
            port: cfg.port.display().to_string(),
            ..Default::default()
        };
        let calibration =
            cfg.calibration
                .select(&crate::protocol::shimmer::SensorRanges::from_config_bytes(
                    &[0; 4],
                ));
        Self {
            cfg,
            clock,
            events,
            stats,
            fit: ClockFit::new(),
            held: None,
            last_ticks: None,
            last_arrival: 0.0,
            strays: 0,
            period_ticks: 1,
            channels: Vec::new(),
            calibration,
            limits: ImuLimits::from_ranges(
                &crate::protocol::shimmer::SensorRanges::from_config_bytes(&[0xFF; 4]),
            ),
            after_outage: false,
            last_warning: None,
        }
    }

    fn emit(&self, e: ImuEvent) {
        // Back-pressure rather than loss (the recorder drains far faster).
        let _ = self.events.send(e);
    }

    fn connected(&mut self, s: &Setup) {
        let device = ImuDeviceInfo::new(s.firmware, &s.inquiry);
        self.channels = s.inquiry.channels.clone();
        self.period_ticks = u64::from(s.inquiry.sampling_ticks.max(1));
        self.calibration = self.cfg.calibration.select(&s.inquiry.sensor_ranges());
        self.limits = ImuLimits::from_ranges(&s.inquiry.sensor_ranges());
        self.stats.device = Some(device.clone());
        self.emit(ImuEvent::Connected {
            segment: self.cfg.segment,
            at_s: self.clock.now_s(),
            device,
        });
    }

    fn warn(&mut self, message: String) {
        self.emit(ImuEvent::Warning {
            segment: self.cfg.segment,
            at_s: self.clock.now_s(),
            message,
        });
    }

    fn stop_streaming(&mut self, mut l: Link) {
        let _ = l.send(&HostCommand::StopStreaming);
        // Keep what was in flight; the ACK of stop ends the stream.
        let end = Instant::now() + Duration::from_millis(500);
        let mut buf = [0u8; 4096];
        let mut done = false;
        while Instant::now() < end && !done {
            match l.port.read(&mut buf) {
                Ok(n) if n > 0 => {
                    let arrival = self.clock.now_s();
                    for e in l.decoder.push(&buf[..n]) {
                        if matches!(e, HostEvent::Ack(Some(HostCommand::StopStreaming))) {
                            done = true;
                        }
                        self.on_event(e, arrival);
                    }
                }
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::TimedOut => {}
                Err(_) => break,
            }
        }
        let arrival = self.clock.now_s();
        for e in l.decoder.flush() {
            self.on_event(e, arrival);
        }
        self.release_held();
        self.stats.add_decoder(l.decoder.stats());
    }

    fn on_event(&mut self, e: HostEvent, arrival_s: f64) {
        match e {
            HostEvent::Data(p) => self.on_packet(&p, arrival_s),
            HostEvent::InStreamStatus(s) => {
                self.warn(format!("status from the device: {s:#04x}"));
            }
            // Late ACKs and replies are expected around start and stop.
            _ => {}
        }
    }

    /// A packet from the decoder. It is held until the next one: a packet
    /// whose timestamp was garbled forward shows itself when the next one
    /// lands before it, and is dropped (counted) instead of being recorded
    /// at a wrong time and swallowing the packets after it.
    fn on_packet(&mut self, p: &DataPacket, arrival_s: f64) {
        if p.raw.len() != self.channels.len() {
            self.stats.protocol_errors += 1;
            return;
        }
        let units = self.calibration.convert(p, &self.channels);
        if let Some(why) = self.limits.impossible(&units, &p.raw, &self.channels) {
            self.stats.out_of_range_packets += 1;
            self.plausibility_warning(arrival_s, why);
            return;
        }
        let after_outage = std::mem::take(&mut self.after_outage);
        let reference = if after_outage {
            self.last_ticks.map(|last| {
                let elapsed = (arrival_s - self.last_arrival).max(0.0);
                last + (elapsed * 32_768.0) as u64
            })
        } else {
            self.held.as_ref().map(|h| h.ticks).or(self.last_ticks)
        };
        let ticks = place_timestamp(p.timestamp_ticks, reference);
        let new = Held {
            ticks,
            packet: p.clone(),
            arrival_s,
            after_outage,
        };
        let above_sent = self.last_ticks.is_none_or(|l| ticks > l);
        match self.held.take() {
            None if above_sent => self.held = Some(new),
            Some(h) if ticks > h.ticks => {
                self.send_on(h);
                self.held = Some(new);
            }
            Some(h) if above_sent => {
                // The held packet's timestamp was garbled forward.
                let _ = h;
                self.stats.protocol_errors += 1;
                self.held = Some(new);
            }
            held => {
                // This one is behind what was already kept: a garbled
                // timestamp, or (many in a row) a device that restarted.
                self.held = held;
                self.stats.protocol_errors += 1;
                self.strays += 1;
                if self.strays > 64 {
                    self.device_reset();
                    self.held = Some(Held {
                        ticks: u64::from(p.timestamp_ticks),
                        ..new
                    });
                }
                return;
            }
        }
        self.strays = 0;
    }

    /// Sends the held packet on (at a stop or a drop-out).
    fn release_held(&mut self) {
        if let Some(h) = self.held.take() {
            self.send_on(h);
        }
    }

    fn send_on(&mut self, h: Held) {
        let Held {
            ticks,
            packet: p,
            arrival_s,
            after_outage,
        } = h;
        if let Some(last) = self.last_ticks {
            // The device samples on its tick grid and cannot run ahead of
            // the host's clock: a timestamp that does not fit is a garbled
            // one (the stream has no checksum), not lost packets.
            let step = ticks.saturating_sub(last);
            let off = (step % self.period_ticks).min(self.period_ticks - step % self.period_ticks);
            // A new stream (after a drop-out) starts its own grid.
            let off_grid = off > GRID_TOLERANCE_TICKS && !after_outage;
            let ahead = self
                .fit
                .to_session(ticks_to_seconds(ticks))
                .is_some_and(|t| t > arrival_s + FIT_AHEAD_S);
            if off_grid || ahead {
                self.stats.timestamp_misfits += 1;
                self.plausibility_warning(arrival_s, "timestamp does not fit the stream");
                return;
            }
            let steps = (step + self.period_ticks / 2) / self.period_ticks;
            if after_outage {
                self.stats.missing_in_outages += steps.saturating_sub(1);
            } else {
                self.stats.lost_packets += steps.saturating_sub(1);
            }
        }
        self.last_ticks = Some(ticks);
        self.last_arrival = arrival_s;
        let device_s = ticks_to_seconds(ticks);
        self.fit.add(device_s, arrival_s);
        let t_s = self.fit.to_session(device_s).unwrap_or(arrival_s);
        self.fit.note_delay(arrival_s - t_s);
        self.stats.packets += 1;
        self.stats.first_t_s.get_or_insert(t_s);
        self.stats.last_t_s = Some(t_s);
        let units = self.calibration.convert(&p, &self.channels);
        self.emit(ImuEvent::Sample(ImuSample {
            segment: self.cfg.segment,
            device_ticks: ticks,
            device_s,
            arrival_s,
            t_s,
            raw: p.raw,
            units,
        }));
    }

    /// One warning per second at most, with the counts so far.
    fn plausibility_warning(&mut self, at_s: f64, why: &str) {
        match self.last_warning {
            Some((t, ref mut held)) if at_s - t < 1.0 => *held += 1,
            _ => {
                let held = self.last_warning.map_or(0, |w| w.1);
                self.last_warning = Some((at_s, 0));
                let message = format!(
                    "packet dropped: {why} ({} out of range, {} timestamps off the stream so far{})",
                    self.stats.out_of_range_packets,
                    self.stats.timestamp_misfits,
                    if held > 0 {
                        format!("; {held} not reported")
                    } else {
                        String::new()
                    }
                );
                self.warn(message);
            }
        }
    }

    fn device_reset(&mut self) {
        self.stats.device_resets += 1;
        if let Some(r) = self.fit.report() {
            self.stats.clock_fits.push(r);
        }
        self.fit = ClockFit::new();
        self.last_ticks = None;
        self.strays = 0;
    }

    fn finish(&mut self) -> ImuReaderStats {
        if let Some(r) = self.fit.report() {
            self.stats.clock_fits.push(r);
        }
        std::mem::take(&mut self.stats)
    }
}

/// The Shimmer on the shared serial-reader skeleton.
impl SerialDevice for ReaderLoop {
    type Link = Link;
    type Control = ImuControl;
    type Stats = ImuReaderStats;

    fn port(link: &mut Link) -> &mut dyn serialport::SerialPort {
        link.port.as_mut()
    }

    fn on_control(&mut self, c: ImuControl, link: &mut Option<Link>) -> Option<ImuReaderStats> {
        match c {
            ImuControl::Stop => return Some(self.stop(link.take())),
            ImuControl::Snapshot(reply) => {
                let mut snap = self.stats.clone();
                if let Some(l) = link {
                    snap.add_decoder(l.decoder.stats());
                }
                if let Some(r) = self.fit.report() {
                    snap.clock_fits.push(r);
                }
                let _ = reply.send(snap);
            }
        }
        None
    }

    fn stop(&mut self, link: Option<Link>) -> ImuReaderStats {
        if let Some(l) = link {
            self.stop_streaming(l);
        }
        self.finish()
    }

    fn on_bytes(&mut self, link: &mut Link, bytes: &[u8], arrival_s: f64) {
        for e in link.decoder.push(bytes) {
            self.on_event(e, arrival_s);
        }
    }

    fn on_stall(&mut self, link: &mut Link) {
        // Release a packet held back for its framing check.
        let arrival = self.clock.now_s();
        for e in link.decoder.flush() {
            self.on_event(e, arrival);
        }
        self.warn(format!(
            "no data from the {} IMU for {:.1} s",
            self.cfg.segment, self.cfg.stall_timeout_s
        ));
    }

    fn hung_up_reason(&self) -> &'static str {
        "the port hung up (device gone)"
    }

    fn on_link_lost(&mut self, link: Link) {
        self.stats.add_decoder(link.decoder.stats());
        self.release_held();
        self.after_outage = true;
    }

    fn on_disconnected(&mut self, at_s: f64, reason: String) {
        self.emit(ImuEvent::Disconnected {
            segment: self.cfg.segment,
            at_s,
            reason,
        });
    }

    fn reopen(&mut self) -> Option<Link> {
        let mut l = Link::open(&self.cfg).ok()?;
        let setup = l.handshake(&self.cfg).ok()?;
        self.channels = setup.inquiry.channels.clone();
        self.period_ticks = u64::from(setup.inquiry.sampling_ticks.max(1));
        self.limits = ImuLimits::from_ranges(&setup.inquiry.sensor_ranges());
        Some(l)
    }

    fn on_reconnected(&mut self, at_s: f64) {
        self.emit(ImuEvent::Reconnected {
            segment: self.cfg.segment,
            at_s,
        });
    }

    fn stalls(&mut self) -> &mut u64 {
        &mut self.stats.stalls
    }

    fn outages(&mut self) -> &mut Vec<Outage> {
        &mut self.stats.disconnects
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The configured ranges bound what a packet may say: a wide-range
    /// accel beyond ±16 g (+10 %), a low-noise count beyond 12 bits, a gyro
    /// beyond ±500 °/s at that setting, a field beyond ±1.3 Ga (+10 %).
    #[test]
    fn impossible_values_are_found_by_the_configured_ranges() {
        use crate::protocol::shimmer::{AccelWrRange, GyroRange, MagGain, SensorRanges};
        let lim = ImuLimits::from_ranges(&SensorRanges {
            accel_wr: AccelWrRange::G16,
            gyro: GyroRange::Dps500,
            mag: Some(MagGain::Ga1p3),
        });
        let ok = KinematicSample {
            accel_ln_m_s2: Some([0.0, 0.0, 9.81]),
            accel_wr_m_s2: Some([150.0, -150.0, 9.81]),
            gyro_rad_s: Some([9.0, 0.0, -9.0]),
            mag_gauss: Some([0.2, -0.4, 1.4]),
        };
        let ch = [
            ChannelId::AccelLnX,
            ChannelId::AccelLnY,
            ChannelId::AccelLnZ,
        ];
        assert_eq!(lim.impossible(&ok, &[2047, 0, 4095], &ch), None);
        assert!(lim.impossible(&ok, &[2047, 4096, 2047], &ch).is_some());
        assert!(lim.impossible(&ok, &[-1, 2047, 2047], &ch).is_some());
        let bad = |f: &dyn Fn(&mut KinematicSample)| {
            let mut k = ok;
            f(&mut k);
            lim.impossible(&k, &[], &[])
        };
        assert!(
            bad(&|k| k.accel_wr_m_s2 = Some([0.0, 173.0, 0.0]))
                .unwrap()
                .contains("wide-range")
        );
        assert!(
            bad(&|k| k.gyro_rad_s = Some([0.0, 0.0, 9.7]))
                .unwrap()
                .contains("gyro")
        );
        assert!(
            bad(&|k| k.mag_gauss = Some([1.5, 0.0, 0.0]))
                .unwrap()
                .contains("magnetometer")
        );
        assert!(bad(&|k| k.accel_wr_m_s2 = Some([f64::NAN, 0.0, 0.0])).is_some());
    }
}
