//! Overlay (thesis fig. 3.5): several runs' velocity traces aligned on a
//! chosen event, the distance integrated from it, and which run reaches a
//! given distance first and by how much.

use super::browser::RunEntry;
use super::panel::PanelCtx;
use super::rundata::{Job, poll_job};
use crate::run::layout::SIGNALS_FILE;
use crate::run::store::Signals;
use eframe::egui;
use egui_plot::{Line, Plot, PlotPoints, VLine};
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
    /// The run's id (the key of the ranking).
    pub name: String,
    /// What the screen calls it ([`run_labels`]) and its colour.
    pub label: String,
    pub color: egui::Color32,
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
        label: name.to_string(),
        color: COLORS[0],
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

/// A run loaded for the overlay: its folder, what names it, its signals
/// and default solver results.
#[derive(Debug, Clone)]
pub struct LoadedRun {
    pub dir: PathBuf,
    pub run_id: String,
    pub athlete_id: String,
    pub description: String,
    pub number: u32,
    pub sig: Signals,
    pub results: Option<crate::run::results::Results>,
}

/// The longest description a label shows (then "…"): the key and the
/// tables stay readable at 1280 px.
const LABEL_DESCRIPTION_CHARS: usize = 28;

/// Short, unique names for the runs: "athlete · description"; the run's
/// number is added where two would read the same, and the run id stands
/// in when there is neither athlete nor description.
pub fn run_labels(runs: &[LoadedRun]) -> Vec<String> {
    let base: Vec<String> = runs
        .iter()
        .map(|r| {
            let d = r.description.trim();
            let d = if d.chars().count() > LABEL_DESCRIPTION_CHARS {
                let cut: String = d.chars().take(LABEL_DESCRIPTION_CHARS - 1).collect();
                format!("{}…", cut.trim_end())
            } else {
                d.to_string()
            };
            match (r.athlete_id.trim(), d.as_str()) {
                ("", "") => r.run_id.clone(),
                (a, "") => format!("{a} · run {}", r.number),
                ("", d) => d.to_string(),
                (a, d) => format!("{a} · {d}"),
            }
        })
        .collect();
    let mut out: Vec<String> = base
        .iter()
        .zip(runs)
        .map(|(b, r)| {
            if base.iter().filter(|x| *x == b).count() > 1 {
                format!("{b} (#{})", r.number)
            } else {
                b.clone()
            }
        })
        .collect();
    // Still the same (equal numbers across sessions): the run id.
    let twice: Vec<bool> = out
        .iter()
        .map(|l| out.iter().filter(|x| *x == l).count() > 1)
        .collect();
    for (i, t) in twice.into_iter().enumerate() {
        if t {
            out[i] = runs[i].run_id.clone();
        }
    }
    out
}

#[derive(Default)]
pub struct OverlayState {
    pub selected: Vec<PathBuf>,
    pub align_on: AlignOn,
    pub loaded: Vec<LoadedRun>,
    /// Each loaded run's label ([`run_labels`]), in `loaded`'s order.
    pub labels: Vec<String>,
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
                    Ok(LoadedRun {
                        dir: d.clone(),
                        run_id: meta.run_id,
                        athlete_id: meta.athlete_id,
                        description: meta.description,
                        number: meta.number,
                        sig,
                        results: super::rundata::read_results(d),
                    })
                })
                .collect()
        }));
    }

    /// Re-aligns when the inputs changed.
    pub fn update(&mut self, mark_m: f64, target_m: f64) {
        match poll_job(&mut self.loading) {
            Some(Ok(v)) => {
                self.loaded = v;
                self.labels = run_labels(&self.loaded);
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
            .enumerate()
            .filter_map(
                |(k, r)| match align(&r.run_id, &r.sig, self.align_on, mark_m) {
                    Ok(mut a) => {
                        a.label = self.labels.get(k).cloned().unwrap_or_default();
                        a.color = color_of(k);
                        Some(a)
                    }
                    Err(e) => {
                        errs.push(e);
                        None
                    }
                },
            )
            .collect();
        self.ranking = race(&self.aligned, target_m);
        if !errs.is_empty() {
            self.error = Some(errs.join("; "));
        }
    }

    /// A run id's label and colour (the id itself and grey if unknown).
    pub fn label_of(&self, run_id: &str) -> (String, egui::Color32) {
        self.loaded
            .iter()
            .position(|r| r.run_id == run_id)
            .map(|k| (self.labels.get(k).cloned().unwrap_or_default(), color_of(k)))
            .unwrap_or_else(|| (run_id.to_string(), egui::Color32::GRAY))
    }
}

/// The k-th loaded run's colour (the same in the key, tables and plots).
pub fn color_of(k: usize) -> egui::Color32 {
    COLORS[k % COLORS.len()]
}

/// A run's colour swatch, named for assistive technology (and the tests)
/// "colour of <label>".
pub fn swatch(ui: &mut egui::Ui, label: &str, color: egui::Color32) -> egui::Response {
    let h = ui.text_style_height(&egui::TextStyle::Body);
    let (rect, resp) = ui.allocate_exact_size(egui::vec2(h * 1.4, h * 0.8), egui::Sense::hover());
    ui.painter().rect_filled(rect, 2.0, color);
    let name = format!("colour of {label}");
    resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, &name));
    resp
}

/// One entry of the colour key: swatch and label, the run id on hover.
fn key_entry(ui: &mut egui::Ui, label: &str, color: egui::Color32, run_id: &str) {
    ui.horizontal(|ui| {
        ui.spacing_mut().item_spacing.x = 4.0;
        swatch(ui, label, color).on_hover_text(run_id);
        ui.label(label).on_hover_text(run_id);
    });
}

const COLORS: [egui::Color32; 6] = [
    egui::Color32::from_rgb(30, 110, 220),
    egui::Color32::from_rgb(220, 90, 30),
    egui::Color32::from_rgb(40, 160, 70),
    egui::Color32::from_rgb(150, 60, 190),
    egui::Color32::from_rgb(200, 40, 90),
    egui::Color32::from_rgb(20, 150, 160),
];

/// The overlay's runs list: resizable within bounds, its lines wrapped.
const LIST_MIN_W: f32 = 220.0;
const LIST_MAX_W: f32 = 360.0;

/// `runs` are the runs the browser found (the ones to tick).
pub fn show(ui: &mut egui::Ui, o: &mut OverlayState, cx: &mut PanelCtx, runs: &[RunEntry]) {
    let ctx = ui.ctx().clone();
    egui::Panel::left("overlay-list")
        .resizable(true)
        .default_size(270.0)
        .size_range(LIST_MIN_W..=LIST_MAX_W)
        .show(ui, |ui| {
            ui.heading("Runs");
            ui.label("Tick the runs to overlay:");
            egui::ScrollArea::vertical()
                .max_height(ui.available_height() - 40.0)
                .show(ui, |ui| {
                    ui.set_max_width(ui.available_width());
                    for e in runs {
                        let mut on = o.selected.contains(&e.dir);
                        let text = format!(
                            "{} · {} · {}",
                            e.meta.athlete_id,
                            e.meta.description,
                            e.meta
                                .summary
                                .mean_velocity_m_s
                                .map(|v| format!("{v:.2} m/s"))
                                .unwrap_or_default()
                        );
                        if ui
                            .checkbox(&mut on, text)
                            .on_hover_text(&e.meta.run_id)
                            .changed()
                        {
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
        ui.horizontal_wrapped(|ui| {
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
        let labelled: Vec<(String, Option<f64>)> = o
            .ranking
            .iter()
            .map(|(id, t)| (o.label_of(id).0, *t))
            .collect();
        ui.add(
            egui::Label::new(
                egui::RichText::new(verdict(&labelled, target))
                    .size(18.0)
                    .strong(),
            )
            .wrap(),
        );
        // Wider than the screen (many runs): scrolled, never cut off.
        egui::ScrollArea::horizontal()
            .id_salt("overlay-tables")
            .show(ui, |ui| tables(ui, o, target));
        // The colour key, always in view above the plots (the plots'
        // legends may be hidden or cover one another).
        ui.horizontal_wrapped(|ui| {
            ui.strong("Key:");
            for a in &o.aligned {
                key_entry(ui, &a.label, a.color, &a.name);
                ui.add_space(8.0);
            }
        });
        plots(ui, o, target);
    });
}

/// The race (each run's time to the distance) and, opened, the solver's
/// headline figures with one column per run; every run with its swatch.
fn tables(ui: &mut egui::Ui, o: &OverlayState, target: f64) {
    egui::Grid::new("race")
        .striped(true)
        .num_columns(4)
        .show(ui, |ui| {
            ui.strong("run");
            ui.strong(format!("time to {target} m"));
            ui.strong("behind the first");
            ui.strong("solver result");
            ui.end_row();
            let first = o.ranking.first().and_then(|r| r.1);
            for (id, t) in &o.ranking {
                let (label, color) = o.label_of(id);
                key_entry(ui, &label, color, id);
                ui.label(
                    t.map(|t| format!("{t:.3} s"))
                        .unwrap_or_else(|| "not reached".into()),
                );
                ui.label(match (t, first) {
                    (Some(t), Some(f)) => format!("+{:.3} s", t - f),
                    _ => "–".into(),
                });
                match o
                    .loaded
                    .iter()
                    .find(|l| &l.run_id == id)
                    .and_then(|l| l.results.as_ref())
                {
                    Some(v) => {
                        ui.colored_label(super::verdict::color(v.verdict()), v.verdict().as_str())
                            .on_hover_text(super::verdict::line(v));
                    }
                    None => {
                        ui.label("not solved");
                    }
                }
                ui.end_row();
            }
        });
    if o.loaded.iter().any(|l| l.results.is_some()) {
        ui.collapsing("Solver results of these runs", |ui| {
            egui::Grid::new("overlay-results")
                .striped(true)
                .show(ui, |ui| {
                    ui.strong("figure");
                    for (k, l) in o.loaded.iter().enumerate() {
                        let label = o.labels.get(k).cloned().unwrap_or_default();
                        key_entry(ui, &label, color_of(k), &l.run_id);
                    }
                    ui.end_row();
                    ui.label("result");
                    for l in &o.loaded {
                        match &l.results {
                            Some(v) => {
                                ui.colored_label(
                                    super::verdict::color(v.verdict()),
                                    v.verdict().as_str(),
                                )
                                .on_hover_text(super::verdict::line(v));
                            }
                            None => {
                                ui.label("not solved");
                            }
                        }
                    }
                    ui.end_row();
                    for f in crate::run::results::Figure::HEADLINE {
                        ui.label(f.label());
                        for l in &o.loaded {
                            match &l.results {
                                Some(v) => {
                                    super::verdict::figure(ui, v, f, None);
                                }
                                None => {
                                    ui.label("–");
                                }
                            }
                        }
                        ui.end_row();
                    }
                });
        });
    }
}

fn plots(ui: &mut egui::Ui, o: &OverlayState, target: f64) {
    let h = (ui.available_height() / 2.0 - 8.0).max(100.0);
    let group = ui.scope_id().with("overlay-x");
    Plot::new("overlay-velocity")
        .height(h)
        .link_axis(group, [true, false])
        .y_axis_min_width(super::traces::Y_AXIS_W)
        .x_axis_label(format!("time since {} (s)", o.align_on.label()))
        .y_axis_label("velocity (m/s)")
        .show(ui, |p| {
            for a in &o.aligned {
                let pts = super::rundata::decimate(&a.t, &a.v, f64::MIN, f64::MAX, 1200);
                p.line(Line::new(a.label.clone(), PlotPoints::from(pts)).color(a.color));
            }
            p.vline(VLine::new("event", 0.0).color(egui::Color32::GRAY));
        });
    Plot::new("overlay-distance")
        .height(h)
        .link_axis(group, [true, false])
        .y_axis_min_width(super::traces::Y_AXIS_W)
        .x_axis_label(format!("time since {} (s)", o.align_on.label()))
        .y_axis_label("distance since the event (m)")
        .show(ui, |p| {
            for a in &o.aligned {
                let pts = super::rundata::decimate(&a.t, &a.d, f64::MIN, f64::MAX, 600);
                p.line(Line::new(a.label.clone(), PlotPoints::from(pts)).color(a.color));
            }
            p.hline(
                egui_plot::HLine::new(format!("{target} m"), target).color(egui::Color32::GRAY),
            );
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

    fn loaded(id: &str, athlete: &str, description: &str, number: u32) -> LoadedRun {
        LoadedRun {
            dir: PathBuf::from(id),
            run_id: id.into(),
            athlete_id: athlete.into(),
            description: description.into(),
            number,
            sig: sig(1.0, 1.0, 10),
            results: None,
        }
    }

    /// Labels are athlete and description, made unique by the run's
    /// number, short, and the id only when nothing else names the run.
    #[test]
    fn runs_are_labelled_by_athlete_and_description() {
        let runs = [
            loaded(
                "2026-December-18_Athlete_DEMO_001",
                "DEMO",
                "UUS T2 trial",
                1,
            ),
            loaded(
                "2026-December-18_Athlete_DEMO_002",
                "DEMO",
                "UUS T1 trial",
                2,
            ),
            loaded(
                "2026-December-18_Athlete_DEMO_003",
                "DEMO",
                "UUS T1 trial",
                3,
            ),
            loaded("R-x", "", "", 4),
            loaded(
                "R-y",
                "A2",
                "a description far longer than any key can show",
                5,
            ),
        ];
        let l = run_labels(&runs);
        assert_eq!(l[0], "DEMO · UUS T2 trial");
        assert_eq!(l[1], "DEMO · UUS T1 trial (#2)");
        assert_eq!(l[2], "DEMO · UUS T1 trial (#3)");
        assert_eq!(l[3], "R-x");
        assert_eq!(l[4], "A2 · a description far longer th…");
        assert!(l[4].chars().count() <= 5 + LABEL_DESCRIPTION_CHARS);
        // Same athlete, description and number (two sessions): the ids.
        let twins = [loaded("S1_001", "A", "d", 1), loaded("S2_001", "A", "d", 1)];
        assert_eq!(run_labels(&twins), ["S1_001", "S2_001"]);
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
