//! Runs: folders and files, their states, calibration, the database,
//! the typed results record.

pub mod annotations;
pub mod calibration;
pub mod daq_flags;
pub mod db;
pub mod disk;
pub mod frame_time;
pub mod imu;
pub mod layout;
pub mod results;
pub mod signals;
pub mod state;
pub mod store;
