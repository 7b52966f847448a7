//! The headline figures of a run as the runs browser lists, sorts and
//! plots them, and an athlete's trend across sessions: the series (pure,
//! tested here) and its plot (egui_plot, x = the athlete's runs in date
//! order with the sessions marked, y = the chosen figure in its unit).

use super::browser::RunEntry;
use crate::model::quality::Verdict;
use crate::run::results::Figure;
use crate::run::store::{RunMeta, run_order_key};
use eframe::egui;
use egui_plot::{Line, Plot, PlotPoints, Points, Text, VLine};

/// The run's mean velocity as every screen names it: the saved mean
/// window's where there is one, else the whole run's.
pub fn mean_velocity(m: &RunMeta) -> Option<f64> {
    m.mean_window
        .as_ref()
        .and_then(|w| w.mean_velocity_m_s)
        .or(m.summary.mean_velocity_m_s)
}

/// A figure the browser has a column and a trend for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Headline {
    #[default]
    MeanVelocity,
    MeanThrust,
    Efficiency,
    KickFrequency,
}

impl Headline {
    pub const ALL: [Headline; 4] = [
        Headline::MeanVelocity,
        Headline::MeanThrust,
        Headline::Efficiency,
        Headline::KickFrequency,
    ];

    pub fn label(self) -> &'static str {
        match self {
            Headline::MeanVelocity => "mean velocity",
            Headline::MeanThrust => "mean thrust",
            Headline::Efficiency => "efficiency η_P",
            Headline::KickFrequency => "kick frequency",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Headline::MeanVelocity => "m/s",
            Headline::MeanThrust => "N",
            Headline::Efficiency => "%",
            Headline::KickFrequency => "Hz",
        }
    }

    pub fn decimals(self) -> usize {
        match self {
            Headline::MeanVelocity | Headline::KickFrequency => 2,
            Headline::MeanThrust | Headline::Efficiency => 1,
        }
    }

    /// The solver's figure behind it (mean velocity is the run's own).
    pub fn figure(self) -> Option<Figure> {
        match self {
            Headline::MeanVelocity => None,
            Headline::MeanThrust => Some(Figure::MeanThrust),
            Headline::Efficiency => Some(Figure::PropulsiveEfficiency),
            Headline::KickFrequency => Some(Figure::KickFrequency),
        }
    }

    /// The value in its display unit (η_P in %), with the verdict behind
    /// it; `None` where there is none or the solve was invalid (an invalid
    /// figure is never listed, ranked or plotted).
    pub fn value(self, e: &RunEntry) -> Option<(f64, Verdict)> {
        match self.figure() {
            None => mean_velocity(&e.meta).map(|v| (v, Verdict::Valid)),
            Some(f) => {
                let r = e.results.as_ref()?;
                let v = r.trusted(f)?;
                let scale = if f == Figure::PropulsiveEfficiency {
                    100.0
                } else {
                    1.0
                };
                Some((v * scale, r.quality.verdict_of(f)))
            }
        }
    }

    /// "1.83" (no unit), "—" where there is none.
    pub fn text(self, e: &RunEntry) -> String {
        let d = self.decimals();
        match self.value(e) {
            Some((v, Verdict::Questionable)) => {
                format!("{v:.d$} {}", super::verdict::QUESTIONABLE_MARK)
            }
            Some((v, _)) => format!("{v:.d$}"),
            None => crate::run::results::NOT_SHOWN.into(),
        }
    }

    /// "mean v (m/s)": the runs table's narrow header.
    pub fn short_header(self) -> &'static str {
        match self {
            Headline::MeanVelocity => "mean v (m/s)",
            Headline::MeanThrust => "thrust (N)",
            Headline::Efficiency => "η_P (%)",
            Headline::KickFrequency => "kick f (Hz)",
        }
    }

    /// "mean velocity (m/s)": an axis label and the trend's chooser.
    pub fn header(self) -> String {
        format!("{} ({})", self.label(), self.unit())
    }
}

/// One of the athlete's runs on the trend.
#[derive(Debug, Clone, PartialEq)]
pub struct TrendPoint {
    /// The run's place among the athlete's runs in date order, from 1
    /// (runs without the figure keep their place, so gaps show).
    pub x: f64,
    pub value: f64,
    pub questionable: bool,
    pub session: String,
    /// The run's date, `YYYY-MM-DD` (from its creation time).
    pub date: String,
    pub number: u32,
    pub run_id: String,
}

/// The run's date from its creation time (RFC 3339), else its session's.
pub fn date_of(e: &RunEntry) -> String {
    let c = &e.meta.created_wall;
    if c.len() >= 10 && c.is_char_boundary(10) {
        c[..10].to_string()
    } else {
        e.session.chars().take(10).collect()
    }
}

/// The athlete's runs in date order (creation time, then the run number)
/// with `fig`'s value where it has one.
pub fn series(entries: &[RunEntry], athlete: &str, fig: Headline) -> Vec<TrendPoint> {
    let mut runs: Vec<&RunEntry> = entries
        .iter()
        .filter(|e| e.meta.athlete_id == athlete)
        .collect();
    runs.sort_by_cached_key(|e| (e.meta.created_wall.clone(), run_order_key(&e.meta.run_id)));
    runs.iter()
        .enumerate()
        .filter_map(|(i, e)| {
            let (value, v) = fig.value(e)?;
            Some(TrendPoint {
                x: (i + 1) as f64,
                value,
                questionable: v == Verdict::Questionable,
                session: e.session.clone(),
                date: date_of(e),
                number: e.meta.number,
                run_id: e.meta.run_id.clone(),
            })
        })
        .collect()
}

/// Where a new session starts along the series: (x between the runs,
/// the session's name).
pub fn session_starts(points: &[TrendPoint]) -> Vec<(f64, String)> {
    let mut out: Vec<(f64, String)> = Vec::new();
    let mut prev: Option<&TrendPoint> = None;
    for p in points {
        if prev.is_none_or(|q| q.session != p.session) {
            let x = prev.map_or(p.x - 0.5, |q| (q.x + p.x) / 2.0);
            out.push((x, p.session.clone()));
        }
        prev = Some(p);
    }
    out
}

/// One point's line in the list under the plot.
pub fn point_line(p: &TrendPoint, fig: Headline) -> String {
    let d = fig.decimals();
    format!(
        "{} · {} · run {}: {:.d$} {}{}",
        p.date,
        p.session,
        p.number,
        p.value,
        fig.unit(),
        if p.questionable { " (?)" } else { "" }
    )
}

/// The trend plot and its list, `height` points tall in all.
pub fn show(ui: &mut egui::Ui, points: &[TrendPoint], fig: Headline, height: f32) {
    let starts = session_starts(points);
    let line: Vec<[f64; 2]> = points.iter().map(|p| [p.x, p.value]).collect();
    let (ok, doubtful): (Vec<&TrendPoint>, Vec<&TrendPoint>) =
        points.iter().partition(|p| !p.questionable);
    let col = super::traces::VELOCITY_COLOR;
    let top = points.iter().map(|p| p.value).fold(f64::NAN, f64::max);
    ui.horizontal_top(|ui| {
        let w = (ui.available_width() - 330.0).max(200.0);
        ui.allocate_ui(egui::vec2(w, height), |ui| {
            Plot::new("browser-trend")
                .height(height)
                .width(w)
                .x_axis_label("the athlete's runs in date order (sessions marked)")
                .y_axis_label(fig.header())
                .include_x(0.5)
                .include_x(points.len().max(1) as f64 + 0.5)
                .show(ui, |p| {
                    for (x, s) in &starts {
                        p.vline(VLine::new(s.clone(), *x).color(egui::Color32::GRAY));
                        if top.is_finite() {
                            p.text(
                                Text::new(
                                    s.clone(),
                                    [*x + 0.05, top].into(),
                                    egui::RichText::new(s).small(),
                                )
                                .anchor(egui::Align2::LEFT_TOP),
                            );
                        }
                    }
                    p.line(Line::new(fig.label(), PlotPoints::from(line)).color(col));
                    let pts = |v: &[&TrendPoint]| -> PlotPoints {
                        v.iter().map(|p| [p.x, p.value]).collect::<Vec<_>>().into()
                    };
                    p.points(Points::new("runs", pts(&ok)).radius(4.0).color(col));
                    p.points(
                        Points::new("questionable", pts(&doubtful))
                            .radius(5.0)
                            .color(super::verdict::QUESTIONABLE_COLOR),
                    );
                });
        });
        ui.vertical(|ui| {
            ui.strong(format!("{} by run", fig.header()));
            egui::ScrollArea::vertical()
                .id_salt("trend-list")
                .max_height(height - 20.0)
                .show(ui, |ui| {
                    for p in points {
                        ui.label(point_line(p, fig)).on_hover_text(&p.run_id);
                    }
                    if points.is_empty() {
                        ui.label("no run of this athlete has this figure");
                    }
                });
        });
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::quality::{Check, Quality};
    use crate::run::results::Results;

    fn entry(session: &str, n: u32, created: &str, v: f64, thrust: Option<f64>) -> RunEntry {
        RunEntry {
            session: session.into(),
            session_dir: session.into(),
            dir: format!("{session}/{n}").into(),
            meta: RunMeta {
                run_id: format!("2026-January-01_Athlete_A_{n:03}"),
                number: n,
                athlete_id: "A".into(),
                created_wall: created.into(),
                summary: crate::run::store::RunSummary {
                    mean_velocity_m_s: Some(v),
                    ..Default::default()
                },
                ..Default::default()
            },
            results: thrust.map(|t| Results {
                mean_thrust_n: Some(t),
                quality: Quality::from_checks(Vec::new()),
                ..Default::default()
            }),
        }
    }

    #[test]
    fn an_athletes_runs_in_date_order_across_sessions() {
        let mut e = vec![
            entry("2026-02-01_b", 1, "2026-02-01T09:00:00Z", 1.9, Some(50.0)),
            entry("2026-01-01_a", 2, "2026-01-01T09:05:00Z", 1.8, None),
            entry("2026-01-01_a", 1, "2026-01-01T09:00:00Z", 1.7, Some(40.0)),
        ];
        let mut other = entry("2026-01-01_a", 3, "2026-01-01T09:10:00Z", 2.5, Some(99.0));
        other.meta.athlete_id = "B".into();
        e.push(other);
        let v = series(&e, "A", Headline::MeanVelocity);
        let vals: Vec<f64> = v.iter().map(|p| p.value).collect();
        assert_eq!(vals, [1.7, 1.8, 1.9]);
        assert_eq!(v.iter().map(|p| p.x).collect::<Vec<_>>(), [1.0, 2.0, 3.0]);
        assert_eq!(v[2].date, "2026-02-01");
        // The unsolved run keeps its place: a gap at x = 2.
        let t = series(&e, "A", Headline::MeanThrust);
        assert_eq!(
            t.iter().map(|p| (p.x, p.value)).collect::<Vec<_>>(),
            [(1.0, 40.0), (3.0, 50.0)]
        );
        assert_eq!(
            session_starts(&t),
            [(0.5, "2026-01-01_a".into()), (2.0, "2026-02-01_b".into())]
        );
        assert_eq!(
            point_line(&t[1], Headline::MeanThrust),
            "2026-02-01 · 2026-02-01_b · run 1: 50.0 N"
        );
    }

    #[test]
    fn invalid_figures_are_left_out_and_efficiency_is_in_percent() {
        let mut a = entry("s", 1, "2026-01-01T09:00:00Z", 1.7, Some(40.0));
        let r = a.results.as_mut().unwrap();
        r.propulsive_efficiency = Some(0.25);
        assert_eq!(Headline::Efficiency.value(&a), Some((25.0, Verdict::Valid)));
        assert_eq!(Headline::Efficiency.text(&a), "25.0");
        let r = a.results.as_mut().unwrap();
        r.quality = Quality::from_checks(vec![Check {
            outcome: Verdict::Invalid,
            ..Default::default()
        }]);
        assert_eq!(Headline::MeanThrust.value(&a), None);
        assert_eq!(Headline::MeanThrust.text(&a), "—");
        assert!(series(&[a.clone()], "A", Headline::MeanThrust).is_empty());
        // Mean velocity is the run's, not the solver's.
        assert_eq!(series(&[a], "A", Headline::MeanVelocity).len(), 1);
    }

    #[test]
    fn the_mean_window_gives_the_mean_velocity() {
        let mut a = entry("s", 1, "2026-01-01T09:00:00Z", 1.7, None);
        assert_eq!(mean_velocity(&a.meta), Some(1.7));
        a.meta.mean_window = Some(crate::run::store::MeanWindow {
            from_s: 1.0,
            to_s: 2.0,
            mean_velocity_m_s: Some(1.95),
            sd_velocity_m_s: None,
            mean_force_n: None,
            sd_force_n: None,
            velocity_peaks: 0,
            velocity_troughs: 0,
        });
        assert_eq!(mean_velocity(&a.meta), Some(1.95));
    }
}
