//! The DAQ box wire protocol, version 1: a pure codec, bytes in, frames out.
//!
//! `hardware/daq/PROTOCOL.md` is the specification; this file implements it.
//! It uses `core` only and no allocation, so the firmware compiles the very
//! same file (`#[path]`-included) and the host tests test the firmware's
//! framing.
//!
//! Frame: `A5 5A | type u8 | len u8 | payload[len] | crc u16 LE`, where the
//! CRC is CRC-16/CCITT-FALSE over type, len and payload. All integers are
//! little-endian.

/// First and second sync bytes.
pub const SYNC: [u8; 2] = [0xA5, 0x5A];
pub const PROTOCOL_VERSION: u8 = 1;
pub const HEADER_LEN: usize = 4;
pub const CRC_LEN: usize = 2;
pub const MAX_PAYLOAD: usize = 64;
pub const MAX_FRAME: usize = HEADER_LEN + MAX_PAYLOAD + CRC_LEN;
pub const MAX_ANALOG: usize = 8;
/// Encoder counts per revolution: 250 pulses, quadrature decoded ×4.
pub const ENCODER_COUNTS_PER_REV: u32 = 1000;
pub const FORCE_CHANNELS: usize = 3;

/// Frame types. Host to device below 0x80, device to host from 0x80.
pub mod kind {
    pub const IDENTIFY: u8 = 0x01;
    pub const START: u8 = 0x02;
    pub const STOP: u8 = 0x03;
    pub const SET_RATE: u8 = 0x04;
    pub const SET_LED: u8 = 0x05;
    pub const SET_ANALOG: u8 = 0x06;
    pub const PING: u8 = 0x07;

    pub const SAMPLE: u8 = 0x81;
    pub const ACK: u8 = 0x82;
    pub const IDENT: u8 = 0x83;
    pub const EVENT: u8 = 0x84;
}

/// Status byte of an ACK.
pub mod status {
    pub const OK: u8 = 0;
    pub const BAD_ARGUMENT: u8 = 1;
    pub const UNKNOWN_COMMAND: u8 = 2;
    pub const BUSY: u8 = 3;
}

/// Event codes.
pub mod event {
    /// The device's sample queue overflowed; payload u32: samples dropped.
    pub const OVERFLOW: u8 = 1;
    /// The LED button on the box was pressed; payload u32: device time µs.
    pub const LED_BUTTON: u8 = 2;
}

const CRC_TABLE: [u16; 256] = {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut b = 0;
        while b < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
            b += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor-out).
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc = (crc << 8) ^ CRC_TABLE[(((crc >> 8) as u8) ^ b) as usize];
    }
    crc
}

/// A frame as it travels: type and payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawFrame {
    pub kind: u8,
    pub len: u8,
    pub payload: [u8; MAX_PAYLOAD],
}

impl RawFrame {
    pub fn new(kind: u8, payload: &[u8]) -> Self {
        let mut p = [0u8; MAX_PAYLOAD];
        let n = payload.len().min(MAX_PAYLOAD);
        p[..n].copy_from_slice(&payload[..n]);
        Self {
            kind,
            len: n as u8,
            payload: p,
        }
    }

    pub fn payload(&self) -> &[u8] {
        &self.payload[..self.len as usize]
    }

    /// Writes the whole frame into `out`, returning its length.
    pub fn encode(&self, out: &mut [u8; MAX_FRAME]) -> usize {
        let n = self.len as usize;
        out[0] = SYNC[0];
        out[1] = SYNC[1];
        out[2] = self.kind;
        out[3] = self.len;
        out[4..4 + n].copy_from_slice(self.payload());
        let crc = crc16(&out[2..4 + n]);
        out[4 + n..6 + n].copy_from_slice(&crc.to_le_bytes());
        HEADER_LEN + n + CRC_LEN
    }
}

/// One sample of every channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sample {
    /// Frames since power-on; a gap means frames were lost.
    pub seq: u32,
    /// Device microseconds since power-on, wrapping at 2³².
    pub t_us: u32,
    /// Quadrature count of the tow-line encoder.
    pub encoder: i32,
    /// LVDT force blocks through the ADC, counts (24-bit, sign-extended).
    pub force: [i32; FORCE_CHANNELS],
    /// Bit 0: LED sense line; bit 1: LED driven by the box.
    pub flags: u8,
    pub n_analog: u8,
    pub analog: [i16; MAX_ANALOG],
}

impl Sample {
    pub const FLAG_LED_SENSE: u8 = 0x01;
    pub const FLAG_LED_DRIVEN: u8 = 0x02;

    pub fn led(&self) -> bool {
        self.flags & Self::FLAG_LED_SENSE != 0
    }

    pub fn payload_len(n_analog: usize) -> usize {
        26 + 2 * n_analog
    }

    pub fn to_frame(&self) -> RawFrame {
        let n = (self.n_analog as usize).min(MAX_ANALOG);
        let mut p = [0u8; MAX_PAYLOAD];
        p[0..4].copy_from_slice(&self.seq.to_le_bytes());
        p[4..8].copy_from_slice(&self.t_us.to_le_bytes());
        p[8..12].copy_from_slice(&self.encoder.to_le_bytes());
        for (i, f) in self.force.iter().enumerate() {
            p[12 + 4 * i..16 + 4 * i].copy_from_slice(&f.to_le_bytes());
        }
        p[24] = self.flags;
        p[25] = n as u8;
        for i in 0..n {
            p[26 + 2 * i..28 + 2 * i].copy_from_slice(&self.analog[i].to_le_bytes());
        }
        RawFrame {
            kind: kind::SAMPLE,
            len: Self::payload_len(n) as u8,
            payload: p,
        }
    }

    pub fn from_payload(p: &[u8]) -> Result<Self, MessageError> {
        if p.len() < 26 {
            return Err(MessageError::BadLength);
        }
        let n = p[25] as usize;
        if n > MAX_ANALOG || p.len() != Self::payload_len(n) {
            return Err(MessageError::BadLength);
        }
        let u32_at = |i: usize| u32::from_le_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]]);
        let mut s = Sample {
            seq: u32_at(0),
            t_us: u32_at(4),
            encoder: u32_at(8) as i32,
            force: [u32_at(12) as i32, u32_at(16) as i32, u32_at(20) as i32],
            flags: p[24],
            n_analog: n as u8,
            analog: [0; MAX_ANALOG],
        };
        for i in 0..n {
            s.analog[i] = i16::from_le_bytes([p[26 + 2 * i], p[27 + 2 * i]]);
        }
        Ok(s)
    }
}

/// The box's identity, answered to IDENTIFY.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Ident {
    pub protocol: u8,
    pub firmware: [u8; 3],
    pub serial: u32,
    pub rate_hz: u16,
    pub n_analog: u8,
    pub adc_bits: u8,
    pub encoder_counts_per_rev: u16,
    /// Board name, ASCII, zero-padded.
    pub board: [u8; 16],
}

impl Ident {
    const LEN: usize = 1 + 3 + 4 + 2 + 1 + 1 + 2 + 16;

    pub fn board_name(&self) -> &str {
        let end = self.board.iter().position(|&b| b == 0).unwrap_or(16);
        core::str::from_utf8(&self.board[..end]).unwrap_or("?")
    }

    pub fn to_frame(&self) -> RawFrame {
        let mut p = [0u8; Self::LEN];
        p[0] = self.protocol;
        p[1..4].copy_from_slice(&self.firmware);
        p[4..8].copy_from_slice(&self.serial.to_le_bytes());
        p[8..10].copy_from_slice(&self.rate_hz.to_le_bytes());
        p[10] = self.n_analog;
        p[11] = self.adc_bits;
        p[12..14].copy_from_slice(&self.encoder_counts_per_rev.to_le_bytes());
        p[14..30].copy_from_slice(&self.board);
        RawFrame::new(kind::IDENT, &p)
    }

    pub fn from_payload(p: &[u8]) -> Result<Self, MessageError> {
        if p.len() != Self::LEN {
            return Err(MessageError::BadLength);
        }
        let mut board = [0u8; 16];
        board.copy_from_slice(&p[14..30]);
        Ok(Self {
            protocol: p[0],
            firmware: [p[1], p[2], p[3]],
            serial: u32::from_le_bytes([p[4], p[5], p[6], p[7]]),
            rate_hz: u16::from_le_bytes([p[8], p[9]]),
            n_analog: p[10],
            adc_bits: p[11],
            encoder_counts_per_rev: u16::from_le_bytes([p[12], p[13]]),
            board,
        })
    }
}

/// Commands from the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Identify,
    Start,
    Stop,
    SetRate { rate_hz: u16 },
    SetLed { on: bool },
    SetAnalog { channels: u8 },
    Ping,
}

impl Command {
    pub fn kind(&self) -> u8 {
        match self {
            Command::Identify => kind::IDENTIFY,
            Command::Start => kind::START,
            Command::Stop => kind::STOP,
            Command::SetRate { .. } => kind::SET_RATE,
            Command::SetLed { .. } => kind::SET_LED,
            Command::SetAnalog { .. } => kind::SET_ANALOG,
            Command::Ping => kind::PING,
        }
    }

    pub fn to_frame(&self) -> RawFrame {
        match *self {
            Command::SetRate { rate_hz } => RawFrame::new(kind::SET_RATE, &rate_hz.to_le_bytes()),
            Command::SetLed { on } => RawFrame::new(kind::SET_LED, &[on as u8]),
            Command::SetAnalog { channels } => RawFrame::new(kind::SET_ANALOG, &[channels]),
            other => RawFrame::new(other.kind(), &[]),
        }
    }

    pub fn from_frame(f: &RawFrame) -> Result<Self, MessageError> {
        let p = f.payload();
        let need = |n: usize| {
            if p.len() == n {
                Ok(())
            } else {
                Err(MessageError::BadLength)
            }
        };
        Ok(match f.kind {
            kind::IDENTIFY => need(0).map(|_| Command::Identify)?,
            kind::START => need(0).map(|_| Command::Start)?,
            kind::STOP => need(0).map(|_| Command::Stop)?,
            kind::PING => need(0).map(|_| Command::Ping)?,
            kind::SET_RATE => {
                need(2)?;
                Command::SetRate {
                    rate_hz: u16::from_le_bytes([p[0], p[1]]),
                }
            }
            kind::SET_LED => {
                need(1)?;
                Command::SetLed { on: p[0] != 0 }
            }
            kind::SET_ANALOG => {
                need(1)?;
                Command::SetAnalog { channels: p[0] }
            }
            _ => return Err(MessageError::UnknownKind(f.kind)),
        })
    }
}

/// Messages from the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceMessage {
    Sample(Sample),
    Ack { command: u8, status: u8 },
    Ident(Ident),
    Event { code: u8, value: u32 },
}

impl DeviceMessage {
    pub fn to_frame(&self) -> RawFrame {
        match self {
            DeviceMessage::Sample(s) => s.to_frame(),
            DeviceMessage::Ack { command, status } => {
                RawFrame::new(kind::ACK, &[*command, *status])
            }
            DeviceMessage::Ident(i) => i.to_frame(),
            DeviceMessage::Event { code, value } => {
                let v = value.to_le_bytes();
                RawFrame::new(kind::EVENT, &[*code, v[0], v[1], v[2], v[3]])
            }
        }
    }

    pub fn from_frame(f: &RawFrame) -> Result<Self, MessageError> {
        let p = f.payload();
        match f.kind {
            kind::SAMPLE => Sample::from_payload(p).map(DeviceMessage::Sample),
            kind::IDENT => Ident::from_payload(p).map(DeviceMessage::Ident),
            kind::ACK if p.len() == 2 => Ok(DeviceMessage::Ack {
                command: p[0],
                status: p[1],
            }),
            kind::EVENT if p.len() == 5 => Ok(DeviceMessage::Event {
                code: p[0],
                value: u32::from_le_bytes([p[1], p[2], p[3], p[4]]),
            }),
            kind::ACK | kind::EVENT => Err(MessageError::BadLength),
            other => Err(MessageError::UnknownKind(other)),
        }
    }
}

/// A frame whose CRC held but whose contents do not parse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageError {
    BadLength,
    UnknownKind(u8),
}

impl core::fmt::Display for MessageError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MessageError::BadLength => f.write_str("payload length does not fit the frame type"),
            MessageError::UnknownKind(k) => write!(f, "unknown frame type 0x{k:02x}"),
        }
    }
}

/// What the decoder saw apart from good frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    pub frames: u64,
    /// Frames whose CRC failed (including false syncs inside data).
    pub crc_errors: u64,
    /// Headers with an impossible length.
    pub bad_headers: u64,
    /// Bytes skipped while looking for a sync.
    pub bytes_discarded: u64,
}

/// Streaming frame decoder with resynchronisation. On a bad CRC it drops
/// only the first sync byte and searches again, so a corrupt frame never
/// swallows the good frames after it.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; 2 * MAX_FRAME],
    len: usize,
    pub stats: DecoderStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    pub const fn new() -> Self {
        Self {
            buf: [0; 2 * MAX_FRAME],
            len: 0,
            stats: DecoderStats {
                frames: 0,
                crc_errors: 0,
                bad_headers: 0,
                bytes_discarded: 0,
            },
        }
    }

    /// Feeds bytes; calls `on_frame` for every complete, CRC-checked frame.
    pub fn push(&mut self, mut bytes: &[u8], mut on_frame: impl FnMut(RawFrame)) {
        while !bytes.is_empty() {
            let room = self.buf.len() - self.len;
            let n = room.min(bytes.len());
            self.buf[self.len..self.len + n].copy_from_slice(&bytes[..n]);
            self.len += n;
            bytes = &bytes[n..];
            while let Some(frame) = self.next_frame() {
                on_frame(frame);
            }
        }
    }

    fn consume(&mut self, n: usize) {
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }

    fn next_frame(&mut self) -> Option<RawFrame> {
        loop {
            // Find a sync pair.
            let mut start = 0;
            while start + 1 < self.len
                && !(self.buf[start] == SYNC[0] && self.buf[start + 1] == SYNC[1])
            {
                start += 1;
            }
            if start + 1 >= self.len {
                // Keep a trailing first sync byte; it may pair with the next chunk.
                let keep = (self.len > 0 && self.buf[self.len - 1] == SYNC[0]) as usize;
                let drop = self.len - keep;
                self.stats.bytes_discarded += drop as u64;
                self.consume(drop);
                return None;
            }
            if start > 0 {
                self.stats.bytes_discarded += start as u64;
                self.consume(start);
            }
            if self.len < HEADER_LEN {
                return None;
            }
            let len = self.buf[3] as usize;
            if len > MAX_PAYLOAD {
                self.stats.bad_headers += 1;
                self.stats.bytes_discarded += 1;
                self.consume(1);
                continue;
            }
            let total = HEADER_LEN + len + CRC_LEN;
            if self.len < total {
                return None;
            }
            let crc = u16::from_le_bytes([self.buf[4 + len], self.buf[5 + len]]);
            if crc16(&self.buf[2..4 + len]) != crc {
                self.stats.crc_errors += 1;
                self.stats.bytes_discarded += 1;
                self.consume(1);
                continue;
            }
            let frame = RawFrame::new(self.buf[2], &self.buf[4..4 + len]);
            self.consume(total);
            self.stats.frames += 1;
            return Some(frame);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn sample(seq: u32) -> Sample {
        Sample {
            seq,
            t_us: seq.wrapping_mul(1000).wrapping_add(17),
            encoder: -(seq as i32) * 3,
            force: [123_456, -7, 8_000_000],
            flags: (seq % 2) as u8,
            n_analog: 8,
            analog: [1, -2, 3, -4, 5, -6, 7, i16::MIN],
        }
    }

    fn encode(f: &RawFrame) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = f.encode(&mut out);
        out[..n].to_vec()
    }

    #[test]
    fn crc_check_value() {
        // The standard check value of CRC-16/CCITT-FALSE.
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    #[test]
    fn frame_layout_matches_the_spec() {
        let bytes = encode(&Command::SetRate { rate_hz: 1000 }.to_frame());
        let crc = crc16(&[0x04, 0x02, 0xE8, 0x03]).to_le_bytes();
        assert_eq!(
            bytes,
            vec![0xA5, 0x5A, 0x04, 0x02, 0xE8, 0x03, crc[0], crc[1]]
        );
    }

    #[test]
    fn messages_round_trip() {
        let msgs = [
            DeviceMessage::Sample(sample(5)),
            DeviceMessage::Ack {
                command: kind::START,
                status: status::OK,
            },
            DeviceMessage::Event {
                code: event::OVERFLOW,
                value: 77,
            },
            DeviceMessage::Ident(Ident {
                protocol: 1,
                firmware: [1, 2, 3],
                serial: 0xDEADBEEF,
                rate_hz: 1000,
                n_analog: 8,
                adc_bits: 24,
                encoder_counts_per_rev: 1000,
                board: *b"rp2040-pico\0\0\0\0\0",
            }),
        ];
        let mut dec = FrameDecoder::new();
        let mut stream = Vec::new();
        for m in &msgs {
            stream.extend(encode(&m.to_frame()));
        }
        let mut got = Vec::new();
        dec.push(&stream, |f| {
            got.push(DeviceMessage::from_frame(&f).unwrap())
        });
        assert_eq!(got, msgs);
        for c in [
            Command::Identify,
            Command::Start,
            Command::Stop,
            Command::SetRate { rate_hz: 500 },
            Command::SetLed { on: true },
            Command::SetAnalog { channels: 3 },
            Command::Ping,
        ] {
            assert_eq!(Command::from_frame(&c.to_frame()), Ok(c));
        }
    }

    #[test]
    fn byte_at_a_time_equals_all_at_once() {
        let mut stream = Vec::new();
        for s in 0..50 {
            stream.extend(encode(&sample(s).to_frame()));
        }
        let mut a = Vec::new();
        let mut dec = FrameDecoder::new();
        for b in &stream {
            dec.push(std::slice::from_ref(b), |f| a.push(f));
        }
        assert_eq!(a.len(), 50);
        assert_eq!(dec.stats.bytes_discarded, 0);
    }

    /// 1 % of bytes corrupted: every untouched frame is recovered, no touched
    /// frame is accepted.
    #[test]
    fn corruption_loses_only_the_corrupted_frames() {
        let mut rng = Rng::new(11);
        let mut stream = Vec::new();
        let mut touched = std::collections::HashSet::new();
        for s in 0..20_000u32 {
            let mut bytes = encode(&sample(s).to_frame());
            for b in &mut bytes {
                if rng.chance(0.01) {
                    *b ^= 1 + (rng.next_u64() % 255) as u8;
                    touched.insert(s);
                }
            }
            stream.extend(bytes);
        }
        let mut dec = FrameDecoder::new();
        let mut seen = Vec::new();
        let mut pos = 0;
        while pos < stream.len() {
            let n = (1 + rng.next_u64() % 300) as usize;
            let end = (pos + n).min(stream.len());
            dec.push(&stream[pos..end], |f| {
                if let Ok(DeviceMessage::Sample(s)) = DeviceMessage::from_frame(&f) {
                    seen.push(s);
                }
            });
            pos = end;
        }
        for s in &seen {
            assert!(
                !touched.contains(&s.seq),
                "corrupted frame {} accepted",
                s.seq
            );
            assert_eq!(*s, sample(s.seq));
        }
        assert_eq!(seen.len() + touched.len(), 20_000);
        assert!(dec.stats.crc_errors as usize >= touched.len() / 2);
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut rng = Rng::new(99);
        let mut dec = FrameDecoder::new();
        let mut junk = vec![0u8; 100_000];
        for b in &mut junk {
            // Bias toward sync bytes to exercise the header paths.
            *b = match rng.next_u64() % 8 {
                0 => 0xA5,
                1 => 0x5A,
                _ => rng.next_u64() as u8,
            };
        }
        let mut n = 0;
        dec.push(&junk, |f| {
            let _ = DeviceMessage::from_frame(&f);
            let _ = Command::from_frame(&f);
            n += 1;
        });
        // A random CRC match is possible but rare.
        assert!(n < 10);
        assert!(dec.stats.crc_errors > 0);
    }

    #[test]
    fn malformed_payloads_are_errors() {
        let f = RawFrame::new(kind::SAMPLE, &[0; 10]);
        assert_eq!(DeviceMessage::from_frame(&f), Err(MessageError::BadLength));
        let f = RawFrame::new(0x7E, &[]);
        assert_eq!(
            Command::from_frame(&f),
            Err(MessageError::UnknownKind(0x7E))
        );
        let f = RawFrame::new(kind::SET_RATE, &[1]);
        assert_eq!(Command::from_frame(&f), Err(MessageError::BadLength));
    }
}
