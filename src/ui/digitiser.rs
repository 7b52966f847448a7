//! The digitiser (thesis §4.2): step through the open run's frames and click
//! each point in body order; the previous frame's points are drawn as a
//! guide, undo/redo, zoom, keys, and the points flagged for review (low
//! tracking confidence) one key away. The data and its rules live in
//! `model::digitise`; this draws and clicks. Saved as `digitised.csv` in the
//! run folder (the kinematics CSV of `docs/kinematics.md`, pixels).

use super::rundata::{FrameCache, RunData};
use crate::body::Landmark;
use crate::model::digitise::Digitisation;
use eframe::egui;
use std::path::PathBuf;

pub const FILE: &str = "digitised.csv";

#[derive(Default)]
pub struct DigitiserState {
    pub dig: Option<Digitisation>,
    pub run_dir: Option<PathBuf>,
    pub frame: usize,
    /// Index into `Landmark::ALL` of the point the next click sets.
    pub landmark: usize,
    pub zoom: f32,
    pub message: Option<String>,
}

impl DigitiserState {
    /// Opens `digitised.csv` of the run, or starts empty on its frames.
    pub fn start(&mut self, dir: PathBuf, frame_t: &[f64]) {
        let path = dir.join(FILE);
        let (dig, msg) = if path.exists() {
            match crate::solve_run::digitised::read_digitisation(&path) {
                Ok(d) => (d, format!("opened {}", path.display())),
                Err(e) => (
                    Digitisation::new(frame_t),
                    format!("{}: {e}; starting empty", path.display()),
                ),
            }
        } else {
            (Digitisation::new(frame_t), "new digitisation".into())
        };
        self.dig = Some(dig);
        self.run_dir = Some(dir);
        self.frame = 0;
        self.landmark = 0;
        self.message = Some(msg);
    }

    /// Sets the current landmark at `px` and moves to the next one (the
    /// next frame after the last).
    pub fn click(&mut self, px: [f64; 2]) {
        let Some(d) = self.dig.as_mut() else { return };
        let l = Landmark::ALL[self.landmark];
        d.set_point(self.frame, l, px);
        self.landmark += 1;
        if self.landmark >= Landmark::ALL.len() {
            self.landmark = 0;
            self.frame = (self.frame + 1).min(d.frames().saturating_sub(1));
        }
    }

    /// Undoes (or redoes) the last edit and goes to where it was.
    pub fn step_history(&mut self, redo: bool) {
        let Some(d) = self.dig.as_mut() else { return };
        let at = if redo { d.redo() } else { d.undo() };
        if let Some((f, l)) = at {
            self.frame = f;
            self.landmark = l.index();
        }
    }

    pub fn save(&mut self) {
        let (Some(d), Some(dir)) = (&self.dig, &self.run_dir) else {
            return;
        };
        let p = dir.join(FILE);
        self.message = Some(
            match crate::solve_run::digitised::write_digitisation(&p, d) {
                Ok(()) => format!("saved {}", p.display()),
                Err(e) => format!("not saved: {e}"),
            },
        );
    }
}

fn keys(ui: &egui::Ui, st: &mut DigitiserState) {
    if ui.ctx().egui_wants_keyboard_input() {
        return;
    }
    let n = st.dig.as_ref().map_or(0, |d| d.frames());
    ui.input_mut(|i| {
        use egui::{Key, KeyboardShortcut, Modifiers};
        let undo = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Z));
        let redo = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Y));
        let save = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::S));
        if undo {
            st.step_history(false);
        }
        if redo {
            st.step_history(true);
        }
        if save {
            st.save();
        }
        if i.key_pressed(Key::ArrowRight) && st.frame + 1 < n {
            st.frame += 1;
        }
        if i.key_pressed(Key::ArrowLeft) {
            st.frame = st.frame.saturating_sub(1);
        }
        if i.key_pressed(Key::Tab) {
            st.landmark = (st.landmark + 1) % Landmark::ALL.len();
        }
        if i.key_pressed(Key::N)
            && let Some((f, l)) = st.dig.as_ref().and_then(|d| d.next_flagged(st.frame))
        {
            st.frame = f;
            st.landmark = l.index();
        }
        if i.key_pressed(Key::Delete)
            && let Some(d) = st.dig.as_mut()
        {
            d.clear_point(st.frame, Landmark::ALL[st.landmark]);
        }
    });
}

/// `run` is the run open on the feedback screen and `frames` its video
/// decoder (the app hands them over; the digitiser keeps only its points).
pub fn show(
    ui: &mut egui::Ui,
    st: &mut DigitiserState,
    run: Option<&RunData>,
    frames: Option<&mut FrameCache>,
) {
    let ctx = ui.ctx().clone();
    let Some(run) = run else {
        ui.label("Open a run (Runs tab, or record one) to digitise its video.");
        return;
    };
    let (dir, frame_t) = (run.dir.clone(), run.frame_t.clone());
    if st.zoom <= 0.0 {
        st.zoom = 1.0;
    }
    if st.run_dir.as_ref() != Some(&dir) {
        ui.label(format!("Run {}", run.meta.run_id));
        if frame_t.is_empty() {
            ui.label("this run has no video");
        } else if ui.button("Digitise this run").clicked() {
            st.start(dir, &frame_t);
        }
        return;
    }
    keys(ui, st);
    let Some(d) = st.dig.as_ref() else { return };
    let n = d.frames();
    let (cu, cr) = (d.can_undo(), d.can_redo());
    let l = Landmark::ALL[st.landmark];
    ui.horizontal(|ui| {
        if ui.button("< frame").on_hover_text("left arrow").clicked() {
            st.frame = st.frame.saturating_sub(1);
        }
        ui.label(format!("frame {} / {n}", st.frame));
        if ui.button("frame >").on_hover_text("right arrow").clicked() && st.frame + 1 < n {
            st.frame += 1;
        }
        ui.separator();
        egui::ComboBox::new("dig-landmark", "point")
            .selected_text(format!("click: {}", l.name()))
            .show_ui(ui, |ui| {
                for (i, m) in Landmark::ALL.iter().enumerate() {
                    ui.selectable_value(&mut st.landmark, i, m.name());
                }
            });
        ui.add(
            egui::Slider::new(&mut st.zoom, 0.5..=4.0)
                .text("zoom")
                .logarithmic(true),
        );
        ui.separator();
        if ui
            .add_enabled(cu, egui::Button::new("Undo"))
            .on_hover_text("Ctrl+Z")
            .clicked()
        {
            st.step_history(false);
        }
        if ui
            .add_enabled(cr, egui::Button::new("Redo"))
            .on_hover_text("Ctrl+Y")
            .clicked()
        {
            st.step_history(true);
        }
        if ui.button("Next flagged").on_hover_text("N").clicked()
            && let Some((f, m)) = st.dig.as_ref().and_then(|d| d.next_flagged(st.frame))
        {
            st.frame = f;
            st.landmark = m.index();
        }
        if ui.button("Save").on_hover_text("Ctrl+S").clicked() {
            st.save();
        }
    });
    let Some(d) = st.dig.as_ref() else { return };
    ui.label(format!(
        "{:.0} % of points set · {} flagged for review · Tab: next point, Delete: clear it",
        100.0 * d.completeness(),
        d.flagged().len()
    ));
    if let Some(m) = &st.message {
        ui.small(m);
    }
    let Some(cache) = frames else {
        ui.label("no video decoder");
        return;
    };
    let Some((_, tex)) = cache.get(&ctx, st.frame, 1) else {
        super::busy_mark(ui);
        ctx.request_repaint();
        return;
    };
    let size = tex.size_vec2() * st.zoom;
    egui::ScrollArea::both().show(ui, |ui| {
        let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::click());
        egui::Image::new(&tex).paint_at(ui, rect);
        let to_screen =
            |p: [f64; 2]| rect.min + egui::vec2(p[0] as f32 * st.zoom, p[1] as f32 * st.zoom);
        let painter = ui.painter_at(rect);
        let Some(d) = st.dig.as_ref() else { return };
        for g in d.guide(st.frame).iter().flatten() {
            painter.circle_stroke(
                to_screen(*g),
                5.0,
                egui::Stroke::new(1.0, egui::Color32::from_gray(200)),
            );
        }
        for (i, p) in d.series.points[st.frame].iter().enumerate() {
            if p[0].is_finite() && p[1].is_finite() {
                let low = d.series.confidence[st.frame][i] < crate::body::points::LOW_CONFIDENCE;
                let c = if low {
                    egui::Color32::RED
                } else {
                    egui::Color32::from_rgb(60, 230, 90)
                };
                painter.circle_filled(to_screen(*p), 4.0, c);
                painter.text(
                    to_screen(*p) + egui::vec2(6.0, -6.0),
                    egui::Align2::LEFT_BOTTOM,
                    Landmark::ALL[i].name(),
                    egui::FontId::proportional(12.0),
                    c,
                );
            }
        }
        if let Some(s) = d.suggestion(st.frame, l) {
            painter.circle_stroke(
                to_screen(s),
                8.0,
                egui::Stroke::new(1.5, egui::Color32::YELLOW),
            );
        }
        if resp.clicked()
            && let Some(pos) = resp.interact_pointer_pos()
        {
            let v = (pos - rect.min) / st.zoom;
            st.click([v.x as f64, v.y as f64]);
        }
    });
}
