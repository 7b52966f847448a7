//! The feedback screen's kick table: every kick in a scroll area that
//! fills its panel, the kick under the cursor highlighted and scrolled to,
//! a click on a row moving the cursor to the kick's start. The solver's
//! kicks once a result exists (the ones its figures are over), the
//! velocity's troughs before; times from the run's start.

use super::rundata::RunData;
use crate::model::quality::Verdict;
use crate::run::results::{Figure, KickRow, Results};
use eframe::egui;

/// One row: the kick's span on the session clock and its cells.
#[derive(Debug, Clone, PartialEq)]
pub struct KickLine {
    pub start_s: f64,
    pub end_s: f64,
    pub cells: Vec<String>,
    /// The row's largest activity is over 1 (more than the muscles'
    /// strength).
    pub over_strength: bool,
}

/// The table: where its kicks come from, the header and the rows.
#[derive(Debug, Clone, PartialEq)]
pub struct KickTable {
    pub source: String,
    pub header: Vec<&'static str>,
    pub rows: Vec<KickLine>,
    /// The solver's activity column is shown (its explanation goes below).
    pub has_activity: bool,
}

/// A per-kick figure as text: "—" when the run's verdict rules the
/// figure out, or when there is none.
fn cell(r: &Results, f: Figure, v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() && r.quality.verdict_of(f) != Verdict::Invalid => {
            format!("{x:.decimals$}")
        }
        _ => "—".into(),
    }
}

/// The solver's kicks (`results.kicks`), or before a solve the kicks of
/// the velocity's troughs; `label` names the result shown.
pub fn table(run: &RunData, results: Option<(&Results, Option<&str>)>) -> KickTable {
    let t = |s: f64| format!("{:.2}", run.since_start_s(s));
    match results {
        Some((r, label)) if !r.kicks.is_empty() => {
            let left_out = r.kicks_excluded.len();
            let source = format!(
                "from the solver's result{} ({} kicks{})",
                label.map(|l| format!(" '{l}'")).unwrap_or_default(),
                r.kicks.len(),
                if left_out > 0 {
                    format!(", {left_out} more left out: see the quality checks")
                } else {
                    String::new()
                }
            );
            let act_ok = r.quality.verdict_of(Figure::MeanMaxActivity) != Verdict::Invalid;
            let rows = r
                .kicks
                .iter()
                .map(|k: &KickRow| KickLine {
                    start_s: k.start_s,
                    end_s: k.end_s,
                    cells: vec![
                        t(k.start_s),
                        format!("{:.3}", k.duration_s),
                        cell(r, Figure::KickFrequency, k.frequency_hz, 2),
                        k.mean_velocity_m_s
                            .filter(|v| v.is_finite())
                            .map_or_else(|| "—".into(), |v| format!("{v:.3}")),
                        cell(r, Figure::MeanThrust, k.mean_thrust_n, 1),
                        cell(r, Figure::PeakThrust, k.peak_thrust_n, 1),
                        cell(r, Figure::MeanMaxActivity, k.mean_max_activity, 2),
                    ],
                    over_strength: act_ok && k.mean_max_activity.is_some_and(|a| a > 1.0),
                })
                .collect();
            KickTable {
                source,
                header: vec![
                    "start\n(s)",
                    "duration\n(s)",
                    "frequency\n(Hz)",
                    "mean v\n(m/s)",
                    "mean thrust\n(N)",
                    "peak thrust\n(N)",
                    "largest activity\n(× max strength)",
                ],
                rows,
                has_activity: true,
            }
        }
        _ => KickTable {
            source: format!(
                "from the velocity's troughs ({} kicks; the solver's own kicks replace these once the run is solved)",
                run.kicks.len()
            ),
            header: vec![
                "start\n(s)",
                "duration\n(s)",
                "rate\n(Hz)",
                "mean v\n(m/s)",
                "swing\n(m/s)",
            ],
            rows: run
                .kicks
                .iter()
                .map(|k| KickLine {
                    start_s: k.start_s,
                    end_s: k.end_s,
                    cells: vec![
                        t(k.start_s),
                        format!("{:.3}", k.duration_s),
                        format!("{:.2}", k.rate_hz),
                        format!("{:.3}", k.mean_velocity_m_s),
                        format!("{:.3}", k.swing_m_s),
                    ],
                    over_strength: false,
                })
                .collect(),
            has_activity: false,
        },
    }
}

/// The kick whose span holds `cursor_s`.
pub fn current(rows: &[KickLine], cursor_s: f64) -> Option<usize> {
    rows.iter()
        .position(|k| cursor_s >= k.start_s && cursor_s < k.end_s)
}

/// What the activity column means; the run's verdict covers it (the
/// `activity_above_one_share` check, docs/quality.md).
pub const ACTIVITY_NOTE: &str = "largest activity: the most active muscle's force as a fraction of its maximal strength; over 1 the muscles would need more than their strength (marked red). The run's verdict covers it: the check 'activity_above_one_share' (quality checks, on the right).";

/// The table in `ui`, filling its height; returns the start of a clicked
/// kick (the cursor goes there).
pub fn show(ui: &mut egui::Ui, t: &KickTable, cursor_s: f64) -> Option<f64> {
    ui.horizontal_wrapped(|ui| {
        ui.strong(format!("Kicks ({})", t.rows.len()));
        ui.small(&t.source);
    });
    let cur = current(&t.rows, cursor_s);
    // Scrolled to once when the cursor enters another kick, so the
    // operator can still scroll the table by hand.
    let seen_id = ui.scope_id().with("kick-table-current");
    let seen: Option<Option<usize>> = ui.data(|d| d.get_temp(seen_id));
    let entered = seen != Some(cur);
    ui.data_mut(|d| d.insert_temp(seen_id, cur));
    let note_h = if t.has_activity { 40.0 } else { 0.0 };
    let mut clicked = None;
    let highlight = ui.visuals().selection.bg_fill.gamma_multiply(0.6);
    let stripe = ui.visuals().faint_bg_color;
    // Fixed column widths: the header stays above the scrolled rows and
    // lines up with them.
    let widths: Vec<f32> = std::iter::once(44.0)
        .chain(
            t.header
                .iter()
                .map(|h| if h.contains("activity") { 112.0 } else { 74.0 }),
        )
        .collect();
    let row_h = ui.text_style_height(&egui::TextStyle::Body) + 4.0;
    let cells = |ui: &mut egui::Ui, add: &mut dyn FnMut(usize, &mut egui::Ui)| {
        ui.horizontal(|ui| {
            ui.spacing_mut().item_spacing.x = 0.0;
            for (j, w) in widths.iter().enumerate() {
                ui.allocate_ui_with_layout(
                    egui::vec2(*w, row_h),
                    egui::Layout::left_to_right(egui::Align::Center),
                    |ui| {
                        ui.set_width(*w);
                        add(j, ui);
                    },
                );
            }
        })
        .response
        .rect
    };
    cells(ui, &mut |j, ui: &mut egui::Ui| {
        let h = if j == 0 { "#" } else { t.header[j - 1] };
        ui.add(egui::Label::new(egui::RichText::new(h).strong()).wrap());
    });
    egui::ScrollArea::both()
        .id_salt("kicks")
        .auto_shrink([false, false])
        .max_height((ui.available_height() - note_h).max(60.0))
        .show(ui, |ui| {
            for (i, k) in t.rows.iter().enumerate() {
                let is_cur = cur == Some(i);
                let bg = ui.painter().add(egui::Shape::Noop);
                let n = k.cells.len();
                let mut row_resp = None;
                let rect = cells(ui, &mut |j, ui: &mut egui::Ui| {
                    if j == 0 {
                        let r = ui
                            .selectable_label(is_cur, format!("#{}", i + 1))
                            .on_hover_text("move the cursor to this kick's start");
                        if r.clicked() {
                            clicked = Some(k.start_s);
                        }
                        row_resp = Some(r);
                        return;
                    }
                    let mut text = egui::RichText::new(&k.cells[j - 1]);
                    if is_cur {
                        text = text.strong();
                    }
                    if j == n && k.over_strength {
                        text = text.color(super::verdict::INVALID_COLOR);
                    }
                    if ui
                        .add(egui::Label::new(text).sense(egui::Sense::click()))
                        .clicked()
                    {
                        clicked = Some(k.start_s);
                    }
                });
                let fill = if is_cur {
                    Some(highlight)
                } else {
                    (i % 2 == 1).then_some(stripe)
                };
                if let Some(c) = fill {
                    ui.painter()
                        .set(bg, egui::epaint::RectShape::filled(rect, 2.0, c));
                }
                if is_cur
                    && entered
                    && let Some(r) = row_resp
                {
                    r.scroll_to_me(Some(egui::Align::Center));
                }
            }
        });
    if t.has_activity {
        ui.add(egui::Label::new(egui::RichText::new(ACTIVITY_NOTE).small()).wrap());
    }
    clicked
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(a: f64, b: f64) -> KickLine {
        KickLine {
            start_s: a,
            end_s: b,
            cells: Vec::new(),
            over_strength: false,
        }
    }

    #[test]
    fn the_current_kick_holds_the_cursor() {
        let rows = [line(1.0, 1.5), line(1.5, 2.0), line(2.2, 2.6)];
        assert_eq!(current(&rows, 1.0), Some(0));
        assert_eq!(current(&rows, 1.5), Some(1));
        assert_eq!(current(&rows, 2.1), None);
        assert_eq!(current(&rows, 2.59), Some(2));
        assert_eq!(current(&rows, 0.5), None);
    }
}
