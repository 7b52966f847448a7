use super::elongated_body_forces as solve;
use super::forces::{endpoint_derivative_weights, mean_uniform};
use super::*;

const RHO: f64 = WATER_DENSITY_KG_M3;

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

/// Frames of a body described by `f(a, t) -> (x, z)`.
fn sampled(a_m: &[f64], t_s: &[f64], f: impl Fn(f64, f64) -> (f64, f64)) -> BodyMotion {
    let mut x_m = Vec::new();
    let mut z_m = Vec::new();
    for &t in t_s {
        let (xr, zr): (Vec<f64>, Vec<f64>) = a_m.iter().map(|&a| f(a, t)).unzip();
        x_m.push(xr);
        z_m.push(zr);
    }
    BodyMotion {
        t_s: t_s.to_vec(),
        a_m: a_m.to_vec(),
        x_m,
        z_m,
    }
}

/// A straight body swimming at `u` in +x with a small wave
/// `z = amp cos(k a + ω t)` travelling tailward at `v = ω/k` relative to
/// it: in the body frame (x' = −a, water streaming at +U) this is
/// Lighthill's h = amp cos(k x' − ω t).
struct Wave {
    len_m: f64,
    points: usize,
    amp_m: f64,
    u_m_s: f64,
    v_m_s: f64,
    freq_hz: f64,
    fps: f64,
    periods: usize,
}

impl Wave {
    fn small(v_over_u: f64) -> Self {
        Wave {
            len_m: 1.0,
            points: 41,
            amp_m: 0.005,
            u_m_s: 1.0,
            v_m_s: v_over_u,
            freq_hz: 2.0,
            fps: 50.0,
            periods: 10,
        }
    }

    fn motion(&self) -> BodyMotion {
        let omega = 2.0 * PI * self.freq_hz;
        let k = omega / self.v_m_s;
        let frames = (self.periods as f64 / self.freq_hz * self.fps).round() as usize + 1;
        let t = linspace(0.0, self.periods as f64 / self.freq_hz, frames);
        let a = linspace(0.0, self.len_m, self.points);
        sampled(&a, &t, |a, t| {
            (a + self.u_m_s * t, self.amp_m * (k * a + omega * t).cos())
        })
    }
}

fn depth(n: usize, s: f64) -> Vec<f64> {
    vec![s; n]
}

#[test]
fn small_amplitude_limit_matches_lighthill_1960() {
    let s = 0.1;
    let m = added_mass_kg_m(s, RHO);
    for v_over_u in [1.25, 1.5, 2.0, 3.0] {
        let wave = Wave::small(v_over_u);
        let omega = 2.0 * PI * wave.freq_hz;
        let r = solve(
            &wave.motion(),
            &depth(wave.points, s),
            &[],
            &LighthillSettings::default(),
        )
        .unwrap();
        let u = wave.u_m_s;
        let v = wave.v_m_s;
        let thrust = m * wave.amp_m.powi(2) * omega * omega * (1.0 - u * u / (v * v)) / 4.0;
        let eta = (1.0 + u / v) / 2.0;
        let thrust_ratio = r.mean_thrust_n / thrust;
        let eta_ratio = r.froude_efficiency.unwrap() / eta;
        println!(
            "V/U = {v_over_u}: T = {:.6} N (analytic {thrust:.6}), ratio {thrust_ratio:.5}; \
                 eta = {:.5} (analytic {eta:.5}), ratio {eta_ratio:.5}",
            r.mean_thrust_n,
            r.froude_efficiency.unwrap()
        );
        assert!(
            (thrust_ratio - 1.0).abs() < 0.02,
            "V/U {v_over_u}: {thrust_ratio}"
        );
        assert!(
            (eta_ratio - 1.0).abs() < 0.02,
            "V/U {v_over_u}: {eta_ratio}"
        );
        assert!((r.mean_speed_m_s - u).abs() < 1e-12);
        assert!(r.caveats.is_empty());
    }
}

/// A human-like dolphin kick: six straight segments (foot, shank, thigh,
/// trunk, arm, hand; joints at a = 0, 0.25, 0.70, 1.15, 1.70, 2.30,
/// 2.50 m) whose angles swing as a wave travelling tailward, chained
/// from the finger tips, which move forward at `u` with a small heave.
/// Inextensible by construction. Returns the motion, the depth profile
/// (lateral breadth, feet together, arms overhead) and the segments.
struct Kick {
    freq_hz: f64,
    u_m_s: f64,
    kicks: usize,
    fps: f64,
    strips: [usize; 6],
    /// Factor on every segment's swing amplitude.
    swing: f64,
}

const JOINT_A_M: [f64; 7] = [0.0, 0.25, 0.70, 1.15, 1.70, 2.30, 2.50];
const JOINT_DEPTH_M: [f64; 7] = [0.16, 0.14, 0.22, 0.36, 0.44, 0.12, 0.06];
const SEGMENT_NAMES: [&str; 6] = ["foot", "shank", "thigh", "trunk", "arm", "hand"];
/// Swing amplitude (rad) and phase lag (rad) of each segment's angle.
const SWING_RAD: [f64; 6] = [0.55, 0.35, 0.25, 0.10, 0.05, 0.05];
const LAG_RAD: [f64; 6] = [2.9, 2.3, 1.5, 0.7, 0.2, 0.0];

impl Kick {
    fn t1() -> Self {
        Kick {
            freq_hz: 2.75,
            u_m_s: 1.9,
            kicks: 10,
            fps: 50.0,
            strips: [4, 5, 5, 6, 6, 3],
            swing: 1.0,
        }
    }

    fn a_m(&self) -> Vec<f64> {
        let mut a = vec![0.0];
        for (s, n) in self.strips.iter().enumerate() {
            let (a0, a1) = (JOINT_A_M[s], JOINT_A_M[s + 1]);
            a.extend((1..=*n).map(|i| a0 + (a1 - a0) * i as f64 / *n as f64));
        }
        a
    }

    fn segments(&self) -> Vec<Segment> {
        let mut first = 0;
        SEGMENT_NAMES
            .iter()
            .zip(self.strips)
            .map(|(name, n)| {
                first += n;
                Segment::new(name, first - n, first)
            })
            .collect()
    }

    fn depth_m(&self) -> Vec<f64> {
        self.a_m()
            .iter()
            .map(|&a| {
                let j = JOINT_A_M.partition_point(|&k| k <= a).clamp(1, 6) - 1;
                let f = (a - JOINT_A_M[j]) / (JOINT_A_M[j + 1] - JOINT_A_M[j]);
                JOINT_DEPTH_M[j] + f * (JOINT_DEPTH_M[j + 1] - JOINT_DEPTH_M[j])
            })
            .collect()
    }

    fn times(&self) -> Vec<f64> {
        let duration = self.kicks as f64 / self.freq_hz;
        let frames = (duration * self.fps).round() as usize + 1;
        linspace(0.0, duration, frames)
    }

    /// Point positions at time `t` for the parametric positions `a_m`.
    fn pose(&self, a_m: &[f64], t: f64) -> (Vec<f64>, Vec<f64>) {
        let omega = 2.0 * PI * self.freq_hz;
        let n = a_m.len();
        let (mut x, mut z) = (vec![0.0; n], vec![0.0; n]);
        x[n - 1] = self.u_m_s * t;
        z[n - 1] = 0.03 * (omega * t).sin();
        for j in (0..n - 1).rev() {
            let mid = (a_m[j] + a_m[j + 1]) / 2.0;
            let s = JOINT_A_M.partition_point(|&k| k <= mid).clamp(1, 6) - 1;
            let theta = self.swing * SWING_RAD[s] * (omega * t - LAG_RAD[s]).sin();
            let da = a_m[j + 1] - a_m[j];
            x[j] = x[j + 1] - da * theta.cos();
            z[j] = z[j + 1] - da * theta.sin();
        }
        (x, z)
    }

    fn motion_at(&self, t_s: &[f64]) -> BodyMotion {
        let a_m = self.a_m();
        let (x_m, z_m) = t_s.iter().map(|&t| self.pose(&a_m, t)).unzip();
        BodyMotion {
            t_s: t_s.to_vec(),
            a_m,
            x_m,
            z_m,
        }
    }

    fn motion(&self) -> BodyMotion {
        self.motion_at(&self.times())
    }

    fn solve(&self, settings: &LighthillSettings) -> LighthillResult {
        solve(&self.motion(), &self.depth_m(), &self.segments(), settings).unwrap()
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn rigid_translation_gives_no_force() {
    let a = linspace(0.0, 2.0, 21);
    let t = linspace(0.0, 1.0, 26);
    let depth = depth(21, 0.3);
    // Straight and level, and straight at 20° sliding along its own axis:
    // the water has no normal velocity to carry, so w = 0 everywhere.
    let (c, s) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
    for motion in [
        sampled(&a, &t, |a, t| (a + 1.8 * t, 0.4)),
        sampled(&a, &t, |a, t| ((a + 1.8 * t) * c, (a + 1.8 * t) * s - 1.0)),
    ] {
        let r = solve(&motion, &depth, &[], &LighthillSettings::default()).unwrap();
        assert!(max_abs(&r.thrust_n) < 1e-9, "{}", max_abs(&r.thrust_n));
        assert!(max_abs(&r.side_force_n) < 1e-9);
        assert!(r.strip_normal_force_n.iter().all(|f| max_abs(f) < 1e-9));
        assert!(
            (r.mean_speed_m_s - 1.8 * (motion.x_m[1][0] - motion.x_m[0][0]) / (1.8 / 25.0)).abs()
                < 1e-9
        );
        assert!(r.work_out_j.abs() < 1e-9 && r.wake_energy_j.abs() < 1e-9);
        // Nothing is put into the water, so there is no efficiency.
        assert_eq!(r.froude_efficiency, None);
        assert_eq!(r.caveats, vec![Caveat::NoEnergyInput]);
    }
}

/// A straight body heaving without pitching is the V → ∞ limit of the
/// travelling wave: T = m A² ω² / 4 and Froude efficiency 1/2.
#[test]
fn pure_heave_is_the_infinite_wave_speed_limit() {
    let (amp, omega, u, s) = (0.004, 2.0 * PI * 2.0, 1.2, 0.1);
    let a = linspace(0.0, 1.0, 21);
    let t = linspace(0.0, 5.0, 251);
    let motion = sampled(&a, &t, |a, t| (a + u * t, amp * (omega * t).sin()));
    let r = solve(&motion, &depth(21, s), &[], &LighthillSettings::default()).unwrap();
    let expected = added_mass_kg_m(s, RHO) * amp * amp * omega * omega / 4.0;
    assert!(
        (r.mean_thrust_n / expected - 1.0).abs() < 0.01,
        "{}",
        r.mean_thrust_n / expected
    );
    assert!((r.froude_efficiency.unwrap() - 0.5).abs() < 0.01);
}

#[test]
fn mirroring_in_z_flips_side_and_normal_forces_only() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings::default());
    let mut m = kick.motion();
    m.z_m.iter_mut().flatten().for_each(|z| *z = -*z);
    let f = solve(
        &m,
        &kick.depth_m(),
        &kick.segments(),
        &LighthillSettings::default(),
    )
    .unwrap();
    let scale = max_abs(&r.thrust_n);
    assert!(max_abs_diff(&r.thrust_n, &f.thrust_n) < 1e-9 * scale);
    let flipped: Vec<f64> = f.side_force_n.iter().map(|q| -q).collect();
    assert!(max_abs_diff(&r.side_force_n, &flipped) < 1e-9 * scale);
    let (p, n) = (&r.segments[0], &f.segments[0]);
    let neg: Vec<f64> = n.negative_force_n.iter().map(|v| -v).collect();
    assert!(max_abs_diff(&p.positive_force_n, &neg) < 1e-9 * scale);
    assert!((r.froude_efficiency.unwrap() - f.froude_efficiency.unwrap()).abs() < 1e-12);
}

#[test]
fn swimming_towards_minus_x_gives_the_same_forces() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings::default());
    let mut m = kick.motion();
    m.x_m.iter_mut().flatten().for_each(|x| *x = 7.0 - *x);
    let f = solve(
        &m,
        &kick.depth_m(),
        &kick.segments(),
        &LighthillSettings::default(),
    )
    .unwrap();
    assert_eq!((r.swim_direction, f.swim_direction), (1.0, -1.0));
    let scale = max_abs(&r.thrust_n);
    assert!(max_abs_diff(&r.thrust_n, &f.thrust_n) < 1e-9 * scale);
    assert!(max_abs_diff(&r.side_force_n, &f.side_force_n) < 1e-9 * scale);
    assert!((r.mean_speed_m_s - f.mean_speed_m_s).abs() < 1e-12);
    assert!(r.mean_speed_m_s > 1.8);
}

#[test]
fn shifting_the_origin_changes_nothing() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings::default());
    let mut m = kick.motion();
    m.x_m.iter_mut().flatten().for_each(|x| *x += 12.5);
    m.z_m.iter_mut().flatten().for_each(|z| *z -= 1.5);
    m.t_s.iter_mut().for_each(|t| *t += 100.0);
    let f = solve(
        &m,
        &kick.depth_m(),
        &kick.segments(),
        &LighthillSettings::default(),
    )
    .unwrap();
    let scale = max_abs(&r.thrust_n);
    assert!(max_abs_diff(&r.thrust_n, &f.thrust_n) < 1e-6 * scale);
    assert!(max_abs_diff(&r.side_force_n, &f.side_force_n) < 1e-6 * scale);
}

/// Reversing time turns the kick into a body sliding backwards with a
/// headward wave: eq. 4.10's tail term is even in time and the momentum
/// term averages to the same boundary value, so the mean thrust is the
/// same; the speed is negative, so there is no efficiency.
#[test]
fn time_reversal_keeps_mean_thrust_and_flags_backward_speed() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings::default());
    let times = kick.times();
    let end = *times.last().unwrap();
    let mut m = kick.motion_at(&times.iter().map(|t| end - t).collect::<Vec<_>>());
    m.t_s = times;
    let f = solve(
        &m,
        &kick.depth_m(),
        &kick.segments(),
        &LighthillSettings::default(),
    )
    .unwrap();
    assert!((f.mean_thrust_n - r.mean_thrust_n).abs() < 1e-9 * r.peak_thrust_n);
    assert!((f.mean_speed_m_s + r.mean_speed_m_s).abs() < 1e-9);
    assert_eq!(f.froude_efficiency, None);
    assert!(matches!(f.caveats[0], Caveat::NoForwardSpeed { .. }));
}

/// Largest |a − b| over the samples at least `edge_s` from either end.
fn interior_diff(t_s: &[f64], a: &[f64], b: &[f64], edge_s: f64) -> f64 {
    let (t0, t1) = (t_s[0] + edge_s, t_s[t_s.len() - 1] - edge_s);
    t_s.iter()
        .zip(a.iter().zip(b))
        .filter(|(t, _)| **t >= t0 && **t <= t1)
        .fold(0.0, |m, (_, (x, y))| m.max((x - y).abs()))
}

/// 50 fps video (18 frames per kick), uniform or with jittered frame
/// times, against the same kinematics at 1000 fps.
#[test]
fn frame_rate_and_jittered_frame_times() {
    let set = LighthillSettings::default();
    let truth = Kick {
        fps: 1000.0,
        ..Kick::t1()
    }
    .solve(&set);
    let kick = Kick::t1();
    let uniform = kick.solve(&set);
    // Jitter every inner frame by up to ±30 % of the frame interval, as
    // webcam timestamps do; the body is sampled at the true times.
    let mut times = kick.times();
    let dt = times[1] - times[0];
    let n = times.len();
    for (i, t) in times.iter_mut().enumerate().take(n - 1).skip(1) {
        *t += 0.3 * dt * (((i * 7919) % 13) as f64 / 6.0 - 1.0);
    }
    let jittered = solve(
        &kick.motion_at(&times),
        &kick.depth_m(),
        &kick.segments(),
        &set,
    )
    .unwrap();
    let natural = kick.solve(&LighthillSettings {
        time_spline: SplineKind::CubicNatural,
        ..Default::default()
    });
    let peak = truth.peak_thrust_n;
    for (name, r) in [
        ("uniform", &uniform),
        ("jittered", &jittered),
        ("natural", &natural),
    ] {
        assert_eq!(r.t_s.len(), truth.t_s.len());
        let mean = r.mean_thrust_n / truth.mean_thrust_n - 1.0;
        let inner = interior_diff(&r.t_s, &r.thrust_n, &truth.thrust_n, 0.1) / peak;
        let all = max_abs_diff(&r.thrust_n, &truth.thrust_n) / peak;
        let eta = r.froude_efficiency.unwrap() - truth.froude_efficiency.unwrap();
        println!(
            "{name:8}: mean thrust {:+.3} %, largest error {:.2} % of peak ({:.2} % beyond 0.1 s from the ends), efficiency {eta:+.4}",
            100.0 * mean,
            100.0 * all,
            100.0 * inner
        );
        assert!(
            mean.abs() < 0.01 && inner < 0.03 && eta.abs() < 0.005,
            "{name}"
        );
        if name != "natural" {
            assert!(all < 0.15, "{name}");
        } else {
            // Zero curvature forced at the ends: a spike of the order of
            // the whole peak thrust at both ends of the record.
            assert!(all > 0.5);
        }
    }
    let coarse_grid = kick.solve(&LighthillSettings {
        resample_hz: 250.0,
        ..Default::default()
    });
    let d_grid = coarse_grid.mean_thrust_n / uniform.mean_thrust_n - 1.0;
    println!(
        "250 Hz grid vs 500 Hz: mean thrust {:+.4} %",
        100.0 * d_grid
    );
    assert!(d_grid.abs() < 1e-3);
}

/// A large-amplitude smooth (fish-like) wave, inextensible by chaining
/// strips: the mean thrust must settle as the strips get finer.
#[test]
fn converges_with_strips_on_a_smooth_large_amplitude_wave() {
    let (len, freq, u) = (1.0, 2.0, 0.8);
    let omega = 2.0 * PI * freq;
    let k = 2.0 * PI / 0.9;
    let t = linspace(0.0, 5.0, 251);
    let mean = |n: usize| {
        let a = linspace(0.0, len, n);
        let mut x_m = Vec::new();
        let mut z_m = Vec::new();
        for &t in &t {
            // Tangent angle up to 0.6 rad at the tail, growing tailward.
            let (mut x, mut z) = (vec![u * t; n], vec![0.0; n]);
            for j in (0..n - 1).rev() {
                let mid = (a[j] + a[j + 1]) / 2.0;
                let theta = 0.6 * (1.0 - mid / len).powi(2) * (k * mid + omega * t).sin();
                x[j] = x[j + 1] - (a[j + 1] - a[j]) * theta.cos();
                z[j] = z[j + 1] - (a[j + 1] - a[j]) * theta.sin();
            }
            x_m.push(x);
            z_m.push(z);
        }
        let motion = BodyMotion {
            t_s: t.clone(),
            a_m: a.clone(),
            x_m,
            z_m,
        };
        let depth: Vec<f64> = a.iter().map(|a| 0.05 + 0.1 * a).collect();
        solve(&motion, &depth, &[], &LighthillSettings::default())
            .unwrap()
            .mean_thrust_n
    };
    let (t21, t41, t161) = (mean(21), mean(41), mean(161));
    println!(
        "smooth wave: mean thrust {t21:.3} / {t41:.3} / {t161:.3} N with 20 / 40 / 160 strips"
    );
    assert!(t161 > 0.0);
    assert!((t41 / t161 - 1.0).abs() < 0.02 && (t21 / t161 - 1.0).abs() < 0.05);
}

#[test]
fn segment_forces_add_up() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings::default());
    let n_t = r.t_s.len();
    // Segments cover the body: their thrust sums to T at every instant.
    for k in 0..n_t {
        let sum: f64 = r.segments.iter().map(|s| s.thrust_n[k]).sum();
        assert!((sum - r.thrust_n[k]).abs() < 1e-9 * r.peak_thrust_n);
    }
    let shares: f64 = r.segments.iter().map(|s| s.thrust_share.unwrap()).sum();
    assert!((shares - 1.0).abs() < 1e-9);
    for (seg, spec) in r.segments.iter().zip(kick.segments()) {
        let (lo, hi) = (kick.a_m()[spec.first_point], kick.a_m()[spec.last_point]);
        for k in 0..n_t {
            let net: f64 = spec.strips().map(|i| r.strip_normal_force_n[i][k]).sum();
            let split = seg.positive_force_n[k] + seg.negative_force_n[k];
            assert!((net - split).abs() < 1e-9 * r.peak_thrust_n);
            assert!(seg.positive_force_n[k] >= 0.0 && seg.negative_force_n[k] <= 0.0);
            assert_eq!(
                seg.positive_centre_a_m[k].is_some(),
                seg.positive_force_n[k] > 0.0
            );
            for c in [seg.positive_centre_a_m[k], seg.negative_centre_a_m[k]]
                .into_iter()
                .flatten()
            {
                assert!(
                    c >= lo && c <= hi,
                    "{} centre {c} outside {lo}..{hi}",
                    seg.name
                );
            }
        }
    }
    // A rigid foot: its centre of effort is where a linear w profile
    // puts it, never beyond the toes.
    assert!(
        r.segments[0]
            .positive_centre_a_m
            .iter()
            .flatten()
            .all(|c| *c <= 0.25)
    );
}

#[test]
fn restripping_a_body_of_straight_segments_changes_little() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings::default());
    let motion = kick.motion();
    let coarse = Kick {
        strips: [1, 1, 1, 1, 1, 1],
        ..Kick::t1()
    };
    let (m1, d1) = motion.restrip(&kick.depth_m(), &coarse.a_m()).unwrap();
    // Joints only: one strip per segment, so the tail tangent is the foot.
    let f = solve(&m1, &d1, &coarse.segments(), &LighthillSettings::default()).unwrap();
    let tail = mean_uniform(&f.tail_thrust_n) / mean_uniform(&r.tail_thrust_n) - 1.0;
    assert!(tail.abs() < 1e-6, "{tail}");
    let fine = Kick {
        strips: [8, 10, 10, 12, 12, 6],
        ..Kick::t1()
    };
    let (m2, d2) = motion.restrip(&kick.depth_m(), &fine.a_m()).unwrap();
    let g = solve(&m2, &d2, &fine.segments(), &LighthillSettings::default()).unwrap();
    let d_fine = g.mean_thrust_n / r.mean_thrust_n - 1.0;
    let d_coarse = f.mean_thrust_n / r.mean_thrust_n - 1.0;
    println!(
        "restrip: 6 strips {:+.2} %, 60 strips {:+.3} % mean thrust vs 29 strips",
        100.0 * d_coarse,
        100.0 * d_fine
    );
    assert!(d_fine.abs() < 0.01);
}

#[test]
fn placing_a_hand_fixed_body_in_the_pool() {
    let kick = Kick::t1();
    let global = kick.motion();
    let last = global.points() - 1;
    let mut local = global.clone();
    for row in &mut local.x_m {
        let hand = row[last];
        row.iter_mut().for_each(|x| *x -= hand - 0.3);
    }
    let placed = local
        .placed_in_pool(&SwimSpeed::Constant { speed_m_s: 1.9 })
        .unwrap();
    for (a, b) in placed.x_m.iter().flatten().zip(global.x_m.iter().flatten()) {
        assert!((a - b).abs() < 1e-12);
    }
    // A measured speed that is constant places it the same way.
    let t: Vec<f64> = linspace(-0.1, 4.0, 1026);
    let measured = SwimSpeed::Measured {
        t_s: t.clone(),
        speed_m_s: vec![1.9; t.len()],
    };
    let placed2 = local.placed_in_pool(&measured).unwrap();
    for (a, b) in placed2
        .x_m
        .iter()
        .flatten()
        .zip(global.x_m.iter().flatten())
    {
        assert!((a - b).abs() < 1e-9);
    }
    let settings = LighthillSettings {
        speed: measured,
        ..Default::default()
    };
    let r = solve(&placed2, &kick.depth_m(), &kick.segments(), &settings).unwrap();
    let c = kick.solve(&LighthillSettings {
        speed: SwimSpeed::Constant { speed_m_s: 1.9 },
        ..Default::default()
    });
    assert!((r.work_out_j / c.work_out_j - 1.0).abs() < 1e-6);
    assert!(local.placed_in_pool(&SwimSpeed::BodyMean).is_err());
}

#[test]
fn zero_speed_leaves_forces_but_no_efficiency() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings {
        speed: SwimSpeed::Constant { speed_m_s: 0.0 },
        ..Default::default()
    });
    assert!(r.mean_thrust_n > 0.0);
    assert_eq!(r.work_out_j, 0.0);
    assert_eq!(r.froude_efficiency, None);
    assert_eq!(r.wake_fraction, None);
    assert_eq!(
        r.caveats,
        vec![Caveat::NoForwardSpeed {
            mean_speed_m_s: 0.0
        }]
    );
}

#[test]
fn degenerate_input_is_an_error_not_a_panic() {
    use LighthillError as E;
    let kick = Kick::t1();
    let good = kick.motion();
    let depth = kick.depth_m();
    let segs = kick.segments();
    let set = LighthillSettings::default();
    let run =
        |m: &BodyMotion, d: &[f64], s: &[Segment], st: &LighthillSettings| solve(m, d, s, st).err();

    let mut m = good.clone();
    m.z_m[5][3] = f64::NAN;
    assert_eq!(
        run(&m, &depth, &segs, &set),
        Some(E::NonFinitePoint { frame: 5, point: 3 })
    );
    let two = BodyMotion {
        t_s: good.t_s.clone(),
        a_m: vec![0.0, 1.0],
        x_m: good.x_m.iter().map(|r| r[..2].to_vec()).collect(),
        z_m: good.z_m.iter().map(|r| r[..2].to_vec()).collect(),
    };
    assert_eq!(run(&two, &depth[..2], &[], &set), Some(E::TooFewPoints(2)));
    let short = BodyMotion {
        t_s: good.t_s[..3].to_vec(),
        a_m: good.a_m.clone(),
        x_m: good.x_m[..3].to_vec(),
        z_m: good.z_m[..3].to_vec(),
    };
    assert_eq!(run(&short, &depth, &segs, &set), Some(E::TooFewFrames(3)));
    let mut m = good.clone();
    m.x_m.pop();
    assert!(matches!(
        run(&m, &depth, &segs, &set),
        Some(E::LengthMismatch { .. })
    ));
    let mut m = good.clone();
    m.z_m[2].pop();
    assert!(matches!(
        run(&m, &depth, &segs, &set),
        Some(E::FramePoints { frame: 2, .. })
    ));
    assert!(matches!(
        run(&good, &depth[1..], &segs, &set),
        Some(E::LengthMismatch {
            what: "depth_m",
            ..
        })
    ));
    let mut d = depth.clone();
    d[4] = -0.1;
    assert_eq!(
        run(&good, &d, &segs, &set),
        Some(E::InvalidDepth { point: 4 })
    );
    let mut m = good.clone();
    m.t_s[7] = m.t_s[6];
    assert_eq!(
        run(&m, &depth, &segs, &set),
        Some(E::NotIncreasing {
            what: "t_s",
            index: 7
        })
    );
    let mut m = good.clone();
    m.a_m.swap(1, 2);
    assert!(matches!(
        run(&m, &depth, &segs, &set),
        Some(E::NotIncreasing { what: "a_m", .. })
    ));
    // Two points on top of each other: no tangent.
    let mut m = good.clone();
    for (xr, zr) in m.x_m.iter_mut().zip(&mut m.z_m) {
        xr[10] = xr[9];
        zr[10] = zr[9];
    }
    assert!(matches!(
        run(&m, &depth, &segs, &set),
        Some(E::DegenerateStrip { strip: 9, .. })
    ));
    // A body standing on end has no swimming direction.
    let a = linspace(0.0, 2.0, 5);
    let t = linspace(0.0, 1.0, 6);
    let upright = sampled(&a, &t, |a, t| (t, a));
    assert_eq!(
        run(&upright, &[0.1; 5], &[], &set),
        Some(E::NoSwimDirection)
    );
    for bad in [
        LighthillSettings {
            rho_kg_m3: 0.0,
            ..Default::default()
        },
        LighthillSettings {
            resample_hz: f64::NAN,
            ..Default::default()
        },
        LighthillSettings {
            resample_hz: 1e12,
            ..Default::default()
        },
        LighthillSettings {
            speed: SwimSpeed::Constant {
                speed_m_s: f64::INFINITY,
            },
            ..Default::default()
        },
    ] {
        assert!(
            matches!(
                run(&good, &depth, &segs, &bad),
                Some(E::InvalidSetting { .. })
            ),
            "{bad:?}"
        );
    }
    let measured = LighthillSettings {
        speed: SwimSpeed::Measured {
            t_s: vec![0.0, 1.0, 2.0],
            speed_m_s: vec![1.0; 3],
        },
        ..Default::default()
    };
    assert!(matches!(
        run(&good, &depth, &segs, &measured),
        Some(E::SpeedSeriesTooShort { .. })
    ));
    let mismatch = LighthillSettings {
        speed: SwimSpeed::Measured {
            t_s: vec![0.0, 1.0, 2.0],
            speed_m_s: vec![1.0; 2],
        },
        ..Default::default()
    };
    assert!(matches!(
        run(&good, &depth, &segs, &mismatch),
        Some(E::LengthMismatch { .. })
    ));
    for bad in [
        vec![Segment::new("backwards", 5, 2)],
        vec![Segment::new("past the head", 20, 40)],
        vec![Segment::new("a", 0, 5), Segment::new("b", 4, 8)],
    ] {
        assert!(matches!(
            run(&good, &depth, &bad, &set),
            Some(E::InvalidSegment { .. })
        ));
    }
    // Errors read as plain sentences.
    assert_eq!(
        E::TooFewFrames(3).to_string(),
        "at least 4 frames are needed, got 3"
    );
}

#[test]
fn endpoint_weights_differentiate_cubics_exactly() {
    let w = endpoint_derivative_weights(&[0.0, 0.5, 1.0, 1.5]);
    let expected = [-11.0 / 3.0, 6.0, -3.0, 2.0 / 3.0];
    for (a, b) in w.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12);
    }
    let d = [0.2, 0.3, 0.45, 0.9];
    let w = endpoint_derivative_weights(&d);
    let f = |x: f64| 1.0 - 2.0 * x + 3.0 * x * x - 0.7 * x.powi(3);
    let df = |x: f64| -2.0 + 6.0 * x - 2.1 * x * x;
    let approx: f64 = w.iter().zip(d).map(|(c, x)| c * f(x)).sum();
    assert!((approx - df(0.2)).abs() < 1e-10);
}

/// Timing and headline numbers of a thesis-sized run (10 kicks at
/// 2.75 Hz, 50 fps video, 30 strips, 500 Hz grid):
/// `cargo test --release -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_of_a_ten_kick_run() {
    let kick = Kick::t1();
    let motion = kick.motion();
    let (depth, segments) = (kick.depth_m(), kick.segments());
    let settings = LighthillSettings::default();
    let mut result = None;
    let runs = 20;
    let start = std::time::Instant::now();
    for _ in 0..runs {
        result = Some(solve(&motion, &depth, &segments, &settings).unwrap());
    }
    let per_run = start.elapsed().as_secs_f64() / runs as f64;
    let r = result.unwrap();
    println!(
        "{} frames x {} points -> {} samples x {} strips: {:.2} ms per solve",
        motion.frames(),
        motion.points(),
        r.t_s.len(),
        r.strip_a_m.len(),
        1e3 * per_run
    );
    println!(
        "mean thrust {:.1} N, peak {:.1} N, peak |Q| {:.1} N, U {:.2} m/s, W_O {:.1} J, \
             wake {:.1} J, Froude efficiency {:.3}",
        r.mean_thrust_n,
        r.peak_thrust_n,
        r.peak_side_force_n,
        r.mean_speed_m_s,
        r.work_out_j,
        r.wake_energy_j,
        r.froude_efficiency.unwrap_or(f64::NAN)
    );
    for s in &r.segments {
        let peak_pos = s.positive_force_n.iter().copied().fold(0.0, f64::max);
        println!(
            "  {:6} share of thrust {:+7.2} %, mean {:+8.2} N, peak positive normal force {:7.1} N",
            s.name,
            100.0 * s.thrust_share.unwrap_or(f64::NAN),
            s.mean_thrust_n,
            peak_pos
        );
    }
    let mut frac_stretch = 0.0_f64;
    for row in motion.x_m.iter().zip(&motion.z_m) {
        for j in 0..motion.points() - 1 {
            let len = (row.0[j + 1] - row.0[j]).hypot(row.1[j + 1] - row.1[j]);
            frac_stretch =
                frac_stretch.max((len / (motion.a_m[j + 1] - motion.a_m[j]) - 1.0).abs());
        }
    }
    let toe_amp = motion
        .z_m
        .iter()
        .map(|r| r[0])
        .fold(f64::NEG_INFINITY, f64::max)
        - motion
            .z_m
            .iter()
            .map(|r| r[0])
            .fold(f64::INFINITY, f64::min);
    println!("toe peak-to-peak {toe_amp:.2} m, largest strip stretch {frac_stretch:.1e}");
}

/// Power of a load series applied at moving points: the points'
/// velocity by central differences on the uniform grid (the splines'
/// kinematics, error O(dt²)); integrated by the trapezoid over the
/// interior samples, J.
fn work_at_points(t_s: &[f64], force: &[[f64; 2]], point: &[[f64; 2]]) -> f64 {
    let n = t_s.len();
    let p: Vec<f64> = (1..n - 1)
        .map(|k| {
            let h = t_s[k + 1] - t_s[k - 1];
            let v = [
                (point[k + 1][0] - point[k - 1][0]) / h,
                (point[k + 1][1] - point[k - 1][1]) / h,
            ];
            force[k][0] * v[0] + force[k][1] * v[1]
        })
        .collect();
    let dt = t_s[1] - t_s[0];
    p.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dt).sum()
}

/// The applied load set (strip forces with their convective part and
/// the trailing-edge term) adds up to eq. 4.10's (T, Q) at every sample,
/// whichever way the body swims (only rounding may differ).
#[test]
fn applied_loads_add_up_to_thrust_and_side_force() {
    let kick = Kick::t1();
    let motion = kick.motion();
    let mut mirrored = motion.clone();
    for row in &mut mirrored.x_m {
        row.iter_mut().for_each(|x| *x = -*x);
    }
    for m in [motion, mirrored] {
        let r = solve(
            &m,
            &kick.depth_m(),
            &kick.segments(),
            &LighthillSettings::default(),
        )
        .unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..r.t_s.len() {
            let (mut fx, mut fz) = (r.trailing_edge_force_n[k][0], r.trailing_edge_force_n[k][1]);
            for s in &r.strip_force_n {
                fx += s[k][0];
                fz += s[k][1];
            }
            worst = worst
                .max((fx - r.swim_direction * r.thrust_n[k]).abs())
                .max((fz - r.side_force_n[k]).abs());
        }
        assert!(worst < 1e-9 * r.peak_thrust_n, "{worst} N");
        // The loads sit on the body: toe point and strip centres.
        let last = m.frames() - 1;
        let toe = [m.x_m[last][0], m.z_m[last][0]];
        let at = r.toe_point_m[r.t_s.len() - 1];
        assert!((toe[0] - at[0]).abs() < 1e-9 && (toe[1] - at[1]).abs() < 1e-9);
    }
}

/// Lighthill's energy balance for the applied loads: their power on the
/// body is `−d/dt Σ ½ m w² Δa − ½ m w² u|_{a=0}` (docs), so over whole
/// cycles the reactive loads take the wake energy out of the body and no
/// more; the drag takes `∫ D U`, which is `W_O` at constant speed. The
/// normal strip forces alone do no net work (an exact time derivative),
/// the defect of the earlier load set. Tolerance 3 %: the discrete body
/// (straight strips with kinks at the joints, point-wise convective
/// fluxes) satisfies the continuous identity only to O(Δa); the
/// finite-difference velocities add O(dt²).
#[test]
fn reactive_loads_take_out_the_wake_energy_over_whole_cycles() {
    let kick = Kick::t1();
    let r = kick.solve(&LighthillSettings::default());
    let mut reactive = work_at_points(&r.t_s, &r.trailing_edge_force_n, &r.toe_point_m);
    let mut normal_only = 0.0;
    let mut drag = 0.0;
    let d = r.drag.as_ref().unwrap();
    let a_m = kick.a_m();
    let poses: Vec<(Vec<f64>, Vec<f64>)> = r.t_s.iter().map(|&t| kick.pose(&a_m, t)).collect();
    for (i, (f, p)) in r.strip_force_n.iter().zip(&r.strip_centre_m).enumerate() {
        reactive += work_at_points(&r.t_s, f, p);
        // The normal strip force along the strip's normal (the
        // analytic pose's; the splines' differs by far less than 1 %).
        let fn_vec: Vec<[f64; 2]> = poses
            .iter()
            .enumerate()
            .map(|(k, (x, z))| {
                let (dx, dz) = (x[i + 1] - x[i], z[i + 1] - z[i]);
                let l = dx.hypot(dz);
                let f = r.strip_normal_force_n[i][k];
                [-f * dz / l, f * dx / l]
            })
            .collect();
        normal_only += work_at_points(&r.t_s, &fn_vec, p);
        let fd: Vec<[f64; 2]> = d
            .drag_n
            .iter()
            .map(|v| {
                [
                    v * d.strip_share[i] * d.direction[0],
                    v * d.strip_share[i] * d.direction[1],
                ]
            })
            .collect();
        drag += work_at_points(&r.t_s, &fd, p);
    }
    let wake = r.wake_energy_j;
    println!(
        "reactive load work {reactive:.2} J vs −wake energy {:.2} J ({:+.2} %); normal forces alone {normal_only:.2} J; drag work {drag:.2} J vs −W_O {:.2} J; mean drag {:.2} N = mean thrust {:.2} N",
        -wake,
        (reactive / -wake - 1.0) * 100.0,
        -r.work_out_j,
        d.mean_drag_n,
        r.mean_thrust_n
    );
    assert!((reactive / -wake - 1.0).abs() < 0.03);
    assert!(normal_only.abs() < 0.02 * wake);
    assert!((drag / -r.work_out_j - 1.0).abs() < 0.01);
    assert!((d.mean_drag_n / r.mean_thrust_n - 1.0).abs() < 1e-12);
}

/// Issue 11, point 6: at 50 fps the momentum term's mean is exactly
/// −ΔG / duration. On large-amplitude kicks (toe amplitude 0.15–0.3 m)
/// the reported mean at the default 500 Hz grid matches the trapezoid
/// mean of the same equation on a 40 kHz grid within 0.1 % (the fine
/// grid's own quadrature error is far below that), and so does the
/// useful work.
#[test]
fn mean_thrust_has_no_quadrature_bias_on_large_amplitude_waves() {
    for (swing, jitter) in [
        (0.45, false),
        (0.6, false),
        (0.8, false),
        (0.6, true),
        (0.8, true),
    ] {
        let kick = Kick {
            swing,
            kicks: 4,
            ..Kick::t1()
        };
        // Jittered frame times (±30 % of a frame, as webcams stamp them)
        // put the spline's knots between grid samples.
        let mut times = kick.times();
        if jitter {
            let dt = times[1] - times[0];
            let n = times.len();
            for (i, t) in times.iter_mut().enumerate().take(n - 1).skip(1) {
                *t += 0.3 * dt * (((i * 7919) % 13) as f64 / 6.0 - 1.0);
            }
        }
        let motion = kick.motion_at(&times);
        let run = |resample_hz: f64| {
            let set = LighthillSettings {
                resample_hz,
                ..Default::default()
            };
            solve(&motion, &kick.depth_m(), &kick.segments(), &set).unwrap()
        };
        let (r, fine) = (run(500.0), run(40_000.0));
        let toe: Vec<f64> = kick.motion().z_m.iter().map(|z| z[0]).collect();
        let amp = (toe.iter().cloned().fold(f64::MIN, f64::max)
            - toe.iter().cloned().fold(f64::MAX, f64::min))
            / 2.0;
        let fine_mean = mean_uniform(&fine.thrust_n);
        let fine_work =
            mean_uniform(&fine.useful_power_w) * (fine.t_s[fine.t_s.len() - 1] - fine.t_s[0]);
        let coarse_trapezoid = mean_uniform(&r.thrust_n);
        println!(
            "toe amplitude {amp:.3} m, jitter {jitter}: exact mean {:.4} N, 40 kHz trapezoid {fine_mean:.4} N ({:+.4} %), 500 Hz trapezoid {:+.4} %; W_O {:+.4} %",
            r.mean_thrust_n,
            (r.mean_thrust_n / fine_mean - 1.0) * 100.0,
            (coarse_trapezoid / fine_mean - 1.0) * 100.0,
            (r.work_out_j / fine_work - 1.0) * 100.0,
        );
        assert!((0.14..0.31).contains(&amp), "{amp}");
        assert!((r.mean_thrust_n / fine_mean - 1.0).abs() < 1e-3);
        assert!((r.work_out_j / fine_work - 1.0).abs() < 1e-3);
    }
}
