//! The solver chain (thesis §4.4, Fig. 4.11): kinematic points → gaps
//! filled, metres → ISB joint angles and mean segment lengths → kick cycles,
//! frequency, amplitude, Strouhal → filtered angles → points rebuilt from the
//! mean lengths → strips and depth profile → the body in a frame fixed at the
//! hands plus the measured displacement → Lighthill → thrust, side force,
//! per-segment forces, W_O, thrust shares, per-kick rows.
//!
//! [`solve`] is a pure function of a [`SolveInput`] (no I/O), so the app can
//! run it on a background thread; [`SolveOutput::timings`] has the time of
//! each stage. [`input_from_run`] builds the input from a saved run (tracking
//! its video), [`write_outputs`] writes `results.json` and the series.

use super::body::{BodyModel, SEGMENTS};
use super::kinematics::{
    AngleFilter, GapReport, JointSeries, Kick, KinematicsError, PointSeries, Units, detect_kicks,
    kick_amplitude_m, kick_frequency_hz, mean_lengths, rebuild_points, strouhal,
};
use super::lighthill::{
    self, BodyMotion, Caveat, LighthillError, LighthillResult, LighthillSettings, SwimSpeed,
};
use crate::sim::swimmer::{Joint, Landmark, SegmentLengths};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

pub use super::results::{RESULTS_FILE, RESULTS_SCHEMA, RESULTS_VERSION, Results};
/// Muscle-step series per sample (see [`muscle_series_csv`]).
pub const MUSCLES_FILE: &str = "muscles.csv";
/// One JSON recruitment problem and its solution per line, when kept.
pub const PROBLEMS_FILE: &str = "recruitment_problems.jsonl";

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
    pub quality: super::results::Quality,
    /// Kicks the data could not support.
    pub kicks_excluded: Vec<super::results::ExcludedKick>,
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

/// Lighthill on a changed root path (the residual reduction's passes).
type Relight<'a> = dyn Fn(&[crate::sim::swimmer::Pose]) -> Result<LighthillResult, String> + 'a;

/// The musculoskeletal step on the solved frames: the rebuilt points placed
/// in the pool as the Lighthill step placed them, the root's path reduced
/// (`relight` re-solves Lighthill on each changed path), the reactive loads
/// and the drag applied to the segments.
#[allow(clippy::too_many_arguments)]
fn run_muscles(
    input: &SolveInput,
    lengths: &SegmentLengths,
    rebuilt: &[[[f64; 2]; 10]],
    frame_t_s: &[f64],
    frames: std::ops::Range<usize>,
    placed: &BodyMotion,
    lh: &LighthillResult,
    relight: &Relight,
) -> Result<crate::model::musculoskeletal::MusculoResult, String> {
    use crate::model::musculoskeletal::model::{Lengths, ModelDef};
    use crate::model::musculoskeletal::{
        Motion, MusculoSettings, hydro_loads, inverse_dynamics_series, solve_from_series,
    };
    use crate::model::residual_reduction::{self as rr, Evaluation};
    use crate::sim::swimmer::{Pose, Segment};
    let mass = input.mass_kg.ok_or("no body mass")?;
    let model = ModelDef::default_model().scale(
        &Lengths::from_swimmer(lengths, input.height_m),
        mass,
        input.settings.strength_scale,
    )?;
    let hip_chain = CHAIN.iter().position(|l| *l == Landmark::Hip).unwrap_or(3);
    let t: Vec<f64> = frame_t_s[frames.clone()].to_vec();
    let poses: Vec<Pose> = frames
        .clone()
        .enumerate()
        .map(|(i, k)| {
            let dx = placed.x_m[i][hip_chain] - rebuilt[k][Landmark::Hip.index()][0];
            let dz = placed.z_m[i][hip_chain] - rebuilt[k][Landmark::Hip.index()][1];
            let mut points = rebuilt[k];
            for p in &mut points {
                p[0] += dx;
                p[1] += dz;
            }
            Pose { points }
        })
        .collect();
    // The kinematic segment of each strip.
    let mut strip_segment = vec![None; lh.strip_a_m.len()];
    for seg in &lh.segments {
        let body_seg = match seg.name.as_str() {
            "foot" => Segment::Foot,
            "shank" => Segment::Shank,
            "thigh" => Segment::Thigh,
            "trunk" => Segment::Trunk,
            "upper_arm" | "forearm" | "arm" => Segment::Arm,
            "hand" => Segment::Hand,
            _ => continue,
        };
        for slot in &mut strip_segment[seg.strips.clone()] {
            *slot = Some(body_seg);
        }
    }
    let hip_a_m = placed.a_m[hip_chain];
    let ms = MusculoSettings {
        recruitment: input.settings.recruitment.clone(),
        keep_problems: input.settings.keep_problems,
        height_m: Some(input.height_m),
        ..Default::default()
    };

    // The root's effective inertia at the middle frame: the segments about
    // the hip, the strips' added mass at their distance along x.
    let mid = t.len() / 2;
    let motion0 = Motion::from_poses(&model, &t, &poses).map_err(|e| e.to_string())?;
    let q_mid = &motion0.q[mid];
    let bp = model.poses(q_mid);
    let segments: Vec<(f64, [f64; 2], f64)> = model
        .bodies
        .iter()
        .enumerate()
        .map(|(b, body)| {
            (
                body.mass_kg,
                [bp.com[b][0] - q_mid[0], bp.com[b][1] - q_mid[1]],
                body.inertia_kg_m2,
            )
        })
        .collect();
    let k_mid = lh
        .t_s
        .partition_point(|&x| x < t[mid])
        .min(lh.t_s.len() - 1);
    let strips = rr::strip_geometry(lh, k_mid, q_mid[0]);
    let added: Vec<(f64, f64)> = strips
        .iter()
        .zip(&lh.strip_mass_kg_m)
        .map(|(&(dx, len), m)| (dx, m * len))
        .collect();
    let m_eff = rr::effective_inertia(&segments, &added);
    let bw = mass * crate::model::musculoskeletal::dynamics::G_M_S2;
    let weight_height = bw * input.height_m;

    struct Solved {
        series: crate::model::musculoskeletal::IdSeries,
        loads: Vec<crate::model::musculoskeletal::LoadSeries>,
        n_reactive: usize,
        lighthill: Option<LighthillResult>,
    }
    let mut first = true;
    let eval = |p: &[Pose]| -> Result<Evaluation<Solved>, String> {
        let relit = if first {
            first = false;
            None
        } else {
            Some(relight(p)?)
        };
        let l = relit.as_ref().unwrap_or(lh);
        let hydro = hydro_loads(&model, l, &strip_segment, hip_a_m);
        let n_reactive = hydro.reactive.len();
        let mut loads = hydro.reactive;
        loads.extend(hydro.drag);
        let motion = Motion::from_poses(&model, &t, p).map_err(|e| e.to_string())?;
        let s = inverse_dynamics_series(&model, &motion, &loads, ms.sample_rate_hz)
            .map_err(|e| e.to_string())?;
        Ok(Evaluation {
            residual: s
                .id
                .iter()
                .map(|x| {
                    [
                        x.residual_force_n[0],
                        x.residual_force_n[1],
                        x.residual_moment_nm,
                    ]
                })
                .collect(),
            grid_s: s.grid.clone(),
            payload: Solved {
                series: s,
                loads,
                n_reactive,
                lighthill: relit,
            },
        })
    };
    let t_reduction = Instant::now();
    let (solved, mut reduction) = rr::reduce(
        &poses,
        &t,
        &m_eff,
        &input.settings.residual_reduction,
        (bw, weight_height),
        eval,
    )?;
    let reduction_s = t_reduction.elapsed().as_secs_f64();
    let lh = solved.lighthill.as_ref().unwrap_or(lh);

    reduction.trim_capacity_nm = rr::hands_trim_capacity_nm(lh, &strips, input.settings.rho_kg_m3);

    // The applied reactive loads must add up to Lighthill's (T, Q).
    let dir = lh.swim_direction;
    let load_sum_error_n = (0..lh.t_s.len())
        .map(|k| {
            let (fx, fz) = solved.loads[..solved.n_reactive]
                .iter()
                .fold((0.0, 0.0), |(x, z), l| {
                    (x + l.force_n[k][0], z + l.force_n[k][1])
                });
            (fx - dir * lh.thrust_n[k]).hypot(fz - lh.side_force_n[k])
        })
        .fold(0.0, f64::max);
    let mut out =
        solve_from_series(&model, solved.series, &ms, t_reduction).map_err(|e| e.to_string())?;
    out.residual_reduction = Some(reduction);
    out.timings_s
        .insert("residual_reduction".into(), reduction_s);
    let n_reactive = solved.n_reactive;
    let e = &mut out.energy;
    e.reactive_load_work_j = Some(e.load_work_by_series_j[..n_reactive].iter().sum());
    e.drag_load_work_j = Some(e.load_work_by_series_j[n_reactive..].iter().sum());
    let water = lh.work_out_j + lh.wake_energy_j;
    e.water_work_j = Some(water);
    let joints: f64 = e.actuated_joint_work_j + e.held_joint_work_j;
    e.joint_work_over_water_work = (water.abs() > 0.0).then(|| joints / water);
    e.load_sum_error_n = Some(load_sum_error_n);
    Ok(out)
}

struct Stopwatch {
    start: Instant,
    last: Instant,
    laps: Vec<(String, f64)>,
}

impl Stopwatch {
    fn new() -> Self {
        let now = Instant::now();
        Self {
            start: now,
            last: now,
            laps: Vec::new(),
        }
    }
    fn lap(&mut self, name: &str) {
        let now = Instant::now();
        self.laps
            .push((name.into(), (now - self.last).as_secs_f64()));
        self.last = now;
    }
}

/// A gap-free stretch: whole kicks in it, its frames, its filled points.
type Stretch = (
    usize,
    std::ops::Range<usize>,
    PointSeries,
    GapReport,
    Vec<Kick>,
);

/// Longest gap bridged, seconds (also capped by `max_gap_frames`).
pub const MAX_GAP_S: f64 = 0.08;

/// Chain points for the strip model, toes to finger tips.
const CHAIN: [Landmark; 8] = [
    Landmark::ToeTip,
    Landmark::Ankle,
    Landmark::Knee,
    Landmark::Hip,
    Landmark::Shoulder,
    Landmark::Elbow,
    Landmark::Wrist,
    Landmark::Fingertip,
];

/// Runs the chain. Errors are for input that cannot be solved at all; a
/// result that can be computed but means little (fewer than two kicks, no
/// forward speed) comes back with `valid: false` and notes saying why.
pub fn solve(input: &SolveInput) -> Result<SolveOutput, SolveError> {
    let mut sw = Stopwatch::new();
    let mut notes = input.notes.clone();
    let st = &input.settings;
    if !(input.height_m.is_finite() && input.height_m > 0.5 && input.height_m < 3.0) {
        return Err(SolveError::Input(format!(
            "height {} m: give the athlete's height in metres (0.5–3)",
            input.height_m
        )));
    }
    if let Some(m) = input.mass_kg
        && !(m.is_finite() && m > 0.0)
    {
        return Err(SolveError::Input(format!(
            "mass {m} kg: give the athlete's mass as a positive number of kilograms"
        )));
    }
    if !(st.strength_scale.is_finite() && st.strength_scale > 0.0) {
        return Err(SolveError::Input(format!(
            "strength scale {}: it multiplies muscle strengths and must be a positive number",
            st.strength_scale
        )));
    }
    if !(st.rho_kg_m3.is_finite() && st.rho_kg_m3 > 0.0) {
        return Err(SolveError::Input(format!(
            "water density {} kg/m³ must be a positive number",
            st.rho_kg_m3
        )));
    }
    match &input.velocity {
        VelocityInput::Constant(v) if !v.is_finite() => {
            return Err(SolveError::Input("the velocity is not a number".into()));
        }
        VelocityInput::Series { t_s, v_m_s } if t_s.len() != v_m_s.len() => {
            return Err(SolveError::Input(
                "the velocity series has unequal time and speed columns".into(),
            ));
        }
        _ => {}
    }
    let nf = input.kinematics.frames();
    if nf < 8 {
        return Err(KinematicsError::TooFewFrames { need: 8, got: nf }.into());
    }

    // 1. Points in metres. Points the tracker did not see are gaps; a gap
    // longer than can be bridged splits the run into stretches, and the
    // stretch with the most whole kicks is solved (the others are listed).
    let mut raw = input.kinematics.clone();
    let cleared = raw.clear_uncertain();
    if cleared > 0 {
        notes.push(format!(
            "{cleared} tracked points were not seen with confidence and are treated as gaps"
        ));
    }
    // A gap is bridged only while it is short against a kick: a cubic
    // across 0.08 s (a fifth of a 2.75 Hz kick) keeps a toe's turn within
    // about 1 % in amplitude; across half a kick it cuts the turn and the
    // Strouhal number with it (seen on starved recordings: St 7–9 % low).
    let dt_s = {
        let mut d: Vec<f64> = raw.t_s.windows(2).map(|w| w[1] - w[0]).collect();
        super::kinematics::median(&mut d).unwrap_or(f64::NAN)
    };
    let max_gap = if dt_s.is_finite() && dt_s > 0.0 {
        st.max_gap_frames
            .min(((MAX_GAP_S / dt_s) + 1e-9).floor() as usize)
            .max(1)
    } else {
        st.max_gap_frames
    };
    let stretches = raw.stretches(max_gap, 8);
    if stretches.is_empty() {
        // Nothing to solve: say which point is missing.
        let mut k = raw.clone();
        k.fill_gaps(max_gap, input.body.elbow_ratio)?;
        return Err(SolveError::Input(
            "no stretch of 8 frames without a long gap".into(),
        ));
    }
    let mut px_per_m = None;
    let metres = match raw.units {
        Units::Metres => raw.to_metres(None)?,
        Units::Pixels { px_per_m: own } => {
            let s = match st.px_per_m.or(own) {
                Some(s) => s,
                None => {
                    let longest = stretches
                        .iter()
                        .max_by_key(|r| r.len())
                        .cloned()
                        .unwrap_or(0..nf);
                    let mut k = raw.slice(longest);
                    k.fill_gaps(max_gap, input.body.elbow_ratio)?;
                    let s = k.scale_from_height(
                        input.height_m,
                        input.body.toe_to_shoulder_over_stature,
                    )?;
                    notes.push(format!(
                        "pixel scale {s:.2} px/m from the height: toe-to-shoulder length = {} × height",
                        input.body.toe_to_shoulder_over_stature
                    ));
                    s
                }
            };
            px_per_m = Some(s);
            raw.to_metres(Some(s))?
        }
    };
    // Gaps up to a kick long are bridged from the neighbouring kicks (see
    // `PointSeries::bridge_periodic`); the kick period comes from the whole
    // kicks of the stretches as they are.
    let mut metres = metres;
    let mut durations: Vec<f64> = Vec::new();
    // Only a run with long gaps needs the period (the stretch loop below
    // does this work again for the run as solved).
    let has_long_gaps = !metres.long_gaps(max_gap).is_empty();
    for r in stretches.iter().filter(|_| has_long_gaps) {
        let mut k = metres.slice(r.clone());
        if k.fill_gaps(max_gap, input.body.elbow_ratio).is_err() {
            continue;
        }
        let toe: Vec<f64> = k
            .points
            .iter()
            .map(|p| p[Landmark::ToeTip.index()][1])
            .collect();
        durations.extend(
            detect_kicks(&k.t_s, &toe)
                .iter()
                .map(|k| k.end_s - k.start_s),
        );
    }
    if durations.len() >= 2 {
        let period_s = super::kinematics::median(&mut durations).unwrap_or(f64::NAN);
        let bridged = metres.bridge_periodic(period_s, max_gap);
        if !bridged.is_empty() {
            notes.push(format!(
                "gaps of up to one kick ({period_s:.3} s) bridged from the neighbouring kicks: {}",
                bridged
                    .iter()
                    .map(|(n, c)| format!("{n} {c}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    let metres = metres;
    let stretches = metres.stretches(max_gap, 8);
    let long_gaps = metres.long_gaps(max_gap);
    let mut best: Option<Stretch> = None;
    let mut stretch_kicks: Vec<(std::ops::Range<usize>, Vec<Kick>)> = Vec::new();
    for r in &stretches {
        let mut k = metres.slice(r.clone());
        let Ok(rep) = k.fill_gaps(max_gap, input.body.elbow_ratio) else {
            continue;
        };
        let toe: Vec<f64> = k
            .points
            .iter()
            .map(|p| p[Landmark::ToeTip.index()][1])
            .collect();
        let kicks = detect_kicks(&k.t_s, &toe);
        stretch_kicks.push((r.clone(), kicks.clone()));
        if best
            .as_ref()
            .is_none_or(|b| kicks.len() > b.0 || (kicks.len() == b.0 && r.len() > b.1.len()))
        {
            best = Some((kicks.len(), r.clone(), k, rep, kicks));
        }
    }
    let Some((_, chosen, points, gaps, _)) = best else {
        let mut k = metres.clone();
        k.fill_gaps(max_gap, input.body.elbow_ratio)?;
        return Err(SolveError::Input(
            "no stretch of the run could be filled".into(),
        ));
    };
    let mut kicks_excluded = Vec::new();
    let t_at = |f: usize| metres.t_s[f.min(nf - 1)];
    // Overlapping gaps of several points are one span of lost data.
    let mut spans: Vec<(std::ops::Range<usize>, Vec<&'static str>)> = Vec::new();
    for (r, l) in &long_gaps {
        match spans.last_mut() {
            Some((s, names)) if r.start <= s.end => {
                s.end = s.end.max(r.end);
                if !names.contains(&l.name()) {
                    names.push(l.name());
                }
            }
            _ => spans.push((r.clone(), vec![l.name()])),
        }
    }
    for (r, names) in &spans {
        kicks_excluded.push(super::results::ExcludedKick {
            start_s: t_at(r.start.saturating_sub(1)),
            end_s: t_at(r.end),
            reason: format!(
                "{} missing for up to {} frames ({:.2}–{:.2} s), longer than the {} that can be bridged",
                names.join(", "),
                r.len(),
                t_at(r.start),
                t_at(r.end - 1),
                max_gap
            ),
        });
    }
    for (r, ks) in &stretch_kicks {
        if *r == chosen {
            continue;
        }
        for k in ks {
            kicks_excluded.push(super::results::ExcludedKick {
                start_s: k.start_s,
                end_s: k.end_s,
                reason: format!(
                    "in the stretch {:.2}–{:.2} s, apart from the solved one ({:.2}–{:.2} s) by a gap",
                    t_at(r.start),
                    t_at(r.end - 1),
                    t_at(chosen.start),
                    t_at(chosen.end - 1)
                ),
            });
        }
    }
    kicks_excluded.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    if chosen != (0..nf) {
        notes.push(format!(
            "solved the stretch {:.2}–{:.2} s: {} gap(s) longer than {} frames split the run",
            t_at(chosen.start),
            t_at(chosen.end - 1),
            spans.len(),
            max_gap
        ));
    }
    let nf = points.frames();
    for (name, n) in &gaps.filled {
        notes.push(format!("{name}: {n} missing points interpolated"));
    }
    if gaps.pelvis_from_trunk {
        notes.push("no pelvis points: the pelvis was taken parallel to the trunk".into());
    }
    sw.lap("points");

    // 2. Angles and lengths.
    let angles_raw = JointSeries::from_points(&points)?;
    let lengths = mean_lengths(&points)?;
    sw.lap("angles");

    // 3. Kicks from the toe tip's height.
    let toe_z: Vec<f64> = points
        .points
        .iter()
        .map(|p| p[Landmark::ToeTip.index()][1])
        .collect();
    let kicks = detect_kicks(&points.t_s, &toe_z);
    let f = kick_frequency_hz(&kicks);
    let amp = kick_amplitude_m(&kicks);
    if kicks.len() < 2 {
        notes.push(format!(
            "only {} whole kick(s) found: kick frequency, amplitude and per-kick statistics need at least two",
            kicks.len()
        ));
    }
    sw.lap("kicks");

    // 4. Smoothing of angles and the hip path.
    let filter = match st.smoothing {
        Smoothing::None => AngleFilter::None,
        Smoothing::Butterworth { cutoff_hz } => AngleFilter::Butterworth { cutoff_hz },
        Smoothing::KickButterworth { cutoff_per_kick }
        | Smoothing::KickButterworth4 { cutoff_per_kick } => match f {
            Some(frequency_hz) => {
                let cutoff_hz = cutoff_per_kick * frequency_hz;
                if matches!(st.smoothing, Smoothing::KickButterworth4 { .. }) {
                    AngleFilter::Butterworth4 { cutoff_hz }
                } else {
                    AngleFilter::Butterworth { cutoff_hz }
                }
            }
            None => {
                notes.push("no kick frequency for a kick-relative cutoff: 6 Hz Butterworth".into());
                AngleFilter::Butterworth { cutoff_hz: 6.0 }
            }
        },
        Smoothing::Fourier { harmonics } => match f {
            Some(frequency_hz) => AngleFilter::Fourier {
                harmonics,
                frequency_hz,
            },
            None => {
                notes.push("no kick frequency for the Fourier fit: angles left unfiltered".into());
                AngleFilter::None
            }
        },
    };
    let angles = angles_raw.filtered(&filter)?;
    let hip_x: Vec<f64> = points
        .points
        .iter()
        .map(|p| p[Landmark::Hip.index()][0])
        .collect();
    let hip_z: Vec<f64> = points
        .points
        .iter()
        .map(|p| p[Landmark::Hip.index()][1])
        .collect();
    let (hx, hz) = (
        filter.apply(&points.t_s, &hip_x)?,
        filter.apply(&points.t_s, &hip_z)?,
    );
    sw.lap("filter");

    // 5. Points rebuilt from the mean lengths and the angles.
    let rebuilt: Vec<[[f64; 2]; 10]> = (0..nf)
        .map(|i| rebuild_points([hx[i], hz[i]], &angles.angles[i], &lengths))
        .collect();
    sw.lap("rebuild");

    // 6. Lighthill over whole kicks.
    let frames_solved = if st.whole_kicks && kicks.len() >= 2 {
        kicks[0].start_frame..kicks[kicks.len() - 1].end_frame + 1
    } else {
        if st.whole_kicks && kicks.len() < 2 {
            notes.push("not trimmed to whole kicks: means include part cycles".into());
        }
        0..nf
    };
    let body = input.body.strip_body(&lengths, input.height_m);
    let t_s: Vec<f64> = points.t_s[frames_solved.clone()].to_vec();
    let x_m: Vec<Vec<f64>> = frames_solved
        .clone()
        .map(|k| CHAIN.iter().map(|l| rebuilt[k][l.index()][0]).collect())
        .collect();
    let z_m: Vec<Vec<f64>> = frames_solved
        .clone()
        .map(|k| CHAIN.iter().map(|l| rebuilt[k][l.index()][1]).collect())
        .collect();
    let coarse = BodyMotion {
        t_s,
        a_m: body.joint_a_m.to_vec(),
        x_m,
        z_m,
    };
    let speed = input.velocity.to_speed();
    // The tow line is belted at the waist: the hip moves with its speed.
    let hip = CHAIN.iter().position(|l| *l == Landmark::Hip).unwrap_or(3);
    let placed = coarse.placed_in_pool_at(&speed, hip)?;
    let (motion, depth) = placed.restrip(&body.depth_m_at_joints(&body.joint_a_m), &body.a_m)?;
    // The depth on the strip points comes from the profile itself, not from
    // interpolating the joints' depths.
    let _ = depth;
    let settings = LighthillSettings {
        rho_kg_m3: st.rho_kg_m3,
        resample_hz: st.resample_hz,
        speed: speed.clone(),
        ..Default::default()
    };
    let result = lighthill::solve(&motion, &body.depth_m, &body.segments, &settings)?;
    for c in &result.caveats {
        notes.push(match c {
            Caveat::NoForwardSpeed { mean_speed_m_s } => format!(
                "mean speed {mean_speed_m_s:.3} m/s is not forward: efficiency and Strouhal number undefined"
            ),
            Caveat::NoEnergyInput => "no energy input: efficiency undefined".into(),
            Caveat::NoNetThrust { mean_thrust_n } => format!(
                "mean thrust {mean_thrust_n:.2} N is not positive: thrust shares undefined"
            ),
        });
    }
    sw.lap("lighthill");

    // 7. Kick statistics.
    let (t_a, t_b) = (
        points.t_s[frames_solved.start],
        points.t_s[frames_solved.end - 1],
    );
    let mean_v = if kicks.len() >= 2 {
        input
            .velocity
            .mean_over(kicks[0].start_s, kicks[kicks.len() - 1].end_s)
    } else {
        input.velocity.mean_over(t_a, t_b)
    };
    let st_all = match (amp, f, mean_v) {
        (Some(a), Some(f), Some(v)) => strouhal(a, f, v),
        _ => None,
    };
    let knee: Vec<f64> = angles.series(Joint::Knee);
    let kick_rows: Vec<KickResult> = kicks
        .iter()
        .map(|k| kick_result(k, &input.velocity, &result, &points.t_s, &knee))
        .collect();
    sw.lap("kick statistics");

    if st_all.is_none() && kicks.len() >= 2 {
        notes.push("Strouhal number undefined (no forward speed)".into());
    }
    // 8. Muscles.
    let muscles = if !st.muscles {
        notes.push(
            "musculoskeletal step not run (settings): muscle work and efficiency are null".into(),
        );
        None
    } else if input.mass_kg.is_none() {
        notes.push("no body mass given: muscle work and efficiency are null".into());
        None
    } else {
        let relight = |p: &[crate::sim::swimmer::Pose]| -> Result<LighthillResult, String> {
            let moved = BodyMotion {
                t_s: placed.t_s.clone(),
                a_m: placed.a_m.clone(),
                x_m: p
                    .iter()
                    .map(|q| CHAIN.iter().map(|l| q.points[l.index()][0]).collect())
                    .collect(),
                z_m: p
                    .iter()
                    .map(|q| CHAIN.iter().map(|l| q.points[l.index()][1]).collect())
                    .collect(),
            };
            let (m, _) = moved
                .restrip(&body.depth_m_at_joints(&body.joint_a_m), &body.a_m)
                .map_err(|e| e.to_string())?;
            lighthill::solve(&m, &body.depth_m, &body.segments, &settings)
                .map_err(|e| e.to_string())
        };
        match run_muscles(
            input,
            &lengths,
            &rebuilt,
            &points.t_s,
            frames_solved.clone(),
            &placed,
            &result,
            &relight,
        ) {
            Ok(m) => {
                if !m.infeasible.is_empty() {
                    notes.push(format!(
                        "{} of {} samples the muscles could not balance (largest unmet moment {:.1} N·m)",
                        m.infeasible.len(),
                        m.t_s.len(),
                        m.infeasible.iter().map(|x| x.1).fold(0.0, f64::max)
                    ));
                }
                Some(m)
            }
            Err(e) => {
                notes.push(format!("musculoskeletal step failed: {e}"));
                None
            }
        }
    };
    sw.lap("muscles");
    // The muscle step's own stages, for the per-stage figures.
    if let Some(m) = &muscles {
        for (k, v) in &m.timings_s {
            sw.laps.push((format!("muscles: {k}"), *v));
        }
    }
    let propulsive_efficiency = muscles
        .as_ref()
        .filter(|m| m.muscle_work_j > 0.0)
        .map(|m| result.work_out_j / m.muscle_work_j);
    let cost_of_transport_j_per_m = match (&muscles, mean_v) {
        (Some(m), Some(v)) if v > 0.0 => Some(m.muscle_work_j / (v * (t_b - t_a))),
        _ => None,
    };
    let kick_muscles: Vec<(Option<f64>, Option<f64>)> = kicks
        .iter()
        .map(|k| match &muscles {
            Some(m) => {
                let idx: Vec<usize> = (0..m.t_s.len())
                    .filter(|&i| m.t_s[i] >= k.start_s && m.t_s[i] <= k.end_s)
                    .collect();
                if idx.len() < 2 {
                    return (None, None);
                }
                let dt = m.t_s[1] - m.t_s[0];
                let w: f64 = idx
                    .windows(2)
                    .map(|w| 0.5 * (m.muscle_power_w[w[0]] + m.muscle_power_w[w[1]]) * dt)
                    .sum();
                let a = idx.iter().map(|&i| m.max_activity[i]).sum::<f64>() / idx.len() as f64;
                (Some(w), Some(a))
            }
            None => (None, None),
        })
        .collect();
    let solve_seconds = (Instant::now() - sw.start).as_secs_f64();
    let mut out = SolveOutput {
        quality: Default::default(),
        kicks_excluded,
        input_span_s: [
            input.kinematics.t_s[0],
            input.kinematics.t_s[input.kinematics.frames() - 1],
        ],
        notes,
        source: input.source.clone(),
        height_m: input.height_m,
        mass_kg: input.mass_kg,
        px_per_m,
        gaps,
        points,
        angles_raw,
        angles,
        lengths,
        rebuilt,
        kicks: kick_rows,
        kick_frequency_hz: f,
        kick_amplitude_m: amp,
        mean_velocity_m_s: mean_v,
        strouhal: st_all,
        frames_solved,
        lighthill: result,
        segment_names: SEGMENTS.iter().map(|s| s.to_string()).collect(),
        timings: sw.laps,
        solve_seconds,
        extra: input.extra.clone(),
        muscles,
        propulsive_efficiency,
        cost_of_transport_j_per_m,
        kick_muscles,
    };
    out.quality = super::quality::assess(&out);
    Ok(out)
}

impl super::body::StripBody {
    /// Depth at the given `a` positions (the profile is already on `a_m`;
    /// this interpolates it, for restriping).
    fn depth_m_at_joints(&self, a: &[f64]) -> Vec<f64> {
        a.iter()
            .map(|&x| {
                let j = self
                    .a_m
                    .partition_point(|&k| k <= x)
                    .saturating_sub(1)
                    .min(self.a_m.len() - 2);
                let r = ((x - self.a_m[j]) / (self.a_m[j + 1] - self.a_m[j])).clamp(0.0, 1.0);
                self.depth_m[j] + r * (self.depth_m[j + 1] - self.depth_m[j])
            })
            .collect()
    }
}

fn kick_result(
    k: &Kick,
    velocity: &VelocityInput,
    r: &LighthillResult,
    frame_t: &[f64],
    knee: &[f64],
) -> KickResult {
    let v = velocity.mean_over(k.start_s, k.end_s);
    let idx: Vec<usize> = (0..r.t_s.len())
        .filter(|&i| r.t_s[i] >= k.start_s && r.t_s[i] <= k.end_s)
        .collect();
    let mut out = KickResult {
        kick: k.clone(),
        mean_velocity_m_s: v,
        strouhal: v.and_then(|v| strouhal(k.amplitude_m, k.frequency_hz, v)),
        mean_thrust_n: None,
        peak_thrust_n: None,
        work_out_j: None,
        positive_thrust_peaks: 0,
        largest_peak_in_knee_extension: None,
        knee_extension_impulse_share: None,
    };
    if idx.len() < 3 {
        return out;
    }
    let dt = if r.t_s.len() > 1 {
        r.t_s[1] - r.t_s[0]
    } else {
        0.0
    };
    let thrust: Vec<f64> = idx.iter().map(|&i| r.thrust_n[i]).collect();
    out.mean_thrust_n = Some(thrust.iter().sum::<f64>() / thrust.len() as f64);
    let (imax, peak) =
        thrust
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |b, (i, x)| if x > b.1 { (i, x) } else { b },
            );
    out.peak_thrust_n = Some(peak);
    out.work_out_j = Some(idx.iter().map(|&i| r.useful_power_w[i] * dt).sum());
    if peak > 0.0 {
        let clipped: Vec<f64> = thrust.iter().map(|x| x.max(0.0)).collect();
        out.positive_thrust_peaks = crate::analysis::stats::peaks_and_troughs(&clipped, 0.1 * peak)
            .iter()
            .filter(|&&(i, is_peak)| is_peak && clipped[i] > 0.0)
            .count();
    }
    // Knee angular velocity at a time: the difference across the frame
    // interval that holds it (ISB flexion positive, so extension is < 0).
    let knee_rate = |t: f64| -> Option<f64> {
        let n = frame_t.len();
        if n < 3 {
            return None;
        }
        let i = frame_t.partition_point(|&x| x <= t).clamp(1, n - 1);
        Some((knee[i] - knee[i - 1]) / (frame_t[i] - frame_t[i - 1]))
    };
    out.largest_peak_in_knee_extension = knee_rate(r.t_s[idx[imax]]).map(|w| w < 0.0);
    let (mut ext, mut all) = (0.0, 0.0);
    for &i in &idx {
        let p = r.thrust_n[i].max(0.0);
        all += p;
        if knee_rate(r.t_s[i]).is_some_and(|w| w < 0.0) {
            ext += p;
        }
    }
    out.knee_extension_impulse_share = (all > 0.0).then(|| ext / all);
    out
}

impl SolveOutput {
    /// Share of the mean thrust of the named segment.
    pub fn thrust_share(&self, segment: &str) -> Option<f64> {
        self.lighthill
            .segments
            .iter()
            .find(|s| s.name == segment)
            .and_then(|s| s.thrust_share)
    }

    /// The `results.json` record (keys as in `design.md`, SI units in the
    /// names), with its quality checks.
    pub fn results(&self) -> Results {
        use super::results::{KickRow, SegmentRow};
        let r = &self.lighthill;
        let fin = |x: f64| x.is_finite().then_some(x);
        let kicks: Vec<KickRow> = self
            .kicks
            .iter()
            .enumerate()
            .map(|(i, k)| {
                let (kw, ka) = self.kick_muscles.get(i).copied().unwrap_or((None, None));
                KickRow {
                    index: k.kick.index,
                    start_s: k.kick.start_s,
                    end_s: k.kick.end_s,
                    duration_s: k.kick.end_s - k.kick.start_s,
                    frequency_hz: fin(k.kick.frequency_hz),
                    amplitude_m: fin(k.kick.amplitude_m),
                    mean_velocity_m_s: k.mean_velocity_m_s,
                    strouhal: k.strouhal,
                    mean_thrust_n: k.mean_thrust_n,
                    peak_thrust_n: k.peak_thrust_n,
                    work_out_j: k.work_out_j,
                    positive_thrust_peaks: k.positive_thrust_peaks,
                    largest_peak_in_knee_extension: k.largest_peak_in_knee_extension,
                    knee_extension_impulse_share: k.knee_extension_impulse_share,
                    muscle_work_j: kw,
                    mean_max_activity: ka,
                }
            })
            .collect();
        let peaks: Vec<f64> = self.kicks.iter().filter_map(|k| k.peak_thrust_n).collect();
        let peak_stats = crate::analysis::stats::mean_sd(peaks.iter().copied());
        let l = &self.lengths;
        let m = self.muscles.as_ref();
        let rms = |xs: &mut dyn Iterator<Item = f64>| -> Option<f64> {
            let (mut s, mut n) = (0.0, 0usize);
            for x in xs {
                s += x * x;
                n += 1;
            }
            (n > 0).then(|| (s / n as f64).sqrt())
        };
        let mut out = Results {
            valid: self.quality.verdict == super::results::Verdict::Valid,
            quality: self.quality.clone(),
            notes: self.notes.clone(),
            kinematics_source: self.source.clone(),
            height_m: fin(self.height_m),
            mass_kg: self.mass_kg,
            px_per_m: self.px_per_m,
            frames: self.points.frames(),
            frames_solved: [self.frames_solved.start, self.frames_solved.end],
            solved_from_s: self.points.t_s.get(self.frames_solved.start).copied(),
            solved_to_s: self
                .frames_solved
                .end
                .checked_sub(1)
                .and_then(|i| self.points.t_s.get(i).copied()),
            mean_velocity_m_s: self.mean_velocity_m_s,
            mean_thrust_n: fin(r.mean_thrust_n),
            sd_thrust_n: crate::analysis::stats::mean_sd(r.thrust_n.iter().copied()).map(|m| m.sd),
            peak_thrust_n: fin(r.peak_thrust_n),
            mean_kick_peak_thrust_n: peak_stats.map(|m| m.mean),
            sd_kick_peak_thrust_n: peak_stats.map(|m| m.sd),
            mean_side_force_n: fin(r.mean_side_force_n),
            peak_side_force_n: fin(r.peak_side_force_n),
            work_out_j: fin(r.work_out_j),
            wake_energy_j: fin(r.wake_energy_j),
            froude_efficiency: r.froude_efficiency,
            strouhal: self.strouhal,
            kick_frequency_hz: self.kick_frequency_hz,
            kick_amplitude_m: self.kick_amplitude_m,
            kick_count: self.kicks.len(),
            kicks_excluded: self.kicks_excluded.clone(),
            foot_thrust_share: self.thrust_share("foot"),
            segments: r
                .segments
                .iter()
                .map(|s| SegmentRow {
                    name: s.name.clone(),
                    mean_thrust_n: fin(s.mean_thrust_n),
                    thrust_share: s.thrust_share,
                })
                .collect(),
            segment_lengths_m: [
                ("foot", l.foot_m),
                ("shank", l.shank_m),
                ("thigh", l.thigh_m),
                ("trunk", l.trunk_m),
                ("upper_arm", l.upper_arm_m),
                ("forearm", l.forearm_m),
                ("hand", l.hand_m),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
            kicks,
            muscle_work_j: m.map(|m| m.muscle_work_j),
            muscle_work_positive_j: m.map(|m| m.muscle_work_positive_j),
            muscle_work_negative_j: m.map(|m| m.muscle_work_negative_j),
            propulsive_efficiency: self.propulsive_efficiency,
            mean_max_activity: m.map(|m| m.mean_max_activity),
            activity_above_one_share: m.map(|m| {
                m.max_activity.iter().filter(|&&a| a > 1.0).count() as f64
                    / m.max_activity.len().max(1) as f64
            }),
            legs_to_trunk_activity: m.and_then(|m| m.legs_to_trunk_activity),
            muscle_group_mean_activity: m.map(|m| m.group_mean_activity.clone()),
            muscle_infeasible_samples: m.map(|m| m.infeasible.len()),
            muscle_samples: m.map(|m| m.t_s.len()),
            muscle_max_unmet_moment_nm: m
                .map(|m| m.infeasible.iter().map(|x| x.1).fold(0.0, f64::max)),
            muscle_max_balance_error_nm: m.map(|m| m.max_balance_error_nm),
            root_residual_rms_n: m.and_then(|m| {
                rms(&mut m
                    .residual_force_n
                    .iter()
                    .map(|f| (f[0] * f[0] + f[1] * f[1]).sqrt()))
            }),
            root_residual_moment_rms_nm: m
                .and_then(|m| rms(&mut m.residual_moment_nm.iter().copied())),
            cost_of_transport_j_per_m: self.cost_of_transport_j_per_m,
            energy: m.map(|m| m.energy.clone()),
            residual_reduction: m.and_then(|m| m.residual_reduction.clone()),
            timings_s: self.timings.iter().cloned().collect(),
            solve_seconds: fin(self.solve_seconds),
            ..Default::default()
        };
        for (k, x) in &self.extra {
            out.extra.insert(k.clone(), x.clone());
        }
        for x in [
            &mut out.mean_velocity_m_s,
            &mut out.froude_efficiency,
            &mut out.strouhal,
            &mut out.kick_frequency_hz,
            &mut out.kick_amplitude_m,
            &mut out.propulsive_efficiency,
            &mut out.cost_of_transport_j_per_m,
            &mut out.mean_max_activity,
            &mut out.muscle_work_j,
        ] {
            *x = x.filter(|v| v.is_finite());
        }
        out
    }
}

/// Writes `results.json` and the series into `dir`: `thrust.csv`,
/// `segment_forces.csv`, `joint_angles.csv`, `kinematics.csv` (the points
/// used, metres), `kicks.csv`; with the muscle step `muscles.csv`,
/// `muscle_forces.csv` and, when kept, `recruitment_problems.jsonl`.
/// Returns the paths.
pub fn write_outputs(dir: &Path, out: &SolveOutput) -> Result<Vec<PathBuf>, String> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut written = Vec::new();
    // The series are derived (a re-solve makes them again): replaced
    // atomically without waiting for the disk; results.json, written last,
    // is synced (measured: 0.117 → 0.101 s of writing after a 10 s run).
    let mut put = |name: &str, text: String| -> Result<(), String> {
        let p = dir.join(name);
        if name == RESULTS_FILE {
            crate::run::files::write_atomic(&p, text.as_bytes())
        } else {
            crate::run::files::write_replace(&p, text.as_bytes())
        }
        .map_err(|e| e.to_string())?;
        written.push(p);
        Ok(())
    };
    let r = &out.lighthill;
    let mut s = String::from(
        "t_s,thrust_n,tail_thrust_n,side_force_n,speed_m_s,useful_power_w,wake_power_w\n",
    );
    for i in 0..r.t_s.len() {
        let _ = writeln!(
            s,
            "{:.5},{:.4},{:.4},{:.4},{:.5},{:.4},{:.4}",
            r.t_s[i],
            r.thrust_n[i],
            r.tail_thrust_n[i],
            r.side_force_n[i],
            r.speed_m_s[i],
            r.useful_power_w[i],
            r.wake_power_w[i]
        );
    }
    put("thrust.csv", s)?;
    let mut s = String::from("t_s");
    for seg in &r.segments {
        let n = &seg.name;
        let _ = write!(
            s,
            ",{n}_positive_n,{n}_positive_centre_a_m,{n}_negative_n,{n}_negative_centre_a_m,{n}_thrust_n"
        );
    }
    s.push('\n');
    let c = |v: Option<f64>| v.map(|x| format!("{x:.5}")).unwrap_or_default();
    for i in 0..r.t_s.len() {
        let _ = write!(s, "{:.5}", r.t_s[i]);
        for seg in &r.segments {
            let _ = write!(
                s,
                ",{:.4},{},{:.4},{},{:.4}",
                seg.positive_force_n[i],
                c(seg.positive_centre_a_m[i]),
                seg.negative_force_n[i],
                c(seg.negative_centre_a_m[i]),
                seg.thrust_n[i]
            );
        }
        s.push('\n');
    }
    put("segment_forces.csv", s)?;
    let mut s = String::from("t_s");
    for j in Joint::ALL {
        let _ = write!(s, ",{}_deg,{}_filtered_deg", j.name(), j.name());
    }
    s.push('\n');
    for i in 0..out.angles.t_s.len() {
        let _ = write!(s, "{:.5}", out.angles.t_s[i]);
        for j in Joint::ALL {
            let _ = write!(
                s,
                ",{:.4},{:.4}",
                out.angles_raw.angles[i].get(j).to_degrees(),
                out.angles.angles[i].get(j).to_degrees()
            );
        }
        s.push('\n');
    }
    put("joint_angles.csv", s)?;
    put("kinematics.csv", out.points.to_csv())?;
    let mut s = String::from(
        "index,start_s,end_s,frequency_hz,amplitude_m,mean_velocity_m_s,strouhal,mean_thrust_n,peak_thrust_n,work_out_j,positive_thrust_peaks\n",
    );
    for k in &out.kicks {
        let _ = writeln!(
            s,
            "{},{:.5},{:.5},{:.5},{:.5},{},{},{},{},{},{}",
            k.kick.index,
            k.kick.start_s,
            k.kick.end_s,
            k.kick.frequency_hz,
            k.kick.amplitude_m,
            c(k.mean_velocity_m_s),
            c(k.strouhal),
            c(k.mean_thrust_n),
            c(k.peak_thrust_n),
            c(k.work_out_j),
            k.positive_thrust_peaks
        );
    }
    put("kicks.csv", s)?;
    if let Some(m) = &out.muscles {
        put(MUSCLES_FILE, muscle_series_csv(m))?;
        let mut s = String::from("t_s");
        for n in &m.muscle_names {
            let _ = write!(s, ",{n}_force_n,{n}_activity");
        }
        s.push('\n');
        for k in 0..m.t_s.len() {
            let _ = write!(s, "{:.5}", m.t_s[k]);
            for i in 0..m.muscle_names.len() {
                let _ = write!(
                    s,
                    ",{:.3},{:.5}",
                    m.muscle_force_n[i][k], m.muscle_activity[i][k]
                );
            }
            s.push('\n');
        }
        put("muscle_forces.csv", s)?;
        if !m.problems.is_empty() {
            let mut s = m.problems.join("\n");
            s.push('\n');
            put(PROBLEMS_FILE, s)?;
        }
    }
    let json = out.results().to_json_pretty();
    put(RESULTS_FILE, json)?;
    Ok(written)
}

/// Per sample of the muscle step: largest activity, muscle power, joint
/// moments, the root's residual and the unmet moment of frames the muscles
/// could not balance (0 where balanced).
pub fn muscle_series_csv(m: &crate::model::musculoskeletal::MusculoResult) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("t_s,max_activity,muscle_power_w");
    for j in &m.joint_names {
        let _ = write!(s, ",{j}_moment_nm");
    }
    s.push_str(",residual_fx_n,residual_fz_n,residual_moment_nm,unmet_moment_nm\n");
    let mut unmet = vec![0.0; m.t_s.len()];
    for &(k, u) in &m.infeasible {
        if let Some(x) = unmet.get_mut(k) {
            *x = u;
        }
    }
    for k in 0..m.t_s.len() {
        let _ = write!(
            s,
            "{:.5},{:.5},{:.3}",
            m.t_s[k], m.max_activity[k], m.muscle_power_w[k]
        );
        for j in 0..m.joint_names.len() {
            let _ = write!(s, ",{:.4}", m.joint_moment_nm[j][k]);
        }
        let _ = writeln!(
            s,
            ",{:.4},{:.4},{:.4},{:.4}",
            m.residual_force_n[k][0], m.residual_force_n[k][1], m.residual_moment_nm[k], unmet[k]
        );
    }
    s
}

/// A short human summary.
pub fn summary(out: &SolveOutput) -> String {
    let f = |v: Option<f64>, d: usize| v.map_or("—".into(), |x| format!("{x:.d$}"));
    let r = &out.lighthill;
    let mut s = format!(
        "{} frames ({} solved, {} kicks): kick frequency {} Hz, amplitude {} m, V {} m/s, St {}\n\
         thrust mean {:.1} N, peak {:.1} N; side force mean {:.1} N; W_O {:.1} J; foot share {}\n\
         solve {:.1} ms{}",
        out.points.frames(),
        out.frames_solved.len(),
        out.kicks.len(),
        f(out.kick_frequency_hz, 3),
        f(out.kick_amplitude_m, 3),
        f(out.mean_velocity_m_s, 3),
        f(out.strouhal, 3),
        r.mean_thrust_n,
        r.peak_thrust_n,
        r.mean_side_force_n,
        r.work_out_j,
        out.thrust_share("foot")
            .map_or("—".into(), |x| format!("{:.1} %", 100.0 * x)),
        out.solve_seconds * 1e3,
        match out.quality.verdict {
            super::results::Verdict::Valid => "\nverdict: valid".to_string(),
            v => format!(
                "\nverdict: {} — {}",
                v.as_str().to_uppercase(),
                out.quality.reasons.join("; ")
            ),
        }
    );
    for k in &out.kicks_excluded {
        s.push_str(&format!(
            "\n  kick excluded ({:.2}–{:.2} s): {}",
            k.start_s, k.end_s, k.reason
        ));
    }
    for n in &out.notes {
        s.push_str("\n  note: ");
        s.push_str(n);
    }
    s
}

/// What the command line or the app may override when solving a saved run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunOverrides {
    pub height_m: Option<f64>,
    pub mass_kg: Option<f64>,
    pub body: Option<BodyModel>,
    pub settings: Option<SolveSettings>,
    pub tracker: Option<crate::video::tracking::TrackerSettings>,
}

/// Builds the solver input from a saved run: the video tracked frame by
/// frame (`video.avi`, times from `video_frames.csv` moved to mid-exposure
/// on the DAQ clock by the LED sync offset, or the latency calibration), the
/// velocity from `signals.csv`, height and mass from the overrides or the
/// simulation config in `run.json`.
pub fn input_from_run(dir: &Path, o: &RunOverrides) -> Result<SolveInput, SolveError> {
    input_from_run_with(dir, o, &|_, _| true)
}

/// [`input_from_run`] reporting (frames tracked, frames to track) to
/// `progress`, which returns false to cancel.
pub fn input_from_run_with(
    dir: &Path,
    o: &RunOverrides,
    progress: &(dyn Fn(usize, usize) -> bool + Sync),
) -> Result<SolveInput, SolveError> {
    use crate::run::store::{RunMeta, Signals, read_frame_list};
    use crate::video::avi::AviReader;
    use crate::video::tracking::{TrackerSettings, detect, track_with_times};
    let err = |m: String| SolveError::Input(m);
    let meta = RunMeta::load(dir).map_err(|e| err(e.to_string()))?;
    let sim_swimmer = meta
        .simulation
        .as_ref()
        .and_then(|s| s.get("swimmer"))
        .cloned();
    let num = |k: &str| {
        sim_swimmer
            .as_ref()
            .and_then(|s| s.get(k))
            .and_then(Value::as_f64)
    };
    let height_m = o
        .height_m
        .or_else(|| num("height_m"))
        .ok_or_else(|| err("the athlete's height is not in run.json: give --height M".into()))?;
    let mass_kg = o.mass_kg.or_else(|| num("mass_kg"));
    let video = meta
        .video
        .clone()
        .ok_or_else(|| err("this run has no video to track".into()))?;
    if let Some(f) = &video.failed {
        return Err(err(format!("the run's video failed: {f}")));
    }
    let frames_file = if video.frames_file.is_empty() {
        crate::recorder::VIDEO_FRAMES_FILE.to_string()
    } else {
        video.frames_file.clone()
    };
    let video_file = if video.file.is_empty() {
        crate::recorder::VIDEO_FILE.to_string()
    } else {
        video.file.clone()
    };
    let list = read_frame_list(&dir.join(&frames_file)).map_err(|e| err(e.to_string()))?;
    if list.damaged.count > video.list_damaged.count {
        return Err(err(format!(
            "{frames_file} has {} damaged rows (first {}): the frame times cannot be trusted; `poolside inspect` reports the damage",
            list.damaged.count,
            list.damaged.first.join("; ")
        )));
    }
    let frame_rows = list.rows;
    let signals = Signals::read(&dir.join(crate::run::store::SIGNALS_FILE))
        .map_err(|e| err(e.to_string()))?;
    if signals.t_s.len() < 2 {
        return Err(err("signals.csv has no velocity samples".into()));
    }
    let fps = video
        .fps_measured
        .filter(|f| *f > 0.0)
        .unwrap_or(video.fps_nominal);
    if fps.is_nan() || fps <= 0.0 {
        return Err(err("the video's frame rate is unknown".into()));
    }
    let mut notes = Vec::new();
    let offset_s = if meta.sync.verified {
        meta.sync.offset_mean_ms.unwrap_or(0.0) * 1e-3
    } else {
        let l = video.latency_calibration_ms.unwrap_or(0.0) * 1e-3;
        notes.push(format!(
            "video sync not verified ({}): frame times corrected by the latency calibration only ({:.1} ms)",
            meta.sync.reason,
            l * 1e3
        ));
        l
    };
    let video_path = dir.join(&video_file);
    let reader = AviReader::open(&video_path).map_err(|e| err(e.to_string()))?;
    let (in_file, listed) = (reader.frame_count() as u64, frame_rows.len() as u64);
    drop(reader);
    // The counts the run was closed (or recovered) with; a run from before
    // they were kept must have one frame per row.
    let matches = if video.frames_in_file > 0 || video.frames_listed > 0 {
        (in_file, listed) == (video.frames_in_file, video.frames_listed)
    } else {
        in_file == listed && in_file == video.frames
    };
    if !matches {
        return Err(err(format!(
            "{video_file} holds {in_file} frames and {frames_file} lists {listed}, but the run was closed with {} and {}: the files were changed or damaged since; `poolside inspect` reports the damage",
            video.frames_in_file.max(video.frames),
            video.frames_listed.max(video.frames)
        )));
    }
    if in_file != listed {
        notes.push(format!(
            "{video_file} holds {in_file} frames and {frames_file} lists {listed} (a recovered run): the first {} are used",
            in_file.min(listed)
        ));
    }
    // A row's own frame number is the AVI index (a skipped damaged row
    // must not shift the frames after it onto other times).
    let in_file = in_file as usize;
    let (v0, v1) = (signals.t_s[0], signals.t_s[signals.t_s.len() - 1]);
    let tracker = o.tracker.clone().unwrap_or_else(|| TrackerSettings {
        elbow_ratio: o
            .body
            .as_ref()
            .map_or(BodyModel::default_model().elbow_ratio, |b| b.elbow_ratio),
        ..Default::default()
    });
    let t_track = Instant::now();
    // The frames inside the velocity record, at mid-exposure on the DAQ clock.
    let mut todo: Vec<(usize, f64)> = Vec::new();
    for row in frame_rows.iter().filter(|r| r.0 < in_file) {
        let i = row.0;
        let t = row.2 - offset_s - 0.5 / fps;
        if t < v0 || t > v1 || todo.last().is_some_and(|&(_, p)| t <= p) {
            continue;
        }
        todo.push((i, t));
    }
    // Decoding and detection are per frame and independent: split over the
    // cores (each worker with its own reader); assignment is sequential.
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 4)
        .min(todo.len().max(1));
    let done = std::sync::atomic::AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let chunk = todo.len().div_ceil(workers).max(1);
    type Detected = Vec<(f64, Option<crate::video::tracking::Detection>)>;
    // Frames the recorder analysed while recording need no decoding.
    let live = crate::video::live::frames_of(dir);
    let live = live.as_deref();
    let from_live = live.map_or(0, |l| {
        todo.iter()
            .filter(|(i, _)| l.detection(*i, &tracker).is_some())
            .count()
    });
    let parts: Vec<Result<Detected, String>> = std::thread::scope(|sc| {
        let handles: Vec<_> = todo
            .chunks(chunk)
            .map(|part| {
                let (tracker, video_path, done, stop) = (&tracker, &video_path, &done, &stop);
                sc.spawn(move || -> Result<Detected, String> {
                    let mut reader: Option<AviReader> = None;
                    let mut out = Vec::with_capacity(part.len());
                    for &(i, t) in part {
                        if stop.load(std::sync::atomic::Ordering::Relaxed) {
                            break;
                        }
                        let d = match live.and_then(|l| l.detection(i, tracker)) {
                            Some(d) => Some(d.clone()),
                            None => {
                                if reader.is_none() {
                                    reader = Some(
                                        AviReader::open(video_path).map_err(|e| e.to_string())?,
                                    );
                                }
                                reader
                                    .as_mut()
                                    .and_then(|r| r.decode(i).ok())
                                    .map(|img| detect(&img, tracker))
                            }
                        };
                        out.push((t, d));
                        done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    Ok(out)
                })
            })
            .collect();
        // This thread reports progress and relays cancellation.
        while handles.iter().any(|h| !h.is_finished()) {
            if !progress(done.load(std::sync::atomic::Ordering::Relaxed), todo.len()) {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a tracking worker failed".into()))
            })
            .collect()
    });
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        return Err(SolveError::Cancelled);
    }
    let mut det = Vec::with_capacity(todo.len());
    let mut times = Vec::with_capacity(todo.len());
    let mut decode_failures = 0usize;
    for part in parts {
        for (t, d) in part.map_err(err)? {
            match d {
                Some(d) => {
                    det.push(d);
                    times.push(t);
                }
                None => decode_failures += 1,
            }
        }
    }
    if decode_failures > 0 {
        notes.push(format!(
            "{decode_failures} video frames could not be decoded and were skipped"
        ));
    }
    let tr = track_with_times(&det, &times, &tracker);
    let track_s = t_track.elapsed().as_secs_f64();
    notes.extend(tr.notes.iter().cloned());
    let mut series = tr.to_point_series(&times);
    let dropped = series.fill_dropped_frames();
    if dropped > 0 {
        notes.push(format!(
            "{dropped} video frames were dropped by the camera; their points are interpolated (gaps up to {} frames)",
            o.settings.as_ref().map_or(10, |s| s.max_gap_frames)
        ));
    }
    let flagged = series.flagged().len();
    let mut extra = tr.quality_extras();
    extra.push((
        "tracking".to_string(),
        json!({
            "frames": times.len(),
            "init_frame": tr.init_frame,
            "head_right": tr.head_right,
            "marker_area_px": tr.marker_mass_px,
            "mean_confidence": tr.mean_confidence(),
            "flagged_points": flagged,
            "sync_offset_s": offset_s,
            "seconds": track_s,
            "frames_analysed_while_recording": from_live,
        }),
    ));
    Ok(SolveInput {
        kinematics: series,
        velocity: VelocityInput::Series {
            t_s: signals.t_s.clone(),
            v_m_s: signals.velocity_m_s.clone(),
        },
        height_m,
        mass_kg,
        body: o.body.clone().unwrap_or_else(BodyModel::default_model),
        settings: o.settings.clone().unwrap_or_default(),
        source: format!("marker tracking of {}", dir.join(&video_file).display()),
        notes,
        extra,
    })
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

    /// Figures only: `cargo test --lib t1_thrust_figures -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn t1_thrust_figures() {
        for sm in [
            Smoothing::None,
            Smoothing::Butterworth { cutoff_hz: 6.0 },
            Smoothing::Fourier { harmonics: 5 },
        ] {
            let mut input = crate::bench::synthetic_solve_input(10);
            input.settings.smoothing = sm;
            let o = solve(&input).unwrap();
            let r = &o.lighthill;
            println!(
                "{sm:?}: mean {:.1} N peak {:.1} N tail mean {:.1} W_O {:.1} foot {:?} St {:?}",
                r.mean_thrust_n,
                r.peak_thrust_n,
                r.tail_thrust_n.iter().sum::<f64>() / r.tail_thrust_n.len() as f64,
                r.work_out_j,
                o.thrust_share("foot"),
                o.strouhal
            );
        }
        let sw = crate::sim::swimmer::VirtualSwimmer::new(
            crate::sim::swimmer::SwimmerParams::preset(crate::sim::swimmer::Technique::T1, 1),
        );
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        let mut vmax: f64 = 0.0;
        for i in 0..1000 {
            let t = i as f64 * 0.001;
            let z = sw.pose(t).get(Landmark::Hip)[1];
            lo = lo.min(z);
            hi = hi.max(z);
            let a = sw.pose(t).get(Landmark::ToeTip);
            let b = sw.pose(t + 1e-4).get(Landmark::ToeTip);
            vmax = vmax.max(((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() / 1e-4);
        }
        println!("hip z p2p {:.3} m, toe speed max {:.2} m/s", hi - lo, vmax);
    }
}
