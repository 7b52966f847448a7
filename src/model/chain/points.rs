//! The chain's first stage: the input checked, then its points in metres.
//! Points the tracker did not see are gaps; a gap longer than can be bridged
//! splits the run into stretches, and the stretch with the most whole kicks
//! is solved (the others are listed as excluded kicks).

use super::stages::toe_kicks;
use super::{ExcludedKick, SolveError, SolveInput, VelocityInput};
use crate::body::points::{GapReport, KinematicsError, PointSeries, Units};
use crate::model::kinematics::Kick;

/// A gap-free stretch: whole kicks in it, its frames, its filled points.
type Stretch = (
    usize,
    std::ops::Range<usize>,
    PointSeries,
    GapReport,
    Vec<Kick>,
);

/// Longest gap bridged, seconds (also capped by `max_gap_frames`).
pub const MAX_GAP_S: f64 = 0.08;

/// The points solved, their gaps and what the gaps cost.
pub(super) struct FilledPoints {
    pub points: PointSeries,
    pub gaps: GapReport,
    pub kicks_excluded: Vec<ExcludedKick>,
    pub px_per_m: Option<f64>,
}

/// Input that cannot be solved at all.
pub(super) fn check_input(input: &SolveInput) -> Result<(), SolveError> {
    let st = &input.settings;
    if !(input.height_m.is_finite() && input.height_m > 0.5 && input.height_m < 3.0) {
        return Err(SolveError::Input(format!(
            "height {} m: give the athlete's height in metres (0.5–3)",
            input.height_m
        )));
    }
    if let Some(m) = input.mass_kg
        && !(m.is_finite() && m > 0.0)
    {
        return Err(SolveError::Input(format!(
            "mass {m} kg: give the athlete's mass as a positive number of kilograms"
        )));
    }
    if !(st.strength_scale.is_finite() && st.strength_scale > 0.0) {
        return Err(SolveError::Input(format!(
            "strength scale {}: it multiplies muscle strengths and must be a positive number",
            st.strength_scale
        )));
    }
    if !(st.rho_kg_m3.is_finite() && st.rho_kg_m3 > 0.0) {
        return Err(SolveError::Input(format!(
            "water density {} kg/m³ must be a positive number",
            st.rho_kg_m3
        )));
    }
    match &input.velocity {
        VelocityInput::Constant(v) if !v.is_finite() => {
            return Err(SolveError::Input("the velocity is not a number".into()));
        }
        VelocityInput::Series { t_s, v_m_s } if t_s.len() != v_m_s.len() => {
            return Err(SolveError::Input(
                "the velocity series has unequal time and speed columns".into(),
            ));
        }
        _ => {}
    }
    Ok(())
}

/// Stage 1: the stretch to solve, its gaps filled, in metres; notes say
/// what was cleared, bridged, scaled and left out.
pub(super) fn points_in_metres(
    input: &SolveInput,
    notes: &mut Vec<String>,
) -> Result<FilledPoints, SolveError> {
    let st = &input.settings;
    let nf = input.kinematics.frames();
    if nf < 8 {
        return Err(KinematicsError::TooFewFrames { need: 8, got: nf }.into());
    }

    // 1. Points in metres. Points the tracker did not see are gaps; a gap
    // longer than can be bridged splits the run into stretches, and the
    // stretch with the most whole kicks is solved (the others are listed).
    let mut raw = input.kinematics.clone();
    let cleared = raw.clear_uncertain();
    if cleared > 0 {
        notes.push(format!(
            "{cleared} tracked points were not seen with confidence and are treated as gaps"
        ));
    }
    // A gap is bridged only while it is short against a kick: a cubic
    // across 0.08 s (a fifth of a 2.75 Hz kick) keeps a toe's turn within
    // about 1 % in amplitude; across half a kick it cuts the turn and the
    // Strouhal number with it (seen on starved recordings: St 7–9 % low).
    let dt_s = {
        let mut d: Vec<f64> = raw.t_s.windows(2).map(|w| w[1] - w[0]).collect();
        crate::analysis::stats::median(&mut d).unwrap_or(f64::NAN)
    };
    let max_gap = if dt_s.is_finite() && dt_s > 0.0 {
        st.max_gap_frames
            .min(((MAX_GAP_S / dt_s) + 1e-9).floor() as usize)
            .max(1)
    } else {
        st.max_gap_frames
    };
    let stretches = raw.stretches(max_gap, 8);
    if stretches.is_empty() {
        // Nothing to solve: say which point is missing.
        let mut k = raw.clone();
        k.fill_gaps(max_gap, input.body.elbow_ratio)?;
        return Err(SolveError::Input(
            "no stretch of 8 frames without a long gap".into(),
        ));
    }
    let mut px_per_m = None;
    let metres = match raw.units {
        Units::Metres => raw.to_metres(None)?,
        Units::Pixels { px_per_m: own } => {
            let s = match st.px_per_m.or(own) {
                Some(s) => s,
                None => {
                    let longest = stretches
                        .iter()
                        .max_by_key(|r| r.len())
                        .cloned()
                        .unwrap_or(0..nf);
                    let mut k = raw.slice(longest);
                    k.fill_gaps(max_gap, input.body.elbow_ratio)?;
                    let s = k.scale_from_height(
                        input.height_m,
                        input.body.toe_to_shoulder_over_stature,
                    )?;
                    notes.push(format!(
                        "pixel scale {s:.2} px/m from the height: toe-to-shoulder length = {} × height",
                        input.body.toe_to_shoulder_over_stature
                    ));
                    s
                }
            };
            px_per_m = Some(s);
            raw.to_metres(Some(s))?
        }
    };
    // Gaps up to a kick long are bridged from the neighbouring kicks (see
    // `PointSeries::bridge_periodic`); the kick period comes from the whole
    // kicks of the stretches as they are.
    let mut metres = metres;
    let mut durations: Vec<f64> = Vec::new();
    // Only a run with long gaps needs the period (the stretch loop below
    // does this work again for the run as solved).
    let has_long_gaps = !metres.long_gaps(max_gap).is_empty();
    for r in stretches.iter().filter(|_| has_long_gaps) {
        let mut k = metres.slice(r.clone());
        if k.fill_gaps(max_gap, input.body.elbow_ratio).is_err() {
            continue;
        }
        durations.extend(toe_kicks(&k).iter().map(|k| k.end_s - k.start_s));
    }
    if durations.len() >= 2 {
        let period_s = crate::analysis::stats::median(&mut durations).unwrap_or(f64::NAN);
        let bridged = metres.bridge_periodic(period_s, max_gap);
        if !bridged.is_empty() {
            notes.push(format!(
                "gaps of up to one kick ({period_s:.3} s) bridged from the neighbouring kicks: {}",
                bridged
                    .iter()
                    .map(|(n, c)| format!("{n} {c}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    let metres = metres;
    let stretches = metres.stretches(max_gap, 8);
    let long_gaps = metres.long_gaps(max_gap);
    let mut best: Option<Stretch> = None;
    let mut stretch_kicks: Vec<(std::ops::Range<usize>, Vec<Kick>)> = Vec::new();
    for r in &stretches {
        let mut k = metres.slice(r.clone());
        let Ok(rep) = k.fill_gaps(max_gap, input.body.elbow_ratio) else {
            continue;
        };
        let kicks = toe_kicks(&k);
        stretch_kicks.push((r.clone(), kicks.clone()));
        if best
            .as_ref()
            .is_none_or(|b| kicks.len() > b.0 || (kicks.len() == b.0 && r.len() > b.1.len()))
        {
            best = Some((kicks.len(), r.clone(), k, rep, kicks));
        }
    }
    let Some((_, chosen, points, gaps, _)) = best else {
        let mut k = metres.clone();
        k.fill_gaps(max_gap, input.body.elbow_ratio)?;
        return Err(SolveError::Input(
            "no stretch of the run could be filled".into(),
        ));
    };
    let mut kicks_excluded = Vec::new();
    let t_at = |f: usize| metres.t_s[f.min(nf - 1)];
    // Overlapping gaps of several points are one span of lost data.
    let mut spans: Vec<(std::ops::Range<usize>, Vec<&'static str>)> = Vec::new();
    for (r, l) in &long_gaps {
        match spans.last_mut() {
            Some((s, names)) if r.start <= s.end => {
                s.end = s.end.max(r.end);
                if !names.contains(&l.name()) {
                    names.push(l.name());
                }
            }
            _ => spans.push((r.clone(), vec![l.name()])),
        }
    }
    for (r, names) in &spans {
        kicks_excluded.push(ExcludedKick {
            start_s: t_at(r.start.saturating_sub(1)),
            end_s: t_at(r.end),
            reason: format!(
                "{} missing for up to {} frames ({:.2}–{:.2} s), longer than the {} that can be bridged",
                names.join(", "),
                r.len(),
                t_at(r.start),
                t_at(r.end - 1),
                max_gap
            ),
        });
    }
    for (r, ks) in &stretch_kicks {
        if *r == chosen {
            continue;
        }
        for k in ks {
            kicks_excluded.push(ExcludedKick {
                start_s: k.start_s,
                end_s: k.end_s,
                reason: format!(
                    "in the stretch {:.2}–{:.2} s, apart from the solved one ({:.2}–{:.2} s) by a gap",
                    t_at(r.start),
                    t_at(r.end - 1),
                    t_at(chosen.start),
                    t_at(chosen.end - 1)
                ),
            });
        }
    }
    kicks_excluded.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    if chosen != (0..nf) {
        notes.push(format!(
            "solved the stretch {:.2}–{:.2} s: {} gap(s) longer than {} frames split the run",
            t_at(chosen.start),
            t_at(chosen.end - 1),
            spans.len(),
            max_gap
        ));
    }
    Ok(FilledPoints {
        points,
        gaps,
        kicks_excluded,
        px_per_m,
    })
}
