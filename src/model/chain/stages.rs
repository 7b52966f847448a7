//! The chain's stages in order: points (gaps, stretches, metres:
//! `points.rs`), angles and lengths, kicks, smoothing, rebuilt points,
//! Lighthill, kick statistics, muscles (`muscles.rs`).

use super::muscles::{CHAIN, run_muscles};
use super::points::{FilledPoints, check_input, points_in_metres};
use super::{KickResult, Smoothing, SolveError, SolveInput, SolveOutput, VelocityInput};
use crate::body::points::PointSeries;
use crate::body::{Joint, Landmark, Pose};
use crate::model::body::SEGMENTS;
use crate::model::kinematics::{
    AngleFilter, JointSeries, Kick, detect_kicks, kick_amplitude_m, kick_frequency_hz,
    mean_lengths, rebuild_points, strouhal,
};
use crate::model::lighthill::{self, BodyMotion, Caveat, LighthillResult, LighthillSettings};
use std::time::Instant;

struct Stopwatch {
    start: Instant,
    last: Instant,
    laps: Vec<(String, f64)>,
}

impl Stopwatch {
    fn new() -> Self {
        let now = Instant::now();
        Self {
            start: now,
            last: now,
            laps: Vec::new(),
        }
    }
    fn lap(&mut self, name: &str) {
        let now = Instant::now();
        self.laps
            .push((name.into(), (now - self.last).as_secs_f64()));
        self.last = now;
    }
}

/// The kick cycles of a filled series, from the toe tip's height.
pub(super) fn toe_kicks(points: &PointSeries) -> Vec<Kick> {
    let toe_z: Vec<f64> = points
        .points
        .iter()
        .map(|p| p[Landmark::ToeTip.index()][1])
        .collect();
    detect_kicks(&points.t_s, &toe_z)
}

/// Runs the chain. Errors are for input that cannot be solved at all; a
/// result that can be computed but means little (fewer than two kicks, no
/// forward speed) comes back with `valid: false` and notes saying why.
pub fn solve_chain(input: &SolveInput) -> Result<SolveOutput, SolveError> {
    let mut sw = Stopwatch::new();
    let mut notes = input.notes.clone();
    let st = &input.settings;
    check_input(input)?;
    let FilledPoints {
        points,
        gaps,
        kicks_excluded,
        px_per_m,
    } = points_in_metres(input, &mut notes)?;
    let nf = points.frames();
    for (name, n) in &gaps.filled {
        notes.push(format!("{name}: {n} missing points interpolated"));
    }
    if gaps.pelvis_from_trunk {
        notes.push("no pelvis points: the pelvis was taken parallel to the trunk".into());
    }
    sw.lap("points");

    // 2. Angles and lengths.
    let angles_raw = JointSeries::from_points(&points)?;
    let lengths = mean_lengths(&points)?;
    sw.lap("angles");

    // 3. Kicks from the toe tip's height.
    let kicks = toe_kicks(&points);
    let f = kick_frequency_hz(&kicks);
    let amp = kick_amplitude_m(&kicks);
    if kicks.len() < 2 {
        notes.push(format!(
            "only {} whole kick(s) found: kick frequency, amplitude and per-kick statistics need at least two",
            kicks.len()
        ));
    }
    sw.lap("kicks");

    // 4. Smoothing of angles and the hip path.
    let filter = match st.smoothing {
        Smoothing::None => AngleFilter::None,
        Smoothing::Butterworth { cutoff_hz } => AngleFilter::Butterworth { cutoff_hz },
        Smoothing::KickButterworth { cutoff_per_kick }
        | Smoothing::KickButterworth4 { cutoff_per_kick } => match f {
            Some(frequency_hz) => {
                let cutoff_hz = cutoff_per_kick * frequency_hz;
                if matches!(st.smoothing, Smoothing::KickButterworth4 { .. }) {
                    AngleFilter::Butterworth4 { cutoff_hz }
                } else {
                    AngleFilter::Butterworth { cutoff_hz }
                }
            }
            None => {
                notes.push("no kick frequency for a kick-relative cutoff: 6 Hz Butterworth".into());
                AngleFilter::Butterworth { cutoff_hz: 6.0 }
            }
        },
        Smoothing::Fourier { harmonics } => match f {
            Some(frequency_hz) => AngleFilter::Fourier {
                harmonics,
                frequency_hz,
            },
            None => {
                notes.push("no kick frequency for the Fourier fit: angles left unfiltered".into());
                AngleFilter::None
            }
        },
    };
    let angles = angles_raw.filtered(&filter)?;
    let hip_x: Vec<f64> = points
        .points
        .iter()
        .map(|p| p[Landmark::Hip.index()][0])
        .collect();
    let hip_z: Vec<f64> = points
        .points
        .iter()
        .map(|p| p[Landmark::Hip.index()][1])
        .collect();
    let (hx, hz) = (
        filter.apply(&points.t_s, &hip_x)?,
        filter.apply(&points.t_s, &hip_z)?,
    );
    sw.lap("filter");

    // 5. Points rebuilt from the mean lengths and the angles.
    let rebuilt: Vec<[[f64; 2]; 10]> = (0..nf)
        .map(|i| rebuild_points([hx[i], hz[i]], &angles.angles[i], &lengths))
        .collect();
    sw.lap("rebuild");

    // 6. Lighthill over whole kicks.
    let frames_solved = if st.whole_kicks && kicks.len() >= 2 {
        kicks[0].start_frame..kicks[kicks.len() - 1].end_frame + 1
    } else {
        if st.whole_kicks && kicks.len() < 2 {
            notes.push("not trimmed to whole kicks: means include part cycles".into());
        }
        0..nf
    };
    let body = input.body.strip_body(&lengths, input.height_m);
    let t_s: Vec<f64> = points.t_s[frames_solved.clone()].to_vec();
    let x_m: Vec<Vec<f64>> = frames_solved
        .clone()
        .map(|k| CHAIN.iter().map(|l| rebuilt[k][l.index()][0]).collect())
        .collect();
    let z_m: Vec<Vec<f64>> = frames_solved
        .clone()
        .map(|k| CHAIN.iter().map(|l| rebuilt[k][l.index()][1]).collect())
        .collect();
    let coarse = BodyMotion {
        t_s,
        a_m: body.joint_a_m.to_vec(),
        x_m,
        z_m,
    };
    let speed = input.velocity.to_speed();
    // The tow line is belted at the waist: the hip moves with its speed.
    let hip = CHAIN.iter().position(|l| *l == Landmark::Hip).unwrap_or(3);
    let placed = coarse.placed_in_pool_at(&speed, hip)?;
    let (motion, depth) = placed.restrip(&body.depth_m_at_joints(&body.joint_a_m), &body.a_m)?;
    // The depth on the strip points comes from the profile itself, not from
    // interpolating the joints' depths.
    let _ = depth;
    let settings = LighthillSettings {
        rho_kg_m3: st.rho_kg_m3,
        resample_hz: st.resample_hz,
        speed: speed.clone(),
        ..Default::default()
    };
    let result =
        lighthill::elongated_body_forces(&motion, &body.depth_m, &body.segments, &settings)?;
    for c in &result.caveats {
        notes.push(match c {
            Caveat::NoForwardSpeed { mean_speed_m_s } => format!(
                "mean speed {mean_speed_m_s:.3} m/s is not forward: efficiency and Strouhal number undefined"
            ),
            Caveat::NoEnergyInput => "no energy input: efficiency undefined".into(),
            Caveat::NoNetThrust { mean_thrust_n } => format!(
                "mean thrust {mean_thrust_n:.2} N is not positive: thrust shares undefined"
            ),
        });
    }
    sw.lap("lighthill");

    // 7. Kick statistics.
    let (t_a, t_b) = (
        points.t_s[frames_solved.start],
        points.t_s[frames_solved.end - 1],
    );
    let mean_v = if kicks.len() >= 2 {
        input
            .velocity
            .mean_over(kicks[0].start_s, kicks[kicks.len() - 1].end_s)
    } else {
        input.velocity.mean_over(t_a, t_b)
    };
    let st_all = match (amp, f, mean_v) {
        (Some(a), Some(f), Some(v)) => strouhal(a, f, v),
        _ => None,
    };
    let knee: Vec<f64> = angles.series(Joint::Knee);
    let kick_rows: Vec<KickResult> = kicks
        .iter()
        .map(|k| kick_result(k, &input.velocity, &result, &points.t_s, &knee))
        .collect();
    sw.lap("kick statistics");

    if st_all.is_none() && kicks.len() >= 2 {
        notes.push("Strouhal number undefined (no forward speed)".into());
    }
    // 8. Muscles.
    let muscles = if !st.muscles {
        notes.push(
            "musculoskeletal step not run (settings): muscle work and efficiency are null".into(),
        );
        None
    } else if input.mass_kg.is_none() {
        notes.push("no body mass given: muscle work and efficiency are null".into());
        None
    } else {
        let relight = |p: &[Pose]| -> Result<LighthillResult, String> {
            let moved = BodyMotion {
                t_s: placed.t_s.clone(),
                a_m: placed.a_m.clone(),
                x_m: p
                    .iter()
                    .map(|q| CHAIN.iter().map(|l| q.points[l.index()][0]).collect())
                    .collect(),
                z_m: p
                    .iter()
                    .map(|q| CHAIN.iter().map(|l| q.points[l.index()][1]).collect())
                    .collect(),
            };
            let (m, _) = moved
                .restrip(&body.depth_m_at_joints(&body.joint_a_m), &body.a_m)
                .map_err(|e| e.to_string())?;
            lighthill::elongated_body_forces(&m, &body.depth_m, &body.segments, &settings)
                .map_err(|e| e.to_string())
        };
        match run_muscles(
            input,
            &lengths,
            &rebuilt,
            &points.t_s,
            frames_solved.clone(),
            &placed,
            &result,
            &relight,
        ) {
            Ok(m) => {
                if !m.infeasible.is_empty() {
                    notes.push(format!(
                        "{} of {} samples the muscles could not balance (largest unmet moment {:.1} N·m)",
                        m.infeasible.len(),
                        m.t_s.len(),
                        m.infeasible.iter().map(|x| x.1).fold(0.0, f64::max)
                    ));
                }
                Some(m)
            }
            Err(e) => {
                notes.push(format!("musculoskeletal step failed: {e}"));
                None
            }
        }
    };
    sw.lap("muscles");
    // The muscle step's own stages, for the per-stage figures.
    if let Some(m) = &muscles {
        for (k, v) in &m.timings_s {
            sw.laps.push((format!("muscles: {k}"), *v));
        }
    }
    let propulsive_efficiency = muscles
        .as_ref()
        .filter(|m| m.muscle_work_j > 0.0)
        .map(|m| result.work_out_j / m.muscle_work_j);
    let cost_of_transport_j_per_m = match (&muscles, mean_v) {
        (Some(m), Some(v)) if v > 0.0 => Some(m.muscle_work_j / (v * (t_b - t_a))),
        _ => None,
    };
    let kick_muscles: Vec<(Option<f64>, Option<f64>)> = kicks
        .iter()
        .map(|k| match &muscles {
            Some(m) => {
                let idx: Vec<usize> = (0..m.t_s.len())
                    .filter(|&i| m.t_s[i] >= k.start_s && m.t_s[i] <= k.end_s)
                    .collect();
                if idx.len() < 2 {
                    return (None, None);
                }
                let dt = m.t_s[1] - m.t_s[0];
                let w: f64 = idx
                    .windows(2)
                    .map(|w| 0.5 * (m.muscle_power_w[w[0]] + m.muscle_power_w[w[1]]) * dt)
                    .sum();
                let a = idx.iter().map(|&i| m.max_activity[i]).sum::<f64>() / idx.len() as f64;
                (Some(w), Some(a))
            }
            None => (None, None),
        })
        .collect();
    let solve_seconds = (Instant::now() - sw.start).as_secs_f64();
    let mut out = SolveOutput {
        quality: Default::default(),
        kicks_excluded,
        input_span_s: [
            input.kinematics.t_s[0],
            input.kinematics.t_s[input.kinematics.frames() - 1],
        ],
        notes,
        source: input.source.clone(),
        height_m: input.height_m,
        mass_kg: input.mass_kg,
        px_per_m,
        gaps,
        points,
        angles_raw,
        angles,
        lengths,
        rebuilt,
        kicks: kick_rows,
        kick_frequency_hz: f,
        kick_amplitude_m: amp,
        mean_velocity_m_s: mean_v,
        strouhal: st_all,
        frames_solved,
        lighthill: result,
        segment_names: SEGMENTS.iter().map(|s| s.to_string()).collect(),
        timings: sw.laps,
        solve_seconds,
        extra: input.extra.clone(),
        muscles,
        propulsive_efficiency,
        cost_of_transport_j_per_m,
        kick_muscles,
    };
    out.quality = crate::model::quality::assess(&out);
    Ok(out)
}

impl crate::model::body::StripBody {
    /// Depth at the given `a` positions (the profile is already on `a_m`;
    /// this interpolates it, for restriping).
    fn depth_m_at_joints(&self, a: &[f64]) -> Vec<f64> {
        a.iter()
            .map(|&x| {
                let j = self
                    .a_m
                    .partition_point(|&k| k <= x)
                    .saturating_sub(1)
                    .min(self.a_m.len() - 2);
                let r = ((x - self.a_m[j]) / (self.a_m[j + 1] - self.a_m[j])).clamp(0.0, 1.0);
                self.depth_m[j] + r * (self.depth_m[j + 1] - self.depth_m[j])
            })
            .collect()
    }
}

fn kick_result(
    k: &Kick,
    velocity: &VelocityInput,
    r: &LighthillResult,
    frame_t: &[f64],
    knee: &[f64],
) -> KickResult {
    let v = velocity.mean_over(k.start_s, k.end_s);
    let idx: Vec<usize> = (0..r.t_s.len())
        .filter(|&i| r.t_s[i] >= k.start_s && r.t_s[i] <= k.end_s)
        .collect();
    let mut out = KickResult {
        kick: k.clone(),
        mean_velocity_m_s: v,
        strouhal: v.and_then(|v| strouhal(k.amplitude_m, k.frequency_hz, v)),
        mean_thrust_n: None,
        peak_thrust_n: None,
        work_out_j: None,
        positive_thrust_peaks: 0,
        largest_peak_in_knee_extension: None,
        knee_extension_impulse_share: None,
    };
    if idx.len() < 3 {
        return out;
    }
    let dt = if r.t_s.len() > 1 {
        r.t_s[1] - r.t_s[0]
    } else {
        0.0
    };
    let thrust: Vec<f64> = idx.iter().map(|&i| r.thrust_n[i]).collect();
    out.mean_thrust_n = Some(thrust.iter().sum::<f64>() / thrust.len() as f64);
    let (imax, peak) =
        thrust
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |b, (i, x)| if x > b.1 { (i, x) } else { b },
            );
    out.peak_thrust_n = Some(peak);
    out.work_out_j = Some(idx.iter().map(|&i| r.useful_power_w[i] * dt).sum());
    if peak > 0.0 {
        let clipped: Vec<f64> = thrust.iter().map(|x| x.max(0.0)).collect();
        out.positive_thrust_peaks = crate::analysis::stats::peaks_and_troughs(&clipped, 0.1 * peak)
            .iter()
            .filter(|&&(i, is_peak)| is_peak && clipped[i] > 0.0)
            .count();
    }
    // Knee angular velocity at a time: the difference across the frame
    // interval that holds it (ISB flexion positive, so extension is < 0).
    let knee_rate = |t: f64| -> Option<f64> {
        let n = frame_t.len();
        if n < 3 {
            return None;
        }
        let i = frame_t.partition_point(|&x| x <= t).clamp(1, n - 1);
        Some((knee[i] - knee[i - 1]) / (frame_t[i] - frame_t[i - 1]))
    };
    out.largest_peak_in_knee_extension = knee_rate(r.t_s[idx[imax]]).map(|w| w < 0.0);
    let (mut ext, mut all) = (0.0, 0.0);
    for &i in &idx {
        let p = r.thrust_n[i].max(0.0);
        all += p;
        if knee_rate(r.t_s[i]).is_some_and(|w| w < 0.0) {
            ext += p;
        }
    }
    out.knee_extension_impulse_share = (all > 0.0).then(|| ext / all);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::Landmark;

    /// Figures only: `cargo test --lib t1_thrust_figures -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn t1_thrust_figures() {
        for sm in [
            Smoothing::None,
            Smoothing::Butterworth { cutoff_hz: 6.0 },
            Smoothing::Fourier { harmonics: 5 },
        ] {
            let mut input = crate::bench::synthetic_solve_input(10);
            input.settings.smoothing = sm;
            let o = solve_chain(&input).unwrap();
            let r = &o.lighthill;
            println!(
                "{sm:?}: mean {:.1} N peak {:.1} N tail mean {:.1} W_O {:.1} foot {:?} St {:?}",
                r.mean_thrust_n,
                r.peak_thrust_n,
                r.tail_thrust_n.iter().sum::<f64>() / r.tail_thrust_n.len() as f64,
                r.work_out_j,
                o.thrust_share("foot"),
                o.strouhal
            );
        }
        let sw = crate::sim::swimmer::VirtualSwimmer::new(
            crate::sim::swimmer::SwimmerParams::preset(crate::sim::swimmer::Technique::T1, 1),
        );
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        let mut vmax: f64 = 0.0;
        for i in 0..1000 {
            let t = i as f64 * 0.001;
            let z = sw.pose(t).get(Landmark::Hip)[1];
            lo = lo.min(z);
            hi = hi.max(z);
            let a = sw.pose(t).get(Landmark::ToeTip);
            let b = sw.pose(t + 1e-4).get(Landmark::ToeTip);
            vmax = vmax.max(((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() / 1e-4);
        }
        println!("hip z p2p {:.3} m, toe speed max {:.2} m/s", hi - lo, vmax);
    }
}
