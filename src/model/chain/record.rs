//! The chain's output read for people: thrust shares and the short human
//! summary (the `results.json` record is built in `crate::run::results`).

use super::SolveOutput;

impl SolveOutput {
    /// Share of the mean thrust of the named segment.
    pub fn thrust_share(&self, segment: &str) -> Option<f64> {
        self.lighthill
            .segments
            .iter()
            .find(|s| s.name == segment)
            .and_then(|s| s.thrust_share)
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
            crate::model::quality::Verdict::Valid => "\nverdict: valid".to_string(),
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
