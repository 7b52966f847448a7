//! poolside: acquisition and poolside feedback for swimming research.
//!
//! Modules follow the pipeline: [`clock`] → [`acquisition`] (device readers)
//! over [`protocol`] (pure codecs) → [`recorder`] and [`run`] (lifecycle,
//! storage, calibration, database) → [`analysis`] (filters, velocity,
//! statistics). [`sim`] holds the virtual swimmer and the device simulators
//! that speak the real protocols over pseudo-terminals.

// Numerical kernels index several arrays in step; iterator chains would
// hide the arithmetic.
#![allow(clippy::needless_range_loop)]

pub mod acquisition;
pub mod analysis;
pub mod bench;
pub mod bench_soak;
pub mod bench_validity;
pub mod body;
pub mod cli;
pub mod cli_solve;
pub mod cli_values;
pub mod clock;
pub mod demo;
pub mod files;
pub mod fuzz;
pub mod model;
pub mod plot_font;
pub mod protocol;
pub mod rng;
pub mod run;
pub mod sim;
pub mod solve_run;
pub mod station;
pub mod study;
pub mod text;
pub mod ui;
pub mod video;
