//! One clock for the whole session.
//!
//! Every sample carries session time: seconds since the session epoch on one
//! monotonic host clock. The wall-clock time of the epoch is stored once.
//! Devices with their own counters are mapped onto session time by
//! [`ClockFit`], an online fit of offset and drift from packet arrival times.

use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// The session's monotonic clock. Cheap to copy; all copies agree.
#[derive(Debug, Clone, Copy)]
pub struct SessionClock {
    epoch: Instant,
    epoch_wall: chrono::DateTime<chrono::Utc>,
}

impl SessionClock {
    pub fn start() -> Self {
        Self {
            epoch: Instant::now(),
            epoch_wall: chrono::Utc::now(),
        }
    }

    /// Seconds since the session epoch.
    pub fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// Session time of an `Instant` (negative if it came before the epoch).
    pub fn at_s(&self, instant: Instant) -> f64 {
        if instant >= self.epoch {
            (instant - self.epoch).as_secs_f64()
        } else {
            -(self.epoch - instant).as_secs_f64()
        }
    }

    pub fn instant_at(&self, t_s: f64) -> Instant {
        if t_s >= 0.0 {
            self.epoch + Duration::from_secs_f64(t_s)
        } else {
            self.epoch - Duration::from_secs_f64(-t_s)
        }
    }

    pub fn epoch_wall(&self) -> chrono::DateTime<chrono::Utc> {
        self.epoch_wall
    }
}

/// Unwraps a counter of `bits` bits that rolls over into a monotonic 64-bit
/// count. A small step backwards (reordering, jitter) is not taken for a wrap.
#[derive(Debug, Clone)]
pub struct Unwrapper {
    bits: u32,
    last_raw: Option<u64>,
    wraps: u64,
}

impl Unwrapper {
    pub fn new(bits: u32) -> Self {
        assert!((1..=63).contains(&bits));
        Self {
            bits,
            last_raw: None,
            wraps: 0,
        }
    }

    pub fn period(&self) -> u64 {
        1u64 << self.bits
    }

    /// The unwrapped value of the next raw reading.
    pub fn unwrap(&mut self, raw: u64) -> u64 {
        let period = self.period();
        let raw = raw & (period - 1);
        if let Some(last) = self.last_raw {
            // A jump down by more than half the range is a rollover; a jump up
            // by more than half right after one is a late sample from before it.
            if raw + period / 2 < last {
                self.wraps += 1;
            } else if last + period / 2 < raw && self.wraps > 0 {
                return (self.wraps - 1) * period + raw;
            }
        }
        self.last_raw = Some(raw);
        self.wraps * period + raw
    }
}

/// The saved state of a clock fit: `session_s = offset_s + (1 + drift) * device_s`,
/// with `device_s` measured from `device_origin_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockMap {
    pub device_origin_s: f64,
    pub offset_s: f64,
    pub drift_ppm: f64,
}

impl ClockMap {
    pub fn map(&self, device_s: f64) -> f64 {
        let x = device_s - self.device_origin_s;
        self.offset_s + x + x * self.drift_ppm * 1e-6
    }
}

/// Summary of a fit, saved with each run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockFitReport {
    pub map: ClockMap,
    /// RMS of arrival delay above the fitted line: the transport jitter.
    pub residual_rms_s: f64,
    /// Largest arrival delay above the fitted line.
    pub residual_max_s: f64,
    pub packets: u64,
    pub hull_points: usize,
}

impl std::fmt::Display for ClockFitReport {
    /// As `poolside inspect` prints a fit: offset, origin, drift, residuals.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "offset {:.6} s at device {:.3} s, drift {:+.2} ppm, residual rms {:.3} ms (max {:.3} ms), {} packets",
            self.map.offset_s,
            self.map.device_origin_s,
            self.map.drift_ppm,
            self.residual_rms_s * 1e3,
            self.residual_max_s * 1e3,
            self.packets
        )
    }
}

impl ClockFitReport {
    /// The fit's grade under `limits`, with the reason.
    pub fn grade(&self, limits: &FitLimits) -> (Grade, String) {
        limits.judge(self.residual_rms_s, self.residual_max_s)
    }
}

/// How a timing figure compares with its stated limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Grade {
    Ok,
    Warn,
    Bad,
}

impl Grade {
    pub fn as_str(self) -> &'static str {
        match self {
            Grade::Ok => "ok",
            Grade::Warn => "warn",
            Grade::Bad => "bad",
        }
    }
}

/// Samples the DAQ box holds for a host that reads late (the Pico board's
/// queue, hardware/daq/PROTOCOL.md §8); beyond it the box drops samples.
pub const DAQ_DEVICE_BUFFER_SAMPLES: f64 = 512.0;

/// The limits a clock fit's arrival delays are judged by, from the
/// instruments. The fit follows the lower envelope of the arrivals, so the
/// delays do not enter the timestamps; they tell how the link keeps up.
/// - RMS delay: ok within a quarter of a camera frame (5 ms at 50 fps, the
///   tolerance the LED check allows its edges), warn up to one frame
///   (20 ms: the envelope then rests on few packets), bad beyond.
/// - Largest delay: ok within a tenth of the DAQ box's buffer (51 ms at
///   1 kHz), warn up to half of it (256 ms: the next such stall, a little
///   longer, loses samples), bad beyond.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitLimits {
    pub rms_ok_s: f64,
    pub rms_warn_s: f64,
    pub max_ok_s: f64,
    pub max_warn_s: f64,
}

impl FitLimits {
    /// The limits for a DAQ sampling at `daq_rate_hz` beside a camera at
    /// `camera_fps` (50 fps when unknown or not finite).
    pub fn for_instruments(daq_rate_hz: f64, camera_fps: f64) -> Self {
        let frame_s = 1.0
            / if camera_fps.is_finite() && camera_fps > 1.0 {
                camera_fps
            } else {
                50.0
            };
        let rate = if daq_rate_hz.is_finite() && daq_rate_hz > 1.0 {
            daq_rate_hz
        } else {
            1000.0
        };
        let buffer_s = DAQ_DEVICE_BUFFER_SAMPLES / rate;
        Self {
            rms_ok_s: 0.25 * frame_s,
            rms_warn_s: frame_s,
            max_ok_s: 0.1 * buffer_s,
            max_warn_s: 0.5 * buffer_s,
        }
    }

    /// The grade of an RMS delay, seconds (not finite: bad).
    pub fn rms(&self, rms_s: f64) -> Grade {
        grade(rms_s, self.rms_ok_s, self.rms_warn_s)
    }

    /// The grade of a largest delay, seconds (not finite: bad).
    pub fn max(&self, max_s: f64) -> Grade {
        grade(max_s, self.max_ok_s, self.max_warn_s)
    }

    /// The worse of the two grades, with a sentence saying why.
    pub fn judge(&self, rms_s: f64, max_s: f64) -> (Grade, String) {
        let (r, m) = (self.rms(rms_s), self.max(max_s));
        let g = r.max(m);
        let why = match g {
            Grade::Ok => format!(
                "within the limits (rms ≤ {:.0} ms, max ≤ {:.0} ms)",
                self.rms_ok_s * 1e3,
                self.max_ok_s * 1e3
            ),
            _ if m >= r => format!(
                "largest delay {:.0} ms over {:.0} ms: the host reads the DAQ late (the box holds {:.0} ms; beyond it samples are lost)",
                max_s * 1e3,
                (if m == Grade::Bad {
                    self.max_warn_s
                } else {
                    self.max_ok_s
                }) * 1e3,
                self.max_warn_s * 2e3
            ),
            _ => format!(
                "delay rms {:.1} ms over {:.0} ms: the link batches or stalls (a camera frame is {:.0} ms)",
                rms_s * 1e3,
                (if r == Grade::Bad {
                    self.rms_warn_s
                } else {
                    self.rms_ok_s
                }) * 1e3,
                self.rms_warn_s * 1e3
            ),
        };
        (g, why)
    }
}

/// Ok up to `ok`, warn up to `warn`, else (or not finite) bad.
pub fn grade(x: f64, ok: f64, warn: f64) -> Grade {
    if !x.is_finite() {
        Grade::Bad
    } else if x <= ok {
        Grade::Ok
    } else if x <= warn {
        Grade::Warn
    } else {
        Grade::Bad
    }
}

/// Online fit of a device clock to session time from packet arrivals.
///
/// A packet can arrive late (USB scheduling, the OS, a busy reader) but never
/// before it was sent, so every arrival lies on or above the true line
/// `session = f(device)`. The fit is the line below all points that
/// minimises the summed delay above it, a linear program whose optimum is
/// the edge of the points' lower convex hull that spans their mean device
/// time. The hull is kept incrementally (points come in device-time order),
/// so the fit is exact over the whole history in O(1) amortised per packet
/// and ignores any number of delayed packets. The minimum transport latency
/// cannot be seen from arrivals and stays inside the offset; the LED check
/// measures what is left.
/// Below this span of device time a fit keeps its prior slope (1, or the
/// drift of the segment before a timestamp jump) and fits only the offset:
/// over a short span the arrivals' jitter (ms) swamps any drift (tens of
/// ppm), and a hull edge inside the first burst of arrivals has slope 0
/// (seen: ~30 samples with the same session time after a restarted fit).
pub const MIN_SLOPE_SPAN_S: f64 = 1.0;

/// A fitted slope further than this from 1 is not a clock's drift (any
/// crystal or RC oscillator is within 1 %): it is a hull edge along a burst
/// of arrivals that a starved reader took in at once, and the fit keeps its
/// prior slope instead. Never a drift of millions of ppm.
pub const MAX_FIT_DRIFT_PPM: f64 = 10_000.0;

#[derive(Debug, Clone, Default)]
pub struct ClockFit {
    origin: Option<(f64, f64)>,
    /// Slope used until the fit spans [`MIN_SLOPE_SPAN_S`] (None: 1).
    prior_slope: Option<f64>,
    /// Lowest `arrival − prior_slope·device` seen, origin-relative.
    prior_intercept: f64,
    /// The origin is an anchor, intercept 0, not a packet.
    anchored: bool,
    hull: Vec<(f64, f64)>,
    n: u64,
    sum_x: f64,
    sum_y: f64,
    sum_xx: f64,
    sum_xy: f64,
    sum_yy: f64,
    max_delay_cache: f64,
}

impl ClockFit {
    pub fn new() -> Self {
        Self::default()
    }

    /// A fit that starts from a known drift (a new segment of the same
    /// device clock after a timestamp jump).
    pub fn with_prior_drift_ppm(drift_ppm: f64) -> Self {
        Self {
            prior_slope: drift_ppm
                .is_finite()
                .then_some(1.0 + drift_ppm.clamp(-1e4, 1e4) * 1e-6),
            ..Self::default()
        }
    }

    /// As [`ClockFit::with_prior_drift_ppm`], anchored: `device_s` maps to
    /// `session_s` (where the clock before the jump puts that sample) until
    /// an arrival shows an earlier line. Without an anchor every sample of
    /// the first burst of arrivals maps to the burst's arrival time.
    pub fn anchored(drift_ppm: f64, device_s: f64, session_s: f64) -> Self {
        let mut f = Self::with_prior_drift_ppm(drift_ppm);
        if device_s.is_finite() && session_s.is_finite() {
            f.origin = Some((device_s, session_s));
            f.anchored = true;
        }
        f
    }

    /// The drift of the fitted line, once it spans enough to be measured.
    pub fn measured_drift_ppm(&self) -> Option<f64> {
        let (a, b) = (self.hull.first()?, self.hull.last()?);
        (b.0 - a.0 >= MIN_SLOPE_SPAN_S).then(|| self.map().map(|m| m.drift_ppm))?
    }

    pub fn packets(&self) -> u64 {
        self.n
    }

    /// Adds one packet: its device time and its arrival in session time.
    pub fn add(&mut self, device_s: f64, arrival_s: f64) {
        let (ox, oy) = *self.origin.get_or_insert((device_s, arrival_s));
        let p = (device_s - ox, arrival_s - oy);
        let c = p.1 - self.prior_slope.unwrap_or(1.0) * p.0;
        if (self.n == 0 && !self.anchored) || c < self.prior_intercept {
            self.prior_intercept = c;
        }
        self.n += 1;
        self.sum_x += p.0;
        self.sum_y += p.1;
        self.sum_xx += p.0 * p.0;
        self.sum_xy += p.0 * p.1;
        self.sum_yy += p.1 * p.1;

        if let Some(last) = self.hull.last_mut() {
            if p.0 < last.0 {
                // Out of device order (a device reset is handled by the
                // reader starting a new fit); keep it out of the hull.
                return;
            }
            if p.0 == last.0 {
                last.1 = last.1.min(p.1);
                return;
            }
        }
        while self.hull.len() >= 2 {
            let o = self.hull[self.hull.len() - 2];
            let a = self.hull[self.hull.len() - 1];
            let cross = (a.0 - o.0) * (p.1 - o.1) - (a.1 - o.1) * (p.0 - o.0);
            if cross <= 0.0 {
                self.hull.pop();
            } else {
                break;
            }
        }
        self.hull.push(p);
    }

    /// The current line in the origin-relative frame: (intercept, slope).
    fn line(&self) -> Option<(f64, f64)> {
        let first = *self.hull.first()?;
        let last = *self.hull.last()?;
        if last.0 - first.0 < MIN_SLOPE_SPAN_S {
            return Some((self.prior_intercept, self.prior_slope.unwrap_or(1.0)));
        }
        let mean_x = self.sum_x / self.n as f64;
        // The hull edge whose span contains the mean device time.
        let idx = self.hull.partition_point(|p| p.0 <= mean_x);
        let j = idx.clamp(1, self.hull.len() - 1);
        let (a, b) = (self.hull[j - 1], self.hull[j]);
        let slope = (b.1 - a.1) / (b.0 - a.0);
        // NaN (a vertical edge cannot occur: hull x are distinct) or beyond.
        if slope.is_nan() || (slope - 1.0).abs() > MAX_FIT_DRIFT_PPM * 1e-6 {
            return Some((self.prior_intercept, self.prior_slope.unwrap_or(1.0)));
        }
        Some((a.1 - slope * a.0, slope))
    }

    pub fn map(&self) -> Option<ClockMap> {
        let (ox, oy) = self.origin?;
        let (c, slope) = self.line()?;
        Some(ClockMap {
            device_origin_s: ox,
            offset_s: oy + c,
            drift_ppm: (slope - 1.0) * 1e6,
        })
    }

    /// Session time of a device time under the current fit.
    pub fn to_session(&self, device_s: f64) -> Option<f64> {
        self.map().map(|m| m.map(device_s))
    }

    pub fn report(&self) -> Option<ClockFitReport> {
        let map = self.map()?;
        let (c, b) = self.line()?;
        let n = self.n as f64;
        // Σ(y − c − b x)² expanded over the running sums.
        let ss = self.sum_yy + n * c * c + b * b * self.sum_xx
            - 2.0 * c * self.sum_y
            - 2.0 * b * self.sum_xy
            + 2.0 * c * b * self.sum_x;
        let max_delay = self.max_delay_cache.max(
            self.hull
                .iter()
                .map(|p| p.1 - c - b * p.0)
                .fold(0.0, f64::max),
        );
        Some(ClockFitReport {
            map,
            residual_rms_s: (ss.max(0.0) / n).sqrt(),
            residual_max_s: max_delay,
            packets: self.n,
            hull_points: self.hull.len(),
        })
    }

    /// Records a delay seen by the caller (the hull alone cannot recall the
    /// largest delay, which lies above it).
    pub fn note_delay(&mut self, delay_s: f64) {
        if delay_s.is_finite() {
            self.max_delay_cache = self.max_delay_cache.max(delay_s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The limits at 1 kHz and 50 fps, and the figures: a fit whose
    /// largest delay is 350–806 ms is bad, the demo's 2.2 ms rms / 13 ms
    /// max is ok.
    #[test]
    fn fit_limits_from_the_instruments() {
        let l = FitLimits::for_instruments(1000.0, 50.0);
        assert!((l.rms_ok_s - 0.005).abs() < 1e-12 && (l.rms_warn_s - 0.020).abs() < 1e-12);
        assert!((l.max_ok_s - 0.0512).abs() < 1e-12 && (l.max_warn_s - 0.256).abs() < 1e-12);
        for max in [0.350, 0.806] {
            let (g, why) = l.judge(0.002, max);
            assert_eq!(g, Grade::Bad, "{why}");
            assert!(why.contains("largest delay"), "{why}");
        }
        assert_eq!(l.judge(0.0022, 0.013).0, Grade::Ok);
        assert_eq!(l.judge(0.008, 0.013).0, Grade::Warn);
        assert_eq!(l.judge(0.030, 0.013).0, Grade::Bad);
        assert_eq!(l.judge(f64::NAN, 0.0).0, Grade::Bad);
        // Unknown instruments fall back to 1 kHz and 50 fps.
        assert_eq!(FitLimits::for_instruments(0.0, f64::NAN), l);
    }
    use crate::rng::Rng;

    #[test]
    fn unwrap_24_bit_across_rollover() {
        let mut u = Unwrapper::new(24);
        let period = 1u64 << 24;
        let start = period - 5 * 32768;
        let mut last = None;
        for k in 0..(20 * 512) {
            let ticks = start + k * 64;
            let out = u.unwrap(ticks % period);
            assert_eq!(out, ticks);
            if let Some(l) = last {
                assert!(out > l);
            }
            last = Some(out);
        }
    }

    #[test]
    fn unwrap_tolerates_small_backward_steps() {
        let mut u = Unwrapper::new(16);
        assert_eq!(u.unwrap(65530), 65530);
        assert_eq!(u.unwrap(4), 65536 + 4);
        // A late sample from just before the rollover.
        assert_eq!(u.unwrap(65534), 65534);
        assert_eq!(u.unwrap(10), 65536 + 10);
        assert_eq!(u.unwrap(8), 65536 + 8);
    }

    /// The acceptance: a device clock off by 3.7 s, drifting 40 ppm,
    /// arrivals jittered 0–5 ms: after 10 s mapped times are within 0.2 ms.
    #[test]
    fn fit_recovers_offset_and_drift_under_jitter() {
        let offset_s = 3.7;
        let drift = 40e-6;
        let mut rng = Rng::new(7);
        let mut fit = ClockFit::new();
        let rate_hz = 1000.0;
        let mut worst_after_10s: f64 = 0.0;
        for k in 0..30_000u32 {
            let device_s = k as f64 / rate_hz;
            // True session time of the sample's instant.
            let true_s = (device_s - offset_s) / (1.0 + drift) + 12.0;
            let arrival = true_s + 0.005 * rng.uniform();
            fit.add(device_s, arrival);
            if true_s - 12.0 > 10.0 {
                let err = (fit.to_session(device_s).unwrap() - true_s).abs();
                worst_after_10s = worst_after_10s.max(err);
            }
        }
        assert!(worst_after_10s < 0.2e-3, "worst error {worst_after_10s} s");
        let report = fit.report().unwrap();
        assert!((report.map.drift_ppm + 40.0).abs() < 2.0, "{report:?}");
        // Uniform 0–5 ms has RMS sqrt(1/3)·5 ms ≈ 2.9 ms.
        assert!(
            (report.residual_rms_s - 2.89e-3).abs() < 0.2e-3,
            "{report:?}"
        );
    }

    #[test]
    fn fit_ignores_heavily_delayed_bursts() {
        let mut rng = Rng::new(3);
        let mut fit = ClockFit::new();
        for k in 0..20_000u32 {
            let device_s = k as f64 * 1e-3;
            let true_s = device_s * (1.0 - 12e-6) + 0.25;
            // Every so often the reader stalls for 80 ms and everything queued
            // arrives at once.
            let stall = if (k / 500) % 7 == 3 { 0.08 } else { 0.0 };
            let arrival = true_s + 0.002 * rng.uniform() + stall;
            fit.add(device_s, arrival);
        }
        let t = fit.to_session(19.0).unwrap();
        let truth = 19.0 * (1.0 - 12e-6) + 0.25;
        assert!((t - truth).abs() < 0.1e-3, "{}", t - truth);
    }

    /// Arrivals in 20 ms bursts (as a USB serial port delivers them): in the
    /// first second the fit keeps slope 1, so no two samples share a time
    /// (before: the first burst's flat hull edge gave ~30 the same time).
    #[test]
    fn a_young_fit_keeps_its_prior_slope() {
        for prior in [None, Some(-35.0)] {
            // Anchored where the clock before would put the first sample.
            let mut fit = match prior {
                None => ClockFit::new(),
                Some(ppm) => ClockFit::anchored(ppm, 100.0, 7.0),
            };
            let mut last = f64::NEG_INFINITY;
            for k in 0..3000u32 {
                let device_s = 100.0 + k as f64 * 1e-3;
                let arrival = 7.0 + 0.002 + ((k / 20) as f64 + 1.0) * 0.02;
                fit.add(device_s, arrival);
                let t = fit.to_session(device_s).unwrap();
                // Unanchored, the first burst all maps to its arrival.
                if prior.is_some() || k >= 20 {
                    assert!(t > last, "sample {k}: {t} after {last}");
                }
                last = t;
                if k < 900 && (prior.is_some() || k >= 20) {
                    let slope = 1.0 + prior.unwrap_or(0.0) * 1e-6;
                    let t0 = fit.to_session(100.0).unwrap();
                    assert!((t - t0 - slope * (device_s - 100.0)).abs() < 1e-9);
                }
            }
            assert!(fit.measured_drift_ppm().is_some());
        }
    }

    /// A reader starved for its first 0.4 s takes 400 samples in at once:
    /// the hull edge along that burst is flat, and the fit keeps slope 1
    /// instead of mapping what follows to one time (−1 000 000 ppm).
    #[test]
    fn a_burst_from_a_starved_reader_is_no_drift() {
        let mut fit = ClockFit::new();
        let mut last = f64::NEG_INFINITY;
        for k in 0..3000u32 {
            let device_s = k as f64 * 1e-3;
            let arrival = if k < 400 { 0.401 } else { device_s + 0.002 };
            fit.add(device_s, arrival);
            let t = fit.to_session(device_s).unwrap();
            if k >= 400 {
                assert!(t > last, "sample {k}: {t} after {last}");
            }
            last = t;
            let drift = fit.map().unwrap().drift_ppm;
            assert!(drift.abs() <= MAX_FIT_DRIFT_PPM, "sample {k}: {drift} ppm");
        }
    }

    #[test]
    fn single_packet_gives_offset_only() {
        let mut fit = ClockFit::new();
        assert!(fit.map().is_none());
        fit.add(100.0, 5.0);
        assert!((fit.to_session(101.0).unwrap() - 6.0).abs() < 1e-12);
    }
}
