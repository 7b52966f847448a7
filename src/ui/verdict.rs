//! How every screen shows a solver result's trust: a badge with the
//! verdict and its reason, figures that read "—" when invalid and carry a
//! mark when questionable, and the table of checks behind the verdict.

use crate::model::quality::{Check, Verdict};
use crate::run::results::{Figure, Results};
use eframe::egui::{self, Color32, RichText};

pub const VALID_COLOR: Color32 = Color32::from_rgb(30, 140, 60);
pub const QUESTIONABLE_COLOR: Color32 = Color32::from_rgb(200, 120, 0);
pub const INVALID_COLOR: Color32 = Color32::from_rgb(200, 30, 30);

/// Mark after a questionable figure.
pub const QUESTIONABLE_MARK: &str = "(?)";

pub fn color(v: Verdict) -> Color32 {
    match v {
        Verdict::Valid => VALID_COLOR,
        Verdict::Questionable => QUESTIONABLE_COLOR,
        Verdict::Invalid => INVALID_COLOR,
    }
}

/// "valid", or the verdict with its first reason.
pub fn line(r: &Results) -> String {
    match r.verdict() {
        Verdict::Valid => "result valid: every check passed".into(),
        v => format!("result {v}: {}", r.quality.reason()),
    }
}

/// The verdict in colour; hovering lists every reason.
pub fn badge(ui: &mut egui::Ui, r: &Results) -> egui::Response {
    let v = r.verdict();
    let resp = ui.colored_label(color(v), RichText::new(line(r)).strong());
    if r.quality.reasons.len() > 1 {
        resp.on_hover_text(r.quality.reasons.join("\n"))
    } else {
        resp
    }
}

/// A figure with its unit as text: "—" when invalid, a mark when
/// questionable, "39.8 ± 0.6 N" where the result carries its uncertainty.
pub fn figure_text(r: &Results, f: Figure) -> (String, Verdict, String) {
    let s = r.show(f);
    // The Monte Carlo's SD where the result has one (`study::uncertainty`).
    let value = match r.show_with_spread(f) {
        Some((x, pm)) if s.text != crate::run::results::NOT_SHOWN => format!("{x} {pm}"),
        _ => s.text.clone(),
    };
    let text = if s.text == crate::run::results::NOT_SHOWN || f.unit().is_empty() {
        value
    } else {
        format!("{value} {}", f.unit())
    };
    let text = if s.verdict == Verdict::Questionable {
        format!("{text} {QUESTIONABLE_MARK}")
    } else {
        text
    };
    (text, s.verdict, s.reason)
}

/// One figure as a label: coloured by its verdict, the reason on hover.
pub fn figure(ui: &mut egui::Ui, r: &Results, f: Figure, size: Option<f32>) -> egui::Response {
    let (text, v, reason) = figure_text(r, f);
    let mut t = RichText::new(text).strong();
    if let Some(s) = size {
        t = t.size(s);
    }
    if v != Verdict::Valid {
        t = t.color(color(v));
    }
    let resp = ui.label(t);
    if reason.is_empty() {
        resp
    } else {
        resp.on_hover_text(reason)
    }
}

fn check_row(ui: &mut egui::Ui, c: &Check) {
    ui.colored_label(color(c.outcome), c.outcome.as_str());
    ui.label(&c.description);
    ui.label(match c.figure {
        Some(x) if x.abs() >= f64::MAX / 2.0 => "not finite".to_string(),
        Some(x) => format!("{x:.4} {}", c.unit),
        None => "—".into(),
    });
    ui.label(c.limits_text()).on_hover_text(&c.why);
    ui.end_row();
}

/// The checks behind the verdict, in a collapsible table (the "details"
/// one click from any "—").
pub fn details(ui: &mut egui::Ui, r: &Results, id: &str) {
    egui::CollapsingHeader::new(format!(
        "quality checks ({} of {} passed)",
        r.quality
            .checks
            .iter()
            .filter(|c| c.outcome == Verdict::Valid)
            .count(),
        r.quality.checks.len()
    ))
    .id_salt(id)
    .show(ui, |ui| {
        if r.quality.checks.is_empty() {
            ui.label(r.quality.reason());
        }
        egui::Grid::new(format!("{id}-grid"))
            .striped(true)
            .num_columns(4)
            .show(ui, |ui| {
                for c in &r.quality.checks {
                    check_row(ui, c);
                }
            });
        if !r.kicks_excluded.is_empty() {
            ui.small(format!("{} kick(s) left out:", r.kicks_excluded.len()));
            for k in &r.kicks_excluded {
                ui.small(format!("{:.2}–{:.2} s: {}", k.start_s, k.end_s, k.reason));
            }
        }
    });
}
