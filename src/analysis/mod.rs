//! Signal processing on recorded streams.

pub mod filter;
pub mod orientation;
pub mod quintic;
pub mod spline;
pub mod stats;
pub mod velocity;

/// moved: issue 14 re-export
pub mod imu_angles {
    pub use crate::model::imu_angles::*; // moved: issue 14 re-export
}
