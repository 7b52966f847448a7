//! The desktop app (eframe/egui, glow renderer): operator screen,
//! calibration wizard, feedback screen, overlay, athlete screen, run
//! browser and exports. One file per panel: each panel owns its state,
//! reads the session through `panel::PanelCtx` and returns
//! `panel::Command`s that `app::App` applies (no panel takes the app or
//! another panel's state); the screenshot script is `walkthrough.rs`. The
//! library below does the work (the rig thread drives `RunController`).

pub mod annotate;
pub mod app;
pub mod athlete;
pub mod body_form;
pub mod browser;
pub mod calibration;
pub mod compare;
pub mod digitiser;
pub mod energy;
pub mod export;
pub mod feedback;
pub mod kicks;
pub mod operator;
pub mod overlay;
pub mod panel;
pub mod playback;
pub mod rig;
pub mod rundata;
pub mod settings;
pub mod solver;
pub mod studies;
pub mod timing;
pub mod traces;
pub mod trends;
pub mod verdict;
pub mod video_controls;
pub mod video_view;
pub mod walkthrough;

use std::process::ExitCode;

/// A busy mark that repaints at 4 Hz, not every frame: egui's spinner
/// repaints at the display's rate, which on a software renderer takes most
/// of a core from the background work it is waiting for (a solve after
/// Stop).
pub fn busy_mark(ui: &mut eframe::egui::Ui) {
    let t = ui.input(|i| i.time);
    let dots = ["·  ", "·· ", "···", " ··"][(t * 4.0) as usize % 4];
    ui.monospace(dots);
    ui.ctx()
        .request_repaint_after(std::time::Duration::from_millis(250));
}

/// The window's first size: 1280×800, or POOLSIDE_WINDOW_SIZE=WxH (the
/// screenshots at 1920×1080).
fn window_size() -> [f32; 2] {
    std::env::var("POOLSIDE_WINDOW_SIZE")
        .ok()
        .and_then(|v| {
            let (w, h) = v.split_once('x')?;
            Some([w.trim().parse().ok()?, h.trim().parse().ok()?])
        })
        .filter(|[w, h]: &[f32; 2]| *w >= 900.0 && *h >= 600.0)
        .unwrap_or([1280.0, 800.0])
}

/// Whether a display is there to open a window on.
pub fn display_available() -> bool {
    if cfg!(any(target_os = "windows", target_os = "macos")) {
        return true;
    }
    ["DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()))
}

pub const HEADLESS_HINT: &str = "the headless tools work without one: poolside record|inspect|calibrate|demo|sim|bench (poolside --help)";

/// The window's icon (packaging/poolside.svg rasterised); an empty icon,
/// the platform's default, if it would not decode.
pub fn window_icon() -> std::sync::Arc<eframe::egui::IconData> {
    let png = include_bytes!("../../packaging/poolside.png");
    std::sync::Arc::new(eframe::icon_data::from_png_bytes(png).unwrap_or_default())
}

/// Opens the app window (demo mode on simulated devices unless the
/// settings name a DAQ port).
pub fn run_app() -> ExitCode {
    if !display_available() {
        eprintln!(
            "poolside: no display (DISPLAY and WAYLAND_DISPLAY are not set), so the desktop app cannot open; {HEADLESS_HINT}"
        );
        return ExitCode::from(2);
    }
    let options = eframe::NativeOptions {
        renderer: eframe::Renderer::Glow,
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title("poolside")
            .with_app_id("poolside")
            .with_inner_size(window_size())
            .with_min_inner_size([900.0, 600.0])
            .with_icon(window_icon()),
        // A size asked for (the screenshots) wins over the one saved.
        persist_window: std::env::var_os("POOLSIDE_WINDOW_SIZE").is_none(),
        ..Default::default()
    };
    match eframe::run_native(
        "poolside",
        options,
        Box::new(|cc| Ok(Box::new(app::App::from_creation(cc)))),
    ) {
        Ok(()) => match crate::run::signals::received() {
            // Closed by SIGINT/SIGTERM (the run, if any, stopped and marked).
            Some(_) => ExitCode::FAILURE,
            None => ExitCode::SUCCESS,
        },
        Err(e) => {
            eprintln!(
                "poolside: the desktop app could not start ({}); {HEADLESS_HINT}",
                e.to_string().replace('\n', " ")
            );
            ExitCode::FAILURE
        }
    }
}
