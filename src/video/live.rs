//! Analysis of the video while it is recorded, so that Stop is followed by
//! results within a second: each frame the recorder writes is decoded once,
//! on a thread of its own, into the LED check's block brightness and the
//! tracker's marker detection. At Stop the recorder hands the figures to a
//! small registry keyed by the run folder; the LED check and the solver
//! take frames from there and decode only those that are missing (the
//! analyser skips frames when it falls behind, and nothing here is needed
//! for a correct result: only for a fast one).

use super::led::{LedCheckSettings, block_means};
use super::tracking::{Detection, TrackerSettings, detect};
use crossbeam_channel::{Sender, TrySendError, bounded};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Frames waiting for the analyser (about 0.6 s at 50 fps): beyond this it
/// skips frames rather than hold the recorder up.
const QUEUE: usize = 32;
/// Runs kept in the registry (the app solves the newest; older ones are
/// solved from the files).
const KEPT_RUNS: usize = 4;

/// Per frame block brightness, and the grid of blocks.
pub type LedSeries = (Vec<Vec<f32>>, (usize, usize));

/// What the analyser found in one frame.
#[derive(Debug, Clone)]
pub struct FrameFigures {
    /// Block brightness for the LED check ([`block_means`]).
    pub led_blocks: Vec<f32>,
    /// The grid of blocks.
    pub grid: (usize, usize),
    pub detection: Detection,
}

/// A run's frames as analysed while recording (index = frame in the AVI).
#[derive(Debug, Clone, Default)]
pub struct LiveFrames {
    pub frames: Vec<Option<FrameFigures>>,
    /// The settings the figures were made with: others need their own.
    pub led_block_px: usize,
    pub tracker: TrackerSettings,
    /// Frames the analyser skipped because it was behind.
    pub skipped: usize,
}

impl LiveFrames {
    pub fn analysed(&self) -> usize {
        self.frames.iter().filter(|f| f.is_some()).count()
    }

    /// Frame `i`'s detection, if it was made with `tracker`'s settings.
    pub fn detection(&self, i: usize, tracker: &TrackerSettings) -> Option<&Detection> {
        if !same_detection_settings(&self.tracker, tracker) {
            return None;
        }
        self.frames.get(i)?.as_ref().map(|f| &f.detection)
    }

    /// The LED check's series for frames `0..n`: the brightness measured
    /// while recording, and `decode` for the frames the analyser skipped.
    /// None when the figures were made with other settings, or a skipped
    /// frame cannot be decoded (the full check then reports it).
    pub fn led_series(
        &self,
        n: usize,
        s: &LedCheckSettings,
        mut decode: impl FnMut(usize) -> Option<crate::protocol::image::RgbImage>,
    ) -> Option<LedSeries> {
        let block = s.block_px.max(4);
        if s.roi.is_some() || block != self.led_block_px {
            return None;
        }
        let mut out = Vec::with_capacity(n);
        let mut grid = (0, 0);
        for i in 0..n {
            match self.frames.get(i).and_then(Option::as_ref) {
                Some(f) => {
                    grid = f.grid;
                    out.push(f.led_blocks.clone());
                }
                None => {
                    let img = decode(i)?;
                    grid = (img.width / block, img.height / block);
                    out.push(block_means(&img, block));
                }
            }
        }
        Some((out, grid))
    }
}

/// Detection reads colours, thresholds and the search margin; the body
/// order and the elbow are the assignment's, not detection's.
fn same_detection_settings(a: &TrackerSettings, b: &TrackerSettings) -> bool {
    let strip = |s: &TrackerSettings| TrackerSettings {
        elbow_ratio: 0.0,
        head_right: None,
        segment_ratios: [0.0; 6],
        gate_px: 0.0,
        ..s.clone()
    };
    strip(a) == strip(b)
}

/// The analyser thread of one run.
pub struct LiveAnalyser {
    tx: Option<Sender<(usize, Arc<Vec<u8>>)>>,
    handle: Option<JoinHandle<LiveFrames>>,
    skipped: usize,
}

impl LiveAnalyser {
    pub fn start(tracker: TrackerSettings, led: &LedCheckSettings) -> std::io::Result<Self> {
        let (tx, rx) = bounded::<(usize, Arc<Vec<u8>>)>(QUEUE);
        let block = led.block_px.max(4);
        let handle = std::thread::Builder::new()
            .name("live-video".into())
            .spawn(move || {
                let mut out = LiveFrames {
                    led_block_px: block,
                    tracker: tracker.clone(),
                    ..Default::default()
                };
                for (i, jpeg) in rx {
                    let Ok(img) = crate::protocol::image::RgbImage::decode_jpeg(&jpeg) else {
                        continue;
                    };
                    if out.frames.len() <= i {
                        out.frames.resize(i + 1, None);
                    }
                    out.frames[i] = Some(FrameFigures {
                        led_blocks: block_means(&img, block),
                        grid: (img.width / block, img.height / block),
                        detection: detect(&img, &tracker),
                    });
                }
                out
            })?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            skipped: 0,
        })
    }

    /// Offers frame `i`; skipped (and counted) when the analyser is behind.
    pub fn offer(&mut self, i: usize, jpeg: Arc<Vec<u8>>) {
        if let Some(tx) = &self.tx {
            match tx.try_send((i, jpeg)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => self.skipped += 1,
                Err(TrySendError::Disconnected(_)) => self.tx = None,
            }
        }
    }

    /// Waits for the frames in hand (at most [`QUEUE`]) and registers the
    /// figures for `dir`.
    pub fn finish(mut self, dir: &Path) {
        self.tx = None;
        if let Some(h) = self.handle.take()
            && let Ok(mut frames) = h.join()
        {
            frames.skipped = self.skipped;
            register(dir, frames);
        }
    }
}

type Registry = Mutex<Vec<(PathBuf, Arc<LiveFrames>)>>;

fn registry() -> &'static Registry {
    static R: std::sync::OnceLock<Registry> = std::sync::OnceLock::new();
    R.get_or_init(|| Mutex::new(Vec::new()))
}

fn key(dir: &Path) -> PathBuf {
    dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf())
}

/// Keeps a run's figures (replacing older ones of the same folder).
pub fn register(dir: &Path, frames: LiveFrames) {
    let k = key(dir);
    if let Ok(mut r) = registry().lock() {
        r.retain(|(d, _)| *d != k);
        r.push((k, Arc::new(frames)));
        let excess = r.len().saturating_sub(KEPT_RUNS);
        r.drain(..excess);
    }
}

/// Drops a run's figures (the next check or solve decodes every frame).
pub fn forget(dir: &Path) -> Option<Arc<LiveFrames>> {
    let k = key(dir);
    let mut r = registry().lock().ok()?;
    let i = r.iter().position(|(d, _)| *d == k)?;
    Some(r.remove(i).1)
}

/// The figures of a run recorded by this process, if any.
pub fn frames_of(dir: &Path) -> Option<Arc<LiveFrames>> {
    let k = key(dir);
    registry()
        .lock()
        .ok()?
        .iter()
        .find(|(d, _)| *d == k)
        .map(|(_, f)| f.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::image::RgbImage;

    #[test]
    fn frames_analysed_live_equal_frames_decoded_later() {
        let mut img = RgbImage::new(64, 48);
        for y in 0..48 {
            for x in 0..64 {
                img.set(x, y, [(x * 4) as u8, (y * 5) as u8, 90]);
            }
        }
        let jpeg = Arc::new(img.encode_jpeg(90).unwrap());
        let tracker = TrackerSettings::default();
        let led = LedCheckSettings::default();
        let mut a = LiveAnalyser::start(tracker.clone(), &led).unwrap();
        for i in 0..5 {
            a.offer(i, jpeg.clone());
        }
        let dir = std::env::temp_dir().join(format!("poolside-live-{}", std::process::id()));
        a.finish(&dir);
        let f = frames_of(&dir).expect("registered");
        assert_eq!(f.analysed() + f.skipped, 5);
        let decoded = RgbImage::decode_jpeg(&jpeg).unwrap();
        let (series, grid) = f
            .led_series(f.analysed(), &led, |_| panic!("nothing to decode"))
            .unwrap();
        assert_eq!(series[0], block_means(&decoded, led.block_px));
        assert_eq!(grid, (64 / 16, 48 / 16));
        assert_eq!(f.detection(0, &tracker), Some(&detect(&decoded, &tracker)));
        // Other colours need their own detection.
        let other = TrackerSettings {
            seed_fraction: tracker.seed_fraction * 0.5,
            ..tracker.clone()
        };
        assert!(f.detection(0, &other).is_none());
        // The body order is not detection's: the same figures serve.
        let elbow = TrackerSettings {
            elbow_ratio: 0.4,
            ..tracker
        };
        assert!(f.detection(0, &elbow).is_some());
    }
}
