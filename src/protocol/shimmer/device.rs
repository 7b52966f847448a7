//! Device side (used by the simulator): decoding host commands, encoding
//! responses and data packets, and the device's configuration.

// The opcodes, timing helpers and sibling codec parts.
use super::*;

use thiserror::Error;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeviceDecoderStats {
    pub bytes_in: u64,
    pub commands: u64,
    /// Bytes that are no known opcode (skipped one by one).
    pub unknown_bytes: u64,
    /// Partial commands discarded by [`DeviceDecoder::flush`].
    pub truncated_commands: u64,
}

/// Host→device bytes to [`HostCommand`]s. Unknown opcodes are skipped and counted
/// (their arguments, if any, are then read as opcodes too: nothing better is possible).
#[derive(Debug, Clone, Default)]
pub struct DeviceDecoder {
    partial: Vec<u8>,
    stats: DeviceDecoderStats,
}

impl DeviceDecoder {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn stats(&self) -> &DeviceDecoderStats {
        &self.stats
    }

    pub fn push(&mut self, bytes: &[u8]) -> Vec<HostCommand> {
        self.stats.bytes_in += bytes.len() as u64;
        let mut out = Vec::new();
        for &b in bytes {
            let needed = match self.partial.first() {
                Some(&op) => HostCommand::arg_len(op),
                None => match HostCommand::arg_len(b) {
                    Some(n) => Some(n),
                    None => {
                        self.stats.unknown_bytes += 1;
                        continue;
                    }
                },
            };
            self.partial.push(b);
            if let Some(n) = needed
                && self.partial.len() == n + 1
            {
                if let Some(cmd) = HostCommand::from_bytes(&self.partial) {
                    self.stats.commands += 1;
                    out.push(cmd);
                }
                self.partial.clear();
            }
        }
        out
    }

    /// Discard a command whose arguments never arrived.
    pub fn flush(&mut self) {
        if !self.partial.is_empty() {
            self.stats.truncated_commands += 1;
            self.partial.clear();
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EncodeError {
    #[error("{values} values for {channels} channels")]
    LengthMismatch { values: usize, channels: usize },
    #[error("value {value} does not fit channel {channel:?}")]
    ValueOutOfRange { channel: ChannelId, value: i32 },
    #[error("{0} channels: an inquiry lists at most 255")]
    TooManyChannels(usize),
}

pub fn encode_ack() -> Vec<u8> {
    vec![ACK_COMMAND_PROCESSED]
}

pub fn encode_nack() -> Vec<u8> {
    vec![NACK_COMMAND_PROCESSED]
}

/// Inquiry response without the leading ACK (`rate_hz` is ignored: ticks are sent).
pub fn encode_inquiry_response(info: &InquiryInfo) -> Result<Vec<u8>, EncodeError> {
    let n = u8::try_from(info.channels.len())
        .map_err(|_| EncodeError::TooManyChannels(info.channels.len()))?;
    let mut out = vec![INQUIRY_RESPONSE];
    out.extend_from_slice(&info.sampling_ticks.to_le_bytes());
    out.extend_from_slice(&info.config_bytes);
    out.push(n);
    out.push(info.buffer_size);
    out.extend(info.channels.iter().map(|c| c.id()));
    Ok(out)
}

/// Sampling-rate response without the leading ACK.
pub fn encode_sampling_rate_response(ticks: u16) -> Vec<u8> {
    let [lo, hi] = ticks.to_le_bytes();
    vec![SAMPLING_RATE_RESPONSE, lo, hi]
}

/// Firmware-version response (`2F` + `<HHBB`) without the leading ACK.
pub fn encode_firmware_version_response(v: &FirmwareVersion) -> Vec<u8> {
    let mut out = vec![FW_VERSION_RESPONSE];
    out.extend_from_slice(&v.hw_type.to_le_bytes());
    out.extend_from_slice(&v.major.to_le_bytes());
    out.push(v.minor);
    out.push(v.release);
    out
}

/// Status response `8A 71 <status>` without the leading ACK.
pub fn encode_status_response(status: u8) -> Vec<u8> {
    vec![INSTREAM_CMD_RESPONSE, STATUS_RESPONSE, status]
}

/// Data packet with [`WireFormat::PYSHIMMER`] byte order.
pub fn encode_data_packet(
    timestamp_ticks: u32,
    raw_values: &[i32],
    channels: &[ChannelId],
) -> Result<Vec<u8>, EncodeError> {
    encode_data_packet_with(WireFormat::default(), timestamp_ticks, raw_values, channels)
}

/// Data packet: `00`, timestamp u24 LE (the low 24 bits of `timestamp_ticks`), values.
pub fn encode_data_packet_with(
    wire: WireFormat,
    timestamp_ticks: u32,
    raw_values: &[i32],
    channels: &[ChannelId],
) -> Result<Vec<u8>, EncodeError> {
    if raw_values.len() != channels.len() {
        return Err(EncodeError::LengthMismatch {
            values: raw_values.len(),
            channels: channels.len(),
        });
    }
    let mut out = vec![DATA_PACKET];
    out.extend_from_slice(&(timestamp_ticks & TIMESTAMP_MASK).to_le_bytes()[..3]);
    for (&channel, &value) in channels.iter().zip(raw_values) {
        if !channel.encoding(wire).encode(value, &mut out) {
            return Err(EncodeError::ValueOutOfRange { channel, value });
        }
    }
    Ok(out)
}

/// State of a simulated Shimmer3 as far as the protocol shows it.
/// Per received command call [`DeviceConfig::apply`], then send [`DeviceConfig::reply`].
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceConfig {
    pub sampling_ticks: u16,
    pub config_bytes: [u8; 4],
    pub sensors: u32,
    pub channels: Vec<ChannelId>,
    pub buffer_size: u8,
    pub firmware: FirmwareVersion,
    pub status: u8,
    /// Whether pushed status messages are preceded by an ACK (firmware default: yes).
    pub status_ack: bool,
    pub wire: WireFormat,
}

impl Default for DeviceConfig {
    /// 51.2 Hz (the firmware's default rate), LN accel + gyro + mag, mag gain 1.3 Ga,
    /// LogAndStream 0.15.4 (the first version pyshimmer disables the status ACK on).
    fn default() -> Self {
        let sensors = sensor_bits::ACCEL_LN | sensor_bits::GYRO | sensor_bits::MAG;
        let wire = WireFormat::default();
        let mut config_bytes = [0u8; 4];
        SensorRanges {
            accel_wr: AccelWrRange::G2,
            gyro: GyroRange::Dps250,
            mag: Some(MagGain::Ga1p3),
        }
        .write_config_bytes(&mut config_bytes);
        DeviceConfig {
            sampling_ticks: 640,
            config_bytes,
            sensors,
            channels: channels_for_sensors(sensors, wire),
            buffer_size: 1,
            firmware: FirmwareVersion {
                hw_type: fw_type::LOG_AND_STREAM,
                major: 0,
                minor: 15,
                release: 4,
            },
            status: status_bits::RTC_SET,
            status_ack: true,
            wire,
        }
    }
}

impl DeviceConfig {
    pub fn inquiry_info(&self) -> InquiryInfo {
        InquiryInfo {
            sampling_ticks: self.sampling_ticks,
            rate_hz: sampling_rate_hz(self.sampling_ticks),
            config_bytes: self.config_bytes,
            channels: self.channels.clone(),
            buffer_size: self.buffer_size,
        }
    }

    /// State change caused by a command (before its reply is sent).
    pub fn apply(&mut self, cmd: &HostCommand) {
        match *cmd {
            HostCommand::SetSamplingRate { ticks } => self.sampling_ticks = ticks,
            HostCommand::SetSensors { bits } => {
                self.sensors = bits & sensor_bits::ALL;
                self.channels = channels_for_sensors(self.sensors, self.wire);
            }
            HostCommand::StartStreaming => {
                self.status |= status_bits::SENSING | status_bits::STREAMING
            }
            HostCommand::StopStreaming => {
                self.status &= !(status_bits::SENSING | status_bits::STREAMING)
            }
            HostCommand::EnableStatusAck(on) => self.status_ack = on,
            _ => {}
        }
    }

    /// Bytes the device answers a command with: ACK, then the response if any.
    pub fn reply(&self, cmd: &HostCommand) -> Vec<u8> {
        let mut out = encode_ack();
        match cmd {
            HostCommand::Inquiry => match encode_inquiry_response(&self.inquiry_info()) {
                Ok(bytes) => out.extend(bytes),
                Err(_) => return encode_nack(),
            },
            HostCommand::GetSamplingRate => {
                out.extend(encode_sampling_rate_response(self.sampling_ticks))
            }
            HostCommand::GetFirmwareVersion => {
                out.extend(encode_firmware_version_response(&self.firmware))
            }
            HostCommand::GetStatus => out.extend(encode_status_response(self.status)),
            _ => {}
        }
        out
    }

    /// A status message pushed without a request (ACK first if `status_ack`).
    pub fn unsolicited_status(&self) -> Vec<u8> {
        let mut out = if self.status_ack {
            encode_ack()
        } else {
            Vec::new()
        };
        out.extend(encode_status_response(self.status));
        out
    }

    pub fn encode_data_packet(
        &self,
        timestamp_ticks: u32,
        raw_values: &[i32],
    ) -> Result<Vec<u8>, EncodeError> {
        encode_data_packet_with(self.wire, timestamp_ticks, raw_values, &self.channels)
    }
}
