//! The command line (a contract: other tools call these; see
//! `docs/architecture.md`). Each command prints plain words on error and
//! returns a failing exit code; nothing panics on bad input.

use crate::demo::{DaqSimSettings, Demo, SyntheticCameraSettings, Technique};
use crate::station::config::CameraConfig;
use clap::{Args, Parser, Subcommand};
use std::io::BufRead;
use std::path::PathBuf;

mod calibrate;
pub mod desktop;
mod export_clip;
mod feedback_bench;
mod inspect;
mod record;
pub mod study;

pub use inspect::inspect;
pub use record::{plan_flashes, record};

#[derive(Parser, Debug)]
#[command(
    name = "poolside",
    version,
    about = "Poolside acquisition and feedback for swimming research"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// A whole trial on simulated devices: record, then inspect.
    Demo {
        #[arg(long, default_value = "poolside-data")]
        root: PathBuf,
        #[arg(long, default_value_t = 10.0, value_parser = crate::cli_values::duration_s)]
        duration: f64,
    },
    /// Record one run headless (simulated devices with --simulate).
    Record(Box<RecordArgs>),
    /// Stream statistics of a saved run: samples, rates, gaps, corrupt and
    /// missing frames, clock fits, LED sync.
    Inspect { run_dir: PathBuf },
    /// List the cameras the system offers.
    Cameras,
    /// Calibrate the force blocks with a hung weight.
    Calibrate(Box<CalibrateArgs>),
    /// Run a simulated device on a new pseudo-terminal (path on the first line).
    Sim {
        #[command(subcommand)]
        device: SimDevice,
    },
    /// Kinematics → Lighthill thrust on a saved run (tracking its video) or
    /// on a kinematics CSV; writes results.json and result series.
    Solve(Box<crate::cli_solve::SolveArgs>),
    /// A trimmed clip of a saved run's video (in → out, seconds from the
    /// run's start) with the velocity and cursor drawn on; AVI, MP4 too.
    ExportClip(Box<export_clip::ExportClipArgs>),
    /// The desktop's launcher entry and icon: printed, or installed for the
    /// user under $XDG_DATA_HOME (~/.local/share) with --install.
    DesktopEntry {
        /// Write applications/poolside.desktop and the icons.
        #[arg(long, conflicts_with = "uninstall")]
        install: bool,
        /// Remove what --install wrote.
        #[arg(long)]
        uninstall: bool,
    },
    /// Studies: many solves of one run (a settings sweep, …) into a study
    /// folder, here on every core or as a Slurm array job.
    Study(Box<study::StudyArgs>),
    /// Benchmarks that print figures.
    Bench {
        #[command(subcommand)]
        which: BenchWhich,
    },
}

/// Options as the command line gives them when none is typed: the one
/// source of the defaults for the app's rig, `demo` and the benches.
fn command_line_defaults<T: Args>() -> T {
    #[derive(Parser)]
    struct Only<T: Args> {
        #[command(flatten)]
        options: T,
    }
    Only::<T>::parse_from(["poolside"]).options
}

impl Default for SimFaults {
    fn default() -> Self {
        command_line_defaults()
    }
}

impl Default for CameraArgs {
    fn default() -> Self {
        command_line_defaults()
    }
}

#[derive(Args, Debug, Clone)]
pub struct SimFaults {
    /// Fraction of bytes corrupted on the line.
    #[arg(long, default_value_t = 0.0, value_parser = crate::cli_values::share)]
    pub corrupt_rate: f64,
    /// Fraction of frames lost on the line.
    #[arg(long, default_value_t = 0.0, value_parser = crate::cli_values::share)]
    pub drop_rate: f64,
    /// Pull the cable after this many seconds.
    #[arg(long, value_parser = crate::cli_values::fault_at_s)]
    pub disconnect_after: Option<f64>,
    /// Plug it back in this many seconds after the disconnect.
    #[arg(long, value_parser = crate::cli_values::fault_at_s)]
    pub reconnect_after: Option<f64>,
    /// Device clock offset, seconds.
    #[arg(long, default_value_t = 3.7, value_parser = crate::cli_values::clock_offset_s)]
    pub clock_offset: f64,
    /// Device clock drift, ppm.
    #[arg(long, default_value_t = 40.0, value_parser = crate::cli_values::drift_ppm)]
    pub drift_ppm: f64,
    /// Mean tow force for an over-speed run, newtons.
    #[arg(long, default_value_t = 0.0, value_parser = crate::cli_values::force_n)]
    pub tow_force: f64,
    /// The virtual swimmer: `forward` (the joint angles drive a forward
    /// simulation in water; dynamically consistent, see docs/validation.md)
    /// or `prescribed` (joint angles, heave and speed as harmonics, the
    /// thesis's Table 5.1 amplitudes; not consistent with any loads, so its
    /// muscle figures are invalid). The tow line, the camera and the IMUs
    /// all film the same swimmer.
    #[arg(long, default_value = "forward")]
    pub dynamics: String,
    /// A lie the simulated box tells with a valid CRC (repeatable):
    /// KIND@AT_S=VALUE[xN], KIND timestamp (shift, s), force (block 1
    /// counts), encoder (shift, counts) or sequence (shift), for N samples
    /// from AT_S seconds after the simulator starts (no xN: from then on).
    /// E.g. timestamp@3=-0.5x1, timestamp@3=+1000, force@3=2147483647x5.
    #[arg(long = "content-fault", value_name = "KIND@AT_S=VALUE[xN]", value_parser = crate::demo::ContentFault::parse)]
    pub content_faults: Vec<crate::demo::ContentFault>,
}

#[derive(Args, Debug)]
pub struct RecordArgs {
    /// Use simulated devices (through the real readers, over ptys).
    #[arg(long)]
    pub simulate: bool,
    #[arg(long, default_value_t = 20.0, value_parser = crate::cli_values::duration_s)]
    pub duration: f64,
    #[arg(long, default_value = "t1")]
    pub technique: Technique,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Session folder (created if missing), by convention YYYY-MM-DD_<name>.
    #[arg(long)]
    pub session: PathBuf,
    #[arg(long)]
    pub athlete: String,
    #[arg(long, default_value = "")]
    pub description: String,
    #[arg(long, default_value = "")]
    pub comments: String,
    #[arg(long, value_parser = crate::cli_values::speed_m_s)]
    pub tow_speed: Option<f64>,
    /// DAQ serial port (real hardware), e.g. /dev/ttyACM0.
    #[arg(long)]
    pub daq: Option<PathBuf>,
    #[arg(long, default_value_t = 1000, value_parser = crate::cli_values::daq_rate_hz)]
    pub rate: u16,
    /// Seconds of no-load data for Acquire Zero (0 to skip).
    #[arg(long, default_value_t = 1.0, value_parser = crate::cli_values::settle_s)]
    pub zero_s: f64,
    /// Calibration file (default: the session's newest, else nominal gains).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Random LED flashes during the run (the automatic mode).
    #[arg(long, default_value_t = 8)]
    pub led_flashes: usize,
    #[command(flatten)]
    pub faults: SimFaults,
    /// IMUs (issue 4): a Shimmer3 per segment, e.g. --imu shank=/dev/rfcomm0.
    #[arg(long = "imu", value_name = "SEGMENT=PORT")]
    pub imus: Vec<String>,
    /// With --simulate: four simulated Shimmer3s (shank, thigh, pelvis,
    /// sternum) with the calibration posture before the swimming.
    #[arg(long)]
    pub sim_imus: bool,
    /// A requested device that fails (an IMU that cannot be opened or
    /// drops out for good, a DAQ stream cut for good) is a warning in
    /// run.json and, without this flag, a failing exit code once the run
    /// is saved; with it the exit is 0 if all else went well.
    #[arg(long)]
    pub continue_without_failed_devices: bool,
    #[command(flatten)]
    pub camera: CameraArgs,
}

#[derive(Args, Debug, Clone)]
pub struct CameraArgs {
    /// A real camera by index (overrides the synthetic one of --simulate).
    #[arg(long)]
    pub camera: Option<u32>,
    /// Record without video.
    #[arg(long)]
    pub no_camera: bool,
    #[arg(long, default_value_t = 50.0, value_parser = crate::cli_values::fps)]
    pub fps: f64,
    #[arg(long, default_value_t = 640, value_parser = crate::cli_values::pixels)]
    pub width: u32,
    #[arg(long, default_value_t = 480, value_parser = crate::cli_values::pixels)]
    pub height: u32,
    /// Capture latency: synthetic camera's true latency, or a real camera's
    /// known latency (a calibration value), milliseconds.
    #[arg(long, value_parser = crate::cli_values::latency_ms)]
    pub latency_ms: Option<f64>,
    /// Synthetic camera: motion blur.
    #[arg(long)]
    pub blur: bool,
    /// Synthetic camera: sensor noise, grey levels.
    #[arg(long, default_value_t = 2.0, value_parser = crate::cli_values::noise)]
    pub noise: f64,
    /// Synthetic camera: interlaced fields (PAL-style).
    #[arg(long)]
    pub interlace: bool,
    /// Synthetic camera: the LED out of view.
    #[arg(long)]
    pub hide_led: bool,
    /// Synthetic camera: share of video frames never delivered (0 to 0.9),
    /// as a real camera drops them; seeded by --seed. (--drop-rate is the
    /// DAQ line's.)
    #[arg(long, default_value_t = 0.0, value_parser = crate::cli_values::share)]
    pub frame_drop_rate: f64,
    /// Synthetic camera: longest run of consecutive dropped frames.
    #[arg(long, default_value_t = 1)]
    pub frame_drop_max_run: u32,
}

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    #[arg(long)]
    pub simulate: bool,
    #[arg(long)]
    pub daq: Option<PathBuf>,
    #[arg(long)]
    pub session: PathBuf,
    #[arg(long, default_value_t = crate::acquisition::units::DEFAULT_MASS_KG, value_parser = crate::cli_values::mass_kg)]
    pub mass: f64,
    /// Seconds per recording (iDAQ: 10).
    #[arg(long, default_value_t = 10.0, value_parser = crate::cli_values::calibration_s)]
    pub record_s: f64,
    /// Simulated only: the mass really hung for the verification run (as if
    /// the operator picked up the wrong weight), to see a rejection.
    #[arg(long, value_parser = crate::cli_values::mass_kg)]
    pub verify_true_mass: Option<f64>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Subcommand, Debug)]
pub enum SimDevice {
    /// The DAQ box. Stdin takes world commands: `hang BLOCK KG`, `rig KG`,
    /// `tow N`, `clear`; closing stdin stops the simulator.
    Daq {
        #[arg(long, default_value = "t1")]
        technique: Technique,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Keep a stable symlink to the current pty (needed to reconnect).
        #[arg(long)]
        link: Option<PathBuf>,
        #[command(flatten)]
        faults: SimFaults,
    },
    /// A Shimmer3 IMU on one segment (Bluetooth SPP protocol, as pyshimmer
    /// talks to it); closing stdin stops it.
    Shimmer(crate::demo::ShimmerSimArgs),
}

#[derive(Subcommand, Debug)]
pub enum BenchWhich {
    /// The station left running: DAQ 1 kHz, camera, four IMUs, a run every
    /// minute; memory, open files and threads after each run (a leak shows
    /// as growth; the pass mark is below 10 %).
    Soak {
        /// Total wall time, minutes (4 hours by default).
        #[arg(long, default_value_t = 240.0, value_parser = crate::cli_values::soak_minutes)]
        minutes: f64,
        /// One run starts every this many seconds.
        #[arg(long, default_value_t = 60.0, value_parser = crate::cli_values::duration_s)]
        run_every_s: f64,
        /// Each run records this long.
        #[arg(long, default_value_t = 50.0, value_parser = crate::cli_values::duration_s)]
        run_s: f64,
        #[arg(long, default_value_t = 50.0, value_parser = crate::cli_values::fps)]
        fps: f64,
        /// Without the four simulated IMUs.
        #[arg(long)]
        no_imus: bool,
        /// Growth is judged after this warm-up, minutes (bounded stores
        /// fill by design before it).
        #[arg(long, default_value_t = 10.0, value_parser = crate::cli_values::soak_warmup_minutes)]
        warmup_minutes: f64,
        /// Session folder (default: a temporary one, removed after).
        #[arg(long)]
        session: Option<PathBuf>,
    },
    /// Four simulated Shimmer3 IMUs through the real readers and recorder.
    Imu {
        #[arg(long, default_value_t = 120.0, value_parser = crate::cli_values::duration_s)]
        seconds: f64,
        #[arg(long, default_value_t = 512.0, value_parser = crate::cli_values::rate_hz)]
        rate: f64,
    },
    /// Decode throughput, then a real-time soak over a pty.
    Daq {
        #[arg(long, default_value_t = 60.0, value_parser = crate::cli_values::duration_s)]
        seconds: f64,
        #[arg(long, default_value_t = 1000, value_parser = crate::cli_values::daq_rate_hz)]
        rate: u16,
        #[arg(long, default_value_t = 8)]
        analog: u8,
    },
    /// The muscle step (inverse dynamics, geometry, recruitment) on a
    /// virtual-swimmer run.
    Muscles {
        #[arg(long, default_value_t = 10.0, value_parser = crate::cli_values::kicks)]
        kicks: f64,
        #[arg(long, default_value_t = 250.0, value_parser = crate::cli_values::rate_hz)]
        rate: f64,
    },
    /// Seek-and-decode times on a synthetic video.
    Video {
        #[arg(long, default_value_t = 60.0, value_parser = crate::cli_values::duration_s)]
        seconds: f64,
        #[arg(long, default_value_t = 50.0, value_parser = crate::cli_values::fps)]
        fps: f64,
        #[arg(long, default_value_t = 500)]
        seeks: usize,
    },
    /// Kinematics → thrust on a synthetic run of N kicks.
    Solve {
        #[arg(long, default_value_t = 10)]
        kicks: usize,
        #[arg(long, default_value = "t1")]
        technique: Technique,
    },
    /// Marker tracking per rendered 640×480 frame (blur, noise, JPEG).
    Tracking {
        #[arg(long, default_value_t = 100)]
        frames: usize,
    },
    /// Stop → results: records a simulated run, then times each stage that
    /// follows Stop (finishing the run with its LED check, tracking, the
    /// solve, writing results), several times over.
    Feedback {
        #[arg(long, default_value_t = 10.0, value_parser = crate::cli_values::duration_s)]
        seconds: f64,
        /// Record with the camera's motion blur.
        #[arg(long)]
        blur: bool,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Issue 11's acceptance table: seeds × {sharp, blur} × {no drops,
    /// drops}, each recorded (simulated devices, real time) and solved.
    Validity {
        /// Seeds: 1-20, 3, 1,4,7-9.
        #[arg(long, default_value = "1-20")]
        seeds: String,
        #[arg(long, default_value_t = 6.0, value_parser = crate::cli_values::duration_s)]
        duration: f64,
        /// Injected video frame drops: share of frames.
        #[arg(long, default_value_t = 0.15, value_parser = crate::cli_values::share)]
        frame_drop_rate: f64,
        /// Injected video frame drops: longest run.
        #[arg(long, default_value_t = 15)]
        frame_drop_max_run: u32,
        /// Where the runs go (default: a temporary folder).
        #[arg(long)]
        root: Option<PathBuf>,
        /// Also write the rows as JSON.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fuzzes the decoders and file readers with mutated inputs (see
    /// docs/fuzzing.md); exits non-zero on any panic, hang or huge
    /// allocation, saving the input.
    Fuzz {
        /// A target name, or `all`.
        #[arg(long, default_value = "all")]
        target: String,
        /// Inputs per target.
        #[arg(long, default_value_t = 100_000, value_parser = crate::cli_values::fuzz_inputs)]
        inputs: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where panicking (or slow, or over-allocating) inputs are saved.
        #[arg(long, default_value = "fuzz-findings")]
        save: PathBuf,
        /// Run one saved input through the target, panic and all.
        #[arg(long)]
        replay: Option<PathBuf>,
    },
}

/// Runs a command; `Err` carries the plain-words message for the user.
pub fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        None => record::demo(PathBuf::from("poolside-data"), 10.0),
        Some(Command::Demo { root, duration }) => record::demo(root, duration),
        Some(Command::Record(a)) => record(&a).map(|dir| println!("{}", dir.display())),
        Some(Command::Inspect { run_dir }) => inspect(&run_dir),
        Some(Command::Cameras) => {
            let cams = crate::acquisition::camera::list_cameras()?;
            if cams.is_empty() {
                println!("no cameras found (use --simulate for the synthetic camera)");
            }
            for (i, name, desc) in cams {
                println!("{i}: {name} ({desc})");
            }
            Ok(())
        }
        Some(Command::Calibrate(a)) => calibrate::calibrate(&a),
        Some(Command::DesktopEntry { install, uninstall }) => desktop::run(install, uninstall),
        Some(Command::Sim {
            device:
                SimDevice::Daq {
                    technique,
                    seed,
                    link,
                    faults,
                },
        }) => sim_daq(technique, seed, link, &faults),
        Some(Command::Sim {
            device: SimDevice::Shimmer(a),
        }) => crate::demo::run_shimmer_sim(&a),
        Some(Command::Bench {
            which:
                BenchWhich::Soak {
                    minutes,
                    run_every_s,
                    run_s,
                    fps,
                    no_imus,
                    session,
                    warmup_minutes,
                },
        }) => crate::bench_soak::run(&crate::bench_soak::SoakSettings {
            warmup_s: warmup_minutes * 60.0,
            total_s: minutes * 60.0,
            run_every_s,
            run_s,
            fps,
            imus: !no_imus,
            session,
            ..Default::default()
        }),
        Some(Command::Bench {
            which: BenchWhich::Imu { seconds, rate },
        }) => crate::bench::imu(seconds, rate),
        Some(Command::Bench {
            which:
                BenchWhich::Daq {
                    seconds,
                    rate,
                    analog,
                },
        }) => crate::bench::daq(seconds, rate, analog),
        Some(Command::Bench {
            which:
                BenchWhich::Video {
                    seconds,
                    fps,
                    seeks,
                },
        }) => crate::bench::video(seconds, fps, seeks),
        Some(Command::Bench {
            which: BenchWhich::Muscles { kicks, rate },
        }) => crate::bench::muscles(kicks, rate),
        Some(Command::Solve(a)) => crate::cli_solve::run(&a),
        Some(Command::Study(a)) => study::run(&a),
        Some(Command::ExportClip(a)) => export_clip::export_clip(&a),
        Some(Command::Bench {
            which: BenchWhich::Solve { kicks, technique },
        }) => crate::bench::solve(kicks, technique),
        Some(Command::Bench {
            which: BenchWhich::Tracking { frames },
        }) => crate::bench::tracking(frames),
        Some(Command::Bench {
            which:
                BenchWhich::Feedback {
                    seconds,
                    blur,
                    repeats,
                },
        }) => feedback_bench::feedback(seconds, blur, repeats),
        Some(Command::Bench {
            which:
                BenchWhich::Validity {
                    seeds,
                    duration,
                    frame_drop_rate,
                    frame_drop_max_run,
                    root,
                    out,
                },
        }) => crate::bench_validity::run(
            &crate::bench_validity::parse_seeds(&seeds)?,
            duration,
            (frame_drop_rate, frame_drop_max_run),
            root.as_deref(),
            out.as_deref(),
        ),
        Some(Command::Bench {
            which:
                BenchWhich::Fuzz {
                    target,
                    inputs,
                    seed,
                    save,
                    replay,
                },
        }) => crate::bench::fuzz(&target, inputs, seed, &save, replay.as_deref()),
    }
}

impl SimFaults {
    /// The simulated box these options describe.
    pub fn settings(&self, technique: Technique, seed: u64) -> DaqSimSettings {
        DaqSimSettings {
            technique,
            seed,
            corrupt_rate: self.corrupt_rate,
            drop_rate: self.drop_rate,
            disconnect_after_s: self.disconnect_after,
            reconnect_after_s: self.reconnect_after,
            clock_offset_s: self.clock_offset,
            drift_ppm: self.drift_ppm,
            tow_force_n: self.tow_force,
            dynamics: self.dynamics.clone(),
            content_faults: self.content_faults.clone(),
        }
    }
}

impl CameraArgs {
    /// The station's camera these options describe.
    pub fn station(&self) -> CameraConfig {
        CameraConfig {
            enabled: !self.no_camera,
            device_index: self.camera,
            fps: self.fps,
            width_px: self.width,
            height_px: self.height,
            latency_ms: self.latency_ms,
        }
    }

    /// The synthetic camera's own options.
    pub fn synthetic(&self) -> SyntheticCameraSettings {
        SyntheticCameraSettings {
            blur: self.blur,
            noise: self.noise,
            interlace: self.interlace,
            hide_led: self.hide_led,
            frame_drop_rate: self.frame_drop_rate,
            frame_drop_max_run: self.frame_drop_max_run,
        }
    }
}

/// `poolside sim daq`: the box on a pty, its path on the first line, then
/// world commands from stdin until it closes.
fn sim_daq(
    technique: Technique,
    seed: u64,
    link: Option<PathBuf>,
    f: &SimFaults,
) -> Result<(), String> {
    let sim = Demo::spawn_linked(&f.settings(technique, seed), link)?;
    println!("{}", sim.daq_port().display());
    use std::io::Write;
    let _ = std::io::stdout().flush();
    for line in std::io::stdin().lock().lines() {
        let Ok(line) = line else { break };
        if let Err(usage) = sim.world_command(&line) {
            eprintln!("{usage}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The app's rig, `demo` and the soak take these defaults: they are the
    /// command line's, as `poolside record --simulate` records with them.
    #[test]
    fn defaults_are_the_command_lines() {
        let c = CameraArgs::default();
        assert_eq!((c.fps, c.width, c.height, c.noise), (50.0, 640, 480, 2.0));
        assert_eq!(
            (c.camera, c.no_camera, c.blur, c.frame_drop_max_run),
            (None, false, false, 1)
        );
        let f = SimFaults::default();
        assert_eq!(
            (f.clock_offset, f.drift_ppm, f.corrupt_rate),
            (3.7, 40.0, 0.0)
        );
        assert_eq!(f.dynamics, "forward");
        assert!(f.content_faults.is_empty() && f.disconnect_after.is_none());
        // The plain settings the rig, demo and soak build from are these.
        assert_eq!(c.station(), CameraConfig::default());
        assert_eq!(c.synthetic(), SyntheticCameraSettings::default());
        assert_eq!(
            format!("{:?}", f.settings(Technique::T1, 1)),
            format!("{:?}", DaqSimSettings::default())
        );
    }
}
