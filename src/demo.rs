//! The demo wiring: the simulated devices a station records from when no
//! hardware is plugged in. [`Demo::spawn`] starts the DAQ simulator on a
//! pseudo-terminal; its [`Demo::camera`] is the synthetic camera filming
//! the same virtual swimmer; [`Demo::start_imus`] starts four simulated
//! Shimmer3s. The station itself only sees device paths and a camera
//! starter, so it never imports `sim`; `poolside record --simulate`, the
//! app's demo rig and the soak bench all come through here.

use crate::acquisition::camera::CameraReader;
use crate::sim::camera::{SyntheticCamera, SyntheticCameraConfig};
use crate::sim::daq::{DaqSimConfig, DaqSimulator};
use crate::sim::shimmer::{CalibrationPosture, ShimmerSimulator, spawn_four};
use crate::sim::swimmer::SwimmerParams;
use crate::station::config::{CameraStarter, camera_thread_error};
use crate::station::controller::CalibrationStep;
use crate::station::imu::ImuSensorSpec;
use std::path::{Path, PathBuf};

/// The simulators' option types, as the command line names them.
pub use crate::sim::daq::ContentFault;
pub use crate::sim::shimmer::ShimmerSimArgs;
pub use crate::sim::swimmer::Dynamics;
pub use crate::sim::swimmer::Technique;

/// The simulated DAQ box: its swimmer and the faults on its line.
#[derive(Debug, Clone)]
pub struct DaqSimSettings {
    pub technique: Technique,
    pub seed: u64,
    /// Fraction of bytes corrupted on the line.
    pub corrupt_rate: f64,
    /// Fraction of frames lost on the line.
    pub drop_rate: f64,
    /// Pull the cable after this many seconds.
    pub disconnect_after_s: Option<f64>,
    /// Plug it back in this many seconds after the disconnect.
    pub reconnect_after_s: Option<f64>,
    pub clock_offset_s: f64,
    pub drift_ppm: f64,
    /// Mean tow force for an over-speed run.
    pub tow_force_n: f64,
    /// `forward` or `prescribed` (see `--dynamics`).
    pub dynamics: String,
    pub content_faults: Vec<ContentFault>,
}

impl Default for DaqSimSettings {
    /// As `poolside record --simulate` has it when no option is typed (a
    /// test in `cli` holds the two together).
    fn default() -> Self {
        Self {
            technique: Technique::T1,
            seed: 1,
            corrupt_rate: 0.0,
            drop_rate: 0.0,
            disconnect_after_s: None,
            reconnect_after_s: None,
            clock_offset_s: 3.7,
            drift_ppm: 40.0,
            tow_force_n: 0.0,
            dynamics: "forward".into(),
            content_faults: Vec::new(),
        }
    }
}

/// The synthetic camera's own settings (size, rate and latency are the
/// station's [`crate::station::config::CameraConfig`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticCameraSettings {
    pub blur: bool,
    /// Sensor noise, grey levels.
    pub noise: f64,
    pub interlace: bool,
    pub hide_led: bool,
    /// Share of frames never delivered (0 to 0.9).
    pub frame_drop_rate: f64,
    pub frame_drop_max_run: u32,
}

impl Default for SyntheticCameraSettings {
    fn default() -> Self {
        Self {
            blur: false,
            noise: 2.0,
            interlace: false,
            hide_led: false,
            frame_drop_rate: 0.0,
            frame_drop_max_run: 1,
        }
    }
}

/// The DAQ simulator's configuration for `s`.
pub fn daq_sim_config(s: &DaqSimSettings) -> Result<DaqSimConfig, String> {
    for (name, p) in [
        ("--corrupt-rate", s.corrupt_rate),
        ("--drop-rate", s.drop_rate),
    ] {
        if !(0.0..=1.0).contains(&p) {
            return Err(format!("{name} must be between 0 and 1, got {p}"));
        }
    }
    let dynamics = match s.dynamics.as_str() {
        "prescribed" => Dynamics::Prescribed,
        "forward" => Dynamics::Forward,
        o => return Err(format!("--dynamics {o}: prescribed or forward")),
    };
    Ok(DaqSimConfig {
        swimmer: SwimmerParams {
            dynamics,
            ..SwimmerParams::preset(s.technique, s.seed)
        },
        clock_offset_s: s.clock_offset_s,
        drift_ppm: s.drift_ppm,
        corrupt_byte_rate: s.corrupt_rate,
        drop_frame_rate: s.drop_rate,
        disconnect_after_s: s.disconnect_after_s,
        reconnect_after_s: s.reconnect_after_s,
        content_faults: s.content_faults.clone(),
        ..Default::default()
    })
}

/// The simulated devices of one station; dropping it stops them.
pub struct Demo {
    daq: DaqSimulator,
    imus: Vec<ShimmerSimulator>,
    seed: u64,
}

impl Demo {
    /// Starts the DAQ simulator `s` describes (a stable link to its pty
    /// when the cable is to be pulled: reconnecting needs one, as udev's
    /// by-id links give).
    pub fn spawn(s: &DaqSimSettings) -> Result<Self, String> {
        let mut cfg = daq_sim_config(s)?;
        if s.disconnect_after_s.is_some() {
            cfg.link =
                Some(std::env::temp_dir().join(format!("poolside-daq-{}", std::process::id())));
        }
        Self::spawn_config(cfg, s.tow_force_n, s.seed)
    }

    /// `poolside sim daq`: the box on a pty, with an optional stable link.
    pub fn spawn_linked(s: &DaqSimSettings, link: Option<PathBuf>) -> Result<Self, String> {
        let mut cfg = daq_sim_config(s)?;
        cfg.link = link;
        Self::spawn_config(cfg, s.tow_force_n, s.seed)
    }

    /// `poolside calibrate --simulate`: the box as the simulator's own
    /// defaults have it, the swimmer being technique 1's.
    pub fn spawn_for_calibration(seed: u64) -> Result<Self, String> {
        let cfg = DaqSimConfig {
            swimmer: SwimmerParams::preset(Technique::T1, seed),
            ..Default::default()
        };
        Self::spawn_config(cfg, 0.0, seed)
    }

    fn spawn_config(cfg: DaqSimConfig, tow_force_n: f64, seed: u64) -> Result<Self, String> {
        let daq = DaqSimulator::spawn(cfg)
            .map_err(|e| format!("could not start the DAQ simulator: {e}"))?;
        daq.world().tow_force_n = tow_force_n;
        Ok(Self {
            daq,
            imus: Vec::new(),
            seed,
        })
    }

    /// The DAQ simulator's port, for the station's configuration.
    pub fn daq_port(&self) -> &Path {
        self.daq.path()
    }

    /// The simulation's configuration, for `run.json`.
    pub fn simulation(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.daq.config).ok()
    }

    /// The synthetic camera filming the DAQ's swimmer, its LED lit by the
    /// box's LED line.
    pub fn camera(&self, synthetic: &SyntheticCameraSettings) -> CameraStarter<'_> {
        let synthetic = synthetic.clone();
        Box::new(move |c, clock, events| {
            let mut cfg = SyntheticCameraConfig {
                fps: c.fps,
                latency_s: c.latency_ms.unwrap_or(37.0) * 1e-3,
                seed: self.seed,
                ..Default::default()
            };
            cfg.render.width = c.width_px as usize;
            cfg.render.height = c.height_px as usize;
            cfg.render.led_px = (c.width_px as f64 - 40.0, 36.0, 9.0);
            cfg.render.motion_blur = synthetic.blur;
            cfg.render.noise_sd = synthetic.noise;
            cfg.render.interlaced = synthetic.interlace;
            cfg.render.led_visible = !synthetic.hide_led;
            if !(0.0..=0.9).contains(&synthetic.frame_drop_rate) {
                return Err(format!(
                    "--frame-drop-rate must be 0 to 0.9, got {}",
                    synthetic.frame_drop_rate
                ));
            }
            cfg.drop_rate = synthetic.frame_drop_rate;
            cfg.drop_max_run = synthetic.frame_drop_max_run.max(1);
            let camera = SyntheticCamera {
                cfg,
                swimmer: self.daq.config.swimmer.clone(),
                start: self.daq.start_instant(),
                led: self.daq.led_line(),
            };
            CameraReader::start(camera, clock, events).map_err(|e| camera_thread_error(&e))
        })
    }

    /// Starts four simulated Shimmer3s (shank, thigh, pelvis, sternum) on
    /// the DAQ's swimmer, their calibration posture scaled to fit a run of
    /// `duration_s` (standing up to 10 s, lying up to 5 s); their sensors
    /// for the IMU recorder, or why they did not start.
    pub fn start_imus(&mut self, duration_s: f64) -> Result<Vec<ImuSensorSpec>, String> {
        let swimmer = &self.daq.config.swimmer;
        let posture = CalibrationPosture {
            stand_s: (duration_s / 4.0).min(10.0),
            lie_s: (duration_s / 6.0).min(5.0),
            ..CalibrationPosture::default()
        };
        // The same swimmer as the tow line's and the camera's.
        self.imus = spawn_four(swimmer, posture, swimmer.seed, std::time::Instant::now())
            .map_err(|e| format!("could not start the IMU simulators: {e}"))?;
        Ok(self
            .imus
            .iter()
            .map(|s| ImuSensorSpec::new(s.config.segment, s.path()))
            .collect())
    }

    /// The simulated IMUs are running.
    pub fn has_imus(&self) -> bool {
        !self.imus.is_empty()
    }

    /// Stops the simulated IMUs (after their readers).
    pub fn stop_imus(&mut self) {
        self.imus.clear();
    }

    /// How many simulated IMUs a run records (for the disk estimate).
    pub const IMUS: usize = 4;

    /// The calibration wizard's step, done as the operator's hands would:
    /// everything unloaded, then `mass_kg` on a block or `rig_kg` on the
    /// rig.
    pub fn load_for(&self, step: CalibrationStep, mass_kg: f64, rig_kg: f64) {
        let mut w = self.daq.world();
        *w = Default::default();
        match step {
            CalibrationStep::Unload => {}
            CalibrationStep::HangOnBlock(k) => w.hung_kg[k] = mass_kg,
            CalibrationStep::HangOnRig => w.rig_kg = rig_kg,
        }
    }

    /// One world command of `poolside sim daq` (`hang BLOCK KG`, `rig KG`,
    /// `tow N`, `clear`); `Err` is the usage line to print.
    pub fn world_command(&self, line: &str) -> Result<(), &'static str> {
        let words: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| words.get(i).and_then(|w| w.parse::<f64>().ok());
        let mut w = self.daq.world();
        match words.as_slice() {
            ["hang", _, _] => match (num(1), num(2)) {
                (Some(b), Some(kg)) if (1.0..=3.0).contains(&b) => w.hung_kg[b as usize - 1] = kg,
                _ => return Err("usage: hang BLOCK(1-3) KG"),
            },
            ["rig", _] => w.rig_kg = num(1).unwrap_or(0.0),
            ["tow", _] => w.tow_force_n = num(1).unwrap_or(0.0),
            ["clear"] => *w = Default::default(),
            [] => {}
            _ => return Err("commands: hang BLOCK KG | rig KG | tow N | clear"),
        }
        Ok(())
    }
}

/// `poolside sim shimmer`: one simulated Shimmer3 on a pty.
pub fn run_shimmer_sim(a: &ShimmerSimArgs) -> Result<(), String> {
    crate::sim::shimmer::run_cli(a)
}

/// The virtual swimmer's true points and tow-line speed over `kicks`
/// kicks, filmed at 50 Hz from t = 1 s (`bench::synthetic_solve_input_for`
/// is the prescribed one), with the swimmer's motion made as
/// `dynamics` says: `Forward` is the demo's swimmer (the one `poolside
/// demo` films: joint angles driving a body in water, a realistic
/// ≈ 40 N), `Prescribed` the kinematic benchmark swimmer (its preset toe
/// amplitude at the preset speed: St ≈ 0.96, ≈ 280 N).
pub fn virtual_solve_input(
    kicks: usize,
    technique: crate::sim::swimmer::Technique,
    dynamics: crate::sim::swimmer::Dynamics,
) -> crate::model::chain::SolveInput {
    use crate::sim::swimmer::{Dynamics, SwimmerParams, VirtualSwimmer};
    let sw = VirtualSwimmer::new(SwimmerParams {
        dynamics,
        ..SwimmerParams::preset(technique, 1)
    });
    let mut input = truth_solve_input(&sw, 1.0, kicks);
    input.source = match dynamics {
        Dynamics::Prescribed => format!("virtual swimmer {technique} (truth)"),
        Dynamics::Forward => format!("virtual swimmer {technique}, forward dynamics (truth)"),
    };
    input
}

/// A virtual swimmer's true points (50 fps, the camera's rate) from
/// `t0_s` over `kicks` kicks and its tow-line speed (1 kHz, the DAQ's,
/// from 0.1 s before), with the default solve settings.
pub fn truth_solve_input(
    sw: &crate::sim::swimmer::VirtualSwimmer,
    t0_s: f64,
    kicks: usize,
) -> crate::model::chain::SolveInput {
    use crate::body::points::{N_POINTS, PointSeries, Units};
    use crate::model::chain::{SolveInput, SolveSettings, VelocityInput};
    let fps = 50.0;
    let span = (kicks as f64 + 1.2) / sw.params.kick_frequency_hz;
    let n = (span * fps).ceil() as usize;
    let mut k = PointSeries::new(Units::Metres);
    for i in 0..n {
        let t = t0_s + i as f64 / fps;
        k.push(t, sw.pose(t).points, [1.0; N_POINTS]);
    }
    let vt: Vec<f64> = (0..=((span + 0.2) * 1000.0) as usize)
        .map(|i| t0_s - 0.1 + i as f64 * 1e-3)
        .collect();
    let vv = vt.iter().map(|&t| sw.velocity_m_s(t)).collect();
    SolveInput {
        kinematics: k,
        velocity: VelocityInput::Series { t_s: vt, v_m_s: vv },
        height_m: sw.params.height_m,
        mass_kg: Some(sw.params.mass_kg),
        body: crate::model::body::BodyModel::default_model(),
        settings: SolveSettings::default(),
        source: "virtual swimmer (true points)".into(),
        notes: Vec::new(),
        extra: Vec::new(),
    }
}
