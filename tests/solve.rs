//! The solver chain end to end: Lighthill's small-amplitude limit through
//! `poolside solve --kinematics`, the thesis's observations on the t1
//! virtual swimmer, `poolside solve RUN_DIR` on a recorded run, and
//! degenerate input.

mod common;

use poolside::bench::synthetic_solve_input;
use poolside::model::kinematics::{N_POINTS, PointSeries, Units};
use poolside::model::solve::{VelocityInput, solve};
use poolside::sim::swimmer::Landmark;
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

fn results(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap()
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
            let t = r["mean_thrust_n"].as_f64().unwrap();
            let (ta, tc) = (wave.analytic(), wave.analytic_chain());
            println!(
                "V/U {v_over_u}, filter {filter}: T {t:.6e} N, T/T_analytic {:.4}, T/T_chain {:.4}, kicks {}",
                t / ta,
                t / tc,
                r["kick_count"]
            );
            assert!((t / tc - 1.0).abs() < 0.02, "{t} vs {tc}");
            assert!((t / ta - 1.0).abs() < 0.02, "{t} vs {ta}");
            assert!((r["kick_frequency_hz"].as_f64().unwrap() - 1.0).abs() < 0.005);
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
            ] {
                assert!(r.get(key).is_some(), "results.json lacks {key}");
            }
            assert!(r["muscle_work_j"].is_null());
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

#[test]
fn thesis_observations_on_the_t1_swimmer() {
    let input = synthetic_solve_input(10);
    let out = solve(&input).unwrap();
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
    println!(
        "t1 truth: mean thrust {:.1} N, peak {:.1} N (mean kick peak {:.1} N), side force mean {:.1} N, W_O {:.1} J, Froude {:.3}, foot share {:.4}",
        r.mean_thrust_n,
        r.peak_thrust_n,
        mean_kick_peak,
        r.mean_side_force_n,
        r.work_out_j,
        r.froude_efficiency.unwrap_or(f64::NAN),
        foot
    );
    for s in &r.segments {
        println!("  {:<10} share {:?}", s.name, s.thrust_share);
    }
    println!(
        "positive peaks per kick {peaks:?}; largest in knee extension in {in_ext} of {} kicks; knee-extension share of positive impulse {:?}",
        out.kicks.len(),
        ext_share
            .iter()
            .map(|x| (x * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>()
    );
    println!(
        "f {:.4} Hz, A {:.4} m, V {:.4} m/s, St {:.4}",
        out.kick_frequency_hz.unwrap(),
        out.kick_amplitude_m.unwrap(),
        out.mean_velocity_m_s.unwrap(),
        out.strouhal.unwrap()
    );
    // What holds on the current virtual swimmer (see docs/validation-thrust.md):
    // the chain runs over ten whole kicks and St matches Table 5.1. The
    // thesis's thrust observations (mean ~99 N, peak ~841 N, 95.5 % from the
    // foot) do NOT hold: its t1 kinematics give a negative mean thrust.
    assert!(out.kicks.len() >= 9);
    assert!((out.strouhal.unwrap() - 0.955).abs() < 0.03);
    assert!(r.mean_thrust_n.is_finite() && r.peak_thrust_n > 0.0);
}

#[test]
fn degenerate_input_is_a_message_or_an_invalid_result() {
    // NaN points in a few frames: filled and noted.
    let mut input = synthetic_solve_input(4);
    for f in 20..23 {
        input.kinematics.points[f][Landmark::Knee.index()] = [f64::NAN, f64::NAN];
    }
    input.kinematics.points[40][Landmark::Wrist.index()][1] = f64::NAN;
    let out = solve(&input).unwrap();
    assert!(out.kicks.len() >= 3 && out.lighthill.mean_thrust_n.is_finite());
    assert!(
        out.notes.iter().any(|n| n.contains("knee: 3 missing")),
        "{:?}",
        out.notes
    );

    // A joint missing for longer than can be filled: a message naming it.
    let mut input = synthetic_solve_input(4);
    for f in 10..60 {
        input.kinematics.points[f][Landmark::Ankle.index()] = [f64::NAN, f64::NAN];
    }
    let e = solve(&input).unwrap_err().to_string();
    assert!(e.contains("ankle"), "{e}");

    // Every point NaN.
    let mut input = synthetic_solve_input(2);
    for p in &mut input.kinematics.points {
        *p = [[f64::NAN; 2]; N_POINTS];
    }
    assert!(solve(&input).is_err());

    // Zero velocity: forces computed, result invalid, a note says why.
    let mut input = synthetic_solve_input(4);
    input.velocity = VelocityInput::Constant(0.0);
    let out = solve(&input).unwrap();
    assert!(!out.valid);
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
    let out = solve(&input).unwrap();
    assert!(!out.valid);
    assert!(
        out.notes.iter().any(|n| n.contains("kick")),
        "{:?}",
        out.notes
    );
    assert!(out.results_json()["strouhal"].is_null());

    // Too few frames, NaN speed, absurd height: messages.
    let mut input = synthetic_solve_input(4);
    input.kinematics.t_s.truncate(5);
    input.kinematics.points.truncate(5);
    assert!(solve(&input).is_err());
    let mut input = synthetic_solve_input(2);
    input.velocity = VelocityInput::Constant(f64::NAN);
    assert!(solve(&input).is_err());
    let mut input = synthetic_solve_input(2);
    input.height_m = 0.0;
    assert!(solve(&input).is_err());

    // A velocity series that does not cover the frames.
    let mut input = synthetic_solve_input(4);
    input.velocity = VelocityInput::Series {
        t_s: vec![0.0, 0.5],
        v_m_s: vec![1.0, 1.0],
    };
    let e = solve(&input).unwrap_err().to_string();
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

/// A recorded run with the camera's motion blur on, solved from its video.
#[test]
fn solve_a_recorded_run_with_blur() {
    let d = common::scratch("solve-run");
    let run = common::record(&d.join("2026-12-15_solve"), &["--duration", "6", "--blur"]);
    let (stdout, _) = common::ok(&["solve", run.to_str().unwrap()]);
    println!("{stdout}");
    let r = results(&run);
    let f = r["kick_frequency_hz"].as_f64().unwrap();
    let v = r["mean_velocity_m_s"].as_f64().unwrap();
    let st = r["strouhal"].as_f64().unwrap();
    // The t1 preset: 2.75 Hz, toe peak-to-peak 0.66 m.
    let st_truth = 0.66 * 2.75 / v;
    println!("run: f {f:.4} Hz, V {v:.4} m/s, St {st:.4} (truth-based {st_truth:.4})");
    assert!((f / 2.75 - 1.0).abs() < 0.01, "{f}");
    assert!((st / st_truth - 1.0).abs() < 0.03, "{st} vs {st_truth}");
    assert!(r["valid"].as_bool().unwrap(), "{}", r["notes"]);
    assert!(r["tracking"]["mean_confidence"].as_f64().unwrap() > 0.8);
}
