//! Loaded runs and the work behind the screens: background jobs, the run
//! loader, the video decoder thread with its small texture cache, trace
//! decimation, the cursor–frame link and kick detection.

use crate::analysis::stats;
use crate::protocol::image::RgbImage;
use crate::run::layout::SIGNALS_FILE;
use crate::run::layout::{VIDEO_FILE, VIDEO_FRAMES_FILE};
use crate::run::store::{RunMeta, Signals, read_frame_list};
use crate::station::finish::open_run;
use crossbeam_channel::{Receiver, Sender, bounded, unbounded};
use eframe::egui;
use std::collections::{HashMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Work on a background thread; the UI polls for the result each frame.
pub struct Job<T> {
    rx: Receiver<T>,
    pub what: String,
}

impl<T: Send + 'static> Job<T> {
    pub fn spawn(what: &str, ctx: &egui::Context, f: impl FnOnce() -> T + Send + 'static) -> Self {
        let (tx, rx) = bounded(1);
        let ctx = ctx.clone();
        let _ = std::thread::Builder::new()
            .name(format!("job: {what}"))
            .spawn(move || {
                let _ = tx.send(f());
                ctx.request_repaint();
            });
        Self {
            rx,
            what: what.to_string(),
        }
    }

    /// The result once it is there.
    pub fn poll(&mut self) -> Option<T> {
        self.rx.try_recv().ok()
    }
}

/// Polls an optional job in place; returns its result once.
pub fn poll_job<T: Send + 'static>(job: &mut Option<Job<T>>) -> Option<T> {
    let r = job.as_mut()?.poll();
    if r.is_some() {
        *job = None;
    }
    r
}

/// One period of the kick: trough to trough of the velocity.
#[derive(Debug, Clone, PartialEq)]
pub struct Kick {
    pub start_s: f64,
    pub end_s: f64,
    pub duration_s: f64,
    pub rate_hz: f64,
    pub mean_velocity_m_s: f64,
    /// Peak minus trough within the kick.
    pub swing_m_s: f64,
}

/// Kicks from the velocity's periodicity: each span between successive
/// troughs (found with a prominence of 0.8 SD of the window) is one kick.
pub fn detect_kicks(t: &[f64], v: &[f64], from_s: f64, to_s: f64) -> Vec<Kick> {
    let r = stats::window(t, from_s, to_s);
    if r.len() < 3 {
        return Vec::new();
    }
    let (t, v) = (&t[r.clone()], &v[r]);
    let Some(m) = stats::mean_sd(v.iter().copied()) else {
        return Vec::new();
    };
    let troughs: Vec<usize> = stats::peaks_and_troughs(v, (0.8 * m.sd).max(1e-4))
        .into_iter()
        .filter(|p| !p.1)
        .map(|p| p.0)
        .collect();
    troughs
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (w[0], w[1]);
            let seg = &v[a..=b];
            let mean = stats::mean_sd(seg.iter().copied())?.mean;
            let hi = seg
                .iter()
                .copied()
                .filter(|x| x.is_finite())
                .reduce(f64::max)?;
            let lo = seg
                .iter()
                .copied()
                .filter(|x| x.is_finite())
                .reduce(f64::min)?;
            let d = t[b] - t[a];
            (d > 0.0).then_some(Kick {
                start_s: t[a],
                end_s: t[b],
                duration_s: d,
                rate_hz: 1.0 / d,
                mean_velocity_m_s: mean,
                swing_m_s: hi - lo,
            })
        })
        .collect()
}

/// The frame whose (sync-corrected) time is nearest `t_s`.
pub fn nearest_frame(frame_t: &[f64], t_s: f64) -> Option<usize> {
    if frame_t.is_empty() || !t_s.is_finite() {
        return None;
    }
    let i = frame_t.partition_point(|&x| x < t_s);
    if i == 0 {
        return Some(0);
    }
    if i == frame_t.len() {
        return Some(frame_t.len() - 1);
    }
    Some(if (frame_t[i] - t_s) < (t_s - frame_t[i - 1]) {
        i
    } else {
        i - 1
    })
}

/// Min/max decimation of `(t, y)` over `[x0, x1]` into about `buckets`
/// columns: keeps every peak visible at any sample rate.
pub fn decimate(t: &[f64], y: &[f64], x0: f64, x1: f64, buckets: usize) -> Vec<[f64; 2]> {
    let r = stats::window(t, x0, x1);
    let (a, b) = (r.start.saturating_sub(1), (r.end + 1).min(t.len()));
    let n = b - a;
    if n <= 2 * buckets.max(1) {
        return (a..b)
            .filter(|&i| y[i].is_finite())
            .map(|i| [t[i], y[i]])
            .collect();
    }
    let per = n.div_ceil(buckets.max(1));
    let mut out = Vec::with_capacity(2 * buckets + 2);
    let mut i = a;
    while i < b {
        let j = (i + per).min(b);
        let (mut lo, mut hi) = (None::<usize>, None::<usize>);
        for k in i..j {
            if !y[k].is_finite() {
                continue;
            }
            if lo.is_none_or(|l| y[k] < y[l]) {
                lo = Some(k);
            }
            if hi.is_none_or(|h| y[k] > y[h]) {
                hi = Some(k);
            }
        }
        if let (Some(l), Some(h)) = (lo, hi) {
            let (p, q) = if l <= h { (l, h) } else { (h, l) };
            out.push([t[p], y[p]]);
            if q != p {
                out.push([t[q], y[q]]);
            }
        }
        i = j;
    }
    out
}

/// A run opened for review.
pub struct RunData {
    pub dir: PathBuf,
    pub meta: RunMeta,
    pub sig: Signals,
    /// Video frame times on the session clock (exposure ends, see
    /// `run::frame_time`).
    pub frame_t: Vec<f64>,
    /// The offset applied (video stamps − DAQ), seconds.
    pub sync_offset_s: f64,
    pub video: Option<PathBuf>,
    pub results: Option<crate::run::results::Results>,
    pub kicks: Vec<Kick>,
    pub opened_note: Option<String>,
    /// Knee and hip angles from the IMUs, when the run has them.
    pub imu_angles: Option<ImuAngleSeries>,
}

/// The IMU joint angles of a run (`imu_angles.csv`), degrees; NaN where
/// the file has no value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImuAngleSeries {
    pub t_s: Vec<f64>,
    pub knee_deg: Vec<f64>,
    pub hip_deg: Vec<f64>,
    /// Session seconds until which the angles are left out (NaN): the
    /// calibration posture (standing still, then lying still) the
    /// sensors' mounting is measured on, where the angles are zero by
    /// construction rather than measured.
    pub posture_until_s: Option<f64>,
}

impl ImuAngleSeries {
    /// The angles before the end of the calibration posture left out
    /// (see [`Self::posture_until_s`]).
    pub fn without_posture(mut self, until_s: f64) -> Self {
        for (i, &t) in self.t_s.iter().enumerate() {
            if t <= until_s {
                self.knee_deg[i] = f64::NAN;
                self.hip_deg[i] = f64::NAN;
            }
        }
        self.posture_until_s = Some(until_s);
        self
    }
}

pub fn read_imu_angles(path: &Path) -> Option<ImuAngleSeries> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n);
    let (ct, ck, ch) = (col("t_s")?, col("knee_deg")?, col("hip_deg")?);
    let mut s = ImuAngleSeries::default();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let get = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok());
        let Some(t) = get(ct) else { continue };
        s.t_s.push(t);
        s.knee_deg.push(get(ck).unwrap_or(f64::NAN));
        s.hip_deg.push(get(ch).unwrap_or(f64::NAN));
    }
    (!s.t_s.is_empty()).then_some(s)
}

impl RunData {
    pub fn name(&self) -> String {
        self.meta.run_id.clone()
    }

    pub fn t_range(&self) -> (f64, f64) {
        (
            self.sig.t_s.first().copied().unwrap_or(0.0),
            self.sig.t_s.last().copied().unwrap_or(1.0),
        )
    }

    /// The run's start on the session clock: its first DAQ sample. Every
    /// screen, table and export shows time from here (`since_start_s`);
    /// the files keep the session clock, which joins the instruments.
    pub fn start_s(&self) -> f64 {
        self.t_range().0
    }

    /// Session time `t` as time from the run's start, seconds.
    pub fn since_start_s(&self, t: f64) -> f64 {
        t - self.start_s()
    }

    /// Velocity at `t` (linear interpolation).
    pub fn velocity_at(&self, t: f64) -> Option<f64> {
        interp(&self.sig.t_s, &self.sig.velocity_m_s, t)
    }

    pub fn distance_at(&self, t: f64) -> Option<f64> {
        interp(&self.sig.t_s, &self.sig.distance_m, t)
    }

    pub fn results_path(&self) -> PathBuf {
        self.dir.join("results.json")
    }
}

pub fn interp(t: &[f64], y: &[f64], x: f64) -> Option<f64> {
    if t.is_empty() || !x.is_finite() {
        return None;
    }
    let i = t.partition_point(|&v| v < x);
    if i == 0 {
        return y.first().copied();
    }
    if i >= t.len() {
        return y.last().copied();
    }
    let (t0, t1) = (t[i - 1], t[i]);
    let f = if t1 > t0 { (x - t0) / (t1 - t0) } else { 0.0 };
    Some(y[i - 1] + f * (y[i] - y[i - 1]))
}

/// The solver's default results, when a solve has written them.
pub fn read_results(dir: &Path) -> Option<crate::run::results::Results> {
    crate::run::results::Results::read(dir).ok()
}

/// Opens a run (recovering a cut-short one), reads its signals and frame
/// times. Runs on a job thread.
pub fn load_run(dir: &Path) -> Result<RunData, String> {
    let (meta, state) = open_run(dir).map_err(|e| e.to_string())?;
    let opened_note = match state {
        crate::station::finish::OpenState::RecoveredNow => {
            Some("this run was cut short; it was rebuilt from its stream files".into())
        }
        crate::station::finish::OpenState::Recovered => {
            Some("recovered run (the recording was cut short)".into())
        }
        crate::station::finish::OpenState::Recording => {
            return Err(format!("{}: still recording", dir.display()));
        }
        crate::station::finish::OpenState::RecoveredReadOnly => {
            return Err(format!(
                "{}: this run was cut short and its folder is read-only, so it was not recovered here (nothing was written); open a writable copy of the folder",
                dir.display()
            ));
        }
        crate::station::finish::OpenState::Complete => None,
    };
    let sig = Signals::read(&dir.join(SIGNALS_FILE)).map_err(|e| e.to_string())?;
    let clock = crate::run::frame_time::FrameClock::of_run(&meta);
    let sync_offset_s = clock.offset_s;
    // Frame i is row i: a recovered list with damaged rows plays up to the
    // first of them (the solver maps the rest by their frame numbers).
    let (video, frame_t) = match read_frame_list(&dir.join(VIDEO_FRAMES_FILE)) {
        Ok(l) if dir.join(VIDEO_FILE).exists() => (
            Some(dir.join(VIDEO_FILE)),
            l.in_order()
                .iter()
                .map(|r| clock.exposure_end_s(r.2))
                .collect(),
        ),
        _ => (None, Vec::new()),
    };
    let (a, b) = (
        sig.t_s.first().copied().unwrap_or(0.0),
        sig.t_s.last().copied().unwrap_or(0.0),
    );
    let kicks = detect_kicks(&sig.t_s, &sig.velocity_m_s, a + 0.5, b - 0.5);
    Ok(RunData {
        dir: dir.to_path_buf(),
        results: read_results(dir),
        meta,
        sig,
        frame_t,
        sync_offset_s,
        video,
        kicks,
        opened_note,
        imu_angles: read_imu_angles(&dir.join(crate::run::imu::IMU_ANGLES_FILE)).map(|a| {
            let posture = crate::run::imu::ImuSummary::load(dir)
                .ok()
                .and_then(|s| s.calibration)
                .map(|c| c.lie_s.1);
            match posture {
                Some(until) => a.without_posture(until),
                None => a,
            }
        }),
    })
}

pub fn to_color_image(img: &RgbImage) -> egui::ColorImage {
    egui::ColorImage::from_rgb([img.width, img.height], &img.data)
}

/// Decodes video frames on its own thread, newest request first.
pub struct VideoDecoder {
    req: Sender<usize>,
    done: Receiver<(usize, Option<Result<RgbImage, String>>)>,
    pub frames: usize,
}

impl VideoDecoder {
    pub fn open(path: &Path, ctx: &egui::Context) -> Result<Self, String> {
        let mut reader = crate::video::avi::AviReader::open(path).map_err(|e| e.to_string())?;
        let frames = reader.frame_count();
        let (req, req_rx) = unbounded::<usize>();
        let (done_tx, done) = unbounded();
        let ctx = ctx.clone();
        std::thread::Builder::new()
            .name("video-decode".into())
            .spawn(move || {
                // Newest request first; a fast scrub skips what it passed.
                let mut stack: Vec<usize> = Vec::new();
                loop {
                    if stack.is_empty() {
                        match req_rx.recv() {
                            Ok(i) => stack.push(i),
                            Err(_) => return,
                        }
                    }
                    while let Ok(j) = req_rx.try_recv() {
                        stack.push(j);
                    }
                    while stack.len() > 8 {
                        let old = stack.remove(0);
                        if done_tx.send((old, None)).is_err() {
                            return;
                        }
                    }
                    let Some(i) = stack.pop() else { continue };
                    if done_tx.send((i, Some(reader.decode(i)))).is_err() {
                        return;
                    }
                    ctx.request_repaint();
                }
            })
            .map_err(|e| e.to_string())?;
        Ok(Self { req, done, frames })
    }
}

/// A small cache of decoded frames as textures.
pub struct FrameCache {
    decoder: VideoDecoder,
    textures: HashMap<usize, egui::TextureHandle>,
    order: VecDeque<usize>,
    pending: HashSet<usize>,
    capacity: usize,
    /// The frame drawn last (shown while the wanted one decodes).
    pub shown: Option<usize>,
    pub error: Option<String>,
}

impl FrameCache {
    pub fn new(decoder: VideoDecoder) -> Self {
        Self {
            decoder,
            textures: HashMap::new(),
            order: VecDeque::new(),
            pending: HashSet::new(),
            capacity: 24,
            shown: None,
            error: None,
        }
    }

    pub fn frames(&self) -> usize {
        self.decoder.frames
    }

    fn take_decoded(&mut self, ctx: &egui::Context) {
        while let Ok((i, img)) = self.decoder.done.try_recv() {
            self.pending.remove(&i);
            match img {
                None => {}
                Some(Ok(img)) => {
                    let tex = ctx.load_texture(
                        format!("video-frame-{i}"),
                        to_color_image(&img),
                        egui::TextureOptions::LINEAR,
                    );
                    self.textures.insert(i, tex);
                    self.order.push_back(i);
                    while self.order.len() > self.capacity {
                        if let Some(old) = self.order.pop_front()
                            && Some(old) != self.shown
                        {
                            self.textures.remove(&old);
                        }
                    }
                }
                Some(Err(e)) => self.error = Some(format!("frame {i}: {e}")),
            }
        }
    }

    fn request(&mut self, i: usize) {
        if i < self.decoder.frames && !self.textures.contains_key(&i) && self.pending.insert(i) {
            let _ = self.decoder.req.send(i);
        }
    }

    /// The texture of frame `want` if decoded, else the last one shown
    /// (and `want` is requested). Returns (frame index, texture).
    pub fn get(
        &mut self,
        ctx: &egui::Context,
        want: usize,
        prefetch: usize,
    ) -> Option<(usize, egui::TextureHandle)> {
        self.take_decoded(ctx);
        for k in (1..=prefetch).rev() {
            self.request(want + k);
        }
        self.request(want);
        if let Some(t) = self.textures.get(&want) {
            self.shown = Some(want);
            return Some((want, t.clone()));
        }
        let s = self.shown?;
        self.textures.get(&s).map(|t| (s, t.clone()))
    }

    /// Blocks briefly for a frame (exports): decoded on the caller.
    pub fn decoded_now(path: &Path, i: usize) -> Option<RgbImage> {
        let mut r = crate::video::avi::AviReader::open(path).ok()?;
        r.decode(i).ok()
    }
}

/// Decodes the live camera preview off the UI thread (latest wins).
pub struct LivePreview {
    req: Sender<(f64, Arc<Vec<u8>>)>,
    done: Receiver<(f64, egui::ColorImage)>,
    pub texture: Option<egui::TextureHandle>,
    pub shown_t: Option<f64>,
    requested_t: Option<f64>,
}

impl LivePreview {
    pub fn new(ctx: &egui::Context) -> Self {
        let (req, rx) = bounded::<(f64, Arc<Vec<u8>>)>(2);
        let (tx, done) = bounded(2);
        let ctx = ctx.clone();
        let _ = std::thread::Builder::new()
            .name("live-preview".into())
            .spawn(move || {
                while let Ok(mut f) = rx.recv() {
                    while let Ok(g) = rx.try_recv() {
                        f = g;
                    }
                    if let Ok(img) = RgbImage::decode_jpeg(&f.1) {
                        if tx.send((f.0, to_color_image(&img))).is_err() {
                            return;
                        }
                        ctx.request_repaint();
                    }
                }
            });
        Self {
            req,
            done,
            texture: None,
            shown_t: None,
            requested_t: None,
        }
    }

    /// Offers the newest live frame; updates the texture when one is ready.
    pub fn update(&mut self, ctx: &egui::Context, frame: Option<(f64, Arc<Vec<u8>>)>) {
        if let Ok((t, img)) = self.done.try_recv() {
            match &mut self.texture {
                Some(tex) => tex.set(img, egui::TextureOptions::LINEAR),
                None => {
                    self.texture =
                        Some(ctx.load_texture("live-preview", img, egui::TextureOptions::LINEAR))
                }
            }
            self.shown_t = Some(t);
        }
        if let Some((t, jpeg)) = frame
            && self.requested_t != Some(t)
            // At most ~25 previews a second.
            && self.requested_t.is_none_or(|r| t - r >= 0.035)
            && self.req.try_send((t, jpeg)).is_ok()
        {
            self.requested_t = Some(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_frame_picks_the_closest_stamp() {
        let f = [0.0, 0.02, 0.04, 0.06];
        assert_eq!(nearest_frame(&f, -1.0), Some(0));
        assert_eq!(nearest_frame(&f, 0.009), Some(0));
        assert_eq!(nearest_frame(&f, 0.011), Some(1));
        assert_eq!(nearest_frame(&f, 0.05 - 1e-9), Some(2));
        assert_eq!(nearest_frame(&f, 9.0), Some(3));
        assert_eq!(nearest_frame(&[], 1.0), None);
    }

    #[test]
    fn kicks_of_a_sine_at_two_hertz() {
        let t: Vec<f64> = (0..10_000).map(|i| i as f64 * 1e-3).collect();
        let v: Vec<f64> = t
            .iter()
            .map(|&x| 1.5 + 0.2 * (2.0 * std::f64::consts::PI * 2.0 * x).sin())
            .collect();
        let k = detect_kicks(&t, &v, 0.0, 10.0);
        assert!(k.len() >= 18, "{}", k.len());
        for kick in &k {
            assert!((kick.rate_hz - 2.0).abs() < 0.01, "{kick:?}");
            assert!((kick.swing_m_s - 0.4).abs() < 0.01, "{kick:?}");
            assert!((kick.mean_velocity_m_s - 1.5).abs() < 0.01, "{kick:?}");
        }
    }

    #[test]
    fn decimation_keeps_extremes() {
        let t: Vec<f64> = (0..100_000).map(|i| i as f64 * 1e-3).collect();
        let mut y = vec![0.0; t.len()];
        y[54_321] = 7.0;
        y[12_345] = -3.0;
        let d = decimate(&t, &y, 0.0, 100.0, 500);
        assert!(d.len() <= 1002, "{}", d.len());
        assert!(d.iter().any(|p| p[1] == 7.0));
        assert!(d.iter().any(|p| p[1] == -3.0));
    }
}
