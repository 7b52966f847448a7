//! The run folder's layout: every file name and CSV header in one place,
//! read by the writers (station) and the readers (run, solve, ui) alike.
//!
//! Layout (after iDAQ, thesis appendix D):
//! ```text
//! <data root>/poolside.sqlite                   index of every session and run
//! <data root>/YYYY-MM-DD_<session>/             session folder
//!     calibration/calib_<stamp>.json            force calibrations, reusable
//!     YYYY-Month-DD_Athlete_<ID>_<NNN>/         one run; NNN per day, never reused
//!         run.json                              metadata and figures, written atomically
//!         run.lock                              held while recording
//!         daq.csv                               raw stream, appended while recording
//!         events.csv                            LED, disconnects, warnings, appended
//!         signals.csv                           velocity, distance, forces (at Stop)
//!         calibration.json                      copy of the calibration used
//!         video.avi, video_frames.csv           MJPEG video and its frame times
//!         imu_<segment>.csv, imu_angles.csv, imu.json   IMUs (see run::imu)
//! ```

/// A run's video (MJPEG in AVI) and its frame times.
pub const VIDEO_FILE: &str = "video.avi";
pub const VIDEO_FRAMES_FILE: &str = "video_frames.csv";
pub const VIDEO_FRAMES_HEADER: &str = "frame,camera_index,t_s";

pub const RUN_SCHEMA: &str = "poolside.run";
pub const RUN_VERSION: u32 = 1;
pub const DAQ_FILE: &str = "daq.csv";
pub const EVENTS_FILE: &str = "events.csv";
pub const SIGNALS_FILE: &str = "signals.csv";
pub const RUN_FILE: &str = "run.json";
pub const LOCK_FILE: &str = "run.lock";
/// The session's run counter (numbers are never reused).
pub const COUNTER_FILE: &str = ".poolside-runs.json";

pub const DAQ_HEADER: &str = "seq,device_s,arrival_s,t_s,encoder_counts,force1_counts,force2_counts,force3_counts,led,line_m,force1_n,force2_n,force3_n,a0_counts,a1_counts,a2_counts,a3_counts,a4_counts,a5_counts,a6_counts,a7_counts";
pub const SIGNALS_HEADER: &str =
    "t_s,line_m,distance_m,velocity_m_s,force1_n,force2_n,force3_n,force_total_n,led";
pub const EVENTS_HEADER: &str = "t_s,kind,detail";
