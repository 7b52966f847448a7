//! Surrogate multi-objective optimisation of the kick (thesis ch. 7): the
//! Fourier coefficients of chosen joints searched for the trade-off of two
//! result figures (by default the most mean thrust for the least mean
//! largest muscle activity), by the thesis's surrogate loop (optimised
//! Latin hypercube, Kriging per objective, expected-improvement infill)
//! and, because the model here is cheap, by a direct NSGA-II search on the
//! model itself for comparison.
//!
//! Files: `problem.rs` the minimisation interface; `params.rs` the Fourier
//! parameterisation; `swimmer.rs` the swimmer as a problem; `surrogate.rs`
//! the surrogate loop; `nsga2.rs` the direct search; `pareto.rs` fronts,
//! hypervolume and distances; `zdt.rs` test problems with known fronts;
//! `report.rs` the summary's tables and figures.
//!
//! The study's evaluations: `lhs` (indices 0..initial), `infill` (to
//! `evaluations`), then `nsga2` (the next `nsga2_evaluations`), each
//! planned from the finished ones only.

pub mod nsga2;
pub mod params;
pub mod pareto;
pub mod problem;
mod report;
pub mod surrogate;
pub mod swimmer;
pub mod zdt;

use super::{BaseRun, Evaluation, Plan, Study, StudyError, Task, seed_for};
use crate::body::Joint;
use crate::model::kinematics::JointSeries;
use nsga2::Nsga2Settings;
use params::{AngleForm, BoundsSettings, FourierParams};
use problem::History;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use surrogate::{Surrogate, SurrogateSettings, initial_design};
use swimmer::{Objective, SwimmerProblem};

/// The study's settings as saved in `study.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimiseSettings {
    /// Joints whose coefficients are searched (thesis: hip, pelvis–thorax,
    /// pelvic pitch).
    pub joints: Vec<String>,
    /// Two objectives, `max:<figure>` or `min:<figure>`.
    pub objectives: Vec<String>,
    /// The optimised Latin hypercube (thesis 75).
    pub initial: usize,
    /// The surrogate loop's total evaluations (thesis 225).
    pub evaluations: usize,
    /// Infill points per iteration.
    pub batch: usize,
    pub candidates: usize,
    pub local_rounds: usize,
    pub retune_every: usize,
    pub likelihood_starts: usize,
    /// The direct search: population and evaluations (0 = none).
    pub nsga2_population: usize,
    pub nsga2_evaluations: usize,
    pub form: AngleForm,
    pub mean_half_range_deg: f64,
    pub spread_factor: f64,
    pub min_half_width_deg: f64,
    /// The swimmer's speed for each kick: `base` (the base run's measured
    /// speed) or `iterate` (the speed at which the base's drag, eq. 5.1,
    /// equals the kick's mean thrust, as in ch. 5 and the thesis's ch. 7).
    pub velocity: SpeedRule,
    /// Kicks the solver calls `invalid` are kept off the fronts (folders
    /// written before the option kept them: false).
    pub reject_invalid: bool,
}

/// How the optimisation's kicks get their speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SpeedRule {
    /// The base run's measured speed (what folders written before the
    /// option did).
    #[default]
    Base,
    /// Iterated against the base's drag until it changes by < 0.003 m/s.
    Iterate,
}

impl Default for OptimiseSettings {
    fn default() -> Self {
        let s = SurrogateSettings::default();
        let n = Nsga2Settings::default();
        let b = BoundsSettings::default();
        Self {
            joints: vec!["hip".into(), "pelvis_thorax".into(), "pelvic_pitch".into()],
            objectives: swimmer::default_objectives()
                .iter()
                .map(|o| o.spec())
                .collect(),
            initial: s.initial,
            evaluations: s.evaluations,
            batch: s.batch,
            candidates: s.candidates,
            local_rounds: s.local_rounds,
            retune_every: s.retune_every,
            likelihood_starts: s.likelihood_starts,
            nsga2_population: n.population,
            nsga2_evaluations: n.evaluations,
            form: AngleForm::default(),
            mean_half_range_deg: b.mean_half_range_deg,
            spread_factor: b.spread_factor,
            min_half_width_deg: b.min_half_width_deg,
            velocity: SpeedRule::default(),
            reject_invalid: false,
        }
    }
}

/// The command line of the study (`poolside study optimise …`).
#[derive(Debug, Clone, clap::Args)]
pub struct OptimiseArgs {
    /// Joints whose mean and first two harmonic pairs are searched.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "hip,pelvis_thorax,pelvic_pitch"
    )]
    pub joints: Vec<String>,
    /// Two objectives, each max:<figure> or min:<figure> (figures of results.json).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "max:mean_thrust_n,min:mean_max_activity"
    )]
    pub objectives: Vec<String>,
    /// Points of the optimised Latin hypercube.
    #[arg(long, default_value_t = 75)]
    pub initial: usize,
    /// Total evaluations of the surrogate loop (hypercube included).
    #[arg(long, default_value_t = 225)]
    pub evaluations: usize,
    /// Infill points per iteration (kriging believer), evaluated in parallel.
    #[arg(long, default_value_t = 2)]
    pub batch: usize,
    /// Population of the direct NSGA-II search.
    #[arg(long, default_value_t = 50)]
    pub nsga2_population: usize,
    /// Evaluations of the direct NSGA-II search (0: none).
    #[arg(long, default_value_t = 5000)]
    pub nsga2_evaluations: usize,
    /// pure (thesis: the joints are their five-term series) or residual
    /// (the base's angles plus the change of their coefficients).
    #[arg(long, default_value = "pure")]
    pub form: String,
    /// Half-range of each joint's mean angle about the base's, degrees.
    #[arg(long, default_value_t = 10.0)]
    pub mean_half_range_deg: f64,
    /// Multiplier of the kick cycles' spread for the harmonic terms' bounds.
    #[arg(long, default_value_t = 1.25)]
    pub spread_factor: f64,
    /// Least distance of the base's coefficients from a bound, degrees.
    #[arg(long, default_value_t = 2.0)]
    pub min_half_width_deg: f64,
    /// Each kick's speed: iterate (against the base's drag, eq. 5.1, as the
    /// thesis did) or base (the base run's measured speed, the kick's thrust
    /// unbalanced).
    #[arg(long, default_value = "iterate")]
    pub velocity: String,
    /// Keep kicks the solver calls invalid on the fronts (by default they
    /// count as failed evaluations).
    #[arg(long)]
    pub keep_invalid: bool,
}

impl OptimiseArgs {
    /// The settings for [`OptimiseStudy::from_settings`].
    pub fn settings(&self) -> serde_json::Value {
        let d = OptimiseSettings::default();
        serde_json::json!({
            "joints": self.joints,
            "objectives": self.objectives,
            "initial": self.initial,
            "evaluations": self.evaluations,
            "batch": self.batch,
            "candidates": d.candidates,
            "local_rounds": d.local_rounds,
            "retune_every": d.retune_every,
            "likelihood_starts": d.likelihood_starts,
            "nsga2_population": self.nsga2_population,
            "nsga2_evaluations": self.nsga2_evaluations,
            "form": self.form,
            "mean_half_range_deg": self.mean_half_range_deg,
            "spread_factor": self.spread_factor,
            "min_half_width_deg": self.min_half_width_deg,
            "velocity": self.velocity,
            "reject_invalid": !self.keep_invalid,
        })
    }
}

fn joint_named(s: &str) -> Option<Joint> {
    Joint::ALL.into_iter().find(|j| j.name() == s.trim())
}

/// The study of thesis ch. 7.
pub struct OptimiseStudy {
    pub settings: OptimiseSettings,
    pub seed: u64,
    pub problem: SwimmerProblem,
    surrogate: Surrogate,
    nsga2: Nsga2Settings,
}

/// Which evaluation is which: index ranges of the phases.
#[derive(Debug, Clone, Copy)]
struct Phases {
    initial: usize,
    surrogate_end: usize,
    nsga2_end: usize,
}

impl OptimiseStudy {
    pub fn from_settings(
        settings: serde_json::Value,
        base: Arc<BaseRun>,
        seed: u64,
    ) -> Result<Self, StudyError> {
        let s: OptimiseSettings = serde_json::from_value(settings)
            .map_err(|e| StudyError::Settings(format!("optimise settings: {e}")))?;
        let joints: Vec<Joint> = s
            .joints
            .iter()
            .map(|n| {
                joint_named(n).ok_or_else(|| {
                    StudyError::Settings(format!(
                        "unknown joint '{n}' (one of {})",
                        Joint::ALL.map(|j| j.name()).join(", ")
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        let objectives: Vec<Objective> = s
            .objectives
            .iter()
            .map(|o| Objective::parse(o))
            .collect::<Result<_, _>>()
            .map_err(StudyError::Settings)?;
        if objectives.len() != 2 {
            return Err(StudyError::Settings(format!(
                "two objectives are needed (the expected hypervolume improvement is two-dimensional), got {}",
                objectives.len()
            )));
        }
        let (base_figures, _) = base.figures();
        for o in &objectives {
            if !base_figures.contains_key(&o.figure) {
                return Err(StudyError::Settings(format!(
                    "the base run has no figure '{}' (it has {})",
                    o.figure,
                    base_figures.keys().cloned().collect::<Vec<_>>().join(", ")
                )));
            }
        }
        if s.initial < 3 || s.evaluations < s.initial {
            return Err(StudyError::Settings(format!(
                "need 3 ≤ initial ({}) ≤ evaluations ({})",
                s.initial, s.evaluations
            )));
        }
        if s.nsga2_evaluations > 0 && s.nsga2_population < 4 {
            return Err(StudyError::Settings(
                "the NSGA-II population must be at least 4".into(),
            ));
        }
        if !(s.mean_half_range_deg >= 0.0 && s.spread_factor >= 0.0 && s.min_half_width_deg >= 0.0)
        {
            return Err(StudyError::Settings(
                "bounds settings must be non-negative".into(),
            ));
        }
        let bounds = BoundsSettings {
            mean_half_range_deg: s.mean_half_range_deg,
            spread_factor: s.spread_factor,
            min_half_width_deg: s.min_half_width_deg,
        };
        let params = FourierParams::from_base(&base.output, &joints, s.form, &bounds)
            .map_err(|e| StudyError::Settings(e.to_string()))?;
        let surrogate = Surrogate::new(SurrogateSettings {
            initial: s.initial,
            evaluations: s.evaluations,
            batch: s.batch.max(1),
            candidates: s.candidates,
            local_rounds: s.local_rounds,
            retune_every: s.retune_every.max(1),
            // egobox draws one extra start from entropy: 1 is refused.
            likelihood_starts: if s.likelihood_starts == 1 {
                2
            } else {
                s.likelihood_starts
            },
        });
        let nsga2 = Nsga2Settings {
            population: s.nsga2_population + s.nsga2_population % 2,
            evaluations: s.nsga2_evaluations,
            ..Default::default()
        };
        let drag = match s.velocity {
            SpeedRule::Base => None,
            SpeedRule::Iterate => Some(crate::study::tuning::Drag::from_base(
                &base,
                crate::study::tuning::AreaRule::Base,
            )?),
        };
        let reject_invalid = s.reject_invalid;
        Ok(Self {
            settings: s,
            seed,
            problem: SwimmerProblem {
                base,
                params,
                objectives,
                drag,
                reject_invalid,
            },
            surrogate,
            nsga2,
        })
    }

    fn phases(&self) -> Phases {
        Phases {
            initial: self.settings.initial,
            surrogate_end: self.settings.evaluations,
            nsga2_end: self.settings.evaluations + self.settings.nsga2_evaluations,
        }
    }

    fn task(&self, index: usize, case: &str, x: &[f64]) -> Task {
        Task {
            index,
            case: case.to_string(),
            seed: seed_for(self.seed, index),
            inputs: self.problem.inputs(x),
        }
    }

    /// The history (points, minimised objectives) of evaluations
    /// `range` (all of them finished).
    fn history(
        &self,
        by_index: &BTreeMap<usize, &Evaluation>,
        range: std::ops::Range<usize>,
    ) -> History {
        let mut h = History::default();
        for i in range {
            if let Some(e) = by_index.get(&i) {
                let x = self
                    .problem
                    .point_of(&e.inputs)
                    .unwrap_or_else(|| vec![0.5; self.problem.params.dim()]);
                h.push(x, self.problem.objectives_of(e));
            }
        }
        h
    }

    /// The surrogate's history, the NSGA-II history.
    fn histories(&self, done: &[Evaluation]) -> (History, History) {
        let by: BTreeMap<usize, &Evaluation> = done.iter().map(|e| (e.index, e)).collect();
        let p = self.phases();
        (
            self.history(&by, 0..p.surrogate_end),
            self.history(&by, p.surrogate_end..p.nsga2_end),
        )
    }

    /// The joint angles of the base and of the chosen points of the
    /// surrogate's front (most of the first objective, least of the second,
    /// the knee between), for the app to animate on the body.
    pub fn chosen_kinematics(&self, done: &[Evaluation]) -> Vec<(String, JointSeries)> {
        let mut out = vec![("base".to_string(), self.problem.params.base_angles.clone())];
        let (h, _) = self.histories(done);
        for (name, i) in report::chosen(&h) {
            out.push((name.to_string(), self.problem.params.angles(&h.x[i])));
        }
        out
    }
}

impl Study for OptimiseStudy {
    fn kind(&self) -> &'static str {
        "optimise"
    }

    fn settings_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.settings).unwrap_or(serde_json::Value::Null)
    }

    fn budget(&self) -> Option<usize> {
        Some(self.phases().nsga2_end)
    }

    fn plan(&self, done: &[Evaluation]) -> Plan {
        let p = self.phases();
        let by: BTreeMap<usize, &Evaluation> = done.iter().map(|e| (e.index, e)).collect();
        let complete = |r: std::ops::Range<usize>| r.clone().all(|i| by.contains_key(&i));
        let d = self.problem.params.dim();
        if !complete(0..p.initial) {
            let xs = initial_design(p.initial, d, self.seed);
            return Plan::Evaluate(
                xs.iter()
                    .enumerate()
                    .map(|(i, x)| self.task(i, "lhs", x))
                    .collect(),
            );
        }
        let q = self.surrogate.settings.batch;
        let mut b = p.initial;
        while b < p.surrogate_end {
            let e = (b + q).min(p.surrogate_end);
            if !complete(b..e) {
                let h = self.history(&by, 0..b);
                let xs = self.surrogate.infill(d, self.seed, &h, e - b);
                return Plan::Evaluate(
                    xs.iter()
                        .enumerate()
                        .map(|(k, x)| self.task(b + k, "infill", x))
                        .collect(),
                );
            }
            b = e;
        }
        let n = self.nsga2.population;
        let mut b = p.surrogate_end;
        while b < p.nsga2_end {
            let e = (b + n).min(p.nsga2_end);
            if !complete(b..e) {
                let h = self.history(&by, p.surrogate_end..b);
                // Its own stream of the study's seed.
                let xs = nsga2::next_generation(&self.nsga2, d, 2, self.seed ^ 0x4E53_4741, &h);
                return Plan::Evaluate(
                    xs.iter()
                        .enumerate()
                        .map(|(k, x)| self.task(b + k, "nsga2", x))
                        .collect(),
                );
            }
            b = e;
        }
        Plan::Finished
    }

    fn evaluate(&self, task: &Task) -> Evaluation {
        self.problem.solve_task(task)
    }

    fn summarise(&self, done: &[Evaluation], dir: &std::path::Path) -> Result<String, StudyError> {
        report::write(self, done, dir)
    }
}
