//! Kinematics: the point set of thesis §4.2 per frame, joint angles, mean
//! segment lengths, points rebuilt from them (§4.4), filtering, kick cycles,
//! kick frequency, amplitude and Strouhal number.
//!
//! Points are the virtual swimmer's [`Landmark`]s in its order (toe tip,
//! ankle, knee, hip, lower and upper pelvis, shoulder, elbow, wrist,
//! fingertip). In metres they are in the global frame of `sim::swimmer`
//! (x along the pool the way the head points, z up); in pixels they are
//! image coordinates (u right, v down). Angle conventions are the swimmer's
//! (ISB signs, prone mapping), computed by the same functions
//! ([`segment_angles`], [`joint_angles_from_segments`]). The CSV format is in
//! `docs/kinematics.md`.

use crate::analysis::filter::lowpass_filtfilt;
use crate::analysis::stats::peaks_and_troughs;
use crate::sim::swimmer::{
    Joint, JointAngles, Landmark, SegmentAngles, SegmentLengths, joint_angles_from_segments,
    segment_angles,
};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::Path;
use thiserror::Error;

pub const N_POINTS: usize = 10;
/// Points a frame must have (the rest can be derived).
pub const REQUIRED: [Landmark; 7] = [
    Landmark::ToeTip,
    Landmark::Ankle,
    Landmark::Knee,
    Landmark::Hip,
    Landmark::Shoulder,
    Landmark::Wrist,
    Landmark::Fingertip,
];
/// Below this confidence a point is flagged for the digitiser.
pub const LOW_CONFIDENCE: f64 = 0.5;
/// Confidence given to a point bridged from the neighbouring kicks
/// ([`PointSeries::bridge_periodic`]): not measured (below
/// [`LOW_CONFIDENCE`]), and told apart from points interpolated by a curve
/// (confidence 0), which the quality checks count separately.
pub const BRIDGED_CONFIDENCE: f64 = 0.25;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum KinematicsError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("kinematics CSV line {line}: {message}")]
    Csv { line: usize, message: String },
    #[error("at least {need} frames are needed, got {got}")]
    TooFewFrames { need: usize, got: usize },
    #[error("frame times must be finite and increase strictly (frame {frame} does not)")]
    BadTime { frame: usize },
    #[error(
        "{landmark} is missing in {missing} of {frames} frames (longest gap {longest_gap} frames, at most {max_gap} can be filled)"
    )]
    MissingPoint {
        landmark: &'static str,
        missing: usize,
        frames: usize,
        longest_gap: usize,
        max_gap: usize,
    },
    #[error("points are in pixels and no scale is known: give px_per_m or the athlete's height")]
    NoScale,
    #[error("bad scale: {0}")]
    BadScale(String),
    #[error("filter: {0}")]
    Filter(String),
    #[error("a segment has zero length in frame {frame}")]
    DegenerateSegment { frame: usize },
}

/// Units of a point series.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Units {
    /// Global frame, x forward (pool), z up.
    Metres,
    /// Image frame, u right, v down; the scale if known.
    Pixels { px_per_m: Option<f64> },
}

/// The digitised (or tracked) points of every frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PointSeries {
    pub t_s: Vec<f64>,
    /// `[frame][landmark] = [x, z]` (metres) or `[u, v]` (pixels); NaN where
    /// missing.
    pub points: Vec<[[f64; 2]; N_POINTS]>,
    /// 0..1 per point (1: digitised by hand or certain).
    pub confidence: Vec<[f64; N_POINTS]>,
    /// Set by hand in the digitiser.
    pub manual: Vec<[bool; N_POINTS]>,
    pub units: Units,
}

fn nan2() -> [f64; 2] {
    [f64::NAN, f64::NAN]
}

fn finite2(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// What filling gaps did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GapReport {
    /// Points interpolated, per landmark.
    pub filled: Vec<(String, usize)>,
    /// The elbow came from the shoulder–wrist line (ratio given).
    pub elbow_from_ratio: Option<f64>,
    /// Pelvis markers absent: the pelvis was taken parallel to the trunk.
    pub pelvis_from_trunk: bool,
}

impl PointSeries {
    /// Puts frames a camera dropped back in as missing points (NaN,
    /// confidence 0) at evenly spaced times, so the time base is uniform
    /// again and the gap filler can bridge them. A step counts as dropped
    /// frames when it exceeds 1.5 × the median step. Returns how many
    /// frames were inserted.
    pub fn fill_dropped_frames(&mut self) -> usize {
        let n = self.t_s.len();
        if n < 3 {
            return 0;
        }
        let mut steps: Vec<f64> = self.t_s.windows(2).map(|w| w[1] - w[0]).collect();
        steps.sort_by(f64::total_cmp);
        let dt = steps[steps.len() / 2];
        if !(dt.is_finite() && dt > 0.0) {
            return 0;
        }
        let mut out = Self {
            t_s: Vec::with_capacity(n),
            points: Vec::with_capacity(n),
            confidence: Vec::with_capacity(n),
            manual: Vec::with_capacity(n),
            units: self.units,
        };
        let mut added = 0;
        for i in 0..n {
            if i > 0 {
                let step = self.t_s[i] - self.t_s[i - 1];
                if step > 1.5 * dt {
                    let k = (step / dt).round() as usize;
                    for j in 1..k {
                        out.t_s.push(self.t_s[i - 1] + step * j as f64 / k as f64);
                        out.points.push([nan2(); N_POINTS]);
                        out.confidence.push([0.0; N_POINTS]);
                        out.manual.push([false; N_POINTS]);
                        added += 1;
                    }
                }
            }
            out.t_s.push(self.t_s[i]);
            out.points.push(self.points[i]);
            out.confidence.push(self.confidence[i]);
            out.manual.push(self.manual[i]);
        }
        *self = out;
        added
    }

    /// Bridges gaps longer than `max_gap` frames (and at most `period_s`
    /// long) from the neighbouring kicks: the point one kick period earlier
    /// and one later (two, where neither neighbour was measured), where
    /// those were measured, shifted so the bridge
    /// meets the measured frames at both ends (a linear correction carries
    /// the drift of a kick: the camera's pan, a change of speed). Underwater
    /// kicking repeats itself to within a few per cent from kick to kick,
    /// where a smooth curve across half a kick cuts the toe's turn.
    /// Bridged points get [`BRIDGED_CONFIDENCE`]; only measured points are
    /// sources. Returns the points bridged per landmark.
    pub fn bridge_periodic(&mut self, period_s: f64, max_gap: usize) -> Vec<(String, usize)> {
        let nf = self.frames();
        let mut report = Vec::new();
        if !(period_s.is_finite() && period_s > 0.0) || nf < 4 {
            return report;
        }
        let measured: Vec<[bool; N_POINTS]> = self
            .points
            .iter()
            .map(|p| std::array::from_fn(|i| finite2(p[i])))
            .collect();
        let t = self.t_s.clone();
        // The value of point `i` at time `x` from measured frames: the cubic
        // through the two measured frames before and the two after it (linear
        // through one and one), looking no further than a short gap away, so
        // a source may itself have lost a frame or two.
        let reach = max_gap + 2;
        let at = |pts: &[[[f64; 2]; N_POINTS]], i: usize, x: f64| -> Option<[f64; 2]> {
            let k = t.partition_point(|&v| v <= x);
            if k == 0 || k >= nf {
                return None;
            }
            let before: Vec<usize> = (k.saturating_sub(reach)..k)
                .rev()
                .filter(|&f| measured[f][i])
                .take(2)
                .collect();
            let after: Vec<usize> = (k..(k + reach).min(nf))
                .filter(|&f| measured[f][i])
                .take(2)
                .collect();
            let (Some(&b0), Some(&a0)) = (before.first(), after.first()) else {
                return None;
            };
            // The bracketing frames must be close: a short gap at most.
            if a0 - b0 > max_gap + 1 {
                return None;
            }
            let nodes: Vec<usize> = if before.len() == 2 && after.len() == 2 {
                vec![before[1], b0, a0, after[1]]
            } else {
                vec![b0, a0]
            };
            let mut out = [0.0; 2];
            for (c, o) in out.iter_mut().enumerate() {
                // Lagrange through the nodes (non-uniform frame times).
                *o = nodes
                    .iter()
                    .map(|&j| {
                        let w: f64 = nodes
                            .iter()
                            .filter(|&&m| m != j)
                            .map(|&m| (x - t[m]) / (t[j] - t[m]))
                            .product();
                        w * pts[j][i][c]
                    })
                    .sum();
            }
            Some(out)
        };
        let source = self.points.clone();
        for l in self.needed() {
            let i = l.index();
            let mut count = 0;
            let mut f = 0;
            while f < nf {
                if measured[f][i] {
                    f += 1;
                    continue;
                }
                let a = f;
                while f < nf && !measured[f][i] {
                    f += 1;
                }
                let b = f;
                if b - a <= max_gap || a == 0 || b >= nf || t[b] - t[a - 1] > period_s {
                    continue;
                }
                let (ta, tb) = (t[a - 1], t[b]);
                let mut sum = vec![[0.0; 2]; b - a];
                let mut used = 0;
                // The kicks either side; two kicks away only where neither
                // neighbour was measured (gaps a kick apart).
                for shift in [-period_s, period_s, -2.0 * period_s, 2.0 * period_s] {
                    if used > 0 && shift.abs() > 1.5 * period_s {
                        break;
                    }
                    let Some(src): Option<Vec<[f64; 2]>> =
                        (a - 1..=b).map(|k| at(&source, i, t[k] + shift)).collect()
                    else {
                        continue;
                    };
                    let (first, last) = (src[0], src[src.len() - 1]);
                    for (j, k) in (a..b).enumerate() {
                        let w = (t[k] - ta) / (tb - ta);
                        for c in 0..2 {
                            let ea = source[a - 1][i][c] - first[c];
                            let eb = source[b][i][c] - last[c];
                            sum[j][c] += src[j + 1][c] + ea + w * (eb - ea);
                        }
                    }
                    used += 1;
                }
                if used == 0 {
                    continue;
                }
                for (j, k) in (a..b).enumerate() {
                    self.points[k][i] = [sum[j][0] / used as f64, sum[j][1] / used as f64];
                    self.confidence[k][i] = BRIDGED_CONFIDENCE;
                    count += 1;
                }
            }
            if count > 0 {
                report.push((l.name().to_string(), count));
            }
        }
        report
    }

    /// Frames `r` only.
    pub fn slice(&self, r: std::ops::Range<usize>) -> Self {
        Self {
            t_s: self.t_s[r.clone()].to_vec(),
            points: self.points[r.clone()].to_vec(),
            confidence: self.confidence[r.clone()].to_vec(),
            manual: self.manual[r].to_vec(),
            units: self.units,
        }
    }

    /// Tracked points below [`LOW_CONFIDENCE`] (predictions the tracker
    /// coasted on, not seen) become missing, so that they are bridged from
    /// points that were seen or, where the gap is too long, left out of the
    /// solve; hand-digitised points stay. Returns how many were cleared.
    pub fn clear_uncertain(&mut self) -> usize {
        let mut n = 0;
        for f in 0..self.frames() {
            for i in 0..N_POINTS {
                if !self.manual[f][i]
                    && self.confidence[f][i] < LOW_CONFIDENCE
                    && finite2(self.points[f][i])
                {
                    self.points[f][i] = nan2();
                    n += 1;
                }
            }
        }
        n
    }

    /// The landmarks a solve needs (the elbow comes from the shoulder–wrist
    /// line and the pelvis from the trunk when they are missing).
    fn needed(&self) -> Vec<Landmark> {
        let pelvis_absent = self.points.iter().all(|p| {
            !finite2(p[Landmark::PelvisLower.index()]) || !finite2(p[Landmark::PelvisUpper.index()])
        });
        Landmark::ALL
            .into_iter()
            .filter(|l| {
                *l != Landmark::Elbow
                    && !(pelvis_absent
                        && matches!(l, Landmark::PelvisLower | Landmark::PelvisUpper))
            })
            .collect()
    }

    /// Runs of frames where a needed landmark is missing for longer than
    /// `max_gap` frames: (frames, landmark). Sorted by start.
    pub fn long_gaps(&self, max_gap: usize) -> Vec<(std::ops::Range<usize>, Landmark)> {
        let nf = self.frames();
        let mut out = Vec::new();
        for l in self.needed() {
            let i = l.index();
            let mut f = 0;
            while f < nf {
                if finite2(self.points[f][i]) {
                    f += 1;
                    continue;
                }
                let a = f;
                while f < nf && !finite2(self.points[f][i]) {
                    f += 1;
                }
                if f - a > max_gap {
                    out.push((a..f, l));
                }
            }
        }
        out.sort_by_key(|(r, _)| (r.start, r.end));
        out
    }

    /// The stretches of frames between long gaps (see [`Self::long_gaps`])
    /// that are at least `min_frames` long.
    pub fn stretches(&self, max_gap: usize, min_frames: usize) -> Vec<std::ops::Range<usize>> {
        let nf = self.frames();
        let mut bad = vec![false; nf];
        for (r, _) in self.long_gaps(max_gap) {
            for b in &mut bad[r] {
                *b = true;
            }
        }
        let mut out = Vec::new();
        let mut f = 0;
        while f < nf {
            if bad[f] {
                f += 1;
                continue;
            }
            let a = f;
            while f < nf && !bad[f] {
                f += 1;
            }
            if f - a >= min_frames {
                out.push(a..f);
            }
        }
        out
    }

    pub fn new(units: Units) -> Self {
        Self {
            t_s: Vec::new(),
            points: Vec::new(),
            confidence: Vec::new(),
            manual: Vec::new(),
            units,
        }
    }

    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    pub fn push(&mut self, t_s: f64, points: [[f64; 2]; N_POINTS], confidence: [f64; N_POINTS]) {
        self.t_s.push(t_s);
        self.points.push(points);
        self.confidence.push(confidence);
        self.manual.push([false; N_POINTS]);
    }

    pub fn get(&self, frame: usize, l: Landmark) -> [f64; 2] {
        self.points[frame][l.index()]
    }

    /// Points whose confidence is below [`LOW_CONFIDENCE`] or that are
    /// missing: (frame, landmark), for the digitiser to review.
    pub fn flagged(&self) -> Vec<(usize, Landmark)> {
        let mut out = Vec::new();
        for f in 0..self.frames() {
            for l in Landmark::ALL {
                let i = l.index();
                if l == Landmark::Elbow {
                    continue;
                }
                if !finite2(self.points[f][i]) || self.confidence[f][i] < LOW_CONFIDENCE {
                    out.push((f, l));
                }
            }
        }
        out
    }

    fn check_times(&self) -> Result<(), KinematicsError> {
        for (i, t) in self.t_s.iter().enumerate() {
            if !t.is_finite() || (i > 0 && *t <= self.t_s[i - 1]) {
                return Err(KinematicsError::BadTime { frame: i });
            }
        }
        Ok(())
    }

    /// Parametric length toe tip → ankle → knee → hip → shoulder (the
    /// thesis's "height" in pixels, §4.2), median over the frames where all
    /// five points exist.
    pub fn toe_to_shoulder_length(&self) -> Option<f64> {
        let chain = [
            Landmark::ToeTip,
            Landmark::Ankle,
            Landmark::Knee,
            Landmark::Hip,
            Landmark::Shoulder,
        ];
        let mut v: Vec<f64> = self
            .points
            .iter()
            .filter_map(|p| {
                let ok = chain.iter().all(|l| finite2(p[l.index()]));
                ok.then(|| {
                    chain
                        .windows(2)
                        .map(|w| dist(p[w[0].index()], p[w[1].index()]))
                        .sum()
                })
            })
            .collect();
        median(&mut v)
    }

    /// Pixel-to-metre scale as the thesis takes it: the athlete's height
    /// equals `toe_shoulder_fraction` × the toe-to-shoulder parametric
    /// length (the thesis uses 1; the default body file gives the fraction
    /// for real proportions).
    pub fn scale_from_height(
        &self,
        height_m: f64,
        toe_shoulder_fraction: f64,
    ) -> Result<f64, KinematicsError> {
        if !(height_m > 0.3 && height_m < 3.0) {
            return Err(KinematicsError::BadScale(format!(
                "height {height_m} m is not plausible"
            )));
        }
        if !(toe_shoulder_fraction > 0.3 && toe_shoulder_fraction <= 1.2) {
            return Err(KinematicsError::BadScale(format!(
                "toe-to-shoulder fraction {toe_shoulder_fraction} is not plausible"
            )));
        }
        let px = self.toe_to_shoulder_length().ok_or_else(|| {
            KinematicsError::BadScale(
                "no frame has toe tip, ankle, knee, hip and shoulder to measure the height".into(),
            )
        })?;
        let s = px / (height_m * toe_shoulder_fraction);
        if s.is_finite() && s > 0.0 {
            Ok(s)
        } else {
            Err(KinematicsError::BadScale(
                "zero body length in pixels".into(),
            ))
        }
    }

    /// The same points in metres, in the global frame with the head towards
    /// +x: pixels are divided by the scale and `v` turned up; a swimmer
    /// filmed from the left (head towards −x) is mirrored so the angle
    /// conventions hold. `px_per_m` overrides the series' own scale.
    pub fn to_metres(&self, px_per_m: Option<f64>) -> Result<PointSeries, KinematicsError> {
        let mut out = self.clone();
        if let Units::Pixels { px_per_m: own } = self.units {
            let s = px_per_m.or(own).ok_or(KinematicsError::NoScale)?;
            if !(s.is_finite() && s > 0.0) {
                return Err(KinematicsError::BadScale(format!("{s} px/m")));
            }
            for p in out.points.iter_mut().flat_map(|f| f.iter_mut()) {
                *p = [p[0] / s, -p[1] / s];
            }
            out.units = Units::Metres;
        }
        let (mut sum, mut n) = (0.0, 0);
        for f in &out.points {
            let (a, b) = (f[Landmark::ToeTip.index()], f[Landmark::Fingertip.index()]);
            if finite2(a) && finite2(b) {
                sum += b[0] - a[0];
                n += 1;
            }
        }
        if n > 0 && sum < 0.0 {
            for p in out.points.iter_mut().flat_map(|f| f.iter_mut()) {
                p[0] = -p[0];
            }
        }
        Ok(out)
    }

    /// Fills what can be filled: interior and end gaps of at most `max_gap`
    /// frames by linear interpolation in time (ends hold the nearest value),
    /// the elbow from the shoulder–wrist line (thesis §4.2: digitised once,
    /// its relative position kept; `default_elbow_ratio` if never given),
    /// and absent pelvis markers from the trunk direction. A required point
    /// with a longer gap is an error naming it.
    pub fn fill_gaps(
        &mut self,
        max_gap: usize,
        default_elbow_ratio: f64,
    ) -> Result<GapReport, KinematicsError> {
        self.check_times()?;
        let nf = self.frames();
        let mut report = GapReport::default();
        // Elbow ratio along shoulder → wrist from the frames that have it.
        let (s, e, w) = (
            Landmark::Shoulder.index(),
            Landmark::Elbow.index(),
            Landmark::Wrist.index(),
        );
        let mut ratios: Vec<f64> = self
            .points
            .iter()
            .filter(|p| finite2(p[s]) && finite2(p[e]) && finite2(p[w]))
            .filter_map(|p| {
                let d = dist(p[s], p[w]);
                (d > 0.0).then(|| {
                    ((p[e][0] - p[s][0]) * (p[w][0] - p[s][0])
                        + (p[e][1] - p[s][1]) * (p[w][1] - p[s][1]))
                        / (d * d)
                })
            })
            .collect();
        let elbow_ratio = median(&mut ratios).unwrap_or(default_elbow_ratio);
        let pelvis_absent = self.points.iter().all(|p| {
            !finite2(p[Landmark::PelvisLower.index()]) || !finite2(p[Landmark::PelvisUpper.index()])
        });
        for l in Landmark::ALL {
            if l == Landmark::Elbow
                || (pelvis_absent && matches!(l, Landmark::PelvisLower | Landmark::PelvisUpper))
            {
                continue;
            }
            let i = l.index();
            let missing: Vec<bool> = self.points.iter().map(|p| !finite2(p[i])).collect();
            let n_missing = missing.iter().filter(|&&m| m).count();
            if n_missing == 0 {
                continue;
            }
            let longest = longest_run(&missing);
            if longest > max_gap || n_missing == nf {
                return Err(KinematicsError::MissingPoint {
                    landmark: l.name(),
                    missing: n_missing,
                    frames: nf,
                    longest_gap: longest,
                    max_gap,
                });
            }
            let known: Vec<usize> = (0..nf).filter(|&f| !missing[f]).collect();
            // Slope at a known frame from its known neighbour on the far
            // side of the gap's edge (the secant across the gap where none).
            let slope = |k: usize, nb: Option<usize>, other: usize| -> [f64; 2] {
                let (j, pj) = match nb.filter(|&j| !missing[j]) {
                    Some(j) => (j, self.points[j][i]),
                    None => (other, self.points[other][i]),
                };
                let dt = self.t_s[k] - self.t_s[j];
                let pk = self.points[k][i];
                [(pk[0] - pj[0]) / dt, (pk[1] - pj[1]) / dt]
            };
            let mut fills = Vec::with_capacity(n_missing);
            for f in (0..nf).filter(|&f| missing[f]) {
                let after = known.partition_point(|&k| k < f);
                let p = match (after.checked_sub(1).map(|k| known[k]), known.get(after)) {
                    // Cubic Hermite across the gap: a point moving through a
                    // kick's turn keeps its curvature, where a straight line
                    // would cut the turn short and shrink the amplitude.
                    (Some(a), Some(&b)) => {
                        let h = self.t_s[b] - self.t_s[a];
                        let r = (self.t_s[f] - self.t_s[a]) / h;
                        let (pa, pb) = (self.points[a][i], self.points[b][i]);
                        let ma = slope(a, a.checked_sub(1), b);
                        let mb = slope(b, Some(b + 1).filter(|&j| j < nf), a);
                        let (h00, h10, h01, h11) = (
                            2.0 * r.powi(3) - 3.0 * r * r + 1.0,
                            r.powi(3) - 2.0 * r * r + r,
                            -2.0 * r.powi(3) + 3.0 * r * r,
                            r.powi(3) - r * r,
                        );
                        [
                            h00 * pa[0] + h10 * h * ma[0] + h01 * pb[0] + h11 * h * mb[0],
                            h00 * pa[1] + h10 * h * ma[1] + h01 * pb[1] + h11 * h * mb[1],
                        ]
                    }
                    (Some(a), None) => self.points[a][i],
                    (None, Some(&b)) => self.points[b][i],
                    (None, None) => unreachable!("at least one known frame"),
                };
                fills.push((f, p));
            }
            // Written after: the slopes read only frames that were seen.
            for (f, p) in fills {
                self.points[f][i] = p;
                self.confidence[f][i] = 0.0;
            }
            report.filled.push((l.name().to_string(), n_missing));
        }
        for p in &mut self.points {
            if !finite2(p[e]) {
                p[e] = [
                    p[s][0] + elbow_ratio * (p[w][0] - p[s][0]),
                    p[s][1] + elbow_ratio * (p[w][1] - p[s][1]),
                ];
            }
        }
        report.elbow_from_ratio = Some(elbow_ratio);
        if pelvis_absent {
            let (h, lo, up) = (
                Landmark::Hip.index(),
                Landmark::PelvisLower.index(),
                Landmark::PelvisUpper.index(),
            );
            for p in &mut self.points {
                let d = [p[s][0] - p[h][0], p[s][1] - p[h][1]];
                p[lo] = p[h];
                p[up] = [p[h][0] + 0.2 * d[0], p[h][1] + 0.2 * d[1]];
            }
            report.pelvis_from_trunk = true;
        }
        Ok(report)
    }

    /// CSV text in the documented format (`docs/kinematics.md`).
    pub fn to_csv(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let (ax, az) = match self.units {
            Units::Metres => {
                s.push_str("# poolside kinematics\n# units: m\n");
                ("x_m", "z_m")
            }
            Units::Pixels { px_per_m } => {
                s.push_str("# poolside kinematics\n# units: px\n");
                if let Some(k) = px_per_m {
                    let _ = writeln!(s, "# px_per_m: {k}");
                }
                ("u_px", "v_px")
            }
        };
        s.push_str("t_s");
        for l in Landmark::ALL {
            let n = l.name();
            let _ = write!(s, ",{n}_{ax},{n}_{az},{n}_conf,{n}_manual");
        }
        s.push('\n');
        let num = |v: f64| {
            if v.is_finite() {
                format!("{v:.6}")
            } else {
                String::new()
            }
        };
        for f in 0..self.frames() {
            let _ = write!(s, "{:.6}", self.t_s[f]);
            for l in Landmark::ALL {
                let i = l.index();
                let p = self.points[f][i];
                let _ = write!(
                    s,
                    ",{},{},{:.3},{}",
                    num(p[0]),
                    num(p[1]),
                    self.confidence[f][i],
                    self.manual[f][i] as u8
                );
            }
            s.push('\n');
        }
        s
    }

    pub fn write_csv(&self, path: &Path) -> Result<(), KinematicsError> {
        std::fs::write(path, self.to_csv()).map_err(|e| KinematicsError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })
    }

    pub fn read_csv(path: &Path) -> Result<Self, KinematicsError> {
        let text = std::fs::read_to_string(path).map_err(|e| KinematicsError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::parse_csv(&text)
    }

    /// Parses the documented format: `#` comment lines (`# units: m|px`,
    /// `# px_per_m: K`), a header with `t_s` and `NAME_x_m,NAME_z_m` (metres)
    /// or `NAME_u_px,NAME_v_px` (pixels) per landmark, optional `NAME_conf`
    /// and `NAME_manual`; empty cells or `nan` are missing points.
    pub fn parse_csv(text: &str) -> Result<Self, KinematicsError> {
        let bad = |line: usize, message: String| KinematicsError::Csv { line, message };
        let mut px_per_m = None;
        let mut units_comment: Option<bool> = None;
        let mut header: Option<(usize, Vec<String>)> = None;
        let mut rows: Vec<(usize, Vec<String>)> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(c) = line.strip_prefix('#') {
                let c = c.trim();
                if let Some(v) = c.strip_prefix("px_per_m:") {
                    px_per_m = Some(v.trim().parse::<f64>().map_err(|_| {
                        bad(i + 1, format!("px_per_m '{}' is not a number", v.trim()))
                    })?);
                } else if let Some(v) = c.strip_prefix("units:") {
                    units_comment = Some(match v.trim() {
                        "px" => true,
                        "m" => false,
                        o => return Err(bad(i + 1, format!("units '{o}': expected m or px"))),
                    });
                }
                continue;
            }
            let cells: Vec<String> = line.split(',').map(|c| c.trim().to_string()).collect();
            if header.is_none() {
                header = Some((i + 1, cells));
            } else {
                rows.push((i + 1, cells));
            }
        }
        let (hline, cols) = header.ok_or_else(|| bad(1, "no header line".into()))?;
        let find = |name: &str| cols.iter().position(|c| c == name);
        let t_col = find("t_s").ok_or_else(|| bad(hline, "no t_s column".into()))?;
        let has_px = Landmark::ALL
            .iter()
            .any(|l| find(&format!("{}_u_px", l.name())).is_some());
        let has_m = Landmark::ALL
            .iter()
            .any(|l| find(&format!("{}_x_m", l.name())).is_some());
        let pixels = match (has_px, has_m) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => return Err(bad(hline, "both pixel and metre columns".into())),
            (false, false) => {
                return Err(bad(
                    hline,
                    "no point columns (expected e.g. toe_tip_x_m,toe_tip_z_m or toe_tip_u_px,toe_tip_v_px)".into(),
                ));
            }
        };
        if let Some(u) = units_comment
            && u != pixels
        {
            return Err(bad(
                hline,
                "the units comment disagrees with the columns".into(),
            ));
        }
        let (ax, az) = if pixels {
            ("u_px", "v_px")
        } else {
            ("x_m", "z_m")
        };
        let mut idx = Vec::new();
        for l in Landmark::ALL {
            let n = l.name();
            let cx = find(&format!("{n}_{ax}"));
            let cz = find(&format!("{n}_{az}"));
            if cx.is_some() != cz.is_some() {
                return Err(bad(hline, format!("{n} has only one coordinate column")));
            }
            if cx.is_none() && REQUIRED.contains(&l) {
                return Err(bad(hline, format!("no columns for {n}")));
            }
            idx.push((
                cx.zip(cz),
                find(&format!("{n}_conf")),
                find(&format!("{n}_manual")),
            ));
        }
        let units = if pixels {
            Units::Pixels { px_per_m }
        } else {
            Units::Metres
        };
        let mut out = PointSeries::new(units);
        let num = |line: usize, cells: &[String], c: usize| -> Result<f64, KinematicsError> {
            let s = cells
                .get(c)
                .ok_or_else(|| bad(line, format!("row has {} cells", cells.len())))?;
            if s.is_empty() || s.eq_ignore_ascii_case("nan") {
                return Ok(f64::NAN);
            }
            s.parse::<f64>()
                .map_err(|_| bad(line, format!("'{s}' is not a number")))
        };
        for (line, cells) in &rows {
            if cells.len() != cols.len() {
                return Err(bad(
                    *line,
                    format!("{} cells, the header has {}", cells.len(), cols.len()),
                ));
            }
            let t = num(*line, cells, t_col)?;
            if !t.is_finite() {
                return Err(bad(*line, "t_s is missing".into()));
            }
            let mut p = [nan2(); N_POINTS];
            let mut c = [1.0; N_POINTS];
            let mut m = [false; N_POINTS];
            for (i, (xz, cc, mc)) in idx.iter().enumerate() {
                if let Some((cx, cz)) = xz {
                    p[i] = [num(*line, cells, *cx)?, num(*line, cells, *cz)?];
                }
                if let Some(cc) = cc {
                    let v = num(*line, cells, *cc)?;
                    c[i] = if v.is_finite() {
                        v.clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                }
                if let Some(mc) = mc {
                    m[i] = num(*line, cells, *mc)? == 1.0;
                }
                if !finite2(p[i]) {
                    c[i] = 0.0;
                }
            }
            out.push(t, p, c);
            *out.manual.last_mut().expect("pushed") = m;
        }
        out.check_times().map_err(|e| match e {
            KinematicsError::BadTime { frame } => bad(
                rows[frame].0,
                "t_s must increase strictly from row to row".into(),
            ),
            e => e,
        })?;
        Ok(out)
    }
}

fn longest_run(v: &[bool]) -> usize {
    let (mut best, mut run) = (0, 0);
    for &m in v {
        run = if m { run + 1 } else { 0 };
        best = best.max(run);
    }
    best
}

pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Anatomical segment angle (CCW from anterior, radians) of the vector
/// `from → to` given in the global frame: the prone mapping turns global
/// inclinations by +90°.
fn anatomical(from: [f64; 2], to: [f64; 2]) -> f64 {
    (to[1] - from[1]).atan2(to[0] - from[0]) + PI / 2.0
}

/// Segment directions of one frame of points in metres (global frame).
pub fn segment_angles_of(p: &[[f64; 2]; N_POINTS]) -> SegmentAngles {
    let g = |l: Landmark| p[l.index()];
    SegmentAngles {
        foot: anatomical(g(Landmark::Ankle), g(Landmark::ToeTip)),
        shank: anatomical(g(Landmark::Knee), g(Landmark::Ankle)),
        thigh: anatomical(g(Landmark::Hip), g(Landmark::Knee)),
        pelvis: anatomical(g(Landmark::PelvisLower), g(Landmark::PelvisUpper)),
        trunk: anatomical(g(Landmark::Hip), g(Landmark::Shoulder)),
        arm: anatomical(g(Landmark::Shoulder), g(Landmark::Wrist)),
        hand: anatomical(g(Landmark::Wrist), g(Landmark::Fingertip)),
    }
}

/// Joint angles over time, radians, each joint unwrapped in time.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSeries {
    pub t_s: Vec<f64>,
    pub angles: Vec<JointAngles>,
}

fn set_joint(a: &mut JointAngles, j: Joint, v: f64) {
    a.set(j, v);
}

impl JointSeries {
    /// ISB joint angles of every frame (points in metres, gaps filled).
    pub fn from_points(points: &PointSeries) -> Result<Self, KinematicsError> {
        let mut angles: Vec<JointAngles> = Vec::with_capacity(points.frames());
        for (f, p) in points.points.iter().enumerate() {
            if p.iter().any(|q| !finite2(*q)) {
                return Err(KinematicsError::MissingPoint {
                    landmark: Landmark::ALL[p.iter().position(|q| !finite2(*q)).unwrap_or(0)]
                        .name(),
                    missing: 1,
                    frames: points.frames(),
                    longest_gap: 1,
                    max_gap: 0,
                });
            }
            let a = joint_angles_from_segments(&segment_angles_of(p));
            angles.push(a);
            let _ = f;
        }
        let mut s = Self {
            t_s: points.t_s.clone(),
            angles,
        };
        s.unwrap_in_time();
        Ok(s)
    }

    pub fn series(&self, j: Joint) -> Vec<f64> {
        self.angles.iter().map(|a| a.get(j)).collect()
    }

    fn set_series(&mut self, j: Joint, v: &[f64]) {
        for (a, &x) in self.angles.iter_mut().zip(v) {
            set_joint(a, j, x);
        }
    }

    fn unwrap_in_time(&mut self) {
        for j in Joint::ALL {
            let mut v = self.series(j);
            for i in 1..v.len() {
                let d = v[i] - v[i - 1];
                v[i] -= (d / (2.0 * PI)).round() * 2.0 * PI;
            }
            self.set_series(j, &v);
        }
    }

    /// Filtered copy.
    pub fn filtered(&self, filter: &AngleFilter) -> Result<Self, KinematicsError> {
        let mut out = self.clone();
        for j in Joint::ALL {
            let v = filter.apply(&self.t_s, &self.series(j))?;
            out.set_series(j, &v);
        }
        Ok(out)
    }
}

/// How joint angles (and the hip path) are smoothed (thesis §4.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleFilter {
    None,
    /// Zero-lag second-order Butterworth, double pass, −3 dB at the cutoff
    /// (`analysis::filter`); needs near-uniform frame times.
    Butterworth {
        cutoff_hz: f64,
    },
    /// Zero-lag fourth-order Butterworth (`analysis::filter::lowpass4_filtfilt`).
    Butterworth4 {
        cutoff_hz: f64,
    },
    /// Least-squares Fourier series of the kick frequency with `harmonics`
    /// terms (thesis §5.4 uses five).
    Fourier {
        harmonics: usize,
        frequency_hz: f64,
    },
}

impl Default for AngleFilter {
    fn default() -> Self {
        AngleFilter::Butterworth { cutoff_hz: 6.0 }
    }
}

impl AngleFilter {
    pub fn apply(&self, t_s: &[f64], v: &[f64]) -> Result<Vec<f64>, KinematicsError> {
        match *self {
            AngleFilter::None => Ok(v.to_vec()),
            AngleFilter::Butterworth { cutoff_hz } => {
                let dt = uniform_step(t_s)?;
                lowpass_filtfilt(v, cutoff_hz, 1.0 / dt).map_err(KinematicsError::Filter)
            }
            AngleFilter::Fourier {
                harmonics,
                frequency_hz,
            } => fourier_fit(t_s, v, frequency_hz, harmonics),
            AngleFilter::Butterworth4 { cutoff_hz } => {
                let dt = uniform_step(t_s)?;
                crate::analysis::filter::lowpass4_filtfilt(v, cutoff_hz, 1.0 / dt)
                    .map_err(KinematicsError::Filter)
            }
        }
    }
}

/// The frame step of near-uniform frame times (a digital filter needs them).
fn uniform_step(t_s: &[f64]) -> Result<f64, KinematicsError> {
    let n = t_s.len();
    if n < 4 {
        return Err(KinematicsError::TooFewFrames { need: 4, got: n });
    }
    let dt = (t_s[n - 1] - t_s[0]) / (n - 1) as f64;
    let worst = t_s
        .windows(2)
        .map(|w| ((w[1] - w[0]) - dt).abs())
        .fold(0.0, f64::max);
    if worst > 0.25 * dt {
        return Err(KinematicsError::Filter(format!(
            "frame times are not uniform (a step differs from the mean {:.4} s by {:.4} s); use the Fourier fit",
            dt, worst
        )));
    }
    Ok(dt)
}

/// Least-squares fit of `mean + slope·t + Σ a_h cos(hωt) + b_h sin(hωt)`
/// (normal equations, small dense system), evaluated at `t_s`. The linear
/// term carries what is not periodic: the hip's progress across the frame
/// (a ramp, which a pure Fourier series turns into a saw-tooth of errors of
/// tens of centimetres and the accelerations of hundreds of m/s² at the
/// ends) and a slow drift of a mean angle.
pub fn fourier_fit(
    t_s: &[f64],
    v: &[f64],
    frequency_hz: f64,
    harmonics: usize,
) -> Result<Vec<f64>, KinematicsError> {
    let k = 2 + 2 * harmonics;
    if !(frequency_hz.is_finite() && frequency_hz > 0.0) {
        return Err(KinematicsError::Filter(format!(
            "Fourier fit needs a positive kick frequency, got {frequency_hz}"
        )));
    }
    if t_s.len() < k + 1 {
        return Err(KinematicsError::TooFewFrames {
            need: k + 1,
            got: t_s.len(),
        });
    }
    let w = 2.0 * PI * frequency_hz;
    // The ramp on [−1, 1] over the record keeps the normal equations
    // conditioned like the harmonics.
    let half_span = (0.5 * (t_s[t_s.len() - 1] - t_s[0])).max(f64::MIN_POSITIVE);
    let basis = |t: f64| -> Vec<f64> {
        let mut b = vec![1.0, t / half_span - 1.0];
        for h in 1..=harmonics {
            b.push((h as f64 * w * t).cos());
            b.push((h as f64 * w * t).sin());
        }
        b
    };
    let mut a = vec![vec![0.0; k]; k];
    let mut rhs = vec![0.0; k];
    let t0 = t_s[0];
    for (&t, &y) in t_s.iter().zip(v) {
        let b = basis(t - t0);
        for i in 0..k {
            rhs[i] += b[i] * y;
            for j in 0..k {
                a[i][j] += b[i] * b[j];
            }
        }
    }
    let c = solve_dense(a, rhs)
        .ok_or_else(|| KinematicsError::Filter("Fourier fit is singular".into()))?;
    Ok(t_s
        .iter()
        .map(|&t| basis(t - t0).iter().zip(&c).map(|(b, c)| b * c).sum())
        .collect())
}

/// Gaussian elimination with partial pivoting.
pub(crate) fn solve_dense(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..n {
            let f = a[r][col] / a[col][col];
            let pivot_row = a[col].clone();
            for (x, p) in a[r][col..n].iter_mut().zip(&pivot_row[col..n]) {
                *x -= f * p;
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|c| a[r][c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

/// Mean segment lengths over the frames (thesis §4.2: the digitised
/// lengths wander from frame to frame; the mean represents each).
pub fn mean_lengths(points: &PointSeries) -> Result<SegmentLengths, KinematicsError> {
    let n = points.frames();
    if n == 0 {
        return Err(KinematicsError::TooFewFrames { need: 1, got: 0 });
    }
    // The thesis takes the mean; the median equals it on clean data and
    // is not dragged away by one wrong point.
    let m = |a: Landmark, b: Landmark| -> f64 {
        let mut v: Vec<f64> = points
            .points
            .iter()
            .map(|p| dist(p[a.index()], p[b.index()]))
            .filter(|d| d.is_finite())
            .collect();
        median(&mut v).unwrap_or(f64::NAN)
    };
    use Landmark::*;
    let l = SegmentLengths {
        foot_m: m(Ankle, ToeTip),
        shank_m: m(Knee, Ankle),
        thigh_m: m(Hip, Knee),
        trunk_m: m(Hip, Shoulder),
        upper_arm_m: m(Shoulder, Elbow),
        forearm_m: m(Elbow, Wrist),
        hand_m: m(Wrist, Fingertip),
        pelvis_marker_m: m(PelvisLower, PelvisUpper),
    };
    let all = [
        l.foot_m,
        l.shank_m,
        l.thigh_m,
        l.trunk_m,
        l.upper_arm_m,
        l.forearm_m,
        l.hand_m,
    ];
    if all.iter().any(|x| !(x.is_finite() && *x > 1e-6)) {
        return Err(KinematicsError::DegenerateSegment { frame: 0 });
    }
    Ok(l)
}

/// Global direction of an anatomical angle (prone mapping).
fn global_dir(alpha: f64) -> [f64; 2] {
    [alpha.sin(), -alpha.cos()]
}

/// Thesis §4.4: the points rebuilt from the hip position, the joint angles
/// and the segment lengths (straight arm: the elbow on the shoulder–wrist
/// line). The pelvis markers are placed along the pelvis axis about the hip
/// (for display; they carry no length into the thrust model).
pub fn rebuild_points(
    hip: [f64; 2],
    angles: &JointAngles,
    l: &SegmentLengths,
) -> [[f64; 2]; N_POINTS] {
    let s = segment_angles(angles);
    let add = |p: [f64; 2], a: f64, k: f64| {
        let d = global_dir(a);
        [p[0] + k * d[0], p[1] + k * d[1]]
    };
    let knee = add(hip, s.thigh, l.thigh_m);
    let ankle = add(knee, s.shank, l.shank_m);
    let toe = add(ankle, s.foot, l.foot_m);
    let shoulder = add(hip, s.trunk, l.trunk_m);
    let elbow = add(shoulder, s.arm, l.upper_arm_m);
    let wrist = add(elbow, s.arm, l.forearm_m);
    let finger = add(wrist, s.hand, l.hand_m);
    let pl = add(hip, s.pelvis, -0.5 * l.pelvis_marker_m);
    let pu = add(hip, s.pelvis, 0.5 * l.pelvis_marker_m);
    [
        toe, ankle, knee, hip, pl, pu, shoulder, elbow, wrist, finger,
    ]
}

/// Points from IMU (or any) joint angles and segment lengths, with the hip
/// path if known (else the hip stays at the origin: a body fixed at the hip,
/// to be placed in the pool by the measured speed).
pub fn points_from_joint_angles(
    angles: &JointSeries,
    lengths: &SegmentLengths,
    hip_path: Option<&[[f64; 2]]>,
) -> PointSeries {
    let mut out = PointSeries::new(Units::Metres);
    for (i, a) in angles.angles.iter().enumerate() {
        let hip = hip_path
            .and_then(|h| h.get(i).copied())
            .unwrap_or([0.0, 0.0]);
        out.push(
            angles.t_s[i],
            rebuild_points(hip, a, lengths),
            [1.0; N_POINTS],
        );
    }
    out
}

/// One kick cycle, from the start of the up-kick (the toe tip at its lowest)
/// to the next.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Kick {
    pub index: usize,
    pub start_s: f64,
    pub end_s: f64,
    /// First and last frame inside the kick.
    pub start_frame: usize,
    pub end_frame: usize,
    /// Toe tip vertical peak-to-peak (highest point minus the mean of the
    /// two lowest that bound the kick), m.
    pub amplitude_m: f64,
    pub frequency_hz: f64,
}

/// Sub-sample extremum of a parabola through three samples: (time, value).
fn parabolic(t: [f64; 3], v: [f64; 3]) -> (f64, f64) {
    // Fit v = a + b (t - t1) + c (t - t1)^2 through the three points.
    let (h0, h2) = (t[0] - t[1], t[2] - t[1]);
    let (d0, d2) = (v[0] - v[1], v[2] - v[1]);
    let den = h0 * h2 * (h2 - h0);
    if den.abs() < 1e-300 {
        return (t[1], v[1]);
    }
    let c = (d2 * h0 - d0 * h2) / den;
    let b = (d0 * h2 * h2 - d2 * h0 * h0) / den;
    if c.abs() < 1e-300 {
        return (t[1], v[1]);
    }
    let dt = (-b / (2.0 * c)).clamp(h0, h2);
    (t[1] + dt, v[1] + b * dt + c * dt * dt)
}

fn refine(t: &[f64], v: &[f64], i: usize) -> (f64, f64) {
    if i == 0 || i + 1 >= v.len() {
        return (t[i], v[i]);
    }
    parabolic([t[i - 1], t[i], t[i + 1]], [v[i - 1], v[i], v[i + 1]])
}

/// Kick cycles from the toe tip's height: each starts where the toe is
/// lowest (start of the up-kick), found by hysteresis on 30 % of the range
/// and placed between frames by a parabola.
pub fn detect_kicks(t_s: &[f64], toe_z: &[f64]) -> Vec<Kick> {
    let finite: Vec<f64> = toe_z.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.len() < 5 || t_s.len() != toe_z.len() {
        return Vec::new();
    }
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if hi - lo <= 0.0 {
        return Vec::new();
    }
    let ext = peaks_and_troughs(toe_z, 0.3 * (hi - lo));
    // Interior troughs only (an end sample is not a found minimum).
    let troughs: Vec<usize> = ext
        .iter()
        .filter(|&&(i, peak)| !peak && i > 0 && i + 1 < toe_z.len())
        .map(|&(i, _)| i)
        .collect();
    let mut kicks = Vec::new();
    for w in troughs.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (ta, za) = refine(t_s, toe_z, a);
        let (tb, zb) = refine(t_s, toe_z, b);
        let top = (a..=b)
            .max_by(|&i, &j| toe_z[i].total_cmp(&toe_z[j]))
            .unwrap_or(a);
        let (_, zt) = refine(t_s, toe_z, top);
        kicks.push(Kick {
            index: kicks.len(),
            start_s: ta,
            end_s: tb,
            start_frame: a,
            end_frame: b,
            amplitude_m: zt - 0.5 * (za + zb),
            frequency_hz: 1.0 / (tb - ta),
        });
    }
    kicks
}

/// Kick frequency over whole kicks: number of kicks over their total time.
pub fn kick_frequency_hz(kicks: &[Kick]) -> Option<f64> {
    let (first, last) = (kicks.first()?, kicks.last()?);
    let span = last.end_s - first.start_s;
    (span > 0.0).then(|| kicks.len() as f64 / span)
}

/// Mean per-kick amplitude.
pub fn kick_amplitude_m(kicks: &[Kick]) -> Option<f64> {
    (!kicks.is_empty())
        .then(|| kicks.iter().map(|k| k.amplitude_m).sum::<f64>() / kicks.len() as f64)
}

/// Strouhal number `St = A f / V` (thesis Table 5.1); `None` when the speed
/// is not positive.
pub fn strouhal(amplitude_m: f64, frequency_hz: f64, speed_m_s: f64) -> Option<f64> {
    let st = amplitude_m * frequency_hz / speed_m_s;
    (speed_m_s > 1e-6 && st.is_finite()).then_some(st)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 15-frame gap (0.3 s, most of a 2.75 Hz kick) in every point of the
    /// virtual swimmer's t1 swim, filmed at 50 fps with the camera following
    /// at the mean speed: bridged from the neighbouring kicks, the points
    /// are within 1 cm of the truth (the swim's slow speed swing and the
    /// kick's own drift are what is left); the cubic across the same gap
    /// misses the toe's turn by decimetres. Measured: 0.23 cm (a source kick
    /// itself two frames short) against 25 cm.
    #[test]
    fn a_long_gap_is_bridged_from_the_neighbouring_kicks() {
        use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let (fps, n) = (50.0, 200);
        let mut s = PointSeries::new(Units::Metres);
        for k in 0..n {
            let t = 1.0 + k as f64 / fps;
            let mut p = sw.pose(t).points;
            // The camera pans at the mean speed.
            for q in &mut p {
                q[0] -= sw.params.mean_velocity_m_s * t;
            }
            s.push(t, p, [1.0; N_POINTS]);
        }
        let truth = s.clone();
        let gap = 90..105;
        // The gap, and two frames lost in the kick before it (a source may
        // have short gaps of its own).
        for f in gap.clone().chain([78, 79]) {
            for i in 0..N_POINTS {
                s.points[f][i] = nan2();
            }
        }
        let mut cubic = s.clone();
        let period = 1.0 / sw.params.kick_frequency_hz;
        let report = s.bridge_periodic(period, 4);
        assert!(
            report.iter().any(|(n, c)| n == "toe_tip" && *c == 15),
            "{report:?}"
        );
        let worst = |a: &PointSeries| -> f64 {
            let mut w: f64 = 0.0;
            for f in gap.clone() {
                for l in [
                    Landmark::ToeTip,
                    Landmark::Ankle,
                    Landmark::Knee,
                    Landmark::Hip,
                    Landmark::Fingertip,
                ] {
                    let (p, q) = (a.points[f][l.index()], truth.points[f][l.index()]);
                    w = w.max(dist(p, q));
                }
            }
            w
        };
        let e = worst(&s);
        assert!(
            !s.points[78][0][0].is_finite(),
            "short gaps are left to the cubic"
        );
        cubic.fill_gaps(20, 0.5).unwrap();
        let ec = worst(&cubic);
        println!(
            "15-frame gap: worst point {:.2} cm bridged from the kicks, {:.1} cm by a cubic",
            100.0 * e,
            100.0 * ec
        );
        assert!(e < 0.01, "{e} m");
        assert!(ec > 5.0 * e);
        assert_eq!(
            s.confidence[95][Landmark::ToeTip.index()],
            BRIDGED_CONFIDENCE
        );
        // Gaps a kick apart: the middle one comes from two kicks away.
        let mut three = truth.clone();
        for f in (72..87).chain(90..105).chain(108..123) {
            for i in 0..N_POINTS {
                three.points[f][i] = nan2();
            }
        }
        three.bridge_periodic(period, 4);
        let e3 = worst(&three);
        println!("three gaps a kick apart: worst point {:.2} cm", 100.0 * e3);
        assert!(e3 < 0.01, "{e3} m");
        // A gap longer than a kick is left alone.
        let mut long = truth.clone();
        for f in 60..90 {
            long.points[f][Landmark::ToeTip.index()] = nan2();
        }
        assert!(long.bridge_periodic(period, 4).is_empty());
    }

    #[test]
    fn dropped_frames_come_back_as_gaps_on_a_uniform_time_base() {
        let dt = 0.02;
        // Frames 3, 4 and 8 were dropped.
        let keep: Vec<usize> = (0..12).filter(|i| ![3, 4, 8].contains(i)).collect();
        let mut s = PointSeries {
            t_s: keep.iter().map(|&i| i as f64 * dt).collect(),
            points: keep.iter().map(|&i| [[i as f64, 0.0]; N_POINTS]).collect(),
            confidence: vec![[1.0; N_POINTS]; keep.len()],
            manual: vec![[false; N_POINTS]; keep.len()],
            units: Units::Pixels { px_per_m: None },
        };
        assert_eq!(s.fill_dropped_frames(), 3);
        assert_eq!(s.t_s.len(), 12);
        for (i, t) in s.t_s.iter().enumerate() {
            assert!((t - i as f64 * dt).abs() < 1e-12, "{i}: {t}");
        }
        for i in 0..12 {
            let dropped = [3, 4, 8].contains(&i);
            assert_eq!(s.points[i][0][0].is_nan(), dropped, "{i}");
            assert_eq!(s.confidence[i][0] == 0.0, dropped);
        }
        // A uniform series is left alone.
        assert_eq!(s.fill_dropped_frames(), 0);
    }
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};

    fn truth_series(sw: &VirtualSwimmer, fps: f64, n: usize) -> PointSeries {
        let mut s = PointSeries::new(Units::Metres);
        for k in 0..n {
            let t = k as f64 / fps;
            s.push(t, sw.pose(t).points, [1.0; N_POINTS]);
        }
        s
    }

    #[test]
    fn angles_and_lengths_of_the_virtual_swimmer_are_exact() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 4));
        let s = truth_series(&sw, 50.0, 120);
        let j = JointSeries::from_points(&s).unwrap();
        for (k, a) in j.angles.iter().enumerate() {
            let truth = sw.joint_angles(s.t_s[k]);
            for joint in Joint::ALL {
                let d = a.get(joint) - truth.get(joint);
                let d = (d + PI).rem_euclid(2.0 * PI) - PI;
                assert!(d.abs() < 1e-9, "{joint:?} frame {k}: {d}");
            }
        }
        let l = mean_lengths(&s).unwrap();
        assert!((l.thigh_m - sw.lengths.thigh_m).abs() < 1e-12);
        assert!((l.upper_arm_m - sw.lengths.upper_arm_m).abs() < 1e-12);
        // Rebuilt chain matches the truth (not the pelvis markers).
        for (k, p) in s.points.iter().enumerate() {
            let r = rebuild_points(p[Landmark::Hip.index()], &j.angles[k], &l);
            for lm in REQUIRED {
                assert!(dist(r[lm.index()], p[lm.index()]) < 1e-9, "{lm:?}");
            }
        }
    }

    #[test]
    fn kicks_frequency_amplitude_and_strouhal() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 2));
        let s = truth_series(&sw, 50.0, 300);
        let z: Vec<f64> = s.points.iter().map(|p| p[0][1]).collect();
        let kicks = detect_kicks(&s.t_s, &z);
        assert!(kicks.len() >= 7, "{}", kicks.len());
        let f = kick_frequency_hz(&kicks).unwrap();
        assert!((f / 2.75 - 1.0).abs() < 0.002, "{f}");
        let a = kick_amplitude_m(&kicks).unwrap();
        assert!((a / sw.kick_amplitude_m() - 1.0).abs() < 0.005, "{a}");
        assert!((strouhal(a, f, 1.9).unwrap() - 0.955).abs() < 0.01);
        assert!(strouhal(a, f, 0.0).is_none());
    }

    #[test]
    fn csv_round_trip_and_errors() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T2, 1));
        let mut s = truth_series(&sw, 25.0, 10);
        s.points[3][Landmark::Knee.index()] = nan2();
        s.confidence[3][Landmark::Knee.index()] = 0.0;
        let back = PointSeries::parse_csv(&s.to_csv()).unwrap();
        assert_eq!(back.frames(), 10);
        assert!(!finite2(back.points[3][Landmark::Knee.index()]));
        assert!((back.points[5][0][0] - s.points[5][0][0]).abs() < 1e-6);
        // Bad inputs are errors, not panics.
        for bad in [
            "",
            "t_s,x\n1,2\n",
            "t_s,toe_tip_x_m\n",
            "# units: px\nt_s,toe_tip_x_m,toe_tip_z_m\n",
        ] {
            assert!(PointSeries::parse_csv(bad).is_err(), "{bad:?}");
        }
        let mut text = s.to_csv();
        text.push_str("0.1,1\n");
        assert!(PointSeries::parse_csv(&text).is_err());
    }

    #[test]
    fn gaps_elbow_and_pelvis_are_filled_or_reported() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let mut s = truth_series(&sw, 50.0, 40);
        let truth = s.clone();
        for f in 10..13 {
            s.points[f][Landmark::Knee.index()] = nan2();
        }
        for f in 1..40 {
            s.points[f][Landmark::Elbow.index()] = nan2();
        }
        let r = s.fill_gaps(5, 0.5).unwrap();
        assert_eq!(r.filled, vec![("knee".to_string(), 3)]);
        let e = r.elbow_from_ratio.unwrap();
        let want = sw.lengths.upper_arm_m / (sw.lengths.upper_arm_m + sw.lengths.forearm_m);
        assert!((e - want).abs() < 1e-9);
        let e = dist(s.points[11][2], truth.points[11][2]);
        assert!(e < 0.1, "{e}");
        // A long gap names the point.
        let mut s2 = truth.clone();
        for f in 0..20 {
            s2.points[f][Landmark::Ankle.index()] = nan2();
        }
        let err = s2.fill_gaps(5, 0.5).unwrap_err().to_string();
        assert!(err.contains("ankle"), "{err}");
    }
}
