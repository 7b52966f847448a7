//! The real camera on Linux: /dev/videoN through [`super::v4l2`], MJPEG
//! kept as it comes, YUYV compressed here. Frames are stamped with the
//! driver's timestamp and counted by its sequence numbers.

use super::v4l2::{self, Device, PIX_FMT_MJPEG, V4l2Error};
use super::*;
use crate::protocol::image::RgbImage;
use std::path::PathBuf;
use std::time::Duration;

/// Memory-mapped buffers: enough for a stalled consumer of ~80 ms at 50 fps.
const BUFFERS: u32 = 4;

pub fn device_path(index: u32) -> PathBuf {
    PathBuf::from(format!("/dev/video{index}"))
}

pub fn list() -> Result<Vec<(u32, String, String)>, String> {
    Ok(v4l2::list())
}

/// Opens and configures the camera; returns the stream and what it runs at.
fn start(
    cfg: &DeviceCameraConfig,
) -> Result<(v4l2::Stream, CameraInfo, v4l2::FrameFormat), V4l2Error> {
    let dev = Device::open(&device_path(cfg.index))?;
    let fmt = dev.set_format(cfg.width, cfg.height)?;
    let fps = dev.set_fps(cfg.fps)?.unwrap_or(cfg.fps as f64);
    let info = CameraInfo {
        source: format!("camera {}: {} ({})", cfg.index, dev.card, dev.driver),
        width: fmt.width,
        height: fmt.height,
        fps,
        format: v4l2::fourcc_name(fmt.fourcc),
        latency_calibration_ms: Some(cfg.latency_s * 1e3),
    };
    Ok((dev.stream(BUFFERS)?, info, fmt))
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
    let (mut stream, info, fmt) = match start(&cfg) {
        Ok(s) => s,
        Err(e) => {
            fail(&mut stats, format!("no camera {}: {e}", cfg.index));
            return stats;
        }
    };
    let (width, height, fourcc, stride) = (fmt.width, fmt.height, fmt.fourcc, fmt.stride);
    let period = 1.0 / info.fps.max(1.0);
    send(&events, CameraEvent::Started(info), &mut stats);
    let mut last_seq: Option<u32> = None;
    let mut index = 0u64;
    while !stop.load(Ordering::SeqCst) {
        let got = stream.next(Duration::from_millis(200), |data, meta| {
            let now_s = clock.now_s();
            // The driver's stamp, moved onto session time (both are
            // CLOCK_MONOTONIC); the dequeue time if the driver has none.
            let stamped_s = meta.monotonic.map_or(now_s, |ts| {
                now_s - v4l2::monotonic_now().saturating_sub(ts).as_secs_f64()
            });
            let jpeg = if meta.error {
                None
            } else if fourcc == PIX_FMT_MJPEG {
                Some(Ok(data.to_vec()))
            } else {
                Some(
                    v4l2::tight_yuyv(width as usize, height as usize, stride as usize, data)
                        .ok_or_else(|| {
                            format!(
                                "a YUYV frame of {} bytes is short of {width}×{height}",
                                data.len()
                            )
                        })
                        .and_then(|tight| {
                            RgbImage::from_yuyv(width as usize, height as usize, &tight)
                                .and_then(|img| img.encode_jpeg(cfg.jpeg_quality))
                                .map_err(|e| e.to_string())
                        }),
                )
            };
            (meta.sequence, stamped_s, now_s, jpeg)
        });
        let (seq, stamped_s, now_s, jpeg) = match got {
            Ok(Some(f)) => f,
            Ok(None) => continue,
            Err(e) => {
                fail(
                    &mut stats,
                    format!("camera {} failed mid-run: {e}", cfg.index),
                );
                break;
            }
        };
        let t_s = stamped_s - cfg.latency_s;
        if let Some(last) = last_seq {
            let gap = seq.wrapping_sub(last).wrapping_sub(1) as u64;
            // A sequence that went backwards (a driver restart) is no gap.
            if gap > 0 && gap < u32::MAX as u64 / 2 {
                stats.dropped += gap;
                index += gap;
                send(
                    &events,
                    CameraEvent::Dropped {
                        at_s: t_s,
                        count: gap,
                    },
                    &mut stats,
                );
            }
        }
        last_seq = Some(seq);
        if now_s - stamped_s > period {
            stats.late += 1;
        }
        let jpeg = match jpeg {
            Some(Ok(j)) => j,
            Some(Err(message)) => {
                fail(&mut stats, message);
                break;
            }
            // Damaged in the driver: a dropped frame, not a failure.
            None => {
                stats.dropped += 1;
                send(
                    &events,
                    CameraEvent::Dropped {
                        at_s: t_s,
                        count: 1,
                    },
                    &mut stats,
                );
                index += 1;
                continue;
            }
        };
        stats.frames += 1;
        send(
            &events,
            CameraEvent::Frame(CameraFrame {
                index,
                t_s,
                jpeg: Arc::new(jpeg),
                width,
                height,
            }),
            &mut stats,
        );
        index += 1;
    }
    stats
}
