//! The command line (a contract: other tools call these; see
//! `docs/architecture.md`). Each command prints plain words on error and
//! returns a failing exit code; nothing panics on bad input.

use crate::acquisition::daq::DaqReaderConfig;
use crate::clock::SessionClock;
use crate::recorder::Station;
use crate::run::calibration::{DaqUnits, ForceCalibration};
use crate::run::controller::{CalibrationStep, OpenState, RunController, RunSetup, open_run};
use crate::run::store::{CalibrationRef, DaqTable, RunMeta, SessionDir};
use crate::sim::daq::{DaqSimConfig, DaqSimulator};
use crate::sim::rng::Rng;
use crate::sim::swimmer::{SwimmerParams, Technique};
use crate::text::terminal_safe;
use clap::{Args, Parser, Subcommand};
use std::io::BufRead;
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
    #[arg(long = "content-fault", value_name = "KIND@AT_S=VALUE[xN]", value_parser = crate::sim::daq::ContentFault::parse)]
    pub content_faults: Vec<crate::sim::daq::ContentFault>,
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
    #[arg(long, default_value_t = crate::run::calibration::DEFAULT_MASS_KG, value_parser = crate::cli_values::mass_kg)]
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
    Shimmer(crate::sim::shimmer::ShimmerSimArgs),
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
        None => demo(PathBuf::from("poolside-data"), 10.0),
        Some(Command::Demo { root, duration }) => demo(root, duration),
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
        Some(Command::Calibrate(a)) => calibrate(&a),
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
        }) => crate::sim::shimmer::run_cli(&a),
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
        }) => crate::bench::feedback(seconds, blur, repeats),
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

pub fn sim_config(technique: Technique, seed: u64, f: &SimFaults) -> Result<DaqSimConfig, String> {
    for (name, p) in [
        ("--corrupt-rate", f.corrupt_rate),
        ("--drop-rate", f.drop_rate),
    ] {
        if !(0.0..=1.0).contains(&p) {
            return Err(format!("{name} must be between 0 and 1, got {p}"));
        }
    }
    let dynamics = match f.dynamics.as_str() {
        "prescribed" => crate::sim::swimmer::Dynamics::Prescribed,
        "forward" => crate::sim::swimmer::Dynamics::Forward,
        o => return Err(format!("--dynamics {o}: prescribed or forward")),
    };
    Ok(DaqSimConfig {
        swimmer: SwimmerParams {
            dynamics,
            ..SwimmerParams::preset(technique, seed)
        },
        clock_offset_s: f.clock_offset,
        drift_ppm: f.drift_ppm,
        corrupt_byte_rate: f.corrupt_rate,
        drop_frame_rate: f.drop_rate,
        disconnect_after_s: f.disconnect_after,
        reconnect_after_s: f.reconnect_after,
        content_faults: f.content_faults.clone(),
        ..Default::default()
    })
}

fn demo(root: PathBuf, duration: f64) -> Result<(), String> {
    let day = chrono::Local::now().format("%Y-%m-%d");
    let session = root.join(format!("{day}_demo"));
    eprintln!(
        "poolside demo: a {duration:.0} s simulated trial into {}",
        session.display()
    );
    eprintln!("(headless; `poolside` with no arguments opens the desktop app)");
    let args = RecordArgs {
        simulate: true,
        duration,
        technique: Technique::T1,
        seed: 1,
        session,
        athlete: "DEMO".into(),
        description: "demo run".into(),
        comments: String::new(),
        tow_speed: None,
        daq: None,
        rate: 1000,
        zero_s: 1.0,
        calibration: None,
        led_flashes: 8,
        imus: Vec::new(),
        sim_imus: false,
        continue_without_failed_devices: false,
        camera: CameraArgs::default(),
        faults: SimFaults::default(),
    };
    let dir = record(&args)?;
    inspect(&dir)?;
    println!("{}", dir.display());
    Ok(())
}

/// The units a run starts with: a named file, the session's newest
/// calibration, or nominal gains (flagged).
pub fn choose_calibration(
    session: &SessionDir,
    file: Option<&PathBuf>,
) -> Result<(DaqUnits, CalibrationRef), String> {
    let (cal, source) = match file {
        Some(p) => (
            ForceCalibration::load(p).map_err(|e| e.to_string())?,
            p.display().to_string(),
        ),
        None => match ForceCalibration::latest_in(&session.path) {
            Some((p, c)) => (c, p.display().to_string()),
            None => (
                ForceCalibration::nominal(),
                "nominal (no calibration in this session)".into(),
            ),
        },
    };
    let r = CalibrationRef {
        id: cal.id.clone(),
        source,
        nominal: cal.nominal,
    };
    Ok((
        DaqUnits {
            force: cal,
            ..Default::default()
        },
        r,
    ))
}

pub fn record(a: &RecordArgs) -> Result<PathBuf, String> {
    if !(a.duration > 0.0 && a.duration.is_finite()) {
        return Err(format!("--duration must be positive, got {}", a.duration));
    }
    crate::run::store::validate_athlete_id(&a.athlete).map_err(|e| e.to_string())?;
    let session = SessionDir::open_or_create(&a.session).map_err(|e| e.to_string())?;
    let (units, cal_ref) = choose_calibration(&session, a.calibration.as_ref())?;
    let mut sim = None;
    let port = if a.simulate {
        let mut cfg = sim_config(a.technique, a.seed, &a.faults)?;
        if a.faults.disconnect_after.is_some() {
            // Reconnecting needs a stable path, as udev's by-id links give.
            cfg.link =
                Some(std::env::temp_dir().join(format!("poolside-daq-{}", std::process::id())));
        }
        let s = DaqSimulator::spawn(cfg)
            .map_err(|e| format!("could not start the DAQ simulator: {e}"))?;
        s.world().tow_force_n = a.faults.tow_force;
        let p = s.path().to_path_buf();
        sim = Some(s);
        p
    } else {
        a.daq.clone().ok_or(
            "no DAQ port: give --daq PORT (e.g. /dev/ttyACM0) or --simulate for simulated devices",
        )?
    };
    let clock = SessionClock::start();
    let reader = DaqReaderConfig {
        port,
        rate_hz: a.rate,
        ..Default::default()
    };
    let mut station = Station::start(clock, reader, units).map_err(|e| format!("DAQ: {e}"))?;
    start_camera(&a.camera, a.simulate, a.seed, sim.as_ref(), &mut station)?;
    let mut ctl = RunController::new(station, session, cal_ref);
    if a.zero_s > 0.0 {
        let z = ctl.acquire_zero(a.zero_s).map_err(|e| e.to_string())?;
        eprintln!("zero levels: {:.0} {:.0} {:.0} counts", z[0], z[1], z[2]);
    }
    ctl.arm().map_err(|e| e.to_string())?;
    ctl.trigger().map_err(|e| e.to_string())?;
    let setup = RunSetup {
        athlete_id: a.athlete.clone(),
        description: a.description.clone(),
        comments: a.comments.clone(),
        tow_speed_m_s: a.tow_speed,
        simulated: a.simulate,
        simulation: sim
            .as_ref()
            .and_then(|s| serde_json::to_value(&s.config).ok()),
    };
    let imu_count = a.imus.len() + if a.simulate && a.sim_imus { 4 } else { 0 };
    let figures = ctl.station.stream_figures(a.rate as f64, imu_count);
    let needs = crate::run::disk::RunNeeds::estimate(&figures, a.duration);
    if let Some(w) = crate::run::disk::space_warning(&a.session, &needs) {
        eprintln!("warning: {w}");
    }
    let dir = ctl.start_recording(&setup).map_err(|e| e.to_string())?;
    eprintln!("recording: {}", dir.display());
    // --- IMUs (issue 4): their own readers and files in the run folder.
    let imus = crate::run::imu::start_imus(
        clock,
        &dir,
        &a.imus,
        a.simulate && a.sim_imus,
        &sim.as_ref().map_or_else(
            || SwimmerParams::preset(a.technique, a.seed),
            |s| s.config.swimmer.clone(),
        ),
        a.duration,
    );
    for n in &imus.notes {
        eprintln!("{n}");
    }
    let crate::run::imu::ImuStart {
        recorder: imu_recorder,
        sims: imu_sims,
        failures: imu_failures,
        ..
    } = imus;

    // The automatic LED mode: flashes at random moments, not aligned to
    // anything, so the video check sees edges at every sub-frame phase.
    let mut rng = Rng::new(a.seed ^ 0x1ED);
    let mut flashes = plan_flashes(&mut rng, a.duration, a.led_flashes);
    let start = Instant::now();
    let mut last_report = 0u64;
    let mut led_on = false;
    let mut camera_reported = false;
    // Ctrl-C or a service manager's SIGTERM ends the run as Stop does.
    if let Err(e) = crate::run::signals::install() {
        eprintln!("warning: SIGINT/SIGTERM not caught ({e}): a signal kills the recording");
    }
    let mut stopped_by: Option<(i32, f64)> = None;
    let mut write_failure = None;
    while start.elapsed().as_secs_f64() < a.duration {
        let t = start.elapsed().as_secs_f64();
        if let Some(f) = crate::station::poll_failure(&ctl.station, imu_recorder.as_ref()) {
            let seen_s = ctl.station.clock.now_s();
            eprintln!("{}", crate::run::disk::failure_line(&f, seen_s));
            write_failure = Some(f);
            break;
        }
        if let Some(sig) = crate::run::signals::received() {
            eprintln!(
                "{} at {t:.2} s: stopping the run",
                crate::run::signals::name(sig)
            );
            stopped_by = Some((sig, t));
            break;
        }
        if !camera_reported
            && let Some(e) = ctl
                .station
                .live
                .lock()
                .ok()
                .and_then(|l| l.camera_error.clone())
        {
            eprintln!("camera: {e}; recording the other devices without video");
            camera_reported = true;
        }
        if let Some(&(on_at, off_at)) = flashes.first() {
            if t >= off_at {
                ctl.station.set_led(false);
                led_on = false;
                flashes.remove(0);
            } else if t >= on_at && !led_on {
                ctl.station.set_led(true);
                led_on = true;
            }
        }
        let secs = t as u64;
        if secs > last_report && secs.is_multiple_of(5) {
            last_report = secs;
            if let Ok(l) = ctl.station.live.lock() {
                eprintln!(
                    "  {secs:>3} s  {} samples{}",
                    l.samples_seen,
                    if l.connected {
                        ""
                    } else {
                        "  (DAQ disconnected)"
                    }
                );
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    ctl.station.set_led(false);
    let imu_alarm = imu_recorder.as_ref().map(|r| r.alarm.clone());
    let (stopped, imu_lines) = crate::run::imu::stop_imus(imu_recorder);
    for l in &imu_lines {
        eprintln!("{l}");
    }
    let mut imu_counts = imu_failures;
    imu_counts.extend(stopped);
    if let Some(f) = imu_alarm.and_then(|a| a.get())
        && write_failure.is_none()
    {
        // Refused as the IMUs closed: the run is cut there too.
        eprintln!(
            "{}",
            crate::run::disk::failure_line(&f, ctl.station.clock.now_s())
        );
        ctl.station.report_failure(f.clone());
        write_failure = Some(f);
    }
    drop(imu_sims);
    let dir = ctl.stop().map_err(|e| e.to_string())?;
    ctl.reset().map_err(|e| e.to_string())?;
    if !imu_counts.is_empty() {
        crate::run::imu::note_in_run(&dir, &imu_counts).map_err(|e| e.to_string())?;
    }
    if let Ok(m) = RunMeta::load(&dir) {
        eprintln!(
            "stopped: {} samples, mean velocity {} m/s, distance {} m",
            m.daq.as_ref().map(|d| d.samples).unwrap_or(0),
            fmt_opt(m.summary.mean_velocity_m_s, 3),
            fmt_opt(m.summary.distance_m, 3)
        );
        for w in &m.warnings {
            eprintln!("warning: {}", terminal_safe(w));
        }
    }
    drop(ctl);
    drop(sim);
    // A write that failed at Stop itself is in run.json.
    let write_failure =
        write_failure.or_else(|| RunMeta::load(&dir).ok().and_then(|m| m.write_failure));
    if let Some(f) = write_failure {
        println!("{}", dir.display());
        return Err(format!(
            "the recording was cut by a write error ({}: {}); what was written is saved and the run marked cut: {}",
            f.file,
            f.error,
            dir.display()
        ));
    }
    if let Some((sig, t)) = stopped_by {
        let name = crate::run::signals::name(sig);
        RunMeta::mark_cut(&dir, t, &format!("signal: {name}")).map_err(|e| e.to_string())?;
        println!("{}", dir.display());
        return Err(format!(
            "recording ended by {name} after {t:.2} s; the run is saved and marked cut: {}",
            dir.display()
        ));
    }
    let failed = RunMeta::load(&dir)
        .map(|m| crate::run::imu::failed_devices(&m))
        .unwrap_or_default();
    if !failed.is_empty() {
        for f in &failed {
            eprintln!("device failed: {f}");
        }
        if !a.continue_without_failed_devices {
            println!("{}", dir.display());
            return Err(format!(
                "{} requested device(s) failed ({}); the run is saved with the warning: {} (--continue-without-failed-devices accepts such a run)",
                failed.len(),
                failed.join("; "),
                dir.display()
            ));
        }
    }
    Ok(dir)
}

/// Starts the camera the options ask for: a real one, the synthetic one
/// (with --simulate), or none.
pub fn start_camera(
    c: &CameraArgs,
    simulate: bool,
    seed: u64,
    sim: Option<&DaqSimulator>,
    station: &mut Station,
) -> Result<(), String> {
    use crate::acquisition::camera::{CameraReader, DeviceCameraConfig, SyntheticCameraConfig};
    if c.no_camera {
        return Ok(());
    }
    if !(c.fps > 0.0 && c.fps <= 240.0) {
        return Err(format!("--fps must be between 0 and 240, got {}", c.fps));
    }
    let clock = station.clock;
    let cam = if let Some(index) = c.camera {
        CameraReader::device(
            DeviceCameraConfig {
                index,
                width: c.width,
                height: c.height,
                fps: c.fps.round() as u32,
                latency_s: c.latency_ms.unwrap_or(0.0) * 1e-3,
                ..Default::default()
            },
            clock,
            station.camera_sender(),
        )
    } else if simulate && let Some(sim) = sim {
        let mut cfg = SyntheticCameraConfig {
            fps: c.fps,
            latency_s: c.latency_ms.unwrap_or(37.0) * 1e-3,
            seed,
            ..Default::default()
        };
        cfg.render.width = c.width as usize;
        cfg.render.height = c.height as usize;
        cfg.render.led_px = (c.width as f64 - 40.0, 36.0, 9.0);
        cfg.render.motion_blur = c.blur;
        cfg.render.noise_sd = c.noise;
        cfg.render.interlaced = c.interlace;
        cfg.render.led_visible = !c.hide_led;
        if !(0.0..=0.9).contains(&c.frame_drop_rate) {
            return Err(format!(
                "--frame-drop-rate must be 0 to 0.9, got {}",
                c.frame_drop_rate
            ));
        }
        cfg.drop_rate = c.frame_drop_rate;
        cfg.drop_max_run = c.frame_drop_max_run.max(1);
        CameraReader::synthetic(
            cfg,
            sim.config.swimmer.clone(),
            sim.start_instant(),
            sim.led_line(),
            clock,
            station.camera_sender(),
        )
    } else {
        return Ok(());
    };
    station.attach_camera(cam.map_err(|e| format!("could not start the camera thread: {e}"))?);
    Ok(())
}

/// Random flash windows (on, off) in seconds from the start.
pub fn plan_flashes(rng: &mut Rng, duration_s: f64, n: usize) -> Vec<(f64, f64)> {
    if n == 0 || duration_s < 2.0 {
        return Vec::new();
    }
    let slot = (duration_s - 1.0) / n as f64;
    (0..n)
        .map(|i| {
            let on_s = rng.range(0.15, 0.35).min(0.6 * slot);
            let at = 0.5 + i as f64 * slot + rng.range(0.0, (slot - on_s).max(0.0));
            (at, at + on_s)
        })
        .collect()
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

pub fn inspect(dir: &std::path::Path) -> Result<(), String> {
    // Every line is gathered, then printed with control characters escaped:
    // a description, a device's name or a warning must not drive the
    // terminal (an ESC sequence in a description cleared it).
    let mut out = String::new();
    macro_rules! say {
        ($($t:tt)*) => {{
            use std::fmt::Write as _;
            let _ = writeln!(out, $($t)*);
        }};
    }
    let (meta, state) = open_run(dir).map_err(|e| e.to_string())?;
    say!("run {}  ({})", meta.run_id, dir.display());
    let status = match state {
        OpenState::Complete => "complete".to_string(),
        OpenState::RecoveredNow => {
            "RECOVERED now: the recording was cut short; rebuilt from the stream files".into()
        }
        OpenState::Recovered => "recovered (the recording was cut short)".into(),
        OpenState::Recording => "still recording (another poolside holds it)".into(),
        OpenState::RecoveredReadOnly => {
            "RECOVERED in memory only: the recording was cut short and the folder is read-only; nothing was written".into()
        }
    };
    // Files deleted, emptied or cut after the run was closed.
    let damage = match state {
        // Nothing derived is on disk yet: there is nothing to check against.
        OpenState::Recording | OpenState::RecoveredReadOnly => Vec::new(),
        _ => crate::station::verify::check_run_files(dir, &meta),
    };
    if damage.is_empty() {
        say!("  status        {status}");
    } else {
        say!(
            "  status        {status}, but DAMAGED: {} problems with its files",
            damage.len()
        );
    }
    for d in &damage {
        say!("  DAMAGED       {d}");
    }
    if let Some(c) = &meta.cut {
        say!("  cut           at {:.2} s: {}", c.at_s, c.reason);
    }
    say!("  athlete       {}   {}", meta.athlete_id, meta.description);
    say!(
        "  started       {} (session epoch {})",
        meta.created_wall,
        meta.session_epoch_wall
    );
    say!("  duration      {:.3} s", meta.duration_s);
    say!(
        "  calibration   {}{}  [{}]",
        meta.calibration.id,
        if meta.calibration.nominal {
            " (NOMINAL gains: not calibrated)"
        } else {
            ""
        },
        meta.calibration.source
    );
    if let Some(d) = &meta.daq {
        let r = &d.reader;
        say!("DAQ  {}", d.port);
        if let Some(dev) = &r.device {
            say!(
                "  device        {} serial {} firmware {} protocol v{}",
                dev.board,
                dev.serial,
                dev.firmware,
                dev.protocol
            );
        }
        say!(
            "  samples       {}  over {} s  at {} Hz",
            d.samples,
            fmt_opt(d.first_t_s.zip(d.last_t_s).map(|(a, b)| b - a), 3),
            fmt_opt(d.measured_rate_hz, 2)
        );
        if let Ok(t) = DaqTable::read(&dir.join(crate::run::store::DAQ_FILE), true) {
            let gaps = t
                .seq
                .windows(2)
                .filter(|w| w[1] != w[0].wrapping_add(1))
                .count();
            let max_gap = t.t_s.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
            say!(
                "  gaps          {gaps} in the sequence, longest interval {:.1} ms",
                max_gap * 1e3
            );
        }
        if meta.recovery.is_some() && r.frames == 0 {
            say!(
                "  frames        the reader's counts were lost with the recorder (recovered: the samples above are what daq.csv holds)"
            );
        } else {
            say!(
                "  frames        {} good, {} missing (corrupt or lost), {} lost in outages, {} duplicate",
                r.frames,
                r.missing_frames,
                r.missing_in_outages,
                r.duplicate_frames
            );
        }
        say!(
            "  line errors   {} CRC errors, {} bad headers, {} bytes discarded, {} bad messages",
            r.crc_errors,
            r.bad_headers,
            r.bytes_discarded,
            r.bad_messages
        );
        let p = &d.plausibility;
        say!(
            "  plausibility  {} samples flagged (left out of the signals): {} timestamp jumps ({} glitch samples), {} sequence jumps, {} encoder jumps ({} bridged), {} force counts beyond the ADC; {} clock segments",
            p.flagged_samples,
            p.timestamp_jumps,
            p.timestamp_glitch_samples,
            p.sequence_jumps,
            p.encoder_jumps,
            p.encoder_steps_bridged,
            p.adc_out_of_range,
            p.clock_segments
        );
        for (i, f) in r.clock_fits.iter().enumerate() {
            say!(
                "  clock fit {}   offset {:.6} s at device {:.3} s, drift {:+.2} ppm, residual rms {:.3} ms (max {:.3} ms), {} packets",
                i + 1,
                f.map.offset_s,
                f.map.device_origin_s,
                f.map.drift_ppm,
                f.residual_rms_s * 1e3,
                f.residual_max_s * 1e3,
                f.packets
            );
        }
        match &d.cut {
            Some(c) => say!(
                "  CUT           at {:.3} s: {}{}",
                c.at_s,
                c.reason,
                c.reconnected_at_s
                    .map(|r| format!("; reconnected at {r:.3} s"))
                    .unwrap_or_else(|| "; did not come back".into())
            ),
            None => say!("  cut           none"),
        }
    }
    match &meta.video {
        Some(v) => {
            say!("video    {} ({}; {})", v.file, v.source, v.format);
            say!(
                "  frames        {} at {}×{}, nominal {:.2} fps, measured {} fps, {} dropped{}",
                v.frames,
                v.width,
                v.height,
                v.fps_nominal,
                fmt_opt(v.fps_measured, 3),
                v.dropped,
                if v.repaired {
                    ", index rebuilt (file was cut short)"
                } else {
                    ""
                }
            );
            if let Some(f) = &v.failed {
                say!("  FAILED        {f}");
            }
        }
        None => say!("video    none"),
    }
    say!(
        "signals  mean velocity {} ± {} m/s, distance {} m, mean force {} N, {} LED edges",
        fmt_opt(meta.summary.mean_velocity_m_s, 3),
        fmt_opt(meta.summary.sd_velocity_m_s, 3),
        fmt_opt(meta.summary.distance_m, 3),
        fmt_opt(meta.summary.mean_force_n, 1),
        meta.summary.led_edges
    );
    say!(
        "sync     {}",
        if meta.sync.verified {
            format!(
                "LED offset {} ± {} ms from {} edges",
                fmt_opt(meta.sync.offset_mean_ms, 2),
                fmt_opt(meta.sync.offset_sd_ms, 2),
                meta.sync.edges_used
            )
        } else {
            meta.sync.reason.clone()
        }
    );
    if let Some(r) = &meta.recovery {
        say!(
            "recovery {} samples up to {} s{}",
            r.samples,
            fmt_opt(r.last_t_s, 3),
            if r.dropped_partial_line {
                " (a half-written last line was dropped)"
            } else {
                ""
            }
        );
        if !r.damaged_lines.is_empty() {
            say!(
                "  damaged       {} lines of daq.csv ({} bytes) skipped; first {}",
                r.damaged_lines.count,
                r.damaged_lines.bytes,
                r.damaged_lines.first.join("; ")
            );
        }
        if let Some(v) = &meta.video {
            say!(
                "  video         {} whole frames in {}, {} rows in {}{}{}",
                v.frames_in_file,
                v.file,
                v.frames_listed,
                v.frames_file,
                if v.index_written {
                    format!(
                        "; index written into the file, {} bytes of a half-written frame removed",
                        v.cut_bytes
                    )
                } else {
                    String::new()
                },
                if v.list_damaged.is_empty() {
                    String::new()
                } else {
                    format!("; {} damaged rows skipped", v.list_damaged.count)
                }
            );
        }
        if let Some(i) = &r.imu {
            say!("  IMUs          {i}");
        }
    }
    for w in &meta.warnings {
        say!("warning  {w}");
    }
    for line in crate::run::imu::inspect_lines(dir) {
        say!("{line}");
    }
    print!("{}", terminal_safe(&out));
    if damage.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "the run's files are damaged ({} problems, listed above)",
            damage.len()
        ))
    }
}

fn calibrate(a: &CalibrateArgs) -> Result<(), String> {
    let session = SessionDir::open_or_create(&a.session).map_err(|e| e.to_string())?;
    let mut sim = None;
    let port = if a.simulate {
        let cfg = DaqSimConfig {
            swimmer: SwimmerParams::preset(Technique::T1, a.seed),
            ..Default::default()
        };
        let s = DaqSimulator::spawn(cfg)
            .map_err(|e| format!("could not start the DAQ simulator: {e}"))?;
        let p = s.path().to_path_buf();
        sim = Some(s);
        p
    } else {
        a.daq
            .clone()
            .ok_or("no DAQ port: give --daq PORT or --simulate")?
    };
    let clock = SessionClock::start();
    let reader = DaqReaderConfig {
        port,
        ..Default::default()
    };
    let station =
        Station::start(clock, reader, DaqUnits::default()).map_err(|e| format!("DAQ: {e}"))?;
    let mut ctl = RunController::new(
        station,
        session,
        CalibrationRef {
            id: "nominal".into(),
            source: "nominal".into(),
            nominal: true,
        },
    );
    let verify_hung = a.verify_true_mass.unwrap_or(a.mass);
    let stdin = std::io::stdin();
    let mut operator = |step: CalibrationStep| -> Result<(), String> {
        eprintln!("{}", step.instruction(a.mass));
        if let Some(s) = &sim {
            let mut w = s.world();
            *w = Default::default();
            match step {
                CalibrationStep::Unload => {}
                CalibrationStep::HangOnBlock(k) => w.hung_kg[k] = a.mass,
                CalibrationStep::HangOnRig => w.rig_kg = verify_hung,
            }
            drop(w);
            // Let the load settle into the stream.
            std::thread::sleep(Duration::from_millis(100));
        } else {
            eprintln!("  press Enter when done");
            let mut line = String::new();
            stdin
                .lock()
                .read_line(&mut line)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    };
    let out = ctl
        .calibrate(a.mass, a.record_s, &mut operator)
        .map_err(|e| e.to_string())?;
    for (k, b) in out.calibration.blocks.iter().enumerate() {
        println!(
            "block {}: gain {:.3} counts/N, offset {:.1} counts, noise {:.1} counts ({} samples)",
            k + 1,
            b.gain_counts_per_n,
            b.offset_counts,
            b.noise_counts,
            b.samples
        );
    }
    println!("{}", out.verification.message());
    match out.saved_to {
        Some(p) => {
            println!("{}", p.display());
            Ok(())
        }
        None => Err("calibration rejected: not saved; repeat the procedure".into()),
    }
}

fn sim_daq(
    technique: Technique,
    seed: u64,
    link: Option<PathBuf>,
    f: &SimFaults,
) -> Result<(), String> {
    let mut cfg = sim_config(technique, seed, f)?;
    cfg.link = link;
    let sim =
        DaqSimulator::spawn(cfg).map_err(|e| format!("could not start the DAQ simulator: {e}"))?;
    sim.world().tow_force_n = f.tow_force;
    println!("{}", sim.path().display());
    use std::io::Write;
    let _ = std::io::stdout().flush();
    // World commands until stdin closes.
    for line in std::io::stdin().lock().lines() {
        let Ok(line) = line else { break };
        let words: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| words.get(i).and_then(|w| w.parse::<f64>().ok());
        let mut w = sim.world();
        match words.as_slice() {
            ["hang", _, _] => match (num(1), num(2)) {
                (Some(b), Some(kg)) if (1.0..=3.0).contains(&b) => w.hung_kg[b as usize - 1] = kg,
                _ => eprintln!("usage: hang BLOCK(1-3) KG"),
            },
            ["rig", _] => w.rig_kg = num(1).unwrap_or(0.0),
            ["tow", _] => w.tow_force_n = num(1).unwrap_or(0.0),
            ["clear"] => *w = Default::default(),
            [] => {}
            _ => eprintln!("commands: hang BLOCK KG | rig KG | tow N | clear"),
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
    }
}
