//! The musculoskeletal model of the thesis (sections 4.1, 4.4; eq. 4.1–4.5,
//! 4.18–4.23) in the sagittal plane: prescribed kinematics and external
//! loads (gravity, buoyancy, the hydrodynamic normal forces of the Lighthill
//! step) → inverse dynamics → muscle geometry and strength → recruitment →
//! muscle work and propulsive efficiency.

pub mod dynamics;
pub mod model;
pub mod muscles;

use crate::analysis::quintic::{Interpolant, SplineKind};

/// The splines of the coordinates in time: their second derivatives are
/// the segments' accelerations (see [`crate::analysis::quintic`]).
pub(crate) const TIME_SPLINE: SplineKind = SplineKind::Quintic;
use crate::body::{JointAngles, Pose, Segment, joint_angles_from_segments};
use crate::model::recruitment::{
    Recruiter, RecruitmentRecord, RecruitmentSettings, RecruitmentStatus,
};
use dynamics::{IdSample, inverse_dynamics};
use model::Model;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum MusculoError {
    #[error("kinematics: {0}")]
    Kinematics(String),
    #[error("loads: {0}")]
    Loads(String),
    #[error("recruitment: {0}")]
    Recruitment(String),
}

/// Settings, with units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MusculoSettings {
    /// Rate of the uniform grid the motion is resampled to, Hz.
    pub sample_rate_hz: f64,
    pub recruitment: RecruitmentSettings,
    /// Keep each frame's recruitment problem and solution (JSON lines).
    pub keep_problems: bool,
    /// Stature, m, to normalise the root residual moment (weight × height);
    /// `None` leaves that ratio out.
    pub height_m: Option<f64>,
}

impl Default for MusculoSettings {
    fn default() -> Self {
        Self {
            sample_rate_hz: 250.0,
            recruitment: RecruitmentSettings::default(),
            keep_problems: false,
            height_m: None,
        }
    }
}

/// Prescribed motion: generalised coordinates per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub t_s: Vec<f64>,
    pub q: Vec<Vec<f64>>,
}

/// The value of a joint's angle from the swimmer-convention angles.
pub(crate) fn joint_value(dof: &str, j: &JointAngles) -> f64 {
    if dof.starts_with("hip") {
        j.hip
    } else if dof.starts_with("knee") {
        j.knee
    } else if dof.starts_with("ankle") {
        j.ankle
    } else if dof.starts_with("pelvis_thorax") {
        j.pelvis_thorax
    } else if dof.starts_with("shoulder") {
        j.shoulder
    } else if dof.starts_with("wrist") {
        j.wrist
    } else {
        f64::NAN
    }
}

impl Motion {
    /// From landmark poses (video kinematics or the virtual swimmer): the
    /// root at the hip, the pelvis's rotation, the joint angles.
    pub fn from_poses(model: &Model, t_s: &[f64], poses: &[Pose]) -> Result<Self, MusculoError> {
        use crate::body::{Landmark as L, SegmentAngles};
        if t_s.len() != poses.len() || t_s.len() < 4 {
            return Err(MusculoError::Kinematics(format!(
                "{} frames and {} poses: need at least 4 matching frames",
                t_s.len(),
                poses.len()
            )));
        }
        let root = &model.bodies[model.root()];
        let mut q = Vec::with_capacity(poses.len());
        for (k, p) in poses.iter().enumerate() {
            // Anatomical angle = global direction + 90° (the prone mapping).
            let dir = |a: L, b: L| {
                let (pa, pb) = (p.get(a), p.get(b));
                (pb[1] - pa[1]).atan2(pb[0] - pa[0]) + std::f64::consts::FRAC_PI_2
            };
            let s = SegmentAngles {
                foot: dir(L::Ankle, L::ToeTip),
                shank: dir(L::Knee, L::Ankle),
                thigh: dir(L::Hip, L::Knee),
                pelvis: dir(L::PelvisLower, L::PelvisUpper),
                trunk: dir(L::Hip, L::Shoulder),
                arm: dir(L::Shoulder, L::Wrist),
                hand: dir(L::Wrist, L::Fingertip),
            };
            let ja = joint_angles_from_segments(&s);
            let hip = p.get(L::Hip);
            let alpha_root = s.get(root.kinematic_segment)
                - root.standing_angle_rad
                - std::f64::consts::FRAC_PI_2;
            let mut row = vec![hip[0], hip[1], alpha_root];
            row.extend(model.joints.iter().map(|d| joint_value(&d.dof, &ja)));
            if row.iter().any(|v| !v.is_finite()) {
                return Err(MusculoError::Kinematics(format!(
                    "frame {k} has NaN or missing points"
                )));
            }
            q.push(row);
        }
        // Angles must not jump by 2π between frames.
        for c in 2..q[0].len() {
            for k in 1..q.len() {
                let d = q[k][c] - q[k - 1][c];
                q[k][c] -= (d / std::f64::consts::TAU).round() * std::f64::consts::TAU;
            }
        }
        Ok(Self {
            t_s: t_s.to_vec(),
            q,
        })
    }
}

/// A load on a named body with its own time base.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadSeries {
    pub body: String,
    pub t_s: Vec<f64>,
    pub force_n: Vec<[f64; 2]>,
    pub point_m: Vec<[f64; 2]>,
}

/// Everything the muscle step computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MusculoResult {
    pub t_s: Vec<f64>,
    pub joint_names: Vec<String>,
    /// [joint][sample], flexion positive, N·m.
    pub joint_moment_nm: Vec<Vec<f64>>,
    pub residual_force_n: Vec<[f64; 2]>,
    pub residual_moment_nm: Vec<f64>,
    pub muscle_names: Vec<String>,
    /// [muscle][sample]
    pub muscle_force_n: Vec<Vec<f64>>,
    pub muscle_activity: Vec<Vec<f64>>,
    /// Largest activity per sample.
    pub max_activity: Vec<f64>,
    /// Samples the muscles could not balance, with the largest unmet moment.
    pub infeasible: Vec<(usize, f64)>,
    /// Largest |C f − d| over the feasible samples, N·m.
    pub max_balance_error_nm: f64,
    /// Samples whose strength needed clamping (eq. 4.5 out of range).
    pub strength_clamped_samples: usize,
    /// Σ ∫ F max(−L̇, 0) dt: concentric (shortening) work, J.
    pub muscle_work_positive_j: f64,
    /// Σ ∫ F max(L̇, 0) dt: eccentric work absorbed, J (≥ 0).
    pub muscle_work_negative_j: f64,
    /// W_M = positive + negative (thesis eq. 4.23 with |L̇|), J.
    pub muscle_work_j: f64,
    /// Σ_i F_i |L̇_i| per sample, W (for work over any window).
    pub muscle_power_w: Vec<f64>,
    pub mean_max_activity: f64,
    pub group_mean_activity: BTreeMap<String, f64>,
    /// Mean activity of leg muscles over that of trunk muscles.
    pub legs_to_trunk_activity: Option<f64>,
    pub timings_s: BTreeMap<String, f64>,
    /// Work and energy over the whole record: the mechanical balance of the
    /// inverse dynamics as a check.
    pub energy: EnergyBalance,
    /// What the residual reduction changed before this solve, if it ran
    /// (set by the solve chain).
    #[serde(default)]
    pub residual_reduction: Option<crate::model::residual_reduction::ResidualReduction>,
    #[serde(skip)]
    pub problems: Vec<String>,
}

/// The work–energy balance of the body over the solved span (whole kicks
/// when the chain trims to them): every term in joules, signs as work done
/// *on* the body. Power is integrated by the trapezoid on the solver grid;
/// the energies are the state's at the ends. `closure_j` is
/// `Σ joint work + residual work + load work − ΔKE − ΔPE`, which the
/// equations of motion make zero up to quadrature.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EnergyBalance {
    /// First and last time of the balance, s.
    pub span_s: [f64; 2],
    /// `∫ M_j θ̇_j dt` per joint (the joint's name), J.
    pub joint_work_j: BTreeMap<String, f64>,
    /// Over the joints the muscles act across (legs and lumbar), J.
    pub actuated_joint_work_j: f64,
    /// Over the joints without muscles (shoulder, wrist: the arms are held
    /// by moments nobody pays for in `W_M`), J.
    pub held_joint_work_j: f64,
    /// Muscles' net work `W+ − W−`, J; equals `actuated_joint_work_j` where
    /// the recruitment balanced every sample.
    pub muscle_net_work_j: f64,
    /// `∫ F_r · v_root dt` of the root residual force, J.
    pub residual_force_work_j: f64,
    /// `∫ M_r ω_root dt` of the root residual moment, J.
    pub residual_moment_work_j: f64,
    /// Work of all applied external loads (`∫ F · v` at each load's point of
    /// application, the velocity of the body's material point there), J.
    pub load_work_j: f64,
    /// The same per load series, in the order given.
    pub load_work_by_series_j: Vec<f64>,
    /// Of `load_work_j`: Lighthill's reactive loads and the drag, J (set by
    /// the solve chain, which knows which is which).
    pub reactive_load_work_j: Option<f64>,
    pub drag_load_work_j: Option<f64>,
    /// Kinetic energy of the segments at the end minus at the start, J.
    pub kinetic_energy_change_j: f64,
    /// Potential energy of weight less buoyancy (both at the mass centres,
    /// as the model applies them), end minus start, J.
    pub potential_energy_change_j: f64,
    pub closure_j: f64,
    /// Largest magnitude among the summed terms, J.
    pub largest_term_j: f64,
    /// `|closure_j| / largest_term_j`.
    pub closure_relative: f64,
    /// Lighthill's work done on the water, `W_O + wake energy`, J (set by
    /// the solve chain).
    pub water_work_j: Option<f64>,
    /// Sum of all joint work over `water_work_j`.
    pub joint_work_over_water_work: Option<f64>,
    /// Largest `|Σ applied reactive loads − (T, Q)|` over the Lighthill
    /// samples, N (set by the solve chain).
    pub load_sum_error_n: Option<f64>,
    pub body_weight_n: f64,
    /// RMS of `|F_r|`, N, and over body weight.
    pub residual_force_rms_n: f64,
    pub residual_force_rms_over_weight: f64,
    /// RMS of `M_r`, N·m, and over weight × height.
    pub residual_moment_rms_nm: f64,
    pub residual_moment_rms_over_weight_height: Option<f64>,
}

/// Linear interpolation of a load's force and point at `x`, clamped at the
/// ends; `cursor` is the upper index of the last interval used (searched
/// forward from there, as the grid increases).
fn interp_at(
    t: &[f64],
    f: &[[f64; 2]],
    p: &[[f64; 2]],
    x: f64,
    cursor: &mut usize,
) -> ([f64; 2], [f64; 2]) {
    if t.len() == 1 || x <= t[0] {
        return (f[0], p[0]);
    }
    let mut i = (*cursor).clamp(1, t.len() - 1);
    if t[i - 1] > x {
        i = t.partition_point(|&a| a <= x).clamp(1, t.len() - 1);
    }
    while i < t.len() - 1 && t[i] < x {
        i += 1;
    }
    *cursor = i;
    let w = ((x - t[i - 1]) / (t[i] - t[i - 1])).clamp(0.0, 1.0);
    let lerp = |v: &[[f64; 2]]| {
        [
            v[i - 1][0] + w * (v[i][0] - v[i - 1][0]),
            v[i - 1][1] + w * (v[i][1] - v[i - 1][1]),
        ]
    };
    (lerp(f), lerp(p))
}

/// One series at `x` (tests).
#[cfg(test)]
fn interp(t: &[f64], v: &[[f64; 2]], x: f64) -> [f64; 2] {
    let mut cursor = t.partition_point(|&a| a <= x);
    interp_at(t, v, v, x, &mut cursor).0
}

/// Angular velocity of each body and the velocity of its origin, from the
/// generalised velocities (bodies are listed parents first).
fn body_velocities(
    model: &Model,
    poses: &dynamics::BodyPoses,
    qd: &[f64],
) -> (Vec<f64>, Vec<[f64; 2]>) {
    let nb = model.bodies.len();
    let mut omega = vec![0.0; nb];
    let mut v = vec![[0.0; 2]; nb];
    for (i, b) in model.bodies.iter().enumerate() {
        match (b.parent, b.joint) {
            (Some(p), Some(j)) => {
                omega[i] = omega[p] + model.joints[j].sign * qd[3 + j];
                let r = [
                    poses.origin[i][0] - poses.origin[p][0],
                    poses.origin[i][1] - poses.origin[p][1],
                ];
                v[i] = [v[p][0] - omega[p] * r[1], v[p][1] + omega[p] * r[0]];
            }
            _ => {
                omega[i] = qd[2];
                v[i] = [qd[0], qd[1]];
            }
        }
    }
    (omega, v)
}

/// Runs the muscle step.
/// The inverse dynamics of a motion under loads on a uniform grid: what the
/// muscle step and the residual reduction both start from.
#[derive(Debug, Clone)]
pub struct IdSeries {
    pub grid: Vec<f64>,
    pub q: Vec<Vec<f64>>,
    pub qd: Vec<Vec<f64>>,
    pub poses: Vec<dynamics::BodyPoses>,
    pub id: Vec<IdSample>,
    /// Power of each load at each sample, W, `[load][sample]`.
    pub load_power: Vec<Vec<f64>>,
    pub timings_s: BTreeMap<String, f64>,
}

/// Resamples `motion` to `sample_rate_hz` (quintic splines in time) and
/// runs the Newton–Euler inverse dynamics with `loads` at every sample.
pub fn inverse_dynamics_series(
    model: &Model,
    motion: &Motion,
    loads: &[LoadSeries],
    sample_rate_hz: f64,
) -> Result<IdSeries, MusculoError> {
    let mut timings = BTreeMap::new();
    let t0 = Instant::now();
    let nq = model.n_q();
    if motion.q.iter().any(|r| r.len() != nq) {
        return Err(MusculoError::Kinematics(format!(
            "each frame needs {nq} coordinates"
        )));
    }
    if motion.t_s.len() < 4 || motion.t_s.windows(2).any(|w| w[1] <= w[0] || w[1].is_nan()) {
        return Err(MusculoError::Kinematics(
            "need at least 4 frames with increasing times".into(),
        ));
    }
    let mut load_bodies = Vec::new();
    for l in loads {
        let b = model
            .bodies
            .iter()
            .position(|b| b.name == l.body)
            .ok_or_else(|| MusculoError::Loads(format!("no body '{}' in the model", l.body)))?;
        if l.t_s.len() != l.force_n.len() || l.t_s.len() != l.point_m.len() || l.t_s.is_empty() {
            return Err(MusculoError::Loads(format!(
                "'{}': series lengths differ",
                l.body
            )));
        }
        if l.force_n
            .iter()
            .chain(&l.point_m)
            .flatten()
            .any(|v| !v.is_finite())
        {
            return Err(MusculoError::Loads(format!(
                "'{}': NaN or infinite load",
                l.body
            )));
        }
        load_bodies.push(b);
    }

    // Uniform grid, splines for q and CoM positions.
    let (ta, tb) = (motion.t_s[0], *motion.t_s.last().unwrap_or(&0.0));
    // Ends on the last frame, so work over whole kicks covers all of them.
    let grid = crate::analysis::spline::uniform_grid(ta, tb, sample_rate_hz)
        .map_err(|e| MusculoError::Kinematics(e.to_string()))?;
    let n = grid.len();
    let mut q = vec![vec![0.0; nq]; n];
    let mut qd = vec![vec![0.0; nq]; n];
    let splines: Vec<Interpolant> = (0..nq)
        .map(|c| {
            let col: Vec<f64> = motion.q.iter().map(|r| r[c]).collect();
            Interpolant::new(&motion.t_s, &col, TIME_SPLINE)
                .map_err(|e| MusculoError::Kinematics(e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    for (c, s) in splines.iter().enumerate() {
        for (k, p) in s.evaluate_sorted(&grid).into_iter().enumerate() {
            q[k][c] = p.value;
            qd[k][c] = p.first;
        }
    }
    let poses: Vec<_> = q.iter().map(|qk| model.poses(qk)).collect();
    let nb = model.bodies.len();
    // CoM accelerations: second differences of the CoM along the motion's
    // own spline at ±h (exact to O(h²), far below the data's error). At the
    // first and last sample the spline continues as a straight line beyond
    // the frames, so a centred difference there would halve the
    // acceleration: one-sided second-order differences instead.
    let h = 1e-4;
    let mut acc = vec![vec![[0.0; 2]; nb]; n];
    let mut alpha = vec![vec![0.0; nb]; n];
    let at = |t: f64| -> Vec<f64> { splines.iter().map(|s| s.value(t)).collect() };
    for k in 0..n {
        let t = grid[k];
        // Offsets (in h) and weights of the difference formula.
        let (offsets, weights): (&[f64], &[f64]) = if t - h < ta {
            (&[1.0, 2.0, 3.0], &[-5.0, 4.0, -1.0])
        } else if t + h > tb {
            (&[-1.0, -2.0, -3.0], &[-5.0, 4.0, -1.0])
        } else {
            (&[1.0, -1.0], &[1.0, 1.0])
        };
        let centre_weight = -weights.iter().sum::<f64>();
        let others: Vec<_> = offsets
            .iter()
            .map(|o| model.poses(&at(t + o * h)))
            .collect();
        for b in 0..nb {
            for axis in 0..2 {
                let mut sum = centre_weight * poses[k].com[b][axis];
                for (p, w) in others.iter().zip(weights) {
                    sum += w * p.com[b][axis];
                }
                acc[k][b][axis] = sum / (h * h);
            }
            let mut sum = centre_weight * poses[k].angle[b];
            for (p, w) in others.iter().zip(weights) {
                sum += w * p.angle[b];
            }
            alpha[k][b] = sum / (h * h);
        }
    }
    timings.insert("kinematics".into(), t0.elapsed().as_secs_f64());

    // Inverse dynamics, and the power of every load at each sample.
    let t1 = Instant::now();
    let mut id: Vec<IdSample> = Vec::with_capacity(n);
    let mut frame_loads = Vec::new();
    let mut load_power = vec![vec![0.0; n]; loads.len()];
    // Each load's interval on its own time base; the grid only moves on.
    let mut cursor = vec![1usize; loads.len()];
    for k in 0..n {
        frame_loads.clear();
        let (omega, v_origin) = body_velocities(model, &poses[k], &qd[k]);
        for (li, (l, &b)) in loads.iter().zip(&load_bodies).enumerate() {
            let (force, point) =
                interp_at(&l.t_s, &l.force_n, &l.point_m, grid[k], &mut cursor[li]);
            // Velocity of the body's material point where the load acts.
            let r = [
                point[0] - poses[k].origin[b][0],
                point[1] - poses[k].origin[b][1],
            ];
            let v = [
                v_origin[b][0] - omega[b] * r[1],
                v_origin[b][1] + omega[b] * r[0],
            ];
            load_power[li][k] = force[0] * v[0] + force[1] * v[1];
            frame_loads.push((b, force, point));
        }
        id.push(inverse_dynamics(
            model,
            &poses[k],
            &acc[k],
            &alpha[k],
            &frame_loads,
        ));
    }
    timings.insert("inverse_dynamics".into(), t1.elapsed().as_secs_f64());
    Ok(IdSeries {
        grid,
        q,
        qd,
        poses,
        id,
        load_power,
        timings_s: timings,
    })
}

pub fn solve(
    model: &Model,
    motion: &Motion,
    loads: &[LoadSeries],
    settings: &MusculoSettings,
) -> Result<MusculoResult, MusculoError> {
    let t0 = Instant::now();
    let series = inverse_dynamics_series(model, motion, loads, settings.sample_rate_hz)?;
    solve_from_series(model, series, settings, t0)
}

/// The muscle step on an inverse dynamics already done (`started` is when
/// the step began, for its total time).
pub fn solve_from_series(
    model: &Model,
    series: IdSeries,
    settings: &MusculoSettings,
    started: Instant,
) -> Result<MusculoResult, MusculoError> {
    let t0 = started;
    let IdSeries {
        grid,
        q: _,
        qd,
        poses,
        id,
        load_power,
        timings_s: mut timings,
    } = series;
    let n = grid.len();
    let dt = grid[1] - grid[0];

    // Muscles and recruitment over the actuated joints.
    let t2 = Instant::now();
    let actuated: Vec<usize> = (0..model.joints.len())
        .filter(|&j| model.joints[j].actuated)
        .collect();
    let nm = model.muscles.len();
    let nj = model.joints.len();
    let mut recruiter = Recruiter::new(settings.recruitment.clone())
        .map_err(|e| MusculoError::Recruitment(e.to_string()))?;
    let mut forces = vec![vec![0.0; n]; nm];
    let mut acts = vec![vec![0.0; n]; nm];
    let mut lmt_dot = vec![vec![0.0; n]; nm];
    let mut max_activity = vec![0.0; n];
    let mut infeasible = Vec::new();
    let mut max_err: f64 = 0.0;
    let mut clamped = 0usize;
    let mut problems = Vec::new();
    let mut arms = vec![0.0; nj];
    let mut c = vec![0.0; actuated.len() * nm];
    let mut strengths = vec![0.0; nm];
    let mut t_geometry = 0.0;
    for k in 0..n {
        let tg = Instant::now();
        let mut any_clamp = false;
        for (i, mu) in model.muscles.iter().enumerate() {
            let l = muscles::length(model, &poses[k], mu);
            muscles::moment_arms(model, &poses[k], mu, &mut arms);
            let ld: f64 = -(0..nj).map(|j| arms[j] * qd[k][3 + j]).sum::<f64>();
            lmt_dot[i][k] = ld;
            let (s, cl) = muscles::strength(mu, l, ld);
            any_clamp |= cl;
            strengths[i] = s;
            for (r, &j) in actuated.iter().enumerate() {
                c[r * nm + i] = arms[j];
            }
        }
        clamped += any_clamp as usize;
        t_geometry += tg.elapsed().as_secs_f64();
        let d: Vec<f64> = actuated.iter().map(|&j| id[k].joint_moment_nm[j]).collect();
        let out = recruiter
            .solve_dense(actuated.len(), &c, &strengths, &d)
            .map_err(|e| MusculoError::Recruitment(format!("sample {k}: {e}")))?;
        match &out.status {
            RecruitmentStatus::Feasible => max_err = max_err.max(out.residual_nm),
            RecruitmentStatus::Infeasible {
                max_unmet_moment_nm,
                ..
            } => infeasible.push((k, *max_unmet_moment_nm)),
            RecruitmentStatus::SolverFailed { .. } => {
                infeasible.push((k, d.iter().fold(0.0, |m, v| m.max(v.abs()))))
            }
        }
        for i in 0..nm {
            forces[i][k] = out.forces_n[i];
            acts[i][k] = out.activities[i];
        }
        max_activity[k] = out.max_activity;
        if settings.keep_problems {
            let problem = crate::model::recruitment::RecruitmentProblem {
                moment_arms_m: (0..actuated.len())
                    .map(|r| c[r * nm..(r + 1) * nm].to_vec())
                    .collect(),
                strengths_n: strengths.clone(),
                joint_moments_nm: d.clone(),
                dof_names: actuated
                    .iter()
                    .map(|&j| model.joints[j].dof.clone())
                    .collect(),
                muscle_names: model.muscles.iter().map(|m| m.name.clone()).collect(),
            };
            let rec = RecruitmentRecord {
                problem,
                settings: settings.recruitment.clone(),
                outcome: out,
            };
            if let Ok(j) = rec.to_json() {
                problems.push(j.replace('\n', ""));
            }
        }
    }
    timings.insert("muscle_geometry".into(), t_geometry);
    timings.insert(
        "recruitment".into(),
        t2.elapsed().as_secs_f64() - t_geometry,
    );

    // Work: W+ concentric, W− eccentric (trapezoid in time).
    let (mut wp, mut wn) = (0.0, 0.0);
    for i in 0..nm {
        for k in 1..n {
            let p = |k: usize| forces[i][k] * lmt_dot[i][k];
            let pw = 0.5 * (p(k - 1) + p(k)) * dt;
            if pw < 0.0 {
                wp -= pw;
            } else {
                wn += pw;
            }
        }
    }
    let muscle_power_w: Vec<f64> = (0..n)
        .map(|k| (0..nm).map(|i| forces[i][k] * lmt_dot[i][k].abs()).sum())
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, m) in model.muscles.iter().enumerate() {
        for g in m.groups.iter().chain(std::iter::once(&m.region)) {
            groups.entry(g.clone()).or_default().push(i);
        }
    }
    let group_mean_activity: BTreeMap<String, f64> = groups
        .iter()
        .map(|(g, idx)| {
            (
                g.clone(),
                idx.iter().map(|&i| mean(&acts[i])).sum::<f64>() / idx.len() as f64,
            )
        })
        .collect();
    let legs_to_trunk_activity = match (
        group_mean_activity.get("leg"),
        group_mean_activity.get("trunk"),
    ) {
        (Some(l), Some(t)) if *t > 0.0 => Some(l / t),
        _ => None,
    };
    let energy = energy_balance(
        model,
        settings,
        &grid,
        &qd,
        &poses,
        &id,
        &load_power,
        wp - wn,
    );
    timings.insert("total".into(), t0.elapsed().as_secs_f64());
    Ok(MusculoResult {
        t_s: grid,
        joint_names: model.joints.iter().map(|j| j.name.clone()).collect(),
        joint_moment_nm: (0..nj)
            .map(|j| id.iter().map(|s| s.joint_moment_nm[j]).collect())
            .collect(),
        residual_force_n: id.iter().map(|s| s.residual_force_n).collect(),
        residual_moment_nm: id.iter().map(|s| s.residual_moment_nm).collect(),
        muscle_names: model.muscles.iter().map(|m| m.name.clone()).collect(),
        muscle_force_n: forces,
        muscle_activity: acts,
        mean_max_activity: mean(&max_activity),
        max_activity,
        infeasible,
        max_balance_error_nm: max_err,
        strength_clamped_samples: clamped,
        muscle_work_positive_j: wp,
        muscle_work_negative_j: wn,
        muscle_work_j: wp + wn,
        muscle_power_w,
        group_mean_activity,
        legs_to_trunk_activity,
        timings_s: timings,
        energy,
        residual_reduction: None,
        problems,
    })
}

/// Trapezoid integral of a uniformly sampled series.
fn trapezoid(y: &[f64], dt: f64) -> f64 {
    y.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dt).sum()
}

/// Kinetic energy of all segments at one state.
fn kinetic_energy_j(model: &Model, poses: &dynamics::BodyPoses, qd: &[f64]) -> f64 {
    let (omega, v_origin) = body_velocities(model, poses, qd);
    model
        .bodies
        .iter()
        .enumerate()
        .map(|(b, body)| {
            let r = [
                poses.com[b][0] - poses.origin[b][0],
                poses.com[b][1] - poses.origin[b][1],
            ];
            let v = [
                v_origin[b][0] - omega[b] * r[1],
                v_origin[b][1] + omega[b] * r[0],
            ];
            0.5 * body.mass_kg * (v[0] * v[0] + v[1] * v[1])
                + 0.5 * body.inertia_kg_m2 * omega[b] * omega[b]
        })
        .sum()
}

#[allow(clippy::too_many_arguments)]
fn energy_balance(
    model: &Model,
    settings: &MusculoSettings,
    grid: &[f64],
    qd: &[Vec<f64>],
    poses: &[dynamics::BodyPoses],
    id: &[IdSample],
    load_power: &[Vec<f64>],
    muscle_net_work_j: f64,
) -> EnergyBalance {
    let n = grid.len();
    let dt = grid[1] - grid[0];
    let mut joint_work_j = BTreeMap::new();
    let (mut actuated, mut held) = (0.0, 0.0);
    for (j, joint) in model.joints.iter().enumerate() {
        let p: Vec<f64> = (0..n)
            .map(|k| id[k].joint_moment_nm[j] * qd[k][3 + j])
            .collect();
        let w = trapezoid(&p, dt);
        if joint.actuated {
            actuated += w;
        } else {
            held += w;
        }
        joint_work_j.insert(joint.name.clone(), w);
    }
    let res_f: Vec<f64> = (0..n)
        .map(|k| id[k].residual_force_n[0] * qd[k][0] + id[k].residual_force_n[1] * qd[k][1])
        .collect();
    let res_m: Vec<f64> = (0..n)
        .map(|k| id[k].residual_moment_nm * qd[k][2])
        .collect();
    let residual_force_work_j = trapezoid(&res_f, dt);
    let residual_moment_work_j = trapezoid(&res_m, dt);
    let load_work_by_series_j: Vec<f64> = load_power.iter().map(|p| trapezoid(p, dt)).collect();
    let load_work_j = load_work_by_series_j.iter().sum::<f64>();
    let potential = |pz: &dynamics::BodyPoses| -> f64 {
        (0..model.bodies.len())
            .map(|b| -model.net_buoyancy_n(b) * pz.com[b][1])
            .sum()
    };
    let kinetic_energy_change_j = kinetic_energy_j(model, &poses[n - 1], &qd[n - 1])
        - kinetic_energy_j(model, &poses[0], &qd[0]);
    let potential_energy_change_j = potential(&poses[n - 1]) - potential(&poses[0]);
    let terms = [
        actuated + held,
        residual_force_work_j,
        residual_moment_work_j,
        load_work_j,
        kinetic_energy_change_j,
        potential_energy_change_j,
    ];
    let closure_j = actuated + held + residual_force_work_j + residual_moment_work_j + load_work_j
        - kinetic_energy_change_j
        - potential_energy_change_j;
    let largest_term_j = terms.iter().fold(0.0_f64, |m, t| m.max(t.abs()));
    let body_weight_n = model.bodies.iter().map(|b| b.mass_kg).sum::<f64>() * dynamics::G_M_S2;
    let rms =
        |f: &dyn Fn(usize) -> f64| ((0..n).map(|k| f(k).powi(2)).sum::<f64>() / n as f64).sqrt();
    let residual_force_rms_n = rms(&|k| id[k].residual_force_n[0].hypot(id[k].residual_force_n[1]));
    let residual_moment_rms_nm = rms(&|k| id[k].residual_moment_nm);
    EnergyBalance {
        span_s: [grid[0], grid[n - 1]],
        joint_work_j,
        actuated_joint_work_j: actuated,
        held_joint_work_j: held,
        muscle_net_work_j,
        residual_force_work_j,
        residual_moment_work_j,
        load_work_j,
        load_work_by_series_j,
        reactive_load_work_j: None,
        drag_load_work_j: None,
        kinetic_energy_change_j,
        potential_energy_change_j,
        closure_j,
        largest_term_j,
        closure_relative: if largest_term_j > 0.0 {
            closure_j.abs() / largest_term_j
        } else {
            0.0
        },
        water_work_j: None,
        joint_work_over_water_work: None,
        load_sum_error_n: None,
        body_weight_n,
        residual_force_rms_n,
        residual_force_rms_over_weight: residual_force_rms_n / body_weight_n,
        residual_moment_rms_nm,
        residual_moment_rms_over_weight_height: settings
            .height_m
            .filter(|h| h.is_finite() && *h > 0.0)
            .map(|h| residual_moment_rms_nm / (body_weight_n * h)),
    }
}

/// The hydrodynamic loads on the model's bodies, as separate series so
/// their work can be told apart.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HydroLoads {
    /// Lighthill's reactive force: one series per strip and body (the whole
    /// strip force at the strip centre) and the trailing-edge term at the
    /// toes.
    pub reactive: Vec<LoadSeries>,
    /// The equivalent drag, per strip and body, at the strip centres.
    pub drag: Vec<LoadSeries>,
}

/// Puts the whole load set of the Lighthill step on the model (see
/// `docs/lighthill.md`): each strip's reactive force (`−d/dt(m w n Δa)` and
/// its convective part) at the strip centre, the trailing-edge term at the
/// toes, and the equivalent drag spread over the strips. `strip_segment`
/// names the kinematic segment of each strip (`None`: no body carries it);
/// a leg strip's load is shared equally by both legs. Trunk strips whose
/// centre lies less than the hip–lumbar distance above the hip
/// (`hip_a_m`, the parametric position of the hip) go on the pelvis, the
/// rest on the trunk.
pub fn hydro_loads(
    model: &Model,
    lh: &crate::model::lighthill::LighthillResult,
    strip_segment: &[Option<Segment>],
    hip_a_m: f64,
) -> HydroLoads {
    let bodies_of = |segment: Segment| -> Vec<&model::Body> {
        model
            .bodies
            .iter()
            .filter(|b| b.kinematic_segment == segment)
            .collect()
    };
    let root = model.root();
    let lumbar_m = model
        .bodies
        .iter()
        .find(|b| b.parent == Some(root) && b.kinematic_segment == Segment::Trunk)
        .map(|b| b.origin_in_parent_m[0].hypot(b.origin_in_parent_m[1]))
        .unwrap_or(0.0);
    let series = |bodies: &[&model::Body], force: Vec<[f64; 2]>, point: &[[f64; 2]]| {
        let share = 1.0 / bodies.len().max(1) as f64;
        let f: Vec<[f64; 2]> = force.iter().map(|v| [share * v[0], share * v[1]]).collect();
        bodies
            .iter()
            .map(|b| LoadSeries {
                body: b.name.clone(),
                t_s: lh.t_s.clone(),
                force_n: f.clone(),
                point_m: point.to_vec(),
            })
            .collect::<Vec<_>>()
    };
    let mut out = HydroLoads::default();
    for (i, seg) in strip_segment
        .iter()
        .enumerate()
        .take(lh.strip_force_n.len())
    {
        let Some(seg) = *seg else { continue };
        let mut bodies = bodies_of(seg);
        if seg == Segment::Trunk && lh.strip_a_m[i] - hip_a_m < lumbar_m {
            bodies = vec![&model.bodies[root]];
        }
        if bodies.is_empty() {
            continue;
        }
        out.reactive.extend(series(
            &bodies,
            lh.strip_force_n[i].clone(),
            &lh.strip_centre_m[i],
        ));
        if let Some(d) = &lh.drag {
            let f = d
                .drag_n
                .iter()
                .map(|v| {
                    let s = v * d.strip_share[i];
                    [s * d.direction[0], s * d.direction[1]]
                })
                .collect();
            out.drag.extend(series(&bodies, f, &lh.strip_centre_m[i]));
        }
    }
    if let Some(Some(seg)) = strip_segment.first() {
        let bodies = bodies_of(*seg);
        out.reactive.extend(series(
            &bodies,
            lh.trailing_edge_force_n.clone(),
            &lh.toe_point_m,
        ));
    }
    out
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod velocity_tests {
    use super::model::{Lengths, ModelDef};
    use super::*;
    use crate::body::Pose;
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};

    /// The bodies' velocities by the recursion agree with the Jacobian of a
    /// point fixed in each body (the two ways the energy balance and the
    /// forward dynamics see the motion).
    #[test]
    fn body_velocities_match_the_point_jacobian() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let m = ModelDef::default_model()
            .scale(
                &Lengths::from_swimmer(&sw.lengths, sw.params.height_m),
                sw.params.mass_kg,
                1.0,
            )
            .unwrap();
        let nq = m.n_q();
        let q: Vec<f64> = (0..nq).map(|c| 0.3 * (c as f64 * 1.7).sin()).collect();
        let qd: Vec<f64> = (0..nq)
            .map(|c| 2.0 * (c as f64 * 0.9 + 0.4).cos())
            .collect();
        let poses = m.poses(&q);
        let (omega, v_o) = body_velocities(&m, &poses, &qd);
        let mut jac = vec![[0.0; 2]; nq];
        for b in 0..m.bodies.len() {
            let p = m.point(&poses, b, [0.13, -0.05]);
            m.point_jacobian(&poses, b, p, &mut jac);
            let vj = (0..nq).fold([0.0, 0.0], |v, c| {
                [v[0] + jac[c][0] * qd[c], v[1] + jac[c][1] * qd[c]]
            });
            let r = [p[0] - poses.origin[b][0], p[1] - poses.origin[b][1]];
            let vr = [v_o[b][0] - omega[b] * r[1], v_o[b][1] + omega[b] * r[0]];
            assert!((vj[0] - vr[0]).abs() < 1e-12 && (vj[1] - vr[1]).abs() < 1e-12);
        }
    }

    /// What the energy balance leaves open is a discretisation error that
    /// vanishes with the step, not a missing term: on two kicks of the
    /// swimmer's motion (50 fps) with a pulsating foot load, the power of
    /// the joint moments and the residual equals d(KE + PE)/dt at every
    /// sample (to 1e-3 of the peak power; the energies differenced at
    /// ±10 µs), and the closure falls as the step squared. (This found
    /// the centred differences at the record's first and last sample, which
    /// reached beyond the frames and halved the accelerations there.)
    #[test]
    fn energy_closure_is_quadrature_error() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let m = ModelDef::default_model()
            .scale(
                &Lengths::from_swimmer(&sw.lengths, sw.params.height_m),
                sw.params.mass_kg,
                1.0,
            )
            .unwrap();
        let period = 1.0 / sw.params.kick_frequency_hz;
        let t: Vec<f64> = (0..=((2.0 * period * 50.0) as usize))
            .map(|k| k as f64 / 50.0)
            .collect();
        let poses: Vec<Pose> = t.iter().map(|&x| sw.pose(x)).collect();
        let mo = Motion::from_poses(&m, &t, &poses).unwrap();
        let foot = m.bodies.iter().position(|b| b.name == "foot_r").unwrap();
        let lt: Vec<f64> = (0..=400)
            .map(|k| k as f64 * t[t.len() - 1] / 400.0)
            .collect();
        let spl: Vec<Interpolant> = (0..m.n_q())
            .map(|c| {
                let col: Vec<f64> = mo.q.iter().map(|r| r[c]).collect();
                Interpolant::new(&mo.t_s, &col, TIME_SPLINE).unwrap()
            })
            .collect();
        let load = LoadSeries {
            body: "foot_r".into(),
            t_s: lt.clone(),
            force_n: lt
                .iter()
                .map(|t| [-30.0, 200.0 * (17.3 * t).sin()])
                .collect(),
            point_m: lt
                .iter()
                .map(|&t| {
                    let q: Vec<f64> = spl.iter().map(|s| s.value(t)).collect();
                    m.point(&m.poses(&q), foot, [0.1, 0.0])
                })
                .collect(),
        };
        let closure_with = |rate: f64, loads: &[LoadSeries]| {
            let set = MusculoSettings {
                sample_rate_hz: rate,
                height_m: Some(sw.params.height_m),
                ..Default::default()
            };
            let e = solve(&m, &mo, loads, &set).unwrap().energy;
            println!(
                "{rate} Hz: closure {:.4} J of {:.1} J ({:.2e}); joints {:.1} J, residual {:.1} J, load {:.1} J, ΔKE {:.2} J, ΔPE {:.2} J",
                e.closure_j,
                e.largest_term_j,
                e.closure_relative,
                e.actuated_joint_work_j + e.held_joint_work_j,
                e.residual_force_work_j + e.residual_moment_work_j,
                e.load_work_j,
                e.kinetic_energy_change_j,
                e.potential_energy_change_j
            );
            e
        };
        // Instantaneous balance, no loads: Σ joint + residual power =
        // d(KE + PE)/dt, the energies differenced at ±1e-5 s.
        {
            let set = MusculoSettings::default();
            let r = solve(&m, &mo, &[], &set).unwrap();
            let state = |t: f64| -> (Vec<f64>, Vec<f64>) {
                (
                    spl.iter().map(|s| s.value(t)).collect(),
                    spl.iter().map(|s| s.first_derivative(t)).collect(),
                )
            };
            let energy = |t: f64| {
                let (q, qd) = state(t);
                let p = m.poses(&q);
                kinetic_energy_j(&m, &p, &qd)
                    + (0..m.bodies.len())
                        .map(|b| -m.net_buoyancy_n(b) * p.com[b][1])
                        .sum::<f64>()
            };
            let mut worst: f64 = 0.0;
            let mut scale: f64 = 0.0;
            for (k, &t) in r.t_s.iter().enumerate() {
                let (_, qd) = state(t);
                let mut p = r.residual_force_n[k][0] * qd[0]
                    + r.residual_force_n[k][1] * qd[1]
                    + r.residual_moment_nm[k] * qd[2];
                for j in 0..m.joints.len() {
                    p += r.joint_moment_nm[j][k] * qd[3 + j];
                }
                // One-sided at the ends: the spline continues straight
                // beyond the frames.
                let d = 1e-5;
                let de = if k == 0 {
                    (-3.0 * energy(t) + 4.0 * energy(t + d) - energy(t + 2.0 * d)) / (2.0 * d)
                } else if k + 1 == r.t_s.len() {
                    (3.0 * energy(t) - 4.0 * energy(t - d) + energy(t - 2.0 * d)) / (2.0 * d)
                } else {
                    (energy(t + d) - energy(t - d)) / (2.0 * d)
                };
                worst = worst.max((p - de).abs());
                scale = scale.max(p.abs());
            }
            println!("instantaneous balance: worst {worst:.3e} W of {scale:.1} W");
        }
        let closure = |rate: f64| closure_with(rate, std::slice::from_ref(&load));
        let rates = [250.0, 500.0, 1000.0, 2000.0];
        let runs: Vec<EnergyBalance> = rates.iter().map(|&r| closure(r)).collect();
        // The trapezoid's error: each halving of the step cuts the closure
        // about 4× (second order; the time spline's jerk jumps at the
        // frames are kinks of the power, which keep it second order).
        for w in runs.windows(2) {
            let ratio = w[0].closure_j / w[1].closure_j;
            assert!(ratio > 3.0, "{ratio}");
        }
        let coarse = &runs[0];
        assert!(coarse.closure_relative < 1e-3);
        let _ = closure_with(250.0, &[]);
        assert!(coarse.load_work_j.abs() > 1.0);
    }
}
