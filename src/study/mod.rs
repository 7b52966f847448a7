//! Studies (thesis ch. 5–7): many solves of one run's kinematics, varied
//! on purpose (amplitudes scaled, points perturbed, Fourier coefficients
//! searched), each evaluation a record of its inputs and the run's result
//! figures. The thesis could afford 225 AnyBody evaluations only through a
//! surrogate (~15 min each); the chain here solves a 10-kick run in tens of
//! milliseconds, so the studies run directly and on every core.
//!
//! This file holds what every study shares: the base run ([`BaseRun`]), the
//! figures of a solve ([`figures_of`]), the record of one evaluation
//! ([`Evaluation`]) and per-evaluation seeds ([`seed_for`]).

use crate::body::Landmark;
use crate::body::points::{N_POINTS, PointSeries, Units};
use crate::model::chain::{Smoothing, SolveError, SolveInput, SolveOutput, solve_chain};
use crate::model::kinematics::{JointSeries, rebuild_points};
use crate::run::results::Results;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

pub mod fourier;
pub mod montecarlo;
pub mod optimise;
pub mod registry;
pub mod runner;
pub mod slurm;
pub mod sweep;
pub mod tuning;
pub mod uncertainty;

/// A solve's result figures by name: every numeric top-level field of
/// `results.json` (`mean_thrust_n`, `work_out_j`, `muscle_work_j`,
/// `propulsive_efficiency`, `mean_max_activity`, `strouhal`, …), finite
/// values only, so any of them can be a study's objective or output.
pub type Figures = BTreeMap<String, f64>;

/// The figures of one solve, and its verdict (`valid`, `questionable`, …).
pub fn figures_of(out: &SolveOutput) -> (Figures, String) {
    let r = Results::from_solve(out);
    let verdict = r.quality.verdict.as_str().to_string();
    let mut f = Figures::new();
    if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(&r) {
        // The solve's wall time is not a result: leaving it out keeps a
        // study's outputs bit-for-bit reproducible.
        for (k, v) in m.into_iter().filter(|(k, _)| k != "solve_seconds") {
            if let Some(x) = v.as_f64().filter(|x| x.is_finite() && !v.is_boolean()) {
                f.insert(k, x);
            }
        }
    }
    (f, verdict)
}

/// One evaluation of a study: what was varied, what came out. Written one
/// file per evaluation so that an interrupted or sharded study keeps what
/// it finished.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct Evaluation {
    /// Position in the study's plan (stable across resumes and shards).
    pub index: usize,
    /// The case it belongs to (e.g. `hip`, `all`, `k=1.10`, `lhs`, `infill`).
    pub case: String,
    /// The seed of its random draws ([`seed_for`]).
    pub seed: u64,
    /// The varied inputs by name (units in the names).
    pub inputs: BTreeMap<String, f64>,
    /// The result figures ([`figures_of`]) and any study-specific outputs.
    pub outputs: Figures,
    /// The solve's verdict; empty when it failed.
    pub verdict: String,
    /// Why the solve failed, if it did.
    pub error: Option<String>,
    /// Wall time of this evaluation.
    pub seconds: f64,
}

/// The seed of evaluation `index` of a study seeded `study_seed`: the same
/// on every machine, shard and resume, independent of evaluation order.
pub fn seed_for(study_seed: u64, index: usize) -> u64 {
    let mut z = study_seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The run a study varies: its solver input and its own solve.
#[derive(Debug, Clone)]
pub struct BaseRun {
    pub input: SolveInput,
    pub output: SolveOutput,
}

impl BaseRun {
    pub fn solve(input: SolveInput) -> Result<Self, SolveError> {
        let output = solve_chain(&input)?;
        Ok(Self { input, output })
    }

    /// The base run's figures and verdict.
    pub fn figures(&self) -> (Figures, String) {
        figures_of(&self.output)
    }

    /// The solver input for other joint angles (same frame times as the
    /// base's points): points rebuilt from the base's mean segment lengths
    /// and its smoothed hip path, in metres, not smoothed again (the angles
    /// a study makes are smooth by construction).
    pub fn input_with_angles(&self, angles: &JointSeries) -> SolveInput {
        let out = &self.output;
        let mut k = PointSeries::new(Units::Metres);
        for (i, a) in angles.angles.iter().enumerate() {
            let hip = out
                .rebuilt
                .get(i)
                .map(|p| p[Landmark::Hip.index()])
                .unwrap_or([0.0, 0.0]);
            k.push(
                angles.t_s[i],
                rebuild_points(hip, a, &out.lengths),
                [1.0; N_POINTS],
            );
        }
        let mut input = self.input.clone();
        input.kinematics = k;
        input.settings.px_per_m = None;
        input.settings.smoothing = Smoothing::None;
        input
    }
}

/// Why a study could not run or be summarised (an evaluation's own failure
/// is data: [`Evaluation::error`]).
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("{0}")]
    Settings(String),
    #[error("the base run does not solve: {0}")]
    Base(#[from] SolveError),
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Store(String),
    #[error(
        "interrupted after {done} of {planned} evaluations (finished ones are kept; run again to resume)"
    )]
    Interrupted { done: usize, planned: usize },
}

/// One evaluation to do: its place in the plan, case, seed and inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct Task {
    pub index: usize,
    pub case: String,
    pub seed: u64,
    pub inputs: BTreeMap<String, f64>,
}

impl Task {
    /// The record of this task for `input`: solved, figures and verdict
    /// filled, or the error; the time it took.
    pub fn solve(&self, input: &SolveInput) -> Evaluation {
        let t0 = std::time::Instant::now();
        let mut e = Evaluation {
            index: self.index,
            case: self.case.clone(),
            seed: self.seed,
            inputs: self.inputs.clone(),
            ..Default::default()
        };
        match solve_chain(input) {
            Ok(out) => {
                let (f, v) = figures_of(&out);
                e.outputs = f;
                e.verdict = v;
            }
            Err(err) => e.error = Some(err.to_string()),
        }
        e.seconds = t0.elapsed().as_secs_f64();
        e
    }

    /// A failed record (the task could not even be built).
    pub fn failed(&self, why: impl Into<String>) -> Evaluation {
        Evaluation {
            index: self.index,
            case: self.case.clone(),
            seed: self.seed,
            inputs: self.inputs.clone(),
            error: Some(why.into()),
            ..Default::default()
        }
    }
}

/// What a study wants next, given what is finished.
#[derive(Debug, Clone, PartialEq)]
pub enum Plan {
    /// These tasks (the runner skips those already finished). A batch
    /// whose tasks are all finished is not returned again.
    Evaluate(Vec<Task>),
    Finished,
}

/// A study: a plan of evaluations and their summary. Implementations hold
/// their settings and the base run; the runner (`runner.rs`) does the
/// parallelism, files, resuming, shards and progress.
pub trait Study: Send + Sync {
    /// `tuning`, `montecarlo`, `optimise`, `sweep`: the name in
    /// `study.json` and on the command line.
    fn kind(&self) -> &'static str;
    /// The settings as saved in `study.json`.
    fn settings_json(&self) -> serde_json::Value;
    /// The total number of evaluations when known (for progress).
    fn budget(&self) -> Option<usize>;
    /// The next batch: a pure function of the settings, the seed and
    /// `done` (sorted by index), so a resumed or sharded study plans the
    /// same tasks as an uninterrupted one.
    fn plan(&self, done: &[Evaluation]) -> Plan;
    /// One evaluation; failures are data, never panics.
    fn evaluate(&self, task: &Task) -> Evaluation;
    /// Tables (CSV/JSON), figures (PNG/SVG) and `summary.md` written into
    /// `dir` from every evaluation; returns the summary's text.
    fn summarise(&self, done: &[Evaluation], dir: &std::path::Path) -> Result<String, StudyError>;
}
