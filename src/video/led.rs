//! The LED check on sync (thesis ch. 3: "the LED is used as a verification
//! tool that ensures the data are suitably synchronised").
//!
//! The LED is lit at random moments; its sense line is sampled by the DAQ at
//! 1 kHz, and the camera sees it. After a run the LED's edges are found in
//! the video and matched with the DAQ's; the offset is the camera's latency
//! relative to the DAQ clock.
//!
//! Sub-frame timing: while the shutter is open the sensor integrates light,
//! so a frame exposed across an edge shows the LED at the lit fraction of
//! its exposure. With exposure windows that tile time (shutter = frame
//! period), the lit time between the last dark and the first fully lit frame
//! is `E · Σ f_j`, which places the edge to a fraction of a frame; many
//! edges at random phases average the rest.

use crate::protocol::image::RgbImage;
use crate::run::store::SyncCheck;
use serde::{Deserialize, Serialize};

/// The grade beside the LED check's own limit (`sd > 0.25 × exposure`
/// does not verify).
impl SyncCheck {
    /// The check's grade for a camera at `camera_fps` (50 when unknown),
    /// with the reason. The offset's spread over the LED edges is judged
    /// against the camera's frame period: ok within a tenth of a frame
    /// (2 ms at 50 fps: the frame nearest a sample is never in doubt), warn
    /// up to a quarter (5 ms, the LED check's own limit beyond which it
    /// does not verify), bad beyond or when not verified.
    pub fn grade(&self, camera_fps: f64) -> (crate::clock::Grade, String) {
        use crate::clock::Grade;
        let frame_ms = 1e3
            / if camera_fps.is_finite() && camera_fps > 1.0 {
                camera_fps
            } else {
                50.0
            };
        if !self.verified {
            return (Grade::Bad, self.reason.clone());
        }
        let Some(sd) = self.offset_sd_ms else {
            return (
                Grade::Warn,
                "verified, but the offset's spread is unknown".into(),
            );
        };
        let (ok, warn) = (0.1 * frame_ms, 0.25 * frame_ms);
        let g = crate::clock::grade(sd, ok, warn);
        let why = match g {
            Grade::Ok => format!("spread {sd:.1} ms ≤ {ok:.0} ms (a tenth of a frame)"),
            _ => format!(
                "spread {sd:.1} ms over {:.0} ms (a frame is {frame_ms:.0} ms)",
                if g == Grade::Warn { ok } else { warn }
            ),
        };
        (g, why)
    }
}

/// A rectangle in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Roi {
    pub x: usize,
    pub y: usize,
    pub w: usize,
    pub h: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LedCheckSettings {
    /// Shutter time; default (None) is one frame period.
    pub exposure_s: Option<f64>,
    /// The operator's region; None searches for it.
    pub roi: Option<Roi>,
    /// Block size of the automatic search, pixels.
    pub block_px: usize,
    /// The largest offset worth considering.
    pub max_offset_s: f64,
    pub min_edges: usize,
    /// Correlation with the DAQ line below which the LED counts as not seen.
    pub min_correlation: f64,
}

impl Default for LedCheckSettings {
    fn default() -> Self {
        Self {
            exposure_s: None,
            roi: None,
            block_px: 16,
            max_offset_s: 0.5,
            min_edges: 4,
            min_correlation: 0.6,
        }
    }
}

/// The outcome, with the details a researcher may want.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LedCheck {
    pub sync: SyncCheck,
    pub roi: Option<Roi>,
    pub correlation: Option<f64>,
    pub video_edges: usize,
    pub daq_edges: usize,
    /// (video edge time, DAQ edge time, rising) of every matched pair.
    pub pairs: Vec<(f64, f64, bool)>,
}

/// Edges of a sampled binary line: (time, rising), at the midpoint between
/// the samples either side.
pub fn line_edges(t_s: &[f64], on: &[bool]) -> Vec<(f64, bool)> {
    t_s.windows(2)
        .zip(on.windows(2))
        .filter(|(_, o)| o[0] != o[1])
        .map(|(t, o)| (0.5 * (t[0] + t[1]), o[1]))
        .collect()
}

/// The DAQ line's edges, or the check's answer when it flashed less than
/// twice.
fn daq_flashes(daq_t_s: &[f64], daq_led: &[bool]) -> Result<Vec<(f64, bool)>, Box<LedCheck>> {
    let daq = line_edges(daq_t_s, daq_led);
    if daq.len() < 2 {
        return Err(Box::new(not_verified(
            "no LED flashes on the DAQ line".into(),
            0,
            daq.len(),
            None,
            None,
        )));
    }
    Ok(daq)
}

fn daq_state_at(edges: &[(f64, bool)], initial: bool, t: f64) -> bool {
    let i = edges.partition_point(|e| e.0 <= t);
    if i == 0 { initial } else { edges[i - 1].1 }
}

/// Fraction of `[a, b]` during which the line was on.
fn daq_lit_fraction(edges: &[(f64, bool)], initial: bool, a: f64, b: f64) -> f64 {
    let mut state = daq_state_at(edges, initial, a);
    let mut t = a;
    let mut lit = 0.0;
    let start = edges.partition_point(|e| e.0 <= a);
    for &(te, s) in &edges[start..] {
        if te >= b {
            break;
        }
        if state {
            lit += te - t;
        }
        t = te;
        state = s;
    }
    if state {
        lit += b - t;
    }
    lit / (b - a).max(1e-12)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Brightness (mean of R, G, B) per block, row-major blocks.
pub fn block_means(img: &RgbImage, block: usize) -> Vec<f32> {
    let (bw, bh) = (img.width / block, img.height / block);
    let mut out = vec![0f32; bw * bh];
    for y in 0..bh * block {
        let row = &img.data[y * img.width * 3..(y * img.width + bw * block) * 3];
        let by = y / block;
        for (x, px) in row.chunks_exact(3).enumerate() {
            out[by * bw + x / block] += px[0] as f32 + px[1] as f32 + px[2] as f32;
        }
    }
    let norm = 1.0 / (3 * block * block) as f32;
    for v in &mut out {
        *v *= norm;
    }
    out
}

fn not_verified(
    reason: String,
    video_edges: usize,
    daq_edges: usize,
    roi: Option<Roi>,
    corr: Option<f64>,
) -> LedCheck {
    LedCheck {
        sync: SyncCheck {
            verified: false,
            reason: format!("sync not verified: {reason}"),
            offset_mean_ms: None,
            offset_sd_ms: None,
            edges_used: 0,
        },
        roi,
        correlation: corr,
        video_edges,
        daq_edges,
        pairs: Vec::new(),
    }
}

/// Runs the check. `frame_t_s` are the frames' session timestamps (end of
/// exposure as the driver stamps them); `frame` decodes frame `i`.
pub fn check(
    frame_t_s: &[f64],
    mut frame: impl FnMut(usize) -> Result<RgbImage, String>,
    daq_t_s: &[f64],
    daq_led: &[bool],
    settings: &LedCheckSettings,
) -> LedCheck {
    let daq = match daq_flashes(daq_t_s, daq_led) {
        Ok(d) => d,
        Err(no) => return *no,
    };
    if frame_t_s.len() < 3 {
        return not_verified("too few video frames".into(), 0, daq.len(), None, None);
    }
    let n = frame_t_s.len();

    // Brightness per frame: of the operator's region, or of every block.
    let block = settings.block_px.max(4);
    let mut series: Vec<Vec<f32>> = Vec::with_capacity(n);
    let mut grid = (0usize, 0usize);
    for i in 0..n {
        let img = match frame(i) {
            Ok(img) => img,
            Err(e) => {
                return not_verified(
                    format!("the video could not be read ({e})"),
                    0,
                    daq.len(),
                    None,
                    None,
                );
            }
        };
        grid = (img.width / block, img.height / block);
        series.push(match settings.roi {
            Some(r) => {
                let m = img.mean_rgb(r.x, r.y, r.w, r.h);
                vec![((m[0] + m[1] + m[2]) / 3.0) as f32]
            }
            None => block_means(&img, block),
        });
    }
    check_series(frame_t_s, &series, grid, daq_t_s, daq_led, settings)
}

/// The check on brightness already measured per frame: `series[i]` holds
/// frame `i`'s block means ([`block_means`] with `settings.block_px`, on a
/// `grid` of blocks) or, with `settings.roi`, the region's one mean. The
/// recorder measures them while recording, so Stop need not decode again.
pub fn check_series(
    frame_t_s: &[f64],
    series: &[Vec<f32>],
    grid: (usize, usize),
    daq_t_s: &[f64],
    daq_led: &[bool],
    settings: &LedCheckSettings,
) -> LedCheck {
    let daq = match daq_flashes(daq_t_s, daq_led) {
        Ok(d) => d,
        Err(no) => return *no,
    };
    let initial = daq_led.first().copied().unwrap_or(false);
    let n = frame_t_s.len().min(series.len());
    if n < 3 || series.iter().take(n).any(|s| s.len() != series[0].len()) {
        return not_verified("too few video frames".into(), 0, daq.len(), None, None);
    }
    let frame_t_s = &frame_t_s[..n];
    let block = settings.block_px.max(4);
    let mut dts: Vec<f64> = frame_t_s.windows(2).map(|w| w[1] - w[0]).collect();
    // (Past half the frames lost, the median is a gap: the recorder judges
    // that case from the camera's own numbering.)
    let period = median(&mut dts);
    let gaps = dts.iter().filter(|&&d| d > 1.5 * period).count();
    if gaps * 5 > dts.len() {
        // An edge between two frames that far apart cannot be timed to a
        // fraction of a frame: a camera that cannot keep up (the overload
        // case, 2283 of 2470 frames dropped, was once "verified" at
        // 4.82 ± 13.69 ms where normal runs give 37.2 ± 0.5 ms).
        return not_verified(
            format!(
                "{} of {} frame intervals are gaps of dropped frames (over 20 %): LED edges cannot be timed",
                gaps,
                dts.len()
            ),
            0,
            daq.len(),
            None,
            None,
        );
    }
    let exposure = settings.exposure_s.unwrap_or(period);
    let candidates = series[0].len();

    // Find the region and the rough lag together: the block whose brightness
    // best follows the DAQ's LED line, over lags within the allowed offset.
    let lags: Vec<f64> = {
        let step = (period / 2.0).max(1e-3);
        let k = (settings.max_offset_s / step).ceil() as i64;
        (-k..=k).map(|i| i as f64 * step).collect()
    };
    let expected: Vec<Vec<f64>> = lags
        .iter()
        .map(|&lag| {
            frame_t_s
                .iter()
                .map(|&t| daq_lit_fraction(&daq, initial, t - lag - exposure, t - lag))
                .collect()
        })
        .collect();
    // Pearson's r as a dot product of series normalised once (zero mean,
    // unit norm): blocks × lags × frames multiply-adds and nothing more,
    // since this runs at every Stop.
    let normalised = |v: &mut [f64]| -> bool {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let mut ss = 0.0;
        for x in v.iter_mut() {
            *x -= m;
            ss += *x * *x;
        }
        if ss <= 0.0 {
            return false;
        }
        let k = 1.0 / ss.sqrt();
        v.iter_mut().for_each(|x| *x *= k);
        true
    };
    let expected: Vec<(f64, Vec<f64>)> = lags
        .iter()
        .zip(expected)
        .filter_map(|(&lag, mut e)| normalised(&mut e).then_some((lag, e)))
        .collect();
    let (mut best_c, mut best_block, mut best_lag) = (f64::NEG_INFINITY, 0usize, 0.0);
    let mut col = vec![0f64; n];
    for b in 0..candidates {
        for (i, s) in series.iter().take(n).enumerate() {
            col[i] = s[b] as f64;
        }
        // Blocks that never change cannot be the LED.
        let (lo, hi) = col
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |m, &v| {
                (m.0.min(v), m.1.max(v))
            });
        if hi - lo < 5.0 || !normalised(&mut col) {
            continue;
        }
        for (lag, expect) in &expected {
            let c: f64 = col.iter().zip(expect).map(|(x, y)| x * y).sum();
            if c > best_c {
                (best_c, best_block, best_lag) = (c, b, *lag);
            }
        }
    }
    let roi = settings.roi.or(Some(Roi {
        x: (best_block % grid.0.max(1)) * block,
        y: (best_block / grid.0.max(1)) * block,
        w: block,
        h: block,
    }));
    if best_c.is_nan() || best_c < settings.min_correlation {
        return not_verified(
            format!(
                "the LED was not found in the video (best match {:.2}, need {:.2}); is it in view and unobstructed?",
                best_c.max(0.0),
                settings.min_correlation
            ),
            0,
            daq.len(),
            roi,
            Some(best_c.max(0.0)),
        );
    }

    // Normalise the region's brightness to the lit fraction.
    let level: Vec<f64> = series.iter().map(|s| s[best_block] as f64).collect();
    let expect: Vec<f64> = frame_t_s
        .iter()
        .map(|&t| daq_lit_fraction(&daq, initial, t - best_lag - exposure, t - best_lag))
        .collect();
    let mut off: Vec<f64> = level
        .iter()
        .zip(&expect)
        .filter(|(_, e)| **e == 0.0)
        .map(|(l, _)| *l)
        .collect();
    let mut on: Vec<f64> = level
        .iter()
        .zip(&expect)
        .filter(|(_, e)| **e == 1.0)
        .map(|(l, _)| *l)
        .collect();
    if off.is_empty() || on.is_empty() {
        return not_verified(
            "the LED was never fully off or fully on in a frame".into(),
            0,
            daq.len(),
            roi,
            Some(best_c),
        );
    }
    let (l_off, l_on) = (median(&mut off), median(&mut on));
    if l_on - l_off < 10.0 {
        return not_verified(
            "the LED's contrast in the video is too low".into(),
            0,
            daq.len(),
            roi,
            Some(best_c),
        );
    }
    let f: Vec<f64> = level
        .iter()
        .map(|l| ((l - l_off) / (l_on - l_off)).clamp(0.0, 1.0))
        .collect();

    // Video edges with sub-frame timing.
    let eps = 0.12;
    let mut video: Vec<(f64, bool)> = Vec::new();
    let mut k = 1;
    while k < n {
        let rising = f[k - 1] < 0.5 && f[k] >= 0.5;
        let falling = f[k - 1] >= 0.5 && f[k] < 0.5;
        if !(rising || falling) {
            k += 1;
            continue;
        }
        // The transitional frames: back to the last settled frame before,
        // forward to the first settled frame after (at most 3 each way).
        let settled_before = |j: usize| {
            if rising {
                f[j] <= eps
            } else {
                f[j] >= 1.0 - eps
            }
        };
        let settled_after = |j: usize| {
            if rising {
                f[j] >= 1.0 - eps
            } else {
                f[j] <= eps
            }
        };
        let mut k0 = k - 1;
        while k0 > 0 && !settled_before(k0) && k - k0 < 3 {
            k0 -= 1;
        }
        let mut k1 = k;
        while k1 + 1 < n && !settled_after(k1) && k1 - k < 3 {
            k1 += 1;
        }
        if settled_before(k0) && settled_after(k1) {
            let lit: f64 = (k0 + 1..=k1).map(|j| f[j]).sum::<f64>() * exposure;
            let t = if rising {
                frame_t_s[k1] - lit
            } else {
                frame_t_s[k0] + lit
            };
            video.push((t, rising));
        }
        k = k1 + 1;
    }

    // Match each video edge to the nearest DAQ edge of the same kind.
    let mut pairs = Vec::new();
    for &(tv, r) in &video {
        let best = daq
            .iter()
            .filter(|d| d.1 == r)
            .min_by(|a, b| (tv - a.0).abs().total_cmp(&(tv - b.0).abs()));
        if let Some(&(td, _)) = best
            && (tv - td).abs() <= settings.max_offset_s
        {
            pairs.push((tv, td, r));
        }
    }
    let mut offs: Vec<f64> = pairs.iter().map(|p| p.0 - p.1).collect();
    let med = median(&mut offs.clone());
    let mut dev: Vec<f64> = offs.iter().map(|o| (o - med).abs()).collect();
    let mad = median(&mut dev);
    let keep = (3.0 * 1.4826 * mad).max(0.1 * exposure);
    let kept: Vec<(f64, f64, bool)> = pairs
        .iter()
        .copied()
        .filter(|p| ((p.0 - p.1) - med).abs() <= keep)
        .collect();
    offs = kept.iter().map(|p| p.0 - p.1).collect();
    let nk = offs.len();
    let mean = offs.iter().sum::<f64>() / nk.max(1) as f64;
    let sd = if nk > 1 {
        (offs.iter().map(|o| (o - mean).powi(2)).sum::<f64>() / (nk - 1) as f64).sqrt()
    } else {
        0.0
    };
    let mut out = LedCheck {
        sync: SyncCheck {
            verified: false,
            reason: String::new(),
            offset_mean_ms: (nk > 0).then_some(mean * 1e3),
            offset_sd_ms: (nk > 1).then_some(sd * 1e3),
            edges_used: nk,
        },
        roi,
        correlation: Some(best_c),
        video_edges: video.len(),
        daq_edges: daq.len(),
        pairs: kept,
    };
    let daq_in_video = daq
        .iter()
        .filter(|d| d.0 > frame_t_s[0] - best_lag && d.0 < frame_t_s[n - 1] - best_lag)
        .count();
    out.sync.reason = if nk < settings.min_edges {
        format!(
            "sync not verified: only {nk} LED edges matched (need {})",
            settings.min_edges
        )
    } else if sd > 0.25 * exposure {
        format!(
            "sync not verified: LED edges in the video and on the DAQ line disagree (spread {:.1} ms)",
            sd * 1e3
        )
    } else if nk * 2 < daq_in_video {
        format!(
            "sync not verified: only {nk} of {daq_in_video} DAQ LED edges were seen in the video"
        )
    } else {
        out.sync.verified = true;
        format!("verified from {nk} LED edges")
    };
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lit_fraction_of_an_interval() {
        let e = vec![(1.0, true), (2.0, false)];
        assert_eq!(daq_lit_fraction(&e, false, 0.0, 0.5), 0.0);
        assert!((daq_lit_fraction(&e, false, 0.5, 1.5) - 0.5).abs() < 1e-12);
        assert!((daq_lit_fraction(&e, false, 1.8, 2.2) - 0.5).abs() < 1e-12);
        assert_eq!(daq_lit_fraction(&e, false, 1.2, 1.4), 1.0);
        assert_eq!(
            line_edges(&[0.0, 1.0, 2.0, 3.0], &[false, true, true, false]),
            vec![(0.5, true), (2.5, false)]
        );
    }

    /// Frames that integrate a synthetic LED, 37 ms late: the offset comes
    /// back to a fraction of a millisecond.
    #[test]
    fn recovers_a_known_latency_from_synthetic_frames() {
        let fps = 50.0;
        let latency = 0.037;
        let flashes = [
            (0.513, 0.788),
            (1.901, 2.204),
            (3.317, 3.511),
            (4.702, 5.103),
            (6.055, 6.291),
        ];
        let edges: Vec<(f64, bool)> = flashes
            .iter()
            .flat_map(|&(a, b)| [(a, true), (b, false)])
            .collect();
        let t: Vec<f64> = (0..400).map(|i| (i + 1) as f64 / fps + latency).collect();
        let daq_t: Vec<f64> = (0..8000).map(|i| i as f64 * 1e-3).collect();
        let daq_on: Vec<bool> = daq_t
            .iter()
            .map(|&x| daq_state_at(&edges, false, x))
            .collect();
        let frame = |i: usize| -> Result<RgbImage, String> {
            let end = t[i] - latency;
            let f = daq_lit_fraction(&edges, false, end - 1.0 / fps, end);
            let mut img = RgbImage::new(64, 48);
            let v = (30.0 + 200.0 * f) as u8;
            for y in 8..24 {
                for x in 32..48 {
                    img.set(x, y, [v, v, v]);
                }
            }
            Ok(img)
        };
        let c = check(&t, frame, &daq_t, &daq_on, &LedCheckSettings::default());
        assert!(c.sync.verified, "{:?}", c.sync);
        let off = c.sync.offset_mean_ms.unwrap();
        assert!((off - 37.0).abs() < 0.6, "{off}");
        assert_eq!(c.sync.edges_used, 10);
    }

    #[test]
    fn no_flashes_is_flagged() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.02).collect();
        let c = check(
            &t,
            |_| Ok(RgbImage::new(32, 32)),
            &[0.0, 1.0],
            &[false, false],
            &LedCheckSettings::default(),
        );
        assert!(!c.sync.verified);
        assert!(
            c.sync.reason.contains("no LED flashes"),
            "{}",
            c.sync.reason
        );
    }
}
