//! The swimmer as an optimisation problem: a point of the unit box → the
//! chosen joints' Fourier coefficients → joint angles → the base run's
//! solver input with them → a solve → two result figures by name, each
//! with its sense (maximised figures are negated: every optimiser here
//! minimises).

use super::params::FourierParams;
use super::problem::Problem;
use crate::model::chain::VelocityInput;
use crate::study::tuning::{Drag, IterationSettings, iterate_velocity_of};
use crate::study::{BaseRun, Evaluation, Task};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// One objective: a result figure ([`crate::study::figures_of`]) and
/// whether it is maximised.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Objective {
    pub figure: String,
    pub maximise: bool,
}

impl Objective {
    /// `max:mean_thrust_n`, `min:mean_max_activity` (a bare name is
    /// minimised).
    pub fn parse(s: &str) -> Result<Self, String> {
        let (sense, name) = match s.split_once(':') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => ("min", s.trim()),
        };
        let maximise = match sense {
            "max" => true,
            "min" => false,
            o => return Err(format!("objective sense must be max or min, got '{o}'")),
        };
        if name.is_empty() {
            return Err("empty objective figure".into());
        }
        Ok(Self {
            figure: name.to_string(),
            maximise,
        })
    }

    pub fn spec(&self) -> String {
        format!(
            "{}:{}",
            if self.maximise { "max" } else { "min" },
            self.figure
        )
    }

    /// The minimised value of an evaluation, if it succeeded and has the
    /// figure.
    pub fn of(&self, e: &Evaluation) -> Option<f64> {
        if e.error.is_some() {
            return None;
        }
        let v = *e.outputs.get(&self.figure)?;
        v.is_finite().then_some(if self.maximise { -v } else { v })
    }

    /// The figure's own value from a minimised one.
    pub fn natural(&self, minimised: f64) -> f64 {
        if self.maximise { -minimised } else { minimised }
    }
}

/// The default objectives of thesis ch. 7.
pub fn default_objectives() -> Vec<Objective> {
    vec![
        Objective {
            figure: "mean_thrust_n".into(),
            maximise: true,
        },
        Objective {
            figure: "mean_max_activity".into(),
            maximise: false,
        },
    ]
}

pub struct SwimmerProblem {
    pub base: Arc<BaseRun>,
    pub params: FourierParams,
    pub objectives: Vec<Objective>,
    /// `Some`: each kick's speed is iterated against the base's drag
    /// (`--velocity iterate`, as the thesis did); `None`: solved at the
    /// base run's measured speed.
    pub drag: Option<Drag>,
    /// Kicks the solver's own checks call `invalid` count as failed: kept
    /// off the fronts and imputed by the surrogate, so the search does not
    /// recommend a motion the model itself rejects.
    pub reject_invalid: bool,
}

impl SwimmerProblem {
    /// The task inputs of a point: `u_<coef>` (the unit-box value, what the
    /// study replays) and `<coef>_deg`.
    pub fn inputs(&self, x: &[f64]) -> BTreeMap<String, f64> {
        let mut m = BTreeMap::new();
        let c = self.params.coefficients(x);
        for (i, name) in self.params.names().iter().enumerate() {
            m.insert(format!("u_{name}"), x[i]);
            m.insert(format!("{name}_deg"), c[i / 5][i % 5].to_degrees());
        }
        m
    }

    /// The unit-box point of a task's inputs (`None` if one is missing).
    pub fn point_of(&self, inputs: &BTreeMap<String, f64>) -> Option<Vec<f64>> {
        self.params
            .names()
            .iter()
            .map(|n| inputs.get(&format!("u_{n}")).copied())
            .collect()
    }

    /// One evaluation of a task (its point in the inputs).
    pub fn solve_task(&self, task: &Task) -> Evaluation {
        match self.point_of(&task.inputs) {
            Some(x) => {
                let angles = self.params.angles(&x);
                let input = self.base.input_with_angles(&angles);
                let Some(drag) = &self.drag else {
                    return task.solve(&input);
                };
                let at = |v: f64, muscles: bool| {
                    let mut i = input.clone();
                    i.velocity = VelocityInput::Constant(v);
                    i.settings.muscles = muscles && input.settings.muscles;
                    i
                };
                let it = iterate_velocity_of(drag, IterationSettings::default(), |v| at(v, false));
                if !it.converged {
                    return task.failed(format!(
                        "the speed iteration: {}",
                        it.failure.unwrap_or_else(|| "not converged".into())
                    ));
                }
                let mut e = task.solve(&at(it.velocity_m_s, true));
                e.outputs
                    .insert("velocity_iterations".into(), it.iterations as f64);
                e
            }
            None => task.failed("the task has no point of the unit box (u_* inputs)"),
        }
    }

    /// The minimised objectives of an evaluation, `None` if it failed.
    pub fn objectives_of(&self, e: &Evaluation) -> Option<Vec<f64>> {
        if self.reject_invalid && e.verdict == "invalid" {
            return None;
        }
        self.objectives.iter().map(|o| o.of(e)).collect()
    }
}

impl Problem for SwimmerProblem {
    fn dim(&self) -> usize {
        self.params.dim()
    }
    fn objectives(&self) -> usize {
        self.objectives.len()
    }
    fn evaluate(&self, x: &[f64]) -> Option<Vec<f64>> {
        let task = Task {
            inputs: self.inputs(x),
            ..Default::default()
        };
        self.objectives_of(&self.solve_task(&task))
    }
}
