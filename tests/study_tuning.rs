//! The kinematic tuning study (thesis ch. 5, eq. 5.1) on the virtual
//! swimmer: the Fourier representation recovers the swimmer's own joint
//! harmonics, `k = 1` gives back the base run's figures, the velocity
//! iteration converges for k = 0.8–1.2, and thrust and work out grow with k.
//!
//! The base is six kicks of the T1 swimmer (true points at 50 fps, tow-line
//! speed at 1 kHz). Six, not the thesis's ten: the debug test profile
//! solves several times slower than release and the study solves each k
//! several times; six whole kicks are 110 frames for at most 11
//! coefficients a series, and the swimmer repeats every kick exactly, so
//! more kicks would change the means only through the slow (0.4 %) speed
//! variation.

use poolside::body::Joint;
use poolside::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
use poolside::study::fourier::{FourierKinematics, HEAVE};
use poolside::study::tuning::{KValues, TuningArgs, TuningStudy, tuned_input};
use poolside::study::{BaseRun, Plan, Study, Task};
use std::f64::consts::PI;
use std::sync::{Arc, OnceLock};

const KICKS: usize = 6;

fn base() -> Arc<BaseRun> {
    static BASE: OnceLock<Arc<BaseRun>> = OnceLock::new();
    BASE.get_or_init(|| {
        let input = poolside::bench::synthetic_solve_input_for(KICKS, Technique::T1);
        Arc::new(BaseRun::solve(input).expect("the virtual swimmer solves"))
    })
    .clone()
}

fn study(settings: serde_json::Value) -> TuningStudy {
    TuningStudy::from_settings(settings, base(), 7).expect("settings")
}

fn swimmer() -> VirtualSwimmer {
    // The swimmer `bench::synthetic_solve_input_for` films (seed 1).
    VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1))
}

/// Gain of the base solve's smoothing at `f_hz`: the fourth-order zero-lag
/// Butterworth at 3 × the kick frequency, −3 dB there after both passes
/// (`analysis::filter::lowpass4_filtfilt`: |H|² = 1/(1 + (Ω/Ω_c')^8) with
/// the cutoff moved by c = (√2 − 1)^(1/8) and the bilinear prewarp).
fn smoothing_gain(f_hz: f64, kick_hz: f64, fs_hz: f64) -> f64 {
    let c = (2f64.sqrt() - 1.0).powf(0.125);
    let fc = 3.0 * kick_hz;
    let r = c * (PI * f_hz / fs_hz).tan() / (PI * fc / fs_hz).tan();
    1.0 / (1.0 + r.powi(8))
}

/// The swimmer's true Fourier coefficients of a joint (degrees) about the
/// time origin `t0_s`, by a discrete Fourier transform of its exact angles
/// over one period: a second method, not a least-squares fit of sampled
/// and smoothed data.
fn true_coefficients(sw: &VirtualSwimmer, j: Joint, t0_s: f64, h: usize) -> (f64, f64) {
    let n = 2000;
    let period = 1.0 / sw.params.kick_frequency_hz;
    let w = 2.0 * PI * sw.params.kick_frequency_hz;
    let (mut a, mut b) = (0.0, 0.0);
    for i in 0..n {
        let tau = i as f64 / n as f64 * period;
        let y = sw.joint_angles(t0_s + tau).get(j).to_degrees();
        a += y * (h as f64 * w * tau).cos();
        b += y * (h as f64 * w * tau).sin();
    }
    (2.0 * a / n as f64, 2.0 * b / n as f64)
}

#[test]
fn fourier_fit_recovers_the_virtual_swimmers_harmonics() {
    let base = base();
    let fk = FourierKinematics::fit(&base, 5).unwrap();
    let sw = swimmer();
    println!("kick frequency {:.4} Hz (swimmer 2.75)", fk.frequency_hz);
    println!("{}", fk.quality_table_md());
    // The swimmer's angles are exact two-harmonic series and the heave
    // a smooth periodic function: five harmonics hold every joint, the
    // small shoulder and wrist swings (±1.6°) too.
    for (name, q) in &fk.quality {
        assert!(q.r_squared > 0.99, "{name}: R² {}", q.r_squared);
    }
    // The detected kick frequency (toe troughs placed by parabolas) is the
    // swimmer's within 0.2 %; at that frequency error the fitted phase
    // drifts by at most 2π × 3 kicks × 0.002 ≈ 0.04 rad from the span's
    // middle, so coefficients are compared to 0.05 of each joint's first
    // amplitude below.
    assert!((fk.frequency_hz / 2.75 - 1.0).abs() < 0.002);
    let fs = 50.0;
    for j in Joint::ALL {
        let s = fk.joint(j);
        let a1 = s.amplitude(1);
        for h in 1..=5 {
            let (ta, tb) = true_coefficients(&sw, j, fk.t0_s, h);
            let g = smoothing_gain(h as f64 * fk.frequency_hz, fk.frequency_hz, fs);
            let (fa, fb) = (s.a[h - 1], s.b[h - 1]);
            let err = (fa - g * ta).hypot(fb - g * tb);
            println!(
                "{:>13} h{h}: fitted ({fa:7.3}, {fb:7.3})°, truth × gain {g:.4} ({:7.3}, {:7.3})°, error {err:.3}°",
                j.name(),
                g * ta,
                g * tb
            );
            assert!(err < 0.05 * a1 + 0.02, "{} h{h}: {err}°", j.name());
        }
    }
    // The swimmer's own table (sim/swimmer.rs, T1): knee 36° mean, 19° and
    // 4° amplitudes (before its common amplitude scale), phases 110° and
    // 30° in A cos(hθ − φ) with θ the swimmer's kick phase.
    let knee = fk.joint(Joint::Knee);
    let mean = knee.mean.rem_euclid(360.0);
    assert!((mean - 36.0).abs() < 0.3, "knee mean {mean}°");
    let g2 = smoothing_gain(2.0 * fk.frequency_hz, fk.frequency_hz, fs);
    let ratio = knee.amplitude(2) / (g2 * knee.amplitude(1));
    assert!((ratio / (4.0 / 19.0) - 1.0).abs() < 0.03, "A2/A1 {ratio}");
    for (h, phi_deg) in [(1usize, 110.0f64), (2, 30.0)] {
        // A cos(hωτ − ψ) with ψ = φ_h − h θ(t0).
        let want = phi_deg.to_radians() - h as f64 * sw.phase(fk.t0_s);
        let d = (knee.phase_rad(h) - want + PI).rem_euclid(2.0 * PI) - PI;
        println!("knee h{h}: phase error {:.4} rad", d);
        assert!(d.abs() < 0.05, "knee h{h} phase off by {d} rad");
    }
    // The heave against the swimmer's own hip height.
    let rms = {
        let t = &base.output.points.t_s[base.output.frames_solved.clone()];
        let s: f64 = t
            .iter()
            .map(|&x| (fk.hip_z_m(x) - sw.hip_z_m(x)).powi(2))
            .sum();
        (s / t.len() as f64).sqrt()
    };
    println!(
        "heave: RMS {:.2} mm from the swimmer's hip height",
        1e3 * rms
    );
    // Its oscillation is centimetres; the smoothing takes a few per cent of
    // its second harmonic.
    assert!(rms < 2e-3, "{rms} m");
    assert!(fk.quality_of(HEAVE).is_some());
}

#[test]
fn coefficients_are_settable_by_name_and_scaling_leaves_the_means() {
    let fk = FourierKinematics::fit(&base(), 3).unwrap();
    assert_eq!(fk.coefficient_names().len(), 8 * 7);
    let t = vec![fk.t0_s + 0.1, fk.t0_s + 0.2];
    let before = fk.joint_series(&t);
    let mut g = fk.clone();
    let a1 = g.get("knee.a1").unwrap();
    g.set("knee.a1", a1 + 10.0).unwrap();
    let after = g.joint_series(&t);
    let w = 2.0 * PI * fk.frequency_hz;
    for (i, ti) in t.iter().enumerate() {
        let d = (after.angles[i].get(Joint::Knee) - before.angles[i].get(Joint::Knee)).to_degrees();
        let want = 10.0 * (w * (ti - fk.t0_s)).cos();
        assert!((d - want).abs() < 1e-9, "{d} {want}");
        assert_eq!(
            after.angles[i].get(Joint::Hip),
            before.angles[i].get(Joint::Hip)
        );
    }
    for bad in [
        "knee", "knee.c1", "knee.a0", "knee.a4", "elbow.a1", "heave.x",
    ] {
        assert!(g.get(bad).is_err(), "{bad}");
    }
    assert!(g.get("heave.b3").is_ok());
    // Scaling: harmonics times k, means untouched, other joints untouched.
    let s = fk.scaled(0.5, &[Joint::Knee]);
    assert_eq!(s.joint(Joint::Knee).mean, fk.joint(Joint::Knee).mean);
    assert_eq!(s.joint(Joint::Knee).b[1], 0.5 * fk.joint(Joint::Knee).b[1]);
    assert_eq!(s.joint(Joint::Hip), fk.joint(Joint::Hip));
    assert_eq!(s.heave, fk.heave);
}

#[test]
fn settings_are_checked() {
    let v = KValues::Spec("0.8:0.05:1.2".into()).values().unwrap();
    assert_eq!(v.len(), 9);
    assert_eq!(v[4], 1.0);
    assert_eq!(
        KValues::Spec("0.5, 1,2".into()).values().unwrap(),
        vec![0.5, 1.0, 2.0]
    );
    for bad in ["", "1:0:2", "2:0.1:1", "a:b:c", "1:2", "-1"] {
        assert!(KValues::Spec(bad.into()).values().is_err(), "{bad:?}");
    }
    let b = base();
    for bad in [
        serde_json::json!({"joints": ["elbow"]}),
        serde_json::json!({"relaxation": 0.0}),
        serde_json::json!({"tolerance_m_s": -1.0}),
        serde_json::json!({"harmonics": 0}),
        serde_json::json!({"k_values": "x"}),
        serde_json::json!({"area": "wetted"}),
        serde_json::json!({"no_such_setting": 1}),
    ] {
        assert!(
            TuningStudy::from_settings(bad.clone(), b.clone(), 1).is_err(),
            "{bad}"
        );
    }
    // The command line's defaults are the study's defaults, and its saved
    // settings plan the same tasks again.
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        t: TuningArgs,
    }
    let cli = <Cli as clap::Parser>::try_parse_from(["x"]).unwrap();
    let s = TuningStudy::from_settings(cli.t.settings(), b.clone(), 1).unwrap();
    assert_eq!(s.kind(), "tuning");
    assert_eq!(s.k_values().len(), 9);
    assert_eq!(s.budget(), Some(9));
    let again = TuningStudy::from_settings(s.settings_json(), b, 1).unwrap();
    assert_eq!(again.plan(&[]), s.plan(&[]));
}

/// k = 1: the Fourier kinematics solved with the base's own measured speed
/// isolates the representation's error; solved at the constant mean speed
/// it adds the constant speed's; the iteration then lands near the base's
/// mean speed.
#[test]
fn k_one_reproduces_the_base_run() {
    let base = base();
    let s = study(serde_json::json!({}));
    let (bf, _) = base.figures();
    let kin = s.kinematics_for(1.0);
    // 1. Same kinematics, the base's measured speed series.
    let mut input = tuned_input(&base, &kin, 1.0, true);
    input.velocity = base.input.velocity.clone();
    let same = poolside::model::chain::solve_chain(&input).unwrap();
    let (sf, _) = poolside::study::figures_of(&same);
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    let f = |m: &poolside::study::Figures, k: &str| m.get(k).copied().unwrap_or(f64::NAN);
    println!(
        "Fourier k=1, measured speed: T̄ {:.2} N (base {:.2}), W_O {:.2} J ({:.2}), W_M {:.2} J ({:.2}), activity {:.4} ({:.4})",
        f(&sf, "mean_thrust_n"),
        f(&bf, "mean_thrust_n"),
        f(&sf, "work_out_j"),
        f(&bf, "work_out_j"),
        f(&sf, "muscle_work_j"),
        f(&bf, "muscle_work_j"),
        f(&sf, "mean_max_activity"),
        f(&bf, "mean_max_activity"),
    );
    // The swimmer's angles are exact Fourier series and its heave nearly
    // so: what is left is the smoothing's ends and the heave's RMS of about
    // a millimetre, worth well under 1 % of thrust and work.
    for k in [
        "mean_thrust_n",
        "work_out_j",
        "muscle_work_j",
        "mean_max_activity",
    ] {
        assert!(
            rel(f(&sf, k), f(&bf, k)) < 0.01,
            "{k}: {} vs {}",
            f(&sf, k),
            f(&bf, k)
        );
    }
    // 2. The constant mean speed in place of the measured series.
    let run = s.tune(1.0);
    let v0 = f(&bf, "mean_velocity_m_s");
    let first = &run.iteration.steps[0];
    println!(
        "Fourier k=1, constant {:.3} m/s: T̄ {:.2} N ({:+.2} % of the base)",
        first.velocity_m_s,
        first.mean_thrust_n,
        100.0 * (first.mean_thrust_n / f(&bf, "mean_thrust_n") - 1.0)
    );
    assert_eq!(first.velocity_m_s, v0);
    // The tow-line speed swings ±0.16 m/s (8 %) about its mean with the
    // kick; the reactive thrust's mean depends on the speed through the
    // U ∂h/∂x part of the tail's lateral velocity, whose mean over a swing
    // of ±8 % moves by ~(0.08)²/2 ≈ 0.3 % of it: allowed 1 % (measured
    // +0.02 %).
    assert!(rel(first.mean_thrust_n, f(&bf, "mean_thrust_n")) < 0.01);
    // 3. The iteration from there.
    let it = &run.iteration;
    let out = run.output.as_ref().unwrap();
    let (rf, _) = poolside::study::figures_of(out);
    println!(
        "k=1 iteration: V {:.4} m/s after {} iterations (ΔV {:.5}), base {:.4}; T̄ {:.2} N, W_O {:.2} J, W_M {:.2} J, η_P {:.4} (base {:.4}), St {:.4} (base {:.4})",
        it.velocity_m_s,
        it.iterations,
        it.velocity_change_m_s,
        v0,
        f(&rf, "mean_thrust_n"),
        f(&rf, "work_out_j"),
        f(&rf, "muscle_work_j"),
        f(&rf, "propulsive_efficiency"),
        f(&bf, "propulsive_efficiency"),
        f(&rf, "strouhal"),
        f(&bf, "strouhal"),
    );
    assert!(it.converged);
    // V² ∝ T̄ at a fixed drag: a thrust off by ≤ 1 % moves the speed by
    // ≤ 0.5 % (measured 0.01 %).
    assert!(rel(it.velocity_m_s, v0) < 0.005);
    // Thrust, muscle work, activity and Strouhal number come back within
    // 1 % (the thrust was within 0.1 % at the base's speed and V within
    // 0.5 %; St = A f / V).
    for k in [
        "mean_thrust_n",
        "muscle_work_j",
        "mean_max_activity",
        "strouhal",
    ] {
        assert!(
            rel(f(&rf, k), f(&bf, k)) < 0.01,
            "{k}: {} vs {}",
            f(&rf, k),
            f(&bf, k)
        );
    }
    // W_O = ∫ T̄(t) U(t) dt: at a constant speed it is T̄ V × the solved
    // span exactly (an identity, to the 1 % of the span's ends on the
    // resampled grid); with the measured speed it also holds the
    // covariance of thrust and the speed's ±8 % swing, which a constant
    // speed cannot have: measured +6.1 %, so W_O and η_P = W_O / W_M are
    // allowed 8 % from the base's.
    let span = f(&rf, "solved_to_s") - f(&rf, "solved_from_s");
    let identity = f(&rf, "mean_thrust_n") * it.velocity_m_s * span;
    println!(
        "W_O at constant speed {:.2} J, T̄ V span {:.2} J; base (measured speed) {:.2} J",
        f(&rf, "work_out_j"),
        identity,
        f(&bf, "work_out_j")
    );
    assert!(rel(f(&rf, "work_out_j"), identity) < 0.01);
    for k in ["work_out_j", "propulsive_efficiency"] {
        assert!(
            rel(f(&rf, k), f(&bf, k)) < 0.08,
            "{k}: {} vs {}",
            f(&rf, k),
            f(&bf, k)
        );
    }
}

#[test]
fn the_study_converges_for_k_0_8_to_1_2_and_thrust_and_work_grow_with_k() {
    let s = study(serde_json::json!({}));
    let Plan::Evaluate(tasks) = s.plan(&[]) else {
        panic!("nothing planned")
    };
    assert_eq!(tasks.len(), 9);
    let done: Vec<_> = tasks.iter().map(|t| s.evaluate(t)).collect();
    assert_eq!(s.plan(&done), Plan::Finished);
    let dir = std::env::temp_dir().join(format!("poolside-tuning-{}", std::process::id()));
    let md = s.summarise(&done, &dir).unwrap();
    println!("{md}");
    for f in [
        "summary.md",
        "tuning.csv",
        "goodness_of_fit.csv",
        "fourier.json",
        "tuning.png",
        "tuning.svg",
    ] {
        let p = dir.join(f);
        assert!(
            std::fs::metadata(&p)
                .map(|m| m.len() > 100)
                .unwrap_or(false),
            "{}",
            p.display()
        );
    }
    let csv = std::fs::read_to_string(dir.join("tuning.csv")).unwrap();
    assert_eq!(csv.lines().count(), 10);
    let _ = std::fs::remove_dir_all(&dir);
    let d = s.drag();
    let get =
        |e: &poolside::study::Evaluation, k: &str| e.outputs.get(k).copied().unwrap_or(f64::NAN);
    for e in &done {
        assert!(e.error.is_none(), "{}: {:?}", e.case, e.error);
        assert_eq!(get(e, "converged"), 1.0, "{}", e.case);
        assert!(get(e, "velocity_change_m_s").abs() < 0.003, "{}", e.case);
        // The converged speed balances the drag of eq. 5.1: the last update
        // moved V by < 0.003 m/s, so ½ρV²C_D·S and T̄ agree to 2 × 0.003/V
        // (0.3 %), loosened to 0.5 % for the final solve at the updated V.
        let v = get(e, "velocity_m_s");
        let drag = 0.5 * d.rho_kg_m3 * v * v * d.drag_coefficient * d.area_m2;
        let t = get(e, "mean_thrust_n");
        assert!(
            (drag / t - 1.0).abs() < 0.005,
            "{}: drag {drag} thrust {t}",
            e.case
        );
        assert_eq!(get(e, "mean_velocity_m_s"), v);
    }
    for w in done.windows(2) {
        for k in ["mean_thrust_n", "work_out_j", "velocity_m_s"] {
            assert!(
                get(&w[1], k) > get(&w[0], k),
                "{k} does not grow from {} to {}: {} → {}",
                w[0].case,
                w[1].case,
                get(&w[0], k),
                get(&w[1], k)
            );
        }
    }
}

/// k = 0: every joint at its mean angle and no heave — a rigid, bent body
/// gliding. Lighthill's thrust of a body without lateral motion is the
/// momentum it sheds at the tail, ½ m w² with w = U ∂h/∂x − ∂h/∂t there; a
/// glide makes no positive thrust worth a speed, so the iteration must
/// not report one: either it says there is none (not converged), or the
/// speed it reaches is a small fraction of the base's.
#[test]
fn k_zero_has_no_speed_to_hold() {
    let s = study(serde_json::json!({"k_values": [0.0]}));
    let e = s.evaluate(&Task {
        index: 0,
        case: "k=0.00".into(),
        seed: 1,
        inputs: [("k".to_string(), 0.0)].into_iter().collect(),
    });
    println!("k=0: {:?} {:?}", e.outputs, e.error);
    let run = s.tune(0.0);
    for st in &run.iteration.steps {
        println!(
            "  V {:.4} m/s: T̄ {:.3} N, A {:?}",
            st.velocity_m_s, st.mean_thrust_n, st.kick_amplitude_m
        );
    }
    let v0 = s.drag().base_velocity_m_s;
    let t0 = s.drag().base_thrust_n;
    let first = &run.iteration.steps[0];
    assert!(first.mean_thrust_n < 0.05 * t0, "{} N", first.mean_thrust_n);
    assert!(
        !run.iteration.converged || run.iteration.velocity_m_s < 0.2 * v0,
        "{:?}",
        run.iteration
    );
}
