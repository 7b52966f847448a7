//! `poolside bench validity`: the acceptance table of issue 11. Each case
//! is recorded by `poolside record --simulate` (the real readers, the
//! synthetic camera in real time, so a busy machine drops frames of its
//! own) and solved by `poolside solve`, both run as a user would, as
//! subprocesses of this executable; then its verdict and its kick frequency
//! and Strouhal number are set against the virtual swimmer's truth.

use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Kick frequency tolerance (issue 11's acceptance), relative.
pub const F_TOLERANCE: f64 = 0.01;
/// Strouhal number tolerance, relative.
pub const ST_TOLERANCE: f64 = 0.03;

/// One recording to make.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    pub seed: u64,
    pub blur: bool,
    /// Injected drops: (share of frames, longest run), if any.
    pub drops: Option<(f64, u32)>,
    pub duration_s: f64,
}

/// What came of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    pub case: Case,
    /// Frames the camera dropped (injected and the machine's own), from
    /// run.json.
    pub frames_dropped: Option<u64>,
    pub frames_recorded: Option<u64>,
    /// Longest run of consecutive frames the camera did not deliver.
    pub longest_camera_gap: Option<u64>,
    /// The overall verdict of results.json (every figure, muscles too);
    /// `refused` when the solver gave no result.
    pub verdict: String,
    /// The verdict of the hydrodynamic figures alone (`thrust_verdict`).
    pub thrust_verdict: String,
    pub kick_frequency_hz: Option<f64>,
    pub kick_frequency_error: Option<f64>,
    pub strouhal: Option<f64>,
    pub strouhal_truth: Option<f64>,
    pub strouhal_error: Option<f64>,
    /// Why it is not valid (empty when valid).
    pub reason: String,
}

impl CaseResult {
    pub fn valid(&self) -> bool {
        self.verdict == "valid"
    }

    /// Its kick frequency and St are shown as valid (they are decided by
    /// the hydrodynamic checks).
    pub fn thrust_valid(&self) -> bool {
        self.thrust_verdict == "valid"
    }

    pub fn within_tolerance(&self) -> bool {
        self.kick_frequency_error
            .is_some_and(|e| e.abs() <= F_TOLERANCE)
            && self.strouhal_error.is_some_and(|e| e.abs() <= ST_TOLERANCE)
    }
}

fn run_exe(exe: &Path, args: &[String]) -> Result<String, String> {
    let out = Command::new(exe)
        .args(args)
        .output()
        .map_err(|e| format!("could not run {}: {e}", exe.display()))?;
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    if out.status.success() {
        Ok(stdout)
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("")
            .trim()
            .to_string();
        Err(if last.is_empty() {
            format!("exit {}", out.status)
        } else {
            last
        })
    }
}

/// Records and solves one case in a new run under `session`.
pub fn run_case(exe: &Path, session: &Path, case: &Case) -> Result<CaseResult, String> {
    let mut args: Vec<String> = [
        "record",
        "--simulate",
        "--technique",
        "t1",
        "--athlete",
        "V",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend([
        "--duration".into(),
        format!("{}", case.duration_s),
        "--seed".into(),
        case.seed.to_string(),
        "--session".into(),
        session.display().to_string(),
    ]);
    if case.blur {
        args.push("--blur".into());
    }
    if let Some((rate, run)) = case.drops {
        args.extend([
            "--frame-drop-rate".into(),
            format!("{rate}"),
            "--frame-drop-max-run".into(),
            run.to_string(),
        ]);
    }
    let out = run_exe(exe, &args).map_err(|e| format!("record failed: {e}"))?;
    let run_dir = PathBuf::from(
        out.lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .ok_or("record printed no run folder")?
            .trim(),
    );
    let meta: Value = std::fs::read_to_string(run_dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let frames_dropped = meta["video"]["dropped"].as_u64();
    let frames_recorded = meta["video"]["frames"].as_u64();
    let longest_camera_gap = std::fs::read_to_string(run_dir.join("video_frames.csv"))
        .ok()
        .map(|t| {
            let idx: Vec<u64> = t
                .lines()
                .skip(1)
                .filter_map(|l| l.split(',').nth(1)?.trim().parse().ok())
                .collect();
            idx.windows(2)
                .map(|w| w[1].saturating_sub(w[0] + 1))
                .max()
                .unwrap_or(0)
        });
    let mut r = CaseResult {
        case: case.clone(),
        frames_dropped,
        frames_recorded,
        longest_camera_gap,
        verdict: "refused".into(),
        thrust_verdict: "refused".into(),
        kick_frequency_hz: None,
        kick_frequency_error: None,
        strouhal: None,
        strouhal_truth: None,
        strouhal_error: None,
        reason: String::new(),
    };
    if let Err(e) = run_exe(exe, &["solve".into(), run_dir.display().to_string()]) {
        r.reason = e;
        return Ok(r);
    }
    let res = crate::run::results::Results::read(&run_dir).map_err(|e| e.to_string())?;
    r.verdict = res.verdict().as_str().into();
    r.thrust_verdict = res.quality.thrust_verdict.as_str().into();
    // Truth: the swimmer's kick, and its mean speed over the solved span
    // (the DAQ clock is the swimmer's time).
    // The swimmer `record --simulate` films by default: the forward one.
    let sw = VirtualSwimmer::new(SwimmerParams {
        dynamics: crate::sim::swimmer::Dynamics::Forward,
        ..SwimmerParams::preset(Technique::T1, case.seed)
    });
    let f_true = sw.params.kick_frequency_hz;
    r.kick_frequency_hz = res.kick_frequency_hz;
    r.kick_frequency_error = r.kick_frequency_hz.map(|f| f / f_true - 1.0);
    r.strouhal = res.strouhal;
    if let (Some(a), Some(b)) = (res.solved_from_s, res.solved_to_s)
        && b > a
    {
        let v = (sw.distance_m(b) - sw.distance_m(a)) / (b - a);
        let st = sw.kick_amplitude_m() * f_true / v;
        r.strouhal_truth = Some(st);
        r.strouhal_error = r.strouhal.map(|s| s / st - 1.0);
    }
    let reasons: Vec<String> = res
        .quality
        .checks
        .iter()
        .filter(|c| c.outcome != crate::model::quality::Verdict::Valid)
        .map(|c| {
            if c.muscles {
                format!("muscles: {}", c.message)
            } else {
                c.message.clone()
            }
        })
        .collect();
    r.reason = reasons.join("; ");
    Ok(r)
}

/// `1-20`, `3`, `1,4,7-9`.
pub fn parse_seeds(spec: &str) -> Result<Vec<u64>, String> {
    let mut out = Vec::new();
    for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let bad = || format!("--seeds: '{part}' is not a seed or a range like 1-20");
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u64, u64) = (
                    a.trim().parse().map_err(|_| bad())?,
                    b.trim().parse().map_err(|_| bad())?,
                );
                if b < a || b - a > 10_000 {
                    return Err(bad());
                }
                out.extend(a..=b);
            }
            None => out.push(part.parse().map_err(|_| bad())?),
        }
    }
    if out.is_empty() {
        return Err("--seeds: no seeds given".into());
    }
    Ok(out)
}

fn pct(x: Option<f64>) -> String {
    x.map_or("—".into(), |e| format!("{:+.2}", 100.0 * e))
}

/// One table row (markdown).
pub fn row(r: &CaseResult) -> String {
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        r.case.seed,
        if r.case.blur { "blur" } else { "sharp" },
        r.case
            .drops
            .map_or("none".into(), |(p, m)| format!("{:.0} % ≤{m}", 100.0 * p)),
        r.frames_dropped.map_or("—".into(), |d| format!(
            "{d}/{} (longest {})",
            d + r.frames_recorded.unwrap_or(0),
            r.longest_camera_gap.unwrap_or(0)
        )),
        r.verdict,
        r.thrust_verdict,
        pct(r.kick_frequency_error),
        pct(r.strouhal_error),
        r.reason.replace('|', "/")
    )
}

/// The summary lines: share valid, valid runs outside tolerance.
pub fn summary(rs: &[CaseResult]) -> Vec<String> {
    let n = rs.len();
    let valid: Vec<&CaseResult> = rs.iter().filter(|r| r.valid()).collect();
    let outside: Vec<&CaseResult> = rs
        .iter()
        .filter(|r| r.thrust_valid() && !r.within_tolerance())
        .collect();
    let mut lines = vec![format!(
        "{} of {n} runs valid ({:.1} %), {} with valid hydrodynamic figures; runs with f and St shown as valid outside tolerance (f within {:.0} %, St within {:.0} %): {}",
        valid.len(),
        100.0 * valid.len() as f64 / n.max(1) as f64,
        rs.iter().filter(|r| r.thrust_valid()).count(),
        100.0 * F_TOLERANCE,
        100.0 * ST_TOLERANCE,
        outside.len()
    )];
    for r in &outside {
        lines.push(format!("  outside: {}", row(r)));
    }
    for (blur, drops) in [(false, false), (true, false), (false, true), (true, true)] {
        let g: Vec<&CaseResult> = rs
            .iter()
            .filter(|r| r.case.blur == blur && r.case.drops.is_some() == drops)
            .collect();
        if g.is_empty() {
            continue;
        }
        let worst = |f: fn(&CaseResult) -> Option<f64>| {
            g.iter()
                .filter(|r| r.thrust_valid())
                .filter_map(|r| f(r))
                .fold(0.0f64, |w, e| w.max(e.abs()))
        };
        let dropped: u64 = g.iter().filter_map(|r| r.frames_dropped).sum();
        let total: u64 = g
            .iter()
            .filter_map(|r| Some(r.frames_dropped? + r.frames_recorded?))
            .sum();
        lines.push(format!(
            "  {} {}: {} of {} valid; worst |f error| {:.2} %, |St error| {:.2} % where shown valid; frames dropped {dropped} of {total}",
            if blur { "blur" } else { "sharp" },
            if drops { "with drops" } else { "no drops" },
            g.iter().filter(|r| r.valid()).count(),
            g.len(),
            100.0 * worst(|r| r.kick_frequency_error),
            100.0 * worst(|r| r.strouhal_error),
        ));
    }
    lines
}

/// The command: every seed × {sharp, blur} × {no drops, drops}, a row as
/// each finishes, then the summary; `out` gets the rows as JSON.
pub fn run(
    seeds: &[u64],
    duration_s: f64,
    drops: (f64, u32),
    root: Option<&Path>,
    out: Option<&Path>,
) -> Result<(), String> {
    if !(duration_s.is_finite() && duration_s >= 2.0) {
        return Err(format!("--duration must be at least 2 s, got {duration_s}"));
    }
    let exe = std::env::current_exe().map_err(|e| format!("where is poolside? {e}"))?;
    let root = root.map(Path::to_path_buf).unwrap_or_else(|| {
        std::env::temp_dir().join(format!("poolside-validity-{}", std::process::id()))
    });
    let session = root.join("2026-12-18_validity");
    println!(
        "| seed | video | drops | frames dropped | verdict | thrust verdict | f error % | St error % | reason |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut rs = Vec::new();
    for &seed in seeds {
        for drop in [None, Some(drops)] {
            for blur in [false, true] {
                let case = Case {
                    seed,
                    blur,
                    drops: drop,
                    duration_s,
                };
                let r = run_case(&exe, &session, &case)?;
                println!("{}", row(&r));
                rs.push(r);
            }
        }
    }
    for l in summary(&rs) {
        println!("{l}");
    }
    if let Some(p) = out {
        let text = serde_json::to_string_pretty(&rs).map_err(|e| e.to_string())?;
        std::fs::write(p, text).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_seeds("1-3,7").unwrap(), vec![1, 2, 3, 7]);
        assert_eq!(parse_seeds("5").unwrap(), vec![5]);
        assert!(parse_seeds("3-1").is_err());
        assert!(parse_seeds("x").is_err());
        assert!(parse_seeds("").is_err());
    }
}
