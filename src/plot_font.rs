//! The one font every plotters figure draws with (exports, clips, study
//! figures): egui's embedded Ubuntu Light, registered once under a family
//! name, so no figure depends on the fonts a machine happens to have.

/// The family name figures ask plotters for.
pub const FONT: &str = "sans-serif";

/// Registers [`FONT`] (once per process; later calls do nothing).
pub fn register() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            FONT,
            plotters::style::FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}
