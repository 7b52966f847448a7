//! The camera: a named capture thread that stamps each frame on the session
//! clock and sends it, JPEG-compressed, over a bounded channel. The thread
//! runs a [`FrameSource`]: here the real camera (V4L2 on Linux through
//! `v4l2`, nokhwa elsewhere); the synthetic camera that films the virtual
//! swimmer is `sim::camera`'s. A missing or failing camera is an event in
//! plain words; the rest of the run goes on.

use crate::clock::SessionClock;
use crossbeam_channel::{Sender, TrySendError};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// One captured frame.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    /// Frames since the camera started (a gap means frames were dropped).
    pub index: u64,
    /// Session time the driver stamped (end of exposure + capture latency).
    pub t_s: f64,
    pub jpeg: Arc<Vec<u8>>,
    pub width: u32,
    pub height: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub source: String,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub format: String,
    /// The capture latency entered as a calibration value, if any.
    pub latency_calibration_ms: Option<f64>,
}

#[derive(Debug, Clone)]
pub enum CameraEvent {
    Started(CameraInfo),
    Frame(CameraFrame),
    /// Frames the source could not deliver in time.
    Dropped {
        at_s: f64,
        count: u64,
    },
    /// The camera stopped working; the run goes on without video.
    Failed {
        at_s: f64,
        message: String,
    },
}

/// Counts kept by the capture thread.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraStats {
    pub frames: u64,
    pub dropped: u64,
    /// Frames that arrived more than one period after their exposure.
    pub late: u64,
    /// Frames the recorder could not take (its queue was full).
    pub queue_full: u64,
}

/// What a capture thread runs: frames from one camera until `stop` is set,
/// as `Started`, `Frame`, `Dropped` and `Failed` events (sent with [`send`]).
pub trait FrameSource: Send + 'static {
    /// The capture thread's name.
    fn thread_name(&self) -> String;
    fn capture(
        self: Box<Self>,
        clock: SessionClock,
        events: Sender<CameraEvent>,
        stop: &AtomicBool,
    ) -> CameraStats;
}

/// A running capture thread.
pub struct CameraReader {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<CameraStats>>,
}

impl CameraReader {
    /// Starts the capture thread on `source`.
    pub fn start(
        source: impl FrameSource,
        clock: SessionClock,
        events: Sender<CameraEvent>,
    ) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let source = Box::new(source);
        let thread = std::thread::Builder::new()
            .name(source.thread_name())
            .spawn(move || source.capture(clock, events, &stop2))?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// A real camera by index. Opening happens on the thread; failure comes
    /// back as a `Failed` event.
    pub fn device(
        cfg: DeviceCameraConfig,
        clock: SessionClock,
        events: Sender<CameraEvent>,
    ) -> std::io::Result<Self> {
        Self::start(DeviceCamera(cfg), clock, events)
    }

    pub fn stop(mut self) -> CameraStats {
        self.finish()
    }

    fn finish(&mut self) -> CameraStats {
        self.stop.store(true, Ordering::SeqCst);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for CameraReader {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.finish();
        }
    }
}

/// Sends an event without blocking the camera.
pub fn send(events: &Sender<CameraEvent>, e: CameraEvent, stats: &mut CameraStats) {
    // Never block the camera on a slow consumer: a full queue is a drop,
    // counted, rather than a stall that would drop at the source anyway.
    if let Err(TrySendError::Full(_)) = events.try_send(e) {
        stats.queue_full += 1;
    }
}

/// A real camera's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DeviceCameraConfig {
    pub index: u32,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    /// Known capture latency (exposure end to dequeue), a calibration value.
    pub latency_s: f64,
    pub jpeg_quality: u8,
}

impl Default for DeviceCameraConfig {
    fn default() -> Self {
        Self {
            index: 0,
            width: 640,
            height: 480,
            fps: 50,
            latency_s: 0.0,
            jpeg_quality: 85,
        }
    }
}

/// Lists cameras: (index, name, description).
pub fn list_cameras() -> Result<Vec<(u32, String, String)>, String> {
    device::list()
}

// The real camera: V4L2 driven directly on Linux (no generated bindings,
// so no libclang at build time), nokhwa's native back ends elsewhere.
#[cfg(all(feature = "camera", target_os = "linux"))]
mod linux;
#[cfg(all(feature = "camera", target_os = "linux"))]
use linux as device;
#[cfg(all(feature = "camera", not(target_os = "linux")))]
mod native;
#[cfg(all(feature = "camera", target_os = "linux"))]
pub mod v4l2;
#[cfg(all(feature = "camera", not(target_os = "linux")))]
use native as device;

#[cfg(not(feature = "camera"))]
mod device {
    use super::*;

    pub fn list() -> Result<Vec<(u32, String, String)>, String> {
        Err("this poolside was built without camera support (feature `camera`)".into())
    }

    pub fn capture_loop(
        cfg: DeviceCameraConfig,
        clock: SessionClock,
        events: Sender<CameraEvent>,
        _stop: &AtomicBool,
    ) -> CameraStats {
        let mut stats = CameraStats::default();
        send(
            &events,
            CameraEvent::Failed {
                at_s: clock.now_s(),
                message: format!("camera {}: built without camera support", cfg.index),
            },
            &mut stats,
        );
        stats
    }
}

/// The real camera as a [`FrameSource`].
struct DeviceCamera(DeviceCameraConfig);

impl FrameSource for DeviceCamera {
    fn thread_name(&self) -> String {
        "camera-device".into()
    }

    fn capture(
        self: Box<Self>,
        clock: SessionClock,
        events: Sender<CameraEvent>,
        stop: &AtomicBool,
    ) -> CameraStats {
        device::capture_loop(self.0, clock, events, stop)
    }
}
