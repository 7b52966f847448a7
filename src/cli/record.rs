//! `poolside record` and `poolside demo`: one run headless, on real or
//! simulated devices, through the same station as the app's.

use super::{CameraArgs, RecordArgs, SimFaults, inspect};
use crate::demo::{Demo, Technique};
use crate::rng::Rng;
use crate::run::store::RunMeta;
use crate::station::config::{StationConfig, build};
use crate::station::controller::RunSetup;
use crate::station::imu::{ImuStart, start_imus, stop_with_failure};
use crate::text::terminal_safe;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub(super) fn demo(root: PathBuf, duration: f64) -> Result<(), String> {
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

pub fn record(a: &RecordArgs) -> Result<PathBuf, String> {
    if !(a.duration > 0.0 && a.duration.is_finite()) {
        return Err(format!("--duration must be positive, got {}", a.duration));
    }
    crate::run::store::validate_athlete_id(&a.athlete).map_err(|e| e.to_string())?;
    let mut demo = if a.simulate {
        Some(Demo::spawn(&a.faults.settings(a.technique, a.seed))?)
    } else {
        None
    };
    let daq_port = match &demo {
        Some(d) => d.daq_port().to_path_buf(),
        None => a.daq.clone().ok_or(
            "no DAQ port: give --daq PORT (e.g. /dev/ttyACM0) or --simulate for simulated devices",
        )?,
    };
    let cfg = StationConfig {
        session: a.session.clone(),
        calibration_file: a.calibration.clone(),
        daq_port,
        daq_rate_hz: a.rate,
        camera: a.camera.station(),
    };
    let synthetic = a.camera.synthetic();
    let mut ctl = build(&cfg, demo.as_ref().map(|d| d.camera(&synthetic)))?.controller;
    let clock = ctl.station.clock;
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
        simulation: demo.as_ref().and_then(Demo::simulation),
    };
    let imu_count = a.imus.len()
        + if a.simulate && a.sim_imus {
            Demo::IMUS
        } else {
            0
        };
    let figures = ctl.station.stream_figures(a.rate as f64, imu_count);
    let needs = crate::run::disk::RunNeeds::estimate(&figures, a.duration);
    if let Some(w) = crate::run::disk::space_warning(&a.session, &needs) {
        eprintln!("warning: {w}");
    }
    let dir = ctl.start_recording(&setup).map_err(|e| e.to_string())?;
    eprintln!("recording: {}", dir.display());
    // --- IMUs (issue 4): their own readers and files in the run folder.
    let simulated_imus = match &mut demo {
        Some(d) if a.sim_imus => Some(d.start_imus(a.duration)),
        _ => None,
    };
    let imus = start_imus(clock, &dir, &a.imus, simulated_imus);
    for n in &imus.notes {
        eprintln!("{n}");
    }
    let ImuStart {
        recorder: imu_recorder,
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
    let (stopped, imu_lines, imu_failure) = stop_with_failure(imu_recorder);
    for l in &imu_lines {
        eprintln!("{l}");
    }
    let mut imu_counts = imu_failures;
    imu_counts.extend(stopped);
    if let Some(f) = imu_failure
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
    if let Some(d) = &mut demo {
        d.stop_imus();
    }
    let dir = ctl.stop().map_err(|e| e.to_string())?;
    for w in ctl.take_warnings() {
        eprintln!("warning: {w}");
    }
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
    drop(demo);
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
