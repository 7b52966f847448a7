//! Channels of the Shimmer3 stream and their wire encoding.

use super::sensor_bits;

/// Channel ids of the inquiry response (pyshimmer `BtChannelsByIndex`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum ChannelId {
    AccelLnX = 0x00,
    AccelLnY = 0x01,
    AccelLnZ = 0x02,
    VBatt = 0x03,
    AccelWrX = 0x04,
    AccelWrY = 0x05,
    AccelWrZ = 0x06,
    MagX = 0x07,
    MagY = 0x08,
    MagZ = 0x09,
    GyroX = 0x0A,
    GyroY = 0x0B,
    GyroZ = 0x0C,
    ExtAdcA7 = 0x0D,
    ExtAdcA6 = 0x0E,
    ExtAdcA15 = 0x0F,
    IntAdcA1 = 0x10,
    IntAdcA12 = 0x11,
    IntAdcA13 = 0x12,
    IntAdcA14 = 0x13,
    AccelMpuX = 0x14,
    AccelMpuY = 0x15,
    AccelMpuZ = 0x16,
    MagMpuX = 0x17,
    MagMpuY = 0x18,
    MagMpuZ = 0x19,
    TemperatureBmp = 0x1A,
    PressureBmp = 0x1B,
    GsrRaw = 0x1C,
    Exg1Status = 0x1D,
    Exg1Ch1_24 = 0x1E,
    Exg1Ch2_24 = 0x1F,
    Exg2Status = 0x20,
    Exg2Ch1_24 = 0x21,
    Exg2Ch2_24 = 0x22,
    Exg1Ch1_16 = 0x23,
    Exg1Ch2_16 = 0x24,
    Exg2Ch1_16 = 0x25,
    Exg2Ch2_16 = 0x26,
    StrainHigh = 0x27,
    StrainLow = 0x28,
}

impl ChannelId {
    pub const ALL: [ChannelId; 41] = {
        use ChannelId::*;
        [
            AccelLnX,
            AccelLnY,
            AccelLnZ,
            VBatt,
            AccelWrX,
            AccelWrY,
            AccelWrZ,
            MagX,
            MagY,
            MagZ,
            GyroX,
            GyroY,
            GyroZ,
            ExtAdcA7,
            ExtAdcA6,
            ExtAdcA15,
            IntAdcA1,
            IntAdcA12,
            IntAdcA13,
            IntAdcA14,
            AccelMpuX,
            AccelMpuY,
            AccelMpuZ,
            MagMpuX,
            MagMpuY,
            MagMpuZ,
            TemperatureBmp,
            PressureBmp,
            GsrRaw,
            Exg1Status,
            Exg1Ch1_24,
            Exg1Ch2_24,
            Exg2Status,
            Exg2Ch1_24,
            Exg2Ch2_24,
            Exg1Ch1_16,
            Exg1Ch2_16,
            Exg2Ch1_16,
            Exg2Ch2_16,
            StrainHigh,
            StrainLow,
        ]
    };

    pub fn from_u8(id: u8) -> Option<Self> {
        // ALL is ordered by id with no gaps.
        Self::ALL.get(usize::from(id)).copied()
    }

    pub fn id(self) -> u8 {
        self as u8
    }

    /// Size, signedness and byte order of this channel in a data packet.
    pub fn encoding(self, wire: WireFormat) -> ChannelEncoding {
        use ChannelId::*;
        let le = |size_bytes, signed| ChannelEncoding {
            size_bytes,
            signed,
            big_endian: false,
        };
        let be = |size_bytes, signed| ChannelEncoding {
            size_bytes,
            signed,
            big_endian: true,
        };
        match self {
            // 12-bit ADC values; pyshimmer reads them as i16 LE (Java as u12): same for 0..4095.
            AccelLnX | AccelLnY | AccelLnZ | VBatt => le(2, true),
            AccelWrX | AccelWrY | AccelWrZ => le(2, true),
            MagX | MagY | MagZ if wire.mag_big_endian => be(2, true),
            MagX | MagY | MagZ => le(2, true),
            // MPU9150 registers are big-endian (GYRO_XOUT_H first).
            GyroX | GyroY | GyroZ => be(2, true),
            ExtAdcA7 | ExtAdcA6 | ExtAdcA15 | IntAdcA1 | IntAdcA12 | IntAdcA13 | IntAdcA14 => {
                le(2, false)
            }
            // pyshimmer has no decoder for these; MPU9150 accel is big-endian like its gyro,
            // its AK8975 magnetometer registers are little-endian (HXL first).
            AccelMpuX | AccelMpuY | AccelMpuZ => be(2, true),
            MagMpuX | MagMpuY | MagMpuZ => le(2, true),
            TemperatureBmp => be(2, false),
            PressureBmp => be(3, false),
            GsrRaw => le(2, false),
            Exg1Status | Exg2Status => le(1, false),
            Exg1Ch1_24 | Exg1Ch2_24 | Exg2Ch1_24 | Exg2Ch2_24 => be(3, true),
            Exg1Ch1_16 | Exg1Ch2_16 | Exg2Ch1_16 | Exg2Ch2_16 => be(2, true),
            StrainHigh | StrainLow => le(2, false),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelEncoding {
    pub size_bytes: usize,
    pub signed: bool,
    pub big_endian: bool,
}

impl ChannelEncoding {
    pub(super) fn range(self) -> (i64, i64) {
        let bits = 8 * self.size_bytes as u32;
        if self.signed {
            (-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1)
        } else {
            (0, (1i64 << bits) - 1)
        }
    }

    /// `bytes.len()` must equal `size_bytes` (1..=3).
    pub(super) fn decode(self, bytes: &[u8]) -> i32 {
        let mut v: u32 = 0;
        if self.big_endian {
            for &b in bytes {
                v = (v << 8) | u32::from(b);
            }
        } else {
            for &b in bytes.iter().rev() {
                v = (v << 8) | u32::from(b);
            }
        }
        let bits = 8 * bytes.len() as u32;
        if self.signed && (1..32).contains(&bits) {
            let shift = 32 - bits;
            ((v << shift) as i32) >> shift
        } else {
            v as i32
        }
    }

    pub(super) fn encode(self, value: i32, out: &mut Vec<u8>) -> bool {
        let (min, max) = self.range();
        if !(min..=max).contains(&i64::from(value)) {
            return false;
        }
        let v = value as u32;
        let start = out.len();
        for i in 0..self.size_bytes {
            out.push((v >> (8 * i)) as u8);
        }
        if self.big_endian {
            out[start..].reverse();
        }
        true
    }
}

/// Choice between the two readings of the magnetometer bytes (see module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireFormat {
    /// LSM303DLHC magnetometer values big-endian on the wire.
    pub mag_big_endian: bool,
    /// Device-side only: list the magnetometer channels X,Z,Y (firmware order)
    /// when building a channel list from a sensor bitfield.
    pub mag_xzy_order: bool,
}

impl WireFormat {
    /// What pyshimmer 1.0 decodes correctly; matches the reference examples.
    pub const PYSHIMMER: WireFormat = WireFormat {
        mag_big_endian: false,
        mag_xzy_order: false,
    };
    /// What the LogAndStream firmware with an LSM303DLHC actually sends.
    pub const SHIMMER3_FIRMWARE: WireFormat = WireFormat {
        mag_big_endian: true,
        mag_xzy_order: true,
    };
}

impl Default for WireFormat {
    fn default() -> Self {
        Self::PYSHIMMER
    }
}

/// Channel list a device streams for a sensor bitfield, in pyshimmer's `SensorOrder`.
pub fn channels_for_sensors(bits: u32, wire: WireFormat) -> Vec<ChannelId> {
    use ChannelId::*;
    use sensor_bits as s;
    let mag: [ChannelId; 3] = if wire.mag_xzy_order {
        [MagX, MagZ, MagY]
    } else {
        [MagX, MagY, MagZ]
    };
    let table: [(u32, &[ChannelId]); 21] = [
        (s::ACCEL_LN, &[AccelLnX, AccelLnY, AccelLnZ]),
        (s::BATTERY, &[VBatt]),
        (s::EXT_A7, &[ExtAdcA7]),
        (s::EXT_A6, &[ExtAdcA6]),
        (s::EXT_A15, &[ExtAdcA15]),
        (s::INT_A12, &[IntAdcA12]),
        (s::INT_A13, &[IntAdcA13]),
        (s::INT_A14, &[IntAdcA14]),
        (s::STRAIN, &[StrainHigh, StrainLow]),
        (s::INT_A1, &[IntAdcA1]),
        (s::GSR, &[GsrRaw]),
        (s::GYRO, &[GyroX, GyroY, GyroZ]),
        (s::ACCEL_WR, &[AccelWrX, AccelWrY, AccelWrZ]),
        (s::MAG, &mag),
        (s::ACCEL_MPU, &[AccelMpuX, AccelMpuY, AccelMpuZ]),
        (s::MAG_MPU, &[MagMpuX, MagMpuY, MagMpuZ]),
        (s::PRESSURE, &[TemperatureBmp, PressureBmp]),
        (s::EXG1_24BIT, &[Exg1Status, Exg1Ch1_24, Exg1Ch2_24]),
        (s::EXG1_16BIT, &[Exg1Status, Exg1Ch1_16, Exg1Ch2_16]),
        (s::EXG2_24BIT, &[Exg2Status, Exg2Ch1_24, Exg2Ch2_24]),
        (s::EXG2_16BIT, &[Exg2Status, Exg2Ch1_16, Exg2Ch2_16]),
    ];
    let mut out = Vec::new();
    for (bit, chans) in table {
        if bits & bit != 0 {
            for c in chans {
                // 24- and 16-bit ExG share the status channel: list it once.
                if !out.contains(c) {
                    out.push(*c);
                }
            }
        }
    }
    out
}
