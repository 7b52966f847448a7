//! The Fourier parameterisation of thesis §7.3: each chosen joint's angle
//! as its mean and the first two harmonic pairs of the kick frequency
//! (5 coefficients a joint; hip, pelvis–thorax and pelvic pitch give
//! k = 15), within bounds from the base run's own kick cycles, the other
//! joints as the base's.
//!
//! - The fundamental is the base's kick frequency, the phase origin the
//!   start of its first whole kick; the coefficients are a least-squares
//!   fit over the whole kicks.
//! - Bounds (thesis): the mean within ±10° of the base's mean; each sine
//!   and cosine term from a fit to every kick cycle alone: the cycles'
//!   mean ± 1.25 × the distance from it to their maximum (upper) and
//!   minimum (lower). The base's own coefficient always lies inside, at
//!   least `min_half_width_deg` from either bound (the virtual swimmer's
//!   cycles are identical, so its cycle spread is nil).
//! - [`AngleForm::Pure`] (thesis): the joint is its five-term series;
//!   [`AngleForm::Residual`]: the base's angle plus the change of its
//!   coefficients, so the base's coefficients give the base back exactly
//!   and the athlete's cycle-to-cycle variation stays.

use crate::body::Joint;
use crate::model::chain::SolveOutput;
use crate::model::kinematics::JointSeries;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Coefficients per joint: mean, cos 1, sin 1, cos 2, sin 2.
pub const PER_JOINT: usize = 5;
pub const TERM_NAMES: [&str; PER_JOINT] = ["mean", "cos1", "sin1", "cos2", "sin2"];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AngleForm {
    /// The joint angle is the five-term Fourier series (thesis).
    #[default]
    Pure,
    /// The base's angle plus the change of its five coefficients.
    Residual,
}

#[derive(Debug, Clone, PartialEq)]
pub struct BoundsSettings {
    /// Half-range of the mean angle about the base's, degrees (thesis 10°).
    pub mean_half_range_deg: f64,
    /// Multiplier of the cycles' spread for the harmonic terms (thesis 1.25).
    pub spread_factor: f64,
    /// The least distance of the base's coefficient from a bound, degrees.
    pub min_half_width_deg: f64,
}

impl Default for BoundsSettings {
    fn default() -> Self {
        Self {
            mean_half_range_deg: 10.0,
            spread_factor: 1.25,
            min_half_width_deg: 2.0,
        }
    }
}

/// Why the parameterisation cannot be built from a base run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    #[error("the base run has no kick frequency (fewer than two whole kicks)")]
    NoKickFrequency,
    #[error("the Fourier fit of {0} is singular")]
    Singular(&'static str),
    #[error("no joints chosen")]
    NoJoints,
}

/// The parameterisation of one base run.
#[derive(Debug, Clone, PartialEq)]
pub struct FourierParams {
    pub joints: Vec<Joint>,
    pub frequency_hz: f64,
    /// Phase origin, s.
    pub t0_s: f64,
    pub form: AngleForm,
    /// Per joint: the base's coefficients, radians.
    pub base: Vec<[f64; PER_JOINT]>,
    pub lower: Vec<[f64; PER_JOINT]>,
    pub upper: Vec<[f64; PER_JOINT]>,
    /// Per kick cycle and joint: its own coefficients (for the record).
    pub cycles: Vec<Vec<[f64; PER_JOINT]>>,
    /// The base's (filtered) joint angles, which the others keep.
    pub base_angles: JointSeries,
}

fn basis(w: f64, tau: f64) -> [f64; PER_JOINT] {
    [
        1.0,
        (w * tau).cos(),
        (w * tau).sin(),
        (2.0 * w * tau).cos(),
        (2.0 * w * tau).sin(),
    ]
}

/// Least-squares coefficients of `v` at `t_s` (phase origin `t0`).
fn fit(t_s: &[f64], v: &[f64], w: f64, t0: f64) -> Option<[f64; PER_JOINT]> {
    let mut a = nalgebra::SMatrix::<f64, PER_JOINT, PER_JOINT>::zeros();
    let mut b = nalgebra::SVector::<f64, PER_JOINT>::zeros();
    for (&t, &y) in t_s.iter().zip(v) {
        let p = basis(w, t - t0);
        for i in 0..PER_JOINT {
            b[i] += p[i] * y;
            for j in 0..PER_JOINT {
                a[(i, j)] += p[i] * p[j];
            }
        }
    }
    let c = a.lu().solve(&b)?;
    c.iter().all(|x| x.is_finite()).then(|| {
        let mut out = [0.0; PER_JOINT];
        out.copy_from_slice(c.as_slice());
        out
    })
}

impl FourierParams {
    /// From the base's solve: its kick frequency, whole kicks and filtered
    /// angles.
    pub fn from_base(
        out: &SolveOutput,
        joints: &[Joint],
        form: AngleForm,
        b: &BoundsSettings,
    ) -> Result<Self, ParamsError> {
        if joints.is_empty() {
            return Err(ParamsError::NoJoints);
        }
        let f = out
            .kick_frequency_hz
            .filter(|f| f.is_finite() && *f > 0.0)
            .ok_or(ParamsError::NoKickFrequency)?;
        let w = 2.0 * PI * f;
        let angles = out.angles.clone();
        let range = out.frames_solved.clone();
        let t0 = angles.t_s.get(range.start).copied().unwrap_or(0.0);
        let t_fit = &angles.t_s[range.clone()];
        let mut base = Vec::new();
        for &j in joints {
            let v = angles.series(j);
            base.push(fit(t_fit, &v[range.clone()], w, t0).ok_or(ParamsError::Singular(j.name()))?);
        }
        // Per-cycle fits (a cycle needs more frames than coefficients).
        let mut cycles = Vec::new();
        for k in &out.kicks {
            let (a, z) = (
                k.kick.start_frame,
                (k.kick.end_frame + 1).min(angles.t_s.len()),
            );
            if z <= a + PER_JOINT {
                continue;
            }
            let mut row = Vec::new();
            for &j in joints {
                let v = angles.series(j);
                match fit(&angles.t_s[a..z], &v[a..z], w, t0) {
                    Some(c) => row.push(c),
                    None => break,
                }
            }
            if row.len() == joints.len() {
                cycles.push(row);
            }
        }
        let deg = PI / 180.0;
        let min_w = b.min_half_width_deg * deg;
        let mut lower = base.clone();
        let mut upper = base.clone();
        for (ji, c0) in base.iter().enumerate() {
            for t in 0..PER_JOINT {
                let (lo, hi) = if t == 0 {
                    (
                        c0[0] - b.mean_half_range_deg * deg,
                        c0[0] + b.mean_half_range_deg * deg,
                    )
                } else if cycles.is_empty() {
                    (c0[t], c0[t])
                } else {
                    let v: Vec<f64> = cycles.iter().map(|r| r[ji][t]).collect();
                    let mean = v.iter().sum::<f64>() / v.len() as f64;
                    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
                    (
                        mean - b.spread_factor * (mean - min),
                        mean + b.spread_factor * (max - mean),
                    )
                };
                lower[ji][t] = lo.min(c0[t] - min_w);
                upper[ji][t] = hi.max(c0[t] + min_w);
            }
        }
        Ok(Self {
            joints: joints.to_vec(),
            frequency_hz: f,
            t0_s: t0,
            form,
            base,
            lower,
            upper,
            cycles,
            base_angles: angles,
        })
    }

    pub fn dim(&self) -> usize {
        self.joints.len() * PER_JOINT
    }

    /// Names of the coefficients in order (`hip_mean`, `hip_cos1`, …).
    pub fn names(&self) -> Vec<String> {
        self.joints
            .iter()
            .flat_map(|j| TERM_NAMES.iter().map(move |t| format!("{}_{t}", j.name())))
            .collect()
    }

    /// Coefficients (radians, per joint) of a point of the unit box.
    pub fn coefficients(&self, x: &[f64]) -> Vec<[f64; PER_JOINT]> {
        (0..self.joints.len())
            .map(|j| {
                let mut c = [0.0; PER_JOINT];
                for t in 0..PER_JOINT {
                    let u = x
                        .get(j * PER_JOINT + t)
                        .copied()
                        .unwrap_or(0.5)
                        .clamp(0.0, 1.0);
                    c[t] = self.lower[j][t] + u * (self.upper[j][t] - self.lower[j][t]);
                }
                c
            })
            .collect()
    }

    /// The point of the unit box of given coefficients (the inverse of
    /// [`Self::coefficients`]; a zero-width bound maps to 0.5).
    pub fn unit_of(&self, c: &[[f64; PER_JOINT]]) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.dim());
        for (j, cj) in c.iter().enumerate() {
            for t in 0..PER_JOINT {
                let span = self.upper[j][t] - self.lower[j][t];
                x.push(if span > 0.0 {
                    (cj[t] - self.lower[j][t]) / span
                } else {
                    0.5
                });
            }
        }
        x
    }

    /// The base's own coefficients as a point of the unit box.
    pub fn base_unit(&self) -> Vec<f64> {
        self.unit_of(&self.base)
    }

    /// The joint angles of a point: the chosen joints from its
    /// coefficients, the others the base's.
    pub fn angles(&self, x: &[f64]) -> JointSeries {
        let c = self.coefficients(x);
        let w = 2.0 * PI * self.frequency_hz;
        let mut out = self.base_angles.clone();
        for (i, a) in out.angles.iter_mut().enumerate() {
            let p = basis(w, self.base_angles.t_s[i] - self.t0_s);
            for (ji, &j) in self.joints.iter().enumerate() {
                let series: f64 = (0..PER_JOINT).map(|t| c[ji][t] * p[t]).sum();
                let v = match self.form {
                    AngleForm::Pure => series,
                    AngleForm::Residual => {
                        let base: f64 = (0..PER_JOINT).map(|t| self.base[ji][t] * p[t]).sum();
                        a.get(j) + series - base
                    }
                };
                a.set(j, v);
            }
        }
        out
    }
}
