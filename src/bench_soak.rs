//! `poolside bench soak`: the station as an operator leaves it running for a
//! session — DAQ box at 1 kHz, camera at 50 fps and four Shimmer3s, all
//! simulated over ptys and read by the real readers — with a run every
//! minute, reporting memory, file handles and threads after each run. A leak
//! shows as growth from the first runs (after warm-up) to the last.

use crate::demo::{DaqSimSettings, Demo, SyntheticCameraSettings};
use crate::run::store::RunMeta;
use crate::station::config::{CameraConfig, StationConfig, build};
use crate::station::controller::RunSetup;
use crate::station::imu::start_imus;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What the soak does: flat, units in the names.
#[derive(Debug, Clone)]
pub struct SoakSettings {
    /// Total wall time, seconds.
    pub total_s: f64,
    /// One run starts every this many seconds.
    pub run_every_s: f64,
    /// Each run records this long (the rest of the period is the operator's
    /// reset and the next arm).
    pub run_s: f64,
    /// Run folders kept on disk (older ones are removed so that a 4-hour
    /// soak does not fill the disk; the figures come from run.json first).
    pub keep_runs: usize,
    /// Where the session goes (default: a temporary folder, removed after).
    pub session: Option<PathBuf>,
    pub fps: f64,
    pub imus: bool,
    /// Growth is measured from the runs of the five minutes after this,
    /// seconds: by then every bounded store is full by design (the last
    /// four runs' video figures kept for a fast solve, the simulated
    /// swimmer's root path for the IMUs' replay), so what grows after is a
    /// leak. Every run's figures are printed regardless.
    pub warmup_s: f64,
}

impl Default for SoakSettings {
    fn default() -> Self {
        Self {
            total_s: 4.0 * 3600.0,
            run_every_s: 60.0,
            run_s: 50.0,
            keep_runs: 3,
            session: None,
            fps: 50.0,
            imus: true,
            warmup_s: 600.0,
        }
    }
}

/// The process's resources at one moment (Linux /proc).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Resources {
    pub rss_mib: f64,
    pub open_fds: usize,
    pub threads: usize,
}

impl Resources {
    pub fn now() -> Self {
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        };
        Self {
            rss_mib: field("VmRSS:").unwrap_or(f64::NAN) / 1024.0,
            open_fds: std::fs::read_dir("/proc/self/fd").map_or(0, |d| d.count()),
            threads: field("Threads:").unwrap_or(0.0) as usize,
        }
    }
}

/// One run of the soak, as its run.json and the process saw it.
#[derive(Debug, Clone)]
pub struct SoakRun {
    pub number: usize,
    pub at_s: f64,
    pub daq_samples: u64,
    pub daq_missing: u64,
    pub video_frames: u64,
    pub video_dropped: u64,
    pub imu_packets: u64,
    pub imu_lost: u64,
    pub warnings: usize,
    pub after: Resources,
}

/// The runs growth is measured from: those ending in the five minutes
/// after the warm-up (before the last run); none if the soak is too short.
pub fn baseline_runs(runs: &[SoakRun], warmup_s: f64) -> &[SoakRun] {
    let last = runs.len().saturating_sub(1);
    let from = runs[..last].iter().position(|r| r.at_s >= warmup_s);
    let to = runs[..last]
        .iter()
        .position(|r| r.at_s >= warmup_s + 300.0)
        .unwrap_or(last);
    match from {
        Some(a) if a < to => &runs[a..to],
        _ => &[],
    }
}

/// Growth of a resource from the mean over `base` to the last run.
pub fn growth_percent(
    base: &[SoakRun],
    runs: &[SoakRun],
    f: impl Fn(&Resources) -> f64,
) -> Option<f64> {
    let last = f(&runs.last()?.after);
    if base.is_empty() {
        return None;
    }
    let b = base.iter().map(|r| f(&r.after)).sum::<f64>() / base.len() as f64;
    (b > 0.0).then(|| 100.0 * (last - b) / b)
}

pub fn run(s: &SoakSettings) -> Result<(), String> {
    if !(s.run_s > 1.0 && s.run_s < s.run_every_s) {
        return Err(format!(
            "--run-s must be above 1 s and below --run-every-s ({} s), got {}",
            s.run_every_s, s.run_s
        ));
    }
    let temp;
    let session_path = match &s.session {
        Some(p) => p.clone(),
        None => {
            temp = std::env::temp_dir().join(format!(
                "poolside-soak-{}/2026-01-01_soak",
                std::process::id()
            ));
            temp.clone()
        }
    };
    let mut demo = Demo::spawn(&DaqSimSettings::default())?;
    let cfg = StationConfig {
        session: session_path.clone(),
        calibration_file: None,
        daq_port: demo.daq_port().to_path_buf(),
        daq_rate_hz: 1000,
        camera: CameraConfig {
            fps: s.fps,
            ..Default::default()
        },
    };
    let mut ctl = build(&cfg, Some(demo.camera(&SyntheticCameraSettings::default())))?.controller;
    let clock = ctl.station.clock;
    println!(
        "soak: {:.0} min, a {:.0} s run every {:.0} s: DAQ 1 kHz, camera {:.0} fps 640×480, {} IMUs; session {}",
        s.total_s / 60.0,
        s.run_s,
        s.run_every_s,
        s.fps,
        if s.imus { 4 } else { 0 },
        session_path.display()
    );
    let start = Instant::now();
    let before = Resources::now();
    println!(
        "soak: at start RSS {:.1} MiB, {} open files, {} threads",
        before.rss_mib, before.open_fds, before.threads
    );
    let mut runs: Vec<SoakRun> = Vec::new();
    let mut kept: Vec<PathBuf> = Vec::new();
    let mut k = 0usize;
    while start.elapsed().as_secs_f64() + s.run_s < s.total_s {
        let period_start = start.elapsed().as_secs_f64();
        k += 1;
        ctl.arm().map_err(|e| e.to_string())?;
        ctl.trigger().map_err(|e| e.to_string())?;
        let setup = RunSetup {
            athlete_id: "SOAK".into(),
            description: format!("soak run {k}"),
            simulated: true,
            ..Default::default()
        };
        let dir = ctl.start_recording(&setup).map_err(|e| e.to_string())?;
        let imu = if s.imus {
            let sensors = demo.start_imus(s.run_s);
            let started = start_imus(clock, &dir, &[], Some(sensors));
            for n in &started.notes {
                eprintln!("{n}");
            }
            started.recorder
        } else {
            None
        };
        // LED flashes as in a real run, so the LED check runs every time.
        let t0 = Instant::now();
        let mut led = false;
        while t0.elapsed().as_secs_f64() < s.run_s {
            let on = (t0.elapsed().as_secs_f64() % 5.0) < 0.3;
            if on != led {
                ctl.station.set_led(on);
                led = on;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        ctl.station.set_led(false);
        let imu_summary = imu.map(|r| r.stop());
        demo.stop_imus();
        let dir = ctl.stop().map_err(|e| e.to_string())?;
        for w in ctl.take_warnings() {
            eprintln!("warning: {w}");
        }
        ctl.reset().map_err(|e| e.to_string())?;
        let meta = RunMeta::load(&dir).map_err(|e| e.to_string())?;
        let (imu_packets, imu_lost) = match &imu_summary {
            Some(Ok(x)) => x.sensors.iter().fold((0, 0), |(p, l), x| {
                (p + x.reader.packets, l + x.reader.lost_packets)
            }),
            _ => (0, 0),
        };
        let r = SoakRun {
            number: k,
            at_s: start.elapsed().as_secs_f64(),
            daq_samples: meta.daq.as_ref().map_or(0, |d| d.samples),
            daq_missing: meta.daq.as_ref().map_or(0, |d| d.reader.missing_frames),
            video_frames: meta.video.as_ref().map_or(0, |v| v.frames),
            video_dropped: meta.video.as_ref().map_or(0, |v| v.dropped),
            imu_packets,
            imu_lost,
            warnings: meta.warnings.len() + usize::from(matches!(imu_summary, Some(Err(_)))),
            after: Resources::now(),
        };
        println!(
            "run {:>3} at {:>6.0} s: DAQ {} samples ({} missing), video {} frames ({} dropped), IMU {} packets ({} lost), {} warnings; RSS {:.1} MiB, {} files, {} threads",
            r.number,
            r.at_s,
            r.daq_samples,
            r.daq_missing,
            r.video_frames,
            r.video_dropped,
            r.imu_packets,
            r.imu_lost,
            r.warnings,
            r.after.rss_mib,
            r.after.open_fds,
            r.after.threads
        );
        runs.push(r);
        kept.push(dir);
        while kept.len() > s.keep_runs {
            remove_run(&kept.remove(0));
        }
        let next = period_start + s.run_every_s;
        let now = start.elapsed().as_secs_f64();
        if next > now && next < s.total_s {
            std::thread::sleep(Duration::from_secs_f64(next - now));
        }
    }
    drop(ctl);
    drop(demo);
    let base = baseline_runs(&runs, s.warmup_s);
    let rss = growth_percent(base, &runs, |r| r.rss_mib);
    let fds = growth_percent(base, &runs, |r| r.open_fds as f64);
    let threads = growth_percent(base, &runs, |r| r.threads as f64);
    let pct = |g: Option<f64>| {
        g.map_or_else(
            || "– (no runs after the warm-up)".into(),
            |g| format!("{g:+.1} %"),
        )
    };
    println!(
        "soak: {} runs over {:.1} min; growth from the {} runs after the {:.0} min warm-up (RSS {:.1} MiB) to the last: RSS {}, open files {}, threads {}; peak RSS {:.1} MiB",
        runs.len(),
        start.elapsed().as_secs_f64() / 60.0,
        base.len(),
        s.warmup_s / 60.0,
        base.iter().map(|r| r.after.rss_mib).sum::<f64>() / base.len().max(1) as f64,
        pct(rss),
        pct(fds),
        pct(threads),
        crate::bench::max_rss_mib()
    );
    if base.is_empty() {
        println!("soak: too short to judge: run it past the warm-up plus 5 minutes");
        return Ok(());
    }
    let worst = [rss, fds, threads]
        .into_iter()
        .flatten()
        .fold(0.0f64, f64::max);
    println!(
        "soak: {}",
        if worst < 10.0 {
            "PASS (every growth below 10 %)".to_string()
        } else {
            format!("FAIL: growth of {worst:.1} % (limit 10 %)")
        }
    );
    if s.session.is_none()
        && let Some(root) = session_path.parent()
    {
        let _ = std::fs::remove_dir_all(root);
    }
    if worst >= 10.0 {
        return Err("resource growth above 10 %".into());
    }
    Ok(())
}

fn remove_run(dir: &Path) {
    // Only folders this soak made: a run.json of an athlete called SOAK.
    if RunMeta::load(dir).is_ok_and(|m| m.athlete_id == "SOAK") {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_at(at_s: f64, rss_mib: f64) -> SoakRun {
        SoakRun {
            number: 0,
            at_s,
            daq_samples: 0,
            daq_missing: 0,
            video_frames: 0,
            video_dropped: 0,
            imu_packets: 0,
            imu_lost: 0,
            warnings: 0,
            after: Resources {
                rss_mib,
                open_fds: 9,
                threads: 5,
            },
        }
    }

    /// The baseline is the runs of the 5 minutes after the warm-up, never
    /// the last run; growth is measured from their mean to the last.
    #[test]
    fn growth_is_judged_from_the_runs_after_the_warm_up() {
        let runs: Vec<SoakRun> = (1..=20)
            .map(|k| run_at(60.0 * k as f64, if k < 5 { 10.0 * k as f64 } else { 100.0 }))
            .chain([run_at(1260.0, 115.0)])
            .collect();
        let base = baseline_runs(&runs, 300.0);
        assert_eq!(
            base.iter().map(|r| r.at_s).collect::<Vec<_>>(),
            [300.0, 360.0, 420.0, 480.0, 540.0]
        );
        let g = growth_percent(base, &runs, |r| r.rss_mib).unwrap();
        assert!((g - 15.0).abs() < 1e-9, "{g}");
        assert_eq!(
            growth_percent(base, &runs, |r| r.open_fds as f64),
            Some(0.0)
        );
        // Too short: no baseline, no verdict.
        assert!(baseline_runs(&runs[..4], 300.0).is_empty());
        assert_eq!(growth_percent(&[], &runs, |r| r.rss_mib), None);
    }
}
