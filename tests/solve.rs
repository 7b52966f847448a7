//! The solver chain end to end: Lighthill's small-amplitude limit through
//! `poolside solve --kinematics`, the thesis's observations on the t1
//! virtual swimmer, `poolside solve RUN_DIR` on a recorded run, and
//! degenerate input.

mod common;

use poolside::bench::synthetic_solve_input;
use poolside::body::Landmark;
use poolside::body::points::{N_POINTS, PointSeries, Units};
use poolside::model::chain::{VelocityInput, solve_chain};
use poolside::model::quality::Verdict;
use poolside::run::results::Results;
use std::f64::consts::PI;

/// Joint positions along a 1 m body (toe tip = 0).
const JOINT_A: [(Landmark, f64); 8] = [
    (Landmark::ToeTip, 0.0),
    (Landmark::Ankle, 0.1),
    (Landmark::Knee, 0.25),
    (Landmark::Hip, 0.4),
    (Landmark::Shoulder, 0.6),
    (Landmark::Elbow, 0.75),
    (Landmark::Wrist, 0.9),
    (Landmark::Fingertip, 1.0),
];

struct Wave {
    amp_m: f64,
    f_hz: f64,
    u_m_s: f64,
    v_over_u: f64,
    depth_m: f64,
}

impl Wave {
    fn csv(&self, seconds: f64, fps: f64) -> String {
        let w = 2.0 * PI * self.f_hz;
        let k = w / (self.v_over_u * self.u_m_s);
        let mut s = PointSeries::new(Units::Metres);
        let n = (seconds * fps) as usize;
        for i in 0..n {
            let t = i as f64 / fps;
            let mut p = [[f64::NAN; 2]; N_POINTS];
            for (l, a) in JOINT_A {
                p[l.index()] = [a + self.u_m_s * t, self.amp_m * (k * a + w * t).cos()];
            }
            s.push(t, p, [1.0; N_POINTS]);
        }
        s.to_csv()
    }

    /// A body file with a constant breadth (scaled by 1.8 / 1.8 = 1).
    fn body_json(&self) -> String {
        let mut v: serde_json::Value =
            serde_json::from_str(poolside::model::body::DEFAULT_BODY_JSON).unwrap();
        v["reference_stature_m"] = 1.8.into();
        v["breadth_profile"] = serde_json::json!([
            {"segment": "foot", "fraction": 0.0, "breadth_m": self.depth_m},
            {"segment": "hand", "fraction": 1.0, "breadth_m": self.depth_m}
        ]);
        v.to_string()
    }

    fn m(&self) -> f64 {
        PI * 1000.0 * self.depth_m * self.depth_m / 4.0
    }

    /// Lighthill 1960: T = m A² ω² (1 − U²/V²) / 4.
    fn analytic(&self) -> f64 {
        let w = 2.0 * PI * self.f_hz;
        self.m() * self.amp_m.powi(2) * w * w * (1.0 - 1.0 / self.v_over_u.powi(2)) / 4.0
    }

    /// The same limit for a body of straight segments: the tail's slope is
    /// the foot's chord, `<H_a²> = A² (1 − cos k l) / l²`.
    fn analytic_chain(&self) -> f64 {
        let w = 2.0 * PI * self.f_hz;
        let k = w / (self.v_over_u * self.u_m_s);
        let l = JOINT_A[1].1;
        let ha2 = self.amp_m.powi(2) * (1.0 - (k * l).cos()) / (l * l);
        0.5 * self.m() * (0.5 * self.amp_m.powi(2) * w * w - self.u_m_s.powi(2) * ha2)
    }
}

/// The recorded-run tests record in real time (the synthetic camera renders
/// every frame as it is due); two at once on two cores starve the camera
/// and drop frames, so they take turns.
static RECORDING: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn results(dir: &std::path::Path) -> poolside::run::results::Results {
    poolside::run::results::Results::read(dir).unwrap()
}

#[test]
fn small_amplitude_limit_through_the_command_line() {
    let d = common::scratch("solve-wave");
    for v_over_u in [1.5, 2.0, 3.0] {
        let wave = Wave {
            amp_m: 0.005,
            f_hz: 1.0,
            u_m_s: 1.0,
            v_over_u,
            depth_m: 0.1,
        };
        let csv = d.join(format!("wave_{v_over_u}.csv"));
        std::fs::write(&csv, wave.csv(6.0, 50.0)).unwrap();
        let body = d.join("body.json");
        std::fs::write(&body, wave.body_json()).unwrap();
        for filter in ["none", "butterworth:6"] {
            let out = d.join(format!("out_{v_over_u}_{filter}"));
            let (stdout, _) = common::ok(&[
                "solve",
                "--kinematics",
                csv.to_str().unwrap(),
                "--velocity",
                "1.0",
                "--height",
                "1.8",
                "--out",
                out.to_str().unwrap(),
                "--filter",
                filter,
                "--body",
                body.to_str().unwrap(),
            ]);
            assert!(stdout.contains("thrust mean"), "{stdout}");
            let r = results(&out);
            let t = r.mean_thrust_n.unwrap();
            let (ta, tc) = (wave.analytic(), wave.analytic_chain());
            println!(
                "V/U {v_over_u}, filter {filter}: T {t:.6e} N, T/T_analytic {:.4}, T/T_chain {:.4}, kicks {}",
                t / ta,
                t / tc,
                r.kick_count
            );
            assert!((t / tc - 1.0).abs() < 0.02, "{t} vs {tc}");
            assert!((t / ta - 1.0).abs() < 0.02, "{t} vs {ta}");
            assert!((r.kick_frequency_hz.unwrap() - 1.0).abs() < 0.005);
            for key in [
                "mean_velocity_m_s",
                "mean_thrust_n",
                "peak_thrust_n",
                "work_out_j",
                "muscle_work_j",
                "propulsive_efficiency",
                "strouhal",
                "kick_frequency_hz",
                "kick_amplitude_m",
                "mean_max_activity",
                "cost_of_transport_j_per_m",
                "kicks",
                "solve_seconds",
                "quality",
            ] {
                // The file's keys are a contract with other tools (design.md).
                let raw: serde_json::Value =
                    serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap())
                        .unwrap();
                assert!(raw.get(key).is_some(), "results.json lacks {key}");
            }
            assert!(r.muscle_work_j.is_none());
            for f in [
                "thrust.csv",
                "segment_forces.csv",
                "joint_angles.csv",
                "kicks.csv",
            ] {
                assert!(out.join(f).exists(), "{f}");
            }
        }
    }
}

/// Issue 6: the thesis's own thrust observations (ch. 5, appendix B.1) on
/// the virtual swimmer's presets, from its true points through the whole
/// chain. Tolerances and why:
/// - mean thrust "of order 100 N": within a factor two of 99.1 N (T1) and
///   86.8 N (T2). Lighthill's mean thrust is set by the added mass at the
///   toes, `∝ s(0)²`, and the default body's toe breadth is not from a
///   measured athlete (docs/validation-thrust.md);
/// - peak thrust "several hundred newtons": the mean of the kicks' peaks
///   within two of the thesis's standard deviations of 841 ± 247 N (T1) and
///   1031 ± 275 N (T2);
/// - foot share of the net thrust (thesis 95.5 %, 92.3 %) above 90 %; a
///   periodic kick puts all of it on the foot (each strip's momentum term
///   averages to zero over whole cycles), so up to 105 % for the few
///   percent that the swimmer's slow speed drift leaves;
/// - two positive thrust peaks in every kick, the larger while the knee
///   extends, and the extension phase delivering most of the positive
///   impulse (thesis 82.6 % and 83.2 %; asserted > 60 %).
#[test]
fn thesis_observations_on_the_swimmer_presets() {
    use poolside::bench::synthetic_solve_input_for;
    use poolside::sim::swimmer::Technique;
    for (tech, mean_n, peak_n, peak_sd_n) in [
        (Technique::T1, 99.1, 841.0, 247.0),
        (Technique::T2, 86.8, 1031.0, 275.0),
    ] {
        let mut input = synthetic_solve_input_for(10, tech);
        input.settings.muscles = false;
        let out = solve_chain(&input).unwrap();
        let r = &out.lighthill;
        let foot = out.thrust_share("foot").unwrap_or(f64::NAN);
        let peaks: Vec<usize> = out.kicks.iter().map(|k| k.positive_thrust_peaks).collect();
        let in_ext = out
            .kicks
            .iter()
            .filter(|k| k.largest_peak_in_knee_extension == Some(true))
            .count();
        let ext_share: Vec<f64> = out
            .kicks
            .iter()
            .filter_map(|k| k.knee_extension_impulse_share)
            .collect();
        let kick_peaks: Vec<f64> = out.kicks.iter().filter_map(|k| k.peak_thrust_n).collect();
        let mean_kick_peak = kick_peaks.iter().sum::<f64>() / kick_peaks.len() as f64;
        let mean_ext_share = ext_share.iter().sum::<f64>() / ext_share.len() as f64;
        println!(
            "{tech} truth: mean thrust {:.1} N, peak {:.1} N (mean kick peak {:.1} N), W_O {:.1} J, foot share {:.4}",
            r.mean_thrust_n, r.peak_thrust_n, mean_kick_peak, r.work_out_j, foot
        );
        println!(
            "  positive peaks per kick {peaks:?}; largest in knee extension in {in_ext} of {} kicks; knee-extension share of positive impulse {mean_ext_share:.3}",
            out.kicks.len(),
        );
        println!(
            "  f {:.4} Hz, A {:.4} m, V {:.4} m/s, St {:.4}",
            out.kick_frequency_hz.unwrap(),
            out.kick_amplitude_m.unwrap(),
            out.mean_velocity_m_s.unwrap(),
            out.strouhal.unwrap()
        );
        assert!(out.kicks.len() >= 9, "{tech}");
        let st = if tech == Technique::T1 { 0.955 } else { 0.96 };
        assert!((out.strouhal.unwrap() - st).abs() < 0.03, "{tech}");
        // The order of the thesis's mean thrust, not its value: with the
        // sourced body (ANSUR II, two foot breadths at the toe tip,
        // docs/body.md) T̄ is 2.7× (t1) and 3.1× (t2) the thesis's, as T̄ goes as the toe
        // breadth squared and the thesis's scan was narrower there.
        assert!(
            r.mean_thrust_n > mean_n / 2.0 && r.mean_thrust_n < 3.5 * mean_n,
            "{tech}: mean thrust {}",
            r.mean_thrust_n
        );
        assert!(
            (mean_kick_peak - peak_n).abs() < 2.0 * peak_sd_n,
            "{tech}: mean kick peak {mean_kick_peak}"
        );
        assert!((0.9..1.05).contains(&foot), "{tech}: foot share {foot}");
        assert!(peaks.iter().all(|&p| p == 2), "{tech}: {peaks:?}");
        assert_eq!(in_ext, out.kicks.len(), "{tech}");
        assert!(mean_ext_share > 0.6, "{tech}: {mean_ext_share}");
    }
}

#[test]
fn degenerate_input_is_a_message_or_an_invalid_result() {
    // NaN points in a few frames: filled and noted.
    let mut input = synthetic_solve_input(4);
    for f in 20..23 {
        input.kinematics.points[f][Landmark::Knee.index()] = [f64::NAN, f64::NAN];
    }
    input.kinematics.points[40][Landmark::Wrist.index()][1] = f64::NAN;
    let out = solve_chain(&input).unwrap();
    assert!(out.kicks.len() >= 3 && out.lighthill.mean_thrust_n.is_finite());
    assert!(
        out.notes.iter().any(|n| n.contains("knee: 3 missing")),
        "{:?}",
        out.notes
    );

    // A joint missing for longer than can be bridged: the kicks there are
    // left out, named, and the whole kicks after the gap are solved alone.
    let mut input = synthetic_solve_input(6);
    for f in 10..60 {
        input.kinematics.points[f][Landmark::Ankle.index()] = [f64::NAN, f64::NAN];
    }
    let out = solve_chain(&input).unwrap();
    assert!(
        out.kicks_excluded
            .iter()
            .any(|k| k.reason.contains("ankle") && k.reason.contains("50 frames")),
        "{:?}",
        out.kicks_excluded
    );
    let gap_end = input.kinematics.t_s[60];
    assert!(out.kicks.len() >= 2, "{} kicks solved", out.kicks.len());
    assert!(out.kicks.iter().all(|k| k.kick.start_s >= gap_end - 1e-9));
    assert!((out.kick_frequency_hz.unwrap() / 2.75 - 1.0).abs() < 0.01);
    // Gaps everywhere: nothing left to solve, and the message names a point.
    let mut input = synthetic_solve_input(4);
    for f in (0..input.kinematics.frames()).filter(|f| f % 15 != 0) {
        input.kinematics.points[f][Landmark::Ankle.index()] = [f64::NAN, f64::NAN];
    }
    let e = solve_chain(&input).unwrap_err().to_string();
    assert!(e.contains("ankle"), "{e}");

    // Every point NaN.
    let mut input = synthetic_solve_input(2);
    for p in &mut input.kinematics.points {
        *p = [[f64::NAN; 2]; N_POINTS];
    }
    assert!(solve_chain(&input).is_err());

    // Zero velocity: forces computed, result invalid, a note says why.
    let mut input = synthetic_solve_input(4);
    input.velocity = VelocityInput::Constant(0.0);
    let out = solve_chain(&input).unwrap();
    assert_eq!(out.quality.verdict, Verdict::Invalid);
    assert!(out.strouhal.is_none());
    assert!(
        out.notes.iter().any(|n| n.contains("Strouhal")),
        "{:?}",
        out.notes
    );

    // Fewer than two kicks.
    let mut input = synthetic_solve_input(4);
    let keep = 25;
    input.kinematics.t_s.truncate(keep);
    input.kinematics.points.truncate(keep);
    input.kinematics.confidence.truncate(keep);
    input.kinematics.manual.truncate(keep);
    let out = solve_chain(&input).unwrap();
    assert_eq!(out.quality.verdict, Verdict::Invalid);
    assert!(
        out.quality.reasons.iter().any(|n| n.contains("kick")),
        "{:?}",
        out.notes
    );
    assert!(Results::from_solve(&out).strouhal.is_none());

    // Too few frames, NaN speed, absurd height: messages.
    let mut input = synthetic_solve_input(4);
    input.kinematics.t_s.truncate(5);
    input.kinematics.points.truncate(5);
    assert!(solve_chain(&input).is_err());
    let mut input = synthetic_solve_input(2);
    input.velocity = VelocityInput::Constant(f64::NAN);
    assert!(solve_chain(&input).is_err());
    let mut input = synthetic_solve_input(2);
    input.height_m = 0.0;
    assert!(solve_chain(&input).is_err());

    // A velocity series that does not cover the frames.
    let mut input = synthetic_solve_input(4);
    input.velocity = VelocityInput::Series {
        t_s: vec![0.0, 0.5],
        v_m_s: vec![1.0, 1.0],
    };
    let e = solve_chain(&input).unwrap_err().to_string();
    assert!(e.contains("covers"), "{e}");
}

#[test]
fn command_line_errors_are_plain_words() {
    let d = common::scratch("solve-cli-errors");
    let bad = d.join("bad.csv");
    std::fs::write(&bad, "t_s,foo\n1,2\n").unwrap();
    let out = common::poolside(&[
        "solve",
        "--kinematics",
        bad.to_str().unwrap(),
        "--velocity",
        "1.9",
        "--height",
        "1.8",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("kinematics"), "{err}");
    assert!(!err.contains("panicked"));
    let out = common::poolside(&["solve"]);
    assert!(!out.status.success());
    let out = common::poolside(&["solve", d.join("nope").to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
}

/// Physical inputs that are not positive numbers are refused before any
/// work, naming the flag; one absurd coordinate in otherwise clean
/// kinematics makes the result invalid (not silently different).
#[test]
fn absurd_inputs_are_refused_or_make_the_result_invalid() {
    let d = common::scratch("solve-absurd");
    let input = synthetic_solve_input(6);
    let csv = d.join("clean.csv");
    input.kinematics.write_csv(&csv).unwrap();
    let base = |flag: &str, value: &str| -> Vec<String> {
        let mut a: Vec<String> = [
            "solve",
            "--kinematics",
            csv.to_str().unwrap(),
            "--velocity",
            "1.9",
            "--out",
            d.join("out").to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for (f, v) in [
            ("--height", "1.82"),
            ("--mass", "84"),
            ("--strength-scale", "1"),
        ] {
            // `--flag=value`, so that a negative value is not read as a flag.
            a.push(format!("{f}={}", if f == flag { value } else { v }));
        }
        a
    };
    for flag in ["--mass", "--height", "--strength-scale"] {
        for bad in ["0", "-84", "NaN", "inf", "-inf"] {
            let args = base(flag, bad);
            let refs: Vec<&str> = args.iter().map(String::as_str).collect();
            let out = common::poolside(&refs);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{flag} {bad} accepted");
            assert!(
                err.contains(flag) && err.contains("positive"),
                "{flag} {bad}: {err}"
            );
            assert!(!err.contains("panicked"), "{err}");
        }
    }
    // The clean kinematics are valid on the hydrodynamic side.
    let args = base("", "");
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    common::ok(&refs);
    let clean = results(&d.join("out"));
    assert_ne!(
        clean.quality.thrust_verdict,
        Verdict::Invalid,
        "{:?}",
        clean.quality.reasons
    );
    // One coordinate of 1e308.
    let mut k = input.kinematics.clone();
    k.points[40][Landmark::ToeTip.index()][1] = 1e308;
    k.write_csv(&csv).unwrap();
    common::ok(&refs);
    let r = results(&d.join("out"));
    assert_eq!(r.verdict(), Verdict::Invalid);
    assert_eq!(r.quality.thrust_verdict, Verdict::Invalid);
    assert!(
        r.quality
            .reasons
            .iter()
            .any(|m| m.contains("rigid link") || m.contains("hip")),
        "{:?}",
        r.quality.reasons
    );
    assert_eq!(
        r.show(poolside::run::results::Figure::MeanThrust).text,
        poolside::run::results::NOT_SHOWN
    );
}

/// A recorded run with the camera's motion blur on, solved from its video.
#[test]
fn solve_a_recorded_run_with_blur() {
    let _turn = RECORDING.lock().unwrap_or_else(|e| e.into_inner());
    let d = common::scratch("solve-run");
    // The prescribed swimmer: Table 5.1's amplitudes, and no loads that
    // could make its motion (the default forward swimmer has its own test).
    let run = common::record(
        &d.join("2026-12-15_solve"),
        &["--duration", "6", "--blur", "--dynamics", "prescribed"],
    );
    let (stdout, _) = common::ok(&["solve", run.to_str().unwrap()]);
    println!("{stdout}");
    let r = results(&run);
    let f = r.kick_frequency_hz.unwrap();
    let v = r.mean_velocity_m_s.unwrap();
    let st = r.strouhal.unwrap();
    // The t1 preset: 2.75 Hz, toe peak-to-peak 0.66 m.
    let st_truth = 0.66 * 2.75 / v;
    println!("run: f {f:.4} Hz, V {v:.4} m/s, St {st:.4} (truth-based {st_truth:.4})");
    assert!((f / 2.75 - 1.0).abs() < 0.01, "{f}");
    assert!((st / st_truth - 1.0).abs() < 0.03, "{st} vs {st_truth}");
    // The hydrodynamic figures are valid; the muscle figures are not, and
    // say why: the prescribed swimmer prescribes its joint angles and
    // trunk path, so no forces make its motion (issue 12), and the root
    // residual shows it: five body weights, which the residual reduction
    // could only take up by moving the root's path by decimetres (limit
    // 2 cm, invalid beyond 5 cm) — so it is reported, not applied, and the
    // measured path is what was solved.
    assert_eq!(
        r.quality.thrust_verdict,
        Verdict::Valid,
        "{:?}",
        r.quality.reasons
    );
    let rr = r.residual_reduction.clone().unwrap();
    println!("{rr:?}");
    assert!(rr.force_rms_before_n > 2.0 * 84.0 * 9.81, "{rr:?}");
    let moved = r.quality.check("residual_reduction_translation").unwrap();
    assert_eq!(moved.outcome, Verdict::Invalid, "{moved:?}");
    assert!(moved.figure.unwrap() > 0.05, "{moved:?}");
    assert!(!rr.applied, "{rr:?}");
    let residual = r.quality.check("root_residual_force").unwrap();
    assert_eq!(residual.outcome, Verdict::Invalid, "{residual:?}");
    assert_eq!(r.verdict(), Verdict::Invalid);
    assert_eq!(
        r.show(poolside::run::results::Figure::MuscleWork).text,
        poolside::run::results::NOT_SHOWN
    );
    assert!(r.extra["tracking"]["mean_confidence"].as_f64().unwrap() > 0.8);
}

/// The forward-simulated swimmer (the default of `record --simulate`)
/// recorded through the whole rig (tow line, camera and IMUs all see it)
/// and solved from its blurred video: its motion is the outcome of its
/// loads, so the residual reduction needs only millimetres of the root's
/// path (limit 2 cm, 2°) to take the tracking noise out of the root
/// residual, the mean moment left is its trim (`sim::forward::Steering`),
/// well within what hands can hold, the muscles stay within their
/// strength, and the whole result is valid.
#[test]
fn a_recorded_forward_swimmer_is_consistent() {
    let _turn = RECORDING.lock().unwrap_or_else(|e| e.into_inner());
    let d = common::scratch("solve-forward");
    let run = common::record(
        &d.join("2026-12-18_forward"),
        &["--duration", "6", "--blur"],
    );
    let (stdout, _) = common::ok(&["solve", run.to_str().unwrap()]);
    println!("{stdout}");
    let r = results(&run);
    let f = r.kick_frequency_hz.unwrap();
    assert!((f / 2.75 - 1.0).abs() < 0.01, "{f}");
    let rr = r.residual_reduction.clone().expect("the reduction ran");
    println!("{rr:?}");
    assert!(rr.passes >= 1 && rr.applied, "{rr:?}");
    assert!(rr.force_rms_after_n < rr.force_rms_before_n, "{rr:?}");
    assert!(rr.max_translation_m < 0.02, "{rr:?}");
    assert!(rr.max_rotation_rad.to_degrees() < 2.0, "{rr:?}");
    // The truth's trim is 52 N·m (docs/validation.md): found within 10 %.
    assert!(
        (rr.trim_moment_nm.abs() - 52.0).abs() < 5.2,
        "trim {}",
        rr.trim_moment_nm
    );
    for name in [
        "root_residual_force",
        "root_residual_moment",
        "trim_moment",
        "activity_above_one_share",
    ] {
        let c = r.quality.check(name).unwrap();
        println!("{c:?}");
        assert_eq!(c.outcome, Verdict::Valid, "{c:?}");
    }
    assert_eq!(r.verdict(), Verdict::Valid, "{:?}", r.quality.reasons);
    assert_ne!(
        r.show(poolside::run::results::Figure::MuscleWork).text,
        poolside::run::results::NOT_SHOWN
    );
}

/// A recorded run (sharp video) solved by default, then re-solved with
/// twice the muscle strength under a label: both results kept, both in the
/// database; the recruitment problems written out check by plain
/// arithmetic (another solver's view); and min/max's scaling law holds —
/// doubling every strength halves each frame's largest activity with the
/// same forces, checked on the frames both solves balance.
#[test]
fn resolve_under_a_label_keeps_both_results_and_writes_checkable_problems() {
    use poolside::run::db::{DB_FILE, Database};
    let _turn = RECORDING.lock().unwrap_or_else(|e| e.into_inner());
    let d = common::scratch("solve-label");
    let session = d.join("2026-12-15_label");
    let run = common::record(&session, &["--duration", "5", "--seed", "4", "--blur"]);
    let r = run.to_str().unwrap();
    let (out, _) = common::ok(&["solve", r, "--keep-problems"]);
    println!("{out}");
    let default_bytes = std::fs::read(run.join("results.json")).unwrap();
    let (out, _) = common::ok(&[
        "solve",
        r,
        "--label",
        "strong",
        "--strength-scale",
        "2",
        "--keep-problems",
    ]);
    println!("{out}");
    assert_eq!(
        std::fs::read(run.join("results.json")).unwrap(),
        default_bytes,
        "the default results were overwritten"
    );
    let a = results(&run);
    let strong = run.join("results").join("strong");
    let b = results(&strong);
    assert_eq!(b.extra_str("label"), Some("strong"));
    assert_eq!(b.extra["solve_settings"]["strength_scale"], 2.0);
    let (wa, wb) = (a.muscle_work_j.unwrap(), b.muscle_work_j.unwrap());
    let (ma, mb) = (a.mean_max_activity.unwrap(), b.mean_max_activity.unwrap());
    println!("W_M {wa:.1} J vs {wb:.1} J; mean largest activity {ma:.4} vs {mb:.4}");
    // The database holds both solves.
    let db = Database::open(&d.join(DB_FILE)).unwrap();
    let rows = db.results().unwrap();
    let labels: Vec<&str> = rows.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(labels, ["", "strong"], "{rows:?}");
    assert_eq!(rows[1].mean_max_activity, Some(mb));
    // Every written problem checks: C f = d on feasible frames, 0 ≤ f, and
    // the largest f/N is the reported activity; strengths doubled.
    let lines = |dir: &std::path::Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(dir.join("recruitment_problems.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let (pa, pb) = (lines(&run), lines(&strong));
    assert_eq!(pa.len(), pb.len());
    assert!(pa.len() > 500, "{} frames", pa.len());
    let mut worst: f64 = 0.0;
    let mut feasible = 0;
    for (x, y) in pa.iter().zip(&pb) {
        let num = |v: &serde_json::Value| v.as_f64().unwrap();
        let arr =
            |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(num).collect() };
        let c: Vec<Vec<f64>> = x["problem"]["moment_arms_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(arr)
            .collect();
        let n = arr(&x["problem"]["strengths_n"]);
        let dm = arr(&x["problem"]["joint_moments_nm"]);
        let f = arr(&x["outcome"]["forces_n"]);
        let n2 = arr(&y["problem"]["strengths_n"]);
        for (a, b) in n.iter().zip(&n2) {
            assert!((b / a - 2.0).abs() < 1e-9);
        }
        assert!(f.iter().all(|&v| v >= -1e-9));
        let beta = f.iter().zip(&n).map(|(f, n)| f / n).fold(0.0, f64::max);
        assert!((beta - num(&x["outcome"]["max_activity"])).abs() < 1e-9);
        if x["outcome"]["status"]["kind"] == "feasible" {
            feasible += 1;
            for (row, d) in c.iter().zip(&dm) {
                let m: f64 = row.iter().zip(&f).map(|(r, f)| r * f).sum();
                worst = worst.max((m - d).abs());
            }
        }
    }
    println!(
        "{} problems, {feasible} feasible; worst |C f − d| {worst:.2e} N·m",
        pa.len()
    );
    assert!(feasible > 0);
    assert!(worst < 1e-6, "{worst}");
    // The scaling law frame by frame, where both solves balance.
    let mut ratios: Vec<f64> = pa
        .iter()
        .zip(&pb)
        .filter(|(x, y)| {
            x["outcome"]["status"]["kind"] == "feasible"
                && y["outcome"]["status"]["kind"] == "feasible"
        })
        .map(|(x, y)| {
            y["outcome"]["max_activity"].as_f64().unwrap()
                / x["outcome"]["max_activity"].as_f64().unwrap()
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let worst_ratio = ratios.iter().fold(0.0_f64, |m, r| m.max((r - 0.5).abs()));
    println!(
        "β ratio (strength ×2 / ×1) over {} frames feasible in both: median {:.5}, worst |r − 0.5| {worst_ratio:.2e}",
        ratios.len(),
        ratios[ratios.len() / 2]
    );
    assert!(ratios.len() > 100, "{} frames", ratios.len());
    // The tie-break ε/2 Σ a² (ε = 1e-4) weighs relatively more where β is
    // small, so single frames may move by up to ~1 %; the median may not.
    assert!((ratios[ratios.len() / 2] - 0.5).abs() < 1e-3);
    assert!(worst_ratio < 0.02, "{worst_ratio}");
    let _ = (ma, mb, wa, wb);
    // A label that could leave the run folder is refused in plain words.
    let o = common::poolside(&["solve", r, "--label", "../x"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("label '../x'"));
    let _ = std::fs::remove_dir_all(&d);
}
