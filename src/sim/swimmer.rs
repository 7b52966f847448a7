//! The virtual swimmer: one deterministic ground truth of an athlete doing
//! underwater undulatory swimming, drawn on by every simulator (DAQ tow line
//! and forces, IMUs, synthetic camera) so each pipeline stage can be checked
//! against truth.
//!
//! Frames and conventions (shared with the video kinematics):
//! - Global: `x` along the pool in the swimming direction, `z` up, metres;
//!   `z = 0` is the water surface. The swimmer is prone, head first.
//! - Segment angles are built in an anatomical frame (X anterior, Y
//!   superior, counter-clockwise positive, viewed from the swimmer's right)
//!   and the prone body maps anatomical (X, Y) to global (x, z) = (Y, −X).
//! - Joint angles follow ISB signs: ankle dorsiflexion, knee flexion, hip
//!   flexion, pelvis–thorax (lumbar) flexion, shoulder flexion and wrist
//!   flexion are positive; pelvic pitch is positive for anterior tilt.
//!   Arms overhead are shoulder flexion ≈ 180°.

use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::body::{
    Joint, JointAngles, Landmark, Pose, SegmentAngles, SegmentLengths, landmarks_anatomical,
    segment_angles,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Technique {
    /// Knee-driven kick (thesis T1).
    #[default]
    T1,
    /// Whole-body wave (thesis T2).
    T2,
}

impl std::str::FromStr for Technique {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "t1" => Ok(Technique::T1),
            "t2" => Ok(Technique::T2),
            other => Err(format!("unknown technique '{other}' (expected t1 or t2)")),
        }
    }
}

impl std::fmt::Display for Technique {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Technique::T1 => "t1",
            Technique::T2 => "t2",
        })
    }
}

/// One harmonic of a joint-angle series, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Harmonic {
    pub amplitude_deg: f64,
    pub phase_deg: f64,
}

/// `angle(t) = mean + Σ_h A_h cos(2π h f t − φ_h)`, degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AngleSeries {
    pub mean_deg: f64,
    pub harmonics: Vec<Harmonic>,
}

impl AngleSeries {
    fn new(mean_deg: f64, h: &[(f64, f64)]) -> Self {
        Self {
            mean_deg,
            harmonics: h
                .iter()
                .map(|&(amplitude_deg, phase_deg)| Harmonic {
                    amplitude_deg,
                    phase_deg,
                })
                .collect(),
        }
    }

    /// Value (rad) at kick phase `theta` (rad) with the oscillating part scaled.
    fn eval_rad(&self, theta: f64, scale: f64) -> f64 {
        let mut v = 0.0;
        for (k, h) in self.harmonics.iter().enumerate() {
            let n = (k + 1) as f64;
            v += h.amplitude_deg * (n * theta - h.phase_deg.to_radians()).cos();
        }
        (self.mean_deg + scale * v).to_radians()
    }

    /// First and second derivatives (rad per rad of phase) at `theta`.
    fn rates_rad(&self, theta: f64, scale: f64) -> (f64, f64) {
        let (mut d1, mut d2) = (0.0, 0.0);
        for (k, h) in self.harmonics.iter().enumerate() {
            let n = (k + 1) as f64;
            let arg = n * theta - h.phase_deg.to_radians();
            d1 -= h.amplitude_deg * n * arg.sin();
            d2 -= h.amplitude_deg * n * n * arg.cos();
        }
        ((scale * d1).to_radians(), (scale * d2).to_radians())
    }
}

/// How the swimmer's motion is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Dynamics {
    /// Joint angles, heave and speed prescribed as harmonics (kinematic).
    #[default]
    Prescribed,
    /// The joint angles drive a forward simulation in water
    /// ([`super::forward`]): the root's path, the pelvis's pitch and the
    /// speed follow from the loads.
    Forward,
}

/// Everything that defines one virtual athlete and trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SwimmerParams {
    pub technique: Technique,
    pub height_m: f64,
    pub mass_kg: f64,
    pub kick_frequency_hz: f64,
    /// Vertical peak-to-peak excursion of the toe tip.
    pub kick_amplitude_m: f64,
    pub mean_velocity_m_s: f64,
    /// Amplitude of the kick-frequency velocity fluctuation.
    pub velocity_swing_m_s: f64,
    /// Depth of the hip below the surface.
    pub depth_m: f64,
    pub seed: u64,
    pub dynamics: Dynamics,
}

impl Default for SwimmerParams {
    fn default() -> Self {
        Self::preset(Technique::T1, 1)
    }
}

impl SwimmerParams {
    /// Presets near the thesis case study (Table 5.1).
    pub fn preset(technique: Technique, seed: u64) -> Self {
        match technique {
            Technique::T1 => Self {
                technique,
                height_m: 1.82,
                mass_kg: 84.0,
                kick_frequency_hz: 2.75,
                kick_amplitude_m: 0.66,
                mean_velocity_m_s: 1.90,
                velocity_swing_m_s: 0.16,
                depth_m: 0.8,
                seed,
                dynamics: Dynamics::default(),
            },
            Technique::T2 => Self {
                technique,
                height_m: 1.82,
                mass_kg: 84.0,
                kick_frequency_hz: 2.23,
                kick_amplitude_m: 0.80,
                mean_velocity_m_s: 1.86,
                velocity_swing_m_s: 0.14,
                depth_m: 0.8,
                seed,
                dynamics: Dynamics::default(),
            },
        }
    }
}

/// The virtual swimmer. Time `t_s` is the swimmer's own time: 0 is the
/// start of the simulation.
#[derive(Debug, Clone)]
pub struct VirtualSwimmer {
    pub params: SwimmerParams,
    pub lengths: SegmentLengths,
    series: Vec<(Joint, AngleSeries)>,
    /// Scale on every oscillation that gives the requested toe amplitude.
    amplitude_scale: f64,
    phase0_rad: f64,
    heave_mean_m: f64,
    velocity_phase_rad: f64,
    slow_freq_hz: f64,
    slow_phase_rad: f64,
    /// The forward simulation when `params.dynamics` is `Forward`.
    forward: Option<std::sync::Arc<super::forward::ForwardSwimmer>>,
}

/// Share of the hands' relative oscillation removed by whole-body heave, so
/// the hands lead nearly straight as in real UUS.
const HEAVE_GAIN: f64 = 0.7;
/// Slow, seed-dependent velocity variation, fraction of the mean.
const SLOW_SWING: f64 = 0.004;

impl VirtualSwimmer {
    /// The swimmer the parameters ask for. A forward swimmer that cannot be
    /// simulated (implausible parameters) falls back to the prescribed one,
    /// with a message; [`Self::try_new`] reports the error instead.
    pub fn new(params: SwimmerParams) -> Self {
        match Self::try_new(params.clone()) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("virtual swimmer: {e}; using the prescribed swimmer");
                Self::prescribed(params)
            }
        }
    }

    pub fn try_new(params: SwimmerParams) -> Result<Self, super::forward::ForwardError> {
        let forward = match params.dynamics {
            Dynamics::Prescribed => None,
            Dynamics::Forward => Some(super::forward::shared(&params)?),
        };
        let mut s = Self::prescribed(params);
        s.forward = forward;
        Ok(s)
    }

    /// The forward simulation behind this swimmer, if any (ground truth of
    /// joint torques and work).
    pub fn forward(&self) -> Option<&super::forward::ForwardSwimmer> {
        self.forward.as_deref()
    }

    /// The kinematic swimmer (joint angles, heave and speed as harmonics),
    /// whatever `params.dynamics` says.
    pub fn prescribed(params: SwimmerParams) -> Self {
        let lengths = SegmentLengths::from_height(params.height_m);
        let series = Self::technique_series(params.technique);
        let mut rng = Rng::new(params.seed).fork(0x5717);
        let mut sw = Self {
            lengths,
            series,
            amplitude_scale: 1.0,
            phase0_rad: rng.range(0.0, 2.0 * PI),
            heave_mean_m: 0.0,
            velocity_phase_rad: 0.0,
            slow_freq_hz: rng.range(0.05, 0.12),
            slow_phase_rad: rng.range(0.0, 2.0 * PI),
            params,
            forward: None,
        };
        // The oscillation is nearly linear in the scale: a few secant steps
        // reach the requested toe amplitude to well under 0.1 %.
        for _ in 0..6 {
            let a = sw.toe_amplitude_over_cycle();
            if a <= 0.0 {
                break;
            }
            sw.amplitude_scale *= sw.params.kick_amplitude_m / a;
        }
        sw.heave_mean_m = (0..200)
            .map(|i| {
                sw.relative_global(i as f64 / 200.0 * 2.0 * PI)[Landmark::Fingertip.index()][1]
            })
            .sum::<f64>()
            / 200.0;
        // Fastest just after the downkick's extension: peak velocity lags the
        // toe's lowest point by a quarter kick.
        sw.velocity_phase_rad = sw.toe_lowest_phase() + PI / 2.0;
        sw
    }

    /// Joint-angle Fourier coefficients of each technique, before the
    /// amplitude scale that sets the toe's excursion (0.74–0.85 for these).
    /// The trunk and pelvis lead, so the wave runs head to toe; the downkick
    /// is hip flexion with knee extension. Phases follow the thesis's own
    /// description of its athlete (ch. 5 and appendix B.1): each cycle
    /// starts where the toes are most posterior and the knee most flexed,
    /// the knee then extends until it is straight as the toes sweep
    /// anteriorly, and recovers by flexing; the larger thrust peak comes "as
    /// the knee and hip joints begin to extend". So the knee's greatest
    /// flexion is placed at the toe's turning point (within 0.03 of a cycle),
    /// and a second harmonic makes the extension the quicker phase (0.45
    /// of the cycle). The foot trails like a flexible fin: the ankle is most
    /// plantarflexed late in the downkick, pushed back by the water, and
    /// least in the upkick. T1 swings the knee most (about 17–49°), T2 moves
    /// the trunk and pelvis twice as much with a smaller knee range.
    fn technique_series(t: Technique) -> Vec<(Joint, AngleSeries)> {
        match t {
            Technique::T1 => vec![
                (Joint::Shoulder, AngleSeries::new(172.0, &[(2.0, 0.0)])),
                (Joint::Wrist, AngleSeries::new(10.0, &[(2.0, 20.0)])),
                (Joint::PelvisThorax, AngleSeries::new(3.0, &[(3.0, 140.0)])),
                (Joint::PelvicPitch, AngleSeries::new(2.0, &[(4.0, 180.0)])),
                (
                    Joint::Hip,
                    AngleSeries::new(12.0, &[(9.0, 240.0), (1.3, 60.0)]),
                ),
                (
                    Joint::Knee,
                    AngleSeries::new(36.0, &[(19.0, 110.0), (4.0, 30.0)]),
                ),
                (
                    Joint::Ankle,
                    AngleSeries::new(-62.0, &[(8.0, 80.0), (2.0, 260.0)]),
                ),
            ],
            Technique::T2 => vec![
                (Joint::Shoulder, AngleSeries::new(172.0, &[(4.0, 0.0)])),
                (Joint::Wrist, AngleSeries::new(10.0, &[(4.0, 25.0)])),
                (Joint::PelvisThorax, AngleSeries::new(4.0, &[(8.0, 130.0)])),
                (Joint::PelvicPitch, AngleSeries::new(2.0, &[(8.0, 170.0)])),
                (
                    Joint::Hip,
                    AngleSeries::new(10.0, &[(13.0, 230.0), (2.0, 50.0)]),
                ),
                (
                    Joint::Knee,
                    AngleSeries::new(30.0, &[(15.0, 110.0), (3.0, 30.0)]),
                ),
                (
                    Joint::Ankle,
                    AngleSeries::new(-60.0, &[(8.0, 80.0), (2.0, 250.0)]),
                ),
            ],
        }
    }

    fn omega(&self) -> f64 {
        2.0 * PI * self.params.kick_frequency_hz
    }

    /// Kick phase (rad) at time `t_s`.
    pub fn phase(&self, t_s: f64) -> f64 {
        self.omega() * t_s + self.phase0_rad
    }

    fn angles_at_phase(&self, theta: f64) -> JointAngles {
        let mut a = JointAngles::default();
        for (j, s) in &self.series {
            a.set(*j, s.eval_rad(theta, self.amplitude_scale));
        }
        a
    }

    /// Joint angles at time `t_s`, radians.
    pub fn joint_angles(&self, t_s: f64) -> JointAngles {
        if let Some(f) = &self.forward {
            return f.joint_angles(t_s);
        }
        self.angles_at_phase(self.phase(t_s))
    }

    /// The kinematic swimmer's joint angles, whatever drives this one.
    pub fn joint_angles_prescribed(&self, t_s: f64) -> JointAngles {
        self.angles_at_phase(self.phase(t_s))
    }

    /// The joint-angle targets and their first and second time
    /// derivatives (rad, rad/s, rad/s²); pelvic pitch included.
    pub fn target_rates(&self, t_s: f64) -> (JointAngles, JointAngles, JointAngles) {
        let theta = self.phase(t_s);
        let w = self.omega();
        let value = self.angles_at_phase(theta);
        let (mut rate, mut acc) = (JointAngles::default(), JointAngles::default());
        for (j, s) in &self.series {
            let (d1, d2) = s.rates_rad(theta, self.amplitude_scale);
            rate.set(*j, w * d1);
            acc.set(*j, w * w * d2);
        }
        (value, rate, acc)
    }

    /// Landmarks in the pool for given joint angles and hip position.
    pub fn pose_from(&self, j: &JointAngles, hip_m: [f64; 2]) -> Pose {
        let mut points = landmarks_anatomical(&self.lengths, &segment_angles(j));
        for q in &mut points {
            *q = [q[1] + hip_m[0], -q[0] + hip_m[1]];
        }
        Pose { points }
    }

    pub fn segment_angles(&self, t_s: f64) -> SegmentAngles {
        segment_angles(&self.joint_angles(t_s))
    }

    /// Landmarks relative to the hip in the global orientation, before heave.
    fn relative_global(&self, theta: f64) -> [[f64; 2]; 10] {
        let s = segment_angles(&self.angles_at_phase(theta));
        let mut p = landmarks_anatomical(&self.lengths, &s);
        for q in &mut p {
            *q = [q[1], -q[0]];
        }
        p
    }

    fn heave_at_phase(&self, rel: &[[f64; 2]; 10]) -> f64 {
        -HEAVE_GAIN * (rel[Landmark::Fingertip.index()][1] - self.heave_mean_m)
    }

    /// Vertical position of the hip (negative: below the surface).
    pub fn hip_z_m(&self, t_s: f64) -> f64 {
        if let Some(f) = &self.forward {
            return f.hip_m(t_s)[1];
        }
        let rel = self.relative_global(self.phase(t_s));
        -self.params.depth_m + self.heave_at_phase(&rel)
    }

    /// All landmarks in the global frame at `t_s`.
    pub fn pose(&self, t_s: f64) -> Pose {
        if let Some(f) = &self.forward {
            return f.pose(t_s);
        }
        let rel = self.relative_global(self.phase(t_s));
        let dz = -self.params.depth_m + self.heave_at_phase(&rel);
        let dx = self.distance_m(t_s);
        let mut points = rel;
        for q in &mut points {
            *q = [q[0] + dx, q[1] + dz];
        }
        Pose { points }
    }

    fn toe_amplitude_over_cycle(&self) -> f64 {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..720 {
            let theta = i as f64 / 720.0 * 2.0 * PI;
            let rel = self.relative_global(theta);
            let z = rel[Landmark::ToeTip.index()][1] + self.heave_at_phase(&rel);
            lo = lo.min(z);
            hi = hi.max(z);
        }
        hi - lo
    }

    fn toe_lowest_phase(&self) -> f64 {
        (0..720)
            .map(|i| i as f64 / 720.0 * 2.0 * PI)
            .map(|theta| {
                let rel = self.relative_global(theta);
                (
                    theta,
                    rel[Landmark::ToeTip.index()][1] + self.heave_at_phase(&rel),
                )
            })
            .fold((0.0, f64::INFINITY), |best, (th, z)| {
                if z < best.1 { (th, z) } else { best }
            })
            .0
    }

    /// True toe-tip vertical peak-to-peak amplitude (after scaling). For a
    /// forward swimmer, whose kick is the outcome of its loads, the mean
    /// over the kicks of its first 6 s of the toe's range within each kick.
    pub fn kick_amplitude_m(&self) -> f64 {
        if self.forward.is_some() {
            let period = 1.0 / self.params.kick_frequency_hz;
            let kicks = (6.0 / period).floor().max(1.0) as usize;
            let per_kick = 400;
            let sum: f64 = (0..kicks)
                .map(|k| {
                    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                    for i in 0..per_kick {
                        let t = (k as f64 + i as f64 / per_kick as f64) * period;
                        let z = self.pose(t).points[Landmark::ToeTip.index()][1];
                        lo = lo.min(z);
                        hi = hi.max(z);
                    }
                    hi - lo
                })
                .sum();
            return sum / kicks as f64;
        }
        self.toe_amplitude_over_cycle()
    }

    /// Forward velocity of the hip (where the tow line is attached), m/s.
    pub fn velocity_m_s(&self, t_s: f64) -> f64 {
        if let Some(f) = &self.forward {
            return f.hip_velocity_m_s(t_s)[0];
        }
        let p = &self.params;
        let th = self.phase(t_s) - self.velocity_phase_rad;
        let slow = 2.0 * PI * self.slow_freq_hz * t_s + self.slow_phase_rad;
        p.mean_velocity_m_s
            + p.velocity_swing_m_s * th.cos()
            + 0.35 * p.velocity_swing_m_s * (2.0 * th - 0.6).cos()
            + SLOW_SWING * p.mean_velocity_m_s * slow.cos()
    }

    /// Distance the hip has travelled since `t = 0`: the exact integral of
    /// [`velocity_m_s`](Self::velocity_m_s).
    pub fn distance_m(&self, t_s: f64) -> f64 {
        if let Some(f) = &self.forward {
            return f.hip_m(t_s)[0] - f.origin_x_m();
        }
        let p = &self.params;
        let w = self.omega();
        let th = self.phase(t_s) - self.velocity_phase_rad;
        let th0 = self.phase(0.0) - self.velocity_phase_rad;
        let ws = 2.0 * PI * self.slow_freq_hz;
        let slow = ws * t_s + self.slow_phase_rad;
        p.mean_velocity_m_s * t_s
            + p.velocity_swing_m_s / w * (th.sin() - th0.sin())
            + 0.35 * p.velocity_swing_m_s / (2.0 * w)
                * ((2.0 * th - 0.6).sin() - (2.0 * th0 - 0.6).sin())
            + SLOW_SWING * p.mean_velocity_m_s / ws * (slow.sin() - self.slow_phase_rad.sin())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::joint_angles_from_segments;

    #[test]
    fn presets_hit_their_targets() {
        for (tech, amp) in [(Technique::T1, 0.66), (Technique::T2, 0.80)] {
            let sw = VirtualSwimmer::new(SwimmerParams::preset(tech, 3));
            assert!(
                (sw.kick_amplitude_m() - amp).abs() < 1e-3,
                "{tech}: {}",
                sw.kick_amplitude_m()
            );
            // Mean velocity over whole kicks.
            let f = sw.params.kick_frequency_hz;
            let t_end = 20.0 / f;
            let d = sw.distance_m(t_end) / t_end;
            assert!((d - sw.params.mean_velocity_m_s).abs() < 0.01, "{d}");
        }
    }

    #[test]
    fn distance_is_the_integral_of_velocity() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 9));
        let dt = 1e-4;
        let mut d = 0.0;
        let mut t = 0.0;
        while t < 5.0 - 1e-9 {
            // Simpson on each step.
            d += dt / 6.0
                * (sw.velocity_m_s(t)
                    + 4.0 * sw.velocity_m_s(t + dt / 2.0)
                    + sw.velocity_m_s(t + dt));
            t += dt;
        }
        assert!((d - sw.distance_m(5.0)).abs() < 1e-9);
    }

    #[test]
    fn joint_angles_round_trip_through_segments() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T2, 5));
        for k in 0..50 {
            let t = k as f64 * 0.037;
            let j = sw.joint_angles(t);
            let back = joint_angles_from_segments(&segment_angles(&j));
            for joint in Joint::ALL {
                assert!((j.get(joint) - back.get(joint)).abs() < 1e-9, "{joint:?}");
            }
        }
    }

    #[test]
    fn pose_is_a_prone_streamlined_swimmer() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let p = sw.pose(1.0);
        let x = |l: Landmark| p.get(l)[0];
        // Head first along +x: fingertip ahead of shoulder ahead of hip ahead of toes.
        assert!(x(Landmark::Fingertip) > x(Landmark::Shoulder));
        assert!(x(Landmark::Shoulder) > x(Landmark::Hip));
        assert!(x(Landmark::Hip) > x(Landmark::Knee));
        assert!(x(Landmark::Knee) > x(Landmark::ToeTip));
        assert!((x(Landmark::Hip) - sw.distance_m(1.0)).abs() < 1e-12);
        // Segment lengths hold.
        let d = |a: Landmark, b: Landmark| {
            let (pa, pb) = (p.get(a), p.get(b));
            ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2)).sqrt()
        };
        assert!((d(Landmark::Hip, Landmark::Knee) - sw.lengths.thigh_m).abs() < 1e-12);
        assert!((d(Landmark::Ankle, Landmark::ToeTip) - sw.lengths.foot_m).abs() < 1e-12);
        // Underwater.
        for q in p.points {
            assert!(q[1] < 0.0);
        }
    }

    /// The ISB sign the solver's `largest_peak_in_knee_extension` rests on:
    /// knee flexion is positive and takes the heel posterior (up, for the
    /// prone swimmer), so extension is the knee angle falling.
    #[test]
    fn knee_flexion_is_positive_and_lifts_the_heel_when_prone() {
        let l = SegmentLengths::from_height(1.8);
        let straight = JointAngles {
            shoulder: PI,
            ..Default::default()
        };
        let bent = JointAngles {
            knee: 0.5,
            ..straight
        };
        // Global z of the ankle relative to the hip: z = −X (anterior).
        let ankle_z = |j: &JointAngles| {
            -landmarks_anatomical(&l, &segment_angles(j))[Landmark::Ankle.index()][0]
        };
        assert!(ankle_z(&straight).abs() < 1e-9);
        let lift = ankle_z(&bent);
        assert!((lift - l.shank_m * 0.5f64.sin()).abs() < 1e-9, "{lift}");
        let back = joint_angles_from_segments(&segment_angles(&bent));
        assert!((back.knee - 0.5).abs() < 1e-12);
    }

    /// The thesis's phase relations (see `technique_series`): the knee is
    /// most flexed where the toes turn at their most posterior (highest,
    /// prone) point, extends in less than half the cycle, and the ankle is
    /// most plantarflexed while the knee extends. 0.04 of a cycle is a
    /// third of one 25 fps video frame of a 2.75 Hz kick (thesis §4.2).
    #[test]
    fn kick_phases_follow_the_thesis() {
        for tech in [Technique::T1, Technique::T2] {
            let sw = VirtualSwimmer::new(SwimmerParams::preset(tech, 4));
            let period = 1.0 / sw.params.kick_frequency_hz;
            let n = 720;
            let at = |i: usize| i as f64 / n as f64 * period;
            let arg = |f: &dyn Fn(usize) -> f64, max: bool| {
                (0..n)
                    .max_by(|&a, &b| {
                        let (x, y) = (f(a), f(b));
                        if max {
                            x.total_cmp(&y)
                        } else {
                            y.total_cmp(&x)
                        }
                    })
                    .unwrap()
            };
            let toe = |i: usize| sw.pose(at(i)).get(Landmark::ToeTip)[1];
            let knee = |i: usize| sw.joint_angles(at(i)).knee;
            let ankle = |i: usize| sw.joint_angles(at(i)).ankle;
            let cycles = |from: usize, to: usize| ((to + n - from) % n) as f64 / n as f64;
            let (toe_top, knee_max, knee_min) =
                (arg(&toe, true), arg(&knee, true), arg(&knee, false));
            let lead = cycles(knee_max, toe_top).min(cycles(toe_top, knee_max));
            assert!(
                lead <= 0.04,
                "{tech}: knee max flexion {lead} cycles from the toe's turn"
            );
            let extension = cycles(knee_max, knee_min);
            assert!(
                (0.35..0.5).contains(&extension),
                "{tech}: extension lasts {extension} of the cycle"
            );
            let pointed = cycles(knee_max, arg(&ankle, false));
            assert!(
                pointed < extension,
                "{tech}: ankle most plantarflexed {pointed} cycles after the knee's greatest flexion"
            );
        }
    }

    #[test]
    fn kick_frequency_is_the_fundamental() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 2));
        let period = 1.0 / sw.params.kick_frequency_hz;
        let a = sw.joint_angles(0.3);
        let b = sw.joint_angles(0.3 + period);
        assert!((a.knee - b.knee).abs() < 1e-12);
        assert!((sw.velocity_m_s(0.3) - sw.velocity_m_s(0.3 + period)).abs() < 0.01);
    }
}

#[cfg(test)]
mod explore {
    use super::*;

    #[test]
    #[ignore]
    fn amplitude_scales() {
        for tech in [Technique::T1, Technique::T2] {
            let sw = VirtualSwimmer::new(SwimmerParams::preset(tech, 1));
            let mut knee = (f64::MAX, f64::MIN);
            let mut hip = (f64::MAX, f64::MIN);
            for i in 0..200 {
                let j = sw.joint_angles(i as f64 * 0.002);
                knee = (
                    knee.0.min(j.knee.to_degrees()),
                    knee.1.max(j.knee.to_degrees()),
                );
                hip = (hip.0.min(j.hip.to_degrees()), hip.1.max(j.hip.to_degrees()));
            }
            println!(
                "{tech}: scale {:.3}, knee {knee:?}, hip {hip:?}",
                sw.amplitude_scale
            );
        }
    }
}
