//! A dynamically consistent virtual swimmer: the forward simulation of the
//! solver's own planar body (the musculoskeletal model's segments, lengths,
//! masses and inertias, de Leva 1996, scaled to the athlete) with a free root
//! (hip position x, z and pelvis rotation), its joints driven by the torques
//! that make them follow the `t1`/`t2` joint-angle targets of
//! [`super::swimmer`], moving in still water under the loads the solver
//! applies:
//!
//! - gravity and buoyancy of each segment at its centre of mass (eq. 4.1–4.2);
//! - Lighthill's (1971) reactive force per unit length on the strips of the
//!   solver's strip body (same strips, same depth profile),
//!   `f = −(∂/∂t − ∂/∂a u)(m w n)`: the rate of change of the water's normal
//!   momentum `m w n` beside each strip and its convective part, the
//!   derivative along the body of `u m w n` (flux at the strip ends: the
//!   point's, with the tangent bisecting the strips', `u m w n` of the toes at the trailing edge,
//!   zero at the finger tips as in eq. 4.10); plus the trailing-edge force
//!   `½ m w² τ` at the toe tip. Summed over the body this is exactly eq. 4.10,
//!   the T(t), Q(t) the solver reports. The part `−m (a·n) n` depends on the
//!   accelerations, so the strips' added mass `m Δa n nᵀ` sits in the mass
//!   matrix;
//! - an equivalent drag (thesis eq. 5.1), `D = ½ ρ U|U| S C_D` against the
//!   hip's forward velocity U (the tow line's), along −x, spread over the
//!   strips' centres by planform area `s Δa` as the solver spreads it,
//!   with the thesis's frontal area `S` = kick amplitude × breadth at the
//!   pelvis, and `C_D` chosen as the thesis chose it: the value at which the
//!   simulated swimmer's mean speed equals the trial's speed
//!   ([`SwimmerParams::mean_velocity_m_s`]) within 0.003 m/s (a secant
//!   iteration on whole simulations, see [`calibrate_drag`]).
//!
//! The joints follow their targets exactly (computed-torque control with
//! perfect tracking): the joint angles, rates and accelerations are the
//! analytic targets, the root's three equations of motion are integrated
//! (classical RK4, 1 kHz), and the joint torques are what the Newton–Euler
//! inverse dynamics of the model needs for the resulting motion and loads.
//! They are the ground truth of the whole chain: poses, root motion, joint
//! torques, joint power and work.
//!
//! The swimmer's depth and mean pitch are not held by the joint targets
//! alone: the model is unstable in pitch and the kick turns it by itself
//! (see [`Steering`]). A known steering moment on the pelvis holds them; it
//! is recorded with the truth, and the inverse dynamics must find it as the
//! residual moment at the root (the residual force stays zero).

use super::swimmer::{SwimmerParams, VirtualSwimmer};
use crate::body::{JointAngles, Landmark, Pose, joint_angles_from_segments};
use crate::model::musculoskeletal::dynamics::inverse_dynamics;
use mechanics::dot;
use std::f64::consts::FRAC_PI_2;
use std::sync::{Arc, Mutex};
use thiserror::Error;

mod dynamics;
mod mechanics;

pub use dynamics::calibrate_drag;
use dynamics::{Ctx, initial_state, pitch_reference};
pub use mechanics::{Eval, Mechanics};

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ForwardError {
    #[error("forward swimmer model: {0}")]
    Model(String),
    #[error("forward simulation diverged at t = {t_s:.3} s")]
    Diverged { t_s: f64 },
    #[error("drag calibration did not converge: mean speed {speed_m_s:.3} m/s for C_D {cd:.4}")]
    Calibration { cd: f64, speed_m_s: f64 },
    #[error(
        "the full truth is kept up to t = {kept_to_s:.3} s only (ForwardSettings::truth_kept_s); asked up to {asked_s:.3} s"
    )]
    NotKept { asked_s: f64, kept_to_s: f64 },
}

/// Integration and control settings, SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct ForwardSettings {
    /// RK4 step and sampling interval of the stored trajectory.
    pub step_s: f64,
    /// Simulated before the swimmer's time zero, so that the start-up
    /// transient (surge time constant ≈ 1 s) has died out by t = 0.
    pub settle_s: f64,
    /// Equivalent drag coefficient; `None` calibrates it to the trial's speed.
    pub drag_cd: Option<f64>,
    /// Depth and pitch control on (see the module docs).
    pub steering: bool,
    pub steer: Steering,
    /// Lighthill's reactive loads on (off: the body in a vacuum with drag,
    /// a check of the mechanics).
    pub reactive: bool,
    /// The full ground truth (torques, powers, ≈ 0.6 kB a step) is kept
    /// for this long from the start of the settling run, seconds: the
    /// tests' and benches' runs are shorter. The demo rig runs for hours in
    /// real time, and kept everything (0.6 MB a second) before.
    pub truth_kept_s: f64,
    /// The root's path (48 bytes a step), which every reader needs, is kept
    /// for this long from the start (the IMU simulators replay the swim
    /// from its start in each run) ...
    pub root_head_s: f64,
    /// ... and for this long behind the newest step (the tow line and the
    /// camera read now), seconds.
    pub root_tail_s: f64,
}

impl Default for ForwardSettings {
    fn default() -> Self {
        Self {
            step_s: 1e-3,
            settle_s: 8.0,
            drag_cd: None,
            steering: true,
            steer: Steering::default(),
            reactive: true,
            truth_kept_s: 60.0,
            root_head_s: 330.0,
            root_tail_s: 120.0,
        }
    }
}
/// The steering. The body of Lighthill's theory is unstable in pitch (the
/// Munk moment of the broad chest against the small trailing-edge fin of the
/// feet), and the kick's non-reciprocal joint motion turns the body by
/// itself (in a vacuum ≈ 0.25 rad per kick: the falling-cat effect). A
/// swimmer steers with head, hands and trunk; steering with the arms alone
/// (a shoulder offset) was tried and could not hold this model. The
/// simulated swimmer is therefore held by a known moment on the pelvis, a
/// PID on the body's mean orientation (the inertia-weighted mean of the
/// segment angles without the arms) towards a reference that a PI loop on
/// the hip's depth sets. It is an external load the truth records; the
/// inverse dynamics must find it as the residual moment at the root.
///
/// The orientation and depth signals pass notches at the kick frequency and
/// its second and third harmonics before the PID: the body pitches and
/// heaves with every kick, and a moment that follows that pitching does
/// work on every kick (−27 J and +175 J over 10 kicks of t1 and t2 without
/// the notches, 0 J with them). The moment left is the swimmer's trim, a
/// near-constant 52 N·m (t1) and 47 N·m (t2), and the joints alone do the
/// work the water takes (`tests/forward.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steering {
    /// Moment per radian of orientation error, per rad/s, per radian-second.
    pub k_pitch: f64,
    pub k_rate_s: f64,
    pub k_pitch_int_s: f64,
    /// Orientation reference per metre of depth error, and per metre-second.
    pub k_depth_rad_m: f64,
    pub k_depth_int_rad_m_s: f64,
    pub depth_limit_rad: f64,
    /// Time constant of each of the orientation's two low-pass stages, s.
    pub filter_s: f64,
    /// Quality factor of the notches at the kick frequency and twice it
    /// (0: no notches).
    pub notch_q: f64,
}

impl Default for Steering {
    fn default() -> Self {
        Self {
            k_pitch: 300.0,
            k_rate_s: 120.0,
            k_pitch_int_s: 50.0,
            k_depth_rad_m: 0.6,
            k_depth_int_rad_m_s: 0.1,
            depth_limit_rad: 0.5,
            filter_s: 0.08,
            notch_q: 2.0,
        }
    }
}

/// Integrator state: root q, q̇, and the steering (the orientation's two
/// low-pass stages, the integrals of the depth and orientation errors).
type State = [f64; 16];

/// One stored sample of the ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSample {
    pub t_s: f64,
    /// Full model coordinates (root x, z, rotation; joints).
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
    /// Joint torques per model joint (flexion positive), N·m.
    pub joint_moment_nm: Vec<f64>,
    /// Σ M_j θ̇_j, W.
    pub joint_power_w: f64,
    /// Power of the hydrodynamic loads on the body (reactive + drag), W.
    pub hydro_power_w: f64,
    /// Power of gravity and buoyancy, W.
    pub gravity_power_w: f64,
    pub kinetic_energy_j: f64,
    /// Reactive force of the water (thrust forward, side force up), N.
    pub thrust_n: f64,
    pub side_force_n: f64,
    pub drag_n: f64,
    pub wake_power_w: f64,
    /// Residual of the inverse dynamics at the root (a check: ≈ 0).
    pub residual_force_n: [f64; 2],
    pub residual_moment_nm: f64,
    /// The steering moment on the pelvis (see [`Steering`]), N·m.
    pub steering_moment_nm: f64,
    /// Its power, W.
    pub steering_power_w: f64,
}

/// The simulation, extended on demand.
#[derive(Debug)]
struct Run {
    t_s: f64,
    y: State,
    /// Steps simulated so far (step k is at `−settle_s + k·h`).
    steps: usize,
    /// The full truth of steps `0..samples.len()`.
    samples: Vec<TruthSample>,
    /// The root (x, z, rotation; rates) of steps `0..head.len()` ...
    head: Vec<RootState>,
    /// ... and of steps `tail_first..tail_first + tail.len()`.
    tail: std::collections::VecDeque<RootState>,
    tail_first: usize,
}

/// Root position (x, z, rotation) and rates at one step.
type RootState = [f64; 6];

impl Run {
    fn root(&self, step: usize) -> Option<&RootState> {
        self.head.get(step).or_else(|| {
            step.checked_sub(self.tail_first)
                .and_then(|k| self.tail.get(k))
        })
    }
}

/// The forward-simulated swimmer: a trajectory from `−settle_s`, extended in
/// whole seconds as later times are asked for. Deterministic: the same
/// parameters give the same samples whatever order the times are asked in.
#[derive(Debug)]
pub struct ForwardSwimmer {
    pub mech: Mechanics,
    pub settings: ForwardSettings,
    pub drag_cd: f64,
    targets: VirtualSwimmer,
    pitch_ref: f64,
    /// The hip's x at t = 0: the pool frame's origin (kept apart from the
    /// trajectory, whose start is dropped after `history_s`).
    x0_m: f64,
    run: Mutex<Run>,
}

/// Joint targets (value, rate, acceleration) as model coordinates.
fn joint_targets(
    mech: &Mechanics,
    targets: &VirtualSwimmer,
    t_s: f64,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (a, ad, add) = targets.target_rates(t_s);
    (mech.joint_q(&a), mech.joint_q(&ad), mech.joint_q(&add))
}

impl ForwardSwimmer {
    pub fn new(params: &SwimmerParams, settings: ForwardSettings) -> Result<Self, ForwardError> {
        let mech = Mechanics::new(params)?;
        let targets = VirtualSwimmer::prescribed(params.clone());
        let drag_cd = match settings.drag_cd {
            Some(cd) => cd,
            None => calibrate_drag(params, &settings)?.0,
        };
        let y = initial_state(
            &mech,
            &targets,
            params,
            -settings.settle_s,
            settings.reactive,
        );
        let pitch_ref = pitch_reference(&mech, &targets);
        let mut fs = Self {
            mech,
            drag_cd,
            pitch_ref,
            targets,
            x0_m: 0.0,
            run: Mutex::new(Run {
                t_s: -settings.settle_s,
                y,
                steps: 0,
                samples: Vec::new(),
                head: Vec::new(),
                tail: std::collections::VecDeque::new(),
                tail_first: 0,
            }),
            settings,
        };
        fs.ensure(0.0)?;
        fs.x0_m = fs.hip_m(0.0)[0];
        Ok(fs)
    }

    pub fn params(&self) -> &SwimmerParams {
        &self.targets.params
    }

    fn ctx(&self) -> Ctx<'_> {
        Ctx {
            mech: &self.mech,
            targets: &self.targets,
            cd: self.drag_cd,
            steering: self.settings.steering,
            steer: self.settings.steer,
            reactive: self.settings.reactive,
            pitch_ref: self.pitch_ref,
        }
    }

    fn ensure(&self, t_s: f64) -> Result<(), ForwardError> {
        let mut run = self.run.lock().unwrap_or_else(|e| e.into_inner());
        let h = self.settings.step_s;
        let ctx = self.ctx();
        let steps_in = |d_s: f64| ((d_s / h).ceil() as usize).max(2);
        let (full_n, head_n, tail_n) = (
            steps_in(self.settings.truth_kept_s),
            steps_in(self.settings.root_head_s),
            steps_in(self.settings.root_tail_s),
        );
        while run.t_s < t_s + 2.0 * h {
            // Chunks of 20 ms: every step is the same whoever asks, and a
            // reader in real time (the DAQ box at 1 kHz, the camera) waits
            // a millisecond or two per chunk rather than tens once a second.
            let n = ((0.02 / h).round() as usize).max(1);
            for _ in 0..n {
                let step = run.steps;
                let t = -self.settings.settle_s + step as f64 * h;
                let y = run.y;
                let sample = self.sample(&ctx, t, &y);
                if !sample.q.iter().all(|v| v.is_finite()) || sample.q[1].abs() > 50.0 {
                    return Err(ForwardError::Diverged { t_s: t });
                }
                let root = [
                    sample.q[0],
                    sample.q[1],
                    sample.q[2],
                    sample.qd[0],
                    sample.qd[1],
                    sample.qd[2],
                ];
                if step < head_n {
                    run.head.push(root);
                }
                run.tail.push_back(root);
                if run.tail.len() > tail_n {
                    run.tail.pop_front();
                    run.tail_first += 1;
                }
                if step < full_n {
                    run.samples.push(sample);
                }
                run.steps += 1;
                run.y = ctx.rk4(t, &y, h);
                run.t_s = t + h;
            }
        }
        Ok(())
    }

    fn sample(&self, ctx: &Ctx, t_s: f64, y: &State) -> TruthSample {
        let (q, qd, mut qdd) = ctx.coordinates(t_s, y);
        let e = self.mech.eval(
            &q,
            &qd,
            &qdd,
            self.drag_cd,
            self.settings.reactive,
            ctx.pitch_moment(t_s, y),
            true,
        );
        qdd[..3].copy_from_slice(&e.root_acc);
        let m = &self.mech.model;
        let poses = e.poses.as_ref().expect("full evaluation has poses");
        let id = inverse_dynamics(m, poses, &e.com_acc, &e.ang_acc, &e.loads);
        let joint_power_w = (0..m.joints.len())
            .map(|j| id.joint_moment_nm[j] * qd[3 + j])
            .sum();
        let gravity_power_w = (0..m.bodies.len())
            .map(|b| m.net_buoyancy_n(b) * e.com_vel[b][1])
            .sum();
        let kinetic_energy_j = m
            .bodies
            .iter()
            .enumerate()
            .map(|(b, body)| {
                0.5 * body.mass_kg * dot(e.com_vel[b], e.com_vel[b])
                    + 0.5 * body.inertia_kg_m2 * e.ang_vel[b] * e.ang_vel[b]
            })
            .sum();
        TruthSample {
            t_s,
            joint_moment_nm: id.joint_moment_nm,
            joint_power_w,
            hydro_power_w: e.load_power_w.iter().sum(),
            gravity_power_w,
            kinetic_energy_j,
            thrust_n: e.reactive_n[0],
            side_force_n: e.reactive_n[1],
            drag_n: e.drag_n,
            wake_power_w: e.wake_power_w,
            residual_force_n: id.residual_force_n,
            residual_moment_nm: id.residual_moment_nm,
            steering_moment_nm: ctx.pitch_moment(t_s, y),
            steering_power_w: ctx.pitch_moment(t_s, y) * y[5],
            q,
            qd,
            qdd,
        }
    }

    /// Every full sample kept (what a diverged run reached, within
    /// `truth_kept_s`).
    pub fn samples_so_far(&self) -> Vec<TruthSample> {
        self.run
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .samples
            .clone()
    }

    /// The stored samples over `[a, b]` (extending the run if needed); an
    /// error beyond `truth_kept_s`.
    pub fn samples(&self, a_s: f64, b_s: f64) -> Result<Vec<TruthSample>, ForwardError> {
        let kept_to_s = -self.settings.settle_s + self.settings.truth_kept_s;
        if b_s > kept_to_s {
            return Err(ForwardError::NotKept {
                asked_s: b_s,
                kept_to_s,
            });
        }
        self.ensure(b_s)?;
        let run = self.run.lock().unwrap_or_else(|e| e.into_inner());
        Ok(run
            .samples
            .iter()
            .filter(|s| s.t_s >= a_s - 1e-9 && s.t_s <= b_s + 1e-9)
            .cloned()
            .collect())
    }

    /// Root state (x, z, rotation; rates) and the steering offset at `t_s`:
    /// cubic Hermite between the stored samples (exact to O(h⁴)).
    fn root_at(&self, t_s: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let h = self.settings.step_s;
        let t0 = -self.settings.settle_s;
        let t = t_s.max(t0);
        if self.ensure(t).is_err() {
            // A diverged run has no later truth: hold the last sample.
            let run = self.run.lock().unwrap_or_else(|e| e.into_inner());
            let s = run.tail.back().expect("a run has samples");
            return ([s[0], s[1], s[2]], [s[3], s[4], s[5]], [0.0; 3]);
        }
        let run = self.run.lock().unwrap_or_else(|e| e.into_inner());
        let k = (((t - t0) / h).floor() as usize).min(run.steps - 2);
        // Between the head and the tail (a reader far behind real time):
        // the oldest pair of the tail, a still rather than a panic.
        let (k, a, b) = match (run.root(k), run.root(k + 1)) {
            (Some(a), Some(b)) => (k, *a, *b),
            _ => (run.tail_first, run.tail[0], run.tail[1]),
        };
        let a_t = t0 + k as f64 * h;
        let s = ((t - a_t) / h).clamp(0.0, 1.0);
        let (h00, h10, h01, h11) = (
            (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s),
            s * (1.0 - s) * (1.0 - s),
            s * s * (3.0 - 2.0 * s),
            s * s * (s - 1.0),
        );
        let (d00, d10, d01, d11) = (
            6.0 * s * s - 6.0 * s,
            3.0 * s * s - 4.0 * s + 1.0,
            6.0 * s - 6.0 * s * s,
            3.0 * s * s - 2.0 * s,
        );
        let mut p = [0.0; 3];
        let mut v = [0.0; 3];
        for c in 0..3 {
            let (aq, ad, bq, bd) = (a[c], a[c + 3], b[c], b[c + 3]);
            p[c] = h00 * aq + h10 * h * ad + h01 * bq + h11 * h * bd;
            v[c] = (d00 * aq + d01 * bq) / h + d10 * ad + d11 * bd;
        }
        (p, v, [0.0; 3])
    }

    /// Joint angles (swimmer convention) at `t_s`, pelvic pitch from the
    /// simulated root.
    pub fn joint_angles(&self, t_s: f64) -> JointAngles {
        let (p, _, st) = self.root_at(t_s);
        let _ = st;
        let mut j = self.targets.joint_angles(t_s);
        // Motion::from_poses: root rotation = −π/2 − pelvic pitch.
        j.pelvic_pitch = -FRAC_PI_2 - p[2];
        j
    }

    /// The hip's x at t = 0, the pool frame's origin, m.
    pub fn origin_x_m(&self) -> f64 {
        self.x0_m
    }

    /// The hip (root origin) position, m.
    pub fn hip_m(&self, t_s: f64) -> [f64; 2] {
        let (p, _, _) = self.root_at(t_s);
        [p[0], p[1]]
    }

    /// The hip's forward velocity (the tow line), m/s.
    pub fn hip_velocity_m_s(&self, t_s: f64) -> [f64; 2] {
        let (_, v, _) = self.root_at(t_s);
        [v[0], v[1]]
    }

    /// The landmarks at `t_s`, with the pool's x origin where the hip is at
    /// t = 0 (as the prescribed swimmer's: the camera and the tow line
    /// start there; the settling run before it is not in the pool frame).
    pub fn pose(&self, t_s: f64) -> Pose {
        let j = self.joint_angles(t_s);
        let hip = self.hip_m(t_s);
        self.targets.pose_from(&j, [hip[0] - self.x0_m, hip[1]])
    }
}

/// A process-wide cache: the camera, the DAQ and the IMUs each build the
/// swimmer from the same parameters and share one simulation.
pub fn shared(params: &SwimmerParams) -> Result<Arc<ForwardSwimmer>, ForwardError> {
    static CACHE: Mutex<Vec<(SwimmerParams, Arc<ForwardSwimmer>)>> = Mutex::new(Vec::new());
    let mut c = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, f)) = c.iter().find(|(p, _)| p == params) {
        return Ok(f.clone());
    }
    let f = Arc::new(ForwardSwimmer::new(params, ForwardSettings::default())?);
    c.push((params.clone(), f.clone()));
    if c.len() > 8 {
        c.remove(0);
    }
    Ok(f)
}

/// Landmark poses of the truth at the given times (for tests and benches).
pub fn poses_at(fs: &ForwardSwimmer, t_s: &[f64]) -> Vec<Pose> {
    t_s.iter().map(|&t| fs.pose(t)).collect()
}

/// The swimmer convention's joint angles from a pose (a check on the pose).
pub fn pose_joint_angles(p: &Pose) -> JointAngles {
    use crate::body::SegmentAngles;
    let dir = |a: Landmark, b: Landmark| {
        let (pa, pb) = (p.get(a), p.get(b));
        (pb[1] - pa[1]).atan2(pb[0] - pa[0]) + FRAC_PI_2
    };
    joint_angles_from_segments(&SegmentAngles {
        foot: dir(Landmark::Ankle, Landmark::ToeTip),
        shank: dir(Landmark::Knee, Landmark::Ankle),
        thigh: dir(Landmark::Hip, Landmark::Knee),
        pelvis: dir(Landmark::PelvisLower, Landmark::PelvisUpper),
        trunk: dir(Landmark::Hip, Landmark::Shoulder),
        arm: dir(Landmark::Shoulder, Landmark::Wrist),
        hand: dir(Landmark::Wrist, Landmark::Fingertip),
    })
}
