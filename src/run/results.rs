//! `results.json`, typed: the one record of a solve that the solver writes
//! and the database, the app's screens, the exports and the tests read.
//! Every figure is `Option<f64>` (null when it could not be computed or is
//! not finite), and the record carries its [`Quality`]: a verdict and the
//! checks behind it. Readers show a figure through [`Results::show`], which
//! never prints a number for an invalid result. Built from a solve by
//! [`Results::from_solve`], written by [`Results::write`] and read by
//! [`Results::read`]: the file's one reader and writer. The verdict and its
//! checks are the model's (`model::quality`); which checks decide which
//! figure is this record's ([`Quality::verdict_of`]).

use crate::model::chain::ExcludedKick;
use crate::model::chain::SolveOutput;
use crate::model::quality::{Quality, Verdict};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const RESULTS_SCHEMA: &str = "poolside.results";
/// 2: the `quality` block and `kicks_excluded`.
pub const RESULTS_VERSION: u32 = 2;
pub const RESULTS_FILE: &str = "results.json";
/// Labelled results live in `RUN_DIR/results/<label>/`.
pub const LABELLED_DIR: &str = "results";

#[derive(Debug, Error)]
pub enum ResultsError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a poolside results file: {message}")]
    Format { path: String, message: String },
    #[error(
        "{path}: results schema version {found} is newer than this poolside reads ({RESULTS_VERSION})"
    )]
    Newer { path: String, found: u32 },
    #[error(transparent)]
    Write(#[from] crate::files::StoreError),
}

/// One kick's figures.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct KickRow {
    pub index: usize,
    pub start_s: f64,
    pub end_s: f64,
    pub duration_s: f64,
    pub frequency_hz: Option<f64>,
    pub amplitude_m: Option<f64>,
    pub mean_velocity_m_s: Option<f64>,
    pub strouhal: Option<f64>,
    pub mean_thrust_n: Option<f64>,
    pub peak_thrust_n: Option<f64>,
    pub work_out_j: Option<f64>,
    pub positive_thrust_peaks: usize,
    pub largest_peak_in_knee_extension: Option<bool>,
    pub knee_extension_impulse_share: Option<f64>,
    pub muscle_work_j: Option<f64>,
    pub mean_max_activity: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct SegmentRow {
    pub name: String,
    pub mean_thrust_n: Option<f64>,
    pub thrust_share: Option<f64>,
}

/// The whole record. Unknown keys (e.g. `tracking`, `label`,
/// `solve_settings`) are kept in `extra` and written back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Results {
    pub schema: String,
    pub schema_version: u32,
    /// `quality.verdict == valid`, for readers of version 1.
    pub valid: bool,
    pub quality: Quality,
    pub notes: Vec<String>,
    pub kinematics_source: String,
    pub height_m: Option<f64>,
    pub mass_kg: Option<f64>,
    pub px_per_m: Option<f64>,
    pub frames: usize,
    pub frames_solved: [usize; 2],
    pub solved_from_s: Option<f64>,
    pub solved_to_s: Option<f64>,
    pub mean_velocity_m_s: Option<f64>,
    pub mean_thrust_n: Option<f64>,
    pub sd_thrust_n: Option<f64>,
    pub peak_thrust_n: Option<f64>,
    pub mean_kick_peak_thrust_n: Option<f64>,
    pub sd_kick_peak_thrust_n: Option<f64>,
    pub mean_side_force_n: Option<f64>,
    pub peak_side_force_n: Option<f64>,
    pub work_out_j: Option<f64>,
    pub wake_energy_j: Option<f64>,
    pub froude_efficiency: Option<f64>,
    pub strouhal: Option<f64>,
    pub kick_frequency_hz: Option<f64>,
    pub kick_amplitude_m: Option<f64>,
    pub kick_count: usize,
    pub kicks_excluded: Vec<ExcludedKick>,
    pub foot_thrust_share: Option<f64>,
    pub segments: Vec<SegmentRow>,
    pub segment_lengths_m: BTreeMap<String, f64>,
    pub kicks: Vec<KickRow>,
    pub muscle_work_j: Option<f64>,
    pub muscle_work_positive_j: Option<f64>,
    pub muscle_work_negative_j: Option<f64>,
    pub propulsive_efficiency: Option<f64>,
    pub mean_max_activity: Option<f64>,
    /// Share of muscle samples whose largest activity exceeds 1.
    pub activity_above_one_share: Option<f64>,
    pub legs_to_trunk_activity: Option<f64>,
    pub muscle_group_mean_activity: Option<BTreeMap<String, f64>>,
    pub muscle_infeasible_samples: Option<usize>,
    pub muscle_samples: Option<usize>,
    pub muscle_max_unmet_moment_nm: Option<f64>,
    pub muscle_max_balance_error_nm: Option<f64>,
    pub root_residual_rms_n: Option<f64>,
    pub root_residual_moment_rms_nm: Option<f64>,
    pub cost_of_transport_j_per_m: Option<f64>,
    /// The energy balance over the solved kicks (muscle step): joint,
    /// muscle, residual and load work, the body's energy change, closure.
    pub energy: Option<crate::model::musculoskeletal::EnergyBalance>,
    /// What the residual reduction changed of the root's path, the
    /// residuals before and after it, and the trim it left.
    pub residual_reduction: Option<crate::model::residual_reduction::ResidualReduction>,
    pub timings_s: BTreeMap<String, f64>,
    pub solve_seconds: Option<f64>,
    /// The headline figures' spread over a Monte Carlo of the solve
    /// (`study::uncertainty`), added after the main solve; absent in files
    /// written before it or solved without it (left out when absent, so
    /// such files read and write as before).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<Uncertainty>,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

impl Default for Results {
    fn default() -> Self {
        Self {
            schema: RESULTS_SCHEMA.into(),
            schema_version: RESULTS_VERSION,
            valid: false,
            quality: Quality::default(),
            notes: Vec::new(),
            kinematics_source: String::new(),
            height_m: None,
            mass_kg: None,
            px_per_m: None,
            frames: 0,
            frames_solved: [0, 0],
            solved_from_s: None,
            solved_to_s: None,
            mean_velocity_m_s: None,
            mean_thrust_n: None,
            sd_thrust_n: None,
            peak_thrust_n: None,
            mean_kick_peak_thrust_n: None,
            sd_kick_peak_thrust_n: None,
            mean_side_force_n: None,
            peak_side_force_n: None,
            work_out_j: None,
            wake_energy_j: None,
            froude_efficiency: None,
            strouhal: None,
            kick_frequency_hz: None,
            kick_amplitude_m: None,
            kick_count: 0,
            kicks_excluded: Vec::new(),
            foot_thrust_share: None,
            segments: Vec::new(),
            segment_lengths_m: BTreeMap::new(),
            kicks: Vec::new(),
            muscle_work_j: None,
            muscle_work_positive_j: None,
            muscle_work_negative_j: None,
            propulsive_efficiency: None,
            mean_max_activity: None,
            activity_above_one_share: None,
            legs_to_trunk_activity: None,
            muscle_group_mean_activity: None,
            muscle_infeasible_samples: None,
            muscle_samples: None,
            muscle_max_unmet_moment_nm: None,
            muscle_max_balance_error_nm: None,
            root_residual_rms_n: None,
            root_residual_moment_rms_nm: None,
            cost_of_transport_j_per_m: None,
            energy: None,
            residual_reduction: None,
            timings_s: BTreeMap::new(),
            solve_seconds: None,
            uncertainty: None,
            extra: Map::new(),
        }
    }
}

/// One source of error the uncertainty Monte Carlo perturbs: what it is,
/// its σ and how it enters the solve.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct UncertaintySource {
    /// `tracking`, `pixel_scale`, `velocity_scale`, `velocity_noise`.
    pub name: String,
    pub sigma: f64,
    /// Unit of `sigma` (`px`, `relative`, `m/s`).
    pub unit: String,
    /// How it is drawn, in words.
    pub model: String,
}

/// One figure's spread over the repetitions that solved.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct FigureSpread {
    /// Repetitions in which the figure was computed.
    pub n: usize,
    pub mean: Option<f64>,
    /// Sample standard deviation (n − 1); None for fewer than 2.
    pub sd: Option<f64>,
    /// 2.5 % and 97.5 % quantiles (linear between order statistics).
    pub p2_5: Option<f64>,
    pub p97_5: Option<f64>,
}

/// The headline figures' uncertainty: N repetitions of the solve with the
/// inputs perturbed by the stated sources; each figure's SD and quantiles
/// (SI, as the figures are stored), keyed by its results.json name.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Uncertainty {
    /// Repetitions planned.
    pub n: usize,
    /// Repetitions that solved, and that failed.
    pub solved: usize,
    pub failed: usize,
    pub seed: u64,
    pub sources: Vec<UncertaintySource>,
    pub figures: BTreeMap<String, FigureSpread>,
    /// Wall time of the Monte Carlo.
    pub seconds: f64,
    /// Why fewer repetitions ran than planned (e.g. a solve waiting).
    pub stopped: Option<String>,
}

/// The headline figures, for every screen and export that lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Figure {
    MeanThrust,
    PeakThrust,
    WorkOut,
    MuscleWork,
    PropulsiveEfficiency,
    Strouhal,
    KickFrequency,
    KickAmplitude,
    MeanMaxActivity,
    CostPerMetre,
}

impl Figure {
    pub const HEADLINE: [Figure; 10] = [
        Figure::MeanThrust,
        Figure::PeakThrust,
        Figure::WorkOut,
        Figure::MuscleWork,
        Figure::PropulsiveEfficiency,
        Figure::Strouhal,
        Figure::KickFrequency,
        Figure::KickAmplitude,
        Figure::MeanMaxActivity,
        Figure::CostPerMetre,
    ];

    /// Label for people (with the thesis's symbol where it has one).
    pub fn label(self) -> &'static str {
        match self {
            Figure::MeanThrust => "mean thrust",
            Figure::PeakThrust => "peak thrust",
            Figure::WorkOut => "useful work W_O",
            Figure::MuscleWork => "muscle work W_M",
            Figure::PropulsiveEfficiency => "propulsive efficiency η_P",
            Figure::Strouhal => "Strouhal number",
            Figure::KickFrequency => "kick frequency",
            Figure::KickAmplitude => "kick amplitude",
            Figure::MeanMaxActivity => "mean largest muscle activity",
            Figure::CostPerMetre => "cost per metre C_S",
        }
    }

    /// Unit shown after the number ("" for none; η_P is shown in %).
    pub fn unit(self) -> &'static str {
        match self {
            Figure::MeanThrust | Figure::PeakThrust => "N",
            Figure::WorkOut | Figure::MuscleWork => "J",
            Figure::PropulsiveEfficiency => "%",
            Figure::Strouhal => "",
            Figure::KickFrequency => "Hz",
            Figure::KickAmplitude => "m",
            Figure::MeanMaxActivity => "× max. strength",
            Figure::CostPerMetre => "J/m",
        }
    }

    /// The figure's name in results.json (and in the uncertainty block).
    pub fn key(self) -> &'static str {
        match self {
            Figure::MeanThrust => "mean_thrust_n",
            Figure::PeakThrust => "peak_thrust_n",
            Figure::WorkOut => "work_out_j",
            Figure::MuscleWork => "muscle_work_j",
            Figure::PropulsiveEfficiency => "propulsive_efficiency",
            Figure::Strouhal => "strouhal",
            Figure::KickFrequency => "kick_frequency_hz",
            Figure::KickAmplitude => "kick_amplitude_m",
            Figure::MeanMaxActivity => "mean_max_activity",
            Figure::CostPerMetre => "cost_of_transport_j_per_m",
        }
    }

    /// Spreadsheet column header (SI, as stored).
    pub fn column(self) -> &'static str {
        match self {
            Figure::MeanThrust => "mean thrust (N)",
            Figure::PeakThrust => "peak thrust (N)",
            Figure::WorkOut => "useful work W_O (J)",
            Figure::MuscleWork => "muscle work W_M (J)",
            Figure::PropulsiveEfficiency => "propulsive efficiency",
            Figure::Strouhal => "Strouhal number",
            Figure::KickFrequency => "kick frequency (Hz)",
            Figure::KickAmplitude => "kick amplitude (m)",
            Figure::MeanMaxActivity => "mean largest activity",
            Figure::CostPerMetre => "cost per metre C_S (J/m)",
        }
    }

    pub fn decimals(self) -> usize {
        match self {
            Figure::MeanThrust | Figure::PropulsiveEfficiency => 1,
            Figure::PeakThrust | Figure::WorkOut | Figure::MuscleWork | Figure::CostPerMetre => 0,
            Figure::Strouhal
            | Figure::KickFrequency
            | Figure::KickAmplitude
            | Figure::MeanMaxActivity => 2,
        }
    }

    /// Decided by the muscle checks too.
    pub fn is_muscle(self) -> bool {
        matches!(
            self,
            Figure::MuscleWork
                | Figure::PropulsiveEfficiency
                | Figure::MeanMaxActivity
                | Figure::CostPerMetre
        )
    }

    /// The per-kick row's value of this figure, where kicks carry it.
    pub fn of_kick(self, k: &KickRow) -> Option<f64> {
        match self {
            Figure::MeanThrust => k.mean_thrust_n,
            Figure::PeakThrust => k.peak_thrust_n,
            Figure::WorkOut => k.work_out_j,
            Figure::MuscleWork => k.muscle_work_j,
            Figure::Strouhal => k.strouhal,
            Figure::KickFrequency => k.frequency_hz,
            Figure::KickAmplitude => k.amplitude_m,
            Figure::MeanMaxActivity => k.mean_max_activity,
            Figure::PropulsiveEfficiency | Figure::CostPerMetre => None,
        }
    }
}

/// A figure as a screen shows it: text, and whether it is a number people
/// may read as one.
#[derive(Debug, Clone, PartialEq)]
pub struct Shown {
    pub text: String,
    pub verdict: Verdict,
    /// Why it is not shown, or why it is marked.
    pub reason: String,
}

/// Text standing in for a figure that is not shown.
pub const NOT_SHOWN: &str = "—";

impl Results {
    /// Reads `dir/results.json`.
    pub fn read(dir: &Path) -> Result<Self, ResultsError> {
        let path = dir.join(RESULTS_FILE);
        let bytes = std::fs::read(&path).map_err(|e| ResultsError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        Self::from_slice(&bytes, &path.display().to_string())
    }

    /// Parses a results file's bytes; `path` names it in errors.
    pub fn from_slice(bytes: &[u8], path: &str) -> Result<Self, ResultsError> {
        let v: Value = serde_json::from_slice(bytes).map_err(|e| ResultsError::Format {
            path: path.into(),
            message: e.to_string(),
        })?;
        Self::from_value(v, path)
    }

    pub fn from_value(v: Value, path: &str) -> Result<Self, ResultsError> {
        let fmt = |m: String| ResultsError::Format {
            path: path.into(),
            message: m,
        };
        let obj = v
            .as_object()
            .ok_or_else(|| fmt("not a JSON object".into()))?;
        if let Some(s) = obj.get("schema").and_then(Value::as_str)
            && s != RESULTS_SCHEMA
        {
            return Err(fmt(format!("schema '{s}'")));
        }
        let version = obj
            .get("schema_version")
            .and_then(Value::as_u64)
            .unwrap_or(1) as u32;
        if version > RESULTS_VERSION {
            return Err(ResultsError::Newer {
                path: path.into(),
                found: version,
            });
        }
        let has_quality = obj.contains_key("quality");
        let old_valid = obj.get("valid").and_then(Value::as_bool);
        let mut r: Results = serde_json::from_value(v).map_err(|e| fmt(e.to_string()))?;
        if !has_quality {
            // Version 1 said only valid or not; an old "invalid" stays so.
            if old_valid == Some(false) {
                r.quality.verdict = Verdict::Invalid;
                r.quality.thrust_verdict = Verdict::Invalid;
                r.quality.reasons.insert(
                    0,
                    r.notes
                        .first()
                        .cloned()
                        .unwrap_or_else(|| "marked invalid by the solver".into()),
                );
            }
        }
        r.valid = r.quality.verdict == Verdict::Valid;
        Ok(r)
    }

    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".into())
    }

    pub fn to_value(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }

    pub fn verdict(&self) -> Verdict {
        self.quality.verdict
    }

    /// The stored value of a headline figure (SI; efficiency as a fraction).
    pub fn value(&self, f: Figure) -> Option<f64> {
        match f {
            Figure::MeanThrust => self.mean_thrust_n,
            Figure::PeakThrust => self.peak_thrust_n,
            Figure::WorkOut => self.work_out_j,
            Figure::MuscleWork => self.muscle_work_j,
            Figure::PropulsiveEfficiency => self.propulsive_efficiency,
            Figure::Strouhal => self.strouhal,
            Figure::KickFrequency => self.kick_frequency_hz,
            Figure::KickAmplitude => self.kick_amplitude_m,
            Figure::MeanMaxActivity => self.mean_max_activity,
            Figure::CostPerMetre => self.cost_of_transport_j_per_m,
        }
        .filter(|x| x.is_finite())
    }

    /// The value only where the result may be read as numbers: `None` for
    /// an invalid result. Exports write this.
    pub fn trusted(&self, f: Figure) -> Option<f64> {
        (self.quality.verdict_of(f) != Verdict::Invalid)
            .then(|| self.value(f))
            .flatten()
    }

    /// A figure for a screen, in its display unit, without the unit: "—"
    /// for an invalid result; a questionable one keeps the number and its
    /// verdict so the screen can mark it.
    pub fn show(&self, f: Figure) -> Shown {
        let verdict = self.quality.verdict_of(f);
        let reason = if verdict == Verdict::Valid {
            String::new()
        } else {
            self.quality.reason_of(f)
        };
        if verdict == Verdict::Invalid {
            return Shown {
                text: NOT_SHOWN.into(),
                verdict,
                reason,
            };
        }
        let text = self
            .value(f)
            .map(|x| format!("{:.d$}", display_scale(f) * x, d = f.decimals()))
            .unwrap_or_else(|| NOT_SHOWN.into());
        Shown {
            text,
            verdict,
            reason,
        }
    }

    /// A figure's Monte Carlo SD (SI, as stored) and the repetitions it
    /// rests on; None without an uncertainty block, for fewer than 2
    /// repetitions, or where the figure is not shown (invalid).
    pub fn spread(&self, f: Figure) -> Option<(f64, usize)> {
        if self.quality.verdict_of(f) == Verdict::Invalid || self.value(f).is_none() {
            return None;
        }
        let u = self.uncertainty.as_ref()?;
        let s = u.figures.get(f.key())?;
        s.sd.filter(|x| x.is_finite()).map(|sd| (sd, s.n))
    }

    /// The value and its "± 0.6" in the figure's display unit (η_P in %),
    /// both at the figure's decimals, or at the SD's first significant
    /// digit where those would round it to zero ("0.370 ± 0.004", as a
    /// measurement is written); None where [`spread`](Self::spread) is.
    pub fn show_with_spread(&self, f: Figure) -> Option<(String, String)> {
        let (sd, _) = self.spread(f)?;
        let x = self.value(f)? * display_scale(f);
        let sd = sd * display_scale(f);
        let mut d = f.decimals();
        if sd > 0.0 && sd < 0.5 * 10f64.powi(-(d as i32)) {
            d = ((-sd.log10()).floor() as usize + 1).min(6);
        }
        Some((format!("{x:.d$}"), format!("± {sd:.d$}")))
    }

    /// Mean ± sd over the kicks of a per-kick figure, with the count; None
    /// for an invalid result.
    pub fn per_kick(&self, f: Figure) -> Option<(f64, f64, usize)> {
        if self.quality.verdict_of(f) == Verdict::Invalid {
            return None;
        }
        let xs: Vec<f64> = self
            .kicks
            .iter()
            .filter_map(|k| f.of_kick(k))
            .filter(|x| x.is_finite())
            .collect();
        let m = crate::analysis::stats::mean_sd(xs.iter().copied())?;
        Some((m.mean, m.sd, xs.len()))
    }

    /// A key of `extra` (e.g. `label`) as a string.
    pub fn extra_str(&self, key: &str) -> Option<&str> {
        self.extra.get(key).and_then(Value::as_str)
    }
}

/// Where a solve with `label` writes: the run folder, or its labelled
/// sub-folder. Labels that could leave the run folder are refused.
pub fn results_dir(run_dir: &Path, label: Option<&str>) -> Result<PathBuf, String> {
    match label {
        None => Ok(run_dir.to_path_buf()),
        Some(l) => {
            let ok = !l.is_empty()
                && l.len() <= 64
                && l != "."
                && l != ".."
                && l.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
            if ok {
                Ok(run_dir.join(LABELLED_DIR).join(l))
            } else {
                Err(format!(
                    "label '{l}': use up to 64 letters, digits, '-', '_' or '.'"
                ))
            }
        }
    }
}

/// A figure's verdict and reason: the model's quality read through the
/// record's figures (the checks do not know the headline figures).
impl Quality {
    /// The verdict that decides a figure.
    pub fn verdict_of(&self, f: Figure) -> Verdict {
        self.verdict_for(f.is_muscle())
    }

    /// The first reason that bears on a figure.
    pub fn reason_of(&self, f: Figure) -> String {
        self.reason_for(f.is_muscle())
    }
}

impl Results {
    /// The record of a solve (keys as in `design.md`, SI units in the
    /// names), with its quality checks.
    pub fn from_solve(solved: &SolveOutput) -> Self {
        use crate::run::results::{KickRow, SegmentRow};
        let r = &solved.lighthill;
        let fin = |x: f64| x.is_finite().then_some(x);
        let kicks: Vec<KickRow> = solved
            .kicks
            .iter()
            .enumerate()
            .map(|(i, k)| {
                let (kw, ka) = solved.kick_muscles.get(i).copied().unwrap_or((None, None));
                KickRow {
                    index: k.kick.index,
                    start_s: k.kick.start_s,
                    end_s: k.kick.end_s,
                    duration_s: k.kick.end_s - k.kick.start_s,
                    frequency_hz: fin(k.kick.frequency_hz),
                    amplitude_m: fin(k.kick.amplitude_m),
                    mean_velocity_m_s: k.mean_velocity_m_s,
                    strouhal: k.strouhal,
                    mean_thrust_n: k.mean_thrust_n,
                    peak_thrust_n: k.peak_thrust_n,
                    work_out_j: k.work_out_j,
                    positive_thrust_peaks: k.positive_thrust_peaks,
                    largest_peak_in_knee_extension: k.largest_peak_in_knee_extension,
                    knee_extension_impulse_share: k.knee_extension_impulse_share,
                    muscle_work_j: kw,
                    mean_max_activity: ka,
                }
            })
            .collect();
        let peaks: Vec<f64> = solved
            .kicks
            .iter()
            .filter_map(|k| k.peak_thrust_n)
            .collect();
        let peak_stats = crate::analysis::stats::mean_sd(peaks.iter().copied());
        let l = &solved.lengths;
        let m = solved.muscles.as_ref();
        let rms = |xs: &mut dyn Iterator<Item = f64>| -> Option<f64> {
            let (mut s, mut n) = (0.0, 0usize);
            for x in xs {
                s += x * x;
                n += 1;
            }
            (n > 0).then(|| (s / n as f64).sqrt())
        };
        let mut out = Results {
            valid: solved.quality.verdict == crate::model::quality::Verdict::Valid,
            quality: solved.quality.clone(),
            notes: solved.notes.clone(),
            kinematics_source: solved.source.clone(),
            height_m: fin(solved.height_m),
            mass_kg: solved.mass_kg,
            px_per_m: solved.px_per_m,
            frames: solved.points.frames(),
            frames_solved: [solved.frames_solved.start, solved.frames_solved.end],
            solved_from_s: solved.points.t_s.get(solved.frames_solved.start).copied(),
            solved_to_s: solved
                .frames_solved
                .end
                .checked_sub(1)
                .and_then(|i| solved.points.t_s.get(i).copied()),
            mean_velocity_m_s: solved.mean_velocity_m_s,
            mean_thrust_n: fin(r.mean_thrust_n),
            sd_thrust_n: crate::analysis::stats::mean_sd(r.thrust_n.iter().copied()).map(|m| m.sd),
            peak_thrust_n: fin(r.peak_thrust_n),
            mean_kick_peak_thrust_n: peak_stats.map(|m| m.mean),
            sd_kick_peak_thrust_n: peak_stats.map(|m| m.sd),
            mean_side_force_n: fin(r.mean_side_force_n),
            peak_side_force_n: fin(r.peak_side_force_n),
            work_out_j: fin(r.work_out_j),
            wake_energy_j: fin(r.wake_energy_j),
            froude_efficiency: r.froude_efficiency,
            strouhal: solved.strouhal,
            kick_frequency_hz: solved.kick_frequency_hz,
            kick_amplitude_m: solved.kick_amplitude_m,
            kick_count: solved.kicks.len(),
            kicks_excluded: solved.kicks_excluded.clone(),
            foot_thrust_share: solved.thrust_share("foot"),
            segments: r
                .segments
                .iter()
                .map(|s| SegmentRow {
                    name: s.name.clone(),
                    mean_thrust_n: fin(s.mean_thrust_n),
                    thrust_share: s.thrust_share,
                })
                .collect(),
            segment_lengths_m: [
                ("foot", l.foot_m),
                ("shank", l.shank_m),
                ("thigh", l.thigh_m),
                ("trunk", l.trunk_m),
                ("upper_arm", l.upper_arm_m),
                ("forearm", l.forearm_m),
                ("hand", l.hand_m),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
            kicks,
            muscle_work_j: m.map(|m| m.muscle_work_j),
            muscle_work_positive_j: m.map(|m| m.muscle_work_positive_j),
            muscle_work_negative_j: m.map(|m| m.muscle_work_negative_j),
            propulsive_efficiency: solved.propulsive_efficiency,
            mean_max_activity: m.map(|m| m.mean_max_activity),
            activity_above_one_share: m.map(|m| {
                m.max_activity.iter().filter(|&&a| a > 1.0).count() as f64
                    / m.max_activity.len().max(1) as f64
            }),
            legs_to_trunk_activity: m.and_then(|m| m.legs_to_trunk_activity),
            muscle_group_mean_activity: m.map(|m| m.group_mean_activity.clone()),
            muscle_infeasible_samples: m.map(|m| m.infeasible.len()),
            muscle_samples: m.map(|m| m.t_s.len()),
            muscle_max_unmet_moment_nm: m
                .map(|m| m.infeasible.iter().map(|x| x.1).fold(0.0, f64::max)),
            muscle_max_balance_error_nm: m.map(|m| m.max_balance_error_nm),
            root_residual_rms_n: m.and_then(|m| {
                rms(&mut m
                    .residual_force_n
                    .iter()
                    .map(|f| (f[0] * f[0] + f[1] * f[1]).sqrt()))
            }),
            root_residual_moment_rms_nm: m
                .and_then(|m| rms(&mut m.residual_moment_nm.iter().copied())),
            cost_of_transport_j_per_m: solved.cost_of_transport_j_per_m,
            energy: m.map(|m| m.energy.clone()),
            residual_reduction: m.and_then(|m| m.residual_reduction.clone()),
            timings_s: solved.timings.iter().cloned().collect(),
            solve_seconds: fin(solved.solve_seconds),
            ..Default::default()
        };
        for (k, x) in &solved.extra {
            out.extra.insert(k.clone(), x.clone());
        }
        for x in [
            &mut out.mean_velocity_m_s,
            &mut out.froude_efficiency,
            &mut out.strouhal,
            &mut out.kick_frequency_hz,
            &mut out.kick_amplitude_m,
            &mut out.propulsive_efficiency,
            &mut out.cost_of_transport_j_per_m,
            &mut out.mean_max_activity,
            &mut out.muscle_work_j,
        ] {
            *x = x.filter(|v| v.is_finite());
        }
        out
    }

    /// Writes `dir/results.json`, atomically and synced (a crash leaves the
    /// old record or the new one); returns its path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, ResultsError> {
        let path = dir.join(RESULTS_FILE);
        crate::files::write_atomic(&path, self.to_json_pretty().as_bytes())?;
        Ok(path)
    }
}

/// SI to display unit: η_P is shown in %.
fn display_scale(f: Figure) -> f64 {
    if f == Figure::PropulsiveEfficiency {
        100.0
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::quality::Check;

    fn check(x: Option<f64>) -> Check {
        Check::new(
            "residual",
            "root residual / body weight",
            x,
            "",
            [None, Some(0.05)],
            [None, Some(0.25)],
            Verdict::Questionable,
            "test",
        )
    }

    #[test]
    fn check_outcomes_follow_the_ranges() {
        assert_eq!(check(Some(0.01)).outcome, Verdict::Valid);
        assert_eq!(check(Some(0.05)).outcome, Verdict::Valid);
        assert_eq!(check(Some(0.1)).outcome, Verdict::Questionable);
        assert_eq!(check(Some(5.0)).outcome, Verdict::Invalid);
        assert_eq!(check(Some(f64::INFINITY)).outcome, Verdict::Invalid);
        assert_eq!(check(Some(f64::NAN)).outcome, Verdict::Questionable);
        assert_eq!(check(None).outcome, Verdict::Questionable);
        assert!(
            check(Some(5.0)).message.contains("5"),
            "{}",
            check(Some(5.0)).message
        );
        // An infinite figure still serialises (JSON has no infinity).
        let s = serde_json::to_string(&check(Some(f64::INFINITY))).unwrap();
        let back: Check = serde_json::from_str(&s).unwrap();
        assert_eq!(back.outcome, Verdict::Invalid);
    }

    #[test]
    fn the_worst_check_decides_and_invalid_figures_are_not_shown() {
        let q = Quality::from_checks(vec![check(Some(0.01)), check(Some(0.1))]);
        assert_eq!(q.verdict, Verdict::Questionable);
        let q2 = Quality::from_checks(vec![check(Some(0.1)), check(Some(9.0))]);
        assert_eq!(q2.verdict, Verdict::Invalid);
        assert!(q2.reason().contains('9'));
        let mut r = Results {
            mean_thrust_n: Some(15843.0),
            propulsive_efficiency: Some(0.2),
            quality: q2,
            ..Default::default()
        };
        assert_eq!(r.show(Figure::MeanThrust).text, NOT_SHOWN);
        assert_eq!(r.trusted(Figure::MeanThrust), None);
        assert_eq!(r.per_kick(Figure::MeanThrust), None);
        r.quality = q;
        assert_eq!(r.show(Figure::MeanThrust).text, "15843.0");
        assert_eq!(r.show(Figure::PropulsiveEfficiency).text, "20.0");
        assert_eq!(r.show(Figure::MeanThrust).verdict, Verdict::Questionable);
    }

    #[test]
    fn round_trip_keeps_unknown_keys_and_old_files_are_not_trusted() {
        let mut r = Results {
            mean_thrust_n: Some(99.1),
            quality: Quality::from_checks(vec![check(Some(0.0))]),
            ..Default::default()
        };
        r.valid = true;
        r.extra
            .insert("label".into(), Value::String("strong".into()));
        let back = Results::from_slice(r.to_json_pretty().as_bytes(), "x").unwrap();
        assert_eq!(back, r);
        assert_eq!(back.extra_str("label"), Some("strong"));
        // Version 1, marked valid: questionable (no checks behind it).
        let v1 = Results::from_slice(br#"{"valid": true, "mean_thrust_n": 41.5}"#, "x").unwrap();
        assert_eq!(v1.verdict(), Verdict::Questionable);
        assert_eq!(v1.value(Figure::MeanThrust), Some(41.5));
        let v1 = Results::from_slice(
            br#"{"valid": false, "notes": ["only 1 kick"], "mean_thrust_n": 41.5}"#,
            "x",
        )
        .unwrap();
        assert_eq!(v1.verdict(), Verdict::Invalid);
        assert_eq!(v1.quality.reason(), "only 1 kick");
        for bad in [
            &b"[1]"[..],
            b"{\"schema\": \"other\"}",
            b"{\"mean_thrust_n\": \"x\"}",
            b"{",
        ] {
            assert!(Results::from_slice(bad, "bad.json").is_err());
        }
        let newer = Results::from_slice(br#"{"schema_version": 99}"#, "n.json").unwrap_err();
        assert!(newer.to_string().contains("newer"), "{newer}");
    }
}
