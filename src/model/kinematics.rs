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
use crate::body::{
    Joint, JointAngles, Landmark, SegmentAngles, SegmentLengths, joint_angles_from_segments,
    segment_angles,
};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::analysis::stats::median;
use crate::body::points::{KinematicsError, N_POINTS, PointSeries, Units};
use crate::body::points::{dist, finite2};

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
    let c = solve_normal_equations(a, rhs)
        .ok_or_else(|| KinematicsError::Filter("Fourier fit is singular".into()))?;
    Ok(t_s
        .iter()
        .map(|&t| basis(t - t0).iter().zip(&c).map(|(b, c)| b * c).sum())
        .collect())
}

/// The normal equations solved by nalgebra's LU with partial pivoting; a
/// pivot below 1e-12 counts as singular (as the hand-written elimination it
/// replaces did), so a degenerate fit is refused rather than blown up.
fn solve_normal_equations(a: Vec<Vec<f64>>, b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    let lu = nalgebra::DMatrix::from_fn(n, n, |i, j| a[i][j]).lu();
    let u = lu.u();
    if (0..n).any(|i| u[(i, i)].abs() < 1e-12) {
        return None;
    }
    lu.solve(&nalgebra::DVector::from_vec(b))
        .map(|x| x.iter().copied().collect())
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
    let all = l.along_body_m();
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
    use crate::body::points::{BRIDGED_CONFIDENCE, REQUIRED, nan2};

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
