//! The chain's output read as figures: the `results.json` record and the
//! short human summary.

use super::SolveOutput;
use crate::model::results::Results;

impl SolveOutput {
    /// Share of the mean thrust of the named segment.
    pub fn thrust_share(&self, segment: &str) -> Option<f64> {
        self.lighthill
            .segments
            .iter()
            .find(|s| s.name == segment)
            .and_then(|s| s.thrust_share)
    }

    /// The `results.json` record (keys as in `design.md`, SI units in the
    /// names), with its quality checks.
    pub fn results(&self) -> Results {
        use crate::model::results::{KickRow, SegmentRow};
        let r = &self.lighthill;
        let fin = |x: f64| x.is_finite().then_some(x);
        let kicks: Vec<KickRow> = self
            .kicks
            .iter()
            .enumerate()
            .map(|(i, k)| {
                let (kw, ka) = self.kick_muscles.get(i).copied().unwrap_or((None, None));
                KickRow {
                    index: k.kick.index,
                    start_s: k.kick.start_s,
                    end_s: k.kick.end_s,
                    duration_s: k.kick.end_s - k.kick.start_s,
                    frequency_hz: fin(k.kick.frequency_hz),
                    amplitude_m: fin(k.kick.amplitude_m),
                    mean_velocity_m_s: k.mean_velocity_m_s,
                    strouhal: k.strouhal,
                    mean_thrust_n: k.mean_thrust_n,
                    peak_thrust_n: k.peak_thrust_n,
                    work_out_j: k.work_out_j,
                    positive_thrust_peaks: k.positive_thrust_peaks,
                    largest_peak_in_knee_extension: k.largest_peak_in_knee_extension,
                    knee_extension_impulse_share: k.knee_extension_impulse_share,
                    muscle_work_j: kw,
                    mean_max_activity: ka,
                }
            })
            .collect();
        let peaks: Vec<f64> = self.kicks.iter().filter_map(|k| k.peak_thrust_n).collect();
        let peak_stats = crate::analysis::stats::mean_sd(peaks.iter().copied());
        let l = &self.lengths;
        let m = self.muscles.as_ref();
        let rms = |xs: &mut dyn Iterator<Item = f64>| -> Option<f64> {
            let (mut s, mut n) = (0.0, 0usize);
            for x in xs {
                s += x * x;
                n += 1;
            }
            (n > 0).then(|| (s / n as f64).sqrt())
        };
        let mut out = Results {
            valid: self.quality.verdict == crate::model::results::Verdict::Valid,
            quality: self.quality.clone(),
            notes: self.notes.clone(),
            kinematics_source: self.source.clone(),
            height_m: fin(self.height_m),
            mass_kg: self.mass_kg,
            px_per_m: self.px_per_m,
            frames: self.points.frames(),
            frames_solved: [self.frames_solved.start, self.frames_solved.end],
            solved_from_s: self.points.t_s.get(self.frames_solved.start).copied(),
            solved_to_s: self
                .frames_solved
                .end
                .checked_sub(1)
                .and_then(|i| self.points.t_s.get(i).copied()),
            mean_velocity_m_s: self.mean_velocity_m_s,
            mean_thrust_n: fin(r.mean_thrust_n),
            sd_thrust_n: crate::analysis::stats::mean_sd(r.thrust_n.iter().copied()).map(|m| m.sd),
            peak_thrust_n: fin(r.peak_thrust_n),
            mean_kick_peak_thrust_n: peak_stats.map(|m| m.mean),
            sd_kick_peak_thrust_n: peak_stats.map(|m| m.sd),
            mean_side_force_n: fin(r.mean_side_force_n),
            peak_side_force_n: fin(r.peak_side_force_n),
            work_out_j: fin(r.work_out_j),
            wake_energy_j: fin(r.wake_energy_j),
            froude_efficiency: r.froude_efficiency,
            strouhal: self.strouhal,
            kick_frequency_hz: self.kick_frequency_hz,
            kick_amplitude_m: self.kick_amplitude_m,
            kick_count: self.kicks.len(),
            kicks_excluded: self.kicks_excluded.clone(),
            foot_thrust_share: self.thrust_share("foot"),
            segments: r
                .segments
                .iter()
                .map(|s| SegmentRow {
                    name: s.name.clone(),
                    mean_thrust_n: fin(s.mean_thrust_n),
                    thrust_share: s.thrust_share,
                })
                .collect(),
            segment_lengths_m: [
                ("foot", l.foot_m),
                ("shank", l.shank_m),
                ("thigh", l.thigh_m),
                ("trunk", l.trunk_m),
                ("upper_arm", l.upper_arm_m),
                ("forearm", l.forearm_m),
                ("hand", l.hand_m),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
            kicks,
            muscle_work_j: m.map(|m| m.muscle_work_j),
            muscle_work_positive_j: m.map(|m| m.muscle_work_positive_j),
            muscle_work_negative_j: m.map(|m| m.muscle_work_negative_j),
            propulsive_efficiency: self.propulsive_efficiency,
            mean_max_activity: m.map(|m| m.mean_max_activity),
            activity_above_one_share: m.map(|m| {
                m.max_activity.iter().filter(|&&a| a > 1.0).count() as f64
                    / m.max_activity.len().max(1) as f64
            }),
            legs_to_trunk_activity: m.and_then(|m| m.legs_to_trunk_activity),
            muscle_group_mean_activity: m.map(|m| m.group_mean_activity.clone()),
            muscle_infeasible_samples: m.map(|m| m.infeasible.len()),
            muscle_samples: m.map(|m| m.t_s.len()),
            muscle_max_unmet_moment_nm: m
                .map(|m| m.infeasible.iter().map(|x| x.1).fold(0.0, f64::max)),
            muscle_max_balance_error_nm: m.map(|m| m.max_balance_error_nm),
            root_residual_rms_n: m.and_then(|m| {
                rms(&mut m
                    .residual_force_n
                    .iter()
                    .map(|f| (f[0] * f[0] + f[1] * f[1]).sqrt()))
            }),
            root_residual_moment_rms_nm: m
                .and_then(|m| rms(&mut m.residual_moment_nm.iter().copied())),
            cost_of_transport_j_per_m: self.cost_of_transport_j_per_m,
            energy: m.map(|m| m.energy.clone()),
            residual_reduction: m.and_then(|m| m.residual_reduction.clone()),
            timings_s: self.timings.iter().cloned().collect(),
            solve_seconds: fin(self.solve_seconds),
            ..Default::default()
        };
        for (k, x) in &self.extra {
            out.extra.insert(k.clone(), x.clone());
        }
        for x in [
            &mut out.mean_velocity_m_s,
            &mut out.froude_efficiency,
            &mut out.strouhal,
            &mut out.kick_frequency_hz,
            &mut out.kick_amplitude_m,
            &mut out.propulsive_efficiency,
            &mut out.cost_of_transport_j_per_m,
            &mut out.mean_max_activity,
            &mut out.muscle_work_j,
        ] {
            *x = x.filter(|v| v.is_finite());
        }
        out
    }
}

/// A short human summary.
pub fn summary(out: &SolveOutput) -> String {
    let f = |v: Option<f64>, d: usize| v.map_or("—".into(), |x| format!("{x:.d$}"));
    let r = &out.lighthill;
    let mut s = format!(
        "{} frames ({} solved, {} kicks): kick frequency {} Hz, amplitude {} m, V {} m/s, St {}\n\
         thrust mean {:.1} N, peak {:.1} N; side force mean {:.1} N; W_O {:.1} J; foot share {}\n\
         solve {:.1} ms{}",
        out.points.frames(),
        out.frames_solved.len(),
        out.kicks.len(),
        f(out.kick_frequency_hz, 3),
        f(out.kick_amplitude_m, 3),
        f(out.mean_velocity_m_s, 3),
        f(out.strouhal, 3),
        r.mean_thrust_n,
        r.peak_thrust_n,
        r.mean_side_force_n,
        r.work_out_j,
        out.thrust_share("foot")
            .map_or("—".into(), |x| format!("{:.1} %", 100.0 * x)),
        out.solve_seconds * 1e3,
        match out.quality.verdict {
            crate::model::results::Verdict::Valid => "\nverdict: valid".to_string(),
            v => format!(
                "\nverdict: {} — {}",
                v.as_str().to_uppercase(),
                out.quality.reasons.join("; ")
            ),
        }
    );
    for k in &out.kicks_excluded {
        s.push_str(&format!(
            "\n  kick excluded ({:.2}–{:.2} s): {}",
            k.start_s, k.end_s, k.reason
        ));
    }
    for n in &out.notes {
        s.push_str("\n  note: ");
        s.push_str(n);
    }
    s
}
