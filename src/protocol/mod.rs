//! Wire protocols as pure codecs: bytes in, frames out, no I/O.

pub mod daq;
pub mod daq_device;
pub mod image;
pub mod shimmer;
