//! The synthetic camera: films the virtual swimmer with [`super::render`]
//! (motion blur, interlacing, sensor noise, the sync LED as the simulated DAQ
//! box lights it), delivers frames on a camera's schedule with a driver's
//! queue, and drops frames as a real camera would ([`FrameDropper`]). It is a
//! [`FrameSource`] for the acquisition's capture thread.

use super::daq::LedLine;
use super::render::{self, RenderSettings};
use super::swimmer::{SwimmerParams, VirtualSwimmer};
use crate::acquisition::camera::{
    CameraEvent, CameraFrame, CameraInfo, CameraStats, FrameSource, send,
};
use crate::clock::SessionClock;
use crate::protocol::image::RgbImage;
use crate::rng::Rng;
use crossbeam_channel::Sender;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Frames a V4L2-style driver holds for a consumer that falls behind.
const DRIVER_BUFFERS: u64 = 8;

/// The synthetic camera's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SyntheticCameraConfig {
    pub fps: f64,
    /// Exposure end to the driver's timestamp.
    pub latency_s: f64,
    pub render: RenderSettings,
    pub jpeg_quality: u8,
    pub seed: u64,
    /// Share of frames never delivered (0 to 0.9), on top of any the
    /// machine's own load drops: as a real camera drops them, the frame is
    /// not rendered, counted as dropped, and its index and timestamp are
    /// skipped. Seeded by `seed`, so a run's drops repeat.
    pub drop_rate: f64,
    /// Longest run of consecutive dropped frames (≥ 1): half the runs are
    /// single frames, the rest 2 to this many, uniformly.
    pub drop_max_run: u32,
}

impl Default for SyntheticCameraConfig {
    fn default() -> Self {
        Self {
            fps: 50.0,
            latency_s: 0.037,
            render: RenderSettings::default(),
            jpeg_quality: 85,
            seed: 1,
            drop_rate: 0.0,
            drop_max_run: 1,
        }
    }
}

/// Decides which frames a camera loses: runs of 1 (half of them) or 2 to
/// `max_run` frames, started so that `rate` of all frames are dropped on
/// average. A run is followed by at least one delivered frame (so runs do
/// not merge past `max_run`), then each frame starts a run with
/// probability q: with mean run length L̄ a cycle holds L̄ dropped and
/// 1/q delivered frames on average, so q = r / (L̄(1 − r)).
#[derive(Debug, Clone)]
pub struct FrameDropper {
    rng: Rng,
    start_p: f64,
    max_run: u32,
    left: u32,
    /// A run just ended: the next frame is delivered.
    after_run: bool,
}

impl FrameDropper {
    pub fn new(rate: f64, max_run: u32, seed: u64) -> Self {
        let rate = if rate.is_finite() {
            rate.clamp(0.0, 0.9)
        } else {
            0.0
        };
        let max_run = max_run.max(1);
        let mean = if max_run == 1 {
            1.0
        } else {
            0.5 + 0.5 * (2.0 + max_run as f64) / 2.0
        };
        Self {
            rng: Rng::new(seed).fork(0xD209),
            start_p: rate / (mean * (1.0 - rate)),
            max_run,
            left: 0,
            after_run: false,
        }
    }

    /// Whether the next frame is dropped.
    pub fn drop_next(&mut self) -> bool {
        if self.after_run {
            self.after_run = false;
            return false;
        }
        if self.left == 0 && self.start_p > 0.0 && self.rng.chance(self.start_p) {
            self.left = if self.max_run == 1 || self.rng.chance(0.5) {
                1
            } else {
                let extra = (self.rng.uniform() * (self.max_run - 1) as f64) as u32;
                (2 + extra).min(self.max_run)
            };
        }
        if self.left > 0 {
            self.left -= 1;
            self.after_run = self.left == 0;
            true
        } else {
            false
        }
    }
}

/// The synthetic camera: films `swimmer` whose time zero is `start`, with
/// the LED as `led` reports it.
pub struct SyntheticCamera {
    pub cfg: SyntheticCameraConfig,
    pub swimmer: SwimmerParams,
    pub start: Instant,
    pub led: Arc<LedLine>,
}

impl FrameSource for SyntheticCamera {
    fn thread_name(&self) -> String {
        "camera-synthetic".into()
    }

    fn capture(
        self: Box<Self>,
        clock: SessionClock,
        events: Sender<CameraEvent>,
        stop: &AtomicBool,
    ) -> CameraStats {
        let s = *self;
        synthetic_loop(
            s.cfg,
            VirtualSwimmer::new(s.swimmer),
            s.start,
            s.led,
            clock,
            events,
            stop,
        )
    }
}

/// Renders one exposure: with motion blur the sensor integrates the scene
/// over the shutter time; interlacing exposes even and odd lines half a
/// frame apart; the LED shows the lit fraction of each exposure.
fn expose(
    sw: &VirtualSwimmer,
    cfg: &SyntheticCameraConfig,
    end_s: f64,
    led: &LedLine,
    rng: &mut Rng,
    scratch: &mut render::ExposureScratch,
    out: &mut RgbImage,
) {
    let period = 1.0 / cfg.fps;
    let r = &cfg.render;
    let fields: &[(f64, f64)] = if r.interlaced {
        &[(end_s - period / 2.0, period / 2.0), (end_s, period / 2.0)]
    } else {
        &[(end_s, period)]
    };
    let mut field_imgs = Vec::with_capacity(2);
    for &(field_end, field_period) in fields {
        let (a, b) = render::exposure_window(field_end, field_period, r);
        let f = if r.led_visible {
            led.lit_fraction(a, b)
        } else {
            0.0
        };
        let mut img = RgbImage::new(r.width, r.height);
        render::render_exposure(sw, a, b, f, r, scratch, &mut img);
        field_imgs.push(img);
    }
    if r.interlaced {
        render::interlace(&field_imgs[0], &field_imgs[1], out);
    } else {
        *out = field_imgs.pop().expect("one field");
    }
    render::add_noise(out, r.noise_sd, rng);
}

fn synthetic_loop(
    cfg: SyntheticCameraConfig,
    sw: VirtualSwimmer,
    start: Instant,
    led: Arc<LedLine>,
    clock: SessionClock,
    events: Sender<CameraEvent>,
    stop: &AtomicBool,
) -> CameraStats {
    let mut stats = CameraStats::default();
    let period = 1.0 / cfg.fps;
    let r = &cfg.render;
    send(
        &events,
        CameraEvent::Started(CameraInfo {
            source: "synthetic".into(),
            width: r.width as u32,
            height: r.height as u32,
            fps: cfg.fps,
            format: format!(
                "rendered{}{}",
                if r.interlaced { ", interlaced" } else { "" },
                if r.motion_blur { ", motion blur" } else { "" }
            ),
            latency_calibration_ms: Some(cfg.latency_s * 1e3),
        }),
        &mut stats,
    );
    let mut rng = Rng::new(cfg.seed).fork(0xCA3);
    let mut dropper = FrameDropper::new(cfg.drop_rate, cfg.drop_max_run, cfg.seed);
    let mut img = RgbImage::new(r.width, r.height);
    let mut scratch = render::ExposureScratch::default();
    // Exposure k ends at (k + 1) · period in swimmer time.
    let first = (start.elapsed().as_secs_f64() / period).ceil() as u64;
    let mut k = first;
    while !stop.load(Ordering::SeqCst) {
        let end_s = (k + 1) as f64 * period;
        let deliver = start + Duration::from_secs_f64(end_s + cfg.latency_s);
        let now = Instant::now();
        if deliver > now {
            std::thread::sleep((deliver - now).min(Duration::from_millis(50)));
            continue;
        }
        // A driver queues a few buffers: a late consumer gets late frames,
        // and only past the queue are frames lost (counted).
        let behind = (now - deliver).as_secs_f64();
        if behind > DRIVER_BUFFERS as f64 * period {
            let skip = (behind / period).floor() as u64 - DRIVER_BUFFERS / 2;
            stats.dropped += skip;
            send(
                &events,
                CameraEvent::Dropped {
                    at_s: clock.now_s(),
                    count: skip,
                },
                &mut stats,
            );
            k += skip;
            continue;
        }
        if dropper.drop_next() {
            stats.dropped += 1;
            send(
                &events,
                CameraEvent::Dropped {
                    at_s: clock.at_s(deliver),
                    count: 1,
                },
                &mut stats,
            );
            k += 1;
            continue;
        }
        expose(&sw, &cfg, end_s, &led, &mut rng, &mut scratch, &mut img);
        let jpeg = match img.encode_jpeg(cfg.jpeg_quality) {
            Ok(j) => j,
            Err(e) => {
                send(
                    &events,
                    CameraEvent::Failed {
                        at_s: clock.now_s(),
                        message: e.to_string(),
                    },
                    &mut stats,
                );
                break;
            }
        };
        if Instant::now().duration_since(deliver).as_secs_f64() > period {
            stats.late += 1;
        }
        stats.frames += 1;
        send(
            &events,
            CameraEvent::Frame(CameraFrame {
                index: k - first,
                // The driver's timestamp: exposure end plus latency.
                t_s: clock.at_s(deliver),
                jpeg: Arc::new(jpeg),
                width: r.width as u32,
                height: r.height as u32,
            }),
            &mut stats,
        );
        k += 1;
    }
    stats
}

#[cfg(test)]
mod tests {
    use super::FrameDropper;

    /// The dropped share and the run lengths are what was asked, and the
    /// same seed drops the same frames.
    #[test]
    fn frame_dropper_rate_runs_and_repeatability() {
        let n = 200_000;
        let mut d = FrameDropper::new(0.15, 15, 3);
        let seq: Vec<bool> = (0..n).map(|_| d.drop_next()).collect();
        let share = seq.iter().filter(|&&x| x).count() as f64 / n as f64;
        let mut runs = Vec::new();
        let mut r = 0;
        for &x in &seq {
            if x {
                r += 1;
            } else if r > 0 {
                runs.push(r);
                r = 0;
            }
        }
        let singles = runs.iter().filter(|&&r| r == 1).count() as f64 / runs.len() as f64;
        println!(
            "share {share:.4}, runs {}, singles {singles:.3}, longest {:?}",
            runs.len(),
            runs.iter().max()
        );
        // ~6000 runs: the share's sampling error is about 2 % of 0.15.
        assert!((share - 0.15).abs() < 0.01, "{share}");
        assert_eq!(runs.iter().max(), Some(&15));
        assert!((singles - 0.5).abs() < 0.03, "{singles}");
        let mut e = FrameDropper::new(0.15, 15, 3);
        assert!(seq.iter().take(1000).all(|&x| x == e.drop_next()));
        assert!(!(0..1000).any(|_| FrameDropper::new(0.0, 15, 3).drop_next()));
    }
}
