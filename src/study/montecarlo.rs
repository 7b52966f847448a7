//! The digitisation-error Monte Carlo study (thesis ch. 6, Tables 6.1 and
//! 6.2): normally distributed errors on one digitised node (or on all of
//! them) in every frame, N repetitions per case, each solved through the
//! whole chain (gap filling, metres, angles, filter, rebuild, Lighthill,
//! muscles) as a hand-digitised run would be; the spread of the results
//! says how much of a figure is digitising error, and which node matters.
//!
//! What the thesis did (§6.3) and this study follows:
//! - the nodes are the seven digitised landmarks: toe tip, ankle, knee,
//!   hip, shoulder, wrist, fingertip ([`NODES`]); the elbow (taken from the
//!   first frame in the thesis) and the two pelvis markers stay as they are,
//!   also in the case `all`;
//! - the error is drawn independently for each node, each frame and each
//!   coordinate (horizontal and vertical), normal with mean zero; the
//!   thesis's "±0.035 m … the variance of the applied error" is its
//!   standard deviation: the applied errors it measured (Table 6.2,
//!   3.6–3.9 px per time step in both axes) are one σ of 0.035 m at its
//!   scale, not a bound (a bound of ±0.035 m would give σ ≈ 0.035/√3 for a
//!   uniform, or less);
//! - the error enters where digitising error enters: on the base's input
//!   points (in pixels when the base kinematics are pixels, σ converted
//!   with the scale the base solve used), before the chain fills, scales,
//!   filters and rebuilds them.
//!
//! Each evaluation draws from `Rng::new(task.seed)` only, so any repetition
//! can be re-run alone and a study is bit-for-bit reproducible whatever the
//! order, threads or shards. σ = 0 adds ±0 to every coordinate and solves
//! the base's points as they are.
//!
//! Files: this one the study (settings, plan, perturbation, evaluation,
//! statistics, summary); `montecarlo/compare.rs` the comparison of two
//! runs; `montecarlo/student.rs` Student's t; `montecarlo/figure.rs` the bar figure.

mod compare;
mod figure;
pub mod student;

pub use compare::{Comparison, compare_runs, compare_runs_on, compare_study_dirs, read_study_dir};

use super::{BaseRun, Evaluation, Figures, Plan, Study, StudyError, Task, seed_for};
use crate::body::points::{PointSeries, Units};
use crate::body::{Joint, Landmark};
use crate::model::chain::{SolveOutput, solve_chain};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// The study's name in `study.json` and on the command line.
pub const KIND: &str = "montecarlo";
/// The thesis's digitising error, one standard deviation per coordinate.
pub const THESIS_SIGMA_M: f64 = 0.035;
/// The thesis's repetitions per node (its muscle study used 10).
pub const DEFAULT_REPETITIONS: usize = 100;
/// The digitised nodes of thesis §6.3, toe to fingertip: the points every
/// frame must have.
pub const NODES: [Landmark; 7] = crate::body::points::REQUIRED;
/// The case with an independent error on every node at once.
pub const ALL: &str = "all";
/// The figures whose spread is tabulated: Table 6.2's two (T̄ and the mean
/// largest muscle activity) and the efficiency chain W_O, W_M, η_P.
pub const SUMMARISED: [&str; 5] = [
    "mean_thrust_n",
    "mean_max_activity",
    "work_out_j",
    "muscle_work_j",
    "propulsive_efficiency",
];
/// Significance level of [`compare_runs`]'s verdict.
pub const ALPHA: f64 = 0.05;

/// The study's settings as given (`study.json`, `--sigma-m` …).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MonteCarloSettings {
    /// σ of the error per coordinate, metres (default [`THESIS_SIGMA_M`]).
    pub sigma_m: Option<f64>,
    /// σ in pixels instead (needs the base's pixel scale).
    pub sigma_px: Option<f64>,
    /// Repetitions per case.
    pub repetitions: usize,
    /// Cases: node names ([`NODES`], `toe`/`finger` accepted) and `all`.
    pub nodes: Vec<String>,
}

impl Default for MonteCarloSettings {
    fn default() -> Self {
        Self {
            sigma_m: None,
            sigma_px: None,
            repetitions: DEFAULT_REPETITIONS,
            nodes: default_cases(),
        }
    }
}

/// The 7 nodes and `all`, in the thesis's order.
pub fn default_cases() -> Vec<String> {
    NODES
        .iter()
        .map(|l| l.name().to_string())
        .chain(std::iter::once(ALL.to_string()))
        .collect()
}

/// The nodes a case perturbs (`None` for an unknown case).
pub fn case_nodes(case: &str) -> Option<Vec<Landmark>> {
    let c = case.trim().to_ascii_lowercase();
    match c.as_str() {
        ALL => Some(NODES.to_vec()),
        "toe" => Some(vec![Landmark::ToeTip]),
        "finger" | "finger_tip" => Some(vec![Landmark::Fingertip]),
        _ => NODES.iter().find(|l| l.name() == c).map(|l| vec![*l]),
    }
}

/// A case's canonical name (`toe` → `toe_tip`).
fn canonical_case(case: &str) -> Option<String> {
    let nodes = case_nodes(case)?;
    Some(if nodes.len() == 1 {
        nodes[0].name().to_string()
    } else {
        ALL.to_string()
    })
}

/// The `poolside study montecarlo` options.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct MonteCarloArgs {
    /// σ of the digitising error per coordinate, metres (the thesis: 0.035).
    #[arg(long, conflicts_with = "sigma_px")]
    pub sigma_m: Option<f64>,
    /// σ in pixels instead (converted with the base run's pixel scale).
    #[arg(long)]
    pub sigma_px: Option<f64>,
    /// Repetitions per case.
    #[arg(long, default_value_t = DEFAULT_REPETITIONS)]
    pub repetitions: usize,
    /// Cases, comma-separated: toe_tip, ankle, knee, hip, shoulder, wrist,
    /// fingertip, all (default all eight).
    #[arg(long, value_delimiter = ',')]
    pub nodes: Vec<String>,
}

impl MonteCarloArgs {
    /// The settings for [`MonteCarloStudy::from_settings`].
    pub fn settings(&self) -> serde_json::Value {
        let s = MonteCarloSettings {
            sigma_m: self.sigma_m,
            sigma_px: self.sigma_px,
            repetitions: self.repetitions,
            nodes: if self.nodes.is_empty() {
                default_cases()
            } else {
                self.nodes.clone()
            },
        };
        serde_json::to_value(s).unwrap_or_default()
    }
}

/// The digitisation-error Monte Carlo study of one base run.
pub struct MonteCarloStudy {
    settings: MonteCarloSettings,
    base: Arc<BaseRun>,
    base_figures: Figures,
    seed: u64,
    cases: Vec<String>,
    /// σ in the units of the base's points (metres or pixels).
    sigma_units: f64,
    /// σ in metres.
    sigma_m: f64,
    /// The pixel scale the base solve used, when its points are pixels.
    px_per_m: Option<f64>,
}

impl MonteCarloStudy {
    pub fn from_settings(
        settings: serde_json::Value,
        base: Arc<BaseRun>,
        seed: u64,
    ) -> Result<Self, StudyError> {
        let mut s: MonteCarloSettings = if settings.is_null() {
            MonteCarloSettings::default()
        } else {
            serde_json::from_value(settings)
                .map_err(|e| StudyError::Settings(format!("montecarlo settings: {e}")))?
        };
        if s.repetitions == 0 {
            return Err(StudyError::Settings(
                "montecarlo: at least one repetition is needed".into(),
            ));
        }
        if s.nodes.is_empty() {
            s.nodes = default_cases();
        }
        let mut cases = Vec::new();
        for n in &s.nodes {
            let c = canonical_case(n).ok_or_else(|| {
                StudyError::Settings(format!(
                    "montecarlo: unknown node '{n}' (toe_tip, ankle, knee, hip, shoulder, wrist, fingertip, all)"
                ))
            })?;
            if cases.contains(&c) {
                return Err(StudyError::Settings(format!(
                    "montecarlo: node '{c}' is given twice"
                )));
            }
            cases.push(c);
        }
        s.nodes = cases.clone();
        let check = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(StudyError::Settings(format!(
                    "montecarlo: {name} must be a number ≥ 0, got {v}"
                )))
            }
        };
        let pixels = matches!(base.input.kinematics.units, Units::Pixels { .. });
        // The scale the base solve used for pixel points (given, stored
        // with the points, or from the athlete's height).
        let px_per_m = if pixels { base.output.px_per_m } else { None };
        let (sigma_units, sigma_m) = match (s.sigma_m, s.sigma_px) {
            (Some(_), Some(_)) => {
                return Err(StudyError::Settings(
                    "montecarlo: give sigma_m or sigma_px, not both".into(),
                ));
            }
            (m, None) => {
                let m = check("sigma_m", m.unwrap_or(THESIS_SIGMA_M))?;
                s.sigma_m = Some(m);
                match px_per_m {
                    Some(k) => (m * k, m),
                    None if pixels => {
                        return Err(StudyError::Settings(
                            "montecarlo: the base's points are pixels and its scale is unknown"
                                .into(),
                        ));
                    }
                    None => (m, m),
                }
            }
            (None, Some(px)) => {
                let px = check("sigma_px", px)?;
                match px_per_m {
                    Some(k) if k > 0.0 => (px, px / k),
                    _ => {
                        return Err(StudyError::Settings(
                            "montecarlo: sigma_px needs a base run digitised in pixels (these points are metres: give sigma_m)".into(),
                        ));
                    }
                }
            }
        };
        let (base_figures, _) = base.figures();
        Ok(Self {
            settings: s,
            base,
            base_figures,
            seed,
            cases,
            sigma_units,
            sigma_m,
            px_per_m,
        })
    }

    /// σ per coordinate, metres.
    pub fn sigma_m(&self) -> f64 {
        self.sigma_m
    }

    /// The cases in plan order.
    pub fn cases(&self) -> &[String] {
        &self.cases
    }

    /// The base run's figures (the unperturbed solve).
    pub fn base_figures(&self) -> &Figures {
        &self.base_figures
    }

    /// Every task of the study: case-major, `repetitions` per case.
    pub fn tasks(&self) -> Vec<Task> {
        let n = self.settings.repetitions;
        let mut out = Vec::with_capacity(n * self.cases.len());
        for (c, case) in self.cases.iter().enumerate() {
            for r in 0..n {
                let index = c * n + r;
                let mut inputs = BTreeMap::new();
                inputs.insert("sigma_m".to_string(), self.sigma_m);
                if self.px_per_m.is_some() {
                    inputs.insert("sigma_px".to_string(), self.sigma_units);
                }
                inputs.insert("repetition".to_string(), r as f64);
                out.push(Task {
                    index,
                    case: case.clone(),
                    seed: seed_for(self.seed, index),
                    inputs,
                });
            }
        }
        out
    }

    /// The base's solver input with the errors of `case` drawn from `seed`,
    /// and the RMS of the errors applied in x and z (metres).
    pub fn perturbed_input(
        &self,
        case: &str,
        seed: u64,
    ) -> Option<(crate::model::chain::SolveInput, [f64; 2])> {
        let nodes = case_nodes(case)?;
        let mut input = self.base.input.clone();
        let mut rng = Rng::new(seed);
        let rms = perturb(&mut input.kinematics, &nodes, self.sigma_units, &mut rng);
        let to_m = self.px_per_m.map_or(1.0, |k| 1.0 / k);
        Some((input, [rms[0] * to_m, rms[1] * to_m]))
    }
}

/// Adds independent normal errors of σ `sigma` (the points' units) to both
/// coordinates of `nodes` in every frame, drawn frame by frame in
/// [`NODES`] order, x then z. Missing points (NaN) stay missing. Returns
/// the RMS of the errors applied in x and z (0 when nothing was applied).
pub fn perturb(
    points: &mut PointSeries,
    nodes: &[Landmark],
    sigma: f64,
    rng: &mut Rng,
) -> [f64; 2] {
    let mut sum = [0.0; 2];
    let mut count = 0usize;
    for frame in points.points.iter_mut() {
        for l in NODES.iter().filter(|l| nodes.contains(l)) {
            let p = &mut frame[l.index()];
            // Drawn for every node and frame, missing or not, so that the
            // draws of one frame do not depend on another's gaps.
            let e = [sigma * rng.normal(), sigma * rng.normal()];
            if p[0].is_finite() && p[1].is_finite() {
                p[0] += e[0];
                p[1] += e[1];
                sum[0] += e[0] * e[0];
                sum[1] += e[1] * e[1];
                count += 1;
            }
        }
    }
    if count == 0 {
        return [0.0; 2];
    }
    [
        (sum[0] / count as f64).sqrt(),
        (sum[1] / count as f64).sqrt(),
    ]
}

/// `y(t)` linearly interpolated at `t` inside `[ts[0], ts[last]]`.
fn interpolate(ts: &[f64], ys: &[f64], t: f64) -> Option<f64> {
    let n = ts.len().min(ys.len());
    if n < 2 || t < ts[0] || t > ts[n - 1] {
        return None;
    }
    let i = ts[..n].partition_point(|&x| x <= t).clamp(1, n - 1);
    let (t0, t1) = (ts[i - 1], ts[i]);
    let r = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    Some(ys[i - 1] + r * (ys[i] - ys[i - 1]))
}

/// RMS over the base's samples of (perturbed − base), the perturbed series
/// interpolated at the base's times; `None` when they overlap in fewer
/// than half the base's samples (a different stretch was solved).
fn rms_deviation(base_t: &[f64], base_y: &[f64], t: &[f64], y: &[f64]) -> Option<f64> {
    let mut s = 0.0;
    let mut n = 0usize;
    for (bt, by) in base_t.iter().zip(base_y) {
        if let Some(v) = interpolate(t, y, *bt) {
            let d = v - by;
            if d.is_finite() {
                s += d * d;
                n += 1;
            }
        }
    }
    (n > 0 && 2 * n >= base_t.len()).then(|| (s / n as f64).sqrt())
}

/// Table 6.1/6.2's per-time-step rows for one repetition: the RMS, over
/// time, of the instantaneous thrust's, largest activity's and raw joint
/// angles' departures from the base's.
fn time_step_deviations(base: &SolveOutput, out: &SolveOutput) -> Figures {
    let mut f = Figures::new();
    let (bl, l) = (&base.lighthill, &out.lighthill);
    if let Some(v) = rms_deviation(&bl.t_s, &bl.thrust_n, &l.t_s, &l.thrust_n) {
        f.insert("thrust_rms_dev_n".into(), v);
    }
    if let (Some(bm), Some(m)) = (&base.muscles, &out.muscles)
        && let Some(v) = rms_deviation(&bm.t_s, &bm.max_activity, &m.t_s, &m.max_activity)
    {
        f.insert("max_activity_rms_dev".into(), v);
    }
    let (ba, a) = (&base.angles_raw, &out.angles_raw);
    for j in Joint::ALL {
        let by: Vec<f64> = ba.angles.iter().map(|x| x.get(j).to_degrees()).collect();
        let y: Vec<f64> = a.angles.iter().map(|x| x.get(j).to_degrees()).collect();
        if let Some(v) = rms_deviation(&ba.t_s, &by, &a.t_s, &y) {
            f.insert(format!("angle_rms_dev_deg_{}", j.name()), v);
        }
    }
    f
}

impl Study for MonteCarloStudy {
    fn kind(&self) -> &'static str {
        KIND
    }

    fn settings_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.settings).unwrap_or_default()
    }

    fn budget(&self) -> Option<usize> {
        Some(self.settings.repetitions * self.cases.len())
    }

    /// One batch of every case × repetition; finished once all are done.
    fn plan(&self, done: &[Evaluation]) -> Plan {
        let tasks = self.tasks();
        let finished: std::collections::BTreeSet<usize> = done.iter().map(|e| e.index).collect();
        if tasks.iter().all(|t| finished.contains(&t.index)) {
            Plan::Finished
        } else {
            Plan::Evaluate(tasks)
        }
    }

    fn evaluate(&self, task: &Task) -> Evaluation {
        let t0 = std::time::Instant::now();
        let Some((input, rms)) = self.perturbed_input(&task.case, task.seed) else {
            return task.failed(format!("unknown node '{}'", task.case));
        };
        let mut e = Evaluation {
            index: task.index,
            case: task.case.clone(),
            seed: task.seed,
            inputs: task.inputs.clone(),
            ..Default::default()
        };
        match solve_chain(&input) {
            Ok(out) => {
                // figures_of leaves out the solve's wall time: bit for bit.
                let (mut f, verdict) = super::figures_of(&out);
                f.extend(time_step_deviations(&self.base.output, &out));
                f.insert("error_rms_x_m".into(), rms[0]);
                f.insert("error_rms_z_m".into(), rms[1]);
                if let Some(k) = self.px_per_m {
                    f.insert("error_rms_x_px".into(), rms[0] * k);
                    f.insert("error_rms_z_px".into(), rms[1] * k);
                }
                e.outputs = f;
                e.verdict = verdict;
            }
            Err(err) => e.error = Some(err.to_string()),
        }
        e.seconds = t0.elapsed().as_secs_f64();
        e
    }

    fn summarise(&self, done: &[Evaluation], dir: &Path) -> Result<String, StudyError> {
        let stats = case_stats(done, &self.base_figures, &self.cases);
        let summary = write_summary(&stats, &self.base_figures, self.sigma_m, self.px_per_m, dir)?;
        let base = BaseRecord {
            figures: self.base_figures.clone(),
            verdict: self.base.figures().1,
            sigma_m: self.sigma_m,
            px_per_m: self.px_per_m,
        };
        write_file(
            dir,
            BASE_FILE,
            &serde_json::to_vec_pretty(&base).unwrap_or_default(),
        )?;
        Ok(summary)
    }
}

/// The unperturbed solve's figures, kept with a study's summary so that two
/// study folders can be compared ([`compare_study_dirs`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct BaseRecord {
    pub figures: Figures,
    pub verdict: String,
    pub sigma_m: f64,
    pub px_per_m: Option<f64>,
}

/// The base record's file in a study folder.
pub const BASE_FILE: &str = "montecarlo_base.json";

/// The spread of one figure over a case's repetitions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct FigureStats {
    /// Repetitions with the figure.
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n − 1); `None` below two repetitions.
    pub sd: Option<f64>,
    /// Root mean square (the per-time-step rows combine as an RMS).
    pub rms: f64,
    /// The unperturbed solve's value.
    pub base: Option<f64>,
    /// `sd` as a percentage of |base|.
    pub sd_pct_of_base: Option<f64>,
}

impl FigureStats {
    pub fn of(values: &[f64], base: Option<f64>) -> Self {
        let n = values.len();
        if n == 0 {
            return Self {
                base,
                ..Default::default()
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = (n >= 2).then(|| {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        });
        let rms = (values.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        let sd_pct_of_base = match (sd, base) {
            (Some(s), Some(b)) if b != 0.0 => Some(100.0 * s / b.abs()),
            _ => None,
        };
        Self {
            n,
            mean,
            sd,
            rms,
            base,
            sd_pct_of_base,
        }
    }
}

/// One case's repetitions summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct CaseStats {
    pub case: String,
    /// σ per coordinate, metres.
    pub sigma_m: f64,
    /// Evaluations of the case.
    pub evaluations: usize,
    pub failed: usize,
    /// Per output figure (every key the evaluations have).
    pub figures: BTreeMap<String, FigureStats>,
}

impl CaseStats {
    pub fn figure(&self, name: &str) -> Option<&FigureStats> {
        self.figures.get(name)
    }

    /// The SD of a figure over the repetitions.
    pub fn sd(&self, name: &str) -> Option<f64> {
        self.figure(name).and_then(|f| f.sd)
    }
}

/// Per case (in `cases` order, then any other case found), the statistics
/// of every output over its solved repetitions; `base` gives each figure's
/// unperturbed value.
pub fn case_stats(done: &[Evaluation], base: &Figures, cases: &[String]) -> Vec<CaseStats> {
    let mut order: Vec<String> = cases.to_vec();
    for e in done {
        if !order.contains(&e.case) {
            order.push(e.case.clone());
        }
    }
    let mut out = Vec::new();
    for case in order {
        let evs: Vec<&Evaluation> = done.iter().filter(|e| e.case == case).collect();
        if evs.is_empty() {
            continue;
        }
        let ok: Vec<&&Evaluation> = evs.iter().filter(|e| e.error.is_none()).collect();
        let mut values: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for e in &ok {
            for (k, v) in &e.outputs {
                values.entry(k.clone()).or_default().push(*v);
            }
        }
        let figures = values
            .into_iter()
            .map(|(k, v)| {
                let b = base.get(&k).copied();
                (k, FigureStats::of(&v, b))
            })
            .collect();
        out.push(CaseStats {
            sigma_m: evs
                .iter()
                .find_map(|e| e.inputs.get("sigma_m").copied())
                .unwrap_or(f64::NAN),
            case,
            evaluations: evs.len(),
            failed: evs.len() - ok.len(),
            figures,
        });
    }
    out
}

/// The single-node cases ranked by the SD of `figure`, largest first (the
/// case `all` left out: it is not a node).
pub fn rank_nodes(stats: &[CaseStats], figure: &str) -> Vec<(String, f64)> {
    let mut r: Vec<(String, f64)> = stats
        .iter()
        .filter(|s| s.case != ALL)
        .filter_map(|s| s.sd(figure).map(|sd| (s.case.clone(), sd)))
        .collect();
    r.sort_by(|a, b| b.1.total_cmp(&a.1));
    r
}

fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), StudyError> {
    let path = dir.join(name);
    crate::files::write_atomic(&path, bytes).map_err(|e| StudyError::Store(e.to_string()))
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "–".into(),
    }
}

/// The per-case CSV columns: figure and statistic.
fn csv_columns() -> Vec<(String, &'static str)> {
    let mut cols = Vec::new();
    for f in SUMMARISED {
        for s in ["base", "mean", "sd", "sd_pct_of_base"] {
            cols.push((f.to_string(), s));
        }
    }
    for f in [
        "error_rms_x_m",
        "error_rms_z_m",
        "thrust_rms_dev_n",
        "max_activity_rms_dev",
    ] {
        cols.push((f.to_string(), "rms"));
    }
    for j in Joint::ALL {
        cols.push((format!("angle_rms_dev_deg_{}", j.name()), "rms"));
    }
    cols
}

fn stat_of(f: Option<&FigureStats>, s: &str) -> Option<f64> {
    let f = f?;
    match s {
        "base" => f.base,
        "mean" => (f.n > 0).then_some(f.mean),
        "sd" => f.sd,
        "sd_pct_of_base" => f.sd_pct_of_base,
        "rms" => (f.n > 0).then_some(f.rms),
        _ => None,
    }
}

/// `montecarlo_cases.csv`, `montecarlo_cases.json`, the figure and
/// `summary.md` (Table 6.2's layout); returns the summary.
fn write_summary(
    stats: &[CaseStats],
    base: &Figures,
    sigma_m: f64,
    px_per_m: Option<f64>,
    dir: &Path,
) -> Result<String, StudyError> {
    std::fs::create_dir_all(dir).map_err(|e| StudyError::Io {
        path: dir.to_path_buf(),
        source: e,
    })?;
    // CSV: one row per case.
    let cols = csv_columns();
    let mut csv = String::from("case,sigma_m,evaluations,failed");
    for (f, s) in &cols {
        csv.push_str(&format!(",{f}_{s}"));
    }
    csv.push('\n');
    for c in stats {
        csv.push_str(&format!(
            "{},{},{},{}",
            c.case, c.sigma_m, c.evaluations, c.failed
        ));
        for (f, s) in &cols {
            csv.push(',');
            if let Some(v) = stat_of(c.figure(f), s).filter(|v| v.is_finite()) {
                csv.push_str(&format!("{v}"));
            }
        }
        csv.push('\n');
    }
    write_file(dir, "montecarlo_cases.csv", csv.as_bytes())?;
    write_file(
        dir,
        "montecarlo_cases.json",
        &serde_json::to_vec_pretty(stats).unwrap_or_default(),
    )?;
    let figure_note = match figure::draw_sd_bars(
        stats,
        &dir.join("montecarlo_sd.png"),
        &dir.join("montecarlo_sd.svg"),
    ) {
        Ok(()) => {
            "![SD of T̄ and of the mean largest activity per case](montecarlo_sd.png)".to_string()
        }
        Err(e) => format!("(the figure could not be drawn: {e})"),
    };

    // summary.md in Table 6.2's layout: cases across, rows down.
    let mut md = String::new();
    md.push_str("# Digitisation-error Monte Carlo (thesis ch. 6, Table 6.2)\n\n");
    let n_reps = stats.iter().map(|c| c.evaluations).max().unwrap_or(0);
    md.push_str(&format!(
        "Independent normal errors of σ = {sigma_m} m{} per coordinate on the node(s) of each case, in every frame; {n_reps} repetitions per case, each solved through the whole chain. Base: T̄ = {} N, mean largest activity = {}.\n\n",
        px_per_m.map_or(String::new(), |k| format!(" ({:.2} px)", sigma_m * k)),
        fmt_opt(base.get("mean_thrust_n").copied(), 3),
        fmt_opt(base.get("mean_max_activity").copied(), 4),
    ));
    let head: Vec<&str> = stats.iter().map(|c| c.case.as_str()).collect();
    md.push_str(&format!(
        "| | {} |\n|---|{}\n",
        head.join(" | "),
        "---|".repeat(head.len())
    ));
    let mut row = |label: &str, f: &dyn Fn(&CaseStats) -> String| {
        let cells: Vec<String> = stats.iter().map(f).collect();
        md.push_str(&format!("| {label} | {} |\n", cells.join(" | ")));
    };
    let rms = |name: &'static str, digits: usize| {
        move |c: &CaseStats| fmt_opt(stat_of(c.figure(name), "rms"), digits)
    };
    row("**RMS per time step**", &|_| String::new());
    row("applied error x [m]", &rms("error_rms_x_m", 4));
    row("applied error z [m]", &rms("error_rms_z_m", 4));
    if px_per_m.is_some() {
        row("applied error x [px]", &rms("error_rms_x_px", 2));
        row("applied error z [px]", &rms("error_rms_z_px", 2));
    }
    row("thrust T(t) [N]", &rms("thrust_rms_dev_n", 2));
    row("largest activity [–]", &rms("max_activity_rms_dev", 4));
    for j in Joint::ALL {
        let name = format!("angle_rms_dev_deg_{}", j.name());
        row(&format!("{} angle [°]", j.name()), &|c: &CaseStats| {
            fmt_opt(stat_of(c.figure(&name), "rms"), 2)
        });
    }
    let labels = [
        ("T̄ [N]", 3),
        ("mean largest activity [–]", 4),
        ("W_O [J]", 2),
        ("W_M [J]", 2),
        ("η_P [–]", 4),
    ];
    row("**Mean**", &|_| String::new());
    for (f, (label, d)) in SUMMARISED.iter().zip(labels) {
        row(label, &|c: &CaseStats| {
            fmt_opt(stat_of(c.figure(f), "mean"), d)
        });
    }
    row("**SD of the mean**", &|_| String::new());
    for (f, (label, d)) in SUMMARISED.iter().zip(labels) {
        row(label, &|c: &CaseStats| fmt_opt(c.sd(f), d + 1));
    }
    row("**SD as % of the base**", &|_| String::new());
    for (f, (label, _)) in SUMMARISED.iter().zip(labels) {
        row(label, &|c: &CaseStats| {
            fmt_opt(stat_of(c.figure(f), "sd_pct_of_base"), 2)
        });
    }
    row("solved / failed", &|c: &CaseStats| {
        format!("{} / {}", c.evaluations - c.failed, c.failed)
    });
    md.push('\n');
    for (f, what) in [
        ("mean_thrust_n", "T̄"),
        ("mean_max_activity", "the mean largest activity"),
    ] {
        let r = rank_nodes(stats, f);
        if r.is_empty() {
            continue;
        }
        md.push_str(&format!(
            "Most influential nodes for {what} (by SD): {}.\n\n",
            r.iter()
                .map(|(c, sd)| format!("{c} ({sd:.4})"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    md.push_str(&figure_note);
    md.push_str("\n\nTables: `montecarlo_cases.csv` (one row per case), `montecarlo_cases.json` (every output's statistics), `montecarlo_base.json` (the unperturbed solve, for comparing two runs).\n");
    write_file(dir, "summary.md", md.as_bytes())?;
    Ok(md)
}
