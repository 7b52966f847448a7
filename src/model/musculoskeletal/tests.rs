use super::dynamics::{forward_dynamics, inverse_dynamics};
use super::model::{Lengths, ModelDef};
use super::*;
use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};

fn swimmer() -> VirtualSwimmer {
    VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1))
}

fn scaled(sw: &VirtualSwimmer, def: &ModelDef) -> Model {
    def.scale(
        &Lengths::from_swimmer(&sw.lengths, sw.params.height_m),
        sw.params.mass_kg,
        1.0,
    )
    .unwrap()
}

fn motion(model: &Model, sw: &VirtualSwimmer, t_end: f64, rate: f64) -> Motion {
    let t: Vec<f64> = (0..=((t_end * rate) as usize))
        .map(|k| k as f64 / rate)
        .collect();
    let poses: Vec<Pose> = t.iter().map(|&x| sw.pose(x)).collect();
    Motion::from_poses(model, &t, &poses).unwrap()
}

/// Standing still with no loads: the root must carry the body's net weight
/// (weight minus buoyancy), and no joint moves.
#[test]
fn static_body_root_residual_is_net_weight() {
    let sw = swimmer();
    let m = scaled(&sw, &ModelDef::default_model());
    let q = motion(&m, &sw, 0.1, 100.0).q[0].clone();
    let poses = m.poses(&q);
    let nb = m.bodies.len();
    let id = inverse_dynamics(&m, &poses, &vec![[0.0; 2]; nb], &vec![0.0; nb], &[]);
    let net_up: f64 = (0..nb).map(|b| m.net_buoyancy_n(b)).sum();
    assert!(
        (id.residual_force_n[1] + net_up).abs() < 1e-9,
        "{:?} vs {net_up}",
        id.residual_force_n
    );
    assert!(id.residual_force_n[0].abs() < 1e-9);
    // A body slightly denser than water needs support of a few tens of N.
    assert!(net_up < 0.0 && net_up > -100.0, "{net_up}");
}

/// Forward kinematics reproduces the swimmer's landmarks.
#[test]
fn model_pose_matches_the_landmarks() {
    use crate::body::Landmark as L;
    let sw = swimmer();
    let m = scaled(&sw, &ModelDef::default_model());
    let mo = motion(&m, &sw, 0.5, 50.0);
    for (k, &t) in mo.t_s.iter().enumerate() {
        let p = m.poses(&mo.q[k]);
        let truth = sw.pose(t);
        let idx = |name: &str| m.bodies.iter().position(|b| b.name == name).unwrap();
        let close = |a: [f64; 2], b: [f64; 2]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() < 1e-9
        };
        assert!(close(p.origin[idx("shank_r")], truth.get(L::Knee)));
        assert!(close(p.origin[idx("foot_l")], truth.get(L::Ankle)));
        assert!(close(p.origin[idx("arms")], truth.get(L::Shoulder)));
        assert!(close(p.origin[idx("hands")], truth.get(L::Wrist)));
    }
}

/// The acceptance: integrating the forward dynamics (Lagrangian,
/// an independent formulation) under the computed joint moments, the root
/// residual and the same external loads reproduces the prescribed joint
/// accelerations, and the joint angles within 1° over one kick cycle.
#[test]
fn forward_dynamics_round_trip_reproduces_the_motion() {
    let sw = swimmer();
    let m = scaled(&sw, &ModelDef::default_model());
    let period = 1.0 / sw.params.kick_frequency_hz;
    let mo = motion(&m, &sw, period + 0.2, 200.0);
    let foot = m.bodies.iter().position(|b| b.name == "foot_r").unwrap();
    // A pulsating load on the right foot, like the hydrodynamic force.
    let grid_t: Vec<f64> = (0..400).map(|k| k as f64 * 0.0025).collect();
    let load = LoadSeries {
        body: "foot_r".into(),
        t_s: grid_t.clone(),
        force_n: grid_t
            .iter()
            .map(|t| [20.0, 150.0 * (17.3 * t).sin()])
            .collect(),
        point_m: grid_t
            .iter()
            .map(|&t| {
                let q = m.poses(&interp_q(&mo, t));
                m.point(&q, foot, [0.1, 0.0])
            })
            .collect(),
    };
    // A fine grid, so interpolating the moments between samples adds little.
    let settings = MusculoSettings {
        sample_rate_hz: 1000.0,
        ..Default::default()
    };
    let res = solve(&m, &mo, std::slice::from_ref(&load), &settings).unwrap();
    // Generalised forces along the grid: root residual then joint moments.
    let nq = m.n_q();
    let tau_at = |t: f64| -> Vec<f64> {
        let k = ((t - res.t_s[0]) / (res.t_s[1] - res.t_s[0]))
            .floor()
            .clamp(0.0, (res.t_s.len() - 2) as f64) as usize;
        let w = (t - res.t_s[k]) / (res.t_s[k + 1] - res.t_s[k]);
        let lerp = |a: f64, b: f64| a + w * (b - a);
        let mut v = vec![
            lerp(res.residual_force_n[k][0], res.residual_force_n[k + 1][0]),
            lerp(res.residual_force_n[k][1], res.residual_force_n[k + 1][1]),
            lerp(res.residual_moment_nm[k], res.residual_moment_nm[k + 1]),
        ];
        for j in 0..m.joints.len() {
            v.push(lerp(
                res.joint_moment_nm[j][k],
                res.joint_moment_nm[j][k + 1],
            ));
        }
        v
    };
    let load_at = |t: f64| -> Vec<(usize, [f64; 2], [f64; 2])> {
        let f = super::interp(&load.t_s, &load.force_n, t);
        let p = super::interp(&load.t_s, &load.point_m, t);
        vec![(foot, f, p)]
    };
    // Start a few samples in, away from the spline's ends.
    let t_start = 0.1;
    let (mut q, mut qd) = state_at(&mo, t_start);
    let h = 0.001;
    let steps = (period / h).round() as usize;
    let mut worst_deg: f64 = 0.0;
    let deriv =
        |q: &[f64], qd: &[f64], t: f64| forward_dynamics(&m, q, qd, &tau_at(t), &load_at(t));
    let mut worst_acc: f64 = 0.0;
    for s in 0..steps {
        let t = t_start + s as f64 * h;
        {
            let (qt, qdt) = state_at(&mo, t);
            let at = deriv(&qt, &qdt, t);
            for c in 3..nq {
                let sp = spline_of(&mo, c).evaluate(t).second;
                worst_acc = worst_acc.max((at[c] - sp).abs());
            }
        }
        // RK4 on (q, q̇).
        let a1 = deriv(&q, &qd, t);
        let q2: Vec<f64> = (0..nq).map(|i| q[i] + 0.5 * h * qd[i]).collect();
        let v2: Vec<f64> = (0..nq).map(|i| qd[i] + 0.5 * h * a1[i]).collect();
        let a2 = deriv(&q2, &v2, t + 0.5 * h);
        let q3: Vec<f64> = (0..nq).map(|i| q[i] + 0.5 * h * v2[i]).collect();
        let v3: Vec<f64> = (0..nq).map(|i| qd[i] + 0.5 * h * a2[i]).collect();
        let a3 = deriv(&q3, &v3, t + 0.5 * h);
        let q4: Vec<f64> = (0..nq).map(|i| q[i] + h * v3[i]).collect();
        let v4: Vec<f64> = (0..nq).map(|i| qd[i] + h * a3[i]).collect();
        let a4 = deriv(&q4, &v4, t + h);
        for i in 0..nq {
            q[i] += h / 6.0 * (qd[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
            qd[i] += h / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]);
        }
        let truth = interp_q(&mo, t + h);
        for j in 0..m.joints.len() {
            worst_deg = worst_deg.max((q[3 + j] - truth[3 + j]).abs().to_degrees());
        }
    }
    println!(
        "round trip over one kick: worst joint-angle error {worst_deg:.4}°, worst joint acceleration mismatch {worst_acc:.4} rad/s²"
    );
    // The direct check: at the true states, the forward dynamics under the
    // computed moments gives the spline's joint accelerations (measured
    // 2e-4 rad/s² of peaks ~500 rad/s²; the 1 kHz moment samples are
    // interpolated linearly, hence not round-off).
    assert!(
        worst_acc < 0.01,
        "joint acceleration mismatch {worst_acc} rad/s²"
    );
    // Open loop over a whole kick the light foot's small mismatches grow
    // (0.0004° after 50 ms, 0.47° after 300 ms: the chain is unstable
    // without feedback), so the drift bound is looser than the mismatch.
    assert!(worst_deg < 1.0, "worst joint-angle error {worst_deg}°");
}

fn spline_of(mo: &Motion, c: usize) -> crate::analysis::quintic::Interpolant {
    let col: Vec<f64> = mo.q.iter().map(|r| r[c]).collect();
    crate::analysis::quintic::Interpolant::new(&mo.t_s, &col, super::TIME_SPLINE).unwrap()
}

fn interp_q(mo: &Motion, t: f64) -> Vec<f64> {
    (0..mo.q[0].len())
        .map(|c| spline_of(mo, c).value(t))
        .collect()
}

fn state_at(mo: &Motion, t: f64) -> (Vec<f64>, Vec<f64>) {
    let n = mo.q[0].len();
    let e: Vec<_> = (0..n).map(|c| spline_of(mo, c).evaluate(t)).collect();
    (
        e.iter().map(|p| p.value).collect(),
        e.iter().map(|p| p.first).collect(),
    )
}

/// Every feasible frame of a swimming run balances to 1e-6 N·m, the
/// activities are sensible and the work is positive.
#[test]
fn swimming_run_recruits_and_balances() {
    let sw = swimmer();
    let m = scaled(&sw, &ModelDef::default_model());
    let mo = motion(&m, &sw, 2.0 / sw.params.kick_frequency_hz, 100.0);
    let res = solve(&m, &mo, &[], &MusculoSettings::default()).unwrap();
    println!(
        "max balance error {:.2e} N·m, infeasible {}, mean max activity {:.3}, W+ {:.1} J, W- {:.1} J, clamped {}",
        res.max_balance_error_nm,
        res.infeasible.len(),
        res.mean_max_activity,
        res.muscle_work_positive_j,
        res.muscle_work_negative_j,
        res.strength_clamped_samples
    );
    assert!(res.max_balance_error_nm <= 1e-6);
    assert!(
        res.infeasible.is_empty(),
        "{:?}",
        &res.infeasible[..res.infeasible.len().min(5)]
    );
    assert!(res.mean_max_activity > 0.0 && res.mean_max_activity < 1.0);
    assert!(res.muscle_work_positive_j > 0.0);
    assert!(res.legs_to_trunk_activity.is_some());
}

#[test]
fn bad_and_infeasible_input_is_reported_not_a_panic() {
    let sw = swimmer();
    let def = ModelDef::default_model();
    let m = scaled(&sw, &def);
    let mo = motion(&m, &sw, 0.3, 100.0);
    let nan = LoadSeries {
        body: "foot_r".into(),
        t_s: vec![0.0, 0.3],
        force_n: vec![[f64::NAN, 0.0], [0.0, 0.0]],
        point_m: vec![[0.0, 0.0], [0.0, 0.0]],
    };
    assert!(matches!(
        solve(&m, &mo, &[nan], &MusculoSettings::default()),
        Err(MusculoError::Loads(_))
    ));
    let unknown = LoadSeries {
        body: "tail".into(),
        t_s: vec![0.0],
        force_n: vec![[0.0; 2]],
        point_m: vec![[0.0; 2]],
    };
    assert!(
        solve(&m, &mo, &[unknown], &MusculoSettings::default())
            .unwrap_err()
            .to_string()
            .contains("tail")
    );
    // Without knee extensors the knees cannot be held against the load.
    let mut weak = def.clone();
    weak.muscles
        .retain(|mu| !mu.name.starts_with("vasti") && !mu.name.starts_with("rect_fem"));
    let m2 = scaled(&sw, &weak);
    let res = solve(&m2, &mo, &[], &MusculoSettings::default()).unwrap();
    assert!(
        !res.infeasible.is_empty(),
        "some frames need knee extension"
    );
    // NaN kinematics.
    let mut poses: Vec<Pose> = mo.t_s.iter().map(|&t| sw.pose(t)).collect();
    poses[3].points[2] = [f64::NAN, 0.0];
    assert!(
        Motion::from_poses(&m, &mo.t_s, &poses)
            .unwrap_err()
            .to_string()
            .contains("frame 3")
    );
}

#[test]
#[ignore]
fn diagnose_fd_vs_id() {
    let sw = swimmer();
    let m = scaled(&sw, &ModelDef::default_model());
    let mo = motion(&m, &sw, 0.6, 200.0);
    let res = solve(&m, &mo, &[], &MusculoSettings::default()).unwrap();
    for k in [30usize, 60, 90] {
        let t = res.t_s[k];
        let (q, qd) = state_at(&mo, t);
        let qdd: Vec<f64> = (0..q.len())
            .map(|c| spline_of(&mo, c).evaluate(t).second)
            .collect();
        let mut tau = vec![
            res.residual_force_n[k][0],
            res.residual_force_n[k][1],
            res.residual_moment_nm[k],
        ];
        for j in 0..m.joints.len() {
            tau.push(res.joint_moment_nm[j][k]);
        }
        let a = forward_dynamics(&m, &q, &qd, &tau, &[]);
        println!("t {t:.3}");
        for c in 0..q.len() {
            println!("  q{c}: spline {:+.4}  fd {:+.4}", qdd[c], a[c]);
        }
    }
}

/// Each joint kind's range over two kicks of the t1 and t2 swimmers
/// (radians, [min, max]), from the motion the muscle step sees.
fn swimmer_rom() -> std::collections::BTreeMap<&'static str, [f64; 2]> {
    let mut rom = std::collections::BTreeMap::new();
    for tech in [Technique::T1, Technique::T2] {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(tech, 1));
        let m = scaled(&sw, &ModelDef::default_model());
        let mo = motion(&m, &sw, 2.0 / sw.params.kick_frequency_hz, 200.0);
        for (j, d) in m.joints.iter().enumerate() {
            let kind = ["lumbar", "hip", "knee", "ankle"]
                .into_iter()
                .find(|k| d.name.starts_with(k) || (*k == "lumbar" && d.name == "lumbar"));
            let Some(kind) = kind else { continue };
            let e = rom
                .entry(kind)
                .or_insert([f64::INFINITY, f64::NEG_INFINITY]);
            for q in &mo.q {
                e[0] = e[0].min(q[3 + j]);
                e[1] = e[1].max(q[3 + j]);
            }
        }
    }
    rom
}

/// The model at its reference stature (where the file's lengths hold).
fn reference_model(def: &ModelDef) -> Model {
    let h = def.reference_stature_m;
    def.scale(
        &Lengths::from_swimmer(&crate::body::SegmentLengths::from_height(h), h),
        75.0,
        1.0,
    )
    .unwrap()
}

/// Prints the swimmer's ranges, the source (gait) parameters' fibre-length
/// ranges over them, and the mapping. Run with `--ignored --nocapture` to
/// regenerate the data file's numbers.
#[test]
#[ignore]
fn print_operating_range_mapping() {
    // Read from disk, so the file can be iterated on without a rebuild.
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/model/uus_sagittal.json");
    let def = ModelDef::load(&path).unwrap();
    let rom = swimmer_rom();
    for (k, r) in &rom {
        println!(
            "swimmer {k}: {:.1} .. {:.1} deg",
            r[0].to_degrees(),
            r[1].to_degrees()
        );
    }
    let map = def
        .operating_range_mapping
        .clone()
        .expect("mapping in the file");
    let m = reference_model(&def);
    let reference: Vec<(f64, f64)> = def
        .muscles
        .iter()
        .map(|md| {
            (
                md.reference_optimal_fibre_length_m
                    .unwrap_or(md.optimal_fibre_length_m),
                md.reference_tendon_slack_length_m
                    .unwrap_or(md.tendon_slack_length_m),
            )
        })
        .collect();
    let mapped = muscles::map_operating_range(&m, &map, &reference).unwrap();
    let mut applied = def.clone();
    for (md, p) in applied.muscles.iter_mut().zip(&mapped) {
        md.optimal_fibre_length_m = p.0;
        md.tendon_slack_length_m = p.1;
    }
    let ranges = fibre_ranges(&applied);
    for (((md, r), p), (_, lo, hi)) in def.muscles.iter().zip(&reference).zip(&mapped).zip(&ranges)
    {
        println!(
            "MAP {} {:.4} {:.4} {:.5} {:.5} l~ {lo:.3}..{hi:.3}",
            md.name, r.0, r.1, p.0, p.1
        );
    }
}

/// Issue 11 point 5 on the t1 swimmer's own frames (3 kicks, the whole
/// chain with hydrodynamic loads, problems kept as `--keep-problems`
/// writes them): every feasible frame's β equals the independent simplex
/// optimum to 1e-6 relative.
#[test]
fn minmax_beta_matches_an_independent_simplex_on_the_t1_swimmer() {
    use crate::model::recruitment::{RecruitmentRecord, RecruitmentStatus, minmax_simplex};
    let mut input = crate::bench::synthetic_solve_input_for(3, Technique::T1);
    input.settings.keep_problems = true;
    let out = crate::model::chain::solve_chain(&input).unwrap();
    let m = out.muscles.expect("muscles ran");
    assert!(m.problems.len() > 200, "{}", m.problems.len());
    let mut worst: f64 = 0.0;
    let mut methods = std::collections::BTreeMap::new();
    let mut lowered = 0;
    let mut checked = 0;
    for line in &m.problems {
        let rec = RecruitmentRecord::from_json(line).unwrap();
        *methods
            .entry(format!("{:?}", rec.outcome.method))
            .or_insert(0) += 1;
        if rec.outcome.minmax_tie_break_used.is_some_and(|e| e < 1e-4) {
            lowered += 1;
        }
        if rec.outcome.status != RecruitmentStatus::Feasible {
            continue;
        }
        let exact = minmax_simplex(&rec.problem)
            .unwrap()
            .expect("feasible for the simplex too");
        let e = (rec.outcome.max_activity - exact).abs() / exact;
        worst = worst.max(e);
        checked += 1;
        assert!(
            e < 1e-6,
            "β {} vs simplex {exact}",
            rec.outcome.max_activity
        );
    }
    println!(
        "t1 swimmer: {checked} feasible frames, worst |β − β_simplex|/β_simplex {worst:.1e}; \
         tie-break lowered on {lowered}; methods {methods:?}"
    );
    assert!(checked > 200);
}

/// Checks a written `recruitment_problems.jsonl` (from `poolside solve RUN
/// --keep-problems`) against the independent simplex:
/// `POOLSIDE_PROBLEMS=RUN/recruitment_problems.jsonl cargo test --lib
/// written_problems_check -- --ignored --nocapture`.
#[test]
#[ignore]
fn written_problems_check() {
    use crate::model::recruitment::{RecruitmentRecord, RecruitmentStatus, minmax_simplex};
    let path = std::env::var("POOLSIDE_PROBLEMS").expect("set POOLSIDE_PROBLEMS to a jsonl file");
    let text = std::fs::read_to_string(&path).unwrap();
    let (mut worst, mut checked, mut infeasible) = (0.0f64, 0, 0);
    let mut worst_written: f64 = 0.0;
    let mut rec_now: Option<crate::model::recruitment::Recruiter> = None;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let rec = RecruitmentRecord::from_json(line).unwrap();
        // The written outcome, and this build's answer to the same problem.
        let r = rec_now.get_or_insert_with(|| {
            crate::model::recruitment::Recruiter::new(rec.settings.clone()).unwrap()
        });
        let now = r.solve(&rec.problem).unwrap();
        if now.status != RecruitmentStatus::Feasible {
            infeasible += 1;
            continue;
        }
        let exact = minmax_simplex(&rec.problem).unwrap().expect("feasible");
        if rec.outcome.status == RecruitmentStatus::Feasible {
            worst_written = worst_written.max((rec.outcome.max_activity - exact).abs() / exact);
        }
        let rec = RecruitmentRecord {
            outcome: now,
            ..rec
        };
        let e = (rec.outcome.max_activity - exact).abs() / exact;
        if e > worst {
            println!(
                "  worse: β {} simplex {exact} bound {:?} ε {:?} {:?} residual {:.1e} N·m",
                rec.outcome.max_activity,
                rec.outcome.minmax_lower_bound,
                rec.outcome.minmax_tie_break_used,
                rec.outcome.method,
                rec.outcome.residual_nm
            );
        }
        worst = worst.max(e);
        checked += 1;
        assert!(
            e < 1e-6,
            "β {} vs simplex {exact}",
            rec.outcome.max_activity
        );
    }
    println!(
        "{path}: {checked} feasible frames checked, {infeasible} infeasible; worst relative β error {worst:.1e} \
         (as written in the file: {worst_written:.1e})"
    );
    assert!(checked > 0);
}

/// Normalised fibre length range of every muscle over the t1 and t2
/// motions: (name, min, max).
fn fibre_ranges(def: &ModelDef) -> Vec<(String, f64, f64)> {
    let mut out: Vec<(String, f64, f64)> = def
        .muscles
        .iter()
        .map(|m| (m.name.clone(), f64::INFINITY, f64::NEG_INFINITY))
        .collect();
    for tech in [Technique::T1, Technique::T2] {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(tech, 1));
        let m = scaled(&sw, def);
        let mo = motion(&m, &sw, 2.0 / sw.params.kick_frequency_hz, 200.0);
        for q in &mo.q {
            let p = m.poses(q);
            for (i, mu) in m.muscles.iter().enumerate() {
                let l = muscles::normalised_fibre_length(mu, muscles::length(&m, &p, mu));
                out[i].1 = out[i].1.min(l);
                out[i].2 = out[i].2.max(l);
            }
        }
    }
    out
}

/// The file's muscle lengths are the mapping of its source (gait)
/// parameters onto the swimmer's range (reproducible from the file alone,
/// to the 0.1 mm the file is rounded to), and the file's target range
/// covers the t1 and t2 swimmers' motion.
#[test]
fn operating_range_mapping_reproduces_the_data_file() {
    let def = ModelDef::default_model();
    let map = def
        .operating_range_mapping
        .clone()
        .expect("mapping in the file");
    let m = reference_model(&def);
    let reference: Vec<(f64, f64)> = def
        .muscles
        .iter()
        .map(|md| {
            (
                md.reference_optimal_fibre_length_m
                    .expect("source Lf in the file"),
                md.reference_tendon_slack_length_m
                    .expect("source Lts in the file"),
            )
        })
        .collect();
    let mapped = muscles::map_operating_range(&m, &map, &reference).unwrap();
    for (md, p) in def.muscles.iter().zip(&mapped) {
        assert!(
            (md.optimal_fibre_length_m - p.0).abs() < 6e-5
                && (md.tendon_slack_length_m - p.1).abs() < 6e-5,
            "{}: file ({}, {}) vs mapping ({:.5}, {:.5})",
            md.name,
            md.optimal_fibre_length_m,
            md.tendon_slack_length_m,
            p.0,
            p.1
        );
    }
    for (k, r) in swimmer_rom() {
        let t = map.target_rom_deg[k];
        assert!(
            t[0] <= r[0].to_degrees() && r[1].to_degrees() <= t[1],
            "{k}: swimmer {:.1}..{:.1} outside the mapped {t:?}",
            r[0].to_degrees(),
            r[1].to_degrees()
        );
    }
}

/// Issue 12 point 6: over the t1 and t2 motions every muscle's normalised
/// fibre length stays inside the working range of the active force–length
/// curve of the muscle model the leg parameters come from (Millard et al.
/// 2013, J Biomech Eng 135:021005; OpenSim's ActiveForceLengthCurve
/// defaults): 0.4441 ≤ l̃ ≤ 1.8123, and above 0.5, where the thesis's
/// eq. 4.5 gives no force. With the source's gait lengths soleus and
/// gastrocnemius fall below 0.5 (held at the 2 % strength floor).
#[test]
fn fibre_lengths_stay_on_the_force_length_curve_over_t1_and_t2() {
    let def = ModelDef::default_model();
    let mut gait = def.clone();
    for md in &mut gait.muscles {
        md.optimal_fibre_length_m = md.reference_optimal_fibre_length_m.unwrap();
        md.tendon_slack_length_m = md.reference_tendon_slack_length_m.unwrap();
    }
    let before = fibre_ranges(&gait);
    let after = fibre_ranges(&def);
    for ((name, b0, b1), (_, a0, a1)) in before.iter().zip(&after) {
        println!("{name:<22} l̃ gait lengths {b0:.2}..{b1:.2}  mapped {a0:.2}..{a1:.2}");
    }
    assert!(
        before
            .iter()
            .any(|(n, lo, _)| n.starts_with("soleus") && *lo < 0.5),
        "the gait lengths were expected to put soleus below 0.5"
    );
    for (name, lo, hi) in &after {
        assert!(
            *lo > 0.5 && *hi <= 1.8123,
            "{name}: normalised fibre length {lo:.3}..{hi:.3}"
        );
    }
}
