//! Helpers for the UI tests (egui_kittest): a harness on the app, frames
//! stepped until a condition holds, buttons clicked by label.
#![allow(dead_code)]

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use poolside::ui::app::App;
use poolside::ui::settings::Settings;
use std::path::Path;
use std::time::{Duration, Instant};

pub fn harness(app: App) -> Harness<'static, App> {
    Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .build_ui_state(|ui, app: &mut App| app.show(ui), app)
}

/// Steps frames (in real time) until `cond` holds.
pub fn wait(h: &mut Harness<'static, App>, what: &str, secs: f64, cond: impl Fn(&App) -> bool) {
    let t = Instant::now();
    while !cond(h.state()) {
        assert!(
            t.elapsed().as_secs_f64() < secs,
            "timed out waiting for {what}; state {:?}, messages {:?}",
            h.state().run_state,
            h.state().messages
        );
        h.step();
        std::thread::sleep(Duration::from_millis(15));
    }
    h.step();
}

pub fn enabled(h: &Harness<'static, App>, label: &str) -> bool {
    !h.get_by_label(label).accesskit_node().is_disabled()
}

pub fn click(h: &mut Harness<'static, App>, label: &str) {
    h.get_by_label(label).click();
    h.step();
    h.step();
}

pub fn rig_up(h: &mut Harness<'static, App>) {
    wait(h, "the simulated rig", 20.0, |a| {
        a.rig_ready() && a.status.daq_connected
    });
}

/// The UI tests' settings: a data folder of their own, short countdown,
/// zero and calibration recordings (the simulated rig answers at once).
pub fn test_settings(root: &Path) -> Settings {
    Settings {
        data_root: root.to_path_buf(),
        session_name: "2026-01-01_uitest".into(),
        athlete_id: "T1".into(),
        countdown_s: 0.5,
        zero_s: 0.3,
        calibration_record_s: 0.4,
        ..Default::default()
    }
}
