//! Shimmer3 Bluetooth streaming protocol (LogAndStream / BtStream firmware).
//!
//! Pure codec, no I/O: bytes in, frames out. The parts, one concern each:
//! - `mod.rs`: opcodes, sensor/status bits and the tick clock (32768 Hz);
//! - `channels.rs`: channel ids and their wire encoding ([`WireFormat`]);
//! - `host.rs`: [`HostCommand`] encoding, the resynchronising [`HostDecoder`] and the
//!   one rule that unwraps 24-bit timestamps ([`place_timestamp`], [`TimestampUnwrapper`]);
//! - `device.rs` (for the simulator): [`DeviceDecoder`], the `encode_*` functions and
//!   [`DeviceConfig`];
//! - `calibration.rs`: the Shimmer kinematic calibration ([`Calibration`],
//!   [`DeviceCalibration`] with its text file format).
//!
//! Sources (see `hardware/shimmer/PROTOCOL-NOTES.md`): pyshimmer 1.0 (`bt_const.py`,
//! `bt_commands.py`, `bt_api.py`, `dev/channels.py`, `dev/calibration.py`);
//! ShimmerResearch LogAndStream firmware (`SendResponse`, channel set-up, sensor reads);
//! Shimmer Java/Android API default calibration matrices.
//!
//! Byte-order disagreement: pyshimmer decodes the LSM303DLHC magnetometer as i16 LE
//! with channels X,Y,Z; the Shimmer3 firmware reads it starting at `OUT_X_H_M`, so the
//! wire bytes are big-endian and the inquiry lists X,Z,Y (Shimmer's Java driver reads
//! it big-endian). [`WireFormat::PYSHIMMER`] (the default, matching pyshimmer and
//! the reference examples) and [`WireFormat::SHIMMER3_FIRMWARE`] select between them.

mod calibration;
mod channels;
mod device;
mod host;
#[cfg(test)]
mod tests;

pub use calibration::*;
pub use channels::*;
pub use device::*;
pub use host::*;

pub const ACK_COMMAND_PROCESSED: u8 = 0xFF;
pub const NACK_COMMAND_PROCESSED: u8 = 0xFE;
/// Prefix of "in-stream" responses, e.g. `8A 71 <status>`.
pub const INSTREAM_CMD_RESPONSE: u8 = 0x8A;
pub const DATA_PACKET: u8 = 0x00;

pub const INQUIRY_COMMAND: u8 = 0x01;
pub const INQUIRY_RESPONSE: u8 = 0x02;
pub const GET_SAMPLING_RATE_COMMAND: u8 = 0x03;
pub const SAMPLING_RATE_RESPONSE: u8 = 0x04;
pub const SET_SAMPLING_RATE_COMMAND: u8 = 0x05;
pub const START_STREAMING_COMMAND: u8 = 0x07;
pub const SET_SENSORS_COMMAND: u8 = 0x08;
pub const STOP_STREAMING_COMMAND: u8 = 0x20;
pub const GET_FW_VERSION_COMMAND: u8 = 0x2E;
pub const FW_VERSION_RESPONSE: u8 = 0x2F;
pub const GET_STATUS_COMMAND: u8 = 0x72;
/// Second byte of the status response `8A 71 <status>`.
pub const STATUS_RESPONSE: u8 = 0x71;
pub const ENABLE_STATUS_ACK_COMMAND: u8 = 0xA3;
pub const DUMMY_COMMAND: u8 = 0x96;

/// RTC ticks per second; data-packet timestamps and sampling periods use these.
pub const TICKS_PER_SECOND: u32 = 32_768;
/// Data-packet timestamps are the low 24 bits of the RTC: they wrap every 512 s.
pub const TIMESTAMP_MODULUS: u32 = 1 << 24;
const TIMESTAMP_MASK: u32 = TIMESTAMP_MODULUS - 1;

/// Sensor bitfield of `SET_SENSORS` (3 bytes, little-endian: byte 0 is bits 0..8).
/// Bit positions from pyshimmer `SensorBitAssignments`.
pub mod sensor_bits {
    pub const ACCEL_LN: u32 = 0x80;
    pub const GYRO: u32 = 0x40;
    pub const MAG: u32 = 0x20;
    pub const EXG1_24BIT: u32 = 0x10;
    pub const EXG2_24BIT: u32 = 0x08;
    pub const GSR: u32 = 0x04;
    pub const EXT_A7: u32 = 0x02;
    pub const EXT_A6: u32 = 0x01;
    pub const STRAIN: u32 = 0x80 << 8;
    pub const BATTERY: u32 = 0x20 << 8;
    pub const ACCEL_WR: u32 = 0x10 << 8;
    pub const EXT_A15: u32 = 0x08 << 8;
    pub const INT_A1: u32 = 0x04 << 8;
    pub const INT_A12: u32 = 0x02 << 8;
    pub const INT_A13: u32 = 0x01 << 8;
    pub const INT_A14: u32 = 0x80 << 16;
    pub const ACCEL_MPU: u32 = 0x40 << 16;
    pub const MAG_MPU: u32 = 0x20 << 16;
    pub const EXG1_16BIT: u32 = 0x10 << 16;
    pub const EXG2_16BIT: u32 = 0x08 << 16;
    pub const PRESSURE: u32 = 0x04 << 16;
    /// Every bit the 3-byte field can carry.
    pub const ALL: u32 = 0x00FF_FFFF;
}

/// Bits of the status byte (`8A 71 <status>`), from pyshimmer `GetStatusCommand`.
pub mod status_bits {
    pub const DOCKED: u8 = 1 << 0;
    pub const SENSING: u8 = 1 << 1;
    pub const RTC_SET: u8 = 1 << 2;
    pub const LOGGING: u8 = 1 << 3;
    pub const STREAMING: u8 = 1 << 4;
    pub const SD_PRESENT: u8 = 1 << 5;
    pub const SD_ERROR: u8 = 1 << 6;
    pub const RED_LED: u8 = 1 << 7;
}

/// Firmware identifiers in the firmware-version response (the brief's `hw_type`).
pub mod fw_type {
    pub const BT_STREAM: u16 = 1;
    pub const SD_LOG: u16 = 2;
    pub const LOG_AND_STREAM: u16 = 3;
}

/// Round(32768 / rate), as pyshimmer's `sr2dr`. Clamped to 1..=65535 ticks
/// (32768 Hz .. 0.5 Hz); a non-finite or non-positive rate gives the slowest, 65535.
pub fn sampling_ticks(rate_hz: f64) -> u16 {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return u16::MAX;
    }
    let ticks = (f64::from(TICKS_PER_SECOND) / rate_hz).round();
    ticks.clamp(1.0, f64::from(u16::MAX)) as u16
}

/// 32768 / ticks; 0 ticks (never sent by a real device) gives 0.0, meaning unknown.
pub fn sampling_rate_hz(ticks: u16) -> f64 {
    if ticks == 0 {
        0.0
    } else {
        f64::from(TICKS_PER_SECOND) / f64::from(ticks)
    }
}

pub fn ticks_to_seconds(ticks: u64) -> f64 {
    ticks as f64 / f64::from(TICKS_PER_SECOND)
}
