//! One recipe for the station: [`StationConfig`] (plain data, no command
//! line) and [`build`], which opens the session, picks the calibration,
//! starts the DAQ reader and the camera and hands back the
//! [`RunController`]. `poolside record` converts its options into a
//! `StationConfig`; the app's rig fills one from its settings; a simulated
//! rig (`demo`) passes its device paths and its synthetic camera in.

use super::controller::RunController;
use super::recorder::Station;
use crate::acquisition::camera::{CameraEvent, CameraReader, DeviceCameraConfig};
use crate::acquisition::daq::DaqReaderConfig;
use crate::acquisition::units::{DaqUnits, ForceCalibration};
use crate::clock::SessionClock;
use crate::run::store::{CalibrationRef, SessionDir};
use crossbeam_channel::Sender;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The camera a station records from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraConfig {
    /// Record video at all.
    pub enabled: bool,
    /// A real camera by index; `None`: the camera [`build`] is handed (the
    /// demo's synthetic one), if any.
    pub device_index: Option<u32>,
    pub fps: f64,
    pub width_px: u32,
    pub height_px: u32,
    /// Capture latency: a real camera's known latency (a calibration
    /// value), or the synthetic camera's true one; `None`: 0 for a device.
    pub latency_ms: Option<f64>,
}

impl Default for CameraConfig {
    /// As `poolside record` has it when no camera option is typed (a test
    /// in `cli` holds the two together).
    fn default() -> Self {
        Self {
            enabled: true,
            device_index: None,
            fps: 50.0,
            width_px: 640,
            height_px: 480,
            latency_ms: None,
        }
    }
}

/// Everything [`build`] needs to start a station.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StationConfig {
    /// Session folder, created if missing.
    pub session: PathBuf,
    /// A calibration file; `None`: the session's newest, else nominal gains.
    pub calibration_file: Option<PathBuf>,
    pub daq_port: PathBuf,
    pub daq_rate_hz: u16,
    pub camera: CameraConfig,
}

/// A camera the station does not open itself (the demo's synthetic one),
/// started on the station's clock and frame channel; `Err` is the message
/// for the operator.
pub type CameraStarter<'a> = Box<
    dyn FnOnce(&CameraConfig, SessionClock, Sender<CameraEvent>) -> Result<CameraReader, String>
        + 'a,
>;

/// A started station: its controller and the calibration it started with.
pub struct Built {
    pub controller: RunController,
    pub calibration: CalibrationRef,
}

/// Starts the station `cfg` describes; `other_camera` is used when the
/// camera is enabled and no device index is given.
pub fn build(cfg: &StationConfig, other_camera: Option<CameraStarter>) -> Result<Built, String> {
    let session = SessionDir::open_or_create(&cfg.session).map_err(|e| e.to_string())?;
    let (units, calibration) = choose_calibration(&session, cfg.calibration_file.as_ref())?;
    let reader = DaqReaderConfig {
        port: cfg.daq_port.clone(),
        rate_hz: cfg.daq_rate_hz,
        ..Default::default()
    };
    let mut station =
        Station::start(SessionClock::start(), reader, units).map_err(|e| format!("DAQ: {e}"))?;
    start_camera(&cfg.camera, other_camera, &mut station)?;
    Ok(Built {
        controller: RunController::new(station, session, calibration.clone()),
        calibration,
    })
}

/// The units a run starts with: a named file, the session's newest
/// calibration, or nominal gains (flagged).
pub fn choose_calibration(
    session: &SessionDir,
    file: Option<&PathBuf>,
) -> Result<(DaqUnits, CalibrationRef), String> {
    let (cal, source) = match file {
        Some(p) => (
            ForceCalibration::load(p).map_err(|e| e.to_string())?,
            p.display().to_string(),
        ),
        None => match ForceCalibration::latest_in(&session.path) {
            Some((p, c)) => (c, p.display().to_string()),
            None => (
                ForceCalibration::nominal(),
                "nominal (no calibration in this session)".into(),
            ),
        },
    };
    let r = CalibrationRef {
        id: cal.id.clone(),
        source,
        nominal: cal.nominal,
    };
    Ok((
        DaqUnits {
            force: cal,
            ..Default::default()
        },
        r,
    ))
}

/// Starts the camera `c` asks for: a real one by index, the one handed in,
/// or none. (The messages name the command line's options, which set
/// these fields.)
fn start_camera(
    c: &CameraConfig,
    other: Option<CameraStarter>,
    station: &mut Station,
) -> Result<(), String> {
    if !c.enabled {
        return Ok(());
    }
    if !(c.fps > 0.0 && c.fps <= 240.0) {
        return Err(format!("--fps must be between 0 and 240, got {}", c.fps));
    }
    let clock = station.clock;
    let cam = if let Some(index) = c.device_index {
        CameraReader::device(
            DeviceCameraConfig {
                index,
                width: c.width_px,
                height: c.height_px,
                fps: c.fps.round() as u32,
                latency_s: c.latency_ms.unwrap_or(0.0) * 1e-3,
                ..Default::default()
            },
            clock,
            station.camera_sender(),
        )
        .map_err(|e| camera_thread_error(&e))?
    } else if let Some(start) = other {
        start(c, clock, station.camera_sender())?
    } else {
        return Ok(());
    };
    station.attach_camera(cam);
    Ok(())
}

/// The message when a camera's thread does not start.
pub fn camera_thread_error(e: &std::io::Error) -> String {
    format!("could not start the camera thread: {e}")
}
