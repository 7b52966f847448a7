//! Disk full and I/O errors while recording (issue 13, point 1): the
//! failed write is reported at once (the recorder's alarm, the command
//! line's line, the app's banner), everything written before stays
//! readable, the run is saved as cut with the reason, and nothing is left
//! behind (no empty run folder, no temp or reserve file).
//!
//! Two disks: a fault-injecting one (`FaultyDisk`, behind the recorder's
//! own file seam) that always runs, and a real 4 MiB tmpfs for the
//! command line and the app, mounted by the test (we run as root); where
//! mounting is not permitted those tests say so loudly and skip.

mod common;
#[path = "common/ui.rs"]
mod ui_helpers;

use poolside::acquisition::daq::DaqReaderConfig;
use poolside::acquisition::units::DaqUnits;
use poolside::clock::SessionClock;
use poolside::run::disk::{FaultyDisk, IMU_RESERVE_FILE, RESERVE_FILE};
use poolside::run::state::RunState;
use poolside::run::store::{CalibrationRef, DaqTable, RunMeta, RunStatus, SessionDir, Signals};
use poolside::sim::daq::{DaqSimConfig, DaqSimulator};
use poolside::station::controller::{RunController, RunSetup};
use poolside::station::finish::{OpenState, open_run};
use poolside::station::recorder::Station;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A tmpfs of `size` mounted on a scratch folder, unmounted on drop.
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    fn mount(name: &str, size: &str) -> Option<Self> {
        let dir = common::scratch(name);
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Self { dir }),
            other => {
                let why = match other {
                    Ok(o) => String::from_utf8_lossy(&o.stderr).trim().to_string(),
                    Err(e) => e.to_string(),
                };
                eprintln!(
                    "\n*** SKIPPED {name}: cannot mount a {size} tmpfs at {} ({why}); only the fault-injecting tests cover the disk-full behaviour on this machine ***\n",
                    dir.display()
                );
                let _ = std::fs::remove_dir_all(&dir);
                None
            }
        }
    }

    fn resize(&self, size: &str) {
        let ok = Command::new("mount")
            .args(["-o", &format!("remount,size={size}")])
            .arg(&self.dir)
            .status()
            .unwrap()
            .success();
        assert!(ok, "remount {}", self.dir.display());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Every file under `dir`, recursively.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files_under(&p));
        }
        out.push(p);
    }
    out
}

/// No temp file, no reserve file, and every run folder holds a run.json
/// and recorded rows.
fn assert_nothing_left_behind(root: &Path, session: &Path) {
    let stray: Vec<PathBuf> = files_under(root)
        .into_iter()
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().into_owned();
            n.contains(".tmp-") || n == RESERVE_FILE || n == IMU_RESERVE_FILE
        })
        .collect();
    assert!(stray.is_empty(), "left behind: {stray:?}");
    for e in std::fs::read_dir(session).into_iter().flatten().flatten() {
        if e.path().is_dir() {
            assert!(
                e.path().join("run.json").exists() && poolside::run::disk::holds_data(&e.path()),
                "a run folder without data: {}",
                e.path().display()
            );
        }
    }
}

fn run_folders(session: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(session)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect()
}

/// The fault-injecting disk behind the recorder's real file seam takes
/// 300 kB, then answers ENOSPC: the alarm is raised within 100 ms of the
/// refused write, nothing more is written, Stop saves the run as cut with
/// the reason, and `daq.csv` reads back strictly (every row whole, as many
/// as run.json says were kept). The next run, on the still-full disk,
/// fails at its start and leaves no folder.
#[test]
fn a_disk_that_fills_cuts_the_run_at_once_and_keeps_every_whole_row() {
    let root = common::scratch("disk-faulty");
    let sim = DaqSimulator::spawn(DaqSimConfig::default()).unwrap();
    let mut station = Station::start(
        SessionClock::start(),
        DaqReaderConfig {
            port: sim.path().to_path_buf(),
            ..Default::default()
        },
        DaqUnits::default(),
    )
    .unwrap();
    let disk = FaultyDisk::new(300_000);
    station.set_opener(disk.opener());
    let session = SessionDir::open_or_create(&root.join("2026-01-01_faulty")).unwrap();
    let mut ctl = RunController::new(station, session.clone(), CalibrationRef::default());
    let setup = RunSetup {
        athlete_id: "A1".into(),
        ..Default::default()
    };
    ctl.arm().unwrap();
    ctl.trigger().unwrap();
    let dir = ctl.start_recording(&setup).unwrap();
    let t0 = Instant::now();
    let (f, seen) = loop {
        if let Some(f) = ctl.station.write_failure() {
            break (f, Instant::now());
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no alarm");
        std::thread::sleep(Duration::from_millis(1));
    };
    let refused = disk.refused_at().expect("the disk refused a write");
    let delay = seen.duration_since(refused);
    println!(
        "refused after {:.2} s; alarm seen {:.1} ms after the refused write (event: failed {:.4} s, reported {:.4} s); {}",
        t0.elapsed().as_secs_f64(),
        delay.as_secs_f64() * 1e3,
        f.at_s,
        f.reported_s,
        f.kept_text()
    );
    assert!(delay < Duration::from_millis(100), "{delay:?}");
    assert!(f.reported_s - f.at_s < 0.1, "{f:?}");
    assert_eq!(f.file, "daq.csv");
    assert!(f.no_space);
    assert!(
        f.error.starts_with("no space left on device"),
        "{}",
        f.error
    );
    // Nothing more goes to the disk once the run is cut.
    let daq = dir.join("daq.csv");
    let len = std::fs::metadata(&daq).unwrap().len();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(std::fs::metadata(&daq).unwrap().len(), len);

    assert_eq!(ctl.stop().unwrap(), dir);
    let meta = RunMeta::load(&dir).unwrap();
    assert_eq!(meta.status, RunStatus::Complete);
    let cut = meta.cut.clone().expect("cut");
    assert_eq!(
        cut.reason,
        "write error: daq.csv: no space left on device (os error 28)"
    );
    assert!(
        cut.at_s > 0.5 && cut.at_s < meta.duration_s + 0.01,
        "{cut:?}"
    );
    let wf = meta
        .write_failure
        .clone()
        .expect("write_failure in run.json");
    let table = DaqTable::read(&daq, false).expect("every row whole");
    assert!(table.len() > 500, "{} rows", table.len());
    assert_eq!(wf.rows_kept, table.len() as u64);
    assert!(std::fs::read(&daq).unwrap().ends_with(b"\n"));
    assert_eq!(meta.daq.as_ref().unwrap().samples, table.len() as u64);
    assert_eq!(
        Signals::read(&dir.join("signals.csv")).unwrap().t_s.len(),
        table.len()
    );
    assert!(
        meta.warnings
            .iter()
            .any(|w| w.contains("no space left on device") && w.contains("kept")),
        "{:?}",
        meta.warnings
    );
    let (m, state) = open_run(&dir).unwrap();
    assert_eq!(state, OpenState::Complete);
    assert_eq!(m.cut, Some(cut));

    // The disk is still full: the next run fails at its start, in words,
    // and leaves no folder behind.
    ctl.reset().unwrap();
    ctl.arm().unwrap();
    ctl.trigger().unwrap();
    let e = ctl.start_recording(&setup).unwrap_err().to_string();
    println!("second run: {e}");
    assert!(e.contains("no space left on device") || e.contains("No space left on device"));
    assert!(e.contains(".csv"), "{e}");
    assert_eq!(run_folders(&session.path), vec![dir.clone()]);
    assert_nothing_left_behind(&root, &session.path);
    drop(ctl);
    drop(sim);
    let _ = std::fs::remove_dir_all(&root);
}

/// A real 4 MiB filesystem fills during `poolside record --simulate` with
/// the camera and four IMUs: the warning before the run, the line naming
/// the file and "no space left on device" within 100 ms of the failed
/// write (the times it prints), a non-zero exit long before the 20 s, the
/// run saved as cut and readable by `inspect` and, once there is room
/// again, by `solve`.
#[test]
fn a_full_filesystem_cuts_a_command_line_recording() {
    let Some(fs) = Tmpfs::mount("disk-cli", "4m") else {
        return;
    };
    let session = fs.dir.join("2026-01-01_disk");
    let t0 = Instant::now();
    let out = Command::new(common::bin())
        .args(["record", "--simulate", "--sim-imus", "--athlete", "A1"])
        .args(["--duration", "20", "--zero-s", "0.5", "--session"])
        .arg(&session)
        .output()
        .unwrap();
    let took = t0.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    println!("{stderr}");
    println!(
        "record --duration 20 on 4 MiB: exit {:?} after {:.1} s",
        out.status.code(),
        took.as_secs_f64()
    );
    assert!(!out.status.success(), "exit {:?}", out.status);
    assert!(took < Duration::from_secs(15), "took {took:?}");
    let warn = stderr
        .lines()
        .position(|l| l.starts_with("warning: only") && l.contains("free"))
        .expect("the free-space warning");
    let rec = stderr
        .lines()
        .position(|l| l.starts_with("recording: "))
        .unwrap();
    assert!(warn < rec, "the warning comes before the run");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("WRITE FAILED"))
        .expect("the write-failure line");
    assert!(line.contains("no space left on device"), "{line}");
    let dir = PathBuf::from(stdout.lines().last().unwrap().trim());
    assert!(line.contains(&dir.display().to_string()), "{line}");
    let num = |after: &str| -> f64 {
        let rest = &line[line.find(after).unwrap() + after.len()..];
        rest.split(" s").next().unwrap().trim().parse().unwrap()
    };
    let (at_s, seen_s) = (num("WRITE FAILED at"), num("seen"));
    println!(
        "failed write at {at_s:.3} s, line printed at {seen_s:.3} s: {:.1} ms",
        (seen_s - at_s) * 1e3
    );
    assert!(seen_s - at_s < 0.1 && seen_s >= at_s, "{line}");

    let meta = RunMeta::load(&dir).unwrap();
    assert_eq!(meta.status, RunStatus::Complete);
    let cut = meta.cut.clone().expect("cut");
    assert!(
        cut.reason.starts_with("write error: ")
            && cut
                .reason
                .ends_with("no space left on device (os error 28)"),
        "{cut:?}"
    );
    let wf = meta.write_failure.clone().unwrap();
    assert!(line.contains(&wf.file));
    println!(
        "run cut at {:.2} s: {}; {} DAQ samples",
        cut.at_s,
        wf.kept_text(),
        meta.daq.as_ref().unwrap().samples
    );
    let table = DaqTable::read(&dir.join("daq.csv"), false).expect("daq.csv whole");
    assert!(table.len() > 200, "{} samples", table.len());
    assert_eq!(meta.daq.as_ref().unwrap().samples, table.len() as u64);
    assert!(meta.video.as_ref().is_some_and(|v| v.frames > 10));
    assert_nothing_left_behind(&fs.dir, &session);

    let inspect = common::poolside(&["inspect", dir.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&inspect.stdout).into_owned();
    assert!(inspect.status.success(), "{text}");
    assert!(
        text.contains("cut") && text.contains("no space left on device"),
        "{text}"
    );
    // Room again (the operator freed space): the run solves.
    fs.resize("64m");
    let solve = common::poolside(&["solve", dir.to_str().unwrap()]);
    assert!(
        solve.status.success(),
        "{}",
        String::from_utf8_lossy(&solve.stderr)
    );
    assert!(dir.join("results.json").exists());
}

/// A disk already full when the run starts: a clear error naming the
/// file, a non-zero exit, and no run folder or temp file left.
#[test]
fn a_full_filesystem_before_the_run_leaves_nothing_behind() {
    let Some(fs) = Tmpfs::mount("disk-full-start", "2m") else {
        return;
    };
    let session = fs.dir.join("2026-01-01_full");
    std::fs::create_dir_all(&session).unwrap();
    // Fill it.
    let _ = Command::new("dd")
        .args(["if=/dev/zero", "bs=64k"])
        .arg(format!("of={}", fs.dir.join("filler").display()))
        .output();
    assert_eq!(poolside::run::disk::free_bytes(&fs.dir).unwrap(), 0);
    let out = Command::new(common::bin())
        .args(["record", "--simulate", "--athlete", "A1"])
        .args(["--duration", "5", "--zero-s", "0.3", "--session"])
        .arg(&session)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    println!("{stderr}");
    assert!(!out.status.success());
    assert!(stderr.contains("warning: only 0.0 MiB free"), "{stderr}");
    let last = stderr.lines().last().unwrap().to_lowercase();
    assert!(
        last.starts_with("poolside: ") && last.contains("no space left on device"),
        "{last}"
    );
    assert!(
        run_folders(&session).is_empty(),
        "{:?}",
        run_folders(&session)
    );
    assert_nothing_left_behind(&fs.dir, &session);
}

/// The desktop app on a 4 MiB data folder: the free-space warning before
/// the run, the red banner naming the file and the OS error when the disk
/// fills, the run stopped and saved as cut, and the app still running
/// (Reset, and the warning again for the next run).
#[test]
fn the_app_shows_the_failure_and_keeps_running() {
    use eframe::egui;
    use egui_kittest::kittest::Queryable;
    use poolside::ui::app::App;
    use poolside::ui::settings::Settings;
    use ui_helpers::{click, harness, rig_up, wait};
    let Some(fs) = Tmpfs::mount("disk-ui", "4m") else {
        return;
    };
    let settings = Settings {
        data_root: fs.dir.clone(),
        session_name: "2026-01-01_uidisk".into(),
        athlete_id: "D1".into(),
        countdown_s: 0.3,
        zero_s: 0.3,
        auto_solve: false,
        ..Default::default()
    };
    let app = App::new(&egui::Context::default(), settings, true);
    let mut h = harness(app);
    rig_up(&mut h);
    wait(&mut h, "the free-space warning", 10.0, |a| {
        a.status.disk_warning.is_some()
    });
    let w = h.state().status.disk_warning.clone().unwrap();
    assert!(w.contains("free") && w.contains("120 s run"), "{w}");
    assert!(
        h.query_all_by_label_contains("Disk space: only")
            .next()
            .is_some()
    );
    click(&mut h, "Arm");
    wait(&mut h, "armed", 5.0, |a| a.run_state == RunState::Armed);
    click(&mut h, "Trigger");
    wait(&mut h, "recording", 10.0, |a| {
        a.run_state == RunState::Recording
    });
    wait(&mut h, "the write failure", 20.0, |a| {
        a.write_failure.is_some()
    });
    wait(&mut h, "the run stopped", 20.0, |a| {
        a.run_state == RunState::Stopped && a.busy.is_none()
    });
    let f = h.state().write_failure.clone().unwrap();
    assert!(f.no_space && f.error.contains("no space left on device"));
    let banner = format!("WRITE FAILED: {}: {}", f.file, f.error);
    assert!(
        h.query_all_by_label_contains(&banner).next().is_some(),
        "no banner '{banner}'"
    );
    assert!(
        h.state()
            .messages
            .iter()
            .any(|(err, m)| *err && m.contains("no space left on device")),
        "{:?}",
        h.state().messages
    );
    let dir = h.state().last_run.clone().expect("the saved run");
    let meta = RunMeta::load(&dir).unwrap();
    let cut = meta.cut.unwrap();
    assert!(cut.reason.contains(&f.file));
    let rows = DaqTable::read(&dir.join("daq.csv"), false).unwrap().len();
    assert!(rows > 100);
    println!(
        "app: {} at {:.3} s (reported {:.3} s); run cut at {:.2} s of {:.2} s, {rows} DAQ rows kept; {}",
        f.error,
        f.at_s,
        f.reported_s,
        cut.at_s,
        meta.duration_s,
        f.kept_text()
    );
    assert!(meta.duration_s - cut.at_s < 1.0, "stopped within a second");
    // Still running: Reset works, the banner stays until the next run.
    click(&mut h, "Reset");
    wait(&mut h, "idle", 5.0, |a| a.run_state == RunState::Idle);
    assert!(h.query_all_by_label_contains(&banner).next().is_some());
    let session = fs.dir.join("2026-01-01_uidisk");
    assert_nothing_left_behind(&fs.dir, &session);
    drop(h);
}
