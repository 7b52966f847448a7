//! The digitiser's data (thesis §4.2): per-frame points in pixels with
//! confidence and manual flags, an undo/redo stack, the previous-frame guide,
//! the points flagged for review, save/load in the kinematics CSV format, and
//! the pixel-to-metre scale from the athlete's height (the toe-tip-to-shoulder
//! parametric length). The UI draws and clicks; this holds the truth.

use crate::analysis::stats::median;
use crate::body::Landmark;
use crate::body::points::{KinematicsError, LOW_CONFIDENCE, N_POINTS, PointSeries, Units};

/// One change, for undo.
#[derive(Debug, Clone, PartialEq)]
struct Edit {
    frame: usize,
    landmark: Landmark,
    before: ([f64; 2], f64, bool),
    after: ([f64; 2], f64, bool),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Digitisation {
    pub series: PointSeries,
    pub height_m: Option<f64>,
    undo: Vec<Edit>,
    redo: Vec<Edit>,
}

/// Mean and spread of a segment's length over the frames (thesis Fig. 4.7).
#[derive(Debug, Clone, PartialEq)]
pub struct LengthSpread {
    pub segment: &'static str,
    pub mean_px: f64,
    pub sd_px: f64,
    pub frames: usize,
}

impl Digitisation {
    /// Empty points for frames at these times.
    pub fn new(frame_t_s: &[f64]) -> Self {
        let mut s = PointSeries::new(Units::Pixels { px_per_m: None });
        for &t in frame_t_s {
            s.push(t, [[f64::NAN; 2]; N_POINTS], [0.0; N_POINTS]);
        }
        Self {
            series: s,
            height_m: None,
            undo: Vec::new(),
            redo: Vec::new(),
        }
    }

    /// Starts from tracked points (to review the flagged ones).
    pub fn from_series(series: PointSeries) -> Self {
        Self {
            series,
            height_m: None,
            undo: Vec::new(),
            redo: Vec::new(),
        }
    }

    pub fn frames(&self) -> usize {
        self.series.frames()
    }

    fn state(&self, frame: usize, l: Landmark) -> ([f64; 2], f64, bool) {
        let i = l.index();
        (
            self.series.points[frame][i],
            self.series.confidence[frame][i],
            self.series.manual[frame][i],
        )
    }

    fn apply(&mut self, frame: usize, l: Landmark, st: ([f64; 2], f64, bool)) {
        let i = l.index();
        self.series.points[frame][i] = st.0;
        self.series.confidence[frame][i] = st.1;
        self.series.manual[frame][i] = st.2;
    }

    fn edit(&mut self, frame: usize, l: Landmark, after: ([f64; 2], f64, bool)) -> bool {
        if frame >= self.frames() {
            return false;
        }
        let before = self.state(frame, l);
        self.apply(frame, l, after);
        self.undo.push(Edit {
            frame,
            landmark: l,
            before,
            after,
        });
        self.redo.clear();
        true
    }

    /// Places a point by hand (confidence 1, manual). False if the frame
    /// does not exist or the position is not finite.
    pub fn set_point(&mut self, frame: usize, l: Landmark, px: [f64; 2]) -> bool {
        if !(px[0].is_finite() && px[1].is_finite()) {
            return false;
        }
        self.edit(frame, l, (px, 1.0, true))
    }

    /// Accepts a tracked point as it is (confidence 1, manual).
    pub fn confirm_point(&mut self, frame: usize, l: Landmark) -> bool {
        if frame >= self.frames() {
            return false;
        }
        let (p, _, _) = self.state(frame, l);
        if !(p[0].is_finite() && p[1].is_finite()) {
            return false;
        }
        self.edit(frame, l, (p, 1.0, true))
    }

    pub fn clear_point(&mut self, frame: usize, l: Landmark) -> bool {
        self.edit(frame, l, ([f64::NAN; 2], 0.0, true))
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Undoes the last edit; returns the (frame, landmark) it touched.
    pub fn undo(&mut self) -> Option<(usize, Landmark)> {
        let e = self.undo.pop()?;
        self.apply(e.frame, e.landmark, e.before);
        let r = (e.frame, e.landmark);
        self.redo.push(e);
        Some(r)
    }

    pub fn redo(&mut self) -> Option<(usize, Landmark)> {
        let e = self.redo.pop()?;
        self.apply(e.frame, e.landmark, e.after);
        let r = (e.frame, e.landmark);
        self.undo.push(e);
        Some(r)
    }

    /// The guide for `frame`: each point from the nearest earlier frame
    /// that has it (drawn faintly under the cursor, as the thesis's script
    /// showed the previous frame's selection).
    pub fn guide(&self, frame: usize) -> [Option<[f64; 2]>; N_POINTS] {
        std::array::from_fn(|i| {
            (0..frame.min(self.frames()))
                .rev()
                .map(|f| self.series.points[f][i])
                .find(|p| p[0].is_finite() && p[1].is_finite())
        })
    }

    /// Where the point probably is: extrapolated from the two previous
    /// frames that have it (else the guide).
    pub fn suggestion(&self, frame: usize, l: Landmark) -> Option<[f64; 2]> {
        let i = l.index();
        let prev: Vec<usize> = (0..frame.min(self.frames()))
            .rev()
            .filter(|&f| {
                let p = self.series.points[f][i];
                p[0].is_finite() && p[1].is_finite()
            })
            .take(2)
            .collect();
        match prev.as_slice() {
            [a, b] => {
                let (pa, pb) = (self.series.points[*a][i], self.series.points[*b][i]);
                let t = &self.series.t_s;
                let r = (t[frame] - t[*a]) / (t[*a] - t[*b]);
                Some([pa[0] + r * (pa[0] - pb[0]), pa[1] + r * (pa[1] - pb[1])])
            }
            [a] => Some(self.series.points[*a][i]),
            _ => None,
        }
    }

    /// Points to review: missing or below the confidence threshold, and not
    /// set by hand (the elbow is needed once only).
    pub fn flagged(&self) -> Vec<(usize, Landmark)> {
        self.series
            .flagged()
            .into_iter()
            .filter(|&(f, l)| !self.series.manual[f][l.index()])
            .collect()
    }

    /// The first flagged point at or after `frame`.
    pub fn next_flagged(&self, frame: usize) -> Option<(usize, Landmark)> {
        self.flagged().into_iter().find(|&(f, _)| f >= frame)
    }

    /// Pixels per metre from the height (thesis §4.2: the height is the
    /// toe-tip-to-shoulder parametric length; `toe_shoulder_fraction` 1 is
    /// the thesis's rule, the default body file gives real proportions).
    pub fn scale_px_per_m(&self, toe_shoulder_fraction: f64) -> Result<f64, KinematicsError> {
        let h = self.height_m.ok_or(KinematicsError::NoScale)?;
        self.series.scale_from_height(h, toe_shoulder_fraction)
    }

    /// Per-segment pixel length spread over the frames.
    pub fn length_spread(&self) -> Vec<LengthSpread> {
        use Landmark::*;
        let segs: [(&'static str, Landmark, Landmark); 7] = [
            ("foot", Ankle, ToeTip),
            ("shank", Knee, Ankle),
            ("thigh", Hip, Knee),
            ("trunk", Hip, Shoulder),
            ("upper_arm", Shoulder, Elbow),
            ("forearm", Elbow, Wrist),
            ("hand", Wrist, Fingertip),
        ];
        segs.iter()
            .map(|&(name, a, b)| {
                let v: Vec<f64> = self
                    .series
                    .points
                    .iter()
                    .map(|p| {
                        let (pa, pb) = (p[a.index()], p[b.index()]);
                        ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2)).sqrt()
                    })
                    .filter(|d| d.is_finite())
                    .collect();
                let n = v.len();
                let mean = v.iter().sum::<f64>() / n.max(1) as f64;
                let sd = if n > 1 {
                    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
                } else {
                    0.0
                };
                LengthSpread {
                    segment: name,
                    mean_px: mean,
                    sd_px: sd,
                    frames: n,
                }
            })
            .collect()
    }

    /// Share of the (non-elbow) points that are set and trusted.
    pub fn completeness(&self) -> f64 {
        let total = self.frames() * (N_POINTS - 1);
        if total == 0 {
            return 0.0;
        }
        let ok = (0..self.frames())
            .flat_map(|f| Landmark::ALL.iter().map(move |l| (f, *l)))
            .filter(|&(_, l)| l != Landmark::Elbow)
            .filter(|&(f, l)| {
                let i = l.index();
                let p = self.series.points[f][i];
                p[0].is_finite()
                    && (self.series.manual[f][i] || self.series.confidence[f][i] >= LOW_CONFIDENCE)
            })
            .count();
        ok as f64 / total as f64
    }

    /// The kinematics CSV with `# height_m:` when known.
    pub fn to_csv(&self) -> String {
        let mut s = self.series.to_csv();
        if let Some(h) = self.height_m {
            // After the two leading comment lines.
            let at = s
                .match_indices('\n')
                .nth(1)
                .map(|(i, _)| i + 1)
                .unwrap_or(0);
            s.insert_str(at, &format!("# height_m: {h}\n"));
        }
        s
    }

    pub fn parse_csv(text: &str) -> Result<Self, KinematicsError> {
        let series = PointSeries::parse_csv(text)?;
        let mut heights: Vec<f64> = text
            .lines()
            .filter_map(|l| l.trim().strip_prefix('#'))
            .filter_map(|c| c.trim().strip_prefix("height_m:"))
            .filter_map(|v| v.trim().parse().ok())
            .collect();
        let mut d = Self::from_series(series);
        d.height_m = median(&mut heights);
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edits_undo_redo_guide_and_save() {
        let mut d = Digitisation::new(&[0.0, 0.04, 0.08, 0.12]);
        assert!(d.set_point(0, Landmark::Knee, [100.0, 200.0]));
        assert!(d.set_point(1, Landmark::Knee, [110.0, 198.0]));
        assert!(!d.set_point(9, Landmark::Knee, [1.0, 1.0]));
        assert!(!d.set_point(1, Landmark::Knee, [f64::NAN, 1.0]));
        assert_eq!(d.guide(2)[Landmark::Knee.index()], Some([110.0, 198.0]));
        let s = d.suggestion(2, Landmark::Knee).unwrap();
        assert!((s[0] - 120.0).abs() < 1e-9 && (s[1] - 196.0).abs() < 1e-9);
        assert_eq!(d.undo(), Some((1, Landmark::Knee)));
        assert!(d.series.points[1][Landmark::Knee.index()][0].is_nan());
        assert_eq!(d.redo(), Some((1, Landmark::Knee)));
        assert_eq!(d.series.points[1][Landmark::Knee.index()], [110.0, 198.0]);
        d.clear_point(0, Landmark::Knee);
        assert!(!d.can_redo());
        assert!(
            d.flagged()
                .iter()
                .all(|&(f, l)| !(f == 0 && l == Landmark::Knee))
        );
        d.height_m = Some(1.8);
        let back = Digitisation::parse_csv(&d.to_csv()).unwrap();
        assert_eq!(back.height_m, Some(1.8));
        assert_eq!(
            back.series.points[1][Landmark::Knee.index()],
            [110.0, 198.0]
        );
        assert!(back.series.manual[1][Landmark::Knee.index()]);
        while d.undo().is_some() {}
        assert!(!d.can_undo());
    }

    #[test]
    fn scale_from_height_is_the_toe_to_shoulder_length() {
        let mut d = Digitisation::new(&[0.0]);
        // A straight body along u: toe 0, ankle 20, knee 60, hip 100, shoulder 180 px.
        for (l, u) in [
            (Landmark::ToeTip, 0.0),
            (Landmark::Ankle, 20.0),
            (Landmark::Knee, 60.0),
            (Landmark::Hip, 100.0),
            (Landmark::Shoulder, 180.0),
        ] {
            d.set_point(0, l, [u, 50.0]);
        }
        assert!(d.scale_px_per_m(1.0).is_err());
        d.height_m = Some(1.8);
        assert!((d.scale_px_per_m(1.0).unwrap() - 100.0).abs() < 1e-9);
        assert!((d.scale_px_per_m(0.9).unwrap() - 180.0 / 1.62).abs() < 1e-9);
    }
}
