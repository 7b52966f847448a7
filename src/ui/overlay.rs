//! Overlay (thesis fig. 3.5): several runs' velocity traces aligned on a
//! chosen event, the distance integrated from it, and which run reaches a
//! given distance first and by how much.

use super::browser::RunEntry;
use super::panel::PanelCtx;
use super::rundata::{Job, poll_job};
use crate::run::layout::SIGNALS_FILE;
use crate::run::store::Signals;
use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AlignOn {
    /// The first sample of the run.
    #[default]
    Start,
    /// The first LED flash (rising edge).
    FirstLed,
    /// The moment the swimmer passes a distance mark.
    DistanceMark,
}

impl AlignOn {
    pub fn label(self) -> &'static str {
        match self {
            AlignOn::Start => "start",
            AlignOn::FirstLed => "first LED flash",
            AlignOn::DistanceMark => "distance mark",
        }
    }
}

/// One run on the overlay's common time axis.
#[derive(Debug, Clone)]
pub struct Aligned {
    pub name: String,
    /// Seconds since the event.
    pub t: Vec<f64>,
    pub v: Vec<f64>,
    /// Metres since the event (integrated velocity).
    pub d: Vec<f64>,
}

/// Distance integrated from the velocity (trapezoid), zero at `t0`.
pub fn integrate_from(t: &[f64], v: &[f64], t0: f64) -> Vec<f64> {
    let mut d = vec![0.0; t.len()];
    for i in 1..t.len() {
        let dv = if v[i].is_finite() && v[i - 1].is_finite() {
            0.5 * (v[i] + v[i - 1]) * (t[i] - t[i - 1])
        } else {
            0.0
        };
        d[i] = d[i - 1] + dv;
    }
    let at = super::rundata::interp(t, &d, t0).unwrap_or(0.0);
    d.iter().map(|x| x - at).collect()
}

/// The time of the event in the run, on its own clock.
pub fn event_time(sig: &Signals, on: AlignOn, mark_m: f64) -> Option<f64> {
    let t0 = *sig.t_s.first()?;
    match on {
        AlignOn::Start => Some(t0),
        AlignOn::FirstLed => sig
            .led
            .windows(2)
            .position(|w| !w[0] && w[1])
            .map(|i| sig.t_s[i + 1]),
        AlignOn::DistanceMark => {
            let d = integrate_from(&sig.t_s, &sig.velocity_m_s, t0);
            crossing(&sig.t_s, &d, mark_m)
        }
    }
}

/// First time `d` reaches `target` (linear interpolation).
pub fn crossing(t: &[f64], d: &[f64], target: f64) -> Option<f64> {
    let i = d.iter().position(|&x| x >= target)?;
    if i == 0 {
        return Some(t[0]);
    }
    let (d0, d1) = (d[i - 1], d[i]);
    let f = if d1 > d0 {
        (target - d0) / (d1 - d0)
    } else {
        0.0
    };
    Some(t[i - 1] + f * (t[i] - t[i - 1]))
}

pub fn align(name: &str, sig: &Signals, on: AlignOn, mark_m: f64) -> Result<Aligned, String> {
    let e = event_time(sig, on, mark_m)
        .ok_or_else(|| format!("{name}: no {} in this run", on.label()))?;
    Ok(Aligned {
        name: name.to_string(),
        t: sig.t_s.iter().map(|x| x - e).collect(),
        v: sig.velocity_m_s.clone(),
        d: integrate_from(&sig.t_s, &sig.velocity_m_s, e),
    })
}

/// Who reaches `target_m` first: (name, time) sorted, fastest first; runs
/// that never get there come last with `None`.
pub fn race(runs: &[Aligned], target_m: f64) -> Vec<(String, Option<f64>)> {
    let mut r: Vec<(String, Option<f64>)> = runs
        .iter()
        .map(|a| {
            // Only after the event: the distance counts from it.
            let s = a.t.partition_point(|&x| x < 0.0);
            (a.name.clone(), crossing(&a.t[s..], &a.d[s..], target_m))
        })
        .collect();
    r.sort_by(|a, b| match (a.1, b.1) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
    r
}

/// The headline: "A reaches 15 m first (7.812 s), 0.214 s ahead of B".
pub fn verdict(r: &[(String, Option<f64>)], target_m: f64) -> String {
    match r {
        [(a, Some(ta)), (b, Some(tb)), ..] => format!(
            "{a} reaches {target_m} m first ({ta:.3} s), {:.3} s ahead of {b}",
            tb - ta
        ),
        [(a, Some(ta)), ..] => format!("{a} reaches {target_m} m first ({ta:.3} s)"),
        _ => format!("no run reaches {target_m} m after the event"),
    }
}

/// A run's folder, name, signals and default solver results.
pub type LoadedRun = (
    PathBuf,
    String,
    Signals,
    Option<crate::run::results::Results>,
);

#[derive(Default)]
pub struct OverlayState {
    pub selected: Vec<PathBuf>,
    pub align_on: AlignOn,
    pub loaded: Vec<LoadedRun>,
    pub loading: Option<Job<Result<Vec<LoadedRun>, String>>>,
    pub aligned: Vec<Aligned>,
    pub ranking: Vec<(String, Option<f64>)>,
    pub error: Option<String>,
    dirty: bool,
    key: Option<(AlignOn, u64, u64)>,
}

impl OverlayState {
    pub fn load_selected(&mut self, ctx: &egui::Context) {
        let dirs = self.selected.clone();
        self.loading = Some(Job::spawn("load overlay runs", ctx, move || {
            dirs.iter()
                .map(|d| {
                    let meta = crate::run::store::RunMeta::load(d).map_err(|e| e.to_string())?;
                    let sig = Signals::read(&d.join(SIGNALS_FILE)).map_err(|e| e.to_string())?;
                    let res = super::rundata::read_results(d);
                    Ok((d.clone(), meta.run_id, sig, res))
                })
                .collect()
        }));
    }

    /// Re-aligns when the inputs changed.
    pub fn update(&mut self, mark_m: f64, target_m: f64) {
        match poll_job(&mut self.loading) {
            Some(Ok(v)) => {
                self.loaded = v;
                self.dirty = true;
                self.error = None;
            }
            Some(Err(e)) => self.error = Some(e),
            None => {}
        }
        let key = (self.align_on, mark_m.to_bits(), target_m.to_bits());
        if !self.dirty && self.key == Some(key) {
            return;
        }
        self.dirty = false;
        self.key = Some(key);
        let mut errs = Vec::new();
        self.aligned = self
            .loaded
            .iter()
            .filter_map(|(_, n, s, _)| match align(n, s, self.align_on, mark_m) {
                Ok(a) => Some(a),
                Err(e) => {
                    errs.push(e);
                    None
                }
            })
            .collect();
        self.ranking = race(&self.aligned, target_m);
        if !errs.is_empty() {
            self.error = Some(errs.join("; "));
        }
    }
}

const COLORS: [egui::Color32; 6] = [
    egui::Color32::from_rgb(30, 110, 220),
    egui::Color32::from_rgb(220, 90, 30),
    egui::Color32::from_rgb(40, 160, 70),
    egui::Color32::from_rgb(150, 60, 190),
    egui::Color32::from_rgb(200, 40, 90),
    egui::Color32::from_rgb(20, 150, 160),
];

/// `runs` are the runs the browser found (the ones to tick).
pub fn show(ui: &mut egui::Ui, o: &mut OverlayState, cx: &mut PanelCtx, runs: &[RunEntry]) {
    let ctx = ui.ctx().clone();
    egui::Panel::left("overlay-runs")
        .resizable(true)
        .default_size(300.0)
        .show(ui, |ui| {
            ui.heading("Runs");
            ui.label("Tick the runs to overlay:");
            egui::ScrollArea::vertical()
                .max_height(ui.available_height() - 40.0)
                .show(ui, |ui| {
                    for e in runs {
                        let mut on = o.selected.contains(&e.dir);
                        let text = format!(
                            "{} · {} · {}",
                            e.meta.run_id,
                            e.meta.description,
                            e.meta
                                .summary
                                .mean_velocity_m_s
                                .map(|v| format!("{v:.2} m/s"))
                                .unwrap_or_default()
                        );
                        if ui.checkbox(&mut on, text).changed() {
                            if on {
                                o.selected.push(e.dir.clone());
                            } else {
                                o.selected.retain(|d| d != &e.dir);
                            }
                        }
                    }
                });
            if ui
                .add_enabled(
                    !o.selected.is_empty() && o.loading.is_none(),
                    egui::Button::new("Overlay the ticked runs"),
                )
                .clicked()
            {
                o.load_selected(&ctx);
            }
        });
    let (mark, target) = (cx.settings.overlay_mark_m, cx.settings.overlay_target_m);
    o.update(mark, target);
    egui::CentralPanel::default().show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.label("Align on");
            for a in [AlignOn::Start, AlignOn::FirstLed, AlignOn::DistanceMark] {
                ui.selectable_value(&mut o.align_on, a, a.label());
            }
            if o.align_on == AlignOn::DistanceMark {
                ui.add(
                    egui::DragValue::new(&mut cx.settings.overlay_mark_m)
                        .range(0.0..=100.0)
                        .suffix(" m"),
                );
            }
            ui.separator();
            ui.label("Race to");
            ui.add(
                egui::DragValue::new(&mut cx.settings.overlay_target_m)
                    .range(0.5..=200.0)
                    .suffix(" m"),
            );
            if o.loading.is_some() {
                super::busy_mark(ui);
            }
        });
        if let Some(e) = &o.error {
            ui.colored_label(egui::Color32::RED, e);
        }
        if o.aligned.is_empty() {
            ui.label("Tick two or more runs and press Overlay.");
            return;
        }
        ui.label(
            egui::RichText::new(verdict(&o.ranking, target))
                .size(18.0)
                .strong(),
        );
        egui::Grid::new("race")
            .striped(true)
            .num_columns(3)
            .show(ui, |ui| {
                ui.strong("run");
                ui.strong(format!("time to {target} m"));
                ui.strong("behind the first");
                ui.end_row();
                let first = o.ranking.first().and_then(|r| r.1);
                for (n, t) in &o.ranking {
                    ui.label(n);
                    ui.label(
                        t.map(|t| format!("{t:.3} s"))
                            .unwrap_or_else(|| "not reached".into()),
                    );
                    ui.label(match (t, first) {
                        (Some(t), Some(f)) => format!("+{:.3} s", t - f),
                        _ => "–".into(),
                    });
                    ui.end_row();
                }
            });
        if o.loaded.iter().any(|l| l.3.is_some()) {
            ui.collapsing("Solver results of these runs", |ui| {
                egui::Grid::new("overlay-results")
                    .striped(true)
                    .show(ui, |ui| {
                        ui.strong("run");
                        ui.strong("result");
                        for f in crate::run::results::Figure::HEADLINE {
                            ui.strong(f.label());
                        }
                        ui.end_row();
                        for (_, n, _, r) in &o.loaded {
                            ui.label(n);
                            match r {
                                Some(v) => {
                                    ui.colored_label(
                                        super::verdict::color(v.verdict()),
                                        v.verdict().as_str(),
                                    )
                                    .on_hover_text(super::verdict::line(v));
                                    for f in crate::run::results::Figure::HEADLINE {
                                        super::verdict::figure(ui, v, f, None);
                                    }
                                }
                                None => {
                                    ui.label("not solved");
                                }
                            }
                            ui.end_row();
                        }
                    });
            });
        }
        let h = (ui.available_height() / 2.0 - 8.0).max(100.0);
        let group = ui.scope_id().with("overlay-x");
        Plot::new("overlay-velocity")
            .height(h)
            .link_axis(group, [true, false])
            .y_axis_min_width(super::traces::Y_AXIS_W)
            .legend(Legend::default())
            .x_axis_label(format!("time since {} (s)", o.align_on.label()))
            .y_axis_label("velocity (m/s)")
            .show(ui, |p| {
                for (k, a) in o.aligned.iter().enumerate() {
                    let pts = super::rundata::decimate(&a.t, &a.v, f64::MIN, f64::MAX, 1200);
                    p.line(
                        Line::new(a.name.clone(), PlotPoints::from(pts))
                            .color(COLORS[k % COLORS.len()]),
                    );
                }
                p.vline(VLine::new("event", 0.0).color(egui::Color32::GRAY));
            });
        Plot::new("overlay-distance")
            .height(h)
            .link_axis(group, [true, false])
            .y_axis_min_width(super::traces::Y_AXIS_W)
            .legend(Legend::default())
            .x_axis_label(format!("time since {} (s)", o.align_on.label()))
            .y_axis_label("distance since the event (m)")
            .show(ui, |p| {
                for (k, a) in o.aligned.iter().enumerate() {
                    let pts = super::rundata::decimate(&a.t, &a.d, f64::MIN, f64::MAX, 600);
                    p.line(
                        Line::new(a.name.clone(), PlotPoints::from(pts))
                            .color(COLORS[k % COLORS.len()]),
                    );
                }
                p.hline(
                    egui_plot::HLine::new(format!("{target} m"), target).color(egui::Color32::GRAY),
                );
            });
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sig(v: f64, led_at: f64, n: usize) -> Signals {
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        Signals {
            line_m: t.iter().map(|x| x * v).collect(),
            distance_m: t.iter().map(|x| x * v).collect(),
            velocity_m_s: vec![v; n],
            force_n: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            force_total_n: vec![0.0; n],
            led: t.iter().map(|&x| x >= led_at && x < led_at + 0.2).collect(),
            t_s: t,
        }
    }

    #[test]
    fn faster_run_wins_by_the_right_margin() {
        let a = align("A", &sig(2.0, 1.0, 2000), AlignOn::Start, 0.0).unwrap();
        let b = align("B", &sig(1.5, 1.0, 2000), AlignOn::Start, 0.0).unwrap();
        let r = race(&[b, a], 15.0);
        assert_eq!(r[0].0, "A");
        assert!((r[0].1.unwrap() - 7.5).abs() < 1e-6);
        assert!((r[1].1.unwrap() - 10.0).abs() < 1e-6);
        assert!(verdict(&r, 15.0).contains("2.500 s ahead of B"));
    }

    #[test]
    fn led_and_mark_alignment() {
        let s = sig(2.0, 3.0, 2000);
        assert!((event_time(&s, AlignOn::FirstLed, 0.0).unwrap() - 3.0).abs() < 0.011);
        assert!((event_time(&s, AlignOn::DistanceMark, 5.0).unwrap() - 2.5).abs() < 1e-6);
        let a = align("A", &s, AlignOn::FirstLed, 0.0).unwrap();
        // Distance counts from the flash: 15 m at 7.5 s after it.
        let r = race(&[a], 15.0);
        assert!((r[0].1.unwrap() - 7.5).abs() < 0.02, "{r:?}");
    }
}
