//! The tool that solves a saved run into its folder, as OpenSim's tools own
//! their files: it reads the run (`input.rs`: run.json, signals.csv, the
//! frame list and video.avi through `video::tracking`), runs the model's
//! chain (`crate::model::chain`), writes the outputs (`output.rs`:
//! results.json, the CSV series, labelled folders) and records the headline
//! figures in the database. `poolside solve RUN_DIR` and the app's solver
//! queue (`queue.rs`) go the same way: the settings a researcher may change
//! are kept with the results; labelled solves are written beside the
//! default one so a re-solve with other model parameters never overwrites
//! it. `digitised.rs` reads and writes the digitiser's points.

pub mod digitised;
mod input;
mod output;
pub mod queue;

pub use input::{RunOverrides, input_from_run, input_from_run_with};
pub use output::{MUSCLES_FILE, PROBLEMS_FILE, muscle_series_csv, write_outputs};

use crate::model::chain::{
    Smoothing, SolveError, SolveOutput, SolveSettings, solve_chain, summary,
};
use crate::model::recruitment::{Criterion, RecruitmentSettings};
use crate::run::db::{DB_FILE, Database, ResultRow};
use crate::run::results::results_dir;
use crate::run::results::{LABELLED_DIR, RESULTS_FILE, Results};
use queue::{Job, JobContext, JobOutcome};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The settings a solve ran with, beside its results.json.
pub const SETTINGS_FILE: &str = "solve_settings.json";

/// What may change between solves of one run. Stored as JSON with the
/// results; missing fields take their defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunSolveSettings {
    /// None: the run's default results (`RUN_DIR/results.json`); a label
    /// (letters, digits, `-`, `_`, `.`): `RUN_DIR/results/<label>/`.
    pub label: Option<String>,
    /// Joint-angle smoothing: `kick4[:R]` (default `kick4:3`), `kick[:R]`,
    /// `butterworth[:HZ]`, `fourier[:N]`,
    /// `none` (see [`Smoothing`]).
    pub filter: String,
    /// Multiplies every muscle's strength (dimensionless, > 0), on top of
    /// the model's own factor 2 for elite athletes.
    pub strength_scale: f64,
    pub recruitment: RecruitmentSettings,
    /// Run the musculoskeletal step (needs the athlete's mass).
    pub muscles: bool,
    /// Write each frame's recruitment problem and solution (JSON lines).
    pub keep_problems: bool,
    /// Residual reduction of the root path before the muscles (on by
    /// default; see `model::residual_reduction`).
    pub residual_reduction: bool,
    /// Athlete's height, m (None: from run.json).
    pub height_m: Option<f64>,
    /// Athlete's mass, kg (None: from run.json).
    pub mass_kg: Option<f64>,
    /// The body's breadth profile (None: the default body file), e.g. with
    /// the athlete's measured breadths.
    pub body: Option<crate::model::body::BodyModel>,
}

impl Default for RunSolveSettings {
    fn default() -> Self {
        Self {
            label: None,
            filter: "kick4:3".into(),
            strength_scale: 1.0,
            recruitment: RecruitmentSettings::default(),
            muscles: true,
            keep_problems: false,
            residual_reduction: true,
            height_m: None,
            mass_kg: None,
            body: None,
        }
    }
}

impl RunSolveSettings {
    /// A short description for lists: label or "default", and what differs
    /// from the defaults.
    pub fn describe(&self) -> String {
        let d = Self::default();
        let mut parts = Vec::new();
        if self.filter != d.filter {
            parts.push(format!("filter {}", self.filter));
        }
        if self.strength_scale != d.strength_scale {
            parts.push(format!("strength ×{}", self.strength_scale));
        }
        if self.recruitment.criterion == Criterion::Polynomial {
            parts.push(format!(
                "polynomial p = {}",
                self.recruitment.polynomial_power
            ));
        }
        if !self.muscles {
            parts.push("no muscles".into());
        }
        if let Some(b) = &self.body {
            parts.push(format!("body: {}", b.name));
        }
        let name = self.label.clone().unwrap_or_else(|| "default".into());
        if parts.is_empty() {
            name
        } else {
            format!("{name} ({})", parts.join(", "))
        }
    }

    fn solve_settings(&self) -> Result<SolveSettings, String> {
        if !(self.strength_scale.is_finite() && self.strength_scale > 0.0) {
            return Err(format!(
                "strength scale {} must be a positive number",
                self.strength_scale
            ));
        }
        Ok(SolveSettings {
            smoothing: self.filter.parse::<Smoothing>()?,
            strength_scale: self.strength_scale,
            recruitment: self.recruitment.clone(),
            muscles: self.muscles,
            keep_problems: self.keep_problems,
            residual_reduction: crate::model::residual_reduction::ReductionSettings {
                enabled: self.residual_reduction,
                ..Default::default()
            },
            ..Default::default()
        })
    }
}

/// One solve of a run that exists on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredResult {
    pub label: Option<String>,
    pub dir: PathBuf,
    pub settings: RunSolveSettings,
    pub results: Results,
}

/// The run's solves: the default one first, then the labelled ones by name.
pub fn stored_results(run_dir: &Path) -> Vec<StoredResult> {
    let read = |dir: &Path, label: Option<String>| -> Option<StoredResult> {
        let results = Results::read(dir).ok()?;
        let settings = std::fs::read(dir.join(SETTINGS_FILE))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_else(|| RunSolveSettings {
                label: label.clone(),
                ..Default::default()
            });
        Some(StoredResult {
            label,
            dir: dir.to_path_buf(),
            settings,
            results,
        })
    };
    let mut out: Vec<StoredResult> = read(run_dir, None).into_iter().collect();
    let mut labelled: Vec<StoredResult> = std::fs::read_dir(run_dir.join(LABELLED_DIR))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            read(&e.path(), Some(name))
        })
        .collect();
    labelled.sort_by(|a, b| a.label.cmp(&b.label));
    out.extend(labelled);
    out
}

/// How many solves the run folder holds (cheap: for noticing new ones).
pub fn stored_results_count(run_dir: &Path) -> usize {
    let labelled = std::fs::read_dir(run_dir.join(LABELLED_DIR))
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().join(RESULTS_FILE).exists())
        .count();
    labelled + run_dir.join(RESULTS_FILE).exists() as usize
}

/// What a finished solve left.
#[derive(Debug, Clone)]
pub struct Solved {
    pub dir: PathBuf,
    pub summary: String,
    pub files: Vec<PathBuf>,
    /// The chain's input as solved (for follow-up studies of the run,
    /// e.g. `study::uncertainty`).
    pub input: crate::model::chain::SolveInput,
    pub output: SolveOutput,
    /// The database could not be updated (the files are written).
    pub db_error: Option<String>,
}

/// Tracks the run's video, solves kinematics → thrust → muscles and writes
/// the results, `solve_settings.json` and the database row. `progress`
/// gets (fraction 0–1, stage) and returns false to cancel.
pub fn solve_saved_run(
    run_dir: &Path,
    s: &RunSolveSettings,
    progress: &(dyn Fn(f64, &str) -> bool + Sync),
) -> Result<Solved, SolveError> {
    let out_dir = results_dir(run_dir, s.label.as_deref()).map_err(SolveError::Input)?;
    let settings = s.solve_settings().map_err(SolveError::Input)?;
    let o = RunOverrides {
        height_m: s.height_m,
        mass_kg: s.mass_kg,
        body: s.body.clone(),
        settings: Some(settings),
        tracker: None,
    };
    // Tracking is most of the time: 0–80 %.
    let input = input_from_run_with(run_dir, &o, &|done, all| {
        progress(0.8 * done as f64 / all.max(1) as f64, "tracking markers")
    })?;
    if !progress(0.8, "thrust and muscles") {
        return Err(SolveError::Cancelled);
    }
    let mut output = solve_chain(&input)?;
    if !progress(0.95, "writing results") {
        return Err(SolveError::Cancelled);
    }
    output.extra.push((
        "label".into(),
        s.label.clone().map_or(Value::Null, Value::String),
    ));
    output.extra.push((
        "solve_settings".into(),
        serde_json::to_value(s).unwrap_or(Value::Null),
    ));
    let mut files = write_outputs(&out_dir, &output).map_err(SolveError::Input)?;
    let p = out_dir.join(SETTINGS_FILE);
    let json = serde_json::to_string_pretty(s).map_err(|e| SolveError::Input(e.to_string()))?;
    crate::files::write_atomic(&p, json.as_bytes())
        .map_err(|e| SolveError::Input(e.to_string()))?;
    files.push(p);
    let db_error = record_in_database(run_dir, &out_dir, s.label.as_deref(), &output).err();
    Ok(Solved {
        dir: out_dir,
        summary: summary(&output),
        files,
        input,
        output,
        db_error,
    })
}

/// The run's data root holds the database (`<root>/<session>/<run>`); a
/// run outside any data root (no database beside its session) is left out.
fn record_in_database(
    run_dir: &Path,
    out_dir: &Path,
    label: Option<&str>,
    output: &SolveOutput,
) -> Result<(), String> {
    let meta = crate::run::store::RunMeta::load(run_dir).map_err(|e| e.to_string())?;
    let Some(root) = run_dir.parent().and_then(Path::parent) else {
        return Ok(());
    };
    let db_path = root.join(DB_FILE);
    if !db_path.exists() {
        return Ok(());
    }
    let row = ResultRow::from_results(
        &meta.session,
        &meta.run_id,
        label.unwrap_or(""),
        out_dir,
        &Results::from_solve(output),
    );
    Database::open(&db_path)?.record_result(&row)
}

/// The solver queue's job: `job.settings` is a [`RunSolveSettings`] as
/// JSON; `job.label` overrides its label.
pub fn queue_job(job: &Job, ctx: &JobContext) -> Result<JobOutcome, String> {
    queue_job_inner(job, ctx, None)
}

/// As [`queue_job`], and once the results are written the job is
/// announced finished ([`JobContext::announce`]: the screens show them)
/// and `then` runs on the same worker with the solve, e.g. adding the
/// results' uncertainty (a layer above this one, hence passed in). Its
/// error becomes a note of the job's summary, never a failed solve.
pub fn queue_job_then(job: &Job, ctx: &JobContext, then: &FollowUp) -> Result<JobOutcome, String> {
    queue_job_inner(job, ctx, Some(then))
}

/// Work on a solved run after its results are announced (`queue_job_then`).
pub type FollowUp = dyn Fn(&Solved, &JobContext) -> Result<(), String>;

fn queue_job_inner(
    job: &Job,
    ctx: &JobContext,
    then: Option<&FollowUp>,
) -> Result<JobOutcome, String> {
    let mut s: RunSolveSettings = serde_json::from_value(job.settings.clone())
        .map_err(|e| format!("solver settings: {e}"))?;
    if job.label.is_some() {
        s.label = job.label.clone();
    }
    let progress = |f: f64, stage: &str| {
        ctx.progress(f, stage);
        !ctx.cancelled()
    };
    match solve_saved_run(&job.run_dir, &s, &progress) {
        Ok(done) => {
            let mut summary = done.summary.clone();
            if let Some(e) = &done.db_error {
                summary.push_str(&format!("\n  note: the database was not updated: {e}"));
            }
            let results = done.dir.join(RESULTS_FILE);
            if let Some(then) = then {
                ctx.announce(summary.clone(), results.clone());
                if let Err(e) = then(&done, ctx) {
                    summary.push_str(&format!("\n  note: {e}"));
                }
            }
            Ok(JobOutcome::Done { summary, results })
        }
        Err(SolveError::Cancelled) => Ok(JobOutcome::Cancelled),
        Err(e) => Err(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_stay_inside_the_run_folder() {
        let r = Path::new("/data/s/run_001");
        assert_eq!(results_dir(r, None).unwrap(), r);
        assert_eq!(
            results_dir(r, Some("strength-x1.5")).unwrap(),
            r.join("results").join("strength-x1.5")
        );
        for bad in ["", ".", "..", "../x", "a/b", "a b", "x\\y"] {
            assert!(results_dir(r, Some(bad)).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn settings_round_trip_and_refuse_nonsense() {
        let s = RunSolveSettings {
            label: Some("poly3".into()),
            strength_scale: 1.5,
            recruitment: RecruitmentSettings {
                criterion: Criterion::Polynomial,
                ..Default::default()
            },
            ..Default::default()
        };
        let j = serde_json::to_value(&s).unwrap();
        let back: RunSolveSettings = serde_json::from_value(j).unwrap();
        assert_eq!(back, s);
        assert_eq!(back.describe(), "poly3 (strength ×1.5, polynomial p = 3)");
        // Missing fields take defaults.
        let d: RunSolveSettings = serde_json::from_str("{}").unwrap();
        assert_eq!(d, RunSolveSettings::default());
        for bad in [0.0, -1.0, f64::NAN] {
            let s = RunSolveSettings {
                strength_scale: bad,
                ..Default::default()
            };
            assert!(s.solve_settings().is_err());
        }
        let s = RunSolveSettings {
            filter: "wiggle".into(),
            ..Default::default()
        };
        assert!(s.solve_settings().unwrap_err().contains("unknown filter"));
    }
}
