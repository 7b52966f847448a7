//! Planar multibody mechanics of the model: forward kinematics, inverse
//! dynamics by Newton–Euler (joint moments and the root residual), and an
//! independent forward dynamics from the Lagrangian (mass matrix from
//! analytic Jacobians) used to check the inverse dynamics by a round trip.
//!
//! Generalised coordinates `q = [x, z, α_root, θ_1 … θ_J]`: the root's
//! origin (the hip joint centre) in the pool, the root's rotation, and one
//! angle per joint in ISB flexion sense; a child rotates as
//! `α_child = α_parent + sign_j θ_j`. Gravity is −z.

use super::model::Model;
use nalgebra::{DMatrix, DVector};

pub const G_M_S2: f64 = 9.81;
pub const WATER_KG_M3: f64 = 1000.0;

#[inline]
fn rot(a: f64, p: [f64; 2]) -> [f64; 2] {
    let (s, c) = a.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

#[inline]
fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[inline]
fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline]
fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

/// ∂(point)/∂(rotation about `centre`) for a unit CCW rotation.
#[inline]
fn perp(p: [f64; 2], centre: [f64; 2]) -> [f64; 2] {
    let r = sub(p, centre);
    [-r[1], r[0]]
}

/// The pose of every body at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyPoses {
    /// Global rotation of each body frame.
    pub angle: Vec<f64>,
    /// Global position of each body's origin (its proximal joint).
    pub origin: Vec<[f64; 2]>,
    pub com: Vec<[f64; 2]>,
}

impl Model {
    pub fn n_q(&self) -> usize {
        3 + self.joints.len()
    }

    /// Forward kinematics. Bodies are listed parents first.
    pub fn poses(&self, q: &[f64]) -> BodyPoses {
        let n = self.bodies.len();
        let mut angle = vec![0.0; n];
        let mut origin = vec![[0.0; 2]; n];
        let mut com = vec![[0.0; 2]; n];
        for (i, b) in self.bodies.iter().enumerate() {
            match (b.parent, b.joint) {
                (Some(p), Some(j)) => {
                    angle[i] = angle[p] + self.joints[j].sign * q[3 + j];
                    origin[i] = add(origin[p], rot(angle[p], b.origin_in_parent_m));
                }
                _ => {
                    angle[i] = q[2];
                    origin[i] = [q[0], q[1]];
                }
            }
            com[i] = add(origin[i], rot(angle[i], b.com_m));
        }
        BodyPoses { angle, origin, com }
    }

    /// Global position of a point fixed in a body.
    pub fn point(&self, poses: &BodyPoses, body: usize, p: [f64; 2]) -> [f64; 2] {
        add(poses.origin[body], rot(poses.angle[body], p))
    }

    /// Is `body` the child of joint `j` or below it?
    pub fn below_joint(&self, body: usize, j: usize) -> bool {
        let mut b = Some(body);
        while let Some(i) = b {
            if self.bodies[i].joint == Some(j) {
                return true;
            }
            b = self.bodies[i].parent;
        }
        false
    }

    /// Jacobian row pair of a point fixed in `body`: ∂p/∂q (x row, z row).
    pub fn point_jacobian(
        &self,
        poses: &BodyPoses,
        body: usize,
        p_global: [f64; 2],
        out: &mut [[f64; 2]],
    ) {
        out[0] = [1.0, 0.0];
        out[1] = [0.0, 1.0];
        out[2] = perp(p_global, poses.origin[self.root()]);
        for j in 0..self.joints.len() {
            out[3 + j] = if self.below_joint(body, j) {
                let child = self.joint_child(j);
                let d = perp(p_global, poses.origin[child]);
                [self.joints[j].sign * d[0], self.joints[j].sign * d[1]]
            } else {
                [0.0, 0.0]
            };
        }
    }

    pub fn root(&self) -> usize {
        self.bodies
            .iter()
            .position(|b| b.parent.is_none())
            .unwrap_or(0)
    }

    /// The body that joint `j` moves.
    pub fn joint_child(&self, j: usize) -> usize {
        self.bodies
            .iter()
            .position(|b| b.joint == Some(j))
            .unwrap_or(0)
    }

    /// Net weight minus buoyancy of each body (eq. 4.1–4.2), newtons up.
    pub fn net_buoyancy_n(&self, b: usize) -> f64 {
        let body = &self.bodies[b];
        (WATER_KG_M3 * body.volume_m3 - body.mass_kg) * G_M_S2
    }
}

/// A force applied at a point of a body, both global, per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct PointLoad {
    pub body: usize,
    pub force_n: Vec<[f64; 2]>,
    pub point_m: Vec<[f64; 2]>,
}

/// Inverse dynamics of one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct IdSample {
    /// Net joint moment per joint, flexion positive, N·m.
    pub joint_moment_nm: Vec<f64>,
    /// What the prescribed motion and loads leave unbalanced at the root:
    /// force (N) and moment about the root origin (N·m).
    pub residual_force_n: [f64; 2],
    pub residual_moment_nm: f64,
}

/// Newton–Euler from the leaves to the root. `acc` are each body's CoM
/// acceleration and `alpha` its angular acceleration; `loads` are the
/// external point loads at this sample (body, force, point).
pub fn inverse_dynamics(
    model: &Model,
    poses: &BodyPoses,
    acc: &[[f64; 2]],
    alpha: &[f64],
    loads: &[(usize, [f64; 2], [f64; 2])],
) -> IdSample {
    let n = model.bodies.len();
    // Force and moment (about the body's own origin) that each body's parent
    // exerts on it.
    let mut f = vec![[0.0; 2]; n];
    let mut m = vec![0.0; n];
    for i in (0..n).rev() {
        let b = &model.bodies[i];
        let c = poses.com[i];
        let o = poses.origin[i];
        // m a = F_parent − Σ F_child + Σ F_ext + (B − W) ẑ
        let mut fi = [
            b.mass_kg * acc[i][0],
            b.mass_kg * acc[i][1] - model.net_buoyancy_n(i),
        ];
        // Moments about the CoM: I α = M_p − Σ M_c + (o − c)×F_p − Σ (o_c − c)×F_c + Σ (r − c)×F_e
        let mut rhs = b.inertia_kg_m2 * alpha[i];
        for (k, ck) in model.bodies.iter().enumerate() {
            if ck.parent == Some(i) {
                fi = add(fi, f[k]);
                rhs += m[k] + cross(sub(poses.origin[k], c), f[k]);
            }
        }
        for &(body, force, point) in loads {
            if body == i {
                fi = sub(fi, force);
                rhs -= cross(sub(point, c), force);
            }
        }
        f[i] = fi;
        m[i] = rhs - cross(sub(o, c), fi);
    }
    let joint_moment_nm = (0..model.joints.len())
        .map(|j| model.joints[j].sign * m[model.joint_child(j)])
        .collect();
    let r = model.root();
    IdSample {
        joint_moment_nm,
        residual_force_n: f[r],
        residual_moment_nm: m[r],
    }
}

/// The Lagrangian equations of motion, `M(q) q̈ + h(q, q̇) = Q`, solved for
/// q̈. `tau` holds the generalised forces of the root (residual force and
/// moment) and the joints (joint moments); `loads` are external point loads.
pub fn forward_dynamics(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
    loads: &[(usize, [f64; 2], [f64; 2])],
) -> Vec<f64> {
    let nq = model.n_q();
    let mass = |q: &[f64]| -> Vec<f64> {
        let poses = model.poses(q);
        let mut mm = vec![0.0; nq * nq];
        let mut jac = vec![[0.0; 2]; nq];
        for (b, body) in model.bodies.iter().enumerate() {
            model.point_jacobian(&poses, b, poses.com[b], &mut jac);
            // Angular Jacobian: 1 for the root's rotation and every joint above.
            let ang: Vec<f64> = (0..nq)
                .map(|k| match k {
                    0 | 1 => 0.0,
                    2 => 1.0,
                    _ => {
                        if model.below_joint(b, k - 3) {
                            model.joints[k - 3].sign
                        } else {
                            0.0
                        }
                    }
                })
                .collect();
            for r in 0..nq {
                for c in 0..nq {
                    mm[r * nq + c] += body.mass_kg
                        * (jac[r][0] * jac[c][0] + jac[r][1] * jac[c][1])
                        + body.inertia_kg_m2 * ang[r] * ang[c];
                }
            }
        }
        mm
    };
    let m0 = mass(q);
    // h = Ṁ q̇ − ∂T/∂q, by central differences of M.
    let eps = 1e-6;
    let shifted =
        |dir: &[f64], s: f64| -> Vec<f64> { q.iter().zip(dir).map(|(a, d)| a + s * d).collect() };
    let (mp, mn) = (mass(&shifted(qd, eps)), mass(&shifted(qd, -eps)));
    let mut h = vec![0.0; nq];
    for r in 0..nq {
        for c in 0..nq {
            h[r] += (mp[r * nq + c] - mn[r * nq + c]) / (2.0 * eps) * qd[c];
        }
    }
    for k in 0..nq {
        let mut e = vec![0.0; nq];
        e[k] = 1.0;
        let (a, b) = (mass(&shifted(&e, eps)), mass(&shifted(&e, -eps)));
        let mut t = 0.0;
        for r in 0..nq {
            for c in 0..nq {
                t += qd[r] * (a[r * nq + c] - b[r * nq + c]) / (2.0 * eps) * qd[c];
            }
        }
        h[k] -= 0.5 * t;
    }
    // Generalised forces: the given ones plus gravity, buoyancy and loads.
    let poses = model.poses(q);
    let mut qf = tau.to_vec();
    let mut jac = vec![[0.0; 2]; nq];
    let mut apply = |body: usize, force: [f64; 2], point: [f64; 2], qf: &mut Vec<f64>| {
        model.point_jacobian(&poses, body, point, &mut jac);
        for k in 0..nq {
            qf[k] += jac[k][0] * force[0] + jac[k][1] * force[1];
        }
    };
    for b in 0..model.bodies.len() {
        apply(b, [0.0, model.net_buoyancy_n(b)], poses.com[b], &mut qf);
    }
    for &(body, force, point) in loads {
        apply(body, force, point, &mut qf);
    }
    let rhs: Vec<f64> = qf.iter().zip(&h).map(|(a, b)| a - b).collect();
    solve_dense(m0, rhs, nq)
}

/// Solves `M x = b` for the mass matrix (small, symmetric positive
/// definite): Cholesky, with LU for a matrix round-off left indefinite;
/// zeros if singular.
fn solve_dense(a: Vec<f64>, b: Vec<f64>, n: usize) -> Vec<f64> {
    let m = DMatrix::from_row_slice(n, n, &a);
    let b = DVector::from_vec(b);
    let x = match m.clone().cholesky() {
        Some(ch) => Some(ch.solve(&b)),
        None => m.lu().solve(&b),
    };
    x.map_or_else(|| vec![0.0; n], |x| x.as_slice().to_vec())
}
