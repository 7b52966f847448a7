//! The station: the devices' readers brought together while the operator
//! works. [`recorder`] owns the DAQ and the camera and writes their
//! streams, [`imu`] records the IMUs, [`controller`] is the run's state
//! machine (zero, arm, trigger, record, stop, calibrate), [`finish`]
//! derives and checks a stopped or interrupted run (it needs the video),
//! [`verify`] checks that a run's files agree, and [`config`] is the one
//! recipe that starts a station, used by the command line and the app.

pub mod config;
pub mod controller;
pub mod finish;
pub mod imu;
pub mod recorder;
pub mod verify;

use crate::run::disk::WriteFailure;

/// The first write failure of a run from the recorder or the IMUs; an
/// IMU failure is passed on to the recorder, which cuts its streams too.
pub fn poll_failure(
    station: &recorder::Station,
    imu: Option<&imu::ImuRecorder>,
) -> Option<WriteFailure> {
    if let Some(f) = station.write_failure() {
        return Some(f);
    }
    let f = imu.and_then(|r| r.alarm.get())?;
    station.report_failure(f.clone());
    Some(f)
}
