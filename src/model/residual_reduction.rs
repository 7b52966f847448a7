//! Residual reduction underwater, after OpenSim's residual reduction
//! algorithm (RRA; Delp et al. 2007, IEEE TBME 54:1940; Hicks et al. 2015,
//! J Biomech Eng 137:020905): the measured root path (the hip's position and
//! the pelvis's rotation) is changed slightly so that the motion agrees
//! with the loads, the joint angles are left as measured, and the size of
//! the change is itself a check.
//!
//! Why: the inverse dynamics takes accelerations from positions filmed at
//! 50 fps. A millimetre of tracking noise at 10 Hz is 4 m/s² of acceleration
//! and, through the body and its added mass (≈ 200 kg in heave), hundreds
//! of newtons at the root. The kinematics are then not a motion the loads
//! could make, and the root's residual says so. RRA's answer, and ours: the
//! smallest change of the root's path that removes the residual's unsteady
//! part. Underwater the change also changes the loads (Lighthill's reactive
//! force depends on the path), so every pass re-solves Lighthill on the
//! changed path before the inverse dynamics.
//!
//! A pass: the residual `R = (F_x, F_z, M)` at the root on the solver grid,
//! less its mean `R̄`; the path's accelerations that cancel it,
//! `δq̈ = −M_eff⁻¹ (R − R̄)`, with `M_eff` the body's rigid inertia about the
//! hip plus the strips' added mass (which acts normal to the body); twice
//! integrated, less its least-squares parabola (a line has no acceleration
//! and a constant one is the steady part); applied to every point as a
//! rigid move of the whole body about the hip. A pass is kept only if it lowers the
//! residual.
//!
//! A change beyond the limits of [`ReductionSettings`] (5 cm, 5°) is
//! reported and not applied: the measured path is solved as it is.
//!
//! The steady part is left alone: a constant force or moment cannot be
//! made by a change of path without a drift. The mean moment is the
//! swimmer's trim — the pitching moment hands, arms and head hold (a
//! planar chain under Lighthill's loads does not model them) — reported
//! with its plausibility (`trim_capacity_nm`). RRA's other step, moving the
//! torso's mass centre, has no purchase in water (docs/validation.md).

use crate::body::{Landmark, Pose};
use serde::{Deserialize, Serialize};

/// Settings of the reduction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ReductionSettings {
    /// Off: the measured root path is solved as it is.
    pub enabled: bool,
    /// Most passes (each re-solves Lighthill and the inverse dynamics).
    pub max_passes: usize,
    /// A pass that lowers the residual by less than this share ends it.
    pub min_improvement: f64,
    /// Residuals at which no further pass is tried: RMS root force over
    /// body weight, and root moment less its mean over weight × height (a
    /// quarter of the `root_residual_*` checks' valid limits; below them a
    /// further pass changes the joint figures by less than a per mille).
    pub good_force_over_weight: f64,
    pub good_moment_over_weight_height: f64,
    /// A change of path beyond these (m, rad) is reported and not applied:
    /// the measured path is solved as it is, so that figures are never
    /// made from a path the body did not take. The limits are the
    /// `residual_reduction_*` checks' questionable bounds (5 cm, 5°).
    pub apply_max_translation_m: f64,
    pub apply_max_rotation_rad: f64,
}

impl Default for ReductionSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            max_passes: 4,
            min_improvement: 0.02,
            good_force_over_weight: 0.0125,
            good_moment_over_weight_height: 0.0025,
            apply_max_translation_m: 0.05,
            apply_max_rotation_rad: 5f64.to_radians(),
        }
    }
}

/// What the reduction did (results.json `residual_reduction`). The
/// `*_after` residuals are those of the path solved: the measured one when
/// the change was not applied.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ResidualReduction {
    /// Passes kept.
    pub passes: usize,
    /// Whether the reduced path was solved (false: the change it needed is
    /// beyond the settings' limits, and the measured path was solved).
    pub applied: bool,
    /// RMS of `|F_r|` over the solved span before and after, N.
    pub force_rms_before_n: f64,
    pub force_rms_after_n: f64,
    /// RMS of `M_r − M̄_r` before and after, N·m.
    pub moment_rms_before_nm: f64,
    pub moment_rms_after_nm: f64,
    /// The steady parts (means over the span, after): a force the path
    /// cannot take up (net buoyancy), and the trim moment.
    pub steady_force_n: [f64; 2],
    pub trim_moment_nm: f64,
    /// The largest steady pitching moment the hands and forearms can hold
    /// as a lifting surface at the run's speed, N·m (see
    /// [`trim_capacity_nm`]); `None` without a speed or arms.
    pub trim_capacity_nm: Option<f64>,
    /// Largest and RMS change of the hip's position, m, and of the body's
    /// rotation, rad, over the frames.
    pub max_translation_m: f64,
    pub rms_translation_m: f64,
    pub max_rotation_rad: f64,
    pub rms_rotation_rad: f64,
}

/// Peak lift coefficient of a swimmer's hand and forearm as a lifting
/// surface: about 1 in towed and CFD hand/forearm models (Schleihauf 1979;
/// Berger et al. 1995, J Biomech 28:125; Bixler & Riewald 2002, J Biomech
/// 35:713). Used for a plausibility bound, not for a load.
pub const HAND_LIFT_COEFFICIENT_MAX: f64 = 1.0;

/// `½ ρ U² S C_L,max × ℓ`: the largest steady moment about the hip that the
/// surface `S` (hands and forearms in streamline) can make at speed `U`,
/// with `ℓ` the distance from the hip to the surface's centre.
pub fn trim_capacity_nm(rho_kg_m3: f64, speed_m_s: f64, area_m2: f64, lever_m: f64) -> f64 {
    0.5 * rho_kg_m3 * speed_m_s * speed_m_s * area_m2 * HAND_LIFT_COEFFICIENT_MAX * lever_m
}

/// Each Lighthill strip's distance along x from the hip (at sample `k`,
/// the hip at `hip_x_m`) and its length, from the strip centres (the
/// mid-point rule; the end strips take their one neighbour's spacing).
pub fn strip_geometry(
    lh: &crate::model::lighthill::LighthillResult,
    k: usize,
    hip_x_m: f64,
) -> Vec<(f64, f64)> {
    let c = &lh.strip_a_m;
    (0..c.len())
        .map(|i| {
            let len = match (i.checked_sub(1), c.get(i + 1)) {
                (Some(p), Some(n)) => 0.5 * (n - c[p]),
                (None, Some(n)) => n - c[i],
                (Some(p), None) => c[i] - c[p],
                (None, None) => 0.0,
            };
            (lh.strip_centre_m[i][k][0] - hip_x_m, len)
        })
        .collect()
}

/// [`trim_capacity_nm`] of the forearm and hand strips (`geometry` from
/// [`strip_geometry`]): their planform from the added mass per length
/// (`m = ρπ s²/4`), their centre's distance from the hip, the run's mean
/// speed. `None` without those strips or a speed.
pub fn hands_trim_capacity_nm(
    lh: &crate::model::lighthill::LighthillResult,
    geometry: &[(f64, f64)],
    rho_kg_m3: f64,
) -> Option<f64> {
    let (mut area, mut first_moment) = (0.0, 0.0);
    for seg in lh
        .segments
        .iter()
        .filter(|s| s.name == "forearm" || s.name == "hand")
    {
        for i in seg.strips.clone() {
            let m = lh.strip_mass_kg_m[i].max(0.0);
            let breadth = (4.0 * m / (rho_kg_m3 * std::f64::consts::PI)).sqrt();
            let (dx, len) = geometry[i];
            area += breadth * len;
            first_moment += breadth * len * dx;
        }
    }
    (area > 0.0 && lh.mean_speed_m_s.is_finite()).then(|| {
        trim_capacity_nm(
            rho_kg_m3,
            lh.mean_speed_m_s,
            area,
            (first_moment / area).abs(),
        )
    })
}

/// The root's effective inertia for changes of its path, `(x, z, θ)` about
/// the hip: the rigid body's (mass, first and second moments of its
/// segments about the hip) plus the added mass of strips `(x − x_hip, m Δa)`
/// that acts normal to a body lying along `x`.
pub fn effective_inertia(
    segments: &[(f64, [f64; 2], f64)],
    strips: &[(f64, f64)],
) -> [[f64; 3]; 3] {
    let (mut m, mut cx, mut cz, mut j) = (0.0, 0.0, 0.0, 0.0);
    for &(mass, r, inertia) in segments {
        m += mass;
        cx += mass * r[0];
        cz += mass * r[1];
        j += inertia + mass * (r[0] * r[0] + r[1] * r[1]);
    }
    let (mut a, mut s, mut ja) = (0.0, 0.0, 0.0);
    for &(dx, ma) in strips {
        a += ma;
        s += ma * dx;
        ja += ma * dx * dx;
    }
    [[m, 0.0, -cz], [0.0, m + a, cx + s], [-cz, cx + s, j + ja]]
}

/// The 3×3 system `m x = b`; `None` when `m` is singular (|det| < 1e-12) or
/// not finite.
fn solve3(m: &[[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let m = nalgebra::Matrix3::from_fn(|r, c| m[r][c]);
    let d = m.determinant();
    if !d.is_finite() || d.abs() < 1e-12 {
        return None;
    }
    let x = m.lu().solve(&nalgebra::Vector3::from(b))?;
    Some([x[0], x[1], x[2]])
}

/// Mean of the residual samples `(F_x, F_z, M)`.
pub fn mean_residual(residual: &[[f64; 3]]) -> [f64; 3] {
    let n = residual.len().max(1) as f64;
    let mut m = [0.0; 3];
    for r in residual {
        for c in 0..3 {
            m[c] += r[c] / n;
        }
    }
    m
}

/// RMS of `|F|` and of `M − M̄` over the samples.
pub fn residual_rms(residual: &[[f64; 3]]) -> (f64, f64) {
    let n = residual.len().max(1) as f64;
    let mean = mean_residual(residual);
    let f = (residual
        .iter()
        .map(|r| r[0] * r[0] + r[1] * r[1])
        .sum::<f64>()
        / n)
        .sqrt();
    let m = (residual
        .iter()
        .map(|r| (r[2] - mean[2]).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    (f, m)
}

/// One pass's change of the root path at each grid sample: the
/// accelerations `−M_eff⁻¹ (R − R̄)`, integrated twice (trapezoid), less the
/// least-squares parabola in time. `None` for a singular inertia or a
/// grid of fewer than 3 samples.
pub fn path_step(
    grid_s: &[f64],
    residual: &[[f64; 3]],
    m_eff: &[[f64; 3]; 3],
) -> Option<Vec<[f64; 3]>> {
    let n = grid_s.len();
    if n < 3 || residual.len() != n {
        return None;
    }
    let mean = mean_residual(residual);
    let acc: Vec<[f64; 3]> = residual
        .iter()
        .map(|r| {
            solve3(m_eff, [mean[0] - r[0], mean[1] - r[1], mean[2] - r[2]]).unwrap_or([f64::NAN; 3])
        })
        .collect();
    if acc.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    let mut out = vec![[0.0; 3]; n];
    for c in 0..3 {
        let (mut v, mut p) = (0.0, 0.0);
        let mut pos = vec![0.0; n];
        for k in 1..n {
            let dt = grid_s[k] - grid_s[k - 1];
            let v_next = v + 0.5 * (acc[k - 1][c] + acc[k][c]) * dt;
            p += 0.5 * (v + v_next) * dt;
            v = v_next;
            pos[k] = p;
        }
        // Least-squares parabola a + b τ + c τ² through pos, removed: a line
        // has no acceleration, and a constant acceleration is the steady
        // part, which the path does not take up.
        let tm = grid_s.iter().sum::<f64>() / n as f64;
        let span = (grid_s[n - 1] - grid_s[0]).max(1e-9);
        let mut normal = [[0.0; 3]; 3];
        let mut rhs = [0.0; 3];
        for k in 0..n {
            let tau = (grid_s[k] - tm) / span;
            let basis = [1.0, tau, tau * tau];
            for i in 0..3 {
                rhs[i] += basis[i] * pos[k];
                for j in 0..3 {
                    normal[i][j] += basis[i] * basis[j];
                }
            }
        }
        let coef = solve3(&normal, rhs)?;
        for k in 0..n {
            let tau = (grid_s[k] - tm) / span;
            out[k][c] = pos[k] - coef[0] - coef[1] * tau - coef[2] * tau * tau;
        }
    }
    Some(out)
}

/// The grid series `delta` at times `t_s` (linear between grid samples,
/// held at the ends).
pub fn at_times(grid_s: &[f64], delta: &[[f64; 3]], t_s: &[f64]) -> Vec<[f64; 3]> {
    t_s.iter()
        .map(|&t| {
            let j = grid_s.partition_point(|&g| g <= t);
            if j == 0 {
                return delta[0];
            }
            if j >= grid_s.len() {
                return delta[grid_s.len() - 1];
            }
            let (a, b) = (grid_s[j - 1], grid_s[j]);
            let r = if b > a { (t - a) / (b - a) } else { 0.0 };
            let mut o = [0.0; 3];
            for c in 0..3 {
                o[c] = delta[j - 1][c] + r * (delta[j][c] - delta[j - 1][c]);
            }
            o
        })
        .collect()
}

/// Every point of each pose moved rigidly: turned by `δθ` about the hip,
/// then shifted by `(δx, δz)`. Joint angles are unchanged.
pub fn moved(poses: &[Pose], delta: &[[f64; 3]]) -> Vec<Pose> {
    poses
        .iter()
        .zip(delta)
        .map(|(p, d)| {
            let hip = p.points[Landmark::Hip.index()];
            let (s, c) = d[2].sin_cos();
            let mut q = *p;
            for pt in &mut q.points {
                let r = [pt[0] - hip[0], pt[1] - hip[1]];
                pt[0] = hip[0] + c * r[0] - s * r[1] + d[0];
                pt[1] = hip[1] + s * r[0] + c * r[1] + d[1];
            }
            q
        })
        .collect()
}

/// One evaluation of a root path: the residual on the grid and whatever the
/// caller needs to keep from the last kept pass.
pub struct Evaluation<T> {
    pub grid_s: Vec<f64>,
    pub residual: Vec<[f64; 3]>,
    pub payload: T,
}

/// Passes of [`path_step`] from `poses` (at frame times `t_s`) until the
/// residual stops falling or is small (see [`ReductionSettings`]). `eval`
/// solves a path (Lighthill, loads, inverse dynamics); `scales` are body
/// weight (N) and weight × height (N·m), which make `(RMS |F|, RMS M − M̄)`
/// one cost. Returns the payload of the path solved — the reduced one, or
/// the measured one when the change is not applied — and the report
/// (without `trim_capacity_nm`).
pub fn reduce<T, E>(
    poses: &[Pose],
    t_s: &[f64],
    m_eff: &[[f64; 3]; 3],
    settings: &ReductionSettings,
    scales: (f64, f64),
    mut eval: impl FnMut(&[Pose]) -> Result<Evaluation<T>, E>,
) -> Result<(T, ResidualReduction), E> {
    let (force_scale, moment_scale) = scales;
    let weight = |f: f64, m: f64| (f / force_scale).powi(2) + (m / moment_scale).powi(2);
    let good = |f: f64, m: f64| {
        f <= settings.good_force_over_weight * force_scale
            && m <= settings.good_moment_over_weight_height * moment_scale
    };
    let measured = eval(poses)?;
    let (f0, m0) = residual_rms(&measured.residual);
    // The best pass so far (its evaluation and cost); the measured path's
    // evaluation is kept for when the change is not applied.
    let mut reduced: Option<(Evaluation<T>, f64)> = None;
    let mut total = vec![[0.0; 3]; t_s.len()];
    let mut passes = 0;
    if settings.enabled && !good(f0, m0) {
        for _ in 0..settings.max_passes {
            let (last, last_cost) = match &reduced {
                Some((e, c)) => (e, *c),
                None => (&measured, weight(f0, m0)),
            };
            let Some(step) = path_step(&last.grid_s, &last.residual, m_eff) else {
                break;
            };
            let step = at_times(&last.grid_s, &step, t_s);
            let mut trial_total = total.clone();
            for (t, s) in trial_total.iter_mut().zip(&step) {
                for c in 0..3 {
                    t[c] += s[c];
                }
            }
            let e = eval(&moved(poses, &trial_total))?;
            let (f, m) = residual_rms(&e.residual);
            let cost = weight(f, m);
            if cost.is_nan() || cost >= last_cost {
                break;
            }
            let gain = 1.0 - cost / last_cost;
            reduced = Some((e, cost));
            total = trial_total;
            passes += 1;
            if gain < settings.min_improvement || good(f, m) {
                break;
            }
        }
    }
    let n = total.len().max(1) as f64;
    let tr: Vec<f64> = total.iter().map(|d| d[0].hypot(d[1])).collect();
    let max_translation_m = tr.iter().fold(0.0_f64, |a, &b| a.max(b));
    let max_rotation_rad = total.iter().fold(0.0_f64, |a, d| a.max(d[2].abs()));
    let applied = passes > 0
        && max_translation_m <= settings.apply_max_translation_m
        && max_rotation_rad <= settings.apply_max_rotation_rad;
    let solved = match reduced {
        Some((e, _)) if applied => e,
        _ => measured,
    };
    let (f1, m1) = residual_rms(&solved.residual);
    let mean = mean_residual(&solved.residual);
    let report = ResidualReduction {
        passes,
        applied,
        force_rms_before_n: f0,
        force_rms_after_n: f1,
        moment_rms_before_nm: m0,
        moment_rms_after_nm: m1,
        steady_force_n: [mean[0], mean[1]],
        trim_moment_nm: mean[2],
        trim_capacity_nm: None,
        max_translation_m,
        rms_translation_m: (tr.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        max_rotation_rad,
        rms_rotation_rad: (total.iter().map(|d| d[2] * d[2]).sum::<f64>() / n).sqrt(),
    };
    Ok((solved.payload, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rigid body of mass 80 kg: a residual that is its own inertial force
    /// for a known path error is taken back to zero, and the step is that
    /// error (less its least-squares parabola).
    #[test]
    fn a_step_undoes_a_known_path_error() {
        let m_eff = effective_inertia(&[(80.0, [0.3, 0.0], 10.0)], &[(0.5, 60.0), (-0.5, 40.0)]);
        let grid: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.004).collect();
        let w = 2.0 * std::f64::consts::PI * 10.0;
        // Path error e(t) = (1 mm, 2 mm, 1 mrad) sin(ω t): residual M_eff ë.
        let e = |t: f64| {
            [
                1e-3 * (w * t).sin(),
                2e-3 * (w * t).sin(),
                1e-3 * (w * t).cos(),
            ]
        };
        let residual: Vec<[f64; 3]> = grid
            .iter()
            .map(|&t| {
                let a = e(t).map(|v| -w * w * v);
                let mut r = [0.0; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        r[i] += m_eff[i][j] * a[j];
                    }
                }
                r
            })
            .collect();
        let step = path_step(&grid, &residual, &m_eff).unwrap();
        // 10 Hz over 4 s: the parabola fitted to a whole number of cycles
        // of a sine takes up to 3 % of it at the ends (measured 3.4 % of
        // the largest amplitude); the trapezoid's error is (ω h)² / 12 ≈
        // 0.5 %. Further passes take up what is left.
        let mut worst: f64 = 0.0;
        for (k, &t) in grid.iter().enumerate() {
            let want = e(t);
            for c in 0..3 {
                worst = worst.max((step[k][c] + want[c]).abs() / 2e-3);
            }
        }
        assert!(worst < 0.05, "worst relative error {worst}");
    }

    #[test]
    fn a_rigid_move_keeps_lengths_and_turns_about_the_hip() {
        let mut p = Pose {
            points: [[0.0; 2]; 10],
        };
        for (i, pt) in p.points.iter_mut().enumerate() {
            *pt = [i as f64 * 0.2, (i as f64 * 0.7).sin() * 0.1];
        }
        let out = moved(&[p], &[[0.01, -0.02, 0.05]]);
        let h = Landmark::Hip.index();
        assert!((out[0].points[h][0] - p.points[h][0] - 0.01).abs() < 1e-12);
        assert!((out[0].points[h][1] - p.points[h][1] + 0.02).abs() < 1e-12);
        for i in 0..9 {
            let d = |q: &Pose| {
                (q.points[i + 1][0] - q.points[i][0]).hypot(q.points[i + 1][1] - q.points[i][1])
            };
            assert!((d(&out[0]) - d(&p)).abs() < 1e-12);
        }
    }

    #[test]
    fn the_capacity_is_the_lift_bound() {
        // ½ · 1000 · 1.9² · 0.06 · 1 · 1.05 = 113.7 N·m.
        assert!((trim_capacity_nm(1000.0, 1.9, 0.06, 1.05) - 113.715).abs() < 1e-3);
    }
}
