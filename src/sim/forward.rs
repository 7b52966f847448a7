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

use super::swimmer::{
    Joint, JointAngles, Landmark, Pose, SwimmerParams, VirtualSwimmer, joint_angles_from_segments,
};
use crate::model::body::BodyModel;
use crate::model::lighthill::{WATER_DENSITY_KG_M3, added_mass_kg_m};
use crate::model::musculoskeletal::dynamics::{BodyPoses, inverse_dynamics};
use crate::model::musculoskeletal::model::{Lengths, Model, ModelDef};
use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::{Arc, Mutex};
use thiserror::Error;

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

/// One strip of the strip body, fixed in one model body.
#[derive(Debug, Clone)]
struct Strip {
    body: usize,
    /// The same strip on the other leg (loads shared equally), if a leg.
    twin: Option<usize>,
    centre_local_m: [f64; 2],
    /// Toe-to-head tangent in the body frame.
    tangent_local: [f64; 2],
    length_m: f64,
    mass_kg_m: f64,
    /// Share of the drag: planform area s Δa over the body's.
    drag_share: f64,
}

/// The swimmer's mechanics: the model and its strips.
#[derive(Debug, Clone)]
pub struct Mechanics {
    pub model: Model,
    strips: Vec<Strip>,
    foot: usize,
    foot_twin: Option<usize>,
    toe_local_m: [f64; 2],
    tail_mass_kg_m: f64,
    /// Added mass per length at each point between strips (the breadth
    /// there), for the convective flux.
    point_mass_kg_m: Vec<f64>,
    /// Thesis eq. 5.1's frontal area, m².
    pub drag_area_m2: f64,
    /// Each model joint's target.
    joint_of: Vec<Joint>,
    rho: f64,
    /// The steering's orientation measure: weights on (root rotation,
    /// joints) of the inertia-weighted mean segment angle without the arms.
    pitch_weights: Vec<f64>,
}

#[inline]
fn rot(a: f64, p: [f64; 2]) -> [f64; 2] {
    let (s, c) = a.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}
#[inline]
fn perp(p: [f64; 2]) -> [f64; 2] {
    [-p[1], p[0]]
}
#[inline]
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
#[inline]
fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}
#[inline]
fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
#[inline]
fn scale(k: f64, a: [f64; 2]) -> [f64; 2] {
    [k * a[0], k * a[1]]
}

/// Everything one evaluation of the equations of motion computes.
#[derive(Debug, Clone, Default)]
pub struct Eval {
    pub root_acc: [f64; 3],
    pub poses: Option<BodyPoses>,
    /// CoM acceleration and angular acceleration per body.
    pub com_acc: Vec<[f64; 2]>,
    pub com_vel: Vec<[f64; 2]>,
    pub ang_acc: Vec<f64>,
    pub ang_vel: Vec<f64>,
    /// Hydrodynamic point loads (body, force, point), legs split in halves.
    pub loads: Vec<(usize, [f64; 2], [f64; 2])>,
    /// Power of each load (same order), W.
    pub load_power_w: Vec<f64>,
    /// Total reactive force of the water (T, Q), N.
    pub reactive_n: [f64; 2],
    pub drag_n: f64,
    /// ½ m w² u at the toes (the solver's wake power), W.
    pub wake_power_w: f64,
}

impl Mechanics {
    pub fn new(params: &SwimmerParams) -> Result<Self, ForwardError> {
        let lengths = super::swimmer::SegmentLengths::from_height(params.height_m);
        let model = ModelDef::default_model()
            .scale(
                &Lengths::from_swimmer(&lengths, params.height_m),
                params.mass_kg,
                1.0,
            )
            .map_err(ForwardError::Model)?;
        let body_model = BodyModel::default_model();
        let body = body_model.strip_body(&lengths, params.height_m);
        let find = |name: &str| {
            model
                .bodies
                .iter()
                .position(|b| b.name == name)
                .ok_or_else(|| ForwardError::Model(format!("no body '{name}' in the model")))
        };
        let ja = body.joint_a_m;
        let mut strips = Vec::new();
        for seg in &body.segments {
            // (body, twin, a at the body's origin, +1 if a grows along the axis)
            let (b, twin, a_origin, along) = match seg.name.as_str() {
                "foot" => (find("foot_r")?, Some(find("foot_l")?), ja[1], -1.0),
                "shank" => (find("shank_r")?, Some(find("shank_l")?), ja[2], -1.0),
                "thigh" => (find("thigh_r")?, Some(find("thigh_l")?), ja[3], -1.0),
                "trunk" => (find("trunk")?, None, ja[3], 1.0),
                "upper_arm" | "forearm" => (find("arms")?, None, ja[4], 1.0),
                "hand" => (find("hands")?, None, ja[6], 1.0),
                o => return Err(ForwardError::Model(format!("unknown strip segment '{o}'"))),
            };
            let axis = model.bodies[b].axis;
            for i in seg.strips() {
                let (a0, a1) = (body.a_m[i], body.a_m[i + 1]);
                let d = along * ((a0 + a1) / 2.0 - a_origin);
                strips.push(Strip {
                    body: b,
                    twin,
                    centre_local_m: scale(d, axis),
                    tangent_local: scale(along, axis),
                    length_m: a1 - a0,
                    drag_share: (a1 - a0) * (body.depth_m[i] + body.depth_m[i + 1]) / 2.0,
                    mass_kg_m: added_mass_kg_m(
                        (body.depth_m[i] + body.depth_m[i + 1]) / 2.0,
                        WATER_DENSITY_KG_M3,
                    ),
                });
            }
        }
        let planform: f64 = strips.iter().map(|s| s.drag_share).sum();
        for s in &mut strips {
            s.drag_share /= planform;
        }
        let foot = find("foot_r")?;
        let toe_local_m = scale(model.bodies[foot].length_m, model.bodies[foot].axis);
        let joint_of = model
            .joints
            .iter()
            .map(|j| {
                let d = j.dof.as_str();
                Ok(if d.starts_with("hip") {
                    Joint::Hip
                } else if d.starts_with("knee") {
                    Joint::Knee
                } else if d.starts_with("ankle") {
                    Joint::Ankle
                } else if d.starts_with("pelvis_thorax") {
                    Joint::PelvisThorax
                } else if d.starts_with("shoulder") {
                    Joint::Shoulder
                } else if d.starts_with("wrist") {
                    Joint::Wrist
                } else {
                    return Err(ForwardError::Model(format!("no target for joint '{d}'")));
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let hip_breadth = body_model.depth_at(ja[3], &ja, params.height_m);
        let pitch_weights = orientation_weights(&model, &strips);
        Ok(Self {
            pitch_weights,
            foot,
            foot_twin: Some(find("foot_l")?),
            toe_local_m,
            tail_mass_kg_m: added_mass_kg_m(body.depth_m[0], WATER_DENSITY_KG_M3),
            point_mass_kg_m: body
                .depth_m
                .iter()
                .map(|&d| added_mass_kg_m(d, WATER_DENSITY_KG_M3))
                .collect(),
            drag_area_m2: params.kick_amplitude_m * hip_breadth,
            strips,
            model,
            joint_of,
            rho: WATER_DENSITY_KG_M3,
        })
    }

    pub fn n_joints(&self) -> usize {
        self.model.joints.len()
    }

    /// The model's joint coordinates from swimmer-convention angles.
    pub fn joint_q(&self, j: &JointAngles) -> Vec<f64> {
        self.joint_of.iter().map(|&k| j.get(k)).collect()
    }

    /// Equations of motion at one instant: the root's accelerations for
    /// prescribed joint motion, and (if `full`) every load and acceleration.
    /// `q`, `qd`, `qdd` are full model coordinates; `qdd[0..3]` is ignored.
    // The loads' switches ride along with the state; a struct for them would
    // only rename the arguments.
    #[allow(clippy::too_many_arguments)]
    pub fn eval(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        cd: f64,
        reactive: bool,
        root_moment_nm: f64,
        full: bool,
    ) -> Eval {
        let on = if reactive { 1.0 } else { 0.0 };
        let m = &self.model;
        let nb = m.bodies.len();
        let mut angle = vec![0.0; nb];
        let mut omega = vec![0.0; nb];
        let mut omega_dot0 = vec![0.0; nb];
        let mut origin = vec![[0.0; 2]; nb];
        let mut v_origin = vec![[0.0; 2]; nb];
        let mut a_origin0 = vec![[0.0; 2]; nb];
        for (i, b) in m.bodies.iter().enumerate() {
            match (b.parent, b.joint) {
                (Some(p), Some(j)) => {
                    let s = m.joints[j].sign;
                    let g = rot(angle[p], b.origin_in_parent_m);
                    origin[i] = add(origin[p], g);
                    v_origin[i] = add(v_origin[p], scale(omega[p], perp(g)));
                    a_origin0[i] = add(
                        a_origin0[p],
                        sub(scale(omega_dot0[p], perp(g)), scale(omega[p] * omega[p], g)),
                    );
                    angle[i] = angle[p] + s * q[3 + j];
                    omega[i] = omega[p] + s * qd[3 + j];
                    omega_dot0[i] = omega_dot0[p] + s * qdd[3 + j];
                }
                _ => {
                    angle[i] = q[2];
                    omega[i] = qd[2];
                    origin[i] = [q[0], q[1]];
                    v_origin[i] = [qd[0], qd[1]];
                }
            }
        }
        let root_o = [q[0], q[1]];
        // A point fixed in body b: position, velocity, acceleration for zero
        // root acceleration.
        let point = |b: usize, local: [f64; 2]| {
            let g = rot(angle[b], local);
            let p = add(origin[b], g);
            let v = add(v_origin[b], scale(omega[b], perp(g)));
            let a0 = add(
                a_origin0[b],
                sub(scale(omega_dot0[b], perp(g)), scale(omega[b] * omega[b], g)),
            );
            (p, v, a0)
        };
        // Root rows: J = [e_x, e_z, perp(p − o)].
        let jac = |p: [f64; 2]| [[1.0, 0.0], [0.0, 1.0], perp(sub(p, root_o))];
        let mut mm = [[0.0; 3]; 3];
        let mut rhs = [0.0; 3];
        let mut com = vec![[0.0; 2]; nb];
        let mut com_v = vec![[0.0; 2]; nb];
        let mut com_a0 = vec![[0.0; 2]; nb];
        for (b, body) in m.bodies.iter().enumerate() {
            let (p, v, a0) = point(b, body.com_m);
            com[b] = p;
            com_v[b] = v;
            com_a0[b] = a0;
            let j = jac(p);
            let w = [0.0, m.net_buoyancy_n(b)];
            let f = sub(w, scale(body.mass_kg, a0));
            for r in 0..3 {
                for c in 0..3 {
                    mm[r][c] += body.mass_kg * dot(j[r], j[c]);
                }
                rhs[r] += dot(j[r], f);
            }
            mm[2][2] += body.inertia_kg_m2;
            rhs[2] -= body.inertia_kg_m2 * omega_dot0[b];
        }
        // Strips: velocity-dependent part of the reactive force, and the
        // added mass.
        let ns = self.strips.len();
        let mut sp = Vec::with_capacity(ns);
        let mut f0 = Vec::with_capacity(ns);
        let mut tangent = Vec::with_capacity(ns);
        let mut normal = Vec::with_capacity(ns);
        let mut strip_v = Vec::with_capacity(ns);
        for s in &self.strips {
            let (p, v, a0) = point(s.body, s.centre_local_m);
            let tau = rot(angle[s.body], s.tangent_local);
            let n = perp(tau);
            let om = omega[s.body];
            let (w, u) = (dot(v, n), dot(v, tau));
            // ṅ = −ω τ, so ẇ = a·n − ω u and d(n)/dt w = −ω w τ.
            let w_dot0 = dot(a0, n) - om * u;
            let k = on * s.mass_kg_m * s.length_m;
            f0.push(sub(scale(-k * w_dot0, n), scale(-k * om * w, tau)));
            tangent.push(tau);
            sp.push(p);
            normal.push(n);
            strip_v.push(v);
        }
        // The equivalent drag against the hip's forward speed (the tow
        // line's), spread over the strips by planform area like the solver's.
        let u_hip = qd[0];
        let drag = -0.5 * self.rho * self.drag_area_m2 * cd * u_hip * u_hip.abs();
        // The trailing edge: the toes.
        let (toe_p, toe_v, _) = point(self.foot, self.toe_local_m);
        let tau_t = rot(
            angle[self.foot],
            scale(-1.0, self.model.bodies[self.foot].axis),
        );
        let n_t = perp(tau_t);
        let (w_t, u_t) = (dot(toe_v, n_t), dot(toe_v, tau_t));
        let mt = on * self.tail_mass_kg_m;
        let g0 = scale(u_t * mt * w_t, n_t);
        let f_tail = scale(0.5 * mt * w_t * w_t, tau_t);
        // The flux u m w n at the points between strips, as the solver
        // takes it: the point's own velocity, the tangent bisecting the two
        // strips', the added mass of the point's breadth. (Averaging the
        // strips' fluxes instead differs by O(Δa) where the breadth or the
        // tangent jumps, ≈ 1 % of the small wrist moment.)
        let mut flux = vec![[0.0, 0.0]; ns + 1];
        flux[0] = g0;
        for i in 1..ns {
            let s = &self.strips[i];
            let start = sub(s.centre_local_m, scale(0.5 * s.length_m, s.tangent_local));
            let (_, v, _) = point(s.body, start);
            let b = add(tangent[i - 1], tangent[i]);
            let bl = dot(b, b).sqrt().max(1e-12);
            let tau = scale(1.0 / bl, b);
            let n = perp(tau);
            let (w, u) = (dot(v, n), dot(v, tau));
            flux[i] = scale(on * u * self.point_mass_kg_m[i] * w, n);
        }
        for i in 0..ns {
            // ∫ ∂/∂a (u m w n) over the strip = G(end) − G(start); no flux
            // at the finger tips.
            let g_lo = flux[i];
            let g_hi = flux[i + 1];
            f0[i] = add(f0[i], sub(g_hi, g_lo));
            f0[i][0] += self.strips[i].drag_share * drag;
            let j = jac(sp[i]);
            let k = on * self.strips[i].mass_kg_m * self.strips[i].length_m;
            let jn = [
                dot(j[0], normal[i]),
                dot(j[1], normal[i]),
                dot(j[2], normal[i]),
            ];
            for r in 0..3 {
                for c in 0..3 {
                    mm[r][c] += k * jn[r] * jn[c];
                }
                rhs[r] += dot(j[r], f0[i]);
            }
        }
        let jt = jac(toe_p);
        for r in 0..3 {
            rhs[r] += dot(jt[r], f_tail);
        }
        rhs[2] += root_moment_nm;
        let root_acc = solve3(mm, rhs);
        let mut out = Eval {
            root_acc,
            ..Default::default()
        };
        if !full {
            return out;
        }
        // Everything with the root's accelerations known.
        let lin = [root_acc[0], root_acc[1]];
        let acc_of =
            |p: [f64; 2], a0: [f64; 2]| add(add(a0, lin), scale(root_acc[2], perp(sub(p, root_o))));
        out.com_acc = (0..nb).map(|b| acc_of(com[b], com_a0[b])).collect();
        out.com_vel = com_v;
        out.ang_acc = omega_dot0.iter().map(|w| w + root_acc[2]).collect();
        out.ang_vel = omega.clone();
        let (mut fx, mut fz) = (0.0, 0.0);
        let push = |out: &mut Eval,
                    body: usize,
                    twin: Option<usize>,
                    f: [f64; 2],
                    p: [f64; 2],
                    v: [f64; 2]| {
            match twin {
                Some(t) => {
                    out.loads.push((body, scale(0.5, f), p));
                    out.loads.push((t, scale(0.5, f), p));
                    out.load_power_w.push(0.5 * dot(f, v));
                    out.load_power_w.push(0.5 * dot(f, v));
                }
                None => {
                    out.loads.push((body, f, p));
                    out.load_power_w.push(dot(f, v));
                }
            }
        };
        for i in 0..ns {
            let s = &self.strips[i];
            let (_, _, a0) = point(s.body, s.centre_local_m);
            let a = acc_of(sp[i], a0);
            let extra = dot(sub(a, a0), normal[i]);
            let f = sub(
                f0[i],
                scale(on * s.mass_kg_m * s.length_m * extra, normal[i]),
            );
            fx += f[0];
            fz += f[1];
            push(&mut out, s.body, s.twin, f, sp[i], strip_v[i]);
        }
        fx += f_tail[0];
        fz += f_tail[1];
        push(&mut out, self.foot, self.foot_twin, f_tail, toe_p, toe_v);
        // The strip forces above carry the drag; the reactive force alone:
        out.reactive_n = [fx - drag, fz];
        out.drag_n = drag;
        out.wake_power_w = 0.5 * mt * w_t * w_t * u_t;
        out.poses = Some(BodyPoses { angle, origin, com });
        out
    }
}

impl Mechanics {
    /// The steering's orientation measure for a root rotation and joints.
    fn orientation(&self, root_rad: f64, joints: &[f64]) -> f64 {
        let c = &self.pitch_weights;
        c[0] * root_rad + joints.iter().zip(&c[1..]).map(|(q, w)| q * w).sum::<f64>()
    }

    /// The root's generalised momentum ∂T/∂q̇_root of body and added mass:
    /// Σ Jᵀ m v + ê_α Σ I ω + Σ Jᵀ (m Δa (v·n)) n.
    fn root_momentum(&self, q: &[f64], qd: &[f64], reactive: bool) -> [f64; 3] {
        let m = &self.model;
        let nb = m.bodies.len();
        let mut angle = vec![0.0; nb];
        let mut omega = vec![0.0; nb];
        let mut origin = vec![[0.0; 2]; nb];
        let mut v_origin = vec![[0.0; 2]; nb];
        for (i, b) in m.bodies.iter().enumerate() {
            match (b.parent, b.joint) {
                (Some(p), Some(j)) => {
                    let g = rot(angle[p], b.origin_in_parent_m);
                    origin[i] = add(origin[p], g);
                    v_origin[i] = add(v_origin[p], scale(omega[p], perp(g)));
                    angle[i] = angle[p] + m.joints[j].sign * q[3 + j];
                    omega[i] = omega[p] + m.joints[j].sign * qd[3 + j];
                }
                _ => {
                    angle[i] = q[2];
                    omega[i] = qd[2];
                    origin[i] = [q[0], q[1]];
                    v_origin[i] = [qd[0], qd[1]];
                }
            }
        }
        let o = [q[0], q[1]];
        let pt = |b: usize, local: [f64; 2]| {
            let g = rot(angle[b], local);
            (
                add(origin[b], g),
                add(v_origin[b], scale(omega[b], perp(g))),
            )
        };
        let mut p = [0.0; 3];
        let put = |at: [f64; 2], f: [f64; 2], p: &mut [f64; 3]| {
            p[0] += f[0];
            p[1] += f[1];
            p[2] += cross2(sub(at, o), f);
        };
        for (b, body) in m.bodies.iter().enumerate() {
            let (c, v) = pt(b, body.com_m);
            put(c, scale(body.mass_kg, v), &mut p);
            p[2] += body.inertia_kg_m2 * omega[b];
        }
        if reactive {
            for s in &self.strips {
                let (c, v) = pt(s.body, s.centre_local_m);
                let n = perp(rot(angle[s.body], s.tangent_local));
                put(c, scale(s.mass_kg_m * s.length_m * dot(v, n), n), &mut p);
            }
        }
        p
    }

    /// Root rates that give the body, kicking at `t`, the momentum of the
    /// same body gliding at `speed` without kicking: an impulsive start
    /// with no spurious spin.
    fn momentum_consistent_root_rates(
        &self,
        q: &[f64],
        qd_joints: &[f64],
        speed: f64,
        reactive: bool,
    ) -> [f64; 3] {
        let with = |r: [f64; 3], joints: bool| {
            let mut qd = vec![r[0], r[1], r[2]];
            qd.extend(qd_joints.iter().map(|v| if joints { *v } else { 0.0 }));
            self.root_momentum(q, &qd, reactive)
        };
        let b = with([0.0; 3], true);
        let mut a = [[0.0; 3]; 3];
        for k in 0..3 {
            let mut e = [0.0; 3];
            e[k] = 1.0;
            let col = with(e, false);
            for r in 0..3 {
                a[r][k] = col[r];
            }
        }
        let target = with([speed, 0.0, 0.0], false);
        solve3(a, [target[0] - b[0], target[1] - b[1], target[2] - b[2]])
    }
}

#[inline]
fn cross2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Weights of the steering's orientation measure: each body's rotational
/// inertia about the body's centre (its own, its mass's and its strips'
/// added mass's, in the straight posture), arms and hands left out; a
/// body's angle is the root's plus its joints' (sign × angle).
fn orientation_weights(model: &Model, strips: &[Strip]) -> Vec<f64> {
    let nq = model.n_q();
    let mut q = vec![0.0; nq];
    for (j, d) in model.joints.iter().enumerate() {
        if d.dof.starts_with("shoulder") {
            q[3 + j] = PI;
        }
    }
    let poses = model.poses(&q);
    let total: f64 = model.bodies.iter().map(|b| b.mass_kg).sum();
    let mut centre = [0.0; 2];
    for (b, body) in model.bodies.iter().enumerate() {
        centre = add(centre, scale(body.mass_kg / total, poses.com[b]));
    }
    let mut w = vec![0.0; nq];
    let mut sum = 0.0;
    for (b, body) in model.bodies.iter().enumerate() {
        if body.name == "arms" || body.name == "hands" {
            continue;
        }
        let d = sub(poses.com[b], centre);
        let mut wb = body.inertia_kg_m2 + body.mass_kg * dot(d, d);
        for s in strips.iter().filter(|s| s.body == b) {
            let p = sub(model.point(&poses, b, s.centre_local_m), centre);
            wb += s.mass_kg_m * s.length_m * dot(p, p);
        }
        sum += wb;
        w[2] += wb;
        for j in 0..model.joints.len() {
            if model.below_joint(b, j) {
                w[3 + j] += wb * model.joints[j].sign;
            }
        }
    }
    let mut out = vec![w[2] / sum];
    out.extend(w[3..].iter().map(|x| x / sum));
    out
}

/// 3×3 solve by Cramer's rule (the root block of a positive definite mass
/// matrix: well conditioned).
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    let mut x = [0.0; 3];
    for (c, xc) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][c] = b[r];
        }
        *xc = det(m) / d;
    }
    x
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

/// What the equations of motion need besides the state.
#[derive(Debug, Clone)]
struct Ctx<'a> {
    mech: &'a Mechanics,
    targets: &'a VirtualSwimmer,
    cd: f64,
    steering: bool,
    steer: Steering,
    reactive: bool,
    /// The mean orientation the steering holds at the trial's depth.
    pitch_ref: f64,
}

impl Ctx<'_> {
    /// The orientation measure's error from the reference, and its rate.
    fn orientation(&self, t_s: f64, y: &State) -> f64 {
        let a = self.targets.joint_angles_prescribed(t_s);
        self.mech.orientation(y[2], &self.mech.joint_q(&a))
    }

    /// The error of the low-passed orientation (two first-order stages)
    /// and the filtered rate.
    fn orientation_error(&self, y: &State) -> (f64, f64) {
        let st = &self.steer;
        let (phi, rate) = (y[7], (y[6] - y[7]) / st.filter_s);
        if st.notch_q > 0.0 {
            // The depth's proportional term rides in the filtered signal
            // (see `notches`): the hip heaves with the kick too.
            let reference = self.pitch_ref
                + (st.k_depth_int_rad_m_s * y[8]).clamp(-st.depth_limit_rad, st.depth_limit_rad);
            return (phi - reference, rate);
        }
        let depth_err = -self.targets.params.depth_m - y[1];
        let reference = self.pitch_ref
            + (st.k_depth_rad_m * depth_err + st.k_depth_int_rad_m_s * y[8])
                .clamp(-st.depth_limit_rad, st.depth_limit_rad);
        (phi - reference, rate)
    }

    /// The steering moment on the pelvis: PID on the orientation error.
    fn pitch_moment(&self, t_s: f64, y: &State) -> f64 {
        if !self.steering {
            return 0.0;
        }
        let st = &self.steer;
        let _ = t_s;
        let (e, rate) = self.orientation_error(y);
        -st.k_pitch * e - st.k_rate_s * rate - st.k_pitch_int_s * y[9]
    }

    fn coordinates(&self, t_s: f64, y: &State) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (jq, jqd, jqdd) = joint_targets(self.mech, self.targets, t_s);
        let mut q = vec![y[0], y[1], y[2]];
        q.extend(&jq);
        let mut qd = vec![y[3], y[4], y[5]];
        qd.extend(&jqd);
        let mut qdd = vec![0.0; 3];
        qdd.extend(&jqdd);
        (q, qd, qdd)
    }

    /// The orientation measure through notches at the kick frequency and
    /// its second and third harmonics (states 10–15), so that the steering
    /// answers the body's drift and not the kick itself: a moment that
    /// follows the kick's own pitching does work on every kick.
    fn notch_omegas(&self) -> [f64; 3] {
        let w = 2.0 * std::f64::consts::PI * self.targets.params.kick_frequency_hz;
        [w, 2.0 * w, 3.0 * w]
    }

    /// The notches' outputs in series, and the rates of their states (each
    /// ṅ₁ = n₂, ṅ₂ = −ω² n₁ − (ω/Q) n₂ + input; output input − (ω/Q) n₂).
    fn notches(&self, t_s: f64, y: &State) -> (f64, [f64; 6]) {
        let q = self.steer.notch_q;
        let mut rates = [0.0; 6];
        if q <= 0.0 {
            return (self.orientation(t_s, y), rates);
        }
        // Orientation less the depth's proportional term (the reference it
        // sets), so both are notched.
        let st = &self.steer;
        let depth_err = -self.targets.params.depth_m - y[1];
        let x = self.orientation(t_s, y)
            - (st.k_depth_rad_m * depth_err).clamp(-st.depth_limit_rad, st.depth_limit_rad);
        let mut input = x;
        for (k, w) in self.notch_omegas().into_iter().enumerate() {
            let (n1, n2) = (y[10 + 2 * k], y[11 + 2 * k]);
            rates[2 * k] = n2;
            rates[2 * k + 1] = -w * w * n1 - w / q * n2 + input;
            input -= w / q * n2;
        }
        (input, rates)
    }

    fn deriv(&self, t_s: f64, y: &State) -> State {
        let (notched, n) = self.notches(t_s, y);
        let (q, qd, qdd) = self.coordinates(t_s, y);
        let e = self.mech.eval(
            &q,
            &qd,
            &qdd,
            self.cd,
            self.reactive,
            self.pitch_moment(t_s, y),
            false,
        );
        let (depth_err, orientation_err) = if self.steering {
            (
                -self.targets.params.depth_m - y[1],
                self.orientation_error(y).0,
            )
        } else {
            (0.0, 0.0)
        };
        [
            y[3],
            y[4],
            y[5],
            e.root_acc[0],
            e.root_acc[1],
            e.root_acc[2],
            (notched - y[6]) / self.steer.filter_s,
            (y[6] - y[7]) / self.steer.filter_s,
            depth_err,
            orientation_err,
            n[0],
            n[1],
            n[2],
            n[3],
            n[4],
            n[5],
        ]
    }

    fn rk4(&self, t: f64, y: &State, h: f64) -> State {
        let axpy = |a: &State, k: f64, b: &State| {
            let mut o = *a;
            for i in 0..o.len() {
                o[i] += k * b[i];
            }
            o
        };
        let k1 = self.deriv(t, y);
        let k2 = self.deriv(t + h / 2.0, &axpy(y, h / 2.0, &k1));
        let k3 = self.deriv(t + h / 2.0, &axpy(y, h / 2.0, &k2));
        let k4 = self.deriv(t + h, &axpy(y, h, &k3));
        let mut o = *y;
        for i in 0..o.len() {
            o[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        o
    }
}

fn initial_state(
    mech: &Mechanics,
    targets: &VirtualSwimmer,
    params: &SwimmerParams,
    t_s: f64,
    reactive: bool,
) -> State {
    let (a, ad, _) = targets.target_rates(t_s);
    let mut q = vec![0.0, -params.depth_m, -FRAC_PI_2 - a.pelvic_pitch];
    q.extend(mech.joint_q(&a));
    let r = mech.momentum_consistent_root_rates(
        &q,
        &mech.joint_q(&ad),
        params.mean_velocity_m_s,
        reactive,
    );
    let phi = mech.orientation(q[2], &q[3..]);
    let w = 2.0 * std::f64::consts::PI * params.kick_frequency_hz;
    [
        q[0],
        q[1],
        q[2],
        r[0],
        r[1],
        r[2],
        phi,
        phi,
        0.0,
        0.0,
        phi / (w * w),
        0.0,
        phi / (4.0 * w * w),
        0.0,
        phi / (9.0 * w * w),
        0.0,
    ]
}

/// The mean orientation the steering holds: the measure's mean over one
/// kick of the targets with the root at the targets' mean pelvic pitch.
fn pitch_reference(mech: &Mechanics, targets: &VirtualSwimmer) -> f64 {
    let p = 1.0 / targets.params.kick_frequency_hz;
    let n = 64;
    let c = &mech.pitch_weights;
    (0..n)
        .map(|i| {
            let j = targets.joint_angles(i as f64 / n as f64 * p);
            let q = mech.joint_q(&j);
            c[0] * (-FRAC_PI_2 - j.pelvic_pitch)
                + q.iter().zip(&c[1..]).map(|(q, w)| q * w).sum::<f64>()
        })
        .sum::<f64>()
        / n as f64
}

/// Mean hip speed over whole kicks after settling, for one drag coefficient.
fn mean_speed(params: &SwimmerParams, st: &ForwardSettings, cd: f64) -> Result<f64, ForwardError> {
    let mech = Mechanics::new(params)?;
    let targets = VirtualSwimmer::prescribed(params.clone());
    let h = st.step_s;
    let period = 1.0 / params.kick_frequency_hz;
    let settle = (st.settle_s / period).ceil() * period;
    let measure = 10.0 * period;
    let ctx = Ctx {
        mech: &mech,
        targets: &targets,
        cd,
        steering: st.steering,
        steer: st.steer,
        reactive: st.reactive,
        pitch_ref: pitch_reference(&mech, &targets),
    };
    let mut y = initial_state(&mech, &targets, params, 0.0, st.reactive);
    let n_settle = (settle / h).round() as usize;
    let n_total = ((settle + measure) / h).round() as usize;
    let mut x0 = 0.0;
    for k in 0..n_total {
        if k == n_settle {
            x0 = y[0];
        }
        y = ctx.rk4(k as f64 * h, &y, h);
        if !y.iter().all(|v| v.is_finite()) {
            return Err(ForwardError::Diverged { t_s: k as f64 * h });
        }
    }
    Ok((y[0] - x0) / (n_total - n_settle) as f64 / h)
}

/// Thesis eq. 5.1's equivalent drag coefficient: the `C_D` at which the
/// simulated swimmer's mean speed over whole kicks equals the trial's speed
/// within 0.003 m/s (the thesis's tolerance). Secant iteration on log C_D
/// against log speed. Returns (C_D, mean speed reached).
pub fn calibrate_drag(
    params: &SwimmerParams,
    st: &ForwardSettings,
) -> Result<(f64, f64), ForwardError> {
    let target = params.mean_velocity_m_s;
    // Kinematics do not depend on the seed's phase offset: calibrate one
    // canonical phase so every seed shares the coefficient.
    let mut p = params.clone();
    p.seed = 0;
    let mut cd = 0.2;
    let mut v = mean_speed(&p, st, cd)?;
    let mut slope = -0.5; // d ln V / d ln C_D for quadratic drag
    for _ in 0..8 {
        if (v - target).abs() < 0.003 {
            return Ok((cd, v));
        }
        let next = cd * ((target / v).ln() / slope).exp();
        let next = next.clamp(cd / 4.0, cd * 4.0);
        let vn = mean_speed(&p, st, next)?;
        let s = (vn / v).ln() / (next / cd).ln();
        if s.is_finite() && s < -0.05 {
            slope = s;
        }
        cd = next;
        v = vn;
    }
    if (v - target).abs() < 0.003 {
        Ok((cd, v))
    } else {
        Err(ForwardError::Calibration { cd, speed_m_s: v })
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
    use super::swimmer::SegmentAngles;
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
