//! The digitisation-error Monte Carlo study (thesis ch. 6) on the virtual
//! swimmer: σ = 0 is the base solve, seeds reproduce, the spread scales
//! with σ, the thesis's ±0.035 m gives a per-node table and ranking, and
//! the comparison of two runs is a correct t-test.
//!
//! The base is 4 kicks of technique T1, as the thesis's ch. 6 recording
//! (four kick cycles); with muscles every solve takes ~0.3–0.6 s in the
//! test profile, so the repetitions here are 1–8 per case, not 100. What
//! each test asserts is stated with why that N suffices.

use poolside::bench::synthetic_solve_input_for;
use poolside::body::points::Units;
use poolside::rng::Rng;
use poolside::sim::swimmer::Technique;
use poolside::study::montecarlo::student::{student_t_cdf, student_t_two_sided_p};
use poolside::study::montecarlo::{
    self, ALL, CaseStats, FigureStats, MonteCarloArgs, MonteCarloStudy, NODES, case_stats,
    compare_runs, compare_runs_on, compare_study_dirs, rank_nodes,
};
use poolside::study::{BaseRun, Evaluation, Plan, Study};
use rayon::prelude::*;
use serde_json::json;
use std::sync::{Arc, OnceLock};

const KICKS: usize = 4;

fn base(technique: Technique) -> Arc<BaseRun> {
    static T1: OnceLock<Arc<BaseRun>> = OnceLock::new();
    static T2: OnceLock<Arc<BaseRun>> = OnceLock::new();
    let cell = match technique {
        Technique::T1 => &T1,
        _ => &T2,
    };
    cell.get_or_init(|| {
        Arc::new(BaseRun::solve(synthetic_solve_input_for(KICKS, technique)).expect("base solves"))
    })
    .clone()
}

fn study(settings: serde_json::Value, technique: Technique, seed: u64) -> MonteCarloStudy {
    MonteCarloStudy::from_settings(settings, base(technique), seed).expect("settings")
}

/// Every task of the study's first batch, evaluated in parallel (the
/// runner's job, done here without it), sorted by index.
fn run(study: &MonteCarloStudy) -> Vec<Evaluation> {
    let Plan::Evaluate(tasks) = study.plan(&[]) else {
        panic!("a fresh study has work");
    };
    let mut done: Vec<Evaluation> = tasks.par_iter().map(|t| study.evaluate(t)).collect();
    done.sort_by_key(|e| e.index);
    assert_eq!(study.plan(&done), Plan::Finished, "one batch does it all");
    done
}

/// The records without their wall times (`seconds`, and the solve's own
/// `solve_seconds` among the figures).
fn without_time(mut e: Vec<Evaluation>) -> Vec<Evaluation> {
    for x in &mut e {
        x.seconds = 0.0;
        x.outputs.remove("solve_seconds");
    }
    e
}

#[test]
fn sigma_zero_every_repetition_equals_the_unperturbed_solve() {
    // σ = 0 adds ±0 to every coordinate: every point is bit-for-bit the
    // base's (x + 0 = x for every finite x ≠ −0, and −0 + ±0 compares
    // equal), and the chain is a pure function, so each figure must be the
    // base's exactly. One repetition per case covers all eight cases (each
    // has its own seed and node set; the draws are made and multiplied by
    // 0).
    let b = base(Technique::T1);
    let (want, verdict) = b.figures();
    let s = study(
        json!({"sigma_m": 0.0, "repetitions": 1, "nodes": ["toe", "ankle", "knee", "hip", "shoulder", "wrist", "finger", "all"]}),
        Technique::T1,
        16,
    );
    assert_eq!(s.cases().len(), 8);
    let done = run(&s);
    assert_eq!(done.len(), 8);
    for e in &done {
        assert!(e.error.is_none(), "{}: {:?}", e.case, e.error);
        assert_eq!(e.verdict, verdict, "{}", e.case);
        // The wall time is left out of the outputs (they are reproducible).
        assert!(!e.outputs.contains_key("solve_seconds"));
        // `solve_seconds` is the solve's wall time, not a result.
        for (k, v) in want.iter().filter(|(k, _)| k.as_str() != "solve_seconds") {
            let got = e
                .outputs
                .get(k)
                .unwrap_or_else(|| panic!("{}: {k} missing", e.case));
            assert_eq!(got.to_bits(), v.to_bits(), "{} {k}: {got} vs {v}", e.case);
        }
        for k in [
            "error_rms_x_m",
            "error_rms_z_m",
            "thrust_rms_dev_n",
            "max_activity_rms_dev",
        ] {
            assert_eq!(e.outputs.get(k), Some(&0.0), "{} {k}", e.case);
        }
    }
    // No spread: the eight T̄ agree, so their SD is 0 (to the rounding of
    // the mean of equal numbers).
    let t: Vec<f64> = done.iter().map(|e| e.outputs["mean_thrust_n"]).collect();
    let sd = FigureStats::of(&t, None).sd.unwrap();
    assert!(sd <= 1e-12 * t[0].abs(), "{sd}");
}

#[test]
fn the_same_seed_reproduces_in_any_order_and_another_seed_does_not() {
    // Each evaluation draws from Rng::new(task.seed) alone: the same seed
    // gives identical records (timing aside) even evaluated in reverse
    // order; another study seed gives other draws, hence another T̄ (a
    // 0.035 m error on the hip moves T̄ by ~1 N, far above rounding).
    let settings = json!({"repetitions": 3, "nodes": ["hip"]});
    let a = study(settings.clone(), Technique::T1, 7);
    let first = without_time(run(&a));
    let Plan::Evaluate(tasks) = a.plan(&[]) else {
        panic!()
    };
    let mut reversed: Vec<Evaluation> = tasks.iter().rev().map(|t| a.evaluate(t)).collect();
    reversed.sort_by_key(|e| e.index);
    assert_eq!(first, without_time(reversed));
    let other = without_time(run(&study(settings, Technique::T1, 8)));
    for (x, y) in first.iter().zip(&other) {
        assert_ne!(x.seed, y.seed);
        assert_ne!(
            x.outputs["mean_thrust_n"], y.outputs["mean_thrust_n"],
            "{}",
            x.index
        );
    }
}

#[test]
fn the_spread_doubles_with_sigma() {
    // First-order error propagation: T̄ ≈ T̄₀ + g·e for small errors e, so
    // SD(T̄) ∝ σ. The same study seed draws the same standard normals at σ
    // and 2σ (the draws do not depend on σ), so the Monte Carlo noise of
    // the ratio cancels and what remains is the chain's nonlinearity
    // (second-order terms, kick boundaries moving by a frame, the muscle
    // recruitment's active set). 8 repetitions of `all` suffice for a
    // ratio with common random numbers; tolerance ±20 % for T̄ and ±30 %
    // for the activity (an optimisation's output, less linear).
    let sd = |sigma: f64| {
        let s = study(
            json!({"sigma_m": sigma, "repetitions": 8, "nodes": ["all"]}),
            Technique::T1,
            3,
        );
        let done = run(&s);
        let stats = case_stats(&done, s.base_figures(), s.cases());
        (
            stats[0].sd("mean_thrust_n").unwrap(),
            stats[0].sd("mean_max_activity").unwrap(),
            stats[0].figure("error_rms_x_m").unwrap().rms,
        )
    };
    let (t1, a1, e1) = sd(0.0175);
    let (t2, a2, e2) = sd(0.035);
    println!(
        "SD of T̄: {t1:.4} N at σ = 0.0175 m, {t2:.4} N at 0.035 m (ratio {:.3}); SD of activity {a1:.5}, {a2:.5} (ratio {:.3})",
        t2 / t1,
        a2 / a1
    );
    // The applied errors are exactly proportional (same draws × 2).
    assert!((e2 / e1 - 2.0).abs() < 1e-12, "{e1} {e2}");
    assert!((t2 / t1 - 2.0).abs() < 0.4, "T̄ ratio {}", t2 / t1);
    assert!((a2 / a1 - 2.0).abs() < 0.6, "activity ratio {}", a2 / a1);
}

#[test]
fn the_thesis_sigma_gives_every_case_a_spread_and_ranks_the_nodes() {
    // σ = 0.035 m, 8 repetitions per case (the thesis's own muscle study
    // used 10 and found the same thrust spreads as with 100, §6.5). With 8
    // the SD of each case is known to about ±27 % (1/√(2·7)), enough to
    // report it and rank the nodes, not to separate close neighbours: the
    // ranking is printed and documented, not asserted. What is asserted:
    // every case solves and has SD > 0; the applied errors' RMS is σ
    // (thousands of draws: ±5 %); independent errors on all nodes spread
    // T̄ at least as much as the largest single node (variances add: the
    // sum's SD ≥ the largest part's; 0.7× allows the estimates' noise).
    let s = study(json!({"repetitions": 8}), Technique::T1, 2013);
    assert_eq!(s.cases().len(), 8);
    assert_eq!(s.budget(), Some(64));
    let done = run(&s);
    let dir = tempdir("mc_t1");
    let summary = s.summarise(&done, &dir).expect("summary");
    println!("{summary}");
    let stats = case_stats(&done, s.base_figures(), s.cases());
    assert_eq!(stats.len(), 8);
    for c in &stats {
        assert_eq!(c.failed, 0, "{}", c.case);
        assert_eq!(c.evaluations, 8);
        assert!(c.sd("mean_thrust_n").unwrap() > 0.0, "{}", c.case);
        assert!(c.sd("mean_max_activity").unwrap() > 0.0, "{}", c.case);
        for k in ["error_rms_x_m", "error_rms_z_m"] {
            let rms = c.figure(k).unwrap().rms;
            assert!((rms / 0.035 - 1.0).abs() < 0.05, "{} {k} {rms}", c.case);
        }
    }
    let thrust = rank_nodes(&stats, "mean_thrust_n");
    let activity = rank_nodes(&stats, "mean_max_activity");
    println!("ranking by SD of T̄: {thrust:?}");
    println!("ranking by SD of activity: {activity:?}");
    assert_eq!(thrust.len(), 7);
    assert_eq!(activity.len(), 7);
    assert!(thrust.windows(2).all(|w| w[0].1 >= w[1].1));
    let all = stats.iter().find(|c| c.case == ALL).unwrap();
    assert!(all.sd("mean_thrust_n").unwrap() >= 0.7 * thrust[0].1);
    // The files of the summary.
    let csv = std::fs::read_to_string(dir.join("montecarlo_cases.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9, "header + 8 cases");
    assert!(csv.lines().next().unwrap().contains("mean_thrust_n_sd"));
    let png = std::fs::read(dir.join("montecarlo_sd.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(
        std::fs::read_to_string(dir.join("montecarlo_sd.svg"))
            .unwrap()
            .contains("<svg")
    );
    for n in NODES {
        assert!(summary.contains(n.name()), "{}", n.name());
    }

    // The thesis's use of it (§6.4): is the T1–T2 difference larger than
    // digitising error? T2's `all` case, then both folders compared.
    let s2 = study(
        json!({"repetitions": 8, "nodes": ["all"]}),
        Technique::T2,
        2013,
    );
    let done2 = run(&s2);
    let dir2 = tempdir("mc_t2");
    s2.summarise(&done2, &dir2).unwrap();
    write_evaluations(&dir, &done);
    write_evaluations(&dir2, &done2);
    let st2 = case_stats(&done2, s2.base_figures(), s2.cases());
    let c = compare_runs(all, &st2[0]);
    println!("T1 vs T2: {}", c.verdict);
    println!(
        "  (Welch on the Monte Carlo means: t = {:.2}, df = {:.1}, p = {:.3})",
        c.welch_t, c.welch_df, c.welch_p
    );
    let from_dirs = compare_study_dirs(&dir, &dir2, "all").unwrap();
    assert_eq!(from_dirs[0], c, "the folders give the in-memory comparison");
    assert_eq!(from_dirs.len(), montecarlo::SUMMARISED.len());
    // The statistic is the difference of the unperturbed solves over the
    // digitising noise of a difference.
    let d = base(Technique::T1).figures().0["mean_thrust_n"]
        - base(Technique::T2).figures().0["mean_thrust_n"];
    assert!((c.difference - d).abs() < 1e-12);
    assert!((c.t - d / (c.sd_a.powi(2) + c.sd_b.powi(2)).sqrt()).abs() < 1e-9);
}

#[test]
fn a_pixel_base_takes_sigma_in_metres_or_pixels() {
    // The same virtual swimmer's points in image pixels (u = 110 x,
    // v = −110 z: 0.035 m is 3.85 px, the thesis's Table 6.2 scale). σ in
    // metres is applied as σ·scale pixels; the applied error, back in
    // metres, has RMS σ (≈ 1200 draws per axis: ±6 %, 3 SDs of the RMS
    // estimate 1/√(2n)); σ_px = 3.85 is the same study.
    let k = 110.0;
    let mut input = synthetic_solve_input_for(KICKS, Technique::T1);
    for f in &mut input.kinematics.points {
        for p in f.iter_mut() {
            *p = [p[0] * k, -p[1] * k];
        }
    }
    input.kinematics.units = Units::Pixels { px_per_m: Some(k) };
    let b = Arc::new(BaseRun::solve(input).unwrap());
    let m = MonteCarloStudy::from_settings(
        json!({"sigma_m": 0.035, "repetitions": 1, "nodes": ["knee"]}),
        b.clone(),
        5,
    )
    .unwrap();
    let px = MonteCarloStudy::from_settings(
        json!({"sigma_px": 3.85, "repetitions": 1, "nodes": ["knee"]}),
        b.clone(),
        5,
    )
    .unwrap();
    assert!((px.sigma_m() - 0.035).abs() < 1e-12);
    let Plan::Evaluate(tasks) = m.plan(&[]) else {
        panic!()
    };
    assert!((tasks[0].inputs["sigma_px"] - 3.85).abs() < 1e-12);
    let e = m.evaluate(&tasks[0]);
    assert!(e.error.is_none(), "{:?}", e.error);
    for a in ["x", "z"] {
        let rms_m = e.outputs[&format!("error_rms_{a}_m")];
        let rms_px = e.outputs[&format!("error_rms_{a}_px")];
        assert!((rms_m / 0.035 - 1.0).abs() < 0.06, "{a}: {rms_m}");
        assert!((rms_px / rms_m - k).abs() < 1e-9);
    }
    let e_px = px.evaluate(&tasks[0]);
    // 0.035 × 110 and 3.85 differ in the last bit at most: the same draws,
    // the same T̄ to rounding.
    let (a, b) = (e.outputs["mean_thrust_n"], e_px.outputs["mean_thrust_n"]);
    assert!((a - b).abs() < 1e-9 * a.abs(), "{a} {b}");
    // σ in pixels on a metre base has no scale to go by.
    assert!(
        MonteCarloStudy::from_settings(json!({"sigma_px": 3.0}), base(Technique::T1), 1).is_err()
    );
}

#[test]
fn bad_settings_are_refused_and_the_cli_options_make_the_default_study() {
    let b = base(Technique::T1);
    for bad in [
        json!({"nodes": ["elbow"]}),
        json!({"nodes": ["hip", "hip"]}),
        json!({"sigma_m": 0.01, "sigma_px": 1.0}),
        json!({"sigma_m": -0.01}),
        json!({"repetitions": 0}),
        json!({"sigmaa_m": 0.01}),
    ] {
        assert!(
            MonteCarloStudy::from_settings(bad.clone(), b.clone(), 1).is_err(),
            "{bad}"
        );
    }
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        mc: MonteCarloArgs,
    }
    use clap::Parser;
    let cli = Cli::parse_from(["x"]);
    let s = MonteCarloStudy::from_settings(cli.mc.settings(), b.clone(), 1).unwrap();
    assert_eq!(s.budget(), Some(800), "the thesis's 7 nodes + all × 100");
    assert_eq!(s.sigma_m(), 0.035);
    assert_eq!(s.kind(), "montecarlo");
    // The saved settings rebuild the same study.
    let again = MonteCarloStudy::from_settings(s.settings_json(), b.clone(), 1).unwrap();
    assert_eq!(again.plan(&[]), s.plan(&[]));
    let cli = Cli::parse_from([
        "x",
        "--sigma-m",
        "0.01",
        "--repetitions",
        "12",
        "--nodes",
        "toe,hip,all",
    ]);
    let s = MonteCarloStudy::from_settings(cli.mc.settings(), b, 1).unwrap();
    assert_eq!(s.cases(), ["toe_tip", "hip", "all"]);
    assert_eq!(s.budget(), Some(36));
}

#[test]
fn student_t_p_values_match_the_tables() {
    // Two-sided critical values from the standard tables (3–4 significant
    // figures: the p at a rounded t is within 5e-4 of the nominal level).
    for (t, df, p) in [
        (12.706, 1.0, 0.05),
        (4.303, 2.0, 0.05),
        (2.228, 10.0, 0.05),
        (2.086, 20.0, 0.05),
        (3.169, 10.0, 0.01),
        (1.812, 10.0, 0.10),
        (2.750, 30.0, 0.01),
        (1.960, 1e7, 0.05),
    ] {
        let got = student_t_two_sided_p(t, df);
        assert!((got - p).abs() < 5e-4, "t = {t}, df = {df}: {got} vs {p}");
    }
    // Closed forms: df = 1 (Cauchy) p = 1 − (2/π) atan t; df = 2
    // p = 1 − t/√(t² + 2); to rounding.
    for t in [0.1, 0.5, 1.0, 2.5, 7.0] {
        let cauchy = 1.0 - 2.0 / std::f64::consts::PI * f64::atan(t);
        assert!(
            (student_t_two_sided_p(t, 1.0) - cauchy).abs() < 1e-12,
            "{t}"
        );
        let two = 1.0 - t / (t * t + 2.0).sqrt();
        assert!((student_t_two_sided_p(t, 2.0) - two).abs() < 1e-12, "{t}");
    }
    assert_eq!(student_t_two_sided_p(0.0, 5.0), 1.0);
    assert!((student_t_cdf(-2.228, 10.0) - 0.025).abs() < 5e-4);
    assert!((student_t_cdf(2.228, 10.0) - 0.975).abs() < 5e-4);
}

/// A case's statistics from given values (the comparison's unit tests).
fn stats_of(values: &[f64], base: f64) -> CaseStats {
    let mut c = CaseStats {
        case: ALL.into(),
        evaluations: values.len(),
        ..Default::default()
    };
    c.figures
        .insert("mean_thrust_n".into(), FigureStats::of(values, Some(base)));
    c
}

#[test]
fn the_comparison_is_a_t_test_of_the_difference_against_digitising_noise() {
    let mut rng = Rng::new(42);
    let sample: Vec<f64> = (0..6).map(|_| 100.0 + 5.0 * rng.normal()).collect();
    let sd = FigureStats::of(&sample, None).sd.unwrap();
    // Identical runs: no difference, t = 0, p = 1 for both tests.
    let same = compare_runs(&stats_of(&sample, 100.0), &stats_of(&sample, 100.0));
    assert_eq!(same.t, 0.0);
    assert_eq!(same.p, 1.0);
    assert_eq!(same.welch_p, 1.0);
    assert_eq!(same.significant, Some(false));
    // Equal SDs and n = 6 each: df = 2(n − 1) = 10; a difference of
    // 2.228 √2 SD is t = 2.228, the tables' p = 0.05.
    let shifted: Vec<f64> = sample.iter().map(|v| v - 1.0).collect();
    let d = 2.228 * 2f64.sqrt() * sd;
    let c = compare_runs(&stats_of(&sample, 100.0 + d), &stats_of(&shifted, 100.0));
    assert!((c.df - 10.0).abs() < 1e-9, "{}", c.df);
    assert!((c.t - 2.228).abs() < 1e-9);
    assert!((c.p - 0.05).abs() < 5e-4, "{}", c.p);
    // Well separated (10 noise SDs): significant; within one: not.
    let far = compare_runs(
        &stats_of(&sample, 100.0 + 10.0 * sd * 2f64.sqrt()),
        &stats_of(&shifted, 100.0),
    );
    assert_eq!(far.significant, Some(true), "{}", far.verdict);
    assert!(far.p < 1e-4);
    let near = compare_runs(
        &stats_of(&sample, 100.0 + 0.7 * sd),
        &stats_of(&shifted, 100.0),
    );
    assert_eq!(near.significant, Some(false), "{}", near.verdict);
    // Welch on the means is another question: with the same shift of 1
    // between the samples' means but 1000 repetitions it is "significant"
    // while the digitising test, like the shift itself, is not.
    let big: Vec<f64> = (0..1000).map(|_| 100.0 + 5.0 * rng.normal()).collect();
    let big_shift: Vec<f64> = big.iter().map(|v| v - 1.0).collect();
    let w = compare_runs(&stats_of(&big, 101.0), &stats_of(&big_shift, 100.0));
    assert!(w.welch_p < 1e-3, "Welch {}", w.welch_p);
    assert_eq!(w.significant, Some(false), "{}", w.verdict);
    // A figure missing is said, not a panic.
    let none = compare_runs_on(
        &stats_of(&sample, 1.0),
        &stats_of(&sample, 1.0),
        "muscle_work_j",
    );
    assert_eq!(none.significant, None);
    assert!(none.verdict.contains("cannot compare"));
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("poolside_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The runner's layout: one `evaluations/NNNNNN.json` per evaluation.
fn write_evaluations(dir: &std::path::Path, done: &[Evaluation]) {
    let ev = dir.join("evaluations");
    std::fs::create_dir_all(&ev).unwrap();
    for e in done {
        std::fs::write(
            ev.join(format!("{:06}.json", e.index)),
            serde_json::to_vec(e).unwrap(),
        )
        .unwrap();
    }
}
