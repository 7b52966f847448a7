//! Settings that persist between launches (eframe storage). Only plain
//! values live here; devices, threads and loaded runs are live resources
//! kept elsewhere in the app and never serialised.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

pub const STORAGE_KEY: &str = "poolside.settings";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Folder holding the sessions and `poolside.sqlite`.
    pub data_root: PathBuf,
    /// Session folder name, `YYYY-MM-DD_<name>`; empty = today's `_demo`.
    pub session_name: String,
    pub athlete_id: String,
    pub description: String,
    pub comments: String,
    /// Tow speed for tow-rig runs, m/s (None = free swim).
    pub tow_speed_m_s: Option<f64>,
    /// Trigger countdown, seconds.
    pub countdown_s: f64,
    /// Acquire Zero recording, seconds.
    pub zero_s: f64,
    /// Calibration mass, kg (iDAQ: 20 kg).
    pub calibration_mass_kg: f64,
    /// Seconds per calibration recording (iDAQ: 10).
    pub calibration_record_s: f64,
    /// Random LED flashes while recording.
    pub auto_led: bool,
    /// Live trace history shown, seconds.
    pub live_window_s: f64,
    /// Devices: simulated (demo mode) or a real DAQ port.
    pub simulate: bool,
    pub daq_port: String,
    pub camera_index: Option<u32>,
    pub daq_rate_hz: u16,
    pub demo_seed: u64,
    /// Feedback playback speed (1 = real time).
    pub playback_speed: f64,
    /// Overlay: the distance raced, metres (thesis fig. 3.5: 15 m).
    pub overlay_target_m: f64,
    pub overlay_mark_m: f64,
    pub show_debug: bool,
    /// Solve every run (kinematics → thrust → muscles) as soon as it stops.
    pub auto_solve: bool,
    /// The settings of that solve.
    pub solve: crate::solve_run::RunSolveSettings,
    /// Version of these settings as saved (0: before versions were kept;
    /// a missing field is 0, not today's version).
    #[serde(default)]
    pub version: u32,
}

/// The version [`Settings::migrated`] brings saved settings to.
pub const SETTINGS_VERSION: u32 = 1;

impl Default for Settings {
    fn default() -> Self {
        Self {
            data_root: default_data_root(),
            session_name: String::new(),
            athlete_id: "DEMO".into(),
            description: "UUS T1".into(),
            comments: String::new(),
            tow_speed_m_s: None,
            countdown_s: 3.0,
            zero_s: 1.0,
            calibration_mass_kg: crate::acquisition::units::DEFAULT_MASS_KG,
            calibration_record_s: 10.0,
            auto_led: true,
            live_window_s: 20.0,
            simulate: true,
            daq_port: String::new(),
            camera_index: None,
            daq_rate_hz: 1000,
            demo_seed: 1,
            playback_speed: 1.0,
            overlay_target_m: 15.0,
            overlay_mark_m: 5.0,
            show_debug: false,
            auto_solve: true,
            solve: Default::default(),
            version: SETTINGS_VERSION,
        }
    }
}

fn default_data_root() -> PathBuf {
    if let Some(p) = std::env::var_os("POOLSIDE_DATA") {
        return PathBuf::from(p);
    }
    match std::env::var_os("HOME") {
        Some(h) => PathBuf::from(h).join("poolside-data"),
        None => PathBuf::from("poolside-data"),
    }
}

impl Settings {
    /// Saved settings brought up to date. A default saved by an older
    /// version is that version's default, not the user's choice: the
    /// auto-solve filter `kick:3` (the default before version 1) becomes
    /// today's default (`kick4:3`); a filter the user typed is kept.
    pub fn migrated(mut self) -> Self {
        if self.version < 1 && self.solve.filter == "kick:3" {
            self.solve.filter = crate::solve_run::RunSolveSettings::default().filter;
        }
        self.version = SETTINGS_VERSION;
        self
    }

    /// The session folder runs go into.
    pub fn session_dir(&self) -> PathBuf {
        let name = if self.session_name.trim().is_empty() {
            format!("{}_demo", chrono::Local::now().format("%Y-%m-%d"))
        } else {
            self.session_name.trim().to_string()
        };
        self.data_root.join(name)
    }

    /// Where exports are written.
    pub fn export_dir(&self) -> PathBuf {
        self.data_root.join("exports")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_fields_take_defaults() {
        let s: Settings = serde_json::from_str(r#"{"athlete_id":"A7"}"#).unwrap();
        assert_eq!(s.athlete_id, "A7");
        assert_eq!(s.calibration_mass_kg, 20.0);
        assert_eq!(s.overlay_target_m, 15.0);
        // Unknown fields from a newer version are ignored.
        let s: Settings = serde_json::from_str(r#"{"future":1}"#).unwrap();
        assert_eq!(s.countdown_s, 3.0);
    }

    /// The old default filter saved before versions is today's default
    /// after migration; a filter the user chose stays.
    #[test]
    fn an_old_saved_default_becomes_todays_default() {
        let old: Settings = serde_json::from_str(r#"{"solve":{"filter":"kick:3"}}"#).unwrap();
        assert_eq!(old.version, 0, "a file without a version is version 0");
        assert_eq!(old.migrated().solve.filter, "kick4:3");
        assert_eq!(Settings::default().version, SETTINGS_VERSION);
        let chosen: Settings =
            serde_json::from_str(r#"{"version":0,"solve":{"filter":"butterworth:6"}}"#).unwrap();
        assert_eq!(chosen.migrated().solve.filter, "butterworth:6");
        let new: Settings =
            serde_json::from_str(r#"{"version":1,"solve":{"filter":"kick:3"}}"#).unwrap();
        assert_eq!(new.migrated().solve.filter, "kick:3");
    }
}
