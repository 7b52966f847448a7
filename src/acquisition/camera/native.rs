//! The real camera outside Linux, through nokhwa's native back ends
//! (AVFoundation, Media Foundation). Not built on Linux, where
//! `linux.rs` drives V4L2 itself; not compiled on this project's CI.

use super::*;
use crate::protocol::image::RgbImage;
use nokhwa::Camera;
use nokhwa::pixel_format::RgbFormat;
use nokhwa::utils::{
    ApiBackend, CameraFormat, CameraIndex, FrameFormat, RequestedFormat, RequestedFormatType,
    Resolution,
};

pub fn list() -> Result<Vec<(u32, String, String)>, String> {
    let cams = nokhwa::query(ApiBackend::Auto).map_err(|e| e.to_string())?;
    Ok(cams
        .iter()
        .map(|c| {
            let idx = match c.index() {
                CameraIndex::Index(i) => *i,
                CameraIndex::String(_) => 0,
            };
            (idx, c.human_name(), c.description().to_string())
        })
        .collect())
}

pub fn capture_loop(
    cfg: DeviceCameraConfig,
    clock: SessionClock,
    events: Sender<CameraEvent>,
    stop: &AtomicBool,
) -> CameraStats {
    let mut stats = CameraStats::default();
    let fail = |stats: &mut CameraStats, message: String| {
        send(
            &events,
            CameraEvent::Failed {
                at_s: clock.now_s(),
                message,
            },
            stats,
        );
    };
    let want = CameraFormat::new(
        Resolution::new(cfg.width, cfg.height),
        FrameFormat::MJPEG,
        cfg.fps,
    );
    let fmt = RequestedFormat::new::<RgbFormat>(RequestedFormatType::Closest(want));
    let mut cam = match Camera::new(CameraIndex::Index(cfg.index), fmt) {
        Ok(c) => c,
        Err(e) => {
            fail(&mut stats, format!("no camera {}: {e}", cfg.index));
            return stats;
        }
    };
    if let Err(e) = cam.open_stream() {
        fail(
            &mut stats,
            format!("camera {} would not stream: {e}", cfg.index),
        );
        return stats;
    }
    let f = cam.camera_format();
    send(
        &events,
        CameraEvent::Started(CameraInfo {
            source: format!("camera {}: {}", cfg.index, cam.info().human_name()),
            width: f.resolution().width(),
            height: f.resolution().height(),
            fps: f.frame_rate() as f64,
            format: format!("{:?}", f.format()),
            latency_calibration_ms: Some(cfg.latency_s * 1e3),
        }),
        &mut stats,
    );
    let period = 1.0 / f.frame_rate().max(1) as f64;
    let mut last_t: Option<f64> = None;
    let mut index = 0u64;
    while !stop.load(Ordering::SeqCst) {
        let buf = match cam.frame() {
            Ok(b) => b,
            Err(e) => {
                fail(
                    &mut stats,
                    format!("camera {} failed mid-run: {e}", cfg.index),
                );
                break;
            }
        };
        // Stamped at dequeue: the driver's own timestamp is not exposed
        // by nokhwa, so the latency calibration value is subtracted.
        let t_s = clock.now_s() - cfg.latency_s;
        if let Some(lt) = last_t {
            let gap = ((t_s - lt) / period).round() as i64 - 1;
            if gap > 0 {
                stats.dropped += gap as u64;
                index += gap as u64;
                send(
                    &events,
                    CameraEvent::Dropped {
                        at_s: t_s,
                        count: gap as u64,
                    },
                    &mut stats,
                );
            }
        }
        last_t = Some(t_s);
        let res = buf.resolution();
        let jpeg = match buf.source_frame_format() {
            FrameFormat::MJPEG => buf.buffer().to_vec(),
            FrameFormat::YUYV => {
                match RgbImage::from_yuyv(res.width() as usize, res.height() as usize, buf.buffer())
                    .and_then(|img| img.encode_jpeg(cfg.jpeg_quality))
                {
                    Ok(j) => j,
                    Err(e) => {
                        fail(&mut stats, e.to_string());
                        break;
                    }
                }
            }
            FrameFormat::RAWRGB => match RgbImage::from_raw(
                res.width() as usize,
                res.height() as usize,
                buf.buffer().to_vec(),
            )
            .and_then(|img| img.encode_jpeg(cfg.jpeg_quality))
            {
                Ok(j) => j,
                Err(e) => {
                    fail(&mut stats, e.to_string());
                    break;
                }
            },
            other => {
                fail(
                    &mut stats,
                    format!("camera format {other:?} is not supported (use MJPEG or YUYV)"),
                );
                break;
            }
        };
        stats.frames += 1;
        send(
            &events,
            CameraEvent::Frame(CameraFrame {
                index,
                t_s,
                jpeg: Arc::new(jpeg),
                width: res.width(),
                height: res.height(),
            }),
            &mut stats,
        );
        index += 1;
    }
    let _ = cam.stop_stream();
    stats
}
