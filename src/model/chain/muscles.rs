//! The chain's musculoskeletal step: the rebuilt points placed in the pool,
//! the root's path reduced, Lighthill's loads applied, muscles recruited.

use super::SolveInput;
use crate::body::{Landmark, SegmentLengths};
use crate::model::lighthill::{BodyMotion, LighthillResult};
use std::time::Instant;

/// Chain points for the strip model, toes to finger tips.
pub(super) const CHAIN: [Landmark; 8] = [
    Landmark::ToeTip,
    Landmark::Ankle,
    Landmark::Knee,
    Landmark::Hip,
    Landmark::Shoulder,
    Landmark::Elbow,
    Landmark::Wrist,
    Landmark::Fingertip,
];

/// Lighthill on a changed root path (the residual reduction's passes).
pub(super) type Relight<'a> = dyn Fn(&[crate::body::Pose]) -> Result<LighthillResult, String> + 'a;

/// The musculoskeletal step on the solved frames: the rebuilt points placed
/// in the pool as the Lighthill step placed them, the root's path reduced
/// (`relight` re-solves Lighthill on each changed path), the reactive loads
/// and the drag applied to the segments.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_muscles(
    input: &SolveInput,
    lengths: &SegmentLengths,
    rebuilt: &[[[f64; 2]; 10]],
    frame_t_s: &[f64],
    frames: std::ops::Range<usize>,
    placed: &BodyMotion,
    lh: &LighthillResult,
    relight: &Relight,
) -> Result<crate::model::musculoskeletal::MusculoResult, String> {
    use crate::body::{Pose, Segment};
    use crate::model::musculoskeletal::model::{Lengths, ModelDef};
    use crate::model::musculoskeletal::{
        Motion, MusculoSettings, hydro_loads, inverse_dynamics_series, solve_from_series,
    };
    use crate::model::residual_reduction::{self as rr, Evaluation};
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
