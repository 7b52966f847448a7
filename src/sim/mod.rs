//! The virtual swimmer and the simulated devices.

pub mod camera;
pub mod daq;
pub mod faults;
pub mod forward;
pub mod pty;
pub mod render;
pub mod shimmer;
pub mod swimmer;
