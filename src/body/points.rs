//! The point series: the digitised or tracked landmarks of every frame
//! (thesis §4.2), with confidences, gap filling and the kinematics CSV
//! (`docs/kinematics.md`). Shared by the tracker, the digitiser and the model.

use super::Landmark;
use crate::analysis::stats::median;
use serde::{Deserialize, Serialize};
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

pub(crate) fn nan2() -> [f64; 2] {
    [f64::NAN, f64::NAN]
}

pub(crate) fn finite2(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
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
