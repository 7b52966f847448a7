//! Is a difference between two runs more than digitising error? The two
//! runs' unperturbed figures against the spread their Monte Carlo studies
//! give (thesis ch. 6: T1 against T2), and two study folders read back.

use super::student::{student_t_two_sided_p, welch_satterthwaite_df};
use super::*;
use std::path::Path;

/// Whether the difference between two runs' figure exceeds what digitising
/// error alone would produce.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct Comparison {
    pub figure: String,
    /// The two runs' unperturbed values and their difference (a − b).
    pub base_a: f64,
    pub base_b: f64,
    pub difference: f64,
    /// The SD of the figure from digitising error, per run, and the
    /// repetitions it comes from.
    pub sd_a: f64,
    pub sd_b: f64,
    pub n_a: usize,
    pub n_b: usize,
    /// difference / √(sd_a² + sd_b²): the difference in units of the
    /// digitising noise of a difference.
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom of sd_a² + sd_b².
    pub df: f64,
    /// Two-sided p of `t` under "the runs are the same, the difference is
    /// digitising error".
    pub p: f64,
    pub significant: Option<bool>,
    /// √(sd_a² + sd_b²) / |difference|: the share of the difference one SD
    /// of digitising error amounts to (the thesis's "could account for").
    pub noise_to_difference: f64,
    /// Welch's t-test on the two Monte Carlo samples' means: whether the
    /// perturbed solves' means differ. Not the verdict: its standard error
    /// shrinks as 1/√N, so enough repetitions make any difference
    /// "significant".
    pub welch_t: f64,
    pub welch_df: f64,
    pub welch_p: f64,
    /// A plain sentence.
    pub verdict: String,
}

/// Compares two runs on T̄ (`mean_thrust_n`): [`compare_runs_on`].
pub fn compare_runs(a: &CaseStats, b: &CaseStats) -> Comparison {
    compare_runs_on(a, b, "mean_thrust_n")
}

/// Is the observed difference between two runs' `figure` larger than
/// digitising error alone would make it? Under the null hypothesis the two
/// runs' true values are equal and each digitised value departs from it by
/// its digitising error, of SD `sd_a` and `sd_b` (the Monte Carlo SDs), so
/// `d = base_a − base_b` ~ N(0, sd_a² + sd_b²) and `d / √(sd_a² + sd_b²)`
/// is Student-t with the Welch–Satterthwaite degrees of freedom of the two
/// variance estimates (n − 1 each). This is the thesis's comparison (§6.4:
/// the SD of T̄ from digitising error set against the T1–T2 difference)
/// made a test. Welch's test on the two samples' means is reported too
/// (see [`Comparison::welch_p`]).
pub fn compare_runs_on(a: &CaseStats, b: &CaseStats, figure: &str) -> Comparison {
    let mut c = Comparison {
        figure: figure.to_string(),
        base_a: f64::NAN,
        base_b: f64::NAN,
        difference: f64::NAN,
        sd_a: f64::NAN,
        sd_b: f64::NAN,
        t: f64::NAN,
        df: f64::NAN,
        p: f64::NAN,
        noise_to_difference: f64::NAN,
        welch_t: f64::NAN,
        welch_df: f64::NAN,
        welch_p: f64::NAN,
        ..Default::default()
    };
    let (Some(fa), Some(fb)) = (a.figure(figure), b.figure(figure)) else {
        c.verdict = format!("cannot compare: {figure} is missing from a run's evaluations");
        return c;
    };
    c.n_a = fa.n;
    c.n_b = fb.n;
    let (Some(sa), Some(sb)) = (fa.sd, fb.sd) else {
        c.verdict = "cannot compare: each run needs at least two solved repetitions".into();
        return c;
    };
    c.sd_a = sa;
    c.sd_b = sb;
    // The observed values are the unperturbed solves (the data as
    // digitised); without them the Monte Carlo means stand in.
    c.base_a = fa.base.unwrap_or(fa.mean);
    c.base_b = fb.base.unwrap_or(fb.mean);
    c.difference = c.base_a - c.base_b;
    let (va, vb) = (sa * sa, sb * sb);
    let noise = (va + vb).sqrt();
    c.noise_to_difference = noise / c.difference.abs();
    if noise > 0.0 {
        c.t = c.difference / noise;
        c.df = welch_satterthwaite_df(va, fa.n, vb, fb.n);
        c.p = student_t_two_sided_p(c.t, c.df);
    }
    let se_means = (va / fa.n as f64 + vb / fb.n as f64).sqrt();
    if se_means > 0.0 {
        c.welch_t = (fa.mean - fb.mean) / se_means;
        c.welch_df = welch_satterthwaite_df(va / fa.n as f64, fa.n, vb / fb.n as f64, fb.n);
        c.welch_p = student_t_two_sided_p(c.welch_t, c.welch_df);
    }
    if c.p.is_finite() {
        let sig = c.p < ALPHA;
        c.significant = Some(sig);
        c.verdict = format!(
            "{figure}: the runs differ by {:.4} (a − b); digitising error alone gives a difference an SD of {:.4} (t = {:.2}, df = {:.1}, p = {:.3}): {}",
            c.difference,
            noise,
            c.t,
            c.df,
            c.p,
            if sig {
                "the difference is larger than digitising error explains (p < 0.05)"
            } else {
                "digitising error could explain the difference (p ≥ 0.05)"
            }
        );
    } else if noise == 0.0 && c.difference.is_finite() {
        // No spread at all (σ = 0): any difference is not digitising error.
        let sig = c.difference != 0.0;
        c.significant = Some(sig);
        c.p = if sig { 0.0 } else { 1.0 };
        c.verdict = format!(
            "{figure}: no digitising spread in either run; the runs differ by {:.4}",
            c.difference
        );
    } else {
        c.verdict = format!("cannot compare {figure}: the spread is not a number");
    }
    c
}

/// Reads a Monte Carlo study folder: its evaluations (`evaluations/*.json`,
/// else `evaluations.jsonl`) and its base record ([`BASE_FILE`], written by
/// the summary).
pub fn read_study_dir(dir: &Path) -> Result<(Vec<Evaluation>, BaseRecord), StudyError> {
    let io = |path: &Path, source| StudyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let base_path = dir.join(BASE_FILE);
    let text = std::fs::read_to_string(&base_path).map_err(|e| io(&base_path, e))?;
    let base: BaseRecord = serde_json::from_str(&text)
        .map_err(|e| StudyError::Store(format!("{}: {e}", base_path.display())))?;
    let mut done = Vec::new();
    let evdir = dir.join("evaluations");
    if evdir.is_dir() {
        let mut files: Vec<_> = std::fs::read_dir(&evdir)
            .map_err(|e| io(&evdir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        files.sort();
        for p in files {
            let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
            done.push(
                serde_json::from_str::<Evaluation>(&text)
                    .map_err(|e| StudyError::Store(format!("{}: {e}", p.display())))?,
            );
        }
    } else {
        let p = dir.join("evaluations.jsonl");
        let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
        for (i, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            done.push(
                serde_json::from_str::<Evaluation>(line).map_err(|e| {
                    StudyError::Store(format!("{} line {}: {e}", p.display(), i + 1))
                })?,
            );
        }
    }
    done.sort_by_key(|e| e.index);
    Ok((done, base))
}

/// Compares two Monte Carlo study folders (two runs) on one case
/// (normally `all`): every figure of [`SUMMARISED`] ([`compare_runs_on`]).
pub fn compare_study_dirs(a: &Path, b: &Path, case: &str) -> Result<Vec<Comparison>, StudyError> {
    let case = canonical_case(case)
        .ok_or_else(|| StudyError::Settings(format!("unknown case '{case}'")))?;
    let one = |dir: &Path| -> Result<CaseStats, StudyError> {
        let (done, base) = read_study_dir(dir)?;
        case_stats(&done, &base.figures, std::slice::from_ref(&case))
            .into_iter()
            .find(|s| s.case == case)
            .ok_or_else(|| {
                StudyError::Store(format!(
                    "{}: no evaluations of the case '{case}'",
                    dir.display()
                ))
            })
    };
    let (sa, sb) = (one(a)?, one(b)?);
    Ok(SUMMARISED
        .iter()
        .map(|f| compare_runs_on(&sa, &sb, f))
        .collect())
}
