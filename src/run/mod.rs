//! Runs: folders and files, their states, calibration, the database.

pub mod calibration;
pub mod controller;
pub mod db;
pub mod disk;
pub mod files;
pub mod imu;
pub mod layout;
pub mod signals;
pub mod state;
pub mod store;
