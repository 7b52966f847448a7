//! The uncertainty of a run's headline figures (issue 16, point 3): after
//! the main solve, N repetitions of the chain with its inputs perturbed by
//! the errors the measurement is known to carry, each figure's SD and its
//! 2.5 / 97.5 % quantiles over them. Written into `results.json`
//! (`uncertainty`, [`Uncertainty`]) so the feedback screen and the exports
//! show `39.8 ± 0.6 N`.
//!
//! The sources and the σ chosen (all in [`UncertaintySettings`]):
//!
//! - **tracking**: each point of each frame moved by a normal error of
//!   σ_px = `tracking_base_px` / max(confidence, `min_confidence`) in each
//!   image axis, independently. The base, 0.3 px, is the tracker's own
//!   measured error on the virtual swimmer's film (docs/validation-thrust.md:
//!   0.23 px RMS blurred, 0.31–0.36 px sharp, all markers); confidence 1 is a
//!   marker found where predicted with its full area, so it gets the base;
//!   a point flagged at [`LOW_CONFIDENCE`](crate::body::points::LOW_CONFIDENCE)
//!   (0.5) twice it; a coasted or filled point (confidence 0) the floor's
//!   3 px, about the coasting errors the tracker's occlusion test measured
//!   (0.2–5.6 px). Points in metres (a digitised or simulated input) are
//!   moved by σ_px / px-per-m, with the run's scale or, without one,
//!   `metres_px_per_m` (200 px/m: a 640 px frame over 3.2 m of pool).
//! - **pixel scale** (the calibration that matters for kinematics): the
//!   scale comes from the athlete's height (toe-to-shoulder length as a
//!   fixed share of the stature) unless given; one relative error per
//!   repetition, σ 1 % (`pixel_scale_rel`: the spread of that share between
//!   adults of one height in anthropometric tables is of this order).
//!   The force blocks' calibration (`run::calibration`, the gains' SD)
//!   enters no headline figure: thrust is Lighthill's, from the kinematics
//!   and the tow-line speed, and the muscles are driven by the same; so it
//!   is not a source here.
//! - **velocity**: the tow-line encoder's speed scaled by one relative
//!   error per repetition, σ 0.5 % (`velocity_scale_rel`: the reel's
//!   circumference, 0.3142 m, known to about ±1.5 mm, and the line's
//!   stretch), plus white noise of σ 0.001 m/s on each sample
//!   (`velocity_noise_m_s`: the measured RMS of the recorded speed against
//!   the virtual swimmer, docs/validation.md, 0.00099 m/s).
//!
//! Every repetition draws from `Rng::new(seed_for(seed, i))` (streams
//! forked per source), so the result is the same bit for bit on every
//! machine and in any order; repetitions run in parallel with rayon.
//!
//! Time (measured, `tests/study_uncertainty.rs` prints it): one solve of a
//! 10-kick run is 60–240 ms in release, so the default N = 20 is 1.2–5 s
//! on one core. It runs after the main result is written and shown (the
//! app's queue announces the result first, `solve_run::queue_job_then`),
//! and gives way to a solve waiting in the queue, stating the N it reached.

use super::{BaseRun, Task, seed_for};
use crate::body::points::Units;
use crate::model::chain::{SolveInput, VelocityInput};
use crate::rng::Rng;
use crate::run::results::{FigureSpread, Results, Uncertainty, UncertaintySource};
use crate::solve_run::queue::{Job, JobContext, JobOutcome};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The figures whose spread is kept: every headline figure of the screens
/// (`run::results::Figure::HEADLINE`) and mean velocity.
pub const HEADLINE_KEYS: [&str; 11] = [
    "mean_thrust_n",
    "mean_velocity_m_s",
    "work_out_j",
    "muscle_work_j",
    "propulsive_efficiency",
    "mean_max_activity",
    "strouhal",
    "kick_frequency_hz",
    "peak_thrust_n",
    "kick_amplitude_m",
    "cost_of_transport_j_per_m",
];

/// The Monte Carlo's size, seed and σ of every source (see the module's
/// text for where each default comes from). Missing fields take defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct UncertaintySettings {
    /// Repetitions.
    pub n: usize,
    pub seed: u64,
    /// σ of a point tracked with confidence 1, px.
    pub tracking_base_px: f64,
    /// Confidences below this count as this (caps σ at base / floor).
    pub min_confidence: f64,
    /// Pixels per metre for metre points without a scale of their own.
    pub metres_px_per_m: f64,
    /// Relative σ of the pixel scale.
    pub pixel_scale_rel: f64,
    /// Relative σ of the tow-line speed's scale.
    pub velocity_scale_rel: f64,
    /// σ of each tow-line speed sample, m/s.
    pub velocity_noise_m_s: f64,
    /// Worker threads (None: rayon's pool, every core).
    pub threads: Option<usize>,
}

impl Default for UncertaintySettings {
    fn default() -> Self {
        Self {
            n: 20,
            seed: 16,
            tracking_base_px: 0.3,
            min_confidence: 0.1,
            metres_px_per_m: 200.0,
            pixel_scale_rel: 0.01,
            velocity_scale_rel: 0.005,
            velocity_noise_m_s: 0.001,
            threads: None,
        }
    }
}

impl UncertaintySettings {
    /// Every σ zero (the perturbed solves are the base's own).
    pub fn zero() -> Self {
        Self {
            tracking_base_px: 0.0,
            pixel_scale_rel: 0.0,
            velocity_scale_rel: 0.0,
            velocity_noise_m_s: 0.0,
            ..Self::default()
        }
    }

    /// Every σ times `k`.
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            tracking_base_px: self.tracking_base_px * k,
            pixel_scale_rel: self.pixel_scale_rel * k,
            velocity_scale_rel: self.velocity_scale_rel * k,
            velocity_noise_m_s: self.velocity_noise_m_s * k,
            ..self.clone()
        }
    }

    fn sources(&self) -> Vec<UncertaintySource> {
        let s = |name: &str, sigma: f64, unit: &str, model: String| UncertaintySource {
            name: name.into(),
            sigma,
            unit: unit.into(),
            model,
        };
        vec![
            s(
                "tracking",
                self.tracking_base_px,
                "px",
                format!(
                    "each point and frame, each axis: normal, σ = {} px / max(confidence, {})",
                    self.tracking_base_px, self.min_confidence
                ),
            ),
            s(
                "pixel_scale",
                self.pixel_scale_rel,
                "relative",
                "one scale error per repetition (px per m × (1 + σ·z))".into(),
            ),
            s(
                "velocity_scale",
                self.velocity_scale_rel,
                "relative",
                "one tow-line speed scale error per repetition".into(),
            ),
            s(
                "velocity_noise",
                self.velocity_noise_m_s,
                "m/s",
                "white noise on each tow-line speed sample".into(),
            ),
        ]
    }
}

/// The solver input of repetition `seed`: the base's input with every
/// source drawn once (streams 1–3 of `Rng::new(seed)`: points, scale,
/// velocity).
pub fn perturbed_input(base: &BaseRun, s: &UncertaintySettings, seed: u64) -> SolveInput {
    let rng = Rng::new(seed);
    let (mut r_pts, mut r_scale, mut r_vel) = (rng.fork(1), rng.fork(2), rng.fork(3));
    let mut input = base.input.clone();
    let k = &mut input.kinematics;
    // σ in the points' own units.
    let px_to_units = match k.units {
        Units::Pixels { .. } => 1.0,
        Units::Metres => {
            1.0 / base
                .output
                .px_per_m
                .filter(|x| x.is_finite() && *x > 0.0)
                .unwrap_or(s.metres_px_per_m)
        }
    };
    for (pts, conf) in k.points.iter_mut().zip(&k.confidence) {
        for (p, &c) in pts.iter_mut().zip(conf) {
            let sigma = s.tracking_base_px / c.max(s.min_confidence) * px_to_units;
            for x in p.iter_mut() {
                let z = r_pts.normal();
                if x.is_finite() {
                    *x += sigma * z;
                }
            }
        }
    }
    let scale = 1.0 + s.pixel_scale_rel * r_scale.normal();
    match k.units {
        Units::Pixels { px_per_m: own } => {
            if let Some(px) = input
                .settings
                .px_per_m
                .or(own)
                .or(base.output.px_per_m)
                .filter(|x| x.is_finite() && *x > 0.0)
            {
                input.settings.px_per_m = Some(px * scale);
            }
        }
        Units::Metres => {
            // A scale error of the image: metres = pixels / scale.
            for pts in k.points.iter_mut() {
                for p in pts.iter_mut() {
                    for x in p.iter_mut() {
                        *x /= scale;
                    }
                }
            }
        }
    }
    let v_scale = 1.0 + s.velocity_scale_rel * r_vel.normal();
    match &mut input.velocity {
        VelocityInput::Constant(v) => *v *= v_scale,
        VelocityInput::Series { v_m_s, .. } => {
            for v in v_m_s.iter_mut() {
                *v = *v * v_scale + s.velocity_noise_m_s * r_vel.normal();
            }
        }
    }
    input
}

/// Mean, SD and quantiles of `xs`. The SD is taken about the first value
/// (a shifted two-pass), so equal values give exactly 0.
pub fn spread_of(mut xs: Vec<f64>) -> FigureSpread {
    xs.retain(|x| x.is_finite());
    let n = xs.len();
    if n == 0 {
        return FigureSpread::default();
    }
    let x0 = xs[0];
    let d_mean = xs.iter().map(|x| x - x0).sum::<f64>() / n as f64;
    let sd = (n >= 2).then(|| {
        let ss: f64 = xs.iter().map(|x| (x - x0 - d_mean).powi(2)).sum();
        (ss / (n - 1) as f64).sqrt()
    });
    xs.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = p * (n - 1) as f64;
        let (i, f) = (h.floor() as usize, h - h.floor());
        if i + 1 < n {
            xs[i] + f * (xs[i + 1] - xs[i])
        } else {
            xs[n - 1]
        }
    };
    FigureSpread {
        n,
        mean: Some(x0 + d_mean),
        sd,
        p2_5: Some(q(0.025)),
        p97_5: Some(q(0.975)),
    }
}

/// The headline figures' uncertainty over `settings.n` perturbed solves.
pub fn headline_uncertainty(base: &BaseRun, settings: &UncertaintySettings) -> Uncertainty {
    headline_uncertainty_with(base, settings, &|_| true)
}

/// As [`headline_uncertainty`]; `keep_going(i)` is asked before
/// repetition `i` and false skips it (a cancel, or a solve waiting): the
/// result states the repetitions that ran and why it stopped.
pub fn headline_uncertainty_with(
    base: &BaseRun,
    settings: &UncertaintySettings,
    keep_going: &(dyn Fn(usize) -> bool + Sync),
) -> Uncertainty {
    let t0 = std::time::Instant::now();
    let one = |i: usize| -> Option<super::Evaluation> {
        if !keep_going(i) {
            return None;
        }
        let task = Task {
            index: i,
            case: "uncertainty".into(),
            seed: seed_for(settings.seed, i),
            ..Default::default()
        };
        Some(task.solve(&perturbed_input(base, settings, task.seed)))
    };
    let evals: Vec<Option<super::Evaluation>> = match settings.threads {
        Some(1) => (0..settings.n).map(one).collect(),
        Some(t) => match rayon::ThreadPoolBuilder::new().num_threads(t).build() {
            Ok(pool) => pool.install(|| (0..settings.n).into_par_iter().map(one).collect()),
            Err(_) => (0..settings.n).map(one).collect(),
        },
        None => (0..settings.n).into_par_iter().map(one).collect(),
    };
    let ran: Vec<&super::Evaluation> = evals.iter().flatten().collect();
    uncertainty_of(&ran, settings, t0.elapsed().as_secs_f64())
}

/// The uncertainty over the repetitions that ran (`ran`; failures are
/// counted, not used).
pub fn uncertainty_of(
    ran: &[&super::Evaluation],
    settings: &UncertaintySettings,
    seconds: f64,
) -> Uncertainty {
    let ok: Vec<&super::Evaluation> = ran.iter().copied().filter(|e| e.error.is_none()).collect();
    let figures = HEADLINE_KEYS
        .iter()
        .map(|&k| {
            let xs = ok
                .iter()
                .filter_map(|e| e.outputs.get(k).copied())
                .collect();
            (k.to_string(), spread_of(xs))
        })
        .collect();
    Uncertainty {
        n: settings.n,
        solved: ok.len(),
        failed: ran.len() - ok.len(),
        seed: settings.seed,
        sources: settings.sources(),
        figures,
        seconds,
        stopped: (ran.len() < settings.n).then(|| {
            format!(
                "stopped after {} of {} repetitions (cancelled or a solve was waiting)",
                ran.len(),
                settings.n
            )
        }),
    }
}

/// The options of `poolside study uncertainty` (and of the Studies tab);
/// the defaults are [`UncertaintySettings`]'s.
#[derive(Debug, Clone, clap::Args)]
pub struct UncertaintyArgs {
    /// Repetitions.
    #[arg(long, default_value_t = UncertaintySettings::default().n)]
    pub repetitions: usize,
    /// σ of a point tracked with confidence 1, px.
    #[arg(long, default_value_t = UncertaintySettings::default().tracking_base_px)]
    pub tracking_px: f64,
    /// Relative σ of the pixel scale (0.01 = 1 %).
    #[arg(long, default_value_t = UncertaintySettings::default().pixel_scale_rel)]
    pub pixel_scale_rel: f64,
    /// Relative σ of the tow-line speed's scale.
    #[arg(long, default_value_t = UncertaintySettings::default().velocity_scale_rel)]
    pub velocity_scale_rel: f64,
    /// σ of each tow-line speed sample, m/s.
    #[arg(long, default_value_t = UncertaintySettings::default().velocity_noise_m_s)]
    pub velocity_noise_m_s: f64,
}

impl UncertaintyArgs {
    /// The settings for [`UncertaintyStudy::from_settings`] (the seed is
    /// the study's).
    pub fn settings(&self) -> serde_json::Value {
        let s = UncertaintySettings {
            n: self.repetitions,
            tracking_base_px: self.tracking_px,
            pixel_scale_rel: self.pixel_scale_rel,
            velocity_scale_rel: self.velocity_scale_rel,
            velocity_noise_m_s: self.velocity_noise_m_s,
            ..Default::default()
        };
        serde_json::to_value(s).unwrap_or_default()
    }
}

/// The uncertainty Monte Carlo as a [`Study`](super::Study), for the
/// Studies tab and the runner: one task per repetition, the summary and
/// `uncertainty.json` written from whatever finished.
pub struct UncertaintyStudy {
    pub base: Arc<BaseRun>,
    pub settings: UncertaintySettings,
}

impl UncertaintyStudy {
    /// From saved settings; the study's `seed` replaces theirs, and the
    /// runner's pool (not a pool of its own) runs the repetitions.
    pub fn from_settings(
        settings: serde_json::Value,
        base: Arc<BaseRun>,
        seed: u64,
    ) -> Result<Self, super::StudyError> {
        let mut settings: UncertaintySettings = serde_json::from_value(settings)
            .map_err(|e| super::StudyError::Settings(format!("uncertainty settings: {e}")))?;
        settings.seed = seed;
        settings.threads = None;
        let bad = [
            settings.tracking_base_px,
            settings.pixel_scale_rel,
            settings.velocity_scale_rel,
            settings.velocity_noise_m_s,
        ]
        .iter()
        .any(|x| !x.is_finite() || *x < 0.0);
        if bad
            || settings.n < 2
            || settings.min_confidence.is_nan()
            || settings.min_confidence <= 0.0
        {
            return Err(super::StudyError::Settings(
                "uncertainty: every σ must be finite and ≥ 0, at least 2 repetitions, and a positive confidence floor".into(),
            ));
        }
        Ok(Self { base, settings })
    }
}

impl super::Study for UncertaintyStudy {
    fn kind(&self) -> &'static str {
        "uncertainty"
    }

    fn settings_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.settings).unwrap_or(serde_json::Value::Null)
    }

    fn budget(&self) -> Option<usize> {
        Some(self.settings.n)
    }

    fn plan(&self, done: &[super::Evaluation]) -> super::Plan {
        if (0..self.settings.n).all(|i| done.iter().any(|e| e.index == i)) {
            return super::Plan::Finished;
        }
        super::Plan::Evaluate(
            (0..self.settings.n)
                .map(|i| Task {
                    index: i,
                    case: "uncertainty".into(),
                    seed: seed_for(self.settings.seed, i),
                    ..Default::default()
                })
                .collect(),
        )
    }

    fn evaluate(&self, task: &Task) -> super::Evaluation {
        task.solve(&perturbed_input(&self.base, &self.settings, task.seed))
    }

    fn summarise(
        &self,
        done: &[super::Evaluation],
        dir: &Path,
    ) -> Result<String, super::StudyError> {
        let ran: Vec<&super::Evaluation> = done.iter().collect();
        let seconds = done.iter().map(|e| e.seconds).sum();
        let u = uncertainty_of(&ran, &self.settings, seconds);
        let io = |path: PathBuf| move |source| super::StudyError::Io { path, source };
        let json = serde_json::to_string_pretty(&u)
            .map_err(|e| super::StudyError::Store(e.to_string()))?;
        let p = dir.join("uncertainty.json");
        std::fs::write(&p, json).map_err(io(p.clone()))?;
        let r = Results {
            uncertainty: Some(u.clone()),
            ..Results::from_solve(&self.base.output)
        };
        let mut text = format!(
            "# Uncertainty of the headline figures\n\n{} of {} perturbed solves ({} failed), seed {}.\n\n",
            u.solved, u.n, u.failed, u.seed
        );
        for l in lines(&r) {
            text.push_str(&format!("- {l}\n"));
        }
        let p = dir.join("summary.md");
        std::fs::write(&p, &text).map_err(io(p.clone()))?;
        Ok(text)
    }
}

/// Adds `u` to `dir/results.json` (read, set, written atomically).
pub fn write_into(dir: &Path, u: &Uncertainty) -> Result<PathBuf, String> {
    let mut r = Results::read(dir).map_err(|e| e.to_string())?;
    r.uncertainty = Some(u.clone());
    r.write(dir).map_err(|e| e.to_string())
}

/// `mean thrust 39.8 ± 0.6 N (N=20)`: one line per headline figure that
/// has a spread, for the command line.
pub fn lines(r: &Results) -> Vec<String> {
    use crate::run::results::Figure;
    let Some(u) = &r.uncertainty else {
        return Vec::new();
    };
    let mut out: Vec<String> = Figure::HEADLINE
        .iter()
        .filter_map(|&f| {
            let (x, pm) = r.show_with_spread(f)?;
            let (_, n) = r.spread(f)?;
            let unit = f.unit();
            let sep = if unit.is_empty() { "" } else { " " };
            Some(format!("{} {x} {pm}{sep}{unit} (N={n})", f.label()))
        })
        .collect();
    out.push(format!(
        "uncertainty: {} of {} perturbed solves ({} failed, seed {}, {:.1} s): tracking σ {} px / confidence, pixel scale {} %, tow-line speed {} % and {} m/s{}",
        u.solved,
        u.n,
        u.failed,
        u.seed,
        u.seconds,
        u.sources.first().map_or(0.0, |s| s.sigma),
        u.sources.get(1).map_or(0.0, |s| s.sigma * 100.0),
        u.sources.get(2).map_or(0.0, |s| s.sigma * 100.0),
        u.sources.get(3).map_or(0.0, |s| s.sigma),
        u.stopped.as_ref().map(|s| format!("; {s}")).unwrap_or_default()
    ));
    out
}

/// The app's solver job: the run solved and its results announced as
/// usual, then the uncertainty added on the same worker (one thread, so a
/// solve still takes one core beside the recorder), giving way to a solve
/// that waits in the queue or a cancel.
pub fn queue_job(job: &Job, ctx: &JobContext) -> Result<JobOutcome, String> {
    crate::solve_run::queue_job_then(job, ctx, &|solved, ctx| {
        let base = BaseRun {
            input: solved.input.clone(),
            output: solved.output.clone(),
        };
        let s = UncertaintySettings {
            threads: Some(1),
            ..Default::default()
        };
        // No progress events: the job was announced finished, and the
        // screens show its results, not a bar.
        let u = headline_uncertainty_with(&base, &s, &|_| {
            !ctx.cancelled() && !ctx.abandoned() && ctx.waiting() == 0
        });
        if u.solved >= 2 {
            write_into(&solved.dir, &u).map(|_| ())
        } else {
            Ok(())
        }
    })
}
