//! Signal processing on recorded streams.

pub mod filter;
pub mod orientation;
pub mod quintic;
pub mod spline;
pub mod stats;
pub mod velocity;
