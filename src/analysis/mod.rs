//! Signal processing on recorded streams.

pub mod filter;
pub mod imu_angles;
pub mod orientation;
pub mod quintic;
pub mod spline;
pub mod stats;
pub mod velocity;
