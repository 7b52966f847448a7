//! The optimisation study (thesis ch. 7): fronts, hypervolume and EHVI
//! against hand-computed and Monte Carlo values, the surrogate loop and
//! NSGA-II against ZDT1's known front, determinism, and the swimmer problem
//! against its base run.

use poolside::study::optimise::OptimiseStudy;
use poolside::study::optimise::nsga2::{self, Nsga2Settings};
use poolside::study::optimise::params::{AngleForm, BoundsSettings, FourierParams};
use poolside::study::optimise::pareto::{
    crowding_distance, generational_distance, hypervolume_2d, igd, non_dominated,
    non_dominated_sort,
};
use poolside::study::optimise::problem::{History, Problem};
use poolside::study::optimise::surrogate::{
    Surrogate, SurrogateSettings, ehvi_2d, initial_design, normal_cdf,
};
use poolside::study::optimise::swimmer::{Objective, SwimmerProblem};
use poolside::study::optimise::zdt::Zdt1;
use poolside::study::{BaseRun, Evaluation, Plan, Study};
use std::sync::Arc;

#[test]
fn non_dominated_sort_and_crowding_match_a_hand_worked_set() {
    // (1,5) (2,3) (4,1) are mutually non-dominated; (3,4) is beaten by
    // (2,3) only; (5,5) by all but itself; (2,3) twice is a tie.
    let f = vec![
        vec![1.0, 5.0],
        vec![2.0, 3.0],
        vec![3.0, 4.0],
        vec![4.0, 1.0],
        vec![5.0, 5.0],
        vec![2.0, 3.0],
    ];
    let fronts = non_dominated_sort(&f);
    assert_eq!(fronts, vec![vec![0, 1, 3, 5], vec![2], vec![4]]);
    // The duplicate counts once.
    assert_eq!(non_dominated(&f), vec![0, 1, 3]);
    // Crowding of front {0, 1, 3}: ends infinite; the middle one
    // (4 − 1)/3 + (5 − 1)/4 = 2.
    let cd = crowding_distance(&f, &[0, 1, 3]);
    assert!(cd[0].is_infinite() && cd[2].is_infinite());
    assert!((cd[1] - 2.0).abs() < 1e-12, "{cd:?}");
}

#[test]
fn hypervolume_matches_hand_computed_and_analytic_values() {
    // Staircase (1,3) (2,2) (3,1) to (4,4): 3·1 + 2·1 + 1·... by strips:
    // [1,2]×[3,4] → 1, [2,3]×[2,4] → 2, [3,4]×[1,4] → 3: total 6. A
    // dominated point and one outside the reference add nothing.
    let p = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [3.5, 3.5], [5.0, 0.0]];
    assert!((hypervolume_2d(&p, [4.0, 4.0]) - 6.0).abs() < 1e-12);
    assert_eq!(hypervolume_2d(&[], [1.0, 1.0]), 0.0);
    // ZDT1's front f2 = 1 − √f1 to (1.1, 1.1): ∫0..1 (0.1 + √x) dx + 0.1·1.1
    // = 0.1 + 2/3 + 0.11. A staircase of 2001 points falls short of the
    // curve by under Σ Δf1·Δf2 ≤ 1/2000.
    let front: Vec<[f64; 2]> = Zdt1::true_front(2001)
        .iter()
        .map(|v| [v[0], v[1]])
        .collect();
    let hv = hypervolume_2d(&front, [1.1, 1.1]);
    let exact = 0.1 + 2.0 / 3.0 + 0.11;
    assert!(hv < exact && exact - hv < 5e-4, "hv {hv} exact {exact}");
    // Distances: a front shifted by (0.1, 0) lies 0.1 away (GD), and the
    // reference's points are at most 0.1 from it (IGD ≤ 0.1).
    let r = Zdt1::true_front(101);
    let s: Vec<Vec<f64>> = r.iter().map(|v| vec![v[0] + 0.1, v[1]]).collect();
    assert!((generational_distance(&s, &s) - 0.0).abs() < 1e-15);
    let d = igd(&s, &r);
    assert!(d > 0.0 && d <= 0.1 + 1e-12, "{d}");
}

#[test]
fn ehvi_matches_a_monte_carlo_estimate_and_the_deterministic_limit() {
    let stairs = [[0.2, 0.8], [0.5, 0.4], [0.8, 0.1]];
    let r = [1.1, 1.1];
    // σ → 0: the improvement of the point itself.
    let mu = [0.3, 0.3];
    let hvi =
        hypervolume_2d(&[stairs[0], stairs[1], stairs[2], mu], r) - hypervolume_2d(&stairs, r);
    assert!((ehvi_2d(mu, [0.0, 0.0], &stairs, r) - hvi).abs() < 1e-12);
    // A second method: the mean improvement of 200 000 draws (seeded).
    // Its standard error here is ~5e-4, so 3e-3 is a 6σ bar.
    let (mu, sd) = ([0.45, 0.5], [0.15, 0.2]);
    let mut rng = poolside::rng::Rng::new(7);
    let base = hypervolume_2d(&stairs, r);
    let n = 200_000;
    let mut sum = 0.0;
    for _ in 0..n {
        let y = [mu[0] + sd[0] * rng.normal(), mu[1] + sd[1] * rng.normal()];
        sum += hypervolume_2d(&[stairs[0], stairs[1], stairs[2], y], r) - base;
    }
    let mc = sum / n as f64;
    let exact = ehvi_2d(mu, sd, &stairs, r);
    assert!(
        (mc - exact).abs() < 3e-3,
        "Monte Carlo {mc} closed form {exact}"
    );
    // Φ against tabulated values (to 1e-7).
    assert!((normal_cdf(1.96) - 0.975_002_1).abs() < 2e-7);
    assert!((normal_cdf(-1.0) - 0.158_655_25).abs() < 2e-7);
}

#[test]
fn the_optimised_latin_hypercube_is_latin_and_seeded() {
    let a = initial_design(20, 6, 3);
    assert_eq!(a, initial_design(20, 6, 3));
    assert_ne!(a, initial_design(20, 6, 4));
    // One point in each of the 20 bins of every variable.
    for j in 0..6 {
        let mut bins: Vec<usize> = a.iter().map(|x| (x[j] * 20.0).floor() as usize).collect();
        bins.sort_unstable();
        assert_eq!(bins, (0..20).collect::<Vec<_>>(), "variable {j}");
    }
}

fn igd_of(h: &History, n: usize) -> f64 {
    igd(&h.front(n), &Zdt1::true_front(501))
}

#[test]
fn the_surrogate_loop_finds_zdt1s_front_within_igd_0_1_with_60_evaluations() {
    let p = Zdt1 { d: 6 };
    let s = Surrogate::new(SurrogateSettings {
        initial: 20,
        evaluations: 60,
        batch: 2,
        candidates: 1500,
        local_rounds: 15,
        retune_every: 10,
        likelihood_starts: 2,
    });
    let t0 = std::time::Instant::now();
    let h = s.run(&p, 11);
    let secs = t0.elapsed().as_secs_f64();
    assert_eq!(h.len(), 60);
    let sur = igd_of(&h, 60);
    let lhs_only = igd_of(&h, 20);
    let n = nsga2::run(
        &p,
        &Nsga2Settings {
            population: 12,
            evaluations: 60,
            ..Default::default()
        },
        11,
    );
    let direct = igd_of(&n, 60);
    println!(
        "ZDT1 d=6, 60 evaluations: IGD surrogate {sur:.4} (its 20-point hypercube alone {lhs_only:.4}), NSGA-II {direct:.4}; surrogate loop {secs:.1} s"
    );
    // The bar: 0.1 is a tenth of the front's extent in each objective.
    // The hypercube alone is far off (its best g is several times 1), and
    // NSGA-II with the same 60 evaluations has barely started; reaching
    // 0.1 needs the models to have found x2..x6 → 0 and spread along f1.
    assert!(sur < 0.1, "surrogate IGD {sur}");
    assert!(
        sur < lhs_only && sur < direct,
        "the infill must beat its own start and the direct search at this budget"
    );
}

#[test]
fn nsga2_with_a_large_budget_converges_to_zdt1s_front() {
    let p = Zdt1 { d: 6 };
    let s = Nsga2Settings {
        population: 100,
        evaluations: 10_000,
        ..Default::default()
    };
    let h = nsga2::run(&p, &s, 5);
    let d = igd_of(&h, h.len());
    let early = igd_of(&h, 500);
    println!("NSGA-II ZDT1 d=6: IGD after 500 {early:.4}, after 10000 {d:.5}");
    // The front of every evaluation (thousands of points near the front,
    // not just the last 100) lies well within 0.01 of the true one once
    // converged; a population stuck at g > 1 (as after 500) is tens of
    // times farther.
    assert!(d < 0.01, "{d}");
    assert!(d < early);
    // Deterministic from the seed.
    assert_eq!(
        nsga2::run(
            &p,
            &Nsga2Settings {
                evaluations: 300,
                ..s.clone()
            },
            5
        ),
        nsga2::run(
            &p,
            &Nsga2Settings {
                evaluations: 300,
                ..s
            },
            5
        )
    );
}

#[test]
fn the_surrogate_loop_is_deterministic_from_the_seed() {
    let p = Zdt1 { d: 4 };
    let s = || {
        Surrogate::new(SurrogateSettings {
            initial: 10,
            evaluations: 16,
            batch: 3,
            candidates: 300,
            local_rounds: 5,
            retune_every: 3,
            likelihood_starts: 2,
        })
    };
    let a = s().run(&p, 1);
    assert_eq!(a, s().run(&p, 1));
    assert_ne!(a.x, s().run(&p, 2).x);
    // A planner that has seen only the first 13 evaluations plans the same
    // next batch as the run did (the cache is a memo, not state).
    let mut h = History::default();
    for i in 0..13 {
        h.push(a.x[i].clone(), a.f[i].clone());
    }
    assert_eq!(s().infill(4, 1, &h, 3), a.x[13..16].to_vec());
}

/// A failing region: the surrogate imputes it and carries on.
struct Holey;
impl Problem for Holey {
    fn dim(&self) -> usize {
        3
    }
    fn evaluate(&self, x: &[f64]) -> Option<Vec<f64>> {
        if x[1] > 0.7 {
            None
        } else {
            Zdt1 { d: 3 }.evaluate(x)
        }
    }
}

#[test]
fn failed_evaluations_are_data_and_the_loop_finishes() {
    let s = Surrogate::new(SurrogateSettings {
        initial: 12,
        evaluations: 24,
        batch: 2,
        candidates: 400,
        local_rounds: 5,
        retune_every: 6,
        likelihood_starts: 2,
    });
    let h = s.run(&Holey, 3);
    assert_eq!(h.len(), 24);
    let failed = h.f.iter().filter(|f| f.is_none()).count();
    assert!(
        failed >= 2,
        "the hypercube puts ~30 % of its points in the hole: {failed}"
    );
    // Imputed failures pull the infill away from the hole.
    let infill_failed = h.f[12..].iter().filter(|f| f.is_none()).count();
    assert!(
        infill_failed <= 3,
        "{infill_failed} of 12 infill points failed"
    );
}

fn virtual_base(muscles: bool) -> Arc<BaseRun> {
    let mut input =
        poolside::bench::synthetic_solve_input_for(3, poolside::sim::swimmer::Technique::T1);
    input.settings.muscles = muscles;
    Arc::new(BaseRun::solve(input).expect("the virtual swimmer solves"))
}

#[test]
fn the_base_coefficients_give_the_base_run_back() {
    let base = virtual_base(false);
    let (bf, _) = base.figures();
    let joints = [
        poolside::body::Joint::Hip,
        poolside::body::Joint::PelvisThorax,
        poolside::body::Joint::PelvicPitch,
    ];
    let objectives = vec![
        Objective::parse("max:mean_thrust_n").unwrap(),
        Objective::parse("min:work_out_j").unwrap(),
    ];
    // The base's own angles through `input_with_angles`: the points are
    // rebuilt from the filtered angles and hip path, so the toe path (and
    // with it a kick boundary) can differ from the measured one by the
    // filter; that difference is the floor for both forms below.
    let rebase =
        poolside::study::Task::default().solve(&base.input_with_angles(&base.output.angles));
    // Tolerances: residual, the re-solve's own 2 % (kick boundaries);
    // pure, 3 %: the virtual swimmer's joints move in few harmonics of the
    // kick, so the five-term series carries nearly all of them.
    for (form, tol) in [(AngleForm::Residual, 0.02), (AngleForm::Pure, 0.03)] {
        let params =
            FourierParams::from_base(&base.output, &joints, form, &BoundsSettings::default())
                .unwrap();
        // The bounds contain the base, with the stated margin.
        for j in 0..3 {
            for t in 0..5 {
                let (lo, c, hi) = (params.lower[j][t], params.base[j][t], params.upper[j][t]);
                assert!(
                    lo < c && c < hi && c - lo >= 2f64.to_radians() - 1e-12,
                    "joint {j} term {t}: {lo} {c} {hi}"
                );
            }
            assert!((params.upper[j][0] - params.base[j][0] - 10f64.to_radians()).abs() < 1e-12);
        }
        let x = params.base_unit();
        // The residual form gives the base's angles back exactly.
        let a = params.angles(&x);
        let worst = a
            .angles
            .iter()
            .zip(&params.base_angles.angles)
            .flat_map(|(p, q)| joints.map(|j| (p.get(j) - q.get(j)).abs()))
            .fold(0.0, f64::max);
        let p = SwimmerProblem {
            base: base.clone(),
            params,
            objectives: objectives.clone(),
            drag: None,
            reject_invalid: false,
        };
        // With invalid kicks rejected, an invalid evaluation has no
        // objectives (it counts as failed); the same one kept has them.
        let mut bad = rebase.clone();
        bad.verdict = "invalid".into();
        assert!(p.objectives_of(&bad).is_some());
        let strict = SwimmerProblem {
            base: base.clone(),
            params: p.params.clone(),
            objectives: objectives.clone(),
            drag: None,
            reject_invalid: true,
        };
        assert!(strict.objectives_of(&bad).is_none());
        bad.verdict = "questionable".into();
        assert!(strict.objectives_of(&bad).is_some());
        let e = p.solve_task(&poolside::study::Task {
            inputs: p.inputs(&x),
            ..Default::default()
        });
        assert!(e.error.is_none(), "{:?}", e.error);
        let rel = |a: &Evaluation, k: &str, b: f64| (a.outputs[k] - b).abs() / b.abs();
        println!(
            "{form:?}: angles within {worst:.2e} rad; thrust {:.5} (re-solved base {:.5}, base {:.5}) N, W_O {:.5} ({:.5}, {:.5}) J",
            e.outputs["mean_thrust_n"],
            rebase.outputs["mean_thrust_n"],
            bf["mean_thrust_n"],
            e.outputs["work_out_j"],
            rebase.outputs["work_out_j"],
            bf["work_out_j"]
        );
        if form == AngleForm::Residual {
            // The same angles through the same chain: the same figures as
            // the base's angles re-solved, to rounding.
            assert!(worst < 1e-12);
            for k in ["mean_thrust_n", "work_out_j"] {
                assert!(rel(&e, k, rebase.outputs[k]) < 1e-9, "{k}");
            }
        }
        assert!(
            rel(&e, "mean_thrust_n", bf["mean_thrust_n"]) < tol
                && rel(&e, "work_out_j", bf["work_out_j"]) < tol,
            "{form:?}"
        );
    }
}

fn run_study(st: &OptimiseStudy) -> Vec<Evaluation> {
    let mut done: Vec<Evaluation> = Vec::new();
    loop {
        match st.plan(&done) {
            Plan::Finished => break,
            Plan::Evaluate(tasks) => {
                let fresh: Vec<Evaluation> = tasks
                    .iter()
                    .filter(|t| !done.iter().any(|e| e.index == t.index))
                    .map(|t| st.evaluate(t))
                    .collect();
                assert!(!fresh.is_empty(), "a plan must not return a finished batch");
                done.extend(fresh);
                done.sort_by_key(|e| e.index);
            }
        }
    }
    done
}

#[test]
fn a_short_study_on_the_virtual_swimmer_produces_fronts_and_figures() {
    // Muscles off for debug-build speed (the default objectives need
    // them; the same code path takes any two figures).
    let base = virtual_base(false);
    let settings = serde_json::json!({
        "objectives": ["max:mean_thrust_n", "min:work_out_j"],
        "initial": 10, "evaluations": 16, "batch": 3, "candidates": 300, "local_rounds": 5,
        "retune_every": 3, "nsga2_population": 6, "nsga2_evaluations": 12,
    });
    let st = OptimiseStudy::from_settings(settings.clone(), base.clone(), 9).unwrap();
    assert_eq!(st.budget(), Some(28));
    let done = run_study(&st);
    assert_eq!(done.len(), 28);
    let cases: Vec<&str> = done.iter().map(|e| e.case.as_str()).collect();
    assert_eq!(cases.iter().filter(|c| **c == "lhs").count(), 10);
    assert_eq!(cases.iter().filter(|c| **c == "infill").count(), 6);
    assert_eq!(cases.iter().filter(|c| **c == "nsga2").count(), 12);
    let ok = done.iter().filter(|e| e.error.is_none()).count();
    assert!(ok >= 20, "{ok} of 28 solved");
    // Planning is a function of what is finished: a fresh study object
    // plans the same infill batch from the first 13 evaluations.
    let again = OptimiseStudy::from_settings(settings, base, 9).unwrap();
    match again.plan(&done[..13]) {
        Plan::Evaluate(t) => {
            let want: Vec<_> = done[13..16].iter().map(|e| e.inputs.clone()).collect();
            assert_eq!(t.iter().map(|t| t.inputs.clone()).collect::<Vec<_>>(), want);
        }
        Plan::Finished => panic!("not finished"),
    }
    let dir = std::env::temp_dir().join(format!("poolside-optimise-test-{}", std::process::id()));
    let md = st.summarise(&done, &dir).unwrap();
    println!("{md}");
    for f in [
        "evaluations.csv",
        "fronts.csv",
        "chosen.csv",
        "front.png",
        "front.svg",
        "angles.png",
        "angles.svg",
        "summary.md",
    ] {
        let m = std::fs::metadata(dir.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert!(m.len() > 100, "{f} is {} bytes", m.len());
    }
    let fronts = std::fs::read_to_string(dir.join("fronts.csv")).unwrap();
    assert!(
        fronts.lines().any(|l| l.starts_with("surrogate,"))
            && fronts.lines().any(|l| l.starts_with("nsga2_full,"))
    );
    let kin = st.chosen_kinematics(&done);
    assert_eq!(kin.len(), 4);
    assert_eq!(kin[0].0, "base");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `velocity: iterate` (the thesis's ch. 7, "estimated in the same manner
/// as described in Chapter 5"): each kick is solved at the speed at which
/// the base's drag (eq. 5.1, `C_D·S` fixed) equals its mean thrust, so
/// T̄/V̄² is the base's for every solved kick. Tolerance 0.5 %: the
/// iteration stops within 0.003 m/s (0.16 % of V̄, about 0.5 % of T̄/V̄²),
/// while at the base's speed these kicks' T̄/V̄² spread by factors.
#[test]
fn with_the_speed_iterated_every_kick_is_at_its_drag_balance() {
    let base = virtual_base(false);
    let (bf, _) = base.figures();
    let (t0, v0) = (bf["mean_thrust_n"], bf["mean_velocity_m_s"]);
    let settings = serde_json::json!({
        "objectives": ["max:mean_thrust_n", "min:work_out_j"],
        "initial": 6, "evaluations": 6, "nsga2_evaluations": 0,
        "velocity": "iterate",
    });
    let st = OptimiseStudy::from_settings(settings, base.clone(), 3).unwrap();
    let done = run_study(&st);
    let ok: Vec<&Evaluation> = done.iter().filter(|e| e.error.is_none()).collect();
    assert!(
        ok.len() >= 4,
        "{} of 6 solved: {:?}",
        ok.len(),
        done.iter().map(|e| &e.error).collect::<Vec<_>>()
    );
    let mut moved = 0;
    for e in &ok {
        let (t, v) = (e.outputs["mean_thrust_n"], e.outputs["mean_velocity_m_s"]);
        assert!(e.outputs["velocity_iterations"] >= 1.0);
        let r = (t / (v * v)) / (t0 / (v0 * v0));
        println!(
            "T̄ {t:.1} N at {v:.3} m/s after {} iterations: T̄/V̄² = {r:.6} × the base's",
            e.outputs["velocity_iterations"]
        );
        assert!((r - 1.0).abs() < 0.005, "T̄ {t} N at {v} m/s: ratio {r}");
        if (v - v0).abs() > 0.05 {
            moved += 1;
        }
    }
    assert!(moved >= 2, "the kicks' speeds barely moved from {v0} m/s");
    // At the base's speed the same kicks are far from that balance.
    let held = serde_json::json!({
        "objectives": ["max:mean_thrust_n", "min:work_out_j"],
        "initial": 6, "evaluations": 6, "nsga2_evaluations": 0,
    });
    let st = OptimiseStudy::from_settings(held, base, 3).unwrap();
    let spread = run_study(&st)
        .iter()
        .filter(|e| e.error.is_none())
        .map(|e| (e.outputs["mean_thrust_n"] / t0 - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(
        spread > 0.1,
        "the held-speed kicks' thrust spread only {spread}"
    );
}

#[test]
fn bad_settings_are_refused() {
    let base = virtual_base(false);
    for s in [
        serde_json::json!({"joints": ["elbow"], "objectives": ["max:mean_thrust_n", "min:work_out_j"]}),
        serde_json::json!({"objectives": ["max:mean_thrust_n"]}),
        serde_json::json!({"objectives": ["max:mean_thrust_n", "min:no_such_figure"]}),
        serde_json::json!({"initial": 50, "evaluations": 10, "objectives": ["max:mean_thrust_n", "min:work_out_j"]}),
        serde_json::json!({"no_such_setting": 1, "objectives": ["max:mean_thrust_n", "min:work_out_j"]}),
        // The default objectives need the muscles, which this base has off.
        serde_json::json!({}),
    ] {
        assert!(
            OptimiseStudy::from_settings(s.clone(), base.clone(), 1).is_err(),
            "{s}"
        );
    }
    let good = serde_json::json!({"objectives": ["max:mean_thrust_n", "min:work_out_j"]});
    assert!(OptimiseStudy::from_settings(good, base, 1).is_ok());
}

/// The thesis's study itself (75 + 150 evaluations, muscles on, 10 kicks
/// of the virtual swimmer), timed; no direct search. Run with
/// `cargo test --test study_optimise -- --ignored --nocapture`.
#[test]
#[ignore]
fn the_chapter_7_study_on_the_virtual_swimmer_timed() {
    let input =
        poolside::bench::synthetic_solve_input_for(10, poolside::sim::swimmer::Technique::T1);
    let base = Arc::new(BaseRun::solve(input).unwrap());
    let st =
        OptimiseStudy::from_settings(serde_json::json!({"nsga2_evaluations": 0}), base, 1).unwrap();
    let t0 = std::time::Instant::now();
    let mut done: Vec<Evaluation> = Vec::new();
    let mut plan_s = 0.0;
    loop {
        let tp = std::time::Instant::now();
        let plan = st.plan(&done);
        plan_s += tp.elapsed().as_secs_f64();
        match plan {
            Plan::Finished => break,
            Plan::Evaluate(tasks) => {
                use rayon::prelude::*;
                let fresh: Vec<Evaluation> = tasks
                    .par_iter()
                    .filter(|t| !done.iter().any(|e| e.index == t.index))
                    .map(|t| st.evaluate(t))
                    .collect();
                done.extend(fresh);
                done.sort_by_key(|e| e.index);
            }
        }
    }
    let dir = std::env::temp_dir().join(format!("poolside-optimise-ch7-{}", std::process::id()));
    let md = st.summarise(&done, &dir).unwrap();
    println!(
        "{md}\nwall {:.1} s, of which planning (Kriging + EHVI) {plan_s:.1} s; files in {}",
        t0.elapsed().as_secs_f64(),
        dir.display()
    );
    assert_eq!(done.len(), 225);
}
