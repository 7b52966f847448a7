//! The calibration wizard (iDAQ's Low/High Calibrate): no-load recording,
//! the weight on each block in turn, per-block gain and offset, then the
//! verification run with the weight on the rig, accepted within 0.5 % of
//! m·g or rejected with the reason. `RunController::calibrate` does the
//! procedure on the rig thread; the wizard shows each step and sends the
//! operator's "done". In demo mode that answer also moves the simulated
//! weights (the operator's hands).

use super::panel::{Command, PanelCtx};
use super::rig::{CalReply, RigCmd};
use crate::acquisition::units::{DEFAULT_G_M_S2, ForceCalibration};
use crate::run::state::RunAction;
use crate::station::controller::{CalibrationOutcome, CalibrationStep};
use eframe::egui;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Clone, Default)]
pub enum Stage {
    #[default]
    Setup,
    /// The operator must do this step, then press Done.
    Instruct(CalibrationStep),
    /// Recording after the operator's Done.
    Recording(CalibrationStep, Instant),
    Done(Box<CalibrationOutcome>),
    Failed(String),
}

#[derive(Debug, Default)]
pub struct CalibrationWizard {
    pub stage: Stage,
    /// Demo mode: the mass really hung for the verification run, kg (the
    /// wrong weight picked up, or a rope rubbing, shows as a rejection).
    pub demo_rig_kg: Option<f64>,
    pub steps_done: Vec<String>,
    /// Confirm every step automatically (the scripted walk-through).
    pub auto_confirm: bool,
    pub files: Vec<PathBuf>,
    files_scanned: bool,
}

impl CalibrationWizard {
    pub fn on_step(&mut self, step: CalibrationStep) {
        if let Stage::Recording(s, t) = &self.stage {
            self.steps_done.push(format!(
                "{} ({:.1} s)",
                describe(*s),
                t.elapsed().as_secs_f64()
            ));
        }
        self.stage = Stage::Instruct(step);
    }

    pub fn on_outcome(&mut self, o: CalibrationOutcome) {
        self.files_scanned = false;
        self.stage = Stage::Done(Box::new(o));
    }

    pub fn on_failed(&mut self, e: String) {
        self.stage = Stage::Failed(e);
    }

    pub fn active(&self) -> bool {
        matches!(self.stage, Stage::Instruct(_) | Stage::Recording(..))
    }
}

fn describe(s: CalibrationStep) -> String {
    match s {
        CalibrationStep::Unload => "no-load / unload".into(),
        CalibrationStep::HangOnBlock(k) => format!("loaded, block {}", k + 1),
        CalibrationStep::HangOnRig => "verification on the rig".into(),
    }
}

/// The operator's Done for the step on screen.
pub fn confirm(wiz: &mut CalibrationWizard, cx: &mut PanelCtx) {
    if let Stage::Instruct(step) = wiz.stage.clone()
        && cx.has_rig
    {
        cx.send(Command::CalReply(CalReply::Done));
        wiz.stage = Stage::Recording(step, Instant::now());
    }
}

/// Asks the rig to calibrate with the masses and times on the form.
pub fn start(wiz: &mut CalibrationWizard, cx: &mut PanelCtx) {
    if !cx.has_rig {
        return;
    }
    wiz.steps_done.clear();
    wiz.stage = Stage::Recording(CalibrationStep::Unload, Instant::now());
    cx.send(Command::Rig(RigCmd::Calibrate {
        mass_kg: cx.settings.calibration_mass_kg,
        record_s: cx.settings.calibration_record_s,
        demo_rig_kg: if cx.simulated { wiz.demo_rig_kg } else { None },
    }));
    // The controller asks for the first step at once.
    wiz.stage = Stage::Setup;
    wiz.steps_done.clear();
    cx.send(Command::Busy("Calibrating…".into()));
}

fn scan_files(wiz: &mut CalibrationWizard, data_root: &std::path::Path) {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir(data_root) {
        for s in rd.flatten() {
            if let Ok(c) = std::fs::read_dir(s.path().join("calibration")) {
                v.extend(
                    c.flatten()
                        .map(|e| e.path())
                        .filter(|p| p.extension().is_some_and(|x| x == "json")),
                );
            }
        }
    }
    v.sort();
    v.reverse();
    wiz.files = v;
    wiz.files_scanned = true;
}

pub fn show(ui: &mut egui::Ui, wiz: &mut CalibrationWizard, cx: &mut PanelCtx) {
    if !wiz.files_scanned {
        scan_files(wiz, &cx.settings.data_root);
    }
    if wiz.auto_confirm && matches!(wiz.stage, Stage::Instruct(_)) {
        confirm(wiz, cx);
    }
    ui.heading("Calibration");
    ui.label(
        "No-load recording, then the weight on each force block in turn (gain and offset per block), \
         then a verification run with the weight on the tow rig: it must read m·g within 0.5 %.",
    );
    ui.separator();
    let can_start = cx.rig_ready
        && cx.busy.is_none()
        && cx.run_state.allows(RunAction::Calibrate)
        && !wiz.active();
    egui::Grid::new("cal-setup").num_columns(2).show(ui, |ui| {
        ui.label("Calibration mass");
        ui.add_enabled(
            can_start,
            egui::DragValue::new(&mut cx.settings.calibration_mass_kg)
                .range(0.5..=200.0)
                .speed(0.1)
                .suffix(" kg"),
        );
        ui.end_row();
        ui.label("Expected load");
        ui.label(format!(
            "{:.1} N (g = {DEFAULT_G_M_S2} m/s²)",
            cx.settings.calibration_mass_kg * DEFAULT_G_M_S2
        ));
        ui.end_row();
        ui.label("Each recording");
        ui.add_enabled(
            can_start,
            egui::DragValue::new(&mut cx.settings.calibration_record_s)
                .range(0.2..=60.0)
                .suffix(" s"),
        );
        ui.end_row();
        if cx.simulated {
            ui.label("Demo: weight really on the rig");
            ui.horizontal(|ui| {
                let mut other = wiz.demo_rig_kg.is_some();
                ui.checkbox(&mut other, "different weight for the verification");
                if other {
                    let mut kg = wiz.demo_rig_kg.unwrap_or(cx.settings.calibration_mass_kg);
                    ui.add(egui::DragValue::new(&mut kg).speed(0.01).suffix(" kg"));
                    wiz.demo_rig_kg = Some(kg);
                } else {
                    wiz.demo_rig_kg = None;
                }
            });
            ui.end_row();
        }
    });
    if !cx.run_state.allows(RunAction::Calibrate) {
        ui.label(format!(
            "Calibrate is not possible while {}: Reset first.",
            cx.run_state.describe()
        ));
    }
    if ui
        .add_enabled(
            can_start,
            egui::Button::new(egui::RichText::new("Start calibration").size(16.0)),
        )
        .clicked()
    {
        start(wiz, cx);
    }
    ui.separator();
    for s in &wiz.steps_done {
        ui.label(format!("done: {s}"));
    }
    let mass = cx.settings.calibration_mass_kg;
    match wiz.stage.clone() {
        Stage::Setup => {}
        Stage::Instruct(step) => {
            ui.label(
                egui::RichText::new(step.instruction(mass))
                    .size(20.0)
                    .strong(),
            );
            if cx.simulated {
                ui.label("(demo: Done moves the simulated weight)");
            }
            ui.horizontal(|ui| {
                if ui.button(egui::RichText::new("Done").size(16.0)).clicked() {
                    confirm(wiz, cx);
                }
                if ui.button("Cancel").clicked() {
                    cx.send(Command::CalReply(CalReply::Cancel));
                }
            });
        }
        Stage::Recording(step, t) => {
            ui.horizontal(|ui| {
                super::busy_mark(ui);
                let total = cx.settings.calibration_record_s;
                ui.label(format!(
                    "recording ({}): {:.1} of {:.1} s",
                    describe(step),
                    t.elapsed().as_secs_f64().min(total),
                    total
                ));
            });
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(100));
        }
        Stage::Done(o) => outcome(ui, &o),
        Stage::Failed(e) => {
            ui.colored_label(egui::Color32::RED, format!("calibration failed: {e}"));
            ui.label("Repeat the calibration.");
        }
    }
    ui.separator();
    ui.collapsing("Calibration files (reusable)", |ui| {
        ui.label(format!("In use: {}", cx.status.calibration));
        let mut use_file = None;
        for f in &wiz.files {
            ui.horizontal(|ui| {
                ui.label(f.display().to_string());
                if ui.small_button("Use").clicked() {
                    use_file = Some(f.clone());
                }
            });
        }
        if wiz.files.is_empty() {
            ui.label("none yet");
        }
        if let Some(f) = use_file {
            cx.send(Command::Rig(RigCmd::UseCalibration(f)));
        }
    });
}

fn outcome(ui: &mut egui::Ui, o: &CalibrationOutcome) {
    let c: &ForceCalibration = &o.calibration;
    egui::Grid::new("cal-blocks")
        .striped(true)
        .num_columns(5)
        .show(ui, |ui| {
            for h in [
                "block",
                "gain (counts/N)",
                "offset (counts)",
                "noise (counts)",
                "samples",
            ] {
                ui.strong(h);
            }
            ui.end_row();
            for (k, b) in c.blocks.iter().enumerate() {
                ui.label(format!("{}", k + 1));
                ui.label(format!("{:.3}", b.gain_counts_per_n));
                ui.label(format!("{:.1}", b.offset_counts));
                ui.label(format!("{:.1}", b.noise_counts));
                ui.label(format!("{}", b.samples));
                ui.end_row();
            }
        });
    let v = &o.verification;
    let (color, text) = if v.accepted {
        (egui::Color32::from_rgb(20, 140, 50), v.message())
    } else {
        (egui::Color32::from_rgb(200, 30, 30), v.message())
    };
    ui.label(egui::RichText::new(text).color(color).size(16.0).strong());
    match &o.saved_to {
        Some(p) => {
            ui.label(format!(
                "Saved to {} and used for every later run of this session.",
                p.display()
            ));
        }
        None => {
            ui.label(
                egui::RichText::new("Not saved. Repeat the calibration (Start calibration).")
                    .color(color),
            );
        }
    }
}
