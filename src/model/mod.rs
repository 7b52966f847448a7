//! Models as pure stages (no run-folder I/O): kinematics from points, the
//! body's depth profile, Lighthill elongated-body thrust, the solver chain,
//! the digitiser's data, muscle recruitment, the musculoskeletal model and
//! its residual reduction. Solving saved runs and the background solver
//! queue are `crate::solve_run`'s.

pub mod body;
pub mod chain;
pub mod digitise;
pub mod imu_angles;
pub mod kinematics;
pub mod lighthill;
pub mod musculoskeletal;
pub mod quality;
pub mod recruitment;
pub mod residual_reduction;
