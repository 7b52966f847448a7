//! The swimmer's mechanics: the musculoskeletal model's planar bodies and
//! the strips of Lighthill's strip body fixed in them.

use super::ForwardError;
use crate::body::{Joint, JointAngles};
use crate::model::body::BodyModel;
use crate::model::lighthill::{WATER_DENSITY_KG_M3, added_mass_kg_m};
use crate::model::musculoskeletal::dynamics::BodyPoses;
use crate::model::musculoskeletal::model::{Lengths, Model, ModelDef};
use crate::sim::swimmer::SwimmerParams;
use std::f64::consts::PI;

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
    pub(super) pitch_weights: Vec<f64>,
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
pub(super) fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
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
        let lengths = crate::body::SegmentLengths::from_height(params.height_m);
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
    pub(super) fn orientation(&self, root_rad: f64, joints: &[f64]) -> f64 {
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
    pub(super) fn momentum_consistent_root_rates(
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

/// 3×3 solve of the root block of a positive definite mass matrix (well
/// conditioned); NaN if singular, which the integrator reports as diverged.
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    nalgebra::Matrix3::from_fn(|r, c| a[r][c])
        .lu()
        .solve(&nalgebra::Vector3::from(b))
        .map_or([f64::NAN; 3], |x| [x[0], x[1], x[2]])
}
