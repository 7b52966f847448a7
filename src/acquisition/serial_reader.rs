//! The skeleton both serial readers (DAQ box, Shimmer IMU) run on: controls
//! first, then read the port; a quiet port is a stall (warned once), an error
//! (or, where the device says so, a long silence) is an outage: the link is
//! dropped, the outage recorded, and the port reopened every
//! `reconnect_interval_s` until the device answers again. What is specific to
//! a device (its handshake, decoding, controls and counts) is behind
//! [`SerialDevice`].

use super::AcqError;
use crate::clock::SessionClock;
use crossbeam_channel::{Receiver, TryRecvError};
use serde::{Deserialize, Serialize};
use std::io::ErrorKind;
use std::path::Path;
use std::time::{Duration, Instant};

/// A time the link was lost, and when it came back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outage {
    pub at_s: f64,
    pub reason: String,
    pub reconnected_at_s: Option<f64>,
}

/// Opens a serial port (or pty) with the short read timeout the loop polls on.
pub(super) fn open_port(
    port: &Path,
    baud: u32,
) -> Result<Box<dyn serialport::SerialPort>, AcqError> {
    serialport::new(port.to_string_lossy(), baud)
        .timeout(Duration::from_millis(20))
        .open()
        .map_err(|e| AcqError::Open {
            port: port.display().to_string(),
            reason: e.to_string(),
        })
}

/// The loop's timing, from the reader's configuration.
#[derive(Debug, Clone, Copy)]
pub(super) struct LinkTiming {
    /// Keep trying to reopen the port after it goes away.
    pub reconnect: bool,
    pub reconnect_interval_s: f64,
    /// No bytes for this long while streaming: a stall (counted, warned once).
    pub stall_timeout_s: f64,
    /// No bytes for this long: the link is taken as lost (`None`: never, the
    /// port's own error says so).
    pub dropout_timeout_s: Option<f64>,
}

/// What a reader adds to the skeleton.
pub(super) trait SerialDevice {
    /// The open port with the device's decoder.
    type Link;
    type Control;
    type Stats;

    fn port(link: &mut Self::Link) -> &mut dyn serialport::SerialPort;
    /// Handles one control; `Some(stats)` ends the reader with them.
    fn on_control(
        &mut self,
        c: Self::Control,
        link: &mut Option<Self::Link>,
    ) -> Option<Self::Stats>;
    /// Stops streaming (keeping what was in flight) and returns the counts.
    fn stop(&mut self, link: Option<Self::Link>) -> Self::Stats;
    /// Bytes read from the port at `arrival_s`.
    fn on_bytes(&mut self, link: &mut Self::Link, bytes: &[u8], arrival_s: f64);
    /// The port went quiet for `stall_timeout_s` (the stall is counted already).
    fn on_stall(&mut self, link: &mut Self::Link);
    /// Reason given when the port hangs up.
    fn hung_up_reason(&self) -> &'static str;
    /// The link is gone: keep its counts and what it still held.
    fn on_link_lost(&mut self, link: Self::Link);
    /// The outage is recorded: tell the listeners.
    fn on_disconnected(&mut self, at_s: f64, reason: String);
    /// Opens the port again and redoes the handshake.
    fn reopen(&mut self) -> Option<Self::Link>;
    /// The link is back (the outage is closed already).
    fn on_reconnected(&mut self, at_s: f64);
    fn stalls(&mut self) -> &mut u64;
    fn outages(&mut self) -> &mut Vec<Outage>;
}

/// Runs a reader until it is told to stop (or `controls` closes).
pub(super) fn run<D: SerialDevice>(
    dev: &mut D,
    first: D::Link,
    timing: LinkTiming,
    clock: SessionClock,
    controls: &Receiver<D::Control>,
) -> D::Stats {
    let mut link = Some(first);
    let mut buf = [0u8; 4096];
    let mut last_bytes = Instant::now();
    let mut stalled = false;
    loop {
        // Controls first, so Stop is never starved by data.
        loop {
            match controls.try_recv() {
                Ok(c) => {
                    if let Some(stats) = dev.on_control(c, &mut link) {
                        return stats;
                    }
                }
                Err(TryRecvError::Disconnected) => return dev.stop(link.take()),
                Err(TryRecvError::Empty) => break,
            }
        }
        let Some(l) = link.as_mut() else {
            std::thread::sleep(Duration::from_secs_f64(timing.reconnect_interval_s));
            if timing.reconnect
                && let Some(new) = dev.reopen()
            {
                let at_s = clock.now_s();
                if let Some(o) = dev.outages().last_mut() {
                    o.reconnected_at_s = Some(at_s);
                }
                dev.on_reconnected(at_s);
                link = Some(new);
                last_bytes = Instant::now();
                stalled = false;
            }
            continue;
        };
        let lost_reason = match D::port(l).read(&mut buf) {
            Ok(0) => None,
            Ok(n) => {
                let arrival = clock.now_s();
                last_bytes = Instant::now();
                stalled = false;
                dev.on_bytes(l, &buf[..n], arrival);
                None
            }
            Err(e) if e.kind() == ErrorKind::TimedOut => {
                let quiet = last_bytes.elapsed().as_secs_f64();
                if !stalled && quiet > timing.stall_timeout_s {
                    stalled = true;
                    *dev.stalls() += 1;
                    dev.on_stall(l);
                }
                timing
                    .dropout_timeout_s
                    .is_some_and(|t| quiet > t)
                    .then(|| format!("silent for {quiet:.1} s (out of range?)"))
            }
            Err(e) => Some(match e.kind() {
                ErrorKind::BrokenPipe => dev.hung_up_reason().to_string(),
                _ => format!("read failed: {e}"),
            }),
        };
        if let Some(reason) = lost_reason
            && let Some(l) = link.take()
        {
            dev.on_link_lost(l);
            let at_s = clock.now_s();
            dev.outages().push(Outage {
                at_s,
                reason: reason.clone(),
                reconnected_at_s: None,
            });
            dev.on_disconnected(at_s, reason);
        }
    }
}
