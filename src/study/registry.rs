//! The one registry of study kinds, for the command line (`poolside study
//! KIND`, `study run`, `study merge`) and the app's Studies tab alike: a
//! kind's settings from its command-line options, the study built from
//! its saved settings on a base run, and the base run rebuilt from what
//! `study.json` says of it.

use super::runner::{self, StudyMeta};
use super::{BaseRun, Study, StudyError};
use clap::Parser;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Every kind: its name (the subcommand and `study.json`'s `kind`) and
/// what it answers, in a line.
pub const KINDS: [(&str, &str); 5] = [
    (
        "tuning",
        "bigger or smaller kicks: the joints' amplitudes × k, the speed iterated against drag (thesis ch. 5)",
    ),
    (
        "montecarlo",
        "digitising error on each node and on all: how much of a difference is noise (thesis ch. 6)",
    ),
    (
        "optimise",
        "hip, trunk and pelvis motion for the most thrust at the least effort: surrogate and NSGA-II (thesis ch. 7)",
    ),
    (
        "uncertainty",
        "the headline figures' spread over tracking, pixel-scale and tow-line-speed errors",
    ),
    (
        "sweep",
        "re-solves over a grid of solve settings (muscle strength, smoothing, water density)",
    ),
];

/// How to rebuild the base run, saved in `study.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "lowercase")]
pub enum BaseSpec {
    /// A recorded run folder (absolute path).
    Run { dir: PathBuf },
    /// The virtual swimmer's true kinematics.
    Virtual {
        technique: String,
        kicks: usize,
        /// `forward` (the demo's swimmer) or `prescribed` (the kinematic
        /// benchmark swimmer; folders written before this field was saved
        /// are of it).
        #[serde(default = "prescribed")]
        dynamics: String,
    },
}

fn prescribed() -> String {
    "prescribed".into()
}

impl BaseSpec {
    /// The base run's input, solved (a recorded run's video is tracked).
    pub fn build(&self) -> Result<BaseRun, String> {
        let input = match self {
            BaseSpec::Run { dir } => {
                crate::solve_run::input_from_run(dir, &crate::solve_run::RunOverrides::default())
                    .map_err(|e| format!("base run {}: {e}", dir.display()))?
            }
            BaseSpec::Virtual {
                technique,
                kicks,
                dynamics,
            } => {
                use crate::demo::Dynamics;
                let t: crate::demo::Technique = technique.parse()?;
                let d = match dynamics.as_str() {
                    "forward" => Dynamics::Forward,
                    "prescribed" => Dynamics::Prescribed,
                    o => return Err(format!("dynamics '{o}': forward or prescribed")),
                };
                crate::demo::virtual_solve_input(*kicks, t, d)
            }
        };
        BaseRun::solve(input).map_err(|e| StudyError::from(e).to_string())
    }
}

/// The study of `kind` from its saved settings.
pub fn study_from_json(
    kind: &str,
    settings: serde_json::Value,
    base: Arc<BaseRun>,
    seed: u64,
) -> Result<Box<dyn Study>, StudyError> {
    match kind {
        "sweep" => Ok(Box::new(super::sweep::Sweep::from_settings(
            settings, base, seed,
        )?)),
        "tuning" => Ok(Box::new(super::tuning::TuningStudy::from_settings(
            settings, base, seed,
        )?)),
        "montecarlo" => Ok(Box::new(super::montecarlo::MonteCarloStudy::from_settings(
            settings, base, seed,
        )?)),
        "optimise" => Ok(Box::new(super::optimise::OptimiseStudy::from_settings(
            settings, base, seed,
        )?)),
        "uncertainty" => Ok(Box::new(
            super::uncertainty::UncertaintyStudy::from_settings(settings, base, seed)?,
        )),
        other => Err(StudyError::Settings(format!(
            "unknown study kind '{other}' ({})",
            KINDS.map(|k| k.0).join(", ")
        ))),
    }
}

/// A kind's options, parsed as the command line parses them.
#[derive(Parser)]
#[command(no_binary_name = true, disable_help_flag = true)]
struct Flags<A: clap::Args> {
    #[command(flatten)]
    args: A,
}

fn parse<A: clap::Args>(flags: &str) -> Result<A, String> {
    Flags::<A>::try_parse_from(flags.split_whitespace())
        .map(|f| f.args)
        .map_err(|e| {
            // clap's first line says what is wrong; its usage block names
            // the binary, which has none here.
            let text = e.to_string();
            text.lines()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("bad options")
                .trim_start_matches("error: ")
                .to_string()
        })
}

/// `kind`'s settings from the options `poolside study KIND` takes
/// (e.g. `--repetitions 20 --nodes hip,knee`; empty: its defaults).
pub fn settings_from_flags(kind: &str, flags: &str) -> Result<serde_json::Value, String> {
    match kind {
        "sweep" => Ok(parse::<super::sweep::SweepArgs>(flags)?.settings_json()),
        "tuning" => Ok(parse::<super::tuning::TuningArgs>(flags)?.settings()),
        "montecarlo" => Ok(parse::<super::montecarlo::MonteCarloArgs>(flags)?.settings()),
        "optimise" => Ok(parse::<super::optimise::OptimiseArgs>(flags)?.settings()),
        "uncertainty" => Ok(parse::<super::uncertainty::UncertaintyArgs>(flags)?.settings()),
        other => Err(format!("unknown study kind '{other}'")),
    }
}

/// Reads `dir/study.json` and rebuilds its study on its base run (solved
/// again; a recorded run's video tracked again).
pub fn open(dir: &Path) -> Result<(Box<dyn Study>, StudyMeta), String> {
    let meta = runner::read_meta(dir).map_err(|e| e.to_string())?;
    let spec: BaseSpec = serde_json::from_value(meta.base.clone()).map_err(|e| {
        format!(
            "{}: the base run is not recorded ({e}); this folder was not made by `poolside study`",
            runner::meta_path(dir).display()
        )
    })?;
    let seed = meta
        .seed
        .ok_or_else(|| format!("{}: no seed", runner::meta_path(dir).display()))?;
    let base = Arc::new(spec.build()?);
    let study = study_from_json(&meta.kind, meta.settings.clone(), base, seed)
        .map_err(|e| e.to_string())?;
    Ok((study, meta))
}

/// A new study of `kind` in `dir` (made, or the same study found there
/// and kept for resuming): the base solved, the study built, `study.json`
/// written. A folder holding another study is refused.
pub fn create(
    kind: &str,
    settings: serde_json::Value,
    spec: &BaseSpec,
    seed: u64,
    dir: &Path,
) -> Result<Box<dyn Study>, String> {
    let base = Arc::new(spec.build()?);
    let study = study_from_json(kind, settings, base, seed).map_err(|e| e.to_string())?;
    let meta = StudyMeta::new(
        kind,
        Some(seed),
        study.settings_json(),
        serde_json::to_value(spec).map_err(|e| e.to_string())?,
    );
    runner::init_study_dir(dir, &meta).map_err(|e| e.to_string())?;
    Ok(study)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_parses_its_defaults_and_refuses_an_unknown_flag() {
        for (kind, _) in KINDS {
            let s = settings_from_flags(kind, "").unwrap_or_else(|e| panic!("{kind}: {e}"));
            assert!(s.is_object(), "{kind}: {s}");
            let e = settings_from_flags(kind, "--no-such-flag 3").unwrap_err();
            assert!(e.contains("--no-such-flag"), "{kind}: {e}");
        }
        let s = settings_from_flags("montecarlo", "--repetitions 7 --nodes hip").unwrap();
        assert_eq!(s["repetitions"], 7);
        assert_eq!(s["nodes"], serde_json::json!(["hip"]));
    }
}
