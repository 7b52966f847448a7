//! The DAQ reader: a named thread that owns the serial port, talks the
//! protocol, decodes with the pure codec, counts what went wrong, maps device
//! time to session time and sends samples, in physical units, over a
//! bounded channel. It reconnects when the port comes back. Nothing it has
//! already sent is ever taken back: a pulled cable is an event, not a panic.

use super::AcqError;
use super::daq_checks::{DaqChecker, DaqLimits, Observation, StepEvent, reason};
pub use super::serial_reader::Outage;
use super::serial_reader::{self, LinkTiming, SerialDevice};
use super::units::DaqUnits;
use crate::clock::{ClockFit, ClockFitReport, SessionClock, Unwrapper};
use crate::protocol::daq::{
    Command, DecoderStats, DeviceMessage, FrameDecoder, Ident, MAX_ANALOG, MAX_FRAME, RawFrame,
    status,
};
use crossbeam_channel::Sender;
use serde::{Deserialize, Serialize};
use std::io::{ErrorKind, Read, Write};
use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct DaqReaderConfig {
    pub port: PathBuf,
    pub rate_hz: u16,
    pub analog_channels: u8,
    /// Keep trying to reopen the port after it goes away.
    pub reconnect: bool,
    pub reconnect_interval_s: f64,
    /// No bytes for this long while streaming counts as a stall.
    pub stall_timeout_s: f64,
}

impl Default for DaqReaderConfig {
    fn default() -> Self {
        Self {
            port: PathBuf::new(),
            rate_hz: 1000,
            analog_channels: MAX_ANALOG as u8,
            reconnect: true,
            reconnect_interval_s: 0.2,
            stall_timeout_s: 1.0,
        }
    }
}

/// One sample on the session clock, raw and in physical units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DaqSample {
    pub seq: u32,
    /// Device time, unwrapped, seconds since the device's power-on.
    pub device_s: f64,
    /// When the bytes arrived, session seconds.
    pub arrival_s: f64,
    /// Session time from the online clock fit.
    pub t_s: f64,
    pub encoder: i32,
    pub force_counts: [i32; 3],
    pub led: bool,
    pub n_analog: u8,
    pub analog: [i16; MAX_ANALOG],
    pub line_m: f64,
    pub force_n: [f64; 3],
    /// Plausibility flags ([`reason`] bits; 0: good). Flagged samples are
    /// recorded as received and left out of everything derived.
    pub flags: u8,
}

/// Counts kept by the reader; saved with the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DaqReaderStats {
    pub frames: u64,
    /// Frames missing from the sequence while connected (corrupt or lost).
    pub missing_frames: u64,
    /// Frames the device made while the link was down.
    pub missing_in_outages: u64,
    pub crc_errors: u64,
    pub bad_headers: u64,
    pub bytes_discarded: u64,
    /// CRC-valid frames that did not parse, or unexpected replies.
    pub bad_messages: u64,
    pub duplicate_frames: u64,
    pub device_resets: u64,
    pub stalls: u64,
    pub disconnects: Vec<Outage>,
    /// One fit per continuous device clock (a reset starts a new one).
    pub clock_fits: Vec<ClockFitReport>,
    pub device: Option<DeviceInfo>,
    /// Samples the plausibility checks flagged while streaming (the run's
    /// own figures are `DaqRunInfo::plausibility`, from its `daq.csv`).
    #[serde(default)]
    pub flagged_samples: u64,
    /// Device-time jumps that started a new clock segment.
    #[serde(default)]
    pub timestamp_jumps: u64,
}

impl DaqReaderStats {
    /// The counts accrued since `earlier` (a snapshot of the same reader):
    /// one run's share of a reader that lives across runs.
    pub fn since(&self, earlier: &DaqReaderStats, from_s: f64) -> DaqReaderStats {
        DaqReaderStats {
            frames: self.frames - earlier.frames.min(self.frames),
            missing_frames: self.missing_frames.saturating_sub(earlier.missing_frames),
            missing_in_outages: self
                .missing_in_outages
                .saturating_sub(earlier.missing_in_outages),
            crc_errors: self.crc_errors.saturating_sub(earlier.crc_errors),
            bad_headers: self.bad_headers.saturating_sub(earlier.bad_headers),
            bytes_discarded: self.bytes_discarded.saturating_sub(earlier.bytes_discarded),
            bad_messages: self.bad_messages.saturating_sub(earlier.bad_messages),
            duplicate_frames: self
                .duplicate_frames
                .saturating_sub(earlier.duplicate_frames),
            device_resets: self.device_resets.saturating_sub(earlier.device_resets),
            stalls: self.stalls.saturating_sub(earlier.stalls),
            disconnects: self
                .disconnects
                .iter()
                .filter(|o| o.at_s >= from_s || o.reconnected_at_s.is_none_or(|r| r >= from_s))
                .cloned()
                .collect(),
            clock_fits: self.clock_fits.last().cloned().into_iter().collect(),
            device: self.device.clone(),
            flagged_samples: self.flagged_samples.saturating_sub(earlier.flagged_samples),
            timestamp_jumps: self.timestamp_jumps.saturating_sub(earlier.timestamp_jumps),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceInfo {
    pub board: String,
    pub serial: u32,
    pub firmware: String,
    pub protocol: u8,
    pub rate_hz: u16,
    pub analog_channels: u8,
    pub adc_bits: u8,
}

impl From<&Ident> for DeviceInfo {
    fn from(i: &Ident) -> Self {
        Self {
            board: i.board_name().to_string(),
            serial: i.serial,
            firmware: format!("{}.{}.{}", i.firmware[0], i.firmware[1], i.firmware[2]),
            protocol: i.protocol,
            rate_hz: i.rate_hz,
            analog_channels: i.n_analog,
            adc_bits: i.adc_bits,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum DaqEvent {
    Connected {
        at_s: f64,
        device: DeviceInfo,
    },
    Sample(DaqSample),
    Disconnected {
        at_s: f64,
        reason: String,
    },
    Reconnected {
        at_s: f64,
    },
    /// A fault that did not stop the reader (plain words).
    Warning {
        at_s: f64,
        message: String,
    },
}

#[derive(Debug, Clone)]
pub enum DaqControl {
    Led(bool),
    /// New units after a zero or a calibration.
    Units(Box<DaqUnits>),
    /// Reply with the counts so far (the current clock fit included).
    Snapshot(Sender<DaqReaderStats>),
    Stop,
}

/// Handle of a running reader thread.
pub struct DaqReader {
    control: Sender<DaqControl>,
    thread: Option<JoinHandle<DaqReaderStats>>,
}

impl DaqReader {
    /// Opens the port, identifies the box and starts streaming; then hands
    /// the port to the reader thread. An absent or silent device is an
    /// error here, before any run starts.
    pub fn start(
        cfg: DaqReaderConfig,
        units: DaqUnits,
        clock: SessionClock,
        events: Sender<DaqEvent>,
    ) -> Result<Self, AcqError> {
        let mut link = Link::open(&cfg)?;
        let ident = link.handshake(&cfg)?;
        let (ctl_tx, ctl_rx) = crossbeam_channel::bounded(64);
        let thread = std::thread::Builder::new()
            .name("daq-reader".into())
            .spawn(move || {
                let timing = LinkTiming {
                    reconnect: cfg.reconnect,
                    reconnect_interval_s: cfg.reconnect_interval_s,
                    stall_timeout_s: cfg.stall_timeout_s,
                    dropout_timeout_s: None,
                };
                let mut r = ReaderLoop::new(cfg, units, clock, events);
                r.connected(&ident);
                serial_reader::run(&mut r, link, timing, clock, &ctl_rx)
            })
            .map_err(|e| AcqError::Thread(e.to_string()))?;
        Ok(Self {
            control: ctl_tx,
            thread: Some(thread),
        })
    }

    pub fn control(&self) -> Sender<DaqControl> {
        self.control.clone()
    }

    pub fn set_led(&self, on: bool) {
        let _ = self.control.send(DaqControl::Led(on));
    }

    pub fn set_units(&self, units: DaqUnits) {
        let _ = self.control.send(DaqControl::Units(Box::new(units)));
    }

    /// Stops streaming and returns the reader's counts.
    pub fn stop(mut self) -> DaqReaderStats {
        self.finish()
    }

    fn finish(&mut self) -> DaqReaderStats {
        let _ = self.control.send(DaqControl::Stop);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for DaqReader {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.finish();
        }
    }
}

/// The open port plus a decoder.
struct Link {
    port: Box<dyn serialport::SerialPort>,
    decoder: FrameDecoder,
}

impl Link {
    fn open(cfg: &DaqReaderConfig) -> Result<Self, AcqError> {
        Ok(Self {
            port: serial_reader::open_port(&cfg.port, 921_600)?,
            decoder: FrameDecoder::new(),
        })
    }

    fn send(&mut self, cmd: Command) -> std::io::Result<()> {
        let mut b = [0u8; MAX_FRAME];
        let n = cmd.to_frame().encode(&mut b);
        self.port.write_all(&b[..n])?;
        self.port.flush()
    }

    /// Sends a command and waits for its reply, ignoring samples in between.
    fn transact(&mut self, cmd: Command, timeout: Duration) -> Result<DeviceMessage, AcqError> {
        self.send(cmd).map_err(|e| AcqError::Io(e.to_string()))?;
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 1024];
        while Instant::now() < deadline {
            let n = match self.port.read(&mut buf) {
                Ok(n) => n,
                Err(e) if e.kind() == ErrorKind::TimedOut => continue,
                Err(e) => return Err(AcqError::Io(e.to_string())),
            };
            let mut frames: Vec<RawFrame> = Vec::new();
            self.decoder.push(&buf[..n], |f| frames.push(f));
            for f in frames {
                match DeviceMessage::from_frame(&f) {
                    Ok(m @ DeviceMessage::Ident(_)) if cmd == Command::Identify => return Ok(m),
                    Ok(m @ DeviceMessage::Ack { command, .. }) if command == cmd.kind() => {
                        return Ok(m);
                    }
                    _ => {}
                }
            }
        }
        Err(AcqError::NoReply {
            command: format!("{cmd:?}"),
        })
    }

    /// A command and its ACK, retried: a corrupted reply is not a dead box.
    fn expect_ok(&mut self, cmd: Command) -> Result<(), AcqError> {
        let mut reply = self.transact(cmd, Duration::from_millis(300));
        for _ in 0..3 {
            if reply.is_ok() {
                break;
            }
            reply = self.transact(cmd, Duration::from_millis(300));
        }
        match reply? {
            DeviceMessage::Ack {
                status: status::OK, ..
            } => Ok(()),
            DeviceMessage::Ack { status: s, .. } => Err(AcqError::Refused {
                command: format!("{cmd:?}"),
                status: s,
            }),
            other => Err(AcqError::Protocol(format!("unexpected reply {other:?}"))),
        }
    }

    /// Identify, configure and start streaming.
    fn handshake(&mut self, cfg: &DaqReaderConfig) -> Result<Ident, AcqError> {
        let mut ident = None;
        for _ in 0..3 {
            if let Ok(DeviceMessage::Ident(id)) =
                self.transact(Command::Identify, Duration::from_millis(400))
            {
                ident = Some(id);
                break;
            }
        }
        let ident = ident.ok_or_else(|| AcqError::NoReply {
            command: "Identify (is this a poolside DAQ box, and is it powered?)".into(),
        })?;
        if ident.protocol != crate::protocol::daq::PROTOCOL_VERSION {
            return Err(AcqError::Protocol(format!(
                "the box speaks protocol version {}, this poolside speaks {}",
                ident.protocol,
                crate::protocol::daq::PROTOCOL_VERSION
            )));
        }
        self.expect_ok(Command::Stop)?;
        self.expect_ok(Command::SetRate {
            rate_hz: cfg.rate_hz,
        })?;
        self.expect_ok(Command::SetAnalog {
            channels: cfg.analog_channels,
        })?;
        self.expect_ok(Command::Start)?;
        let mut id = ident;
        id.rate_hz = cfg.rate_hz;
        id.n_analog = cfg.analog_channels;
        Ok(id)
    }
}

struct ReaderLoop {
    cfg: DaqReaderConfig,
    units: DaqUnits,
    clock: SessionClock,
    events: Sender<DaqEvent>,
    stats: DaqReaderStats,
    fit: ClockFit,
    /// Segment of `fit`, and the segment before a timestamp jump with its
    /// fit (resumed if the jump was a glitch).
    fit_segment: u32,
    resumable: Option<(u32, ClockFit)>,
    /// Frame number and device time of the last sample in `fit`.
    fit_last: Option<(u32, f64)>,
    checks: DaqChecker,
    warned: WarnLimiter,
    unwrap: Unwrapper,
    last_seq: Option<u32>,
    after_outage: bool,
    base_decoder: DecoderStats,
    led: bool,
    /// Scratch for the frames of one read.
    frames: Vec<RawFrame>,
}

impl ReaderLoop {
    fn new(
        cfg: DaqReaderConfig,
        units: DaqUnits,
        clock: SessionClock,
        events: Sender<DaqEvent>,
    ) -> Self {
        let checks = DaqChecker::new(DaqLimits::new(
            f64::from(cfg.rate_hz),
            24,
            units.metres_per_count(),
        ));
        Self {
            cfg,
            units,
            clock,
            events,
            stats: DaqReaderStats::default(),
            fit: ClockFit::new(),
            fit_segment: 0,
            resumable: None,
            fit_last: None,
            checks,
            warned: WarnLimiter::default(),
            unwrap: Unwrapper::new(32),
            last_seq: None,
            after_outage: false,
            base_decoder: DecoderStats::default(),
            led: false,
            frames: Vec::with_capacity(128),
        }
    }

    fn emit(&self, e: DaqEvent) {
        // Blocking send: back-pressure rather than loss. The recorder drains
        // far faster than any device produces.
        let _ = self.events.send(e);
    }

    fn connected(&mut self, ident: &Ident) {
        let device = DeviceInfo::from(ident);
        let lim = DaqLimits::new(
            f64::from(ident.rate_hz),
            ident.adc_bits,
            self.units.metres_per_count(),
        );
        if lim != self.checks.limits() {
            self.checks = DaqChecker::new(lim);
        }
        self.stats.device = Some(device.clone());
        self.emit(DaqEvent::Connected {
            at_s: self.clock.now_s(),
            device,
        });
    }

    fn add_decoder_stats(&mut self, d: &DecoderStats) {
        self.stats.crc_errors = self.base_decoder.crc_errors + d.crc_errors;
        self.stats.bad_headers = self.base_decoder.bad_headers + d.bad_headers;
        self.stats.bytes_discarded = self.base_decoder.bytes_discarded + d.bytes_discarded;
    }

    /// Decodes one read's bytes and handles its frames.
    fn decode(&mut self, link: &mut Link, bytes: &[u8], arrival_s: f64) {
        let mut frames = std::mem::take(&mut self.frames);
        frames.clear();
        link.decoder.push(bytes, |f| frames.push(f));
        let d = link.decoder.stats;
        self.add_decoder_stats(&d);
        for f in &frames {
            self.on_frame(f, arrival_s);
        }
        self.frames = frames;
    }

    fn on_frame(&mut self, f: &RawFrame, arrival_s: f64) {
        match DeviceMessage::from_frame(f) {
            Ok(DeviceMessage::Sample(s)) => self.on_sample(&s, arrival_s),
            Ok(DeviceMessage::Event { code, value }) => {
                let message = match code {
                    crate::protocol::daq::event::OVERFLOW => {
                        format!("the DAQ box dropped {value} samples (its queue overflowed)")
                    }
                    crate::protocol::daq::event::LED_BUTTON => {
                        "LED button pressed on the box".to_string()
                    }
                    other => format!("DAQ event {other} ({value})"),
                };
                self.emit(DaqEvent::Warning {
                    at_s: arrival_s,
                    message,
                });
            }
            // Late replies (e.g. the ACK of an LED command) are expected.
            Ok(DeviceMessage::Ack { .. }) | Ok(DeviceMessage::Ident(_)) => {}
            Err(_) => self.stats.bad_messages += 1,
        }
    }

    fn on_sample(&mut self, s: &crate::protocol::daq::Sample, arrival_s: f64) {
        if let Some(last) = self.last_seq {
            let gap = s.seq.wrapping_sub(last.wrapping_add(1));
            if s.seq == last || (gap as i32) < 0 && gap as i32 > -1000 {
                // A repeat or a stray late copy: already have it.
                self.stats.duplicate_frames += 1;
                return;
            }
        }
        self.last_seq = Some(s.seq);
        let mut device_s = self.unwrap.unwrap(s.t_us as u64) as f64 * 1e-6;
        let v = self.checks.push(&Observation {
            seq: s.seq,
            device_s,
            arrival_s,
            encoder: s.encoder,
            force: s.force,
        });
        // Losses only as far as the device time confirms them.
        if std::mem::take(&mut self.after_outage) {
            self.stats.missing_in_outages += v.missing;
        } else {
            self.stats.missing_frames += v.missing;
        }
        for e in &v.events {
            match *e {
                StepEvent::DeviceReset => {
                    self.device_reset();
                    device_s = self.unwrap.unwrap(s.t_us as u64) as f64 * 1e-6;
                    self.checks.rebase_last(device_s);
                }
                StepEvent::TimestampJump { by_s } => {
                    self.stats.timestamp_jumps += 1;
                    self.warn(
                        arrival_s,
                        "timestamp",
                        format!(
                            "the DAQ box's clock jumped {by_s:+.3} s at frame {}: a new clock segment starts (no fit spans the jump)",
                            s.seq
                        ),
                    );
                }
                StepEvent::Resumed { glitch_samples, .. } => {
                    self.stats.timestamp_jumps += 1;
                    self.stats.flagged_samples += glitch_samples;
                    self.warn(
                        arrival_s,
                        "timestamp-back",
                        format!(
                            "the DAQ box's clock came back to its timeline at frame {} after {glitch_samples} sample(s) off it: those are flagged",
                            s.seq
                        ),
                    );
                }
                StepEvent::SequenceJump { by } => self.warn(
                    arrival_s,
                    "sequence",
                    format!(
                        "the frame number jumped by {by} at frame {}, more than the device time allows: not counted as missing, sample flagged",
                        s.seq
                    ),
                ),
                StepEvent::EncoderJump { by_counts } => self.warn(
                    arrival_s,
                    "encoder",
                    format!(
                        "the encoder jumped {by_counts} counts at frame {}, faster than the tow line can move: sample flagged",
                        s.seq
                    ),
                ),
                StepEvent::EncoderStepBridged { by_counts } => self.warn(
                    arrival_s,
                    "encoder",
                    format!(
                        "the encoder stayed {by_counts} counts off after a jump: the jump is bridged in the derived line length"
                    ),
                ),
            }
        }
        if v.flags & reason::ADC != 0 {
            self.warn(
                arrival_s,
                "adc",
                format!(
                    "force counts {:?} at frame {} are outside the {}-bit ADC's range: sample flagged",
                    s.force,
                    s.seq,
                    self.checks.limits().adc_bits
                ),
            );
        }
        if v.flags != 0 {
            self.stats.flagged_samples += 1;
        }
        self.use_segment(v.segment, s.seq, device_s);
        self.fit_last = Some((s.seq, device_s));
        self.fit.add(device_s, arrival_s);
        let t_s = self.fit.to_session(device_s).unwrap_or(arrival_s);
        self.fit.note_delay(arrival_s - t_s);
        self.stats.frames += 1;
        let (line_m, force_n) = self.units.convert(s.encoder, &s.force);
        self.emit(DaqEvent::Sample(DaqSample {
            seq: s.seq,
            device_s,
            arrival_s,
            t_s,
            encoder: s.encoder,
            force_counts: s.force,
            led: s.led(),
            n_analog: s.n_analog,
            analog: s.analog,
            line_m,
            force_n,
            flags: v.flags,
        }));
    }

    /// Switches the online fit to the checks' clock segment: a new one
    /// starts from the old one's drift, anchored where the old clock and the
    /// frame count put this sample; the segment before a glitch resumes.
    fn use_segment(&mut self, segment: u32, seq: u32, device_s: f64) {
        if segment == self.fit_segment {
            return;
        }
        let anchor = self.fit_last.and_then(|(last_seq, last_device_s)| {
            let frames = f64::from(seq.wrapping_sub(last_seq) as i32).clamp(1.0, 1e6);
            let drift = self.fit.measured_drift_ppm().unwrap_or(0.0);
            let t = self.fit.to_session(last_device_s)?;
            Some(t + frames * self.checks.limits().period_s * (1.0 + drift * 1e-6))
        });
        let old = std::mem::take(&mut self.fit);
        let old_segment = self.fit_segment;
        self.fit_segment = segment;
        if let Some((id, fit)) = self.resumable.take() {
            if id == segment {
                self.fit = fit;
                if let Some(r) = old.report() {
                    self.push_fit_report(r);
                }
                return;
            }
            if let Some(r) = fit.report() {
                self.push_fit_report(r);
            }
        }
        let drift = old.measured_drift_ppm().unwrap_or(0.0);
        self.fit = match anchor {
            Some(t) => ClockFit::anchored(drift, device_s, t),
            None => ClockFit::with_prior_drift_ppm(drift),
        };
        if old.packets() > 0 {
            self.resumable = Some((old_segment, old));
        }
    }

    /// Fit reports kept: a device whose every timestamp is garbage must not
    /// grow them without bound.
    fn push_fit_report(&mut self, r: ClockFitReport) {
        if self.stats.clock_fits.len() < MAX_FIT_REPORTS {
            self.stats.clock_fits.push(r);
        }
    }

    /// A warning, at most one per kind per [`WARN_EVERY_S`], with the count
    /// of the ones held back.
    fn warn(&mut self, at_s: f64, kind: &'static str, message: String) {
        if let Some(held) = self.warned.allow(kind, at_s) {
            let message = if held > 0 {
                format!("{message} (and {held} more since the last such warning)")
            } else {
                message
            };
            self.emit(DaqEvent::Warning { at_s, message });
        }
    }

    /// The box restarted: its clock and sequence begin again.
    fn device_reset(&mut self) {
        self.stats.device_resets += 1;
        if let Some(r) = self.fit.report() {
            self.push_fit_report(r);
        }
        if let Some((_, f)) = self.resumable.take()
            && let Some(r) = f.report()
        {
            self.push_fit_report(r);
        }
        self.fit = ClockFit::new();
        self.fit_segment = u32::MAX;
        self.fit_last = None;
        self.unwrap = Unwrapper::new(32);
    }

    fn finish(&mut self) -> DaqReaderStats {
        if let Some((_, f)) = self.resumable.take()
            && let Some(r) = f.report()
        {
            self.push_fit_report(r);
        }
        if let Some(r) = self.fit.report() {
            self.stats.clock_fits.push(r);
        }
        std::mem::take(&mut self.stats)
    }
}

/// The DAQ box on the shared serial-reader skeleton.
impl SerialDevice for ReaderLoop {
    type Link = Link;
    type Control = DaqControl;
    type Stats = DaqReaderStats;

    fn port(link: &mut Link) -> &mut dyn serialport::SerialPort {
        link.port.as_mut()
    }

    fn on_control(&mut self, c: DaqControl, link: &mut Option<Link>) -> Option<DaqReaderStats> {
        match c {
            DaqControl::Stop => return Some(self.stop(link.take())),
            DaqControl::Led(on) => {
                self.led = on;
                if let Some(l) = link.as_mut() {
                    let _ = l.send(Command::SetLed { on });
                }
            }
            DaqControl::Units(u) => self.units = *u,
            DaqControl::Snapshot(reply) => {
                let mut snap = self.stats.clone();
                if let Some(r) = self.fit.report() {
                    snap.clock_fits.push(r);
                }
                let _ = reply.send(snap);
            }
        }
        None
    }

    fn stop(&mut self, link: Option<Link>) -> DaqReaderStats {
        if let Some(mut l) = link {
            let _ = l.send(Command::Stop);
            if l.send(Command::SetLed { on: false }).is_ok() {
                // Drain what was in flight so it is recorded too.
                let end = Instant::now() + Duration::from_millis(60);
                let mut buf = [0u8; 4096];
                while Instant::now() < end {
                    if let Ok(n) = l.port.read(&mut buf) {
                        let arrival = self.clock.now_s();
                        self.decode(&mut l, &buf[..n], arrival);
                    }
                }
            }
        }
        self.finish()
    }

    fn on_bytes(&mut self, link: &mut Link, bytes: &[u8], arrival_s: f64) {
        self.decode(link, bytes, arrival_s);
    }

    fn on_stall(&mut self, _link: &mut Link) {
        self.emit(DaqEvent::Warning {
            at_s: self.clock.now_s(),
            message: format!(
                "no data from the DAQ box for {:.1} s",
                self.cfg.stall_timeout_s
            ),
        });
    }

    fn hung_up_reason(&self) -> &'static str {
        "the port hung up (cable pulled or device gone)"
    }

    fn on_link_lost(&mut self, link: Link) {
        let d = link.decoder.stats;
        self.base_decoder.crc_errors += d.crc_errors;
        self.base_decoder.bad_headers += d.bad_headers;
        self.base_decoder.bytes_discarded += d.bytes_discarded;
        self.after_outage = true;
    }

    fn on_disconnected(&mut self, at_s: f64, reason: String) {
        self.emit(DaqEvent::Disconnected { at_s, reason });
    }

    fn reopen(&mut self) -> Option<Link> {
        let mut l = Link::open(&self.cfg).ok()?;
        l.handshake(&self.cfg).ok()?;
        if self.led {
            let _ = l.send(Command::SetLed { on: true });
        }
        Some(l)
    }

    fn on_reconnected(&mut self, at_s: f64) {
        self.emit(DaqEvent::Reconnected { at_s });
    }

    fn stalls(&mut self) -> &mut u64 {
        &mut self.stats.stalls
    }

    fn outages(&mut self) -> &mut Vec<Outage> {
        &mut self.stats.disconnects
    }
}

/// Clock fit reports a reader keeps.
const MAX_FIT_REPORTS: usize = 100;
/// A warning of one kind at most this often.
pub const WARN_EVERY_S: f64 = 1.0;

#[derive(Debug, Default)]
struct WarnLimiter {
    last: std::collections::BTreeMap<&'static str, (f64, u64)>,
}

impl WarnLimiter {
    /// `Some(held back)` if a warning of `kind` may go out now.
    fn allow(&mut self, kind: &'static str, at_s: f64) -> Option<u64> {
        match self.last.get_mut(kind) {
            Some((t, held)) if at_s - *t < WARN_EVERY_S => {
                *held += 1;
                None
            }
            Some((t, held)) => {
                *t = at_s;
                Some(std::mem::take(held))
            }
            None => {
                self.last.insert(kind, (at_s, 0));
                Some(0)
            }
        }
    }
}
