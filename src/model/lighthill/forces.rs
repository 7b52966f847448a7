//! Eq. 4.10 solved for a body's motion: the reactive force on every strip,
//! the trailing-edge term, thrust, side force, powers and per-segment forces.

use super::motion::{check_constant_speed, check_depth, measured_speed_spline};
use super::*;
use crate::analysis::quintic::Interpolant;
use crate::analysis::spline::{SplinePoint, uniform_grid};

/// Weights `c_j` with `f'(d_0) ≈ Σ c_j f(d_j)`: the derivative at the first
/// node of the polynomial through all nodes (Lagrange form). Nodes distinct.
pub(super) fn endpoint_derivative_weights(d: &[f64]) -> Vec<f64> {
    let x0 = d[0];
    (0..d.len())
        .map(|j| {
            if j == 0 {
                -d[1..].iter().map(|di| 1.0 / (di - x0)).sum::<f64>()
            } else {
                let num: f64 = d
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| i != 0 && i != j)
                    .map(|(_, di)| x0 - di)
                    .product();
                let den: f64 = d
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| i != j)
                    .map(|(_, di)| d[j] - di)
                    .product();
                num / den
            }
        })
        .collect()
}

/// Mean of a uniformly sampled series over the grid's span (trapezoid).
pub(super) fn mean_uniform(y: &[f64]) -> f64 {
    let n = y.len();
    if n < 2 {
        return y.first().copied().unwrap_or(0.0);
    }
    (y.iter().sum::<f64>() - (y[0] + y[n - 1]) / 2.0) / (n - 1) as f64
}

/// Largest number of grid samples times strips the solver will allocate.
const MAX_STRIP_SAMPLES: usize = 50_000_000;

/// Solves eq. 4.10 for the body's motion.
///
/// `depth_m` is the depth profile `s(a)` at the body points, m (the lateral
/// breadth for dolphin kick, §4.3.1); strip masses use the depth at the strip
/// centre (linear interpolation, as the thesis's magenta line) and the
/// trailing-edge term the depth at the toes, `depth_m[0]`.
pub fn elongated_body_forces(
    motion: &BodyMotion,
    depth_m: &[f64],
    segments: &[Segment],
    settings: &LighthillSettings,
) -> Result<LighthillResult, LighthillError> {
    motion.validate()?;
    let np = motion.points();
    let ns = np - 1;
    check_depth(depth_m, np)?;
    let rho = settings.rho_kg_m3;
    if !(rho.is_finite() && rho > 0.0) {
        return Err(LighthillError::InvalidSetting {
            name: "rho_kg_m3",
            reason: format!("must be positive and finite, got {rho}"),
        });
    }
    let rate = settings.resample_hz;
    let (t0, t1) = (motion.t_s[0], motion.t_s[motion.frames() - 1]);
    if !(rate.is_finite() && rate > 0.0) || (t1 - t0) * rate * ns as f64 > MAX_STRIP_SAMPLES as f64
    {
        return Err(LighthillError::InvalidSetting {
            name: "resample_hz",
            reason: format!(
                "must be positive and give at most {MAX_STRIP_SAMPLES} strip samples, got {rate}"
            ),
        });
    }
    let mut strip_segment: Vec<Option<usize>> = vec![None; ns];
    for (si, seg) in segments.iter().enumerate() {
        if seg.first_point >= seg.last_point || seg.last_point >= np {
            return Err(LighthillError::InvalidSegment {
                name: seg.name.clone(),
                reason: format!(
                    "points {}..={} do not span a strip of a body of {np} points",
                    seg.first_point, seg.last_point
                ),
            });
        }
        for slot in &mut strip_segment[seg.strips()] {
            if let Some(other) = slot.replace(si) {
                return Err(LighthillError::InvalidSegment {
                    name: seg.name.clone(),
                    reason: format!("shares strips with segment {:?}", segments[other].name),
                });
            }
        }
    }
    let dir = motion.swim_direction()?;

    let grid = uniform_grid(t0, t1, rate)?;
    let n_t = grid.len();
    let duration_s = t1 - t0;

    // The speed and its rate of change (for the exact useful work).
    let (speed, speed_dot): (Vec<f64>, Vec<f64>) = match &settings.speed {
        SwimSpeed::BodyMean => {
            let (first, last) = (&motion.x_m[0], &motion.x_m[motion.frames() - 1]);
            let mean_disp =
                dir * last.iter().zip(first).map(|(b, a)| b - a).sum::<f64>() / np as f64;
            (vec![mean_disp / duration_s; n_t], vec![0.0; n_t])
        }
        SwimSpeed::Constant { speed_m_s } => {
            check_constant_speed(*speed_m_s)?;
            (vec![*speed_m_s; n_t], vec![0.0; n_t])
        }
        SwimSpeed::Measured { t_s, speed_m_s } => measured_speed_spline(t_s, speed_m_s, t0, t1)?
            .evaluate_sorted(&grid)
            .into_iter()
            .map(|p| (p.value, p.first))
            .unzip(),
    };

    // Kinematics of every point on the grid: the spline through the frames
    // gives value, velocity and acceleration analytically.
    let track =
        |rows: &[Vec<f64>], j: usize, sign: f64| -> Result<Vec<SplinePoint>, LighthillError> {
            let y: Vec<f64> = rows.iter().map(|r| sign * r[j]).collect();
            Ok(Interpolant::new(&motion.t_s, &y, settings.time_spline)?.evaluate_sorted(&grid))
        };
    let mut xk = Vec::with_capacity(np);
    let mut zk = Vec::with_capacity(np);
    for j in 0..np {
        xk.push(track(&motion.x_m, j, dir)?);
        zk.push(track(&motion.z_m, j, 1.0)?);
    }

    let da: Vec<f64> = motion.a_m.windows(2).map(|w| w[1] - w[0]).collect();
    let strip_a_m: Vec<f64> = motion.a_m.windows(2).map(|w| (w[0] + w[1]) / 2.0).collect();
    let strip_mass_kg_m: Vec<f64> = depth_m
        .windows(2)
        .map(|s| added_mass_kg_m((s[0] + s[1]) / 2.0, rho))
        .collect();
    let tail_mass_kg_m = added_mass_kg_m(depth_m[0], rho);
    let four_point = np >= 4
        && match settings.tail_tangent {
            TailTangent::FirstStrip => false,
            TailTangent::FourPoint => true,
            TailTangent::Auto => strip_segment[0]
                .is_none_or(|s| strip_segment[..3.min(ns)].iter().all(|x| *x == Some(s))),
        };
    let tail_weights = endpoint_derivative_weights(&motion.a_m[..4.min(np)]);

    let n_seg = segments.len();
    let mut strip_normal = vec![vec![0.0; n_t]; ns];
    let mut strip_force = vec![vec![[0.0; 2]; n_t]; ns];
    let mut strip_centre = vec![vec![[0.0; 2]; n_t]; ns];
    let mut trailing_edge = vec![[0.0; 2]; n_t];
    let mut toe_point = vec![[0.0; 2]; n_t];
    let mut thrust = vec![0.0; n_t];
    let mut tail_thrust = vec![0.0; n_t];
    let mut tail_side = vec![0.0; n_t];
    let mut side = vec![0.0; n_t];
    let mut wake_power = vec![0.0; n_t];
    let mut seg_thrust = vec![vec![0.0; n_t]; n_seg];
    let mut seg_pos = vec![vec![0.0; n_t]; n_seg];
    let mut seg_neg = vec![vec![0.0; n_t]; n_seg];
    let mut seg_pos_centre = vec![vec![None; n_t]; n_seg];
    let mut seg_neg_centre = vec![vec![None; n_t]; n_seg];
    let mut pos_moment = vec![0.0; n_seg];
    let mut neg_moment = vec![0.0; n_seg];
    // Momentum of the water beside the body, Σ m w n Δa (forward and z
    // components), in total and per segment, at the first and last sample:
    // the mean of its time derivative over the record is exactly
    // ΔG / duration (issue 11, point 6), with no quadrature of the
    // spline's piecewise-linear accelerations.
    let mut momentum = [[0.0; 2]; 2];
    let mut forward_momentum = vec![0.0; n_t];
    let mut seg_momentum = vec![[0.0; 2]; n_seg];
    let mut seg_momentum_first = vec![0.0; n_seg];
    let mut tangents = vec![(1.0, 0.0); ns];
    // Convective momentum flux u m w n at each point (internal frame).
    let mut flux = vec![[0.0; 2]; np];
    let point_mass_kg_m: Vec<f64> = depth_m.iter().map(|s| added_mass_kg_m(*s, rho)).collect();

    for k in 0..n_t {
        let mut fx_total = 0.0;
        let mut fz_total = 0.0;
        let mut g = [0.0; 2];
        pos_moment.fill(0.0);
        neg_moment.fill(0.0);
        seg_momentum.iter_mut().for_each(|m| *m = [0.0; 2]);
        for i in 0..ns {
            let (dx, dz) = (
                xk[i + 1][k].value - xk[i][k].value,
                zk[i + 1][k].value - zk[i][k].value,
            );
            let len = dx.hypot(dz);
            if len <= 1e-9 * da[i] {
                return Err(LighthillError::DegenerateStrip {
                    strip: i,
                    t_s: grid[k],
                });
            }
            tangents[i] = (dx / len, dz / len);
        }
        // Trailing-edge term of eq. 4.10 at a = 0: the toes' velocity with
        // the body's tangent there (see `TailTangent`).
        let (vx0, vz0) = (xk[0][k].first, zk[0][k].first);
        let (tx0, tz0) = if four_point {
            let (mut tx, mut tz) = (0.0, 0.0);
            for (j, c) in tail_weights.iter().enumerate() {
                tx += c * xk[j][k].value;
                tz += c * zk[j][k].value;
            }
            let len = tx.hypot(tz);
            if len <= 1e-9 {
                return Err(LighthillError::DegenerateStrip {
                    strip: 0,
                    t_s: grid[k],
                });
            }
            (tx / len, tz / len)
        } else {
            tangents[0]
        };
        let w0 = vx0 * -tz0 + vz0 * tx0;
        let u0 = vx0 * tx0 + vz0 * tz0;
        let m0 = tail_mass_kg_m;
        flux[0] = [u0 * m0 * w0 * -tz0, u0 * m0 * w0 * tx0];
        // Interior points: the tangent bisects the neighbouring strips'.
        for j in 1..np - 1 {
            let (ta, tb) = (tangents[j - 1], tangents[j]);
            let (bx, bz) = (ta.0 + tb.0, ta.1 + tb.1);
            let bl = bx.hypot(bz).max(1e-12);
            let (tx, tz) = (bx / bl, bz / bl);
            let (vx, vz) = (xk[j][k].first, zk[j][k].first);
            let (w, u) = (-vx * tz + vz * tx, vx * tx + vz * tz);
            let mwu = point_mass_kg_m[j] * w * u;
            flux[j] = [mwu * -tz, mwu * tx];
        }
        // No flux at the head: eq. 4.9 has no head term, so the strips'
        // convective parts telescope to −F_0, the trailing edge's.
        flux[np - 1] = [0.0; 2];
        for i in 0..ns {
            let (x0, x1) = (xk[i][k], xk[i + 1][k]);
            let (z0, z1) = (zk[i][k], zk[i + 1][k]);
            let len = (x1.value - x0.value).hypot(z1.value - z0.value);
            let (tx, tz) = tangents[i];
            // Rate of turning of the tangent: the part of the relative
            // end-point velocity normal to the strip, over its length.
            let (ddx, ddz) = (x1.first - x0.first, z1.first - z0.first);
            let along = tx * ddx + tz * ddz;
            let (tdx, tdz) = ((ddx - tx * along) / len, (ddz - tz * along) / len);
            let (nx, nz) = (-tz, tx);
            let (ndx, ndz) = (-tdz, tdx);
            // The strip centre moves with the mean of its end points.
            let (vx, vz) = ((x0.first + x1.first) / 2.0, (z0.first + z1.first) / 2.0);
            let (ax, az) = ((x0.second + x1.second) / 2.0, (z0.second + z1.second) / 2.0);
            // Eq. 4.7: w = z_t x_a − x_t z_a, the normal velocity.
            let w = vx * nx + vz * nz;
            let w_dot = ax * nx + az * nz + vx * ndx + vz * ndz;
            let m_da = strip_mass_kg_m[i] * da[i];
            // −d/dt of the strip's momentum m w n Δa (eq. 4.6): its normal
            // part is the strip normal force; both parts enter T and Q.
            let f_normal = -m_da * w_dot;
            let fx = -m_da * (w_dot * nx + w * ndx);
            let fz = -m_da * (w_dot * nz + w * ndz);
            strip_normal[i][k] = f_normal;
            fx_total += fx;
            fz_total += fz;
            g[0] += m_da * w * nx;
            g[1] += m_da * w * nz;
            // Lighthill 1971's force per unit length,
            // −(∂/∂t − ∂/∂a (u ·)) (m w n), integrated over the strip.
            let cx = fx + flux[i + 1][0] - flux[i][0];
            let cz = fz + flux[i + 1][1] - flux[i][1];
            strip_force[i][k] = [dir * cx, cz];
            strip_centre[i][k] = [
                dir * (x0.value + x1.value) / 2.0,
                (z0.value + z1.value) / 2.0,
            ];
            if let Some(s) = strip_segment[i] {
                seg_thrust[s][k] += fx;
                seg_momentum[s][0] += m_da * w * nx;
                if f_normal > 0.0 {
                    seg_pos[s][k] += f_normal;
                    pos_moment[s] += strip_a_m[i] * f_normal;
                } else {
                    seg_neg[s][k] += f_normal;
                    neg_moment[s] += strip_a_m[i] * f_normal;
                }
            }
        }
        let tail_x = m0 * w0 * vz0 - 0.5 * m0 * w0 * w0 * tx0;
        let tail_z = -m0 * w0 * vx0 - 0.5 * m0 * w0 * w0 * tz0;
        let half_mw2 = 0.5 * m0 * w0 * w0;
        trailing_edge[k] = [dir * half_mw2 * tx0, half_mw2 * tz0];
        toe_point[k] = [dir * xk[0][k].value, zk[0][k].value];
        tail_thrust[k] = tail_x;
        tail_side[k] = tail_z;
        thrust[k] = tail_x + fx_total;
        side[k] = tail_z + fz_total;
        wake_power[k] = 0.5 * m0 * w0 * w0 * u0;
        if let Some(s) = strip_segment[0] {
            seg_thrust[s][k] += tail_x;
        }
        for s in 0..n_seg {
            if seg_pos[s][k] > 0.0 {
                seg_pos_centre[s][k] = Some(pos_moment[s] / seg_pos[s][k]);
            }
            if seg_neg[s][k] < 0.0 {
                seg_neg_centre[s][k] = Some(neg_moment[s] / seg_neg[s][k]);
            }
        }
        forward_momentum[k] = g[0];
        if k == 0 {
            momentum[0] = g;
            for s in 0..n_seg {
                seg_momentum_first[s] = seg_momentum[s][0];
            }
        }
        if k == n_t - 1 {
            momentum[1] = g;
        }
    }

    let useful_power: Vec<f64> = thrust.iter().zip(&speed).map(|(t, u)| t * u).collect();

    // Means and work in the exact form: the momentum term −dG/dt averages
    // to −ΔG / duration, and ∫ −(dG/dt) U dt = −[G U] + ∫ G U̇ dt (parts), so
    // only the smooth trailing-edge terms (velocities, not accelerations)
    // and G U̇ are left to the trapezoid.
    let (g_first, g_last) = (momentum[0], momentum[1]);
    let mean_thrust_n = mean_uniform(&tail_thrust) - (g_last[0] - g_first[0]) / duration_s;
    let mean_side_force_n = mean_uniform(&tail_side) - (g_last[1] - g_first[1]) / duration_s;
    let mean_speed_m_s = mean_uniform(&speed);
    let tail_power: Vec<f64> = tail_thrust.iter().zip(&speed).map(|(t, u)| t * u).collect();
    let g_u_dot: Vec<f64> = forward_momentum
        .iter()
        .zip(&speed_dot)
        .map(|(g, ud)| g * ud)
        .collect();
    let g_u_dot_mean = mean_uniform(&g_u_dot);
    let mean_useful_power_w = mean_uniform(&tail_power)
        - (g_last[0] * speed[n_t - 1] - g_first[0] * speed[0]) / duration_s
        + g_u_dot_mean;
    let mean_wake_power_w = mean_uniform(&wake_power);
    for (what, v) in [
        ("thrust", mean_thrust_n),
        ("side force", mean_side_force_n),
        ("speed", mean_speed_m_s),
        ("useful power", mean_useful_power_w),
        ("wake power", mean_wake_power_w),
    ] {
        if !v.is_finite() {
            return Err(LighthillError::NonFiniteResult(what));
        }
    }
    let work_out_j = mean_useful_power_w * duration_s;
    let wake_energy_j = mean_wake_power_w * duration_s;

    // Rounding noise of a body that does (almost) nothing must not turn into
    // an efficiency or shares: compare with the added-mass scales.
    let added_mass_kg: f64 = strip_mass_kg_m.iter().zip(&da).map(|(m, d)| m * d).sum();
    let v_max_m_s = xk
        .iter()
        .zip(&zk)
        .flat_map(|(xs, zs)| xs.iter().zip(zs).map(|(x, z)| x.first.hypot(z.first)))
        .fold(0.0, f64::max);
    let body_m = motion.a_m[np - 1] - motion.a_m[0];
    let force_floor_n = 1e-9 * added_mass_kg * v_max_m_s * v_max_m_s / body_m;
    let energy_floor_j = force_floor_n * (body_m + v_max_m_s * duration_s);

    let mut caveats = Vec::new();
    let total_j = work_out_j + wake_energy_j;
    let (froude_efficiency, wake_fraction) = if mean_speed_m_s <= 0.0 {
        caveats.push(Caveat::NoForwardSpeed { mean_speed_m_s });
        (None, None)
    } else if total_j <= energy_floor_j {
        caveats.push(Caveat::NoEnergyInput);
        (None, None)
    } else {
        (Some(work_out_j / total_j), Some(wake_energy_j / total_j))
    };
    let has_thrust = mean_thrust_n > force_floor_n;
    if !has_thrust && !segments.is_empty() {
        caveats.push(Caveat::NoNetThrust { mean_thrust_n });
    }

    let segments_out = segments
        .iter()
        .zip(seg_thrust)
        .zip(seg_pos.into_iter().zip(seg_neg))
        .zip(seg_pos_centre.into_iter().zip(seg_neg_centre))
        .enumerate()
        .map(|(si, (((seg, thrust_n), (pos, neg)), (pos_c, neg_c)))| {
            // The segment's momentum part in the exact form; the tail
            // segment adds the trailing-edge term's mean.
            let mut mean = -(seg_momentum[si][0] - seg_momentum_first[si]) / duration_s;
            if strip_segment[0] == Some(si) {
                mean += mean_uniform(&tail_thrust);
            }
            SegmentForces {
                name: seg.name.clone(),
                strips: seg.strips(),
                positive_force_n: pos,
                positive_centre_a_m: pos_c,
                negative_force_n: neg,
                negative_centre_a_m: neg_c,
                thrust_n,
                mean_thrust_n: mean,
                thrust_share: has_thrust.then(|| mean / mean_thrust_n),
            }
        })
        .collect();

    // Equivalent drag (thesis eq. 5.1): quadratic in the swimming speed,
    // scaled so its mean over the record is the mean thrust, spread over the
    // strips by planform area (skin friction scales with wetted area, whose
    // perimeter scales with the breadth for similar sections).
    let u_abs_u: Vec<f64> = speed.iter().map(|u| u * u.abs()).collect();
    let mean_u_abs_u = mean_uniform(&u_abs_u);
    let drag = (has_thrust && mean_speed_m_s > 0.0 && mean_u_abs_u > 0.0).then(|| {
        let k = mean_thrust_n / mean_u_abs_u;
        let areas: Vec<f64> = depth_m
            .windows(2)
            .zip(&da)
            .map(|(s, d)| (s[0] + s[1]) / 2.0 * d)
            .collect();
        let total: f64 = areas.iter().sum();
        let strip_share = if total > 0.0 {
            areas.iter().map(|a| a / total).collect()
        } else {
            vec![1.0 / ns as f64; ns]
        };
        EquivalentDrag {
            drag_area_m2: 2.0 * k / rho,
            drag_n: u_abs_u.iter().map(|v| k * v).collect(),
            mean_drag_n: k * mean_u_abs_u,
            strip_share,
            direction: [-dir, 0.0],
        }
    });

    let edge_s = 2.0 * duration_s / (motion.frames() - 1) as f64;
    let peak_window_s = if duration_s > 3.0 * edge_s {
        [t0 + edge_s, t1 - edge_s]
    } else {
        [t0, t1]
    };
    let in_window = |t: &f64| *t >= peak_window_s[0] && *t <= peak_window_s[1];
    let peak_thrust_n = grid
        .iter()
        .zip(&thrust)
        .filter(|(t, _)| in_window(t))
        .fold(f64::NEG_INFINITY, |m, (_, v)| m.max(*v));
    let peak_side_force_n = grid
        .iter()
        .zip(&side)
        .filter(|(t, _)| in_window(t))
        .fold(0.0_f64, |m, (_, v)| m.max(v.abs()));

    Ok(LighthillResult {
        t_s: grid,
        swim_direction: dir,
        peak_thrust_n,
        peak_side_force_n,
        peak_window_s,
        mean_side_force_n,
        thrust_n: thrust,
        tail_thrust_n: tail_thrust,
        side_force_n: side,
        speed_m_s: speed,
        useful_power_w: useful_power,
        wake_power_w: wake_power,
        mean_thrust_n,
        mean_speed_m_s,
        work_out_j,
        wake_energy_j,
        mean_useful_power_w,
        mean_wake_power_w,
        wake_fraction,
        froude_efficiency,
        strip_a_m,
        strip_mass_kg_m,
        strip_normal_force_n: strip_normal,
        segments: segments_out,
        strip_force_n: strip_force,
        strip_centre_m: strip_centre,
        trailing_edge_force_n: trailing_edge,
        toe_point_m: toe_point,
        drag,
        caveats,
    })
}
