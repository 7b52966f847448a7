//! The link faults both device simulators inject: the cable pulled once and
//! plugged back, bytes corrupted on the line, and the output queue that
//! overflows when the host stops reading. What a fault does to the device
//! itself (its firmware stops streaming, its queue empties) stays with each
//! simulator.

use super::pty::SimPort;
use crate::rng::Rng;
use std::io::Write;
use std::path::PathBuf;

/// The scheduled pulled cable: pulled once, `pull_at_s` after the simulator
/// started, and plugged back `replug_after_s` later as a new pty (pointed to
/// by `link`, as udev would, so the host can find it).
#[derive(Debug, Clone)]
pub struct Cable {
    pull_at_s: Option<f64>,
    replug_after_s: Option<f64>,
    link: Option<PathBuf>,
    pulled: bool,
    down_since_s: Option<f64>,
}

impl Cable {
    pub fn new(pull_at_s: Option<f64>, replug_after_s: Option<f64>, link: Option<PathBuf>) -> Self {
        Self {
            pull_at_s,
            replug_after_s,
            link,
            pulled: false,
            down_since_s: None,
        }
    }

    /// True once, when the cable is to be pulled at `now_s`.
    pub fn pull_due(&mut self, now_s: f64) -> bool {
        if self.pulled || !self.pull_at_s.is_some_and(|at| now_s >= at) {
            return false;
        }
        self.pulled = true;
        self.down_since_s = Some(now_s);
        true
    }

    /// The new port once the cable is back in (never if no replug is set).
    pub fn replug(&mut self, now_s: f64) -> Option<SimPort> {
        let (since, after) = (self.down_since_s?, self.replug_after_s?);
        if now_s < since + after {
            return None;
        }
        let port = SimPort::open(self.link.as_deref()).ok()?;
        self.down_since_s = None;
        Some(port)
    }
}

/// Flips each byte with probability `rate` (XOR with 1 to 255); true if any
/// changed. No draw is made when `rate` is 0, so a clean run's random
/// sequence does not depend on the frame sizes.
pub fn corrupt_bytes(bytes: &mut [u8], rate: f64, rng: &mut Rng) -> bool {
    let mut touched = false;
    if rate > 0.0 {
        for b in bytes {
            if rng.chance(rate) {
                *b ^= 1 + (rng.next_u64() % 255) as u8;
                touched = true;
            }
        }
    }
    touched
}

/// Writes what the host takes of `out`. Partial writes are normal when the
/// host reads slowly: the rest waits for the next pass, as the USB stack
/// would, up to `limit` bytes; past it the queue is dropped. Returns the
/// bytes dropped.
pub fn write_queued(port: &mut impl Write, out: &mut Vec<u8>, limit: usize) -> usize {
    while !out.is_empty() {
        match port.write(out) {
            Ok(n) if n > 0 => {
                out.drain(..n);
            }
            _ => break,
        }
    }
    if out.len() > limit {
        let dropped = out.len();
        out.clear();
        dropped
    } else {
        0
    }
}
