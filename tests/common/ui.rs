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

/// 12 s of a swim from 100 s on the session clock at 1 kHz: velocity
/// `v` ± 0.1 m/s at 1.5 Hz (shifted by `phase_s`) and the distance it
/// integrates to. Returns (samples, t, velocity, distance).
pub fn swim_trace(v: f64, phase_s: f64) -> (usize, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = 12_000;
    let t: Vec<f64> = (0..n).map(|i| 100.0 + i as f64 * 1e-3).collect();
    let vel: Vec<f64> = t
        .iter()
        .map(|&x| v + 0.1 * (2.0 * std::f64::consts::PI * 1.5 * (x - phase_s)).sin())
        .collect();
    let mut d = vec![0.0; n];
    for i in 1..n {
        d[i] = d[i - 1] + 0.5 * (vel[i] + vel[i - 1]) * 1e-3;
    }
    (n, t, vel, d)
}

/// The signals of [`swim_trace`]: 10 N on each force block and, when
/// `led_from_s` is given, a 0.3 s LED flash that many seconds after 100 s.
pub fn swim_signals(
    v: f64,
    phase_s: f64,
    led_from_s: Option<f64>,
) -> poolside::run::store::Signals {
    let (n, t, vel, d) = swim_trace(v, phase_s);
    let led = match led_from_s {
        Some(at) => t
            .iter()
            .map(|&x| x >= 100.0 + at && x < 100.3 + at)
            .collect(),
        None => vec![false; n],
    };
    poolside::run::store::Signals {
        line_m: d.clone(),
        distance_m: d,
        velocity_m_s: vel,
        force_n: [vec![10.0; n], vec![10.0; n], vec![10.0; n]],
        force_total_n: vec![30.0; n],
        led,
        t_s: t,
    }
}
