//! `poolside solve`: the kinematics → thrust chain on a saved run or on a
//! kinematics CSV (`docs/kinematics.md`).

use crate::body::points::PointSeries;
use crate::model::body::BodyModel;
use crate::model::chain::{
    Smoothing, SolveInput, SolveSettings, VelocityInput, solve_chain, summary,
};
use crate::model::recruitment::{Criterion, RecruitmentSettings};
use crate::solve_run::{
    RunOverrides, RunSolveSettings, input_from_run, solve_saved_run, write_outputs,
};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Debug, Clone)]
pub struct SolveArgs {
    /// A saved run folder (tracks its video.avi; velocity from signals.csv).
    pub run_dir: Option<PathBuf>,
    /// Kinematics CSV instead of a run (docs/kinematics.md).
    #[arg(long)]
    pub kinematics: Option<PathBuf>,
    /// Swimming speed: m/s, or a CSV with t_s and velocity_m_s columns.
    #[arg(long)]
    pub velocity: Option<String>,
    /// Athlete's height, m (default for a run: its simulation config).
    #[arg(long)]
    pub height: Option<f64>,
    #[arg(long)]
    pub mass: Option<f64>,
    /// Output folder (default for a run: the run folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Angle smoothing: kick4[:R] (fourth-order zero-lag Butterworth at R ×
    /// the kick frequency, default 3), kick[:R] (second-order),
    /// butterworth[:HZ] (the thesis's 6 Hz), fourier[:N], none.
    #[arg(long, default_value = "kick4:3")]
    pub filter: String,
    /// Pixel scale for pixel kinematics (default: from the height).
    #[arg(long)]
    pub px_per_m: Option<f64>,
    /// Body file (default: assets/body/default_body.json, compiled in): the
    /// breadth profile, e.g. with the athlete's measured breadths
    /// (docs/body.md).
    #[arg(long)]
    pub body: Option<PathBuf>,
    /// Keep these results apart, in RUN_DIR/results/LABEL/ (the default
    /// results.json is left as it is).
    #[arg(long)]
    pub label: Option<String>,
    /// Multiplies every muscle's strength (on top of the model's factor 2).
    #[arg(long, default_value_t = 1.0)]
    pub strength_scale: f64,
    /// Recruitment criterion: minmax (default) or polynomial[:P] (P = 3).
    #[arg(long, default_value = "minmax")]
    pub recruitment: String,
    /// Skip the musculoskeletal step (thrust only).
    #[arg(long)]
    pub no_muscles: bool,
    /// Solve the measured root path as it is: no residual reduction before
    /// the muscles (docs/validation.md).
    #[arg(long)]
    pub no_residual_reduction: bool,
    /// Write each frame's recruitment problem and solution as JSON lines
    /// (recruitment_problems.jsonl), for checking with another solver.
    #[arg(long)]
    pub keep_problems: bool,
    /// Repetitions of the uncertainty Monte Carlo after the solve (tracking,
    /// pixel scale and tow-line speed perturbed; `study::uncertainty`),
    /// kept in results.json and printed as ± per figure; 0 skips it.
    #[arg(long, default_value_t = 20)]
    pub uncertainty: usize,
}

/// The uncertainty of a solve written in `dir`, added to its results.json
/// and printed (`mean thrust 39.8 ± 0.6 N (N=20)`).
fn add_uncertainty(
    n: usize,
    dir: &Path,
    input: &SolveInput,
    output: &crate::model::chain::SolveOutput,
) -> Result<(), String> {
    use crate::study::uncertainty::{UncertaintySettings, headline_uncertainty, lines, write_into};
    if n == 0 {
        return Ok(());
    }
    let base = crate::study::BaseRun {
        input: input.clone(),
        output: output.clone(),
    };
    let s = UncertaintySettings {
        n,
        ..Default::default()
    };
    let u = headline_uncertainty(&base, &s);
    if u.solved < 2 {
        println!(
            "uncertainty: only {} of {} perturbed solves solved; none kept",
            u.solved, u.n
        );
        return Ok(());
    }
    let p = write_into(dir, &u)?;
    let r = crate::run::results::Results::read(dir).map_err(|e| e.to_string())?;
    for l in lines(&r) {
        println!("{l}");
    }
    println!("wrote {} (uncertainty)", p.display());
    Ok(())
}

fn poolside_reduction(enabled: bool) -> crate::model::residual_reduction::ReductionSettings {
    crate::model::residual_reduction::ReductionSettings {
        enabled,
        ..Default::default()
    }
}

fn read_recruitment(spec: &str) -> Result<RecruitmentSettings, String> {
    let (kind, arg) = spec.split_once(':').unwrap_or((spec, ""));
    let mut r = RecruitmentSettings::default();
    match kind {
        "minmax" | "min-max" => r.criterion = Criterion::MinMax,
        "polynomial" | "poly" => {
            r.criterion = Criterion::Polynomial;
            if !arg.is_empty() {
                r.polynomial_power = arg
                    .parse()
                    .ok()
                    .filter(|p: &f64| (1.0..=100.0).contains(p))
                    .ok_or_else(|| format!("--recruitment: power '{arg}' must be 1 to 100"))?;
            }
        }
        o => {
            return Err(format!("--recruitment '{o}': minmax or polynomial[:P]"));
        }
    }
    Ok(r)
}

fn read_velocity(spec: &str) -> Result<VelocityInput, String> {
    if let Ok(v) = spec.parse::<f64>() {
        return if v.is_finite() {
            Ok(VelocityInput::Constant(v))
        } else {
            Err(format!("--velocity {spec} is not a number"))
        };
    }
    let path = Path::new(spec);
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("--velocity: {spec} is neither a speed nor a readable file ({e})"))?;
    let mut lines = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'));
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| format!("{spec}: empty"))?
        .split(',')
        .map(str::trim)
        .collect();
    let ct = header.iter().position(|c| *c == "t_s");
    let cv = header.iter().position(|c| *c == "velocity_m_s");
    let (Some(ct), Some(cv)) = (ct, cv) else {
        return Err(format!("{spec}: needs t_s and velocity_m_s columns"));
    };
    let (mut t_s, mut v_m_s) = (Vec::new(), Vec::new());
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let get = |c: usize| f.get(c).and_then(|s| s.trim().parse::<f64>().ok());
        match (get(ct), get(cv)) {
            (Some(t), Some(v)) if t.is_finite() && v.is_finite() => {
                t_s.push(t);
                v_m_s.push(v);
            }
            _ => return Err(format!("{spec}: bad row {} '{l}'", i + 2)),
        }
    }
    if t_s.len() < 2 {
        return Err(format!("{spec}: fewer than two velocity samples"));
    }
    Ok(VelocityInput::Series { t_s, v_m_s })
}

/// A physical quantity the user typed must be a positive number: refused
/// here, before any video is tracked, with the flag named.
fn positive(flag: &str, unit: &str, v: Option<f64>) -> Result<(), String> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(format!(
            "{flag} {x}: must be a positive number{}",
            if unit.is_empty() {
                String::new()
            } else {
                format!(" of {unit}")
            }
        )),
        _ => Ok(()),
    }
}

pub fn run(a: &SolveArgs) -> Result<(), String> {
    positive("--mass", "kilograms", a.mass)?;
    positive("--height", "metres", a.height)?;
    positive("--strength-scale", "", Some(a.strength_scale))?;
    positive("--px-per-m", "pixels per metre", a.px_per_m)?;
    let body = match &a.body {
        Some(p) => BodyModel::load(p).map_err(|e| e.to_string())?,
        None => BodyModel::default_model(),
    };
    let recruitment = read_recruitment(&a.recruitment)?;
    // A saved run without other overrides goes the way the app's queue goes.
    let smoothing: Smoothing = a.filter.parse()?;
    let plain =
        a.kinematics.is_none() && a.out.is_none() && a.px_per_m.is_none() && a.velocity.is_none();
    if let (Some(dir), true) = (&a.run_dir, plain) {
        let s = RunSolveSettings {
            label: a.label.clone(),
            filter: a.filter.clone(),
            strength_scale: a.strength_scale,
            recruitment,
            muscles: !a.no_muscles,
            keep_problems: a.keep_problems,
            residual_reduction: !a.no_residual_reduction,
            height_m: a.height,
            mass_kg: a.mass,
            body: a.body.is_some().then(|| body.clone()),
        };
        let done = solve_saved_run(dir, &s, &|_, _| true).map_err(|e| e.to_string())?;
        println!("{}", done.summary);
        if let Some(e) = &done.db_error {
            println!("note: the database was not updated: {e}");
        }
        for f in &done.files {
            println!("wrote {}", f.display());
        }
        return add_uncertainty(a.uncertainty, &done.dir, &done.input, &done.output);
    }
    if a.label.is_some() {
        return Err(
            "--label is for a run folder solved as recorded (no --out, --velocity or --px-per-m)"
                .into(),
        );
    }
    let settings = SolveSettings {
        smoothing,
        px_per_m: a.px_per_m,
        strength_scale: a.strength_scale,
        recruitment,
        muscles: !a.no_muscles,
        keep_problems: a.keep_problems,
        residual_reduction: poolside_reduction(!a.no_residual_reduction),
        ..Default::default()
    };
    let (input, out_dir): (SolveInput, PathBuf) = match (&a.run_dir, &a.kinematics) {
        (Some(_), Some(_)) => return Err("give a run folder or --kinematics, not both".into()),
        (None, None) => {
            return Err(
                "give a run folder, or --kinematics FILE.csv --velocity V --height M --out DIR"
                    .into(),
            );
        }
        (Some(dir), None) => {
            let o = RunOverrides {
                height_m: a.height,
                mass_kg: a.mass,
                body: Some(body),
                settings: Some(settings),
                tracker: None,
            };
            let mut input = input_from_run(dir, &o).map_err(|e| e.to_string())?;
            if let Some(v) = &a.velocity {
                input.velocity = read_velocity(v)?;
            }
            (input, a.out.clone().unwrap_or_else(|| dir.clone()))
        }
        (None, Some(k)) => {
            let kinematics = PointSeries::read_csv(k).map_err(|e| e.to_string())?;
            let velocity = read_velocity(
                a.velocity
                    .as_deref()
                    .ok_or("--kinematics needs --velocity M_PER_S or FILE")?,
            )?;
            let height_m = a.height.ok_or("--kinematics needs --height M")?;
            let out = a.out.clone().ok_or("--kinematics needs --out DIR")?;
            (
                SolveInput {
                    kinematics,
                    velocity,
                    height_m,
                    mass_kg: a.mass,
                    body,
                    settings,
                    source: k.display().to_string(),
                    notes: Vec::new(),
                    extra: Vec::new(),
                },
                out,
            )
        }
    };
    let out = solve_chain(&input).map_err(|e| e.to_string())?;
    let files = write_outputs(&out_dir, &out)?;
    println!("{}", summary(&out));
    for f in files {
        println!("wrote {}", f.display());
    }
    add_uncertainty(a.uncertainty, &out_dir, &input, &out)
}
