//! The checks behind a solve's verdict ([`Quality`], kept in results.json):
//! each compares one figure of the solve with limits that say when the
//! result can be trusted, and why those limits. Muscle checks decide the
//! muscle figures; the others decide everything.

use super::chain::SolveOutput;
use crate::body::Landmark;
use crate::body::points::{BRIDGED_CONFIDENCE, LOW_CONFIDENCE};
use serde::{Deserialize, Serialize};

/// How far a result can be trusted. Ordered: a worse verdict compares greater.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Valid,
    Questionable,
    Invalid,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Valid => "valid",
            Verdict::Questionable => "questionable",
            Verdict::Invalid => "invalid",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One check behind a verdict: the figure, the limits it was held to, the
/// outcome and why those limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Check {
    /// Stable key, e.g. `root_residual_force`.
    pub name: String,
    /// What the figure is, in words.
    pub description: String,
    pub figure: Option<f64>,
    pub unit: String,
    /// The figure is valid inside this range (null: unbounded side).
    pub valid_range: [Option<f64>; 2],
    /// Outside `valid_range` but inside this one: questionable; outside
    /// both: invalid. Equal to `valid_range` where there is no middle.
    pub questionable_range: [Option<f64>; 2],
    /// Outcome when the figure could not be computed.
    pub if_missing: Verdict,
    pub outcome: Verdict,
    /// Why these limits (sources, reasoning).
    pub why: String,
    /// Plain words for people when the check did not pass.
    pub message: String,
    /// Decides only the muscle figures (W_M, η_P, activity, C_S).
    pub muscles: bool,
}

impl Default for Check {
    fn default() -> Self {
        Self {
            name: String::new(),
            description: String::new(),
            figure: None,
            unit: String::new(),
            valid_range: [None, None],
            questionable_range: [None, None],
            if_missing: Verdict::Questionable,
            outcome: Verdict::Questionable,
            why: String::new(),
            message: String::new(),
            muscles: false,
        }
    }
}

fn inside(x: f64, r: [Option<f64>; 2]) -> bool {
    r[0].is_none_or(|lo| x >= lo) && r[1].is_none_or(|hi| x <= hi)
}

fn fmt_range(r: [Option<f64>; 2], unit: &str) -> String {
    let u = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    match r {
        [Some(a), Some(b)] => format!("{}–{}{u}", g(a), g(b)),
        [Some(a), None] => format!("≥ {}{u}", g(a)),
        [None, Some(b)] => format!("≤ {}{u}", g(b)),
        [None, None] => "any".into(),
    }
}

/// A compact number for messages (4 significant digits).
fn g(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&x.abs()) {
        let d = (3 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
        let s = format!("{x:.d$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{x:.3e}")
    }
}

impl Check {
    /// A check with its outcome decided from the figure. (Each argument is
    /// one documented field of the check, so a builder would add nothing.)
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: &str,
        description: &str,
        figure: Option<f64>,
        unit: &str,
        valid_range: [Option<f64>; 2],
        questionable_range: [Option<f64>; 2],
        if_missing: Verdict,
        why: &str,
    ) -> Self {
        let figure = figure.filter(|x| !x.is_nan());
        let outcome = match figure {
            None => if_missing,
            Some(x) if inside(x, valid_range) => Verdict::Valid,
            Some(x) if inside(x, questionable_range) => Verdict::Questionable,
            Some(_) => Verdict::Invalid,
        };
        let message = match (outcome, figure) {
            (Verdict::Valid, _) => String::new(),
            (_, None) => format!("{description}: could not be computed"),
            (_, Some(x)) => format!(
                "{description} {}{} (valid {})",
                g(x),
                if unit.is_empty() {
                    String::new()
                } else {
                    format!(" {unit}")
                },
                fmt_range(valid_range, unit)
            ),
        };
        Self {
            name: name.into(),
            description: description.into(),
            figure: figure.map(|x| {
                if x.is_finite() {
                    x
                } else {
                    f64::MAX.copysign(x)
                }
            }),
            unit: unit.into(),
            valid_range,
            questionable_range,
            if_missing,
            outcome,
            why: why.into(),
            message,
            muscles: false,
        }
    }

    /// A yes/no check: `ok` passes, otherwise `fail` with `message`.
    pub fn flag(
        name: &str,
        description: &str,
        ok: bool,
        fail: Verdict,
        message: &str,
        why: &str,
    ) -> Self {
        Self {
            name: name.into(),
            description: description.into(),
            figure: Some(if ok { 1.0 } else { 0.0 }),
            unit: String::new(),
            valid_range: [Some(1.0), Some(1.0)],
            questionable_range: if fail == Verdict::Questionable {
                [Some(0.0), Some(1.0)]
            } else {
                [Some(1.0), Some(1.0)]
            },
            if_missing: fail,
            outcome: if ok { Verdict::Valid } else { fail },
            why: why.into(),
            message: if ok { String::new() } else { message.into() },
            muscles: false,
        }
    }

    /// The limits as text, for tables.
    pub fn limits_text(&self) -> String {
        let v = fmt_range(self.valid_range, &self.unit);
        if self.questionable_range == self.valid_range {
            format!("valid {v}")
        } else {
            format!(
                "valid {v}; questionable {}",
                fmt_range(self.questionable_range, &self.unit)
            )
        }
    }
}

/// The verdict and the checks behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Quality {
    /// The worst outcome of all checks.
    pub verdict: Verdict,
    /// The worst outcome of the checks that are not about muscles: it
    /// decides thrust, W_O, St, frequency and amplitude.
    pub thrust_verdict: Verdict,
    pub checks: Vec<Check>,
    /// The messages of the checks that did not pass, worst first.
    pub reasons: Vec<String>,
}

impl Default for Quality {
    /// A record without checks (an older poolside wrote it) is not trusted
    /// blindly.
    fn default() -> Self {
        Self {
            verdict: Verdict::Questionable,
            thrust_verdict: Verdict::Questionable,
            checks: Vec::new(),
            reasons: vec!["no quality checks in this results file (written by an older poolside): solve the run again".into()],
        }
    }
}

impl Quality {
    pub fn from_checks(checks: Vec<Check>) -> Self {
        let verdict = checks
            .iter()
            .map(|c| c.outcome)
            .max()
            .unwrap_or(Verdict::Valid);
        let thrust_verdict = checks
            .iter()
            .filter(|c| !c.muscles)
            .map(|c| c.outcome)
            .max()
            .unwrap_or(Verdict::Valid);
        let mut failed: Vec<&Check> = checks
            .iter()
            .filter(|c| c.outcome != Verdict::Valid)
            .collect();
        failed.sort_by_key(|c| std::cmp::Reverse(c.outcome));
        let reasons = failed.iter().map(|c| c.message.clone()).collect();
        Self {
            verdict,
            thrust_verdict,
            checks,
            reasons,
        }
    }

    /// The first reason, for one-line displays.
    pub fn reason(&self) -> &str {
        self.reasons.first().map_or("", String::as_str)
    }

    /// The verdict that decides a figure: all checks for a muscle figure,
    /// the others (`thrust_verdict`) for the rest.
    pub fn verdict_for(&self, muscle_figure: bool) -> Verdict {
        if muscle_figure {
            self.verdict
        } else {
            self.thrust_verdict
        }
    }

    /// The first reason that bears on a figure (muscle or not).
    pub fn reason_for(&self, muscle_figure: bool) -> String {
        let mut failed: Vec<&Check> = self
            .checks
            .iter()
            .filter(|c| c.outcome != Verdict::Valid && (muscle_figure || !c.muscles))
            .collect();
        failed.sort_by_key(|c| std::cmp::Reverse(c.outcome));
        failed
            .first()
            .map(|c| c.message.clone())
            .unwrap_or_else(|| self.reason().to_string())
    }

    pub fn check(&self, name: &str) -> Option<&Check> {
        self.checks.iter().find(|c| c.name == name)
    }
}

/// Standard gravity, m/s² (body weight = m g).
const G_M_S2: f64 = 9.80665;

/// Names of the checks that decide only the muscle figures (W_M, η_P,
/// activity, C_S); the others decide every figure.
pub const MUSCLE_CHECKS: [&str; 11] = [
    "muscle_step",
    "energy_closure",
    "joint_work_over_water_work",
    "recruitment_infeasible_share",
    "recruitment_unmet_moment",
    "activity_above_one_share",
    "root_residual_force",
    "root_residual_moment",
    "trim_moment",
    "residual_reduction_translation",
    "residual_reduction_rotation",
];

pub fn is_muscle_check(name: &str) -> bool {
    MUSCLE_CHECKS.contains(&name)
}

/// Relative deviation of the rigid links (foot, shank, thigh, trunk) from
/// their mean length over the solved frames: (RMS, worst).
pub fn link_length_deviation(out: &SolveOutput) -> (Option<f64>, Option<f64>) {
    let links = [
        (Landmark::ToeTip, Landmark::Ankle, out.lengths.foot_m),
        (Landmark::Ankle, Landmark::Knee, out.lengths.shank_m),
        (Landmark::Knee, Landmark::Hip, out.lengths.thigh_m),
        (Landmark::Hip, Landmark::Shoulder, out.lengths.trunk_m),
    ];
    let (mut sq, mut n, mut worst) = (0.0, 0usize, 0.0f64);
    for f in out.frames_solved.clone() {
        let Some(p) = out.points.points.get(f) else {
            continue;
        };
        for (a, b, mean) in links {
            let (pa, pb) = (p[a.index()], p[b.index()]);
            let d = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2)).sqrt();
            let r = if mean > 0.0 && d.is_finite() {
                (d - mean).abs() / mean
            } else {
                f64::INFINITY
            };
            sq += r * r;
            n += 1;
            worst = worst.max(r);
        }
    }
    if n == 0 {
        return (None, None);
    }
    (Some((sq / n as f64).sqrt()), Some(worst))
}

/// Largest distance of any point from the hip, over the height.
fn body_extent(out: &SolveOutput) -> Option<f64> {
    let mut worst: f64 = 0.0;
    for f in out.frames_solved.clone() {
        let p = out.points.points.get(f)?;
        let h = p[Landmark::Hip.index()];
        for l in Landmark::ALL {
            let q = p[l.index()];
            let d = ((q[0] - h[0]).powi(2) + (q[1] - h[1]).powi(2)).sqrt();
            worst = worst.max(if d.is_finite() { d } else { f64::INFINITY });
        }
    }
    Some(worst / out.height_m)
}

/// Share of the solved frames' points that were not seen with confidence
/// (interpolated across a gap or dropped frame, or coasted by the tracker).
/// Shares of the solved points (elbow aside) that were (interpolated or
/// tracked with low confidence, bridged from the neighbouring kicks).
fn unmeasured_shares(out: &SolveOutput) -> (Option<f64>, Option<f64>) {
    let (mut bad, mut bridged, mut all) = (0usize, 0usize, 0usize);
    for f in out.frames_solved.clone() {
        let Some(c) = out.points.confidence.get(f) else {
            return (None, None);
        };
        for l in Landmark::ALL {
            if l == Landmark::Elbow {
                continue;
            }
            all += 1;
            let c = c[l.index()];
            if c == BRIDGED_CONFIDENCE {
                bridged += 1;
            } else if c < LOW_CONFIDENCE {
                bad += 1;
            }
        }
    }
    let share = |n: usize| (all > 0).then(|| n as f64 / all as f64);
    (share(bad), share(bridged))
}

/// All checks of a solve.
pub fn assess(out: &SolveOutput) -> Quality {
    use Verdict::{Invalid, Questionable};
    let mut c = Vec::new();
    let used = out.kicks.len();
    c.push(Check::new(
        "kicks_used",
        "whole kicks solved",
        Some(used as f64),
        "",
        [Some(2.0), None],
        [Some(2.0), None],
        Invalid,
        "kick frequency, amplitude, Strouhal number and means over whole cycles need at least two whole kicks",
    ));
    let solved_s = match (
        out.points.t_s.get(out.frames_solved.start),
        out.frames_solved
            .end
            .checked_sub(1)
            .and_then(|i| out.points.t_s.get(i)),
    ) {
        (Some(a), Some(b)) => b - a,
        _ => 0.0,
    };
    let span_s = out.input_span_s[1] - out.input_span_s[0];
    c.push(Check::new(
        "share_solved",
        "share of the recording's time solved in whole kicks",
        (span_s > 0.0).then(|| solved_s / span_s),
        "",
        [Some(0.5), None],
        [Some(0.2), None],
        Invalid,
        "the kicks solved come from data without unbridgeable gaps; when most of the run had to be left out the kicks solved may not represent it",
    ));
    let (link_rms, link_worst) = link_length_deviation(out);
    c.push(Check::new(
        "link_length_rms",
        "RMS change of the rigid links' lengths (foot, shank, thigh, trunk), relative",
        link_rms,
        "",
        [None, Some(0.05)],
        [None, Some(0.15)],
        Invalid,
        "segments are rigid: skin markers and a planar view of a slightly rolling body change apparent lengths by a few per cent; more means points on the wrong marker",
    ));
    c.push(Check::new(
        "link_length_worst",
        "largest change of a rigid link's length, relative",
        link_worst,
        "",
        [None, Some(0.25)],
        [None, Some(0.6)],
        Invalid,
        "a single frame may be off by a quarter near occlusion or a splash; a link that changes by more than 60 % means a swapped or lost marker reached the solve",
    ));
    c.push(Check::new(
        "body_extent",
        "farthest point from the hip, over the height",
        body_extent(out),
        "",
        [None, Some(1.0)],
        [None, Some(1.0)],
        Invalid,
        "with arms overhead the finger tips are about 0.75 of the stature from the hip; no point of the body can be farther than the stature",
    ));
    let (uncertain, bridged) = unmeasured_shares(out);
    c.push(Check::new(
        "points_uncertain_share",
        "share of points interpolated or tracked with low confidence",
        uncertain,
        "",
        [None, Some(0.25)],
        [None, Some(0.5)],
        Invalid,
        "short gaps and dropped frames are bridged smoothly; at ~18 frames a kick, bridging a quarter of the points keeps the kick's shape (the validity table tests 15 % drops), half of them does not",
    ));
    c.push(Check::new(
        "points_bridged_share",
        "share of points bridged from the neighbouring kicks",
        bridged,
        "",
        [None, Some(0.4)],
        [None, Some(0.6)],
        Invalid,
        "a gap of up to one kick is filled from the kicks beside it, which underwater kicking repeats closely (0.2 cm worst error on the virtual swimmer's 15-frame gap); once more than two points in five are copies the kicks are no longer measured independently, and past three in five the run is mostly copies",
    ));
    // Physical plausibility for a human doing underwater undulatory swimming.
    let h = out.height_m;
    c.push(Check::new(
        "mean_velocity",
        "mean swimming speed",
        out.mean_velocity_m_s,
        "m/s",
        [Some(0.3), Some(3.0)],
        [Some(0.1), Some(3.5)],
        Invalid,
        "elite underwater kicking reaches about 2.2 m/s; under 0.3 m/s the swimmer is hardly moving and Lighthill's assumption of forward speed fails",
    ));
    c.push(Check::new(
        "kick_frequency",
        "kick frequency",
        out.kick_frequency_hz,
        "Hz",
        [Some(1.0), Some(3.5)],
        [Some(0.6), Some(4.5)],
        Invalid,
        "swimmers kick underwater at 1.5–3 Hz (thesis ch. 5: 2.75 Hz); frequencies outside 0.6–4.5 Hz are not human dolphin kicks",
    ));
    c.push(Check::new(
        "kick_amplitude",
        "toe amplitude over the height",
        out.kick_amplitude_m.map(|a| a / h),
        "",
        [Some(0.12), Some(0.6)],
        [Some(0.06), Some(0.8)],
        Invalid,
        "toe peak-to-peak amplitudes are 0.5–0.8 m for 1.7–1.9 m swimmers (thesis 0.66 m): 0.3–0.45 of the stature",
    ));
    c.push(Check::new(
        "strouhal",
        "Strouhal number",
        out.strouhal,
        "",
        [Some(0.3), Some(1.6)],
        [Some(0.2), Some(2.0)],
        Invalid,
        "human underwater kicking has St 0.6–1.1 (thesis 0.96); efficient swimmers and fish 0.2–0.4",
    ));
    c.push(Check::new(
        "mean_thrust",
        "mean thrust",
        Some(out.lighthill.mean_thrust_n),
        "N",
        [Some(0.0), Some(500.0)],
        [Some(0.0), Some(1000.0)],
        Invalid,
        "a swimmer kicking forward at steady speed makes positive mean thrust that balances a drag of the order of 100 N at 2 m/s (thesis 99 N); 1 kN is ten times that",
    ));
    c.push(Check::new(
        "peak_thrust",
        "peak thrust",
        Some(out.lighthill.peak_thrust_n),
        "N",
        [None, Some(3000.0)],
        [None, Some(6000.0)],
        Invalid,
        "the thesis's peak is 841 N; several kN at the feet would take a force no leg can make",
    ));
    // Inputs: refused outright when not positive numbers; marked here when
    // merely unusual.
    c.push(Check::new(
        "height",
        "athlete's height",
        Some(h),
        "m",
        [Some(1.2), Some(2.3)],
        [Some(0.5), Some(3.0)],
        Invalid,
        "the body model scales de Leva's adult proportions; outside adult statures they do not hold",
    ));
    if let Some(m) = out.mass_kg {
        c.push(Check::new(
            "mass",
            "athlete's mass",
            Some(m),
            "kg",
            [Some(30.0), Some(150.0)],
            [Some(15.0), Some(250.0)],
            Invalid,
            "de Leva's segment fractions are for adults; a mass outside 30–150 kg is unusual for a swimmer",
        ));
    }
    // Muscles.
    match &out.muscles {
        None => c.push(Check::flag(
            "muscle_step",
            "the musculoskeletal step ran",
            false,
            Questionable,
            "the muscle step did not run: muscle work, efficiency and activity are not available",
            "without the muscle step only the hydrodynamic figures exist",
        )),
        Some(m) => {
            let n = m.t_s.len().max(1) as f64;
            c.push(Check::new(
                "recruitment_infeasible_share",
                "share of samples the muscles could not balance",
                Some(m.infeasible.len() as f64 / n),
                "",
                [None, Some(0.0)],
                [None, Some(0.01)],
                Invalid,
                "where the muscles cannot make the joint moments the muscle forces there are not a solution; a few isolated samples may be noise, more mean the moments are not human",
            ));
            let above = m.max_activity.iter().filter(|&&a| a > 1.0).count() as f64 / n;
            c.push(Check::new(
                "activity_above_one_share",
                "share of samples with a muscle above its maximal strength",
                Some(above),
                "",
                [None, Some(0.05)],
                [None, Some(0.5)],
                Invalid,
                "activity above 1 is force beyond the muscle's strength (thesis eq. 4.5); brief excursions can come from noise, sustained ones mean the model or the loads are wrong",
            ));
            if let Some(mass) = out.mass_kg {
                let bw = mass * G_M_S2;
                let worst = m.infeasible.iter().map(|x| x.1).fold(0.0, f64::max);
                c.push(Check::new(
                    "recruitment_unmet_moment",
                    "largest joint moment the muscles could not make, over weight × height",
                    Some(worst / (bw * h)),
                    "",
                    [None, Some(0.001)],
                    [None, Some(0.01)],
                    Invalid,
                    "an unmet moment of 0.1 % of weight × height (about 1.5 N·m) is within the noise of measured kinematics; 1 % (15 N·m) is a joint the model cannot drive",
                ));
                let rms_f = (m
                    .residual_force_n
                    .iter()
                    .map(|f| f[0] * f[0] + f[1] * f[1])
                    .sum::<f64>()
                    / n)
                    .sqrt();
                // The mean moment is the trim (its own check below); the
                // residual check is on what varies.
                let mean_m = m.residual_moment_nm.iter().sum::<f64>() / n;
                let rms_m = (m
                    .residual_moment_nm
                    .iter()
                    .map(|x| (x - mean_m).powi(2))
                    .sum::<f64>()
                    / n)
                    .sqrt();
                c.push(Check::new(
                    "root_residual_force",
                    "RMS root residual force over body weight",
                    Some(rms_f / bw),
                    "",
                    [None, Some(0.05)],
                    [None, Some(0.25)],
                    Invalid,
                    "a residual force at the root means the kinematics and loads disagree; OpenSim's guideline (Hicks et al. 2015) is below about 5 % of the largest external force",
                ));
                c.push(Check::new(
                    "root_residual_moment",
                    "RMS root residual moment less its mean (the trim) over weight × height",
                    Some(rms_m / (bw * h)),
                    "",
                    [None, Some(0.01)],
                    [None, Some(0.05)],
                    Invalid,
                    "Hicks et al. 2015: residual moments below about 1 % of the centre of mass height times the largest external force",
                ));
                if let Some(r) = &m.residual_reduction {
                    c.push(Check::new(
                        "trim_moment",
                        "mean root moment (the swimmer's trim) over what hands and forearms can hold",
                        r.trim_capacity_nm
                            .filter(|cap| *cap > 0.0)
                            .map(|cap| mean_m.abs() / cap),
                        "",
                        [None, Some(1.0)],
                        [None, Some(2.0)],
                        Questionable,
                        "a steady pitching moment is held by the hands, arms and head, which the planar chain does not load; the hands and forearms as a lifting surface (C_L about 1, Schleihauf 1979, Berger et al. 1995) at the run's speed bound it; beyond twice that no swimmer holds it",
                    ));
                    c.push(Check::new(
                        "residual_reduction_translation",
                        "largest change of the hip's path by the residual reduction",
                        Some(r.max_translation_m),
                        "m",
                        [None, Some(0.02)],
                        [None, Some(0.05)],
                        Invalid,
                        "OpenSim's residual reduction guideline (Hicks et al. 2015; OpenSim RRA documentation): the root's translations change by less than 2 cm; a path that must move more was not measured as the body moved",
                    ));
                    c.push(Check::new(
                        "residual_reduction_rotation",
                        "largest change of the body's rotation by the residual reduction",
                        Some(r.max_rotation_rad.to_degrees()),
                        "°",
                        [None, Some(2.0)],
                        [None, Some(5.0)],
                        Invalid,
                        "as for the translation: rotations change by less than 2° (Hicks et al. 2015)",
                    ));
                }
            }
            let e = &m.energy;
            c.push(Check::new(
                "energy_closure",
                "energy balance over the solved kicks, relative to its largest term",
                (e.largest_term_j > 0.0).then_some(e.closure_relative.abs()),
                "",
                [None, Some(0.001)],
                [None, Some(0.01)],
                Invalid,
                "the work of the joint moments, the root residual and the loads must equal the change of the body's energy (equations of motion); beyond quadrature error (0.1 %) a load or a term is missing",
            ));
            if let Some(r) = e.joint_work_over_water_work {
                let residual_share = (e.residual_force_work_j + e.residual_moment_work_j).abs()
                    / e.largest_term_j.max(1e-12);
                c.push(Check::new(
                    "joint_work_over_water_work",
                    "work of the joints over the work done on the water (W_O + wake energy)",
                    Some(r),
                    "",
                    [Some(0.8), Some(1.25)],
                    [Some(0.5), Some(2.0)],
                    Invalid,
                    &format!(
                        "over whole kicks the joints do the work the water takes (Lighthill 1971) up to the residual's share ({:.0} % of the largest term here); a ratio far from 1 means the kinematics ask for forces the water does not give",
                        100.0 * residual_share
                    ),
                ));
            }
        }
    }
    for x in &mut c {
        x.muscles = is_muscle_check(&x.name);
    }
    Quality::from_checks(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_messages_never_panic() {
        for (x, want) in [
            (0.0, "0"),
            (-0.0, "0"),
            (0.05, "0.05"),
            (1234.5, "1234"),
            (1e308, "1.000e308"),
            (f64::INFINITY, "inf"),
            (5e-324, "4.941e-324"),
        ] {
            assert_eq!(g(x), want);
        }
        assert_eq!(g(f64::NAN), "NaN");
    }

    /// The documented table of checks is the one in the code.
    #[test]
    fn every_check_is_documented() {
        let doc = include_str!("../../docs/quality.md");
        let out =
            crate::model::chain::solve_chain(&crate::bench::synthetic_solve_input(3)).unwrap();
        for c in &out.quality.checks {
            assert!(
                doc.contains(&format!("| `{}` |", c.name)),
                "{} is not in docs/quality.md",
                c.name
            );
        }
    }

    #[test]
    fn muscle_checks_are_named_as_assess_names_them() {
        let src = include_str!("quality.rs");
        for n in MUSCLE_CHECKS {
            assert!(src.matches(&format!("\"{n}\"")).count() >= 2, "{n}");
        }
    }
}
