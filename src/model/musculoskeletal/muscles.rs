//! Muscle geometry and strength: muscle–tendon length along the via-point
//! path, moment arms `r_j = −∂L/∂θ_j` from the path's Jacobian, and the
//! strength of thesis eq. 4.5.

use super::dynamics::BodyPoses;
use super::model::{Model, Muscle};

/// Length of a muscle's path at a pose.
pub fn length(model: &Model, poses: &BodyPoses, m: &Muscle) -> f64 {
    let pts: Vec<[f64; 2]> = m
        .path
        .iter()
        .map(|&(b, p)| model.point(poses, b, p))
        .collect();
    pts.windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum()
}

/// Moment arms about every joint (flexion positive: a muscle that shortens
/// as the joint flexes has a positive arm), from the analytic derivative of
/// the path length.
pub fn moment_arms(model: &Model, poses: &BodyPoses, m: &Muscle, out: &mut [f64]) {
    let pts: Vec<[f64; 2]> = m
        .path
        .iter()
        .map(|&(b, p)| model.point(poses, b, p))
        .collect();
    out.iter_mut().for_each(|v| *v = 0.0);
    for j in 0..model.joints.len() {
        let centre = poses.origin[model.joint_child(j)];
        let s = model.joints[j].sign;
        let mut dl = 0.0;
        for k in 0..pts.len() - 1 {
            let d = [pts[k + 1][0] - pts[k][0], pts[k + 1][1] - pts[k][1]];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-12);
            let u = [d[0] / len, d[1] / len];
            let vel = |idx: usize| -> [f64; 2] {
                if model.below_joint(m.path[idx].0, j) {
                    let r = [pts[idx][0] - centre[0], pts[idx][1] - centre[1]];
                    [-s * r[1], s * r[0]]
                } else {
                    [0.0, 0.0]
                }
            };
            let (a, b) = (vel(k), vel(k + 1));
            dl += u[0] * (b[0] - a[0]) + u[1] * (b[1] - a[1]);
        }
        out[j] = -dl;
    }
}

/// Normalised fibre length `l̃ = Lm / Lf = (Lmt − Lts) / (Lf cos γ)` (rigid
/// tendon, as [`strength`]).
pub fn normalised_fibre_length(m: &Muscle, lmt_m: f64) -> f64 {
    (lmt_m - m.l_ts_m) / (m.l_opt_m * m.pennation_rad.cos().max(0.1))
}

/// Generalised coordinates for a posture given per joint kind (radians):
/// the root at the origin, arms overhead.
pub fn posture_q(model: &Model, lumbar: f64, hip: f64, knee: f64, ankle: f64) -> Vec<f64> {
    let mut q = vec![0.0, 0.0, 0.0];
    q.extend(model.joints.iter().map(|j| {
        let d = j.dof.as_str();
        if d.starts_with("pelvis_thorax") {
            lumbar
        } else if d.starts_with("hip") {
            hip
        } else if d.starts_with("knee") {
            knee
        } else if d.starts_with("ankle") {
            ankle
        } else if d.starts_with("shoulder") {
            170f64.to_radians()
        } else {
            0.0
        }
    }));
    q
}

/// Modenese, Ceseracciu, Reggiani & Lloyd (2016, J Biomech 49:141–148):
/// choose the optimal fibre length `Lf` and tendon slack length `Lts` so that
/// the muscle's normalised fibre length over the target's range of motion
/// equals the reference's over its own, in the least-squares sense:
/// `Lmt_t(q_t) = Lf cos γ · l̃_ref(q_ref) + Lts` over paired samples. The
/// pairs here are the same relative position in each joint's range
/// (reference: the source model's gait range; target: the swimmer's), on a
/// grid of `grid_points_per_joint` per joint. `model` must be scaled to the
/// model's reference stature; `reference` gives each muscle's source
/// (Lf, Lts). Returns the mapped (Lf, Lts) per muscle, metres; muscles
/// named in `unmapped` keep their reference values.
pub fn map_operating_range(
    model: &Model,
    mapping: &super::model::RangeMapping,
    reference: &[(f64, f64)],
) -> Result<Vec<(f64, f64)>, String> {
    let rom = |m: &std::collections::BTreeMap<String, [f64; 2]>, j: &str| {
        m.get(j)
            .map(|r| [r[0].to_radians(), r[1].to_radians()])
            .ok_or_else(|| format!("operating_range_mapping: no range for '{j}'"))
    };
    let joints = ["lumbar", "hip", "knee", "ankle"];
    let mut r_rom = Vec::new();
    let mut t_rom = Vec::new();
    for j in joints {
        r_rom.push(rom(&mapping.reference_rom_deg, j)?);
        t_rom.push(rom(&mapping.target_rom_deg, j)?);
    }
    let g = mapping.grid_points_per_joint;
    if !(2..=20).contains(&g) {
        return Err("operating_range_mapping: grid_points_per_joint must be 2..20".into());
    }
    if reference.len() != model.muscles.len() {
        return Err("one reference (Lf, Lts) per muscle".into());
    }
    let at = |r: &[f64; 2], s: f64| r[0] + s * (r[1] - r[0]);
    let mut pairs = Vec::with_capacity(g.pow(4));
    for idx in 0..g.pow(4) {
        let s: Vec<f64> = (0..4)
            .map(|d| ((idx / g.pow(d as u32)) % g) as f64 / (g - 1) as f64)
            .collect();
        let pose = |rr: &[[f64; 2]]| {
            model.poses(&posture_q(
                model,
                at(&rr[0], s[0]),
                at(&rr[1], s[1]),
                at(&rr[2], s[2]),
                at(&rr[3], s[3]),
            ))
        };
        pairs.push((pose(&r_rom), pose(&t_rom)));
    }
    let mut out = Vec::with_capacity(model.muscles.len());
    for (mu, &(lf_ref, lts_ref)) in model.muscles.iter().zip(reference) {
        if mapping.unmapped.contains(&mu.name) {
            out.push((lf_ref, lts_ref));
            continue;
        }
        // Least squares for y = c·x + Lts with x = Lmt_ref − Lts_ref
        // (= Lf_ref cos γ · l̃_ref) and y = Lmt_target; then Lf = c·Lf_ref.
        let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
        for (pr, pt) in &pairs {
            let x = length(model, pr, mu) - lts_ref;
            let y = length(model, pt, mu);
            sx += x;
            sy += y;
            sxx += x * x;
            sxy += x * y;
        }
        let np = pairs.len() as f64;
        let var = sxx - sx * sx / np;
        if var <= 1e-12 * sxx.max(1e-12) {
            // No joint in the grid changes its length: keep the source.
            out.push((lf_ref, lts_ref));
            continue;
        }
        let c = (sxy - sx * sy / np) / var;
        let lts = (sy - c * sx) / np;
        let lf = c * lf_ref;
        if !(lf > 0.0 && lts > 0.0 && lf.is_finite() && lts.is_finite()) {
            return Err(format!(
                "muscle '{}': the mapping gives Lf {lf:.4} m, Lts {lts:.4} m",
                mu.name
            ));
        }
        out.push((lf, lts));
    }
    Ok(out)
}

/// Strength factors, clamped to keep every muscle able to pull a little.
pub const MIN_FACTOR: f64 = 0.02;
/// The eccentric plateau of a Hill muscle: lengthening cannot raise strength
/// without bound.
pub const MAX_VELOCITY_FACTOR: f64 = 1.8;

/// Thesis eq. 4.5 (AnyBody's AnyMuscleModel2ELin strength):
/// `F0 (2 Lm / Lf − 1)(1 − L̇m / V0)` with `V0 = −v_max` (shortening), rigid
/// tendon, fibre length `Lm = (Lmt − Lts) / cos γ`. Returns the strength and
/// whether a clamp was needed.
pub fn strength(m: &Muscle, lmt_m: f64, lmt_dot_m_s: f64) -> (f64, bool) {
    let cos_p = m.pennation_rad.cos().max(0.1);
    let lm = (lmt_m - m.l_ts_m) / cos_p;
    let lm_dot = lmt_dot_m_s / cos_p;
    let fl = 2.0 * lm / m.l_opt_m - 1.0;
    let fv = 1.0 + lm_dot / m.v_max_m_s;
    let (fl_c, fv_c) = (
        fl.clamp(MIN_FACTOR, 2.0),
        fv.clamp(MIN_FACTOR, MAX_VELOCITY_FACTOR),
    );
    (m.f0_n * fl_c * fv_c, fl_c != fl || fv_c != fv)
}

#[cfg(test)]
mod tests {
    use super::super::model::{Lengths, ModelDef};
    use super::*;
    use crate::body::{JointAngles, SegmentLengths};

    fn model() -> Model {
        ModelDef::default_model()
            .scale(
                &Lengths::from_swimmer(&SegmentLengths::from_height(1.82), 1.82),
                84.0,
                1.0,
            )
            .unwrap()
    }

    fn q_of(model: &Model, j: &JointAngles) -> Vec<f64> {
        let mut q = vec![0.0, -0.8, 0.1];
        q.extend(
            model
                .joints
                .iter()
                .map(|d| super::super::joint_value(&d.dof, j)),
        );
        q
    }

    /// The acceptance: analytic moment arms match −dL/dθ by finite
    /// differences within 1 % over each joint's range.
    #[test]
    fn moment_arms_match_finite_differences_over_the_range() {
        let m = model();
        let nj = m.joints.len();
        let mut worst: f64 = 0.0;
        let mut checked = 0;
        for step in 0..=10 {
            let f = step as f64 / 10.0;
            let ja = JointAngles {
                ankle: (-80.0 + 60.0 * f).to_radians(),
                knee: (0.0 + 80.0 * f).to_radians(),
                hip: (-15.0 + 55.0 * f).to_radians(),
                pelvis_thorax: (-10.0 + 25.0 * f).to_radians(),
                pelvic_pitch: 0.0,
                shoulder: 170f64.to_radians(),
                wrist: 0.0,
            };
            let q = q_of(&m, &ja);
            let poses = m.poses(&q);
            let mut arms = vec![0.0; nj];
            for mu in &m.muscles {
                moment_arms(&m, &poses, mu, &mut arms);
                for j in 0..nj {
                    let h = 1e-6;
                    let mut qp = q.clone();
                    let mut qn = q.clone();
                    qp[3 + j] += h;
                    qn[3 + j] -= h;
                    let fd = -(length(&m, &m.poses(&qp), mu) - length(&m, &m.poses(&qn), mu))
                        / (2.0 * h);
                    if fd.abs() < 1e-4 && arms[j].abs() < 1e-4 {
                        continue;
                    }
                    let rel = (arms[j] - fd).abs() / fd.abs().max(1e-3);
                    worst = worst.max(rel);
                    checked += 1;
                }
            }
        }
        assert!(checked > 300, "{checked}");
        assert!(worst < 0.01, "worst relative moment-arm error {worst}");
    }

    #[test]
    fn muscle_roles_have_the_right_signs() {
        let m = model();
        let ja = JointAngles {
            ankle: -60f64.to_radians(),
            knee: 30f64.to_radians(),
            hip: 10f64.to_radians(),
            pelvis_thorax: 0.0,
            pelvic_pitch: 0.0,
            shoulder: 170f64.to_radians(),
            wrist: 0.0,
        };
        let poses = m.poses(&q_of(&m, &ja));
        let mut arms = vec![0.0; m.joints.len()];
        let joint = |name: &str| m.joints.iter().position(|j| j.name == name).unwrap();
        let arm = |mu: &str, j: &str, arms: &mut Vec<f64>| {
            let muscle = m.muscles.iter().find(|x| x.name == mu).unwrap();
            moment_arms(&m, &poses, muscle, arms);
            arms[joint(j)]
        };
        assert!(
            arm("vasti_r", "knee_r", &mut arms) < -0.02,
            "vasti extend the knee"
        );
        assert!(
            arm("bifemsh_r", "knee_r", &mut arms) > 0.01,
            "biceps short head flexes the knee"
        );
        assert!(
            arm("soleus_r", "ankle_r", &mut arms) < -0.02,
            "soleus plantarflexes"
        );
        assert!(
            arm("tib_ant_r", "ankle_r", &mut arms) > 0.01,
            "tibialis anterior dorsiflexes"
        );
        assert!(
            arm("iliopsoas_r", "hip_r", &mut arms) > 0.01,
            "iliopsoas flexes the hip"
        );
        assert!(
            arm("glut_max_r", "hip_r", &mut arms) < -0.02,
            "gluteus maximus extends the hip"
        );
        assert!(
            arm("rectus_abdominis_r", "lumbar", &mut arms) > 0.05,
            "rectus flexes the trunk"
        );
        assert!(
            arm("iliocostalis_r", "lumbar", &mut arms) < -0.03,
            "erector extends the trunk"
        );
    }

    #[test]
    fn strength_follows_eq_4_5() {
        let m = &model().muscles[0];
        let lmt = m.l_ts_m + m.l_opt_m * m.pennation_rad.cos();
        let (s, clamped) = strength(m, lmt, 0.0);
        assert!((s - m.f0_n).abs() < 1e-9 && !clamped);
        // Half the optimal fibre length: zero strength (clamped to the floor).
        let (s, clamped) = strength(m, m.l_ts_m + 0.5 * m.l_opt_m * m.pennation_rad.cos(), 0.0);
        assert!(clamped && s <= MIN_FACTOR * m.f0_n + 1e-9);
        // Shortening at half the maximum speed halves it.
        let (s, _) = strength(m, lmt, -0.5 * m.v_max_m_s * m.pennation_rad.cos());
        assert!((s - 0.5 * m.f0_n).abs() < 1e-6 * m.f0_n);
    }
}
