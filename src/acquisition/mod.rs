//! Devices: reader threads that own a port each and send stamped samples
//! over bounded channels.

pub mod camera;
pub mod daq;
pub mod daq_checks;
pub mod serial_reader;
pub mod shimmer;
pub mod units;

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum AcqError {
    #[error("cannot open {port}: {reason}")]
    Open { port: String, reason: String },
    #[error("the device did not answer {command}")]
    NoReply { command: String },
    #[error("the device refused {command} (status {status})")]
    Refused { command: String, status: u8 },
    #[error("protocol error: {0}")]
    Protocol(String),
    #[error("port I/O failed: {0}")]
    Io(String),
    #[error("could not start a reader thread: {0}")]
    Thread(String),
}
