//! Kinematic tuning (thesis ch. 5, eq. 5.1): the base run's joint angles as
//! Fourier series of its kick frequency ([`FourierKinematics`]), their
//! harmonic amplitudes times `k` (all joints or chosen ones), and for each
//! `k` the speed the tuned kick can hold against the base run's drag.
//!
//! The drag: an equivalent drag coefficient from the base run,
//! `T̄₀ = ½ ρ V̄₀² S C_D` (eq. 5.1), with `S` the thesis's frontal area, the
//! kick amplitude times the breadth at the pelvis (`A × B`; B is the body
//! model's breadth at the hip joint). With `S` held at the base's (the
//! default, [`AreaRule::Base`]) only the product `C_D·S` enters the speed,
//! so the choice of `S` cancels; with [`AreaRule::Kick`] the area follows
//! each tuned kick's own amplitude and it does not.
//!
//! The speed: solved at a constant speed `V` (starting from the base's mean
//! speed), mean thrust `T̄(V)`, then `V ← √(2 T̄ / (ρ S C_D))`, repeated
//! until `V` changes by less than the tolerance (thesis: 0.003 m/s). The
//! thesis's update is this plain substitution (`relaxation` 1); a smaller
//! relaxation damps it, `V ← V + λ (V_drag − V)`. A tuned kick that makes
//! no positive mean thrust has no speed to hold: the record says so
//! (`converged` 0), it does not panic. The iteration's solves skip the
//! muscles (the thrust does not depend on them); the figures of the record
//! are one full solve at the converged speed.

use super::fourier::FourierKinematics;
use super::{BaseRun, Evaluation, Plan, Study, StudyError, Task, figures_of, seed_for};
use crate::body::points::{N_POINTS, PointSeries, Units};
use crate::body::{Joint, Landmark};
use crate::model::chain::{Smoothing, SolveInput, SolveOutput, VelocityInput, solve_chain};
use crate::model::kinematics::rebuild_points;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// Which frontal area `S` the speed update uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AreaRule {
    /// The base run's `A₀ × B` for every `k`: `C_D·S` is one number.
    #[default]
    Base,
    /// Each tuned kick's own amplitude times `B` (a bigger kick shows the
    /// water a bigger area).
    Kick,
}

/// Whether the hip's heave is scaled with `k` as well.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeaveRule {
    /// The heave's oscillation times `k` like the joints' (the whole
    /// body's motion scaled; at `k = 0` the body glides straight).
    #[default]
    WithK,
    /// The base's fitted heave whatever `k`.
    Base,
}

/// `k` values: a list, or the thesis's `START:STEP:END` (`0.1:0.1:2`), or
/// a comma list in a string.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum KValues {
    List(Vec<f64>),
    Spec(String),
}

impl Default for KValues {
    fn default() -> Self {
        KValues::Spec("0.8:0.05:1.2".into())
    }
}

impl KValues {
    pub fn values(&self) -> Result<Vec<f64>, StudyError> {
        let bad = |why: String| StudyError::Settings(format!("k values: {why}"));
        let v = match self {
            KValues::List(v) => v.clone(),
            KValues::Spec(s) => {
                let parts: Vec<&str> = s.split(':').map(str::trim).collect();
                let num = |x: &str| -> Result<f64, StudyError> {
                    x.parse::<f64>()
                        .map_err(|_| bad(format!("'{x}' is not a number (in '{s}')")))
                };
                match parts.len() {
                    1 => s
                        .split(',')
                        .map(|x| num(x.trim()))
                        .collect::<Result<Vec<_>, _>>()?,
                    3 => {
                        let (a, step, b) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
                        if !(step.is_finite() && step > 0.0 && b >= a) {
                            return Err(bad(format!(
                                "'{s}' needs START:STEP:END with a positive step and END ≥ START"
                            )));
                        }
                        let n = ((b - a) / step + 1e-9).floor() as usize + 1;
                        if n > 10_000 {
                            return Err(bad(format!("'{s}' makes {n} values")));
                        }
                        // Rounded so that 0.8 + 4 × 0.05 is 1, not 1.0000000000000002.
                        (0..n)
                            .map(|i| ((a + i as f64 * step) * 1e9).round() / 1e9)
                            .collect()
                    }
                    _ => return Err(bad(format!("'{s}' is neither START:STEP:END nor a list"))),
                }
            }
        };
        if v.is_empty() {
            return Err(bad("none given".into()));
        }
        if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
            return Err(bad(format!("{x} is not a finite k ≥ 0")));
        }
        Ok(v)
    }
}

/// The study's settings (`study.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuningSettings {
    /// Harmonics of the Fourier series (thesis ch. 5: five).
    pub harmonics: usize,
    pub k_values: KValues,
    /// Joints whose amplitudes are scaled (names of [`Joint::ALL`]); empty
    /// is all of them.
    pub joints: Vec<String>,
    pub tolerance_m_s: f64,
    pub max_iterations: usize,
    /// `λ` of `V ← V + λ (V_drag − V)`; 1 is the thesis's plain update.
    pub relaxation: f64,
    pub area: AreaRule,
    pub heave: HeaveRule,
}

impl Default for TuningSettings {
    fn default() -> Self {
        Self {
            harmonics: 5,
            k_values: KValues::default(),
            joints: Vec::new(),
            tolerance_m_s: 0.003,
            max_iterations: 30,
            relaxation: 1.0,
            area: AreaRule::Base,
            heave: HeaveRule::WithK,
        }
    }
}

/// `poolside study tuning` options.
#[derive(Debug, Clone, clap::Args)]
pub struct TuningArgs {
    /// Harmonics of the Fourier series of each joint angle (thesis: 5).
    #[arg(long, default_value_t = 5)]
    pub harmonics: usize,
    /// Amplitude factors: START:STEP:END (the thesis's 0.1:0.1:2) or a
    /// comma list.
    #[arg(long = "k", default_value = "0.8:0.05:1.2")]
    pub k: String,
    /// Joints whose amplitudes are scaled, comma separated (ankle, knee,
    /// hip, pelvis_thorax, pelvic_pitch, shoulder, wrist); default all.
    #[arg(long, value_delimiter = ',')]
    pub joints: Vec<String>,
    /// The velocity iteration stops when the speed changes by less (m/s).
    #[arg(long, default_value_t = 0.003)]
    pub tolerance_m_s: f64,
    /// Iterations before a speed is reported as not converged.
    #[arg(long, default_value_t = 30)]
    pub max_iterations: usize,
    /// Relaxation of the speed update (1: the thesis's plain update).
    #[arg(long, default_value_t = 1.0)]
    pub relaxation: f64,
    /// Frontal area of the drag: `base` (the base run's A×B for every k)
    /// or `kick` (each tuned kick's amplitude × B).
    #[arg(long, default_value = "base")]
    pub area: String,
    /// The hip's heave: `with_k` (scaled like the joints) or `base`.
    #[arg(long, default_value = "with_k")]
    pub heave: String,
}

impl TuningArgs {
    /// The settings as `from_settings` takes them (bad values are reported
    /// there).
    pub fn settings(&self) -> serde_json::Value {
        serde_json::json!({
            "harmonics": self.harmonics,
            "k_values": self.k,
            "joints": self.joints,
            "tolerance_m_s": self.tolerance_m_s,
            "max_iterations": self.max_iterations,
            "relaxation": self.relaxation,
            "area": self.area,
            "heave": self.heave,
        })
    }
}

/// The base run's drag (eq. 5.1).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Drag {
    pub rho_kg_m3: f64,
    /// The base's mean thrust (solved with its measured speed), N.
    pub base_thrust_n: f64,
    pub base_velocity_m_s: f64,
    pub base_amplitude_m: f64,
    /// The body's breadth at the hip joint (the pelvis), m.
    pub breadth_m: f64,
    /// `S = A₀ × B`, m².
    pub area_m2: f64,
    pub drag_coefficient: f64,
    pub rule: AreaRule,
}

impl Drag {
    pub fn from_base(base: &BaseRun, rule: AreaRule) -> Result<Self, StudyError> {
        let out = &base.output;
        let thrust = out.lighthill.mean_thrust_n;
        let v = out.mean_velocity_m_s.unwrap_or(f64::NAN);
        let a = out.kick_amplitude_m.unwrap_or(f64::NAN);
        if !(thrust.is_finite() && thrust > 0.0 && v.is_finite() && v > 0.0) {
            return Err(StudyError::Settings(format!(
                "the base run needs a positive mean thrust and speed for a drag coefficient (T̄ {thrust:.2} N, V̄ {v:.3} m/s)"
            )));
        }
        if !(a.is_finite() && a > 0.0) {
            return Err(StudyError::Settings(
                "the base run has no kick amplitude for the frontal area".into(),
            ));
        }
        let body = base.input.body.strip_body(&out.lengths, out.height_m);
        // `joint_a_m` runs toe tip, ankle, knee, hip, …: the hip is the fourth.
        let hip = body.joint_a_m[3];
        let breadth_m = base.input.body.depth_at(hip, &body.joint_a_m, out.height_m);
        if !(breadth_m.is_finite() && breadth_m > 0.0) {
            return Err(StudyError::Settings(
                "the body model has no breadth at the hip".into(),
            ));
        }
        let rho = base.input.settings.rho_kg_m3;
        let area_m2 = a * breadth_m;
        Ok(Self {
            rho_kg_m3: rho,
            base_thrust_n: thrust,
            base_velocity_m_s: v,
            base_amplitude_m: a,
            breadth_m,
            area_m2,
            drag_coefficient: 2.0 * thrust / (rho * v * v * area_m2),
            rule,
        })
    }

    /// `S` for a kick of `amplitude_m`.
    pub fn area_for(&self, amplitude_m: Option<f64>) -> f64 {
        match (self.rule, amplitude_m) {
            (AreaRule::Kick, Some(a)) if a.is_finite() && a > 0.0 => a * self.breadth_m,
            (AreaRule::Kick, _) => f64::NAN,
            (AreaRule::Base, _) => self.area_m2,
        }
    }

    /// The speed whose drag equals `thrust_n`; `None` for no positive thrust
    /// (or no area).
    pub fn velocity_for(&self, thrust_n: f64, amplitude_m: Option<f64>) -> Option<f64> {
        let s = self.area_for(amplitude_m);
        let v = (2.0 * thrust_n / (self.rho_kg_m3 * s * self.drag_coefficient)).sqrt();
        (thrust_n > 0.0 && v.is_finite()).then_some(v)
    }
}

/// The solver input for the Fourier kinematics at a constant speed: the
/// points rebuilt (§4.4) from the base's mean segment lengths, the series'
/// angles and hip height at the base's frame times, and the base's hip
/// progress along the pool (which the solver replaces by the speed's
/// displacement anyway); in metres, not smoothed again. Like
/// [`BaseRun::input_with_angles`] but with the hip's height from the series
/// as well.
pub fn tuned_input(
    base: &BaseRun,
    kin: &FourierKinematics,
    velocity_m_s: f64,
    muscles: bool,
) -> SolveInput {
    let out = &base.output;
    let t = &out.points.t_s;
    let angles = kin.joint_series(t);
    let mut k = PointSeries::new(Units::Metres);
    for (i, a) in angles.angles.iter().enumerate() {
        let x = out
            .rebuilt
            .get(i)
            .map(|p| p[Landmark::Hip.index()][0])
            .unwrap_or(0.0);
        let hip = [x, kin.hip_z_m(t[i])];
        k.push(t[i], rebuild_points(hip, a, &out.lengths), [1.0; N_POINTS]);
    }
    let mut input = base.input.clone();
    input.kinematics = k;
    input.velocity = VelocityInput::Constant(velocity_m_s);
    input.settings.px_per_m = None;
    input.settings.smoothing = Smoothing::None;
    input.settings.muscles = muscles && base.input.settings.muscles;
    input.settings.keep_problems = false;
    input
}

/// One step of the velocity iteration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterationStep {
    pub velocity_m_s: f64,
    pub mean_thrust_n: f64,
    pub kick_amplitude_m: Option<f64>,
    /// The speed whose drag is this thrust.
    pub drag_velocity_m_s: Option<f64>,
}

/// The outcome of the velocity iteration (data, whatever happened).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VelocityIteration {
    /// The converged speed, or the last one tried.
    pub velocity_m_s: f64,
    pub iterations: usize,
    pub converged: bool,
    /// The last update's change of speed, m/s.
    pub velocity_change_m_s: f64,
    pub steps: Vec<IterationStep>,
    /// Why it stopped without converging.
    pub failure: Option<String>,
}

/// Iteration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationSettings {
    pub tolerance_m_s: f64,
    pub max_iterations: usize,
    pub relaxation: f64,
}

impl Default for IterationSettings {
    fn default() -> Self {
        Self {
            tolerance_m_s: 0.003,
            max_iterations: 30,
            relaxation: 1.0,
        }
    }
}

/// The thesis's iteration from the base's mean speed (module docs).
pub fn iterate_velocity(
    base: &BaseRun,
    kin: &FourierKinematics,
    drag: &Drag,
    s: IterationSettings,
) -> VelocityIteration {
    iterate_velocity_of(drag, s, |v| tuned_input(base, kin, v, false))
}

/// The same iteration for any kinematics: `input_at(v)` is the solver
/// input at the constant speed `v` (muscles off: the thrust is Lighthill's,
/// from the kinematics and the speed alone). Also the optimisation's
/// `--velocity iterate` (thesis §7.2: "estimated in the same manner as
/// described in Chapter 5").
pub fn iterate_velocity_of(
    drag: &Drag,
    s: IterationSettings,
    input_at: impl Fn(f64) -> SolveInput,
) -> VelocityIteration {
    let mut v = drag.base_velocity_m_s;
    let mut it = VelocityIteration {
        velocity_m_s: v,
        iterations: 0,
        converged: false,
        velocity_change_m_s: f64::NAN,
        steps: Vec::new(),
        failure: None,
    };
    for i in 1..=s.max_iterations {
        it.iterations = i;
        let out = match solve_chain(&input_at(v)) {
            Ok(o) => o,
            Err(e) => {
                it.failure = Some(format!("the solve at {v:.4} m/s failed: {e}"));
                return it;
            }
        };
        let thrust = out.lighthill.mean_thrust_n;
        let target = drag.velocity_for(thrust, out.kick_amplitude_m);
        it.steps.push(IterationStep {
            velocity_m_s: v,
            mean_thrust_n: thrust,
            kick_amplitude_m: out.kick_amplitude_m,
            drag_velocity_m_s: target,
        });
        let Some(target) = target else {
            it.failure = Some(format!(
                "no positive mean thrust at {v:.4} m/s (T̄ = {thrust:.2} N): no speed the kick can hold against drag"
            ));
            return it;
        };
        let next = v + s.relaxation * (target - v);
        it.velocity_change_m_s = next - v;
        v = next;
        it.velocity_m_s = v;
        if it.velocity_change_m_s.abs() < s.tolerance_m_s {
            it.converged = true;
            return it;
        }
    }
    it.failure = Some(format!(
        "not converged in {} iterations (last change {:.4} m/s)",
        s.max_iterations, it.velocity_change_m_s
    ));
    it
}

/// The tuned kinematics and its speed, solved in full at that speed.
#[derive(Debug, Clone)]
pub struct TunedRun {
    pub k: f64,
    pub kinematics: FourierKinematics,
    pub iteration: VelocityIteration,
    /// The full solve (muscles included) at the iteration's speed.
    pub output: Result<SolveOutput, String>,
}

/// The kinematic tuning study (`tuning`).
pub struct TuningStudy {
    base: Arc<BaseRun>,
    settings: TuningSettings,
    k_values: Vec<f64>,
    joints: Vec<Joint>,
    fourier: FourierKinematics,
    /// Table 7.1's two-harmonic fit, for the summary.
    fourier_two: Option<FourierKinematics>,
    drag: Drag,
    seed: u64,
}

impl TuningStudy {
    pub fn from_settings(
        settings: serde_json::Value,
        base: Arc<BaseRun>,
        seed: u64,
    ) -> Result<Self, StudyError> {
        let settings: TuningSettings = serde_json::from_value(settings)
            .map_err(|e| StudyError::Settings(format!("tuning settings: {e}")))?;
        Self::new(settings, base, seed)
    }

    pub fn new(
        settings: TuningSettings,
        base: Arc<BaseRun>,
        seed: u64,
    ) -> Result<Self, StudyError> {
        let k_values = settings.k_values.values()?;
        let joints = if settings.joints.is_empty() {
            Joint::ALL.to_vec()
        } else {
            settings
                .joints
                .iter()
                .map(|n| {
                    Joint::ALL
                        .into_iter()
                        .find(|j| j.name() == n.as_str())
                        .ok_or_else(|| {
                            StudyError::Settings(format!(
                                "unknown joint '{n}' (expected {})",
                                Joint::ALL.map(|j| j.name()).join(", ")
                            ))
                        })
                })
                .collect::<Result<Vec<_>, _>>()?
        };
        if !(settings.tolerance_m_s.is_finite() && settings.tolerance_m_s > 0.0) {
            return Err(StudyError::Settings(format!(
                "tolerance_m_s must be positive, got {}",
                settings.tolerance_m_s
            )));
        }
        if settings.max_iterations == 0 {
            return Err(StudyError::Settings(
                "max_iterations must be at least 1".into(),
            ));
        }
        if !(settings.relaxation > 0.0 && settings.relaxation <= 1.0) {
            return Err(StudyError::Settings(format!(
                "relaxation must be in (0, 1], got {}",
                settings.relaxation
            )));
        }
        let fourier = FourierKinematics::fit(&base, settings.harmonics)?;
        let fourier_two = FourierKinematics::fit(&base, 2).ok();
        let drag = Drag::from_base(&base, settings.area)?;
        let mut settings = settings;
        // Saved explicitly, so a resumed study plans the same k values.
        settings.k_values = KValues::List(k_values.clone());
        settings.joints = joints.iter().map(|j| j.name().to_string()).collect();
        Ok(Self {
            base,
            settings,
            k_values,
            joints,
            fourier,
            fourier_two,
            drag,
            seed,
        })
    }

    pub fn fourier(&self) -> &FourierKinematics {
        &self.fourier
    }

    pub fn drag(&self) -> &Drag {
        &self.drag
    }

    pub fn k_values(&self) -> &[f64] {
        &self.k_values
    }

    /// The base's Fourier kinematics with amplitudes times `k`.
    pub fn kinematics_for(&self, k: f64) -> FourierKinematics {
        let kin = self.fourier.scaled(k, &self.joints);
        match self.settings.heave {
            HeaveRule::WithK => kin.with_heave_scaled(k),
            HeaveRule::Base => kin,
        }
    }

    /// Tuned kinematics, its speed and its full solve.
    pub fn tune(&self, k: f64) -> TunedRun {
        let kinematics = self.kinematics_for(k);
        let iteration = iterate_velocity(
            &self.base,
            &kinematics,
            &self.drag,
            IterationSettings {
                tolerance_m_s: self.settings.tolerance_m_s,
                max_iterations: self.settings.max_iterations,
                relaxation: self.settings.relaxation,
            },
        );
        let v = iteration.velocity_m_s;
        let output = if v.is_finite() && v > 0.0 {
            solve_chain(&tuned_input(&self.base, &kinematics, v, true)).map_err(|e| e.to_string())
        } else {
            Err(format!("no speed to solve at ({v} m/s)"))
        };
        TunedRun {
            k,
            kinematics,
            iteration,
            output,
        }
    }

    fn case(k: f64) -> String {
        format!("k={k:.2}")
    }
}

/// The figures drawn against `k`: (key, label).
const PANELS: [(&str, &str); 8] = [
    ("mean_thrust_n", "mean thrust [N]"),
    ("velocity_m_s", "velocity V [m/s]"),
    ("work_out_j", "work out W_O [J]"),
    ("muscle_work_j", "muscle work W_M [J]"),
    ("propulsive_efficiency", "propulsive efficiency η_P"),
    ("strouhal", "Strouhal number St"),
    ("mean_max_activity", "mean max activity"),
    ("kick_amplitude_m", "kick amplitude A [m]"),
];

/// The columns of `tuning.csv` after `k`.
const COLUMNS: [&str; 12] = [
    "converged",
    "iterations",
    "velocity_m_s",
    "velocity_change_m_s",
    "mean_thrust_n",
    "work_out_j",
    "muscle_work_j",
    "propulsive_efficiency",
    "strouhal",
    "mean_max_activity",
    "kick_amplitude_m",
    "kick_frequency_hz",
];

impl Study for TuningStudy {
    fn kind(&self) -> &'static str {
        "tuning"
    }

    fn settings_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.settings).unwrap_or(serde_json::Value::Null)
    }

    fn budget(&self) -> Option<usize> {
        Some(self.k_values.len())
    }

    fn plan(&self, done: &[Evaluation]) -> Plan {
        let tasks: Vec<Task> = self
            .k_values
            .iter()
            .enumerate()
            .filter(|(i, _)| !done.iter().any(|e| e.index == *i))
            .map(|(index, &k)| Task {
                index,
                case: Self::case(k),
                seed: seed_for(self.seed, index),
                inputs: [("k".to_string(), k)].into_iter().collect(),
            })
            .collect();
        if tasks.is_empty() {
            Plan::Finished
        } else {
            Plan::Evaluate(tasks)
        }
    }

    fn evaluate(&self, task: &Task) -> Evaluation {
        let t0 = std::time::Instant::now();
        let Some(&k) = task.inputs.get("k") else {
            return task.failed("the task has no input 'k'");
        };
        if !(k.is_finite() && k >= 0.0) {
            return task.failed(format!("k = {k} is not a finite k ≥ 0"));
        }
        let run = self.tune(k);
        let mut e = Evaluation {
            index: task.index,
            case: task.case.clone(),
            seed: task.seed,
            inputs: task.inputs.clone(),
            ..Default::default()
        };
        match &run.output {
            Ok(out) => {
                let (f, v) = figures_of(out);
                e.outputs = f;
                e.verdict = v;
            }
            Err(err) => e.error = Some(err.clone()),
        }
        let it = &run.iteration;
        let o = &mut e.outputs;
        o.insert("velocity_m_s".into(), it.velocity_m_s);
        o.insert("iterations".into(), it.iterations as f64);
        o.insert("converged".into(), if it.converged { 1.0 } else { 0.0 });
        if it.velocity_change_m_s.is_finite() {
            o.insert("velocity_change_m_s".into(), it.velocity_change_m_s);
        }
        o.insert("drag_coefficient".into(), self.drag.drag_coefficient);
        let s = self
            .drag
            .area_for(run.output.as_ref().ok().and_then(|o| o.kick_amplitude_m));
        if s.is_finite() {
            o.insert("frontal_area_m2".into(), s);
        }
        if let (Some(why), None) = (&it.failure, &e.error) {
            // Not converging is data; the reason goes with the record.
            e.error = Some(format!("velocity iteration: {why}"));
        }
        e.seconds = t0.elapsed().as_secs_f64();
        e
    }

    fn summarise(&self, done: &[Evaluation], dir: &Path) -> Result<String, StudyError> {
        let io = |path: &Path, source: std::io::Error| StudyError::Io {
            path: path.to_path_buf(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let mut rows: Vec<&Evaluation> = done.iter().collect();
        rows.sort_by(|a, b| {
            let k = |e: &Evaluation| e.inputs.get("k").copied().unwrap_or(f64::NAN);
            k(a).total_cmp(&k(b))
        });
        // tuning.csv
        let mut csv = String::from("k");
        for c in COLUMNS {
            csv.push(',');
            csv.push_str(c);
        }
        csv.push_str(",verdict,error\n");
        for e in &rows {
            csv.push_str(&fmt_num(e.inputs.get("k").copied()));
            for c in COLUMNS {
                csv.push(',');
                csv.push_str(&fmt_num(e.outputs.get(c).copied()));
            }
            csv.push_str(&format!(
                ",{},\"{}\"\n",
                e.verdict,
                e.error.clone().unwrap_or_default().replace('"', "'")
            ));
        }
        let p = dir.join("tuning.csv");
        std::fs::write(&p, &csv).map_err(|e| io(&p, e))?;
        // goodness_of_fit.csv
        let mut gof = String::from("series,harmonics,r_squared,rms,sd\n");
        for f in std::iter::once(&self.fourier).chain(self.fourier_two.as_ref()) {
            for (n, q) in &f.quality {
                gof.push_str(&format!(
                    "{n},{},{:.6},{:.6},{:.6}\n",
                    f.harmonics, q.r_squared, q.rms, q.sd
                ));
            }
        }
        let p = dir.join("goodness_of_fit.csv");
        std::fs::write(&p, &gof).map_err(|e| io(&p, e))?;
        let p = dir.join("fourier.json");
        let json = serde_json::to_string_pretty(&self.fourier).unwrap_or_default();
        std::fs::write(&p, json).map_err(|e| io(&p, e))?;
        // Figures.
        let panels: Vec<Panel> = PANELS
            .iter()
            .map(|(key, label)| Panel {
                label: label.to_string(),
                points: rows
                    .iter()
                    .filter_map(|e| {
                        let k = *e.inputs.get("k")?;
                        let y = *e.outputs.get(*key)?;
                        let ok = e.outputs.get("converged").copied() == Some(1.0);
                        y.is_finite().then_some((k, y, ok))
                    })
                    .collect(),
            })
            .collect();
        let title = format!(
            "Kinematic tuning: {} (amplitudes of {} × k, {} harmonics)",
            self.base.output.source,
            if self.joints.len() == Joint::ALL.len() {
                "all joints".to_string()
            } else {
                self.joints
                    .iter()
                    .map(|j| j.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            },
            self.fourier.harmonics
        );
        let figures = write_figures(dir, "tuning", &title, &panels).map_err(StudyError::Store)?;
        // summary.md
        let d = &self.drag;
        let (bf, _) = self.base.figures();
        let mut md = String::from("# Kinematic tuning (thesis ch. 5, eq. 5.1)\n\n");
        md.push_str(&format!(
            "Base: {}; {} evaluations of {} planned.\n\n",
            self.base.output.source,
            done.len(),
            self.k_values.len()
        ));
        md.push_str(&format!(
            "Drag (eq. 5.1): T̄₀ = {:.2} N at V̄₀ = {:.3} m/s (the base solved with its measured speed), ρ = {:.0} kg/m³, S = A₀ × B = {:.3} m × {:.3} m = {:.4} m², C_D = {:.3} (C_D·S = {:.4} m²); area rule `{:?}`, heave `{:?}`; iteration tolerance {} m/s, at most {} iterations, relaxation {}.\n\n",
            d.base_thrust_n,
            d.base_velocity_m_s,
            d.rho_kg_m3,
            d.base_amplitude_m,
            d.breadth_m,
            d.area_m2,
            d.drag_coefficient,
            d.drag_coefficient * d.area_m2,
            d.rule,
            self.settings.heave,
            self.settings.tolerance_m_s,
            self.settings.max_iterations,
            self.settings.relaxation
        ));
        md.push_str("## Goodness of fit (thesis Table 7.1 form)\n\n");
        md.push_str(&self.fourier.quality_table_md());
        if let Some(f2) = &self.fourier_two {
            md.push_str("\nWith two harmonics (Table 7.1's choice):\n\n");
            md.push_str(&f2.quality_table_md());
        }
        md.push_str("\n## Results against k\n\n");
        md.push_str("| k | conv. | iter. | V [m/s] | ΔV [m/s] | T̄ [N] | W_O [J] | W_M [J] | η_P | St | activity | A [m] |\n");
        md.push_str("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        let cell = |e: &Evaluation, key: &str, dp: usize| -> String {
            e.outputs
                .get(key)
                .map(|x| format!("{x:.dp$}"))
                .unwrap_or_else(|| "–".into())
        };
        for e in &rows {
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                fmt_num(e.inputs.get("k").copied()),
                cell(e, "converged", 0),
                cell(e, "iterations", 0),
                cell(e, "velocity_m_s", 3),
                cell(e, "velocity_change_m_s", 4),
                cell(e, "mean_thrust_n", 1),
                cell(e, "work_out_j", 1),
                cell(e, "muscle_work_j", 1),
                cell(e, "propulsive_efficiency", 3),
                cell(e, "strouhal", 3),
                cell(e, "mean_max_activity", 3),
                cell(e, "kick_amplitude_m", 3),
            ));
        }
        let g = |k: &str| bf.get(k).map(|x| format!("{x:.3}")).unwrap_or("–".into());
        md.push_str(&format!(
            "\nThe base run itself (measured speed): V̄ {} m/s, T̄ {} N, W_O {} J, W_M {} J, η_P {}, St {}, activity {}.\n",
            g("mean_velocity_m_s"),
            g("mean_thrust_n"),
            g("work_out_j"),
            g("muscle_work_j"),
            g("propulsive_efficiency"),
            g("strouhal"),
            g("mean_max_activity")
        ));
        let failed: Vec<String> = rows
            .iter()
            .filter_map(|e| {
                e.error.as_ref().map(|x| {
                    format!(
                        "- {}: {x}",
                        Self::case(e.inputs.get("k").copied().unwrap_or(f64::NAN))
                    )
                })
            })
            .collect();
        if !failed.is_empty() {
            md.push_str("\n## Not converged or failed\n\n");
            md.push_str(&failed.join("\n"));
            md.push('\n');
        }
        md.push_str("\nFiles: `tuning.csv`, `goodness_of_fit.csv`, `fourier.json`");
        for f in &figures {
            if let Some(n) = f.file_name() {
                md.push_str(&format!(", `{}`", n.to_string_lossy()));
            }
        }
        md.push_str(".\n");
        let p = dir.join("summary.md");
        std::fs::write(&p, &md).map_err(|e| io(&p, e))?;
        Ok(md)
    }
}

fn fmt_num(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v}"),
        _ => String::new(),
    }
}

/// One panel of the figure: label and (k, value, converged) points.
#[derive(Debug, Clone)]
pub struct Panel {
    pub label: String,
    pub points: Vec<(f64, f64, bool)>,
}

use crate::plot_font::FONT;

/// `<name>.png` and `<name>.svg`: one panel per figure against `k`,
/// converged points blue, the others red.
pub fn write_figures(
    dir: &Path,
    name: &str,
    title: &str,
    panels: &[Panel],
) -> Result<Vec<std::path::PathBuf>, String> {
    use plotters::prelude::*;
    crate::plot_font::register();
    const SIZE: (u32, u32) = (2400, 1300);
    let png = dir.join(format!("{name}.png"));
    let svg = dir.join(format!("{name}.svg"));
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        draw_panels(&root, title, panels).map_err(|e| format!("{}: {e}", png.display()))?;
        root.present()
            .map_err(|e| format!("{}: {e}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        draw_panels(&root, title, panels).map_err(|e| format!("{}: {e}", svg.display()))?;
        root.present()
            .map_err(|e| format!("{}: {e}", svg.display()))?;
    }
    Ok(vec![png, svg])
}

fn draw_panels<DB: plotters::prelude::DrawingBackend>(
    root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    panels: &[Panel],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    use plotters::prelude::*;
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(70);
    top.draw(&Text::new(
        title.to_string(),
        (30, 18),
        (FONT, 34).into_font().color(&BLACK),
    ))
    .map_err(e)?;
    let cols = 4;
    let rows = panels.len().div_ceil(cols).max(1);
    let areas = body.split_evenly((rows, cols));
    let blue = RGBColor(31, 100, 180);
    let red = RGBColor(200, 40, 40);
    for (area, p) in areas.iter().zip(panels) {
        let xs = p.points.iter().map(|q| q.0);
        let ys = p.points.iter().map(|q| q.1);
        let (mut x0, mut x1) = (
            xs.clone().fold(f64::INFINITY, f64::min),
            xs.fold(f64::NEG_INFINITY, f64::max),
        );
        let (mut y0, mut y1) = (
            ys.clone().fold(f64::INFINITY, f64::min),
            ys.fold(f64::NEG_INFINITY, f64::max),
        );
        if !(x0.is_finite() && x1.is_finite()) {
            (x0, x1) = (0.0, 1.0);
        }
        if !(y0.is_finite() && y1.is_finite()) {
            (y0, y1) = (0.0, 1.0);
        }
        let pad = |a: f64, b: f64| {
            let d = if b > a {
                0.08 * (b - a)
            } else {
                0.05 * a.abs().max(1e-3)
            };
            (a - d, b + d)
        };
        let (x0, x1) = pad(x0, x1);
        let (y0, y1) = pad(y0, y1);
        let mut chart = ChartBuilder::on(area)
            .caption(p.label.as_str(), (FONT, 28))
            .margin(18)
            .x_label_area_size(55)
            .y_label_area_size(100)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("k")
            .label_style((FONT, 20))
            .axis_desc_style((FONT, 22))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                p.points.iter().map(|q| (q.0, q.1)),
                blue.stroke_width(3),
            ))
            .map_err(e)?;
        chart
            .draw_series(p.points.iter().map(|q| {
                Circle::new(
                    (q.0, q.1),
                    7,
                    if q.2 { blue.filled() } else { red.filled() },
                )
            }))
            .map_err(e)?;
    }
    Ok(())
}
