//! Mutations: generic byte and text mutations, and the structure-aware ones
//! that keep a format's framing (DAQ frames and CRCs, AVI fields).

use super::*;

// ---------------------------------------------------------------------------
// Mutation
// ---------------------------------------------------------------------------

/// How an input is mutated: as bytes, or as text (lines and fields).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    Binary,
    Text,
}

/// A mutation that knows the format (fields at their offsets, checksums).
pub type StructureOp = fn(&mut Vec<u8>, &mut SplitMix64);

pub(super) const BOUNDARY_BYTES: [u8; 6] = [0x00, 0xFF, 0x7F, 0x80, 0x01, 0xFE];

/// Integers at the edges of the widths the formats use (u8 to u64, the
/// 24-bit ADC and Shimmer timestamps, AVI's 1 GiB bound).
pub(super) const BOUNDARY_INTS: [u64; 20] = [
    0,
    1,
    2,
    0x7F,
    0x80,
    0xFF,
    0x7FFF,
    0x8000,
    0xFFFF,
    0x7F_FFFF,
    0x80_0000,
    0xFF_FFFF,
    0x100_0000,
    0x3FFF_FFFF,
    0x4000_0000,
    0x7FFF_FFFF,
    0x8000_0000,
    0xFFFF_FFFE,
    0xFFFF_FFFF,
    u64::MAX,
];

/// What a hostile or damaged file puts where a number belongs.
pub(super) const HOSTILE_TOKENS: [&str; 36] = [
    "NaN",
    "nan",
    "inf",
    "-inf",
    "Infinity",
    "-Infinity",
    "1e308",
    "-1e308",
    "1e309",
    "-1e309",
    "1e-400",
    "-0",
    "4294967295",
    "4294967296",
    "2147483648",
    "-2147483649",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775809",
    "340282366920938463463374607431768211456",
    "0x1F",
    "1_000",
    "+1",
    "1e",
    ".",
    "-",
    "",
    " ",
    "null",
    "true",
    "\"\"",
    "[]",
    "{}",
    "\u{663}",
    "\u{202e}",
    "\u{1d7d9}",
];

pub(super) const CONTROL: [&[u8]; 12] = [
    b"\0",
    b"\x01",
    b"\x1b[2J",
    b"\r",
    b"\r\n",
    b"\n",
    b"\t",
    b"\x7f",
    b"\xff",
    b"\xc3",
    b"\xe2\x82",
    b"\xef\xbb\xbf",
];

pub(super) fn clamp_len(v: &mut Vec<u8>) {
    v.truncate(MAX_INPUT_BYTES);
}

pub(super) fn write_le(v: &mut [u8], at: usize, value: u64, width: usize) {
    for (k, b) in value.to_le_bytes().iter().take(width).enumerate() {
        if let Some(x) = v.get_mut(at + k) {
            *x = *b;
        }
    }
}

/// A boundary integer, its negation or a neighbour.
pub(super) fn boundary_int(rng: &mut SplitMix64) -> u64 {
    let v = BOUNDARY_INTS[rng.below(BOUNDARY_INTS.len())];
    match rng.below(4) {
        0 => v.wrapping_neg(),
        1 => v.wrapping_add(1),
        2 => v.wrapping_sub(1),
        _ => v,
    }
}

/// Writes a boundary integer little-endian over a field (at an offset
/// aligned to its width half the time, as fields are laid out).
pub fn overwrite_int(v: &mut [u8], rng: &mut SplitMix64) {
    if v.is_empty() {
        return;
    }
    let width = [1, 2, 3, 4, 8][rng.below(5)];
    let mut at = rng.below(v.len());
    if rng.one_in(2) {
        at -= at % width;
    }
    write_le(v, at, boundary_int(rng), width);
}

pub(super) fn pick_range(len: usize, rng: &mut SplitMix64) -> (usize, usize) {
    let a = rng.below(len + 1);
    let n = rng.size(len - a + 1).min(len - a);
    (a, a + n)
}

pub(super) fn mutate_bytes(v: &mut Vec<u8>, others: &[Vec<u8>], rng: &mut SplitMix64) {
    let len = v.len();
    match rng.below(12) {
        0 if len > 0 => {
            let i = rng.below(len);
            v[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            v[i] = BOUNDARY_BYTES[rng.below(BOUNDARY_BYTES.len())];
        }
        2 => overwrite_int(v, rng),
        3 if len > 0 => {
            let i = rng.below(len);
            v[i] = rng.byte();
        }
        4 => {
            // Insert random bytes.
            let at = rng.below(len + 1);
            let n = rng.size(64);
            let ins: Vec<u8> = (0..n).map(|_| rng.byte()).collect();
            v.splice(at..at, ins);
        }
        5 => {
            let (a, b) = pick_range(len, rng);
            v.drain(a..b);
        }
        6 => {
            // Duplicate a chunk, sometimes many times.
            let (a, b) = pick_range(len, rng);
            let piece = v[a..b].to_vec();
            let times = if rng.one_in(8) { rng.size(64) } else { 1 };
            let at = rng.below(v.len() + 1);
            for _ in 0..times {
                v.splice(at..at, piece.iter().copied());
                if v.len() > MAX_INPUT_BYTES {
                    break;
                }
            }
        }
        7 if !others.is_empty() => {
            // Splice: our head, another seed's tail.
            let o = &others[rng.below(others.len())];
            let cut = rng.below(len + 1);
            let from = rng.below(o.len() + 1);
            v.truncate(cut);
            v.extend_from_slice(&o[from..]);
        }
        8 => v.truncate(rng.below(len + 1)),
        9 => {
            let at = rng.below(len + 1);
            let n = if rng.one_in(4) { 4096 } else { rng.size(512) };
            v.splice(at..at, std::iter::repeat_n(0u8, n));
        }
        10 if len > 0 => {
            let i = rng.below(len);
            v[i] = v[i].wrapping_add((rng.below(33) as u8).wrapping_sub(16));
        }
        _ if len > 1 => {
            // Swap two bytes (field order).
            let (i, j) = (rng.below(len), rng.below(len));
            v.swap(i, j);
        }
        _ => v.push(rng.byte()),
    }
    clamp_len(v);
}

pub(super) fn line_spans(v: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut a = 0;
    for (i, &b) in v.iter().enumerate() {
        if b == b'\n' {
            out.push((a, i + 1));
            a = i + 1;
        }
    }
    if a < v.len() {
        out.push((a, v.len()));
    }
    out
}

/// The token (number, word) around a random position.
pub(super) fn token_at(v: &[u8], rng: &mut SplitMix64) -> Option<(usize, usize)> {
    if v.is_empty() {
        return None;
    }
    let is_tok = |b: u8| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'-' | b'+' | b'_');
    let mut i = rng.below(v.len());
    // Move to the next token start.
    while i < v.len() && !is_tok(v[i]) {
        i += 1;
    }
    if i == v.len() {
        return None;
    }
    let mut a = i;
    while a > 0 && is_tok(v[a - 1]) {
        a -= 1;
    }
    let mut b = i;
    while b < v.len() && is_tok(v[b]) {
        b += 1;
    }
    Some((a, b))
}

pub(super) fn mutate_text(v: &mut Vec<u8>, others: &[Vec<u8>], rng: &mut SplitMix64) {
    match rng.below(10) {
        0..=2 => {
            // A field's value becomes a hostile number or word.
            if let Some((a, b)) = token_at(v, rng) {
                let t = HOSTILE_TOKENS[rng.below(HOSTILE_TOKENS.len())];
                v.splice(a..b, t.bytes());
            }
        }
        3 => {
            let at = rng.below(v.len() + 1);
            let c = CONTROL[rng.below(CONTROL.len())];
            v.splice(at..at, c.iter().copied());
        }
        4 => {
            // Delete, duplicate or swap whole lines.
            let lines = line_spans(v);
            if !lines.is_empty() {
                let (a, b) = lines[rng.below(lines.len())];
                match rng.below(3) {
                    0 => {
                        v.drain(a..b);
                    }
                    1 => {
                        let l = v[a..b].to_vec();
                        let times = if rng.one_in(8) { rng.size(1000) } else { 1 };
                        for _ in 0..times {
                            v.splice(b..b, l.iter().copied());
                            if v.len() > MAX_INPUT_BYTES {
                                break;
                            }
                        }
                    }
                    _ => {
                        let (c, d) = lines[rng.below(lines.len())];
                        if d <= a {
                            let second = v[a..b].to_vec();
                            let first = v[c..d].to_vec();
                            v.splice(a..b, first);
                            v.splice(c..d, second);
                        }
                    }
                }
            }
        }
        5 => {
            let at = rng.below(v.len() + 1);
            let sep = b",\n\":{}[] ;="[rng.below(11)];
            let n = if rng.one_in(8) { rng.size(300) } else { 1 };
            v.splice(at..at, std::iter::repeat_n(sep, n));
        }
        6 => {
            // A huge token: digits, letters or one very long line.
            let at = rng.below(v.len() + 1);
            let c = b"9x0."[rng.below(4)];
            let n = if rng.one_in(16) {
                1 << 16
            } else {
                rng.size(4096)
            };
            v.splice(at..at, std::iter::repeat_n(c, n));
        }
        _ => mutate_bytes(v, others, rng),
    }
    clamp_len(v);
}

/// One input: a seed, one to eight mutations, then the target's fix-up.
pub fn mutate(
    corpus: &[Vec<u8>],
    kind: InputKind,
    structure: Option<StructureOp>,
    post: Option<StructureOp>,
    rng: &mut SplitMix64,
    out: &mut Vec<u8>,
) {
    out.clear();
    if corpus.is_empty() || rng.one_in(64) {
        let n = rng.size(512);
        out.extend((0..n).map(|_| rng.byte()));
        return;
    }
    out.extend_from_slice(&corpus[rng.below(corpus.len())]);
    let n = 1 << rng.below(4);
    for _ in 0..n {
        match (structure, rng.below(4)) {
            (Some(op), 0) => op(out, rng),
            _ => match kind {
                InputKind::Binary => mutate_bytes(out, corpus, rng),
                InputKind::Text => mutate_text(out, corpus, rng),
            },
        }
    }
    if let Some(op) = post {
        op(out, rng);
    }
    clamp_len(out);
}

// ---------------------------------------------------------------------------
// Structure-aware mutations
// ---------------------------------------------------------------------------

/// Positions just after each DAQ sync pair (the frame header).
pub(super) fn daq_frames(v: &[u8]) -> Vec<usize> {
    use crate::protocol::daq::SYNC;
    v.windows(2)
        .enumerate()
        .filter(|(_, w)| *w == SYNC)
        .map(|(i, _)| i)
        .collect()
}

/// A boundary value into a field of one DAQ frame: kind, length, or a
/// payload word (counts, timestamp, sequence).
// A `StructureOp`, whose inputs may grow; this one only overwrites.
#[allow(clippy::ptr_arg)]
pub(super) fn daq_field(v: &mut Vec<u8>, rng: &mut SplitMix64) {
    let frames = daq_frames(v);
    if frames.is_empty() {
        return overwrite_int(v, rng);
    }
    let at = frames[rng.below(frames.len())];
    match rng.below(4) {
        0 => write_le(v, at + 2, boundary_int(rng), 1),
        1 => write_le(v, at + 3, rng.below(70) as u64, 1),
        _ => {
            let off = at + 4 + 4 * rng.below(12);
            write_le(v, off, boundary_int(rng), 4);
        }
    }
}

/// Recomputes the CRC of every whole frame most of the time, so mutated
/// contents pass the checksum and reach the message parsers (a device
/// that lies with valid checksums).
// A `StructureOp`, whose inputs may grow; this one only overwrites.
#[allow(clippy::ptr_arg)]
pub(super) fn daq_fix_crcs(v: &mut Vec<u8>, rng: &mut SplitMix64) {
    use crate::protocol::daq::{CRC_LEN, HEADER_LEN, MAX_PAYLOAD, SYNC, crc16};
    if rng.one_in(4) {
        return;
    }
    let mut i = 0;
    while i + HEADER_LEN <= v.len() {
        if v[i..i + 2] != SYNC {
            i += 1;
            continue;
        }
        let n = v[i + 3] as usize;
        let end = i + HEADER_LEN + n;
        if n > MAX_PAYLOAD || end + CRC_LEN > v.len() {
            i += 1;
            continue;
        }
        let crc = crc16(&v[i + 2..end]).to_le_bytes();
        v[end..end + CRC_LEN].copy_from_slice(&crc);
        i = end + CRC_LEN;
    }
}

/// A boundary value into an AVI field: a chunk size, the header's frame
/// size, the stream's rate and scale, an index entry's offset or length.
// A `StructureOp`, whose inputs may grow; this one only overwrites.
#[allow(clippy::ptr_arg)]
pub(super) fn avi_field(v: &mut Vec<u8>, rng: &mut SplitMix64) {
    const IDS: [&[u8; 4]; 8] = [
        b"RIFF", b"LIST", b"avih", b"strh", b"strf", b"movi", b"idx1", b"00dc",
    ];
    let id = IDS[rng.below(IDS.len())];
    let hits: Vec<usize> = v
        .windows(4)
        .enumerate()
        .filter(|(_, w)| w == id)
        .map(|(i, _)| i)
        .collect();
    if hits.is_empty() {
        return overwrite_int(v, rng);
    }
    let at = hits[rng.below(hits.len())];
    let field = match (id, rng.below(3)) {
        // avih: width and height at +8+32, +8+36.
        (b"avih", 0) => at + 40,
        (b"avih", 1) => at + 44,
        // strh: scale and rate at +8+20, +8+24.
        (b"strh", 0) => at + 28,
        (b"strh", 1) => at + 32,
        // idx1: an entry's offset or length.
        (b"idx1", 0 | 1) => {
            let entries = (v.len().saturating_sub(at + 8)) / 16;
            at + 8 + 16 * rng.below(entries.max(1)) + 8 + 4 * rng.below(2)
        }
        _ => at + 4,
    };
    write_le(v, field, boundary_int(rng), 4);
}
