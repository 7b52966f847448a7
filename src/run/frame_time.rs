//! A video frame's time on the session (DAQ) clock: the one rule for the
//! feedback video, the digitiser and the solver.
//!
//! A stamp in `video_frames.csv` is the session time the camera reader gave
//! the frame. The synthetic camera stamps as a V4L2 driver does (exposure
//! end + capture latency); the device camera is stamped at dequeue and its
//! reader takes the latency calibration out there (`acquisition::camera`).
//! The LED check measures stamp − exposure end on the DAQ clock, so when
//! sync is verified its offset is what a stamp loses, whatever the camera.
//! When it is not, a stamp loses the latency still in it: the calibration
//! for a camera that stamps like a driver, nothing for the device camera
//! (subtracting the calibration again would count it twice).

use super::store::{RunMeta, VideoInfo};

/// The device camera's source names start so (`acquisition::camera`).
const DEVICE_CAMERA_SOURCE: &str = "camera ";

/// Where the offset of a run's frame stamps came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OffsetSource {
    /// The LED check's mean offset (sync verified).
    Led,
    /// The camera's latency calibration (sync not verified).
    LatencyCalibration,
    /// Sync not verified and the stamps already hold no latency: the device
    /// camera took its calibration out when stamping.
    TakenOutWhenStamped { latency_calibration_s: f64 },
}

/// How a run's frame stamps map onto the session clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameClock {
    /// Stamp − exposure end on the session clock, seconds.
    pub offset_s: f64,
    pub source: OffsetSource,
}

impl FrameClock {
    /// The rule for a run, from its sync check and video record.
    pub fn of_run(meta: &RunMeta) -> Self {
        if meta.sync.verified {
            return Self {
                offset_s: meta.sync.offset_mean_ms.unwrap_or(0.0) * 1e-3,
                source: OffsetSource::Led,
            };
        }
        let video = meta.video.as_ref();
        let latency_s = video.and_then(|v| v.latency_calibration_ms).unwrap_or(0.0) * 1e-3;
        if video.is_some_and(stamped_without_latency) {
            Self {
                offset_s: 0.0,
                source: OffsetSource::TakenOutWhenStamped {
                    latency_calibration_s: latency_s,
                },
            }
        } else {
            Self {
                offset_s: latency_s,
                source: OffsetSource::LatencyCalibration,
            }
        }
    }

    /// The end of the frame's exposure on the session clock (playback and
    /// the digitiser show a frame at this time).
    pub fn exposure_end_s(&self, stamp_s: f64) -> f64 {
        stamp_s - self.offset_s
    }

    /// The middle of the frame's exposure on the session clock, the
    /// shutter open for one frame period at `fps` (the tracker's points are
    /// where the marker was on average over the exposure).
    pub fn mid_exposure_s(&self, stamp_s: f64, fps: f64) -> f64 {
        self.exposure_end_s(stamp_s) - 0.5 / fps
    }
}

/// The device camera's reader subtracts its latency calibration when it
/// stamps a frame.
fn stamped_without_latency(video: &VideoInfo) -> bool {
    video.source.starts_with(DEVICE_CAMERA_SOURCE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::store::SyncCheck;

    fn run(verified: bool, source: &str) -> RunMeta {
        RunMeta {
            sync: SyncCheck {
                verified,
                offset_mean_ms: Some(36.5),
                ..Default::default()
            },
            video: Some(VideoInfo {
                source: source.into(),
                latency_calibration_ms: Some(37.0),
                ..Default::default()
            }),
            ..Default::default()
        }
    }

    #[test]
    fn latency_is_taken_out_once() {
        // Verified: the LED's offset, whatever the camera.
        for source in ["synthetic", "camera 0: USB"] {
            let c = FrameClock::of_run(&run(true, source));
            assert!((c.exposure_end_s(1.0) - 0.9635).abs() < 1e-12);
            assert_eq!(c.source, OffsetSource::Led);
        }
        // Not verified: a driver-style stamp loses the calibration...
        let c = FrameClock::of_run(&run(false, "synthetic"));
        assert!((c.exposure_end_s(1.0) - 0.963).abs() < 1e-12);
        assert!((c.mid_exposure_s(1.0, 50.0) - 0.953).abs() < 1e-12);
        // ...the device camera's stamps already lost it.
        let c = FrameClock::of_run(&run(false, "camera 0: USB"));
        assert_eq!(c.exposure_end_s(1.0), 1.0);
        assert!(matches!(
            c.source,
            OffsetSource::TakenOutWhenStamped { latency_calibration_s } if (latency_calibration_s - 0.037).abs() < 1e-12
        ));
        // No video record: nothing to take out.
        let m = RunMeta::default();
        assert_eq!(FrameClock::of_run(&m).exposure_end_s(2.0), 2.0);
    }
}
