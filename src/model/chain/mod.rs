//! The solver chain (thesis §4.4, Fig. 4.11) as pure stages, inputs in
//! memory to results in memory: kinematic points → gaps filled, metres →
//! ISB joint angles and mean segment lengths → kick cycles, frequency,
//! amplitude, Strouhal → filtered angles → points rebuilt from the mean
//! lengths → strips and depth profile → the body in a frame fixed at the
//! hands plus the measured displacement → Lighthill → thrust, side force,
//! per-segment forces, W_O, thrust shares, per-kick rows → muscles.
//!
//! [`solve_chain`] is a pure function of a [`SolveInput`] (no I/O), so the
//! app can run it on a background thread; [`SolveOutput::timings`] has the
//! time of each stage. Reading a run folder into a [`SolveInput`] and
//! writing the outputs is `crate::solve_run`'s work.
//!
//! Files: this one the chain's input, settings and output; `stages.rs` the
//! chain in order; `points.rs` its first stage (input checks, gaps,
//! stretches, metres); `muscles.rs` its musculoskeletal step; `record.rs`
//! the output's thrust shares and summary.

mod muscles;
mod points;
mod record;
mod stages;

pub use points::MAX_GAP_S;
pub use record::summary;
pub use stages::solve_chain;

use super::body::BodyModel;
use super::lighthill::{self, LighthillError, LighthillResult, SwimSpeed};
use crate::body::SegmentLengths;
use crate::body::points::{GapReport, KinematicsError, PointSeries};
use crate::model::kinematics::{JointSeries, Kick};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum SolveError {
    #[error("kinematics: {0}")]
    Kinematics(#[from] KinematicsError),
    #[error("Lighthill model: {0}")]
    Lighthill(#[from] LighthillError),
    #[error("{0}")]
    Input(String),
    #[error("cancelled")]
    Cancelled,
}

/// The swimming speed: constant or a measured series (tow-line encoder).
#[derive(Debug, Clone, PartialEq)]
pub enum VelocityInput {
    Constant(f64),
    Series { t_s: Vec<f64>, v_m_s: Vec<f64> },
}

impl VelocityInput {
    /// Mean over `[a, b]` (trapezoid on the samples inside, interpolated ends).
    pub fn mean_over(&self, a: f64, b: f64) -> Option<f64> {
        match self {
            VelocityInput::Constant(v) => v.is_finite().then_some(*v),
            VelocityInput::Series { t_s, v_m_s } => {
                if t_s.len() < 2 || b <= a {
                    return None;
                }
                let at = |t: f64| -> f64 {
                    let i = t_s.partition_point(|&x| x <= t).clamp(1, t_s.len() - 1);
                    let (t0, t1) = (t_s[i - 1], t_s[i]);
                    let r = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
                    v_m_s[i - 1] + r * (v_m_s[i] - v_m_s[i - 1])
                };
                let mut pts = vec![(a, at(a))];
                for (t, v) in t_s.iter().zip(v_m_s) {
                    if *t > a && *t < b {
                        pts.push((*t, *v));
                    }
                }
                pts.push((b, at(b)));
                let integral: f64 = pts
                    .windows(2)
                    .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
                    .sum();
                let m = integral / (b - a);
                m.is_finite().then_some(m)
            }
        }
    }

    fn to_speed(&self) -> SwimSpeed {
        match self {
            VelocityInput::Constant(v) => SwimSpeed::Constant { speed_m_s: *v },
            VelocityInput::Series { t_s, v_m_s } => SwimSpeed::Measured {
                t_s: t_s.clone(),
                speed_m_s: v_m_s.clone(),
            },
        }
    }
}

/// Smoothing of joint angles and the hip path before the points are rebuilt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Smoothing {
    None,
    /// Thesis default: 6 Hz zero-lag Butterworth.
    Butterworth {
        cutoff_hz: f64,
    },
    /// Fourier series of the detected kick frequency.
    Fourier {
        harmonics: usize,
    },
    /// The same Butterworth with its cutoff at `cutoff_per_kick` times the
    /// detected kick frequency (6 Hz when no kick frequency is found). The
    /// thesis's fixed 6 Hz suits its kicks of ≈ 2.2 Hz; at 2.75 Hz it cuts
    /// into the kick's harmonics and the joint moments from it are 5–7 %
    /// (of peak) off a simulated swimmer's known ones (`kick[:R]`).
    KickButterworth {
        cutoff_per_kick: f64,
    },
    /// A fourth-order zero-lag Butterworth at `cutoff_per_kick` times the
    /// kick frequency (`kick4[:R]`), the default at 3 × the kick frequency:
    /// its flatter pass band keeps the kick's second harmonic (at 2/3 of
    /// the cutoff: 96 % of its power through the zero-lag pair, against the
    /// second-order filter's 84 %) and cuts the noise above the cutoff
    /// harder, so the joint moments and work of a simulated swimmer come
    /// back from tracked video within 1.9 % of peak and 1.4 % of net work
    /// (`tests/forward.rs`, docs/validation.md).
    KickButterworth4 {
        cutoff_per_kick: f64,
    },
}

/// The default cutoff of [`Smoothing::KickButterworth4`] (and of
/// `kick[:R]`), in kick frequencies.
pub const CUTOFF_PER_KICK: f64 = 3.0;

impl Default for Smoothing {
    fn default() -> Self {
        Smoothing::KickButterworth4 {
            cutoff_per_kick: CUTOFF_PER_KICK,
        }
    }
}

/// The `R` of `kick[:R]` and `kick4[:R]`: a positive number, default
/// [`CUTOFF_PER_KICK`].
fn cutoff_ratio(arg: &str) -> Result<f64, String> {
    if arg.is_empty() {
        return Ok(CUTOFF_PER_KICK);
    }
    let r: f64 = arg
        .parse()
        .map_err(|_| format!("bad cutoff ratio '{arg}'"))?;
    if r.is_finite() && r > 0.0 {
        Ok(r)
    } else {
        Err(format!("cutoff ratio must be positive, got {arg}"))
    }
}

impl std::str::FromStr for Smoothing {
    type Err = String;
    /// `none`, `butterworth[:HZ]`, `kick[:R]`, `kick4[:R]`, `fourier[:N]`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, arg) = s.split_once(':').unwrap_or((s, ""));
        match kind {
            "none" => Ok(Smoothing::None),
            "kick4" => Ok(Smoothing::KickButterworth4 {
                cutoff_per_kick: cutoff_ratio(arg)?,
            }),
            "kick" => Ok(Smoothing::KickButterworth {
                cutoff_per_kick: cutoff_ratio(arg)?,
            }),
            "butterworth" => Ok(Smoothing::Butterworth {
                cutoff_hz: if arg.is_empty() {
                    6.0
                } else {
                    arg.parse().map_err(|_| format!("bad cutoff '{arg}'"))?
                },
            }),
            "fourier" => Ok(Smoothing::Fourier {
                harmonics: if arg.is_empty() {
                    5
                } else {
                    arg.parse().map_err(|_| format!("bad harmonics '{arg}'"))?
                },
            }),
            o => Err(format!(
                "unknown filter '{o}' (none, butterworth[:HZ], kick[:R], kick4[:R], fourier[:N])"
            )),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SolveSettings {
    pub smoothing: Smoothing,
    /// Overrides every other source of the pixel scale.
    pub px_per_m: Option<f64>,
    /// Longest gap of a point (frames) that is filled by interpolation.
    pub max_gap_frames: usize,
    /// Solve over whole kicks only (first to last start of an up-kick).
    pub whole_kicks: bool,
    pub rho_kg_m3: f64,
    pub resample_hz: f64,
    /// Run the musculoskeletal step (needs the body mass).
    pub muscles: bool,
    /// Multiplies the model's muscle strengths (on top of its factor 2).
    pub strength_scale: f64,
    /// Muscle recruitment criterion and solver settings.
    pub recruitment: crate::model::recruitment::RecruitmentSettings,
    /// Keep each frame's recruitment problem and solution, written out as
    /// `recruitment_problems.jsonl` for checking by other solvers.
    pub keep_problems: bool,
    /// Residual reduction of the root path before the muscles
    /// ([`crate::model::residual_reduction`]).
    pub residual_reduction: crate::model::residual_reduction::ReductionSettings,
}

impl Default for SolveSettings {
    fn default() -> Self {
        Self {
            smoothing: Smoothing::default(),
            px_per_m: None,
            max_gap_frames: 10,
            whole_kicks: true,
            rho_kg_m3: lighthill::WATER_DENSITY_KG_M3,
            resample_hz: 500.0,
            muscles: true,
            strength_scale: 1.0,
            recruitment: Default::default(),
            keep_problems: false,
            residual_reduction: Default::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SolveInput {
    pub kinematics: PointSeries,
    pub velocity: VelocityInput,
    pub height_m: f64,
    pub mass_kg: Option<f64>,
    pub body: BodyModel,
    pub settings: SolveSettings,
    /// Where the kinematics came from (for the record).
    pub source: String,
    /// Notes from building the input (e.g. tracking), carried into results.
    pub notes: Vec<String>,
    /// Extra results keys from building the input (e.g. tracking figures).
    pub extra: Vec<(String, Value)>,
}

/// A kick the data could not support, and why it was left out.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ExcludedKick {
    pub start_s: f64,
    pub end_s: f64,
    pub reason: String,
}

/// Per-kick figures.
#[derive(Debug, Clone, PartialEq)]
pub struct KickResult {
    pub kick: Kick,
    pub mean_velocity_m_s: Option<f64>,
    pub strouhal: Option<f64>,
    pub mean_thrust_n: Option<f64>,
    pub peak_thrust_n: Option<f64>,
    pub work_out_j: Option<f64>,
    /// Local maxima of positive thrust standing out by ≥ 10 % of the kick's
    /// peak.
    pub positive_thrust_peaks: usize,
    /// The largest thrust peak falls while the knee extends.
    pub largest_peak_in_knee_extension: Option<bool>,
    /// Share of the kick's positive thrust impulse delivered while the knee
    /// extends.
    pub knee_extension_impulse_share: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SolveOutput {
    /// The checks behind the verdict (set by [`solve`] from the output).
    pub quality: crate::model::quality::Quality,
    /// Kicks the data could not support.
    pub kicks_excluded: Vec<ExcludedKick>,
    /// First and last time of the input, before any stretch was chosen.
    pub input_span_s: [f64; 2],
    pub notes: Vec<String>,
    pub source: String,
    pub height_m: f64,
    pub mass_kg: Option<f64>,
    pub px_per_m: Option<f64>,
    pub gaps: GapReport,
    /// Points in metres after filling gaps.
    pub points: PointSeries,
    pub angles_raw: JointSeries,
    pub angles: JointSeries,
    pub lengths: SegmentLengths,
    /// Points rebuilt from the mean lengths and filtered angles.
    pub rebuilt: Vec<[[f64; 2]; 10]>,
    pub kicks: Vec<KickResult>,
    pub kick_frequency_hz: Option<f64>,
    pub kick_amplitude_m: Option<f64>,
    pub mean_velocity_m_s: Option<f64>,
    pub strouhal: Option<f64>,
    /// Frames solved (whole kicks).
    pub frames_solved: std::ops::Range<usize>,
    pub lighthill: LighthillResult,
    pub segment_names: Vec<String>,
    pub timings: Vec<(String, f64)>,
    pub solve_seconds: f64,
    pub extra: Vec<(String, Value)>,
    /// The musculoskeletal step, when it ran.
    pub muscles: Option<crate::model::musculoskeletal::MusculoResult>,
    /// W_O / W_M (eq. 4.21).
    pub propulsive_efficiency: Option<f64>,
    /// W_M per metre travelled, J/m.
    pub cost_of_transport_j_per_m: Option<f64>,
    /// Per kick: muscle work (J) and mean largest activity.
    pub kick_muscles: Vec<(Option<f64>, Option<f64>)>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_specs_parse_and_bad_ones_are_refused() {
        assert_eq!(
            "kick".parse::<Smoothing>().unwrap(),
            Smoothing::KickButterworth {
                cutoff_per_kick: CUTOFF_PER_KICK
            }
        );
        assert_eq!(
            "kick4:3.5".parse::<Smoothing>().unwrap(),
            Smoothing::KickButterworth4 {
                cutoff_per_kick: 3.5
            }
        );
        assert_eq!(Smoothing::default(), "kick4:3".parse().unwrap());
        for bad in ["kick:0", "kick:-1", "kick4:nan", "kick:x", "wiggle"] {
            assert!(bad.parse::<Smoothing>().is_err(), "{bad}");
        }
    }
}
