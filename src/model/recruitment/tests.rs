use super::*;
use std::time::Instant;

fn problem(arms: Vec<Vec<f64>>, strengths: Vec<f64>, moments: Vec<f64>) -> RecruitmentProblem {
    RecruitmentProblem {
        moment_arms_m: arms,
        strengths_n: strengths,
        joint_moments_nm: moments,
        dof_names: Vec::new(),
        muscle_names: Vec::new(),
    }
}

fn label(s: &RecruitmentSettings) -> String {
    match s.criterion {
        Criterion::MinMax => "min/max".to_string(),
        Criterion::Polynomial => format!("polynomial p={}", s.polynomial_power),
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn balance_error(p: &RecruitmentProblem, f: &[f64]) -> f64 {
    p.moment_arms_m
        .iter()
        .zip(&p.joint_moments_nm)
        .map(|(row, d)| (row.iter().zip(f).map(|(c, f)| c * f).sum::<f64>() - d).abs())
        .fold(0.0, f64::max)
}

#[test]
fn one_joint_minmax_analytic() {
    let cases = [
        (vec![0.04, 0.025], vec![1200.0, 800.0], 35.0),
        (vec![0.05, 0.02, 0.035], vec![1500.0, 600.0, 2500.0], 60.0),
    ];
    for (r, nn, d) in cases {
        let p = problem(vec![r.clone()], nn.clone(), vec![d]);
        let out = recruit(&p, &RecruitmentSettings::default()).unwrap();
        let beta = d / r.iter().zip(&nn).map(|(r, n)| r * n).sum::<f64>();
        assert_eq!(out.status, RecruitmentStatus::Feasible);
        assert!(
            rel(out.max_activity, beta) < 1e-6,
            "{} vs {beta}",
            out.max_activity
        );
        for (f, n) in out.forces_n.iter().zip(&nn) {
            assert!(rel(*f, beta * n) < 1e-6, "{f} vs {}", beta * n);
        }
        assert!(balance_error(&p, &out.forces_n) < 1e-6);
        println!(
            "1-joint {} muscles: beta={beta:.9} err_rel={:.2e} residual={:.2e} N·m",
            r.len(),
            rel(out.max_activity, beta),
            out.residual_nm
        );
    }
}

/// Two dofs, two monoarticular muscles and one biarticular muscle with
/// positive arms on both. With m = r N, the optimum is
/// β = max(d1/(m1+m31), d2/(m2+m32)) when dof 1 is critical: a1 = a3 = β,
/// a2 = (d2 − m32 β)/m2.
#[test]
fn two_dof_minmax_analytic() {
    let (r1, r2, r31, r32) = (0.05, 0.04, 0.03, 0.02);
    let (n1, n2, n3) = (1000.0, 1500.0, 2000.0);
    let (d1, d2) = (80.0, 50.0);
    let p = problem(
        vec![vec![r1, 0.0, r31], vec![0.0, r2, r32]],
        vec![n1, n2, n3],
        vec![d1, d2],
    );
    let (m1, m2, m31, m32) = (r1 * n1, r2 * n2, r31 * n3, r32 * n3);
    let beta = f64::max(d1 / (m1 + m31), d2 / (m2 + m32));
    assert!(
        d1 / (m1 + m31) > d2 / (m2 + m32),
        "dof 1 should be critical"
    );
    let a2 = (d2 - m32 * beta) / m2;
    assert!(a2 > 0.0 && a2 < beta);
    let out = recruit(&p, &RecruitmentSettings::default()).unwrap();
    assert_eq!(out.status, RecruitmentStatus::Feasible);
    let expect = [beta, a2, beta];
    for (i, (got, want)) in out.activities.iter().zip(expect).enumerate() {
        assert!(rel(*got, want) < 1e-6, "muscle {i}: {got} vs {want}");
    }
    assert!(rel(out.max_activity, beta) < 1e-6);
    assert!(balance_error(&p, &out.forces_n) < 1e-6);
    println!(
        "2-dof: beta={beta:.9} got={:.9} a2 err_rel={:.2e} residual={:.2e}",
        out.max_activity,
        rel(out.activities[1], a2),
        out.residual_nm
    );
}

/// Analytic polynomial solution for one joint: a_i ∝ m_i^{1/(p−1)}.
#[test]
fn one_joint_polynomial_analytic() {
    let r = [0.05, 0.02, 0.035];
    let nn = [1500.0, 600.0, 2500.0];
    let d = 60.0;
    let p = problem(vec![r.to_vec()], nn.to_vec(), vec![d]);
    for pw in [1.5, 2.0, 3.0, 5.0] {
        let out = recruit(&p, &RecruitmentSettings::polynomial(pw)).unwrap();
        assert_eq!(out.method, SolveMethod::ClarabelRefined);
        let mut worst: f64 = 0.0;
        let m: Vec<f64> = r.iter().zip(&nn).map(|(r, n)| r * n).collect();
        let c = d / m.iter().map(|mi| mi.powf(pw / (pw - 1.0))).sum::<f64>();
        for (i, mi) in m.iter().enumerate() {
            let want = c * mi.powf(1.0 / (pw - 1.0));
            let e = rel(out.activities[i], want);
            assert!(
                e < 1e-9,
                "p={pw} muscle {i}: {} vs {want} ({e:.1e})",
                out.activities[i]
            );
            worst = worst.max(e);
        }
        assert!(balance_error(&p, &out.forces_n) < 1e-6);
        println!("1-joint polynomial p={pw}: worst relative activity error {worst:.1e}");
    }
}

fn leg_like() -> RecruitmentProblem {
    // 3 dofs (hip, knee, ankle flexion), 7 muscles incl. biarticulars.
    problem(
        vec![
            vec![0.05, -0.06, 0.04, -0.03, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, -0.04, 0.035, 0.045, -0.03, -0.02],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, -0.05, 0.04],
        ],
        vec![1800.0, 2500.0, 900.0, 1100.0, 3000.0, 2200.0, 1200.0],
        vec![-45.0, 30.0, -20.0],
    )
}

#[test]
fn every_feasible_solution_balances() {
    let p = leg_like();
    let mut settings = vec![RecruitmentSettings::default()];
    for pw in [1.0, 2.0, 3.0, 5.0, 10.0, 20.0] {
        settings.push(RecruitmentSettings::polynomial(pw));
    }
    let bounded = RecruitmentSettings {
        max_activity: Some(1.0),
        ..RecruitmentSettings::default()
    };
    settings.push(bounded);
    for s in settings {
        let out = recruit(&p, &s).unwrap();
        assert_eq!(out.status, RecruitmentStatus::Feasible, "{s:?}");
        let err = balance_error(&p, &out.forces_n);
        assert!(
            err < 1e-6,
            "{:?} p={}: {err}",
            s.criterion,
            s.polynomial_power
        );
        assert!(out.forces_n.iter().all(|f| *f >= 0.0));
        println!(
            "{:?} p={:?} bound={:?}: max|Cf-d|={err:.2e} N·m, method {:?}",
            s.criterion, out.polynomial_power, s.max_activity, out.method
        );
    }
}

#[test]
fn polynomial_max_activity_decreases_to_minmax_beta() {
    for p in [
        leg_like(),
        problem(
            vec![vec![0.05, 0.02, 0.035]],
            vec![1500.0, 600.0, 2500.0],
            vec![60.0],
        ),
    ] {
        let beta = recruit(&p, &RecruitmentSettings::default())
            .unwrap()
            .max_activity;
        let mut prev = f64::INFINITY;
        let mut seq = Vec::new();
        for pw in [3.0, 5.0, 10.0, 20.0] {
            let out = recruit(&p, &RecruitmentSettings::polynomial(pw)).unwrap();
            let amax = out.max_activity;
            assert!(amax >= beta - 1e-6, "p={pw}: {amax} < beta {beta}");
            assert!(amax <= prev + 1e-9, "p={pw}: {amax} > previous {prev}");
            prev = amax;
            seq.push(amax);
        }
        println!("beta={beta:.6} p=3,5,10,20 max activity: {seq:.6?}");
    }
}

/// Polynomial criterion with an active activity bound: the bounded
/// muscle sits at a_max, the others share the rest as a_i ∝ √m_i (p = 3).
#[test]
fn polynomial_with_activity_bound_analytic() {
    let r = [0.05, 0.02, 0.035];
    let nn = [1500.0, 600.0, 2500.0];
    let d = 60.0;
    let amax = 0.36;
    let p = problem(vec![r.to_vec()], nn.to_vec(), vec![d]);
    let m: Vec<f64> = r.iter().zip(&nn).map(|(r, n)| r * n).collect();
    let rest = d - m[2] * amax;
    let c = rest / (m[0].powf(1.5) + m[1].powf(1.5));
    let want = [c * m[0].sqrt(), c * m[1].sqrt(), amax];
    assert!(want[0] < amax && c * m[2].sqrt() > amax);
    let mut s = RecruitmentSettings::polynomial(3.0);
    s.max_activity = Some(amax);
    let out = recruit(&p, &s).unwrap();
    assert_eq!(out.status, RecruitmentStatus::Feasible);
    assert_eq!(out.method, SolveMethod::ClarabelRefined);
    for i in 0..3 {
        assert!(
            rel(out.activities[i], want[i]) < 1e-9,
            "{i}: {:?} vs {want:?}",
            out.activities
        );
    }
    assert!(out.max_activity <= amax * (1.0 + 1e-12));
}

/// A reused recruiter survives an infeasible frame, a zero frame and a
/// change of model size in the middle of a run.
#[test]
fn recruiter_survives_mixed_sequence() {
    let frames = synthetic_run(6);
    let bad = problem(vec![vec![0.04, 0.03]], vec![1000.0, 800.0], vec![-5.0]);
    let zero = problem(vec![vec![0.04, 0.03]], vec![1000.0, 800.0], vec![0.0]);
    for s in [
        RecruitmentSettings::default(),
        RecruitmentSettings::polynomial(3.0),
    ] {
        let mut rec = Recruiter::new(s).unwrap();
        let seq = [
            &frames[0], &frames[1], &bad, &frames[2], &zero, &frames[3], &frames[4],
        ];
        let mut kinds = Vec::new();
        for p in seq {
            let out = rec.solve(p).unwrap();
            let cold = recruit(p, rec.settings()).unwrap();
            assert_eq!(out.status, cold.status);
            let diff = out
                .activities
                .iter()
                .zip(&cold.activities)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(diff < 1e-8, "{diff}");
            kinds.push(out.method);
        }
        assert_eq!(kinds[2], SolveMethod::Elastic);
        assert_eq!(kinds[4], SolveMethod::Trivial);
        assert_eq!(kinds[6], SolveMethod::WarmStart);
    }
}

#[test]
fn infeasible_sign_flagged_with_unmet_moment() {
    // dof 0 needs −30 N·m but both muscles have positive arms; dof 1 is fine.
    let p = problem(
        vec![vec![0.04, 0.03, 0.0], vec![0.0, 0.02, -0.05]],
        vec![1000.0, 800.0, 1200.0],
        vec![-30.0, -12.0],
    );
    let out = recruit(&p, &RecruitmentSettings::default()).unwrap();
    match out.status {
        RecruitmentStatus::Infeasible {
            max_unmet_moment_nm,
            worst_dof,
        } => {
            assert_eq!(worst_dof, 0);
            assert!((max_unmet_moment_nm - 30.0).abs() < 1e-6);
        }
        ref s => panic!("expected infeasible, got {s:?}"),
    }
    assert!(
        (out.unmet_moment_nm[0] + 30.0).abs() < 1e-6,
        "{:?}",
        out.unmet_moment_nm
    );
    assert_eq!(out.unmet_moment_nm[1], 0.0);
    // Muscles 0 and 1 would only worsen dof 0: they stay off. Muscle 2
    // alone balances dof 1 at min/max: a = 12 / (0.05·1200).
    assert!(
        out.forces_n[0] < 1e-6 && out.forces_n[1] < 1e-6,
        "{:?}",
        out.forces_n
    );
    assert!(rel(out.activities[2], 12.0 / 60.0) < 1e-6);
    assert!(out.residual_nm < 1e-6);
    println!(
        "sign-infeasible: unmet={:?} residual={:.2e}",
        out.unmet_moment_nm, out.residual_nm
    );
}

#[test]
fn infeasible_dof_without_muscle_and_activity_bound() {
    // dof 1 has no muscle at all.
    let p = problem(
        vec![vec![0.04, -0.03], vec![0.0, 0.0]],
        vec![1000.0, 800.0],
        vec![20.0, 5.0],
    );
    for s in [
        RecruitmentSettings::default(),
        RecruitmentSettings::polynomial(3.0),
    ] {
        let out = recruit(&p, &s).unwrap();
        assert!(matches!(
            out.status,
            RecruitmentStatus::Infeasible { worst_dof: 1, .. }
        ));
        assert!((out.unmet_moment_nm[1] - 5.0).abs() < 1e-6);
        println!(
            "no-muscle dof, {}: unmet {:?} (error {:.1e} N·m), residual {:.1e}",
            label(&s),
            out.unmet_moment_nm,
            (out.unmet_moment_nm[1] - 5.0).abs(),
            out.residual_nm
        );
        assert_eq!(out.unmet_moment_nm[0], 0.0);
        assert!(rel(out.forces_n[0] * 0.04 - out.forces_n[1] * 0.03, 20.0) < 1e-9);
    }
    // Strength shortfall: capacity 0.04·1000 + 0.02·500 = 50 N·m at a ≤ 1.
    let p = problem(vec![vec![0.04, 0.02]], vec![1000.0, 500.0], vec![65.0]);
    let mut s = RecruitmentSettings {
        max_activity: Some(1.0),
        ..RecruitmentSettings::default()
    };
    for crit in [Criterion::MinMax, Criterion::Polynomial] {
        s.criterion = crit;
        let out = recruit(&p, &s).unwrap();
        assert!(matches!(out.status, RecruitmentStatus::Infeasible { .. }));
        assert!(
            (out.unmet_moment_nm[0] - 15.0).abs() < 1e-5,
            "{:?}",
            out.unmet_moment_nm
        );
        assert!(out.activities.iter().all(|a| (a - 1.0).abs() < 1e-6));
        println!(
            "strength shortfall, {}: unmet {:.9} N·m (want 15), activities {:?}",
            label(&s),
            out.unmet_moment_nm[0],
            out.activities
        );
    }
}

/// Coupled infeasibility that the per-dof pre-check cannot see: each
/// row has arms of both signs, but d = (−10, −10) lies outside the cone
/// spanned by the columns m1 = (50, −25), m2 = (−25, 50) N·m. Every
/// activity adds 25 (a1 + a2) ≥ 0 to the sum of moments, so the L1-least
/// unmet moment is all of d, with both muscles off.
#[test]
fn coupled_infeasibility_detected_by_solver() {
    let p = problem(
        vec![vec![0.05, -0.025], vec![-0.025, 0.05]],
        vec![1000.0, 1000.0],
        vec![-10.0, -10.0],
    );
    for s in [
        RecruitmentSettings::default(),
        RecruitmentSettings::polynomial(3.0),
    ] {
        let out = recruit(&p, &s).unwrap();
        assert!(
            out.solver_status.starts_with("PrimalInfeasible"),
            "{}",
            out.solver_status
        );
        assert!(matches!(out.status, RecruitmentStatus::Infeasible { .. }));
        for u in &out.unmet_moment_nm {
            assert!((u + 10.0).abs() < 1e-6, "{:?}", out.unmet_moment_nm);
        }
        assert!(out.max_activity < 1e-6);
        println!(
            "coupled infeasible, {}: status {}, unmet {:?}",
            label(&s),
            out.solver_status,
            out.unmet_moment_nm
        );
    }
}

#[test]
fn zero_moment_and_zero_rows_are_fine() {
    let p = problem(
        vec![vec![0.04, -0.03], vec![0.0, 0.0]],
        vec![1000.0, 800.0],
        vec![0.0, 0.0],
    );
    let out = recruit(&p, &RecruitmentSettings::default()).unwrap();
    assert_eq!(out.status, RecruitmentStatus::Feasible);
    assert!(out.max_activity < 1e-6);
    let out = recruit(&p, &RecruitmentSettings::polynomial(3.0)).unwrap();
    assert_eq!(out.status, RecruitmentStatus::Feasible);
    let none = problem(vec![vec![], vec![]], vec![], vec![1.0, 0.0]);
    let out = recruit(&none, &RecruitmentSettings::default()).unwrap();
    assert_eq!(out.unmet_moment_nm, vec![1.0, 0.0]);
}

/// An iteration limit too small to converge gives `SolverFailed` with
/// zero forces and the whole moment unmet — not a panic or an error.
#[test]
fn solver_failure_is_reported_as_data() {
    let s = RecruitmentSettings {
        max_iterations: 1,
        ..RecruitmentSettings::default()
    };
    let p = leg_like();
    let out = recruit(&p, &s).unwrap();
    assert!(
        matches!(out.status, RecruitmentStatus::SolverFailed { .. }),
        "{:?}",
        out.status
    );
    assert_eq!(out.method, SolveMethod::Failed);
    assert!(out.forces_n.iter().all(|f| *f == 0.0));
    assert_eq!(out.unmet_moment_nm, p.joint_moments_nm);
    assert!(
        out.solver_status.contains("MaxIterations"),
        "{}",
        out.solver_status
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut p = leg_like();
    p.joint_moments_nm[1] = f64::NAN;
    assert!(matches!(
        recruit(&p, &RecruitmentSettings::default()),
        Err(RecruitmentError::NonFinite {
            field: "joint_moments_nm",
            index: 1,
            ..
        })
    ));
    let mut p = leg_like();
    p.moment_arms_m[2][6] = f64::INFINITY;
    assert!(matches!(
        recruit(&p, &RecruitmentSettings::default()),
        Err(RecruitmentError::NonFinite {
            field: "moment_arms_m",
            index: 20,
            ..
        })
    ));
    let mut p = leg_like();
    p.strengths_n[0] = 0.0;
    assert!(matches!(
        recruit(&p, &RecruitmentSettings::default()),
        Err(RecruitmentError::NonPositiveStrength { index: 0, .. })
    ));
    let mut p = leg_like();
    p.moment_arms_m[1].pop();
    assert!(matches!(
        recruit(&p, &RecruitmentSettings::default()),
        Err(RecruitmentError::DimensionMismatch { .. })
    ));
    let mut s = RecruitmentSettings::polynomial(0.5);
    assert!(Recruiter::new(s.clone()).is_err());
    s.polynomial_power = f64::NAN;
    assert!(Recruiter::new(s).is_err());
    let empty = problem(vec![], vec![1.0], vec![]);
    assert_eq!(
        recruit(&empty, &RecruitmentSettings::default()),
        Err(RecruitmentError::NoDofs)
    );
}

#[test]
fn json_round_trip() {
    let mut p = leg_like();
    p.dof_names = vec![
        "hip_flexion".into(),
        "knee_flexion".into(),
        "ankle_plantarflexion".into(),
    ];
    p.muscle_names = (0..7).map(|i| format!("m{i}")).collect();
    let s = RecruitmentSettings::polynomial(3.0);
    let outcome = recruit(&p, &s).unwrap();
    let rec = RecruitmentRecord {
        problem: p.clone(),
        settings: s,
        outcome,
    };
    let json = rec.to_json().unwrap();
    let back = RecruitmentRecord::from_json(&json).unwrap();
    assert_eq!(back, rec);
    let back = RecruitmentProblem::from_json(&p.to_json().unwrap()).unwrap();
    assert_eq!(back, p);
    // Infeasible status tag survives too.
    let q = problem(vec![vec![0.04]], vec![1000.0], vec![-1.0]);
    let o = recruit(&q, &RecruitmentSettings::default()).unwrap();
    let j = serde_json::to_string(&o).unwrap();
    assert!(j.contains("\"kind\":\"infeasible\""));
    let o2: RecruitmentOutcome = serde_json::from_str(&j).unwrap();
    assert_eq!(o2, o);
    // Settings default missing fields.
    let s: RecruitmentSettings = serde_json::from_str(r#"{"criterion":"polynomial"}"#).unwrap();
    assert_eq!(s.polynomial_power, 3.0);
    assert!(
        RecruitmentProblem::from_json(
            r#"{"moment_arms_m":[[1.0]],"strengths_n":[-1.0],"joint_moments_nm":[1.0]}"#
        )
        .is_err()
    );
}

/// Synthetic 6-dof, 36-muscle model over 900 frames (a 10-kick run).
fn synthetic_run(frames: usize) -> Vec<RecruitmentProblem> {
    let (k, n) = (6, 36);
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    // Each muscle crosses 1–2 consecutive dofs with a random sign pattern.
    let mut base = vec![vec![0.0; n]; k];
    let mut strength = vec![0.0; n];
    for i in 0..n {
        let j = i % k;
        let sign = if (i / k) % 2 == 0 { 1.0 } else { -1.0 };
        base[j][i] = sign * (0.02 + 0.04 * rnd());
        if i % 3 == 0 && j + 1 < k {
            base[j + 1][i] = (if rnd() < 0.5 { 1.0 } else { -1.0 }) * (0.01 + 0.03 * rnd());
        }
        strength[i] = 300.0 + 2700.0 * rnd();
    }
    (0..frames)
        .map(|t| {
            let ph = 2.0 * std::f64::consts::PI * t as f64 / 90.0;
            let arms: Vec<Vec<f64>> = base
                .iter()
                .enumerate()
                .map(|(j, row)| {
                    row.iter()
                        .map(|r| r * (1.0 + 0.2 * (ph + j as f64).sin()))
                        .collect()
                })
                .collect();
            let str_t: Vec<f64> = strength
                .iter()
                .enumerate()
                .map(|(i, s)| s * (0.8 + 0.2 * (ph + 0.3 * i as f64).cos()))
                .collect();
            let d: Vec<f64> = (0..k)
                .map(|j| 120.0 * (ph + 0.7 * j as f64).sin())
                .collect();
            problem(arms, str_t, d)
        })
        .collect()
}

#[test]
fn synthetic_run_all_feasible_and_balanced() {
    let frames = synthetic_run(60);
    for s in [
        RecruitmentSettings::default(),
        RecruitmentSettings::polynomial(3.0),
    ] {
        let mut rec = Recruiter::new(s).unwrap();
        let mut worst: f64 = 0.0;
        for p in &frames {
            let out = rec.solve(p).unwrap();
            assert_eq!(out.status, RecruitmentStatus::Feasible);
            worst = worst.max(balance_error(p, &out.forces_n));
        }
        assert!(worst < 1e-6, "{worst}");
        println!("synthetic 6x36: worst max|Cf-d| = {worst:.2e} N·m");
    }
}

/// The refined answer does not depend on clarabel's tolerance, and the
/// warm-started answer equals the cold one (min/max and p = 3, 5).
/// Unrefined interior-point activities are much less accurate.
#[test]
fn refined_solution_is_tolerance_independent() {
    let frames = synthetic_run(12);
    for base in [
        RecruitmentSettings::default(),
        RecruitmentSettings::polynomial(3.0),
        RecruitmentSettings::polynomial(5.0),
    ] {
        let mut loose = base.clone();
        loose.tolerance = 1e-6;
        loose.warm_start = false;
        let mut tight = base.clone();
        tight.tolerance = 1e-10;
        tight.warm_start = false;
        let mut unrefined = tight.clone();
        unrefined.refine = false;
        let mut warm = Recruiter::new(base.clone()).unwrap();
        let (mut e_tol, mut e_warm, mut e_unref) = (0.0f64, 0.0f64, 0.0f64);
        let mut methods = Vec::new();
        for p in &frames {
            let o1 = recruit(p, &loose).unwrap();
            let o2 = recruit(p, &tight).unwrap();
            let o3 = recruit(p, &unrefined).unwrap();
            let o4 = warm.solve(p).unwrap();
            assert_eq!(o1.method, SolveMethod::ClarabelRefined);
            assert_eq!(o2.method, SolveMethod::ClarabelRefined);
            assert_eq!(o3.method, SolveMethod::Clarabel);
            methods.push(o4.method);
            let diff = |x: &RecruitmentOutcome| {
                x.activities
                    .iter()
                    .zip(&o2.activities)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
                    / o2.max_activity
            };
            e_tol = e_tol.max(diff(&o1));
            e_warm = e_warm.max(diff(&o4));
            e_unref = e_unref.max(diff(&o3));
        }
        assert!(e_tol < 1e-9 && e_warm < 1e-9, "{e_tol} {e_warm}");
        assert!(
            methods[1..].iter().all(|m| *m == SolveMethod::WarmStart),
            "{methods:?}"
        );
        println!(
            "{}: max |Δa|/β refined tol 1e-6 vs 1e-10: {e_tol:.1e}; warm vs cold: {e_warm:.1e}; \
             unrefined clarabel (tol 1e-10) vs refined: {e_unref:.1e}",
            label(&base)
        );
    }
}

/// The independent simplex against the analytic one-joint optimum
/// (`β* = d / Σ_{r_i d > 0} r_i N_i`) and an infeasible sign.
#[test]
fn simplex_check_matches_analytic_cases() {
    let p = problem(
        vec![vec![0.04, 0.025, -0.03]],
        vec![1200.0, 800.0, 900.0],
        vec![35.0],
    );
    let beta = minmax_simplex(&p).unwrap().unwrap();
    assert!(
        rel(beta, 35.0 / (0.04 * 1200.0 + 0.025 * 800.0)) < 1e-12,
        "{beta}"
    );
    let p = problem(vec![vec![0.04, 0.025]], vec![1200.0, 800.0], vec![-5.0]);
    assert_eq!(minmax_simplex(&p).unwrap(), None);
}

/// Issue 11 point 5: on every feasible frame β equals the LP optimum
/// found by an independent method (the dense simplex above) to 1e-6
/// relative, at moments ×1, ×10 and ×100 (large β is where a fixed
/// tie-break weight drifts furthest), and the certified lower bound is
/// a true lower bound. Also counts the frames where the setting's ε had
/// to be lowered: at least one, or this test would not exercise the fix.
#[test]
fn minmax_beta_is_the_lp_optimum_at_every_scale() {
    let base = synthetic_run(90);
    let mut lowered = 0;
    let mut worst: f64 = 0.0;
    for scale in [1.0, 10.0, 100.0] {
        let mut rec = Recruiter::new(RecruitmentSettings::default()).unwrap();
        for p0 in &base {
            let mut p = p0.clone();
            p.joint_moments_nm.iter_mut().for_each(|d| *d *= scale);
            let out = rec.solve(&p).unwrap();
            let Some(exact) = minmax_simplex(&p).unwrap() else {
                assert_ne!(out.status, RecruitmentStatus::Feasible);
                continue;
            };
            assert_eq!(out.status, RecruitmentStatus::Feasible);
            let e = rel(out.max_activity, exact);
            worst = worst.max(e);
            assert!(
                e < 1e-6,
                "scale {scale}: β {} vs LP {exact}",
                out.max_activity
            );
            let lb = out.minmax_lower_bound.unwrap();
            assert!(
                lb <= exact * (1.0 + 1e-9),
                "bound {lb} above the optimum {exact}"
            );
            assert!(balance_error(&p, &out.forces_n) < 1e-6 * scale.max(1.0));
            if out.minmax_tie_break_used.unwrap() < 1e-4 {
                lowered += 1;
            }
        }
    }
    println!(
        "min/max vs independent simplex, 270 frames at x1/x10/x100: worst relative β error {worst:.1e}; \
         tie-break lowered on {lowered} frames"
    );
    assert!(lowered > 0);
}

/// Timing figures; run with
/// `cargo test --release -- --ignored --nocapture timing`.
#[test]
#[ignore]
fn timing_900_frames() {
    let frames = synthetic_run(900);
    let mut settings = Vec::new();
    for warm in [true, false] {
        let mut s = RecruitmentSettings {
            warm_start: warm,
            ..RecruitmentSettings::default()
        };
        settings.push(s.clone());
        for pw in [3.0, 5.0, 10.0, 20.0] {
            s.criterion = Criterion::Polynomial;
            s.polynomial_power = pw;
            settings.push(s.clone());
        }
    }
    for s in settings {
        let mut rec = Recruiter::new(s.clone()).unwrap();
        let t0 = Instant::now();
        let (mut iters, mut newton) = (0u64, 0u64);
        let mut worst: f64 = 0.0;
        let mut methods = std::collections::BTreeMap::new();
        let mut times = Vec::with_capacity(frames.len());
        for p in &frames {
            let out = rec.solve(p).unwrap();
            assert_eq!(out.status, RecruitmentStatus::Feasible);
            iters += u64::from(out.iterations);
            newton += u64::from(out.newton_iterations);
            worst = worst.max(out.residual_nm);
            times.push(out.solve_time_s);
            *methods.entry(format!("{:?}", out.method)).or_insert(0) += 1;
        }
        let total = t0.elapsed().as_secs_f64();
        times.sort_by(f64::total_cmp);
        let nf = frames.len() as f64;
        println!(
            "{} warm={}: 900 frames 6x36: mean {:.0} us/frame (median {:.0}, p95 {:.0}, max {:.0}), \
             clarabel iters/frame {:.1}, newton iters/frame {:.1}, worst residual {:.1e} N·m, methods {:?}",
            label(&s),
            s.warm_start,
            total / nf * 1e6,
            times[frames.len() / 2] * 1e6,
            times[frames.len() * 95 / 100] * 1e6,
            times[frames.len() - 1] * 1e6,
            iters as f64 / nf,
            newton as f64 / nf,
            worst,
            methods
        );
    }
}

/// The hand-written LDLᵀ this module used before nalgebra (pivots under
/// 1e-13 of the largest diagonal dropped), kept as the reference for
/// [`dense::solve_psd`].
fn ldl_reference(g: &mut [f64], r: &[f64], n: usize) -> Vec<f64> {
    let maxdiag = (0..n).map(|i| g[i * n + i]).fold(0.0f64, f64::max);
    let tol = 1e-13 * maxdiag;
    let mut dvec = vec![0.0; n];
    for j in 0..n {
        let mut dj = g[j * n + j];
        for p in 0..j {
            dj -= g[j * n + p] * g[j * n + p] * dvec[p];
        }
        if dj <= tol {
            for i in j + 1..n {
                g[i * n + j] = 0.0;
            }
            continue;
        }
        dvec[j] = dj;
        for i in j + 1..n {
            let mut v = g[i * n + j];
            for p in 0..j {
                v -= g[i * n + p] * g[j * n + p] * dvec[p];
            }
            g[i * n + j] = v / dj;
        }
    }
    let mut y = r.to_vec();
    for i in 0..n {
        for p in 0..i {
            y[i] -= g[i * n + p] * y[p];
        }
    }
    for i in 0..n {
        y[i] = if dvec[i] > 0.0 { y[i] / dvec[i] } else { 0.0 };
    }
    for i in (0..n).rev() {
        for p in i + 1..n {
            y[i] -= g[p * n + i] * y[p];
        }
    }
    y
}

/// `G = A Aᵀ` for a `k × m` `A` of pseudo-random entries (rank `min(k, m)`).
fn gram(k: usize, m: usize, seed: u64) -> Vec<f64> {
    let mut x = seed;
    let mut a = vec![0.0; k * m];
    for v in &mut a {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *v = (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
    }
    let mut g = vec![0.0; k * k];
    for p in 0..k {
        for q in 0..k {
            g[p * k + q] = (0..m).map(|i| a[p * m + i] * a[q * m + i]).sum();
        }
    }
    g
}

#[test]
fn psd_solve_matches_the_ldl_on_definite_systems_and_solves_semidefinite_ones() {
    for (k, m, seed) in [(3, 8, 1), (6, 20, 2), (10, 30, 3)] {
        let g = gram(k, m, seed);
        let r: Vec<f64> = (0..k).map(|j| j as f64 - 1.5).collect();
        let x = dense::solve_psd(&g, &r, k);
        let y = ldl_reference(&mut g.clone(), &r, k);
        for (a, b) in x.iter().zip(&y) {
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{a} vs {b}");
        }
    }
    // Rank 2 in 4 dimensions, right-hand side in the range: G x = r holds.
    let (k, m) = (4, 2);
    let g = gram(k, m, 7);
    let r: Vec<f64> = (0..k)
        .map(|p| (0..k).map(|q| g[p * k + q] * (q as f64 + 1.0)).sum())
        .collect();
    let x = dense::solve_psd(&g, &r, k);
    for p in 0..k {
        let gx: f64 = (0..k).map(|q| g[p * k + q] * x[q]).sum();
        assert!((gx - r[p]).abs() < 1e-9, "{gx} vs {}", r[p]);
    }
}

/// Figures only (`cargo test --lib psd_solve_timing -- --ignored --nocapture`).
#[test]
#[ignore]
fn psd_solve_timing() {
    for k in [4, 8, 12] {
        let g = gram(k, 3 * k, k as u64);
        let r = vec![1.0; k];
        let reps = 200_000;
        let t0 = Instant::now();
        let mut s = 0.0;
        for _ in 0..reps {
            s += dense::solve_psd(std::hint::black_box(&g), &r, k)[0];
        }
        let na = t0.elapsed().as_secs_f64() / reps as f64;
        let t0 = Instant::now();
        for _ in 0..reps {
            s += ldl_reference(&mut std::hint::black_box(g.clone()), &r, k)[0];
        }
        let ldl = t0.elapsed().as_secs_f64() / reps as f64;
        println!(
            "k = {k}: nalgebra {:.2} µs, hand LDL {:.2} µs ({s:.1})",
            na * 1e6,
            ldl * 1e6
        );
    }
}
