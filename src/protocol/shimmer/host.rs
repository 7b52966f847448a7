//! Host side: the commands the host sends, the resynchronising decoder of what
//! the device answers and streams, and the placing of 24-bit packet timestamps on
//! an unwrapped tick line.

// The opcodes, timing helpers and sibling codec parts.
use super::*;

use std::collections::VecDeque;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostCommand {
    Inquiry,
    GetSamplingRate,
    SetSamplingRate {
        ticks: u16,
    },
    StartStreaming,
    StopStreaming,
    /// Only the low 24 bits are sent (3 bytes LE).
    SetSensors {
        bits: u32,
    },
    GetFirmwareVersion,
    GetStatus,
    EnableStatusAck(bool),
    Dummy,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ResponseKind {
    Inquiry,
    SamplingRate,
    FirmwareVersion,
    Status,
}

impl HostCommand {
    pub fn set_sampling_rate_hz(rate_hz: f64) -> Self {
        HostCommand::SetSamplingRate {
            ticks: sampling_ticks(rate_hz),
        }
    }

    pub fn opcode(&self) -> u8 {
        match self {
            HostCommand::Inquiry => INQUIRY_COMMAND,
            HostCommand::GetSamplingRate => GET_SAMPLING_RATE_COMMAND,
            HostCommand::SetSamplingRate { .. } => SET_SAMPLING_RATE_COMMAND,
            HostCommand::StartStreaming => START_STREAMING_COMMAND,
            HostCommand::StopStreaming => STOP_STREAMING_COMMAND,
            HostCommand::SetSensors { .. } => SET_SENSORS_COMMAND,
            HostCommand::GetFirmwareVersion => GET_FW_VERSION_COMMAND,
            HostCommand::GetStatus => GET_STATUS_COMMAND,
            HostCommand::EnableStatusAck(_) => ENABLE_STATUS_ACK_COMMAND,
            HostCommand::Dummy => DUMMY_COMMAND,
        }
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut out = vec![self.opcode()];
        match *self {
            HostCommand::SetSamplingRate { ticks } => out.extend_from_slice(&ticks.to_le_bytes()),
            HostCommand::SetSensors { bits } => out.extend_from_slice(&bits.to_le_bytes()[..3]),
            HostCommand::EnableStatusAck(on) => out.push(u8::from(on)),
            _ => {}
        }
        out
    }

    fn response(&self) -> Option<ResponseKind> {
        match self {
            HostCommand::Inquiry => Some(ResponseKind::Inquiry),
            HostCommand::GetSamplingRate => Some(ResponseKind::SamplingRate),
            HostCommand::GetFirmwareVersion => Some(ResponseKind::FirmwareVersion),
            HostCommand::GetStatus => Some(ResponseKind::Status),
            _ => None,
        }
    }

    /// Argument bytes that follow the opcode, or `None` for an unknown opcode.
    pub(super) fn arg_len(opcode: u8) -> Option<usize> {
        match opcode {
            INQUIRY_COMMAND
            | GET_SAMPLING_RATE_COMMAND
            | START_STREAMING_COMMAND
            | STOP_STREAMING_COMMAND
            | GET_FW_VERSION_COMMAND
            | GET_STATUS_COMMAND
            | DUMMY_COMMAND => Some(0),
            SET_SAMPLING_RATE_COMMAND => Some(2),
            SET_SENSORS_COMMAND => Some(3),
            ENABLE_STATUS_ACK_COMMAND => Some(1),
            _ => None,
        }
    }

    /// `bytes` = opcode + exactly `arg_len` argument bytes.
    pub(super) fn from_bytes(bytes: &[u8]) -> Option<Self> {
        let (&op, args) = bytes.split_first()?;
        Some(match (op, args) {
            (INQUIRY_COMMAND, []) => HostCommand::Inquiry,
            (GET_SAMPLING_RATE_COMMAND, []) => HostCommand::GetSamplingRate,
            (SET_SAMPLING_RATE_COMMAND, &[lo, hi]) => HostCommand::SetSamplingRate {
                ticks: u16::from_le_bytes([lo, hi]),
            },
            (START_STREAMING_COMMAND, []) => HostCommand::StartStreaming,
            (STOP_STREAMING_COMMAND, []) => HostCommand::StopStreaming,
            (SET_SENSORS_COMMAND, &[b0, b1, b2]) => HostCommand::SetSensors {
                bits: u32::from_le_bytes([b0, b1, b2, 0]),
            },
            (GET_FW_VERSION_COMMAND, []) => HostCommand::GetFirmwareVersion,
            (GET_STATUS_COMMAND, []) => HostCommand::GetStatus,
            (ENABLE_STATUS_ACK_COMMAND, &[on]) => HostCommand::EnableStatusAck(on != 0),
            (DUMMY_COMMAND, []) => HostCommand::Dummy,
            _ => return None,
        })
    }
}

// ---------------------------------------------------------------------------
// Host-side decoder
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq)]
pub struct InquiryInfo {
    pub sampling_ticks: u16,
    pub rate_hz: f64,
    /// Firmware config setup bytes 0..3 (ranges: see [`InquiryInfo::sensor_ranges`]).
    pub config_bytes: [u8; 4],
    /// Channels in data-packet order.
    pub channels: Vec<ChannelId>,
    pub buffer_size: u8,
}

impl InquiryInfo {
    /// Sensor ranges from the config bytes, bit positions as the firmware's
    /// `SendResponse`: WR accel range = byte0 bits 3:2, gyro range = byte2 bits 1:0,
    /// LSM303DLHC mag gain = byte2 bits 7:5.
    pub fn sensor_ranges(&self) -> SensorRanges {
        SensorRanges::from_config_bytes(&self.config_bytes)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FirmwareVersion {
    /// Firmware identifier (1 BtStream, 2 SDLog, 3 LogAndStream; see [`fw_type`]),
    /// called hw type in the brief.
    pub hw_type: u16,
    pub major: u16,
    pub minor: u8,
    pub release: u8,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataPacket {
    /// Raw 24-bit RTC timestamp (wraps every 512 s; see [`TimestampUnwrapper`]).
    pub timestamp_ticks: u32,
    /// Raw values in inquiry channel order.
    pub raw: Vec<i32>,
}

impl DataPacket {
    pub fn value(&self, channels: &[ChannelId], id: ChannelId) -> Option<i32> {
        let i = channels.iter().position(|&c| c == id)?;
        self.raw.get(i).copied()
    }

    /// Three channels as f64 in the given order (e.g. X,Y,Z whatever the wire order).
    pub fn triplet(&self, channels: &[ChannelId], ids: [ChannelId; 3]) -> Option<[f64; 3]> {
        let mut out = [0.0; 3];
        for (o, id) in out.iter_mut().zip(ids) {
            *o = f64::from(self.value(channels, id)?);
        }
        Some(out)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum HostEvent {
    /// ACK, with the pending command it completed (`None`: nothing was pending).
    Ack(Option<HostCommand>),
    Nack(Option<HostCommand>),
    Inquiry(InquiryInfo),
    SamplingRate(u16),
    FirmwareVersion(FirmwareVersion),
    /// Status in reply to [`HostCommand::GetStatus`].
    Status(u8),
    /// Status pushed by the device without a pending `GetStatus` (e.g. dock events).
    InStreamStatus(u8),
    Data(DataPacket),
}

/// Error and traffic counters of [`HostDecoder`]. Every skipped byte is counted in
/// `skipped_bytes` and in exactly one reason counter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    pub bytes_in: u64,
    pub data_packets: u64,
    pub skipped_bytes: u64,
    /// Bytes that could not start any expected frame.
    pub unexpected_bytes: u64,
    /// Data-packet candidates rejected by the timestamp or framing check.
    pub implausible_packets: u64,
    /// Response candidates rejected: unknown or repeated channel ids, zero ticks.
    pub invalid_responses: u64,
    /// Unknown channel ids seen in rejected inquiry candidates.
    pub unknown_channel_ids: u64,
    /// Partial frames discarded by [`HostDecoder::flush`].
    pub truncated_responses: u64,
    /// Timestamp jumps accepted because the next packet confirmed them.
    pub timestamp_discontinuities: u64,
    pub unsolicited_acks: u64,
    pub nacks: u64,
    /// Responses that arrived for a command whose ACK was never seen.
    pub missing_acks: u64,
    /// Pending commands dropped because a later one was answered first, or the
    /// queue overflowed.
    pub abandoned_commands: u64,
}

impl DecoderStats {
    /// Sum of the error counters (not traffic, not confirmed discontinuities).
    pub fn errors(&self) -> u64 {
        self.unexpected_bytes
            + self.implausible_packets
            + self.invalid_responses
            + self.truncated_responses
            + self.unsolicited_acks
            + self.nacks
            + self.missing_acks
            + self.abandoned_commands
    }
}

/// Packets may be lost (device buffer overflow): a step of up to this many sampling
/// periods still counts as plausible.
const MAX_STEP_PERIODS: u32 = 32;
/// Bound on commands awaiting an answer; beyond it the oldest is abandoned.
const MAX_PENDING: usize = 64;

#[derive(Debug, Clone)]
struct Layout {
    channels: Vec<ChannelId>,
    encodings: Vec<ChannelEncoding>,
    packet_len: usize,
}

impl Layout {
    fn new(channels: Vec<ChannelId>, wire: WireFormat) -> Self {
        let encodings: Vec<_> = channels.iter().map(|c| c.encoding(wire)).collect();
        let packet_len = 4 + encodings.iter().map(|e| e.size_bytes).sum::<usize>();
        Layout {
            channels,
            encodings,
            packet_len,
        }
    }

    /// `bytes` is a whole packet (`packet_len` bytes).
    fn decode(&self, bytes: &[u8]) -> DataPacket {
        let mut raw = Vec::with_capacity(self.encodings.len());
        let mut at = 4;
        for enc in &self.encodings {
            raw.push(enc.decode(&bytes[at..at + enc.size_bytes]));
            at += enc.size_bytes;
        }
        DataPacket {
            timestamp_ticks: u24_le(&bytes[1..4]),
            raw,
        }
    }
}

/// Bytes that can begin a device→host frame.
fn is_frame_start(b: u8) -> bool {
    matches!(
        b,
        DATA_PACKET
            | ACK_COMMAND_PROCESSED
            | NACK_COMMAND_PROCESSED
            | INSTREAM_CMD_RESPONSE
            | INQUIRY_RESPONSE
            | SAMPLING_RATE_RESPONSE
            | FW_VERSION_RESPONSE
    )
}

fn u24_le(b: &[u8]) -> u32 {
    u32::from(b[0]) | (u32::from(b[1]) << 8) | (u32::from(b[2]) << 16)
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    cmd: HostCommand,
    acked: bool,
}

enum Step {
    Continue,
    NeedMore,
}

/// Streaming decoder of device→host bytes.
///
/// Tell it each command sent ([`HostDecoder::expect`]), feed it chunks of any size
/// ([`HostDecoder::push`]). It never panics; bytes it cannot place are skipped one at
/// a time and counted, so it resynchronises on the next frame start that validates.
/// Data packets need a channel layout (from the last inquiry) and are checked against
/// the previous packet's timestamp: a candidate whose step is not ≈ k sampling periods
/// is rejected unless the packet right after it confirms the new timeline. A packet
/// is also only accepted once the byte after it is seen to start a frame, so each data
/// packet is released by the next byte (in a stream, the next packet or the stop ACK)
/// or by [`HostDecoder::flush`].
///
/// With the firmware's default status ACK an unsolicited status arrives as
/// `FF 8A 71 xx`, whose `FF` can complete the wrong pending command: send
/// `EnableStatusAck(false)` first, as pyshimmer does.
#[derive(Debug, Clone)]
pub struct HostDecoder {
    buf: Vec<u8>,
    pos: usize,
    pending: VecDeque<Pending>,
    layout: Option<Layout>,
    sampling_ticks: u16,
    last_timestamp: Option<u32>,
    wire: WireFormat,
    stats: DecoderStats,
}

impl Default for HostDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl HostDecoder {
    pub fn new() -> Self {
        Self::with_wire_format(WireFormat::default())
    }

    pub fn with_wire_format(wire: WireFormat) -> Self {
        HostDecoder {
            buf: Vec::new(),
            pos: 0,
            pending: VecDeque::new(),
            layout: None,
            sampling_ticks: 0,
            last_timestamp: None,
            wire,
            stats: DecoderStats::default(),
        }
    }

    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Channel layout data packets are decoded with (`None` before an inquiry, or
    /// after `SetSensors` was acknowledged).
    pub fn channels(&self) -> Option<&[ChannelId]> {
        self.layout.as_ref().map(|l| l.channels.as_slice())
    }

    pub fn sampling_ticks(&self) -> u16 {
        self.sampling_ticks
    }

    /// Use a known layout without an inquiry (e.g. replaying a recording).
    pub fn set_stream_layout(&mut self, channels: Vec<ChannelId>, sampling_ticks: u16) {
        self.layout = Some(Layout::new(channels, self.wire));
        self.sampling_ticks = sampling_ticks;
        self.last_timestamp = None;
    }

    /// Register a command just sent; its ACK and response are matched in order.
    pub fn expect(&mut self, cmd: &HostCommand) {
        if self.pending.len() >= MAX_PENDING {
            self.pending.pop_front();
            self.stats.abandoned_commands += 1;
        }
        self.pending.push_back(Pending {
            cmd: *cmd,
            acked: false,
        });
    }

    /// Commands still awaiting an ACK or a response.
    pub fn pending(&self) -> impl Iterator<Item = &HostCommand> {
        self.pending.iter().map(|p| &p.cmd)
    }

    /// Forget pending commands (e.g. after a timeout), keeping layout and stats.
    pub fn clear_pending(&mut self) {
        self.stats.abandoned_commands += self.pending.len() as u64;
        self.pending.clear();
    }

    /// Feed received bytes (any chunking). A data packet is returned once the byte
    /// after it has arrived; call [`HostDecoder::flush`] at the end of input.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<HostEvent> {
        self.stats.bytes_in += bytes.len() as u64;
        self.buf.extend_from_slice(bytes);
        let mut events = Vec::new();
        while let Step::Continue = self.step(&mut events, false) {}
        self.compact();
        events
    }

    /// End of input (or a long silence): decide what is still buffered. Frames that
    /// are incomplete are discarded and counted as truncated.
    pub fn flush(&mut self) -> Vec<HostEvent> {
        let mut events = Vec::new();
        loop {
            match self.step(&mut events, true) {
                Step::Continue => {}
                Step::NeedMore if self.pos < self.buf.len() => {
                    self.stats.truncated_responses += 1;
                    self.skip(1);
                }
                Step::NeedMore => break,
            }
        }
        self.compact();
        events
    }

    fn compact(&mut self) {
        self.buf.drain(..self.pos.min(self.buf.len()));
        self.pos = 0;
    }

    fn skip(&mut self, n: usize) {
        self.pos += n;
        self.stats.skipped_bytes += n as u64;
    }

    fn has_pending_response(&self, kind: ResponseKind) -> bool {
        self.pending.iter().any(|p| p.cmd.response() == Some(kind))
    }

    /// Complete the first pending command awaiting `kind`; earlier pending commands
    /// cannot be answered any more (the device answers in order) and are dropped.
    fn take_pending(&mut self, kind: ResponseKind) -> bool {
        let Some(idx) = self
            .pending
            .iter()
            .position(|p| p.cmd.response() == Some(kind))
        else {
            return false;
        };
        for _ in 0..idx {
            self.pending.pop_front();
            self.stats.abandoned_commands += 1;
        }
        if let Some(p) = self.pending.pop_front()
            && !p.acked
        {
            self.stats.missing_acks += 1;
        }
        true
    }

    fn step(&mut self, events: &mut Vec<HostEvent>, at_end: bool) -> Step {
        let Some(&first) = self.buf.get(self.pos) else {
            return Step::NeedMore;
        };
        match first {
            ACK_COMMAND_PROCESSED => {
                self.pos += 1;
                self.on_ack(events);
                Step::Continue
            }
            NACK_COMMAND_PROCESSED => {
                self.pos += 1;
                self.stats.nacks += 1;
                let cmd = self
                    .pending
                    .iter()
                    .position(|p| !p.acked)
                    .and_then(|i| self.pending.remove(i))
                    .map(|p| p.cmd);
                events.push(HostEvent::Nack(cmd));
                Step::Continue
            }
            DATA_PACKET if self.layout.is_some() => self.try_data(events, at_end),
            INSTREAM_CMD_RESPONSE => self.try_instream(events),
            INQUIRY_RESPONSE if self.has_pending_response(ResponseKind::Inquiry) => {
                self.try_inquiry(events)
            }
            SAMPLING_RATE_RESPONSE if self.has_pending_response(ResponseKind::SamplingRate) => {
                self.try_sampling_rate(events)
            }
            FW_VERSION_RESPONSE if self.has_pending_response(ResponseKind::FirmwareVersion) => {
                self.try_firmware_version(events)
            }
            _ => {
                self.stats.unexpected_bytes += 1;
                self.skip(1);
                Step::Continue
            }
        }
    }

    fn on_ack(&mut self, events: &mut Vec<HostEvent>) {
        let Some(i) = self.pending.iter().position(|p| !p.acked) else {
            self.stats.unsolicited_acks += 1;
            events.push(HostEvent::Ack(None));
            return;
        };
        let cmd = self.pending[i].cmd;
        if cmd.response().is_some() {
            self.pending[i].acked = true;
        } else {
            self.pending.remove(i);
        }
        match cmd {
            // A new stream starts a new timeline.
            HostCommand::StartStreaming => self.last_timestamp = None,
            HostCommand::SetSamplingRate { ticks } if ticks != 0 => {
                self.sampling_ticks = ticks;
                self.last_timestamp = None;
            }
            // The channel list changes: packets can't be decoded until the next inquiry.
            HostCommand::SetSensors { .. } => self.layout = None,
            _ => {}
        }
        events.push(HostEvent::Ack(Some(cmd)));
    }

    /// Is `delta` (mod 2^24) ≈ k sampling periods, 1 ≤ k ≤ MAX_STEP_PERIODS?
    fn plausible_step(&self, delta: u32) -> bool {
        let period = u32::from(self.sampling_ticks);
        if period == 0 {
            return true; // rate unknown: nothing to check against
        }
        let tolerance = (period / 4).max(2);
        let k = (delta + period / 2) / period;
        (1..=MAX_STEP_PERIODS).contains(&k) && delta.abs_diff(k * period) <= tolerance
    }

    fn try_data(&mut self, events: &mut Vec<HostEvent>, at_end: bool) -> Step {
        let Some(layout) = self.layout.as_ref() else {
            return Step::NeedMore;
        };
        let len = layout.packet_len;
        let avail = &self.buf[self.pos..];
        if avail.len() < len {
            return Step::NeedMore;
        }
        let ts = u24_le(&avail[1..4]);
        let plausible = match self.last_timestamp {
            None => true,
            Some(prev) => self.plausible_step(ts.wrapping_sub(prev) & TIMESTAMP_MASK),
        };
        let accept = if plausible {
            // Framing check: a byte lost or added inside this packet shows as a next
            // byte that starts no frame. Costs one packet of latency.
            match avail.get(len) {
                None if at_end => true,
                None => return Step::NeedMore,
                Some(&b) => is_frame_start(b),
            }
        } else {
            // Either a false start after corruption or a real jump (lost packets):
            // a real jump is followed by a packet one period later.
            match avail.get(len) {
                None if at_end => false,
                None => return Step::NeedMore,
                Some(&b) if b != DATA_PACKET => false,
                Some(_) if avail.len() < 2 * len && at_end => false,
                Some(_) if avail.len() < 2 * len => return Step::NeedMore,
                Some(_) => {
                    let next_ts = u24_le(&avail[len + 1..len + 4]);
                    let confirmed = self.plausible_step(next_ts.wrapping_sub(ts) & TIMESTAMP_MASK);
                    if confirmed {
                        self.stats.timestamp_discontinuities += 1;
                    }
                    confirmed
                }
            }
        };
        if !accept {
            self.stats.implausible_packets += 1;
            self.skip(1);
            return Step::Continue;
        }
        let packet = layout.decode(&avail[..len]);
        self.pos += len;
        self.last_timestamp = Some(ts);
        self.stats.data_packets += 1;
        events.push(HostEvent::Data(packet));
        Step::Continue
    }

    fn try_instream(&mut self, events: &mut Vec<HostEvent>) -> Step {
        let avail = &self.buf[self.pos..];
        match avail.get(1) {
            None => return Step::NeedMore,
            Some(&STATUS_RESPONSE) => {}
            Some(_) => {
                // Other in-stream responses (directory, battery) have lengths we don't model.
                self.stats.unexpected_bytes += 1;
                self.skip(1);
                return Step::Continue;
            }
        }
        let Some(&status) = avail.get(2) else {
            return Step::NeedMore;
        };
        self.pos += 3;
        if self.take_pending(ResponseKind::Status) {
            events.push(HostEvent::Status(status));
        } else {
            events.push(HostEvent::InStreamStatus(status));
        }
        Step::Continue
    }

    fn try_inquiry(&mut self, events: &mut Vec<HostEvent>) -> Step {
        // 02, ticks u16 LE, 4 config bytes, n_channels, buffer size, n channel ids
        const HEADER: usize = 9;
        let avail = &self.buf[self.pos..];
        if avail.len() < HEADER {
            return Step::NeedMore;
        }
        let n = usize::from(avail[7]);
        if avail.len() < HEADER + n {
            return Step::NeedMore;
        }
        let ticks = u16::from_le_bytes([avail[1], avail[2]]);
        let config_bytes = [avail[3], avail[4], avail[5], avail[6]];
        let buffer_size = avail[8];
        let mut channels = Vec::with_capacity(n);
        let mut unknown = 0u64;
        let mut repeated = false;
        for &id in &avail[HEADER..HEADER + n] {
            match ChannelId::from_u8(id) {
                Some(c) if channels.contains(&c) => repeated = true,
                Some(c) => channels.push(c),
                None => unknown += 1,
            }
        }
        if unknown > 0 || repeated || ticks == 0 {
            self.stats.unknown_channel_ids += unknown;
            self.stats.invalid_responses += 1;
            self.skip(1);
            return Step::Continue;
        }
        self.pos += HEADER + n;
        self.take_pending(ResponseKind::Inquiry);
        let changed = self.layout.as_ref().map(|l| &l.channels) != Some(&channels)
            || self.sampling_ticks != ticks;
        if changed {
            self.layout = Some(Layout::new(channels.clone(), self.wire));
            self.sampling_ticks = ticks;
            self.last_timestamp = None;
        }
        events.push(HostEvent::Inquiry(InquiryInfo {
            sampling_ticks: ticks,
            rate_hz: sampling_rate_hz(ticks),
            config_bytes,
            channels,
            buffer_size,
        }));
        Step::Continue
    }

    fn try_sampling_rate(&mut self, events: &mut Vec<HostEvent>) -> Step {
        let avail = &self.buf[self.pos..];
        if avail.len() < 3 {
            return Step::NeedMore;
        }
        let ticks = u16::from_le_bytes([avail[1], avail[2]]);
        if ticks == 0 {
            self.stats.invalid_responses += 1;
            self.skip(1);
            return Step::Continue;
        }
        self.pos += 3;
        self.take_pending(ResponseKind::SamplingRate);
        if ticks != self.sampling_ticks {
            self.sampling_ticks = ticks;
            self.last_timestamp = None;
        }
        events.push(HostEvent::SamplingRate(ticks));
        Step::Continue
    }

    fn try_firmware_version(&mut self, events: &mut Vec<HostEvent>) -> Step {
        let avail = &self.buf[self.pos..];
        if avail.len() < 7 {
            return Step::NeedMore;
        }
        let version = FirmwareVersion {
            hw_type: u16::from_le_bytes([avail[1], avail[2]]),
            major: u16::from_le_bytes([avail[3], avail[4]]),
            minor: avail[5],
            release: avail[6],
        };
        self.pos += 7;
        self.take_pending(ResponseKind::FirmwareVersion);
        events.push(HostEvent::FirmwareVersion(version));
        Step::Continue
    }
}

// ---------------------------------------------------------------------------
// Timestamp unwrapping
// ---------------------------------------------------------------------------

/// Places a 24-bit timestamp on the unwrapped tick line: the value with
/// those low bits nearest to `reference` (the last packet kept, or after an
/// outage the host's estimate: the RTC kept running, so an outage longer
/// than the 512 s wrap still counts right). A step of less than half the
/// range (256 s) forward is an advance (across the rollover too); a larger
/// one is a step backwards. This is the one unwrapping rule: the IMU reader
/// calls it with its own reference (so a garbled timestamp is not followed
/// forward) and [`TimestampUnwrapper`] with the last value.
pub fn place_timestamp(raw: u32, reference: Option<u64>) -> u64 {
    let m = u64::from(TIMESTAMP_MODULUS);
    let raw = u64::from(raw) % m;
    let Some(r) = reference else {
        return raw;
    };
    let delta = (raw + m - r % m) % m;
    if delta < m / 2 {
        r + delta
    } else {
        r.saturating_sub(m - delta)
    }
}

/// Turns 24-bit packet timestamps into a monotonically non-decreasing u64 tick count
/// with [`place_timestamp`] relative to the previous timestamp. A step backwards
/// (jitter) is tracked but not output: the output holds until time passes the
/// previous maximum.
#[derive(Debug, Clone, Default)]
pub struct TimestampUnwrapper {
    /// Unwrapped value of the last timestamp; may step back with jitter.
    current: Option<u64>,
    max_out: u64,
}

impl TimestampUnwrapper {
    pub fn new() -> Self {
        Self::default()
    }

    /// The first timestamp maps to itself; later ones count on from it.
    pub fn unwrap_ticks(&mut self, timestamp_ticks: u32) -> u64 {
        let current = place_timestamp(timestamp_ticks, self.current);
        self.current = Some(current);
        self.max_out = self.max_out.max(current);
        self.max_out
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }
}
